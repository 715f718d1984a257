"""Perturbations (arm_envs.perturbations): each does measurably what it says, checked against an
independent computation; the controllers' models never see them; same seed, same episode."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import arm_envs.env
from arm_envs.perturbations import BOUNDS, FIELD_NAMES, PAYLOAD_BODY
from arm_envs.robot import IIWA14_XML, Arm
from arm_envs.vector import ArmVectorEnv

POSTURE = np.array([1.0, 1.0, -1.0, -1.0, 1.0, 1.0, 1.0])
GRAVITY = 9.81


def _gravity_torque(env: gym.Env, q: np.ndarray) -> np.ndarray:
    """The simulated model's gravity torque at q (RNEA with dq = ddq = 0, on a data of its own)."""
    model = env.unwrapped.model
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    result = np.zeros(model.nv)
    mujoco.mj_rne(model, data, 0, result)
    return result


def _point_height(q: np.ndarray, offset: np.ndarray) -> float:
    """The height of a point fixed in the flange frame at `offset`, on the nominal arm alone."""
    arm = Arm.from_xml(IIWA14_XML, ee_site="flange")
    position, rotation = arm.fk(q)
    return float((position + rotation @ offset)[2])


def test_payload_raises_the_gravity_torque_by_m_g_dz_dq():
    # An independent computation: the payload's potential energy m g z(q), differentiated
    # numerically through the nominal arm's forward kinematics, is the torque it adds.
    mass, com = 5.0, np.array([0.02, -0.01, 0.05])
    nominal = gym.make("ArmReach-v0")
    loaded = gym.make("ArmReach-v0", perturbation={"payload_mass": mass, "payload_com": com})
    nominal.reset(seed=0)
    loaded.reset(seed=0)
    added = _gravity_torque(loaded, POSTURE) - _gravity_torque(nominal, POSTURE)
    step = 1e-6
    expected = np.zeros(7)
    for joint in range(7):
        up, down = POSTURE.copy(), POSTURE.copy()
        up[joint] += step
        down[joint] -= step
        expected[joint] = (
            mass * GRAVITY * (_point_height(up, com) - _point_height(down, com)) / (2 * step)
        )
    np.testing.assert_allclose(added, expected, atol=1e-5)
    assert abs(added[1]) > 10.0  # joint 2 carries it: tens of N m at this posture


def test_payload_is_not_compensated_by_the_drive_but_link_masses_are_nominal():
    # torque_gravcomp: the drive compensates the nominal arm only (no payload, nominal masses)
    for perturbation, compensates_all in (({"payload_mass": 3.0}, False), ({}, True)):
        env = gym.make("ArmReach-v0", control_mode="torque_gravcomp", perturbation=perturbation)
        env.reset(seed=0)
        model = env.unwrapped.model
        data = mujoco.MjData(model)
        data.qpos[:] = POSTURE
        mujoco.mj_forward(model, data)
        gravity = _gravity_torque(env, POSTURE)
        if compensates_all:
            np.testing.assert_allclose(data.qfrc_gravcomp, gravity, atol=1e-9)
        else:
            assert np.abs(gravity - data.qfrc_gravcomp).max() > 5.0
    scaled = gym.make(
        "ArmReach-v0", control_mode="torque_gravcomp", perturbation={"link_mass_scale": 1.5}
    )
    nominal = gym.make("ArmReach-v0", control_mode="torque_gravcomp")
    for env in (scaled, nominal):
        env.reset(seed=0)
    compensation = []
    for env in (scaled, nominal):
        model = env.unwrapped.model
        data = mujoco.MjData(model)
        data.qpos[:] = POSTURE
        mujoco.mj_forward(model, data)
        compensation.append(data.qfrc_gravcomp.copy())
    np.testing.assert_allclose(compensation[0], compensation[1], atol=1e-9)
    # the simulated gravity is that of a reference model compiled with the links' masses x 1.5
    spec = mujoco.MjSpec.from_file(str(IIWA14_XML))
    for body in spec.bodies:
        if body.name.startswith("link"):
            body.mass *= 1.5
    reference = spec.compile()
    data = mujoco.MjData(reference)
    data.qpos[:] = POSTURE
    mujoco.mj_forward(reference, data)
    expected = np.zeros(7)
    mujoco.mj_rne(reference, data, 0, expected)
    np.testing.assert_allclose(_gravity_torque(scaled, POSTURE), expected, atol=1e-9)


