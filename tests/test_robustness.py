"""The robustness study (studies.robustness): its cells are
what they say, failures are reported as failures, the env with a zero residual gives the
numbers of run_closed_loop, the ordering statement follows the numbers, and
scripts/reproduce.py writes the section. Short runs (<= 1 s of simulated time) except two
5 s runs checked against the shipped policy's recorded comparison."""

from __future__ import annotations

import hashlib
import json
import math
import sys

import numpy as np
import pytest
from conftest import load_script

from controllers import AFCAIL, PID
from rrr3_gym.closed_loop import run_closed_loop
from rrr3_gym.realism import Payload, Sensors
from studies import robustness as RB

FACTOR = {f.name: f for f in RB.FACTORS}
COMPARISON = "agents/pretrained/ppo/RRR3TrackAFCAIL-v0/comparison.json"


def rms_mm(x) -> float:
    return 1e3 * math.sqrt(float(np.mean(np.square(x))))


def test_torque_limit_cell_clips_the_applied_torque():
    # AFCAIL's start-up asks for ~164 Nm within 10 ms (startup_gate's docstring)
    free = run_closed_loop(None, AFCAIL(), duration=0.05)
    assert np.max(np.abs(free["applied_torque"])) > 100.0
    (cell,) = RB.run_law("afcail", FACTOR["torque_limit"].options(30.0), duration=0.05)
    assert 29.0 < cell["peak_torque_nm"] <= 30.0
    assert cell["failure"] is None


def test_latency_cells_differ_from_the_ideal_cell():
    (ideal,) = RB.run_law("afc", {}, duration=0.3)
    for name in ("sensing_latency", "actuation_latency"):
        (late,) = RB.run_law("afc", FACTOR[name].options(2), duration=0.3)
        assert abs(late["rms_position_mm"] - ideal["rms_position_mm"]) > 1e-3, name


def test_sensing_latency_cell_is_run_closed_loop_with_that_latency():
    (cell,) = RB.run_law("pid", FACTOR["sensing_latency"].options(5), duration=0.3)
    r = run_closed_loop(None, PID(), "paper", "paper", 0.3, sensors=Sensors(latency=5e-3))
    assert cell["rms_position_mm"] == pytest.approx(rms_mm(r["position_error"][1:]), rel=1e-12)


def test_payload_cell_equals_run_closed_loop_with_that_payload():
    (cell,) = RB.run_law("pid", FACTOR["payload"].options(3.0), duration=0.5)
    r = run_closed_loop(None, PID(), "paper", "paper", 0.5, payload=Payload(mass=3.0))
    ideal = run_closed_loop(None, PID(), "paper", "paper", 0.5)
    assert cell["rms_position_mm"] == pytest.approx(rms_mm(r["position_error"][1:]), rel=1e-12)
    assert cell["peak_torque_nm"] == pytest.approx(np.max(np.abs(r["applied_torque"][:-1])))
    assert abs(cell["rms_position_mm"] - rms_mm(ideal["position_error"][1:])) > 1e-2


def test_friction_levels_are_the_realistic_preset_and_twice_it():
    nominal = FACTOR["friction"].options(1.0)["friction"]
    double = FACTOR["friction"].options(2.0)["friction"]
    assert nominal.coulomb == (0.5, 0.5, 0.5) and nominal.viscous == (0.05, 0.05, 0.05)
    assert double.coulomb == (1.0, 1.0, 1.0) and double.passive_coulomb == 0.02
    assert double.velocity_scale == nominal.velocity_scale


def test_a_diverging_law_is_a_failure_with_its_reason_and_time():
    # ADRC with 5 ms of sensing latency leaves the assembly mode at ~0.8 s (full study)
    (cell,) = RB.run_law("adrc", FACTOR["sensing_latency"].options(5), duration=1.0)
    assert cell["failure"] is not None and cell["failure"]["reason"] == "assembly"
    assert 0.5 < cell["failure"]["t"] < 1.0
    agg = RB.aggregate([cell, {**cell, "failure": None}])
    assert agg["failures"] == [{"episode": 0, **cell["failure"]}]
    assert agg["rms_position_mm"] == cell["rms_position_mm"]  # over the completed episode
    assert RB.aggregate([cell])["rms_position_mm"] is None  # no NaN: None and the failure


def test_ideal_cells_match_the_shipped_comparison():
    """5 s on the ideal robot: the study's metric (0 < t <= 5 s) is the one
    agents.evaluation recorded in the shipped policy's comparison.json."""
    recorded = json.loads(open(COMPARISON).read())
    (afcail,) = RB.run_law("afcail", {})
    assert afcail["rms_position_mm"] == pytest.approx(
        recorded["afcail"]["rms_position_error_mm_mean"], rel=1e-9
    )
    policy, note = RB.load_shipped_policy()
    if policy is None:
        pytest.skip(note)
    (cell,) = RB.run_policy(policy, {})
    # the comparison ran 10 robots in one batch: torch's float32 MLP rounds a batch of 10
    # and a batch of 1 differently (measured: 2.6e-9 relative on the RMS)
    assert cell["rms_position_mm"] == pytest.approx(
        recorded["ppo_residual"]["rms_position_error_mm_mean"], rel=1e-7
    )


