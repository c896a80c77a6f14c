"""Realism: sensors, actuators, friction, payload and per-episode domain randomization.

Five frozen dataclasses in SI units, every default the ideal case (so that a default
:class:`Realism` changes nothing): :class:`Sensors`, :class:`Actuators`, :class:`Friction`,
:class:`Payload` and :class:`Randomization`. Each is also accepted as a dict of its fields
(:meth:`Sensors.make` and friends; an unknown key is an error). :func:`resolve` turns a
preset name (``"ideal"``, ``"realistic"``, ``"harsh"``, :data:`PRESETS`) plus explicit
``sensors=`` / ``actuators=`` / ``friction=`` / ``payload=`` / ``randomize=`` overrides into
one frozen :class:`Realism`; :meth:`Randomization.draw` gives one episode's concrete robot
and realism from a numpy Generator.

Where each part lives
---------------------
- :class:`Friction` and :class:`Payload` are *plant* physics: compiled into the RK4 step
  (:mod:`rrr3_gym._kernels`, the ``plant`` entry points), friction evaluated at every RK4
  stage from that stage's rates, the payload as an eighth rigid body on the platform
  (exact NOC rows at its centre of mass, also at an offset). ``Simulator(friction=,
  payload=)`` takes them.
- :class:`Sensors` and :class:`Actuators` are the signal chain around the controller:
  compiled per-robot functions in :mod:`rrr3_gym._sensing` on a flat state row, with
  noise from the counter-based generator of :mod:`rrr3_gym._noise`.

How the frame loop calls them
-----------------------------
Everything below runs inside the compiled per-robot step (no per-step Python). At reset of
robot i (Python, once per episode)::

    plant_i, ep_i = realism.randomize.draw(np_random, params, realism, dt)  # or params, realism
    pk_i  = plant_i.packed()                          # (NPK,) plant parameters
    X_i   = plant_extras(ep_i.friction, ep_i.payload) # (NX,) friction + payload
    key_i = _noise.episode_key(np_random)             # noise key of the episode
    cfg_i = _sensing.config_row(ep_i.sensors, ep_i.actuators, dt, key_i)
    _sensing.reset_state(cfg_i, st_i, tau0)           # st_i: (STATE_SIZE,) zeros
    # reference: joint_reference(params, ...) with the NOMINAL params (calibration error:
    # the plant is plant_i, the controllers' inverse kinematics is the nominal robot)

Per block of lanes (``plant = PLANT_PER_LANE`` if the robots' pk differ, ``| PLANT_EXTRAS``
unless every X is zero; ``plant = 0`` is today's kernels, bitwise)::

    load_params_lanes(pk_all, W, idx, n)        # if PLANT_PER_LANE
    load_extras_lanes(X_all, W, idx, n)         # if PLANT_EXTRAS
    load_plant_lanes(pk, W, th, thd, pose, idx, n, per_lane)

Per physics step k (t_k = k dt) of each lane r of robot i:

1. ``payload_active(W, r, t_k)`` (the pick-up: the plant changes at that step); then the
   true acceleration at the committed state under the torque applied over the last step,
   ``R_ATAU = tau_{k-1} + d(t_k)`` -> ``measure_plant_lanes(pk, W, n, plant)`` -> R_AOUT
   (one-sample delay, as today; friction and payload are in it: they are the plant);
2. ``_sensing.sense(cfg_i, st_i, x, meas)`` with x = (theta_k, theta_dot_k, R_AOUT,
   tau_{k-1}): meas = the measured (theta, theta_dot, theta_ddot, applied torque), d_s steps
   old. Controllers, scripted policies and the observation see ``meas`` only; AFCAIL's
   stopping test uses the FK of meas theta (``fk_newton`` from the last measured pose);
   reward, ``info`` errors and termination use the true state (plus ``info``'s measured
   joint error);
3. the controller -> base torque b_k; command u_k = b_k + gain * action;
4. ``_sensing.actuate(cfg_i, st_i, u_k, tau_k)``: command latency, torque limit, motor lag;
   tau_k is what is applied and what step 2 records for AFC at step k + 1;
5. ``R_TAU = tau_k + d(t_k)``; ``rk4_plant_lanes(pk, W, n, dt, warm, plant)`` (friction
   re-evaluated at every RK4 stage from the stage's rates; ``warm`` exactly as today:
   stage 1 reuses step 1's M and h, which include the payload and passive friction).

``key_i`` comes from the env's ``np_random`` (seeded ``seed + i`` in a vector env), and the
noise of a step is a pure function of (key, step, stream): robot i of a vector env equals a
single env seeded ``seed + i``, bitwise, whatever the thread split.

Randomization draw order
------------------------
:meth:`Randomization.draw` always draws every quantity, in this order, whatever ranges are
set (a degenerate range ``(a, a)`` gives ``a`` exactly), so the stream never shifts when an
option is switched on:

1. 7 mass factors (bodies 1-7), uniform in ``mass_scale``;
2. 7 inertia factors, uniform in ``inertia_scale``;
3. 3 link-length factors (l1, l2, l3), uniform in ``link_length_scale`` (the plant's
   geometry; the controllers' joint reference keeps the nominal one: calibration error);
4. 1 payload mass added [kg], uniform in ``payload_mass``;
5. 3 viscous then 3 Coulomb friction factors (one per motor), uniform in
   ``friction_scale`` (the passive joints' coefficients take the first viscous / first
   Coulomb factor);
6. 3 sensor-noise factors (encoder, rate, accelerometer), uniform in ``sensor_noise_scale``;
7. 1 sensing latency then 1 command latency, integers of steps uniform in
   ``sensor_latency`` / ``actuator_latency`` (seconds, rounded to steps of dt);
8. 1 torque limit [Nm] (the same on the three motors), uniform in ``torque_limit``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rrr3_gym import _kernels as K
from rrr3_gym._validate import is_int, is_real
from rrr3_gym.errors import InvalidInputError, InvalidParameterError, StiffFrictionError
from rrr3_gym.params import RRR3Params

__all__ = [
    "Sensors",
    "Actuators",
    "Friction",
    "Payload",
    "Randomization",
    "Realism",
    "PRESETS",
    "TYPICAL_RANDOMIZATION",
    "HARSH_RANDOMIZATION",
    "resolve",
    "steps_of",
    "plant_extras",
    "check_friction_stiffness",
    "MAX_FRICTION_STIFFNESS_DT",
    "EPISODE_PARAMETER_NAMES",
    "episode_parameters",
]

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
        return tuple(_check(owner, f"{name}[{k}]", v, sub) for k, v in enumerate(items))
    if kind.startswith("range"):
        if value is None:
            return None
        try:
            lo, hi = value
        except (TypeError, ValueError):
            raise InvalidParameterError(
                f"{owner}.{name} must be None or a (low, high) pair, got {value!r}"
            ) from None
        lo, hi = (
            _check(owner, f"{name}[0]", lo, "finite"),
            _check(owner, f"{name}[1]", hi, "finite"),
        )
        if lo > hi:
            raise InvalidParameterError(f"{owner}.{name}: low {lo} > high {hi}")
        if kind == "range_nonneg" and lo < 0.0:
            raise InvalidParameterError(f"{owner}.{name} must be >= 0, got low {lo}")
        if kind == "range_positive" and lo <= 0.0:
            raise InvalidParameterError(f"{owner}.{name} must be > 0, got low {lo}")
        return (lo, hi)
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


class _Part:
    """Shared behaviour of the realism dataclasses: validation of every field on
    construction, :meth:`make` from an instance / dict / None, :meth:`replace`."""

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

    def to_dict(self) -> dict:
        """The fields as plain data (:func:`rrr3_gym.config.to_dict`)."""
        from rrr3_gym.config import to_dict

        return to_dict(self)

    @classmethod
    def from_dict(cls, data: dict):
        """The instance of ``data`` (:func:`rrr3_gym.config.from_dict`)."""
        from rrr3_gym.config import from_dict

        return from_dict(cls, data)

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
        self, rng: np.random.Generator, params: RRR3Params, realism: Realism, dt: float = 1e-3
    ) -> tuple[RRR3Params, Realism]:
        """One episode: (the plant's RRR3Params, the concrete Realism with
        ``randomize=None``), from ``rng`` in the documented order (module docstring).
        The nominal ``params`` stay what the controllers' reference uses."""
        if not isinstance(rng, np.random.Generator):
            raise InvalidInputError(f"rng must be a numpy Generator, got {type(rng).__name__}")
        if not isinstance(params, RRR3Params):
            raise InvalidInputError(f"params must be an RRR3Params, got {type(params).__name__}")
        if not isinstance(realism, Realism):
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
        episode = Realism(
            sensors=sensors, actuators=actuators, friction=friction, payload=payload, randomize=None
        )
        return plant, episode


