"""The env's array layouts that code outside the env reads (the agents, users): the
observation's fields and the rows of the physics-rate record (one row per robot and
physics step, :meth:`TrackingCore.take_records`). The public face of
:mod:`rrr3_gym.envs._frame_layout`, where they are declared beside the kernels' own layouts
(which stay private: they change with the kernels)."""

from __future__ import annotations

from rrr3_gym.envs._frame_layout import (
    OBS_BASE_SIZE,
    OBS_FIELDS,
    OBS_SLICES,
    REC_BASE_TORQUE,
    REC_DISTURBANCE,
    REC_NEXT_JOINT_ERROR,
    REC_NEXT_OK,
    REC_NEXT_ORIENTATION_ERROR,
    REC_NEXT_POSE,
    REC_NEXT_POSE_D,
    REC_NEXT_POSITION_ERROR,
    REC_NEXT_THETA,
    REC_NEXT_THETA_DOT,
    REC_POSE,
    REC_POSITION_ERROR,
    REC_PRE_OK,
    REC_SIZE,
    REC_STEP,
    REC_THETA,
    REC_THETA_DDOT,
    REC_THETA_DOT,
    REC_TORQUE,
    obs_fields,
    observation_names,
)

__all__ = [
    "OBS_BASE_SIZE",
    "OBS_FIELDS",
    "OBS_SLICES",
    "obs_fields",
    "observation_names",
    "REC_SIZE",
    "REC_STEP",
    "REC_THETA",
    "REC_THETA_DOT",
    "REC_POSE",
    "REC_THETA_DDOT",
    "REC_DISTURBANCE",
    "REC_TORQUE",
    "REC_BASE_TORQUE",
    "REC_POSITION_ERROR",
    "REC_PRE_OK",
    "REC_NEXT_POSE",
    "REC_NEXT_POSITION_ERROR",
    "REC_NEXT_ORIENTATION_ERROR",
    "REC_NEXT_JOINT_ERROR",
    "REC_NEXT_POSE_D",
    "REC_NEXT_OK",
    "REC_NEXT_THETA",
    "REC_NEXT_THETA_DOT",
]
