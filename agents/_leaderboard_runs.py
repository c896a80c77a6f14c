"""The leaderboard's entries: the run folders of ``train.py`` (SB3) and of
``scripts/train_brax.py`` (brax on the JAX backend), found and grouped into one policy per
(algorithm, task, hyperparameters, budget), and what each run logged
(:mod:`agents.leaderboard` imports every name from here: use it from there).

Each trainer's folders are read through one :class:`RunFormat` (:data:`RUN_FORMATS`): the
files that mark a run, its entry (algorithm, task, label, what its seeds share), its policy
and its budget. A brax run's policy is loaded by :func:`agents.brax_policy.load_brax_policy`,
imported when a brax run is scored (the leaderboard itself imports no jax)."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from agents._leaderboard_scenarios import REFERENCE
from agents.brax_policy import PARAMS_FILE as BRAX_PARAMS_FILE
from agents.brax_policy import RUN_FILE as BRAX_RUN_FILE
from agents.evaluation import baselines as registered_baselines
from agents.evaluation import config_key, task_config
from agents.policy import RUN_FILES, load_policy, run_config
from rrr3_gym.envs.configs import ActionConfig, Constraints, EnvConfig
from rrr3_gym.errors import InvalidInputError


def find_runs(paths) -> list[Path]:
    """Run folders (of any :data:`RUN_FORMATS`: ``model.zip`` and ``env_kwargs.json`` for
    ``train.py``, ``brax_run.json`` and ``params.pkl`` for ``scripts/train_brax.py``) among
    ``paths``: each path is a run folder or a folder searched recursively for them."""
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
    return any(all((p / f).is_file() for f in fmt.files) for fmt in RUN_FORMATS.values())


def run_format(run: Path) -> RunFormat:
    """The :class:`RunFormat` of the folder ``run``: the brax one where it holds
    ``brax_run.json``, else ``train.py``'s (whose entry reads what the folder has)."""
    return RUN_FORMATS["brax" if (Path(run) / BRAX_RUN_FILE).is_file() else "sb3"]


def load_run(run: Path):
    """The policy of the run folder ``run`` (SB3's ``predict``), by its :class:`RunFormat`."""
    return run_format(run).load(Path(run))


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
    env_id: str | None = None
    """The registered task id its runs trained in, where they record one (a brax run's); the
    board refuses such runs of another task (:func:`check_board_task`)."""


@dataclass(frozen=True)
class RunEntry:
    """What one run folder tells its leaderboard entry (:meth:`RunFormat.entry`)."""

    algo: str  # the algo column
    label: str  # the entry's name before it is made unique
    config: EnvConfig  # its task, disturbance "paper" (each scenario sets it)
    env_kwargs: dict  # the task as gym.make keywords (leaderboard.json's env_kwargs)
    args: dict  # the run's own record (its seed; kept_initial_model reads it)
    same: dict  # what the seeds of one policy share (with algo and task: the group key)
    env_id: str | None = None  # the registered id it trained in, if it records one


@dataclass(frozen=True)
class RunFormat:
    """How the leaderboard reads one trainer's run folders."""

    trainer: str  # the script that writes them
    files: tuple[str, ...]  # the files that make a folder one of its runs
    entry: Callable[[Path], RunEntry]
    load: Callable[[Path], object]  # its policy: SB3's predict(obs, deterministic=True)
    budget: Callable[[Path, dict], tuple]  # (env steps, train seconds or None), from args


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
    return _task_of(env_id, "baseline_task")[1]


def _task_of(env_id: str, name: str = "env_id") -> tuple:
    from rrr3_gym import task_of

    return task_of(env_id, name)


_NOT_THE_POLICY = ("seed", "out", "resume", "overwrite", "progress_bar", "tensorboard", "plots",
                   "torch_threads", "vec_env", "compare_runs", "eval_episodes", "held_out",
                   "eval_disturbance")  # fmt: skip
"""``args.json`` entries that do not change the trained policy (``vec_env``: same numbers)."""


def group_runs(runs) -> list[PolicyGroup]:
    """Runs that differ only in their seed (and output folder) form one group. A
    ``train.py`` run is labelled ``<algo>_residual`` (on AFCAIL), ``<algo>_residual_<base>``
    or ``<algo>_scratch``; ``<algo>`` is followed by ``_history<k>`` for a policy trained
    with an observation history of k steps and by ``_asym`` for one trained with a
    privileged critic (a policy with memory is named by it: ``history``, or ``recurrent``
    in ``recurrent_ppo``). A brax run is labelled ``brax_<entry>`` after the folder that
    holds its seed folders (``brax/ppo-afcail/seed0``: ``brax_ppo-afcail``; a name that
    starts with ``brax`` as it is), its algo ``brax_<algo>``. A label already taken (or a
    baseline's) gets ``_2``, ``_3``, ..."""
    groups: dict[str, PolicyGroup] = {}
    for run in runs:
        e = run_format(run).entry(run)
        key = json.dumps([e.algo, config_key(e.config), e.same], sort_keys=True, default=str)
        if key not in groups:
            taken = {g.label for g in groups.values()}
            label, k = e.label, 2
            while label in taken or label in registered_baselines():
                label, k = f"{e.label}_{k}", k + 1
            groups[key] = PolicyGroup(label, "learned", e.config, e.env_kwargs, algo=e.algo,
                                      env_id=e.env_id)  # fmt: skip
        groups[key].runs.append(run)
        groups[key].args.append(e.args)
    return list(groups.values())