def _latency_draw(rng, rng_range, nominal: float, dt: float, name: str) -> float:
    """A whole number of steps uniform in ``rng_range`` [s] (always one integer draw)."""
    lo, hi = (nominal, nominal) if rng_range is None else rng_range
    k_lo, k_hi = math.ceil(lo / dt - _STEP_TOL), math.floor(hi / dt + _STEP_TOL)
    if k_lo > k_hi:
        raise InvalidParameterError(
            f"Randomization.{name} = {rng_range} contains no whole number of steps of dt={dt} s"
        )
    k = int(rng.integers(k_lo, k_hi + 1))
    return nominal if rng_range is None else k * dt


# ----------------------------------------------------------------------------- bundle
@dataclass(frozen=True)
class Realism:
    """One frozen bundle of the five parts (:func:`resolve` builds it)."""

    sensors: Sensors = field(default_factory=Sensors)
    actuators: Actuators = field(default_factory=Actuators)
    friction: Friction = field(default_factory=Friction)
    payload: Payload = field(default_factory=Payload)
    randomize: Randomization | None = None

    def __post_init__(self) -> None:
        for name, cls in _PARTS.items():
            object.__setattr__(self, name, cls.make(getattr(self, name)))
        if self.randomize is not None:
            object.__setattr__(self, "randomize", Randomization.make(self.randomize))

    to_dict = _Part.to_dict
    from_dict = classmethod(_Part.from_dict.__func__)

    @property
    def is_ideal(self) -> bool:
        """Every part ideal and no randomization: the loop must be today's, bitwise."""
        return self.randomize is None and all(getattr(self, n).is_ideal for n in _PARTS)

    def check_dt(self, dt: float) -> None:
        """Raise InvalidParameterError unless both latencies are whole numbers of ``dt``, and
        StiffFrictionError if the friction (at its largest randomization) is too stiff for
        RK4 at ``dt`` (:func:`check_friction_stiffness`)."""
        steps_of(self.sensors.latency, dt, "Sensors.latency")
        steps_of(self.actuators.latency, dt, "Actuators.latency")
        scale = self.randomize.friction_scale if self.randomize is not None else None
        check_friction_stiffness(self.friction, dt, 1.0 if scale is None else scale[1])
        if self.randomize is not None:
            for name in ("sensor_latency", "actuator_latency"):
                rng_range = getattr(self.randomize, name)
                if rng_range is not None:
                    _latency_draw(np.random.default_rng(0), rng_range, 0.0, dt, name)


