"""Desired platform trajectories ``(x_d, y_d, phi_d)(t)`` (paper, Section 4, Eqs. 14-15).

A trajectory is any object with

- ``pose(t)``: ``(x, y, phi)`` [m, m, rad],
- ``velocity(t)``: ``(xdot, ydot, phidot)`` [m/s, m/s, rad/s],
- ``acceleration(t)``: ``(xddot, yddot, phiddot)`` [m/s^2, m/s^2, rad/s^2],

each returning ``(3,)`` for a scalar ``t`` [s] and ``(..., 3)`` for an array ``t`` of shape
``(...)``, and a ``period`` attribute [s] (``None`` when the trajectory is not periodic).
The classes here give analytic derivatives.

Named trajectories (:data:`NAMES`, resolved by :func:`make_trajectory`):

=======================  ========================================================================
``"paper"``              :class:`Pulsating`: ``x = 0.6 - 0.1 cos(0.4 pi t)``,
``"pulsating"``          ``y = 0.3 - 0.1 sin(2 pi t)``, ``phi = -pi/2`` (Eqs. 14-15);
                         period 5 s, repeats after that
``"circle"``             :class:`Circle`: radius 0.1 m about (0.6, 0.3), one turn in 5 s
``"figure_eight"``       :class:`Lissajous` 1:2 with amplitudes (0.1, 0.08) m about (0.6, 0.3)
                         and the orientation oscillating ``-pi/2 + 0.1 sin(2 pi t / 5)`` rad
``"hold"``               :class:`Hold`: stand still at (0.6, 0.3, -pi/2)
=======================  ========================================================================

All named trajectories stay in the workspace around (0.5..0.7, 0.2..0.4) m with phi near
-pi/2, where every leg of the paper's robot reaches its platform joint with margin
(``0.45 <= |C_i - O_i| <= 0.9`` m, inside ``(|l1 - l2|, l1 + l2) = (0.2, 1.0)`` m) and far from
both singularity types (parallel sigma_min/sigma_max >= 0.5, serial measure >= 0.75);
``tests/test_trajectories.py`` checks this.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

# The time and scalar checks are shared with the disturbances (same messages everywhere).
from rrr3_gym._validate import is_int
from rrr3_gym.disturbances import _as_time, _call_elementwise, _scalar
from rrr3_gym.errors import InvalidInputError

__all__ = [
    "Trajectory",
    "Pulsating",
    "Circle",
    "Lissajous",
    "Hold",
    "CustomTrajectory",
    "make_trajectory",
    "PAPER",
    "NAMES",
    "PHI_DESIRED",
]

PHI_DESIRED = -math.pi / 2.0
"""Desired platform orientation [rad] (the paper gives none; with phi = 0 the path
of Eqs. 14-15 is unreachable)."""

_MEANING = {
    "pose": "(x, y, phi) [m, m, rad]",
    "velocity": "(xdot, ydot, phidot) [m/s, m/s, rad/s]",
    "acceleration": "(xddot, yddot, phiddot) [m/s^2, m/s^2, rad/s^2]",
}
_METHODS = tuple(_MEANING)


def _pair(name: str, value, unit: str, positive: bool = False) -> tuple[float, float]:
    try:
        a, b = value
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a pair (x, y) [{unit}], got {value!r}") from exc
    return (
        _scalar(f"{name}[0]", a, unit, positive),
        _scalar(f"{name}[1]", b, unit, positive),
    )


def _common_period(angular_frequencies: tuple[float, ...]) -> float | None:
    """Smallest T [s] with every ``w T`` a multiple of 2 pi, or None if the frequencies are
    incommensurate (a ratio not within 1e-9 of a fraction with denominator <= 1000)."""
    period = 2.0 * math.pi / angular_frequencies[0]
    for w in angular_frequencies[1:]:
        cycles = w * period / (2.0 * math.pi)  # cycles of w in the current common period
        ratio = Fraction(cycles).limit_denominator(1000)
        if abs(float(ratio) - cycles) > 1e-9 * cycles:
            return None
        # ratio = p / q: q current periods hold p whole cycles of w
        period *= ratio.denominator
    return period


class Trajectory:
    """Base class. Subclasses implement ``_pose``, ``_velocity``, ``_acceleration`` on a
    float64 array ``t`` of any shape, returning ``t.shape + (3,)``."""

    period: float | None = None

    def pose(self, t) -> np.ndarray:
        """``(x, y, phi)`` [m, m, rad] at ``t`` [s]: (3,) or (..., 3)."""
        return self._pose(_as_time(t))

    def velocity(self, t) -> np.ndarray:
        """``(xdot, ydot, phidot)`` [m/s, m/s, rad/s] at ``t`` [s]: (3,) or (..., 3)."""
        return self._velocity(_as_time(t))

    def acceleration(self, t) -> np.ndarray:
        """``(xddot, yddot, phiddot)`` [m/s^2, m/s^2, rad/s^2] at ``t`` [s]."""
        return self._acceleration(_as_time(t))

    def _pose(self, t: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _velocity(self, t: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _acceleration(self, t: np.ndarray) -> np.ndarray:
        raise NotImplementedError


def _stack(x, y, phi) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    return np.stack(np.broadcast_arrays(x, y, phi), axis=-1)


@dataclass(frozen=True, eq=False)
class Pulsating(Trajectory):
    """The paper's pulsating closed path (Eqs. 14-15), at a constant orientation:

        x(t)   = c_x - a_x cos(w_x t)
        y(t)   = c_y - a_y sin(w_y t)
        phi(t) = phi

    Defaults are the paper's: centre (0.6, 0.3) m, amplitudes (0.1, 0.1) m, angular
    frequencies (0.4 pi, 2 pi) rad/s, phi = -pi/2. The paper defines it on 0 <= t <= 5 s; the
    same formula repeats it beyond (``period`` = 5 s for the defaults, the common period of
    the two frequencies; None if they are incommensurate).
    """

    centre: tuple[float, float] = (0.6, 0.3)
    """(c_x, c_y) [m]."""
    amplitude: tuple[float, float] = (0.1, 0.1)
    """(a_x, a_y) [m]."""
    angular_frequency: tuple[float, float] = (0.4 * math.pi, 2.0 * math.pi)
    """(w_x, w_y) [rad/s]."""
    phi: float = PHI_DESIRED
    """Constant orientation [rad]."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", _pair("centre", self.centre, "m"))
        object.__setattr__(self, "amplitude", _pair("amplitude", self.amplitude, "m"))
        w = _pair("angular_frequency", self.angular_frequency, "rad/s", positive=True)
        object.__setattr__(self, "angular_frequency", w)
        object.__setattr__(self, "phi", _scalar("phi", self.phi, "rad"))

    @property
    def period(self) -> float | None:  # type: ignore[override]
        """Common period of the x and y motions [s] (5 s for the paper's path)."""
        return _common_period(self.angular_frequency)

    def _pose(self, t):
        (cx, cy), (ax, ay), (wx, wy) = self.centre, self.amplitude, self.angular_frequency
        return _stack(cx - ax * np.cos(wx * t), cy - ay * np.sin(wy * t), self.phi)

    def _velocity(self, t):
        (ax, ay), (wx, wy) = self.amplitude, self.angular_frequency
        return _stack(ax * wx * np.sin(wx * t), -ay * wy * np.cos(wy * t), 0.0)

    def _acceleration(self, t):
        (ax, ay), (wx, wy) = self.amplitude, self.angular_frequency
        return _stack(ax * wx**2 * np.cos(wx * t), ay * wy**2 * np.sin(wy * t), 0.0)


