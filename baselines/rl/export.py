"""Trained policies in a weights-only format that loads without unpickling anything.

Why: a Stable-Baselines3 model.zip holds cloudpickled Python objects (the policy class, the
schedules, the spaces) and vecnormalize.pkl is a pickle, so loading either from a stranger can run
arbitrary code. An exported actor is plain data, two files side by side:

    actor.json   the architecture and the observation normalisation (schema below)
    actor.npz    the tensors: .npy arrays in a zip, each header checked against actor.json
                 before it is read with numpy's reader and allow_pickle=False

`load_exported(path, env)` rebuilds the deterministic actor as a numpy forward pass (neither torch
nor SB3 is imported, at loading or at inference) behind the shared `Policy` interface. It computes
in float32 as SB3 does, and its actions equal the SB3 model's deterministic actions to about 1e-7.

    python -m baselines.rl.export SB3_PATH OUT

writes OUT/actor.json and OUT/actor.npz from a run directory or a model .zip (and its VecNormalize
statistics), then checks the export against the SB3 model. Exporting loads SB3_PATH, which
unpickles it: export what you trust (your own runs); what you give others is the export.

Schema: format "arm_envs.actor", format_version 1. Every key is required; a key not listed here is
an error, and so is any mismatch between the two files or with the env:

    algo            "ppo" | "sac"
    policy_class    dotted name of the SB3 policy it was exported from (information only)
    observation     {"type": "Dict", "shapes": {key: [dims], ...}}
                    | {"type": "Box", "shape": [dims]}
    normalization   null | {"keys": [key, ...] (Dict) or null (Box), "epsilon": e, "clip_obs": c}:
                    x <- float32(clip((x - mean) / sqrt(var + e), -c, c)) for those keys, with
                    mean and var the float64 arrays obs_rms.<key>.mean / obs_rms.<key>.var
                    (Box: obs_rms.mean / obs_rms.var); the other keys are cast to float32
    features        {"keys": [key, ...] (Dict, in the network's order) or null (Box),
                     "goal_error": null | {"desired": key, "achieved": key, "scale": s}}:
                    the entries flattened and concatenated in that order, then (GoalErrorPolicy)
                    s * (desired - achieved) of the normalised entries appended
    layers          [{"in_features": n, "out_features": m, "activation": null | {"name": ...}}]:
                    x <- activation(x @ W.T + b), W = float32 array layers.<i>.weight (m, n),
                    b = layers.<i>.bias (m,). Activations: tanh, relu, sigmoid, silu, elu
                    {"alpha"}, leaky_relu {"negative_slope"}, gelu {"approximate": "none"|"tanh"}
    action          {"shape": [dims], "low": [...], "high": [...], "squash": null | "tanh"}:
                    null (PPO's Gaussian mean): clip(x, low, high);
                    "tanh" (SAC): low + (tanh(x) + 1) / 2 * (high - low)
    weights         {"file": "actor.npz", "sha256": the file's SHA-256}
    source          {"model_file", "model_sha256", "num_timesteps", "env_id", "env_kwargs",
                     "versions"} (each may be null): where it came from (information only)
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import math
import shutil
import sys
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from baselines.policy import Policy, _batch_size

if TYPE_CHECKING:  # only the export side needs SB3 and torch
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.vec_env import VecNormalize

FORMAT = "arm_envs.actor"
FORMAT_VERSION = 1
ACTOR_JSON = "actor.json"
ACTOR_NPZ = "actor.npz"
#: the algorithm name of `exported:PATH`: the exported format only, never a pickle
EXPORTED_ALGO = "exported"
#: actions of the export and of the SB3 model may differ by float32 rounding, no more
TOLERANCE = 1e-5
#: bounds on what a file may ask the loader to allocate (a 64x64 actor has about 6k parameters)
MAX_JSON_BYTES = 1 << 20
MAX_PARAMETERS = 50_000_000

_ACTIVATIONS: dict[str, tuple[str, ...]] = {
    "tanh": (),
    "relu": (),
    "sigmoid": (),
    "silu": (),
    "elu": ("alpha",),
    "leaky_relu": ("negative_slope",),
    "gelu": ("approximate",),
}
_SOURCE_KEYS = ("model_file", "model_sha256", "num_timesteps", "env_id", "env_kwargs", "versions")


class AgentLoadError(ValueError):
    """A model, statistics or exported file that is missing, unreadable, or does not fit the env.

    Defined here rather than in baselines.rl.agents (which re-exports it) so that loading an
    exported actor imports neither torch nor SB3.
    """


class ExportError(ValueError):
    """An SB3 model this format cannot represent (say which part), or an export that disagrees."""


# ======================================================================= the numpy actor
def _erf(x: np.ndarray) -> np.ndarray:
    return np.vectorize(math.erf, otypes=[np.float64])(x).astype(x.dtype)


def _activation(spec: dict[str, Any]) -> Callable[[np.ndarray], np.ndarray]:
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
    activation: Callable[[np.ndarray], np.ndarray] | None

    @classmethod
    def of(cls, weight: np.ndarray, bias: np.ndarray, activation: Callable | None) -> _Layer:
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
                prefix = _statistics_prefix(key)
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
    def _normalize(self, value: Any, key: str | None) -> np.ndarray:
        array = np.asarray(value)
        if key in self._statistics:
            mean, var = self._statistics[key]
            array = np.clip((array - mean) / np.sqrt(var + self._epsilon), -self._clip, self._clip)
        return array.astype(np.float32)

    def features(self, observation: Any, rows: int) -> np.ndarray:
        """The network input of `rows` observations (float32), as SB3's extractor forms it."""
        if self._keys is None:
            return self._normalize(observation, None).reshape(rows, -1)
        entries = {key: self._normalize(observation[key], key) for key in self._keys}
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
        observation: np.ndarray | dict[str, np.ndarray],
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


