"""`ArmEnv`: one Gymnasium env class = an `Arm` + a task + a control mode, on one MuJoCo model.

The env owns the simulation (`model`, `data`, as in Gymnasium's `MujocoEnv`); the task decides
what is asked and how it is scored; the control mode turns actions into joint torques. The env
also keeps `arm`, an `Arm` on the env's model with its own `MjData`, so code that needs the arm's
kinematics never disturbs the simulation.

Timing: physics at 2 ms (the MJCF's timestep), `frame_skip` = 10 substeps per env step, so the
agent acts at 50 Hz (`env.dt` = 0.02 s). All three control modes are stable at that rate: torque
mode through the drives' damping and the implicitfast integrator, the position modes because their
PD servos run inside MuJoCo at every 2 ms substep.
"""

from __future__ import annotations

import copy
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from arm_envs.control import ControlMode, make_control
from arm_envs.limits import ArmLimits, LimitMonitor, LimitVerdicts
from arm_envs.numeric import clip
from arm_envs.robot import SCENE_XML, Arm
from arm_envs.tasks.base import ArmState, StepOutcome, Task, step_scorer
from arm_envs.tasks.impedance import ImpedanceTask
from arm_envs.tasks.reach import ReachTask
from arm_envs.tasks.track import CONTROL_MODES as TRACK_CONTROL_MODES
from arm_envs.tasks.track import TrackTask
from arm_envs.workspace import Workspace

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
_DIVERGENCE_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)
_BAD_QPOS, _BAD_QVEL, _BAD_QACC = (int(kind) for kind in _DIVERGENCE_WARNINGS)
#: What a task's `measure` may read of the final state (see `arm_envs.tasks.base.Task`).
MEASURE_READS = ("actuator forces", "constraint forces")
#: The state `ArmEnv.adopt_state` takes: the physics state and the user inputs (controls,
#: applied forces, ...), as the rows of `mujoco.batch.Batch` hold them.
ADOPTED_STATE = int(mujoco.mjtState.mjSTATE_INTEGRATION)  # (an int: cheaper to pass)
#: The MuJoCo state `ArmEnv.get_state` saves: the whole physics state and the user inputs
#: (controls, applied forces, mocap poses, ...).
SAVED_STATE = int(mujoco.mjtState.mjSTATE_FULLPHYSICS | mujoco.mjtState.mjSTATE_USER)
# The action bounds as 0-d arrays: a ufunc converts a Python float operand anew on every call
# (~0.12 us each here), an array it takes as is. The values are the same.
_MINUS_ONE, _ONE = np.array(-1.0), np.array(1.0)


def diverging(data: mujoco.MjData) -> bool:
    """Whether MuJoCo flagged `data`'s state as diverging (bad qpos, qvel or qacc warnings):
    one read of the warning counts, cheap enough for every step."""
    warnings = data.warning.number
    return bool(warnings[_BAD_QPOS] or warnings[_BAD_QVEL] or warnings[_BAD_QACC])


class SubstepRecords(NamedTuple):
    """One arm's records of one env step whose physics ran elsewhere (a batch of arms stepped
    together, `arm_envs.vector`), as `ArmEnv.end_step` takes them.

    verdicts: the limit verdicts of the batch of arms it was judged with
        (`arm_envs.limits.judge`, the function a single env's own records end in too);
    arm: this arm's row in them;
    sensordata: its sensor readings after each substep, (substeps, nsensordata) (what a task's
        `after_substeps` reads).

    The arrays are the recorder's own, written again at the next step: a task copies what it
    keeps (so does a single env's own recording).
    """

    verdicts: LimitVerdicts
    arm: int
    sensordata: np.ndarray


