"""The measurement and the observation of the frame kernels (:mod:`rrr3_gym.envs._frame_kernel`):
step 2 of its loop for a block of lanes (the plant's theta_ddot under the torque applied in
the previous step, then what the controllers see, ``P_M*``: with ``realism`` the sensors and
the FK of the measured theta on the nominal geometry, ideal: copies of the true signals), the
observation and error entries built from it, and :func:`observe_batch` (the observation
after a reset). The arrays come in the records of :mod:`rrr3_gym.envs._frame_layout`,
named (fields read by name; :func:`observe_batch` names the plain tuples it is given).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from rrr3_gym._jit import JIT, wrap
from rrr3_gym._kernels import (
    FK_MAX_JUMP,
    LANES,
    LANES_WS_SIZE,
    PLANT_EXTRAS,
    PLANT_PER_LANE,
    R_ACS,
    R_AJ,
    R_AOUT,
    R_APOSE,
    R_AS,
    R_AST,
    R_ATAU,
    R_CS,
    R_FDONE,
    R_FST,
    R_G,
    R_PK,
    R_POSE,
    R_S,
    R_TH,
    R_THD,
    STATUS_OK,
    STATUS_SINGULAR,
    _rotate,
    fk_plant_lanes,
    geometry,
    jacobian_parts,
    load_extras_lanes,
    load_params_lanes,
    load_plant_lanes,
    measure_plant_lanes,
    next_block,
    payload_active,
    pickup_lanes,
    solve3,
)
from rrr3_gym._sensing import sense
from rrr3_gym.envs._frame_layout import (
    ACCELERATION_SCALE,
    E_DT,
    E_OBS_COUNT,
    E_OBS_MAP,
    E_PHASE_PERIOD,
    E_PLANT,
    E_REAL,
    E_REF_PERIODIC,
    I_DIST_START,
    I_REF_START,
    I_STATUS,
    I_STEP,
    JOINT_ERROR_SCALE,
    JOINT_RATE_ERROR_SCALE,
    JOINT_RATE_SCALE,
    LANE_SIZE,
    LN_APPLIED,
    LN_MIN_ELBOW,
    LN_MIN_PARALLEL,
    LN_PEAK_JOINT_SPEED,
    LN_PEAK_POSITION_ERROR,
    LN_PEAK_TORQUE,
    O_BASE_TORQUE,
    O_DISTURBANCE,
    O_JOINT_ERROR,
    O_MEASURED_JOINT_ERROR,
    O_ORIENTATION_ERROR,
    O_POSE,
    O_POSE_D,
    O_POSITION_ERROR,
    O_R_EFF,
    O_R_ORI,
    O_R_POS,
    O_REWARD,
    O_TORQUE,
    OB_ACCELERATION,
    OB_JOINT_ERROR,
    OB_JOINT_RATE_ERROR,
    OB_ORIENTATION_ERROR,
    OB_PHASE,
    OB_POSE_RATE_ERROR,
    OB_POSITION_ERROR,
    OB_REF_JOINT_RATE,
    OB_TORQUE,
    OBS_BASE_SIZE,
    ORIENTATION_ERROR_SCALE,
    P_J,
    P_MJ,
    P_MPOSE,
    P_MTAU,
    P_MTH,
    P_MTHD,
    P_MTHDD,
    P_POSE,
    P_TAU,
    P_TH,
    P_THD,
    P_THDD,
    POSE_RATE_ERROR_SCALE,
    POSITION_ERROR_SCALE,
    REF_POSE,
    REF_POSE_RATE,
    REF_THETA,
    REF_THETA_DOT,
    TORQUE_SCALE,
    ChainRecord,
    PlantRecord,
    Scratch,
    StateRecord,
    TaskRecord,
    WorkRecord,
)


@njit(inline="always", **JIT)
def _ref_index(ecfg, ref_start, ref_len, k):
    """Row of the reference table for physics step k (``ref_start``: istate's I_REF_START)."""
    if ecfg[E_REF_PERIODIC] != 0.0:
        return k % ref_len
    return k - ref_start


@njit(**JIT)
def observe_one(ecfg, phys_i, ctrl_i, istate_i, ref, dist, i, obs_i, out_i, st):
    """The observation (from the measured signals ``P_M*``) and the error entries of ``out``
    (from the true state) at the current step, after the measurement (step 2) of status
    ``st`` wrote its theta_ddot and J into ``phys_i`` (on failure the measured acceleration
    is reported as 0)."""
    k = istate_i[I_STEP]
    row = 0 if ref.shape[0] == 1 else i
    r = ref[row, _ref_index(ecfg, istate_i[I_REF_START], ref.shape[1], k)]
    d = dist[i, k - istate_i[I_DIST_START]]
    pose_rate_known = st == STATUS_OK
    if not pose_rate_known:
        for j in range(3):
            phys_i[P_THDD + j] = 0.0  # no measurement at a singular state: reported as 0
            phys_i[P_MTHDD + j] = 0.0
    for j in range(3):
        out_i[O_DISTURBANCE + j] = d[j]
        out_i[O_TORQUE + j] = phys_i[P_TAU + j]
    # platform twist J theta_dot (both measured) against the reference's
    for a in range(3):
        v = 0.0
        if pose_rate_known:
            for b in range(3):
                v += phys_i[P_MJ + 3 * a + b] * phys_i[P_MTHD + b]
        else:
            v = r[REF_POSE_RATE + a]  # J unknown (singular state): the reference's rate, error 0
        obs_i[OB_POSE_RATE_ERROR + a] = (v - r[REF_POSE_RATE + a]) / POSE_RATE_ERROR_SCALE
    # true errors (reward, info, termination)
    ex = phys_i[P_POSE] - r[REF_POSE]
    ey = phys_i[P_POSE + 1] - r[REF_POSE + 1]
    out_i[O_POSITION_ERROR] = math.sqrt(ex * ex + ey * ey)
    out_i[O_ORIENTATION_ERROR] = wrap(phys_i[P_POSE + 2] - r[REF_POSE + 2])
    for j in range(3):
        out_i[O_POSE + j] = phys_i[P_POSE + j]
        out_i[O_POSE_D + j] = r[REF_POSE + j]
        out_i[O_JOINT_ERROR + j] = wrap(r[REF_THETA + j] - phys_i[P_TH + j])
    # measured errors (the observation)
    ex = phys_i[P_MPOSE] - r[REF_POSE]
    ey = phys_i[P_MPOSE + 1] - r[REF_POSE + 1]
    eo = wrap(phys_i[P_MPOSE + 2] - r[REF_POSE + 2])
    for j in range(3):
        je = wrap(r[REF_THETA + j] - phys_i[P_MTH + j])
        out_i[O_MEASURED_JOINT_ERROR + j] = je
        obs_i[OB_JOINT_ERROR + j] = je / JOINT_ERROR_SCALE
        obs_i[OB_JOINT_RATE_ERROR + j] = (
            r[REF_THETA_DOT + j] - phys_i[P_MTHD + j]
        ) / JOINT_RATE_ERROR_SCALE
        obs_i[OB_REF_JOINT_RATE + j] = r[REF_THETA_DOT + j] / JOINT_RATE_SCALE
        obs_i[OB_ACCELERATION + j] = phys_i[P_MTHDD + j] / ACCELERATION_SCALE
        obs_i[OB_TORQUE + j] = phys_i[P_MTAU + j] / TORQUE_SCALE
    obs_i[OB_POSITION_ERROR] = ex / POSITION_ERROR_SCALE
    obs_i[OB_POSITION_ERROR + 1] = ey / POSITION_ERROR_SCALE
    obs_i[OB_ORIENTATION_ERROR] = eo / ORIENTATION_ERROR_SCALE
    period = ecfg[E_PHASE_PERIOD]
    angle = 2.0 * math.pi * ((k * ecfg[E_DT]) % period) / period
    obs_i[OB_PHASE] = math.cos(angle)
    obs_i[OB_PHASE + 1] = math.sin(angle)
    for q in range(int(ecfg[E_OBS_COUNT])):
        src = int(ecfg[E_OBS_MAP + 2 * q])
        value = ctrl_i[src] if src >= 0 else 0.0
        obs_i[OBS_BASE_SIZE + q] = value / ecfg[E_OBS_MAP + 2 * q + 1]


@njit(**JIT)
def scratch():
    """Per-thread work arrays of the signal chain (allocated once per block range), a
    :class:`~rrr3_gym.envs._frame_layout.Scratch`."""
    return Scratch(np.zeros(12), np.zeros(12), np.zeros(3), np.zeros(3), np.zeros(3),
                   np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 3)),
                   np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))  # fmt: skip


