"""The validated parts of :mod:`rrr3_gym.realism` (sensors, actuators, friction, payload, the
per-episode randomization) and their shared checks; users import them from
:mod:`rrr3_gym.realism`, which documents each part and where it is simulated."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from rrr3_gym._validate import is_int, is_real
from rrr3_gym.config import PlainData
from rrr3_gym.errors import InvalidInputError, InvalidParameterError
from rrr3_gym.params import RRR3Params

_INF = math.inf
_STEP_TOL = 1e-9  # relative: a latency within this of a whole number of steps is whole


# ----------------------------------------------------------------------------- checks
def _number(owner: str, name: str, value) -> float:
    if not is_real(value):
        raise InvalidParameterError(f"{owner}.{name} must be a real number, got {value!r}")
    v = float(value)
    if math.isnan(v):
        raise InvalidParameterError(f"{owner}.{name} must not be NaN")
    return v


def _check(owner: str, name: str, value, kind: str):
    """``value`` validated and normalised by ``kind``:

    - ``"nonneg"``: a finite float >= 0; ``"nonneg_inf"``: >= 0, inf allowed;
    - ``"positive_inf"``: > 0, inf allowed; ``"positive"``: finite > 0;
    - ``"time"``: finite >= 0 [s];
    - ``"counts"``: an int >= 0 (0: off);
    - ``"vec3_nonneg"`` / ``"vec3_positive_inf"`` / ``"vec3"``: a number or 3 numbers
      (a tuple of 3 floats), each checked like the scalar kind;
    - ``"vec2"``: 2 finite floats;
    - ``"choice:a,b"``: one of the strings a, b;
    - ``"range"``: None or (low, high) finite floats with low <= high;
      ``"range_nonneg"``: also low >= 0; ``"range_positive"``: low > 0.
    """
    if kind.startswith("vec"):
        return _check_vector(owner, name, value, kind)
    if kind.startswith("range"):
        return _check_range(owner, name, value, kind)
    if kind.startswith("choice:"):
        choices = kind[len("choice:") :].split(",")
        if value not in choices:
            raise InvalidParameterError(f"{owner}.{name} must be one of {choices}, got {value!r}")
        return value
    if kind == "counts":
        if not is_int(value) or value < 0:
            raise InvalidParameterError(
                f"{owner}.{name} must be an int >= 0 (counts per revolution, 0: no "
                f"quantization), got {value!r}"
            )
        return int(value)
    return _check_scalar(owner, name, value, kind)


def _check_vector(owner: str, name: str, value, kind: str) -> tuple[float, ...]:
    """:func:`_check` of a ``"vec*"`` kind: a tuple of 2 (``"vec2"``) or 3 floats, a single
    number standing for 3 equal ones, each entry checked by its scalar kind."""
    size = 2 if kind == "vec2" else 3
    arr = value
    if is_real(value) and size == 3:
        arr = (value,) * 3
    try:
        items = tuple(arr)
    except TypeError:
        raise InvalidParameterError(
            f"{owner}.{name} must be a number or {size} numbers, got {value!r}"
        ) from None
    if len(items) != size:
        raise InvalidParameterError(
            f"{owner}.{name} must have {size} entries, got {len(items)}: {value!r}"
        )
    sub = {"vec3_nonneg": "nonneg", "vec3_positive_inf": "positive_inf"}.get(kind, "finite")
    return tuple(_check_scalar(owner, f"{name}[{k}]", v, sub) for k, v in enumerate(items))


def _check_range(owner: str, name: str, value, kind: str) -> tuple[float, float] | None:
    """:func:`_check` of a ``"range*"`` kind: None, or (low, high) finite floats with
    low <= high (and low >= 0 for ``"range_nonneg"``, low > 0 for ``"range_positive"``)."""
    if value is None:
        return None
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise InvalidParameterError(
            f"{owner}.{name} must be None or a (low, high) pair, got {value!r}"
        ) from None
    lo, hi = (
        _check_scalar(owner, f"{name}[0]", lo, "finite"),
        _check_scalar(owner, f"{name}[1]", hi, "finite"),
    )
    if lo > hi:
        raise InvalidParameterError(f"{owner}.{name}: low {lo} > high {hi}")
    if kind == "range_nonneg" and lo < 0.0:
        raise InvalidParameterError(f"{owner}.{name} must be >= 0, got low {lo}")
    if kind == "range_positive" and lo <= 0.0:
        raise InvalidParameterError(f"{owner}.{name} must be > 0, got low {lo}")
    return (lo, hi)


def _check_scalar(owner: str, name: str, value, kind: str) -> float:
    """:func:`_check` of a scalar kind (``"finite"``, ``"nonneg"``, ``"time"``,
    ``"nonneg_inf"``, ``"positive_inf"``, ``"positive"``): ``value`` as a float."""
    v = _number(owner, name, value)
    if kind == "finite":
        if not math.isfinite(v):
            raise InvalidParameterError(f"{owner}.{name} must be finite, got {v}")
    elif kind in ("nonneg", "time"):
        if not (math.isfinite(v) and v >= 0.0):
            raise InvalidParameterError(f"{owner}.{name} must be finite and >= 0, got {v}")
    elif kind == "nonneg_inf":
        if not v >= 0.0:
            raise InvalidParameterError(f"{owner}.{name} must be >= 0, got {v}")
    elif kind == "positive_inf":
        if not v > 0.0:
            raise InvalidParameterError(f"{owner}.{name} must be > 0 (inf: none), got {v}")
    elif kind == "positive":
        if not (math.isfinite(v) and v > 0.0):
            raise InvalidParameterError(f"{owner}.{name} must be finite and > 0, got {v}")
    else:  # pragma: no cover - a programming error in a field declaration
        raise AssertionError(kind)
    return v


def _f(default, kind: str):
    """A dataclass field whose value is checked by :func:`_check` with ``kind``."""
    return field(default=default, metadata={"kind": kind})


class _Part(PlainData):
    """Shared behaviour of the realism dataclasses: validation of every field on
    construction, :meth:`make` from an instance / dict / None, :meth:`replace`, and the
    plain-data pair (:class:`rrr3_gym.config.PlainData`)."""

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for f in dataclasses.fields(self):
            object.__setattr__(
                self, f.name, _check(owner, f.name, getattr(self, f.name), f.metadata["kind"])
            )
        self._validate()

    def _validate(self) -> None:
        """Checks across fields (none by default)."""

    @classmethod
    def make(cls, value=None):
        """``value`` as an instance: None -> the defaults (ideal), an instance -> itself,
        a dict -> ``cls(**value)`` (an unknown key raises InvalidInputError naming it)."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, dict):
            names = [f.name for f in dataclasses.fields(cls)]
            unknown = sorted(set(value) - set(names))
            if unknown:
                raise InvalidInputError(
                    f"{cls.__name__}: unknown field(s) {unknown}; expected some of {names}"
                )
            return cls(**value)
        raise InvalidInputError(
            f"expected a {cls.__name__}, a dict of its fields or None, got "
            f"{type(value).__name__} {value!r}"
        )

    def replace(self, **changes):
        """A copy with some fields changed (validated; unknown names raise)."""
        return type(self).make({**dataclasses.asdict(self), **changes})

    @property
    def is_ideal(self) -> bool:
        """True when every field has its default (the ideal case)."""
        return self == type(self)()


