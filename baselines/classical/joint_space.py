"""Joint-space controllers: IK then PD, quintic joint trajectories, resolved-rate control.

Each computes a joint reference (q_ref, dq_ref, ddq_ref) per step and turns it into an action:
in `torque` mode by PD with gravity compensation, tau = Kp (q_ref - q) + Kd (dq_ref - dq) + g(q),
optionally with inverse-dynamics feed-forward (computed torque); in `joint_position` mode the env's
own PD + gravity compensation tracks q_ref.

On ArmReach-v0 they plan their reference from the observed start and target; on ArmTrack-v0 they
follow the reference the observation carries.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from arm_envs.ik import solve_ik
from arm_envs.robot import COURSE_POSTURE, ArmQuantities
from arm_envs.trajectories import PEAK_VELOCITY_FACTOR, MinJerk
from baselines.classical.common import ArmController, Measured, as_duration, as_gain, as_positive

#: Joint-space gains in acceleration units (1/s^2, 1/s): the PD acts through the mass matrix, so
#: every joint responds like a critically damped unit mass at about 10 rad/s wherever the arm is.
#: Fixed torque gains cannot do that at the env's 50 Hz: the iiwa's joint 3 inertia ranges from
#: 0.14 to 0.99 kg m^2 over the workspace, and gains stiff enough for the heavy case make the light
#: case unstable under a 20 ms zero-order hold.
DEFAULT_KP = 100.0
DEFAULT_KD = 20.0


@dataclass
class JointPlan:
    """Per-episode state of a joint-space controller."""

    q_start: np.ndarray
    q_goal: np.ndarray
    steps: int = 0
    ik_converged: bool = True
    q_integrated: np.ndarray | None = None
    x_start: np.ndarray | None = None
    x_goal: np.ndarray | None = None
    trajectory: MinJerk | None = None
    reference: dict[str, np.ndarray] = field(default_factory=dict)


class JointReferenceController(ArmController):
    """Tracks a joint reference (q_ref, dq_ref, ddq_ref).

    torque mode: tau = M(q) a + g(q), a = Kd (v_cmd - dq), v_cmd = dq_ref + (Kp / Kd)(q_ref - q)
    clipped to the joint velocity limits (a PD with gravity compensation that never asks a joint
    to move faster than it can; unsaturated it is exactly Kp e + Kd de/dt). With `feedforward`
    (computed torque) the inverse dynamics add M(q) ddq_ref + c(q, dq) + D dq.
    joint_position mode: the env's own PD + gravity compensation tracks q_ref.
    """

    control_modes: ClassVar[tuple[str, ...]] = ("torque", "joint_position")

    def __init__(
        self,
        env: gym.Env,
        kp: object = DEFAULT_KP,
        kd: object = DEFAULT_KD,
        feedforward: bool = False,
    ) -> None:
        super().__init__(env)
        self.kp = as_gain(kp, self.n, "kp")
        self.kd = as_gain(kd, self.n, "kd")
        if np.any(self.kd < 1e-6):
            raise ValueError(
                f"gain 'kd' must be at least 1e-6 for every joint, got {self.kd.tolist()}"
            )
        if not isinstance(feedforward, bool):
            raise TypeError(f"'feedforward' must be True or False, got {feedforward!r}")
        self.feedforward = feedforward
        self._velocity_limits = self.arm.velocity_limits
        self._kp_over_kd = self.kp / self.kd

    def reference(
        self, plan: JointPlan, m: Measured, arm: ArmQuantities, obs: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_ref, dq_ref, ddq_ref) for this step."""
        raise NotImplementedError

    def act_row(self, plan: JointPlan, obs: Any) -> np.ndarray:
        m = self.measure(obs)
        torque = self.control_mode == "torque"
        # One pass of the arm model serves the reference and the control law.
        arm = self.arm.evaluate(
            m.q,
            m.dq,
            mass=torque,
            gravity=torque and not self.feedforward,
            bias=torque and self.feedforward,
        )
        q_ref, dq_ref, ddq_ref = self.reference(plan, m, arm, obs)
        plan.steps += 1
        plan.reference = {"q": q_ref, "dq": dq_ref}
        if not torque:
            return self.position_action(q_ref)
        limit = self._velocity_limits
        v_cmd = np.minimum(np.maximum(dq_ref + self._kp_over_kd * (q_ref - m.q), -limit), limit)
        accel = self.kd * (v_cmd - m.dq)
        if self.feedforward:  # computed torque: M (ddq_ref + a) + c + g + D dq
            tau = arm.mass @ (ddq_ref + accel) + arm.bias + self.arm.damping * m.dq
        else:
            tau = arm.mass @ accel + arm.gravity
        return self.torque_action(tau)


