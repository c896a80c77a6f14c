"""Simulator: energy conservation, work-energy balance, batching, typed failures."""

import numpy as np
import pytest
from conftest import PATH_POSE, random_poses

from rrr3_gym import (
    AssemblyModeError,
    InvalidInputError,
    SingularityError,
)
from rrr3_gym.dynamics import joint_space_dynamics, kinetic_energy, potential_energy
from rrr3_gym.kinematics import forward_kinematics, inverse_kinematics
from rrr3_gym.simulator import Simulator, status_reason


def total_energy(p, sim):
    return kinetic_energy(p, sim.theta, sim.theta_dot, sim.pose) + potential_energy(
        p, sim.theta, sim.pose
    )


def test_energy_is_conserved_without_torque(paper_params):
    """Zero torque and zero gravity: relative drift <= 1e-9 over 10 s at RK4 / 1 ms."""
    sim = Simulator(paper_params)
    sim.reset(pose=PATH_POSE, theta_dot=[0.1, -0.05, 0.03])
    e0 = total_energy(paper_params, sim)
    sim.step(np.zeros(3), n_steps=10_000)
    assert sim.t == pytest.approx(10.0)
    drift = abs(total_energy(paper_params, sim) - e0) / e0
    assert drift <= 1e-9, drift
    # It really moved (not a trivially conserved state at rest).
    assert np.linalg.norm(sim.pose[:2] - PATH_POSE[:2]) > 0.1


@pytest.mark.parametrize("gravity", [(0.0, 0.0), (0.0, -9.81)])
def test_work_energy_balance(paper_params, gravity):
    """With a torque held over each step the work is exactly sum tau_k . (theta_k+1 - theta_k),
    so E(T) - E(0) must equal it up to the integrator's error."""
    p = paper_params.replace(gravity=gravity)
    sim = Simulator(p)
    sim.reset(pose=PATH_POSE)
    e0 = total_energy(p, sim)
    work = 0.0
    for k in range(1000):
        t = k * 1e-3
        # Excitation on top of gravity compensation G(q), so the robot does not fall away.
        _, _, G = joint_space_dynamics(p, sim.theta, sim.theta_dot, sim.pose)
        tau = G + np.array([2 * np.sin(3 * t), -1.5 * np.cos(2 * t), 1.0 * np.sin(5 * t + 1)])
        before = sim.theta
        sim.step(tau)
        work += tau @ (sim.theta - before)
    gain = total_energy(p, sim) - e0
    assert abs(gain) > 0.05  # the torques did work
    assert abs(gain - work) <= 1e-9 * max(abs(gain), abs(work), 1.0)


def test_rk4_is_fourth_order(paper_params):
    def final_pose(dt):
        sim = Simulator(paper_params, dt=dt)
        sim.reset(pose=PATH_POSE, theta_dot=[1.0, -0.5, 0.3])
        sim.step([1.0, 2.0, -1.0], n_steps=int(round(0.2 / dt)))
        return sim.pose

    ref = final_pose(1e-4)
    e1 = np.abs(final_pose(4e-3) - ref).max()
    e2 = np.abs(final_pose(2e-3) - ref).max()
    assert 12 < e1 / e2 < 20  # 2^4 = 16


def test_pose_tracks_the_assembly_exactly(paper_params):
    sim = Simulator(paper_params)
    sim.reset(pose=PATH_POSE, theta_dot=[1.0, -0.5, 0.3])
    sim.step([0.5, 0.5, 0.5], n_steps=300)
    np.testing.assert_allclose(
        forward_kinematics(paper_params, sim.theta, sim.pose), sim.pose, atol=1e-14
    )


# the threaded split in the full tier (the fast tier's budget)
@pytest.mark.parametrize("parallel", [False, pytest.param(True, marks=pytest.mark.slow)])
def test_batched_equals_single(paper_params, parallel):
    rng = np.random.default_rng(8)
    n = 5
    poses = random_poses(rng, n)
    rates = rng.uniform(-1, 1, (n, 3))
    torques = rng.uniform(-3, 3, (n, 3))
    heavy = [
        paper_params.replace(masses=paper_params.masses * [1, 1, 1, 1, 1, 1, s])
        for s in (1, 1.5, 2, 1, 0.5)
    ]
    batch = Simulator(heavy, num_robots=n, parallel=parallel)
    batch.reset(pose=poses, theta_dot=rates)
    batch.step(torques, n_steps=200)
    for k in range(n):
        single = Simulator(heavy[k])
        single.reset(pose=poses[k], theta_dot=rates[k])
        single.step(torques[k], n_steps=200)
        np.testing.assert_array_equal(batch.theta[k], single.theta)
        np.testing.assert_array_equal(batch.pose[k], single.pose)
        np.testing.assert_array_equal(batch.theta_dot[k], single.theta_dot)


