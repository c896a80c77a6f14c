"""Training of ``train.py``: its arguments (:class:`Args`), :func:`main`, and the machinery
(hyperparameter files, the VecEnv stack, the start-up gate, zero-initialized residuals, the
SB3 callbacks, resuming).

``train.py`` is the command line over :func:`main`; in-process (tests, sweeps)::

    import train                                   # or: from agents.training import Args, main
    comparison = train.main(train.Args(algo="sac", total_timesteps=50_000), callbacks=[...])

**The task.** ``--env-id`` names a registered task (:data:`rrr3_gym.TASKS`: ``RRR3Track-v0``,
``RRR3TrackPID-v0``, ``RRR3TrackAFC-v0``, ``RRR3TrackAFCAIL-v0``, and any later one); its
registration's keyword arguments are the env's. ``--base`` overrides the task's base
controller: ``"task"`` (default) keeps it, a controller name replaces it, ``"none"`` removes
it (the policy outputs the joint torques: learning from scratch). The run folder's
``env_kwargs.json`` holds the result as flat keywords, ``gym.make("RRR3Track-v0",
**env_kwargs)``; the envs are built from its configuration (:func:`agents.policy.run_config`,
as :func:`agents.load_policy` reads it back); e.g.
``--env-id RRR3TrackAFCAIL-v0 --base pid`` is the task of ``RRR3TrackPID-v0``.

**Hyperparameters.** One file per algorithm in rl-zoo3's format (``hyperparams/<algo>.yml``,
one entry per env id, or ``default``), so ``python -m rl_zoo3.train --algo sac --env
RRR3TrackAFCAIL-v0 --gym-packages rrr3_gym --conf-file hyperparams/sac.yml`` trains with
the same values. The entry is looked up by ``--env-id`` (``--base`` does not change it);
``--hyperparams KEY VALUE ...`` overrides entries (VALUE in YAML, as in the file). Keys:
the algorithm's constructor arguments, and rl-zoo3's ``n_timesteps``, ``n_envs``,
``policy``, ``normalize`` (VecNormalize's ``norm_obs`` / ``norm_reward``), ``noise_type``
/ ``noise_std`` (TD3's action noise), ``vec_env_wrapper`` and ``callback`` (rl-zoo3's route
to the start-up gate and the zero-initialized residual, which ``train.py`` applies from its
``--startup-gate`` and ``--zero-init`` fields).
"""

from __future__ import annotations

import dataclasses
import inspect
import re
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from sb3_contrib import RecurrentPPO
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.vec_env import VecEnvWrapper, VecMonitor, VecNormalize

from agents.evaluation import HELD_OUT_SET, env_arguments
from agents.policy import ALGOS, RUN_FILES, run_config, startup_gate
from agents.sb3_vec_env import make_sb3_vec_env
from rrr3_gym._cli import parse_args, write_json
from rrr3_gym._validate import is_int
from rrr3_gym.envs.configs import DEFAULT_ACTION_SCALE, DEFAULT_RESIDUAL_SCALE
from rrr3_gym.errors import InvalidInputError

__all__ = [
    "Args",
    "main",
    "env_kwargs_of",
    "load_hyperparams",
    "resolve_hyperparams",
    "check_hyperparams",
    "parse_args",
    "StartupGate",
    "make_training_env",
    "zero_residual_init",
    "ZeroResidualInit",
    "EvalCallbackFromStart",
    "SaveNormalizationCallback",
    "find_checkpoint",
    "write_json",
    "HYPERPARAMS",
]

HYPERPARAMS = Path(__file__).resolve().parents[1] / "hyperparams"
"""Folder of the per-algorithm hyperparameter files ``<algo>.yml`` (rl-zoo3's format)."""


