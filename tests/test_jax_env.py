"""The JAX env (``rrr3_gym.jax.make``): brax's ``Env`` contract, the observation layout of the
numba env, ``jit`` and ``vmap`` over robots, ``jax.random`` keys, and the named errors.

One compiled batched step (``jit(vmap(env.step))`` of ``RRR3TrackPID-v0``) serves the step
tests; each lane is checked against the numba env (``gym.make``) stepped with that lane's
action, so a vmap that mixed lanes, or a step that ignored its action, fails. The full
500-step parity per law and id is ``tests/test_jax_parity.py``.
"""

from __future__ import annotations

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

jax = pytest.importorskip("jax")
pytest.importorskip("brax")
import jax.numpy as jnp  # noqa: E402
from brax.envs.base import Env, State  # noqa: E402

import rrr3_gym  # noqa: E402
import rrr3_gym.jax as rj  # noqa: E402
from rrr3_gym.disturbances import OneOf  # noqa: E402
from rrr3_gym.errors import InvalidInputError  # noqa: E402

pytestmark = pytest.mark.jax

ENV_ID = rrr3_gym.TASKS["pid"]
RTOL = 1e-9  # the parity target (relative) of the JAX backend


@pytest.fixture(scope="module")
def env():
    return rj.make(ENV_ID)


@pytest.fixture(scope="module")
def batched(env):
    """(reset, step) of N robots: ``jit(vmap(...))``, compiled once for the module."""
    return jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))


def _numba_steps(env_id, actions, **kwargs):
    """The numba env's (obs after reset, [(obs, reward)] per action) from seed 0."""
    genv = gym.make(env_id, **kwargs)
    obs0, _ = genv.reset(seed=0)
    rows = []
    for a in actions:
        obs, reward, *_ = genv.step(np.asarray(a, dtype=np.float32))
        rows.append((obs, reward))
    return obs0, rows


def test_is_a_brax_env_with_the_numba_layout(env):
    genv = gym.make(ENV_ID)
    assert isinstance(env, Env)
    assert env.observation_names == genv.unwrapped.observation_names
    assert env.observation_size == genv.observation_space.shape[0] == len(env.observation_names)
    assert env.action_size == genv.action_space.shape[0] == 3
    assert env.episode_length == genv.spec.max_episode_steps
    assert env.dt == pytest.approx(genv.unwrapped.dt)


def test_reset_is_the_numba_start(env, batched):
    reset, _ = batched
    keys = jax.random.split(jax.random.PRNGKey(3), 2)
    s = reset(keys)
    assert isinstance(s, State)
    assert s.obs.shape == (2, env.observation_size) and s.obs.dtype == jnp.float64
    assert s.reward.shape == (2,) and s.done.shape == (2,)
    obs0, _ = _numba_steps(ENV_ID, [])
    # the ideal start does not depend on the key: both lanes are the numba start
    np.testing.assert_allclose(np.asarray(s.obs), np.stack([obs0, obs0]), rtol=RTOL, atol=1e-15)
    assert np.all(np.asarray(s.done) == 0.0) and np.all(np.asarray(s.reward) == 0.0)


def test_vmapped_steps_equal_the_numba_env_lane_by_lane(env, batched):
    reset, step = batched
    rng = np.random.default_rng(7)
    actions = rng.uniform(-1.0, 1.0, (3, 2, 3)).astype(np.float32)  # (steps, lanes, 3)
    s = reset(jax.random.split(jax.random.PRNGKey(0), 2))
    got_obs, got_rew = [], []
    for a in actions:
        s = step(s, jnp.asarray(a, dtype=jnp.float64))
        got_obs.append(np.asarray(s.obs))
        got_rew.append(np.asarray(s.reward))
        assert set(s.metrics) == set(rj.env.METRICS)
    assert s.obs.shape == (2, env.observation_size)
    assert np.all(np.asarray(s.done) == 0.0)
    for lane in range(2):
        _, rows = _numba_steps(ENV_ID, actions[:, lane])
        for k, (obs, reward) in enumerate(rows):
            np.testing.assert_allclose(got_obs[k][lane], obs, rtol=RTOL, atol=1e-12)
            np.testing.assert_allclose(got_rew[k][lane], reward, rtol=RTOL, atol=1e-12)
    # the two lanes had different actions: their observations differ
    assert not np.allclose(got_obs[-1][0], got_obs[-1][1])
    # the reward is the sum of its terms
    terms = sum(np.asarray(s.metrics[k]) for k in rj.env.METRICS[:3])
    np.testing.assert_allclose(terms, got_rew[-1], rtol=1e-12)


