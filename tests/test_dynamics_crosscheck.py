"""Cross-check of rrr3_gym.dynamics (Natural Orthogonal Complement, paper Eqs. 5-8) against
an independent maximal-coordinate / Lagrange-multiplier model (tests/reference_dynamics.py).

The first group of tests validates the reference on its own (constraints, gamma, energy), so
that the cross-check is not vacuous; the second compares the two models on seeded random
states near the paper's path, with and without an in-plane gravity; the last shows that a
small parameter mismatch between the models is caught by the tolerance.

Run with ``pytest tests/test_dynamics_crosscheck.py -s`` to see the worst errors measured.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import reference_dynamics as ref

from rrr3_gym import RRR3Params

NUM_STATES = 50
RELATIVE_TOLERANCE = 1e-8
GRAVITY_CASES = {"no_gravity": (0.0, 0.0), "in_plane_gravity": (0.0, -9.81)}


def _random_pose(rng: np.random.Generator) -> np.ndarray:
    """A platform pose in the box around the paper's path (phi_d = -pi/2)."""
    return np.array(
        [rng.uniform(0.45, 0.75), rng.uniform(0.15, 0.45), -math.pi / 2 + rng.uniform(-0.2, 0.2)]
    )


def _random_states(p: RRR3Params, seed: int, count: int = NUM_STATES):
    """Seeded (theta, theta_dot, pose, tau): theta from the reference's own IK of a random
    pose (rejecting the few unreachable ones), theta_dot ~ U(-2, 2) rad/s, tau ~ U(-20, 20) Nm."""
    rng = np.random.default_rng(seed)
    states = []
    while len(states) < count:
        pose = _random_pose(rng)
        try:
            theta = ref.reference_inverse_kinematics(p, pose)
        except ValueError:
            continue
        states.append((theta, rng.uniform(-2.0, 2.0, 3), pose, rng.uniform(-20.0, 20.0, 3)))
    return states


def _relative_error(actual, expected) -> float:
    return float(np.linalg.norm(np.asarray(actual) - expected) / np.linalg.norm(expected))


def _reference_forward_kinematics(p, theta, guess) -> np.ndarray:
    """Pose with IK(pose) = theta near ``guess`` by Newton on the reference's own IK (a
    finite-difference Jacobian is enough: the iteration still contracts to round-off)."""
    pose = np.array(guess, dtype=float)
    step = 1e-7
    for _ in range(30):
        residual = ref.reference_inverse_kinematics(p, pose) - theta
        if np.max(np.abs(residual)) < 1e-15:
            break
        jac = np.column_stack(
            [
                (
                    ref.reference_inverse_kinematics(p, pose + step * e)
                    - ref.reference_inverse_kinematics(p, pose - step * e)
                )
                / (2 * step)
                for e in np.eye(3)
            ]
        )
        pose = pose - np.linalg.solve(jac, residual)
    assert np.max(np.abs(ref.reference_inverse_kinematics(p, pose) - theta)) < 1e-13
    return pose


@pytest.fixture(scope="module")
def paper_robot() -> RRR3Params:
    return RRR3Params()


# --------------------------------------------------------------------------------------------
# 1. The reference on its own
# --------------------------------------------------------------------------------------------


def test_reference_mass_matrix_matches_the_tabulated_value(paper_robot):
    # M at P = (0.5, 0.3), phi = -pi/2, to three decimals: the value tabulated for this
    # robot outside this code, which MuJoCo's independent model of it gives as well
    # (tests/test_mujoco_crosscheck.py).
    pose = np.array([0.5, 0.3, -math.pi / 2])
    mass = ref.reference_mass_matrix(
        paper_robot, ref.reference_inverse_kinematics(paper_robot, pose), pose
    )
    tabulated = np.array(
        [[0.967, -0.320, -0.300], [-0.320, 0.963, -0.297], [-0.300, -0.297, 0.944]]
    )
    np.testing.assert_allclose(mass, tabulated, atol=6e-4)


