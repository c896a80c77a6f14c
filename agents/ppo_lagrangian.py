"""PPO-Lagrangian on stable-baselines3: PPO that maximizes the return subject to a budget on
the expected episode cost, ``E[sum_t c_t] <= cost_limit``, with a Lagrange multiplier
λ ≥ 0 set by the PID Lagrangian of Stooke, Achiam & Abbeel 2020 ("Responsive Safety in
Reinforcement Learning by PID Lagrangian Methods", ICML; its Algorithm 2). sb3-contrib has
no Lagrangian method, so it is built here on SB3's PPO::

    from agents.ppo_lagrangian import PPOLagrangian
    model = PPOLagrangian("MlpPolicy", venv, cost_limit=25.0)   # venv's infos carry "cost"
    model.learn(100_000)
    model.lagrange_multiplier                                   # λ after the last update

**Costs.** Every step's ``info["cost"]`` (a float per agent step: Safety-Gymnasium's and
safe-control-gym's convention) is read from the VecEnv's infos, the list of dicts SB3's
``DummyVecEnv`` returns as much as :class:`agents.sb3_vec_env.RRR3SB3VecEnv` (which passes
it with ``info_keys=("cost",)``). A step without it is an error naming the env
(:class:`~rrr3_gym.errors.MissingInfoError`). Costs are used raw (``VecNormalize`` scales
rewards only).

**What is added to PPO.**

- A cost critic V_c(s): a separate network of the value net's architecture (the ``vf``
  layers of ``net_arch`` and a linear head; :class:`CostActorCriticPolicy`), fitted to
  the cost returns with the value loss's weight ``vf_coef``. Its gradient is clipped to
  ``max_grad_norm`` on its own: costs are not normalized, so in one joint norm its
  gradient would shrink the actor's step.
- The rollout buffer (:class:`CostRolloutBuffer`) stores the per-step costs and cost
  values and computes the cost advantages A_c and returns by GAE (:func:`gae`), with
  ``cost_gamma`` and ``cost_gae_lambda`` (default: the reward's ``gamma`` and
  ``gae_lambda``). A time-limit truncation bootstraps the cost with
  ``cost_gamma * V_c(terminal observation)``, as SB3 does for the reward.
- The policy loss is PPO's clipped surrogate on the combined advantage
  ``A = (A_r - λ A_c) / (1 + λ)`` (the normalized form of OmniSafe and of Stooke et al.'s
  code: dividing by 1 + λ keeps the advantage's scale, hence the step size the clip range
  and learning rate were tuned for, bounded as λ grows; at λ = 0 it is PPO's loss). A_r is
  standardized per minibatch as SB3 does (``normalize_advantage``); A_c is only centered
  (its minibatch mean subtracted, as Safety Starter Agents and OmniSafe do): scaling it to
  unit variance would blow the cost critic's noise up to full size where costs are (almost)
  all zero.

**The multiplier** (:class:`PIDLagrangian`, once per rollout, before the policy update):
with the rollout's mean episode cost J_c and Δ = J_c - cost_limit,
``I ← max(0, I + K_i Δ)``, ``∂ = max(0, J_c - J_c,prev)``,
``λ = max(0, K_p Δ + I + K_d ∂)``; ``I`` starts at ``initial_lagrange_multiplier`` and the
first update has no derivative term (no previous cost). ``K_p = K_d = 0`` is plain dual
ascent, λ ← max(0, λ + K_i (J_c - cost_limit)).

**Episode cost** J_c: an episode's cost is the sum of its per-step costs (undiscounted, as
the budget is); J_c is the mean over the episodes that finished in the rollout. A rollout in
which no episode finished (episodes longer than ``n_steps``) gives the estimate
``mean per-step cost of the rollout × L``, L the mean length of the last
``stats_window_size`` finished episodes, or, before any episode has finished, the mean
length of the running episodes so far (a lower bound of the episode length, so the first
estimate is low rather than high).

**Logged** (SB3's logger): ``train/lagrange_multiplier``, ``train/episode_cost`` (the J_c
of the update, ``train/episode_cost_estimated`` 1 when it was the estimate),
``train/cost_value_loss``, ``train/cost_explained_variance``; ``rollout/ep_cost_mean``
(the mean cost of the last ``stats_window_size`` finished episodes, as
``rollout/ep_rew_mean``).

**Saved** with the model (``model.save`` / :meth:`PPOLagrangian.load`): the cost critic (in
the policy's parameters), λ and the PID state, so a resumed run continues the multiplier.
"""

