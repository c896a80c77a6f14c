"""The environments' configuration as objects: what the robot is asked to do
(:class:`TaskConfig`), which robot does it (:class:`RobotConfig`) and what the action drives
(:class:`ActionConfig`), bundled in one :class:`EnvConfig`.

Each is a frozen dataclass validated once, in its ``__post_init__``; the checks that join two
of them (a latency against the physics step, a law's filter against it) are
:class:`EnvConfig`'s. :meth:`EnvConfig.from_kwargs` is the one place where Gymnasium's flat
keyword arguments (``gym.make(id, controller=..., dt=..., friction=...)``) become these
objects, and :meth:`EnvConfig.to_kwargs` the way back. ``to_dict``/``from_dict`` give the
JSON form (``spec.to_json()``); ``from_dict(to_dict(x)) == x`` for every one.

Example::

    cfg = EnvConfig.from_kwargs(controller="afc", realism="realistic")
    env = gym.make("RRR3Track-v0", config=cfg.replace(task=cfg.task.replace(frame_skip=5)))
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import MISSING, dataclass, field, fields

import numpy as np

from controllers import CompiledController
from controllers import registry as law_registry
from rrr3_gym import realism as _realism
from rrr3_gym._validate import MAX_DT, check_dt, is_int, is_real
from rrr3_gym.config import PlainData, from_dict
from rrr3_gym.disturbances import make_disturbance
from rrr3_gym.envs import terms as _terms
from rrr3_gym.errors import InvalidInputError
from rrr3_gym.params import RRR3Params
from rrr3_gym.trajectories import make_trajectory

__all__ = [
    "TrackingReward",
    "Constraints",
    "TaskConfig",
    "RobotConfig",
    "ActionConfig",
    "EnvConfig",
    "flat_defaults",
    "controllers",
    "STARTS",
    "DEFAULT_RESIDUAL_SCALE",
    "DEFAULT_ACTION_SCALE",
    "MAX_DT",
    "MAX_FRAME_SKIP",
]

STARTS = ("rest", "reference")
DEFAULT_RESIDUAL_SCALE = 10.0
"""[Nm] residual torque per action unit under a base controller."""
DEFAULT_ACTION_SCALE = 100.0
"""[Nm] joint torque per action unit without a base controller."""
MAX_FRAME_SKIP = 10_000
"""Physics steps per agent step, at most."""


def controllers() -> tuple:
    """Accepted values of ``controller``: None and every registered law name
    (:mod:`controllers.registry`)."""
    return (None, *law_registry.names())


def _inertia_laws() -> tuple[list, list]:
    """The registered laws with an estimated inertia, and those of them that learn it."""
    inertia = [m for m in law_registry.names() if law_registry.get(m).has_inertia]
    return inertia, [m for m in inertia if law_registry.get(m).learns]


# --- one validator per kind of quantity ---------------------------------------------------
def _positive(name: str, value, unit: str, upper: float | None = None) -> float:
    if not is_real(value):
        raise InvalidInputError(f"{name} must be a positive number [{unit}], got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0.0 and (upper is None or v <= upper)):
        rng = f"(0, {upper}]" if upper is not None else "> 0"
        raise InvalidInputError(f"{name} must be finite and in {rng} [{unit}], got {value!r}")
    return v


def _choice(name: str, value, choices) -> object:
    if not any(value is c or (isinstance(value, str) and value == c) for c in choices):
        raise InvalidInputError(f"{name} must be one of {list(choices)}, got {value!r}")
    return value


def _typed(name: str, value, cls, default):
    """``value`` as a ``cls`` (a dict of its fields is rebuilt; None -> ``default``)."""
    if value is None:
        return default
    if isinstance(value, dict):
        return from_dict(cls, value)
    if not isinstance(value, cls):
        raise TypeError(f"{name} must be a {cls.__name__} or None, got {type(value).__name__}")
    return value


def _set(obj, name: str, value) -> None:
    object.__setattr__(obj, name, value)  # a frozen dataclass normalizing its own field


class _Config(PlainData):
    """``replace`` (a new, validated object) beside the plain-data pair, for the configs."""

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class TrackingReward(_Config):
    """The reward of one agent step (the same in every mode, so every policy is scored in
    the same units)::

        r = w_p exp(-e_p / s_p) + w_o exp(-|e_o| / s_o) - w_e mean_frame mean_i (tau_i / s_tau)^2

    with ``e_p`` the Cartesian position error ||(x, y) - (x_d, y_d)|| [m] and ``e_o`` the
    orientation error phi - phi_d [rad] at the end of the step, and ``tau`` the control
    torque (base + residual, without the disturbance) of each physics step of the frame.
    The tracking terms lie in (0, w_p] and (0, w_o]: every step the robot survives earns
    something, so ending an episode early by a physics failure never pays.
    """

    position_weight: float = 0.5
    """w_p [-]."""
    orientation_weight: float = 0.5
    """w_o [-]."""
    effort_weight: float = 0.1
    """w_e [-]."""
    position_scale: float = 0.01
    """s_p [m]: the position term is exp(-1) = 0.37 of its maximum at 1 cm."""
    orientation_scale: float = 0.025
    """s_o [rad]: 0.025 rad moves the platform joints (l3 = 0.4 m) by 1 cm, like s_p."""
    torque_scale: float = 100.0
    """s_tau [Nm]."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            positive = f.name.endswith("_scale")
            if not is_real(value):
                raise InvalidInputError(f"reward.{f.name} must be a real number, got {value!r}")
            value = float(value)
            if not math.isfinite(value) or value < 0.0 or (positive and value == 0.0):
                kind = "> 0" if positive else ">= 0"
                raise InvalidInputError(f"reward.{f.name} must be finite and {kind}, got {value}")
            _set(self, f.name, value)


