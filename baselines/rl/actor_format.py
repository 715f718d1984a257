"""The weights-only file format of a trained actor, and its strict, pickle-free readers.

Why: a Stable-Baselines3 model.zip holds cloudpickled Python objects (the policy class, the
schedules, the spaces) and vecnormalize.pkl is a pickle, so loading either from a stranger can run
arbitrary code. An exported actor is plain data, two files side by side:

    actor.json   the architecture and the observation normalisation (schema below)
    actor.npz    the tensors: .npy arrays in a zip, each header checked against actor.json
                 before it is read with numpy's reader and allow_pickle=False

This module reads and validates both files (`read_spec`, `read_arrays`, `check_env`); the numpy
forward pass behind the `Policy` interface is `baselines.rl.exported_policy`, and the writer that
turns an SB3 model into these files is `baselines.rl.export`. numpy and gymnasium only.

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

import hashlib
import json
import math
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from baselines.rundir import AgentLoadError

FORMAT = "arm_envs.actor"
FORMAT_VERSION = 1
ACTOR_JSON = "actor.json"
ACTOR_NPZ = "actor.npz"
#: the algorithm name of `exported:PATH`: the exported format only, never a pickle
EXPORTED_ALGO = "exported"
#: bounds on what a file may ask the loader to allocate (a 64x64 actor has about 6k parameters)
MAX_JSON_BYTES = 1 << 20
MAX_PARAMETERS = 50_000_000

#: activation name -> the parameters its record holds besides "name"
ACTIVATION_PARAMETERS: dict[str, tuple[str, ...]] = {
    "tanh": (),
    "relu": (),
    "sigmoid": (),
    "silu": (),
    "elu": ("alpha",),
    "leaky_relu": ("negative_slope",),
    "gelu": ("approximate",),
}
#: the keys of the "source" record, each of which may be null
SOURCE_KEYS = ("model_file", "model_sha256", "num_timesteps", "env_id", "env_kwargs", "versions")


def statistics_prefix(key: str | None) -> str:
    """The array-name prefix of the normalisation statistics of observation `key` (None: Box)."""
    return "obs_rms" if key is None else f"obs_rms.{key}"


def find_exported(path: str | Path) -> Path | None:
    """The actor.json that `path` names (the file, or a directory holding one), else None."""
    path = Path(path)
    if path.is_dir():
        candidate = path / ACTOR_JSON
        return candidate if candidate.is_file() else None
    if path.suffix == ".json" and path.is_file():
        return path
    return None


def file_sha256(path: Path) -> str:
    """The SHA-256 (hex) of the file at `path`, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with path.open("rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


class _Fields:
    """Strict readers for the JSON: every error names the file and the field.

    Each takes `value`, a parsed JSON value of any type, and returns it once it is the kind the
    field needs.
    """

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


def read_spec(path: Path) -> dict[str, Any]:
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
    top: tuple[str, ...]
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
                list(ACTIVATION_PARAMETERS),
            )
            f.object(activation, f"{where}.activation", ("name", *ACTIVATION_PARAMETERS[name]))
            if name == "gelu":
                f.string(
                    activation["approximate"], f"{where}.activation.approximate", ("none", "tanh")
                )
            for parameter in ACTIVATION_PARAMETERS[name]:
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
    source = f.object(record["source"], "source", SOURCE_KEYS)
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
    return sorted({p for parameters in ACTIVATION_PARAMETERS.values() for p in parameters})


def expected_arrays(spec: dict[str, Any]) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """name -> (shape, dtype) of every array actor.npz must hold, and nothing else."""
    expected: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
    normalization = spec["normalization"]
    if normalization is not None:
        for key in normalization["keys"] or [None]:
            shape = spec["_obs_shapes"][key]
            prefix = statistics_prefix(key)
            expected[f"{prefix}.mean"] = (shape, np.dtype("<f8"))
            expected[f"{prefix}.var"] = (shape, np.dtype("<f8"))
    for i, layer in enumerate(spec["layers"]):
        expected[f"layers.{i}.weight"] = (
            (layer["out_features"], layer["in_features"]),
            np.dtype("<f4"),
        )
        expected[f"layers.{i}.bias"] = ((layer["out_features"],), np.dtype("<f4"))
    return expected


def read_arrays(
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


def spaces_of(spec: dict[str, Any]) -> tuple[spaces.Space, spaces.Box]:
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


def check_env(spec: dict[str, Any], env: gym.Env, path: Path) -> None:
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


__all__ = [
    "ACTIVATION_PARAMETERS",
    "ACTOR_JSON",
    "ACTOR_NPZ",
    "EXPORTED_ALGO",
    "FORMAT",
    "FORMAT_VERSION",
    "SOURCE_KEYS",
    "AgentLoadError",
    "check_env",
    "expected_arrays",
    "file_sha256",
    "find_exported",
    "read_arrays",
    "read_spec",
    "spaces_of",
    "statistics_prefix",
]
