"""agents.adaptation and what train.py builds from it: the SB3 history wrapper against the
Gymnasium one, the privileged observation, the asymmetric policy's actor blind to it, the
EvalCallback's fixed episodes and keep rule, and a trained run scored the way it trained."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from conftest import load_script
from stable_baselines3 import PPO

from agents.adaptation import (
    AsymmetricActorCriticPolicy,
    VecObservationHistory,
    VecPrivilegedObservation,
)
from agents.evaluation import evaluate
from agents.policy import PRIVILEGED_DIM, load_policy
from agents.sb3_vec_env import make_sb3_vec_env
from agents.training import EvalCallbackFromStart, make_training_env
from rrr3_gym.errors import InvalidInputError
from rrr3_gym.wrappers import ObservationHistory

train = load_script("train.py")

REALISTIC = dict(controller="afc", realism="realistic", randomize=True)


def test_sb3_history_matches_the_gymnasium_wrapper_across_an_episode_end():
    """SB3 resets in the same step: the terminal observation is stacked on the ended
    episode's past, the returned one starts the new episode's."""
    venv = VecObservationHistory(make_sb3_vec_env(2, seed=3, monitor=False,
                                                  max_episode_steps=3, **REALISTIC), 2)  # fmt: skip
    envs = [ObservationHistory(gym.make("RRR3Track-v0", max_episode_steps=3, **REALISTIC), 2)
            for _ in range(2)]  # fmt: skip
    obs = venv.reset()
    single = [env.reset(seed=3 + i)[0] for i, env in enumerate(envs)]
    rng = np.random.default_rng(1)
    for step in range(5):
        np.testing.assert_array_equal(obs, np.stack(single))
        actions = rng.uniform(-1, 1, size=(2, 3)).astype(np.float32)
        obs, _, dones, infos = venv.step(actions)
        for i, env in enumerate(envs):
            o, _, term, trunc, _ = env.step(actions[i])
            if term or trunc:
                assert dones[i] and step == 2
                np.testing.assert_array_equal(infos[i]["terminal_observation"], o)
                o, _ = env.reset()
            single[i] = o


def test_privileged_observation_carries_each_episodes_robot():
    base = make_sb3_vec_env(2, seed=5, monitor=False, max_episode_steps=2, **REALISTIC)
    venv = VecPrivilegedObservation(base)
    assert venv.observation_space.shape == (30 + PRIVILEGED_DIM,)
    obs = venv.reset()
    first = base.vector_env.episode_parameters()
    np.testing.assert_array_equal(obs[:, 30:], first)
    venv.step(np.zeros((2, 3), dtype=np.float32))
    obs, _, dones, infos = venv.step(np.zeros((2, 3), dtype=np.float32))
    assert dones.all()
    second = base.vector_env.episode_parameters()
    assert not np.array_equal(first, second)  # new robots drawn at the reset
    np.testing.assert_array_equal(obs[:, 30:], second)
    for i in range(2):
        np.testing.assert_array_equal(infos[i]["terminal_observation"][30:], first[i])
    dummy = make_training_env(REALISTIC, 1, 0, vec_env="dummy", gate=False)
    with pytest.raises(InvalidInputError, match="must be the batched one"):
        VecPrivilegedObservation(dummy.venv.venv)


def test_asymmetric_actor_ignores_the_privileged_tail_and_the_critic_reads_it(tmp_path):
    venv = VecPrivilegedObservation(make_sb3_vec_env(2, seed=0, **REALISTIC))
    model = PPO(AsymmetricActorCriticPolicy, venv, n_steps=16, batch_size=16, seed=0,
                device="cpu")  # fmt: skip
    policy = model.policy
    rng = np.random.default_rng(0)
    obs = th.as_tensor(rng.normal(size=(4, venv.observation_space.shape[0])), dtype=th.float32)
    other = obs.clone()
    other[:, -PRIVILEGED_DIM:] = th.as_tensor(rng.normal(size=(4, PRIVILEGED_DIM)) * 5)
    with th.no_grad():
        a1, a2 = (
            policy.get_distribution(obs).distribution.mean,
            policy.get_distribution(other).distribution.mean,
        )
        v1, v2 = policy.predict_values(obs), policy.predict_values(other)
    th.testing.assert_close(a1, a2, rtol=0, atol=0)
    assert th.max(th.abs(v1 - v2)) > 1e-3
    model.learn(32)  # trains; the actor's weights on the tail never move off zero input
    model.save(tmp_path / "m")
    loaded = PPO.load(tmp_path / "m", device="cpu")
    assert loaded.policy.privileged_dim == PRIVILEGED_DIM
    with th.no_grad():
        b1 = loaded.policy.get_distribution(obs).distribution.mean
        b2 = loaded.policy.get_distribution(other).distribution.mean
    th.testing.assert_close(b1, b2, rtol=0, atol=0)


@pytest.mark.slow
def test_eval_callback_scores_the_same_episodes_every_time(tmp_path):
    """A policy that never changes (learning rate 0) on a task that draws its robot per
    episode: every evaluation gives the same returns (SB3's EvalCallback alone would
    continue the random streams: other robots each time)."""
    # no observation normalization: its statistics move while training, the policy would not
    venv = make_training_env(REALISTIC, 2, 0, norm_obs=False)
    eval_env = make_training_env(REALISTIC, 3, 500, training=False, norm_obs=False,
                                 info_keys=("tracking_error",))  # fmt: skip
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, learning_rate=0.0, seed=0,
                device="cpu")  # fmt: skip
    cb = EvalCallbackFromStart(eval_env, n_eval_episodes=3, eval_freq=64, seed=500,
                               log_path=str(tmp_path / "eval"), keep_metric="rms_position_error",
                               best_model_save_path=str(tmp_path / "best"), verbose=0)  # fmt: skip
    model.learn(256, callback=cb)
    results = np.asarray(cb.evaluations_results)
    assert results.shape == (3, 3)  # at 0, 128 and 256 steps (2 robots: 64 calls = 128 steps)
    np.testing.assert_array_equal(results, np.broadcast_to(results[0], results.shape))
    assert len(set(results[0])) == 3  # three different robots
    rms = np.mean(cb.evaluations_rms, axis=1)
    lengths = np.mean(cb.evaluations_length, axis=1)
    assert cb.best_score == (lengths.max(), -rms[lengths == lengths.max()].min())
    assert (tmp_path / "best" / "best_model.zip").is_file()
    with pytest.raises(InvalidInputError, match="keep_metric"):
        EvalCallbackFromStart(eval_env, log_path=str(tmp_path / "e"), keep_metric="reward")


def test_the_error_keep_criterion_ranks_survival_before_error(tmp_path):
    """Evaluations (return, episode lengths, RMS errors): a policy that falls at once has a
    small RMS error over its short record; kept by error alone it would win."""
    eval_env = make_training_env(REALISTIC, 2, 500, training=False, norm_obs=False,
                                 info_keys=("tracking_error",))  # fmt: skip
    cb = EvalCallbackFromStart(eval_env, n_eval_episodes=2, log_path=str(tmp_path / "eval"),
                               keep_metric="rms_position_error", verbose=0)  # fmt: skip
    cb.evaluations_results = [[8.0, 9.0], [170.0, 180.0], [420.0, 430.0], [420.0, 428.0]]
    cb.evaluations_length = [[60, 70], [500, 400], [500, 500], [500, 500]]
    cb.evaluations_rms = [[0.5, 0.6], [20.0, 30.0], [1.2, 1.0], [1.4, 1.5]]
    scores = [cb._score(i) for i in range(4)]
    assert max(range(4), key=lambda i: scores[i]) == 2  # whole episodes, then the least error
    assert scores[1] > scores[0]  # surviving longer beats a small error of a quick fall
    cb.keep_metric = "return"
    assert max(range(4), key=lambda i: cb._score(i)) == 2


def test_arguments_of_the_adaptive_policies_are_judged():
    args = dict(env_id="RRR3TrackAFCRealistic-v0", total_timesteps=1024)
    with pytest.raises(InvalidInputError, match="--history must be an int >= 0"):
        train.main(train.Args(history=-1, **args))
    with pytest.raises(InvalidInputError, match="--privileged-critic needs --algo ppo"):
        train.main(train.Args(algo="sac", privileged_critic=True, **args))
    with pytest.raises(InvalidInputError, match="overlap the comparison's"):
        train.main(train.Args(eval_callback_seed=995, **args))
    from agents.training import eval_callback_episodes

    assert eval_callback_episodes(train.Args(**args)) == 10  # a robot drawn per episode
    assert eval_callback_episodes(train.Args()) == 2  # the ideal paper scenario
    assert eval_callback_episodes(train.Args(disturbance="random")) == 10


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["ppo", "recurrent_ppo"])
def test_a_trained_memory_policy_acts_as_it_trained(algo, tmp_path):
    """train.py with a history (and, PPO, a privileged critic): load_policy rebuilds the
    history in predict's state; its episodes equal the training stack's (the same wrappers
    and normalization stepped by the model itself)."""
    extra = dict(history=2, privileged_critic=True) if algo == "ppo" else {}
    out = tmp_path / algo
    train.main(train.Args(algo=algo, env_id="RRR3TrackAFCRealistic-v0", total_timesteps=1024,
                          n_envs=2, hyperparams={"n_steps": 256, "batch_size": 128,
                                                 "n_epochs": 1},
                          eval_freq=512, checkpoint_freq=10_000, eval_callback_episodes=2,
                          eval_episodes=1, held_out=(), progress_bar=False, tensorboard=False,
                          plots=False, keep="last", out=str(out), **extra))  # fmt: skip
    policy = load_policy(out)
    assert policy.history == extra.get("history", 0) and policy.recurrent == (algo != "ppo")
    kwargs = {k: v for k, v in policy.env_kwargs.items()}
    result = evaluate(policy, kwargs, n_episodes=2, seed=7)
    # the training stack, stepped by the model
    venv = make_training_env(kwargs, 2, 7, training=False, history=extra.get("history", 0),
                             privileged=extra.get("privileged_critic", False))  # fmt: skip
    venv.obs_rms = policy.obs_rms
    obs, state = venv.reset(), None
    starts = np.ones(2, dtype=bool)
    returns, done = np.zeros(2), np.zeros(2, dtype=bool)
    while not done.all():
        actions, state = policy.model.predict(obs, state=state, episode_start=starts,
                                              deterministic=True)  # fmt: skip
        obs, _, starts, infos = venv.step(actions)
        for i in np.flatnonzero(starts & ~done):
            returns[i], done[i] = infos[i]["episode"]["r"], True
    np.testing.assert_allclose([e.reward for e in result.episodes], returns, rtol=1e-6)
    assert result.episodes[0].actions.std() > 0  # the policy acts (no zero residual)
