"""Unit tests of controllers/ (PID, AFC, AFCAIL) on synthetic measurements and on a stand-in
plant: a constant, coupled joint-space inertia ``M theta_ddot = tau + d`` (M is the paper
robot's mass matrix at P = (0.5, 0.3), phi = -pi/2, docs/model.md). The stand-in keeps these tests
independent of the NOC model; the closed loop on the real robot is tested in
tests/test_reproduction.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers import (
    AFC,
    AFCAIL,
    PID,
    AFCAILConfig,
    AFCConfig,
    PIDGains,
    loop_spectral_radius,
    proximal_link_inertia,
)
from rrr3_gym import InvalidInputError, InvalidParameterError, RRR3Params

DT = 1e-3
M_STANDIN = np.array(
    [[0.967, -0.320, -0.300], [-0.320, 0.963, -0.297], [-0.300, -0.297, 0.944]]
)  # kg m^2 (at P = (0.5, 0.3), phi = -pi/2)
M_INV = np.linalg.inv(M_STANDIN)
ZERO = np.zeros(3)


def reference(t: float):
    """A smooth joint reference [rad, rad/s, rad/s^2], different on each joint."""
    w = np.array([2.0 * math.pi, 1.5 * math.pi, math.pi])
    a = np.array([0.1, 0.08, 0.06])
    return a * np.sin(w * t), a * w * np.cos(w * t), -a * w**2 * np.sin(w * t)


def paper_disturbance(t: float) -> np.ndarray:
    return np.full(3, 15.0 * math.sin(t))  # Nm, the paper's on each joint


def run_standin(controller, duration: float, disturbance=paper_disturbance, ref=reference):
    """Closed loop on the stand-in plant with the measurement convention of
    rrr3_gym.closed_loop: acceleration measured under the previous torque (one-sample
    delay), torque and disturbance held over each step (exact integration of M a = tau + d).
    Returns (t, joint_error, tau) arrays for one robot or a batch (controller.num_robots)."""
    shape = controller.shape
    theta_d0, theta_dot_d0, _ = ref(0.0)
    theta = np.broadcast_to(theta_d0, shape).copy()
    theta_dot = np.broadcast_to(theta_dot_d0, shape).copy()
    tau = np.zeros(shape)
    controller.reset()
    errors, torques, times = [], [], []
    for k in range(int(round(duration / DT)) + 1):
        t = k * DT
        d = disturbance(t)
        acc = (tau + d) @ M_INV.T
        theta_d, theta_dot_d, theta_ddot_d = ref(t)
        tau = controller(t, theta, theta_dot, acc, tau, theta_d, theta_dot_d, theta_ddot_d)
        errors.append(theta_d - theta)
        torques.append(tau)
        times.append(t)
        acc = (tau + d) @ M_INV.T
        theta = theta + theta_dot * DT + 0.5 * acc * DT**2
        theta_dot = theta_dot + acc * DT
    return np.array(times), np.array(errors), np.array(torques)


def rms(x, axis=None):
    return float(np.sqrt(np.mean(np.square(x), axis=axis)))


def call(controller, t=0.0, theta=ZERO, theta_dot=ZERO, theta_ddot=ZERO, tau=ZERO,
         theta_d=ZERO, theta_dot_d=ZERO, theta_ddot_d=ZERO, **kw):  # fmt: skip
    return controller(
        t, theta, theta_dot, theta_ddot, tau, theta_d, theta_dot_d, theta_ddot_d, **kw
    )


# --- PID --------------------------------------------------------------------------------------


def test_pid_gains_default_to_the_paper():
    assert PIDGains() == PIDGains(kp=100.0, ki=20.0, kd=40.0)


@pytest.mark.parametrize("field", ["kp", "ki", "kd"])
def test_pid_gains_reject_negative_values(field):
    with pytest.raises(InvalidParameterError, match=f"{field} must be finite and >= 0"):
        PIDGains(**{field: -1.0})


def test_pid_output_is_kp_e_plus_ki_integral_plus_kd_rate_error():
    pid = PID()
    e, edot = np.array([0.01, -0.02, 0.03]), np.array([0.1, 0.2, -0.3])
    tau0 = call(pid, t=0.0, theta_d=e, theta_dot_d=edot)
    np.testing.assert_allclose(tau0, 100.0 * e + 40.0 * edot)  # no integral on the 1st call
    tau1 = call(pid, t=0.002, theta_d=e, theta_dot_d=edot)
    np.testing.assert_allclose(tau1, 100.0 * e + 20.0 * e * 0.002 + 40.0 * edot)


def test_pid_wraps_the_joint_error_across_pi():
    pid = PID(PIDGains(kp=1.0, ki=0.0, kd=0.0))
    tau = call(pid, theta=np.full(3, -math.pi + 0.01), theta_d=np.full(3, math.pi - 0.01))
    np.testing.assert_allclose(tau, np.full(3, -0.02), atol=1e-12)


def test_pid_reset_mask_clears_only_the_chosen_robots():
    pid = PID(num_robots=3)
    e = np.ones(3) * 0.1
    for k in range(11):
        call(pid, t=k * DT, theta_d=e)
    pid.reset(mask=np.array([True, False, True]))
    integral = pid.diagnostics()["pid_integral"]
    np.testing.assert_allclose(integral[[0, 2]], 0.0)
    np.testing.assert_allclose(integral[1], e * 10 * DT)


def test_time_going_backwards_is_an_error():
    pid = PID()
    call(pid, t=1.0)
    with pytest.raises(InvalidInputError, match="t went backwards for robot 0"):
        call(pid, t=0.5)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"theta": np.zeros(4)}, r"theta must have shape \(3,\)"),
        ({"theta_d": np.array([0.0, np.nan, 0.0])}, "theta_d must be finite"),
        ({"t": "now"}, "t must be a number"),
    ],
)
def test_bad_measurements_are_named(kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        call(PID(), **kwargs)


def test_unknown_keyword_is_an_error():
    with pytest.raises(TypeError, match="unexpected keyword"):
        call(AFC(), velocity_error=0.0)


def test_num_robots_must_be_a_positive_int():
    with pytest.raises(InvalidParameterError, match="num_robots must be None"):
        PID(num_robots=0)


# --- AFC --------------------------------------------------------------------------------------


def test_crude_inertia_is_the_proximal_link_about_its_motor_axis():
    np.testing.assert_allclose(proximal_link_inertia(RRR3Params()), [0.16] * 3)
    np.testing.assert_allclose(AFCConfig().inertia, proximal_link_inertia(RRR3Params()))


def test_afc_torque_is_pid_plus_estimated_disturbance_eq11():
    afc, pid = AFC(inertia=[0.2, 0.3, 0.4]), PID()
    meas = dict(theta_d=np.array([0.01, 0.02, 0.0]), theta_dot_d=np.array([0.0, 0.1, 0.2]))
    acc, tau_prev = np.array([1.0, -2.0, 3.0]), np.array([5.0, 6.0, -7.0])
    out = call(afc, theta_ddot=acc, tau=tau_prev, **meas)
    expected = call(pid, **meas) + tau_prev - np.array([0.2, 0.3, 0.4]) * acc
    np.testing.assert_allclose(out, expected)
    np.testing.assert_allclose(
        afc.diagnostics()["estimated_disturbance"], tau_prev - [0.2, 0.3, 0.4] * acc
    )


def test_afc_estimate_converges_to_minus_a_constant_disturbance_at_rest():
    d = np.array([5.0, -3.0, 8.0])
    afc = AFC()
    hold = lambda t: (ZERO, ZERO, ZERO)  # noqa: E731
    _, err, _ = run_standin(afc, 3.0, disturbance=lambda t: d, ref=hold)
    np.testing.assert_allclose(afc.diagnostics()["estimated_disturbance"], -d, atol=1e-6)
    assert np.max(np.abs(err[-1])) < 1e-4  # the PID integral removes the rest slowly


def test_afc_rejects_the_paper_disturbance_on_the_standin():
    _, err_pid, _ = run_standin(PID(), 5.0)
    _, err_afc, _ = run_standin(AFC(), 5.0)
    assert rms(err_afc) < 0.2 * rms(err_pid)


def test_afc_loop_diverges_exactly_when_the_spectral_radius_exceeds_one():
    """With the one-sample delay the AFC loop is tau_k = (I - IN M^-1) tau_{k-1} + ...:
    IN = 0.6 keeps rho < 1, IN = 0.75 on every joint does not (2 / lambda_max(M^-1) ~ 0.69)."""
    hold = lambda t: (ZERO, ZERO, ZERO)  # noqa: E731
    for inertia, stable in ((0.6, True), (0.75, False)):
        assert (loop_spectral_radius([inertia] * 3, M_STANDIN) < 1.0) == stable
        _, _, tau = run_standin(AFC(inertia=[inertia] * 3), 1.0, ref=hold)
        assert (np.max(np.abs(tau[-100:])) < 100.0) == stable


def test_afc_inertia_must_be_positive():
    with pytest.raises(InvalidParameterError, match="inertia must be > 0"):
        AFCConfig(inertia=(0.1, 0.0, 0.1))
    with pytest.raises(InvalidInputError, match="inertia must be > 0"):
        AFC(inertia=[-0.1, 0.1, 0.1])


# --- AFCAIL: configuration --------------------------------------------------------------------


def test_afcail_defaults_are_the_papers_learning_parameters():
    cfg = AFCAILConfig()
    assert (cfg.phi, cfg.psi, cfg.gamma, cfg.goal) == (0.75, 0.35, 0.01, 0.001)
    assert cfg.initial_inertia == (1.0, 0.2, 0.3)
    np.testing.assert_allclose(AFCAIL().inertia, [1.0, 0.2, 0.3])


def test_literal_preset_is_eq13_per_sample_without_projection():
    cfg = AFCAILConfig.literal()
    assert cfg.mode == "literal" and cfg.inertia_bounds is None
    assert (cfg.phi, cfg.psi, cfg.gamma) == (0.75, 0.35, 0.01)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mode": "every_sample"}, "mode must be one of"),
        ({"inertia_bounds": (0.5, 0.1)}, "inertia_bounds must satisfy lo <= hi"),
        ({"phi": -0.75}, "phi must be finite and >= 0"),
        ({"interval": 0.0}, "interval must be finite and > 0"),
        ({"goal_statistic": "mean"}, "goal_statistic must be one of"),
        ({"keep_learned_inertia": 1}, "keep_learned_inertia must be True or False"),
    ],
)
def test_afcail_config_rejects_bad_values(kwargs, match):
    with pytest.raises(InvalidParameterError, match=match):
        AFCAILConfig(**kwargs)


def test_random_initial_inertia_is_seeded_and_in_range():
    a = AFCAIL(num_robots=4, initial_inertia="random", seed=7).initial_inertia
    b = AFCAIL(num_robots=4, initial_inertia="random", seed=7).initial_inertia
    c = AFCAIL(num_robots=4, initial_inertia="random", seed=8).initial_inertia
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    lo, hi = AFCAILConfig().random_range
    assert a.shape == (4, 3) and np.all((a >= lo) & (a <= hi))
    with pytest.raises(InvalidParameterError, match="seed is only used"):
        AFCAIL(seed=3)


def test_position_goal_needs_the_position_error():
    with pytest.raises(InvalidInputError, match="position_error is required"):
        call(AFCAIL())


# --- AFCAIL: the learning law (interval mode) -------------------------------------------------

ERROR = np.array([0.01, 0.02, 0.03])  # rad, held constant so TE_k = |ERROR|


def feed(ctrl, t0: float, samples: int, position_error: float, error=ERROR) -> float:
    """Feed ``samples`` calls with a constant joint error; return the next time."""
    for k in range(samples):
        call(ctrl, t=t0 + k * DT, theta_d=error, position_error=position_error)
    return t0 + samples * DT


def test_interval_update_is_eq13_over_the_k_sequence():
    """k = 0.1 s intervals; TE_k = interval RMS; IN_{k+1} = IN_k - (phi TE_k + psi sum TE_j +
    Gamma (TE_k - TE_{k-1}))."""
    ctrl = AFCAIL(config=AFCAILConfig(inertia_bounds=None))
    in0 = np.array([1.0, 0.2, 0.3])
    t = feed(ctrl, 0.0, 100, position_error=0.005)  # first call has dt = 0: 0.099 s so far
    np.testing.assert_allclose(ctrl.inertia, in0)
    t = feed(ctrl, t, 1, position_error=0.005)  # closes interval 1
    step1 = 0.75 * ERROR + 0.35 * ERROR  # no derivative on the first interval
    np.testing.assert_allclose(ctrl.inertia, in0 - step1)
    t = feed(ctrl, t, 100, position_error=0.005)  # closes interval 2
    step2 = 0.75 * ERROR + 0.35 * 2 * ERROR + 0.01 * 0.0
    np.testing.assert_allclose(ctrl.inertia, in0 - step1 - step2)
    assert ctrl.updates == 2 and ctrl.learning is True


def test_learning_stops_within_the_goal_and_restarts_with_fresh_memory():
    ctrl = AFCAIL(config=AFCAILConfig(inertia_bounds=None))
    t = feed(ctrl, 0.0, 101, position_error=0.005)  # learn once
    t = feed(ctrl, t, 100, position_error=0.005)  # and again: sum TE = 2 ERROR
    learned = ctrl.inertia
    t = feed(ctrl, t, 100, position_error=0.0009)  # within the 1 mm goal: stop
    assert ctrl.learning is False
    t = feed(ctrl, t, 300, position_error=0.0009)
    np.testing.assert_allclose(ctrl.inertia, learned)  # frozen while within the goal
    t = feed(ctrl, t, 100, position_error=0.002)  # leaves the goal: restart
    assert ctrl.learning is True
    # fresh memory: the integral restarts at this interval's TE (not 3 ERROR)
    np.testing.assert_allclose(ctrl.inertia, learned - (0.75 + 0.35) * ERROR)


def test_peak_goal_statistic_sees_one_sample_outside_the_goal():
    ctrl = AFCAIL()
    t = feed(ctrl, 0.0, 50, position_error=0.0005)
    t = feed(ctrl, t, 1, position_error=0.0015)
    feed(ctrl, t, 50, position_error=0.0005)
    assert ctrl.learning is True and ctrl.updates == 1
    rms_ctrl = AFCAIL(config=AFCAILConfig(goal_statistic="rms"))
    t = feed(rms_ctrl, 0.0, 50, position_error=0.0005)
    t = feed(rms_ctrl, t, 1, position_error=0.0015)
    feed(rms_ctrl, t, 50, position_error=0.0005)
    assert rms_ctrl.learning is False and rms_ctrl.updates == 0


def test_projection_keeps_in_inside_the_bounds():
    ctrl = AFCAIL()
    feed(ctrl, 0.0, 2001, position_error=0.01, error=np.full(3, 0.2))
    np.testing.assert_allclose(ctrl.inertia, [0.05] * 3)
    free = AFCAIL(config=AFCAILConfig(inertia_bounds=None))
    feed(free, 0.0, 2001, position_error=0.01, error=np.full(3, 0.2))
    assert np.all(free.inertia < 0.0)


def test_printed_sign_with_an_unsigned_error_raises_in():
    ctrl = AFCAIL(config=AFCAILConfig(descent=False, inertia_bounds=None))
    feed(ctrl, 0.0, 101, position_error=0.005)
    np.testing.assert_allclose(ctrl.inertia, [1.0, 0.2, 0.3] + 1.1 * ERROR)


def test_joint_goal_measure_needs_no_pose():
    ctrl = AFCAIL(config=AFCAILConfig(goal_measure="joint"))
    for k in range(101):
        call(ctrl, t=k * DT, theta_d=np.full(3, 0.002))  # 2 mrad < 2.5 mrad goal
    assert ctrl.learning is False
    for k in range(101, 202):
        call(ctrl, t=k * DT, theta_d=np.full(3, 0.004))
    assert ctrl.learning is True


# --- AFCAIL: literal and continuous readings --------------------------------------------------


def test_literal_mode_applies_eq13_at_every_sample():
    ctrl = AFCAIL(config=AFCAILConfig.literal())
    e, edot = np.array([0.01, -0.02, 0.03]), np.array([0.1, 0.0, -0.1])
    call(ctrl, t=0.0, theta_d=e, theta_dot_d=edot, position_error=0.005)  # dt = 0: no step
    np.testing.assert_allclose(ctrl.inertia, [1.0, 0.2, 0.3])
    call(ctrl, t=DT, theta_d=e, theta_dot_d=edot, position_error=0.005)
    step = 0.75 * e + 0.35 * e * DT + 0.01 * edot
    np.testing.assert_allclose(ctrl.inertia, np.array([1.0, 0.2, 0.3]) + step)
    call(ctrl, t=2 * DT, theta_d=e, theta_dot_d=edot, position_error=0.0005)  # within goal
    np.testing.assert_allclose(ctrl.inertia, np.array([1.0, 0.2, 0.3]) + step)
    assert ctrl.learning is False


def test_continuous_mode_scales_the_rate_by_dt():
    ctrl = AFCAIL(config=AFCAILConfig(mode="continuous", inertia_bounds=None))
    e = np.array([0.01, -0.02, 0.03])
    call(ctrl, t=0.0, theta_d=e, position_error=0.005)
    call(ctrl, t=DT, theta_d=e, position_error=0.005)
    step = DT * (0.75 * e + 0.35 * e * DT)
    np.testing.assert_allclose(ctrl.inertia, np.array([1.0, 0.2, 0.3]) + step)


# --- AFCAIL: batches, resets, closed loop on the stand-in -------------------------------------


def joint_goal_config(**changes) -> AFCAILConfig:
    return AFCAILConfig(goal_measure="joint", **changes)


def test_batched_controllers_equal_one_object_per_robot():
    inertia = np.array([[1.0, 0.2, 0.3], [0.3, 0.3, 0.3], [0.5, 0.1, 0.2]])
    ref_shift = np.array([0.0, 0.05, -0.05])[:, None]

    def batched_ref(t):
        return tuple(r + ref_shift * (i == 0) for i, r in enumerate(reference(t)))

    cfg = joint_goal_config()
    batch = AFCAIL(config=cfg, num_robots=3, initial_inertia=inertia)
    _, err_b, tau_b = run_standin(batch, 1.0, ref=batched_ref)
    for i in range(3):

        def ref_i(t, i=i):
            return tuple(r[i] for r in batched_ref(t))

        single = AFCAIL(config=cfg, initial_inertia=inertia[i])
        _, err_s, tau_s = run_standin(single, 1.0, ref=ref_i)
        np.testing.assert_allclose(tau_b[:, i], tau_s, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(batch.inertia[i], single.inertia, rtol=1e-12)
    assert not np.allclose(batch.inertia, inertia)  # it did learn


def test_reset_restores_or_keeps_the_learned_inertia_per_robot():
    for keep in (False, True):
        ctrl = AFCAIL(config=joint_goal_config(keep_learned_inertia=keep), num_robots=2)
        run_standin(ctrl, 0.5)
        learned = ctrl.inertia
        assert not np.allclose(learned, [1.0, 0.2, 0.3])
        ctrl.reset(mask=np.array([True, False]))
        np.testing.assert_allclose(ctrl.inertia[1], learned[1])
        np.testing.assert_allclose(ctrl.inertia[0], learned[0] if keep else [1.0, 0.2, 0.3])
        assert ctrl.learning.tolist() == [True, ctrl.learning[1]]
        ctrl.reset_learning()
        np.testing.assert_allclose(ctrl.inertia, [[1.0, 0.2, 0.3]] * 2)


def test_afcail_learns_stops_and_beats_its_initial_afc_on_the_standin():
    afcail = AFCAIL(config=joint_goal_config())
    t, err_il, _ = run_standin(afcail, 5.0)
    _, err_afc, _ = run_standin(AFC(inertia=[1.0, 0.2, 0.3]), 5.0)
    assert np.all(afcail.inertia < [1.0, 0.2, 0.3])
    assert afcail.learning is False
    last = t >= 4.0
    assert np.max(np.abs(err_il[last])) <= AFCAILConfig().joint_goal
    assert rms(err_il[last]) < 0.5 * rms(err_afc[last])


def test_diagnostics_name_in_and_learning():
    diag = AFCAIL(num_robots=2).diagnostics()
    assert {"IN", "learning", "learning_updates", "estimated_disturbance", "tau_pid"} <= set(diag)
    assert diag["IN"].shape == (2, 3) and diag["learning"].dtype == bool