@njit(inline="always", **JIT)
def _sense_one(cfg, sst, phys_i, W, r, pk, per_lane, sc):
    """Step 2 of ``realism`` for robot lane r: the sensors (:func:`rrr3_gym._sensing.sense`)
    on the true theta, theta_dot (W), theta_ddot and the torque applied over the last step
    (``phys_i``), into ``P_M*``; then lane r set up for the FK of the measured theta on the
    nominal geometry ``pk`` (:func:`_measured_pose`): its elbows (R_AS) and the last
    measured pose as the guess (R_G, l3 (cos, sin) phi in R_ACS)."""
    x, meas = sc.sense_in, sc.sense_out
    L = LANES
    for j in range(3):
        x[j] = W[(R_TH + j) * L + r]
        x[3 + j] = W[(R_THD + j) * L + r]
        x[6 + j] = phys_i[P_THDD + j]
        x[9 + j] = phys_i[P_TAU + j]
    sense(cfg, sst, x, meas)
    # cos and sin of the measured angles from the true ones' (R_S, R_CS, exact) rotated by
    # the small difference (_rotate's series), libm only beyond SERIES_MAX_ANGLE
    l1, l3 = pk[6], pk[8]
    plant_l1 = W[(R_PK + 6) * L + r] if per_lane else l1
    plant_l3 = W[(R_PK + 8) * L + r] if per_lane else l3
    for j in range(3):
        phys_i[P_MTH + j] = meas[j]
        phys_i[P_MTHD + j] = meas[3 + j]
        phys_i[P_MTHDD + j] = meas[6 + j]
        phys_i[P_MTAU + j] = meas[9 + j]
        c, sn, big = _rotate(W[(R_S + 2 * j) * L + r], W[(R_S + 2 * j + 1) * L + r],
                             meas[j] - W[(R_TH + j) * L + r])  # fmt: skip
        if big:
            c, sn = plant_l1 * math.cos(meas[j]), plant_l1 * math.sin(meas[j])
        W[(R_AS + 2 * j) * L + r] = c * (l1 / plant_l1)
        W[(R_AS + 2 * j + 1) * L + r] = sn * (l1 / plant_l1)
        W[(R_G + j) * L + r] = phys_i[P_MPOSE + j]
    phi = phys_i[P_MPOSE + 2]
    c, sn, big = _rotate(W[R_CS * L + r], W[(R_CS + 1) * L + r], phi - W[(R_POSE + 2) * L + r])
    if big:
        c, sn = plant_l3 * math.cos(phi), plant_l3 * math.sin(phi)
    W[R_ACS * L + r] = c * (l3 / plant_l3)
    W[(R_ACS + 1) * L + r] = sn * (l3 / plant_l3)


