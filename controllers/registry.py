"""The controller registry: a compiled control law is one module plus one :func:`register`.

A law module (``controllers/pid.py`` is the smallest example; the contract in full is in
:mod:`controllers._base`) exports

- ``STATE_SIZE``: floats of per-robot state (declared with :func:`rrr3_gym._layout.offsets`);
- ``pack(config, nominal) -> np.ndarray``: the float64 configuration vector;
- ``reset(state, mask, config) -> None``: per-episode reset of the rows in ``mask``;
- ``update``: the compiled per-robot update (:data:`UPDATE_SIGNATURE`);

and optionally

- ``ENV_OPTIONS``: ``{env keyword: config class}`` the env accepts for this law (default
  ``{"<name>_config": <the module's one frozen config dataclass>}``), and
  ``env_config(**options)`` turning those keyword values (``None`` -> the class's default)
  into the ``config`` given to ``pack`` / ``reset`` (default: the one option's value);
- ``make_controller(config, *, num_robots, **kwargs)``: the batched object (default: the
  module's one ``CompiledController`` class called as ``cls(config, num_robots=...)``),
  used by ``agents.scripted``;
- ``OBSERVATION``: rows ``(name, state offset or -1 for 0, size, scale, unit)`` appended to
  the env's observation after its 23 base entries (default: none);
- ``S_IN``, ``S_IN0``, ``S_LEARNING`` and ``initial_inertia(config)``: offsets of an
  estimated inertia IN (3), its initial value (3) and a learning flag, and IN at a reset,
  for laws with an estimated inertia (AFC's ``IN``: the env reports them in ``info``,
  accepts ``initial_inertia`` and writes ``S_IN0`` before the law's ``reset``); a law that
  learns IN also sets ``LEARNS = True`` and exports ``random_range(config)``,
  ``keeps_learned_inertia(config)`` and ``with_keep_learned_inertia(config, value)``
  (the env's ``initial_inertia="random"`` and ``keep_learned_inertia``).

How the env's frame kernel reaches a law: :mod:`controllers._dispatch`.
"""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass

import numpy as np

from controllers._base import CompiledController, LawController
from controllers._dispatch import (  # noqa: F401  (the dispatch's names, here too)
    BUILTIN_LAWS,
    UPDATE_SIGNATURE,
    Law,
    LawType,
    call_law,
    kernel_law,
    token_module,
    token_of,
    update_batch,
)
from rrr3_gym.errors import InvalidInputError, InvalidParameterError

__all__ = [
    "register",
    "on_register",
    "get",
    "names",
    "token_of",
    "LawSpec",
    "Law",
    "call_law",
    "kernel_law",
    "BUILTIN_LAWS",
    "update_batch",
]

_REQUIRED = ("STATE_SIZE", "pack", "reset", "update")


@dataclass(frozen=True)
class LawSpec:
    """A registered control law (:func:`register`)."""

    name: str
    module: object
    token: Law
    options: dict
    """env keyword -> config class (``ENV_OPTIONS``)."""
    env_config: object
    """``env_config(**options) -> config`` (options with ``None`` replaced by defaults)."""
    observation: tuple = ()
    """``OBSERVATION`` rows (name, state offset or -1, size, scale, unit)."""
    has_inertia: bool = False
    """The law has an estimated inertia IN (``S_IN``, ``S_IN0``, ``S_LEARNING``)."""
    learns: bool = False
    """The law learns IN (``LEARNS``)."""

    def __reduce__(self):
        # by name (a module cannot be pickled): an env's copy or a pickle in another
        # process finds the law in that process's registry (a law a user registered must be
        # registered there too; get() names the registered ones otherwise)
        return (get, (self.name,))

    @property
    def state_size(self) -> int:
        return int(self.module.STATE_SIZE)

    def pack(self, config, nominal) -> np.ndarray:
        cfg = np.ascontiguousarray(self.module.pack(config, nominal), dtype=np.float64)
        if cfg.ndim != 1 or cfg.size == 0:
            raise InvalidParameterError(
                f"{self.name}.pack must return a non-empty 1-D float array, got shape {cfg.shape}"
            )
        return cfg

    def reset(self, state: np.ndarray, mask: np.ndarray, config) -> None:
        self.module.reset(state, mask, config)

    def make_controller(self, config, *, num_robots=None, **kwargs):
        """The law's batched object for ``config`` (the env's, :attr:`env_config`):
        the module's ``make_controller(config, num_robots=..., **kwargs)``, else its one
        :class:`controllers.CompiledController` class called as ``cls(config,
        num_robots=...)``, else the generic :class:`controllers._base.LawController`."""
        make = getattr(self.module, "make_controller", None)
        if make is not None:
            return make(config, num_robots=num_robots, **kwargs)
        found = [
            v for v in vars(self.module).values()
            if isinstance(v, type) and issubclass(v, CompiledController)
            and v.__module__ == self.module.__name__
        ]  # fmt: skip
        if len(found) > 1:
            raise InvalidParameterError(
                f"law {self.name!r}: give make_controller(config, num_robots=...) in its "
                f"module (found {len(found)} CompiledController classes)"
            )
        if not found:  # the generic wrapper of the module's update
            return LawController(self.module, config, num_robots=num_robots, **kwargs)
        return found[0](config, num_robots=num_robots, **kwargs)


