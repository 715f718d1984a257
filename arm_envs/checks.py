"""The argument checks every module of arm-envs shares: one place for what "a positive number" or
"real numbers of shape (3,)" means, and for how a refusal reads.

Every check returns the value in its checked form (a float, an int, a bool, a float64 array, ...)
or raises TypeError / ValueError with a message that names the argument, says what was expected
and shows what was given (shortened by `describe` when its repr is long)::

    tol must be a positive finite number, got 0.0
    q must have shape (7,), got shape (6,)
    target must be a position (x, y, z) in metres with finite entries, got [0.5, 0.0, nan]

What counts as a number, once for all:

- a *real number* is a Python or numpy int or float (any `numbers.Real`) and never a bool
  (`True` is an int to Python, but no one means 1 by it); a Python int beyond float64's range
  (10**400) is a number that is not finite;
- a *real array* is anything numpy turns into an array of ints or floats: strings, bools,
  complex numbers, arbitrary objects and ragged nesting are refused rather than converted
  (numpy alone would turn "1.5" into 1.5, True into 1.0 and drop an imaginary part).

Numbers are finite unless a check says otherwise. The scalar checks raise ValueError by default,
also for a value of the wrong type (as the envs' and the IK's checks always have); `type_error`
makes that a TypeError where a caller documents one.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable, Mapping
from numbers import Integral, Real
from typing import Any, TypeVar

import mujoco
import numpy as np
from numpy.typing import ArrayLike, DTypeLike

__all__ = [
    "boolean",
    "describe",
    "finite_array",
    "instance",
    "integer",
    "is_real",
    "known",
    "non_negative_number",
    "one_of",
    "option_keys",
    "positive_number",
    "real_array",
    "real_number",
]

T = TypeVar("T")

_FLOAT64 = np.dtype(np.float64)  # (numpy's one float64 dtype: `is` is the cheap test)
#: Reprs longer than this are shortened in messages (a 10**400 or a large array stays readable).
DESCRIBE_LIMIT = 120


def describe(value: object, limit: int = DESCRIBE_LIMIT) -> str:
    """repr(value), shortened to about `limit` characters for an error message."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[: limit - 20]}...{text[-15:]}"


def _refuse(error: type[Exception], name: str, expected: str, given: str) -> Exception:
    return error(f"{name} must be {expected}, got {given}")


# ------------------------------------------------------------------------------ scalars
def is_real(value: object) -> bool:
    """Whether `value` is a real number: a Python or numpy int or float (a `numbers.Real`), not
    a bool (numpy's bool is not a `numbers.Real` either)."""
    # `type(...) is` first: the numbers.Real ABC check costs ~0.4 us.
    return (
        type(value) is float
        or type(value) is int
        or (isinstance(value, Real) and not isinstance(value, bool))
    )


def _bound_phrase(
    noun: str, low: float | None, high: float | None, low_open: bool, high_open: bool
) -> str:
    """ "a number in (0, 1]", "an integer >= 1", ...: what a bounded number must be."""
    if low is not None and high is not None:
        return f"{noun} in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    if low is not None:
        return f"{noun} {'>' if low_open else '>='} {low:g}"
    if high is not None:
        return f"{noun} {'<' if high_open else '<='} {high:g}"
    return noun


def real_number(
    name: str,
    value: object,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    expected: str | None = None,
    type_error: type[Exception] = ValueError,
) -> float:
    """`value` as a finite float within [low, high] (either end open, either omitted).

    Raises `type_error` (ValueError unless given) when `value` is not a real number (see the
    module docstring) and ValueError when it is not finite or out of bounds, both as
    "{name} must be {expected}, got {value!r}"; `expected` defaults to "a finite number",
    "a number in (0, 1]", "a number >= 0", ... from the bounds.
    """
    if is_real(value):
        try:
            number = float(value)  # type: ignore[arg-type]
        except OverflowError:  # a Python int beyond float64
            number = math.inf
        if (
            math.isfinite(number)
            and (low is None or (number > low if low_open else number >= low))
            and (high is None or (number < high if high_open else number <= high))
        ):
            return number
        error: type[Exception] = ValueError
    else:
        error = type_error
    if expected is None:
        noun = "a finite number" if low is None and high is None else "a number"
        expected = _bound_phrase(noun, low, high, low_open, high_open)
    raise _refuse(error, name, expected, describe(value))


def positive_number(
    name: str,
    value: object,
    *,
    high: float | None = None,
    expected: str = "a positive number",
    type_error: type[Exception] = ValueError,
) -> float:
    """`value` as a finite float > 0 (and <= `high`): `real_number` with low=0, open."""
    # The common case first (an option validated per call: see arm_envs.ik.IKOptions).
    if type(value) is float and 0.0 < value < math.inf and (high is None or value <= high):
        return value
    return real_number(
        name, value, low=0.0, low_open=True, high=high, expected=expected, type_error=type_error
    )