def test_reference_state_satisfies_constraints(paper_robot):
    worst_position, worst_velocity = 0.0, 0.0
    for theta, theta_dot, pose, _ in _random_states(paper_robot, seed=1):
        q, qdot = ref.maximal_state(paper_robot, theta, theta_dot, pose)
        worst_position = max(worst_position, np.max(np.abs(ref.constraints(paper_robot, q))))
        worst_velocity = max(
            worst_velocity, np.max(np.abs(ref.constraint_jacobian(paper_robot, q) @ qdot))
        )
        np.testing.assert_array_equal(q[ref.PROXIMAL_ANGLES], theta)
        np.testing.assert_allclose(qdot[ref.PROXIMAL_ANGLES], theta_dot, rtol=0, atol=1e-13)
        np.testing.assert_array_equal(q[ref.PLATFORM], pose)
    print(
        f"\nreference: max |Phi| = {worst_position:.2e} m, "
        f"max |Phi_q qdot| = {worst_velocity:.2e} m/s"
    )
    assert worst_position < 1e-12
    assert worst_velocity < 1e-12


def test_reference_rejects_inconsistent_inputs(paper_robot):
    pose = np.array([0.6, 0.3, -math.pi / 2])
    theta = ref.reference_inverse_kinematics(paper_robot, pose)
    with pytest.raises(ValueError, match="is not consistent with theta"):
        ref.maximal_state(paper_robot, theta + [1e-3, 0, 0], np.zeros(3), pose)
    with pytest.raises(ValueError, match="pose_dot .* is not consistent with theta_dot"):
        ref.maximal_state(paper_robot, theta, np.ones(3), pose, pose_dot=np.zeros(3))
    with pytest.raises(ValueError, match=r"theta must have shape \(3,\)"):
        ref.maximal_state(paper_robot, theta[:2], np.zeros(3), pose)


def test_reference_gamma_matches_finite_difference(paper_robot):
    # gamma = -(Phi_q qdot)_q qdot: the directional derivative of Phi_q qdot along qdot.
    step = 1e-6
    for theta, theta_dot, pose, _ in _random_states(paper_robot, seed=2, count=10):
        q, qdot = ref.maximal_state(paper_robot, theta, theta_dot, pose)
        directional = (
            (
                ref.constraint_jacobian(paper_robot, q + step * qdot)
                - ref.constraint_jacobian(paper_robot, q - step * qdot)
            )
            @ qdot
            / (2 * step)
        )
        np.testing.assert_allclose(
            ref.constraint_gamma(paper_robot, q, qdot), -directional, rtol=0, atol=1e-8
        )


@pytest.mark.parametrize("gravity", GRAVITY_CASES.values(), ids=GRAVITY_CASES.keys())
def test_reference_kkt_solution_is_consistent(paper_robot, gravity):
    p = paper_robot.replace(gravity=np.array(gravity))
    for theta, theta_dot, pose, tau in _random_states(p, seed=3, count=10):
        q, qdot = ref.maximal_state(p, theta, theta_dot, pose)
        qdd, lam = ref.maximal_accelerations(p, q, qdot, tau)
        jac = ref.constraint_jacobian(p, q)
        np.testing.assert_allclose(jac @ qdd, ref.constraint_gamma(p, q, qdot), rtol=0, atol=1e-11)
        np.testing.assert_allclose(
            ref.mass_matrix_maximal(p) @ qdd + jac.T @ lam,
            ref.generalized_force(p, tau),
            rtol=0,
            atol=1e-10,
        )
        # Power balance: d(T + V)/dt = tau . theta_dot (the constraint forces do no work).
        power = qdot @ ref.mass_matrix_maximal(p) @ qdd - sum(
            p.masses[k] * (np.asarray(gravity) @ qdot[3 * k : 3 * k + 2]) for k in range(7)
        )
        assert power == pytest.approx(tau @ theta_dot, rel=1e-10, abs=1e-10)


def test_reference_kinetic_energy_is_quadratic_in_mass_matrix(paper_robot):
    for theta, theta_dot, pose, _ in _random_states(paper_robot, seed=4, count=10):
        mass = ref.reference_mass_matrix(paper_robot, theta, pose)
        np.testing.assert_allclose(mass, mass.T, rtol=0, atol=1e-13)
        assert ref.kinetic_energy(paper_robot, theta, theta_dot, pose) == pytest.approx(
            0.5 * theta_dot @ mass @ theta_dot, rel=1e-12
        )


