"""Gymnasium's functional JAX interface of the JAX env (``rrr3_gym.jax.functional``):
``FunctionalJaxEnv`` (passes ``check_env``), ``FunctionalJaxVectorEnv`` (robots stepped
together equal the brax env stepped one by one; a finished robot is reset at the next step)
and ``JaxToTorch`` (torch tensors in and out, the same numbers)."""

from __future__ import annotations

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

jax = pytest.importorskip("jax")
pytest.importorskip("brax")
import jax.numpy as jnp  # noqa: E402
from gymnasium.envs.functional_jax_env import FunctionalJaxVectorEnv  # noqa: E402
from gymnasium.experimental.functional import FuncEnv  # noqa: E402

import rrr3_gym  # noqa: E402
from rrr3_gym.errors import InvalidInputError  # noqa: E402
from rrr3_gym.jax import functional as F  # noqa: E402

pytestmark = pytest.mark.jax

ENV_ID = rrr3_gym.TASKS["pid"]


@pytest.fixture(scope="module")
def func():
    return F.make_func_env(ENV_ID)


def test_flat_state_round_trips(func):
    assert isinstance(func, FuncEnv)
    s = func.brax_env.reset(jax.random.PRNGKey(0))
    flat = func.initial(jax.random.PRNGKey(0))
    assert flat.shape == (func.state_size,) and flat.dtype == jnp.float64
    back = func.unravel(flat)
    for a, b in zip(jax.tree.leaves(back), jax.tree.leaves(s)):
        assert a.dtype == b.dtype
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_functional_env_passes_check_env_and_equals_the_brax_env(func):
    pytest.importorskip("array_api_compat")  # Gymnasium's jax wrappers and check_env need it
    from gymnasium.utils.env_checker import check_env

    env = F.make_env(ENV_ID)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    brax_env = env.unwrapped.func_env.brax_env
    s = jax.jit(brax_env.reset)(jax.random.PRNGKey(0))
    np.testing.assert_array_equal(np.asarray(obs), np.asarray(s.obs))
    step = jax.jit(brax_env.step)
    for a in np.random.default_rng(0).uniform(-1, 1, (3, 3)):
        obs, reward, terminated, truncated, info = env.step(jnp.asarray(a))
        s = step(s, jnp.asarray(a))
        np.testing.assert_allclose(np.asarray(obs), np.asarray(s.obs), rtol=1e-12)
        assert reward == pytest.approx(float(s.reward), rel=1e-12)
        assert not terminated and not truncated
        assert set(info) == set(s.metrics)


def test_vector_env_equals_single_robots_and_resets_the_finished():
    n = 3
    venv = F.make_vector_env(ENV_ID, n)
    assert isinstance(venv, FunctionalJaxVectorEnv)
    assert venv.observation_space.shape == (n, venv.single_observation_space.shape[0])
    obs, _ = venv.reset(seed=0)
    start = np.asarray(obs)
    brax_env = venv.func_env.brax_env
    step = jax.jit(brax_env.step)
    singles = [jax.jit(brax_env.reset)(jax.random.PRNGKey(0)) for _ in range(n)]
    actions = np.random.default_rng(1).uniform(-1, 1, (2, n, 3))
    for a in actions:
        obs, reward, terminated, truncated, _ = venv.step(jnp.asarray(a))
        for i in range(n):
            singles[i] = step(singles[i], jnp.asarray(a[i]))
            # vmap lets XLA fuse the arithmetic differently: round-off, not 0
            np.testing.assert_allclose(
                np.asarray(obs[i]), np.asarray(singles[i].obs), rtol=1e-9, atol=1e-12
            )
            assert float(reward[i]) == pytest.approx(float(singles[i].reward), rel=1e-9)
        assert not np.any(np.asarray(terminated)) and not np.any(np.asarray(truncated))
    # truncation at the time limit, then the next step starts the robots again (next-step
    # autoreset: the start's observation, as the ideal start does not depend on the key)
    venv.time_limit = 3
    _, _, _, truncated, _ = venv.step(jnp.zeros((n, 3)))
    assert np.all(np.asarray(truncated))
    obs, *_ = venv.step(jnp.zeros((n, 3)))
    np.testing.assert_allclose(np.asarray(obs), start, rtol=1e-12)


def test_jax_to_torch():
    torch = pytest.importorskip("torch")
    pytest.importorskip("array_api_compat")
    from gymnasium.wrappers import JaxToTorch

    env = JaxToTorch(F.make_env(ENV_ID))
    obs, _ = env.reset(seed=0)
    assert isinstance(obs, torch.Tensor) and obs.dtype == torch.float64
    ref = F.make_env(ENV_ID)
    ref_obs, _ = ref.reset(seed=0)
    np.testing.assert_array_equal(obs.numpy(), np.asarray(ref_obs))
    a = torch.tensor([0.3, -0.2, 0.1], dtype=torch.float64)
    obs, reward, terminated, truncated, _ = env.step(a)
    ref_obs, ref_reward, *_ = ref.step(jnp.asarray(a.numpy()))
    assert isinstance(obs, torch.Tensor)
    np.testing.assert_allclose(obs.numpy(), np.asarray(ref_obs), rtol=1e-12)
    assert float(reward) == pytest.approx(ref_reward, rel=1e-12)


def test_bad_num_envs():
    with pytest.raises(InvalidInputError, match="num_envs must be a positive int"):
        F.make_vector_env(ENV_ID, 0)
    with pytest.raises(InvalidInputError, match="num_envs"):
        F.make_vector_env(ENV_ID, 2.5)


def test_gym_spaces_are_the_numba_envs(func):
    genv = gym.make(ENV_ID)
    assert func.observation_space == genv.observation_space
    assert func.action_space == genv.action_space
