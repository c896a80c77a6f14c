"""The environment's hot loop in one compiled call: ``frame_skip`` x (measurement, base
controller, RK4 step) for every robot of a batch, then the observation, errors and reward.

One sample per physics step ``dt``, exactly as :mod:`rrr3_gym.closed_loop` (so a zero
residual reproduces the base controller of the reference loop):

1. the state at ``t_k = k dt`` and the disturbance ``d(t_k)``;
2. the measured joint acceleration under the torque applied in the previous step,
   ``theta_ddot_k = forward_dynamics(tau_{k-1} + d(t_k))`` (the accelerometer reading before
   the new command acts: AFC's one-sample delay); then what the controller sees (``P_M*``):
   with ``realism`` the sensors (:func:`rrr3_gym._sensing.sense`: quantization, noise,
   bias, low-pass, latency) and the pose by FK of the measured theta on the nominal
   geometry; ideal: copies of the true signals;
3. ``u_k = base(t_k, measured ...) + residual`` (or the agent's torque without a base
   controller); with ``realism`` the actuators (:func:`rrr3_gym._sensing.actuate`: command
   latency, torque limit, motor lag) turn it into the applied ``tau_k`` (ideal: = u_k);
4. RK4 over ``[t_k, t_k + dt]`` with ``tau_k + d(t_k)`` held (zero-order hold), on the
   robot's plant (``ecfg[E_PLANT]``: its own parameters, friction, payload;
   :mod:`rrr3_gym._kernels`' ``*_plant_*`` kernels; 0: the shared nominal robot).

The observation is built from the measured signals, reward, ``out``'s errors and the
termination from the true state (``out`` also has the measured joint error). With every
part of ``realism`` ideal (``E_REAL = E_PLANT = 0``) the arithmetic is the ideal loop's,
bitwise.

The measurement of step 2 at the end of a frame is the observation's measured acceleration
and is reused by the first sample of the next frame.

The running robots go through this loop in blocks of ``LANES`` (the SIMD lanes of
:mod:`rrr3_gym._kernels`): measurement and RK4 for a whole block at once, the controller
and the bookkeeping robot by robot in scalar code.

The arrays come in the records declared in :mod:`rrr3_gym.envs._frame_layout` (``plant``,
``law``, ``task``, ``state``, ``chain``, ``io``; the thread's work arrays ``ws``), plain
tuples from Python that the entry points name (:func:`~rrr3_gym.envs._frame_layout.named_records`),
read by field (``io.obs``, ``state.istate``); their layouts (``P_*``, ``O_*``, ``REC_*``, ...)
this module re-exports. The measurement and the observation are in
:mod:`rrr3_gym.envs._frame_measure`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from controllers._dispatch import call_law
from rrr3_gym._jit import JIT, wrap
from rrr3_gym._kernels import (
    LANES,
    LANES_WS_SIZE,
    PLANT_EXTRAS,
    PLANT_PER_LANE,
    R_AST,
    R_POSE,
    R_ST,
    R_TAU,
    R_TH,
    R_THD,
    STATUS_OK,
    chunk_bounds,
    first_failure,
    next_block,
    payload_active,
    pickup_lanes,
    rk4_plant_lanes,
    store_lanes,
)
from rrr3_gym._sensing import actuate
from rrr3_gym.envs._frame_layout import *  # noqa: F403  (the layouts, re-exported: FK.P_TH, ...)
from rrr3_gym.envs._frame_layout import (
    DUE_DIST,
    DUE_REF,
    E_DT,
    E_FS,
    E_GAIN,
    E_PLANT,
    E_REAL,
    E_REF_PERIODIC,
    E_S_TAU,
    E_SAFETY,
    F_BAD_ACTION,
    F_DIST_REFILL,
    F_FAILED,
    F_REF_REFILL,
    FLAGS_SIZE,
    I_DIST_START,
    I_REF_START,
    I_STATUS,
    I_STEP,
    LANE_SIZE,
    LN_ACTION,
    LN_APPLIED,
    LN_BASE,
    LN_COMMAND,
    LN_EFFORT,
    LN_MIN_ELBOW,
    LN_MIN_PARALLEL,
    LN_PEAK_JOINT_SPEED,
    LN_PEAK_POSITION_ERROR,
    LN_PEAK_TORQUE,
    O_BASE_TORQUE,
    O_ORIENTATION_ERROR,
    O_POSITION_ERROR,
    O_QUANTITIES,
    O_R_EFF,
    O_R_ORI,
    O_R_POS,
    O_REWARD,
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
    Q_EFFORT,
    Q_MIN_ELBOW,
    Q_MIN_PARALLEL,
    Q_NEUTRAL_ELBOW,
    Q_NEUTRAL_PARALLEL,
    Q_ORIENTATION_ERROR,
    Q_PEAK_JOINT_SPEED,
    Q_PEAK_POSITION_ERROR,
    Q_PEAK_TORQUE,
    Q_POSITION_ERROR,
    REC_BASE_TORQUE,
    REC_DISTURBANCE,
    REC_NEXT_JOINT_ERROR,
    REC_NEXT_OK,
    REC_NEXT_ORIENTATION_ERROR,
    REC_NEXT_POSE,
    REC_NEXT_POSE_D,
    REC_NEXT_POSITION_ERROR,
    REC_NEXT_THETA,
    REC_NEXT_THETA_DOT,
    REC_POSE,
    REC_POSITION_ERROR,
    REC_PRE_OK,
    REC_STEP,
    REC_THETA,
    REC_THETA_DDOT,
    REC_THETA_DOT,
    REC_TORQUE,
    REF_POSE,
    REF_THETA,
    REF_THETA_DDOT,
    REF_THETA_DOT,
    IORecord,
    StateRecord,
    TaskRecord,
    WorkRecord,
    named_records,
)
from rrr3_gym.envs._frame_measure import (  # noqa: F401  (re-exported)
    _load_block,
    _measure_block,
    _observe_block,
    _ref_index,
    _safety_sample,
    observe_batch,
    observe_one,
    scratch,
)
from rrr3_gym.envs.terms import frame_reward


@njit(**JIT)
def _frame_block(plant, law, task, state, chain, io, idx, n, ws):
    """One agent step (the loop of the module docstring) of the robots idx[0:n], all in one
    block of lanes; returns how many failed. Scalars and indices in the loop, no array
    views (numba reference-counts every view). The records are named
    (:mod:`rrr3_gym.envs._frame_layout`)."""
    pk = plant.pk
    law_id, ccfg, ctrl = law.law, law.ccfg, law.ctrl
    ecfg, ref, dist = task.ecfg, task.ref, task.dist
    phys, istate = state.phys, state.istate
    scfg, sst = chain.scfg, chain.sst
    action, out, rec = io.action, io.out, io.rec
    W, lane, sc = ws.W, ws.lane, ws.sc
    L = LANES
    fs = int(ecfg[E_FS])
    dt = ecfg[E_DT]
    gain = ecfg[E_GAIN]
    s_tau = ecfg[E_S_TAU]
    pflags = int(ecfg[E_PLANT])
    real = ecfg[E_REAL] != 0.0
    safety = ecfg[E_SAFETY] != 0.0
    per_lane = (pflags & PLANT_PER_LANE) != 0
    cmd, applied = sc.command, sc.applied
    ref_len = ref.shape[1]
    record = rec.shape[0] > 0
    _load_block(plant, ecfg, phys, idx, n, W)
    for r in range(n):
        for j in range(3):
            lane[r, LN_ACTION + j] = min(max(action[idx[r], j], -1.0), 1.0)
        lane[r, LN_EFFORT] = 0.0
        lane[r, LN_PEAK_TORQUE] = 0.0
        lane[r, LN_PEAK_JOINT_SPEED] = 0.0
        lane[r, LN_MIN_PARALLEL] = Q_NEUTRAL_PARALLEL
        lane[r, LN_MIN_ELBOW] = Q_NEUTRAL_ELBOW
        lane[r, LN_PEAK_POSITION_ERROR] = 0.0
        if pflags & PLANT_EXTRAS:  # the loaded payload is on: switch it by the step's time
            payload_active(W, r, istate[idx[r], I_STEP] * dt, dt)
    if pflags & PLANT_EXTRAS:
        pickup_lanes(pk, W, n, pflags)
    for s in range(fs):
        if s > 0:
            # step 2; at s = 0 the end-of-frame measurement of the previous frame is reused.
            # Then stage 1 of RK4 (same state) reuses its M, h and J (warm). A value, not a
            # constant: one compiled _measure_block (see rrr3_gym._kernels.lanes).
            _measure_block(plant, task, state, chain, idx, n, ws, np.bool_(False))
            first_failure(W, n, R_AST)
            if record:
                _unrecord_failed(rec, s - 1, W, idx, n)
        for r in range(n):
            if W[R_ST * L + r] != STATUS_OK:
                continue
            i = idx[r]
            k = istate[i, I_STEP]
            kd = k - istate[i, I_DIST_START]
            row = 0 if ref.shape[0] == 1 else i
            kr = _ref_index(ecfg, istate[i, I_REF_START], ref_len, k)
            # the law sees the measured signals (P_M*), the position error of the measured pose
            ex = phys[i, P_MPOSE] - ref[row, kr, REF_POSE]
            ey = phys[i, P_MPOSE + 1] - ref[row, kr, REF_POSE + 1]
            b0, b1, b2, st = call_law(
                law_id, ccfg, ctrl, i, k * dt,
                ((phys[i, P_MTH], phys[i, P_MTH + 1], phys[i, P_MTH + 2]),
                 (phys[i, P_MTHD], phys[i, P_MTHD + 1], phys[i, P_MTHD + 2]),
                 (phys[i, P_MTHDD], phys[i, P_MTHDD + 1], phys[i, P_MTHDD + 2]),
                 (phys[i, P_MTAU], phys[i, P_MTAU + 1], phys[i, P_MTAU + 2]),
                 (phys[i, P_MPOSE], phys[i, P_MPOSE + 1], phys[i, P_MPOSE + 2])),
                ((ref[row, kr, REF_THETA], ref[row, kr, REF_THETA + 1],
                  ref[row, kr, REF_THETA + 2]),
                 (ref[row, kr, REF_THETA_DOT], ref[row, kr, REF_THETA_DOT + 1],
                  ref[row, kr, REF_THETA_DOT + 2]),
                 (ref[row, kr, REF_THETA_DDOT], ref[row, kr, REF_THETA_DDOT + 1],
                  ref[row, kr, REF_THETA_DDOT + 2])),
                math.sqrt(ex * ex + ey * ey),
            )  # fmt: skip
            if st != STATUS_OK:
                W[R_ST * L + r] = st
                continue
            lane[r, LN_BASE], lane[r, LN_BASE + 1], lane[r, LN_BASE + 2] = b0, b1, b2
            for j in range(3):
                lane[r, LN_COMMAND + j] = lane[r, LN_BASE + j] + gain * lane[r, LN_ACTION + j]
            if real:  # command latency, torque limit, motor lag
                for j in range(3):
                    cmd[j] = lane[r, LN_COMMAND + j]
                actuate(scfg[i], sst[i], cmd, applied)
                for j in range(3):
                    lane[r, LN_APPLIED + j] = applied[j]
            else:
                for j in range(3):
                    lane[r, LN_APPLIED + j] = lane[r, LN_COMMAND + j]
            for j in range(3):
                W[(R_TAU + j) * L + r] = lane[r, LN_APPLIED + j] + dist[i, kd, j]
            if record:
                _record_sample(
                    rec, s, i, k, W, r, phys, dist, kd, lane, math.sqrt(ex * ex + ey * ey)
                )
        rk4_plant_lanes(pk, W, n, dt, s > 0, pflags)  # pflags 0: the ideal path
        for r in range(n):
            if W[R_ST * L + r] != STATUS_OK:
                continue
            i = idx[r]
            c0 = lane[r, LN_APPLIED]
            c1 = lane[r, LN_APPLIED + 1]
            c2 = lane[r, LN_APPLIED + 2]
            lane[r, LN_EFFORT] += ((c0 / s_tau) ** 2 + (c1 / s_tau) ** 2 + (c2 / s_tau) ** 2) / 3.0
            for j in range(3):
                phys[i, P_TAU + j] = lane[r, LN_APPLIED + j]
                out[i, O_BASE_TORQUE + j] = lane[r, LN_BASE + j]
            istate[i, I_STEP] += 1
            if record or safety:
                row = 0 if ref.shape[0] == 1 else i
                kr = _ref_index(ecfg, istate[i, I_REF_START], ref_len, istate[i, I_STEP])
                if record:
                    _record_next(rec, s, i, W, r, ref, row, kr)
                if safety:
                    _safety_sample(pk, W, r, per_lane, lane, ref, row, kr)
    store_lanes(W, phys[:, P_TH : P_TH + 3], phys[:, P_THD : P_THD + 3],
                phys[:, P_POSE : P_POSE + 3], idx, n)  # fmt: skip
    _observe_block(plant, task, state, chain, ctrl, io.obs, out, idx, n, ws)
    first_failure(W, n, R_AST)  # a failed end-of-frame measurement fails the step too
    if record:
        _unrecord_failed(rec, fs - 1, W, idx, n)
    failed = 0
    for r in range(n):
        i = idx[r]
        status = int(W[R_ST * L + r])
        q = O_QUANTITIES
        out[i, q + Q_EFFORT] = lane[r, LN_EFFORT] / fs
        out[i, q + Q_POSITION_ERROR] = out[i, O_POSITION_ERROR]
        out[i, q + Q_ORIENTATION_ERROR] = out[i, O_ORIENTATION_ERROR]
        if safety:  # a failed robot's: over its steps before the failure
            out[i, q + Q_PEAK_TORQUE] = lane[r, LN_PEAK_TORQUE]
            out[i, q + Q_PEAK_JOINT_SPEED] = lane[r, LN_PEAK_JOINT_SPEED]
            out[i, q + Q_MIN_PARALLEL] = lane[r, LN_MIN_PARALLEL]
            out[i, q + Q_MIN_ELBOW] = lane[r, LN_MIN_ELBOW]
            out[i, q + Q_PEAK_POSITION_ERROR] = lane[r, LN_PEAK_POSITION_ERROR]
        if status != STATUS_OK:
            istate[i, I_STATUS] = status
            for o in (O_REWARD, O_R_POS, O_R_ORI, O_R_EFF):
                out[i, o] = 0.0  # a failed step earns nothing (see the env's Rewards section)
            failed += 1
            continue
        frame_reward(ecfg, out, i)
    return failed


@njit(**JIT)
def _record_sample(rec, s, i, k, W, r, phys, dist, kd, lane, position_error):
    """The sample of robot i at t_k (lane r) into ``rec[s, i]`` (REC_* before REC_NEXT_*)."""
    L = LANES
    rec[s, i, REC_STEP] = k
    for j in range(3):
        rec[s, i, REC_THETA + j] = W[(R_TH + j) * L + r]
        rec[s, i, REC_THETA_DOT + j] = W[(R_THD + j) * L + r]
        rec[s, i, REC_POSE + j] = W[(R_POSE + j) * L + r]
        rec[s, i, REC_THETA_DDOT + j] = phys[i, P_THDD + j]
        rec[s, i, REC_DISTURBANCE + j] = dist[i, kd, j]
        rec[s, i, REC_TORQUE + j] = lane[r, LN_APPLIED + j]
        rec[s, i, REC_BASE_TORQUE + j] = lane[r, LN_BASE + j]
    rec[s, i, REC_POSITION_ERROR] = position_error
    rec[s, i, REC_PRE_OK] = 1.0


@njit(**JIT)
def _record_next(rec, s, i, W, r, ref, row, kr):
    """The state of robot i after its step (lane r) and its errors against the reference
    row ``kr`` (the same arithmetic as :func:`observe_one`)."""
    L = LANES
    for j in range(3):
        rec[s, i, REC_NEXT_POSE + j] = W[(R_POSE + j) * L + r]
        rec[s, i, REC_NEXT_POSE_D + j] = ref[row, kr, REF_POSE + j]
    ex = W[R_POSE * L + r] - ref[row, kr, REF_POSE]
    ey = W[(R_POSE + 1) * L + r] - ref[row, kr, REF_POSE + 1]
    rec[s, i, REC_NEXT_POSITION_ERROR] = math.sqrt(ex * ex + ey * ey)
    rec[s, i, REC_NEXT_ORIENTATION_ERROR] = wrap(
        W[(R_POSE + 2) * L + r] - ref[row, kr, REF_POSE + 2]
    )
    for j in range(3):
        rec[s, i, REC_NEXT_JOINT_ERROR + j] = wrap(
            ref[row, kr, REF_THETA + j] - W[(R_TH + j) * L + r]
        )
    for j in range(3):
        rec[s, i, REC_NEXT_THETA + j] = W[(R_TH + j) * L + r]
        rec[s, i, REC_NEXT_THETA_DOT + j] = W[(R_THD + j) * L + r]
    rec[s, i, REC_NEXT_OK] = 1.0


@njit(**JIT)
def _unrecord_failed(rec, s, W, idx, n):
    """A failed measurement at t_{k+1} fails the step of row ``s`` (REC_NEXT_OK = 0)."""
    for r in range(n):
        if W[R_ST * LANES + r] != STATUS_OK:
            rec[s, idx[r], REC_NEXT_OK] = 0.0


@njit(**JIT)
def _check_actions(action, active, istate, flags):
    for i in range(action.shape[0]):
        if not active[i] or istate[i, I_STATUS] != STATUS_OK:
            continue
        for j in range(3):
            if not math.isfinite(action[i, j]):
                flags[F_BAD_ACTION] = 1
                return False
    return True


@njit(**JIT)
def _refill_flags(ecfg, active, istate, ref, dist, flags, due):
    """``due`` bits of every running robot of this step (``active``) whose next frame (steps
    k .. k + fs) would read past its reference or disturbance chunk, and flags[F_*_REFILL]
    if any robot's is set."""
    fs = int(ecfg[E_FS])
    for i in range(istate.shape[0]):
        due[i] = 0
        if not active[i] or istate[i, I_STATUS] != STATUS_OK:
            continue
        k = istate[i, I_STEP]
        if ecfg[E_REF_PERIODIC] == 0.0 and k + fs - istate[i, I_REF_START] >= ref.shape[1]:
            due[i] |= DUE_REF
            flags[F_REF_REFILL] = 1
        if k + fs - istate[i, I_DIST_START] >= dist.shape[1]:
            due[i] |= DUE_DIST
            flags[F_DIST_REFILL] = 1


