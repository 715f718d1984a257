"""Reach: move the end effector to a 3-D target (goal-conditioned, Fetch-style)."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike

from arm_envs.checks import (
    known,
    non_negative_number,
    option_keys,
    positive_number,
    real_array,
    real_number,
)
from arm_envs.robot import HOME_QPOS, Arm, as_joint_vector
from arm_envs.tasks.base import (
    ArmState,
    EpisodeRows,
    Evaluation,
    Task,
    sum_of_squares,
)
from arm_envs.workspace import Workspace

REWARD_TYPES = ("dense", "sparse")


def as_position(value: ArrayLike, name: str) -> np.ndarray:
    """A finite 3-vector (a copy), or an error naming `name`."""
    return real_array(name, value, (3,), copy=True, expected="3 numbers (x, y, z in metres)")


class ReachTask(Task):
    """Reach a target sampled from the reachable workspace above the floor.

    Targets are forward kinematics of joint configurations drawn uniformly from
    `target_joint_fraction` of each joint range, kept when the point is at least `min_height` above
    the floor and `min_radius` from the base's vertical axis (so the arm never has to reach into
    itself). The initial configuration is the home posture plus uniform noise of `init_qpos_noise`.
    """

    option_keys = ("target", "qpos")
    reward_terms = ("reward_distance", "reward_ctrl")

    def __init__(
        self,
        distance_threshold: float = 0.05,
        reward_type: str = "dense",
        ctrl_cost_weight: float = 0.0,
        init_qpos_noise: float = 0.1,
        target_joint_fraction: float = 0.9,
        min_height: float = 0.1,
        min_radius: float = 0.3,
    ) -> None:
        known("reward_type", reward_type, REWARD_TYPES)
        positive_number("distance_threshold", distance_threshold)
        non_negative_number("ctrl_cost_weight", ctrl_cost_weight)
        non_negative_number("init_qpos_noise", init_qpos_noise)
        non_negative_number("min_height", min_height)
        non_negative_number("min_radius", min_radius)
        real_number(
            "target_joint_fraction",
            target_joint_fraction,
            low=0.0,
            high=1.0,
            low_open=True,
            expected="in (0, 1]",
        )
        self.distance_threshold = float(distance_threshold)
        self.reward_type = reward_type
        self.ctrl_cost_weight = float(ctrl_cost_weight)
        self.init_qpos_noise = float(init_qpos_noise)
        self.target_joint_fraction = float(target_joint_fraction)
        self.min_height = float(min_height)
        self.min_radius = float(min_radius)
        self.workspace: Workspace | None = None
        self.observation_space: spaces.Dict = None  # type: ignore[assignment]  # (made by bind)
        self.rows = EpisodeRows(1, target=(3,))

    @property
    def target(self) -> np.ndarray:
        """This episode's target (m, world frame)."""
        return self.rows.target[0]

    # ----------------------------------------------------------------- set-up
    def bind(self, model: mujoco.MjModel, arm: Arm, control_dt: float) -> None:
        n = arm.n
        self.workspace = Workspace.of(arm)
        #: Where each quantity sits in observation["observation"].
        self.observation_layout = {
            "q": slice(0, n),
            "dq": slice(n, 2 * n),
            "ee_pos": slice(2 * n, 2 * n + 3),
            "ee_vel": slice(2 * n + 3, 2 * n + 6),
        }
        goal = spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float64)
        self.observation_space = spaces.Dict(
            {
                # q (n), dq (n), ee position (3), ee velocity (3)
                "observation": spaces.Box(-np.inf, np.inf, shape=(2 * n + 6,), dtype=np.float64),
                "achieved_goal": goal,
                "desired_goal": goal,
            }
        )

    # ---------------------------------------------------------------- episode
    def reset(
        self, rng: np.random.Generator, arm: Arm, options: dict[str, Any] | None
    ) -> np.ndarray:
        options = option_keys(options, self.option_keys)
        if "qpos" in options:
            qpos = as_joint_vector(options["qpos"], arm.n, "options['qpos']")
            if not arm.within_limits(qpos):
                raise ValueError(
                    "options['qpos'] must lie within the joint limits "
                    f"{arm.joint_limits.tolist()}, "
                    f"got {qpos.tolist()}"
                )
        else:
            noise = rng.uniform(-self.init_qpos_noise, self.init_qpos_noise, size=arm.n)
            qpos = arm.clip_to_limits(HOME_QPOS[: arm.n] + noise)
        if "target" in options:
            self.rows.target[0] = self.validate_target(options["target"])
        else:
            self.rows.target[0] = self.sample_target(rng, arm)
        return qpos

    def validate_target(self, value: ArrayLike) -> np.ndarray:
        """A finite 3-D target the end effector can reach (see `arm_envs.workspace`), or a
        ValueError naming the reason: below the floor, inside the base, beyond the reach or
        inside the workspace's inner hollow."""
        assert self.workspace is not None  # (made by bind)
        return self.workspace.check(as_position(value, "options['target']"), "options['target']")

    def sample_target(self, rng: np.random.Generator, arm: Arm) -> np.ndarray:
        low = arm.joint_limits[:, 0] * self.target_joint_fraction
        high = arm.joint_limits[:, 1] * self.target_joint_fraction
        for _ in range(10_000):
            position, _ = arm.fk(rng.uniform(low, high))
            if (
                position[2] >= self.min_height
                and np.hypot(position[0], position[1]) >= self.min_radius
            ):
                return position
        raise ValueError(
            f"no reachable target satisfies min_height={self.min_height} and "
            f"min_radius={self.min_radius} (10000 samples of target_joint_fraction="
            f"{self.target_joint_fraction} of the joint ranges); loosen them"
        )

    # --------------------------------------------------------------- per step
    def evaluate(
        self,
        rows: EpisodeRows,
        state: ArmState,
        action: np.ndarray | None,
        sensordata: np.ndarray | None,
    ) -> Evaluation:
        """Score n arms: the distance to each row's target, the reward (`reward_type`, minus
        `ctrl_cost_weight` |a|^2), success within `distance_threshold`. The distance is the
        reduction `goal_distance` makes, so the step reward and HER's recomputed one
        (`compute_reward`) are bit-identical (SB3's env checker compares them exactly)."""
        target = rows.target
        distance = goal_distance(state.ee_pos, target)
        ctrl = np.zeros_like(distance) if action is None else -sum_of_squares(action)
        if self.reward_type == "dense":
            distance_term = -distance
        else:
            distance_term = -np.greater(distance, self.distance_threshold).astype(np.float64)
        observation = {
            "observation": state.vector.copy(),
            "achieved_goal": state.ee_pos.copy(),
            "desired_goal": target.copy(),
        }
        info = {
            "reward_distance": distance_term,
            "reward_ctrl": ctrl,
            "distance": distance,
            "is_success": distance < self.distance_threshold,
        }
        never = np.zeros(distance.shape, dtype=bool)
        reward = distance_term + self.ctrl_cost_weight * ctrl
        return Evaluation(observation, reward, never, never.copy(), info)

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any
    ) -> np.ndarray | float:
        """The reward for (possibly batched) goals, as HER relabels them.

        The control term comes from `info["reward_ctrl"]` (a dict, or an array of dicts for a
        batch); it is only needed when ctrl_cost_weight is non-zero.
        """
        distance = goal_distance(np.asarray(achieved_goal), np.asarray(desired_goal))
        if self.reward_type == "dense":
            reward = -distance
        else:
            reward = -(distance > self.distance_threshold).astype(np.float64)
        if self.ctrl_cost_weight:
            reward = reward + self.ctrl_cost_weight * _info_term(info, "reward_ctrl")
        return reward

    def marker_position(self) -> np.ndarray | None:
        return self.target


def squared_distance(achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
    """Squared Euclidean distance over the last axis: the one reduction every reach distance
    goes through."""
    offset = achieved - desired
    return sum_of_squares(offset)


def goal_distance(achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
    """Euclidean distance over the last axis, for single and batched goals."""
    return np.sqrt(squared_distance(achieved, desired))


def _info_term(info: Any, key: str) -> np.ndarray | float:
    if isinstance(info, dict):
        return float(info[key])
    return np.array([item[key] for item in info], dtype=np.float64)
