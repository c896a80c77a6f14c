"""Parity of the JAX env with the numba env: from the same start under the
same actions, a 500-step episode's states, observations and rewards agree to 1e-9 relative
on every registered ideal id (:data:`rrr3_gym.TASKS`: the torque action and one id per base
law, so every law with a JAX port: PID, AFC, AFCAIL, CTC, ADRC).

The actions are fixed-seed uniform draws in the action space Box(-1, 1, (3,)). The numba
side is ``gym.make(id)`` stepped one action at a time (its state read from the core's
``phys`` and law rows); the JAX side is one ``jit`` of a ``lax.scan`` over the same actions,
compiled once per id. One id runs in the plain ``jax`` tier, the others are also ``slow``
(each compile is 20-60 s on a loaded 2-core machine).

Relative error: each entry's difference over the larger of its numba value and that
quantity's largest magnitude over the episode (an observation entry that crosses zero, or
is a small difference of large terms, is measured against its own scale, not against
round-off near zero).

A robot driven by random torques alone (``RRR3Track-v0``, no base law) reaches a singular
pose within the episode: the numba env terminates there, and the JAX env must mark ``done``
at the same step. In the steps where the robot is within :data:`NEAR_SINGULAR` of a
singularity (either measure of :func:`rrr3_gym.kinematics.singularity_measures`, computed
from the numba state) the mass matrix and the platform Jacobian are ill-conditioned and
amplify round-off by their condition number, so those steps are held to
:data:`RTOL_NEAR_SINGULAR`; every other step to :data:`RTOL`.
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

import rrr3_gym  # noqa: E402
import rrr3_gym.jax as rj  # noqa: E402
from rrr3_gym.envs import _frame_layout as FL  # noqa: E402
from rrr3_gym.kinematics import singularity_measures  # noqa: E402

pytestmark = pytest.mark.jax

RTOL = 1e-9
RTOL_NEAR_SINGULAR = 1e-6
NEAR_SINGULAR = 0.01  # singularity measure (sigma_min / sigma_max of A, or the elbow's |sin|)
STEPS = 500
FAST_ID = rrr3_gym.TASKS["pid"]
IDEAL_IDS = tuple(rrr3_gym.TASKS.values())


def _state_row(phys, law_row):
    return np.concatenate(
        [phys[o : o + 3] for o in (FL.P_TH, FL.P_THD, FL.P_POSE, FL.P_TAU)] + [law_row]
    )


def _numba_episode(env_id, actions):
    """(obs0, obs (T, n), rewards (T,), states (T, m), terminated at the last step, the
    env's RRR3Params); a state row: theta, theta_dot, pose, tau, the law's row."""
    env = gym.make(env_id)
    obs0, _ = env.reset(seed=0)
    core = env.unwrapped.core
    obs, rew, states, terminated = [], [], [], False
    for a in actions:
        o, r, terminated, truncated, _ = env.step(a)
        obs.append(o)
        rew.append(r)
        states.append(_state_row(core.phys[0], core.ctrl[0]))
        if terminated or truncated:
            break
    return obs0, np.array(obs), np.array(rew), np.array(states), terminated, env.unwrapped.params


def _jax_episode(env_id, actions):
    env = rj.make(env_id)

    def rollout(key, actions):
        s0 = env.reset(key)

        def one(s, a):
            s = env.step(s, a)
            p = s.pipeline_state
            row = jnp.concatenate([p.theta, p.theta_dot, p.pose, p.tau, p.law])
            return s, (s.obs, s.reward, s.done, row)

        _, ys = jax.lax.scan(one, s0, actions)
        return s0.obs, ys

    out = jax.jit(rollout)(jax.random.PRNGKey(0), jnp.asarray(actions, dtype=jnp.float64))
    return jax.tree.map(np.asarray, out)


def _rel(a, b):
    """Per-step relative error (module docstring), (T,)."""
    scale = np.maximum(np.abs(b), np.max(np.abs(b), axis=0))
    err = np.abs(a - b) / np.where(scale > 0.0, scale, 1.0)
    return err.reshape(len(b), -1).max(axis=1)


@pytest.mark.parametrize(
    "env_id",
    [pytest.param(i, marks=() if i == FAST_ID else pytest.mark.slow) for i in IDEAL_IDS],
)
def test_episode_equals_the_numba_env(env_id):
    actions = np.random.default_rng(2026).uniform(-1.0, 1.0, (STEPS, 3)).astype(np.float32)
    obs0, obs, rew, states, terminated, params = _numba_episode(env_id, actions)
    j_obs0, (j_obs, j_rew, j_done, j_states) = _jax_episode(env_id, actions)
    m = len(rew)
    np.testing.assert_allclose(j_obs0, obs0, rtol=RTOL, atol=1e-15)
    # the episode ends where the numba env's does, and not before
    np.testing.assert_array_equal(j_done[: m - 1], 0.0)
    assert j_done[m - 1] == (1.0 if terminated else 0.0)
    par, ser = singularity_measures(params, states[:, 0:3], states[:, 6:9])
    near = np.minimum(par, ser) < NEAR_SINGULAR
    tol = np.where(near, RTOL_NEAR_SINGULAR, RTOL)
    errors = {
        "obs": _rel(j_obs[:m], obs),
        "reward": _rel(j_rew[:m], rew),
        "state": _rel(j_states[:m], states),
    }
    print(f"{env_id}: {m} steps{' (failed)' if terminated else ''}, {near.sum()} near-singular; "
          + ", ".join(f"{k} {np.max(np.where(near, 0.0, e)):.2e}" for k, e in errors.items()))  # fmt: skip
    for name, err in errors.items():
        bad = np.flatnonzero(err > tol)
        assert bad.size == 0, f"{name}: steps {bad[:5]} relative error {err[bad[:5]]}"
    if not terminated:  # a law keeps the robot well away from its singularities
        assert not near.any()
