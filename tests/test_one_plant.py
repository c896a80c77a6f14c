"""One plant under every front end: the env, ``run_closed_loop`` and the ``Simulator`` step
one :class:`~rrr3_gym.plant.Plant` through the same compiled kernels (friction, payload
pick-up included), so they reach identical states, bitwise."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import rrr3_gym  # noqa: F401  (registers the ids)
from controllers import PID
from rrr3_gym import realism
from rrr3_gym.closed_loop import run_closed_loop
from rrr3_gym.envs import _frame_kernel as FK
from rrr3_gym.plant import Plant
from rrr3_gym.simulator import Simulator
from rrr3_gym.trajectories import make_trajectory

STEPS = 120
FRICTION = realism.PRESETS["realistic"].friction
PAYLOAD = realism.Payload(mass=1.5, inertia=0.02, offset=(0.03, -0.02), at=0.05)


def test_env_closed_loop_and_simulator_reach_identical_states():
    run = run_closed_loop(None, PID(), duration=STEPS * 1e-3, friction=FRICTION, payload=PAYLOAD)
    states = np.concatenate([run["theta"], run["theta_dot"], run["pose"]], axis=-1)

    k = round(PAYLOAD.at / 1e-3)  # the pick-up: the sample of t_k carries the new rates
    after = [j for j in range(STEPS) if j != k - 1]  # states[1:] is t_1 .. t_STEPS

    env = gym.make("RRR3Track-v0", controller="pid", frame_skip=1, friction=FRICTION,
                   payload=PAYLOAD)  # fmt: skip
    env.reset(seed=0)
    core = env.unwrapped.core
    stepped = []
    for _ in range(STEPS):
        env.step(np.zeros(3))
        stepped.append(core.phys[0, FK.P_TH : FK.P_POSE + 3].copy())
    stepped = np.array(stepped)
    assert np.array_equal(stepped[after], states[1:][after])

    sim = Simulator(friction=FRICTION, payload=PAYLOAD)
    # one front end: both hold a Plant with the same kernel rows (run_closed_loop runs the env)
    assert isinstance(core.plant, Plant) and isinstance(sim.plant, Plant)
    assert np.array_equal(core.plant.pk, sim.plant.pk) and core.plant.flags == sim.plant.flags
    assert np.array_equal(core.plant.X, sim.plant.X)
    sim.reset(pose=make_trajectory("paper").pose(0.0))  # the start the other two polish
    assert np.array_equal(np.concatenate([sim.theta, sim.theta_dot, sim.pose]), states[0])
    driven = []
    for j in range(STEPS):
        sim.step(run["applied_torque"][j] + run["disturbance"][j])
        driven.append(np.concatenate([sim.theta, sim.theta_dot, sim.pose]))
    assert np.array_equal(np.array(driven), stepped)
    # at t_k the configuration is the same and the rates jumped (the momentum balance)
    assert np.array_equal(stepped[k - 1][[0, 1, 2, 6, 7, 8]], states[k][[0, 1, 2, 6, 7, 8]])
    assert np.abs(stepped[k - 1][3:6] - states[k][3:6]).max() > 1e-3
    bare = run_closed_loop(None, PID(), duration=STEPS * 1e-3, friction=FRICTION)
    assert np.array_equal(bare["theta_dot"][:k], run["theta_dot"][:k])
