"""The safe tasks' limits (``rrr3_gym.SAFE_CONSTRAINTS_KWARGS``) bind as docs/safety.md says:
on the realistic safe task AFC alone (the best classical return) and the shipped
unconstrained residual break the budget, AFC behind the safety filter keeps it; and the
docs' tables are the rendering of the measured ``docs/data/safety_costs.json``
(``scripts/safety_costs.py``), whose limits are the registered ones."""

from __future__ import annotations

import json

import pytest
from conftest import ROOT, load_script

import rrr3_gym

DATA = ROOT / "docs" / "data" / "safety_costs.json"


@pytest.fixture(scope="module")
def measured() -> dict:
    return json.loads(DATA.read_text())


def test_docs_tables_are_the_measured_data(measured):
    sc = load_script("scripts/safety_costs.py")
    assert measured["chosen"]["limits"] == rrr3_gym.SAFE_CONSTRAINTS_KWARGS
    table = sc.tables(measured["chosen"])
    assert table.count("| afc + safety filter |") == len(rrr3_gym.SAFE_TASKS)
    assert table in (ROOT / "docs" / "safety.md").read_text()


@pytest.mark.slow  # ~15 s: three policies x 10 episodes in the native vector env
def test_realistic_limits_bind(measured):
    from agents.policy import load_policy, pretrained

    sc = load_script("scripts/safety_costs.py")
    limit = rrr3_gym.SAFE_CONSTRAINTS_KWARGS["cost_limit"]
    rows = measured["chosen"][rrr3_gym.SAFE_TASKS[1]]
    plain = "RRR3TrackAFCAILRealistic-v0"
    got = {
        "afc (zero residual)": sc.scored("RRR3TrackAFCRealistic-v0", 10, 1000),
        "afc + safety filter": sc.scored(plain, 10, 1000, None, sc.safety_filter(10, "afc")),
        "ppo residual": sc.scored(plain, 10, 1000, load_policy(pretrained("ppo", plain))),
    }
    for name, r in got.items():  # the documented measurement, reproduced
        assert r["episode_cost"]["mean"] == pytest.approx(rows[name]["episode_cost"]["mean"],
                                                          abs=0.5), name  # fmt: skip
        assert r["return_mean"] == pytest.approx(rows[name]["return_mean"], rel=1e-6), name
    # the constraints bind: the best classical return and the unconstrained learned
    # residual break the budget, a well-behaved (filtered) controller keeps it
    assert got["afc (zero residual)"]["episode_cost"]["mean"] > limit
    assert got["ppo residual"]["episode_cost"]["mean"] > limit
    assert got["afc + safety filter"]["episode_cost"]["mean"] <= limit
    assert got["afc + safety filter"]["term_cost_mean"]["torque"] == 0.0
