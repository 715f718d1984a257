"""The env's control modes: how an action in [-1, 1]^k becomes joint torques.

Every mode is a small class with three duties:

- `configure(spec)`: shape the MuJoCo model before it is compiled. Torque mode keeps the motors;
  `torque_gravcomp` keeps them and adds MuJoCo's gravity compensation through the actuators; the
  position modes (joint_position, joint_delta, ee_delta) turn the actuators into joint PD servos
  and switch on the same gravity compensation, so that PD + gravity compensation is evaluated by
  MuJoCo at every physics substep (stable at high gains, no Python per substep) and stays within
  the torque limits (`actuatorfrcrange`).
- `reset(q)`: clear internal state at the start of an episode.
- `apply(action, q)`: write `data.ctrl` for the next env step.

The stateless modes (torque, torque_gravcomp, joint_position) also offer `controls(actions)`: the
controls of a batch of actions at once, which `ArmVectorEnv` uses.

Actions reach `apply` validated by the env (shape, finiteness) and already clipped to [-1, 1].
"""

from __future__ import annotations

from typing import ClassVar

import mujoco
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike

from arm_envs.checks import real_number
from arm_envs.robot import Arm

CONTROL_MODES = ("torque", "torque_gravcomp", "joint_position", "joint_delta", "ee_delta")

#: Joint PD gains of the position servos (N m/rad, N m s/rad). Chosen for a damping ratio near one
#: with the iiwa's link and armature inertias; stable at the 2 ms step with implicitfast.
DEFAULT_KP = np.array([800.0, 800.0, 400.0, 400.0, 200.0, 100.0, 50.0])
DEFAULT_KD = np.array([80.0, 80.0, 40.0, 40.0, 15.0, 8.0, 4.0])


#: A PD gain: one number for every joint, or one per joint.
Gain = float | ArrayLike


