"""Exceptions a user can cause. All subclass builtins so ``except ValueError`` still works.

The simulator never jumps silently to another assembly mode or returns NaN: it raises one
of the physics errors below, whose message says which quantity failed and where.
"""

from __future__ import annotations

from gymnasium.error import ResetNeeded

__all__ = [
    "RRR3Error",
    "InvalidParameterError",
    "InvalidInputError",
    "MissingInfoError",
    "StiffFrictionError",
    "ResetNeededError",
    "PhysicsError",
    "UnreachablePoseError",
    "SingularityError",
    "AssemblyModeError",
    "DivergenceError",
]


class RRR3Error(Exception):
    """Base class of every rrr3_gym error."""


class InvalidParameterError(RRR3Error, ValueError):
    """A non-physical robot parameter (e.g. a negative length or a wrong shape)."""


class StiffFrictionError(InvalidParameterError):
    """Friction too stiff for the RK4 step: it would pump energy into the robot
    (:func:`rrr3_gym.realism.check_friction_stiffness`)."""


class InvalidInputError(RRR3Error, ValueError):
    """A function argument of the wrong shape, dtype or value (NaN, inf)."""


class MissingInfoError(InvalidInputError):
    """A step's ``info`` lacks entries a consumer needs (e.g. ``info["cost"]`` for a
    constrained learner). ``keys``: the missing entries' names."""

    def __init__(self, message: str, keys=()) -> None:
        super().__init__(message)
        self.keys = tuple(keys)


class ResetNeededError(InvalidInputError, ResetNeeded):
    """An environment stepped (or rendered) before ``reset()`` or after its episode
    terminated; also Gymnasium's ``ResetNeeded``."""


class PhysicsError(RRR3Error, ValueError):
    """The configuration cannot be simulated any further. ``reason`` is a short tag
    (``"unreachable"``, ``"singular"``, ``"assembly"``, ``"divergence"``) used by the
    environment's ``info["termination_reason"]``."""

    reason = "physics"


class UnreachablePoseError(PhysicsError):
    """A leg cannot reach its platform joint (inverse kinematics has no real solution)."""

    reason = "unreachable"


class SingularityError(PhysicsError):
    """The configuration is (numerically) singular: the Jacobians lose rank."""

    reason = "singular"


class AssemblyModeError(PhysicsError):
    """Forward kinematics did not converge to the tracked assembly mode."""

    reason = "assembly"


class DivergenceError(PhysicsError):
    """The integration produced non-finite or runaway state values."""

    reason = "divergence"
