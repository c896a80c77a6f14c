"""Compiled (numba) physics kernels: the single source of truth for the equations.

Everything here works on one robot at a time with a flat parameter vector ``pk``
(:meth:`RRR3Params.packed`), plus ``*_batch`` loops over robots. The public, validated,
batched API is in :mod:`rrr3_gym.kinematics`, :mod:`rrr3_gym.dynamics` and
:mod:`rrr3_gym.simulator`.

Packed layout of ``pk``::

    0:6   base O_i (x0, y0, x1, y1, x2, y2) [m]     6,7,8  l1, l2, l3 [m]
    9:12  platform angles a_i [rad]                  12:19  masses [kg]
    19:26 inertias about CoM [kg m^2]                26:28  gravity [m/s^2]
    28:31 branch (+1/-1)                              31:34, 34:37 cos a_i, sin a_i

Notation (SPEC §1): s_i = B_i - O_i = l1 (cos th_i, sin th_i) (proximal link),
r_i = C_i - P = -l3 (cos(phi + a_i), sin(phi + a_i)), u_i = C_i - B_i (distal link),
E = rotation by +90 deg, cross(a, b) = a_x b_y - a_y b_x. Twists of planar bodies are
ordered (omega, v_x, v_y) about each body's centre of mass.

Status codes returned by kernels (``STATUS_*``) are turned into typed exceptions by the
Python layer.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)

STATUS_OK = 0
STATUS_UNREACHABLE = 1  # IK: a leg cannot reach its platform joint
STATUS_SINGULAR = 2  # parallel (A) or serial (B) Jacobian lost rank (below threshold)
STATUS_ASSEMBLY = 3  # FK Newton did not converge to the tracked assembly mode
STATUS_DIVERGED = 4  # non-finite or runaway state

# Thresholds of the simulator's health checks, dimensionless (see singularity measures).
PARALLEL_SINGULAR_TOL = 1e-3  # Hadamard ratio |det A| / prod |rows of A|
SERIAL_SINGULAR_TOL = 1e-3  # |sin| of the angle between proximal and distal link
MAX_JOINT_RATE = 1.0e3  # rad/s: beyond this the state is called divergent
FK_STEP_TOL = 1e-8  # (m, rad): Newton step below which FK has converged (error ~ step^2)
FK_MAXIT = 30
FK_MAX_JUMP = 1e-2  # (m, rad): max distance from the predicted pose to the converged one
FK_NEAR_SINGULAR = 0.05  # a failed FK solve closer than this to a singularity is called singular

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")


@njit(**_JIT)
def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


@njit(**_JIT)
def solve3(A, b, x):
    """Solve the 3x3 system A x = b by Cramer's rule; returns det(A) (0 -> x untouched)."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    if det == 0.0:
        return det
    inv = 1.0 / det
    # Rows of the adjugate (transpose of cofactors).
    i00 = c00
    i01 = A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]
    i02 = A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]
    i10 = c01
    i11 = A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]
    i12 = A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]
    i20 = c02
    i21 = A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]
    i22 = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    b0, b1, b2 = b[0], b[1], b[2]
    x[0] = (i00 * b0 + i01 * b1 + i02 * b2) * inv
    x[1] = (i10 * b0 + i11 * b1 + i12 * b2) * inv
    x[2] = (i20 * b0 + i21 * b1 + i22 * b2) * inv
    return det


@njit(**_JIT)
def geometry(pk, th, pose, s, r, u):
    """Fill s_i = B_i - O_i, r_i = C_i - P, u_i = C_i - B_i, each (3, 2) (Eqs. A.4-A.8)."""
    l1 = pk[6]
    l3 = pk[8]
    for i in range(3):
        s[i, 0] = l1 * math.cos(th[i])
        s[i, 1] = l1 * math.sin(th[i])
        ang = pose[2] + pk[9 + i]
        r[i, 0] = -l3 * math.cos(ang)
        r[i, 1] = -l3 * math.sin(ang)
        u[i, 0] = pose[0] + r[i, 0] - (pk[2 * i] + s[i, 0])
        u[i, 1] = pose[1] + r[i, 1] - (pk[2 * i + 1] + s[i, 1])


@njit(**_JIT)
def jacobian_parts(r, s, u, A, Bd):
    """Velocity closure u_i . (dC_i - dB_i) = 0 written A t_p = diag(Bd) th_dot with
    t_p = (xdot, ydot, phidot): rows of A are [u_i, cross(r_i, u_i)], Bd_i = cross(s_i, u_i)."""
    for i in range(3):
        A[i, 0] = u[i, 0]
        A[i, 1] = u[i, 1]
        A[i, 2] = _cross(r[i, 0], r[i, 1], u[i, 0], u[i, 1])
        Bd[i] = _cross(s[i, 0], s[i, 1], u[i, 0], u[i, 1])


