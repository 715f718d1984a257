"""`ArmEnv`: one Gymnasium env class = an `Arm` + a task + a control mode, on one MuJoCo model.

The env owns the simulation (`model`, `data`, as in Gymnasium's `MujocoEnv`); the task decides
what is asked and how it is scored; the control mode turns actions into joint torques. The env
also keeps `arm`, an `Arm` on a copy of the model as compiled (the nominal world: a perturbation,
`arm_envs.perturbations`, changes `model` and never `arm`) with its own `MjData`, so code that
needs the arm's kinematics or nominal dynamics (the control modes, the tasks' sampling) never
disturbs the simulation and never sees the perturbed world.

Timing: physics at 2 ms (the MJCF's timestep), `frame_skip` = 10 substeps per env step, so the
agent acts at 50 Hz (`env.dt` = 0.02 s). All three control modes are stable at that rate: torque
mode through the drives' damping and the implicitfast integrator, the position modes because their
PD servos run inside MuJoCo at every 2 ms substep.
"""

from __future__ import annotations

import copy
import inspect
import math
import os
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, cast

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike

from arm_envs import checks
from arm_envs.control import CONTROL_MODES, ControlMode, make_control
from arm_envs.limits import ArmLimits, LimitVerdicts, judge
from arm_envs.numeric import clip
from arm_envs.perturbations import (
    SURFACE_FIELDS,
    MeasurementNoise,
    Perturbation,
    PerturbedWorld,
    add_payload_body,
    checked,
    checked_randomization,
    perturbation_rngs,
)
from arm_envs.physics import StepPhysics, StepRecords
from arm_envs.robot import SCENE_XML, Arm
from arm_envs.tasks.base import ArmState, EpisodeRows, Evaluation, Task
from arm_envs.tasks.impedance import SURFACE_GEOM, ImpedanceTask
from arm_envs.tasks.reach import ReachTask
from arm_envs.tasks.track import TrackTask
from arm_envs.workspace import Workspace

if TYPE_CHECKING:
    from gymnasium.envs.mujoco.mujoco_rendering import MujocoRenderer

#: The free camera of reach and track: far enough back that the arm and the marker at every
#: sampled target / reference point stay inside a square frame (tests/test_gym_conventions.py
#: projects them over 50 seeds).
DEFAULT_CAMERA_CONFIG = {
    "distance": 2.8,
    "azimuth": 140.0,
    "elevation": -20.0,
    "lookat": np.array([0.0, 0.0, 0.5]),
}
#: The impedance env's (table): its reference stays near the table, so a closer view frames it.
IMPEDANCE_CAMERA_CONFIG = {
    "distance": 2.2,
    "azimuth": 140.0,
    "elevation": -20.0,
    "lookat": np.array([0.2, 0.0, 0.5]),
}
#: A side view for the impedance env's wall, which hides the arm from the default camera.
WALL_CAMERA_CONFIG = {
    "distance": 2.2,
    "azimuth": 90.0,
    "elevation": -20.0,
    "lookat": np.array([0.4, 0.0, 0.5]),
}
#: The camera settings that place the view (checked finite: see `ArmEnv.__init__`).
CAMERA_POSE_KEYS = frozenset({"distance", "azimuth", "elevation", "lookat"})
_DIVERGENCE_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)
_BAD_QPOS, _BAD_QVEL, _BAD_QACC = (int(kind) for kind in _DIVERGENCE_WARNINGS)
#: A step's outcome as `ArmEnv.step` returns it: (observation, reward, terminated, truncated, info).
StepOutcome = tuple[Any, float, bool, bool, dict[str, Any]]
#: The MuJoCo state `ArmEnv.get_state` saves: the whole physics state and the user inputs
#: (controls, applied forces, mocap poses, ...).
SAVED_STATE = int(mujoco.mjtState.mjSTATE_FULLPHYSICS | mujoco.mjtState.mjSTATE_USER)


def diverging(data: mujoco.MjData) -> bool:
    """Whether MuJoCo flagged `data`'s state as diverging (bad qpos, qvel or qacc warnings):
    one read of the warning counts, cheap enough for every step."""
    warnings = data.warning.number
    return bool(warnings[_BAD_QPOS] or warnings[_BAD_QVEL] or warnings[_BAD_QACC])