@njit(inline="always", **JIT)
def _measured_jacobian(pk, phys_i, sc):
    """J = A^-1 diag(Bd) at the measured theta and pose of ``phys_i`` (nominal geometry
    ``pk``) into P_MJ; returns the status (singular: the measured configuration has no J)."""
    th, pose, s = sc.fk_theta, sc.fk_pose, sc.s
    rr, u, A, Bd, b, col = sc.r, sc.u, sc.A, sc.Bd, sc.b, sc.x
    for j in range(3):
        th[j] = phys_i[P_MTH + j]
        pose[j] = phys_i[P_MPOSE + j]
    geometry(pk, th, pose, s, rr, u)
    jacobian_parts(rr, s, u, A, Bd)
    for c in range(3):
        for q in range(3):
            b[q] = Bd[q] if q == c else 0.0
        if solve3(A, b, col) == 0.0:
            return STATUS_SINGULAR
        for q in range(3):
            phys_i[P_MJ + 3 * q + c] = col[q]
    return STATUS_OK


@njit(inline="always", **JIT)
def _measured_pose(pk, phys, chain, idx, n, W, sc, with_j, per_lane):
    """What the controllers see with ``realism`` for the lanes whose measurement succeeded
    (R_AST): the sensors, then the pose the controllers know, FK of the measured theta on
    the nominal geometry by the lanes' Newton (:func:`rrr3_gym._kernels.fk_plant_lanes`, warm
    from the last measured pose), and (``with_j``) J there. A failure is left in R_AST."""
    scfg, sst = chain.scfg, chain.sst
    L = LANES
    for r in range(n):
        ok = W[R_AST * L + r] == STATUS_OK
        if ok:
            i = idx[r]
            _sense_one(scfg[i], sst[i], phys[i], W, r, pk, per_lane, sc)
        W[R_FDONE * L + r] = 0.0 if ok else 1.0
    fk_plant_lanes(pk, W, n, FK_MAX_JUMP, np.bool_(False))  # the nominal geometry
    for r in range(n):
        if W[R_AST * L + r] != STATUS_OK:
            continue
        if W[R_FST * L + r] != STATUS_OK:
            W[R_AST * L + r] = W[R_FST * L + r]
            continue
        i = idx[r]
        for j in range(3):
            phys[i, P_MPOSE + j] = W[(R_APOSE + j) * L + r]
        if with_j:
            W[R_AST * L + r] = _measured_jacobian(pk, phys[i], sc)


