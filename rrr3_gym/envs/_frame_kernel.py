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

Arrays (rows = robots):

- ``phys`` (N, PHYS_SIZE): theta, theta_dot, pose, last applied control torque, measured
  acceleration, platform Jacobian J (offsets ``P_*``);
- ``ctrl`` (N, STATE_SIZE): the base controller's state rows; ``law`` its compiled law
  (:func:`controllers._dispatch.kernel_law`: the index of a built-in law, all of them in
  one compiled kernel, or the token of another, a kernel of its own) and ``ccfg`` its
  packed configuration;
- ``istate`` (N, 4) int64: status (``STATUS_*``), physics step k since reset, start step of
  the reference chunk, start step of the disturbance chunk;
- ``ref`` (R, L, REF_SIZE): per physics step pose_d, theta_d, theta_dot_d, pose_rate_d,
  theta_ddot_d (offsets ``REF_*``); R = 1 for
  one shared periodic table (indexed k mod L), R = N for per-robot chunks starting at
  ``istate[:, 2]``;
- ``dist`` (N, Ld, 3): disturbance torques [Nm] per physics step from ``istate[:, 3]``;
- ``obs`` (N, obs_dim) (:data:`OBS_FIELDS`; the law's entries after the base ones, as
  mapped by ``ecfg``) and ``out`` (N, OUT_SIZE) (offsets ``O_*``) are written.

Every layout is declared once with :func:`rrr3_gym._layout.offsets`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from controllers._dispatch import call_law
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
    R_ST,
    R_TAU,
    R_TH,
    R_THD,
    STATUS_OK,
    STATUS_SINGULAR,
    _rotate,
    chunk_bounds,
    first_failure,
    fk_lanes,
    geometry,
    jacobian_parts,
    load_extras_lanes,
    load_params_lanes,
    load_plant_lanes,
    measure_lanes,
    measure_plant_lanes,
    next_block,
    payload_active,
    pickup_lanes,
    rk4_lanes,
    rk4_plant_lanes,
    solve3,
    store_lanes,
)
from rrr3_gym._layout import fields, offsets
from rrr3_gym._sensing import actuate, sense

# --- observation scales (documented in the env's docstring; tests hold them equal) --------
JOINT_ERROR_SCALE = 0.01  # [rad]
JOINT_RATE_ERROR_SCALE = 0.1  # [rad/s]
POSITION_ERROR_SCALE = 0.01  # [m]
ORIENTATION_ERROR_SCALE = 0.01  # [rad]
POSE_RATE_ERROR_SCALE = 0.1  # [m/s] for xdot, ydot; [rad/s] for phidot
JOINT_RATE_SCALE = 1.0  # [rad/s]
ACCELERATION_SCALE = 10.0  # [rad/s^2]
TORQUE_SCALE = 50.0  # [Nm]

# --- observation: the base entries of every mode (name, size, scale, unit) ------------------
_OBS_BASE = (
    ("joint_error", 3, JOINT_ERROR_SCALE, "rad"),
    ("joint_rate_error", 3, JOINT_RATE_ERROR_SCALE, "rad/s"),
    ("position_error_xy", 2, POSITION_ERROR_SCALE, "m"),
    ("orientation_error", 1, ORIENTATION_ERROR_SCALE, "rad"),
    ("pose_rate_error", 3, POSE_RATE_ERROR_SCALE, "m/s, m/s, rad/s"),
    ("phase", 2, 1.0, "-"),
    ("reference_joint_rate", 3, JOINT_RATE_SCALE, "rad/s"),
    ("measured_acceleration", 3, ACCELERATION_SCALE, "rad/s^2"),
    ("applied_torque", 3, TORQUE_SCALE, "Nm"),
)
(OB_JOINT_ERROR, OB_JOINT_RATE_ERROR, OB_POSITION_ERROR, OB_ORIENTATION_ERROR,
 OB_POSE_RATE_ERROR, OB_PHASE, OB_REF_JOINT_RATE, OB_ACCELERATION, OB_TORQUE,
 OBS_BASE_SIZE) = offsets(**{name: size for name, size, _, _ in _OBS_BASE})  # fmt: skip


