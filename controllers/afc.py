"""Active Force Control in series with the joint PID (paper, Section 3.1, Eqs. 9-11, Fig. 4).

The AFC loop estimates the disturbance from the *measured* applied torque and the *measured*
joint acceleration (Eq. 11), with a diagonal estimated inertia ``IN`` [kg m^2]::

    tau_d*  = tau - IN theta_ddot                                   (Eq. 11)
    tau_cmd = tau_PID + tau_d*                                      (Fig. 4: in series)

Choices the paper leaves open, made here and kept visible:

- **The PID output is a torque** [Nm] (the paper gives the PID gains in Nm, Section 4), added to the
  estimated disturbance; it is not an acceleration command scaled by ``IN``.
- **The algebraic loop is broken by a one-sample delay.** ``tau_d*`` at sample ``k`` uses the
  torque applied during the previous sample, ``tau_{k-1}``, and the acceleration measured at
  ``t_k`` *before* the new command acts (the accelerometer reading produced by
  ``tau_{k-1}`` and the disturbance at ``t_k``). So ``tau_k = tau_PID,k + tau_{k-1} -
  IN theta_ddot_k``: per sample, the loop integrates ``tau_PID - IN theta_ddot``. With
  ``theta_ddot = M^-1 (tau + d - C theta_dot)`` this is the iteration
  ``tau_k = (I - IN M^-1) tau_{k-1} + ...``, which converges only if the spectral radius
  ``rho(I - IN M^-1) < 1`` (:func:`loop_spectral_radius`); at its fixed point
  ``M^-1 (tau + d - C theta_dot) = IN^-1 tau_PID``, i.e. the disturbance and the Coriolis
  torques are cancelled and the PID sees a plant of inertia ``IN``. A smaller ``IN``
  therefore tracks better (the PID's effective gains grow like 1/IN) until the loop gets
  too slow to cancel (and start-up torques grow); ``IN`` above about ``2 lambda_min(M)``
  diverges.
- **An optional low-pass on the measured acceleration** (``accel_cutoff`` [Hz], default
  ``None``: off, the estimate uses the raw theta_ddot bit for bit), as real AFC
  implementations filter a noisy accelerometer: the estimate becomes ``tau_d* = tau_{k-1} -
  IN y_k`` with y the filtered acceleration (:func:`filtered_acceleration`).
- **The crude constant IN** (:class:`AFCConfig` default) is each proximal link's inertia
  about its motor axis, ``I_1 + m_1 (l_1/2)^2 = 0.04 + 3 * 0.2^2 = 0.16 kg m^2``, ignoring
  the closed chain (:func:`proximal_link_inertia`). The paper took its constant IN "from
  previous research" and does not print it.

**The acceleration low-pass** (``accel_cutoff`` = f_c [Hz], :func:`filtered_acceleration`),
discretized at the control step dt (the time since the previous sample)::

    y_k = y_{k-1} + alpha (theta_ddot_k - y_{k-1}),   alpha = 1 - exp(-2 pi f_c dt)

with ``y_0 = theta_ddot_0`` on the first sample after a reset (no start-up transient:
the estimate starts from the raw reading, as without the filter). The pole
p = exp(-2 pi f_c dt) is the continuous filter's, sampled exactly (as in the step-
invariant/ZOH discretization), the step response 1 - p^k equals the continuous one at
t_k = k dt, the DC gain is 1 and the filter is stable for every f_c > 0, dt > 0. Unlike
the textbook ZOH form (y_k = p y_{k-1} + alpha x_{k-1}) the current sample enters at
once, so the filter adds no dead time to AFC's one-sample loop; it is the same
discretization as the accelerometer model of :mod:`rrr3_gym.realism`
(``Sensors.accel_bandwidth``), so a cut-off means the same there and here. Bilinear
(Tustin) was not chosen: it needs pre-warping near Nyquist and adds a direct
feed-through plus a zero at z = -1 (more attenuation near f_s/2, a different pole).

Cost: the estimate lags the acceleration. For a component at angular frequency w
[rad/s], H(w) = alpha / (1 - p e^{-i w dt}), phase lag
phi = atan2(p sin(w dt), 1 - p cos(w dt)) ~ w dt p / (1 - p) ~ w / (2 pi f_c), and the
uncancelled part of a disturbance d at w is about |1 - H(w)| d ~ (w / (2 pi f_c)) d.
Paper's disturbance 15 sin t (w = 1 rad/s) at dt = 1 ms: phi = 0.40 / 1.14 / 2.71 /
7.47 mrad and |1 - H| 15 Nm = 0.006 / 0.017 / 0.041 / 0.112 Nm at f_c = 200 / 100 / 50
/ 20 Hz. What it buys: white noise of sigma on theta_ddot reaches y with variance
sigma^2 alpha / (2 - alpha) = sigma^2 tanh(pi f_c dt), i.e. an equivalent noise
bandwidth B = tanh(pi f_c dt) / (2 dt) ~ pi f_c / 2 [Hz] out of f_s / 2 = 1 / (2 dt):
the torque noise IN y falls by sqrt(tanh(pi f_c dt)) (0.39 at 50 Hz, 1 ms).

The cut-off must be finite, > 0 and at most the Nyquist frequency 1 / (2 dt) of the
control step (:func:`check_step`: 500 Hz at the paper's 1 ms). The config cannot know dt:
the batched objects (``run_closed_loop``'s controllers) check every call's step, and the
env checks its physics step once, when its ``EnvConfig`` is built
(``rrr3_gym.envs.configs``): an above-Nyquist cut-off is an error in both.

Measured (paper scenario, 5 s from rest, ``run_closed_loop`` at 1 ms, ideal sensing): the
tracking barely moves down to 20 Hz (AFC 1.693 -> 1.683 mm RMS, AFCAIL 2.212 -> 2.186 mm)
while the start-up torque peak grows (AFC 230 -> 271 -> 303 Nm at 50 / 20 Hz; AFCAIL 164
-> 218 -> 264 Nm). Lower, the loop goes unstable: the filter and AFC's per-sample
integration form a lightly damped inner loop (continuous-time approximation per joint,
g = IN / M: natural frequency sqrt(2 pi f_c g / dt), damping 0.5 sqrt(2 pi f_c dt / g))
that a falling cut-off slows, until it meets the PID's outer loop (about Kd / IN fast).
In the env over 15 s: AFC (IN 0.16) settles at 4.5 Hz, oscillates at a steady ~370 Nm at
4 Hz and diverges at 3 Hz; AFCAIL, whose IN is learned down to 0.05, settles at 6 Hz and
diverges at 5 Hz (after 7 s, once IN is low). Keep f_c well above ~10 Hz.

The law once (:mod:`controllers._base`): its configuration is the inner PID's gains and
:class:`AFCConfig` (``pack((gains, config))``); the state row is PID's followed by IN, its
initial value, the last estimated disturbance and the filter's state (``S_*``);
:func:`update` is compiled and called by the env's frame kernel and by the batched :class:`AFC`.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np
from numba import njit

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from controllers import pid as _pid
from controllers._base import CompiledController, check_joint_triple, check_positive_finite
from controllers.pid import PIDGains, pid_terms
from rrr3_gym._jit import JIT
from rrr3_gym._kernels import STATUS_OK
from rrr3_gym._layout import offsets
from rrr3_gym._validate import as_batch, broadcast_batches
from rrr3_gym.errors import InvalidInputError, InvalidParameterError
from rrr3_gym.params import RRR3Params

__all__ = ["AFCConfig", "AFC", "proximal_link_inertia", "loop_spectral_radius", "pack",
           "reset", "update", "afc_torque", "filtered_acceleration", "check_accel_cutoff",
           "check_control_step", "check_step"]  # fmt: skip


def proximal_link_inertia(params) -> np.ndarray:
    """(3,) inertia of each proximal link about its motor axis [kg m^2]: ``I_i + m_i
    (l1/2)^2`` (bodies 1-3, centre of mass at the link midpoint). The crude AFC estimate."""
    if not isinstance(params, RRR3Params):
        raise InvalidParameterError(f"params must be an RRR3Params, got {type(params).__name__}")
    return np.asarray(params.inertias[:3]) + np.asarray(params.masses[:3]) * (params.l1 / 2) ** 2


def check_accel_cutoff(value) -> float | None:
    """``accel_cutoff`` of a config: ``None``, or a finite cut-off > 0 [Hz] as a float
    (InvalidParameterError naming the field otherwise)."""
    if value is None:
        return None
    return check_positive_finite("accel_cutoff", value, "Hz")


def check_control_step(cutoff, dt) -> None:
    """InvalidParameterError naming ``accel_cutoff`` if the cut-off ``cutoff`` [Hz] (None:
    no filter) is above the Nyquist frequency 1 / (2 dt) of the control step ``dt`` [s] (a
    number or an array of steps: every one is checked)."""
    if cutoff is None:
        return
    step = float(np.max(dt))
    if cutoff * step > 0.5:
        raise InvalidParameterError(
            f"accel_cutoff must be at most the Nyquist frequency 1 / (2 dt) = "
            f"{0.5 / step:g} Hz of the control step dt = {step:g} s, got {cutoff:g} Hz"
        )


@dataclass(frozen=True)
class AFCConfig:
    """Constant estimated inertia of the AFC loop (paper, Eq. 11) and the optional low-pass
    on the measured acceleration."""

    inertia: tuple[float, float, float] = tuple(proximal_link_inertia(RRR3Params()).tolist())
    """Diagonal of IN [kg m^2], one per actuated joint. Default: the crude estimate
    I_1 + m_1 (l_1/2)^2 = 0.16 kg m^2 of each proximal link about its motor axis."""
    accel_cutoff: float | None = None
    """Cut-off f_c [Hz] of the first-order low-pass on the measured acceleration used by
    the disturbance estimate (module docstring: discretization, phase lag, noise); ``None``:
    off (the raw measurement, bit for bit). Finite, > 0 and at most the Nyquist frequency
    1 / (2 dt) of the control step (500 Hz at 1 ms; checked by the batched objects at every
    call, :func:`check_step`)."""

    def __post_init__(self) -> None:
        inertia = check_joint_triple("inertia", self.inertia, "kg m^2")
        if min(inertia) <= 0.0:
            raise InvalidParameterError(f"inertia must be > 0 [kg m^2], got {inertia}")
        object.__setattr__(self, "inertia", inertia)
        object.__setattr__(self, "accel_cutoff", check_accel_cutoff(self.accel_cutoff))


def loop_spectral_radius(inertia, mass_matrix) -> np.ndarray:
    """Spectral radius ``rho(I - diag(IN) M^-1)`` of the one-sample-delay AFC loop (module
    docstring); the loop converges when it is below 1.

    Args:
        inertia: ``(..., 3)`` diagonal of IN [kg m^2].
        mass_matrix: ``(..., 3, 3)`` joint-space mass matrix M [kg m^2] (Eq. 5).
    """
    (inertia, m), batch = broadcast_batches(
        {
            "inertia": as_batch("inertia", inertia, (3,)),
            "mass_matrix": as_batch("mass_matrix", mass_matrix, (3, 3)),
        },
        [(3,), (3, 3)],
    )
    cond = np.linalg.cond(m)
    if np.any(~(cond < 1e12)):
        raise InvalidInputError(
            "mass_matrix must be invertible (a mass matrix is positive definite), got "
            f"{m[np.argmax(~(cond < 1e12))].tolist()}"
        )
    loop = np.eye(3) - inertia[..., :, None] * np.linalg.inv(m)
    return np.max(np.abs(np.linalg.eigvals(loop)), axis=-1).reshape(batch)[()]


# --- layouts ------------------------------------------------------------------------------------
C_PID, C_ACCEL_CUTOFF, CFG_SIZE = offsets(
    pid=_pid.CFG_SIZE,  # the PID gains (controllers.pid.C_*)
    accel_cutoff=1,  # f_c of the acceleration low-pass [Hz]; 0: off
)
S_PID, S_IN, S_IN0, S_DISTURBANCE, S_LEARNING, S_ACCEL, S_ACCEL_PRIMED, STATE_SIZE = offsets(
    pid=_pid.STATE_SIZE,  # the PID's row (controllers.pid.S_*)
    inertia=3,  # current IN [kg m^2]
    initial_inertia=3,  # IN at a reset [kg m^2]
    disturbance=3,  # last estimated disturbance tau_d* [Nm]
    learning=1,  # always 0 (AFC does not learn; AFCAIL's flag sits here too)
    accel=3,  # acceleration the estimate used: y_k, filtered or raw [rad/s^2]
    accel_primed=1,  # 1 once a sample since the last reset initialised y
)
assert S_PID == 0 and C_PID == 0  # pid_terms works on the start of the rows

INERTIA_SCALE = 1.0
"""[kg m^2] scale of IN in the env's observation."""
OBSERVATION = _pid.OBSERVATION + (
    ("IN", S_IN, 3, INERTIA_SCALE, "kg m^2"),
    ("learning", S_LEARNING, 1, 1.0, "-"),
)
ENV_OPTIONS = {"pid_gains": PIDGains, "afc_config": AFCConfig}
"""The env keywords of this law's configuration (:func:`env_config`)."""


