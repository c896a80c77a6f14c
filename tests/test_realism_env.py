"""Realism in the env and the closed loop: the signal chain and the plant of
``rrr3_gym.realism`` inside the compiled frame loop.

Batching (vector = single envs, bitwise, any thread split) under every preset; the torque
limit and what AFC feeds back; latencies as exact shifts; measured vs true errors; the
per-episode draws and the calibration error; bad inputs; run_closed_loop = the env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec

import rrr3_gym
from controllers import AFC, AFCAIL
from rrr3_gym import REALISTIC_TASKS, realism
from rrr3_gym.closed_loop import joint_reference, run_closed_loop
from rrr3_gym.envs import _frame_kernel as FK
from rrr3_gym.errors import InvalidInputError, InvalidParameterError
from rrr3_gym.kinematics import leg_points
from rrr3_gym.params import RRR3Params
from rrr3_gym.trajectories import make_trajectory

N = 3
PRESET_KW = {
    "ideal": dict(realism="ideal"),
    "realistic": dict(realism="realistic", randomize=True),
    "harsh": dict(realism="harsh", randomize=True),
}


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def _vec(parallel, **kw):
    return gym.make_vec("RRR3Track-v0", num_envs=N, vectorization_mode="vector_entry_point",
                        parallel=parallel, **kw)  # fmt: skip


# ---------------------------------------------------------------- batching
@pytest.mark.parametrize("preset", sorted(PRESET_KW))
def test_vector_env_equals_single_envs_bitwise_under_every_preset(preset):
    """Robot i of a batch seeded s is the single env seeded s + i, bitwise, through
    autoresets (NEXT_STEP, reproduced by hand), with and without threads."""
    kw = dict(controller="afcail", disturbance="random", max_episode_steps=4, **PRESET_KW[preset])
    vecs = [_vec(False, **kw), _vec(True, **kw)]
    singles = [gym.make("RRR3Track-v0", **kw) for _ in range(N)]
    outs = [v.reset(seed=40) for v in vecs]
    firsts = [env.reset(seed=40 + i) for i, env in enumerate(singles)]
    for obs, _ in outs:
        np.testing.assert_array_equal(obs, np.stack([f[0] for f in firsts]))
    rng = np.random.default_rng(2)
    pending = [False] * N
    ended = 0
    for _ in range(11):
        actions = rng.uniform(-1.0, 1.0, (N, 3))
        results = [v.step(actions) for v in vecs]
        for i, env in enumerate(singles):
            if pending[i]:
                s_obs, s_info = env.reset()
                expected = (s_obs, 0.0, False, False, s_info)
            else:
                expected = env.step(actions[i])
            for obs, reward, term, trunc, info in results:
                np.testing.assert_array_equal(obs[i], expected[0])
                assert reward[i] == expected[1]
                assert (term[i], trunc[i]) == (expected[2], expected[3])
                for key in ("joint_error", "measured_joint_error", "torque"):
                    np.testing.assert_array_equal(info[key][i], expected[4][key])
            pending[i] = bool(expected[2] or expected[3])
            ended += pending[i]
    assert ended >= 2 * N  # two episode ends per robot: the autoresets redrew the episodes
    if preset != "ideal":
        # the draws differ between robots (seed + i), so the batch is not one robot N times
        lengths = [vecs[0].unwrapped.core.episode_params[i].l1 for i in range(N)]
        assert len(set(lengths)) == N


# ---------------------------------------------------------------- actuators
@pytest.mark.parametrize("base", [None, *sorted(rrr3_gym.TASKS.keys() - {None})])
def test_applied_torque_never_exceeds_the_limit(base):
    limit = 25.0
    kw = {} if base is None else {"residual_scale": 40.0}
    env = gym.make("RRR3Track-v0", controller=base, actuators={"torque_limit": limit},
                   disturbance="random", **kw)  # fmt: skip
    core = env.unwrapped.core
    env.reset(seed=1)
    core.start_recording()
    rng = np.random.default_rng(3)
    for _ in range(15):
        *_, term, _, info = env.step(rng.uniform(-1, 1, 3))
        assert np.all(np.abs(info["torque"]) <= limit)
        if term:
            break
    rows = core.take_records()
    ok = rows[:, 0, FK.REC_PRE_OK] != 0
    applied = rows[ok, 0, FK.REC_TORQUE : FK.REC_TORQUE + 3]
    assert ok.sum() >= 10 and np.all(np.abs(applied) <= limit)
    assert np.max(np.abs(applied)) == limit  # the limit was reached: the clip acted


def test_afc_feeds_back_the_clipped_torque():
    """Replaying the run's own measurements into a fresh AFC reproduces its torques only
    when the fed-back torque is the applied (clipped) one, not the command."""
    limit = 20.0
    r = run_closed_loop(None, AFC(), duration=0.15, actuators={"torque_limit": limit},
                        on_failure="truncate")  # fmt: skip
    applied, tau = r["applied_torque"], r["tau"]
    assert np.all(np.abs(applied) <= limit) and np.max(np.abs(tau)) > 2 * limit
    np.testing.assert_array_equal(applied, np.clip(tau, -limit, limit))  # no lag, no latency

    def replay(fed_back):
        ctrl = AFC()
        ctrl.reset()
        prev, out = np.zeros(3), []
        for k in range(len(r["t"])):
            out.append(ctrl(r["t"][k], r["theta"][k], r["theta_dot"][k], r["theta_ddot"][k], prev,
                            r["theta_d"][k], r["theta_dot_d"][k], r["theta_ddot_d"][k],
                            position_error=r["position_error"][k], pose=r["pose"][k]))  # fmt: skip
            prev = fed_back[k]
        return np.array(out)

    np.testing.assert_allclose(replay(applied), tau, rtol=0, atol=1e-9)
    assert np.max(np.abs(replay(tau) - tau)) > 1.0


# ---------------------------------------------------------------- latencies
def _torque_mode_run(steps, **kw):
    """Torque mode (the plant does not depend on the sensors) at frame_skip 1 under a step
    input: the per-step phys rows, observations and infos."""
    env = gym.make("RRR3Track-v0", frame_skip=1, **kw)
    core = env.unwrapped.core
    obs, info = env.reset(seed=0)
    phys, obss, infos = [core.phys[0].copy()], [obs], [info]
    for k in range(steps):
        obs, _, _, _, info = env.step(np.full(3, 0.0 if k < 5 else 0.3))
        phys.append(core.phys[0].copy())
        obss.append(obs)
        infos.append(info)
    return np.array(phys), np.array(obss), infos


@pytest.mark.parametrize("d", [1, 3])
def test_sensing_latency_shifts_the_measured_signals_by_d_steps(d):
    steps = 20
    ideal, obs0, _ = _torque_mode_run(steps)
    late, obs_d, _ = _torque_mode_run(steps, sensors={"latency": d * 1e-3})
    np.testing.assert_array_equal(late[:, : FK.P_J], ideal[:, : FK.P_J])  # the same plant
    meas = [(FK.P_MTH, FK.P_TH), (FK.P_MTHD, FK.P_THD), (FK.P_MTHDD, FK.P_THDD),
            (FK.P_MTAU, FK.P_TAU)]  # fmt: skip
    for m, t in meas:
        np.testing.assert_array_equal(late[d:, m : m + 3], ideal[:-d, t : t + 3])
        np.testing.assert_array_equal(late[:d, m : m + 3], np.broadcast_to(ideal[0, t : t + 3],
                                                                           (d, 3)))  # fmt: skip
    for name in ("measured_acceleration", "applied_torque"):
        sl, _ = FK.OBS_SLICES[name]
        np.testing.assert_array_equal(obs_d[d:, sl], obs0[:-d, sl])
    # the measured pose is the FK of the old angles: the old pose (to FK's tolerance)
    np.testing.assert_allclose(late[d:, FK.P_MPOSE : FK.P_MPOSE + 3],
                               ideal[:-d, FK.P_POSE : FK.P_POSE + 3], rtol=0, atol=1e-12)  # fmt: skip
    assert np.max(np.abs(np.diff(ideal[:, FK.P_TH : FK.P_TH + 3], axis=0))) > 0  # it moved


@pytest.mark.parametrize("d", [1, 4])
def test_command_latency_delays_the_applied_torque_by_d_steps(d):
    _, _, infos = _torque_mode_run(15, actuators={"latency": d * 1e-3})
    commands = np.array([np.full(3, 0.0 if k < 5 else 30.0) for k in range(15)])  # 100 Nm/unit
    applied = np.array([info["torque"] for info in infos[1:]])
    expected = np.vstack([np.zeros((d, 3)), commands[:-d]])
    np.testing.assert_allclose(applied, expected, rtol=1e-15, atol=0)


# ---------------------------------------------------------------- measured vs true
def test_measured_joint_error_is_of_the_measured_angles_and_the_reward_of_the_true_state():
    env = gym.make("RRR3Track-v0", controller="afcail", sensors={"encoder_noise": 2e-3})
    core = env.unwrapped.core
    env.reset(seed=4)
    traj = make_trajectory("paper")
    for _ in range(5):
        _, reward, _, _, info = env.step(np.zeros(3))
    t = info["t"]
    _, theta_d, _, _ = joint_reference(RRR3Params(), traj, np.array([0.0, t]))
    theta_d = theta_d[-1]
    phys = core.phys[0]
    measured = phys[FK.P_MTH : FK.P_MTH + 3]
    true = phys[FK.P_TH : FK.P_TH + 3]
    np.testing.assert_allclose(info["measured_joint_error"], _wrap(theta_d - measured), atol=1e-12)
    np.testing.assert_allclose(info["joint_error"], _wrap(theta_d - true), atol=1e-12)
    assert np.max(np.abs(measured - true)) > 5e-4  # the noise is there (sigma 2e-3 rad)
    # the reward's position term from the true pose (closure-consistent with the true theta)
    B, C = leg_points(RRR3Params(), true, phys[FK.P_POSE : FK.P_POSE + 3])
    np.testing.assert_allclose(np.linalg.norm(C - B, axis=-1), RRR3Params().l2, atol=1e-9)
    e_true = np.linalg.norm(phys[FK.P_POSE : FK.P_POSE + 2] - traj.pose(t)[:2])
    e_meas = np.linalg.norm(phys[FK.P_MPOSE : FK.P_MPOSE + 2] - traj.pose(t)[:2])
    assert info["tracking_error"] == pytest.approx(e_true, abs=1e-12)
    assert info["reward_position"] == pytest.approx(0.5 * np.exp(-e_true / 0.01), abs=1e-12)
    assert abs(e_meas - e_true) > 1e-4
    sl, scale = FK.OBS_SLICES["joint_error"]
    np.testing.assert_allclose(env.unwrapped._obs[sl] * scale, info["measured_joint_error"],
                               atol=1e-15)  # fmt: skip


# ---------------------------------------------------------------- draws
def test_randomized_parameters_repeat_per_seed_and_the_reference_keeps_the_nominal_robot():
    rz = {"mass_scale": (0.8, 1.2), "link_length_scale": (0.99, 1.01), "torque_limit": (60, 90)}
    env = gym.make("RRR3TrackAFCAIL-v0", randomize=rz)
    core = env.unwrapped.core

    def draw(seed):
        env.reset(seed=seed)
        return core.episode_params[0], core.episode_realism[0], core.phys[0].copy()

    a, b, c = draw(1), draw(1), draw(2)
    assert a[0] == b[0] and a[1] == b[1] and np.array_equal(a[2], b[2])
    assert a[0] != c[0] and a[1].actuators != c[1].actuators
    nominal = RRR3Params()
    plant = a[0]
    assert plant.l1 != nominal.l1 and 0.99 * nominal.l1 <= plant.l1 <= 1.01 * nominal.l1
    assert np.all(plant.masses >= 0.8 * nominal.masses) and np.all(
        plant.masses <= 1.2 * nominal.masses
    )
    assert 60 <= a[1].actuators.torque_limit[0] <= 90
    # calibration error: the controllers' reference is the nominal robot's IK ...
    t = np.arange(core.ref.shape[1]) * core.dt
    _, theta_d, _, _ = joint_reference(nominal, "paper", t)
    np.testing.assert_array_equal(core.ref[0, :, FK.REF_THETA : FK.REF_THETA + 3], theta_d)
    # ... while the plant is assembled with its own link lengths (closure |C - B| = l2)
    B, C = leg_points(plant, a[2][FK.P_TH : FK.P_TH + 3], a[2][FK.P_POSE : FK.P_POSE + 3])
    np.testing.assert_allclose(np.linalg.norm(C - B, axis=-1), plant.l2, atol=1e-12)
    assert abs(np.linalg.norm(C - B, axis=-1) - nominal.l2).max() > 1e-4


# ---------------------------------------------------------------- bad inputs
@pytest.mark.parametrize(
    "kw, error, match",
    [
        (dict(sensors={"encoder_noise": -1.0}), InvalidParameterError, "encoder_noise"),
        (dict(sensors={"latency": 1.5e-3}), InvalidParameterError, "latency"),
        (dict(actuators={"torque_limit": 0.0}), InvalidParameterError, "torque_limit"),
        (dict(randomize={"mass_scale": (1.2, 0.8)}), InvalidParameterError, "mass_scale"),
        (dict(realism="lab"), InvalidInputError, "realism must be one of"),
        (dict(sensors={"noise": 1.0}), InvalidInputError, "unknown field"),
        (dict(friction={"viscous": float("nan")}), InvalidParameterError, "viscous"),
        (dict(randomize={"sensor_latency": (0.0, 0.1)}), InvalidParameterError, "sensor_latency"),
    ],
)
def test_bad_realism_inputs_raise_the_named_error(kw, error, match):
    with pytest.raises(error, match=match):
        gym.make("RRR3TrackAFCAIL-v0", **kw)
    with pytest.raises(error, match=match):
        run_closed_loop(None, AFCAIL(), duration=0.01, **kw)


def test_a_failed_reset_leaves_the_live_env_as_it_was():
    """A draw whose robot cannot be assembled raises at reset; nothing was changed."""
    # unwrapped: Gymnasium's passive checker cannot take a reset that raised
    env = gym.make("RRR3TrackAFCAIL-v0", randomize={"link_length_scale": (0.7, 1.0)}).unwrapped
    core = env.core
    good = bad = None
    for seed in range(30):
        try:
            env.reset(seed=seed)
            good = seed if good is None else good
        except InvalidParameterError:
            bad = seed if bad is None else bad
    assert good is not None and bad is not None
    env.reset(seed=good)
    env.step(np.zeros(3))
    saved = [a.copy() for a in (core.phys, core.istate, core.ctrl, core.obs, core._pk_all,
                                core._scfg, core._sst)]  # fmt: skip
    params = list(core.episode_params)
    with pytest.raises(InvalidParameterError, match="link_length_scale"):
        env.reset(seed=bad)
    for before, now in zip(saved, (core.phys, core.istate, core.ctrl, core.obs, core._pk_all,
                                   core._scfg, core._sst), strict=True):  # fmt: skip
        np.testing.assert_array_equal(before, now)
    assert core.episode_params == params


def test_spec_to_json_round_trips_the_realism_kwargs():
    kw = dict(
        realism=realism.resolve("harsh", randomize=True),
        sensors=realism.Sensors(accel_noise=3.0, accel_bias=0.5),
        actuators={"torque_limit": 70.0},
        randomize={"mass_scale": (0.9, 1.1)},
    )
    env = gym.make("RRR3TrackAFCAIL-v0", **kw)
    again = EnvSpec.from_json(env.spec.to_json()).make().unwrapped.core
    assert again.realism == env.unwrapped.core.realism
    assert (
        again.realism.sensors.accel_noise == 3.0 and again.realism.actuators.torque_limit[0] == 70
    )
    rid = REALISTIC_TASKS["afcail"]
    assert gym.make(rid).unwrapped.core.realism == realism.resolve("realistic", randomize=True)


# ---------------------------------------------------------------- closed loop = env
@pytest.mark.parametrize("preset", ["realistic", "harsh"])
def test_run_closed_loop_equals_the_env_rollout_of_the_same_base(preset):
    """run_closed_loop(seed=s) of a base and the env seeded s with a zero residual at
    frame_skip 1 are the same loop: bitwise equal states and torques."""
    kw = dict(realism=preset, randomize=True, friction={"coulomb": 1.0},
              payload={"mass": 0.5, "at": 0.05})  # fmt: skip
    r = run_closed_loop(None, AFCAIL(), duration=0.12, seed=7, on_failure="truncate", **kw)
    env = gym.make("RRR3TrackAFCAIL-v0", frame_skip=1, **kw)
    core = env.unwrapped.core
    env.reset(seed=7)
    theta, pose, applied, base = [core.phys[0, FK.P_TH : FK.P_TH + 3].copy()], [], [], []
    pose.append(core.phys[0, FK.P_POSE : FK.P_POSE + 3].copy())
    for _ in range(len(r["t"]) - 1):
        _, _, term, _, info = env.step(np.zeros(3))
        theta.append(core.phys[0, FK.P_TH : FK.P_TH + 3].copy())
        pose.append(core.phys[0, FK.P_POSE : FK.P_POSE + 3].copy())
        applied.append(info["torque"])
        base.append(info["base_torque"])
        assert not term
    np.testing.assert_array_equal(r["theta"], np.array(theta))
    np.testing.assert_array_equal(r["pose"], np.array(pose))
    np.testing.assert_array_equal(r["applied_torque"][:-1], np.array(applied))
    np.testing.assert_array_equal(r["tau"][:-1], np.array(base))
    assert np.max(np.abs(r["applied_torque"] - r["tau"])) > 0  # the actuators acted


def test_copies_of_a_realistic_env_continue_bitwise():
    """The episode's draws, noise key and sensor / actuator rings travel with a copy."""
    import copy
    import pickle

    env = gym.make(REALISTIC_TASKS["afcail"])
    env.reset(seed=3)
    for _ in range(5):
        env.step(np.full(3, 0.1))
    copies = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    for k in range(5):
        a = np.full(3, 0.05 * k)
        obs = env.step(a)[0]
        for other in copies:
            np.testing.assert_array_equal(other.step(a)[0], obs)
