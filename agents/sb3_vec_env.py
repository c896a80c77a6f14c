"""A stable-baselines3 ``VecEnv`` over the native batched ``RRR3Track-v0``.

SB3's algorithms step a ``VecEnv`` with SB3's own conventions, which differ from Gymnasium's
vector API (:class:`~rrr3_gym.envs.vector.RRR3TrackVectorEnv`):

==========================  ===========================================  ==================
                            Gymnasium ``VectorEnv`` (NEXT_STEP)          SB3 ``VecEnv``
==========================  ===========================================  ==================
end of an episode           the *next* ``step`` resets the robot         reset in the same
                            (its action is ignored)                      ``step``
final observation           the returned observation                     ``info["terminal_observation"]``
truncation flag             ``truncated`` array                          ``done`` and
                                                                         ``info["TimeLimit.truncated"]``
info                        one dict of (N, ...) arrays + ``_key`` masks  a list of N dicts
rewards                     float64                                      float32
==========================  ===========================================  ==================

:class:`RRR3SB3VecEnv` keeps the N robots in ONE native vector env (one compiled call per
step for all of them) and, after a step in which some robots finished, resets exactly
those robots at once (``reset(options={"reset_mask": done})``; each continues its own
random stream). Seeding follows SB3: ``seed(s)`` then ``reset()`` seeds robot i with
``s + i``, as :class:`~stable_baselines3.common.vec_env.DummyVecEnv` does with N single
envs. So the result equals ``DummyVecEnv([lambda: gym.make("RRR3Track-v0", **kw)] * N)``
step by step (observations, rewards, dones and infos; ``tests/test_sb3_vec_env.py``),
without N Python env objects.

    from agents.sb3_vec_env import make_sb3_vec_env
    venv = make_sb3_vec_env(8, controller="afcail")       # VecEnv for PPO("MlpPolicy", venv)
    venv = make_sb3_vec_env(8, config=EnvConfig.from_kwargs(controller="afcail"))  # the same
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from rrr3_gym.envs.vector import RRR3TrackVectorEnv
from rrr3_gym.errors import InvalidInputError, MissingInfoError

__all__ = ["RRR3SB3VecEnv", "make_sb3_vec_env", "DEFAULT_MAX_EPISODE_STEPS"]

DEFAULT_MAX_EPISODE_STEPS = 500
"""Truncation of ``RRR3Track-v0``'s registration: one 5 s period at the default frame_skip."""


