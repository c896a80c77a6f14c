"""The compiled control laws (controllers/: the per-robot updates the env's frame kernel
calls, driven here through the batched objects) equal the numpy reference implementations
(tests/oracle_controllers.py): same measurement sequence -> same torques, IN, learning
flags, update counts, PID signals and filtered accelerations to 1e-12, for every
configuration option, with resets of some robots in between (per-episode state cleared,
learned IN kept or restored)."""

from __future__ import annotations

import numpy as np
import oracle_controllers as oracle
import pytest

from controllers import AFCAIL, AFCAILConfig, AFCConfig, PIDGains
from controllers import afcail as afcail_law
from controllers.registry import token_of, update_batch
from rrr3_gym._kernels import STATUS_DIVERGED, STATUS_OK
from rrr3_gym.errors import DivergenceError

N = 5
DT = 1e-3
STEPS = 700  # 7 learning intervals of 0.1 s


def _inputs(seed: int):
    """A reproducible measurement sequence for N robots. The Cartesian error sweeps through
    the 1 mm goal at a different rate per robot (robot 0 always within), so the stopping
    criterion both stops and restarts learning."""
    rng = np.random.default_rng(seed)
    k = np.arange(STEPS)[:, None]
    scale = np.array([0.0, 1.0, 0.5, 0.25, 0.1])[None, :]
    level = 0.0011 * (1.0 + np.sin(2 * np.pi * k / 230.0 * (1 + np.arange(N))))
    position_error = np.where(scale == 0.0, 0.0004, level) * (0.5 + rng.uniform(0, 1, (STEPS, N)))
    theta = rng.normal(0.0, 0.02, (STEPS, N, 3)) + np.array([2.9, -3.1, 0.3])
    # robot 0 tracks within the joint goal, the others do not
    joint_scale = np.array([0.01, 1.0, 1.0, 1.0, 1.0])[None, :, None]
    theta_d = theta + rng.normal(0.0, 0.01, (STEPS, N, 3)) * joint_scale
    theta_d[:, 1, 0] += 2 * np.pi  # an unwrapped reference: the error is wrapped
    theta_dot = rng.normal(0.0, 0.5, (STEPS, N, 3))
    theta_dot_d = theta_dot + rng.normal(0.0, 0.05, (STEPS, N, 3))
    theta_ddot = rng.normal(0.0, 5.0, (STEPS, N, 3))
    tau = rng.normal(0.0, 20.0, (STEPS, N, 3))
    return theta, theta_dot, theta_ddot, tau, theta_d, theta_dot_d, position_error


RESET_AT = {250: np.array([True, False, True, False, False]), 500: np.ones(N, dtype=bool)}


def _run_both(kind: str, make, seed: int):
    """Drive the compiled law's object and the oracle (both built by ``make(module)``) with
    the same inputs; resets at RESET_AT."""
    theta, theta_dot, theta_ddot, tau, theta_d, theta_dot_d, pe = _inputs(seed)
    obj, ref = make(__import__("controllers")), make(oracle)
    obj.reset()
    ref.reset()
    seen_stop = seen_learn = False
    step0 = np.zeros(N, dtype=np.int64)  # step of each robot's last reset
    for k in range(STEPS):
        if k in RESET_AT:
            mask = RESET_AT[k]
            obj.reset(mask)
            ref.reset(mask)
            step0[mask] = k
        t = (k - step0) * DT
        args = (t, theta[k], theta_dot[k], theta_ddot[k], tau[k], theta_d[k], theta_dot_d[k],
                np.zeros((N, 3)))  # fmt: skip
        got = obj(*args, position_error=pe[k])
        want = ref(*args, position_error=pe[k])
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12, err_msg=f"torque at step {k}")
        diag, want_diag = obj.diagnostics(), ref.diagnostics()
        assert set(diag) == set(want_diag)
        for key in diag:
            np.testing.assert_allclose(diag[key], want_diag[key], rtol=0, atol=1e-12,
                                       err_msg=f"{key} at step {k}")  # fmt: skip
        if kind == "afcail":
            learning = np.asarray(diag["learning"])
            seen_stop |= bool(np.any(~learning))
            seen_learn |= bool(np.any(learning[1:]))
    return obj, seen_stop, seen_learn