class StateReader:
    """Copies an arm's measured state out of `data` in one numpy gather per call: one row of
    [qpos, qvel, site_xpos[site], 3 unset entries (the ee velocity, which the env derives),
    site_xmat[site] (9), and qfrc_actuator where `joint_torque`], the `ArmState` layout.

    One `take` on a flat view of MjData's memory, instead of six copies and a concatenation
    (`benchmarks/bench_tricks.py` measures what it buys). The view is bookkeeping only: the
    gather reads exactly the elements of those fields, at their own addresses, which MuJoCo
    keeps for the data's lifetime (its arrays live in one buffer allocated with it). Pickling
    rebuilds the reader on the unpickled data.
    """

    def __init__(self, data: mujoco.MjData, site_id: int, joint_torque: bool) -> None:
        self._data, self._site_id, self._joint_torque = data, int(site_id), bool(joint_torque)
        parts = [data.qpos, data.qvel, data.site_xpos[site_id], data.site_xmat[site_id]]
        if joint_torque:
            parts.append(data.qfrc_actuator)
        addresses = [part.__array_interface__["data"][0] for part in parts]
        base = parts[int(np.argmin(addresses))]
        offsets = [(address - min(addresses)) // 8 for address in addresses]
        span = max(offset + part.size for offset, part in zip(offsets, parts, strict=True))
        self._flat = np.lib.stride_tricks.as_strided(
            base, shape=(span,), strides=(8,), writeable=False
        )
        index = [offset + np.arange(part.size) for offset, part in zip(offsets, parts, strict=True)]
        # The ee velocity's 3 entries gather the first element: any valid address will do.
        index.insert(3, np.zeros(3, dtype=np.int64))
        self._index = np.concatenate(index).astype(np.intp)
        self.size = self._index.size
        spare = parts[0].size + parts[1].size + 3
        known = np.ones(self.size, dtype=bool)
        known[spare : spare + 3] = False
        if any((address - min(addresses)) % 8 for address in addresses) or not np.array_equal(
            self.read()[known], np.concatenate(parts)
        ):
            raise RuntimeError("MjData's arrays are not float64-aligned in one buffer")

    def read(self, out: np.ndarray | None = None) -> np.ndarray:
        """The state row (a fresh float64 array, or written into `out`)."""
        return self._flat.take(self._index, out=out)

    def __reduce__(self) -> tuple[type, tuple[mujoco.MjData, int, bool]]:
        return (StateReader, (self._data, self._site_id, self._joint_torque))


def state_of(rows: np.ndarray, nq: int, nv: int, time: np.ndarray, joint_torque: bool) -> ArmState:
    """The `ArmState` over `rows` ((n, size), `StateReader`'s layout): views of it."""
    ee = nq + nv
    return ArmState(
        q=rows[:, :nq],
        dq=rows[:, nq:ee],
        ee_pos=rows[:, ee : ee + 3],
        ee_vel=rows[:, ee + 3 : ee + 6],
        ee_rot=rows[:, ee + 6 : ee + 15].reshape(-1, 3, 3),
        joint_torque=rows[:, ee + 15 : ee + 15 + nv] if joint_torque else None,
        time=time,
        vector=rows[:, : ee + 6],
    )


@dataclass(frozen=True, eq=False)
class ArmEnvState:
    """A saved state of an `ArmEnv` mid-episode (`ArmEnv.get_state`), for `ArmEnv.set_state`.

    physics: MuJoCo's `SAVED_STATE` vector (mjSTATE_FULLPHYSICS | mjSTATE_USER: time, qpos,
        qvel, act, warm start, controls, applied forces, mocap poses, ...);
    episode: the Python side, deep copies: the task's per-episode attributes (its reference,
        clocks, statistics, last outcome), the control mode's (ee_delta's joint target), the
        env's last measured state and observation;
    rng: the env's `np_random` bit-generator state (None before the first seeded use);
    origin: what the state belongs to (the task's class and configuration, the control mode),
        checked when it is restored.

    Restoring never consumes it: one state can be restored any number of times.
    """

    physics: np.ndarray
    episode: tuple[Any, ...]
    rng: Mapping[str, Any] | None
    origin: tuple[Any, ...] = ()


class ArmEnv(gym.Env):
    """A task on the torque-controlled arm. Use the registered ids (`ArmReach-v0`, ...).

    Args:
        task: what the episode asks (see `arm_envs.tasks`).
        control_mode: "torque", "torque_gravcomp", "joint_position", "joint_delta" or
            "ee_delta" (see `arm_envs.control`).
        xml_file: the scene MJCF (default: the bundled iiwa 14 on a floor); it needs a site named
            `ee_site` and one actuator per joint.
        ee_site: the end-effector site.
        frame_skip: physics steps per env step.
        kp, kd: PD gains of the position modes (a number or one per joint).
        ee_max_step: the largest end-effector displacement per step in `ee_delta` mode (m).
        joint_max_step: the largest servo-target step per joint and env step in `joint_delta`
            mode (rad).
        safety_stop: end the episode (`terminated`, with `info["safety_stop"]` naming the joint
            and the limit) when a joint leaves its range or exceeds its velocity limit at any
            physics substep, as the robot's own safety controller would. Either way every
            step's info reports the violations (`arm_envs.limits`).
        perturbation: the simulated world's departure from the nominal arm in every episode
            (a dict of `arm_envs.perturbations.Perturbation` fields: payload, link masses and
            centres of mass, joint friction, torque gain, action delay, observation noise,
            contact; None: nominal). The controllers' models never see it.
        randomize: {field: (low, high)}: fields of the perturbation drawn per episode
            (domain randomisation), on top of `perturbation`. A reset's
            `options["perturbation"]` sets one episode's perturbation outright.
        render_mode: "human", "rgb_array" or "depth_array".
        width, height, camera_name, default_camera_config: offscreen rendering settings (the
            model's offscreen buffer grows to width x height where it is smaller).
        visual_options: MuJoCo visualisation flags ({mujoco.mjtVisFlag: bool}) for the
            renderer, as Gymnasium's MuJoCo v5 envs take them (`visual_options` can be set
            later too).

    State: `get_state()` saves everything the rest of the episode depends on (an
    `ArmEnvState`); `set_state(saved)` restores it, and the episode replays bit for bit.
    `set_state(qpos, qvel)` (Gymnasium's `MujocoEnv` signature) moves the arm only.

    Episode length (`follows_time_limit`): made by `gym.make`, only the TimeLimit ends an
    episode, so `max_episode_steps=N` is honoured whatever the task's reference lasts (past
    duration + hold the reference holds its final point; N=-1: no end); the registered
    `max_episode_steps` is the default reference's duration + hold. Constructed directly, a
    task with a reference (track, impedance) truncates at its own end, duration + hold.
    """

    # (no ClassVar: Gymnasium declares metadata an instance attribute, and __init__ sets it)
    metadata: dict[str, Any] = {  # noqa: RUF012
        "render_modes": ["human", "rgb_array", "depth_array"],
        "render_fps": 50,
    }

    def __init__(
        self,
        task: Task,
        control_mode: str = "torque",
        xml_file: str | Path | None = None,
        ee_site: str = "ee",
        frame_skip: int = 10,
        kp: float | ArrayLike | None = None,
        kd: float | ArrayLike | None = None,
        ee_max_step: float = 0.02,
        joint_max_step: float = 0.05,
        safety_stop: bool = False,
        perturbation: Perturbation | Mapping[str, Any] | None = None,
        randomize: Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        camera_name: str | None = None,
        default_camera_config: dict[str, Any] | None = None,
        visual_options: dict[int, bool] | None = None,
    ) -> None:
        visual_options = _checked_visual_options(visual_options)
        safety_stop = checks.boolean("safety_stop", safety_stop)
        frame_skip = checks.integer(
            "frame_skip", frame_skip, low=1, high=10_000, expected="an int in [1, 10000]"
        )
        if xml_file is not None:
            checks.instance("xml_file", xml_file, (str, Path), "a path (str or Path)")
        for name, value in (("width", width), ("height", height)):
            checks.integer(name, value, low=1, high=8192, expected="an int in [1, 8192] pixels")
        for name, text in (("ee_site", ee_site), ("camera_name", camera_name)):
            if text is not None:
                checks.instance(name, text, str, "a string")
        if default_camera_config is not None:
            if not isinstance(default_camera_config, dict):
                raise TypeError(
                    "default_camera_config must be a dict (distance, azimuth, elevation, lookat), "
                    f"got {type(default_camera_config).__name__}"
                )
            # Gymnasium's renderer sets each key as an attribute of mujoco.MjvCamera.
            valid = sorted(k for k in dir(mujoco.MjvCamera) if not k.startswith("_"))
            unknown = sorted(str(k) for k in default_camera_config if k not in valid)
            if unknown:
                raise ValueError(f"unknown default_camera_config key(s) {unknown}; valid: {valid}")
            # MuJoCo draws a non-finite camera pose as an all-black frame, without an error
            for key in CAMERA_POSE_KEYS & set(default_camera_config):
                checks.real_array(
                    f"default_camera_config[{key!r}]",
                    default_camera_config[key],
                    (3,) if key == "lookat" else (),
                    expected="a position (x, y, z) in m" if key == "lookat" else "a number",
                    restate=True,
                )
        if render_mode is not None and (
            not isinstance(render_mode, str) or render_mode not in self.metadata["render_modes"]
        ):
            raise ValueError(
                f"unknown render_mode {render_mode!r}; "
                f"valid: {self.metadata['render_modes']} or None"
            )
        xml = Path(SCENE_XML if xml_file is None else xml_file)
        if not xml.is_file():
            raise FileNotFoundError(f"xml_file not found: {xml}")

        self.task: Task = task
        #: The scene MJCF the model was compiled from (before the task's and control's edits).
        self.xml_file = xml
        self.frame_skip = int(frame_skip)
        if not isinstance(control_mode, str) or control_mode not in task.control_modes:
            # (a task whose variants differ names the variant for any refused mode)
            variant = task.control_modes is not type(task).control_modes
            if not variant and control_mode not in CONTROL_MODES:
                raise ValueError(
                    f"unknown control_mode {control_mode!r}; valid: {list(task.control_modes)}"
                )
            raise ValueError(
                f"control_mode {control_mode!r} is not available for {task.description}; "
                f"valid: {list(task.control_modes)}"
            )
        self.control_mode = control_mode
        spec = mujoco.MjSpec.from_file(str(xml))
        self.control: ControlMode = make_control(
            control_mode,
            arm_dofs=_count_dofs(spec),
            kp=kp,
            kd=kd,
            ee_max_step=ee_max_step,
            joint_max_step=joint_max_step,
        )
        task.build(spec)
        self.control.configure(spec)
        arm_dofs = _count_dofs(spec)
        #: Every episode's perturbation unless a reset's options or `randomize` say otherwise.
        self.perturbation = checked(perturbation, "perturbation", arm_dofs)
        #: The perturbation fields drawn per episode (`arm_envs.perturbations.Randomization`).
        self.randomization = checked_randomization(randomize)
        # (after the control mode's gravity compensation: the payload has none)
        _add_payload(spec, ee_site)
        delay_capacity = max(
            self.perturbation.delay_substeps(self.frame_skip),
            int(self.randomization.largest("action_delay")) * self.frame_skip
            + int(self.randomization.largest("substep_latency")),
        )
        if delay_capacity:
            # MuJoCo's actuator delay reads the controls from a history of this many samples
            for actuator in spec.actuators:
                actuator.nsample = delay_capacity + 2
        # No constraint-solver warm start: the next state is then a function of the physics
        # state (time, qpos, qvel, act) and the controls alone, so a saved state replays bit for
        # bit and the arms step on MuJoCo's batch threads (which start every rollout cold) bit
        # for bit as on their own data. It costs a few solver iterations while constraints are
        # active (contacts, joint limits).
        spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_WARMSTART
        self.model = spec.compile()
        # A frame larger than the offscreen buffer would come out black (as MujocoEnv does).
        offscreen = self.model.vis.global_
        offscreen.offwidth = max(int(offscreen.offwidth), int(width))
        offscreen.offheight = max(int(offscreen.offheight), int(height))
        self._dt = float(self.model.opt.timestep) * self.frame_skip
        self._data = mujoco.MjData(self.model)
        # (on a copy: the perturbations edit `model` in place, and what the control modes and the
        # tasks compute with the arm, such as a reference's feasibility, must stay nominal)
        self.arm = Arm(copy.deepcopy(self.model), ee_site=ee_site)
        if self.model.nu != self.arm.n:
            raise ValueError(
                f"xml_file must have one actuator per joint ({self.arm.n}), it has {self.model.nu}"
            )
        self.control.bind(self.arm, self._data)
        self.task.bind(self.model, self.arm, self.dt)
        surface_name = getattr(task, "surface_name", None)
        self._world = PerturbedWorld(
            self.model,
            arm_bodies=self.model.jnt_bodyid[self.model.dof_jntid],
            dof_ids=np.arange(self.model.nv),
            surface_geom=mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, SURFACE_GEOM),
            surface_normal=None if surface_name is None else task.surface.normal,  # type: ignore[attr-defined]
            delay_capacity=delay_capacity,
        )
        self._world.apply(self.perturbation, self.frame_skip)  # (refuses what cannot apply)
        surface_ranges = sorted(set(self.randomization.ranges) & set(SURFACE_FIELDS))
        if surface_ranges and self._world.surface_geom < 0:
            raise ValueError(
                f"randomize: {surface_ranges} act on the impedance task's surface; this env has "
                "none"
            )
        #: This episode's perturbation (set at every reset).
        self.episode_perturbation = self.perturbation
        #: The generators of the randomised draws and of the observation noise: independent of
        #: the task's (`np_random`) and of each other (made at a seeded reset).
        self._perturbation_rng: np.random.Generator | None = None
        self._noise_rng: np.random.Generator | None = None
        self._noise = MeasurementNoise(
            self.arm,
            self._dt,
            task.observation_layout,
            goal=isinstance(task.observation_space, spaces.Dict),
        )
        self.safety_stop = bool(safety_stop)
        #: The limits every physics substep is judged against (`arm_envs.limits`; views of
        #: `arm`'s arrays, so an edit made in place to them is judged from the next step on).
        self.limits = ArmLimits.of(self.model, self.arm)
        self.physics = StepPhysics(
            [self.model],
            self.frame_skip,
            record_sensors=task.reads_sensors,
            joint_torques=task.reads_joint_torque,
        )

        self.action_space: spaces.Box = self.control.action_space
        self.observation_space = self.task.observation_space
        self._action_shape = self.action_space.shape
        self._site_id = self.arm.site_id
        self._reader = StateReader(self._data, self._site_id, task.reads_joint_torque)
        #: The last measured state ((1, size), `StateReader`'s layout) and its time ((1,)), rows
        #: a vector env may share (`share_rows`).
        self.measured = np.zeros((1, self._reader.size))
        self.measured_time = np.zeros(1)
        self._needs_reset = True
        self._last_observation: Any = None
        #: Set by a vector env that holds this env's physics in its batch (`share_rows`): the
        #: call that brings `data` up to date.
        self._owner: Callable[[], None] | None = None
        nq, nv = self.model.nq, self.model.nv
        ee = nq + nv
        #: Where a `measured` row holds what.
        self.layout = StateLayout(
            nq,
            nv,
            ee_pos=slice(ee, ee + 3),
            ee_vel=slice(ee + 3, ee + 6),
            ee_rot=slice(ee + 6, ee + 15),
            joint_torque=slice(ee + 15, ee + 15 + nv),
            inverse_dt=1.0 / self._dt,
        )
        marker_body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "target")
        self._marker_mocap = int(self.model.body_mocapid[marker_body]) if marker_body >= 0 else -1

        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.dt)}
        self._renderer: MujocoRenderer | None = None
        self._render_kwargs: dict[str, Any] = {
            "default_cam_config": DEFAULT_CAMERA_CONFIG
            if default_camera_config is None
            else default_camera_config,
            "width": int(width),
            "height": int(height),
            "camera_name": camera_name,
            "visual_options": visual_options,
        }
        self._follows_time_limit: bool | None = None  # (None: decided at reset, by `spec`)
        if (
            camera_name is not None
            and mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera_name) < 0
        ):
            cameras = [self.model.camera(i).name for i in range(self.model.ncam)]
            raise ValueError(f"camera {camera_name!r} not found; available: {cameras}")

    # ------------------------------------------------------------ simulation
    @property
    def data(self) -> mujoco.MjData:
        """The simulation's `MjData` (as Gymnasium's `MujocoEnv.data`). A sub-env of a vector
        env keeps its physics in the vector env's batch between steps; reading `data` brings it
        up to date there first (and the next vector step takes back what was written)."""
        if self._owner is not None:
            self._owner()
        return self._data

    def _sync(self) -> None:
        """Bring `data` up to date where a vector env holds the physics (see `data`)."""
        if self._owner is not None:
            self._owner()

    def __getstate__(self) -> dict[str, Any]:
        # A copy is a standalone env with the state as of now (not tied to a vector env).
        self._sync()
        state = dict(vars(self))
        state["_owner"] = None
        return state

    # ---------------------------------------------------------------- timing
    @property
    def dt(self) -> float:
        """Seconds per env step."""
        return self._dt

    # ------------------------------------------------------------------- API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        self._sync()
        super().reset(seed=seed)
        self._set_truncation()
        if seed is not None or self._perturbation_rng is None:
            self._perturbation_rng, self._noise_rng = perturbation_rngs(self.np_random)
        options, episode_perturbation = self._episode_perturbation(options)
        qpos = self.task.reset(self.np_random, self.arm, options)
        self._world.apply(episode_perturbation, self.frame_skip)
        self.episode_perturbation = episode_perturbation
        mujoco.mj_resetData(self.model, self._data)
        self._data.qpos[:] = qpos
        self.control.reset(qpos)
        if self._world.delay_capacity:
            held = self.control.hold_controls(qpos, self.arm.gravity(qpos))  # (nominal)
            self._world.hold_delayed_controls(self._data, held)
        self._place_marker()
        mujoco.mj_forward(self.model, self._data)
        self._reader.read(out=self.measured[0])
        self.measured[0, self.layout.ee_vel] = 0.0
        self.measured_time[0] = self._data.time
        self._needs_reset = False
        sensors = self._data.sensordata[None, None] if self.task.reads_sensors else None
        evaluation = self.task.evaluate(self.task.rows, self.state, None, sensors)
        assert self._noise_rng is not None  # (made above)
        self._noise.reset(episode_perturbation, self._noise_rng)
        self._last_observation = self._noise.corrupt(
            row_observation(evaluation.observation, 0), first=True
        )
        info = row_info(evaluation.info, 0)
        for term in self.task.reward_terms:
            del info[term]
        if self.render_mode == "human":
            self.render()
        return self._last_observation, info

    def _episode_perturbation(
        self, options: dict[str, Any] | None
    ) -> tuple[dict[str, Any] | None, Perturbation]:
        """The task's options (without "perturbation") and the episode's perturbation: the
        options' where given, else `perturbation` with the `randomize` fields drawn."""
        assert self._perturbation_rng is not None  # (made by reset before)
        if isinstance(options, dict) and "perturbation" in options:
            options = dict(options)
            given = options.pop("perturbation")
            return options, checked(given, "options['perturbation']", self.arm.n)
        if not self.randomization.ranges:
            return options, self.perturbation
        drawn = self.randomization.sample(self._perturbation_rng, self.perturbation, self.arm.n)
        return options, drawn

    @property
    def noisy_observations(self) -> bool:
        """Whether this episode's observations carry measurement noise."""
        return self._noise.active

    def observe_noisily(self, observation: Any) -> Any:
        """A step's observation (one arm's) as the episode's noisy sensors give it, written in
        place (unchanged without observation noise); for a vector env's rows."""
        return self._noise.corrupt(observation, first=False)

    @property
    def state(self) -> ArmState:
        """The last measured state, as a batch of one arm (views of `measured`)."""
        model = self.model
        return state_of(
            self.measured, model.nq, model.nv, self.measured_time, self.task.reads_joint_torque
        )

    # ---------------------------------------------------------- episode end
    @property
    def follows_time_limit(self) -> bool:
        """Whether a time limit alone ends the episode (the task never truncates it itself; past
        its reference's end, duration + hold, the reference holds its final point). By default
        True for an env made by `gym.make` (which applies `max_episode_steps` as a TimeLimit;
        `env.spec` is set) and for the sub-envs of an `ArmVectorEnv` with a
        `max_episode_steps`; False for an env constructed directly, whose task truncates at
        its own end. (A task without a reference, reach, never truncates itself.)"""
        if self._follows_time_limit is None:
            return self.spec is not None
        return self._follows_time_limit

    @follows_time_limit.setter
    def follows_time_limit(self, value: bool) -> None:
        self._follows_time_limit = checks.boolean("follows_time_limit", value)
        self._set_truncation()

    def _set_truncation(self) -> None:
        # (in the task's rows, so that every arm of a vector env follows its own setting)
        rows = self.task.rows
        if "truncation_steps" in rows.names:
            own = self.task.episode_steps
            rows.truncation_steps[0] = sys.maxsize if self.follows_time_limit else own

    # ------------------------------------------------------------- rendering
    @property
    def default_camera_config(self) -> dict[str, Any]:
        """The free camera the renderer draws from (distance, azimuth, elevation, lookat), as
        Gymnasium's renderer sets it on a `mujoco.MjvCamera` (a copy)."""
        config = self._render_kwargs["default_cam_config"]
        return {
            key: np.array(value) if isinstance(value, np.ndarray) else value
            for key, value in config.items()
        }

    @property
    def render_size(self) -> tuple[int, int]:
        """(width, height) of an offscreen frame, in pixels."""
        return self._render_kwargs["width"], self._render_kwargs["height"]

    @property
    def visual_options(self) -> dict[int, bool]:
        """MuJoCo visualisation flags ({mujoco.mjtVisFlag: bool}) the renderer applies (a
        copy). Setting them takes effect from the next frame (the renderer is made anew)."""
        return dict(self._render_kwargs["visual_options"])

    @visual_options.setter
    def visual_options(self, options: dict[int, bool] | None) -> None:
        self._render_kwargs["visual_options"] = _checked_visual_options(options)
        self.close()  # the next render makes the renderer with them

    # ----------------------------------------------------------------- state
    def get_state(self) -> ArmEnvState:
        """The env's state mid-episode (after a reset or step): the MuJoCo physics state and
        user inputs (`SAVED_STATE`), the control mode's servo target (ee_delta), the task's
        episode (its rows and per-episode attributes), the last measured state and observation
        and `np_random`. `set_state(saved)` restores it into this env (or one made with the
        same arguments): the same actions then give the same observations, rewards and infos
        bit for bit. (Wrappers keep their own state: a TimeLimit's step count is not the env's
        to save.)"""
        self._sync()
        if self._needs_reset:
            raise gym.error.ResetNeeded("call reset() before get_state()")
        physics = np.empty(mujoco.mj_stateSize(self.model, SAVED_STATE))
        mujoco.mj_getState(self.model, self._data, physics, SAVED_STATE)
        episode = copy.deepcopy(
            (
                _episode_attributes(self.task),
                self.task.rows.snapshot(),
                _episode_attributes(self.control),
                self.measured.copy(),
                self.measured_time.copy(),
                self._last_observation,
                (
                    self.episode_perturbation,
                    _generator_state(self._perturbation_rng),
                    _episode_attributes(self._noise),
                ),
            ),
            self._shared_memo(),
        )
        rng = None
        if self._np_random is not None:
            rng = copy.deepcopy(self._np_random.bit_generator.state)
        return ArmEnvState(physics, episode, rng, self._state_origin())

    def _state_origin(self) -> tuple[Any, ...]:
        """What a saved state must match to be restored here: the task's class, its surface or
        reference kind where it has one, and the control mode."""
        task = self.task
        return (
            type(task).__name__,
            getattr(task, "surface_name", None),
            getattr(task, "reference", None),
            self.control_mode,
        )

    def _shared_memo(self) -> dict[int, Any]:
        """deepcopy's memo for the objects a state shares with the env rather than copies."""
        shared = [self, self.task, self.control, self.model, self._data, self.arm]
        return {id(item): item for item in shared}

    def _restore_state(self, saved: ArmEnvState) -> None:
        if self._needs_reset:
            raise gym.error.ResetNeeded(
                "call reset() once before set_state(saved): the task makes its episode's "
                "attributes at reset"
            )
        if saved.origin != self._state_origin():
            raise ValueError(
                f"this state was saved from a different env: {saved.origin} (task, surface, "
                f"reference, control mode), this env is {self._state_origin()}"
            )
        physics = np.asarray(saved.physics)
        size = mujoco.mj_stateSize(self.model, SAVED_STATE)
        if (
            physics.shape != (size,)
            or len(saved.episode) != 7
            or set(saved.episode[0]) != set(_episode_attributes(self.task))
        ):
            raise ValueError(
                f"this state was saved from a different env (physics state of {physics.shape} "
                f"values, this env's has {size}; or another task)"
            )
        task, rows, control, measured, measured_time, observation, world = copy.deepcopy(
            saved.episode, self._shared_memo()
        )
        perturbation, generator, noise = world
        self._world.apply(perturbation, self.frame_skip)
        self.episode_perturbation = perturbation
        if generator is not None:
            self._perturbation_rng = np.random.Generator(np.random.PCG64())
            self._perturbation_rng.bit_generator.state = generator
        vars(self._noise).update(noise)  # (its generator's state included)
        self._noise_rng = self._noise.rng
        mujoco.mj_setState(self.model, self._data, physics, SAVED_STATE)
        vars(self.task).update(task)
        self.task.rows.restore(rows)
        vars(self.control).update(control)
        self.measured[...] = measured
        self.measured_time[...] = measured_time
        self._last_observation = observation
        if saved.rng is not None:
            self.np_random.bit_generator.state = copy.deepcopy(saved.rng)
        # The truncation belongs to this env (a time limit or the task's own end), not to the
        # env that saved the state.
        self._set_truncation()
        # The stages a step computes at its final state, for what reads `data` before the next
        # step (a frame, the controls).
        self.physics.final_stages(self.model, self._data)

    def set_state(self, qpos: Any, qvel: Any = None) -> None:
        """`set_state(saved)`: restore an `ArmEnvState` from `get_state` (the whole episode's
        state, see there). `set_state(qpos, qvel)`: put the arm at joint positions `qpos` and
        velocities `qvel` mid-episode (as Gymnasium's `MujocoEnv.set_state`); the episode, its
        task, its clock and the control mode's servo target go on.

        Use this rather than writing `env.unwrapped.data` directly: the env's measured state
        (which the next step's controls and velocities start from) follows. The values only
        need to be finite: MuJoCo's own checks in the next step judge whether the simulation
        can go on from them. (Edits of `model` act from the next step's first substep.)
        """
        self._sync()
        if isinstance(qpos, ArmEnvState):
            if qvel is not None:
                raise TypeError("set_state(saved) takes no qvel: the saved state has it")
            self._restore_state(qpos)
            return
        if qvel is None:
            raise TypeError(
                "set_state takes (qpos, qvel) or a state from get_state(), got one "
                f"{type(qpos).__name__}"
            )
        if self._needs_reset:
            raise gym.error.ResetNeeded("call reset() before set_state()")
        model, data = self.model, self._data
        values = []
        for name, value, size in (("qpos", qpos, model.nq), ("qvel", qvel, model.nv)):
            array = checks.real_array(name, value, dtype=None, finite=False).astype(np.float64)
            if array.shape != (size,):
                raise ValueError(f"{name} must have shape ({size},), got shape {array.shape}")
            if not np.isfinite(array).all():
                raise ValueError(f"{name} must be finite, got {array.tolist()}")
            values.append(array)
        data.qpos[:], data.qvel[:] = values
        mujoco.mj_forward(model, data)
        velocity = np.zeros(6)  # [angular; linear] in the world frame
        mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_SITE, self._site_id, velocity, 0)
        self._reader.read(out=self.measured[0])
        self.measured[0, self.layout.ee_vel] = velocity[3:]

    def step(self, action: Any) -> StepOutcome:
        """Gymnasium's step: `begin_step` (the action's checks, the controls, the task's
        inputs), the physics (`StepPhysics`), `end_step` (the measurement and the score)."""
        self._sync()
        action = self.begin_step(action)
        records = self.physics.step((self.model,), (self._data,))
        return self.end_step(action, records)

    def begin_step(self, action: Any) -> np.ndarray:
        """The first part of a step: validate `action` (the errors `step` raises) and write the
        controls and the task's inputs into `data` (`apply_action`). Returns the action as the
        step applies it (float64, clipped to [-1, 1]), which `end_step` takes."""
        if self._needs_reset:
            raise gym.error.ResetNeeded("call reset() before step()")
        action = self._validate_action(action)
        self.apply_action(action)
        return action

    def apply_action(self, action: np.ndarray) -> None:
        """Write the controls for a checked action (float64, clipped to [-1, 1]) and the
        task's inputs (its external forces) into `data`, for the next step's physics."""
        self.control.apply(action, self.measured[0, : self.model.nq])
        self.task.before_step(self._data, float(self.measured_time[0]))

    def end_step(self, action: np.ndarray, records: StepRecords) -> StepOutcome:
        """The last part of a step, after its physics: measure the final state, score it
        (`score_arms` for a batch of one) and judge its substeps' limits; returns what `step`
        returns."""
        fresh = self._reader.read()[None]
        times = np.array([self._data.time])
        # (MuJoCo's warnings settle an episode's first step: see `score_arms`)
        warned = np.array([diverging(self._data)]) if self.measured_time[0] == 0.0 else None
        scored = score_arms(
            self.task,
            self.task.rows,
            action[None],
            records,
            self.limits,
            fresh,
            times,
            warned,
            self.measured,
            self.measured_time,
            self.layout,
        )
        if scored.diverged:
            return self.diverged_outcome(self._last_observation)
        evaluation, verdicts = scored.evaluation, scored.verdicts
        observation = self._noise.corrupt(row_observation(evaluation.observation, 0), first=False)
        info = row_info(evaluation.info, 0)
        info.update(verdicts.info(0))
        terminated = bool(evaluation.terminated[0])
        if self.safety_stop:
            violation = verdicts.violation(0, self._data.time)
            if violation is not None:
                info["safety_stop"] = violation
                terminated = True
        self._last_observation = observation
        if self.render_mode == "human":
            self.render()
        return (
            observation,
            float(evaluation.reward[0]),
            terminated,
            bool(evaluation.truncated[0]),
            info,
        )

    def render(self) -> np.ndarray | None:
        self._sync()
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode to gym.make")
            return None
        if self.render_mode == "human" and _no_display():
            raise RuntimeError(
                "render_mode='human' opens a window and needs a display (DISPLAY or "
                "WAYLAND_DISPLAY is unset); use render_mode='rgb_array' or 'depth_array' offscreen"
            )
        if self.task.moving_marker and not self._needs_reset:
            self._place_marker()
            # The marker body's pose for the frame; the arm's kinematics come out bit for bit
            # the same (mj_kinematics is a function of qpos and the mocap poses only).
            mujoco.mj_kinematics(self.model, self._data)
        width, height = self.render_size
        offscreen = self.model.vis.global_
        if offscreen.offwidth < width or offscreen.offheight < height:
            # The buffer was shrunk after construction (the model is public): a frame larger
            # than it comes out black beyond it. Grow it back and make the renderer anew (its
            # context takes the buffer's size when it is made).
            offscreen.offwidth = max(int(offscreen.offwidth), width)
            offscreen.offheight = max(int(offscreen.offheight), height)
            self.close()
        if self._renderer is None:
            from gymnasium.envs.mujoco.mujoco_rendering import MujocoRenderer

            self._renderer = MujocoRenderer(self.model, self._data, **self._render_kwargs)
        return self._renderer.render(self.render_mode)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # --------------------------------------------------------------- helpers
    def _validate_action(self, action: Any) -> np.ndarray:
        """A finite float64 action of the right shape, clipped to [-1, 1] (so the effort terms
        of the reward see what was applied), or a clear error."""
        if (
            type(action) is np.ndarray
            and action.dtype.kind == "f"
            and action.shape == self._action_shape
        ):
            array = action  # the fast path: what policies and agents send
        else:
            array = self._convert_action(action)
        clipped = array.astype(np.float64)  # a copy: the caller's array is never written
        # x.x is finite when every entry is: one C call, which (unlike numpy's) raises no
        # floating-point warnings; squares that overflow (entries beyond ~1e154) take the exact
        # test.
        if not math.isfinite(mujoco.mju_dot(clipped, clipped)) and not np.isfinite(array).all():
            raise ValueError(f"action must be finite, got {array.tolist()}")
        return clip(clipped, -1.0, 1.0, out=clipped)

    def _convert_action(self, action: Any) -> np.ndarray:
        """Any real array-like as a float64 array of the action shape, or a clear error."""
        raw = checks.real_array("action", action, dtype=None, finite=False)
        try:
            array = raw.astype(np.float64)
        except (TypeError, ValueError, OverflowError) as error:
            raise TypeError(
                f"action must be numeric with shape {self._action_shape}, got {action!r}"
            ) from error
        if array.shape != self._action_shape:
            raise ValueError(
                f"action must have shape {self._action_shape} for control_mode="
                f"{self.control_mode!r}, got shape {array.shape}"
            )
        return array

    def _place_marker(self) -> None:
        if self._marker_mocap < 0:
            return
        position = self.task.marker_position()
        if position is None:
            position = np.array([0.0, 0.0, -10.0])  # out of sight, under the floor
        self._data.mocap_pos[self._marker_mocap] = position

    def _divergence_reason(self) -> str:
        """Which MuJoCo instability warning fired. MuJoCo checks qpos, qvel and qacc for NaN and
        values beyond mjMAXVAL at every step and resets the data when it finds one, so these
        warnings catch every non-finite state too."""
        fired = [kind.name for kind in _DIVERGENCE_WARNINGS if self._data.warning[kind].number]
        return f"MuJoCo warning {', '.join(fired)} by t={self._data.time:.3f} s"

    def diverged_outcome(self, last_observation: Any) -> StepOutcome:
        """End the episode as truncated after its physics diverged (the next step needs a
        reset); `last_observation`, the last finite one, stands in for the broken."""
        self._needs_reset = True
        info = {"diverged": True, "divergence": self._divergence_reason(), "is_success": False}
        observation = (
            {key: value.copy() for key, value in last_observation.items()}
            if isinstance(last_observation, dict)
            else last_observation.copy()
        )
        return observation, 0.0, False, True, info

    # ------------------------------------------------------ for a vector env
    def share_rows(
        self,
        rows: EpisodeRows,
        measured: np.ndarray,
        measured_time: np.ndarray,
        row: int,
        owner: Callable[[], None],
    ) -> None:
        """Keep this env's episode rows and measured state in row `row` of a vector env's
        shared arrays (`rows`, like the task's rows, and `measured`/`measured_time`, like
        this env's), so that one `score_arms` call scores every arm; `owner` brings this
        env's `data` up to date from the vector env's batch (see `data`)."""
        self._owner = owner
        self.task.rows.share(rows, row)
        measured[row] = self.measured[0]
        measured_time[row] = self.measured_time[0]
        self.measured = measured[row : row + 1]
        self.measured_time = measured_time[row : row + 1]

    @property
    def last_observation(self) -> Any:
        """The observation of the last reset or step (what `get_state` saves)."""
        return self._last_observation

    @last_observation.setter
    def last_observation(self, observation: Any) -> None:
        self._last_observation = observation