def obs_fields(law_observation=()) -> tuple[tuple[str, int, int, float, str], ...]:
    """(name, start, size, scale, unit) of every observation entry: the base ones, then the
    law's ``OBSERVATION`` rows (name, state offset, size, scale, unit)."""
    rows = tuple((name, size, scale, unit) for name, size, scale, unit in _OBS_BASE) + tuple(
        (name, size, scale, unit) for name, _, size, scale, unit in law_observation
    )
    layout = fields(**{name: size for name, size, _, _ in rows})
    return tuple(
        (name, start, size, scale, unit)
        for (name, start, size), (_, _, scale, unit) in zip(layout, rows, strict=True)
    )


def observation_names(fields_=None) -> tuple[str, ...]:
    """One name per observation entry, in order: ``name`` for a field of size 1,
    ``name[i]`` (i from 0) for each entry of a longer one; ``fields_`` as :func:`obs_fields`
    returns them (default: AFC's / AFCAIL's observation)."""
    return tuple(
        name if size == 1 else f"{name}[{i}]"
        for name, _, size, _, _ in (OBS_FIELDS if fields_ is None else fields_)
        for i in range(size)
    )


def _paper_law_observation():
    from controllers import afcail

    return afcail.OBSERVATION


OBS_FIELDS = obs_fields(_paper_law_observation())
"""Observation slices (name, start, size, scale, unit) with AFC's / AFCAIL's base
controller (the largest observation; PID's ends after ``pid_integral``, the torque
action's after ``applied_torque``): raw value = obs[..., start:start + size] * scale."""
OBS_SLICES = {
    name: (slice(start, start + size), scale) for name, start, size, scale, _ in OBS_FIELDS
}
"""Observation field name -> (its slice of the observation, its scale)."""

# --- phys layout ---------------------------------------------------------------------------
(P_TH, P_THD, P_POSE, P_TAU, P_THDD, P_J, P_MTH, P_MTHD, P_MTHDD, P_MTAU, P_MPOSE, P_MJ,
 PHYS_SIZE) = offsets(
    theta=3, theta_dot=3, pose=3, tau=3, theta_ddot=3, jacobian=9,  # the true state
    # what the controllers and the observation see (``realism``; with ideal sensors copies
    # of the true ones): theta, theta_dot, theta_ddot, the record of the applied torque,
    # the pose = FK of the measured theta (nominal geometry) and J there
    m_theta=3, m_theta_dot=3, m_theta_ddot=3, m_tau=3, m_pose=3, m_jacobian=9,
)  # fmt: skip

# --- istate layout -------------------------------------------------------------------------
I_STATUS, I_STEP, I_REF_START, I_DIST_START, ISTATE_SIZE = offsets(
    status=1, step=1, ref_start=1, dist_start=1
)

# --- reference rows ------------------------------------------------------------------------
REF_POSE, REF_THETA, REF_THETA_DOT, REF_POSE_RATE, REF_THETA_DDOT, REF_SIZE = offsets(
    pose=3, theta=3, theta_dot=3, pose_rate=3, theta_ddot=3
)

# --- env configuration vector --------------------------------------------------------------
(E_FS, E_DT, E_GAIN, E_W_POS, E_W_ORI, E_W_EFF, E_S_POS, E_S_ORI, E_S_TAU, E_PHASE_PERIOD,
 E_REF_PERIODIC, E_REAL, E_PLANT, E_OBS_COUNT, E_OBS_MAP) = offsets(
    frame_skip=1,
    dt=1,  # physics step [s]
    gain=1,  # Nm per action unit (residual_scale or action_scale)
    w_pos=1, w_ori=1, w_eff=1,  # reward weights
    s_pos=1, s_ori=1, s_tau=1,  # reward scales [m], [rad], [Nm]
    phase_period=1,  # [s]
    ref_periodic=1,  # 1: ref is one table indexed k mod L
    real=1,  # 1: the signal chain of ``realism`` runs (sense / actuate); 0: ideal, copies
    plant=1,  # plant flags of rrr3_gym._kernels (PLANT_PER_LANE | PLANT_EXTRAS; 0: today's)
    obs_count=1,  # number of law observation entries
)  # fmt: skip
"""ecfg[E_OBS_MAP + 2 q], ecfg[E_OBS_MAP + 2 q + 1]: state offset (-1: 0) and scale of the
law's q-th observation entry (after OBS_BASE_SIZE); ecfg's size is E_OBS_MAP + 2 count."""