def test_pid_law_equals_oracle():
    gains = PIDGains(kp=90.0, ki=25.0, kd=35.0)
    _run_both("pid", lambda m: m.PID(gains, num_robots=N), seed=1)


@pytest.mark.parametrize("cutoff", [None, 80.0])
def test_afc_law_equals_oracle(cutoff):
    """With and without the acceleration low-pass (the resets restart the filter)."""
    inertia = np.array([[0.16, 0.2, 0.1]] * N) * (1 + 0.1 * np.arange(N))[:, None]
    config = AFCConfig(accel_cutoff=cutoff)
    _run_both("afc", lambda m: m.AFC(config=config, num_robots=N, inertia=inertia), seed=2)


AFCAIL_CONFIGS = {
    "paper_default": AFCAILConfig(),
    "rms_statistic_no_descent": AFCAILConfig(goal_statistic="rms", descent=False),
    "joint_goal": AFCAILConfig(goal_measure="joint", joint_goal=0.012, interval=0.05),
    "no_bounds": AFCAILConfig(inertia_bounds=None, phi=0.05, psi=0.01, gamma=0.2),
    "literal": AFCAILConfig.literal(phi=0.002, psi=0.001, gamma=0.0005),
    "continuous": AFCAILConfig(mode="continuous", goal=0.0012),
    "literal_bounded": AFCAILConfig(mode="literal", goal=0.0015, inertia_bounds=(0.1, 0.5)),
    "accel_filter": AFCAILConfig(accel_cutoff=30.0),
}


@pytest.mark.parametrize("name", sorted(AFCAIL_CONFIGS))
def test_afcail_law_equals_oracle(name):
    cfg = AFCAIL_CONFIGS[name]
    obj, seen_stop, seen_learn = _run_both(
        "afcail",
        lambda m: m.AFCAIL(config=cfg, num_robots=N, initial_inertia="random", seed=3),
        seed=4,
    )
    # the inputs exercise both branches of the stopping criterion
    assert seen_stop and seen_learn
    assert np.any(obj.updates > 0)


def test_afcail_law_keeps_learned_inertia():
    cfg = AFCAILConfig(keep_learned_inertia=True)
    obj, _, _ = _run_both("afcail", lambda m: m.AFCAIL(config=cfg, num_robots=N), seed=5)
    # learned IN survived the resets: it is no longer the initial one
    assert not np.allclose(obj.inertia, cfg.initial_inertia)


def test_law_flags_divergence_of_learned_inertia():
    """A non-finite IN is a physics failure (STATUS_DIVERGED) in the compiled law, and the
    object's DivergenceError."""
    obj = AFCAIL(config=AFCAILConfig.literal(), num_robots=1)
    cfg = afcail_law.pack((obj.gains, obj.config))
    state = np.zeros((1, afcail_law.STATE_SIZE))
    state[0, afcail_law.S_IN : afcail_law.S_IN + 3] = [np.inf, 1.0, 1.0]
    out = np.zeros((1, 3))
    status = np.zeros(1, dtype=np.int64)
    z = np.zeros((1, 3))
    codes = []
    for k in range(2):
        update_batch(token_of(afcail_law), cfg, state, np.array([k * DT]), (z, z, z, z, z),
                     (z + 0.1, z, z), np.array([0.01]), out, status)  # fmt: skip
        codes.append(int(status[0]))
    assert codes == [STATUS_OK, STATUS_DIVERGED]
    with pytest.raises(DivergenceError, match="non-finite"):
        obj._state[0, afcail_law.S_IN] = np.inf
        obj(0.0, z, z, z, z, z + 0.1, z, z, position_error=0.01)
        obj(DT, z, z, z, z, z + 0.1, z, z, position_error=0.01)
