"""Track: follow a time-parameterised minimum-jerk reference, in joint space or task space.

Each episode samples a point-to-point motion and starts the arm at rest at its start:

- `reference="joint"`: the quintic from a start to a goal configuration (all 7 joints), the
  reference a computed-torque controller follows (it gets q_ref, dq_ref and ddq_ref);
- `reference="task"`: the minimum-jerk straight line of the end effector between two reachable
  points; the arm starts in the configuration whose forward kinematics gives the start point.

The motion takes `duration` seconds and the goal is then held for `hold` seconds, after which the
task truncates the episode (so a changed duration changes the episode length).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, cast

import mujoco
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike

from arm_envs.checks import known, non_negative_number, option_keys, positive_number, real_number
from arm_envs.robot import Arm, as_joint_vector
from arm_envs.tasks.base import (
    ArmState,
    EpisodeRows,
    Evaluation,
    Task,
    norm3,
    step_times,
    sum_of_squares,
)
from arm_envs.tasks.reach import as_position
from arm_envs.trajectories import PEAK_VELOCITY_FACTOR, MinJerk
from arm_envs.workspace import Workspace

REFERENCE_TYPES = ("joint", "task")
#: The control modes each reference makes sense with: a joint reference needs all joints
#: commanded, which `ee_delta` (3-D end-effector steps) cannot do.
CONTROL_MODES = {
    "joint": ("torque", "torque_gravcomp", "joint_position", "joint_delta"),
    "task": ("torque", "torque_gravcomp", "joint_position", "joint_delta", "ee_delta"),
}
REFERENCE_KEYS = {"joint": ("start_qpos", "goal_qpos"), "task": ("start_qpos", "goal_pos")}
#: Points of the path checked against the floor and the torque limits when sampling.
_PATH_CHECKS = 9
_MAX_TRIES = 10_000


# ---------------------------------------------------------------- shared validation helpers
def unit_fraction(name: str, value: float) -> float:
    """`value` in (0, 1], or an error naming `name`."""
    return real_number(name, value, low=0.0, high=1.0, low_open=True)


def make_layout(parts: list[tuple[str, int]]) -> dict[str, slice]:
    """name -> slice of a flat observation made by concatenating `parts` in order."""
    layout: dict[str, slice] = {}
    start = 0
    for name, size in parts:
        layout[name] = slice(start, start + size)
        start += size
    return layout


def arm_link_bodies(model: mujoco.MjModel, arm: Arm) -> np.ndarray:
    """Ids of the arm's moving bodies (the subtree of the end-effector's root, base excluded)."""
    root = int(model.body_rootid[model.site_bodyid[arm.site_id]])
    ids = [b for b in range(model.nbody) if model.body_rootid[b] == root and b != root]
    return np.array(ids, dtype=np.int64)


def validate_reachable(
    value: ArrayLike, name: str, workspace: Workspace, min_height: float = 0.0
) -> np.ndarray:
    """A 3-D point at least `min_height` above the floor that the end effector can reach (see
    `arm_envs.workspace`), or an error naming `name` and the reason."""
    point = workspace.check(as_position(value, name), name)
    if point[2] < min_height:
        raise ValueError(
            f"{name} {point.tolist()} is out of reach: it must be at least {min_height} m above "
            "the floor"
        )
    return point


def validate_qpos(value: ArrayLike, arm: Arm, name: str) -> np.ndarray:
    """A joint vector within the joint limits, or an error naming `name`."""
    qpos = as_joint_vector(value, arm.n, name)
    if not arm.within_limits(qpos):
        raise ValueError(
            f"{name} must lie within the joint limits {arm.joint_limits.tolist()}, "
            f"got {qpos.tolist()}"
        )
    return qpos


def segment_axis_distance(start: np.ndarray, goal: np.ndarray) -> float:
    """The smallest horizontal distance of the segment [start, goal] from the base's z axis."""
    a, b = start[:2], goal[:2]
    d = b - a
    length2 = float(d @ d)
    s = 0.0 if length2 == 0.0 else min(max(-float(a @ d) / length2, 0.0), 1.0)
    return float(np.linalg.norm(a + s * d))