class StateReader:
    """Copies an arm's measured state out of `data` into one fresh array per call:
    [qpos, qvel, site_xpos[site_id]] followed by `spare` unset entries (room for what the env
    derives from them, the end-effector velocity).

    One numpy gather (`take`) on a flat view of MjData's memory, instead of three copies and a
    concatenation: the per-step cost of the env is Python calls, each ~0.3 us here. The view is
    bookkeeping only: the gather reads exactly the elements of `data.qpos`, `data.qvel` and
    `data.site_xpos[site_id]`, at their own addresses, which MuJoCo keeps for the data's
    lifetime (its arrays live in one buffer allocated with it). Pickling rebuilds the reader on
    the unpickled data.
    """

    def __init__(self, data: mujoco.MjData, site_id: int, spare: int = 0) -> None:
        self._data, self._site_id, self._spare = data, int(site_id), int(spare)
        parts = (data.qpos, data.qvel, data.site_xpos[site_id])
        addresses = [part.__array_interface__["data"][0] for part in parts]
        base = parts[int(np.argmin(addresses))]
        offsets = [(address - min(addresses)) // 8 for address in addresses]
        span = max(offset + part.size for offset, part in zip(offsets, parts, strict=True))
        self._flat = np.lib.stride_tricks.as_strided(
            base, shape=(span,), strides=(8,), writeable=False
        )
        index = [offset + np.arange(part.size) for offset, part in zip(offsets, parts, strict=True)]
        # The spare entries gather the first element again: any valid address will do.
        self._index = np.concatenate([*index, np.zeros(spare, dtype=np.int64)]).astype(np.intp)
        if any((address - min(addresses)) % 8 for address in addresses) or not np.array_equal(
            self.read()[: self._index.size - spare], np.concatenate(parts)
        ):
            raise RuntimeError("MjData's arrays are not float64-aligned in one buffer")

    def read(self) -> np.ndarray:
        """A fresh float64 array: qpos, qvel, the site position, then the spare entries."""
        return self._flat.take(self._index)

    def __reduce__(self) -> tuple[type, tuple[mujoco.MjData, int, int]]:
        return (StateReader, (self._data, self._site_id, self._spare))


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
    rng: dict[str, Any] | None
    origin: tuple[Any, ...] = ()


class ArmEnv(gym.Env):
    """A task on the torque-controlled arm. Use the registered ids (`ArmReach-v0`, ...).

    Args:
        task: what the episode asks (see `arm_envs.tasks`).
        control_mode: "torque", "joint_position" or "ee_delta" (see `arm_envs.control`).
        xml_file: the scene MJCF (default: the bundled iiwa 14 on a floor); it needs a site named
            `ee_site` and one actuator per joint.
        ee_site: the end-effector site.
        frame_skip: physics steps per env step.
        kp, kd: PD gains of the position modes (a number or one per joint).
        ee_max_step: the largest end-effector displacement per step in `ee_delta` mode (m).
        safety_stop: end the episode (`terminated`, with `info["safety_stop"]` naming the joint
            and the limit) when a joint leaves its range or exceeds its velocity limit at any
            physics substep, as the robot's own safety controller would. Either way every
            step's info reports the violations (`arm_envs.limits`).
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

    metadata: ClassVar[dict[str, Any]] = {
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
        kp: object = None,
        kd: object = None,
        ee_max_step: float = 0.02,
        safety_stop: bool = False,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        camera_name: str | None = None,
        default_camera_config: dict[str, Any] | None = None,
        visual_options: dict[int, bool] | None = None,
    ) -> None:
        visual_options = _checked_visual_options(visual_options)
        if not isinstance(safety_stop, (bool, np.bool_)):
            raise TypeError(f"safety_stop must be True or False, got {safety_stop!r}")
        if not (isinstance(frame_skip, (int, np.integer)) and 1 <= frame_skip <= 10_000):
            raise ValueError(f"frame_skip must be an int in [1, 10000], got {frame_skip!r}")
        if xml_file is not None and not isinstance(xml_file, (str, Path)):
            raise TypeError(f"xml_file must be a path (str or Path), got {type(xml_file).__name__}")
        for name, value in (("width", width), ("height", height)):
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, np.integer))
                or not (1 <= value <= 8192)
            ):
                raise ValueError(f"{name} must be an int in [1, 8192] pixels, got {value!r}")
        for name, value in (("ee_site", ee_site), ("camera_name", camera_name)):
            if value is not None and not isinstance(value, str):
                raise TypeError(f"{name} must be a string, got {type(value).__name__}")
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
        self.control_mode = control_mode
        spec = mujoco.MjSpec.from_file(str(xml))
        self.control: ControlMode = make_control(
            control_mode, arm_dofs=_count_dofs(spec), kp=kp, kd=kd, ee_max_step=ee_max_step
        )
        task.build(spec)
        self.control.configure(spec)
        # No constraint-solver warm start: the next state is then a function of the physics
        # state (time, qpos, qvel, act) and the controls alone, so a saved state replays bit for
        # bit and `ArmVectorEnv` can step the arms on MuJoCo's rollout threads (which start every
        # rollout cold) and still match single envs exactly. It costs a few solver iterations
        # while constraints are active (contacts, joint limits).
        spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_WARMSTART
        self.model = spec.compile()
        # A frame larger than the offscreen buffer would come out black (as MujocoEnv does).
        offscreen = self.model.vis.global_
        offscreen.offwidth = max(int(offscreen.offwidth), int(width))
        offscreen.offheight = max(int(offscreen.offheight), int(height))
        self._dt = float(self.model.opt.timestep) * self.frame_skip
        self._inverse_dt = 1.0 / self._dt
        self._inverse_dt_operand = np.array(self._inverse_dt)  # (0-d: see _MINUS_ONE)
        self.data = mujoco.MjData(self.model)
        self.arm = Arm(self.model, ee_site=ee_site)
        if self.model.nu != self.arm.n:
            raise ValueError(
                f"xml_file must have one actuator per joint ({self.arm.n}), it has {self.model.nu}"
            )
        self.control.bind(self.arm, self.data)
        self.task.bind(self.model, self.arm, self.dt)
        self.safety_stop = bool(safety_stop)
        self._limits = LimitMonitor(self.model, self.data, self.arm, self.frame_skip)

        self.action_space: spaces.Box = self.control.action_space
        self.observation_space = self.task.observation_space
        self._action_shape = self.action_space.shape
        self._site_id = self.arm.site_id
        # The measured state, [q, dq, ee_pos, ee_vel], gathered in one array per step.
        nq, nv = self.model.nq, self.model.nv
        self._reader = StateReader(self.data, self._site_id, spare=3)
        self._q_slice, self._qvel_slice = slice(0, nq), slice(nq, nq + nv)
        self._ee_slice = slice(nq + nv, nq + nv + 3)
        self._ee_vel_slice = slice(nq + nv + 3, nq + nv + 6)
        marker_body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "target")
        self._marker_mocap = int(self.model.body_mocapid[marker_body]) if marker_body >= 0 else -1
        self._state: ArmState | None = None
        # Optional task hooks (see arm_envs.tasks.base), looked up once so that tasks without
        # them (reach) pay one `is None` test per step.
        self._task_before_step = getattr(task, "before_step", None)
        self._task_measure = getattr(task, "measure", None)
        # A task that judges sensor readings at physics resolution (impedance's contact force)
        # gets every substep's `sensordata` after the step (`after_substeps`).
        self._task_after_substeps = getattr(task, "after_substeps", None)
        self._sensor_rows: np.ndarray | None = None  # (frame_skip, nsensordata), recorded
        if self._task_after_substeps is not None:
            self._sensor_rows = np.zeros((self.frame_skip, self.model.nsensordata))
        # (Indexed at every substep rather than kept as row views: a copied or unpickled env
        # must write into its own array.)
        self._record_sensors = self._sensor_rows is not None and self.model.nsensordata > 0
        # Whether `data` holds the position and velocity stages (mj_step1) of its current state,
        # so that the next substep can start at mj_step2 (see `_step_physics`).
        self._stages_current = False
        # What a measuring task reads at the final state beyond mj_step1: the actuator forces
        # only (mj_fwdActuation), or the contact and constraint forces too (all of mj_step2's
        # stages but the integration).
        reads = getattr(task, "measure_reads", "constraint forces")
        if reads not in MEASURE_READS:
            raise ValueError(f"task.measure_reads must be one of {MEASURE_READS}, got {reads!r}")
        self._measure_stages = {
            "actuator forces": mujoco.mj_fwdActuation,
            "constraint forces": _acceleration_stages,
        }[reads]
        self._task_truncated = getattr(task, "truncated", None)
        self._score = step_scorer(task)
        self._task_outcome = getattr(task, "outcome", None)
        # The target marker is visual only (no collision, no mass): a marker that follows the
        # task's reference is placed when a frame is drawn, not at every step.
        self._moving_marker = bool(getattr(task, "moving_marker", False))

        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.dt)}
        self._renderer = None
        self._render_kwargs = {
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

    # ---------------------------------------------------------------- timing
    @property
    def dt(self) -> float:
        """Seconds per env step."""
        return self._dt

    # ------------------------------------------------------------------- API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        self._set_truncation()
        qpos = self.task.reset(self.np_random, self.arm, options)
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = qpos
        self.control.reset(qpos)
        self._place_marker()
        mujoco.mj_forward(self.model, self.data)
        self._stages_current = True
        self._state = self._measured_state(np.zeros(3), float(self.data.time))
        if self._task_measure is not None:
            self._task_measure(self._state, self.data)
        self._last_observation = self.task.observation(self._state)
        info = {**self.task.info(self._state), "is_success": self.task.is_success(self._state)}
        if self.render_mode == "human":
            self.render()
        return self._last_observation, info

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
        if not isinstance(value, (bool, np.bool_)):
            raise TypeError(f"follows_time_limit must be True or False, got {value!r}")
        self._follows_time_limit = bool(value)
        self._set_truncation()

    def _set_truncation(self) -> None:
        own = getattr(self.task, "episode_steps", None)
        if own is not None and hasattr(self.task, "truncation_steps"):
            self.task.truncation_steps = sys.maxsize if self.follows_time_limit else own

    # ------------------------------------------------------------- rendering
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
        reference, clocks and per-episode statistics, the last observation and `np_random`.
        `set_state(saved)` restores it into this env (or one made with the same arguments):
        the same actions then give the same observations, rewards and infos bit for bit.
        (Wrappers keep their own state: a TimeLimit's step count is not the env's to save.)"""
        if self._state is None:
            raise gym.error.ResetNeeded("call reset() before get_state()")
        physics = np.empty(mujoco.mj_stateSize(self.model, SAVED_STATE))
        mujoco.mj_getState(self.model, self.data, physics, SAVED_STATE)
        memo = self._shared_memo()
        episode = copy.deepcopy(
            (
                _episode_attributes(self.task),
                _episode_attributes(self.control),
                self._state,
                self._last_observation,
            ),
            memo,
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
        shared = [self, self.task, self.control, self.model, self.data, self.arm]
        return {id(item): item for item in shared}

    def _restore_state(self, saved: ArmEnvState) -> None:
        if self._state is None:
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
            or len(saved.episode) != 4
            or set(saved.episode[0]) != set(_episode_attributes(self.task))
        ):
            raise ValueError(
                f"this state was saved from a different env (physics state of {physics.shape} "
                f"values, this env's has {size}; or another task)"
            )
        task, control, state, observation = copy.deepcopy(saved.episode, self._shared_memo())
        mujoco.mj_setState(self.model, self.data, physics, SAVED_STATE)
        vars(self.task).update(task)
        vars(self.control).update(control)
        self._state, self._last_observation = state, observation
        if saved.rng is not None:
            self.np_random.bit_generator.state = copy.deepcopy(saved.rng)
        # The truncation belongs to this env (a time limit or the task's own end), not to the
        # env that saved the state.
        self._set_truncation()
        # What a step computes at its final state, from the restored state: the next step goes
        # on from there exactly as after the step (or reset) that saved it.
        self._final_stages()

    def set_state(self, qpos: Any, qvel: Any = None) -> None:
        """`set_state(saved)`: restore an `ArmEnvState` from `get_state` (the whole episode's
        state, see there). `set_state(qpos, qvel)`: put the arm at joint positions `qpos` and
        velocities `qvel` mid-episode (as Gymnasium's `MujocoEnv.set_state`); the episode, its
        task, its clock and the control mode's servo target go on.

        Use this rather than writing `env.unwrapped.data` directly: the next step starts from
        what `data` computed for the current state (see `step_physics`), which a direct write
        leaves stale. After a change of `model` mid-episode (a link, a mass), call
        `model_changed` (or this) for the same reason. (A reset computes everything anew.)
        The values only need to be finite: MuJoCo's own checks in the next step judge whether
        the simulation can go on from them.
        """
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
        if self._state is None:
            raise gym.error.ResetNeeded("call reset() before set_state()")
        model, data = self.model, self.data
        values = []
        for name, value, size in (("qpos", qpos, model.nq), ("qvel", qvel, model.nv)):
            array = _as_real_array(value, name).astype(np.float64)
            if array.shape != (size,):
                raise ValueError(f"{name} must have shape ({size},), got shape {array.shape}")
            if not np.isfinite(array).all():
                raise ValueError(f"{name} must be finite, got {array.tolist()}")
            values.append(array)
        data.qpos[:], data.qvel[:] = values
        mujoco.mj_forward(model, data)
        # The next step is a plain mj_step, whose checks of qpos and qvel see the new state.
        self._stages_current = False
        velocity = np.zeros(6)  # [angular; linear] in the world frame
        mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_SITE, self._site_id, velocity, 0)
        self._state = self._measured_state(velocity[3:], self._state.time)

    def model_changed(self) -> None:
        """Tell the env that `model` was edited since its last step (a mass, a link, a gain),
        so that the change acts from the next step's first substep.

        The env's next step otherwise goes on from what its last step computed at its final
        state (mj_step1's position and velocity stages, with the model as it was then), and
        such a change would act from the second substep. This makes the next step compute
        everything from the state (`set_state` does it too)."""
        self._stages_current = False

    @property
    def reads_substep_sensors(self) -> bool:
        """Whether the task reads the sensors at every substep (its `after_substeps`), so that
        physics run elsewhere must record `sensordata` after each for `end_step`."""
        return self._task_after_substeps is not None

    @property
    def limits(self) -> ArmLimits:
        """The limits every physics substep is judged against (`arm_envs.limits`)."""
        return self._limits.limits

    def step(self, action: Any) -> StepOutcome:
        """Gymnasium's step: `begin_step`, `step_physics`, `end_step`. (To change the arm's
        state between steps, use `set_state`.)"""
        action = self.begin_step(action)
        self.step_physics()
        return self.end_step(action)

    # A step in three parts, so that code which steps many arms' physics together
    # (`arm_envs.vector`) can run the env's own work around it: `begin_step`, then the physics
    # (`step_physics` here, or elsewhere with `adopt_state` taking its final state), then
    # `end_step`.
    def begin_step(self, action: Any) -> np.ndarray:
        """The first part of a step: validate `action` (the errors `step` raises) and write the
        controls and the task's inputs (its external forces) into `data`. Returns the action
        as the step applies it (float64, clipped to [-1, 1]), which `end_step` takes."""
        if self._state is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        action = self._validate_action(action)
        self._set_controls(action)
        return action

    def step_physics(self) -> None:
        """The physics of a step, on the env's own data: frame_skip substeps, each watched,
        ending with what the task reads at the final state.

        `mj_step` is `mj_step1` (the position and velocity stages: kinematics, collisions,
        inertia) followed by `mj_step2` (actuation, constraint forces, integration). The env
        runs the final state's `mj_step1` at the end of each step, where the task needs the
        kinematics, and starts the next step at `mj_step2`, whose inputs (the controls, applied
        forces) are written in between: exactly frame_skip `mj_step`s of work, states bit for
        bit the same. After every substep the limit monitor records the state it produced and
        the actuator forces that acted in it, and a task with `after_substeps` gets every
        substep's `sensordata` (MuJoCo computes the sensors in each substep: a force sensor's
        reading is the force that acted during it). Tasks that read forces at the final state
        (`measure`) also get what they read there (`measure_reads`). MuJoCo's checks for bad
        qpos and qvel are part of `mj_step1`, so a diverging state is caught in the step that
        produced it.
        """
        model, data, limits = self.model, self.data, self._limits
        sensors = self._sensor_rows if self._record_sensors else None
        limits.start()
        for substep in range(self.frame_skip):
            if substep == 0 and self._stages_current:
                mujoco.mj_step2(model, data)
            else:
                mujoco.mj_step(model, data)
            limits.record()
            if sensors is not None:
                sensors[substep] = data.sensordata
        self._final_stages()

    def adopt_state(self, state: np.ndarray) -> None:
        """Take `state` as the final state of this step's physics, run elsewhere (in place of
        `step_physics`, between `begin_step` and `end_step`): an `ADOPTED_STATE` vector (the
        physics state and the inputs, as a `mujoco.batch.Batch` row holds it after stepping
        from this env's state and inputs).

        The env sets it into `data` and computes there what its own physics computes at the
        final state (`mj_step1`'s stages, with MuJoCo's checks of qpos and qvel, and the
        task's `measure_reads`), so that `end_step` measures it as after `step_physics` and
        the next step goes on from there. (Fields that only the last substep's `mj_step2`
        computes, such as `qacc`, are not recomputed: they keep what `data` held before.)"""
        mujoco.mj_setState(self.model, self.data, state, ADOPTED_STATE)
        self._final_stages()

    def _final_stages(self) -> None:
        """What a step computes at its final state: mj_step1's stages and the task's reads."""
        model, data = self.model, self.data
        mujoco.mj_step1(model, data)
        if self._task_measure is not None:
            self._measure_stages(model, data)
        self._stages_current = True

    def end_step(self, action: np.ndarray, records: SubstepRecords | None = None) -> StepOutcome:
        """The last part of a step: measure the final state, judge the step's substeps (the
        limit report, the task's `after_substeps` reads), score it; returns what `step` returns.

        Args:
            action: what `begin_step` returned.
            records: the step's substep records where its physics ran elsewhere
                (`adopt_state`); None where it ran here (`step_physics`), whose records the env
                holds.
        """
        data = self.data
        previous = self._state
        time = data.time
        # MuJoCo resets diverging data (qpos, qvel or qacc NaN or beyond its bounds), clock
        # included, and steps on from t = 0: a clock that did not pass the previous state's
        # shows it at once. The warning counts settle the first step, which starts at t = 0.
        if time <= previous.time or (previous.time == 0.0 and diverging(data)):
            return self._diverged(self._divergence_reason())
        if self._task_after_substeps is not None:
            self._task_after_substeps(self._sensor_rows if records is None else records.sensordata)
        state = self._state_of(self._reader.read(), time)  # (ee_vel: filled in here)
        ee_vel = state.ee_vel
        np.subtract(state.ee_pos, previous.ee_pos, ee_vel)  # (out positional: cheaper to parse)
        np.multiply(ee_vel, self._inverse_dt_operand, ee_vel)
        self._state = state
        if self._task_outcome is not None:  # the task's one call (see `OutcomeViews`)
            observation, reward, terminated, truncated, info = self._task_outcome(
                state, data, action
            )
        else:
            task = self.task
            if self._task_measure is not None:
                self._task_measure(state, data)
            observation = task.observation(state)
            reward, info = self._score(state, action)
            terminated = task.terminated(state)
            truncated = self._task_truncated is not None and self._task_truncated(state)
        # The step's limit report, and the episode ended by a safety stop where `safety_stop`
        # asks for one (the sentence naming the violation is built only then).
        if records is None:
            verdicts, arm = self._limits.verdicts(), 0
        else:
            verdicts, arm = records.verdicts, records.arm
        info.update(verdicts.info(arm))
        if self.safety_stop:
            violation = verdicts.violation(arm, time)
            if violation is not None:
                info["safety_stop"] = violation
                terminated = True
        self._last_observation = observation
        if self.render_mode == "human":
            self.render()
        return observation, reward, terminated, truncated, info

    def _set_controls(self, action: np.ndarray) -> None:
        """Write the controls (and task inputs) for a validated, clipped float64 `action`."""
        previous = self._state
        self.control.apply(action, previous.q)
        if self._task_before_step is not None:
            self._task_before_step(previous, self.data)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode to gym.make")
            return None
        if self.render_mode == "human" and _no_display():
            raise RuntimeError(
                "render_mode='human' opens a window and needs a display (DISPLAY or "
                "WAYLAND_DISPLAY is unset); use render_mode='rgb_array' or 'depth_array' offscreen"
            )
        if self._moving_marker and self._state is not None:
            self._place_marker()
            # The marker body's pose for the frame; the arm's kinematics come out bit for bit
            # the same (mj_kinematics is a function of qpos and the mocap poses only).
            mujoco.mj_kinematics(self.model, self.data)
        if self._renderer is None:
            from gymnasium.envs.mujoco.mujoco_rendering import MujocoRenderer

            self._renderer = MujocoRenderer(self.model, self.data, **self._render_kwargs)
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
        return clip(clipped, _MINUS_ONE, _ONE, clipped)  # (out positional: cheaper to parse)

    def _convert_action(self, action: Any) -> np.ndarray:
        """Any real array-like as a float64 array of the action shape, or a clear error."""
        raw = _as_real_array(action, "action")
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

    def _measured_state(self, ee_vel: np.ndarray, time: float) -> ArmState:
        """The ArmState of `data` now (its kinematics current), with the given ee velocity."""
        state = self._state_of(self._reader.read(), time)
        state.ee_vel[:] = ee_vel
        return state

    def _state_of(self, vector: np.ndarray, time: float) -> ArmState:
        """The ArmState over `vector` ([q, dq, ee_pos, ee_vel], `StateReader`'s): views of it."""
        return ArmState(
            vector[self._q_slice],
            vector[self._qvel_slice],
            vector[self._ee_slice],
            vector[self._ee_vel_slice],
            time,
            vector,
        )

    def _place_marker(self) -> None:
        if self._marker_mocap < 0:
            return
        position = self.task.marker_position()
        if position is None:
            position = np.array([0.0, 0.0, -10.0])  # out of sight, under the floor
        self.data.mocap_pos[self._marker_mocap] = position

    def _divergence_reason(self) -> str:
        """Which MuJoCo instability warning fired. MuJoCo checks qpos, qvel and qacc for NaN and
        values beyond mjMAXVAL at every step and resets the data when it finds one, so these
        warnings catch every non-finite state too."""
        fired = [kind.name for kind in _DIVERGENCE_WARNINGS if self.data.warning[kind].number]
        return f"MuJoCo warning {', '.join(fired)} by t={self.data.time:.3f} s"

    def _diverged(self, reason: str) -> StepOutcome:
        """End the episode as truncated; the last finite observation stands in for the broken."""
        self._state = None  # step() now needs a reset
        info = {"diverged": True, "divergence": reason, "is_success": False}
        last = self._last_observation
        observation = (
            {key: value.copy() for key, value in last.items()}
            if isinstance(last, dict)
            else last.copy()
        )
        return observation, 0.0, False, True, info


