"""Cross-check rrr3_gym's dynamics against MuJoCo, and time MuJoCo on the same robot.

    python scripts/mujoco_compare.py [--states 20] [--seed 0] [--steps 20000]

Prints (1) the relative error of the joint accelerations theta_ddot of MuJoCo against
:func:`rrr3_gym.dynamics.forward_dynamics` (paper Eqs. 5-8) at seeded random states near the
paper's path, with and without in-plane gravity, for MuJoCo's own soft-closure ``qacc`` and
for the rigid-loop limit of MuJoCo's quantities; (2) the max platform pose difference over
1 s runs of MuJoCo (``mj_step``, RK4, 1 ms) and :class:`rrr3_gym.simulator.Simulator`
(RK4, 1 ms) under the same torques, plus MuJoCo's closure gap and energy drift; (3) the
same numbers for a MuJoCo robot whose platform is 10% heavier, to show the check can fail;
(4) MuJoCo's ``mj_step`` rate. The model and its solver settings are in
:mod:`rrr3_gym.validation.mujoco_model`. ``mujoco_step_rate`` is imported by the benchmark.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from rrr3_gym.params import RRR3Params
from rrr3_gym.validation import mujoco_model as mm

FREE_RUN_RATES = (0.6, -0.4, 0.3)
"""Initial joint rates [rad/s] of the zero-torque (energy-conserving) comparison run."""


def mujoco_step_rate(p: RRR3Params | None = None, n_steps: int = 20000, **options) -> float:
    """``mj_step`` calls per second [1/s] for the single 3-RRR MuJoCo model (default: RK4,
    dt = 1 ms, the settings of :func:`~rrr3_gym.validation.mujoco_model.build_mjcf`), timed
    over ``n_steps`` steps under a constant torque from the paper's start pose."""
    p = RRR3Params() if p is None else p
    if not (isinstance(n_steps, int) and n_steps > 0):
        raise ValueError(f"n_steps must be a positive int, got {n_steps!r}")
    model = mm.make_model(p, **options)
    data = mujoco.MjData(model)
    pose = np.asarray(mm.PAPER_START_POSE)
    mm.set_state(model, data, p, mm.inverse_kinematics(p, pose), np.zeros(3), pose)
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

    states = mm.paper_region_states(p, n_states, seed)
    ours = forward_dynamics(p, states["theta"], states["theta_dot"], states["tau"], states["pose"])
    heavy = p.replace(masses=p.masses * [1, 1, 1, 1, 1, 1, 1.1])
    out = {}
    for closure in ("soft", "rigid"):
        err = mm.relative_errors(mm.mujoco_accelerations(p, states, closure=closure), ours)
        out[f"{closure}_max"], out[f"{closure}_median"] = float(err.max()), float(np.median(err))
        wrong = mm.relative_errors(
            mm.mujoco_accelerations(p, states, closure=closure, model_params=heavy), ours
        )
        out[f"{closure}_heavy_platform_min"] = float(wrong.min())
    return out


def trajectory_agreement(p: RRR3Params, torque, theta_dot0=(0.0, 0.0, 0.0)) -> dict[str, float]:
    """Max pose difference over 1 s (MuJoCo vs Simulator), MuJoCo's closure gap and
    relative energy drift (NaN when the run starts with no energy), and the pose difference
    with a 10% heavier MuJoCo platform."""
    ours = mm.our_trajectory(p, torque, theta_dot0=theta_dot0)
    run = mm.mujoco_trajectory(p, torque, theta_dot0=theta_dot0)
    heavy = p.replace(masses=p.masses * [1, 1, 1, 1, 1, 1, 1.1])
    wrong = mm.mujoco_trajectory(p, torque, theta_dot0=theta_dot0, model_params=heavy)
    position, orientation = mm.max_pose_difference(run["pose"], ours)
    energy = run["energy"]
    return {
        "position_m": position,
        "orientation_rad": orientation,
        "closure_gap_m": float(run["closure_gap"].max()),
        "energy_drift_rel": (
            float(np.abs(energy - energy[0]).max() / energy[0]) if energy[0] > 0 else np.nan
        ),
        "heavy_platform_position_m": mm.max_pose_difference(wrong["pose"], ours)[0],
        "travel_m": float(np.linalg.norm(np.ptp(ours[:, :2], axis=0))),
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--states", type=int, default=20, help="random states per gravity case")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random states")
    parser.add_argument("--steps", type=int, default=20000, help="mj_step calls to time")
    args = parser.parse_args(argv)

    print(f"MuJoCo {mujoco.__version__}; model settings:")
    print(
        f"  RK4, timestep 1 ms, Newton solver, tolerance 1e-12, 100 iterations, "
        f"solref {mm.DEFAULT_SOLREF}, solimp {mm.DEFAULT_SOLIMP}, contacts off"
    )
    results: dict = {"accelerations": {}, "trajectories": {}}
    print(f"\nJoint accelerations, {args.states} states (seed {args.seed}): relative error")
    for gravity in ((0.0, 0.0), (0.0, -9.81)):
        p = RRR3Params(gravity=np.array(gravity))
        acc = acceleration_agreement(p, args.states, args.seed)
        results["accelerations"][gravity] = acc
        print(
            f"  gravity {gravity}: MuJoCo qacc (soft) max {acc['soft_max']:.2e} "
            f"(median {acc['soft_median']:.2e}); rigid limit max {acc['rigid_max']:.2e}; "
            f"with a 10% heavier platform >= {acc['soft_heavy_platform_min']:.2e}"
        )
    p = RRR3Params()
    print("\n1 s runs from the paper's start pose (MuJoCo mj_step vs Simulator, both RK4 1 ms)")
    runs = {
        "torque 2 sin(3t + 2 pi i/3) + c, from rest": (mm.probe_torque, (0.0, 0.0, 0.0)),
        f"zero torque, theta_dot0 = {FREE_RUN_RATES}": (lambda t: np.zeros(3), FREE_RUN_RATES),
    }
    for name, (torque, rates) in runs.items():
        tr = trajectory_agreement(p, torque, rates)
        results["trajectories"][name] = tr
        print(
            f"  {name}: travel {tr['travel_m']:.3f} m; max |dP| {tr['position_m']:.2e} m, "
            f"|dphi| {tr['orientation_rad']:.2e} rad; closure gap {tr['closure_gap_m']:.1e} m; "
            f"energy drift {tr['energy_drift_rel']:.1e} (free run only); 10% heavier platform: "
            f"|dP| {tr['heavy_platform_position_m']:.2e} m"
        )
    rate = mujoco_step_rate(p, args.steps)
    results["mujoco_steps_per_s"] = rate
    print(
        f"\nMuJoCo mj_step rate (single model, RK4, dt 1 ms, {args.steps} steps): "
        f"{rate:,.0f} steps/s"
    )
    return results


if __name__ == "__main__":
    main()
