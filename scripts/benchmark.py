"""Speed benchmark: rrr3_gym's physics beside Gymnasium's own environments, in one run.

    python scripts/benchmark.py [--quick]

Prints one table (median of several repeats; these machines are shared and noisy, so
compare the rows of one run, not numbers across runs):

- Pendulum-v1 and Reacher-v5 (MuJoCo) env steps/s: the yardsticks;
- MuJoCo ``mj_step`` of the same 3-RRR (scripts/mujoco_compare.py): what a user would
  otherwise pick;
- one RK4 physics step of one robot through ``Simulator.step`` (target <= 10 us);
- one RK4 step per robot in batches of N = 1, 16, 256, 1024 (target <= 1 us per robot at
  N = 1024), serial and split over the numba threads.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from rrr3_gym import RRR3Params  # noqa: E402
from rrr3_gym.simulator import Simulator  # noqa: E402

START = np.array([0.5, 0.3, -np.pi / 2])


def _median_rate(fn, repeats: int) -> float:
    return statistics.median(fn() for _ in range(repeats))


def gym_env_rate(env_id: str, n_steps: int) -> float:
    """Steps/s of a Gymnasium env under random actions (resets included)."""
    import gymnasium as gym

    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(n_steps)]
    start = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    rate = n_steps / (time.perf_counter() - start)
    env.close()
    return rate


def simulator_rate(num_robots: int | None, n_steps: int, parallel: bool | None = None) -> float:
    """Robot-steps/s of Simulator.step (one RK4 step of dt = 1 ms per call), from the
    paper's start pose under small random torques (so no robot reaches a singularity)."""
    n = 1 if num_robots is None else num_robots
    sim = Simulator(RRR3Params(), num_robots=num_robots, parallel=parallel)
    rng = np.random.default_rng(0)
    poses = START + rng.uniform(-0.02, 0.02, (n, 3))
    tau = rng.normal(0.0, 0.3, (n, 3))
    if num_robots is None:
        poses, tau = poses[0], tau[0]
    sim.reset(pose=poses)
    sim.step(tau)  # compile / warm up
    elapsed = 0.0
    done = 0
    while done < n_steps:  # chunks of <= 0.5 s simulated, then back to the start (untimed)
        chunk = min(500, n_steps - done)
        sim.reset(pose=poses)
        start = time.perf_counter()
        for _ in range(chunk):
            sim.step(tau)
        elapsed += time.perf_counter() - start
        done += chunk
    return n * n_steps / elapsed


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats (a smoke run)")
    args = ap.parse_args(argv)
    reps = 1 if args.quick else 5
    scale = 0.1 if args.quick else 1.0
    rows: list[tuple[str, float, str]] = []

    def add(name, rate, unit="steps/s"):
        rows.append((name, rate, unit))
        print(f"{name:<48s} {rate:>14,.0f} {unit}", flush=True)

    add(
        "Pendulum-v1 env.step",
        _median_rate(lambda: gym_env_rate("Pendulum-v1", int(20000 * scale)), reps),
    )
    try:
        add(
            "Reacher-v5 env.step (MuJoCo)",
            _median_rate(lambda: gym_env_rate("Reacher-v5", int(20000 * scale)), reps),
        )
    except Exception as exc:  # mujoco is a test extra
        print(f"Reacher-v5 unavailable: {exc}")
    try:
        from mujoco_compare import mujoco_step_rate

        add(
            "MuJoCo mj_step, same 3-RRR (RK4, 1 ms)",
            _median_rate(lambda: mujoco_step_rate(n_steps=int(20000 * scale)), reps),
        )
    except ImportError as exc:
        print(f"MuJoCo unavailable: {exc}")
    single = _median_rate(lambda: simulator_rate(None, int(20000 * scale)), reps)
    add("rrr3 Simulator.step, one robot (RK4, 1 ms)", single)
    print(f"{'':<48s} {1e6 / single:>14.2f} us per step (target <= 10)")
    for n in (1, 16, 256, 1024):
        for parallel in (False, True):
            steps = max(20, int(20000 * scale) // n)
            rate = _median_rate(lambda n=n, p=parallel, s=steps: simulator_rate(n, s, p), reps)
            label = "threads" if parallel else "serial"
            add(f"rrr3 batch N={n:<5d} {label:<8s} robot-steps/s", rate)
            if n == 1024:
                print(f"{'':<48s} {1e6 / rate:>14.2f} us per robot-step (target <= 1)")


if __name__ == "__main__":
    main()