def test_the_models_derived_constants_follow_its_masses():
    # what MuJoCo derives from the masses at compile time (subtree masses, the inverse weights
    # that scale constraint softness) equals that of a model compiled with the perturbed masses
    scale = 1.4
    env = gym.make("ArmReach-v0", perturbation={"link_mass_scale": scale, "payload_mass": 2.0})
    env.reset(seed=0)
    model = env.unwrapped.model
    spec = mujoco.MjSpec.from_file(str(env.unwrapped.xml_file))
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_WARMSTART
    for body in spec.bodies:
        if body.name.startswith("link"):
            body.mass *= scale
            body.inertia = [scale * value for value in body.inertia]
    site = spec.site("flange")
    payload = site.parent.add_body(name="payload", pos=list(site.pos))
    payload.explicitinertial = True
    payload.mass = 2.0
    payload.inertia = [0.4 * 2.0 * 0.05**2] * 3
    payload.ipos = [0.0, 0.0, 0.0]
    reference = spec.compile()
    for name in ("body_subtreemass", "dof_invweight0", "body_invweight0"):
        ours = getattr(model, name)
        theirs = getattr(reference, name)
        np.testing.assert_allclose(ours[: theirs.shape[0]], theirs, rtol=1e-9, err_msg=name)
    # and back to the nominal constants at the next nominal episode
    env.reset(options={"perturbation": {}})
    nominal = gym.make("ArmReach-v0").unwrapped.model
    for name in ("body_subtreemass", "dof_invweight0", "body_invweight0"):
        np.testing.assert_array_equal(getattr(model, name), getattr(nominal, name), err_msg=name)


def _torque_run(perturbation: dict, actions: list[np.ndarray]) -> np.ndarray:
    env = gym.make("ArmReach-v0", control_mode="torque", perturbation=perturbation)
    env.reset(seed=3)
    positions = []
    for action in actions:
        env.step(action)
        positions.append(env.unwrapped.data.qpos.copy())
    return np.array(positions)


def test_an_action_delay_of_two_steps_shifts_the_response_by_two_steps():
    rng = np.random.default_rng(0)
    actions = list(rng.uniform(-0.3, 0.3, size=(30, 7)).astype(np.float32))
    # until the first action arrives, the drives hold what held the arm at rest: the nominal
    # model's gravity torque at the start (computed here on the arm's own MJCF)
    env = gym.make("ArmReach-v0", control_mode="torque")
    env.reset(seed=3)
    start = env.unwrapped.data.qpos.copy()
    limits = env.unwrapped.arm.torque_limits
    held = Arm.from_xml(IIWA14_XML).gravity(start) / limits
    delayed = _torque_run({"action_delay": 2}, actions)
    shifted = _torque_run({}, [held, held, *actions[:-2]])
    np.testing.assert_allclose(delayed, shifted, rtol=0, atol=1e-10)
    undelayed = _torque_run({}, actions)
    assert np.abs(delayed - undelayed).max() > 1e-3


@pytest.mark.parametrize("steps, substeps", [(1, 0), (2, 5), (0, 7)])
def test_the_delay_is_exact_at_every_substep_of_a_long_run(steps, substeps):
    # 30 s of torque commands: at every physics substep the joint torque is the command of
    # exactly steps * frame_skip + substeps substeps earlier (the clock's rounding never tips it)
    env = gym.make(
        "ArmReach-v0",
        control_mode="torque",
        max_episode_steps=2000,
        perturbation={"action_delay": steps, "substep_latency": substeps},
    )
    base = env.unwrapped
    env.reset(seed=0)
    delivered = []
    original = base.physics.step

    def recording(models, datas):
        result = original(models, datas)
        delivered.append(result.qfrc_actuator[0].copy())
        return result

    base.physics.step = recording
    actions = np.random.default_rng(1).uniform(-0.05, 0.05, (1500, 7)).astype(np.float32)
    for action in actions:
        env.step(action)
    commanded = np.repeat(actions.astype(np.float64) * base.arm.torque_limits, 10, axis=0)
    delay = steps * 10 + substeps
    got = np.concatenate(delivered)[delay:]
    np.testing.assert_allclose(got, commanded[: len(got)], rtol=0, atol=1e-9)


