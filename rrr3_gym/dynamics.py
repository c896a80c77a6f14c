"""Joint-space dynamics by the Natural Orthogonal Complement (paper Section 2.3, Eqs. 1-8).

The 7 bodies' twists (omega, v_x, v_y) about their centres of mass are stacked as
t = T(q) theta_dot, T the natural orthogonal complement of the closure constraints. With
M_total = diag(I_b, m_b, m_b) (Eq. 2) and the gravity wrench W^g (Eq. 4), Eqs. 5-8 give

    M(q) theta_ddot + C(q, q_dot) theta_dot + G(q) = tau,
    M = T^T M_total T,  C = T^T M_total T_dot (+ T^T Omega M_total T = 0 in the plane),
    G = -T^T W^g.

The equations are compiled once in :mod:`rrr3_gym._kernels` (shared with the simulator).
"""

from __future__ import annotations

import numpy as np

from rrr3_gym import _kernels as K
from rrr3_gym._validate import triple_batches
from rrr3_gym.errors import DivergenceError, SingularityError
from rrr3_gym.params import RRR3Params, check_params
from rrr3_gym.realism import plant_extras

__all__ = [
    "joint_space_dynamics",
    "forward_dynamics",
    "noc_matrices",
    "kinetic_energy",
    "potential_energy",
]


def _prepare(p, **named):
    p = check_params(p)
    arrays, batch = triple_batches(**named)
    return p, arrays, batch


def _singular_error(th, ps, health, k):
    return SingularityError(
        f"singular configuration at theta={th[k].tolist()}, pose={ps[k].tolist()}: "
        f"parallel measure {health[k, 0]:.3g}, serial measure {health[k, 1]:.3g} (0 = singular)"
    )


def noc_matrices(p: RRR3Params, theta, theta_dot, pose) -> tuple[np.ndarray, np.ndarray]:
    """The NOC matrix T (..., 21, 3) and its time derivative T_dot (..., 21, 3) (Eq. 1):
    rows 3b..3b+2 are body b's twist (omega [rad/s], v_x, v_y [m/s]) per unit joint rate,
    bodies 1-3 proximal, 4-6 distal, 7 platform."""
    p, (th, thd, ps), batch = _prepare(p, theta=theta, theta_dot=theta_dot, pose=pose)
    n = len(th)
    T = np.empty((n, 21, 3))
    Td = np.empty((n, 21, 3))
    J = np.empty((n, 3, 3))
    health = np.empty((n, 2))
    K.noc_batch(p.packed(), th, thd, ps, T, Td, J, health)
    if np.any(health[:, 0] < K.PARALLEL_SINGULAR_TOL):
        raise _singular_error(th, ps, health, int(np.argmin(health[:, 0])))
    return T.reshape((*batch, 21, 3)), Td.reshape((*batch, 21, 3))


def joint_space_dynamics(p: RRR3Params, theta, theta_dot, pose):
    """(M, C, G) of Eqs. 5-8: M (..., 3, 3) [kg m^2], C (..., 3, 3) [kg m^2/s],
    G (..., 3) [Nm], so that M theta_ddot + C theta_dot + G = tau [Nm].

    ``pose`` (..., 3) must be the platform pose of ``theta`` (it fixes the assembly mode).
    Raises SingularityError at a parallel singularity."""
    p, (th, thd, ps), batch = _prepare(p, theta=theta, theta_dot=theta_dot, pose=pose)
    n = len(th)
    M = np.empty((n, 3, 3))
    C = np.empty((n, 3, 3))
    G = np.empty((n, 3))
    J = np.empty((n, 3, 3))
    health = np.empty((n, 2))
    K.dynamics_batch(p.packed(), th, thd, ps, M, C, G, J, health)
    if np.any(health[:, 0] < K.PARALLEL_SINGULAR_TOL):
        raise _singular_error(th, ps, health, int(np.argmin(health[:, 0])))
    return M.reshape((*batch, 3, 3)), C.reshape((*batch, 3, 3)), G.reshape((*batch, 3))


def forward_dynamics(
    p: RRR3Params, theta, theta_dot, tau, pose, *, friction=None, payload=None
) -> np.ndarray:
    """Joint accelerations theta_ddot (..., 3) [rad/s^2] from Eq. 5:
    theta_ddot = M^-1 (tau - C theta_dot - G), tau (..., 3) [Nm].

    ``friction`` (:class:`~rrr3_gym.realism.Friction` or a dict): its torques at the
    motors and passive joints are added (the plant of :class:`~rrr3_gym.simulator.Simulator`);
    ``payload`` (:class:`~rrr3_gym.realism.Payload` or a dict): M and C of the loaded
    platform (its ``at`` is ignored here: the payload is on).

    Raises SingularityError within the simulator's singularity thresholds
    (``_kernels.PARALLEL_SINGULAR_TOL``, ``SERIAL_SINGULAR_TOL``)."""
    p, (th, thd, ps, tq), batch = _prepare(p, theta=theta, theta_dot=theta_dot, pose=pose, tau=tau)
    n = len(th)
    out = np.empty((n, 3))
    status = np.zeros(n, dtype=np.int64)
    if friction is None and payload is None:
        K.accel_batch(p.packed(), th, thd, ps, tq, out, status)
    else:
        X = np.repeat(plant_extras(friction, payload)[None], n, axis=0)
        K.accel_plant_batch(p.packed(), X, th, thd, ps, tq, np.full(n, np.inf), out, status)
    bad = np.flatnonzero(status)
    if bad.size:
        k = int(bad[0])
        if status[k] == K.STATUS_DIVERGED:
            raise DivergenceError(f"non-finite acceleration at theta={th[k].tolist()}")
        s_par, s_ser = _health(p, th[k], ps[k])
        raise SingularityError(
            f"singular configuration at theta={th[k].tolist()}, pose={ps[k].tolist()}: "
            f"parallel measure {s_par:.3g} (threshold {K.PARALLEL_SINGULAR_TOL}), serial measure "
            f"{s_ser:.3g} (threshold {K.SERIAL_SINGULAR_TOL})"
        )
    return out.reshape((*batch, 3))


def _health(p, th, ps):
    """(parallel, serial) singularity measures of one state (``_kernels.health``)."""
    pk = p.packed()
    _, _, _, A, Bd = K.closure(pk, th, ps)
    return K.health(pk, A, Bd)


def kinetic_energy(p: RRR3Params, theta, theta_dot, pose) -> np.ndarray:
    """Kinetic energy (...,) [J] = 1/2 theta_dot^T M theta_dot."""
    M, _, _ = joint_space_dynamics(p, theta, theta_dot, pose)
    thd = np.asarray(theta_dot, dtype=float)
    return 0.5 * np.einsum("...i,...ij,...j->...", thd, M, thd)


def potential_energy(p: RRR3Params, theta, pose) -> np.ndarray:
    """Gravitational potential energy (...,) [J] = -sum_b m_b g . r_b of the bodies'
    centres of mass (zero for the default out-of-plane gravity)."""
    from rrr3_gym.kinematics import leg_points

    p = check_params(p)
    elbow, joint = leg_points(p, theta, pose)
    prox = 0.5 * (p.base + elbow)
    dist = 0.5 * (elbow + joint)
    P = np.asarray(pose, dtype=float)[..., :2]
    g = p.gravity
    return -(
        np.einsum("i,...ij,j->...", p.masses[:3], prox, g)
        + np.einsum("i,...ij,j->...", p.masses[3:6], dist, g)
        + p.masses[6] * (P @ g)
    )