# --- out layout ----------------------------------------------------------------------------
(O_POSITION_ERROR, O_ORIENTATION_ERROR, O_JOINT_ERROR, O_TORQUE, O_BASE_TORQUE, O_DISTURBANCE,
 O_REWARD, O_R_POS, O_R_ORI, O_R_EFF, O_POSE, O_POSE_D, O_MEASURED_JOINT_ERROR,
 OUT_SIZE) = offsets(
    position_error=1,  # [m]
    orientation_error=1,  # [rad]
    joint_error=3,  # [rad]
    torque=3,  # control torque of the last physics step [Nm]
    base_torque=3,  # base controller torque of the last physics step [Nm]
    disturbance=3,  # disturbance at the end of the step [Nm]
    reward=1,
    r_pos=1, r_ori=1, r_eff=1,  # reward terms (their sum is the reward)
    pose=3,  # platform pose at the end of the step
    pose_d=3,  # desired pose at the end of the step
    measured_joint_error=3,  # theta_d - measured theta [rad] (the controllers' view)
)  # fmt: skip

# --- physics-rate record rows (``rec`` (frame_skip, N, REC_SIZE), optional) --------------------
(REC_STEP, REC_THETA, REC_THETA_DOT, REC_POSE, REC_THETA_DDOT, REC_DISTURBANCE, REC_TORQUE,
 REC_BASE_TORQUE, REC_POSITION_ERROR, REC_PRE_OK, REC_NEXT_POSE, REC_NEXT_POSITION_ERROR,
 REC_NEXT_ORIENTATION_ERROR, REC_NEXT_JOINT_ERROR, REC_NEXT_POSE_D, REC_NEXT_OK, REC_SIZE) = offsets(
    step=1,  # physics step k of the sample (t_k = k dt)
    theta=3, theta_dot=3, pose=3,  # the state at t_k [rad, rad/s, (m, m, rad)]
    theta_ddot=3,  # true at t_k under tau_{k-1} + d(t_k) (the law saw it through the sensors)
    disturbance=3,  # d(t_k) [Nm]
    torque=3,  # applied torque tau_k (base + action after the actuators) [Nm]
    base_torque=3,  # the base controller's part [Nm]
    position_error=1,  # ||(x, y) - (x_d, y_d)|| at t_k, as given to the law [m]
    pre_ok=1,  # 1: the sample at t_k was taken (the fields above are valid)
    next_pose=3,  # the state at t_{k+1} after the step: pose
    next_position_error=1,  # [m]
    next_orientation_error=1,  # phi - phi_d [rad]
    next_joint_error=3,  # theta_d - theta [rad]
    next_pose_d=3,  # desired pose at t_{k+1}
    next_ok=1,  # 1: the step to t_{k+1} and the measurement there succeeded
)  # fmt: skip
"""One row per robot and physics step of a frame, written when ``rec.shape[0] > 0`` (the
caller zeroes it before each call; a robot's rows stop at its failure)."""

# flags
F_FAILED, F_REF_REFILL, F_DIST_REFILL, F_BAD_ACTION, FLAGS_SIZE = offsets(
    failed=1, ref_refill=1, dist_refill=1, bad_action=1
)
# per-robot bits of ``due``: its reference / disturbance chunk must be refilled before the
# next frame
DUE_REF, DUE_DIST = 1, 2

_JIT = JIT


@njit(inline="always", **_JIT)
def _ref_index(ecfg, ref_start, ref_len, k):
    """Row of the reference table for physics step k (``ref_start``: istate's I_REF_START)."""
    if ecfg[E_REF_PERIODIC] != 0.0:
        return k % ref_len
    return k - ref_start


@njit(**_JIT)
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


