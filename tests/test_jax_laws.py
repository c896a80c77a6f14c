"""The JAX control laws (rrr3_gym.jax.laws) against the numba laws they port.

Parity: both laws get the same input sequence and must agree at every step, torques and
state rows, to 1e-9 relative (:data:`RTOL`). Two kinds of sequence:

- synthetic (fast): 2500 steps at 1 ms of a platform path near the paper's start with a
  tracking error whose size switches across the 1 mm goal, so AFCAIL learns, stops,
  restarts and stops again in every mode; the numba law runs through
  ``controllers._dispatch.update_batch`` (its compiled per-robot update);
- recorded (slow): one 5 s env episode (5000 physics steps) of the numba law's batched
  object, wrapped in a Python recorder so that the env calls it with exactly the inputs of
  its compiled path (measured signals, the reference table's row, the position error) and
  keeps every input, torque and state row.
"""

import functools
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
from controllers import adrc, afc, afcail, ctc, pid  # noqa: E402
from controllers._dispatch import kernel_law, update_batch  # noqa: E402
from rrr3_gym import RRR3Params  # noqa: E402
from rrr3_gym.disturbances import Harmonic, Step  # noqa: E402
from rrr3_gym.errors import InvalidInputError  # noqa: E402
from rrr3_gym.jax import laws  # noqa: E402
from rrr3_gym.kinematics import inverse_kinematics, leg_points, singularity_measures  # noqa: E402

pytestmark = pytest.mark.jax

RTOL = 1e-9
"""Parity bound: |jax - numba| <= RTOL max(|numba|, 1) for every torque and state entry."""
DT = 1e-3
MODULES = {"pid": pid, "afc": afc, "afcail": afcail, "ctc": ctc, "adrc": adrc}


# --- running both laws on one input sequence ------------------------------------------------
# inputs: dict of t (T,) [s], signals (T, 7, 3) in the call's order (theta, theta_dot,
# theta_ddot, tau_prev, theta_d, theta_dot_d, theta_ddot_d), pose (T, 3), pe (T,) [m]


def numba_run(module, cfg, start_row, inputs):
    """The numba law (its compiled update, one robot) over ``inputs`` from ``start_row``:
    (torques (T, 3), rows (T, S), status (T,))."""
    token, st = kernel_law(module), np.array(start_row, dtype=np.float64)[None].copy()
    out, code = np.zeros((1, 3)), np.zeros(1, dtype=np.int64)
    sig, pose = inputs["signals"], inputs["pose"]
    torques, rows, status = [], [], []
    for k in range(len(inputs["t"])):
        measured = tuple(np.ascontiguousarray(sig[k, q][None]) for q in range(4))
        reference = tuple(np.ascontiguousarray(sig[k, q][None]) for q in range(4, 7))
        update_batch(token, cfg, st, inputs["t"][k : k + 1], (*measured, pose[k][None]),
                     reference, inputs["pe"][k : k + 1], out, code)  # fmt: skip
        torques.append(out[0].copy())
        rows.append(st[0].copy())
        status.append(int(code[0]))
    return np.array(torques), np.array(rows), np.array(status)


@functools.cache
def _scan(law: laws.JaxLaw):
    """The jitted scan of ``law.update`` over an input sequence (compiled once per law)."""

    def step(ccfg, state, xs):
        t, s, pose, pe = xs
        tau, state, status = law.update(
            ccfg, state, t, (s[0], s[1], s[2], s[3], pose), (s[4], s[5], s[6]), pe
        )
        return state, (tau, state, status)

    return jax.jit(lambda ccfg, s0, xs: jax.lax.scan(functools.partial(step, ccfg), s0, xs)[1])


def jax_run(name, cfg, start_row, inputs):
    """The JAX law over ``inputs``: (torques (T, 3), rows (T, S), status (T,))."""
    xs = tuple(jnp.asarray(inputs[k]) for k in ("t", "signals", "pose", "pe"))
    out = _scan(laws.get(name))(jnp.asarray(cfg), jnp.asarray(start_row), xs)
    return tuple(np.asarray(a) for a in out)


def relative_error(got, want) -> float:
    return float(np.max(np.abs(got - want) / np.maximum(np.abs(want), 1.0)))


def assert_parity(name, cfg, start_row, inputs, want):
    """The JAX law against the numba results ``want`` (torques, rows, status); returns the
    max relative error (torques and rows)."""
    tau, rows, status = jax_run(name, cfg, start_row, inputs)
    err = max(relative_error(tau, want[0]), relative_error(rows, want[1]))
    print(f"{name}: max relative error {err:.3g} over {len(tau)} steps")
    assert err <= RTOL, f"{name}: max relative error {err:.3g} > {RTOL}"
    np.testing.assert_array_equal(status, want[2])
    return err


