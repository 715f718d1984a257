"""Task-space torque controllers: Cartesian impedance and operational-space control (OSC).

Both follow an end-effector reference p0(t), v0(t): on ArmReach-v0 a min-jerk straight line from
the observed start to the target over `duration` s; on envs whose observation carries a reference
(ArmImpedance-v0, ArmTrack-v0 with reference="task") that one. Position only: orientation is left
free, and the redundant joints are handled in the nullspace.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from arm_envs.trajectories import MinJerk
from baselines.classical.common import ArmController, as_duration, as_gain, as_positive
from baselines.classical.joint_space import as_posture, ee_line


@dataclass
class CartesianPlan:
    x_start: np.ndarray
    x_goal: np.ndarray | None
    q_start: np.ndarray
    trajectory: MinJerk | None = None
    steps: int = 0
    reference: dict[str, np.ndarray] = field(default_factory=dict)


class CartesianController(ArmController):
    """Shared reference handling of the task-space controllers."""

    def __init__(
        self, env: gym.Env, duration: float, max_duration: float, max_speed: float
    ) -> None:
        super().__init__(env)
        self.duration = as_duration(duration, "duration")
        self.max_duration = as_duration(max_duration, "max_duration")
        self.max_speed = as_positive(max_speed, "max_speed")
        self.observed_reference = "ee_pos_ref" in self.layout
        self.require_goal_or("ee_pos_ref")

    def reset_row(self, obs: Any) -> CartesianPlan:
        m = self.measure(obs)
        goal = None if self.observed_reference else self.read(obs, "target").copy()
        trajectory = (
            None
            if goal is None
            else ee_line(m.ee_pos, goal, self.max_speed, self.duration, self.max_duration)
        )
        return CartesianPlan(
            x_start=m.ee_pos.copy(), x_goal=goal, q_start=m.q.copy(), trajectory=trajectory
        )

    def reference(self, plan: CartesianPlan, obs: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.observed_reference:
            acc = self.read(obs, "ee_acc_ref") if "ee_acc_ref" in self.layout else np.zeros(3)
            return self.read(obs, "ee_pos_ref"), self.read(obs, "ee_vel_ref"), acc
        return plan.trajectory(plan.steps * self.dt)


class ImpedanceController(CartesianController):
    """`impedance`: tau = J^T (K (p0 - p) + D (v0 - v)) + g(q) + nullspace damping.

    The course's impedance law with gravity compensation from RNEA. The nullspace term
    -(I - J^T J^+T) D_null dq damps the self-motion of the redundant arm without disturbing the
    end effector. K in N/m, D in N s/m, D_null in N m s/rad.
    """

    def __init__(
        self,
        env: gym.Env,
        stiffness: object = 400.0,
        damping: object = 60.0,
        nullspace_damping: float = 5.0,
        duration: float = 1.0,
        max_duration: float = 2.2,
        max_speed: float = 1.0,
        jacobian_damping: float = 0.02,
    ) -> None:
        super().__init__(env, duration, max_duration, max_speed)
        self.stiffness = as_gain(stiffness, 3, "stiffness")
        self.damping = as_gain(damping, 3, "damping")
        self.nullspace_damping = float(as_gain(nullspace_damping, 1, "nullspace_damping")[0])
        self.jacobian_damping = as_positive(jacobian_damping, "jacobian_damping")
        self._identity = np.eye(self.n)
        self._damping_identity = self.jacobian_damping**2 * np.eye(3)

    def act_row(self, plan: CartesianPlan, obs: Any) -> np.ndarray:
        m = self.measure(obs)
        p0, v0, _ = self.reference(plan, obs)
        plan.steps += 1
        plan.reference = {"x": p0, "dx": v0}
        arm = self.arm.evaluate(m.q, gravity=True)
        jac = arm.jacobian[:3]
        force = self.stiffness * (p0 - arm.position) + self.damping * (v0 - jac @ m.dq)
        tau = jac.T @ force + arm.gravity
        if self.nullspace_damping:
            jjt = jac @ jac.T
            jjt += self._damping_identity
            pinv = jac.T @ np.linalg.inv(jjt)
            null = self._identity - jac.T @ pinv.T
            tau += null @ (-self.nullspace_damping * m.dq)
        return self.torque_action(tau)


class OSCController(CartesianController):
    """`osc`: operational-space control with the task-space inertia Lambda = (J M^-1 J^T)^-1.

    F = Lambda (ddx_ref + Kp (x_ref - x) + Kd (v_ref - v)),
    tau = J^T F + c(q, dq) + g(q) + N^T tau0,
    with the dynamically consistent nullspace projector N^T = I - J^T (M^-1 J^T Lambda)^T and
    tau0 = M (k_null (posture - q) - d_null dq) pulling towards a posture (the start
    configuration unless given). Kp in 1/s^2, Kd in 1/s: the end effector behaves as a unit mass.
    The J-dot dq term is neglected (small at these speeds).
    """

    def __init__(
        self,
        env: gym.Env,
        kp: object = 100.0,
        kd: object = 20.0,
        nullspace_kp: float = 10.0,
        nullspace_kd: float = 5.0,
        duration: float = 1.0,
        max_duration: float = 2.2,
        max_speed: float = 1.0,
        posture: object = None,
    ) -> None:
        super().__init__(env, duration, max_duration, max_speed)
        self.kp = as_gain(kp, 3, "kp")
        self.kd = as_gain(kd, 3, "kd")
        self.nullspace_kp = float(as_gain(nullspace_kp, 1, "nullspace_kp")[0])
        self.nullspace_kd = float(as_gain(nullspace_kd, 1, "nullspace_kd")[0])
        self.posture = None if posture is None else as_posture(posture, self.n)
        self._singularity_damping = 1e-4 * np.eye(3)

    def act_row(self, plan: CartesianPlan, obs: Any) -> np.ndarray:
        m = self.measure(obs)
        x_ref, v_ref, a_ref = self.reference(plan, obs)
        plan.steps += 1
        plan.reference = {"x": x_ref, "dx": v_ref}
        arm = self.arm.evaluate(m.q, m.dq, mass=True, bias=True)
        jac, mass = arm.jacobian[:3], arm.mass
        mass_inv_jt = np.linalg.solve(mass, jac.T)  # M^-1 J^T
        # Lambda, damped: J M^-1 J^T is singular where the arm is stretched (q = 0, straight up)
        task_inertia = np.linalg.inv(jac @ mass_inv_jt + self._singularity_damping)
        accel = a_ref + self.kp * (x_ref - arm.position) + self.kd * (v_ref - jac @ m.dq)
        tau = jac.T @ (task_inertia @ accel) + arm.bias
        posture = plan.q_start if self.posture is None else self.posture
        tau0 = mass @ (self.nullspace_kp * (posture - m.q) - self.nullspace_kd * m.dq)
        dyn_pinv = mass_inv_jt @ task_inertia  # the dynamically consistent inverse J-bar
        tau += tau0 - jac.T @ (dyn_pinv.T @ tau0)
        return self.torque_action(tau)
