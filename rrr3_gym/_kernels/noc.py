"""The readable NOC dynamics of one robot (Eqs. 1-8 with explicit T and T_dot): the
reference every fast kernel is held to (tests/test_dynamics.py)."""

from __future__ import annotations

import numpy as np
from numba import njit

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from rrr3_gym._kernels.closure import _JIT, _cross, closure, health, solve3


@njit(**_JIT)
def noc_matrices(pk, th, thd, pose, T, Td, J):
    """The natural orthogonal complement T (21x3) and its time derivative Td (21x3):
    stacked body twists t = T th_dot (Eq. 1), bodies 1-3 proximal, 4-6 distal, 7 platform,
    each twist (omega, v_x, v_y) of the centre of mass. Also writes the platform Jacobian
    J (3x3), (xdot, ydot, phidot) = J th_dot. Returns the health measures
    (parallel, serial) (see :func:`health`); parallel = 0 means A is singular."""
    s, r, u, A, Bd = closure(pk, th, pose)
    par, ser = health(pk, A, Bd)
    if par == 0.0:
        return par, ser
    # J = A^-1 diag(Bd): columns solve A J_j = Bd_j e_j.
    col = np.empty(3)
    e = np.zeros(3)
    for j in range(3):
        e[:] = 0.0
        e[j] = Bd[j]
        solve3(A, e, col)
        for k in range(3):
            J[k, j] = col[k]
    # Actual velocities: platform twist, sdot_i = thd_i E s_i, rdot_i = phid E r_i,
    # w_i = udot_i = Cdot_i - Bdot_i.
    tp = np.zeros(3)
    for k in range(3):
        for j in range(3):
            tp[k] += J[k, j] * thd[j]
    phid = tp[2]
    sd = np.empty((3, 2))
    rd = np.empty((3, 2))
    w = np.empty((3, 2))
    for i in range(3):
        sd[i, 0] = -thd[i] * s[i, 1]
        sd[i, 1] = thd[i] * s[i, 0]
        rd[i, 0] = -phid * r[i, 1]
        rd[i, 1] = phid * r[i, 0]
        w[i, 0] = tp[0] + rd[i, 0] - sd[i, 0]
        w[i, 1] = tp[1] + rd[i, 1] - sd[i, 1]
    # Jdot = A^-1 (diag(Bd_dot) - A_dot J), from differentiating A J = diag(Bd).
    Ad = np.empty((3, 3))
    Bdd = np.empty(3)
    for i in range(3):
        Ad[i, 0] = w[i, 0]
        Ad[i, 1] = w[i, 1]
        Ad[i, 2] = _cross(rd[i, 0], rd[i, 1], u[i, 0], u[i, 1]) + _cross(
            r[i, 0], r[i, 1], w[i, 0], w[i, 1]
        )
        Bdd[i] = _cross(sd[i, 0], sd[i, 1], u[i, 0], u[i, 1]) + _cross(
            s[i, 0], s[i, 1], w[i, 0], w[i, 1]
        )
    Jd = np.empty((3, 3))
    rhs = np.empty(3)
    for j in range(3):
        for i in range(3):
            rhs[i] = (Bdd[j] if i == j else 0.0) - (
                Ad[i, 0] * J[0, j] + Ad[i, 1] * J[1, j] + Ad[i, 2] * J[2, j]
            )
        solve3(A, rhs, col)
        for k in range(3):
            Jd[k, j] = col[k]
    inv_l2sq = 1.0 / (pk[7] * pk[7])
    for b in range(21):
        for j in range(3):
            T[b, j] = 0.0
            Td[b, j] = 0.0
    for i in range(3):
        # Proximal link i: omega = thd_i; CoM velocity = thd_i E s_i / 2.
        T[3 * i, i] = 1.0
        T[3 * i + 1, i] = -0.5 * s[i, 1]
        T[3 * i + 2, i] = 0.5 * s[i, 0]
        Td[3 * i + 1, i] = -0.5 * sd[i, 1]
        Td[3 * i + 2, i] = 0.5 * sd[i, 0]
    for j in range(3):
        # Platform (body 7, rows 18:21).
        T[18, j] = J[2, j]
        T[19, j] = J[0, j]
        T[20, j] = J[1, j]
        Td[18, j] = Jd[2, j]
        Td[19, j] = Jd[0, j]
        Td[20, j] = Jd[1, j]
        for i in range(3):
            # Column j of Cdot_i = J_p,j + J_phi,j E r_i, of Bdot_i = delta_ij E s_i.
            cx = J[0, j] - J[2, j] * r[i, 1]
            cy = J[1, j] + J[2, j] * r[i, 0]
            cdx = Jd[0, j] - Jd[2, j] * r[i, 1] - J[2, j] * rd[i, 1]
            cdy = Jd[1, j] + Jd[2, j] * r[i, 0] + J[2, j] * rd[i, 0]
            bx = -s[i, 1] if i == j else 0.0
            by = s[i, 0] if i == j else 0.0
            bdx = -sd[i, 1] if i == j else 0.0
            bdy = sd[i, 0] if i == j else 0.0
            wx = cx - bx
            wy = cy - by
            wdx = cdx - bdx
            wdy = cdy - bdy
            row = 9 + 3 * i  # distal link i: omega = cross(u_i, w_i) / l2^2
            T[row, j] = _cross(u[i, 0], u[i, 1], wx, wy) * inv_l2sq
            T[row + 1, j] = 0.5 * (bx + cx)
            T[row + 2, j] = 0.5 * (by + cy)
            Td[row, j] = (
                _cross(w[i, 0], w[i, 1], wx, wy) + _cross(u[i, 0], u[i, 1], wdx, wdy)
            ) * inv_l2sq
            Td[row + 1, j] = 0.5 * (bdx + cdx)
            Td[row + 2, j] = 0.5 * (bdy + cdy)
    return par, ser


@njit(**_JIT)
def dynamics_one(pk, th, thd, pose, M, C, G, J):
    """Joint-space NOC dynamics, Eqs. 5-8:
        M = T^T M_total T,  C = T^T M_total Tdot + T^T Omega M_total T,  G = -T^T W^g,
    with M_total = diag(I_b, m_b, m_b) over the 7 bodies (Eq. 2) and W^g the gravity wrench
    (0, m_b g) of each body (Eq. 4). For planar bodies the Omega term (omega x I omega) is
    identically zero, so C = T^T M_total Tdot. Returns the health measures."""
    T = np.empty((21, 3))
    Td = np.empty((21, 3))
    par, ser = noc_matrices(pk, th, thd, pose, T, Td, J)
    if par == 0.0:
        return par, ser
    for a in range(3):
        G[a] = 0.0
        for c in range(3):
            M[a, c] = 0.0
            C[a, c] = 0.0
    gx, gy = pk[26], pk[27]
    for bdy in range(7):
        mb = pk[12 + bdy]
        Ib = pk[19 + bdy]
        for a in range(3):
            t0, t1, t2 = T[3 * bdy, a], T[3 * bdy + 1, a], T[3 * bdy + 2, a]
            G[a] -= mb * (t1 * gx + t2 * gy)
            for c in range(3):
                M[a, c] += Ib * t0 * T[3 * bdy, c] + mb * (
                    t1 * T[3 * bdy + 1, c] + t2 * T[3 * bdy + 2, c]
                )
                C[a, c] += Ib * t0 * Td[3 * bdy, c] + mb * (
                    t1 * Td[3 * bdy + 1, c] + t2 * Td[3 * bdy + 2, c]
                )
    return par, ser
