"""The leaderboard (``scripts/leaderboard.py``, ``make leaderboard``): every scripted baseline
and every trained policy on a suite of scenarios, with the statistics of Agarwal et al.
(2021), *Deep RL at the Edge of the Statistical Precipice* (the ``rliable`` library).

**Policies.** The scripted baselines (:func:`agents.evaluation.baselines`: every registered law, a zero residual on
each built-in base controller: one deterministic "run" each) and the run folders of
``train.py``, grouped into one policy per (algorithm, task, hyperparameters, budget): runs
that differ only in their training seed are the samples of one policy.

**Scenarios** (:data:`SCENARIOS`, taken by name): what replaces a part of each policy's own
configuration (its task; :func:`scenario_config`), written as ``gym.make`` keyword
arguments, e.g. ``{"disturbance": "heldout_step"}``. The suite's default
(:data:`DEFAULT_SUITE`) is the paper's scenario, the held-out disturbances and randomized
episodes (``"random"``: a different ``A sin(w t + c)`` per seed). A realism preset joins as
one more row of the table (``"realistic": {"realism": "realistic"}``).

**Statistics** per policy and scenario, over its training seeds: each run's score is the
mean over ``n_episodes`` seeded evaluation episodes (:func:`agents.evaluation.evaluate`) of
the RMS position error [mm] (1 ms samples) and of the return; the table gives the IQM
(interquartile mean: the mean of the middle 50 % of the runs, ``scipy.stats.trim_mean(x,
0.25)``) and its 95 % stratified-bootstrap confidence interval (``rliable``: runs resampled
with replacement within each scenario). Across scenarios, the *normalized score*
``AFCAIL's RMS error / the policy's`` (> 1: better than AFCAIL) feeds the overall IQM, the
performance profile (fraction of runs x scenarios whose score exceeds tau) and the
probability of improvement P(X > Y) of each learned policy over each other policy. AFCAIL's
error is measured on the policy's own task (e.g. a realistic one) in the same scenario.

**Time to threshold** (per run, then the IQM over seeds): the environment steps and the
wall-clock seconds until the run's EvalCallback log (``eval/evaluations.npz``: the mean over
its episodes of the RMS of ``info["tracking_error"]``, 100 Hz) first reaches ``threshold x``
AFCAIL's RMS error measured the same way (100 Hz samples, same disturbance and seeds). A run
that never reaches it counts as infinitely slow, so the IQM is infinite ("not reached") when
more than a quarter of the runs never reach it.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
import scipy.stats

from agents.evaluation import ZeroResidualPolicy, config_key, evaluate, task_config
from agents.evaluation import baselines as registered_baselines
from agents.policy import RUN_FILES, load_policy, run_config
from rrr3_gym.disturbances import HELD_OUT
from rrr3_gym.envs.configs import ActionConfig, EnvConfig, RobotConfig
from rrr3_gym.errors import InvalidInputError
from rrr3_gym.realism import HARSH_RANDOMIZATION, TYPICAL_RANDOMIZATION

__all__ = [
    "SCENARIOS",
    "DEFAULT_SUITE",
    "scenario_config",
    "iqm",
    "interval_estimates",
    "time_to_threshold",
    "find_runs",
    "group_runs",
    "build_leaderboard",
    "leaderboard_markdown",
    "scenarios_markdown",
    "write_leaderboard",
    "probability_of_improvement",
]

# as a dict of its fields (the scenario's kwargs go into leaderboard.json's meta as they are)
_HARSH_RANDOMIZATION = {
    f.name: getattr(HARSH_RANDOMIZATION, f.name) for f in fields(HARSH_RANDOMIZATION)
}

SCENARIOS: dict[str, dict] = {
    "paper": {"disturbance": "paper"},
    **{name: {"disturbance": name} for name in HELD_OUT},
    "random": {"disturbance": "random"},
    # the paper's disturbance on a realistic robot drawn per episode: exactly the options of
    # the realistic ids (rrr3_gym.REALISTIC_TASKS), so a policy trained there is scored in
    # its own task, and one trained on the ideal task is scored on the robot it would meet
    "realistic": {"disturbance": "paper", "realism": "realistic", "randomize": True},
    "harsh": {"disturbance": "paper", "realism": "harsh", "randomize": _HARSH_RANDOMIZATION},
}
"""Scenario name -> its ``gym.make`` keyword arguments: the disturbance, and the realism of
a robot scenario (:func:`scenario_config` lays them over each policy's task)."""

DEFAULT_SUITE = ("paper", *HELD_OUT, "random", "realistic", "harsh")
"""The scenarios of ``scripts/leaderboard.py`` by default."""


def scenario_config(config: EnvConfig, scenario: str) -> EnvConfig:
    """The configuration of a policy whose task is ``config`` in ``scenario``: its task with
    the scenario's disturbance; a scenario that sets a ``realism`` puts the policy's nominal
    robot (``params``) under that realism alone, so a realistic task in ``"realistic"`` is
    exactly itself and one in ``"harsh"`` is on the harsh robot only (no part of its own
    realism carried over); the disturbance scenarios keep the task's robot (a realistic
    policy is scored on its realistic robot under each disturbance). The action is the
    policy's."""
    if scenario not in SCENARIOS:
        raise InvalidInputError(f"scenario must be one of {list(SCENARIOS)}, got {scenario!r}")
    if not isinstance(config, EnvConfig):
        raise InvalidInputError(f"config must be an EnvConfig, got {type(config).__name__}")
    kwargs = SCENARIOS[scenario]
    own = EnvConfig.from_kwargs(**kwargs)  # the scenario's parts as objects
    robot = config.robot
    if "realism" in kwargs:
        robot = RobotConfig(params=config.robot.params, realism=own.robot.realism)
    return config.replace(task=config.task.replace(disturbance=own.task.disturbance), robot=robot)


REFERENCE = "afcail"
"""The baseline of the normalized scores and of the time-to-threshold."""


def _reference_task(config: EnvConfig) -> EnvConfig:
    """``config``'s task acted in by :data:`REFERENCE` alone (a zero residual: the policy's
    action replaced whole)."""
    return config.replace(action=ActionConfig(controller=REFERENCE))


# --- statistics ---------------------------------------------------------------------------


def iqm(values) -> float:
    """Interquartile mean: ``scipy.stats.trim_mean(values, 0.25)`` over all entries (rliable's
    ``aggregate_iqm``); infinite entries are allowed (they sort last)."""
    values = np.asarray(values, dtype=float).ravel()
    if values.size == 0:
        return math.nan
    with np.errstate(invalid="ignore"):
        return float(scipy.stats.trim_mean(values, 0.25))


def _quiet(func, *args, **kwargs):
    """rliable through arch's bootstrap, without arch's FutureWarning on ``random_state``
    (rliable passes a RandomState, which is what makes the intervals reproducible)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        return func(*args, **kwargs)


def interval_estimates(scores: dict[str, np.ndarray], reps: int = 2000, seed: int = 0,
                       ) -> dict[str, dict]:  # fmt: skip
    """``{name: {"iqm", "ci": [low, high]}}`` of ``{name: (runs, scenarios) scores}``: the IQM
    over runs and scenarios, and its 95 % stratified-bootstrap percentile interval (rliable:
    ``reps`` resamplings of the runs within each scenario)."""
    try:
        from rliable import library as rly
        from rliable import metrics
    except ImportError as exc:
        raise ImportError(f"the leaderboard's intervals need rliable ({exc}): install the "
                          "'tools' extra, pip install -c constraints.txt -e '.[tools]'") from exc  # fmt: skip

    scores = {k: np.atleast_2d(np.asarray(v, dtype=float)) for k, v in scores.items()}
    for name, s in scores.items():
        if s.ndim != 2 or s.shape[0] < 1 or not np.all(np.isfinite(s)):
            raise InvalidInputError(f"scores[{name!r}] must be a finite (runs, scenarios) "
                                    f"array, got {s!r}")  # fmt: skip
    if all(s.shape[0] == 1 for s in scores.values()):
        # one run (a deterministic baseline): every resampling is that run, so the interval
        # is the point; rliable would spend ~1 s per 2000 resamplings to say so
        point = {k: float(metrics.aggregate_iqm(s)) for k, s in scores.items()}
        return {k: {"iqm": v, "ci": [v, v]} for k, v in point.items()}
    point, ci = _quiet(
        rly.get_interval_estimates,
        scores,
        lambda s: np.array([metrics.aggregate_iqm(s)]),
        reps=reps,
        random_state=np.random.RandomState(seed),
    )
    return {k: {"iqm": float(point[k][0]), "ci": [float(ci[k][0, 0]), float(ci[k][1, 0])]}
            for k in scores}  # fmt: skip


def time_to_threshold(curve: dict, threshold_mm: float) -> dict:
    """The first evaluation of a run's log ``curve`` (``timesteps``, ``rms_position_error_mm``
    (evals, episodes), ``wall_seconds``) whose mean RMS error is <= ``threshold_mm``:
    ``{"steps", "wall_seconds"}`` (``inf`` both if never)."""
    rms = np.mean(np.asarray(curve["rms_position_error_mm"], dtype=float), axis=1)
    hit = np.flatnonzero(rms <= threshold_mm)
    if hit.size == 0:
        return {"steps": math.inf, "wall_seconds": math.inf}
    i = int(hit[0])
    return {"steps": float(curve["timesteps"][i]), "wall_seconds": float(curve["wall_seconds"][i])}


def probability_of_improvement(scores: dict[str, np.ndarray], name: str, others, *,
                               reps: int = 2000, seed: int = 0) -> dict:  # fmt: skip
    """rliable's probability of improvement P(X > Y) of policy ``name`` over each of
    ``others`` on the normalized scores ``{policy: (runs, scenarios)}`` (per scenario the
    Mann-Whitney probability that a run of X scores above a run of Y, ties counting half,
    averaged over the scenarios), with its 95 % stratified-bootstrap interval:
    ``{other: {"point", "ci": [low, high]}}``."""
    from rliable import library as rly
    from rliable import metrics

    pairs = {other: [scores[name], scores[other]] for other in others if other != name}
    if not pairs:
        return {}
    point, ci = _quiet(rly.get_interval_estimates, pairs, metrics.probability_of_improvement,
                       reps=reps, random_state=np.random.RandomState(seed))  # fmt: skip
    return {k: {"point": float(np.ravel(point[k])[0]),
                "ci": [float(np.ravel(ci[k])[0]), float(np.ravel(ci[k])[1])]} for k in pairs}  # fmt: skip


def perfect_tracker_return(config: EnvConfig, n_episodes: int = 1, seed: int = 0,
                           episode_steps: int = 500) -> float:  # fmt: skip
    """Reference return of an episode in the task ``config`` (an ``RRR3Track-v0``
    :class:`~rrr3_gym.envs.configs.EnvConfig`: its disturbance, trajectory, robot, realism
    and reward; its action plays no part):
    :func:`agents.headroom.perfect_tracker` over the episodes seeded ``seed + i``,
    ``i < n_episodes`` (the leaderboard's: a random disturbance or a randomized robot is
    drawn as in its evaluations), i.e. the tracking terms at their maximum at every step
    (zero error from t = 0, which the robot starting at rest cannot reach) minus the effort
    of the only torque that tracks exactly (the inverse dynamics of the episode's robot
    along the reference less the disturbance, Eq. 5)."""
    from agents.headroom import perfect_tracker

    return perfect_tracker("RRR3Track-v0", n_episodes=n_episodes, seed=seed,
                           max_episode_steps=episode_steps, config=config)["return"]  # fmt: skip


# --- run folders ------------------------------------------------------------------------------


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


# --- the leaderboard ---------------------------------------------------------------------------


def _episode_stats(result) -> dict:
    summary = result.summary()
    reasons = Counter(e.termination_reason for e in result.episodes if e.termination_reason)
    return {
        "rms_position_error_mm": summary["rms_position_error_mm_mean"],
        "reward": summary["reward_mean"],
        "failures": summary["failures"],
        "failure_reasons": dict(reasons),
        "episodes": summary["n_episodes"],
    }


def _agent_rate_rms_mm(result) -> float:
    """Mean over episodes of the RMS of the 100 Hz position-error samples (the EvalCallback's
    measure: the last physics sample of each agent step)."""
    frame_skip = result.config.task.frame_skip
    per = [1e3 * np.sqrt(np.mean(np.square(e.position_error[frame_skip - 1 :: frame_skip])))
           for e in result.episodes]  # fmt: skip
    return float(np.mean(per))


def build_leaderboard(run_paths=(), scenarios=DEFAULT_SUITE, *, baselines=None,
                      baseline_task: str = "RRR3Track-v0",
                      n_episodes: int = 10, seed: int = 1000, reps: int = 2000,
                      threshold: float = 0.5, achievable_candidates=None) -> dict:  # fmt: skip
    """leaderboard.json's content (module docstring) for the run folders found in
    ``run_paths`` and the ``baselines`` on the ``scenarios`` (names of :data:`SCENARIOS`);
    the baselines act in the registered task ``baseline_task`` (its kwargs, the controller
    replaced), e.g. a realistic one. ``achievable_candidates``: the gains among which
    :func:`agents.headroom.select_achievable` picks the achievable reference's (None:
    :data:`agents.headroom.ACHIEVABLE_GAINS`)."""
    unknown = [s for s in scenarios if s not in SCENARIOS]
    if unknown or not scenarios:
        raise InvalidInputError(
            f"scenarios must be names of {list(SCENARIOS)}, got {unknown or scenarios}"
        )
    baselines = registered_baselines() if baselines is None else tuple(baselines)
    if REFERENCE not in baselines:
        raise InvalidInputError(
            f"baselines must include {REFERENCE!r} (the reference), got {baselines}"
        )
    task = _registered_task(baseline_task)
    groups = [PolicyGroup(c, "baseline", task_config(baseline_task, c), {"controller": c, **task})
              for c in baselines]  # fmt: skip
    groups += group_runs(find_runs(run_paths))

    zero: dict[str, dict] = {}  # zero-residual evaluations by their configuration: each once

    def zero_residual(config: EnvConfig) -> dict:
        key = config_key(config)
        if key not in zero:
            zero[key] = _episode_stats(evaluate(ZeroResidualPolicy(), config,
                                                n_episodes=n_episodes, seed=seed))  # fmt: skip
        return zero[key]

    # per run and scenario: the episodes' mean scores
    table: dict[str, dict] = {}
    for g in groups:
        cells = {}
        if g.kind == "baseline":
            for s in scenarios:
                cells[s] = [zero_residual(scenario_config(g.config, s))]
        else:
            policies = [load_policy(r) for r in g.runs]
            for s in scenarios:
                config = scenario_config(g.config, s)
                cells[s] = [_episode_stats(evaluate(p, config, n_episodes=n_episodes, seed=seed))
                            for p in policies]  # fmt: skip
        table[g.label] = cells

    entries: dict[str, dict] = {}
    normalized: dict[str, np.ndarray] = {}

    def reference(task: EnvConfig, s: str) -> float:
        """AFCAIL's RMS error on the policy's task x scenario."""
        return zero_residual(scenario_config(_reference_task(task), s))["rms_position_error_mm"]

    for g in groups:
        cells = table[g.label]
        ref = {s: reference(g.config, s) for s in scenarios}
        per_scenario = {}
        for s in scenarios:
            runs = cells[s]
            rms = [r["rms_position_error_mm"] for r in runs]
            ret = [r["reward"] for r in runs]
            stats = interval_estimates({"rms": np.array(rms)[:, None], "ret": np.array(ret)[:, None]},
                                       reps=reps, seed=seed)  # fmt: skip
            reasons: Counter = Counter()
            for r in runs:
                reasons.update(r["failure_reasons"])
            per_scenario[s] = {
                "rms_position_error_mm": {**stats["rms"], "per_run": rms},
                "reward": {**stats["ret"], "per_run": ret},
                "failures": sum(r["failures"] for r in runs),
                "episodes": sum(r["episodes"] for r in runs),
                "failure_reasons": dict(reasons),
            }
        normalized[g.label] = np.array(
            [[ref[s] / cells[s][i]["rms_position_error_mm"] for s in scenarios]
             for i in range(len(cells[scenarios[0]]))]
        )  # fmt: skip
        entry = {
            "kind": g.kind,
            "algo": g.algo,
            "env_kwargs": g.env_kwargs,
            "runs": [str(r) for r in g.runs],
            "seeds": [a.get("seed") for a in g.args],
            "scenarios": per_scenario,
            "normalized_score": {
                **interval_estimates({"n": normalized[g.label]}, reps=reps, seed=seed)["n"],
                "per_run": normalized[g.label].tolist(),
            },
        }
        if g.kind == "learned":
            entry["budget"] = _budget(g)
            entry["time_to_threshold"] = _time_to_threshold(g, threshold, n_seed_default=seed)
            entry["learning_curve"] = _learning_curve(g, reps)
        entries[g.label] = entry
    baseline_names = [n for n, e in entries.items() if e["kind"] == "baseline"]
    for name, entry in entries.items():
        if entry["kind"] == "learned":
            entry["probability_of_improvement"] = probability_of_improvement(
                normalized, name, baseline_names, reps=max(reps // 25, 200)
            )

    from agents.headroom import ACHIEVABLE_GAINS, achievable_run, select_achievable

    headroom = {}
    task = groups[0].config.replace(action=ActionConfig())  # the baselines' task, no law
    candidates = ACHIEVABLE_GAINS if achievable_candidates is None else achievable_candidates
    achievable_gains = select_achievable(scenario_config(task, "paper"), candidates)["gains"]
    for s in scenarios:
        best = {}
        for kind in ("baseline", "learned"):
            names = [n for n, e in entries.items() if e["kind"] == kind]
            if names:
                top = max(names, key=lambda n: entries[n]["scenarios"][s]["reward"]["iqm"])
                cell = entries[top]["scenarios"][s]
                best[kind] = {"policy": top, "reward_iqm": cell["reward"]["iqm"],
                              "rms_position_error_mm_iqm": cell["rms_position_error_mm"]["iqm"]}  # fmt: skip
        perfect = perfect_tracker_return(scenario_config(task, s), n_episodes, seed)
        achievable = achievable_run(scenario_config(task, s), achievable_gains,
                                    n_episodes=n_episodes, seed=seed)  # fmt: skip
        headroom[s] = {"perfect_tracker_return": perfect, "achievable_return": achievable["return"],
                       "achievable_rms_position_error_mm": achievable["rms_position_error_mm"],
                       "achievable_failures": achievable["failures"],
                       "achievable_gains": achievable_gains, **best}  # fmt: skip
        if "baseline" in best and "learned" in best:
            gained = best["learned"]["reward_iqm"] - best["baseline"]["reward_iqm"]
            for name, ceiling in (("perfect", perfect), ("achievable", achievable["return"])):
                gap = ceiling - best["baseline"]["reward_iqm"]
                headroom[s][f"gap_closed_{name}"] = gained / gap if gap > 0 else math.nan
    return {
        "meta": {
            "scenarios": {s: SCENARIOS[s] for s in scenarios},
            "n_episodes": n_episodes,
            "seed": seed,
            "bootstrap_reps": reps,
            "confidence": 0.95,
            "reference": REFERENCE,
            "threshold": threshold,
            "normalized_score": f"{REFERENCE}'s RMS position error / the policy's (> 1: better)",
        },
        "policies": entries,
        "headroom": headroom,
        "_normalized": normalized,  # (runs, scenarios) arrays for the figures; not written
    }


def _budget(g: PolicyGroup) -> dict:
    steps, seconds = [], []
    for run, args in zip(g.runs, g.args):
        meta = _read_json(run / "comparison.json").get("meta", {})
        steps.append(meta.get("total_timesteps", args.get("total_timesteps")))
        seconds.append(meta.get("train_seconds"))
    return {"total_timesteps": steps, "train_seconds": seconds}


def _curve(run: Path):
    path = run / "eval" / "evaluations.npz"
    if not path.is_file():
        return None
    data = dict(np.load(path))
    return data if "rms_position_error_mm" in data else None


def _time_to_threshold(g: PolicyGroup, threshold: float, n_seed_default: int) -> dict:
    """Per run and IQM over the runs (module docstring); ``null`` where a run has no log."""
    per_run, references = [], {}
    for run, args in zip(g.runs, g.args):
        curve = _curve(run)
        if curve is None:
            per_run.append(None)
            continue
        # the run's own training task (its disturbance too), acted in by the reference
        task = _reference_task(run_config(_read_json(run / RUN_FILES["env_kwargs"])))
        key = config_key(task)
        n = int(np.shape(curve["rms_position_error_mm"])[1])
        s = int(args.get("eval_seed", n_seed_default))
        if (key, n, s) not in references:
            result = evaluate(ZeroResidualPolicy(), task, n_episodes=n, seed=s)
            references[key, n, s] = _agent_rate_rms_mm(result)
        reference = references[key, n, s]
        hit = time_to_threshold(curve, threshold * reference)
        per_run.append({**hit, "reference_rms_mm": reference})
    logged = [r for r in per_run if r is not None]
    out = {"per_run": per_run, "reached": sum(math.isfinite(r["steps"]) for r in logged),
           "runs": len(logged)}  # fmt: skip
    for key in ("steps", "wall_seconds"):
        out[f"iqm_{key}"] = iqm([r[key] for r in logged]) if logged else math.nan
    return out


def _learning_curve(g: PolicyGroup, reps: int) -> dict | None:
    """IQM over seeds (95 % bootstrap CI) of the evaluation return and RMS error at the
    evaluation steps every run logged."""
    from rliable import library as rly
    from rliable import metrics

    curves = [c for c in (_curve(r) for r in g.runs) if c is not None]
    if not curves:
        return None
    common = sorted(set.intersection(*(set(int(t) for t in c["timesteps"]) for c in curves)))
    out: dict = {"timesteps": common}
    for key, source in (("reward", "results"), ("rms_position_error_mm", "rms_position_error_mm")):
        rows = []
        for c in curves:
            index = {int(t): i for i, t in enumerate(c["timesteps"])}
            values = np.mean(np.asarray(c[source], dtype=float), axis=1)
            rows.append([values[index[t]] for t in common])
        scores = np.array(rows)  # (runs, evaluations)
        point, ci = _quiet(
            rly.get_interval_estimates,
            {"c": scores},
            lambda s: np.array([metrics.aggregate_iqm(s[:, t]) for t in range(s.shape[1])]),
            reps=max(reps // 25, 200),
            random_state=np.random.RandomState(0),
        )
        out[key] = {"iqm": point["c"].tolist(), "ci_low": ci["c"][0].tolist(),
                    "ci_high": ci["c"][1].tolist()}  # fmt: skip
    return out


# --- output -----------------------------------------------------------------------------------


def _fmt_interval(cell: dict, digits: int) -> str:
    lo, hi = cell["ci"]
    return f"{cell['iqm']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _fmt_time(value: float, unit: str) -> str:
    return "not reached" if not math.isfinite(value) else f"{value:.0f} {unit}"


def leaderboard_markdown(board: dict) -> str:
    """leaderboard.md: a table per scenario, the overall normalized score, time to threshold."""
    meta, policies = board["meta"], board["policies"]
    lines = [
        "# Leaderboard",
        "",
        f"IQM over training seeds and its 95 % stratified-bootstrap CI ({meta['bootstrap_reps']} "
        f"resamplings, rliable); each run scored by the mean over {meta['n_episodes']} seeded "
        f"episodes (seeds {meta['seed']}...). Baselines are deterministic: one run each.",
        "",
    ]
    for s, kwargs in meta["scenarios"].items():
        lines += [
            f"## Scenario {s!r} ({kwargs})",
            "",
            "| policy | runs | RMS position error [mm] | return | failures | budget [steps] | train [s] |",
            "|---|---|---|---|---|---|---|",
        ]
        for name, e in policies.items():
            c = e["scenarios"][s]
            fails = f"{c['failures']}/{c['episodes']}"
            if c["failure_reasons"]:
                fails += (
                    " (" + ", ".join(f"{k}: {v}" for k, v in c["failure_reasons"].items()) + ")"
                )
            budget = e.get("budget", {})
            steps = "/".join(str(x) for x in budget.get("total_timesteps", [])) or "-"
            secs = "/".join(
                "-" if x is None else f"{x:.0f}" for x in budget.get("train_seconds", [])
            )
            lines.append(
                f"| {name} | {len(e['runs']) or 1} | {_fmt_interval(c['rms_position_error_mm'], 3)} "
                f"| {_fmt_interval(c['reward'], 1)} | {fails} | {steps} | {secs or '-'} |"
            )
        lines.append("")
    lines += [
        f"## Overall: normalized score ({meta['normalized_score']}), IQM over runs x scenarios",
        "",
        "| policy | normalized score |",
        "|---|---|",
    ]
    lines += [f"| {n} | {_fmt_interval(e['normalized_score'], 3)} |" for n, e in policies.items()]
    learned = {n: e for n, e in policies.items() if e.get("probability_of_improvement")}
    if learned:
        others = list(next(iter(learned.values()))["probability_of_improvement"])
        lines += [
            "",
            "## Probability of improvement (rliable) of each learned policy over each baseline, "
            "on the normalized scores of every scenario, and its 95 % CI",
            "",
            "| policy | " + " | ".join(others) + " |",
            "|---|" + "---|" * len(others),
        ]
        for n, e in learned.items():
            p = e["probability_of_improvement"]
            lines.append(f"| {n} | " + " | ".join(
                f"{p[o]['point']:.2f} [{p[o]['ci'][0]:.2f}, {p[o]['ci'][1]:.2f}]" for o in others
            ) + " |")  # fmt: skip
    lines += [
        "",
        f"## Time to threshold: evaluation RMS error <= {meta['threshold']} x {meta['reference']}'s "
        "(100 Hz samples), IQM over seeds",
        "",
        "| policy | reached | env steps | wall-clock |",
        "|---|---|---|---|",
    ]
    for name, e in policies.items():
        t = e.get("time_to_threshold")
        if t is None:
            continue
        if t["runs"] == 0:
            lines.append(f"| {name} | - | no RMS log (eval/evaluations.npz older than it) | - |")
            continue
        lines.append(f"| {name} | {t['reached']}/{t['runs']} | {_fmt_time(t['iqm_steps'], 'steps')} "
                     f"| {_fmt_time(t['iqm_wall_seconds'], 's')} |")  # fmt: skip
    lines += [
        "",
        "## Headroom: return of a perfect tracker (zero error from t = 0, the effort of the "
        "inverse-dynamics torque of each episode's robot; agents.headroom), of the achievable "
        "reference (CTC + AFC on each episode's true model, seeing the measured signals a "
        "policy sees; controllers/ctc_afc.py), of the best baseline and of the best learned "
        "policy; the gap closed: (best learned - best baseline) / (ceiling - best baseline)",
        "",
        "| scenario | perfect tracker | achievable | best baseline | best learned "
        "| gap closed (perfect) | gap closed (achievable) |",
        "|---|---|---|---|---|---|---|",
    ]
    for s, h in board.get("headroom", {}).items():
        perfect = h["perfect_tracker_return"]
        cells = [f"{perfect:.1f}"]
        if "achievable_return" in h:
            cells.append(
                f"{h['achievable_return']:.1f} ({h['achievable_rms_position_error_mm']:.3f} mm)"
            )
        else:
            cells.append("-")
        for kind in ("baseline", "learned"):
            b = h.get(kind)
            cells.append(f"{b['policy']}: {b['reward_iqm']:.1f} ({b['rms_position_error_mm_iqm']:.3f} mm)"
                         if b else "-")  # fmt: skip
        for name in ("perfect", "achievable"):
            g = h.get(f"gap_closed_{name}")
            cells.append("-" if g is None or not math.isfinite(g) else f"{g:.1%}")
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    lines += ["", "Figures: performance_profile.png, probability_of_improvement.png, "
              "learning_curves.png.", ""]  # fmt: skip
    return "\n".join(lines)


def _short(value) -> str:
    """A scenario value for the table: a randomization dict as its changes to the typical."""
    if isinstance(value, dict) and set(value) == {f.name for f in fields(TYPICAL_RANDOMIZATION)}:
        changed = {k: v for k, v in value.items() if v != getattr(TYPICAL_RANDOMIZATION, k)}
        return "typical with " + ", ".join(f"{k}={v!r}" for k, v in changed.items())
    return repr(value)


def scenarios_markdown(names=None) -> str:
    """The scenario suite as a Markdown table: name, ``gym.make`` kwargs laid over each
    policy's task (:func:`scenario_config`), in the default suite or not."""
    names = list(SCENARIOS) if names is None else list(names)
    lines = ["| scenario | kwargs over each policy's task | default |", "|---|---|---|"]
    for name in names:
        if name not in SCENARIOS:
            raise InvalidInputError(f"scenario must be one of {list(SCENARIOS)}, got {name!r}")
        kwargs = ", ".join(f"{k}={_short(v)}" for k, v in SCENARIOS[name].items())
        lines.append(f"| `{name}` | `{kwargs}` | {'yes' if name in DEFAULT_SUITE else 'no'} |")
    return "\n".join(lines) + "\n"


