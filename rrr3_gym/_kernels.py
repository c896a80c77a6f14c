"""Compiled (numba) physics kernels: the single source of truth for the equations.

Three parts: the readable form (one robot, small arrays: :func:`noc_matrices`,
:func:`dynamics_one`, the reference the tests hold everything else to); the fast form
(:func:`_accel_body`, scalars only) and the lanes kernels that run it, FK Newton and RK4
for up to :data:`LANES` robots at once in SIMD (:func:`rk4_lanes`); and ``*_batch`` loops
over robots. All take a flat parameter vector ``pk`` (:meth:`RRR3Params.packed`). The
public, validated, batched API is in :mod:`rrr3_gym.kinematics`, :mod:`rrr3_gym.dynamics`
and :mod:`rrr3_gym.simulator`.

Packed layout of ``pk``::

    0:6   base O_i (x0, y0, x1, y1, x2, y2) [m]     6,7,8  l1, l2, l3 [m]
    9:12  platform angles a_i [rad]                  12:19  masses [kg]
    19:26 inertias about CoM [kg m^2]                26:28  gravity [m/s^2]
    28:31 branch (+1/-1)                              31:34, 34:37 cos a_i, sin a_i

The plant (:mod:`rrr3_gym.realism`): ``*_plant_*`` entry points beside the kernels above
(whose signatures and bits are unchanged) take ``plant`` flags: PLANT_PER_LANE, each lane
reads its own packed parameters from rows R_PK of ``W`` (robots of different masses or
link lengths share one SIMD block: :func:`load_params_lanes`); PLANT_EXTRAS, each lane's
friction and payload from rows R_X (layout ``X_*``, :func:`load_extras_lanes`,
:func:`rrr3_gym.realism.plant_extras`): the motor friction is a torque of the stage's own
rates, added before every dynamics evaluation (:func:`friction_lanes`); the payload (an
8th body, :func:`_payload_lane`) and the passive joints' friction (:func:`_passive_lane`)
are added to (M, h) after it and solved again. ``plant = 0`` runs exactly today's code.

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
from rrr3_gym._layout import offsets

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


@njit(inline="always", **_JIT)
def _fk_consts(pk):
    """(l2^2, cos a_i, sin a_i): the parameters of :func:`_newton_step`, loaded once
    outside the loops (so that they stay in registers)."""
    return pk[7] * pk[7], pk[31], pk[32], pk[33], pk[34], pk[35], pk[36]


@njit(inline="always", **_JIT)
def _closure_terms(geo, x, y, cp, sp, bx0, by0, bx1, by1, bx2, by2):
    """The closure geometry at the pose (x, y, phi), (cp, sp) = l3 (cos, sin) phi, elbows
    B_i: r_i = C_i - P = -l3 R(phi) (cos a_i, sin a_i), u_i = C_i - B_i, the third column
    cross(r_i, u_i) of A (rows [u_i, cross(r_i, u_i)], Eqs. A.9-A.10), the cofactors of its
    first row and det A. ``geo``: :func:`_fk_consts`."""
    _, ca0, ca1, ca2, sa0, sa1, sa2 = geo
    rx0, ry0 = -(cp * ca0 - sp * sa0), -(sp * ca0 + cp * sa0)
    rx1, ry1 = -(cp * ca1 - sp * sa1), -(sp * ca1 + cp * sa1)
    rx2, ry2 = -(cp * ca2 - sp * sa2), -(sp * ca2 + cp * sa2)
    ux0, uy0 = x + rx0 - bx0, y + ry0 - by0
    ux1, uy1 = x + rx1 - bx1, y + ry1 - by1
    ux2, uy2 = x + rx2 - bx2, y + ry2 - by2
    a02 = rx0 * uy0 - ry0 * ux0
    a12 = rx1 * uy1 - ry1 * ux1
    a22 = rx2 * uy2 - ry2 * ux2
    c00 = uy1 * a22 - a12 * uy2
    c01 = a12 * ux2 - ux1 * a22
    c02 = ux1 * uy2 - uy1 * ux2
    det = ux0 * c00 + uy0 * c01 + a02 * c02
    return (rx0, ry0, rx1, ry1, rx2, ry2, ux0, uy0, ux1, uy1, ux2, uy2, a02, a12, a22,
            c00, c01, c02, det)  # fmt: skip


@njit(inline="always", **_JIT)
def _newton_step(geo, x, y, cp, sp, bx0, by0, bx1, by1, bx2, by2):
    """One Newton step (dx, dy, dphi) on the loop closures f_i = |C_i - B_i|^2 - l2^2 = 0
    (Eq. A.19 for all legs at once; Jacobian 2 A, rows [u_i, cross(r_i, u_i)]) at the
    pose (x, y, phi) with (cp, sp) = l3 (cos, sin) phi and elbows B_i; also whether the
    residuals were finite and det A. ``geo``: :func:`_fk_consts`."""
    (_, _, _, _, _, _, ux0, uy0, ux1, uy1, ux2, uy2, a02, a12, a22, c00, c01, c02,
     det) = _closure_terms(geo, x, y, cp, sp, bx0, by0, bx1, by1, bx2, by2)  # fmt: skip
    l2sq = geo[0]
    f0 = -0.5 * (ux0 * ux0 + uy0 * uy0 - l2sq)
    f1 = -0.5 * (ux1 * ux1 + uy1 * uy1 - l2sq)
    f2 = -0.5 * (ux2 * ux2 + uy2 * uy2 - l2sq)
    inv = 1.0 / det
    dx = (c00 * f0 + (a02 * uy2 - uy0 * a22) * f1 + (uy0 * a12 - a02 * uy1) * f2) * inv
    dy = (c01 * f0 + (ux0 * a22 - a02 * ux2) * f1 + (a02 * ux1 - ux0 * a12) * f2) * inv
    dp = (c02 * f0 + (uy0 * ux2 - ux0 * uy2) * f1 + (ux0 * uy1 - uy0 * ux1) * f2) * inv
    return dx, dy, dp, (f0 == f0 and f1 == f1 and f2 == f2), det


@njit(**_JIT)
def fk_newton(pk, th, guess, pose, max_jump):
    """Forward kinematics by Newton's method on the loop closures
    f_i = |C_i(pose) - B_i(th)|^2 - l2^2 = 0 (Eq. A.19 for all legs at once), from ``guess``.
    The Jacobian of f is 2 A (rows [u_i, cross(r_i, u_i)]). Writes ``pose``; returns a
    status code. A converged pose farther than ``max_jump`` (m, rad) from the guess is an
    assembly-mode jump."""
    l1 = pk[6]
    return _fk_core(
        pk, guess[0], guess[1], guess[2], pose, max_jump,
        pk[0] + l1 * math.cos(th[0]), pk[1] + l1 * math.sin(th[0]),
        pk[2] + l1 * math.cos(th[1]), pk[3] + l1 * math.sin(th[1]),
        pk[4] + l1 * math.cos(th[2]), pk[5] + l1 * math.sin(th[2]),
    )  # fmt: skip


@njit(**_JIT)
def _fk_core(pk, gx, gy, gphi, out, max_jump, bx0, by0, bx1, by1, bx2, by2):
    """:func:`fk_newton` from the guess (gx, gy, gphi), given the elbow positions B_i;
    the pose is written to out[0:3]. (The simulator's own, SIMD form is :func:`fk_lanes`.)"""
    l3 = pk[8]
    geo = _fk_consts(pk)
    x, y, phi = gx, gy, gphi
    for _ in range(FK_MAXIT):
        # two trig calls per step: the r_i are (cos phi, sin phi) rotated by the a_i
        dx, dy, dp, finite, det = _newton_step(
            geo, x, y, l3 * math.cos(phi), l3 * math.sin(phi), bx0, by0, bx1, by1, bx2, by2
        )
        if not finite:
            return STATUS_DIVERGED
        if det == 0.0:
            return STATUS_SINGULAR
        x += dx
        y += dy
        phi += dp
        # Newton converges quadratically: after a step below FK_STEP_TOL the error left is
        # ~FK_STEP_TOL^2, i.e. at machine precision, so no extra residual evaluation.
        if max(abs(dx), abs(dy), abs(dp)) < FK_STEP_TOL:
            out[0], out[1], out[2] = x, y, phi
            if max(abs(x - gx), abs(y - gy), abs(phi - gphi)) <= max_jump:
                return STATUS_OK
            break
    out[0], out[1], out[2] = x, y, phi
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
# The same Eqs. 5-8 arranged for speed, in closed form per body with every temporary a
# local scalar: no T or T_dot matrix (only the bias accelerations T_dot theta_dot are
# needed), the proximal links' constant mass terms, rank-one updates of M per body.
# tests/test_dynamics.py holds it equal to the readable form above (noc_matrices /
# dynamics_one), tests/test_dynamics_crosscheck.py to an independent formulation.
#
# The hot loops run LANES robots at once in "lanes" (structure of arrays): every per-robot
# scalar is a row of LANES floats of one flat workspace ``W`` (index row * LANES + lane), so
# that LLVM turns each loop over the lanes into SIMD instructions. One robot (the public
# scalar API) goes through the same loop body, so a robot's result does not depend on the
# lane or the batch it is computed in (bitwise: no fast-math, no reassociation).
NPK = 37
"""Length of the packed parameter vector (:meth:`RRR3Params.packed`)."""
# The plant extras of one robot, a flat row (:func:`rrr3_gym.simulator.plant_extras`):
# friction at the motors [Nm s/rad, Nm], the tanh rate [rad/s], at the passive joints, and
# the payload (mass [kg], inertia about its CoM [kg m^2], CoM offset in the platform frame
# [m], pick-up time [s]).
(X_VISCOUS, X_COULOMB, X_VSCALE, X_PVISCOUS, X_PCOULOMB, X_PMASS, X_PINERTIA, X_POFFSET,
 X_PAT, NX) = offsets(viscous=3, coulomb=3, velocity_scale=1, passive_viscous=1,
                      passive_coulomb=1, payload_mass=1, payload_inertia=1, payload_offset=2,
                      payload_at=1)  # fmt: skip
PLANT_PER_LANE = 1  # flag: each lane's parameters in rows R_PK (robots differ in a block)
PLANT_EXTRAS = 2  # flag: friction and payload of each lane in rows R_X
PAYLOAD_AT_TOL = 1e-9  # [s]: a step starting within this before ``at`` carries the payload

LANES = 8
"""Robots per SIMD block (two AVX2 vectors of 4 doubles; measured faster than 4 and 16)."""

# Rows of the lanes workspace (each LANES floats).
R_TH, R_THD, R_POSE = 0, 3, 6  # committed state: theta, theta_dot, pose
R_S, R_CS = 9, 15  # l1 (cos, sin) theta_i (6) and l3 (cos, sin) phi (2) of the state, exact
R_TAU = 17  # joint torque held over the step [Nm]
R_ST = 21  # status code of the last call (float)
# inputs and outputs of one dynamics evaluation
R_AS, R_APOSE, R_ACS, R_ATHD, R_ATAU = 22, 28, 31, 33, 36
R_AOUT, R_AJ, R_APB, R_AMH, R_AST = 39, 42, 51, 54, 63  # thdd, J, bias a_p, (M, h), status
# RK4
R_K = 64  # k1a k1b k2a k2b k3a k3b k4a k4b, 3 rows each
R_J0, R_B0 = 88, 97  # J and bias at the step's start (the pose predictor)
R_NTH, R_NTHD, R_STH = 100, 103, 106  # new theta, theta_dot; a stage's theta
R_G = 109  # FK guess (3)
R_FDONE, R_FST, R_FIX = 112, 113, 114  # FK: lane finished, its status, trig to recompute
# Plant mode (``plant`` flags of the ``*_plant_*`` entry points): per-lane parameters and the
# plant extras (friction, payload), rows appended after the ones above.
R_PK = 115  # NPK rows: the packed parameter vector of each lane (PLANT_PER_LANE)
R_X = R_PK + NPK  # NX rows: the plant extras of each lane (layout X_*, PLANT_EXTRAS)
R_XON = R_X + NX  # 1.0 while the payload is on the platform (Payload.at), else 0.0
N_ROWS = R_XON + 1
LANES_WS_SIZE = N_ROWS * LANES

STATUS_CLASSIFY = 99  # FK lanes: failed to converge or jumped; classified by _fk_failure
SERIES_MAX_ANGLE = 0.1  # [rad] below this a rotation's cos/sin come from their series


@njit(inline="always", **_JIT)
def _consts(pk):
    """The parameters the dynamics read, as a tuple (kept in registers across lanes)."""
    return (
        pk[0], pk[1], pk[2], pk[3], pk[4], pk[5], pk[6], pk[7], pk[8],
        pk[31], pk[32], pk[33], pk[34], pk[35], pk[36],
        pk[12], pk[13], pk[14], pk[15], pk[16], pk[17], pk[18],
        pk[19], pk[20], pk[21], pk[22], pk[23], pk[24], pk[25],
        pk[26], pk[27],
    )  # fmt: skip


@njit(inline="always", **_JIT)
def _distal(acc, J, ux, uy, rx, ry, sx, sy, e0, e1, e2, axp, ayp, aphi, phid2, td2, md, Id,
            inv_l2sq, gx, gy):  # fmt: skip
    """``acc`` = (M upper triangle (6), h (3)) plus distal link i's terms: twist columns
    omega_j = cross(u_i, Cdot_ij - Bdot_ij) / l2^2, v_j = (Bdot_ij + Cdot_ij) / 2 with
    Cdot_ij = J_p,j + J_phi,j E r_i and Bdot_ij = e_j E s_i (e = unit vector of leg i); bias
    accelerations C''_i = a_p + aphi E r_i - phid^2 r_i, B''_i = -thd_i^2 s_i. J: the
    platform Jacobian (9, row-major)."""
    j00, j01, j02, j10, j11, j12, j20, j21, j22 = J
    bx0, bx1, bx2 = -sy * e0, -sy * e1, -sy * e2
    by0, by1, by2 = sx * e0, sx * e1, sx * e2
    cx0, cy0 = j00 - j20 * ry, j10 + j20 * rx
    cx1, cy1 = j01 - j21 * ry, j11 + j21 * rx
    cx2, cy2 = j02 - j22 * ry, j12 + j22 * rx
    w0 = (ux * (cy0 - by0) - uy * (cx0 - bx0)) * inv_l2sq
    w1 = (ux * (cy1 - by1) - uy * (cx1 - bx1)) * inv_l2sq
    w2 = (ux * (cy2 - by2) - uy * (cx2 - bx2)) * inv_l2sq
    vx0, vx1, vx2 = 0.5 * (bx0 + cx0), 0.5 * (bx1 + cx1), 0.5 * (bx2 + cx2)
    vy0, vy1, vy2 = 0.5 * (by0 + cy0), 0.5 * (by1 + cy1), 0.5 * (by2 + cy2)
    ccx = axp - aphi * ry - phid2 * rx
    ccy = ayp + aphi * rx - phid2 * ry
    bbx = -td2 * sx
    bby = -td2 * sy
    fw = Id * (ux * (ccy - bby) - uy * (ccx - bbx)) * inv_l2sq
    fx = md * (0.5 * (bbx + ccx) - gx)
    fy = md * (0.5 * (bby + ccy) - gy)
    return (
        acc[0] + (Id * w0 * w0 + md * (vx0 * vx0 + vy0 * vy0)),
        acc[1] + (Id * w0 * w1 + md * (vx0 * vx1 + vy0 * vy1)),
        acc[2] + (Id * w0 * w2 + md * (vx0 * vx2 + vy0 * vy2)),
        acc[3] + (Id * w1 * w1 + md * (vx1 * vx1 + vy1 * vy1)),
        acc[4] + (Id * w1 * w2 + md * (vx1 * vx2 + vy1 * vy2)),
        acc[5] + (Id * w2 * w2 + md * (vx2 * vx2 + vy2 * vy2)),
        acc[6] + (w0 * fw + vx0 * fx + vy0 * fy),
        acc[7] + (w1 * fw + vx1 * fx + vy1 * fy),
        acc[8] + (w2 * fw + vx2 * fx + vy2 * fy),
    )


@njit(inline="always", **_JIT)
def _solve_body(M00, M01, M02, M11, M12, M22, q0, q1, q2):
    """M^-1 q for the symmetric M by the adjugate, and a status code (M not positive
    definite: singular; a non-finite result: diverged)."""
    d00 = M11 * M22 - M12 * M12
    d01 = M02 * M12 - M01 * M22
    d02 = M01 * M12 - M02 * M11
    d11 = M00 * M22 - M02 * M02
    d12 = M01 * M02 - M00 * M12
    d22 = M00 * M11 - M01 * M01
    detm = M00 * d00 + M01 * d01 + M02 * d02
    im = 1.0 / detm
    o0 = (d00 * q0 + d01 * q1 + d02 * q2) * im
    o1 = (d01 * q0 + d11 * q1 + d12 * q2) * im
    o2 = (d02 * q0 + d12 * q1 + d22 * q2) * im
    st = STATUS_OK
    if not (abs(o0) < math.inf and abs(o1) < math.inf and abs(o2) < math.inf):
        st = STATUS_DIVERGED
    if not (detm > 0.0):
        st = STATUS_SINGULAR
    return o0, o1, o2, st


@njit(inline="always", **_JIT)
def _accel_body(c, sx0, sy0, sx1, sy1, sx2, sy2, x, y, cp, sp, t0, t1, t2, tau0, tau1, tau2):
    """theta_ddot = M^-1 (tau - h), M = T^T M_total T, h = T^T M_total (T_dot thd) - T^T W^g
    (Eqs. 5-8) at s_i = l1 (cos, sin) theta_i, platform (x, y), (cp, sp) = l3 (cos, sin) phi,
    rates t, torque tau [Nm]; the bias accelerations T_dot thd come from the twice
    differentiated closures A a_p = b (a_p the platform acceleration at theta_ddot = 0).
    Returns (thdd (3), J (9, row-major), a_p (3), M upper triangle (6), h (3), status)
    (all floats: a uniform tuple can be indexed in a loop)."""
    (ox0, oy0, ox1, oy1, ox2, oy2, l1, l2, l3, ca0, ca1, ca2, sa0, sa1, sa2,
     m0, m1, m2, m3, m4, m5, m6, I0, I1, I2, I3, I4, I5, I6, gx, gy) = c  # fmt: skip
    inv_l2sq = 1.0 / (l2 * l2)
    (rx0, ry0, rx1, ry1, rx2, ry2, ux0, uy0, ux1, uy1, ux2, uy2, a02, a12, a22, c00, c01, c02,
     det) = _closure_terms((l2 * l2, ca0, ca1, ca2, sa0, sa1, sa2), x, y, cp, sp, ox0 + sx0,
                           oy0 + sy0, ox1 + sx1, oy1 + sy1, ox2 + sx2, oy2 + sy2)  # fmt: skip
    bd0 = sx0 * uy0 - sy0 * ux0  # Bd_i = cross(s_i, u_i)
    bd1 = sx1 * uy1 - sy1 * ux1
    bd2 = sx2 * uy2 - sy2 * ux2
    # Health (see :func:`health`): Hadamard ratio of the row-normalised A, serial |sin|.
    prod = (
        math.sqrt(ux0 * ux0 + uy0 * uy0 + (a02 / l3) ** 2)
        * math.sqrt(ux1 * ux1 + uy1 * uy1 + (a12 / l3) ** 2)
        * math.sqrt(ux2 * ux2 + uy2 * uy2 + (a22 / l3) ** 2)
    )
    stol = SERIAL_SINGULAR_TOL * l1 * l2
    healthy = (
        abs(det / l3) >= PARALLEL_SINGULAR_TOL * prod
        and abs(bd0) >= stol
        and abs(bd1) >= stol
        and abs(bd2) >= stol
    )
    inv = 1.0 / det
    i00 = c00 * inv
    i01 = (a02 * uy2 - uy0 * a22) * inv
    i02 = (uy0 * a12 - a02 * uy1) * inv
    i10 = c01 * inv
    i11 = (ux0 * a22 - a02 * ux2) * inv
    i12 = (a02 * ux1 - ux0 * a12) * inv
    i20 = c02 * inv
    i21 = (uy0 * ux2 - ux0 * uy2) * inv
    i22 = (ux0 * uy1 - uy0 * ux1) * inv
    # J = A^-1 diag(Bd)
    j00, j01, j02 = i00 * bd0, i01 * bd1, i02 * bd2
    j10, j11, j12 = i10 * bd0, i11 * bd1, i12 * bd2
    j20, j21, j22 = i20 * bd0, i21 * bd1, i22 * bd2
    xd = j00 * t0 + j01 * t1 + j02 * t2
    yd = j10 * t0 + j11 * t1 + j12 * t2
    phid = j20 * t0 + j21 * t1 + j22 * t2
    phid2 = phid * phid
    # Platform bias acceleration: A a_p = b, b_i = -|w_i|^2 + phid^2 u.r - thd_i^2 u.s.
    wx, wy = xd - phid * ry0 + t0 * sy0, yd + phid * rx0 - t0 * sx0
    b0 = -(wx * wx + wy * wy) + phid2 * (ux0 * rx0 + uy0 * ry0) - t0 * t0 * (ux0 * sx0 + uy0 * sy0)
    wx, wy = xd - phid * ry1 + t1 * sy1, yd + phid * rx1 - t1 * sx1
    b1 = -(wx * wx + wy * wy) + phid2 * (ux1 * rx1 + uy1 * ry1) - t1 * t1 * (ux1 * sx1 + uy1 * sy1)
    wx, wy = xd - phid * ry2 + t2 * sy2, yd + phid * rx2 - t2 * sx2
    b2 = -(wx * wx + wy * wy) + phid2 * (ux2 * rx2 + uy2 * ry2) - t2 * t2 * (ux2 * sx2 + uy2 * sy2)
    axp = i00 * b0 + i01 * b1 + i02 * b2
    ayp = i10 * b0 + i11 * b1 + i12 * b2
    aphi = i20 * b0 + i21 * b1 + i22 * b2
    # Proximal link i: omega = thd_i, v = thd_i E s_i / 2: M_ii += I_i + m_i |s_i|^2 / 4;
    # its bias (-thd_i^2 s_i / 2) is normal to E s_i, so only gravity enters h.
    # Platform: twist rows (omega, vx, vy) = rows (2, 0, 1) of J.
    fx7, fy7, fw7 = m6 * (axp - gx), m6 * (ayp - gy), I6 * aphi
    M00 = I0 + m0 * 0.25 * (sx0 * sx0 + sy0 * sy0) + I6 * j20 * j20 + m6 * (j00 * j00 + j10 * j10)
    M01 = I6 * j20 * j21 + m6 * (j00 * j01 + j10 * j11)
    M02 = I6 * j20 * j22 + m6 * (j00 * j02 + j10 * j12)
    M11 = I1 + m1 * 0.25 * (sx1 * sx1 + sy1 * sy1) + I6 * j21 * j21 + m6 * (j01 * j01 + j11 * j11)
    M12 = I6 * j21 * j22 + m6 * (j01 * j02 + j11 * j12)
    M22 = I2 + m2 * 0.25 * (sx2 * sx2 + sy2 * sy2) + I6 * j22 * j22 + m6 * (j02 * j02 + j12 * j12)
    h0 = 0.5 * m0 * (sy0 * gx - sx0 * gy) + j20 * fw7 + j00 * fx7 + j10 * fy7
    h1 = 0.5 * m1 * (sy1 * gx - sx1 * gy) + j21 * fw7 + j01 * fx7 + j11 * fy7
    h2 = 0.5 * m2 * (sy2 * gx - sx2 * gy) + j22 * fw7 + j02 * fx7 + j12 * fy7
    acc = (M00, M01, M02, M11, M12, M22, h0, h1, h2)
    J9 = (j00, j01, j02, j10, j11, j12, j20, j21, j22)
    acc = _distal(acc, J9, ux0, uy0, rx0, ry0, sx0, sy0, 1.0, 0.0, 0.0,
                  axp, ayp, aphi, phid2, t0 * t0, m3, I3, inv_l2sq, gx, gy)  # fmt: skip
    acc = _distal(acc, J9, ux1, uy1, rx1, ry1, sx1, sy1, 0.0, 1.0, 0.0,
                  axp, ayp, aphi, phid2, t1 * t1, m4, I4, inv_l2sq, gx, gy)  # fmt: skip
    acc = _distal(acc, J9, ux2, uy2, rx2, ry2, sx2, sy2, 0.0, 0.0, 1.0,
                  axp, ayp, aphi, phid2, t2 * t2, m5, I5, inv_l2sq, gx, gy)  # fmt: skip
    M00, M01, M02, M11, M12, M22, h0, h1, h2 = acc
    o0, o1, o2, st = _solve_body(M00, M01, M02, M11, M12, M22, tau0 - h0, tau1 - h1, tau2 - h2)
    if not healthy:
        st = STATUS_SINGULAR
    return (o0, o1, o2, j00, j01, j02, j10, j11, j12, j20, j21, j22, axp, ayp, aphi,
            M00, M01, M02, M11, M12, M22, h0, h1, h2, float(st))  # fmt: skip


@njit(**_JIT)
def accel_fast(pk, th, thd, pose, tau, thdd, J):
    """theta_ddot [rad/s^2] at (th, thd, pose) under the joint torque ``tau`` [Nm] (Eqs.
    5-8) into ``thdd``, the platform Jacobian into ``J`` (3, 3); returns a status code.
    The arithmetic of the lanes (:func:`accel_lanes`) for one robot: bitwise the same."""
    l1, l3 = pk[6], pk[8]
    res = _accel_body(
        _consts(pk),
        l1 * math.cos(th[0]), l1 * math.sin(th[0]), l1 * math.cos(th[1]),
        l1 * math.sin(th[1]), l1 * math.cos(th[2]), l1 * math.sin(th[2]),
        pose[0], pose[1], l3 * math.cos(pose[2]), l3 * math.sin(pose[2]),
        thd[0], thd[1], thd[2], tau[0], tau[1], tau[2],
    )  # fmt: skip
    thdd[0], thdd[1], thdd[2] = res[0], res[1], res[2]
    for q in range(9):
        J[q // 3, q % 3] = res[3 + q]
    return int(res[24])


# ---------------------------------------------------------------- lanes (SIMD blocks)
# Every kernel below is one or a few loops ``for r in range(n)`` over lanes 0..n-1 of rows of
# ``W`` at fixed offsets: rows a fixed LANES apart let LLVM prove they do not overlap and
# vectorize (n = 1, a single robot, runs the same operations in the scalar remainder
# loop: IEEE operations without fast-math give bitwise the same result either way).
@njit(**_JIT)
def accel_lanes(pk, W, n):
    """:func:`_accel_body` for every lane: reads rows R_AS, R_APOSE (x, y), R_ACS, R_ATHD,
    R_ATAU; writes R_AOUT (theta_ddot), R_AJ, R_APB, R_AMH (M, h for :func:`solve_lanes`)
    and R_AST (status). Shared parameters ``pk``; :func:`accel_plant_lanes` in general."""
    accel_rows(pk, W, n, False)


@njit(**_JIT)
def accel_rows(pk, W, n, per_lane):
    """:func:`accel_lanes` with the parameters ``pk`` of every lane, or with ``per_lane``
    each lane's own (rows R_PK). (The condition is the same for every lane: LLVM unswitches
    the loop, so the shared case keeps its SIMD loop.)"""
    n = min(n, LANES)  # tells LLVM the rows (LANES apart) never overlap
    cs = _consts(pk)
    L = LANES
    for r in range(n):
        c = _lane_consts(W, r) if per_lane else cs
        res = _accel_body(
            c,
            W[(R_AS + 0) * L + r], W[(R_AS + 1) * L + r], W[(R_AS + 2) * L + r],
            W[(R_AS + 3) * L + r], W[(R_AS + 4) * L + r], W[(R_AS + 5) * L + r],
            W[(R_APOSE + 0) * L + r], W[(R_APOSE + 1) * L + r],
            W[(R_ACS + 0) * L + r], W[(R_ACS + 1) * L + r],
            W[(R_ATHD + 0) * L + r], W[(R_ATHD + 1) * L + r], W[(R_ATHD + 2) * L + r],
            W[(R_ATAU + 0) * L + r], W[(R_ATAU + 1) * L + r], W[(R_ATAU + 2) * L + r],
        )  # fmt: skip
        for q in range(3):
            W[(R_AOUT + q) * L + r] = res[q]
            W[(R_APB + q) * L + r] = res[12 + q]
        for q in range(9):
            W[(R_AJ + q) * L + r] = res[3 + q]
            W[(R_AMH + q) * L + r] = res[15 + q]
        W[R_AST * L + r] = res[24]


@njit(inline="always", **_JIT)
def _solve_lane(W, r):
    """theta_ddot = M^-1 (tau - h) of lane r into R_AOUT, from (M, h) in R_AMH and tau in
    R_ATAU; returns the solve's status."""
    L = LANES
    o0, o1, o2, st = _solve_body(
        W[(R_AMH + 0) * L + r], W[(R_AMH + 1) * L + r], W[(R_AMH + 2) * L + r],
        W[(R_AMH + 3) * L + r], W[(R_AMH + 4) * L + r], W[(R_AMH + 5) * L + r],
        W[(R_ATAU + 0) * L + r] - W[(R_AMH + 6) * L + r],
        W[(R_ATAU + 1) * L + r] - W[(R_AMH + 7) * L + r],
        W[(R_ATAU + 2) * L + r] - W[(R_AMH + 8) * L + r],
    )  # fmt: skip
    W[(R_AOUT + 0) * L + r] = o0
    W[(R_AOUT + 1) * L + r] = o1
    W[(R_AOUT + 2) * L + r] = o2
    return st


@njit(**_JIT)
def solve_lanes(W, n):
    """theta_ddot = M^-1 (tau - h) into R_AOUT with M, h left in R_AMH by the last
    :func:`accel_lanes` and tau in R_ATAU (a second torque at the same state: one 3x3
    solve). Writes R_AST (M was positive definite there, so only divergence is new)."""
    n = min(n, LANES)  # tells LLVM the rows (LANES apart) never overlap
    for r in range(n):
        W[R_AST * LANES + r] = _solve_lane(W, r)


@njit(**_JIT)
def resolve_lanes(W, n):
    """:func:`solve_lanes` after (M, h) in R_AMH were changed at the same state (payload,
    passive friction): keeps a failure status already in R_AST (e.g. the health check)."""
    n = min(n, LANES)  # tells LLVM the rows (LANES apart) never overlap
    for r in range(n):
        prior = W[R_AST * LANES + r]
        st = _solve_lane(W, r)
        W[R_AST * LANES + r] = prior if prior != STATUS_OK else st


@njit(inline="always", **_JIT)
def _rotate(c, s, d):
    """(c, s) rotated by the angle d: c cos d - s sin d, s cos d + c sin d, with cos d and
    sin d from their Taylor series (error < 1e-20 for |d| <= SERIES_MAX_ANGLE); also
    returns whether |d| is beyond that (the caller then recomputes cos and sin)."""
    d2 = d * d
    cd = 1.0 - d2 * (1.0 / 2.0 - d2 * (1.0 / 24.0 - d2 * (1.0 / 720.0 - d2 * (
        1.0 / 40320.0 - d2 * (1.0 / 3628800.0)))))  # fmt: skip
    sd = d * (1.0 - d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0 - d2 * (1.0 / 5040.0 - d2 * (
        1.0 / 362880.0 - d2 * (1.0 / 39916800.0))))))  # fmt: skip
    return c * cd - s * sd, s * cd + c * sd, not (abs(d) <= SERIES_MAX_ANGLE)


