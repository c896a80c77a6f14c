"""Headroom of each task's reward: the return and RMS position error of a perfect tracker,
of the best classical controller and of the best learned policy, per task id.

    python scripts/headroom.py                      # every base's ideal and realistic id, shipped models
    python scripts/headroom.py --env-ids RRR3TrackAFCAIL-v0 --runs runs/ppo_* --out results/headroom

Writes ``<out>.md`` and ``<out>.json`` (:mod:`agents.headroom` defines every number) and
prints the Markdown.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # runnable from a checkout without installing
    sys.path.insert(0, str(ROOT))

from agents.headroom import TASK_IDS, headroom, headroom_markdown  # noqa: E402
from agents.policy import PRETRAINED  # noqa: E402
from rrr3_gym._cli import parse_args, write_json  # noqa: E402


@dataclass
class Args:
    env_ids: tuple[str, ...] = TASK_IDS
    """registered task ids to measure (default: each base controller's ideal and realistic id, agents.headroom.task_ids())"""
    runs: tuple[str, ...] = tuple(str(m.parent) for m in sorted(PRETRAINED.glob("*/*/model.zip")))
    """run folders of learned policies, each joining the task it was trained in (default: the shipped models, agents/pretrained/<algo>/<env id>)"""
    episodes: int = 10
    """seeded episodes per policy"""
    seed: int = 1000
    """seed of the first episode"""
    out: str = "results/headroom"
    """output path without suffix: writes OUT.md and OUT.json"""
    check: bool = True
    """drive each env with the perfect tracker's torque and report its errors and return"""


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(Args, argv, description=__doc__.split("\n\n")[0])
    start = time.perf_counter()
    data = headroom(args.env_ids, args.runs, n_episodes=args.episodes, seed=args.seed,
                    check=args.check)  # fmt: skip
    data["meta"]["command"] = "python scripts/headroom.py " + " ".join(
        sys.argv[1:] if argv is None else argv
    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    text = headroom_markdown(data)
    out.with_suffix(".md").write_text(text)
    write_json(out.with_suffix(".json"), data)
    print(text)
    print(f"wrote {out.with_suffix('.md')} and {out.with_suffix('.json')} "
          f"in {time.perf_counter() - start:.0f} s")  # fmt: skip
    return data


if __name__ == "__main__":
    main()