def _json_safe(o):
    if isinstance(o, dict):
        return {k: _json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_json_safe(v) for v in o]
    if isinstance(o, float) and not math.isfinite(o):
        return None  # JSON has no inf/nan: "not reached" / no value
    if isinstance(o, np.generic):
        return _json_safe(o.item())
    return o


def write_leaderboard(board: dict, out, *, reps: int | None = None) -> list[Path]:
    """leaderboard.json, leaderboard.md and the figures into folder ``out``; returns the paths."""
    from rrr3_gym._cli import write_json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "leaderboard.json", out / "leaderboard.md"]
    write_json(written[0], _json_safe({k: v for k, v in board.items() if not k.startswith("_")}))
    written[1].write_text(leaderboard_markdown(board))
    written += _figures(board, out, reps or board["meta"]["bootstrap_reps"])
    return written


def _figures(board: dict, out: Path, reps: int) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import library as rly
    from rliable import metrics, plot_utils

    scores = board["_normalized"]
    paths = []
    top = max(float(np.max(v)) for v in scores.values())
    taus = np.linspace(0.0, max(top * 1.05, 1.5), 101)
    profiles, cis = _quiet(rly.create_performance_profile, scores, taus, reps=max(reps // 25, 200))
    palette = plt.get_cmap("tab10")
    colors = {name: palette(i % 10) for i, name in enumerate(profiles)}
    fig, ax = plt.subplots(figsize=(7, 4.5))
    plot_utils.plot_performance_profiles(profiles, taus, performance_profile_cis=cis, ax=ax,
                                         colors=colors,
                                         xlabel=r"normalized score $\tau$ (AFCAIL's RMS error / policy's)",
                                         ylabel=r"fraction with score $> \tau$")  # fmt: skip
    ax.axvline(1.0, color="k", lw=0.8, ls="--")
    handles = [matplotlib.lines.Line2D([0], [0], color=c, lw=2) for c in colors.values()]
    ax.legend(handles, list(colors), fontsize=8)
    fig.tight_layout()
    paths.append(out / "performance_profile.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    learned = [n for n, e in board["policies"].items() if e["kind"] == "learned"]
    pairs = {f"{x},{y}": [scores[x], scores[y]] for x in learned for y in scores if y != x}
    fig, ax = plt.subplots(figsize=(6, 0.5 + 0.45 * max(len(pairs), 1)))
    if pairs:
        probs, prob_cis = _quiet(rly.get_interval_estimates, pairs, metrics.probability_of_improvement,
                                                     reps=max(reps // 25, 200),
                                                     random_state=np.random.RandomState(0))  # fmt: skip
        plot_utils.plot_probability_of_improvement(probs, prob_cis, ax=ax)
    else:
        ax.text(0.5, 0.5, "no learned policy", ha="center", va="center")
        ax.set_axis_off()
    fig.tight_layout()
    paths.append(out / "probability_of_improvement.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, (ax_rms, ax_ret) = plt.subplots(1, 2, figsize=(11, 4))
    for name in learned:
        curve = board["policies"][name].get("learning_curve")
        if not curve:
            continue
        steps = curve["timesteps"]
        for ax, key in ((ax_rms, "rms_position_error_mm"), (ax_ret, "reward")):
            (line,) = ax.plot(steps, curve[key]["iqm"], "o-", ms=3, label=name)
            ax.fill_between(steps, curve[key]["ci_low"], curve[key]["ci_high"],
                            color=line.get_color(), alpha=0.2)  # fmt: skip
    ax_rms.set_ylabel("evaluation RMS position error [mm] (100 Hz)")
    if ax_rms.lines:
        ax_rms.set_yscale("log")  # residuals (~1 mm) and from-scratch runs (~100 mm) on one axis
    ax_ret.set_ylabel("evaluation return")
    for ax in (ax_rms, ax_ret):
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=8)
    fig.suptitle("learning curves: IQM over seeds, 95 % bootstrap CI")
    fig.tight_layout()
    paths.append(out / "learning_curves.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths
