"""The arm's reachable workspace: which end-effector positions a target may take.

For an arm with a spherical shoulder (joints 1-3 meet at one point), an elbow (joint 4) and a
spherical wrist (joints 5-7 meet at one point), as the iiwa has, the distance from the shoulder
to the end-effector site depends on the elbow and wrist bends only:

    shoulder -> wrist:  |w| = sqrt(a^2 + b^2 + 2 a b cos q4)      (a: upper arm, b: forearm)
    shoulder -> site:   |w + L d|                                  (L: wrist -> site)

where d, the tool direction, may point anywhere within the wrist bend |q6| <= q6_max of the
forearm (joint 5 turns the bend plane about the forearm). So the site reaches from an inner
radius (elbow fully bent, tool folded back towards the shoulder as far as joint 6 allows) to the
outer radius a + b + L (arm straight). Inside the inner radius lies the workspace's hollow; the
base and the floor take away the rest. `Workspace.unreachable` names which of these rules out a
point; the reach, track and impedance tasks and `baselines.reach_analysis` all ask it.

The lengths come from the arm's own model (its joint anchors at q = 0), so a longer tool or
another arm of this shape gets its own workspace.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from arm_envs.robot import Arm

#: Joint indices (0-based) of the shoulder's pitch, the elbow and the wrist's pitch on a 7-DOF
#: arm of the iiwa's shape.
_SHOULDER, _ELBOW, _WRIST = 1, 3, 5


@dataclass(frozen=True)
class Workspace:
    """The reachable region of the end-effector site (all lengths in m, world frame).

    Attributes:
        shoulder: the shoulder point (joints 1-3 meet there).
        outer_radius: the farthest the site gets from the shoulder (the arm straight).
        inner_radius: the nearest it gets (elbow and wrist bent fully towards the shoulder).
        base_radius, base_height: the base's cylinder on the floor (z from 0 to base_height).
    """

    shoulder: np.ndarray
    outer_radius: float
    inner_radius: float
    base_radius: float
    base_height: float

    @classmethod
    def of(cls, arm: Arm) -> Workspace:
        """The workspace of `arm` (a 7-joint arm of the iiwa's shape), from its model."""
        if arm.n != 7:
            raise ValueError(f"Workspace needs a 7-joint arm of the iiwa's shape, got {arm.n}")
        model = arm.model
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)  # q = 0: the arm straight up
        joints = [int(model.dof_jntid[i]) for i in range(arm.n)]
        shoulder, elbow, wrist = (
            data.xanchor[joints[i]].copy() for i in (_SHOULDER, _ELBOW, _WRIST)
        )
        site = data.site_xpos[arm.site_id]
        upper, fore = float(np.linalg.norm(elbow - shoulder)), float(np.linalg.norm(wrist - elbow))
        tool = float(np.linalg.norm(site - wrist))
        elbow_max = float(np.max(np.abs(arm.joint_limits[_ELBOW])))
        wrist_max = float(np.max(np.abs(arm.joint_limits[_WRIST])))
        return cls(
            shoulder=shoulder,
            outer_radius=upper + fore + tool,
            inner_radius=_inner_radius(upper, fore, tool, elbow_max, wrist_max),
            **_base_cylinder(model),
        )

    def unreachable(self, point: np.ndarray) -> str | None:
        """Why the site cannot be at `point` (a finite 3-vector), or None if it can."""
        # math.hypot scales its arguments: finite for any finite point (np.linalg.norm squares
        # first, so a coordinate beyond ~1e154 m gave an overflow warning and "inf m").
        distance = math.hypot(*(float(value) for value in np.subtract(point, self.shoulder)))
        if point[2] < 0.0:
            return f"below the floor (z = {_metres(point[2])} m < 0)"
        if math.hypot(point[0], point[1]) < self.base_radius and point[2] < self.base_height:
            return (
                f"inside the base (within {self.base_radius:.3f} m of its axis and below "
                f"{self.base_height:.4f} m)"
            )
        if distance > self.outer_radius:
            return (
                f"beyond the arm's reach: {_metres(distance)} m from the shoulder at "
                f"{self.shoulder.round(4).tolist()}, reach {self.outer_radius:.3f} m"
            )
        if distance < self.inner_radius:
            return (
                f"inside the workspace's inner hollow: {distance:.3f} m from the shoulder "
                f"at {self.shoulder.round(4).tolist()}, nearer than the {self.inner_radius:.3f} m "
                "the site gets with the elbow and wrist fully bent"
            )
        return None

    def check(self, value: np.ndarray, name: str) -> np.ndarray:
        """`value` if the site can reach it, else a ValueError naming `name` and the reason."""
        reason = self.unreachable(value)
        if reason is not None:
            raise ValueError(f"{name} {np.asarray(value).tolist()} is out of reach: {reason}")
        return value


def _metres(value: float) -> str:
    """A length for a message: millimetres as "0.956"; an absurd one as "1.73e+300", not as
    its three hundred digits."""
    return f"{value:.3f}" if abs(value) < 1e6 else f"{value:.3g}"


def _inner_radius(
    upper: float, fore: float, tool: float, elbow_max: float, wrist_max: float
) -> float:
    """min |w + L d| over the elbow bend q4 <= elbow_max and tool directions d within
    wrist_max of the forearm (see the module docstring), on a fine grid of q4."""
    best = math.inf
    for q4 in np.linspace(0.0, elbow_max, 2001):
        wrist = math.sqrt(upper**2 + fore**2 + 2.0 * upper * fore * math.cos(q4))
        # The angle between the forearm and the direction back to the shoulder (at the wrist's
        # corner of the shoulder-elbow-wrist triangle, by the law of cosines).
        cos_corner = (fore**2 + wrist**2 - upper**2) / (2.0 * fore * wrist)
        back = math.pi - math.acos(min(1.0, max(-1.0, cos_corner)))
        # The tool gets within `miss` of pointing straight back at the shoulder.
        miss = max(0.0, back - wrist_max)
        distance = math.sqrt(wrist**2 + tool**2 - 2.0 * wrist * tool * math.cos(miss))
        best = min(best, distance)
    return best


def _base_cylinder(model: mujoco.MjModel) -> dict[str, float]:
    """The radius and top of the cylinders of the base (bodies fixed to the world), or zeros."""
    radius = height = 0.0
    for geom in range(model.ngeom):
        body = int(model.geom_bodyid[geom])
        fixed = body != 0 and model.body_weldid[body] == 0
        if fixed and model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_CYLINDER:
            radius = max(radius, float(model.geom_size[geom, 0]))
            centre = model.geom_pos[geom, 2] + model.body_pos[body, 2]
            height = max(height, float(centre + model.geom_size[geom, 1]))
    return {"base_radius": radius, "base_height": height}
