"""Score scripted and learned policies identically: the comparison of ``train.py`` and ``make demo``.

Every policy is an object with SB3's ``predict(obs, state, episode_start, deterministic)``
paired with the configuration of the ``RRR3Track-v0`` it acts in (an
:class:`~rrr3_gym.envs.configs.EnvConfig`, or its flat ``gym.make`` keyword arguments).
:func:`evaluate` runs it with stable-baselines3's ``evaluate_policy`` for ``n_episodes``
seeded episodes (one per robot of an :class:`~agents.sb3_vec_env.RRR3SB3VecEnv`; robot i
seeded ``seed + i``), so the reward is the env's, summed over the episode, the same
function for every policy.

The paper's controllers are the env's built-in base controllers with a zero residual
(:class:`ZeroResidualPolicy`): ``controller="afcail"`` with zero action *is* AFCAIL at the
paper's 1 ms loop (the env reproduces :func:`rrr3_gym.closed_loop.run_closed_loop`), which
is what a residual policy must beat.

Errors and torques at the physics rate. The env reports the errors at the end of each agent
step (100 Hz) and the torque of the last physics step only; the peak torque of AFC's
start-up transient lies between those samples. So the episodes are recorded at every 1 ms
physics step by the env's core itself (:meth:`~rrr3_gym.envs.core.TrackingCore.start_recording`:
the frame kernel writes one row per robot and physics step), and :func:`evaluate` checks
the rows against the episode (position error at the end of every agent step to 1e-9 m).

Metrics per episode (:data:`METRICS`), then their mean and standard deviation over the
episodes: the episode reward [-]; RMS and peak Cartesian position error [mm]; RMS
orientation error [rad]; RMS joint error over time and the three joints [rad]; peak |torque|
over time and joints [Nm]; all over the physics samples ``0 < t <= T``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from stable_baselines3.common.evaluation import evaluate_policy

from agents.sb3_vec_env import DEFAULT_MAX_EPISODE_STEPS, make_sb3_vec_env
from controllers import registry
from rrr3_gym._validate import is_int
from rrr3_gym.closed_loop import summarize
from rrr3_gym.disturbances import HELD_OUT
from rrr3_gym.envs import layout as FK
from rrr3_gym.envs.configs import EnvConfig
from rrr3_gym.errors import InvalidInputError

__all__ = [
    "ZeroResidualPolicy",
    "EpisodeTrace",
    "PolicyEvaluation",
    "evaluate",
    "task_config",
    "in_task",
    "env_arguments",
    "config_key",
    "METRICS",
    "BASELINES",
    "baselines",
    "HELD_OUT_SET",
    "comparison_markdown",
    "load_runs",
    "policy_entries",
    "compare",
    "run_comparison",
    "comparison_report",
    "plot_learning_curve",
    "plot_trajectories",
    "plot_errors",
]

HELD_OUT_SET = (*HELD_OUT, "random")
"""Disturbances not used in training the headline policy (it trains on ``"paper"``):
:data:`rrr3_gym.disturbances.HELD_OUT` and ``"random"`` (a different ``A sin(w t + c)``,
``A ~ U(0, 30) Nm``, ``w ~ U(0.5, 2) rad/s``, drawn per seed)."""


def baselines() -> tuple[str, ...]:
    """The controllers compared as built-in base controllers with a zero residual: every
    registered law (:mod:`controllers.registry`), the paper's PID, AFC, AFCAIL first."""
    return tuple(registry.names())


BASELINES = ("pid", "afc", "afcail")
"""The paper's controllers (the first :func:`baselines`)."""

METRICS = {
    "reward": "episode reward (sum over the 500 agent steps) [-]",
    "rms_position_error_mm": "RMS Cartesian position error ||(x, y) - (x_d, y_d)|| [mm]",
    "peak_position_error_mm": "peak Cartesian position error [mm]",
    "rms_orientation_error_rad": "RMS orientation error phi - phi_d [rad]",
    "rms_joint_error_rad": "RMS joint error theta_d - theta over time and joints [rad]",
    "peak_torque_nm": "peak |control torque| over time and joints (1 ms samples) [Nm]",
    "peak_torque_after_startup_nm": "peak |control torque| for t >= 0.1 s, after the start-up transient [Nm]",
}
"""Per-episode metrics of :func:`evaluate` (the keys of comparison.json's entries)."""


