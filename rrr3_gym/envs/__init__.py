"""Gymnasium environments: ``RRR3Track-v0`` (:class:`RRR3TrackEnv`) and its native batched
form (:class:`RRR3TrackVectorEnv`), both on one :class:`TrackingCore`."""

from rrr3_gym.envs.core import TrackingCore, TrackingReward

__all__ = ["TrackingCore", "TrackingReward"]
