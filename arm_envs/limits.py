"""The arm's limits, judged at every physics substep: joint range, joint speed, torque.

The physics runs `frame_skip` substeps per env step; a joint can overshoot its velocity limit,
or an actuator sit at its torque limit, between two env steps and be back by the next. So
`LimitMonitor` records, after every substep, the state that substep produced (qpos, qvel) and
the actuator forces that acted during it (MuJoCo computes `actuator_force` at the state the
substep starts from and holds it through the substep), and `LimitMonitor.report` judges them
all at once after the step.

What counts as a violation:

- joint limit: a joint beyond its range (`jnt_range`) in a state a substep produced (MuJoCo's
  joint limits are soft constraints, so a joint driven into its stop goes slightly past it);
- joint velocity: |dq_i| above the drive's velocity limit (the MJCF's custom numeric
  `joint_velocity_limits`) in such a state;
- torque saturation: an actuator delivering its full torque limit (`actuator_force` at the
  bound of its force or control range) during a substep.

The limits are the simulated robot's own (the env's model): what the robot's safety controller
would check, not what a controller believes.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from arm_envs.robot import Arm

#: An actuator within this fraction of its torque limit counts as saturated (the force MuJoCo
#: clamps to the limit can come back a rounding error short of it).
SATURATION_TOLERANCE = 1e-9
_STATE = mujoco.mjtState.mjSTATE_QPOS | mujoco.mjtState.mjSTATE_QVEL

#: The info keys `LimitMonitor.report` adds to every step's info.
LIMIT_KEYS = (
    "joint_limit_violation",
    "joint_velocity_violation",
    "torque_saturation",
    "peak_joint_speed_ratio",
)


class LimitMonitor:
    """Records one env step's substeps (`record` after each) and reports its limit violations.

    Args:
        model, data: the simulation (the env's own).
        arm: the simulated arm (its joint, velocity and torque limits).
        substeps: the physics substeps of one env step (the env's frame_skip).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, arm: Arm, substeps: int):
        self._model, self._data = model, data
        n = arm.n
        self._names = arm.joint_names
        self._states = np.zeros((substeps, model.nq + model.nv))  # [qpos, qvel] per substep
        self._forces = np.zeros((substeps, model.nu))  # actuator_force during each substep
        self._low, self._high = arm.joint_limits[:, 0], arm.joint_limits[:, 1]
        self._velocity_limits = arm.velocity_limits
        self._torque_limits = arm.torque_limits
        self._saturated_at = arm.torque_limits * (1.0 - SATURATION_TOLERANCE)
        self._q, self._dq = slice(0, n), slice(model.nq, model.nq + n)
        self._count = 0

    def start(self) -> None:
        """A new env step begins."""
        self._count = 0

    def record(self) -> None:
        """After a substep: the state it produced and the actuator forces that acted in it."""
        row = self._count
        mujoco.mj_getState(self._model, self._data, self._states[row], _STATE)
        self._forces[row] = self._data.actuator_force
        self._count = row + 1

    @property
    def recorded(self) -> int:
        """How many substeps of the current step have been recorded."""
        return self._count

    def report(self, time: float) -> tuple[dict[str, Any], str | None]:
        """The step's limit info (`LIMIT_KEYS`) and, if a limit was violated, a sentence naming
        the first violation (the joint, the value and the limit; the step ended at `time` s)."""
        rows = slice(0, self._count)
        q = self._states[rows, self._q]
        speed_ratio = np.abs(self._states[rows, self._dq]) / self._velocity_limits
        beyond = (q < self._low) | (q > self._high)
        saturated = np.abs(self._forces[rows]) >= self._saturated_at
        peak = float(speed_ratio.max()) if self._count else 0.0
        info = {
            "joint_limit_violation": bool(beyond.any()),
            "joint_velocity_violation": peak > 1.0,
            "torque_saturation": bool(saturated.any()),
            "peak_joint_speed_ratio": peak,
        }
        if not (info["joint_limit_violation"] or info["joint_velocity_violation"]):
            return info, None  # saturation is the drives' own limit at work, not a hazard
        if info["joint_velocity_violation"]:
            substep, joint = np.unravel_index(int(np.argmax(speed_ratio)), speed_ratio.shape)
            speed = abs(self._states[substep, self._dq][joint])
            return info, (
                f"{self._names[joint]} velocity {speed:.3f} rad/s beyond its limit "
                f"{self._velocity_limits[joint]:.4f} rad/s (substep {substep + 1} of the step "
                f"ending at t = {time:.3f} s)"
            )
        substep, joint = (int(v) for v in np.argwhere(beyond)[0])
        angle = q[substep, joint]
        return info, (
            f"{self._names[joint]} position {angle:.4f} rad beyond its range "
            f"[{self._low[joint]:.4f}, {self._high[joint]:.4f}] rad (substep {substep + 1} of "
            f"the step ending at t = {time:.3f} s)"
        )
