"""arm_envs.checks: each check returns the checked value or refuses bad input with a TypeError /
ValueError whose message names the argument, says what was expected and shows what was given.

The messages written out here are those of the hand-written checks the module replaces
(arm_envs/tasks/base.py's positive_float, non_negative_float, check_option_keys; env.py's
_as_real_array; the IK's, the robot's, the trajectories' and the controllers' checks), so that
a caller switched to the module keeps its messages. The property tests (hypothesis) give every
check arbitrary values: a clear error or a valid result, never anything else.
"""

from __future__ import annotations

import math
import re
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from arm_envs import checks
from arm_envs.checks import (
    boolean,
    describe,
    finite_array,
    instance,
    integer,
    is_real,
    known,
    non_negative_number,
    one_of,
    option_keys,
    positive_number,
    real_array,
    real_number,
)


def refusal(error: type[Exception], message: str, call, *args, **kwargs) -> None:
    """`call(*args, **kwargs)` raises exactly `error` (not a subclass) with exactly `message`."""
    with pytest.raises((TypeError, ValueError)) as raised:
        call(*args, **kwargs)
    assert type(raised.value) is error, raised.value
    assert str(raised.value) == message


# ------------------------------------------------------------------------------- scalars
@pytest.mark.parametrize(
    ("value", "expected"),
    [
        (1, True),
        (1.5, True),
        (np.float32(1.5), True),
        (np.int8(3), True),
        (np.uint64(3), True),
        (Fraction(1, 3), True),
        (math.nan, True),  # a real number, not a finite one
        (10**400, True),
        (True, False),
        (np.bool_(True), False),
        ("1", False),
        (1j, False),
        (None, False),
        (np.array(1.0), False),  # a 0-d array is an array (real_array takes it)
        ([1.0], False),
    ],
)
def test_is_real(value, expected):
    assert is_real(value) is expected


def test_positive_number_accepts_and_converts():
    assert positive_number("x", 2) == 2.0 and type(positive_number("x", 2)) is float
    assert positive_number("x", np.float32(0.5)) == 0.5
    assert positive_number("x", Fraction(1, 4)) == 0.25
    assert positive_number("x", 5e-324) == 5e-324
    assert positive_number("x", 3.0, high=3.0) == 3.0
    assert non_negative_number("x", 0) == 0.0
    assert non_negative_number("x", -0.0) == 0.0


@pytest.mark.parametrize(
    "value", [0, 0.0, -1.0, math.nan, math.inf, -math.inf, 10**400, True, False, "1", None, [1.0]]
)
def test_positive_number_refuses(value):
    # tasks/base.py positive_float's message (the repr shortened only where it is long)
    refusal(
        ValueError,
        f"distance_threshold must be a positive number, got {describe(value)}",
        positive_number,
        "distance_threshold",
        value,
    )


@pytest.mark.parametrize("value", [-1e-300, -1, math.nan, math.inf, True, "0", None])
def test_non_negative_number_refuses(value):
    # tasks/base.py non_negative_float's message
    refusal(
        ValueError,
        f"hold must be a non-negative number, got {value!r}",
        non_negative_number,
        "hold",
        value,
    )


def test_real_number_bounds_and_messages():
    assert real_number("f", 1.0, low=0.0, high=1.0, low_open=True) == 1.0
    assert real_number("f", -5) == -5.0
    # track.py's unit_fraction
    refusal(
        ValueError,
        "max_joint_delta must be a number in (0, 1], got 0.0",
        real_number,
        "max_joint_delta",
        0.0,
        low=0.0,
        high=1.0,
        low_open=True,
    )
    refusal(
        ValueError,
        "f must be a number in [0, 1), got 1",
        real_number,
        "f",
        1,
        low=0,
        high=1,
        high_open=True,
    )
    refusal(ValueError, "f must be a number >= 2, got 1.5", real_number, "f", 1.5, low=2)
    refusal(ValueError, "f must be a number > 2, got 2", real_number, "f", 2, low=2, low_open=True)
    refusal(ValueError, "f must be a number <= -1, got 0", real_number, "f", 0, high=-1)
    refusal(ValueError, "f must be a finite number, got inf", real_number, "f", math.inf)
    # the classical controllers' as_duration, and a TypeError where a caller asks for one
    refusal(
        ValueError,
        "'duration' must be a positive number in [0.001, 1e+09], got 'fast'",
        real_number,
        "'duration'",
        "fast",
        low=1e-3,
        high=1e9,
        expected="a positive number in [0.001, 1e+09]",
    )
    refusal(
        TypeError,
        "duration must be a positive number of seconds, got '2'",
        real_number,
        "duration",
        "2",
        low=1e-6,
        expected="a positive number of seconds",
        type_error=TypeError,
    )
    # out of range stays a ValueError with type_error=TypeError
    refusal(
        ValueError,
        "duration must be a positive number of seconds, got 0",
        real_number,
        "duration",
        0,
        low=1e-6,
        expected="a positive number of seconds",
        type_error=TypeError,
    )