# inlined into both entry points: every compiled function that calls the frame step
# re-optimizes its whole machine code (numba links the callee's IR), so one level fewer
@njit(inline="always", **JIT)
def _frame_range(plant, law, task, state, chain, io, lo, hi):
    """:func:`_frame_block` for the running robots among lo..hi-1 that are ``active``,
    LANES at a time; returns the number of robots that failed. Named here, not by the
    callers: numba's parfor lowering cannot pass a named tuple into a prange body."""
    plant, law, task, state, chain, io = named_records(plant, law, task, state, chain, io)
    istate, active = state.istate, io.active
    ws = WorkRecord(np.zeros(LANES_WS_SIZE), np.zeros((LANES, LANE_SIZE)), scratch())
    idx = np.zeros(LANES, dtype=np.int64)
    live = active & (istate[:, I_STATUS] == STATUS_OK)
    failed = 0
    i, n = next_block(live, lo, hi, idx)
    while n > 0:
        failed += _frame_block(plant, law, task, state, chain, io, idx, n, ws)
        i, n = next_block(live, i, hi, idx)
    return failed


@njit(inline="always", **JIT)
def _begin(state, io):
    """The start of both entry points (plain-tuple records): flags zeroed and the actions
    checked; returns the number of robots, or -1 for a non-finite action."""
    istate = StateRecord(*state).istate
    io = IORecord(*io)
    for q in range(FLAGS_SIZE):
        io.flags[q] = 0
    if not _check_actions(io.action, io.active, istate, io.flags):
        return -1
    return istate.shape[0]