def task_config(env_id: str, controller=None) -> EnvConfig:
    """The configuration of the registered task ``env_id`` (:func:`rrr3_gym.task_of`: its
    base controller and registered options), run by ``controller`` (a registered law name)
    instead of its base if given."""
    from rrr3_gym import task_of

    base, options = task_of(env_id)
    return EnvConfig.from_kwargs(controller=base if controller is None else controller, **options)


def in_task(task: EnvConfig, trained: EnvConfig) -> EnvConfig:
    """``task`` acted in by a policy trained in ``trained``: the task's configuration with
    the policy's action units (``residual_scale``, ``action_scale`` [Nm per unit])."""
    a = trained.action
    return task.replace(action=task.action.replace(residual_scale=a.residual_scale,
                                                   action_scale=a.action_scale))  # fmt: skip


def config_key(config: EnvConfig) -> str:
    """A configuration as a comparable text (equal configurations, equal keys): its JSON
    form (``to_dict``), for caches and matches."""
    import json

    return json.dumps(config.to_dict(), sort_keys=True, default=repr)


def env_arguments(config) -> dict:
    """The env's keyword arguments for ``config``: ``config=`` of an EnvConfig, a dict's
    flat ``gym.make("RRR3Track-v0", ...)`` keywords as they are (the env maps them:
    EnvConfig.from_kwargs); InvalidInputError for anything else."""
    if isinstance(config, EnvConfig):
        return {"config": config}
    if isinstance(config, dict):
        return dict(config)
    raise InvalidInputError(
        f"config must be an EnvConfig (rrr3_gym.envs.configs) or a dict of RRR3Track-v0's "
        f"keyword arguments, got {type(config).__name__}"
    )


STARTUP = 0.1
"""[s] end of the start-up transient (the robot starts at rest on a moving reference) for
``peak_torque_after_startup_nm``."""


class ZeroResidualPolicy:
    """Always the zero action: in an env with a base controller, the base controller alone."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation)
        shape = (3,) if obs.ndim == 1 else (obs.shape[0], 3)
        return np.zeros(shape, dtype=np.float32), None


@dataclass
class EpisodeTrace:
    """One evaluated episode at the physics rate (the replay, module docstring)."""

    t: np.ndarray
    """(T,) time of each sample [s] (end of each physics step)."""
    pose: np.ndarray
    """(T, 3) platform pose (x [m], y [m], phi [rad])."""
    pose_d: np.ndarray
    """(T, 3) desired pose."""
    position_error: np.ndarray
    """(T,) [m]."""
    orientation_error: np.ndarray
    """(T,) [rad]."""
    joint_error: np.ndarray
    """(T, 3) [rad]."""
    torque: np.ndarray
    """(T, 3) control torque [Nm]."""
    actions: np.ndarray
    """(steps, 3) the policy's actions (agent rate)."""
    reward: float
    """Episode reward [-] (the env's, at the agent rate)."""
    termination_reason: str | None = None
    """None, or the physics failure that ended the episode."""
    cost: float = math.nan
    """Episode cost: the sum of ``info["cost"]`` over its agent steps (an env with
    constraints, e.g. an id of ``rrr3_gym.SAFE_TASKS``); NaN without constraints."""

    def metrics(self) -> dict[str, float]:
        """The :data:`METRICS` of this episode: :func:`rrr3_gym.closed_loop.summarize` of
        the recorded samples (the same statistics as the reproduction's), in the units of
        the key names."""
        if self.t.size == 0:  # failed in its first physics step
            return {"reward": float(self.reward), **dict.fromkeys(list(METRICS)[1:], math.nan)}
        run = {
            "t": self.t, "position_error": self.position_error, "joint_error": self.joint_error,
            "orientation_error": self.orientation_error, "tau": self.torque,
        }  # fmt: skip
        whole = summarize(run)
        late = self.t >= STARTUP - 1e-12
        after = float(summarize(run, STARTUP)["peak_torque"]) if np.any(late) else 0.0
        return {
            "reward": float(self.reward),
            "rms_position_error_mm": 1e3 * float(whole["rms_position_error"]),
            "peak_position_error_mm": 1e3 * float(whole["peak_position_error"]),
            "rms_orientation_error_rad": float(whole["rms_orientation_error"]),
            "rms_joint_error_rad": float(whole["rms_joint_error"]),
            "peak_torque_nm": float(whole["peak_torque"]),
            "peak_torque_after_startup_nm": after,
        }