def _as_gain(value: float | ArrayLike, n: int, name: str) -> np.ndarray:
    """A fresh float64 gain vector (never the caller's or the module's array)."""
    try:
        gain = np.array(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as error:
        raise TypeError(f"{name} must be a number or {n} numbers, got {value!r}") from error
    if gain.ndim == 0:
        gain = np.full(n, float(gain))
    if gain.shape != (n,):
        raise ValueError(f"{name} must be a number or {n} numbers, got shape {gain.shape}")
    if not np.all(np.isfinite(gain)) or np.any(gain < 0):
        raise ValueError(f"{name} must be finite and non-negative, got {gain.tolist()}")
    return gain


class TorqueControl:
    """`torque`: the action is the joint torque divided by the torque limits."""

    name: ClassVar[str] = "torque"
    #: Whether the controls depend on the action alone (`controls(actions)` for a batch).
    stateless: ClassVar[bool] = True

    def __init__(self, arm_dofs: int) -> None:
        self.action_space = spaces.Box(-1.0, 1.0, shape=(arm_dofs,), dtype=np.float32)
        self._scale = np.ones(arm_dofs)

    def configure(self, spec: mujoco.MjSpec) -> None:
        """Motors as in the MJCF; nothing to change."""

    def bind(self, arm: Arm, data: mujoco.MjData) -> None:
        self._scale = arm.torque_limits.copy()
        # Keep the MjData, not a view of data.ctrl: a pickled (or deep-copied) env must write
        # into its own copy's controls.
        self._data = data

    def reset(self, q: np.ndarray) -> None:
        """Stateless."""

    def apply(self, action: np.ndarray, q: np.ndarray) -> None:
        np.multiply(action, self._scale, out=self._data.ctrl)

    def controls(self, actions: np.ndarray) -> np.ndarray:
        """`data.ctrl` for a batch of actions (N, n), row by row what `apply` writes."""
        return actions * self._scale

    def hold_controls(self, q: np.ndarray, gravity: np.ndarray) -> np.ndarray:
        """The controls that held the arm at rest at q before the episode (what the drives act on
        until the first delayed action arrives): the nominal model's gravity torque `gravity`."""
        return np.clip(gravity, -self._scale, self._scale)


def _compensate_gravity_through_actuators(spec: mujoco.MjSpec) -> None:
    """Switch on MuJoCo's gravity compensation, applied through the actuators: the compensating
    torque is added to each joint's actuator force and clipped with it by `actuatorfrcrange`,
    so that command plus compensation never exceeds the real torque limits."""
    for actuator in spec.actuators:
        spec.joint(actuator.target).actgravcomp = True
    for body in spec.bodies[1:]:
        body.gravcomp = 1.0


class GravityCompensatedTorqueControl(TorqueControl):
    # (hold_controls: no torque on top of the drive's own compensation)
    """`torque_gravcomp`: `torque` with the arm's gravity compensation added underneath, as robot
    drives offer it (the iiwa's "gravity-compensated torque" mode): the action is the joint
    torque on top of the torque that holds the arm against gravity, divided by the torque limits.
    The sum is clipped to the torque limits. MuJoCo evaluates the compensation at every physics
    substep for the arm's bodies (gravcomp = 1 on each), the mechanism the servo modes use."""

    name: ClassVar[str] = "torque_gravcomp"
    stateless: ClassVar[bool] = True

    def configure(self, spec: mujoco.MjSpec) -> None:
        _compensate_gravity_through_actuators(spec)

    def hold_controls(self, q: np.ndarray, gravity: np.ndarray) -> np.ndarray:
        """No torque on top of the drive's own gravity compensation (see `TorqueControl`)."""
        return np.zeros(self._scale.size)


class _ServoControl:
    """Shared set-up of the position-servo modes: PD actuators plus MuJoCo gravity compensation."""

    def __init__(self, kp: Gain | None, kd: Gain | None, arm_dofs: int) -> None:
        self.kp = _as_gain(DEFAULT_KP if kp is None else kp, arm_dofs, "kp")
        self.kd = _as_gain(DEFAULT_KD if kd is None else kd, arm_dofs, "kd")

    def configure(self, spec: mujoco.MjSpec) -> None:
        for index, actuator in enumerate(spec.actuators):
            joint = spec.joint(actuator.target)
            actuator.set_to_position(kp=float(self.kp[index]), kv=float(self.kd[index]))
            actuator.ctrlrange = joint.range
            actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        _compensate_gravity_through_actuators(spec)

    def hold_controls(self, q: np.ndarray, gravity: np.ndarray) -> np.ndarray:
        """The controls that held the arm at rest at q before the episode (what the servos act on
        until the first delayed action arrives): the target q."""
        return np.array(q, dtype=np.float64)

    def bind(self, arm: Arm, data: mujoco.MjData) -> None:
        self.arm = arm
        self._data = data  # not a view of data.ctrl, so that pickled envs stay wired
        self._low = arm.joint_limits[:, 0].copy()
        self._high = arm.joint_limits[:, 1].copy()


class JointPositionControl(_ServoControl):
    """`joint_position`: the action maps linearly onto the joint range as the PD target."""

    name: ClassVar[str] = "joint_position"
    stateless: ClassVar[bool] = True

    def __init__(self, arm_dofs: int, kp: Gain | None = None, kd: Gain | None = None) -> None:
        super().__init__(kp, kd, arm_dofs)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(arm_dofs,), dtype=np.float32)

    def reset(self, q: np.ndarray) -> None:
        """Stateless."""

    def apply(self, action: np.ndarray, q: np.ndarray) -> None:
        self._data.ctrl[:] = self.controls(action)

    def controls(self, actions: np.ndarray) -> np.ndarray:
        """`data.ctrl` for an action, or a batch of them (N, n), row by row the same."""
        return self._low + 0.5 * (actions + 1.0) * (self._high - self._low)

    def action_for(self, q_target: np.ndarray) -> np.ndarray:
        """The action that asks for joint target q_target (inverse of `apply`)."""
        return 2.0 * (np.asarray(q_target) - self._low) / (self._high - self._low) - 1.0


class _DeltaServoControl(_ServoControl):
    """Shared by the modes whose action moves a joint-space servo target q* (kept by the env,
    reset to the measured configuration): the target stays within the joint limits and within
    `max_lag` rad of the measured configuration, so that a blocked arm (the floor, a table) does
    not wind it up; the PD servos pull the arm after it."""

    stateless: ClassVar[bool] = False  # (its joint target moves with every step)

    def __init__(
        self,
        kp: Gain | None,
        kd: Gain | None,
        arm_dofs: int,
        max_step: float,
        max_step_name: str,
        unit: str,
        max_lag: float,
    ) -> None:
        super().__init__(kp, kd, arm_dofs)
        self.max_step = real_number(
            max_step_name,
            max_step,
            low=0.0,
            high=1.0,
            low_open=True,
            expected=f"a number in (0, 1] {unit}",
        )
        self.max_lag = real_number("max_lag", max_lag, low=0.0, low_open=True)
        self.q_target = np.zeros(arm_dofs)

    def reset(self, q: np.ndarray) -> None:
        self.q_target = np.array(q, dtype=np.float64)

    def _move_target(self, target: np.ndarray, q: np.ndarray) -> None:
        """q* := `target` within the joint limits and `max_lag` of q; the servos' controls."""
        target = self.arm.clip_to_limits(target)
        self.q_target = np.minimum(np.maximum(target, q - self.max_lag), q + self.max_lag)
        self._data.ctrl[:] = self.q_target


