"""Train a PPO residual policy on top of AFCAIL, evaluate it against the paper's controllers
and print the comparison (issue 5: the project's main job).

    python train.py                      # the headline defaults (about 5-10 min on 2 cores)
    python train.py --base none --out runs/scratch     # PPO from scratch (the ablation)
    python train.py --resume runs/ppo_residual --total-timesteps 2000000  # train on
    python train.py --help

The agent acts in ``RRR3Track-v0`` with ``controller=args.base``: every 10 ms it adds a
residual torque (``residual_scale`` Nm per action unit) to AFCAIL's, which runs at every
1 ms physics step. The policy's mean starts at exactly zero (last layer zeroed), so
training starts at AFCAIL's performance. The run folder ``--out`` receives:

========================  ==================================================================
``model.zip``             the SB3 PPO model (the best evaluated one, see ``--keep``)
``vecnormalize.pkl``      its observation normalization statistics
``args.json``             these arguments; ``env_kwargs.json``: the ``gym.make`` kwargs
``comparison.json``       pid / afc / afcail / ppo_residual (or ppo_scratch) on the paper's
                          scenario over ``--eval-episodes`` seeded episodes, and the held-out
                          disturbances (``agents.evaluation.METRICS``)
``comparison.md``         the same as tables
``learning_curve.png``    evaluation reward over training, AFCAIL's as a reference line
``trajectory.png``        path and orientation of each policy; ``errors.png``: over time
``checkpoints/``          periodic model + normalization (for ``--resume``)
``eval/``, ``best/``      EvalCallback's log and best model; ``tb/``: TensorBoard logs
========================  ==================================================================

Every hyperparameter is a field of :class:`Args` below (one documented place; the field
docstrings are the ``--help`` text).
"""

from __future__ import annotations

import dataclasses
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from agents.evaluation import HELD_OUT_SET
from rrr3_gym.disturbances import NAMES


@dataclass
class Args:
    """Train a PPO residual policy on AFCAIL and compare it with PID, AFC and AFCAIL."""

    # --- run ------------------------------------------------------------------------------
    total_timesteps: int = 1_000_000
    """environment (agent) steps to train for in total (a resumed run counts its past steps)"""
    seed: int = 0
    """seed of PPO, of the networks' initialization and of the training envs (robot i: seed + i)"""
    out: str = "runs/ppo_residual"
    """run folder: model, normalization statistics, arguments, comparison, plots, logs"""
    resume: str | None = None
    """resume from a checkpoint '<prefix>_<steps>_steps.zip' or a run folder (its latest checkpoint)"""
    n_envs: int = 8
    """robots simulated in parallel for training (one batched env)"""
    vec_env: Literal["batched", "dummy"] = "batched"
    """'batched': agents.sb3_vec_env (one compiled step for all robots); 'dummy': SB3's DummyVecEnv of gym.make envs (same numbers, slower)"""
    torch_threads: int = 1
    """torch CPU threads (1: the networks are small; leaves the other core to the env)"""
    progress_bar: bool = True
    """show a progress bar (tqdm/rich) during training"""
    tensorboard: bool = True
    """write TensorBoard logs to OUT/tb"""

    # --- the task -------------------------------------------------------------------------
    base: Literal["afcail", "afc", "pid", "none"] = "afcail"
    """base controller under the residual; 'none': the policy outputs the joint torques itself (PPO from scratch)"""
    residual_scale: float = 10.0
    """residual torque per action unit [Nm] (base controllers); AFC's loop integrates it, so a few Nm already act strongly"""
    action_scale: float = 100.0
    """torque per action unit [Nm] for --base none"""
    disturbance: str = "paper"
    """training disturbance (a name of rrr3_gym.disturbances.NAMES; 'random' draws A sin(w t + c) per episode)"""
    startup_gate: bool = True
    """zero residual in the first 10 ms of an episode, where AFCAIL's start-up torque peaks (agents.policy.startup_gate)"""

    # --- PPO (stable-baselines3) ----------------------------------------------------------
    learning_rate: float = 3e-4
    """Adam learning rate"""
    n_steps: int = 256
    """steps per robot per rollout (rollout = n_steps * n_envs transitions)"""
    batch_size: int = 256
    """minibatch size"""
    n_epochs: int = 10
    """passes over each rollout"""
    gamma: float = 0.99
    """discount factor (horizon ~ 1 / (1 - gamma) = 100 steps = 1 s)"""
    gae_lambda: float = 0.95
    """GAE lambda"""
    clip_range: float = 0.2
    """PPO clipping parameter"""
    ent_coef: float = 0.0
    """entropy bonus coefficient"""
    vf_coef: float = 0.5
    """value loss coefficient"""
    max_grad_norm: float = 0.5
    """gradient clipping norm"""
    log_std_init: float = -1.5
    """initial log standard deviation of the Gaussian policy (-1.5: std 0.22 action units, 2.2 Nm of exploration at residual_scale 10)"""
    net_arch: tuple[int, ...] = (64, 64)
    """hidden layers of the policy and of the value network"""
    zero_init: bool = True
    """zero the policy mean's last layer: the initial residual is exactly 0 (training starts at the base controller)"""
    norm_reward: bool = True
    """normalize rewards (VecNormalize) during training; observations are always normalized"""

    # --- evaluation -----------------------------------------------------------------------
    eval_freq: int = 50_000
    """evaluate the deterministic policy every this many environment steps (EvalCallback)"""
    eval_callback_episodes: int = 2
    """episodes per EvalCallback evaluation (the paper's scenario is deterministic)"""
    keep: Literal["best", "last"] = "best"
    """model.zip is the EvalCallback's best model ('best') or the final one ('last')"""
    checkpoint_freq: int = 200_000
    """save a checkpoint (model + VecNormalize) every this many environment steps"""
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


