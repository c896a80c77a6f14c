"""agents.video / scripts/make_video.py: a short episode written as GIF and MP4, checked
frame by frame against the envs run directly."""

from __future__ import annotations

import gymnasium as gym
import imageio.v3 as iio
import numpy as np
import pytest
from conftest import ROOT, load_script

import rrr3_gym  # noqa: F401
from agents.policy import load_policy
from agents.video import LABEL_HEIGHT, record_comparison
from rrr3_gym.envs.rrr3_track import RENDER_SIZE
from rrr3_gym.errors import InvalidInputError

PRETRAINED = ROOT / "agents" / "pretrained" / "ppo" / "RRR3TrackAFCAIL-v0"
ENV_ID = "RRR3TrackAFCAIL-v0"


def _agent_rms_mm(policy, steps: int, seed: int) -> float:
    """RMS of info["tracking_error"] over ``steps`` agent steps of ENV_ID, zero action
    (policy None) or the policy's."""
    env = gym.make(ENV_ID)
    obs, _ = env.reset(seed=seed)
    errors = []
    for _ in range(steps):
        action = np.zeros(3) if policy is None else policy.predict(obs, deterministic=True)[0]
        obs, _, _, _, info = env.step(action)
        errors.append(info["tracking_error"])
    return 1e3 * float(np.sqrt(np.mean(np.square(errors))))


def test_short_gif_frames_size_and_labels(tmp_path):
    main = load_script("scripts/make_video.py").main
    out = tmp_path / "figs" / "episode.gif"
    info = main(
        ["--out", str(out), "--steps", "7", "--every", "3", "--scale", "0.5", "--seed", "3"]
    )
    # frames after steps 0, 3, 6 and the last one, 7
    assert info["frames"] == 4
    frames = iio.imread(out, index=None)
    width, height = RENDER_SIZE
    shape = (round((height + LABEL_HEIGHT) * 0.5), round(2 * width * 0.5))
    assert frames.shape[:3] == (4, *shape)
    assert info["shape"][:2] == shape
    assert info["bytes"] == out.stat().st_size > 0
    assert info["bytes"] < 4 * 60_000  # a few tens of kB per frame at this size
    assert info["fps"] == pytest.approx(100.0 / 3)  # real time: agent rate / every
    # the two halves differ (different robots' labels and errors)
    assert not np.array_equal(frames[-1][:, : shape[1] // 2], frames[-1][:, shape[1] // 2 :])
    # the labelled errors are those of the base alone and of the policy, run directly
    policy = load_policy(PRETRAINED)
    left, right = info["rms_position_error_mm"]
    assert left == pytest.approx(_agent_rms_mm(None, 7, seed=3), rel=1e-12)
    assert right == pytest.approx(_agent_rms_mm(policy, 7, seed=3), rel=1e-12)
    assert left != pytest.approx(right, rel=1e-3)
    assert info["labels"][0] == "AFCAIL alone"


def test_mp4_frame_count(tmp_path):
    out = tmp_path / "episode.mp4"
    info = record_comparison(out, run=PRETRAINED, steps=4, every=2, scale=0.3)
    frames = iio.imread(out, index=None)
    assert info["frames"] == frames.shape[0] == 3
    # libx264 needs even sides: one white pixel is padded where odd
    h, w = info["shape"][:2]
    assert frames.shape[1:3] == (h + h % 2, w + w % 2)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"out": "x.avi"}, "out must end in one of"),
        ({"env_id": "RRR3Track-v0"}, "base controller"),
        ({"env_id": "RRR3TrackPID-v0"}, "controller='afcail'.*RRR3TrackPID-v0 runs 'pid'"),
        ({"env_id": "NoSuch-v0"}, "env_id must be a registered task id"),
        ({"every": 0}, "every must be a positive int"),
        ({"steps": 2.5}, "steps must be a positive int or None"),
        ({"scale": 1.5}, r"scale must be a number in \(0, 1\]"),
        ({"fps": -1}, "fps must be None"),
    ],
)
def test_bad_input(tmp_path, kwargs, match):
    kwargs = {"out": tmp_path / "v.gif", "run": PRETRAINED, "steps": 2, **kwargs}
    with pytest.raises(InvalidInputError, match=match):
        record_comparison(**kwargs)


def test_realistic_task_same_draw_on_both_sides(tmp_path):
    """On RRR3TrackAFCAILRealistic-v0 both robots run the episode the seed draws (robot,
    friction, payload, latencies, noise key, disturbance), that of an env made directly;
    the left label's error is that env's under the zero action."""
    import json
    import shutil

    from agents.video import _episode_draw

    real_id = "RRR3TrackAFCAILRealistic-v0"
    run = tmp_path / "real"  # the shipped weights in a run folder of the realistic task
    shutil.copytree(PRETRAINED, run)
    kwargs = json.loads((run / "env_kwargs.json").read_text())
    (run / "env_kwargs.json").write_text(json.dumps({**kwargs, "realism": "realistic",
                                                     "randomize": True}))  # fmt: skip
    info = record_comparison(tmp_path / "r.gif", env_id=real_id, run=run, seed=5, steps=6,
                             every=3, scale=0.3)  # fmt: skip
    draws = {}
    for seed in (5, 6):
        env = gym.make(real_id)
        env.reset(seed=seed)
        draws[seed] = _episode_draw(env.unwrapped.core)
        if seed == 5:
            errors = [env.step(np.zeros(3))[4]["tracking_error"] for _ in range(6)]
    assert info["episode_draw"] == draws[5] != draws[6]
    assert "payload=Payload(mass=0." in draws[5]  # a drawn payload: the realistic robot
    left, right = info["rms_position_error_mm"]
    assert left == pytest.approx(1e3 * np.sqrt(np.mean(np.square(errors))), rel=1e-12)
    assert left != pytest.approx(right, rel=1e-6)
