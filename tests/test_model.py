"""The MJCF against KUKA's published LBR iiwa 14 R820 parameters, and the wrist's geometry.

The reference values below are typed from shared/DESIGN.md, not read from the MJCF, and the
frames are rebuilt from roll-pitch-yaw with this file's own rotation code. Each check is a
function of a compiled model, so `test_checks_reject_wrong_models` can show that every one of
them fails on a model that is wrong in the way it guards against (the pre-2023 inertias among
them).

Geometry: the plane through the end-effector site `ee`, normal to the tool axis (the site's z),
is the tool plate's outer face. Links 6 and 7 and the plate move rigidly with that plane up to
rotations about its normal, so how far each of their geoms reaches along the tool axis is a
constant of the model: the bound is exact, and the tests show it over random configurations
with an independent computation of each geom's furthest point (capsule endpoints + radius,
cylinder rim, box corners, sphere) from MuJoCo's geom_xpos/geom_xmat/geom_size. Links 1-5 and
the base can come in front of the plane when the arm folds back on itself; each link does so
only beyond a wrist bend |q6| found by maximising over the other joints (the base even at
q6 = 0), and the tests pin that ladder from both sides.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np
import pytest

from arm_envs.robot import IIWA14_XML

# ----------------------------------------------------------------------------- reference values
# KUKA LBR iiwa 14 R820 as tabulated in shared/DESIGN.md (inertias as corrected in 2023).
PI = np.pi
#: (xyz in the parent's frame (m), rpy (rad)) of joints 1-7, URDF convention Rz(y) Ry(p) Rx(r).
JOINT_ORIGINS = [
    ((0.0, 0.0, 0.1575), (0.0, 0.0, 0.0)),
    ((0.0, 0.0, 0.2025), (PI / 2, 0.0, PI)),
    ((0.0, 0.2045, 0.0), (PI / 2, 0.0, PI)),
    ((0.0, 0.0, 0.2155), (PI / 2, 0.0, 0.0)),
    ((0.0, 0.1845, 0.0), (-PI / 2, PI, 0.0)),
    ((0.0, 0.0, 0.2155), (PI / 2, 0.0, 0.0)),
    ((0.0, 0.081, 0.0), (-PI / 2, PI, 0.0)),
]
FLANGE_IN_LINK7 = (0.0, 0.0, 0.045)
FLANGE_HEIGHT = 1.306  # above the base at q = 0
LIMITS_DEG = [170, 120, 170, 120, 170, 120, 175]
VELOCITY_LIMITS = [1.4835, 1.4835, 1.7453, 1.3090, 2.2689, 2.3562, 2.3562]  # rad/s
TORQUE_LIMITS = [320, 320, 176, 176, 110, 40, 40]  # N m
LINK_MASSES = [5.76, 6.35, 3.5, 3.5, 3.5, 1.8, 1.2]  # kg
LINK_COMS = [
    (0.0, -0.03, 0.12),
    (0.0003, 0.059, 0.042),
    (0.0, 0.03, 0.13),
    (0.0, 0.067, 0.034),
    (0.0001, 0.021, 0.076),
    (0.0, 0.0006, 0.0004),
    (0.0, 0.0, 0.02),
]
LINK_INERTIAS = [  # Ixx Iyy Izz in each link's own frame (kg m^2)
    (0.0333, 0.033, 0.0123),
    (0.0305, 0.011, 0.0304),
    (0.025, 0.0238, 0.0076),
    (0.017, 0.006, 0.0164),
    (0.01, 0.0087, 0.00449),
    (0.0049, 0.0036, 0.0047),
    (0.001, 0.001, 0.001),
]
BASE_MASS = 5.0
BASE_COM = (-0.1, 0.0, 0.07)
#: The widely copied pre-2023 inertias (axes swapped on links 1, 2, 4 and 6): must be rejected.
OLD_INERTIAS = {
    1: (0.033, 0.0333, 0.0123),
    2: (0.0305, 0.0304, 0.011),
    4: (0.017, 0.0164, 0.006),
    6: (0.0049, 0.0047, 0.0036),
}
# Modelling choices (not published), documented in the MJCF.
DAMPING = 0.5
ARMATURE = 0.1
PLATE_RADIUS = 0.055
PLATE_THICKNESS = 0.01
PLATE_DENSITY = 2700.0  # aluminium

LINK_GEOMS = {
    "base": ("base_geom",),
    "link1": ("link1_geom",),
    "link2": ("link2_drive", "link2_geom"),
    "link3": ("link3_geom",),
    "link4": ("link4_drive", "link4_geom"),
    "link5": ("link5_geom",),
    "link6": ("link6_drive", "link6_geom"),
    "link7": ("link7_geom",),
    "tool_plate": ("tool_plate_geom",),
}
WRIST_GEOMS = ("link6_drive", "link6_geom", "link7_geom", "tool_plate_geom")
#: How far each wrist geom reaches along the tool axis, relative to the ee plane (m), at every
#: configuration: the plate's face is the plane; link7's drive ends at the flange, one plate
#: thickness behind; link6's housing ends at link7's origin, 0.045 + 0.01 behind; link6's
#: drive (radius 0.06 about joint 6's axis) 0.081 + 0.045 + 0.01 - 0.06 behind.
WRIST_REACH = {
    "tool_plate_geom": 0.0,
    "link7_geom": -0.01,
    "link6_geom": -0.055,
    "link6_drive": -0.076,
}
#: |q6| (deg) up to which no geom of the link reaches beyond the ee plane, whatever the other
#: joints (within their limits) do. Links 5 and 4 lie on the forearm's axis, so theirs follow
#: from the dimensions alone: link5's capsule (radius 0.06, 0.2155 long) passes the plane when
#: -0.2155 cos q6 > 0.136 - 0.06, i.e. |q6| > 110.65 deg; link4's drive (a cylinder of radius
#: and half-length 0.065 at the elbow, 0.4 m down the forearm, turned by q5) reaches
#: 0.065 sqrt(2) beyond its centre, so passes when -0.4 cos q6 > 0.136 - 0.0919, |q6| > 96.32.
#: Links 1-3 need the elbow and shoulder folded too; theirs come from maximising the reach over
#: joints 1-5 and 7 at fixed q6 (multi-start coordinate ascent). Rounded down to 0.1 deg.
WRIST_BEND_BOUNDS = {
    "link5": 110.6,
    "link4": 96.3,
    "link3": 68.8,
    "link2": 32.7,
    "link1": 10.3,
}
#: Configurations found by that maximisation 2 deg beyond each bound (and q6 = 0 for the
#: base), each with one of the link's geoms beyond the ee plane by more than 5 mm: the bounds
#: cannot be raised by 2 deg, and the base has none.
WITNESSES = {
    "link5": (-2.425, 0.102, 1.621, 0.694, 2.798, 1.965, -0.149),
    "link4": (-0.923, -0.089, 2.706, 1.085, 0.796, 1.716, 0.821),
    "link3": (-1.472, 1.616, 1.487, -1.906, 0.0, 1.236, -0.889),
    "link2": (1.494, -1.512, 1.571, -2.094, 0.0, 0.606, -1.745),
    "link1": (1.907, 0.833, 0.0, -2.094, 0.0, 0.215, 1.962),
    "base": (-0.114, 0.751, 0.026, -2.094, 0.967, 0.0, -1.162),
}
#: The plate is the first thing of the wrist to touch a flat surface approached with the tool
#: axis up to this angle (deg) from the surface's inward normal; from 76.7 deg on, the rim of
#: joint 6's drive comes first.
PLATE_FIRST_TILT_DEG = 75.0


# ----------------------------------------------------------------------------- helpers
def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def matrix_quaternion(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method), w >= 0."""
    trace = np.trace(r)
    candidates = [trace, r[0, 0], r[1, 1], r[2, 2]]
    k = int(np.argmax(candidates))
    if k == 0:
        w = 0.5 * np.sqrt(1 + trace)
        q = [w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w)]
        q.append((r[1, 0] - r[0, 1]) / (4 * w))
    else:
        i = k - 1
        j, m = (i + 1) % 3, (i + 2) % 3
        s = 0.5 * np.sqrt(1 + r[i, i] - r[j, j] - r[m, m])
        vec = np.zeros(3)
        vec[i] = s
        vec[j] = (r[j, i] + r[i, j]) / (4 * s)
        vec[m] = (r[m, i] + r[i, m]) / (4 * s)
        q = [(r[m, j] - r[j, m]) / (4 * s), *vec]
    quat = np.array(q)
    return quat if quat[0] >= 0 else -quat


