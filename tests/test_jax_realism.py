"""The JAX realism (rrr3_gym.jax.realism) against the compiled numba originals on long
input sequences with the same noise: the signal chain (rrr3_gym._sensing), the plant
extras (rrr3_gym._kernels' friction, payload, pick-up) and the per-episode draw
(rrr3_gym.realism.Randomization.draw, compared in distribution)."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import math  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

jax = pytest.importorskip("jax")  # the [jax] extra: the fast tier's environment has none
import jax.numpy as jnp  # noqa: E402
from conftest import random_poses  # noqa: E402
from numba import njit  # noqa: E402
from scipy import stats  # noqa: E402

from rrr3_gym import _kernels as K  # noqa: E402
from rrr3_gym import _noise, _sensing  # noqa: E402
from rrr3_gym import realism as R  # noqa: E402
from rrr3_gym.errors import InvalidInputError, InvalidParameterError  # noqa: E402
from rrr3_gym.jax import realism as rj  # noqa: E402
from rrr3_gym.kinematics import inverse_kinematics  # noqa: E402
from rrr3_gym.params import RRR3Params  # noqa: E402

jax.config.update("jax_enable_x64", True)
pytestmark = pytest.mark.jax

DT = 1e-3
STEPS = 3000  # samples of every parity sequence (>= 2000)
RTOL = 1e-9  # relative to the sequence's largest magnitude


def _rel(a, b) -> float:
    """max |a - b| / max |b| (0 for two zero sequences)."""
    a, b = np.asarray(a), np.asarray(b)
    scale = np.max(np.abs(b))
    return float(np.max(np.abs(a - b)) / scale) if scale > 0 else float(np.max(np.abs(a)))


# ----------------------------------------------------------------------------- numba side
@njit(cache=True)
def _numba_sense(cfg, st, x, out):
    for k in range(x.shape[0]):
        _sensing.sense(cfg, st, x[k], out[k])


@njit(cache=True)
def _numba_actuate(cfg, st, cmd, out):
    for k in range(cmd.shape[0]):
        _sensing.actuate(cfg, st, cmd[k], out[k])


@njit(cache=True)
def _numba_robot_terms(pk, th, thd, pose, out):
    """The robot's own NOC terms (no extras) of each state: (thdd, J, a_p, M upper, h)."""
    c = K._consts(pk)
    l1, l3 = pk[6], pk[8]
    for i in range(th.shape[0]):
        res = K._accel_body(
            c,
            (l1 * math.cos(th[i, 0]), l1 * math.sin(th[i, 0]), l1 * math.cos(th[i, 1]),
             l1 * math.sin(th[i, 1]), l1 * math.cos(th[i, 2]), l1 * math.sin(th[i, 2])),
            (pose[i, 0], pose[i, 1], l3 * math.cos(pose[i, 2]), l3 * math.sin(pose[i, 2])),
            (thd[i, 0], thd[i, 1], thd[i, 2]), (0.0, 0.0, 0.0),
        )  # fmt: skip
        for q in range(25):
            out[i, q] = res[q]


@njit(cache=True)
def _numba_pickup(pk, X, th, thd, pose, t, dt, new_thd, flags):
    """payload_active then pickup_lanes of each robot, one lane at a time."""
    W = np.zeros(K.LANES_WS_SIZE)
    idx = np.zeros(K.LANES, dtype=np.int64)
    L = K.LANES
    for i in range(th.shape[0]):
        idx[0] = i
        K.load_extras_lanes(X, W, idx, 1)
        K.load_plant_lanes(pk, W, th, thd, pose, idx, 1, False)
        K.payload_active(W, 0, t[i], dt)
        flags[i, 0], flags[i, 1] = W[K.R_XON * L], W[K.R_XPICK * L]
        K.pickup_lanes(pk, W, 1, K.PLANT_EXTRAS)
        for q in range(3):
            new_thd[i, q] = W[(K.R_THD + q) * L]


