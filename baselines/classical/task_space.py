"""Task-space torque controllers: Cartesian impedance and operational-space control (OSC).

Both control the end-effector site's full pose (6-D: rows [linear; angular] of the 6 x n site
Jacobian) with the redundant joint handled in the dynamically consistent nullspace, on the
controller's own nominal model (`baselines.classical.common`); `orientation="free"` controls the
position alone (3-D: the linear rows, the orientation left to the nullspace terms).

Position reference p0(t), v0(t), a0(t): on ArmReach-v0 a min-jerk straight line from the observed
start to the target over `duration` s; on envs whose observation carries a reference
(ArmImpedance-v0, ArmTrack-v0 with reference="task") that one; optionally held back near the
task's surface (the guarded approach, `approach_speed`; see `CartesianController`).

Orientation reference R_d (constant over the episode, `CartesianPlans.rotation_target`): where
the task declares a surface (ArmImpedance-v0: `task.surface.normal`, pointing from the free side
into the surface), the start orientation R_s turned by the smallest rotation that takes its tool
axis z_s (the site's z axis) onto the normal, so that the tool points into the surface and keeps
the rotation about its axis it started with:

    R_d = Rot(a, theta) R_s,   a theta = z_s x n / |z_s x n| * atan2(|z_s x n|, z_s . n);

elsewhere (or with `orientation="hold"`) the start orientation itself, R_d = R_s. R_s comes
from the controller's own forward kinematics of the observed start configuration. The
orientation error is the rotation vector e_R = log(R_d R^T) (world frame, |e_R| <= pi), from
MuJoCo's quaternion difference.

Every quantity has a leading row axis (one row per env of a batch; see
`baselines.classical.common`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, cast

import gymnasium as gym
import mujoco
import numpy as np
from numpy.typing import ArrayLike

from arm_envs.checks import boolean, one_of
from arm_envs.robot import ArmRows
from baselines.classical.common import (
    BRAKING_ACCELERATION,
    JOINT_MARGIN,
    VELOCITY_MARGIN,
    ArmController,
    DisturbanceEstimate,
    MinJerkRows,
    as_duration,
    as_gain,
    as_positive,
    as_row,
    ee_line_durations,
    matvec,
    matvec_t,
    solve_spd,
)
from baselines.classical.joint_space import as_posture
from baselines.policy import Batch

if TYPE_CHECKING:
    from arm_envs.env import ArmEnv

#: The default `singularity_floor`: the eigenvalues of J M^-1 J^T (1/kg along the linear rows,
#: 1/(kg m^2) along the angular ones) are raised to at least this before Lambda = (J M^-1 J^T)^-1,
#: which bounds Lambda by its inverse where the arm is stretched or its wrist straight (J loses
#: rank). Elsewhere Lambda is exact.
SINGULARITY_FLOOR = 1e-3


def task_inertia(
    jacobian: np.ndarray, jacobian_minv: np.ndarray, floor: float
) -> tuple[np.ndarray, np.ndarray]:
    """(Lambda, Lambda^1/2) of every row (R, k, k) from J (R, k, n) and J M^-1 (R, k, n).

    From the eigendecomposition J M^-1 J^T = V diag(w) V^T, with w raised to at least `floor`
    (singularity robustness, see SINGULARITY_FLOOR): Lambda = V diag(1/w) V^T and
    Lambda^1/2 = V diag(w^-1/2) V^T, both symmetric positive definite. np.linalg.eigh runs
    LAPACK on each row's matrix alone, so a row's result does not depend on the batch.
    """
    inverse = np.matmul(jacobian_minv, jacobian.transpose(0, 2, 1))
    if math.isfinite(np.vdot(inverse, inverse)):
        eigenvalues, vectors = np.linalg.eigh(inverse)
    else:  # (not from finite q) NaN rows rather than LAPACK's LinAlgError; the others as alone
        finite = np.isfinite(inverse).all(axis=(1, 2))
        eigenvalues = np.full(inverse.shape[:2], np.nan)
        vectors = np.full(inverse.shape, np.nan)
        if finite.any():
            eigenvalues[finite], vectors[finite] = np.linalg.eigh(inverse[finite])
    eigenvalues = np.maximum(eigenvalues, floor)
    transposed = vectors.transpose(0, 2, 1)
    inertia = np.matmul(vectors / eigenvalues[:, np.newaxis, :], transposed)
    root = np.matmul(vectors / np.sqrt(eigenvalues)[:, np.newaxis, :], transposed)
    return inertia, root


@dataclass
class CartesianPlans:
    """Per-episode state of a task-space controller, one row per env."""

    steps: np.ndarray  # (R,) control steps since the episode started
    q_start: np.ndarray  # (R, n) the configuration the episode started in
    trajectory: MinJerkRows | None  # the planned end-effector line (None: observed reference)
    rotation_target: np.ndarray  # (R, 3, 3) R_d, the desired site orientation (world frame)
    quat_target: np.ndarray  # (R, 4) R_d as a unit quaternion (w, x, y, z)
    #: (R,) the guarded reference's depth into the surface at the last step (-inf: the guard
    #: did not watch that step)
    guard_depth: np.ndarray
    #: what the nominal model misses, for the joint-limit handling (see DisturbanceEstimate)
    disturbance: DisturbanceEstimate
    #: at the last step: "x", "dx" (the position reference), "rotation" (R_d) and, for OSC,
    #: "ddx_cmd" (R, 6), the commanded task acceleration [linear; angular]
    reference: dict[str, np.ndarray] = field(default_factory=dict)


def _dot3(vectors: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """vectors (R, 3) . direction (3,) per row, as explicit products and sums (the same
    operations for every row, whatever the batch)."""
    return (
        vectors[:, 0] * direction[0] + vectors[:, 1] * direction[1] + vectors[:, 2] * direction[2]
    )


def aligned_rotations(rotations: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Each rotation (R, 3, 3) turned by the smallest rotation that takes its z axis onto the
    unit vector `normal` (3,): Rodrigues' formula with the unnormalised axis a = z x n,
    Rot = I + [a]x + [a]x^2 / (1 + z . n); where z is opposite to n (z . n < -1 + 1e-9), the
    half turn about the rotation's own x axis, Rot = 2 x x^T - I."""
    z = np.ascontiguousarray(rotations[:, :, 2])
    axis = np.cross(z, normal)
    cos = _dot3(z, normal)
    skew = np.zeros(rotations.shape)
    skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    skew -= skew.transpose(0, 2, 1)
    opposite = cos < -1.0 + 1e-9
    scale = 1.0 / np.where(opposite, 1.0, 1.0 + cos)
    turn = np.eye(3) + skew + np.matmul(skew, skew) * scale[:, np.newaxis, np.newaxis]
    x = rotations[:, :, 0]
    half_turn = 2.0 * x[:, :, np.newaxis] * x[:, np.newaxis, :] - np.eye(3)
    turn = np.where(opposite[:, np.newaxis, np.newaxis], half_turn, turn)
    return np.matmul(turn, rotations)


