"""The compiled control laws of :mod:`controllers` as pure JAX functions (float64).

Each law is a :class:`JaxLaw`: ``init(ccfg) -> state`` and ``update(ccfg, state, t,
measured, reference, position_error) -> (tau, state, status)``, where ``ccfg`` is the numba
law's packed configuration vector (its module's ``pack``, as a float64 array), ``state`` its
flat state row (the same layout ``S_*`` and, after :func:`JaxLaw.init`, the same values as
the row the env's reset leaves), ``measured = (theta, theta_dot, theta_ddot, tau_prev,
pose)`` and ``reference = (theta_d, theta_dot_d, theta_ddot_d)`` each ``(3,)``, ``t`` [s] and
the Cartesian ``position_error`` [m]. ``tau`` is ``(3,)`` [Nm] and ``status`` the numba law's
``rrr3_gym._kernels`` status code as an int32 scalar. The equations, choices and units are
the numba modules' (:mod:`controllers.pid` ... :mod:`controllers.adrc`); the layouts are read
from them, so the env's observation (which reads the state row at ``OBSERVATION``'s offsets)
is the same.

Every function is free of Python control flow on traced values (branches are
``jnp.where``), so it works under ``jit``, ``vmap`` and ``grad``; state updates keep the
numba law's order of floating-point operations, so a replay of the same inputs agrees to
rounding (``tests/test_jax_laws.py``). JAX must run in float64 (``jax_enable_x64``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from controllers import adrc as _adrc
from controllers import afc as _afc
from controllers import afcail as _ail
from controllers import ctc as _ctc
from controllers import pid as _pid
from rrr3_gym._kernels import STATUS_DIVERGED, STATUS_OK, STATUS_SINGULAR
from rrr3_gym.errors import InvalidInputError
from rrr3_gym.jax import dynamics as _dynamics

__all__ = ["JaxLaw", "LAWS", "get", "wrap"]

Vec3 = jnp.ndarray  # (3,) float64: one joint quantity (or the pose x, y, phi)
Measured = tuple  # (theta, theta_dot, theta_ddot, tau_prev, pose), each Vec3
Reference = tuple  # (theta_d, theta_dot_d, theta_ddot_d), each Vec3


class JaxLaw(NamedTuple):
    """A control law in JAX (module docstring)."""

    name: str
    state_size: int
    init: Callable
    """``init(ccfg, **law_kwargs) -> state`` (state_size,) float64: the env's reset row."""
    update: Callable
    """``update(ccfg, state, t, measured, reference, position_error) -> (tau (3,), state,
    status int32)``."""


def wrap(angle):
    """Angle(s) wrapped to [-pi, pi) [rad], the arithmetic of :func:`rrr3_gym._jit.wrap`
    (bitwise: the modulo only outside one turn). Derivative 1 (the jump has measure zero)."""
    a = angle + math.pi
    inside = (a >= 0.0) & (a < 2.0 * math.pi)
    return jnp.where(inside, a, jnp.mod(a, 2.0 * math.pi)) - math.pi


def _status(code) -> jnp.ndarray:
    return jnp.asarray(code, dtype=jnp.int32)


def _put(state, start: int, values) -> jnp.ndarray:
    """``state`` with ``values`` (a scalar or an array) written from offset ``start``."""
    values = jnp.asarray(values, dtype=jnp.float64)
    return state.at[start : start + values.size].set(values.reshape(-1))


def _zeros(size: int) -> jnp.ndarray:
    return jnp.zeros(size, dtype=jnp.float64)


# --- PID (controllers.pid) ------------------------------------------------------------------


def _pid_terms(ccfg, state, t, theta, theta_dot, theta_d, theta_dot_d):
    """:func:`controllers.pid.pid_terms`: advance the clock and the integral; returns
    ``(u, e, r, dt, state)``: PID torque [Nm], wrapped joint error [rad], rate error
    [rad/s] (each (3,)), the time since the previous call dt [s] (0 on the first)."""
    dt = jnp.where(state[_pid.S_HAS_T] != 0.0, t - state[_pid.S_T_PREV], 0.0)
    e = wrap(theta_d - theta)
    r = theta_dot_d - theta_dot
    integral = state[_pid.S_INTEGRAL : _pid.S_INTEGRAL + 3] + e * dt
    u = ccfg[_pid.C_KP] * e + ccfg[_pid.C_KI] * integral + ccfg[_pid.C_KD] * r
    state = _put(state, _pid.S_T_PREV, t)
    state = _put(state, _pid.S_HAS_T, 1.0)
    state = _put(state, _pid.S_INTEGRAL, integral)
    state = _put(state, _pid.S_TAU_PID, u)
    return u, e, r, dt, state


