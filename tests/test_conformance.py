"""Conformance with Gymnasium's and SB3's conventions: copies and pickles that
continue bitwise, shipped to subprocesses; one id per task with fixed spaces; ``dt`` the
agent step; ``reward_threshold``; ``spec.to_json``; the checkers; error messages."""

from __future__ import annotations

import copy
import pickle

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

import rrr3_gym
from controllers import AFCAILConfig, AFCConfig, PIDGains
from rrr3_gym import (
    REALISTIC_TASKS,
    REWARD_THRESHOLD,
    TASKS,
    InvalidInputError,
    ResetNeededError,
    RRR3Params,
)
from rrr3_gym.envs.core import TrackingReward
from rrr3_gym.envs.rrr3_track import RRR3TrackEnv
from rrr3_gym.envs.vector import RRR3TrackVectorEnv

COPIES = {
    "copy": copy.copy,
    "deepcopy": copy.deepcopy,
    "pickle": lambda env: pickle.loads(pickle.dumps(env)),
    "cloudpickle": lambda env: cloudpickle.loads(cloudpickle.dumps(env)),
}
# CTC and ADRC add no observation entries of their own
OBS_SIZE = {"RRR3Track-v0": 23, "RRR3TrackPID-v0": 26, "RRR3TrackAFC-v0": 30,
            "RRR3TrackAFCAIL-v0": 30, "RRR3TrackCTC-v0": 23, "RRR3TrackADRC-v0": 23}  # fmt: skip
# a realistic id's spaces are its ideal id's
OBS_SIZE.update({i.replace("-v0", "Realistic-v0"): size for i, size in OBS_SIZE.items()})


def _actions(n: int, shape=(3,), seed=0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (n, *shape)).astype(np.float32)


def _rollout(env, actions, seed=None) -> list:
    """Every number the env returns over ``actions`` (a reset, with ``seed``, after each
    episode end), as bytes, so that two rollouts compare bitwise."""
    rows = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        rows.append((obs.tobytes(), np.asarray(r).tobytes(), np.asarray(term).tobytes(),
                     np.asarray(trunc).tobytes(), _info_bytes(info)))  # fmt: skip
        if np.ndim(term) == 0 and (term or trunc):
            obs, info = env.reset(seed=seed)
            rows.append((obs.tobytes(), _info_bytes(info)))
    return rows


def _info_bytes(info: dict) -> tuple:
    return tuple((k, np.asarray(v).tobytes() if np.asarray(v).dtype != object else repr(v))
                 for k, v in sorted(info.items()))  # fmt: skip


# ---------------------------------------------------------------- copies of the single env
def _single(moment: str):
    """An env at ``moment`` and what it needs next: ("before": never reset; "mid": 7 steps
    into an episode with a random disturbance; "terminated": the torque action at zero lets
    the robot fall into a singularity at step 63)."""
    if moment == "terminated":
        env = gym.make("RRR3Track-v0", max_episode_steps=100)
        env.reset(seed=3)
        for _ in range(100):
            *_, term, trunc, _ = env.step(np.zeros(3, np.float32))
            if term:
                break
        assert term and not trunc
        return env
    env = gym.make("RRR3TrackAFCAIL-v0", disturbance="random", max_episode_steps=12)
    if moment == "mid":
        env.reset(seed=5)
        for a in _actions(7, seed=1):
            env.step(a)
    return env


@pytest.mark.parametrize("moment", ["before", "mid", "terminated"])
@pytest.mark.parametrize("kind", list(COPIES))
def test_single_env_copies_continue_bitwise(kind, moment):
    """The copy (of the unwrapped env for ``copy.copy``, whose shallow copy of a wrapper
    would share the env; of the gym.make stack otherwise) returns what the original
    returns, step for step, and the two are independent: the copy runs first to the end,
    the original after it. Episode ends reset without a seed: the generators travel too."""
    env = _single(moment)
    if kind == "copy":
        env = env.unwrapped
    other = COPIES[kind](env)
    assert other.unwrapped.core is not env.unwrapped.core
    if moment == "terminated":
        for e in (env, other):
            with pytest.raises(ResetNeededError, match="terminated"):
                e.step(np.zeros(3, np.float32))
    if moment in ("before", "terminated"):
        # the first reset: seeded (before) or not (after a termination: the generator)
        seed = 11 if moment == "before" else None
        first = [e.reset(seed=seed)[0].tobytes() for e in (other, env)]
        assert first[0] == first[1]
    actions = _actions(30, seed=2)
    b = _rollout(other, actions)
    a = _rollout(env, actions)
    assert a == b
    # and not trivially: the observations move (copies once returned frozen zeros)
    obs = np.array([np.frombuffer(row[0]) for row in a])
    assert np.all(np.ptp(obs[:, :12], axis=0) > 0)


