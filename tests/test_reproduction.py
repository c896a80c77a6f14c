"""Measured outcomes of the paper's scenario on the real robot (exact closed-chain model, RK4
at 1 ms, paper path, 15 sin t Nm on each joint, 5 s), the closed-loop runner
(rrr3_gym.closed_loop), and the one-command reproduction (scripts/reproduce.py).

Every case of the reproduction is simulated once per module (``results``, ~10 s) and shared
by the assertions.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import load_script

from controllers import AFC, AFCAIL, PID, AFCAILConfig
from rrr3_gym import InvalidInputError, PhysicsError, RRR3Params
from rrr3_gym.closed_loop import joint_reference, run_closed_loop, summarize
from rrr3_gym.kinematics import inverse_kinematics, platform_jacobian
from rrr3_gym.trajectories import PAPER

GOAL = AFCAILConfig().goal  # 1 mm


reproduce = load_script("scripts/reproduce.py")


@pytest.fixture(scope="module")
def results() -> dict:
    return reproduce.simulate()


def rms_joint(result, t_from=0.0, t_to=None) -> float:
    return float(summarize(result, t_from, t_to)["rms_joint_error"])


# --- the measured outcomes (paper scenario, 5 s, 15 sin t) -----------------------


def test_disturbance_shows_under_pid(results):
    """RMS joint error with the disturbance at least twice the undisturbed one."""
    assert rms_joint(results["pid_paper"]) >= 2.0 * rms_joint(results["pid_none"])


def test_afc_rejects_the_disturbance(results):
    assert rms_joint(results["afc_paper"]) < 0.5 * rms_joint(results["pid_paper"])


def test_afcail_learns_stops_and_converges(results):
    il = results["afcail_paper"]
    moved = np.abs(il["IN"][-1] - il["IN"][0])
    assert np.max(moved) > 0.1  # IN moves (kg m^2)
    phases = reproduce.learning_phases(il)
    assert phases["first_stop"] is not None and not phases["learning_at_end"]
    last = summarize(il, *reproduce.LAST_SECOND)
    assert last["rms_position_error"] <= GOAL
    assert (
        last["rms_joint_error"]
        < summarize(results["afc_paper"], *reproduce.LAST_SECOND)["rms_joint_error"]
    )


@pytest.mark.xfail(
    strict=True,
    reason="does not hold in our model: AFC cancels the new disturbance at its fixed point, "
    "the error stays below the 1 mm goal (peak 0.89 mm after 5 s) and learning never restarts",
)
def test_new_disturbance_retriggers_learning(results):
    """The paper's retriggering claim, with the disturbance changed at 5 s (15 sin t ->
    30 sin t + 5 Nm): learning restarts after the change and stops again."""
    phases = reproduce.learning_phases(results["afcail_retrigger"])
    restarts = [t for t in phases["restarts"] if t >= 5.0]
    assert restarts and any(t > restarts[0] for t in phases["stops"])


def test_new_disturbance_leaves_the_error_within_the_goal(results):
    """What happens instead (the measured counterpart of the xfail above): the learned IN is
    kept, and the error after the change stays within the goal."""
    r = results["afcail_retrigger"]
    phases = reproduce.learning_phases(r)
    assert phases["first_stop"] < 5.0 and phases["restarts"] == []
    after = r["t"] >= 5.0
    assert np.max(r["position_error"][after]) < GOAL
    np.testing.assert_array_equal(
        r["IN"][after], np.broadcast_to(r["IN"][-1], r["IN"][after].shape)
    )


def test_new_input_retriggers_learning_which_stops_again(results):
    """The retriggering mechanism on the real robot: a 20% larger path after 5 s pushes the
    error out of the goal; learning restarts, lowers IN and stops again."""
    r = results["afcail_input_change"]
    phases = reproduce.learning_phases(r)
    restarts = [t for t in phases["restarts"] if t >= 5.0]
    assert restarts and restarts[0] < 5.5
    assert any(t > restarts[0] for t in phases["stops"]) and not phases["learning_at_end"]
    at_change = np.searchsorted(r["t"], 5.0)
    assert np.all(r["IN"][-1] <= r["IN"][at_change]) and np.any(r["IN"][-1] < r["IN"][at_change])
    assert summarize(r, 9.0)["rms_position_error"] <= GOAL


def test_literal_eq13_is_unstable(results):
    failure = results["afcail_literal"]["failure"]
    assert failure is not None and failure["t"] < 1.0


def test_continuous_eq13_barely_moves_in(results):
    r = results["afcail_continuous"]
    assert np.max(np.abs(r["IN"] - r["IN"][0])) < 0.01


def test_pid_matches_the_independent_prototype(results):
    """An independent prototype's measurements: PID alone gives about 15 mm RMS with or without the disturbance; constant IN
    = [1, 0.2, 0.3] about 5 mm."""
    for case in ("pid_none", "pid_paper"):
        assert 0.012 < summarize(results[case])["rms_position_error"] < 0.018
    assert 0.004 < summarize(results["afc_initial_paper"])["rms_position_error"] < 0.006


def test_random_initial_inertia_batch_converges(results):
    r = results["afcail_random"]
    assert r["IN"].shape[1:] == (4, 3)
    assert np.all(summarize(r, *reproduce.LAST_SECOND)["rms_position_error"] <= GOAL)


# --- the claims table and the files -----------------------------------------------------------


def test_claims_have_numbers_and_a_verdict(results):
    claims = reproduce.evaluate_claims(results)
    assert all(c["verdict"] in ("holds", "does not hold") for c in claims)
    verdicts = {c["id"]: c["verdict"] for c in claims}
    expected = {"C2b": "holds", "C3": "holds", "C5": "holds", "C6": "holds", "C7a": "holds"}
    expected |= {"C10a": "does not hold", "C10b": "holds", "C12": "does not hold"}
    assert {k: verdicts[k] for k in expected} == expected


def test_main_writes_the_figures_and_the_claims(results, tmp_path):
    out = reproduce.main(reproduce.Args(out=tmp_path, robustness=False), results=results)
    names = {p.name for p in out["figures"]}
    for fig in range(10, 19):
        assert any(n.startswith(f"fig{fig}_") for n in names), fig
    assert all((tmp_path / n).stat().st_size > 10_000 for n in names)
    payload = json.loads((tmp_path / "claims.json").read_text())
    assert len(payload["claims"]) == len(out["claims"]) and payload["metrics"]
    text = (tmp_path / "claims.md").read_text()
    assert "| C10a |" in text and "does not hold" in text and "![fig18_torques]" in text


CLAIMS_SHA256 = "1b024c077c1dea26423bd296cfe4fc6fa5d04e03224327de9e2a0b1c13310e20"
"""claims.json of ``scripts/reproduce.py`` (recorded before the controllers became compiled laws): bitwise."""


def test_claims_json_is_bitwise_unchanged(results, tmp_path):
    # the paper's cases (a law registered later adds its own rows beside them)
    paper = {name: r for name, r in results.items() if name in reproduce.CASES}
    reproduce.main(reproduce.Args(out=tmp_path, figures=False, robustness=False), results=paper)
    digest = hashlib.sha256((tmp_path / "claims.json").read_bytes()).hexdigest()
    assert digest == CLAIMS_SHA256


def test_parse_args_reads_the_out_folder_and_the_figures_switch():
    args = reproduce.parse_args(["--out", "x", "--no-figures"])
    assert args == reproduce.Args(out=Path("x"), figures=False)
    assert reproduce.parse_args([]) == reproduce.Args()


# --- the closed-loop runner -------------------------------------------------------------------


def test_joint_reference_is_the_inverse_jacobian_and_its_derivative():
    p = RRR3Params()
    t = np.linspace(0.0, 5.0, 201)
    pose, theta, theta_dot, theta_ddot = joint_reference(p, PAPER, t)
    np.testing.assert_allclose(
        np.angle(np.exp(1j * (theta - inverse_kinematics(p, pose)))), 0.0, atol=1e-12
    )
    xdot = np.einsum("nij,nj->ni", platform_jacobian(p, theta, pose), theta_dot)
    np.testing.assert_allclose(xdot, PAPER.velocity(t), atol=1e-12)
    h = 1e-5
    _, _, rate_plus, _ = joint_reference(p, PAPER, t + h)
    _, _, rate_minus, _ = joint_reference(p, PAPER, t - h)
    np.testing.assert_allclose((rate_plus - rate_minus) / (2 * h), theta_ddot, atol=1e-6)
    assert np.max(np.abs(np.diff(theta, axis=0))) < 0.1  # unwrapped: no 2 pi jumps


def test_batched_run_equals_one_run_per_robot():
    inertia = np.array([[1.0, 0.2, 0.3], [0.4, 0.4, 0.4]])
    batch = run_closed_loop(None, AFCAIL(num_robots=2, initial_inertia=inertia), duration=0.5)
    for i in range(2):
        single = run_closed_loop(None, AFCAIL(initial_inertia=inertia[i]), duration=0.5)
        for key in ("theta", "tau", "IN", "position_error", "learning"):
            np.testing.assert_allclose(batch[key][:, i], single[key], rtol=1e-10, atol=1e-12)


def test_runner_records_time_state_and_controller_signals():
    r = run_closed_loop(None, AFC(), duration=0.1)
    assert r["t"].shape == (101,) and math.isclose(r["t"][-1], 0.1)
    assert r["theta"].shape == r["tau"].shape == r["IN"].shape == (101, 3)
    assert r["failure"] is None
    # the first measured acceleration is the one under zero torque and d(0) = 0: at rest
    np.testing.assert_allclose(r["theta_ddot"][0], 0.0, atol=1e-12)


def test_start_on_the_reference_velocity_removes_the_start_up_transient():
    """At rest the reference already moves at 0.63 m/s: AFC's start-up torque peak (230 Nm
    with IN = 0.16) comes from that, and disappears when the robot starts on the reference."""
    rest = run_closed_loop(None, AFC(), duration=0.2)
    moving = run_closed_loop(None, AFC(), duration=0.2, start="reference")
    peak_rest = np.max(summarize(rest)["peak_torque_per_joint"])
    assert np.max(summarize(moving)["peak_torque_per_joint"]) < 0.3 * peak_rest
    np.testing.assert_allclose(moving["theta_dot"][0], moving["theta_dot_d"][0])


def test_runner_raises_or_truncates_on_physics_failure():
    with pytest.raises(PhysicsError):
        run_closed_loop(None, AFCAIL(config=AFCAILConfig.literal()), duration=1.0)
    r = run_closed_loop(
        None, AFCAIL(config=AFCAILConfig.literal()), duration=1.0, on_failure="truncate"
    )
    assert r["failure"]["reason"] in ("assembly", "divergence", "singular", "unreachable")
    assert len(r["t"]) == len(r["theta"]) < 1001


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"start": "moving"}, "start must be 'rest' or 'reference'"),
        ({"duration": -1.0}, "duration must be a positive number"),
        ({"on_failure": "ignore"}, "on_failure must be 'raise' or 'truncate'"),
    ],
)
def test_runner_rejects_bad_options(kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        run_closed_loop(None, PID(), **kwargs)
