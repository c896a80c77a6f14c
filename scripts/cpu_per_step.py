"""CPU time (time.process_time) per robot and physics step of the native vector env: N = 256
on one core (parallel=False), AFCAIL ideal, PID ideal, AFCAIL realistic with randomization,
alternating between the three (a round of each, ``--rounds`` times; the best round of each
is kept), so that a drift of the machine's speed falls on all three alike.

CPU time, not wall-clock, so that a shared machine's waits do not count. A/B of two builds:
run it alternately with PYTHONPATH pointing at each checkout (numba caches each by file hash):

    PYTHONPATH=../before python scripts/cpu_per_step.py before
    PYTHONPATH=. python scripts/cpu_per_step.py after

``--constraints`` adds a fourth case, AFCAIL ideal with every constraint term on (the safe
ids' limits): the cost of the per-step safety quantities against the first case.
"""

import argparse
import json
import time

import gymnasium as gym
import numpy as np

import rrr3_gym  # registers the ids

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
    ap.add_argument("--rounds", type=int, default=3, help="rounds of the cases (default 3)")
    ap.add_argument(
        "--constraints",
        action="store_true",
        help="also AFCAIL ideal with the safe ids' constraints on",
    )
    args = ap.parse_args()
    if args.rounds < 1:
        ap.error(f"--rounds must be >= 1, got {args.rounds}")
    cases = dict(CASES)
    if args.constraints:
        safe = dict(controller="afcail", constraints=rrr3_gym.SAFE_CONSTRAINTS_KWARGS)
        cases["afcail_safe"] = (100, safe)
    envs = {name: make(kw) for name, (_, kw) in cases.items()}
    best = dict.fromkeys(cases, float("inf"))
    for _ in range(args.rounds):
        for name, (steps, _) in cases.items():
            best[name] = min(best[name], round_ns(*envs[name], steps))
    res = {"tag": args.tag, **{k: round(v, 1) for k, v in best.items()}}
    res["real/afcail"] = round(best["afcail"] / best["real"], 3)  # the rate ratio
    if args.constraints:
        res["safe/afcail"] = round(best["afcail_safe"] / best["afcail"], 3)  # the cost ratio
    print(json.dumps(res), flush=True)


if __name__ == "__main__":
    main()