def _statistics_prefix(key: str | None) -> str:
    return "obs_rms" if key is None else f"obs_rms.{key}"


# ============================================================================== loading
def find_exported(path: str | Path) -> Path | None:
    """The actor.json that `path` names (the file, or a directory holding one), else None."""
    path = Path(path)
    if path.is_dir():
        candidate = path / ACTOR_JSON
        return candidate if candidate.is_file() else None
    if path.suffix == ".json" and path.is_file():
        return path
    return None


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
    spec = _read_spec(json_path)
    npz_path = json_path.parent / spec["weights"]["file"]
    if not npz_path.is_file():
        raise FileNotFoundError(f"{json_path}: weights.file names a missing file: {npz_path}")
    digest = _sha256(npz_path)
    if digest != spec["weights"]["sha256"]:
        raise AgentLoadError(
            f"{npz_path}: SHA-256 {digest} differs from weights.sha256 in {json_path} "
            f"({spec['weights']['sha256']}): the two files do not belong together, or one of them "
            "was modified"
        )
    arrays = _read_arrays(npz_path, _expected_arrays(spec), json_path)
    if env is None:
        observation_space, action_space = _spaces_of(spec)
    else:
        _check_env(spec, env, json_path)
        observation_space, action_space = env.observation_space, env.action_space
    return ExportedPolicy(
        spec, arrays, observation_space, action_space, name=f"{spec['algo']}:{json_path}"
    )


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


