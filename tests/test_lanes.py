"""The SIMD lanes of the simulator (rrr3_gym._kernels, LANES robots per block): a robot's
result must not depend on its lane, its block or its neighbours (bitwise), a failing lane
must not disturb the others, and the RK4 step must equal an independent RK4 built from the
readable NOC dynamics and the paper's coupler-curve forward kinematics."""

import math

import numpy as np
import pytest
from conftest import PATH_POSE, random_poses

from rrr3_gym import _kernels as K
from rrr3_gym.dynamics import joint_space_dynamics
from rrr3_gym.kinematics import forward_kinematics, inverse_kinematics
from rrr3_gym.simulator import Simulator


def test_a_robot_does_not_depend_on_its_lane_or_neighbours(paper_params):
    """13 robots (a full block and a partial one), robot 9 driven into a singularity: every
    robot ends bitwise where it ends alone, the failed one frozen at its last good state."""
    rng = np.random.default_rng(3)
    n = K.LANES + 5
    poses = random_poses(rng, n)
    poses[9] = PATH_POSE
    rates = rng.uniform(-0.05, 0.05, (n, 3))
    rates[9] = 0.0
    torques = rng.uniform(-0.02, 0.02, (n, 3))
    torques[9] = [0.5, 0.5, 0.5]  # rotates the platform until a leg stretches out (1.5 s)
    batch = Simulator(paper_params, num_robots=n, on_failure="flag")
    batch.reset(pose=poses, theta_dot=rates)
    for _ in range(8):
        batch.step(torques, n_steps=250)
    assert batch.failed.tolist() == [k == 9 for k in range(n)]
    for k in (0, 7, 8, 9, 12):  # first and last lane of block 1, block 2, the failed robot
        single = Simulator(paper_params, on_failure="flag")
        single.reset(pose=poses[k], theta_dot=rates[k])
        for _ in range(8):
            single.step(torques[k], n_steps=250)
        assert single.status == batch.status[k]
        assert single.t == batch.t[k]
        np.testing.assert_array_equal(batch.theta[k], single.theta)
        np.testing.assert_array_equal(batch.theta_dot[k], single.theta_dot)
        np.testing.assert_array_equal(batch.pose[k], single.pose)


def reference_rk4(p, theta, theta_dot, pose, tau, dt, n_steps):
    """Classical RK4 on theta_ddot = M^-1 (tau - C theta_dot - G) with M, C, G from the
    readable NOC matrices (Eqs. 5-8) and every stage's pose from the paper's coupler-curve
    forward kinematics (Eqs. A.11-A.19): no code shared with the lanes."""

    def f(th, thd, guess):
        ps = forward_kinematics(p, th, guess)
        M, C, G = joint_space_dynamics(p, th, thd, ps)
        return thd, np.linalg.solve(M, tau - C @ thd - G), ps

    th, thd, ps = np.array(theta, float), np.array(theta_dot, float), np.array(pose, float)
    for _ in range(n_steps):
        k1a, k1b, _ = f(th, thd, ps)
        k2a, k2b, _ = f(th + 0.5 * dt * k1a, thd + 0.5 * dt * k1b, ps)
        k3a, k3b, _ = f(th + 0.5 * dt * k2a, thd + 0.5 * dt * k2b, ps)
        k4a, k4b, _ = f(th + dt * k3a, thd + dt * k3b, ps)
        th = th + dt / 6 * (k1a + 2 * k2a + 2 * k3a + k4a)
        thd = thd + dt / 6 * (k1b + 2 * k2b + 2 * k3b + k4b)
        ps = forward_kinematics(p, th, ps)
    return th, thd, ps


@pytest.mark.parametrize(
    "dt, rate",
    [
        (1e-3, 2.0),  # the paper's step: stage angles ~1e-3 rad (series rotations)
        (
            2.5e-2,
            4.0,
        ),  # robot 0 at 8.5 rad/s: stage angles 0.11 rad > SERIES_MAX_ANGLE (exact path)
    ],
)
def test_rk4_lanes_equal_an_independent_rk4(paper_params, dt, rate):
    rng = np.random.default_rng(11)
    n = 3
    poses = random_poses(rng, n)
    rates = rng.uniform(-rate, rate, (n, 3))
    torques = rng.uniform(-5, 5, (n, 3))
    if dt > 1e-3:
        rates[0] = [8.5, -4.0, 3.0]
    sim = Simulator(paper_params, num_robots=n, dt=dt)
    sim.reset(pose=poses, theta_dot=rates)
    steps = 5 if dt <= 1e-3 else 4  # each step runs the pure-Python reference: keep it short
    sim.step(torques, n_steps=steps)
    theta0 = inverse_kinematics(paper_params, poses)
    for k in range(n):
        th, thd, ps = reference_rk4(
            paper_params, theta0[k], rates[k], poses[k], torques[k], dt, steps
        )
        np.testing.assert_allclose(sim.theta[k], th, rtol=0, atol=1e-12)
        np.testing.assert_allclose(sim.theta_dot[k], thd, rtol=0, atol=1e-10 * max(1.0, rate))
        np.testing.assert_allclose(sim.pose[k], ps, rtol=0, atol=1e-12)
    if dt > 1e-3:
        assert np.abs(rates).max() * dt / 2 > K.SERIES_MAX_ANGLE  # the exact path was taken


