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
    "PhysicsError",
    "UnreachablePoseError",
    "SingularityError",
    "AssemblyModeError",
    "DivergenceError",
]
__version__ = "0.1.0"