@njit(inline="always", **_JIT)
def _lane_fk_consts(W, r):
    """(:func:`_fk_consts`, base O_i) of lane r's own parameters (rows R_PK)."""
    P = R_PK * LANES + r
    L = LANES
    l2 = W[P + 7 * L]
    geo = (l2 * l2, W[P + 31 * L], W[P + 32 * L], W[P + 33 * L], W[P + 34 * L],
           W[P + 35 * L], W[P + 36 * L])  # fmt: skip
    return geo, (W[P], W[P + L], W[P + 2 * L], W[P + 3 * L], W[P + 4 * L], W[P + 5 * L])


@njit(**_JIT)
def lane_pk(W, r):
    """The packed parameter vector of lane r (rows R_PK) as an array (rare paths)."""
    out = np.empty(NPK)
    for k in range(NPK):
        out[k] = W[(R_PK + k) * LANES + r]
    return out


@njit(**_JIT)
def fk_lanes(pk, W, n, max_jump):
    """Forward kinematics of every lane by Newton's method on the loop closures
    f_i = |C_i(pose) - B_i|^2 - l2^2 = 0 (Eq. A.19 for all legs at once, Jacobian 2 A),
    from the guess R_G whose l3 (cos, sin) phi is already in R_ACS, elbows B_i = O_i + s_i
    from R_AS. Lanes with R_FDONE = 1 are left alone. Writes the pose to R_APOSE, its
    l3 (cos, sin) phi to R_ACS (rotated along with each Newton step) and a status to
    R_FST. A converged pose farther than ``max_jump`` (m, rad) from the guess is an
    assembly-mode jump. Shared parameters ``pk``; :func:`fk_plant_lanes` in general."""
    fk_plant_lanes(pk, W, n, max_jump, False)