@dataclass
class Args:
    """Train a policy (PPO, SAC or TD3; by default PPO residual on AFCAIL) and compare it
    with the scripted baselines."""

    # --- the learner ------------------------------------------------------------------------
    algo: Literal["ppo", "sac", "td3", "recurrent_ppo"] = "ppo"
    """stable-baselines3 algorithm (recurrent_ppo: sb3-contrib's RecurrentPPO, an LSTM policy); its defaults are the --env-id entry of hyperparams/<algo>.yml"""
    history: int = 0
    """observation history: the policy sees its last HISTORY measured observations and actions beside the current observation (rrr3_gym.wrappers; 0: the current observation alone)"""
    privileged_critic: bool = False
    """asymmetric actor-critic (PPO): the critic also reads the drawn robot's parameters (env.episode_parameters()), the actor does not (agents.adaptation)"""
    hyperparams_file: str | None = None
    """hyperparameter file in rl-zoo3's format (None: hyperparams/<algo>.yml of this repository)"""
    hyperparams: dict[str, str] = field(default_factory=dict)
    """overrides of the file's entries: --hyperparams KEY VALUE ... (VALUE in YAML, e.g. learning_rate 1.0e-4 n_steps 512)"""
    total_timesteps: int | None = None
    """environment (agent) steps to train for in total, a resumed run's past steps included (None: the file's n_timesteps)"""
    n_envs: int | None = None
    """robots simulated in parallel for training, one batched env (None: the file's n_envs)"""
    seed: int = 0
    """seed of the algorithm, of the networks' initialization and of the training envs (robot i: seed + i)"""

    # --- the run folder -------------------------------------------------------------------
    out: str | None = None
    """run folder: model, normalization statistics, arguments, comparison, plots, logs (None: runs/<algo>_residual or runs/<algo>_scratch; with --resume: the resumed run's folder)"""
    resume: str | None = None
    """resume a run folder (its latest checkpoint) or a checkpoint '<run>/checkpoints/<prefix>_<steps>_steps.zip'; the run finishes in its own folder"""
    overwrite: bool = False
    """replace an existing run folder at --out (without it, a folder holding a run is an error)"""
    vec_env: Literal["batched", "dummy"] = "batched"
    """'batched': agents.sb3_vec_env (one compiled step for all robots); 'dummy': SB3's DummyVecEnv of gym.make envs (same numbers, slower)"""
    torch_threads: int = 1
    """torch CPU threads (1: the networks are small; leaves the other core to the env)"""
    progress_bar: bool = True
    """show a progress bar (tqdm/rich) during training"""
    tensorboard: bool = True
    """write TensorBoard logs to OUT/tb"""

    # --- the task -------------------------------------------------------------------------
    env_id: str = "RRR3TrackAFCAIL-v0"
    """registered task (rrr3_gym.TASKS, e.g. RRR3Track-v0, RRR3TrackPID-v0, RRR3TrackAFC-v0, RRR3TrackAFCAIL-v0); its registration's kwargs are the env's"""
    base: str = "task"
    """base controller under the residual: 'task' (the --env-id's own), a controller name (pid, afc, afcail, ...: replaces it) or 'none' (the policy outputs the joint torques: from scratch)"""
    residual_scale: float = DEFAULT_RESIDUAL_SCALE
    """residual torque per action unit [Nm] (base controllers); AFC's loop integrates it, so a few Nm already act strongly"""
    action_scale: float = DEFAULT_ACTION_SCALE
    """torque per action unit [Nm] without a base controller"""
    disturbance: str = "paper"
    """training disturbance (a name of rrr3_gym.disturbances.NAMES; 'random' draws A sin(w t + c) per episode)"""
    startup_gate: bool = True
    """zero residual in the first 10 ms of an episode, where AFCAIL's start-up torque peaks (agents.policy.startup_gate; never without a base)"""
    zero_init: bool = True
    """zero the policy's last layer (agents.training.zero_residual_init): the initial deterministic action is exactly 0, i.e. the base controller alone"""

    # --- evaluation -----------------------------------------------------------------------
    eval_freq: int = 50_000
    """evaluate the deterministic policy every this many environment steps (EvalCallback; logs return and RMS position error)"""
    eval_callback_episodes: int | None = None
    """episodes per EvalCallback evaluation, the same seeds every time (None: 10 on a task that draws its robot or its disturbance per episode, else 2: the paper's ideal scenario is deterministic)"""
    eval_callback_seed: int = 500
    """seed of the EvalCallback's first episode (seeds eval_callback_seed + i at every evaluation): must not overlap the final comparison's seeds (eval_seed...) nor the leaderboard's (1000...)"""
    keep: Literal["best", "last"] = "best"
    """model.zip is the EvalCallback's best model ('best', by --keep-metric) or the final one ('last')"""
    keep_metric: Literal["return", "rms_position_error"] = "return"
    """what 'best' means: the highest mean evaluation return, or the lowest mean RMS position error (the leaderboard's headline; the return also counts orientation and effort)"""
    checkpoint_freq: int = 200_000
    """save a checkpoint (model + VecNormalize, + replay buffer for SAC/TD3) every this many environment steps"""
    eval_episodes: int = 10
    """seeded episodes per policy in the final comparison (seeds eval_seed + i)"""
    eval_seed: int = 1000
    """seed of the first comparison episode"""
    eval_disturbance: str = "paper"
    """disturbance of the comparison's main table (the paper's scenario)"""
    held_out: tuple[str, ...] = HELD_OUT_SET
    """disturbances not used in training, evaluated as well: rrr3_gym.disturbances.HELD_OUT and 'random' (a different A sin(w t + c) per seed)"""
    compare_runs: tuple[str, ...] = ()
    """other run folders whose policies join the comparison (e.g. the --base none ablation as ppo_scratch)"""
    plots: bool = True
    """write learning_curve.png, trajectory.png and errors.png"""


