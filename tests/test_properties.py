"""Property-based checks (hypothesis) over the reachable workspace, bounded for CI speed."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rrr3_gym import RRR3Params
from rrr3_gym.dynamics import joint_space_dynamics
from rrr3_gym.kinematics import (
    forward_kinematics,
    inverse_kinematics,
    leg_points,
    platform_jacobian,
    singularity_measures,
)

P = RRR3Params()
SETTINGS = settings(max_examples=60, deadline=None, derandomize=True)

# The workspace around the paper's path where every pose is reachable and both
# singularity measures stay >= 0.3 (see tests/conftest.py).
poses = st.tuples(
    st.floats(0.48, 0.72), st.floats(0.18, 0.42), st.floats(-np.pi / 2 - 0.2, -np.pi / 2 + 0.2)
).map(np.array)
rates = st.tuples(*[st.floats(-3.0, 3.0)] * 3).map(np.array)


@SETTINGS
@given(poses)
def test_ik_closes_every_loop_and_fk_inverts_it(pose):
    theta = inverse_kinematics(P, pose)
    elbow, joint = leg_points(P, theta, pose)
    np.testing.assert_allclose(np.linalg.norm(joint - elbow, axis=-1), P.l2, atol=1e-13)
    np.testing.assert_allclose(forward_kinematics(P, theta, pose + 0.005), pose, atol=1e-12)


@SETTINGS
@given(poses, rates)
def test_jacobian_maps_joint_rates_to_the_pose_rate(pose, theta_dot):
    theta = inverse_kinematics(P, pose)
    J = platform_jacobian(P, theta, pose)
    h = 1e-6
    plus = forward_kinematics(P, theta + h * theta_dot, pose)
    minus = forward_kinematics(P, theta - h * theta_dot, pose)
    np.testing.assert_allclose(J @ theta_dot, (plus - minus) / (2 * h), atol=1e-6)
    # And IK's differential inverts it: the closure rates vanish for J theta_dot.
    twist = J @ theta_dot
    back = (inverse_kinematics(P, pose + h * twist) - inverse_kinematics(P, pose - h * twist)) / (
        2 * h
    )
    np.testing.assert_allclose(back, theta_dot, atol=1e-6)


@SETTINGS
@given(poses, rates)
def test_mass_matrix_is_symmetric_positive_definite(pose, theta_dot):
    theta = inverse_kinematics(P, pose)
    M, C, _ = joint_space_dynamics(P, theta, theta_dot, pose)
    np.testing.assert_allclose(M, M.T, atol=1e-14)
    assert np.linalg.eigvalsh(M).min() > 0.0
    # Kinetic energy is at least that of the three proximal links alone.
    prox = (P.inertias[:3] + P.masses[:3] * (P.l1 / 2) ** 2) @ theta_dot**2 / 2
    assert 0.5 * theta_dot @ M @ theta_dot >= prox - 1e-12
    par, ser = singularity_measures(P, theta, pose)
    assert par >= 0.3 and ser >= 0.3
