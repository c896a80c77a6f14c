"""PPO-Lagrangian (agents.ppo_lagrangian): the multiplier's controller, the cost GAE
against an independent sum, the costs' path into the buffer (DummyVecEnv and the project's
batched env), save / load / resume, train.py --algo ppo_lag, and the named errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv

from agents.ppo_lagrangian import (
    CostRolloutBuffer,
    PIDLagrangian,
    PPOLagrangian,
    gae,
)
from agents.training_args import HYPERPARAMS, load_hyperparams
from rrr3_gym.errors import InvalidInputError, MissingInfoError


class CostToy(gym.Env):
    """A one-dimensional task with a cost in every step's info (Safety-Gymnasium's
    ``info["cost"]``): the observation is the episode's progress, the reward -(a - 0.8)^2
    pulls the action above the cost's threshold, the cost is ``cost`` ("constant": that
    value every step; "action": 1 where |a| > 0.5; None: no cost entry). The episode ends
    after ``length`` steps, by ``termination`` (terminated) or by the time limit
    (truncated)."""

    def __init__(self, cost="action", value=1.0, length=8, termination=False):
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.cost, self.value, self.length, self.termination = cost, value, length, termination

    def _obs(self):
        return np.array([self.t / self.length, 1.0], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        a = float(np.asarray(action).reshape(-1)[0])
        self.t += 1
        info = {}
        if self.cost == "constant":
            info["cost"] = self.value
        elif self.cost == "action":
            info["cost"] = float(abs(a) > 0.5)
        end = self.t >= self.length
        return self._obs(), -((a - 0.8) ** 2), end and self.termination, end and not self.termination, info  # fmt: skip


def toy_venv(n_envs=2, **kwargs):
    venv = DummyVecEnv([lambda: CostToy(**kwargs) for _ in range(n_envs)])
    venv.seed(0)
    return venv


TINY = dict(n_steps=16, batch_size=16, n_epochs=2, seed=0, device="cpu",
            policy_kwargs={"net_arch": [8]})  # fmt: skip


class Multipliers(BaseCallback):
    """λ at the start of every rollout: its value before the first update, then after each."""

    def __init__(self):
        super().__init__()
        self.values = []

    def _on_rollout_start(self):
        self.values.append(self.model.lagrange_multiplier)

    def _on_step(self):
        return True


def multipliers(model, updates):
    seen = Multipliers()
    model.learn(updates * model.n_steps * model.n_envs, callback=seen)
    return np.array(seen.values + [model.lagrange_multiplier])


# --- the multiplier ---------------------------------------------------------------------


def test_multiplier_rises_while_the_cost_exceeds_the_limit():
    """Every episode costs 8 (1 per step), the budget is 2: λ rises at every update, by the
    PID's closed form λ_k = Kp Δ + λ_0 + k Ki Δ (constant cost: no derivative term)."""
    model = PPOLagrangian("MlpPolicy", toy_venv(cost="constant", length=8), cost_limit=2.0,
                          lagrangian_kp=0.1, lagrangian_ki=0.05, lagrangian_kd=0.3,
                          initial_lagrange_multiplier=0.2, **TINY)  # fmt: skip
    lam = multipliers(model, 5)
    assert np.all(np.diff(lam) > 0), lam
    k = np.arange(1, 6)
    np.testing.assert_allclose(lam[1:], 0.1 * 6.0 + 0.2 + k * 0.05 * 6.0, rtol=1e-12)
    assert model.lagrangian.previous_cost == 8.0


def test_dual_ascent_rises_monotonically_with_a_varying_cost():
    """Ki alone (plain dual ascent) on a cost that varies with the policy's actions but stays
    above the budget: λ rises at every update by Ki times the measured excess."""
    model = PPOLagrangian("MlpPolicy", toy_venv(cost="action", length=8), cost_limit=0.0,
                          lagrangian_kp=0.0, lagrangian_ki=0.1, lagrangian_kd=0.0,
                          **TINY)  # fmt: skip
    costs = []
    model.update_lagrange_multiplier = _recording(model, costs)
    lam = multipliers(model, 4)
    assert min(costs) > 0.0 and np.std(costs) > 0.0  # a varying cost, always over 0
    assert np.all(np.diff(lam) > 0), lam
    np.testing.assert_allclose(np.diff(lam), 0.1 * np.array(costs), rtol=1e-9)


