"""The arm as a kinematic and dynamic model: the one module that calls MuJoCo's kinematics/dynamics.

`Arm` wraps an `mujoco.MjModel` with an `MjData` of its own, so that a controller can evaluate
forward kinematics, Jacobians, the mass matrix or inverse dynamics at any configuration without
touching the simulation it is controlling (the env's MjData).

Conventions: joint vectors have one entry per degree of freedom (the model must have only hinge or
slide joints, nq == nv); positions are in metres, angles in radians, torques in N m; the Jacobian
is world-aligned at the end-effector site with rows [linear; angular] (MuJoCo's `mj_jacSite`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import cast

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from arm_envs.checks import instance, real_array

ASSETS = Path(__file__).resolve().parent / "assets"
IIWA14_XML = ASSETS / "iiwa14.xml"
SCENE_XML = ASSETS / "scene.xml"

#: The course's nullspace posture for the iiwa 14 (rad).
COURSE_POSTURE = np.array([1.0, 1.0, -1.0, -1.0, 1.0, 1.0, 1.0])
#: A ready posture: elbow and wrist bent, the flange 0.58 m in front of the base, 0.25 m up,
#: pointing straight down.
HOME_QPOS = np.array([0.0, np.pi / 4, 0.0, -np.pi / 2, 0.0, np.pi / 4, 0.0])


def _site_names(model: mujoco.MjModel) -> list[str]:
    return [model.site(i).name for i in range(model.nsite)]


def as_joint_vector(value: ArrayLike, n: int, name: str) -> np.ndarray:
    """`value` as a finite float64 vector of length n (a fresh copy).

    Raises TypeError for input that is not real numbers (strings, bools, complex numbers, ...;
    see `arm_envs.checks.real_array`) and ValueError for a wrong shape or non-finite (or
    float64-overflowing) values, naming `name`.
    """
    return real_array(name, value, (n,), copy=True, expected=f"a sequence of {n} numbers")


@dataclass
class ArmQuantities:
    """What `Arm.evaluate` computed at one configuration (None where not requested)."""

    position: np.ndarray
    rotation: np.ndarray
    jacobian: np.ndarray
    mass: np.ndarray | None = None
    gravity: np.ndarray | None = None
    bias: np.ndarray | None = None


class Arm:
    """Kinematics and dynamics of a fixed-base arm, on its own `MjData`.

    Args:
        model: the MuJoCo model (only hinge/slide joints; every degree of freedom is an arm joint).
        ee_site: the name of the end-effector site.
    """

    def __init__(self, model: mujoco.MjModel, ee_site: str = "ee") -> None:
        instance("model", model, mujoco.MjModel, "a mujoco.MjModel")
        if model.nq != model.nv:
            raise ValueError(
                "Arm supports hinge and slide joints only (nq == nv); "
                f"this model has nq={model.nq}, nv={model.nv}"
            )
        if model.nv == 0:
            raise ValueError("model has no joints")
        instance("ee_site", ee_site, str, "a site name (str)")
        site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, ee_site)
        if site_id < 0:
            raise ValueError(f"site {ee_site!r} not found; available: {_site_names(model)}")
        self.model = model
        self.data = mujoco.MjData(model)
        self.ee_site = ee_site
        self.site_id = int(site_id)
        self.n = int(model.nv)
        self.joint_names = [model.joint(i).name for i in range(model.njnt)]
        self.joint_limits = np.array(model.jnt_range[:, :2], dtype=np.float64)
        unlimited = ~model.jnt_limited.astype(bool)
        self.joint_limits[unlimited] = (-np.inf, np.inf)
        self.torque_limits = self._torque_limits(model)
        self.velocity_limits = self._velocity_limits(model)
        self.damping = np.array(model.dof_damping, dtype=np.float64)
        self._jacp = np.zeros((3, self.n))
        self._jacr = np.zeros((3, self.n))
        self._mass = np.zeros((self.n, self.n))

    @classmethod
    def from_xml(cls, path: str | Path | None = None, ee_site: str = "ee") -> Arm:
        """An Arm from an MJCF file; None loads the bundled KUKA LBR iiwa 14 R820."""
        xml = IIWA14_XML if path is None else Path(path)
        if not xml.is_file():
            raise FileNotFoundError(f"MJCF file not found: {xml}")
        try:
            model = mujoco.MjModel.from_xml_path(str(xml))
        except ValueError as error:
            raise ValueError(f"could not load MJCF {xml}: {error}") from error
        return cls(model, ee_site=ee_site)

    @staticmethod
    def _torque_limits(model: mujoco.MjModel) -> np.ndarray:
        """Per-dof torque limits: the joint's actuator force range, else its motor's ctrlrange."""
        limits = np.full(model.nv, np.inf)
        for j in range(model.njnt):
            if model.jnt_actfrclimited[j]:
                limits[model.jnt_dofadr[j]] = np.max(np.abs(model.jnt_actfrcrange[j]))
        for a in range(model.nu):
            if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
                continue  # tendon/site actuators do not map onto one joint
            dof = model.jnt_dofadr[model.actuator_trnid[a, 0]]
            if not np.isfinite(limits[dof]) and model.actuator_ctrllimited[a]:
                gear = abs(model.actuator_gear[a, 0])
                limits[dof] = np.max(np.abs(model.actuator_ctrlrange[a])) * gear
        return limits

    @staticmethod
    def _velocity_limits(model: mujoco.MjModel) -> np.ndarray:
        numeric_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, "joint_velocity_limits")
        if numeric_id < 0:
            return np.full(model.nv, np.inf)
        start = model.numeric_adr[numeric_id]
        values = np.array(model.numeric_data[start : start + model.numeric_size[numeric_id]])
        if values.shape != (model.nv,):
            raise ValueError(
                f"custom numeric 'joint_velocity_limits' must have {model.nv} values, "
                f"got {values.size}"
            )
        return values

    # ------------------------------------------------------------------ state
    def _set_q(self, q: ArrayLike, name: str = "q") -> None:
        self.data.qpos[:] = as_joint_vector(q, self.n, name)

    def _set_dq(self, dq: ArrayLike, name: str = "dq") -> None:
        self.data.qvel[:] = as_joint_vector(dq, self.n, name)

    # ------------------------------------------------------------ kinematics
    def fk(self, q: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """End-effector site position (3,) and rotation matrix (3, 3) in the world frame."""
        self._set_q(q)
        mujoco.mj_kinematics(self.model, self.data)
        return (
            self.data.site_xpos[self.site_id].copy(),
            self.data.site_xmat[self.site_id].reshape(3, 3).copy(),
        )

    def site_positions(self, q: ArrayLike) -> np.ndarray:
        """End-effector positions (k, 3) of the configurations q (k, n): `fk`'s positions row by
        row (the same MuJoCo call), for a whole trajectory at once."""
        rows = real_array(
            "q", q, (-1, self.n), copy=True, expected=f"a (k, {self.n}) array of joint angles"
        )
        positions = np.empty((len(rows), 3))
        qpos, site = self.data.qpos, self.data.site_xpos[self.site_id]
        for i, row in enumerate(rows):
            qpos[:] = row
            mujoco.mj_kinematics(self.model, self.data)
            positions[i] = site
        return positions

    def jacobian(self, q: ArrayLike) -> np.ndarray:
        """The 6 x n site Jacobian, world-aligned, rows [linear; angular]."""
        self._set_q(q)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.site_id)
        return np.vstack((self._jacp, self._jacr))

    def fk_jacobian(self, q: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, rotation and Jacobian from one kinematics pass (see also `evaluate`)."""
        self._set_q(q)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.site_id)
        return (
            self.data.site_xpos[self.site_id].copy(),
            self.data.site_xmat[self.site_id].reshape(3, 3).copy(),
            np.vstack((self._jacp, self._jacr)),
        )

    def evaluate(
        self,
        q: ArrayLike,
        dq: ArrayLike | None = None,
        *,
        mass: bool = False,
        gravity: bool = False,
        bias: bool = False,
    ) -> ArmQuantities:
        """Everything a controller needs at (q, dq) from one pass of MuJoCo's pipeline stages.

        Always: the site position, rotation and Jacobian. On request: the mass matrix, gravity
        g(q) and the bias c(q, dq) + g(q) (which needs dq). Equivalent to calling `fk`,
        `jacobian`, `mass_matrix`, `gravity` and `bias` separately, at a fraction of the cost.
        """
        model, data = self.model, self.data
        data.qpos[:] = as_joint_vector(q, self.n, "q")
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_jacSite(model, data, self._jacp, self._jacr, self.site_id)
        result = ArmQuantities(
            position=data.site_xpos[self.site_id].copy(),
            rotation=data.site_xmat[self.site_id].reshape(3, 3).copy(),
            jacobian=np.vstack((self._jacp, self._jacr)),
        )
        if mass:
            mujoco.mj_crb(model, data)
            mujoco.mj_fullM(model, data, self._mass)
            result.mass = self._mass.copy()
        if gravity:
            data.qvel[:] = 0.0
            mujoco.mj_comVel(model, data)
            result.gravity = np.zeros(self.n)
            mujoco.mj_rne(model, data, 0, result.gravity)
        if bias:
            if dq is None:
                raise ValueError("bias=True needs dq")
            data.qvel[:] = as_joint_vector(dq, self.n, "dq")
            mujoco.mj_comVel(model, data)
            result.bias = np.zeros(self.n)
            mujoco.mj_rne(model, data, 0, result.bias)
        return result

    def jacobian_dot(self, q: ArrayLike, dq: ArrayLike) -> np.ndarray:
        """The time derivative of the site Jacobian along the motion dq (6 x n, rows [linear;
        angular], world-aligned, MuJoCo's `mj_jacDot`).

        With the site velocity [v; w] = J(q) dq, the site acceleration is
        [a; dw] = J(q) ddq + Jdot(q, dq) dq (a: the classical acceleration of the site's point).
        """
        self._set_q(q)
        self._set_dq(dq)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_comVel(self.model, self.data)
        jacp, jacr = np.zeros((3, self.n)), np.zeros((3, self.n))
        mujoco.mj_jacDot(
            self.model,
            self.data,
            jacp,
            jacr,
            self.data.site_xpos[self.site_id],
            int(self.model.site_bodyid[self.site_id]),
        )
        return np.vstack((jacp, jacr))

    # -------------------------------------------------------------- dynamics
    def mass_matrix(self, q: ArrayLike) -> np.ndarray:
        """The joint-space inertia matrix M(q) (n x n, armature included)."""
        self._set_q(q)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_crb(self.model, self.data)
        mujoco.mj_fullM(self.model, self.data, self._mass)
        return self._mass.copy()

    def bias(self, q: ArrayLike, dq: ArrayLike) -> np.ndarray:
        """Coriolis, centrifugal and gravity torques c(q, dq) + g(q): RNEA at zero acceleration."""
        self._set_q(q)
        self._set_dq(dq)
        return self._rne()

    def gravity(self, q: ArrayLike) -> np.ndarray:
        """Gravity torques g(q) = RNEA(q, 0, 0): the torque that holds the arm still at q."""
        self._set_q(q)
        self.data.qvel[:] = 0.0
        return self._rne()

    def _rne(self) -> np.ndarray:
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_comVel(self.model, self.data)
        out = np.zeros(self.n)
        mujoco.mj_rne(self.model, self.data, 0, out)
        return out

    def inverse_dynamics(self, q: ArrayLike, dq: ArrayLike, ddq: ArrayLike) -> np.ndarray:
        """Joint torques that give acceleration ddq in free space.

        tau = M(q) ddq + c(q, dq) + g(q) + D dq, where D is the model's joint damping (the drive
        must overcome it) and M includes the armature. Contacts are not part of it.
        """
        ddq_vec = as_joint_vector(ddq, self.n, "ddq")
        dq_vec = as_joint_vector(dq, self.n, "dq")
        mass = self.mass_matrix(q)  # sets q and runs the position stages
        self.data.qvel[:] = dq_vec
        mujoco.mj_comVel(self.model, self.data)
        bias = np.zeros(self.n)
        mujoco.mj_rne(self.model, self.data, 0, bias)
        return mass @ ddq_vec + bias + self.damping * dq_vec

    # ------------------------------------------------------------- utilities
    def clip_to_limits(self, q: np.ndarray) -> np.ndarray:
        """q clipped into the joint limits (no validation: callers pass finite (n,) arrays)."""
        return np.minimum(np.maximum(q, self.joint_limits[:, 0]), self.joint_limits[:, 1])

    def within_limits(self, q: ArrayLike, tol: float = 1e-9) -> bool:
        q = np.asarray(q)
        return bool(
            np.all(q >= self.joint_limits[:, 0] - tol)
            and np.all(q <= self.joint_limits[:, 1] + tol)
        )

    def __repr__(self) -> str:
        return f"Arm(n={self.n}, ee_site={self.ee_site!r})"


