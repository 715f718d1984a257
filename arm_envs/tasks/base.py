"""What every task provides to `ArmEnv`, and the per-step state it is computed from.

A task is pure of the env: it never touches `MjData`. The env hands it an `ArmState` (copies of
the measured joint and end-effector state) and applies what the task asks for (the initial
configuration, external forces, marker positions).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import mujoco
import numpy as np
from gymnasium import spaces

from arm_envs.robot import Arm


@dataclass(slots=True)
class ArmState:
    """The measured state after an env step (all arrays are fresh copies, never written after).

    ee_vel is the end-effector velocity averaged over the last control period (the displacement
    divided by the period), which is what a controller running at the env's rate can see.

    `vector`, when given, is [q, dq, ee_pos, ee_vel] in one array, of which the four fields are
    views: the env measures them so (one gather), and tasks whose observation starts with these
    four copy it rather than concatenate them again. A batch of states may leave it None.
    """

    q: np.ndarray
    dq: np.ndarray
    ee_pos: np.ndarray
    ee_vel: np.ndarray
    time: float
    vector: np.ndarray | None = None


class ReferenceTable:
    """An episode's reference at every env step, tabulated at reset.

    The reference is evaluated once, vectorised, at the steps' nominal times k * dt (the physics
    clock drifts from them by rounding only), so that a step only looks its row up.

    - `rows[k]`: the observation's reference part at step k (reference values, then the phase);
    - `ee[k]`: the end-effector reference (m), for the errors and the target marker.

    The table must reach past the end of the reference's motion: later steps get its last row,
    which is right because every reference holds its final value once its motion has ended.
    """

    def __init__(self, rows: np.ndarray, ee: np.ndarray, dt: float) -> None:
        self.rows = rows
        self.ee = ee
        self._dt = dt
        self._last = len(rows) - 1

    @classmethod
    def times(cls, episode_steps: int, dt: float) -> np.ndarray:
        """The nominal times of an episode's steps 0..episode_steps and of the step after the
        last (whose reference the marker shows during the last step)."""
        return np.arange(episode_steps + 2) * dt

    def step(self, time: float) -> int:
        """The row of the env step nearest `time`."""
        return min(round(time / self._dt), self._last)

    def observation(self, state: ArmState, k: int) -> np.ndarray:
        """The observation of a reference task: the measured state [q, dq, ee_pos, ee_vel],
        then row k (one concatenation of the state's own array where it has one)."""
        if state.vector is not None:
            return np.concatenate((state.vector, self.rows[k]))
        return np.concatenate((state.q, state.dq, state.ee_pos, state.ee_vel, self.rows[k]))


class ComposedScore:
    """A task's `score` for tasks without one: its `reward`, then `info` and `is_success` added
    to the reward terms (a class, not a closure, so that an env holding it pickles)."""

    def __init__(self, task: Task) -> None:
        self.task = task

    def __call__(self, state: ArmState, action: np.ndarray) -> tuple[Any, dict[str, Any]]:
        reward, info = self.task.reward(state, action)
        info.update(self.task.info(state))
        info["is_success"] = self.task.is_success(state)
        return reward, info


#: A step's outcome as `ArmEnv.step` returns it: (observation, reward, terminated, truncated, info).
StepOutcome = tuple[Any, float, bool, bool, dict[str, Any]]


class OutcomeViews:
    """The per-step hooks of a task whose `outcome` is their one implementation.

    `outcome(state, data, action)` measures the state (what `measure` does: it reads `data` and
    updates the episode's statistics) and returns the step's whole outcome, `StepOutcome`, with
    `is_success` in its info. `ArmEnv` calls it once per step instead of `measure`,
    `observation`, `score`, `terminated` and `truncated`: each of those is a Python call, and
    the per-step Python is most of what the env costs beyond the physics. The other hooks are
    views of the last outcome, so that they cannot drift from it: `measure` evaluates it (for
    the state after a reset), and `observation`, `score`, `reward`, `info`, `is_success`,
    `terminated` and `truncated` read it for the state it was evaluated at.

    A subclass's `outcome` keeps what it returns in `_outcome` (and the state in
    `_outcome_state`) for the views, names its reward terms in `reward_terms`, and must not need
    the action beyond them (`measure` passes None). The views read the very observation and
    info the env returned for the step (`score` and `info` copy the dict), so what a wrapper
    adds to that info in place shows in them too.
    """

    reward_terms: tuple[str, ...] = ()
    _outcome_state: ArmState | None = None
    _outcome: StepOutcome

    def outcome(self, state: ArmState, data: mujoco.MjData, action: Any) -> StepOutcome:
        raise NotImplementedError

    def measure(self, state: ArmState, data: mujoco.MjData) -> None:
        self.outcome(state, data, None)

    def _last_outcome(self, state: ArmState) -> StepOutcome:
        if state is not self._outcome_state:
            raise ValueError(
                f"{type(self).__name__} has not measured this state: its views answer for the "
                "state of the env's last reset or step only"
            )
        return self._outcome

    def observation(self, state: ArmState) -> Any:
        return self._last_outcome(state)[0]

    def score(self, state: ArmState, action: Any) -> tuple[float, dict[str, Any]]:
        """The reward and the whole info (reward terms, metrics, `is_success`), a fresh dict."""
        outcome = self._last_outcome(state)
        return outcome[1], dict(outcome[4])

    def reward(self, state: ArmState, action: Any) -> tuple[float, dict[str, Any]]:
        reward, info = self.score(state, action)
        return reward, {key: info[key] for key in self.reward_terms}

    def info(self, state: ArmState) -> dict[str, Any]:
        info = self.score(state, None)[1]
        for key in (*self.reward_terms, "is_success"):
            del info[key]
        return info

    def is_success(self, state: ArmState) -> bool:
        return self._last_outcome(state)[4]["is_success"]

    def terminated(self, state: ArmState) -> bool:
        return self._last_outcome(state)[2]

    def truncated(self, state: ArmState) -> bool:
        return self._last_outcome(state)[3]


def step_scorer(task: Task) -> Callable[[ArmState, np.ndarray], tuple[Any, dict[str, Any]]]:
    """(reward, info) of a step for `task`: its own `score`, or `ComposedScore`."""
    score = getattr(task, "score", None)
    return ComposedScore(task) if score is None else score


def check_option_keys(
    options: dict[str, Any] | None,
    valid: tuple[str, ...],
    name: str = "options",
    unknown_label: str = "reset option(s)",
    context: str = "",
) -> dict[str, Any]:
    """`options` (a dict named `name`) as a dict, or an error naming the unknown keys (as
    `unknown_label`, then `context`) and the valid ones."""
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


def is_number(value: object) -> bool:
    """A real scalar (Python or numpy int/float), not a bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def positive_float(name: str, value: object) -> float:
    """`value` as a positive finite float, or an error naming `name`."""
    if not (is_number(value) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive number, got {value!r}")
    return float(value)


def non_negative_float(name: str, value: object) -> float:
    """`value` as a non-negative finite float, or an error naming `name`."""
    if not (is_number(value) and math.isfinite(value) and value >= 0):
        raise ValueError(f"{name} must be a non-negative number, got {value!r}")
    return float(value)


class Task(Protocol):
    """The interface `ArmEnv` relies on.

    Optional hooks, looked up once by `ArmEnv` (a task without them pays nothing per step):

    - `before_step(state, data) -> None`: called before every step's physics with the state
      the step starts from, to apply time-dependent inputs (external forces on `data`).
    - `measure(state, data) -> None`: called after every reset and every step (for a task with
      `outcome`, after every reset only: a step calls `outcome`), before
      `observation`/`reward`/`info`, with the env's `MjData` to read what `ArmState` does not
      carry (contact forces via `mj_contactForce`, actuator torques). It must not write `data`.
    - `measure_reads: str` (attribute): what `measure` reads beyond the kinematics, which the
      env then computes for the final state: "actuator forces" (`qfrc_actuator`,
      `actuator_force`) or "constraint forces" (the contacts and constraint forces too; the
      default).
    - `after_substeps(sensordata) -> None`: called once after every step's physics with the
      `sensordata` MuJoCo computed in each of its substeps (an array, substeps x nsensordata),
      to judge at physics resolution what the task's own sensors read (impedance: a contact
      sensor's arm-surface force). Each row holds what the substep computed at the state it
      started from: the forces that acted during that substep. It must not keep the array.
    - `score(state, action) -> (reward, info)`: the step's reward and its whole info (the
      reward terms, the `info` metrics and `is_success`) in one call, equal to what `reward`,
      `info` and `is_success` give together; the env calls it instead of those three.
    - `outcome(state, data, action) -> StepOutcome`: everything a step returns in one call,
      equal to `measure`, then `observation`, `score`, `terminated` and `truncated`; the env
      calls it after every step's physics instead of those (reset still calls them; see
      `OutcomeViews`).
    - `truncated(state) -> bool`: ends the episode as truncated (a task-defined length, such as
      a reference's duration); Gymnasium's TimeLimit still applies on top.
    - `moving_marker: bool` (attribute): when true, the env re-places the target marker at
      `marker_position()` before every step, not only at reset.
    - `batch_attributes: tuple[str, ...]` (attribute): the task's `observation`, `reward`,
      `info`, `is_success` and `terminated` also score a batch (an ArmState whose arrays have a
      leading env axis) once these per-episode attributes hold one row per env; `ArmVectorEnv`
      then scores its arms in one call. Only for tasks without `measure` and `truncated`.
    """

    observation_space: spaces.Space

    def build(self, spec: mujoco.MjSpec) -> None:
        """Add task-specific scene elements (tables, markers) before the model is compiled."""

    def bind(self, model: mujoco.MjModel, arm: Arm, control_dt: float) -> None:
        """Learn ids and sizes of the compiled model."""

    def reset(
        self, rng: np.random.Generator, arm: Arm, options: dict[str, Any] | None
    ) -> np.ndarray:
        """Start an episode: sample (or take from options) its goal; return the initial qpos."""

    def observation(self, state: ArmState) -> Any:
        """The observation for `state`."""

    def reward(self, state: ArmState, action: np.ndarray) -> tuple[float, dict[str, float]]:
        """The reward and its terms; the reward equals the weighted sum of the terms."""

    def is_success(self, state: ArmState) -> bool:
        """Whether the task is solved in `state`."""

    def terminated(self, state: ArmState) -> bool:
        """Whether the episode ends here (not counting the time limit)."""

    def info(self, state: ArmState) -> dict[str, Any]:
        """Task metrics for `info` (distances, tracking errors, forces)."""

    def marker_position(self) -> np.ndarray | None:
        """Where the visual target marker goes (None: hide it)."""