def rotation_errors(quat_target: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """e_R = log(R_d R^T) for every row: the world-frame rotation vector (R, 3) that turns the
    current orientations `rotations` (R, 3, 3) onto the targets `quat_target` (R, 4).

    MuJoCo's mju_subQuat gives r with q * quat(r) = q_d (in the current site frame, angle in
    [-pi, pi]); R_d = R exp([r]x) = exp([R r]x) R, so e_R = R r.
    """
    local = np.empty((len(rotations), 3))
    quat = np.empty(4)
    for i in range(len(rotations)):
        mujoco.mju_mat2Quat(quat, rotations[i].reshape(9))
        mujoco.mju_subQuat(local[i], quat_target[i], quat)
    return matvec(rotations, local)


#: The `orientation` choices of the task-space controllers.
ORIENTATIONS = ("auto", "surface", "hold", "free")


class CartesianController(ArmController):
    """Shared reference handling of the task-space controllers: the position reference, the
    orientation target (see the module docstring) and the pose error.

    `orientation`: "surface" (the tool axis along the task's surface normal; the env's task must
    declare a surface), "hold" (the start orientation), "auto" ("surface" where the task declares
    one, else "hold") or "free" (no orientation control: the 3 linear rows only).
    `singularity_floor`: see `task_inertia` and SINGULARITY_FLOOR.

    Guarded approach (`approach_speed` m/s, None: off; only where the task declares a surface,
    from its constants `surface.point` and `surface.normal` n): while the measured end effector
    p is within `approach_distance` m of the surface's plane (or past it), the reference may go
    deeper into the surface than the last step's guarded reference (or than p, if deeper; from
    p's depth at the step the guard starts watching) by at most approach_speed * dt per step.
    With depth(y) = (y - point) . n,

        d_guard = min(depth(x_ref), max(d_guard_last, depth(p)) + approach_speed dt),

    x_ref is moved along n to depth d_guard, its normal velocity capped at approach_speed and
    its normal acceleration dropped where the guard holds it back. A touch-down then comes at
    about approach_speed whatever the task's reference does: with the tool face flat on the
    surface the arm's whole effective mass (about 10 kg at the table) stops within
    milliseconds, about 400 N per m/s of touch-down speed on ArmImpedance-v0's table. Away
    from the surface the reference is untouched; motion out of the surface is never held back.
    """

    #: what one pass of the arm model computes per row for the control law (set by subclasses)
    _arm_rows: ArmRows

    def __init__(
        self,
        env: gym.Env,
        duration: float,
        max_duration: float,
        max_speed: float,
        orientation: str = "auto",
        singularity_floor: float = SINGULARITY_FLOOR,
        approach_speed: float | None = None,
        approach_distance: float = 0.02,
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
        self.singularity_floor = as_positive(singularity_floor, "singularity_floor", maximum=1.0)
        self.duration = as_duration(duration, "duration")
        self.max_duration = as_duration(max_duration, "max_duration")
        self.max_speed = as_positive(max_speed, "max_speed")
        self.observed_reference = "ee_pos_ref" in self.layout
        self.require_goal_or("ee_pos_ref")
        one_of("'orientation'", orientation, list(ORIENTATIONS))
        task = cast("ArmEnv", env.unwrapped).task
        surface = getattr(task, "surface", None) if getattr(task, "surface_name", None) else None
        if orientation == "surface" and surface is None:
            raise ValueError(
                "orientation='surface' needs a task with a surface (task.surface_name set, as "
                f"on ArmImpedance-v0); this env's task {type(task).__name__} declares none"
            )
        self.orientation = orientation
        #: what `orientation` means on this env: "surface", "hold" or "free"
        self.orientation_mode = (
            ("surface" if surface is not None else "hold") if orientation == "auto" else orientation
        )
        #: rows of the task: 6 ([linear; angular]) or 3 (linear, orientation free)
        self.task_dims = 3 if self.orientation_mode == "free" else 6
        #: the unit normal the tool axis is aligned with (None: no surface alignment)
        self.surface_normal: np.ndarray | None = None
        if self.orientation_mode == "surface":
            assert surface is not None  # (checked above)
            normal = np.array(surface.normal, dtype=np.float64)
            self.surface_normal = normal / np.linalg.norm(normal)
        self.approach_speed = (
            None if approach_speed is None else as_positive(approach_speed, "approach_speed")
        )
        self.approach_distance = as_positive(approach_distance, "approach_distance", maximum=10.0)
        #: (point (3,), unit normal (3,)) of the surface the guard watches (None: no guard)
        self.guarded_surface: tuple[np.ndarray, np.ndarray] | None = None
        if self.approach_speed is not None and surface is not None:
            normal = np.array(surface.normal, dtype=np.float64)
            point = np.array(surface.point, dtype=np.float64)
            self.guarded_surface = (point, normal / np.linalg.norm(normal))

    def task_gains(self, linear: np.ndarray, angular: np.ndarray | None) -> np.ndarray:
        """Per-row gains of the task's rows as one (1, task_dims) row."""
        if self.task_dims == 3:
            return as_row(linear)
        return as_row(np.concatenate([linear, angular]))

    def arm_rows(self, q: np.ndarray, dq: np.ndarray | None = None) -> ArmRows:
        """The nominal arm evaluated at the rows of q (R, n) (and dq) as the control law reads
        it (Jacobians, J M^-1, ...: what `damping_matrices` and `act` take). The arrays are
        the controller's own, overwritten by its next evaluation (and by predict): copy what
        must outlive it. q, dq: finite float64 rows."""
        return self._arm_rows(q, dq)

    def new_state(self, rows: int) -> CartesianPlans:
        return CartesianPlans(
            steps=np.zeros(rows, dtype=np.int64),
            q_start=np.zeros((rows, self.n)),
            trajectory=None
            if self.observed_reference
            else MinJerkRows(rows, 3, self.dt, self.max_duration),
            rotation_target=np.tile(np.eye(3), (rows, 1, 1)),
            quat_target=np.tile([1.0, 0.0, 0.0, 0.0], (rows, 1)),
            guard_depth=np.full(rows, -np.inf),
            disturbance=DisturbanceEstimate(rows, self.n, self.dt),
        )

    def start_episodes(self, plans: CartesianPlans, rows: np.ndarray, obs: Batch) -> None:
        m = self.measure(obs)
        plans.steps[rows] = 0
        plans.q_start[rows] = m.q
        plans.guard_depth[rows] = -np.inf
        plans.disturbance.start(rows)
        if self.task_dims == 6:
            start = np.array([self.arm.fk(q)[1] for q in m.q]).reshape(-1, 3, 3)
            normal = self.surface_normal
            target = start if normal is None else aligned_rotations(start, normal)
            plans.rotation_target[rows] = target
            quat = np.empty((len(target), 4))
            for i, rotation in enumerate(target):
                mujoco.mju_mat2Quat(quat[i], rotation.reshape(9))
            plans.quat_target[rows] = quat
        if not self.observed_reference:
            goal = self.read(obs, "target")
            durations = ee_line_durations(
                m.ee_pos, goal, self.max_speed, self.duration, self.max_duration
            )
            assert plans.trajectory is not None  # (planned: not an observed reference)
            plans.trajectory.plan(rows, m.ee_pos, goal, durations)

    def reference(
        self, plans: CartesianPlans, obs: Batch, ee_pos: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, acceleration) of the end-effector reference, each (R, 3): the
        task's (observed or planned), guarded near the surface (see the class docstring) given
        the measured end-effector positions `ee_pos` (R, 3)."""
        if self.observed_reference:
            x, v = self.read(obs, "ee_pos_ref"), self.read(obs, "ee_vel_ref")
            acc = self.read(obs, "ee_acc_ref") if "ee_acc_ref" in self.layout else np.zeros(x.shape)
        else:
            assert plans.trajectory is not None  # (planned: not an observed reference)
            x, v, acc = plans.trajectory(plans.steps)
        if self.guarded_surface is None:
            return x, v, acc
        return self.guard(plans, x, v, acc, ee_pos)

    def guard(
        self,
        plans: CartesianPlans,
        x: np.ndarray,
        v: np.ndarray,
        acc: np.ndarray,
        ee_pos: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The guarded approach (class docstring): new arrays, `plans.guard_depth` updated."""
        point, normal = self.guarded_surface  # type: ignore[misc]
        arm_depth = _dot3(ee_pos - point, normal)
        near = arm_depth > -self.approach_distance
        if not np.count_nonzero(near):
            plans.guard_depth.fill(-np.inf)
            return x, v, acc
        speed_limit = float(self.approach_speed)  # type: ignore[arg-type]
        depth = _dot3(x - point, normal)
        allowed = np.maximum(plans.guard_depth, arm_depth) + speed_limit * self.dt
        held = near & (depth > allowed)
        guarded = np.where(held, allowed, depth)
        plans.guard_depth = np.where(near, guarded, -np.inf)
        if not np.count_nonzero(held):
            return x, v, acc
        speed = _dot3(v, normal)
        capped = np.where(held, np.minimum(speed, speed_limit), speed)
        along = normal[np.newaxis, :]
        x = x + (guarded - depth)[:, np.newaxis] * along
        v = v + (capped - speed)[:, np.newaxis] * along
        acc = acc - np.where(held, _dot3(acc, normal), 0.0)[:, np.newaxis] * along
        return x, v, acc

    def pose_errors(self, plans: CartesianPlans, x_ref: np.ndarray, arm: ArmRows) -> np.ndarray:
        """[x_ref - p; e_R] for every row (R, 6): the position and orientation errors
        (x_ref - p alone, (R, 3), where the orientation is free)."""
        if self.task_dims == 3:
            return x_ref - arm.position
        error = np.empty((len(x_ref), 6))
        np.subtract(x_ref, arm.position, out=error[:, :3])
        error[:, 3:] = rotation_errors(plans.quat_target, arm.rotation)
        return error


class ImpedanceController(CartesianController):
    """`impedance`: a 6-D Cartesian impedance with gravity compensation,

        F = K [p0 - p; e_R] + D ([v0; 0] - J dq),
        tau = J^T F + g(q) + N^T tau0,   N^T = I - J^T Lambda J M^-1,
        tau0 = -D_null dq + K_null (posture - q),

    with g(q) from RNEA, K = diag(stiffness (N/m), rotational_stiffness (N m/rad)), the task-space
    inertia Lambda = (J M^-1 J^T)^-1 and the dynamically consistent nullspace projector N^T, which
    passes tau0 (nullspace damping in N m s/rad, an optional posture pull in N m/rad towards
    `posture`, the start configuration by default) without any end-effector force.

    Damping: by default from the task-space inertia, with `damping_ratio` zeta (1: critical),

        D = zeta (Lambda^1/2 K^1/2 + K^1/2 Lambda^1/2),

    Lambda^1/2 from the eigendecomposition of J M^-1 J^T. In one dimension this is the critical
    damping 2 zeta sqrt(k lambda) of lambda x'' + d x' + k x = 0; where K is isotropic (or
    commutes with Lambda) D = 2 zeta Lambda^1/2 K^1/2 and every eigendirection of Lambda is
    damped with ratio zeta exactly; otherwise D stays symmetric positive definite and the ratios
    stay close to zeta. Elementwise, D_ij = zeta Lambda^1/2_ij (sqrt k_i + sqrt k_j).
    A fixed diagonal damping instead: `damping` (N s/m) and `rotational_damping` (N m s/rad),
    both given (`damping` alone where `orientation="free"`).

    `orientation` (see `CartesianController`): with "free" the law runs on the 3 linear rows
    (K, D, Lambda 3 x 3) and the rotational gains are unused.
    """

    def __init__(
        self,
        env: gym.Env,
        stiffness: float | ArrayLike = 400.0,
        rotational_stiffness: float | ArrayLike = 50.0,
        damping: float | ArrayLike | None = None,
        rotational_damping: float | ArrayLike | None = None,
        damping_ratio: float = 1.0,
        nullspace_damping: float = 5.0,
        nullspace_stiffness: float = 0.0,
        posture: str | ArrayLike | None = None,
        duration: float = 1.0,
        max_duration: float = 2.2,
        max_speed: float = 1.0,
        orientation: str = "auto",
        singularity_floor: float = SINGULARITY_FLOOR,
        approach_speed: float | None = None,
        approach_distance: float = 0.02,
        model_xml: str | Path | None = None,
        velocity_margin: float = VELOCITY_MARGIN,
        joint_margin: float = JOINT_MARGIN,
        braking_acceleration: float = BRAKING_ACCELERATION,
    ) -> None:
        super().__init__(
            env,
            duration,
            max_duration,
            max_speed,
            orientation=orientation,
            singularity_floor=singularity_floor,
            approach_speed=approach_speed,
            approach_distance=approach_distance,
            model_xml=model_xml,
            velocity_margin=velocity_margin,
            joint_margin=joint_margin,
            braking_acceleration=braking_acceleration,
        )
        self.stiffness = as_gain(stiffness, 3, "stiffness")
        self.rotational_stiffness = as_gain(rotational_stiffness, 3, "rotational_stiffness")
        rotation_needed = self.task_dims == 6
        if damping is None and rotational_damping is not None:
            raise ValueError(
                "'rotational_damping' needs 'damping' (a fixed damping), or neither (the damping "
                f"from the task-space inertia and 'damping_ratio'); got rotational_damping="
                f"{rotational_damping!r}, damping=None"
            )
        if damping is not None and rotational_damping is None and rotation_needed:
            raise ValueError(
                "'rotational_damping' must be given with 'damping' (a fixed damping), or neither "
                f"(the damping from the task-space inertia and 'damping_ratio'); got damping="
                f"{damping!r}, rotational_damping=None"
            )
        self.damping = None if damping is None else as_gain(damping, 3, "damping")
        self.rotational_damping = (
            None
            if rotational_damping is None
            else as_gain(rotational_damping, 3, "rotational_damping")
        )
        self.damping_ratio = as_positive(damping_ratio, "damping_ratio", maximum=100.0)
        self.nullspace_damping = float(as_gain(nullspace_damping, 1, "nullspace_damping")[0])
        self.nullspace_stiffness = float(as_gain(nullspace_stiffness, 1, "nullspace_stiffness")[0])
        self.posture = None if posture is None else as_posture(posture, self.n)
        self._posture = None if self.posture is None else as_row(self.posture)
        k = self.task_dims
        self._stiffness = self.task_gains(self.stiffness, self.rotational_stiffness)
        root = np.sqrt(self._stiffness[0])
        # D = zeta (Lambda^1/2 K^1/2 + K^1/2 Lambda^1/2) = Lambda^1/2 * this (elementwise)
        self._damping_scale = self.damping_ratio * (root[:, np.newaxis] + root[np.newaxis, :])
        self._fixed_damping = (
            None
            if self.damping is None
            else np.diag(self.task_gains(self.damping, self.rotational_damping)[0])
        )
        self._joint_damping = as_row(self.arm.damping)
        self._arm_rows = ArmRows(
            self.arm, angular=k == 6, jacobian_minv=True, mass=True, gravity=True, bias=True
        )

    @property
    def stiffness_matrix(self) -> np.ndarray:
        """K (task_dims, task_dims): the diagonal task-space stiffness of the control law,
        diag(stiffness (N/m)[, rotational_stiffness (N m/rad)]) (a copy)."""
        return np.diag(self._stiffness[0])

    def damping_matrices(self, arm: ArmRows) -> tuple[np.ndarray, np.ndarray]:
        """(D, Lambda) at `arm`, each (R, k, k)."""
        inertia, root = task_inertia(arm.jacobian, arm.jacobian_minv, self.singularity_floor)
        if self._fixed_damping is not None:
            return np.broadcast_to(self._fixed_damping, inertia.shape), inertia
        return root * self._damping_scale, inertia

    def act(self, plans: CartesianPlans, obs: Batch) -> np.ndarray:
        m = self.measure(obs)
        p0, v0, _ = self.reference(plans, obs, m.ee_pos)
        plans.steps += 1
        plans.reference = {"x": p0, "dx": v0}
        if self.task_dims == 6:
            plans.reference["rotation"] = plans.rotation_target.copy()
        arm = self._arm_rows(m.q, m.dq)
        jac = arm.jacobian
        damping, inertia = self.damping_matrices(arm)
        velocity_error = -matvec(jac, m.dq)
        velocity_error[:, :3] += v0
        force = self._stiffness * self.pose_errors(plans, p0, arm) + matvec(damping, velocity_error)
        if not (self.nullspace_damping or self.nullspace_stiffness):
            tau = matvec_t(jac, force) + arm.gravity
        else:
            tau0 = -self.nullspace_damping * m.dq
            if self.nullspace_stiffness:
                posture = plans.q_start if self._posture is None else self._posture
                tau0 += self.nullspace_stiffness * (posture - m.q)
            # N^T tau0 = tau0 - J^T Lambda (J M^-1 tau0): one J^T product for both terms
            projected = matvec(inertia, matvec(arm.jacobian_minv, tau0))
            tau = matvec_t(jac, force - projected) + arm.gravity + tau0
        passive = arm.bias + self._joint_damping * m.dq
        disturbance = plans.disturbance(m.dq)
        tau, _, expected = self.limits.limit_torques(tau, arm.mass, passive, m.q, m.dq, disturbance)
        plans.disturbance.record(m.dq, expected)
        return self.torque_action(tau)


class OSCController(CartesianController):
    """`osc`: 6-D operational-space control on the task-space inertia
    Lambda = (J M^-1 J^T)^-1 (6 x 6, J the site's [linear; angular] Jacobian):

        ddx_cmd = [a_ref + Kp (x_ref - p) + Kd (v_ref - v);  Kp_rot e_R - Kd_rot w],
        F = Lambda (ddx_cmd - Jdot dq),
        tau = J^T F + c(q, dq) + g(q) + D_joint dq + N^T tau0,

    with [v; w] = J dq, the nominal joint damping D_joint (the model's dof_damping) compensated,
    the dynamically consistent nullspace projector N^T = I - J^T Lambda J M^-1, and
    tau0 = M (k_null (posture - q) - d_null dq) pulling towards a posture (the start
    configuration unless given). Kp, Kp_rot in 1/s^2, Kd, Kd_rot in 1/s: on the nominal model the
    end effector then accelerates exactly as commanded, J ddq + Jdot dq = ddx_cmd, like a unit
    mass (and unit inertia) under these PD gains, wherever the eigenvalues of J M^-1 J^T are
    above `singularity_floor` (tests/test_osc_fidelity.py: to 1e-5 relative, at the instant the
    torque is computed for; the simulator's implicit integration of the joint damping and the
    torques held over the control period make the integrated motion differ). The command of the
    last step is `plans.reference["ddx_cmd"]` (`last_reference(row)["ddx_cmd"]`).
    `jacobian_dot=False` leaves out the Jdot dq term (the common approximation, for comparison).
    `orientation` (see `CartesianController`): with "free" the law runs on the 3 linear rows
    (Lambda 3 x 3, a 4-D nullspace) and kp_rot, kd_rot are unused.

    Computed as tau = J^T Lambda (ddx_cmd - Jdot dq - J a0) + c + g + D dq + M a0 with
    a0 = M^-1 tau0 (the same law: N^T tau0 = tau0 - J^T Lambda J M^-1 tau0), so one solve with
    J M^-1 J^T serves both terms (Cholesky, its pivots raised to at least `singularity_floor`:
    exact wherever the eigenvalues are above it, bounded near a singularity).
    """

    def __init__(
        self,
        env: gym.Env,
        kp: float | ArrayLike = 100.0,
        kd: float | ArrayLike = 20.0,
        kp_rot: float | ArrayLike = 100.0,
        kd_rot: float | ArrayLike = 20.0,
        nullspace_kp: float = 10.0,
        nullspace_kd: float = 5.0,
        duration: float = 1.0,
        max_duration: float = 2.2,
        max_speed: float = 1.0,
        posture: str | ArrayLike | None = None,
        jacobian_dot: bool = True,
        orientation: str = "auto",
        singularity_floor: float = SINGULARITY_FLOOR,
        approach_speed: float | None = None,
        approach_distance: float = 0.02,
        model_xml: str | Path | None = None,
        velocity_margin: float = VELOCITY_MARGIN,
        joint_margin: float = JOINT_MARGIN,
        braking_acceleration: float = BRAKING_ACCELERATION,
    ) -> None:
        super().__init__(
            env,
            duration,
            max_duration,
            max_speed,
            orientation=orientation,
            singularity_floor=singularity_floor,
            approach_speed=approach_speed,
            approach_distance=approach_distance,
            model_xml=model_xml,
            velocity_margin=velocity_margin,
            joint_margin=joint_margin,
            braking_acceleration=braking_acceleration,
        )
        self.kp = as_gain(kp, 3, "kp")
        self.kd = as_gain(kd, 3, "kd")
        self.kp_rot = as_gain(kp_rot, 3, "kp_rot")
        self.kd_rot = as_gain(kd_rot, 3, "kd_rot")
        self.nullspace_kp = float(as_gain(nullspace_kp, 1, "nullspace_kp")[0])
        self.nullspace_kd = float(as_gain(nullspace_kd, 1, "nullspace_kd")[0])
        self.posture = None if posture is None else as_posture(posture, self.n)
        self.jacobian_dot = boolean("'jacobian_dot'", jacobian_dot)
        self._kp = self.task_gains(self.kp, self.kp_rot)
        self._kd = self.task_gains(self.kd, self.kd_rot)
        self._posture = None if self.posture is None else as_row(self.posture)
        self._joint_damping = as_row(self.arm.damping)
        self._arm_rows = ArmRows(
            self.arm,
            angular=self.task_dims == 6,
            jacobian_minv=True,
            mass=True,
            bias=True,
            jacobian_dot=jacobian_dot,
        )

    def act(self, plans: CartesianPlans, obs: Batch) -> np.ndarray:
        m = self.measure(obs)
        x_ref, v_ref, a_ref = self.reference(plans, obs, m.ee_pos)
        plans.steps += 1
        arm = self._arm_rows(m.q, m.dq)
        jac = arm.jacobian
        velocity_error = -matvec(jac, m.dq)
        velocity_error[:, :3] += v_ref
        accel = self._kp * self.pose_errors(plans, x_ref, arm) + self._kd * velocity_error
        accel[:, :3] += a_ref
        plans.reference = {"x": x_ref, "dx": v_ref, "ddx_cmd": accel.copy()}
        if self.task_dims == 6:
            plans.reference["rotation"] = plans.rotation_target.copy()
        if self.jacobian_dot:
            accel -= arm.jacobian_dot_dq
        posture = plans.q_start if self._posture is None else self._posture
        a0 = self.nullspace_kp * (posture - m.q) - self.nullspace_kd * m.dq  # M^-1 tau0
        # F = Lambda (...) by a Cholesky solve of J M^-1 J^T, its pivots floored at
        # singularity_floor (exact where task_inertia's eigenvalue floor is inactive)
        inverse_inertia = np.matmul(arm.jacobian_minv, jac.transpose(0, 2, 1))
        force = solve_spd(inverse_inertia, accel - matvec(jac, a0), self.singularity_floor)
        passive = arm.bias + self._joint_damping * m.dq
        tau = matvec_t(jac, force) + passive + matvec(arm.mass, a0)
        disturbance = plans.disturbance(m.dq)
        # Within the drives' limits (JointLimits.limit_torques, with what the model misses)
        tau, change, expected = self.limits.limit_torques(
            tau, arm.mass, passive, m.q, m.dq, disturbance
        )
        plans.disturbance.record(m.dq, expected)
        if np.count_nonzero(change):  # the command as limited: J M^-1 lambda more
            plans.reference["ddx_cmd"] += matvec(arm.jacobian_minv, change)
        plans.reference["limited"] = np.count_nonzero(change, axis=1) > 0
        return self.torque_action(tau)
