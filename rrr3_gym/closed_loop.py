"""The batched closed-loop runner: robot + joint controller + disturbance over time.

Used by the reproduction of the paper's figures (``scripts/reproduce.py``), by the tests and
by the environment. It drives the env's compiled core (:class:`rrr3_gym.envs.core.TrackingCore`
with ``frame_skip=1``, one physics step per control step, every sample recorded): the loop is
written once, in the frame kernel, and a controller of :mod:`controllers` runs there as its
compiled law on its own state (any other object honouring the controller contract is called
from Python at each step). One sample per physics step ``dt`` (the paper's 1 ms loop):

1. read the state at ``t_k`` (theta, theta_dot, pose) and the disturbance ``d(t_k)``;
2. *measure* the joint acceleration under the torque applied in the previous step,
   ``theta_ddot_k = forward_dynamics(tau_{k-1} + d(t_k))`` (what an accelerometer reads
   before the new command acts: this is how the AFC algebraic loop is broken, a one-sample
   delay, :mod:`controllers.afc`);
3. ``tau_k = controller(t_k, theta, theta_dot, theta_ddot_k, tau_{k-1}, theta_d,
   theta_dot_d, theta_ddot_d, position_error=...)``;
4. RK4 step with ``tau_k + d(t_k)`` held over ``[t_k, t_k + dt]`` (zero-order hold of both).

With ``realism`` / ``sensors=`` / ``actuators=`` / ``friction=`` / ``payload=`` /
``randomize=`` the controller of step 3 sees the measured signals and its torque passes the
actuators before step 4, on the robot's plant: the env's signal chain, the same kernel
(:mod:`rrr3_gym.envs._frame_kernel`).

The joint reference comes from the Cartesian trajectory analytically
(:func:`joint_reference`): ``theta_d`` by inverse kinematics (Eqs. A.1-A.8, unwrapped along time), and the rates
by differentiating each leg's loop closure ``|C_i - B_i|^2 = l2^2`` once and twice (equal to
``J^-1 xdot_d``; no finite differences).
"""

from __future__ import annotations

import math

import numpy as np

from rrr3_gym import _kernels as K
from rrr3_gym._jit import wrap_angle
from rrr3_gym._validate import check_dt, check_seed, is_real
from rrr3_gym.envs import _frame_kernel as FK
from rrr3_gym.envs.configs import _REALISM_OVERRIDES, EnvConfig
from rrr3_gym.envs.core import TrackingCore
from rrr3_gym.errors import InvalidInputError
from rrr3_gym.params import RRR3Params
from rrr3_gym.reference import joint_reference
from rrr3_gym.simulator import STATUS_ERRORS
from rrr3_gym.trajectories import make_trajectory

__all__ = ["joint_reference", "run_closed_loop", "summarize", "wrap_angle"]