class _Fields:
    """Strict readers for the JSON: every error names the file and the field."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, field: str, message: str) -> NoReturn:
        raise AgentLoadError(f"{self.path}: {field}: {message}")

    def object(
        self, value: Any, field: str, keys: Sequence[str], optional: Sequence[str] = ()
    ) -> dict[str, Any]:
        if not isinstance(value, dict):
            self.fail(field, f"expected a JSON object, got {_describe(value)}")
        unknown = sorted(set(value) - set(keys) - set(optional))
        if unknown:
            self.fail(field, f"unknown key(s) {unknown}; valid: {sorted([*keys, *optional])}")
        missing = [key for key in keys if key not in value]
        if missing:
            self.fail(field, f"missing key(s) {missing}")
        return value

    def string(self, value: Any, field: str, choices: Sequence[str] | None = None) -> str:
        if not isinstance(value, str) or not value:
            self.fail(field, f"expected a non-empty string, got {_describe(value)}")
        if choices is not None and value not in choices:
            self.fail(field, f"unknown value {value!r}; valid: {list(choices)}")
        return value

    def integer(self, value: Any, field: str, minimum: int = 1) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            self.fail(field, f"expected an integer >= {minimum}, got {_describe(value)}")
        return value

    def number(self, value: Any, field: str, positive: bool = False) -> float:
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
        ):
            self.fail(field, f"expected a finite number, got {_describe(value)}")
        if positive and not value > 0:
            self.fail(field, f"expected a positive number, got {value!r}")
        return float(value)

    def shape(self, value: Any, field: str) -> tuple[int, ...]:
        if not isinstance(value, list) or not value:
            self.fail(field, f"expected a non-empty list of dimensions, got {_describe(value)}")
        return tuple(self.integer(dim, f"{field}[{i}]") for i, dim in enumerate(value))

    def key_list(self, value: Any, field: str, valid: Sequence[str]) -> list[str]:
        if not isinstance(value, list) or not value:
            self.fail(
                field, f"expected a non-empty list of observation keys, got {_describe(value)}"
            )
        for i, key in enumerate(value):
            self.string(key, f"{field}[{i}]", valid)
        if len(set(value)) != len(value):
            self.fail(field, f"repeats a key: {value}")
        return value

    def floats(self, value: Any, field: str, size: int) -> list[float]:
        if not isinstance(value, list) or len(value) != size:
            self.fail(field, f"expected a list of {size} numbers, got {_describe(value)}")
        return [self.number(item, f"{field}[{i}]") for i, item in enumerate(value)]


def _describe(value: Any) -> str:
    """A JSON value as the file spells it, shortened."""
    text = json.dumps(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _reject_constant(name: str) -> NoReturn:
    raise ValueError(f"{name} is not valid JSON (non-finite numbers are not allowed)")


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    record: dict[str, Any] = {}
    for key, value in pairs:
        if key in record:
            raise ValueError(f"duplicate key {key!r}")
        record[key] = value
    return record


def _read_spec(path: Path) -> dict[str, Any]:
    """actor.json, parsed and validated field by field (shapes checked for consistency)."""
    if path.stat().st_size > MAX_JSON_BYTES:
        raise AgentLoadError(f"{path}: larger than {MAX_JSON_BYTES} bytes; not an actor.json")
    try:
        record = json.loads(
            path.read_bytes().decode("utf-8"),
            parse_constant=_reject_constant,
            object_pairs_hook=_unique_keys,
        )
    except (UnicodeDecodeError, ValueError) as error:
        raise AgentLoadError(f"{path}: not valid JSON ({error})") from error
    f = _Fields(path)
    top = ("format", "format_version", "algo", "policy_class", "observation", "normalization")
    top += ("features", "layers", "action", "weights", "source")
    f.object(record, "top level", top)
    if record["format"] != FORMAT:
        f.fail("format", f"expected {FORMAT!r}, got {_describe(record['format'])}")
    if record["format_version"] != FORMAT_VERSION or isinstance(record["format_version"], bool):
        f.fail(
            "format_version",
            f"this loader reads {FORMAT_VERSION}, got {_describe(record['format_version'])}",
        )
    f.string(record["algo"], "algo", ("ppo", "sac"))
    f.string(record["policy_class"], "policy_class")

    # observation: its keys and shapes
    observation = record["observation"]
    if isinstance(observation, dict) and observation.get("type") == "Dict":
        f.object(observation, "observation", ("type", "shapes"))
        shapes = observation["shapes"]
        if not isinstance(shapes, dict) or not shapes:
            f.fail(
                "observation.shapes", f"expected an object key -> shape, got {_describe(shapes)}"
            )
        obs_shapes: dict[str | None, tuple[int, ...]] = {
            key: f.shape(value, f"observation.shapes.{key}") for key, value in shapes.items()
        }
        obs_keys: list[str] = list(shapes)
    else:
        f.object(observation, "observation", ("type", "shape"))
        f.string(observation["type"], "observation.type", ("Dict", "Box"))
        obs_shapes = {None: f.shape(observation["shape"], "observation.shape")}
        obs_keys = []
    is_dict = bool(obs_keys)

    # normalization
    normalization = record["normalization"]
    if normalization is not None:
        f.object(normalization, "normalization", ("keys", "epsilon", "clip_obs"))
        if is_dict:
            f.key_list(normalization["keys"], "normalization.keys", obs_keys)
        elif normalization["keys"] is not None:
            f.fail("normalization.keys", "must be null for a Box observation")
        f.number(normalization["epsilon"], "normalization.epsilon", positive=True)
        f.number(normalization["clip_obs"], "normalization.clip_obs", positive=True)

    # features
    features = f.object(record["features"], "features", ("keys", "goal_error"))
    if is_dict:
        keys = f.key_list(features["keys"], "features.keys", obs_keys)
        if sorted(keys) != sorted(obs_keys):
            f.fail("features.keys", f"must list every observation key {obs_keys} once, got {keys}")
        size = sum(int(np.prod(obs_shapes[key])) for key in keys)
    else:
        if features["keys"] is not None:
            f.fail("features.keys", "must be null for a Box observation")
        size = int(np.prod(obs_shapes[None]))
    goal_error = features["goal_error"]
    if goal_error is not None:
        if not is_dict:
            f.fail("features.goal_error", "needs a Dict observation (desired and achieved goals)")
        f.object(goal_error, "features.goal_error", ("desired", "achieved", "scale"))
        desired = f.string(goal_error["desired"], "features.goal_error.desired", obs_keys)
        achieved = f.string(goal_error["achieved"], "features.goal_error.achieved", obs_keys)
        if obs_shapes[desired] != obs_shapes[achieved]:
            f.fail(
                "features.goal_error",
                f"{desired} {list(obs_shapes[desired])} and {achieved} "
                f"{list(obs_shapes[achieved])} must have the same shape",
            )
        f.number(goal_error["scale"], "features.goal_error.scale")
        size += int(np.prod(obs_shapes[desired]))

    # layers: a chain from the features to the action
    layers = record["layers"]
    if not isinstance(layers, list) or not layers:
        f.fail("layers", f"expected a non-empty list of layers, got {_describe(layers)}")
    parameters = 0
    for i, layer in enumerate(layers):
        where = f"layers[{i}]"
        f.object(layer, where, ("in_features", "out_features", "activation"))
        n_in = f.integer(layer["in_features"], f"{where}.in_features")
        n_out = f.integer(layer["out_features"], f"{where}.out_features")
        if n_in != size:
            previous = "the features" if i == 0 else f"layers[{i - 1}].out_features"
            f.fail(f"{where}.in_features", f"is {n_in}, but {previous} give {size}")
        size = n_out
        parameters += (n_in + 1) * n_out
        activation = layer["activation"]
        if activation is not None:
            name = f.string(
                f.object(activation, f"{where}.activation", ("name",), _all_parameters())["name"],
                f"{where}.activation.name",
                list(_ACTIVATIONS),
            )
            f.object(activation, f"{where}.activation", ("name", *_ACTIVATIONS[name]))
            if name == "gelu":
                f.string(
                    activation["approximate"], f"{where}.activation.approximate", ("none", "tanh")
                )
            for parameter in _ACTIVATIONS[name]:
                if parameter != "approximate":
                    f.number(activation[parameter], f"{where}.activation.{parameter}")
    if parameters > MAX_PARAMETERS:
        f.fail(
            "layers", f"{parameters} parameters, more than this loader allows ({MAX_PARAMETERS})"
        )

    # action
    action = f.object(record["action"], "action", ("shape", "low", "high", "squash"))
    action_shape = f.shape(action["shape"], "action.shape")
    n_action = int(np.prod(action_shape))
    if size != n_action:
        f.fail(
            f"layers[{len(layers) - 1}].out_features",
            f"is {size}, but action.shape {list(action_shape)} needs {n_action}",
        )
    low = np.array(f.floats(action["low"], "action.low", n_action))
    high = np.array(f.floats(action["high"], "action.high", n_action))
    if not np.all(low < high):
        f.fail("action", "low must be below high in every dimension")
    expected_squash = {"ppo": None, "sac": "tanh"}[record["algo"]]
    if action["squash"] != expected_squash:
        f.fail(
            "action.squash",
            f"a {record['algo'].upper()} actor has squash {_describe(expected_squash)}, "
            f"got {_describe(action['squash'])}",
        )

    # weights and source
    weights = f.object(record["weights"], "weights", ("file", "sha256"))
    name = f.string(weights["file"], "weights.file")
    if Path(name).name != name or name in (".", "..") or not name.endswith(".npz"):
        f.fail("weights.file", f"must be a plain .npz file name beside {path.name}, got {name!r}")
    digest = f.string(weights["sha256"], "weights.sha256")
    if len(digest) != 64 or any(c not in "0123456789abcdef" for c in digest):
        f.fail("weights.sha256", f"expected 64 lowercase hex digits, got {digest!r}")
    source = f.object(record["source"], "source", _SOURCE_KEYS)
    for key in ("model_file", "model_sha256", "env_id"):
        if source[key] is not None:
            f.string(source[key], f"source.{key}")
    if source["num_timesteps"] is not None:
        f.integer(source["num_timesteps"], "source.num_timesteps", minimum=0)
    for key in ("env_kwargs", "versions"):
        if source[key] is not None and not isinstance(source[key], dict):
            f.fail(f"source.{key}", f"expected an object or null, got {_describe(source[key])}")
    record["_obs_shapes"] = obs_shapes
    return record


def _all_parameters() -> list[str]:
    return sorted({p for parameters in _ACTIVATIONS.values() for p in parameters})


def _expected_arrays(spec: dict[str, Any]) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """name -> (shape, dtype) of every array actor.npz must hold, and nothing else."""
    expected: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
    normalization = spec["normalization"]
    if normalization is not None:
        for key in normalization["keys"] or [None]:
            shape = spec["_obs_shapes"][key]
            prefix = _statistics_prefix(key)
            expected[f"{prefix}.mean"] = (shape, np.dtype("<f8"))
            expected[f"{prefix}.var"] = (shape, np.dtype("<f8"))
    for i, layer in enumerate(spec["layers"]):
        expected[f"layers.{i}.weight"] = (
            (layer["out_features"], layer["in_features"]),
            np.dtype("<f4"),
        )
        expected[f"layers.{i}.bias"] = ((layer["out_features"],), np.dtype("<f4"))
    return expected


def _read_arrays(
    path: Path, expected: dict[str, tuple[tuple[int, ...], np.dtype]], json_path: Path
) -> dict[str, np.ndarray]:
    """The arrays of actor.npz, each header checked (dtype, shape, order) before its data is read.

    numpy's reader runs with allow_pickle=False, and an object dtype (the only kind that needs a
    pickle) is refused from the header already.
    """
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as error:
        raise AgentLoadError(f"{path}: not an .npz archive ({error})") from error
    with archive:
        members: dict[str, zipfile.ZipInfo] = {}
        for info in archive.infolist():
            if not info.filename.endswith(".npy") or info.filename[:-4] in members:
                raise AgentLoadError(
                    f"{path}: unexpected member {info.filename!r} (only one .npy per array)"
                )
            members[info.filename[:-4]] = info
        missing = sorted(set(expected) - set(members))
        if missing:
            raise AgentLoadError(f"{path}: missing array(s) {missing} that {json_path} requires")
        extra = sorted(set(members) - set(expected))
        if extra:
            raise AgentLoadError(
                f"{path}: unexpected array(s) {extra}; {json_path} describes {sorted(expected)}"
            )
        arrays = {}
        for name, (shape, dtype) in expected.items():
            where = f"{path}: array {name!r}"
            try:
                with archive.open(members[name]) as stream:
                    version = np.lib.format.read_magic(stream)
                    if version == (1, 0):
                        header = np.lib.format.read_array_header_1_0(stream)
                    elif version == (2, 0):
                        header = np.lib.format.read_array_header_2_0(stream)
                    else:
                        raise ValueError(f"unsupported .npy version {version}")
                found_shape, fortran_order, found_dtype = header
                if found_dtype.hasobject or found_dtype != dtype:
                    raise AgentLoadError(
                        f"{where}: dtype {found_dtype.str}, expected {dtype.str} ({dtype.name})"
                    )
                if tuple(found_shape) != shape:
                    raise AgentLoadError(
                        f"{where}: shape {list(found_shape)}, expected {list(shape)} "
                        f"from {json_path}"
                    )
                if fortran_order:
                    raise AgentLoadError(f"{where}: Fortran order; expected C order")
                with archive.open(members[name]) as stream:
                    array = np.lib.format.read_array(stream, allow_pickle=False)
            except AgentLoadError:
                raise
            except (ValueError, OSError, EOFError, zipfile.BadZipFile) as error:
                raise AgentLoadError(f"{where}: not a readable .npy array ({error})") from error
            if not np.all(np.isfinite(array)):
                raise AgentLoadError(f"{where}: holds non-finite values")
            if name.endswith(".var") and np.any(array < 0):
                raise AgentLoadError(f"{where}: a variance must not be negative")
            array.setflags(write=False)
            arrays[name] = array
    return arrays


def _spaces_of(spec: dict[str, Any]) -> tuple[spaces.Space, spaces.Box]:
    shapes = spec["_obs_shapes"]
    if None in shapes:
        observation: spaces.Space = spaces.Box(-np.inf, np.inf, shapes[None], np.float64)
    else:
        observation = spaces.Dict(
            {key: spaces.Box(-np.inf, np.inf, shape, np.float64) for key, shape in shapes.items()}
        )
    action = spec["action"]
    shape = tuple(action["shape"])
    low = np.asarray(action["low"], dtype=np.float32).reshape(shape)
    high = np.asarray(action["high"], dtype=np.float32).reshape(shape)
    return observation, spaces.Box(low, high, dtype=np.float32)


def _check_env(spec: dict[str, Any], env: gym.Env, path: Path) -> None:
    """The env's spaces must be the ones the actor was exported for (keys, shapes, bounds)."""
    trained = ""
    source = spec["source"]
    if source.get("env_id"):
        trained = f" (exported from a model trained on {source['env_id']}"
        trained += f" with env_kwargs {source.get('env_kwargs') or {}})"
    space = env.observation_space
    shapes = spec["_obs_shapes"]
    if None in shapes:
        if not isinstance(space, spaces.Box) or space.shape != shapes[None]:
            raise AgentLoadError(
                f"{path}: observation.shape {list(shapes[None])} (Box) does not match the env's "
                f"observation space {space}{trained}"
            )
    else:
        if not isinstance(space, spaces.Dict) or set(space.spaces) != set(shapes):
            raise AgentLoadError(
                f"{path}: observation.shapes has keys {sorted(shapes)}, but the env's observation "
                f"space is {space}{trained}"
            )
        for key, shape in shapes.items():
            sub = space[key]
            if not isinstance(sub, spaces.Box) or sub.shape != shape:
                raise AgentLoadError(
                    f"{path}: observation.shapes.{key} is {list(shape)}, but the env's {key} is "
                    f"{sub}{trained}"
                )
    action = env.action_space
    if not isinstance(action, spaces.Box) or list(action.shape) != spec["action"]["shape"]:
        raise AgentLoadError(
            f"{path}: action.shape {spec['action']['shape']} does not match the env's action "
            f"space {action}{trained}"
        )
    for bound in ("low", "high"):
        mine = np.asarray(spec["action"][bound], dtype=np.float32)
        theirs = np.asarray(getattr(action, bound), dtype=np.float32).reshape(-1)
        if not np.array_equal(mine, theirs):
            raise AgentLoadError(
                f"{path}: action.{bound} {mine.tolist()} does not match the env's action space "
                f"{bound} {theirs.tolist()}{trained}"
            )


