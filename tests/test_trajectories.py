"""Minimum-jerk references: boundary values, derivatives against finite differences, bad input."""

import numpy as np
import pytest

from arm_envs.trajectories import (
    PEAK_ACCELERATION_FACTOR,
    PEAK_VELOCITY_FACTOR,
    MinJerk,
    MinJerkPath,
    min_jerk,
    min_jerk_duration,
    min_jerk_line,
    min_jerk_profile,
)

START = np.array([0.3, -1.0, 0.5, -1.2, 0.0, 0.7, 2.0])
GOAL = np.array([-0.4, 0.2, 0.5, -0.3, 1.1, -0.6, 1.0])
T = 1.7


def test_boundary_values():
    pos, vel, acc = min_jerk(START, GOAL, T, np.array([0.0, T]))
    np.testing.assert_allclose(pos[0], START, atol=1e-15)
    np.testing.assert_allclose(pos[1], GOAL, atol=1e-15)
    np.testing.assert_allclose(vel, 0.0, atol=1e-15)
    np.testing.assert_allclose(acc, 0.0, atol=1e-12)


def test_holds_start_before_and_goal_after():
    pos, vel, acc = min_jerk(START, GOAL, T, np.array([-1.0, -1e-9, T + 1e-9, 5.0 * T]))
    np.testing.assert_array_equal(pos[:2], [START, START])
    np.testing.assert_array_equal(pos[2:], [GOAL, GOAL])
    assert not vel.any() and not acc.any()


def test_formula_and_peaks():
    s = 0.3
    pos, vel, _ = min_jerk(START, GOAL, T, s * T)
    sigma = 10 * s**3 - 15 * s**4 + 6 * s**5
    np.testing.assert_allclose(pos, START + sigma * (GOAL - START), rtol=1e-14)
    # Midpoint: halfway, at peak speed 15/8 |delta| / T.
    pos, vel, acc = min_jerk(START, GOAL, T, T / 2)
    np.testing.assert_allclose(pos, (START + GOAL) / 2, atol=1e-15)
    np.testing.assert_allclose(vel, PEAK_VELOCITY_FACTOR * (GOAL - START) / T, rtol=1e-14)
    np.testing.assert_allclose(acc, 0.0, atol=1e-12)
    times = np.linspace(0.0, T, 20001)
    _, vel, acc = min_jerk(START, GOAL, T, times)
    np.testing.assert_allclose(
        np.abs(vel).max(axis=0), PEAK_VELOCITY_FACTOR * np.abs(GOAL - START) / T, rtol=1e-6
    )
    np.testing.assert_allclose(
        np.abs(acc).max(axis=0), PEAK_ACCELERATION_FACTOR * np.abs(GOAL - START) / T**2, rtol=1e-6
    )


def test_derivatives_match_finite_differences():
    h = 1e-6
    times = np.linspace(-0.2, T + 0.2, 57)  # beyond both ends too
    pos_p, vel_p, _ = min_jerk(START, GOAL, T, times + h)
    pos_m, vel_m, _ = min_jerk(START, GOAL, T, times - h)
    _, vel, acc = min_jerk(START, GOAL, T, times)
    np.testing.assert_allclose((pos_p - pos_m) / (2 * h), vel, atol=1e-7)
    np.testing.assert_allclose((vel_p - vel_m) / (2 * h), acc, atol=1e-6)


def test_shapes_scalar_and_vector():
    pos, vel, acc = min_jerk(0.0, 2.0, 1.0, 0.5)
    assert pos.shape == vel.shape == acc.shape == ()
    assert float(pos) == pytest.approx(1.0)
    pos, _, _ = min_jerk(0.0, 2.0, 1.0, [0.0, 0.5, 1.0])
    np.testing.assert_allclose(pos, [0.0, 1.0, 2.0])
    pos, vel, acc = min_jerk(START, GOAL, T, np.linspace(0, T, 11))
    assert pos.shape == vel.shape == acc.shape == (11, 7)
    assert min_jerk(START, GOAL, T, 0.4)[0].shape == (7,)