@njit(**_JIT)
def fk_plant_lanes(pk, W, n, max_jump, per_lane):
    """:func:`fk_lanes`, with each lane's own parameters (rows R_PK) if ``per_lane``."""
    n = min(n, LANES)  # tells LLVM the rows (LANES apart) never overlap
    L = LANES
    l3 = pk[8]
    geo = _fk_consts(pk)
    ox0, oy0, ox1, oy1, ox2, oy2 = pk[0], pk[1], pk[2], pk[3], pk[4], pk[5]
    for r in range(n):
        for q in range(3):
            W[(R_APOSE + q) * L + r] = W[(R_G + q) * L + r]
        W[R_FST * L + r] = STATUS_OK
    shared = (geo, (ox0, oy0, ox1, oy1, ox2, oy2))
    for _ in range(FK_MAXIT):
        for r in range(n):
            # the same condition for every lane: LLVM unswitches the loop
            g, (bx, by, bx1, by1, bx2, by2) = _lane_fk_consts(W, r) if per_lane else shared
            x, y, phi = W[R_APOSE * L + r], W[(R_APOSE + 1) * L + r], W[(R_APOSE + 2) * L + r]
            cp, sp = W[R_ACS * L + r], W[(R_ACS + 1) * L + r]
            bx0, by0 = bx + W[R_AS * L + r], by + W[(R_AS + 1) * L + r]
            bx1, by1 = bx1 + W[(R_AS + 2) * L + r], by1 + W[(R_AS + 3) * L + r]
            bx2, by2 = bx2 + W[(R_AS + 4) * L + r], by2 + W[(R_AS + 5) * L + r]
            dx, dy, dp, finite, det = _newton_step(g, x, y, cp, sp, bx0, by0, bx1, by1, bx2, by2)
            cn, sn, big = _rotate(cp, sp, dp)
            # Newton converges quadratically: after a step below FK_STEP_TOL the error left
            # is ~FK_STEP_TOL^2, i.e. at machine precision, so no extra residual evaluation.
            conv = max(abs(dx), abs(dy), abs(dp)) < FK_STEP_TOL
            xn, yn, pn = x + dx, y + dy, phi + dp
            jump = max(
                abs(xn - W[R_G * L + r]), abs(yn - W[(R_G + 1) * L + r]),
                abs(pn - W[(R_G + 2) * L + r]),
            )  # fmt: skip
            st = STATUS_CLASSIFY if (conv and not (jump <= max_jump)) else STATUS_OK
            if not finite:
                st = STATUS_DIVERGED
            elif det == 0.0:
                st = STATUS_SINGULAR
            done = W[R_FDONE * L + r] != 0.0
            move = not done and st != STATUS_DIVERGED and st != STATUS_SINGULAR
            W[R_APOSE * L + r] = xn if move else x
            W[(R_APOSE + 1) * L + r] = yn if move else y
            W[(R_APOSE + 2) * L + r] = pn if move else phi
            W[R_ACS * L + r] = cn if move else cp
            W[(R_ACS + 1) * L + r] = sn if move else sp
            W[R_FIX * L + r] = 1.0 if (move and big) else 0.0
            W[R_FST * L + r] = W[R_FST * L + r] if done else st
            W[R_FDONE * L + r] = 1.0 if (done or conv or st != STATUS_OK) else 0.0
        remaining = 0
        for r in range(n):
            if W[R_FIX * L + r] != 0.0:  # a large Newton step: cos and sin afresh
                phi = W[(R_APOSE + 2) * L + r]
                l3r = W[(R_PK + 8) * L + r] if per_lane else l3
                W[R_ACS * L + r] = l3r * math.cos(phi)
                W[(R_ACS + 1) * L + r] = l3r * math.sin(phi)
            if W[R_FDONE * L + r] == 0.0:
                remaining += 1
        if remaining == 0:
            break
    for r in range(n):
        if W[R_FDONE * L + r] == 0.0 or W[R_FST * L + r] == STATUS_CLASSIFY:
            # Rare path: rebuild theta from the elbows to classify the failure.
            th = np.empty(3)
            guess = np.empty(3)
            for q in range(3):
                th[q] = math.atan2(W[(R_AS + 2 * q + 1) * L + r], W[(R_AS + 2 * q) * L + r])
                guess[q] = W[(R_G + q) * L + r]
            if per_lane:
                W[R_FST * L + r] = _fk_failure(lane_pk(W, r), th, guess)
            else:
                W[R_FST * L + r] = _fk_failure(pk, th, guess)
            W[R_FDONE * L + r] = 1.0