@dataclass
class PolicyEvaluation:
    """:func:`evaluate`'s result: the episodes and their statistics."""

    config: EnvConfig
    """The configuration of the env the episodes ran in."""
    episodes: list[EpisodeTrace] = field(default_factory=list)
    seed: int = 0

    def per_episode(self) -> dict[str, list[float]]:
        rows = [e.metrics() for e in self.episodes]
        return {k: [r[k] for r in rows] for k in METRICS}

    def summary(self) -> dict:
        """comparison.json's entry: ``<metric>_mean``/``_std`` for each metric (std over
        episodes, ddof 0), the per-episode values, ``n_episodes``, ``seeds`` and
        ``failures`` (episodes ended by a physics failure)."""
        per = self.per_episode()
        out: dict = {}
        for key, values in per.items():
            out[f"{key}_mean"] = float(np.mean(values))
            out[f"{key}_std"] = float(np.std(values))
        out["n_episodes"] = len(self.episodes)
        out["seeds"] = [self.seed + i for i in range(len(self.episodes))]
        out["failures"] = sum(e.termination_reason is not None for e in self.episodes)
        out["per_episode"] = per
        return out


def evaluate(
    policy,
    config,
    n_episodes: int = 10,
    seed: int = 0,
    max_episode_steps: int = DEFAULT_MAX_EPISODE_STEPS,
) -> PolicyEvaluation:
    """Run ``policy`` for ``n_episodes`` seeded episodes of ``RRR3Track-v0`` configured by
    ``config`` with SB3's ``evaluate_policy`` (deterministic actions), then replay them at
    the physics rate (module docstring).

    Args:
        policy: an object with SB3's ``predict`` (a model, a policy, :func:`agents.load_policy`'s
            result, :class:`ZeroResidualPolicy`).
        config: the env it acts in: an :class:`~rrr3_gym.envs.configs.EnvConfig`, or a
            dict of ``gym.make("RRR3Track-v0", ...)`` keyword arguments; anything else
            raises InvalidInputError.
        n_episodes: number of episodes; episode i runs on robot i, seeded ``seed + i``.
        seed: seed of the first episode.
        max_episode_steps: episode length [agent steps].
    """
    if not is_int(n_episodes) or n_episodes < 1:
        raise InvalidInputError(f"n_episodes must be a positive int, got {n_episodes!r}")
    if not hasattr(policy, "predict"):
        raise InvalidInputError(
            f"policy must have an SB3-style predict(), got {type(policy).__name__}"
        )
    venv = make_sb3_vec_env(
        n_episodes, seed=seed, max_episode_steps=max_episode_steps,
        info_keys=("tracking_error", "termination_reason"), **env_arguments(config),
    )  # fmt: skip
    constrained = venv.vector_env.core.constraints.active
    if constrained:  # the episode cost: the sum of the steps' info["cost"]
        inner = venv
        while hasattr(inner, "venv"):  # SB3's wrappers (VecMonitor) around RRR3SB3VecEnv
            inner = inner.venv
        inner.info_keys = (*inner.info_keys, "cost")
    costs = np.zeros(n_episodes) if constrained else np.full(n_episodes, math.nan)
    actions: list[list[np.ndarray]] = [[] for _ in range(n_episodes)]
    reasons: list[str | None] = [None] * n_episodes
    agent_errors: list[list[float]] = [[] for _ in range(n_episodes)]
    episode_reward = [float("nan")] * n_episodes

    def record(local_vars, _globals) -> None:
        # robot i runs exactly one episode: the one evaluate_policy counts
        i = local_vars["i"]
        actions[i].append(np.array(local_vars["actions"][i], dtype=np.float64))
        info = local_vars["info"]
        agent_errors[i].append(info["tracking_error"])
        if constrained:
            costs[i] += info["cost"]
        if "termination_reason" in info:  # only on the step that terminates
            reasons[i] = info["termination_reason"]
        if local_vars["done"]:
            episode_reward[i] = float(info["episode"]["r"])  # what evaluate_policy records

    core = venv.vector_env.core
    core.start_recording()
    evaluate_policy(
        policy,
        venv,
        n_eval_episodes=n_episodes,
        deterministic=True,
        callback=record,
    )
    rows = core.take_records()
    venv.close()
    traces = _traces(rows, core, seed, actions, agent_errors)
    result = PolicyEvaluation(config=core.config, seed=seed)
    for i, trace in enumerate(traces):
        trace.reward = episode_reward[i]
        trace.termination_reason = reasons[i]
        trace.cost = float(costs[i])
        result.episodes.append(trace)
    return result