# --- synthetic inputs -----------------------------------------------------------------------

SYNTHETIC_STEPS = 2500
# tracking error amplitude [m] over time: large, within the 1 mm goal, large, within
ERROR_SCHEDULE = ((0.45, 0.003), (1.45, 0.0003), (1.95, 0.003), (np.inf, 0.0003))


def synthetic_inputs(steps: int = SYNTHETIC_STEPS) -> dict:
    """A platform path near the paper's start pose, its joint angles by inverse kinematics
    (so the measured pose and joints are consistent, as CTC's model needs), a measured pose
    off the reference by the error of :data:`ERROR_SCHEDULE`, rates and accelerations by
    finite differences, a smooth applied torque."""
    p = RRR3Params()
    t = np.arange(steps) * DT
    w = 2 * np.pi * 0.4
    pose_d = np.column_stack([0.5 + 0.04 * np.sin(w * t), 0.3 + 0.04 * (1 - np.cos(w * t)),
                              -np.pi / 2 + 0.1 * np.sin(0.5 * w * t)])  # fmt: skip
    amp = np.select([t < edge for edge, _ in ERROR_SCHEDULE], [a for _, a in ERROR_SCHEDULE])
    err = amp[:, None] * np.column_stack(
        [np.cos(2 * np.pi * 3 * t), np.sin(2 * np.pi * 3 * t), 2.0 * np.sin(2 * np.pi * 2 * t)]
    )
    pose = pose_d + err
    theta_d, theta = inverse_kinematics(p, pose_d), inverse_kinematics(p, pose)
    rate_d, rate = np.gradient(theta_d, DT, axis=0), np.gradient(theta, DT, axis=0)
    accel_d, accel = np.gradient(rate_d, DT, axis=0), np.gradient(rate, DT, axis=0)
    tau = 20.0 * np.sin(2 * np.pi * 0.5 * t[:, None] + np.arange(3))
    signals = np.stack([theta, rate, accel, tau, theta_d, rate_d, accel_d], axis=1)
    return {"t": t, "signals": signals, "pose": pose, "pe": np.hypot(err[:, 0], err[:, 1])}


AIL = controllers.AFCAILConfig
SYNTHETIC_CASES = {
    "pid": ("pid", lambda: controllers.PID()),
    "afc": ("afc", lambda: controllers.AFC()),
    "afc_filtered": ("afc", lambda: controllers.AFC(config=controllers.AFCConfig(accel_cutoff=50.0))),
    "afcail": ("afcail", lambda: controllers.AFCAIL()),
    "afcail_rms_joint_ascent_filtered": ("afcail", lambda: controllers.AFCAIL(
        config=AIL(goal_statistic="rms", goal_measure="joint", descent=False, accel_cutoff=80.0))),
    "afcail_unbounded_interval": ("afcail", lambda: controllers.AFCAIL(
        config=AIL(inertia_bounds=None, interval=0.05))),
    "afcail_literal": ("afcail", lambda: controllers.AFCAIL(config=AIL.literal())),
    "afcail_continuous": ("afcail", lambda: controllers.AFCAIL(config=AIL(mode="continuous"))),
    "ctc": ("ctc", lambda: controllers.CTC()),
    "adrc": ("adrc", lambda: controllers.ADRC()),
}  # fmt: skip
"""case -> (law, the numba law's batched object: its packed config and reset row)."""


@pytest.fixture(scope="module")
def synthetic():
    return synthetic_inputs()


@pytest.mark.parametrize("case", list(SYNTHETIC_CASES))
def test_parity_on_synthetic_inputs(case, synthetic):
    name, make = SYNTHETIC_CASES[case]
    obj = make()
    obj.reset()
    row = obj._state[0].copy()
    want = numba_run(MODULES[name], obj._cfg, row, synthetic)
    assert np.all(np.isfinite(want[0]))
    if name == "afcail":  # the run covers learning, a stop, a restart and a second stop
        learning = want[1][:, afcail.S_LEARNING]
        changes = learning[np.flatnonzero(np.diff(learning)) + 1]
        assert list(changes[:3]) == [0.0, 1.0, 0.0], changes
        assert want[1][-1, afcail.S_UPDATES] >= 3
        assert np.ptp(want[1][:, afcail.S_IN : afcail.S_IN + 3]) > 0.01  # IN moved
    assert_parity(name, obj._cfg, row, synthetic, want)


