"""Active Force Control in series with the joint PID (paper, Section 3.1, Eqs. 9-11, Fig. 4).

The AFC loop estimates the disturbance from the *measured* applied torque and the *measured*
joint acceleration (Eq. 11), with a diagonal estimated inertia ``IN`` [kg m^2]::

    tau_d*  = tau - IN theta_ddot                                   (Eq. 11)
    tau_cmd = tau_PID + tau_d*                                      (Fig. 4: in series)

Choices the paper leaves open, made here and kept visible:

- **The PID output is a torque** [Nm] (SPEC §1 gives the gains in Nm), added to the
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
- **The crude constant IN** (:class:`AFCConfig` default) is each proximal link's inertia
  about its motor axis, ``I_1 + m_1 (l_1/2)^2 = 0.04 + 3 * 0.2^2 = 0.16 kg m^2``, ignoring
  the closed chain (:func:`proximal_link_inertia`). The paper took its constant IN "from
  previous research" and does not print it.

The law once (:mod:`controllers._base`): its configuration is the inner PID's gains and
:class:`AFCConfig` (``pack((gains, config))``); the state row is PID's followed by IN, its
initial value and the last estimated disturbance (``S_*``); :func:`update` is compiled and
called by the env's frame kernel and by the batched :class:`AFC`.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np
from numba import njit

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from controllers import pid as _pid
from controllers._base import CompiledController, check_joint_triple
from controllers.pid import PIDGains, pid_terms
from rrr3_gym._kernels import STATUS_OK
from rrr3_gym._layout import offsets
from rrr3_gym._validate import as_batch, broadcast_batches
from rrr3_gym.envs._control_kernels import JIT
from rrr3_gym.errors import InvalidInputError, InvalidParameterError
from rrr3_gym.params import RRR3Params

__all__ = ["AFCConfig", "AFC", "proximal_link_inertia", "loop_spectral_radius", "pack",
           "reset", "update", "afc_torque"]  # fmt: skip


def proximal_link_inertia(params) -> np.ndarray:
    """(3,) inertia of each proximal link about its motor axis [kg m^2]: ``I_i + m_i
    (l1/2)^2`` (bodies 1-3, centre of mass at the link midpoint). The crude AFC estimate."""
    if not isinstance(params, RRR3Params):
        raise InvalidParameterError(f"params must be an RRR3Params, got {type(params).__name__}")
    return np.asarray(params.inertias[:3]) + np.asarray(params.masses[:3]) * (params.l1 / 2) ** 2


@dataclass(frozen=True)
class AFCConfig:
    """Constant estimated inertia of the AFC loop (paper, Eq. 11)."""

    inertia: tuple[float, float, float] = tuple(proximal_link_inertia(RRR3Params()).tolist())
    """Diagonal of IN [kg m^2], one per actuated joint. Default: the crude estimate
    I_1 + m_1 (l_1/2)^2 = 0.16 kg m^2 of each proximal link about its motor axis."""

    def __post_init__(self) -> None:
        inertia = check_joint_triple("inertia", self.inertia, "kg m^2")
        if min(inertia) <= 0.0:
            raise InvalidParameterError(f"inertia must be > 0 [kg m^2], got {inertia}")
        object.__setattr__(self, "inertia", inertia)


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
CFG_SIZE = _pid.CFG_SIZE
"""Configuration: the PID gains (``controllers.pid.C_*``)."""
S_PID, S_IN, S_IN0, S_DISTURBANCE, S_LEARNING, STATE_SIZE = offsets(
    pid=_pid.STATE_SIZE,  # the PID's row (controllers.pid.S_*)
    inertia=3,  # current IN [kg m^2]
    initial_inertia=3,  # IN at a reset [kg m^2]
    disturbance=3,  # last estimated disturbance tau_d* [Nm]
    learning=1,  # always 0 (AFC does not learn; AFCAIL's flag sits here too)
)
assert S_PID == 0  # pid_terms works on the start of the row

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
    """The configuration vector of ``config = (PIDGains, AFCConfig)``: the PID's (IN is
    per-robot state, ``S_IN0``, set by the caller)."""
    return _pid.pack(config[0])


def reset(state: np.ndarray, mask: np.ndarray, config=None) -> None:
    """Per-episode reset of the rows in ``mask``: the PID's, IN back to its initial value
    (``S_IN0``), the estimated disturbance cleared."""
    _pid.reset(state, mask)
    state[mask, S_IN : S_IN + 3] = state[mask, S_IN0 : S_IN0 + 3]
    state[mask, S_DISTURBANCE : S_DISTURBANCE + 3] = 0.0
    state[mask, S_LEARNING] = 0.0


@njit(**JIT)
def afc_torque(st, i, u, theta_ddot, tau_prev):
    """Eq. 11 with the one-sample delay: ``tau_PID + tau_applied,prev - IN theta_ddot``
    [Nm] with robot i's current IN; the estimate tau_d* is kept in the row."""
    d0 = tau_prev[0] - st[i, S_IN + 0] * theta_ddot[0]
    d1 = tau_prev[1] - st[i, S_IN + 1] * theta_ddot[1]
    d2 = tau_prev[2] - st[i, S_IN + 2] * theta_ddot[2]
    st[i, S_DISTURBANCE + 0] = d0
    st[i, S_DISTURBANCE + 1] = d1
    st[i, S_DISTURBANCE + 2] = d2
    return u[0] + d0, u[1] + d1, u[2] + d2


@njit(**JIT)
def update(cfg, st, i, t, theta, theta_dot, theta_ddot, tau_prev, pose, theta_d, theta_dot_d,
           theta_ddot_d, position_error):  # fmt: skip
    """The AFC torque of robot i at time t [s] (module docstring; the contract's update)."""
    u, _, _, _ = pid_terms(cfg, st, i, t, theta, theta_dot, theta_d, theta_dot_d)
    o0, o1, o2 = afc_torque(st, i, u, theta_ddot, tau_prev)
    return o0, o1, o2, STATUS_OK


class InertiaController(CompiledController):
    """What AFC and AFCAIL share as objects: IN per robot (``inertia=`` overrides the
    config's), its diagnostics."""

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
        """PID signals plus ``IN`` [kg m^2] and ``estimated_disturbance`` tau_d* [Nm]."""
        st = self._state
        return {
            "tau_pid": self._out(st[:, _pid.S_TAU_PID : _pid.S_TAU_PID + 3]),
            "pid_integral": self._out(st[:, _pid.S_INTEGRAL : _pid.S_INTEGRAL + 3]),
            "IN": self._out(st[:, S_IN : S_IN + 3]),
            "estimated_disturbance": self._out(st[:, S_DISTURBANCE : S_DISTURBANCE + 3]),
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
