"""Native batched ``RRR3Track-v0``: N robots advanced by one compiled call per step.

``gym.make_vec("RRR3Track-v0", num_envs=N, vectorization_mode="vector_entry_point")``
builds :class:`RRR3TrackVectorEnv`. It runs on the same :class:`TrackingCore` as the single
env, so robot i of a batch seeded with ``seed`` follows exactly the single env seeded with
``seed + i`` (``tests/test_vector_env.py``).
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from rrr3_gym import _kernels as K
from rrr3_gym._validate import is_int
from rrr3_gym.envs import _frame_kernel as FK
from rrr3_gym.envs._conventions import (
    NOT_GIVEN,
    EnvConventions,
    as_action,
    check_seed,
    env_options,
    renderer_and_path,
    reset_options,
    robot_frame,
)
from rrr3_gym.envs.core import TrackingCore
from rrr3_gym.errors import InvalidInputError, ResetNeededError

__all__ = ["RRR3TrackVectorEnv"]


class RRR3TrackVectorEnv(EnvConventions, VectorEnv):
    """N independent ``RRR3Track-v0`` robots in one batched step (physics and base
    controllers of all robots in one numba call).

    Arguments are those of :class:`~rrr3_gym.envs.rrr3_track.RRR3TrackEnv` (same meaning,
    same defaults, incl. ``task`` of a per-base id; ``render_mode`` may be None or
    ``"rgb_array"``; ``dt`` is the agent step [s], ``physics_dt`` the integration step),
    plus:

    - ``num_envs``: N.
    - ``max_episode_steps``: truncation after this many steps per robot (``gym.make_vec``
      passes the registration's 500); None: never truncate.
    - ``parallel``: split the robots over numba threads (True), not (False), or None:
      whichever is faster, timed now and then, from 16 robots on (``TrackingCore``). The
      result does not depend on it. Processes sharing the cores: pass False.

    Autoreset (``metadata["autoreset_mode"]``) is Gymnasium's NEXT_STEP: the step after a
    robot's episode ended resets it (its action is ignored) and returns its first
    observation with reward 0 and ``terminated = truncated = False``. Seeding:
    ``reset(seed=s)`` seeds robot i with ``s + i`` (a list gives one seed per robot); each
    robot draws its episode's randomness from its own generator.
    ``reset(options={"reset_mask": mask})`` resets only the robots in ``mask``.

    ``info`` holds the single env's keys as arrays with a leading N axis (and Gymnasium's
    ``"_key"`` masks); ``termination_reason`` is an object array, masked by the robots that
    terminated in this step.
    """

    metadata = {
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": ["rgb_array"],
        "render_fps": 100,
    }

    def __init__(
        self,
        num_envs: int = 1,
        controller=NOT_GIVEN,
        *,
        task=None,
        config=None,
        max_episode_steps=None,
        render_mode=None,
        parallel=None,
        **options,
    ) -> None:
        """Arguments: see the class docstring; ``config`` an
        :class:`~rrr3_gym.envs.configs.EnvConfig` (or the dict of its fields), or ``options``
        the flat keyword arguments that :meth:`EnvConfig.from_kwargs` maps to one."""
        if render_mode not in (None, "rgb_array"):
            raise InvalidInputError(
                f"render_mode must be None or 'rgb_array' for the vector env, got {render_mode!r}"
            )
        if max_episode_steps is not None and (
            not is_int(max_episode_steps) or max_episode_steps < 1
        ):
            raise InvalidInputError(
                f"max_episode_steps must be None or a positive int, got {max_episode_steps!r}"
            )
        config = env_options(
            "RRR3TrackVectorEnv",
            ("num_envs", "max_episode_steps", "render_mode", "parallel"),
            controller,
            task,
            options,
            config,
        )
        self.core = core = TrackingCore(num_envs, config, parallel=parallel)
        self.num_envs = n = core.num_envs
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.controller = core.controller
        self.task = task
        self.frame_skip = core.frame_skip
        self.physics_dt = core.dt
        self.dt = core.frame_skip * core.dt  # Gymnasium's convention: the agent's step
        self.params = core.params
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.dt}
        self.render_mode = render_mode
        self.single_action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (core.obs_size,), np.float64)
        self.observation_names: tuple[str, ...] = FK.observation_names(core.obs_fields)
        """One name per entry of a robot's observation (``name`` or ``name[i]``)."""
        self.constraints = core.constraints
        self.constraint_names: tuple[str, ...] = core.constraint_names
        """The constraint terms that are on, in the order of ``info["constraint_values"]``."""
        self.action_space = batch_space(self.single_action_space, n)
        self.observation_space = batch_space(self.single_observation_space, n)
        self._rngs: list = [None] * n
        self._action = np.zeros((n, 3))
        self._autoreset = np.zeros(n, dtype=bool)
        self._episode_steps = np.zeros(n, dtype=np.int64)
        self._all = np.ones(n, dtype=bool)
        self._traces: list | None = None
        self._renderer = None

    # ------------------------------------------------------------------ API
    def reset(self, *, seed=None, options=None):
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        reset_learning = reset_options(options)
        n = self.num_envs
        if mask is None:
            mask = self._all.copy()
        else:
            mask = np.asarray(mask)
            if mask.dtype != np.bool_ or mask.shape != (n,):
                raise InvalidInputError(
                    f"options['reset_mask'] must be a bool array of shape ({n},), got {mask!r}"
                )
        seeds = self._seeds(seed)
        for i in np.flatnonzero(mask):
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
        self.core.reset(mask, [self._rngs[i] for i in np.flatnonzero(mask)], reset_learning)
        self._autoreset[mask] = False
        self._episode_steps[mask] = 0
        if self.render_mode is not None:
            self._record_trace(mask, reset=True)
        return self.core.obs.copy(), self._info(np.zeros(n, dtype=bool))

    def _seeds(self, seed) -> list:
        n = self.num_envs
        if seed is None:
            return [None] * n
        if is_int(seed):
            return [check_seed("seed", seed) + i for i in range(n)]
        if not isinstance(seed, (list, tuple, np.ndarray)) or len(seed) != n:
            raise InvalidInputError(
                f"seed must be None, an int >= 0, or a list of {n} seeds, got {seed!r}"
            )
        return [check_seed(f"seed[{i}]", s) for i, s in enumerate(seed)]

    def step(self, actions):
        obs, rewards, terminated, truncated = self.step_arrays(actions)
        return obs, rewards, terminated, truncated, self._info(terminated)

    def step_arrays(self, actions):
        """:meth:`step` without building ``info`` (obs, rewards, terminated, truncated):
        for callers that read none of it, e.g. the SB3 VecEnv during training."""
        if not self.core.ever_reset.all():
            never = np.flatnonzero(~self.core.ever_reset).tolist()
            raise ResetNeededError(f"step() before reset() of robots {never}; call reset() first")
        a = as_action("actions", actions, "Box(-1, 1, (3,)) per robot")
        n = self.num_envs
        if a.shape != (n, 3):
            raise InvalidInputError(
                f"actions must have shape ({n}, 3) (Box(-1, 1, (3,)) per robot), got {a.shape}"
            )
        core = self.core
        reset = self._autoreset
        hold = reset.any()
        # the robots that ended last step are reset now; their actions are ignored
        self._action[~reset] = a[~reset]
        core.step(self._action, active=~reset if hold else None)
        stepped = ~reset
        terminated = stepped & (core.istate[:, FK.I_STATUS] > 0)
        self._episode_steps[stepped] += 1
        if self.max_episode_steps is None:
            truncated = np.zeros(n, dtype=bool)
        else:
            truncated = stepped & ~terminated & (self._episode_steps >= self.max_episode_steps)
        if hold:
            idx = np.flatnonzero(reset)
            core.reset(reset, [self._rngs[i] for i in idx])
            self._episode_steps[reset] = 0
        rewards = core.out[:, FK.O_REWARD].copy()
        self._autoreset = terminated | truncated
        if self.render_mode is not None:
            self._record_trace(stepped, reset=False)
            if hold:
                self._record_trace(reset, reset=True)
        return core.obs.copy(), rewards, terminated, truncated

    def _info(self, terminated: np.ndarray) -> dict:
        core = self.core
        n = self.num_envs
        out = core.out
        info = {
            k: out[:, o : o + m].copy() if m > 1 else out[:, o].copy()
            for k, o, m in core.info_fields
        }
        info["t"] = core.time
        if core.has_inertia:
            info["IN"] = core.inertia.copy()
            info["learning"] = core.learning
        if core.constraints.active:
            info.update(core.cost_info(slice(None)))
        everyone = np.ones(n, dtype=bool)
        for key in list(info):
            info["_" + key] = everyone
        reasons = np.full(n, None, dtype=object)
        for i in np.flatnonzero(terminated):
            reasons[i] = core.termination_reason(i)
        info["termination_reason"] = reasons
        info["_termination_reason"] = terminated.copy()
        return info

    # ------------------------------------------------------------------ rendering
    def _record_trace(self, mask: np.ndarray, reset: bool) -> None:
        if self._traces is None:
            self._traces = [[] for _ in range(self.num_envs)]
        pose = self.core.out[:, FK.O_POSE : FK.O_POSE + 2]
        for i in np.flatnonzero(mask):
            if reset:
                self._traces[i] = []
            self._traces[i].append(pose[i].copy())

    def render(self):
        """A tuple of N (height, width, 3) uint8 frames (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            return None
        if not self.core.ever_reset.all():
            raise ResetNeededError("render() before reset(); call reset() first")
        core = self.core
        if self._renderer is None:
            self._renderer, self._path = renderer_and_path(core)
        return tuple(
            robot_frame(
                core,
                self._renderer,
                self._path,
                i,
                self._traces[i] if self._traces else [],
                f"env {i}  t = {core.time[i]:5.2f} s",
            )  # fmt: skip
            for i in range(self.num_envs)
        )

    def close_extras(self, **kwargs) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    @property
    def failed(self) -> np.ndarray:
        """(N,) bool: robots whose current episode ended in a physics failure."""
        return self.core.istate[:, FK.I_STATUS] > K.STATUS_OK

    def episode_parameters(self) -> np.ndarray:
        """(N, 30) float64: each robot's drawn robot of its current episode
        (:func:`rrr3_gym.realism.episode_parameters`, names in
        :data:`rrr3_gym.realism.EPISODE_PARAMETER_NAMES`): privileged information that no
        observation carries (an asymmetric critic reads it in training)."""
        from rrr3_gym.realism import episode_parameters

        core = self.core
        if any(ep is None for ep in core.episode_realism):
            raise ResetNeededError("episode_parameters() before reset(); call reset() first")
        return np.stack([episode_parameters(p, ep)
                         for p, ep in zip(core.episode_params, core.episode_realism)])  # fmt: skip