def _acceleration_stages(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """mj_forward's stages after mj_step1's: actuation, acceleration, constraint forces."""
    mujoco.mj_forwardSkip(model, data, mujoco.mjtStage.mjSTAGE_VEL, 0)


def _as_real_array(value: Any, name: str) -> np.ndarray:
    """`value` as an array of real numbers (ints or floats), or a TypeError/ValueError naming
    `name`: strings, bools, complex numbers, objects and ragged nesting are refused rather than
    silently converted."""
    try:
        array = np.asarray(value)
    except (ValueError, OverflowError) as error:
        raise ValueError(f"{name} must be a regular array of numbers, got {value!r}") from error
    if array.dtype.kind == "O":  # python ints beyond int64, or mixed objects
        try:
            array = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError, OverflowError) as error:
            raise TypeError(f"{name} must be real numbers, got {value!r}") from error
    if array.dtype.kind not in "fiu":
        raise TypeError(f"{name} must be real numbers, got dtype {array.dtype} ({value!r})")
    return array


def _episode_attributes(owner: Any) -> dict[str, Any]:
    """The attributes of a task or control mode a saved state copies: all but the shared
    machinery (the model, data, arm, spaces, workspace, bound callables), which a restore
    keeps as they are."""
    shared = (mujoco.MjModel, mujoco.MjData, Arm, spaces.Space, Workspace)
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


