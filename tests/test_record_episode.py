"""scripts/record_episode.py: the GIF of the base controller beside the residual policy."""

from __future__ import annotations

import imageio.v2 as imageio
import numpy as np
from conftest import load_script

record_episode = load_script("scripts/record_episode.py")


def test_gif_of_the_shipped_policy_beside_afcail(tmp_path):
    out = tmp_path / "episode.gif"
    info = record_episode.record(record_episode.Args(out=str(out), steps=30, every=10))
    assert info["frames"] == 3 and info["fps"] == 10.0  # agent steps 0, 10, 20 at 100 Hz
    frames = imageio.mimread(out)
    assert len(frames) == 3
    height, width = frames[0].shape[:2]
    assert width == 2 * height  # two square renders side by side
    picture = frames[-1][: height - 30]  # above the captions
    left, right = picture[:, : width // 2], picture[:, width // 2 :]
    assert not np.array_equal(left, right)  # the residual moved the right robot differently
