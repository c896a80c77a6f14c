"""Physical parameters of the 3-RRR planar parallel manipulator (paper, Section 4).

Geometry (the paper's Appendix A, as read in the model docs). Leg i has its motor at O_i, a proximal (actuated) link O_i -> B_i of
length l1 at absolute angle theta_i, and a distal link B_i -> C_i of length l2. The
platform joints are

    C_i = P - l3 (cos(phi + a_i), sin(phi + a_i)),   a = (pi/6, 5pi/6, -pi/2)   (Eqs. A.4-A.8)

with P = (x, y) the platform centre and phi its orientation. Bodies are numbered as in
the paper: 1-3 proximal links, 4-6 distal links, 7 the platform; each centre of mass is
the link midpoint, and the platform's is P.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from rrr3_gym._validate import is_real
from rrr3_gym.errors import InvalidParameterError

__all__ = ["RRR3Params"]

_SQRT3_2 = math.sqrt(3.0) / 2.0


def _default_base() -> np.ndarray:
    # Paper Eqs. A.9-A.10 print y_o = {0, 1, sqrt(3)/2}; y_o2 = 1 gives no equilateral
    # base (and an unreachable path), so it is read as 0 (see the model docs).
    return np.array([[0.0, 0.0], [1.0, 0.0], [0.5, _SQRT3_2]])


def _default_angles() -> np.ndarray:
    return np.array([math.pi / 6.0, 5.0 * math.pi / 6.0, -math.pi / 2.0])  # Eqs. A.6-A.8


def _default_masses() -> np.ndarray:
    # Section 4: m1 = m2 = m3 = 3 kg (proximal), m4..m6 = 1 kg (distal), m7 = 8 kg (platform)
    return np.array([3.0, 3.0, 3.0, 1.0, 1.0, 1.0, 8.0])


def _default_inertias() -> np.ndarray:
    # Section 4, about each body's centre of mass: I1..I3 = 0.04 (= m l1^2 / 12),
    # I4..I6 = 0.12 (taken as printed), I7 = 0.0817 kg m^2.
    return np.array([0.04, 0.04, 0.04, 0.12, 0.12, 0.12, 0.0817])


def _array_field(factory, shape):
    return field(default_factory=factory, metadata={"shape": shape})


@dataclass(frozen=True, eq=False)
class RRR3Params:
    """The robot. ``RRR3Params()`` is the paper's; variants by ``dataclasses.replace``
    (or :meth:`replace`), e.g. ``p.replace(masses=p.masses * [1, 1, 1, 1, 1, 1, 1.5])``.

    Arrays are stored read-only float64 copies, so a frozen instance cannot be mutated
    through them.
    """

    base: np.ndarray = _array_field(_default_base, (3, 2))
    """(3, 2) motor centres O_i [m] (Eqs. A.9-A.10, y_o2 read as 0)."""
    l1: float = 0.4
    """Proximal (actuated) link length [m] (Section 4)."""
    l2: float = 0.6
    """Distal link length [m] (Section 4)."""
    l3: float = 0.4
    """Distance from the platform centre P to each platform joint C_i [m] (l'_3, Sec. 4)."""
    platform_angles: np.ndarray = _array_field(_default_angles, (3,))
    """(3,) offsets a_i [rad]: C_i = P - l3 (cos(phi + a_i), sin(phi + a_i)) (Eqs. A.4-A.8)."""
    masses: np.ndarray = _array_field(_default_masses, (7,))
    """(7,) body masses [kg]: proximal 1-3, distal 4-6, platform 7 (Section 4)."""
    inertias: np.ndarray = _array_field(_default_inertias, (7,))
    """(7,) moments of inertia about each body's centre of mass [kg m^2] (Section 4)."""
    gravity: np.ndarray = _array_field(lambda: np.zeros(2), (2,))
    """(2,) in-plane gravity [m/s^2]. Default (0, 0): gravity normal to the plane, G(q)=0
    (Eqs. 4, 8 are still implemented for an in-plane vector)."""
    branch: np.ndarray = _array_field(lambda: np.ones(3), (3,))
    """(3,) working mode of each leg, +1 or -1: theta_i = alpha_i + branch_i psi_i (Eq. A.1)."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if "shape" in f.metadata:
                arr = _as_float_array(f.name, value, f.metadata["shape"])
                object.__setattr__(self, f.name, arr)
            else:
                object.__setattr__(self, f.name, _as_positive_scalar(f.name, value))
        for name in ("masses", "inertias"):
            arr = getattr(self, name)
            if np.any(arr <= 0.0):
                raise InvalidParameterError(
                    f"{name} must be positive (kg / kg m^2), got {arr.tolist()}"
                )
        if not np.all(np.abs(self.branch) == 1.0):
            raise InvalidParameterError(
                f"branch must hold +1 or -1 for each leg, got {self.branch.tolist()}"
            )
        dists = np.linalg.norm(self.base - np.roll(self.base, 1, axis=0), axis=1)
        if np.any(dists < 1e-9):
            raise InvalidParameterError(
                f"base: motor centres must be distinct, got {self.base.tolist()}"
            )

    def replace(self, **changes) -> RRR3Params:
        """A copy with some fields changed (``dataclasses.replace``)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise InvalidParameterError(
                f"unknown RRR3Params field(s) {sorted(unknown)}; expected some of "
                f"{[f.name for f in dataclasses.fields(self)]}"
            )
        return dataclasses.replace(self, **changes)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, RRR3Params):
            return NotImplemented
        return all(
            np.array_equal(getattr(self, f.name), getattr(other, f.name))
            for f in dataclasses.fields(self)
        )

    def __hash__(self) -> int:
        return hash(
            tuple(np.asarray(getattr(self, f.name)).tobytes() for f in dataclasses.fields(self))
        )

    def __repr__(self) -> str:
        parts = []
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            parts.append(f"{f.name}={np.asarray(v).tolist() if isinstance(v, np.ndarray) else v}")
        return "RRR3Params(" + ", ".join(parts) + ")"

    # Packed form used by the compiled kernels (one flat float64 vector, see _pack layout).
    def packed(self) -> np.ndarray:
        """Flat float64 vector of all parameters for the numba kernels (layout in
        :mod:`rrr3_gym._kernels`)."""
        return np.concatenate(
            [
                self.base.ravel(),  # 0:6
                [self.l1, self.l2, self.l3],  # 6:9
                self.platform_angles,  # 9:12
                self.masses,  # 12:19
                self.inertias,  # 19:26
                self.gravity,  # 26:28
                self.branch,  # 28:31
                np.cos(self.platform_angles),  # 31:34, precomputed for the kernels
                np.sin(self.platform_angles),  # 34:37
            ]
        )

    @classmethod
    def from_dict(cls, data: dict) -> RRR3Params:
        """The parameters of a :meth:`to_dict` dict (unknown keys raise)."""
        from rrr3_gym.config import from_dict

        return from_dict(cls, data)

    def to_dict(self) -> dict:
        """JSON-friendly dict (lists for arrays); :meth:`from_dict` rebuilds it."""
        return {
            f.name: (
                getattr(self, f.name).tolist() if "shape" in f.metadata else getattr(self, f.name)
            )
            for f in dataclasses.fields(self)
        }


def _as_float_array(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(
            f"{name} must be a float array of shape {shape}, got {value!r}"
        ) from exc
    if arr.shape != shape:
        raise InvalidParameterError(f"{name} must have shape {shape}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidParameterError(f"{name} must be finite, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def _as_positive_scalar(name: str, value) -> float:
    if not is_real(value):
        raise InvalidParameterError(f"{name} must be a positive number in metres, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise InvalidParameterError(f"{name} must be a positive finite length in metres, got {v}")
    return v


def check_params(p):
    """``p`` if it is an :class:`RRR3Params`, else InvalidParameterError."""
    if not isinstance(p, RRR3Params):
        raise InvalidParameterError(f"p must be an RRR3Params, got {type(p).__name__}")
    return p
