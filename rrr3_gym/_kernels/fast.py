"""The fast form of the NOC dynamics (hot path): the same Eqs. 5-8 arranged for speed, in
closed form per body with every temporary a local scalar: no T or T_dot matrix (only the
bias accelerations T_dot theta_dot are needed), the proximal links' constant mass terms,
rank-one updates of M per body. tests/test_dynamics.py holds it equal to the readable form
(:mod:`rrr3_gym._kernels.noc`), tests/test_dynamics_crosscheck.py to an independent
formulation. :func:`_accel_body` is the loop body of the lanes (:mod:`.lanes`)."""

from __future__ import annotations

import math

from numba import njit

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from rrr3_gym._kernels.closure import (
    _JIT,
    PARALLEL_SINGULAR_TOL,
    SERIAL_SINGULAR_TOL,
    STATUS_DIVERGED,
    STATUS_OK,
    STATUS_SINGULAR,
    _closure_terms,
)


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
def _distal(acc, J, leg, e, platform, td2, body, inv_l2sq, g):
    """``acc`` = (M upper triangle (6), h (3)) plus distal link i's terms: twist columns
    omega_j = cross(u_i, Cdot_ij - Bdot_ij) / l2^2, v_j = (Bdot_ij + Cdot_ij) / 2 with
    Cdot_ij = J_p,j + J_phi,j E r_i and Bdot_ij = e_j E s_i (e = unit vector of leg i); bias
    accelerations C''_i = a_p + aphi E r_i - phid^2 r_i, B''_i = -thd_i^2 s_i. J: the
    platform Jacobian (9, row-major); leg = (u_i, r_i, s_i) as (x, y) pairs [m];
    platform = (a_p (x, y) [m/s^2], aphi [rad/s^2], phid^2 [rad^2/s^2]) at theta_ddot = 0;
    td2 = thd_i^2; body = (mass [kg], inertia [kg m^2]) of the distal link; g gravity."""
    ux, uy, rx, ry, sx, sy = leg
    e0, e1, e2 = e
    axp, ayp, aphi, phid2 = platform
    md, Id = body
    gx, gy = g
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
def _adjugate_solve(M00, M01, M02, M11, M12, M22, q0, q1, q2):
    """M^-1 q for the symmetric M (upper triangle) by the adjugate, and det M: pure
    arithmetic, also traced by the JAX backend (its ``py_func``)."""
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
    return o0, o1, o2, detm


@njit(inline="always", **_JIT)
def _solve_body(M00, M01, M02, M11, M12, M22, q0, q1, q2):
    """M^-1 q for the symmetric M by the adjugate, and a status code (M not positive
    definite: singular; a non-finite result: diverged)."""
    o0, o1, o2, detm = _adjugate_solve(M00, M01, M02, M11, M12, M22, q0, q1, q2)
    st = STATUS_OK
    if not (abs(o0) < math.inf and abs(o1) < math.inf and abs(o2) < math.inf):
        st = STATUS_DIVERGED
    if not (detm > 0.0):
        st = STATUS_SINGULAR
    return o0, o1, o2, st


@njit(inline="always", **_JIT)
def _accel_body(c, s, platform, rates, tau):
    """theta_ddot = M^-1 (tau - h), M = T^T M_total T, h = T^T M_total (T_dot thd) - T^T W^g
    (Eqs. 5-8) at s = (s_ix, s_iy) = l1 (cos, sin) theta_i (6) [m], platform = (x, y, cp,
    sp): the position [m] and (cp, sp) = l3 (cos, sin) phi [m], rates t (3) [rad/s],
    torque tau (3) [Nm]; ``c`` the parameters (:func:`_consts`). The bias accelerations
    T_dot thd come from the twice differentiated closures A a_p = b (a_p the platform
    acceleration at theta_ddot = 0).
    Returns (thdd (3), J (9, row-major), a_p (3), M upper triangle (6), h (3), status)
    (all floats: a uniform tuple can be indexed in a loop)."""
    sx0, sy0, sx1, sy1, sx2, sy2 = s
    x, y, cp, sp = platform
    t0, t1, t2 = rates
    tau0, tau1, tau2 = tau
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
    pa = (axp, ayp, aphi, phid2)
    g = (gx, gy)
    acc = _distal(acc, J9, (ux0, uy0, rx0, ry0, sx0, sy0), (1.0, 0.0, 0.0), pa, t0 * t0,
                  (m3, I3), inv_l2sq, g)  # fmt: skip
    acc = _distal(acc, J9, (ux1, uy1, rx1, ry1, sx1, sy1), (0.0, 1.0, 0.0), pa, t1 * t1,
                  (m4, I4), inv_l2sq, g)  # fmt: skip
    acc = _distal(acc, J9, (ux2, uy2, rx2, ry2, sx2, sy2), (0.0, 0.0, 1.0), pa, t2 * t2,
                  (m5, I5), inv_l2sq, g)  # fmt: skip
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
        (l1 * math.cos(th[0]), l1 * math.sin(th[0]), l1 * math.cos(th[1]),
         l1 * math.sin(th[1]), l1 * math.cos(th[2]), l1 * math.sin(th[2])),
        (pose[0], pose[1], l3 * math.cos(pose[2]), l3 * math.sin(pose[2])),
        (thd[0], thd[1], thd[2]), (tau[0], tau[1], tau[2]),
    )  # fmt: skip
    thdd[0], thdd[1], thdd[2] = res[0], res[1], res[2]
    for q in range(9):
        J[q // 3, q % 3] = res[3 + q]
    return int(res[24])
