"""The compiled sensor and actuator models (rrr3_gym._sensing) and the counter-based noise
(rrr3_gym._noise), against their specification written out here."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from rrr3_gym import _noise, _sensing
from rrr3_gym.errors import InvalidInputError, InvalidParameterError
from rrr3_gym.realism import Actuators, Sensors

DT = 1e-3
N = 100_000


def test_normals_have_the_specified_mean_and_std():
    for key, stream in ((0, 0), (12345, 7), (2**53 - 1, 3)):
        x = _noise.normals(key, stream, N)
        assert abs(x.mean()) < 4.0 / math.sqrt(N)
        assert abs(x.std() - 1.0) < 4.0 / math.sqrt(N)
        # the tails too: P(|x| > 2) = 0.0455 (binomial sd 6.6e-4)
        assert abs(np.mean(np.abs(x) > 2.0) - 0.0455) < 4 * 6.6e-4
    u = _uniforms(5, 1, N)
    assert u.min() > 0.0 and u.max() <= 1.0
    assert abs(u.mean() - 0.5) < 4 * math.sqrt(1 / 12) / math.sqrt(N)
    assert abs(u.std() - math.sqrt(1 / 12)) < 4 * math.sqrt(1 / 12) / math.sqrt(N)


@njit
def _uniforms(key, counter, n):
    out = np.empty(n)
    for k in range(n):
        out[k] = _noise.uniform(key, k, counter)
    return out


def test_same_key_same_draws_and_streams_are_uncorrelated():
    a, b = _noise.normals(42, 0, 1000), _noise.normals(42, 0, 1000)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, _noise.normals(43, 0, 1000))
    # a window starting later is the same sequence shifted (a function of the step, no state)
    assert np.array_equal(_noise.normals(42, 0, 500, step0=500), a[500:])
    others = [_noise.normals(42, s, N) for s in (1, 2)] + [_noise.normals(43, 0, N)]
    base = _noise.normals(42, 0, N)
    for o in others:
        assert abs(np.corrcoef(base, o)[0, 1]) < 4.0 / math.sqrt(N)
    with pytest.raises(InvalidInputError, match=r"key must be an int in \[0, 2\^53\)"):
        _noise.normals(-1, 0, 3)
    rng = np.random.default_rng(0)
    k = _noise.episode_key(rng)
    assert 0 <= k < 2**53 and k == _noise.episode_key(np.random.default_rng(0))


def _rows(sensors=None, actuators=None, key=0, tau0=(0.0, 0.0, 0.0)):
    cfg = _sensing.config_row(sensors, actuators, DT, key)
    state = np.zeros(_sensing.STATE_SIZE)
    _sensing.reset_state(cfg, state, np.asarray(tau0, dtype=float))
    return cfg, state


def _sense_run(cfg, state, signal):
    """Measured rows (T, 12) of the true rows signal (T, 12)."""
    out = np.empty_like(signal)
    for k in range(len(signal)):
        _sensing.sense(cfg, state, signal[k], out[k])
    return out


def test_sensor_noise_levels_bias_and_quantization():
    s = Sensors(encoder_noise=1e-3, rate_noise=0.05, accel_noise=2.0, accel_bias=(0.5, -1.0, 0.0))
    cfg, state = _rows(s, key=7)
    true = np.tile(
        np.array([0.3, -1.2, 2.0, 0.1, 0.0, -0.2, 5.0, -3.0, 1.0, 1.0, 2.0, 3.0]), (N, 1)
    )
    meas = _sense_run(cfg, state, true)
    err = meas - true
    bound = 4.0 / math.sqrt(N)
    for cols, sigma, bias in (
        (slice(0, 3), 1e-3, np.zeros(3)),
        (slice(3, 6), 0.05, np.zeros(3)),
        (slice(6, 9), 2.0, np.array([0.5, -1.0, 0.0])),
    ):
        e = err[:, cols]
        assert np.all(np.abs(e.mean(axis=0) - bias) < sigma * bound)
        assert np.all(np.abs(e.std(axis=0) - sigma) < sigma * bound)
    assert np.array_equal(meas[:, 9:12], true[:, 9:12])  # the torque record is exact
    # the joints' noises are independent of each other
    assert abs(np.corrcoef(err[:, 6], err[:, 7])[0, 1]) < bound
    # nor are a joint's rate and accelerometer noises (the two normals of one pair)
    assert abs(np.corrcoef(err[:, 3], err[:, 6])[0, 1]) < bound
    assert abs(np.corrcoef(err[:, 0], err[:, 1])[0, 1]) < bound
    # quantization alone: a multiple of q = 2 pi / counts, within q/2
    cfg, state = _rows(Sensors(encoder_counts=4096))
    angles = np.random.default_rng(0).uniform(-3, 3, (500, 12))
    meas = _sense_run(cfg, state, angles)[:, :3]
    q = 2 * np.pi / 4096
    np.testing.assert_allclose(meas / q, np.round(meas / q), atol=1e-6)
    assert np.abs(meas - angles[:, :3]).max() <= q / 2 * (1 + 1e-12)
    assert np.abs(meas - angles[:, :3]).max() > 0.45 * q


def test_same_key_same_measurements_whatever_the_batch_order():
    """Noise is a function of (key, step): robots sensed in any order, interleaved with
    others, give the same bits as each one alone."""
    s = Sensors(encoder_noise=1e-3, rate_noise=0.05, accel_noise=2.0, accel_bandwidth=100.0)
    true = np.random.default_rng(1).normal(size=(200, 12))
    alone = [_sense_run(*_rows(s, key=k), true) for k in (10, 11, 12)]
    rows = [_rows(s, key=k) for k in (10, 11, 12)]
    mixed = np.empty((3, 200, 12))
    for k in range(200):
        for i in (2, 0, 1):
            _sensing.sense(rows[i][0], rows[i][1], true[k], mixed[i, k])
    for i in range(3):
        assert np.array_equal(mixed[i], alone[i])
    assert not np.array_equal(alone[0], alone[1])


@pytest.mark.parametrize("d", [1, 3, 7])
def test_latency_shifts_every_signal_by_exactly_d_steps(d):
    k0, T = 10, 40
    step = np.zeros((T, 12))
    step[k0:] = np.arange(1.0, 13.0)  # a step on all 12 signals at k0
    step[:, 0:3] += 0.25  # and a nonzero start, which the sensor holds
    cfg, state = _rows(Sensors(latency=d * DT))
    meas = _sense_run(cfg, state, step)
    expect = np.concatenate([np.repeat(step[:1], d, axis=0), step[:-d]])
    assert np.array_equal(meas, expect)
    # commands: the drive outputs the initial torque until the first command arrives
    cfg, state = _rows(actuators=Actuators(latency=d * DT), tau0=(0.5, 0.0, -0.5))
    out = np.empty((T, 3))
    for k in range(T):
        _sensing.actuate(cfg, state, step[k, :3], out[k])
    expect = np.concatenate([np.repeat([[0.5, 0.0, -0.5]], d, axis=0), step[:-d, :3]])
    assert np.array_equal(out, expect)


def test_motor_lag_and_accelerometer_filter_follow_the_analytic_step_response():
    tc = 5e-3
    cfg, state = _rows(actuators=Actuators(time_constant=tc))
    out = np.empty(3)
    k = np.arange(1, 41)
    got = []
    for _ in k:
        _sensing.actuate(cfg, state, np.array([10.0, -4.0, 0.0]), out)
        got.append(out.copy())
    got = np.array(got)
    np.testing.assert_allclose(got[:, 0], 10.0 * (1.0 - np.exp(-k * DT / tc)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[:, 1], -4.0 * (1.0 - np.exp(-k * DT / tc)), rtol=0, atol=1e-12)
    f = 50.0
    cfg, state = _rows(Sensors(accel_bandwidth=f))
    signal = np.zeros((60, 12))
    signal[1:, 6] = 1.0  # a unit step after the first sample (the filter starts at 0)
    meas = _sense_run(cfg, state, signal)
    j = np.arange(60)
    np.testing.assert_allclose(meas[:, 6], 1.0 - np.exp(-2 * np.pi * f * j * DT), atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(
    limits=st.lists(st.floats(0.01, 500.0), min_size=3, max_size=3),
    tc=st.sampled_from([0.0, 1e-3, 5e-3]),
    latency=st.integers(0, 4),
    commands=st.lists(
        st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=3, max_size=3),
        min_size=1, max_size=30,
    ),
    tau0=st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3),
)  # fmt: skip
def test_applied_torque_never_exceeds_the_limit(limits, tc, latency, commands, tau0):
    a = Actuators(torque_limit=limits, time_constant=tc, latency=latency * DT)
    cfg, state = _rows(actuators=a, tau0=tau0)
    out = np.empty(3)
    for c in commands:
        _sensing.actuate(cfg, state, np.array(c), out)
        assert np.all(np.abs(out) <= np.array(limits))


def test_config_row_rejects_what_the_rings_cannot_hold():
    with pytest.raises(InvalidParameterError, match=r"Sensors.latency = 0.0015 s is not a whole"):
        _sensing.config_row(Sensors(latency=1.5e-3), None, DT)
    with pytest.raises(InvalidParameterError, match=r"Actuators.latency = 0.05 s is 50 steps"):
        _sensing.config_row(None, Actuators(latency=0.05), DT)
    with pytest.raises(InvalidInputError, match=r"key must be an int"):
        _sensing.config_row(None, None, DT, key=2**53)
    # the ideal rows pass every signal through unchanged, bitwise
    cfg, state = _rows()
    true = np.random.default_rng(2).normal(size=(50, 12))
    assert np.array_equal(_sense_run(cfg, state, true), true)
    out = np.empty(3)
    _sensing.actuate(cfg, state, true[0, :3], out)
    assert np.array_equal(out, true[0, :3])
