"""agents.headroom: the perfect tracker's return from the dynamics against the env driven
by its torque, and the table of every baseline and learned policy."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT, load_script

from agents.evaluation import BASELINES
from agents.headroom import (
    baseline_names,
    feed_forward_run,
    headroom,
    headroom_markdown,
    perfect_tracker,
    task_kwargs,
)
from agents.scripted import controllers
from rrr3_gym import RRR3Params
from rrr3_gym.closed_loop import joint_reference
from rrr3_gym.dynamics import forward_dynamics
from rrr3_gym.envs.configs import EnvConfig
from rrr3_gym.envs.core import TrackingReward
from rrr3_gym.errors import InvalidInputError

PRETRAINED = ROOT / "agents" / "pretrained" / "ppo" / "RRR3TrackAFCAIL-v0"


@pytest.fixture(scope="module")
def perfect():
    return perfect_tracker("RRR3TrackAFCAIL-v0", seed=0)


def test_perfect_tracker_torque_is_the_inverse_dynamics_less_the_disturbance(perfect):
    """Forward dynamics under tau + d at the mid-step reference gives the reference's
    acceleration; d is the paper's 15 sin t on each joint."""
    p = RRR3Params()
    t, tau = perfect["t"], perfect["tau"]
    assert tau.shape == (5000, 3) and t[1] - t[0] == pytest.approx(1e-3)
    k = np.arange(0, 5000, 97)
    mid = t[k] + 0.5e-3
    pose_d, theta_d, theta_dot_d, theta_ddot_d = joint_reference(p, "paper", mid)
    d = 15.0 * np.sin(t[k])[:, None] * np.ones(3)
    acc = forward_dynamics(p, theta_d, theta_dot_d, tau[k] + d, pose_d)
    np.testing.assert_allclose(acc, theta_ddot_d, rtol=1e-9, atol=1e-9)


def test_perfect_tracker_return_two_ways(perfect):
    """From the torques alone, and from the env driven by them from the reference: the
    effort terms agree to round-off; the tracking terms fall short of their maximum by no
    more than the env's (micrometre) errors allow."""
    rw = TrackingReward()
    effort = np.mean(np.square(perfect["tau"] / rw.torque_scale), axis=1)
    by_hand = 500 * (rw.position_weight + rw.orientation_weight) - rw.effort_weight * np.sum(
        effort.reshape(500, 10).mean(axis=1)
    )
    assert perfect["return"] == pytest.approx(by_hand, rel=1e-12)
    assert perfect["rms_position_error_mm"] == 0.0
    run = feed_forward_run("RRR3TrackAFCAIL-v0", perfect["tau"], seed=0)
    assert run["termination_reason"] is None
    assert run["max_position_error_m"] < 1e-5  # 2.3 um here; the t_k-sampled torque: 0.67 mm
    assert run["max_orientation_error_rad"] < 2e-5
    assert run["effort_return"] == pytest.approx(by_hand - 500.0, rel=1e-12)
    shortfall = perfect["return"] - run["return"]
    assert 0.0 <= shortfall <= run["tracking_shortfall"] < 0.2
    assert perfect["peak_torque_nm"] == pytest.approx(np.max(np.abs(perfect["tau"])))


def test_feed_forward_rejects_a_wrong_torque_shape():
    with pytest.raises(InvalidInputError, match=r"tau must be finite with shape \(5000, 3\)"):
        feed_forward_run("RRR3Track-v0", np.zeros((10, 3)))


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: task_kwargs("NoSuch-v0"), "env_id must be a registered task id"),
        (lambda: perfect_tracker("RRR3Track-v0", n_episodes=0), "n_episodes must be"),
        (lambda: perfect_tracker("RRR3Track-v0", max_episode_steps=-1), "max_episode_steps"),
        (lambda: headroom(()), "at least one registered task id"),
    ],
)
def test_bad_input(call, match):
    with pytest.raises(InvalidInputError, match=match):
        call()


def test_task_kwargs():
    assert task_kwargs("RRR3Track-v0") == (None, {})
    assert task_kwargs("RRR3TrackAFCAIL-v0") == ("afcail", {})


