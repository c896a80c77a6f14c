"""The NOC dynamics of the 3-RRR in JAX (float64), in the closed form of the hot path
(:mod:`rrr3_gym._kernels.fast`, Eqs. 5-8): M = T^T M_total T and h = T^T M_total (T_dot
theta_dot) - T^T W^g per body, no T matrix, then theta_ddot = M^-1 (tau - h) by the
adjugate. Same arithmetic in the same order as the numba kernel (results equal to
round-off), the same packed parameters ``pk`` and status codes.

The work is split where the env's loop shares it: :func:`terms` at a state (J, the bias
acceleration, M, h and the health check) is computed once, then :func:`solve` for each
torque (the measured acceleration under the previous torque, then RK4's first stage under
the new one, at the same state).
"""

from __future__ import annotations

import jax.numpy as jnp

from rrr3_gym._kernels import (
    PARALLEL_SINGULAR_TOL,
    SERIAL_SINGULAR_TOL,
    STATUS_DIVERGED,
    STATUS_OK,
    STATUS_SINGULAR,
)
from rrr3_gym._kernels import fast as _fast
from rrr3_gym.jax.kinematics import adjugate_rows, closure_terms

__all__ = ["terms", "solve", "accel"]


_distal = _fast._distal.py_func
_adjugate_solve = _fast._adjugate_solve.py_func  # M^-1 q and det M: the kernel's arithmetic
"""``acc`` (M upper triangle (6), h (3)) plus distal link i's terms: the numba kernel's own
Python function (:func:`rrr3_gym._kernels.fast._distal`, pure arithmetic on scalars), traced
by JAX, so the arithmetic and its order are the numba kernel's by construction."""


def terms(pk, s, platform, rates):
    """The dynamics at a state without the torque (:func:`rrr3_gym._kernels._accel_body` up
    to its solve): s = l1 (cos, sin) theta_i (6) [m], platform = (x, y, cp, sp) with
    (cp, sp) = l3 (cos, sin) phi [m], rates theta_dot (3) [rad/s]. Returns a dict: ``J``
    (9, row-major) the platform Jacobian, ``bias`` (3) the platform acceleration at
    theta_ddot = 0 [m/s^2, rad/s^2], ``M`` (6, upper triangle) [kg m^2], ``h`` (3) [Nm], and
    ``healthy`` (bool: both singularity measures above their tolerances)."""
    sx0, sy0, sx1, sy1, sx2, sy2 = s
    x, y, cp, sp = platform
    t0, t1, t2 = rates
    ox0, oy0, ox1, oy1, ox2, oy2 = pk[0], pk[1], pk[2], pk[3], pk[4], pk[5]
    l1, l2, l3 = pk[6], pk[7], pk[8]
    m0, m1, m2, m3, m4, m5, m6 = (pk[12 + q] for q in range(7))
    I0, I1, I2, I3, I4, I5, I6 = (pk[19 + q] for q in range(7))
    gx, gy = pk[26], pk[27]
    inv_l2sq = 1.0 / (l2 * l2)
    ct = closure_terms(pk, x, y, cp, sp,
                       (ox0 + sx0, oy0 + sy0, ox1 + sx1, oy1 + sy1, ox2 + sx2, oy2 + sy2))  # fmt: skip
    (rx0, ry0, rx1, ry1, rx2, ry2, ux0, uy0, ux1, uy1, ux2, uy2, a02, a12, a22, _, _, _,
     det) = ct  # fmt: skip
    bd0 = sx0 * uy0 - sy0 * ux0  # Bd_i = cross(s_i, u_i)
    bd1 = sx1 * uy1 - sy1 * ux1
    bd2 = sx2 * uy2 - sy2 * ux2
    # health (rrr3_gym._kernels.health): Hadamard ratio of the row-normalised A, serial |sin|
    prod = (
        jnp.sqrt(ux0 * ux0 + uy0 * uy0 + (a02 / l3) ** 2)
        * jnp.sqrt(ux1 * ux1 + uy1 * uy1 + (a12 / l3) ** 2)
        * jnp.sqrt(ux2 * ux2 + uy2 * uy2 + (a22 / l3) ** 2)
    )
    stol = SERIAL_SINGULAR_TOL * l1 * l2
    healthy = (
        (jnp.abs(det / l3) >= PARALLEL_SINGULAR_TOL * prod)
        & (jnp.abs(bd0) >= stol)
        & (jnp.abs(bd1) >= stol)
        & (jnp.abs(bd2) >= stol)
    )
    i00, i01, i02, i10, i11, i12, i20, i21, i22 = adjugate_rows(ct)
    # J = A^-1 diag(Bd)
    j00, j01, j02 = i00 * bd0, i01 * bd1, i02 * bd2
    j10, j11, j12 = i10 * bd0, i11 * bd1, i12 * bd2
    j20, j21, j22 = i20 * bd0, i21 * bd1, i22 * bd2
    xd = j00 * t0 + j01 * t1 + j02 * t2
    yd = j10 * t0 + j11 * t1 + j12 * t2
    phid = j20 * t0 + j21 * t1 + j22 * t2
    phid2 = phid * phid
    # platform bias acceleration: A a_p = b, b_i = -|w_i|^2 + phid^2 u.r - thd_i^2 u.s
    legs = ((ux0, uy0, rx0, ry0, sx0, sy0, t0), (ux1, uy1, rx1, ry1, sx1, sy1, t1),
            (ux2, uy2, rx2, ry2, sx2, sy2, t2))  # fmt: skip
    b = []
    for ux, uy, rx, ry, sx, sy, t in legs:
        wx, wy = xd - phid * ry + t * sy, yd + phid * rx - t * sx
        b.append(-(wx * wx + wy * wy) + phid2 * (ux * rx + uy * ry) - t * t * (ux * sx + uy * sy))
    b0, b1, b2 = b
    axp = i00 * b0 + i01 * b1 + i02 * b2
    ayp = i10 * b0 + i11 * b1 + i12 * b2
    aphi = i20 * b0 + i21 * b1 + i22 * b2
    # proximal link i: M_ii += I_i + m_i |s_i|^2 / 4, only gravity enters h; platform: twist
    # rows (omega, vx, vy) = rows (2, 0, 1) of J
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
    for q, ((ux, uy, rx, ry, sx, sy, t), md, Id) in enumerate(zip(legs, (m3, m4, m5),
                                                                   (I3, I4, I5))):  # fmt: skip
        e = tuple(1.0 if c == q else 0.0 for c in range(3))
        acc = _distal(acc, J9, (ux, uy, rx, ry, sx, sy), e, pa, t * t, (md, Id), inv_l2sq, g)
    return {
        "J": jnp.stack(J9),
        "bias": jnp.stack([axp, ayp, aphi]),
        "M": jnp.stack(acc[:6]),
        "h": jnp.stack(acc[6:]),
        "healthy": healthy,
    }