# --- the task and the hyperparameters -----------------------------------------------------


def _controllers() -> tuple[str, ...]:
    """The registered base controllers (:mod:`controllers.registry`)."""
    from controllers import registry

    return tuple(registry.names())


def env_kwargs_of(args: Args) -> dict:
    """The ``gym.make("RRR3Track-v0", ...)`` keyword arguments of the task (module
    docstring): the ``--env-id`` registration's kwargs, the controller set by ``--base``,
    the action scale and the training disturbance."""
    from rrr3_gym import task_of

    controller, registered = task_of(args.env_id, "--env-id")
    if args.base != "task":
        if args.base != "none" and args.base not in _controllers():
            raise InvalidInputError(
                f"--base must be 'task', 'none' or one of {list(_controllers())}, got {args.base!r}"
            )
        controller = None if args.base == "none" else args.base
    kwargs = {"controller": controller, **registered}
    if controller is None:
        kwargs["action_scale"] = args.action_scale
    else:
        kwargs["residual_scale"] = args.residual_scale
    kwargs["disturbance"] = args.disturbance
    return kwargs


def _yaml_value(value):
    """A ``--hyperparams`` value: YAML text (as in the file; ``1e-4``, which YAML 1.1 reads
    as a string, as a float), or a Python value given in-process."""
    import yaml

    if not isinstance(value, str):
        return value
    parsed = yaml.safe_load(value)
    if isinstance(parsed, str):
        try:
            return float(parsed)
        except ValueError:
            return parsed
    return parsed


def load_hyperparams(algo: str, env_id: str, path=None, overrides=None) -> dict:
    """The entry ``env_id`` (else ``default``) of the hyperparameter file ``path`` (default
    ``hyperparams/<algo>.yml``), updated with ``overrides`` ``{key: value}``."""
    import yaml

    path = Path(path) if path is not None else HYPERPARAMS / f"{algo}.yml"
    if not path.is_file():
        raise InvalidInputError(f"--hyperparams-file {str(path)!r} is not a file")
    table = yaml.safe_load(path.read_text()) or {}
    key = env_id if env_id in table else "default"
    if key not in table:
        raise InvalidInputError(
            f"--hyperparams-file {str(path)!r} has no entry for --env-id {env_id!r} (nor "
            f"'default'); entries: {list(table)}"
        )
    hp = dict(table[key])
    hp.update({k: _yaml_value(v) for k, v in (overrides or {}).items()})
    return hp


_RL_ZOO_ONLY = ("vec_env_wrapper", "callback")  # train.py: its --startup-gate, --zero-init
_LOOP_KEYS = ("n_timesteps", "n_envs", "normalize", "policy", "noise_type", "noise_std")


def _normalize_kwargs(hp: dict) -> dict:
    """VecNormalize's ``norm_obs`` / ``norm_reward`` from the entry's ``normalize``
    (rl-zoo3: ``true``, ``false`` or a mapping of those two)."""
    value = hp.get("normalize", False)
    if isinstance(value, bool):
        return {"norm_obs": value, "norm_reward": value}
    if isinstance(value, dict) and set(value) <= {"norm_obs", "norm_reward"}:
        return {"norm_obs": bool(value.get("norm_obs", True)),
                "norm_reward": bool(value.get("norm_reward", True))}  # fmt: skip
    raise InvalidInputError(
        f"hyperparameter normalize must be true, false or a mapping of norm_obs / norm_reward, "
        f"got {value!r}"
    )


def _algorithm_kwargs(algo: str, hp: dict, n_actions: int) -> dict:
    """The algorithm's constructor arguments of a hyperparameter entry (unknown keys are
    rejected by name)."""
    cls = ALGOS[algo]
    kwargs = {k: v for k, v in hp.items() if k not in _RL_ZOO_ONLY + _LOOP_KEYS}
    if isinstance(kwargs.get("train_freq"), list):
        kwargs["train_freq"] = tuple(kwargs["train_freq"])  # as rl-zoo3 does
    accepted = set(inspect.signature(cls.__init__).parameters) - {"self", "policy", "env"}
    unknown = sorted(set(kwargs) - accepted)
    if unknown:
        raise InvalidInputError(
            f"hyperparameters {unknown} are not arguments of {cls.__name__} (nor rl-zoo3 keys "
            f"{list(_LOOP_KEYS + _RL_ZOO_ONLY)})"
        )
    noise = hp.get("noise_type")
    if noise is not None:
        sigma = float(hp.get("noise_std", 0.1)) * np.ones(n_actions)
        kinds = {"normal": NormalActionNoise, "ornstein-uhlenbeck": OrnsteinUhlenbeckActionNoise}
        if noise not in kinds:
            raise InvalidInputError(f"hyperparameter noise_type must be in {list(kinds)}, got "
                                    f"{noise!r}")  # fmt: skip
        kwargs["action_noise"] = kinds[noise](mean=np.zeros(n_actions), sigma=sigma)
    return kwargs