def same_rotation(q1: np.ndarray, q2: np.ndarray, atol: float = 1e-8) -> bool:
    return min(np.abs(q1 - q2).max(), np.abs(q1 + q2).max()) < atol


def load(xml: str | None = None) -> mujoco.MjModel:
    if xml is None:
        return mujoco.MjModel.from_xml_path(str(IIWA14_XML))
    return mujoco.MjModel.from_xml_string(xml)


def random_configs(model: mujoco.MjModel, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1], size=(count, model.nq))


def extreme_points(
    kinds: np.ndarray,
    sizes: np.ndarray,
    centres: np.ndarray,
    frames: np.ndarray,
    direction: np.ndarray,
) -> np.ndarray:
    """(..., ngeom, 3): each geom's point furthest along `direction` (unit, world, (..., 3)).

    From the geoms' types and sizes (ngeom,), (ngeom, 3) and poses (..., ngeom, 3),
    (..., ngeom, 3, 3): a sphere's centre + r d; a capsule's endpoint further along d, + r d;
    a cylinder's end-face centre further along d, + r times d's unit component across the axis
    (a point on that face's rim); a box's corner frame @ (sign(frame^T d) * half-sizes).
    """
    known = (
        mujoco.mjtGeom.mjGEOM_SPHERE,
        mujoco.mjtGeom.mjGEOM_CAPSULE,
        mujoco.mjtGeom.mjGEOM_CYLINDER,
        mujoco.mjtGeom.mjGEOM_BOX,
    )
    if not np.isin(kinds, known).all():
        raise NotImplementedError(f"geom types {sorted(set(kinds.tolist()))}")
    shape = np.broadcast_shapes(direction[..., None, :].shape, centres.shape)
    d = np.broadcast_to(direction[..., None, :], shape)
    centres = np.broadcast_to(centres, shape)
    frames = np.broadcast_to(frames, (*shape, 3))
    axis = frames[..., :, 2]
    along = np.einsum("...i,...i->...", axis, d)[..., None]
    radius, half = sizes[:, 0:1], sizes[:, 1:2]
    end = centres + np.copysign(half, along) * axis
    across = d - along * axis
    norm = np.linalg.norm(across, axis=-1, keepdims=True)
    rim = np.divide(across, norm, out=np.zeros_like(across), where=norm > 1e-12)
    local_d = np.einsum("...ji,...j->...i", frames, d)
    corner = centres + np.einsum("...ij,...j->...i", frames, np.sign(local_d) * sizes)
    kind = kinds[:, None]
    return np.where(
        kind == mujoco.mjtGeom.mjGEOM_SPHERE,
        centres + radius * d,
        np.where(
            kind == mujoco.mjtGeom.mjGEOM_CAPSULE,
            end + radius * d,
            np.where(kind == mujoco.mjtGeom.mjGEOM_CYLINDER, end + radius * rim, corner),
        ),
    )