MAX_FRICTION_STIFFNESS_DT = {"motor": 0.25, "passive": 0.125}
"""Bounds on k dt [kg m^2] of :func:`check_friction_stiffness`, k = viscous + coulomb /
velocity_scale [Nm s/rad] the friction law's largest slope (at w = 0). A stiff damper on a
joint of effective inertia I decays at k / I, and RK4 is stable only for k dt / I < 2.785;
beyond it the step pumps energy in. Measured on the paper's robot from its start pose at
dt = 1 ms (free run from 0.6, -0.4, 0.3 rad/s): energy gain from k = 950 at the motors and
from k = 525 at the passive joints. The bounds keep a factor 4 below (250 and 125 Nm s/rad at
1 ms); the presets lie at 25-150 (randomized) at the motors and 0.5-3 at the passive joints."""


def check_friction_stiffness(friction, dt: float, factor: float = 1.0, name: str = "friction"):
    """Raise StiffFrictionError unless ``factor`` x the stiffness of ``friction`` (a
    :class:`Friction` or a dict) at the motors and at the passive joints, times the step
    ``dt`` [s], is within :data:`MAX_FRICTION_STIFFNESS_DT` (``factor``: the largest
    randomization factor)."""
    fr = Friction.make(friction)
    for where, k in (
        ("motor", max(v + c / fr.velocity_scale for v, c in zip(fr.viscous, fr.coulomb))),
        ("passive", fr.passive_viscous + fr.passive_coulomb / fr.velocity_scale),
    ):
        limit = MAX_FRICTION_STIFFNESS_DT[where] / dt
        if factor * k > limit * (1.0 + 1e-12):
            scaled = f" x {factor} (randomization)" if factor != 1.0 else ""
            raise StiffFrictionError(
                f"{name}: the {where} friction's stiffness viscous + coulomb / velocity_scale = "
                f"{k:.6g}{scaled} Nm s/rad is beyond {limit:.6g} Nm s/rad, the bound for "
                f"RK4 at dt = {dt} s (MAX_FRICTION_STIFFNESS_DT[{where!r}] / dt): raise "
                "velocity_scale or lower coulomb"
            )


