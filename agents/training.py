"""Training of ``train.py``: :func:`main`, the run folder it writes and resuming; the
machinery lies beside it, all importable from here: the arguments (:class:`Args`), the
hyperparameter files and the checks (:mod:`agents.training_args`), the VecEnv stack and
the start-up gate (:mod:`agents.training_env`), zero-initialized residuals and the SB3
callbacks (:mod:`agents.training_callbacks`).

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
import re
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.vec_env import VecNormalize

from agents.policy import ALGOS, RUN_FILES, run_config
from agents.training_args import (
    HYPERPARAMS,
    Args,
    _algorithm_kwargs,
    _normalize_kwargs,
    check_args,
    check_hyperparams,
    env_kwargs_of,
    eval_callback_episodes,
    kept_model,
    load_hyperparams,
    resolve_hyperparams,
)
from agents.training_callbacks import (
    EvalCallbackFromStart,
    SaveNormalizationCallback,
    ZeroResidualInit,
    zero_residual_init,
)
from agents.training_env import StartupGate, make_training_env
from rrr3_gym._cli import parse_args, write_json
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

# --- resuming and the run folder ----------------------------------------------------------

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
    """The replay buffer SB3's ``CheckpointCallback`` saves beside ``checkpoint``."""
    m = _CHECKPOINT.match(checkpoint.name)
    return checkpoint.with_name(f"{m['prefix']}_replay_buffer_{m['steps']}_steps.pkl")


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


@dataclass(frozen=True)
class _Run:
    """A run as :func:`main` resolved it from its arguments, before anything trains."""

    out: Path  # the run folder
    name: str  # <algo>_residual or <algo>_scratch: the trained policy's name in the comparison
    config: object  # the envs' EnvConfig (agents.policy.run_config of the env kwargs)
    gate: bool  # the start-up gate applies (it concerns residuals on a base)
    hp: dict  # the resolved hyperparameters
    total_timesteps: int
    n_envs: int
    algorithm_kwargs: dict  # the algorithm's constructor arguments of hp
    normalize: dict  # VecNormalize's norm_obs / norm_reward of hp
    gamma: float
    n_callback: int  # the EvalCallback's episodes
    off_policy: bool  # SAC, TD3: checkpoints hold (and resuming loads) a replay buffer


def _cost_kwargs(args: Args) -> dict:
    """PPO-Lagrangian's budget ``--cost-limit`` (the other algorithms have none)."""
    return {"cost_limit": float(args.cost_limit)} if args.algo == "ppo_lag" else {}


def _prepare_run(args: Args) -> _Run:
    """``args`` (checked) resolved: the task, the hyperparameters (judged), the run folder (a
    resumed run's algorithm and task judged against it), which is made and receives
    ``args.json`` and ``env_kwargs.json``."""
    env_kwargs = env_kwargs_of(args)  # the run folder's record (flat gym.make keywords)
    config = run_config(env_kwargs)  # the envs' configuration, as load_policy reads it back
    scratch = not config.action.base
    name = f"{args.algo}_{'scratch' if scratch else 'residual'}"
    hp, total_timesteps, n_envs = resolve_hyperparams(args)
    out = _run_folder(args, name)
    if args.resume is not None:
        _check_resumable(out, args.algo, env_kwargs)
    run = _Run(out=out, name=name, config=config, gate=args.startup_gate and not scratch, hp=hp,
               total_timesteps=total_timesteps, n_envs=n_envs,
               algorithm_kwargs={**_algorithm_kwargs(args.algo, hp, n_actions=3),
                                 **_cost_kwargs(args)},
               normalize=_normalize_kwargs(hp), gamma=float(hp.get("gamma", 0.99)),
               n_callback=eval_callback_episodes(args),
               off_policy=args.algo in ("sac", "td3"))  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    saved_args = dataclasses.asdict(args)
    saved_args.update(out=str(out), total_timesteps=total_timesteps, n_envs=n_envs,
                      startup_gate=run.gate, resolved_hyperparams=hp,
                      eval_callback_episodes=run.n_callback)  # fmt: skip
    write_json(out / RUN_FILES["args"], saved_args)
    write_json(out / RUN_FILES["env_kwargs"], env_kwargs)
    return run


