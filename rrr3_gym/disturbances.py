"""Disturbance torques on the three actuated joints (paper, Section 4).

A disturbance is a small immutable object ``d`` with

- ``d(t) -> (3,)`` joint torques [Nm] at time ``t`` [s] (time since the episode's reset);
  an array ``t`` of shape ``(...)`` gives ``(..., 3)`` (the same disturbance at many times);
- ``d.sample(rng) -> Disturbance``: a concrete disturbance. Concrete disturbances return
  ``self``; randomized specifications (:class:`HarmonicRange`, :class:`OneOf`) draw one from
  the ``numpy.random.Generator``. An environment therefore always does, at reset,
  ``d = spec.sample(self.np_random)`` and calls ``d(t)`` during the episode;
- ``d.is_random``: whether :meth:`sample` draws anything.

The paper's disturbance is ``tau_h = 15 sin(t)`` Nm on each of the three joints
(Section 4): :data:`PAPER`. :func:`make_disturbance` resolves the ``disturbance=`` argument
of the environment: ``None``/``"none"``, a name from :data:`NAMES`, a disturbance object, or
any callable ``d(t) -> (3,)``.

Named scenarios (:data:`NAMES`):

==================  =========================================================================
``"none"``          zero torque
``"paper"``         ``15 sin t`` on each joint (Section 4)
``"paper_half"``    ``7.5 sin t`` on each joint
``"paper_x2"``      ``30 sin t`` on each joint
``"retrigger"``     ``15 sin t`` for ``t < 5 s``, then ``30 sin t + 5`` (a *new* disturbance
                    after one path period, to retrigger the iterative learning, Section 3.3;
                    needs an episode longer than 5 s). Constants ``RETRIGGER_*``.
``"random"``        :data:`RANDOM`: ``A sin(w t + c)`` equal on the three joints, drawn at each
                    reset with ``A ~ U(0, 30) Nm``, ``w ~ U(0.5, 2) rad/s``,
                    ``c ~ U(0, 2 pi)`` (training distribution for robust policies)
==================  =========================================================================

Held-out scenarios (:data:`HELD_OUT`, also accepted by name) lie *outside* the ``"random"``
training family, for evaluating learned policies on disturbances they never saw:

=========================  ==================================================================
``"heldout_fast"``         ``15 sin 3t`` on each joint: frequency 3 rad/s, above the 0.5-2
                           rad/s training range
``"heldout_phased"``       ``15 sin(t + 2 pi (i - 1) / 3)`` on joint i: per-joint phases (the
                           training family is equal on the three joints)
``"heldout_step"``         zero, then a constant ``(8, -8, 8)`` Nm from ``t = 2.5 s``: not
                           harmonic
``"heldout_two_tone"``     ``10 sin t + 5 sin 5t`` on each joint: two frequencies at once
=========================  ==================================================================
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from rrr3_gym._validate import check_bool, is_real
from rrr3_gym.errors import InvalidInputError

__all__ = [
    "Disturbance",
    "Zero",
    "Harmonic",
    "Step",
    "Switch",
    "Sum",
    "CallableDisturbance",
    "HarmonicRange",
    "OneOf",
    "Batched",
    "make_disturbance",
    "PAPER",
    "RANDOM",
    "NAMES",
    "HELD_OUT",
    "RETRIGGER_TIME",
    "RETRIGGER_AMPLITUDE",
    "RETRIGGER_OFFSET",
]


# --- validation helpers -------------------------------------------------------------------


def _as_time(t) -> np.ndarray:
    """``t`` [s] as a float64 array of any shape (0-d for a scalar)."""
    try:
        arr = np.asarray(t, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"t must be a time in s (a number or an array), got {t!r}") from exc
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"t must be finite (s), got {t!r}")
    return arr


def _vec3(name: str, value, unit: str) -> np.ndarray:
    """A scalar or a (3,) per-joint value as a read-only float64 (3,) array."""
    if isinstance(value, bool):
        raise InvalidInputError(
            f"{name} must be a number or (3,) per-joint values [{unit}], got {value!r}"
        )
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"{name} must be a number or (3,) per-joint values [{unit}], got {value!r}"
        ) from exc
    if arr.shape not in ((), (3,)):
        raise InvalidInputError(
            f"{name} must be a number or (3,) per-joint values [{unit}], got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be finite [{unit}], got {arr.tolist()}")
    arr = np.broadcast_to(arr, (3,)).copy()
    arr.setflags(write=False)
    return arr


def _scalar(name: str, value, unit: str, positive: bool = False) -> float:
    """A real, finite (and with ``positive``, > 0) number as a float."""
    if not is_real(value):
        raise InvalidInputError(f"{name} must be a real number [{unit}], got {value!r}")
    v = float(value)
    if not math.isfinite(v) or (positive and v <= 0.0):
        kind = "positive and finite" if positive else "finite"
        raise InvalidInputError(f"{name} must be {kind} [{unit}], got {v}")
    return v


def _call_elementwise(fn, t: np.ndarray, what: str, expected: str) -> np.ndarray:
    """``fn(t_k)`` for every element of ``t`` (a user function of a scalar time [s]), each
    return value checked to be (3,) and finite; result ``t.shape + (3,)``. ``what`` names the
    function and ``expected`` the meaning of its (3,) values in error messages."""
    rows = []
    for tk in t.ravel().tolist():
        value = fn(tk)
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(
                f"{what} returned {value!r} at t={tk}; expected {expected}"
            ) from exc
        if arr.shape != (3,):
            raise InvalidInputError(
                f"{what} returned shape {arr.shape} at t={tk}; expected {expected}"
            )
        if not np.all(np.isfinite(arr)):
            raise InvalidInputError(f"{what} returned non-finite {arr.tolist()} at t={tk}")
        rows.append(arr)
    return np.stack(rows).reshape(t.shape + (3,)) if rows else np.zeros(t.shape + (3,))


def _check_rng(rng) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise TypeError(
            f"rng must be a numpy.random.Generator (e.g. env.np_random), got {type(rng).__name__}"
        )
    return rng


# --- concrete disturbances ----------------------------------------------------------------


class Disturbance:
    """Base class: joint torques ``d(t)`` [Nm], ``(3,)`` for scalar ``t``, ``(..., 3)`` for an
    array ``t`` [s]. Subclasses implement :meth:`_evaluate` on a float64 array ``t``."""

    is_random: bool = False
    """Whether :meth:`sample` draws from the generator (randomized specifications)."""

    def __call__(self, t) -> np.ndarray:
        return self._evaluate(_as_time(t))

    def _evaluate(self, t: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def sample(self, rng: np.random.Generator) -> Disturbance:
        """A concrete disturbance for one episode; a concrete one returns ``self``."""
        _check_rng(rng)
        return self

    def __add__(self, other) -> Sum:
        if not isinstance(other, Disturbance):
            return NotImplemented
        return Sum(self, other)

    def __repr__(self) -> str:
        # Compact: a per-joint array that is equal on the three joints prints as one number.
        if not dataclasses.is_dataclass(self):
            return f"{type(self).__name__}()"
        parts = []
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                v = float(v[0]) if np.all(v == v[0]) else v.tolist()
            parts.append(f"{f.name}={v!r}")
        return f"{type(self).__name__}({', '.join(parts)})"

    def __radd__(self, other):
        # builtin sum() starts from 0
        if isinstance(other, numbers.Number) and other == 0:
            return self
        return NotImplemented


@dataclass(frozen=True, eq=False, repr=False)
class Zero(Disturbance):
    """No disturbance: ``d(t) = 0`` Nm."""

    def _evaluate(self, t: np.ndarray) -> np.ndarray:
        return np.zeros(t.shape + (3,))


@dataclass(frozen=True, eq=False, repr=False)
class Harmonic(Disturbance):
    """``d_i(t) = offset_i + amplitude_i sin(frequency_i t + phase_i)`` [Nm], i = 1..3.

    The paper's ``tau_h = 15 sin t`` (Section 4) is ``Harmonic(15.0, 1.0)``. Each argument is
    a number (the same on the three joints) or a (3,) per-joint sequence.

    Args:
        amplitude: [Nm].
        frequency: angular frequency [rad/s] (not Hz).
        phase: [rad].
        offset: constant bias [Nm].
    """

    amplitude: np.ndarray
    frequency: np.ndarray = field(default=1.0)
    phase: np.ndarray = field(default=0.0)
    offset: np.ndarray = field(default=0.0)

    def __post_init__(self) -> None:
        units = {"amplitude": "Nm", "frequency": "rad/s", "phase": "rad", "offset": "Nm"}
        for name, unit in units.items():
            object.__setattr__(self, name, _vec3(name, getattr(self, name), unit))

    def _evaluate(self, t: np.ndarray) -> np.ndarray:
        return harmonic_torque(self.amplitude, self.frequency, self.phase, self.offset, t)


@dataclass(frozen=True, eq=False, repr=False)
class Step(Disturbance):
    """Constant torques that switch at ``time``: ``before`` for ``t < time``, ``after`` for
    ``t >= time`` [Nm] (each a number or (3,))."""

    time: float
    before: np.ndarray
    after: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "time", _scalar("time", self.time, "s"))
        object.__setattr__(self, "before", _vec3("before", self.before, "Nm"))
        object.__setattr__(self, "after", _vec3("after", self.after, "Nm"))

    def _evaluate(self, t: np.ndarray) -> np.ndarray:
        return np.where(t[..., None] >= self.time, self.after, self.before)


@dataclass(frozen=True, eq=False, repr=False)
class Switch(Disturbance):
    """Disturbance ``before`` for ``t < time`` [s] and ``after`` from then on (each resolved
    by :func:`make_disturbance`): a disturbance that changes during an episode."""

    time: float
    before: Disturbance
    after: Disturbance

    def __post_init__(self) -> None:
        object.__setattr__(self, "time", _scalar("time", self.time, "s"))
        object.__setattr__(self, "before", make_disturbance(self.before, name="before"))
        object.__setattr__(self, "after", make_disturbance(self.after, name="after"))

    @property
    def is_random(self) -> bool:  # type: ignore[override]
        return self.before.is_random or self.after.is_random

    def _evaluate(self, t: np.ndarray) -> np.ndarray:
        return np.where(
            t[..., None] >= self.time, self.after._evaluate(t), self.before._evaluate(t)
        )

    def sample(self, rng: np.random.Generator) -> Disturbance:
        _check_rng(rng)
        if not self.is_random:
            return self
        return Switch(self.time, self.before.sample(rng), self.after.sample(rng))


class Sum(Disturbance):
    """``d(t) = sum_k terms_k(t)`` [Nm]; also written ``d1 + d2``. Each term is resolved by
    :func:`make_disturbance` (names and callables are accepted); nested sums are flattened."""

    def __init__(self, *terms) -> None:
        flat: list[Disturbance] = []
        for k, term in enumerate(terms):
            d = make_disturbance(term, name=f"terms[{k}]")
            flat.extend(d.terms if isinstance(d, Sum) else (d,))
        if not flat:
            raise InvalidInputError("Sum needs at least one term, got none")
        self.terms: tuple[Disturbance, ...] = tuple(flat)

    @property
    def is_random(self) -> bool:  # type: ignore[override]
        return any(term.is_random for term in self.terms)

    def _evaluate(self, t: np.ndarray) -> np.ndarray:
        out = self.terms[0]._evaluate(t)
        for term in self.terms[1:]:
            out = out + term._evaluate(t)
        return out

    def sample(self, rng: np.random.Generator) -> Disturbance:
        _check_rng(rng)
        if not self.is_random:
            return self
        return Sum(*(term.sample(rng) for term in self.terms))

    def __repr__(self) -> str:
        return "Sum(" + ", ".join(repr(term) for term in self.terms) + ")"


class CallableDisturbance(Disturbance):
    """Wraps any user callable ``fn(t: float) -> (3,)`` joint torques [Nm].

    The callable is called once at construction (``t = 0``) so a wrong return value fails
    when the environment is built, not mid-episode; every later return value is checked too
    (shape (3,), finite). An array ``t`` is evaluated element by element. ``name`` is the
    argument named in error messages.
    """

    def __init__(self, fn: Callable[[float], np.ndarray], name: str = "disturbance") -> None:
        if not callable(fn):
            raise TypeError(f"{name} must be callable d(t) -> (3,) joint torques [Nm], got {fn!r}")
        self.fn = fn
        self.name = name
        self._evaluate(np.zeros(()))

    def _evaluate(self, t: np.ndarray) -> np.ndarray:
        return _call_elementwise(
            self.fn,
            t,
            f"{self.name}: callable {self.fn!r}",
            "(3,) joint torques [Nm] (use Harmonic/Step for equal torques on every joint)",
        )

    def __repr__(self) -> str:
        return f"CallableDisturbance({self.fn!r})"


# --- randomized specifications ------------------------------------------------------------


def _as_range(name: str, value, unit: str) -> tuple[float, float]:
    """A number (fixed) or a pair (lo, hi) with lo <= hi."""
    if is_real(value):
        v = _scalar(name, value, unit)
        return (v, v)
    try:
        lo, hi = value
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"{name} must be a number or a (lo, hi) range [{unit}], got {value!r}"
        ) from exc
    lo, hi = _scalar(f"{name}[0]", lo, unit), _scalar(f"{name}[1]", hi, unit)
    if lo > hi:
        raise InvalidInputError(f"{name} must satisfy lo <= hi [{unit}], got ({lo}, {hi})")
    return (lo, hi)


@dataclass(frozen=True, eq=False, repr=False)
class HarmonicRange(Disturbance):
    """A random :class:`Harmonic`: each parameter is drawn uniformly from its ``(lo, hi)``
    range at :meth:`sample` (a number means a fixed value).

    With ``per_joint=True`` each joint gets its own independent draw of every parameter
    (three draws per parameter); with ``per_joint=False`` one draw per parameter is shared by
    the three joints, like the paper's equal ``15 sin t`` on each joint. Draw order (fixed, so
    a seed reproduces a scenario): amplitude, frequency, phase, offset.

    Args:
        amplitude: ``(lo, hi)`` [Nm].
        frequency: ``(lo, hi)`` angular frequency [rad/s].
        phase: ``(lo, hi)`` [rad].
        offset: ``(lo, hi)`` [Nm].
        per_joint: independent draws per joint (True) or one shared draw (False).
    """

    amplitude: tuple[float, float] = (0.0, 30.0)
    frequency: tuple[float, float] = (0.5, 2.0)
    phase: tuple[float, float] = (0.0, 2.0 * math.pi)
    offset: tuple[float, float] = (0.0, 0.0)
    per_joint: bool = True

    is_random = True

    def __post_init__(self) -> None:
        units = {"amplitude": "Nm", "frequency": "rad/s", "phase": "rad", "offset": "Nm"}
        for name, unit in units.items():
            object.__setattr__(self, name, _as_range(name, getattr(self, name), unit))
        check_bool("per_joint", self.per_joint)

    def sample(self, rng: np.random.Generator) -> Harmonic:
        _check_rng(rng)
        size = 3 if self.per_joint else 1
        draws = {
            name: rng.uniform(*getattr(self, name), size=size)
            for name in ("amplitude", "frequency", "phase", "offset")
        }
        return (
            Harmonic(**draws) if self.per_joint else Harmonic(**{k: v[0] for k, v in draws.items()})
        )

    def _evaluate(self, t: np.ndarray) -> np.ndarray:
        raise TypeError(
            "HarmonicRange is a random specification: call .sample(rng) for a concrete "
            "disturbance, then evaluate that"
        )


class OneOf(Disturbance):
    """A random choice among ``options`` (each resolved by :func:`make_disturbance`, and
    itself sampled if random) with probabilities ``weights`` (default uniform)."""

    is_random = True

    def __init__(self, *options, weights=None) -> None:
        if not options:
            raise InvalidInputError("OneOf needs at least one option, got none")
        self.options = tuple(
            make_disturbance(o, name=f"options[{k}]") for k, o in enumerate(options)
        )
        if weights is None:
            w = np.full(len(options), 1.0 / len(options))
        else:
            try:
                w = np.asarray(weights, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise InvalidInputError(
                    f"weights must be {len(options)} non-negative numbers, got {weights!r}"
                ) from exc
            if (
                w.shape != (len(options),)
                or not np.all(np.isfinite(w))
                or np.any(w < 0)
                or w.sum() <= 0
            ):
                raise InvalidInputError(
                    f"weights must be {len(options)} non-negative numbers, not all 0, got {weights}"
                )
            w = w / w.sum()
        self.weights = w

    def sample(self, rng: np.random.Generator) -> Disturbance:
        _check_rng(rng)
        k = rng.choice(len(self.options), p=self.weights)
        return self.options[k].sample(rng)

    def _evaluate(self, t: np.ndarray) -> np.ndarray:
        raise TypeError(
            "OneOf is a random specification: call .sample(rng) for a concrete disturbance, "
            "then evaluate that"
        )

    def __repr__(self) -> str:
        return f"OneOf({', '.join(map(repr, self.options))}, weights={self.weights.tolist()})"


# --- batches --------------------------------------------------------------------------------


class Batched:
    """``n`` concrete disturbances evaluated together for a batched environment:
    ``batched(t)`` with ``t`` of shape ``(n,)`` (or a scalar shared by all) returns ``(n, 3)``
    with row ``i = disturbances[i](t[i])`` [Nm].

    When every member is a :class:`Harmonic` (or :class:`Zero`) the rows are computed in one
    vectorized expression; otherwise member by member.
    """

    def __init__(self, disturbances) -> None:
        ds = [make_disturbance(d, name=f"disturbances[{k}]") for k, d in enumerate(disturbances)]
        if not ds:
            raise InvalidInputError("Batched needs at least one disturbance, got none")
        for k, d in enumerate(ds):
            if d.is_random:
                raise InvalidInputError(
                    f"disturbances[{k}] is a random specification ({d!r}); sample it first"
                )
        self.disturbances = tuple(ds)
        self._harmonic = None
        coefficients = [harmonic_coefficients(d) for d in ds]
        if all(c is not None for c in coefficients):
            self._harmonic = tuple(np.stack(coefficients).transpose(1, 0, 2))  # 4 x (n, 3)

    def __len__(self) -> int:
        return len(self.disturbances)

    def __call__(self, t) -> np.ndarray:
        n = len(self.disturbances)
        t = np.broadcast_to(_as_time(t), (n,)) if np.ndim(t) == 0 else _as_time(t)
        if t.shape != (n,):
            raise InvalidInputError(f"t must be a scalar or shape ({n},) [s], got shape {t.shape}")
        if self._harmonic is not None:
            return harmonic_torque(*self._harmonic, t)
        return np.stack([d(ti) for d, ti in zip(self.disturbances, t, strict=True)])


def harmonic_coefficients(d: Disturbance) -> np.ndarray | None:
    """(4, 3) rows amplitude, frequency, phase, offset of a :class:`Harmonic` (zeros for
    :class:`Zero`, which is the harmonic with no amplitude), None for any other disturbance:
    what a batch needs to evaluate many of them in one :func:`harmonic_torque`."""
    if isinstance(d, Harmonic):
        return np.stack([d.amplitude, d.frequency, d.phase, d.offset])
    if isinstance(d, Zero):
        return np.zeros((4, 3))
    return None


def harmonic_torque(amplitude, frequency, phase, offset, t) -> np.ndarray:
    """``offset + amplitude sin(frequency t + phase)`` [Nm] with a trailing joint axis added
    to ``t`` [s]: coefficients (3,) and t (T,) give (T, 3); coefficients shaped for
    broadcasting against ``t[..., None]`` give the batch's shape."""
    return offset + amplitude * np.sin(frequency * t[..., None] + phase)