# ============================================================================ exporting
@dataclass
class ExportReport:
    """What an export wrote and how closely it reproduces the SB3 model."""

    json_path: Path
    npz_path: Path
    max_abs_diff: float
    n_checked: int

    def __str__(self) -> str:
        return (
            f"wrote {self.json_path} and {self.npz_path.name}; on {self.n_checked} observations "
            f"its actions differ from the SB3 model's by at most {self.max_abs_diff:.2e}"
        )


def _module_name(module: Any) -> str:
    return f"{type(module).__module__}.{type(module).__qualname__}"


def _activation_record(module: Any) -> dict[str, Any]:
    from torch import nn

    kind = type(module)
    simple = {nn.Tanh: "tanh", nn.ReLU: "relu", nn.Sigmoid: "sigmoid", nn.SiLU: "silu"}
    if kind in simple:
        return {"name": simple[kind]}
    if kind is nn.ELU:
        return {"name": "elu", "alpha": float(module.alpha)}
    if kind is nn.LeakyReLU:
        return {"name": "leaky_relu", "negative_slope": float(module.negative_slope)}
    if kind is nn.GELU:
        return {"name": "gelu", "approximate": str(module.approximate)}
    raise ExportError(f"cannot export the activation {_module_name(module)}")


def _mlp_layers(modules: Sequence[Any], head: Any, where: str) -> list[tuple[Any, dict | None]]:
    """(Linear, activation record or None) of an SB3 MLP (Linear/activation pairs) plus its head."""
    from torch import nn

    layers: list[list[Any]] = []
    for module in modules:
        if type(module) is nn.Linear:
            layers.append([module, None])
        elif layers and layers[-1][1] is None:
            layers[-1][1] = _activation_record(module)
        else:
            raise ExportError(
                f"cannot export {where}: {_module_name(module)} does not follow a Linear layer"
            )
    if type(head) is not nn.Linear:
        raise ExportError(f"cannot export {where}: its output layer is {_module_name(head)}")
    layers.append([head, None])
    for linear, _ in layers:
        if linear.bias is None:
            raise ExportError(f"cannot export {where}: a Linear layer without bias")
    return [(linear, activation) for linear, activation in layers]