def test_a_key_fixes_a_random_episode():
    env = rj.make(ENV_ID, disturbance="random")
    reset = jax.jit(env.reset)
    a = reset(jax.random.PRNGKey(11))
    b = reset(jax.random.PRNGKey(11))
    c = reset(jax.random.PRNGKey(12))
    da, db, dc = (np.asarray(s.pipeline_state.disturbance) for s in (a, b, c))
    np.testing.assert_array_equal(da, db)
    np.testing.assert_array_equal(np.asarray(a.obs), np.asarray(b.obs))
    assert not np.allclose(da, dc)
    # the disturbance enters the measured acceleration at t = 0: the observation differs
    assert not np.allclose(np.asarray(a.obs), np.asarray(c.obs))
    # draws lie in the task's ranges (rrr3_gym.disturbances.HarmonicRange)
    spec = env.core.task.disturbance_spec
    for row, name in zip(dc, ("amplitude", "frequency", "phase", "offset")):
        lo, hi = getattr(spec, name)
        assert np.all((row >= lo) & (row <= hi)), name


def test_bad_actions_are_named_errors(env):
    s = jax.jit(env.reset)(jax.random.PRNGKey(0))
    with pytest.raises(InvalidInputError, match=r"action must have shape \(3,\)"):
        env.step(s, jnp.zeros(4))
    with pytest.raises(InvalidInputError, match="action must be finite"):
        env.step(s, jnp.array([0.0, jnp.nan, 0.0]))
    with pytest.raises(InvalidInputError, match="action must be a float array"):
        env.step(s, "left")


@pytest.mark.parametrize(
    ("env_id", "kwargs", "error", "match"),
    [
        ("CartPole-v1", {}, InvalidInputError, "rrr3_gym task"),
        ("NoSuchEnv-v0", {}, InvalidInputError, "env_id must be a registered task id"),
        (ENV_ID, {"render_mode": "rgb_array"}, InvalidInputError, "render_mode"),
        (ENV_ID, {"frame_skip": 0}, InvalidInputError, "frame_skip"),
        (
            rrr3_gym.TASKS["afcail"],
            {"keep_learned_inertia": True},
            rj.NotSupportedError,
            "keep_learned_inertia",
        ),  # fmt: skip
        (
            ENV_ID,
            {"disturbance": OneOf("paper", "none")},
            rj.NotSupportedError,
            "HarmonicRange",
        ),  # fmt: skip
        (rrr3_gym.REALISTIC_TASKS["pid"], {}, None, None),  # rrr3_gym.jax.realism_frame
        (ENV_ID, {"disturbance": lambda t: [0.0, 0.0, np.sin(t)]}, None, None),  # a pure d(t)
    ],
)
def test_make_validates(env_id, kwargs, error, match):
    if error is None:
        assert isinstance(rj.make(env_id, **kwargs), Env)
        return
    with pytest.raises(error, match=match):
        rj.make(env_id, **kwargs)


def test_make_refuses_without_x64():
    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.raises(rj.X64DisabledError, match="jax_enable_x64"):
            rj.make(ENV_ID)
    finally:
        jax.config.update("jax_enable_x64", True)


def _finite_metrics(metrics):
    values = {k: float(np.asarray(v)) for k, v in metrics.items() if np.ndim(v) == 0}
    assert values, metrics
    bad = {k: v for k, v in values.items() if not np.isfinite(v)}
    assert not bad, bad
    return values