@pytest.mark.parametrize("gravity", GRAVITY_CASES.values(), ids=GRAVITY_CASES.keys())
def test_reference_bias_matches_lagrange_equations(paper_robot, gravity):
    """h = Mdot theta_dot - 1/2 d(theta_dot^T M theta_dot)/dtheta + dV/dtheta (Lagrange's
    equations in joint coordinates), all derivatives by central differences of the reference's
    own M and V, with the pose found by the reference's own forward kinematics."""
    p = paper_robot.replace(gravity=np.array(gravity))
    step = 1e-5
    worst = 0.0
    for theta, theta_dot, pose, _ in _random_states(p, seed=5, count=5):

        def mass_at(th, pose=pose):
            return ref.reference_mass_matrix(p, th, _reference_forward_kinematics(p, th, pose))

        def potential_at(th, pose=pose):
            return ref.potential_energy(p, th, _reference_forward_kinematics(p, th, pose))

        mass_dot = (mass_at(theta + step * theta_dot) - mass_at(theta - step * theta_dot)) / (
            2 * step
        )
        kinetic_gradient = np.empty(3)
        potential_gradient = np.empty(3)
        for j, e in enumerate(np.eye(3)):
            kinetic_gradient[j] = (
                theta_dot @ (mass_at(theta + step * e) - mass_at(theta - step * e)) @ theta_dot
            ) / (2 * step)
            potential_gradient[j] = (
                potential_at(theta + step * e) - potential_at(theta - step * e)
            ) / (2 * step)
        lagrange = mass_dot @ theta_dot - 0.5 * kinetic_gradient + potential_gradient
        bias = ref.reference_bias(p, theta, theta_dot, pose)
        worst = max(worst, _relative_error(bias, lagrange))
    print(f"\nreference bias vs Lagrange FD ({gravity}): worst relative error {worst:.2e}")
    assert worst < 1e-6


@pytest.mark.parametrize("gravity", GRAVITY_CASES.values(), ids=GRAVITY_CASES.keys())
def test_reference_conserves_energy_without_torque(paper_robot, gravity):
    """RK4 in maximal coordinates (dt = 1 ms, 0.3 s, projection onto the constraints after each
    step) from a moving state: T + V stays constant with tau = 0 (the drift is RK4's, it
    falls as dt^4)."""
    p = paper_robot.replace(gravity=np.array(gravity))
    pose = np.array([0.6, 0.3, -math.pi / 2])
    theta = ref.reference_inverse_kinematics(p, pose)
    q, qdot = ref.maximal_state(p, theta, np.array([1.0, -0.8, 0.5]), pose)
    dt, zero = 1e-3, np.zeros(3)

    def rate(q, qdot):
        return qdot, ref.maximal_accelerations(p, q, qdot, zero)[0]

    def energy(q, qdot):
        return ref.kinetic_energy_maximal(p, qdot) + ref.potential_energy_maximal(p, q)

    start = energy(q, qdot)
    drift, peak_kinetic = 0.0, 0.0
    for _ in range(300):
        k1 = rate(q, qdot)
        k2 = rate(q + 0.5 * dt * k1[0], qdot + 0.5 * dt * k1[1])
        k3 = rate(q + 0.5 * dt * k2[0], qdot + 0.5 * dt * k2[1])
        k4 = rate(q + dt * k3[0], qdot + dt * k3[1])
        q = q + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        qdot = qdot + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        q, qdot = ref.project_state(p, q, qdot)
        drift = max(drift, abs(energy(q, qdot) - start))
        peak_kinetic = max(peak_kinetic, ref.kinetic_energy_maximal(p, qdot))
    print(
        f"\nreference energy drift over 0.3 s ({gravity}): {drift:.2e} J, "
        f"peak kinetic energy {peak_kinetic:.3f} J"
    )
    # the state really moved, so the check is not trivial
    assert np.linalg.norm(q[ref.PLATFORM] - pose) > 0.05
    assert drift < 1e-7 * peak_kinetic


