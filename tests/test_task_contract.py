"""The task contract (`arm_envs.tasks.base`): one `evaluate` over a batch of arms, the same for
each arm alone; what a task declares it reads is what it gets."""

from __future__ import annotations

import copy

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import arm_envs  # noqa: F401
from arm_envs.control import CONTROL_MODES
from arm_envs.env import state_of

CASES = [
    ("ArmReach-v0", {}),
    ("ArmReach-v0", {"reward_type": "sparse", "ctrl_cost_weight": 0.1}),
    ("ArmTrack-v0", {"reference": "joint"}),
    ("ArmTrack-v0", {"reference": "task"}),
    ("ArmImpedance-v0", {}),
]


def stepped_envs(env_id: str, kwargs: dict, count: int) -> list:
    """`count` single envs of different seeds, a few steps into their episodes."""
    envs = []
    for seed in range(count):
        env = gym.make(env_id, **kwargs).unwrapped
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        for _ in range(5 + seed):
            env.step(rng.uniform(-0.2, 0.2, size=env.action_space.shape))
        envs.append(env)
    return envs


@pytest.mark.parametrize(("env_id", "kwargs"), CASES)
def test_a_batch_of_arms_is_evaluated_as_each_arm_alone(env_id, kwargs):
    """`evaluate` over three arms' stacked rows and states gives, row by row, bit for bit what
    each arm's evaluation alone gives (observation, reward, episode ends, every info column),
    and leaves the stacked rows as each arm's own are left: the vector env's one call per step
    scores every arm as its single env does."""
    envs = stepped_envs(env_id, kwargs, 3)
    task = envs[0].task
    rng = np.random.default_rng(7)
    actions = rng.uniform(-1, 1, size=(3, *envs[0].action_space.shape))
    nsensor = envs[0].model.nsensordata
    sensors = rng.uniform(0, 40, size=(3, envs[0].frame_skip, nsensor))
    layout = envs[0].layout
    alone = []
    for row, env in enumerate(envs):
        rows = copy.deepcopy(env.task.rows)
        state = state_of(
            env.measured.copy(),
            layout.nq,
            layout.nv,
            env.measured_time.copy(),
            task.reads_joint_torque,
        )
        evaluation = env.task.evaluate(rows, state, actions[row : row + 1], sensors[row : row + 1])
        alone.append((evaluation, rows))
    stacked_rows = envs[0].task.rows.stacked(3)
    for row, env in enumerate(envs):
        for name in stacked_rows.names:
            getattr(stacked_rows, name)[row] = getattr(env.task.rows, name)[0]
    measured = np.concatenate([env.measured for env in envs])
    times = np.concatenate([env.measured_time for env in envs])
    state = state_of(measured, layout.nq, layout.nv, times, task.reads_joint_torque)
    together = task.evaluate(stacked_rows, state, actions, sensors)
    for row, (evaluation, rows) in enumerate(alone):
        if isinstance(together.observation, dict):
            for key, value in together.observation.items():
                np.testing.assert_array_equal(value[row], evaluation.observation[key][0])
        else:
            np.testing.assert_array_equal(together.observation[row], evaluation.observation[0])
        for name in ("reward", "terminated", "truncated"):
            np.testing.assert_array_equal(
                getattr(together, name)[row], getattr(evaluation, name)[0], name
            )
        assert list(together.info) == list(evaluation.info)
        for key, column in together.info.items():
            np.testing.assert_array_equal(column[row], evaluation.info[key][0], key)
        for name in rows.names:
            np.testing.assert_array_equal(
                getattr(stacked_rows, name)[row], getattr(rows, name)[0], name
            )


@pytest.mark.parametrize(("env_id", "kwargs"), CASES)
def test_a_task_gets_the_joint_torques_it_declares_it_reads(env_id, kwargs):
    """`reads_joint_torque`: the measured state carries the actuators' joint torques at the
    step's final state, equal to MuJoCo's own `mj_forward` on a copy of that state; a task that
    does not declare it gets None."""
    env = stepped_envs(env_id, kwargs, 1)[0]
    state = env.state
    if not env.task.reads_joint_torque:
        assert state.joint_torque is None
        return
    check = mujoco.MjData(env.model)
    saved = np.empty(mujoco.mj_stateSize(env.model, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(env.model, env.data, saved, mujoco.mjtState.mjSTATE_INTEGRATION)
    mujoco.mj_setState(env.model, check, saved, mujoco.mjtState.mjSTATE_INTEGRATION)
    mujoco.mj_forward(env.model, check)
    np.testing.assert_array_equal(state.joint_torque[0], check.qfrc_actuator)
    np.testing.assert_array_equal(state.q[0], check.qpos)
    np.testing.assert_array_equal(state.ee_pos[0], check.site_xpos[env.arm.site_id])
    np.testing.assert_array_equal(state.ee_rot[0], check.site_xmat[env.arm.site_id].reshape(3, 3))


def test_control_modes_are_declared_by_the_task():
    """The control modes each env accepts are the task's declaration (data, not probing): the
    env refuses the others naming the valid ones."""
    for env_id, kwargs in CASES:
        env = gym.make(env_id, **kwargs).unwrapped
        for mode in CONTROL_MODES:
            if mode in env.task.control_modes:
                gym.make(env_id, control_mode=mode, **kwargs)
            else:
                with pytest.raises(ValueError, match="valid: "):
                    gym.make(env_id, control_mode=mode, **kwargs)
    assert gym.make("ArmTrack-v0", reference="joint").unwrapped.task.control_modes == (
        "torque",
        "torque_gravcomp",
        "joint_position",
        "joint_delta",
    )