def env_config(pid_gains: PIDGains, afc_config: AFCConfig):
    """The ``config`` of :func:`pack` and :func:`reset` from the env's keywords."""
    return (pid_gains, afc_config)


def initial_inertia(config) -> tuple[float, float, float]:
    """IN at a reset [kg m^2] from the env's config (the env writes it to ``S_IN0``)."""
    return config[1].inertia


def pack(config, nominal=None) -> np.ndarray:
    """The configuration vector (``C_*``) of ``config = (PIDGains, AFCConfig)`` (or any
    config with ``accel_cutoff``, as AFCAIL's): the PID's gains and the cut-off (0: off).
    IN is per-robot state, ``S_IN0``, set by the caller."""
    cfg = np.zeros(CFG_SIZE)
    cfg[C_PID : C_PID + _pid.CFG_SIZE] = _pid.pack(config[0])
    cutoff = config[1].accel_cutoff
    cfg[C_ACCEL_CUTOFF] = 0.0 if cutoff is None else cutoff
    return cfg


def check_step(config, dt) -> None:
    """The configuration ``config = (PIDGains, AFCConfig)`` (or AFCAIL's) against the
    control step ``dt`` [s] (a number or per-robot array): the filter's cut-off at most the
    Nyquist frequency (:func:`check_control_step`). The batched objects call it at every
    call; a caller that knows its fixed step (the env's core) can call it once."""
    check_control_step(config[1].accel_cutoff, dt)