_PARTS = {"sensors": Sensors, "actuators": Actuators, "friction": Friction, "payload": Payload}


def steps_of(latency: float, dt: float, name: str = "latency") -> int:
    """``latency`` [s] as a whole number of steps of ``dt`` [s]; raises
    InvalidParameterError naming ``name`` otherwise."""
    if not (is_real(dt) and dt > 0 and math.isfinite(dt)):
        raise InvalidInputError(f"dt must be a positive number of seconds, got {dt!r}")
    k = latency / dt
    if abs(k - round(k)) > _STEP_TOL * max(1.0, k):
        raise InvalidParameterError(
            f"{name} = {latency} s is not a whole number of physics steps of dt = {dt} s "
            f"({k:.6g} steps)"
        )
    return int(round(k))


# ----------------------------------------------------------------------------- presets
TYPICAL_RANDOMIZATION = Randomization(
    mass_scale=(0.9, 1.1),
    inertia_scale=(0.9, 1.1),
    link_length_scale=(0.995, 1.005),
    payload_mass=(0.0, 1.0),
    friction_scale=(0.5, 1.5),
    sensor_noise_scale=(0.5, 1.5),
    sensor_latency=(0.0, 2e-3),
    actuator_latency=(0.0, 2e-3),
    torque_limit=(80.0, 120.0),
)
"""The ranges ``randomize=True`` means: +-10 % masses and inertias (manufacturing and CAD
tolerances), +-0.5 % link lengths (2-3 mm of calibration error on 0.4-0.6 m links), up to
1 kg of payload, friction 0.5-1.5x (it varies with temperature and lubrication), noise
0.5-1.5x, 0-2 ms of each latency, a torque limit of 80-120 Nm."""

HARSH_RANDOMIZATION = dataclasses.replace(
    TYPICAL_RANDOMIZATION,
    torque_limit=(40.0, 60.0),
    sensor_latency=(2e-3, 4e-3),
    actuator_latency=(1e-3, 3e-3),
)
"""The typical ranges with the absolute ones centred on the ``"harsh"`` preset instead of the
realistic one: around its 50 Nm motors, 3 ms sensing and 2 ms command latency, the same
widths (+-20 %, +-1 ms); the factors (masses, friction, noise) as typical. (``randomize=True``
means :data:`TYPICAL_RANDOMIZATION` whatever the preset, which would give the harsh robot
80-120 Nm motors and 0-2 ms latencies.)"""