@njit(inline="always", **JIT)
def _end(task, state, io, failed):
    """The end of both entry points: the failures counted and the refills flagged."""
    task, istate, io = TaskRecord(*task), StateRecord(*state).istate, IORecord(*io)
    io.flags[F_FAILED] = failed
    _refill_flags(task.ecfg, io.active, istate, task.ref, task.dist, io.flags, io.due)


@njit(**JIT)
def frame_batch(plant, law, task, state, chain, io):
    """One agent step for every robot whose status is OK and ``active`` (``io``'s (N,)
    bool) is True (the others are left as they are, e.g. robots the vector env resets
    after). Non-finite actions set flags[F_BAD_ACTION] and return before anything is
    changed. The records are those of :mod:`rrr3_gym.envs._frame_layout`; the plant's
    ``pk_all`` / ``X`` and the signal ``chain`` are used as ``ecfg[E_PLANT]`` /
    ``ecfg[E_REAL]`` say."""
    n = _begin(state, io)
    if n < 0:
        return
    _end(task, state, io, _frame_range(plant, law, task, state, chain, io, 0, n))


@njit(parallel=True, **JIT)
def frame_batch_parallel(plant, law, task, state, chain, io, n_chunks):
    """:func:`frame_batch` with the robots split in ``n_chunks`` contiguous chunks of whole
    lane blocks over the numba threads (bitwise the same result per robot: robots are
    independent)."""
    n = _begin(state, io)
    if n < 0:
        return
    n_chunks = max(1, min((n + LANES - 1) // LANES, n_chunks))
    failed = np.zeros(n_chunks, dtype=np.int64)
    for c in prange(n_chunks):
        lo, hi = chunk_bounds(n, n_chunks, c)
        failed[c] = _frame_range(plant, law, task, state, chain, io, lo, hi)
    _end(task, state, io, failed.sum())
