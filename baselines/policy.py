"""The one interface every policy in arm-envs offers: Stable-Baselines3's `predict`.

`predict(observation, state=None, episode_start=None, deterministic=True) -> (action, state)` is
the shape of SB3's `PolicyPredictor`, so `stable_baselines3.common.evaluation.evaluate_policy`,
our evaluation CLI and the comparison run classical controllers and trained agents alike.

Classical controllers act on a batch of env rows at once (`ClassicalPolicy.act`); a single
observation is a batch of one, so one call and N calls run the same code. This module validates
the observation once per call (shape, dtype, finite), keeps the controllers' per-row episode state
(a planned trajectory, the steps since the episode started), plans the rows whose episode starts,
and checks and clips the actions.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike

from arm_envs.checks import real_array

#: An observation as the classical controllers see it: float64, finite, with a leading row axis
#: (rows, *shape); a dict of such arrays for a Dict observation space.
Batch = dict[str, np.ndarray] | np.ndarray
#: An observation as a caller gives it: an array (or nested sequences of numbers), or a dict of
#: them for a Dict observation space; one observation or a batch (a leading row axis).
Observation = ArrayLike | Mapping[str, ArrayLike]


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


def _entry(value: ArrayLike, shape: tuple[int, ...], name: str) -> tuple[np.ndarray, int, bool]:
    """`value` as an array of real numbers (not copied when it is one) of `shape` or a batch of
    them: (array, rows, batched), or an ObservationError naming `name`."""
    try:
        # (finiteness: `_finite_rows`, which names the row)
        array = real_array(name, value, finite=False, dtype=None)
    except (TypeError, ValueError) as error:  # strings, bools, ragged nesting, ...
        raise ObservationError(str(error)) from error
    if array.shape == shape:
        return array, 1, False
    if array.ndim == len(shape) + 1 and array.shape[1:] == shape:
        return array, array.shape[0], True
    raise ObservationError(
        f"{name} must have shape {shape} or (batch, *{shape}), got {array.shape}"
    )


def _entry_shapes(space: spaces.Space) -> dict[str, tuple[int, ...]]:
    """The shape of every entry of an observation space ('observation' for a Box)."""
    boxes = space.spaces if isinstance(space, spaces.Dict) else {"observation": space}
    for box in boxes.values():
        if not isinstance(box, spaces.Box):
            raise TypeError(f"unsupported observation space {space}")
    return {key: cast(spaces.Box, box).shape for key, box in boxes.items()}


def _entries(
    observation: Observation,
    space: spaces.Space,
    shapes: dict[str, tuple[int, ...]] | None = None,
) -> tuple[dict[str, np.ndarray], int, bool]:
    """The observation's arrays by key ('observation' for a Box space), with (rows, batched)."""
    shapes = _entry_shapes(space) if shapes is None else shapes
    if not isinstance(space, spaces.Dict):
        # (a Box space: the observation is array-like, as _entry checks)
        array, rows, batched = _entry(observation, shapes["observation"], "observation")  # type: ignore[arg-type]
        return {"observation": array}, rows, batched
    if not isinstance(observation, dict):
        raise ObservationError(
            f"observation must be a dict with keys {list(space.spaces)}, "
            f"got {type(observation).__name__}"
        )
    missing = [key for key in shapes if key not in observation]
    if missing:
        raise ObservationError(f"observation is missing key(s) {missing}")
    arrays, sizes = {}, set()
    for key, shape in shapes.items():
        arrays[key], rows, batched = _entry(observation[key], shape, key)
        sizes.add((rows, batched))
    if len(sizes) != 1:
        raise ObservationError(f"observation entries disagree on the batch size: {sizes}")
    rows, batched = sizes.pop()
    return arrays, rows, batched


def _batch_size(observation: Observation, space: spaces.Space) -> tuple[int, bool]:
    """(rows, batched) of an observation, or an ObservationError saying what was expected."""
    _, rows, batched = _entries(observation, space)
    return rows, batched


def _finite_rows(array: np.ndarray, batched: bool, name: str) -> np.ndarray:
    """`array` as float64 with a leading row axis (a view where it already is float64)."""
    rows = array if array.dtype == np.float64 else array.astype(np.float64)
    if not batched:
        rows = rows[np.newaxis]
    # x . x is finite exactly when every entry is finite and below ~1e154 in magnitude: a check
    # at half the cost of isfinite().all(), which runs only when that one fails.
    if not math.isfinite(np.vdot(rows, rows)) and not np.isfinite(rows).all():
        bad = int(np.argmin(np.isfinite(rows).reshape(len(rows), -1).all(axis=1)))
        where = f"{name}[{bad}]" if batched else name
        raise ObservationError(f"{where} must be finite, got {rows[bad].tolist()}")
    return rows


