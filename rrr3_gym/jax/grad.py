"""Gradients of an episode of the JAX env (:func:`rrr3_gym.jax.make`): ``jax.grad`` of the
return with respect to a residual policy's parameters (analytic policy gradients) and with
respect to the robot's masses and inertias (system identification).

- :class:`RobotParams` (a pytree: ``masses`` (7,) [kg], ``inertias`` (7,) [kg m^2], the
  bodies of :class:`rrr3_gym.RRR3Params`: proximal 1-3, distal 4-6, platform) enters the
  simulation as traced values: :func:`with_robot` writes them into the packed parameter
  vector ``pk`` that every dynamics evaluation reads (Eqs. 5-8), so ``jax.grad`` sees
  them; nothing of the robot is a baked constant of the traced step.
- :func:`linear_policy` and :func:`mlp_policy`: small policies on the env's observation,
  ``action = tanh(...)`` in (-1, 1) (the env's action box, so the env's clip is inactive
  and does not cut the gradient).
- :func:`episode_return`: the sum of the env's rewards over ``steps`` agent steps from the
  reset, a differentiable function of (policy parameters, robot parameters).
- :func:`sysid_loss`: the mean squared joint-angle deviation [rad^2] of the simulated
  robot from a recorded trajectory under the recorded actions, to fit masses and inertias
  by gradient descent.

What is not differentiable, and how it is treated (``docs/jax_gradients.md``):

- AFCAIL's learning decisions (an interval's end, stop within the error goal, restart out
  of it): comparisons, piecewise constant. The measure they test is cut by
  ``stop_gradient`` in :mod:`rrr3_gym.jax.laws`; the gradient is that of the schedule of
  learning and stopping that the episode took, held fixed (IN's updates on that schedule
  are differentiated).
- A failure (singular, unreachable, assembly-mode jump, divergence): the env freezes the
  robot and pays 0 from then on by ``jnp.where``; the failure time is not differentiated.
  :func:`episode_return` returns the failure status with the value (``has_aux``) and the
  gradient of a failed episode is not to be trusted (a singular state's 1/det may turn
  the masked branch's cotangent into NaN).
- Quantization and the payload pick-up exist only in the realistic robot: every function
  here refuses a non-ideal env (:class:`rrr3_gym.jax.NotSupportedError`): their gradients
  are not checked. (The realistic JAX robot's encoder, :func:`rrr3_gym.jax.realism.quantize`,
  already carries a straight-through derivative, d reading / d theta = 1.)
- The robot's geometry (lengths, base, platform angles) is not a :class:`RobotParams`
  field: forward kinematics' tangent (:func:`rrr3_gym.jax.kinematics.forward_kinematics`)
  is d pose = J d theta, which omits the geometry's own derivative.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from rrr3_gym._kernels import STATUS_OK
from rrr3_gym.errors import InvalidInputError
from rrr3_gym.params import RRR3Params

__all__ = [
    "RobotParams",
    "Policy",
    "robot_params",
    "with_robot",
    "linear_policy",
    "mlp_policy",
    "episode_return",
    "rollout",
    "simulate",
    "sysid_loss",
]


def _packed_slice(field: str) -> slice:
    """Where :meth:`RRR3Params.packed` keeps ``field`` (read from ``packed`` itself: the
    entries that change when the field does), so the layout is declared once."""
    p = RRR3Params()
    changed = np.flatnonzero(p.replace(**{field: getattr(p, field) + 1.0}).packed() != p.packed())
    start, stop = int(changed[0]), int(changed[-1]) + 1
    assert stop - start == changed.size == getattr(p, field).size
    return slice(start, stop)


MASSES = _packed_slice("masses")
"""The masses' entries of the packed parameters ``pk`` (7 bodies) [kg]."""
INERTIAS = _packed_slice("inertias")
"""The inertias' entries of ``pk`` (7 bodies, about each centre of mass) [kg m^2]."""


