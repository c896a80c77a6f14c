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
from rrr3_gym import _sensing
from rrr3_gym._validate import is_real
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

from rrr3_gym._realism_parts import (  # noqa: F401  (the parts live there; users import them here)
    _INF,
    _STEP_TOL,
    Actuators,
    Friction,
    Payload,
    Randomization,
    Sensors,
    _check,
    _latency_draw,
    _latency_steps,
    _number,
    _Part,
)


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
        """Raise InvalidParameterError unless both latencies (and their randomization's
        ranges) are whole numbers of ``dt`` and at most MAX_LATENCY_STEPS of them
        (:func:`latency_steps`), and StiffFrictionError if the friction (at its largest
        randomization) is too stiff for RK4 at ``dt`` (:func:`check_friction_stiffness`).
        The one check of the realism against the step (the env's config calls it)."""
        latency_steps(self.sensors.latency, dt, "Sensors.latency")
        latency_steps(self.actuators.latency, dt, "Actuators.latency")
        scale = self.randomize.friction_scale if self.randomize is not None else None
        check_friction_stiffness(self.friction, dt, 1.0 if scale is None else scale[1])
        if self.randomize is not None:
            for name in ("sensor_latency", "actuator_latency"):
                rng_range = getattr(self.randomize, name)
                if rng_range is not None:
                    _, longest = _latency_steps(rng_range, 0.0, dt, name)  # a check: no draw
                    if longest > _sensing.MAX_LATENCY_STEPS:
                        raise InvalidParameterError(
                            f"Randomization.{name} = {rng_range} s reaches beyond "
                            f"{_sensing.MAX_LATENCY_STEPS} steps of dt = {dt} s"
                        )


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
    vs = fr.velocity_scale
    motor = max(zip(fr.viscous, fr.coulomb), key=lambda vc: vc[0] + vc[1] / vs)
    for where, (viscous, coulomb) in (("motor", motor),
                                      ("passive", (fr.passive_viscous, fr.passive_coulomb))):  # fmt: skip
        k = viscous + coulomb / vs
        limit = MAX_FRICTION_STIFFNESS_DT[where] / dt
        if factor * k > limit * (1.0 + 1e-12):
            scaled = f" x {factor} (randomization)" if factor != 1.0 else ""
            # the advice names the term that is too stiff: the viscous one alone, or not
            if factor * viscous > limit:
                advice = "lower viscous" + (" (and coulomb)" if coulomb else "")
            elif viscous:
                advice = "raise velocity_scale or lower coulomb (or viscous)"
            else:
                advice = "raise velocity_scale or lower coulomb"
            raise StiffFrictionError(
                f"{name}: the {where} friction's stiffness viscous + coulomb / velocity_scale = "
                f"{k:.6g}{scaled} Nm s/rad is beyond {limit:.6g} Nm s/rad, the bound for "
                f"RK4 at dt = {dt} s (MAX_FRICTION_STIFFNESS_DT[{where!r}] / dt): {advice}"
            )


_PARTS = {"sensors": Sensors, "actuators": Actuators, "friction": Friction, "payload": Payload}


def latency_steps(latency: float, dt: float, name: str = "latency") -> int:
    """``latency`` [s] as a whole number of steps of ``dt`` [s] (:func:`steps_of`), at most
    MAX_LATENCY_STEPS (the length of the signal chain's rings); raises
    InvalidParameterError naming ``name`` otherwise."""
    d = steps_of(latency, dt, name)
    if d > _sensing.MAX_LATENCY_STEPS:
        raise InvalidParameterError(
            f"{name} = {latency} s is {d} steps of dt = {dt} s; at most "
            f"{_sensing.MAX_LATENCY_STEPS} steps are supported"
        )
    return d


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
    A :class:`Realism` without overrides is returned as it is (frozen, validated when it was
    made: a config that holds one resolves it once).
    """
    if isinstance(realism, Realism) and all(
        v is None for v in (sensors, actuators, friction, payload, randomize)
    ):
        return realism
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
