"""agents.sb3_vec_env: the batched SB3 VecEnv equals SB3's DummyVecEnv over single envs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

import rrr3_gym  # noqa: F401  (registers RRR3Track-v0)
from agents.sb3_vec_env import RRR3SB3VecEnv, make_sb3_vec_env
from rrr3_gym.envs.configs import EnvConfig
from rrr3_gym.errors import InvalidInputError


def _pair(n: int, max_steps: int, **kwargs):
    mine = RRR3SB3VecEnv(n, max_episode_steps=max_steps, **kwargs)
    ref = DummyVecEnv(
        [lambda: gym.make("RRR3Track-v0", max_episode_steps=max_steps, **kwargs) for _ in range(n)]
    )
    return mine, ref


def _assert_info_equal(a: dict, b: dict, where: str) -> None:
    assert set(a) == set(b), f"{where}: keys differ {set(a) ^ set(b)}"
    for key in a:
        x, y = a[key], b[key]
        if x is None or isinstance(x, (str, bool)):
            assert x == y, f"{where}: {key} {x!r} != {y!r}"
            assert type(x) is type(y), f"{where}: {key} types {type(x)} vs {type(y)}"
        else:
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-12, err_msg=f"{where}: {key}")


def _run_equal(mine, ref, steps: int, action_fn, seed: int) -> tuple[int, int]:
    mine.seed(seed)
    ref.seed(seed)
    np.testing.assert_allclose(mine.reset(), ref.reset(), rtol=0, atol=1e-12)
    rng = np.random.default_rng(seed)
    truncations = terminations = 0
    for k in range(steps):
        actions = action_fn(rng)
        o1, r1, d1, i1 = mine.step(actions)
        o2, r2, d2, i2 = ref.step(actions)
        np.testing.assert_allclose(o1, o2, rtol=0, atol=1e-12, err_msg=f"obs at step {k}")
        np.testing.assert_allclose(r1, r2, rtol=0, atol=1e-12, err_msg=f"reward at step {k}")
        assert r1.dtype == r2.dtype == np.float32
        np.testing.assert_array_equal(d1, d2, err_msg=f"dones at step {k}")
        for i, (a, b) in enumerate(zip(i1, i2, strict=True)):
            _assert_info_equal(a, b, f"step {k} env {i}")
            if d1[i]:
                truncations += a["TimeLimit.truncated"]
                terminations += "termination_reason" in a
    return truncations, terminations


def test_equals_dummy_vec_env_through_truncations_and_random_draws():
    # random disturbance and random initial IN: every reset draws from each robot's stream,
    # so the seeds (s + i) and the autoreset order must match DummyVecEnv's exactly
    kwargs = dict(controller="afcail", disturbance="random", initial_inertia="random")
    mine, ref = _pair(3, 20, **kwargs)
    truncations, terminations = _run_equal(
        mine, ref, 65, lambda rng: rng.uniform(-1, 1, (3, 3)).astype(np.float32), seed=7
    )
    assert truncations == 9 and terminations == 0  # 3 robots x 3 episode ends in 65 steps


def test_config_object_is_the_flat_kwargs_env():
    """``config=`` an EnvConfig builds the env its flat kwargs build: the same steps, bitwise,
    through random draws at every reset."""
    kwargs = dict(controller="afcail", disturbance="random", initial_inertia="random",
                  realism="realistic", randomize=True)  # fmt: skip
    config = EnvConfig.from_kwargs(**kwargs)
    flat = RRR3SB3VecEnv(2, max_episode_steps=4, **kwargs)
    mine = RRR3SB3VecEnv(2, max_episode_steps=4, config=config)
    assert mine.config == flat.config == config
    rng = np.random.default_rng(1)
    for venv in (flat, mine):
        venv.seed(5)
    np.testing.assert_array_equal(flat.reset(), mine.reset())
    for _ in range(9):
        actions = rng.uniform(-1, 1, (2, 3)).astype(np.float32)
        for a, b in zip(flat.step(actions)[:3], mine.step(actions)[:3], strict=True):
            np.testing.assert_array_equal(a, b)
    RRR3SB3VecEnv(1, config=config, controller="afcail")  # a keyword that agrees is checked
    with pytest.raises(InvalidInputError, match="config disagrees"):
        RRR3SB3VecEnv(1, config=config, frame_skip=5)


def test_equals_dummy_vec_env_through_physics_failures():
    # full bang-bang torques drive the torque-action env into singular configurations
    mine, ref = _pair(3, 50, controller=None)
    truncations, terminations = _run_equal(
        mine, ref, 90, lambda rng: np.sign(rng.uniform(-1, 1, (3, 3))).astype(np.float32), seed=0
    )
    assert terminations >= 3 and truncations >= 1


def test_terminal_observation_and_same_step_reset():
    venv = RRR3SB3VecEnv(2, max_episode_steps=3, controller="afcail")
    venv.seed(0)
    first = venv.reset()
    for _ in range(2):
        _, _, dones, infos = venv.step(np.zeros((2, 3), np.float32))
        assert not dones.any() and all(info["TimeLimit.truncated"] is False for info in infos)
    obs, _, dones, infos = venv.step(np.zeros((2, 3), np.float32))
    assert dones.all()
    for i in range(2):
        assert infos[i]["TimeLimit.truncated"] is True
        assert infos[i]["t"] == pytest.approx(0.03)
        # the terminal observation is the end of the episode; obs is the new episode's start
        assert not np.allclose(infos[i]["terminal_observation"], first[i])
        np.testing.assert_array_equal(obs[i], first[i])


def test_vec_monitor_and_seeding():
    venv = make_sb3_vec_env(2, seed=3, max_episode_steps=5, controller="afcail",
                            disturbance="random")  # fmt: skip
    assert isinstance(venv, VecMonitor)
    venv.reset()
    for _ in range(5):
        _, rewards, dones, infos = venv.step(np.zeros((2, 3), np.float32))
    assert dones.all() and all(info["episode"]["l"] == 5 for info in infos)
    # robots 0 and 1 are seeded 3 and 4: different random disturbances
    d = [info["terminal_observation"] for info in infos]
    assert not np.allclose(d[0], d[1])


def test_errors():
    venv = RRR3SB3VecEnv(2, controller="afcail")
    with pytest.raises(InvalidInputError, match="call reset"):
        venv.step(np.zeros((2, 3)))
    with pytest.raises(InvalidInputError, match="one options dict"):
        venv.set_options([{"reset_learning": True}, {}])
        venv.reset()
    with pytest.raises(InvalidInputError, match="set_attr"):
        venv.set_attr("dt", 0.1)
    with pytest.raises(TypeError, match="bogus"):
        RRR3SB3VecEnv(2, controller="afcail", bogus=1)
    assert venv.get_attr("frame_skip") == [10, 10]
    assert venv.env_is_wrapped(VecMonitor) == [False, False]


def test_info_keys_select_what_the_info_dicts_carry():
    """info_keys=() (what training uses) leaves the rollout unchanged and the info dicts
    with SB3's own entries only; a named subset carries just those; unknown names fail."""
    kw = dict(controller="afcail", max_episode_steps=5)
    full, lean, some = (
        RRR3SB3VecEnv(2, info_keys=k, **kw) for k in (None, (), ("tracking_error",))
    )
    for venv in (full, lean, some):
        venv.seed(3)
        venv.reset()
    rng = np.random.default_rng(0)
    for _ in range(7):  # through a truncation at step 5
        a = rng.uniform(-1, 1, (2, 3))
        (o1, r1, d1, i1), (o2, r2, d2, i2), (o3, r3, d3, i3) = (
            v.step(a) for v in (full, lean, some)
        )
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r3)
        np.testing.assert_array_equal(d1, d2)
        for a_full, a_lean, a_some in zip(i1, i2, i3):
            assert set(a_lean) == {"TimeLimit.truncated"} | ({"terminal_observation"} & set(a_full))
            assert a_some["tracking_error"] == a_full["tracking_error"]
            assert "torque" not in a_some
    with pytest.raises(InvalidInputError, match=r"info_keys \['nope'\] are not in this env's info"):
        bad = RRR3SB3VecEnv(1, info_keys=("nope",), **kw)
        bad.reset()
        bad.step(np.zeros((1, 3)))
    with pytest.raises(InvalidInputError, match="info_keys must be None or a sequence"):
        RRR3SB3VecEnv(1, info_keys="tracking_error", **kw)
