"""The realistic robot's agent step in JAX (rrr3_gym.jax.realism_frame.RealisticFrame)
against the numba env over whole episodes, with the numba env's drawn robot and noise key
INJECTED (reset_with(numba_robot(core))): the same actions give the same states,
observations, rewards, applied torques and law states to <= 1e-9 relative. Then the
key contract of its own draws (reset(key)) and its named errors."""

from __future__ import annotations

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

jax = pytest.importorskip("jax")
import jax.numpy as jnp  # noqa: E402

import rrr3_gym  # noqa: E402
import rrr3_gym.jax  # noqa: E402,F401  (x64 on)
from rrr3_gym import _kernels as K  # noqa: E402
from rrr3_gym import _sensing as S  # noqa: E402
from rrr3_gym.envs import _frame_layout as FL  # noqa: E402
from rrr3_gym.errors import InvalidInputError  # noqa: E402
from rrr3_gym.jax import laws  # noqa: E402
from rrr3_gym.jax._build import _law  # noqa: E402
from rrr3_gym.jax.realism_frame import RealisticFrame, numba_robot  # noqa: E402

pytestmark = pytest.mark.jax

RTOL = 1e-9  # the parity target (relative to each quantity's largest magnitude)
STEPS = 500  # one episode
REALISTIC_IDS = sorted(
    i for i, spec in gym.registry.items()
    if i.startswith("RRR3Track") and spec.kwargs.get("realism") == "realistic"
)  # fmt: skip


def _frame(env_id, **kwargs):
    genv = gym.make(env_id, **kwargs)
    genv.reset(seed=1)
    core = genv.unwrapped.core
    frame = RealisticFrame(core, _law(core), table_steps=(STEPS + 1) * core.frame_skip)
    return genv, core, frame


def _episode(env_id, steps=STEPS, seed=0, **kwargs):
    """The numba env and the injected JAX frame under the same random actions: the max
    relative error of each quantity over the episode, and the numba records."""
    genv, core, frame = _frame(env_id, **kwargs)
    obs0 = genv.unwrapped.core.obs[0].copy()
    ps = frame.reset_with(jax.random.key(0), numba_robot(core))
    obs, _, st, ps = jax.jit(frame.observe)(ps)
    assert float(st) == K.STATUS_OK
    step = jax.jit(frame.step)
    rng = np.random.default_rng(seed)
    got, want = {}, {}

    def add(d, name, value):
        d.setdefault(name, []).append(np.array(value, dtype=np.float64).ravel())  # a copy

    add(got, "obs", obs)
    add(want, "obs", obs0)
    for _ in range(steps):
        a = rng.uniform(-1.0, 1.0, 3).astype(np.float32)
        o, r, term, trunc, info = genv.step(a)
        ps, jo, jr, out = step(ps, jnp.asarray(a, dtype=jnp.float64))
        if term:  # a physics failure: the JAX robot fails in the same step, for the same reason
            assert float(ps.status) == core.istate[0, FL.I_STATUS] != K.STATUS_OK, info
            break
        for d, vals in (
            (got, (jo, jr, ps.theta, ps.theta_dot, ps.pose, ps.tau, ps.law, out["tracking_error"])),
            (want, (o, r, core.phys[0, FL.P_TH : FL.P_TH + 3], core.phys[0, FL.P_THD : FL.P_THD + 3],
                    core.phys[0, FL.P_POSE : FL.P_POSE + 3], info["torque"], core.ctrl[0],
                    info["tracking_error"])),
        ):  # fmt: skip
            for name, v in zip(("obs", "reward", "theta", "theta_dot", "pose", "torque",
                                "law", "tracking_error"), vals):  # fmt: skip
                add(d, name, v)
        add(want, "jax_payload_on", ps.chain.on)  # a record, not compared
    errors = {}
    for name in got:
        g, w = np.stack(got[name]), np.stack(want[name])
        # relative to the largest magnitude (absolute for an all-zero record, e.g. no law state)
        scale = np.max(np.abs(w), initial=0.0)
        errors[name] = float(np.max(np.abs(g - w), initial=0.0) / (scale if scale > 0 else 1.0))
    return errors, {name: np.stack(v) for name, v in want.items()}, core


def _picked_at_step_100(want):
    """The JAX robot's payload switched on in agent step 101 (the pick-up at t in
    [1, 1.01) s), not before: the episode went through the pick-up."""
    on = want["jax_payload_on"][:, 0]
    assert not on[:100].any() and on[100:].all()


