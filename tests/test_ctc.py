"""Computed-torque control: the compiled law against its numpy oracle (an independent
dynamics model), and the closed loop against the theory of the designed error dynamics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import random_states
from reference_controllers import ctc_torque

from controllers import PID
from controllers.ctc import CTC, CTCConfig
from rrr3_gym import RRR3Params
from rrr3_gym.closed_loop import run_closed_loop
from rrr3_gym.errors import InvalidInputError, InvalidParameterError, SingularityError

HEAVY_PLATFORM = RRR3Params().replace(masses=RRR3Params().masses * [1, 1, 1, 1, 1, 1, 1.1])


def rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


@pytest.mark.parametrize("nominal", [None, HEAVY_PLATFORM], ids=["paper", "heavy_platform"])
def test_torque_matches_oracle(nominal):
    p = RRR3Params() if nominal is None else nominal
    n = 6
    theta, theta_dot, poses, _ = random_states(RRR3Params(), seed=3, n=n)
    rng = np.random.default_rng(4)
    theta_d = theta + rng.uniform(-0.1, 0.1, (n, 3))
    theta_d[0, 1] += 2.0 * np.pi  # the same reference on another turn: the error is wrapped
    theta_dot_d = rng.uniform(-1.0, 1.0, (n, 3))
    theta_ddot_d = rng.uniform(-5.0, 5.0, (n, 3))
    config = CTCConfig(natural_frequency=15.0, damping_ratio=0.7, nominal=nominal)
    ctc = CTC(config, num_robots=n)
    tau = ctc(0.0, theta, theta_dot, np.zeros((n, 3)), np.zeros((n, 3)),
              theta_d, theta_dot_d, theta_ddot_d, pose=poses)  # fmt: skip
    expected = np.array(
        [
            ctc_torque(
                p,
                15.0,
                0.7,
                theta[k],
                theta_dot[k],
                poses[k],
                theta_d[k],
                theta_dot_d[k],
                theta_ddot_d[k],
            )  # fmt: skip
            for k in range(n)
        ]
    )
    np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9)
    # without a pose, the object finds it by forward kinematics: the same torques
    ctc.reset()
    poseless = ctc(0.0, theta, theta_dot, np.zeros((n, 3)), np.zeros((n, 3)),
                   theta_d, theta_dot_d, theta_ddot_d, pose=None)  # fmt: skip
    np.testing.assert_allclose(poseless, expected, rtol=1e-9, atol=1e-9)


def test_batch_rows_equal_single_robots():
    n = 4
    theta, theta_dot, poses, _ = random_states(RRR3Params(), seed=5, n=n)
    batch = CTC(num_robots=n)(0.0, theta, theta_dot, np.zeros(3), np.zeros(3), theta + 0.01,
                               np.zeros(3), np.zeros(3), pose=poses)  # fmt: skip
    for k in range(n):
        one = CTC()(0.0, theta[k], theta_dot[k], np.zeros(3), np.zeros(3), theta[k] + 0.01,
                    np.zeros(3), np.zeros(3), pose=poses[k])  # fmt: skip
        assert np.array_equal(one, batch[k])


def _joint_error(dt: float, controller, duration: float = 2.0) -> float:
    res = run_closed_loop(None, controller, disturbance="none", duration=duration, dt=dt,
                          start="reference")  # fmt: skip
    return rms(res["joint_error"])


def test_exact_model_leaves_only_the_zero_order_hold():
    ctc_1ms = _joint_error(1e-3, CTC())
    pid_1ms = _joint_error(1e-3, PID())
    assert ctc_1ms < pid_1ms / 100.0, (ctc_1ms, pid_1ms)
    # the hold's error is first order in dt: half the step, half the error (within 10 %)
    ctc_half = _joint_error(0.5e-3, CTC())
    assert ctc_half / ctc_1ms == pytest.approx(0.5, rel=0.1), (ctc_half, ctc_1ms)


def test_model_error_shows():
    """A nominal platform 10 % heavier than the simulated one: the joint error is no longer
    the hold's alone (>10x the exact model's)."""
    exact = _joint_error(1e-3, CTC(), duration=1.0)
    heavy = _joint_error(1e-3, CTC(CTCConfig(nominal=HEAVY_PLATFORM)), duration=1.0)
    assert heavy > 10.0 * exact, (heavy, exact)


class _Offset:
    """A controller tracking theta_d + offset: the robot starts on theta_d, so the error
    ``theta_d + offset - theta`` starts at ``offset`` with zero rate."""

    def __init__(self, controller, offset) -> None:
        self.controller, self.offset, self.num_robots = controller, np.asarray(offset), None

    def reset(self, mask=None):
        self.controller.reset(mask)

    def __call__(self, t, theta, theta_dot, theta_ddot, tau, theta_d, *rest, **kw):
        return self.controller(t, theta, theta_dot, theta_ddot, tau, theta_d + self.offset,
                               *rest, **kw)  # fmt: skip


@pytest.mark.parametrize("zeta", [1.0, 0.5])
def test_error_follows_designed_second_order_response(zeta):
    wn = 20.0
    e0 = np.array([0.02, -0.015, 0.01])
    res = run_closed_loop(None, _Offset(CTC(CTCConfig(wn, zeta)), e0), disturbance="none",
                          duration=0.4, start="reference")  # fmt: skip
    error = res["joint_error"] + e0  # (theta_d + e0) - theta
    t = res["t"]
    if zeta == 1.0:
        shape = (1.0 + wn * t) * np.exp(-wn * t)
    else:
        wd = wn * math.sqrt(1.0 - zeta**2)
        shape = np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    for tk in (0.02, 0.05, 0.1, 0.15, 0.2, 0.3):
        k = int(round(tk / 1e-3))
        # the hold lags the torque by dt/2 on average: ~omega_n dt / 2 = 1 % of e0 at most
        # (0.5-0.8 % measured, halving with dt); a 10 % error in zeta would show as 4.5 %
        np.testing.assert_allclose(error[k], e0 * shape[k], rtol=0, atol=0.015 * np.abs(e0).max())
    # and over the whole run (it decays to ~2 % of e0 at 0.4 s for zeta = 0.5)
    assert np.abs(error - e0 * shape[:, None]).max() < 0.015 * np.abs(e0).max()


def test_reset_mask_and_diagnostics():
    theta, theta_dot, poses, _ = random_states(RRR3Params(), seed=7, n=2)
    ctc = CTC(num_robots=2)
    ctc(0.0, theta, theta_dot, np.zeros(3), np.zeros(3), theta, theta_dot, np.ones(3), pose=poses)
    d = ctc.diagnostics()
    np.testing.assert_allclose(d["ctc_acceleration"], np.ones((2, 3)))  # e = e_dot = 0: v = ddot_d
    np.testing.assert_array_equal(d["ctc_pose"], poses)
    ctc.reset(np.array([True, False]))
    d = ctc.diagnostics()
    np.testing.assert_array_equal(d["ctc_acceleration"], [[0, 0, 0], [1, 1, 1]])


def test_singular_model_raises():
    """Elbow B_1 on the platform joint C_1 (u_1 = 0): the parallel Jacobian has a zero row,
    the model is singular there, the object raises SingularityError instead of a torque."""
    p = RRR3Params()
    pose = np.array([0.8, 0.0, -p.platform_angles[0]])  # C_1 = P - l3 e(phi + a_1) = (0.4, 0)
    theta = np.array([0.0, 2.0, -2.0])  # B_1 = (l1, 0) = C_1
    with pytest.raises(SingularityError, match="robot 0"):
        CTC()(0.0, theta, np.zeros(3), np.zeros(3), np.zeros(3), theta, np.zeros(3),
              np.zeros(3), pose=pose)  # fmt: skip


def test_bad_input():
    with pytest.raises(InvalidParameterError, match="natural_frequency"):
        CTCConfig(natural_frequency=0.0)
    with pytest.raises(InvalidParameterError, match="damping_ratio"):
        CTCConfig(damping_ratio=float("nan"))
    with pytest.raises(InvalidParameterError, match="nominal"):
        CTCConfig(nominal="paper")
    with pytest.raises(InvalidParameterError, match="config must be a CTCConfig"):
        CTC({"natural_frequency": 20.0})
    with pytest.raises(InvalidParameterError, match="assembly_guess"):
        CTC(assembly_guess=(0.5, 0.3))
    with pytest.raises(InvalidInputError, match="pose"):
        CTC()(0.0, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3),
              np.zeros(3), np.zeros(3), pose=np.zeros(2))  # fmt: skip
