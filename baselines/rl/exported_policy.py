"""An exported actor (actor.json + actor.npz) as a `Policy`: a numpy forward pass, no torch.

`load_exported(path, env)` reads the two files through the strict readers of
`baselines.rl.actor_format` (nothing is unpickled, no code is imported or run) and rebuilds the
deterministic actor behind the shared `Policy` interface. It computes in float32 as SB3 does, and
its actions equal the SB3 model's deterministic actions to about 1e-7. Neither torch nor SB3 is
imported, at loading or at inference.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike

from baselines.policy import Observation, Policy, _batch_size
from baselines.rl.actor_format import (
    ACTOR_JSON,
    check_env,
    expected_arrays,
    file_sha256,
    read_arrays,
    read_spec,
    spaces_of,
    statistics_prefix,
)
from baselines.rundir import AgentLoadError

#: An activation function of the forward pass: float32 array in, float32 array out.
Activation = Callable[[np.ndarray], np.ndarray]


def _erf(x: np.ndarray) -> np.ndarray:
    return np.vectorize(math.erf, otypes=[np.float64])(x).astype(x.dtype)


def _activation(spec: dict[str, Any]) -> Activation:
    """The numpy function of a validated activation record, float32 in, float32 out."""
    name = spec["name"]
    if name == "tanh":
        return np.tanh
    if name == "relu":
        return lambda x: np.maximum(x, np.float32(0))
    if name == "sigmoid":
        return lambda x: np.float32(0.5) * (np.float32(1) + np.tanh(np.float32(0.5) * x))
    if name == "silu":
        return lambda x: x * (np.float32(0.5) * (np.float32(1) + np.tanh(np.float32(0.5) * x)))
    if name == "elu":
        alpha = np.float32(spec["alpha"])
        return lambda x: np.where(x > 0, x, alpha * np.expm1(np.minimum(x, np.float32(0))))
    if name == "leaky_relu":
        slope = np.float32(spec["negative_slope"])
        return lambda x: np.where(x >= 0, x, x * slope)
    if spec["approximate"] == "tanh":  # gelu
        c = np.float32(math.sqrt(2.0 / math.pi))
        return lambda x: (
            np.float32(0.5) * x * (1 + np.tanh(c * (x + np.float32(0.044715) * x * x * x)))
        )
    root2 = np.float32(math.sqrt(2.0))
    return lambda x: np.float32(0.5) * x * (np.float32(1) + _erf(x / root2))


@dataclass(frozen=True)
class _Layer:
    """One layer, its float32 weights held as float64 (transposed) for the matrix product."""

    weight_t: np.ndarray
    bias: np.ndarray
    activation: Activation | None

    @classmethod
    def of(cls, weight: np.ndarray, bias: np.ndarray, activation: Activation | None) -> _Layer:
        return cls(np.ascontiguousarray(weight.T, np.float64), bias.astype(np.float64), activation)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        # Accumulated in float64, rounded to float32: the float32 result SB3 computes (to its own
        # rounding), and the same for a row whatever the batch around it (a float32 matrix
        # product changes its last bit with the batch size, through the BLAS kernel it picks).
        y = (x.astype(np.float64) @ self.weight_t + self.bias).astype(np.float32)
        return y if self.activation is None else self.activation(y)


class ExportedPolicy(Policy):
    """An exported actor (numpy only) as a `Policy`: SB3's deterministic action, raw env input.

    `predict` normalises the observation with the frozen statistics, forms the features (and the
    goal error of GoalErrorPolicy) and runs the layers in float32, as SB3 does in torch. The
    actors are feed-forward: `state` passes through, `episode_start` needs no action. Only the
    deterministic action is exported, so `deterministic=False` is an error rather than a silent
    change of behaviour; load the SB3 model.zip to sample.
    """

    def __init__(
        self,
        spec: dict[str, Any],
        arrays: dict[str, np.ndarray],
        observation_space: spaces.Space,
        action_space: spaces.Box,
        name: str = "exported",
    ) -> None:
        super().__init__(observation_space, action_space)
        self.spec = spec
        self.algo: str = spec["algo"]
        self.name = name
        normalization = spec["normalization"]
        self._statistics: dict[str | None, tuple[np.ndarray, np.ndarray]] = {}
        if normalization is not None:
            self._epsilon = float(normalization["epsilon"])
            self._clip = float(normalization["clip_obs"])
            for key in normalization["keys"] or [None]:
                prefix = statistics_prefix(key)
                self._statistics[key] = (arrays[f"{prefix}.mean"], arrays[f"{prefix}.var"])
        features = spec["features"]
        self._keys: list[str] | None = features["keys"]
        goal_error = features["goal_error"]
        self._goal_error = (
            None
            if goal_error is None
            else (goal_error["desired"], goal_error["achieved"], np.float32(goal_error["scale"]))
        )
        self._layers = [
            _Layer.of(
                arrays[f"layers.{i}.weight"],
                arrays[f"layers.{i}.bias"],
                None if layer["activation"] is None else _activation(layer["activation"]),
            )
            for i, layer in enumerate(spec["layers"])
        ]
        action = spec["action"]
        self._action_shape = tuple(action["shape"])
        self._low = np.asarray(action["low"], dtype=np.float32).reshape(self._action_shape)
        self._high = np.asarray(action["high"], dtype=np.float32).reshape(self._action_shape)
        self._squash = action["squash"]

    # -------------------------------------------------------------------- forward pass
    def _normalize(self, value: ArrayLike, key: str | None) -> np.ndarray:
        array = np.asarray(value)
        if key in self._statistics:
            mean, var = self._statistics[key]
            array = np.clip((array - mean) / np.sqrt(var + self._epsilon), -self._clip, self._clip)
        return array.astype(np.float32)

    def features(self, observation: Observation, rows: int) -> np.ndarray:
        """The network input of `rows` observations (float32), as SB3's extractor forms it."""
        if self._keys is None:  # (a Box space: an array-like)
            return self._normalize(observation, None).reshape(rows, -1)  # type: ignore[arg-type]
        observations = cast("Mapping[str, ArrayLike]", observation)  # (a Dict space)
        entries = {key: self._normalize(observations[key], key) for key in self._keys}
        parts = [entries[key].reshape(rows, -1) for key in self._keys]
        if self._goal_error is not None:
            desired, achieved, scale = self._goal_error
            parts.append((entries[desired] - entries[achieved]).reshape(rows, -1) * scale)
        return np.concatenate(parts, axis=1)

    def actions(self, features: np.ndarray) -> np.ndarray:
        """The actions for a (rows, features) float32 batch."""
        x = features
        for layer in self._layers:
            x = layer(x)
        x = x.reshape((-1, *self._action_shape))
        if self._squash == "tanh":
            return self._low + (
                np.float32(0.5) * (np.tanh(x) + np.float32(1.0)) * (self._high - self._low)
            )
        return np.clip(x, self._low, self._high)

    def predict(
        self,
        observation: Observation,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        if not deterministic:
            raise ValueError(
                f"{self.name} is an exported actor: it holds the deterministic action only; "
                "call predict(..., deterministic=True), or load the SB3 model.zip to sample"
            )
        rows, batched = _batch_size(observation, self.observation_space)
        if episode_start is not None and np.asarray(episode_start).size != rows:
            raise ValueError(
                f"episode_start must have one entry per observation row ({rows}), "
                f"got shape {np.shape(episode_start)}"
            )
        actions = self.actions(self.features(observation, rows))
        return (actions if batched else actions[0]), state

    def __repr__(self) -> str:
        return f"ExportedPolicy({self.name})"


def load_exported(path: str | Path, env: gym.Env | None = None) -> ExportedPolicy:
    """The exported actor at `path` (actor.json or its directory) as a Policy for `env`.

    Reads JSON and raw arrays only: nothing is unpickled, no code is imported or run. Raises
    FileNotFoundError for a missing file and AgentLoadError (naming the file and the field) for
    anything malformed, inconsistent between the two files, or not fitting `env`'s spaces. With
    `env=None` the spaces are built from the file (unbounded observations).
    """
    path = Path(path)
    json_path = path / ACTOR_JSON if path.is_dir() else path
    if not json_path.is_file():
        raise FileNotFoundError(f"exported actor not found: {json_path}")
    spec = read_spec(json_path)
    npz_path = json_path.parent / spec["weights"]["file"]
    if not npz_path.is_file():
        raise FileNotFoundError(f"{json_path}: weights.file names a missing file: {npz_path}")
    digest = file_sha256(npz_path)
    if digest != spec["weights"]["sha256"]:
        raise AgentLoadError(
            f"{npz_path}: SHA-256 {digest} differs from weights.sha256 in {json_path} "
            f"({spec['weights']['sha256']}): the two files do not belong together, or one of them "
            "was modified"
        )
    arrays = read_arrays(npz_path, expected_arrays(spec), json_path)
    if env is None:
        observation_space, action_space = spaces_of(spec)
    else:
        check_env(spec, env, json_path)
        observation_space, action_space = env.observation_space, cast(spaces.Box, env.action_space)
    return ExportedPolicy(
        spec, arrays, observation_space, action_space, name=f"{spec['algo']}:{json_path}"
    )


__all__ = ["ExportedPolicy", "load_exported"]