def _features_record(extractor: Any, observation_space: spaces.Space) -> dict[str, Any]:
    from stable_baselines3.common.torch_layers import CombinedExtractor, FlattenExtractor
    from torch import nn

    from baselines.rl.agents import GoalErrorExtractor

    kind = type(extractor)
    if isinstance(observation_space, spaces.Dict):
        for key, sub in observation_space.spaces.items():
            if not isinstance(sub, spaces.Box):
                raise ExportError(f"cannot export: observation {key!r} is {sub}, not a Box")
    elif not isinstance(observation_space, spaces.Box):
        raise ExportError(f"cannot export: the observation space {observation_space} is not a Box")
    if kind is FlattenExtractor and isinstance(observation_space, spaces.Box):
        return {"keys": None, "goal_error": None}
    if kind is CombinedExtractor:
        for key, module in extractor.extractors.items():
            if type(module) is not nn.Flatten:
                raise ExportError(f"cannot export: observation {key!r} goes through {module}")
        return {"keys": list(extractor.extractors), "goal_error": None}
    if kind is GoalErrorExtractor:
        return {
            "keys": list(extractor.keys),
            "goal_error": {
                "desired": "desired_goal",
                "achieved": "achieved_goal",
                "scale": float(extractor.error_scale),
            },
        }
    raise ExportError(f"cannot export the features extractor {_module_name(extractor)}")


