"""Impedance: follow a Cartesian reference while being pushed, and press into a rigid surface.

The end effector follows a reference p0(t) made of minimum-jerk segments (each comes to rest at
its waypoint):

    start --free move--> w1 (`STANDOFF` m outside the surface)
          --approach--> w2 (`CLEARANCE` m outside) --press--> w3 (`penetration` m inside)
          --slide along the surface--> w4 --retreat--> w5 (back to `STANDOFF`), then hold.

The slow press after the approach makes contact at a low speed, so that the contact force is
the controller's stiffness at work rather than an impact.

The surface (`surface="table"` or `"wall"`, added to the scene with MjSpec) stops the arm, so
tracking p0 exactly is impossible in the middle of the episode; how hard the arm presses then
depends on its stiffness: a stiff position controller exceeds `force_limit`, an impedance
controller with a moderate stiffness does not. During the free parts the env pushes the flange
body with short force pulses (`data.xfrc_applied`), and the arm should come back to p0 once a
pulse ends. `surface=None` keeps the table's reference without a table (free motion only).

Contact model: MuJoCo contacts are soft; with the default 20 ms constraint time constant the
arm's 7-13 kg effective mass at the flange turns a touch-down at 0.1 m/s into a 70-90 N impact
and sliding with the arm's friction (0.8) wedges the flange's rim into the surface (normal forces
several times the commanded one), whatever the controller. The surface therefore has its own
contact parameters, which take precedence over the arm's: `surface_timeconst` = 0.05 s (a
stiff, padded surface: about 2 mm of penetration at 20 N) and `surface_friction` = 0.1 (smooth).
With these, a Cartesian impedance of 400 N/m stays near 25 N on the table while a 4000 N/m one
exceeds 150 N.

The contact force between the arm and the surface is read at physics resolution, the force that
acted during every physics substep: a MuJoCo contact sensor (`mjSENS_CONTACT` between the surface
geom and the arm's subtree, reducing the matching contacts to their net force in the world frame)
computed by MuJoCo in every substep, its readings taken from each substep's `sensordata` after
the step (`reads_sensors`; the same readings whether the arm stepped alone or in a batch of
arms). The force limit, the success, the reward's force term and
`info["contact_force_peak"]` use the largest of a step's substeps; `info["contact_force"]` is the
step's final substep's. A stiff controller's contact transients last a few milliseconds, shorter
than the 20 ms env step, so a force read once per step misses most of them. The external force
is the pulse in `data.xfrc_applied`, constant over a step.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike

from arm_envs.checks import non_negative_number, option_keys, positive_number, real_number
from arm_envs.numeric import clip
from arm_envs.robot import Arm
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
from arm_envs.tasks.track import make_layout, validate_qpos
from arm_envs.trajectories import MinJerkPath
from arm_envs.workspace import Workspace

SURFACES = ("table", "wall", None)
REFERENCE_KEYS = ("start_qpos", "free_move", "slide")
PULSE_KEYS = ("time", "duration", "force")
#: The reference counts as free motion while it is at least this far outside the surface: the
#: tool plate (radius 5.5 cm, every point of it within 5.6 cm of the end-effector site) cannot
#: touch the surface then, whatever its orientation.
FREE_MARGIN = 0.06
#: Waypoints keep this margin from the edges of the surface's face.
EDGE_MARGIN = 0.05
#: The approach ends this far outside the surface, where the press begins.
CLEARANCE = 0.03
#: The free move ends (and the retreat returns) this far outside the surface.
STANDOFF = 0.15
SEGMENTS = ("free move", "approach", "press", "slide", "retreat")
_MAX_TRIES = 10_000


@dataclass(frozen=True)
class Surface:
    """A box whose face the reference presses into, and the start posture that faces it.

    `normal` points from the free side into the surface; `point` lies on the face; the face is
    the rectangle point + a u + b v with |a| <= extent[0], |b| <= extent[1].
    """

    name: str
    box_pos: tuple[float, float, float]
    box_half_size: tuple[float, float, float]
    point: np.ndarray
    normal: np.ndarray
    tangents: np.ndarray  # (2, 3)
    extent: np.ndarray  # (2,)
    posture: np.ndarray  # (7,) the nominal start: flange towards the surface


#: A table in front of the robot, top 0.25 m above the floor; start with the flange pointing down.
TABLE = Surface(
    name="table",
    box_pos=(0.6, 0.0, 0.125),
    box_half_size=(0.25, 0.4, 0.125),
    point=np.array([0.6, 0.0, 0.25]),
    normal=np.array([0.0, 0.0, -1.0]),
    tangents=np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
    extent=np.array([0.25, 0.4]),
    posture=np.array([0.0, 0.5, 0.0, -1.5, 0.0, 1.14, 0.0]),
)
#: A wall facing the robot, 0.75 m in front of the base; start with the flange pointing at it.
WALL = Surface(
    name="wall",
    box_pos=(0.775, 0.0, 0.5),
    box_half_size=(0.025, 0.5, 0.5),
    point=np.array([0.75, 0.0, 0.5]),
    normal=np.array([1.0, 0.0, 0.0]),
    tangents=np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
    extent=np.array([0.5, 0.5]),
    posture=np.array([0.0, 0.2, 0.0, -1.8, 0.0, -0.4, 0.0]),
)
SURFACE_GEOM = "impedance_surface"
#: The surface's static body (the box's pose).
SURFACE_BODY = "impedance_surface_body"
#: The contact sensor: the net arm-surface contact force (N, world frame), 3 numbers.
CONTACT_SENSOR = "impedance_contact_force"
#: A step's place in the recovery windows (`rows.window`): in none, in one, its last step.
_NO_WINDOW, _IN_WINDOW, _WINDOW_END = 0, 1, 2


@dataclass(eq=False)
class Pulse:
    """An external force (N, world frame) on the flange body during env steps [start, stop).

    `check` is the step by which the arm must be back within the return tolerance, and it must
    stay there until step `until` (the recovery window).
    """

    start: int
    stop: int
    force: np.ndarray
    check: int
    #: The last step of the recovery window: the arm must stay within the return tolerance
    #: from `check` to `until`, both included.
    until: int = -1


def _as_range(name: str, value: tuple[float, float], positive: bool) -> tuple[float, float]:
    try:
        low, high = (float(v) for v in value)
    except (TypeError, ValueError) as error:
        raise TypeError(f"{name} must be a (low, high) pair of numbers, got {value!r}") from error
    bound_ok = low > 0 if positive else low >= 0
    if not (math.isfinite(low) and math.isfinite(high) and bound_ok and low <= high):
        sign = "positive" if positive else "non-negative"
        raise ValueError(
            f"{name} must be a {sign} (low, high) pair with low <= high, got {value!r}"
        )
    return low, high


class ImpedanceTask(Task):
    """Track p0(t) under force pulses; press into a surface without exceeding a force limit.

    Sampling: the start configuration is the surface's nominal posture plus uniform noise of
    `init_qpos_noise` rad, kept when the arm touches nothing, its end effector is 0.1-0.3 m
    outside the surface and all waypoints lie over the surface's face (`EDGE_MARGIN` from its
    edges), at least 0.1 m above the floor, within reach and 0.3 m from the base's axis. The free
    move goes `free_distance` m along the surface (and to `STANDOFF` m from it), the slide
    `slide_distance` m, each in a uniformly random direction in the surface's plane.

    Pulses: `num_pulses` forces of uniform random direction, magnitude in `pulse_force` N and
    duration in `pulse_duration` s (rounded to env steps), each placed at random where the pulse
    and the following `recovery_time` + `recovery_hold` s (the time to come back, then the
    recovery window) lie in free motion (the reference `FREE_MARGIN` m outside the surface) and
    do not overlap another pulse's; a pulse that finds no room is left out (`len(task.pulses)`
    tells). The force acts at the centre of mass of the end-effector's body (link7, the flange).

    Reward: position_weight * reward_position + force_weight * reward_force + effort_weight *
    reward_effort, with reward_position = -|ee - p0| in free motion, and while the reference is
    in or near the surface minus the error's component along the surface (the tangential error)
    at a step with contact, minus the whole error at a step without (so that staying off the
    surface costs the distance to p0, and pressing is what the reward asks for there);
    reward_force = -max(0, the step's peak contact force - force_limit) (N), reward_effort = -sum
    of squared joint torques normalised by the torque limits.

    Surface: `surface_friction` (sliding friction coefficient) and `surface_timeconst` (the
    contact's solref time constant, s; MuJoCo's default is 0.02, keep it >= 2 timesteps).

    Success (`is_success`, at a step): the contact force has stayed at or under `force_limit` at
    every physics substep; after each pulse the position error was within `return_tolerance`
    m at every step of its recovery window: from `recovery_time` s after the pulse ended, for
    another `recovery_hold` s (given pulses: or until the next pulse starts; a pulse followed by
    another before its recovery time is up is not judged on its own); and the arm pressed: it
    touched the surface (any contact force during the step) at no fewer than
    `min_contact_fraction` of the press steps, the steps whose reference lies at least half the
    penetration inside the surface (`info["press_steps"]`, `info["press_contact_steps"]`),
    judged once the last press step is past: before it `is_success` is False (the press is still
    to come), so an episode cut short before its press has not succeeded. Without the contact a
    policy that never touches the surface would meet the force limit by staying away.

    Tool tilt (`info["tool_tilt"]`, rad): the angle between the tool axis (the end-effector
    site's z axis) and the surface normal at the step's final state; 0 when the tool presses
    straight into the surface.
    """

    option_keys = ("reference", "disturbance", "qpos")
    #: The target marker follows p0 (ArmEnv places it whenever a frame is drawn).
    moving_marker = True
    #: The effort term reads the actuators' joint torques at the final state.
    reads_joint_torque = True
    #: The contact force is the contact sensor's reading at every physics substep.
    applies_forces = True
    reads_sensors = True
    reward_terms = ("reward_position", "reward_force", "reward_effort")

    def __init__(
        self,
        surface: str | None = "table",
        penetration: float = 0.03,
        free_distance: float = 0.15,
        slide_distance: float = 0.1,
        segment_durations: tuple[float, ...] = (1.0, 0.8, 0.8, 1.0, 0.8),
        hold: float = 0.6,
        init_qpos_noise: float = 0.1,
        num_pulses: int = 2,
        pulse_force: tuple[float, float] = (20.0, 60.0),
        pulse_duration: tuple[float, float] = (0.1, 0.3),
        recovery_time: float = 0.5,
        recovery_hold: float = 0.2,
        return_tolerance: float = 0.03,
        force_limit: float = 30.0,
        min_contact_fraction: float = 0.5,
        surface_friction: float = 0.1,
        surface_timeconst: float = 0.05,
        position_weight: float = 1.0,
        force_weight: float = 0.02,
        effort_weight: float = 0.05,
    ) -> None:
        if not (surface is None or isinstance(surface, str)) or surface not in SURFACES:
            raise ValueError(f"unknown surface {surface!r}; valid: {list(SURFACES)}")
        self.surface_name = surface
        self.surface = WALL if surface == "wall" else TABLE
        self.penetration = non_negative_number("penetration", penetration)
        self.free_distance = non_negative_number("free_distance", free_distance)
        self.slide_distance = non_negative_number("slide_distance", slide_distance)
        try:
            durations = tuple(float(v) for v in segment_durations)
        except (TypeError, ValueError) as error:
            raise TypeError(
                f"segment_durations must be {len(SEGMENTS)} numbers (s), got {segment_durations!r}"
            ) from error
        if len(durations) != len(SEGMENTS):
            raise ValueError(
                f"segment_durations must have {len(SEGMENTS)} entries {list(SEGMENTS)}, "
                f"got {len(durations)}"
            )
        for index, value in enumerate(durations):
            positive_number(f"segment_durations[{index}]", value)
            if value < 0.02:  # shorter than one env step: not a motion the arm can make
                raise ValueError(
                    f"segment_durations[{index}] must be at least 0.02 s (one env step), "
                    f"got {value!r}"
                )
        self.segment_durations = durations
        self.hold = non_negative_number("hold", hold)
        self.init_qpos_noise = non_negative_number("init_qpos_noise", init_qpos_noise)
        if not (isinstance(num_pulses, (int, np.integer)) and not isinstance(num_pulses, bool)):
            raise TypeError(f"num_pulses must be an int, got {num_pulses!r}")
        if num_pulses < 0:
            raise ValueError(f"num_pulses must be non-negative, got {num_pulses!r}")
        self.num_pulses = int(num_pulses)
        self.pulse_force = _as_range("pulse_force", pulse_force, positive=False)
        self.pulse_duration = _as_range("pulse_duration", pulse_duration, positive=True)
        self.recovery_time = non_negative_number("recovery_time", recovery_time)
        self.recovery_hold = non_negative_number("recovery_hold", recovery_hold)
        self.return_tolerance = positive_number("return_tolerance", return_tolerance)
        self.force_limit = positive_number("force_limit", force_limit)
        self.min_contact_fraction = real_number(
            "min_contact_fraction",
            min_contact_fraction,
            low=0.0,
            high=1.0,
            expected="a number in [0, 1]",
        )
        self.surface_friction = non_negative_number("surface_friction", surface_friction)
        self.surface_timeconst = positive_number("surface_timeconst", surface_timeconst)
        self.position_weight = non_negative_number("position_weight", position_weight)
        self.force_weight = non_negative_number("force_weight", force_weight)
        self.effort_weight = non_negative_number("effort_weight", effort_weight)
        self.duration = float(sum(durations))
        self.observation_space: spaces.Box = None  # type: ignore[assignment]  # (made by bind)
        self.observation_layout: dict[str, slice] = {}
        self.path: MinJerkPath | None = None
        self.pulses: list[Pulse] = []
        self._force_entries = slice(0, 0)
        self._dt = 0.02
        self.episode_steps = 0
        self.rows = EpisodeRows(1)

    # ----------------------------------------------------------------- set-up
    def build(self, spec: mujoco.MjSpec) -> None:
        """Add the surface as a static box of the scene's collision class, and the contact
        sensor that reads the force between it and the arm. The box has a (static) body of its
        own, so that moving the body moves it: MuJoCo's collision bounds of a body's geoms are
        computed once, in the body's frame (a geom moved within its body would be culled by its
        old bounds)."""
        if self.surface_name is None:
            return
        surface = self.surface
        scene_class = spec.find_default("scene")
        extra = {} if scene_class is None else {"default": scene_class}
        body = spec.worldbody.add_body(name=SURFACE_BODY, pos=list(surface.box_pos))
        body.add_geom(
            name=SURFACE_GEOM,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=list(surface.box_half_size),
            pos=[0.0, 0.0, 0.0],
            rgba=[0.55, 0.42, 0.3, 1.0],
            # Scene geoms collide with the arm's (contype 2 / conaffinity 1), never each other.
            contype=1,
            conaffinity=2,
            condim=3,
            # The surface's friction and softness take precedence over the arm's (priority).
            friction=[self.surface_friction, 0.005, 0.0001],
            solref=[self.surface_timeconst, 1.0],
            priority=1,
            **extra,
        )
        # The net force of every contact between the surface and the arm's subtree (the arm's
        # root body: the world's child above the actuated joints), in the world frame. MuJoCo
        # computes it in every substep, after the constraint forces (the sensor's stage is
        # mjSTAGE_ACC): the force that acted during the substep.
        spec.add_sensor(
            name=CONTACT_SENSOR,
            type=mujoco.mjtSensor.mjSENS_CONTACT,
            objtype=mujoco.mjtObj.mjOBJ_GEOM,
            objname=SURFACE_GEOM,
            reftype=mujoco.mjtObj.mjOBJ_XBODY,  # a subtree
            refname=_arm_root(spec),
            intprm=[1 << int(mujoco.mjtConDataField.mjCONDATA_FORCE), _NETFORCE, 1],
        )

    def bind(self, model: mujoco.MjModel, arm: Arm, control_dt: float) -> None:
        self.observation_layout = make_layout(
            [
                ("q", arm.n),
                ("dq", arm.n),
                ("ee_pos", 3),
                ("ee_vel", 3),
                ("ee_pos_ref", 3),
                ("ee_vel_ref", 3),
                ("phase", 1),
            ]
        )
        size = self.observation_layout["phase"].stop
        low = np.full(size, -np.inf)
        high = np.full(size, np.inf)
        low[-1], high[-1] = 0.0, 1.0
        self.observation_space = spaces.Box(low, high, dtype=np.float64)
        self._model = model
        self.workspace = Workspace.of(arm)
        self._dt = float(control_dt)
        self.episode_steps = max(1, round((self.duration + self.hold) / self._dt))
        self._flange = int(model.site_bodyid[arm.site_id])
        self._inverse_torque_limits = 1.0 / arm.torque_limits
        # The contact sensor's force in `sensordata` (empty without a surface).
        sensor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, CONTACT_SENSOR)
        self._force_entries = (
            slice(0, 0)
            if sensor < 0
            else slice(model.sensor_adr[sensor], model.sensor_adr[sensor] + 3)
        )
        self._scratch = mujoco.MjData(model)
        if arm.n != self.surface.posture.size:
            raise ValueError(
                f"ImpedanceTask's start postures are for a 7-joint arm; this one has {arm.n}"
            )
        # What `evaluate` reads. The episode's per-step table (`step_times`: steps
        # 0..episode_steps + 1, then one row for every later step), read with one gather per
        # step: the reference's observation part (p0, its velocity, the phase), whether it is
        # in free motion, and the felt force, its magnitude during the step that ended at each
        # step (0.0 in the row for the later steps: the schedule has ended; the reference there
        # is the last step's).
        # The place in the recovery windows of the step being taken (`before_step` writes it:
        # a given pulse's window may lie anywhere, past the tables' end too). The statistics:
        # the largest contact force so far, the pulses checked and recovered, whether the
        # window in progress has failed; the marker's row.
        steps = self.episode_steps + 2
        self.rows = EpisodeRows(
            1,
            # [the observation's part: p0 (3), its velocity (3), the phase; free motion (1.0);
            # the felt force (N); a press step (1.0)]
            table=(steps + 1, 10),
            window=((), np.int8),
            max_contact_force=(),
            pulses_checked=((), np.int64),
            pulses_recovered=((), np.int64),
            window_failed=((), bool),
            # the press steps so far, those with contact, the episode's last press step (-1:
            # none)
            press_steps=((), np.int64),
            press_contact_steps=((), np.int64),
            last_press_step=((), np.int64),
            marker_step=((), np.int64),
            # the step the episode truncates at (`ArmEnv.follows_time_limit` sets it, per arm)
            truncation_steps=((), np.int64),
        )
        self.rows.truncation_steps[0] = self.episode_steps

    # ---------------------------------------------------------------- episode
    def reset(
        self, rng: np.random.Generator, arm: Arm, options: dict[str, Any] | None
    ) -> np.ndarray:
        options = option_keys(options, self.option_keys)
        given = self._reference_option(options.get("reference"), arm)
        start_qpos, waypoints = self._sample_reference(rng, arm, given)
        self.start_qpos = start_qpos
        self.path = MinJerkPath(waypoints, self.segment_durations)
        # The episode's reference at every step: the observation's part (p0, its velocity, the
        # phase) and the free motion (the step after the last: the last's), one row per step.
        times = step_times(self.episode_steps, self._dt)
        pos, vel, _ = self.path.sample(times)
        phase = np.clip(times / self.duration, 0.0, 1.0)
        free = self._free_mask(pos[: self.episode_steps + 1])
        rows = self.rows
        rows.table[0, :-1, :_FELT] = np.column_stack((pos, vel, phase, np.append(free, free[-1])))
        rows.table[0, -1, :_FELT] = rows.table[0, -2, :_FELT]
        # (the reference's last step holds on past the end: a press step there stays one)
        pressing = self._press_mask(rows.table[0, :, :3])
        rows.table[0, :, _PRESS] = pressing
        in_episode = np.flatnonzero(pressing[: self.episode_steps + 1])
        rows.last_press_step[0] = in_episode[-1] if in_episode.size else -1
        disturbance = options.get("disturbance", True)
        if disturbance is True:
            self.pulses = self._sample_pulses(rng, free)
        elif disturbance is False:
            self.pulses = []
        else:
            self.pulses = self._given_pulses(disturbance)
        self._tabulate_pulses()
        rows.window[0] = _NO_WINDOW  # (step 0 lies in no window: a check follows a pulse)
        rows.max_contact_force[0] = 0.0
        rows.pulses_checked[0] = 0
        rows.pulses_recovered[0] = 0
        rows.window_failed[0] = False
        rows.press_steps[0] = 0
        rows.press_contact_steps[0] = 0
        rows.marker_step[0] = 0
        if "qpos" in options:
            return validate_qpos(options["qpos"], arm, "options['qpos']")
        return start_qpos.copy()

    def _tabulate_pulses(self) -> None:
        """The episode's pulses as per-step lookups: the force to write where it changes (the
        step's force holds until the next change) and the steps of the recovery windows (both
        for `before_step`), and in row 0 of `rows` the magnitude the arm felt during the step
        that ended at each step.

        The windows never overlap: a sampled pulse's steps and its window are placed where no
        other's lie (`_sample_pulses`); a given pulse's window ends before the next pulse
        starts, and the next pulse's window starts after that (`_given_pulses`). So a step lies
        in one window at most, and the one pending failure flag is that window's."""
        steps = self.episode_steps + 1
        # One row per step, and a zero row after the last: no force beyond the schedule.
        schedule = np.zeros((steps + 1, 3))
        for pulse in self.pulses:
            schedule[pulse.start : min(pulse.stop, steps)] += pulse.force
        before = np.vstack((np.zeros((1, 3)), schedule[:-1]))  # data.xfrc_applied is 0 at reset
        changed = np.flatnonzero((schedule != before).any(axis=1))
        self._force_changes = {int(k): schedule[k].copy() for k in changed}
        # The step that ends at step k ran under the force of step k - 1 (none before step 0).
        felt = np.vstack((np.zeros((1, 3)), schedule[:-1]))
        rows = self.rows
        rows.table[0, :-1, _FELT] = np.sqrt(np.vecdot(felt, felt))
        rows.table[0, -1, _FELT] = 0.0
        # The recovery windows' steps, check..until (none where a given pulse's next one starts
        # before its check). A given pulse's window may lie past the episode's end (a raw env
        # stepped on past it judges it there), so they are kept by step, not in a table.
        self._window_steps: dict[int, int] = {}
        for pulse in self.pulses:
            for step in range(pulse.check, pulse.until + 1):
                self._window_steps[step] = _WINDOW_END if step == pulse.until else _IN_WINDOW

    def _reference_option(
        self, value: Mapping[str, ArrayLike] | None, arm: Arm
    ) -> dict[str, np.ndarray]:
        if value is None:
            return {}
        option_keys(
            value,
            tuple(REFERENCE_KEYS),
            name="options['reference']",
            unknown_label="options['reference'] key(s)",
        )
        given: dict[str, np.ndarray] = {}
        for key, item in value.items():
            name = f"options['reference'][{key!r}]"
            if key == "start_qpos":
                given[key] = validate_qpos(item, arm, name)
            else:  # a displacement in the surface's plane (the normal component is dropped)
                vector = as_position(item, name)
                given[key] = vector - (vector @ self.surface.normal) * self.surface.normal
        return given

    def _tangent(self, rng: np.random.Generator, length: float) -> np.ndarray:
        angle = rng.uniform(0.0, 2.0 * np.pi)
        return length * (
            np.cos(angle) * self.surface.tangents[0] + np.sin(angle) * self.surface.tangents[1]
        )

    def waypoints_from(
        self, start: np.ndarray, free_move: np.ndarray, slide: np.ndarray
    ) -> np.ndarray:
        """The six waypoints of the reference from its start point and two tangent moves."""
        normal = self.surface.normal
        moved = start + free_move
        depth = float((moved - self.surface.point) @ normal)  # negative: outside
        w1 = moved + (-STANDOFF - depth) * normal
        w2 = w1 + (STANDOFF - CLEARANCE) * normal
        w3 = w1 + (STANDOFF + self.penetration) * normal
        w4 = w3 + slide
        w5 = w4 - (STANDOFF + self.penetration) * normal
        return np.array([start, w1, w2, w3, w4, w5])

    def _acceptable(self, waypoints: np.ndarray) -> bool:
        surface = self.surface
        depth = float((waypoints[0] - surface.point) @ surface.normal)
        if not (-0.3 <= depth <= -0.1):
            return False
        offsets = (waypoints - surface.point) @ surface.tangents.T
        if np.any(np.abs(offsets) > surface.extent - EDGE_MARGIN):
            return False
        workspace = self.workspace
        distances = np.linalg.norm(waypoints - workspace.shoulder, axis=1)
        return bool(
            np.all(waypoints[:, 2] >= 0.1)
            and np.all(distances <= workspace.outer_radius - 0.05)
            and np.all(distances >= workspace.inner_radius + 0.05)
            and np.all(np.hypot(waypoints[:, 0], waypoints[:, 1]) >= 0.3)
        )

    def _touches_nothing(self, q: np.ndarray) -> bool:
        self._scratch.qpos[:] = q
        mujoco.mj_fwdPosition(self._model, self._scratch)
        return self._scratch.ncon == 0

    def _sample_reference(
        self, rng: np.random.Generator, arm: Arm, given: dict[str, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray]:
        for _ in range(_MAX_TRIES):
            if "start_qpos" in given:
                start_qpos = given["start_qpos"]
            else:
                noise = rng.uniform(-self.init_qpos_noise, self.init_qpos_noise, size=arm.n)
                start_qpos = arm.clip_to_limits(self.surface.posture + noise)
            free_move = given.get("free_move")
            if free_move is None:
                free_move = self._tangent(rng, self.free_distance)
            slide = given.get("slide")
            if slide is None:
                slide = self._tangent(rng, self.slide_distance)
            waypoints = self.waypoints_from(arm.fk(start_qpos)[0], free_move, slide)
            if len(given) == len(REFERENCE_KEYS):
                return start_qpos, waypoints  # fully specified: the user's choice
            if self._acceptable(waypoints) and self._touches_nothing(start_qpos):
                return start_qpos, waypoints
        raise ValueError(
            "could not sample an impedance reference; loosen init_qpos_noise, free_distance, "
            "slide_distance, penetration or the given options['reference']"
        )

    def _depth(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of points into the surface's plane (negative: outside)."""
        return (points - self.surface.point) @ self.surface.normal

    def _free_mask(self, reference: np.ndarray) -> np.ndarray:
        """Per point of the reference: whether it is in free motion (always, without a
        surface)."""
        if self.surface_name is None:
            return np.ones(len(reference), dtype=bool)
        return self._depth(reference) < -FREE_MARGIN

    def _press_mask(self, reference: np.ndarray) -> np.ndarray:
        """Per point of the reference: whether it lies at least half the penetration inside the
        surface (a press step: there the arm is asked to touch it); never without a surface."""
        if self.surface_name is None:
            return np.zeros(len(reference), dtype=bool)
        return self._depth(reference) >= 0.5 * self.penetration

    def _sample_pulses(self, rng: np.random.Generator, free: np.ndarray) -> list[Pulse]:
        """`num_pulses` pulses placed where the pulse and its recovery lie in free motion (`free`:
        per env step) and clear of the other pulses'."""
        recovery = round(self.recovery_time / self._dt)
        hold = round(self.recovery_hold / self._dt)
        busy = ~free
        pulses: list[Pulse] = []
        for _ in range(self.num_pulses):
            length = max(1, round(rng.uniform(*self.pulse_duration) / self._dt))
            # The pulse's steps, the time to come back, then the recovery window.
            window = length + recovery + hold + 1
            if window > busy.size:
                break
            blocked = np.convolve(busy.astype(np.int64), np.ones(window, dtype=np.int64), "valid")
            starts = np.flatnonzero(blocked == 0)
            direction = rng.normal(size=3)
            direction /= np.linalg.norm(direction)
            magnitude = rng.uniform(*self.pulse_force)
            if starts.size == 0:
                continue
            start = int(rng.choice(starts))
            busy[start : start + window] = True
            check = start + length + recovery
            pulses.append(Pulse(start, start + length, magnitude * direction, check, check + hold))
        return sorted(pulses, key=lambda pulse: pulse.start)

    def _given_pulses(self, value: Sequence[Mapping[str, Any]]) -> list[Pulse]:
        if not isinstance(value, (list, tuple)):
            raise TypeError(
                "options['disturbance'] must be True (random pulses), False (none) or a list of "
                f"dicts with keys {list(PULSE_KEYS)}, got {value!r}"
            )
        recovery = round(self.recovery_time / self._dt)
        hold = round(self.recovery_hold / self._dt)
        pulses = []
        for index, item in enumerate(value):
            name = f"options['disturbance'][{index}]"
            if not isinstance(item, dict) or set(item) != set(PULSE_KEYS):
                raise ValueError(
                    f"{name} must be a dict with keys {list(PULSE_KEYS)}, got {item!r}"
                )
            start = round(non_negative_number(f"{name}['time']", item["time"]) / self._dt)
            length = max(
                1, round(positive_number(f"{name}['duration']", item["duration"]) / self._dt)
            )
            force = as_position(item["force"], f"{name}['force']")
            check = start + length + recovery
            pulses.append(Pulse(start, start + length, force, check, check + hold))
        pulses.sort(key=lambda pulse: pulse.start)
        # A window ends where the next pulse starts. A pulse followed by another before its
        # check step has no window: the arm is pushed again before it had to be back, and the
        # next pulse's window judges the recovery from both.
        for pulse, following in itertools.pairwise(pulses):
            pulse.until = min(pulse.until, following.start - 1)
        return pulses

    # --------------------------------------------------------------- per step
    # The env calls `before_step` (per arm), then, after the physics, `evaluate` (over rows).
    def _step_index(self, time: float) -> int:
        return round(time / self._dt)

    def before_step(self, data: mujoco.MjData, time: float) -> None:
        """Apply the pulse force of the step that starts at `time` to the flange body, written
        where the schedule changes (the task owns `data.xfrc_applied[flange, :3]`; a value
        written there by anyone else holds until the schedule's next change), and note in
        `rows.window` the recovery window of the step it ends at, which `evaluate` judges."""
        step = self._step_index(time)
        force = self._force_changes.get(step)
        if force is not None:
            data.xfrc_applied[self._flange, :3] = force
        self.rows.window[0] = self._window_steps.get(step + 1, _NO_WINDOW)

    def evaluate(
        self,
        rows: EpisodeRows,
        state: ArmState,
        action: np.ndarray | None,
        sensordata: np.ndarray | None,
    ) -> Evaluation:
        """Score n arms: the contact forces of the step's substeps (`sensordata`, (n, substeps,
        nsensordata); at a reset, `action` None, the reset state's one reading), the external
        force felt during the step, the joint torques' effort, the tool's tilt, the position
        error (judged in the recovery windows) and the reward, success and truncation (`hold`
        seconds after the reference's last segment). Updates the rows' statistics (the largest
        contact force, the pulses checked and recovered)."""
        # (reads_sensors and reads_joint_torque: sensordata and state.joint_torque are arrays)
        force = sensordata[:, :, self._force_entries]  # type: ignore[index]
        forces = np.sqrt(np.vecdot(force, force))  # (n, substeps)
        # (contact: a view of this call's own forces, which no later step overwrites)
        contact, peak = forces[:, -1], forces.max(axis=1)
        # (fmax: a NaN reading leaves the largest as it is, as `if peak > largest` did)
        np.fmax(rows.max_contact_force, peak, out=rows.max_contact_force)
        effort = sum_of_squares(state.joint_torque * self._inverse_torque_limits)  # type: ignore[operator]
        step = np.rint(state.time / self._dt).astype(np.int64)
        # (the table's last row past the end: the reference's last, no felt force)
        k = np.minimum(step, rows.table.shape[1] - 1)
        # This step's: p0, its velocity, the phase, free motion, the felt force.
        reference = rows.table[np.arange(k.shape[0]), k]
        free = reference[:, _FREE] != 0.0
        touching = peak > 0.0
        pressing = reference[:, _PRESS] != 0.0
        rows.press_steps += pressing
        rows.press_contact_steps += pressing & touching
        offset = state.ee_pos - reference[:, :3]
        distance = norm3(offset)
        if free.all():  # (every arm in free motion, as most steps are: both are the distance)
            error = scored = distance
        else:  # in or near the surface, with contact, only the error along it counts
            normal = self.surface.normal
            tangential = offset - np.vecdot(offset, normal)[:, None] * normal
            error = np.where(free, distance, np.sqrt(sum_of_squares(offset)))
            scored = np.where(~free & touching, np.sqrt(sum_of_squares(tangential)), error)
        # (only a step in a recovery window has anything to judge)
        if rows.window.any():
            self._judge_windows(rows, error)
        # (math.acos: numpy's arccos may be a vectorised approximation, not the C library's.)
        cosine = clip(np.vecdot(state.ee_rot[:, :, 2], self.surface.normal), -1.0, 1.0)
        tilt = np.array([math.acos(value) for value in cosine.tolist()])
        reward_position = -scored
        reward_force = -np.fmax(peak - self.force_limit, 0.0)  # (Python's max(0.0, x), NaN too)
        reward_effort = -effort
        info: dict[str, np.ndarray] = {
            "reward_position": reward_position,
            "reward_force": reward_force,
            "reward_effort": reward_effort,
            "position_error": error,
            "contact_force": contact,
            "contact_force_peak": peak,
            "max_contact_force": rows.max_contact_force.copy(),
            "external_force": reference[:, _FELT],
            "tool_tilt": tilt,
            "free_motion": free,
            "pulses_recovered": rows.pulses_recovered.copy(),
            "pulses_checked": rows.pulses_checked.copy(),
            "pressing": pressing,
            "press_steps": rows.press_steps.copy(),
            "press_contact_steps": rows.press_contact_steps.copy(),
            "phase": reference[:, _PHASE],
            "is_success": (
                (rows.max_contact_force <= self.force_limit)
                & (rows.pulses_recovered == rows.pulses_checked)
                & ~rows.window_failed
                # (not yet, while the press is ahead: an episode cut short before it fails)
                & (step > rows.last_press_step)
                & (rows.press_contact_steps >= self.min_contact_fraction * rows.press_steps)
            ),
        }
        if action is not None:  # (a reset has no substeps: its one force is the reset state's)
            info["contact_force_substeps"] = forces
        reward = (
            self.position_weight * reward_position
            + self.force_weight * reward_force
            + self.effort_weight * reward_effort
        )
        observation = np.concatenate((state.vector, reference[:, :_FREE]), axis=1)
        rows.marker_step[...] = k
        truncated = step >= rows.truncation_steps
        return Evaluation(observation, reward, np.zeros(k.shape, dtype=bool), truncated, info)

    def _judge_windows(self, rows: EpisodeRows, error: np.ndarray) -> None:
        """Count a pulse as checked when its recovery window ends, and as recovered if the
        position error stayed within the return tolerance at every step of it. A window that
        has failed counts against the success at once (the pending flag, until its end)."""
        rows.window_failed |= (rows.window != _NO_WINDOW) & (error > self.return_tolerance)
        end = rows.window == _WINDOW_END
        rows.pulses_checked += end
        rows.pulses_recovered += end & ~rows.window_failed
        rows.window_failed &= ~end  # judged: no longer pending

    def marker_position(self) -> np.ndarray | None:
        """p0 at the last measured state (drawn beside the arm)."""
        if self.path is None:
            return None
        reference = self.ee_reference()  # (past the end: the last step's)
        return reference[min(int(self.rows.marker_step[0]), len(reference) - 1)]

    def ee_reference(self) -> np.ndarray:
        """The episode's p0 at every step (steps, 3)."""
        return self.rows.table[0, :-1, :3]


#: Where a row of the reference table holds the phase, the free-motion flag and the felt force.
_PHASE, _FREE, _FELT, _PRESS = 6, 7, 8, 9
#: `mjtSensorContactReduce`'s netforce: one synthetic contact with the matched contacts' net force.
_NETFORCE = 3


def _arm_root(spec: mujoco.MjSpec) -> str:
    """The name of the arm's root body: the world's child above the joint the first actuator
    drives."""
    if not spec.actuators:
        raise ValueError("ImpedanceTask needs an actuated arm in the scene; it has no actuator")
    body = spec.joint(spec.actuators[0].target).parent
    while body.parent is not None and body.parent.name != spec.worldbody.name:
        body = body.parent
    return body.name
