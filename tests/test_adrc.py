"""ADRC: the compiled law against its numpy oracle (matrix form, Ackermann gains), the
discrete observer's poles, the sampled loop's stability and the estimate of the total
disturbance on the paper's scenario."""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference_controllers import ReferenceADRC, current_eso_gain

from controllers import PID
from controllers.adrc import (
    ADRC,
    START_INERTIA,
    ADRCConfig,
    loop_spectral_radius,
    observer_gains,
)
from rrr3_gym import RRR3Params
from rrr3_gym.closed_loop import joint_reference, run_closed_loop
from rrr3_gym.dynamics import joint_space_dynamics
from rrr3_gym.errors import InvalidInputError, InvalidParameterError

PHI = lambda h: np.array([[1.0, h, h * h / 2], [0.0, 1.0, h], [0.0, 0.0, 1.0]])  # noqa: E731


def rms(x, axis=None):
    return np.sqrt(np.mean(np.square(x), axis=axis))


@pytest.mark.parametrize(("omega_o", "h"), [(100.0, 1e-3), (300.0, 1e-3), (100.0, 5e-3)])
def test_observer_gains_place_the_poles(omega_o, h):
    gain = np.array(observer_gains(omega_o, h))
    # independent: the characteristic polynomial of (I - L H) Phi is (z - exp(-omega_o h))^3
    error_map = (np.eye(3) - np.outer(gain, [1.0, 0.0, 0.0])) @ PHI(h)
    beta = math.exp(-omega_o * h)
    np.testing.assert_allclose(np.poly(error_map), np.poly([beta] * 3), rtol=0, atol=1e-12)
    np.testing.assert_allclose(gain, current_eso_gain(omega_o, h), rtol=1e-9)
    # to first order in h, the continuous gains h (3 w, 3 w^2, w^3)
    if omega_o * h <= 0.1:
        continuous = h * np.array([3 * omega_o, 3 * omega_o**2, omega_o**3])
        np.testing.assert_allclose(gain, continuous, rtol=2 * omega_o * h)


def test_matches_oracle_on_a_measurement_sequence():
    rng = np.random.default_rng(11)
    config = ADRCConfig(controller_bandwidth=25.0, observer_bandwidth=150.0,
                        inertia=(0.9, 0.7, 1.1))  # fmt: skip
    adrc, oracle = ADRC(config), ReferenceADRC(25.0, 150.0, (0.9, 0.7, 1.1))
    theta = np.array([2.1, -2.05, 3.1])
    t = 0.0
    for k in range(300):
        theta_dot = rng.uniform(-1.0, 1.0, 3)
        tau = rng.uniform(-20.0, 20.0, 3)
        reference = rng.uniform(-0.01, 0.01, (3, 3)) + [theta, np.zeros(3), np.zeros(3)]
        got = adrc(t, theta, theta_dot, np.zeros(3), tau, *reference)
        want = oracle(t, theta, theta_dot, tau, *reference)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-7, err_msg=f"sample {k}")
        theta = theta + 1e-3 * theta_dot
        if k == 150:
            theta[2] -= 2.0 * np.pi  # a measurement on another turn: the innovation is wrapped
        t += 1e-3 if k % 50 else 2e-3  # an uneven step now and then: gains from each h
    np.testing.assert_allclose(adrc.diagnostics()["adrc_theta"], oracle.z[:, 0], rtol=1e-12)


def test_first_call_initialises_and_reset_mask():
    adrc = ADRC(num_robots=2)
    theta, theta_dot = np.array([[0.1, 0.2, 0.3], [1.0, 2.0, 3.0]]), np.ones((2, 3))
    tau = adrc(0.0, theta, theta_dot, np.zeros(3), np.full(3, 5.0), theta, theta_dot, np.zeros(3))
    d = adrc.diagnostics()
    np.testing.assert_array_equal(d["adrc_theta"], theta)
    np.testing.assert_array_equal(d["adrc_theta_dot"], theta_dot)
    np.testing.assert_array_equal(d["adrc_disturbance"], np.zeros((2, 3)))
    np.testing.assert_array_equal(tau, np.zeros((2, 3)))  # on the reference, f^ = 0
    adrc(1e-3, theta + 0.01, theta_dot, np.zeros(3), np.full(3, 5.0), theta, theta_dot, np.zeros(3))
    assert np.all(adrc.diagnostics()["adrc_disturbance"] != 0.0)  # the innovation moved f^
    adrc.reset(np.array([False, True]))
    adrc(2e-3, theta + 0.02, theta_dot, np.zeros(3), np.zeros(3), theta, theta_dot, np.zeros(3))
    d = adrc.diagnostics()
    np.testing.assert_array_equal(d["adrc_theta"][1], theta[1] + 0.02)  # re-initialised
    np.testing.assert_array_equal(d["adrc_disturbance"][1], np.zeros(3))
    assert np.all(d["adrc_disturbance"][0] != 0.0)  # robot 0 kept running