@pytest.mark.slow  # the fast tier's budget: CI runs it in the full tier
def test_table_lists_every_baseline_and_the_learned_policy(tmp_path):
    main = load_script("scripts/headroom.py").main
    out = tmp_path / "headroom"
    data = main(["--env-ids", "RRR3Track-v0", "RRR3TrackAFCAIL-v0", "--runs", str(PRETRAINED),
                 "--episodes", "1", "--out", str(out), "--no-check"])  # fmt: skip
    names = set(BASELINES) | set(controllers())
    assert set(baseline_names()) == names
    text = out.with_suffix(".md").read_text()
    for env_id in ("RRR3Track-v0", "RRR3TrackAFCAIL-v0"):
        e = data["tasks"][env_id]
        assert set(e["baselines"]) == names
        for name in names:
            assert f"| {name} (zero residual on the built-in base) |" in text
        returns = {n: s["return"] for n, s in e["baselines"].items()}
        # ADRC's zero residual (470.82) is above AFC's (462.73), the best of the paper's
        assert e["best_classical"] == max(returns, key=returns.get) == "adrc"
        assert returns["adrc"] == pytest.approx(470.82, abs=0.01)
        assert returns["afc"] == pytest.approx(462.73, abs=0.01)
        assert e["perfect_tracker"]["return"] > max(returns.values())
    # the shipped policy is a residual on AFCAIL: it joins that task only
    assert data["tasks"]["RRR3Track-v0"]["learned"] == {}
    e = data["tasks"]["RRR3TrackAFCAIL-v0"]
    (label,) = e["learned"]
    s = e["learned"][label]
    assert e["baselines"]["afcail"]["return"] < s["return"] < e["perfect_tracker"]["return"]
    assert s["rms_position_error_mm"] < e["baselines"]["afcail"]["rms_position_error_mm"]
    c = e["baselines"]["adrc"]["return"]  # the best classical one
    assert e["gap_closed"] == pytest.approx(
        (s["return"] - c) / (e["perfect_tracker"]["return"] - c)
    )
    assert headroom_markdown(data) == text
    assert out.with_suffix(".json").is_file()


def test_task_ids_are_every_base_ideal_and_realistic():
    import gymnasium as gym

    import rrr3_gym
    from agents.headroom import task_ids

    registered = {i for i in gym.registry if i.startswith("RRR3Track") and i.endswith("-v0")}
    registered -= set(rrr3_gym.SAFE_TASKS)  # the same tasks with constraints
    with_base = registered - {"RRR3Track-v0", "RRR3TrackRealistic-v0"}
    assert set(task_ids()) == with_base
    assert {"RRR3TrackAFCAIL-v0", "RRR3TrackAFCAILRealistic-v0", "RRR3TrackPID-v0"} <= with_base
    ids = task_ids()
    assert ids.index("RRR3TrackAFCAILRealistic-v0") == ids.index("RRR3TrackAFCAIL-v0") + 1


def test_realistic_perfect_tracker_is_the_drawn_robots_inverse_dynamics():
    """On a realistic id: the forward dynamics of the episode's own plant (drawn masses,
    link lengths, payload, friction) under tau + d give its joint reference's acceleration;
    the env driven by the torque (its plant, ideal actuators) stays within micrometres."""
    import gymnasium as gym

    from agents.headroom import perfect_tracker_torque, plant_tracker_torque
    from rrr3_gym.realism import Friction, Payload

    env_id = "RRR3TrackAFCAILRealistic-v0"
    perfect = perfect_tracker(env_id, n_episodes=2, seed=7)
    env = gym.make(env_id)
    env.reset(seed=7)
    core = env.unwrapped.core
    plant, ep = core.episode_params[0], core.episode_realism[0]
    assert plant.l1 != RRR3Params().l1 and ep.payload.mass > 0 and not ep.friction.is_zero
    t, tau = perfect["t"], perfect["tau"]
    k = np.arange(0, 5000, 97)
    mid = t[k] + 0.5e-3
    pose_d, theta_d, theta_dot_d, theta_ddot_d = joint_reference(plant, "paper", mid)
    d = 15.0 * np.sin(t[k])[:, None] * np.ones(3)
    acc = forward_dynamics(plant, theta_d, theta_dot_d, tau[k] + d, pose_d,
                           friction=ep.friction, payload=ep.payload)  # fmt: skip
    np.testing.assert_allclose(acc, theta_ddot_d, rtol=1e-9, atol=1e-8)
    # the friction and the payload matter: the nominal robot's torque is off by > 0.1 Nm
    nominal = perfect_tracker_torque(RRR3Params(), core.trajectory, core.disturbances[0], t, 1e-3)
    assert np.max(np.abs(nominal - tau)) > 0.1
    # with neither, the affine solve is the M, C, G inverse dynamics (another formulation)
    bare = plant_tracker_torque(plant, Friction(), Payload(), core.trajectory,
                                core.disturbances[0], t[k], 1e-3)  # fmt: skip
    np.testing.assert_allclose(
        bare,
        perfect_tracker_torque(plant, core.trajectory, core.disturbances[0], t[k], 1e-3),
        rtol=1e-9,
        atol=1e-9,
    )
    rw = TrackingReward()
    effort = np.mean(np.square(tau / rw.torque_scale), axis=1).reshape(500, 10).mean(axis=1)
    assert perfect["returns"][0] == pytest.approx(500.0 - rw.effort_weight * effort.sum())
    assert perfect["returns"][0] != perfect["returns"][1]  # another robot per seed
    # within the drawn torque limits (80-120 Nm) on the paper's path
    assert perfect["within_torque_limit"] and 80.0 <= perfect["torque_limit_nm"] <= 120.0
    assert perfect["peak_torque_nm"] < perfect["torque_limit_nm"]
    run = feed_forward_run(env_id, seed=7)
    assert run["termination_reason"] is None
    assert run["max_position_error_m"] < 1e-5 and run["max_orientation_error_rad"] < 2e-5
    shortfall = run["computed_return"] - run["return"]
    assert 0.0 <= shortfall <= run["tracking_shortfall"] < 0.2