def _recording(model, costs):
    update = model.update_lagrange_multiplier

    def recorded():
        costs.append(model._rollout_cost[0])
        return update()

    return recorded


def test_multiplier_stays_at_zero_without_cost_and_decays_to_zero():
    at_zero = PPOLagrangian("MlpPolicy", toy_venv(cost="constant", value=0.0), cost_limit=2.0,
                            **TINY)  # fmt: skip
    np.testing.assert_array_equal(multipliers(at_zero, 3), 0.0)
    decays = PPOLagrangian("MlpPolicy", toy_venv(cost="constant", value=0.0), cost_limit=2.0,
                           lagrangian_kp=0.0, lagrangian_ki=0.1, lagrangian_kd=0.0,
                           initial_lagrange_multiplier=0.5, **TINY)  # fmt: skip
    np.testing.assert_allclose(multipliers(decays, 4), [0.5, 0.3, 0.1, 0.0, 0.0], atol=1e-12)


def test_pid_controller_steps():
    pid = PIDLagrangian(kp=1.0, ki=0.5, kd=2.0, initial=0.0)
    # Δ = 3: I = 1.5; no derivative on the first update
    assert pid.update(5.0, 2.0) == pytest.approx(3.0 + 1.5)
    # Δ = 5, rise 2: I = 4.0
    assert pid.update(7.0, 2.0) == pytest.approx(5.0 + 4.0 + 4.0)
    # below the budget: Δ = -2, I = 3.0, no rise: λ = -2 + 3 = 1
    assert pid.update(0.0, 2.0) == pytest.approx(1.0)
    # far below: the integral and λ are clipped at 0
    assert pid.update(-100.0, 2.0) == 0.0 and pid.integral == 0.0


def test_no_finished_episode_estimates_the_episode_cost():
    """Episodes of 100 steps, rollouts of 16: none finishes in the first rollout, whose
    episode cost is the per-step mean (1) times the episodes' length so far (16)."""
    model = PPOLagrangian("MlpPolicy", toy_venv(cost="constant", length=100), cost_limit=2.0,
                          **TINY)  # fmt: skip
    model.learn(32)
    assert model._rollout_cost == (16.0, True)
    assert model.lagrangian.previous_cost == 16.0


# --- GAE on the costs, and the costs' path into the buffer ------------------------------


def independent_gae(costs, values, starts, last_values, dones, gamma, lam):
    """A_t = sum_l (γλ)^l δ_{t+l} up to the end of t's episode (or of the rollout), written
    as the explicit sum per env, not as the backward recursion."""
    steps, n = costs.shape
    adv = np.zeros((steps, n))
    for e in range(n):
        end_after = [(starts[t + 1, e] == 1.0) if t + 1 < steps else bool(dones[e])
                     for t in range(steps)]  # fmt: skip
        next_value = [0.0 if end_after[t] else (values[t + 1, e] if t + 1 < steps
                      else last_values[e]) for t in range(steps)]  # fmt: skip
        delta = [costs[t, e] + gamma * next_value[t] - values[t, e] for t in range(steps)]
        for t in range(steps):
            total, weight = 0.0, 1.0
            for u in range(t, steps):
                total += weight * delta[u]
                if end_after[u]:
                    break
                weight *= gamma * lam
            adv[t, e] = total
    return adv