from __future__ import annotations

import math
from collections import deque
from typing import ClassVar, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import MlpExtractor
from stable_baselines3.common.utils import explained_variance, obs_as_tensor, safe_mean
from torch import nn
from torch.nn import functional as F

from rrr3_gym._validate import is_real
from rrr3_gym.errors import InvalidInputError, MissingInfoError

__all__ = [
    "PPOLagrangian",
    "PIDLagrangian",
    "CostActorCriticPolicy",
    "CostRolloutBuffer",
    "CostRolloutBufferSamples",
    "gae",
]

COST_KEY = "cost"
"""The info entry of a step's cost (Safety-Gymnasium's ``info["cost"]``)."""


def _non_negative(name: str, value) -> float:
    """``value`` as a float, or an error naming ``name`` if it is not a finite number >= 0."""
    if not is_real(value) or not (0.0 <= float(value) < math.inf):
        raise InvalidInputError(f"{name} must be a finite number >= 0, got {value!r}")
    return float(value)


def _unit_interval(name: str, value) -> float:
    if not is_real(value) or not (0.0 <= float(value) <= 1.0):
        raise InvalidInputError(f"{name} must be a number in [0, 1], got {value!r}")
    return float(value)


# --- the multiplier -------------------------------------------------------------------------


class PIDLagrangian:
    """The Lagrange multiplier λ ≥ 0 of one cost constraint, set by a PID controller on the
    constraint's violation (Stooke et al. 2020, Algorithm 2; module docstring).

    Args:
        kp, ki, kd: the proportional, integral and derivative gains (≥ 0) [λ per unit of
            episode cost]; ``kp = kd = 0``: gradient ascent on the dual with step ``ki``.
        initial: λ before the first update, the integral's start value (≥ 0).
    """

    def __init__(self, kp: float = 0.1, ki: float = 0.01, kd: float = 0.01,
                 initial: float = 0.0) -> None:  # fmt: skip
        self.kp = _non_negative("lagrangian_kp", kp)
        self.ki = _non_negative("lagrangian_ki", ki)
        self.kd = _non_negative("lagrangian_kd", kd)
        self.initial = _non_negative("initial_lagrange_multiplier", initial)
        self.reset()

    def reset(self) -> None:
        """Back to λ = ``initial``, no integral beyond it, no previous cost."""
        self.integral = self.initial
        self.previous_cost: float | None = None
        self.multiplier = self.initial

    def update(self, episode_cost: float, cost_limit: float) -> float:
        """One step of the controller with the measured mean episode cost; returns λ."""
        delta = float(episode_cost) - float(cost_limit)
        self.integral = max(0.0, self.integral + self.ki * delta)
        # the first update has no previous cost: no derivative kick from an assumed 0
        rise = 0.0 if self.previous_cost is None else max(0.0, episode_cost - self.previous_cost)
        self.multiplier = max(0.0, self.kp * delta + self.integral + self.kd * rise)
        self.previous_cost = float(episode_cost)
        return self.multiplier

    def __repr__(self) -> str:
        return (f"PIDLagrangian(kp={self.kp}, ki={self.ki}, kd={self.kd}, initial={self.initial}"
                f"; multiplier={self.multiplier}, integral={self.integral})")  # fmt: skip


# --- the rollout buffer ---------------------------------------------------------------------


def gae(rewards, values, episode_starts, last_values, dones, gamma: float, gae_lambda: float):
    """Generalized advantage estimation (Schulman et al. 2016, Eq. 16) over a rollout of
    shape ``(T, N)``, SB3's convention: ``episode_starts[t]`` marks a step that began an
    episode, ``last_values`` (N,) is V(s_T) after the last step and ``dones`` (N,) whether
    that step ended its episode. δ_t = r_t + γ V(s_{t+1}) (1 - d_{t+1}) - V(s_t) and
    A_t = δ_t + γ λ (1 - d_{t+1}) A_{t+1}; returns ``(advantages, returns)``, returns =
    advantages + values (the TD(λ) targets)."""
    steps = rewards.shape[0]
    advantages = np.zeros_like(rewards, dtype=np.float32)
    last = 0.0
    for t in reversed(range(steps)):
        if t == steps - 1:
            not_done, next_values = 1.0 - dones.astype(np.float32), last_values
        else:
            not_done, next_values = 1.0 - episode_starts[t + 1], values[t + 1]
        delta = rewards[t] + gamma * next_values * not_done - values[t]
        last = delta + gamma * gae_lambda * not_done * last
        advantages[t] = last
    return advantages, advantages + values