@njit(**_JIT)
def scratch():
    """Per-thread work arrays of the signal chain (allocated once per block range):
    sense in / out (12,), FK theta / guess / pose (3,), geometry s, r, u (3, 2), A (3, 3),
    Bd, b, x (3,), command and applied torque (3,)."""
    return (np.zeros(12), np.zeros(12), np.zeros(3), np.zeros(3), np.zeros(3),
            np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 3)),
            np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))  # fmt: skip


@njit(inline="always", **_JIT)
def _sense_one(cfg, sst, phys_i, W, r, pk, per_lane, sc):
    """Step 2 of ``realism`` for robot lane r: the sensors (:func:`rrr3_gym._sensing.sense`)
    on the true theta, theta_dot (W), theta_ddot and the torque applied over the last step
    (``phys_i``), into ``P_M*``; then lane r set up for the FK of the measured theta on the
    nominal geometry ``pk`` (:func:`_measured_pose`): its elbows (R_AS) and the last
    measured pose as the guess (R_G, l3 (cos, sin) phi in R_ACS)."""
    x, meas = sc[0], sc[1]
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


@njit(inline="always", **_JIT)
def _measured_jacobian(pk, phys_i, sc):
    """J = A^-1 diag(Bd) at the measured theta and pose of ``phys_i`` (nominal geometry
    ``pk``) into P_MJ; returns the status (singular: the measured configuration has no J)."""
    th, pose, s = sc[2], sc[4], sc[5]
    rr, u, A, Bd, b, col = sc[6], sc[7], sc[8], sc[9], sc[10], sc[11]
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


@njit(inline="always", **_JIT)
def _measured_pose(pk, phys, idx, n, W, with_j, per_lane, scfg, sst, sc):
    """What the controllers see with ``realism`` for the lanes whose measurement succeeded
    (R_AST): the sensors, then the pose the controllers know, FK of the measured theta on
    the nominal geometry by the lanes' Newton (:func:`rrr3_gym._kernels.fk_lanes`, warm
    from the last measured pose), and (``with_j``) J there. A failure is left in R_AST."""
    L = LANES
    for r in range(n):
        ok = W[R_AST * L + r] == STATUS_OK
        if ok:
            i = idx[r]
            _sense_one(scfg[i], sst[i], phys[i], W, r, pk, per_lane, sc)
        W[R_FDONE * L + r] = 0.0 if ok else 1.0
    fk_lanes(pk, W, n, FK_MAX_JUMP)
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


@njit(inline="always", **_JIT)
def _measure_block(pk, ecfg, phys, istate, dist, idx, n, W, with_j, scfg, sst, sc):
    """Step 2 for the robots in the lanes: theta_ddot of the plant under the previous
    applied torque plus the disturbance at their step, at their committed state, into
    ``phys`` (and J if ``with_j``), then what the controllers see (``P_M*``: the sensors of
    ``scfg`` / ``sst``, or copies with ``ecfg[E_REAL] = 0``). The status of each lane is
    left in W's R_AST row."""
    L = LANES
    plant = int(ecfg[E_PLANT])
    if plant & PLANT_EXTRAS:
        for r in range(n):
            payload_active(W, r, istate[idx[r], I_STEP] * ecfg[E_DT], ecfg[E_DT])
        pickup_lanes(pk, W, n, plant)
    for r in range(n):
        i = idx[r]
        kd = istate[i, I_STEP] - istate[i, I_DIST_START]
        for q in range(3):
            W[(R_ATAU + q) * L + r] = phys[i, P_TAU + q] + dist[i, kd, q]
    if plant == 0:
        measure_lanes(pk, W, n)
    else:
        measure_plant_lanes(pk, W, n, plant)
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
        _measured_pose(pk, phys, idx, n, W, with_j, (plant & PLANT_PER_LANE) != 0, scfg, sst, sc)