def run_closed_loop(
    params: RRR3Params | None,
    controller,
    trajectory="paper",
    disturbance="paper",
    duration: float = 5.0,
    dt: float = 1e-3,
    *,
    start: str = "rest",
    on_failure: str = "raise",
    seed: int | None = None,
    **realism,
) -> dict:
    """Simulate ``controller`` tracking ``trajectory`` under ``disturbance`` for
    ``duration`` seconds (module docstring for the loop).

    Args:
        params: the robot (``None``: the paper's ``RRR3Params()``).
        controller: a controller of :mod:`controllers` (or any object honouring
            :class:`controllers.Controller`: ``reset(mask)``, ``num_robots`` and the call); it
            is reset first. Its ``num_robots`` sets the batch: ``None`` -> arrays ``(T, 3)``,
            ``N`` -> ``(T, N, 3)``.
        trajectory: a name, a Trajectory, or an object with pose/velocity/acceleration(t).
        disturbance: a name, a Disturbance, or a callable ``d(t)`` returning ``(3,)`` joint
            torques [Nm] (the same on every robot).
        duration: simulated time [s]; samples at ``t_k = k dt``, ``k = 0 .. duration/dt``.
        dt: physics and control step [s].
        start: ``"rest"`` (at the trajectory's start pose, at rest: the paper's start) or
            ``"reference"`` (same pose, moving at the reference joint rates).
        on_failure: ``"raise"`` the PhysicsError of the first failure, or ``"truncate"``:
            stop there, keep the samples so far and describe the failure in
            ``result["failure"]``.
        **realism: ``realism``, ``sensors``, ``actuators``, ``friction``, ``payload``,
            ``randomize``, the env's options (:mod:`rrr3_gym.realism`; mapped by
            :meth:`rrr3_gym.envs.configs.EnvConfig.from_kwargs` as the env's are): the same
            compiled signal chain and plant as the env, one physics step per sample. The
            controller sees the measured signals; ``theta``, ``pose`` and the errors below
            are the true ones.
        seed: None: every robot draws its random choices (a random disturbance, the
            realism's draws and noise key) from ``numpy.random.default_rng(0)``; an int:
            robot i from ``default_rng(seed + i)`` (the generator of an env seeded
            ``seed + i``, so robot i runs the episode of that env).

    Returns:
        dict of arrays over the samples: ``t`` (T,) [s]; ``theta``, ``theta_dot`` (true),
        ``theta_ddot`` (the true joint acceleration at t_k under tau_{k-1} + d(t_k), the
        reading of an ideal accelerometer; with ``realism`` the controller saw it through
        the sensors: bias, noise, low-pass, latency), ``theta_d``, ``theta_dot_d``, ``theta_ddot_d``, ``pose``,
        ``pose_d``, ``tau`` (controller torque [Nm]), ``applied_torque`` (after the actuators:
        latency, limit, lag; = ``tau`` when ideal) [Nm], ``disturbance`` [Nm], ``joint_error``
        (theta_d - theta [rad]); ``position_error`` [m] and ``orientation_error``
        (phi - phi_d [rad]) of shape (T,) or (T, N); every entry of the controller's
        ``diagnostics()`` (e.g. ``IN``, ``learning``); and ``failure`` (None, or a dict with
        ``t``, ``reason``, ``message``).
    """
    params, traj = _checked(params, controller, trajectory, duration, dt, start, on_failure)
    num_robots = getattr(controller, "num_robots", None)
    n = 1 if num_robots is None else num_robots
    steps = int(round(duration / dt))
    times = np.arange(steps + 1) * dt
    pose_d, theta_d, theta_dot_d, theta_ddot_d = joint_reference(params, traj, times)
    unknown = sorted(set(realism) - {"realism", *_REALISM_OVERRIDES})
    if unknown:
        raise TypeError(f"run_closed_loop() got an unexpected keyword argument {unknown[0]!r}")
    config = EnvConfig.from_kwargs(controller=controller, frame_skip=1, dt=dt, params=params,
                                   disturbance=disturbance, trajectory=traj, start=start,
                                   **realism)  # fmt: skip
    core = TrackingCore(n, config, parallel=False, reference_steps=steps)
    core.reset(np.ones(n, dtype=bool), [np.random.default_rng(s) for s in _robot_seeds(seed, n)])
    rows, diag = _record(core, controller, steps, n)
    count, failure = _first_failure(core, rows, steps, dt, num_robots is not None)
    error = None if failure is None else failure.pop("error")
    if error is not None and on_failure == "raise":
        raise error
    reference = (pose_d, theta_d, theta_dot_d, theta_ddot_d)
    return _outputs(rows[:count], diag, times[:count], reference, num_robots, n, failure)


def _robot_seeds(seed, n: int) -> list[int]:
    """The seeds of the ``n`` robots' generators: robot i gets ``seed + i``, or 0 for
    ``seed=None`` (deterministic disturbances draw nothing; random draws come from fixed
    seeds)."""
    seed = check_seed("seed", seed, error=InvalidInputError)
    return [0] * n if seed is None else [seed + i for i in range(n)]