def test_substep_latency_holds_the_previous_controls_for_that_many_substeps():
    env = gym.make("ArmReach-v0", control_mode="torque", perturbation={"substep_latency": 3})
    env.reset(seed=0)
    base = env.unwrapped
    first, second = np.full(7, 0.1, dtype=np.float32), np.full(7, -0.2, dtype=np.float32)
    env.step(first)
    records = []
    original = base.physics.step

    def recording(models, datas):
        result = original(models, datas)
        records.append(result.qfrc_actuator.copy())
        return result

    base.physics.step = recording
    env.step(second)
    gravcomp_free = records[0][0]  # (torque mode: the joint torque is the actuator's alone)
    limits = base.arm.torque_limits
    np.testing.assert_allclose(gravcomp_free[:3], np.tile(0.1 * limits, (3, 1)))
    np.testing.assert_allclose(gravcomp_free[3:], np.tile(-0.2 * limits, (7, 1)))


@pytest.mark.parametrize("field, std", [("q_noise_std", 0.01), ("dq_noise_std", 0.05)])
def test_observation_noise_has_the_stated_standard_deviation(field, std):
    env = gym.make("ArmTrack-v0", control_mode="joint_delta", perturbation={field: std})
    part = slice(0, 7) if field == "q_noise_std" else slice(7, 14)
    errors = []
    env.reset(seed=0)
    zero = np.zeros(7, dtype=np.float32)
    for _ in range(400):
        observation, *_ = env.step(zero)
        data = env.unwrapped.data
        truth = data.qpos if field == "q_noise_std" else data.qvel
        errors.append(observation[part] - truth)
    errors = np.array(errors)
    # 2800 draws: the sample deviation lies within 5 % of the stated one (about 4 sigma)
    assert abs(errors.std() / std - 1.0) < 0.05
    assert abs(errors.mean()) < 4 * std / np.sqrt(errors.size)


def test_noisy_ee_position_and_velocity_are_estimated_from_the_noisy_q():
    env = gym.make("ArmReach-v0", control_mode="joint_delta", perturbation={"q_noise_std": 0.01})
    observation, _ = env.reset(seed=1)
    arm = Arm.from_xml(IIWA14_XML)
    previous = observation["observation"][14:17].copy()
    np.testing.assert_array_equal(observation["observation"][17:20], np.zeros(3))
    for _ in range(3):
        observation, _, _, _, info = env.step(np.zeros(7, dtype=np.float32))
        vector = observation["observation"]
        np.testing.assert_allclose(vector[14:17], arm.fk(vector[:7])[0], atol=1e-12)
        np.testing.assert_allclose(vector[17:20], (vector[14:17] - previous) / 0.02, atol=1e-9)
        np.testing.assert_array_equal(observation["achieved_goal"], vector[14:17])
        previous = vector[14:17].copy()
        # the task scores the true state
        true_ee = env.unwrapped.data.site_xpos[env.unwrapped.arm.site_id]
        assert info["distance"] == pytest.approx(
            np.linalg.norm(true_ee - observation["desired_goal"]), abs=1e-12
        )


