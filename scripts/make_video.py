"""Animate one episode: the task's base controller alone beside a residual policy on it,
same seed, same disturbance, side by side (GIF or MP4).

    python scripts/make_video.py                      # AFCAIL vs the shipped policy -> docs/figures
    python scripts/make_video.py --env-id RRR3TrackAFCAILRealistic-v0 --run runs/ppo_real \\
        --out docs/figures/afcail_vs_residual_realistic.gif

:func:`agents.video.record_comparison` does the work (its docstring says what is drawn).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # runnable from a checkout without installing
    sys.path.insert(0, str(ROOT))

from agents.video import record_comparison  # noqa: E402
from rrr3_gym._cli import parse_args  # noqa: E402


@dataclass
class Args:
    env_id: str = "RRR3TrackAFCAIL-v0"
    """registered task id with a base controller (the policy's base)"""
    run: str = str(ROOT / "agents" / "pretrained" / "ppo" / "RRR3TrackAFCAIL-v0")
    """run folder of the residual policy (default: the shipped PPO on the ideal task)"""
    out: str = str(ROOT / "docs" / "figures" / "afcail_vs_residual.gif")
    """file to write: .gif or .mp4"""
    seed: int = 1000
    """seed of the episode (both robots)"""
    steps: int | None = None
    """agent steps to simulate (None: one episode of the id, 500 = 5 s)"""
    every: int = 5
    """keep every this many agent steps as a frame (5: 20 frames per simulated second)"""
    scale: float = 0.6
    """factor on the frame size in pixels, in (0, 1]"""
    fps: float | None = None
    """frames per second of the animation (None: real time)"""


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(Args, argv, description=__doc__.split("\n\n")[0])
    start = time.perf_counter()
    info = record_comparison(args.out, env_id=args.env_id, run=args.run, seed=args.seed,
                             steps=args.steps, every=args.every, scale=args.scale,
                             fps=args.fps)  # fmt: skip
    left, right = info["rms_position_error_mm"]
    print(f"wrote {info['path']}: {info['frames']} frames {info['shape'][1]}x{info['shape'][0]} "
          f"at {info['fps']:g} fps, {info['bytes'] / 1e6:.2f} MB, in "
          f"{time.perf_counter() - start:.0f} s\n"
          f"RMS position error (agent steps): {info['labels'][0]} {left:.3f} mm, "
          f"{info['labels'][1]} {right:.3f} mm")  # fmt: skip
    return info


if __name__ == "__main__":
    main()
