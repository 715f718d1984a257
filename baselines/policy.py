"""The one interface every policy in arm-envs offers: Stable-Baselines3's `predict`.

`predict(observation, state=None, episode_start=None, deterministic=True) -> (action, state)` is
the shape of SB3's `PolicyPredictor`, so `stable_baselines3.common.evaluation.evaluate_policy`,
our evaluation CLI and the comparison run classical controllers and trained agents alike.

Classical controllers are written per environment row (`ClassicalPolicy.act_row`); this module
turns that into batched, SB3-compatible prediction, validates observations, and keeps one internal
controller state per row (a planned trajectory, the time since the episode started), reset where
`episode_start` is true.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class Policy(ABC):
    """Anything that maps observations to actions of one env."""

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Box) -> None:
        self.observation_space = observation_space
        self.action_space = action_space

    @abstractmethod
    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Actions for one observation or a batch of them (SB3's PolicyPredictor protocol)."""

    def reset(self) -> None:  # noqa: B027 - optional hook; stateless policies need nothing
        """Forget all per-episode state (the next call starts new episodes)."""


class ObservationError(ValueError):
    """An observation that does not fit the policy's observation space."""


def _batch_size(observation: Any, space: spaces.Space) -> tuple[int, bool]:
    """(rows, batched) of an observation, or an ObservationError saying what was expected."""
    if isinstance(space, spaces.Dict):
        if not isinstance(observation, dict):
            raise ObservationError(
                f"observation must be a dict with keys {list(space.spaces)}, "
                f"got {type(observation).__name__}"
            )
        missing = [key for key in space.spaces if key not in observation]
        if missing:
            raise ObservationError(f"observation is missing key(s) {missing}")
        sizes = {_batch_size(observation[key], space[key]) for key in space.spaces}
        if len(sizes) != 1:
            raise ObservationError(f"observation entries disagree on the batch size: {sizes}")
        return sizes.pop()
    if not isinstance(space, spaces.Box):
        raise TypeError(f"unsupported observation space {space}")
    try:
        array = observation if type(observation) is np.ndarray else np.asarray(observation)
    except (ValueError, OverflowError) as error:  # ragged nesting, ints beyond int64
        raise ObservationError(f"observation must be a regular numeric array: {error}") from error
    if array.dtype.kind not in "fiu":  # float, signed or unsigned int
        raise ObservationError(f"observation must be real numbers, got dtype {array.dtype}")
    if array.shape == space.shape:
        return 1, False
    if array.ndim == len(space.shape) + 1 and array.shape[1:] == space.shape:
        return array.shape[0], True
    raise ObservationError(
        f"observation must have shape {space.shape} or (batch, *{space.shape}), got {array.shape}"
    )


class ClassicalPolicy(Policy):
    """A deterministic controller evaluated row by row, with per-row episode state.

    Subclasses implement `reset_row(row, obs)` (start of an episode; return the row's state) and
    `act_row(row_state, obs) -> action`. `obs` is the unbatched observation of one env (a dict of
    float64 arrays for goal-conditioned envs, else an array).

    A row's state is also reset when its desired goal changes (a new episode in an env driven
    without `episode_start`, as in a plain `env.reset(); policy.predict(obs)` loop).
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env.observation_space, env.action_space)
        self._rows: list[Any] = []
        self._goals: list[np.ndarray | None] = []

    def reset(self) -> None:
        self._rows = []
        self._goals = []

    @abstractmethod
    def reset_row(self, obs: Any) -> Any:
        """Plan for a new episode that starts at `obs`; return the row's controller state."""

    @abstractmethod
    def act_row(self, row_state: Any, obs: Any) -> np.ndarray:
        """The action for one env's observation."""

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        rows, batched = _batch_size(observation, self.observation_space)
        starts = np.zeros(rows, dtype=bool)
        if episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool).reshape(-1)
            if starts.shape != (rows,):
                raise ValueError(
                    f"episode_start must have one entry per observation row ({rows}), "
                    f"got shape {np.shape(episode_start)}"
                )
        if len(self._rows) != rows:  # a new batch layout: every row starts afresh
            self._rows = [None] * rows
            self._goals = [None] * rows
        actions = np.empty((rows, *self.action_space.shape), dtype=self.action_space.dtype)
        for i in range(rows):
            obs = self._row(observation, i, batched)
            goal = obs.get("desired_goal") if isinstance(obs, dict) else None
            new_goal = goal is not None and (
                self._goals[i] is None or not np.array_equal(goal, self._goals[i])
            )
            if starts[i] or self._rows[i] is None or new_goal:
                self._rows[i] = self.reset_row(obs)
                self._goals[i] = None if goal is None else goal.copy()
            action = self.act_row(self._rows[i], obs)
            if not np.isfinite(action).all():
                self._rows[i] = None  # the next call plans afresh rather than carrying NaN on
                raise ObservationError(
                    f"{type(self).__name__} cannot act on observation row {i}: it gives a "
                    f"non-finite action (largest |entry| {_largest(obs):.3g}, beyond what the "
                    "arm can physically reach)"
                )
            actions[i] = np.clip(action, self.action_space.low, self.action_space.high)
        return (actions if batched else actions[0]), state

    def last_reference(self, row: int = 0) -> dict[str, np.ndarray] | None:
        """The reference the controller of `row` tracked at its last step (for plots)."""
        if row >= len(self._rows) or self._rows[row] is None:
            return None
        return getattr(self._rows[row], "reference", None)

    def _row(self, observation: Any, i: int, batched: bool) -> Any:
        if isinstance(observation, dict):
            return {
                key: _finite(observation[key][i] if batched else observation[key], key)
                for key in self.observation_space.spaces
            }
        array = np.asarray(observation, dtype=np.float64)
        return _finite(array[i] if batched else array, "observation")


def _largest(obs: Any) -> float:
    values = obs.values() if isinstance(obs, dict) else [obs]
    return float(max(np.max(np.abs(v)) for v in values))


def _finite(value: Any, name: str) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if not np.isfinite(array).all():
        raise ObservationError(f"{name} must be finite, got {array.tolist()}")
    return array