def test_integer():
    assert integer("n", np.int64(3), low=1) == 3 and type(integer("n", np.int64(3))) is int
    assert integer("n", 10**400) == 10**400
    # the IK's messages
    refusal(ValueError, "max_iters must be an integer >= 1, got 0", integer, "max_iters", 0, low=1)
    refusal(
        ValueError, "max_iters must be an integer >= 1, got 10.5", integer, "max_iters", 10.5, low=1
    )
    refusal(
        ValueError, "max_iters must be an integer >= 1, got 2.0", integer, "max_iters", 2.0, low=1
    )
    refusal(
        ValueError, "restarts must be an integer >= 0, got True", integer, "restarts", True, low=0
    )
    refusal(
        ValueError,
        "seed must be a non-negative integer, got -1",
        integer,
        "seed",
        -1,
        low=0,
        expected="a non-negative integer",
    )
    # env.py's frame_skip, and vector.py's num_threads
    refusal(
        ValueError,
        "frame_skip must be an int in [1, 10000], got 100000",
        integer,
        "frame_skip",
        100_000,
        low=1,
        high=10_000,
        expected="an int in [1, 10000]",
    )
    refusal(
        ValueError,
        "n must be an integer in [1, 1024], got '4'",
        integer,
        "n",
        "4",
        low=1,
        high=1024,
    )
    refusal(TypeError, "n must be an integer, got 1.0", integer, "n", 1.0, type_error=TypeError)


def test_boolean():
    assert boolean("safety_stop", True) is True
    assert boolean("safety_stop", np.bool_(False)) is False
    for value in (1, 0, "yes", None, np.array([True]), 1.0):
        # env.py's safety_stop, the controllers' feedforward / jacobian_dot
        refusal(
            TypeError,
            f"safety_stop must be True or False, got {value!r}",
            boolean,
            "safety_stop",
            value,
        )


def test_one_of_and_known():
    assert one_of("'orientation'", "free", ["auto", "free"]) == "free"
    refusal(
        ValueError,
        "'orientation' must be one of ['auto', 'surface', 'hold', 'free'], got 'sideways'",
        one_of,
        "'orientation'",
        "sideways",
        ["auto", "surface", "hold", "free"],
    )
    # a tuple is shown as one
    refusal(
        ValueError,
        "task.mode must be one of ('actuator forces', 'sensors'), got 'x'",
        one_of,
        "task.mode",
        "x",
        ("actuator forces", "sensors"),
    )
    # values that cannot even be compared are refused, not raised through
    refusal(ValueError, "m must be one of ['a'], got [1, 2]", one_of, "m", [1, 2], {"a"})
    with pytest.raises(ValueError, match=r"m must be one of \('a',\), got array"):
        one_of("m", np.array([1, 2]), ("a",))
    assert known("control_mode", "torque", ("torque", "joint_position")) == "torque"
    # control.py's make_control
    refusal(
        ValueError,
        "unknown control_mode 'force'; valid: ['torque', 'joint_position']",
        known,
        "control_mode",
        "force",
        ("torque", "joint_position"),
    )
    refusal(ValueError, "unknown policy 5; valid: ['ik']", known, "policy", 5, {"ik": 1})


def test_instance():
    assert instance("xml_file", "a.xml", (str, np.ndarray), "a path") == "a.xml"
    # ik.py's and robot.py's
    refusal(
        TypeError,
        "arm must be an arm_envs.robot.Arm, got str",
        instance,
        "arm",
        "iiwa",
        int,
        "an arm_envs.robot.Arm",
    )


def test_option_keys():
    # tasks/base.py check_option_keys, message for message
    assert option_keys(None, ("target", "qpos")) == {}
    given = {"target": 1}
    assert option_keys(given, ("target", "qpos")) is given
    refusal(
        TypeError,
        "options must be a dict or None, got list",
        option_keys,
        [("target", 1)],
        ("target", "qpos"),
    )
    refusal(
        ValueError,
        "unknown reset option(s) ['tagret']; valid: ['target', 'qpos']",
        option_keys,
        {"tagret": 1, "qpos": 2},
        ("target", "qpos"),
    )
    refusal(
        TypeError,
        "options['reference'] must be a dict with keys from ['start_qpos', 'goal_pos'], got str",
        option_keys,
        "x",
        ("start_qpos", "goal_pos"),
        name="options['reference']",
        unknown_label="options['reference'] key(s)",
    )
    refusal(
        ValueError,
        "unknown options['reference'] key(s) ['goal'] for reference='task'; valid: "
        "['start_qpos', 'goal_pos']",
        option_keys,
        {"goal": 1},
        ("start_qpos", "goal_pos"),
        "options['reference']",
        "options['reference'] key(s)",
        " for reference='task'",
    )
    # keys of mixed types sort by their text
    refusal(
        ValueError,
        "unknown reset option(s) ['0', 'x']; valid: ['target']",
        option_keys,
        {0: 1, "x": 2},
        ("target",),
    )


