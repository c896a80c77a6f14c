"""NOC dynamics: the fast kernel against the readable form, energy and batching.

The independent cross-check (maximal coordinates with Lagrange multipliers) is in
test_dynamics_crosscheck.py; here the two NOC forms are held equal to each other."""

import numpy as np
import pytest
from conftest import PATH_POSE, random_states

from rrr3_gym import InvalidInputError, RRR3Params, SingularityError
from rrr3_gym import _kernels as K
from rrr3_gym.dynamics import (
    forward_dynamics,
    joint_space_dynamics,
    kinetic_energy,
    noc_matrices,
    potential_energy,
)
from rrr3_gym.kinematics import inverse_kinematics, platform_jacobian


def test_mass_matrix_at_the_path_start_matches_the_tabulated_value(paper_params):
    # tabulated for this robot outside this code; MuJoCo's model gives it too
    # (tests/test_mujoco_crosscheck.py)
    theta = inverse_kinematics(paper_params, PATH_POSE)
    M, C, G = joint_space_dynamics(paper_params, theta, np.zeros(3), PATH_POSE)
    expected = [[0.967, -0.320, -0.300], [-0.320, 0.963, -0.297], [-0.300, -0.297, 0.944]]
    np.testing.assert_allclose(M, expected, atol=6e-4)
    np.testing.assert_array_equal(C, 0.0)  # C is linear in the rates
    np.testing.assert_array_equal(G, 0.0)  # gravity normal to the plane by default


@pytest.mark.parametrize("gravity", [(0.0, 0.0), (0.5, -9.81)])
def test_fast_kernel_equals_the_readable_form(paper_params, gravity):
    """accel_fast (hot path, no T_dot matrix) against M, C, G from T and T_dot (Eqs. 5-8)."""
    p = paper_params.replace(gravity=gravity)
    theta, theta_dot, poses, tau = random_states(p, seed=4, n=50)
    M, C, G = joint_space_dynamics(p, theta, theta_dot, poses)
    readable = np.linalg.solve(M, (tau - np.einsum("nij,nj->ni", C, theta_dot) - G)[..., None])[
        ..., 0
    ]
    fast = forward_dynamics(p, theta, theta_dot, tau, poses)
    scale = np.abs(readable).max(axis=1, keepdims=True)
    assert np.max(np.abs(fast - readable) / scale) < 1e-12
    J = np.empty((3, 3))
    out = np.empty(3)
    for k in range(5):
        assert K.accel_fast(p.packed(), theta[k], theta_dot[k], poses[k], tau[k], out, J) == 0
        np.testing.assert_allclose(J, platform_jacobian(p, theta[k], poses[k]), rtol=0, atol=1e-14)


def test_noc_matrix_gives_the_body_twists(paper_params):
    """T theta_dot is the stacked twist; the platform rows equal J theta_dot, and T_dot
    theta_dot is the time derivative of T along the motion (central difference)."""
    p = paper_params
    theta, theta_dot, poses, _ = random_states(p, seed=5, n=3)
    from rrr3_gym.kinematics import forward_kinematics

    T, Td = noc_matrices(p, theta, theta_dot, poses)
    J = platform_jacobian(p, theta, poses)
    np.testing.assert_allclose(T[:, 18], J[:, 2], atol=1e-15)
    np.testing.assert_allclose(T[:, 19:21], J[:, :2], atol=1e-15)
    h = 1e-6
    for k in range(3):
        th_p, th_m = theta[k] + h * theta_dot[k], theta[k] - h * theta_dot[k]
        Tp, _ = noc_matrices(p, th_p, theta_dot[k], forward_kinematics(p, th_p, poses[k]))
        Tm, _ = noc_matrices(p, th_m, theta_dot[k], forward_kinematics(p, th_m, poses[k]))
        np.testing.assert_allclose(Td[k], (Tp - Tm) / (2 * h), atol=1e-7)


def test_batched_equals_single(paper_params):
    theta, theta_dot, poses, tau = random_states(paper_params, seed=6, n=8)
    batch = forward_dynamics(
        paper_params,
        theta.reshape(2, 4, 3),
        theta_dot.reshape(2, 4, 3),
        tau.reshape(2, 4, 3),
        poses.reshape(2, 4, 3),
    )
    assert batch.shape == (2, 4, 3)
    for k in range(8):
        single = forward_dynamics(paper_params, theta[k], theta_dot[k], tau[k], poses[k])
        np.testing.assert_array_equal(batch.reshape(8, 3)[k], single)
    M, C, G = joint_space_dynamics(paper_params, theta, theta_dot, poses)
    assert M.shape == (8, 3, 3) and C.shape == (8, 3, 3) and G.shape == (8, 3)


def test_energy_is_kinetic_plus_potential(paper_params):
    p = paper_params.replace(gravity=(0.0, -9.81))
    theta, theta_dot, poses, _ = random_states(p, seed=7, n=4)
    M, _, _ = joint_space_dynamics(p, theta, theta_dot, poses)
    np.testing.assert_allclose(
        kinetic_energy(p, theta, theta_dot, poses),
        0.5 * np.einsum("ni,nij,nj->n", theta_dot, M, theta_dot),
    )
    # Raising the whole robot by 1 m in the gravity field adds m_total g of potential energy.
    lifted = p.replace(base=p.base + [0.0, 1.0])
    dv = potential_energy(lifted, theta, poses + [0, 1, 0]) - potential_energy(p, theta, poses)
    np.testing.assert_allclose(dv, p.masses.sum() * 9.81)


def test_bad_input(paper_params):
    theta = inverse_kinematics(paper_params, PATH_POSE)
    with pytest.raises(InvalidInputError, match=r"theta_dot must have shape \(\.\.\., 3\)"):
        forward_dynamics(paper_params, theta, np.zeros(2), np.zeros(3), PATH_POSE)
    with pytest.raises(InvalidInputError, match="tau must be finite"):
        forward_dynamics(paper_params, theta, np.zeros(3), [0, np.nan, 0], PATH_POSE)
    with pytest.raises(InvalidInputError, match="pose must be finite"):
        joint_space_dynamics(paper_params, theta, np.zeros(3), [np.inf, 0, 0])
    with pytest.raises(ValueError, match="p must be an RRR3Params"):
        joint_space_dynamics({"l1": 0.4}, theta, np.zeros(3), PATH_POSE)


def test_serial_singularity_raises_in_forward_dynamics():
    # Leg 1 fully stretched (|B_1 - O_1| + |C_1 - B_1| = |C_1 - O_1|): the serial measure is 0.
    p = RRR3Params()
    pose = np.array([0.62, 0.30, -np.pi / 2])
    for _ in range(60):  # move P outwards along leg 1's direction until IK fails
        try:
            theta = inverse_kinematics(p, pose)
        except ValueError:
            break
        last = (theta, pose.copy())
        pose[:2] += 0.01 * np.array([np.cos(0.5), np.sin(0.5)])
    theta, pose = last
    # Refine towards the boundary by bisection on reachability.
    lo, hi = 0.0, 0.01
    base = pose.copy()
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        try:
            inverse_kinematics(p, base + [mid * np.cos(0.5), mid * np.sin(0.5), 0])
            lo = mid
        except ValueError:
            hi = mid
    pose = base + [lo * np.cos(0.5), lo * np.sin(0.5), 0]
    theta = inverse_kinematics(p, pose)
    with pytest.raises(SingularityError, match="serial measure"):
        forward_dynamics(p, theta, np.zeros(3), np.zeros(3), pose)