def resolve_hyperparams(args: Args) -> tuple[dict, int, int]:
    """``(hyperparameters, total_timesteps, n_envs)`` of ``args``: the ``--env-id`` entry of
    the file with ``--hyperparams`` applied, and the budget and robot count (the fields,
    else the entry's ``n_timesteps`` / ``n_envs``): what :func:`main` trains with."""
    hp = load_hyperparams(args.algo, args.env_id, args.hyperparams_file, args.hyperparams)
    total_timesteps = int(args.total_timesteps or hp.get("n_timesteps", 0))
    n_envs = int(args.n_envs or hp.get("n_envs", 1))
    if total_timesteps < 1:
        raise InvalidInputError("--total-timesteps: not given and no n_timesteps in the file")
    return hp, total_timesteps, n_envs


def check_hyperparams(algo: str, hp: dict) -> None:
    """Judge the hyperparameters ``hp`` of ``algo`` as :func:`main` does before it trains
    (unknown keys rejected by name, ``normalize``, ``noise_type``): for callers that judge
    arguments before anything runs (``agents.sweep``)."""
    _algorithm_kwargs(algo, hp, n_actions=3)
    _normalize_kwargs(hp)


def check_args(args: Args) -> None:
    """Reject bad values before anything runs (naming the argument and what is expected)."""
    from rrr3_gym.disturbances import NAMES

    if args.algo not in ALGOS:
        raise InvalidInputError(f"--algo must be in {list(ALGOS)}, got {args.algo!r}")
    positive = ("torch_threads", "eval_freq", "checkpoint_freq", "eval_episodes")
    optional = ("total_timesteps", "n_envs", "eval_callback_episodes")
    for name in positive + optional:
        value = getattr(args, name)
        if value is None and name in optional:
            continue
        if not is_int(value) or value < 1:
            raise InvalidInputError(
                f"--{name.replace('_', '-')} must be a positive int, got {value!r}"
            )
    if not is_int(args.history) or args.history < 0:
        raise InvalidInputError(f"--history must be an int >= 0 (past steps), got {args.history!r}")
    if args.privileged_critic and args.algo != "ppo":
        raise InvalidInputError(f"--privileged-critic needs --algo ppo, got {args.algo!r}")
    if args.privileged_critic and args.vec_env != "batched":
        raise InvalidInputError("--privileged-critic needs --vec-env batched (its env reports "
                                "the drawn robot)")  # fmt: skip
    n_cb = eval_callback_episodes(args)
    callback = range(args.eval_callback_seed, args.eval_callback_seed + n_cb)
    final = range(args.eval_seed, args.eval_seed + args.eval_episodes)
    if not is_int(args.eval_callback_seed) or args.eval_callback_seed < 0:
        raise InvalidInputError(f"--eval-callback-seed must be an int >= 0, got "
                                f"{args.eval_callback_seed!r}")  # fmt: skip
    if set(callback) & set(final):
        raise InvalidInputError(
            f"--eval-callback-seed {args.eval_callback_seed}: the selection's seeds "
            f"{callback.start}..{callback.stop - 1} overlap the comparison's "
            f"{final.start}..{final.stop - 1} (--eval-seed, --eval-episodes)"
        )
    for name, values in (
        ("disturbance", (args.disturbance,)),
        ("eval_disturbance", (args.eval_disturbance,)),
        ("held_out", args.held_out),
    ):
        for v in values:
            if v not in NAMES:
                raise InvalidInputError(
                    f"--{name.replace('_', '-')} must be in {list(NAMES)}, got {v!r}"
                )


def eval_callback_episodes(args: Args) -> int:
    """The EvalCallback's episodes (``--eval-callback-episodes``; None: 10 if the task draws
    its robot (``randomize``) or its disturbance (``"random"``) per episode, else 2)."""
    if args.eval_callback_episodes is not None:
        return args.eval_callback_episodes
    from rrr3_gym import task_of

    _, registered = task_of(args.env_id, "--env-id")
    drawn = bool(registered.get("randomize")) or args.disturbance == "random"
    return 10 if drawn else 2


# --- environments ------------------------------------------------------------------------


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


# --- the agent -------------------------------------------------------------------------------