def env_kwargs_of(args: Args) -> dict:
    """The ``gym.make("RRR3Track-v0", ...)`` keyword arguments the agent trains in."""
    if args.base == "none":
        return {"controller": None, "action_scale": args.action_scale,
                "disturbance": args.disturbance}  # fmt: skip
    return {"controller": args.base, "residual_scale": args.residual_scale,
            "disturbance": args.disturbance}  # fmt: skip


def check_args(args: Args) -> None:
    """Reject bad values before anything runs (naming the argument and what is expected)."""
    from rrr3_gym.errors import InvalidInputError

    positive = ("total_timesteps", "n_envs", "torch_threads", "n_steps", "batch_size", "n_epochs",
                "eval_freq", "eval_callback_episodes", "checkpoint_freq", "eval_episodes")  # fmt: skip
    for name in positive:
        value = getattr(args, name)
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise InvalidInputError(
                f"--{name.replace('_', '-')} must be a positive int, got {value!r}"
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
    if not 0.0 < args.gamma <= 1.0:
        raise InvalidInputError(f"--gamma must be in (0, 1], got {args.gamma!r}")
    if args.base == "none" and args.startup_gate:
        args.startup_gate = False  # the gate concerns residuals on a base controller


def main(args: Args, callbacks=()) -> dict:
    """Train (or resume), save the run folder, evaluate and return the comparison dict.
    ``callbacks``: more SB3 callbacks for ``model.learn`` (e.g. a sweep's reporter)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CheckpointCallback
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
    from agents.policy import RUN_FILES, load_policy
    from agents.training import (
        EvalCallbackFromStart,
        SaveNormalizationCallback,
        find_checkpoint,
        make_training_env,
        write_json,
        zero_residual_init,
    )

    check_args(args)
    start = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env_kwargs = env_kwargs_of(args)
    name = "ppo_scratch" if args.base == "none" else "ppo_residual"
    write_json(out / RUN_FILES["args"], dataclasses.asdict(args))
    write_json(out / RUN_FILES["env_kwargs"], env_kwargs)

    # --- setup ------------------------------------------------------------------------------
    torch.set_num_threads(args.torch_threads)
    set_random_seed(args.seed)
    env_options = dict(vec_env=args.vec_env, gate=args.startup_gate, gamma=args.gamma)
    venv = make_training_env(env_kwargs, args.n_envs, args.seed, norm_reward=args.norm_reward,
                             **env_options)  # fmt: skip
    eval_env = make_training_env(env_kwargs, args.eval_callback_episodes, args.eval_seed,
                                 training=False, **env_options)  # fmt: skip
    tb_log = str(out / "tb") if args.tensorboard else None
    if args.resume is not None:
        model_path, norm_path = find_checkpoint(args.resume)
        venv = type(venv).load(str(norm_path), venv.venv)
        model = PPO.load(model_path, env=venv, device="cpu", tensorboard_log=tb_log)
        print(f"resuming from {model_path} at {model.num_timesteps} steps")
    else:
        model = PPO(
            "MlpPolicy",
            venv,
            learning_rate=args.learning_rate,
            n_steps=args.n_steps,
            batch_size=args.batch_size,
            n_epochs=args.n_epochs,
            gamma=args.gamma,
            gae_lambda=args.gae_lambda,
            clip_range=args.clip_range,
            ent_coef=args.ent_coef,
            vf_coef=args.vf_coef,
            max_grad_norm=args.max_grad_norm,
            policy_kwargs=dict(
                log_std_init=args.log_std_init,
                net_arch=dict(pi=list(args.net_arch), vf=list(args.net_arch)),
            ),
            tensorboard_log=tb_log,
            seed=args.seed,
            device="cpu",
            verbose=0,
        )
        if args.zero_init:
            zero_residual_init(model)

    # --- training ---------------------------------------------------------------------------
    eval_callback = EvalCallbackFromStart(
        eval_env,
        n_eval_episodes=args.eval_callback_episodes,
        eval_freq=max(args.eval_freq // args.n_envs, 1),
        log_path=str(out / "eval"),
        best_model_save_path=str(out / "best"),
        callback_on_new_best=SaveNormalizationCallback(out / "best" / RUN_FILES["vecnormalize"]),
        deterministic=True,
        resume=args.resume is not None,
    )
    checkpoints = CheckpointCallback(
        save_freq=max(args.checkpoint_freq // args.n_envs, 1),
        save_path=str(out / "checkpoints"),
        name_prefix="ppo",
        save_vecnormalize=True,
    )
    remaining = args.total_timesteps - model.num_timesteps
    if remaining > 0:
        model.learn(
            remaining,
            callback=[eval_callback, checkpoints, *callbacks],
            progress_bar=args.progress_bar,
            reset_num_timesteps=args.resume is None,
            tb_log_name="ppo",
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
        reference = evaluate(*afcail, n_episodes=args.eval_callback_episodes, seed=args.eval_seed)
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


if __name__ == "__main__":
    from agents.training import parse_args

    sys.exit(0 if main(parse_args(Args)) is not None else 1)
