"""CPU time (time.process_time) per robot and physics step of the native vector env: N = 256
on one core (parallel=False), AFCAIL ideal, PID ideal, AFCAIL realistic with randomization.

CPU time, not wall-clock, so that a shared machine's waits do not count. A/B of two builds:
run it alternately with PYTHONPATH pointing at each checkout (numba caches each by file hash):

    PYTHONPATH=../before python scripts/cpu_per_step.py before
    PYTHONPATH=. python scripts/cpu_per_step.py after
"""

import json
import sys
import time

import gymnasium as gym
import numpy as np

import rrr3_gym  # noqa: F401  (registers the ids)


def cpu_ns(n, steps, **kw):
    env = gym.make_vec(
        "RRR3Track-v0", num_envs=n, vectorization_mode="vector_entry_point", parallel=False, **kw
    )
    env.reset(seed=0)
    a = np.zeros((n, 3))
    for _ in range(5):
        env.step(a)
    best = 1e9
    for _ in range(3):
        t0 = time.process_time()
        for _ in range(steps):
            env.step(a)
        best = min(best, (time.process_time() - t0) / (steps * n * 10) * 1e9)
    return best


res = {"tag": sys.argv[1] if len(sys.argv) > 1 else "this build"}
res["afcail"] = cpu_ns(256, 100, controller="afcail")
res["pid"] = cpu_ns(256, 100, controller="pid")
res["real"] = cpu_ns(256, 60, controller="afcail", realism="realistic", randomize=True)
print(
    json.dumps({k: (round(v, 1) if isinstance(v, float) else v) for k, v in res.items()}),
    flush=True,
)
