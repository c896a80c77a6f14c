"""Tests for rrr3_gym.disturbances: values, shapes, sampling, registry, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rrr3_gym import disturbances as D
from rrr3_gym.errors import InvalidInputError

T = np.linspace(0.0, 10.0, 101)


def test_paper_is_15_sin_t_on_each_joint():
    # Section 4: tau_h(1,2,3) = 15 sin t Nm
    out = D.make_disturbance("paper")(T)
    assert out.shape == (101, 3)
    np.testing.assert_allclose(out, np.repeat(15.0 * np.sin(T)[:, None], 3, axis=1), atol=1e-12)
    assert D.make_disturbance("paper") is D.PAPER


def test_scalar_time_gives_3_and_array_time_gives_leading_shape():
    for name in D.NAMES:
        d = D.make_disturbance(name).sample(np.random.default_rng(0))
        assert d(1.3).shape == (3,), name
        assert d(1.3).dtype == np.float64
        assert d(np.zeros((2, 5))).shape == (2, 5, 3), name
        # array evaluation agrees with scalar evaluation
        np.testing.assert_array_equal(d(np.array([0.4, 7.0]))[1], d(7.0))


def test_harmonic_per_joint_parameters():
    d = D.Harmonic(
        [1.0, 2.0, 3.0], frequency=[1.0, 2.0, 3.0], phase=[0.0, 0.5, 1.0], offset=[0, 1, -1]
    )
    t = 0.7
    expected = [math.sin(0.7), 1 + 2 * math.sin(1.4 + 0.5), -1 + 3 * math.sin(2.1 + 1.0)]
    np.testing.assert_allclose(d(t), expected, rtol=1e-14)


def test_step_switches_at_time_inclusive():
    d = D.Step(2.0, [1.0, 2.0, 3.0], -4.0)
    np.testing.assert_array_equal(d(1.999), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(d(2.0), [-4.0, -4.0, -4.0])


def test_zero_and_sum_and_plus():
    h1, h2 = D.Harmonic(2.0, 1.0), D.Step(1.0, 0.0, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(D.Zero()(T), np.zeros((101, 3)))
    s = h1 + h2
    assert isinstance(s, D.Sum)
    np.testing.assert_allclose(s(T), h1(T) + h2(T))
    # nested sums flatten; builtin sum() works from 0
    assert len((s + D.Zero()).terms) == 3
    np.testing.assert_allclose(sum([h1, h2])(T), s(T))
    # names are resolved inside Sum
    np.testing.assert_allclose(D.Sum("paper", h2)(T), D.PAPER(T) + h2(T))


def test_retrigger_is_the_documented_signal():
    """The module docstring's ``"retrigger"``: ``15 sin t`` before 5 s (one period of the
    paper's path), ``30 sin t + 5`` from then on, written out here in numbers (not through
    the module's constants, which must then say the same)."""
    d = D.make_disturbance("retrigger")
    t = np.array([0.0, 1.0, 4.9, 4.999, 5.0, 5.001, 6.0, 9.5])
    want = np.where(t < 5.0, 15.0 * np.sin(t), 30.0 * np.sin(t) + 5.0)
    np.testing.assert_allclose(d(t), np.repeat(want[:, None], 3, axis=1), rtol=0, atol=1e-12)
    for k, tk in enumerate(t):  # a scalar time gives the same (3,) as the batch's row
        np.testing.assert_allclose(d(tk), np.full(3, want[k]), rtol=0, atol=1e-12)
    assert (D.RETRIGGER_TIME, D.RETRIGGER_AMPLITUDE, D.RETRIGGER_OFFSET) == (5.0, 30.0, 5.0)