def reset(state: np.ndarray, mask: np.ndarray, config=None) -> None:
    """Per-episode reset of the rows in ``mask``: the PID's, IN back to its initial value
    (``S_IN0``), the estimated disturbance and the acceleration filter cleared (the next
    sample initialises it)."""
    _pid.reset(state, mask)
    state[mask, S_IN : S_IN + 3] = state[mask, S_IN0 : S_IN0 + 3]
    state[mask, S_DISTURBANCE : S_DISTURBANCE + 3] = 0.0
    state[mask, S_LEARNING] = 0.0
    state[mask, S_ACCEL : S_ACCEL + 3] = 0.0
    state[mask, S_ACCEL_PRIMED] = 0.0


@njit(**JIT, inline="always")  # no call, no array refcounts per robot step
def filtered_acceleration(cfg, st, i, dt, theta_ddot):
    """The acceleration the estimate uses [rad/s^2] (3-tuple): the low-pass of
    ``theta_ddot`` over the step ``dt`` [s] (module docstring), initialised with the
    raw sample on the first call after a reset; the raw sample when the filter is off."""
    y = theta_ddot
    if cfg[C_ACCEL_CUTOFF] > 0.0 and st[i, S_ACCEL_PRIMED] != 0.0:
        alpha = -math.expm1(-2.0 * math.pi * cfg[C_ACCEL_CUTOFF] * dt)
        y = (st[i, S_ACCEL + 0] + alpha * (theta_ddot[0] - st[i, S_ACCEL + 0]),
             st[i, S_ACCEL + 1] + alpha * (theta_ddot[1] - st[i, S_ACCEL + 1]),
             st[i, S_ACCEL + 2] + alpha * (theta_ddot[2] - st[i, S_ACCEL + 2]))  # fmt: skip
    st[i, S_ACCEL + 0], st[i, S_ACCEL + 1], st[i, S_ACCEL + 2] = y
    st[i, S_ACCEL_PRIMED] = 1.0
    return y


