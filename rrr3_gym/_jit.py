"""Compiled helpers shared by the control laws of :mod:`controllers` and the env's kernels.

The laws themselves (their compiled per-robot updates) live beside their equations in
:mod:`controllers` (``pid.py``, ``afc.py``, ``afcail.py``); the env's frame kernel reaches
them through :mod:`controllers._dispatch`. This module holds what every law and kernel
shares: the numba options (:data:`JIT`) and the angle wrap of the joint errors. It sits
below both (it imports neither), so the laws import no module of the env.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)

__all__ = ["JIT", "wrap", "wrap_angle"]

JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")
"""The options of every compiled kernel and law update (IEEE arithmetic: bitwise the same
results in every caller)."""


@njit(**JIT)
def wrap(angle):
    """Angle wrapped to [-pi, pi) [rad] (scalar, compiled): the same arithmetic as
    :func:`wrap_angle`."""
    a = angle + math.pi
    if 0.0 <= a < 2.0 * math.pi:
        return a - math.pi  # x % y == x here: skips the (slow) floating-point modulo
    return a % (2.0 * math.pi) - math.pi


def wrap_angle(angle):
    """Angle(s) wrapped to [-pi, pi) [rad] (numpy, elementwise)."""
    return (np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi
