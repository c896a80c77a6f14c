"""Counter-based noise: white Gaussian draws that are a pure function of (key, step, stream).

A shared generator would make a robot's noise depend on how many robots drew before it
(batching, thread split). Here each draw hashes its coordinates instead, so robot i of a
vector env equals a single env with the same key, bitwise, whatever the batch:

    h = splitmix64(splitmix64(splitmix64(key) ^ step) ^ (2 stream + j)),   j = 0, 1
    u_j = ((h_j >> 11) + 1) 2^-53  in (0, 1]            (53 random bits, never 0)
    n = sqrt(-2 ln u_0) cos(2 pi u_1)                   (Box-Muller, one normal per draw)

splitmix64 is the finaliser of Steele, Lea and Flood (2014, "Fast splittable pseudorandom
number generators", the seeding generator of xoshiro): a bijection of 64-bit words whose
output passes BigCrush, so distinct coordinates give independent-looking words. ``key`` is
an integer below 2^53 (so that it is stored exactly in a float64 state row):
:func:`episode_key` draws one per episode from the env's ``np_random``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, uint64

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from rrr3_gym._validate import is_int
from rrr3_gym.errors import InvalidInputError

__all__ = ["KEY_LIMIT", "episode_key", "splitmix64", "uniform", "normal", "normals"]

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")

KEY_LIMIT = 2**53
"""Keys are integers in [0, KEY_LIMIT): exactly representable as float64."""

_GAMMA = uint64(0x9E3779B97F4A7C15)
_MIX1 = uint64(0xBF58476D1CE4E5B9)
_MIX2 = uint64(0x94D049BB133111EB)
_TWO_M53 = 2.0**-53


@njit(inline="always", **_JIT)
def splitmix64(x):
    """The splitmix64 output function of the uint64 ``x`` (a bijection)."""
    z = x + _GAMMA
    z = (z ^ (z >> uint64(30))) * _MIX1
    z = (z ^ (z >> uint64(27))) * _MIX2
    return z ^ (z >> uint64(31))


@njit(inline="always", **_JIT)
def uniform(key, step, counter):
    """A uniform draw in (0, 1] of the coordinates (key, step, counter) (ints >= 0)."""
    h = splitmix64(splitmix64(splitmix64(uint64(key)) ^ uint64(step)) ^ uint64(counter))
    return float((h >> uint64(11)) + uint64(1)) * _TWO_M53


@njit(**_JIT)
def normal(key, step, stream):
    """A standard normal draw of (key, step, stream) by Box-Muller from the uniforms of
    counters 2 stream and 2 stream + 1."""
    u0 = uniform(key, step, 2 * stream)
    u1 = uniform(key, step, 2 * stream + 1)
    return math.sqrt(-2.0 * math.log(u0)) * math.cos(2.0 * math.pi * u1)


@njit(**_JIT)
def _normals(key, step0, stream, out):
    for k in range(out.shape[0]):
        out[k] = normal(key, step0 + k, stream)


def normals(key: int, stream: int, n: int, step0: int = 0) -> np.ndarray:
    """(n,) standard normals of ``key`` and ``stream`` at steps step0 .. step0 + n - 1."""
    out = np.empty(int(n))
    _normals(_check_key(key), int(step0), int(stream), out)
    return out


def _check_key(key) -> int:
    if not is_int(key) or not (0 <= key < KEY_LIMIT):
        raise InvalidInputError(f"key must be an int in [0, 2^53), got {key!r}")
    return int(key)


def episode_key(rng: np.random.Generator) -> int:
    """One noise key from ``rng`` (the env's ``np_random``, one draw per episode)."""
    if not isinstance(rng, np.random.Generator):
        raise InvalidInputError(f"rng must be a numpy Generator, got {type(rng).__name__}")
    return int(rng.integers(0, KEY_LIMIT))