def furthest_points(
    model: mujoco.MjModel, data: mujoco.MjData, direction: np.ndarray
) -> np.ndarray:
    """(ngeom, 3): each geom's point furthest along `direction` at `data`'s kinematics."""
    frames = data.geom_xmat.reshape(-1, 3, 3)
    return extreme_points(model.geom_type, model.geom_size, data.geom_xpos, frames, direction)


def ee_plane_reach(model: mujoco.MjModel, configs: np.ndarray) -> np.ndarray:
    """(len(configs), ngeom): how far each geom reaches beyond the ee plane along the tool axis
    (m; <= 0: behind the plane)."""
    data = mujoco.MjData(model)
    site = model.site("ee").id
    count = len(configs)
    centres = np.empty((count, model.ngeom, 3))
    frames = np.empty((count, model.ngeom, 9))
    ee = np.empty((count, 3))
    tool_axis = np.empty((count, 3))
    for i, q in enumerate(configs):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        centres[i] = data.geom_xpos
        frames[i] = data.geom_xmat
        ee[i] = data.site_xpos[site]
        tool_axis[i] = data.site_xmat[site, 2::3]  # the site's z axis (third column)
    frames = frames.reshape(count, model.ngeom, 3, 3)
    points = extreme_points(model.geom_type, model.geom_size, centres, frames, tool_axis)
    return np.einsum("ngi,ni->ng", points - ee[:, None, :], tool_axis)