class TrackTask(Task):
    """Follow a minimum-jerk reference (joint or task space) for `duration` s, then hold `hold` s.

    Sampling (all from the env's seeded generator):

    - joint: the start configuration is uniform within `joint_fraction` of each joint range; the
      goal is the start plus a uniform offset of at most `max_joint_delta` rad per joint, also
      capped so that the quintic's peak speed (15/8 |delta| / T) stays under `speed_fraction` of
      the joint's velocity limit, clipped to the same range. A pair is kept when, at 9 points
      along the motion, every link of the arm and the end effector are at least `min_height`
      above the floor and the inverse-dynamics torque stays under `torque_fraction` of the torque
      limits (so the reference is feasible for the motors).
    - task: start and goal points are forward kinematics of configurations drawn as above; the
      pair is kept when both are `min_height` above the floor (the line then is too), every link
      of the start configuration is above it, the line keeps `min_radius` from the base's
      vertical axis, its length is within [min_distance, max_distance] m and its peak speed
      (15/8 L / T) is at most `max_ee_speed` m/s.

    Reward: `tracking_weight * reward_tracking + effort_weight * reward_effort`, where
    reward_tracking is minus the tracking error of the reference type (the joint error norm in
    rad, or the end-effector error in m) and reward_effort is minus the sum of squared joint
    torques normalised by the torque limits (the actuators' output, in every control mode).

    Success (`is_success`): the RMS of the tracking error over the episode so far (the reset
    state included) is under `success_joint_rms` rad (joint reference) or `success_ee_rms` m
    (task reference).
    """

    option_keys = ("reference", "qpos")
    #: The target marker follows the end-effector reference.
    moving_marker = True
    #: The effort term reads the actuators' joint torques.
    reads_joint_torque = True
    reward_terms = ("reward_tracking", "reward_effort")

    def __init__(
        self,
        reference: str = "joint",
        duration: float = 2.0,
        hold: float = 0.5,
        joint_fraction: float = 0.7,
        max_joint_delta: float = 1.0,
        speed_fraction: float = 0.8,
        torque_fraction: float = 0.8,
        min_height: float = 0.1,
        min_radius: float = 0.3,
        min_distance: float = 0.15,
        max_distance: float = 0.5,
        max_ee_speed: float = 1.0,
        tracking_weight: float = 1.0,
        effort_weight: float = 0.05,
        success_joint_rms: float = 0.05,
        success_ee_rms: float = 0.02,
    ) -> None:
        known("reference", reference, REFERENCE_TYPES)
        self.reference = reference
        self.control_modes = CONTROL_MODES[reference]  # type: ignore[misc]  # (its reference's)
        self.duration = positive_number("duration", duration)
        if self.duration < 0.02:  # shorter than one env step: no motion to track
            raise ValueError(f"duration must be at least 0.02 s (one env step), got {duration!r}")
        self.hold = non_negative_number("hold", hold)
        self.joint_fraction = unit_fraction("joint_fraction", joint_fraction)
        self.max_joint_delta = positive_number("max_joint_delta", max_joint_delta)
        self.speed_fraction = unit_fraction("speed_fraction", speed_fraction)
        self.torque_fraction = unit_fraction("torque_fraction", torque_fraction)
        self.min_height = non_negative_number("min_height", min_height)
        self.min_radius = non_negative_number("min_radius", min_radius)
        self.min_distance = non_negative_number("min_distance", min_distance)
        self.max_distance = positive_number("max_distance", max_distance)
        if self.min_distance > self.max_distance:
            raise ValueError(
                f"min_distance ({min_distance!r}) must not exceed max_distance ({max_distance!r})"
            )
        self.max_ee_speed = positive_number("max_ee_speed", max_ee_speed)
        self.tracking_weight = non_negative_number("tracking_weight", tracking_weight)
        self.effort_weight = non_negative_number("effort_weight", effort_weight)
        self.success_joint_rms = positive_number("success_joint_rms", success_joint_rms)
        self.success_ee_rms = positive_number("success_ee_rms", success_ee_rms)
        self.observation_space: spaces.Box = None  # type: ignore[assignment]  # (made by bind)
        self.observation_layout: dict[str, slice] = {}
        self.motion: MinJerk | None = None
        self._success_rms = self.success_joint_rms if reference == "joint" else self.success_ee_rms
        self._arm: Arm | None = None
        self._dt = 0.02
        self.episode_steps = 0
        self.rows = EpisodeRows(1)

    @property
    def description(self) -> str:
        return f"ArmTrack-v0 with reference={self.reference!r}"

    # ----------------------------------------------------------------- set-up

    def bind(self, model: mujoco.MjModel, arm: Arm, control_dt: float) -> None:
        n = arm.n
        ref = n if self.reference == "joint" else 3
        names = (
            ("q_ref", "dq_ref", "ddq_ref")
            if self.reference == "joint"
            else (
                "ee_pos_ref",
                "ee_vel_ref",
                "ee_acc_ref",
            )
        )
        self.observation_layout = make_layout(
            [("q", n), ("dq", n), ("ee_pos", 3), ("ee_vel", 3)]
            + [(name, ref) for name in names]
            + [("phase", 1)]
        )
        size = self.observation_layout["phase"].stop
        low = np.full(size, -np.inf)
        high = np.full(size, np.inf)
        low[self.observation_layout["phase"]] = 0.0
        high[self.observation_layout["phase"]] = 1.0
        self.observation_space = spaces.Box(low, high, dtype=np.float64)
        self._arm = arm
        self.workspace = Workspace.of(arm)
        self._inverse_torque_limits = 1.0 / arm.torque_limits
        self._links = arm_link_bodies(model, arm)
        self._dt = float(control_dt)
        self.episode_steps = max(1, round((self.duration + self.hold) / self._dt))
        # One row per step, read with one gather per step: [the observation's reference part
        # (pos, vel, acc, phase), the end-effector reference, the joint reference (joint only)].
        steps = self.episode_steps + 2
        observed = 3 * ref + 1
        self._columns: dict[str, Any] = {  # slices of the reference table, and the phase's index
            "observed": slice(0, observed),
            "phase": observed - 1,
            "ee": slice(observed, observed + 3),
            "q": slice(observed + 3, observed + 3 + (n if self.reference == "joint" else 0)),
        }
        self.rows = EpisodeRows(
            1,
            reference=(steps, self._columns["q"].stop),
            squared_error_sum=(),
            samples=((), np.int64),
            marker_step=((), np.int64),
            # the step the episode truncates at: its own end, or never where a time limit
            # decides (`ArmEnv.follows_time_limit` sets it, per arm)
            truncation_steps=((), np.int64),
        )
        self.rows.truncation_steps[0] = self.episode_steps
        # Joint-space caps for sampling: the quintic's peak speed under the velocity limits.
        self._low = arm.joint_limits[:, 0] * self.joint_fraction
        self._high = arm.joint_limits[:, 1] * self.joint_fraction
        speed_cap = self.speed_fraction * arm.velocity_limits * self.duration / PEAK_VELOCITY_FACTOR
        self._max_delta = np.minimum(self.max_joint_delta, speed_cap)

    # ---------------------------------------------------------------- episode
    def reset(
        self, rng: np.random.Generator, arm: Arm, options: dict[str, Any] | None
    ) -> np.ndarray:
        options = option_keys(options, self.option_keys)
        given = self._reference_option(options.get("reference"), arm)
        if self.reference == "joint":
            start, goal = self._sample_joint(rng, arm, given)
            self.motion = MinJerk(start, goal, self.duration)
            self.start_qpos = start
        else:
            start_qpos, start_pos, goal_pos = self._sample_task(rng, arm, given)
            self.motion = MinJerk(start_pos, goal_pos, self.duration)
            self.start_qpos = start_qpos
        self._tabulate()
        if "qpos" in options:
            return validate_qpos(options["qpos"], arm, "options['qpos']")
        return self.start_qpos.copy()

    def _tabulate(self) -> None:
        """Row 0 for a new episode: the reference at every step (pos, vel, acc of the
        reference and the phase; the end-effector reference, the forward kinematics of a joint
        reference) and zeroed statistics."""
        assert self.motion is not None and self._arm is not None  # (made by reset and bind)
        times = step_times(self.episode_steps, self._dt)
        pos, vel, acc = self.motion.sample(times)
        ee = self._arm.site_positions(pos) if self.reference == "joint" else pos
        phase = np.clip(times / self.duration, 0.0, 1.0)
        rows = self.rows
        joint = (pos,) if self.reference == "joint" else ()
        rows.reference[0] = np.column_stack((pos, vel, acc, phase, ee, *joint))
        rows.squared_error_sum[0] = 0.0
        rows.samples[0] = 0
        rows.marker_step[0] = 0

    def _reference_option(
        self, value: Mapping[str, ArrayLike] | None, arm: Arm
    ) -> dict[str, np.ndarray]:
        if value is None:
            return {}
        option_keys(
            value,
            tuple(REFERENCE_KEYS[self.reference]),
            name="options['reference']",
            unknown_label="options['reference'] key(s)",
            context=f" for reference={self.reference!r}",
        )
        given: dict[str, np.ndarray] = {}
        for key, item in value.items():
            name = f"options['reference'][{key!r}]"
            if key == "goal_pos":
                given[key] = validate_reachable(item, name, self.workspace)
            else:
                given[key] = validate_qpos(item, arm, name)
        return given

    def _links_above(self, arm: Arm, q: np.ndarray) -> tuple[bool, np.ndarray]:
        """Whether every link and the ee are min_height above the floor at q; also the ee."""
        position, _ = arm.fk(q)
        above = position[2] >= self.min_height and bool(
            np.all(arm.data.xpos[self._links, 2] >= self.min_height)
        )
        return above, position

    def _feasible_joint_motion(self, arm: Arm, start: np.ndarray, goal: np.ndarray) -> bool:
        motion = MinJerk(start, goal, self.duration)
        torque_cap = self.torque_fraction * arm.torque_limits
        for time in np.linspace(0.0, self.duration, _PATH_CHECKS):
            q, dq, ddq = motion(float(time))
            if not self._links_above(arm, q)[0]:
                return False
            if np.any(np.abs(arm.inverse_dynamics(q, dq, ddq)) > torque_cap):
                return False
        return True

    def _sample_joint(
        self, rng: np.random.Generator, arm: Arm, given: dict[str, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray]:
        if "start_qpos" in given and "goal_qpos" in given:
            return given["start_qpos"], given["goal_qpos"]
        for _ in range(_MAX_TRIES):
            if "start_qpos" in given or "goal_qpos" in given:
                anchor = cast(np.ndarray, given.get("start_qpos", given.get("goal_qpos")))
            else:
                anchor = rng.uniform(self._low, self._high)
                if not self._links_above(arm, anchor)[0]:
                    continue
            offset = rng.uniform(-self._max_delta, self._max_delta)
            other = np.clip(anchor + offset, self._low, self._high)
            start, goal = (other, anchor) if "goal_qpos" in given else (anchor, other)
            if self._feasible_joint_motion(arm, start, goal):
                return start, goal
        raise ValueError(
            "could not sample a feasible joint reference; loosen min_height, torque_fraction or "
            "the given options['reference']"
        )

    def _sample_task(
        self, rng: np.random.Generator, arm: Arm, given: dict[str, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        start_qpos = given.get("start_qpos")
        start_pos = None
        if start_qpos is not None:
            start_pos, _ = arm.fk(start_qpos)
        if start_qpos is not None and "goal_pos" in given:
            assert start_pos is not None  # (with start_qpos)
            return start_qpos, start_pos, given["goal_pos"]
        for _ in range(_MAX_TRIES):
            if start_qpos is None:
                candidate = rng.uniform(self._low, self._high)
                above, candidate_pos = self._links_above(arm, candidate)
                if not above:
                    continue
            else:
                assert start_pos is not None  # (with start_qpos)
                candidate, candidate_pos = start_qpos, start_pos
            if "goal_pos" in given:
                goal_pos = given["goal_pos"]
            else:
                goal_pos, _ = arm.fk(rng.uniform(self._low, self._high))
            if self._acceptable_line(candidate_pos, goal_pos):
                return candidate, candidate_pos, goal_pos
        raise ValueError(
            "could not sample a task-space reference; loosen min_height, min_radius, the "
            "distance range or the given options['reference']"
        )

    def _acceptable_line(self, start: np.ndarray, goal: np.ndarray) -> bool:
        length = float(np.linalg.norm(goal - start))
        return (
            start[2] >= self.min_height
            and goal[2] >= self.min_height
            and self.min_distance <= length <= self.max_distance
            and PEAK_VELOCITY_FACTOR * length / self.duration <= self.max_ee_speed
            and segment_axis_distance(start, goal) >= self.min_radius
        )

    # --------------------------------------------------------------- per step
    def evaluate(
        self,
        rows: EpisodeRows,
        state: ArmState,
        action: np.ndarray | None,
        sensordata: np.ndarray | None,
    ) -> Evaluation:
        """Score n arms: each row's tracking error at its reference's current step (added to
        the episode's RMS), the effort of the actuators' joint torques, the reward, success
        (the RMS so far under the threshold) and truncation `hold` s after the motion."""
        steps = np.rint(state.time / self._dt)
        k = np.minimum(steps.astype(np.intp), rows.reference.shape[1] - 1)
        reference = rows.reference[np.arange(k.shape[0]), k]  # (n, columns): this step's
        columns = self._columns
        ee_error = norm3(state.ee_pos - reference[:, columns["ee"]])
        if self.reference == "joint":
            joint_error = tracking = np.sqrt(sum_of_squares(state.q - reference[:, columns["q"]]))
        else:
            tracking = ee_error
        rows.squared_error_sum += tracking * tracking
        rows.samples += 1
        # (reads_joint_torque: state.joint_torque is an array)
        effort = sum_of_squares(state.joint_torque * self._inverse_torque_limits)  # type: ignore[operator]
        rms = np.sqrt(rows.squared_error_sum / rows.samples)
        reward_tracking, reward_effort = -tracking, -effort
        info: dict[str, np.ndarray] = {
            "reward_tracking": reward_tracking,
            "reward_effort": reward_effort,
            "ee_error": ee_error,
            "tracking_rms": rms,
            "phase": reference[:, columns["phase"]],
        }
        if self.reference == "joint":
            info["joint_error"] = joint_error
        info["is_success"] = rms < self._success_rms
        reward = self.tracking_weight * reward_tracking + self.effort_weight * reward_effort
        observation = np.concatenate((state.vector, reference[:, columns["observed"]]), axis=1)
        rows.marker_step[...] = k
        truncated = steps >= rows.truncation_steps
        return Evaluation(observation, reward, np.zeros(k.shape, dtype=bool), truncated, info)

    def marker_position(self) -> np.ndarray | None:
        """The end-effector reference at the last measured state (drawn beside the arm)."""
        if self.motion is None:
            return None
        return self.ee_reference()[self.rows.marker_step[0]]

    def ee_reference(self) -> np.ndarray:
        """The episode's end-effector reference at every step (steps, 3)."""
        return self.rows.reference[0, :, self._columns["ee"]]
