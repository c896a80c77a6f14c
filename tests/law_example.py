"""A user's control law written against the contract of :mod:`controllers._base`, outside
``controllers/``: proportional joint control ``tau = kp wrap(theta_d - theta)`` [Nm]. The
registry tests register it as one module (``controllers.registry.register``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from controllers._base import check_positive_finite
from rrr3_gym._jit import JIT, wrap
from rrr3_gym._kernels import STATUS_OK
from rrr3_gym._layout import offsets


@dataclass(frozen=True)
class ProportionalConfig:
    kp: float = 100.0
    """Proportional gain [Nm/rad]."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "kp", check_positive_finite("kp", self.kp, "Nm/rad"))


S_CALLS, STATE_SIZE = offsets(calls=1)
OBSERVATION = (("calls", S_CALLS, 1, 100.0, "-"),)


def pack(config: ProportionalConfig, nominal=None) -> np.ndarray:
    return np.array([config.kp])


def reset(state: np.ndarray, mask: np.ndarray, config=None) -> None:
    state[mask] = 0.0


@njit(**JIT)
def update(cfg, st, i, t, measured, reference, position_error):
    theta, theta_dot, theta_ddot, tau_prev, pose = measured
    theta_d, theta_dot_d, theta_ddot_d = reference
    st[i, S_CALLS] += 1.0
    kp = cfg[0]
    return (kp * wrap(theta_d[0] - theta[0]), kp * wrap(theta_d[1] - theta[1]),
            kp * wrap(theta_d[2] - theta[2]), STATUS_OK)  # fmt: skip
