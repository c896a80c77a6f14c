"""The JAX control laws (rrr3_gym.jax.laws) against the numba laws they port.

Parity: each numba law runs one episode in the env (its batched object wrapped in a
recorder, so the env calls it from Python with exactly the inputs of the compiled path:
measured signals, the reference table's row, the position error), the recorder keeps every
input, torque and state row; the JAX law replays the inputs (``lax.scan`` under ``jit``)
from the same start row and must agree at every step to 1e-9 relative.
"""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

jax = pytest.importorskip("jax")
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402

import controllers  # noqa: E402
import rrr3_gym  # noqa: E402, F401  (registers the env ids)
from rrr3_gym.disturbances import Harmonic, Step  # noqa: E402
from rrr3_gym.errors import InvalidInputError  # noqa: E402
from rrr3_gym.jax import laws  # noqa: E402

pytestmark = pytest.mark.jax

RTOL = 1e-9
"""Parity bound: |jax - numba| <= RTOL max(|numba|, 1) for every torque and state entry."""
EPISODE_STEPS = 500
"""Agent steps of a recorded episode (x frame_skip 10 = 5000 physics steps at 1 ms)."""
# the paper's disturbance plus a step at 3 s: AFCAIL learns, stops at 2.2 s, restarts at
# 3.1 s on the step's transient and stops again (asserted in the AFCAIL test)
RETRIGGER = Harmonic(15.0, 1.0) + Step(3.0, 0.0, [40.0, -40.0, 40.0])


class Recorder:
    """A Python controller object around a numba law's batched object: the env calls it
    (not the compiled path) with the measurement of every physics step; it keeps the
    inputs, the torque and the law's state row after the call."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.num_robots = inner.num_robots
        self.start_row = None
        self.inputs, self.torques, self.rows = [], [], []

    def reset(self, mask=None) -> None:
        self.inner.reset(mask)
        self.start_row = self.inner._state[0].copy()

    def __call__(self, t, *signals, position_error=None, pose=None):
        tau = self.inner(t, *signals, position_error=position_error, pose=pose)
        self.inputs.append(
            (float(t), np.stack([np.array(s, dtype=np.float64) for s in signals]),
             np.array(pose, dtype=np.float64), float(position_error))
        )  # fmt: skip
        self.torques.append(np.array(tau))
        self.rows.append(self.inner._state[0].copy())
        return tau


def record_episode(inner, disturbance="paper") -> Recorder:
    """One episode of ``inner`` (a numba law's batched object) in the env, zero action."""
    rec = Recorder(inner)
    env = gym.make("RRR3Track-v0", controller=rec, disturbance=disturbance)
    env.reset(seed=0)
    for _ in range(EPISODE_STEPS):
        env.step(np.zeros(3))
    env.close()
    return rec


def replay(law: laws.JaxLaw, ccfg, start_row, rec: Recorder):
    """The JAX law on the recorded inputs: (torques (T, 3), rows (T, S), status (T,))."""
    t = jnp.asarray([x[0] for x in rec.inputs])
    sig = jnp.asarray(np.stack([x[1] for x in rec.inputs]))  # (T, 7, 3)
    pose = jnp.asarray(np.stack([x[2] for x in rec.inputs]))
    pe = jnp.asarray([x[3] for x in rec.inputs])

    def step(state, xs):
        tk, s, p, e = xs
        # the call's order: theta, theta_dot, theta_ddot, tau, theta_d, theta_dot_d, theta_ddot_d
        tau, state, status = law.update(
            jnp.asarray(ccfg), state, tk, (s[0], s[1], s[2], s[3], p), (s[4], s[5], s[6]), e
        )
        return state, (tau, state, status)

    _, out = jax.jit(lambda s0: jax.lax.scan(step, s0, (t, sig, pose, pe)))(jnp.asarray(start_row))
    return tuple(np.asarray(a) for a in out)


def relative_error(got, want) -> float:
    return float(np.max(np.abs(got - want) / np.maximum(np.abs(want), 1.0)))


def check_parity(name: str, inner, disturbance="paper"):
    """Record ``inner`` over an episode, replay it in JAX, assert parity; the recorder."""
    rec = record_episode(inner, disturbance)
    assert len(rec.inputs) == EPISODE_STEPS * 10
    tau, rows, status = replay(laws.get(name), inner._cfg, rec.start_row, rec)
    err_tau = relative_error(tau, np.stack(rec.torques))
    err_rows = relative_error(rows, np.stack(rec.rows))
    print(f"{name}: max relative error torque {err_tau:.3g}, state {err_rows:.3g}")
    assert err_tau <= RTOL and err_rows <= RTOL
    assert np.all(status == 0)
    return rec


def env_reset_row(env_id: str, **kwargs):
    """(ccfg, the law's state row after the env's reset) of ``env_id``."""
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    binding = env.unwrapped.core.law_binding
    return binding.ccfg.copy(), binding.ctrl[0].copy()


# --- PID ----------------------------------------------------------------------------------


def test_pid_parity_over_an_episode():
    check_parity("pid", controllers.PID())


def test_pid_init_is_the_env_reset_row():
    ccfg, row = env_reset_row("RRR3TrackPID-v0")
    np.testing.assert_array_equal(np.asarray(laws.get("pid").init(jnp.asarray(ccfg))), row)


# --- the table, jit and vmap --------------------------------------------------------------


def test_unknown_law_is_a_named_error():
    with pytest.raises(InvalidInputError, match="name must be one of .*'pid'.*got 'pd'"):
        laws.get("pd")
    assert "pid" in laws.LAWS


def _inputs(rng, n):
    """Random but plausible inputs for ``n`` robots: measured (5 x (n, 3)), reference
    (3 x (n, 3)), position errors (n,)."""
    theta_d = rng.uniform(-1.0, 1.0, (n, 3))
    measured = (
        theta_d + rng.normal(0, 0.01, (n, 3)), rng.normal(0, 1.0, (n, 3)),
        rng.normal(0, 5.0, (n, 3)), rng.normal(0, 20.0, (n, 3)),
        np.tile([0.5, 0.3, -np.pi / 2], (n, 1)) + rng.normal(0, 0.001, (n, 3)),
    )  # fmt: skip
    reference = (theta_d, rng.normal(0, 1.0, (n, 3)), rng.normal(0, 5.0, (n, 3)))
    return measured, reference, rng.uniform(0.0, 0.003, n)


@pytest.mark.parametrize("name", ["pid"])
def test_vmap_over_four_robots_equals_four_calls(name):
    law = laws.get(name)
    ccfg = jnp.asarray(env_reset_row(f"RRR3Track{name.upper()}-v0")[0])
    rng = np.random.default_rng(3)
    state = jnp.stack([law.init(ccfg)] * 4)
    step = jax.jit(jax.vmap(law.update, in_axes=(None, 0, None, 0, 0, 0)))
    one = jax.jit(law.update)
    singles = [law.init(ccfg) for _ in range(4)]
    for k in range(3):  # three calls: the clock, the integral and the memory advance
        measured, reference, pe = _inputs(rng, 4)
        t = 0.001 * k
        tau, state, status = step(ccfg, state, t, measured, reference, pe)
        for i in range(4):
            tau_i, singles[i], status_i = one(
                ccfg, singles[i], t, tuple(m[i] for m in measured),
                tuple(r[i] for r in reference), pe[i],
            )  # fmt: skip
            np.testing.assert_array_equal(np.asarray(tau[i]), np.asarray(tau_i))
            np.testing.assert_array_equal(np.asarray(state[i]), np.asarray(singles[i]))
            assert int(status[i]) == int(status_i)