def _pid_init(ccfg) -> jnp.ndarray:
    """:func:`controllers.pid.reset`: the row cleared."""
    return _zeros(_pid.STATE_SIZE)


def _pid_update(ccfg, state, t, measured, reference, position_error):
    """:func:`controllers.pid.update`: Kp e + Ki int e dt + Kd (theta_dot_d - theta_dot)."""
    theta, theta_dot = measured[0], measured[1]
    u, _, _, _, state = _pid_terms(ccfg, state, t, theta, theta_dot, reference[0], reference[1])
    return u, state, _status(STATUS_OK)


PID = JaxLaw("pid", _pid.STATE_SIZE, _pid_init, _pid_update)

# --- AFC (controllers.afc) ------------------------------------------------------------------

AFC_INITIAL_INERTIA = _afc.AFCConfig().inertia
"""[kg m^2] IN at a reset by default: :class:`controllers.afc.AFCConfig`'s (the env writes
the config's ``inertia``, or its ``initial_inertia`` argument, to ``S_IN0``)."""


def _inertia_row(size: int, initial_inertia, inertia=None) -> jnp.ndarray:
    """A cleared row of ``size`` with ``S_IN0`` = ``initial_inertia`` and ``S_IN`` =
    ``inertia`` (default: the initial one) [kg m^2]: what the env writes before the law's
    reset (:meth:`rrr3_gym.envs.law_binding.LawBinding.reset`)."""
    initial = jnp.broadcast_to(jnp.asarray(initial_inertia, dtype=jnp.float64), (3,))
    current = initial if inertia is None else jnp.asarray(inertia, dtype=jnp.float64)
    return _put(_put(_zeros(size), _afc.S_IN0, initial), _afc.S_IN, current)


def _afc_init(ccfg, *, initial_inertia=AFC_INITIAL_INERTIA) -> jnp.ndarray:
    """:func:`controllers.afc.reset` after the env wrote ``initial_inertia`` (3,) [kg m^2]
    to ``S_IN0``: PID cleared, IN = the initial IN, the estimate and the filter cleared."""
    return _inertia_row(_afc.STATE_SIZE, initial_inertia)


def _filtered_acceleration(ccfg, state, dt, theta_ddot):
    """:func:`controllers.afc.filtered_acceleration`: y_k = y_{k-1} + alpha (theta_ddot_k -
    y_{k-1}), alpha = 1 - exp(-2 pi f_c dt), y = the raw sample on the first call after a
    reset or with the filter off (f_c = 0)."""
    cutoff = ccfg[_afc.C_ACCEL_CUTOFF]
    y_prev = state[_afc.S_ACCEL : _afc.S_ACCEL + 3]
    alpha = -jnp.expm1(-2.0 * math.pi * cutoff * dt)
    on = (cutoff > 0.0) & (state[_afc.S_ACCEL_PRIMED] != 0.0)
    y = jnp.where(on, y_prev + alpha * (theta_ddot - y_prev), theta_ddot)
    state = _put(_put(state, _afc.S_ACCEL, y), _afc.S_ACCEL_PRIMED, 1.0)
    return y, state


def _afc_torque(ccfg, state, u, dt, theta_ddot, tau_prev):
    """:func:`controllers.afc.afc_torque` (Eq. 11, one-sample delay): tau_PID + tau_prev -
    IN y [Nm], the estimate tau_d* = tau_prev - IN y kept in the row."""
    y, state = _filtered_acceleration(ccfg, state, dt, theta_ddot)
    d = tau_prev - state[_afc.S_IN : _afc.S_IN + 3] * y
    return u + d, _put(state, _afc.S_DISTURBANCE, d)


