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
:mod:`rrr3_gym.validation.mujoco_model`, with the comparisons this script prints.
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np

from rrr3_gym.params import RRR3Params
from rrr3_gym.validation import agreement as ag
from rrr3_gym.validation import mujoco_model as mm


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
        acc = ag.acceleration_agreement(p, args.states, args.seed)
        results["accelerations"][gravity] = acc
        print(
            f"  gravity {gravity}: MuJoCo qacc (soft) max {acc['soft_max']:.2e} "
            f"(median {acc['soft_median']:.2e}); rigid limit max {acc['rigid_max']:.2e}; "
            f"with a 10% heavier platform >= {acc['soft_heavy_platform_min']:.2e}"
        )
    p = RRR3Params()
    print("\n1 s runs from the paper's start pose (MuJoCo mj_step vs Simulator, both RK4 1 ms)")
    runs = {
        "torque 2 sin(3t + 2 pi i/3) + c, from rest": (ag.probe_torque, (0.0, 0.0, 0.0)),
        f"zero torque, theta_dot0 = {ag.FREE_RUN_RATES}": (
            lambda t: np.zeros(3),
            ag.FREE_RUN_RATES,
        ),
    }
    for name, (torque, rates) in runs.items():
        tr = ag.trajectory_agreement(p, torque, rates)
        results["trajectories"][name] = tr
        print(
            f"  {name}: travel {tr['travel_m']:.3f} m; max |dP| {tr['position_m']:.2e} m, "
            f"|dphi| {tr['orientation_rad']:.2e} rad; closure gap {tr['closure_gap_m']:.1e} m; "
            f"energy drift {tr['energy_drift_rel']:.1e} (free run only); 10% heavier platform: "
            f"|dP| {tr['heavy_platform_position_m']:.2e} m"
        )
    rate = ag.mujoco_step_rate(p, args.steps)
    results["mujoco_steps_per_s"] = rate
    print(
        f"\nMuJoCo mj_step rate (single model, RK4, dt 1 ms, {args.steps} steps): "
        f"{rate:,.0f} steps/s"
    )
    return results


if __name__ == "__main__":
    main()