def geom_ids(model: mujoco.MjModel, names: tuple[str, ...]) -> list[int]:
    return [model.geom(name).id for name in names]


# ----------------------------------------------------------------------------- checks
def check_link_frames(model: mujoco.MjModel) -> None:
    for i, (xyz, rpy) in enumerate(JOINT_ORIGINS, start=1):
        body = model.body(f"link{i}")
        parent = "base" if i == 1 else f"link{i - 1}"
        assert model.body(int(body.parentid[0])).name == parent
        np.testing.assert_allclose(body.pos, xyz, atol=1e-12, err_msg=f"link{i} origin")
        expected = matrix_quaternion(rpy_matrix(*rpy))
        assert same_rotation(body.quat, expected), f"link{i}: {body.quat} != {expected}"
        joint = model.joint(f"joint{i}")
        assert joint.type[0] == mujoco.mjtJoint.mjJNT_HINGE
        assert int(joint.bodyid[0]) == body.id
        np.testing.assert_array_equal(joint.axis, [0, 0, 1])
        np.testing.assert_array_equal(joint.pos, [0, 0, 0])


def check_limits(model: mujoco.MjModel) -> None:
    limits = np.radians(LIMITS_DEG)
    for i in range(7):
        joint = model.joint(f"joint{i + 1}")
        np.testing.assert_allclose(joint.range, [-limits[i], limits[i]], atol=1e-5)
        torque = [-TORQUE_LIMITS[i], TORQUE_LIMITS[i]]
        np.testing.assert_allclose(model.jnt_actfrcrange[joint.id], torque)
        assert model.jnt_actfrclimited[joint.id]
        actuator = model.actuator(f"joint{i + 1}")
        assert int(actuator.trnid[0]) == joint.id
        assert actuator.gear[0] == 1.0
        np.testing.assert_allclose(actuator.ctrlrange, [-TORQUE_LIMITS[i], TORQUE_LIMITS[i]])
    np.testing.assert_array_equal(model.numeric("joint_velocity_limits").data, VELOCITY_LIMITS)
    np.testing.assert_allclose(model.dof_damping, DAMPING)
    np.testing.assert_allclose(model.dof_armature, ARMATURE)


