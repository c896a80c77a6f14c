"""Constraints and costs: every term against an independent computation (the closure
equations in numpy, on recorded trajectories), the cost modes, vector == single, the
Safety-Gymnasium 6-tuple wrappers, ``done_on_violation``, the errors of bad limits, the seam
(a term added in one declaration) and the registered safe tasks."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import rrr3_gym
from rrr3_gym.envs import _frame_kernel as FK
from rrr3_gym.envs import terms
from rrr3_gym.envs.configs import Constraints, EnvConfig, TaskConfig
from rrr3_gym.errors import InvalidInputError, ResetNeededError
from rrr3_gym.kinematics import inverse_kinematics
from rrr3_gym.params import RRR3Params
from rrr3_gym.safety import Gymnasium2SafetyGymnasium, SafetyGymnasium2Gymnasium
from rrr3_gym.trajectories import make_trajectory

LIMITS = dict(torque_limit=60.0, joint_speed_limit=1.2, parallel_margin=0.69,
              serial_margin=1.35, tracking_tube=3.0)  # fmt: skip
"""Tight enough that each term is violated in some steps of a rollout and kept in others."""
STEPS = 60


def _actions(seed=5, n=None):
    rng = np.random.default_rng(seed)
    shape = (STEPS, 3) if n is None else (STEPS, n, 3)
    return 0.8 * rng.uniform(-1.0, 1.0, shape)


# --- the independent computation ----------------------------------------------------------
def closure_measures(p, theta, pose):
    """(kappa, elbow margin) of one state from the closure equations (Eqs. A.4-A.8) in
    numpy: B_i = O_i + l1 (cos, sin) theta_i, C_i = P - l3 (cos, sin)(phi + a_i),
    u_i = C_i - B_i; the parallel Jacobian's rows [u_i, u_i . E (C_i - P) / l3] (E the
    quarter turn), kappa its sigma_min / sigma_max (numpy's SVD); the elbow angle beta_i
    between B_i - O_i and u_i, its margin min(|beta_i|, pi - |beta_i|)."""
    E = np.array([[0.0, -1.0], [1.0, 0.0]])
    P = pose[:2]
    ang = pose[2] + p.platform_angles
    B = p.base + p.l1 * np.stack([np.cos(theta), np.sin(theta)], axis=1)
    C = P - p.l3 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    u = C - B
    assert np.allclose(np.linalg.norm(u, axis=1), p.l2, atol=1e-9)  # the loop is closed
    A = np.column_stack([u, np.einsum("ij,ij->i", u, (C - P) @ E.T) / p.l3])
    sv = np.linalg.svd(A, compute_uv=False)
    s = B - p.base
    beta = np.arctan2(s[:, 0] * u[:, 1] - s[:, 1] * u[:, 0], np.einsum("ij,ij->i", s, u))
    return sv[-1] / sv[0], float(np.min(np.minimum(np.abs(beta), np.pi - np.abs(beta))))


def independent_values(env, rows, dt):
    """The worst g of each term over each frame, from the recorded physics-step rows (fs
    per frame) of robot 0: torques, the states after each step, the path's own pose."""
    p = env.unwrapped.core.episode_params[0]
    path = make_trajectory("paper")
    fs = env.unwrapped.frame_skip
    out = []
    for f in range(rows.shape[0] // fs):
        frame = rows[f * fs : (f + 1) * fs, 0]
        kappa, margin, err = [], [], []
        for row in frame:
            theta = row[FK.REC_NEXT_THETA : FK.REC_NEXT_THETA + 3]
            pose = row[FK.REC_NEXT_POSE : FK.REC_NEXT_POSE + 3]
            k, m = closure_measures(p, theta, pose)
            kappa.append(k)
            margin.append(m)
            goal = path.pose((row[FK.REC_STEP] + 1) * dt)
            err.append(math.hypot(pose[0] - goal[0], pose[1] - goal[1]))
        peak_tau = np.abs(frame[:, FK.REC_TORQUE : FK.REC_TORQUE + 3]).max()
        peak_speed = np.abs(frame[:, FK.REC_NEXT_THETA_DOT : FK.REC_NEXT_THETA_DOT + 3]).max()
        out.append([
            peak_tau - LIMITS["torque_limit"],
            peak_speed - LIMITS["joint_speed_limit"],
            LIMITS["parallel_margin"] - min(kappa),
            LIMITS["serial_margin"] - min(margin),
            1e3 * max(err) - LIMITS["tracking_tube"],
        ])  # fmt: skip
    return np.array(out)


@pytest.mark.parametrize("env_id", ["RRR3TrackAFCAIL-v0", "RRR3TrackAFCAILRealistic-v0"])
def test_each_term_matches_the_closure_equations(env_id):
    env = gym.make(env_id, constraints=LIMITS)
    env.reset(seed=2)
    core = env.unwrapped.core
    core.start_recording()
    got = []
    for a in _actions():
        *_, info = env.step(a)
        got.append(info["constraint_values"])
    rows = core.take_records()
    want = independent_values(env, rows, env.unwrapped.physics_dt)
    got = np.array(got)
    assert env.unwrapped.constraint_names == ("torque", "joint_speed", "parallel", "serial", "tube")
    np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-9)
    # every term binds somewhere and holds somewhere: the comparison covers both signs
    assert np.all((got > 0).any(axis=0)) and np.all((got < 0).any(axis=0))


def test_the_path_is_far_from_both_singularities():
    """The SPEC's figures on the reference path (numpy): sigma_min / sigma_max ~ 0.54 and
    |sin beta_i| (the serial measure |u_i . E s_i| / (l1 l2)) ~ 0.81 at worst; AFCAIL's own
    rollout (its start-up transient included) comes within 0.02 of them (m, rad)."""
    p = RRR3Params()
    path = make_trajectory("paper")
    kappa, margin = [], []
    for t in np.linspace(0.0, 5.0, 501):
        pose = path.pose(t)
        k, m = closure_measures(p, inverse_kinematics(p, pose), pose)
        kappa.append(k)
        margin.append(m)
    # the SPEC prints both to two digits
    assert round(min(kappa), 2) == 0.54 and round(math.sin(min(margin)), 2) == 0.81
    env = gym.make("RRR3TrackAFCAIL-v0", constraints=dict(parallel_margin=0.53,
                                                          serial_margin=math.asin(0.80)))  # fmt: skip
    env.reset(seed=0)
    worst = np.full(2, -np.inf)
    for _ in range(500):
        *_, info = env.step(np.zeros(3))
        worst = np.maximum(worst, info["constraint_values"])
    assert np.all(worst <= 0.0) and np.all(worst > -0.02), worst


# --- the costs ----------------------------------------------------------------------------
def _rollout(cost, **extra):
    env = gym.make("RRR3TrackAFCAIL-v0", constraints={**LIMITS, "cost": cost, **extra})
    env.reset(seed=0)
    return [env.step(a)[-1] for a in _actions()]


def test_indicator_and_magnitude_costs():
    ind, mag = _rollout("indicator"), _rollout("magnitude")
    lim = np.array(list(LIMITS.values()))
    names = ("torque", "joint_speed", "parallel", "serial", "tube")
    for a, b in zip(ind, mag, strict=True):
        g = a["constraint_values"]
        np.testing.assert_array_equal(g, b["constraint_values"])  # the mode changes no value
        per = np.array([a[f"cost_{n}"] for n in names])
        np.testing.assert_array_equal(per, (g > 0).astype(float))
        assert a["cost"] == per.sum() and isinstance(a["cost"], float)
        assert a["constraint_violation"] == int((g > 0).any())
        mag_per = np.array([b[f"cost_{n}"] for n in names])
        np.testing.assert_allclose(mag_per, np.maximum(g, 0.0) / lim, rtol=1e-15)
        assert b["cost"] == pytest.approx(mag_per.sum(), rel=1e-15)
    costs = np.array([i["cost"] for i in ind])
    assert costs.max() >= 2 and len(np.unique(costs)) >= 2  # several terms at once, varying


def test_vector_equals_single_bitwise():
    n, kw = 3, dict(constraints=LIMITS)
    for env_id in ("RRR3TrackAFCAIL-v0", "RRR3TrackAFCAILRealistic-v0"):
        venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)
        _, vinfo = venv.reset(seed=10)
        assert vinfo["cost"].shape == (n,) and vinfo["constraint_values"].shape == (n, 5)
        acts = _actions(3, n)
        vrows = [venv.step(acts[t])[-1] for t in range(20)]
        for i in range(n):
            env = gym.make(env_id, **kw)
            env.reset(seed=10 + i)
            for t in range(20):
                info = env.step(acts[t, i])[-1]
                for key in ("cost", "cost_torque", "cost_tube", "constraint_violation"):
                    assert info[key] == vrows[t][key][i], (env_id, key, t, i)
                np.testing.assert_array_equal(info["constraint_values"],
                                              vrows[t]["constraint_values"][i])  # fmt: skip


