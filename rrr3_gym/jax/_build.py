""":func:`rrr3_gym.jax.make`'s work: the numba env of the id and keyword arguments (which
validates them and builds every table and row the JAX frame reads), then the JAX env."""

from __future__ import annotations

import gymnasium as gym

import rrr3_gym  # noqa: F401  (registers the ids)
from rrr3_gym.disturbances import HarmonicRange
from rrr3_gym.errors import InvalidInputError
from rrr3_gym.jax import NotSupportedError
from rrr3_gym.jax.env import RRR3TrackJaxEnv
from rrr3_gym.jax.frame import ZERO_LAW, Frame


def build(env_id, kwargs: dict) -> RRR3TrackJaxEnv:
    rrr3_gym.task_of(env_id)  # a registered rrr3_gym id, else InvalidInputError naming it
    if "render_mode" in kwargs:
        raise InvalidInputError("render_mode: the JAX env does not render (got "
                                f"{kwargs['render_mode']!r})")  # fmt: skip
    env = gym.make(env_id, **kwargs)
    core = env.unwrapped.core
    _check_supported(env_id, core)
    env.reset(seed=0)  # the start state and the law's reset row
    frame_cls = Frame
    if not core.realism.is_ideal:  # the realistic robot: rrr3_gym.jax.realism_frame
        from rrr3_gym.jax.realism_frame import RealisticFrame as frame_cls
    episode_length = env.spec.max_episode_steps or 500
    return RRR3TrackJaxEnv(core, _law(core), env_id, episode_length, frame_cls=frame_cls)


def _law(core):
    name = core.controller
    if name is None:
        return ZERO_LAW
    from rrr3_gym.jax import laws

    if name not in laws.LAWS:
        raise NotSupportedError(
            f"controller={name!r} has no JAX port yet (rrr3_gym.jax.laws.LAWS = {list(laws.LAWS)})"
        )
    return laws.get(name)


def _check_supported(env_id, core) -> None:
    lb = core.law_binding
    if lb.controller_object is not None:
        raise NotSupportedError("controller: a controller object has no JAX form; pass a name")
    if lb.keep_learned_inertia:
        raise NotSupportedError(
            "keep_learned_inertia=True: a JAX reset starts from the key alone (no memory "
            "across episodes)"
        )
    d = core.task.disturbance_spec
    if d.is_random and not isinstance(d, HarmonicRange):
        raise NotSupportedError(
            f"disturbance={d!r}: of the random disturbances the JAX backend draws only a "
            "HarmonicRange (e.g. 'random')"
        )
