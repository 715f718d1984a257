"""Torque saturation: judged on the joint torque the drives deliver (`qfrc_actuator`, MuJoCo's
gravity compensation through the actuators and the `actuatorfrcrange` clip included) at every
substep, against an independent substep-by-substep replay with plain `mj_step`s; the single env,
the vector env and the fallback path (an arm stepping on its own data) agree."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import arm_envs  # noqa: F401
from arm_envs.robot import HOME_QPOS
from arm_envs.vector import ArmVectorEnv

#: MuJoCo's joint torque limits of the bundled iiwa (`actuatorfrcrange`), N m: joint 2 320,
#: joint 4 176.
JOINT2, JOINT4 = 1, 3


def joint_torque_limits(model: mujoco.MjModel) -> np.ndarray:
    """Each joint's torque limit straight from the model's `actuatorfrcrange` (not `Arm`)."""
    assert model.jnt_actfrclimited.all()
    return np.abs(model.jnt_actfrcrange).max(axis=1)


def replay(env, action: np.ndarray) -> tuple[bool, np.ndarray, np.ndarray]:
    """Step `env` (unwrapped) with `action`, and replay the same step with plain mj_steps on a
    copy of the data it started from. Returns the env's `torque_saturation` and, per substep of
    the replay, `qfrc_actuator` and `actuator_force` (substeps, 7)."""
    model = env.model
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    start = np.empty(mujoco.mj_stateSize(model, full))
    mujoco.mj_getState(model, env.data, start, full)
    *_, info = env.step(action)
    copy = mujoco.MjData(model)
    mujoco.mj_setState(model, copy, start, full)
    copy.ctrl[:] = env.data.ctrl  # the step's controls (a step leaves them as it set them)
    copy.xfrc_applied[:] = env.data.xfrc_applied
    delivered, output = [], []
    for _ in range(env.frame_skip):
        mujoco.mj_step(model, copy)
        delivered.append(copy.qfrc_actuator.copy())
        output.append(copy.actuator_force.copy())
    np.testing.assert_array_equal(copy.qpos, env.data.qpos)  # the very step the env took
    np.testing.assert_array_equal(copy.qvel, env.data.qvel)
    return info["torque_saturation"], np.array(delivered), np.array(output)


def at_limit(torques: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """Per substep and joint: |tau| at the limit (MuJoCo clips it there exactly)."""
    return np.abs(torques) >= limits * (1.0 - 1e-9)


def home_env(mode: str, env_id: str = "ArmReach-v0"):
    env = gym.make(env_id, control_mode=mode).unwrapped
    env.reset(seed=0, options={"qpos": HOME_QPOS})
    return env


# ----------------------------------------------------------------- the reviewer's cases
def test_gravcomp_full_command_on_joint_2_held_against_gravity_is_not_saturated():
    """torque_gravcomp at home: action 1.0 on joint 2 commands 320 N m, but the compensation
    (negative there) is added before the clip, so less than 320 N m is delivered: no saturation
    (judged on actuator_force, this was a false alarm)."""
    env = home_env("torque_gravcomp")
    limits = joint_torque_limits(env.model)
    action = np.zeros(7)
    action[JOINT2] = 1.0
    flag, delivered, output = replay(env, action)
    assert np.all(output[:, JOINT2] == limits[JOINT2])  # the actuator's own output: at 320
    assert np.all(delivered[:, JOINT2] < limits[JOINT2] - 40.0)  # gravity: ~55 N m less
    assert not at_limit(delivered, limits).any()
    assert flag is False


def test_gravcomp_command_under_the_limit_plus_gravity_reaches_it_on_joint_4():
    """torque_gravcomp at home: action 0.95 on joint 4 commands 167.2 N m, the compensation
    adds ~17 N m and the sum is clipped at 176 N m: saturated (missed on actuator_force)."""
    env = home_env("torque_gravcomp")
    limits = joint_torque_limits(env.model)
    action = np.zeros(7)
    action[JOINT4] = 0.95
    flag, delivered, output = replay(env, action)
    assert np.all(output[:, JOINT4] < limits[JOINT4] - 5.0)  # 167.2 commanded
    assert at_limit(delivered, limits)[:, JOINT4].any()  # 176 delivered
    assert flag is True


def test_servo_pd_output_beyond_the_limit_is_judged_after_gravity_and_the_clip():
    """joint_position at home: the PD force of an offset target is the actuator's output,
    unclipped. Joint 2: kp * error = 330 N m (> 320) minus gravity is delivered below the
    limit: no saturation. Joint 4: kp * error = 165 N m (< 176) plus gravity reaches it."""
    env = home_env("joint_position")
    limits = joint_torque_limits(env.model)
    kp = env.control.kp
    for joint, pd, saturates in ((JOINT2, 330.0, False), (JOINT4, 165.0, True)):
        env.reset(seed=0, options={"qpos": HOME_QPOS})
        target = HOME_QPOS.copy()
        target[joint] += pd / kp[joint]
        flag, delivered, output = replay(env, env.control.action_for(target))
        assert output[0, joint] == pytest.approx(pd)  # at rest: kp * error
        assert bool(output[0, joint] >= limits[joint]) is not saturates  # the old verdict
        assert bool(at_limit(delivered, limits)[:, joint].any()) is saturates
        assert (
            bool(at_limit(delivered, limits).any()) is saturates
        )  # (no other joint near its limit)
        assert flag is saturates


# ------------------------------------------------------------- random steps, every mode
@pytest.mark.parametrize("mode", ["torque", "torque_gravcomp", "joint_position"])
def test_the_flag_is_qfrc_actuator_at_its_limit_at_some_substep(mode):
    """Random steps (many near the limits): the env's flag equals |qfrc_actuator| at its limit
    at some substep of the replay, with both verdicts among the steps."""
    env = gym.make("ArmReach-v0", control_mode=mode).unwrapped
    limits = joint_torque_limits(env.model)
    rng = np.random.default_rng(3)
    env.reset(seed=1, options={"qpos": HOME_QPOS})
    flags = []
    for t in range(60):
        if t % 20 == 0:
            env.reset(seed=t)
        if t % 10 >= 4:  # gentle steps (the servo: its target where the arm is)
            hold = env.control.action_for(env.data.qpos) if mode == "joint_position" else 0.0
            action = np.clip(hold + rng.uniform(-0.02, 0.02, 7), -1, 1)
        elif t % 2:
            action = rng.uniform(-1, 1, 7)
        else:
            action = rng.choice([-1.0, -0.9, 0.0, 0.9, 0.95, 1.0], size=7)
        flag, delivered, _ = replay(env, action)
        assert flag == bool(at_limit(delivered, limits).any()), t
        flags.append(flag)
    assert any(flags) and not all(flags)


# ---------------------------------------------------- vector env, fallback path
MODES = ["torque", "torque_gravcomp", "joint_position", "joint_delta", "ee_delta"]


@pytest.mark.parametrize("mode", MODES)
def test_vector_env_flags_equal_single_envs(mode):
    """The native vector env (its arms resident in the batch) flags the same steps as single
    envs stepped alike."""
    n = 3
    vec: ArmVectorEnv = gym.make_vec(
        "ArmReach-v0", num_envs=n, vectorization_mode="vector_entry_point", control_mode=mode
    )
    singles = [gym.make("ArmReach-v0", control_mode=mode).unwrapped for _ in range(n)]
    vec.reset(seed=7)
    for i, env in enumerate(singles):
        env.reset(seed=7 + i)
    rng = np.random.default_rng(5)
    shape = vec.single_action_space.shape
    seen = []
    for t in range(30):
        actions = rng.choice([-1.0, -0.5, 0.0, 0.95, 1.0], size=(n, *shape))
        if mode == "joint_position" and t >= 10:  # then held where the arms are
            actions = np.array([env.control.action_for(env.data.qpos) for env in singles])
        _, _, terminated, truncated, info = vec.step(actions)
        assert not (terminated | truncated).any()  # (no autoreset within the horizon)
        for i, env in enumerate(singles):
            single_info = env.step(actions[i])[-1]
            assert info["torque_saturation"][i] == single_info["torque_saturation"], (t, i)
            seen.append(single_info["torque_saturation"])
    vec.close()
    if mode in ("torque", "torque_gravcomp", "joint_position"):  # (the delta modes' steps are
        assert any(seen) and not all(seen)  # too small to saturate the drives)


@pytest.mark.parametrize("mode", ["torque", "torque_gravcomp", "joint_position"])
def test_the_fallback_records_what_the_batch_records(mode):
    """`StepPhysics`' fallback (plain mj_steps on the arm's own data, for an arm whose MuJoCo
    warnings rose in the rollout) records the same `qfrc_actuator` as the batch rollout."""
    env = home_env(mode)
    action = np.zeros(7)
    action[JOINT4] = 0.95 if mode != "joint_position" else 0.3
    applied = env.begin_step(action)
    model, data = env.model, env.data
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    start = np.empty(mujoco.mj_stateSize(model, full))
    mujoco.mj_getState(model, data, start, full)
    batch = env.physics.step((model,), (data,))
    in_batch = (batch.state.copy(), batch.qfrc_actuator.copy())
    mujoco.mj_setState(model, data, start, full)
    env.physics._step_own(model, data, batch, 0)
    np.testing.assert_array_equal(batch.state, in_batch[0])
    np.testing.assert_array_equal(batch.qfrc_actuator, in_batch[1])
    assert np.any(batch.qfrc_actuator != 0.0)
    env.physics.final_stages(model, data)
    env.end_step(applied, batch)