def test_ctc_singular_model_gives_zero_torque_and_the_status():
    """A configuration the model finds singular: from step 20 on, arm 0's proximal link
    points straight at its platform joint (elbow angle 0: a serial singularity, the
    health check's measure 0). The numba law returns zero torque, STATUS_SINGULAR and
    leaves the row; so must JAX."""
    inputs = synthetic_inputs(40)
    p = RRR3Params()
    _, joint = leg_points(p, inputs["signals"][20:, 0], inputs["pose"][20:])
    d = joint[:, 0] - p.base[0]
    inputs["signals"][20:, 0, 0] = np.arctan2(d[:, 1], d[:, 0])
    _, serial = singularity_measures(p, inputs["signals"][:, 0], inputs["pose"])
    assert np.all(serial[20:] < 1e-12) and np.all(serial[:20] > 1e-2)
    obj = controllers.CTC()
    want = numba_run(ctc, obj._cfg, obj._state[0], inputs)
    assert set(want[2][20:]) == {2} and np.all(want[0][20:] == 0.0)
    assert_parity("ctc", obj._cfg, obj._state[0], inputs, want)


# --- recorded env episodes ------------------------------------------------------------------

EPISODE_STEPS = 500
"""Agent steps of a recorded episode (x frame_skip 10 = 5000 physics steps at 1 ms)."""
# the paper's disturbance plus a step at 3 s: AFCAIL learns, stops at 2.2 s, restarts at
# 3.1 s on the step's transient and stops again (asserted below)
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

    def sequence(self) -> dict:
        return {
            "t": np.array([x[0] for x in self.inputs]),
            "signals": np.stack([x[1] for x in self.inputs]),
            "pose": np.stack([x[2] for x in self.inputs]),
            "pe": np.array([x[3] for x in self.inputs]),
        }


RECORDED_CASES = {
    "pid": ("pid", lambda: controllers.PID(), "paper"),
    "afc": ("afc", lambda: controllers.AFC(), "paper"),
    "afc_filtered": ("afc", lambda: controllers.AFC(config=controllers.AFCConfig(accel_cutoff=50.0)), "paper"),
    "afcail": ("afcail", lambda: controllers.AFCAIL(), RETRIGGER),
    "ctc": ("ctc", lambda: controllers.CTC(), "paper"),
    "adrc": ("adrc", lambda: controllers.ADRC(), "paper"),
}  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("case", list(RECORDED_CASES))
def test_parity_over_a_recorded_env_episode(case):
    name, make, disturbance = RECORDED_CASES[case]
    rec = Recorder(make())
    env = gym.make("RRR3Track-v0", controller=rec, disturbance=disturbance)
    env.reset(seed=0)
    for _ in range(EPISODE_STEPS):
        env.step(np.zeros(3))
    env.close()
    assert len(rec.inputs) == EPISODE_STEPS * 10
    inputs, cfg = rec.sequence(), rec.inner._cfg
    want = (np.stack(rec.torques), np.stack(rec.rows), np.zeros(len(rec.inputs), dtype=int))
    # the replay harness: the numba kernel on the recorded inputs is the episode, bitwise
    replayed = numba_run(MODULES[name], cfg, rec.start_row, inputs)
    np.testing.assert_array_equal(replayed[0], want[0])
    np.testing.assert_array_equal(replayed[1], want[1])
    if name == "afcail":  # learning, its stop, a restart and a second stop
        learning = want[1][:, afcail.S_LEARNING]
        changes = learning[np.flatnonzero(np.diff(learning)) + 1]
        assert list(changes[:3]) == [0.0, 1.0, 0.0], changes
    assert_parity(name, cfg, rec.start_row, inputs, want)


# --- reset rows, the table, jit, vmap and grad ----------------------------------------------


def env_reset_row(env_id: str, **kwargs):
    """(ccfg, the law's state row after the env's reset) of ``env_id``."""
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    binding = env.unwrapped.core.law_binding
    return binding.ccfg.copy(), binding.ctrl[0].copy()


@pytest.mark.parametrize(
    "name, env_kwargs, init_kwargs",
    [
        ("pid", {}, {}),
        ("afc", {}, {}),
        ("afc", {"initial_inertia": (0.1, 0.2, 0.3)}, {"initial_inertia": (0.1, 0.2, 0.3)}),
        ("afcail", {}, {}),
        ("afcail", {"initial_inertia": (0.4, 0.5, 0.6)}, {"initial_inertia": (0.4, 0.5, 0.6)}),
        ("ctc", {}, {}),
        ("adrc", {}, {}),
    ],
)
def test_init_is_the_env_reset_row(name, env_kwargs, init_kwargs):
    ccfg, row = env_reset_row(f"RRR3Track{name.upper()}-v0", **env_kwargs)
    law = laws.get(name)
    got = law.init(jnp.asarray(ccfg), **init_kwargs)
    assert got.shape == (law.state_size,) and got.dtype == jnp.float64
    np.testing.assert_array_equal(np.asarray(got), row)
    assert law.state_size == MODULES[name].STATE_SIZE


