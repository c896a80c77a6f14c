"""Every configuration object round-trips through plain data: from_dict(to_dict(x)) == x."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from controllers import registry as law_registry
from rrr3_gym import RRR3Params, realism
from rrr3_gym.config import from_dict, to_dict
from rrr3_gym.envs.core import TrackingReward
from rrr3_gym.errors import InvalidInputError, InvalidParameterError


def _configs():
    p = RRR3Params()
    out = [p, p.replace(masses=p.masses * 1.1, gravity=np.array([0.0, -9.81])), TrackingReward(),
           TrackingReward(effort_weight=0.3), realism.TYPICAL_RANDOMIZATION,
           realism.Payload(mass=1.0, offset=(0.02, 0.01), at=0.3, pickup="velocity")]  # fmt: skip
    for preset in realism.PRESETS.values():
        out += [preset, preset.sensors, preset.actuators, preset.friction, preset.payload]
    out.append(realism.resolve("harsh", randomize=True))
    for name in law_registry.names():
        for cls in law_registry.get(name).options.values():
            out.append(cls())
    return out


@pytest.mark.parametrize("config", _configs(), ids=lambda c: type(c).__name__)
def test_every_config_object_round_trips_through_plain_data(config):
    data = to_dict(config)
    again = from_dict(type(config), json.loads(json.dumps(data)))  # JSON-friendly too
    assert again == config
    assert type(again) is type(config)
    if hasattr(config, "from_dict"):  # the classes of this package carry the pair as methods
        assert type(config).from_dict(config.to_dict()) == config


def test_law_configs_with_changed_fields_round_trip():
    for name in law_registry.names():
        for cls in law_registry.get(name).options.values():
            default = cls()
            changed = {}
            for f in dataclasses.fields(cls):
                value = getattr(default, f.name)
                if isinstance(value, float) and value > 0.0 and not changed:
                    changed[f.name] = value * 0.5
            config = dataclasses.replace(default, **changed)
            assert from_dict(cls, to_dict(config)) == config


def test_from_dict_names_unknown_fields_and_bad_values():
    with pytest.raises(InvalidInputError, match=r"Friction: unknown field\(s\) \['viscosity'\]"):
        from_dict(realism.Friction, {"viscosity": 1.0})
    with pytest.raises(InvalidParameterError, match="Friction.coulomb"):
        from_dict(realism.Friction, {"coulomb": -1.0})
    with pytest.raises(InvalidInputError, match="config must be a dataclass instance"):
        to_dict({"a": 1})