def _split_terms(res):
    """(J (n, 3, 3), a_p (n, 3), M (n, 3, 3), h (n, 3)) of _numba_robot_terms' rows."""
    J = res[:, 3:12].reshape(-1, 3, 3)
    m = res[:, 15:21]
    M = np.stack([m[:, [0, 1, 2]], m[:, [1, 3, 4]], m[:, [2, 4, 5]]], axis=1)
    return J, res[:, 12:15], M, res[:, 21:24]


# ----------------------------------------------------------------------------- signal chain
SENSORS = {
    "realistic": R.PRESETS["realistic"].sensors,
    "harsh": R.PRESETS["harsh"].sensors,
    "custom": R.Sensors(
        encoder_counts=1000,
        encoder_noise=1e-3,
        rate_noise=0.1,
        accel_noise=2.0,
        accel_bias=(1.0, -0.5, 0.25),
        accel_bandwidth=30.0,
        latency=5e-3,
    ),  # fmt: skip
}
ACTUATORS = {
    "realistic": R.PRESETS["realistic"].actuators,
    "harsh": R.PRESETS["harsh"].actuators,
    "custom": R.Actuators(torque_limit=(10.0, 20.0, 30.0), time_constant=3e-3, latency=7e-3),
}


def _signals(seed: int, n: int = STEPS) -> np.ndarray:
    """(n, 12) smooth true signals: theta, theta_dot, theta_ddot of sinusoids, a torque."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    w = rng.uniform(1.0, 6.0, 3)
    ph = rng.uniform(0, 2 * np.pi, 3)
    th = 0.8 * np.sin(w * t[:, None] + ph)
    thd = 0.8 * w * np.cos(w * t[:, None] + ph)
    thdd = -0.8 * w**2 * np.sin(w * t[:, None] + ph)
    tau = np.cumsum(rng.normal(0.0, 2.0, (n, 3)), axis=0)
    return np.concatenate([th, thd, thdd, tau], axis=1)


def _numba_noise(key: int, n: int = STEPS) -> np.ndarray:
    """(n, NOISE_SIZE) the standard normals numba's sense draws at steps 0..n-1."""
    return np.stack([_noise.normals(key, s, n) for s in rj.NOISE_STREAMS], axis=1)


def _jax_sequence(cfg, x, noise):
    def step(st, inputs):
        meas, st = rj.sense(cfg, st, *inputs)
        return st, meas

    return jax.lax.scan(step, jnp.zeros(_sensing.STATE_SIZE), (x, noise))[1]


@pytest.mark.parametrize("name", sorted(SENSORS))
def test_sense_matches_numba_with_the_same_noise(name):
    key = 1234567 + len(name)
    cfg = _sensing.config_row(SENSORS[name], None, DT, key)
    x = _signals(len(name))
    out = np.zeros_like(x)
    _numba_sense(cfg, np.zeros(_sensing.STATE_SIZE), x, out)
    got = np.asarray(jax.jit(_jax_sequence)(cfg, x, _numba_noise(key)))
    for part, sl in (("theta", slice(0, 3)), ("theta_dot", slice(3, 6)),
                     ("theta_ddot", slice(6, 9)), ("torque", slice(9, 12))):  # fmt: skip
        err = _rel(got[:, sl], out[:, sl])
        print(f"sense[{name}] {part}: max rel err {err:.3g}")
        assert err <= RTOL, (part, err)
    # the chain did something: noisy, delayed and quantized, not the true signal
    assert _rel(out[:, 3:6], x[:, 3:6]) > 1e-4


