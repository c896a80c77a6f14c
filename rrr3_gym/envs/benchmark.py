"""Env steps per second of ``RRR3Track-v0`` beside Gymnasium's Reacher-v5 (MuJoCo), in one run.

    python -m rrr3_gym.envs.benchmark [--repeats 3] [--num-envs 1024]

Rows (median of the repeats; machines shared with other jobs are noisy, so compare the rows
of one run): Reacher-v5 through ``gym.make`` (the yardstick); ``RRR3Track-v0`` through
``gym.make`` in torque mode and as a residual on each base controller (one agent step =
10 physics steps, each with a measurement, a controller update and an RK4 step); the native
vector env at N robots (serial, threads, and ``parallel=None``). Reacher-v5 imports
``imageio`` only to render; when it is not installed a stub module stands in, so the
yardstick can still be timed.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import types

import numpy as np


def env_rate(env_id: str, n_steps: int, **kwargs) -> float:
    """Steps/s of ``gym.make(env_id, **kwargs)`` (wrappers included, resets included)
    under seeded random actions (zero actions for RRR3Track-v0 with a base controller)."""
    import gymnasium as gym

    import rrr3_gym  # noqa: F401

    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    zero = kwargs.get("controller") is not None
    actions = [env.action_space.sample() * (0.0 if zero else 1.0) for _ in range(n_steps)]
    for a in actions[:100]:  # compile / warm up
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    start = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return n_steps / (time.perf_counter() - start)


def vector_env_rate(num_envs: int, n_steps: int, **kwargs) -> float:
    """Env-steps/s (robots x steps per second) of the native vector env, zero residual."""
    import gymnasium as gym

    import rrr3_gym  # noqa: F401

    env = gym.make_vec(
        "RRR3Track-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs
    )
    env.reset(seed=0)
    actions = np.zeros((num_envs, 3))
    for _ in range(8):  # compile, and let parallel=None probe
        env.step(actions)
    start = time.perf_counter()
    for _ in range(n_steps):
        env.step(actions)
    return num_envs * n_steps / (time.perf_counter() - start)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--num-envs", type=int, default=1024)
    parser.add_argument("--steps", type=int, default=3000, help="single-env steps per repeat")
    args = parser.parse_args(argv)
    try:
        import imageio  # noqa: F401
    except ImportError:
        sys.modules["imageio"] = types.ModuleType("imageio")  # Reacher renders with it only
    rows: dict[str, list[float]] = {}
    n_vec = max(2, 20000 // args.num_envs)
    for _ in range(args.repeats):
        rows.setdefault("Reacher-v5 (MuJoCo)", []).append(env_rate("Reacher-v5", args.steps))
        for controller in (None, "pid", "afcail"):
            kw = {"controller": controller, "disturbance": "paper" if controller else "none"}
            rows.setdefault(f"RRR3Track-v0 controller={controller}", []).append(
                env_rate("RRR3Track-v0", args.steps, **kw)
            )
        for parallel in (False, True, None):
            rows.setdefault(f"vector N={args.num_envs} afcail parallel={parallel}", []).append(
                vector_env_rate(args.num_envs, n_vec, controller="afcail", parallel=parallel)
            )
    reacher = statistics.median(rows["Reacher-v5 (MuJoCo)"])
    print(f"{'':44s} {'env-steps/s':>12s} {'x Reacher':>10s}")
    for name, rates in rows.items():
        rate = statistics.median(rates)
        print(f"{name:44s} {rate:12.0f} {rate / reacher:10.2f}")


if __name__ == "__main__":
    main()