def _traces(rows: np.ndarray, core, seed: int, actions, agent_errors) -> list[EpisodeTrace]:
    """Each robot's first episode from the core's physics-rate rows (rows of the steps the
    robot ran and survived: the state after each physics step and that step's torque)."""
    fs, dt = core.frame_skip, core.dt
    traces = []
    for i in range(len(actions)):
        steps = len(actions[i])
        r = rows[: steps * fs, i]
        for k in range(steps):  # the recording is the episode the env reported
            q = (k + 1) * fs - 1
            if r[q, FK.REC_NEXT_OK] == 0.0:
                break
            e_env, e_rec = agent_errors[i][k], r[q, FK.REC_NEXT_POSITION_ERROR]
            if not abs(e_env - e_rec) <= 1e-9:
                raise RuntimeError(
                    f"recording of episode {i} (seed {seed + i}) left the episode at agent "
                    f"step {k}: position error {e_rec!r} m vs {e_env!r} m in the env"
                )
        valid = r[:, FK.REC_NEXT_OK] != 0.0
        out = r[valid]
        traces.append(
            EpisodeTrace(
                t=(np.arange(len(r)) + 1)[valid] * dt,
                pose=out[:, FK.REC_NEXT_POSE : FK.REC_NEXT_POSE + 3],
                pose_d=out[:, FK.REC_NEXT_POSE_D : FK.REC_NEXT_POSE_D + 3],
                position_error=out[:, FK.REC_NEXT_POSITION_ERROR],
                orientation_error=out[:, FK.REC_NEXT_ORIENTATION_ERROR],
                joint_error=out[:, FK.REC_NEXT_JOINT_ERROR : FK.REC_NEXT_JOINT_ERROR + 3],
                torque=out[:, FK.REC_TORQUE : FK.REC_TORQUE + 3],
                actions=np.array(actions[i]),
                reward=math.nan,
            )
        )
    return traces


