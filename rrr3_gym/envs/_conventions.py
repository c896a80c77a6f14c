"""What both environments (:class:`~rrr3_gym.envs.rrr3_track.RRR3TrackEnv` and
:class:`~rrr3_gym.envs.vector.RRR3TrackVectorEnv`) share beyond their
:class:`~rrr3_gym.envs.core.TrackingCore`: their keyword arguments (:func:`env_options`),
copies and a JSON-friendly ``spec`` (:class:`EnvConventions`, :class:`RRR3EnvSpec`), the
checks of seeds, actions and reset options, and the frame of one robot of a core
(:func:`robot_frame`)."""

from __future__ import annotations

import copy
import dataclasses
import enum
import json

import numpy as np
from gymnasium.envs.registration import EnvSpec

from rrr3_gym import _validate
from rrr3_gym.envs import _frame_kernel as FK
from rrr3_gym.envs.configs import _REALISM_OVERRIDES, EnvConfig, TrackingReward, flat_defaults
from rrr3_gym.envs.core import TrackingCore
from rrr3_gym.errors import InvalidInputError
from rrr3_gym.params import RRR3Params

__all__ = [
    "NOT_GIVEN",
    "EnvConventions",
    "RRR3EnvSpec",
    "env_options",
    "check_seed",
    "as_action",
    "reset_options",
    "renderer_and_path",
    "robot_frame",
    "RENDER_SIZE",
]

RENDER_SIZE = (480, 480)
"""(width, height) of rendered frames [pixels]."""
NOT_GIVEN = object()  # ``controller`` left out (a per-base id then fills in its own)


def _config_types() -> dict:
    """Options that take a dataclass and also accept the dict of its fields (what
    ``spec.to_json()`` stores; ``EnvSpec.from_json`` gives the dict back): ``params``,
    ``reward`` and every registered law's configuration (``pid_gains``, ``afcail_config``,
    ...; :mod:`controllers.registry`, so a law registered later is included)."""
    from controllers import registry

    types = {"params": RRR3Params, "reward": TrackingReward}
    for name in registry.names():
        types.update(registry.get(name).options)
    return types


def _options() -> tuple:
    """The flat keyword arguments of the envs' configuration (:meth:`EnvConfig.from_kwargs`:
    the task's, the robot's and its realism overrides, the action's, the laws' options)."""
    own = tuple(name for name in flat_defaults() if name != "controller")
    return own + _REALISM_OVERRIDES + tuple(k for k in _config_types() if k not in own)


class EnvConventions:
    """What both envs share beyond the core: copies that are independent envs, and a
    ``spec`` whose kwargs are JSON-friendly.

    The whole state lives in the core's arrays and numpy generators, so a deepcopy or a
    pickle continues bitwise as the original would. The matplotlib figure of
    ``rgb_array`` and the window of ``human`` mode cannot travel: a copy drops them and
    opens its own at its first frame. ``copy.copy`` is a deepcopy too: a shallow copy would
    drive the original's core (two envs stepping one robot)."""

    _spec = None

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_renderer"] = None
        if "_window" in state:
            state["_window"] = None
        return state

    def __copy__(self):
        return copy.deepcopy(self)

    @property
    def spec(self):
        """The registration this env was made from (``gym.make`` sets it), with the
        dataclass options (``params=RRR3Params(...)``, the controllers' configs,
        ``reward``) as dicts of their fields and arrays as lists, so that
        ``spec.to_json()`` works and ``gym.make(EnvSpec.from_json(...))`` rebuilds the env.
        A disturbance or trajectory given as an object or callable has no JSON form:
        ``to_json`` then raises InvalidInputError naming it (pass it by name instead)."""
        return self._spec

    @spec.setter
    def spec(self, value) -> None:
        if value is not None:
            fields = {f.name: getattr(value, f.name) for f in dataclasses.fields(value) if f.init}
            configs = tuple(_config_types().values())
            fields["kwargs"] = {k: _jsonable(v, configs) for k, v in value.kwargs.items()}
            value = RRR3EnvSpec(**fields)
        self._spec = value


class RRR3EnvSpec(EnvSpec):
    """Gymnasium's ``EnvSpec`` whose ``to_json`` names the kwargs that have no JSON form
    (instead of ``json``'s bare TypeError). It compares equal to the plain ``EnvSpec`` of
    the same fields, so that ``EnvSpec.from_json(env.spec.to_json()) == env.spec``."""

    def __eq__(self, other) -> bool:
        if not isinstance(other, EnvSpec):
            return NotImplemented
        return all(getattr(self, f.name) == getattr(other, f.name)
                   for f in dataclasses.fields(EnvSpec) if f.compare)  # fmt: skip

    __hash__ = None  # as EnvSpec's (a mutable dataclass)

    def to_json(self) -> str:
        bad = []
        for key, value in self.kwargs.items():
            try:
                json.dumps(value)
            except (TypeError, ValueError):
                bad.append(key)
        if bad:
            raise InvalidInputError(
                f"spec.to_json(): kwargs {bad} of {self.id} have no JSON form (objects or "
                "callables); pass disturbance and trajectory by name, RRR3Params and the "
                "controllers' configs as such (they are stored as dicts), arrays as arrays"
            )
        return super().to_json()


