"""Kinematics: IK/FK round trips, every assembly mode, Jacobians against finite differences."""

import numpy as np
import pytest
from conftest import PATH_POSE, random_poses

from rrr3_gym import InvalidInputError, RRR3Params, SingularityError, UnreachablePoseError
from rrr3_gym import _kernels as K
from rrr3_gym.kinematics import (
    forward_kinematics,
    forward_kinematics_all,
    inverse_kinematics,
    leg_points,
    passive_joint_angles,
    platform_jacobian,
    singularity_measures,
)


def closure_residual(p, theta, pose):
    elbow, joint = leg_points(p, theta, pose)
    return np.abs(np.linalg.norm(joint - elbow, axis=-1) - p.l2).max()


def test_ik_matches_the_appendix_formula(paper_params):
    """Eqs. A.1-A.8 written out for leg 1 at the path start."""
    p = paper_params
    x, y, phi = PATH_POSE
    x2 = x - p.l3 * np.cos(phi + np.pi / 6)
    y2 = y - p.l3 * np.sin(phi + np.pi / 6)
    psi = np.arccos((p.l1**2 - p.l2**2 + x2**2 + y2**2) / (2 * p.l1 * np.hypot(x2, y2)))
    assert inverse_kinematics(p, PATH_POSE)[0] == pytest.approx(np.arctan2(y2, x2) + psi, abs=1e-14)
    assert closure_residual(p, inverse_kinematics(p, PATH_POSE), PATH_POSE) < 1e-15


def test_ik_fk_round_trip_over_the_workspace(paper_params):
    rng = np.random.default_rng(1)
    poses = random_poses(rng, 40)
    theta = inverse_kinematics(paper_params, poses)
    guess = poses + rng.uniform(-0.01, 0.01, poses.shape)
    back = forward_kinematics(paper_params, theta, guess)
    np.testing.assert_allclose(back, poses, atol=1e-12)
    np.testing.assert_allclose(inverse_kinematics(paper_params, back), theta, atol=1e-12)
    assert closure_residual(paper_params, theta, back) < 1e-13


def test_forward_kinematics_is_batched(paper_params):
    rng = np.random.default_rng(2)
    poses = random_poses(rng, 6).reshape(2, 3, 3)
    theta = inverse_kinematics(paper_params, poses)
    assert theta.shape == (2, 3, 3)
    out = forward_kinematics(paper_params, theta, poses)
    assert out.shape == (2, 3, 3)
    np.testing.assert_array_equal(
        out[1, 2], forward_kinematics(paper_params, theta[1, 2], poses[1, 2])
    )


def _multistart_modes(p, theta, rng, n=3000):
    """Every assembly mode found by Newton from many random starting poses (brute force)."""
    pk = p.packed()
    found = []
    for guess in np.column_stack(
        [rng.uniform(-0.5, 1.5, n), rng.uniform(-0.5, 1.4, n), rng.uniform(-np.pi, np.pi, n)]
    ):
        out = np.empty(3)
        if K.fk_newton(pk, theta, guess, out, 1e9) == K.STATUS_OK:
            out[2] = np.remainder(out[2] + np.pi, 2 * np.pi) - np.pi
            if not any(np.allclose(out, q, atol=1e-7) for q in found):
                found.append(out)
    return np.array(found)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_forward_kinematics_all_finds_every_mode(paper_params, seed):
    rng = np.random.default_rng(seed)
    pose = random_poses(rng, 1)[0]
    theta = inverse_kinematics(paper_params, pose)
    modes = forward_kinematics_all(paper_params, theta)
    assert 1 <= len(modes) <= 6
    assert np.min(np.linalg.norm(modes - pose, axis=1)) < 1e-10  # the known assembly
    for q in modes:
        assert closure_residual(paper_params, theta, q) < 1e-12
    brute = _multistart_modes(paper_params, theta, rng)
    assert len(brute) == len(modes)
    for q in brute:
        assert np.min(np.linalg.norm(modes - q, axis=1)) < 1e-7


def test_forward_kinematics_all_reaches_six_modes():
    """A design and joint angles with six real assembly modes (Gosselin and Angeles'
    maximum; found by a seeded random search), checked against brute-force multistart."""
    p = RRR3Params(l1=0.6494090524482928, l2=0.583380202050007, l3=0.37378658009226573)
    theta = np.array([1.67080653, 2.6095574, -2.34109594])
    modes = forward_kinematics_all(p, theta)
    assert len(modes) == 6
    brute = _multistart_modes(p, theta, np.random.default_rng(5), n=4000)
    assert len(brute) == 6
    for q in brute:
        assert np.min(np.linalg.norm(modes - q, axis=1)) < 1e-7


def test_forward_kinematics_picks_the_mode_nearest_the_guess(paper_params):
    theta = inverse_kinematics(paper_params, PATH_POSE)
    modes = forward_kinematics_all(paper_params, theta)
    for q in modes:
        np.testing.assert_allclose(forward_kinematics(paper_params, theta, q + 1e-3), q, atol=1e-12)


def test_platform_jacobian_against_finite_differences(paper_params):
    rng = np.random.default_rng(3)
    poses = random_poses(rng, 10)
    theta = inverse_kinematics(paper_params, poses)
    J = platform_jacobian(paper_params, theta, poses)
    h = 1e-6
    for k in range(len(poses)):
        for j in range(3):
            e = np.zeros(3)
            e[j] = h
            plus = forward_kinematics(paper_params, theta[k] + e, poses[k])
            minus = forward_kinematics(paper_params, theta[k] - e, poses[k])
            np.testing.assert_allclose(J[k, :, j], (plus - minus) / (2 * h), atol=1e-7)


