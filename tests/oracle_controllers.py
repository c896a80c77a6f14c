"""Numpy reference implementations of PID, AFC and AFCAIL (test oracles).

The controllers of :mod:`controllers` are compiled laws (one per-robot ``update`` each, the
env's frame kernel calls the same functions); these are the readable, vectorized numpy
versions they replaced, kept here as an independent formulation to hold the compiled
laws to (as ``tests/reference_dynamics.py`` is for the physics): per robot arrays, numpy
masks instead of a row loop. ``tests/test_control_kernels.py`` compares them.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from controllers import AFCAILConfig, AFCConfig, PIDGains
from controllers._base import BatchedController  # shapes and masks only, no law
from rrr3_gym._jit import wrap_angle
from rrr3_gym.errors import DivergenceError, InvalidInputError

__all__ = ["PID", "AFC", "AFCAIL"]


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


class PID(BatchedController):
    """Joint-space PID on ``e = theta_d - theta`` (wrapped to [-pi, pi)) (oracle; see the compiled law)."""

    def __init__(self, gains: PIDGains | None = None, *, num_robots: int | None = None) -> None:
        super().__init__(num_robots)
        self.gains = PIDGains() if gains is None else gains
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
        pose=None,
    ) -> np.ndarray:
        """Oracle of the compiled law (``pose`` unused: none of these laws reads it)."""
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


class AFC(PID):
    """Oracle of the compiled law."""

    def __init__(
        self,
        gains: PIDGains | None = None,
        config: AFCConfig | None = None,
        *,
        num_robots: int | None = None,
        inertia=None,
    ) -> None:
        super().__init__(gains, num_robots=num_robots)
        self.config = AFCConfig() if config is None else config
        value = self.config.inertia if inertia is None else inertia
        self._inertia = np.array(np.broadcast_to(value, (self._n, 3)), dtype=np.float64)
        self._disturbance = np.zeros((self._n, 3))
        self._accel = np.zeros((self._n, 3))  # acceleration the estimate used [rad/s^2]
        self._primed = np.zeros(self._n, dtype=bool)  # a sample since the last reset

    @property
    def inertia(self) -> np.ndarray:
        """Current diagonal of IN [kg m^2], shape :attr:`shape`."""
        return self._out(self._inertia)

    def reset(self, mask=None) -> None:
        super().reset(mask)
        self._disturbance[self._mask(mask)] = 0.0
        self._primed[self._mask(mask)] = False

    def _command(self, m: Measurement) -> np.ndarray:
        tau_pid = super()._command(m)
        fc = self.config.accel_cutoff
        if fc is None:
            self._accel = m.theta_ddot.copy()
        else:
            # first-order low-pass, pole exp(-2 pi fc dt), started at the first sample
            pole = np.exp(-2.0 * np.pi * fc * m.dt)[:, None]
            smoothed = pole * self._accel + (1.0 - pole) * m.theta_ddot
            self._accel = np.where(self._primed[:, None], smoothed, m.theta_ddot)
        self._primed[:] = True
        self._disturbance = m.tau - self._inertia * self._accel  # Eq. 11, one-sample delay
        return tau_pid + self._disturbance

    def diagnostics(self) -> dict[str, np.ndarray]:
        """PID signals plus ``IN`` [kg m^2] and ``estimated_disturbance`` tau_d* [Nm]."""
        out = super().diagnostics()
        out["IN"] = self._out(self._inertia)
        out["estimated_disturbance"] = self._out(self._disturbance)
        out["filtered_acceleration"] = self._out(self._accel)
        return out


class AFCAIL(AFC):
    """Oracle of the compiled law."""

    def __init__(
        self,
        gains: PIDGains | None = None,
        config: AFCAILConfig | None = None,
        *,
        num_robots: int | None = None,
        initial_inertia=None,
        seed: int | None = None,
    ) -> None:
        config = AFCAILConfig() if config is None else config
        if isinstance(initial_inertia, str):  # "random": the same draw as controllers.AFCAIL
            n = 1 if num_robots is None else num_robots
            initial_inertia = np.random.default_rng(seed).uniform(*config.random_range, (n, 3))
            initial_inertia = initial_inertia[0] if num_robots is None else initial_inertia
        initial = config.initial_inertia if initial_inertia is None else initial_inertia
        super().__init__(gains, num_robots=num_robots, inertia=initial)
        self.config = config
        self.initial_inertia = self._out(self._inertia)
        self._initial = self._inertia.copy()
        self._learning = np.ones(self._n, dtype=bool)
        self._updates = np.zeros(self._n, dtype=np.int64)
        # interval accumulators (cleared at the end of each learning interval)
        self._elapsed = np.zeros(self._n)  # [s] time in the current interval
        self._sq_error = np.zeros((self._n, 3))  # sum e^2 dt [rad^2 s]
        self._goal_peak = np.zeros(self._n)  # max goal measure in the interval
        self._goal_sq = np.zeros(self._n)  # sum measure^2 dt
        # memory of Eq. 13's integral and derivative terms
        self._te_sum = np.zeros((self._n, 3))  # interval mode: sum_j TE_j [rad]
        self._te_prev = np.zeros((self._n, 3))
        self._has_prev = np.zeros(self._n, dtype=bool)
        self._error_integral = np.zeros((self._n, 3))  # literal: int e dt [rad s]

    # --- state ------------------------------------------------------------------------------

    @property
    def learning(self):
        """Whether IN is being learned (per robot; a bool for one robot)."""
        return self._out_robot(self._learning)

    @property
    def updates(self):
        """Number of IN updates since construction (interval mode: learning intervals k)."""
        return self._out_robot(self._updates)

    def reset(self, mask=None) -> None:
        """Oracle of the compiled law."""
        super().reset(mask)
        m = self._mask(mask)
        if not self.config.keep_learned_inertia:
            self._inertia[m] = self._initial[m]
        self._learning[m] = True
        self._clear_interval(m)
        self._clear_memory(m)

    def reset_learning(self, mask=None) -> None:
        """Forget the learned IN of the robots in ``mask``: back to the initial values."""
        m = self._mask(mask)
        self._inertia[m] = self._initial[m]
        self._clear_memory(m)

    def _clear_interval(self, m: np.ndarray) -> None:
        self._elapsed[m] = 0.0
        self._sq_error[m] = 0.0
        self._goal_peak[m] = 0.0
        self._goal_sq[m] = 0.0

    def _clear_memory(self, m: np.ndarray) -> None:
        """Integral/derivative memory of Eq. 13 (cleared when learning stops or restarts)."""
        self._te_sum[m] = 0.0
        self._te_prev[m] = 0.0
        self._has_prev[m] = False
        self._error_integral[m] = 0.0

    # --- the call ---------------------------------------------------------------------------

    def _command(self, m: Measurement) -> np.ndarray:
        """Learn (Eq. 13) from the error at this sample, then the AFC torque with the
        updated IN [Nm]."""
        measure = self._goal_measure(m.error, m.position_error)
        if self.config.mode == "interval":
            self._learn_interval(m.dt, m.error, measure)
        else:
            self._learn_per_sample(m.dt, m.error, m.rate_error, measure)
        return super()._command(m)

    def _goal_measure(self, error: np.ndarray, position_error) -> np.ndarray:
        """(n,) error compared with the goal, in the goal's unit (m, or rad)."""
        if self.config.goal_measure == "joint":
            return np.max(np.abs(error), axis=1) / self.config.joint_goal * self.config.goal
        if position_error is None:
            raise InvalidInputError(
                "position_error is required with goal_measure='position': pass the measured "
                "Cartesian position error [m] (shape () or (N,)), or use "
                "AFCAILConfig(goal_measure='joint')"
            )
        pe = self._per_robot("position_error", position_error, "m")
        if np.any(pe < 0.0):
            raise InvalidInputError(f"position_error must be >= 0 [m], got {pe.tolist()}")
        return pe

    def _learn_interval(self, dt: np.ndarray, error: np.ndarray, measure: np.ndarray) -> None:
        cfg = self.config
        self._elapsed += dt
        self._sq_error += error**2 * dt[:, None]
        self._goal_peak = np.maximum(self._goal_peak, np.where(dt > 0.0, measure, 0.0))
        self._goal_sq += measure**2 * dt
        closing = self._elapsed >= cfg.interval * (1.0 - 1e-9)
        if not np.any(closing):
            return
        elapsed = self._elapsed[closing]
        te = np.sqrt(self._sq_error[closing] / elapsed[:, None])  # TE_k [rad]
        if cfg.goal_statistic == "peak":
            stat = self._goal_peak[closing]
        else:
            stat = np.sqrt(self._goal_sq[closing] / elapsed)
        within = stat <= cfg.goal
        idx = np.flatnonzero(closing)
        stop, learn = idx[within], idx[~within]
        self._learning[stop] = False
        self._clear_memory(stop)
        if learn.size:
            te_learn = te[~within]
            self._te_sum[learn] += te_learn
            derivative = np.where(self._has_prev[learn, None], te_learn - self._te_prev[learn], 0.0)
            step = cfg.phi * te_learn + cfg.psi * self._te_sum[learn] + cfg.gamma * derivative
            self._inertia[learn] += -step if cfg.descent else step
            self._te_prev[learn] = te_learn
            self._has_prev[learn] = True
            self._learning[learn] = True
            self._updates[learn] += 1
            self._project(learn)
        self._clear_interval(closing)

    def _learn_per_sample(self, dt, error, rate_error, measure) -> None:
        """``mode="literal"``: IN += phi e + psi int e dt + Gamma de/dt at every call (Eq. 13
        as printed, k = sample); ``"continuous"``: the same rate times dt."""
        cfg = self.config
        self._error_integral += error * dt[:, None]
        learn = measure > cfg.goal
        self._learning = learn
        step = cfg.phi * error + cfg.psi * self._error_integral + cfg.gamma * rate_error
        if cfg.mode == "continuous":
            step = step * dt[:, None]
        # The first call after a reset has dt = 0; it is not a learning step in either mode.
        active = learn & (dt > 0.0)
        self._inertia[active] += step[active]
        self._updates[active] += 1
        self._project(np.flatnonzero(active))

    def _project(self, idx: np.ndarray) -> None:
        if self.config.inertia_bounds is not None and idx.size:
            lo, hi = self.config.inertia_bounds
            self._inertia[idx] = np.clip(self._inertia[idx], lo, hi)
        if not np.all(np.isfinite(self._inertia[idx])):
            raise DivergenceError(
                "the learned IN became non-finite; the learning law diverged "
                f"(mode={self.config.mode!r}): IN = {self._inertia[idx].tolist()}"
            )

    def diagnostics(self) -> dict[str, np.ndarray]:
        """AFC signals plus ``learning`` (bool) and ``learning_updates`` (count)."""
        out = super().diagnostics()
        out["learning"] = self._out_robot(self._learning)
        out["learning_updates"] = self._out_robot(self._updates)
        return out
