"""Computed-torque control with AFC's disturbance estimate on a given model: the law a
controller that *knows the robot* would run, the achievable reference of
:mod:`agents.headroom` (not a registered baseline: its model is each episode's drawn robot).

The computed torque of :mod:`controllers.ctc` on the model ``M^, h^ = C^ theta_dot + G^``
(Eqs. 5-8), plus the estimate of what that model does not explain, as AFC forms it from the
measured applied torque and the measured acceleration (Eqs. 9-11, one-sample delay)::

    v      = theta_ddot_d + K_d e_dot + K_p e,     e = wrap(theta_d - theta)
    d*_k   = M^ theta_ddot_k + h^ - tau_{k-1}       (the plant: M theta_ddot + h = tau + d)
    d^_k   = d^_{k-1} + a_k (d*_k - d^_{k-1}),     a_k = 1 - exp(-omega_f (t_k - t_{k-1}))
    tau_k  = M^ v + h^ - d^_k                                                        [Nm]

With the exact model and ideal sensors ``d*`` is the external disturbance (and the
friction and payload the model leaves out) one sample late; the first-order filter
``omega_f`` keeps the loop stable against the sensing and command latencies, the motor lag
and the acceleration noise of a realistic robot (AFC's raw estimate with ``IN = M`` would
be a unit-gain loop through those delays). ``d^`` starts at 0 after a reset.

Layout: configuration ``[K_p, K_d, omega_f, model.packed()]``; state ``S_DIST`` (d^, 3),
``S_TIME`` (the last sample's time) and ``S_STARTED``.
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
from rrr3_gym._kernels import STATUS_DIVERGED, STATUS_OK
from rrr3_gym._layout import offsets
from rrr3_gym._model import mass_bias
from rrr3_gym.errors import InvalidInputError, InvalidParameterError
from rrr3_gym.params import RRR3Params

__all__ = ["CTCAFCConfig", "CTCAFC", "pack", "reset", "update"]

MODEL_SIZE = RRR3Params().packed().size
C_KP, C_KD, C_WF, C_MODEL, CFG_SIZE = offsets(kp=1, kd=1, filter=1, model=MODEL_SIZE)
S_DIST, S_TIME, S_STARTED, STATE_SIZE = offsets(disturbance=3, time=1, started=1)


@dataclass(frozen=True)
class CTCAFCConfig:
    """Gains of the law (module docstring): the error dynamics of CTC and the estimate's
    filter."""

    natural_frequency: float = 20.0
    """omega_n [rad/s]: K_p = omega_n^2, K_d = 2 zeta omega_n (CTC's default)."""
    damping_ratio: float = 1.0
    """zeta [-]."""
    filter_frequency: float = 100.0
    """omega_f [rad/s] of the disturbance estimate's first-order filter."""

    def __post_init__(self) -> None:
        for name, unit in (("natural_frequency", "rad/s"), ("damping_ratio", "-"),
                           ("filter_frequency", "rad/s")):  # fmt: skip
            object.__setattr__(self, name, check_positive_finite(name, getattr(self, name), unit))


def pack(config: CTCAFCConfig, nominal: RRR3Params | None = None) -> np.ndarray:
    """``[K_p, K_d, omega_f, model.packed()]``; the model is ``nominal`` (default: the
    paper's robot)."""
    if not isinstance(config, CTCAFCConfig):
        raise InvalidParameterError(f"config must be a CTCAFCConfig, got {type(config).__name__}")
    model = RRR3Params() if nominal is None else nominal
    if not isinstance(model, RRR3Params):
        raise InvalidParameterError(f"nominal must be an RRR3Params or None, got "
                                    f"{type(model).__name__}")  # fmt: skip
    cfg = np.empty(CFG_SIZE)
    cfg[C_KP] = config.natural_frequency**2
    cfg[C_KD] = 2.0 * config.damping_ratio * config.natural_frequency
    cfg[C_WF] = config.filter_frequency
    cfg[C_MODEL:] = model.packed()
    return cfg


def reset(state: np.ndarray, mask: np.ndarray, config: CTCAFCConfig) -> None:
    """The estimate restarts from 0 for the robots in ``mask``."""
    state[mask] = 0.0


@njit(**JIT)
def update(cfg, st, i, t, measured, reference, position_error):
    """The law (module docstring) for robot ``i`` -> (tau0, tau1, tau2, status): the
    measured ``theta``, ``theta_dot``, ``theta_ddot`` (under ``tau_prev``, the measured
    applied torque) and ``pose``."""
    theta, theta_dot, theta_ddot, tau_prev, pose = measured
    theta_d, theta_dot_d, theta_ddot_d = reference
    M00, M01, M02, M11, M12, M22, h0, h1, h2, model_status = mass_bias(
        cfg, C_MODEL, theta, theta_dot, pose
    )
    if model_status != STATUS_OK:
        return 0.0, 0.0, 0.0, model_status
    if st[i, S_STARTED] != 0.0:
        a = 1.0 - math.exp(-cfg[C_WF] * (t - st[i, S_TIME]))
        r0 = M00 * theta_ddot[0] + M01 * theta_ddot[1] + M02 * theta_ddot[2] + h0 - tau_prev[0]
        r1 = M01 * theta_ddot[0] + M11 * theta_ddot[1] + M12 * theta_ddot[2] + h1 - tau_prev[1]
        r2 = M02 * theta_ddot[0] + M12 * theta_ddot[1] + M22 * theta_ddot[2] + h2 - tau_prev[2]
        st[i, S_DIST] += a * (r0 - st[i, S_DIST])
        st[i, S_DIST + 1] += a * (r1 - st[i, S_DIST + 1])
        st[i, S_DIST + 2] += a * (r2 - st[i, S_DIST + 2])
    st[i, S_STARTED] = 1.0
    st[i, S_TIME] = t
    kp, kd = cfg[C_KP], cfg[C_KD]
    v0 = theta_ddot_d[0] + kd * (theta_dot_d[0] - theta_dot[0]) + kp * wrap(theta_d[0] - theta[0])
    v1 = theta_ddot_d[1] + kd * (theta_dot_d[1] - theta_dot[1]) + kp * wrap(theta_d[1] - theta[1])
    v2 = theta_ddot_d[2] + kd * (theta_dot_d[2] - theta_dot[2]) + kp * wrap(theta_d[2] - theta[2])
    tau0 = M00 * v0 + M01 * v1 + M02 * v2 + h0 - st[i, S_DIST]
    tau1 = M01 * v0 + M11 * v1 + M12 * v2 + h1 - st[i, S_DIST + 1]
    tau2 = M02 * v0 + M12 * v1 + M22 * v2 + h2 - st[i, S_DIST + 2]
    finite = math.isfinite(tau0) and math.isfinite(tau1) and math.isfinite(tau2)
    return tau0, tau1, tau2, STATUS_OK if finite else STATUS_DIVERGED


class CTCAFC(CompiledController):
    """The law (module docstring) on the model ``nominal`` for ``num_robots`` robots, as the
    env's ``controller`` object (the env passes the measured pose). Called directly, the
    ``pose`` argument is required (the assembly mode of the closed chain)."""

    law = None  # set below (this module)

    def __init__(self, config: CTCAFCConfig | None = None, *, nominal: RRR3Params | None = None,
                 num_robots: int | None = None) -> None:  # fmt: skip
        super().__init__(num_robots)
        self.config = CTCAFCConfig() if config is None else config
        self._config = self.config
        self._cfg = pack(self.config, nominal)
        self._init_state()

    def __call__(self, t, theta, theta_dot, theta_ddot, tau, theta_d, theta_dot_d, theta_ddot_d,
                 *, position_error=None, pose=None) -> np.ndarray:  # fmt: skip
        if pose is None:
            raise InvalidInputError("CTCAFC: pass the measured platform pose (x, y, phi)")
        return super().__call__(t, theta, theta_dot, theta_ddot, tau, theta_d, theta_dot_d,
                                theta_ddot_d, position_error=position_error, pose=pose)  # fmt: skip

    def diagnostics(self) -> dict[str, np.ndarray]:
        """``estimated_disturbance`` d^ [Nm] of the last call."""
        return {"estimated_disturbance": self._out(self._state[:, S_DIST : S_DIST + 3])}


CTCAFC.law = sys.modules[__name__]