def test_sense_vmaps_over_robots_and_counter_noise_is_numbas():
    keys = (11, 2**53 - 1, 987654321)
    cfgs = np.stack([_sensing.config_row(SENSORS[n], None, DT, k)
                     for n, k in zip(sorted(SENSORS), keys)])  # fmt: skip
    x = np.stack([_signals(10 + i) for i in range(3)])
    steps = jnp.arange(STEPS)
    noise = jax.jit(jax.vmap(jax.vmap(rj.counter_noise, (None, 0)), (0, None)))(cfgs, steps)
    for i, key in enumerate(keys):
        err = float(np.max(np.abs(np.asarray(noise[i]) - _numba_noise(key))))
        print(f"counter_noise key {key}: max abs err {err:.3g}")
        assert err <= 1e-12
    got = np.asarray(jax.jit(jax.vmap(_jax_sequence))(cfgs, x, noise))
    for i in range(3):
        out = np.zeros_like(x[i])
        _numba_sense(cfgs[i], np.zeros(_sensing.STATE_SIZE), x[i], out)
        assert _rel(got[i], out) <= RTOL


@pytest.mark.parametrize("name", sorted(ACTUATORS))
def test_actuate_matches_numba(name):
    cfg = _sensing.config_row(None, ACTUATORS[name], DT, 0)
    rng = np.random.default_rng(3)
    cmd = np.cumsum(rng.normal(0.0, 8.0, (STEPS, 3)), axis=0)  # beyond the limits too
    tau0 = np.array([5.0, -500.0, 0.0])
    st = np.zeros(_sensing.STATE_SIZE)
    _sensing.reset_state(cfg, st, tau0)
    st_jax = rj.reset_state(cfg, tau0)
    assert np.array_equal(np.asarray(st_jax), st)
    out = np.zeros_like(cmd)
    _numba_actuate(cfg, st, cmd, out)

    def step(s, c):
        tau, s = rj.actuate(cfg, s, c)
        return s, tau

    st_end, got = jax.jit(lambda s, c: jax.lax.scan(step, s, c))(st_jax, cmd)
    err = _rel(got, out)
    print(f"actuate[{name}]: max rel err {err:.3g}")
    assert err <= RTOL
    assert _rel(st_end, st) <= RTOL
    lim = cfg[_sensing.C_LIMIT : _sensing.C_LIMIT + 3]
    assert np.all(np.abs(np.asarray(got)) <= lim) and np.any(np.abs(cmd) > lim)
    batch = jax.vmap(rj.actuate, (None, 0, 0))(cfg, jnp.stack([st_jax] * 2), cmd[:2])
    assert np.array_equal(np.asarray(batch[0][0]), np.asarray(rj.actuate(cfg, st_jax, cmd[0])[0]))


def _standard_normal(z: np.ndarray, ref: np.ndarray) -> bool:
    """``z`` (n,) passes as standard normal: a KS test against N(0, 1) and against numba's
    draws ``ref``, and its mean and standard deviation within 4 sigma of 0 and 1 (KS alone
    is weak against a wrong scale)."""
    n = len(z)
    return (
        stats.kstest(z, "norm").pvalue > 1e-3
        and stats.ks_2samp(z, ref).pvalue > 1e-3
        and abs(z.mean()) < 4.0 / math.sqrt(n)
        and abs(z.std() - 1.0) < 4.0 / math.sqrt(2 * n)
    )


def test_draw_noise_is_standard_normal_like_numbas():
    z = np.asarray(rj.draw_noise(jax.random.key(0), (2000,)))
    assert z.shape == (2000, rj.NOISE_SIZE)
    ref = _numba_noise(77, 2000)
    for q in range(rj.NOISE_SIZE):
        assert _standard_normal(z[:, q], ref[:, q]), q
    corr = np.corrcoef(z.T) - np.eye(rj.NOISE_SIZE)
    assert np.max(np.abs(corr)) < 4.5 / math.sqrt(2000)
    # the test rejects a wrong scale or a bias
    assert not _standard_normal(1.1 * z[:, 0], ref[:, 0])
    assert not _standard_normal(z[:, 0] + 0.15, ref[:, 0])


