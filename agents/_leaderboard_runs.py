"""The leaderboard's entries: the run folders of ``train.py``, found and grouped into one
policy per (algorithm, task, hyperparameters, budget), and what each run logged
(:mod:`agents.leaderboard` imports every name from here: use it from there)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from agents._leaderboard_scenarios import REFERENCE
from agents.evaluation import baselines as registered_baselines
from agents.evaluation import config_key, task_config
from agents.policy import RUN_FILES, run_config
from rrr3_gym.envs.configs import EnvConfig
from rrr3_gym.errors import InvalidInputError


def find_runs(paths) -> list[Path]:
    """Run folders (holding ``model.zip`` and ``env_kwargs.json``) among ``paths``: each path
    is a run folder or a folder searched recursively for them."""
    found: list[Path] = []
    for path in paths:
        p = Path(path)
        if not p.is_dir():
            raise InvalidInputError(f"runs: {str(path)!r} is not a folder")
        if _is_run(p):
            found.append(p)
            continue
        found.extend(sorted(d for d in p.rglob("*") if d.is_dir() and _is_run(d)))
    return list(dict.fromkeys(found))


def _is_run(p: Path) -> bool:
    return (p / RUN_FILES["model"]).is_file() and (p / RUN_FILES["env_kwargs"]).is_file()


@dataclass
class PolicyGroup:
    """One leaderboard entry: a baseline, or the runs of one trained policy (its seeds)."""

    label: str
    kind: str  # "baseline" or "learned"
    config: EnvConfig  # the task (each scenario sets the disturbance)
    env_kwargs: dict  # its record in leaderboard.json, as gym.make keywords
    runs: list[Path] = field(default_factory=list)
    algo: str | None = None
    args: list[dict] = field(default_factory=list)
    safety_filter: dict | None = None
    """A safety-filtered baseline's :class:`rrr3_gym.safety.SafetyFilter` keywords (its
    limits): ``config``'s law runs behind the filter (:func:`safety_filtered_group`)."""


SAFETY_FILTER_SUFFIX = "_safety_filter"
"""The label of a safety-filtered baseline: ``<law>_safety_filter``."""


def safety_filtered_group(law: str, baseline_task: str) -> PolicyGroup:
    """The classical safe baseline of a safe board: the registered law ``law`` alone (a zero
    residual) in the registered task ``baseline_task`` (its kwargs, the controller
    replaced, as every baseline's), run behind :class:`rrr3_gym.safety.SafetyFilter` at the
    task's own torque and joint-speed limits (``constraints.torque_limit`` [Nm],
    ``constraints.joint_speed_limit`` [rad/s]; the filter's other arguments its defaults),
    labelled ``<law>_safety_filter``. Scored as the other baselines: one deterministic run
    on the board's episodes (:func:`filtered_config`)."""
    if law not in registered_baselines():
        raise InvalidInputError(
            f"safety_filtered must name registered laws {list(registered_baselines())}, got {law!r}"
        )
    config = task_config(baseline_task, law)
    c = config.task.constraints
    if c.torque_limit is None or c.joint_speed_limit is None:
        raise InvalidInputError(
            "safety_filtered needs a task with a torque_limit and a joint_speed_limit (a safe "
            f"task, rrr3_gym.SAFE_TASKS), got {baseline_task!r} with constraints {c.to_dict()}"
        )
    limits = {"torque_limit": c.torque_limit, "speed_limit": c.joint_speed_limit}
    record = {"controller": law, **_registered_task(baseline_task), "safety_filter": limits}
    return PolicyGroup(law + SAFETY_FILTER_SUFFIX, "baseline", config, record, safety_filter=limits)


def filtered_config(g: PolicyGroup, config: EnvConfig, num_robots: int) -> EnvConfig:
    """``config`` (``g``'s task in a scenario) with its law, built for ``num_robots``
    robots from the config's own law options (:meth:`ActionConfig.law_config`), behind
    ``g``'s :class:`rrr3_gym.safety.SafetyFilter` (a fresh object: a filter serves one
    vector env)."""
    from rrr3_gym.safety import SafetyFilter

    a = config.action
    if a.initial_inertia is not None or a.keep_learned_inertia is not None:
        raise InvalidInputError(
            "a safety-filtered baseline runs its law as an object, which keeps its own "
            f"inertia: initial_inertia and keep_learned_inertia must be None, got "
            f"{a.initial_inertia!r}, {a.keep_learned_inertia!r}"
        )
    law = a.law.make_controller(a.law_config(), num_robots=num_robots)
    action = type(a)(controller=SafetyFilter(law, **g.safety_filter),
                     residual_scale=a.residual_scale, action_scale=a.action_scale)  # fmt: skip
    return config.replace(action=action)