class RRR3SB3VecEnv(VecEnv):
    """N ``RRR3Track-v0`` robots as an SB3 ``VecEnv`` (module docstring).

    Args:
        num_envs: N.
        max_episode_steps: truncation per robot (default 500, the registration's); None:
            never truncate.
        info_keys: which of the env's ``info`` entries each step's info dicts carry:
            ``None`` (default) all of them, exactly as ``DummyVecEnv`` of single envs; a
            sequence of names (e.g. ``()`` for training: SB3's algorithms and callbacks
            read none of them) only those. SB3's own ``TimeLimit.truncated`` and
            ``terminal_observation`` are always set. Splitting every entry into N dicts
            costs about as much as the physics at N = 8, so training leaves them out.
        config: the env's :class:`~rrr3_gym.envs.configs.EnvConfig` (or the dict of its
            fields), instead of ``env_kwargs``.
        env_kwargs: the keyword arguments of ``gym.make("RRR3Track-v0", ...)``
            (``controller``, ``residual_scale``, ``disturbance``, ...); an unknown one is an
            error (raised by the env).

    Attribute ``config``: the EnvConfig the env runs, however it was given.

    ``get_attr``/``env_method`` act on the one batched env: ``get_attr(name)`` returns its
    attribute once per requested index, ``env_method(name)`` calls its method once and
    returns the result once per index.
    """

    def __init__(
        self,
        num_envs: int,
        *,
        max_episode_steps: int | None = DEFAULT_MAX_EPISODE_STEPS,
        info_keys: Sequence[str] | None = None,
        config=None,
        **env_kwargs,
    ) -> None:
        if info_keys is not None:
            if isinstance(info_keys, str) or not all(isinstance(k, str) for k in info_keys):
                raise InvalidInputError(
                    f"info_keys must be None or a sequence of info key names, got {info_keys!r}"
                )
            info_keys = tuple(info_keys)
        self.info_keys = info_keys
        self.vector_env = RRR3TrackVectorEnv(
            num_envs, max_episode_steps=max_episode_steps, config=config, **env_kwargs
        )
        venv = self.vector_env
        self.env_kwargs = dict(env_kwargs)
        self.config = venv.core.config
        self.max_episode_steps = max_episode_steps
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None
        self._started = False

    # ------------------------------------------------------------------ stepping
    def reset(self) -> VecEnvObs:
        """Reset every robot (with the seeds of :meth:`seed` and the options of
        :meth:`set_options`, used once); returns the (N, obs_dim) observations."""
        seeds = list(self._seeds)
        options = [dict(o) for o in self._options]
        if any(options) and any(o != options[0] for o in options):
            raise InvalidInputError(
                "RRR3SB3VecEnv.set_options: the batched env takes one options dict for every "
                f"robot, got different ones: {options}"
            )
        obs, info = self.vector_env.reset(
            seed=None if all(s is None for s in seeds) else seeds,
            options=options[0] or None,
        )
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        self._started = True
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        if not self._started or self._actions is None:
            raise InvalidInputError("RRR3SB3VecEnv: call reset() before step()")
        venv = self.vector_env
        if self.info_keys == ():
            obs, rewards, terminated, truncated = venv.step_arrays(self._actions)
            infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        else:
            obs, rewards, terminated, truncated, info = venv.step(self._actions)
            infos = self._split_info(info)
        self._actions = None
        dones = terminated | truncated
        # on every step, as DummyVecEnv does (Gym 0.26's split of done); the vector env's
        # truncated already excludes terminated
        for d, trunc in zip(infos, truncated.tolist()):
            d["TimeLimit.truncated"] = trunc
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = obs[i].copy()
        if np.any(dones):
            # SB3 resets in the same step; each robot continues its own random stream
            obs, _ = venv.reset(options={"reset_mask": dones})
        # float32 rewards, as DummyVecEnv's buffer
        return obs, rewards.astype(np.float32), dones, infos

    def _split_info(self, info: dict) -> list[dict[str, Any]]:
        """Gymnasium's batched info (arrays + ``_key`` masks) as N single-env info dicts,
        with the single env's Python types (floats, bools, str). One C-level conversion
        per key (``tolist``, rows of one fresh copy), not per entry: this runs every step."""
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if self.info_keys is not None:
            # termination_reason is there only on a step where a robot terminated
            missing = [k for k in self.info_keys if k not in info and k != "termination_reason"]
            if missing:
                raise MissingInfoError(
                    f"info_keys {missing} are not in this env's info; it has "
                    f"{sorted(k for k in info if not k.startswith('_'))}",
                    keys=missing,
                )
            info = {k: info[k] for k in self.info_keys if k in info} | {
                "_" + k: info["_" + k] for k in self.info_keys if "_" + k in info
            }
        for key, value in info.items():
            if key.startswith("_"):
                continue
            mask = info.get("_" + key)
            value = np.asarray(value)
            if value.ndim > 1:
                vals = list(value.copy())  # each env gets its own (k,) row
            elif value.dtype.kind in "iu":
                vals = value.astype(np.float64).tolist()
            else:
                vals = value.tolist()
            if mask is None or mask.all():
                for d, v in zip(infos, vals):
                    d[key] = v
            else:
                for i in np.flatnonzero(mask):
                    infos[i][key] = vals[i]
        return infos

    # ------------------------------------------------------------------ the rest of VecEnv
    def close(self) -> None:
        self.vector_env.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = self.vector_env.render()
        return [None] * self.num_envs if frames is None else list(frames)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.vector_env, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise InvalidInputError(
            f"RRR3SB3VecEnv.set_attr({attr_name!r}): the robots share one batched env; "
            "make a new RRR3SB3VecEnv with other env kwargs instead"
        )

    def env_method(
        self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs
    ) -> list[Any]:
        result = getattr(self.vector_env, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        # no gymnasium wrappers inside (episode statistics come from SB3's VecMonitor)
        return [False for _ in self._get_indices(indices)]


def make_sb3_vec_env(
    num_envs: int,
    *,
    seed: int | None = None,
    max_episode_steps: int | None = DEFAULT_MAX_EPISODE_STEPS,
    monitor: bool = True,
    info_keys: Sequence[str] | None = None,
    config=None,
    **env_kwargs,
):
    """:class:`RRR3SB3VecEnv` of ``num_envs`` robots, seeded with ``seed`` (robot i gets
    ``seed + i`` at the first reset), wrapped in SB3's ``VecMonitor`` if ``monitor``
    (episode returns and lengths in ``info["episode"]``, which SB3's logger and
    ``evaluate_policy`` read). ``info_keys``: see :class:`RRR3SB3VecEnv`."""
    from stable_baselines3.common.vec_env import VecMonitor

    venv: VecEnv = RRR3SB3VecEnv(
        num_envs,
        max_episode_steps=max_episode_steps,
        info_keys=info_keys,
        config=config,
        **env_kwargs,
    )
    if seed is not None:
        venv.seed(seed)
    return VecMonitor(venv) if monitor else venv