def test_acceleration_and_pose_rate(paper_params):
    from rrr3_gym.dynamics import forward_dynamics

    sim = Simulator(paper_params)
    sim.reset(pose=PATH_POSE, theta_dot=[0.3, 0.2, -0.1])
    tau = np.array([1.0, -2.0, 0.5])
    np.testing.assert_array_equal(
        sim.acceleration(tau),
        forward_dynamics(paper_params, sim.theta, sim.theta_dot, tau, sim.pose),
    )
    h = 1e-5
    sim2 = Simulator(paper_params, dt=h)
    sim2.reset(pose=PATH_POSE, theta_dot=[0.3, 0.2, -0.1])
    sim2.step(np.zeros(3))
    np.testing.assert_allclose((sim2.pose - PATH_POSE) / h, sim.pose_rate(), atol=1e-5)


def driven_into_a_singularity(on_failure, n=1):
    sim = Simulator(num_robots=None if n == 1 else n, on_failure=on_failure)
    sim.reset(pose=PATH_POSE)
    # A constant torque mostly rotating the platform drives a leg to full stretch.
    tau = (
        np.array([0.5, 0.5, 0.5])
        if n == 1
        else np.array([[0.5, 0.5, 0.5]] + [[0.0, 0.0, 0.0]] * (n - 1))
    )
    for _ in range(100):
        sim.step(tau, n_steps=100)
    return sim


def test_singularity_raises_a_typed_error():
    with pytest.raises(SingularityError, match=r"at t=\d+\.\d+ s, theta=.*singular"):
        driven_into_a_singularity("raise")


def test_flag_mode_freezes_only_the_failed_robot():
    sim = driven_into_a_singularity("flag", n=3)
    assert sim.failed.tolist() == [True, False, False]
    assert status_reason(sim.status[0]) in ("singular", "assembly")
    assert sim.t[0] < sim.t[1] == pytest.approx(10.0)
    frozen = sim.theta[0].copy()
    sim.step(np.zeros((3, 3)))
    np.testing.assert_array_equal(sim.theta[0], frozen)
    sim.reset(pose=PATH_POSE, mask=np.array([True, False, False]))
    assert not sim.failed.any() and sim.t[0] == 0.0


def test_bad_input(paper_params):
    sim = Simulator(paper_params)
    with pytest.raises(InvalidInputError, match="before reset"):
        sim.step(np.zeros(3))
    sim.reset(pose=PATH_POSE)
    with pytest.raises(InvalidInputError, match=r"tau must have shape \(3,\)"):
        sim.step(np.zeros(2))
    with pytest.raises(InvalidInputError, match="tau must be finite"):
        sim.step([np.nan, 0, 0])
    theta = inverse_kinematics(paper_params, PATH_POSE)
    with pytest.raises(AssemblyModeError, match="does not close the loops"):
        sim.reset(theta=theta + 0.3, pose=PATH_POSE)
    with pytest.raises(InvalidInputError, match="dt must be"):
        Simulator(paper_params, dt=-1.0)
    with pytest.raises(InvalidInputError, match="num_robots must be"):
        Simulator(paper_params, num_robots=0)
    with pytest.raises(InvalidInputError, match="on_failure must be"):
        Simulator(paper_params, on_failure="ignore")
    with pytest.raises(InvalidInputError, match="sequence of num_robots=2"):
        Simulator([paper_params], num_robots=2)
    batch = Simulator(paper_params, num_robots=2)
    with pytest.raises(InvalidInputError, match=r"pose must have shape \(3,\) or \(2, 3\)"):
        batch.reset(pose=np.zeros((3, 3)))
    with pytest.raises(InvalidInputError, match="mask must be a bool array"):
        batch.reset(pose=PATH_POSE, mask=[1, 0])