@njit(**_JIT)
def closure(pk, th, pose):
    """(s, r, u, A, Bd) of :func:`geometry` and :func:`jacobian_parts` at (th, pose)."""
    s = np.empty((3, 2))
    r = np.empty((3, 2))
    u = np.empty((3, 2))
    A = np.empty((3, 3))
    Bd = np.empty(3)
    geometry(pk, th, pose, s, r, u)
    jacobian_parts(r, s, u, A, Bd)
    return s, r, u, A, Bd


@njit(**_JIT)
def health(pk, A, Bd):
    """(parallel, serial) cheap singularity measures used in the hot loop, in [0, 1]:
    Hadamard ratio |det A_n| of the row-normalised parallel Jacobian, and the smallest
    |sin| of the angle between proximal and distal links (serial, |Bd_i| / (l1 l2))."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    l3 = pk[8]
    prod = 1.0
    for i in range(3):
        prod *= math.sqrt(A[i, 0] ** 2 + A[i, 1] ** 2 + (A[i, 2] / l3) ** 2)
    par = abs(det / l3) / prod if prod > 0.0 else 0.0
    ser = 1.0
    for i in range(3):
        v = abs(Bd[i]) / (pk[6] * pk[7])
        if v < ser:
            ser = v
    return par, ser


@njit(**_JIT)
def ik_one(pk, pose, th):
    """Inverse kinematics, Eqs. A.1-A.8: th_i = alpha_i + branch_i psi_i with
    alpha_i = atan2(y_2i, x_2i) and psi_i = acos((l1^2 - l2^2 + r^2) / (2 l1 r)).
    Returns STATUS_OK or STATUS_UNREACHABLE."""
    l1, l2, l3 = pk[6], pk[7], pk[8]
    for i in range(3):
        ang = pose[2] + pk[9 + i]
        x2 = pose[0] - l3 * math.cos(ang) - pk[2 * i]
        y2 = pose[1] - l3 * math.sin(ang) - pk[2 * i + 1]
        rr = math.sqrt(x2 * x2 + y2 * y2)
        if rr == 0.0:
            return STATUS_UNREACHABLE
        c = (l1 * l1 - l2 * l2 + rr * rr) / (2.0 * l1 * rr)
        if not (abs(c) <= 1.0):
            return STATUS_UNREACHABLE
        th[i] = math.atan2(y2, x2) + pk[28 + i] * math.acos(c)
    return STATUS_OK


@njit(**_JIT)
def fk_newton(pk, th, guess, pose, max_jump):
    """Forward kinematics by Newton's method on the loop closures
    f_i = |C_i(pose) - B_i(th)|^2 - l2^2 = 0 (Eq. A.19 for all legs at once), from ``guess``.
    The Jacobian of f is 2 A (rows [u_i, cross(r_i, u_i)]). Writes ``pose``; returns a
    status code. A converged pose farther than ``max_jump`` (m, rad) from the guess is an
    assembly-mode jump. Scalar code: this runs five times per RK4 step."""
    l1 = pk[6]
    return _fk_core(
        pk, guess[0], guess[1], guess[2], pose, 0, -1, max_jump,
        pk[0] + l1 * math.cos(th[0]), pk[1] + l1 * math.sin(th[0]),
        pk[2] + l1 * math.cos(th[1]), pk[3] + l1 * math.sin(th[1]),
        pk[4] + l1 * math.cos(th[2]), pk[5] + l1 * math.sin(th[2]),
    )  # fmt: skip


@njit(**_JIT)
def _fk_core(pk, gx, gy, gphi, out, o_out, o_trig, max_jump, bx0, by0, bx1, by1, bx2, by2):
    """:func:`fk_newton` from the guess (gx, gy, gphi), given the elbow positions B_i
    (shared with the dynamics); the pose is written to out[o_out:o_out + 3] and, if
    ``o_trig >= 0``, (l3 cos phi, l3 sin phi) of it to out[o_trig:o_trig + 2] for the
    dynamics. Scalars and offsets only: no array views in the hot path."""
    l2, l3 = pk[7], pk[8]
    l2sq = l2 * l2
    x, y, phi = gx, gy, gphi
    ca0, ca1, ca2 = pk[31], pk[32], pk[33]
    sa0, sa1, sa2 = pk[34], pk[35], pk[36]
    for _ in range(FK_MAXIT):
        # r_i = -l3 R(phi) (cos a_i, sin a_i): two trig calls instead of six.
        cp, sp = l3 * math.cos(phi), l3 * math.sin(phi)
        rx0, ry0 = -(cp * ca0 - sp * sa0), -(sp * ca0 + cp * sa0)
        rx1, ry1 = -(cp * ca1 - sp * sa1), -(sp * ca1 + cp * sa1)
        rx2, ry2 = -(cp * ca2 - sp * sa2), -(sp * ca2 + cp * sa2)
        ux0, uy0 = x + rx0 - bx0, y + ry0 - by0
        ux1, uy1 = x + rx1 - bx1, y + ry1 - by1
        ux2, uy2 = x + rx2 - bx2, y + ry2 - by2
        f0 = -0.5 * (ux0 * ux0 + uy0 * uy0 - l2sq)
        f1 = -0.5 * (ux1 * ux1 + uy1 * uy1 - l2sq)
        f2 = -0.5 * (ux2 * ux2 + uy2 * uy2 - l2sq)
        if not (f0 == f0 and f1 == f1 and f2 == f2):
            return STATUS_DIVERGED
        a02 = rx0 * uy0 - ry0 * ux0
        a12 = rx1 * uy1 - ry1 * ux1
        a22 = rx2 * uy2 - ry2 * ux2
        c00 = uy1 * a22 - a12 * uy2
        c01 = a12 * ux2 - ux1 * a22
        c02 = ux1 * uy2 - uy1 * ux2
        det = ux0 * c00 + uy0 * c01 + a02 * c02
        if det == 0.0:
            return STATUS_SINGULAR
        inv = 1.0 / det
        dx = (c00 * f0 + (a02 * uy2 - uy0 * a22) * f1 + (uy0 * a12 - a02 * uy1) * f2) * inv
        dy = (c01 * f0 + (ux0 * a22 - a02 * ux2) * f1 + (a02 * ux1 - ux0 * a12) * f2) * inv
        dp = (c02 * f0 + (uy0 * ux2 - ux0 * uy2) * f1 + (ux0 * uy1 - uy0 * ux1) * f2) * inv
        x += dx
        y += dy
        phi += dp
        # Newton converges quadratically: after a step below FK_STEP_TOL the error left is
        # ~FK_STEP_TOL^2, i.e. at machine precision, so no extra residual evaluation.
        if max(abs(dx), abs(dy), abs(dp)) < FK_STEP_TOL:
            out[o_out], out[o_out + 1], out[o_out + 2] = x, y, phi
            jump = max(abs(x - gx), abs(y - gy), abs(phi - gphi))
            if jump <= max_jump:
                if o_trig >= 0:
                    # cos/sin of phi + dp from those of phi, to O(dp^3) < 1e-24: no trig call
                    h = 0.5 * dp * dp
                    out[o_trig] = cp - sp * dp - h * cp
                    out[o_trig + 1] = sp + cp * dp - h * sp
                return STATUS_OK
            break
    out[o_out], out[o_out + 1], out[o_out + 2] = x, y, phi
    # Rare path: rebuild theta from the elbows to classify the failure.
    th = np.empty(3)
    th[0] = math.atan2(by0 - pk[1], bx0 - pk[0])
    th[1] = math.atan2(by1 - pk[3], bx1 - pk[2])
    th[2] = math.atan2(by2 - pk[5], bx2 - pk[4])
    guess = np.empty(3)
    guess[0], guess[1], guess[2] = gx, gy, gphi
    return _fk_failure(pk, th, guess)


@njit(**_JIT)
def _fk_failure(pk, th, guess):
    """Classify a failed FK solve: near a parallel singularity two assembly modes merge and
    Newton cannot tell them apart, which is a singularity, not a silent mode change."""
    _, _, _, A, Bd = closure(pk, th, guess)
    par, ser = health(pk, A, Bd)
    if par < FK_NEAR_SINGULAR or ser < FK_NEAR_SINGULAR:
        return STATUS_SINGULAR
    return STATUS_ASSEMBLY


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


# ------------------------------------------------------------ fast form (hot path)
# The same Eqs. 5-8 arranged for speed: no T_dot matrix (only the bias accelerations
# T_dot theta_dot are needed), and every temporary in one caller-provided workspace ``ws``
# (numba heap-allocates each small array, which dominated the cost). tests/test_kernels.py
# holds it equal to the readable form above (noc_matrices / dynamics_one).
WS_SIZE = 140
# Offsets into ``ws`` (indexing one array beats slicing views, which numba refcounts).
_S, _R, _U, _BD, _AI, _TM, _F, _MM, _HV, _PB, _POSE = 0, 6, 12, 18, 21, 30, 93, 114, 123, 126, 129
_STH, _STHD = 132, 135  # a stage's theta and theta_dot
_CPH, _SPH = 138, 139  # l3 cos(phi), l3 sin(phi) of the pose at ws[_POSE]


@njit(**_JIT)
def accel_fast(pk, th, thd, pose, tau, thdd, J, ws):
    """theta_ddot = M^-1 (tau - h) with M = T^T M_total T and h = T^T M_total (T_dot thd) -
    T^T W^g (Eqs. 5-8), the bias accelerations T_dot thd obtained from the twice
    differentiated closures A a_p = b (a_p the platform acceleration at theta_ddot = 0).
    Writes J (platform Jacobian). Returns a status code."""
    l1 = pk[6]
    for i in range(3):
        ws[_S + 2 * i] = l1 * math.cos(th[i])
        ws[_S + 2 * i + 1] = l1 * math.sin(th[i])
    for i in range(3):
        ws[_STHD + i] = thd[i]
        ws[_POSE + i] = pose[i]
    ws[_CPH] = pk[8] * math.cos(pose[2])
    ws[_SPH] = pk[8] * math.sin(pose[2])
    return _accel_core(pk, ws, _STHD, _POSE, tau, thdd.reshape((1, 3)), 0, J)


@njit(**_JIT)
def accel_after_step(pk, thd, tau, thdd, J, ws):
    """:func:`accel_fast` at the state the last :func:`rk4_one` call with this ``ws`` just
    reached (its pose and the trig of its angles are still in ``ws``): e.g. the measured
    acceleration before the next step. Bitwise the same as accel_fast up to the last bit
    of cos/sin(phi) (series, error < 1e-24)."""
    for i in range(3):
        ws[_STHD + i] = thd[i]
    return _accel_core(pk, ws, _STHD, _POSE, tau, thdd.reshape((1, 3)), 0, J)


@njit(**_JIT)
def _accel_core(pk, ws, o_thd, o_pose, tau, out, r_out, J):
    """:func:`accel_fast` with s_i = B_i - O_i already in ws[_S:_S + 6] (trig is most of
    the cost, so a stage computes it once for FK and dynamics), the rates and pose read
    from ws[o_thd:o_thd + 3], ws[o_pose:o_pose + 3] and l3 (cos, sin) of phi from
    ws[_CPH], ws[_SPH], theta_ddot written to out[r_out].
    Indices instead of array views: numba reference-counts every view."""
    l1, l2, l3 = pk[6], pk[7], pk[8]
    gx, gy = pk[26], pk[27]
    inv_l2sq = 1.0 / (l2 * l2)
    cp, sp = ws[_CPH], ws[_SPH]  # l3 (cos phi, sin phi), left by the caller (FK or trig)
    for i in range(3):
        # r_i = -l3 R(phi) (cos a_i, sin a_i)
        ws[_R + 2 * i] = -(cp * pk[31 + i] - sp * pk[34 + i])
        ws[_R + 2 * i + 1] = -(sp * pk[31 + i] + cp * pk[34 + i])
        ws[_U + 2 * i] = ws[o_pose + 0] + ws[_R + 2 * i] - pk[2 * i] - ws[_S + 2 * i]
        ws[_U + 2 * i + 1] = (
            ws[o_pose + 1] + ws[_R + 2 * i + 1] - pk[2 * i + 1] - ws[_S + 2 * i + 1]
        )
        ws[_BD + i] = ws[_S + 2 * i] * ws[_U + 2 * i + 1] - ws[_S + 2 * i + 1] * ws[_U + 2 * i]
    # A rows [u_i, cross(r_i, u_i)]; its inverse by the adjugate.
    a00, a01, a02 = ws[_U + 0], ws[_U + 1], ws[_R + 0] * ws[_U + 1] - ws[_R + 1] * ws[_U + 0]
    a10, a11, a12 = ws[_U + 2], ws[_U + 3], ws[_R + 2] * ws[_U + 3] - ws[_R + 3] * ws[_U + 2]
    a20, a21, a22 = ws[_U + 4], ws[_U + 5], ws[_R + 4] * ws[_U + 5] - ws[_R + 5] * ws[_U + 4]
    c00 = a11 * a22 - a12 * a21
    c01 = a12 * a20 - a10 * a22
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    # Health (see :func:`health`): Hadamard ratio of the row-normalised A, serial |sin|.
    prod = (
        math.sqrt(a00 * a00 + a01 * a01 + (a02 / l3) ** 2)
        * math.sqrt(a10 * a10 + a11 * a11 + (a12 / l3) ** 2)
        * math.sqrt(a20 * a20 + a21 * a21 + (a22 / l3) ** 2)
    )
    if not (abs(det / l3) >= PARALLEL_SINGULAR_TOL * prod):
        return STATUS_SINGULAR
    for i in range(3):
        if abs(ws[_BD + i]) < SERIAL_SINGULAR_TOL * l1 * l2:
            return STATUS_SINGULAR
    inv = 1.0 / det
    ws[_AI + 0] = c00 * inv
    ws[_AI + 1] = (a02 * a21 - a01 * a22) * inv
    ws[_AI + 2] = (a01 * a12 - a02 * a11) * inv
    ws[_AI + 3] = c01 * inv
    ws[_AI + 4] = (a00 * a22 - a02 * a20) * inv
    ws[_AI + 5] = (a02 * a10 - a00 * a12) * inv
    ws[_AI + 6] = c02 * inv
    ws[_AI + 7] = (a01 * a20 - a00 * a21) * inv
    ws[_AI + 8] = (a00 * a11 - a01 * a10) * inv
    for k in range(3):
        for j in range(3):
            J[k, j] = ws[_AI + 3 * k + j] * ws[_BD + j]
    xd = J[0, 0] * ws[o_thd + 0] + J[0, 1] * ws[o_thd + 1] + J[0, 2] * ws[o_thd + 2]
    yd = J[1, 0] * ws[o_thd + 0] + J[1, 1] * ws[o_thd + 1] + J[1, 2] * ws[o_thd + 2]
    phid = J[2, 0] * ws[o_thd + 0] + J[2, 1] * ws[o_thd + 1] + J[2, 2] * ws[o_thd + 2]
    # Platform bias acceleration: A a_p = b, b_i = -|w_i|^2 + phid^2 u.r - thd_i^2 u.s.
    b0 = 0.0
    b1 = 0.0
    b2 = 0.0
    for i in range(3):
        wx = xd - phid * ws[_R + 2 * i + 1] + ws[o_thd + i] * ws[_S + 2 * i + 1]
        wy = yd + phid * ws[_R + 2 * i] - ws[o_thd + i] * ws[_S + 2 * i]
        bi = (
            -(wx * wx + wy * wy)
            + phid
            * phid
            * (ws[_U + 2 * i] * ws[_R + 2 * i] + ws[_U + 2 * i + 1] * ws[_R + 2 * i + 1])
            - ws[o_thd + i]
            * ws[o_thd + i]
            * (ws[_U + 2 * i] * ws[_S + 2 * i] + ws[_U + 2 * i + 1] * ws[_S + 2 * i + 1])
        )
        if i == 0:
            b0 = bi
        elif i == 1:
            b1 = bi
        else:
            b2 = bi
    axp = ws[_AI + 0] * b0 + ws[_AI + 1] * b1 + ws[_AI + 2] * b2
    ayp = ws[_AI + 3] * b0 + ws[_AI + 4] * b1 + ws[_AI + 5] * b2
    aphi = ws[_AI + 6] * b0 + ws[_AI + 7] * b1 + ws[_AI + 8] * b2
    # Kept for the RK4 pose predictor: the curvature of the pose along theta_dot.
    ws[_PB], ws[_PB + 1], ws[_PB + 2] = axp, ayp, aphi
    for q in range(63):
        ws[_TM + q] = 0.0
    # Platform (body 7 -> index 6): twist rows (omega, vx, vy) = rows (2, 0, 1) of J.
    m7, I7 = pk[18], pk[25]
    for j in range(3):
        ws[_TM + 54 + j] = J[2, j]
        ws[_TM + 57 + j] = J[0, j]
        ws[_TM + 60 + j] = J[1, j]
    ws[_F + 18] = I7 * aphi
    ws[_F + 19] = m7 * (axp - gx)
    ws[_F + 20] = m7 * (ayp - gy)
    for i in range(3):
        sx, sy = ws[_S + 2 * i], ws[_S + 2 * i + 1]
        rx, ry = ws[_R + 2 * i], ws[_R + 2 * i + 1]
        ux, uy = ws[_U + 2 * i], ws[_U + 2 * i + 1]
        # Proximal link i: omega = thd_i, v = thd_i E s_i / 2; bias accel -thd_i^2 s_i / 2.
        mp = pk[12 + i]  # its inertia enters M only (no bias: omega_dot = 0)
        ws[_TM + 9 * i + i] = 1.0
        ws[_TM + 9 * i + 3 + i] = -0.5 * sy
        ws[_TM + 9 * i + 6 + i] = 0.5 * sx
        ws[_F + 3 * i] = 0.0
        ws[_F + 3 * i + 1] = mp * (-0.5 * ws[o_thd + i] * ws[o_thd + i] * sx - gx)
        ws[_F + 3 * i + 2] = mp * (-0.5 * ws[o_thd + i] * ws[o_thd + i] * sy - gy)
        # Distal link i (body 4+i -> index 3+i): columns of Cdot_i and Bdot_i.
        base = 9 * (3 + i)
        for j in range(3):
            cx = J[0, j] - J[2, j] * ry
            cy = J[1, j] + J[2, j] * rx
            bx = -sy if i == j else 0.0
            by = sx if i == j else 0.0
            ws[_TM + base + j] = (ux * (cy - by) - uy * (cx - bx)) * inv_l2sq
            ws[_TM + base + 3 + j] = 0.5 * (bx + cx)
            ws[_TM + base + 6 + j] = 0.5 * (by + cy)
        # Bias: C''_i = a_p + aphi E r_i - phid^2 r_i, B''_i = -thd_i^2 s_i.
        ccx = axp - aphi * ry - phid * phid * rx
        ccy = ayp + aphi * rx - phid * phid * ry
        bbx = -ws[o_thd + i] * ws[o_thd + i] * sx
        bby = -ws[o_thd + i] * ws[o_thd + i] * sy
        md, Id = pk[15 + i], pk[22 + i]
        ws[_F + 3 * (3 + i)] = Id * (ux * (ccy - bby) - uy * (ccx - bbx)) * inv_l2sq
        ws[_F + 3 * (3 + i) + 1] = md * (0.5 * (bbx + ccx) - gx)
        ws[_F + 3 * (3 + i) + 2] = md * (0.5 * (bby + ccy) - gy)
    for a in range(9):
        ws[_MM + a] = 0.0
    for a in range(3):
        ws[_HV + a] = 0.0
    for bdy in range(7):
        mb, Ib = pk[12 + bdy], pk[19 + bdy]
        o = 9 * bdy
        for a in range(3):
            t0, t1, t2 = ws[_TM + o + a], ws[_TM + o + 3 + a], ws[_TM + o + 6 + a]
            ws[_HV + a] += (
                t0 * ws[_F + 3 * bdy] + t1 * ws[_F + 3 * bdy + 1] + t2 * ws[_F + 3 * bdy + 2]
            )
            for c in range(a, 3):
                ws[_MM + 3 * a + c] += Ib * t0 * ws[_TM + o + c] + mb * (
                    t1 * ws[_TM + o + 3 + c] + t2 * ws[_TM + o + 6 + c]
                )
    return solve_stored(ws, tau, out, r_out)


@njit(**_JIT)
def solve_stored(ws, tau, out, r_out):
    """theta_ddot = M^-1 (tau - h) into out[r_out] with M and h = C thd + G left in ``ws``
    by the last :func:`accel_fast` (neither depends on tau: a second torque at the same
    state costs one 3x3 solve). M is symmetric: solved by the adjugate."""
    m00, m01, m02, m11, m12, m22 = (
        ws[_MM + 0],
        ws[_MM + 1],
        ws[_MM + 2],
        ws[_MM + 4],
        ws[_MM + 5],
        ws[_MM + 8],
    )
    q0, q1, q2 = tau[0] - ws[_HV + 0], tau[1] - ws[_HV + 1], tau[2] - ws[_HV + 2]
    d00 = m11 * m22 - m12 * m12
    d01 = m02 * m12 - m01 * m22
    d02 = m01 * m12 - m02 * m11
    d11 = m00 * m22 - m02 * m02
    d12 = m01 * m02 - m00 * m12
    d22 = m00 * m11 - m01 * m01
    detm = m00 * d00 + m01 * d01 + m02 * d02
    if not (detm > 0.0):
        return STATUS_SINGULAR
    im = 1.0 / detm
    out[r_out, 0] = (d00 * q0 + d01 * q1 + d02 * q2) * im
    out[r_out, 1] = (d01 * q0 + d11 * q1 + d12 * q2) * im
    out[r_out, 2] = (d02 * q0 + d12 * q1 + d22 * q2) * im
    for a in range(3):
        if not math.isfinite(out[r_out, a]):
            return STATUS_DIVERGED
    return STATUS_OK


@njit(**_JIT)
def _stage(pk, th0, thd0, pose0, J0, kb, r_k, h, tau, r_out, ws, J):
    """One RK4 stage at (th0 + h kb[r_k], thd0 + h kb[r_k + 1]): the pose is tracked by
    Newton from the second-order prediction pose0 + J0 (th - th0) + h^2 bias0 / 2 (bias0 =
    Jdot thd0 in kb[10], the pose's curvature along the motion; error O(h^3), so one Newton
    step converges), then Eq. 5 gives the derivatives kb[r_out] = thd, kb[r_out + 1] = thdd.
    Rows and offsets instead of array views (numba reference-counts every view)."""
    l1 = pk[6]
    for a in range(3):
        th = th0[a] + h * kb[r_k, a]
        ws[_STH + a] = th
        ws[_STHD + a] = thd0[a] + h * kb[r_k + 1, a]
        kb[r_out, a] = ws[_STHD + a]
        ws[_S + 2 * a] = l1 * math.cos(th)
        ws[_S + 2 * a + 1] = l1 * math.sin(th)
    d0, d1, d2 = ws[_STH] - th0[0], ws[_STH + 1] - th0[1], ws[_STH + 2] - th0[2]
    c = 0.5 * h * h
    code = _fk_core(
        pk,
        pose0[0] + J0[0, 0] * d0 + J0[0, 1] * d1 + J0[0, 2] * d2 + c * kb[10, 0],
        pose0[1] + J0[1, 0] * d0 + J0[1, 1] * d1 + J0[1, 2] * d2 + c * kb[10, 1],
        pose0[2] + J0[2, 0] * d0 + J0[2, 1] * d1 + J0[2, 2] * d2 + c * kb[10, 2],
        ws, _POSE, _CPH, FK_MAX_JUMP,
        pk[0] + ws[_S], pk[1] + ws[_S + 1], pk[2] + ws[_S + 2],
        pk[3] + ws[_S + 3], pk[4] + ws[_S + 4], pk[5] + ws[_S + 5],
    )  # fmt: skip
    if code != STATUS_OK:
        return code
    return _accel_core(pk, ws, _STHD, _POSE, tau, kb, r_out + 1, J)


@njit(**_JIT)
def rk4_one(pk, th, thd, pose, tau, dt, ws, kb, J0, J, warm=False):
    """One classical RK4 step of (th, thd) under a constant joint torque ``tau`` [Nm] over
    ``dt`` [s]; the pose is re-solved by FK at every stage, so the loop closures never
    drift. Updates th, thd, pose in place only on success; returns a status code.
    Buffers: ``ws`` (RK_WS_SIZE,), ``kb`` (RK_KB_ROWS, 3), ``J0``, ``J`` (3, 3).
    ``warm=True``: the caller has just called :func:`accel_fast` at this same state with
    this ``ws`` and ``J0`` as its J (e.g. to measure the acceleration under another
    torque), so stage 1 reuses its M, h, J and bias (bitwise the same result)."""
    # kb rows: 0-7 k1a k1b k2a k2b k3a k3b k4a k4b; 8 new th; 9 new thd; 10 bias0.
    # Stage 1 at the current state: the pose is already exact, only J0 and k1 are needed.
    l1 = pk[6]
    for a in range(3):
        kb[0, a] = thd[a]
    if warm:
        code = solve_stored(ws, tau, kb, 1)
    else:
        for a in range(3):
            ws[_STHD + a] = thd[a]
            ws[_POSE + a] = pose[a]
            ws[_S + 2 * a] = l1 * math.cos(th[a])
            ws[_S + 2 * a + 1] = l1 * math.sin(th[a])
        ws[_CPH] = pk[8] * math.cos(pose[2])
        ws[_SPH] = pk[8] * math.sin(pose[2])
        code = _accel_core(pk, ws, _STHD, _POSE, tau, kb, 1, J0)
    if code != STATUS_OK:
        return code
    for a in range(3):
        kb[10, a] = ws[_PB + a]
    for r_k, h, r_out in ((0, 0.5 * dt, 2), (2, 0.5 * dt, 4), (4, dt, 6)):
        code = _stage(pk, th, thd, pose, J0, kb, r_k, h, tau, r_out, ws, J)
        if code != STATUS_OK:
            return code
    c = dt / 6.0
    for a in range(3):
        kb[8, a] = th[a] + c * (kb[0, a] + 2.0 * kb[2, a] + 2.0 * kb[4, a] + kb[6, a])
        kb[9, a] = thd[a] + c * (kb[1, a] + 2.0 * kb[3, a] + 2.0 * kb[5, a] + kb[7, a])
        if not (math.isfinite(kb[9, a]) and abs(kb[9, a]) < MAX_JOINT_RATE):
            return STATUS_DIVERGED
    d0, d1, d2 = kb[8, 0] - th[0], kb[8, 1] - th[1], kb[8, 2] - th[2]
    h2 = 0.5 * dt * dt
    # The prediction + Newton below repeats _stage's on purpose: factored into one helper
    # (even inline="always") it measured 8-10% slower per env step (interleaved runs, numba
    # caches cleared).
    for a in range(3):
        # kept in ws with the pose: the next measurement at this state reuses them
        ws[_S + 2 * a] = l1 * math.cos(kb[8, a])
        ws[_S + 2 * a + 1] = l1 * math.sin(kb[8, a])
    code = _fk_core(
        pk,
        pose[0] + J0[0, 0] * d0 + J0[0, 1] * d1 + J0[0, 2] * d2 + h2 * kb[10, 0],
        pose[1] + J0[1, 0] * d0 + J0[1, 1] * d1 + J0[1, 2] * d2 + h2 * kb[10, 1],
        pose[2] + J0[2, 0] * d0 + J0[2, 1] * d1 + J0[2, 2] * d2 + h2 * kb[10, 2],
        ws, _POSE, _CPH, FK_MAX_JUMP,
        pk[0] + ws[_S], pk[1] + ws[_S + 1], pk[2] + ws[_S + 2],
        pk[3] + ws[_S + 3], pk[4] + ws[_S + 4], pk[5] + ws[_S + 5],
    )  # fmt: skip
    if code != STATUS_OK:
        return code
    for a in range(3):
        th[a] = kb[8, a]
        thd[a] = kb[9, a]
        pose[a] = ws[_POSE + a]
    return STATUS_OK


RK_WS_SIZE = WS_SIZE
RK_KB_ROWS = 11


@njit(**_JIT)
def rk4_robot(pk, th, thd, pose, tau, dt, n_steps, t, ws, kb, J0, J):
    """``n_steps`` RK4 steps of one robot (rows of the batch arrays); returns the status
    and advances t[0] by dt per completed step."""
    for _ in range(n_steps):
        code = rk4_one(pk, th, thd, pose, tau, dt, ws, kb, J0, J)
        if code != STATUS_OK:
            return code
        t[0] += dt
    return STATUS_OK


# ---------------------------------------------------------------- batched loops
@njit(**_JIT)
def rk4_batch(pk, th, thd, pose, tau, dt, n_steps, status, t):
    """``n_steps`` RK4 steps of dt for N robots (arrays (N, 3)) under a torque held over
    them; ``pk`` is (31,) shared or (N, 31) per robot. Robots whose status is non-zero are
    skipped (frozen); t (N,) advances for the others. Returns the number of robots that
    failed during this call."""
    n = th.shape[0]
    shared = pk.ndim == 1
    ws = np.empty(RK_WS_SIZE)
    kb = np.empty((RK_KB_ROWS, 3))
    J0 = np.empty((3, 3))
    J = np.empty((3, 3))
    failed = 0
    for i in range(n):
        if status[i] != STATUS_OK:
            continue
        pki = pk if shared else pk[i]
        code = rk4_robot(
            pki, th[i], thd[i], pose[i], tau[i], dt, n_steps, t[i : i + 1], ws, kb, J0, J
        )
        if code != STATUS_OK:
            status[i] = code
            failed += 1
    return failed


@njit(cache=True, nogil=True, parallel=True)
def rk4_batch_parallel(pk, th, thd, pose, tau, dt, n_steps, status, t, n_chunks):
    """:func:`rk4_batch` with the robots split in contiguous chunks over the numba threads
    (each robot's result is bitwise the same as in the serial loop: robots are independent).
    ``n_chunks``: how many chunks (a few per thread). Returns the number of new failures."""
    n = th.shape[0]
    n_chunks = max(1, min(n, n_chunks))
    failed = np.zeros(n_chunks, dtype=np.int64)
    for c in prange(n_chunks):
        lo = c * n // n_chunks
        hi = (c + 1) * n // n_chunks
        # Two calls, not one with a conditional argument: a shared (31,) pk and a per-robot
        # (N, 31) pk are different numba types.
        failed[c] = (
            rk4_batch(
                pk,
                th[lo:hi],
                thd[lo:hi],
                pose[lo:hi],
                tau[lo:hi],
                dt,
                n_steps,
                status[lo:hi],
                t[lo:hi],
            )
            if pk.ndim == 1
            else rk4_batch(
                pk[lo:hi],
                th[lo:hi],
                thd[lo:hi],
                pose[lo:hi],
                tau[lo:hi],
                dt,
                n_steps,
                status[lo:hi],
                t[lo:hi],
            )
        )
    return failed.sum()


@njit(**_JIT)
def accel_batch(pk, th, thd, pose, tau, thdd, status):
    n = th.shape[0]
    shared = pk.ndim == 1
    J = np.empty((3, 3))
    ws = np.empty(WS_SIZE)
    for i in range(n):
        pki = pk if shared else pk[i]
        status[i] = accel_fast(pki, th[i], thd[i], pose[i], tau[i], thdd[i], J, ws)


@njit(**_JIT)
def dynamics_batch(pk, th, thd, pose, M, C, G, J, health_out):
    n = th.shape[0]
    for i in range(n):
        par, ser = dynamics_one(pk, th[i], thd[i], pose[i], M[i], C[i], G[i], J[i])
        health_out[i, 0] = par
        health_out[i, 1] = ser


@njit(**_JIT)
def noc_batch(pk, th, thd, pose, T, Td, J, health_out):
    n = th.shape[0]
    for i in range(n):
        par, ser = noc_matrices(pk, th[i], thd[i], pose[i], T[i], Td[i], J[i])
        health_out[i, 0] = par
        health_out[i, 1] = ser


@njit(**_JIT)
def ik_batch(pk, pose, th, status):
    for i in range(pose.shape[0]):
        status[i] = ik_one(pk, pose[i], th[i])
