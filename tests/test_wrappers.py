"""rrr3_gym.wrappers: the observation history's layout, its single-env and native vector
front-ends against each other, and the drawn robot's parameters of the vector env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rrr3_gym  # noqa: F401  (registers the ids)
from rrr3_gym.envs.vector import RRR3TrackVectorEnv
from rrr3_gym.errors import InvalidInputError, ResetNeededError
from rrr3_gym.realism import EPISODE_PARAMETER_NAMES, episode_parameters
from rrr3_gym.wrappers import HistoryBuffer, ObservationHistory, VectorObservationHistory


def test_history_buffer_layout():
    """[o_t | o_{t-1}, o_{t-2} | a_{t-1}, a_{t-2}], the past filled with the first
    observation and zero actions, actions clipped to the action space."""
    buf = HistoryBuffer(2, obs_dim=2, act_dim=1, k=2)
    o0 = np.array([[1.0, 2.0], [3.0, 4.0]])
    buf.reset(np.array([True, True]), o0)
    np.testing.assert_array_equal(buf.stacked(o0)[0], [1, 2, 1, 2, 1, 2, 0, 0])
    o1 = o0 + 10.0
    buf.push(o0, np.array([[0.5], [7.0]]))
    np.testing.assert_array_equal(buf.stacked(o1)[1], [13, 14, 3, 4, 3, 4, 1.0, 0])
    o2 = o0 + 20.0
    buf.push(o1, np.array([[-0.25], [0.0]]))
    np.testing.assert_array_equal(buf.stacked(o2)[0], [21, 22, 11, 12, 1, 2, -0.25, 0.5])
    buf.reset(np.array([False, True]), o2)  # robot 1 starts a new episode
    np.testing.assert_array_equal(buf.stacked(o2)[1], [23, 24, 23, 24, 23, 24, 0, 0])
    np.testing.assert_array_equal(buf.stacked(o2)[0], [21, 22, 11, 12, 1, 2, -0.25, 0.5])
    assert buf.size == 8
    with pytest.raises(InvalidInputError, match=r"obs must have shape \(2, 2\)"):
        buf.stacked(np.zeros((3, 2)))
    with pytest.raises(InvalidInputError, match="history must be a positive int"):
        HistoryBuffer(2, 2, 1, 0)


def test_single_and_vector_history_agree_across_an_autoreset():
    """Robot i of the wrapped vector env (NEXT_STEP autoreset) sees exactly what the wrapped
    single env seeded seed + i sees, over an episode boundary."""
    kw = dict(controller="afc", realism="realistic", randomize=True, max_episode_steps=4)
    venv = VectorObservationHistory(RRR3TrackVectorEnv(2, **kw), history=3)
    envs = [ObservationHistory(gym.make("RRR3Track-v0", **kw), history=3) for _ in range(2)]
    assert venv.single_observation_space == envs[0].observation_space
    assert envs[0].observation_space.shape == (30 * 4 + 3 * 3,)
    rng = np.random.default_rng(0)
    vobs, _ = venv.reset(seed=10)
    sobs = [env.reset(seed=10 + i)[0] for i, env in enumerate(envs)]
    ended = [False, False]
    for _ in range(9):
        np.testing.assert_array_equal(vobs, np.stack(sobs))
        actions = rng.uniform(-1.5, 1.5, size=(2, 3))  # beyond [-1, 1]: stored clipped
        vobs, _, vterm, vtrunc, _ = venv.step(actions)
        for i, env in enumerate(envs):
            if ended[i]:
                sobs[i], _ = env.reset()
                ended[i] = False
            else:
                sobs[i], _, term, trunc, _ = env.step(actions[i])
                ended[i] = term or trunc
        assert list(vterm | vtrunc) == ended
    np.testing.assert_array_equal(vobs, np.stack(sobs))
    first = sobs[0][:30]
    assert np.all(np.abs(sobs[0][30 * 4 :]) <= 1.0)
    assert not np.array_equal(sobs[0][30 : 2 * 30], first)  # a real past, not a copy
    with pytest.raises(ResetNeededError):
        ObservationHistory(gym.make("RRR3Track-v0"), history=1).step(np.zeros(3))


def test_episode_parameters_are_each_robots_draw():
    env = RRR3TrackVectorEnv(3, controller="afc", realism="realistic", randomize=True)
    with pytest.raises(ResetNeededError, match="before reset"):
        env.episode_parameters()
    env.reset(seed=4)
    params = env.episode_parameters()
    assert params.shape == (3, len(EPISODE_PARAMETER_NAMES)) == (3, 30)
    core = env.core
    for i in range(3):
        plant, ep = core.episode_params[i], core.episode_realism[i]
        np.testing.assert_array_equal(params[i], episode_parameters(plant, ep))
        names = dict(zip(EPISODE_PARAMETER_NAMES, params[i]))
        assert names["mass_7"] == plant.masses[6] and names["l2"] == plant.l2
        assert names["payload_mass"] == ep.payload.mass
        assert names["actuator_latency"] == ep.actuators.latency
        assert names["inverse_torque_limit"] == pytest.approx(1.0 / ep.actuators.torque_limit[0])
    # each robot its own draw (masses within +-10 % of the nominal, limits 80-120 Nm)
    assert len({tuple(row) for row in params}) == 3
    assert np.all(np.abs(params[:, 6] / 8.0 - 1.0) <= 0.1 + 1e-12)
    assert np.all((1 / 120 - 1e-12 <= params[:, -1]) & (params[:, -1] <= 1 / 80 + 1e-12))
    # the ideal robot: the nominal values, no torque limit -> 0
    ideal = RRR3TrackVectorEnv(1, controller="afc")
    ideal.reset(seed=0)
    row = dict(zip(EPISODE_PARAMETER_NAMES, ideal.episode_parameters()[0]))
    assert row["mass_7"] == 8.0 and row["inverse_torque_limit"] == 0.0
    assert row["sensor_latency"] == 0.0 and row["payload_mass"] == 0.0