def test_friction_damping_and_torque_gain_change_the_model_as_stated():
    perturbation = {
        "joint_frictionloss": [1, 2, 3, 4, 5, 6, 7],
        "joint_damping_scale": 4.0,
        "torque_gain": 0.8,
        "link_com_scale": 1.2,
    }
    env = gym.make("ArmReach-v0", control_mode="joint_position", perturbation=perturbation)
    nominal = gym.make("ArmReach-v0", control_mode="joint_position")
    env.reset(seed=0)
    nominal.reset(seed=0)
    model, reference = env.unwrapped.model, nominal.unwrapped.model
    np.testing.assert_array_equal(model.dof_frictionloss, np.arange(1, 8))
    np.testing.assert_allclose(model.dof_damping, 4.0 * reference.dof_damping)
    links = reference.jnt_bodyid
    np.testing.assert_allclose(model.body_ipos[links], 1.2 * reference.body_ipos[links])
    # the servo's torque for the same command and state is 0.8 of the nominal one
    for target in (model, reference):
        data = mujoco.MjData(target)
        data.qpos[:] = POSTURE
        data.qvel[:] = 0.1
        data.ctrl[:] = POSTURE + 0.01
        mujoco.mj_forward(target, data)
        if target is model:
            force = data.actuator_force.copy()
        else:
            np.testing.assert_allclose(force, 0.8 * data.actuator_force, rtol=1e-12)


def test_coulomb_friction_holds_a_small_torque():
    # a joint torque below the frictionloss barely moves the arm's last joint (the drive holds
    # the arm against gravity; none acts on joint 7 about its own axis at the straight-up
    # posture); MuJoCo's friction is a soft constraint, which lets it creep a little
    q = np.zeros(7)
    travel = {}
    for friction in (0.0, 5.0):
        env = gym.make(
            "ArmReach-v0",
            control_mode="torque_gravcomp",
            perturbation={"joint_frictionloss": friction},
        )
        env.reset(seed=0, options={"qpos": q})
        action = np.zeros(7, dtype=np.float32)
        action[6] = 2.0 / 40.0  # 2 N m on joint 7
        for _ in range(10):
            env.step(action)
        travel[friction] = abs(env.unwrapped.data.qpos[6])
    assert travel[0.0] > 0.2  # free: 2 N m spins the wrist
    assert travel[5.0] < 0.02 * travel[0.0]


def _press(perturbation: dict) -> tuple[float, float]:
    """The impedance controller's press on the table: the tool's true height when the contact
    sensor first reads a force, and the median contact force over the deepest penetration
    MuJoCo reports (N/m) while pressing with more than 5 N."""
    from baselines import make_policy

    env = gym.make("ArmImpedance-v0", control_mode="torque", perturbation=perturbation)
    observation, _ = env.reset(seed=0, options={"disturbance": False})
    policy = make_policy("impedance", env)
    base = env.unwrapped
    geom = mujoco.mj_name2id(base.model, mujoco.mjtObj.mjOBJ_GEOM, "impedance_surface")
    first, stiffness = None, []
    for _ in range(250):
        action, _ = policy.predict(observation, deterministic=True)
        observation, _, _, _, info = env.step(action)
        data = base.data
        depths = [
            -data.contact[i].dist
            for i in range(data.ncon)
            if geom in (data.contact[i].geom1, data.contact[i].geom2)
        ]
        if first is None and info["contact_force_peak"] > 0:
            first = float(data.site_xpos[base.arm.site_id][2])
        if depths and info["contact_force"] > 5.0:
            stiffness.append(info["contact_force"] / max(depths))
    assert first is not None and stiffness
    return first, float(np.median(stiffness))


def test_the_table_moved_up_is_touched_that_much_higher():
    # measured through the contact itself (the force sensor, the tool's true height), not the
    # model field the perturbation writes
    nominal, _ = _press({})
    higher, _ = _press({"surface_offset": 0.01})
    lower, _ = _press({"surface_offset": -0.01})
    assert higher - nominal == pytest.approx(0.01, abs=1e-3)
    assert nominal - lower == pytest.approx(0.01, abs=1e-3)


