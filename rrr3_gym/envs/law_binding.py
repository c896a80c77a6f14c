"""The law-binding part of :class:`~rrr3_gym.envs.core.TrackingCore`: which control law the
frame kernel runs at every physics step, with which configuration and on which state.

A registered law (:mod:`controllers.registry`) and ``controller=None`` (the action is the
torque) run inside the one compiled kernel; a :class:`controllers.CompiledController` object
runs its own compiled law on its own (shared) state; any other controller object is called
from Python before each physics step (:meth:`TrackingCore._step_python`).
"""

from __future__ import annotations

import numpy as np

from controllers import CompiledController
from controllers import external as _external_law  # a Python controller object
from controllers import registry as law_registry
from controllers import torque as _torque_law  # the law of controller=None
from rrr3_gym.envs.configs import ActionConfig
from rrr3_gym.errors import InvalidInputError

__all__ = ["LawBinding"]


class LawBinding:
    """The law of ``action`` (an :class:`ActionConfig`) for ``num_envs`` robots of the
    nominal robot ``params``: its kernel law and token, its packed configuration ``ccfg``,
    the per-robot state rows ``ctrl``, the observation fields it adds, and its inertia."""

    def __init__(self, action: ActionConfig, num_envs: int, params) -> None:
        self.config = action
        self.controller = obj = action.controller
        self.controller_object = None if obj is None or isinstance(obj, str) else obj
        if self.controller_object is not None:
            self._check_object(self.controller_object, num_envs)
        self.law = action.law
        self.law_config = action.law_config()
        self.base = action.base
        self.scale = action.scale
        compiled_object = isinstance(self.controller_object, CompiledController)
        if self.law is not None:
            module = self.law.module
        elif compiled_object:  # its own compiled law, on its own state (compiled speed)
            module = obj.law
        else:
            module = _external_law if self.base else _torque_law
        self.python = self.base and self.law is None and not compiled_object
        self.token = law_registry.token_of(module)  # the module by token: copies pickle it
        self.kernel_law = law_registry.kernel_law(module)  # compiled once for the built-ins
        self.observation = tuple(getattr(module, "OBSERVATION", ()))
        if self.law is not None:
            self.ccfg = self.law.pack(self.law_config, params)
        else:
            self.ccfg = obj._cfg if compiled_object else module.pack()
        # a compiled object's state is shared: its diagnostics() follow the run
        self.ctrl = obj._state if compiled_object else np.zeros((num_envs, int(module.STATE_SIZE)))
        self._setup_inertia(action, num_envs)

    @property
    def module(self):
        """The law's module (:mod:`controllers.registry`'s contract)."""
        return law_registry.token_module(self.token)

    def _setup_inertia(self, action: ActionConfig, n: int) -> None:
        self.has_inertia = self.law is not None and self.law.has_inertia  # info: IN, learning
        self.learns = self.has_inertia and self.law.learns
        if self.has_inertia:  # state offsets of IN and the learning flag (info, obs)
            self.s_in, self.s_learning = self.module.S_IN, self.module.S_LEARNING
        self.keep_learned_inertia = self.learns and self.module.keeps_learned_inertia(
            self.law_config
        )
        spec = action.initial_inertia  # None, a (3,) tuple or "random" (checked)
        if isinstance(spec, tuple):
            spec = np.asarray(spec, dtype=np.float64)
        if spec is None and self.has_inertia:
            spec = np.asarray(self.module.initial_inertia(self.law_config), dtype=np.float64)
        self.initial_inertia_spec = spec
        self.initial_inertia = np.zeros((n, 3))  # IN at the start of an episode [kg m^2]

    @staticmethod
    def _check_object(obj, n: int) -> None:
        """An object as ``controller`` serves ``n`` robots (``num_robots`` None or 1 for
        one, N for N)."""
        robots = getattr(obj, "num_robots", None)
        if (robots is None and n != 1) or (robots is not None and robots != n):
            raise InvalidInputError(
                f"controller.num_robots must be {'None or 1' if n == 1 else n} for {n} "
                f"robot(s), got {robots!r}"
            )

    # ---- episodes
    def draw(self, rng, restore: bool):
        """The initial IN of one robot's episode (None: no inertia, or it is kept): a new
        draw from ``rng`` for ``"random"`` when ``restore``."""
        if not self.has_inertia:
            return None
        if isinstance(self.initial_inertia_spec, str):  # "random": a new draw
            if restore:
                lo, hi = self.module.random_range(self.law_config)
                return rng.uniform(lo, hi, size=3)
            return None
        return self.initial_inertia_spec

    def reset(self, mask: np.ndarray, restore: np.ndarray) -> None:
        """The law's state rows of the robots in ``mask`` at an episode's start; IN from
        :attr:`initial_inertia` where ``restore`` (else the learned one is kept)."""
        if self.has_inertia:
            m = self.module
            self.ctrl[mask, m.S_IN0 : m.S_IN0 + 3] = self.initial_inertia[mask]
            self.ctrl[restore, m.S_IN : m.S_IN + 3] = self.initial_inertia[restore]
        obj = self.controller_object
        if obj is not None:  # its own reset (a compiled object resets the shared rows)
            obj.reset(mask if obj.num_robots is not None else None)
        if obj is None or self.python:
            law_registry.token_module(self.token).reset(self.ctrl, mask, self.law_config)

    # ---- views
    @property
    def inertia(self) -> np.ndarray:
        """(N, 3) current IN [kg m^2] (laws with an estimated inertia)."""
        return self.ctrl[:, self.s_in : self.s_in + 3]

    @property
    def learning(self) -> np.ndarray:
        """(N,) bool: IN is being learned (AFCAIL; always False for AFC)."""
        if not self.learns:
            return np.zeros(self.ctrl.shape[0], dtype=bool)
        return self.ctrl[:, self.s_learning] != 0.0