def _jsonable(value, configs: tuple):
    """``value`` in its JSON-friendly form (:func:`rrr3_gym.config.to_dict` for the robot,
    the realism and its parts, and the dataclass option types ``configs``; the env takes
    these dicts back)."""
    from rrr3_gym import realism
    from rrr3_gym.config import to_dict

    plain = (RRR3Params, realism.Realism, realism.Sensors, realism.Actuators, realism.Friction,
             realism.Payload, realism.Randomization, *configs)  # fmt: skip
    if isinstance(value, (plain, EnvConfig)):
        return to_dict(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, enum.Enum):  # the vector env's autoreset_mode: its value
        return value.value
    return value


def env_options(cls_name: str, own: tuple, controller, task, options: dict,
                config=None) -> EnvConfig:  # fmt: skip
    """The configuration of an env ``cls_name`` (whose own keywords are ``own``) made with
    ``controller``, ``task`` (the base a per-base id fixes, or None) and either ``config``
    (an :class:`EnvConfig` or the dict of its fields) or the flat keyword ``options``
    (:meth:`EnvConfig.from_kwargs`, the one mapping). Unknown keywords raise TypeError
    naming ``cls_name``."""
    from rrr3_gym import TASKS

    accepted = _options()
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        # Python's own wording for the first one: clients that probe for optional kwargs
        # (TorchRL's GymEnv passes frameskip) match "unexpected keyword argument 'name'"
        more = f"; also unknown: {unknown[1:]}" if len(unknown) > 1 else ""
        raise TypeError(
            f"{cls_name}.__init__() got an unexpected keyword argument {unknown[0]!r}{more} "
            f"(accepted: {['controller', 'task', 'config', *own, *accepted]})"
        )
    if config is not None:
        if isinstance(config, dict):
            config = EnvConfig.from_dict(config)
        if not isinstance(config, EnvConfig):
            raise InvalidInputError(
                f"config must be an EnvConfig or a dict of its fields, got {type(config).__name__}"
            )
        given = dict(options, **({} if controller is NOT_GIVEN else {"controller": controller}))
        # keywords beside config (a realistic id's registration passes realism= and
        # randomize=) must say what config already says: they are checked, never applied.
        # Through the one mapping (from_kwargs), so a second config is built, on this path
        # only: comparing keyword by keyword would need a second copy of that mapping
        if given and EnvConfig.from_kwargs(**{**config.to_kwargs(), **given}) != config:
            raise InvalidInputError(
                f"{cls_name}: config disagrees with the keyword arguments {sorted(given)} "
                f"(an id's registration fixes some: use RRR3Track-v0 for any config)"
            )
        controller = config.action.controller
    if task is not None:
        if not isinstance(task, str) or task not in TASKS:
            bases = [k for k in TASKS if k is not None]
            raise InvalidInputError(f"task must be None or one of {bases}, got {task!r}")
        if controller is NOT_GIVEN:
            controller = task
        elif controller != task:
            other = TASKS.get(controller) if isinstance(controller, (str, type(None))) else None
            hint = f" (that task is {other})" if other else ""
            raise InvalidInputError(
                f"{TASKS[task]} runs controller={task!r}; got controller={controller!r}"
                f"{hint}. RRR3Track-v0 takes any controller=."
            )
    elif controller is NOT_GIVEN:
        controller = None
    if config is not None:
        return config
    return EnvConfig.from_kwargs(controller=controller, **options)


def check_seed(name: str, seed) -> int | None:
    """A seed for ``gymnasium.utils.seeding.np_random``: None or an int >= 0."""
    return _validate.check_seed(name, seed, error=InvalidInputError)


def as_action(name: str, value, space: str) -> np.ndarray:
    """``value`` as a float64 array (its shape and finiteness are checked by the caller)."""
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a float array ({space}), got {value!r}") from exc


def reset_options(options) -> bool:
    """``reset(options=...)``: ``{"reset_learning": bool}``; anything else is an error."""
    if options is None:
        return False
    if not isinstance(options, dict):
        raise InvalidInputError(f"options must be a dict or None, got {type(options).__name__}")
    unknown = set(options) - {"reset_learning"}
    if unknown:
        raise InvalidInputError(
            f"unknown reset option(s) {sorted(unknown)}; accepted: ['reset_learning']"
        )
    return _validate.check_bool("options['reset_learning']", options.get("reset_learning", False))


def renderer_and_path(core: TrackingCore):
    """A Renderer for the core's robot and the desired path to draw (built on first use)."""
    from rrr3_gym.rendering import Renderer

    return Renderer(core.params, RENDER_SIZE), _desired_path(core)


def robot_frame(core: TrackingCore, renderer, path, i: int, trace: list, text: str):
    """The frame of robot i of the core: its legs and platform, the desired path, its
    trace (list of (x, y), may be empty) and the desired position."""
    from rrr3_gym.kinematics import leg_points

    phys = core.phys[i]
    theta, pose = phys[FK.P_TH : FK.P_TH + 3], phys[FK.P_POSE : FK.P_POSE + 3]
    B, C = leg_points(core.params, theta, pose)
    return renderer.frame(
        B, C, pose, path, np.array(trace) if trace else None,
        core.out[i, FK.O_POSE_D : FK.O_POSE_D + 2], text,
    )  # fmt: skip


def _desired_path(core: TrackingCore) -> np.ndarray:
    """(n, 2) desired path over one period (5 s if the trajectory has none) [m]."""
    t = np.linspace(0.0, core.phase_period, 501)
    return core.trajectory.pose(t)[:, :2]
