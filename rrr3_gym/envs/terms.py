"""The per-step terms, declared once: the reward's (computed in the frame kernel) and the
constraints' (the costs), each a function of the frame's named quantities
(:data:`rrr3_gym.envs._frame_layout.QUANTITIES`, ``out[:, O_QUANTITIES + Q_*]``).

- :data:`REWARD_TERMS`: (name, info key, ``out`` offset) of each reward term; its formula is
  the compiled function beside it, and :func:`frame_reward` (called by the frame kernel for
  every robot that stepped) writes each term and their sum. The arithmetic is the reward's
  of :class:`~rrr3_gym.envs.configs.TrackingReward`, operation for operation.
- :data:`CONSTRAINT_TERMS`: one :class:`ConstraintTerm` per constraint, a signed value
  ``g(q, limit)`` <= 0 when satisfied (safe-control-gym's form) of the frame's quantities
  ``q`` (name -> (N,) array), in the unit of its limit; :func:`register` adds one (then
  ``Constraints(extra={name: limit})`` turns it on). The costs (:func:`costs`) are functions
  of these values: an indicator per agent step, or the violation's magnitude relative to
  the limit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from rrr3_gym._jit import JIT
from rrr3_gym.envs._frame_layout import (
    E_S_ORI,
    E_S_POS,
    E_W_EFF,
    E_W_ORI,
    E_W_POS,
    O_QUANTITIES,
    O_R_EFF,
    O_R_ORI,
    O_R_POS,
    O_REWARD,
    Q_EFFORT,
    Q_ORIENTATION_ERROR,
    Q_POSITION_ERROR,
    QUANTITIES,
)
from rrr3_gym.errors import InvalidInputError

__all__ = [
    "REWARD_TERMS",
    "CONSTRAINT_TERMS",
    "COST_MODES",
    "ConstraintTerm",
    "register",
    "quantities",
    "costs",
]


# --- the reward's terms ---------------------------------------------------------------------
@njit(**JIT)
def position_reward(e_p, w_p, s_p):
    """w_p exp(-e_p / s_p): e_p the position error [m] at the frame's end, s_p [m]."""
    return w_p * math.exp(-e_p / s_p)


@njit(**JIT)
def orientation_reward(e_o, w_o, s_o):
    """w_o exp(-|e_o| / s_o): e_o the orientation error [rad] at the frame's end."""
    return w_o * math.exp(-abs(e_o) / s_o)


@njit(**JIT)
def effort_reward(effort, w_e):
    """-w_e effort, effort = mean over the frame of mean_j (tau_j / s_tau)^2."""
    return -w_e * effort


REWARD_TERMS = (
    ("position", "reward_position", O_R_POS),
    ("orientation", "reward_orientation", O_R_ORI),
    ("effort", "reward_effort", O_R_EFF),
)
"""(name, info key, offset in ``out``) of each term of the reward, in the order of its sum."""


@njit(**JIT)
def frame_reward(ecfg, out, i):
    """The reward's terms of robot i from its quantities (``out[i, O_QUANTITIES + Q_*]``),
    each into its ``out`` entry (:data:`REWARD_TERMS`), and their sum into O_REWARD."""
    q = O_QUANTITIES
    r_pos = position_reward(out[i, q + Q_POSITION_ERROR], ecfg[E_W_POS], ecfg[E_S_POS])
    r_ori = orientation_reward(out[i, q + Q_ORIENTATION_ERROR], ecfg[E_W_ORI], ecfg[E_S_ORI])
    r_eff = effort_reward(out[i, q + Q_EFFORT], ecfg[E_W_EFF])
    out[i, O_R_POS] = r_pos
    out[i, O_R_ORI] = r_ori
    out[i, O_R_EFF] = r_eff
    out[i, O_REWARD] = r_pos + r_ori + r_eff