# -------------------------------------------------------------------------------- arrays
def test_real_array_accepts_and_converts():
    array = real_array("q", [1, 2, 3], (3,))
    assert array.dtype == np.float64 and array.tolist() == [1.0, 2.0, 3.0]
    ints = np.arange(3)
    assert real_array("q", ints, dtype=None) is ints  # the input's dtype kept, not copied
    floats = np.zeros(3)
    assert real_array("q", floats, (3,)) is floats  # not copied ...
    assert real_array("q", floats, (3,), copy=True) is not floats  # ... unless asked
    assert real_array("q", floats[::2], (-1,)).tolist() == [0.0, 0.0]
    assert real_array("q", [10**30, 1], (2,)).tolist() == [1e30, 1.0]  # big ints that fit
    assert real_array("q", [Fraction(1, 2)], (1,)).tolist() == [0.5]
    assert real_array("t", 0.5, ndim=(0, 1)).shape == ()
    assert real_array("x", [math.inf], finite=False).tolist() == [math.inf]
    assert real_array("x", np.zeros((0, 3)), (-1, 3)).shape == (0, 3)
    assert real_array("x", np.float32([1.5]), (1,)).dtype == np.float64


@pytest.mark.parametrize(
    ("value", "error", "message"),
    [
        ("abc", TypeError, "action must be real numbers, got dtype <U3 ('abc')"),
        ([True, False], TypeError, "action must be real numbers, got dtype bool ([True, False])"),
        ([1j, 0], TypeError, "action must be real numbers, got dtype complex128 ([1j, 0])"),
        ([{}, 1], TypeError, "action must be real numbers, got [{}, 1]"),
        (
            [[0.0], [0.0, 1.0]],
            ValueError,
            "action must be a regular array of numbers, got [[0.0], [0.0, 1.0]]",
        ),
        ([10**400] * 2, TypeError, f"action must be real numbers, got {describe([10**400] * 2)}"),
    ],
)
def test_real_array_refuses_what_env_as_real_array_refused(value, error, message):
    # env.py's _as_real_array: real numbers of any magnitude, the dtype kept, finiteness not
    # checked (the env checks it after the shape)
    refusal(error, message, real_array, "action", value, dtype=None, finite=False)


@pytest.mark.parametrize(
    ("value", "error", "message"),
    [
        (np.zeros(6), ValueError, "q must have shape (7,), got shape (6,)"),
        ([0.0] * 6, ValueError, "q must have shape (7,), got shape (6,)"),
        (
            [0, 0, 0, math.nan, 0, 0, 0],
            ValueError,
            "q must be finite, got [0.0, 0.0, 0.0, nan, 0.0, 0.0, 0.0]",
        ),
        (np.full(7, math.inf), ValueError, f"q must be finite, got {[math.inf] * 7}"),
        ([10**400] * 7, ValueError, f"q must be finite, got {describe([10**400] * 7)}"),
        ("abc", TypeError, "q must be a sequence of 7 numbers, got dtype <U3 ('abc')"),
        (None, ValueError, "q must have shape (7,), got shape ()"),
    ],
)
def test_real_array_messages_of_the_robot(value, error, message):
    refusal(error, message, real_array, "q", value, (7,), expected="a sequence of 7 numbers")


@pytest.mark.parametrize(
    ("value", "shape", "message"),
    [
        ([0.5, 0.0], (3,), "target must be a position with shape (3,), got shape (2,)"),
        (
            [0.5, 0.0, math.nan],
            (3,),
            "target must be a position with finite entries, got [0.5, 0.0, nan]",
        ),
        (
            np.zeros((4, 2)),
            (-1, 3),
            "target must be a position with shape (N, 3), got shape (4, 2)",
        ),
    ],
)
def test_real_array_restates_what_is_expected(value, shape, message):
    # the IK's style
    refusal(
        ValueError, message, real_array, "target", value, shape, expected="a position", restate=True
    )


def test_real_array_number_of_dimensions():
    refusal(
        ValueError,
        "start must be a number or a 1-D sequence of numbers, got shape (1, 2)",
        real_array,
        "start",
        [[0.0, 0.0]],
        ndim=(0, 1),
        expected="a number or a 1-D sequence of numbers",
    )


