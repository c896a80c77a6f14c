"""Flat state layouts declared once.

The compiled kernels keep per-robot state in flat float rows; each field's start offset is
a module-level int constant (numba folds globals into the machine code). :func:`offsets`
lays named fields end to end, so a layout is written once, in one line per field::

    S_INTEGRAL, S_T_PREV, S_IN, STATE_SIZE = offsets(integral=3, t_prev=1, inertia=3)

returns the start of each field in order, then the total size. :func:`fields` gives the
same layout as ``(name, start, size)`` rows, for tables generated from it (documentation,
observation slices).
"""

from __future__ import annotations

from rrr3_gym._validate import is_int

__all__ = ["offsets", "fields"]


def fields(**sizes: int) -> tuple[tuple[str, int, int], ...]:
    """``(name, start, size)`` of each field laid end to end, in keyword order."""
    rows, start = [], 0
    for name, size in sizes.items():
        if not is_int(size) or size < 1:
            raise ValueError(f"field {name!r} must have a positive int size, got {size!r}")
        rows.append((name, start, size))
        start += size
    return tuple(rows)


def offsets(**sizes: int) -> tuple[int, ...]:
    """Start offset of each field laid end to end (keyword order), then the total size."""
    rows = fields(**sizes)
    total = rows[-1][1] + rows[-1][2] if rows else 0
    return (*(start for _, start, _ in rows), total)
