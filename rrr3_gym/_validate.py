"""Input validation shared by the public functions: one helper names the argument and the
expected shape, so every entry point reports bad input the same way."""

from __future__ import annotations

import numbers

import numpy as np

from rrr3_gym.errors import InvalidInputError, InvalidParameterError


def as_batch(name: str, value, tail: tuple[int, ...]) -> tuple[np.ndarray, tuple[int, ...]]:
    """``value`` as a C-contiguous float64 array of shape (N, *tail) plus the original
    leading batch shape. Raises InvalidInputError naming ``name`` for wrong shapes, non-numeric
    or non-finite values (and for complex ones: a cast would drop the imaginary part)."""
    if np.iscomplexobj(value):
        raise InvalidInputError(
            f"{name} must be a real float array of shape (..., {_fmt(tail)}), got complex {value!r}"
        )
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"{name} must be a float array of shape (..., {_fmt(tail)}), got {value!r}"
        ) from exc
    if arr.shape[arr.ndim - len(tail) :] != tail or arr.ndim < len(tail):
        raise InvalidInputError(
            f"{name} must have shape (..., {_fmt(tail)}), got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be finite, got non-finite values in {arr.tolist()}")
    batch = arr.shape[: arr.ndim - len(tail)]
    return np.ascontiguousarray(arr.reshape((-1, *tail))), batch


def broadcast_batches(named: dict[str, tuple[np.ndarray, tuple[int, ...]]], tails):
    """Broadcast several (N_k, *tail) arrays to one common leading batch shape."""
    shapes = [b for _, b in named.values()]
    try:
        batch = np.broadcast_shapes(*shapes)
    except ValueError as exc:
        desc = ", ".join(f"{k}: {b}" for k, (_, b) in named.items())
        raise InvalidInputError(f"batch shapes do not broadcast ({desc})") from exc
    n = int(np.prod(batch)) if batch else 1
    out = []
    for (_name, (arr, b)), tail in zip(named.items(), tails):
        full = np.broadcast_to(arr.reshape((*b, *tail)), (*batch, *tail))
        out.append(np.ascontiguousarray(full.reshape((n, *tail))))
    return out, batch


def _fmt(tail):
    return ", ".join(str(t) for t in tail)


def triple_batches(**named):
    """The named (..., 3) arguments (theta, pose, ...) as (N, 3) float arrays broadcast to
    one batch, and the batch shape (:func:`as_batch`, :func:`broadcast_batches`)."""
    return broadcast_batches(
        {name: as_batch(name, value, (3,)) for name, value in named.items()},
        [(3,)] * len(named),
    )


# --- scalars: the one policy (bool is not a number; numpy scalars are) ---------------------------


def is_real(value) -> bool:
    """A real number (int, float, numpy scalar), not a bool."""
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, numbers.Real)


def is_int(value) -> bool:
    """An integer (int, numpy integer), not a bool."""
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, numbers.Integral)


MAX_DT = 0.01
"""[s] the largest physics step of a task (the envs' tasks, ``run_closed_loop``): the
controllers run at every step (the paper's loop at 1 ms), and their filters and gains are
checked against it."""
MAX_SIMULATOR_DT = 0.1
"""[s] the largest step of the bare :class:`~rrr3_gym.simulator.Simulator` (no controller in
the loop; RK4 with the pose re-solved at every stage, tests drive it at 25 ms)."""


def check_dt(value, name: str = "dt", *, upper: float = MAX_DT, error=InvalidInputError) -> float:
    """A physics step [s] in (0, ``upper``] (:data:`MAX_DT` or :data:`MAX_SIMULATOR_DT`: the
    bounds are declared here, once)."""
    if not (is_real(value) and np.isfinite(value) and 0.0 < value <= upper):
        raise error(f"{name} must be a step in seconds in (0, {upper}], got {value!r}")
    return float(value)


def check_int(name: str, value, lo: int | None = None, hi: int | None = None, *,
              error=InvalidInputError, what: str = "") -> int:  # fmt: skip
    """``value`` as an int in [lo, hi], or ``error`` naming ``name`` and the range."""
    if not is_int(value) or (lo is not None and value < lo) or (hi is not None and value > hi):
        bounds = (
            f" >= {lo}" if hi is None and lo is not None
            else f" in [{lo}, {hi}]" if hi is not None else ""
        )  # fmt: skip
        raise error(f"{name} must be an int{bounds}{what}, got {value!r}")
    return int(value)


def check_bool(name: str, value, *, error=InvalidInputError) -> bool:
    """``value`` if it is True or False (a numpy bool too), or ``error`` naming ``name``
    (no truthiness: 0, 1, "yes" or None are not flags)."""
    if not isinstance(value, (bool, np.bool_)):
        raise error(f"{name} must be True or False, got {value!r}")
    return bool(value)


def check_seed(name: str, value, *, error=InvalidParameterError) -> int | None:
    """A seed: None or an int >= 0."""
    if value is None:
        return None
    if not is_int(value) or value < 0:
        raise error(f"{name} must be None or an int >= 0, got {value!r}")
    return int(value)
