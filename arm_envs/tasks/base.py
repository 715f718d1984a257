"""The task contract: what every task provides to `ArmEnv`, written over a batch of arms.

A task says what an episode asks (`reset`) and how each step is scored (`evaluate`). Scoring is
numpy over rows: `evaluate` takes the measured state of n arms (an `ArmState` whose arrays have a
leading arm axis) and returns an `Evaluation` of n rows. A single env is a batch of one, and
`ArmVectorEnv` scores all its arms in one call of the same function, so the two share one
scoring path and give the same numbers bit for bit.

Per-episode values that scoring reads live in the task's `rows` (an `EpisodeRows`: named arrays
with a leading arm axis). A single env's task has rows of one; a vector env gives each sub-env's
task views of one row of shared arrays (`EpisodeRows.share`), so that each sub-env's `reset`
writes its own row and one `evaluate` over the shared arrays scores every arm.

What a task may read and write of the simulation:

- read: the `ArmState` the env measures after every reset and step (joint positions and
  velocities, the end-effector position, velocity and orientation, and, for a task with
  `reads_joint_torque`, the actuators' joint torques at that state), and, for a task with
  `reads_sensors`, every physics substep's `sensordata` (its own sensors, at physics
  resolution);
- write: only through `before_step`, the external forces on the arm's bodies
  (`data.xfrc_applied`), before each step's physics.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, NamedTuple

import mujoco
import numpy as np
from gymnasium import spaces

from arm_envs.robot import Arm


@dataclass(slots=True)
class ArmState:
    """The measured state of n arms after a reset or a step (arrays with a leading arm axis).

    ee_vel is the end-effector velocity averaged over the last control period (the displacement
    divided by the period), which is what a controller running at the env's rate can see.
    ee_rot is the end-effector site's orientation (rotation matrices, (n, 3, 3)); joint_torque
    the actuators' joint torques (`qfrc_actuator`) at the state, for tasks with
    `reads_joint_torque` (else None). `vector` is [q, dq, ee_pos, ee_vel] per row, (n, 2 nq + 6),
    of which q, dq, ee_pos and ee_vel are views.
    """

    q: np.ndarray
    dq: np.ndarray
    ee_pos: np.ndarray
    ee_vel: np.ndarray
    ee_rot: np.ndarray
    joint_torque: np.ndarray | None
    time: np.ndarray
    vector: np.ndarray


class Evaluation(NamedTuple):
    """A task's verdict on n arms' step (or reset): one row per arm.

    observation: an (n, ...) array, or a dict of them for a Dict observation space;
    reward, terminated, truncated: (n,) arrays;
    info: key -> (n, ...) array (the reward terms, the task's metrics and `is_success`).
    """

    observation: Any
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    info: dict[str, np.ndarray]


class EpisodeRows:
    """A task's per-episode values as named arrays with a leading arm axis.

    `EpisodeRows(n, target=(3,), samples=((), np.int64))` makes zeroed arrays `rows.target`
    (n, 3) and `rows.samples` (n,). `share(other, i)` makes every array a view of row i of the
    same-named array of `other` (a vector env's shared rows): writes go to the shared row.
    """

    _names: tuple[str, ...]

    if TYPE_CHECKING:  # the fields: one array per name given to __init__, set at run time

        def __getattr__(self, name: str) -> np.ndarray: ...

    def __init__(self, arms: int, **fields: tuple[Any, ...] | tuple[tuple[int, ...], Any]) -> None:
        object.__setattr__(self, "_names", tuple(fields))
        for name, field in fields.items():
            shape, dtype = _field(field)
            object.__setattr__(self, name, np.zeros((arms, *shape), dtype=dtype))

    @property
    def names(self) -> tuple[str, ...]:
        return self._names

    def __setattr__(self, name: str, value: Any) -> None:
        # Assignments write into the arrays, so that shared rows stay shared (an augmented
        # assignment, `rows.x += y`, has already written in place: nothing left to do).
        if name not in self._names:
            raise AttributeError(f"EpisodeRows has no field {name!r}; fields: {list(self._names)}")
        array = getattr(self, name)
        if value is not array:
            array[...] = value

    def stacked(self, count: int) -> EpisodeRows:
        """Rows of `count` arms with this one's fields (shapes and dtypes), zeroed."""
        return EpisodeRows(
            count,
            **{
                name: (getattr(self, name).shape[1:], getattr(self, name).dtype)
                for name in self._names
            },
        )

    def share(self, other: EpisodeRows, row: int) -> None:
        """Make every field a view of row `row` of `other`'s (keeping this one's values)."""
        for name in self._names:
            shared = getattr(other, name)[row : row + 1]
            shared[...] = getattr(self, name)
            object.__setattr__(self, name, shared)

    def take(self, arms: Sequence[int]) -> EpisodeRows:
        """Copies of the rows `arms` (see `put`)."""
        taken = EpisodeRows(0)
        object.__setattr__(taken, "_names", self._names)
        for name in self._names:
            object.__setattr__(taken, name, getattr(self, name)[arms])
        return taken

    def put(self, arms: Sequence[int], rows: EpisodeRows) -> None:
        """Write `rows` (from `take(arms)`) back into the rows `arms`."""
        for name in self._names:
            getattr(self, name)[arms] = getattr(rows, name)

    def snapshot(self) -> dict[str, np.ndarray]:
        """Copies of the arrays (for a saved state)."""
        return {name: getattr(self, name).copy() for name in self._names}

    def restore(self, snapshot: Mapping[str, np.ndarray]) -> None:
        """Write a `snapshot` back in place."""
        if set(snapshot) != set(self._names):
            raise ValueError(f"a snapshot of other rows: {sorted(snapshot)}, these: {self._names}")
        for name in self._names:
            getattr(self, name)[...] = snapshot[name]

    def __getstate__(self) -> dict[str, Any]:
        return {"_names": self._names, **self.snapshot()}

    def __setstate__(self, state: dict[str, Any]) -> None:
        for name, value in state.items():
            object.__setattr__(self, name, value)


def _field(field: Any) -> tuple[tuple[int, ...], Any]:
    """(shape, dtype) from `(3,)` (float64) or `((3,), dtype)`."""
    if len(field) == 2 and isinstance(field[0], tuple):
        return tuple(field[0]), field[1]
    return tuple(field), np.float64


class Task:
    """The base of every task. A task declares, as data:

    - `control_modes`: the control modes it can be run in (the env refuses others; a task
      whose variants differ sets it per instance);
    - `option_keys`: its reset options;
    - `reward_terms`: the info keys holding its reward's terms (not in a reset's info);
    - `reads_joint_torque`: whether `evaluate` reads `ArmState.joint_torque` (the env then
      computes the actuators' forces at the final state);
    - `reads_sensors`: whether `evaluate` reads every substep's `sensordata`;
    - `applies_forces`: whether `before_step` writes external forces;
    - `moving_marker`: whether the target marker follows `marker_position()` over the episode
      (placed whenever a frame is drawn);

    and implements:

    - `build(spec)`: add scene elements (surfaces, sensors) before the model is compiled;
    - `bind(model, arm, control_dt)`: learn ids and sizes of the compiled model; make `rows`
      and `observation_space`;
    - `reset(rng, arm, options) -> qpos`: start an episode in row 0 of `rows` (sample its goal
      or reference, or take it from `options`); return the initial joint positions;
    - `before_step(data, time)` (optional): write the step's external forces
      (`data.xfrc_applied`) before its physics;
    - `evaluate(rows, state, action, sensordata) -> Evaluation`: score n arms at once (numpy
      over rows, the same operations on every row). `action` is (n, na), or None at a reset;
      `sensordata`, for a task with `reads_sensors` (else None), is (n, substeps,
      nsensordata) after a step and (n, 1, nsensordata), the reset state's readings, at a
      reset. It updates the rows' per-episode statistics (running errors, peak
      forces), so it is called exactly once per reset and per step.
    - `marker_position()`: where the visual target marker goes (None: hidden).
    """

    control_modes: ClassVar[tuple[str, ...]] = (
        "torque",
        "torque_gravcomp",
        "joint_position",
        "joint_delta",
        "ee_delta",
    )
    option_keys: ClassVar[tuple[str, ...]] = ()
    reward_terms: ClassVar[tuple[str, ...]] = ()
    reads_joint_torque: ClassVar[bool] = False
    reads_sensors: ClassVar[bool] = False
    applies_forces: ClassVar[bool] = False
    moving_marker: ClassVar[bool] = False

    observation_space: spaces.Space
    observation_layout: dict[str, slice]  # (made by bind: name -> slice of the observation)
    rows: EpisodeRows
    #: Env steps per episode, for a task whose reference ends (its rows then hold
    #: `truncation_steps`, which the env sets: `ArmEnv.follows_time_limit`).
    episode_steps: int

    @property
    def description(self) -> str:
        """The task for messages: its class, and the variant where it has one."""
        return type(self).__name__

    def build(self, spec: mujoco.MjSpec) -> None:
        """Add task-specific scene elements before the model is compiled (none by default)."""

    def bind(self, model: mujoco.MjModel, arm: Arm, control_dt: float) -> None:
        raise NotImplementedError

    def reset(
        self, rng: np.random.Generator, arm: Arm, options: dict[str, Any] | None
    ) -> np.ndarray:
        raise NotImplementedError

    def before_step(self, data: mujoco.MjData, time: float) -> None:
        """Write this step's external forces into `data` (none by default)."""

    def evaluate(
        self,
        rows: EpisodeRows,
        state: ArmState,
        action: np.ndarray | None,
        sensordata: np.ndarray | None,
    ) -> Evaluation:
        raise NotImplementedError

    def marker_position(self) -> np.ndarray | None:
        return None


def norm3(vectors: np.ndarray) -> np.ndarray:
    """|v| of 3-vectors over the last axis, summed x, y, z in order as `mujoco.mju_norm3` and
    `mju_dist3` do, so that one arm's and a batch's are bit for bit equal (numpy sums fewer
    than 8 numbers along an axis one after the other; `np.vecdot`'s kernel does not)."""
    return np.sqrt((vectors * vectors).sum(axis=-1))


def sum_of_squares(values: np.ndarray) -> np.ndarray:
    """x . x over the last axis (`np.vecdot`: numpy's dot kernel on every row)."""
    return np.vecdot(values, values)


def step_times(episode_steps: int, dt: float) -> np.ndarray:
    """The nominal times of an episode's steps 0..episode_steps and of the step after the
    last (whose reference the marker shows during the last step)."""
    return np.arange(episode_steps + 2) * dt