@njit(**_JIT)
def _observe_block(pk, ecfg, phys, ctrl, istate, ref, dist, idx, n, obs, out, W, scfg, sst, sc):
    """Measurement and observation of the robots in the lanes (their state in W and in
    ``phys``); leaves each lane's measurement status in R_AST."""
    _measure_block(pk, ecfg, phys, istate, dist, idx, n, W, True, scfg, sst, sc)
    for r in range(n):
        i = idx[r]
        observe_one(ecfg, phys[i], ctrl[i], istate[i], ref, dist, i, obs[i], out[i],
                    int(W[R_AST * LANES + r]))  # fmt: skip


@njit(**_JIT)
def _load_block(pk, ecfg, phys, pk_all, X, idx, n, W):
    """The robots idx[0:n] into the lanes: their plant's parameters (PLANT_PER_LANE) and
    extras (PLANT_EXTRAS) first, then the state."""
    plant = int(ecfg[E_PLANT])
    if plant & PLANT_PER_LANE:
        load_params_lanes(pk_all, W, idx, n)
    if plant & PLANT_EXTRAS:
        load_extras_lanes(X, W, idx, n)
    load_plant_lanes(pk, W, phys[:, P_TH : P_TH + 3], phys[:, P_THD : P_THD + 3],
                     phys[:, P_POSE : P_POSE + 3], idx, n, (plant & PLANT_PER_LANE) != 0)  # fmt: skip


@njit(**_JIT)
def _frame_block(pk, law, ecfg, ccfg, phys, ctrl, istate, ref, dist, action, obs, out, rec, idx,
                 n, W, lane, pk_all, X, scfg, sst, sc):  # fmt: skip
    """One agent step (the loop of the module docstring) of the robots idx[0:n], all in one
    block of lanes; returns how many failed. ``lane`` (LANES, 13): per lane the clipped
    action (0:3), base torque (3:6), command (6:9), effort (9) and applied torque (10:13).
    Scalars and indices in the loop, no array views (numba reference-counts every view)."""
    L = LANES
    fs = int(ecfg[E_FS])
    dt = ecfg[E_DT]
    gain = ecfg[E_GAIN]
    s_tau = ecfg[E_S_TAU]
    plant = int(ecfg[E_PLANT])
    real = ecfg[E_REAL] != 0.0
    cmd, applied = sc[12], sc[13]
    ref_len = ref.shape[1]
    record = rec.shape[0] > 0
    _load_block(pk, ecfg, phys, pk_all, X, idx, n, W)
    for r in range(n):
        for j in range(3):
            lane[r, j] = min(max(action[idx[r], j], -1.0), 1.0)
        lane[r, 9] = 0.0
        if plant & PLANT_EXTRAS:  # the loaded payload is on: switch it by the step's time
            payload_active(W, r, istate[idx[r], I_STEP] * dt, dt)
    if plant & PLANT_EXTRAS:
        pickup_lanes(pk, W, n, plant)
    for s in range(fs):
        if s > 0:
            # step 2; at s = 0 the end-of-frame measurement of the previous frame is reused.
            # Then stage 1 of RK4 (same state) reuses its M, h and J (warm).
            _measure_block(pk, ecfg, phys, istate, dist, idx, n, W, False, scfg, sst, sc)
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
                law, ccfg, ctrl, i, k * dt,
                (phys[i, P_MTH], phys[i, P_MTH + 1], phys[i, P_MTH + 2]),
                (phys[i, P_MTHD], phys[i, P_MTHD + 1], phys[i, P_MTHD + 2]),
                (phys[i, P_MTHDD], phys[i, P_MTHDD + 1], phys[i, P_MTHDD + 2]),
                (phys[i, P_MTAU], phys[i, P_MTAU + 1], phys[i, P_MTAU + 2]),
                (phys[i, P_MPOSE], phys[i, P_MPOSE + 1], phys[i, P_MPOSE + 2]),
                (ref[row, kr, REF_THETA], ref[row, kr, REF_THETA + 1], ref[row, kr, REF_THETA + 2]),
                (ref[row, kr, REF_THETA_DOT], ref[row, kr, REF_THETA_DOT + 1],
                 ref[row, kr, REF_THETA_DOT + 2]),
                (ref[row, kr, REF_THETA_DDOT], ref[row, kr, REF_THETA_DDOT + 1],
                 ref[row, kr, REF_THETA_DDOT + 2]),
                math.sqrt(ex * ex + ey * ey),
            )  # fmt: skip
            if st != STATUS_OK:
                W[R_ST * L + r] = st
                continue
            lane[r, 3], lane[r, 4], lane[r, 5] = b0, b1, b2
            for j in range(3):
                lane[r, 6 + j] = lane[r, 3 + j] + gain * lane[r, j]
            if real:  # command latency, torque limit, motor lag
                for j in range(3):
                    cmd[j] = lane[r, 6 + j]
                actuate(scfg[i], sst[i], cmd, applied)
                for j in range(3):
                    lane[r, 10 + j] = applied[j]
            else:
                for j in range(3):
                    lane[r, 10 + j] = lane[r, 6 + j]
            for j in range(3):
                W[(R_TAU + j) * L + r] = lane[r, 10 + j] + dist[i, kd, j]
            if record:
                _record_sample(
                    rec, s, i, k, W, r, phys, dist, kd, lane, math.sqrt(ex * ex + ey * ey)
                )
        if plant == 0:
            rk4_lanes(pk, W, n, dt, s > 0)
        else:
            rk4_plant_lanes(pk, W, n, dt, s > 0, plant)
        for r in range(n):
            if W[R_ST * L + r] != STATUS_OK:
                continue
            i = idx[r]
            c0, c1, c2 = lane[r, 10], lane[r, 11], lane[r, 12]
            lane[r, 9] += ((c0 / s_tau) ** 2 + (c1 / s_tau) ** 2 + (c2 / s_tau) ** 2) / 3.0
            for j in range(3):
                phys[i, P_TAU + j] = lane[r, 10 + j]
                out[i, O_BASE_TORQUE + j] = lane[r, 3 + j]
            istate[i, I_STEP] += 1
            if record:
                row = 0 if ref.shape[0] == 1 else i
                kr = _ref_index(ecfg, istate[i, I_REF_START], ref_len, istate[i, I_STEP])
                _record_next(rec, s, i, W, r, ref, row, kr)
    store_lanes(W, phys[:, P_TH : P_TH + 3], phys[:, P_THD : P_THD + 3],
                phys[:, P_POSE : P_POSE + 3], idx, n)  # fmt: skip
    _observe_block(pk, ecfg, phys, ctrl, istate, ref, dist, idx, n, obs, out, W, scfg, sst, sc)
    first_failure(W, n, R_AST)  # a failed end-of-frame measurement fails the step too
    if record:
        _unrecord_failed(rec, fs - 1, W, idx, n)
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
        rec[s, i, REC_TORQUE + j] = lane[r, 10 + j]
        rec[s, i, REC_BASE_TORQUE + j] = lane[r, 3 + j]
    rec[s, i, REC_POSITION_ERROR] = position_error
    rec[s, i, REC_PRE_OK] = 1.0