# compiled once and called by the frame step and the observation (inlined, it was typed
# and optimized again in each: seconds of compile time for a call per block and step)
@njit(**JIT)
def _measure_block(plant, task, state, chain, idx, n, ws, with_j):
    """Step 2 for the robots in the lanes: theta_ddot of the plant under the previous
    applied torque plus the disturbance at their step, at their committed state, into
    ``phys`` (and J if ``with_j``), then what the controllers see (``P_M*``: the sensors of
    ``scfg`` / ``sst``, or copies with ``ecfg[E_REAL] = 0``). The status of each lane is
    left in W's R_AST row."""
    pk = plant.pk
    ecfg, dist = task.ecfg, task.dist
    phys, istate = state.phys, state.istate
    W, sc = ws.W, ws.sc
    L = LANES
    pflags = int(ecfg[E_PLANT])
    if pflags & PLANT_EXTRAS:
        for r in range(n):
            payload_active(W, r, istate[idx[r], I_STEP] * ecfg[E_DT], ecfg[E_DT])
        pickup_lanes(pk, W, n, pflags)
    for r in range(n):
        i = idx[r]
        kd = istate[i, I_STEP] - istate[i, I_DIST_START]
        for q in range(3):
            W[(R_ATAU + q) * L + r] = phys[i, P_TAU + q] + dist[i, kd, q]
    measure_plant_lanes(pk, W, n, pflags)  # pflags 0: the ideal path
    real = ecfg[E_REAL] != 0.0
    for r in range(n):
        i = idx[r]
        for q in range(3):
            phys[i, P_THDD + q] = W[(R_AOUT + q) * L + r]
        if with_j:
            for q in range(9):
                phys[i, P_J + q] = W[(R_AJ + q) * L + r]
        if not real:  # ideal sensors: the controllers see the true signals
            for q in range(3):
                phys[i, P_MTH + q] = W[(R_TH + q) * L + r]
                phys[i, P_MTHD + q] = W[(R_THD + q) * L + r]
                phys[i, P_MTHDD + q] = phys[i, P_THDD + q]
                phys[i, P_MTAU + q] = phys[i, P_TAU + q]
                phys[i, P_MPOSE + q] = W[(R_POSE + q) * L + r]
            if with_j:
                for q in range(9):
                    phys[i, P_MJ + q] = phys[i, P_J + q]
    if real:
        _measured_pose(pk, phys, chain, idx, n, W, sc, with_j, (pflags & PLANT_PER_LANE) != 0)


@njit(**JIT)
def _observe_block(plant, task, state, chain, ctrl, obs, out, idx, n, ws):
    """Measurement and observation of the robots in the lanes (their state in W and in
    ``phys``); leaves each lane's measurement status in R_AST."""
    _measure_block(plant, task, state, chain, idx, n, ws, np.bool_(True))  # a value (lanes.py)
    ecfg, ref, dist = task.ecfg, task.ref, task.dist
    phys, istate = state.phys, state.istate
    W = ws.W
    for r in range(n):
        i = idx[r]
        observe_one(ecfg, phys[i], ctrl[i], istate[i], ref, dist, i, obs[i], out[i],
                    int(W[R_AST * LANES + r]))  # fmt: skip