def _no_display() -> bool:
    return sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )


def _count_dofs(spec: mujoco.MjSpec) -> int:
    return len(spec.actuators)


class ArmReachEnv(ArmEnv):
    """`ArmReach-v0`: bring the end effector to a 3-D target (goal-conditioned, Fetch-style).

    Observation: a Dict with `observation` (q, dq, ee position, ee velocity: 20 numbers),
    `achieved_goal` (the ee position) and `desired_goal` (the target). Reward: dense -distance (m),
    or sparse -1 until within `distance_threshold`, 0 after; minus `ctrl_cost_weight` * |a|^2.
    `info["is_success"]` is 1 within `distance_threshold`. Episodes never terminate; they are
    truncated after 150 steps (3 s). Reset options: `target` (3,) and `qpos` (7,).
    """

    def __init__(
        self,
        control_mode: str = "torque",
        distance_threshold: float = 0.05,
        reward_type: str = "dense",
        ctrl_cost_weight: float = 0.0,
        init_qpos_noise: float = 0.1,
        target_joint_fraction: float = 0.9,
        min_height: float = 0.1,
        min_radius: float = 0.3,
        xml_file: str | Path | None = None,
        ee_site: str = "ee",
        frame_skip: int = 10,
        kp: object = None,
        kd: object = None,
        ee_max_step: float = 0.02,
        safety_stop: bool = False,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        camera_name: str | None = None,
        default_camera_config: dict[str, Any] | None = None,
        visual_options: dict[int, bool] | None = None,
    ) -> None:
        task = ReachTask(
            distance_threshold=distance_threshold,
            reward_type=reward_type,
            ctrl_cost_weight=ctrl_cost_weight,
            init_qpos_noise=init_qpos_noise,
            target_joint_fraction=target_joint_fraction,
            min_height=min_height,
            min_radius=min_radius,
        )
        super().__init__(
            task,
            control_mode=control_mode,
            xml_file=xml_file,
            ee_site=ee_site,
            frame_skip=frame_skip,
            kp=kp,
            kd=kd,
            ee_max_step=ee_max_step,
            safety_stop=safety_stop,
            render_mode=render_mode,
            width=width,
            height=height,
            camera_name=camera_name,
            default_camera_config=default_camera_config,
            visual_options=visual_options,
        )

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> Any:
        """The reward for (batched) achieved and desired goals, as HER relabels them."""
        return self.task.compute_reward(achieved_goal, desired_goal, info)


