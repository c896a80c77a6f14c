"""Training machinery of ``train.py``: the dataclass command line, the start-up gate, the
SB3 callbacks, building and resuming a PPO residual agent.

**Command line.** :func:`parse_args` (:mod:`rrr3_gym._cli`, shared with the scripts) turns
the typed ``Args`` dataclass of ``train.py`` into ``argparse``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.vec_env import VecEnvWrapper, VecMonitor, VecNormalize

from agents.policy import startup_gate
from agents.sb3_vec_env import make_sb3_vec_env
from rrr3_gym._cli import build_parser, field_docs, parse_args, write_json
from rrr3_gym.errors import InvalidInputError

__all__ = [
    "field_docs",
    "parse_args",
    "build_parser",
    "StartupGate",
    "make_training_env",
    "zero_residual_init",
    "EvalCallbackFromStart",
    "SaveNormalizationCallback",
    "find_checkpoint",
    "write_json",
]


# --- environments ------------------------------------------------------------------------


class StartupGate(VecEnvWrapper):
    """Applies :func:`agents.policy.startup_gate` to the actions: zero residual in the first
    agent step of each episode (why: see there). Sits directly on the raw env, so the gate
    sees raw observations; the agent's sampled action is stored by PPO unchanged (its
    effect on that one step is nil, so its gradient there is only noise)."""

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
    env_kwargs: dict,
    n_envs: int,
    seed: int,
    *,
    vec_env: str = "batched",
    gate: bool = True,
    gamma: float = 0.99,
    norm_reward: bool = True,
    training: bool = True,
) -> VecNormalize:
    """The VecEnv stack of training (and of the EvalCallback's env, ``training=False``):
    ``RRR3SB3VecEnv`` (``vec_env="batched"``) or SB3's ``DummyVecEnv`` of ``gym.make``
    envs (``"dummy"``; the same numbers, slower), seeded ``seed + i`` per robot, then
    :class:`StartupGate` (``gate``), ``VecMonitor`` (raw episode returns for the logs and
    ``evaluate_policy``) and ``VecNormalize`` (observations; rewards if ``norm_reward``)."""
    if vec_env == "batched":
        # SB3's algorithms and callbacks read no env info entries: skip splitting them.
        venv = make_sb3_vec_env(n_envs, seed=seed, monitor=False, info_keys=(), **env_kwargs)
    elif vec_env == "dummy":
        import gymnasium as gym
        from stable_baselines3.common.vec_env import DummyVecEnv

        import rrr3_gym  # noqa: F401  (registers RRR3Track-v0)

        venv = DummyVecEnv([lambda: gym.make("RRR3Track-v0", **env_kwargs) for _ in range(n_envs)])
        venv.seed(seed)
    else:
        raise InvalidInputError(f"vec_env must be 'batched' or 'dummy', got {vec_env!r}")
    if gate:
        venv = StartupGate(venv)
    venv = VecMonitor(venv)
    return VecNormalize(
        venv,
        training=training,
        norm_obs=True,
        norm_reward=norm_reward and training,
        gamma=gamma,
    )


# --- the agent -------------------------------------------------------------------------------


def zero_residual_init(model) -> None:
    """Zero the last layer of the policy's mean (weights and bias): the deterministic
    residual is exactly 0 at the start, so training starts at the base controller's
    performance (the gradient still flows: d mean / d W = the last hidden layer)."""
    import torch

    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.zero_()


class EvalCallbackFromStart(EvalCallback):
    """SB3's ``EvalCallback`` that also evaluates before the first update (the learning
    curve starts at the initial policy: the base controller for a zero-initialized
    residual) and, when resuming, continues the existing ``evaluations.npz``."""

    def __init__(self, *args, resume: bool = False, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._resume = resume

    def _init_callback(self) -> None:
        super()._init_callback()
        # EvalCallback's log_path is ".../evaluations"; np.savez appends ".npz"
        saved = None if self.log_path is None else Path(f"{self.log_path}.npz")
        if self._resume and saved is not None and saved.is_file():
            old = np.load(saved)
            self.evaluations_timesteps = [int(t) for t in old["timesteps"]]
            self.evaluations_results = [list(r) for r in old["results"]]
            self.evaluations_length = [list(r) for r in old["ep_lengths"]]
            if self.evaluations_results:
                self.best_mean_reward = float(np.max(np.mean(old["results"], axis=1)))

    def _on_training_start(self) -> None:
        super()._on_training_start()
        if not self._resume:
            self.num_timesteps = self.model.num_timesteps
            self.n_calls = 0  # 0 % eval_freq == 0: evaluate now
            self._on_step()


class SaveNormalizationCallback(BaseCallback):
    """On a new best model (``EvalCallback(callback_on_new_best=...)``): save the training
    env's ``VecNormalize`` statistics next to it, so the best model can be used."""

    def __init__(self, path) -> None:
        super().__init__()
        self.path = Path(path)

    def _on_step(self) -> bool:
        vec_normalize = self.model.get_vec_normalize_env()
        if vec_normalize is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            vec_normalize.save(str(self.path))
        return True


_CHECKPOINT = re.compile(r"^(?P<prefix>.+)_(?P<steps>\d+)_steps\.zip$")


def find_checkpoint(path) -> tuple[Path, Path]:
    """``(model.zip, vecnormalize.pkl)`` to resume from ``path``: a checkpoint written by
    SB3's ``CheckpointCallback`` (``<prefix>_<steps>_steps.zip`` with
    ``<prefix>_vecnormalize_<steps>_steps.pkl`` beside it), or a run folder (its latest
    checkpoint in ``checkpoints/``)."""
    p = Path(path)
    if p.is_dir():
        found = []
        for f in (p / "checkpoints").glob("*_steps.zip"):  # none if the folder is missing
            m = _CHECKPOINT.match(f.name)
            if m:
                found.append((int(m["steps"]), f))
        if not found:
            raise InvalidInputError(f"resume: no checkpoint in {str(p / 'checkpoints')!r}")
        p = max(found)[1]
    m = _CHECKPOINT.match(p.name)
    if not p.is_file() or m is None:
        raise InvalidInputError(
            f"resume must be a run folder or a checkpoint '<prefix>_<steps>_steps.zip', got "
            f"{str(path)!r}"
        )
    norm = p.with_name(f"{m['prefix']}_vecnormalize_{m['steps']}_steps.pkl")
    if not norm.is_file():
        raise InvalidInputError(f"resume: the normalization statistics {str(norm)!r} are missing")
    return p, norm
