"""rrr3_gym: an exact closed-chain 3-RRR planar parallel manipulator.

Physical parameters, kinematics, Natural Orthogonal Complement dynamics, a fast batched
simulator, and (on import) the ``RRR3Track-v0`` Gymnasium environment.
"""

from rrr3_gym.errors import (
    AssemblyModeError,
    DivergenceError,
    InvalidInputError,
    InvalidParameterError,
    PhysicsError,
    ResetNeededError,
    RRR3Error,
    SingularityError,
    UnreachablePoseError,
)
from rrr3_gym.params import RRR3Params

__all__ = [
    "RRR3Params",
    "RRR3Error",
    "InvalidParameterError",
    "InvalidInputError",
    "ResetNeededError",
    "PhysicsError",
    "UnreachablePoseError",
    "SingularityError",
    "AssemblyModeError",
    "DivergenceError",
]
__version__ = "0.1.0"


TASKS = {None: "RRR3Track-v0", "pid": "RRR3TrackPID-v0", "afc": "RRR3TrackAFC-v0",
         "afcail": "RRR3TrackAFCAIL-v0"}
"""Registered id of each task: the torque action (``None``) and a residual on each base
controller. Each id has fixed spaces (its controller is part of the registration)."""


def _register_envs() -> None:
    """One id per task (:data:`TASKS`), each with its native batched form for
    ``gym.make_vec``."""
    from gymnasium.envs.registration import register, registry

    for controller, env_id in TASKS.items():
        if env_id in registry:  # importlib.reload must not warn about re-registration
            continue
        register(
            id=env_id,
            entry_point="rrr3_gym.envs.rrr3_track:RRR3TrackEnv",
            vector_entry_point="rrr3_gym.envs.vector:RRR3TrackVectorEnv",
            # one 5 s period of the paper's path at frame_skip = 10, dt = 1 ms
            max_episode_steps=500,
            # the env enforces reset-before-step itself, raising ResetNeededError (a
            # ValueError and a gymnasium ResetNeeded) instead of the wrapper's plain ResetNeeded
            order_enforce=False,
            kwargs={} if controller is None else {"controller": controller},
        )


_register_envs()