@njit(**_JIT)
def load_lanes(pk, W, th, thd, pose, idx, n):
    """Copy robots idx[0:n] (rows of th, thd, pose (N, 3)) into lanes 0..n-1 with exact
    l1 (cos, sin) theta and l3 (cos, sin) phi, status OK (shared parameters ``pk``)."""
    load_plant_lanes(pk, W, th, thd, pose, idx, n, False)


@njit(**_JIT)
def load_plant_lanes(pk, W, th, thd, pose, idx, n, per_lane):
    """:func:`load_lanes`; with ``per_lane`` the lanes' l1, l3 come from their rows R_PK
    (filled first by :func:`load_params_lanes`)."""
    n = min(n, LANES)  # tells LLVM the rows (LANES apart) never overlap
    L = LANES
    l1s, l3s = pk[6], pk[8]
    for r in range(n):
        i = idx[r]
        l1 = W[(R_PK + 6) * L + r] if per_lane else l1s
        l3 = W[(R_PK + 8) * L + r] if per_lane else l3s
        for q in range(3):
            W[(R_TH + q) * L + r] = th[i, q]
            W[(R_THD + q) * L + r] = thd[i, q]
            W[(R_POSE + q) * L + r] = pose[i, q]
            W[(R_S + 2 * q) * L + r] = l1 * math.cos(th[i, q])
            W[(R_S + 2 * q + 1) * L + r] = l1 * math.sin(th[i, q])
        W[R_CS * L + r] = l3 * math.cos(pose[i, 2])
        W[(R_CS + 1) * L + r] = l3 * math.sin(pose[i, 2])
        W[R_ST * L + r] = STATUS_OK


