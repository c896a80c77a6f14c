"""Observation history: the last ``k`` measured observations and actions beside the current
observation, for policies that must identify the robot they drive (each realistic episode
draws its masses, links, friction, latency and torque limit; one measurement cannot tell
them apart, a short window of measurements and the actions that caused them can).

One buffer (:class:`HistoryBuffer`, N robots) and its front-ends:

- :class:`ObservationHistory`: a Gymnasium wrapper of one env (``gym.make``);
- :class:`VectorObservationHistory`: a wrapper of the native vector env
  (:class:`~rrr3_gym.envs.vector.RRR3TrackVectorEnv`, Gymnasium's NEXT_STEP autoreset);
- ``agents.training.VecObservationHistory``: the same for stable-baselines3's VecEnv
  (training), and ``agents.policy.LearnedPolicy.predict`` (evaluation) carries the buffer
  in its ``state``.

Layout of the stacked observation, size ``obs_dim + k (obs_dim + act_dim)``::

    [ o_t | o_{t-1}, ..., o_{t-k} | a_{t-1}, ..., a_{t-k} ]

the current observation first (so every slice of the env's observation, e.g. the applied
torque the start-up gate reads, keeps its index), then the past observations, newest
first, then the actions applied after each of them (clipped to the action space: what the
env applied). At the start of an episode the past is filled with the first observation
and zero actions: the robot starts at rest, so "it was already there, unactuated" is the
past consistent with what the sensors report.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rrr3_gym._validate import is_int
from rrr3_gym.errors import InvalidInputError, ResetNeededError

__all__ = [
    "HistoryBuffer",
    "history_space",
    "ObservationHistory",
    "VectorObservationHistory",
]


def history_space(observation_space: spaces.Box, action_space: spaces.Box, k: int) -> spaces.Box:
    """The Box of the stacked observation (module docstring) of one robot."""
    if not is_int(k) or k < 1:
        raise InvalidInputError(f"history must be a positive int (past steps), got {k!r}")
    low = np.concatenate([observation_space.low] * (k + 1) + [action_space.low] * k)
    high = np.concatenate([observation_space.high] * (k + 1) + [action_space.high] * k)
    return spaces.Box(low.astype(np.float64), high.astype(np.float64), dtype=np.float64)


class HistoryBuffer:
    """The last ``k`` observations (obs_dim) and actions (act_dim) of ``num_envs`` robots.

    ``reset(mask, obs)`` starts the episodes of the robots in ``mask`` (their past: ``obs``
    repeated, zero actions); ``stacked(obs)`` is the stacked observation (N, size) with the
    current ``obs`` first; ``push(obs, actions)`` appends the step just taken (the
    observation the actions were chosen on, and those actions)."""

    def __init__(self, num_envs: int, obs_dim: int, act_dim: int, k: int,
                 action_low=-1.0, action_high=1.0) -> None:  # fmt: skip
        for name, value in (("num_envs", num_envs), ("obs_dim", obs_dim), ("act_dim", act_dim),
                            ("history", k)):  # fmt: skip
            if not is_int(value) or value < 1:
                raise InvalidInputError(f"{name} must be a positive int, got {value!r}")
        self.k = int(k)
        self.obs = np.zeros((num_envs, self.k, obs_dim))
        self.actions = np.zeros((num_envs, self.k, act_dim))
        self.low, self.high = action_low, action_high

    @property
    def size(self) -> int:
        """Length of one stacked observation."""
        n, k, obs_dim = self.obs.shape
        return obs_dim * (k + 1) + k * self.actions.shape[2]

    def _rows(self, array, name: str, width: int) -> np.ndarray:
        a = np.asarray(array, dtype=np.float64)
        if a.shape != (self.obs.shape[0], width):
            raise InvalidInputError(f"{name} must have shape {(self.obs.shape[0], width)}, "
                                    f"got {a.shape}")  # fmt: skip
        return a

    def reset(self, mask, obs) -> None:
        mask = np.asarray(mask, dtype=bool)
        obs = self._rows(obs, "obs", self.obs.shape[2])
        self.obs[mask] = obs[mask, None, :]
        self.actions[mask] = 0.0

    def push(self, obs, actions) -> None:
        obs = self._rows(obs, "obs", self.obs.shape[2])
        actions = self._rows(actions, "actions", self.actions.shape[2])
        self.obs[:, 1:] = self.obs[:, :-1]
        self.actions[:, 1:] = self.actions[:, :-1]
        self.obs[:, 0] = obs
        self.actions[:, 0] = np.clip(actions, self.low, self.high)

    def stacked(self, obs) -> np.ndarray:
        obs = self._rows(obs, "obs", self.obs.shape[2])
        n = obs.shape[0]
        return np.concatenate([obs, self.obs.reshape(n, -1), self.actions.reshape(n, -1)], axis=1)


class ObservationHistory(gym.Wrapper):
    """One env's observation with its last ``history`` observations and actions (module
    docstring)::

        env = ObservationHistory(gym.make("RRR3TrackAFCRealistic-v0"), history=4)
    """

    def __init__(self, env: gym.Env, history: int) -> None:
        super().__init__(env)
        self.observation_space = history_space(env.observation_space, env.action_space, history)
        act = env.action_space
        self._buffer = HistoryBuffer(1, env.observation_space.shape[0], act.shape[0], history,
                                     act.low, act.high)  # fmt: skip
        self._obs: np.ndarray | None = None

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs = np.asarray(obs, dtype=np.float64)[None]
        self._buffer.reset([True], self._obs)
        return self._buffer.stacked(self._obs)[0], info

    def step(self, action):
        if self._obs is None:
            raise ResetNeededError("ObservationHistory: call reset() before step()")
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._buffer.push(self._obs, np.asarray(action, dtype=np.float64)[None])
        self._obs = np.asarray(obs, dtype=np.float64)[None]
        return self._buffer.stacked(self._obs)[0], reward, terminated, truncated, info


class VectorObservationHistory(gym.vector.VectorWrapper):
    """The native vector env's observations with each robot's last ``history`` observations
    and actions (module docstring). Its NEXT_STEP autoreset: the step after a robot's
    episode ended returns that robot's first observation, where its history restarts."""

    def __init__(self, env: gym.vector.VectorEnv, history: int) -> None:
        super().__init__(env)
        single_obs, single_act = env.single_observation_space, env.single_action_space
        self.single_observation_space = history_space(single_obs, single_act, history)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space,
                                                              env.num_envs)  # fmt: skip
        self._buffer = HistoryBuffer(env.num_envs, single_obs.shape[0], single_act.shape[0],
                                     history, single_act.low, single_act.high)  # fmt: skip
        self._obs: np.ndarray | None = None
        self._ended = np.zeros(env.num_envs, dtype=bool)

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        obs = np.asarray(obs, dtype=np.float64)
        mask = np.ones(self.num_envs, dtype=bool)
        if options and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"], dtype=bool)
        if self._obs is None:
            mask = np.ones(self.num_envs, dtype=bool)
            self._obs = obs.copy()
        self._obs[mask] = obs[mask]
        self._buffer.reset(mask, obs)
        self._ended[mask] = False
        return self._buffer.stacked(self._obs), info

    def step(self, actions):
        if self._obs is None:
            raise ResetNeededError("VectorObservationHistory: call reset() before step()")
        obs, reward, terminated, truncated, info = self.env.step(actions)
        obs = np.asarray(obs, dtype=np.float64)
        self._buffer.push(self._obs, np.asarray(actions, dtype=np.float64))
        self._buffer.reset(self._ended, obs)  # these robots were reset by this step
        self._obs = obs
        self._ended = np.asarray(terminated) | np.asarray(truncated)
        return self._buffer.stacked(obs), reward, terminated, truncated, info
