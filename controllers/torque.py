"""The law of ``controller=None``: no base controller, zero base torque (the action is the
torque). A law module like the others (:mod:`controllers._base`) so that the env's frame
kernel has one shape for every mode; not registered as a name."""

from __future__ import annotations

import numpy as np
from numba import njit

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from rrr3_gym._jit import JIT
from rrr3_gym._kernels import STATUS_OK

STATE_SIZE = 1  # (numpy needs a non-empty row)
CFG_SIZE = 1
OBSERVATION = ()


def pack(config=None, nominal=None) -> np.ndarray:
    return np.zeros(CFG_SIZE)


def reset(state: np.ndarray, mask: np.ndarray, config=None) -> None:
    state[mask] = 0.0


@njit(**JIT)
def update(cfg, st, i, t, measured, reference, position_error):
    """Zero base torque [Nm]."""
    return 0.0, 0.0, 0.0, STATUS_OK