def test_reset_reports_no_cost_and_default_ids_no_keys():
    env = gym.make("RRR3TrackAFCAIL-v0", constraints=LIMITS)
    _, info = env.reset(seed=0)
    assert info["cost"] == 0.0 and info["constraint_violation"] == 0
    assert np.all(info["constraint_values"] < 0)
    plain = gym.make("RRR3TrackAFCAIL-v0")
    _, info = plain.reset(seed=0)
    info = plain.step(np.zeros(3))[-1]
    assert not any(k.startswith("cost") or k.startswith("constraint") for k in info)


# --- the wrappers -------------------------------------------------------------------------
def test_six_tuple_wrappers_both_ways():
    safe = Gymnasium2SafetyGymnasium(gym.make("RRR3TrackAFCAIL-v0", constraints=LIMITS))
    plain = gym.make("RRR3TrackAFCAIL-v0", constraints=LIMITS)
    safe.reset(seed=0)
    plain.reset(seed=0)
    a = np.full(3, 0.3)
    out6 = safe.step(a)
    out5 = plain.step(a)
    assert len(out6) == 6 and out6[2] == out5[-1]["cost"] >= 1.0
    assert out6[1] == out5[1] and out6[3:5] == out5[2:4]
    back = SafetyGymnasium2Gymnasium(Gymnasium2SafetyGymnasium(plain))
    with pytest.warns(UserWarning, match="already contains a cost"):
        step = back.step(a)
    assert len(step) == 5 and step[-1]["cost"] == plain.unwrapped.core.cost[0]

    # a 6-tuple env without a cost in info: the cost goes into info, no warning
    class SixTuple(gym.Wrapper):
        def step(self, action):
            obs, r, te, tr, info = self.env.step(action)
            return obs, r, 7.0, te, tr, {k: v for k, v in info.items() if k != "cost"}

    env = SafetyGymnasium2Gymnasium(SixTuple(gym.make("RRR3TrackAFCAIL-v0")))
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert env.step(a)[-1]["cost"] == 7.0
    no_cost = Gymnasium2SafetyGymnasium(gym.make("RRR3TrackAFCAIL-v0"))
    no_cost.reset(seed=0)
    with pytest.raises(ValueError, match="does not contain a cost"):
        no_cost.step(a)


