"""Linear active disturbance rejection control (ADRC): per joint an extended state observer
and a PD law on its states (Han 2009; Gao 2003, "Scaling and bandwidth-parameterization
based controller tuning").

Each joint is modelled as a double integrator with an unknown *total disturbance* ``f``::

    theta_ddot = f + b0 u,     b0 = 1 / IN                                      [rad/s^2]

``f`` lumps everything the model leaves out: the coupling of the closed chain (the
off-diagonal ``M``, the error of ``b0`` against the true ``(M^-1)_jj``), the Coriolis
torques and the external disturbance. The extended state observer (ESO) estimates
``z = (theta^, theta_dot^, f^)`` from the joint angle alone, and the control cancels ``f^``
and places the remaining double integrator's poles::

    u = (K_p (theta_d - theta^) + K_d (theta_dot_d - theta_dot^) + theta_ddot_d - f^) / b0   [Nm]

with the error wrapped to [-pi, pi) as in PID. Bandwidth parameterization: controller
bandwidth ``omega_c`` gives ``K_p = omega_c^2``, ``K_d = 2 omega_c`` (both poles at
``-omega_c``); observer bandwidth ``omega_o`` puts the three observer poles at
``-omega_o``, continuous gains ``(3 omega_o, 3 omega_o^2, omega_o^3)``.

**Discretization at the 1 ms loop: a ZOH-exact "current" discrete ESO** (Miklosovic, Radke &
Gao 2006, "Discrete implementation and generalization of the extended state observer").
The torque is held over each step (zero-order hold), so between samples the model is
exactly ``z_k = Phi z_{k-1} + Gamma u_{k-1}`` with ``h = t_k - t_{k-1}``::

    Phi = [[1, h, h^2/2], [0, 1, h], [0, 0, 1]],   Gamma = b0 (h^2/2, h, 0)

(f held constant over the step). Each sample predicts with the torque applied over the last
step (``tau_prev``, the one the plant really received, so a saturated or modified torque,
e.g. an RL residual, is not mistaken for disturbance) and corrects with the *current*
measurement (no extra one-sample delay of a forward-Euler ESO)::

    z_bar = Phi z_{k-1} + Gamma u_{k-1},    z_k = z_bar + L (theta_k - z_bar_1)

with ``L`` placing the three poles of the estimation error ``(I - L H) Phi`` at
``beta = exp(-omega_o h)``, the exact image of ``-omega_o``::

    L = (1 - beta^3,  3 (1 - beta)^2 (1 + beta) / (2 h),  (1 - beta)^3 / h^2)

(to first order in h: ``h (3 omega_o, 3 omega_o^2, omega_o^3)``, the continuous gains).
Why this and not forward Euler of the continuous ESO: Euler's poles ``1 - omega_o h`` are
only an approximation (and unstable beyond ``omega_o h = 2``); this one is exact for any
``omega_o h`` and costs the same. The gains are computed from each call's ``h``; a repeated
time (h = 0) leaves the observer as it is. The first call after a reset initialises
``z = (theta, theta_dot, 0)`` (the only read of the rate sensor; afterwards only ``theta``).

Stability of the whole sampled loop (plant, ESO, PD) is not the observer's alone when
``b0`` is wrong: :func:`loop_spectral_radius` gives it for a frozen mass matrix. With the
defaults, for one joint with true gain ``b = r b0`` the loop is stable for ``r`` in
(0.17, 5.1) at h = 1 ms (``tests/test_adrc.py``).

Defaults (:class:`ADRCConfig`):

- ``omega_c = 20 rad/s``, the natural frequency of :mod:`controllers.ctc` (twice the
  paper's PID stiffness frequency ``sqrt(100 / 0.95) ~ 10 rad/s``; ``omega_c h = 0.02``).
- ``omega_o = 100 rad/s = 5 omega_c``: the usual 3-10x separation, ``omega_o h = 0.1``;
  higher tracks ``f`` faster but multiplies measurement noise by ``omega_o^3`` in ``f^``.
- ``IN = diag M`` at the start of the paper's path, (0.97, 0.96, 0.94) kg m^2. Not AFC's
  crude 0.16 kg m^2: with it ``b/b0 = IN M^-1`` has eigenvalues 0.10-0.49 along the path,
  reaching below the lower edge (0.17) and the coupled loop's spectral radius
  (:func:`loop_spectral_radius`) is above 1 on the path (the paper's run ends in a
  singularity at 2.54 s), while ``diag M`` gives 0.57-2.9 and a stable loop everywhere
  on it.

Layout: configuration ``C_*`` (gains, ``b0`` per joint), per-robot state ``S_*``.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np
from numba import njit

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from controllers._base import CompiledController, check_joint_triple, check_positive_finite
from rrr3_gym._jit import JIT, wrap
from rrr3_gym._kernels import STATUS_DIVERGED, STATUS_OK
from rrr3_gym._layout import offsets
from rrr3_gym._validate import as_batch
from rrr3_gym.errors import InvalidInputError, InvalidParameterError
from rrr3_gym.params import RRR3Params

__all__ = [
    "ADRCConfig",
    "ADRC",
    "pack",
    "reset",
    "update",
    "observer_gains",
    "loop_spectral_radius",
]

C_KP, C_KD, C_WO, C_B0, CFG_SIZE = offsets(kp=1, kd=1, omega_o=1, b0=3)
# z per joint j: theta^ at S_Z + 3 j, theta_dot^ at + 1, f^ at + 2
S_Z, S_U, S_T_PREV, S_HAS_T, STATE_SIZE = offsets(z=9, u=3, t_prev=1, has_t=1)

START_INERTIA = (0.97, 0.96, 0.94)
"""diag M [kg m^2] of the paper's robot at the start of its path (0.5, 0.3, -pi/2), to 0.01
(``tests/test_adrc.py`` holds it to the model)."""


@dataclass(frozen=True)
class ADRCConfig:
    """Bandwidths and nominal inertia of the per-joint ADRC (module docstring)."""

    controller_bandwidth: float = 20.0
    """omega_c [rad/s]: K_p = omega_c^2 [1/s^2], K_d = 2 omega_c [1/s] (default as CTC's
    omega_n: twice the paper's PID stiffness frequency)."""
    observer_bandwidth: float = 100.0
    """omega_o [rad/s]: the three ESO poles at -omega_o (default 5 omega_c)."""
    inertia: tuple[float, float, float] = START_INERTIA
    """IN [kg m^2] per joint, b0 = 1/IN (default: diag M at the start of the paper's path;
    AFC's crude 0.16 kg m^2 would put the loop near its stability edge)."""

    def __post_init__(self) -> None:
        for name in ("controller_bandwidth", "observer_bandwidth"):
            object.__setattr__(
                self, name, check_positive_finite(name, getattr(self, name), "rad/s")
            )
        inertia = check_joint_triple("inertia", self.inertia, "kg m^2")
        if min(inertia) <= 0.0:
            raise InvalidParameterError(f"inertia must be > 0 [kg m^2], got {inertia}")
        object.__setattr__(self, "inertia", inertia)

    @property
    def kp(self) -> float:
        """K_p = omega_c^2 [1/s^2]."""
        return self.controller_bandwidth**2

    @property
    def kd(self) -> float:
        """K_d = 2 omega_c [1/s]."""
        return 2.0 * self.controller_bandwidth


def pack(config: ADRCConfig, nominal: RRR3Params | None = None) -> np.ndarray:
    """The float64 configuration vector ``[K_p, K_d, omega_o, b0 (3)]`` (``CFG_SIZE``).
    ADRC uses no model of the robot: ``nominal`` is part of the contract's signature and
    must be ``None`` or an :class:`RRR3Params`; it is not read (``b0`` is the config's)."""
    if not isinstance(config, ADRCConfig):
        raise InvalidParameterError(f"config must be an ADRCConfig, got {type(config).__name__}")
    if nominal is not None and not isinstance(nominal, RRR3Params):
        raise InvalidParameterError(
            f"nominal must be an RRR3Params or None, got {type(nominal).__name__}"
        )
    cfg = np.empty(CFG_SIZE)
    cfg[C_KP], cfg[C_KD], cfg[C_WO] = config.kp, config.kd, config.observer_bandwidth
    cfg[C_B0 : C_B0 + 3] = 1.0 / np.asarray(config.inertia)
    return cfg


def reset(state: np.ndarray, mask: np.ndarray, config: ADRCConfig) -> None:
    """Per-episode reset of the rows in ``mask``: observer, last torque and clock cleared
    (the next call initialises the observer from its measurement)."""
    state[mask] = 0.0


@njit(**JIT)
def observer_gains(omega_o, h):
    """(l1, l2, l3) of the current discrete ESO at step ``h`` [s] (module docstring): the
    poles of (I - L H) Phi at exp(-omega_o h)."""
    beta = math.exp(-omega_o * h)
    one = 1.0 - beta
    return 1.0 - beta**3, 1.5 * one * one * (1.0 + beta) / h, one**3 / (h * h)


@njit(**JIT)
def update(cfg, st, i, t, measured, reference, position_error):
    """ESO step and PD law (module docstring) of robot ``i`` -> (tau0, tau1, tau2, status).

    Reads ``t`` [s], the measured ``theta`` [rad] (``theta_dot`` [rad/s] only on the first
    call after a reset), ``tau_prev`` [Nm] (the torque held over the last step) and the
    reference; ``theta_ddot``, ``pose``, ``position_error`` are not used. Status
    ``STATUS_DIVERGED`` if the observer or the torque became non-finite.
    """
    theta, theta_dot, theta_ddot, tau_prev, pose = measured
    theta_d, theta_dot_d, theta_ddot_d = reference
    kp, kd, wo = cfg[C_KP], cfg[C_KD], cfg[C_WO]
    first = st[i, S_HAS_T] == 0.0
    h = 0.0 if first else t - st[i, S_T_PREV]
    l1 = l2 = l3 = 0.0
    if h > 0.0:
        l1, l2, l3 = observer_gains(wo, h)
    st[i, S_T_PREV] = t
    st[i, S_HAS_T] = 1.0
    status = STATUS_OK
    tau = np.empty(3)
    for j in range(3):
        z = S_Z + 3 * j
        b0 = cfg[C_B0 + j]
        if first:
            st[i, z], st[i, z + 1], st[i, z + 2] = theta[j], theta_dot[j], 0.0
        elif h > 0.0:
            # prediction over the last step under the held torque (f constant) ...
            acc = st[i, z + 2] + b0 * tau_prev[j]
            p0 = st[i, z] + h * st[i, z + 1] + 0.5 * h * h * acc
            p1 = st[i, z + 1] + h * acc
            # ... corrected by the current angle (wrapped like every joint error)
            innovation = wrap(theta[j] - p0)
            st[i, z] = p0 + l1 * innovation
            st[i, z + 1] = p1 + l2 * innovation
            st[i, z + 2] = st[i, z + 2] + l3 * innovation
        u = (
            kp * wrap(theta_d[j] - st[i, z])
            + kd * (theta_dot_d[j] - st[i, z + 1])
            + theta_ddot_d[j]
            - st[i, z + 2]
        ) / b0
        st[i, S_U + j] = u
        tau[j] = u
        if not (math.isfinite(u) and math.isfinite(st[i, z + 2])):
            status = STATUS_DIVERGED
    return tau[0], tau[1], tau[2], status


def loop_spectral_radius(config: ADRCConfig, mass_matrix, dt: float = 1e-3) -> np.ndarray:
    """Spectral radius of the sampled ADRC loop on a frozen plant ``M theta_ddot = tau``
    (``mass_matrix`` ``(..., 3, 3)`` [kg m^2], torque held over ``dt`` [s], no Coriolis
    term, no disturbance): the loop is stable when it is below 1.

    The state of one sample, ``(theta, theta_dot, z_{k-1}, u_{k-1})`` (3 + 3 + 9 + 3), maps
    linearly to the next (module docstring); its largest eigenvalue modulus is returned.
    With ``M = diag(IN)`` (``b0`` exact) the eigenvalues are those of the PD loop on the
    exact state and the observer's ``exp(-omega_o dt)`` (separation).
    """
    if not isinstance(config, ADRCConfig):
        raise InvalidParameterError(f"config must be an ADRCConfig, got {type(config).__name__}")
    m, batch = as_batch("mass_matrix", mass_matrix, (3, 3))
    h = check_positive_finite("dt", dt, "s")
    cfg = pack(config)
    n = 18
    out = np.empty(len(m))
    for k, mk in enumerate(m):
        try:
            b = np.linalg.inv(mk)
        except np.linalg.LinAlgError as exc:
            raise InvalidInputError(f"mass_matrix[{k}] is singular: {mk.tolist()}") from exc
        # the map is linear (no wrap is reached at these small angles): its columns are the
        # images of small basis vectors, through the law's own compiled update
        eps = 1e-3
        A = np.column_stack([_loop_step(cfg, b, h, eps * e) / eps for e in np.eye(n)])
        out[k] = np.max(np.abs(np.linalg.eigvals(A)))
    return out.reshape(batch)


def _loop_step(cfg, b, h, x):
    """One sample of the loop of :func:`loop_spectral_radius` (reference zero): ``x`` =
    (theta, theta_dot, z (3 per joint), u_{k-1}) -> the same one sample later."""
    th, thd = x[0:3], x[3:6]
    st = np.zeros((1, STATE_SIZE))
    st[0, S_Z : S_Z + 9] = x[6:15]
    st[0, S_HAS_T] = 1.0  # a running observer, previous sample at t = 0
    zero = (0.0, 0.0, 0.0)
    r = update(cfg, st, 0, h, (tuple(th), zero, zero, tuple(x[15:18]), zero),
               (zero, zero, zero), 0.0)  # fmt: skip
    u = np.array(r[:3])
    thdd = b @ u  # torque held over the step on a frozen M: exact
    return np.concatenate(
        [th + h * thd + 0.5 * h * h * thdd, thd + h * thdd, st[0, S_Z : S_Z + 9], u]
    )


class ADRC(CompiledController):
    """Per-joint linear ADRC (module docstring) of ``num_robots`` robots.

    Args:
        config: :class:`ADRCConfig` (``omega_c = 20``, ``omega_o = 100 rad/s``, ``IN`` =
            diag M at the paper's start pose, by default).
        num_robots: ``None`` for one robot (arrays ``(3,)``), or ``N`` for a batch.

    Calling it: ``adrc(t, theta, theta_dot, theta_ddot, tau_applied, theta_d, theta_dot_d,
    theta_ddot_d, position_error=None, pose=None)`` -> joint torques [Nm]
    (:meth:`CompiledController.__call__`; ``pose`` and ``position_error`` are accepted for
    the common contract and not used). ``tau_applied`` drives the observer's prediction.
    """

    law = None  # set below (this module)

    def __init__(self, config: ADRCConfig | None = None, *, num_robots: int | None = None):
        super().__init__(num_robots)
        self.config = ADRCConfig() if config is None else config
        self._config = self.config
        self._cfg = pack(self.config)
        self._init_state()

    def diagnostics(self) -> dict[str, np.ndarray]:
        """The observer's state after the last call: ``adrc_theta`` [rad],
        ``adrc_theta_dot`` [rad/s] and ``adrc_disturbance`` (f^ [rad/s^2])."""
        z = self._state[:, S_Z : S_Z + 9].reshape(self._n, 3, 3)
        return {
            "adrc_theta": self._out(z[:, :, 0]),
            "adrc_theta_dot": self._out(z[:, :, 1]),
            "adrc_disturbance": self._out(z[:, :, 2]),
        }


ADRC.law = sys.modules[__name__]
