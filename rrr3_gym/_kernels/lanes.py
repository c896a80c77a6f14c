"""The SIMD-lane kernels: the fast dynamics (:func:`accel_lanes`), FK Newton
(:func:`fk_plant_lanes`) and one RK4 step (:func:`rk4_plant_lanes`) for up to LANES robots
at once, each for the plant (``plant`` flags: per-lane parameters, friction, payload; 0, or
``per_lane`` False: the shared nominal robot, the ideal path).

Every kernel below is one or a few loops ``for r in range(n)`` over lanes 0..n-1 of rows of
``W`` at fixed offsets: rows a fixed LANES apart let LLVM prove they do not overlap and
vectorize (n = 1, a single robot, runs the same operations in the scalar remainder
loop: IEEE operations without fast-math give bitwise the same result either way).

The ideal path runs the plant kernels with zero flags: their ideal twins (``rk4_lanes``,
``fk_lanes``, ``load_lanes``, ``measure_lanes``) were one-line wrappers, and the plant
kernel with zero flags cost no more than they did (-0.1 % to -4.4 % in two runs of
``scripts/twin_kernels.py``, within its noise), bitwise the same, so they are gone. Callers pass the flags as
values (``np.bool_(False)``, ``np.int64(0)``, or the run-time flags), not constants: numba
compiles a callee once per literal value of a constant argument, and each such copy of the
plant kernels (with all they call) cost seconds of compile time for the same machine code up
to a well-predicted branch."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from rrr3_gym._kernels.closure import (
    _JIT,
    FK_MAX_JUMP,
    FK_MAXIT,
    FK_STEP_TOL,
    MAX_JOINT_RATE,
    STATUS_DIVERGED,
    STATUS_OK,
    STATUS_SINGULAR,
    _fk_consts,
    _fk_failure,
    _newton_step,
)
from rrr3_gym._kernels.fast import _accel_body, _consts, _solve_body
from rrr3_gym._kernels.layout import (
    LANES,
    PLANT_EXTRAS,
    PLANT_PER_LANE,
    R_ACS,
    R_AJ,
    R_AMH,
    R_AOUT,
    R_APB,
    R_APOSE,
    R_AS,
    R_AST,
    R_ATAU,
    R_ATHD,
    R_B0,
    R_CS,
    R_FDONE,
    R_FIX,
    R_FST,
    R_G,
    R_J0,
    R_K,
    R_NTH,
    R_NTHD,
    R_PK,
    R_POSE,
    R_S,
    R_ST,
    R_STH,
    R_TAU,
    R_TH,
    R_THD,
    R_XON,
    R_XPICK,
    SERIES_MAX_ANGLE,
    STATUS_CLASSIFY,
)
from rrr3_gym._kernels.plant import (
    _extras_needed,
    _lane_consts,
    _lane_fk_consts,
    _passive_lane,
    _payload_lane,
    friction_lanes,
    lane_pk,
    payload_mass,
)


# kept beside accel_plant_lanes: the plant kernel with zero flags costs +4.6 % to +10.2 % per
# call of LANES robots (357 -> 393 ns: a call not inlined; two runs, scripts/twin_kernels.py)
@njit(inline="always", **_JIT)
def accel_lanes(pk, W, n):
    """:func:`_accel_body` for every lane: reads rows R_AS, R_APOSE (x, y), R_ACS, R_ATHD,
    R_ATAU; writes R_AOUT (theta_ddot), R_AJ, R_APB, R_AMH (M, h for :func:`solve_lanes`)
    and R_AST (status). Shared parameters ``pk``; :func:`accel_plant_lanes` in general."""
    accel_rows(pk, W, n, np.bool_(False))  # a value, not a constant (docstring)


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
            (W[(R_AS + 0) * L + r], W[(R_AS + 1) * L + r], W[(R_AS + 2) * L + r],
             W[(R_AS + 3) * L + r], W[(R_AS + 4) * L + r], W[(R_AS + 5) * L + r]),
            (W[(R_APOSE + 0) * L + r], W[(R_APOSE + 1) * L + r],
             W[(R_ACS + 0) * L + r], W[(R_ACS + 1) * L + r]),
            (W[(R_ATHD + 0) * L + r], W[(R_ATHD + 1) * L + r], W[(R_ATHD + 2) * L + r]),
            (W[(R_ATAU + 0) * L + r], W[(R_ATAU + 1) * L + r], W[(R_ATAU + 2) * L + r]),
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


@njit(inline="always", **_JIT)
def solve_lanes(W, n):
    """theta_ddot = M^-1 (tau - h) into R_AOUT with M, h left in R_AMH by the last
    :func:`accel_lanes` and tau in R_ATAU (a second torque at the same state: one 3x3
    solve). Writes R_AST (M was positive definite there, so only divergence is new)."""
    n = min(n, LANES)  # tells LLVM the rows (LANES apart) never overlap
    for r in range(n):
        W[R_AST * LANES + r] = _solve_lane(W, r)


@njit(inline="always", **_JIT)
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


@njit(**_JIT)
def fk_plant_lanes(pk, W, n, max_jump, per_lane):
    """Forward kinematics of every lane by Newton's method on the loop closures
    f_i = |C_i(pose) - B_i|^2 - l2^2 = 0 (Eq. A.19 for all legs at once, Jacobian 2 A),
    from the guess R_G whose l3 (cos, sin) phi is already in R_ACS, elbows B_i = O_i + s_i
    from R_AS. Lanes with R_FDONE = 1 are left alone. Writes the pose to R_APOSE, its
    l3 (cos, sin) phi to R_ACS (rotated along with each Newton step) and a status to
    R_FST. A converged pose farther than ``max_jump`` (m, rad) from the guess is an
    assembly-mode jump. The shared parameters ``pk``, or with ``per_lane`` (a value, see the
    module docstring) each lane's own (rows R_PK)."""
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
def load_plant_lanes(pk, W, th, thd, pose, idx, n, per_lane):
    """Copy robots idx[0:n] (rows of th, thd, pose (N, 3)) into lanes 0..n-1 with exact
    l1 (cos, sin) theta and l3 (cos, sin) phi, status OK: l1, l3 of the shared parameters
    ``pk``, or with ``per_lane`` of the lanes' rows R_PK (filled first by
    :func:`load_params_lanes`)."""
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
def store_lanes(W, th, thd, pose, idx, n):
    """The lanes' state rows back into robots idx[0:n]."""
    L = LANES
    for r in range(n):
        i = idx[r]
        for q in range(3):
            th[i, q] = W[(R_TH + q) * L + r]
            thd[i, q] = W[(R_THD + q) * L + r]
            pose[i, q] = W[(R_POSE + q) * L + r]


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
    if payload or passive:
        # lane by lane (each writes only its own lane): its parameters read once for both
        c = _consts(pk)
        for r in range(n):
            cr = _lane_consts(W, r) if per_lane else c
            if payload:
                _payload_lane(cr, W, r)
            if passive:
                _passive_lane(cr, W, r)
        resolve_lanes(W, n)


