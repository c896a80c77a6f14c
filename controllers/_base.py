"""Shared machinery of the batched controllers: shapes, validation, per-robot reset masks.

Every controller works on ``num_robots`` robots at once (``None``: one robot, arrays of
shape ``(3,)``; an int ``N``: arrays of shape ``(N, 3)``, a ``(3,)`` input is broadcast to
every robot). State is kept per robot, so one object drives a batch of environments and
``reset(mask)`` restarts only some of them (vector-env autoreset).
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from rrr3_gym.errors import InvalidInputError, InvalidParameterError

# A (3,) per-joint value or an (N, 3) per-robot one; a scalar time or an (N,) per-robot one.


def check_positive_finite(name: str, value, unit: str, *, allow_zero: bool = False) -> float:
    """``value`` as a float, or InvalidParameterError naming ``name`` and the expectation."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InvalidParameterError(f"{name} must be a real number [{unit}], got {value!r}")
    v = float(value)
    ok = math.isfinite(v) and (v >= 0.0 if allow_zero else v > 0.0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise InvalidParameterError(f"{name} must be finite and {bound} [{unit}], got {v}")
    return v


def check_choice(name: str, value, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise InvalidParameterError(f"{name} must be one of {list(choices)}, got {value!r}")
    return value


def check_joint_triple(name: str, value, unit: str) -> tuple[float, float, float]:
    """A number or three per-joint numbers as a tuple of 3 floats (for frozen configs)."""
    arr = np.asarray(value, dtype=object)
    if arr.shape == ():
        value = (value, value, value)
    elif arr.shape != (3,):
        raise InvalidParameterError(
            f"{name} must be a number or 3 per-joint numbers [{unit}], got {value!r}"
        )
    out = []
    for k, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
            raise InvalidParameterError(
                f"{name}[{k}] must be a finite real number [{unit}], got {v!r}"
            )
        out.append(float(v))
    return tuple(out)


class BatchedController:
    """Base class: shape handling for ``num_robots`` robots (see the module docstring)."""

    def __init__(self, num_robots: int | None) -> None:
        if num_robots is not None and (
            isinstance(num_robots, bool)
            or not isinstance(num_robots, numbers.Integral)
            or num_robots < 1
        ):
            raise InvalidParameterError(
                f"num_robots must be None (one robot) or a positive int, got {num_robots!r}"
            )
        self.num_robots = None if num_robots is None else int(num_robots)
        self._n = 1 if num_robots is None else int(num_robots)
        self._t_prev = np.full(self._n, np.nan)  # NaN: no sample since the last reset

    # --- shapes -----------------------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, ...]:
        """Shape of a per-joint quantity: ``(3,)`` for one robot, ``(N, 3)`` for a batch."""
        return (3,) if self.num_robots is None else (self._n, 3)

    def _joint(self, name: str, value, unit: str) -> np.ndarray:
        """``value`` as an (n, 3) float64 array; (3,) is broadcast over the robots."""
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(
                f"{name} must be a float array of shape {self.shape} [{unit}], got {value!r}"
            ) from exc
        if arr.shape not in ((3,), (self._n, 3)) or (self.num_robots is None and arr.ndim != 1):
            raise InvalidInputError(
                f"{name} must have shape {self.shape}"
                + ("" if self.num_robots is None else " or (3,)")
                + f" [{unit}], got shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise InvalidInputError(f"{name} must be finite [{unit}], got {arr.tolist()}")
        return np.broadcast_to(arr, (self._n, 3))

    def _per_robot(self, name: str, value, unit: str) -> np.ndarray:
        """A scalar or (n,) value as an (n,) float64 array."""
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(
                f"{name} must be a number or shape ({self._n},) [{unit}], got {value!r}"
            ) from exc
        if arr.shape not in ((), (self._n,)):
            raise InvalidInputError(
                f"{name} must be a number or shape ({self._n},) [{unit}], got shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise InvalidInputError(f"{name} must be finite [{unit}], got {arr.tolist()}")
        return np.broadcast_to(arr, (self._n,))

    def _mask(self, mask) -> np.ndarray:
        """``None`` -> every robot; else a bool array of shape (n,)."""
        if mask is None:
            return np.ones(self._n, dtype=bool)
        arr = np.asarray(mask)
        if arr.dtype != np.bool_ or arr.shape not in ((), (self._n,)):
            raise InvalidInputError(
                f"mask must be None or a bool array of shape ({self._n},), got {mask!r}"
            )
        return np.broadcast_to(arr, (self._n,)).copy()

    def _out(self, arr: np.ndarray) -> np.ndarray:
        """(n, 3) -> the caller's shape (``(3,)`` for one robot); always a fresh array."""
        return arr[0].copy() if self.num_robots is None else arr.copy()

    def _out_robot(self, arr: np.ndarray):
        """(n,) -> a scalar for one robot, else a copy."""
        return arr[0].item() if self.num_robots is None else arr.copy()

    # --- time -------------------------------------------------------------------------------

    def _time_step(self, t) -> np.ndarray:
        """Elapsed time since each robot's previous call [s] (0 on the first call after a
        reset), and remember ``t``. Time going backwards is an error: reset the robot."""
        t = self._per_robot("t", t, "s")
        dt = np.where(np.isnan(self._t_prev), 0.0, t - self._t_prev)
        if np.any(dt < 0.0):
            bad = int(np.argmax(dt < 0.0))
            raise InvalidInputError(
                f"t went backwards for robot {bad} ({self._t_prev[bad]} -> {t[bad]} s); "
                "call reset() for a robot that starts a new episode"
            )
        self._t_prev = t.copy()
        return dt

    def _reset_time(self, mask: np.ndarray) -> None:
        self._t_prev[mask] = np.nan
