"""The JAX env: a ``brax.envs.base.Env`` over :class:`rrr3_gym.jax.frame.Frame`, made by
:func:`rrr3_gym.jax.make` from the same ids and keyword arguments as ``gym.make``."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State

from rrr3_gym import _kernels as K
from rrr3_gym.envs import _frame_layout as FL
from rrr3_gym.errors import InvalidInputError
from rrr3_gym.jax.frame import Frame

__all__ = ["RRR3TrackJaxEnv", "METRICS"]

METRICS = ("reward_position", "reward_orientation", "reward_effort", "tracking_error",
           "orientation_error")  # fmt: skip
"""``state.metrics``' keys: the reward's terms (their sum is the reward), the Cartesian
position error [m] and the orientation error [rad] at the end of the step."""


_ONE = np.float64(1.0)  # a numpy scalar: strongly typed in JAX, and no device array at import


def _flag(condition) -> jax.Array:
    """1.0 where ``condition``, else 0.0, float64 and not weakly typed: a state that step
    returns has the same types as the one reset returns, so ``jit(step)`` compiles once."""
    return jnp.where(condition, _ONE, np.float64(0.0))


class RRR3TrackJaxEnv(Env):
    """The numba env's task (:class:`rrr3_gym.envs.rrr3_track.RRR3TrackEnv`: the same
    physics, law, observation, reward and episode end) as a brax ``Env`` of one robot:
    ``reset(rng) -> State``, ``step(state, action) -> State``, pure functions of their
    arguments (``jax.jit`` and ``jax.vmap`` over robots apply; brax's training wrappers add
    the time limit and the automatic reset).

    - ``state.obs`` (``observation_size``,) float64: the numba env's observation, the same
      entries in the same order and scale (``observation_names``).
    - ``state.reward``: the numba env's reward (0 for a step that fails).
    - ``state.done``: 1.0 once the physics failed (singular, unreachable, assembly mode,
      divergence: ``state.pipeline_state.status`` says which, a ``rrr3_gym._kernels``
      status code; :attr:`termination_reasons`); the robot then keeps its last valid state
      and further steps leave the state as it is. Truncation by the time limit is the
      wrapper's (:attr:`episode_length` agent steps, the registration's 500).
    - ``state.metrics``: :data:`METRICS`.
    - ``state.info``: ``bad_action`` 1.0 if the step's action was not finite.
    - ``state.pipeline_state``: the robot (:class:`rrr3_gym.jax.frame.PhysState`).

    Actions: (3,) in [-1, 1] (clipped), ``action_size`` = 3. A non-finite action leaves the
    state as it was (as the numba env, which raises before it changes anything): given as
    concrete values it raises InvalidInputError as the numba env does; under ``jit`` (a
    traced action) it cannot raise, so the step returns the state unchanged with
    ``done = 1`` and ``info["bad_action"] = 1`` (so that a training loop resets the robot
    instead of going on from a state that never saw the action).
    """

    def __init__(self, core, law, env_id: str, episode_length: int, frame_cls=Frame) -> None:
        self.env_id = env_id
        self.core = core
        self.episode_length = int(episode_length)
        """Agent steps of an episode (the registration's ``max_episode_steps``)."""
        # the tables cover the episode's physics steps (past them their last row holds)
        self.frame = frame_cls(core, law, table_steps=self.episode_length * core.frame_skip + 1)
        """The agent step: :class:`rrr3_gym.jax.frame.Frame` (ideal robot) or
        :class:`rrr3_gym.jax.realism_frame.RealisticFrame` (``frame_cls``)."""
        self.frame_skip = core.frame_skip
        self.physics_dt = core.dt
        self.dt = core.frame_skip * core.dt
        """The agent step [s] (Gymnasium's and brax's convention)."""
        self.observation_names = FL.observation_names(core.obs_fields)
        """The numba env's ``observation_names``: one name per observation entry."""
        self.termination_reasons = {
            K.STATUS_UNREACHABLE: "unreachable",
            K.STATUS_SINGULAR: "singular",
            K.STATUS_ASSEMBLY: "assembly",
            K.STATUS_DIVERGED: "divergence",
        }

    # ---- brax's Env
    @property
    def observation_size(self) -> int:
        return self.frame.obs_size

    @property
    def action_size(self) -> int:
        return 3

    @property
    def backend(self) -> str:
        return "rrr3_gym"

    def reset(self, rng: jax.Array) -> State:
        """The start of an episode; ``rng`` a ``jax.random`` key (it draws what is random in
        the task, e.g. a ``"random"`` disturbance, and for a realistic robot the robot and
        its noise; an ideal task's start does not depend on it: the numba env's start)."""
        ps = self.frame.reset(rng)
        obs, out, st, ps = self.frame.observe(ps)
        ps = ps._replace(status=st)
        zero = jnp.float64(0.0)
        metrics = {key: zero for key in METRICS[:3]}
        metrics.update(tracking_error=out["tracking_error"],
                       orientation_error=out["orientation_error"])  # fmt: skip
        done = _flag(st != K.STATUS_OK)
        return State(pipeline_state=ps, obs=obs, reward=zero, done=done, metrics=metrics,
                     info={"bad_action": zero})  # fmt: skip

    def step(self, state: State, action: jax.Array) -> State:
        """One agent step (``frame_skip`` physics steps) under ``action`` (3,)."""
        action = self._check_action(action)
        ps = state.pipeline_state
        ps_n, obs, reward, out = self.frame.step(ps, action)
        # keys a wrapper added (brax's evaluator adds its own) stay as the wrapper left them
        metrics = {**state.metrics, **{key: out[key] for key in METRICS}}
        # a robot that had failed is left as it is (the numba frame skips it); so is one
        # given a non-finite action (the numba env raises before any change)
        finite = jnp.all(jnp.isfinite(action))
        ran = (ps.status == K.STATUS_OK) & finite
        new = state.replace(
            pipeline_state=ps_n, obs=obs, reward=reward, metrics=metrics,
            done=_flag(ps_n.status != K.STATUS_OK),
        )  # fmt: skip
        kept = state.replace(
            reward=jnp.zeros_like(state.reward),
            done=jnp.where(finite, state.done, _ONE),
            metrics={
                **state.metrics,
                **{key: jnp.zeros_like(state.metrics[key]) for key in METRICS},
            },
        )
        out_state = jax.tree.map(lambda a, b: jnp.where(ran, a, b), new, kept)
        info = dict(state.info, bad_action=_flag(~finite))
        return out_state.replace(info=info)

    def _check_action(self, action) -> jax.Array:
        try:
            a = jnp.asarray(action, dtype=jnp.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(
                f"action must be a float array (Box(-1, 1, (3,))), got {action!r}"
            ) from exc
        if a.shape != (3,):
            raise InvalidInputError(
                f"action must have shape (3,) (Box(-1, 1, (3,)); jax.vmap for many robots), "
                f"got shape {a.shape}"
            )
        if not isinstance(a, jax.core.Tracer) and not bool(jnp.all(jnp.isfinite(a))):
            raise InvalidInputError(
                f"action must be finite (Box(-1, 1, (3,)); out-of-range values are clipped), "
                f"got {np.asarray(a).tolist()}"
            )
        return a
