"""Running the MuJoCo model of :mod:`rrr3_gym.validation.mujoco_model` and comparing it with
rrr3_gym: accelerations over the paper's region, trajectories under a probe torque, the
agreement summaries and MuJoCo's step rate. Only :func:`our_trajectory`, the comparison's
other side, imports :mod:`rrr3_gym.simulator`."""

from __future__ import annotations

import time

import mujoco
import numpy as np

from rrr3_gym._jit import wrap_angle
from rrr3_gym._validate import is_int
from rrr3_gym.errors import InvalidInputError, UnreachablePoseError
from rrr3_gym.params import RRR3Params
from rrr3_gym.validation.mujoco_model import (
    _leg_points,
    _vector,
    closure_residual,
    joint_accelerations,
    make_model,
    mechanical_energy,
    read_pose,
    read_state,
    set_state,
)

__all__ = [
    "inverse_kinematics",
    "paper_region_states",
    "mujoco_accelerations",
    "relative_errors",
    "probe_torque",
    "PAPER_START_POSE",
    "mujoco_trajectory",
    "our_trajectory",
    "max_pose_difference",
    "FREE_RUN_RATES",
    "heavier_platform",
    "mujoco_step_rate",
    "acceleration_agreement",
    "trajectory_agreement",
]


# --- running MuJoCo, and comparing with rrr3_gym ------------------------------------------


def inverse_kinematics(p: RRR3Params, pose) -> np.ndarray:
    """theta (3,) [rad] for ``pose`` on the params' branches (Eq. A.1; our own copy so the
    cross-check does not lean on :mod:`rrr3_gym.kinematics`)."""
    pose = _vector("pose", pose)
    _, _, joints = _leg_points(p, np.zeros(3), pose)
    reach = joints - p.base
    r = np.linalg.norm(reach, axis=1)
    cos_psi = (p.l1**2 - p.l2**2 + r**2) / (2 * p.l1 * r)
    if np.any(np.abs(cos_psi) > 1.0):
        raise UnreachablePoseError(
            f"pose {pose.tolist()}: a leg cannot reach its platform joint "
            f"(cos psi = {cos_psi.tolist()}, expected within [-1, 1])"
        )
    return np.arctan2(reach[:, 1], reach[:, 0]) + p.branch * np.arccos(cos_psi)


def paper_region_states(p: RRR3Params, n: int, seed: int) -> dict[str, np.ndarray]:
    """``n`` seeded random states near the paper's path: P in [0.45, 0.75] x [0.15, 0.45] m,
    phi = -pi/2 +- 0.2 rad, theta by IK, theta_dot in +-2 rad/s, tau in +-20 N m.
    Returns arrays ``theta, theta_dot, pose, tau``, each (n, 3)."""
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(0.45, 0.75, n), rng.uniform(0.15, 0.45, n)
    pose = np.column_stack([x, y, -np.pi / 2 + rng.uniform(-0.2, 0.2, n)])
    return {
        "theta": np.stack([inverse_kinematics(p, x) for x in pose]),
        "theta_dot": rng.uniform(-2.0, 2.0, (n, 3)),
        "pose": pose,
        "tau": rng.uniform(-20.0, 20.0, (n, 3)),
    }


def mujoco_accelerations(
    p: RRR3Params,
    states: dict[str, np.ndarray],
    *,
    closure: str = "soft",
    model_params: RRR3Params | None = None,
    **options,
) -> np.ndarray:
    """(n, 3) MuJoCo theta_ddot [rad/s^2] at ``states`` (:func:`paper_region_states`).
    The states are built from ``p``; the MuJoCo model from ``model_params`` (default ``p``),
    e.g. a deliberately wrong robot to show that the comparison can fail."""
    model = make_model(p if model_params is None else model_params, **options)
    data = mujoco.MjData(model)
    out = []
    for k in range(len(states["pose"])):
        set_state(model, data, p, states["theta"][k], states["theta_dot"][k], states["pose"][k])
        data.ctrl[:] = states["tau"][k]
        out.append(joint_accelerations(model, data, closure=closure))
    return np.array(out)