def _afc_update(ccfg, state, t, measured, reference, position_error):
    """:func:`controllers.afc.update`: the PID torque plus the estimated disturbance."""
    theta, theta_dot, theta_ddot, tau_prev, _ = measured
    u, _, _, dt, state = _pid_terms(ccfg, state, t, theta, theta_dot, reference[0], reference[1])
    tau, state = _afc_torque(ccfg, state, u, dt, theta_ddot, tau_prev)
    return tau, state, _status(STATUS_OK)


AFC = JaxLaw("afc", _afc.STATE_SIZE, _afc_init, _afc_update)

# --- AFCAIL (controllers.afcail) ------------------------------------------------------------
# Every branch of the numba law is computed and selected with jnp.where (the mode, the goal
# measure and statistic are configuration values, possibly traced). The learning decisions
# (an interval's end, stop / restart against the goal, the per-sample learn test) are
# comparisons: piecewise constant, so no gradient flows through them (the goal measure
# they test is stop_gradient'ed); IN's update, the projection's clip and the torque are
# differentiable where the numba law is smooth.

AFCAIL_INITIAL_INERTIA = _ail.AFCAILConfig().initial_inertia
"""[kg m^2] IN at a reset by default: :class:`controllers.afcail.AFCAILConfig`'s (Section 4:
IN = [1 0.2 0.3])."""


def _safe_sqrt(x):
    """math.sqrt's values (0 at 0, NaN below 0 or at NaN) with a finite gradient: 0 where
    x <= 0 (sqrt's is infinite at 0), so a zero error, or an unselected branch, does not
    turn the gradient into NaN."""
    positive = x > 0.0
    return jnp.where(
        positive, jnp.sqrt(jnp.where(positive, x, 1.0)), jnp.where(x == 0.0, 0.0, jnp.nan)
    )


def _afcail_init(
    ccfg, *, initial_inertia=AFCAIL_INITIAL_INERTIA, inertia=None, updates=0.0
) -> jnp.ndarray:
    """:func:`controllers.afcail.reset` after the env wrote ``initial_inertia`` (3,)
    [kg m^2] to ``S_IN0``: AFC's row cleared, learning memory cleared, ``learning = 1``.

    Args:
        initial_inertia: IN at the start of the episode [kg m^2] (the env's
            ``initial_inertia``; with ``"random"`` the value the env drew).
        inertia: IN to start from instead [kg m^2]: the learned IN kept across episodes
            (``keep_learned_inertia=True``, after the first episode); ``None``: the initial.
        updates: the update counter ``S_UPDATES``, which the numba reset keeps (it counts
            since the law's construction; 0 on a fresh env).
    """
    row = _inertia_row(_ail.STATE_SIZE, initial_inertia, inertia)
    return _put(_put(row, _ail.S_LEARNING, 1.0), _ail.S_UPDATES, updates)


def _project(ccfg, inertia):
    """:func:`controllers.afcail._project`: IN (3,) clipped to [lo, hi] when bounded (NaN
    stays NaN); the status DIVERGED if it is not finite."""
    lo, hi = ccfg[_ail.C_LO], ccfg[_ail.C_HI]
    clipped = jnp.where(inertia < lo, lo, inertia)
    clipped = jnp.where(clipped > hi, hi, clipped)
    inertia = jnp.where(ccfg[_ail.C_HAS_BOUNDS] != 0.0, clipped, inertia)
    return inertia, jnp.where(jnp.all(jnp.isfinite(inertia)), STATUS_OK, STATUS_DIVERGED)


def _clear_memory(state):
    """:func:`controllers.afcail._clear_memory`: TE sum and previous TE, the error integral
    and the has-previous flag cleared."""
    for start, size in ((_ail.S_TE_SUM, 3), (_ail.S_TE_PREV, 3), (_ail.S_ERR_INT, 3)):
        state = _put(state, start, _zeros(size))
    return _put(state, _ail.S_HAS_PREV, 0.0)