def test_afcail_init_keeps_a_learned_inertia_as_the_env_does():
    """keep_learned_inertia: the env's second reset keeps the learned IN (and the update
    counter); ``init(inertia=..., updates=...)`` gives that row."""
    env = gym.make("RRR3TrackAFCAIL-v0", keep_learned_inertia=True)
    env.reset(seed=0)
    for _ in range(30):
        env.step(np.zeros(3))
    env.reset(seed=1)
    binding = env.unwrapped.core.law_binding
    row = binding.ctrl[0]
    assert row[afcail.S_UPDATES] > 0 and np.any(
        row[afcail.S_IN : afcail.S_IN + 3] != (1.0, 0.2, 0.3)
    )
    got = laws.get("afcail").init(
        jnp.asarray(binding.ccfg), inertia=row[afcail.S_IN : afcail.S_IN + 3],
        updates=row[afcail.S_UPDATES],
    )  # fmt: skip
    np.testing.assert_array_equal(np.asarray(got), row)


def test_unknown_law_is_a_named_error():
    with pytest.raises(InvalidInputError, match=r"name must be one of \['pid', .*got 'pd'"):
        laws.get("pd")
    assert laws.LAWS == ("pid", "afc", "afcail", "ctc", "adrc")


@pytest.mark.parametrize("name", laws.LAWS)
def test_vmap_over_four_robots_equals_four_calls(name, synthetic):
    """Four robots at different points of the synthetic run, three calls each (the clock,
    integrals and observers advance): the vmapped update equals four single calls."""
    law = laws.get(name)
    obj = SYNTHETIC_CASES[name][1]()
    obj.reset()
    ccfg = jnp.asarray(obj._cfg)
    step = jax.jit(jax.vmap(law.update, in_axes=(None, 0, 0, 0, 0, 0)))
    one = jax.jit(law.update)
    state = jnp.stack([jnp.asarray(obj._state[0])] * 4)
    singles = list(state)
    for k in range(3):
        idx = np.array([10, 600, 1500, 2200]) + k
        sig = jnp.asarray(synthetic["signals"][idx])
        t, pe, pose = (jnp.asarray(synthetic[key][idx]) for key in ("t", "pe", "pose"))
        measured = (sig[:, 0], sig[:, 1], sig[:, 2], sig[:, 3], pose)
        reference = (sig[:, 4], sig[:, 5], sig[:, 6])
        tau, state, status = step(ccfg, state, t, measured, reference, pe)
        for i in range(4):
            tau_i, singles[i], status_i = one(
                ccfg, singles[i], t[i], tuple(m[i] for m in measured),
                tuple(r[i] for r in reference), pe[i],
            )  # fmt: skip
            # to round-off of each vector's scale: XLA may fuse (and so round) a batched
            # computation differently from a single one; a lane mixed up is far off
            for batched, single in ((tau[i], tau_i), (state[i], singles[i])):
                single = np.asarray(single)
                np.testing.assert_allclose(np.asarray(batched), single, rtol=1e-14,
                                           atol=1e-14 * np.abs(single).max())  # fmt: skip
            assert int(status[i]) == int(status_i)


@pytest.mark.parametrize("name", laws.LAWS)
def test_gradient_through_a_rollout_matches_finite_differences(name, synthetic):
    """d/ds of the summed torque of a 300-step replay whose tracking error is scaled by s:
    jax.grad (through every update, AFCAIL's learning and its decisions included) against
    a central difference (no discrete decision flips within +-1e-6)."""
    law = laws.get(name)
    obj = SYNTHETIC_CASES[name][1]()
    obj.reset()
    ccfg, row = jnp.asarray(obj._cfg), jnp.asarray(obj._state[0])
    sl = slice(300, 600)  # includes AFCAIL's restart at 0.45 s and three interval ends
    sig = jnp.asarray(synthetic["signals"][sl])
    t, pe, pose = (jnp.asarray(synthetic[k][sl]) for k in ("t", "pe", "pose"))

    def total(s):
        # measured = reference + s (measured - reference): s scales every tracking error
        scaled = sig.at[:, :2].set(sig[:, 4:6] + s * (sig[:, :2] - sig[:, 4:6]))
        xs = (t, scaled, pose, s * pe)
        return jnp.sum(_scan(law)(ccfg, row, xs)[0])

    grad = jax.grad(total)(1.0)
    h = 1e-6
    fd = (total(1.0 + h) - total(1.0 - h)) / (2 * h)
    assert np.isfinite(grad) and abs(grad) > 0
    np.testing.assert_allclose(grad, fd, rtol=1e-5)
