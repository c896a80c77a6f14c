"""Outside check: rrr3_gym's NOC dynamics (paper Eqs. 5-8) against MuJoCo on the same robot.

Model and solver settings: :mod:`rrr3_gym.validation.mujoco_model` defaults (RK4,
timestep 1 ms, Newton, tolerance 1e-12, closures solref (2 ms, 1), solimp d = 0.9999).
Measured levels (``python scripts/mujoco_compare.py``) and the tolerances asserted here:

    quantity                                  measured   asserted   10% heavier platform
    theta_ddot, MuJoCo qacc (soft closure)    1.7e-4     3e-4       >= 3.2e-3
    theta_ddot, rigid limit of MuJoCo's M, J  2e-15      1e-12      >= 3.2e-3
    1 s driven run, position [m]              3.5e-9     1e-7       1.6e-2
    1 s free run, position [m]                9e-10      1e-7       1.9e-4
    1 s free run, energy drift (relative)     1.4e-9     1e-7

The soft-closure floor is MuJoCo's impedance limit d <= 0.9999 (module docstring).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # MuJoCo: make test-all

mujoco = pytest.importorskip("mujoco")

from rrr3_gym.dynamics import forward_dynamics, joint_space_dynamics  # noqa: E402
from rrr3_gym.errors import InvalidInputError, UnreachablePoseError  # noqa: E402
from rrr3_gym.kinematics import inverse_kinematics, platform_jacobian  # noqa: E402
from rrr3_gym.params import RRR3Params  # noqa: E402
from rrr3_gym.validation import agreement as ag  # noqa: E402
from rrr3_gym.validation import mujoco_model as mm  # noqa: E402

SOFT_TOL = 3e-4  # relative theta_ddot error of MuJoCo's own (soft-closure) qacc
RIGID_TOL = 1e-12  # relative theta_ddot error of the rigid limit of MuJoCo's quantities
POSE_TOL = 1e-7  # [m] and [rad] over a 1 s run

GRAVITIES = [(0.0, 0.0), (0.0, -9.81), (3.0, -5.0)]


@pytest.fixture(scope="module")
def paper():
    return RRR3Params()


def _states_and_ours(p, n=20, seed=0):
    states = ag.paper_region_states(p, n, seed)
    ours = forward_dynamics(p, states["theta"], states["theta_dot"], states["tau"], states["pose"])
    return states, ours


def test_set_state_closes_loops_and_reads_back(paper):
    model = mm.make_model(paper)
    data = mujoco.MjData(model)
    states = ag.paper_region_states(paper, 20, seed=1)
    for theta, theta_dot, pose in zip(
        states["theta"], states["theta_dot"], states["pose"], strict=True
    ):
        mm.set_state(model, data, paper, theta, theta_dot, pose)
        assert np.abs(mm.closure_residual(data)).max() < 1e-12
        assert np.abs(data.efc_vel).max() < 1e-12  # the passive rates satisfy the velocity closure
        th, thd, ps = mm.read_state(model, data)
        np.testing.assert_allclose(th, theta, atol=1e-14)
        np.testing.assert_allclose(thd, theta_dot, atol=1e-14)
        np.testing.assert_allclose(ps, pose, atol=1e-12)
        # MuJoCo's platform twist against our platform Jacobian (xdot, ydot, phidot) = J theta_dot
        twist = np.zeros(6)
        mujoco.mj_objectVelocity(
            model, data, mujoco.mjtObj.mjOBJ_SITE, model.site("platform_centre").id, twist, 0
        )
        expected = platform_jacobian(paper, theta, pose) @ theta_dot
        np.testing.assert_allclose([twist[3], twist[4], twist[2]], expected, atol=1e-12)
    # our IK copy agrees with rrr3_gym's
    np.testing.assert_allclose(
        inverse_kinematics(paper, states["pose"]), states["theta"], atol=1e-13
    )


def test_mass_matrix_matches_joint_space_dynamics(paper):
    """M^-1 from MuJoCo's accelerations under unit torques at rest, vs Eq. 6 and the mass matrix of docs/model.md."""
    model = mm.make_model(paper)
    data = mujoco.MjData(model)
    pose = np.array(ag.PAPER_START_POSE)
    theta = ag.inverse_kinematics(paper, pose)
    mm.set_state(model, data, paper, theta, np.zeros(3), pose)
    columns = []
    for k in range(3):
        data.ctrl[:] = np.eye(3)[k]
        columns.append(mm.joint_accelerations(model, data, closure="rigid"))
    mass = np.linalg.inv(np.array(columns).T)
    ours, _, _ = joint_space_dynamics(paper, theta, np.zeros(3), pose)
    np.testing.assert_allclose(mass, ours, atol=1e-12)
    tabulated = [[0.967, -0.320, -0.300], [-0.320, 0.963, -0.297], [-0.300, -0.297, 0.944]]
    np.testing.assert_allclose(mass, tabulated, atol=6e-4)  # the value tabulated for the robot