def test_cost_advantages_equal_an_independent_gae():
    rng = np.random.default_rng(3)
    steps, n = 12, 3
    space = gym.spaces.Box(-1, 1, (2,), np.float32)
    buffer = CostRolloutBuffer(steps, space, space, device="cpu", gamma=0.9, gae_lambda=0.8,
                               n_envs=n, cost_gamma=0.7, cost_gae_lambda=0.6)  # fmt: skip
    starts = (rng.random((steps, n)) < 0.25).astype(np.float32)
    starts[0] = 1.0
    costs = rng.integers(0, 3, (steps, n)).astype(np.float32)
    cost_values = rng.normal(size=(steps, n)).astype(np.float32)
    for t in range(steps):
        buffer.add(np.zeros((n, 2)), np.zeros((n, 2)), rng.normal(size=n), starts[t],
                   th.zeros(n), th.zeros(n), cost=costs[t],
                   cost_value=th.as_tensor(cost_values[t]).reshape(n, 1))  # fmt: skip
    last, dones = rng.normal(size=n).astype(np.float32), np.array([False, True, False])
    buffer.compute_cost_returns_and_advantage(th.as_tensor(last), dones)
    expected = independent_gae(costs, cost_values, starts, last, dones, 0.7, 0.6)
    np.testing.assert_allclose(buffer.cost_advantages, expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(buffer.cost_returns, expected + cost_values, rtol=1e-5, atol=1e-5)
    # the same function is SB3's reward GAE (its own loop on the buffer's rewards)
    buffer.compute_returns_and_advantage(th.zeros(n), dones)
    rewards_gae, _ = gae(buffer.rewards, buffer.values, starts, np.zeros(n), dones, 0.9, 0.8)
    np.testing.assert_allclose(rewards_gae, buffer.advantages, rtol=1e-6, atol=1e-7)


def collect_one_rollout(model):
    _, callback = model._setup_learn(model.n_steps * model.n_envs, None)
    callback.on_training_start(locals(), globals())
    assert model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)
    return model.rollout_buffer


@pytest.mark.parametrize("termination", [True, False])
def test_costs_reach_the_buffer_from_dummy_vec_env(termination):
    """info["cost"] (1 where |a| > 0.5) is each step's cost in the buffer; at a time-limit
    truncation plus cost_gamma V_c(terminal observation) (the toy's is [1, 1])."""
    model = PPOLagrangian("MlpPolicy", toy_venv(length=5, termination=termination),
                          cost_limit=1.0, cost_gamma=0.5, **TINY)  # fmt: skip
    buffer = collect_one_rollout(model)
    indicator = (np.abs(buffer.actions[..., 0]) > 0.5).astype(np.float32)
    assert 0 < indicator.mean() < 1
    last_of_episode = np.zeros_like(indicator, dtype=bool)
    last_of_episode[4::5] = True
    bootstrap = 0.0
    if not termination:
        with th.no_grad():
            bootstrap = 0.5 * float(model.policy.predict_cost_values(th.ones(1, 2))[0, 0])
        assert bootstrap != 0.0
    np.testing.assert_allclose(buffer.costs, indicator + bootstrap * last_of_episode, rtol=1e-6)
    # the episode costs are the raw sums (no bootstrap): 3 finished episodes per env
    assert model._rollout_cost[1] is False
    assert model._rollout_cost[0] == pytest.approx(indicator[:15].sum() / 6)


def test_costs_reach_the_buffer_from_the_batched_env(monkeypatch):
    """The project's batched env (agents.sb3_vec_env) splits the native vector env's (N,)
    info["cost"] into the info dicts when asked (info_keys=("cost",)): its own costs (here
    added to the native env's step, as a safe task reports them) reach the buffer."""
    from agents.sb3_vec_env import RRR3SB3VecEnv

    venv = RRR3SB3VecEnv(2, info_keys=("cost",), controller="afcail")
    native = venv.vector_env
    step = native.step

    def step_with_cost(actions):
        obs, rewards, terminated, truncated, info = step(actions)
        info["cost"] = np.abs(np.asarray(actions)).max(axis=1) * 2.0
        info["_cost"] = np.ones(2, dtype=bool)
        return obs, rewards, terminated, truncated, info

    monkeypatch.setattr(native, "step", step_with_cost)
    venv.seed(0)
    model = PPOLagrangian("MlpPolicy", venv, cost_limit=1.0, **TINY)
    buffer = collect_one_rollout(model)
    clipped = np.clip(buffer.actions, -1.0, 1.0)
    np.testing.assert_allclose(buffer.costs, 2.0 * np.abs(clipped).max(axis=2), rtol=1e-6)


# --- saving, loading, resuming ----------------------------------------------------------