class CostRolloutBufferSamples(NamedTuple):
    """SB3's ``RolloutBufferSamples`` and the cost critic's targets."""

    observations: th.Tensor
    actions: th.Tensor
    old_values: th.Tensor
    old_log_prob: th.Tensor
    advantages: th.Tensor
    returns: th.Tensor
    old_cost_values: th.Tensor
    cost_advantages: th.Tensor
    cost_returns: th.Tensor


class CostRolloutBuffer(RolloutBuffer):
    """SB3's ``RolloutBuffer`` that also stores each step's cost and cost value and computes
    the cost advantages and returns by GAE (:func:`gae`) with ``cost_gamma`` and
    ``cost_gae_lambda`` (None: the reward's ``gamma`` / ``gae_lambda``). Arrays ``costs``,
    ``cost_values``, ``cost_advantages``, ``cost_returns``: (n_steps, n_envs)."""

    _COST_ARRAYS = ("cost_values", "cost_advantages", "cost_returns")

    def __init__(self, *args, cost_gamma: float | None = None,
                 cost_gae_lambda: float | None = None, **kwargs) -> None:  # fmt: skip
        super().__init__(*args, **kwargs)
        self.cost_gamma = self.gamma if cost_gamma is None else cost_gamma
        self.cost_gae_lambda = self.gae_lambda if cost_gae_lambda is None else cost_gae_lambda

    def reset(self) -> None:
        shape = (self.buffer_size, self.n_envs)
        self.costs = np.zeros(shape, dtype=np.float32)
        for name in self._COST_ARRAYS:
            setattr(self, name, np.zeros(shape, dtype=np.float32))
        super().reset()

    def add(self, *args, cost: np.ndarray, cost_value: th.Tensor) -> None:
        """SB3's ``add`` (obs, action, reward, episode_start, value, log_prob) and the step's
        ``cost`` (n_envs,) and cost values V_c(s) (n_envs, 1)."""
        self.costs[self.pos] = np.asarray(cost, dtype=np.float32)
        self.cost_values[self.pos] = cost_value.clone().cpu().numpy().flatten()
        super().add(*args)

    def compute_cost_returns_and_advantage(self, last_cost_values: th.Tensor,
                                           dones: np.ndarray) -> None:  # fmt: skip
        """The cost counterpart of ``compute_returns_and_advantage`` (GAE on the costs)."""
        self.cost_advantages, self.cost_returns = gae(
            self.costs, self.cost_values, self.episode_starts,
            last_cost_values.clone().cpu().numpy().flatten(), dones,
            self.cost_gamma, self.cost_gae_lambda,
        )  # fmt: skip

    def get(self, batch_size: int | None = None):
        if not self.generator_ready:  # SB3's get flattens its own arrays, these here
            for name in self._COST_ARRAYS:
                setattr(self, name, self.swap_and_flatten(getattr(self, name)))
        yield from super().get(batch_size)

    def _get_samples(self, batch_inds: np.ndarray, env=None) -> CostRolloutBufferSamples:
        base = super()._get_samples(batch_inds, env)
        extra = (getattr(self, name)[batch_inds].flatten() for name in self._COST_ARRAYS)
        return CostRolloutBufferSamples(*base, *map(self.to_torch, extra))


# --- the policy -----------------------------------------------------------------------------