def test_time_going_backwards_is_an_error():
    adrc = ADRC()
    z = np.zeros(3)
    adrc(1.0, z, z, z, z, z, z, z)
    with pytest.raises(InvalidInputError, match="backwards"):
        adrc(0.5, z, z, z, z, z, z, z)


def test_start_inertia_is_diag_m_at_the_paper_start():
    p = RRR3Params()
    pose, theta, theta_dot, _ = joint_reference(p, "paper", 0.0)
    mass = joint_space_dynamics(p, theta, np.zeros(3), pose)[0]
    np.testing.assert_allclose(START_INERTIA, np.diagonal(mass), atol=0.005)


def test_loop_spectral_radius():
    config = ADRCConfig()
    h, wc, wo = 1e-3, config.controller_bandwidth, config.observer_bandwidth
    # exact b0: separation, eigenvalues of the PD loop on the true state and of the observer
    pd = np.array([[1 - h * h / 2 * wc**2, h - h * h / 2 * 2 * wc], [-h * wc**2, 1 - h * 2 * wc]])
    expected = max(np.abs(np.linalg.eigvals(pd)).max(), math.exp(-wo * h))
    exact = loop_spectral_radius(config, np.diag(START_INERTIA), h)
    assert exact == pytest.approx(expected, rel=1e-6)
    # the module docstring's range of b / b0 = r on a decoupled plant: stable in (0.17, 5.1)
    for r, stable in ((0.1, False), (0.2, True), (1.0, True), (4.5, True), (6.0, False)):
        rho = loop_spectral_radius(config, np.diag(START_INERTIA) / r, h)
        assert (rho < 1.0) == stable, (r, rho)
    # along the paper's path: stable with the default IN, not with AFC's crude 0.16 kg m^2
    p = RRR3Params()
    pose, theta, theta_dot, _ = joint_reference(p, "paper", np.linspace(0.0, 5.0, 26))
    mass = joint_space_dynamics(p, theta, theta_dot, pose)[0]
    assert loop_spectral_radius(config, mass, h).max() < 1.0
    crude = ADRCConfig(inertia=0.16)
    assert loop_spectral_radius(crude, mass, h).max() > 1.0


def test_extended_state_tracks_the_total_disturbance():
    """Paper's scenario (15 sin t Nm on each joint, from rest): after 0.2 s the RMS error
    of f^ against the true f = theta_ddot - b0 u (theta_ddot of the simulator under the
    torque u applied over the step) is below 10 % of f's RMS, per joint."""
    adrc = ADRC()
    res = run_closed_loop(None, adrc, duration=2.0)
    b0 = 1.0 / np.asarray(START_INERTIA)
    applied = np.vstack([np.zeros(3), res["tau"][:-1]])  # theta_ddot_k is measured under u_{k-1}
    f = res["theta_ddot"] - b0 * applied
    late = res["t"] >= 0.2
    error = res["adrc_disturbance"][late] - f[late]
    ratio = rms(error, axis=0) / rms(f[late], axis=0)
    assert np.all(ratio < 0.10), ratio
    assert np.all(rms(f[late], axis=0) > 1.0)  # a disturbance worth estimating [rad/s^2]
    # and, cancelled, it leaves a fraction of PID's joint error on the same run
    pid = run_closed_loop(None, PID(), duration=2.0)
    assert rms(res["joint_error"]) < 0.1 * rms(pid["joint_error"])


def test_bad_input():
    with pytest.raises(InvalidParameterError, match="observer_bandwidth"):
        ADRCConfig(observer_bandwidth=-1.0)
    with pytest.raises(InvalidParameterError, match="controller_bandwidth"):
        ADRCConfig(controller_bandwidth=True)
    with pytest.raises(InvalidParameterError, match="inertia"):
        ADRCConfig(inertia=(1.0, 0.0, 1.0))
    with pytest.raises(InvalidParameterError, match="inertia"):
        ADRCConfig(inertia=(1.0, 1.0))
    with pytest.raises(InvalidInputError, match="theta"):
        ADRC()(0.0, np.zeros(4), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3),
               np.zeros(3), np.zeros(3))  # fmt: skip
    with pytest.raises(InvalidInputError, match="mass_matrix"):
        loop_spectral_radius(ADRCConfig(), np.zeros((3, 3)))