@pytest.mark.slow
def test_brax_ppo_and_apg_train_the_env_unchanged(env):
    """brax.training's PPO and APG take the env as it is (their own wrappers add the vmap,
    the episode limit and the automatic reset), with tiny budgets: the training runs, its
    metrics are finite, and the returned policy maps an observation to a (3,) action."""
    from brax.training.agents.apg import train as apg
    from brax.training.agents.ppo import train as ppo

    # no step of ours before brax: importing rrr3_gym.jax gave JAX device_put_replicated back
    obs = jax.jit(env.reset)(jax.random.PRNGKey(0)).obs
    make_policy, params, metrics = ppo.train(
        env, num_timesteps=64, episode_length=8, num_envs=4, unroll_length=4, batch_size=4,
        num_minibatches=2, num_updates_per_batch=1, num_evals=2, num_eval_envs=2, seed=0,
    )  # fmt: skip
    values = _finite_metrics(metrics)
    # the evaluation ran whole 8-step episodes of the env (its reward: > 0 per step here)
    assert values["eval/avg_episode_length"] == 8.0
    assert values["eval/episode_reward"] > 0.0
    action, _ = make_policy(params, deterministic=True)(obs, jax.random.PRNGKey(1))
    assert action.shape == (3,) and bool(jnp.all(jnp.abs(action) <= 1.0))

    make_policy, params, metrics = apg.train(
        env, episode_length=8, policy_updates=2, horizon_length=4, num_envs=2, num_evals=2,
        num_eval_envs=2, seed=0,
    )  # fmt: skip
    values = _finite_metrics(metrics)
    assert values["eval/episode_reward"] > 0.0
    action, _ = make_policy(params, deterministic=True)(obs, jax.random.PRNGKey(1))
    assert action.shape == (3,)


def test_restored_device_put_replicated_stacks_one_copy_per_device():
    from rrr3_gym.jax._compat import restore_device_put_replicated

    restore_device_put_replicated()
    devices = jax.local_devices()
    tree = {"a": jnp.arange(3.0), "b": jnp.float64(2.0)}
    out = jax.device_put_replicated(tree, devices)
    assert out["a"].shape == (len(devices), 3) and out["b"].shape == (len(devices),)
    np.testing.assert_array_equal(np.asarray(out["a"])[0], [0.0, 1.0, 2.0])
    # what brax does with it: a pmap over the leading axis
    np.testing.assert_array_equal(np.asarray(jax.pmap(lambda t: t["a"] * 2)(out))[0], [0, 2, 4])
    assert restore_device_put_replicated() is False  # present now: kept


def test_a_jitted_step_compiles_once(env):
    """The state step returns has reset's types (no weakly typed leaf): a training loop's
    ``jit(step)`` compiles at its first call only, not again at its second."""
    step = jax.jit(env.step)
    state = step(jax.jit(env.reset)(jax.random.PRNGKey(0)), jnp.zeros(3))
    step(state, jnp.zeros(3))
    assert step._cache_size() == 1


def _xla_flags_after_import(code: str, xla_flags: str | None) -> tuple[str, str]:
    """(XLA_FLAGS, stderr) of a fresh interpreter that runs ``code`` (which imports
    rrr3_gym.jax) with ``XLA_FLAGS`` set to ``xla_flags`` (None: unset)."""
    import subprocess
    import sys

    environ = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    environ["JAX_PLATFORMS"] = "cpu"
    if xla_flags is not None:
        environ["XLA_FLAGS"] = xla_flags
    done = subprocess.run(
        [sys.executable, "-c", code + "\nimport os; print(repr(os.environ.get('XLA_FLAGS')))"],
        env=environ, capture_output=True, text=True, timeout=120, check=True,
    )  # fmt: skip
    return done.stdout.strip().splitlines()[-1], done.stderr


@pytest.mark.parametrize(
    ("code", "xla_flags", "expected", "warned"),
    [
        # the package adds the flag before JAX starts a backend, after the user's flags
        ("import rrr3_gym.jax", None, "'--xla_cpu_use_fusion_emitters=false'", False),
        ("import jax\nimport rrr3_gym.jax", "--xla_dump_to=/tmp/none",
         "'--xla_dump_to=/tmp/none --xla_cpu_use_fusion_emitters=false'", False),
        # the user's own choice of the flag stands
        ("import rrr3_gym.jax", "--xla_cpu_use_fusion_emitters=true",
         "'--xla_cpu_use_fusion_emitters=true'", False),
        # too late once a backend runs: unchanged, and a warning says what to do
        ("import jax.numpy as jnp\njnp.zeros(1).block_until_ready()\nimport rrr3_gym.jax",
         None, "None", True),
    ],
)  # fmt: skip
def test_the_cpu_fusion_flag_is_set_before_the_backend_starts(code, xla_flags, expected, warned):
    flags, stderr = _xla_flags_after_import(code, xla_flags)
    assert flags == expected
    assert ("imported after JAX started its backends" in stderr) is warned, stderr
