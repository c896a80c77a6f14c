"""CPU time (time.process_time) per robot and physics step of the native vector env: N = 256
on one core (parallel=False), AFCAIL ideal, PID ideal, AFCAIL realistic with randomization,
alternating between the three (a round of each, ``--rounds`` times; the best round of each
is kept), so that a drift of the machine's speed falls on all three alike.

CPU time, not wall-clock, so that a shared machine's waits do not count. A/B of two builds:
run it alternately with PYTHONPATH pointing at each checkout (numba caches each by file hash):

    PYTHONPATH=../before python scripts/cpu_per_step.py before
    PYTHONPATH=. python scripts/cpu_per_step.py after
"""

import argparse
import json
import time

import gymnasium as gym
import numpy as np

import rrr3_gym  # noqa: F401  (registers the ids)

N = 256
CASES = {
    "afcail": (100, dict(controller="afcail")),
    "pid": (100, dict(controller="pid")),
    "real": (60, dict(controller="afcail", realism="realistic", randomize=True)),
}
"""name: (agent steps per round, env kwargs)."""


def make(kw):
    env = gym.make_vec(
        "RRR3Track-v0", num_envs=N, vectorization_mode="vector_entry_point", parallel=False, **kw
    )
    env.reset(seed=0)
    a = np.zeros((N, 3))
    for _ in range(5):  # compiled and warm before any timing
        env.step(a)
    return env, a


def round_ns(env, a, steps) -> float:
    """[ns] CPU time per robot and physics step (``frame_skip`` per agent step) of one round."""
    t0 = time.process_time()
    for _ in range(steps):
        env.step(a)
    return (time.process_time() - t0) / (steps * N * env.frame_skip) * 1e9


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("tag", nargs="?", default="this build", help="label of this build")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of the three (default 3)")
    args = ap.parse_args()
    if args.rounds < 1:
        ap.error(f"--rounds must be >= 1, got {args.rounds}")
    envs = {name: make(kw) for name, (_, kw) in CASES.items()}
    best = dict.fromkeys(CASES, float("inf"))
    for _ in range(args.rounds):
        for name, (steps, _) in CASES.items():
            best[name] = min(best[name], round_ns(*envs[name], steps))
    res = {"tag": args.tag, **{k: round(v, 1) for k, v in best.items()}}
    res["real/afcail"] = round(best["afcail"] / best["real"], 3)  # the rate ratio
    print(json.dumps(res), flush=True)


if __name__ == "__main__":
    main()