# --- the constraints' terms -----------------------------------------------------------------
@dataclass(frozen=True)
class ConstraintTerm:
    """One constraint: ``g(q, limit)`` [``unit``] <= 0 when satisfied, of the frame's
    quantities ``q`` (a dict name -> (N,) float array, :func:`quantities`) and its limit;
    ``limit_unit`` the limit's unit, ``low``/``high`` its accepted open range, ``meaning``
    one line for the docs. The info key of its cost is ``cost_<name>``."""

    name: str
    g: Callable
    unit: str
    limit_unit: str
    meaning: str
    low: float = 0.0
    high: float = math.inf


CONSTRAINT_TERMS: dict[str, ConstraintTerm] = {}
"""The declared constraint terms by name, in the order of ``info["constraint_values"]``."""


def register(term: ConstraintTerm) -> ConstraintTerm:
    """Declare ``term`` (its name new and an identifier); returns it."""
    if not isinstance(term, ConstraintTerm):
        raise InvalidInputError(f"term must be a ConstraintTerm, got {type(term).__name__}")
    if not term.name.isidentifier() or term.name in CONSTRAINT_TERMS:
        raise InvalidInputError(
            f"term.name must be a new identifier (declared: {list(CONSTRAINT_TERMS)}), got "
            f"{term.name!r}"
        )
    CONSTRAINT_TERMS[term.name] = term
    return term


register(
    ConstraintTerm(
        "torque",
        lambda q, lim: q["peak_torque"] - lim,
        "Nm",
        "Nm",
        "max over the frame of |applied torque| of any motor, minus the torque limit",
    )
)
register(
    ConstraintTerm(
        "joint_speed",
        lambda q, lim: q["peak_joint_speed"] - lim,
        "rad/s",
        "rad/s",
        "max over the frame of |theta_dot| of any motor, minus the joint-speed limit",
    )
)
register(
    ConstraintTerm(
        "parallel",
        lambda q, lim: lim - q["min_parallel_conditioning"],
        "-",
        "-",
        "eps minus the smallest sigma_min / sigma_max of the parallel Jacobian A_n (type II)",
        high=1.0,
    )
)
register(
    ConstraintTerm(
        "serial",
        lambda q, lim: lim - q["min_elbow_margin"],
        "rad",
        "rad",
        "delta minus the smallest distance of a passive elbow angle from 0 or pi (type I)",
        high=0.5 * math.pi,
    )
)
register(
    ConstraintTerm(
        "tube",
        lambda q, lim: 1e3 * q["peak_position_error"] - lim,
        "mm",
        "mm",
        "max over the frame of the position error, minus the tracking tube's radius",
    )
)

COST_MODES = ("indicator", "magnitude")
"""``indicator``: cost_<term> = 1 in an agent step whose worst g > 0, else 0 (Safety-
Gymnasium's); ``magnitude``: max(g, 0) / limit (the violation relative to its limit)."""


def quantities(out: np.ndarray) -> dict[str, np.ndarray]:
    """The frame's quantities of ``out`` (N, OUT_SIZE) by name, each (N,) (views)."""
    return {name: out[:, O_QUANTITIES + k] for k, (name, *_) in enumerate(QUANTITIES)}


def costs(out: np.ndarray, limits: tuple, mode: str) -> tuple[np.ndarray, np.ndarray]:
    """(g (N, T), cost_<term> (N, T)) of the terms ``limits`` ((name, limit) pairs) from
    the quantities in ``out``: g each term's worst signed value over the frame, the costs
    by ``mode`` (:data:`COST_MODES`)."""
    q = quantities(out)
    n = out.shape[0]
    g = np.empty((n, len(limits)))
    for k, (name, limit) in enumerate(limits):
        g[:, k] = CONSTRAINT_TERMS[name].g(q, limit)
    if mode == "indicator":
        c = (g > 0.0).astype(np.float64)
    else:
        lim = np.array([limit for _, limit in limits], dtype=np.float64)
        c = np.maximum(g, 0.0) / lim
    return g, c
