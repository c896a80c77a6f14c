"""The JAX env as Gymnasium's functional env (:class:`gymnasium.experimental.functional.FuncEnv`),
for Gymnasium's own JAX wrappers: :class:`gymnasium.envs.functional_jax_env.FunctionalJaxEnv`
(one robot, a ``gym.Env``), :class:`~gymnasium.envs.functional_jax_env.FunctionalJaxVectorEnv`
(``num_envs`` robots, a ``gym.vector.VectorEnv``), and through them
:class:`gymnasium.wrappers.JaxToTorch` / ``JaxToNumpy`` for torch and numpy users.

The functional state is one flat float64 array (the brax ``State`` of
:class:`rrr3_gym.jax.env.RRR3TrackJaxEnv`, raveled by ``jax.flatten_util.ravel_pytree``):
``FunctionalJaxVectorEnv`` resets finished robots with ``state.at[rows].set(...)``, which needs
an array, not a pytree. Every entry of that state is exact in float64 (the step counter is an
integer below 2^53, the health flag 0 or 1), so ``unravel(ravel(s))`` is ``s``.

The physics, observation, reward and termination are the brax env's (and so the numba env's,
``tests/test_jax_parity.py``); the time limit is ``FunctionalJaxVectorEnv``'s
``max_episode_steps`` (:func:`make_vector_env` passes the id's registration's) or a
``gymnasium.wrappers.TimeLimit`` around :func:`make_env`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.envs.functional_jax_env import FunctionalJaxEnv, FunctionalJaxVectorEnv
from gymnasium.experimental.functional import FuncEnv
from gymnasium.wrappers import TimeLimit
from jax.flatten_util import ravel_pytree

__all__ = ["RRR3TrackFuncEnv", "make_func_env", "make_env", "make_vector_env"]


class RRR3TrackFuncEnv(FuncEnv):
    """``FuncEnv`` of a :class:`rrr3_gym.jax.env.RRR3TrackJaxEnv` (``brax_env``): ``initial``
    is its ``reset``, ``transition`` its ``step``, ``observation``/``reward``/``terminal``
    read ``obs``/``reward``/``done`` of the (flat) state, ``transition_info`` its metrics
    (the reward's terms and the errors, :data:`rrr3_gym.jax.env.METRICS`). The ``rng`` of
    ``transition`` and the readers is unused (the step is deterministic; what is random is
    drawn at ``initial``)."""

    def __init__(self, brax_env) -> None:
        self.brax_env = brax_env
        self.observation_space = spaces.Box(
            -np.inf, np.inf, (brax_env.observation_size,), np.float64
        )
        self.action_space = spaces.Box(-1.0, 1.0, (brax_env.action_size,), np.float32)
        template = jax.eval_shape(brax_env.reset, jax.random.PRNGKey(0))
        zeros = jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), template)
        flat, self._unravel = ravel_pytree(zeros)
        self.state_size = int(flat.shape[0])
        """Entries of the flat state (float64)."""
        super().__init__()

    def unravel(self, state):
        """The brax ``State`` of a flat state (one robot)."""
        return self._unravel(state)

    def initial(self, rng, params=None):
        return ravel_pytree(self.brax_env.reset(rng))[0]

    def transition(self, state, action, rng, params=None):
        return ravel_pytree(self.brax_env.step(self._unravel(state), action))[0]

    def observation(self, state, rng, params=None):
        return self._unravel(state).obs

    def reward(self, state, action, next_state, rng, params=None):
        return self._unravel(next_state).reward

    def terminal(self, state, rng, params=None):
        return self._unravel(state).done > 0.0

    def transition_info(self, state, action, next_state, params=None):
        return dict(self._unravel(next_state).metrics)

    def transform(self, func):
        """``FuncEnv.transform``, and ``transition_info`` too (Gymnasium 1.x's transform
        wraps it under the name ``step_info`` only, so that ``FunctionalJaxVectorEnv``'s
        ``vmap`` would miss the function its ``step`` calls)."""
        transition_info = self.transition_info
        super().transform(func)
        self.transition_info = func(transition_info)


def make_func_env(env_id: str, *, jit: bool = True, **kwargs) -> RRR3TrackFuncEnv:
    """The ``FuncEnv`` of ``rrr3_gym.jax.make(env_id, **kwargs)``; ``jit``: its functions
    ``jax.jit``-ed (``FuncEnv.transform``), else traced op by op at every call (slow; a
    non-finite action then raises InvalidInputError instead of ending the episode)."""
    from rrr3_gym.jax import make

    func = RRR3TrackFuncEnv(make(env_id, **kwargs))
    if jit:
        func.transform(jax.jit)
    return func


def make_env(env_id: str, *, jit: bool = True, **kwargs):
    """One robot as a Gymnasium env: ``FunctionalJaxEnv`` of :func:`make_func_env` (jax
    arrays in and out) inside a ``TimeLimit`` of the registration's episode length."""
    func = make_func_env(env_id, jit=jit, **kwargs)
    env = FunctionalJaxEnv(func, metadata={"render_modes": [], "jax": True})
    return TimeLimit(env, func.brax_env.episode_length)


def make_vector_env(env_id: str, num_envs: int, **kwargs):
    """``num_envs`` robots as a Gymnasium vector env: ``FunctionalJaxVectorEnv`` of
    :func:`make_func_env` (vmapped; truncation at the registration's episode length,
    next-step autoreset)."""
    from rrr3_gym.errors import InvalidInputError

    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
        raise InvalidInputError(f"num_envs must be a positive int, got {num_envs!r}")
    func = make_func_env(env_id, **kwargs)
    return FunctionalJaxVectorEnv(
        func, int(num_envs), max_episode_steps=func.brax_env.episode_length
    )