def test_copy_drops_the_figure_and_renders_the_same_frame():
    env = RRR3TrackEnv("afc", render_mode="rgb_array")
    env.reset(seed=0)
    for a in _actions(3):
        env.step(a)
    frame = env.render()
    other = pickle.loads(pickle.dumps(env))
    assert other._renderer is None and env._renderer is not None
    assert np.array_equal(other.render(), frame)
    env.close()
    other.close()


class _FakeWindow:
    """Stands in for the matplotlib window (no display here): records the frames."""

    opened = 0

    def __init__(self, title, fps=None):
        type(self).opened += 1
        self.fps = fps
        self.frames = []

    def show(self, frame):
        self.frames.append(frame.shape)

    def close(self):
        pass


def test_human_mode_shows_its_declared_rate_and_a_copy_opens_its_own_window(monkeypatch):
    monkeypatch.setattr("rrr3_gym.rendering.HumanWindow", _FakeWindow)
    env = RRR3TrackEnv("pid", render_mode="human")
    # 100 agent steps per second; every 5th is shown: 20 frames per simulated second
    assert env.metadata["render_fps"] == pytest.approx(20.0)
    assert env._window.fps == pytest.approx(20.0)
    env.reset(seed=0)
    for a in _actions(20):
        env.step(a)
    assert len(env._window.frames) == 1 + 20 // 5  # the reset's frame and every 5th step
    opened = _FakeWindow.opened
    other = copy.deepcopy(env)
    assert other._window is None and _FakeWindow.opened == opened
    other.step(np.zeros(3, np.float32))  # step 21: not shown
    other.render()  # an explicit render opens its own window
    assert _FakeWindow.opened == opened + 1 and other._window.frames == [(480, 480, 3)]
    assert RRR3TrackEnv("pid", render_mode="rgb_array").metadata["render_fps"] == 100.0


def test_human_window_paces_frames_to_the_wall_clock(monkeypatch):
    """HumanWindow.show waits until 1 / fps after the previous frame (drawing time counts);
    a late frame waits only the 1 ms the GUI needs for its events. matplotlib faked."""
    from types import SimpleNamespace

    from rrr3_gym import rendering

    pauses, clock = [], iter([0.0, 0.01, 0.2])
    monkeypatch.setattr(rendering.time, "perf_counter", lambda: next(clock))
    window = object.__new__(rendering.HumanWindow)
    window.fps, window._due = 20.0, 0.0
    window._plt = SimpleNamespace(fignum_exists=lambda n: True, pause=pauses.append)
    window._fig = SimpleNamespace(number=1, canvas=SimpleNamespace(draw_idle=lambda: None))
    window._image = SimpleNamespace(set_data=lambda frame: None)
    for _ in range(3):
        window.show(np.zeros((4, 4, 3), np.uint8))
    assert pauses == pytest.approx([1e-3, 0.04, 1e-3])
    assert window._due == pytest.approx(0.25)


# ---------------------------------------------------------------- copies of the vector env
def _vector(moment: str):
    if moment == "terminated":
        env = gym.make_vec("RRR3Track-v0", num_envs=2, vectorization_mode="vector_entry_point")
        env.reset(seed=3)
        for _ in range(100):
            _, _, term, _, _ = env.step(np.zeros((2, 3)))
            if term.all():
                break
        assert term.all()
        return env
    env = gym.make_vec(
        "RRR3TrackAFCAIL-v0", num_envs=3, vectorization_mode="vector_entry_point",
        disturbance="random", max_episode_steps=9,
    )  # fmt: skip
    if moment == "mid":
        env.reset(seed=5)
        for a in _actions(7, (3, 3), seed=1):
            env.step(a)
    return env