# --------------------------------------------------------------------------------------------
# 2. rrr3_gym.dynamics (NOC) against the reference
# --------------------------------------------------------------------------------------------

# Worst relative errors measured, printed with -s (and kept for the report).
WORST: dict[str, float] = {}


def _assert_relative_close(actual, expected, what: str, tolerance: float = RELATIVE_TOLERANCE):
    error = _relative_error(actual, expected)
    WORST[what] = max(WORST.get(what, 0.0), error)
    if not error <= tolerance:
        raise AssertionError(f"{what}: relative error {error:.3e} > {tolerance:.1e}")
    return error


@pytest.fixture(scope="module")
def dynamics():
    from rrr3_gym import dynamics

    return dynamics


@pytest.fixture(scope="module")
def kinematics():
    from rrr3_gym import kinematics

    return kinematics


def _gravity_robot(paper_robot, name: str) -> RRR3Params:
    return paper_robot.replace(gravity=np.array(GRAVITY_CASES[name]))


@pytest.mark.parametrize("case", GRAVITY_CASES.keys())
def test_mass_matrix_bias_and_acceleration_match_reference(paper_robot, dynamics, case):
    p = _gravity_robot(paper_robot, case)
    for theta, theta_dot, pose, tau in _random_states(p, seed=10):
        mass, coriolis, gravity = dynamics.joint_space_dynamics(p, theta, theta_dot, pose)
        _assert_relative_close(mass, ref.reference_mass_matrix(p, theta, pose), f"M ({case})")
        _assert_relative_close(
            coriolis @ theta_dot + gravity,
            ref.reference_bias(p, theta, theta_dot, pose),
            f"C theta_dot + G ({case})",
        )
        _assert_relative_close(
            dynamics.forward_dynamics(p, theta, theta_dot, tau, pose),
            ref.reference_theta_ddot(p, theta, theta_dot, pose, tau),
            f"theta_ddot ({case})",
        )
    print(f"\nNOC vs reference, {NUM_STATES} states, {case}:")
    for what, error in WORST.items():
        if case in what:
            print(f"  worst relative error of {what}: {error:.2e}")


def test_gravity_vector_matches_reference(paper_robot, dynamics):
    # G alone: the bias at zero velocity (C theta_dot vanishes there).
    p = _gravity_robot(paper_robot, "in_plane_gravity")
    for theta, _, pose, _ in _random_states(p, seed=11, count=10):
        _, _, gravity = dynamics.joint_space_dynamics(p, theta, np.zeros(3), pose)
        _assert_relative_close(gravity, ref.reference_bias(p, theta, np.zeros(3), pose), "G")
    print(f"\nworst relative error of G: {WORST['G']:.2e}")


def test_mass_matrix_is_symmetric_positive_definite(paper_robot, dynamics):
    for theta, theta_dot, pose, _ in _random_states(paper_robot, seed=12):
        mass, _, _ = dynamics.joint_space_dynamics(paper_robot, theta, theta_dot, pose)
        np.testing.assert_allclose(mass, mass.T, rtol=0, atol=1e-14)
        assert np.min(np.linalg.eigvalsh(mass)) > 0.05  # kg m^2; ~0.3 near the path


def test_mass_matrix_rate_minus_twice_coriolis_is_skew(paper_robot, dynamics, kinematics):
    """NOC property (C = T^T M_total Tdot): Mdot - 2C = Tdot^T M T - T^T M Tdot is skew.
    Mdot is a central difference of M along the motion, the pose re-solved by rrr3_gym's FK."""
    step = 1e-5
    worst_skew, worst_scale = 0.0, 0.0
    for theta, theta_dot, pose, _ in _random_states(paper_robot, seed=13, count=20):

        def mass_at(th, pose=pose, theta_dot=theta_dot):
            moved = kinematics.forward_kinematics(paper_robot, th, pose)
            return dynamics.joint_space_dynamics(paper_robot, th, theta_dot, moved)[0]

        mass_dot = (mass_at(theta + step * theta_dot) - mass_at(theta - step * theta_dot)) / (
            2 * step
        )
        _, coriolis, _ = dynamics.joint_space_dynamics(paper_robot, theta, theta_dot, pose)
        residual = mass_dot - 2 * coriolis
        worst_skew = max(worst_skew, np.max(np.abs(residual + residual.T)))
        worst_scale = max(worst_scale, np.max(np.abs(coriolis)))
    print(f"\nmax |(Mdot - 2C) + (Mdot - 2C)^T| = {worst_skew:.2e} (max |C| = {worst_scale:.2f})")
    assert worst_scale > 0.1  # the motion is fast enough for C to matter
    assert worst_skew < 1e-6


