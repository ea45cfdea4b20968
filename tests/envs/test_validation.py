"""envs/validation.py: the scalar checks every layer calls, each accepting what it promises and
refusing the rest with the argument named and what is accepted."""

from __future__ import annotations

import math

import numpy as np
import pytest
from softrigid.envs.validation import (
    check_bool,
    check_finite_array,
    check_number,
    expected_number,
    number_problem,
)


@pytest.mark.parametrize(
    ("value", "kwargs", "result"),
    [
        (2, {}, 2.0),
        (np.float64(0.5), {"low": 0.0}, 0.5),
        (0.0, {"low": 0.0}, 0.0),  # a closed bound takes its end
        (1.0, {"low": 0.0, "high": 1.0}, 1.0),
        (np.int64(3), {"integer": True, "low": 1}, 3),
    ],
)
def test_check_number_returns_a_float_or_an_int(value, kwargs, result):
    out = check_number("x", value, **kwargs)
    assert out == result and type(out) is type(result)


@pytest.mark.parametrize(
    ("value", "kwargs", "message"),
    [
        (True, {}, "x=True is not a number; expected a finite number"),
        (np.bool_(False), {}, "is not a number"),
        ("1", {}, "x='1' is not a number"),
        (math.nan, {}, "x=nan is not finite; expected a finite number"),
        (math.inf, {"low": 0.0}, "is not finite; expected a finite number >= 0"),
        (
            0.0,
            {"low": 0.0, "low_open": True},
            "x=0.0 is out of range; expected a finite number > 0",
        ),
        (-1.0, {"low": 0.0}, "out of range; expected a finite number >= 0"),
        (2.0, {"low": 0.0, "high": 1.0}, "expected a finite number >= 0 and <= 1"),
        (1.5, {"integer": True}, "x=1.5 is not an integer; expected an integer"),
        (0, {"integer": True, "low": 1}, "x=0 is out of range; expected an integer >= 1"),
    ],
)
def test_check_number_refuses_with_the_name_the_problem_and_what_is_accepted(
    value, kwargs, message
):
    with pytest.raises(ValueError) as err:
        check_number("x", value, **kwargs)
    assert message in str(err.value)


def test_the_error_type_is_the_callers():
    class UsageError(Exception):
        pass

    with pytest.raises(UsageError, match="n=-1 is out of range"):
        check_number("n", -1, low=0, error=UsageError)
    with pytest.raises(UsageError, match="flag=1 is not a bool"):
        check_bool("flag", 1, error=UsageError)
    with pytest.raises(UsageError, match="a has shape"):
        check_finite_array("a", [1.0], (2,), error=UsageError)


def test_number_problem_and_expected_number_say_it_in_words():
    assert number_problem(1.0, 0.0) is None
    assert number_problem(True) == "not a number"
    assert number_problem(-1, 0, integer=True) == "out of range"
    assert expected_number() == "a finite number"
    assert expected_number(0.0, low_open=True) == "a finite number > 0"
    assert expected_number(1, 10, integer=True) == "an integer >= 1 and <= 10"


@pytest.mark.parametrize("value", [True, False, np.bool_(True)])
def test_check_bool_takes_bools(value):
    assert check_bool("flag", value) is bool(value)


@pytest.mark.parametrize("value", [1, 0, "yes", None, 1.0])
def test_check_bool_refuses_numbers_strings_and_none(value):
    with pytest.raises(ValueError, match=r"flag=.* is not a bool; expected True or False"):
        check_bool("flag", value)


def test_check_finite_array_converts_and_checks_the_shape():
    out = check_finite_array("q", [1, 2], (2,))
    assert out.dtype == np.float64 and out.tolist() == [1.0, 2.0]
    assert check_finite_array("q", np.zeros((2, 3))).shape == (2, 3)  # any shape when not given


@pytest.mark.parametrize(
    ("value", "shape", "message"),
    [
        ([True, False], None, "is not numeric (dtype bool)"),
        (["a"], None, "is not numeric"),
        ([1.0, 2.0], (3,), "q has shape (2,); expected (3,)"),
        # the element as a user writes it (NumPy 2's repr would say np.float64(inf))
        ([[0.0, 1.0], [math.inf, 0.0]], None, "q has a non-finite element inf at (1, 0)"),
        (math.nan, None, "q has a non-finite element nan at ()"),
    ],
)
def test_check_finite_array_refuses_and_names_the_first_bad_element(value, shape, message):
    with pytest.raises(ValueError) as err:
        check_finite_array("q", value, shape)
    assert message in str(err.value) and str(err.value)[:2] in ("q ", "q=")