def test_save_load_keeps_the_multiplier_and_the_cost_critic(tmp_path):
    model = PPOLagrangian("MlpPolicy", toy_venv(cost="constant", length=8), cost_limit=2.0,
                          **TINY)  # fmt: skip
    model.learn(3 * 32)
    assert model.lagrange_multiplier > 0.0
    model.save(tmp_path / "m.zip")
    loaded = PPOLagrangian.load(tmp_path / "m.zip", env=toy_venv(cost="constant", length=8),
                                device="cpu")  # fmt: skip
    assert loaded.lagrange_multiplier == model.lagrange_multiplier
    assert vars(loaded.lagrangian) == vars(model.lagrangian)
    assert loaded.cost_limit == 2.0 and loaded.cost_gamma == model.cost_gamma
    for name in ("cost_mlp", "cost_value_net"):
        for a, b in zip(getattr(model.policy, name).state_dict().values(),
                        getattr(loaded.policy, name).state_dict().values()):  # fmt: skip
            np.testing.assert_array_equal(a.numpy(), b.numpy())
    obs = th.as_tensor(np.random.default_rng(0).normal(size=(4, 2)), dtype=th.float32)
    with th.no_grad():
        np.testing.assert_array_equal(model.policy.predict_cost_values(obs).numpy(),
                                      loaded.policy.predict_cost_values(obs).numpy())  # fmt: skip
    # resuming continues the controller: two more updates on the closed form of 3 + 2
    lam = multipliers(loaded, 2)
    kp, ki, init, delta = 0.1, 0.01, 0.0, 6.0
    np.testing.assert_allclose(lam[1:], kp * delta + init + np.array([4, 5]) * ki * delta,
                               rtol=1e-12)  # fmt: skip


def test_with_the_multiplier_held_at_zero_it_trains_ppo():
    """λ ≡ 0 (no gains, no initial λ): the actor and the value net follow PPO's updates (the
    combined advantage is A_r; the cost critic's init and gradient do not touch PPO's)."""
    kwargs = dict(TINY, policy_kwargs={"net_arch": [8]})
    lag = PPOLagrangian("MlpPolicy", toy_venv(), cost_limit=0.0, lagrangian_kp=0.0,
                        lagrangian_ki=0.0, lagrangian_kd=0.0, **kwargs)  # fmt: skip
    lag.learn(64)
    # built after lag's run: the seed is set at construction, and learning draws from the
    # global torch / numpy streams, so each model must be built just before its own run
    ppo = PPO("MlpPolicy", toy_venv(), **kwargs)
    ppo.learn(64)
    mine, theirs = lag.policy.state_dict(), ppo.policy.state_dict()
    assert set(theirs) < set(mine)
    for key in theirs:
        np.testing.assert_allclose(mine[key].numpy(), theirs[key].numpy(), rtol=0, atol=1e-6,
                                   err_msg=key)  # fmt: skip