def test_platform_rates_match_reference(paper_robot, kinematics):
    # The reference's velocity solve (Phi_q qdot = 0) against rrr3_gym's platform Jacobian.
    for theta, theta_dot, pose, _ in _random_states(paper_robot, seed=14, count=20):
        _, qdot = ref.maximal_state(paper_robot, theta, theta_dot, pose)
        jacobian = kinematics.platform_jacobian(paper_robot, theta, pose)
        _assert_relative_close(jacobian @ theta_dot, qdot[ref.PLATFORM], "pose_dot")
    print(f"\nworst relative error of J theta_dot vs reference pose_dot: {WORST['pose_dot']:.2e}")


@pytest.mark.parametrize("case", GRAVITY_CASES.keys())
def test_batched_call_equals_single_calls(paper_robot, dynamics, case):
    p = _gravity_robot(paper_robot, case)
    states = _random_states(p, seed=15, count=16)
    theta, theta_dot, pose, tau = (np.array(column) for column in zip(*states, strict=True))
    mass, coriolis, gravity = dynamics.joint_space_dynamics(p, theta, theta_dot, pose)
    theta_ddot = dynamics.forward_dynamics(p, theta, theta_dot, tau, pose)
    assert mass.shape == (16, 3, 3) and coriolis.shape == (16, 3, 3)
    assert gravity.shape == (16, 3) and theta_ddot.shape == (16, 3)
    for n in range(len(states)):
        single = dynamics.joint_space_dynamics(p, theta[n], theta_dot[n], pose[n])
        for batched, one in zip((mass[n], coriolis[n], gravity[n]), single, strict=True):
            np.testing.assert_allclose(batched, one, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(
            theta_ddot[n],
            dynamics.forward_dynamics(p, theta[n], theta_dot[n], tau[n], pose[n]),
            rtol=1e-14,
            atol=1e-14,
        )


# --------------------------------------------------------------------------------------------
# 3. The tolerance is tight enough to catch a wrong model
# --------------------------------------------------------------------------------------------

# Each perturbation is applied to the reference only; all are small (1e-5 relative) so that a
# pass of section 2 really means agreement far beyond such modelling slips.
_PERTURBATIONS = {
    "platform_mass": lambda p: p.replace(masses=p.masses * [1, 1, 1, 1, 1, 1, 1 + 1e-5]),
    "distal_inertia": lambda p: p.replace(inertias=p.inertias * [1, 1, 1, 1 + 1e-5, 1, 1, 1]),
    "gravity_y": lambda p: p.replace(gravity=p.gravity * (1 + 1e-5)),
}


@pytest.mark.parametrize("name", _PERTURBATIONS.keys())
def test_small_parameter_mismatch_is_detected(paper_robot, dynamics, name):
    p = _gravity_robot(paper_robot, "in_plane_gravity")
    wrong = _PERTURBATIONS[name](p)
    theta, theta_dot, pose, tau = _random_states(p, seed=16, count=1)[0]
    with pytest.raises(AssertionError, match="relative error"):
        _assert_relative_close(
            dynamics.forward_dynamics(p, theta, theta_dot, tau, pose),
            ref.reference_theta_ddot(wrong, theta, theta_dot, pose, tau),
            f"mismatch {name}",
        )
    print(f"\n1e-5 slip in {name}: relative error {WORST[f'mismatch {name}']:.2e} (caught)")
    # and the unperturbed reference passes at the same state
    _assert_relative_close(
        dynamics.forward_dynamics(p, theta, theta_dot, tau, pose),
        ref.reference_theta_ddot(p, theta, theta_dot, pose, tau),
        "theta_ddot (mismatch control)",
    )
