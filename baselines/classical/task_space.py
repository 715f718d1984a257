"""Task-space torque controllers: Cartesian impedance and operational-space control (OSC).

Both follow an end-effector reference p0(t), v0(t): on ArmReach-v0 a min-jerk straight line from
the observed start to the target over `duration` s; on envs whose observation carries a reference
(ArmImpedance-v0, ArmTrack-v0 with reference="task") that one. Position only: orientation is left
free, and the redundant joints are handled in the nullspace. Every quantity has a leading row axis
(one row per env of a batch; see `baselines.classical.common`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np

from arm_envs.robot import ArmRows
from baselines.classical.common import (
    ArmController,
    MinJerkRows,
    as_duration,
    as_gain,
    as_positive,
    as_row,
    ee_line_durations,
    gram,
    matvec,
    matvec_t,
    solve_spd,
)
from baselines.classical.joint_space import as_posture
from baselines.policy import Batch


@dataclass
class CartesianPlans:
    """Per-episode state of a task-space controller, one row per env."""

    steps: np.ndarray  # (R,) control steps since the episode started
    q_start: np.ndarray  # (R, n) the configuration the episode started in
    trajectory: MinJerkRows | None  # the planned end-effector line (None: observed reference)
    reference: dict[str, np.ndarray] = field(default_factory=dict)  # at the last step


class CartesianController(ArmController):
    """Shared reference handling of the task-space controllers."""

    def __init__(
        self,
        env: gym.Env,
        duration: float,
        max_duration: float,
        max_speed: float,
        model_xml: str | Path | None = None,
    ) -> None:
        super().__init__(env, model_xml=model_xml)
        self.duration = as_duration(duration, "duration")
        self.max_duration = as_duration(max_duration, "max_duration")
        self.max_speed = as_positive(max_speed, "max_speed")
        self.observed_reference = "ee_pos_ref" in self.layout
        self.require_goal_or("ee_pos_ref")

    def new_state(self, rows: int) -> CartesianPlans:
        return CartesianPlans(
            steps=np.zeros(rows, dtype=np.int64),
            q_start=np.zeros((rows, self.n)),
            trajectory=None
            if self.observed_reference
            else MinJerkRows(rows, 3, self.dt, self.max_duration),
        )

    def start_episodes(self, plans: CartesianPlans, rows: np.ndarray, obs: Batch) -> None:
        m = self.measure(obs)
        plans.steps[rows] = 0
        plans.q_start[rows] = m.q
        if not self.observed_reference:
            goal = self.read(obs, "target")
            durations = ee_line_durations(
                m.ee_pos, goal, self.max_speed, self.duration, self.max_duration
            )
            plans.trajectory.plan(rows, m.ee_pos, goal, durations)

    def reference(
        self, plans: CartesianPlans, obs: Batch
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, acceleration) of the end-effector reference, each (R, 3)."""
        if self.observed_reference:
            x, v = self.read(obs, "ee_pos_ref"), self.read(obs, "ee_vel_ref")
            acc = self.read(obs, "ee_acc_ref") if "ee_acc_ref" in self.layout else np.zeros(x.shape)
            return x, v, acc
        return plans.trajectory(plans.steps)