@njit(**_JIT)
def load_params_lanes(pk_all, W, idx, n):
    """Rows R_PK of lanes 0..n-1 from the per-robot parameters pk_all (N, NPK) of robots
    idx[0:n] (for PLANT_PER_LANE)."""
    L = LANES
    for r in range(min(n, LANES)):
        for k in range(NPK):
            W[(R_PK + k) * L + r] = pk_all[idx[r], k]


@njit(**_JIT)
def load_extras_lanes(X, W, idx, n):
    """Rows R_X of lanes 0..n-1 from the plant extras X (N, NX) of robots idx[0:n], the
    payload on (R_XON = 1; :func:`payload_active` switches it by time)."""
    L = LANES
    for r in range(min(n, LANES)):
        for k in range(NX):
            W[(R_X + k) * L + r] = X[idx[r], k]
        W[R_XON * L + r] = 1.0


@njit(**_JIT)
def payload_active(W, r, t):
    """R_XON of lane r for a physics step starting at ``t`` [s]: the payload is on from its
    pick-up time ``at`` (X_PAT) on (the plant's parameters change at that step)."""
    L = LANES
    W[R_XON * L + r] = 1.0 if t >= W[(R_X + X_PAT) * L + r] - PAYLOAD_AT_TOL else 0.0


@njit(**_JIT)
def store_lanes(W, th, thd, pose, idx, n):
    """The lanes' state rows back into robots idx[0:n]."""
    L = LANES
    for r in range(n):
        i = idx[r]
        for q in range(3):
            th[i, q] = W[(R_TH + q) * L + r]
            thd[i, q] = W[(R_THD + q) * L + r]
            pose[i, q] = W[(R_POSE + q) * L + r]


@njit(inline="always", **_JIT)
def _smooth_friction(viscous, coulomb, scale, w):
    """Friction torque [Nm] at a joint turning at w [rad/s]: -viscous w - coulomb
    tanh(w / scale) (the smooth Coulomb law of :class:`rrr3_gym.realism.Friction`), with
    tanh(x) = -sign(x) e / (2 + e), e = expm1(-2 |x|) (within 2 ulp of tanh, and 1.7x
    faster than libm's tanh here: this is called 3-9 times per RK4 stage)."""
    if coulomb == 0.0:
        return -viscous * w
    e = math.expm1(-2.0 * abs(w / scale))
    return -viscous * w - coulomb * math.copysign(-e / (2.0 + e), w)


@njit(**_JIT)
def friction_lanes(W, n, src):
    """R_ATAU = the torque in rows ``src`` plus the motor friction at the rates R_ATHD (the
    stage's own rates: friction is re-evaluated at every RK4 stage)."""
    n = min(n, LANES)  # tells LLVM the rows (LANES apart) never overlap
    L = LANES
    for r in range(n):
        vs = W[(R_X + X_VSCALE) * L + r]
        for q in range(3):
            W[(R_ATAU + q) * L + r] = W[(src + q) * L + r] + _smooth_friction(
                W[(R_X + X_VISCOUS + q) * L + r], W[(R_X + X_COULOMB + q) * L + r], vs,
                W[(R_ATHD + q) * L + r],
            )  # fmt: skip


@njit(inline="always", **_JIT)
def _payload_lane(c, W, r):
    """Adds to lane r's (M, h) in R_AMH (left by :func:`accel_lanes`) the payload's NOC
    terms: an 8th rigid body on the platform, mass mp, inertia Ip, CoM at P + r_c with
    r_c = R(phi) offset. Twist columns omega_j = J_phi,j, v_j = J_p,j + J_phi,j E r_c; bias
    acceleration a_c = a_p + aphi E r_c - phid^2 r_c (a_p, aphi: the platform's at
    theta_ddot = 0, R_APB), so M += Ip J_phi J_phi^T + mp v v^T and
    h += J_phi Ip aphi + v . mp (a_c - g) (Eqs. 5-8 for one more body: exact for any
    offset). Off (R_XON = 0) it adds exact zeros."""
    gx, gy, l3 = c[29], c[30], c[8]
    L = LANES
    j00, j01, j02 = W[R_AJ * L + r], W[(R_AJ + 1) * L + r], W[(R_AJ + 2) * L + r]
    j10, j11, j12 = W[(R_AJ + 3) * L + r], W[(R_AJ + 4) * L + r], W[(R_AJ + 5) * L + r]
    j20, j21, j22 = W[(R_AJ + 6) * L + r], W[(R_AJ + 7) * L + r], W[(R_AJ + 8) * L + r]
    t0, t1, t2 = W[R_ATHD * L + r], W[(R_ATHD + 1) * L + r], W[(R_ATHD + 2) * L + r]
    cp, sp = W[R_ACS * L + r], W[(R_ACS + 1) * L + r]
    phid = j20 * t0 + j21 * t1 + j22 * t2
    on = W[R_XON * L + r]
    mp = on * W[(R_X + X_PMASS) * L + r]
    Ip = on * W[(R_X + X_PINERTIA) * L + r]
    ofx, ofy = W[(R_X + X_POFFSET) * L + r], W[(R_X + X_POFFSET + 1) * L + r]
    rcx = (cp * ofx - sp * ofy) / l3
    rcy = (sp * ofx + cp * ofy) / l3
    vx0, vx1, vx2 = j00 - j20 * rcy, j01 - j21 * rcy, j02 - j22 * rcy
    vy0, vy1, vy2 = j10 + j20 * rcx, j11 + j21 * rcx, j12 + j22 * rcx
    axp, ayp, aphi = W[R_APB * L + r], W[(R_APB + 1) * L + r], W[(R_APB + 2) * L + r]
    fx = mp * (axp - aphi * rcy - phid * phid * rcx - gx)
    fy = mp * (ayp + aphi * rcx - phid * phid * rcy - gy)
    fw = Ip * aphi
    W[R_AMH * L + r] += Ip * j20 * j20 + mp * (vx0 * vx0 + vy0 * vy0)
    W[(R_AMH + 1) * L + r] += Ip * j20 * j21 + mp * (vx0 * vx1 + vy0 * vy1)
    W[(R_AMH + 2) * L + r] += Ip * j20 * j22 + mp * (vx0 * vx2 + vy0 * vy2)
    W[(R_AMH + 3) * L + r] += Ip * j21 * j21 + mp * (vx1 * vx1 + vy1 * vy1)
    W[(R_AMH + 4) * L + r] += Ip * j21 * j22 + mp * (vx1 * vx2 + vy1 * vy2)
    W[(R_AMH + 5) * L + r] += Ip * j22 * j22 + mp * (vx2 * vx2 + vy2 * vy2)
    W[(R_AMH + 6) * L + r] += j20 * fw + vx0 * fx + vy0 * fy
    W[(R_AMH + 7) * L + r] += j21 * fw + vx1 * fx + vy1 * fy
    W[(R_AMH + 8) * L + r] += j22 * fw + vx2 * fx + vy2 * fy