def _make_envs(args: Args, run: _Run) -> tuple[VecNormalize, VecNormalize]:
    """``(training env, the EvalCallback's env)`` of the run (:func:`make_training_env`)."""
    env_options = dict(vec_env=args.vec_env, gate=run.gate, gamma=run.gamma,
                       norm_obs=run.normalize["norm_obs"], history=args.history,
                       privileged=args.privileged_critic)  # fmt: skip
    # PPO-Lagrangian reads each step's info["cost"] (the batched env passes only what is named)
    costs = ("cost",) if args.algo == "ppo_lag" else ()
    venv = make_training_env(run.config, run.n_envs, args.seed, info_keys=costs,
                             norm_reward=run.normalize["norm_reward"], **env_options)  # fmt: skip
    eval_env = make_training_env(run.config, run.n_callback, args.eval_callback_seed,
                                 training=False, info_keys=("tracking_error",),
                                 **env_options)  # fmt: skip
    return venv, eval_env


def _make_model(args: Args, run: _Run, venv: VecNormalize):
    """``(model, training env)``: with ``--resume`` its checkpoint loaded (its normalization
    statistics replace ``venv``'s; the replay buffer too if saved), else a new model of the
    run's policy and hyperparameters, zero-initialized with ``--zero-init``."""
    tb_log = str(run.out / "tb") if args.tensorboard else None
    cls = ALGOS[args.algo]
    if args.resume is not None:
        model_path, norm_path = find_checkpoint(args.resume)
        venv = VecNormalize.load(str(norm_path), venv.venv)
        model = cls.load(model_path, env=venv, device="cpu", tensorboard_log=tb_log,
                         **_cost_kwargs(args))  # fmt: skip
        if run.off_policy and _replay_buffer_of(model_path).is_file():
            model.load_replay_buffer(_replay_buffer_of(model_path))
        print(f"resuming from {model_path} at {model.num_timesteps} steps")
        return model, venv
    policy = run.hp.get("policy", "MlpPolicy")
    if args.privileged_critic:
        from agents.adaptation import AsymmetricActorCriticPolicy

        if policy != "MlpPolicy":
            raise InvalidInputError(f"--privileged-critic replaces MlpPolicy, got policy "
                                    f"{policy!r}")  # fmt: skip
        policy = AsymmetricActorCriticPolicy
    model = cls(policy, venv, tensorboard_log=tb_log, seed=args.seed, device="cpu",
                verbose=0, **run.algorithm_kwargs)  # fmt: skip
    if args.zero_init:
        zero_residual_init(model)
    return model, venv


def _learn(args: Args, run: _Run, model, eval_env: VecNormalize, callbacks) -> None:
    """Train ``model`` up to the run's total timesteps, with the EvalCallback (the learning
    curve in ``eval/``, the best model in ``best/``), the checkpoints in ``checkpoints/``
    and ``callbacks``."""
    out, n_envs = run.out, run.n_envs
    eval_callback = EvalCallbackFromStart(
        eval_env,
        n_eval_episodes=run.n_callback,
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
        save_replay_buffer=run.off_policy,
    )
    remaining = run.total_timesteps - model.num_timesteps
    if remaining > 0:
        model.learn(
            remaining,
            callback=[eval_callback, checkpoints, *callbacks],
            progress_bar=args.progress_bar,
            reset_num_timesteps=args.resume is None,
            tb_log_name=args.algo,
        )