def test_env_with_zero_residual_equals_run_closed_loop():
    pytest.importorskip("agents.evaluation")
    from agents.evaluation import ZeroResidualPolicy

    class ZeroOnAFCAIL(ZeroResidualPolicy):
        env_kwargs = {"controller": "afcail"}

    options = FACTOR["preset"].options("realistic+rand")  # noise, latencies, limit, draws
    env = RB.run_policy(ZeroOnAFCAIL(), options, n_episodes=2, duration=0.3)
    law = RB.run_law("afcail", options, n_episodes=2, duration=0.3)
    assert env == law
    assert env[0]["rms_position_mm"] != env[1]["rms_position_mm"]  # the seeds differ


def test_without_agents_the_policy_is_left_out_with_a_message(monkeypatch):
    monkeypatch.setitem(sys.modules, "agents.policy", None)  # import raises ImportError
    policy, note = RB.load_shipped_policy()
    assert policy is None and "agents" in note and "pip install" in note
    study = RB.run_study(["pid", "afc", "afcail"], (FACTOR["payload"],), duration=0.05)
    assert study["controllers"] == ["pid", "afc", "afcail"] and study["policy_note"] == note
    assert RB.ordering_statement(study)[-1] == note + "."


# --- the ordering ------------------------------------------------------------------------------


def fake_study(values: dict, failed=()) -> dict:
    """A study of one non-ideal cell with these RMS errors [mm]."""

    def cell(name):
        fail = [{"episode": 0, "reason": "assembly", "t": 1.0}] if name in failed else []
        return {"rms_position_mm": None if fail else values[name],
                "last_second_rms_position_mm": None if fail else values[name],
                "failures": fail, "n_episodes": 1}  # fmt: skip

    cells = [{"label": "50", "ideal": False, "results": {n: cell(n) for n in values}}]
    return {"controllers": list(values), "policy_note": None,
            "factors": [{"name": "torque_limit", "title": "t", "cells": cells}]}  # fmt: skip


def test_the_ordering_statement_follows_the_numbers():
    good = fake_study({"pid": 10.0, "afc": 2.0, "afcail": 1.0})
    (row,) = RB.ordering(good)
    assert row["holds"] and row["order"] == ["afcail", "afc", "pid"]
    assert "holds in 1 of 1 cells (torque_limit 50)" in RB.ordering_statement(good)[0]
    flipped = fake_study({"pid": 10.0, "afc": 1.0, "afcail": 2.0})
    assert not RB.ordering(flipped)[0]["holds"]
    text = RB.ordering_statement(flipped)[0]
    assert "holds in 0 of 1" in text and "AFC beats AFCAIL (torque_limit 50)" in text
    failed = fake_study({"pid": 10.0, "afc": 2.0, "afcail": 1.0}, failed=("afcail",))
    assert "AFCAIL fails (torque_limit 50)" in RB.ordering_statement(failed)[0]
    pid_best = fake_study({"pid": 0.5, "afc": 2.0, "afcail": 1.0})
    assert "PID is best" in RB.ordering_statement(pid_best)[0]


def test_the_policy_sentence_follows_the_numbers():
    study = fake_study({"pid": 10.0, "afc": 2.0, "afcail": 1.0, RB.POLICY: 0.5})
    assert "beats its base AFCAIL in 1 of 1 cells." in RB.ordering_statement(study)[-1]
    study = fake_study({"pid": 10.0, "afc": 2.0, "afcail": 1.0, RB.POLICY: 1.5})
    assert (
        "in 0 of 1 cells; not at torque_limit 50 (1.50 mm vs 1.00 mm)"
        in (RB.ordering_statement(study)[-1])
    )


# --- the script --------------------------------------------------------------------------------


def test_reproduce_writes_the_section_and_robustness_json_and_keeps_claims_json(tmp_path):
    reproduce = load_script("scripts/reproduce.py")
    study = RB.run_study(["pid", "afc", "afcail"], (FACTOR["torque_limit"],), policy=None,
                         duration=0.05)  # fmt: skip
    # the ideal level is simulated once and shared
    assert [c["ideal"] for c in study["factors"][0]["cells"]] == [True, False, False, False]
    plain, with_study = tmp_path / "plain", tmp_path / "study"
    plain.mkdir(), with_study.mkdir()
    reproduce.write_report([], [], [], plain)
    reproduce.write_report([], [], [], with_study, study)
    digest = [
        hashlib.sha256((d / "claims.json").read_bytes()).digest() for d in (plain, with_study)
    ]
    assert digest[0] == digest[1]
    assert not (plain / "robustness.json").exists()
    saved = json.loads((with_study / "robustness.json").read_text())
    assert saved["factors"][0]["cells"][3]["results"]["pid"]["peak_torque_nm"] <= 30.0
    text = (with_study / "claims.md").read_text()
    assert "## Robustness" in text and "| torque limit [Nm] | 30 |" in text
    assert RB.ordering_statement(study)[0] in text
    png = reproduce.write_robustness_figure(study, tmp_path)
    assert png.stat().st_size > 10_000
    assert reproduce.parse_args(["--no-robustness"]).robustness is False
