"""Computed-torque control (inverse dynamics in joint space) on a nominal model of the robot.

The law (e.g. Spong, Hutchinson & Vidyasagar, *Robot Modeling and Control*, Sec. 9.3;
Siciliano et al., *Robotics*, Sec. 8.5.2), with the model terms of the paper's Eqs. 5-8::

    v   = theta_ddot_d + K_d e_dot + K_p e,    e = wrap(theta_d - theta), e_dot = theta_dot_d - theta_dot
    tau = M^(theta) v + C^(theta, theta_dot) theta_dot + G^(theta)                          [Nm]

``M^``, ``C^``, ``G^`` are the joint-space NOC dynamics (Eqs. 5-8) of a *nominal*
:class:`~rrr3_gym.params.RRR3Params`, evaluated at the measured joints and the measured
platform pose (the pose picks the assembly mode of the closed chain; the env passes the
forward kinematics of the measured joints). With the exact model (nominal = the simulated
robot) the closed loop is ``M (theta_ddot - v) = d``: without a disturbance ``d`` every
joint error obeys the designed linear second-order system::

    e_ddot + 2 zeta omega_n e_dot + omega_n^2 e = 0,   K_p = omega_n^2,  K_d = 2 zeta omega_n

decoupled, whatever the configuration. What is left is the 1 ms zero-order hold: the torque
computed at ``t_k`` is held over ``[t_k, t_k + dt]`` while ``M`` and ``C theta_dot`` move,
an error of order ``dt`` (``tests/test_ctc.py`` halves ``dt`` and sees it halve). A
disturbance ``d`` is *not* rejected: it leaves ``e ~ M^-1 d / omega_n^2`` (there is no
integral action; AFC and ADRC estimate ``d``, CTC trusts its model), and a wrong nominal
model acts as one more disturbance, ``(M - M^) v + (C - C^) theta_dot``.

Default gains (:class:`CTCConfig`): ``omega_n = 20 rad/s``, ``zeta = 1`` (critically
damped: the fastest decay without overshoot). Why 20 rad/s: it is about twice the paper's
PID stiffness frequency ``sqrt(K_p,PID / M_jj) = sqrt(100 / 0.95) ~ 10 rad/s`` (``M_jj``
the diagonal of ``M`` at the start of the paper's path) and well inside the 1 ms loop
(``omega_n dt = 0.02``: the hold's phase lag ``omega_n dt / 2`` at ``omega_n`` is 0.01
rad); in torque terms ``M_jj K_p ~ 380 Nm/rad`` and ``M_jj K_d ~ 38 Nm s/rad``, about
the PID's ``K_d = 40 Nm s/rad``. A higher ``omega_n`` tracks a disturbance
better (``e ~ 1/omega_n^2``) at the price of larger torques and, with realistic
sensors (:mod:`rrr3_gym.realism`), more noise in the torque.

Layout: configuration ``[K_p, K_d, model.packed()]`` (offsets ``C_*``; the model at
``C_MODEL``), per-robot state ``S_*`` (the last ``v`` and ``tau``, for diagnostics only:
the law is memoryless). The model is :func:`rrr3_gym._model.mass_bias`: the simulator's
own fast form in scalars, read in place from the configuration (nothing allocated). Its cost
(``scripts/benchmark.py``, N = 256 on one core): 11.7 us per robot and env step (10 physics
steps) against 9.9 us with AFCAIL and 10.0 us with ADRC as the base; the readable,
allocating form (:func:`rrr3_gym._kernels.dynamics_one`) took 36 us.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np
from numba import njit

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from controllers._base import CompiledController, check_positive_finite
from rrr3_gym._jit import JIT, wrap
from rrr3_gym._kernels import (
    FK_MAX_JUMP,
    STATUS_DIVERGED,
    STATUS_OK,
    fk_newton,
)
from rrr3_gym._layout import offsets
from rrr3_gym._model import mass_bias
from rrr3_gym.errors import InvalidParameterError
from rrr3_gym.params import RRR3Params
from rrr3_gym.simulator import STATUS_ERRORS

__all__ = ["CTCConfig", "CTC", "model_of", "pack", "reset", "update"]

MODEL_SIZE = RRR3Params().packed().size
"""Length of :meth:`RRR3Params.packed` (the nominal model in the configuration vector)."""

C_KP, C_KD, C_MODEL, CFG_SIZE = offsets(kp=1, kd=1, model=MODEL_SIZE)
S_ACCEL, S_TAU, STATE_SIZE = offsets(acceleration=3, torque=3)


@dataclass(frozen=True)
class CTCConfig:
    """Gains of the computed-torque law by the designed error dynamics (module docstring)::

    e_ddot + 2 zeta omega_n e_dot + omega_n^2 e = 0:  K_p = omega_n^2, K_d = 2 zeta omega_n
    """

    natural_frequency: float = 20.0
    """omega_n [rad/s] of every joint's error dynamics (default: twice the paper's PID
    stiffness frequency, ``omega_n dt = 0.02`` at the 1 ms loop; module docstring)."""
    damping_ratio: float = 1.0
    """zeta [-] of the error dynamics (default 1: critically damped, no overshoot)."""
    nominal: RRR3Params | None = None
    """The model M^, C^, G^ (an :class:`RRR3Params`). ``None``: the robot the law is
    packed for (:func:`pack`'s ``nominal``: the env's simulated robot; the paper's robot for
    the :class:`CTC` object). Another one studies model error."""

    def __post_init__(self) -> None:
        object.__setattr__(
            self,
            "natural_frequency",
            check_positive_finite("natural_frequency", self.natural_frequency, "rad/s"),
        )
        object.__setattr__(
            self, "damping_ratio", check_positive_finite("damping_ratio", self.damping_ratio, "-")
        )
        if self.nominal is not None and not isinstance(self.nominal, RRR3Params):
            raise InvalidParameterError(
                f"nominal must be an RRR3Params or None (the simulated robot), "
                f"got {type(self.nominal).__name__}"
            )

    @property
    def kp(self) -> float:
        """K_p = omega_n^2 [1/s^2] (acceleration per rad of error)."""
        return self.natural_frequency**2

    @property
    def kd(self) -> float:
        """K_d = 2 zeta omega_n [1/s] (acceleration per rad/s of rate error)."""
        return 2.0 * self.damping_ratio * self.natural_frequency


def model_of(config: CTCConfig, nominal: RRR3Params | None = None) -> RRR3Params:
    """The model the law uses: ``config.nominal`` if set, else ``nominal`` (the robot it is
    packed for), else the paper's robot."""
    if config.nominal is not None:
        return config.nominal
    if nominal is None:
        return RRR3Params()
    if not isinstance(nominal, RRR3Params):
        raise InvalidParameterError(
            f"nominal must be an RRR3Params or None, got {type(nominal).__name__}"
        )
    return nominal