DEFAULT_COST_LIMIT = 25.0
"""Episode cost a safe agent may spend (Safety-Gymnasium's common default, 25)."""


@dataclass(frozen=True)
class Constraints(_Config):
    """The constraints of every agent step, each off while its limit is None. Each term is a
    signed value g <= 0 when satisfied (safe-control-gym's form), evaluated at every physics
    step of the frame, its worst value over the frame reported
    (:data:`rrr3_gym.envs.terms.CONSTRAINT_TERMS`):

    - ``torque_limit`` [Nm]: g = max |applied tau_j| - limit;
    - ``joint_speed_limit`` [rad/s]: g = max |theta_dot_j| - limit;
    - ``parallel_margin`` eps in (0, 1): g = eps - min sigma_min / sigma_max of the parallel
      Jacobian A_n (rows [u_i, cross(r_i, u_i) / l3]; type-II singularity at 0);
    - ``serial_margin`` delta [rad] in (0, pi/2): g = delta - min_i min(|beta_i|,
      pi - |beta_i|), beta_i the passive elbow angle (type-I singularity at 0 or pi);
    - ``tracking_tube`` [mm]: g = max ||(x, y) - (x_d, y_d)|| - tube;
    - ``extra``: {name: limit} of terms declared by :func:`rrr3_gym.envs.terms.register`.

    ``cost``: ``"indicator"`` (cost_<term> = 1 in an agent step whose g > 0, else 0;
    Safety-Gymnasium's) or ``"magnitude"`` (max(g, 0) / limit). ``done_on_violation``: a
    violating step terminates the episode (``termination_reason`` ``"constraint"``).
    ``cost_limit``: the episode cost a safe policy may spend (a documented budget for
    constrained learners; the env itself only reports it)."""

    torque_limit: float | None = None
    joint_speed_limit: float | None = None
    parallel_margin: float | None = None
    serial_margin: float | None = None
    tracking_tube: float | None = None
    extra: dict = field(default_factory=dict, hash=False)
    cost: str = "indicator"
    done_on_violation: bool = False
    cost_limit: float = DEFAULT_COST_LIMIT

    def __post_init__(self) -> None:
        for name, term in _BUILTIN_LIMITS.items():
            value = getattr(self, name)
            if value is not None:
                _set(
                    self, name, _limit(f"constraints.{name}", value, _terms.CONSTRAINT_TERMS[term])
                )
        if not isinstance(self.extra, dict):
            raise InvalidInputError(
                f"constraints.extra must be a dict {{term name: limit}}, got {self.extra!r}"
            )
        extra = {}
        for name, value in self.extra.items():
            term = _terms.CONSTRAINT_TERMS.get(name)
            if term is None or name in _BUILTIN_LIMITS.values():
                raise InvalidInputError(
                    f"constraints.extra: {name!r} is not a declared extra term (declared: "
                    f"{[t for t in _terms.CONSTRAINT_TERMS if t not in _BUILTIN_LIMITS.values()]}"
                    f"; the built-in ones have their own fields)"
                )
            extra[name] = _limit(f"constraints.extra[{name!r}]", value, term)
        _set(self, "extra", extra)
        _choice("constraints.cost", self.cost, _terms.COST_MODES)
        if not isinstance(self.done_on_violation, (bool, np.bool_)):
            raise InvalidInputError(
                f"constraints.done_on_violation must be True or False, got "
                f"{self.done_on_violation!r}"
            )
        _set(self, "done_on_violation", bool(self.done_on_violation))
        if not is_real(self.cost_limit) or not (0.0 <= float(self.cost_limit) < math.inf):
            raise InvalidInputError(
                f"constraints.cost_limit must be a finite number >= 0 (cost per episode), got "
                f"{self.cost_limit!r}"
            )
        _set(self, "cost_limit", float(self.cost_limit))

    @property
    def limits(self) -> tuple[tuple[str, float], ...]:
        """(term name, limit) of every term that is on, in the order of
        ``info["constraint_values"]``: the built-in ones, then ``extra``."""
        out = [(term, getattr(self, name)) for name, term in _BUILTIN_LIMITS.items()]
        return tuple((t, v) for t, v in out if v is not None) + tuple(self.extra.items())

    @property
    def active(self) -> bool:
        """Some term is on (the env then records the safety quantities and reports costs)."""
        return bool(self.limits)