def _record(core, controller, steps: int, n: int) -> tuple[np.ndarray, dict]:
    """The record rows of ``steps`` physics steps of ``core`` (one sample each, zero action)
    and the controller's ``diagnostics()`` after each, stopping at a failure."""
    core.start_recording()
    action = np.zeros((n, 3))
    diag: dict[str, list] = {}
    has_diag = hasattr(controller, "diagnostics")
    for _k in range(steps + 1):
        core.step(action)  # the last one only for the controller's call at the last sample
        if has_diag:
            for key, value in controller.diagnostics().items():
                diag.setdefault(key, []).append(value)
        if np.any(core.status != 0):
            break
    return core.take_records(), diag


def _checked(params, controller, trajectory, duration, dt, start, on_failure):
    """(params, trajectory) of :func:`run_closed_loop` after its argument checks."""
    params = RRR3Params() if params is None else params
    if not isinstance(params, RRR3Params):
        raise InvalidInputError(
            f"params must be an RRR3Params or None, got {type(params).__name__}"
        )
    traj = make_trajectory(trajectory)
    if not (callable(controller) and callable(getattr(controller, "reset", None))):
        raise InvalidInputError(
            "controller must be a controller of `controllers` (PID, AFC, AFCAIL) or an object "
            f"with reset() and the same call, got {controller!r}"
        )
    if not is_real(duration) or not math.isfinite(duration) or duration <= 0:
        raise InvalidInputError(f"duration must be a positive number of seconds, got {duration!r}")
    if start not in ("rest", "reference"):
        raise InvalidInputError(f"start must be 'rest' or 'reference', got {start!r}")
    if on_failure not in ("raise", "truncate"):
        raise InvalidInputError(f"on_failure must be 'raise' or 'truncate', got {on_failure!r}")
    check_dt(dt)  # TaskConfig checks it again (cheap): here it comes before duration / dt
    return params, traj


def _outputs(rows, diag, times, reference, num_robots, n, failure) -> dict:
    """The result dict of :func:`run_closed_loop` from its kept record rows (T, N, REC_SIZE),
    the controller's diagnostics, the times (T,) and the joint reference tables."""
    batch = (slice(None), 0) if num_robots is None else (slice(None), slice(None))

    def field(start: int, size: int = 3) -> np.ndarray:
        return np.ascontiguousarray(rows[(*batch, slice(start, start + size))])

    out = {
        "theta": field(FK.REC_THETA), "theta_dot": field(FK.REC_THETA_DOT),
        "theta_ddot": field(FK.REC_THETA_DDOT), "pose": field(FK.REC_POSE),
        "tau": field(FK.REC_BASE_TORQUE), "disturbance": field(FK.REC_DISTURBANCE),
        "applied_torque": field(FK.REC_TORQUE),
    }  # fmt: skip
    count = len(rows)
    out.update({key: np.array(values[:count]) for key, values in diag.items()})
    out["t"] = times
    batch = (slice(None),) if num_robots is None else (slice(None), None)
    for key, table in zip(("pose_d", "theta_d", "theta_dot_d", "theta_ddot_d"), reference):
        out[key] = table[:count][batch]
    if num_robots is not None:
        for key in ("pose_d", "theta_d", "theta_dot_d", "theta_ddot_d"):
            out[key] = np.broadcast_to(out[key], (count, n, 3)).copy()
    out["joint_error"] = wrap_angle(out["theta_d"] - out["theta"])
    out["position_error"] = np.linalg.norm(out["pose"][..., :2] - out["pose_d"][..., :2], axis=-1)
    out["orientation_error"] = wrap_angle(out["pose"][..., 2] - out["pose_d"][..., 2])
    out["failure"] = failure
    return out


_FAILURE_WORDS = {
    K.STATUS_SINGULAR: f"the configuration is singular (Jacobian measure below "
    f"{K.PARALLEL_SINGULAR_TOL:g})",
    K.STATUS_ASSEMBLY: "forward kinematics left the tracked assembly mode",
    K.STATUS_DIVERGED: f"the joint rates diverged (> {K.MAX_JOINT_RATE:g} rad/s or non-finite)",
    K.STATUS_UNREACHABLE: "a leg cannot reach its platform joint",
}
"""The words of :class:`rrr3_gym.simulator.Simulator`'s failures (the same messages)."""