class ArmTrackEnv(ArmEnv):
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
    Control modes: torque and joint_position; ee_delta too for the task reference.
    Reset options: `reference` ({"start_qpos", "goal_qpos"} or {"start_qpos", "goal_pos"}, any
    subset; the rest is sampled) and `qpos` (start somewhere else than the reference's start).
    """

    def __init__(
        self,
        control_mode: str = "torque",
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
        xml_file: str | Path | None = None,
        ee_site: str = "ee",
        frame_skip: int = 10,
        kp: object = None,
        kd: object = None,
        ee_max_step: float = 0.02,
        safety_stop: bool = False,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        camera_name: str | None = None,
        default_camera_config: dict[str, Any] | None = None,
        visual_options: dict[int, bool] | None = None,
    ) -> None:
        task = TrackTask(
            reference=reference,
            duration=duration,
            hold=hold,
            joint_fraction=joint_fraction,
            max_joint_delta=max_joint_delta,
            speed_fraction=speed_fraction,
            torque_fraction=torque_fraction,
            min_height=min_height,
            min_radius=min_radius,
            min_distance=min_distance,
            max_distance=max_distance,
            max_ee_speed=max_ee_speed,
            tracking_weight=tracking_weight,
            effort_weight=effort_weight,
            success_joint_rms=success_joint_rms,
            success_ee_rms=success_ee_rms,
        )
        valid = TRACK_CONTROL_MODES[reference]
        if not isinstance(control_mode, str) or control_mode not in valid:
            raise ValueError(
                f"control_mode {control_mode!r} is not available for ArmTrack-v0 with "
                f"reference={reference!r}; valid: {list(valid)}"
            )
        super().__init__(
            task,
            control_mode=control_mode,
            xml_file=xml_file,
            ee_site=ee_site,
            frame_skip=frame_skip,
            kp=kp,
            kd=kd,
            ee_max_step=ee_max_step,
            safety_stop=safety_stop,
            render_mode=render_mode,
            width=width,
            height=height,
            camera_name=camera_name,
            default_camera_config=default_camera_config,
            visual_options=visual_options,
        )

    @property
    def observation_layout(self) -> dict[str, slice]:
        """Name -> slice of the flat observation (q, dq, ee_pos, ee_vel, references, phase)."""
        return dict(self.task.observation_layout)

    @property
    def episode_steps(self) -> int:
        """Env steps per episode: (duration + hold) / dt."""
        return self.task.episode_steps


class ArmImpedanceEnv(ArmEnv):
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
    torque limits); terms in `info` with `position_error`, `contact_force` (arm-surface, via
    mj_contactForce, at the step's last substep), `contact_force_peak` (the largest over the
    step's substeps), `contact_force_substeps` (each substep's, after a step), `max_contact_force`
    (the episode's largest peak), `tool_tilt` (rad, the tool axis against the surface normal),
    `external_force` (the pulse, N), `free_motion`, `pulses_recovered`, `pulses_checked`,
    `phase`. `is_success` (so far): the contact force never exceeded `force_limit` at any
    substep, and after every pulse the arm was back within `return_tolerance` m of p0 within
    `recovery_time` s and stayed there for `recovery_hold` s.

    Episode: sum(segment_durations) + hold = 5.0 s, 250 steps by default (the registered
    max_episode_steps). Made by `gym.make`, the TimeLimit alone ends the episode, so
    `max_episode_steps=N` is honoured (past the reference's end it holds its final point, no
    pulses); constructed directly, the task truncates at its end (`ArmEnv.follows_time_limit`).
    Control modes: torque, joint_position, ee_delta.
    Reset options: `reference` ({"start_qpos", "free_move", "slide"}, any subset), `disturbance`
    (True: random pulses, False: none, or a list of {"time", "duration", "force"}), `qpos`.
    """

    def __init__(
        self,
        control_mode: str = "torque",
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
        surface_friction: float = 0.1,
        surface_timeconst: float = 0.05,
        position_weight: float = 1.0,
        force_weight: float = 0.02,
        effort_weight: float = 0.05,
        xml_file: str | Path | None = None,
        ee_site: str = "ee",
        frame_skip: int = 10,
        kp: object = None,
        kd: object = None,
        ee_max_step: float = 0.02,
        safety_stop: bool = False,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        camera_name: str | None = None,
        default_camera_config: dict[str, Any] | None = None,
        visual_options: dict[int, bool] | None = None,
    ) -> None:
        task = ImpedanceTask(
            surface=surface,
            penetration=penetration,
            free_distance=free_distance,
            slide_distance=slide_distance,
            segment_durations=segment_durations,
            hold=hold,
            init_qpos_noise=init_qpos_noise,
            num_pulses=num_pulses,
            pulse_force=pulse_force,
            pulse_duration=pulse_duration,
            recovery_time=recovery_time,
            recovery_hold=recovery_hold,
            return_tolerance=return_tolerance,
            force_limit=force_limit,
            surface_friction=surface_friction,
            surface_timeconst=surface_timeconst,
            position_weight=position_weight,
            force_weight=force_weight,
            effort_weight=effort_weight,
        )
        if default_camera_config is None:
            # (the reach/track view would look through the wall)
            default_camera_config = (
                WALL_CAMERA_CONFIG if surface == "wall" else IMPEDANCE_CAMERA_CONFIG
            )
        super().__init__(
            task,
            control_mode=control_mode,
            xml_file=xml_file,
            ee_site=ee_site,
            frame_skip=frame_skip,
            kp=kp,
            kd=kd,
            ee_max_step=ee_max_step,
            safety_stop=safety_stop,
            render_mode=render_mode,
            width=width,
            height=height,
            camera_name=camera_name,
            default_camera_config=default_camera_config,
            visual_options=visual_options,
        )

    @property
    def observation_layout(self) -> dict[str, slice]:
        """Name -> slice of the flat observation (q, dq, ee_pos, ee_vel, references, phase)."""
        return dict(self.task.observation_layout)

    @property
    def episode_steps(self) -> int:
        """Env steps per episode: (sum(segment_durations) + hold) / dt."""
        return self.task.episode_steps