PRESETS: dict[str, Realism] = {
    "ideal": Realism(),
    # A benchtop direct-drive robot of this size (0.4 / 0.6 m links, an 8 kg platform,
    # joint inertias ~1 kg m^2). Order-of-magnitude datasheet values, not one measured robot:
    "realistic": Realism(
        sensors=Sensors(
            # 17-bit absolute optical encoders, the usual resolution of servo/torque motors
            # (q = 4.8e-5 rad); optical encoders add no white noise beyond quantization.
            encoder_counts=2**17,
            encoder_noise=0.0,
            # the drive's velocity estimate: ~ the noise of the 17-bit encoder differenced
            # at 1 kHz, q / (sqrt(6) dt) = 0.02 rad/s.
            rate_noise=0.02,
            # a MEMS accelerometer (noise density ~200 ug/sqrt(Hz) over ~500 Hz: 0.05 m/s^2)
            # ~5 cm from the joint axis: 1 rad/s^2; residual bias after calibration ~2 mg
            # (0.02 m/s^2 -> 0.4 rad/s^2); a 200 Hz output filter (the typical data-rate
            # setting of such sensors and the low-pass real AFC loops use).
            accel_noise=1.0,
            accel_bias=(0.4, -0.4, 0.2),
            accel_bandwidth=200.0,
            # one 1 kHz fieldbus / ADC cycle.
            latency=1e-3,
        ),
        actuators=Actuators(
            # peak torque of a mid-size direct-drive torque motor (100-200 Nm catalogue
            # range); the paper's PID start-up transient asks for more.
            torque_limit=100.0,
            # closed current loop of ~160 Hz bandwidth (1 ms), a drive's usual tuning.
            time_constant=1e-3,
            # one fieldbus cycle from the controller to the drive.
            latency=1e-3,
        ),
        # Direct-drive motors have no gearbox: friction ~0.5 % of peak torque (bearings,
        # seals), viscous ~0.05 Nm s/rad. Passive joints: small ball bearings (~20 mm bore,
        # light load) have a friction moment of ~0.01 Nm (the SKF friction model's range).
        friction=Friction(
            viscous=0.05,
            coulomb=0.5,
            velocity_scale=0.02,
            passive_viscous=0.001,
            passive_coulomb=0.01,
        ),
    ),
    # A cheaper or worn build: 12-bit magnetic encoders (4096 counts, ~2e-4 rad of noise),
    # rates differenced from them at 1 kHz (q / (sqrt(6) dt) = 0.6 rad/s), a noisy 50 Hz
    # accelerometer, 2-3 ms of each latency, 50 Nm motors with a 5 ms lag, 4x the friction.
    "harsh": Realism(
        sensors=Sensors(
            encoder_counts=4096,
            encoder_noise=2e-4,
            rate_noise=0.6,
            accel_noise=5.0,
            accel_bias=(2.0, -2.0, 1.0),
            accel_bandwidth=50.0,
            latency=3e-3,
        ),
        actuators=Actuators(torque_limit=50.0, time_constant=5e-3, latency=2e-3),
        friction=Friction(
            viscous=0.2,
            coulomb=2.0,
            velocity_scale=0.02,
            passive_viscous=0.004,
            passive_coulomb=0.04,
        ),
    ),
}
"""The named presets of ``realism=``."""


def resolve(
    realism: str | Realism | None = "ideal",
    *,
    sensors=None,
    actuators=None,
    friction=None,
    payload=None,
    randomize=None,
) -> Realism:
    """One frozen :class:`Realism` from a preset and overrides.

    ``realism``: a name of :data:`PRESETS`, a :class:`Realism`, or None (``"ideal"``).
    Each override is None (the preset's part), an instance (replaces the part) or a dict
    (replaces those fields of the preset's part). ``randomize``: None or False (off), True
    (:data:`TYPICAL_RANDOMIZATION`), a :class:`Randomization` or a dict of its fields.
    """
    if realism is None:
        realism = "ideal"
    if isinstance(realism, str):
        if realism not in PRESETS:
            raise InvalidInputError(
                f"realism must be one of {sorted(PRESETS)} or a Realism, got {realism!r}"
            )
        base = PRESETS[realism]
    elif isinstance(realism, Realism):
        base = realism
    else:
        raise InvalidInputError(
            f"realism must be a preset name {sorted(PRESETS)} or a Realism, got "
            f"{type(realism).__name__} {realism!r}"
        )
    parts: dict[str, Any] = {}
    for name, value in (
        ("sensors", sensors),
        ("actuators", actuators),
        ("friction", friction),
        ("payload", payload),
    ):
        current = getattr(base, name)
        if value is None:
            parts[name] = current
        elif isinstance(value, dict):
            _PARTS[name].make(value)  # unknown keys raise, naming the part
            parts[name] = current.replace(**value)
        else:
            parts[name] = _PARTS[name].make(value)
    if randomize is None:
        parts["randomize"] = base.randomize
    elif randomize is False:
        parts["randomize"] = None
    elif randomize is True:
        parts["randomize"] = TYPICAL_RANDOMIZATION
    elif isinstance(randomize, dict):
        start = base.randomize or Randomization()
        Randomization.make(randomize)
        parts["randomize"] = start.replace(**randomize)
    else:
        parts["randomize"] = Randomization.make(randomize)
    return Realism(**parts)