# ----------------------------------------------------------------------------- plant extras
def _states(seed: int, n: int = STEPS):
    """Consistent (theta, pose) around the paper's path, rates from slow (the Coulomb
    sigmoid's knee) to fast, torques, and per-state extras rows."""
    rng = np.random.default_rng(seed)
    p = RRR3Params()
    pose = random_poses(rng, n)
    th = inverse_kinematics(p, pose)
    thd = rng.normal(0.0, 1.0, (n, 3)) * rng.choice([0.01, 0.1, 1.0, 3.0], (n, 1))
    tau = rng.normal(0.0, 20.0, (n, 3))
    X = np.stack([
        R.plant_extras(
            R.Friction(viscous=tuple(rng.uniform(0, 0.2, 3)), coulomb=tuple(rng.uniform(0, 2, 3)),
                       velocity_scale=rng.uniform(0.01, 0.05),
                       passive_viscous=rng.uniform(0, 0.05), passive_coulomb=rng.uniform(0, 0.5)),
            R.Payload(mass=rng.uniform(0, 3), inertia=rng.uniform(0, 0.05),
                      offset=tuple(rng.uniform(-0.05, 0.05, 2)), at=1.0),
        )
        for _ in range(n)
    ])  # fmt: skip
    t = rng.choice([0.0, 1.0 - 2e-9, 1.0 - 0.5e-9, 1.0, 2.0], n)  # payload off / on
    return p.packed(), th, thd, pose, tau, X, t


def test_accel_with_extras_matches_numba_plant_kernel():
    pk, th, thd, pose, tau, X, t = _states(0)
    n = len(th)
    want, status = np.zeros((n, 3)), np.zeros(n, dtype=np.int64)
    K.accel_plant_batch(pk, X, th, thd, pose, tau, t, want, status)
    assert np.all(status == K.STATUS_OK)
    res = np.zeros((n, 25))
    _numba_robot_terms(pk, th, thd, pose, res)
    J, a_p, M, h = _split_terms(res)

    def one(X, th, thd, pose, tau, M, h, J, a_p, t):
        on, _ = rj.payload_on(X, t, 0.0)  # an evaluation, as accel_plant_batch
        return rj.accel_with_extras(pk, X, on, th, thd, pose, tau, M, h, J, a_p)

    got, st = jax.jit(jax.vmap(one))(X, th, thd, pose, tau, M, h, J, a_p, t)
    err = _rel(got, want)
    print(f"accel_with_extras: max rel err {err:.3g} over {n} states")
    assert err <= RTOL and np.all(np.asarray(st) == K.STATUS_OK)
    # the extras mattered: without them the robot's own acceleration differs
    bare = np.zeros((n, 3))
    K.accel_batch(pk, th, thd, pose, tau, bare, status)
    assert _rel(bare, want) > 1e-3
    on = np.asarray(jax.vmap(lambda X, t: rj.payload_on(X, t, 0.0)[0])(X, t))
    assert 0.2 < on.mean() < 0.8


def test_friction_dissipates_and_follows_the_smooth_law():
    pk, th, thd, pose, _, X, _ = _states(1)
    res = np.zeros((len(th), 25))
    _numba_robot_terms(pk, th, thd, pose, res)
    J = res[:, 3:12].reshape(-1, 3, 3)
    q = np.asarray(jax.vmap(rj.passive_friction, (None, 0, 0, 0, 0, 0))(pk, X, th, thd, pose, J))
    power = np.einsum("ij,ij->i", q, thd)
    assert np.all(power <= 1e-15) and np.min(power) < -1e-3  # virtual work: sum tau_f w <= 0
    f = np.asarray(jax.vmap(rj.motor_friction)(X, thd))
    vs = X[:, K.X_VSCALE : K.X_VSCALE + 1]
    x = thd / vs
    law = -X[:, K.X_VISCOUS : K.X_VISCOUS + 3] * thd - X[:, K.X_COULOMB : K.X_COULOMB + 3] * (
        np.tanh(np.arcsinh(x))  # = x / sqrt(1 + x^2), another formulation
    )
    assert _rel(f, law) <= 1e-12