def make_disturbance(spec=None, *, name: str = "disturbance") -> Disturbance:
    """Resolve a disturbance specification.

    Args:
        spec: ``None`` or ``"none"`` (zero), a name from :data:`NAMES`, a
            :class:`Disturbance` (returned as is), or any callable ``d(t) -> (3,)`` joint
            torques [Nm] (wrapped in :class:`CallableDisturbance`, checked at ``t = 0``).
        name: the argument named in error messages.

    Raises:
        InvalidInputError: an unknown name, listing the accepted ones; a callable returning
            the wrong shape or non-finite torques.
        TypeError: any other type.
    """
    if spec is None:
        return _REGISTRY["none"]
    if isinstance(spec, Disturbance):
        return spec
    if isinstance(spec, str):
        d = _REGISTRY.get(spec, HELD_OUT.get(spec))
        if d is None:
            raise InvalidInputError(
                f"{name}: unknown disturbance name {spec!r}; expected one of {list(NAMES)}, "
                "None, a Disturbance, or a callable d(t) -> (3,) joint torques [Nm]"
            )
        return d
    if callable(spec):
        return CallableDisturbance(spec, name=name)
    raise TypeError(
        f"{name} must be None, a name in {list(NAMES)}, a Disturbance, or a callable "
        f"d(t) -> (3,) joint torques [Nm]; got {type(spec).__name__}"
    )