def test_profile():
    sigma, dsigma, ddsigma = min_jerk_profile([-1.0, 0.0, 0.5, 1.0, 2.0])
    np.testing.assert_allclose(sigma, [0.0, 0.0, 0.5, 1.0, 1.0])
    np.testing.assert_allclose(dsigma, [0.0, 0.0, PEAK_VELOCITY_FACTOR, 0.0, 0.0])
    np.testing.assert_allclose(ddsigma, 0.0, atol=1e-12)


def test_line_stays_on_the_segment():
    a, b = np.array([0.5, -0.2, 0.4]), np.array([0.3, 0.4, 0.7])
    pos, vel, _ = min_jerk_line(a, b, 2.0, np.linspace(0.0, 2.0, 41))
    direction = (b - a) / np.linalg.norm(b - a)
    offsets = pos - a
    along = offsets @ direction
    np.testing.assert_allclose(offsets, np.outer(along, direction), atol=1e-15)
    assert np.all(np.diff(along) >= 0) and along[-1] == pytest.approx(np.linalg.norm(b - a))
    np.testing.assert_allclose(np.cross(vel, direction), 0.0, atol=1e-15)


def test_evaluator_matches_the_function():
    motion = MinJerk(START, GOAL, T)
    for time in (-0.5, 0.0, 0.2, T / 2, 1.3, T, 3.0):
        for got, expected in zip(motion(time), min_jerk(START, GOAL, T, time), strict=True):
            np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(
        motion.peak_velocity, PEAK_VELOCITY_FACTOR * np.abs(GOAL - START) / T
    )
    # results are fresh arrays: changing one does not change the motion
    pos, _, _ = motion(T + 1)
    pos[:] = 0.0
    np.testing.assert_array_equal(motion(T + 1)[0], GOAL)


def test_duration_respects_limits():
    limits = np.array([1.4835, 1.4835, 1.7453, 1.309, 2.2689, 2.3562, 2.3562])
    duration = min_jerk_duration(START, GOAL, limits)
    peak = MinJerk(START, GOAL, duration).peak_velocity
    assert np.all(peak <= limits * (1 + 1e-12)) and np.any(np.isclose(peak, limits))
    with_acc = min_jerk_duration(START, GOAL, limits, max_acceleration=1.0)
    assert np.all(MinJerk(START, GOAL, with_acc).peak_acceleration <= 1.0 + 1e-12)
    assert min_jerk_duration(START, START, limits) == 0.0
    assert min_jerk_duration(START, GOAL, np.inf) == 0.0


def test_path_through_waypoints():
    points = np.array([[0.5, 0.0, 0.5], [0.6, 0.1, 0.5], [0.6, 0.1, 0.2], [0.5, 0.0, 0.2]])
    durations = [1.0, 0.5, 0.8]
    path = MinJerkPath(points, durations)
    assert path.duration == pytest.approx(2.3)
    np.testing.assert_allclose(path.knots, [0.0, 1.0, 1.5, 2.3])
    for knot, point in zip(path.knots, points, strict=True):
        pos, vel, acc = path(float(knot))
        np.testing.assert_allclose(pos, point, atol=1e-15)
        assert not vel.any() and np.allclose(acc, 0.0, atol=1e-12)
    pos, vel, acc = path.sample(np.linspace(-0.5, 3.0, 351))
    assert pos.shape == (351, 3)
    # continuous position and velocity: steps between samples 0.01 s apart stay under the
    # peak speed (1.125 m/s) and peak acceleration (6.9 m/s^2) times 0.01 s
    assert np.abs(np.diff(pos, axis=0)).max() <= 1.875 * 0.3 / 0.5 * 0.01 + 1e-12
    assert np.abs(np.diff(vel, axis=0)).max() <= 5.78 * 0.3 / 0.25 * 0.01
    np.testing.assert_array_equal(path(10.0)[0], points[-1])
    # inside a segment the path is that segment's minimum-jerk motion
    expected = min_jerk(points[1], points[2], 0.5, 0.2)
    for got, want in zip(path(1.2), expected, strict=True):
        np.testing.assert_allclose(got, want, atol=1e-14)


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize(
    ("args", "error", "message"),
    [
        (([0.0, np.nan], [1.0, 1.0], 1.0, 0.5), ValueError, "start must be finite"),
        (([0.0, 0.0], [1.0, np.inf], 1.0, 0.5), ValueError, "goal must be finite"),
        (([0.0, 0.0], [1.0, 1.0, 1.0], 1.0, 0.5), ValueError, "same shape"),
        (([[0.0, 0.0]], [[1.0, 1.0]], 1.0, 0.5), ValueError, "start must be a number or a 1-D"),
        (([0.0], [1.0], 0.0, 0.5), ValueError, "duration must be a positive"),
        (([0.0], [1.0], -1.0, 0.5), ValueError, "duration must be a positive"),
        (([0.0], [1.0], np.nan, 0.5), ValueError, "duration must be a positive"),
        (([0.0], [1.0], "2", 0.5), TypeError, "duration must be a positive number"),
        (([0.0], [1.0], True, 0.5), TypeError, "duration must be a positive number"),
        (([0.0], [1.0], 1.0, np.nan), ValueError, "t must be finite"),
        (([0.0], [1.0], 1.0, [[0.1]]), ValueError, "t must be a number or a 1-D"),
        ((["a"], [1.0], 1.0, 0.5), TypeError, "start must be a number"),
    ],
)
def test_bad_min_jerk_input(args, error, message):
    with pytest.raises(error, match=message):
        min_jerk(*args)