def actor_record(
    model: BaseAlgorithm, vecnormalize: VecNormalize | None
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The JSON record (without weights and source) and the arrays of `model`'s actor."""
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.distributions import DiagGaussianDistribution

    policy = model.policy
    if isinstance(model, PPO):
        algo = "ppo"
        if getattr(policy, "use_sde", False) or policy.squash_output:
            raise ExportError("cannot export a PPO policy with gSDE or squashed output")
        if not isinstance(policy.action_dist, DiagGaussianDistribution):
            raise ExportError(
                f"cannot export a PPO policy with {type(policy.action_dist).__name__}"
            )
        extractor = policy.pi_features_extractor
        layers = _mlp_layers(
            list(policy.mlp_extractor.policy_net), policy.action_net, "the PPO policy network"
        )
        squash = None
    elif isinstance(model, SAC):
        algo = "sac"
        actor = policy.actor
        if actor.use_sde:
            raise ExportError("cannot export a SAC actor with gSDE")
        extractor = actor.features_extractor
        layers = _mlp_layers(list(actor.latent_pi), actor.mu, "the SAC actor")
        squash = "tanh"
    else:
        raise ExportError(f"cannot export a {type(model).__name__} model; valid: PPO, SAC")

    observation_space = model.observation_space
    action_space = model.action_space
    if not isinstance(action_space, spaces.Box):
        raise ExportError(f"cannot export: the action space {action_space} is not a Box")
    if not (np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))):
        raise ExportError(f"cannot export: the action space {action_space} is unbounded")
    if isinstance(observation_space, spaces.Dict):
        observation: dict[str, Any] = {
            "type": "Dict",
            "shapes": {key: list(sub.shape) for key, sub in observation_space.spaces.items()},
        }
    else:
        observation = {"type": "Box", "shape": list(observation_space.shape)}

    arrays: dict[str, np.ndarray] = {}
    normalization = None
    normalized_keys = getattr(vecnormalize, "norm_obs_keys", None)
    if isinstance(observation_space, spaces.Dict) and not normalized_keys:
        vecnormalize = None  # a Dict observation with no key normalised: nothing to apply
    if vecnormalize is not None and vecnormalize.norm_obs:
        if isinstance(observation_space, spaces.Dict):
            keys: list[str] | None = list(vecnormalize.norm_obs_keys)
            statistics = {key: vecnormalize.obs_rms[key] for key in keys}
        else:
            keys = None
            statistics = {None: vecnormalize.obs_rms}
        for key, rms in statistics.items():
            prefix = _statistics_prefix(key)
            arrays[f"{prefix}.mean"] = np.asarray(rms.mean, dtype="<f8")
            arrays[f"{prefix}.var"] = np.asarray(rms.var, dtype="<f8")
        normalization = {
            "keys": keys,
            "epsilon": float(vecnormalize.epsilon),
            "clip_obs": float(vecnormalize.clip_obs),
        }
    layer_records = []
    for i, (linear, activation) in enumerate(layers):
        arrays[f"layers.{i}.weight"] = linear.weight.detach().cpu().numpy().astype("<f4")
        arrays[f"layers.{i}.bias"] = linear.bias.detach().cpu().numpy().astype("<f4")
        layer_records.append(
            {
                "in_features": int(linear.in_features),
                "out_features": int(linear.out_features),
                "activation": activation,
            }
        )
    record = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "algo": algo,
        "policy_class": _module_name(policy),
        "observation": observation,
        "normalization": normalization,
        "features": _features_record(extractor, observation_space),
        "layers": layer_records,
        "action": {
            "shape": list(action_space.shape),
            "low": [float(v) for v in np.asarray(action_space.low, np.float32).reshape(-1)],
            "high": [float(v) for v in np.asarray(action_space.high, np.float32).reshape(-1)],
            "squash": squash,
        },
    }
    return record, arrays


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An .npz (stored, fixed timestamps): the same weights give the same bytes and SHA-256."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_STORED) as archive:
        for name in sorted(arrays):
            member = io.BytesIO()
            np.lib.format.write_array(
                member, np.ascontiguousarray(arrays[name]), allow_pickle=False
            )
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            archive.writestr(info, member.getvalue())
    return buffer.getvalue()