def check_inertials(model: mujoco.MjModel) -> None:
    for i in range(7):
        body = model.body(f"link{i + 1}")
        np.testing.assert_allclose(body.mass, LINK_MASSES[i], err_msg=f"link{i + 1} mass")
        np.testing.assert_allclose(body.ipos, LINK_COMS[i], atol=1e-12, err_msg=f"link{i + 1}")
        # the tensor in the link's frame, whichever principal axes the MJCF writes it in
        axes = np.zeros(9)
        mujoco.mju_quat2Mat(axes, body.iquat)
        axes = axes.reshape(3, 3)
        tensor = axes @ np.diag(body.inertia) @ axes.T
        np.testing.assert_allclose(
            tensor, np.diag(LINK_INERTIAS[i]), atol=1e-12, err_msg=f"link{i + 1} inertia"
        )
    base = model.body("base")
    np.testing.assert_allclose(base.mass, BASE_MASS)
    np.testing.assert_allclose(base.ipos, BASE_COM, atol=1e-12)


def check_tool_plate(model: mujoco.MjModel) -> None:
    """A solid aluminium disc on its own jointless body at the flange, outer face at `ee`."""
    body = model.body("tool_plate")
    assert model.body(int(body.parentid[0])).name == "link7"
    assert body.jntnum[0] == 0
    np.testing.assert_allclose(body.pos, FLANGE_IN_LINK7, atol=1e-12)
    assert same_rotation(body.quat, np.array([1.0, 0, 0, 0]))
    geom = model.geom("tool_plate_geom")
    assert geom.type[0] == mujoco.mjtGeom.mjGEOM_CYLINDER
    assert int(geom.bodyid[0]) == body.id
    radius, half = geom.size[0], geom.size[1]
    np.testing.assert_allclose([radius, 2 * half], [PLATE_RADIUS, PLATE_THICKNESS])
    np.testing.assert_allclose(geom.pos, [0, 0, half], atol=1e-12)
    mass = PLATE_DENSITY * np.pi * radius**2 * 2 * half
    np.testing.assert_allclose(body.mass, mass, rtol=1e-3)
    np.testing.assert_allclose(body.ipos, geom.pos, atol=1e-12)
    transverse = mass * (3 * radius**2 + (2 * half) ** 2) / 12
    inertia = [transverse, transverse, mass * radius**2 / 2]
    np.testing.assert_allclose(body.inertia, inertia, rtol=1e-3)
    # the moving arm: the published links plus the plate, nothing else
    moving = model.body("link1").subtreemass[0]
    np.testing.assert_allclose(moving, sum(LINK_MASSES) + body.mass[0], rtol=1e-12)


def check_sites_at_zero(model: mujoco.MjModel) -> None:
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    for name, height in (("flange", FLANGE_HEIGHT), ("ee", FLANGE_HEIGHT + PLATE_THICKNESS)):
        site = model.site(name)
        assert model.body(int(site.bodyid[0])).name == "link7"
        np.testing.assert_allclose(data.site(name).xpos, [0, 0, height], atol=1e-12)
        np.testing.assert_allclose(data.site(name).xmat.reshape(3, 3), np.eye(3), atol=1e-12)
    np.testing.assert_allclose(model.site("flange").pos, FLANGE_IN_LINK7, atol=1e-12)


def check_ee_on_plate_face(model: mujoco.MjModel, configs: np.ndarray) -> None:
    """At every configuration the ee site is the centre of the plate's outer face."""
    data = mujoco.MjData(model)
    site, plate = model.site("ee").id, model.geom("tool_plate_geom").id
    half = model.geom_size[plate][1]
    for q in configs:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        axis = data.site_xmat[site].reshape(3, 3)[:, 2]
        plate_axis = data.geom_xmat[plate].reshape(3, 3)[:, 2]
        np.testing.assert_allclose(plate_axis, axis, atol=1e-12)
        face = data.geom_xpos[plate] + half * plate_axis
        np.testing.assert_allclose(data.site_xpos[site], face, atol=1e-12)


