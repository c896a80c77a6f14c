"""The native batched RRR3Track-v0 (rrr3_gym.envs.vector): gym.make_vec, N batched envs =
N single envs step by step (1e-12) through terminations, truncations and NEXT_STEP
autoresets, a failure ends only its own env, per-env seeding, partial resets, errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, VectorEnv

import rrr3_gym  # noqa: F401
from rrr3_gym.envs.vector import RRR3TrackVectorEnv

N = 6


def make_vec(n=N, **kw):
    return gym.make_vec("RRR3Track-v0", num_envs=n, vectorization_mode="vector_entry_point", **kw)


def test_make_vec_returns_the_native_vector_env():
    env = make_vec(controller="afcail")
    assert isinstance(env, RRR3TrackVectorEnv) and isinstance(env, VectorEnv)
    assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert env.max_episode_steps == 500  # passed on from the registration
    assert env.single_observation_space.shape == (30,)
    assert env.observation_space.shape == (N, 30)
    assert env.action_space.shape == (N, 3)
    obs, info = env.reset(seed=0)
    assert obs.shape == (N, 30) and info["tracking_error"].shape == (N,)
    assert info["joint_error"].shape == (N, 3) and info["_joint_error"].all()


def _single_envs(n, seed, **kw):
    envs = [gym.make("RRR3Track-v0", **kw) for _ in range(n)]
    first = [env.reset(seed=seed + i) for i, env in enumerate(envs)]
    return envs, first


def _compare(vec_out, singles, i, atol=1e-12):
    obs, reward, term, trunc, info = vec_out
    s_obs, s_reward, s_term, s_trunc, s_info = singles
    np.testing.assert_allclose(obs[i], s_obs, rtol=0, atol=atol)
    assert reward[i] == pytest.approx(s_reward, abs=atol)
    assert (term[i], trunc[i]) == (s_term, s_trunc)
    for key in ("tracking_error", "orientation_error", "joint_error", "torque", "IN"):
        if key in s_info:
            np.testing.assert_allclose(info[key][i], s_info[key], rtol=0, atol=atol)
    if s_term:
        assert info["termination_reason"][i] == s_info["termination_reason"]


@pytest.mark.parametrize(
    "kw",
    [
        # torque mode under random large actions: robots fail at different steps
        dict(disturbance="random", action_scale=60.0),
        # AFCAIL residual, random initial IN and disturbance, short episodes (truncation)
        dict(
            controller="afcail",
            disturbance="random",
            initial_inertia="random",
            max_episode_steps=37,
        ),  # fmt: skip
    ],
)
def test_batched_equals_single_envs_step_by_step(kw):
    """Robot i of a batch reset with seed s is the single env reset with seed s + i, with
    Gymnasium's NEXT_STEP autoreset reproduced by hand for the single envs."""
    vec = make_vec(**kw)
    singles, first = _single_envs(N, 100, **kw)
    obs, info = vec.reset(seed=100)
    for i in range(N):
        np.testing.assert_allclose(obs[i], first[i][0], rtol=0, atol=1e-12)
    rng = np.random.default_rng(1)
    pending = [False] * N  # single env i ended last step: reset it now
    ended = 0
    for _ in range(120):
        actions = rng.uniform(-1.0, 1.0, (N, 3))
        out = vec.step(actions)
        for i, env in enumerate(singles):
            if pending[i]:
                s_obs, s_info = env.reset()
                expected = (s_obs, 0.0, False, False, s_info)
            else:
                expected = env.step(actions[i])
            _compare(out, expected, i)
            pending[i] = bool(expected[2] or expected[3])
            ended += pending[i]
        # a failure ends only its own env: the reason is there (masked by the robots that
        # terminated, "" for the others: never None) only on a step where one terminated
        term, info = out[2], out[4]
        assert ("termination_reason" in info) == term.any()
        if term.any():
            assert np.array_equal(info["_termination_reason"], term)
            assert all(bool(r) == t for r, t in zip(info["termination_reason"], term))
    assert ended >= N  # the run went through episode ends (and the autoresets after them)


