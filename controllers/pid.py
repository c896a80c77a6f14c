"""Independent joint PID (paper, Section 3.1 and Fig. 3; gains of Section 4).

The law, per joint, on ``e = theta_d - theta`` wrapped to [-pi, pi) (a reference from
inverse kinematics lives in (-pi, pi], a motor angle is continuous)::

    tau_PID = Kp e + Ki int_0^t e dt + Kd (theta_dot_d - theta_dot)      [Nm]

The derivative uses the measured velocity error (no differentiation of a sampled signal);
the integral is the rectangle rule over the times of successive calls, ``I += e dt`` with
``dt`` the time since the previous call (0 on the first call after a reset: nothing is
added then).

This module is the law once (the contract of :mod:`controllers._base`): :class:`PIDGains`,
the state layout ``S_*``, :func:`pack`, :func:`reset`, the compiled :func:`update` (used by
the env's frame kernel and by the batched :class:`PID`), and :func:`pid_terms`, the part
AFC and AFCAIL build on.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np
from numba import njit

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from controllers._base import CompiledController, check_positive_finite
from rrr3_gym._jit import JIT, wrap
from rrr3_gym._kernels import STATUS_OK
from rrr3_gym._layout import offsets

__all__ = ["PIDGains", "PID", "pack", "reset", "update", "pid_terms"]


@dataclass(frozen=True)
class PIDGains:
    """Gains of the three independent joint PID loops, torque out (paper, Section 4)."""

    kp: float = 100.0
    """Proportional gain [Nm/rad] (Section 4: Kp = 100)."""
    ki: float = 20.0
    """Integral gain [Nm/(rad s)] (Section 4: Ki = 20)."""
    kd: float = 40.0
    """Derivative gain [Nm s/rad] (Section 4: Kd = 40)."""

    def __post_init__(self) -> None:
        for name, unit in (("kp", "Nm/rad"), ("ki", "Nm/(rad s)"), ("kd", "Nm s/rad")):
            object.__setattr__(
                self, name, check_positive_finite(name, getattr(self, name), unit, allow_zero=True)
            )


# --- layouts ------------------------------------------------------------------------------------
C_KP, C_KI, C_KD, CFG_SIZE = offsets(kp=1, ki=1, kd=1)
"""Configuration: the gains [Nm/rad, Nm/(rad s), Nm s/rad]."""
S_INTEGRAL, S_T_PREV, S_HAS_T, S_TAU_PID, STATE_SIZE = offsets(
    integral=3,  # int e dt [rad s]
    t_prev=1,  # time of the previous call [s]
    has_t=1,  # 1 once called since the last reset
    tau_pid=3,  # last PID torque [Nm]
)

INTEGRAL_SCALE = 0.01
"""[rad s] scale of the integral in the env's observation."""
OBSERVATION = (("pid_integral", S_INTEGRAL, 3, INTEGRAL_SCALE, "rad s"),)
"""The env's observation entries of this law (after the 23 base entries)."""
ENV_OPTIONS = {"pid_gains": PIDGains}
"""The env keyword of this law's configuration."""


def pack(config: PIDGains, nominal=None) -> np.ndarray:
    """The configuration vector (``C_*``) of ``config``; PID needs no model (``nominal``)."""
    cfg = np.zeros(CFG_SIZE)
    cfg[C_KP], cfg[C_KI], cfg[C_KD] = config.kp, config.ki, config.kd
    return cfg


def reset(state: np.ndarray, mask: np.ndarray, config=None) -> None:
    """Per-episode reset of the rows in ``mask``: integral, clock and last torque cleared."""
    state[mask, :STATE_SIZE] = 0.0


@njit(**JIT, inline="always")  # no call, no array refcounts per robot step
def pid_terms(cfg, st, i, t, theta, theta_dot, theta_d, theta_dot_d):
    """Advance robot i's clock and integral; returns ``(u, e, r, dt)``: the PID torque u
    [Nm], the wrapped joint error e [rad], the rate error r [rad/s] (3-tuples) and the time
    since the previous call dt [s]. Used at the start of every state row (S_* offsets)."""
    dt = t - st[i, S_T_PREV] if st[i, S_HAS_T] != 0.0 else 0.0
    st[i, S_T_PREV] = t
    st[i, S_HAS_T] = 1.0
    e = (wrap(theta_d[0] - theta[0]), wrap(theta_d[1] - theta[1]), wrap(theta_d[2] - theta[2]))
    r = (theta_dot_d[0] - theta_dot[0], theta_dot_d[1] - theta_dot[1],
         theta_dot_d[2] - theta_dot[2])  # fmt: skip
    st[i, S_INTEGRAL + 0] += e[0] * dt
    st[i, S_INTEGRAL + 1] += e[1] * dt
    st[i, S_INTEGRAL + 2] += e[2] * dt
    kp, ki, kd = cfg[C_KP], cfg[C_KI], cfg[C_KD]
    u0 = kp * e[0] + ki * st[i, S_INTEGRAL + 0] + kd * r[0]
    u1 = kp * e[1] + ki * st[i, S_INTEGRAL + 1] + kd * r[1]
    u2 = kp * e[2] + ki * st[i, S_INTEGRAL + 2] + kd * r[2]
    st[i, S_TAU_PID + 0] = u0
    st[i, S_TAU_PID + 1] = u1
    st[i, S_TAU_PID + 2] = u2
    return (u0, u1, u2), e, r, dt


@njit(**JIT)
def update(cfg, st, i, t, measured, reference, position_error):
    """The PID torque of robot i at time t [s] (module docstring; the contract's update)."""
    theta, theta_dot, theta_ddot, tau_prev, pose = measured
    theta_d, theta_dot_d, theta_ddot_d = reference
    u, _, _, _ = pid_terms(cfg, st, i, t, theta, theta_dot, theta_d, theta_dot_d)
    return u[0], u[1], u[2], STATUS_OK


class PID(CompiledController):
    """Joint-space PID (module docstring), batched.

    Args:
        gains: :class:`PIDGains` (paper's values by default).
        num_robots: ``None`` for one robot (arrays ``(3,)``), or ``N`` for a batch
            (``(N, 3)``; ``(3,)`` inputs are broadcast).

    Calling it: ``pid(t, theta, theta_dot, theta_ddot, tau, theta_d, theta_dot_d,
    theta_ddot_d)`` -> joint torques [Nm] (:meth:`CompiledController.__call__`). Every
    controller of this package takes the same measurement; PID ignores the measured
    acceleration, the applied torque, the reference acceleration and the pose.
    """

    law = None  # set below (this module)

    def __init__(self, gains: PIDGains | None = None, *, num_robots: int | None = None) -> None:
        super().__init__(num_robots)
        if gains is None:
            gains = PIDGains()
        if not isinstance(gains, PIDGains):
            raise TypeError(f"gains must be a PIDGains, got {type(gains).__name__}")
        self.gains = gains
        self._config = gains
        self._cfg = pack(gains)
        self._init_state()

    def diagnostics(self) -> dict[str, np.ndarray]:
        """Internal signals to record: ``tau_pid`` [Nm] and ``pid_integral`` [rad s]."""
        return {
            "tau_pid": self._out(self._state[:, S_TAU_PID : S_TAU_PID + 3]),
            "pid_integral": self._out(self._state[:, S_INTEGRAL : S_INTEGRAL + 3]),
        }


PID.law = sys.modules[__name__]