def _check(errors, want, steps=STEPS):
    """Every error within RTOL, over ``steps`` agent steps at least."""
    print(len(want["reward"]), "steps:", {name: f"{e:.2e}" for name, e in errors.items()})
    assert len(want["reward"]) >= steps
    assert all(e <= RTOL for e in errors.values()), errors  # (a NaN fails)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", REALISTIC_IDS)
def test_realistic_episode_matches_numba_with_the_robot_injected(env_id):
    genv = gym.make(env_id)
    if genv.unwrapped.core.controller not in (None, *laws.LAWS):
        pytest.skip(f"{env_id}: its law has no JAX port")
    errors, want, core = _episode(env_id)
    # without a base law random torques drive the robot to a physics failure within the
    # episode: compared up to it (the JAX robot fails in the same step with the same status)
    _check(errors, want, STEPS if core.controller is not None else 10)
    # the realism acted: a drawn robot, a noise key
    assert not np.array_equal(core.plant.pk_all[0], core.plant.pk)
    assert core.signal.cfg[0, S.C_KEY] != 0.0


@pytest.mark.slow
def test_payload_pickup_and_harsh_chain_match_numba():
    """A 2 kg payload caught at t = 1 s (momentum pick-up inside the episode, at a frame
    boundary and in the harsh preset's chain: longer latencies, coarser encoders)."""
    payload = {"mass": 2.0, "inertia": 0.01, "offset": (0.02, -0.01), "at": 1.0}
    errors, want, _ = _episode(rrr3_gym.TASKS["afcail"], realism="harsh", payload=payload)
    _check(errors, want)
    _picked_at_step_100(want)


@pytest.mark.slow
def test_pickup_inside_a_frame_matches_numba():
    """The pick-up at t = 1.0035 s: inside an agent step (physics step 1004 of frame 100)."""
    payload = {"mass": 1.5, "inertia": 0.02, "at": 1.0035}
    errors, want, _ = _episode(rrr3_gym.TASKS["afc"], steps=150, realism="realistic",
                               payload=payload, randomize=True)  # fmt: skip
    _check(errors, want, 150)
    _picked_at_step_100(want)


@pytest.mark.slow
@pytest.mark.parametrize(
    "kwargs",
    [
        {"friction": {"viscous": 0.1, "coulomb": 1.0}},  # the plant only: the law sees the truth
        {
            "sensors": {"encoder_counts": 4096, "rate_noise": 0.05, "latency": 3e-3},
            "actuators": {"torque_limit": 40.0, "latency": 2e-3},
        },  # the signal chain only
    ],
    ids=["plant-only", "chain-only"],
)
def test_one_part_alone_matches_numba(kwargs):
    """One realism part on the ideal robot (no extras rows, or no signal chain, in numba)."""
    errors, want, core = _episode(rrr3_gym.TASKS["afc"], steps=100, **kwargs)
    _check(errors, want, 100)
    assert (core.ecfg[FL.E_REAL] != 0.0) == ("sensors" in kwargs)
    assert (int(core.ecfg[FL.E_PLANT]) & K.PLANT_EXTRAS != 0) == ("friction" in kwargs)


@pytest.fixture(scope="module")
def realistic():
    return _frame(rrr3_gym.TASKS["afcail"], realism="realistic", randomize=True)[2]


@pytest.mark.slow
def test_keys_fix_the_robot_and_differ_between_keys(realistic):
    reset = jax.jit(jax.vmap(realistic.reset))
    keys = jax.random.split(jax.random.key(4), 3)
    a, b = reset(keys), reset(keys)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        assert np.array_equal(np.asarray(x), np.asarray(y))
    pk = np.asarray(a.chain.pk)
    assert not np.array_equal(pk[0], pk[1]) and not np.array_equal(pk[1], pk[2])
    keys = np.asarray(a.chain.cfg[:, S.C_KEY])
    assert len(set(keys.tolist())) == 3
    # each drawn robot starts assembled at the nominal start angles
    np.testing.assert_array_equal(np.asarray(a.theta), np.broadcast_to(realistic.start[0], (3, 3)))
    assert np.all(np.asarray(a.status) == K.STATUS_OK)
    assert not np.array_equal(np.asarray(a.pose[0]), np.asarray(a.pose[1]))