@pytest.mark.parametrize("moment", ["before", "mid", "terminated"])
@pytest.mark.parametrize("kind", list(COPIES))
def test_vector_env_copies_continue_bitwise(kind, moment):
    """As for the single env, over autoresets (episodes of 9 steps: each robot draws its
    next random disturbance from its own generator, which travels with the copy)."""
    env = _vector(moment)
    other = COPIES[kind](env)
    assert other.core is not env.core
    if moment == "before":
        assert other.reset(seed=11)[0].tobytes() == env.reset(seed=11)[0].tobytes()
    actions = _actions(25, (env.num_envs, 3), seed=2)
    b = _rollout(other, actions)
    a = _rollout(env, actions)
    assert a == b
    obs = np.array([np.frombuffer(row[0]).reshape(env.num_envs, -1) for row in a])
    assert np.all(np.ptp(obs[:, 0, :12], axis=0) > 0)


# ---------------------------------------------------------------- shipped to subprocesses
ID = "RRR3TrackAFCAIL-v0"
KW = {"disturbance": "random", "max_episode_steps": 6}


def _premade():
    """A pre-made env in mid-episode (what ``SubprocVecEnv([lambda: env])`` ships)."""
    env = gym.make(ID, **KW)
    env.reset(seed=99)
    for a in _actions(3):
        env.step(a)
    return env


def _thunks():
    """Worker 0 gets a pre-made env, worker 1 a ``gym.make`` thunk. A spawned worker has
    not imported rrr3_gym: the ``module:id`` form of the id imports it."""
    premade = _premade()
    return [lambda: premade, lambda: gym.make("rrr3_gym:" + ID, **KW)]


@pytest.mark.slow
@pytest.mark.parametrize("method", ["forkserver", "spawn"])
def test_sb3_subproc_vec_env_equals_in_process(method):
    actions = _actions(14, (2, 3), seed=4)
    results = []
    for venv in (
        SubprocVecEnv(_thunks(), start_method=method),
        DummyVecEnv([lambda: gym.make(ID, **KW) for _ in range(2)]),
    ):
        venv.seed(21)
        rows = [venv.reset().tobytes()]
        for a in actions:
            obs, rewards, dones, infos = venv.step(a)
            # DummyVecEnv keeps rewards in float32, SubprocVecEnv in float64
            rows.append((obs.tobytes(), rewards.astype(np.float32).tobytes(), dones.tobytes()))
            rows += [
                info["terminal_observation"].tobytes()
                for info in infos
                if "terminal_observation" in info
            ]
        venv.close()
        results.append(rows)
    assert results[0] == results[1]
    assert sum(len(r) == 3 for r in results[0]) == 14 and len(results[0]) == 1 + 14 + 2 * 2


# spawn in the full tier (the fast tier's budget)
@pytest.mark.parametrize("method", ["forkserver", pytest.param("spawn", marks=pytest.mark.slow)])
def test_gymnasium_async_vector_env_equals_in_process(method):
    actions = _actions(14, (2, 3), seed=4)
    results = []
    for venv in (
        gym.vector.AsyncVectorEnv(_thunks(), context=method),
        gym.vector.SyncVectorEnv([lambda: gym.make(ID, **KW) for _ in range(2)]),
    ):
        rows = [venv.reset(seed=21)[0].tobytes()]
        for a in actions:
            obs, rewards, term, trunc, info = venv.step(a)
            rows.append((obs.tobytes(), rewards.tobytes(), term.tobytes(), trunc.tobytes(),
                         info["tracking_error"].tobytes()))  # fmt: skip
        venv.close()
        results.append(rows)
    assert results[0] == results[1]
    trunc = np.array([np.frombuffer(r[3], dtype=bool) for r in results[0][1:]])
    assert trunc.sum() == 4  # two episodes of 6 steps per worker: the autoreset ran


# ---------------------------------------------------------------- ids
@pytest.mark.parametrize("env_id", [*TASKS.values(), *REALISTIC_TASKS.values()])
def test_each_id_has_fixed_spaces_a_vector_entry_point_and_passes_the_checkers(env_id, monkeypatch):
    # headless (the CI): human mode is then not declared, so check_env's defaults pass
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.delenv("MPLBACKEND", raising=False)
    spec = gym.spec(env_id)
    assert spec.vector_entry_point == "rrr3_gym.envs.vector:RRR3TrackVectorEnv"
    assert spec.reward_threshold == REWARD_THRESHOLD
    env = gym.make(env_id)
    assert env.observation_space.shape == (OBS_SIZE[env_id],)
    assert env.action_space == gym.spaces.Box(-1, 1, (3,), np.float32)
    assert env.metadata["render_modes"] == ["rgb_array"]
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    assert venv.single_observation_space == env.observation_space
    assert isinstance(venv.unwrapped, RRR3TrackVectorEnv)
    with pytest.warns(UserWarning):  # about the unbounded observation Box, nothing else
        gym_check_env(env.unwrapped)
    sb3_check_env(gym.make(env_id))
    assert env.spec.to_json() == gym.make(env_id).spec.to_json()
    assert EnvSpec.from_json(env.spec.to_json()).make().observation_space == env.observation_space
    # the round trip compares equal both ways (env.spec is RRR3EnvSpec, a subclass)
    assert EnvSpec.from_json(env.spec.to_json()) == env.spec
    assert env.spec == EnvSpec.from_json(env.spec.to_json())
    assert env.spec != EnvSpec.from_json(gym.make(env_id, max_episode_steps=7).spec.to_json())