def export_sb3(
    model: BaseAlgorithm,
    vecnormalize: VecNormalize | None,
    out: str | Path,
    source: dict[str, Any] | None = None,
    check: int = 256,
    seed: int = 0,
) -> ExportReport:
    """Write `model`'s deterministic actor to OUT/actor.json + OUT/actor.npz, then check it.

    The check loads the files back through `load_exported` and compares its actions with
    `model.predict(deterministic=True)` on `check` observations sampled from the model's
    observation space; a difference above TOLERANCE removes the files and raises ExportError.
    """
    from baselines.rl.training import atomic_write

    record, arrays = actor_record(model, vecnormalize)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data = _npz_bytes(arrays)
    record["weights"] = {"file": ACTOR_NPZ, "sha256": hashlib.sha256(data).hexdigest()}
    record["source"] = {key: (source or {}).get(key) for key in _SOURCE_KEYS}
    unknown = sorted(set(source or {}) - set(_SOURCE_KEYS))
    if unknown:
        raise ValueError(f"unknown source key(s) {unknown}; valid: {list(_SOURCE_KEYS)}")
    npz_path, json_path = out / ACTOR_NPZ, out / ACTOR_JSON
    atomic_write(npz_path, lambda temporary: Path(temporary).write_bytes(data))
    text = json.dumps(record, indent=2, allow_nan=False) + "\n"
    atomic_write(json_path, lambda temporary: Path(temporary).write_text(text))
    difference = 0.0
    if check > 0:
        try:
            difference = compare_with_sb3(
                load_exported(json_path), model, vecnormalize, check, seed
            )
        except BaseException:
            json_path.unlink(missing_ok=True)
            npz_path.unlink(missing_ok=True)
            raise
        if not difference < TOLERANCE:
            json_path.unlink(missing_ok=True)
            npz_path.unlink(missing_ok=True)
            raise ExportError(
                f"the exported actor's actions differ from the SB3 model's by {difference:.3g} "
                f"(> {TOLERANCE}); nothing was written"
            )
    return ExportReport(json_path, npz_path, difference, check)


def sample_observations(space: spaces.Space, n: int, seed: int = 0) -> Any:
    """`n` observations of `space` as one batch (a dict of stacked arrays for a Dict space)."""
    space = _copy_space(space)
    space.seed(seed)
    samples = [space.sample() for _ in range(n)]
    if isinstance(space, spaces.Dict):
        return {key: np.stack([sample[key] for sample in samples]) for key in space.spaces}
    return np.stack(samples)


def _copy_space(space: spaces.Space) -> spaces.Space:
    if isinstance(space, spaces.Dict):
        return spaces.Dict({key: _copy_space(sub) for key, sub in space.spaces.items()})
    return spaces.Box(space.low, space.high, space.shape, space.dtype)