def zero_residual_init(model) -> None:
    """Zero the last layer of the policy's deterministic action (weights and bias): it is
    exactly 0 at the start, so training starts at the base controller's performance (the
    gradient still flows: d out / d W = the last hidden layer).

    PPO: the Gaussian mean (``policy.action_net``). SAC: the mean before tanh
    (``actor.mu``), and the state-dependent log-std layer set to the constant
    ``log_std_init`` (``policy_kwargs``; SB3 uses it only for gSDE otherwise), so the
    exploration starts at a chosen std instead of ~1 action unit. TD3: the actor's last
    linear layer before tanh, and its target copy."""
    import torch

    with torch.no_grad():
        if isinstance(model, (PPO, RecurrentPPO)):
            layers = [model.policy.action_net]
        elif isinstance(model, SAC):
            layers = [model.actor.mu]
            if not model.actor.use_sde:
                model.actor.log_std.weight.zero_()
                model.actor.log_std.bias.fill_(model.actor.log_std_init)
        elif isinstance(model, TD3):
            layers = [[m for m in model.actor.mu if isinstance(m, torch.nn.Linear)][-1]]
        else:
            raise InvalidInputError(f"model must be PPO, RecurrentPPO, SAC or TD3, got "
                                    f"{type(model).__name__}")  # fmt: skip
        for layer in layers:
            layer.weight.zero_()
            layer.bias.zero_()
        if isinstance(model, TD3):
            model.actor_target.load_state_dict(model.actor.state_dict())


class ZeroResidualInit(BaseCallback):
    """:func:`zero_residual_init` when training starts from scratch (``num_timesteps ==
    0``): rl-zoo3's route to it (``callback: agents.training.ZeroResidualInit``). List it
    before any evaluation callback."""

    def _on_training_start(self) -> None:
        if self.model.num_timesteps == 0:
            zero_residual_init(self.model)

    def _on_step(self) -> bool:
        return True