def test_human_mode_is_declared_with_a_display(monkeypatch):
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.delenv("MPLBACKEND", raising=False)
    import sys

    if "matplotlib" in sys.modules and sys.modules["matplotlib"].rcParams._get_backend_or_none():
        pytest.skip("matplotlib's backend is already chosen in this process")
    assert RRR3TrackEnv().metadata["render_modes"] == ["human", "rgb_array"]
    monkeypatch.setenv("MPLBACKEND", "agg")
    assert RRR3TrackEnv().metadata["render_modes"] == ["rgb_array"]


def test_controller_passed_to_a_per_base_id():
    """It may repeat the id's base; another value is an error naming the right id.
    RRR3Track-v0 takes any controller (compatibility)."""
    env = gym.make("RRR3TrackAFC-v0", controller="afc")
    assert env.unwrapped.controller == "afc" and env.observation_space.shape == (30,)
    with pytest.raises(
        InvalidInputError, match=r"RRR3TrackAFC-v0 runs controller='afc'.*RRR3TrackPID-v0"
    ):
        gym.make("RRR3TrackAFC-v0", controller="pid")
    with pytest.raises(InvalidInputError, match="RRR3TrackPID-v0 runs controller='pid'"):
        gym.make_vec("RRR3TrackPID-v0", 2, vectorization_mode="vector_entry_point", controller=None)
    assert gym.make("RRR3Track-v0", controller="pid").observation_space.shape == (26,)
    with pytest.raises(InvalidInputError, match="task must be None or one of"):
        RRR3TrackEnv(task="lqr")


def test_the_ids_follow_the_controller_table():
    from rrr3_gym.envs.core import controllers

    assert set(TASKS) == set(controllers()) == set(REALISTIC_TASKS)
    assert all(gym.spec(i).kwargs == ({} if b is None else {"task": b}) for b, i in TASKS.items())
    for b, i in REALISTIC_TASKS.items():
        kwargs = {**({} if b is None else {"task": b}), "realism": "realistic", "randomize": True}
        assert gym.spec(i).kwargs == {**kwargs, **rrr3_gym.REALISTIC_OPTIONS.get(b, {})}
    assert REALISTIC_TASKS["afcail"] == "RRR3TrackAFCAILRealistic-v0"
    assert REALISTIC_TASKS[None] == "RRR3TrackRealistic-v0"


def test_mistyped_keyword_names_the_class_the_user_called():
    with pytest.raises(
        TypeError,
        match=r"^RRR3TrackEnv.__init__\(\) got an unexpected keyword argument 'frame_skp' \(accepted: ",
    ):
        gym.make("RRR3TrackPID-v0", frame_skp=5)
    with pytest.raises(
        TypeError,
        match=r"^RRR3TrackVectorEnv.__init__\(\) got an unexpected keyword argument 'bogus' \(accepted: ",
    ):
        gym.make_vec("RRR3Track-v0", 2, vectorization_mode="vector_entry_point", bogus=1)
    with pytest.raises(
        TypeError, match=r"RRR3TrackEnv.__init__\(\) got an unexpected keyword argument 'parallel'"
    ):
        RRR3TrackEnv(parallel=True)


def test_unknown_keyword_uses_pythons_wording_that_clients_match():
    """TorchRL's GymEnv retries without ``frameskip`` only when the message reads Python's
    own ``unexpected keyword argument 'frameskip'``; a second unknown name is listed too."""
    with pytest.raises(TypeError) as err:
        gym.make("RRR3TrackAFCAIL-v0", frameskip=1)
    assert "got an unexpected keyword argument 'frameskip'" in str(err.value)
    with pytest.raises(TypeError, match=r"argument 'aa'; also unknown: \['zz'\] \(accepted: "):
        RRR3TrackEnv(zz=1, aa=2)