def plant_extras(friction=None, payload=None) -> np.ndarray:
    """The flat row (``_kernels.NX``,) of the plant's friction and payload that the
    ``*_plant_*`` kernels read (layout ``_kernels.X_*``). ``friction``: a
    :class:`~rrr3_gym.realism.Friction`, a dict of its fields or None (none); ``payload``:
    a :class:`~rrr3_gym.realism.Payload`, a dict or None."""
    fr, pl = Friction.make(friction), Payload.make(payload)
    row = np.zeros(K.NX)
    row[K.X_VISCOUS : K.X_VISCOUS + 3] = fr.viscous
    row[K.X_COULOMB : K.X_COULOMB + 3] = fr.coulomb
    row[K.X_VSCALE] = fr.velocity_scale
    row[K.X_PVISCOUS] = fr.passive_viscous
    row[K.X_PCOULOMB] = fr.passive_coulomb
    row[K.X_PMASS] = pl.mass
    row[K.X_PINERTIA] = pl.inertia
    row[K.X_POFFSET : K.X_POFFSET + 2] = pl.offset
    row[K.X_PAT] = pl.at
    row[K.X_PMOMENTUM] = 1.0 if pl.pickup == "momentum" else 0.0
    return row


# ----------------------------------------------------------------------------- privileged
EPISODE_PARAMETER_NAMES = (
    *(f"mass_{i}" for i in range(1, 8)),  # [kg] bodies 1-7 (proximal, distal, platform)
    *(f"inertia_{i}" for i in range(1, 8)),  # [kg m^2]
    "l1", "l2", "l3",  # [m]
    "payload_mass",  # [kg]
    "viscous_1", "viscous_2", "viscous_3",  # [Nm s/rad]
    "coulomb_1", "coulomb_2", "coulomb_3",  # [Nm]
    "encoder_noise", "rate_noise", "accel_noise",  # [rad], [rad/s], [rad/s^2]
    "sensor_latency", "actuator_latency",  # [s]
    "inverse_torque_limit",  # [1/Nm]: 1 / the lowest motor limit, 0 without a limit
)  # fmt: skip
"""Names (and units) of :func:`episode_parameters`' entries."""


def episode_parameters(plant: RRR3Params, episode: Realism) -> np.ndarray:
    """The drawn robot of one episode as a flat float64 vector (:data:`EPISODE_PARAMETER_NAMES`):
    what a randomized episode draws (:meth:`Randomization.draw`). Privileged information a
    policy does not measure: an asymmetric critic (``agents``) reads it during training.
    The torque limit enters as its inverse, so a robot without one is finite (0)."""
    s, a, fr = episode.sensors, episode.actuators, episode.friction
    return np.concatenate([
        plant.masses, plant.inertias, [plant.l1, plant.l2, plant.l3], [episode.payload.mass],
        fr.viscous, fr.coulomb, [s.encoder_noise, s.rate_noise, s.accel_noise],
        [s.latency, a.latency, 1.0 / float(np.min(a.torque_limit))],
    ]).astype(np.float64)  # fmt: skip