@pytest.mark.slow  # the fast tier's budget: CI runs it in the full tier
def test_a_policy_joins_the_task_it_was_trained_in(tmp_path):
    """The shipped PPO (ideal task) joins RRR3TrackAFCAIL-v0 only; the same weights whose
    run folder says realistic join RRR3TrackAFCAILRealistic-v0 only."""
    import json
    import shutil

    real = tmp_path / "real"
    shutil.copytree(PRETRAINED, real)
    kwargs = json.loads((real / "env_kwargs.json").read_text())
    (real / "env_kwargs.json").write_text(json.dumps({**kwargs, "realism": "realistic",
                                                      "randomize": True}))  # fmt: skip
    data = headroom(("RRR3TrackAFCAIL-v0", "RRR3TrackAFCAILRealistic-v0"), (PRETRAINED, real),
                    n_episodes=1, check=False)  # fmt: skip
    ideal, realistic = (data["tasks"][i]["learned"] for i in ("RRR3TrackAFCAIL-v0",
                                                               "RRR3TrackAFCAILRealistic-v0"))  # fmt: skip
    assert [k.endswith("RRR3TrackAFCAIL-v0)") for k in ideal] == [True]
    assert [k.endswith("real)") for k in realistic] == [True]
    assert data["meta"]["runs_in_no_task"] == []
    base = data["tasks"]["RRR3TrackAFCAILRealistic-v0"]["baselines"]["afcail"]["return"]
    assert base < data["tasks"]["RRR3TrackAFCAIL-v0"]["baselines"]["afcail"]["return"]


def test_achievable_reference_runs_on_each_episodes_true_robot(monkeypatch):
    """Episode i's law gets the robot evaluate() draws for seed + i: its masses and
    inertias, the payload on the platform, the nominal geometry."""
    import gymnasium as gym

    import controllers.ctc_afc as ctc_afc
    from agents.headroom import achievable_run, true_model

    models = []

    class Spy(ctc_afc.CTCAFC):
        def __init__(self, config=None, *, nominal=None, num_robots=None):
            models.append(nominal)
            super().__init__(config, nominal=nominal, num_robots=num_robots)

    monkeypatch.setattr(ctc_afc, "CTCAFC", Spy)
    # a residual policy's config: its action is replaced by the reference's
    config = EnvConfig.from_kwargs(controller="afc", realism="realistic", randomize=True,
                                   disturbance="paper", residual_scale=10.0)  # fmt: skip
    out = achievable_run(config, (40.0, 100.0), n_episodes=2, seed=21)
    assert len(models) == 2 and out["n_episodes"] == 2 and out["failures"] == 0
    for i, model in enumerate(models):
        env = gym.make("RRR3Track-v0", config=config)
        env.reset(seed=21 + i)
        plant, ep = env.unwrapped.core.episode_params[0], env.unwrapped.core.episode_realism[0]
        np.testing.assert_array_equal(model.inertias, plant.inertias)
        np.testing.assert_allclose(model.masses[:6], plant.masses[:6], rtol=0)
        assert model.masses[6] == pytest.approx(plant.masses[6] + ep.payload.mass, rel=1e-15)
        assert ep.payload.mass > 0.0 and model.l1 == RRR3Params().l1 != plant.l1
        assert true_model(RRR3Params(), plant, ep) == model
    assert models[0] != models[1]
    # the realistic robot's measured signals cost it: AFC-level errors, far from the
    # ideal task's 0.1 mm (test below), but not a failure
    assert 0.5 < out["rms_position_error_mm"] < 3.0


def test_select_achievable_takes_the_best_return():
    from agents.headroom import achievable_run, select_achievable

    sel = select_achievable(EnvConfig(), ((20.0, 100.0), (120.0, 100.0)), n_episodes=1, seed=0)
    returns = [row["return"] for row in sel["table"]]
    assert sel["gains"] == sel["table"][int(np.argmax(returns))]["gains"] == [120.0, 100.0]
    # on the ideal robot the exact model nearly reaches the perfect tracker (499.2)
    best = achievable_run(EnvConfig(), (120.0, 100.0), n_episodes=1, seed=0)
    with pytest.raises(InvalidInputError, match="config must be an EnvConfig"):
        achievable_run({"disturbance": "paper"}, (120.0, 100.0), n_episodes=1)
    assert best["return"] == max(returns) and 498.0 < best["return"] < 499.3
    assert best["rms_position_error_mm"] < 0.15
