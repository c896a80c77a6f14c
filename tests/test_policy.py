"""agents.policy.load_policy: run-folder round trip, the start-up gate, the shipped policy."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO

import rrr3_gym  # noqa: F401
from agents.evaluation import ZeroResidualPolicy, evaluate
from agents.policy import RUN_FILES, LearnedPolicy, load_policy, run_config, startup_gate
from agents.training import make_training_env, write_json
from rrr3_gym.envs.configs import EnvConfig
from rrr3_gym.errors import InvalidInputError

PRETRAINED = (
    Path(__file__).resolve().parents[1] / "agents" / "pretrained" / "ppo" / "RRR3TrackAFCAIL-v0"
)
ENV_KWARGS = {"controller": "afcail", "residual_scale": 10.0, "disturbance": "paper"}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A run folder of an untrained PPO with non-trivial normalization statistics."""
    out = tmp_path_factory.mktemp("run")
    venv = make_training_env(ENV_KWARGS, 2, seed=0)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, seed=0, device="cpu")
    venv.reset()
    for _ in range(30):  # fill the observation statistics
        venv.step(np.random.default_rng(0).uniform(-1, 1, (2, 3)).astype(np.float32))
    model.save(out / RUN_FILES["model"])
    venv.save(str(out / RUN_FILES["vecnormalize"]))
    write_json(out / RUN_FILES["env_kwargs"], ENV_KWARGS)
    write_json(out / RUN_FILES["args"], {"startup_gate": True})
    np.savez(out / "reference.npz", mean=venv.obs_rms.mean, var=venv.obs_rms.var)
    return out


def test_round_trip_predicts_like_the_model_on_normalized_observations(run_dir):
    policy = load_policy(run_dir)
    assert isinstance(policy, LearnedPolicy)
    # the run folder's flat record, and the configuration the envs are built from
    assert policy.env_kwargs == ENV_KWARGS
    assert policy.config == EnvConfig.from_kwargs(**ENV_KWARGS) == run_config(ENV_KWARGS)
    ref = np.load(run_dir / "reference.npz")
    np.testing.assert_array_equal(policy.obs_rms.mean, ref["mean"])
    model = PPO.load(run_dir / RUN_FILES["model"], device="cpu")
    env = gym.make("RRR3Track-v0", config=policy.config)
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(np.full(3, 0.1, np.float32))  # past the start-up gate
    action, state = policy.predict(obs, deterministic=True)
    z = np.clip((obs - ref["mean"]) / np.sqrt(ref["var"] + 1e-8), -10, 10)
    expected, _ = model.predict(z, deterministic=True)
    np.testing.assert_array_equal(action, expected)
    assert state is None and action.shape == (3,)
    batch, _ = policy.predict(np.stack([obs, obs]), deterministic=True)
    np.testing.assert_allclose(batch, [expected, expected], atol=1e-6)


def test_startup_gate_zeroes_only_the_first_observation(run_dir):
    policy = load_policy(run_dir)
    env = gym.make("RRR3Track-v0", config=policy.config)
    first, _ = env.reset(seed=0)
    later, *_ = env.step(np.zeros(3, np.float32))
    actions = np.ones((2, 3))
    gated = startup_gate(np.stack([first, later]), actions)
    np.testing.assert_array_equal(gated, [[0, 0, 0], [1, 1, 1]])
    np.testing.assert_array_equal(actions, np.ones((2, 3)))  # not modified in place
    assert np.all(policy.predict(first)[0] == 0.0)


def test_load_errors(tmp_path, run_dir):
    with pytest.raises(InvalidInputError, match="not a folder"):
        load_policy(tmp_path / "missing")
    with pytest.raises(InvalidInputError, match="lacks"):
        load_policy(tmp_path)
    policy = load_policy(run_dir)
    with pytest.raises(InvalidInputError, match="observation must have shape"):
        policy.predict(np.zeros(23))
    with pytest.raises(InvalidInputError, match="config must be an EnvConfig"):
        LearnedPolicy(policy.model, None, ENV_KWARGS)
    with pytest.raises(InvalidInputError, match="env_kwargs must be a dict"):
        run_config([("controller", "afcail")])
    with pytest.raises(InvalidInputError, match="config must be an EnvConfig"):
        evaluate(policy, [("controller", "afcail")], n_episodes=1)


def test_shipped_pretrained_policy_beats_afcail():
    """The shipped policy (produced by `python train.py`) on one paper episode: RMS
    position error <= 0.7 x AFCAIL's, peak torque not above AFCAIL's."""
    assert (PRETRAINED / RUN_FILES["model"]).is_file(), f"{PRETRAINED}/model.zip missing"
    total = sum(f.stat().st_size for f in PRETRAINED.iterdir())
    assert total < 1_000_000, f"{PRETRAINED} is {total} bytes"
    policy = load_policy(PRETRAINED)
    assert policy.config.action.controller == "afcail"
    args = json.loads((PRETRAINED / RUN_FILES["args"]).read_text())
    ours = evaluate(policy, policy.config, n_episodes=1, seed=args["eval_seed"]).summary()
    base = evaluate(ZeroResidualPolicy(), policy.config, n_episodes=1).summary()
    ratio = ours["rms_position_error_mm_mean"] / base["rms_position_error_mm_mean"]
    assert ratio <= 0.7, f"RMS position error ratio {ratio:.3f}"
    assert ours["peak_torque_nm_mean"] <= base["peak_torque_nm_mean"] + 1e-9


@pytest.mark.slow  # the fast tier's budget: CI runs it in the full tier
def test_the_env_installs_without_the_learning_stack_and_agents_names_the_extra():
    """Without stable-baselines3 and torch (the [rl] extra) the simulator, controllers and
    env work, and ``import agents`` says which extra to install."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "for m in ('stable_baselines3', 'torch', 'rliable', 'rl_zoo3'): sys.modules[m] = None\n"
        "import gymnasium as gym, numpy as np, rrr3_gym, controllers\n"
        "env = gym.make('RRR3TrackAFCAIL-v0'); env.reset(seed=0)\n"
        "print(env.step(np.zeros(3, np.float32))[2])\n"
        "try:\n    import agents\nexcept ImportError as exc:\n    print(exc)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, cwd=PRETRAINED.parents[3])  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stdout.splitlines()
    assert lines[0] == "False"  # one env step, not terminated
    assert "agents needs the learning stack" in lines[1] and "'rl' extra" in lines[1]
