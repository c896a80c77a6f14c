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

import jax.numpy as jnp

from controllers import pid as _pid
from rrr3_gym._kernels import STATUS_OK
from rrr3_gym.errors import InvalidInputError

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

# --- the table ------------------------------------------------------------------------------

_BY_NAME = {law.name: law for law in (PID,)}
LAWS: tuple[str, ...] = tuple(_BY_NAME)
"""The names :func:`get` knows, in the registry's order."""


def get(name: str) -> JaxLaw:
    """The JAX law ``name`` (one of :data:`LAWS`); InvalidInputError naming them otherwise."""
    if not isinstance(name, str) or name not in _BY_NAME:
        raise InvalidInputError(f"name must be one of {list(LAWS)}, got {name!r}")
    return _BY_NAME[name]