class EvalCallbackFromStart(EvalCallback):
    """SB3's ``EvalCallback`` that also evaluates before the first update (the learning
    curve starts at the initial policy: the base controller for a zero-initialized
    residual), logs each evaluation's RMS position error and wall-clock time, and, when
    resuming, continues the existing ``evaluations.npz``.

    Every evaluation runs the same episodes: the eval env is seeded with ``seed`` (robot i:
    ``seed + i``) before each one, so on a task that draws its robot per episode the
    models are compared on the same robots (SB3 would continue the random streams: a new
    draw at each evaluation, and the "best" model the luckiest). ``keep_metric`` says which
    model is the best one saved to ``best_model_save_path`` (``callback_on_new_best`` then
    runs): ``"return"`` the highest mean return (SB3's rule), ``"rms_position_error"`` the
    lowest mean RMS position error among the evaluations whose episodes last longest
    (:meth:`_score`).

    ``evaluations.npz`` gets, beside SB3's ``timesteps``, ``results`` (returns) and
    ``ep_lengths``: ``rms_position_error_mm`` (per episode, over the agent steps' ``info
    ["tracking_error"]``, 100 Hz; the eval env must pass that info entry) and
    ``wall_seconds`` (since ``learn`` started, earlier runs of a resumed run and the
    evaluations included)."""

    def __init__(self, *args, resume: bool = False, seed: int | None = None,
                 keep_metric: str = "return", best_model_save_path=None,
                 callback_on_new_best: BaseCallback | None = None, **kwargs) -> None:  # fmt: skip
        if keep_metric not in ("return", "rms_position_error"):
            raise InvalidInputError(f"keep_metric must be 'return' or 'rms_position_error', "
                                    f"got {keep_metric!r}")  # fmt: skip
        if kwargs.get("log_path") is None:  # SB3 records the evaluations only with a log
            raise InvalidInputError("EvalCallbackFromStart needs log_path (evaluations.npz)")
        super().__init__(*args, **kwargs)  # the best model: this class's rule, not SB3's
        self._resume = resume
        self._seed = seed
        self.keep_metric = keep_metric
        self.best_score: tuple[float, ...] | None = None
        self._best_path = best_model_save_path
        self._on_new_best = callback_on_new_best
        if callback_on_new_best is not None:
            callback_on_new_best.parent = self
        self.evaluations_rms: list[list[float]] = []
        self.evaluations_wall: list[float] = []
        self._wall_offset = 0.0
        self._start = time.perf_counter()
        self._squares = self._samples = np.zeros(0)

    def _init_callback(self) -> None:
        super()._init_callback()
        # EvalCallback's log_path is ".../evaluations"; np.savez appends ".npz"
        saved = None if self.log_path is None else Path(f"{self.log_path}.npz")
        if self._resume and saved is not None and saved.is_file():
            old = np.load(saved)
            self.evaluations_timesteps = [int(t) for t in old["timesteps"]]
            self.evaluations_results = [list(r) for r in old["results"]]
            self.evaluations_length = [list(r) for r in old["ep_lengths"]]
            n = len(self.evaluations_timesteps)
            width = len(self.evaluations_results[0]) if n else 0
            self.evaluations_rms = (
                [list(r) for r in old["rms_position_error_mm"]]
                if "rms_position_error_mm" in old else [[np.nan] * width] * n
            )  # fmt: skip
            self.evaluations_wall = (
                [float(w) for w in old["wall_seconds"]] if "wall_seconds" in old else [np.nan] * n
            )
            finite = [w for w in self.evaluations_wall if np.isfinite(w)]
            self._wall_offset = finite[-1] if finite else 0.0
            if self.evaluations_results:
                self.best_mean_reward = float(np.max(np.mean(old["results"], axis=1)))
                scores = [self._score(i) for i in range(n)]
                finite = [x for x in scores if np.all(np.isfinite(x))]
                self.best_score = max(finite, default=None)
        if self._best_path is not None:
            Path(self._best_path).mkdir(parents=True, exist_ok=True)
        if self._on_new_best is not None:
            self._on_new_best.init_callback(self.model)

    def _score(self, i: int) -> tuple[float, ...]:
        """Evaluation ``i``'s score under ``keep_metric`` (tuples, higher is better).
        ``"rms_position_error"`` ranks survival first, the mean episode length, then the
        lowest mean RMS error: a failed episode's record is short and its error small until
        the fall, so on RMS alone a policy that falls at once would be kept (a from-scratch
        run kept its initial model that way)."""
        if self.keep_metric == "return":
            return (float(np.mean(self.evaluations_results[i])),)
        return (
            float(np.mean(self.evaluations_length[i])),
            -float(np.mean(self.evaluations_rms[i])),
        )

    def _on_training_start(self) -> None:
        super()._on_training_start()
        self._start = time.perf_counter()
        if not self._resume:
            self.num_timesteps = self.model.num_timesteps
            self.n_calls = 0  # 0 % eval_freq == 0: evaluate now
            self._on_step()

    def _log_success_callback(self, locals_, globals_) -> None:
        super()._log_success_callback(locals_, globals_)
        error = locals_["info"].get("tracking_error")
        if error is not None:
            i = locals_["i"]
            self._squares[i] += float(error) ** 2
            self._samples[i] += 1

    def _on_step(self) -> bool:
        n = self.eval_env.num_envs
        self._squares, self._samples = np.zeros(n), np.zeros(n)
        before = len(self.evaluations_timesteps)
        if self._seed is not None and self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            self.eval_env.seed(self._seed)  # the same episodes at every evaluation
        result = super()._on_step()
        if self.log_path is not None and len(self.evaluations_timesteps) > before:
            with np.errstate(invalid="ignore", divide="ignore"):
                rms = 1e3 * np.sqrt(self._squares / self._samples)
            episodes = len(self.evaluations_results[-1])  # one episode per eval robot
            self.evaluations_rms.append([float(r) for r in rms[:episodes]])
            self.evaluations_wall.append(self._wall_offset + time.perf_counter() - self._start)
            extra = {"successes": self.evaluations_successes} if self.evaluations_successes else {}
            np.savez(
                self.log_path,
                timesteps=self.evaluations_timesteps,
                results=self.evaluations_results,
                ep_lengths=self.evaluations_length,
                rms_position_error_mm=self.evaluations_rms,
                wall_seconds=self.evaluations_wall,
                **extra,
            )
        if len(self.evaluations_timesteps) > before:
            score = self._score(-1)
            if self.best_score is None or score > self.best_score:
                self.best_score = score
                if self._best_path is not None:
                    self.model.save(Path(self._best_path) / "best_model")
                if self._on_new_best is not None:
                    result = self._on_new_best.on_step() and result
        return result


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


def _replay_buffer_of(checkpoint: Path) -> Path:
    m = _CHECKPOINT.match(checkpoint.name)
    return checkpoint.with_name(f"{m['prefix']}_replay_buffer_{m['steps']}_steps.pkl")


# --- the run folder ------------------------------------------------------------------------

_RUN_MARKERS = (RUN_FILES["args"], RUN_FILES["model"], "checkpoints", "eval")