def _first_failure(core, rows, steps: int, dt: float, batched: bool):
    """(samples kept, failure dict with its ``error``, or None) of a recorded run: the
    first sample that was not taken (a failed measurement or control law at t_k), or the
    first failed step to t_{k+1} (the step after the last sample does not count)."""
    pre = rows[:, :, FK.REC_PRE_OK] != 0.0
    nxt = rows[:, :, FK.REC_NEXT_OK] != 0.0
    for k in range(min(len(rows), steps + 1)):
        if not pre[k].all():
            bad, t_fail, count = int(np.argmin(pre[k])), k * dt, k
        elif k < steps and not nxt[k].all():
            bad, t_fail, count = int(np.argmin(nxt[k])), (k + 1) * dt, k + 1
        else:
            continue
        code = int(core.status[bad])
        where = f"robot {bad} " if batched else ""
        phys = core.phys[bad]
        t_state = float(core.istate[bad, FK.I_STEP]) * dt  # its last good state
        message = (
            f"{where}at t={t_state:.4f} s, theta={phys[FK.P_TH : FK.P_TH + 3].tolist()}, "
            f"pose={phys[FK.P_POSE : FK.P_POSE + 3].tolist()}: " + _FAILURE_WORDS[code]
        )
        error = STATUS_ERRORS[code](message)
        return count, {"t": float(t_fail), "reason": error.reason, "message": message,
                       "error": error}  # fmt: skip
    return len(rows), None


_SUMMARY_KEYS = ("t", "position_error", "orientation_error", "joint_error", "tau")


def summarize(result: dict, t_from: float = 0.0, t_to: float | None = None) -> dict:
    """Error and effort statistics of a :func:`run_closed_loop` result over
    ``t_from <= t <= t_to`` [s] (default: the whole run), per robot for a batch.

    Keys: ``rms_position_error``, ``peak_position_error`` [m]; ``rms_orientation_error``,
    ``peak_orientation_error`` [rad]; ``rms_joint_error`` (rad, RMS over time and the three
    joints), ``rms_joint_error_per_joint``, ``peak_joint_error_per_joint`` [rad];
    ``peak_torque_per_joint``, ``rms_torque_per_joint``, ``peak_torque`` (over the
    joints) [Nm]; ``duration`` [s] covered. ``result`` is a :func:`run_closed_loop` result
    or any dict with its keys ``t``, ``position_error``, ``orientation_error``,
    ``joint_error``, ``tau`` (e.g. an evaluated episode, ``agents.evaluation``).
    """
    if not isinstance(result, dict) or not all(k in result for k in _SUMMARY_KEYS):
        raise InvalidInputError(
            f"result must be a dict returned by run_closed_loop (keys {list(_SUMMARY_KEYS)}), "
            f"got {type(result).__name__}"
            + (f" with keys {sorted(result)}" if isinstance(result, dict) else "")
        )
    t = result["t"]
    sel = (t >= t_from - 1e-12) & (t <= (t[-1] if t_to is None else t_to) + 1e-12)
    if not np.any(sel):
        raise InvalidInputError(
            f"no samples in [{t_from}, {t_to}] s (run covers {t[0]}..{t[-1]} s)"
        )

    def rms(x, axis=0):
        return np.sqrt(np.mean(np.square(x), axis=axis))

    pe, oe = result["position_error"][sel], result["orientation_error"][sel]
    je, tau = result["joint_error"][sel], result["tau"][sel]
    return {
        "rms_position_error": rms(pe),
        "peak_position_error": np.max(pe, axis=0),
        "rms_orientation_error": rms(oe),
        "peak_orientation_error": np.max(np.abs(oe), axis=0),
        "rms_joint_error": rms(je, axis=(0, -1)),
        "rms_joint_error_per_joint": rms(je),
        "peak_joint_error_per_joint": np.max(np.abs(je), axis=0),
        "peak_torque_per_joint": np.max(np.abs(tau), axis=0),
        "rms_torque_per_joint": rms(tau),
        "peak_torque": np.max(np.abs(tau), axis=(0, -1)),
        "duration": float(t[sel][-1] - t[sel][0]),
    }