def test_physics_failure_ends_only_that_env():
    env = make_vec(4, action_scale=100.0, max_episode_steps=None)
    env.reset(seed=0)
    actions = np.zeros((4, 3))
    actions[2] = [1.0, -1.0, 1.0]  # drives robot 2 into a singularity quickly
    for _ in range(200):
        obs, reward, term, trunc, info = env.step(actions)
        if term.any():
            break
    assert term[2] and not term[[0, 1, 3]].any()
    assert info["termination_reason"][2] in {"singular", "assembly", "unreachable", "divergence"}
    assert list(info["termination_reason"][[0, 1, 3]]) == ["", "", ""]
    assert reward[2] == 0.0 and np.all(np.isfinite(obs))
    obs2, reward2, term2, trunc2, _ = env.step(actions)  # NEXT_STEP: robot 2 is reset
    assert reward2[2] == 0.0 and not term2[2] and not trunc2[2]
    np.testing.assert_allclose(obs2[2], env.reset(seed=0)[0][2], atol=1e-12)


def test_truncation_from_the_registration_and_autoreset():
    env = make_vec(2, controller="pid")
    env.reset(seed=0)
    for k in range(500):
        _, _, term, trunc, info = env.step(np.zeros((2, 3)))
        assert not term.any()
        assert trunc.all() == (k == 499)
    assert info["t"] == pytest.approx([5.0, 5.0])
    _, reward, term, trunc, info = env.step(np.ones((2, 3)))  # ignored: autoreset
    assert not (term.any() or trunc.any()) and np.all(reward == 0.0)
    np.testing.assert_array_equal(info["t"], 0.0)


@pytest.mark.parametrize("parallel", [True, None])
def test_threads_or_not_give_bitwise_the_same_rollout(parallel):
    """parallel=True, and parallel=None (which times both and switches), equal serial."""
    kw = dict(controller="afcail", disturbance="random", max_episode_steps=None)
    n = 64  # above PARALLEL_MIN_ENVS: parallel=None probes threads against one core
    a, b = make_vec(n, parallel=False, **kw), make_vec(n, parallel=parallel, **kw)
    oa, _ = a.reset(seed=3)
    ob, _ = b.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(12):
        act = rng.uniform(-1, 1, (n, 3))
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act)
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ra, rb)
    if parallel is None:
        assert b.core._timing == {False: [], True: []}  # the probe ran and chose


def test_seeding_per_env_and_partial_reset():
    kw = dict(disturbance="random", controller="pid")
    env = make_vec(3, **kw)
    obs, info = env.reset(seed=[5, 6, 7])
    d0 = info["disturbance"].copy()
    same, _ = _single_envs(1, 6, **kw)
    _, _, _, _, s_info = same[0].step(np.zeros(3))
    _, _, _, _, v_info = env.step(np.zeros((3, 3)))
    np.testing.assert_allclose(v_info["disturbance"][1], s_info["disturbance"], atol=1e-12)
    for _ in range(5):
        env.step(np.zeros((3, 3)))
    mask = np.array([False, True, False])
    obs2, info2 = env.reset(options={"reset_mask": mask})
    assert info2["t"][1] == 0.0 and info2["t"][0] == pytest.approx(0.06)
    # robot 1 drew a new disturbance from its own generator; the others kept theirs
    assert not np.allclose(info2["disturbance"][1], d0[1])


def test_vector_errors():
    env = make_vec(3)
    env.reset(seed=0)
    before = env.core.phys.copy()
    bad = np.zeros((3, 3))
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(bad)
    np.testing.assert_array_equal(env.core.phys, before)
    with pytest.raises(ValueError, match=r"actions must have shape \(3, 3\)"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="list of 3 seeds"):
        env.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": [1, 0, 1]})
    with pytest.raises(ValueError, match="render_mode must be None or 'rgb_array'"):
        make_vec(2, render_mode="human")
    with pytest.raises(ValueError, match="max_episode_steps must be None or a positive int"):
        RRR3TrackVectorEnv(2, max_episode_steps=0)
    with pytest.raises(TypeError, match="frame_skp"):
        make_vec(2, frame_skp=3)
    with pytest.raises(ValueError, match="autoreset_mode must be a gymnasium.vector.Autoreset"):
        make_vec(2, autoreset_mode="next")