def _run_folder(args: Args, name: str) -> Path:
    """The folder this run writes: ``--out``, or the resumed run's own folder. A new run
    refuses a folder that holds a run (or anything else) unless ``--overwrite``."""
    if args.resume is not None:
        resumed = Path(args.resume)
        if resumed.is_file() and resumed.parent.name == "checkpoints":
            resumed = resumed.parent.parent
        if not resumed.is_dir():
            raise InvalidInputError(f"--resume: no run folder at {args.resume!r}")
        if args.out is not None and Path(args.out).resolve() != resumed.resolve():
            raise InvalidInputError(
                f"--out {args.out!r}: a resumed run finishes in its own folder "
                f"{str(resumed)!r} (leave --out out, or give that folder)"
            )
        return resumed
    out = Path(args.out if args.out is not None else f"runs/{name}")
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"--out {str(out)!r} is a file, not a run folder")
    if out.is_dir() and any(out.iterdir()):
        is_run = any((out / m).exists() for m in _RUN_MARKERS)
        if not args.overwrite:
            what = "a run" if is_run else "other files"
            raise InvalidInputError(
                f"--out {str(out)!r} already holds {what}: pass --overwrite to replace it, "
                f"--resume {str(out)!r} to continue it, or another --out"
            )
        if not is_run:
            raise InvalidInputError(
                f"--out {str(out)!r} is not a run folder (no {list(_RUN_MARKERS)}): --overwrite "
                f"replaces only run folders"
            )
        shutil.rmtree(out)
    return out


def _check_resumable(out: Path, algo: str, env_kwargs: dict) -> None:
    """A resumed run keeps its algorithm and task (its args.json / env_kwargs.json)."""
    import json

    saved_args = out / RUN_FILES["args"]
    saved_env = out / RUN_FILES["env_kwargs"]
    if saved_args.is_file():
        old = json.loads(saved_args.read_text()).get("algo", "ppo")
        if old != algo:
            raise InvalidInputError(f"--algo {algo!r}: the resumed run {str(out)!r} is {old!r}")
    if saved_env.is_file():
        old_env = json.loads(saved_env.read_text())
        if old_env != json.loads(_json_text(env_kwargs)):
            raise InvalidInputError(
                f"--resume: the run {str(out)!r} trained in {old_env}; these arguments give "
                f"{env_kwargs} (pass the run's --env-id / --base / --disturbance / scales)"
            )


def _json_text(data) -> str:
    import json

    return json.dumps(data, default=str)


# --- main ---------------------------------------------------------------------------------