def _learn_interval(ccfg, state, dt, e, measure):
    """:func:`controllers.afcail._learn_interval`: Eq. 13 over learning intervals
    (``mode="interval"``): accumulate the interval, and at its end stop (the goal statistic
    within ``goal``) or update IN by the RMS errors TE_k. Returns (state, status)."""
    elapsed = state[_ail.S_ELAPSED] + dt
    sq = state[_ail.S_SQ_ERROR : _ail.S_SQ_ERROR + 3] + e * e * dt
    m = jnp.where(dt > 0.0, measure, 0.0)
    peak = jnp.where(m > state[_ail.S_GOAL_PEAK], m, state[_ail.S_GOAL_PEAK])
    goal_sq = state[_ail.S_GOAL_SQ] + measure * measure * dt
    running = state
    for start, value in ((_ail.S_ELAPSED, elapsed), (_ail.S_SQ_ERROR, sq),
                         (_ail.S_GOAL_PEAK, peak), (_ail.S_GOAL_SQ, goal_sq)):  # fmt: skip
        running = _put(running, start, value)
    end = elapsed >= ccfg[_ail.C_INTERVAL] * (1.0 - 1e-9)
    span = jnp.where(end, elapsed, 1.0)  # > 0 where used: no 0/0 in an unused branch
    stat = jnp.where(ccfg[_ail.C_GOAL_STATISTIC] == 0.0, peak, _safe_sqrt(goal_sq / span))
    stop = stat <= ccfg[_ail.C_GOAL]
    # within the goal: learning stops, the memory is cleared
    stopped = _put(_clear_memory(running), _ail.S_LEARNING, 0.0)
    # outside it: IN_{k+1} = IN_k -/+ (phi TE_k + psi sum TE_j + Gamma (TE_k - TE_{k-1}))
    te = _safe_sqrt(sq / span)
    te_sum = running[_ail.S_TE_SUM : _ail.S_TE_SUM + 3] + te
    has_prev = running[_ail.S_HAS_PREV] != 0.0
    derivative = jnp.where(has_prev, te - running[_ail.S_TE_PREV : _ail.S_TE_PREV + 3], 0.0)
    step = ccfg[_ail.C_PHI] * te + ccfg[_ail.C_PSI] * te_sum + ccfg[_ail.C_GAMMA] * derivative
    inertia = running[_ail.S_IN : _ail.S_IN + 3]
    inertia = jnp.where(ccfg[_ail.C_DESCENT] != 0.0, inertia + -step, inertia + step)
    inertia, learned_status = _project(ccfg, inertia)
    learned = running
    for start, value in ((_ail.S_TE_SUM, te_sum), (_ail.S_TE_PREV, te), (_ail.S_HAS_PREV, 1.0),
                         (_ail.S_LEARNING, 1.0), (_ail.S_IN, inertia),
                         (_ail.S_UPDATES, running[_ail.S_UPDATES] + 1.0)):  # fmt: skip
        learned = _put(learned, start, value)
    ended = jnp.where(stop, stopped, learned)
    for start, size in ((_ail.S_ELAPSED, 1), (_ail.S_SQ_ERROR, 3), (_ail.S_GOAL_PEAK, 1),
                        (_ail.S_GOAL_SQ, 1)):  # fmt: skip
        ended = _put(ended, start, _zeros(size))
    status = jnp.where(end & ~stop, learned_status, STATUS_OK)
    return jnp.where(end, ended, running), status


def _learn_per_sample(ccfg, state, dt, e, r, measure):
    """:func:`controllers.afcail._learn_per_sample`: ``mode="literal"`` (Eq. 13 at every
    call on the signed error) and ``"continuous"`` (its rate x dt). Returns (state,
    status)."""
    err_int = state[_ail.S_ERR_INT : _ail.S_ERR_INT + 3] + e * dt
    learn = measure > ccfg[_ail.C_GOAL]
    state = _put(_put(state, _ail.S_ERR_INT, err_int), _ail.S_LEARNING, jnp.where(learn, 1.0, 0.0))
    step = ccfg[_ail.C_PHI] * e + ccfg[_ail.C_PSI] * err_int + ccfg[_ail.C_GAMMA] * r
    step = jnp.where(ccfg[_ail.C_MODE] == 2.0, step * dt, step)
    inertia, learned_status = _project(ccfg, state[_ail.S_IN : _ail.S_IN + 3] + step)
    learned = _put(_put(state, _ail.S_IN, inertia), _ail.S_UPDATES, state[_ail.S_UPDATES] + 1.0)
    # the first call after a reset has dt = 0: not a learning step in either mode
    go = learn & (dt > 0.0)
    return jnp.where(go, learned, state), jnp.where(go, learned_status, STATUS_OK)