# --- named scenarios -----------------------------------------------------------------------

PAPER = Harmonic(15.0, 1.0)
"""The paper's disturbance: ``tau_h = 15 sin t`` Nm on each actuated joint (Section 4)."""

RETRIGGER_TIME = 5.0
"""[s] when the ``"retrigger"`` disturbance changes (one period of the paper's path)."""
RETRIGGER_AMPLITUDE = 30.0
"""[Nm] amplitude of ``"retrigger"`` after :data:`RETRIGGER_TIME` (twice the paper's)."""
RETRIGGER_OFFSET = 5.0
"""[Nm] constant bias of ``"retrigger"`` after :data:`RETRIGGER_TIME`."""

RANDOM = HarmonicRange(
    amplitude=(0.0, 30.0), frequency=(0.5, 2.0), phase=(0.0, 2.0 * math.pi), per_joint=False
)
"""Training distribution ``"random"``: ``A sin(w t + c)`` equal on the three joints."""

_REGISTRY: dict[str, Disturbance] = {
    "none": Zero(),
    "paper": PAPER,
    "paper_half": Harmonic(7.5, 1.0),
    "paper_x2": Harmonic(30.0, 1.0),
    "retrigger": Switch(
        RETRIGGER_TIME, PAPER, Harmonic(RETRIGGER_AMPLITUDE, 1.0, offset=RETRIGGER_OFFSET)
    ),
    "random": RANDOM,
}

HELD_OUT: dict[str, Disturbance] = {
    "heldout_fast": Harmonic(15.0, 3.0),
    "heldout_phased": Harmonic(15.0, 1.0, phase=[0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0]),
    "heldout_step": Step(2.5, 0.0, [8.0, -8.0, 8.0]),
    "heldout_two_tone": Harmonic(10.0, 1.0) + Harmonic(5.0, 5.0),
}
"""Evaluation-only disturbances outside the ``"random"`` training family (module docstring)."""

NAMES: tuple[str, ...] = tuple(_REGISTRY) + tuple(HELD_OUT)
"""Every name :func:`make_disturbance` accepts."""