# ----------------------------------------------------------------------------- parts
@dataclass(frozen=True)
class Sensors(_Part):
    """What the controller and the observation see of the joints (``rrr3_gym._sensing``).

    Measured at every physics step dt: theta_m = quantize(theta) + n_enc,
    theta_dot_m = theta_dot + n_rate (the rate is a separate measurement with its own white
    noise, as from a tachometer or the drive's velocity observer: differencing the quantized
    encoder at 1 kHz would tie the rate noise to ``encoder_counts``; set ``rate_noise`` to
    q / (sqrt(6) dt), q = 2 pi / counts, to mimic it), and the accelerometer
    a_m = LPF(theta_ddot + accel_bias + n_acc); every n is white Gaussian and independent
    per joint and step. All of them, and the record of the applied torque AFC feeds back,
    reach the controller ``latency`` late.
    """

    encoder_counts: int = _f(0, "counts")
    """Encoder resolution [counts per revolution]; theta is rounded to the nearest multiple
    of q = 2 pi / counts. 0: no quantization."""
    encoder_noise: float = _f(0.0, "nonneg")
    """Standard deviation of white noise on the measured angle [rad]."""
    rate_noise: float = _f(0.0, "nonneg")
    """Standard deviation of white noise on the measured rate theta_dot [rad/s]."""
    accel_noise: float = _f(0.0, "nonneg")
    """Standard deviation sigma of white noise on the measured acceleration [rad/s^2]
    (before the low-pass)."""
    accel_bias: tuple = _f((0.0, 0.0, 0.0), "vec3")
    """Constant bias of the acceleration measurement per joint [rad/s^2] (one number: the
    same on each joint)."""
    accel_bandwidth: float = _f(_INF, "positive_inf")
    """Cut-off of the accelerometer's first-order low-pass [Hz]; exact discretization at dt
    of a first-order lag with time constant 1 / (2 pi f): y += (1 - exp(-2 pi f dt))
    (a - y). inf: no filter."""
    latency: float = _f(0.0, "time")
    """Sensing delay [s], a whole number of physics steps: every measured signal is this old
    (before the first sample the sensor holds its first reading)."""


