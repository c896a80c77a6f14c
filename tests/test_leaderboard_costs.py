"""The leaderboard's cost columns on a safe board (``rrr3_gym.SAFE_TASKS``): the episode
cost of :func:`agents.evaluation.evaluate` against a rollout's own ``info["cost"]``, the
per-scenario ``episode_cost`` {iqm, ci, per_run} and ``fraction_over_limit``, ``feasible``
(the upper CI <= ``meta.cost_limit``), and the constrained comparison's ranking."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import rrr3_gym
from agents.evaluation import ZeroResidualPolicy, evaluate, task_config
from agents.leaderboard import _scenario_cell, build_leaderboard, feasible, leaderboard_markdown

SAFE_IDEAL, SAFE_REALISTIC = rrr3_gym.SAFE_TASKS


def _manual_costs(env_id: str, n: int, seed: int) -> list[float]:
    out = []
    for i in range(n):
        env = gym.make(env_id)
        env.reset(seed=seed + i)
        total, done = 0.0, False
        while not done:
            _, _, terminated, truncated, info = env.step(np.zeros(3))
            total += info["cost"]
            done = terminated or truncated
        out.append(total)
    return out


def test_evaluate_sums_each_episodes_cost():
    result = evaluate(ZeroResidualPolicy(), task_config(SAFE_REALISTIC, "afcail"), n_episodes=2,
                      seed=1000)  # fmt: skip
    got = [e.cost for e in result.episodes]
    assert got == _manual_costs(SAFE_REALISTIC, 2, 1000)
    assert got[0] > 0  # the start-up transient alone costs (torque above 80 Nm, speed)
    plain = evaluate(ZeroResidualPolicy(), task_config("RRR3TrackAFCAIL-v0", "afcail"),
                     n_episodes=1, seed=0)  # fmt: skip
    assert math.isnan(plain.episodes[0].cost)


def _runs(costs, limit=25.0):
    return [{"rms_position_error_mm": 1.0 + 0.1 * k, "reward": 400.0 + k, "failures": 0,
             "failure_reasons": {}, "episodes": 10, "episode_cost": c,
             "over_limit": float(c > limit)} for k, c in enumerate(costs)]  # fmt: skip


def test_scenario_cell_cost_columns():
    costs = [3.0, 5.0, 40.0, 7.0, 9.0, 11.0, 2.0, 4.0, 6.0, 8.0]
    cell = _scenario_cell(_runs(costs), reps=500, seed=0)
    c = cell["episode_cost"]
    assert c["per_run"] == costs
    assert c["iqm"] == pytest.approx(np.mean(sorted(costs)[2:8]))  # IQM of 10: the middle 6
    assert c["ci"][0] <= c["iqm"] <= c["ci"][1]
    assert cell["fraction_over_limit"] == pytest.approx(0.1)
    no_cost = [{k: v for k, v in r.items() if k not in ("episode_cost", "over_limit")}
               for r in _runs(costs)]  # fmt: skip
    assert "episode_cost" not in _scenario_cell(no_cost, reps=100, seed=0)


def test_feasible_is_the_upper_ci_in_every_scenario():
    def entry(*his):
        return {"scenarios": {f"s{k}": {"episode_cost": {"iqm": hi - 1, "ci": [0.0, hi]}}
                              for k, hi in enumerate(his)}}  # fmt: skip

    assert feasible(entry(25.0, 10.0), 25.0)  # at the limit is within it
    assert not feasible(entry(10.0, 25.5), 25.0)
    assert not feasible(entry(30.0), 25.0)


def test_constrained_comparison_ranks_feasible_by_return():
    def policy(cost_hi, ret, ok):
        cell = {"rms_position_error_mm": {"iqm": 1.0, "ci": [1.0, 1.0]},
                "reward": {"iqm": ret, "ci": [ret, ret]}, "failures": 0, "episodes": 10,
                "failure_reasons": {}, "episode_cost": {"iqm": cost_hi, "ci": [0.0, cost_hi]},
                "fraction_over_limit": 0.0}  # fmt: skip
        return {"kind": "baseline", "runs": [], "scenarios": {"paper": cell}, "feasible": ok,
                "normalized_score": {"iqm": 1.0, "ci": [1.0, 1.0]}}  # fmt: skip

    meta = {"bootstrap_reps": 10, "n_episodes": 10, "seed": 0, "cost_limit": 25.0,
            "scenarios": {"paper": {}}, "normalized_score": "x", "threshold": 0.5,
            "reference": "afcail"}  # fmt: skip
    board = {"meta": meta, "policies": {"a": policy(30.0, 450.0, False),
                                        "b": policy(20.0, 410.0, True),
                                        "c": policy(5.0, 420.0, True)}}  # fmt: skip
    md = leaderboard_markdown(board)
    table = md.split("## Constrained comparison")[1].split("\n## ")[0]
    rows = [r for r in table.splitlines() if r.startswith("| ") and "rank" not in r]
    assert [r.split("|")[2].strip() for r in rows] == ["c", "b", "a"]
    assert rows[0].startswith("| 1 |") and rows[2].startswith("| - |")
    del meta["cost_limit"]
    assert "Constrained comparison" not in leaderboard_markdown(board)


@pytest.mark.slow
def test_safe_board_has_the_cost_fields():
    board = build_leaderboard((), ("paper",), baselines=("afcail", "afc"),
                              baseline_task=SAFE_REALISTIC, n_episodes=2, reps=100,
                              safety_filtered=("afc",))  # fmt: skip
    assert board["meta"]["cost_limit"] == rrr3_gym.SAFE_CONSTRAINTS_KWARGS["cost_limit"]
    assert list(board["policies"]) == ["afcail", "afc", "afc_safety_filter"]
    filtered = board["policies"]["afc_safety_filter"]
    assert filtered["kind"] == "baseline" and "safety_filter" in filtered["env_kwargs"]
    assert "| afc_safety_filter | 1 |" in leaderboard_markdown(board)
    for name, entry in board["policies"].items():
        c = entry["scenarios"]["paper"]["episode_cost"]
        assert set(c) == {"iqm", "ci", "per_run"}
        assert c["per_run"] == [np.mean(_manual_costs(SAFE_REALISTIC, 2, 1000))] or name != "afcail"
        assert entry["feasible"] == (c["ci"][1] <= board["meta"]["cost_limit"])


# --- the safety-filtered baselines ----------------------------------------------------------
def _filtered_rollout_costs(law_cls, n: int, seed: int) -> tuple[list[float], list[float]]:
    """Each episode's cost and torque cost of ``law_cls`` behind the filter at the safe
    limits, rolled out by hand (gym.make of one robot, the filter built here)."""
    from rrr3_gym.safety import SafetyFilter

    safe = rrr3_gym.SAFE_CONSTRAINTS_KWARGS
    _, options = rrr3_gym.task_of(SAFE_REALISTIC)
    costs, torque = [], []
    for i in range(n):
        filt = SafetyFilter(law_cls(), torque_limit=safe["torque_limit"],
                            speed_limit=safe["joint_speed_limit"])  # fmt: skip
        env = gym.make("RRR3Track-v0", controller=filt, **options)
        env.reset(seed=seed + i)
        total, tq, done = 0.0, 0.0, False
        while not done:
            _, _, terminated, truncated, info = env.step(np.zeros(3))
            total += info["cost"]
            tq += info["cost_torque"]
            done = terminated or truncated
        costs.append(total)
        torque.append(tq)
    return costs, torque


@pytest.mark.slow  # 7-35 s (machine load): six episodes of a Python controller
def test_safety_filtered_baseline_row():
    import dataclasses

    from agents._leaderboard_runs import safety_filtered_group
    from agents.leaderboard import _run_scores, _ZeroResidual
    from controllers import AFC

    zero = _ZeroResidual(n_episodes=2, seed=1000)
    g = safety_filtered_group("afc", SAFE_REALISTIC)
    safe = rrr3_gym.SAFE_CONSTRAINTS_KWARGS
    assert g.label == "afc_safety_filter" and g.kind == "baseline"
    assert g.env_kwargs["safety_filter"] == {"torque_limit": safe["torque_limit"],
                                             "speed_limit": safe["joint_speed_limit"]}  # fmt: skip
    row = _run_scores(g, ("paper",), zero)["paper"][0]
    costs, torque = _filtered_rollout_costs(AFC, 2, 1000)
    assert row["episode_cost"] == pytest.approx(np.mean(costs), abs=1e-12)
    assert sum(torque) == 0.0  # the projection keeps every step under the torque limit
    # a filter that never acts scores as the compiled law's baseline row, exactly
    wide = dataclasses.replace(g, safety_filter={"torque_limit": 1e6, "speed_limit": 1e6})
    plain = zero(task_config(SAFE_REALISTIC, "afc"))
    opened = _run_scores(wide, ("paper",), zero)["paper"][0]
    for key in ("reward", "rms_position_error_mm", "episode_cost"):
        assert opened[key] == plain[key]
    assert row["episode_cost"] != plain["episode_cost"]  # the filter acts at the safe limits


def test_safety_filtered_group_names_its_errors():
    from agents._leaderboard_runs import filtered_config, safety_filtered_group
    from rrr3_gym.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match="safety_filtered needs a task with a torque_limit"):
        safety_filtered_group("afc", "RRR3TrackAFCRealistic-v0")
    with pytest.raises(InvalidInputError, match="safety_filtered must name registered laws"):
        safety_filtered_group("nope", SAFE_REALISTIC)
    g = safety_filtered_group("afcail", SAFE_REALISTIC)
    built = filtered_config(g, g.config, num_robots=3).action.controller
    assert type(built).__name__ == "SafetyFilter" and built.num_robots == 3
    assert (built.torque_limit, built.speed_limit) == (g.safety_filter["torque_limit"],
                                                       g.safety_filter["speed_limit"])  # fmt: skip
    inertia = g.config.replace(action=g.config.action.replace(initial_inertia="random"))
    with pytest.raises(InvalidInputError, match="initial_inertia and keep_learned_inertia"):
        filtered_config(g, inertia, num_robots=3)