def _sb3_entry(run: Path) -> RunEntry:
    """A ``train.py`` run's entry from its ``args.json`` and ``env_kwargs.json``."""
    args = _read_json(run / RUN_FILES["args"])
    env_kwargs = _read_json(run / RUN_FILES["env_kwargs"])
    algo = args.get("algo", "ppo")
    config = run_config(env_kwargs)
    # the task's configuration whatever the training disturbance (each scenario sets it)
    task = config.replace(task=config.task.replace(disturbance="paper"))
    controller = config.action.controller
    name = algo + (f"_history{args['history']}" if args.get("history") else "")
    name += "_asym" if args.get("privileged_critic") else ""
    label = f"{name}_scratch" if controller is None else f"{name}_residual"
    if controller not in (None, REFERENCE):
        label += f"_{controller}"
    record = {k: v for k, v in env_kwargs.items() if k != "disturbance"}
    same = {k: v for k, v in args.items() if k not in _NOT_THE_POLICY}
    return RunEntry(algo, label, task, record, args, same)


def _sb3_budget(run: Path, args: dict) -> tuple:
    """``total_timesteps`` (its comparison.json, else its args.json) and ``train_seconds``
    (comparison.json's; None where not recorded)."""
    meta = _read_json(run / "comparison.json").get("meta", {})
    return meta.get("total_timesteps", args.get("total_timesteps")), meta.get("train_seconds")


_BRAX_RECORD = ("algo", "env_id", "seed", "env_steps", "wall_s", "hidden")
"""The entries of ``brax_run.json`` the leaderboard reads."""
_BRAX_NOT_THE_POLICY = ("seed", "env_steps", "wall_s", "final_metrics", "progress", "device",
                        "jax", "brax", "load_average")  # fmt: skip
"""``brax_run.json`` entries that the seeds of one policy need not share (measured, or the
machine's)."""


def _brax_entry(run: Path) -> RunEntry:
    """A ``scripts/train_brax.py`` run's entry from its ``brax_run.json``: the registered
    task ``env_id`` it trained in (its base law and options, as the baselines'), algo
    ``brax_<algo>``, labelled after the folder holding its seed folders."""
    record = _read_json(run / BRAX_RUN_FILE)
    missing = [k for k in _BRAX_RECORD if k not in record]
    if missing:
        raise InvalidInputError(
            f"{run / BRAX_RUN_FILE} must record {list(_BRAX_RECORD)} (scripts/train_brax.py's "
            f"record); it lacks {missing}"
        )
    env_id = record["env_id"]
    config = task_config(env_id)
    task = config.replace(task=config.task.replace(disturbance="paper"))
    base, options = _task_of(env_id)
    env_kwargs = {"controller": base, **{k: v for k, v in options.items() if k != "disturbance"}}
    entry = run.parent.name
    label = entry if entry.startswith("brax") else f"brax_{entry}"
    same = {k: v for k, v in record.items() if k not in _BRAX_NOT_THE_POLICY}
    same["entry"] = entry  # seeds in different entry folders stay different entries
    return RunEntry(f"brax_{record['algo']}", label, task, env_kwargs, record, same, env_id)


def _load_brax(run: Path):
    from agents.brax_policy import load_brax_policy  # jax, only when a brax run is scored

    return load_brax_policy(run)


RUN_FORMATS = {
    "sb3": RunFormat("train.py", (RUN_FILES["model"], RUN_FILES["env_kwargs"]), _sb3_entry,
                     load_policy, _sb3_budget),
    "brax": RunFormat("scripts/train_brax.py", (BRAX_RUN_FILE, BRAX_PARAMS_FILE), _brax_entry,
                      _load_brax, lambda run, record: (record["env_steps"], record["wall_s"])),
}  # fmt: skip
"""The run folders the leaderboard reads, by trainer (:func:`run_format`)."""


def _task_part(config: EnvConfig) -> str:
    """``config``'s task and robot without its law, disturbance or constraints (each
    scenario sets the disturbance; a safe board imposes its own constraints), as a key."""
    task = config.task.replace(disturbance="paper", constraints=Constraints())
    return config_key(config.replace(task=task, action=ActionConfig()))


def check_board_task(groups, baseline_task: str) -> None:
    """InvalidInputError naming the runs of ``groups`` that record a registered task id
    (``env_id``: brax runs) of another task than the board's registered ``baseline_task``
    (trajectory, robot, realism, reward, ...; the law, disturbance and constraints aside). A
    ``train.py`` run records its kwargs instead, and is scored in its own task whatever the
    board's."""
    board = _task_part(task_config(baseline_task))
    wrong = {}
    for g in groups:
        if g.env_id is not None and _task_part(g.config) != board:
            wrong.setdefault(g.env_id, []).extend(str(r) for r in g.runs)
    if wrong:
        raise InvalidInputError(
            f"runs must be of the board's task {baseline_task!r} (--task / baseline_task) "
            f"up to its law, disturbance and constraints; these record another env_id: "
            f"{wrong}. Pass the run folders of the board's task only"
        )


def _read_json(path: Path) -> dict:
    return json.loads(path.read_text()) if path.is_file() else {}


def _budget(g: PolicyGroup) -> dict:
    """Each run's training budget (its :meth:`RunFormat.budget`): ``total_timesteps`` (env
    steps) and ``train_seconds`` (wall-clock [s]; None where not recorded)."""
    steps, seconds = [], []
    for run, args in zip(g.runs, g.args):
        n, t = run_format(run).budget(run, args)
        steps.append(n)
        seconds.append(t)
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