class StateLayout(NamedTuple):
    """Where a measured-state row (`StateReader`'s layout) holds what, for `score_arms`."""

    nq: int
    nv: int
    ee_pos: slice
    ee_vel: slice
    ee_rot: slice
    joint_torque: slice
    inverse_dt: float


class ScoredArms(NamedTuple):
    """`score_arms`' result: the task's evaluation of the arms, their limit verdicts, and the
    rows whose physics diverged (their evaluation means nothing; the env ends their episode)."""

    evaluation: Evaluation
    verdicts: LimitVerdicts
    diverged: list[int]


def score_arms(
    task: Task,
    rows: EpisodeRows,
    actions: np.ndarray,
    records: StepRecords,
    limits: ArmLimits,
    fresh: np.ndarray,
    times: np.ndarray,
    warned: np.ndarray | None,
    measured: np.ndarray,
    measured_time: np.ndarray,
    layout: StateLayout,
) -> ScoredArms:
    """The one scoring path of a step, for a single env (a batch of one) and a vector env's
    arms alike: from each arm's final state, derive the end-effector velocities, evaluate the
    task over all rows at once and judge the substeps' limits (`arm_envs.limits.judge`).

    Args:
        task, rows: the task that scores the arms (all have its configuration) and their
            episode rows.
        actions: the step's checked actions, (n, na).
        records: the step's substep records (`StepPhysics`).
        limits: the arms' limits, row r arm r's.
        fresh, times: the arms' final states ((n, size), `StateReader`'s layout, the ee
            velocity still unset) and their clocks.
        warned: per arm, whether its simulation raised MuJoCo's divergence warnings; None where
            none can have (an arm is only checked at its episode's first step, or where it
            stepped on its own data).
        measured, measured_time: the arms' previous states and times, overwritten with the
            new ones.
        layout: where the rows hold what (`ArmEnv.layout`).
    """
    # MuJoCo resets diverging data (qpos, qvel or qacc NaN or beyond its bounds), clock
    # included, and steps on from t = 0: a clock that did not pass the previous state's shows
    # it at once. The warning counts settle the first step, which starts at t = 0.
    went_back = times <= measured_time
    if warned is not None:
        went_back |= (measured_time == 0.0) & warned
    ee_pos, ee_vel = layout.ee_pos, layout.ee_vel
    np.multiply(fresh[:, ee_pos] - measured[:, ee_pos], layout.inverse_dt, out=fresh[:, ee_vel])
    state = state_of(fresh, layout.nq, layout.nv, times, task.reads_joint_torque)
    sensors = records.sensordata if task.reads_sensors else None
    evaluation = task.evaluate(rows, state, actions, sensors)
    verdicts = judge(records.state, records.qfrc_actuator, limits)
    measured[...] = fresh
    measured_time[...] = times
    diverged = np.flatnonzero(went_back).tolist() if went_back.any() else []
    return ScoredArms(evaluation, verdicts, diverged)


