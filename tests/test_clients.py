"""The clients users run, on this project's envs: the wrapper chain of a CleanRL-style PPO
script over a Gymnasium vector env, RecordVideo, FrameStackObservation, SB3's SubprocVecEnv
+ VecNormalize under PPO, TorchRL's GymEnv, and rl-zoo3's train, enjoy and record_video."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import rrr3_gym  # noqa: F401  (registers the ids)

ID = "RRR3TrackAFCAIL-v0"


def _actions(n: int, shape, seed=0) -> np.ndarray:
    # wider than the Box: ClipAction (and the env) clip them
    return np.random.default_rng(seed).normal(0.0, 1.5, (n, *shape)).astype(np.float32)


def _ppo_env():
    """The env thunk of CleanRL's ppo_continuous_action.py, written for Gymnasium 1.x
    (TransformObservation takes the observation space)."""
    env = gym.make(ID)
    env = gym.wrappers.RecordEpisodeStatistics(env)
    env = gym.wrappers.ClipAction(env)
    env = gym.wrappers.NormalizeObservation(env)
    env = gym.wrappers.TransformObservation(
        env, lambda obs: np.clip(obs, -10, 10), env.observation_space
    )
    env = gym.wrappers.NormalizeReward(env, gamma=0.99)
    env = gym.wrappers.TransformReward(env, lambda r: np.clip(r, -10, 10))
    return env


def test_cleanrl_style_wrapper_chain_over_a_sync_vector_env():
    """Over one 500-step episode and one step into the next: the episode statistics are
    the raw env's (summed here from a bare env fed the same actions), and the observation
    normalizer's running mean is the mean of the raw observations."""
    n, steps = 2, 501
    envs = gym.vector.SyncVectorEnv([_ppo_env for _ in range(n)])
    actions = _actions(steps, (n, 3))
    obs, _ = envs.reset(seed=1)
    episode = None
    for k, a in enumerate(actions):
        obs, rewards, term, trunc, info = envs.step(a)
        assert np.all(np.abs(obs) <= 10) and np.all(np.isfinite(rewards))
        if "episode" in info:
            assert k == 499 and trunc.all() and not term.any()
            episode = info["episode"]
    assert episode is not None
    for i in range(n):
        raw = gym.make(ID)
        raw_obs = [raw.reset(seed=1 + i)[0]]
        ret = 0.0
        for a in actions[:500, i]:
            o, r, *_ = raw.step(np.clip(a, -1, 1))
            raw_obs.append(o)
            ret += r
        assert episode["l"][i] == 500
        assert episode["r"][i] == pytest.approx(ret, rel=1e-12)
        # the normalizer saw the reset and 500 steps (the 501st step is the autoreset's
        # first observation of episode 2, the same as the first reset's: all start at rest)
        rms = envs.envs[i].get_wrapper_attr("obs_rms")
        seen = np.vstack([raw_obs, raw_obs[:1]])
        assert np.allclose(rms.mean, seen.mean(axis=0), rtol=1e-6, atol=1e-9)
    envs.close()


def test_record_video_writes_the_episode(tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    pytest.importorskip("moviepy")
    env = gym.make(ID, render_mode="rgb_array", max_episode_steps=12)
    env = gym.wrappers.RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda e: e == 0)
    env.reset(seed=0)
    done = False
    while not done:
        *_, term, trunc, _ = env.step(np.zeros(3, np.float32))
        done = term or trunc
    env.close()
    (video,) = (tmp_path / "videos").glob("*.mp4")
    reader = imageio_ffmpeg.read_frames(str(video))
    meta = next(reader)
    frames = list(reader)
    assert meta["fps"] == 100.0 and meta["size"] == (480, 480)  # render_fps = 1 / dt
    # 13 frames recorded (the reset's and one per step); moviepy 2 may drop the last one
    # when it rounds the frame times
    assert len(frames) in (12, 13)
    first = np.frombuffer(frames[0], np.uint8).reshape(480, 480, 3).astype(float)
    fresh = gym.make(ID, render_mode="rgb_array")
    fresh.reset(seed=0)
    expected = fresh.render().astype(float)
    # the file holds our frames (lossy: compare the mean difference, not the bytes)
    assert np.mean(np.abs(first - expected)) < 3.0
    assert np.mean(np.abs(first - 255.0)) > 3.0  # and the frame is not blank