def _keep_model(keep: str, out: Path, model, venv: VecNormalize) -> None:
    """Save the last model and statistics (``last_*``) and copy the kept ones (``--keep``:
    the best evaluated, if there is one, or the last) to ``model.zip`` / ``vecnormalize.pkl``."""
    model.save(out / "last_model.zip")
    venv.save(str(out / "last_vecnormalize.pkl"))
    best = out / "best" / "best_model.zip"
    if keep == "best" and best.is_file():
        shutil.copyfile(best, out / RUN_FILES["model"])
        shutil.copyfile(out / "best" / RUN_FILES["vecnormalize"], out / RUN_FILES["vecnormalize"])
    else:
        shutil.copyfile(out / "last_model.zip", out / RUN_FILES["model"])
        shutil.copyfile(out / "last_vecnormalize.pkl", out / RUN_FILES["vecnormalize"])


def _compare(args: Args, run: _Run, model, start: float, train_time: float):
    """``(comparison, traces, report)``: the kept policy (and ``--compare-runs``') against the
    scripted baselines, every policy through the same evaluate_policy loop, written to
    ``comparison.json`` and, as tables (``report``), ``comparison.md``. ``start``: the run's
    :func:`time.perf_counter` at its start; ``train_time``: the training's wall-clock [s]."""
    from agents.evaluation import comparison_report, load_runs, run_comparison
    from agents.policy import load_policy

    learned = {run.name: load_policy(run.out), **load_runs(args.compare_runs)}
    comparison, traces = run_comparison(
        learned,
        disturbance=args.eval_disturbance,
        held_out=args.held_out,
        n_episodes=args.eval_episodes,
        seed=args.eval_seed,
        reference=run.name,
        # the baselines act in the trained task (a realistic id's robot), not v0's
        task=args.env_id,
    )
    comparison["meta"].update(
        trained=run.name,
        total_timesteps=int(model.num_timesteps),
        train_seconds=round(train_time, 1),
        total_seconds=round(time.perf_counter() - start, 1),
    )
    write_json(run.out / "comparison.json", comparison)
    report = comparison_report(comparison)
    (run.out / "comparison.md").write_text(report)
    return comparison, traces, report


def _plot(args: Args, run: _Run, traces) -> None:
    """``learning_curve.png`` (AFCAIL alone on the EvalCallback's episodes as a reference
    line), ``trajectory.png`` and ``errors.png`` of the comparison's ``traces``."""
    from agents.evaluation import (
        ZeroResidualPolicy,
        evaluate,
        plot_errors,
        plot_learning_curve,
        plot_trajectories,
    )

    out = run.out
    afcail = ZeroResidualPolicy(), {"controller": "afcail", "disturbance": args.disturbance}
    reference = evaluate(*afcail, n_episodes=run.n_callback, seed=args.eval_callback_seed)
    plot_learning_curve(
        out / "eval" / "evaluations.npz",
        out / "learning_curve.png",
        {"AFCAIL alone": reference.summary()["reward_mean"]},
        f"{run.name}: evaluation reward (disturbance {args.disturbance!r})",
    )
    plot_trajectories(traces, out / "trajectory.png")
    plot_errors(traces, out / "errors.png")


def main(args: Args, callbacks=()) -> dict:
    """Train (or resume), save the run folder, evaluate and return the comparison dict.
    ``callbacks``: more SB3 callbacks for ``model.learn`` (e.g. a sweep's reporter)."""
    import torch
    from stable_baselines3.common.utils import set_random_seed

    check_args(args)
    start = time.perf_counter()
    run = _prepare_run(args)
    torch.set_num_threads(args.torch_threads)
    set_random_seed(args.seed)
    venv, eval_env = _make_envs(args, run)
    model, venv = _make_model(args, run, venv)
    _learn(args, run, model, eval_env, callbacks)
    train_time = time.perf_counter() - start
    _keep_model(kept_model(args), run.out, model, venv)
    venv.close()
    eval_env.close()
    comparison, traces, report = _compare(args, run, model, start, train_time)
    if args.plots:
        _plot(args, run, traces)
    print(report)
    print(f"{model.num_timesteps} steps, training {train_time:.0f} s, total "
          f"{comparison['meta']['total_seconds']:.0f} s; run folder {run.out}")  # fmt: skip
    return comparison
