"""The arguments of a training (:class:`Args`, the fields of ``train.py``'s command line),
the task and the hyperparameters they name, and their checks before anything runs (what
:func:`agents.training.main` trains with; its docstring describes the task and the
hyperparameter files). Importable from :mod:`agents.training` as well.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

from agents.evaluation import HELD_OUT_SET
from agents.policy import ALGOS
from rrr3_gym._validate import is_int, is_real
from rrr3_gym.envs.configs import DEFAULT_ACTION_SCALE, DEFAULT_RESIDUAL_SCALE
from rrr3_gym.errors import InvalidInputError

__all__ = [
    "Args",
    "env_kwargs_of",
    "load_hyperparams",
    "resolve_hyperparams",
    "check_hyperparams",
    "check_args",
    "eval_callback_episodes",
    "kept_model",
    "HYPERPARAMS",
]

HYPERPARAMS = Path(__file__).resolve().parents[1] / "hyperparams"
"""Folder of the per-algorithm hyperparameter files ``<algo>.yml`` (rl-zoo3's format)."""


@dataclass
class Args:
    """Train a policy (PPO, SAC or TD3; by default PPO residual on AFCAIL) and compare it
    with the scripted baselines."""

    # --- the learner ------------------------------------------------------------------------
    algo: Literal["ppo", "sac", "td3", "recurrent_ppo", "ppo_lag"] = "ppo"
    """stable-baselines3 algorithm (recurrent_ppo: sb3-contrib's RecurrentPPO, an LSTM policy; ppo_lag: PPO-Lagrangian, agents.ppo_lagrangian, with --cost-limit); its defaults are the --env-id entry of hyperparams/<algo>.yml"""
    cost_limit: float | None = None
    """budget on the expected episode cost (the sum of the steps' info["cost"] over an episode) of --algo ppo_lag, required there and only there; the task must report info["cost"]"""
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
    keep: Literal["best", "last"] | None = None
    """model.zip is the EvalCallback's best model ('best', by --keep-metric) or the final one ('last'); None: 'best', but 'last' with --algo ppo_lag (the evaluation's best return ignores the cost budget)"""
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


def _init_arguments(cls: type) -> set[str]:
    """The named arguments of ``cls(...)``: its ``__init__``'s, and, where that passes
    ``**kwargs`` on (a subclass such as PPOLagrangian of PPO), its bases' in MRO order."""
    names: set[str] = set()
    for klass in cls.__mro__:
        if "__init__" not in vars(klass):
            continue
        parameters = inspect.signature(klass.__init__).parameters.values()
        names |= {p.name for p in parameters if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)}
        if not any(p.kind is p.VAR_KEYWORD for p in parameters):
            break
    return names


def _algorithm_kwargs(algo: str, hp: dict, n_actions: int) -> dict:
    """The algorithm's constructor arguments of a hyperparameter entry (unknown keys are
    rejected by name)."""
    cls = ALGOS[algo]
    kwargs = {k: v for k, v in hp.items() if k not in _RL_ZOO_ONLY + _LOOP_KEYS}
    if isinstance(kwargs.get("train_freq"), list):
        kwargs["train_freq"] = tuple(kwargs["train_freq"])  # as rl-zoo3 does
    if "cost_limit" in kwargs:
        raise InvalidInputError("hyperparameter cost_limit: the budget is train.py's "
                                "--cost-limit, not an entry of the file")  # fmt: skip
    accepted = _init_arguments(cls) - {"self", "policy", "env"}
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
    _check_cost_limit(args)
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


def _check_cost_limit(args: Args) -> None:
    """``--cost-limit``: a finite number >= 0 with ``--algo ppo_lag``, absent otherwise (the
    hyperparameter file does not set it: :func:`_algorithm_kwargs`)."""
    value = args.cost_limit
    if args.algo != "ppo_lag":
        if value is not None:
            raise InvalidInputError(f"--cost-limit applies to --algo ppo_lag only, got --algo "
                                    f"{args.algo!r}")  # fmt: skip
        return
    if value is None:
        raise InvalidInputError("--algo ppo_lag needs --cost-limit (the budget on the expected "
                                "episode cost, a number >= 0)")  # fmt: skip
    if not is_real(value) or not (0.0 <= float(value) < math.inf):
        raise InvalidInputError(f"--cost-limit must be a finite number >= 0 (cost per "
                                f"episode), got {value!r}")  # fmt: skip


def kept_model(args: Args) -> str:
    """``--keep``, or its default: ``"last"`` for PPO-Lagrangian (the EvalCallback ranks by
    return or error alone, so its best model would be the one that spends the most of the
    cost budget), ``"best"`` for the others."""
    if args.keep is not None:
        return args.keep
    return "last" if args.algo == "ppo_lag" else "best"


def eval_callback_episodes(args: Args) -> int:
    """The EvalCallback's episodes (``--eval-callback-episodes``; None: 10 if the task draws
    its robot (``randomize``) or its disturbance (``"random"``) per episode, else 2)."""
    if args.eval_callback_episodes is not None:
        return args.eval_callback_episodes
    from rrr3_gym import task_of

    _, registered = task_of(args.env_id, "--env-id")
    drawn = bool(registered.get("randomize")) or args.disturbance == "random"
    return 10 if drawn else 2
