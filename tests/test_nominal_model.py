"""Every classical controller acts on its own nominal model of the arm, built from an MJCF file.

A change to the simulated arm at run time (here 5 kg added to link7 in the env's compiled model)
must not reach the controller: its masses and gravity torques stay the nominal ones parsed from
the file, so a payload is a model error it has to cope with, not an oracle it reads.
"""

from __future__ import annotations

import shutil

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import arm_envs  # noqa: F401
from arm_envs.robot import HOME_QPOS, IIWA14_XML, SCENE_XML, Arm
from baselines import make_policy, policy_names

#: (env id, env kwargs, policy): every classical policy, on the envs it drives
CASES = [("ArmReach-v0", {}, name) for name in policy_names()] + [
    ("ArmReach-v0", {"control_mode": "joint_position"}, "joint_trajectory"),
    ("ArmTrack-v0", {"reference": "joint"}, "computed_torque"),
    ("ArmTrack-v0", {"reference": "task"}, "osc"),
    ("ArmImpedance-v0", {}, "impedance"),
    ("ArmImpedance-v0", {}, "osc"),
    ("ArmImpedance-v0", {}, "stiff_joint"),
]
TEST_Q = np.array([0.3, 0.7, -0.2, -1.4, 0.4, 0.9, -0.5])
PAYLOAD_KG = 5.0


def case_id(case: tuple[str, dict, str]) -> str:
    env_id, kwargs, name = case
    return "-".join([name, env_id, *(str(v) for v in kwargs.values())])


def add_payload(model: mujoco.MjModel, kg: float) -> None:
    """kg more on link7 of a compiled model, with the derived constants recomputed."""
    link7 = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "link7")
    model.body_mass[link7] += kg
    mujoco.mj_setConst(model, mujoco.MjData(model))


@pytest.mark.parametrize("case", CASES, ids=[case_id(c) for c in CASES])
def test_a_payload_added_to_the_sim_does_not_reach_the_controller(case) -> None:
    env_id, kwargs, name = case
    env = gym.make(env_id, **kwargs)
    base = env.unwrapped
    policy = make_policy(name, env)
    nominal = Arm.from_xml(IIWA14_XML, ee_site=base.arm.ee_site)
    nominal_gravity = nominal.gravity(TEST_Q)
    assert policy.model_xml == IIWA14_XML  # the bundled scene: the bundled arm
    assert policy.arm.model is not base.model
    np.testing.assert_array_equal(policy.arm.gravity(TEST_Q), nominal_gravity)

    sim_gravity_before = Arm(base.model, ee_site=base.arm.ee_site).gravity(TEST_Q)
    add_payload(base.model, PAYLOAD_KG)
    sim_gravity_after = Arm(base.model, ee_site=base.arm.ee_site).gravity(TEST_Q)
    # the simulated arm did change: 5 kg at the wrist is tens of N m at the shoulder
    assert np.abs(sim_gravity_after - sim_gravity_before).max() > 5.0

    # ... and the controller's model did not
    assert policy.arm.model is not base.model
    np.testing.assert_array_equal(policy.arm.gravity(TEST_Q), nominal_gravity)
    np.testing.assert_array_equal(policy.arm.model.body_mass, nominal.model.body_mass)
    np.testing.assert_array_equal(policy.arm.mass_matrix(TEST_Q), nominal.mass_matrix(TEST_Q))

    # it still acts (on the heavier sim), with its nominal model
    observation, _ = env.reset(seed=0)
    for _ in range(5):
        action, _ = policy.predict(observation)
        assert np.isfinite(action).all()
        observation, *_ = env.step(action)
    np.testing.assert_array_equal(policy.arm.gravity(TEST_Q), nominal_gravity)


def test_every_classical_policy_takes_model_xml() -> None:
    env = gym.make("ArmReach-v0")
    for name in policy_names():
        policy = make_policy(name, env, model_xml=IIWA14_XML)
        assert policy.model_xml == IIWA14_XML
        assert policy.arm.model is not env.unwrapped.model