def test_bad_line_and_path_input():
    with pytest.raises(ValueError, match=r"start must be a 3-D point of shape \(3,\)"):
        min_jerk_line([0.0, 0.0], [1.0, 1.0], 1.0, 0.5)
    with pytest.raises(ValueError, match="durations must have one entry per segment"):
        MinJerkPath([[0.0], [1.0], [2.0]], [1.0])
    with pytest.raises(ValueError, match=r"durations\[1\] must be a positive"):
        MinJerkPath([[0.0], [1.0], [2.0]], [1.0, 0.0])
    with pytest.raises(ValueError, match=r"waypoints must have shape \(m, d\) with m >= 2"):
        MinJerkPath([[0.0, 1.0]], [])
    with pytest.raises(ValueError, match="waypoints must be finite"):
        MinJerkPath([[0.0], [np.nan]], [1.0])
    with pytest.raises(ValueError, match="max_velocity must be positive"):
        min_jerk_duration([0.0], [1.0], 0.0)
    with pytest.raises(ValueError, match=r"max_velocity must be a number or have shape \(2,\)"):
        min_jerk_duration([0.0, 0.0], [1.0, 1.0], [1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="duration must be a positive"):
        MinJerk([0.0], [1.0], 0.0)


@pytest.mark.parametrize(
    ("call", "error", "message"),
    [
        # real numbers only (arm_envs.checks): no strings or bools converted, and a Python int
        # beyond float64 refused by name rather than numpy's OverflowError
        (lambda: MinJerk(["0.5"], [1.0], 1.0), TypeError, "start must be a number or a 1-D"),
        (lambda: MinJerk([True], [1.0], 1.0), TypeError, "start must be a number or a 1-D"),
        (lambda: MinJerk([10**400], [1.0], 1.0), ValueError, "start must be finite"),
        (lambda: MinJerkPath([[0.0], ["1"]], [1.0]), TypeError, "waypoints must be an"),
        (lambda: MinJerkPath([[0.0], [1.0]], ["1"]), TypeError, "durations must be a sequence"),
        (lambda: MinJerkPath([[0.0], [1.0]], [True]), TypeError, "durations must be a sequence"),
        (lambda: min_jerk_duration([0.0], [1.0], "1"), TypeError, "max_velocity must be a"),
        (lambda: min_jerk([0.0], [1.0], 1.0, "0.5"), TypeError, "t must be a number or a 1-D"),
    ],
)
def test_only_real_numbers_are_taken(call, error, message):
    with pytest.raises(error, match=message):
        call()