class ClassicalPolicy(Policy):
    """A deterministic controller acting on a batch of env rows, with per-row episode state.

    Subclasses implement
      - `new_state(rows)`: storage for the controller state of `rows` envs (say, a dataclass of
        arrays with a leading row axis);
      - `start_episodes(state, rows, obs)`: plan new episodes in the rows `rows` (indices) of
        `state`; `obs` holds just those rows;
      - `act(state, obs) -> actions`: the (rows, *action_shape) float64 actions of every row.
    `obs` is a `Batch`: validated, finite float64 arrays with a leading row axis (views of the
    caller's arrays where possible: never write into them, and copy what you keep). One predict
    on a single observation is a batch of one row, so batched and single calls run the same code
    and agree row by row.

    A row's episode also starts afresh when its desired goal changes (a new episode in an env
    driven without `episode_start`, as in a plain `env.reset(); policy.predict(obs)` loop).
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env.observation_space, cast(spaces.Box, env.action_space))
        space = env.observation_space
        self._shapes = _entry_shapes(space)
        self._goal_conditioned = isinstance(space, spaces.Dict)
        self._goal_key = (
            "desired_goal" if self._goal_conditioned and "desired_goal" in self._shapes else None
        )
        # (1, *shape): combined with the (rows, *shape) actions without broadcasting overhead
        self._action_low = np.asarray(self.action_space.low, dtype=np.float64)[np.newaxis]
        self._action_high = np.asarray(self.action_space.high, dtype=np.float64)[np.newaxis]
        self.reset()

    def reset(self) -> None:
        self._state: Any = None
        self._planned = np.zeros(0, dtype=bool)  # whether each row has a plan for its episode
        self._goals: np.ndarray | None = None  # the desired goal each row planned for

    @property
    def controller_state(self) -> Any:
        """The per-row controller state this policy keeps (what `new_state` made, as
        `start_episodes` and `act` left it; None before the first predict and after `reset`).

        The live object, not a copy, for inspection (tests, plots): read it, never write it.
        """
        return self._state

    @property
    def planned(self) -> np.ndarray:
        """Whether each row of the current batch has a plan for its episode (a copy, (rows,)
        bool; a row without one plans at its next predict)."""
        return self._planned.copy()

    @abstractmethod
    def new_state(self, rows: int) -> Any:
        """Empty controller state for `rows` envs (every row is planned before it acts)."""

    @abstractmethod
    def start_episodes(self, state: Any, rows: np.ndarray, obs: Batch) -> None:
        """Plan the episodes that start in rows `rows` of `state` at `obs` (those rows only)."""

    @abstractmethod
    def act(self, state: Any, obs: Batch) -> np.ndarray:
        """The float64 actions (rows, *action_shape) for every row of `obs`."""

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        obs, rows, batched = self.observation_rows(observation)
        replan = self._rows_to_plan(obs, rows, episode_start)
        if np.count_nonzero(replan):  # (a third of ndarray.any()'s cost)
            index = np.flatnonzero(replan)
            self.start_episodes(self._state, index, _take(obs, index))
            self._planned[index] = True
            if self._goal_key is not None:
                assert self._goals is not None  # (made with the rows, for a goal)
                self._goals[index] = obs[self._goal_key][index]
        actions = self.act(self._state, obs)
        # The observations' test (see _finite_rows): x . x first, the exact test where it fails.
        if not math.isfinite(np.vdot(actions, actions)) and not np.isfinite(actions).all():
            bad = ~np.isfinite(actions).reshape(rows, -1).all(axis=1)
            self._planned[bad] = False  # the next call plans afresh rather than carrying NaN on
            row = int(np.argmax(bad))
            raise ObservationError(
                f"{type(self).__name__} cannot act on observation row {row}: it gives a "
                f"non-finite action (largest |entry| {_largest(_take(obs, [row])):.3g}, beyond "
                "what the arm can physically reach)"
            )
        clipped = np.minimum(np.maximum(actions, self._action_low), self._action_high)
        clipped = clipped.astype(self.action_space.dtype, copy=False)
        return (clipped if batched else clipped[0]), state

    def observation_rows(self, observation: Observation) -> tuple[Batch, int, bool]:
        """The observation as a validated `Batch`, with (rows, batched)."""
        if not self._goal_conditioned:  # a Box: its one array, as _entries would check it
            # (a Box space: the observation is array-like, as _entry checks)
            array, rows, batched = _entry(observation, self._shapes["observation"], "observation")  # type: ignore[arg-type]
            return _finite_rows(array, batched, "observation"), rows, batched
        arrays, rows, batched = _entries(observation, self.observation_space, self._shapes)
        return {key: _finite_rows(a, batched, key) for key, a in arrays.items()}, rows, batched

    def _rows_to_plan(self, obs: Batch, rows: int, episode_start: ArrayLike | None) -> np.ndarray:
        """Which rows start an episode now: episode_start, new goals, or never planned."""
        if len(self._planned) != rows or self._state is None:
            # A new batch layout: every row starts afresh.
            self._state = self.new_state(rows)
            self._planned = np.zeros(rows, dtype=bool)
            if self._goal_key is not None:
                self._goals = np.full(obs[self._goal_key].shape, np.nan)
        replan = ~self._planned
        if episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool).reshape(-1)
            if starts.shape != (rows,):
                raise ValueError(
                    f"episode_start must have one entry per observation row ({rows}), "
                    f"got shape {np.shape(episode_start)}"
                )
            replan |= starts
        if self._goal_key is not None:
            moved = obs[self._goal_key] != self._goals
            if moved.any():
                replan |= moved.reshape(rows, -1).any(axis=1)
        return replan

    def last_reference(self, row: int = 0) -> dict[str, np.ndarray] | None:
        """The reference the controller of `row` tracked at its last step (for plots)."""
        if not 0 <= row < len(self._planned) or not self._planned[row]:
            return None
        reference = getattr(self._state, "reference", None)
        if not reference:
            return None
        return {key: np.array(value[row]) for key, value in reference.items()}


def _take(obs: Batch, index: np.ndarray | Sequence[int]) -> Batch:
    """The rows `index` of a batch (a copy)."""
    if isinstance(obs, dict):
        return {key: value[index] for key, value in obs.items()}
    return obs[index]


def _largest(obs: Batch) -> float:
    values = obs.values() if isinstance(obs, dict) else [obs]
    return float(max(np.max(np.abs(v)) for v in values))