def _afcail_update(ccfg, state, t, measured, reference, position_error):
    """:func:`controllers.afcail.update`: learn (Eq. 13) from this sample's error, then the
    AFC torque with the updated IN; status DIVERGED when the learned IN is not finite."""
    theta, theta_dot, theta_ddot, tau_prev, _ = measured
    u, e, r, dt, state = _pid_terms(ccfg, state, t, theta, theta_dot, reference[0], reference[1])
    joint_measure = jnp.max(jnp.abs(e)) / ccfg[_ail.C_JOINT_GOAL] * ccfg[_ail.C_GOAL]
    measure = jnp.where(ccfg[_ail.C_GOAL_MEASURE] == 1.0, joint_measure, position_error)
    # the goal measure only feeds the learning decisions (piecewise constant): no gradient.
    # Cut here, so that no cotangent reaches the env's position error sqrt(ex^2 + ey^2),
    # whose derivative is 0/0 at a zero error (the start pose is on the reference)
    measure = jax.lax.stop_gradient(measure)
    by_interval, status_interval = _learn_interval(ccfg, state, dt, e, measure)
    by_sample, status_sample = _learn_per_sample(ccfg, state, dt, e, r, measure)
    interval_mode = ccfg[_ail.C_MODE] == 0.0
    state = jnp.where(interval_mode, by_interval, by_sample)
    status = jnp.where(interval_mode, status_interval, status_sample)
    tau, state = _afc_torque(ccfg, state, u, dt, theta_ddot, tau_prev)
    return tau, state, _status(status)


AFCAIL = JaxLaw("afcail", _ail.STATE_SIZE, _afcail_init, _afcail_update)

# --- CTC (controllers.ctc) ------------------------------------------------------------------


def _ctc_init(ccfg) -> jnp.ndarray:
    """:func:`controllers.ctc.reset`: the diagnostics cleared (the law has no memory)."""
    return _zeros(_ctc.STATE_SIZE)


def _mass_bias(pk, theta, theta_dot, pose):
    """:func:`rrr3_gym._model.mass_bias` by :mod:`rrr3_gym.jax.dynamics` (the simulator's
    fast form): M (3, 3) [kg m^2], h = C theta_dot + G (3,) [Nm] and whether the model
    fails the simulator's health check (or M is not positive definite): STATUS_SINGULAR."""
    l1, l3 = pk[6], pk[8]
    s = tuple(f(theta[q]) * l1 for q in range(3) for f in (jnp.cos, jnp.sin))
    platform = (pose[0], pose[1], l3 * jnp.cos(pose[2]), l3 * jnp.sin(pose[2]))
    tm = _dynamics.terms(pk, s, platform, (theta_dot[0], theta_dot[1], theta_dot[2]))
    _, status = _dynamics.solve(tm, _zeros(3))  # its status: the health and M's sign
    m00, m01, m02, m11, m12, m22 = (tm["M"][q] for q in range(6))
    mass = jnp.stack([jnp.stack([m00, m01, m02]), jnp.stack([m01, m11, m12]),
                      jnp.stack([m02, m12, m22])])  # fmt: skip
    return mass, tm["h"], status == STATUS_SINGULAR


def _ctc_update(ccfg, state, t, measured, reference, position_error):
    """:func:`controllers.ctc.update`: tau = M^ (theta_ddot_d + K_d e_dot + K_p e) + h^ on
    the nominal model at ``C_MODEL``, evaluated at the measured joints and pose; zero
    torque, the row unchanged and STATUS_SINGULAR where the model is singular, DIVERGED if
    the torque is not finite."""
    theta, theta_dot, _, _, pose = measured
    theta_d, theta_dot_d, theta_ddot_d = reference
    mass, bias, singular = _mass_bias(ccfg[_ctc.C_MODEL :], theta, theta_dot, pose)
    v = (
        theta_ddot_d
        + ccfg[_ctc.C_KD] * (theta_dot_d - theta_dot)
        + ccfg[_ctc.C_KP] * wrap(theta_d - theta)
    )
    # the numba law's sums, term by term in its order (M00 v0 + M01 v1 + M02 v2 + h0)
    tau = mass[:, 0] * v[0] + mass[:, 1] * v[1] + mass[:, 2] * v[2] + bias
    new = _put(_put(state, _ctc.S_ACCEL, v), _ctc.S_TAU, tau)
    finite = jnp.all(jnp.isfinite(tau))
    status = jnp.where(singular, STATUS_SINGULAR, jnp.where(finite, STATUS_OK, STATUS_DIVERGED))
    return (
        jnp.where(singular, 0.0, tau),
        jnp.where(singular, state, new),
        _status(status),
    )


