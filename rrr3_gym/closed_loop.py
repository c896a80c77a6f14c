"""A small batched closed-loop runner: robot + joint controller + disturbance over time.

Used by the reproduction of the paper's figures (``scripts/reproduce.py``), by the tests and
by the environment. One sample per physics step ``dt`` (the paper's 1 ms loop):

1. read the state at ``t_k`` (theta, theta_dot, pose) and the disturbance ``d(t_k)``;
2. *measure* the joint acceleration under the torque applied in the previous step,
   ``theta_ddot_k = forward_dynamics(tau_{k-1} + d(t_k))`` (what an accelerometer reads
   before the new command acts: this is how the AFC algebraic loop is broken, a one-sample
   delay, :mod:`controllers.afc`);
3. ``tau_k = controller(t_k, theta, theta_dot, theta_ddot_k, tau_{k-1}, theta_d,
   theta_dot_d, theta_ddot_d, position_error=...)``;
4. RK4 step with ``tau_k + d(t_k)`` held over ``[t_k, t_k + dt]`` (zero-order hold of both).

The joint reference comes from the Cartesian trajectory analytically
(:func:`joint_reference`): ``theta_d`` by inverse kinematics (Eqs. A.1-A.8, unwrapped along time), and the rates
by differentiating each leg's loop closure ``|C_i - B_i|^2 = l2^2`` once and twice (equal to
``J^-1 xdot_d``; no finite differences).
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from rrr3_gym.disturbances import make_disturbance
from rrr3_gym.errors import InvalidInputError, PhysicsError, UnreachablePoseError
from rrr3_gym.kinematics import inverse_kinematics, leg_points
from rrr3_gym.params import RRR3Params
from rrr3_gym.simulator import Simulator
from rrr3_gym.trajectories import make_trajectory

__all__ = ["joint_reference", "run_closed_loop", "summarize", "wrap_angle"]


def wrap_angle(angle):
    """Angle(s) wrapped to [-pi, pi) [rad]."""
    return (np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi


def joint_reference(params: RRR3Params, trajectory, t) -> tuple[np.ndarray, ...]:
    """Joint reference of a Cartesian trajectory at times ``t`` (shape (T,) or scalar) [s].

    Returns ``(pose_d, theta_d, theta_dot_d, theta_ddot_d)``, each ``t.shape + (3,)``.
    Per leg, with ``u = C - B``, ``e = (cos theta, sin theta)``, ``n = (-sin theta, cos theta)``
    and the platform joint's velocity and acceleration ``C_dot``, ``C_ddot`` from the pose
    rates (``C = P - l3 e(phi + a_i)``)::

        theta_dot  = u . C_dot / (l1 u . n)                              (= J^-1 xdot)
        theta_ddot = (u . C_ddot + l1 theta_dot^2 u . e + |C_dot - B_dot|^2) / (l1 u . n)

    (first and second time derivatives of ``|C - B|^2 = l2^2``, ``B_dot = l1 theta_dot n``).
    """
    traj = make_trajectory(trajectory)
    t = np.asarray(t, dtype=np.float64)
    pose = traj.pose(t)
    vel = traj.velocity(t)
    acc = traj.acceleration(t)
    try:
        theta = inverse_kinematics(params, pose)
    except UnreachablePoseError as exc:
        # the user's argument is the trajectory (or the robot), not a pose
        raise UnreachablePoseError(
            f"trajectory {traj!r} leaves the workspace of the robot: {exc}"
        ) from exc
    if theta.ndim > 1:
        # IK returns angles in (-pi, pi]; joint 2 crosses pi on the paper's path. A motor angle
        # is continuous, so the reference is unwrapped along time.
        theta = np.unwrap(theta, axis=0)
    elbow, joint = leg_points(params, theta, pose)
    u = joint - elbow
    ang = pose[..., 2:3] + params.platform_angles
    ea = np.stack([np.cos(ang), np.sin(ang)], axis=-1)  # e(phi + a_i)
    na = np.stack([-np.sin(ang), np.cos(ang)], axis=-1)
    phid, phidd = vel[..., 2:3, None], acc[..., 2:3, None]
    c_dot = vel[..., None, :2] - params.l3 * phid * na
    c_ddot = acc[..., None, :2] - params.l3 * phidd * na + params.l3 * phid**2 * ea
    e = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    n = np.stack([-np.sin(theta), np.cos(theta)], axis=-1)
    u_n = params.l1 * np.sum(u * n, axis=-1)
    theta_dot = np.sum(u * c_dot, axis=-1) / u_n
    u_dot = c_dot - params.l1 * theta_dot[..., None] * n
    theta_ddot = (
        np.sum(u * c_ddot, axis=-1)
        + params.l1 * theta_dot**2 * np.sum(u * e, axis=-1)
        + np.sum(u_dot**2, axis=-1)
    ) / u_n
    return pose, theta, theta_dot, theta_ddot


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
) -> dict:
    """Simulate ``controller`` tracking ``trajectory`` under ``disturbance`` for
    ``duration`` seconds (module docstring for the loop).

    Args:
        params: the robot (``None``: the paper's ``RRR3Params()``).
        controller: a controller of :mod:`controllers` (or any object with ``reset()``,
            ``num_robots`` and the same call); it is reset first. Its ``num_robots`` sets the
            batch: ``None`` -> arrays ``(T, 3)``, ``N`` -> ``(T, N, 3)``.
        trajectory: a name, a Trajectory, or an object with pose/velocity/acceleration(t).
        disturbance: a name, a Disturbance, or a callable ``d(t)`` returning ``(3,)`` (the
            same on every robot) or ``(N, 3)`` joint torques [Nm].
        duration: simulated time [s]; samples at ``t_k = k dt``, ``k = 0 .. duration/dt``.
        dt: physics and control step [s].
        start: ``"rest"`` (at the trajectory's start pose, at rest, SPEC §1) or
            ``"reference"`` (same pose, moving at the reference joint rates).
        on_failure: ``"raise"`` a PhysicsError of the simulator (or of the controller), or
            ``"truncate"``: stop there, keep the samples so far and describe the failure in
            ``result["failure"]``.

    Returns:
        dict of arrays over the samples: ``t`` (T,) [s]; ``theta``, ``theta_dot``,
        ``theta_ddot`` (measured), ``theta_d``, ``theta_dot_d``, ``theta_ddot_d``, ``pose``,
        ``pose_d``, ``tau`` (controller torque [Nm]), ``disturbance`` [Nm], ``joint_error``
        (theta_d - theta [rad]); ``position_error`` [m] and ``orientation_error``
        (phi - phi_d [rad]) of shape (T,) or (T, N); every entry of the controller's
        ``diagnostics()`` (e.g. ``IN``, ``learning``); and ``failure`` (None, or a dict with
        ``t``, ``reason``, ``message``).
    """
    params = RRR3Params() if params is None else params
    if not isinstance(params, RRR3Params):
        raise InvalidInputError(
            f"params must be an RRR3Params or None, got {type(params).__name__}"
        )
    traj = make_trajectory(trajectory)
    dist = disturbance if callable(disturbance) else make_disturbance(disturbance)
    if not (callable(controller) and callable(getattr(controller, "reset", None))):
        raise InvalidInputError(
            "controller must be a controller of `controllers` (PID, AFC, AFCAIL) or an object "
            f"with reset() and the same call, got {controller!r}"
        )
    if not isinstance(duration, numbers.Real) or not math.isfinite(duration) or duration <= 0:
        raise InvalidInputError(f"duration must be a positive number of seconds, got {duration!r}")
    if start not in ("rest", "reference"):
        raise InvalidInputError(f"start must be 'rest' or 'reference', got {start!r}")
    if on_failure not in ("raise", "truncate"):
        raise InvalidInputError(f"on_failure must be 'raise' or 'truncate', got {on_failure!r}")
    num_robots = getattr(controller, "num_robots", None)
    sim = Simulator(params, num_robots=num_robots, dt=dt)
    n = 1 if num_robots is None else num_robots
    steps = int(round(duration / dt))
    times = np.arange(steps + 1) * dt
    pose_d, theta_d, theta_dot_d, theta_ddot_d = joint_reference(params, traj, times)
    sim.reset(
        theta=theta_d[0],
        pose=pose_d[0],
        theta_dot=theta_dot_d[0] if start == "reference" else None,
    )
    controller.reset()

    shape = (3,) if num_robots is None else (n, 3)
    tau = np.zeros(shape)
    rec: dict[str, list] = {
        k: [] for k in ("theta", "theta_dot", "theta_ddot", "pose", "tau", "disturbance")
    }
    diag: dict[str, list] = {}
    failure = None
    for k, t in enumerate(times):
        try:
            d = _disturbance_value(dist, t, shape)
            theta, theta_dot, pose = sim.theta, sim.theta_dot, sim.pose
            theta_ddot = sim.acceleration(tau + d)
            position_error = np.linalg.norm(pose[..., :2] - pose_d[k, :2], axis=-1)
            tau_new = controller(
                t,
                theta,
                theta_dot,
                theta_ddot,
                tau,
                theta_d[k],
                theta_dot_d[k],
                theta_ddot_d[k],
                position_error=position_error,
            )
        except PhysicsError as exc:
            if on_failure == "raise":
                raise
            failure = {"t": float(t), "reason": exc.reason, "message": str(exc)}
            break
        for key, value in zip(rec, (theta, theta_dot, theta_ddot, pose, tau_new, d), strict=True):
            rec[key].append(value)
        if hasattr(controller, "diagnostics"):
            for key, value in controller.diagnostics().items():
                diag.setdefault(key, []).append(value)
        if k == steps:
            break
        tau = np.asarray(tau_new, dtype=np.float64)
        try:
            sim.step(tau + d)
        except PhysicsError as exc:
            if on_failure == "raise":
                raise
            failure = {"t": float(t + dt), "reason": exc.reason, "message": str(exc)}
            break

    count = len(rec["theta"])
    out = {key: np.array(values) for key, values in rec.items()}
    out.update({key: np.array(values) for key, values in diag.items()})
    out["t"] = times[:count]
    batch = (slice(None),) if num_robots is None else (slice(None), None)
    out["pose_d"] = pose_d[:count][batch]
    out["theta_d"] = theta_d[:count][batch]
    out["theta_dot_d"] = theta_dot_d[:count][batch]
    out["theta_ddot_d"] = theta_ddot_d[:count][batch]
    if num_robots is not None:
        for key in ("pose_d", "theta_d", "theta_dot_d", "theta_ddot_d"):
            out[key] = np.broadcast_to(out[key], (count, n, 3)).copy()
    out["joint_error"] = wrap_angle(out["theta_d"] - out["theta"])
    out["position_error"] = np.linalg.norm(out["pose"][..., :2] - out["pose_d"][..., :2], axis=-1)
    out["orientation_error"] = wrap_angle(out["pose"][..., 2] - out["pose_d"][..., 2])
    out["failure"] = failure
    return out


def _disturbance_value(dist, t: float, shape: tuple[int, ...]) -> np.ndarray:
    """``dist(t)`` [Nm] checked to be finite and (3,) or ``shape`` (a raw callable of the
    user is not wrapped by make_disturbance, so that it may return one row per robot)."""
    value = dist(t)
    expected = "(3,)" if shape == (3,) else f"(3,) or {shape}"
    try:
        d = np.broadcast_to(np.asarray(value, dtype=np.float64), shape)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"disturbance returned {value!r} at t={t}; expected {expected} joint torques [Nm]"
        ) from exc
    if not np.all(np.isfinite(d)):
        raise InvalidInputError(f"disturbance returned non-finite {d.tolist()} at t={t}")
    return d


_SUMMARY_KEYS = ("t", "position_error", "orientation_error", "joint_error", "tau")


def summarize(result: dict, t_from: float = 0.0, t_to: float | None = None) -> dict:
    """Error and effort statistics of a :func:`run_closed_loop` result over
    ``t_from <= t <= t_to`` [s] (default: the whole run), per robot for a batch.

    Keys: ``rms_position_error``, ``peak_position_error`` [m]; ``rms_orientation_error``,
    ``peak_orientation_error`` [rad]; ``rms_joint_error`` (rad, RMS over time and the three
    joints), ``rms_joint_error_per_joint``, ``peak_joint_error_per_joint`` [rad];
    ``peak_torque_per_joint``, ``rms_torque_per_joint`` [Nm]; ``duration`` [s] covered.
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
        "duration": float(t[sel][-1] - t[sel][0]),
    }