def test_a_user_scene_is_read_again_from_its_file(tmp_path) -> None:
    """An env on a user's scene: by default the controller parses that file itself."""
    shutil.copy(SCENE_XML, tmp_path / "scene.xml")
    text = IIWA14_XML.read_text()
    heavy = text.replace('mass="1.2"', 'mass="2.2"', 1)  # link7, one more kg
    assert heavy != text
    (tmp_path / "iiwa14.xml").write_text(heavy)
    scene = tmp_path / "scene.xml"
    env = gym.make("ArmReach-v0", xml_file=str(scene))
    policy = make_policy("osc", env)
    assert policy.model_xml == scene
    assert policy.arm.model is not env.unwrapped.model
    link7 = mujoco.mj_name2id(policy.arm.model, mujoco.mjtObj.mjOBJ_BODY, "link7")
    assert policy.arm.model.body_mass[link7] == pytest.approx(2.2)
    # model_xml overrides the default: the bundled arm on the user's scene
    bundled = make_policy("osc", env, model_xml=IIWA14_XML)
    assert bundled.arm.model.body_mass[link7] == pytest.approx(1.2)


# ------------------------------------------------------------------ bad model_xml
def six_joint_arm(path) -> str:
    """The bundled arm with joint 7 welded: a 6-DOF model (its ee site kept, no velocity
    limits)."""
    spec = mujoco.MjSpec.from_file(str(IIWA14_XML))
    spec.delete(spec.joint("joint7"))
    spec.delete(spec.actuator("joint7"))
    spec.delete(spec.numerics[0])  # the 7 joint velocity limits
    spec.compile()
    path.write_text(spec.to_xml())
    return str(path)


def test_a_model_with_the_wrong_number_of_joints_is_refused(tmp_path) -> None:
    env = gym.make("ArmReach-v0")
    bad = six_joint_arm(tmp_path / "six.xml")
    with pytest.raises(ValueError, match=r"'model_xml' must have one degree of freedom per joint"):
        make_policy("osc", env, model_xml=bad)
    with pytest.raises(ValueError, match=r"expected 7 \(the observation's q\).*six\.xml has 6"):
        make_policy("joint_trajectory", env, model_xml=bad)


def test_a_model_without_the_ee_site_is_refused(tmp_path) -> None:
    spec = mujoco.MjSpec.from_file(str(IIWA14_XML))
    spec.delete(spec.site("ee"))
    (tmp_path / "no_ee.xml").write_text(spec.to_xml())
    message = r"'model_xml' must be an MJCF model .*site 'ee' not found"
    with pytest.raises(ValueError, match=message):
        make_policy("impedance", gym.make("ArmReach-v0"), model_xml=tmp_path / "no_ee.xml")


def test_a_missing_or_unreadable_model_xml_is_named(tmp_path) -> None:
    env = gym.make("ArmReach-v0")
    with pytest.raises(FileNotFoundError, match=r"'model_xml': MJCF file not found: .*nope\.xml"):
        make_policy("ik", env, model_xml=tmp_path / "nope.xml")
    (tmp_path / "broken.xml").write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(ValueError, match=r"'model_xml' must be an MJCF model"):
        make_policy("ik", env, model_xml=tmp_path / "broken.xml")
    with pytest.raises(TypeError, match=r"'model_xml' must be the path of an MJCF file"):
        make_policy("ik", env, model_xml=7)


def test_nominal_model_matches_the_env_at_start() -> None:
    """On the bundled scene the nominal model is the simulated arm (before any change)."""
    env = gym.make("ArmReach-v0")
    policy = make_policy("computed_torque", env)
    sim = Arm(env.unwrapped.model)
    for q in (HOME_QPOS, TEST_Q):
        np.testing.assert_allclose(policy.arm.gravity(q), sim.gravity(q), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(
            policy.arm.mass_matrix(q), sim.mass_matrix(q), rtol=1e-12, atol=1e-12
        )
