"""Minimum-jerk (quintic) point-to-point references: position, velocity and acceleration.

The minimum-jerk motion from `start` to `goal` in time T is

    x(t) = start + sigma(s) (goal - start),  sigma(s) = 10 s^3 - 15 s^4 + 6 s^5,  s = t / T

with s clipped to [0, 1]: the quintic with zero velocity and zero acceleration at both ends, which
holds `start` before t = 0 and `goal` after t = T. The same formula serves joint space (a vector
of joint angles) and task space (a 3-D point: the straight line between two points with the
minimum-jerk time scaling), so the envs' references and the classical controllers share it.

Two interfaces:

- `min_jerk(start, goal, duration, t)` (and `min_jerk_line` for 3-D points) validates its inputs
  and is vectorised over time, for planning, plotting and tests;
- `MinJerk` / `MinJerkPath` validate once at construction and then evaluate cheaply, which is
  what an env or a controller needs at every control step.

Peak values (useful to pick a feasible duration): |v|max = 15/8 |delta| / T at t = T/2 and
|a|max = 10 / sqrt(3) |delta| / T^2 at s = 1/2 -+ sqrt(3)/6; see `min_jerk_duration`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from arm_envs.checks import finite_array, real_array, real_number

#: |v|max T / |delta| of the minimum-jerk profile (at s = 1/2).
PEAK_VELOCITY_FACTOR = 15.0 / 8.0
#: |a|max T^2 / |delta| of the minimum-jerk profile (at s = 1/2 -+ sqrt(3)/6).
PEAK_ACCELERATION_FACTOR = 10.0 / math.sqrt(3.0)

_Trajectory = tuple[np.ndarray, np.ndarray, np.ndarray]


# --------------------------------------------------------------------------- validation
def _as_point(value: ArrayLike, name: str) -> np.ndarray:
    """A finite float64 scalar or 1-D array, or an error naming `name`."""
    return real_array(
        name, value, ndim=(0, 1), copy=True, expected="a number or a 1-D sequence of numbers"
    )


#: Shorter motions are meaningless at any physics step, and 1 / T^2 must stay finite.
MIN_DURATION = 1e-6


def _as_duration(value: float, name: str = "duration") -> float:
    """A duration in seconds, at least MIN_DURATION: a TypeError for what is not a number, a
    ValueError for one out of range."""
    return real_number(
        name,
        value,
        low=MIN_DURATION,
        expected=f"a positive number of seconds (finite, >= {MIN_DURATION:g})",
        type_error=TypeError,
    )


def _as_times(value: ArrayLike) -> np.ndarray:
    return real_array("t", value, ndim=(0, 1), expected="a number or a 1-D array of times (s)")


def _matching(start: ArrayLike, goal: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    start_array = _as_point(start, "start")
    goal_array = _as_point(goal, "goal")
    if start_array.shape != goal_array.shape:
        raise ValueError(
            f"start and goal must have the same shape, got {start_array.shape} and "
            f"{goal_array.shape}"
        )
    return start_array, goal_array


# ------------------------------------------------------------------------------ profile
def min_jerk_profile(s: ArrayLike) -> _Trajectory:
    """sigma(s), dsigma/ds and d2sigma/ds2 of the minimum-jerk profile, s clipped to [0, 1].

    The normalised shape every minimum-jerk reference is built from; vectorised over s.
    """
    phase = np.clip(np.asarray(s, dtype=np.float64), 0.0, 1.0)
    s2 = phase * phase
    sigma = s2 * phase * (10.0 + phase * (-15.0 + 6.0 * phase))
    dsigma = s2 * (30.0 + phase * (-60.0 + 30.0 * phase))
    ddsigma = phase * (60.0 + phase * (-180.0 + 120.0 * phase))
    return sigma, dsigma, ddsigma


def min_jerk(start: ArrayLike, goal: ArrayLike, duration: float, t: ArrayLike) -> _Trajectory:
    """Position, velocity and acceleration of the minimum-jerk motion from start to goal.

    Args:
        start, goal: a number or a 1-D array (joint angles, a Cartesian point, ...), same shape.
        duration: the motion time T (s), positive.
        t: a time or a 1-D array of times (s); before 0 the motion holds `start`, after T `goal`.

    Returns:
        (pos, vel, acc), each of shape `np.shape(t) + np.shape(start)`.
    """
    start_array, goal_array = _matching(start, goal)
    period = _as_duration(duration)
    times = _as_times(t)
    sigma, dsigma, ddsigma = min_jerk_profile(times / period)
    delta = goal_array - start_array
    # Broadcast (k,) profiles against (d,) points: (k, d); scalars stay scalars.
    expand = (...,) + (None,) * start_array.ndim
    # The convex combination is exact at both ends (start + 1 * delta need not equal goal).
    pos = (1.0 - sigma)[expand] * start_array + sigma[expand] * goal_array
    vel = (dsigma / period)[expand] * delta
    acc = (ddsigma / period**2)[expand] * delta
    return pos, vel, acc


def min_jerk_line(start: ArrayLike, goal: ArrayLike, duration: float, t: ArrayLike) -> _Trajectory:
    """The minimum-jerk straight line between two 3-D points (m): position, velocity, acceleration.

    Every point of the motion lies on the segment [start, goal]; only the time scaling is the
    quintic. Shapes as in `min_jerk`, with points of shape (3,).
    """
    start_array, goal_array = _matching(start, goal)
    for name, array in (("start", start_array), ("goal", goal_array)):
        if array.shape != (3,):
            raise ValueError(f"{name} must be a 3-D point of shape (3,), got shape {array.shape}")
    return min_jerk(start_array, goal_array, duration, t)


def min_jerk_duration(
    start: ArrayLike,
    goal: ArrayLike,
    max_velocity: float | ArrayLike,
    max_acceleration: float | ArrayLike | None = None,
) -> float:
    """The shortest T for which the minimum-jerk motion stays within the given limits.

    Limits are per coordinate (a number or one per coordinate, positive; inf for none), as joint
    velocity and acceleration limits are. Returns 0 when start == goal.
    """
    start_array, goal_array = _matching(start, goal)
    distance = np.abs(goal_array - start_array)
    velocity = _as_limit(max_velocity, distance.shape, "max_velocity")
    duration = float(np.max(PEAK_VELOCITY_FACTOR * distance / velocity, initial=0.0))
    if max_acceleration is not None:
        acceleration = _as_limit(max_acceleration, distance.shape, "max_acceleration")
        needed = np.sqrt(PEAK_ACCELERATION_FACTOR * distance / acceleration)
        duration = max(duration, float(np.max(needed, initial=0.0)))
    return duration


def _as_limit(value: float | ArrayLike, shape: tuple[int, ...], name: str) -> np.ndarray:
    """A positive limit per coordinate of `shape` (a number, broadcast; inf for none)."""
    limit = real_array(
        name, value, finite=False, expected="a positive number or one per coordinate"
    )
    try:
        limit = np.broadcast_to(limit, shape)
    except ValueError as error:
        raise ValueError(
            f"{name} must be a number or have shape {shape}, got shape {limit.shape}"
        ) from error
    if np.any(np.isnan(limit)) or np.any(limit <= 0):
        raise ValueError(f"{name} must be positive (inf for no limit), got {limit.tolist()}")
    return limit


# ----------------------------------------------------------------- per-step evaluators
class MinJerk:
    """A minimum-jerk motion validated once, evaluated cheaply at one time per call.

    `MinJerk(start, goal, duration)(t)` equals `min_jerk(start, goal, duration, t)` for a scalar t
    (returned arrays are fresh), without re-validating, which matters at 50 Hz inside an env.
    """

    def __init__(self, start: ArrayLike, goal: ArrayLike, duration: float) -> None:
        self.start, self.goal = _matching(start, goal)
        self.duration = _as_duration(duration)
        self.delta = self.goal - self.start

    @property
    def peak_velocity(self) -> np.ndarray:
        """|velocity| at its maximum (t = T/2), per coordinate."""
        return PEAK_VELOCITY_FACTOR * np.abs(self.delta) / self.duration

    @property
    def peak_acceleration(self) -> np.ndarray:
        """|acceleration| at its maximum, per coordinate."""
        return PEAK_ACCELERATION_FACTOR * np.abs(self.delta) / self.duration**2

    def __call__(self, t: float) -> _Trajectory:
        s = t / self.duration
        if s <= 0.0:
            return self.start.copy(), np.zeros_like(self.delta), np.zeros_like(self.delta)
        if s >= 1.0:
            return self.goal.copy(), np.zeros_like(self.delta), np.zeros_like(self.delta)
        s2 = s * s
        sigma = s2 * s * (10.0 + s * (-15.0 + 6.0 * s))
        dsigma = s2 * (30.0 + s * (-60.0 + 30.0 * s)) / self.duration
        ddsigma = s * (60.0 + s * (-180.0 + 120.0 * s)) / self.duration**2
        return (
            (1.0 - sigma) * self.start + sigma * self.goal,
            dsigma * self.delta,
            ddsigma * self.delta,
        )

    def sample(self, t: ArrayLike) -> _Trajectory:
        """The motion at an array of times (vectorised, as `min_jerk`)."""
        return min_jerk(self.start, self.goal, self.duration, t)

    def __repr__(self) -> str:
        return (
            f"MinJerk(start={self.start.tolist()}, goal={self.goal.tolist()}, "
            f"duration={self.duration})"
        )


class MinJerkPath:
    """Minimum-jerk segments through waypoints, coming to rest at each one.

    Segment i moves from waypoints[i] to waypoints[i + 1] in durations[i] seconds; the path holds
    the first waypoint before t = 0 and the last after the total duration. Velocity and
    acceleration are continuous (zero at every waypoint), so the path is a valid reference for
    computed-torque and impedance controllers alike.
    """

    def __init__(self, waypoints: ArrayLike, durations: Sequence[float] | np.ndarray) -> None:
        points = real_array(
            "waypoints",
            waypoints,
            finite=False,
            copy=True,
            expected="an (m, d) array of numbers",
        )
        if points.ndim != 2 or points.shape[0] < 2:
            raise ValueError(
                f"waypoints must have shape (m, d) with m >= 2, got shape {points.shape}"
            )
        finite_array("waypoints", points)
        times = real_array(
            "durations", durations, ndim=(1,), finite=False, expected="a sequence of numbers"
        )
        if len(times) != points.shape[0] - 1:
            raise ValueError(
                f"durations must have one entry per segment ({points.shape[0] - 1}), "
                f"got {len(times)}"
            )
        seconds = [
            _as_duration(float(value), f"durations[{index}]") for index, value in enumerate(times)
        ]
        self.waypoints = points
        self.durations = np.array(seconds)
        self.segments = [MinJerk(points[i], points[i + 1], seconds[i]) for i in range(len(seconds))]
        #: start time of each segment, and the total duration at the end
        self.knots = np.concatenate(([0.0], np.cumsum(self.durations)))
        self.duration = float(self.knots[-1])

    def segment_index(self, t: float) -> int:
        """The segment active at time t (the last one after the end)."""
        index = int(np.searchsorted(self.knots, t, side="right")) - 1
        return min(max(index, 0), len(self.segments) - 1)

    def __call__(self, t: float) -> _Trajectory:
        index = self.segment_index(t)
        return self.segments[index](t - self.knots[index])

    def sample(self, t: ArrayLike) -> _Trajectory:
        """The path at an array of times: (pos, vel, acc), each (k, d) (or (d,) for a scalar t)."""
        times = _as_times(t)
        flat = np.atleast_1d(times)
        dims = self.waypoints.shape[1]
        pos, vel, acc = (np.empty((flat.size, dims)) for _ in range(3))
        # Each segment evaluates all its times at once, at the same offsets from its knot as
        # a call per time would (`segment_index` for every time, vectorised).
        index = np.clip(
            np.searchsorted(self.knots, flat, side="right") - 1, 0, len(self.segments) - 1
        )
        for number, segment in enumerate(self.segments):
            rows = index == number
            if rows.any():
                pos[rows], vel[rows], acc[rows] = segment.sample(flat[rows] - self.knots[number])
        if times.ndim == 0:
            return pos[0], vel[0], acc[0]
        return pos, vel, acc

    def __repr__(self) -> str:
        return f"MinJerkPath({self.waypoints.shape[0]} waypoints, duration={self.duration})"
