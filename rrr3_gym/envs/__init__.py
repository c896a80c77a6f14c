"""Gymnasium environments: ``RRR3Track-v0`` (:class:`RRR3TrackEnv`) and its native batched
form (:class:`RRR3TrackVectorEnv`), both on one :class:`TrackingCore`.

The names are imported on first use, so that importing a kernel module of this package
(the frame kernel) does not import the env core."""

__all__ = ["TrackingCore", "TrackingReward"]


def __getattr__(name: str):
    if name in __all__:
        from rrr3_gym.envs import core

        return getattr(core, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