def test_finite_array():
    finite = np.zeros((2, 2))
    assert finite_array("x", finite) is finite
    refusal(
        ValueError,
        "waypoints must be finite, got [[0.0], [nan]]",
        finite_array,
        "waypoints",
        np.array([[0.0], [math.nan]]),
    )
    refusal(
        ValueError,
        "x must be a vector with finite entries, got [inf]",
        finite_array,
        "x",
        np.array([math.inf]),
        "a vector",
    )
    # 1e200 squared overflows: the fast test fails and the exact one decides
    big = np.array([1e200, -1e200])
    assert finite_array("x", big) is big


def test_messages_stay_short():
    for call in (
        lambda: real_array("q", [10**400] * 50, (50,)),
        lambda: real_array("q", ["a"] * 500),
        lambda: positive_number("tol", 10**400),
        lambda: one_of("m", "x" * 1000, ("a",)),
    ):
        with pytest.raises((TypeError, ValueError)) as raised:
            call()
        assert len(str(raised.value)) < 300, str(raised.value)
    assert describe("x" * 1000).endswith("x'")
    assert len(describe(list(range(1000)))) <= checks.DESCRIBE_LIMIT


# ---------------------------------------------------------------------- properties
#: Anything a caller might pass: numbers of every kind, strings, None, nested lists, arrays.
SCALARS = st.one_of(
    st.integers(min_value=-(10**400), max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.complex_numbers(),
    st.text(max_size=3),
    st.none(),
    st.fractions(),
    st.sampled_from([np.float32(1.5), np.int64(-3), np.bool_(True), np.uint8(7), np.float64(-0.0)]),
)
VALUES = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=4), max_leaves=12)


def names_the_argument(error: BaseException, name: str) -> bool:
    return re.match(rf"(unknown )?{re.escape(name)} ", str(error)) is not None


@settings(max_examples=400, deadline=None, derandomize=True)
@given(value=VALUES)
def test_scalar_checks_give_a_valid_number_or_a_clear_error(value):
    for call, valid in (
        (lambda: positive_number("x", value), lambda r: type(r) is float and 0 < r < math.inf),
        (lambda: non_negative_number("x", value), lambda r: type(r) is float and 0 <= r < math.inf),
        (
            lambda: real_number("x", value, low=-1, high=1, high_open=True),
            lambda r: type(r) is float and -1 <= r < 1,
        ),
        (lambda: integer("x", value, low=0, high=10), lambda r: type(r) is int and 0 <= r <= 10),
        (lambda: boolean("x", value), lambda r: type(r) is bool),
    ):
        try:
            result = call()
        except (TypeError, ValueError) as error:
            assert names_the_argument(error, "x"), error
        else:
            assert valid(result), result
            assert is_real(value) or isinstance(value, (bool, np.bool_))


@settings(max_examples=400, deadline=None, derandomize=True)
@given(value=VALUES, shape=st.sampled_from([None, (3,), (-1,), (2, 2), (-1, 2)]))
def test_real_array_gives_finite_float64_or_a_clear_error(value, shape):
    try:
        array = real_array("x", value, shape)
    except (TypeError, ValueError) as error:
        assert names_the_argument(error, "x"), error
        return
    assert array.dtype == np.float64 and np.isfinite(array).all()
    if shape is not None:
        assert array.ndim == len(shape)
        assert all(size in (-1, got) for size, got in zip(shape, array.shape, strict=True))
    # exactly numpy's conversion where it accepts, and only of numbers: never of strings,
    # bools or complex numbers alone (a bool among numbers is the number numpy makes of it, as
    # env.py's _as_real_array had it)
    np.testing.assert_array_equal(array, np.asarray(value, dtype=np.float64))
    assert np.asarray(value).dtype.kind in "fiuO"


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    options=st.one_of(
        st.none(),
        st.dictionaries(st.one_of(st.text(max_size=3), st.integers()), st.integers(), max_size=4),
        st.lists(st.integers(), max_size=2),
        st.text(max_size=2),
    )
)
def test_option_keys_gives_the_options_or_a_clear_error(options):
    valid = ("a", "b")
    try:
        result = option_keys(options, valid)
    except TypeError as error:
        assert str(error).startswith("options must be a dict or None, got ")
    except ValueError as error:
        assert str(error).startswith("unknown reset option(s) [")
        assert str(error).endswith("; valid: ['a', 'b']")
    else:
        assert result == ({} if options is None else options)
        assert set(result) <= set(valid)


def test_a_bool_among_numbers_in_a_list_is_refused():
    # numpy turns [True, 2, 3] into an int array: the bool is only visible in the list
    from arm_envs.checks import real_array

    for value in ([True, 2.0, 3.0], [[1.0, 2.0], [3.0, np.True_]], ((1, 2), (2, False))):
        with pytest.raises(TypeError, match="must be real numbers"):
            real_array("x", value, dtype=None)
    assert real_array("x", [1, 2.5, 3]).tolist() == [1.0, 2.5, 3.0]