class ImpedanceController(CartesianController):
    """`impedance`: tau = J^T (K (p0 - p) + D (v0 - v)) + g(q) + nullspace damping.

    The course's impedance law with gravity compensation from RNEA. The nullspace term
    -(I - J^T J^+T) D_null dq damps the self-motion of the redundant arm without disturbing the
    end effector (J^+ = J^T (J J^T + damping^2 I)^-1, damped least squares). K in N/m, D in
    N s/m, D_null in N m s/rad.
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
        model_xml: str | Path | None = None,
    ) -> None:
        super().__init__(env, duration, max_duration, max_speed, model_xml=model_xml)
        self.stiffness = as_gain(stiffness, 3, "stiffness")
        self.damping = as_gain(damping, 3, "damping")
        self.nullspace_damping = float(as_gain(nullspace_damping, 1, "nullspace_damping")[0])
        self.jacobian_damping = as_positive(jacobian_damping, "jacobian_damping")
        self._damping_identity = self.jacobian_damping**2 * np.eye(3)
        self._stiffness, self._damping = as_row(self.stiffness), as_row(self.damping)
        self._arm_rows = ArmRows(self.arm, jacobian=True, gravity=True)

    def act(self, plans: CartesianPlans, obs: Batch) -> np.ndarray:
        m = self.measure(obs)
        p0, v0, _ = self.reference(plans, obs)
        plans.steps += 1
        plans.reference = {"x": p0, "dx": v0}
        arm = self._arm_rows(m.q)
        jac = arm.jacobian
        force = self._stiffness * (p0 - arm.position) + self._damping * (v0 - matvec(jac, m.dq))
        if not self.nullspace_damping:
            return self.torque_action(matvec_t(jac, force) + arm.gravity)
        # tau = J^T F + g + (I - J^T J^+T) w with w = -D_null dq, where
        # J^T J^+T w = J^T (J J^T + damping^2 I)^-1 J w: one solve for both terms.
        w = -self.nullspace_damping * m.dq
        projected = solve_spd(gram(jac, self._damping_identity), matvec(jac, w))
        return self.torque_action(matvec_t(jac, force - projected) + arm.gravity + w)


class OSCController(CartesianController):
    """`osc`: operational-space control with the task-space inertia Lambda = (J M^-1 J^T)^-1.

    F = Lambda (ddx_ref + Kp (x_ref - x) + Kd (v_ref - v)),
    tau = J^T F + c(q, dq) + g(q) + N^T tau0,
    with the dynamically consistent nullspace projector N^T = I - J^T (M^-1 J^T Lambda)^T and
    tau0 = M (k_null (posture - q) - d_null dq) pulling towards a posture (the start
    configuration unless given). Kp in 1/s^2, Kd in 1/s: the end effector behaves as a unit mass.
    The J-dot dq term is neglected (small at these speeds).

    Computed as tau = J^T Lambda (a - J a0) + c + g + M a0 with a0 = M^-1 tau0 (the same law:
    N^T tau0 = tau0 - J^T Lambda J M^-1 tau0), so one 3 x 3 solve serves both terms.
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
        model_xml: str | Path | None = None,
    ) -> None:
        super().__init__(env, duration, max_duration, max_speed, model_xml=model_xml)
        self.kp = as_gain(kp, 3, "kp")
        self.kd = as_gain(kd, 3, "kd")
        self.nullspace_kp = float(as_gain(nullspace_kp, 1, "nullspace_kp")[0])
        self.nullspace_kd = float(as_gain(nullspace_kd, 1, "nullspace_kd")[0])
        self.posture = None if posture is None else as_posture(posture, self.n)
        self._kp, self._kd = as_row(self.kp), as_row(self.kd)
        self._posture = None if self.posture is None else as_row(self.posture)
        # Lambda is damped: J M^-1 J^T is singular where the arm is stretched (q = 0, straight up)
        self._singularity_damping = 1e-4 * np.eye(3)
        self._arm_rows = ArmRows(self.arm, jacobian_minv=True, mass=True, bias=True)

    def act(self, plans: CartesianPlans, obs: Batch) -> np.ndarray:
        m = self.measure(obs)
        x_ref, v_ref, a_ref = self.reference(plans, obs)
        plans.steps += 1
        plans.reference = {"x": x_ref, "dx": v_ref}
        arm = self._arm_rows(m.q, m.dq)
        jac = arm.jacobian
        accel = a_ref + self._kp * (x_ref - arm.position) + self._kd * (v_ref - matvec(jac, m.dq))
        posture = plans.q_start if self._posture is None else self._posture
        a0 = self.nullspace_kp * (posture - m.q) - self.nullspace_kd * m.dq  # M^-1 tau0
        inverse_inertia = np.matmul(arm.jacobian_minv, jac.transpose(0, 2, 1))  # J M^-1 J^T
        inverse_inertia += self._singularity_damping
        force = solve_spd(inverse_inertia, accel - matvec(jac, a0))
        tau = matvec_t(jac, force) + arm.bias + matvec(arm.mass, a0)
        return self.torque_action(tau)
