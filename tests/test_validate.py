"""The one input-validation policy (``rrr3_gym._validate``): each helper accepts what it
documents, refuses the rest with the error class asked for, naming the argument and the
expectation."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from rrr3_gym import RRR3Params
from rrr3_gym._validate import (
    as_batch,
    broadcast_batches,
    check_bool,
    check_int,
    check_seed,
    is_int,
    is_real,
    triple_batches,
)
from rrr3_gym.errors import InvalidInputError, InvalidParameterError
from rrr3_gym.params import check_params

NOT_NUMBERS = (True, False, np.bool_(True), "1", None, [1.0], 1j, np.complex128(1.0))


@pytest.mark.parametrize("value", (0, -3, 2.5, np.float32(1.5), np.int8(4), Fraction(1, 3),
                                   float("nan"), float("inf")))  # fmt: skip
def test_is_real_accepts_real_numbers_of_every_kind(value):
    assert is_real(value)


@pytest.mark.parametrize("value", NOT_NUMBERS)
def test_is_real_refuses_bools_and_non_reals(value):
    assert not is_real(value)


def test_is_int_accepts_python_and_numpy_integers_only():
    assert all(is_int(v) for v in (0, -7, np.int64(3), np.uint8(200)))
    assert not any(is_int(v) for v in (*NOT_NUMBERS, 1.0, np.float64(2.0), Fraction(2, 1)))


def test_check_int_returns_a_python_int_within_the_bounds():
    out = check_int("n", np.int32(5), 1, 5)
    assert out == 5 and type(out) is int
    assert check_int("n", -4) == -4  # no bounds


@pytest.mark.parametrize(
    ("value", "lo", "hi", "expected"),
    [(0, 1, None, "n must be an int >= 1, got 0"), (6, 1, 5, "n must be an int in [1, 5], got 6"),
     (True, 0, None, "n must be an int >= 0, got True"), (2.0, None, None, "n must be an int, got 2.0")],
)  # fmt: skip
def test_check_int_names_the_argument_and_the_range(value, lo, hi, expected):
    with pytest.raises(InvalidInputError) as info:
        check_int("n", value, lo, hi)
    assert str(info.value) == expected
    with pytest.raises(InvalidParameterError, match=r"^n must be an int.* \(steps\), got"):
        check_int("n", value, lo, hi, error=InvalidParameterError, what=" (steps)")


def test_check_bool_accepts_flags_and_refuses_truthy_values():
    assert check_bool("flag", True) is True and check_bool("flag", np.bool_(False)) is False
    for value in (0, 1, 1.0, "yes", None):
        with pytest.raises(
            InvalidInputError, match=rf"^flag must be True or False, got {value!r}$"
        ):
            check_bool("flag", value)
    with pytest.raises(InvalidParameterError, match="^flag must be True or False"):
        check_bool("flag", 1, error=InvalidParameterError)


def test_check_seed_allows_none_and_non_negative_ints():
    assert check_seed("seed", None) is None and check_seed("seed", np.int64(7)) == 7
    for value in (-1, 1.5, True, "3"):
        with pytest.raises(InvalidParameterError, match=r"^seed must be None or an int >= 0"):
            check_seed("seed", value)


def test_check_params_returns_the_params_and_refuses_anything_else():
    p = RRR3Params()
    assert check_params(p) is p
    with pytest.raises(InvalidParameterError, match="p must be an RRR3Params, got dict"):
        check_params({})


def test_as_batch_flattens_the_leading_shape_and_checks_the_tail():
    arr, batch = as_batch("theta", np.arange(12.0).reshape(2, 2, 3), (3,))
    assert batch == (2, 2) and arr.shape == (4, 3) and arr[3, 2] == 11.0
    arr, batch = as_batch("theta", [1, 2, 3], (3,))
    assert batch == () and arr.dtype == np.float64 and arr.tolist() == [[1.0, 2.0, 3.0]]
    cases = [([1.0, 2.0], r"theta must have shape \(\.\.\., 3\), got shape \(2,\)"),
             ([1.0, np.nan, 0.0], "theta must be finite"),
             ([1j, 0, 0], "theta must be a real float array"),
             (["a", "b", "c"], "theta must be a float array of shape")]  # fmt: skip
    for value, message in cases:
        with pytest.raises(InvalidInputError, match=message):
            as_batch("theta", value, (3,))


def test_broadcast_batches_and_triple_batches_share_one_batch_shape():
    (a, b), batch = triple_batches(theta=np.zeros((4, 3)), pose=[1.0, 2.0, 3.0])
    assert batch == (4,) and a.shape == b.shape == (4, 3) and b[3].tolist() == [1.0, 2.0, 3.0]
    named = {"x": as_batch("x", np.zeros((2, 3)), (3,)), "y": as_batch("y", np.zeros((5, 3)), (3,))}
    with pytest.raises(
        InvalidInputError, match=r"batch shapes do not broadcast \(x: \(2,\), y: \(5,\)\)"
    ):
        broadcast_batches(named, [(3,), (3,)])