def test_rotation_series_is_exact_to_rounding():
    """_rotate (the stage's cos/sin from the step's): within 2 ulp of math.cos/sin on
    |d| <= SERIES_MAX_ANGLE, and it flags larger angles for an exact recomputation."""
    rotate = K._rotate.py_func
    rng = np.random.default_rng(0)
    worst = 0.0
    for a, d in zip(rng.uniform(-4, 4, 2000), rng.uniform(-1, 1, 2000) * K.SERIES_MAX_ANGLE):
        c, s, big = rotate(math.cos(a), math.sin(a), d)
        assert not big
        worst = max(worst, abs(c - math.cos(a + d)), abs(s - math.sin(a + d)))
    assert worst <= 4.5e-16, worst
    assert rotate(1.0, 0.0, 1.01 * K.SERIES_MAX_ANGLE)[2]
    assert rotate(1.0, 0.0, float("nan"))[2]


def test_fk_lanes_statuses_match_the_scalar_newton(paper_params):
    """fk_plant_lanes (shared parameters) on 8 lanes with guesses from close to far: the same converged poses (to
    1e-14) and the same statuses as the scalar fk_newton, lane by lane."""
    pk = paper_params.packed()
    L = K.LANES
    rng = np.random.default_rng(5)
    poses = random_poses(rng, L)
    theta = inverse_kinematics(paper_params, poses)
    offsets = np.array([0.0, 1e-9, 1e-6, 1e-4, 3e-3, 2e-2, 5e-2, 0.2])  # last ones jump
    guesses = poses + offsets[:, None] * np.array([1.0, -1.0, 2.0])
    W = np.zeros(K.LANES_WS_SIZE).reshape(K.N_ROWS, L)
    W[K.R_AS : K.R_AS + 6 : 2] = (paper_params.l1 * np.cos(theta)).T
    W[K.R_AS + 1 : K.R_AS + 6 : 2] = (paper_params.l1 * np.sin(theta)).T
    W[K.R_G : K.R_G + 3] = guesses.T
    W[K.R_ACS] = paper_params.l3 * np.cos(guesses[:, 2])
    W[K.R_ACS + 1] = paper_params.l3 * np.sin(guesses[:, 2])
    W[K.R_FDONE] = 0.0
    K.fk_plant_lanes(pk, W.reshape(-1), L, K.FK_MAX_JUMP, np.bool_(False))
    statuses = W[K.R_FST].astype(int)
    assert (statuses == K.STATUS_OK).sum() >= 5 and (statuses != K.STATUS_OK).any()
    out = np.empty(3)
    for r in range(L):
        code = K.fk_newton(pk, theta[r], guesses[r], out, K.FK_MAX_JUMP)
        assert statuses[r] == code, r
        if code == K.STATUS_OK:
            np.testing.assert_allclose(W[K.R_APOSE : K.R_APOSE + 3, r], out, rtol=0, atol=1e-14)
            np.testing.assert_allclose(W[K.R_APOSE : K.R_APOSE + 3, r], poses[r], atol=1e-13)


def test_thread_chunks_cover_every_robot_once_in_whole_blocks():
    """chunk_bounds (the threads' share of a batch): contiguous, disjoint, covering 0..n-1,
    every chunk starting on a block boundary and none empty."""
    for n in range(1, 5 * K.LANES + 3):
        blocks = -(-n // K.LANES)
        for requested in range(1, 12):
            n_chunks = max(1, min(blocks, requested))  # as the parallel kernels clamp it
            bounds = [K.chunk_bounds.py_func(n, n_chunks, c) for c in range(n_chunks)]
            assert bounds[0][0] == 0 and bounds[-1][1] == n
            for (lo, hi), (lo2, _) in zip(bounds, bounds[1:] + [(n, n)]):
                assert lo % K.LANES == 0 and lo < hi == lo2, (n, requested, bounds)