class EEDeltaControl(_DeltaServoControl):
    """`ee_delta`: a bounded Cartesian displacement of the end effector per env step.

    Each step the displacement dx = action * max_step (m) is mapped through the damped
    least-squares inverse of the position Jacobian at the servo target q*, so the target moves
    by dx in Cartesian space (see `_DeltaServoControl` for the target's bounds).
    """

    name: ClassVar[str] = "ee_delta"

    def __init__(
        self,
        arm_dofs: int,
        kp: Gain | None = None,
        kd: Gain | None = None,
        max_step: float = 0.02,
        damping: float = 0.05,
        max_lag: float = 0.3,
    ) -> None:
        super().__init__(kp, kd, arm_dofs, max_step, "ee_max_step", "m", max_lag)
        self.damping = real_number("damping", damping, low=0.0, low_open=True)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)

    def apply(self, action: np.ndarray, q: np.ndarray) -> None:
        dx = action * self.max_step
        jac = self.arm.jacobian(self.q_target)[:3]
        jjt = jac @ jac.T
        jjt[np.diag_indices(3)] += self.damping**2
        self._move_target(self.q_target + jac.T @ np.linalg.solve(jjt, dx), q)


class JointDeltaControl(_DeltaServoControl):
    """`joint_delta`: a bounded step of the joint servos' targets per env step.

    The target q* moves by action * max_step (rad) per step (see `_DeltaServoControl` for its
    bounds). The joint-space counterpart of `ee_delta`, and the relative joint position action
    common in RL for arms: a policy commands motion rather than an absolute posture, so holding
    still is the zero action wherever the arm is.
    """

    name: ClassVar[str] = "joint_delta"

    def __init__(
        self,
        arm_dofs: int,
        kp: Gain | None = None,
        kd: Gain | None = None,
        max_step: float = 0.05,
        max_lag: float = 0.3,
    ) -> None:
        super().__init__(kp, kd, arm_dofs, max_step, "joint_max_step", "rad", max_lag)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(arm_dofs,), dtype=np.float32)

    def apply(self, action: np.ndarray, q: np.ndarray) -> None:
        self._move_target(self.q_target + action * self.max_step, q)


ControlMode = (
    TorqueControl
    | GravityCompensatedTorqueControl
    | JointPositionControl
    | JointDeltaControl
    | EEDeltaControl
)


def make_control(
    control_mode: str,
    arm_dofs: int,
    kp: Gain | None = None,
    kd: Gain | None = None,
    ee_max_step: float = 0.02,
    joint_max_step: float = 0.05,
) -> ControlMode:
    """The control mode named `control_mode`, or a ValueError listing the valid ones."""
    if not isinstance(control_mode, str) or control_mode not in CONTROL_MODES:
        raise ValueError(f"unknown control_mode {control_mode!r}; valid: {list(CONTROL_MODES)}")
    if control_mode in ("torque", "torque_gravcomp"):
        if kp is not None or kd is not None:
            raise ValueError(
                f"kp and kd apply to the position modes, not control_mode={control_mode!r}"
            )
        return (
            TorqueControl(arm_dofs)
            if control_mode == "torque"
            else (GravityCompensatedTorqueControl(arm_dofs))
        )
    if control_mode == "joint_position":
        return JointPositionControl(arm_dofs, kp=kp, kd=kd)
    if control_mode == "joint_delta":
        return JointDeltaControl(arm_dofs, kp=kp, kd=kd, max_step=joint_max_step)
    if control_mode == "ee_delta":
        return EEDeltaControl(arm_dofs, kp=kp, kd=kd, max_step=ee_max_step)
    raise ValueError(f"unknown control_mode {control_mode!r}; valid: {list(CONTROL_MODES)}")