def _assert_info_bitwise(native: dict, sync: dict, where: str) -> None:
    """Every entry SyncVectorEnv's ``info`` holds (its ``_key`` mask True) is bitwise the
    native env's, and the native env masks the same robots in (or more: every robot has
    every key there)."""
    for key, value in sync.items():
        if key.startswith("_"):
            continue
        mask = sync["_" + key]
        assert np.all(native["_" + key][mask]), f"{where}: mask of {key}"
        if isinstance(value, dict):
            _assert_info_bitwise(native[key], value, f"{where} {key}")
        elif key == "final_obs":  # Sync: an object array, None where the mask is False
            np.testing.assert_array_equal(native[key][mask], np.stack(value[mask]), err_msg=where)
        else:
            a, b = np.asarray(native[key])[mask], np.asarray(value)[mask]
            assert a.dtype == b.dtype, f"{where}: {key}"
            np.testing.assert_array_equal(a, b, err_msg=f"{where}: {key}")


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_autoreset_modes_equal_sync_vector_env_bitwise(mode):
    """autoreset_mode NEXT_STEP, SAME_STEP and DISABLED (Gymnasium 1.x's argument) give
    bitwise SyncVectorEnv's observations, rewards, terminations, truncations and info over
    the same id through truncations, random draws at every reset and (DISABLED) masked
    resets by hand."""
    kw = dict(controller="afcail", disturbance="random", initial_inertia="random",
              max_episode_steps=7)  # fmt: skip
    n = 3
    native = make_vec(n, autoreset_mode=mode.value if mode is AutoresetMode.DISABLED else mode,
                      **kw)  # fmt: skip
    sync = gym.make_vec("RRR3Track-v0", num_envs=n, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": mode}, **kw)  # fmt: skip
    assert native.autoreset_mode is mode and native.metadata["autoreset_mode"] is mode
    reset_n, reset_s = native.reset(seed=5), sync.reset(seed=5)
    rng = np.random.default_rng(0)
    ended = 0
    for k in range(18):
        if reset_n is not None:
            np.testing.assert_array_equal(reset_n[0], reset_s[0], err_msg=f"reset at {k}")
            _assert_info_bitwise(reset_n[1], reset_s[1], f"reset at step {k}")
            reset_n = None
        a = rng.uniform(-1.0, 1.0, (n, 3))
        out_n, out_s = native.step(a), sync.step(a)
        for x, y, name in zip(out_n[:4], out_s[:4], ("obs", "reward", "terminated", "truncated")):
            np.testing.assert_array_equal(x, y, err_msg=f"{name} at step {k}")
        _assert_info_bitwise(out_n[4], out_s[4], f"step {k}")
        done = out_n[2] | out_n[3]
        ended += done.sum()
        assert ("final_obs" in out_n[4]) == (mode is AutoresetMode.SAME_STEP and done.any())
        if mode is AutoresetMode.DISABLED and done.any():
            with pytest.raises(rrr3_gym.ResetNeededError, match="reset_mask"):
                native.step(a)
            reset_n = native.reset(options={"reset_mask": done})
            reset_s = sync.reset(options={"reset_mask": done.copy()})
    assert ended >= 2 * n  # every robot went through two episode ends


def test_vector_rgb_array_render():
    env = make_vec(2, controller="pid", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(20):
        env.step(np.zeros((2, 3)))
    frames = env.render()
    assert len(frames) == 2 and all(f.shape == (480, 480, 3) for f in frames)
    assert frames[0].dtype == np.uint8
    env.close()


def test_core_step_active_mask_leaves_the_others_untouched():
    """core.step(active=mask): the robots outside the mask keep every array row (state,
    controller, outputs, clock) and the others step exactly as without the mask."""
    from rrr3_gym.envs.core import TrackingCore
    from rrr3_gym.errors import InvalidInputError

    cores = [TrackingCore(3, controller="afcail") for _ in range(2)]
    for core in cores:
        core.reset(np.ones(3, dtype=bool), [np.random.default_rng(s) for s in range(3)])
    action = np.full((3, 3), 0.3)
    masked, full = cores
    frozen = {k: getattr(masked, k)[1].copy() for k in ("phys", "ctrl", "istate", "obs", "out")}
    for _ in range(3):
        masked.step(action, active=np.array([True, False, True]))
        full.step(action)
    for key, row in frozen.items():
        np.testing.assert_array_equal(getattr(masked, key)[1], row)
    for key in ("phys", "ctrl", "istate", "obs", "out"):
        np.testing.assert_array_equal(getattr(masked, key)[[0, 2]], getattr(full, key)[[0, 2]])
    assert masked.istate[0, 1] == 30 and masked.istate[1, 1] == 0  # physics steps done
    with pytest.raises(InvalidInputError, match="active must be None or a bool array"):
        masked.step(action, active=np.array([1, 0, 1]))