def _registered_task(env_id: str) -> dict:
    """A registered task's options besides its controller (:func:`rrr3_gym.task_of`)."""
    from rrr3_gym import task_of

    return task_of(env_id, "baseline_task")[1]


_NOT_THE_POLICY = ("seed", "out", "resume", "overwrite", "progress_bar", "tensorboard", "plots",
                   "torch_threads", "vec_env", "compare_runs", "eval_episodes", "held_out",
                   "eval_disturbance")  # fmt: skip
"""``args.json`` entries that do not change the trained policy (``vec_env``: same numbers)."""


def group_runs(runs) -> list[PolicyGroup]:
    """Runs that differ only in their seed (and output folder) form one group, labelled
    ``<algo>_residual`` (on AFCAIL), ``<algo>_residual_<base>`` or ``<algo>_scratch``;
    ``<algo>`` is followed by ``_history<k>`` for a policy trained with an observation
    history of k steps and by ``_asym`` for one trained with a privileged critic (a policy
    with memory is named by it: ``history``, or ``recurrent`` in ``recurrent_ppo``)."""
    groups: dict[str, PolicyGroup] = {}
    for run in runs:
        args = _read_json(run / RUN_FILES["args"])
        env_kwargs = _read_json(run / RUN_FILES["env_kwargs"])
        algo = args.get("algo", "ppo")
        same = {k: v for k, v in args.items() if k not in _NOT_THE_POLICY}
        config = run_config(env_kwargs)
        # the task's configuration whatever the training disturbance (each scenario sets it)
        task = config.replace(task=config.task.replace(disturbance="paper"))
        key = json.dumps([algo, config_key(task), same], sort_keys=True, default=str)
        if key not in groups:
            controller = config.action.controller
            name = algo + (f"_history{args['history']}" if args.get("history") else "")
            name += "_asym" if args.get("privileged_critic") else ""
            label = f"{name}_scratch" if controller is None else f"{name}_residual"
            if controller not in (None, REFERENCE):
                label += f"_{controller}"
            taken = {g.label for g in groups.values()}
            base, k = label, 2
            while label in taken or label in registered_baselines():
                label, k = f"{base}_{k}", k + 1
            record = {k: v for k, v in env_kwargs.items() if k != "disturbance"}
            groups[key] = PolicyGroup(label, "learned", task, record, algo=algo)
        groups[key].runs.append(run)
        groups[key].args.append(args)
    return list(groups.values())


def _read_json(path: Path) -> dict:
    return json.loads(path.read_text()) if path.is_file() else {}


def _budget(g: PolicyGroup) -> dict:
    """Each run's training budget: ``total_timesteps`` (its comparison.json, else its
    args.json) and ``train_seconds`` (None where not recorded)."""
    steps, seconds = [], []
    for run, args in zip(g.runs, g.args):
        meta = _read_json(run / "comparison.json").get("meta", {})
        steps.append(meta.get("total_timesteps", args.get("total_timesteps")))
        seconds.append(meta.get("train_seconds"))
    return {"total_timesteps": steps, "train_seconds": seconds}


def _curve(run: Path) -> dict | None:
    """The run's EvalCallback log (``eval/evaluations.npz``) as a dict of arrays; None if it
    has none or one without the RMS error (older than it)."""
    path = run / "eval" / "evaluations.npz"
    if not path.is_file():
        return None
    data = dict(np.load(path))
    return data if "rms_position_error_mm" in data else None


def kept_initial_model(run: Path, args: dict) -> bool:
    """Whether the run's kept model (``model.zip``) is its initialization: ``--keep best``
    (the default) and its EvalCallback log's best evaluation, by its ``--keep-metric``
    (:class:`agents.training_callbacks.EvalCallbackFromStart`: the first of equal scores
    is kept), is the one at step 0, before any update. False without a log."""
    curve = _curve(run)
    if curve is None or args.get("keep", "best") != "best" or len(curve["timesteps"]) == 0:
        return False
    if args.get("keep_metric", "return") == "return":
        scores = [(float(np.mean(r)),) for r in curve["results"]]
    else:
        scores = [(float(np.mean(n)), -float(np.mean(e)))
                  for n, e in zip(curve["ep_lengths"], curve["rms_position_error_mm"])]  # fmt: skip
    kept = scores.index(max(scores))  # the first best: a later equal score is not kept
    return int(curve["timesteps"][kept]) == 0
