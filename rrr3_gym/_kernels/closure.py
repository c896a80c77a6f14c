"""The closure of the 3-RRR in the readable form: geometry (s_i, r_i, u_i), the velocity
Jacobians (A, Bd), the singularity measures, inverse kinematics (Eqs. A.1-A.8) and forward
kinematics by Newton's method on the loop closures (Eq. A.19), one robot at a time; the
status codes (``STATUS_*``) and tolerances every kernel shares. Notation: see
:mod:`rrr3_gym._kernels`."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from rrr3_gym._jit import JIT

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

_JIT = JIT  # the one spelling of the options (rrr3_gym._jit)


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


@njit(inline="always", **_JIT)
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


@njit(inline="always", **_JIT)
def _fk_core(pk, gx, gy, gphi, out, max_jump, bx0, by0, bx1, by1, bx2, by2):
    """:func:`fk_newton` from the guess (gx, gy, gphi), given the elbow positions B_i;
    the pose is written to out[0:3]. (The simulator's own, SIMD form is :func:`fk_plant_lanes`.)"""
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