_LAWS: dict[str, LawSpec] = {}


def _config_class(name: str, module):
    """The module's one frozen dataclass defined in it (its config)."""
    found = [
        v for v in vars(module).values()
        if isinstance(v, type) and dataclasses.is_dataclass(v)
        and v.__module__ == module.__name__ and v.__dataclass_params__.frozen
    ]  # fmt: skip
    if len(found) != 1:
        raise InvalidParameterError(
            f"law {name!r}: give ENV_OPTIONS in its module (found {len(found)} frozen config "
            f"dataclasses: {[c.__name__ for c in found]})"
        )
    return found[0]


def register(name: str, module) -> LawSpec:
    """Register the law ``module`` (module docstring; or the module of a :class:`LawSpec`)
    as ``controller=name`` of the env and the gym id ``RRR3Track<NAME>-v0``.

    Re-registering a name replaces it (an ``importlib.reload`` of the module)."""
    if not isinstance(name, str) or not name.isidentifier() or name != name.lower():
        raise InvalidParameterError(f"name must be a lower-case identifier, got {name!r}")
    if isinstance(module, LawSpec):
        module = module.module
    missing = [a for a in _REQUIRED if not hasattr(module, a)]
    if missing:
        raise InvalidParameterError(
            f"law module {getattr(module, '__name__', module)!r} lacks {missing} "
            f"(a law exports {list(_REQUIRED)}; the update is {UPDATE_SIGNATURE})"
        )
    options = getattr(module, "ENV_OPTIONS", None)
    if options is None:
        options = {f"{name}_config": _config_class(name, module)}
    options = dict(options)
    env_config = getattr(module, "env_config", None)
    if env_config is None:
        if len(options) != 1:
            raise InvalidParameterError(
                f"law {name!r}: several ENV_OPTIONS {list(options)} need env_config(**options)"
            )
        (key,) = options

        def env_config(**values):
            return values[key]

    has_inertia = all(
        hasattr(module, a) for a in ("S_IN", "S_IN0", "S_LEARNING", "initial_inertia")
    )
    spec = LawSpec(
        name=name, module=module, token=token_of(module), options=options,
        env_config=env_config, observation=tuple(getattr(module, "OBSERVATION", ())),
        has_inertia=has_inertia, learns=has_inertia and bool(getattr(module, "LEARNS", False)),
    )  # fmt: skip
    _LAWS[name] = spec
    for listener in _LISTENERS:
        listener(name)
    return spec


_LISTENERS: list = []


def unregister(name: str) -> None:
    """Remove the law ``name`` (and its entries of ``rrr3_gym.TASKS`` and
    ``REALISTIC_TASKS``; the gym ids stay)."""
    get(name)
    del _LAWS[name]
    for table in ("TASKS", "REALISTIC_TASKS"):
        tasks = getattr(sys.modules.get("rrr3_gym"), table, None)
        if tasks is not None:
            tasks.pop(name, None)


def on_register(listener) -> None:
    """Call ``listener(name)`` for every registered law name, now and at each later
    :func:`register` (``rrr3_gym`` registers a gym id per law this way)."""
    _LISTENERS.append(listener)
    for name in names():
        listener(name)


def get(name: str) -> LawSpec:
    """The registered law ``name`` (InvalidInputError naming the registered ones)."""
    if not isinstance(name, str) or name not in _LAWS:
        raise InvalidInputError(f"controller must be None or one of {names()}, got {name!r}")
    return _LAWS[name]


def names() -> list[str]:
    """The registered law names, in registration order."""
    return list(_LAWS)
