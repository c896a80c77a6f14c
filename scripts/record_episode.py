"""Record one episode as an animated GIF: the base controller alone beside a trained
residual policy, in the policy's own task (e.g. a realistic one).

    python scripts/record_episode.py                          # agents/pretrained -> episode.gif
    python scripts/record_episode.py --run runs/sac_residual --out sac.gif --every 2

Both robots run the same seeded episode of ``gym.make("RRR3Track-v0", **policy.env_kwargs,
render_mode="rgb_array")``; the left one with a zero residual (the base controller alone),
the right one with the policy's actions. Frames of every ``--every``-th agent step, side by
side, written with imageio (GIF at the episode's real time unless --fps says otherwise).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # runnable from a checkout without installing
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from rrr3_gym._cli import parse_args  # noqa: E402
from rrr3_gym.errors import InvalidInputError  # noqa: E402


@dataclass
class Args:
    run: str = str(ROOT / "agents" / "pretrained")
    """run folder of the residual policy (train.py's; default: the shipped one)"""
    out: str = "episode.gif"
    """the GIF to write"""
    seed: int = 1000
    """seed of the episode"""
    steps: int | None = None
    """agent steps to record (None: the whole episode, 500 = 5 s)"""
    every: int = 5
    """record every this many agent steps (5: 20 frames per second of simulated time)"""
    fps: float | None = None
    """frames per second of the GIF (None: real time, 1 / (every x agent step))"""


def _captioned(images, captions) -> np.ndarray:
    """The frames side by side, each with its caption at the bottom left."""
    from PIL import Image, ImageDraw

    out = []
    for image, caption in zip(images, captions):
        picture = Image.fromarray(image)
        draw = ImageDraw.Draw(picture)
        draw.text((10, picture.height - 24), caption, fill=(0, 0, 0))
        out.append(np.asarray(picture))
    return np.concatenate(out, axis=1)


def record(args: Args) -> dict:
    """Run the two episodes, write the GIF; returns its frame count and shape."""
    import gymnasium as gym
    import imageio.v2 as imageio

    import rrr3_gym  # noqa: F401
    from agents import load_policy

    for name in ("every", "steps"):
        value = getattr(args, name)
        if value is not None and (not isinstance(value, int) or value < 1):
            raise InvalidInputError(f"--{name} must be a positive int, got {value!r}")
    policy = load_policy(args.run)
    if policy.env_kwargs.get("controller") is None:
        raise InvalidInputError(f"--run {args.run!r} is a policy without a base controller; "
                                "the recording compares a residual with its base alone")  # fmt: skip
    envs = [gym.make("RRR3Track-v0", **policy.env_kwargs, render_mode="rgb_array") for _ in (0, 1)]
    obs = [env.reset(seed=args.seed)[0] for env in envs]
    base = policy.env_kwargs["controller"].upper()
    captions = (f"{base} alone", f"{base} + {policy.algo.upper()} residual")
    frames, done, k = [], [False, False], 0
    while not all(done) and (args.steps is None or k < args.steps):
        if k % args.every == 0:
            frames.append(_captioned([env.render() for env in envs], captions))
        actions = [np.zeros(3, np.float32), policy.predict(obs[1], deterministic=True)[0]]
        for i, env in enumerate(envs):
            if not done[i]:
                obs[i], _, terminated, truncated, _ = env.step(actions[i])
                done[i] = terminated or truncated
        k += 1
    fps = args.fps or envs[0].metadata["render_fps"] / args.every  # render_fps: agent rate
    imageio.mimsave(args.out, frames, duration=1000.0 / fps, loop=0)
    for env in envs:
        env.close()
    return {"frames": len(frames), "shape": frames[0].shape, "fps": fps}


if __name__ == "__main__":
    start = time.perf_counter()
    info = record(parse_args(Args, description=__doc__.split("\n\n")[0]))
    print(f"wrote {info['frames']} frames {info['shape']} at {info['fps']:.0f} fps in "
          f"{time.perf_counter() - start:.0f} s")  # fmt: skip