def test_callable_wrapper_and_validation():
    d = D.make_disturbance(lambda t: [t, 2 * t, 3 * t])
    assert isinstance(d, D.CallableDisturbance)
    np.testing.assert_allclose(d(np.array([1.0, 2.0])), [[1, 2, 3], [2, 4, 6]])
    with pytest.raises(
        InvalidInputError, match=r"disturbance: callable .* returned shape \(\) at t=0.0"
    ):
        D.make_disturbance(lambda t: 15.0 * math.sin(t))
    with pytest.raises(InvalidInputError, match="non-finite"):
        D.make_disturbance(lambda t: [0.0, np.nan, 0.0])
    # a wrong value later in the episode is caught too
    late = D.make_disturbance(lambda t: [0.0, 0.0, 0.0] if t < 1 else [0.0, 0.0])
    with pytest.raises(InvalidInputError, match=r"shape \(2,\) at t=2.0"):
        late(2.0)


def test_unknown_name_lists_accepted_names():
    with pytest.raises(
        InvalidInputError, match=r"unknown disturbance name 'papr'.*'paper'.*'retrigger'"
    ):
        D.make_disturbance("papr")
    with pytest.raises(ValueError, match="heldout_fast"):
        D.make_disturbance("PAPER")
    with pytest.raises(TypeError, match="disturbance must be None, a name"):
        D.make_disturbance(15.0)
    assert isinstance(D.make_disturbance(None), D.Zero)
    assert isinstance(D.make_disturbance("none"), D.Zero)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (
            {"amplitude": [1.0, 2.0]},
            r"amplitude must be a number or \(3,\) per-joint values \[Nm\], got shape \(2,\)",
        ),
        ({"amplitude": 1.0, "frequency": np.inf}, r"frequency must be finite \[rad/s\]"),
        ({"amplitude": "big"}, "amplitude must be a number"),
        ({"amplitude": True}, "amplitude must be a number"),
    ],
)
def test_harmonic_bad_values(kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        D.Harmonic(**kwargs)


def test_step_and_range_bad_values():
    with pytest.raises(InvalidInputError, match=r"time must be a real number \[s\]"):
        D.Step("soon", 0.0, 1.0)
    with pytest.raises(
        InvalidInputError, match=r"amplitude must satisfy lo <= hi \[Nm\], got \(3.0, 1.0\)"
    ):
        D.HarmonicRange(amplitude=(3.0, 1.0))
    with pytest.raises(InvalidInputError, match="phase must be a number or a"):
        D.HarmonicRange(phase=(0.0, 1.0, 2.0))
    with pytest.raises(InvalidInputError, match="per_joint must be True or False"):
        D.HarmonicRange(per_joint=1)
    with pytest.raises(InvalidInputError, match="weights must be 2 non-negative"):
        D.OneOf("paper", "none", weights=[1.0, -1.0])


def test_concrete_sample_returns_self_and_checks_rng():
    rng = np.random.default_rng(0)
    for d in (
        D.PAPER,
        D.Zero(),
        D.Step(1, 0, 1),
        D.PAPER + D.Zero(),
        D.make_disturbance("retrigger"),
    ):
        assert not d.is_random
        assert d.sample(rng) is d
    with pytest.raises(TypeError, match="rng must be a numpy.random.Generator"):
        D.PAPER.sample(np.random.RandomState(0))


def test_harmonic_range_per_joint_draws_are_seeded_and_in_range():
    spec = D.HarmonicRange(
        amplitude=(5.0, 10.0), frequency=(0.5, 2.0), phase=(0.0, 1.0), offset=(-1.0, 1.0)
    )
    assert spec.is_random
    a = spec.sample(np.random.default_rng(42))
    b = spec.sample(np.random.default_rng(42))
    c = spec.sample(np.random.default_rng(43))
    assert isinstance(a, D.Harmonic)
    np.testing.assert_array_equal(a(T), b(T))
    assert not np.allclose(a(T), c(T))
    assert np.all((a.amplitude >= 5.0) & (a.amplitude <= 10.0))
    assert np.all((a.frequency >= 0.5) & (a.frequency <= 2.0))
    assert np.all((a.offset >= -1.0) & (a.offset <= 1.0))
    # per joint: the three joints get different draws
    assert len(set(a.amplitude.tolist())) == 3
    # fixed value given as a number
    fixed = D.HarmonicRange(amplitude=(1.0, 2.0), frequency=3.0, per_joint=True).sample(
        np.random.default_rng(0)
    )
    np.testing.assert_array_equal(fixed.frequency, [3.0, 3.0, 3.0])
    with pytest.raises(TypeError, match=r"call .sample\(rng\)"):
        spec(0.0)


def test_shared_draw_and_random_training_family():
    d = D.make_disturbance("random").sample(np.random.default_rng(7))
    out = d(T)
    np.testing.assert_array_equal(out[:, 0], out[:, 1])
    np.testing.assert_array_equal(out[:, 0], out[:, 2])
    # many draws cover the documented ranges
    rng = np.random.default_rng(0)
    draws = [D.RANDOM.sample(rng) for _ in range(200)]
    amps = np.array([h.amplitude[0] for h in draws])
    freqs = np.array([h.frequency[0] for h in draws])
    assert 0.0 <= amps.min() < 3.0 and 27.0 < amps.max() <= 30.0
    assert 0.5 <= freqs.min() < 0.65 and 1.85 < freqs.max() <= 2.0


def test_held_out_lies_outside_training_family():
    assert set(D.HELD_OUT) <= set(D.NAMES)
    assert not set(D.HELD_OUT) & {"none", "paper", "random"}
    lo, hi = D.RANDOM.frequency
    fast = D.make_disturbance("heldout_fast")
    assert np.all(fast.frequency > hi)
    phased = D.make_disturbance("heldout_phased")(T)
    assert not np.allclose(phased[:, 0], phased[:, 1])  # joints differ: not equal-on-all
    step = D.make_disturbance("heldout_step")
    np.testing.assert_array_equal(step(2.4), np.zeros(3))
    np.testing.assert_array_equal(step(2.5), [8.0, -8.0, 8.0])
    two_tone = D.make_disturbance("heldout_two_tone")
    np.testing.assert_allclose(two_tone(1.0), (10 * np.sin(1.0) + 5 * np.sin(5.0)) * np.ones(3))
    for d in D.HELD_OUT.values():
        assert not d.is_random


def test_one_of_and_random_inside_sum_and_switch():
    spec = D.OneOf(
        "paper", D.HarmonicRange(amplitude=(1.0, 2.0), frequency=1.0), weights=[0.0, 1.0]
    )
    d = spec.sample(np.random.default_rng(3))
    assert isinstance(d, D.Harmonic) and np.all(d.amplitude <= 2.0)
    s = D.Sum("paper", D.RANDOM)
    assert s.is_random
    concrete = s.sample(np.random.default_rng(1))
    assert not concrete.is_random
    sw = D.Switch(1.0, "none", D.RANDOM).sample(np.random.default_rng(1))
    np.testing.assert_array_equal(sw(0.5), np.zeros(3))
    assert not np.allclose(sw(np.linspace(1, 3, 5)), 0.0)


def test_batched_rows_match_members():
    members = [D.PAPER, D.Zero(), D.Harmonic([1.0, 2.0, 3.0], 2.0, 0.3)]
    t = np.array([1.0, 2.0, 3.0])
    b = D.Batched(members)
    expected = np.stack([d(ti) for d, ti in zip(members, t, strict=True)])
    np.testing.assert_allclose(b(t), expected, rtol=1e-14)
    assert b._harmonic is not None  # vectorized path taken
    mixed = D.Batched([D.PAPER, D.Step(1.0, 0.0, 2.0)])
    np.testing.assert_allclose(mixed(2.0), [D.PAPER(2.0), [2.0, 2.0, 2.0]])
    with pytest.raises(InvalidInputError, match=r"t must be a scalar or shape \(2,\)"):
        mixed(np.zeros(3))
    with pytest.raises(InvalidInputError, match=r"disturbances\[1\] is a random specification"):
        D.Batched(["paper", "random"])


def test_bad_time_raises():
    with pytest.raises(InvalidInputError, match="t must be finite"):
        D.PAPER(np.nan)
