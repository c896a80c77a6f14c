"""Gymnasium environments: ``RRR3Track-v0`` (:class:`RRR3TrackEnv`) and its native batched
form (:class:`RRR3TrackVectorEnv`), both on one :class:`TrackingCore`.

The names are imported on first use, so that importing a kernel module of this package
(the frame kernel) does not import the env core."""

__all__ = ["RRR3TrackEnv", "RRR3TrackVectorEnv", "TrackingCore", "TrackingReward"]

_HOME = {"RRR3TrackEnv": "rrr3_track", "RRR3TrackVectorEnv": "vector",
         "TrackingCore": "core", "TrackingReward": "core"}  # fmt: skip
"""The module of each exported name."""


def __getattr__(name: str):
    if name in _HOME:
        import importlib

        return getattr(importlib.import_module(f"rrr3_gym.envs.{_HOME[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