def non_negative_number(
    name: str,
    value: object,
    *,
    high: float | None = None,
    expected: str = "a non-negative number",
    type_error: type[Exception] = ValueError,
) -> float:
    """`value` as a finite float >= 0 (and <= `high`): `real_number` with low=0."""
    if type(value) is float and 0.0 <= value < math.inf and (high is None or value <= high):
        return value
    return real_number(name, value, low=0.0, high=high, expected=expected, type_error=type_error)


def integer(
    name: str,
    value: object,
    *,
    low: int | None = None,
    high: int | None = None,
    expected: str | None = None,
    type_error: type[Exception] = ValueError,
) -> int:
    """`value` as an int within [low, high] (either omitted): a Python or numpy integer (a
    `numbers.Integral`), not a bool, and not a float with an integral value (2.0).

    Raises `type_error` (ValueError unless given) for a non-integer and ValueError out of
    bounds, as "{name} must be {expected}, got {value!r}"; `expected` defaults to "an integer",
    "an integer >= 1", "an integer in [1, 10000]", ... from the bounds.
    """
    if type(value) is int or (isinstance(value, Integral) and not isinstance(value, bool)):
        number = int(value)
        if (low is None or number >= low) and (high is None or number <= high):
            return number
        error: type[Exception] = ValueError
    else:
        error = type_error
    if expected is None:
        expected = _bound_phrase("an integer", low, high, False, False)
    raise _refuse(error, name, expected, describe(value))


def boolean(name: str, value: object) -> bool:
    """`value` as a bool: True or False (Python's or numpy's), else a TypeError naming `name`
    (1, "yes" and None are not booleans)."""
    if value is True or value is False:
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    raise TypeError(f"{name} must be True or False, got {describe(value)}")


def _member(value: object, choices: Collection[Any]) -> bool:
    """`value in choices`, False where the comparison itself fails (an array, an unhashable
    value against a set)."""
    try:
        return bool(value in choices)
    except (TypeError, ValueError):
        return False


def _shown(choices: Collection[Any]) -> list[Any] | tuple[Any, ...]:
    return choices if isinstance(choices, (list, tuple)) else list(choices)


def one_of(name: str, value: T, choices: Collection[Any]) -> T:
    """`value` if it is one of `choices` (by equality), else a ValueError
    "{name} must be one of {choices}, got {value!r}" (a list or tuple shown as given)."""
    if _member(value, choices):
        return value
    raise ValueError(f"{name} must be one of {_shown(choices)!r}, got {describe(value)}")


def known(name: str, value: T, choices: Collection[Any]) -> T:
    """`value` if it is one of `choices`, else a ValueError
    "unknown {name} {value!r}; valid: [...]" (a name chosen from a registry: a control mode, a
    policy, a reward type)."""
    if _member(value, choices):
        return value
    raise ValueError(f"unknown {name} {describe(value)}; valid: {list(choices)}")


def instance(name: str, value: T, types: type | tuple[type, ...], expected: str) -> T:
    """`value` if it is an instance of `types`, else a TypeError
    "{name} must be {expected}, got {type(value).__name__}"."""
    if isinstance(value, types):
        return value
    raise TypeError(f"{name} must be {expected}, got {type(value).__name__}")


def option_keys(
    options: Mapping[str, Any] | None,
    valid: Iterable[str],
    name: str = "options",
    unknown_label: str = "reset option(s)",
    context: str = "",
) -> dict[str, Any]:
    """`options` (a dict named `name`; None: {}) itself, or an error naming the unknown keys (as
    `unknown_label`, then `context`) and the valid ones:

        TypeError  "options must be a dict or None, got list"
                   "{name} must be a dict with keys from [...], got list" (another `name`)
        ValueError "unknown reset option(s) ['x']; valid: ['target', 'qpos']"

    Unknown keys are listed sorted by their text (a key that is not a str by its repr), so
    keys of mixed types sort too.
    """
    valid = tuple(valid)
    if options is None:
        return {}
    if not isinstance(options, dict):
        expected = "a dict or None" if name == "options" else f"a dict with keys from {list(valid)}"
        raise TypeError(f"{name} must be {expected}, got {type(options).__name__}")
    unknown = sorted(
        (repr(key) if not isinstance(key, str) else key) for key in options if key not in valid
    )
    if unknown:
        raise ValueError(f"unknown {unknown_label} {unknown}{context}; valid: {list(valid)}")
    return options


# ------------------------------------------------------------------------------- arrays
def _shape_text(shape: tuple[int, ...]) -> str:
    """(3,) as "(3,)", (-1, 3) as "(N, 3)": -1 stands for any length."""
    dims = ", ".join("N" if size == -1 else str(size) for size in shape)
    return f"({dims},)" if len(shape) == 1 else f"({dims})"


def _fits(actual: tuple[int, ...], shape: tuple[int, ...]) -> bool:
    return actual == shape or (
        len(actual) == len(shape)
        and all(size in (-1, got) for size, got in zip(shape, actual, strict=True))
    )


def _all_finite(array: np.ndarray) -> bool:
    # x . x is finite exactly when every entry is finite and below ~1e154 in magnitude: with
    # MuJoCo's dot (no floating-point warnings) a test at a third of isfinite().all()'s cost,
    # which then decides only where that one fails.
    if array.ndim == 1 and array.dtype is _FLOAT64 and math.isfinite(mujoco.mju_dot(array, array)):
        return True
    return bool(np.isfinite(array).all())


