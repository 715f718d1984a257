"""The limits' judgement: joint range, joint speed and torque saturation judged at every substep,
and the safety stop, against an independent substep-by-substep replay."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import arm_envs
from arm_envs.limits import LIMIT_KEYS, ArmLimits, judge


def replay_speed_ratios(env: gym.Env, action: np.ndarray) -> np.ndarray:
    """max |dq_i| / limit_i over the joints, after each substep of one step of `action` from
    the env's current state, from plain mj_steps on a copy of its data (not the env's split
    physics)."""
    unwrapped = env.unwrapped
    model, data = unwrapped.model, mujoco.MjData(unwrapped.model)
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(model, full))
    mujoco.mj_getState(model, unwrapped.data, state, full)
    mujoco.mj_setState(model, data, state, full)
    data.ctrl[:] = np.clip(action, -1, 1) * unwrapped.arm.torque_limits
    ratios = []
    for _ in range(unwrapped.frame_skip):
        mujoco.mj_step(model, data)
        ratios.append(np.max(np.abs(data.qvel) / unwrapped.arm.velocity_limits))
    return np.array(ratios)


def test_every_step_reports_the_limits():
    for env_id in arm_envs.ENV_IDS:
        env = gym.make(env_id)
        env.reset(seed=0)
        info = env.step(np.zeros(env.action_space.shape))[4]
        assert set(LIMIT_KEYS) <= set(info), env_id
        assert "safety_stop" not in info


def test_peak_joint_speed_is_the_largest_over_every_substep():
    """Full torque on the wrist: the speed ratio the env reports is the largest of every
    substep's, equal to an independent replay's, and beyond the limit."""
    env = gym.make("ArmReach-v0")
    env.reset(seed=0)
    action = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    for _ in range(3):
        expected = replay_speed_ratios(env, action)
        info = env.step(action)[4]
        assert info["peak_joint_speed_ratio"] == pytest.approx(expected.max(), rel=1e-12)
    assert info["joint_velocity_violation"] and info["peak_joint_speed_ratio"] > 1.0
    assert info["torque_saturation"]  # the action asks for the full torque of joint 5


def test_a_speed_reached_inside_a_step_and_gone_by_its_end_counts():
    """Joint 7 at full torque runs into its stop: in the step it hits, its speed peaks inside
    the step and is lower at the end. The env's peak is the replay's in-step peak, above what
    the final state alone shows."""
    env = gym.make("ArmReach-v0", init_qpos_noise=0.0)
    env.reset(seed=0)
    unwrapped = env.unwrapped
    action = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    for _ in range(20):
        replayed = replay_speed_ratios(env, action)
        info = env.step(action)[4]
        assert info["peak_joint_speed_ratio"] == pytest.approx(replayed.max(), rel=1e-12)
        final = np.max(np.abs(unwrapped.data.qvel) / unwrapped.arm.velocity_limits)
        if replayed.max() > final + 0.5:
            break
    else:
        pytest.fail("joint 7 never slowed within a step")
    assert info["peak_joint_speed_ratio"] > final + 0.5


def test_gentle_actions_violate_nothing():
    env = gym.make("ArmReach-v0")
    env.reset(seed=0)
    for _ in range(20):
        info = env.step(np.zeros(7))[4]  # the arm sags under gravity, slowly at first
    assert not info["torque_saturation"] and not info["joint_limit_violation"]
    assert info["peak_joint_speed_ratio"] > 0.0


def test_a_joint_driven_into_its_stop_violates_its_range():
    env = gym.make("ArmReach-v0")
    env.reset(seed=0)
    seen = False
    for _ in range(60):
        info = env.step(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3]))[4]  # joint 7 to its stop
        seen |= info["joint_limit_violation"]
    q7 = env.unwrapped.data.qpos[6]
    assert seen and q7 > env.unwrapped.arm.joint_limits[6, 1] - 1e-3


def test_safety_stop_ends_the_episode_naming_the_joint_and_the_limit():
    env = gym.make("ArmReach-v0", safety_stop=True)
    env.reset(seed=0)
    *_, terminated, truncated, info = env.step(np.array([0, 0, 0, 0, 1.0, 0, 0]))
    assert terminated and not truncated
    assert info["safety_stop"].startswith("joint5 velocity")
    assert "2.2689 rad/s" in info["safety_stop"]  # joint 5's limit
    # without it, the same step goes on
    env = gym.make("ArmReach-v0")
    env.reset(seed=0)
    *_, terminated, _, info = env.step(np.array([0, 0, 0, 0, 1.0, 0, 0]))
    assert not terminated and info["joint_velocity_violation"] and "safety_stop" not in info


def test_safety_stop_must_be_a_bool():
    with pytest.raises(TypeError, match="safety_stop must be True or False, got 'yes'"):
        gym.make("ArmReach-v0", safety_stop="yes")


def test_a_batch_of_arms_is_judged_as_each_arm_alone():
    """`judge` over a batch of arms' records (each against its own limits, one arm's narrowed)
    gives every arm the report it gets judged alone: the same numbers and messages."""
    envs = [gym.make("ArmReach-v0").unwrapped for _ in range(4)]
    narrowed = envs[2]
    narrowed.arm.joint_limits[:] *= 0.3  # in place: its monitor judges against these too
    rng = np.random.default_rng(2)
    for i, env in enumerate(envs):
        env.reset(seed=i)
    reports = 0
    for t in range(30):
        states, forces, expected = [], [], []
        for env in envs:
            action = rng.choice([-1.0, 0.0, 1.0], size=7) if t % 3 == 0 else rng.uniform(-1, 1, 7)
            applied = env.begin_step(action)
            records = env.physics.step((env.model,), (env.data,))
            states.append(records.state[0].copy())
            forces.append(records.qfrc_actuator[0].copy())
            alone = judge(records.state, records.qfrc_actuator, ArmLimits.of(env.model, env.arm))
            expected.append(alone.report(0, float(env.data.time)))
            env.end_step(applied, records)
        limits = ArmLimits.stack([env.limits for env in envs])
        verdicts = judge(np.stack(states), np.stack(forces), limits)
        for k, env in enumerate(envs):
            got = verdicts.report(k, float(env.data.time))
            assert got == expected[k], (t, k)
            reports += got[1] is not None
    assert reports > 10  # violations (and their messages) among them
