"""agents.scripted: the registered laws (PID, AFC, AFCAIL, CTC, ADRC) as SB3-style policies of the torque-action env.

The key check: scripted AFCAIL acting from the observation of the torque-action env at
frame_skip = 1 follows the residual env's built-in AFCAIL with a zero action (same seed,
same initial IN) to 1e-9 over a whole 5 s period."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.evaluation import evaluate_policy

import rrr3_gym  # noqa: F401
from agents import ScriptedPolicy

IN0 = np.array([1.0, 0.2, 0.3])  # the paper's initial IN [kg m^2]
STEPS = 5000  # one 5 s period at frame_skip = 1


def _pair(controller: str, disturbance="paper"):
    kw = {"initial_inertia": IN0} if controller in ("afc", "afcail") else {}
    # action_scale above the start-up peak (~230 Nm for AFC) so no torque saturates
    torque_env = gym.make("RRR3Track-v0", frame_skip=1, action_scale=400.0,
                          max_episode_steps=STEPS, disturbance=disturbance)  # fmt: skip
    residual_env = gym.make("RRR3Track-v0", controller=controller, frame_skip=1,
                            max_episode_steps=STEPS, disturbance=disturbance, **kw)  # fmt: skip
    return torque_env, residual_env, ScriptedPolicy(controller, torque_env, **kw)


_SLOW = pytest.mark.slow


# ctc and adrc read the absolute state (the model at theta, the observer of theta): the
# policy's reconstruction theta = theta_d - e from its clock's reference must be right.
# afcail (learning, stop) and adrc (absolute state) in the fast tier; the rest in the slow one
@pytest.mark.parametrize(
    "controller",
    ["afcail", "adrc", pytest.param("afc", marks=_SLOW), pytest.param("pid", marks=_SLOW),
     pytest.param("ctc", marks=_SLOW)],
)  # fmt: skip
def test_scripted_equals_the_residual_env_with_zero_action(controller):
    torque_env, residual_env, policy = _pair(controller, disturbance="random")
    obs, _ = torque_env.reset(seed=11)
    residual_env.reset(seed=11)  # the same seed: the same random disturbance
    a_core, b_core = torque_env.unwrapped.core, residual_env.unwrapped.core
    start = np.array([True])
    worst = 0.0
    learning_seen = set()
    for _ in range(STEPS):
        action, _ = policy.predict(obs, episode_start=start)
        start = np.array([False])
        obs, r_a, term_a, trunc_a, info_a = torque_env.step(action)
        _, r_b, term_b, trunc_b, info_b = residual_env.step(np.zeros(3))
        assert (term_a, trunc_a) == (term_b, trunc_b)
        worst = max(worst, np.abs(a_core.phys[0, :9] - b_core.phys[0, :9]).max())
        np.testing.assert_allclose(info_a["torque"], info_b["torque"], rtol=0, atol=1e-9)
        assert r_a == pytest.approx(r_b, abs=1e-9)
        if controller == "afcail":
            np.testing.assert_allclose(policy.controller_object.inertia[0], info_b["IN"],
                                       rtol=0, atol=1e-9)  # fmt: skip
            learning_seen.add(bool(info_b["learning"]))
    assert trunc_a and policy.saturated == 0
    assert worst < 1e-9  # theta, theta_dot [rad, rad/s] and pose over the whole period
    if controller == "afcail":
        assert learning_seen == {True, False}  # it learned, and it stopped


@pytest.mark.slow  # the fast tier's budget: CI runs it in the full tier
def test_evaluate_policy_scores_scripted_controllers_like_agents():
    """SB3's evaluate_policy runs a ScriptedPolicy (default env, 100 Hz control) and its
    score is the sum of the env's rewards over the episode, as for any agent."""
    env = gym.make("RRR3Track-v0")
    scores = {}
    for controller in ("pid", "afc", "afcail"):
        policy = ScriptedPolicy(controller, env)
        mean, std = evaluate_policy(policy, env, n_eval_episodes=2, warn=False)
        assert std == pytest.approx(0.0, abs=1e-9)  # deterministic: equal episodes
        # the same score by hand
        policy.reset()
        obs, _ = env.reset()
        total, done, start = 0.0, False, True
        while not done:
            action, _ = policy.predict(obs, episode_start=np.array([start]))
            obs, r, term, trunc, _ = env.step(action)
            total, done, start = total + r, term or trunc, False
        assert mean == pytest.approx(total, rel=1e-6)  # SB3 sums float32 rewards
        scores[controller] = mean
    # one period: PID earns ~120 of 500 possible, AFC and AFCAIL several times that
    assert 80 < scores["pid"] < 160
    assert scores["afc"] > 3 * scores["pid"] and scores["afcail"] > 2 * scores["pid"]


def test_batched_predict_keeps_state_per_env():
    env = gym.make("RRR3Track-v0")
    policy = ScriptedPolicy("afcail", env)
    obs, _ = env.reset(seed=0)
    batch = np.stack([obs, obs * 0.5])
    a, _ = policy.predict(batch, episode_start=np.array([True, True]))
    single = ScriptedPolicy("afcail", env)
    b, _ = single.predict(obs)
    assert a.shape == (2, 3)
    np.testing.assert_array_equal(a[0], b)
    assert not np.array_equal(a[0], a[1])


def test_scripted_policy_errors():
    with pytest.raises(
        ValueError, match=r"controller must be one of \['pid', 'afc', 'afcail', 'ctc', 'adrc'\]"
    ):
        ScriptedPolicy("lqr", gym.make("RRR3Track-v0"))
    with pytest.raises(ValueError, match="torque-action env"):
        ScriptedPolicy("pid", gym.make("RRR3Track-v0", controller="pid"))
    with pytest.raises(ValueError, match="RRR3Track-v0 environment"):
        ScriptedPolicy("pid", gym.make("Pendulum-v1"))
    policy = ScriptedPolicy("pid", gym.make("RRR3Track-v0"))
    with pytest.raises(ValueError, match=r"observation must have shape \(23,\)"):
        policy.predict(np.zeros(30))