@njit(**JIT, inline="always")  # no call, no array refcounts per robot step
def afc_torque(cfg, st, i, u, dt, theta_ddot, tau_prev):
    """Eq. 11 with the one-sample delay: ``tau_PID + tau_applied,prev - IN y`` [Nm] with
    robot i's current IN and y the (optionally low-passed, :func:`filtered_acceleration`)
    measured acceleration, ``dt`` [s] the time since the previous sample; the estimate
    tau_d* is kept in the row."""
    a = filtered_acceleration(cfg, st, i, dt, theta_ddot)
    d0 = tau_prev[0] - st[i, S_IN + 0] * a[0]
    d1 = tau_prev[1] - st[i, S_IN + 1] * a[1]
    d2 = tau_prev[2] - st[i, S_IN + 2] * a[2]
    st[i, S_DISTURBANCE + 0] = d0
    st[i, S_DISTURBANCE + 1] = d1
    st[i, S_DISTURBANCE + 2] = d2
    return u[0] + d0, u[1] + d1, u[2] + d2


@njit(**JIT)
def update(cfg, st, i, t, measured, reference, position_error):
    """The AFC torque of robot i at time t [s] (module docstring; the contract's update)."""
    theta, theta_dot, theta_ddot, tau_prev, pose = measured
    theta_d, theta_dot_d, theta_ddot_d = reference
    u, _, _, dt = pid_terms(cfg, st, i, t, theta, theta_dot, theta_d, theta_dot_d)
    o0, o1, o2 = afc_torque(cfg, st, i, u, dt, theta_ddot, tau_prev)
    return o0, o1, o2, STATUS_OK


