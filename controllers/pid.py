"""Independent joint PID (paper, Section 3.1 and Fig. 3; gains of Section 4)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from controllers._base import BatchedController, check_positive_finite
from rrr3_gym.closed_loop import wrap_angle

__all__ = ["PIDGains", "PID", "Measurement"]


class Measurement(NamedTuple):
    """One validated sample, every array (n, 3) per robot (see :meth:`PID.__call__`)."""

    dt: np.ndarray
    """(n,) time since the robot's previous sample [s] (0 on the first after a reset)."""
    error: np.ndarray
    """theta_d - theta, wrapped to [-pi, pi) [rad]."""
    rate_error: np.ndarray
    """theta_dot_d - theta_dot [rad/s]."""
    theta_ddot: np.ndarray
    """measured joint acceleration [rad/s^2]."""
    tau: np.ndarray
    """torque applied during the previous sample [Nm]."""
    theta_ddot_d: np.ndarray
    """reference joint acceleration [rad/s^2]."""
    position_error: object
    """as given by the caller (None, a number or (n,)) [m]."""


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


class PID(BatchedController):
    """Joint-space PID on ``e = theta_d - theta`` (wrapped to [-pi, pi))::

        tau_PID = Kp e + Ki int_0^t e dt + Kd (theta_dot_d - theta_dot)      [Nm]

    The derivative uses the measured velocity error (no differentiation of a sampled signal);
    the integral is the rectangle rule over the times of successive calls (nothing is added on
    the first call after a reset).

    Args:
        gains: :class:`PIDGains` (paper's values by default).
        num_robots: ``None`` for one robot (arrays ``(3,)``), or ``N`` for a batch
            (``(N, 3)``; ``(3,)`` inputs are broadcast).

    Calling it: ``pid(t, theta, theta_dot, theta_ddot, tau, theta_d, theta_dot_d,
    theta_ddot_d)`` -> joint torques [Nm]. Every controller of this package takes the same
    measurement (time [s], joint angles [rad], rates [rad/s], measured acceleration
    [rad/s^2], last applied torque [Nm], and the joint reference); PID ignores the measured
    acceleration, the applied torque and the reference acceleration.
    """

    def __init__(self, gains: PIDGains | None = None, *, num_robots: int | None = None) -> None:
        super().__init__(num_robots)
        if gains is None:
            gains = PIDGains()
        if not isinstance(gains, PIDGains):
            raise TypeError(f"gains must be a PIDGains, got {type(gains).__name__}")
        self.gains = gains
        self._integral = np.zeros((self._n, 3))  # int e dt [rad s]
        self._tau = np.zeros((self._n, 3))

    def reset(self, mask=None) -> None:
        """Clear the integral of the robots in ``mask`` (default: all)."""
        m = self._mask(mask)
        self._integral[m] = 0.0
        self._tau[m] = 0.0
        self._reset_time(m)

    def __call__(
        self,
        t,
        theta,
        theta_dot,
        theta_ddot,
        tau,
        theta_d,
        theta_dot_d,
        theta_ddot_d,
        *,
        position_error=None,
    ) -> np.ndarray:
        """Joint torques [Nm], shape :attr:`shape`, for the measurement at time ``t`` [s].

        Args (each ``(3,)``, or ``(N, 3)`` for a batch; ``t`` a number or ``(N,)``):
            theta, theta_dot: joint angles [rad] and rates [rad/s].
            theta_ddot: joint accelerations measured under ``tau`` [rad/s^2].
            tau: the torque applied during the previous sample [Nm] (zeros at first).
            theta_d, theta_dot_d, theta_ddot_d: joint reference [rad, rad/s, rad/s^2].
            position_error: Cartesian position error [m] (``()`` or ``(N,)``), used by
                AFCAIL's stopping criterion; accepted and ignored by PID and AFC.
        """
        error = self._joint("theta_d", theta_d, "rad") - self._joint("theta", theta, "rad")
        m = Measurement(
            dt=self._time_step(t),
            # A reference from inverse kinematics lives in (-pi, pi], a motor angle is
            # continuous: the error is wrapped to [-pi, pi).
            error=wrap_angle(error),
            rate_error=self._joint("theta_dot_d", theta_dot_d, "rad/s")
            - self._joint("theta_dot", theta_dot, "rad/s"),
            theta_ddot=self._joint("theta_ddot", theta_ddot, "rad/s^2"),
            tau=self._joint("tau", tau, "Nm"),
            theta_ddot_d=self._joint("theta_ddot_d", theta_ddot_d, "rad/s^2"),
            position_error=position_error,
        )
        return self._out(self._command(m))

    def _command(self, m: Measurement) -> np.ndarray:
        """tau_PID (n, 3) [Nm]; advances the integral."""
        self._integral += m.error * m.dt[:, None]
        g = self.gains
        self._tau = g.kp * m.error + g.ki * self._integral + g.kd * m.rate_error
        return self._tau

    def diagnostics(self) -> dict[str, np.ndarray]:
        """Internal signals to record: ``tau_pid`` [Nm] and ``pid_integral`` [rad s]."""
        return {"tau_pid": self._out(self._tau), "pid_integral": self._out(self._integral)}
