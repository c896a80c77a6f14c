"""The main job's embedded default: the paper's scenario (pulsating path, 15 sin t Nm on
every joint, 5 s) under PID, AFC and AFCAIL, printing the tracking errors.

    python scripts/demo.py
"""

from __future__ import annotations

import time

import numpy as np

from controllers import AFC, AFCAIL, PID
from rrr3_gym import RRR3Params
from rrr3_gym.closed_loop import run_closed_loop, summarize


def main() -> None:
    p = RRR3Params()
    print("rrr3-gym: paper scenario, 5 s, disturbance 15 sin(t) Nm on each joint, RK4 at 1 ms\n")
    print(
        f"{'controller':<10s} {'RMS pos [mm]':>13s} {'peak pos [mm]':>14s} {'RMS phi [mrad]':>15s} {'RMS joint [mrad]':>17s} {'peak |tau| [Nm]':>16s}"
    )
    start = time.perf_counter()
    for name, ctrl in (("PID", PID()), ("AFC", AFC()), ("AFCAIL", AFCAIL())):
        s = summarize(run_closed_loop(p, ctrl, "paper", "paper", duration=5.0))
        print(
            f"{name:<10s} {1e3 * s['rms_position_error']:>13.2f} "
            f"{1e3 * s['peak_position_error']:>14.2f} {1e3 * s['rms_orientation_error']:>15.2f} "
            f"{1e3 * s['rms_joint_error']:>17.2f} {np.max(s['peak_torque_per_joint']):>16.1f}"
        )
    print(f"\n3 closed-loop runs of 5000 steps in {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
