"""Joint-space controllers: IK then PD, quintic joint trajectories, resolved-rate control.

Each computes a joint reference (q_ref, dq_ref, ddq_ref) per step and turns it into an action:
in `torque` mode by a velocity-limited PD on the nominal dynamics (see
`JointReferenceController`), optionally with the reference acceleration as feed-forward
(computed torque); in `joint_position` mode the env's own PD + gravity compensation tracks q_ref.
Every controller keeps to the drives' limits with margin (`baselines.classical.common.JointLimits`):
its IK solutions and joint references stay `joint_margin` inside the joint range, its planned
motions peak at `velocity_margin` times the velocity limits, and the PD never asks a joint for
more speed than that, nor for more than it can brake from in front of the range's end.

On ArmReach-v0 they plan their reference from the observed start and target; on ArmTrack-v0 they
follow the reference the observation carries. Every quantity has a leading row axis (one row per
env of a batch; see `baselines.classical.common`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike

from arm_envs.checks import boolean, real_array
from arm_envs.ik import IKSolver
from arm_envs.robot import COURSE_POSTURE, Arm, ArmRows
from baselines.classical.common import (
    BRAKING_ACCELERATION,
    JOINT_MARGIN,
    VELOCITY_MARGIN,
    ArmController,
    Measured,
    MinJerkRows,
    as_duration,
    as_gain,
    as_positive,
    as_row,
    ee_line_durations,
    gram,
    matvec,
    matvec_t,
    planned_durations,
    solve_spd,
)
from baselines.policy import Batch

#: Joint-space gains in acceleration units (1/s^2, 1/s): the PD acts through the mass matrix, so
#: every joint responds like a critically damped unit mass at about 10 rad/s wherever the arm is.
#: Fixed torque gains cannot do that at the env's 50 Hz: the iiwa's joint 3 inertia ranges from
#: 0.14 to 0.99 kg m^2 over the workspace, and gains stiff enough for the heavy case make the light
#: case unstable under a 20 ms zero-order hold.
DEFAULT_KP = 100.0
DEFAULT_KD = 20.0


def solve_ik_rows(
    solver: IKSolver, targets: np.ndarray, q0: np.ndarray, posture: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(q, converged) of `solver.solve(targets[i], q0[i], posture)` for every row.

    Several rows go through `solve_batch`, which validates its arguments once and equals solve
    row by row; one row goes through solve itself, which sets up less.
    """
    if len(targets) == 1:
        result = solver.solve(targets[0], q0[0], posture)
        return result.q[np.newaxis], np.array([result.converged])
    batch = solver.solve_batch(targets, q0, posture)
    return batch.q, batch.converged


@dataclass
class JointPlans:
    """Per-episode state of a joint-space controller, one row per env."""

    steps: np.ndarray  # (R,) control steps since the episode started
    q_start: np.ndarray  # (R, n) the configuration the episode started in
    q_goal: np.ndarray  # (R, n) the IK solution (ik), the held configuration (stiff_joint)
    ik_converged: np.ndarray  # (R,) whether the IK solve of q_goal converged
    q_integrated: np.ndarray  # (R, n) resolved rate: the integrated joint reference
    ik_target: np.ndarray  # (R, 3) stiff_joint: the target q_goal solves (NaN: none yet)
    trajectory: MinJerkRows | None = None  # the planned joint trajectory or end-effector line
    reference: dict[str, np.ndarray] = field(default_factory=dict)  # at the last step

    @classmethod
    def empty(cls, rows: int, n: int, trajectory: MinJerkRows | None) -> JointPlans:
        return cls(
            steps=np.zeros(rows, dtype=np.int64),
            q_start=np.zeros((rows, n)),
            q_goal=np.zeros((rows, n)),
            ik_converged=np.ones(rows, dtype=bool),
            q_integrated=np.zeros((rows, n)),
            ik_target=np.full((rows, 3), np.nan),
            trajectory=trajectory,
        )


