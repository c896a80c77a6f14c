"""Policies that can adapt to the robot each episode draws: the stable-baselines3 side of the
observation history (:mod:`rrr3_gym.wrappers`) and of the asymmetric actor-critic.

- :class:`VecObservationHistory`: a VecEnv's observations with the last ``k`` measured
  observations and actions (the layout of :mod:`rrr3_gym.wrappers`, the same
  :class:`~rrr3_gym.wrappers.HistoryBuffer`; SB3's same-step autoreset).
- :class:`VecPrivilegedObservation`: the observations with the drawn robot's parameters
  appended (:meth:`rrr3_gym.envs.vector.RRR3TrackVectorEnv.episode_parameters`, 30 entries:
  masses, inertias, links, payload, friction, noise, latencies, torque limit).
- :class:`AsymmetricActorCriticPolicy`: PPO's policy whose critic reads the whole
  observation and whose actor reads it with the privileged tail zeroed
  (:class:`MaskPrivileged`): the value function knows the robot, the policy acts on what it
  measures (asymmetric actor-critic, Pinto et al. 2018, "Asymmetric Actor Critic for
  Image-Based Robot Learning"). The actor never depends on the tail, so at deployment
  (:class:`agents.policy.LearnedPolicy`) the tail is filled with zeros.
"""

from __future__ import annotations

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import VecEnvWrapper

from agents.policy import PRIVILEGED_DIM
from rrr3_gym.errors import InvalidInputError
from rrr3_gym.wrappers import HistoryBuffer, history_space

__all__ = [
    "VecObservationHistory",
    "VecPrivilegedObservation",
    "MaskPrivileged",
    "AsymmetricActorCriticPolicy",
]


class VecObservationHistory(VecEnvWrapper):
    """The last ``history`` observations and actions beside the current observation
    (:mod:`rrr3_gym.wrappers`'s layout). SB3 resets a finished robot in the same step: its
    ``terminal_observation`` is stacked on the episode's own past, then its history
    restarts from the new episode's first observation."""

    def __init__(self, venv, history: int) -> None:
        space = history_space(venv.observation_space, venv.action_space, history)
        super().__init__(venv, observation_space=space)
        act = venv.action_space
        self.buffer = HistoryBuffer(venv.num_envs, venv.observation_space.shape[0],
                                    act.shape[0], history, act.low, act.high)  # fmt: skip
        self._obs: np.ndarray | None = None
        self._actions: np.ndarray | None = None

    def reset(self):
        self._obs = np.asarray(self.venv.reset(), dtype=np.float64)
        self.buffer.reset(np.ones(self.num_envs, dtype=bool), self._obs)
        return self.buffer.stacked(self._obs)

    def step_async(self, actions: np.ndarray) -> None:
        if self._obs is None:
            raise InvalidInputError("VecObservationHistory: call reset() before step()")
        self._actions = np.asarray(actions, dtype=np.float64)
        self.venv.step_async(actions)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        obs = np.asarray(obs, dtype=np.float64)
        self.buffer.push(self._obs, self._actions.reshape(self.num_envs, -1))
        for i in np.flatnonzero(dones):
            if "terminal_observation" in infos[i]:
                last = np.array(obs)
                last[i] = infos[i]["terminal_observation"]
                infos[i]["terminal_observation"] = self.buffer.stacked(last)[i]
        self.buffer.reset(dones, obs)
        self._obs = obs
        return self.buffer.stacked(obs), rewards, dones, infos


class VecPrivilegedObservation(VecEnvWrapper):
    """The observations with each robot's episode parameters appended (module docstring);
    ``venv`` must reach an env with ``episode_parameters()`` (the batched
    :class:`~agents.sb3_vec_env.RRR3SB3VecEnv`). A robot's ``terminal_observation`` carries
    the robot of the episode that ended."""

    def __init__(self, venv) -> None:
        try:
            venv.get_attr("episode_parameters", indices=[0])
        except AttributeError as e:
            raise InvalidInputError(
                "privileged critic: the VecEnv must be the batched one (vec_env='batched'), "
                "whose env has episode_parameters()"
            ) from e
        base = venv.observation_space
        low = np.concatenate([base.low, np.full(PRIVILEGED_DIM, -np.inf)])
        high = np.concatenate([base.high, np.full(PRIVILEGED_DIM, np.inf)])
        super().__init__(venv, observation_space=spaces.Box(low, high, dtype=np.float64))
        self._params: np.ndarray | None = None

    def _parameters(self) -> np.ndarray:
        return np.asarray(self.venv.env_method("episode_parameters", indices=[0])[0])

    def reset(self):
        obs = self.venv.reset()
        self._params = self._parameters()
        return np.concatenate([obs, self._params], axis=1)

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(actions)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        ended = self._params
        for i in np.flatnonzero(dones):
            if "terminal_observation" in infos[i]:
                infos[i]["terminal_observation"] = np.concatenate(
                    [infos[i]["terminal_observation"], ended[i]]
                )
        self._params = self._parameters()  # after the same-step reset: the new robots
        return np.concatenate([obs, self._params], axis=1), rewards, dones, infos


class MaskPrivileged(BaseFeaturesExtractor):
    """The flat observation with its last ``privileged_dim`` entries set to 0 (the actor's
    features: it cannot read the privileged tail, and no gradient reaches those inputs)."""

    def __init__(self, observation_space: spaces.Box, privileged_dim: int) -> None:
        n = int(np.prod(observation_space.shape))
        if not 0 < privileged_dim < n:
            raise InvalidInputError(f"privileged_dim must be in (0, {n}), got {privileged_dim!r}")
        super().__init__(observation_space, features_dim=n)
        mask = th.ones(n)
        mask[n - privileged_dim :] = 0.0
        self.register_buffer("mask", mask, persistent=False)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return th.flatten(observations, start_dim=1) * self.mask


class AsymmetricActorCriticPolicy(ActorCriticPolicy):
    """SB3's ``MlpPolicy`` with separate actor and critic inputs (module docstring): the
    critic's features are the whole observation, the actor's :class:`MaskPrivileged`.
    ``privileged_dim``: the length of the observation's privileged tail."""

    def __init__(self, *args, privileged_dim: int = PRIVILEGED_DIM, **kwargs) -> None:
        if kwargs.get("share_features_extractor", False):
            raise InvalidInputError("AsymmetricActorCriticPolicy: the actor and the critic "
                                    "cannot share a features extractor")  # fmt: skip
        kwargs["share_features_extractor"] = False
        self.privileged_dim = int(privileged_dim)
        super().__init__(*args, **kwargs)
        # parameter-free: replacing it after the optimizer was built changes no parameter
        self.pi_features_extractor = MaskPrivileged(self.observation_space, self.privileged_dim)
        self.features_extractor = self.pi_features_extractor

    def _get_constructor_parameters(self) -> dict:
        data = super()._get_constructor_parameters()
        data["privileged_dim"] = self.privileged_dim
        return data