def test_a_stiffer_table_gives_more_force_per_depth():
    # MuJoCo's soft contact: solref's time constant / sqrt(scale) scales the reference
    # stiffness; the force per penetration follows monotonically (solimp's impedance, which
    # also depends on the depth, takes part: measured x1.6 at scale 4, x0.31 at 0.25)
    _, nominal = _press({})
    _, stiff = _press({"surface_stiffness_scale": 4.0})
    _, soft = _press({"surface_stiffness_scale": 0.25})
    assert 1.3 < stiff / nominal < 4.5
    assert 0.15 < soft / nominal < 0.6


def test_surface_friction_and_the_model_fields():
    env = gym.make(
        "ArmImpedance-v0",
        control_mode="torque",
        perturbation={"surface_stiffness_scale": 4.0, "surface_friction_scale": 2.0},
    )
    nominal = gym.make("ArmImpedance-v0", control_mode="torque")
    for e in (env, nominal):
        e.reset(seed=0)
    geom = mujoco.mj_name2id(env.unwrapped.model, mujoco.mjtObj.mjOBJ_GEOM, "impedance_surface")
    model, reference = env.unwrapped.model, nominal.unwrapped.model
    assert model.geom_solref[geom, 0] == pytest.approx(reference.geom_solref[geom, 0] / 2.0)
    assert model.geom_friction[geom, 0] == pytest.approx(2.0 * reference.geom_friction[geom, 0])
    with pytest.raises(ValueError, match="surface"):
        gym.make("ArmReach-v0", perturbation={"surface_offset": 0.01})


def _wrist_motion(perturbation: dict, torque: float, speed: float) -> np.ndarray:
    """Joint 7's velocity over 10 steps from `speed` rad/s under `torque` N m, the arm upright
    and held by the drive's gravity compensation (nothing else acts about joint 7's axis)."""
    env = gym.make("ArmReach-v0", control_mode="torque_gravcomp", perturbation=perturbation)
    env.reset(seed=0, options={"qpos": np.zeros(7)})
    velocity = np.zeros(7)
    velocity[6] = speed
    env.unwrapped.set_state(np.zeros(7), velocity)
    action = np.zeros(7, dtype=np.float32)
    action[6] = torque / 40.0
    speeds = []
    for _ in range(10):
        env.step(action)
        speeds.append(env.unwrapped.data.qvel[6])
    return np.array(speeds)


def test_damping_slows_a_spinning_wrist_that_many_times_faster():
    # free decay dq(t) = dq0 exp(-D t / I): the decay rate scales with the damping
    rates = {}
    for scale in (1.0, 4.0):
        speeds = _wrist_motion({"joint_damping_scale": scale}, 0.0, 1.0)
        rates[scale] = -np.log(speeds[-1] / speeds[0]) / (9 * 0.02)
    assert rates[4.0] / rates[1.0] == pytest.approx(4.0, rel=0.05)


def test_torque_gain_scales_the_wrists_acceleration():
    # from rest, the first step's speed gain is (gain x torque) / I over the step, to first order
    full = _wrist_motion({}, 2.0, 0.0)[0]
    weak = _wrist_motion({"torque_gain": 0.8}, 2.0, 0.0)[0]
    assert weak / full == pytest.approx(0.8, rel=0.01)


#: A clearly non-nominal value of every field.
PERTURBED_VALUES = {
    "payload_mass": 5.0,
    "payload_com": [0.05, -0.02, 0.03],
    "link_mass_scale": 1.5,
    "link_com_scale": 1.5,
    "joint_frictionloss": 2.0,
    "joint_damping_scale": 4.0,
    "torque_gain": 0.7,
    "action_delay": 2,
    "substep_latency": 3,
    "q_noise_std": 0.01,
    "dq_noise_std": 0.05,
    "surface_stiffness_scale": 4.0,
    "surface_friction_scale": 2.0,
    "surface_offset": 0.01,
}
MODEL_FIELDS = (
    "body_mass",
    "body_ipos",
    "body_inertia",
    "body_gravcomp",
    "dof_damping",
    "dof_frictionloss",
    "actuator_gainprm",
    "actuator_biasprm",
    "actuator_delay",
)


