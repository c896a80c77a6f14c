"""AFC's optional low-pass on the measured acceleration (``accel_cutoff``, controllers/afc.py),
shared by AFC and AFCAIL: its step response against the analytic first-order one, reset and
start-up, the compiled law against the numpy oracle in a closed loop, the torque noise it
removes against the filter's noise bandwidth, and the validation of the cut-off."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import oracle_controllers as oracle
import pytest

import rrr3_gym  # noqa: F401  (registers the ids)
from controllers import AFC, AFCAIL, AFCAILConfig, AFCConfig
from rrr3_gym.closed_loop import run_closed_loop
from rrr3_gym.errors import InvalidParameterError

Z = np.zeros(3)
IN = np.array([0.16, 0.2, 0.3])


def _objects(cutoff, num_robots=None):
    """AFC and AFCAIL with the filter; AFCAIL with a goal it always meets (IN stays put)."""
    return [
        AFC(config=AFCConfig(inertia=tuple(IN), accel_cutoff=cutoff), num_robots=num_robots),
        AFCAIL(
            config=AFCAILConfig(initial_inertia=tuple(IN), accel_cutoff=cutoff),
            num_robots=num_robots,
        ),
    ]


@pytest.mark.parametrize("cutoff, dt", [(50.0, 1e-3), (7.0, 4e-3), (400.0, 1e-3)])
def test_step_response_is_the_analytic_first_order_one(cutoff, dt):
    """theta_ddot = 0 at the first sample (which initialises the filter), 1 from then on:
    y_k = 1 - exp(-2 pi f_c k dt), the continuous first-order step response at t_k; with zero
    tracking error and no applied torque the torque is -IN y_k."""
    k = np.arange(60)
    want = -np.expm1(-2.0 * math.pi * cutoff * k * dt)  # independent of the recursion
    for obj in _objects(cutoff):
        got, torque = [], []
        for j in k:
            acc = Z if j == 0 else np.ones(3)
            torque.append(obj(j * dt, Z, Z, acc, Z, Z, Z, Z, position_error=0.0))
            got.append(obj.diagnostics()["filtered_acceleration"][0])
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)
        np.testing.assert_allclose(torque, -want[:, None] * IN, rtol=0, atol=1e-13)


def test_first_sample_after_a_reset_initialises_the_filter():
    """No start-up transient: the first sample after a reset passes unfiltered; a reset of
    some robots restarts only their filters."""
    for obj in _objects(20.0, num_robots=2):
        acc = np.full((2, 3), 3.0)
        obj(0.0, Z, Z, acc, Z, Z, Z, Z, position_error=np.zeros(2))
        np.testing.assert_array_equal(obj.diagnostics()["filtered_acceleration"], acc)
        obj(1e-3, Z, Z, acc + 1.0, Z, Z, Z, Z, position_error=np.zeros(2))  # filtered: < 4
        obj.reset(np.array([True, False]))
        obj(np.array([0.0, 2e-3]), Z, Z, acc - 5.0, Z, Z, Z, Z, position_error=np.zeros(2))
        y = obj.diagnostics()["filtered_acceleration"]
        np.testing.assert_array_equal(y[0], [-2.0] * 3)  # re-initialised: the raw sample
        a = -math.expm1(-2 * math.pi * 20.0 * 1e-3)
        y1 = 3.0 + a * (4.0 - 3.0)  # robot 1 kept its filter: its second and third samples
        y1 = y1 + a * (-2.0 - y1)
        np.testing.assert_allclose(y[1], [y1] * 3, rtol=0, atol=1e-14)


def test_filter_off_uses_the_raw_acceleration():
    for obj in _objects(None):
        obj(0.0, Z, Z, Z, Z, Z, Z, Z, position_error=0.0)
        acc = np.array([1.0, -2.0, 3.0])
        tau = obj(1e-3, Z, Z, acc, Z + 0.5, Z, Z, Z, position_error=0.0)
        np.testing.assert_array_equal(obj.diagnostics()["filtered_acceleration"], acc)
        np.testing.assert_array_equal(tau, 0.5 - IN * acc)


CLOSED_LOOP_ATOL = {"theta": 1e-13, "tau": 1e-10}
"""The compiled law (y + alpha (x - y), alpha from expm1) and the oracle (p y + (1 - p) x, p
from exp) round differently, by ~1e-16 relative per sample; the closed loop carries those
differences on. Measured over the 1 s run: |d theta| <= 3e-17 rad, |d tau| <= 8e-14 Nm (of
start-up torques up to 270 Nm, a few ulps); the tolerances leave > 1000x margin and are far
below the effect of the filter itself (55-70 Nm at the start-up, asserted below)."""


@pytest.mark.parametrize("kind", ["afc", "afcail"])
def test_compiled_law_equals_the_oracle_in_a_closed_loop(kind):
    def make(module, cutoff):
        if kind == "afc":
            return module.AFC(config=AFCConfig(accel_cutoff=cutoff))
        return module.AFCAIL(config=AFCAILConfig(accel_cutoff=cutoff))

    runs = [run_closed_loop(None, make(m, 50.0), duration=1.0) for m in (__import__("controllers"), oracle)]  # fmt: skip
    got, want = runs
    for key, atol in CLOSED_LOOP_ATOL.items():
        np.testing.assert_allclose(got[key], want[key], rtol=0, atol=atol, err_msg=key)
    np.testing.assert_allclose(got["IN"], want["IN"], rtol=0, atol=1e-12)
    # the filter is in use: the unfiltered run differs far beyond those tolerances
    raw = run_closed_loop(None, make(__import__("controllers"), None), duration=1.0)
    assert np.max(np.abs(raw["tau"] - got["tau"])) > 10.0


def test_torque_noise_falls_by_the_noise_bandwidth():
    """White noise of sigma on theta_ddot in an object-API loop: the torque of the filtered AFC
    carries IN y, y the filtered noise, whose variance is sigma^2 alpha / (2 - alpha) =
    sigma^2 tanh(pi f_c dt) (equivalent noise bandwidth tanh(pi f_c dt) / (2 dt) ~ pi f_c / 2
    of the f_s / 2 = 1 / (2 dt) the raw noise fills). Robots 0..R-1 get the noisy
    measurement, robots R..2R-1 the same one without noise; the applied torque fed back is
    the same for both, so the torque noise is the law's response alone, not the plant's."""
    dt, cutoff, sigma, steps, r = 1e-3, 50.0, 5.0, 2000, 40
    rng = np.random.default_rng(0)
    t = np.arange(steps) * dt
    # a smooth measurement (as the controller would see along a path) plus the noise
    wave = np.stack([np.sin(2 * np.pi * 0.5 * t + q) for q in (0.0, 1.0, 2.0)], axis=1)
    noise = rng.normal(0.0, sigma, (steps, r, 3))
    tau_applied = 10.0 * np.roll(wave, 7, axis=0)
    theta_d = 0.01 * wave

    def torque_noise(cutoff):
        afc = AFC(config=AFCConfig(inertia=tuple(IN), accel_cutoff=cutoff), num_robots=2 * r)
        out = []
        for k in range(steps):
            acc = np.concatenate([wave[k] + noise[k], np.broadcast_to(wave[k], (r, 3))])
            tau = afc(t[k], Z, Z, acc, tau_applied[k], theta_d[k], Z, Z)
            out.append(tau[:r] - tau[r:])
        return np.std(np.array(out)[100:], axis=(0, 1))  # after the filter's start-up

    raw, filtered = torque_noise(None), torque_noise(cutoff)
    np.testing.assert_allclose(raw, IN * sigma, rtol=0.01)  # the unfiltered noise: IN sigma
    predicted = math.sqrt(math.tanh(math.pi * cutoff * dt))  # 0.395 at 50 Hz, 1 ms
    # 76000 samples a joint, correlated over (1 + p) / (1 - p) = 6.4 samples: the std ratio
    # has a sampling error of ~0.4 %; 2 % tolerance (pi f_c dt = 0.157 would give 0.396)
    np.testing.assert_allclose(filtered / raw, predicted, rtol=0.02)


@pytest.mark.parametrize("bad", [0, 0.0, -10.0, math.nan, math.inf, -math.inf, "50", True])
@pytest.mark.parametrize("cls", [AFCConfig, AFCAILConfig])
def test_invalid_cutoff_is_refused(cls, bad):
    with pytest.raises(InvalidParameterError, match="accel_cutoff"):
        cls(accel_cutoff=bad)


@pytest.mark.parametrize("env_id, key", [("RRR3TrackAFC-v0", "afc_config"),
                                         ("RRR3TrackAFCAIL-v0", "afcail_config")])  # fmt: skip
def test_env_refuses_an_invalid_cutoff(env_id, key):
    with pytest.raises(InvalidParameterError, match="accel_cutoff"):
        gym.make(env_id, **{key: {"accel_cutoff": -1.0}})


def test_cutoff_above_nyquist_of_the_step_is_refused():
    """At a step of 4 ms the Nyquist frequency is 125 Hz: 100 Hz runs, 200 Hz is refused
    at the first step where dt is known, and the refused sample changes nothing."""
    for cutoff, ok in ((100.0, True), (200.0, False)):
        for obj in _objects(cutoff):
            obj(0.0, Z, Z, Z, Z, Z, Z, Z, position_error=0.0)  # dt = 0: nothing to check
            state = obj._state.copy()
            if ok:
                obj(4e-3, Z, Z, Z, Z, Z, Z, Z, position_error=0.0)
                continue
            with pytest.raises(InvalidParameterError, match="accel_cutoff.*Nyquist.*125 Hz"):
                obj(4e-3, Z, Z, Z, Z, Z, Z, Z, position_error=0.0)
            np.testing.assert_array_equal(obj._state, state)
            obj(1e-3, Z, Z, Z, Z, Z, Z, Z, position_error=0.0)  # the same robot at 1 ms: fine


@pytest.mark.parametrize("env_id, key", [("RRR3TrackAFC-v0", "afc_config"),
                                         ("RRR3TrackAFCAIL-v0", "afcail_config")])  # fmt: skip
def test_env_and_closed_loop_refuse_a_cutoff_above_nyquist_of_their_step(env_id, key):
    """The env's laws run at its physics step: dt = 4 ms puts Nyquist at 125 Hz, so 200 Hz
    is refused when the env (or run_closed_loop) is made, 100 Hz is accepted."""
    gym.make(env_id, dt=4e-3, frame_skip=1, **{key: {"accel_cutoff": 100.0}}).reset(seed=0)
    with pytest.raises(InvalidParameterError, match="accel_cutoff.*Nyquist.*125 Hz"):
        gym.make(env_id, dt=4e-3, frame_skip=1, **{key: {"accel_cutoff": 200.0}})
    law = _objects(200.0)[0 if key == "afc_config" else 1]
    with pytest.raises(InvalidParameterError, match="accel_cutoff.*Nyquist.*125 Hz"):
        run_closed_loop(None, law, duration=0.02, dt=4e-3)