def ee_line(
    start: np.ndarray, goal: np.ndarray, max_speed: float, duration: float, max_duration: float
) -> MinJerk:
    """A min-jerk straight line of the end effector, slow enough for `max_speed` (m/s)."""
    distance = np.array([np.linalg.norm(goal - start)])
    return MinJerk(
        start, goal, planned_duration(distance, np.array([max_speed]), duration, max_duration)
    )


def planned_duration(
    delta: np.ndarray, max_velocity: np.ndarray, duration: float, max_duration: float
) -> float:
    """`duration`, lengthened so the min-jerk peak velocity stays within `max_velocity`, capped."""
    needed = float(np.max(PEAK_VELOCITY_FACTOR * np.abs(delta) / max_velocity))
    return min(max(duration, needed), max_duration)


class IKController(JointReferenceController):
    """`ik` / `ik_nullspace`: solve IK to the target once, then hold that configuration by PD."""

    def __init__(
        self, env: gym.Env, kp: object = DEFAULT_KP, kd: object = DEFAULT_KD, posture: object = None
    ) -> None:
        super().__init__(env, kp=kp, kd=kd)
        self.posture = None if posture is None else as_posture(posture, self.n)
        self.require_goal_or()

    def reset_row(self, obs: Any) -> JointPlan:
        q = self.measure(obs).q
        result = solve_ik(self.arm, self.read(obs, "target"), q0=q, posture=self.posture)
        return JointPlan(q_start=q.copy(), q_goal=result.q, ik_converged=result.converged)

    def reference(self, plan, m, arm, obs):
        zero = np.zeros(self.n)
        return plan.q_goal, zero, zero


class JointTrajectoryController(JointReferenceController):
    """`joint_trajectory`: a quintic (min-jerk) joint trajectory from the start to the IK solution
    over `duration` s, tracked by PD + gravity compensation; `computed_torque` adds the
    inverse-dynamics feed-forward. On ArmTrack-v0 (reference="joint") it tracks the observed
    reference instead of planning one."""

    def __init__(
        self,
        env: gym.Env,
        kp: object = DEFAULT_KP,
        kd: object = DEFAULT_KD,
        duration: float = 1.0,
        max_duration: float = 2.2,
        feedforward: bool = False,
        posture: object = None,
    ) -> None:
        super().__init__(env, kp=kp, kd=kd, feedforward=feedforward)
        self.duration = as_duration(duration, "duration")
        self.max_duration = as_duration(max_duration, "max_duration")
        self.posture = None if posture is None else as_posture(posture, self.n)
        self.observed_reference = "q_ref" in self.layout
        self.require_goal_or("q_ref")

    def reset_row(self, obs: Any) -> JointPlan:
        q = self.measure(obs).q
        if self.observed_reference:
            return JointPlan(q_start=q.copy(), q_goal=q.copy())
        result = solve_ik(self.arm, self.read(obs, "target"), q0=q, posture=self.posture)
        # Slow enough for the joint velocity limits, but done within the episode.
        duration = planned_duration(
            result.q - q, self._velocity_limits, self.duration, self.max_duration
        )
        return JointPlan(
            q_start=q.copy(),
            q_goal=result.q,
            ik_converged=result.converged,
            trajectory=MinJerk(q, result.q, duration),
        )

    def reference(self, plan, m, arm, obs):
        if self.observed_reference:
            return self.read(obs, "q_ref"), self.read(obs, "dq_ref"), self.read(obs, "ddq_ref")
        return plan.trajectory(plan.steps * self.dt)