def check_wrist_reach(model: mujoco.MjModel, configs: np.ndarray) -> None:
    reach = ee_plane_reach(model, configs)
    for name, value in WRIST_REACH.items():
        g = model.geom(name).id
        np.testing.assert_allclose(reach[:, g], value, atol=1e-12, err_msg=name)
    every_wrist = reach[:, geom_ids(model, WRIST_GEOMS)]
    assert every_wrist.max() <= 1e-12


# ----------------------------------------------------------------------------- tests
@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return load()


def test_rotation_helpers_agree_with_mujoco():
    rng = np.random.default_rng(0)
    for _ in range(50):
        rpy = rng.uniform(-np.pi, np.pi, size=3)
        matrix = rpy_matrix(*rpy)
        quat = matrix_quaternion(matrix)
        back = np.zeros(9)
        mujoco.mju_quat2Mat(back, quat)
        np.testing.assert_allclose(back.reshape(3, 3), matrix, atol=1e-12)
    # the two rpy of the published table, by hand: both map (x, y, z) to (-x, z, y)
    for rpy in ((PI / 2, 0, PI), (-PI / 2, PI, 0)):
        expected = [[-1, 0, 0], [0, 0, 1], [0, 1, 0]]
        np.testing.assert_allclose(rpy_matrix(*rpy), expected, atol=1e-12)


def test_link_frames_as_published(model):
    check_link_frames(model)


def test_limits_as_published(model):
    check_limits(model)


def test_masses_coms_and_inertias_as_published(model):
    check_inertials(model)


def test_tool_plate(model):
    check_tool_plate(model)


def test_sites_at_zero(model):
    check_sites_at_zero(model)


def test_ee_site_is_on_the_plate_face(model):
    check_ee_on_plate_face(model, random_configs(model, 200, seed=1))


def test_furthest_point_matches_dense_surface_samples(model):
    """The extreme-point construction against points spread over each geom's surface."""
    data = mujoco.MjData(model)
    rng = np.random.default_rng(2)
    angle = np.linspace(0, 2 * np.pi, 361)  # 1 deg steps
    for q in random_configs(model, 3, seed=3):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        points = furthest_points(model, data, direction)
        for g in range(model.ngeom):
            centre = data.geom_xpos[g]
            frame = data.geom_xmat[g].reshape(3, 3)
            radius, half = model.geom_size[g][:2]
            rim = np.stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)], axis=1)
            if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER:
                local = np.concatenate([radius * rim + [0, 0, half], radius * rim - [0, 0, half]])
            else:  # capsule: the end spheres, on a latitude-longitude grid
                lat = np.linspace(-np.pi / 2, np.pi / 2, 181)
                lon, lat = np.meshgrid(angle, lat)
                sphere = radius * np.stack(
                    [np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], -1
                ).reshape(-1, 3)
                cap = np.array([0.0, 0.0, half])
                local = np.concatenate([sphere + cap, sphere - cap])
            world = centre + local @ frame.T
            best = (world @ direction).max()
            extreme = points[g] @ direction
            assert best <= extreme + 1e-12, model.geom(g).name
            assert best >= extreme - (1 - np.cos(np.radians(1))) * radius, model.geom(g).name
            # and the constructed point lies on the geom's surface
            offset = frame.T @ (points[g] - centre)
            if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER:
                assert abs(abs(offset[2]) - half) < 1e-12
                assert abs(np.hypot(offset[0], offset[1]) - radius) < 1e-12
            else:
                axial = np.clip(offset[2], -half, half)
                assert abs(np.linalg.norm(offset - [0, 0, axial]) - radius) < 1e-12


def test_nothing_of_links_6_7_or_the_plate_beyond_the_ee_plane(model):
    """Exact: the wrist geoms' reach along the tool axis is the same at every configuration,
    the plate's face is the ee plane and everything else of the wrist stays behind it."""
    check_wrist_reach(model, random_configs(model, 2000, seed=4))


