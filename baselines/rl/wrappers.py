"""Reward shaping for training, as Gymnasium wrappers a config names (`env_wrapper:`).

`JointSpeedPenalty` subtracts a penalty for joint speeds near or past their limits: the envs'
rewards say nothing about the drives' velocity limits, so an agent trained on them alone learns
to move as fast as the task pays for, and crosses the limits (every shipped reach agent did). The
wrapper shapes only the reward an agent learns from (its info adds the term,
`reward_joint_speed_penalty`); the env and every metric the comparison reports are unchanged,
so a trained agent is judged on the same terms as any other.

In a config (RL Zoo's form; `--vec-env dummy` or `subproc`, since the native vector env steps
unwrapped envs):

    env_wrapper:
      - baselines.rl.wrappers.JointSpeedPenalty: {weight: 1.0, onset: 0.8}
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

#: The info key of the largest |joint speed| / velocity limit over the step's physics substeps.
SPEED_RATIO_KEY = "peak_joint_speed_ratio"
#: The info key of the penalty's term (negative), beside the env's own reward terms.
PENALTY_KEY = "reward_joint_speed_penalty"


class JointSpeedPenalty(gym.Wrapper):
    """reward - weight * max(0, peak_joint_speed_ratio - onset), per step.

    `peak_joint_speed_ratio` is the env's own per-step reading (the largest |dq| / limit of any
    joint at any substep): with `onset` 0.8 the penalty starts at 80 % of a limit and grows
    linearly, so that the limit itself is not the first thing an agent feels. For a goal-
    conditioned env `compute_reward` applies the same penalty from the stored infos, so that
    hindsight relabelling (HER) keeps it.
    """

    def __init__(self, env: gym.Env, weight: float = 1.0, onset: float = 0.8) -> None:
        super().__init__(env)
        for name, value in (("weight", weight), ("onset", onset)):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(f"{name} must be a number, got {value!r}")
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and non-negative, got {value!r}")
        self.weight = float(weight)
        self.onset = float(onset)

    def penalty(self, info: dict[str, Any]) -> float:
        """The penalty of the step whose info this is (a KeyError naming the key if the env
        does not report the speed ratio: no silent zero)."""
        if SPEED_RATIO_KEY not in info:
            raise KeyError(
                f"JointSpeedPenalty needs info[{SPEED_RATIO_KEY!r}] (arm_envs reports it every "
                f"step); this info has {sorted(info)}"
            )
        return self.weight * max(0.0, float(info[SPEED_RATIO_KEY]) - self.onset)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        penalty = self.penalty(info)
        # The shaped reward stays the sum of its reported terms.
        info = {**info, PENALTY_KEY: -penalty}
        return observation, float(reward) - penalty, terminated, truncated, info

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> Any:
        inner = self.env.get_wrapper_attr("compute_reward")  # (the next one inwards)
        reward = inner(achieved_goal, desired_goal, info)
        if isinstance(info, dict):
            return reward - self.penalty(info)
        penalties = np.array([self.penalty(item) for item in info], dtype=np.float64)
        return np.asarray(reward) - penalties.reshape(np.shape(reward))