_BUILTIN_LIMITS = {
    "torque_limit": "torque",
    "joint_speed_limit": "joint_speed",
    "parallel_margin": "parallel",
    "serial_margin": "serial",
    "tracking_tube": "tube",
}
"""Field of :class:`Constraints` -> its term of :data:`rrr3_gym.envs.terms.CONSTRAINT_TERMS`."""


def _limit(name: str, value, term) -> float:
    """A term's limit: a real number in the open range (term.low, term.high) [its unit]."""
    if isinstance(value, bool) or not is_real(value):
        raise TypeError(
            f"{name} must be a number [{term.limit_unit}] or None, got {type(value).__name__} "
            f"{value!r}"
        )
    v = float(value)
    if not (term.low < v < term.high):
        hi = "inf" if term.high == math.inf else f"{term.high:.6g}"
        raise InvalidInputError(
            f"{name} must be in ({term.low:g}, {hi}) [{term.limit_unit}], got {value!r}"
        )
    return v


@dataclass(frozen=True)
class TaskConfig(_Config):
    """What the robot is asked to do and how each agent step is scored.

    ``trajectory``: a name of :data:`rrr3_gym.trajectories.NAMES` or an object with
    ``pose``, ``velocity``, ``acceleration(t)``; ``disturbance``: a name of
    :data:`rrr3_gym.disturbances.NAMES`, a ``Disturbance`` or a pure callable ``d(t)`` [Nm];
    ``start``: ``"rest"`` or ``"reference"``; ``frame_skip`` physics steps of ``dt`` [s]
    per agent step; ``reward`` a :class:`TrackingReward` (or a dict of its fields);
    ``constraints`` a :class:`Constraints` (or a dict of its fields; default: none)."""

    trajectory: object = "paper"
    disturbance: object = "paper"
    start: str = "rest"
    frame_skip: int = 10
    dt: float = 1e-3
    reward: TrackingReward = field(default_factory=TrackingReward)
    constraints: Constraints = field(default_factory=Constraints)

    def __post_init__(self) -> None:
        if not is_int(self.frame_skip) or not 1 <= self.frame_skip <= MAX_FRAME_SKIP:
            raise InvalidInputError(
                f"frame_skip must be an int in [1, {MAX_FRAME_SKIP}] (physics steps per agent "
                f"step), got {self.frame_skip!r}"
            )
        _set(self, "frame_skip", int(self.frame_skip))
        _set(self, "dt", check_dt(self.dt))
        _choice("start", self.start, STARTS)
        _set(self, "reward", _typed("reward", self.reward, TrackingReward, TrackingReward()))
        _set(self, "constraints",
             _typed("constraints", self.constraints, Constraints, Constraints()))  # fmt: skip
        # a bad one fails here, named; the resolved objects are kept (not fields: the
        # config holds the specs as given), so the env builds them no second time
        _set(self, "_resolved", (make_disturbance(self.disturbance),
                                 make_trajectory(self.trajectory)))  # fmt: skip

    @property
    def resolved_disturbance(self):
        """The :class:`~rrr3_gym.disturbances.Disturbance` of ``disturbance``."""
        return self._resolved[0]

    @property
    def resolved_trajectory(self):
        """The :class:`~rrr3_gym.trajectories.Trajectory` of ``trajectory``."""
        return self._resolved[1]