@njit(inline="always", **_JIT)
def _passive_lane(c, W, r):
    """Subtracts from lane r's h in R_AMH the generalized torque of the passive joints'
    friction. Elbow i turns at w_e = omega_d,i - thd_i, platform joint i at
    w_p = phid - omega_d,i, with omega_d,i = cross(u_i, Cdot_i - Bdot_i) / l2^2 the rate of
    distal link i; each is linear in thd (columns a), so its torque tau_f acts on the
    motors as a tau_f (virtual work): h -= sum a tau_f."""
    (ox0, oy0, ox1, oy1, ox2, oy2, l1, l2, l3, ca0, ca1, ca2, sa0, sa1, sa2,
     m0, m1, m2, m3, m4, m5, m6, I0, I1, I2, I3, I4, I5, I6, gx, gy) = c  # fmt: skip
    L = LANES
    j00, j01, j02 = W[R_AJ * L + r], W[(R_AJ + 1) * L + r], W[(R_AJ + 2) * L + r]
    j10, j11, j12 = W[(R_AJ + 3) * L + r], W[(R_AJ + 4) * L + r], W[(R_AJ + 5) * L + r]
    j20, j21, j22 = W[(R_AJ + 6) * L + r], W[(R_AJ + 7) * L + r], W[(R_AJ + 8) * L + r]
    t0, t1, t2 = W[R_ATHD * L + r], W[(R_ATHD + 1) * L + r], W[(R_ATHD + 2) * L + r]
    cp, sp = W[R_ACS * L + r], W[(R_ACS + 1) * L + r]
    pv, pc = W[(R_X + X_PVISCOUS) * L + r], W[(R_X + X_PCOULOMB) * L + r]
    vs = W[(R_X + X_VSCALE) * L + r]
    x, y = W[R_APOSE * L + r], W[(R_APOSE + 1) * L + r]
    inv_l2sq = 1.0 / (l2 * l2)
    q0 = q1 = q2 = 0.0
    for i in range(3):
        ca = ca0 if i == 0 else (ca1 if i == 1 else ca2)
        sa = sa0 if i == 0 else (sa1 if i == 1 else sa2)
        ox = ox0 if i == 0 else (ox1 if i == 1 else ox2)
        oy = oy0 if i == 0 else (oy1 if i == 1 else oy2)
        e0, e1, e2 = (1.0 if i == 0 else 0.0), (1.0 if i == 1 else 0.0), (1.0 if i == 2 else 0.0)
        sx, sy = W[(R_AS + 2 * i) * L + r], W[(R_AS + 2 * i + 1) * L + r]
        rx, ry = -(cp * ca - sp * sa), -(sp * ca + cp * sa)
        ux, uy = x + rx - (ox + sx), y + ry - (oy + sy)
        # omega_d,i per unit thd_j: cross(u_i, Cdot_ij - Bdot_ij) / l2^2, Bdot_ij = e_j E s_i
        wd0 = (ux * (j10 + j20 * rx - e0 * sx) - uy * (j00 - j20 * ry + e0 * sy)) * inv_l2sq
        wd1 = (ux * (j11 + j21 * rx - e1 * sx) - uy * (j01 - j21 * ry + e1 * sy)) * inv_l2sq
        wd2 = (ux * (j12 + j22 * rx - e2 * sx) - uy * (j02 - j22 * ry + e2 * sy)) * inv_l2sq
        ae0, ae1, ae2 = wd0 - e0, wd1 - e1, wd2 - e2
        ap0, ap1, ap2 = j20 - wd0, j21 - wd1, j22 - wd2
        fe = _smooth_friction(pv, pc, vs, ae0 * t0 + ae1 * t1 + ae2 * t2)
        fp = _smooth_friction(pv, pc, vs, ap0 * t0 + ap1 * t1 + ap2 * t2)
        q0 += ae0 * fe + ap0 * fp
        q1 += ae1 * fe + ap1 * fp
        q2 += ae2 * fe + ap2 * fp
    W[(R_AMH + 6) * L + r] -= q0
    W[(R_AMH + 7) * L + r] -= q1
    W[(R_AMH + 8) * L + r] -= q2


@njit(**_JIT)
def _extras_needed(W, n):
    """(motor friction, payload, passive friction) present in any of lanes 0..n-1: the
    passes that block needs (each costs a loop over the lanes, tanh calls)."""
    L = LANES
    motor = payload = passive = False
    for r in range(n):
        for q in range(3):
            motor = motor or W[(R_X + X_VISCOUS + q) * L + r] != 0.0
            motor = motor or W[(R_X + X_COULOMB + q) * L + r] != 0.0
        on = W[R_XON * L + r] != 0.0
        payload = payload or (on and (W[(R_X + X_PMASS) * L + r] != 0.0
                                      or W[(R_X + X_PINERTIA) * L + r] != 0.0))  # fmt: skip
        passive = passive or W[(R_X + X_PVISCOUS) * L + r] != 0.0
        passive = passive or W[(R_X + X_PCOULOMB) * L + r] != 0.0
    return motor, payload, passive


@njit(inline="always", **_JIT)
def _lane_consts(W, r):
    """:func:`_consts` of lane r's own parameters (rows R_PK)."""
    P = R_PK * LANES + r
    L = LANES
    return (
        W[P], W[P + L], W[P + 2 * L], W[P + 3 * L], W[P + 4 * L], W[P + 5 * L],
        W[P + 6 * L], W[P + 7 * L], W[P + 8 * L],
        W[P + 31 * L], W[P + 32 * L], W[P + 33 * L], W[P + 34 * L], W[P + 35 * L],
        W[P + 36 * L],
        W[P + 12 * L], W[P + 13 * L], W[P + 14 * L], W[P + 15 * L], W[P + 16 * L],
        W[P + 17 * L], W[P + 18 * L],
        W[P + 19 * L], W[P + 20 * L], W[P + 21 * L], W[P + 22 * L], W[P + 23 * L],
        W[P + 24 * L], W[P + 25 * L],
        W[P + 26 * L], W[P + 27 * L],
    )  # fmt: skip


@njit(**_JIT)
def accel_plant_lanes(pk, W, n, plant):
    """:func:`accel_lanes` for the plant: with PLANT_PER_LANE each lane's own parameters
    (rows R_PK); with PLANT_EXTRAS the motor friction at the rates R_ATHD added to R_ATAU
    first (R_ATAU is consumed: the caller writes it before each call), then the payload
    (:func:`_payload_lane`) and the passive joints' friction (:func:`_passive_lane`) added
    to (M, h) and solved again. A pass no lane of the block needs is skipped."""
    n = min(n, LANES)  # tells LLVM the rows (LANES apart) never overlap
    per_lane = (plant & PLANT_PER_LANE) != 0
    motor = payload = passive = False
    if plant & PLANT_EXTRAS:
        motor, payload, passive = _extras_needed(W, n)
    if motor:
        friction_lanes(W, n, R_ATAU)
    accel_rows(pk, W, n, per_lane)
    if payload:
        if per_lane:
            for r in range(n):
                _payload_lane(_lane_consts(W, r), W, r)
        else:
            c = _consts(pk)
            for r in range(n):
                _payload_lane(c, W, r)
    if passive:
        if per_lane:
            for r in range(n):
                _passive_lane(_lane_consts(W, r), W, r)
        else:
            c = _consts(pk)
            for r in range(n):
                _passive_lane(c, W, r)
    if payload or passive:
        resolve_lanes(W, n)


@njit(**_JIT)
def measure_lanes(pk, W, n):
    """:func:`accel_lanes` at each lane's committed state (R_TH.., exact trig) under the
    torque in R_ATAU: the measured acceleration, J and bias of that state."""
    measure_plant_lanes(pk, W, n, 0)


