"""rrr3_gym.realism: the dataclasses, their validation, presets, resolve and the draws."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rrr3_gym import RRR3Params, realism
from rrr3_gym.errors import InvalidInputError, InvalidParameterError

PARTS = [realism.Sensors, realism.Actuators, realism.Friction, realism.Payload]


@pytest.mark.parametrize("cls", [*PARTS, realism.Randomization])
def test_defaults_are_ideal_and_dicts_are_accepted(cls):
    assert cls().is_ideal
    assert cls.make(None) == cls() == cls.make({})
    assert realism.Realism().is_ideal
    assert realism.resolve().is_ideal and realism.resolve("ideal") == realism.Realism()


def test_make_from_dict_and_replace():
    s = realism.Sensors.make({"encoder_counts": 4096, "accel_bias": 0.5})
    assert s.encoder_counts == 4096 and s.accel_bias == (0.5, 0.5, 0.5)
    assert s.replace(latency=2e-3).latency == 2e-3 and s.latency == 0.0
    a = realism.Actuators.make({"torque_limit": [10, 20, 30]})
    assert a.torque_limit == (10.0, 20.0, 30.0)
    with pytest.raises(InvalidInputError, match=r"Sensors: unknown field\(s\) \['latncy'\]"):
        realism.Sensors.make({"latncy": 1e-3})
    with pytest.raises(InvalidInputError, match="expected a Payload"):
        realism.Payload.make(3.0)


@pytest.mark.parametrize(
    "cls, kwargs, match",
    [
        (realism.Sensors, {"encoder_noise": -1e-3}, r"Sensors.encoder_noise must be finite and >= 0"),
        (realism.Sensors, {"accel_noise": math.nan}, r"Sensors.accel_noise must not be NaN"),
        (realism.Sensors, {"rate_noise": math.inf}, r"Sensors.rate_noise must be finite"),
        (realism.Sensors, {"encoder_counts": 1.5}, r"Sensors.encoder_counts must be an int"),
        (realism.Sensors, {"accel_bandwidth": 0.0}, r"Sensors.accel_bandwidth must be > 0"),
        (realism.Sensors, {"accel_bias": (1.0, 2.0)}, r"Sensors.accel_bias must have 3"),
        (realism.Sensors, {"latency": -1e-3}, r"Sensors.latency must be finite and >= 0"),
        (realism.Actuators, {"torque_limit": 0.0}, r"Actuators.torque_limit\[0\] must be > 0"),
        (realism.Actuators, {"torque_limit": (5, -1, 5)}, r"torque_limit\[1\] must be > 0"),
        (realism.Actuators, {"time_constant": math.nan}, r"Actuators.time_constant must not"),
        (realism.Friction, {"coulomb": -0.1}, r"Friction.coulomb\[0\] must be finite and >= 0"),
        (realism.Friction, {"velocity_scale": 0.0}, r"Friction.velocity_scale must be finite and > 0"),
        (realism.Payload, {"mass": -1.0}, r"Payload.mass must be finite and >= 0"),
        (realism.Payload, {"offset": (0.0, math.inf)}, r"Payload.offset\[1\] must be finite"),
        (realism.Payload, {"at": "soon"}, r"Payload.at must be a real number"),
        (realism.Randomization, {"mass_scale": (1.1, 0.9)}, r"mass_scale: low 1.1 > high 0.9"),
        (realism.Randomization, {"torque_limit": (0.0, 10.0)}, r"torque_limit must be > 0"),
        (realism.Randomization, {"payload_mass": (-1.0, 1.0)}, r"payload_mass must be >= 0"),
        (realism.Randomization, {"friction_scale": 2.0}, r"friction_scale must be None or a"),
    ],
)  # fmt: skip
def test_bad_values_raise_naming_the_field(cls, kwargs, match):
    with pytest.raises(InvalidParameterError, match=match):
        cls(**kwargs)
    with pytest.raises(InvalidParameterError, match=match):
        cls.make(kwargs)


def test_latency_must_be_whole_steps_where_dt_is_known():
    assert realism.steps_of(3e-3, 1e-3) == 3
    assert realism.steps_of(0.0, 1e-3) == 0
    r = realism.resolve(sensors={"latency": 1.5e-3})
    with pytest.raises(InvalidParameterError, match=r"Sensors.latency = 0.0015 s is not a whole"):
        r.check_dt(1e-3)
    r.check_dt(5e-4)  # 3 steps of 0.5 ms
    r = realism.resolve(actuators={"latency": 2.5e-3})
    with pytest.raises(InvalidParameterError, match=r"Actuators.latency"):
        r.check_dt(1e-3)
    r = realism.resolve(randomize={"sensor_latency": (1.2e-3, 1.8e-3)})
    with pytest.raises(InvalidParameterError, match=r"sensor_latency .* no whole number"):
        r.check_dt(1e-3)


def test_presets_and_overrides():
    assert sorted(realism.PRESETS) == ["harsh", "ideal", "realistic"]
    for name in ("realistic", "harsh"):
        r = realism.resolve(name)
        assert not r.is_ideal and r.randomize is None
        r.check_dt(1e-3)
    real, harsh = realism.resolve("realistic"), realism.resolve("harsh")
    # harsh is worse than realistic in every noise, latency, limit and friction
    assert harsh.sensors.encoder_counts < real.sensors.encoder_counts
    assert harsh.sensors.accel_noise > real.sensors.accel_noise
    assert harsh.sensors.latency > real.sensors.latency
    assert max(harsh.actuators.torque_limit) < min(real.actuators.torque_limit)
    assert harsh.friction.coulomb[0] > real.friction.coulomb[0]
    # dict override: only those fields; instance override: the whole part
    r = realism.resolve("realistic", sensors={"latency": 5e-3}, payload={"mass": 2.0})
    assert r.sensors.latency == 5e-3 and r.sensors.encoder_counts == 2**17
    assert r.payload.mass == 2.0 and r.actuators == real.actuators
    r = realism.resolve("realistic", sensors=realism.Sensors(accel_noise=3.0))
    assert r.sensors == realism.Sensors(accel_noise=3.0)
    assert realism.resolve("ideal", randomize=True).randomize == realism.TYPICAL_RANDOMIZATION
    on = realism.resolve("ideal", randomize={"mass_scale": (0.8, 1.2)})
    assert on.randomize.mass_scale == (0.8, 1.2) and on.randomize.inertia_scale is None
    assert realism.resolve(on, randomize=False).randomize is None
    with pytest.raises(InvalidInputError, match=r"realism must be one of \['harsh', 'ideal'"):
        realism.resolve("realistc")
    with pytest.raises(InvalidInputError, match=r"Friction: unknown field"):
        realism.resolve("harsh", friction={"viscosity": 1.0})


def _draw(seed, rz, base="realistic"):
    r = realism.resolve(base, randomize=rz)
    return r.randomize.draw(np.random.default_rng(seed), RRR3Params(), r)


def test_draws_fall_inside_their_ranges_and_repeat_for_a_seed():
    nominal, base = RRR3Params(), realism.resolve("realistic")
    rz = realism.TYPICAL_RANDOMIZATION
    seen_latency = set()
    for seed in range(40):
        plant, ep = _draw(seed, True)
        assert ep.randomize is None
        for got, nom, (lo, hi) in (
            (plant.masses, nominal.masses, rz.mass_scale),
            (plant.inertias, nominal.inertias, rz.inertia_scale),
            (np.array([plant.l1, plant.l2, plant.l3]), np.array([0.4, 0.6, 0.4]), rz.link_length_scale),
            (np.array(ep.friction.viscous), np.array(base.friction.viscous), rz.friction_scale),
            (np.array(ep.friction.coulomb), np.array(base.friction.coulomb), rz.friction_scale),
        ):  # fmt: skip
            assert np.all(got >= lo * nom) and np.all(got <= hi * nom)
        assert 0.0 <= ep.payload.mass <= 1.0
        assert 0.5 * 0.02 <= ep.sensors.rate_noise <= 1.5 * 0.02
        assert 80.0 <= ep.actuators.torque_limit[0] <= 120.0
        steps = realism.steps_of(ep.sensors.latency, 1e-3)
        assert 0 <= steps <= 2
        seen_latency.add(steps)
        # untouched: the geometry the controllers use, the encoder, the time constant
        assert np.array_equal(plant.base, nominal.base)
        assert ep.sensors.encoder_counts == 2**17 and ep.actuators.time_constant == 1e-3
    assert seen_latency == {0, 1, 2}
    a, b = _draw(7, True), _draw(7, True)
    assert a[0] == b[0] and a[1] == b[1]
    c = _draw(8, True)
    assert not np.array_equal(a[0].masses, c[0].masses)


def test_draw_order_is_fixed_whatever_is_switched_on():
    """A quantity's draw does not shift when an earlier range is switched off: it is always
    drawn (degenerate ranges give the nominal value exactly)."""
    only_torque = realism.Randomization(torque_limit=(10.0, 20.0))
    plant, ep = _draw(3, only_torque, base="ideal")
    assert plant == RRR3Params()
    assert ep.friction == realism.Friction() and ep.payload.mass == 0.0
    # the same uniform as position 24 of the documented order (7 + 7 + 3 + 1 + 6 + 3 floats,
    # then 2 integers), computed with numpy directly
    rng = np.random.default_rng(3)
    rng.uniform(1.0, 1.0, 7), rng.uniform(1.0, 1.0, 7), rng.uniform(1.0, 1.0, 3)
    rng.uniform(0.0, 0.0), rng.uniform(1.0, 1.0, 3), rng.uniform(1.0, 1.0, 3)
    rng.uniform(1.0, 1.0, 3), rng.integers(0, 1), rng.integers(0, 1)
    assert ep.actuators.torque_limit == (rng.uniform(10.0, 20.0),) * 3
    full = _draw(3, realism.TYPICAL_RANDOMIZATION, base="ideal")[1]
    assert full.actuators.torque_limit[0] != ep.actuators.torque_limit[0]


def test_draw_rejects_bad_arguments():
    r = realism.resolve(randomize=True)
    with pytest.raises(InvalidInputError, match="rng must be a numpy Generator"):
        r.randomize.draw(0, RRR3Params(), r)
    with pytest.raises(InvalidInputError, match="params must be an RRR3Params"):
        r.randomize.draw(np.random.default_rng(0), None, r)


def test_latencies_beyond_the_rings_fail_in_the_realism_check_by_name():
    """Realism.check_dt (the one check of the realism against dt, which EnvConfig calls)
    rejects a latency, or a randomized latency range, beyond MAX_LATENCY_STEPS steps."""
    from rrr3_gym import _sensing
    from rrr3_gym.envs.configs import EnvConfig

    dt = 1e-3
    too_long = (_sensing.MAX_LATENCY_STEPS + 1) * dt
    longest = realism.resolve("realistic", sensors={"latency": _sensing.MAX_LATENCY_STEPS * dt})
    longest.check_dt(dt)  # at the bound: accepted
    for kwargs, match in (
        ({"sensors": {"latency": too_long}}, r"Sensors\.latency = .* at most \d+ steps"),
        ({"actuators": {"latency": too_long}}, r"Actuators\.latency = .* at most \d+ steps"),
        ({"randomize": {"actuator_latency": (0.0, too_long)}},
         r"Randomization\.actuator_latency = .* reaches beyond \d+ steps"),
    ):  # fmt: skip
        r = realism.resolve("realistic", **kwargs)
        with pytest.raises(InvalidParameterError, match=match):
            r.check_dt(dt)
        with pytest.raises(InvalidParameterError, match=match):
            EnvConfig.from_kwargs(realism="realistic", dt=dt, **kwargs)