@njit(**JIT)
def _load_block(plant, ecfg, phys, idx, n, W):
    """The robots idx[0:n] into the lanes: their plant's parameters (PLANT_PER_LANE) and
    extras (PLANT_EXTRAS) first, then the state."""
    pk, pk_all, X = plant.pk, plant.pk_all, plant.X
    pflags = int(ecfg[E_PLANT])
    if pflags & PLANT_PER_LANE:
        load_params_lanes(pk_all, W, idx, n)
    if pflags & PLANT_EXTRAS:
        load_extras_lanes(X, W, idx, n)
    load_plant_lanes(pk, W, phys[:, P_TH : P_TH + 3], phys[:, P_THD : P_THD + 3],
                     phys[:, P_POSE : P_POSE + 3], idx, n, (pflags & PLANT_PER_LANE) != 0)  # fmt: skip


@njit(**JIT)
def observe_batch(plant, task, state, chain, ctrl, mask, obs, out):
    """:func:`observe_one` for the robots in ``mask`` (N,) bool (after a reset; the records
    of :mod:`rrr3_gym.envs._frame_layout`, ``ctrl`` the law's state rows), into ``obs`` and
    ``out``; the reward entries are zeroed. A robot whose measurement fails gets that
    status."""
    plant, task = PlantRecord(*plant), TaskRecord(*task)
    state, chain = StateRecord(*state), ChainRecord(*chain)
    ecfg = task.ecfg
    phys, istate = state.phys, state.istate
    W = np.zeros(LANES_WS_SIZE)
    ws = WorkRecord(W, np.zeros((LANES, LANE_SIZE)), scratch())
    idx = np.zeros(LANES, dtype=np.int64)
    i, n = next_block(mask, 0, phys.shape[0], idx)
    while n > 0:
        _load_block(plant, ecfg, phys, idx, n, W)
        _observe_block(plant, task, state, chain, ctrl, obs, out, idx, n, ws)
        for r in range(n):
            j = idx[r]
            for q in (O_REWARD, O_R_POS, O_R_ORI, O_R_EFF):
                out[j, q] = 0.0
            for q in range(3):
                out[j, O_BASE_TORQUE + q] = 0.0
            st = int(W[R_AST * LANES + r])
            if st != STATUS_OK:
                istate[j, I_STATUS] = st
        i, n = next_block(mask, i, phys.shape[0], idx)


@njit(inline="always", **JIT)
def inverse_condition(a00, a01, a02, a10, a11, a12, a20, a21, a22):
    """sigma_min / sigma_max of the 3x3 matrix [[a00, a01, a02], ...] in [0, 1]: the square
    root of the extreme eigenvalues of S = A^T A, in closed form (the trigonometric solution
    of its characteristic cubic; S symmetric positive semi-definite)."""
    s00 = a00 * a00 + a10 * a10 + a20 * a20
    s11 = a01 * a01 + a11 * a11 + a21 * a21
    s22 = a02 * a02 + a12 * a12 + a22 * a22
    s01 = a00 * a01 + a10 * a11 + a20 * a21
    s02 = a00 * a02 + a10 * a12 + a20 * a22
    s12 = a01 * a02 + a11 * a12 + a21 * a22
    off = s01 * s01 + s02 * s02 + s12 * s12
    m = (s00 + s11 + s22) / 3.0
    d0, d1, d2 = s00 - m, s11 - m, s22 - m
    p = math.sqrt((d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * off) / 6.0)
    if not (p > 0.0):
        return 1.0 if m > 0.0 else 0.0  # S = m I: every singular value alike
    # det((S - m I) / p) / 2 = cos(3 angle)
    det = (d0 * (d1 * d2 - s12 * s12) - s01 * (s01 * d2 - s12 * s02)
           + s02 * (s01 * s12 - d1 * s02))  # fmt: skip
    h = min(max(det / (2.0 * p * p * p), -1.0), 1.0)
    angle = math.acos(h) / 3.0
    big = m + 2.0 * p * math.cos(angle)
    small = m + 2.0 * p * math.cos(angle + 2.0 * math.pi / 3.0)
    if not (big > 0.0):
        return 0.0
    return math.sqrt(max(small, 0.0) / big)