@pytest.mark.parametrize("gravity", GRAVITIES)
@pytest.mark.parametrize(("closure", "tol"), [("soft", SOFT_TOL), ("rigid", RIGID_TOL)])
def test_accelerations_agree(gravity, closure, tol):
    p = RRR3Params(gravity=np.array(gravity))
    states, ours = _states_and_ours(p)
    err = ag.relative_errors(ag.mujoco_accelerations(p, states, closure=closure), ours)
    assert err.max() < tol, f"max relative error {err.max():.2e}"


@pytest.mark.parametrize("closure", ["soft", "rigid"])
def test_heavier_platform_breaks_acceleration_agreement(paper, closure):
    """The tolerance is tight enough to see a 10% platform-mass error at every state."""
    states, ours = _states_and_ours(paper)
    heavy = ag.heavier_platform(paper)
    err = ag.relative_errors(
        ag.mujoco_accelerations(paper, states, closure=closure, model_params=heavy), ours
    )
    assert err.min() > 5 * SOFT_TOL, f"min relative error {err.min():.2e}"


def test_driven_trajectory_agrees(paper):
    ours = ag.our_trajectory(paper, ag.probe_torque)
    run = ag.mujoco_trajectory(paper, ag.probe_torque)
    travel = np.linalg.norm(np.ptp(ours[:, :2], axis=0))
    assert travel > 0.2  # the run explores the workspace, not a point
    position, orientation = ag.max_pose_difference(run["pose"], ours)
    assert position < POSE_TOL and orientation < POSE_TOL, (position, orientation)
    assert run["closure_gap"].max() < 1e-7

    heavy = ag.heavier_platform(paper)
    wrong = ag.mujoco_trajectory(paper, ag.probe_torque, model_params=heavy)
    assert ag.max_pose_difference(wrong["pose"], ours)[0] > 1e-3


def test_free_run_conserves_energy_and_agrees(paper):
    def zero(t):
        return np.zeros(3)

    ours = ag.our_trajectory(paper, zero, theta_dot0=ag.FREE_RUN_RATES)
    run = ag.mujoco_trajectory(paper, zero, theta_dot0=ag.FREE_RUN_RATES)
    energy = run["energy"]
    assert energy[0] > 0.3
    assert np.abs(energy - energy[0]).max() / energy[0] < 1e-7
    position, orientation = ag.max_pose_difference(run["pose"], ours)
    assert position < POSE_TOL and orientation < POSE_TOL, (position, orientation)

    heavy = ag.heavier_platform(paper)
    wrong = ag.mujoco_trajectory(paper, zero, theta_dot0=ag.FREE_RUN_RATES, model_params=heavy)
    assert ag.max_pose_difference(wrong["pose"], ours)[0] > 1e-5


def test_mjcf_options_are_applied(paper):
    model = mm.make_model(paper, timestep=5e-4, integrator="implicitfast", solref=(0.01, 0.8))
    assert model.opt.timestep == 5e-4
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    np.testing.assert_allclose(model.eq_solref, [[0.01, 0.8]] * 2)
    np.testing.assert_allclose(model.opt.gravity, [0.0, 0.0, 0.0])
    heavy_g = mm.make_model(paper.replace(gravity=np.array([1.0, -2.0])))
    np.testing.assert_allclose(heavy_g.opt.gravity, [1.0, -2.0, 0.0])
    assert model.nq == model.nv == 7 and model.nu == 3 and model.neq == 2
    np.testing.assert_allclose(np.sort(model.body_mass[1:]), np.sort(paper.masses))


def test_bad_input_is_rejected(paper):
    with pytest.raises(InvalidInputError, match="integrator must be one of"):
        mm.build_mjcf(paper, integrator="Verlet")
    with pytest.raises(InvalidInputError, match="solref must be 2 finite numbers"):
        mm.build_mjcf(paper, solref=(0.01,))
    with pytest.raises(TypeError, match="unexpected keyword"):
        mm.make_model(paper, timstep=1e-3)
    model = mm.make_model(paper)
    data = mujoco.MjData(model)
    pose = np.array(ag.PAPER_START_POSE)
    theta = ag.inverse_kinematics(paper, pose)
    with pytest.raises(UnreachablePoseError, match="do not close the loops"):
        mm.set_state(model, data, paper, theta + [0.01, 0, 0], np.zeros(3), pose)
    with pytest.raises(InvalidInputError, match="inconsistent with theta_dot"):
        mm.set_state(model, data, paper, theta, np.zeros(3), pose, pose_dot=[0.1, 0.0, 0.0])
    with pytest.raises(InvalidInputError, match="theta_dot must be 3 finite floats"):
        mm.set_state(model, data, paper, theta, [0.0, math.nan, 0.0], pose)
    with pytest.raises(InvalidInputError, match="closure must be one of"):
        mm.joint_accelerations(model, data, closure="hard")


def test_step_rate_is_measured(paper):
    assert ag.mujoco_step_rate(paper, n_steps=2000) > 1000.0
    with pytest.raises(ValueError, match="n_steps must be a positive int"):
        ag.mujoco_step_rate(paper, n_steps=0)
