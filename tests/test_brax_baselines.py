"""Brax baselines on the JAX backend (``scripts/train_brax.py``, ``agents.brax_policy``): a
policy trained with a tiny budget loads as a policy of the numba env, runs there, and acts as
brax's own policy does on the same observations."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.jax

ROOT = Path(__file__).resolve().parents[1]


def _train_brax():
    spec = importlib.util.spec_from_file_location("train_brax", ROOT / "scripts" / "train_brax.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module", params=["ppo", "apg"])
def tiny_run(request, tmp_path_factory):
    """A run folder of ``algo`` on the ideal AFCAIL residual task, trained a few hundred env
    steps (enough to move the parameters off their initialization)."""
    tb = _train_brax()
    small = {"ppo": dict(num_envs=8, unroll_length=8, batch_size=8, num_minibatches=4,
                         num_updates_per_batch=1),
             "apg": dict(num_envs=4, horizon_length=8)}[request.param]  # fmt: skip
    budget = {"ppo": 512, "apg": 64}[request.param]
    params, record = tb.train(request.param, "RRR3TrackAFCAIL-v0", seed=0, num_timesteps=budget,
                              hidden=(8,), overrides=small)  # fmt: skip
    out = tmp_path_factory.mktemp(f"brax-{request.param}")
    tb.save_run(out, params, record)
    return out


@pytest.mark.slow
def test_trained_policy_runs_in_numba_env_and_matches_jax(tiny_run):
    import gymnasium as gym
    import jax.numpy as jnp

    import rrr3_gym  # noqa: F401
    from agents.brax_policy import load_brax_policy

    record = json.loads((tiny_run / "brax_run.json").read_text())
    assert record["env_steps"] > 0 and record["wall_s"] > 0
    policy = load_brax_policy(tiny_run)
    env = gym.make("RRR3Track-v0", config=policy.config)
    obs, _ = env.reset(seed=0)
    observations, actions = [], []
    for _ in range(20):
        action, state = policy.predict(obs, deterministic=True)
        assert state is None and action.shape == (3,)
        assert np.all(np.abs(action) <= 1.0)
        observations.append(obs)
        actions.append(action)
        obs, _, terminated, truncated, _ = env.step(action)
        assert not terminated
    env.close()
    observations, actions = np.array(observations), np.array(actions)
    # the same observations through brax's own (deterministic) policy function
    import jax

    ref = np.array([np.asarray(policy.jax_policy(jnp.asarray(o), jax.random.PRNGKey(1))[0])
                    for o in observations])  # fmt: skip
    np.testing.assert_allclose(actions, np.clip(ref, -1, 1), rtol=1e-6, atol=1e-7)
    # a batch equals the single calls; the policy is not constant over the episode
    batch, _ = policy.predict(observations)
    np.testing.assert_allclose(batch, actions, rtol=1e-6, atol=1e-7)
    assert np.ptp(actions, axis=0).max() > 0


@pytest.mark.slow
def test_bad_observation_is_named(tiny_run):
    from agents.brax_policy import load_brax_policy
    from rrr3_gym.errors import InvalidInputError

    policy = load_brax_policy(tiny_run)
    with pytest.raises(InvalidInputError, match="observation must have shape"):
        policy.predict(np.zeros(policy.obs_dim + 1))


def test_missing_run_folder_is_named(tmp_path):
    from agents.brax_policy import load_brax_policy
    from rrr3_gym.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match="run_dir must be a scripts/train_brax.py run"):
        load_brax_policy(tmp_path)