@njit(**_JIT)
def measure_plant_lanes(pk, W, n, plant):
    """:func:`measure_lanes` through :func:`accel_plant_lanes` (the true acceleration of
    the plant, friction and payload included)."""
    n = min(n, LANES)  # tells LLVM the rows (LANES apart) never overlap
    L = LANES
    for r in range(n):
        for q in range(6):
            W[(R_AS + q) * L + r] = W[(R_S + q) * L + r]
        for q in range(3):
            W[(R_APOSE + q) * L + r] = W[(R_POSE + q) * L + r]
            W[(R_ATHD + q) * L + r] = W[(R_THD + q) * L + r]
        W[R_ACS * L + r] = W[R_CS * L + r]
        W[(R_ACS + 1) * L + r] = W[(R_CS + 1) * L + r]
    if plant == 0:
        accel_lanes(pk, W, n)
    else:
        accel_plant_lanes(pk, W, n, plant)


@njit(**_JIT)
def first_failure(W, n, row):
    """R_ST = the status in ``row`` for the lanes that had none yet (the first failure of a
    robot is the one it keeps)."""
    n = min(n, LANES)  # tells LLVM the rows (LANES apart) never overlap
    L = LANES
    for r in range(n):
        if W[R_ST * L + r] == STATUS_OK and W[row * L + r] != STATUS_OK:
            W[R_ST * L + r] = W[row * L + r]


@njit(**_JIT)
def rk4_lanes(pk, W, n, dt, warm):
    """One classical RK4 step of (theta, theta_dot) of every lane under the torque R_TAU
    held over ``dt`` [s]; the pose is re-solved by FK at every stage, so the loop closures
    never drift. A lane whose R_ST is not OK is skipped; a lane that fails gets its status
    in R_ST and keeps its state. ``warm``: :func:`measure_lanes` was just called at this
    same state, so stage 1 reuses its M, h, J and bias (bitwise the same result).

    Stages 2-4 track the pose by Newton from the second-order prediction pose0 +
    J0 (th - th0) + h^2 bias0 / 2 (error O(h^3): one Newton step converges); their cos and
    sin come from the exact ones at the step's start rotated by the (small) stage angle.
    Shared parameters, no friction or payload: :func:`rk4_plant_lanes` in general."""
    rk4_plant_lanes(pk, W, n, dt, warm, 0)


@njit(**_JIT)
def rk4_plant_lanes(pk, W, n, dt, warm, plant):
    """:func:`rk4_lanes` of the plant (``plant`` flags: PLANT_PER_LANE, PLANT_EXTRAS; see
    :func:`accel_plant_lanes`): the friction torque is recomputed at every stage from that
    stage's rates (never held over the step). ``warm``: :func:`measure_plant_lanes` was
    just called at this state with the same ``plant``."""
    n = min(n, LANES)  # tells LLVM the rows (LANES apart) never overlap
    L = LANES
    per_lane = (plant & PLANT_PER_LANE) != 0
    extras = (plant & PLANT_EXTRAS) != 0
    l1s, l3s = pk[6], pk[8]
    for r in range(n):
        for q in range(3):
            W[(R_ATAU + q) * L + r] = W[(R_TAU + q) * L + r]  # every stage's torque
    # Stage 1 at the current state: the pose is exact, only J0, the bias and k1 are needed.
    if warm:
        if extras and _extras_needed(W, n)[0]:  # the measured state's rates are in R_ATHD
            friction_lanes(W, n, R_TAU)
        solve_lanes(W, n)  # (M, h) of the measurement, payload and passive friction in
    else:
        measure_plant_lanes(pk, W, n, plant)
    for r in range(n):
        for q in range(3):
            W[(R_K + q) * L + r] = W[(R_THD + q) * L + r]
            W[(R_K + 3 + q) * L + r] = W[(R_AOUT + q) * L + r]
            W[(R_B0 + q) * L + r] = W[(R_APB + q) * L + r]
        for q in range(9):
            W[(R_J0 + q) * L + r] = W[(R_AJ + q) * L + r]
    first_failure(W, n, R_AST)
    for stage in range(4):
        # stages 2-4 from k1, k2, k3 with h = dt/2, dt/2, dt; "stage 4" is the new state
        final = stage == 3
        h = dt if stage >= 2 else 0.5 * dt
        rk = R_K + 6 * stage  # the k of the previous stage
        if final:
            c6 = dt / 6.0
            for r in range(n):
                bad = False
                for q in range(3):
                    W[(R_NTH + q) * L + r] = W[(R_TH + q) * L + r] + c6 * (
                        W[(R_K + q) * L + r] + 2.0 * W[(R_K + 6 + q) * L + r]
                        + 2.0 * W[(R_K + 12 + q) * L + r] + W[(R_K + 18 + q) * L + r]
                    )  # fmt: skip
                    v = W[(R_THD + q) * L + r] + c6 * (
                        W[(R_K + 3 + q) * L + r] + 2.0 * W[(R_K + 9 + q) * L + r]
                        + 2.0 * W[(R_K + 15 + q) * L + r] + W[(R_K + 21 + q) * L + r]
                    )  # fmt: skip
                    W[(R_NTHD + q) * L + r] = v
                    W[(R_STH + q) * L + r] = W[(R_NTH + q) * L + r]
                    W[(R_ATHD + q) * L + r] = v
                    bad = bad or not (abs(v) < MAX_JOINT_RATE)
                st = W[R_ST * L + r]
                W[R_ST * L + r] = STATUS_DIVERGED if (st == STATUS_OK and bad) else st
        else:
            for r in range(n):
                for q in range(3):
                    W[(R_STH + q) * L + r] = W[(R_TH + q) * L + r] + h * W[(rk + q) * L + r]
                    v = W[(R_THD + q) * L + r] + h * W[(rk + 3 + q) * L + r]
                    W[(R_ATHD + q) * L + r] = v
                    W[(rk + 6 + q) * L + r] = v  # k_a of this stage
        for r in range(n):
            d0 = W[R_STH * L + r] - W[R_TH * L + r]
            d1 = W[(R_STH + 1) * L + r] - W[(R_TH + 1) * L + r]
            d2 = W[(R_STH + 2) * L + r] - W[(R_TH + 2) * L + r]
            big = False
            for q in range(3):
                dq = d0 if q == 0 else (d1 if q == 1 else d2)
                if final:  # the new state's cos and sin are computed exactly below
                    big = big or not (abs(dq) <= SERIES_MAX_ANGLE)
                else:
                    cn, sn, bq = _rotate(W[(R_S + 2 * q) * L + r], W[(R_S + 2 * q + 1) * L + r], dq)
                    W[(R_AS + 2 * q) * L + r] = cn
                    W[(R_AS + 2 * q + 1) * L + r] = sn
                    big = big or bq
            hh = 0.5 * h * h
            for q in range(3):
                W[(R_G + q) * L + r] = (
                    W[(R_POSE + q) * L + r]
                    + W[(R_J0 + 3 * q) * L + r] * d0
                    + W[(R_J0 + 3 * q + 1) * L + r] * d1
                    + W[(R_J0 + 3 * q + 2) * L + r] * d2
                    + hh * W[(R_B0 + q) * L + r]
                )
            cn, sn, bq = _rotate(
                W[R_CS * L + r], W[(R_CS + 1) * L + r],
                W[(R_G + 2) * L + r] - W[(R_POSE + 2) * L + r],
            )  # fmt: skip
            W[R_ACS * L + r] = cn
            W[(R_ACS + 1) * L + r] = sn
            W[R_FIX * L + r] = 1.0 if (big or bq) else 0.0
            W[R_FDONE * L + r] = 0.0 if W[R_ST * L + r] == STATUS_OK else 1.0
        for r in range(n):
            if final or W[R_FIX * L + r] != 0.0:
                # The new state's cos and sin exactly (so no rounding accumulates over
                # steps); a stage's too if its angle was too large for the series.
                l1 = W[(R_PK + 6) * L + r] if per_lane else l1s
                for q in range(3):
                    t = W[(R_STH + q) * L + r]
                    W[(R_AS + 2 * q) * L + r] = l1 * math.cos(t)
                    W[(R_AS + 2 * q + 1) * L + r] = l1 * math.sin(t)
                if W[R_FIX * L + r] != 0.0:
                    l3 = W[(R_PK + 8) * L + r] if per_lane else l3s
                    W[R_ACS * L + r] = l3 * math.cos(W[(R_G + 2) * L + r])
                    W[(R_ACS + 1) * L + r] = l3 * math.sin(W[(R_G + 2) * L + r])
        fk_plant_lanes(pk, W, n, FK_MAX_JUMP, per_lane)
        first_failure(W, n, R_FST)
        if final:
            break
        if plant == 0:
            accel_lanes(pk, W, n)
        else:
            if extras:  # the stage's torque afresh: friction of this stage's rates
                for r in range(n):
                    for q in range(3):
                        W[(R_ATAU + q) * L + r] = W[(R_TAU + q) * L + r]
            accel_plant_lanes(pk, W, n, plant)
        for r in range(n):
            for q in range(3):
                W[(rk + 9 + q) * L + r] = W[(R_AOUT + q) * L + r]  # k_b of this stage
        first_failure(W, n, R_AST)
    for r in range(n):
        if W[R_ST * L + r] == STATUS_OK:
            for q in range(3):
                W[(R_TH + q) * L + r] = W[(R_NTH + q) * L + r]
                W[(R_THD + q) * L + r] = W[(R_NTHD + q) * L + r]
                W[(R_POSE + q) * L + r] = W[(R_APOSE + q) * L + r]
            for q in range(6):
                W[(R_S + q) * L + r] = W[(R_AS + q) * L + r]
            phi = W[(R_POSE + 2) * L + r]
            l3 = W[(R_PK + 8) * L + r] if per_lane else l3s
            W[R_CS * L + r] = l3 * math.cos(phi)
            W[(R_CS + 1) * L + r] = l3 * math.sin(phi)