# --- bad inputs -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({}, "needs cost_limit"),
        ({"cost_limit": -1.0}, "cost_limit must be a finite number >= 0, got -1.0"),
        ({"cost_limit": float("nan")}, "cost_limit must be a finite number >= 0, got nan"),
        ({"cost_limit": 1.0, "lagrangian_ki": -0.1}, "lagrangian_ki must be a finite number"),
        ({"cost_limit": 1.0, "initial_lagrange_multiplier": float("inf")},
         "initial_lagrange_multiplier must be"),
        ({"cost_limit": 1.0, "cost_gamma": 1.5}, r"cost_gamma must be a number in \[0, 1\]"),
        ({"cost_limit": 1.0, "rollout_buffer_class": CostRolloutBuffer},
         "rollout_buffer_class is its own"),
    ],
)  # fmt: skip
def test_bad_arguments_are_named(kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        PPOLagrangian("MlpPolicy", toy_venv(), **kwargs, **TINY)


def test_a_step_without_cost_is_named():
    model = PPOLagrangian("MlpPolicy", toy_venv(cost=None), cost_limit=1.0, **TINY)
    with pytest.raises(MissingInfoError, match=r"needs info\['cost'\].*DummyVecEnv of "
                                               r"CostToy: env 0 gave none") as error:  # fmt: skip
        model.learn(32)
    assert error.value.keys == ("cost",)
    nan = PPOLagrangian("MlpPolicy", toy_venv(cost="constant", value=np.nan), cost_limit=1.0,
                        **TINY)  # fmt: skip
    with pytest.raises(InvalidInputError, match=r"info\['cost'\] must be finite"):
        nan.learn(32)


def test_the_batched_env_without_costs_is_named():
    """A task that reports no cost, through the project's batched env asked for it."""
    from agents.training import make_training_env

    venv = make_training_env({"controller": "afcail"}, 2, seed=0, info_keys=("cost",))
    model = PPOLagrangian("MlpPolicy", venv, cost_limit=1.0, **TINY)
    with pytest.raises(MissingInfoError, match=r"needs info\['cost'\].*RRR3SB3VecEnv \(env "
                                               r"kwargs .*afcail.*info_keys \['cost'\] are not"):  # fmt: skip
        model.learn(32)


# --- train.py ---------------------------------------------------------------------------


def test_train_py_arguments_of_ppo_lag(tmp_path):
    from agents.training import Args, check_args, load_hyperparams, main

    with pytest.raises(InvalidInputError, match="--algo ppo_lag needs --cost-limit"):
        check_args(Args(algo="ppo_lag"))
    with pytest.raises(InvalidInputError, match="--cost-limit applies to --algo ppo_lag only, "
                                                "got --algo 'ppo'"):  # fmt: skip
        check_args(Args(cost_limit=5.0))
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(InvalidInputError, match="--cost-limit must be a finite number >= 0"):
            check_args(Args(algo="ppo_lag", cost_limit=bad))
    check_args(Args(algo="ppo_lag", cost_limit=0.0))
    # the kept model: the last one by default (the evaluation's best ranks by return alone)
    from agents.training_args import kept_model

    assert kept_model(Args(algo="ppo_lag", cost_limit=1.0)) == "last"
    assert kept_model(Args(algo="ppo_lag", cost_limit=1.0, keep="best")) == "best"
    assert kept_model(Args()) == "best" and kept_model(Args(keep="last")) == "last"
    with pytest.raises(InvalidInputError, match="hyperparameter cost_limit: the budget is"):
        main(Args(algo="ppo_lag", cost_limit=1.0, out=str(tmp_path / "x"),
                  hyperparams={"cost_limit": "3"}))  # fmt: skip
    with pytest.raises(InvalidInputError, match="--privileged-critic needs --algo ppo"):
        check_args(Args(algo="ppo_lag", cost_limit=1.0, privileged_critic=True))
    # the file's default entry is PPO's residual one plus the constrained method's keys,
    # whose values are PPOLagrangian's own defaults
    lag = load_hyperparams("ppo_lag", "RRR3TrackAFCAIL-v0")
    ppo = load_hyperparams("ppo", "RRR3TrackAFCAIL-v0")
    own = {"cost_gamma": None, "cost_gae_lambda": None, "lagrangian_kp": 0.1,
           "lagrangian_ki": 0.01, "lagrangian_kd": 0.01, "initial_lagrange_multiplier": 0.0}  # fmt: skip
    assert lag == {**ppo, **own}
    # every entry reaches PPOLagrangian (PPO's through its **kwargs); unknown keys do not
    from agents.training_args import _algorithm_kwargs

    kwargs = _algorithm_kwargs("ppo_lag", lag, n_actions=3)
    assert kwargs["n_steps"] == 256 and kwargs["lagrangian_ki"] == 0.01
    with pytest.raises(InvalidInputError, match=r"\['n_stepz'\] are not arguments of PPOLag"):
        _algorithm_kwargs("ppo_lag", {**lag, "n_stepz": 3}, n_actions=3)
    table = yaml.safe_load((HYPERPARAMS / "ppo_lag.yml").read_text())
    assert set(table) == {"default", "RRR3TrackAFCAILSafeRealistic-v0"}
    # the realistic safe task: PPO's values of its unconstrained sibling, and the same own keys
    safe = load_hyperparams("ppo_lag", "RRR3TrackAFCAILSafeRealistic-v0")
    assert safe == {**load_hyperparams("ppo", "RRR3TrackAFCAILRealistic-v0"), **own}
    import inspect

    defaults = inspect.signature(PPOLagrangian.__init__).parameters
    assert {k: defaults[k].default for k in own} == own


@pytest.mark.slow
def test_train_py_ppo_lag_smoke_run(tmp_path, monkeypatch):
    """train.py --algo ppo_lag on RRR3TrackAFCAIL-v0 with a cost added to its batched env
    (1 where a residual exceeds 0.5 action units, as a safe task's info["cost"] would come):
    it trains, logs the multiplier, saves it with the model, resumes it, and the run loads
    and evaluates as a PPO run does (load_policy, the comparison, the leaderboard's label)."""
    import json

    import agents.training as training
    from agents._leaderboard_runs import group_runs
    from agents.evaluation import evaluate
    from agents.policy import load_policy
    from agents.sb3_vec_env import RRR3SB3VecEnv

    def with_costs(*args, info_keys=(), **kwargs):
        venv = make_training_env(*args, info_keys=info_keys, **kwargs)
        inner = venv.unwrapped
        if "cost" in info_keys and isinstance(inner, RRR3SB3VecEnv):
            step = inner.vector_env.step

            def step_with_cost(actions):
                out = step(actions)
                out[4]["cost"] = (np.abs(actions).max(axis=1) > 0.5).astype(float)
                out[4]["_cost"] = np.ones(len(actions), dtype=bool)
                return out

            inner.vector_env.step = step_with_cost
        return venv

    make_training_env = training.make_training_env
    monkeypatch.setattr(training, "make_training_env", with_costs)
    out = tmp_path / "lag"
    small = dict(algo="ppo_lag", cost_limit=0.0, n_envs=2, eval_freq=256, checkpoint_freq=256,
                 eval_callback_episodes=1, eval_episodes=1, held_out=(), progress_bar=False,
                 tensorboard=False, plots=False,
                 hyperparams={"n_steps": "64", "batch_size": 64, "n_epochs": 2,
                              "policy_kwargs": "{log_std_init: 0.0, net_arch: [16]}"})  # fmt: skip
    comparison = training.main(training.Args(out=str(out), total_timesteps=256, **small))
    assert "ppo_lag_residual" in comparison
    checkpoint = PPOLagrangian.load(out / "checkpoints" / "ppo_lag_256_steps.zip", device="cpu")
    assert checkpoint.cost_limit == 0.0 and checkpoint.lagrange_multiplier > 0.0
    resumed = training.main(training.Args(resume=str(out), total_timesteps=384, **small))
    assert resumed["meta"]["total_timesteps"] == 384
    last = PPOLagrangian.load(out / "last_model.zip", device="cpu")
    assert last.lagrangian.integral > checkpoint.lagrangian.integral  # continued, not restarted
    policy = load_policy(out)
    assert policy.algo == "ppo_lag" and isinstance(policy.model, PPOLagrangian)
    again = evaluate(policy, policy.config, n_episodes=1, seed=1000).summary()
    assert again["reward_mean"] == pytest.approx(resumed["ppo_lag_residual"]["reward_mean"],
                                                 abs=1e-9)  # fmt: skip
    assert json.loads((out / "args.json").read_text())["cost_limit"] == 0.0
    assert [g.label for g in group_runs([out])] == ["ppo_lag_residual"]


def test_costs_of_the_env_constraints_reach_the_buffer():
    """With the env's own constraints (as the safe tasks, rrr3_gym.SAFE_TASKS, carry them;
    here limits that bind within 16 steps) the buffer's costs are the env's info["cost"]:
    replayed step by step in a single env of the same kwargs and seed."""
    from agents.sb3_vec_env import RRR3SB3VecEnv

    kwargs = dict(controller="afcail", constraints=dict(torque_limit=30.0, tracking_tube=0.02))
    venv = RRR3SB3VecEnv(2, info_keys=("cost",), **kwargs)
    venv.seed(0)
    model = PPOLagrangian("MlpPolicy", venv, cost_limit=1.0, **TINY)
    buffer = collect_one_rollout(model)
    clipped = np.clip(buffer.actions, -1.0, 1.0)
    for i in range(2):
        env = gym.make("RRR3Track-v0", **kwargs)
        env.reset(seed=i)
        costs = [env.step(a)[4]["cost"] for a in clipped[:, i]]
        np.testing.assert_array_equal(buffer.costs[:, i], np.float32(costs))
    assert 0 < buffer.costs.mean() < 2  # neither none nor both terms at every step


def test_the_benchmark_sums_the_envs_own_costs_and_rewards():
    """scripts/ppo_lag_benchmark.py: an episode's cost and return are the sums of the single
    env's info["cost"] and rewards on the same seed (here 20-step episodes, the base alone,
    limits that bind), and a bad --cost-limit is named."""
    from conftest import load_script

    from agents.evaluation import ZeroResidualPolicy

    bench = load_script("scripts/ppo_lag_benchmark.py")
    kwargs = dict(controller="afcail", constraints=dict(torque_limit=30.0, tracking_tube=0.02))
    costs, returns = bench.episode_costs_and_returns(ZeroResidualPolicy(), kwargs, 2, seed=7,
                                                     max_episode_steps=20)  # fmt: skip
    for i in range(2):
        env = gym.make("RRR3Track-v0", **kwargs)
        env.reset(seed=7 + i)
        steps = [env.step(np.zeros(3, np.float32)) for _ in range(20)]
        assert costs[i] == sum(s[4]["cost"] for s in steps) > 0
        assert returns[i] == pytest.approx(sum(float(s[1]) for s in steps), rel=1e-6)
    with pytest.raises(InvalidInputError, match="--cost-limit must be a finite number >= 0"):
        bench.main(["--env-id", "RRR3TrackAFCAILSafe-v0", "--cost-limit", "-1", "--out", "x"])


def test_the_afc_base_entries_are_ppos_afc_realistic_values():
    """hyperparams/safe_afc_base/: the safe realistic task's PPO-Lagrangian and PPO entries
    for the residual on AFC (train.py --base afc) are hyperparams/ppo.yml's
    RRR3TrackAFCRealistic-v0 entry at a 400 k budget, PPO-Lagrangian's with ppo_lag.yml's
    own keys and slower multiplier gains (the file's header says why)."""
    folder = HYPERPARAMS / "safe_afc_base"
    own = {k: v for k, v in load_hyperparams("ppo_lag", "default").items()
           if k not in load_hyperparams("ppo", "RRR3TrackAFCAIL-v0")}  # fmt: skip
    assert set(own) == {"cost_gamma", "cost_gae_lambda", "lagrangian_kp", "lagrangian_ki",
                        "lagrangian_kd", "initial_lagrange_multiplier"}  # fmt: skip
    afc = load_hyperparams("ppo", "RRR3TrackAFCRealistic-v0")
    env_id = "RRR3TrackAFCAILSafeRealistic-v0"
    afc = {**afc, "n_timesteps": 4e5}
    slower = dict(lagrangian_kp=0.05, lagrangian_ki=0.002, lagrangian_kd=0.0)
    assert load_hyperparams("ppo", env_id, folder / "ppo.yml") == afc
    assert load_hyperparams("ppo_lag", env_id, folder / "ppo_lag.yml") == {**afc, **own, **slower}


def test_the_afcail_base_ppo_entry_is_the_shipped_runs_values():
    """hyperparams/safe_afcail_base/ppo.yml: the safe realistic task's unconstrained PPO
    entry on AFCAIL is hyperparams/ppo.yml's RRR3TrackAFCAILRealistic-v0 entry, and the
    values every shipped run of the safe board's ``ppo_residual`` trained with."""
    import json

    from conftest import ROOT

    env_id = "RRR3TrackAFCAILSafeRealistic-v0"
    values = load_hyperparams("ppo", env_id, HYPERPARAMS / "safe_afcail_base" / "ppo.yml")
    assert values == load_hyperparams("ppo", "RRR3TrackAFCAILRealistic-v0")
    runs = sorted((ROOT / "leaderboard" / env_id / "trained" / "ppo_residual").glob("seed*"))
    assert len(runs) == 10
    for run in runs:
        args = json.loads((run / "args.json").read_text())
        assert args["resolved_hyperparams"] == json.loads(json.dumps(values)), run.name
