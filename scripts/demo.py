"""The main job on its embedded default (``make demo``): every classical controller and the
shipped PPO residuals on the ideal task and on the realistic one, where the methods part
ways.

    python scripts/demo.py                 # 5 seeded episodes per policy and task
    python scripts/demo.py --episodes 10   # the leaderboards' count

Ideal: the paper's robot, sensors and actuators, under the paper's disturbance
(``RRR3Track<Base>-v0``). Realistic: a robot drawn per episode (masses, links, friction,
latency, torque limit) with noisy, quantized, delayed sensing (``RRR3Track<Base>Realistic-v0``).
Each policy runs the same seeded episodes through SB3's ``evaluate_policy``
(``agents.evaluation.evaluate``); the RMS Cartesian position error is measured at the 1 ms
physics rate, its spread is over the episodes.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # runnable from a checkout without installing
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from agents.evaluation import (  # noqa: E402
    ZeroResidualPolicy,
    baselines,
    evaluate,
    in_task,
    task_config,
)
from agents.policy import load_policy, pretrained  # noqa: E402
from rrr3_gym import REALISTIC_TASKS, TASKS  # noqa: E402

TASK_IDS = {"ideal": TASKS, "realistic": REALISTIC_TASKS}
"""The two tasks: per base controller, the registered id each policy acts in."""

SHIPPED = (
    ("ppo", "RRR3TrackAFCAIL-v0"),
    ("ppo", "RRR3TrackAFCAILRealistic-v0"),
    ("ppo", "RRR3TrackAFCRealistic-v0"),
)
"""The shipped residual policies shown: (algo, the id each was trained on)."""

NEXT = """next:
  make test                    the fast test tier; make test-all runs every test
  make reproduce               the paper's figures and claims (results/claims.md)
  python train.py --algo ppo --env-id RRR3TrackAFCAILRealistic-v0 --seed 1 --out runs/mine
  python scripts/demo.py --episodes 10
  python scripts/leaderboard.py runs --out leaderboard     # your runs beside the baselines"""


def policies() -> list[tuple[str, str, object, str, object]]:
    """(name, trained on, policy, its base controller, the EnvConfig it was trained in (None:
    a baseline)) of every row."""
    rows: list[tuple[str, str, object, str, object]] = [
        (base.upper(), "-", ZeroResidualPolicy(), base, None) for base in baselines()
    ]
    for algo, env_id in SHIPPED:
        policy = load_policy(pretrained(algo, env_id))
        base = policy.config.action.controller
        rows.append((f"{algo.upper()} residual on {str(base).upper()}", env_id, policy, base,
                     policy.config))  # fmt: skip
    return rows


def row_config(task: str, base: str, trained):
    """A row's configuration on ``task``: the registered id of its base there (a realistic
    id's options of its law too), acted in with a learned policy's action units."""
    config = task_config(TASK_IDS[task][base])
    return config if trained is None else in_task(config, trained)


def run(n_episodes: int, seed: int) -> dict[str, list[dict]]:
    """``{task: [row, ...]}``: per policy its RMS position error [mm] per episode."""
    table: dict[str, list[dict]] = {}
    rows = policies()  # the shipped models load once, for both tasks
    for task in TASK_IDS:
        table[task] = []
        for name, trained_on, policy, base, trained in rows:
            config = row_config(task, base, trained)
            result = evaluate(policy, config, n_episodes=n_episodes, seed=seed)
            s = result.summary()
            table[task].append(
                {
                    "name": name,
                    "trained_on": trained_on,
                    "rms_mm": np.asarray(s["per_episode"]["rms_position_error_mm"]),
                    "reward": s["reward_mean"],
                    "failures": s["failures"],
                }
            )
    return table


def report(table: dict[str, list[dict]], n_episodes: int, seed: int) -> str:
    ids = TASK_IDS
    lines = []
    for task, rows in table.items():
        example = ids[task]["afcail"]
        lines += [
            f"{task} task ({example} and its siblings), {n_episodes} episodes, seeds "
            f"{seed}..{seed + n_episodes - 1}:",
            f"  {'policy':<22s} {'trained on':<28s} {'RMS position error [mm]':>26s}"
            f"  {'reward':>7s}  failed",
        ]
        best = min(np.nanmean(r["rms_mm"]) for r in rows)
        for r in rows:
            rms = r["rms_mm"]
            cell = f"{np.nanmean(rms):6.2f} ± {np.nanstd(rms):4.2f} [{np.nanmin(rms):.2f}, {np.nanmax(rms):.2f}]"
            mark = " *" if np.nanmean(rms) == best else "  "
            lines.append(
                f"  {r['name']:<22s} {r['trained_on']:<28s} {cell:>26s}{mark}"
                f"{r['reward']:7.1f}  {r['failures']}"
            )
        lines.append("")
    lines.append("mean ± std over the episodes [min, max]; * the lowest mean")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--episodes", type=int, default=5, help="seeded episodes per policy and task"
    )
    parser.add_argument("--seed", type=int, default=1000, help="seed of the first episode")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    import torch

    # batches of a few robots through a 64-unit MLP: a second thread only adds its
    # hand-over (measured 13 ms per layer call with 2 threads on a loaded 2-core machine)
    torch.set_num_threads(1)
    start = time.perf_counter()
    table = run(args.episodes, args.seed)
    print(report(table, args.episodes, args.seed))
    print(f"\nevaluated in {time.perf_counter() - start:.1f} s\n")
    print(NEXT)
    return table


if __name__ == "__main__":
    main()