# ---------------------------------------------------------------- batched loops
@njit(**_JIT)
def next_block(live, i, hi, idx):
    """Gather the next block: the first up to LANES robots k in i..hi-1 with ``live[k]``
    into idx; returns (where the search stopped, how many were gathered)."""
    n = 0
    while i < hi and n < LANES:
        if live[i]:
            idx[n] = i
            n += 1
        i += 1
    return i, n


# Constants (no allocation per call) for the plain path: no per-robot rows, no extras.
_NO_PARAMS = np.zeros((1, NPK))
_NO_EXTRAS = np.zeros((0, NX))


@njit(**_JIT)
def _rk4_range(pk, pk_all, X, plant, th, thd, pose, tau, dt, n_steps, status, t, lo, hi, W,
               idx):  # fmt: skip
    """:func:`rk4_plant_batch` for robots lo..hi-1 in blocks of LANES: shared parameters
    ``pk`` (37,), or with PLANT_PER_LANE those of pk_all (N, 37); with PLANT_EXTRAS the
    extras X (N, NX), the payload switched on at its pick-up time."""
    L = LANES
    per_lane = (plant & PLANT_PER_LANE) != 0
    extras = (plant & PLANT_EXTRAS) != 0
    failed = 0
    live = status == STATUS_OK
    i, n = next_block(live, lo, hi, idx)
    while n > 0:
        if per_lane:
            load_params_lanes(pk_all, W, idx, n)
        if extras:
            load_extras_lanes(X, W, idx, n)
        load_plant_lanes(pk, W, th, thd, pose, idx, n, per_lane)
        for r in range(n):
            for q in range(3):
                W[(R_TAU + q) * L + r] = tau[idx[r], q]
        for _ in range(n_steps):
            if plant == 0:
                rk4_lanes(pk, W, n, dt, False)
            else:
                if extras:
                    for r in range(n):
                        payload_active(W, r, t[idx[r]])
                rk4_plant_lanes(pk, W, n, dt, False, plant)
            alive = 0
            for r in range(n):
                if W[R_ST * L + r] == STATUS_OK:
                    t[idx[r]] += dt
                    alive += 1
            if alive == 0:
                break
        store_lanes(W, th, thd, pose, idx, n)
        for r in range(n):
            code = int(W[R_ST * L + r])
            if code != STATUS_OK:
                status[idx[r]] = code
                failed += 1
        i, n = next_block(live, i, hi, idx)
    return failed


@njit(**_JIT)
def _rk4_span(pk, X, th, thd, pose, tau, dt, n_steps, status, t, lo, hi):
    """:func:`rk4_plant_batch` for robots lo..hi-1, in blocks of LANES: a shared pk (37,),
    or a per-robot pk (N, 37) in the lanes' rows (PLANT_PER_LANE); X (N, NX) or (0, NX)."""
    W = np.zeros(LANES_WS_SIZE)
    idx = np.zeros(LANES, dtype=np.int64)
    plant = PLANT_EXTRAS if X.shape[0] > 0 else 0
    if pk.ndim == 1:
        return _rk4_range(pk, _NO_PARAMS, X, plant, th, thd, pose, tau, dt, n_steps,
                          status, t, lo, hi, W, idx)  # fmt: skip
    return _rk4_range(pk[0], pk, X, plant | PLANT_PER_LANE, th, thd, pose, tau, dt, n_steps,
                      status, t, lo, hi, W, idx)  # fmt: skip


@njit(**_JIT)
def rk4_batch(pk, th, thd, pose, tau, dt, n_steps, status, t):
    """``n_steps`` RK4 steps of dt for N robots (arrays (N, 3)) under a torque held over
    them; ``pk`` is (37,) shared or (N, 37) per robot (then each lane has its own rows).
    Robots whose status is non-zero are skipped (frozen); t (N,) advances for the others.
    Returns the number of robots that failed during this call. No friction or payload:
    :func:`rk4_plant_batch`."""
    return _rk4_span(pk, _NO_EXTRAS, th, thd, pose, tau, dt, n_steps, status, t, 0,
                     th.shape[0])  # fmt: skip


@njit(**_JIT)
def rk4_plant_batch(pk, X, th, thd, pose, tau, dt, n_steps, status, t):
    """:func:`rk4_batch` of the plant with its extras X (N, NX) per robot (friction,
    payload; layout X_*, :func:`rrr3_gym.simulator.plant_extras`), or (0, NX) for none."""
    return _rk4_span(pk, X, th, thd, pose, tau, dt, n_steps, status, t, 0, th.shape[0])


@njit(**_JIT)
def chunk_bounds(n, n_chunks, c):
    """Robots lo..hi-1 of chunk c when n robots are split in ``n_chunks`` chunks over the
    threads: whole blocks of LANES each (a block split between two threads would run two
    half-empty SIMD loops)."""
    blocks = (n + LANES - 1) // LANES
    lo = (c * blocks // n_chunks) * LANES
    hi = min(n, ((c + 1) * blocks // n_chunks) * LANES)
    return lo, hi


@njit(**_JIT)
def rk4_batch_parallel(pk, th, thd, pose, tau, dt, n_steps, status, t, n_chunks):
    """:func:`rk4_batch` with the robots split in contiguous chunks of whole lane blocks
    over the numba threads (:func:`chunk_bounds`; each robot's result is bitwise the same as
    in the serial loop: robots are independent).
    ``n_chunks``: how many chunks (a few per thread). Returns the number of new failures."""
    return rk4_plant_batch_parallel(pk, _NO_EXTRAS, th, thd, pose, tau, dt, n_steps,
                                    status, t, n_chunks)  # fmt: skip


@njit(cache=True, nogil=True, parallel=True)
def rk4_plant_batch_parallel(pk, X, th, thd, pose, tau, dt, n_steps, status, t, n_chunks):
    """:func:`rk4_plant_batch` split over the numba threads as :func:`rk4_batch_parallel`."""
    n = th.shape[0]
    n_chunks = max(1, min((n + LANES - 1) // LANES, n_chunks))
    failed = np.zeros(n_chunks, dtype=np.int64)
    for c in prange(n_chunks):
        lo, hi = chunk_bounds(n, n_chunks, c)
        failed[c] = _rk4_span(pk, X, th, thd, pose, tau, dt, n_steps, status, t, lo, hi)
    return failed.sum()


@njit(**_JIT)
def accel_batch(pk, th, thd, pose, tau, thdd, status):
    n = th.shape[0]
    shared = pk.ndim == 1
    J = np.empty((3, 3))
    for i in range(n):
        pki = pk if shared else pk[i]
        status[i] = accel_fast(pki, th[i], thd[i], pose[i], tau[i], thdd[i], J)


@njit(**_JIT)
def accel_plant_batch(pk, X, th, thd, pose, tau, t, thdd, status):
    """theta_ddot (N, 3) of the plant (friction, payload X (N, NX), the payload on for
    t >= its pick-up time) at the states (N, 3) under tau (N, 3), through the lanes
    (:func:`measure_plant_lanes`); pk (37,) shared or (N, 37); status (N,)."""
    W = np.zeros(LANES_WS_SIZE)
    idx = np.zeros(LANES, dtype=np.int64)
    N = th.shape[0]
    L = LANES
    live = np.ones(N, dtype=np.bool_)
    plant = PLANT_EXTRAS if X.shape[0] > 0 else 0
    shared = pk.reshape((-1, NPK))[0]
    if pk.ndim == 2:
        plant |= PLANT_PER_LANE
    i, n = next_block(live, 0, N, idx)
    while n > 0:
        if pk.ndim == 2:
            load_params_lanes(pk.reshape((-1, NPK)), W, idx, n)
        if plant & PLANT_EXTRAS:
            load_extras_lanes(X, W, idx, n)
            for r in range(n):
                payload_active(W, r, t[idx[r]])
        load_plant_lanes(shared, W, th, thd, pose, idx, n, pk.ndim == 2)
        for r in range(n):
            for q in range(3):
                W[(R_ATAU + q) * L + r] = tau[idx[r], q]
        measure_plant_lanes(shared, W, n, plant)
        for r in range(n):
            for q in range(3):
                thdd[idx[r], q] = W[(R_AOUT + q) * L + r]
            status[idx[r]] = int(W[R_AST * L + r])
        i, n = next_block(live, i, N, idx)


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
