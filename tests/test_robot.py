"""Arm: the published geometry, kinematics against finite differences, and the dynamics."""

import mujoco
import numpy as np
import pytest

from arm_envs.robot import COURSE_POSTURE, IIWA14_XML, Arm


@pytest.fixture(scope="module")
def arm() -> Arm:
    return Arm.from_xml()


def random_configs(arm: Arm, count: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(arm.joint_limits[:, 0], arm.joint_limits[:, 1], size=(count, arm.n))


@pytest.fixture(scope="module")
def flange() -> Arm:
    return Arm.from_xml(ee_site="flange")


def test_published_geometry_at_zero(arm, flange):
    position, rotation = flange.fk(np.zeros(7))
    np.testing.assert_allclose(position, [0.0, 0.0, 1.306], atol=1e-12)
    np.testing.assert_allclose(rotation, np.eye(3), atol=1e-12)
    # the end effector: the tool plate's outer face, 1 cm beyond the flange, same orientation
    position, rotation = arm.fk(np.zeros(7))
    np.testing.assert_allclose(position, [0.0, 0.0, 1.316], atol=1e-12)
    np.testing.assert_allclose(rotation, np.eye(3), atol=1e-12)


def test_published_link_lengths(flange):
    data = flange.data
    flange.fk(np.zeros(7))
    z = {name: data.body(name).xpos[2] for name in ("link2", "link4", "link6")}
    assert z["link4"] - z["link2"] == pytest.approx(0.42)  # shoulder-elbow
    assert z["link6"] - z["link4"] == pytest.approx(0.40)  # elbow-wrist
    assert flange.fk(np.zeros(7))[0][2] - z["link6"] == pytest.approx(0.126)  # wrist-flange


def test_sign_conventions(arm):
    # joint 2 positive tilts the arm towards +x; joint 1 positive turns it counter-clockwise (+y).
    p, _ = arm.fk([0, 0.5, 0, 0, 0, 0, 0])
    assert p[0] > 0.45 and abs(p[1]) < 1e-12
    p, _ = arm.fk([np.pi / 2, 0.5, 0, 0, 0, 0, 0])
    assert p[1] > 0.45 and abs(p[0]) < 1e-12
    # joint 4 positive folds the forearm back to -x when the rest is straight
    p, _ = arm.fk([0, 0, 0, 0.5, 0, 0, 0])
    assert p[0] < -0.2


def test_limits_match_published_table(arm):
    np.testing.assert_allclose(
        np.degrees(arm.joint_limits[:, 1]), [170, 120, 170, 120, 170, 120, 175], atol=1e-3
    )
    np.testing.assert_allclose(arm.torque_limits, [320, 320, 176, 176, 110, 40, 40])
    np.testing.assert_allclose(
        arm.velocity_limits, [1.4835, 1.4835, 1.7453, 1.3090, 2.2689, 2.3562, 2.3562]
    )
    np.testing.assert_allclose(arm.damping, 0.5)


def test_link_masses(arm):
    masses = [arm.model.body(f"link{i}").mass[0] for i in range(1, 8)]
    np.testing.assert_allclose(masses, [5.76, 6.35, 3.5, 3.5, 3.5, 1.8, 1.2])


def test_jacobian_matches_finite_differences(arm):
    eps = 1e-6
    for q in random_configs(arm, 20):
        jac = arm.jacobian(q)
        assert jac.shape == (6, 7)
        numeric = np.zeros((6, 7))
        _, rotation = arm.fk(q)
        for i in range(7):
            step = np.zeros(7)
            step[i] = eps
            p_plus, r_plus = arm.fk(q + step)
            p_minus, r_minus = arm.fk(q - step)
            numeric[:3, i] = (p_plus - p_minus) / (2 * eps)
            # angular velocity: vee(dR/dq R^T)
            skew = (r_plus - r_minus) / (2 * eps) @ rotation.T
            numeric[3:, i] = [skew[2, 1], skew[0, 2], skew[1, 0]]
        np.testing.assert_allclose(jac, numeric, atol=1e-7)


def test_mass_matrix_symmetric_positive_definite(arm):
    for q in random_configs(arm, 20, seed=1):
        mass = arm.mass_matrix(q)
        np.testing.assert_allclose(mass, mass.T, atol=1e-12)
        assert np.linalg.eigvalsh(mass).min() > 0.05  # armature 0.1 bounds it from below


def test_inverse_dynamics_consistent_with_forward_dynamics(arm):
    """tau = ID(q, dq, ddq) fed to MuJoCo's forward dynamics gives back ddq."""
    model = arm.model
    data = mujoco.MjData(model)
    rng = np.random.default_rng(2)
    for q in random_configs(arm, 10, seed=2):
        dq = rng.normal(size=7)
        ddq = rng.normal(size=7)
        tau = arm.inverse_dynamics(q, dq, ddq)
        data.qpos[:] = q
        data.qvel[:] = dq
        data.qfrc_applied[:] = tau
        data.ctrl[:] = 0.0
        mujoco.mj_forward(model, data)
        if data.ncon == 0:  # contacts are not part of the free-space inverse dynamics
            np.testing.assert_allclose(data.qacc, ddq, atol=1e-8)


def test_gravity_is_rnea_with_zero_velocity_and_acceleration(arm):
    for q in random_configs(arm, 5, seed=3):
        np.testing.assert_allclose(arm.gravity(q), arm.bias(q, np.zeros(7)), atol=1e-12)
        np.testing.assert_allclose(
            arm.gravity(q), arm.inverse_dynamics(q, np.zeros(7), np.zeros(7)), atol=1e-12
        )
    # joint 1 turns about the vertical: gravity never loads it
    for q in random_configs(arm, 5, seed=4):
        assert abs(arm.gravity(q)[0]) < 1e-9
    assert abs(arm.gravity(COURSE_POSTURE)[1]) > 10.0


def test_arm_never_touches_foreign_data(arm):
    data = mujoco.MjData(arm.model)
    data.qpos[:] = 0.3
    before = data.qpos.copy()
    arm.fk(np.ones(7))
    arm.mass_matrix(np.ones(7))
    np.testing.assert_array_equal(data.qpos, before)


def test_missing_site_lists_available():
    model = mujoco.MjModel.from_xml_path(str(IIWA14_XML))
    with pytest.raises(
        ValueError, match=r"site 'gripper' not found; available: \['ee', 'flange'\]"
    ):
        Arm(model, ee_site="gripper")


def test_missing_file():
    with pytest.raises(FileNotFoundError, match=r"nope\.xml"):
        Arm.from_xml("nope.xml")


@pytest.mark.parametrize(
    ("q", "message"),
    [
        (np.zeros(6), r"q must have shape \(7,\), got shape \(6,\)"),
        ([0, 0, 0, np.nan, 0, 0, 0], "q must be finite"),
        ("abc", "q must be a sequence of 7 numbers"),
        # real numbers only (arm_envs.checks.real_array): no strings or bools converted
        (["0.1"] * 7, "q must be a sequence of 7 numbers, got dtype <U3"),
        ([True] * 7, "q must be a sequence of 7 numbers, got dtype bool"),
        ([10**400] * 7, r"q must be finite, got \[1000"),
    ],
)
def test_bad_configuration(arm, q, message):
    with pytest.raises((ValueError, TypeError), match=message):
        arm.fk(q)


def test_site_positions_checks_the_rows(arm):
    with pytest.raises(ValueError, match=r"q must have shape \(N, 7\), got shape \(7,\)"):
        arm.site_positions(np.zeros(7))
    with pytest.raises(ValueError, match=r"q must be finite"):
        arm.site_positions(np.full((2, 7), np.nan))
    with pytest.raises(TypeError, match=r"q must be a \(k, 7\) array of joint angles"):
        arm.site_positions([["a"] * 7])
    q = np.zeros((3, 7))
    np.testing.assert_array_equal(arm.site_positions(q), [arm.fk(row)[0] for row in q])


def test_other_arm_plugs_in(tmp_path):
    """Any MJCF with hinge joints and a named site works."""
    xml = tmp_path / "two_link.xml"
    xml.write_text(
        """<mujoco><worldbody><body><joint name="a" axis="0 0 1"/>
        <geom type="capsule" fromto="0 0 0 1 0 0" size="0.05"/>
        <body pos="1 0 0"><joint name="b" axis="0 0 1"/>
        <geom type="capsule" fromto="0 0 0 1 0 0" size="0.05"/>
        <site name="tip" pos="1 0 0"/></body></body></worldbody></mujoco>"""
    )
    arm = Arm.from_xml(xml, ee_site="tip")
    assert arm.n == 2
    np.testing.assert_allclose(arm.fk([0, np.pi / 2])[0], [1, 1, 0], atol=1e-12)
