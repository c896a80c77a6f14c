"""Compiled (numba) PID / AFC / AFCAIL updates for the environment's hot loop.

The readable reference is :mod:`controllers` (``PID``, ``AFC``, ``AFCAIL``); this module is
the same arithmetic, one robot at a time, on a flat per-robot state vector, so that one
numba call can run ``frame_skip`` x (controller update + RK4 step) for every robot of a
batch (a numpy controller object costs tens of microseconds per call, the RK4 step a
fraction of one). ``tests/test_control_kernels.py`` holds the two equal (same inputs ->
same torques, IN and learning flags to 1e-12) for every configuration option.

Every equation and every discretization choice is the one documented in
:mod:`controllers.pid`, :mod:`controllers.afc` and :mod:`controllers.afcail`:

- PID: ``tau_PID = Kp e + Ki int e dt + Kd (theta_dot_d - theta_dot)``, e wrapped to
  [-pi, pi), rectangle-rule integral over the times of successive calls;
- AFC (Eq. 11, one-sample delay): ``tau = tau_PID + tau_applied,prev - IN theta_ddot``;
- AFCAIL (Eq. 13): ``mode`` ``"interval"`` (default), ``"literal"`` or ``"continuous"``,
  stopping criterion on the position or joint error, projection of IN to bounds.

Layouts: :data:`CFG_SIZE` floats of configuration (:func:`pack_config`), :data:`STATE_SIZE`
floats of state per robot (offsets ``S_*``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from rrr3_gym._kernels import STATUS_DIVERGED, STATUS_OK

# Controller kinds (the env's ``controller`` argument).
KIND_NONE, KIND_PID, KIND_AFC, KIND_AFCAIL = 0, 1, 2, 3
KINDS = {None: KIND_NONE, "pid": KIND_PID, "afc": KIND_AFC, "afcail": KIND_AFCAIL}

# --- configuration vector -------------------------------------------------------------------
C_KP, C_KI, C_KD = 0, 1, 2  # PIDGains [Nm/rad, Nm/(rad s), Nm s/rad]
C_PHI, C_PSI, C_GAMMA = 3, 4, 5  # Eq. 13 learning gains
C_GOAL = 6  # [m]
C_MODE = 7  # 0 interval, 1 literal, 2 continuous
C_INTERVAL = 8  # [s]
C_DESCENT = 9  # 1: IN moves down by the update (interval mode)
C_GOAL_MEASURE = 10  # 0 position [m], 1 joint [rad]
C_GOAL_STATISTIC = 11  # 0 peak, 1 rms
C_JOINT_GOAL = 12  # [rad]
C_HAS_BOUNDS, C_LO, C_HI = 13, 14, 15  # projection of IN [kg m^2]
CFG_SIZE = 16

MODES = {"interval": 0, "literal": 1, "continuous": 2}
GOAL_MEASURES = {"position": 0, "joint": 1}
GOAL_STATISTICS = {"peak": 0, "rms": 1}

# --- per-robot state vector -----------------------------------------------------------------
S_INTEGRAL = 0  # (3) int e dt [rad s]
S_T_PREV = 3  # time of the previous call [s]
S_HAS_T = 4  # 1 once called since the last reset (the objects' "t_prev is not NaN")
S_IN = 5  # (3) current IN [kg m^2]
S_TAU_PID = 8  # (3) last PID torque [Nm]
S_LEARNING = 11  # 1 while IN is learned
S_UPDATES = 12  # number of IN updates since construction
S_ELAPSED = 13  # [s] time in the current learning interval
S_SQ_ERROR = 14  # (3) sum e^2 dt [rad^2 s]
S_GOAL_PEAK = 17  # max goal measure in the interval
S_GOAL_SQ = 18  # sum measure^2 dt
S_TE_SUM = 19  # (3) sum_j TE_j [rad]
S_TE_PREV = 22  # (3) TE_{k-1} [rad]
S_HAS_PREV = 25  # 1 when TE_{k-1} exists in this learning phase
S_ERR_INT = 26  # (3) literal/continuous: int e dt [rad s]
STATE_SIZE = 29

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")


def pack_config(gains, afcail_config=None) -> np.ndarray:
    """The configuration vector of a :class:`controllers.PIDGains` and (for AFCAIL) a
    :class:`controllers.AFCAILConfig`; the AFCAIL fields are zero without one."""
    cfg = np.zeros(CFG_SIZE)
    cfg[C_KP], cfg[C_KI], cfg[C_KD] = gains.kp, gains.ki, gains.kd
    c = afcail_config
    if c is not None:
        cfg[C_PHI], cfg[C_PSI], cfg[C_GAMMA] = c.phi, c.psi, c.gamma
        cfg[C_GOAL] = c.goal
        cfg[C_MODE] = MODES[c.mode]
        cfg[C_INTERVAL] = c.interval
        cfg[C_DESCENT] = 1.0 if c.descent else 0.0
        cfg[C_GOAL_MEASURE] = GOAL_MEASURES[c.goal_measure]
        cfg[C_GOAL_STATISTIC] = GOAL_STATISTICS[c.goal_statistic]
        cfg[C_JOINT_GOAL] = c.joint_goal
        if c.inertia_bounds is not None:
            cfg[C_HAS_BOUNDS] = 1.0
            cfg[C_LO], cfg[C_HI] = c.inertia_bounds
    return cfg


def reset_state(state: np.ndarray, mask: np.ndarray, initial_inertia: np.ndarray,
                restore_inertia: np.ndarray, learning: float = 1.0) -> None:  # fmt: skip
    """Per-episode reset of the robots in ``mask`` (the objects' ``reset(mask)``): PID
    integral and clock, interval accumulators and learning memory cleared, the learning
    flag set to ``learning`` (1: AFCAIL starts learning; 0 for the others); IN set to ``initial_inertia`` (N, 3) where
    ``restore_inertia`` (N,) is True (AFCAIL without ``keep_learned_inertia``, or a first
    reset). The update counter is kept (it counts since construction)."""
    updates = state[mask, S_UPDATES].copy()
    inertia = state[mask, S_IN : S_IN + 3].copy()
    state[mask] = 0.0
    state[mask, S_UPDATES] = updates
    state[mask, S_IN : S_IN + 3] = np.where(
        restore_inertia[mask, None], initial_inertia[mask], inertia
    )
    state[mask, S_LEARNING] = learning


@njit(**_JIT)
def wrap(angle):
    """Angle wrapped to [-pi, pi) [rad], the same arithmetic as ``PID.joint_error``."""
    a = angle + math.pi
    if 0.0 <= a < 2.0 * math.pi:
        return a - math.pi  # x % y == x here: skips the (slow) floating-point modulo
    return a % (2.0 * math.pi) - math.pi


@njit(**_JIT)
def _clear_memory(st, i):
    for j in range(3):
        st[i, S_TE_SUM + j] = 0.0
        st[i, S_TE_PREV + j] = 0.0
        st[i, S_ERR_INT + j] = 0.0
    st[i, S_HAS_PREV] = 0.0


@njit(**_JIT)
def _project(cfg, st, i):
    """Clip IN to the bounds; STATUS_DIVERGED if it became non-finite (the objects raise
    DivergenceError)."""
    if cfg[C_HAS_BOUNDS] != 0.0:
        lo, hi = cfg[C_LO], cfg[C_HI]
        for j in range(3):
            v = st[i, S_IN + j]
            # np.clip semantics: min(max(v, lo), hi), NaN stays NaN
            if v < lo:
                v = lo
            if v > hi:
                v = hi
            st[i, S_IN + j] = v
    for j in range(3):
        if not math.isfinite(st[i, S_IN + j]):
            return STATUS_DIVERGED
    return STATUS_OK


@njit(**_JIT)
def _learn_interval(cfg, st, i, dt, e0, e1, e2, measure):
    """Eq. 13 over learning intervals (:mod:`controllers.afcail`, ``mode="interval"``)."""
    st[i, S_ELAPSED] += dt
    st[i, S_SQ_ERROR + 0] += e0 * e0 * dt
    st[i, S_SQ_ERROR + 1] += e1 * e1 * dt
    st[i, S_SQ_ERROR + 2] += e2 * e2 * dt
    m = measure if dt > 0.0 else 0.0
    if m > st[i, S_GOAL_PEAK]:
        st[i, S_GOAL_PEAK] = m
    st[i, S_GOAL_SQ] += measure * measure * dt
    if not (st[i, S_ELAPSED] >= cfg[C_INTERVAL] * (1.0 - 1e-9)):
        return STATUS_OK
    elapsed = st[i, S_ELAPSED]
    if cfg[C_GOAL_STATISTIC] == 0.0:
        stat = st[i, S_GOAL_PEAK]
    else:
        stat = math.sqrt(st[i, S_GOAL_SQ] / elapsed)
    status = STATUS_OK
    if stat <= cfg[C_GOAL]:
        st[i, S_LEARNING] = 0.0
        _clear_memory(st, i)
    else:
        for j in range(3):
            te = math.sqrt(st[i, S_SQ_ERROR + j] / elapsed)  # TE_k [rad]
            st[i, S_TE_SUM + j] += te
            derivative = te - st[i, S_TE_PREV + j] if st[i, S_HAS_PREV] != 0.0 else 0.0
            step = cfg[C_PHI] * te + cfg[C_PSI] * st[i, S_TE_SUM + j] + cfg[C_GAMMA] * derivative
            if cfg[C_DESCENT] != 0.0:
                st[i, S_IN + j] += -step
            else:
                st[i, S_IN + j] += step
            st[i, S_TE_PREV + j] = te
        st[i, S_HAS_PREV] = 1.0
        st[i, S_LEARNING] = 1.0
        st[i, S_UPDATES] += 1.0
        status = _project(cfg, st, i)
    st[i, S_ELAPSED] = 0.0
    for j in range(3):
        st[i, S_SQ_ERROR + j] = 0.0
    st[i, S_GOAL_PEAK] = 0.0
    st[i, S_GOAL_SQ] = 0.0
    return status


@njit(**_JIT)
def _learn_per_sample(cfg, st, i, dt, e0, e1, e2, r0, r1, r2, measure):
    """``mode="literal"`` (Eq. 13 at every call, e = joint error, r = rate error) and
    ``"continuous"`` (its rate x dt)."""
    st[i, S_ERR_INT + 0] += e0 * dt
    st[i, S_ERR_INT + 1] += e1 * dt
    st[i, S_ERR_INT + 2] += e2 * dt
    learn = measure > cfg[C_GOAL]
    st[i, S_LEARNING] = 1.0 if learn else 0.0
    if not (learn and dt > 0.0):
        return STATUS_OK
    for j in range(3):
        e = e0 if j == 0 else (e1 if j == 1 else e2)
        r = r0 if j == 0 else (r1 if j == 1 else r2)
        step = cfg[C_PHI] * e + cfg[C_PSI] * st[i, S_ERR_INT + j] + cfg[C_GAMMA] * r
        if cfg[C_MODE] == 2.0:
            step = step * dt
        st[i, S_IN + j] += step
    st[i, S_UPDATES] += 1.0
    return _project(cfg, st, i)


@njit(**_JIT)
def control_one(kind, cfg, st, i, t, th0, th1, th2, thd0, thd1, thd2, a0, a1, a2, p0, p1, p2,
                thr0, thr1, thr2, thdr0, thdr1, thdr2, position_error):  # fmt: skip
    """One controller call for robot i (the objects' ``__call__``) at time t [s]: joint
    angles th [rad], rates thd [rad/s], measured acceleration a [rad/s^2], previously
    applied torque p [Nm], reference angles thr and rates thdr, position error [m].
    Advances row i of the state ``st``; returns the joint torques (3) [Nm] and a status
    code (STATUS_DIVERGED when the learned IN became non-finite). Scalars and a row index
    instead of array views: numba reference-counts every view."""
    dt = t - st[i, S_T_PREV] if st[i, S_HAS_T] != 0.0 else 0.0
    st[i, S_T_PREV] = t
    st[i, S_HAS_T] = 1.0
    e0 = wrap(thr0 - th0)
    e1 = wrap(thr1 - th1)
    e2 = wrap(thr2 - th2)
    r0 = thdr0 - thd0
    r1 = thdr1 - thd1
    r2 = thdr2 - thd2
    st[i, S_INTEGRAL + 0] += e0 * dt
    st[i, S_INTEGRAL + 1] += e1 * dt
    st[i, S_INTEGRAL + 2] += e2 * dt
    kp, ki, kd = cfg[C_KP], cfg[C_KI], cfg[C_KD]
    u0 = kp * e0 + ki * st[i, S_INTEGRAL + 0] + kd * r0
    u1 = kp * e1 + ki * st[i, S_INTEGRAL + 1] + kd * r1
    u2 = kp * e2 + ki * st[i, S_INTEGRAL + 2] + kd * r2
    st[i, S_TAU_PID + 0] = u0
    st[i, S_TAU_PID + 1] = u1
    st[i, S_TAU_PID + 2] = u2
    status = STATUS_OK
    if kind == KIND_AFCAIL:
        if cfg[C_GOAL_MEASURE] == 1.0:
            measure = max(abs(e0), abs(e1), abs(e2)) / cfg[C_JOINT_GOAL] * cfg[C_GOAL]
        else:
            measure = position_error
        if cfg[C_MODE] == 0.0:
            status = _learn_interval(cfg, st, i, dt, e0, e1, e2, measure)
        else:
            status = _learn_per_sample(cfg, st, i, dt, e0, e1, e2, r0, r1, r2, measure)
    if kind == KIND_AFC or kind == KIND_AFCAIL:
        # Eq. 11 with the one-sample delay: tau_d* = tau_applied,prev - IN theta_ddot
        d0 = p0 - st[i, S_IN + 0] * a0
        d1 = p1 - st[i, S_IN + 1] * a1
        d2 = p2 - st[i, S_IN + 2] * a2
        return u0 + d0, u1 + d1, u2 + d2, status
    return u0, u1, u2, status


@njit(**_JIT)
def control_batch(kind, cfg, state, t, th, thd, thdd, tau_prev, th_d, thd_d, position_error,
                  out, status):  # fmt: skip
    """:func:`control_one` for N robots (arrays (N, 3), t and position_error (N,)); used by
    the tests that hold these kernels equal to the controller objects."""
    for i in range(th.shape[0]):
        o0, o1, o2, code = control_one(
            kind, cfg, state, i, t[i], th[i, 0], th[i, 1], th[i, 2], thd[i, 0], thd[i, 1],
            thd[i, 2], thdd[i, 0], thdd[i, 1], thdd[i, 2], tau_prev[i, 0], tau_prev[i, 1],
            tau_prev[i, 2], th_d[i, 0], th_d[i, 1], th_d[i, 2], thd_d[i, 0], thd_d[i, 1],
            thd_d[i, 2], position_error[i],
        )  # fmt: skip
        out[i, 0], out[i, 1], out[i, 2] = o0, o1, o2
        status[i] = code