def test_every_field_has_a_perturbed_value():
    assert set(PERTURBED_VALUES) == set(FIELD_NAMES)
    for field, value in PERTURBED_VALUES.items():
        low, high = BOUNDS[field]
        assert np.all((low <= np.asarray(value)) & (np.asarray(value) <= high))


@pytest.mark.parametrize("field", FIELD_NAMES)
def test_the_controllers_model_is_untouched_by_every_perturbation(field):
    from baselines import make_policy

    env_id = "ArmImpedance-v0" if field.startswith("surface") else "ArmTrack-v0"
    perturbed = gym.make(env_id, perturbation={field: PERTURBED_VALUES[field]})
    nominal = gym.make(env_id)
    observation, _ = nominal.reset(seed=4)
    perturbed.reset(seed=4)
    name = "impedance" if env_id == "ArmImpedance-v0" else "computed_torque"
    policies = [make_policy(name, env) for env in (perturbed, nominal)]
    fresh = Arm.from_xml(IIWA14_XML)
    for policy in policies:
        model = policy.arm.model
        assert model is not perturbed.unwrapped.model
        for attribute in MODEL_FIELDS:
            np.testing.assert_array_equal(
                getattr(model, attribute), getattr(fresh.model, attribute)
            )
    # the same observation gives the same action: nothing of the perturbation reached them
    actions = [policy.predict(observation, deterministic=True)[0] for policy in policies]
    np.testing.assert_array_equal(actions[0], actions[1])


def test_same_seed_same_randomised_episode_and_the_same_task_as_nominal():
    ranges = {
        "payload_mass": (0.0, 5.0),
        "torque_gain": (0.8, 1.2),
        "action_delay": (0, 2),
        "q_noise_std": (0.0, 0.01),
        "link_mass_scale": (0.8, 1.2),
    }

    def episode(randomize):
        env = gym.make("ArmReach-v0", control_mode="joint_delta", randomize=randomize)
        rng = np.random.default_rng(7)
        observations, perturbations = [], []
        for seed in (11, None, None):
            observation, _ = env.reset(seed=seed)
            perturbations.append(env.unwrapped.episode_perturbation)
            observations.append(observation["desired_goal"].copy())
            for _ in range(5):
                observation, *_ = env.step(rng.uniform(-1, 1, 7).astype(np.float32))
                observations.append(observation["observation"].copy())
        return np.concatenate(observations), perturbations

    first, drawn = episode(ranges)
    again, drawn_again = episode(ranges)
    np.testing.assert_array_equal(first, again)
    assert drawn == drawn_again
    assert drawn[0] != drawn[1]  # a new draw per episode
    assert 0.0 <= drawn[0].payload_mass <= 5.0 and drawn[0].action_delay in (0, 1, 2)
    # the targets are those of the nominal world for the same seed
    nominal = gym.make("ArmReach-v0", control_mode="joint_delta")
    randomised = gym.make("ArmReach-v0", control_mode="joint_delta", randomize=ranges)
    for seed in range(5):
        a, _ = nominal.reset(seed=seed)
        b, _ = randomised.reset(seed=seed)
        np.testing.assert_array_equal(a["desired_goal"], b["desired_goal"])


def test_the_track_references_are_those_of_the_nominal_world():
    # the reference's feasibility check runs on the nominal arm, never on the perturbed world
    ranges = {"link_mass_scale": (2.0, 4.0), "payload_mass": (10.0, 20.0)}
    nominal = gym.make("ArmTrack-v0", reference="joint")
    randomised = gym.make("ArmTrack-v0", reference="joint", randomize=ranges)
    heavy = gym.make("ArmTrack-v0", reference="joint")
    for seed in range(40):
        a, _ = nominal.reset(seed=seed)
        b, _ = randomised.reset(seed=seed)
        options = {"perturbation": {"link_mass_scale": 4.0, "payload_mass": 20.0}}
        c, _ = heavy.reset(seed=seed, options=options)
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)
    assert heavy.unwrapped.arm.model is not heavy.unwrapped.model