def row_observation(observation: Any, row: int) -> Any:
    """Row `row` of a batched observation (an array, or a dict of arrays)."""
    if isinstance(observation, dict):
        return {key: value[row] for key, value in observation.items()}
    return observation[row]


def row_info(info: dict[str, np.ndarray], row: int) -> dict[str, Any]:
    """Row `row` of a batched info: Python numbers and bools for the per-arm scalars (as
    Gymnasium's envs report them), arrays for per-arm arrays."""
    return {
        key: value[row].item() if value.ndim == 1 else value[row] for key, value in info.items()
    }


def _episode_attributes(owner: Any) -> dict[str, Any]:
    """The attributes of a task or control mode a saved state copies: all but the shared
    machinery (the model, data, arm, spaces, workspace, bound callables), which a restore
    keeps as they are."""
    shared = (mujoco.MjModel, mujoco.MjData, Arm, spaces.Space, Workspace, EpisodeRows)
    return {
        key: value
        for key, value in vars(owner).items()
        if not isinstance(value, shared) and not callable(value)
    }


def _checked_visual_options(options: Any) -> dict[int, bool]:
    """`visual_options` as a fresh {int flag: bool} dict, or a clear error."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise TypeError(
            f"visual_options must be a dict {{mujoco.mjtVisFlag: bool}}, got {options!r}"
        )
    checked = {}
    count = int(mujoco.mjtVisFlag.mjNVISFLAG)
    for flag, value in options.items():
        if isinstance(flag, bool) or not isinstance(flag, (int, np.integer, mujoco.mjtVisFlag)):
            raise TypeError(f"visual_options keys must be mujoco.mjtVisFlag values, got {flag!r}")
        if not 0 <= int(flag) < count:
            raise ValueError(f"visual_options flag {flag!r} is not in [0, {count})")
        checked[int(flag)] = bool(value)
    return checked


def _generator_state(rng: np.random.Generator | None) -> Mapping[str, Any] | None:
    return None if rng is None else copy.deepcopy(rng.bit_generator.state)


def _add_payload(spec: mujoco.MjSpec, ee_site: str) -> None:
    """The payload body (`arm_envs.perturbations`) at the flange: the site "flange" where the
    scene has one, else the end-effector site."""
    names = [site.name for site in spec.sites]
    site = spec.site("flange" if "flange" in names else ee_site)
    if site is None:
        return  # (the missing ee site is reported once the model is compiled)
    add_payload_body(spec, site.parent.name, np.array(site.pos))


def _no_display() -> bool:
    return sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )


def _count_dofs(spec: mujoco.MjSpec) -> int:
    return len(spec.actuators)


def task_env(
    name: str,
    task_class: type[Task],
    doc: str,
    camera: Callable[[dict[str, Any]], dict[str, Any]] | None = None,
    **members: Any,
) -> type[ArmEnv]:
    """An `ArmEnv` class for `task_class`, the entry point of a registered id: its constructor
    takes `control_mode` (positionally too), the task's arguments and `ArmEnv`'s, by keyword,
    and its signature lists them all (so `inspect`, `help` and the registry show them).

    Args:
        name: the class's name; doc: its docstring (the env's manual).
        task_class: the task, made with the task's arguments.
        camera: the default camera configuration for the given arguments (default: the reach
            and track view).
        members: further class members (methods, properties).
    """
    task_parameters = _keyword_parameters(task_class.__init__, ())
    env_parameters = _keyword_parameters(ArmEnv.__init__, ("task", "control_mode"))
    task_names = {parameter.name for parameter in task_parameters}
    env_names = {parameter.name for parameter in env_parameters}

    def initialise(self: ArmEnv, control_mode: str = "torque", **kwargs: Any) -> None:
        unknown = sorted(set(kwargs) - task_names - env_names)
        if unknown:
            raise TypeError(
                f"{name}() got unexpected keyword argument(s) {unknown}; valid: "
                f"{sorted(task_names | env_names | {'control_mode'})}"
            )
        task = task_class(**{key: kwargs[key] for key in task_names if key in kwargs})
        env_kwargs = {key: value for key, value in kwargs.items() if key in env_names}
        if camera is not None and env_kwargs.get("default_camera_config") is None:
            env_kwargs["default_camera_config"] = camera(kwargs)
        ArmEnv.__init__(self, task, control_mode=control_mode, **env_kwargs)

    control = inspect.Parameter(
        "control_mode", inspect.Parameter.POSITIONAL_OR_KEYWORD, default="torque", annotation=str
    )
    self_parameter = inspect.Parameter("self", inspect.Parameter.POSITIONAL_OR_KEYWORD)
    initialise.__signature__ = inspect.Signature(  # type: ignore[attr-defined]
        [self_parameter, control, *task_parameters, *env_parameters], return_annotation=None
    )
    initialise.__name__, initialise.__qualname__ = "__init__", f"{name}.__init__"
    return type(name, (ArmEnv,), {"__init__": initialise, "__doc__": doc, **members})


def _keyword_parameters(function: Callable[..., Any], leave_out: tuple[str, ...]) -> list[Any]:
    """`function`'s parameters after self, keyword-only, but those in `leave_out`."""
    parameters = list(inspect.signature(function).parameters.values())[1:]
    return [
        parameter.replace(kind=inspect.Parameter.KEYWORD_ONLY)
        for parameter in parameters
        if parameter.name not in leave_out
    ]