class JointReferenceController(ArmController):
    """Tracks a joint reference (q_ref, dq_ref, ddq_ref).

    torque mode, a velocity-limited PD acting through the nominal dynamics:

        v_cmd = clip(dq_ref + (Kp / Kd)(q_ref - q), v_lo(q), v_hi(q)),
        a = clip(Kd (v_cmd - dq) [+ ddq_ref], a_lo, a_hi),
        tau = M(q) a + c(q, dq) + g(q) + D dq,

    with [v_lo, v_hi] and [a_lo, a_hi] from `self.limits` (`JointLimits`: at most
    velocity_margin times the drives' velocity limits, slower in front of a joint range's end,
    and the accelerations that reach those velocities within one control period). Unsaturated
    the PD is exactly a = Kp e + Kd de/dt on every joint. The velocity-product torques c(q, dq)
    are compensated because the velocity loop cannot hold its limit without: measured on
    ArmReach-v0, the centrifugal and Coriolis accelerations M^-1 c reach 14 rad/s^2 at the elbow
    and the P velocity loop (Kd = 20 / s) settled 46 % above the limit it was asked for. With
    `feedforward` (computed torque) the reference acceleration ddq_ref is added to a.
    joint_position mode: the env's own PD + gravity compensation tracks q_ref.
    """

    control_modes: ClassVar[tuple[str, ...]] = ("torque", "joint_position")
    #: whether `reference` needs the end-effector position and Jacobian
    uses_jacobian: ClassVar[bool] = False
    max_duration: float  # (set by the controllers that plan a trajectory: trajectory_dims)

    def __init__(
        self,
        env: gym.Env,
        kp: float | ArrayLike = DEFAULT_KP,
        kd: float | ArrayLike = DEFAULT_KD,
        feedforward: bool = False,
        model_xml: str | Path | None = None,
        velocity_margin: float = VELOCITY_MARGIN,
        joint_margin: float = JOINT_MARGIN,
        braking_acceleration: float = BRAKING_ACCELERATION,
    ) -> None:
        super().__init__(
            env,
            model_xml=model_xml,
            velocity_margin=velocity_margin,
            joint_margin=joint_margin,
            braking_acceleration=braking_acceleration,
        )
        self.kp = as_gain(kp, self.n, "kp")
        self.kd = as_gain(kd, self.n, "kd")
        if np.any(self.kd < 1e-6):
            raise ValueError(
                f"gain 'kd' must be at least 1e-6 for every joint, got {self.kd.tolist()}"
            )
        self.feedforward = boolean("'feedforward'", feedforward)
        self._kp_over_kd = as_row(self.kp / self.kd)
        self._torque_limits = as_row(self.arm.torque_limits)
        self._kd = as_row(self.kd)
        self._joint_damping = as_row(self.arm.damping)
        torque = self.control_mode == "torque"
        # What one pass of the arm model computes per row, for the reference and the control law.
        self._arm_rows = ArmRows(
            self.arm,
            jacobian=self.uses_jacobian,
            mass=torque,
            bias=torque,
        )
        self._evaluates = torque or self.uses_jacobian

    def trajectory_dims(self) -> int | None:
        """Dimensions of the planned trajectory (None: no trajectory)."""
        return None

    def ik_solver(self, **options: float) -> IKSolver:
        """An IK solver on a copy of the nominal arm whose joint range is shrunk by the joint
        margin, so that its solutions (and what it iterates through) keep that distance from
        the range's ends: a solution at a range's end would be a target the PD could only
        reach by driving the joint into its stop."""
        arm = Arm.from_xml(self.model_xml, ee_site=self.arm.ee_site)
        arm.joint_limits = np.concatenate([self.limits.low, self.limits.high]).T.copy()
        # (`options` are IKOptions fields, never IKSolver's own `options` argument)
        return IKSolver(arm, **options)  # type: ignore[arg-type]

    def new_state(self, rows: int) -> JointPlans:
        dims = self.trajectory_dims()
        trajectory = None if dims is None else MinJerkRows(rows, dims, self.dt, self.max_duration)
        return JointPlans.empty(rows, self.n, trajectory)

    def reference(
        self, plans: JointPlans, m: Measured, arm: ArmRows, obs: Batch
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_ref, dq_ref, ddq_ref) of every row for this step."""
        raise NotImplementedError

    def act(self, plans: JointPlans, obs: Batch) -> np.ndarray:
        m = self.measure(obs)
        arm = self._arm_rows(m.q, m.dq) if self._evaluates else self._arm_rows
        q_ref, dq_ref, ddq_ref = self.reference(plans, m, arm, obs)
        plans.steps += 1
        plans.reference = {"q": q_ref, "dq": dq_ref}
        if self.control_mode != "torque":
            return self.position_action(q_ref)
        limits = self.limits
        v_lo, v_hi = limits.velocity_bounds(m.q)
        v_cmd = dq_ref + self._kp_over_kd * (q_ref - m.q)
        v_cmd = np.minimum(np.maximum(v_cmd, v_lo), v_hi)
        accel = self._kd * (v_cmd - m.dq)
        if self.feedforward:  # computed torque: M (ddq_ref + a) + c + g + D dq
            accel += ddq_ref
        # the accelerations that reach [v_lo, v_hi] within one control period, at most
        rate = 1.0 / self.dt
        accel = np.minimum(np.maximum(accel, (v_lo - m.dq) * rate), (v_hi - m.dq) * rate)
        passive = arm.bias + self._joint_damping * m.dq
        inertial = matvec(arm.mass, accel)
        # Scaled as a whole (its direction kept) where a drive could not deliver it: the env
        # would clip each torque alone, and the coupled joints would then accelerate off the
        # commanded direction (measured: stiff_joint's first step, 26 % past a velocity limit).
        room = np.maximum(self._torque_limits - np.abs(passive), 0.0)
        excess = (np.abs(inertial) / np.maximum(room, 1e-9)).max(axis=1, keepdims=True)
        tau = inertial / np.maximum(excess, 1.0) + passive
        return self.torque_action(tau)


class IKController(JointReferenceController):
    """`ik` / `ik_nullspace`: solve IK to the target once, then hold that configuration by PD."""

    def __init__(
        self,
        env: gym.Env,
        kp: float | ArrayLike = DEFAULT_KP,
        kd: float | ArrayLike = DEFAULT_KD,
        posture: str | ArrayLike | None = None,
        model_xml: str | Path | None = None,
        velocity_margin: float = VELOCITY_MARGIN,
        joint_margin: float = JOINT_MARGIN,
        braking_acceleration: float = BRAKING_ACCELERATION,
    ) -> None:
        super().__init__(
            env,
            kp=kp,
            kd=kd,
            model_xml=model_xml,
            velocity_margin=velocity_margin,
            joint_margin=joint_margin,
            braking_acceleration=braking_acceleration,
        )
        self.posture = None if posture is None else as_posture(posture, self.n)
        self.require_goal_or()
        self._ik = self.ik_solver()

    def start_episodes(self, plans: JointPlans, rows: np.ndarray, obs: Batch) -> None:
        q = self.measure(obs).q
        q_goal, converged = solve_ik_rows(self._ik, self.read(obs, "target"), q, self.posture)
        plans.steps[rows] = 0
        plans.q_start[rows] = q
        plans.q_goal[rows] = q_goal
        plans.ik_converged[rows] = converged

    def reference(self, plans, m, arm, obs):
        zero = np.zeros(plans.q_goal.shape)
        return plans.q_goal.copy(), zero, zero


class JointTrajectoryController(JointReferenceController):
    """`joint_trajectory`: a quintic (min-jerk) joint trajectory from the start to the IK solution
    over `duration` s, tracked by PD + gravity compensation; `computed_torque` adds the
    inverse-dynamics feed-forward. On ArmTrack-v0 (reference="joint") it tracks the observed
    reference instead of planning one."""

    def __init__(
        self,
        env: gym.Env,
        kp: float | ArrayLike = DEFAULT_KP,
        kd: float | ArrayLike = DEFAULT_KD,
        duration: float = 1.0,
        max_duration: float = 2.2,
        feedforward: bool = False,
        posture: str | ArrayLike | None = None,
        model_xml: str | Path | None = None,
        velocity_margin: float = VELOCITY_MARGIN,
        joint_margin: float = JOINT_MARGIN,
        braking_acceleration: float = BRAKING_ACCELERATION,
    ) -> None:
        super().__init__(
            env,
            kp=kp,
            kd=kd,
            feedforward=feedforward,
            model_xml=model_xml,
            velocity_margin=velocity_margin,
            joint_margin=joint_margin,
            braking_acceleration=braking_acceleration,
        )
        self.duration = as_duration(duration, "duration")
        self.max_duration = as_duration(max_duration, "max_duration")
        self.posture = None if posture is None else as_posture(posture, self.n)
        self.observed_reference = "q_ref" in self.layout
        self.require_goal_or("q_ref")
        self._ik = self.ik_solver()

    def trajectory_dims(self) -> int | None:
        return None if self.observed_reference else self.n

    def start_episodes(self, plans: JointPlans, rows: np.ndarray, obs: Batch) -> None:
        q = self.measure(obs).q
        plans.steps[rows] = 0
        plans.q_start[rows] = q
        if self.observed_reference:
            plans.q_goal[rows] = q
            return
        q_goal, converged = solve_ik_rows(self._ik, self.read(obs, "target"), q, self.posture)
        plans.q_goal[rows] = q_goal
        plans.ik_converged[rows] = converged
        # Slow enough for the joint velocity limits, but done within the episode.
        durations = planned_durations(
            q_goal - q, self.limits.velocity, self.duration, self.max_duration
        )
        assert plans.trajectory is not None  # (planned: not an observed reference)
        plans.trajectory.plan(rows, q, q_goal, durations)

    def reference(self, plans, m, arm, obs):
        if self.observed_reference:
            return self.read(obs, "q_ref"), self.read(obs, "dq_ref"), self.read(obs, "ddq_ref")
        return plans.trajectory(plans.steps)


class ResolvedRateController(JointReferenceController):
    """`resolved_rate` / `resolved_rate_nullspace`: a min-jerk straight line of the end effector,
    dq_des = J^+ (xdot_des + P (x_des - x)) [+ (I - J^+ J) k_null (posture - q)],
    integrated to a joint reference and tracked by joint velocity (PD) control.

    J^+ is the damped least-squares inverse J^T (J J^T + damping^2 I)^-1 of the position Jacobian.
    On ArmTrack-v0 (reference="task") x_des and xdot_des come from the observation.
    """

    uses_jacobian = True

    def __init__(
        self,
        env: gym.Env,
        kp: float | ArrayLike = DEFAULT_KP,
        kd: float | ArrayLike = DEFAULT_KD,
        duration: float = 1.0,
        max_duration: float = 2.2,
        max_speed: float = 1.0,
        p_gain: float = 10.0,
        damping: float = 0.02,
        posture: str | ArrayLike | None = None,
        nullspace_gain: float = 1.0,
        model_xml: str | Path | None = None,
        velocity_margin: float = VELOCITY_MARGIN,
        joint_margin: float = JOINT_MARGIN,
        braking_acceleration: float = BRAKING_ACCELERATION,
    ) -> None:
        super().__init__(
            env,
            kp=kp,
            kd=kd,
            model_xml=model_xml,
            velocity_margin=velocity_margin,
            joint_margin=joint_margin,
            braking_acceleration=braking_acceleration,
        )
        self.duration = as_duration(duration, "duration")
        self.max_duration = as_duration(max_duration, "max_duration")
        self.max_speed = as_positive(max_speed, "max_speed")
        self.p_gain = as_gain(p_gain, 3, "p_gain")
        self._p_gain = as_row(self.p_gain)
        self.damping = as_positive(damping, "damping")
        self.posture = None if posture is None else as_posture(posture, self.n)
        self.nullspace_gain = float(as_gain(nullspace_gain, 1, "nullspace_gain")[0])
        self._posture = None if self.posture is None else as_row(self.posture)
        self.observed_reference = "ee_pos_ref" in self.layout
        self.require_goal_or("ee_pos_ref")
        self._damping_identity = self.damping**2 * np.eye(3)

    def trajectory_dims(self) -> int | None:
        return None if self.observed_reference else 3

    def start_episodes(self, plans: JointPlans, rows: np.ndarray, obs: Batch) -> None:
        m = self.measure(obs)
        plans.steps[rows] = 0
        plans.q_start[rows] = m.q
        plans.q_goal[rows] = m.q
        plans.q_integrated[rows] = m.q
        if not self.observed_reference:
            goal = self.read(obs, "target")
            durations = ee_line_durations(
                m.ee_pos, goal, self.max_speed, self.duration, self.max_duration
            )
            assert plans.trajectory is not None  # (planned: not an observed reference)
            plans.trajectory.plan(rows, m.ee_pos, goal, durations)

    def reference(self, plans, m, arm, obs):
        if self.observed_reference:
            x_des, xdot_des = self.read(obs, "ee_pos_ref"), self.read(obs, "ee_vel_ref")
        else:
            x_des, xdot_des, _ = plans.trajectory(plans.steps)
        jac = arm.jacobian
        task = xdot_des + self._p_gain * (x_des - arm.position)
        # dq = J^+ task + (I - J^+ J) z = z + J^T (J J^T + damping^2 I)^-1 (task - J z)
        if self._posture is not None:
            z = self.nullspace_gain * (self._posture - m.q)
            dq_des = matvec_t(
                jac, solve_spd(gram(jac, self._damping_identity), task - matvec(jac, z))
            )
            dq_des += z
        else:
            dq_des = matvec_t(jac, solve_spd(gram(jac, self._damping_identity), task))
        # Scaled (the direction kept) to velocity_margin times the drives' velocity limits, and
        # integrated within the range shrunk by the joint margin (dividing by 1 is exact).
        scale = (np.abs(dq_des) / self.limits.velocity).max(axis=1, keepdims=True)
        dq_des /= np.maximum(scale, 1.0)
        q_next = plans.q_integrated + dq_des * self.dt
        plans.q_integrated = self.limits.clip_positions(q_next)
        return plans.q_integrated, dq_des, np.zeros(dq_des.shape)


def as_posture(value: str | ArrayLike, n: int) -> np.ndarray:
    """A nullspace posture: "course" (`COURSE_POSTURE`) or n finite joint angles within +-2 pi
    rad (a fresh array)."""
    if isinstance(value, str):
        if value != "course":
            raise ValueError(f"'posture' must be 'course' or {n} joint angles, got {value!r}")
        return COURSE_POSTURE[:n].copy()
    posture = real_array(
        "'posture'",
        value,
        finite=False,
        copy=True,
        expected=f"'course' or {n} joint angles (rad)",
    )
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
    every direction, it pushes into a surface as hard as the drives allow instead of yielding.

    A row whose target has not moved since its last converged solve keeps that solution: the
    solve from it would return it unchanged (it already meets the tolerance), so skipping it
    changes nothing but the cost.
    """

    def __init__(
        self,
        env: gym.Env,
        kp: float | ArrayLike = 900.0,
        kd: float | ArrayLike = 60.0,
        model_xml: str | Path | None = None,
        velocity_margin: float = VELOCITY_MARGIN,
        joint_margin: float = JOINT_MARGIN,
        braking_acceleration: float = BRAKING_ACCELERATION,
    ) -> None:
        super().__init__(
            env,
            kp=kp,
            kd=kd,
            model_xml=model_xml,
            velocity_margin=velocity_margin,
            joint_margin=joint_margin,
            braking_acceleration=braking_acceleration,
        )
        self.require_goal_or("ee_pos_ref")
        self._target = "ee_pos_ref" if "ee_pos_ref" in self.layout else "target"
        # Options validated once for the solve of every step; no restarts: the warm start from
        # the last solution is the branch to stay on.
        self._ik = self.ik_solver(restarts=0)

    def start_episodes(self, plans: JointPlans, rows: np.ndarray, obs: Batch) -> None:
        q = self.measure(obs).q
        plans.steps[rows] = 0
        plans.q_start[rows] = q
        plans.q_goal[rows] = q
        plans.ik_converged[rows] = False
        plans.ik_target[rows] = np.nan

    def reference(self, plans, m, arm, obs):
        target = self.read(obs, self._target)
        stale = ~(plans.ik_converged & (target == plans.ik_target).all(axis=1))
        # Row by row, in place: gathering the stale rows for one batched solve and scattering
        # the results back costs ~5 us of fancy indexing, half of a warm-started solve.
        for row in stale.nonzero()[0]:  # (~0.7 us less than np.flatnonzero's wrapper)
            result = self._ik.solve(target[row], plans.q_goal[row])
            plans.q_goal[row] = result.q
            plans.ik_converged[row] = result.converged
            plans.ik_target[row] = target[row]
        zero = np.zeros(plans.q_goal.shape)
        return plans.q_goal.copy(), zero, zero