def pack(config: CTCConfig, nominal: RRR3Params | None = None) -> np.ndarray:
    """The float64 configuration vector ``[K_p, K_d, model.packed()]`` (``CFG_SIZE``), the
    model by :func:`model_of` (``nominal``: the simulated robot, used unless the config
    names its own)."""
    if not isinstance(config, CTCConfig):
        raise InvalidParameterError(f"config must be a CTCConfig, got {type(config).__name__}")
    cfg = np.empty(CFG_SIZE)
    cfg[C_KP], cfg[C_KD] = config.kp, config.kd
    cfg[C_MODEL:] = model_of(config, nominal).packed()
    return cfg


def reset(state: np.ndarray, mask: np.ndarray, config: CTCConfig) -> None:
    """Per-episode reset of the rows in ``mask``: the diagnostics are cleared (the law
    itself has no memory)."""
    state[mask] = 0.0


@njit(**JIT)
def update(cfg, st, i, t, measured, reference, position_error):
    """Computed torque (module docstring) of robot ``i`` -> (tau0, tau1, tau2, status).

    Reads the measured ``theta`` [rad], ``theta_dot`` [rad/s], ``pose`` (x, y, phi)
    [m, m, rad] and the reference; ``t``, ``theta_ddot``, ``tau_prev`` and
    ``position_error`` are not used (no memory, no acceleration feedback). The model is
    :func:`rrr3_gym._model.mass_bias` on the nominal parameters at ``C_MODEL`` (scalars:
    nothing is allocated). Status ``STATUS_SINGULAR`` (zero torque) if the nominal model
    fails the simulator's health check at the pose (near a singularity, where the plant
    stops too), ``STATUS_DIVERGED`` if the torque is not finite.
    """
    theta, theta_dot, theta_ddot, tau_prev, pose = measured
    theta_d, theta_dot_d, theta_ddot_d = reference
    M00, M01, M02, M11, M12, M22, h0, h1, h2, model_status = mass_bias(
        cfg, C_MODEL, theta, theta_dot, pose
    )
    if model_status != STATUS_OK:
        return 0.0, 0.0, 0.0, model_status
    kp, kd = cfg[C_KP], cfg[C_KD]
    v0 = theta_ddot_d[0] + kd * (theta_dot_d[0] - theta_dot[0]) + kp * wrap(theta_d[0] - theta[0])
    v1 = theta_ddot_d[1] + kd * (theta_dot_d[1] - theta_dot[1]) + kp * wrap(theta_d[1] - theta[1])
    v2 = theta_ddot_d[2] + kd * (theta_dot_d[2] - theta_dot[2]) + kp * wrap(theta_d[2] - theta[2])
    tau0 = M00 * v0 + M01 * v1 + M02 * v2 + h0
    tau1 = M01 * v0 + M11 * v1 + M12 * v2 + h1
    tau2 = M02 * v0 + M12 * v1 + M22 * v2 + h2
    st[i, S_ACCEL], st[i, S_ACCEL + 1], st[i, S_ACCEL + 2] = v0, v1, v2
    st[i, S_TAU], st[i, S_TAU + 1], st[i, S_TAU + 2] = tau0, tau1, tau2
    finite = math.isfinite(tau0) and math.isfinite(tau1) and math.isfinite(tau2)
    return tau0, tau1, tau2, STATUS_OK if finite else STATUS_DIVERGED