class CostActorCriticPolicy(ActorCriticPolicy):
    """SB3's ``ActorCriticPolicy`` with a cost critic V_c(s): a separate network of the
    value net's architecture (``net_arch``'s ``vf`` layers, ``activation_fn``, a linear head;
    orthogonal init with SB3's gains), on the value net's features. Acting is the actor's
    alone (``predict`` is PPO's). The cost critic is initialized from its own random stream
    (derived from torch's seed), so the actor, the value net and the sampled actions are
    those of a PPO with the same seed."""

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        with th.random.fork_rng(devices=[]):
            th.set_rng_state(th.Generator().manual_seed(th.initial_seed() + 1).get_state())
            extractor = MlpExtractor(self.features_dim, net_arch=self.net_arch,
                                     activation_fn=self.activation_fn, device=self.device)  # fmt: skip
            self.cost_mlp = extractor.value_net
            self.cost_value_net = nn.Linear(extractor.latent_dim_vf, 1)
            if self.ortho_init:
                self.cost_mlp.apply(lambda m: self.init_weights(m, gain=np.sqrt(2)))
                self.cost_value_net.apply(lambda m: self.init_weights(m, gain=1.0))
        # the optimizer of SB3's _build, now over the cost critic too
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1),
                                              **self.optimizer_kwargs)  # fmt: skip

    def predict_cost_values(self, obs) -> th.Tensor:
        """V_c(s): (batch, 1) expected discounted cost from the observations ``obs``."""
        features = super().extract_features(obs, self.vf_features_extractor)
        return self.cost_value_net(self.cost_mlp(features))

    def cost_critic_parameters(self) -> list[nn.Parameter]:
        """The cost critic's parameters (its gradient is clipped on its own)."""
        return [*self.cost_mlp.parameters(), *self.cost_value_net.parameters()]


# --- the algorithm --------------------------------------------------------------------------


def _env_name(env) -> str:
    """A VecEnv named for an error message: its innermost env's class, a gymnasium env's id,
    the project's env kwargs."""
    inner = getattr(env, "unwrapped", env)
    name = type(inner).__name__
    envs = getattr(inner, "envs", None)
    if envs:
        spec = getattr(envs[0], "spec", None)
        name += f" of {spec.id if spec is not None else type(envs[0].unwrapped).__name__}"
    config = getattr(inner, "config", None)
    if hasattr(config, "to_kwargs"):
        name += f" (env kwargs {config.to_kwargs()})"
    return name


def _missing_cost(env, detail: str) -> MissingInfoError:
    """The error of a step without ``info["cost"]``, naming the env."""
    return MissingInfoError(
        f"PPOLagrangian needs info[{COST_KEY!r}] (a float per agent step, Safety-Gymnasium's "
        f"convention) in every step's info; {_env_name(env)}: {detail}. Train on a task that "
        f"reports costs, or wrap the env to add them",
        keys=(COST_KEY,),
    )