@njit(inline="always", **JIT)
def _safety_sample(pk, W, r, per_lane, lane, ref, row, kr):
    """The frame's safety quantities so far (``lane``'s LN_PEAK_* / LN_MIN_*) updated with
    lane r's step: its applied torque (LN_APPLIED) and the state it reached (W's committed
    rows, the plant's geometry: ``pk`` or the lane's own R_PK), against the reference row
    ``kr`` of ``ref[row]``. The geometry is the closure's (Eqs. A.4-A.8): B_i = O_i + s_i,
    C_i = P + r_i, u_i = C_i - B_i; A_n has rows [u_i, cross(r_i, u_i) / l3] (the parallel
    Jacobian, its third column scaled to m), the passive elbow angle beta_i is the angle
    from s_i to u_i."""
    L = LANES
    peak = lane[r, LN_PEAK_TORQUE]
    speed = lane[r, LN_PEAK_JOINT_SPEED]
    for j in range(3):
        peak = max(peak, abs(lane[r, LN_APPLIED + j]))
        speed = max(speed, abs(W[(R_THD + j) * L + r]))
    lane[r, LN_PEAK_TORQUE] = peak
    lane[r, LN_PEAK_JOINT_SPEED] = speed
    x, y = W[R_POSE * L + r], W[(R_POSE + 1) * L + r]
    ex = x - ref[row, kr, REF_POSE]
    ey = y - ref[row, kr, REF_POSE + 1]
    lane[r, LN_PEAK_POSITION_ERROR] = max(lane[r, LN_PEAK_POSITION_ERROR],
                                          math.sqrt(ex * ex + ey * ey))  # fmt: skip
    cp, sp = W[R_CS * L + r], W[(R_CS + 1) * L + r]  # l3 (cos, sin) phi
    l3 = W[(R_PK + 8) * L + r] if per_lane else pk[8]
    u0x, u0y, a02, b0 = _leg(pk, W, r, per_lane, 0, x, y, cp, sp, l3)
    u1x, u1y, a12, b1 = _leg(pk, W, r, per_lane, 1, x, y, cp, sp, l3)
    u2x, u2y, a22, b2 = _leg(pk, W, r, per_lane, 2, x, y, cp, sp, l3)
    lane[r, LN_MIN_ELBOW] = min(lane[r, LN_MIN_ELBOW], b0, b1, b2)
    kappa = inverse_condition(u0x, u0y, a02, u1x, u1y, a12, u2x, u2y, a22)
    lane[r, LN_MIN_PARALLEL] = min(lane[r, LN_MIN_PARALLEL], kappa)


@njit(inline="always", **JIT)
def _leg(pk, W, r, per_lane, leg, x, y, cp, sp, l3):
    """Leg ``leg`` of lane r at the pose (x, y, phi), (cp, sp) = l3 (cos, sin) phi: its row
    of A_n (u_x, u_y, cross(r, u) / l3) and its elbow margin min(|beta|, pi - |beta|)."""
    L = LANES
    if per_lane:
        ox, oy = W[(R_PK + 2 * leg) * L + r], W[(R_PK + 2 * leg + 1) * L + r]
        ca, sa = W[(R_PK + 31 + leg) * L + r], W[(R_PK + 34 + leg) * L + r]
    else:
        ox, oy, ca, sa = pk[2 * leg], pk[2 * leg + 1], pk[31 + leg], pk[34 + leg]
    rx, ry = -(cp * ca - sp * sa), -(sp * ca + cp * sa)
    sx, sy = W[(R_S + 2 * leg) * L + r], W[(R_S + 2 * leg + 1) * L + r]
    ux, uy = x + rx - (ox + sx), y + ry - (oy + sy)
    beta = abs(math.atan2(sx * uy - sy * ux, sx * ux + sy * uy))
    return ux, uy, (rx * uy - ry * ux) / l3, min(beta, math.pi - beta)
