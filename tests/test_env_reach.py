"""ArmReach-v0: physics sanity, reset options, goal-conditioned API, determinism, bad input."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence

import arm_envs  # noqa: F401  (registers the ids)
from arm_envs.robot import HOME_QPOS

MODES = ["torque", "torque_gravcomp", "joint_position", "joint_delta", "ee_delta"]


def make(**kwargs) -> gym.Env:
    return gym.make("ArmReach-v0", **kwargs)


def rollout(env: gym.Env, seed: int, steps: int = 30) -> list:
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    trace = [obs]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        trace.append((obs, reward, terminated, truncated, info))
    return trace


def test_registered_ids_and_module_prefix():
    env = gym.make("arm_envs:ArmReach-v0")
    assert env.spec.max_episode_steps == 150
    assert env.unwrapped.dt == pytest.approx(0.02)
    assert env.unwrapped.metadata["render_fps"] == 50


def test_public_attributes():
    env = make().unwrapped
    assert env.model.nu == 7
    assert env.data.qpos.shape == (7,)
    assert env.arm.data is not env.data  # the arm has its own MjData
    np.testing.assert_allclose(env.arm.torque_limits, [320, 320, 176, 176, 110, 40, 40])


@pytest.mark.parametrize("mode", MODES)
def test_same_seed_same_episode(mode):
    first = rollout(make(control_mode=mode), seed=7)
    second = rollout(make(control_mode=mode), seed=7)
    for a, b in zip(first[1:], second[1:], strict=True):
        for key in a[0]:
            np.testing.assert_array_equal(a[0][key], b[0][key])
        assert a[1] == b[1]
    other = rollout(make(control_mode=mode), seed=8)
    assert not np.array_equal(other[0]["desired_goal"], first[0]["desired_goal"])


def test_initial_state_randomised_around_home():
    env = make()
    starts = np.array([env.reset(seed=s)[0]["observation"][:7] for s in range(20)])
    assert np.all(np.abs(starts - HOME_QPOS) <= 0.1 + 1e-12)
    assert starts.std(axis=0).min() > 0.02


def test_targets_reachable_above_floor():
    env = make()
    targets = np.array([env.reset(seed=s)[0]["desired_goal"] for s in range(200)])
    assert targets[:, 2].min() >= 0.1
    assert np.hypot(targets[:, 0], targets[:, 1]).min() >= 0.3
    workspace = env.unwrapped.task.workspace
    assert all(workspace.unreachable(target) is None for target in targets)
    assert targets.std(axis=0).min() > 0.2  # spread over the workspace


def test_reset_options_honoured():
    env = make()
    qpos = np.array([0.1, 0.5, 0.0, -1.0, 0.0, 0.5, 0.0])
    target = np.array([0.5, 0.2, 0.4])
    obs, info = env.reset(seed=0, options={"qpos": qpos, "target": target})
    np.testing.assert_array_equal(obs["observation"][:7], qpos)
    np.testing.assert_array_equal(obs["observation"][7:14], 0.0)
    np.testing.assert_array_equal(obs["desired_goal"], target)
    position, _ = env.unwrapped.arm.fk(qpos)
    np.testing.assert_allclose(obs["achieved_goal"], position, atol=1e-12)
    assert info["distance"] == pytest.approx(np.linalg.norm(position - target))
    # the marker shows the target
    np.testing.assert_array_equal(env.unwrapped.data.mocap_pos[0], target)


def test_gravity_compensation_holds_the_arm_still():
    """Torque mode, action = g(q0) / torque_limits: the arm stays where it is (2 s)."""
    env = make(control_mode="torque")
    arm = env.unwrapped.arm
    rng = np.random.default_rng(0)
    drifts = []
    for _ in range(10):
        while True:  # a configuration clear of the floor
            q0 = rng.uniform(arm.joint_limits[:, 0], arm.joint_limits[:, 1]) * 0.8
            if all(env.unwrapped.arm.fk(q0)[0][2] > 0.2 for _ in [0]):
                break
        env.reset(seed=0, options={"qpos": q0, "target": [0.5, 0.0, 0.5]})
        if env.unwrapped.data.ncon:
            continue
        action = arm.gravity(q0) / arm.torque_limits
        for _ in range(100):
            obs, *_ = env.step(action)
        drifts.append(np.abs(obs["observation"][:7] - q0).max())
    assert len(drifts) >= 5
    assert max(drifts) < 1e-6  # measured 0.0 rad over 20 configurations: exact


def test_without_compensation_the_arm_falls():
    env = make(control_mode="torque")
    q0 = HOME_QPOS.copy()
    env.reset(seed=0, options={"qpos": q0})
    for _ in range(25):
        obs, *_ = env.step(np.zeros(7))
    assert np.abs(obs["observation"][:7] - q0).max() > 0.05


def test_gravity_compensated_torque_mode_adds_the_gravity_torque():
    """torque_gravcomp: the actuators' torque is the action's torque plus the gravity torque
    (computed here by the arm's own model, a separate MjData), clipped to the torque limits; a
    zero action holds the arm still."""
    env = make(control_mode="torque_gravcomp")
    arm = env.unwrapped.arm
    limits = arm.torque_limits
    obs, _ = env.reset(seed=0, options={"qpos": HOME_QPOS})
    gravity = arm.gravity(HOME_QPOS)
    action = np.array([0.1, -0.05, 0.0, 0.0, 0.0, 0.0, 1.0])
    env.step(action)
    # After one step the arm has barely moved: compare with gravity at the measured q.
    q = env.unwrapped.data.qpos[:7].copy()
    expected = np.clip(action * limits + arm.gravity(q), -limits, limits)
    np.testing.assert_allclose(env.unwrapped.data.qfrc_actuator[:7], expected, atol=1e-6)
    assert env.unwrapped.data.qfrc_actuator[6] == limits[6]  # +1 plus gravity: clipped
    assert np.abs(gravity[1]) > 10  # the compensation is not trivially zero here
    env.reset(seed=0, options={"qpos": HOME_QPOS})
    for _ in range(100):
        obs, *_ = env.step(np.zeros(7))
    assert np.abs(obs["observation"][:7] - HOME_QPOS).max() < 1e-6


def test_joint_delta_mode_steps_the_servo_targets():
    """joint_delta: each step moves the servo targets by action * joint_max_step, held within
    max_lag (0.3 rad) of the measured configuration, so a blocked command does not wind up."""
    env = make(control_mode="joint_delta", joint_max_step=0.04)
    obs, _ = env.reset(seed=3)
    q0 = obs["observation"][:7].copy()
    action = np.zeros(7)
    action[0], action[3] = 1.0, -0.5
    for step in range(1, 6):
        env.step(action)
        np.testing.assert_allclose(
            env.unwrapped.data.ctrl[:7], q0 + step * 0.04 * action, atol=1e-12
        )
    for _ in range(60):  # the arm follows the moving target
        obs, *_ = env.step(np.zeros(7))
    np.testing.assert_allclose(obs["observation"][:7], q0 + 5 * 0.04 * action, atol=2e-3)
    # A step beyond max_lag (0.3 rad) of the measured configuration: the target is held there.
    fast = make(control_mode="joint_delta", joint_max_step=1.0)
    obs, _ = fast.reset(seed=3)
    q = obs["observation"][:7].copy()
    fast.step(np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, -1.0]))
    ctrl = fast.unwrapped.data.ctrl[:7]
    assert ctrl[3] == q[3] + 0.3 and ctrl[6] == q[6] - 0.3
    np.testing.assert_array_equal(ctrl[[0, 1, 2, 4, 5]], q[[0, 1, 2, 4, 5]])
    for value in (0.0, 1.5, True, "0.1"):
        with pytest.raises(ValueError, match=r"joint_max_step must be a number in \(0, 1\] rad"):
            make(control_mode="joint_delta", joint_max_step=value)


@pytest.mark.parametrize("mode", ["joint_position", "joint_delta", "ee_delta"])
def test_position_modes_hold_still_with_zero_command(mode):
    env = make(control_mode=mode)
    obs, _ = env.reset(seed=3)
    q0 = obs["observation"][:7].copy()
    if mode == "joint_position":
        action = env.unwrapped.control.action_for(q0)
    else:  # the delta modes: the zero step
        action = np.zeros(env.action_space.shape)
    for _ in range(50):
        obs, *_ = env.step(action)
    assert np.abs(obs["observation"][:7] - q0).max() < 1e-3


def test_joint_position_mode_tracks_target():
    env = make(control_mode="joint_position")
    env.reset(seed=0)
    target = np.array([0.3, 0.6, -0.2, -1.2, 0.3, 0.8, 0.2])
    for _ in range(100):
        obs, *_ = env.step(env.unwrapped.control.action_for(target))
    assert np.abs(obs["observation"][:7] - target).max() < 0.01


def test_ee_delta_mode_moves_the_end_effector():
    env = make(control_mode="ee_delta")
    obs, _ = env.reset(seed=0, options={"qpos": HOME_QPOS})
    start = obs["achieved_goal"].copy()
    for _ in range(10):  # +y at full speed, 2 cm per step
        obs, *_ = env.step(np.array([0.0, 1.0, 0.0]))
    for _ in range(25):  # settle
        obs, *_ = env.step(np.zeros(3))
    moved = obs["achieved_goal"] - start
    assert moved[1] == pytest.approx(0.2, abs=0.01)
    assert np.abs(moved[[0, 2]]).max() < 0.01


def test_goal_conditioned_reward_matches_step():
    for reward_type in ("dense", "sparse"):
        env = make(reward_type=reward_type, distance_threshold=0.05, ctrl_cost_weight=0.01)
        obs, _ = env.reset(seed=1)
        achieved, desired, rewards, infos = [], [], [], []
        for _ in range(10):
            obs, reward, _, _, info = env.step(env.action_space.sample())
            achieved.append(obs["achieved_goal"])
            desired.append(obs["desired_goal"])
            rewards.append(reward)
            infos.append(info)
        batched = env.unwrapped.compute_reward(
            np.array(achieved), np.array(desired), np.array(infos)
        )
        np.testing.assert_allclose(batched, rewards, atol=1e-12)
        assert env.unwrapped.compute_reward(achieved[0], desired[0], infos[0]) == pytest.approx(
            rewards[0]
        )
        for info, reward in zip(infos, rewards, strict=True):
            expected = info["reward_distance"] + 0.01 * info["reward_ctrl"]
            assert reward == pytest.approx(expected)


def test_success_flag():
    env = make()
    qpos = HOME_QPOS.copy()
    position, _ = env.unwrapped.arm.fk(qpos)
    _, info = env.reset(seed=0, options={"qpos": qpos, "target": position + np.array([0, 0, 0.01])})
    assert info["is_success"]
    _, info = env.reset(seed=0, options={"qpos": qpos, "target": position + np.array([0, 0, 0.2])})
    assert not info["is_success"]


def test_observations_are_fresh_copies():
    env = make()
    obs, _ = env.reset(seed=0)
    first = {k: v.copy() for k, v in obs.items()}
    env.step(env.action_space.sample())
    for key in obs:
        np.testing.assert_array_equal(obs[key], first[key])


def test_divergence_truncates_and_reset_is_clean():
    env = make()
    env.reset(seed=0)
    # beyond MuJoCo's bounds on purpose
    env.unwrapped.set_state(env.unwrapped.data.qpos, np.full(7, 1e12))
    obs, reward, terminated, truncated, info = env.step(np.zeros(7))
    assert truncated and not terminated
    assert info["diverged"]
    assert "BADQVEL" in info["divergence"] or "BADQACC" in info["divergence"]
    assert np.all(np.isfinite(obs["observation"])) and np.isfinite(reward)
    with pytest.raises(gym.error.ResetNeeded):
        env.unwrapped.step(np.zeros(7))
    obs, info = env.reset(seed=0)
    obs, _, _, truncated, info = env.step(np.zeros(7))
    assert not truncated and "diverged" not in info


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize(
    ("action", "error", "message"),
    [
        (np.full(7, np.nan), ValueError, "action must be finite"),
        (np.array([0, 0, 0, np.inf, 0, 0, 0]), ValueError, "action must be finite"),
        (np.zeros(6), ValueError, r"action must have shape \(7,\).*got shape \(6,\)"),
        (np.zeros((1, 7)), ValueError, r"got shape \(1, 7\)"),
        ("push", TypeError, "action must be real numbers"),
        (np.array([1j] * 7), TypeError, "action must be real numbers"),
        ([10**400] * 7, TypeError, "action must be real numbers"),
    ],
)
def test_bad_action(action, error, message):
    env = make()
    env.reset(seed=0)
    with pytest.raises(error, match=message):
        env.unwrapped.step(action)


def test_out_of_range_action_is_clipped():
    env = make()
    env.reset(seed=0)
    env.unwrapped.step(np.full(7, 5.0))
    np.testing.assert_allclose(env.unwrapped.data.ctrl, env.unwrapped.arm.torque_limits)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"control_mode": "velocity"}, r"unknown control_mode 'velocity'; valid: \['torque'"),
        ({"reward_type": "shaped"}, r"unknown reward_type 'shaped'; valid: \['dense', 'sparse'\]"),
        ({"distance_threshold": -1.0}, "distance_threshold must be a positive number"),
        ({"frame_skip": 0}, r"frame_skip must be an int in \[1, 10000\]"),
        ({"frame_skip": 2**40}, r"frame_skip must be an int in \[1, 10000\]"),
        (
            {"default_camera_config": {"zoom": 2}},
            r"unknown default_camera_config key\(s\) \[.zoom.\]",
        ),
        ({"render_mode": "ascii"}, "unknown render_mode 'ascii'"),
        ({"control_mode": "joint_position", "kp": [1, 2]}, r"kp must be a number or 7 numbers"),
        ({"control_mode": "joint_position", "kd": -1.0}, "kd must be finite and non-negative"),
        ({"control_mode": "torque", "kp": 100.0}, "kp and kd apply to the position modes"),
        ({"camera_name": "nope"}, r"camera 'nope' not found; available: \['front', 'side'\]"),
        ({"ee_site": "gripper"}, r"site 'gripper' not found; available: \['ee', 'flange'\]"),
        ({"xml_file": "missing.xml"}, "xml_file not found: missing"),
    ],
)
def test_bad_kwargs(kwargs, message):
    with (
        pytest.raises(ValueError, match=message)
        if "xml_file" not in kwargs
        else pytest.raises(FileNotFoundError, match=message)
    ):
        make(**kwargs)


def test_unknown_kwarg_is_a_type_error():
    with pytest.raises(TypeError, match="distance_treshold"):
        make(distance_treshold=0.1)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"target": [0.5, 0.0]}, r"options\['target'\] must have shape \(3,\)"),
        ({"target": [0.5, np.nan, 0.3]}, r"options\['target'\] must be finite"),
        ({"target": [3.0, 0.0, 0.5]}, r"options\['target'\] .* is out of reach"),
        ({"target": [0.5, 0.0, -0.2]}, "below the floor"),
        ({"target": [0.05, 0.0, 0.1]}, "inside the base"),
        ({"target": [0.0, 0.25, 0.4]}, "inside the workspace's inner hollow"),
        ({"target": [1.5, 0.0, 0.4]}, "beyond the arm's reach"),
        ({"qpos": np.zeros(6)}, r"options\['qpos'\] must have shape \(7,\)"),
        ({"qpos": [0, 0, 0, np.inf, 0, 0, 0]}, r"options\['qpos'\] must be finite"),
        ({"qpos": [0, 3.0, 0, 0, 0, 0, 0]}, "within the joint limits"),
        (
            {"goal": [0.5, 0, 0.5]},
            r"unknown reset option\(s\) \['goal'\]; valid: \['target', 'qpos'\]",
        ),
    ],
)
def test_bad_reset_options(options, message):
    with pytest.raises(ValueError, match=message):
        make().reset(seed=0, options=options)


def test_step_before_reset():
    with pytest.raises(gym.error.ResetNeeded):
        make().unwrapped.step(np.zeros(7))


def test_absurd_servo_gains_diverge_and_are_caught(tmp_path):
    """A model without torque limits, a long step and absurd PD gains blow up on purpose: the
    episode ends as truncated with the reason, observations stay finite, reset is clean."""
    import re

    from arm_envs.robot import ASSETS

    arm_xml = re.sub(r' actuatorfrcrange="[^"]*"', "", (ASSETS / "iiwa14.xml").read_text())
    (tmp_path / "iiwa14.xml").write_text(arm_xml.replace('timestep="0.002"', 'timestep="0.01"'))
    (tmp_path / "scene.xml").write_text((ASSETS / "scene.xml").read_text())
    env = make(xml_file=str(tmp_path / "scene.xml"), control_mode="joint_position", kp=1e7, kd=0.0)
    env.reset(seed=0)
    for _ in range(20):
        obs, reward, _, truncated, info = env.step(np.ones(7))
        if truncated:
            break
    assert truncated and info["diverged"] and "BADQACC" in info["divergence"]
    assert np.all(np.isfinite(obs["observation"])) and np.isfinite(reward)
    obs, info = env.reset(seed=1)
    np.testing.assert_array_equal(obs["observation"][7:14], 0.0)
    assert np.all(np.isfinite(obs["observation"]))


def test_set_state_then_step_equals_a_reset_to_that_state():
    """set_state leaves the env as a reset to the same state would (the next steps bit for bit
    equal), whatever the state the step-splitting physics had computed before."""
    q = np.array([0.3, 0.8, -0.2, -1.1, 0.4, 0.9, 0.1])
    target = [0.5, 0.1, 0.4]
    reset_there = make().unwrapped
    reset_there.reset(seed=0, options={"qpos": q, "target": target})
    moved_there = make().unwrapped
    moved_there.reset(seed=0, options={"target": target})
    moved_there.step(np.full(7, 0.5))  # some motion first: its computed stages go stale
    moved_there.set_state(q, np.zeros(7))  # (its clock goes on: reach does not read it)
    rng = np.random.default_rng(0)
    for _ in range(5):
        action = rng.uniform(-1, 1, size=7)
        expected = reset_there.step(action)
        got = moved_there.step(action)
        assert data_equivalence(got[:4], expected[:4], exact=True)


@pytest.mark.parametrize(
    ("qpos", "qvel", "match"),
    [
        (np.zeros(6), np.zeros(7), r"qpos must have shape \(7,\), got shape \(6,\)"),
        (np.zeros(7), np.zeros((7, 1)), r"qvel must have shape \(7,\)"),
        (np.full(7, np.nan), np.zeros(7), "qpos must be finite"),
        (np.zeros(7), ["a"] * 7, "qvel must be real numbers"),
    ],
)
def test_set_state_rejects_bad_input(qpos, qvel, match):
    env = make().unwrapped
    with pytest.raises(gym.error.ResetNeeded):
        env.set_state(np.zeros(7), np.zeros(7))
    env.reset(seed=0)
    before = env.data.qpos.copy()
    with pytest.raises((TypeError, ValueError), match=match):
        env.set_state(qpos, qvel)
    np.testing.assert_array_equal(env.data.qpos, before)  # nothing written


@pytest.mark.parametrize("action", [np.full(7, 1e30, np.float32), np.full(7, 1e300)])
def test_huge_finite_actions_are_clipped_without_numpy_warnings(action):
    """Finite actions of any size are clipped to [-1, 1] like any other, silently: the quick
    finiteness test must not overflow into a RuntimeWarning."""
    clipped, huge = make().unwrapped, make().unwrapped
    clipped.reset(seed=0)
    huge.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = huge.step(action)
    expected = clipped.step(np.ones(7))
    assert data_equivalence(got[:4], expected[:4], exact=True)


@pytest.mark.parametrize("method", ["pickle", "deepcopy"])
def test_the_measured_state_is_read_from_the_envs_own_data(method: str) -> None:
    """The env gathers q, dq and the ee position out of its MjData in one read
    (`arm_envs.env.StateReader`); a copied env must read its own data, not the original's."""
    import copy
    import pickle

    original = gym.make("ArmReach-v0").unwrapped
    original.reset(seed=0)
    duplicate = (
        pickle.loads(pickle.dumps(original)) if method == "pickle" else copy.deepcopy(original)
    )
    action = np.full(7, 0.3, dtype=np.float32)
    for _ in range(3):
        observation = duplicate.step(action)[0]["observation"]
    data = duplicate.data
    expected = np.concatenate((data.qpos, data.qvel, data.site_xpos[duplicate._site_id]))
    np.testing.assert_array_equal(observation[:17], expected)
    assert not np.array_equal(original.data.qpos, data.qpos)  # the original has not moved