def test_frame_stack_observation():
    env = gym.wrappers.FrameStackObservation(gym.make(ID), stack_size=4)
    assert env.observation_space.shape == (4, 30)
    raw = gym.make(ID)
    first, _ = env.reset(seed=2)
    o0, _ = raw.reset(seed=2)
    assert np.array_equal(first, np.stack([o0] * 4))  # padded with the reset observation
    seen = [o0]
    for a in _actions(3, (3,)):
        stacked = env.step(a)[0]
        seen.append(raw.step(np.clip(a, -1, 1))[0])
    assert np.array_equal(stacked, np.stack(seen))


@pytest.mark.slow
def test_sb3_subproc_vec_env_vec_normalize_ppo():
    """make_vec_env with SubprocVecEnv (forkserver, SB3's default here) + VecNormalize,
    2048 PPO steps: four 500-step episodes arrive, and the normalizer saw observations that
    move (a copied env shipped with detached views returned frozen ones). The workers import
    only what ``__main__`` imports (here pytest): the ``module:id`` form imports rrr3_gym."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv, VecNormalize

    venv = VecNormalize(
        make_vec_env("rrr3_gym:RRR3TrackPID-v0", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
    )
    model = PPO("MlpPolicy", venv, n_steps=512, batch_size=256, n_epochs=1, seed=0, device="cpu")
    model.learn(2048)
    venv.close()
    assert model.num_timesteps == 2048
    assert [e["l"] for e in model.ep_info_buffer] == [500] * 4
    assert all(0.0 < e["r"] <= 500.0 for e in model.ep_info_buffer)
    assert venv.obs_rms.count == pytest.approx(2048 + 2, abs=1e-3)  # every step and reset
    assert np.all(venv.obs_rms.var > 1e-6)  # all 26 entries of the PID task vary


@pytest.mark.parametrize("env_id", [ID, "RRR3TrackAFCAILRealistic-v0"])
def test_torchrl_gym_env_passes_check_env_specs(env_id):
    """TorchRL's GymEnv probes ``frameskip`` and retries without it on Python's own
    TypeError wording; then its spec check and a short rollout."""
    pytest.importorskip("torchrl")
    from torchrl.envs import GymEnv
    from torchrl.envs.utils import check_env_specs

    env = GymEnv(env_id)
    check_env_specs(env, seed=0)
    td = env.rollout(4)
    assert td["observation"].shape == (4, 30) and td["next", "reward"].shape == (4, 1)
    assert bool((td["next", "reward"] <= 1.0).all())  # the per-step reward's bound
    env.close()


@pytest.mark.slow  # the fast tier's budget: CI runs it in the full tier
def test_torchrl_gym_env_with_num_envs_passes_check_env_specs():
    """TorchRL's ``GymEnv(id, num_envs=4)`` (an AsyncVectorEnv of 4 processes): its spec
    check stacks every info key across the robots, which a key that is None on every robot
    (``termination_reason`` before the fix) broke with an IndexError."""
    pytest.importorskip("torchrl")
    from torchrl.envs import GymEnv
    from torchrl.envs.utils import check_env_specs

    env = GymEnv(f"rrr3_gym:{ID}", num_envs=4)  # the workers import rrr3_gym
    try:
        check_env_specs(env, seed=0)
        td = env.rollout(3)
        assert td["observation"].shape == (4, 3, 30) and td["next", "reward"].shape == (4, 3, 1)
    finally:
        env.close()


def test_torchrl_gym_wrapper_over_the_native_vector_env():
    """TorchRL's ``GymWrapper`` over ``gym.make_vec(..., "vector_entry_point")`` with
    ``autoreset_mode=DISABLED`` (the mode TorchRL prefers; it refuses NEXT_STEP): its spec
    check and a rollout through an episode end (``max_episode_steps=3``), TorchRL resetting
    the ended robots itself (``reset_mask``). SAME_STEP is not tried: TorchRL 0.15 cannot
    read a string info key (``termination_reason``) there, over Gymnasium's own
    SyncVectorEnv of this id alike."""
    pytest.importorskip("torchrl")
    from torchrl.envs import GymWrapper
    from torchrl.envs.utils import check_env_specs

    mode = gym.vector.AutoresetMode.DISABLED
    venv = gym.make_vec(ID, num_envs=4, vectorization_mode="vector_entry_point",
                        autoreset_mode=mode, max_episode_steps=3)  # fmt: skip
    assert venv.autoreset_mode is mode
    env = GymWrapper(venv)
    check_env_specs(env, seed=0)
    td = env.rollout(5, break_when_any_done=False)
    assert td["observation"].shape == (4, 5, 30)
    assert bool(td["next", "truncated"][:, 2].all())  # the third step ends every episode
    assert int(td["next", "done"].sum()) == 4  # and only it, in 5 steps: the reset ran
    env.close()


@pytest.mark.slow
def test_rl_zoo3_train_and_enjoy(tmp_path, monkeypatch, capsys):
    """rl-zoo3's train on an id without kwargs (its hyperparameters from a yml, a 512-step
    budget), then its enjoy on the saved model; enjoy's return is that of the saved policy
    run here on a bare env; then record_video, run as the README says, writes the MP4."""
    pytest.importorskip("rl_zoo3")
    pytest.importorskip("requests")  # rl_zoo3.enjoy imports it
    from rl_zoo3 import enjoy, train
    from stable_baselines3 import PPO

    env_id = "RRR3TrackPID-v0"
    (tmp_path / "hp.yml").write_text(
        f"{env_id}:\n  n_timesteps: 512\n  policy: 'MlpPolicy'\n  n_envs: 1\n"
        "  n_steps: 256\n  batch_size: 64\n  n_epochs: 1\n"
    )
    monkeypatch.chdir(tmp_path)
    common = ["--algo", "ppo", "--env", env_id, "--gym-packages", "rrr3_gym", "-f", "logs"]
    monkeypatch.setattr(
        sys, "argv",
        ["train", *common, "-conf", "hp.yml", "--eval-freq", "-1", "--seed", "0", "--verbose", "0"],
    )  # fmt: skip
    train.train()
    saved = tmp_path / "logs" / "ppo" / f"{env_id}_1" / f"{env_id}.zip"
    assert saved.exists()
    capsys.readouterr()
    monkeypatch.setattr(
        sys, "argv",
        ["enjoy", *common, "--exp-id", "1", "-n", "500", "--no-render", "--deterministic"],
    )  # fmt: skip
    enjoy.enjoy()
    printed = capsys.readouterr().out
    line = next(ln for ln in printed.splitlines() if ln.startswith("Episode Reward:"))
    model = PPO.load(saved, device="cpu")
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    total = 0.0
    for _ in range(500):
        obs, r, *_ = env.step(model.predict(obs, deterministic=True)[0])
        total += r
    assert float(line.split(":")[1]) == pytest.approx(total, abs=0.006)
    # record_video has no --gym-packages: the README's command imports rrr3_gym first
    pytest.importorskip("moviepy")  # VecVideoRecorder writes the MP4 with it
    import_first = (
        "import rrr3_gym, runpy; runpy.run_module('rl_zoo3.record_video', run_name='__main__')"
    )
    done = subprocess.run(
        [sys.executable, "-c", import_first, "--algo", "ppo", "--env", env_id, "-f", "logs",
         "--exp-id", "1", "-n", "100", "-o", "videos"],
        cwd=tmp_path, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000