def _holds_bool(value: object) -> bool:
    """Whether a (nested) list or tuple holds a bool anywhere."""
    if isinstance(value, (bool, np.bool_)):
        return True
    if isinstance(value, (list, tuple)):
        return any(_holds_bool(item) for item in value)
    return False


def finite_array(name: str, array: np.ndarray, expected: str | None = None) -> np.ndarray:
    """`array` (a real array) if every entry is finite, else a ValueError
    "{name} must be finite, got [...]" ("{name} must be {expected} with finite entries, got
    [...]" given `expected`)."""
    if _all_finite(array):
        return array
    what = "finite" if expected is None else f"{expected} with finite entries"
    raise ValueError(f"{name} must be {what}, got {describe(array.tolist())}")


def real_array(
    name: str,
    value: ArrayLike,
    shape: tuple[int, ...] | None = None,
    *,
    ndim: Collection[int] | None = None,
    finite: bool = True,
    dtype: DTypeLike | None = np.float64,
    copy: bool = False,
    expected: str = "real numbers",
    restate: bool = False,
) -> np.ndarray:
    """`value` as an array of real numbers, checked in this order:

    1. real numbers (see the module docstring): strings, bools, complex numbers, objects that
       are not numbers refused with a TypeError "{name} must be {expected}, got ..."; ragged
       nesting with a ValueError "{name} must be a regular array of numbers, got ...";
    2. `shape` (a tuple, -1 for any length; None: any), else a ValueError "{name} must have
       shape (3,), got shape (2,)"; `ndim` (the numbers of dimensions allowed; None: any),
       else a ValueError "{name} must be {expected}, got shape (1, 2)";
    3. with `finite`, every entry finite, else a ValueError "{name} must be finite, got [...]"
       (a Python int beyond float64, e.g. 10**400, is not finite; without `finite` it is not
       a real array of float64 either, and refused as in 1).

    `restate` makes the shape and finiteness messages restate `expected` ("{name} must be
    {expected} with shape (3,), got shape (2,)", "... with finite entries, got [...]").

    Returns a `dtype` array (float64 by default; None keeps the input's int or float dtype).
    Unless `copy`, the result may be `value` itself or share its memory: read it, never write
    into it or keep it.
    """
    if (
        type(value) is np.ndarray
        and value.dtype is _FLOAT64
        and ndim is None
        and (dtype is np.float64 or dtype is None)
    ):
        # The common case (a controller's vector, checked on every call): no conversion and no
        # shape inference; `_all_finite`'s test inlined.
        actual = value.shape
        if shape is None or actual == shape or _fits(actual, shape):
            if finite and not (len(actual) == 1 and math.isfinite(mujoco.mju_dot(value, value))):
                finite_array(name, value, expected if restate else None)
            return value.copy() if copy else value
    try:
        array = np.asarray(value)
    except (ValueError, OverflowError) as error:  # ragged nesting
        raise ValueError(
            f"{name} must be a regular array of numbers, got {describe(value)}"
        ) from error
    fresh = array is not value  # whether the conversion made a new array
    if array.dtype.kind == "O":  # Python ints beyond int64, numbers mixed with None, objects
        # (numpy's float conversion would take "1.0" or True among them: only real numbers may,
        # and None, which becomes NaN and is refused as not finite)
        if not all(item is None or is_real(item) for item in array.ravel().tolist()):
            raise _refuse(TypeError, name, expected, describe(value))
        try:
            array = np.asarray(value, dtype=np.float64)
        except OverflowError as error:  # a Python int beyond float64
            if not finite:
                raise _refuse(TypeError, name, expected, describe(value)) from error
            what = "finite" if not restate else f"{expected} with finite entries"
            raise ValueError(f"{name} must be {what}, got {describe(value)}") from error
        except (TypeError, ValueError) as error:
            raise _refuse(TypeError, name, expected, describe(value)) from error
        fresh = True
    if array.dtype.kind not in "fiu":  # float, signed or unsigned int
        raise _refuse(TypeError, name, expected, f"dtype {array.dtype} ({describe(value)})")
    if fresh and isinstance(value, (list, tuple)) and _holds_bool(value):
        # numpy makes [True, 2, 3] an int array: the bool is only visible in the list
        raise _refuse(TypeError, name, expected, describe(value))
    if dtype is not None and array.dtype != dtype:
        array = array.astype(dtype)
        fresh = True
    if shape is not None and not _fits(array.shape, shape):
        what = f"have shape {_shape_text(shape)}"
        if restate:
            what = f"be {expected} with shape {_shape_text(shape)}"
        raise ValueError(f"{name} must {what}, got shape {array.shape}")
    if ndim is not None and array.ndim not in ndim:
        raise ValueError(f"{name} must be {expected}, got shape {array.shape}")
    if finite:
        finite_array(name, array, expected if restate else None)
    return array.copy() if copy and not fresh else array