def test_bad_input_is_named(realistic):
    with pytest.raises(InvalidInputError, match=r"robot must be a tuple \(pk, X, cfg\)"):
        realistic.reset_with(jax.random.key(0), np.zeros(3))
    with pytest.raises(InvalidInputError, match=r"pk \(RRR3Params.packed\(\)\) must have shape"):
        realistic.reset_with(jax.random.key(0), (np.zeros(3), np.zeros(K.NX),
                                                 np.zeros(S.CONFIG_SIZE)))  # fmt: skip
    genv = gym.make(rrr3_gym.TASKS["afcail"], realism="realistic")
    genv.reset(seed=0)
    core = genv.unwrapped.core
    with pytest.raises(InvalidInputError, match=r"noise must be one of \('counter', 'random'\)"):
        RealisticFrame(core, _law(core), 10, noise="gauss")


@pytest.mark.slow
def test_reset_draws_follow_the_numba_env_resets(realistic):
    """RealisticFrame.reset's episodes (robot, signal chain and start pose, from
    ``jax.random`` keys) against the numba env's own resets (``reset(seed=s)``), column by
    column in distribution (two-sample KS, chi-square for the latencies, equality for the
    constant columns: tests/test_jax_realism._mismatched_columns)."""
    from test_jax_realism import _mismatched_columns

    n = 1000
    genv = gym.make(rrr3_gym.TASKS["afcail"], realism="realistic", randomize=True)
    core = genv.unwrapped.core
    rows = []
    for seed in range(n):
        genv.reset(seed=seed)
        pk, X, cfg = numba_robot(core)
        cfg[S.C_KEY] = 0.0
        rows.append(np.concatenate([pk, X, cfg, core.phys[0, FL.P_POSE : FL.P_POSE + 3]]))
    want = np.stack(rows)
    ps = jax.jit(jax.vmap(realistic.reset))(jax.random.split(jax.random.key(11), n))
    c = ps.chain
    got = np.concatenate([np.asarray(c.pk), np.asarray(c.X), np.asarray(c.cfg),
                          np.asarray(ps.pose)], axis=1)  # fmt: skip
    got[:, K.NPK + K.NX + S.C_KEY] = 0.0
    random = [q for q in range(want.shape[1]) if not np.all(want[:, q] == want[0, q])]
    assert len(random) >= 30  # masses, inertias, lengths, friction, noise, latencies, pose
    assert _mismatched_columns(got, want) == []


@pytest.mark.slow
def test_make_runs_the_realistic_robot():
    """rrr3_gym.jax.make of a realistic id: a brax Env over RealisticFrame whose keys draw
    different robots (different observations under the same actions)."""
    env = rrr3_gym.jax.make(rrr3_gym.REALISTIC_TASKS["pid"])
    assert isinstance(env.frame, RealisticFrame)
    reset, step = jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))
    s = reset(jax.random.split(jax.random.key(2), 2))
    for _ in range(3):
        s = step(s, jnp.full((2, 3), 0.3))
    assert np.all(np.asarray(s.done) == 0.0)
    assert np.all(np.isfinite(np.asarray(s.obs)))
    assert not np.allclose(np.asarray(s.obs[0]), np.asarray(s.obs[1]))
    assert not np.array_equal(np.asarray(s.pipeline_state.chain.pk[0]),
                              np.asarray(s.pipeline_state.chain.pk[1]))  # fmt: skip


@pytest.mark.slow
def test_each_step_draws_its_own_noise_in_both_modes(realistic):
    """The frame's noise of step k (the signal chain's call count): ``"counter"`` is numba's
    own normals of the episode's key; ``"random"`` standard normals of the episode's
    ``jax.random`` key, a fresh draw every step (no correlation from step to step)."""
    import copy

    from test_jax_realism import _numba_noise, _standard_normal

    n = 2000
    c = realistic.reset(jax.random.key(5)).chain
    counts = jnp.arange(n)

    def noise(frame):
        def at(k):
            return frame._noise(c._replace(st=c.st.at[S.S_SCOUNT].set(k)))

        return np.asarray(jax.jit(jax.vmap(at))(counts))

    ref = _numba_noise(int(c.cfg[S.C_KEY]), n)
    assert np.max(np.abs(noise(realistic) - ref)) <= 1e-12
    drawn = copy.copy(realistic)
    drawn.noise = "random"
    z = noise(drawn)
    for q in range(z.shape[1]):
        assert _standard_normal(z[:, q], ref[:, q]), q
        assert abs(np.corrcoef(z[1:, q], z[:-1, q])[0, 1]) < 4.0 / np.sqrt(n)
    assert not np.allclose(z, ref)