@dataclass(frozen=True)
class Actuators(_Part):
    """What happens to a torque command on its way to the joint (``rrr3_gym._sensing``):
    command ``latency``, then the clip to +-``torque_limit``, then a first-order motor lag
    tau += (1 - exp(-dt / time_constant)) (u - tau) (the exact discretization of
    T tau' = u - tau under a command held over the step), then the clip again (so rounding
    can never exceed the limit). The result is the applied torque, held over the RK4 step,
    and the torque AFC feeds back."""

    torque_limit: tuple = _f((_INF, _INF, _INF), "vec3_positive_inf")
    """Per-joint torque limit [Nm], > 0 (one number: the same on each motor); inf: none."""
    time_constant: float = _f(0.0, "time")
    """Motor (current loop) time constant [s] of the first-order lag; 0: none."""
    latency: float = _f(0.0, "time")
    """Command delay [s], a whole number of physics steps."""


@dataclass(frozen=True)
class Friction(_Part):
    """Joint friction in the plant, evaluated at every RK4 stage from that stage's rates.

    At motor i with rate w: tau_f,i = -viscous_i w - coulomb_i s(w / velocity_scale), the
    smooth Coulomb model with the algebraic sigmoid s(x) = x / sqrt(1 + x^2) (|s| < 1, slope 1
    at 0 like tanh; it reaches 0.89 of the Coulomb level at 2 velocity_scale, 0.98 at 5; a
    sign function would make the ODE discontinuous for RK4). At each passive joint (the
    three elbows B_i and the three platform joints C_i) with relative rate w_rel, the same law
    with ``passive_viscous`` and ``passive_coulomb``; its generalized torque on the motors is
    (d w_rel / d theta_dot)^T tau_f (virtual work). Power dissipated: sum tau_f w <= 0.
    """

    viscous: tuple = _f((0.0, 0.0, 0.0), "vec3_nonneg")
    """Viscous coefficient at each motor [Nm s/rad] (one number: the same on each)."""
    coulomb: tuple = _f((0.0, 0.0, 0.0), "vec3_nonneg")
    """Coulomb friction level at each motor [Nm]."""
    velocity_scale: float = _f(0.01, "positive")
    """Rate scale of the sigmoid [rad/s] (smaller: closer to sign(w), stiffer ODE; bounded
    by :func:`check_friction_stiffness`)."""
    passive_viscous: float = _f(0.0, "nonneg")
    """Viscous coefficient at each passive joint [Nm s/rad]."""
    passive_coulomb: float = _f(0.0, "nonneg")
    """Coulomb friction level at each passive joint [Nm]."""

    @property
    def is_zero(self) -> bool:
        """No friction anywhere (whatever velocity_scale)."""
        return not (
            any(self.viscous) or any(self.coulomb) or self.passive_viscous or self.passive_coulomb
        )


