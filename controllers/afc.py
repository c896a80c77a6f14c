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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers._base import check_joint_triple
from controllers.pid import PID, Measurement, PIDGains
from rrr3_gym._validate import as_batch, broadcast_batches
from rrr3_gym.errors import InvalidInputError, InvalidParameterError
from rrr3_gym.params import RRR3Params

__all__ = ["AFCConfig", "AFC", "proximal_link_inertia", "loop_spectral_radius"]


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


class AFC(PID):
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

    def __init__(
        self,
        gains: PIDGains | None = None,
        config: AFCConfig | None = None,
        *,
        num_robots: int | None = None,
        inertia=None,
    ) -> None:
        super().__init__(gains, num_robots=num_robots)
        if config is None:
            config = AFCConfig()
        if not isinstance(config, AFCConfig):
            raise TypeError(f"config must be an AFCConfig, got {type(config).__name__}")
        self.config = config
        self._inertia = self._initial_inertia(config.inertia if inertia is None else inertia)
        self._disturbance = np.zeros((self._n, 3))

    def _initial_inertia(self, value) -> np.ndarray:
        arr = np.array(self._joint("inertia", value, "kg m^2"))
        if np.any(arr <= 0.0):
            raise InvalidInputError(f"inertia must be > 0 [kg m^2], got {arr.tolist()}")
        return arr

    @property
    def inertia(self) -> np.ndarray:
        """Current diagonal of IN [kg m^2], shape :attr:`shape`."""
        return self._out(self._inertia)

    def reset(self, mask=None) -> None:
        super().reset(mask)
        self._disturbance[self._mask(mask)] = 0.0

    def _command(self, m: Measurement) -> np.ndarray:
        tau_pid = super()._command(m)
        self._disturbance = m.tau - self._inertia * m.theta_ddot  # Eq. 11, one-sample delay
        return tau_pid + self._disturbance

    def diagnostics(self) -> dict[str, np.ndarray]:
        """PID signals plus ``IN`` [kg m^2] and ``estimated_disturbance`` tau_d* [Nm]."""
        out = super().diagnostics()
        out["IN"] = self._out(self._inertia)
        out["estimated_disturbance"] = self._out(self._disturbance)
        return out