def relative_errors(estimate: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Per-row ||estimate - reference|| / ||reference||."""
    return np.linalg.norm(estimate - reference, axis=-1) / np.linalg.norm(reference, axis=-1)


def probe_torque(t: float) -> np.ndarray:
    """The open-loop torque of the trajectory comparison [N m]: 2 sin(3t + 2 pi i/3) + c_i,
    c = (0.3, -0.3, 0.1). Phase-shifted so the three equal torques do not all drive the
    light rotation mode (0.35 kg m^2), which would reach a leg singularity within 1 s; from
    rest at the paper's start pose the platform travels ~0.16 m in x, 0.22 m in y and
    0.08 rad in 1 s."""
    return 2.0 * np.sin(3.0 * t + 2.0 * np.pi * np.arange(3) / 3.0) + np.array([0.3, -0.3, 0.1])


PAPER_START_POSE = (0.5, 0.3, -np.pi / 2)
"""The trajectory's start pose (x(0), y(0), phi_d) [m, m, rad] (paper Eqs. 14-15)."""


def mujoco_trajectory(
    p: RRR3Params,
    torque,
    *,
    duration: float = 1.0,
    control_dt: float = 1e-3,
    pose0=PAPER_START_POSE,
    theta_dot0=(0.0, 0.0, 0.0),
    model_params: RRR3Params | None = None,
    **options,
) -> dict[str, np.ndarray]:
    """MuJoCo run from ``pose0`` with joint rates ``theta_dot0`` [rad/s] under ``torque(t)``
    [N m], held over each ``control_dt`` (zero-order hold, as
    :meth:`rrr3_gym.simulator.Simulator.step`), with
    ``mj_step`` at the model's timestep (which must divide ``control_dt``).
    Returns ``pose`` (k+1, 3), ``theta`` (k+1, 3), ``closure_gap`` (k+1,) [m], ``energy``
    (k+1,) [J] at t = 0, control_dt, ..."""
    model = make_model(p if model_params is None else model_params, **options)
    data = mujoco.MjData(model)
    substeps = round(control_dt / model.opt.timestep)
    if substeps < 1 or abs(substeps * model.opt.timestep - control_dt) > 1e-12:
        raise InvalidInputError(
            f"timestep {model.opt.timestep} s must divide control_dt {control_dt} s"
        )
    pose0 = _vector("pose0", pose0)
    set_state(model, data, p, inverse_kinematics(p, pose0), theta_dot0, pose0)
    n = round(duration / control_dt)
    rec = {k: [] for k in ("pose", "theta", "closure_gap", "energy")}

    def record():
        rec["pose"].append(read_pose(data))
        rec["theta"].append(read_state(model, data)[0])
        rec["closure_gap"].append(np.abs(closure_residual(data)).max())
        rec["energy"].append(mechanical_energy(model, data))

    record()
    for k in range(n):
        data.ctrl[:] = torque(k * control_dt)
        for _ in range(substeps):
            mujoco.mj_step(model, data)
        record()
    return {k: np.array(v) for k, v in rec.items()}


def our_trajectory(
    p: RRR3Params,
    torque,
    *,
    duration: float = 1.0,
    dt: float = 1e-3,
    pose0=PAPER_START_POSE,
    theta_dot0=(0.0, 0.0, 0.0),
    **sim_options,
) -> np.ndarray:
    """(k+1, 3) platform poses of :class:`rrr3_gym.simulator.Simulator` for the same run
    (``sim_options``: the Simulator's keywords, e.g. ``payload=``)."""
    from rrr3_gym.simulator import Simulator

    sim = Simulator(p, dt=dt, **sim_options)
    sim.reset(pose=np.asarray(pose0, dtype=float), theta_dot=np.asarray(theta_dot0, dtype=float))
    poses = [sim.pose]
    for k in range(round(duration / dt)):
        sim.step(torque(k * dt))
        poses.append(sim.pose)
    return np.array(poses)


def max_pose_difference(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(max position difference [m], max orientation difference [rad]) of two pose runs."""
    return (
        float(np.linalg.norm(a[:, :2] - b[:, :2], axis=1).max()),
        float(np.abs(wrap_angle(a[:, 2] - b[:, 2])).max()),
    )


FREE_RUN_RATES = (0.6, -0.4, 0.3)
"""Initial joint rates [rad/s] of the zero-torque (energy-conserving) comparison run: 0.24 m
of travel in 1 s, no singularity."""


def heavier_platform(p: RRR3Params, factor: float = 1.1) -> RRR3Params:
    """``p`` with the platform's mass times ``factor``: a deliberately wrong model that the
    comparisons must be able to tell apart."""
    return p.replace(masses=p.masses * np.array([1, 1, 1, 1, 1, 1, factor]))


def mujoco_step_rate(p: RRR3Params | None = None, n_steps: int = 20000, **options) -> float:
    """``mj_step`` calls per second [1/s] for the single 3-RRR MuJoCo model (default: RK4,
    dt = 1 ms, the settings of :func:`~rrr3_gym.validation.mujoco_model.build_mjcf`), timed
    over ``n_steps`` steps under a constant torque from the paper's start pose."""
    p = RRR3Params() if p is None else p
    if not (is_int(n_steps) and n_steps > 0):
        raise InvalidInputError(f"n_steps must be a positive int, got {n_steps!r}")
    model = make_model(p, **options)
    data = mujoco.MjData(model)
    pose = np.asarray(PAPER_START_POSE)
    set_state(model, data, p, inverse_kinematics(p, pose), np.zeros(3), pose)
    data.ctrl[:] = [0.3, -0.3, 0.1]  # small: the robot must not reach a singularity
    for _ in range(100):  # warm-up (first calls allocate)
        mujoco.mj_step(model, data)
    start = time.perf_counter()
    for _ in range(n_steps):
        mujoco.mj_step(model, data)
    return n_steps / (time.perf_counter() - start)


def acceleration_agreement(p: RRR3Params, n_states: int = 20, seed: int = 0) -> dict[str, float]:
    """Max (and median) relative theta_ddot error of MuJoCo against forward_dynamics."""
    from rrr3_gym.dynamics import forward_dynamics

    states = paper_region_states(p, n_states, seed)
    ours = forward_dynamics(p, states["theta"], states["theta_dot"], states["tau"], states["pose"])
    heavy = heavier_platform(p)
    out = {}
    for closure in ("soft", "rigid"):
        err = relative_errors(mujoco_accelerations(p, states, closure=closure), ours)
        out[f"{closure}_max"], out[f"{closure}_median"] = float(err.max()), float(np.median(err))
        wrong = relative_errors(
            mujoco_accelerations(p, states, closure=closure, model_params=heavy), ours
        )
        out[f"{closure}_heavy_platform_min"] = float(wrong.min())
    return out


def trajectory_agreement(p: RRR3Params, torque, theta_dot0=(0.0, 0.0, 0.0)) -> dict[str, float]:
    """Max pose difference over 1 s (MuJoCo vs Simulator), MuJoCo's closure gap and
    relative energy drift (NaN when the run starts with no energy), and the pose difference
    with a 10% heavier MuJoCo platform."""
    ours = our_trajectory(p, torque, theta_dot0=theta_dot0)
    run = mujoco_trajectory(p, torque, theta_dot0=theta_dot0)
    heavy = heavier_platform(p)
    wrong = mujoco_trajectory(p, torque, theta_dot0=theta_dot0, model_params=heavy)
    position, orientation = max_pose_difference(run["pose"], ours)
    energy = run["energy"]
    return {
        "position_m": position,
        "orientation_rad": orientation,
        "closure_gap_m": float(run["closure_gap"].max()),
        "energy_drift_rel": (
            float(np.abs(energy - energy[0]).max() / energy[0]) if energy[0] > 0 else np.nan
        ),
        "heavy_platform_position_m": max_pose_difference(wrong["pose"], ours)[0],
        "travel_m": float(np.linalg.norm(np.ptp(ours[:, :2], axis=0))),
    }