def test_payload_pickup_matches_numba_and_conserves_momentum():
    pk, th, thd, pose, _, X, _ = _states(2)
    n = len(th)
    X[: n // 2, K.X_PMOMENTUM] = 0.0  # half keep the rates (pickup="velocity")
    rng = np.random.default_rng(5)
    # the step of the pick-up, around it within the tolerance, and steps well after
    t = 1.0 + rng.choice([0.0, -0.5e-9, -2e-9, 0.5e-3, 1e-3, 1e-3 - 2e-9, 0.7], n)
    new, flags = np.zeros((n, 3)), np.zeros((n, 2))
    _numba_pickup(pk, X, th, thd, pose, t, DT, new, flags)
    res = np.zeros((n, 25))
    _numba_robot_terms(pk, th, thd, pose, res)
    J, _, M, _ = _split_terms(res)

    def one(X, M, pose, J, thd, t):
        on, pick = rj.payload_on(X, t, DT)
        return on, pick, jnp.where(pick, rj.pickup_rates(X, M, pose, J, thd), thd)

    on, pick, got = jax.jit(jax.vmap(one))(X, M, pose, J, thd, t)
    assert np.array_equal(np.asarray(on), flags[:, 0] != 0.0)
    assert np.array_equal(np.asarray(pick), flags[:, 1] != 0.0)
    assert 0.1 < np.asarray(pick).mean() < 0.5
    err = _rel(got, new)
    print(f"pickup: max rel err {err:.3g}")
    assert err <= RTOL
    # generalized momentum conserved, kinetic energy lost (an inelastic catch)
    dM = np.asarray(jax.vmap(rj.payload_mass_matrix, (0, None, 0, 0))(X, True, pose, J))
    got, p = np.asarray(got), np.asarray(pick)
    lhs = np.einsum("nij,nj->ni", M + dM, got)[p]
    rhs = np.einsum("nij,nj->ni", M, thd)[p]
    assert _rel(lhs, rhs) <= 1e-12
    e_before = np.einsum("ni,nij,nj->n", thd, M, thd)[p]
    e_after = np.einsum("ni,nij,nj->n", got, M + dM, got)[p]
    assert np.all(e_after <= e_before * (1 + 1e-12)) and np.any(e_after < 0.99 * e_before)


# ----------------------------------------------------------------------------- randomization
N_DRAWS = 2000
LATENCY_COLUMNS = (K.NPK + K.NX + _sensing.C_SENSE_DELAY, K.NPK + K.NX + _sensing.C_CMD_DELAY)


def _numba_draws(realism, seed: int = 0) -> np.ndarray:
    """(N_DRAWS, NPK + NX + CONFIG_SIZE) rows of the numba env's draw: the plant's packed
    parameters, its extras and the signal-chain configuration (key column 0)."""
    rng = np.random.default_rng(seed)
    p = RRR3Params()
    rows = []
    for _ in range(N_DRAWS):
        plant, ep = realism.randomize.draw(rng, p, realism, DT)
        rows.append(np.concatenate([
            plant.packed(), R.plant_extras(ep.friction, ep.payload),
            _sensing.config_row(ep.sensors, ep.actuators, DT, 0),
        ]))  # fmt: skip
    return np.stack(rows)


def _jax_draws(realism, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    config = rj.robot_draw_config(RRR3Params(), realism, DT)
    keys = jax.random.split(jax.random.key(seed), N_DRAWS)
    pk, X, cfg = jax.jit(jax.vmap(rj.draw_robot, (0, None)))(keys, config)
    cfg = np.array(cfg)  # a writable copy
    key = cfg[:, _sensing.C_KEY].copy()
    cfg[:, _sensing.C_KEY] = 0.0
    return np.concatenate([np.asarray(pk), np.asarray(X), cfg], axis=1), key


def _mismatched_columns(a: np.ndarray, b: np.ndarray, alpha: float = 1e-3) -> list:
    """Columns whose JAX draws ``a`` do not follow the numba draws ``b``: a constant
    column must be equal, a latency (integers) pass a chi-square test of its counts, any
    other a two-sample KS test at level ``alpha``."""
    bad = []
    for c in range(b.shape[1]):
        if np.all(b[:, c] == b[0, c]):
            if not np.all(a[:, c] == b[0, c]):
                bad.append(c)
        elif c in LATENCY_COLUMNS:
            values = np.union1d(a[:, c], b[:, c])
            table = [[np.sum(a[:, c] == v) for v in values], [np.sum(b[:, c] == v) for v in values]]
            if stats.chi2_contingency(table).pvalue < alpha:
                bad.append(c)
        elif stats.ks_2samp(a[:, c], b[:, c]).pvalue < alpha:
            bad.append(c)
    return bad


@pytest.mark.slow  # 2000 numba draws in Python per case (~35 s on the shared 2-core host)
@pytest.mark.parametrize(
    "realism",
    [
        R.resolve("realistic", randomize=True),
        R.resolve("harsh", randomize=R.HARSH_RANDOMIZATION),
        R.resolve(
            "realistic", payload={"mass": 0.5, "at": 1.0}, randomize={"mass_scale": (0.8, 1.2)}
        ),
    ],
    ids=["realistic", "harsh", "partial"],
)
def test_draw_robot_matches_the_numba_draws_in_distribution(realism):
    want = _numba_draws(realism)
    got, key = _jax_draws(realism)
    random = [c for c in range(want.shape[1]) if not np.all(want[:, c] == want[0, c])]
    print(f"{len(random)} randomized columns of {want.shape[1]}")
    assert len(random) >= (3 if realism.randomize.friction_scale is None else 30)
    assert _mismatched_columns(got, want) == []
    lo, hi = want.min(axis=0), want.max(axis=0)
    width = hi - lo
    assert np.all(got.min(axis=0) >= lo - 0.01 * width) and np.all(
        got.max(axis=0) <= hi + 0.01 * width
    )
    # the noise key: an integer uniform in [0, 2^53), as _noise.episode_key
    assert np.all(key == np.floor(key)) and key.min() >= 0 and key.max() < _noise.KEY_LIMIT
    assert stats.kstest(key / _noise.KEY_LIMIT, "uniform").pvalue > 1e-3


@pytest.mark.slow
def test_the_distribution_test_rejects_a_wrong_draw():
    realism = R.resolve("realistic", randomize=True)
    want = _numba_draws(realism)
    for change, columns in (
        ({"mass_scale": (0.9, 1.12)}, range(12, 19)),
        ({"torque_limit": (80.0, 125.0)}, [K.NPK + K.NX + _sensing.C_LIMIT]),
        ({"actuator_latency": (0.0, 3e-3)}, [LATENCY_COLUMNS[1]]),
        ({"friction_scale": (0.5, 1.6)}, [K.NPK + K.X_VISCOUS]),
    ):
        wrong = R.resolve("realistic", randomize=realism.randomize.replace(**change))
        got, _ = _jax_draws(wrong)
        bad = _mismatched_columns(got, want)
        assert set(columns) <= set(bad), (change, bad)


def test_draw_robot_is_nominal_without_randomization():
    realism = R.resolve("harsh")
    config = rj.robot_draw_config(RRR3Params(), realism, DT)
    pk, X, cfg = rj.draw_robot(jax.random.key(3), config)
    p = RRR3Params()
    assert np.array_equal(np.asarray(pk), p.packed())
    assert np.array_equal(np.asarray(X), R.plant_extras(realism.friction, realism.payload))
    want = _sensing.config_row(realism.sensors, realism.actuators, DT, int(cfg[_sensing.C_KEY]))
    assert np.array_equal(np.asarray(cfg), want)


# ----------------------------------------------------------------------------- bad input
def test_bad_shapes_and_values_raise_named_errors():
    cfg = _sensing.config_row(SENSORS["realistic"], ACTUATORS["realistic"], DT, 0)
    st = rj.reset_state(cfg, np.zeros(3))
    x, noise = np.zeros(12), np.zeros(rj.NOISE_SIZE)
    with pytest.raises(InvalidInputError, match=rf"cfg .*shape \({_sensing.CONFIG_SIZE},\)"):
        rj.sense(cfg[:-1], st, x, noise)
    with pytest.raises(InvalidInputError, match=r"st .*shape"):
        rj.sense(cfg, st[None], x, noise)
    with pytest.raises(InvalidInputError, match=r"x \(theta.*shape \(12,\)"):
        rj.sense(cfg, st, x[:9], noise)
    with pytest.raises(InvalidInputError, match=r"noise must have shape \(9,\)"):
        rj.sense(cfg, st, x, noise[:3])
    with pytest.raises(InvalidInputError, match=r"command must have shape \(3,\)"):
        rj.actuate(cfg, st, np.zeros(4))
    with pytest.raises(InvalidInputError, match=r"tau0 must have shape"):
        rj.reset_state(cfg, 0.0)
    with pytest.raises(InvalidInputError, match=r"X \(a realism.plant_extras row\)"):
        rj.motor_friction(np.zeros(K.NX + 1), np.zeros(3))
    with pytest.raises(InvalidInputError, match=r"J must have shape \(3, 3\)"):
        rj.payload_mass_matrix(np.zeros(K.NX), True, np.zeros(3), np.zeros(9))
    with pytest.raises(InvalidInputError, match=r"pk \(RRR3Params.packed\(\)\)"):
        rj.passive_friction(np.zeros(3), np.zeros(K.NX), *[np.zeros(3)] * 3, np.eye(3))
    with pytest.raises(InvalidInputError, match=r"step must be a scalar int"):
        rj.counter_noise(cfg, 1.5)
    with pytest.raises(InvalidInputError, match=r"config must be a RobotDrawConfig"):
        rj.draw_robot(jax.random.key(0), {"pk": 1})
    with pytest.raises(InvalidInputError, match=r"realism must be a Realism"):
        rj.robot_draw_config(RRR3Params(), "realistic")
    with pytest.raises(InvalidInputError, match=r"params must be an RRR3Params"):
        rj.robot_draw_config(None, R.resolve("realistic"))
    with pytest.raises(InvalidParameterError, match=r"sensor_latency .* beyond 32 steps"):
        rj.robot_draw_config(
            RRR3Params(), R.resolve("realistic", randomize={"sensor_latency": (0.0, 0.05)})
        )
    with pytest.raises(InvalidInputError, match=r"shape must be a tuple"):
        rj.draw_noise(jax.random.key(0), 5)
    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.raises(InvalidInputError, match=r"float64.*jax_enable_x64"):
            rj.motor_friction(np.zeros(K.NX), np.zeros(3))
    finally:
        jax.config.update("jax_enable_x64", True)


def test_quantize_is_numbas_rounding_with_a_straight_through_gradient():
    q = 2 * math.pi / 4096
    theta = jnp.linspace(-3.0, 3.0, 20001)
    got = np.asarray(jax.jit(rj.quantize)(theta, q))
    assert np.array_equal(got, q * np.floor(np.asarray(theta) / q + 0.5))  # bitwise
    assert len(np.unique(got)) < len(got) // 2  # it did quantize
    grad = np.asarray(jax.vmap(jax.grad(rj.quantize), (0, None))(theta, q))
    assert np.all(grad == 1.0)
    # through the sensor chain: the measured angle of step k is the true angle of step
    # k - latency (3 steps of dt), its derivative 1 there and 0 elsewhere
    cfg = _sensing.config_row(R.Sensors(encoder_counts=4096, latency=3 * DT), None, DT, 0)
    x = _signals(4, 50)

    def measured_theta0(x, k):
        return _jax_sequence(cfg, x, np.zeros((50, rj.NOISE_SIZE)))[k, 0]

    g = np.asarray(jax.grad(measured_theta0)(x, 20))
    want = np.zeros_like(x)
    want[17, 0] = 1.0
    assert np.array_equal(g, want)