@dataclass(frozen=True, eq=False)
class Circle(Trajectory):
    """A circle at constant orientation, counter-clockwise for a positive ``period``:

    x = c_x + r cos(w t + c),  y = c_y + r sin(w t + c),  phi = phi,  w = 2 pi / period
    """

    centre: tuple[float, float] = (0.6, 0.3)
    """(c_x, c_y) [m]."""
    radius: float = 0.1
    """r [m]."""
    period: float = 5.0
    """Time of one turn [s]."""
    phi: float = PHI_DESIRED
    """Constant orientation [rad]."""
    phase: float = 0.0
    """Angle c of the start point on the circle [rad]."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", _pair("centre", self.centre, "m"))
        object.__setattr__(self, "radius", _scalar("radius", self.radius, "m", positive=True))
        object.__setattr__(self, "period", _scalar("period", self.period, "s", positive=True))
        object.__setattr__(self, "phi", _scalar("phi", self.phi, "rad"))
        object.__setattr__(self, "phase", _scalar("phase", self.phase, "rad"))

    def _angle(self, t):
        w = 2.0 * math.pi / self.period
        return w, w * t + self.phase

    def _pose(self, t):
        _, a = self._angle(t)
        (cx, cy), r = self.centre, self.radius
        return _stack(cx + r * np.cos(a), cy + r * np.sin(a), self.phi)

    def _velocity(self, t):
        w, a = self._angle(t)
        r = self.radius
        return _stack(-r * w * np.sin(a), r * w * np.cos(a), 0.0)

    def _acceleration(self, t):
        w, a = self._angle(t)
        r = self.radius
        return _stack(-r * w**2 * np.cos(a), -r * w**2 * np.sin(a), 0.0)


@dataclass(frozen=True, eq=False)
class Lissajous(Trajectory):
    """A Lissajous curve with an oscillating orientation (the default 1:2 is a figure eight):

        x   = c_x + a_x sin(n_x w t + c)
        y   = c_y + a_y sin(n_y w t)
        phi = phi + a_phi sin(w t),          w = 2 pi / period

    ``ratio = (n_x, n_y)`` are positive integers, so the path closes after ``period``.
    """

    centre: tuple[float, float] = (0.6, 0.3)
    """(c_x, c_y) [m]."""
    amplitude: tuple[float, float] = (0.1, 0.08)
    """(a_x, a_y) [m]."""
    ratio: tuple[int, int] = (1, 2)
    """(n_x, n_y): whole cycles of x and y per period."""
    period: float = 5.0
    """[s]."""
    phi: float = PHI_DESIRED
    """Mean orientation [rad]."""
    phi_amplitude: float = 0.1
    """a_phi [rad]: orientation oscillation (exercises the rotational tracking)."""
    phase: float = 0.0
    """c [rad]: phase of x relative to y."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", _pair("centre", self.centre, "m"))
        object.__setattr__(self, "amplitude", _pair("amplitude", self.amplitude, "m"))
        try:
            nx, ny = self.ratio
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(
                f"ratio must be two positive integers, got {self.ratio!r}"
            ) from exc
        for n in (nx, ny):
            if not is_int(n) or n <= 0:
                raise InvalidInputError(f"ratio must be two positive integers, got {self.ratio!r}")
        object.__setattr__(self, "ratio", (int(nx), int(ny)))
        object.__setattr__(self, "period", _scalar("period", self.period, "s", positive=True))
        object.__setattr__(self, "phi", _scalar("phi", self.phi, "rad"))
        object.__setattr__(
            self, "phi_amplitude", _scalar("phi_amplitude", self.phi_amplitude, "rad")
        )
        object.__setattr__(self, "phase", _scalar("phase", self.phase, "rad"))

    def _args(self, t):
        w = 2.0 * math.pi / self.period
        wx, wy = self.ratio[0] * w, self.ratio[1] * w
        return w, wx, wy, wx * t + self.phase, wy * t, w * t

    def _pose(self, t):
        _, _, _, ax_arg, ay_arg, p_arg = self._args(t)
        (cx, cy), (ax, ay) = self.centre, self.amplitude
        return _stack(
            cx + ax * np.sin(ax_arg),
            cy + ay * np.sin(ay_arg),
            self.phi + self.phi_amplitude * np.sin(p_arg),
        )

    def _velocity(self, t):
        w, wx, wy, ax_arg, ay_arg, p_arg = self._args(t)
        ax, ay = self.amplitude
        return _stack(
            ax * wx * np.cos(ax_arg),
            ay * wy * np.cos(ay_arg),
            self.phi_amplitude * w * np.cos(p_arg),
        )

    def _acceleration(self, t):
        w, wx, wy, ax_arg, ay_arg, p_arg = self._args(t)
        ax, ay = self.amplitude
        return _stack(
            -ax * wx**2 * np.sin(ax_arg),
            -ay * wy**2 * np.sin(ay_arg),
            -self.phi_amplitude * w**2 * np.sin(p_arg),
        )