def compare_with_sb3(
    policy: ExportedPolicy,
    model: BaseAlgorithm,
    vecnormalize: VecNormalize | None,
    observations: Any,
    seed: int = 0,
) -> float:
    """max |exported action - SB3 deterministic action| over `observations`: a batch, or a count
    of observations to sample from the model's observation space (the normalised entries drawn
    from the training statistics, mean + std * N(0, 1), so that the network sees what it was
    trained on rather than inputs clipped at clip_obs)."""
    if isinstance(observations, int):
        observations = sample_observations(model.observation_space, observations, seed)
        if vecnormalize is not None and vecnormalize.norm_obs:
            observations = _like_training(observations, vecnormalize, seed)
    normalized = observations
    if vecnormalize is not None:
        normalized = vecnormalize.normalize_obs(
            {k: np.asarray(v) for k, v in observations.items()}
            if isinstance(observations, dict)
            else observations
        )
    expected, _ = model.predict(normalized, deterministic=True)
    actual, _ = policy.predict(observations, deterministic=True)
    if actual.shape != expected.shape or actual.dtype != expected.dtype:
        raise ExportError(
            f"the exported actor returns {actual.dtype}{actual.shape}, the SB3 model "
            f"{expected.dtype}{expected.shape}"
        )
    return float(np.max(np.abs(actual.astype(np.float64) - expected.astype(np.float64))))


def _like_training(observations: Any, vecnormalize: VecNormalize, seed: int) -> Any:
    rng = np.random.default_rng(seed)

    def draw(rms: Any, like: np.ndarray) -> np.ndarray:
        z = rng.standard_normal(like.shape)
        return (rms.mean + np.sqrt(rms.var) * z).astype(like.dtype)

    if isinstance(observations, dict):
        drawn = dict(observations)
        for key in vecnormalize.norm_obs_keys:
            drawn[key] = draw(vecnormalize.obs_rms[key], observations[key])
        return drawn
    return draw(vecnormalize.obs_rms, observations)


def export_agent(
    path: str | Path, out: str | Path, algo: str | None = None, check: int = 256
) -> ExportReport:
    """Export the SB3 agent at `path` (a run directory or a model .zip) to OUT.

    Loading `path` unpickles it (the model zip and vecnormalize.pkl): export only what you trust.
    The run's run.json is copied to OUT when OUT has none, so that `baselines.evaluate` finds the
    env kwargs the agent was trained with.
    """
    from baselines.rl.agents import (
        RUN_INFO_ATTRIBUTE,
        load_sb3,
        resolve_agent_path,
        trained_algo,
    )

    if algo is None:
        algo = trained_algo(resolve_agent_path(path)[0])
        if algo is None:
            raise ExportError(f"{path}: cannot tell which algorithm trained it; pass --algo")
    model, vecnormalize, model_path, _ = load_sb3(algo, path)
    run = getattr(model, RUN_INFO_ATTRIBUTE, None) or {}
    source = {
        "model_file": model_path.name,
        "model_sha256": _sha256(model_path),
        "num_timesteps": int(model.num_timesteps),
        "env_id": run.get("env_id"),
        "env_kwargs": run.get("env_kwargs"),
        "versions": _versions(),
    }
    report = export_sb3(model, vecnormalize, out, source=source, check=check)
    out = Path(out)
    if not (out / "run.json").exists():
        for candidate in (model_path.parent / "run.json", model_path.parent.parent / "run.json"):
            if candidate.is_file():
                shutil.copyfile(candidate, out / "run.json")
                break
    return report


def _versions() -> dict[str, str]:
    import stable_baselines3
    import torch

    return {
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "numpy": np.__version__,
    }


# ================================================================================== CLI
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.rl.export",
        description="Export a trained SB3 agent to actor.json + actor.npz, a format that loads "
        "without unpickling (load it with --policy ALGO:OUT or exported:OUT).",
    )
    parser.add_argument("sb3_path", help="a training run directory or a model .zip (trusted)")
    parser.add_argument("out", help="directory to write actor.json and actor.npz into")
    parser.add_argument("--algo", default=None, help="ppo or sac (default: read from the model)")
    parser.add_argument(
        "--check",
        type=int,
        default=256,
        help="observations on which to compare the export with the SB3 model (default 256)",
    )
    args = parser.parse_args(argv)
    try:
        report = export_agent(args.sb3_path, args.out, args.algo, args.check)
    except (AgentLoadError, ExportError, FileNotFoundError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    spec = json.loads(report.json_path.read_text())
    print(report)
    print(
        f"load it without unpickling: --policy {spec['algo']}:{args.out} (or exported:{args.out}, "
        "which never falls back to the SB3 files)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())


__all__ = [
    "ACTOR_JSON",
    "ACTOR_NPZ",
    "EXPORTED_ALGO",
    "AgentLoadError",
    "ExportError",
    "ExportReport",
    "ExportedPolicy",
    "actor_record",
    "compare_with_sb3",
    "export_agent",
    "export_sb3",
    "find_exported",
    "load_exported",
    "sample_observations",
]