def _compute_reward(self: ArmEnv, achieved_goal: Any, desired_goal: Any, info: Any) -> Any:
    """The reward for (batched) achieved and desired goals, as HER relabels them."""
    return cast(ReachTask, self.task).compute_reward(achieved_goal, desired_goal, info)


def _observation_layout(self: ArmEnv) -> dict[str, slice]:
    """Name -> slice of the flat observation (q, dq, ee_pos, ee_vel, references, phase)."""
    return dict(self.task.observation_layout)


def _episode_steps(self: ArmEnv) -> int:
    """Env steps per episode: the reference's duration + hold, over dt."""
    return cast("TrackTask | ImpedanceTask", self.task).episode_steps


def _impedance_camera(kwargs: dict[str, Any]) -> dict[str, Any]:
    # (the reach/track view would look through the wall)
    return (
        WALL_CAMERA_CONFIG if kwargs.get("surface", "table") == "wall" else IMPEDANCE_CAMERA_CONFIG
    )


ArmReachEnv = task_env(
    "ArmReachEnv",
    ReachTask,
    """`ArmReach-v0`: bring the end effector to a 3-D target (goal-conditioned, Fetch-style).

    Observation: a Dict with `observation` (q, dq, ee position, ee velocity: 20 numbers),
    `achieved_goal` (the ee position) and `desired_goal` (the target). Reward: dense -distance (m),
    or sparse -1 until within `distance_threshold`, 0 after; minus `ctrl_cost_weight` * |a|^2.
    `info["is_success"]` is 1 within `distance_threshold`. Episodes never terminate; they are
    truncated after 150 steps (3 s). Reset options: `target` (3,) and `qpos` (7,).
    """,
    compute_reward=_compute_reward,
)
ArmTrackEnv = task_env(
    "ArmTrackEnv",
    TrackTask,
    """`ArmTrack-v0`: follow a minimum-jerk reference in joint space or task space.

    `reference="joint"`: a quintic between two sampled configurations; the observation carries
    the reference q_ref, dq_ref, ddq_ref (what computed-torque control needs). `reference="task"`:
    a minimum-jerk straight line of the end effector; the observation carries ee_pos_ref,
    ee_vel_ref, ee_acc_ref. Observation: a flat float64 Box [q, dq, ee_pos, ee_vel, three
    reference parts, phase = t / duration clipped to [0, 1]]: 42 numbers (joint) or 30 (task);
    `observation_layout` maps each name to its slice.

    Reward: `tracking_weight` * -(tracking error: joint error norm in rad, or ee error in m)
    + `effort_weight` * -(sum of squared torques / torque limits); terms in `info` with
    `joint_error` (joint reference only), `ee_error`, `tracking_rms`, `phase`. `is_success`: the
    RMS tracking error so far is under `success_joint_rms` (rad) or `success_ee_rms` (m).

    Episode: the motion takes `duration` s, then the goal is held `hold` s: 125 steps by
    default, the registered max_episode_steps. Made by `gym.make`, the TimeLimit alone ends
    the episode, so `max_episode_steps=N` is honoured (past duration + hold the reference holds
    its final point; for another `duration` pass the matching N as well); constructed
    directly, the task truncates at duration + hold (see `ArmEnv.follows_time_limit`).
    Control modes: torque, torque_gravcomp, joint_position, joint_delta; ee_delta too for the
    task reference.
    Reset options: `reference` ({"start_qpos", "goal_qpos"} or {"start_qpos", "goal_pos"}, any
    subset; the rest is sampled) and `qpos` (start somewhere else than the reference's start).
    """,
    observation_layout=property(_observation_layout),
    episode_steps=property(_episode_steps),
)
ArmImpedanceEnv = task_env(
    "ArmImpedanceEnv",
    ImpedanceTask,
    """`ArmImpedance-v0`: follow an end-effector reference under force pulses and surface contact.

    The reference p0(t) (minimum-jerk segments: a free move, an approach to 3 cm outside the
    surface, a slow press to `penetration` m inside it, a slide along it, a retreat, a hold) is
    followed while force pulses on the flange body push the arm during free motion; `surface`
    ("table", "wall" or None) is a box added to the scene (its contact: `surface_friction`,
    `surface_timeconst`; see `arm_envs.tasks.impedance`). Observation: a flat float64 Box
    [q, dq, ee_pos, ee_vel, ee_pos_ref, ee_vel_ref, phase] (27 numbers); `observation_layout`
    maps names to slices.

    Contact forces are judged at every physics substep. Reward: `position_weight` * -(position
    error in free motion, tangential error near the surface, m) + `force_weight` * -(the step's
    peak contact force above `force_limit`, N) + `effort_weight` * -(sum of squared torques /
    torque limits); terms in `info` with `position_error`, `contact_force` (arm-surface, the
    contact sensor's reading at the step's last substep), `contact_force_peak` (the largest over the
    step's substeps), `contact_force_substeps` (each substep's, after a step), `max_contact_force`
    (the episode's largest peak), `tool_tilt` (rad, the tool axis against the surface normal),
    `external_force` (the pulse, N), `free_motion`, `pulses_recovered`, `pulses_checked`,
    `pressing` (the step's reference at least half the penetration inside the surface),
    `press_steps`, `press_contact_steps` (so far), `phase`. `is_success`: the contact force never
    exceeded `force_limit` at any substep, after every pulse the arm was back within
    `return_tolerance` m of p0 within `recovery_time` s and stayed there for `recovery_hold` s,
    and it touched the surface at `min_contact_fraction` of the press steps (False until the
    last press step is past).

    Episode: sum(segment_durations) + hold = 5.0 s, 250 steps by default (the registered
    max_episode_steps). Made by `gym.make`, the TimeLimit alone ends the episode, so
    `max_episode_steps=N` is honoured (past the reference's end it holds its final point, no
    pulses); constructed directly, the task truncates at its end (`ArmEnv.follows_time_limit`).
    Control modes: torque, torque_gravcomp, joint_position, joint_delta, ee_delta.
    Reset options: `reference` ({"start_qpos", "free_move", "slide"}, any subset), `disturbance`
    (True: random pulses, False: none, or a list of {"time", "duration", "force"}), `qpos`.
    """,
    camera=_impedance_camera,
    observation_layout=property(_observation_layout),
    episode_steps=property(_episode_steps),
)