@njit(**_JIT)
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
    rec[s, i, REC_NEXT_OK] = 1.0


@njit(**_JIT)
def _unrecord_failed(rec, s, W, idx, n):
    """A failed measurement at t_{k+1} fails the step of row ``s`` (REC_NEXT_OK = 0)."""
    for r in range(n):
        if W[R_ST * LANES + r] != STATUS_OK:
            rec[s, idx[r], REC_NEXT_OK] = 0.0


@njit(**_JIT)
def _check_actions(action, active, istate, flags):
    for i in range(action.shape[0]):
        if not active[i] or istate[i, I_STATUS] != STATUS_OK:
            continue
        for j in range(3):
            if not math.isfinite(action[i, j]):
                flags[F_BAD_ACTION] = 1
                return False
    return True


@njit(**_JIT)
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


@njit(**_JIT)
def _frame_range(pk, law, ecfg, ccfg, phys, ctrl, istate, ref, dist, action, active, obs, out,
                 rec, lo, hi, pk_all, X, scfg, sst):  # fmt: skip
    """:func:`_frame_block` for the running robots among lo..hi-1 that are ``active``,
    LANES at a time; returns the number of robots that failed."""
    W = np.zeros(LANES_WS_SIZE)
    lane = np.zeros((LANES, 13))
    sc = scratch()
    idx = np.zeros(LANES, dtype=np.int64)
    live = active & (istate[:, I_STATUS] == STATUS_OK)
    failed = 0
    i, n = next_block(live, lo, hi, idx)
    while n > 0:
        failed += _frame_block(pk, law, ecfg, ccfg, phys, ctrl, istate, ref, dist, action, obs,
                               out, rec, idx, n, W, lane, pk_all, X, scfg, sst, sc)  # fmt: skip
        i, n = next_block(live, i, hi, idx)
    return failed


