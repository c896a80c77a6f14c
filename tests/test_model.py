"""The non-allocating model of :mod:`rrr3_gym._model` (what computed torque inverts) against
the independent maximal-coordinates reference and the readable, allocating NOC form."""

from __future__ import annotations

import numpy as np
import pytest
import reference_dynamics as ref
from conftest import random_states

from rrr3_gym import RRR3Params
from rrr3_gym import _kernels as K
from rrr3_gym._model import mass_bias

GRAVITY = {"no_gravity": (0.0, 0.0), "in_plane_gravity": (0.3, -9.81)}


def _relative(actual, expected) -> float:
    return float(np.linalg.norm(np.asarray(actual) - expected) / np.linalg.norm(expected))


def _model(p: RRR3Params, theta, theta_dot, pose, offset: int = 0):
    """(M (3, 3), h (3,), status) from mass_bias, the parameters at ``offset`` of a longer
    vector (as a law's configuration holds them)."""
    v = np.concatenate([np.full(offset, np.nan), p.packed(), [np.nan]])
    out = mass_bias(v, offset, tuple(theta), tuple(theta_dot), tuple(pose))
    M00, M01, M02, M11, M12, M22, h0, h1, h2, status = out
    M = np.array([[M00, M01, M02], [M01, M11, M12], [M02, M12, M22]])
    return M, np.array([h0, h1, h2]), status


@pytest.mark.parametrize("gravity", GRAVITY.values(), ids=GRAVITY.keys())
def test_mass_matrix_and_bias_match_the_independent_reference(gravity):
    p = RRR3Params().replace(gravity=gravity)
    theta, theta_dot, poses, _ = random_states(p, seed=21, n=12)
    worst_m = worst_h = 0.0
    for k in range(len(theta)):
        M, h, status = _model(p, theta[k], theta_dot[k], poses[k])
        assert status == K.STATUS_OK
        worst_m = max(worst_m, _relative(M, ref.reference_mass_matrix(p, theta[k], poses[k])))
        worst_h = max(
            worst_h, _relative(h, ref.reference_bias(p, theta[k], theta_dot[k], poses[k]))
        )
    assert worst_m <= 1e-12 and worst_h <= 1e-12, (worst_m, worst_h)


@pytest.mark.parametrize("gravity", GRAVITY.values(), ids=GRAVITY.keys())
def test_mass_matrix_and_bias_match_the_allocating_readable_form(gravity):
    p = RRR3Params().replace(gravity=gravity, masses=RRR3Params().masses * np.linspace(0.8, 1.4, 7))
    theta, theta_dot, poses, _ = random_states(p, seed=22, n=20, rate=4.0)
    M1, C1, G1, J = np.empty((3, 3)), np.empty((3, 3)), np.empty(3), np.empty((3, 3))
    for k in range(len(theta)):
        M, h, status = _model(p, theta[k], theta_dot[k], poses[k], offset=5)
        assert status == K.STATUS_OK
        parallel, _ = K.dynamics_one(p.packed(), theta[k], theta_dot[k], poses[k], M1, C1, G1, J)
        assert parallel > 0.0
        assert _relative(M, M1) <= 1e-13
        assert _relative(h, C1 @ theta_dot[k] + G1) <= 1e-12
        # the parameters' place in the vector does not matter, bit for bit
        M0, h0, _ = _model(p, theta[k], theta_dot[k], poses[k], offset=0)
        assert np.array_equal(M, M0) and np.array_equal(h, h0)


def test_the_plant_accelerates_by_the_same_model():
    """accel_fast (the plant's RK4 stage) gives theta_ddot = M^-1 (tau - h) of this M, h."""
    p = RRR3Params()
    theta, theta_dot, poses, tau = random_states(p, seed=23, n=5)
    out, J = np.empty(3), np.empty((3, 3))
    for k in range(len(theta)):
        M, h, _ = _model(p, theta[k], theta_dot[k], poses[k])
        assert K.accel_fast(p.packed(), theta[k], theta_dot[k], poses[k], tau[k], out, J) == 0
        np.testing.assert_allclose(M @ out + h, tau[k], rtol=0, atol=1e-12)


def test_singular_configuration_is_flagged():
    """Elbow B_1 on the platform joint C_1 (u_1 = 0): the parallel Jacobian loses rank."""
    p = RRR3Params()
    pose = np.array([0.8, 0.0, -p.platform_angles[0]])  # C_1 = (0.4, 0) = B_1 at theta_1 = 0
    _, _, status = _model(p, np.array([0.0, 2.0, -2.0]), np.zeros(3), pose)
    assert status == K.STATUS_SINGULAR