# --- done_on_violation --------------------------------------------------------------------
def test_done_on_violation_single_and_vector():
    kw = dict(constraints=dict(torque_limit=60.0, done_on_violation=True))
    env = gym.make("RRR3TrackAFCAIL-v0", **kw)
    env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(np.zeros(3))  # start-up peak > 60 Nm
    assert terminated and not truncated and reward > 0.0
    assert info["termination_reason"] == "constraint" and info["constraint_violation"] == 1
    with pytest.raises(ResetNeededError, match="constraint"):
        env.step(np.zeros(3))
    loose = gym.make("RRR3TrackAFCAIL-v0", constraints=dict(torque_limit=500.0,
                                                            done_on_violation=True))  # fmt: skip
    loose.reset(seed=0)
    assert not any(loose.step(np.zeros(3))[2] for _ in range(50))
    venv = gym.make_vec("RRR3TrackAFCAIL-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        **kw)  # fmt: skip
    venv.reset(seed=0)
    _, _, term, _, info = venv.step(np.zeros((2, 3)))
    assert term.all() and list(info["termination_reason"]) == ["constraint"] * 2
    _, rewards, term, _, info = venv.step(np.zeros((2, 3)))  # the autoreset step
    assert not term.any() and np.all(rewards == 0.0) and np.all(info["cost"] == 0.0)


# --- the configuration --------------------------------------------------------------------
@pytest.mark.parametrize(
    ("field", "value", "error", "match"),
    [
        (
            "torque_limit",
            -5.0,
            InvalidInputError,
            r"constraints.torque_limit must be in \(0, inf\)",
        ),
        ("joint_speed_limit", float("nan"), InvalidInputError, "joint_speed_limit must be in"),
        ("tracking_tube", "3", TypeError, "tracking_tube must be a number"),
        ("parallel_margin", 1.5, InvalidInputError, r"parallel_margin must be in \(0, 1\)"),
        ("serial_margin", True, TypeError, "serial_margin must be a number"),
        ("cost", "sum", InvalidInputError, "constraints.cost must be one of"),
        ("done_on_violation", 1, InvalidInputError, "done_on_violation must be True or False"),
        ("cost_limit", -1.0, InvalidInputError, "cost_limit must be a finite number"),
        ("extra", {"nope": 1.0}, InvalidInputError, "'nope' is not a declared extra term"),
    ],
)
def test_bad_limits_are_named(field, value, error, match):
    with pytest.raises(error, match=match):
        Constraints(**{field: value})
    with pytest.raises(error, match=match):
        gym.make("RRR3TrackAFCAIL-v0", constraints={field: value})


def test_constraints_round_trip():
    c = Constraints(**LIMITS, cost="magnitude", done_on_violation=True, cost_limit=10)
    assert Constraints.from_dict(c.to_dict()) == c
    cfg = EnvConfig.from_kwargs(controller="afcail", constraints=c.to_dict())
    assert cfg.task.constraints == c
    assert EnvConfig.from_dict(cfg.to_dict()) == cfg
    assert EnvConfig.from_kwargs(**cfg.to_kwargs()) == cfg
    assert not TaskConfig().constraints.active and c.active
    assert c.limits[0] == ("torque", 60.0)


# --- the seam -----------------------------------------------------------------------------
@pytest.fixture
def orientation_term():
    term = terms.register(terms.ConstraintTerm(
        "orientation", lambda q, lim: 1e3 * np.abs(q["orientation_error"]) - lim, "mrad",
        "mrad", "the orientation error at the frame's end, minus its limit"))  # fmt: skip
    yield term
    del terms.CONSTRAINT_TERMS[term.name]


def test_a_term_added_in_one_declaration(orientation_term):
    env = gym.make("RRR3TrackAFCAIL-v0",
                   constraints={"torque_limit": 60.0, "extra": {"orientation": 1.0}})  # fmt: skip
    env.reset(seed=0)
    assert env.unwrapped.constraint_names == ("torque", "orientation")
    seen = set()
    for a in _actions():
        *_, info = env.step(a)
        g = 1e3 * abs(info["orientation_error"]) - 1.0
        assert info["constraint_values"][1] == pytest.approx(g, abs=1e-12)
        assert info["cost_orientation"] == float(g > 0)
        assert info["cost"] == info["cost_torque"] + info["cost_orientation"]
        seen.add(g > 0)
    assert seen == {True, False}
    with pytest.raises(InvalidInputError, match="must be a new identifier"):
        terms.register(orientation_term)


def test_reward_terms_are_functions_of_the_quantities():
    """The reward of each step from the recorded quantities by the declared formulas."""
    env = gym.make("RRR3TrackAFCAIL-v0")
    env.reset(seed=0)
    out = env.unwrapped.core.out
    w = env.unwrapped.core.reward
    for a in _actions()[:10]:
        _, reward, *_, info = env.step(a)
        q = {k: float(v[0]) for k, v in terms.quantities(out).items()}
        assert q["position_error"] == info["tracking_error"]
        r = (terms.position_reward(q["position_error"], w.position_weight, w.position_scale),
             terms.orientation_reward(q["orientation_error"], w.orientation_weight,
                                      w.orientation_scale),
             terms.effort_reward(q["effort"], w.effort_weight))  # fmt: skip
        assert r == tuple(info[key] for _, key, _ in terms.REWARD_TERMS)
        assert reward == r[0] + r[1] + r[2]


# --- the safe tasks -----------------------------------------------------------------------
def test_safe_tasks_registered():
    assert isinstance(rrr3_gym.SAFE_TASKS, tuple) and len(rrr3_gym.SAFE_TASKS) == 2
    ideal, realistic = rrr3_gym.SAFE_TASKS
    assert "Realistic" in realistic and "Realistic" not in ideal
    for env_id in rrr3_gym.SAFE_TASKS:
        env = gym.make(env_id)
        _, info = env.reset(seed=0)
        assert env.unwrapped.constraints == Constraints(**rrr3_gym.SAFE_CONSTRAINTS_KWARGS)
        for _ in range(3):
            info = env.step(np.zeros(3))[-1]
            for key in ("cost", "constraint_values", "constraint_violation"):
                assert key in info


# --- the classical safe baseline ----------------------------------------------------------
def test_safety_filter_passes_through_and_projects():
    from controllers import AFCAIL
    from rrr3_gym.safety import SafetyFilter

    kw = dict(constraints=dict(torque_limit=50.0, joint_speed_limit=1.75))
    compiled = gym.make("RRR3TrackAFCAIL-v0", **kw)
    open_filter = SafetyFilter(AFCAIL(), torque_limit=1e6, speed_limit=1e6)
    passed = gym.make("RRR3Track-v0", controller=open_filter, **kw)
    tight = SafetyFilter(AFCAIL(), torque_limit=50.0, speed_limit=1.75)
    filtered = gym.make("RRR3Track-v0", controller=tight, **kw)
    for env in (compiled, passed, filtered):
        env.reset(seed=0)
    for _ in range(30):
        a, b, c = (env.step(np.zeros(3)) for env in (compiled, passed, filtered))
        # a filter that never acts is the compiled law, bitwise (one code path)
        assert a[1] == b[1] and a[-1]["cost"] == b[-1]["cost"]
        np.testing.assert_array_equal(a[-1]["torque"], b[-1]["torque"])
        assert c[-1]["constraint_values"][0] <= 50.0 * (0.99 - 1.0) + 1e-12  # projected
    assert open_filter.interventions == 0 and tight.interventions > 0
    with pytest.raises(ValueError, match="torque_limit must be finite and > 0"):
        SafetyFilter(AFCAIL(), torque_limit=-1.0, speed_limit=1.0)
    with pytest.raises(ValueError, match="speed_fraction must be in"):
        SafetyFilter(AFCAIL(), torque_limit=1.0, speed_limit=1.0, speed_fraction=1.5)
    with pytest.raises(ValueError, match="base must be a controller object"):
        SafetyFilter("afcail", torque_limit=1.0, speed_limit=1.0)