@njit(**_JIT)
def frame_batch(pk, law, ecfg, ccfg, phys, ctrl, istate, ref, dist, action, active, obs, out, rec,
                flags, due, pk_all, X, scfg, sst):  # fmt: skip
    """One agent step for every robot whose status is OK and ``active`` (N,) bool is True
    (the others are left as they are, e.g. robots the vector env resets after). Non-finite
    actions set flags[F_BAD_ACTION] and return before anything is changed. The plant and
    the signal chain of ``realism`` (used as ``ecfg[E_PLANT]`` / ``ecfg[E_REAL]`` say):
    ``pk_all`` (N, NPK) each robot's plant parameters, ``X`` (N, NX) its friction and
    payload, ``scfg`` (N, CONFIG_SIZE) / ``sst`` (N, STATE_SIZE) its sensors' and
    actuators' configuration and state (:mod:`rrr3_gym._sensing`); (0, .) when unused."""
    for q in range(FLAGS_SIZE):
        flags[q] = 0
    if not _check_actions(action, active, istate, flags):
        return
    n = phys.shape[0]
    flags[F_FAILED] = _frame_range(pk, law, ecfg, ccfg, phys, ctrl, istate, ref, dist, action,
                                   active, obs, out, rec, 0, n, pk_all, X, scfg, sst)  # fmt: skip
    _refill_flags(ecfg, active, istate, ref, dist, flags, due)


@njit(cache=True, nogil=True, fastmath=False, error_model="numpy", parallel=True)
def frame_batch_parallel(pk, law, ecfg, ccfg, phys, ctrl, istate, ref, dist, action, active, obs,
                         out, rec, flags, due, pk_all, X, scfg, sst, n_chunks):  # fmt: skip
    """:func:`frame_batch` with the robots split in ``n_chunks`` contiguous chunks of whole
    lane blocks over the numba threads (bitwise the same result per robot: robots are
    independent)."""
    for q in range(FLAGS_SIZE):
        flags[q] = 0
    if not _check_actions(action, active, istate, flags):
        return
    n = phys.shape[0]
    n_chunks = max(1, min((n + LANES - 1) // LANES, n_chunks))
    failed = np.zeros(n_chunks, dtype=np.int64)
    for c in prange(n_chunks):
        lo, hi = chunk_bounds(n, n_chunks, c)
        failed[c] = _frame_range(pk, law, ecfg, ccfg, phys, ctrl, istate, ref, dist, action,
                                 active, obs, out, rec, lo, hi, pk_all, X, scfg, sst)  # fmt: skip
    flags[F_FAILED] = failed.sum()
    _refill_flags(ecfg, active, istate, ref, dist, flags, due)


@njit(**_JIT)
def observe_batch(pk, ecfg, phys, ctrl, istate, ref, dist, mask, obs, out, pk_all, X, scfg, sst):
    """:func:`observe_one` for the robots in ``mask`` (after a reset; the arrays of
    :func:`frame_batch`); the reward entries are zeroed. A robot whose measurement fails
    gets that status."""
    W = np.zeros(LANES_WS_SIZE)
    idx = np.zeros(LANES, dtype=np.int64)
    sc = scratch()
    i, n = next_block(mask, 0, phys.shape[0], idx)
    while n > 0:
        _load_block(pk, ecfg, phys, pk_all, X, idx, n, W)
        _observe_block(pk, ecfg, phys, ctrl, istate, ref, dist, idx, n, obs, out, W, scfg, sst, sc)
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
