"""Tests for rrr3_gym.trajectories: the paper's path, derivatives, reachability, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rrr3_gym import RRR3Params
from rrr3_gym import trajectories as TR
from rrr3_gym.errors import InvalidInputError

T = np.linspace(0.0, 10.0, 1001)
CONCRETE = [
    TR.Pulsating(),
    TR.Circle(),
    TR.Lissajous(),
    TR.Hold(),
    TR.Pulsating(
        centre=(0.55, 0.35), amplitude=(0.05, 0.02), angular_frequency=(1.0, 3.0), phi=-1.4
    ),
    TR.Circle(radius=0.05, period=2.0, phase=1.0),
    TR.Lissajous(ratio=(3, 2), phase=0.5, phi_amplitude=0.2, period=4.0),
]


def test_paper_path_eqs_14_15():
    pose = TR.make_trajectory("paper").pose(T)
    np.testing.assert_allclose(pose[:, 0], 0.6 - 0.1 * np.cos(0.4 * np.pi * T), atol=1e-15)
    np.testing.assert_allclose(pose[:, 1], 0.3 - 0.1 * np.sin(2.0 * np.pi * T), atol=1e-15)
    np.testing.assert_array_equal(pose[:, 2], -np.pi / 2)
    assert TR.make_trajectory("pulsating") is TR.PAPER
    assert TR.PAPER.period == pytest.approx(5.0)
    # closed path that repeats after 5 s
    np.testing.assert_allclose(TR.PAPER.pose(T + 5.0), pose, atol=1e-12)
    np.testing.assert_allclose(TR.PAPER.pose(0.0), [0.5, 0.3, -np.pi / 2])


@pytest.mark.parametrize("traj", CONCRETE, ids=repr)
def test_derivatives_match_finite_differences(traj):
    h = 1e-5
    t = np.linspace(0.0, 7.0, 71)
    fd_vel = (traj.pose(t + h) - traj.pose(t - h)) / (2 * h)
    fd_acc = (traj.velocity(t + h) - traj.velocity(t - h)) / (2 * h)
    np.testing.assert_allclose(traj.velocity(t), fd_vel, atol=1e-7)
    np.testing.assert_allclose(traj.acceleration(t), fd_acc, atol=1e-6)


@pytest.mark.parametrize("traj", CONCRETE, ids=repr)
def test_shapes_and_period(traj):
    for method in (traj.pose, traj.velocity, traj.acceleration):
        assert method(0.3).shape == (3,)
        assert method(0.3).dtype == np.float64
        assert method(np.zeros((4, 2))).shape == (4, 2, 3)
        np.testing.assert_array_equal(method(np.array([0.1, 0.3]))[1], method(0.3))
    if traj.period is not None:
        np.testing.assert_allclose(traj.pose(T + traj.period), traj.pose(T), atol=1e-12)
        np.testing.assert_allclose(traj.velocity(T + traj.period), traj.velocity(T), atol=1e-10)


def test_periods():
    assert TR.Circle(period=3.0).period == 3.0
    assert TR.Lissajous(period=4.0).period == 4.0
    assert TR.Hold().period is None
    assert TR.Pulsating(
        angular_frequency=(2 * math.pi / 3, 2 * math.pi / 2)
    ).period == pytest.approx(6.0)
    assert TR.Pulsating(angular_frequency=(1.0, math.sqrt(2.0))).period is None


def _leg_geometry(p, pose):
    """Reaches r_i = |C_i - O_i| and the singularity measures of docs/model.md."""
    P, phi = pose[..., None, :2], pose[..., 2:3]
    a = phi + p.platform_angles
    C = P - p.l3 * np.stack([np.cos(a), np.sin(a)], -1)
    d = C - p.base
    r = np.linalg.norm(d, axis=-1)
    cos_psi = (p.l1**2 - p.l2**2 + r**2) / (2 * p.l1 * r)
    theta = np.arctan2(d[..., 1], d[..., 0]) + p.branch * np.arccos(np.clip(cos_psi, -1, 1))
    B = p.base + p.l1 * np.stack([np.cos(theta), np.sin(theta)], -1)
    E = np.array([[0.0, -1.0], [1.0, 0.0]])
    u = C - B
    A = np.concatenate([u, (np.einsum("...i,ij,...j->...", u, E, C - P) / p.l3)[..., None]], -1)
    s = np.linalg.svd(A, compute_uv=False)
    serial = np.abs(np.einsum("...i,ij,...j->...", u, E, B - p.base)) / (p.l1 * p.l2)
    return r, s[..., -1] / s[..., 0], serial


@pytest.mark.parametrize("name", TR.NAMES)
def test_named_trajectories_are_reachable_and_far_from_singularities(name):
    p = RRR3Params()
    pose = TR.make_trajectory(name).pose(np.linspace(0.0, 5.0, 2001))
    r, parallel, serial = _leg_geometry(p, pose)
    # documented margins (module docstring): 0.45 <= r <= 0.9 inside (0.2, 1.0)
    assert r.min() >= 0.45 and r.max() <= 0.9, (r.min(), r.max())
    assert parallel.min() >= 0.5, parallel.min()
    assert serial.min() >= 0.75, serial.min()
    assert np.all((pose[:, 0] >= 0.5 - 1e-12) & (pose[:, 0] <= 0.7 + 1e-12))
    assert np.all((pose[:, 1] >= 0.2 - 1e-12) & (pose[:, 1] <= 0.4 + 1e-12))


def test_paper_path_singularity_margins_are_the_documented_ones():
    # over the path sigma_min/sigma_max >= 0.54 and the serial measure >= 0.81, as
    # docs/model.md states (the margins that keep phi_d = -pi/2 away from both singularities)
    _, parallel, serial = _leg_geometry(RRR3Params(), TR.PAPER.pose(np.linspace(0, 5, 5001)))
    assert parallel.min() == pytest.approx(0.538, abs=2e-3)
    assert serial.min() == pytest.approx(0.809, abs=2e-3)


def test_figure_eight_moves_orientation():
    phi = TR.make_trajectory("figure_eight").pose(T)[:, 2]
    assert phi.max() - phi.min() == pytest.approx(0.2, abs=1e-3)


class _UserPath:
    period = 2.0

    def pose(self, t):
        return np.array([0.6 + 0.01 * t, 0.3, -np.pi / 2])

    def velocity(self, t):
        return np.array([0.01, 0.0, 0.0])

    def acceleration(self, t):
        return np.zeros(3)


def test_custom_object_is_wrapped_and_vectorized():
    traj = TR.make_trajectory(_UserPath())
    assert isinstance(traj, TR.CustomTrajectory)
    assert traj.period == 2.0
    np.testing.assert_allclose(traj.pose(np.array([0.0, 1.0]))[:, 0], [0.6, 0.61])
    assert traj.acceleration(np.zeros((2, 3))).shape == (2, 3, 3)
    assert TR.make_trajectory(TR.PAPER) is TR.PAPER


def test_custom_object_validation():
    class NoAcc:
        def pose(self, t):
            return np.zeros(3)

        velocity = pose

    with pytest.raises(InvalidInputError, match=r"lacks callable method\(s\) \['acceleration'\]"):
        TR.make_trajectory(NoAcc())

    class Flat(_UserPath):
        def velocity(self, t):
            return np.zeros(2)

    with pytest.raises(
        InvalidInputError,
        match=r"trajectory.velocity returned shape \(2,\) at t=0.0; expected \(3,\) \(xdot",
    ):
        TR.make_trajectory(Flat())

    class Late(_UserPath):
        def pose(self, t):
            return np.array([0.6, 0.3, np.nan if t > 1 else 0.0])

    late = TR.make_trajectory(Late())
    with pytest.raises(InvalidInputError, match="non-finite"):
        late.pose(2.0)

    class BadPeriod(_UserPath):
        period = -1.0

    with pytest.raises(InvalidInputError, match=r"trajectory.period must be positive"):
        TR.make_trajectory(BadPeriod())


def test_unknown_name_lists_accepted_names():
    with pytest.raises(
        InvalidInputError,
        match=r"unknown trajectory name 'cirle'.*'paper'.*'circle'.*'figure_eight'",
    ):
        TR.make_trajectory("cirle")


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: TR.Circle(radius=-0.1), r"radius must be positive and finite \[m\]"),
        (lambda: TR.Circle(period=0.0), r"period must be positive and finite \[s\]"),
        (lambda: TR.Pulsating(centre=(0.6,)), r"centre must be a pair \(x, y\) \[m\]"),
        (
            lambda: TR.Pulsating(angular_frequency=(1.0, -2.0)),
            r"angular_frequency\[1\] must be positive",
        ),
        (lambda: TR.Lissajous(ratio=(1, 2.5)), "ratio must be two positive integers"),
        (lambda: TR.Hold(target=(0.6, 0.3)), r"target must be \(x, y, phi\)"),
        (lambda: TR.Circle(phi="down"), r"phi must be a real number \[rad\]"),
    ],
)
def test_bad_values(make, match):
    with pytest.raises(InvalidInputError, match=match):
        make()


def test_bad_time():
    with pytest.raises(InvalidInputError, match="t must be finite"):
        TR.PAPER.pose(np.inf)
