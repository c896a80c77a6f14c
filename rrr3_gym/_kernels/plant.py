"""The plant extras in lanes (:mod:`rrr3_gym.realism`): each lane's own parameters (rows
R_PK, PLANT_PER_LANE) and its friction and payload (rows R_X, layout ``X_*``,
PLANT_EXTRAS): the motor friction is a torque of the stage's own rates added before every
dynamics evaluation (:func:`friction_lanes`); the payload (an 8th body,
:func:`_payload_lane`) and the passive joints' friction (:func:`_passive_lane`) are added
to (M, h) after it; :func:`rrr3_gym._kernels.lanes.accel_plant_lanes` composes them."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from rrr3_gym._kernels.closure import _JIT
from rrr3_gym._kernels.layout import (
    LANES,
    NPK,
    NX,
    PAYLOAD_AT_TOL,
    R_ACS,
    R_AJ,
    R_AMH,
    R_APB,
    R_APOSE,
    R_AS,
    R_ATAU,
    R_ATHD,
    R_PK,
    R_X,
    R_XON,
    R_XPICK,
    X_COULOMB,
    X_PAT,
    X_PCOULOMB,
    X_PINERTIA,
    X_PMASS,
    X_PMOMENTUM,
    X_POFFSET,
    X_PVISCOUS,
    X_VISCOUS,
    X_VSCALE,
)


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


@njit(inline="always", **_JIT)
def payload_active(W, r, t, dt):
    """R_XON of lane r for a physics step of ``dt`` [s] starting at ``t`` [s]: the payload is
    on from its pick-up time ``at`` (X_PAT) on (the plant's parameters change at that step).
    R_XPICK = 1 if this is the step of a pick-up (at > 0) that conserves the generalized
    momentum (X_PMOMENTUM): :func:`rrr3_gym._kernels.lanes.pickup_lanes` then changes the
    joint rates before the step."""
    L = LANES
    at = W[(R_X + X_PAT) * L + r] - PAYLOAD_AT_TOL
    on = t >= at
    W[R_XON * L + r] = 1.0 if on else 0.0
    first = on and t - dt < at and at > 0.0
    W[R_XPICK * L + r] = 1.0 if (first and W[(R_X + X_PMOMENTUM) * L + r] != 0.0) else 0.0


@njit(inline="always", **_JIT)
def _smooth_friction(viscous, coulomb, scale, w):
    """Friction torque [Nm] at a joint turning at w [rad/s]: -viscous w - coulomb s(w / scale)
    with the algebraic sigmoid s(x) = x / sqrt(1 + x^2) (the smooth Coulomb law of
    :class:`rrr3_gym.realism.Friction`). Branch-free, one sqrt and one division: SIMD lanes
    evaluate it as vector instructions (a libm tanh or expm1 is a scalar call per lane)."""
    x = w / scale
    return -viscous * w - coulomb * (x / math.sqrt(1.0 + x * x))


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
def _payload_columns(c, W, r):
    """Lane r's payload twist columns (omega_j = J_phi,j; v_j = J_p,j + J_phi,j E r_c) and its
    (mass, inertia), zero while it is off (R_XON = 0): (j2 (3), vx (3), vy (3), rc (2), mp,
    Ip), from J in R_AJ and l3 (cos, sin) phi in R_ACS."""
    l3 = c[8]
    L = LANES
    j00, j01, j02 = W[R_AJ * L + r], W[(R_AJ + 1) * L + r], W[(R_AJ + 2) * L + r]
    j10, j11, j12 = W[(R_AJ + 3) * L + r], W[(R_AJ + 4) * L + r], W[(R_AJ + 5) * L + r]
    j20, j21, j22 = W[(R_AJ + 6) * L + r], W[(R_AJ + 7) * L + r], W[(R_AJ + 8) * L + r]
    cp, sp = W[R_ACS * L + r], W[(R_ACS + 1) * L + r]
    on = W[R_XON * L + r]
    mp = on * W[(R_X + X_PMASS) * L + r]
    Ip = on * W[(R_X + X_PINERTIA) * L + r]
    ofx, ofy = W[(R_X + X_POFFSET) * L + r], W[(R_X + X_POFFSET + 1) * L + r]
    rcx = (cp * ofx - sp * ofy) / l3
    rcy = (sp * ofx + cp * ofy) / l3
    vx0, vx1, vx2 = j00 - j20 * rcy, j01 - j21 * rcy, j02 - j22 * rcy
    vy0, vy1, vy2 = j10 + j20 * rcx, j11 + j21 * rcx, j12 + j22 * rcx
    return (j20, j21, j22), (vx0, vx1, vx2), (vy0, vy1, vy2), (rcx, rcy), mp, Ip


@njit(inline="always", **_JIT)
def payload_mass(c, W, r):
    """The payload's share of lane r's mass matrix, Ip J_phi J_phi^T + mp v v^T: its
    entries (00, 01, 02, 11, 12, 22) [kg m^2]."""
    (j20, j21, j22), (vx0, vx1, vx2), (vy0, vy1, vy2), _, mp, Ip = _payload_columns(c, W, r)
    return (
        Ip * j20 * j20 + mp * (vx0 * vx0 + vy0 * vy0),
        Ip * j20 * j21 + mp * (vx0 * vx1 + vy0 * vy1),
        Ip * j20 * j22 + mp * (vx0 * vx2 + vy0 * vy2),
        Ip * j21 * j21 + mp * (vx1 * vx1 + vy1 * vy1),
        Ip * j21 * j22 + mp * (vx1 * vx2 + vy1 * vy2),
        Ip * j22 * j22 + mp * (vx2 * vx2 + vy2 * vy2),
    )


@njit(inline="always", **_JIT)
def _payload_lane(c, W, r):
    """Adds to lane r's (M, h) in R_AMH (left by :func:`accel_lanes`) the payload's NOC
    terms: an 8th rigid body on the platform, mass mp, inertia Ip, CoM at P + r_c with
    r_c = R(phi) offset. Twist columns omega_j = J_phi,j, v_j = J_p,j + J_phi,j E r_c; bias
    acceleration a_c = a_p + aphi E r_c - phid^2 r_c (a_p, aphi: the platform's at
    theta_ddot = 0, R_APB), so M += Ip J_phi J_phi^T + mp v v^T and
    h += J_phi Ip aphi + v . mp (a_c - g) (Eqs. 5-8 for one more body: exact for any
    offset). Off (R_XON = 0) it adds exact zeros."""
    gx, gy = c[29], c[30]
    L = LANES
    (j20, j21, j22), (vx0, vx1, vx2), (vy0, vy1, vy2), (rcx, rcy), mp, Ip = _payload_columns(
        c, W, r
    )
    t0, t1, t2 = W[R_ATHD * L + r], W[(R_ATHD + 1) * L + r], W[(R_ATHD + 2) * L + r]
    phid = j20 * t0 + j21 * t1 + j22 * t2
    axp, ayp, aphi = W[R_APB * L + r], W[(R_APB + 1) * L + r], W[(R_APB + 2) * L + r]
    fx = mp * (axp - aphi * rcy - phid * phid * rcx - gx)
    fy = mp * (ayp + aphi * rcx - phid * phid * rcy - gy)
    fw = Ip * aphi
    m = payload_mass(c, W, r)
    for q in range(6):
        W[(R_AMH + q) * L + r] += m[q]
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
    passes that block needs (each costs a loop over the lanes)."""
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
