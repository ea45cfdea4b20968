"""Checks of scalar arguments (numbers, integers, bools, finite arrays), one home for every layer.

Envs, controllers, the hardware env and the command line all refuse a bad parameter the same way:
the message names the argument, says what was wrong and what is accepted (``K_P='1' is not a
number; expected a finite number >= 0``). A bool is never a number here, and a number is never a
bool (``True`` is not a torque, ``1`` is not ``True``). The command line's
:func:`softrigid.experiments.checks.check_number` raises its ``UsageError`` through ``error=``.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "check_bool",
    "check_finite_array",
    "check_number",
    "expected_number",
    "number_problem",
    "real_array",
]


def expected_number(
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    integer: bool = False,
) -> str:
    """What :func:`check_number` accepts, in words: ``"a finite number > 0"``, ``"an integer >= 1"``."""

    def shown(bound: float) -> str:  # an integer bound exactly (2**32 - 1 is not 4.29497e+09)
        return str(int(bound)) if integer and float(bound).is_integer() else f"{bound:g}"

    bounds = []
    if low is not None:
        bounds.append(f"{'>' if low_open else '>='} {shown(low)}")
    if high is not None:
        bounds.append(f"<= {shown(high)}")
    return ("an integer" if integer else "a finite number") + (
        " " + " and ".join(bounds) if bounds else ""
    )


def number_problem(
    value: Any,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    integer: bool = False,
) -> str | None:
    """None if ``value`` passes :func:`check_number`, else what is wrong with it (no name).

    NumPy scalars count as numbers (``np.float64(1.0)``, ``np.int64(2)``); bools and NumPy bools
    do not."""
    ok_type = isinstance(value, numbers.Integral if integer else numbers.Real) and not isinstance(
        value, (bool, np.bool_)
    )
    if not ok_type:
        return "not an integer" if integer else "not a number"
    if not integer and not math.isfinite(float(value)):
        return "not finite"
    below = low is not None and (value <= low if low_open else value < low)
    above = high is not None and value > high
    if below or above:
        return "out of range"
    return None


def check_number(
    name: str,
    value: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    integer: bool = False,
    error: type[Exception] = ValueError,
) -> Any:
    """``value`` as a float (an int with ``integer``) if it is a finite real number in range
    (``low <= value <= high``; ``low < value`` with ``low_open``); else ``error`` with the message
    ``"{name}={value!r} is out of range; expected a finite number >= 0"``."""
    problem = number_problem(value, low, high, low_open=low_open, integer=integer)
    if problem is not None:
        expected = expected_number(low, high, low_open=low_open, integer=integer)
        raise error(f"{name}={value!r} is {problem}; expected {expected}")
    return int(value) if integer else float(value)


def check_bool(name: str, value: Any, *, error: type[Exception] = ValueError) -> bool:
    """``value`` if it is ``True`` or ``False`` (or a NumPy bool); else ``error`` (``1``, ``"yes"``
    and ``None`` are refused: a flag spelled as a number or a string is usually a mistake)."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise error(f"{name}={value!r} is not a bool; expected True or False")


def check_finite_array(
    name: str,
    value: Any,
    shape: tuple[int, ...] | None = None,
    *,
    error: type[Exception] = ValueError,
) -> NDArray[np.float64]:
    """``value`` as a float64 array if it is numeric (no bools, no strings), finite, and of
    ``shape`` when given; else ``error`` naming ``name``, the shape or the first bad element."""
    arr = np.asarray(value)
    if arr.dtype == np.bool_ or not (
        np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)
    ):
        raise error(
            f"{name}={value!r} is not numeric (dtype {arr.dtype}); expected an array of finite "
            "floats"
        )
    arr = arr.astype(np.float64, copy=False)
    if shape is not None and arr.shape != tuple(shape):
        raise error(f"{name} has shape {arr.shape}; expected {tuple(shape)}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        i = np.unravel_index(bad[0], arr.shape) if arr.ndim else ()
        raise error(
            f"{name} has a non-finite element {float(arr[i])!r} at {tuple(int(j) for j in i)}"
        )
    return arr


def real_array(
    value: Any, ragged: Callable[[], str], not_real: Callable[[np.dtype], str]
) -> NDArray:
    """``value`` as a numpy array of real numbers (integer or float dtype, not yet converted);
    a ValueError with ``ragged()`` when its rows differ in length (numpy's own words: an
    "inhomogeneous shape"), with ``not_real(dtype)`` for bools (True is not 1 N m or 1 rad),
    complex numbers (a cast would drop the imaginary part with only a warning), text or objects.
    The messages are the caller's: an env's action and a policy's observation name different
    shapes."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(ragged()) from None
    if arr.dtype.kind not in "iuf":
        raise ValueError(not_real(arr.dtype))
    return arr