class PPOLagrangian(PPO):
    """PPO-Lagrangian (module docstring): PPO's arguments and

    Args:
        cost_limit: the budget on the expected episode cost (sum of ``info["cost"]`` over an
            episode), a finite number ≥ 0. Required.
        cost_gamma, cost_gae_lambda: the costs' discount and GAE λ (None: ``gamma`` and
            ``gae_lambda``).
        lagrangian_kp, lagrangian_ki, lagrangian_kd: the PID gains of λ (:class:`PIDLagrangian`).
        initial_lagrange_multiplier: λ before the first update.

    The policy must be a :class:`CostActorCriticPolicy` (``"MlpPolicy"`` names it).
    """

    policy_aliases: ClassVar[dict[str, type]] = {"MlpPolicy": CostActorCriticPolicy}
    rollout_buffer: CostRolloutBuffer
    policy: CostActorCriticPolicy

    def __init__(self, policy, env, *args, cost_limit: float | None = None,
                 cost_gamma: float | None = None, cost_gae_lambda: float | None = None,
                 lagrangian_kp: float = 0.1, lagrangian_ki: float = 0.01,
                 lagrangian_kd: float = 0.01, initial_lagrange_multiplier: float = 0.0,
                 _init_setup_model: bool = True, **kwargs) -> None:  # fmt: skip
        if kwargs.get("rollout_buffer_class") is not None:
            raise InvalidInputError("PPOLagrangian: rollout_buffer_class is its own "
                                    "CostRolloutBuffer (leave it out)")  # fmt: skip
        super().__init__(policy, env, *args, _init_setup_model=False, **kwargs)
        if _init_setup_model:  # SB3's load builds an empty model, then sets what was saved
            if cost_limit is None:
                raise InvalidInputError("PPOLagrangian needs cost_limit (the budget on the "
                                        "expected episode cost)")  # fmt: skip
            cost_limit = _non_negative("cost_limit", cost_limit)
        self.cost_limit = cost_limit
        self.cost_gamma = self.gamma if cost_gamma is None else _unit_interval(
            "cost_gamma", cost_gamma)  # fmt: skip
        self.cost_gae_lambda = self.gae_lambda if cost_gae_lambda is None else _unit_interval(
            "cost_gae_lambda", cost_gae_lambda)  # fmt: skip
        self.lagrangian = PIDLagrangian(lagrangian_kp, lagrangian_ki, lagrangian_kd,
                                        initial_lagrange_multiplier)  # fmt: skip
        self.rollout_buffer_class = CostRolloutBuffer
        self.rollout_buffer_kwargs = {**self.rollout_buffer_kwargs, "cost_gamma": self.cost_gamma,
                                      "cost_gae_lambda": self.cost_gae_lambda}  # fmt: skip
        self.ep_cost_buffer: deque = deque(maxlen=self._stats_window_size)
        self.ep_cost_length_buffer: deque = deque(maxlen=self._stats_window_size)
        self._rollout_cost = (0.0, True)  # (J_c of the last rollout, whether estimated)
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        # here, not in __init__: SB3's load builds the model without an env, then sets the
        # saved spaces and calls this
        if isinstance(self.observation_space, spaces.Dict):
            raise InvalidInputError("PPOLagrangian supports flat (Box) observations, not Dict")
        super()._setup_model()
        if not isinstance(self.policy, CostActorCriticPolicy):
            raise InvalidInputError(f"PPOLagrangian's policy must be a CostActorCriticPolicy "
                                    f"(or 'MlpPolicy'), got {type(self.policy).__name__}")  # fmt: skip

    @property
    def lagrange_multiplier(self) -> float:
        """λ, the cost's weight in the policy loss."""
        return self.lagrangian.multiplier

    def _excluded_save_params(self) -> list[str]:
        # the running episodes' sums belong to the env's episodes: a loaded model restarts them
        return [*super()._excluded_save_params(), "_running_cost", "_running_length",
                "_finished_costs", "_rollout_step_costs"]  # fmt: skip

    def _setup_learn(self, total_timesteps, callback=None, reset_num_timesteps=True,
                     tb_log_name="run", progress_bar=False):  # fmt: skip
        resets_env = reset_num_timesteps or self._last_obs is None  # as SB3's _setup_learn
        out = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name,
                                   progress_bar)  # fmt: skip
        if resets_env or getattr(self, "_running_cost", None) is None:
            self._running_cost = np.zeros(self.n_envs)
            self._running_length = np.zeros(self.n_envs, dtype=np.int64)
        return out

    # --- rollouts -----------------------------------------------------------------------

    def _step_costs(self, env, infos) -> np.ndarray:
        """(n_envs,) ``info["cost"]`` of each env's step; a missing or non-finite cost is an
        error naming the env."""
        costs = np.empty(len(infos))
        for i, info in enumerate(infos):
            if COST_KEY not in info:
                raise _missing_cost(env, f"env {i} gave none (its info keys: {sorted(info)})")
            costs[i] = float(info[COST_KEY])
        if not np.all(np.isfinite(costs)):
            raise InvalidInputError(f"info[{COST_KEY!r}] must be finite, got {costs.tolist()} "
                                    f"from {_env_name(env)}")  # fmt: skip
        return costs

    def _track_episodes(self, costs: np.ndarray, dones: np.ndarray) -> None:
        """Add the step's costs to the running episodes; record the finished ones."""
        self._running_cost += costs
        self._running_length += 1
        self._rollout_step_costs.append(costs.mean())
        for i in np.flatnonzero(dones):
            self._finished_costs.append(float(self._running_cost[i]))
            self.ep_cost_buffer.append(float(self._running_cost[i]))
            self.ep_cost_length_buffer.append(int(self._running_length[i]))
        self._running_cost[dones] = 0.0
        self._running_length[dones] = 0

    def _rollout_episode_cost(self) -> tuple[float, bool]:
        """(J_c, estimated): the mean cost of the rollout's finished episodes, or the estimate
        of a rollout without one (module docstring)."""
        if self._finished_costs:
            return float(np.mean(self._finished_costs)), False
        if self.ep_cost_length_buffer:
            length = float(np.mean(self.ep_cost_length_buffer))
        else:
            length = float(np.mean(self._running_length))
        return float(np.mean(self._rollout_step_costs)) * length, True

    def collect_rollouts(self, env, callback, rollout_buffer: CostRolloutBuffer,
                         n_rollout_steps: int) -> bool:  # fmt: skip
        """SB3's ``OnPolicyAlgorithm.collect_rollouts`` (2.x) with the costs: each step's
        ``info["cost"]`` and V_c(s) go into the buffer, a truncation bootstraps the cost with
        the cost critic, the episodes' costs are summed, and GAE runs on the costs too."""
        assert self._last_obs is not None, "No previous observation was provided"
        self.policy.set_training_mode(False)
        n_steps = 0
        rollout_buffer.reset()
        self._finished_costs: list[float] = []
        self._rollout_step_costs: list[float] = []  # the raw costs (no truncation bootstrap)
        if self.use_sde:
            self.policy.reset_noise(env.num_envs)
        callback.on_rollout_start()
        while n_steps < n_rollout_steps:
            if self.use_sde and self.sde_sample_freq > 0 and n_steps % self.sde_sample_freq == 0:
                self.policy.reset_noise(env.num_envs)
            with th.no_grad():
                obs_tensor = obs_as_tensor(self._last_obs, self.device)
                actions, values, log_probs = self.policy(obs_tensor)
                cost_values = self.policy.predict_cost_values(obs_tensor)
            actions = actions.cpu().numpy()
            clipped_actions = actions
            if isinstance(self.action_space, spaces.Box):
                if self.policy.squash_output:
                    clipped_actions = self.policy.unscale_action(clipped_actions)
                else:
                    clipped_actions = np.clip(
                        actions, self.action_space.low, self.action_space.high
                    )
            try:
                new_obs, rewards, dones, infos = env.step(clipped_actions)
            except MissingInfoError as error:  # the batched env asked for a cost it lacks
                if COST_KEY not in error.keys:
                    raise
                raise _missing_cost(env, str(error)) from error
            self.num_timesteps += env.num_envs
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            self._update_info_buffer(infos, dones)
            costs = self._step_costs(env, infos)
            self._track_episodes(costs, dones)
            n_steps += 1
            if isinstance(self.action_space, spaces.Discrete):
                actions = actions.reshape(-1, 1)
            # a time limit is no terminal state: bootstrap reward and cost, as SB3 does
            for idx, done in enumerate(dones):
                if (done and infos[idx].get("terminal_observation") is not None
                        and infos[idx].get("TimeLimit.truncated", False)):  # fmt: skip
                    terminal_obs = self.policy.obs_to_tensor(infos[idx]["terminal_observation"])[0]
                    with th.no_grad():
                        terminal_value = self.policy.predict_values(terminal_obs)[0]
                        terminal_cost_value = self.policy.predict_cost_values(terminal_obs)[0]
                    rewards[idx] += self.gamma * terminal_value
                    costs[idx] += self.cost_gamma * float(terminal_cost_value)
            rollout_buffer.add(self._last_obs, actions, rewards, self._last_episode_starts,
                               values, log_probs, cost=costs, cost_value=cost_values)  # fmt: skip
            self._last_obs = new_obs
            self._last_episode_starts = dones
        with th.no_grad():
            obs_tensor = obs_as_tensor(new_obs, self.device)
            values = self.policy.predict_values(obs_tensor)
            cost_values = self.policy.predict_cost_values(obs_tensor)
        rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)
        rollout_buffer.compute_cost_returns_and_advantage(cost_values, dones)
        self._rollout_cost = self._rollout_episode_cost()
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True

    def dump_logs(self, iteration: int = 0) -> None:
        if self.ep_cost_buffer:
            self.logger.record("rollout/ep_cost_mean", safe_mean(list(self.ep_cost_buffer)))
        super().dump_logs(iteration)

    # --- the update ---------------------------------------------------------------------

    def update_lagrange_multiplier(self) -> float:
        """λ from the last rollout's mean episode cost (:class:`PIDLagrangian`); logged."""
        episode_cost, estimated = self._rollout_cost
        multiplier = self.lagrangian.update(episode_cost, self.cost_limit)
        self.logger.record("train/lagrange_multiplier", multiplier)
        self.logger.record("train/episode_cost", episode_cost)
        self.logger.record("train/episode_cost_estimated", int(estimated))
        return multiplier

    def train(self) -> None:
        """SB3's ``PPO.train`` (2.x) on the combined advantage (A_r - λ A_c) / (1 + λ) after
        the multiplier's update, with the cost critic's loss (module docstring)."""
        multiplier = self.update_lagrange_multiplier()
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        clip_range = self.clip_range(self._current_progress_remaining)
        if self.clip_range_vf is not None:
            clip_range_vf = self.clip_range_vf(self._current_progress_remaining)
        cost_params = self.policy.cost_critic_parameters()
        cost_ids = {id(p) for p in cost_params}
        main_params = [p for p in self.policy.parameters() if id(p) not in cost_ids]
        entropy_losses, pg_losses, value_losses, cost_value_losses = [], [], [], []
        clip_fractions = []
        continue_training = True
        for epoch in range(self.n_epochs):
            approx_kl_divs = []
            for data in self.rollout_buffer.get(self.batch_size):
                actions = data.actions
                if isinstance(self.action_space, spaces.Discrete):
                    actions = data.actions.long().flatten()
                values, log_prob, entropy = self.policy.evaluate_actions(data.observations, actions)
                values = values.flatten()
                cost_values = self.policy.predict_cost_values(data.observations).flatten()
                advantages, cost_advantages = data.advantages, data.cost_advantages
                if self.normalize_advantage and len(advantages) > 1:
                    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
                    cost_advantages = cost_advantages - cost_advantages.mean()
                advantages = (advantages - multiplier * cost_advantages) / (1.0 + multiplier)
                ratio = th.exp(log_prob - data.old_log_prob)
                policy_loss_1 = advantages * ratio
                policy_loss_2 = advantages * th.clamp(ratio, 1 - clip_range, 1 + clip_range)
                policy_loss = -th.min(policy_loss_1, policy_loss_2).mean()
                pg_losses.append(policy_loss.item())
                clip_fractions.append(th.mean((th.abs(ratio - 1) > clip_range).float()).item())
                if self.clip_range_vf is None:
                    values_pred = values
                else:
                    values_pred = data.old_values + th.clamp(values - data.old_values,
                                                             -clip_range_vf, clip_range_vf)  # fmt: skip
                value_loss = F.mse_loss(data.returns, values_pred)
                value_losses.append(value_loss.item())
                cost_value_loss = F.mse_loss(data.cost_returns, cost_values)
                cost_value_losses.append(cost_value_loss.item())
                entropy_loss = -th.mean(-log_prob) if entropy is None else -th.mean(entropy)
                entropy_losses.append(entropy_loss.item())
                loss = (policy_loss + self.ent_coef * entropy_loss
                        + self.vf_coef * (value_loss + cost_value_loss))  # fmt: skip
                with th.no_grad():
                    log_ratio = log_prob - data.old_log_prob
                    approx_kl_div = th.mean((th.exp(log_ratio) - 1) - log_ratio).cpu().numpy()
                    approx_kl_divs.append(approx_kl_div)
                if self.target_kl is not None and approx_kl_div > 1.5 * self.target_kl:
                    continue_training = False
                    if self.verbose >= 1:
                        print(f"Early stopping at step {epoch} due to reaching max kl: "
                              f"{approx_kl_div:.2f}")  # fmt: skip
                    break
                self.policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(main_params, self.max_grad_norm)
                th.nn.utils.clip_grad_norm_(cost_params, self.max_grad_norm)
                self.policy.optimizer.step()
            self._n_updates += 1
            if not continue_training:
                break
        buffer = self.rollout_buffer
        record = self.logger.record
        record("train/entropy_loss", np.mean(entropy_losses))
        record("train/policy_gradient_loss", np.mean(pg_losses))
        record("train/value_loss", np.mean(value_losses))
        record("train/cost_value_loss", np.mean(cost_value_losses))
        record("train/approx_kl", np.mean(approx_kl_divs))
        record("train/clip_fraction", np.mean(clip_fractions))
        record("train/loss", loss.item())
        record("train/explained_variance",
               explained_variance(buffer.values.flatten(), buffer.returns.flatten()))  # fmt: skip
        record("train/cost_explained_variance",
               explained_variance(buffer.cost_values.flatten(), buffer.cost_returns.flatten()))  # fmt: skip
        if hasattr(self.policy, "log_std"):
            record("train/std", th.exp(self.policy.log_std).mean().item())
        record("train/n_updates", self._n_updates, exclude="tensorboard")
        record("train/clip_range", clip_range)
        if self.clip_range_vf is not None:
            record("train/clip_range_vf", clip_range_vf)

    def learn(self, total_timesteps: int, callback=None, log_interval: int = 1,
              tb_log_name: str = "PPOLagrangian", reset_num_timesteps: bool = True,
              progress_bar: bool = False) -> PPOLagrangian:  # fmt: skip
        return super().learn(total_timesteps=total_timesteps, callback=callback,
                             log_interval=log_interval, tb_log_name=tb_log_name,
                             reset_num_timesteps=reset_num_timesteps,
                             progress_bar=progress_bar)  # fmt: skip