class ResolvedRateController(JointReferenceController):
    """`resolved_rate` / `resolved_rate_nullspace`: a min-jerk straight line of the end effector,
    dq_des = J^+ (xdot_des + P (x_des - x)) [+ (I - J^+ J) k_null (posture - q)],
    integrated to a joint reference and tracked by joint velocity (PD) control.

    J^+ is the damped least-squares inverse J^T (J J^T + damping^2 I)^-1 of the position Jacobian.
    On ArmTrack-v0 (reference="task") x_des and xdot_des come from the observation.
    """

    def __init__(
        self,
        env: gym.Env,
        kp: object = DEFAULT_KP,
        kd: object = DEFAULT_KD,
        duration: float = 1.0,
        max_duration: float = 2.2,
        max_speed: float = 1.0,
        p_gain: float = 10.0,
        damping: float = 0.02,
        posture: object = None,
        nullspace_gain: float = 1.0,
    ) -> None:
        super().__init__(env, kp=kp, kd=kd)
        self.duration = as_duration(duration, "duration")
        self.max_duration = as_duration(max_duration, "max_duration")
        self.max_speed = as_positive(max_speed, "max_speed")
        self.p_gain = as_gain(p_gain, 3, "p_gain")
        self.damping = as_positive(damping, "damping")
        self.posture = None if posture is None else as_posture(posture, self.n)
        self.nullspace_gain = float(as_gain(nullspace_gain, 1, "nullspace_gain")[0])
        self.observed_reference = "ee_pos_ref" in self.layout
        self.require_goal_or("ee_pos_ref")
        self._identity = np.eye(self.n)
        self._damping_identity = self.damping**2 * np.eye(3)

    def reset_row(self, obs: Any) -> JointPlan:
        m = self.measure(obs)
        goal = None if self.observed_reference else self.read(obs, "target").copy()
        trajectory = (
            None
            if goal is None
            else ee_line(m.ee_pos, goal, self.max_speed, self.duration, self.max_duration)
        )
        return JointPlan(
            q_start=m.q.copy(),
            q_goal=m.q.copy(),
            q_integrated=m.q.copy(),
            x_start=m.ee_pos.copy(),
            x_goal=goal,
            trajectory=trajectory,
        )

    def reference(self, plan, m, arm, obs):
        if self.observed_reference:
            x_des, xdot_des = self.read(obs, "ee_pos_ref"), self.read(obs, "ee_vel_ref")
        else:
            x_des, xdot_des, _ = plan.trajectory(plan.steps * self.dt)
        jac = arm.jacobian[:3]
        jjt = jac @ jac.T
        jjt += self._damping_identity
        pinv = jac.T @ np.linalg.inv(jjt)
        dq_des = pinv @ (xdot_des + self.p_gain * (x_des - arm.position))
        if self.posture is not None:
            dq_des += (self._identity - pinv @ jac) @ (self.nullspace_gain * (self.posture - m.q))
        # Joint velocity limits bound what the drives can follow.
        scale = np.max(np.abs(dq_des) / self._velocity_limits)
        if scale > 1.0:
            dq_des = dq_des / scale
        plan.q_integrated = self.arm.clip_to_limits(plan.q_integrated + dq_des * self.dt)
        return plan.q_integrated, dq_des, np.zeros(self.n)


def as_posture(value: object, n: int) -> np.ndarray:
    if isinstance(value, str):
        if value != "course":
            raise ValueError(f"'posture' must be 'course' or {n} joint angles, got {value!r}")
        return COURSE_POSTURE[:n].copy()
    try:
        posture = np.array(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as error:
        raise TypeError(
            f"'posture' must be 'course' or {n} joint angles (rad), got {value!r}"
        ) from error
    if posture.shape != (n,) or not np.all(np.isfinite(posture)):
        raise ValueError(f"'posture' must be {n} finite joint angles (rad), got {value!r}")
    if np.any(np.abs(posture) > 2 * np.pi):
        raise ValueError(
            f"'posture' must be joint angles within +-2 pi rad, got {posture.tolist()}"
        )
    return posture


class StiffJointController(JointReferenceController):
    """`stiff_joint`: stiff joint-space position control, the contrast that shows why impedance
    matters. Every step it solves IK for the end-effector reference (warm-started from the last
    solution) and holds that configuration with high-gain PD + gravity compensation: rigid in
    every direction, it pushes into a surface as hard as the drives allow instead of yielding."""

    def __init__(self, env: gym.Env, kp: object = 900.0, kd: object = 60.0) -> None:
        super().__init__(env, kp=kp, kd=kd)
        self.require_goal_or("ee_pos_ref")
        self._zero = np.zeros(self.n)

    def reset_row(self, obs: Any) -> JointPlan:
        q = self.measure(obs).q
        return JointPlan(q_start=q.copy(), q_goal=q.copy())

    def reference(self, plan, m, arm, obs):
        name = "ee_pos_ref" if "ee_pos_ref" in self.layout else "target"
        result = solve_ik(self.arm, self.read(obs, name), q0=plan.q_goal, restarts=0)
        plan.q_goal = result.q
        return result.q, self._zero, self._zero