def test_a_surface_range_without_a_surface_is_refused_naming_randomize():
    with pytest.raises(ValueError, match=r"randomize: \['surface_offset'\]"):
        gym.make("ArmReach-v0", randomize={"surface_offset": (-0.01, 0.01)})


def test_reset_options_set_one_episode_and_the_next_goes_back():
    env = gym.make("ArmReach-v0", perturbation={"payload_mass": 1.0})
    env.reset(seed=0, options={"perturbation": {"payload_mass": 4.0}})
    payload = mujoco.mj_name2id(env.unwrapped.model, mujoco.mjtObj.mjOBJ_BODY, PAYLOAD_BODY)
    assert env.unwrapped.model.body_mass[payload] == 4.0
    env.reset()
    assert env.unwrapped.model.body_mass[payload] == 1.0
    with pytest.raises(ValueError, match="delay buffer"):
        env.reset(options={"perturbation": {"action_delay": 1}})


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"perturbation": {"payload_mass": -1.0}}, r"perturbation\['payload_mass'\] must be"),
        ({"perturbation": {"payload_mass": 1e9}}, r"payload_mass"),
        ({"perturbation": {"torque_gain": [1.0, 1.0]}}, r"7 numbers"),
        ({"perturbation": {"action_delay": 1.5}}, r"action_delay"),
        ({"perturbation": {"payload": 1.0}}, r"unknown perturbation field"),
        ({"perturbation": {"q_noise_std": float("nan")}}, r"q_noise_std"),
        ({"perturbation": [1, 2]}, r"perturbation must be a dict"),
        ({"randomize": {"payload_mass": (5.0, 1.0)}}, r"low <= high"),
        ({"randomize": {"action_delay": (0.0, 1.5)}}, r"integers"),
        ({"randomize": {"payload_mass": 3.0}}, r"range"),
        ({"randomize": {"gain": (0, 1)}}, r"unknown randomize field"),
    ],
)
def test_bad_perturbations_give_clear_errors(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        gym.make("ArmReach-v0", **kwargs)


def test_the_vector_env_plays_the_perturbed_episodes_of_single_envs():
    kwargs = {
        "control_mode": "joint_delta",
        "randomize": {"payload_mass": (0.0, 5.0), "action_delay": (0, 2), "q_noise_std": (0, 0.02)},
    }
    vector = ArmVectorEnv(arm_envs.env.ArmReachEnv, 3, max_episode_steps=20, **kwargs)
    singles = [gym.make("ArmReach-v0", max_episode_steps=20, **kwargs) for _ in range(3)]
    observations, _ = vector.reset(seed=5)
    rng = np.random.default_rng(0)
    single_obs = [env.reset(seed=5 + i)[0] for i, env in enumerate(singles)]
    for step in range(45):
        actions = rng.uniform(-1, 1, (3, 7)).astype(np.float32)
        observations, rewards, _terminated, _truncated, _ = vector.step(actions)
        for i, env in enumerate(singles):
            if step in (20, 41):  # NEXT_STEP autoreset: this step reset sub-env i
                single_obs[i] = env.reset()[0]
            else:
                single_obs[i], reward, *_ = env.step(actions[i])
                assert rewards[i] == reward
            np.testing.assert_array_equal(
                observations["observation"][i], single_obs[i]["observation"]
            )


def test_a_saved_state_restores_the_perturbed_episode():
    env = gym.make(
        "ArmReach-v0",
        control_mode="joint_delta",
        randomize={"payload_mass": (0.0, 5.0), "action_delay": (0, 2), "q_noise_std": (0, 0.02)},
    )
    env.reset(seed=2)
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (10, 7)).astype(np.float32)
    for action in actions[:3]:
        env.step(action)
    saved = env.unwrapped.get_state()
    first = [env.step(action)[0]["observation"].copy() for action in actions[3:]]
    env.reset()  # another episode (another draw) in between
    env.unwrapped.set_state(saved)
    again = [env.step(action)[0]["observation"].copy() for action in actions[3:]]
    np.testing.assert_array_equal(np.array(first), np.array(again))