@dataclass(frozen=True)
class RobotConfig(_Config):
    """Which robot runs: the nominal ``params`` (an :class:`RRR3Params` or a dict of its
    fields) and its ``realism`` (a :class:`rrr3_gym.realism.Realism`, a preset name or a
    dict of its fields: sensors, actuators, friction, payload, per-episode randomization),
    stored resolved."""

    params: RRR3Params = field(default_factory=RRR3Params)
    realism: _realism.Realism = field(default_factory=lambda: _realism.resolve("ideal"))

    def __post_init__(self) -> None:
        _set(self, "params", _typed("params", self.params, RRR3Params, None) or RRR3Params())
        realism = self.realism
        if isinstance(realism, dict):
            realism = from_dict(_realism.Realism, realism)
        _set(self, "realism", _realism.resolve(realism))


@dataclass(frozen=True)
class ActionConfig(_Config):
    """What the action drives. ``controller``: None (the action is the joint torque,
    ``action_scale`` [Nm] per unit), a registered law name (its torque plus a residual of
    ``residual_scale`` [Nm] per unit), or a controller object (:class:`controllers.Controller`;
    it has no dict form). ``options``: the law's configurations by their env keywords
    (``{"afcail_config": AFCAILConfig(...)}``; :mod:`controllers.registry`). Inertia laws:
    ``initial_inertia`` None (the config's), a (3,) [kg m^2] or ``"random"``;
    ``keep_learned_inertia`` None (the config's) or a bool. A value of another mode is an
    error, never ignored; None means the default."""

    controller: object = None
    residual_scale: float | None = None
    action_scale: float | None = None
    initial_inertia: object = None
    keep_learned_inertia: bool | None = None
    options: dict = field(default_factory=dict, hash=False)

    def __post_init__(self) -> None:
        c = self.controller
        if c is None or isinstance(c, str):
            _choice("controller", c, controllers())
        elif not (callable(c) and callable(getattr(c, "reset", None))):
            raise InvalidInputError(
                f"controller must be None, one of {controllers()[1:]} or an object with "
                f"reset(mask) and the controllers.Controller call, got {c!r}"
            )
        for name in ("residual_scale", "action_scale"):
            value = getattr(self, name)
            if value is not None:
                _set(self, name, _positive(name, value, "Nm"))
        self._check_modes()
        _set(self, "options", self._checked_options(dict(self.options)))
        _set(self, "initial_inertia", self._checked_inertia(self.initial_inertia))
        k = self.keep_learned_inertia
        if k is not None and not isinstance(k, (bool, np.bool_)):
            raise InvalidInputError(f"keep_learned_inertia must be True, False or None, got {k!r}")
        if k is not None:
            _set(self, "keep_learned_inertia", bool(k))

    # ---- derived
    @property
    def law(self):
        """The registry entry of a named law, else None."""
        return law_registry.get(self.controller) if isinstance(self.controller, str) else None

    @property
    def base(self) -> bool:
        """A base controller runs (the action is a residual)."""
        return self.controller is not None

    @property
    def scale(self) -> float:
        """[Nm] per action unit: the residual's with a base controller, else the torque's."""
        if self.base:
            return DEFAULT_RESIDUAL_SCALE if self.residual_scale is None else self.residual_scale
        return DEFAULT_ACTION_SCALE if self.action_scale is None else self.action_scale

    def law_config(self):
        """The named law's configuration (its ``env_config`` of :attr:`options`; the
        ``keep_learned_inertia`` override applied), else None."""
        law = self.law
        if law is None:
            return None
        cfg = law.env_config(**{k: self.options.get(k) or cls() for k, cls in law.options.items()})
        if self.keep_learned_inertia is not None:
            cfg = law.module.with_keep_learned_inertia(cfg, self.keep_learned_inertia)
        return cfg

    # ---- checks
    def _check_modes(self) -> None:
        """No silent options: a value for another mode is an error."""
        names = law_registry.names()
        _, learning = _inertia_laws()
        for name, value, modes in (
            ("residual_scale", self.residual_scale, names),
            ("action_scale", self.action_scale, (None,)),
            ("keep_learned_inertia", self.keep_learned_inertia, learning),
        ):
            if value is not None and self.controller not in modes:
                raise InvalidInputError(
                    f"{name} is only used with controller in {list(modes)}, got "
                    f"controller={self.controller!r}"
                )

    def _checked_options(self, options: dict) -> dict:
        """The law's configurations by keyword (``ENV_OPTIONS``; dicts rebuilt); a keyword of
        another law is an error, an unknown one a TypeError. None values are dropped."""
        own = self.law.options if self.law is not None else {}
        out = {}
        for key, value in options.items():
            if key in own:
                if value is not None:
                    out[key] = _typed(key, value, own[key], None)
                continue
            users = [m for m in law_registry.names() if key in law_registry.get(m).options]
            if not users:
                raise TypeError(f"unexpected keyword argument {key!r}")
            if value is not None:
                raise InvalidInputError(
                    f"{key} is only used with controller in {users}, got "
                    f"controller={self.controller!r}"
                )
        return out

    def _checked_inertia(self, value):
        if value is None:
            return None
        inertia_laws, learning_laws = _inertia_laws()
        if isinstance(value, str):
            if value != "random" or self.controller not in learning_laws:
                raise InvalidInputError(
                    f"initial_inertia must be None, a (3,) array [kg m^2] (controller in "
                    f"{inertia_laws}), or 'random' (controller in {learning_laws}), got "
                    f"{value!r} with controller={self.controller!r}"
                )
            return "random"
        if self.controller not in inertia_laws:
            raise InvalidInputError(
                f"initial_inertia is only used with controller in {inertia_laws}, got "
                f"controller={self.controller!r}"
            )
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(
                f"initial_inertia must be a (3,) array [kg m^2], None or 'random', got {value!r}"
            ) from exc
        if arr.shape != (3,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
            raise InvalidInputError(
                f"initial_inertia must be 3 positive finite values [kg m^2], got {value!r}"
            )
        return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class EnvConfig(_Config):
    """One environment's configuration: ``task``, ``robot`` and ``action`` (each a config
    object or a dict of its fields). Checks what joins them: the realism's latencies and the
    law's filters against ``task.dt``."""

    task: TaskConfig = field(default_factory=TaskConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    action: ActionConfig = field(default_factory=ActionConfig)

    def __post_init__(self) -> None:
        for name, cls in (("task", TaskConfig), ("robot", RobotConfig), ("action", ActionConfig)):
            value = getattr(self, name)
            if isinstance(value, dict):
                value = cls.from_dict(value)
            if not isinstance(value, cls):
                raise TypeError(f"{name} must be a {cls.__name__} or a dict of its fields, got "
                                f"{type(value).__name__}")  # fmt: skip
            _set(self, name, value)
        self._check_dt()

    def _check_dt(self) -> None:
        dt = self.task.dt
        self.robot.realism.check_dt(dt)  # latencies (whole, not too long), friction
        # the law's configuration against the step it runs at (every physics step), e.g.
        # AFC's acceleration filter cut-off at most Nyquist
        a = self.action
        law = a.law
        if law is not None:
            module, cfg = law.module, a.law_config()
        elif isinstance(a.controller, CompiledController):
            module, cfg = a.controller.law, a.controller._config
        else:
            return
        check_step = getattr(module, "check_step", None)
        if check_step is not None:
            check_step(cfg, dt)

    # ---- the one mapping of the flat keyword arguments
    @classmethod
    def from_kwargs(cls, **flat) -> EnvConfig:
        """The configuration of Gymnasium's flat keyword arguments (the env's table; their
        defaults are :func:`flat_defaults`): the fields of :class:`TaskConfig` and of
        :class:`ActionConfig`, ``params`` and ``realism``; ``sensors``, ``actuators``,
        ``friction``, ``payload``, ``randomize`` override parts of the ``realism`` preset
        (:func:`rrr3_gym.realism.resolve`); every other keyword is a law's option
        (``pid_gains``, ``afcail_config``, ...)."""
        parts = {k: flat.pop(k) for k in _REALISM_OVERRIDES if k in flat}
        task = TaskConfig(**{k: flat.pop(k) for k in _TASK_KEYS if k in flat})
        named = {k: flat.pop(k) for k in _ACTION_KEYS if k in flat}
        params, realism = (flat.pop(k, v) for k, v in _ROBOT_DEFAULTS.items())
        if isinstance(realism, dict):
            realism = from_dict(_realism.Realism, realism)
        action = ActionConfig(**named, options=flat)
        robot = RobotConfig(params=params, realism=_realism.resolve(realism, **parts))
        return cls(task=task, robot=robot, action=action)

    def to_kwargs(self) -> dict:
        """The flat keyword arguments of this configuration (``from_kwargs`` of them gives it
        back): every field given, the realism whole."""
        t, a = self.task, self.action
        out = {f.name: getattr(t, f.name) for f in fields(t)}
        out.update(params=self.robot.params, realism=self.robot.realism)
        out.update({f.name: getattr(a, f.name) for f in fields(a) if f.name != "options"})
        out.update(a.options)
        return out


_REALISM_OVERRIDES = ("sensors", "actuators", "friction", "payload", "randomize")
"""Flat keywords that override a part of the realism preset."""
_TASK_KEYS = tuple(f.name for f in fields(TaskConfig))
_ROBOT_DEFAULTS = {"params": None, "realism": "ideal"}
"""The flat keywords of :class:`RobotConfig` and their defaults (the paper's robot, ideal)."""
_ACTION_KEYS = tuple(f.name for f in fields(ActionConfig) if f.name != "options")


def flat_defaults() -> dict:
    """The defaults of :meth:`EnvConfig.from_kwargs`'s flat keywords, from the fields
    themselves (None where a field's default is built: the reward), ``params`` None (the
    paper's robot) and ``realism`` ``"ideal"``; the realism's part overrides and the laws'
    options come on top (None: the preset's part, the law's default)."""
    out = {f.name: None if f.default is MISSING else f.default for f in fields(TaskConfig)}
    out.update(_ROBOT_DEFAULTS)
    out.update({f.name: f.default for f in fields(ActionConfig) if f.name != "options"})
    return out
