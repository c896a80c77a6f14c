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


def _register_envs() -> None:
    """``RRR3Track-v0`` (single env) with its native batched form for ``gym.make_vec``."""
    from gymnasium.envs.registration import register, registry

    if "RRR3Track-v0" in registry:  # importlib.reload must not warn about re-registration
        return
    register(
        id="RRR3Track-v0",
        entry_point="rrr3_gym.envs.rrr3_track:RRR3TrackEnv",
        vector_entry_point="rrr3_gym.envs.vector:RRR3TrackVectorEnv",
        # one 5 s period of the paper's path at frame_skip = 10, dt = 1 ms
        max_episode_steps=500,
        # the env enforces reset-before-step itself, raising ResetNeededError (a ValueError
        # and a gymnasium ResetNeeded) instead of the wrapper's plain ResetNeeded
        order_enforce=False,
    )


_register_envs()