@dataclass(frozen=True, eq=False)
class Hold(Trajectory):
    """Stand still at ``target`` = (x, y, phi) [m, m, rad] (regulation instead of tracking);
    ``period`` is None."""

    target: tuple[float, float, float] = (0.6, 0.3, PHI_DESIRED)

    def __post_init__(self) -> None:
        try:
            x, y, phi = self.target
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(
                f"target must be (x, y, phi) [m, m, rad], got {self.target!r}"
            ) from exc
        value = (
            _scalar("target[0]", x, "m"),
            _scalar("target[1]", y, "m"),
            _scalar("target[2]", phi, "rad"),
        )
        object.__setattr__(self, "target", value)

    def _pose(self, t):
        return np.broadcast_to(np.asarray(self.target), t.shape + (3,)).copy()

    def _velocity(self, t):
        return np.zeros(t.shape + (3,))

    def _acceleration(self, t):
        return np.zeros(t.shape + (3,))


class CustomTrajectory(Trajectory):
    """Wraps a user object with ``pose(t)``, ``velocity(t)``, ``acceleration(t)`` for a
    scalar ``t`` [s], each returning (3,).

    Each method is called once at construction (``t = 0``) so a wrong return value fails
    when the environment is built; every later return value is checked too (shape (3,),
    finite). An array ``t`` is evaluated element by element. ``period`` is the object's
    ``period`` attribute if it has one, else None. ``name`` is the argument named in errors.
    """

    def __init__(self, obj, name: str = "trajectory") -> None:
        missing = [m for m in _METHODS if not callable(getattr(obj, m, None))]
        if missing:
            raise InvalidInputError(
                f"{name}: {obj!r} lacks callable method(s) {missing}; a trajectory needs "
                f"pose(t), velocity(t), acceleration(t) each returning (3,) (x, y, phi and rates)"
            )
        self.inner = obj
        self.name = name
        period = getattr(obj, "period", None)
        self.period = (
            None if period is None else _scalar(f"{name}.period", period, "s", positive=True)
        )
        for method in _METHODS:
            self._call(method, np.zeros(()))

    def _call(self, method: str, t: np.ndarray) -> np.ndarray:
        return _call_elementwise(
            getattr(self.inner, method),
            t,
            f"{self.name}.{method}",
            f"(3,) {_MEANING[method]}",
        )

    def _pose(self, t):
        return self._call("pose", t)

    def _velocity(self, t):
        return self._call("velocity", t)

    def _acceleration(self, t):
        return self._call("acceleration", t)

    def __repr__(self) -> str:
        return f"CustomTrajectory({self.inner!r})"