@njit(**JIT)
def _track_pose(pk, th, guess, max_jump, pose, status):
    """Forward kinematics of every row of ``th`` (N, 3) by Newton's method from ``guess``
    (N, 3) (the previous pose: the assembly mode the robot is in) into ``pose``, a converged
    pose farther than ``max_jump[i]`` from the guess being an assembly-mode jump."""
    for i in range(th.shape[0]):
        status[i] = fk_newton(pk, th[i], guess[i], pose[i], max_jump[i])


class CTC(CompiledController):
    """Computed-torque control (module docstring) of ``num_robots`` robots.

    Args:
        config: :class:`CTCConfig` (``omega_n = 20 rad/s``, ``zeta = 1`` and the paper's
            robot as the model by default; ``CTCConfig(nominal=...)`` for model error).
        num_robots: ``None`` for one robot (arrays ``(3,)``), or ``N`` for a batch.
        assembly_guess: platform pose (x, y, phi) [m, m, rad] near which the assembly mode
            is sought (Newton's method from it) on the first call after a reset when the
            caller passes no ``pose`` (default: the start of the paper's path, (0.5, 0.3,
            -pi/2)). The same joint angles admit several platform poses (at the paper's
            start, a second one 10 mm away with phi = 0.40 rad), so the robot's working mode
            must be known; later calls follow the previous pose (a jump of more than
            ``FK_MAX_JUMP`` raises AssemblyModeError).

    Calling it: ``ctc(t, theta, theta_dot, theta_ddot, tau_applied, theta_d, theta_dot_d,
    theta_ddot_d, position_error=None, pose=None)`` -> joint torques [Nm]
    (:meth:`CompiledController.__call__`). ``pose`` (``(3,)`` or ``(N, 3)``) is the measured
    platform pose (the env and ``run_closed_loop`` pass it); when it is ``None`` it is the
    forward kinematics of the measured ``theta`` on the nominal geometry.
    """

    law = None  # set below (this module)

    def __init__(
        self,
        config: CTCConfig | None = None,
        *,
        num_robots: int | None = None,
        assembly_guess=(0.5, 0.3, -math.pi / 2),
    ) -> None:
        super().__init__(num_robots)
        self.config = CTCConfig() if config is None else config
        self._config = self.config
        self._cfg = pack(self.config)
        self.nominal = model_of(self.config)
        guess = np.asarray(assembly_guess, dtype=np.float64)
        if guess.shape != (3,) or not np.all(np.isfinite(guess)):
            raise InvalidParameterError(
                f"assembly_guess must be a finite pose (x, y, phi) [m, m, rad], "
                f"got {assembly_guess!r}"
            )
        self.assembly_guess = guess
        self._init_state()
        self._pose = np.zeros((self._n, 3))  # last measured pose: the FK guess
        self._has_pose = np.zeros(self._n, dtype=bool)

    def reset(self, mask=None) -> None:
        """Start new episodes for the robots in ``mask`` (default: all)."""
        super().reset(mask)
        self._has_pose[self._mask(mask)] = False

    def _measured_pose(self, theta, pose) -> np.ndarray:
        if pose is not None:
            ps = self._joint("pose", pose, "m, m, rad")
        else:
            theta = self._joint("theta", theta, "rad")
            # first call of an episode: Newton from the assembly guess, any distance away
            first = ~self._has_pose
            self._pose[first] = self.assembly_guess
            max_jump = np.where(first, np.inf, FK_MAX_JUMP)
            ps = np.empty((self._n, 3))
            status = np.zeros(self._n, dtype=np.int64)
            _track_pose(self._cfg[C_MODEL:], np.ascontiguousarray(theta), self._pose, max_jump,
                        ps, status)  # fmt: skip
            bad = np.flatnonzero(status != STATUS_OK)
            if bad.size:
                i = int(bad[0])
                raise STATUS_ERRORS[int(status[i])](
                    f"{type(self).__name__}: forward kinematics of the measured theta failed "
                    f"for robot {i} (status {status[i]})"
                )
        self._pose[:] = ps
        self._has_pose[:] = True
        return ps

    def __call__(self, t, theta, theta_dot, theta_ddot, tau, theta_d, theta_dot_d, theta_ddot_d,
                 *, position_error=None, pose=None) -> np.ndarray:  # fmt: skip
        """Joint torques [Nm], shape :attr:`shape` (arguments as
        :meth:`CompiledController.__call__`; ``pose`` the measured platform pose [m, m, rad]
        or ``None``: forward kinematics of ``theta``)."""
        return super().__call__(
            t, theta, theta_dot, theta_ddot, tau, theta_d, theta_dot_d, theta_ddot_d,
            position_error=position_error, pose=self._out(self._measured_pose(theta, pose)),
        )  # fmt: skip

    def diagnostics(self) -> dict[str, np.ndarray]:
        """``ctc_acceleration`` (the commanded v [rad/s^2]) and ``ctc_pose`` (the pose the
        model was evaluated at [m, m, rad]) of the last call."""
        return {
            "ctc_acceleration": self._out(self._state[:, S_ACCEL : S_ACCEL + 3]),
            "ctc_pose": self._out(self._pose),
        }


CTC.law = sys.modules[__name__]
