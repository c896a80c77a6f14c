"""The compiled controller updates (rrr3_gym.envs._control_kernels) equal the readable
controller objects (controllers/): same measurement sequence -> same torques, IN, learning
flags, update counts and PID signals to 1e-12, for every configuration option, with resets
of some robots in between (per-episode state cleared, learned IN kept or restored)."""

from __future__ import annotations

import numpy as np
import pytest

from controllers import AFC, AFCAIL, PID, AFCAILConfig, AFCConfig, PIDGains
from rrr3_gym._kernels import STATUS_OK
from rrr3_gym.envs import _control_kernels as CK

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


def _run_both(kind: str, obj, seed: int, keep: bool = False):
    """Drive the object and the kernel with the same inputs; resets at RESET_AT."""
    theta, theta_dot, theta_ddot, tau, theta_d, theta_dot_d, pe = _inputs(seed)
    kernel_kind = CK.KINDS[kind]
    cfg = CK.pack_config(obj.gains, obj.config if kind == "afcail" else None)
    state = np.zeros((N, CK.STATE_SIZE))
    initial = (
        np.array(obj._inertia, dtype=np.float64) if kind in ("afc", "afcail") else np.zeros((N, 3))
    )
    CK.reset_state(state, np.ones(N, dtype=bool), initial, np.ones(N, dtype=bool))
    obj.reset()
    out = np.zeros((N, 3))
    status = np.zeros(N, dtype=np.int64)
    seen_stop = seen_learn = False
    step0 = np.zeros(N, dtype=np.int64)  # step of each robot's last reset
    for k in range(STEPS):
        if k in RESET_AT:
            mask = RESET_AT[k]
            obj.reset(mask)
            restore = mask & (not keep)
            CK.reset_state(state, mask, initial, restore)
            step0[mask] = k
        t = (k - step0) * DT
        want = obj(
            t, theta[k], theta_dot[k], theta_ddot[k], tau[k], theta_d[k], theta_dot_d[k],
            np.zeros((N, 3)), position_error=pe[k],
        )  # fmt: skip
        CK.control_batch(
            kernel_kind, cfg, state, t, theta[k], theta_dot[k], theta_ddot[k], tau[k],
            theta_d[k], theta_dot_d[k], pe[k], out, status,
        )  # fmt: skip
        assert np.all(status == STATUS_OK)
        np.testing.assert_allclose(out, want, rtol=0, atol=1e-12, err_msg=f"torque at step {k}")
        diag = obj.diagnostics()
        np.testing.assert_allclose(state[:, CK.S_TAU_PID : CK.S_TAU_PID + 3], diag["tau_pid"],
                                   rtol=0, atol=1e-12)  # fmt: skip
        np.testing.assert_allclose(state[:, CK.S_INTEGRAL : CK.S_INTEGRAL + 3],
                                   diag["pid_integral"], rtol=0, atol=1e-15)  # fmt: skip
        if kind in ("afc", "afcail"):
            np.testing.assert_allclose(state[:, CK.S_IN : CK.S_IN + 3], diag["IN"], rtol=0,
                                       atol=1e-12, err_msg=f"IN at step {k}")  # fmt: skip
        if kind == "afcail":
            learning = state[:, CK.S_LEARNING] != 0.0
            np.testing.assert_array_equal(learning, diag["learning"], err_msg=f"step {k}")
            np.testing.assert_array_equal(state[:, CK.S_UPDATES], diag["learning_updates"])
            seen_stop |= bool(np.any(~learning))
            seen_learn |= bool(np.any(learning[1:]))
    return state, seen_stop, seen_learn


def test_pid_kernel_equals_object():
    _run_both("pid", PID(PIDGains(kp=90.0, ki=25.0, kd=35.0), num_robots=N), seed=1)


def test_afc_kernel_equals_object():
    inertia = np.array([[0.16, 0.2, 0.1]] * N) * (1 + 0.1 * np.arange(N))[:, None]
    _run_both("afc", AFC(config=AFCConfig(), num_robots=N, inertia=inertia), seed=2)


AFCAIL_CONFIGS = {
    "paper_default": AFCAILConfig(),
    "rms_statistic_no_descent": AFCAILConfig(goal_statistic="rms", descent=False),
    "joint_goal": AFCAILConfig(goal_measure="joint", joint_goal=0.012, interval=0.05),
    "no_bounds": AFCAILConfig(inertia_bounds=None, phi=0.05, psi=0.01, gamma=0.2),
    "literal": AFCAILConfig.literal(phi=0.002, psi=0.001, gamma=0.0005),
    "continuous": AFCAILConfig(mode="continuous", goal=0.0012),
    "literal_bounded": AFCAILConfig(mode="literal", goal=0.0015, inertia_bounds=(0.1, 0.5)),
}


@pytest.mark.parametrize("name", sorted(AFCAIL_CONFIGS))
def test_afcail_kernel_equals_object(name):
    cfg = AFCAIL_CONFIGS[name]
    obj = AFCAIL(config=cfg, num_robots=N, initial_inertia="random", seed=3)
    state, seen_stop, seen_learn = _run_both("afcail", obj, seed=4)
    # the inputs exercise both branches of the stopping criterion
    assert seen_stop and seen_learn
    assert np.any(state[:, CK.S_UPDATES] > 0)


def test_afcail_kernel_keeps_learned_inertia():
    cfg = AFCAILConfig(keep_learned_inertia=True)
    obj = AFCAIL(config=cfg, num_robots=N)
    state, _, _ = _run_both("afcail", obj, seed=5, keep=True)
    # learned IN survived the resets: it is no longer the initial one
    assert not np.allclose(state[:, CK.S_IN : CK.S_IN + 3], cfg.initial_inertia)


def test_kernel_flags_divergence_of_learned_inertia():
    """A non-finite IN is a physics failure (STATUS_DIVERGED), as the object's
    DivergenceError."""
    cfg = CK.pack_config(PIDGains(), AFCAILConfig.literal())
    state = np.zeros((1, CK.STATE_SIZE))
    CK.reset_state(state, np.ones(1, bool), np.ones((1, 3)), np.ones(1, bool))
    state[0, CK.S_IN] = np.inf
    out = np.zeros((1, 3))
    status = np.zeros(1, dtype=np.int64)
    z = np.zeros((1, 3))
    for k in range(2):
        CK.control_batch(CK.KIND_AFCAIL, cfg, state, np.array([k * DT]), z, z, z, z, z + 0.1,
                         z, np.array([0.01]), out, status)  # fmt: skip
    assert status[0] == CK.STATUS_DIVERGED
