"""The law through which the env runs a Python controller (any object honouring the
:class:`controllers.Controller` contract, ``controller=<object>``): the core calls the object
once per physics step, writes its torque into this law's state row, and the frame kernel's
``update`` returns it. Not registered as a name."""

from __future__ import annotations

import numpy as np
from numba import njit

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from rrr3_gym._jit import JIT
from rrr3_gym._kernels import STATUS_OK
from rrr3_gym._layout import offsets

S_TORQUE, STATE_SIZE = offsets(torque=3)  # the object's torque for this step [Nm]
OBSERVATION = ()


def pack(config=None, nominal=None) -> np.ndarray:
    return np.zeros(1)


def reset(state: np.ndarray, mask: np.ndarray, config=None) -> None:
    state[mask] = 0.0


@njit(**JIT)
def update(cfg, st, i, t, measured, reference, position_error):
    """The torque the Python controller returned for this step [Nm]."""
    return st[i, S_TORQUE], st[i, S_TORQUE + 1], st[i, S_TORQUE + 2], STATUS_OK
