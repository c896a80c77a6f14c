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


TASKS = {
    None: "RRR3Track-v0",
    "pid": "RRR3TrackPID-v0",
    "afc": "RRR3TrackAFC-v0",
    "afcail": "RRR3TrackAFCAIL-v0",
}
"""Registered id of each task: the torque action (``None``) and a residual on each base
controller. Each id has fixed spaces: a per-base id passes ``task=<base>`` to the env, which
then runs that controller (``controller=`` may repeat it; another value is an error).
``RRR3Track-v0`` still takes any ``controller=`` (compatibility; its spaces then follow)."""

REWARD_THRESHOLD = 462.73
"""``spec.reward_threshold`` of every id: the best return of the paper's controllers over
one default episode (500 steps, seed 0, the paper's disturbance), here AFC's 462.7261
(AFCAIL 458.9119, PID 120.2116; zero residual on each base id). The reward is the same in
every mode, so one number serves every id: an agent above it beats every controller of the
paper. Recomputed by ``tests/test_conformance.py``."""


def _register_envs() -> None:
    """One id per task (:data:`TASKS`), each with its native batched form for
    ``gym.make_vec``."""
    from gymnasium.envs.registration import register, registry

    for base, env_id in TASKS.items():
        if env_id in registry:  # importlib.reload must not warn about re-registration
            continue
        register(
            id=env_id,
            entry_point="rrr3_gym.envs.rrr3_track:RRR3TrackEnv",
            vector_entry_point="rrr3_gym.envs.vector:RRR3TrackVectorEnv",
            reward_threshold=REWARD_THRESHOLD,
            # one 5 s period of the paper's path at frame_skip = 10, dt = 1 ms
            max_episode_steps=500,
            # the env enforces reset-before-step itself, raising ResetNeededError (a
            # ValueError and a gymnasium ResetNeeded) instead of the wrapper's plain ResetNeeded
            order_enforce=False,
            kwargs={} if base is None else {"task": base},
        )


_register_envs()