def test_plate_is_the_widest_and_first_to_touch(model):
    """Only the plate reaches the ee plane, it is wider than the flange, and for a surface
    approached with the tool axis tilted up to PLATE_FIRST_TILT_DEG from its normal the plate
    is further along the approach direction than any other part of the wrist (over every
    azimuth, which covers every q7)."""
    geoms = {name: model.geom(name) for name in WRIST_GEOMS}
    plate = geoms["tool_plate_geom"].size[0]
    assert plate > geoms["link7_geom"].size[0]  # the flange
    assert plate >= geoms["link6_geom"].size[0]  # the wrist housing
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)  # q = 0: the site's frame is the world's
    ids = geom_ids(model, WRIST_GEOMS)
    others = [i for i, name in zip(ids, WRIST_GEOMS, strict=True) if name != "tool_plate_geom"]
    plate_id = model.geom("tool_plate_geom").id
    ee = data.site("ee").xpos

    centres = data.geom_xpos[None]
    frames = data.geom_xmat.reshape(1, -1, 3, 3)
    azimuth = np.linspace(0, 2 * np.pi, 720, endpoint=False)

    def margin(tilt_deg: float) -> float:
        """The plate's lead over the rest of the wrist along the approach, least over azimuth."""
        tilt = np.radians(tilt_deg)
        directions = np.column_stack(
            [
                np.sin(tilt) * np.cos(azimuth),
                np.sin(tilt) * np.sin(azimuth),
                np.full_like(azimuth, np.cos(tilt)),
            ]
        )
        points = extreme_points(model.geom_type, model.geom_size, centres, frames, directions)
        support = np.einsum("agi,ai->ag", points - ee, directions)
        return float((support[:, plate_id] - support[:, others].max(axis=1)).min())

    reach = ee_plane_reach(model, np.zeros((1, 7)))[0]
    assert reach[plate_id] == pytest.approx(0.0, abs=1e-12)
    assert reach[others].max() < -0.005

    for tilt in np.linspace(0, PLATE_FIRST_TILT_DEG, 16):
        assert margin(tilt) > 0, tilt
    assert margin(77.0) < 0  # the bound is close to the true one (76.7 deg)


def test_other_links_beyond_the_ee_plane_only_at_large_wrist_bends(model):
    """Each link's bound holds over random configurations with |q6| within it, including ones
    with elbow and shoulder folded to their limits, and over 20000 unrestricted ones."""
    rng = np.random.default_rng(5)
    low, high = model.jnt_range[:, 0], model.jnt_range[:, 1]
    unrestricted = random_configs(model, 20000, seed=6)
    reach_all = ee_plane_reach(model, unrestricted)
    for link, bound in WRIST_BEND_BOUNDS.items():
        configs = rng.uniform(low, high, size=(3000, 7))
        limit = np.radians(bound)
        configs[:, 5] = rng.uniform(-limit, limit, size=3000)
        folded = configs[1500:]  # elbow and shoulder at their limits, either sign
        folded[:, 1] = np.sign(folded[:, 1]) * high[1]
        folded[:, 3] = np.sign(folded[:, 3]) * high[3]
        ids = geom_ids(model, LINK_GEOMS[link])
        reach = ee_plane_reach(model, configs)[:, ids]
        assert reach.max() < 0, (link, reach.max())
        beyond = reach_all[:, ids].max(axis=1) > 0
        assert np.all(np.abs(unrestricted[beyond, 5]) > limit), link
        witness = ee_plane_reach(model, np.array([WITNESSES[link]]))[0, ids]
        assert np.degrees(abs(WITNESSES[link][5])) < bound + 2.05
        assert witness.max() > 0.005, (link, witness)
    # the whole arm: the base can lie beyond the ee plane with the wrist straight
    base = model.geom("base_geom").id
    witness = WITNESSES["base"]
    assert witness[5] == 0.0
    assert ee_plane_reach(model, np.array([witness]))[0, base] > 0.04


# ----------------------------------------------------------------------------- the checks fail
ASSET = Path(IIWA14_XML).read_text()