PAPER = Pulsating()
"""The paper's path (Eqs. 14-15) at phi = -pi/2."""

_REGISTRY: dict[str, Trajectory] = {
    "paper": PAPER,
    "pulsating": PAPER,
    "circle": Circle(),
    "figure_eight": Lissajous(),
    "hold": Hold(),
}

NAMES: tuple[str, ...] = tuple(_REGISTRY)
"""Every name :func:`make_trajectory` accepts."""


def make_trajectory(spec="paper", *, name: str = "trajectory") -> Trajectory:
    """Resolve a trajectory specification.

    Args:
        spec: a name from :data:`NAMES`, a :class:`Trajectory` (returned as is), or any
            object with ``pose``, ``velocity``, ``acceleration`` methods (wrapped in
            :class:`CustomTrajectory`, checked at ``t = 0``).
        name: the argument named in error messages.

    Raises:
        InvalidInputError: an unknown name (listing the accepted ones), or an object whose
            methods are missing or return the wrong shape / non-finite values.
    """
    if isinstance(spec, Trajectory):
        return spec
    if isinstance(spec, str):
        if spec not in _REGISTRY:
            raise InvalidInputError(
                f"{name}: unknown trajectory name {spec!r}; expected one of {list(NAMES)} or "
                "an object with pose(t), velocity(t), acceleration(t) each returning (3,)"
            )
        return _REGISTRY[spec]
    return CustomTrajectory(spec, name=name)