class ArmRows:
    """`Arm.evaluate` for a batch of configurations, into arrays with a leading row axis.

    Row i of `position`, `jacobian`, `mass`, `gravity` and `bias` is what
    `arm.evaluate(q[i], dq[i], mass=..., gravity=..., bias=...)` gives (its position, the linear
    rows of its Jacobian, ...): the same MuJoCo calls in the same order, on the arm's own MjData.
    `jacobian_minv` is J M^-1 (k x n), from MuJoCo's sparse factorisation of M (mj_factorM,
    mj_solveM). Where Arm.evaluate validates its input and returns fresh arrays, this trusts its
    caller (finite float64 rows, as a policy's validated observation gives) and fills
    preallocated arrays, which the next call overwrites: copy what must outlive it. The
    classical controllers use it for a batch of env rows.

    Options:
        angular: the Jacobians hold all six rows [linear; angular] (k = 6; else the three
            linear rows, k = 3), and `rotation` (R, 3, 3) holds the site's rotation matrix.
        jacobian_dot: `jacobian_dot_dq` (R, k) holds Jdot(q, dq) dq, the site acceleration at
            zero joint acceleration (the rows of `Arm.jacobian_dot(q, dq) @ dq`, from
            `mj_jacDot` after `mj_comVel` at dq), so that the site acceleration is
            J ddq + Jdot dq. Needs dq.
    """

    def __init__(
        self,
        arm: Arm,
        *,
        jacobian: bool = False,
        jacobian_minv: bool = False,
        mass: bool = False,
        gravity: bool = False,
        bias: bool = False,
        angular: bool = False,
        jacobian_dot: bool = False,
    ) -> None:
        self.arm = arm
        self.flags = (
            jacobian or jacobian_minv or jacobian_dot,
            jacobian_minv,
            mass,
            gravity,
            bias,
            jacobian_dot,
        )
        self.angular = bool(angular)
        self.task_dims = 6 if self.angular else 3
        self._site_body = int(arm.model.site_bodyid[arm.site_id])
        self._allocate(0)

    def _allocate(self, rows: int) -> None:
        n, k = self.arm.n, self.task_dims
        self.rows = rows
        self.position = np.zeros((rows, 3))
        self.rotation = np.zeros((rows, 3, 3))
        self.jacobian = np.zeros((rows, k, n))
        self.jacobian_minv = np.zeros((rows, k, n))
        self.jacobian_dot_dq = np.zeros((rows, k))
        self.mass = np.zeros((rows, n, n))
        self.gravity = np.zeros((rows, n))
        self.bias = np.zeros((rows, n))
        self._jacobian_dot = np.zeros((6, n))

    def __call__(self, q: np.ndarray, dq: np.ndarray | None = None) -> ArmRows:
        """Evaluate at the rows of q (R, n) (and dq, for the bias and Jdot dq); returns self."""
        rows = len(q)
        if rows != self.rows:
            self._allocate(rows)
        model, data, site = self.arm.model, self.arm.data, self.arm.site_id
        jacobian, jacobian_minv, mass, gravity, bias, jacobian_dot = self.flags
        if (bias or jacobian_dot) and dq is None:
            raise ValueError("ArmRows with bias or jacobian_dot needs dq")
        dq = cast(np.ndarray, dq)  # read only where bias or jacobian_dot: not None (just above)
        angular, body = self.angular, self._site_body
        jdot = self._jacobian_dot
        jdot_p, jdot_r = jdot[:3], jdot[3:]
        qpos, qvel = data.qpos, data.qvel
        site_xpos, site_xmat = data.site_xpos[site], data.site_xmat[site]
        for i in range(rows):
            qpos[:] = q[i]
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            self.position[i] = site_xpos
            if angular:
                self.rotation[i].flat = site_xmat
            if jacobian:
                if angular:
                    mujoco.mj_jacSite(model, data, self.jacobian[i, :3], self.jacobian[i, 3:], site)
                else:
                    mujoco.mj_jacSite(model, data, self.jacobian[i], None, site)
            if mass or jacobian_minv:
                mujoco.mj_crb(model, data)
            if mass:
                mujoco.mj_fullM(model, data, self.mass[i])
            if jacobian_minv:
                mujoco.mj_factorM(model, data)
                mujoco.mj_solveM(model, data, self.jacobian_minv[i], self.jacobian[i])
            if gravity:
                qvel[:] = 0.0
                mujoco.mj_comVel(model, data)
                mujoco.mj_rne(model, data, 0, self.gravity[i])
            if bias or jacobian_dot:
                qvel[:] = dq[i]
                mujoco.mj_comVel(model, data)
            if bias:
                mujoco.mj_rne(model, data, 0, self.bias[i])
            if jacobian_dot:
                mujoco.mj_jacDot(model, data, jdot_p, jdot_r if angular else None, site_xpos, body)
                np.matmul(jdot if angular else jdot_p, dq[i], out=self.jacobian_dot_dq[i])
        return self