@dataclass(frozen=True)
class Payload(_Part):
    """An extra rigid body fixed on the platform (a tool or a picked-up part).

    Its centre of mass is at P + R(phi) ``offset`` (``offset`` in the platform's frame,
    whose x axis is at the absolute angle phi), so an offset load moves with the platform's
    rotation: the plant adds its NOC rows exactly (twist omega = phi_dot, v = P_dot +
    phi_dot E R(phi) offset), not only a parallel-axis inertia. Present for the physics
    steps starting at t >= ``at`` (a pick-up; at = 0: from the start).

    A pick-up at ``at`` > 0 catches a part at rest: with ``pickup="momentum"`` (the default)
    the joint rates jump so that the generalized momentum is conserved,
    M+ theta_dot+ = M- theta_dot- (an inelastic impact whose impulse acts through the closed
    chain; the kinetic energy drops); with ``pickup="velocity"`` the joint rates are kept
    (a part already moving with the platform; the kinetic energy jumps). The jump is at the
    start of the step from ``at``: a recorded run's sample of that time holds the new rates."""

    mass: float = _f(0.0, "nonneg")
    """Mass [kg]."""
    inertia: float = _f(0.0, "nonneg")
    """Moment of inertia about its own centre of mass [kg m^2]."""
    offset: tuple = _f((0.0, 0.0), "vec2")
    """Centre of mass in the platform frame, from P [m]."""
    at: float = _f(0.0, "time")
    """Time of the pick-up [s] (0: carried from the start)."""
    pickup: str = _f("momentum", "choice:momentum,velocity")
    """What a pick-up (``at`` > 0) keeps: ``"momentum"`` (generalized) or the ``"velocity"``."""

    @property
    def is_zero(self) -> bool:
        return self.mass == 0.0 and self.inertia == 0.0


