"""Counter-based noise: white Gaussian draws that are a pure function of (key, step, stream).

A shared generator would make a robot's noise depend on how many robots drew before it
(batching, thread split). Here each draw hashes its coordinates instead, so robot i of a
vector env equals a single env with the same key, bitwise, whatever the batch:

    b = splitmix64(splitmix64(key) ^ step)                (once per step: :func:`step_base`)
    h_j = splitmix64(b ^ (64 a + 2 pair + j)),   j = 0, 1,   attempt a = 0, 1, ...
    v_j = 2 ((h_j >> 11) + 1) 2^-53 - 1  in (-1, 1]         (53 random bits)
    s = v_0^2 + v_1^2, the first attempt with 0 < s < 1 (probability pi / 4 each)
    n_{2 pair + j} = v_j sqrt(-2 ln s / s)              (Marsaglia's polar method: a pair)

so stream s is component s mod 2 of pair s // 2 (pairs below 32), and the two normals of a
pair cost one log, one sqrt and one division (no trigonometry; 1.27 attempts on average).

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
from rrr3_gym._jit import JIT
from rrr3_gym._validate import is_int
from rrr3_gym.errors import InvalidInputError

__all__ = [
    "KEY_LIMIT",
    "episode_key",
    "splitmix64",
    "step_base",
    "uniform",
    "normal_pair",
    "normal",
    "normals",
]

_JIT = JIT  # the one spelling of the options (rrr3_gym._jit)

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
def step_base(key, step):
    """The hash b of the coordinates (key, step) (ints >= 0) that every draw of that step
    starts from."""
    return splitmix64(splitmix64(uint64(key)) ^ uint64(step))


@njit(inline="always", **_JIT)
def _unit(base, counter):
    h = splitmix64(base ^ uint64(counter))
    return float((h >> uint64(11)) + uint64(1)) * _TWO_M53


@njit(inline="always", **_JIT)
def uniform(key, step, counter):
    """A uniform draw in (0, 1] of the coordinates (key, step, counter) (ints >= 0)."""
    return _unit(step_base(key, step), counter)


@njit(inline="always", **_JIT)
def normal_pair(base, pair):
    """Two independent standard normals (streams 2 pair and 2 pair + 1, pair < 32) of the
    step whose :func:`step_base` is ``base``, by Marsaglia's polar method on the uniforms of
    counters 64 a + 2 pair and 64 a + 2 pair + 1 of attempt a = 0, 1, ..."""
    a = 0
    while True:
        c = 64 * a + 2 * pair
        v0 = 2.0 * _unit(base, c) - 1.0
        v1 = 2.0 * _unit(base, c + 1) - 1.0
        s = v0 * v0 + v1 * v1
        if 0.0 < s < 1.0:
            f = math.sqrt(-2.0 * math.log(s) / s)
            return v0 * f, v1 * f
        a += 1


@njit(**_JIT)
def normal(key, step, stream):
    """The standard normal of (key, step, stream): component stream mod 2 of
    :func:`normal_pair` ``stream // 2``."""
    n0, n1 = normal_pair(step_base(key, step), stream // 2)
    return n0 if stream % 2 == 0 else n1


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
