"""The leaderboard (``scripts/leaderboard.py``, ``make leaderboard``): every scripted baseline
and every trained policy on a suite of scenarios, with the statistics of Agarwal et al.
(2021), *Deep RL at the Edge of the Statistical Precipice* (the ``rliable`` library).

**Policies.** The scripted baselines (:func:`agents.evaluation.baselines`: every registered law, a zero residual on
each built-in base controller: one deterministic "run" each) and the run folders of
``train.py`` (SB3) and of ``scripts/train_brax.py`` (brax on the JAX backend, scored in the
numba env by :mod:`agents.brax_policy`; its task the registered id it trained in, which must
be the board's: :func:`agents._leaderboard_runs.check_board_task`), grouped into one policy
per (algorithm, task, hyperparameters, budget): runs that differ only in their training
seed are the samples of one policy. A brax entry's budget is its recorded ``env_steps``
and ``wall_s``; it has no evaluation log, so no time to threshold or learning curve.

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

**Learned nothing** (``policies.<name>.learned_nothing``, every entry; False for a
baseline): a learned policy whose every run kept its initial model (its best evaluation
was the one at step 0) or scores exactly as its base controller alone in every scenario
(a zero-initialized residual that never moved). The tables mark it ("learned nothing"),
and it never counts as the best learned policy of the headroom.

**Parts.** This module evaluates the policies and assembles the board; the scenario suite
(``agents._leaderboard_scenarios``), the statistics (``agents._leaderboard_stats``), the run
folders (``agents._leaderboard_runs``) and the files written (``agents._leaderboard_report``)
live beside it, every public name imported here.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from pathlib import Path

import numpy as np

from agents._leaderboard_report import leaderboard_markdown, scenarios_markdown, write_leaderboard
from agents._leaderboard_runs import (
    PolicyGroup,
    _budget,
    _curve,
    _read_json,
    _registered_task,
    check_board_task,
    filtered_config,
    find_runs,
    group_runs,
    kept_initial_model,
    load_run,
    safety_filtered_group,
)
from agents._leaderboard_scenarios import (
    DEFAULT_SUITE,
    REFERENCE,
    SCENARIOS,
    _reference_task,
    scenario_config,
)
from agents._leaderboard_stats import (
    curve_estimates,
    interval_estimates,
    iqm,
    probability_of_improvement,
    time_to_threshold,
)
from agents.evaluation import ZeroResidualPolicy, config_key, evaluate, task_config
from agents.evaluation import baselines as registered_baselines
from agents.policy import RUN_FILES, run_config
from rrr3_gym.envs.configs import ActionConfig, EnvConfig
from rrr3_gym.errors import InvalidInputError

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
    "feasible",
    "leaderboard_markdown",
    "scenarios_markdown",
    "write_leaderboard",
    "probability_of_improvement",
    "relabel_board",
]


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


def _episode_stats(result) -> dict:
    summary = result.summary()
    reasons = Counter(e.termination_reason for e in result.episodes if e.termination_reason)
    stats = {
        "rms_position_error_mm": summary["rms_position_error_mm_mean"],
        "reward": summary["reward_mean"],
        "failures": summary["failures"],
        "failure_reasons": dict(reasons),
        "episodes": summary["n_episodes"],
    }
    constraints = result.config.task.constraints
    if constraints.active:  # the mean episode cost, the fraction of episodes over the budget
        cost = np.array([e.cost for e in result.episodes])
        stats["episode_cost"] = float(np.mean(cost))
        stats["over_limit"] = float(np.mean(cost > constraints.cost_limit))
    return stats


def _agent_rate_rms_mm(result) -> float:
    """Mean over episodes of the RMS of the 100 Hz position-error samples (the EvalCallback's
    measure: the last physics sample of each agent step)."""
    frame_skip = result.config.task.frame_skip
    per = [1e3 * np.sqrt(np.mean(np.square(e.position_error[frame_skip - 1 :: frame_skip])))
           for e in result.episodes]  # fmt: skip
    return float(np.mean(per))


class _ZeroResidual:
    """The episodes' mean scores (:func:`_episode_stats`) of a zero residual in a
    configuration, ``n_episodes`` seeded from ``seed``: each configuration evaluated once."""

    def __init__(self, n_episodes: int, seed: int):
        self.n_episodes, self.seed = n_episodes, seed
        self.cache: dict[str, dict] = {}

    def __call__(self, config: EnvConfig) -> dict:
        key = config_key(config)
        if key not in self.cache:
            self.cache[key] = _episode_stats(evaluate(ZeroResidualPolicy(), config,
                                                      n_episodes=self.n_episodes, seed=self.seed))  # fmt: skip
        return self.cache[key]


def build_leaderboard(run_paths=(), scenarios=DEFAULT_SUITE, *, baselines=None,
                      baseline_task: str = "RRR3Track-v0",
                      n_episodes: int = 10, seed: int = 1000, reps: int = 2000,
                      threshold: float = 0.5, achievable_candidates=None,
                      safety_filtered=()) -> dict:  # fmt: skip
    """leaderboard.json's content (module docstring) for the run folders found in
    ``run_paths`` and the ``baselines`` on the ``scenarios`` (names of :data:`SCENARIOS`);
    the baselines act in the registered task ``baseline_task`` (its kwargs, the controller
    replaced), e.g. a realistic one. ``safety_filtered``: registered laws that also join
    as baselines behind :class:`rrr3_gym.safety.SafetyFilter` at the task's torque and
    joint-speed limits (rows ``<law>_safety_filter``;
    :func:`agents._leaderboard_runs.safety_filtered_group`; a safe ``baseline_task``
    only). ``achievable_candidates``: the gains among which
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
    groups += [safety_filtered_group(c, baseline_task) for c in dict.fromkeys(safety_filtered)]
    learned = group_runs(find_runs(run_paths))
    check_board_task(learned, baseline_task)  # before any evaluation
    groups += learned
    constraints = groups[0].config.task.constraints
    if constraints.active:  # a safe board: every policy scored under the board's constraints
        groups = [_constrained(g, constraints) for g in groups]
    zero = _ZeroResidual(n_episodes, seed)
    # per run and scenario: the episodes' mean scores
    table = {g.label: _run_scores(g, scenarios, zero) for g in groups}
    entries: dict[str, dict] = {}
    normalized: dict[str, np.ndarray] = {}
    for g in groups:
        cells = table[g.label]
        # AFCAIL's RMS error on the policy's task x scenario
        ref = {s: zero(scenario_config(_reference_task(g.config), s))["rms_position_error_mm"]
               for s in scenarios}  # fmt: skip
        normalized[g.label] = np.array(
            [[ref[s] / cells[s][i]["rms_position_error_mm"] for s in scenarios]
             for i in range(len(cells[scenarios[0]]))]
        )  # fmt: skip
        entries[g.label] = _entry(g, cells, normalized[g.label], reps=reps, seed=seed,
                                  threshold=threshold)  # fmt: skip
        why = _learned_nothing(g, cells, zero)
        entries[g.label]["learned_nothing"] = bool(why)
        if why:
            entries[g.label]["learned_nothing_reasons"] = why
    baseline_names = [n for n, e in entries.items() if e["kind"] == "baseline"]
    for name, entry in entries.items():
        if entry["kind"] == "learned":
            entry["probability_of_improvement"] = probability_of_improvement(
                normalized, name, baseline_names, reps=max(reps // 25, 200)
            )
    task = groups[0].config.replace(action=ActionConfig())  # the baselines' task, no law
    if constraints.active:
        for entry in entries.values():
            entry["feasible"] = feasible(entry, constraints.cost_limit)
    safe_meta = {"cost_limit": constraints.cost_limit, "constraints": constraints.to_dict()}
    return {
        "meta": {
            **(safe_meta if constraints.active else {}),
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
        "headroom": _headroom(entries, task, scenarios, achievable_candidates, n_episodes, seed),
        "_normalized": normalized,  # (runs, scenarios) arrays for the figures; not written
    }


def feasible(entry: dict, cost_limit: float) -> bool:
    """A safe board's verdict on a policy: the upper end of its episode cost's 95 % CI is
    <= ``cost_limit`` (per episode) in every scenario of the board."""
    return all(c["episode_cost"]["ci"][1] <= cost_limit for c in entry["scenarios"].values())


def _constrained(g: PolicyGroup, constraints) -> PolicyGroup:
    """``g`` acting under ``constraints`` (a safe board's: a policy trained without them is
    scored by the same costs; the reward and everything else unchanged)."""
    if g.config.task.constraints == constraints:
        return g
    return dataclasses.replace(
        g, config=g.config.replace(task=g.config.task.replace(constraints=constraints))
    )


def _run_scores(g: PolicyGroup, scenarios, zero: _ZeroResidual) -> dict[str, list[dict]]:
    """``{scenario: [the episodes' mean scores of each run of g]}`` (:func:`_episode_stats`):
    a baseline's one deterministic run through ``zero``, each run of a learned policy
    evaluated in its task x scenario (``zero``'s episodes)."""
    cells = {}
    if g.safety_filter is not None:  # a fresh filter per vector env of the board's episodes
        for s in scenarios:
            config = filtered_config(g, scenario_config(g.config, s), zero.n_episodes)
            cells[s] = [_episode_stats(evaluate(ZeroResidualPolicy(), config,
                                                n_episodes=zero.n_episodes, seed=zero.seed))]  # fmt: skip
        return cells
    if g.kind == "baseline":
        for s in scenarios:
            cells[s] = [zero(scenario_config(g.config, s))]
        return cells
    policies = [load_run(r) for r in g.runs]
    for s in scenarios:
        config = scenario_config(g.config, s)
        cells[s] = [_episode_stats(evaluate(p, config, n_episodes=zero.n_episodes, seed=zero.seed))
                    for p in policies]  # fmt: skip
    return cells


def _learned_nothing(g: PolicyGroup, cells: dict, zero: _ZeroResidual) -> list[str]:
    """Why the learned policy ``g`` learned nothing (empty: it learned, or is a baseline):
    every run kept its initial model (:func:`kept_initial_model`), or every run's scores
    ``cells`` (:func:`_run_scores`) equal its base controller's alone (a zero residual on
    its own task, ``zero``) in every scenario, to 1e-12 relative: what a zero-initialized
    residual that never moved scores."""
    if g.kind != "learned":
        return []
    why = []
    if g.runs and all(kept_initial_model(r, a) for r, a in zip(g.runs, g.args)):
        why.append("every run kept its initial model (its best evaluation was at step 0)")
    base = g.config.action.controller
    if base is not None:
        same = all(
            math.isclose(run[key], zero(scenario_config(g.config, s))[key], rel_tol=1e-12)
            for s, runs in cells.items() for run in runs
            for key in ("rms_position_error_mm", "reward")
        )  # fmt: skip
        if same:
            why.append(f"every run scores as {base} alone in every scenario")
    return why


def _scenario_cell(runs: list[dict], reps: int, seed: int) -> dict:
    """One policy's entry in one scenario from its runs' scores: the IQM and interval of the
    RMS error [mm] and of the return with the per-run values, the failures and their
    reasons summed over the runs."""
    rms = [r["rms_position_error_mm"] for r in runs]
    ret = [r["reward"] for r in runs]
    stats = interval_estimates({"rms": np.array(rms)[:, None], "ret": np.array(ret)[:, None]},
                               reps=reps, seed=seed)  # fmt: skip
    reasons: Counter = Counter()
    for r in runs:
        reasons.update(r["failure_reasons"])
    cell = {
        "rms_position_error_mm": {**stats["rms"], "per_run": rms},
        "reward": {**stats["ret"], "per_run": ret},
        "failures": sum(r["failures"] for r in runs),
        "episodes": sum(r["episodes"] for r in runs),
        "failure_reasons": dict(reasons),
    }
    if "episode_cost" in runs[0]:  # a safe board: the cost columns
        cost = [r["episode_cost"] for r in runs]
        est = interval_estimates({"cost": np.array(cost)[:, None]}, reps=reps, seed=seed)
        cell["episode_cost"] = {**est["cost"], "per_run": cost}
        cell["fraction_over_limit"] = float(np.mean([r["over_limit"] for r in runs]))
    return cell


def _entry(g: PolicyGroup, cells: dict, normalized: np.ndarray, *, reps: int, seed: int,
           threshold: float) -> dict:  # fmt: skip
    """leaderboard.json's record of ``g`` from its runs' scores ``cells`` and its normalized
    scores (runs, scenarios); a learned policy's also has its budget, time to threshold
    and learning curve (its probability of improvement is added once every entry is in)."""
    entry = {
        "kind": g.kind,
        "algo": g.algo,
        "env_kwargs": g.env_kwargs,
        "runs": [str(r) for r in g.runs],
        "seeds": [a.get("seed") for a in g.args],
        "scenarios": {s: _scenario_cell(runs, reps, seed) for s, runs in cells.items()},
        "normalized_score": {
            **interval_estimates({"n": normalized}, reps=reps, seed=seed)["n"],
            "per_run": normalized.tolist(),
        },
    }
    if g.kind == "learned":
        entry["budget"] = _budget(g)
        entry["time_to_threshold"] = _time_to_threshold(g, threshold, n_seed_default=seed)
        entry["learning_curve"] = _learning_curve(g, reps)
    return entry


def _headroom(entries: dict, task: EnvConfig, scenarios, candidates, n_episodes: int,
              seed: int) -> dict:  # fmt: skip
    """Per scenario, the perfect tracker's and the achievable reference's returns in the
    baselines' ``task`` (``n_episodes`` from ``seed``; the gains selected among
    ``candidates`` in its paper scenario), the best baseline and learned policy (highest
    return IQM) and the fractions of the gap to each ceiling the best learned one closes."""
    from agents.headroom import ACHIEVABLE_GAINS, achievable_run, select_achievable

    candidates = ACHIEVABLE_GAINS if candidates is None else candidates
    achievable_gains = select_achievable(scenario_config(task, "paper"), candidates)["gains"]
    headroom = {}
    for s in scenarios:
        perfect = perfect_tracker_return(scenario_config(task, s), n_episodes, seed)
        achievable = achievable_run(scenario_config(task, s), achievable_gains,
                                    n_episodes=n_episodes, seed=seed)  # fmt: skip
        headroom[s] = {"perfect_tracker_return": perfect, "achievable_return": achievable["return"],
                       "achievable_rms_position_error_mm": achievable["rms_position_error_mm"],
                       "achievable_failures": achievable["failures"],
                       "achievable_gains": achievable_gains}  # fmt: skip
        _best_of_each_kind(headroom[s], entries, s)
    return headroom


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
        # rows: (runs, evaluations)
        out[key] = curve_estimates(np.array(rows), reps=max(reps // 25, 200))
    return out


def relabel_board(board: dict, drop: bool = True) -> dict:
    """A written board (leaderboard.json's content) with ``learned_nothing`` set on every
    entry without evaluating anything again: from each learned entry's run folders
    (:func:`kept_initial_model`; paths as recorded, relative to the working directory) and
    from the baseline entry of its base controller in the same task (its ``env_kwargs``
    without ``residual_scale``), whose one run's scores it equals, to 1e-12 relative, in
    every scenario. ``drop``: the entries that learned nothing are left out, and the
    headroom's best learned policy and gaps are taken again among the others."""
    policies = {}
    for name, entry in board["policies"].items():
        entry = dict(entry)
        why = []
        if entry["kind"] == "learned":
            runs = [Path(r) for r in entry["runs"]]
            if runs and all(kept_initial_model(r, _read_json(r / RUN_FILES["args"])) for r in runs):
                why.append("every run kept its initial model (its best evaluation was at step 0)")
            kwargs = {k: v for k, v in entry["env_kwargs"].items() if k != "residual_scale"}
            base = [b for b in board["policies"].values()
                    if b["kind"] == "baseline" and b["env_kwargs"] == kwargs]  # fmt: skip
            if kwargs.get("controller") is not None and base and all(
                math.isclose(v, base[0]["scenarios"][s][key]["per_run"][0], rel_tol=1e-12)
                for s, cell in entry["scenarios"].items()
                for key in ("rms_position_error_mm", "reward") for v in cell[key]["per_run"]
            ):  # fmt: skip
                why.append(f"every run scores as {kwargs['controller']} alone in every scenario")
        entry["learned_nothing"] = bool(why)
        if why:
            entry["learned_nothing_reasons"] = why
        if not (drop and why):
            policies[name] = entry
    # the scenarios as SCENARIOS writes them (JSON turned their tuples into lists)
    scenarios = {s: SCENARIOS.get(s, v) for s, v in board["meta"]["scenarios"].items()}
    out = {**board, "meta": {**board["meta"], "scenarios": scenarios}, "policies": policies}
    if "headroom" in board:
        out["headroom"] = {
            s: _best_of_each_kind(dict(h), policies, s) for s, h in board["headroom"].items()
        }
    out["_normalized"] = {
        n: np.array(e["normalized_score"]["per_run"]) for n, e in policies.items()
    }
    return out


def _best_of_each_kind(h: dict, entries: dict, s: str) -> dict:
    """Headroom record ``h`` of scenario ``s`` (its ceilings) given, in place, the best
    baseline and the best learned policy among ``entries`` (highest return IQM; an entry
    that learned nothing never counts) and the fractions of the gap to each ceiling the
    best learned one closes; returns ``h``."""
    for key in ("baseline", "learned", "gap_closed_perfect", "gap_closed_achievable"):
        h.pop(key, None)
    for kind in ("baseline", "learned"):
        names = [n for n, e in entries.items()
                 if e["kind"] == kind and not e.get("learned_nothing")]  # fmt: skip
        if names:
            top = max(names, key=lambda n: entries[n]["scenarios"][s]["reward"]["iqm"])
            cell = entries[top]["scenarios"][s]
            h[kind] = {"policy": top, "reward_iqm": cell["reward"]["iqm"],
                       "rms_position_error_mm_iqm": cell["rms_position_error_mm"]["iqm"]}  # fmt: skip
    if "baseline" in h and "learned" in h:
        gained = h["learned"]["reward_iqm"] - h["baseline"]["reward_iqm"]
        for name, ceiling in (("perfect", h["perfect_tracker_return"]),
                              ("achievable", h["achievable_return"])):  # fmt: skip
            gap = ceiling - h["baseline"]["reward_iqm"]
            h[f"gap_closed_{name}"] = gained / gap if gap > 0 else math.nan
    return h
