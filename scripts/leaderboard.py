"""Leaderboard: every scripted baseline and every trained policy on a suite of scenarios,
with rliable's statistics over training seeds (agents.leaderboard).

    python scripts/leaderboard.py                        # the run folders under runs/
    python scripts/leaderboard.py runs/ppo_s* agents/pretrained/*/* --out leaderboard
    python scripts/leaderboard.py runs --scenarios paper random --episodes 3
    python scripts/leaderboard.py leaderboard/RRR3TrackAFCAIL-v0/trained leaderboard/brax/ppo-afcail \
        --task RRR3TrackAFCAIL-v0                        # SB3 and brax runs (train_brax.py)
    python scripts/leaderboard.py --list-scenarios       # the scenario suite, as Markdown
    python scripts/leaderboard.py --relabel leaderboard/RRR3TrackAFCAIL-v0   # no evaluation

Writes OUT/leaderboard.md, OUT/leaderboard.json, OUT/performance_profile.png,
OUT/probability_of_improvement.png and OUT/learning_curves.png.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import tyro

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # runnable from a checkout without installing
    sys.path.insert(0, str(ROOT))

from agents.evaluation import baselines as registered_baselines  # noqa: E402
from agents.leaderboard import (  # noqa: E402
    DEFAULT_SUITE,
    build_leaderboard,
    relabel_board,
    scenarios_markdown,
    write_leaderboard,
)
from rrr3_gym._cli import parse_args  # noqa: E402


@dataclass
class Args:
    runs: tyro.conf.Positional[tuple[str, ...]] = ("runs",)
    """run folders of train.py or scripts/train_brax.py (brax_run.json; of the --task), or folders searched recursively for them; several may be given (none found: the baselines alone)"""
    out: str = "leaderboard"
    """folder for leaderboard.md, leaderboard.json and the figures"""
    scenarios: tuple[str, ...] = DEFAULT_SUITE
    """scenario names (agents.leaderboard.SCENARIOS): the paper's, the held-out disturbances, 'random' episodes, the 'realistic' and 'harsh' robots"""
    baselines: tuple[str, ...] = registered_baselines()
    """scripted baselines: registered controllers with a zero residual (default: every registered one, agents.evaluation.baselines(); must include afcail, the reference)"""
    safety_filtered: tuple[str, ...] = ()
    """registered laws that also join as baselines behind rrr3_gym.safety.SafetyFilter at the --task's torque and joint-speed limits (rows <law>_safety_filter; a safe --task only, e.g. afc afcail)"""
    task: str = "RRR3Track-v0"
    """registered task the baselines act in (its kwargs, their controller replaced), e.g. a realistic one"""
    episodes: int = 10
    """seeded evaluation episodes per run and scenario (seeds seed + i)"""
    seed: int = 1000
    """seed of the first evaluation episode"""
    reps: int = 2000
    """bootstrap resamplings of the 95 % confidence intervals (rliable); the committed
    leaderboards used 2000 (with 5 runs, 50,000 moved one realistic CI bound by 7 % of its
    width and left the others unchanged)"""
    threshold: float = 0.5
    """time to threshold: until the evaluation RMS error is <= threshold x AFCAIL's"""
    torch_threads: int = 1
    """torch CPU threads of the policies' forward passes (1: the networks are small; on a loaded machine more threads make each step ~8x slower)"""
    list_scenarios: bool = False
    """print the scenario suite (every name of agents.leaderboard.SCENARIOS, its kwargs) as Markdown and exit"""
    relabel: str | None = None
    """a written board's folder: set learned_nothing on its entries from its leaderboard.json and run folders, drop those that learned nothing, rewrite its files (evaluates nothing)"""


def main(args: Args) -> dict | None:
    if args.list_scenarios:
        print(scenarios_markdown(), end="")
        return None
    if args.relabel is not None:
        import json

        board = relabel_board(json.loads((Path(args.relabel) / "leaderboard.json").read_text()))
        write_leaderboard(board, args.relabel)
        return board
    import torch

    from rrr3_gym._validate import is_int
    from rrr3_gym.errors import InvalidInputError

    if not is_int(args.torch_threads) or args.torch_threads < 1:
        raise InvalidInputError(
            f"--torch-threads must be a positive int, got {args.torch_threads!r}"
        )
    torch.set_num_threads(args.torch_threads)
    start = time.perf_counter()
    runs = [r for r in args.runs if Path(r).exists() or r != "runs"]  # no runs/ yet: baselines
    board = build_leaderboard(runs, tuple(args.scenarios), baselines=tuple(args.baselines), baseline_task=args.task,
                              n_episodes=args.episodes, seed=args.seed, reps=args.reps,
                              threshold=args.threshold,
                              safety_filtered=tuple(args.safety_filtered))  # fmt: skip
    paths = write_leaderboard(board, args.out)
    print((Path(args.out) / "leaderboard.md").read_text())
    print(f"{len(board['policies'])} policies x {len(args.scenarios)} scenarios in "
          f"{time.perf_counter() - start:.0f} s; wrote " + ", ".join(str(p) for p in paths))  # fmt: skip
    return board


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__.split("\n\n")[0]))
