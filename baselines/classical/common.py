"""What the classical controllers share: reading the observation, their own Arm, gains, outputs.

A controller sees only the observation and a model of the arm: it builds its own `Arm` on the
env's model (its own MjData), reads the env's *specification* once (control mode, control period,
observation layout), and never touches the env's simulation while acting.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from arm_envs.robot import Arm
from baselines.policy import ClassicalPolicy


def as_gain(value: object, size: int, name: str) -> np.ndarray:
    """A non-negative finite gain: a number (broadcast) or `size` numbers."""
    try:
        gain = np.array(value, dtype=np.float64)  # a copy: never the caller's array
    except (TypeError, ValueError, OverflowError) as error:
        raise TypeError(
            f"gain {name!r} must be a number or {size} numbers, got {value!r}"
        ) from error
    if gain.ndim == 0:
        gain = np.full(size, float(gain))
    if gain.shape != (size,):
        raise ValueError(
            f"gain {name!r} must be a number or {size} numbers, got shape {gain.shape}"
        )
    if not np.all(np.isfinite(gain)) or np.any(gain < 0) or np.any(gain > MAX_GAIN):
        raise ValueError(
            f"gain {name!r} must be finite, non-negative and at most {MAX_GAIN:g}, "
            f"got {gain.tolist()}"
        )
    return gain


#: Far beyond any useful gain, small enough that products with physical quantities stay finite.
MAX_GAIN = 1e9


def as_positive(value: object, name: str, minimum: float = 0.0, maximum: float = 1e9) -> float:
    """A finite number in (0, maximum] (and >= minimum), or a ValueError naming `name`."""
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not np.isfinite(value)
        or value <= 0
        or value < minimum
        or value > maximum
    ):
        bound = f" in [{minimum:g}, {maximum:g}]" if minimum else f" at most {maximum:g}"
        raise ValueError(f"{name!r} must be a positive number{bound}, got {value!r}")
    return float(value)


def as_duration(value: object, name: str) -> float:
    """A planning duration in seconds: at least a millisecond."""
    return as_positive(value, name, minimum=1e-3)


@dataclass
class Measured:
    """The arm's state as read from one observation."""

    q: np.ndarray
    dq: np.ndarray
    ee_pos: np.ndarray
    obs: Any


class ArmController(ClassicalPolicy):
    """Base of the classical controllers: observation access and mapping torques to actions.

    Subclasses list the control modes they can drive in `control_modes`; the first is preferred.
    """

    control_modes: ClassVar[tuple[str, ...]] = ("torque",)

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        base = env.unwrapped
        mode = getattr(base, "control_mode", None)
        if mode not in self.control_modes:
            raise ValueError(
                f"{type(self).__name__} drives control_mode {list(self.control_modes)}, "
                f"the env uses {mode!r}"
            )
        self.control_mode: str = mode
        self.dt = float(base.dt)
        self.arm = Arm(base.model, ee_site=base.arm.ee_site)
        self.layout: dict[str, slice] = dict(base.task.observation_layout)
        self.goal_conditioned = isinstance(env.observation_space, gym.spaces.Dict)
        n = self.arm.n
        self.n = n
        self._torque_scale = 1.0 / self.arm.torque_limits
        self._low = self.arm.joint_limits[:, 0]
        self._high = self.arm.joint_limits[:, 1]

    def require_goal_or(self, *fields: str) -> None:
        """Fail at construction (not mid-episode) if the env offers neither a goal nor `fields`."""
        if self.goal_conditioned or any(field in self.layout for field in fields):
            return
        wanted = " or ".join([*fields, "a goal-conditioned target"])
        raise ValueError(
            f"{type(self).__name__} needs {wanted} in the observation; this env's observation "
            f"has {list(self.layout)}"
        )

    # -------------------------------------------------------------- reading
    def vector(self, obs: Any) -> np.ndarray:
        return obs["observation"] if self.goal_conditioned else obs

    def read(self, obs: Any, name: str) -> np.ndarray:
        if name == "target" and self.goal_conditioned:
            return obs["desired_goal"]
        if name not in self.layout:
            raise KeyError(f"this env's observation has no {name!r}; it has {list(self.layout)}")
        return self.vector(obs)[self.layout[name]]

    def measure(self, obs: Any) -> Measured:
        vector = self.vector(obs)
        return Measured(
            q=vector[self.layout["q"]],
            dq=vector[self.layout["dq"]],
            ee_pos=vector[self.layout["ee_pos"]],
            obs=obs,
        )

    # ------------------------------------------------------------- outputs
    def torque_action(self, tau: np.ndarray) -> np.ndarray:
        """Joint torques (N m) as a torque-mode action (clipped to the limits by predict)."""
        return tau * self._torque_scale

    def position_action(self, q_target: np.ndarray) -> np.ndarray:
        """A joint target as a joint_position-mode action."""
        q_target = np.minimum(np.maximum(q_target, self._low), self._high)
        return 2.0 * (q_target - self._low) / (self._high - self._low) - 1.0