@njit(**_JIT)
def measure_plant_lanes(pk, W, n, plant):
    """The dynamics at each lane's committed state (R_TH.., exact trig) under the torque
    in R_ATAU: the measured acceleration, J and bias of that state, of the plant
    (:func:`accel_plant_lanes`: friction and payload included; ``plant`` 0:
    :func:`accel_lanes`, the shared nominal robot)."""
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
def pickup_lanes(pk, W, n, plant):
    """The momentum-conserving pick-up of the lanes whose R_XPICK is set (by
    :func:`payload_active`): a part at rest caught by the platform is an inelastic impact
    whose impulse acts through the closed chain only, so the generalized momentum is
    conserved, M+ theta_dot+ = M- theta_dot- (M-: the robot, M+ = M- + the payload's
    share, :func:`payload_mass`, at the same configuration). Writes theta_dot+ to R_THD
    and clears R_XPICK; R_ATAU and the dynamics rows are left stale (the caller measures
    next). A lane whose configuration is singular keeps its rates (its step fails)."""
    n = min(n, LANES)  # tells LLVM the rows (LANES apart) never overlap
    L = LANES
    picks = 0
    for r in range(n):
        if W[R_XPICK * L + r] != 0.0:
            W[R_XON * L + r] = 0.0  # M- first: the robot alone
            picks += 1
    if picks == 0:
        return
    measure_plant_lanes(pk, W, n, plant)
    c = _consts(pk)
    per_lane = (plant & PLANT_PER_LANE) != 0
    for r in range(n):
        if W[R_XPICK * L + r] == 0.0:
            continue
        W[R_XPICK * L + r] = 0.0
        W[R_XON * L + r] = 1.0
        if W[R_AST * L + r] != STATUS_OK:
            continue
        m = payload_mass(_lane_consts(W, r) if per_lane else c, W, r)
        m00, m01, m02 = W[R_AMH * L + r], W[(R_AMH + 1) * L + r], W[(R_AMH + 2) * L + r]
        m11, m12, m22 = W[(R_AMH + 3) * L + r], W[(R_AMH + 4) * L + r], W[(R_AMH + 5) * L + r]
        t0, t1, t2 = W[R_THD * L + r], W[(R_THD + 1) * L + r], W[(R_THD + 2) * L + r]
        o0, o1, o2, st = _solve_body(
            m00 + m[0], m01 + m[1], m02 + m[2], m11 + m[3], m12 + m[4], m22 + m[5],
            m00 * t0 + m01 * t1 + m02 * t2,
            m01 * t0 + m11 * t1 + m12 * t2,
            m02 * t0 + m12 * t1 + m22 * t2,
        )  # fmt: skip
        if st == STATUS_OK:
            W[R_THD * L + r] = o0
            W[(R_THD + 1) * L + r] = o1
            W[(R_THD + 2) * L + r] = o2


@njit(inline="always", **_JIT)
def first_failure(W, n, row):
    """R_ST = the status in ``row`` for the lanes that had none yet (the first failure of a
    robot is the one it keeps)."""
    n = min(n, LANES)  # tells LLVM the rows (LANES apart) never overlap
    L = LANES
    for r in range(n):
        if W[R_ST * L + r] == STATUS_OK and W[row * L + r] != STATUS_OK:
            W[R_ST * L + r] = W[row * L + r]


@njit(**_JIT)
def rk4_plant_lanes(pk, W, n, dt, warm, plant):
    """One classical RK4 step of (theta, theta_dot) of every lane under the torque R_TAU
    held over ``dt`` [s]; the pose is re-solved by FK at every stage, so the loop closures
    never drift. A lane whose R_ST is not OK is skipped; a lane that fails gets its status
    in R_ST and keeps its state. ``warm``: :func:`measure_plant_lanes` was just called at
    this same state with the same ``plant``, so stage 1 reuses its M, h, J and bias (bitwise
    the same result).

    Stages 2-4 track the pose by Newton from the second-order prediction pose0 +
    J0 (th - th0) + h^2 bias0 / 2 (error O(h^3): one Newton step converges); their cos and
    sin come from the exact ones at the step's start rotated by the (small) stage angle.
    ``plant`` flags (a value: module docstring): PLANT_PER_LANE, PLANT_EXTRAS (see
    :func:`accel_plant_lanes`; the friction torque is recomputed at every stage from that
    stage's rates, never held over the step); 0: the shared nominal robot (the ideal
    path)."""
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