def solve(tm, tau):
    """theta_ddot = M^-1 (tau - h) [rad/s^2] for the joint torque ``tau`` (3,) [Nm] at the
    state of :func:`terms` ``tm``, by the adjugate of the symmetric M; and the status
    (:func:`rrr3_gym._kernels._solve_body` and the health check: STATUS_SINGULAR if the
    state is unhealthy or M is not positive definite, STATUS_DIVERGED if not finite)."""
    q = (tau[0] - tm["h"][0], tau[1] - tm["h"][1], tau[2] - tm["h"][2])
    o0, o1, o2, detm = _adjugate_solve(*(tm["M"][k] for k in range(6)), *q)
    finite = (jnp.abs(o0) < jnp.inf) & (jnp.abs(o1) < jnp.inf) & (jnp.abs(o2) < jnp.inf)
    st = jnp.where(finite, float(STATUS_OK), float(STATUS_DIVERGED))
    st = jnp.where((detm > 0.0) & tm["healthy"], st, float(STATUS_SINGULAR))
    return jnp.stack([o0, o1, o2]), st


def accel(pk, theta, theta_dot, pose, tau):
    """theta_ddot [rad/s^2] at (theta, theta_dot, pose) under ``tau`` [Nm] (Eqs. 5-8), the
    platform Jacobian J (3, 3) and a status: :func:`rrr3_gym._kernels.accel_fast` (exact
    trigonometry of the state)."""
    l1, l3 = pk[6], pk[8]
    s = tuple(f(theta[q]) * l1 for q in range(3) for f in (jnp.cos, jnp.sin))
    platform = (pose[0], pose[1], l3 * jnp.cos(pose[2]), l3 * jnp.sin(pose[2]))
    tm = terms(pk, s, platform, (theta_dot[0], theta_dot[1], theta_dot[2]))
    thdd, st = solve(tm, tau)
    return thdd, tm["J"].reshape(3, 3), st