class RobotParams(NamedTuple):
    """The robot's inertial parameters as a pytree of traced values: ``masses`` (7,) [kg],
    ``inertias`` (7,) [kg m^2] (:class:`rrr3_gym.RRR3Params`' order: proximal links 1-3,
    distal links 4-6, platform)."""

    masses: jax.Array
    inertias: jax.Array


class Policy(NamedTuple):
    """A policy on the observation: ``init(key) -> params`` (a pytree) and
    ``apply(params, obs) -> action`` (3,) in (-1, 1)."""

    init: Callable
    apply: Callable


def _check_env(env, name: str = "env") -> None:
    from rrr3_gym.jax import NotSupportedError
    from rrr3_gym.jax.env import RRR3TrackJaxEnv

    if not isinstance(env, RRR3TrackJaxEnv):
        raise InvalidInputError(
            f"{name} must be a JAX env of rrr3_gym.jax.make(...), got {type(env).__name__}"
        )
    if not env.core.realism.is_ideal:
        raise NotSupportedError(
            f"{name}: gradients are defined for the ideal robot only (got realism "
            f"{env.core.realism!r}: its quantization, pick-up and noise are not treated for "
            "differentiation)"
        )


def _check_steps(steps) -> int:
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise InvalidInputError(f"steps must be a positive int (agent steps), got {steps!r}")
    return int(steps)


def robot_params(env) -> RobotParams:
    """The masses and inertias of ``env``'s simulated robot (its ``params=``)."""
    _check_env(env)
    pk = env.frame.pk
    return RobotParams(masses=pk[MASSES], inertias=pk[INERTIAS])


def _check_robot(robot) -> RobotParams:
    if not isinstance(robot, RobotParams):
        raise InvalidInputError(
            f"robot must be a RobotParams (masses (7,), inertias (7,)), got {type(robot).__name__}"
        )
    for name in RobotParams._fields:
        shape = jnp.shape(getattr(robot, name))
        if shape != (7,):
            raise InvalidInputError(f"robot.{name} must have shape (7,), got shape {shape}")
    return robot


def with_robot(env, robot: RobotParams):
    """A shallow copy of ``env`` whose physics reads ``robot``'s masses and inertias (may be
    traced) instead of its own: the copy's frame holds ``pk`` with those entries replaced.
    The reference, the law (its configuration, e.g. CTC's nominal model) and the
    observation are ``env``'s. Call it inside the function that ``jax.grad`` traces."""
    _check_env(env)
    robot = _check_robot(robot)
    pk = env.frame.pk
    pk = pk.at[MASSES].set(jnp.asarray(robot.masses, dtype=pk.dtype))
    pk = pk.at[INERTIAS].set(jnp.asarray(robot.inertias, dtype=pk.dtype))
    frame = copy.copy(env.frame)
    frame.pk = pk
    out = copy.copy(env)
    out.frame = frame
    return out


# --- policies -------------------------------------------------------------------------------


def linear_policy(obs_size: int, action_size: int = 3, scale: float = 0.01) -> Policy:
    """``action = tanh(W obs + b)``: ``W`` (action_size, obs_size), ``b`` (action_size,),
    drawn N(0, scale^2) by ``init(key)``."""
    obs_size, action_size = _positive("obs_size", obs_size), _positive("action_size", action_size)

    def init(key):
        kw, kb = jax.random.split(key)
        return {
            "w": scale * jax.random.normal(kw, (action_size, obs_size)),
            "b": scale * jax.random.normal(kb, (action_size,)),
        }

    def apply(params, obs):
        return jnp.tanh(params["w"] @ obs + params["b"])

    return Policy(init, apply)