class InertiaController(CompiledController):
    """What AFC and AFCAIL share as objects: IN per robot (``inertia=`` overrides the
    config's), their diagnostics."""

    def _set_initial_inertia(self, value) -> None:
        arr = np.array(self._joint("inertia", value, "kg m^2"))
        if np.any(arr <= 0.0):
            raise InvalidInputError(f"inertia must be > 0 [kg m^2], got {arr.tolist()}")
        self._state[:, S_IN0 : S_IN0 + 3] = arr
        self._state[:, S_IN : S_IN + 3] = arr

    @property
    def inertia(self) -> np.ndarray:
        """Current diagonal of IN [kg m^2], shape :attr:`shape`."""
        return self._out(self._state[:, S_IN : S_IN + 3])

    def diagnostics(self) -> dict[str, np.ndarray]:
        """PID signals plus ``IN`` [kg m^2], ``estimated_disturbance`` tau_d* [Nm] and
        ``filtered_acceleration``, the acceleration tau_d* used [rad/s^2] (the raw one with
        the filter off)."""
        st = self._state
        return {
            "tau_pid": self._out(st[:, _pid.S_TAU_PID : _pid.S_TAU_PID + 3]),
            "pid_integral": self._out(st[:, _pid.S_INTEGRAL : _pid.S_INTEGRAL + 3]),
            "IN": self._out(st[:, S_IN : S_IN + 3]),
            "estimated_disturbance": self._out(st[:, S_DISTURBANCE : S_DISTURBANCE + 3]),
            "filtered_acceleration": self._out(st[:, S_ACCEL : S_ACCEL + 3]),
        }


class AFC(InertiaController):
    """PID + Active Force Control with a constant estimated inertia (Eqs. 9-11, Fig. 4).

    ``afc(t, theta, theta_dot, theta_ddot, tau, theta_d, theta_dot_d, theta_ddot_d)`` ->
    ``tau_PID + tau - IN theta_ddot`` [Nm], where ``tau`` is the torque applied during the
    previous sample (measured, incl. anything added on top of this controller, e.g. an RL
    residual; zeros on the first call) and ``theta_ddot`` the acceleration measured now
    under that torque (one-sample delay, module docstring).

    Args:
        gains: :class:`PIDGains` of the inner PID.
        config: :class:`AFCConfig`.
        num_robots: ``None`` (one robot) or ``N`` (batch).
        inertia: optional per-robot IN overriding ``config.inertia``: ``(3,)`` or ``(N, 3)``
            [kg m^2].
    """

    law = None  # set below (this module)

    def __init__(
        self,
        gains: PIDGains | None = None,
        config: AFCConfig | None = None,
        *,
        num_robots: int | None = None,
        inertia=None,
    ) -> None:
        super().__init__(num_robots)
        gains = PIDGains() if gains is None else gains
        if not isinstance(gains, PIDGains):
            raise TypeError(f"gains must be a PIDGains, got {type(gains).__name__}")
        config = AFCConfig() if config is None else config
        if not isinstance(config, AFCConfig):
            raise TypeError(f"config must be an AFCConfig, got {type(config).__name__}")
        self.gains, self.config = gains, config
        self._config = (gains, config)
        self._cfg = pack(self._config)
        self._init_state()
        self._set_initial_inertia(config.inertia if inertia is None else inertia)


AFC.law = sys.modules[__name__]


def make_controller(config, *, num_robots=None, initial_inertia=None):
    """The batched :class:`AFC` of the env's ``config = (PIDGains, AFCConfig)``."""
    return AFC(config[0], config[1], num_robots=num_robots, inertia=initial_inertia)
