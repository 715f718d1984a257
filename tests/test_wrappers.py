"""JointSpeedPenalty: the shaped reward of training, in step and in compute_reward (HER)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import arm_envs  # noqa: F401  (registers the ids)
from baselines.rl.wrappers import JointSpeedPenalty


def test_step_reward_is_the_envs_minus_the_penalty_and_info_is_untouched():
    plain = gym.make("ArmReach-v0", control_mode="torque")
    shaped = JointSpeedPenalty(gym.make("ArmReach-v0", control_mode="torque"), weight=2.0)
    plain.reset(seed=1)
    shaped.reset(seed=1)
    rng = np.random.default_rng(0)
    penalised = 0
    for _ in range(40):  # full-scale random torques: the arm soon moves fast
        action = rng.uniform(-1, 1, 7).astype(np.float32)
        _, reward, *_, info = plain.step(action)
        _, shaped_reward, *_, shaped_info = shaped.step(action)
        ratio = info["peak_joint_speed_ratio"]
        penalty = 2.0 * max(0.0, ratio - 0.8)
        assert shaped_info == {**info, "reward_joint_speed_penalty": -penalty}
        assert shaped_reward == pytest.approx(reward - penalty, abs=1e-12)
        penalised += ratio > 0.8
    assert penalised > 0  # the test saw the penalty act


def test_compute_reward_keeps_the_penalty_for_hindsight_relabelling():
    env = JointSpeedPenalty(gym.make("ArmReach-v0", control_mode="torque"), weight=1.0)
    obs, _ = env.reset(seed=2)
    rng = np.random.default_rng(1)
    infos, rewards, achieved, desired = [], [], [], []
    for _ in range(30):
        obs, reward, *_, info = env.step(rng.uniform(-1, 1, 7).astype(np.float32))
        infos.append(info)
        rewards.append(reward)
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
    for i in (0, 29):  # one step at a time, as the env checkers call it
        assert env.compute_reward(achieved[i], desired[i], infos[i]) == pytest.approx(rewards[i])
    batched = env.compute_reward(np.array(achieved), np.array(desired), np.array(infos))
    np.testing.assert_allclose(batched, rewards, rtol=0, atol=1e-12)  # as HER calls it


def test_an_info_without_the_speed_ratio_is_an_error_not_a_zero_penalty():
    env = JointSpeedPenalty(gym.make("ArmReach-v0"))
    with pytest.raises(KeyError, match="peak_joint_speed_ratio"):
        env.penalty({"distance": 0.1})


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"weight": -1.0}, ValueError, "weight must be finite and non-negative"),
        ({"onset": float("nan")}, ValueError, "onset"),
        ({"weight": "1"}, TypeError, "weight must be a number"),
        ({"onset": True}, TypeError, "onset must be a number"),
    ],
)
def test_bad_settings_are_refused(kwargs, error, message):
    with pytest.raises(error, match=message):
        JointSpeedPenalty(gym.make("ArmReach-v0"), **kwargs)
