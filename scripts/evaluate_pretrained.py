"""Evaluate the shipped pretrained residual policy (or any run folder: PPO, SAC, TD3)
against PID, AFC and AFCAIL and print the comparison table (the paper's scenario and the
held-out disturbances).

    python scripts/evaluate_pretrained.py                 # agents/pretrained/ppo/RRR3TrackAFCAIL-v0, 10 episodes
    python scripts/evaluate_pretrained.py --run runs/ppo_residual --episodes 3
    python scripts/evaluate_pretrained.py --with runs/ppo_scratch   # and the ablation

Every policy runs through SB3's ``evaluate_policy`` in ``RRR3Track-v0`` with the same
reward (``agents.evaluation``); errors and torques are measured at the 1 ms physics rate.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # runnable from a checkout without installing
    sys.path.insert(0, str(ROOT))

from agents.evaluation import HELD_OUT_SET, comparison_report, load_runs, run_comparison  # noqa: E402
from agents.policy import load_policy, pretrained  # noqa: E402
from agents.training import write_json  # noqa: E402

PRETRAINED = pretrained()  # the shipped PPO residual on AFCAIL, ideal task


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", default=str(PRETRAINED),
                        help="run folder of the policy (default: the shipped agents/pretrained/ppo/RRR3TrackAFCAIL-v0)")  # fmt: skip
    parser.add_argument("--episodes", type=int, default=10, help="seeded episodes per policy")
    parser.add_argument("--seed", type=int, default=1000, help="seed of the first episode")
    parser.add_argument("--held-out", nargs="*", default=list(HELD_OUT_SET),
                        help="held-out disturbances to evaluate as well")  # fmt: skip
    parser.add_argument("--with", dest="others", nargs="*", default=[], metavar="RUN",
                        help="more run folders to compare (e.g. runs/ppo_scratch, the --base none ablation)")  # fmt: skip
    parser.add_argument("--json", default=None, help="also write the comparison to this file")
    args = parser.parse_args(argv)

    start = time.perf_counter()
    policy = load_policy(args.run)
    kind = "residual" if policy.config.action.base else "scratch"
    name = f"{policy.algo}_{kind}"  # ppo_residual for the shipped policy
    learned = {name: policy, **load_runs(args.others)}
    comparison, _ = run_comparison(
        learned,
        disturbance="paper",
        held_out=tuple(args.held_out),
        n_episodes=args.episodes,
        seed=args.seed,
        reference=name,
        # the baselines act in the task the policy was trained in (a realistic id's robot)
        task=policy.args.get("env_id") or "RRR3Track-v0",
    )
    trained_on = policy.args.get("env_id") or f"RRR3Track-v0 with {policy.env_kwargs}"
    print(f"policy: {args.run}  (trained on {trained_on})\n")
    print(comparison_report(comparison))
    print(f"evaluated in {time.perf_counter() - start:.1f} s")
    if args.json:
        write_json(args.json, comparison)
    return comparison


if __name__ == "__main__":
    main()
