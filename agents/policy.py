"""A trained policy as one object: :func:`load_policy` reads a run folder written by
``train.py`` (PPO, SAC or TD3; or a shipped one, :func:`pretrained`).

The object carries everything needed to act in the env it was trained for::

    import gymnasium as gym
    from agents import load_policy

    policy = load_policy(pretrained())          # or any run folder of train.py
    env = gym.make("RRR3Track-v0", config=policy.config)
    obs, info = env.reset(seed=0)
    action, _ = policy.predict(obs, deterministic=True)

``predict`` normalizes the raw observation with the saved ``VecNormalize`` statistics (the
policy was trained on normalized observations), applies the start-up gate of residual
policies (:func:`startup_gate`) and returns actions in the env's action space.

Policies with memory keep it in ``predict``'s ``state`` (SB3's convention, which
``evaluate_policy`` follows: pass the returned state back, with ``episode_start`` marking
each robot's first step): a recurrent policy its LSTM state, a policy trained with an
observation history (``args.json``'s ``history``) the robots' last observations and actions
(:class:`rrr3_gym.wrappers.HistoryBuffer`, built from the raw observations and the actions
it returned). A policy trained with a privileged critic (``privileged_critic``) acts on the
measured observation alone; its actor masks the privileged entries, given as zeros here.

Run folder layout (:data:`RUN_FILES`): ``model.zip`` (the SB3 model of ``args.json``'s
``algo``: :data:`ALGOS`; ``ppo`` if absent, as in runs made before SAC and TD3),
``vecnormalize.pkl`` (observation statistics), ``env_kwargs.json`` (the ``gym.make``
keyword arguments; :func:`run_config` makes them the policy's ``config``), ``args.json`` (the
training arguments).
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
from sb3_contrib import RecurrentPPO
from stable_baselines3 import PPO, SAC, TD3

from agents.ppo_lagrangian import PPOLagrangian
from rrr3_gym.envs import layout as FK
from rrr3_gym.envs.configs import EnvConfig
from rrr3_gym.errors import InvalidInputError
from rrr3_gym.realism import EPISODE_PARAMETER_NAMES
from rrr3_gym.wrappers import HistoryBuffer

__all__ = [
    "LearnedPolicy",
    "load_policy",
    "run_config",
    "pretrained",
    "startup_gate",
    "RUN_FILES",
    "ALGOS",
    "PRETRAINED",
    "PRIVILEGED_DIM",
]

ALGOS = {"ppo": PPO, "sac": SAC, "td3": TD3, "recurrent_ppo": RecurrentPPO,
         "ppo_lag": PPOLagrangian}  # fmt: skip
"""The stable-baselines3 algorithms of ``train.py --algo`` (``recurrent_ppo``: sb3-contrib's
PPO with an LSTM policy; ``ppo_lag``: PPO-Lagrangian, :mod:`agents.ppo_lagrangian`, which
acts as a PPO: its cost critic is used in training only)."""

PRIVILEGED_DIM = len(EPISODE_PARAMETER_NAMES)
"""Entries of the drawn robot's parameters a privileged critic reads
(:func:`rrr3_gym.realism.episode_parameters`)."""

RUN_FILES = {
    "model": "model.zip",
    "vecnormalize": "vecnormalize.pkl",
    "env_kwargs": "env_kwargs.json",
    "args": "args.json",
}
"""File names of a run folder (the part :func:`load_policy` reads)."""

PRETRAINED = Path(__file__).resolve().parent / "pretrained"
"""The shipped models: one run folder per algorithm and task, ``PRETRAINED/<algo>/<env id>``
(rl-zoo3's ``rl-trained-agents/<algo>/<env id>`` layout; its README says how each was made)."""


def run_config(env_kwargs: dict) -> EnvConfig:
    """The configuration of a run folder's ``env_kwargs.json`` (flat ``gym.make`` keyword
    arguments, the form run folders keep): the one place a run's kwargs become an
    :class:`~rrr3_gym.envs.configs.EnvConfig` (:meth:`EnvConfig.from_kwargs`)."""
    if not isinstance(env_kwargs, dict):
        raise InvalidInputError(
            f"env_kwargs must be a dict of gym.make keyword arguments, got "
            f"{type(env_kwargs).__name__}"
        )
    return EnvConfig.from_kwargs(**env_kwargs)


def pretrained(algo: str = "ppo", env_id: str = "RRR3TrackAFCAIL-v0") -> Path:
    """The run folder of the shipped ``algo`` model trained on the task ``env_id``.

    The defaults are the policy ``make demo`` evaluates (PPO residual on AFCAIL, the paper's
    ideal task). Raises :class:`~rrr3_gym.errors.InvalidInputError` naming the shipped ones
    if there is none for that pair.
    """
    run = PRETRAINED / str(algo) / str(env_id)
    if not (run / RUN_FILES["model"]).is_file():
        shipped = sorted(
            f"{m.parent.parent.name}/{m.parent.name}" for m in PRETRAINED.glob("*/*/model.zip")
        )
        raise InvalidInputError(
            f"no shipped model for algo={algo!r}, env_id={env_id!r}: shipped are {shipped} "
            f"(algo/env_id, under {PRETRAINED})"
        )
    return run


_APPLIED = FK.OBS_SLICES["applied_torque"][0]


def startup_gate(raw_obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Zero residual on the first observation of an episode, where no torque has been
    applied yet (observation entries 20-22 exactly 0).

    Why: the robot starts at rest while the reference moves (0.63 m/s at t = 0), so AFCAIL's
    own torque peaks in the first 10 ms (164 Nm at 6 ms); any residual in that frame adds to
    the peak. From the second agent step on the residual acts freely. Used both in training
    (:class:`agents.training.StartupGate`) and in :meth:`LearnedPolicy.predict`.
    """
    raw_obs = np.asarray(raw_obs)
    first = np.all(raw_obs[..., _APPLIED] == 0.0, axis=-1)
    if not np.any(first):
        return actions
    actions = np.array(actions, copy=True)
    actions[first] = 0.0
    return actions


class LearnedPolicy:
    """A trained model with its observation normalization and the env it was trained for.

    Attributes:
        model: the stable-baselines3 model (``PPO``, ``SAC``, ``TD3``, ...: :data:`ALGOS`).
        algo: its :data:`ALGOS` name.
        obs_rms: ``RunningMeanStd`` of the observations (``None``: not normalized).
        clip_obs, epsilon: VecNormalize's clipping bound and epsilon.
        config: the :class:`~rrr3_gym.envs.configs.EnvConfig` of the env it acts in
            (``gym.make("RRR3Track-v0", config=policy.config)``).
        env_kwargs: the same as the run folder stores it (flat ``gym.make`` keywords), or
            ``config.to_kwargs()`` if built from a config.
        args: the training arguments (``args.json``), or ``{}``.
        gate: whether :func:`startup_gate` applies (residual policies).
    """

    def __init__(self, model, obs_rms, config: EnvConfig, *, env_kwargs: dict | None = None,
                 clip_obs: float = 10.0, epsilon: float = 1e-8, args: dict | None = None,
                 gate: bool | None = None, algo: str = "ppo", history: int = 0,
                 privileged_dim: int = 0):  # fmt: skip
        self.model = model
        self.algo = algo
        self.obs_rms = obs_rms
        self.clip_obs = float(clip_obs)
        self.epsilon = float(epsilon)
        if not isinstance(config, EnvConfig):
            raise InvalidInputError(
                f"config must be an EnvConfig (a run's env_kwargs: run_config), got "
                f"{type(config).__name__}"
            )
        self.config = config
        self.env_kwargs = dict(config.to_kwargs() if env_kwargs is None else env_kwargs)
        self.args = dict(args or {})
        self.gate = config.action.base if gate is None else gate
        self.history = int(history)
        self.privileged_dim = int(privileged_dim)
        self.recurrent = algo == "recurrent_ppo"
        act = int(model.action_space.shape[0])
        width = int(model.observation_space.shape[0]) - self.privileged_dim - self.history * act
        self.obs_dim, extra = divmod(width, self.history + 1)
        if extra or self.obs_dim < 1:
            raise InvalidInputError(
                f"the model's observation ({model.observation_space.shape[0]}) is not a history "
                f"of {self.history} steps with {self.privileged_dim} privileged entries"
            )

    def normalize(self, observation: np.ndarray) -> np.ndarray:
        """VecNormalize's observation transform: clip((obs - mean) / sqrt(var + eps))."""
        obs = np.asarray(observation, dtype=np.float64)
        if self.obs_rms is None:
            return obs
        z = (obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon)
        return np.clip(z, -self.clip_obs, self.clip_obs)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """SB3's ``predict`` on raw env observations ``(obs_dim,)`` or ``(n, obs_dim)``;
        returns ``(actions, state)``: ``state`` is None for a policy without memory, else
        what to pass back on the next call (module docstring)."""
        obs = np.asarray(observation)
        if obs.shape[-1:] != (self.obs_dim,) or obs.ndim not in (1, 2):
            raise InvalidInputError(
                f"observation must have shape ({self.obs_dim},) or (n, {self.obs_dim}) (the env "
                f"of env_kwargs {self.env_kwargs}), got {obs.shape}"
            )
        batch = np.atleast_2d(obs).astype(np.float64)
        n = batch.shape[0]
        history, model_state = state if state is not None else (None, None)
        x = batch
        if self.history:
            starts = np.ones(n, dtype=bool)
            if history is not None and history.obs.shape[0] == n:
                starts = np.zeros(n, dtype=bool) if episode_start is None else episode_start
            else:
                history = HistoryBuffer(n, self.obs_dim, 3, self.history)
            history.reset(np.asarray(starts, dtype=bool), batch)
            x = history.stacked(batch)
        if self.privileged_dim:
            x = np.concatenate([x, np.zeros((n, self.privileged_dim))], axis=1)
        actions, model_state = self.model.predict(
            self.normalize(x), state=model_state, episode_start=episode_start,
            deterministic=deterministic,
        )  # fmt: skip
        if self.gate:
            actions = startup_gate(batch, actions)
        if self.history:
            history.push(batch, actions)
        memory = (history, model_state) if self.history or self.recurrent else None
        return (actions[0] if obs.ndim == 1 else actions), memory


def load_policy(run_dir, *, model_file: str | None = None) -> LearnedPolicy:
    """The policy of a run folder (module docstring).

    Args:
        run_dir: folder with ``model.zip``, ``vecnormalize.pkl`` and ``env_kwargs.json``.
        model_file: another model in it (e.g. ``"best/best_model.zip"``) instead of
            ``model.zip``; its normalization is the run's ``vecnormalize.pkl``.
    """
    run = Path(run_dir)
    if not run.is_dir():
        raise InvalidInputError(
            f"run_dir must be a run folder, got {str(run_dir)!r} (not a folder)"
        )
    model_path = run / (model_file or RUN_FILES["model"])
    missing = [str(p) for p in (model_path, run / RUN_FILES["env_kwargs"]) if not p.is_file()]
    if missing:
        raise InvalidInputError(f"run_dir {str(run_dir)!r} lacks {missing}")
    env_kwargs = json.loads((run / RUN_FILES["env_kwargs"]).read_text())
    args_path = run / RUN_FILES["args"]
    args = json.loads(args_path.read_text()) if args_path.is_file() else {}
    algo = args.get("algo", "ppo")
    if algo not in ALGOS:
        raise InvalidInputError(f"run_dir {str(run_dir)!r}: args.json's algo must be in "
                                f"{list(ALGOS)}, got {algo!r}")  # fmt: skip
    model = ALGOS[algo].load(model_path, device="cpu")
    obs_rms, clip_obs, epsilon = None, 10.0, 1e-8
    norm_path = run / RUN_FILES["vecnormalize"]
    if norm_path.is_file():
        # VecNormalize pickles its statistics without the env (its __getstate__ drops venv)
        with open(norm_path, "rb") as f:
            vec_normalize = pickle.load(f)
        if vec_normalize.norm_obs:
            obs_rms = vec_normalize.obs_rms
        clip_obs, epsilon = vec_normalize.clip_obs, vec_normalize.epsilon
    return LearnedPolicy(
        model, obs_rms, run_config(env_kwargs), env_kwargs=env_kwargs, clip_obs=clip_obs,
        epsilon=epsilon, args=args, gate=args.get("startup_gate"), algo=algo,
        history=int(args.get("history", 0)),
        privileged_dim=PRIVILEGED_DIM if args.get("privileged_critic") else 0,
    )  # fmt: skip
