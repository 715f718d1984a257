"""The arm's limits, judged at every physics substep: joint range, joint speed, torque.

The physics runs `frame_skip` substeps per env step; a joint can overshoot its velocity limit,
or a joint's drive sit at its torque limit, between two env steps and be back by the next. So
every substep is recorded, the state it produced (qpos, qvel) and the joint torques the
actuators delivered during it (MuJoCo computes `qfrc_actuator` at the state the substep starts
from and holds it through the substep), and `judge` judges a step's records all at once after
the step.

The records come from `arm_envs.physics.StepPhysics` (a `mujoco.batch.Batch` rollout, for a
single env as for a vector env's arms), and `judge` takes a batch of arms at once, each against
its own limits (`ArmLimits.stack`). A substep's state is MuJoCo's `mjSTATE_FULLPHYSICS` row
(`RECORDED_STATE`: time, qpos, qvel, ...), as `mj_getState` writes it and the batch records it.

What counts as a violation:

- joint limit: a joint beyond its range (`jnt_range`) in a state a substep produced (MuJoCo's
  joint limits are soft constraints, so a joint driven into its stop goes slightly past it);
- joint velocity: |dq_i| above the drive's velocity limit (the MJCF's custom numeric
  `joint_velocity_limits`) in such a state;
- torque saturation: a joint's drive delivering its full torque limit during a substep:
  |qfrc_actuator_i| at the joint's torque limit (`Arm.torque_limits`: its `actuatorfrcrange`,
  else its motor's control range). `qfrc_actuator` is the joint torque MuJoCo actually applies:
  the actuator's output plus, where gravity compensation goes through the actuators
  (`actgravcomp`: torque_gravcomp and the servo modes), the compensating torque, the sum
  clipped to `actuatorfrcrange`. (The actuator's own output, `actuator_force`, is neither: a
  servo's PD force is not clipped, and a command at the limit can be delivered below it once
  the compensation is added, or one below it reach it.)

The limits are the simulated robot's own (the env's model): what the robot's safety controller
would check, not what a controller believes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from arm_envs.robot import Arm

#: A joint torque within this fraction of its torque limit counts as saturated (the torque
#: MuJoCo clamps to the limit can come back a rounding error short of it).
SATURATION_TOLERANCE = 1e-9
#: The physics state of a recorded substep (time, qpos, qvel, act, ...), in `mj_getState`'s
#: layout: what `mujoco.batch.Batch.rollout(record=(RECORDED_STATE, ...))` records too.
RECORDED_STATE = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)  # (an int: cheaper to pass)

#: The info keys a limit report adds to every step's info.
LIMIT_KEYS = (
    "joint_limit_violation",
    "joint_velocity_violation",
    "torque_saturation",
    "peak_joint_speed_ratio",
)


@dataclass(frozen=True, eq=False)
class ArmLimits:
    """The limits of one arm or of a batch of arms (`(arms, 1, n)` arrays, arm i's in row i,
    shaped to broadcast over a step's substeps), and where a recorded state row holds the arm's
    joints.

    `of` builds one arm's (views of its `Arm`'s arrays, so an edit made in place to them is
    judged from the next step on); `stack` a batch's (copies).
    """

    low: np.ndarray  # (arms, 1, n) joint range
    high: np.ndarray
    velocity: np.ndarray  # (arms, 1, n) joint velocity limits (rad/s)
    saturated_at: np.ndarray  # (arms, 1, n) joint torques counted as saturated (|tau| >= this)
    names: tuple[str, ...]  # the joints, for the messages
    q: slice  # the arm's joint positions in a `RECORDED_STATE` row
    dq: slice  # ... and velocities

    @classmethod
    def of(cls, model: mujoco.MjModel, arm: Arm) -> ArmLimits:
        n = arm.n
        start = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME)  # qpos follows time
        one = (1, 1, n)
        return cls(
            low=arm.joint_limits[:, 0].reshape(one),
            high=arm.joint_limits[:, 1].reshape(one),
            velocity=arm.velocity_limits.reshape(one),
            saturated_at=(arm.torque_limits * (1.0 - SATURATION_TOLERANCE)).reshape(one),
            names=tuple(arm.joint_names[:n]),
            q=slice(start, start + n),
            dq=slice(start + model.nq, start + model.nq + n),
        )

    @classmethod
    def stack(cls, limits: Sequence[ArmLimits]) -> ArmLimits:
        """One batch of the arms' limits, row i arm i's (they must share a layout)."""
        first = limits[0]
        for other in limits[1:]:
            if (other.names, other.q, other.dq) != (first.names, first.q, first.dq):
                raise ValueError("ArmLimits.stack needs arms with the same joints and layout")
        return cls(
            low=np.concatenate([limit.low for limit in limits]),
            high=np.concatenate([limit.high for limit in limits]),
            velocity=np.concatenate([limit.velocity for limit in limits]),
            saturated_at=np.concatenate([limit.saturated_at for limit in limits]),
            names=first.names,
            q=first.q,
            dq=first.dq,
        )

    def rows(self, arms: Sequence[int]) -> ArmLimits:
        """The limits of the arms `arms` (row indices), in that order."""
        return ArmLimits(
            self.low[arms],
            self.high[arms],
            self.velocity[arms],
            self.saturated_at[arms],
            self.names,
            self.q,
            self.dq,
        )


class LimitVerdicts:
    """What `judge` found in a batch of arms' records of one env step: per arm, its limit info
    (`info`) and the sentence naming its first violation (`violation`, built only when asked
    for: a safety stop needs it, the info does not)."""

    __slots__ = (
        "_beyond",
        "_dq",
        "_limits",
        "_q",
        "_speed_ratio",
        "beyond_range",
        "peak",
        "saturated",
    )

    def __init__(
        self,
        limits: ArmLimits,
        q: np.ndarray,
        dq: np.ndarray,
        speed_ratio: np.ndarray,
        beyond: np.ndarray,
        saturated: np.ndarray,
    ) -> None:
        self._limits, self._q, self._dq = limits, q, dq
        self._speed_ratio, self._beyond = speed_ratio, beyond
        # Per arm: the peak |dq_i| / limit_i over the substeps and joints, whether a joint left
        # its range, whether an actuator saturated.
        if speed_ratio.shape[1]:
            self.peak: np.ndarray = speed_ratio.max(axis=(1, 2))
        else:  # nothing recorded (no substep yet)
            self.peak = np.zeros(speed_ratio.shape[0])
        # (numpy's stubs give any(axis=...) `np.bool | ndarray`: here always an (arms,) array)
        self.beyond_range: np.ndarray = beyond.any(axis=(1, 2))  # type: ignore[assignment]
        self.saturated: np.ndarray = saturated.any(axis=(1, 2))  # type: ignore[assignment]

    def report(self, arm: int, time: float) -> tuple[dict[str, Any], str | None]:
        """Arm `arm`'s limit info and violation (`info`, `violation`)."""
        return self.info(arm), self.violation(arm, time)

    def info(self, arm: int) -> dict[str, Any]:
        """Arm `arm`'s limit info (`LIMIT_KEYS`), as Python values."""
        peak = self.peak[arm].item()
        return {
            "joint_limit_violation": self.beyond_range[arm].item(),
            "joint_velocity_violation": peak > 1.0,
            "torque_saturation": self.saturated[arm].item(),
            "peak_joint_speed_ratio": peak,
        }

    def columns(self) -> dict[str, np.ndarray]:
        """Every arm's limit info (`LIMIT_KEYS`), one (arms,) array per key."""
        return {
            "joint_limit_violation": self.beyond_range,
            "joint_velocity_violation": self.peak > 1.0,
            "torque_saturation": self.saturated,
            "peak_joint_speed_ratio": self.peak,
        }

    def violation(self, arm: int, time: float) -> str | None:
        """If arm `arm` violated a limit, a sentence naming the first violation (the joint, the
        value and the limit; the step ended at `time` s), else None. (Saturation is the drives'
        own limit at work, not a hazard: no violation.)"""
        limits = self._limits
        names = limits.names
        substep: int | np.intp
        joint: int | np.intp
        if self.peak[arm] > 1.0:
            ratio = self._speed_ratio[arm]
            substep, joint = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
            speed = abs(self._dq[arm][substep, joint])
            return (
                f"{names[joint]} velocity {speed:.3f} rad/s beyond its limit "
                f"{limits.velocity[arm, 0, joint]:.4f} rad/s (substep {substep + 1} of the step "
                f"ending at t = {time:.3f} s)"
            )
        if not self.beyond_range[arm]:
            return None
        substep, joint = (int(v) for v in np.argwhere(self._beyond[arm])[0])
        angle = self._q[arm][substep, joint]
        return (
            f"{names[joint]} position {angle:.4f} rad beyond its range "
            f"[{limits.low[arm, 0, joint]:.4f}, {limits.high[arm, 0, joint]:.4f}] rad (substep "
            f"{substep + 1} of the step ending at t = {time:.3f} s)"
        )


def judge(states: np.ndarray, forces: np.ndarray, limits: ArmLimits) -> LimitVerdicts:
    """Judge a batch of arms' records of one env step against their limits (row i of
    `limits` for arm i): `states` (arms, substeps, nstate) the `RECORDED_STATE` each substep
    produced, `forces` (arms, substeps, n) the joint torques the actuators delivered during
    it (`qfrc_actuator`: the arm's dofs are the model's).

    The one judging function, for a single env (a batch of one) and a vector env's arms alike,
    so that an arm gets the same verdict either way."""
    q = states[:, :, limits.q]
    dq = states[:, :, limits.dq]
    speed_ratio = np.abs(dq) / limits.velocity
    beyond = (q < limits.low) | (q > limits.high)
    saturated = np.abs(forces) >= limits.saturated_at
    return LimitVerdicts(limits, q, dq, speed_ratio, beyond, saturated)
