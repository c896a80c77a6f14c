"""The environment's hot loop in one compiled call: ``frame_skip`` x (measurement, base
controller, RK4 step) for every robot of a batch, then the observation, errors and reward.

One sample per physics step ``dt``, exactly as :mod:`rrr3_gym.closed_loop` (so a zero
residual reproduces the base controller of the reference loop):

1. the state at ``t_k = k dt`` and the disturbance ``d(t_k)``;
2. the measured joint acceleration under the torque applied in the previous step,
   ``theta_ddot_k = forward_dynamics(tau_{k-1} + d(t_k))`` (the accelerometer reading before
   the new command acts: AFC's one-sample delay);
3. ``tau_k = base(t_k, ...) + residual`` (or the agent's torque without a base controller);
4. RK4 over ``[t_k, t_k + dt]`` with ``tau_k + d(t_k)`` held (zero-order hold).

The measurement of step 2 at the end of a frame is the observation's measured acceleration
and is reused by the first sample of the next frame.

The running robots go through this loop in blocks of ``LANES`` (the SIMD lanes of
:mod:`rrr3_gym._kernels`): measurement and RK4 for a whole block at once, the controller
and the bookkeeping robot by robot in scalar code.

Arrays (rows = robots):

- ``phys`` (N, PHYS_SIZE): theta, theta_dot, pose, last applied control torque, measured
  acceleration, platform Jacobian J (offsets ``P_*``);
- ``ctrl`` (N, STATE_SIZE): controller state (:mod:`rrr3_gym.envs._control_kernels`);
- ``istate`` (N, 4) int64: status (``STATUS_*``), physics step k since reset, start step of
  the reference chunk, start step of the disturbance chunk;
- ``ref`` (R, L, 12): per physics step pose_d, theta_d, theta_dot_d, pose_rate_d; R = 1 for
  one shared periodic table (indexed k mod L), R = N for per-robot chunks starting at
  ``istate[:, 2]``;
- ``dist`` (N, Ld, 3): disturbance torques [Nm] per physics step from ``istate[:, 3]``;
- ``obs`` (N, obs_dim) and ``out`` (N, OUT_SIZE) (offsets ``O_*``) are written.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from rrr3_gym._kernels import (
    LANES,
    LANES_WS_SIZE,
    R_AJ,
    R_AOUT,
    R_AST,
    R_ATAU,
    R_POSE,
    R_ST,
    R_TAU,
    R_TH,
    R_THD,
    STATUS_OK,
    chunk_bounds,
    first_failure,
    load_lanes,
    measure_lanes,
    next_block,
    rk4_lanes,
    store_lanes,
)
from rrr3_gym.envs._control_kernels import (
    KIND_AFC,
    KIND_AFCAIL,
    KIND_NONE,
    S_IN,
    S_INTEGRAL,
    S_LEARNING,
    control_one,
    wrap,
)

# --- observation scales (documented in the env's docstring; tests hold them equal) --------
JOINT_ERROR_SCALE = 0.01  # [rad]
JOINT_RATE_ERROR_SCALE = 0.1  # [rad/s]
POSITION_ERROR_SCALE = 0.01  # [m]
ORIENTATION_ERROR_SCALE = 0.01  # [rad]
POSE_RATE_ERROR_SCALE = 0.1  # [m/s] for xdot, ydot; [rad/s] for phidot
JOINT_RATE_SCALE = 1.0  # [rad/s]
ACCELERATION_SCALE = 10.0  # [rad/s^2]
TORQUE_SCALE = 50.0  # [Nm]
INTEGRAL_SCALE = 0.01  # [rad s]
INERTIA_SCALE = 1.0  # [kg m^2]

# Observation slices: (name, start, size, scale, unit)
OBS_FIELDS = (
    ("joint_error", 0, 3, JOINT_ERROR_SCALE, "rad"),
    ("joint_rate_error", 3, 3, JOINT_RATE_ERROR_SCALE, "rad/s"),
    ("position_error_xy", 6, 2, POSITION_ERROR_SCALE, "m"),
    ("orientation_error", 8, 1, ORIENTATION_ERROR_SCALE, "rad"),
    ("pose_rate_error", 9, 3, POSE_RATE_ERROR_SCALE, "m/s, m/s, rad/s"),
    ("phase", 12, 2, 1.0, "-"),
    ("reference_joint_rate", 14, 3, JOINT_RATE_SCALE, "rad/s"),
    ("measured_acceleration", 17, 3, ACCELERATION_SCALE, "rad/s^2"),
    ("applied_torque", 20, 3, TORQUE_SCALE, "Nm"),
    ("pid_integral", 23, 3, INTEGRAL_SCALE, "rad s"),
    ("IN", 26, 3, INERTIA_SCALE, "kg m^2"),
    ("learning", 29, 1, 1.0, "-"),
)
OBS_SLICES = {
    name: (slice(start, start + size), scale) for name, start, size, scale, _ in OBS_FIELDS
}
"""Observation field name -> (its slice of the observation, its scale): raw value =
obs[..., slice] * scale."""
OBS_BASE_SIZE = 23  # every mode
OBS_PID_SIZE = 26  # + PID integral
OBS_AFC_SIZE = 30  # + IN, learning


def obs_size(kind: int) -> int:
    if kind == KIND_NONE:
        return OBS_BASE_SIZE
    if kind in (KIND_AFC, KIND_AFCAIL):
        return OBS_AFC_SIZE
    return OBS_PID_SIZE


# --- phys layout ---------------------------------------------------------------------------
P_TH, P_THD, P_POSE, P_TAU, P_THDD, P_J = 0, 3, 6, 9, 12, 15
PHYS_SIZE = 24

# --- istate layout -------------------------------------------------------------------------
I_STATUS, I_STEP, I_REF_START, I_DIST_START = 0, 1, 2, 3
ISTATE_SIZE = 4

# --- env configuration vector --------------------------------------------------------------
E_KIND = 0  # controller kind
E_FS = 1  # frame_skip
E_DT = 2  # physics step [s]
E_GAIN = 3  # Nm per action unit (residual_scale or action_scale)
E_W_POS, E_W_ORI, E_W_EFF = 4, 5, 6  # reward weights
E_S_POS, E_S_ORI, E_S_TAU = 7, 8, 9  # reward scales [m], [rad], [Nm]
E_PHASE_PERIOD = 10  # [s]
E_REF_PERIODIC = 11  # 1: ref is one table indexed k mod L
ECFG_SIZE = 12

# --- out layout ----------------------------------------------------------------------------
O_POSITION_ERROR = 0  # [m]
O_ORIENTATION_ERROR = 1  # [rad]
O_JOINT_ERROR = 2  # (3) [rad]
O_TORQUE = 5  # (3) control torque of the last physics step [Nm]
O_BASE_TORQUE = 8  # (3) base controller torque of the last physics step [Nm]
O_DISTURBANCE = 11  # (3) disturbance at the end of the step [Nm]
O_REWARD = 14
O_R_POS, O_R_ORI, O_R_EFF = 15, 16, 17  # reward terms (their sum is the reward)
O_POSE = 18  # (3) platform pose at the end of the step
O_POSE_D = 21  # (3) desired pose at the end of the step
OUT_SIZE = 24

# flags
F_FAILED, F_REF_REFILL, F_DIST_REFILL, F_BAD_ACTION = 0, 1, 2, 3
FLAGS_SIZE = 4
# per-robot bits of ``due``: its reference / disturbance chunk must be refilled before the
# next frame
DUE_REF, DUE_DIST = 1, 2

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")


@njit(**_JIT)
def _ref_index(ecfg, ref_start, ref_len, k):
    """Row of the reference table for physics step k (``ref_start``: istate's I_REF_START)."""
    if ecfg[E_REF_PERIODIC] != 0.0:
        return k % ref_len
    return k - ref_start


@njit(**_JIT)
def observe_one(ecfg, phys_i, ctrl_i, istate_i, ref, dist, i, obs_i, out_i, st):
    """The observation and the error entries of ``out`` at the current state, after the
    measurement (step 2) of status ``st`` wrote its theta_ddot and J into ``phys_i`` (on
    failure the measured acceleration is reported as 0)."""
    kind = int(ecfg[E_KIND])
    k = istate_i[I_STEP]
    row = 0 if ref.shape[0] == 1 else i
    r = ref[row, _ref_index(ecfg, istate_i[I_REF_START], ref.shape[1], k)]
    d = dist[i, k - istate_i[I_DIST_START]]
    pose_rate_known = st == STATUS_OK
    if not pose_rate_known:
        for j in range(3):
            phys_i[P_THDD + j] = 0.0  # no measurement at a singular state: reported as 0
    for j in range(3):
        out_i[O_DISTURBANCE + j] = d[j]
        out_i[O_TORQUE + j] = phys_i[P_TAU + j]
    # platform twist J theta_dot against the reference's
    for a in range(3):
        v = 0.0
        if pose_rate_known:
            for b in range(3):
                v += phys_i[P_J + 3 * a + b] * phys_i[P_THD + b]
        else:
            v = r[9 + a]  # J unknown (singular state): the reference's rate, error 0
        obs_i[9 + a] = (v - r[9 + a]) / POSE_RATE_ERROR_SCALE
    x, y, phi = phys_i[P_POSE], phys_i[P_POSE + 1], phys_i[P_POSE + 2]
    ex = x - r[0]
    ey = y - r[1]
    eo = wrap(phi - r[2])
    out_i[O_POSITION_ERROR] = math.sqrt(ex * ex + ey * ey)
    out_i[O_ORIENTATION_ERROR] = eo
    for j in range(3):
        out_i[O_POSE + j] = phys_i[P_POSE + j]
        out_i[O_POSE_D + j] = r[j]
    for j in range(3):
        je = wrap(r[3 + j] - phys_i[P_TH + j])
        out_i[O_JOINT_ERROR + j] = je
        obs_i[0 + j] = je / JOINT_ERROR_SCALE
        obs_i[3 + j] = (r[6 + j] - phys_i[P_THD + j]) / JOINT_RATE_ERROR_SCALE
        obs_i[14 + j] = r[6 + j] / JOINT_RATE_SCALE
        obs_i[17 + j] = phys_i[P_THDD + j] / ACCELERATION_SCALE
        obs_i[20 + j] = phys_i[P_TAU + j] / TORQUE_SCALE
    obs_i[6] = ex / POSITION_ERROR_SCALE
    obs_i[7] = ey / POSITION_ERROR_SCALE
    obs_i[8] = eo / ORIENTATION_ERROR_SCALE
    period = ecfg[E_PHASE_PERIOD]
    angle = 2.0 * math.pi * ((k * ecfg[E_DT]) % period) / period
    obs_i[12] = math.cos(angle)
    obs_i[13] = math.sin(angle)
    if kind != KIND_NONE:
        for j in range(3):
            obs_i[23 + j] = ctrl_i[S_INTEGRAL + j] / INTEGRAL_SCALE
    if kind == KIND_AFC or kind == KIND_AFCAIL:
        for j in range(3):
            obs_i[26 + j] = ctrl_i[S_IN + j] / INERTIA_SCALE
        obs_i[29] = ctrl_i[S_LEARNING]


@njit(**_JIT)
def _measure_block(pk, phys, istate, dist, idx, n, W, with_j):
    """Step 2 for the robots in the lanes: theta_ddot under the previous control torque
    plus the disturbance at their step, at their committed state, into ``phys`` (and J if
    ``with_j``). The status of each lane is left in W's R_AST row."""
    L = LANES
    for r in range(n):
        i = idx[r]
        kd = istate[i, I_STEP] - istate[i, I_DIST_START]
        for q in range(3):
            W[(R_ATAU + q) * L + r] = phys[i, P_TAU + q] + dist[i, kd, q]
    measure_lanes(pk, W, n)
    for r in range(n):
        i = idx[r]
        for q in range(3):
            phys[i, P_THDD + q] = W[(R_AOUT + q) * L + r]
        if with_j:
            for q in range(9):
                phys[i, P_J + q] = W[(R_AJ + q) * L + r]


@njit(**_JIT)
def _observe_block(pk, ecfg, phys, ctrl, istate, ref, dist, idx, n, obs, out, W):
    """Measurement and observation of the robots in the lanes (their state in W and in
    ``phys``); leaves each lane's measurement status in R_AST."""
    _measure_block(pk, phys, istate, dist, idx, n, W, True)
    for r in range(n):
        i = idx[r]
        observe_one(ecfg, phys[i], ctrl[i], istate[i], ref, dist, i, obs[i], out[i],
                    int(W[R_AST * LANES + r]))  # fmt: skip


@njit(**_JIT)
def _frame_block(pk, ecfg, ccfg, phys, ctrl, istate, ref, dist, action, obs, out, idx, n,
                 W, lane):  # fmt: skip
    """One agent step (the loop of the module docstring) of the robots idx[0:n], all in one
    block of lanes; returns how many failed. ``lane`` (LANES, 10): per lane the clipped
    action (0:3), base torque (3:6), command (6:9) and effort (9). Scalars and indices in
    the loop, no array views (numba reference-counts every view)."""
    L = LANES
    kind = int(ecfg[E_KIND])
    fs = int(ecfg[E_FS])
    dt = ecfg[E_DT]
    gain = ecfg[E_GAIN]
    s_tau = ecfg[E_S_TAU]
    ref_len = ref.shape[1]
    load_lanes(pk, W, phys[:, P_TH : P_TH + 3], phys[:, P_THD : P_THD + 3],
               phys[:, P_POSE : P_POSE + 3], idx, n)  # fmt: skip
    for r in range(n):
        for j in range(3):
            lane[r, j] = min(max(action[idx[r], j], -1.0), 1.0)
        lane[r, 9] = 0.0
    for s in range(fs):
        if s > 0:
            # step 2; at s = 0 the end-of-frame measurement of the previous frame is reused.
            # Then stage 1 of RK4 (same state) reuses its M, h and J (warm).
            _measure_block(pk, phys, istate, dist, idx, n, W, False)
            first_failure(W, n, R_AST)
        for r in range(n):
            if W[R_ST * L + r] != STATUS_OK:
                continue
            i = idx[r]
            k = istate[i, I_STEP]
            kd = k - istate[i, I_DIST_START]
            b0 = b1 = b2 = 0.0
            if kind != KIND_NONE:
                row = 0 if ref.shape[0] == 1 else i
                kr = _ref_index(ecfg, istate[i, I_REF_START], ref_len, k)
                ex = W[R_POSE * L + r] - ref[row, kr, 0]
                ey = W[(R_POSE + 1) * L + r] - ref[row, kr, 1]
                b0, b1, b2, st = control_one(
                    kind, ccfg, ctrl, i, k * dt,
                    W[R_TH * L + r], W[(R_TH + 1) * L + r], W[(R_TH + 2) * L + r],
                    W[R_THD * L + r], W[(R_THD + 1) * L + r], W[(R_THD + 2) * L + r],
                    phys[i, P_THDD], phys[i, P_THDD + 1], phys[i, P_THDD + 2],
                    phys[i, P_TAU], phys[i, P_TAU + 1], phys[i, P_TAU + 2],
                    ref[row, kr, 3], ref[row, kr, 4], ref[row, kr, 5],
                    ref[row, kr, 6], ref[row, kr, 7], ref[row, kr, 8],
                    math.sqrt(ex * ex + ey * ey),
                )  # fmt: skip
                if st != STATUS_OK:
                    W[R_ST * L + r] = st
                    continue
            lane[r, 3], lane[r, 4], lane[r, 5] = b0, b1, b2
            for j in range(3):
                c = lane[r, 3 + j] + gain * lane[r, j]
                lane[r, 6 + j] = c
                W[(R_TAU + j) * L + r] = c + dist[i, kd, j]
        rk4_lanes(pk, W, n, dt, s > 0)
        for r in range(n):
            if W[R_ST * L + r] != STATUS_OK:
                continue
            i = idx[r]
            c0, c1, c2 = lane[r, 6], lane[r, 7], lane[r, 8]
            lane[r, 9] += ((c0 / s_tau) ** 2 + (c1 / s_tau) ** 2 + (c2 / s_tau) ** 2) / 3.0
            for j in range(3):
                phys[i, P_TAU + j] = lane[r, 6 + j]
                out[i, O_BASE_TORQUE + j] = lane[r, 3 + j]
            istate[i, I_STEP] += 1
    store_lanes(W, phys[:, P_TH : P_TH + 3], phys[:, P_THD : P_THD + 3],
                phys[:, P_POSE : P_POSE + 3], idx, n)  # fmt: skip
    _observe_block(pk, ecfg, phys, ctrl, istate, ref, dist, idx, n, obs, out, W)
    first_failure(W, n, R_AST)  # a failed end-of-frame measurement fails the step too
    failed = 0
    for r in range(n):
        i = idx[r]
        status = int(W[R_ST * L + r])
        if status != STATUS_OK:
            istate[i, I_STATUS] = status
            for q in (O_REWARD, O_R_POS, O_R_ORI, O_R_EFF):
                out[i, q] = 0.0  # a failed step earns nothing (see the env's Rewards section)
            failed += 1
            continue
        effort = lane[r, 9] / fs
        r_pos = ecfg[E_W_POS] * math.exp(-out[i, O_POSITION_ERROR] / ecfg[E_S_POS])
        r_ori = ecfg[E_W_ORI] * math.exp(-abs(out[i, O_ORIENTATION_ERROR]) / ecfg[E_S_ORI])
        r_eff = -ecfg[E_W_EFF] * effort
        out[i, O_R_POS] = r_pos
        out[i, O_R_ORI] = r_ori
        out[i, O_R_EFF] = r_eff
        out[i, O_REWARD] = r_pos + r_ori + r_eff
    return failed


@njit(**_JIT)
def _check_actions(action, istate, flags):
    for i in range(action.shape[0]):
        if istate[i, I_STATUS] != STATUS_OK:
            continue
        for j in range(3):
            if not math.isfinite(action[i, j]):
                flags[F_BAD_ACTION] = 1
                return False
    return True


@njit(**_JIT)
def _refill_flags(ecfg, istate, ref, dist, flags, due):
    """``due`` bits of every running robot whose next frame (steps k .. k + fs) would read
    past its reference or disturbance chunk, and flags[F_*_REFILL] if any robot's is set."""
    fs = int(ecfg[E_FS])
    for i in range(istate.shape[0]):
        due[i] = 0
        if istate[i, I_STATUS] != STATUS_OK:
            continue
        k = istate[i, I_STEP]
        if ecfg[E_REF_PERIODIC] == 0.0 and k + fs - istate[i, I_REF_START] >= ref.shape[1]:
            due[i] |= DUE_REF
            flags[F_REF_REFILL] = 1
        if k + fs - istate[i, I_DIST_START] >= dist.shape[1]:
            due[i] |= DUE_DIST
            flags[F_DIST_REFILL] = 1


@njit(**_JIT)
def _frame_range(pk, ecfg, ccfg, phys, ctrl, istate, ref, dist, action, obs, out, lo, hi):
    """:func:`_frame_block` for the running robots among lo..hi-1, LANES at a time; returns
    the number of robots that failed."""
    W = np.zeros(LANES_WS_SIZE)
    lane = np.zeros((LANES, 10))
    idx = np.zeros(LANES, dtype=np.int64)
    live = istate[:, I_STATUS] == STATUS_OK
    failed = 0
    i, n = next_block(live, lo, hi, idx)
    while n > 0:
        failed += _frame_block(pk, ecfg, ccfg, phys, ctrl, istate, ref, dist, action, obs,
                               out, idx, n, W, lane)  # fmt: skip
        i, n = next_block(live, i, hi, idx)
    return failed


@njit(**_JIT)
def frame_batch(pk, ecfg, ccfg, phys, ctrl, istate, ref, dist, action, obs, out, flags, due):
    """One agent step for every robot whose status is OK (others are skipped). Non-finite
    actions set flags[F_BAD_ACTION] and return before anything is changed."""
    for q in range(FLAGS_SIZE):
        flags[q] = 0
    if not _check_actions(action, istate, flags):
        return
    n = phys.shape[0]
    flags[F_FAILED] = _frame_range(pk, ecfg, ccfg, phys, ctrl, istate, ref, dist, action, obs,
                                   out, 0, n)  # fmt: skip
    _refill_flags(ecfg, istate, ref, dist, flags, due)


@njit(cache=True, nogil=True, fastmath=False, error_model="numpy", parallel=True)
def frame_batch_parallel(pk, ecfg, ccfg, phys, ctrl, istate, ref, dist, action, obs, out,
                         flags, due, n_chunks):  # fmt: skip
    """:func:`frame_batch` with the robots split in ``n_chunks`` contiguous chunks of whole
    lane blocks over the numba threads (bitwise the same result per robot: robots are
    independent)."""
    for q in range(FLAGS_SIZE):
        flags[q] = 0
    if not _check_actions(action, istate, flags):
        return
    n = phys.shape[0]
    n_chunks = max(1, min((n + LANES - 1) // LANES, n_chunks))
    failed = np.zeros(n_chunks, dtype=np.int64)
    for c in prange(n_chunks):
        lo, hi = chunk_bounds(n, n_chunks, c)
        failed[c] = _frame_range(pk, ecfg, ccfg, phys, ctrl, istate, ref, dist, action, obs,
                                 out, lo, hi)  # fmt: skip
    flags[F_FAILED] = failed.sum()
    _refill_flags(ecfg, istate, ref, dist, flags, due)


@njit(**_JIT)
def observe_batch(pk, ecfg, phys, ctrl, istate, ref, dist, mask, obs, out):
    """:func:`observe_one` for the robots in ``mask`` (after a reset); the reward entries are
    zeroed. A robot whose measurement fails gets that status."""
    W = np.zeros(LANES_WS_SIZE)
    idx = np.zeros(LANES, dtype=np.int64)
    i, n = next_block(mask, 0, phys.shape[0], idx)
    while n > 0:
        load_lanes(pk, W, phys[:, P_TH : P_TH + 3], phys[:, P_THD : P_THD + 3],
                   phys[:, P_POSE : P_POSE + 3], idx, n)  # fmt: skip
        _observe_block(pk, ecfg, phys, ctrl, istate, ref, dist, idx, n, obs, out, W)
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
