"""Independent reference dynamics of the 3-RRR robot: maximal coordinates + Lagrange multipliers.

This module shares no code with :mod:`rrr3_gym.kinematics` or :mod:`rrr3_gym.dynamics`
(which use the Natural Orthogonal Complement, paper Eqs. 5-8); it reads only the numbers in
:class:`rrr3_gym.params.RRR3Params`. It is deliberately plain, unbatched numpy, written for
clarity rather than speed, so that it can referee the NOC implementation.

Model (the readings of the paper in docs/model.md). Seven planar rigid bodies, numbered as in the paper: 0-2 proximal links,
3-5 distal links, 6 the platform (0-based here). Body k has the maximal coordinates
``q[3k:3k+3] = (x_k, y_k, a_k)``: its centre of mass and its absolute angle, so ``q`` has 21
entries. The body-fixed x axis of a proximal link points from O_i to B_i, that of a distal
link from B_i to C_i; the platform's angle is phi.

Nine revolute joints give 18 holonomic constraints Phi(q) = 0, each of the form "point s_a of
body a coincides with point s_b of body b (or with a fixed ground point)":

    r_a + R(a_a) s_a - r_b - R(a_b) s_b = 0,

    motor pins O_i      : proximal i at s = (-l1/2, 0)   and the ground point O_i,
    elbows B_i          : proximal i at s = (+l1/2, 0)   and distal i at s = (-l2/2, 0),
    platform joints C_i : distal i   at s = (+l2/2, 0)   and the platform at
                          s = -l3 (cos a_i, sin a_i), so that C_i = P - l3 (cos(phi + a_i), ...).

Equations of motion (index-1 DAE, constant mass matrix Mq = diag(m_k, m_k, I_k)):

    [ Mq      Phi_q^T ] [ qdd    ]   [ Q     ]
    [ Phi_q   0       ] [ lambda ] = [ gamma ],

with gamma = -(Phi_q qdot)_q qdot = sum over the two sides of sign * R(a) s * adot^2 (the
centripetal part of the acceleration of each joint point), and the generalized force Q holding
the in-plane gravity m_k g on every body's centre of mass and the joint torque tau_i on the
angle of proximal link i (its reaction acts on the ground, which has no coordinates).

Units: m, rad, kg, kg m^2, s, N m throughout.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "NUM_BODIES",
    "NUM_COORDS",
    "NUM_CONSTRAINTS",
    "PROXIMAL_ANGLES",
    "PLATFORM",
    "reference_inverse_kinematics",
    "maximal_state",
    "constraints",
    "constraint_jacobian",
    "constraint_gamma",
    "mass_matrix_maximal",
    "generalized_force",
    "maximal_accelerations",
    "reference_theta_ddot",
    "reference_mass_matrix",
    "reference_bias",
    "kinetic_energy",
    "potential_energy",
    "kinetic_energy_maximal",
    "potential_energy_maximal",
    "project_state",
]

NUM_BODIES = 7
NUM_COORDS = 3 * NUM_BODIES  # 21
NUM_CONSTRAINTS = 18  # 9 revolute joints x 2
PROXIMAL_ANGLES = np.array([2, 5, 8])  # indices of a_0, a_1, a_2 (the actuated angles) in q
PLATFORM = slice(18, 21)  # (x, y, phi) of the platform in q
_GROUND = -1
_E = np.array([[0.0, -1.0], [1.0, 0.0]])  # rotation by +90 deg: dR(a)/da = E R(a)


def _rot(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _vector(name: str, value, length: int) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (length,):
        raise ValueError(f"{name} must have shape ({length},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def _joints(p) -> list[tuple[int, np.ndarray, int, np.ndarray]]:
    """The nine revolute joints as (body_a, s_a, body_b, s_b); body_b = _GROUND means s_b is
    a fixed point in the ground frame."""
    half1 = np.array([0.5 * p.l1, 0.0])
    half2 = np.array([0.5 * p.l2, 0.0])
    joints = []
    for i in range(3):
        joints.append((i, -half1, _GROUND, np.asarray(p.base[i], dtype=float)))  # O_i
    for i in range(3):
        joints.append((i, half1, 3 + i, -half2))  # B_i
    for i in range(3):
        a_i = p.platform_angles[i]
        s_platform = -p.l3 * np.array([math.cos(a_i), math.sin(a_i)])
        joints.append((3 + i, half2, 6, s_platform))  # C_i
    return joints


def _body_point(q: np.ndarray, body: int, s: np.ndarray) -> np.ndarray:
    if body == _GROUND:
        return s
    return q[3 * body : 3 * body + 2] + _rot(q[3 * body + 2]) @ s


def constraints(p, q) -> np.ndarray:
    """Phi(q), (18,) [m]: the position mismatch of the two sides of every revolute joint."""
    q = _vector("q", q, NUM_COORDS)
    return np.concatenate(
        [_body_point(q, a, sa) - _body_point(q, b, sb) for a, sa, b, sb in _joints(p)]
    )


def constraint_jacobian(p, q) -> np.ndarray:
    """Phi_q = dPhi/dq, (18, 21)."""
    q = _vector("q", q, NUM_COORDS)
    jac = np.zeros((NUM_CONSTRAINTS, NUM_COORDS))
    for row, (a, sa, b, sb) in enumerate(_joints(p)):
        for body, s, sign in ((a, sa, 1.0), (b, sb, -1.0)):
            if body == _GROUND:
                continue
            jac[2 * row : 2 * row + 2, 3 * body : 3 * body + 2] = sign * np.eye(2)
            jac[2 * row : 2 * row + 2, 3 * body + 2] = sign * (_E @ _rot(q[3 * body + 2]) @ s)
    return jac


def constraint_gamma(p, q, qdot) -> np.ndarray:
    """gamma = -(Phi_q qdot)_q qdot, (18,) [m/s^2].

    Differentiating r + R(a) s twice gives rdd + E R(a) s add - R(a) s adot^2, so
    Phi_q qdd = sum over both sides of sign * R(a) s adot^2.
    """
    q = _vector("q", q, NUM_COORDS)
    qdot = _vector("qdot", qdot, NUM_COORDS)
    gamma = np.zeros(NUM_CONSTRAINTS)
    for row, (a, sa, b, sb) in enumerate(_joints(p)):
        for body, s, sign in ((a, sa, 1.0), (b, sb, -1.0)):
            if body == _GROUND:
                continue
            gamma[2 * row : 2 * row + 2] += (
                sign * (_rot(q[3 * body + 2]) @ s) * qdot[3 * body + 2] ** 2
            )
    return gamma


def mass_matrix_maximal(p) -> np.ndarray:
    """Mq = diag(m_k, m_k, I_k), (21, 21) [kg, kg m^2]; constant in maximal coordinates."""
    diag = np.empty(NUM_COORDS)
    diag[0::3] = p.masses
    diag[1::3] = p.masses
    diag[2::3] = p.inertias
    return np.diag(diag)


def generalized_force(p, tau) -> np.ndarray:
    """Q, (21,): gravity m_k g [N] on each centre of mass, joint torque tau_i [N m] on a_i."""
    tau = _vector("tau", tau, 3)
    force = np.zeros(NUM_COORDS)
    gravity = np.asarray(p.gravity, dtype=float)
    for k in range(NUM_BODIES):
        force[3 * k : 3 * k + 2] = p.masses[k] * gravity
    force[PROXIMAL_ANGLES] += tau
    return force


def maximal_accelerations(p, q, qdot, tau) -> tuple[np.ndarray, np.ndarray]:
    """Solve the KKT system (module docstring) for (qdd (21,) , lambda (18,))."""
    jac = constraint_jacobian(p, q)
    kkt = np.zeros((NUM_COORDS + NUM_CONSTRAINTS, NUM_COORDS + NUM_CONSTRAINTS))
    kkt[:NUM_COORDS, :NUM_COORDS] = mass_matrix_maximal(p)
    kkt[:NUM_COORDS, NUM_COORDS:] = jac.T
    kkt[NUM_COORDS:, :NUM_COORDS] = jac
    rhs = np.concatenate([generalized_force(p, tau), constraint_gamma(p, q, qdot)])
    sol = np.linalg.solve(kkt, rhs)
    return sol[:NUM_COORDS], sol[NUM_COORDS:]


def reference_inverse_kinematics(p, pose) -> np.ndarray:
    """Own IK (Eq. A.1, the "+" branch): theta_i = atan2(y2i, x2i) + branch_i acos((l1^2 - l2^2 + r^2)
    / (2 l1 r)), (x2i, y2i) = C_i - O_i; theta (3,) [rad]."""
    pose = _vector("pose", pose, 3)
    theta = np.empty(3)
    for i in range(3):
        c_i = pose[:2] - p.l3 * np.array(
            [math.cos(pose[2] + p.platform_angles[i]), math.sin(pose[2] + p.platform_angles[i])]
        )
        d = c_i - p.base[i]
        r = math.hypot(d[0], d[1])
        cos_psi = (p.l1**2 - p.l2**2 + r**2) / (2.0 * p.l1 * r)
        if abs(cos_psi) > 1.0:
            raise ValueError(f"pose {pose.tolist()}: leg {i} cannot reach C_{i} (r = {r:.4f} m)")
        theta[i] = math.atan2(d[1], d[0]) + p.branch[i] * math.acos(cos_psi)
    return theta


def maximal_state(p, theta, theta_dot, pose, pose_dot=None) -> tuple[np.ndarray, np.ndarray]:
    """Body coordinates (q (21,), qdot (21,)) of the robot at joint angles ``theta`` [rad],
    joint rates ``theta_dot`` [rad/s] and the platform pose ``pose`` = (x, y, phi) consistent
    with theta.

    q is built geometrically: proximal angle theta_i, CoM at O_i + l1/2 e(theta_i); elbow
    B_i = O_i + l1 e(theta_i); C_i from the pose; distal angle atan2(C_i - B_i), CoM at the
    midpoint. qdot solves the 21 x 21 linear system {Phi_q qdot = 0, qdot[a_i] = theta_dot_i}
    (no Jacobian of rrr3_gym is used). ``pose_dot`` [m/s, rad/s], if given, is checked against
    the platform rates so found (ValueError if they disagree).
    """
    theta = _vector("theta", theta, 3)
    theta_dot = _vector("theta_dot", theta_dot, 3)
    pose = _vector("pose", pose, 3)
    q = np.empty(NUM_COORDS)
    for i in range(3):
        e_i = np.array([math.cos(theta[i]), math.sin(theta[i])])
        b_i = p.base[i] + p.l1 * e_i
        angle = pose[2] + p.platform_angles[i]
        c_i = pose[:2] - p.l3 * np.array([math.cos(angle), math.sin(angle)])
        q[3 * i : 3 * i + 2] = p.base[i] + 0.5 * p.l1 * e_i
        q[3 * i + 2] = theta[i]
        q[3 * (3 + i) : 3 * (3 + i) + 2] = 0.5 * (b_i + c_i)
        q[3 * (3 + i) + 2] = math.atan2(c_i[1] - b_i[1], c_i[0] - b_i[0])
    q[PLATFORM] = pose
    residual = np.max(np.abs(constraints(p, q)))
    if residual > 1e-9:
        raise ValueError(
            f"pose {pose.tolist()} is not consistent with theta {theta.tolist()}: "
            f"joint mismatch {residual:.3e} m (expected < 1e-9 m)"
        )

    system = np.zeros((NUM_COORDS, NUM_COORDS))
    system[:NUM_CONSTRAINTS] = constraint_jacobian(p, q)
    system[NUM_CONSTRAINTS + np.arange(3), PROXIMAL_ANGLES] = 1.0
    if np.linalg.cond(system) > 1e10:
        raise ValueError(f"theta {theta.tolist()}, pose {pose.tolist()}: singular configuration")
    rhs = np.concatenate([np.zeros(NUM_CONSTRAINTS), theta_dot])
    qdot = np.linalg.solve(system, rhs)
    if pose_dot is not None:
        pose_dot = _vector("pose_dot", pose_dot, 3)
        if not np.allclose(pose_dot, qdot[PLATFORM], rtol=1e-9, atol=1e-12):
            raise ValueError(
                f"pose_dot {pose_dot.tolist()} is not consistent with theta_dot "
                f"{theta_dot.tolist()}: the constraints give {qdot[PLATFORM].tolist()}"
            )
    return q, qdot


def reference_theta_ddot(p, theta, theta_dot, pose, tau) -> np.ndarray:
    """Actuated joint accelerations theta_ddot (3,) [rad/s^2] under joint torques tau [N m],
    from the KKT solve in maximal coordinates."""
    q, qdot = maximal_state(p, theta, theta_dot, pose)
    qdd, _ = maximal_accelerations(p, q, qdot, tau)
    return qdd[PROXIMAL_ANGLES]


def reference_mass_matrix(p, theta, pose) -> np.ndarray:
    """Joint-space mass matrix M (3, 3) [kg m^2] (the M of paper Eq. 5).

    At zero velocity and zero gravity, theta_ddot = M^-1 tau, so the accelerations under unit
    torques are the columns of M^-1.
    """
    p_no_gravity = p.replace(gravity=np.zeros(2))
    q, qdot = maximal_state(p_no_gravity, theta, np.zeros(3), pose)
    inverse = np.column_stack(
        [
            maximal_accelerations(p_no_gravity, q, qdot, unit)[0][PROXIMAL_ANGLES]
            for unit in np.eye(3)
        ]
    )
    return np.linalg.inv(inverse)


def reference_bias(p, theta, theta_dot, pose) -> np.ndarray:
    """h = C theta_dot + G (3,) [N m] of paper Eq. 5: with zero torque theta_ddot0 = -M^-1 h,
    so h = -M theta_ddot0."""
    mass = reference_mass_matrix(p, theta, pose)
    return -mass @ reference_theta_ddot(p, theta, theta_dot, pose, np.zeros(3))


def kinetic_energy_maximal(p, qdot) -> float:
    """T = 1/2 qdot^T Mq qdot [J]."""
    qdot = _vector("qdot", qdot, NUM_COORDS)
    return 0.5 * float(qdot @ mass_matrix_maximal(p) @ qdot)


def potential_energy_maximal(p, q) -> float:
    """V = -sum_k m_k g . r_k [J] (zero at the origin)."""
    q = _vector("q", q, NUM_COORDS)
    centres = q.reshape(NUM_BODIES, 3)[:, :2]
    return -float(np.sum(p.masses * (centres @ np.asarray(p.gravity, dtype=float))))


def kinetic_energy(p, theta, theta_dot, pose) -> float:
    """Kinetic energy [J] of all seven bodies at (theta, theta_dot, pose)."""
    _, qdot = maximal_state(p, theta, theta_dot, pose)
    return kinetic_energy_maximal(p, qdot)


def potential_energy(p, theta, pose) -> float:
    """Gravitational potential energy [J] of the seven bodies (in-plane gravity p.gravity)."""
    q, _ = maximal_state(p, theta, np.zeros(3), pose)
    return potential_energy_maximal(p, q)


def project_state(p, q, qdot, iterations: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Project (q, qdot) back onto Phi = 0 (Gauss-Newton, minimum-norm steps) and onto
    Phi_q qdot = 0 (mass-weighted, so the projection can only remove kinetic energy); used to
    keep a maximal-coordinate integration on the constraint manifold."""
    q = np.array(q, dtype=float)
    for _ in range(iterations):
        jac = constraint_jacobian(p, q)
        q = q - jac.T @ np.linalg.solve(jac @ jac.T, constraints(p, q))
    jac = constraint_jacobian(p, q)
    inv_mass = np.linalg.inv(mass_matrix_maximal(p))
    qdot = np.asarray(qdot, dtype=float)
    correction = inv_mass @ jac.T @ np.linalg.solve(jac @ inv_mass @ jac.T, jac @ qdot)
    return q, qdot - correction