def test_passive_joint_angles_rebuild_the_chain(paper_params):
    theta = inverse_kinematics(paper_params, PATH_POSE)
    q = passive_joint_angles(paper_params, theta, PATH_POSE)
    elbow, joint = leg_points(paper_params, theta, PATH_POSE)
    beta = theta + q[:3]
    rebuilt = elbow + paper_params.l2 * np.column_stack([np.cos(beta), np.sin(beta)])
    np.testing.assert_allclose(rebuilt, joint, atol=1e-14)
    np.testing.assert_allclose(np.angle(np.exp(1j * (beta + q[3:]))), PATH_POSE[2], atol=1e-14)


def test_singularity_measures_along_the_paper_path(paper_params):
    """Over the path sigma_min/sigma_max of A stays >= 0.54 and the serial measure
    >= 0.81 (figures measured independently of this code)."""
    t = np.linspace(0, 5, 2001)
    poses = np.column_stack(
        [0.6 - 0.1 * np.cos(0.4 * np.pi * t), 0.3 - 0.1 * np.sin(2 * np.pi * t), -np.pi / 2 + 0 * t]
    )
    par, ser = singularity_measures(paper_params, inverse_kinematics(paper_params, poses), poses)
    assert 0.53 < par.min() < 0.55
    assert 0.80 < ser.min() < 0.82


def test_serial_singularity_is_measured(paper_params):
    # Leg 1 fully stretched: |C_1 - O_1| = l1 + l2 (serial singularity).
    pose = np.array([0.0, 0.0, -np.pi / 2])
    direction = np.array([np.cos(0.7), np.sin(0.7)])
    c1_offset = -paper_params.l3 * np.array([np.cos(-np.pi / 3), np.sin(-np.pi / 3)])
    pose[:2] = direction * (paper_params.l1 + paper_params.l2) - c1_offset
    theta = np.array([0.7, 0.0, 0.0])
    par, ser = singularity_measures(paper_params, theta, pose)
    assert ser < 1e-12


@pytest.mark.parametrize(
    ("call", "error", "message"),
    [
        (
            lambda p: inverse_kinematics(p, [0.5, 0.3]),
            InvalidInputError,
            r"pose must have shape \(\.\.\., 3\)",
        ),
        (
            lambda p: inverse_kinematics(p, [0.5, np.nan, 0.0]),
            InvalidInputError,
            "pose must be finite",
        ),
        (lambda p: inverse_kinematics(p, [3.0, 3.0, 0.0]), UnreachablePoseError, "unreachable"),
        (lambda p: inverse_kinematics(None, PATH_POSE), ValueError, "p must be an RRR3Params"),
        (
            lambda p: forward_kinematics(p, [0, 0, 0], [0.5, 0.3]),
            InvalidInputError,
            "guess must have shape",
        ),
        (
            lambda p: forward_kinematics(p, [np.inf, 0, 0], PATH_POSE),
            InvalidInputError,
            "theta must be finite",
        ),
        (
            lambda p: forward_kinematics_all(p, np.zeros((2, 3))),
            InvalidInputError,
            r"theta must have shape \(3,\)",
        ),
        (
            lambda p: platform_jacobian(p, "abc", PATH_POSE),
            InvalidInputError,
            "theta must be a float array",
        ),
        (
            lambda p: leg_points(p, np.zeros((2, 3)), np.zeros((3, 3))),
            InvalidInputError,
            "do not broadcast",
        ),
    ],
)
def test_bad_input_is_named(paper_params, call, error, message):
    with pytest.raises(error, match=message):
        call(paper_params)


def test_forward_kinematics_without_assembly_raises(paper_params):
    # Short distal links and elbows pointing away from each other: |B_1 - B_2| = 1.57 m is
    # more than 2 l2 + |C_1 - C_2| = 1.19 m, so no platform pose closes the loops.
    p = paper_params.replace(l2=0.25)
    with pytest.raises(ValueError, match="admits no assembly"):
        forward_kinematics(p, [5 * np.pi / 4, -np.pi / 4, np.pi / 2], PATH_POSE)


def singular_robot(p):
    """A robot and configuration on a parallel (type II) singularity: every distal link
    points at the platform centre, so the moment column of A vanishes. The base is placed
    so that the legs close with the given joint angles."""
    pose = np.array([0.5, 0.3, -np.pi / 2])
    theta = np.array([2.0, -1.0, 0.3])
    ang = pose[2] + p.platform_angles
    radial = -np.column_stack([np.cos(ang), np.sin(ang)])
    joint = pose[:2] + p.l3 * radial
    elbow = joint + p.l2 * radial
    base = elbow - p.l1 * np.column_stack([np.cos(theta), np.sin(theta)])
    return p.replace(base=base), theta, pose


def test_parallel_singularity_is_detected_and_raises(paper_params):
    from rrr3_gym.dynamics import forward_dynamics

    p, theta, pose = singular_robot(paper_params)
    par, _ = singularity_measures(p, theta, pose)
    assert par < 1e-12
    with pytest.raises(SingularityError, match="parallel singularity"):
        platform_jacobian(p, theta, pose)
    with pytest.raises(SingularityError, match="singular configuration"):
        forward_dynamics(p, theta, np.zeros(3), np.zeros(3), pose)