# ---------------------------------------------------------------- dt, threshold, json
def test_dt_is_the_agent_step_and_physics_dt_the_integration_step():
    env = gym.make("RRR3TrackPID-v0", frame_skip=5, dt=2e-3)
    u = env.unwrapped
    assert u.dt == 5 * 2e-3 and u.physics_dt == 2e-3 and u.core.dt == 2e-3
    assert u.metadata["render_fps"] == pytest.approx(100.0)
    env.reset(seed=0)
    for _ in range(3):
        t = env.step(np.zeros(3, np.float32))[-1]["t"]
    assert t == pytest.approx(3 * u.dt)
    venv = gym.make_vec("RRR3Track-v0", 2, vectorization_mode="vector_entry_point", frame_skip=4)
    assert venv.unwrapped.dt == pytest.approx(4e-3) and venv.unwrapped.physics_dt == 1e-3
    assert gym.make("RRR3Track-v0").unwrapped.dt * gym.spec(
        "RRR3Track-v0"
    ).max_episode_steps == pytest.approx(5.0)


def _episode_return(env_id: str) -> float:
    """The return of one default episode with zero residual, summed here."""
    env = gym.make(env_id)
    env.reset(seed=0)
    total, done = 0.0, False
    while not done:
        _, r, term, trunc, _ = env.step(np.zeros(3, np.float32))
        total += r
        done = term or trunc
    return total


def test_reward_threshold_is_the_best_return_of_the_papers_controllers():
    returns = {b: _episode_return(TASKS[b]) for b in ("pid", "afc", "afcail")}
    assert returns["afc"] > returns["afcail"] > returns["pid"]
    best = max(returns.values())
    assert 0.0 < REWARD_THRESHOLD - best < 0.01
    assert returns["afcail"] == pytest.approx(458.9119, abs=1e-4)  # as measured


def test_spec_to_json_round_trips_the_kwargs_users_pass():
    kwargs = dict(
        params=RRR3Params().replace(masses=np.array([3, 3, 3, 1, 1, 1, 9.0])),
        pid_gains=PIDGains(kp=90.0),
        afcail_config=AFCAILConfig(phi=0.5),
        reward=TrackingReward(effort_weight=0.2),
        initial_inertia=np.array([0.3, 0.3, 0.3]),
        disturbance="random",
    )
    env = gym.make("RRR3TrackAFCAIL-v0", **kwargs)
    text = env.spec.to_json()
    again = EnvSpec.from_json(text).make().unwrapped.core
    core = env.unwrapped.core
    assert again.params == core.params and again.params.masses[6] == 9.0
    # the law's configuration: (PIDGains, AFCAILConfig) for AFCAIL
    assert again.law_config == core.law_config
    assert again.law_config == (PIDGains(kp=90.0), AFCAILConfig(phi=0.5))
    assert again.reward == core.reward and again.reward.effort_weight == 0.2
    assert np.array_equal(again.law_binding.initial_inertia_spec, [0.3, 0.3, 0.3])
    afc = gym.make("RRR3TrackAFC-v0", afc_config=AFCConfig(inertia=(0.2, 0.2, 0.2)))
    assert EnvSpec.from_json(afc.spec.to_json()).make().unwrapped.core.law_config == (
        PIDGains(),
        AFCConfig(inertia=(0.2, 0.2, 0.2)),
    )
    callable_env = gym.make("RRR3Track-v0", disturbance=lambda t: np.zeros(3))
    with pytest.raises(
        InvalidInputError, match=r"kwargs \['disturbance'\] of RRR3Track-v0 have no JSON form"
    ):
        callable_env.spec.to_json()
    assert rrr3_gym.envs.rrr3_track.RRR3EnvSpec  # the spec class that says so


@pytest.mark.parametrize("env_id", sorted([*TASKS.values(), *REALISTIC_TASKS.values()]))
def test_observation_names_are_public_on_both_envs(env_id):
    env = gym.make(env_id)
    names = env.unwrapped.observation_names
    assert isinstance(names, tuple) and all(isinstance(n, str) for n in names)
    assert len(names) == env.observation_space.shape[0] == len(set(names))
    assert names[:3] == ("joint_error[0]", "joint_error[1]", "joint_error[2]")
    assert names[8] == "orientation_error"  # the docstring's table: entry 8
    vec = gym.make_vec(env_id, 2, vectorization_mode="vector_entry_point")
    assert vec.unwrapped.observation_names == names
    env.close()
    vec.close()