def main(args: Args, callbacks=()) -> dict:
    """Train (or resume), save the run folder, evaluate and return the comparison dict.
    ``callbacks``: more SB3 callbacks for ``model.learn`` (e.g. a sweep's reporter)."""
    import torch
    from stable_baselines3.common.utils import set_random_seed

    from agents.evaluation import (
        ZeroResidualPolicy,
        comparison_report,
        evaluate,
        load_runs,
        plot_errors,
        plot_learning_curve,
        plot_trajectories,
        run_comparison,
    )
    from agents.policy import load_policy

    check_args(args)
    start = time.perf_counter()
    env_kwargs = env_kwargs_of(args)  # the run folder's record (flat gym.make keywords)
    config = run_config(env_kwargs)  # the envs' configuration, as load_policy reads it back
    scratch = not config.action.base
    name = f"{args.algo}_{'scratch' if scratch else 'residual'}"
    gate = args.startup_gate and not scratch  # the gate concerns residuals on a base
    hp, total_timesteps, n_envs = resolve_hyperparams(args)
    out = _run_folder(args, name)
    if args.resume is not None:
        _check_resumable(out, args.algo, env_kwargs)
    algorithm_kwargs = _algorithm_kwargs(args.algo, hp, n_actions=3)
    normalize = _normalize_kwargs(hp)
    gamma = float(hp.get("gamma", 0.99))
    out.mkdir(parents=True, exist_ok=True)
    saved_args = dataclasses.asdict(args)
    n_callback = eval_callback_episodes(args)
    saved_args.update(out=str(out), total_timesteps=total_timesteps, n_envs=n_envs,
                      startup_gate=gate, resolved_hyperparams=hp,
                      eval_callback_episodes=n_callback)  # fmt: skip
    write_json(out / RUN_FILES["args"], saved_args)
    write_json(out / RUN_FILES["env_kwargs"], env_kwargs)

    # --- setup ------------------------------------------------------------------------------
    torch.set_num_threads(args.torch_threads)
    set_random_seed(args.seed)
    env_options = dict(vec_env=args.vec_env, gate=gate, gamma=gamma, norm_obs=normalize["norm_obs"],
                       history=args.history, privileged=args.privileged_critic)  # fmt: skip
    venv = make_training_env(config, n_envs, args.seed, norm_reward=normalize["norm_reward"],
                             **env_options)  # fmt: skip
    eval_env = make_training_env(config, n_callback, args.eval_callback_seed,
                                 training=False, info_keys=("tracking_error",),
                                 **env_options)  # fmt: skip
    tb_log = str(out / "tb") if args.tensorboard else None
    cls = ALGOS[args.algo]
    off_policy = args.algo != "ppo"
    if args.resume is not None:
        model_path, norm_path = find_checkpoint(args.resume)
        venv = VecNormalize.load(str(norm_path), venv.venv)
        model = cls.load(model_path, env=venv, device="cpu", tensorboard_log=tb_log)
        if off_policy and _replay_buffer_of(model_path).is_file():
            model.load_replay_buffer(_replay_buffer_of(model_path))
        print(f"resuming from {model_path} at {model.num_timesteps} steps")
    else:
        policy = hp.get("policy", "MlpPolicy")
        if args.privileged_critic:
            from agents.adaptation import AsymmetricActorCriticPolicy

            if policy != "MlpPolicy":
                raise InvalidInputError(f"--privileged-critic replaces MlpPolicy, got policy "
                                        f"{policy!r}")  # fmt: skip
            policy = AsymmetricActorCriticPolicy
        model = cls(policy, venv, tensorboard_log=tb_log, seed=args.seed, device="cpu",
                    verbose=0, **algorithm_kwargs)  # fmt: skip
        if args.zero_init:
            zero_residual_init(model)

    # --- training ---------------------------------------------------------------------------
    eval_callback = EvalCallbackFromStart(
        eval_env,
        n_eval_episodes=n_callback,
        eval_freq=max(args.eval_freq // n_envs, 1),
        log_path=str(out / "eval"),
        best_model_save_path=str(out / "best"),
        callback_on_new_best=SaveNormalizationCallback(out / "best" / RUN_FILES["vecnormalize"]),
        deterministic=True,
        resume=args.resume is not None,
        seed=args.eval_callback_seed,
        keep_metric=args.keep_metric,
    )
    checkpoints = CheckpointCallback(
        save_freq=max(args.checkpoint_freq // n_envs, 1),
        save_path=str(out / "checkpoints"),
        name_prefix=args.algo,
        save_vecnormalize=True,
        save_replay_buffer=off_policy,
    )
    remaining = total_timesteps - model.num_timesteps
    if remaining > 0:
        model.learn(
            remaining,
            callback=[eval_callback, checkpoints, *callbacks],
            progress_bar=args.progress_bar,
            reset_num_timesteps=args.resume is None,
            tb_log_name=args.algo,
        )
    train_time = time.perf_counter() - start
    model.save(out / "last_model.zip")
    venv.save(str(out / "last_vecnormalize.pkl"))
    best = out / "best" / "best_model.zip"
    if args.keep == "best" and best.is_file():
        shutil.copyfile(best, out / RUN_FILES["model"])
        shutil.copyfile(out / "best" / RUN_FILES["vecnormalize"], out / RUN_FILES["vecnormalize"])
    else:
        shutil.copyfile(out / "last_model.zip", out / RUN_FILES["model"])
        shutil.copyfile(out / "last_vecnormalize.pkl", out / RUN_FILES["vecnormalize"])
    venv.close()
    eval_env.close()

    # --- evaluation: every policy through the same evaluate_policy loop ------------------------
    learned = {name: load_policy(out), **load_runs(args.compare_runs)}
    comparison, traces = run_comparison(
        learned,
        disturbance=args.eval_disturbance,
        held_out=args.held_out,
        n_episodes=args.eval_episodes,
        seed=args.eval_seed,
        reference=name,
        # the baselines act in the trained task (a realistic id's robot), not v0's
        task=args.env_id,
    )
    comparison["meta"].update(
        trained=name,
        total_timesteps=int(model.num_timesteps),
        train_seconds=round(train_time, 1),
        total_seconds=round(time.perf_counter() - start, 1),
    )
    write_json(out / "comparison.json", comparison)
    report = comparison_report(comparison)
    (out / "comparison.md").write_text(report)

    # --- plots ------------------------------------------------------------------------------
    if args.plots:
        afcail = ZeroResidualPolicy(), {"controller": "afcail", "disturbance": args.disturbance}
        reference = evaluate(*afcail, n_episodes=n_callback, seed=args.eval_callback_seed)
        plot_learning_curve(
            out / "eval" / "evaluations.npz",
            out / "learning_curve.png",
            {"AFCAIL alone": reference.summary()["reward_mean"]},
            f"{name}: evaluation reward (disturbance {args.disturbance!r})",
        )
        plot_trajectories(traces, out / "trajectory.png")
        plot_errors(traces, out / "errors.png")

    print(report)
    print(f"{model.num_timesteps} steps, training {train_time:.0f} s, total "
          f"{comparison['meta']['total_seconds']:.0f} s; run folder {out}")  # fmt: skip
    return comparison