CTC = JaxLaw("ctc", _ctc.STATE_SIZE, _ctc_init, _ctc_update)

# --- ADRC (controllers.adrc) ----------------------------------------------------------------


def _adrc_init(ccfg) -> jnp.ndarray:
    """:func:`controllers.adrc.reset`: observer, last torque and clock cleared."""
    return _zeros(_adrc.STATE_SIZE)


def _observer_gains(omega_o, h):
    """:func:`controllers.adrc.observer_gains` (l1, l2, l3), each (..), for a step h > 0 [s]
    (the caller passes a safe h where the step is 0: the gains are then not used)."""
    beta = jnp.exp(-omega_o * h)
    one = 1.0 - beta
    return 1.0 - beta**3, 1.5 * one * one * (1.0 + beta) / h, one**3 / (h * h)


def _adrc_update(ccfg, state, t, measured, reference, position_error):
    """:func:`controllers.adrc.update`: the current discrete ESO per joint (predict under
    the held torque, correct by the wrapped angle innovation), then the PD law on its
    states, u = (K_p e^ + K_d e_dot^ + theta_ddot_d - f^) / b0; the observer starts at
    (theta, theta_dot, 0) on the first call; status DIVERGED if u or f^ is not finite."""
    theta, theta_dot, _, tau_prev, _ = measured
    theta_d, theta_dot_d, theta_ddot_d = reference
    kp, kd, wo = ccfg[_adrc.C_KP], ccfg[_adrc.C_KD], ccfg[_adrc.C_WO]
    b0 = ccfg[_adrc.C_B0 : _adrc.C_B0 + 3]
    first = state[_adrc.S_HAS_T] == 0.0
    h = jnp.where(first, 0.0, t - state[_adrc.S_T_PREV])
    stepping = h > 0.0
    l1, l2, l3 = _observer_gains(wo, jnp.where(stepping, h, 1.0))
    z = state[_adrc.S_Z : _adrc.S_Z + 9].reshape(3, 3)  # rows: joints; (theta^, rate^, f^)
    acc = z[:, 2] + b0 * tau_prev
    p0 = z[:, 0] + h * z[:, 1] + 0.5 * h * h * acc
    p1 = z[:, 1] + h * acc
    innovation = wrap(theta - p0)
    corrected = jnp.stack(
        [p0 + l1 * innovation, p1 + l2 * innovation, z[:, 2] + l3 * innovation], 1
    )
    started = jnp.stack([theta, theta_dot, jnp.zeros(3)], 1)
    z = jnp.where(first, started, jnp.where(stepping, corrected, z))
    u = (kp * wrap(theta_d - z[:, 0]) + kd * (theta_dot_d - z[:, 1]) + theta_ddot_d - z[:, 2]) / b0
    state = _put(state, _adrc.S_Z, z.reshape(-1))
    state = _put(_put(_put(state, _adrc.S_U, u), _adrc.S_T_PREV, t), _adrc.S_HAS_T, 1.0)
    finite = jnp.all(jnp.isfinite(u) & jnp.isfinite(z[:, 2]))
    return u, state, _status(jnp.where(finite, STATUS_OK, STATUS_DIVERGED))


ADRC = JaxLaw("adrc", _adrc.STATE_SIZE, _adrc_init, _adrc_update)

# --- the table ------------------------------------------------------------------------------

_BY_NAME = {law.name: law for law in (PID, AFC, AFCAIL, CTC, ADRC)}
LAWS: tuple[str, ...] = tuple(_BY_NAME)
"""The names :func:`get` knows, in the registry's order."""


def get(name: str) -> JaxLaw:
    """The JAX law ``name`` (one of :data:`LAWS`); InvalidInputError naming them otherwise."""
    if not isinstance(name, str) or name not in _BY_NAME:
        raise InvalidInputError(f"name must be one of {list(LAWS)}, got {name!r}")
    return _BY_NAME[name]