def mlp_policy(obs_size: int, hidden: int = 16, action_size: int = 3,
               scale: float = 0.1) -> Policy:  # fmt: skip
    """``action = tanh(W2 tanh(W1 obs + b1) + b2)``, one hidden layer of ``hidden`` units;
    ``init(key)`` draws W1 ~ N(0, 1/obs_size), W2 ~ N(0, scale^2 / hidden), b = 0 (a small
    residual at the start)."""
    obs_size, hidden = _positive("obs_size", obs_size), _positive("hidden", hidden)
    action_size = _positive("action_size", action_size)

    def init(key):
        k1, k2 = jax.random.split(key)
        return {
            "w1": jax.random.normal(k1, (hidden, obs_size)) / np.sqrt(obs_size),
            "b1": jnp.zeros(hidden),
            "w2": scale * jax.random.normal(k2, (action_size, hidden)) / np.sqrt(hidden),
            "b2": jnp.zeros(action_size),
        }

    def apply(params, obs):
        z = jnp.tanh(params["w1"] @ obs + params["b1"])
        return jnp.tanh(params["w2"] @ z + params["b2"])

    return Policy(init, apply)


def _positive(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InvalidInputError(f"{name} must be a positive int, got {value!r}")
    return int(value)


# --- episodes -------------------------------------------------------------------------------


def rollout(env, apply: Callable | None, policy_params, robot: RobotParams | None = None, *,
            steps: int, key=None):  # fmt: skip
    """``steps`` agent steps of ``env`` from ``reset(key)`` under ``action =
    apply(policy_params, obs)`` (``apply=None``: zero actions), on ``robot`` (default:
    the env's own). Returns (rewards (steps,), states): ``states`` the brax ``State`` after
    each step, stacked (``states.pipeline_state.theta`` (steps, 3) [rad], ...). A pure
    function of (policy_params, robot): jit, vmap and grad apply."""
    _check_env(env)
    steps = _check_steps(steps)
    sim = env if robot is None else with_robot(env, robot)
    key = jax.random.PRNGKey(0) if key is None else key
    state = sim.reset(key)

    def body(state, _):
        action = jnp.zeros(3) if apply is None else apply(policy_params, state.obs)
        state = sim.step(state, action)
        return state, state

    _, states = jax.lax.scan(body, state, None, length=steps)
    return states.reward, states


def episode_return(env, apply: Callable | None, policy_params,
                   robot: RobotParams | None = None, *, steps: int, key=None):  # fmt: skip
    """(return, failed): the sum of ``steps`` rewards of :func:`rollout` and whether the
    robot failed in the episode (a float 0/1, constant for ``jax.grad``; use
    ``jax.grad(..., has_aux=True)``). Rewards after a failure are 0 (the env's); the
    gradient of a failed episode is not meaningful."""
    rewards, states = rollout(env, apply, policy_params, robot, steps=steps, key=key)
    failed = jnp.any(states.pipeline_state.status != STATUS_OK).astype(jnp.float64)
    return jnp.sum(rewards), jax.lax.stop_gradient(failed)


def simulate(env, robot: RobotParams | None, actions, *, key=None):
    """The joint angles theta (steps, 3) [rad] after each agent step of ``env`` on
    ``robot`` (default: the env's own) under ``actions`` (steps, 3), from ``reset(key)``."""
    _check_env(env)
    actions = jnp.asarray(actions)
    if actions.ndim != 2 or actions.shape[1] != 3 or actions.shape[0] < 1:
        raise InvalidInputError(f"actions must have shape (steps, 3), got shape {actions.shape}")
    sim = env if robot is None else with_robot(env, robot)
    state = sim.reset(jax.random.PRNGKey(0) if key is None else key)

    def body(state, action):
        state = sim.step(state, action)
        return state, state.pipeline_state.theta

    return jax.lax.scan(body, state, actions)[1]


def sysid_loss(env, robot: RobotParams, actions, target_theta, *, key=None):
    """Mean squared deviation [rad^2] of the simulated joint angles (:func:`simulate`) on
    ``robot`` under ``actions`` (steps, 3) from ``target_theta`` (steps, 3) [rad]: a
    recording of the real robot under the same actions (e.g. ``simulate`` of the true
    robot, or the numba env's ``theta``)."""
    robot = _check_robot(robot)
    target = jnp.asarray(target_theta)
    if target.shape != jnp.shape(actions):
        raise InvalidInputError(
            f"target_theta must have the shape of actions {jnp.shape(actions)}, got {target.shape}"
        )
    return jnp.mean((simulate(env, robot, actions, key=key) - target) ** 2)