def comparison_markdown(policies: dict, title: str = "Comparison") -> str:
    """``{name: PolicyEvaluation.summary()}`` as a Markdown table (mean ± std over the
    episodes)."""
    lines = [
        f"### {title}",
        "",
        "| policy | reward | RMS pos [mm] | peak pos [mm] | RMS phi [mrad] | RMS joint [mrad] "
        "| peak torque [Nm] | peak torque t >= 0.1 s [Nm] | failures |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, s in policies.items():
        lines.append(
            f"| {name} | {s['reward_mean']:.1f} ± {s['reward_std']:.1f} "
            f"| {s['rms_position_error_mm_mean']:.3f} ± {s['rms_position_error_mm_std']:.3f} "
            f"| {s['peak_position_error_mm_mean']:.2f} "
            f"| {1e3 * s['rms_orientation_error_rad_mean']:.3f} "
            f"| {1e3 * s['rms_joint_error_rad_mean']:.3f} "
            f"| {s['peak_torque_nm_mean']:.1f} | {s['peak_torque_after_startup_nm_mean']:.1f} "
            f"| {s['failures']}/{s['n_episodes']} |"
        )
    return "\n".join(lines) + "\n"


# --- plots (matplotlib, Agg: no display needed) ----------------------------------------------

_COLORS = {
    "pid": "tab:gray",
    "afc": "tab:blue",
    "afcail": "tab:green",
    "ppo_residual": "tab:red",
    "ppo_scratch": "tab:purple",
}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_learning_curve(evaluations_npz, path, reference: dict[str, float] | None = None,
                        title: str = "PPO learning curve") -> None:  # fmt: skip
    """Mean ± std evaluation reward over training (``EvalCallback``'s evaluations.npz), with
    horizontal reference lines ``{label: reward}`` (AFCAIL's reward)."""
    plt = _pyplot()
    data = np.load(evaluations_npz)
    steps, results = data["timesteps"], np.asarray(data["results"], dtype=float)
    fig, ax = plt.subplots(figsize=(7, 4))
    if len(steps):
        mean, std = results.mean(axis=1), results.std(axis=1)
        ax.plot(steps, mean, "o-", color="tab:red", ms=3, label="PPO (deterministic eval)")
        ax.fill_between(steps, mean - std, mean + std, color="tab:red", alpha=0.2)
    for k, (label, value) in enumerate((reference or {}).items()):
        ax.axhline(value, ls="--", color=("tab:green", "tab:blue", "tab:gray")[k % 3], label=label)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode reward")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_trajectories(traces: dict[str, EpisodeTrace], path) -> None:
    """Path overlay in the plane and the orientation over time (first episode of each)."""
    plt = _pyplot()
    fig, (ax_xy, ax_phi) = plt.subplots(1, 2, figsize=(11, 4.5))
    first = next(iter(traces.values()))
    ax_xy.plot(first.pose_d[:, 0], first.pose_d[:, 1], "k--", lw=1.5, label="desired")
    ax_phi.plot(first.t, first.pose_d[:, 2], "k--", lw=1.5, label="desired")
    for name, tr in traces.items():
        color = _COLORS.get(name)
        ax_xy.plot(tr.pose[:, 0], tr.pose[:, 1], lw=1, color=color, label=name)
        ax_phi.plot(tr.t, tr.pose[:, 2], lw=1, color=color, label=name)
    ax_xy.set_xlabel("x [m]")
    ax_xy.set_ylabel("y [m]")
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.set_title("platform centre")
    ax_phi.set_xlabel("t [s]")
    ax_phi.set_ylabel("phi [rad]")
    ax_phi.set_title("platform orientation")
    for ax in (ax_xy, ax_phi):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_errors(traces: dict[str, EpisodeTrace], path) -> None:
    """Position error, orientation error and peak joint torque over time (1 ms samples)."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for name, tr in traces.items():
        color = _COLORS.get(name)
        axes[0].semilogy(tr.t, np.maximum(1e3 * tr.position_error, 1e-4), lw=0.8, color=color,
                         label=name)  # fmt: skip
        axes[1].plot(tr.t, 1e3 * tr.orientation_error, lw=0.8, color=color, label=name)
        axes[2].plot(tr.t, np.max(np.abs(tr.torque), axis=1), lw=0.8, color=color, label=name)
    # the start-up transient (first 50 ms) holds the torque peaks: zoom on it
    inset = axes[2].inset_axes([0.6, 0.35, 0.38, 0.6])
    for name, tr in traces.items():
        early = tr.t <= 0.05
        inset.plot(tr.t[early] * 1e3, np.max(np.abs(tr.torque[early]), axis=1), lw=0.8,
                   color=_COLORS.get(name))  # fmt: skip
    inset.set_xlabel("t [ms]", fontsize=7)
    inset.tick_params(labelsize=7)
    inset.grid(alpha=0.3)
    axes[0].set_ylabel("position error [mm]")
    axes[1].set_yscale("symlog", linthresh=1.0)  # PID's 0.1 rad next to AFC's 0.1 mrad
    axes[1].set_ylabel("orientation error [mrad]")
    axes[2].set_ylabel("max_i |torque_i| [Nm]")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, ncol=len(traces))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --- the comparison of train.py -----------------------------------------------------------------


def load_runs(runs) -> dict:
    """``{name: agents.load_policy(run)}`` for other run folders joining a comparison:
    ``"ppo_scratch"`` for a torque-action policy (``--base none``), ``"ppo_<folder>"``
    otherwise."""
    from agents.policy import load_policy

    out = {}
    for run in runs:
        policy = load_policy(run)
        scratch = not policy.config.action.base
        out["ppo_scratch" if scratch else f"ppo_{Path(run).name}"] = policy
    return out


def policy_entries(learned: dict | None = None, task: str = "RRR3Track-v0",
                   ) -> dict[str, tuple[object, EnvConfig]]:  # fmt: skip
    """``{name: (policy, the EnvConfig it acts in)}`` (the disturbance is the comparison's:
    :func:`compare` sets it): the paper's controllers (:func:`baselines`, zero residual on
    the built-in base) in the registered task ``task`` (:func:`task_config`, its controller
    replaced; e.g. a realistic id's robot) and the ``learned`` policies ``{name: policy
    with .config}`` (e.g. :func:`agents.load_policy` results) in their own."""
    entries: dict[str, tuple[object, EnvConfig]] = {
        c: (ZeroResidualPolicy(), task_config(task, c)) for c in baselines()
    }
    for name, policy in (learned or {}).items():
        entries[name] = (policy, policy.config)
    return entries


def _record(policy, config: EnvConfig, task: str) -> dict:
    """comparison.json's record of an entry's env, as ``gym.make`` keywords (the JSON form
    of the run folders): a baseline's controller with ``task``'s registered options, a
    learned policy's ``env_kwargs`` without its training disturbance (the comparison sets
    its own). Only a record: the envs are built from ``config``."""
    from rrr3_gym import task_of

    if isinstance(policy, ZeroResidualPolicy):
        return {"controller": config.action.controller, **task_of(task)[1]}
    return {k: v for k, v in policy.env_kwargs.items() if k != "disturbance"}


def compare(entries: dict, disturbance, n_episodes: int = 10, seed: int = 0):
    """Evaluate every entry of :func:`policy_entries` under ``disturbance``. Returns
    ``({name: PolicyEvaluation.summary()}, {name: first EpisodeTrace})``."""
    summaries, traces = {}, {}
    for name, (policy, config) in entries.items():
        config = config.replace(task=config.task.replace(disturbance=disturbance))
        result = evaluate(policy, config, n_episodes=n_episodes, seed=seed)
        summaries[name] = result.summary()
        traces[name] = result.episodes[0]
    return summaries, traces


def run_comparison(learned: dict, *, disturbance="paper", held_out=(), n_episodes: int = 10,
                   seed: int = 1000, reference: str | None = None,
                   task: str = "RRR3Track-v0"):  # fmt: skip
    """comparison.json's content: the :func:`compare` table of the paper's controllers and
    the ``learned`` policies under ``disturbance`` (top-level keys ``pid``, ``afc``,
    ``afcail``, and the learned names), ``held_out`` ``{name: table}`` for each held-out
    disturbance, and ``meta``. ``reference`` names the learned policy whose RMS position
    error and peak torque are compared with AFCAIL's in ``meta``. Returns
    ``(comparison, traces)`` (traces of the main table's first episodes). ``task``: the
    registered task id the baselines act in (:func:`policy_entries`)."""
    entries = policy_entries(learned, task)
    table, traces = compare(entries, disturbance, n_episodes, seed)
    held = {d: compare(entries, d, n_episodes, seed)[0] for d in held_out}
    meta: dict = {
        "scenario": {"disturbance": disturbance, "trajectory": "paper"},
        "n_episodes": n_episodes,
        "seed": seed,
        "metrics": METRICS,
        "env_kwargs": {name: _record(p, c, task) for name, (p, c) in entries.items()},
    }
    if reference is not None:
        ours, afcail = table[reference], table["afcail"]
        meta["reference"] = reference
        meta["ratio_rms_position_error_vs_afcail"] = (
            ours["rms_position_error_mm_mean"] / afcail["rms_position_error_mm_mean"]
        )
        meta["peak_torque_minus_afcail_nm"] = (
            ours["peak_torque_nm_mean"] - afcail["peak_torque_nm_mean"]
        )
        meta["held_out_ratio_rms_position_error_vs_afcail"] = {
            d: t[reference]["rms_position_error_mm_mean"]
            / t["afcail"]["rms_position_error_mm_mean"]
            for d, t in held.items()
        }
    return {**table, "held_out": held, "meta": meta}, traces


def comparison_report(comparison: dict) -> str:
    """comparison.json as Markdown: the main table, then one per held-out disturbance."""
    meta = comparison["meta"]
    table = {k: v for k, v in comparison.items() if k not in ("held_out", "meta")}
    text = comparison_markdown(
        table,
        f"Paper's scenario (disturbance {meta['scenario']['disturbance']!r}, "
        f"{meta['n_episodes']} seeded episodes)",
    )
    for d, held in comparison["held_out"].items():
        text += "\n" + comparison_markdown(held, f"Held-out disturbance {d!r}")
    if "reference" in meta:
        text += (
            f"\n{meta['reference']}: RMS position error "
            f"{meta['ratio_rms_position_error_vs_afcail']:.2f} x AFCAIL's, peak torque "
            f"{meta['peak_torque_minus_afcail_nm']:+.1f} Nm vs AFCAIL's; held out: "
            + ", ".join(
                f"{d} {r:.2f} x"
                for d, r in meta["held_out_ratio_rms_position_error_vs_afcail"].items()
            )
            + "\n"
        )
    return text