@dataclass(frozen=True)
class Randomization(_Part):
    """Per-episode ranges (module docstring for the draw order). Each is None (no
    randomization of that quantity) or (low, high); factors multiply the nominal value."""

    mass_scale: tuple | None = _f(None, "range_positive")
    """Factor on each of the 7 body masses (e.g. (0.9, 1.1))."""
    inertia_scale: tuple | None = _f(None, "range_positive")
    """Factor on each of the 7 body inertias."""
    link_length_scale: tuple | None = _f(None, "range_positive")
    """Factor on the plant's l1, l2, l3 (calibration error: the controllers' reference keeps
    the nominal geometry)."""
    payload_mass: tuple | None = _f(None, "range_nonneg")
    """Payload mass added to the realism's payload [kg]."""
    friction_scale: tuple | None = _f(None, "range_nonneg")
    """Factor on each friction coefficient."""
    sensor_noise_scale: tuple | None = _f(None, "range_nonneg")
    """Factor on encoder_noise, rate_noise and accel_noise."""
    sensor_latency: tuple | None = _f(None, "range_nonneg")
    """Sensing latency [s] (drawn as a whole number of steps)."""
    actuator_latency: tuple | None = _f(None, "range_nonneg")
    """Command latency [s] (drawn as a whole number of steps)."""
    torque_limit: tuple | None = _f(None, "range_positive")
    """Torque limit of the three motors [Nm]."""

    def draw(
        self, rng: np.random.Generator, params: RRR3Params, realism, dt: float = 1e-3
    ) -> tuple:
        """One episode: (the plant's RRR3Params, the concrete Realism with
        ``randomize=None``), from ``rng`` in the documented order (module docstring).
        The nominal ``params`` stay what the controllers' reference uses."""
        if not isinstance(rng, np.random.Generator):
            raise InvalidInputError(f"rng must be a numpy Generator, got {type(rng).__name__}")
        if not isinstance(params, RRR3Params):
            raise InvalidInputError(f"params must be an RRR3Params, got {type(params).__name__}")
        if type(realism).__name__ != "Realism" or not dataclasses.is_dataclass(realism):
            raise InvalidInputError(f"realism must be a Realism, got {type(realism).__name__}")

        def u(rng_range, size=None):
            lo, hi = (1.0, 1.0) if rng_range is None else rng_range
            return rng.uniform(lo, hi, size)

        mass_f, inertia_f, length_f = (
            u(self.mass_scale, 7),
            u(self.inertia_scale, 7),
            u(self.link_length_scale, 3),
        )
        lo, hi = self.payload_mass or (0.0, 0.0)
        extra_mass = float(rng.uniform(lo, hi))
        visc_f, coul_f = u(self.friction_scale, 3), u(self.friction_scale, 3)
        noise_f = u(self.sensor_noise_scale, 3)
        s = realism.sensors
        a = realism.actuators
        s_lat = _latency_draw(rng, self.sensor_latency, s.latency, dt, "sensor_latency")
        a_lat = _latency_draw(rng, self.actuator_latency, a.latency, dt, "actuator_latency")
        lo, hi = self.torque_limit or (1.0, 1.0)
        limit = float(rng.uniform(lo, hi))

        plant = params.replace(
            masses=params.masses * mass_f,
            inertias=params.inertias * inertia_f,
            l1=params.l1 * float(length_f[0]),
            l2=params.l2 * float(length_f[1]),
            l3=params.l3 * float(length_f[2]),
        )
        fr = realism.friction
        friction = fr.replace(
            viscous=tuple(np.multiply(fr.viscous, visc_f)),
            coulomb=tuple(np.multiply(fr.coulomb, coul_f)),
            passive_viscous=fr.passive_viscous * float(visc_f[0]),
            passive_coulomb=fr.passive_coulomb * float(coul_f[0]),
        )
        sensors = s.replace(
            encoder_noise=s.encoder_noise * float(noise_f[0]),
            rate_noise=s.rate_noise * float(noise_f[1]),
            accel_noise=s.accel_noise * float(noise_f[2]),
            latency=s_lat,
        )
        actuators = a.replace(
            latency=a_lat,
            torque_limit=(limit,) * 3 if self.torque_limit is not None else a.torque_limit,
        )
        payload = realism.payload.replace(mass=realism.payload.mass + extra_mass)
        # the bundle's own type (rrr3_gym.realism.Realism, which imports this module)
        episode = dataclasses.replace(
            realism, sensors=sensors, actuators=actuators, friction=friction, payload=payload,
            randomize=None,
        )  # fmt: skip
        return plant, episode


def _latency_steps(rng_range, nominal: float, dt: float, name: str) -> tuple[int, int]:
    """The whole numbers of steps of ``dt`` [s] in ``rng_range`` [s] (``nominal``'s alone
    for None), as (first, last); InvalidParameterError naming ``name`` if there is none."""
    lo, hi = (nominal, nominal) if rng_range is None else rng_range
    k_lo, k_hi = math.ceil(lo / dt - _STEP_TOL), math.floor(hi / dt + _STEP_TOL)
    if k_lo > k_hi:
        raise InvalidParameterError(
            f"Randomization.{name} = {rng_range} contains no whole number of steps of dt={dt} s"
        )
    return k_lo, k_hi


def _latency_draw(rng, rng_range, nominal: float, dt: float, name: str) -> float:
    """A whole number of steps uniform in ``rng_range`` [s] (always one integer draw)."""
    k_lo, k_hi = _latency_steps(rng_range, nominal, dt, name)
    k = int(rng.integers(k_lo, k_hi + 1))
    return nominal if rng_range is None else k * dt
