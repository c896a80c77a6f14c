"""The env's array layouts that code outside the env reads (the agents, users): the
observation's fields and the rows of the physics-rate record (one row per robot and
physics step, :meth:`TrackingCore.take_records`). The public face of
:mod:`rrr3_gym.envs._frame_layout`, where they are declared beside the kernels' own layouts
(which stay private: they change with the kernels)."""

from __future__ import annotations

from rrr3_gym.envs import _frame_layout as _declared
from rrr3_gym.envs._frame_layout import (
    OBS_BASE_SIZE,
    OBS_FIELDS,
    OBS_SLICES,
    obs_fields,
    observation_names,
)

_RECORD_ROWS = tuple(sorted(name for name in vars(_declared) if name.startswith("REC_")))
"""Every row of the record (REC_STEP, REC_THETA, ..., REC_NEXT_OK, REC_SIZE), as declared
(taken by name: the list is _frame_layout's ``offsets`` call, not repeated here)."""
globals().update({name: getattr(_declared, name) for name in _RECORD_ROWS})

__all__ = [
    "OBS_BASE_SIZE",
    "OBS_FIELDS",
    "OBS_SLICES",
    "obs_fields",
    "observation_names",
    *_RECORD_ROWS,
]
