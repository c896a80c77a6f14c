"""Every configuration object round-trips through plain data: from_dict(to_dict(x)) == x;
the env's configuration objects (task, robot, action) are what the flat kwargs map to."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from controllers import AFCAILConfig, PIDGains
from controllers import registry as law_registry
from rrr3_gym import RRR3Params, realism
from rrr3_gym.config import from_dict, to_dict
from rrr3_gym.envs.configs import ActionConfig, EnvConfig, RobotConfig, TaskConfig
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
    out += [TaskConfig(), TaskConfig(trajectory="circle", disturbance="heldout_fast", start="reference",
                                     frame_skip=5, dt=5e-4, reward=TrackingReward(effort_weight=0.2)),
            RobotConfig(), RobotConfig(params=p.replace(masses=p.masses * 1.1),
                                       realism=realism.resolve("realistic")),
            ActionConfig(), ActionConfig(controller=None, action_scale=50.0),
            ActionConfig(controller="afcail", residual_scale=5.0, initial_inertia=(0.3, 0.3, 0.3),
                         keep_learned_inertia=True,
                         options={"afcail_config": AFCAILConfig(phi=0.5), "pid_gains": PIDGains(kp=90.0)}),
            EnvConfig(), EnvConfig.from_kwargs(controller="afc", realism="harsh", friction={"coulomb": 0.2},
                                              frame_skip=4)]  # fmt: skip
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


def test_flat_kwargs_and_config_objects_make_the_same_env_bitwise():
    import gymnasium as gym

    flat = dict(controller="afcail", realism="realistic", residual_scale=5.0, frame_skip=5,
                afcail_config={"phi": 0.5}, disturbance="heldout_fast")  # fmt: skip
    cfg = EnvConfig.from_kwargs(**flat)
    assert cfg.action.options["afcail_config"] == AFCAILConfig(phi=0.5)
    assert cfg.robot.realism == realism.resolve("realistic") and cfg.task.frame_skip == 5
    assert EnvConfig.from_kwargs(**cfg.to_kwargs()) == cfg  # the way back
    runs = []
    for kwargs in (flat, {"config": cfg}, {"config": to_dict(cfg)}):
        env = gym.make("RRR3TrackAFCAIL-v0", **kwargs)
        obs = [env.reset(seed=3)[0]]
        for k in range(20):
            obs.append(env.step(np.full(3, 0.1 * (k % 3 - 1)))[0])
        runs.append(np.array(obs))
    assert np.array_equal(runs[0], runs[1]) and np.array_equal(runs[0], runs[2])
    # the spec of a config-made env round-trips through JSON
    env = gym.make("RRR3TrackAFCAIL-v0", config=cfg)
    again = gym.make(gym.envs.registration.EnvSpec.from_json(env.spec.to_json()))
    assert again.unwrapped.core.config == cfg


def test_config_errors_name_what_is_wrong():
    import gymnasium as gym

    cfg = EnvConfig.from_kwargs(controller="afc")
    with pytest.raises(InvalidInputError, match=r"config disagrees with the keyword arguments \['frame_skip'\]"):  # fmt: skip
        gym.make("RRR3Track-v0", config=cfg, frame_skip=5)
    gym.make("RRR3Track-v0", config=cfg, frame_skip=10)  # agreeing keywords are fine
    with pytest.raises(InvalidInputError, match=r"config disagrees .* \['randomize', 'realism'\]"):  # fmt: skip
        gym.make("RRR3TrackAFCRealistic-v0", config=cfg)  # the id fixes the realistic robot
    real = EnvConfig.from_kwargs(controller="afc", realism="realistic", randomize=True)
    assert gym.make("RRR3TrackAFCRealistic-v0", config=real).unwrapped.core.config == real
    with pytest.raises(InvalidInputError, match="runs controller='afcail'; got controller='afc'"):
        gym.make("RRR3TrackAFCAIL-v0", config=cfg)
    with pytest.raises(InvalidInputError, match="config must be an EnvConfig or a dict"):
        gym.make("RRR3Track-v0", config=3)
    with pytest.raises(InvalidInputError, match="frame_skip must be an int"):
        TaskConfig(frame_skip=0)
    with pytest.raises(InvalidInputError, match="residual_scale is only used with controller in"):
        ActionConfig(controller=None, residual_scale=5.0)
    with pytest.raises(TypeError, match="unexpected keyword argument 'afc_gain'"):
        ActionConfig(controller="afc", options={"afc_gain": 1.0})
    with pytest.raises(InvalidInputError, match=r"RobotConfig: unknown field\(s\) \['mass'\]"):
        RobotConfig.from_dict({"mass": 1.0})


def test_the_realism_is_resolved_once(monkeypatch):
    """EnvConfig.from_kwargs resolves the preset and its overrides once; RobotConfig keeps
    that Realism (resolve returns a Realism without overrides as it is)."""
    made = []
    post_init = realism.Realism.__post_init__

    def counting(self):
        made.append(1)
        post_init(self)

    monkeypatch.setattr(realism.Realism, "__post_init__", counting)
    config = EnvConfig.from_kwargs(realism="realistic", randomize=True)
    assert len(made) == 1 and config.robot.realism.randomize is not None
    r = config.robot.realism
    assert realism.resolve(r) is r and RobotConfig(realism=r).realism is r
    assert realism.resolve(r, randomize=False) == dataclasses.replace(r, randomize=None)


def test_a_custom_trajectory_and_disturbance_are_built_once_per_env(monkeypatch):
    """The config resolves a user's trajectory object and disturbance callable (each checked
    at t = 0); the env's task part takes those, building neither again."""
    from types import SimpleNamespace

    from rrr3_gym import disturbances, trajectories
    from rrr3_gym.envs.core import TrackingCore

    built = []

    class CountedTrajectory(trajectories.CustomTrajectory):
        def __init__(self, *args, **kwargs):
            built.append("trajectory")
            super().__init__(*args, **kwargs)

    class CountedDisturbance(disturbances.CallableDisturbance):
        def __init__(self, *args, **kwargs):
            built.append("disturbance")
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(trajectories, "CustomTrajectory", CountedTrajectory)
    monkeypatch.setattr(disturbances, "CallableDisturbance", CountedDisturbance)
    paper = trajectories.make_trajectory("paper")
    user = SimpleNamespace(pose=paper.pose, velocity=paper.velocity,
                           acceleration=paper.acceleration)  # fmt: skip
    core = TrackingCore(2, trajectory=user, disturbance=lambda t: np.zeros(3))
    assert sorted(built) == ["disturbance", "trajectory"]
    assert core.task.trajectory is core.config.task.resolved_trajectory
    assert core.task.disturbance_spec is core.config.task.resolved_disturbance