def replaced(old: str, new: str, xml: str = ASSET) -> str:
    assert xml.count(old) == 1, old
    return xml.replace(old, new)


def old_inertias() -> str:
    xml = ASSET
    for link, values in OLD_INERTIAS.items():
        new = " ".join(f"{v:g}" for v in LINK_INERTIAS[link - 1])
        old = " ".join(f"{v:g}" for v in values)
        xml = replaced(f'diaginertia="{new}"', f'diaginertia="{old}"', xml)
    return xml


def test_inertias_are_tensors_in_the_link_frame():
    """The check compares tensors: Menagerie's way of writing link 2, 4 and 6 (the principal
    moments in another order, turned into the link frame by the inertial's quat) passes."""
    xml = ASSET
    for link, values, quat in (
        (2, "0.0305 0.0304 0.011", "0 0 1 1"),
        (4, "0.017 0.0164 0.006", "1 1 0 0"),
        (6, "0.0049 0.0047 0.0036", "1 1 0 0"),
    ):
        ours = " ".join(f"{v:g}" for v in LINK_INERTIAS[link - 1])
        xml = replaced(f'diaginertia="{ours}"', f'diaginertia="{values}" quat="{quat}"', xml)
    check_inertials(load(xml))


@pytest.mark.parametrize(
    ("check", "xml"),
    [
        pytest.param(check_inertials, old_inertias(), id="pre-2023 inertias"),
        pytest.param(
            check_inertials,
            replaced('pos="0 0.067 0.034" mass="3.5"', 'pos="0 0.067 0.034" mass="3.6"'),
            id="a link mass",
        ),
        pytest.param(
            check_inertials,
            replaced('pos="0.0001 0.021 0.076"', 'pos="0.0001 0.076 0.021"'),
            id="a CoM",
        ),
        pytest.param(
            check_link_frames,
            replaced(
                'name="link4" pos="0 0 0.2155" quat="0.70710678 0.70710678 0 0"',
                'name="link4" pos="0 0 0.2155" quat="0.70710678 -0.70710678 0 0"',
            ),
            id="a joint's sign",
        ),
        pytest.param(
            check_link_frames,
            replaced('name="link7" pos="0 0.081 0"', 'name="link7" pos="0 0.0801 0"'),
            id="a joint origin",
        ),
        pytest.param(
            check_limits,
            replaced('"joint4" range="-2.09440 2.09440"', '"joint4" range="-2.0944 2.0"'),
            id="a joint limit",
        ),
        pytest.param(
            check_limits,
            replaced('ctrlrange="-110 110"', 'ctrlrange="-100 100"'),
            id="a torque limit",
        ),
        pytest.param(
            check_limits,
            replaced("1.3090 2.2689", "1.3090 2.2680"),
            id="a velocity limit",
        ),
        pytest.param(
            check_tool_plate,
            replaced('mass="0.2566"', 'mass="0.5"'),
            id="the plate's mass",
        ),
        pytest.param(
            check_sites_at_zero,
            replaced('<site name="ee" pos="0 0 0.055"', '<site name="ee" pos="0 0 0.045"'),
            id="the ee site on the flange",
        ),
        pytest.param(
            lambda model: check_ee_on_plate_face(model, random_configs(model, 5, seed=7)),
            replaced('size="0.055 0.005" pos="0 0 0.005"', 'size="0.055 0.006" pos="0 0 0.006"'),
            id="a thicker plate",
        ),
        pytest.param(
            lambda model: check_wrist_reach(model, random_configs(model, 50, seed=8)),
            replaced('fromto="0 0 0 0 0.026 0"', 'fromto="0 0 0 0 0.081 0"'),
            id="the old link6 capsule",
        ),
    ],
)
def test_checks_reject_wrong_models(check: Callable[[mujoco.MjModel], None], xml: str):
    with pytest.raises(AssertionError):
        check(load(xml))
