"""The VecEnv stack of training (:func:`make_training_env`) and its start-up gate
(:class:`StartupGate`). Importable from :mod:`agents.training` as well.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper, VecMonitor, VecNormalize

from agents.evaluation import env_arguments
from agents.policy import startup_gate
from agents.sb3_vec_env import make_sb3_vec_env
from rrr3_gym.errors import InvalidInputError

__all__ = ["StartupGate", "make_training_env"]


class StartupGate(VecEnvWrapper):
    """Applies :func:`agents.policy.startup_gate` to the actions: zero residual in the first
    agent step of each episode (why: see there). Sits directly on the raw env, so the gate
    sees raw observations; the agent's sampled action is stored by the algorithm unchanged
    (its effect on that one step is nil, so its gradient there is only noise). rl-zoo3
    applies it as ``vec_env_wrapper``."""

    def __init__(self, venv) -> None:
        super().__init__(venv)
        self._obs: np.ndarray | None = None

    def reset(self):
        self._obs = self.venv.reset()
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        if self._obs is None:
            raise InvalidInputError("StartupGate: call reset() before step()")
        self.venv.step_async(startup_gate(self._obs, actions))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self._obs = obs  # after an autoreset: the new episode's first observation
        return obs, rewards, dones, infos


def make_training_env(
    config,
    n_envs: int,
    seed: int,
    *,
    vec_env: str = "batched",
    gate: bool = True,
    gamma: float = 0.99,
    norm_obs: bool = True,
    norm_reward: bool = True,
    training: bool = True,
    info_keys: tuple[str, ...] = (),
    history: int = 0,
    privileged: bool = False,
) -> VecNormalize:
    """The VecEnv stack of training (and of the EvalCallback's env, ``training=False``) in
    ``config`` (an :class:`~rrr3_gym.envs.configs.EnvConfig`, or a dict of ``gym.make``
    keyword arguments): ``RRR3SB3VecEnv`` (``vec_env="batched"``) or SB3's ``DummyVecEnv``
    of ``gym.make`` envs (``"dummy"``; the same numbers, slower), seeded ``seed + i`` per
    robot, then :class:`StartupGate` (``gate``), ``VecMonitor`` (raw episode returns for the
    logs and ``evaluate_policy``) and ``VecNormalize`` (observations if ``norm_obs``;
    rewards if ``norm_reward`` and ``training``). ``info_keys``: the env's info entries the
    batched env passes on (SB3 reads none; the EvalCallback reads ``tracking_error``).
    ``history`` > 0: :class:`agents.adaptation.VecObservationHistory` on the env (below the
    gate, so the history holds the applied actions); ``privileged``:
    :class:`agents.adaptation.VecPrivilegedObservation` on top of it."""
    from agents.adaptation import VecObservationHistory, VecPrivilegedObservation

    env_args = env_arguments(config)
    if vec_env == "batched":
        venv = make_sb3_vec_env(n_envs, seed=seed, monitor=False, info_keys=info_keys,
                                **env_args)  # fmt: skip
    elif vec_env == "dummy":
        import gymnasium as gym
        from stable_baselines3.common.vec_env import DummyVecEnv

        import rrr3_gym  # noqa: F401  (registers RRR3Track-v0)

        venv = DummyVecEnv([lambda: gym.make("RRR3Track-v0", **env_args) for _ in range(n_envs)])
        venv.seed(seed)
    else:
        raise InvalidInputError(f"vec_env must be 'batched' or 'dummy', got {vec_env!r}")
    if history:
        venv = VecObservationHistory(venv, history)
    if privileged:
        venv = VecPrivilegedObservation(venv)
    if gate:
        venv = StartupGate(venv)
    venv = VecMonitor(venv)
    return VecNormalize(
        venv,
        training=training,
        norm_obs=norm_obs,
        norm_reward=norm_reward and training,
        gamma=gamma,
    )
