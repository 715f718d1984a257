"""An actor exported to ONNX (model.onnx) as a `Policy`, run by onnxruntime: no torch, no SB3.

`load_onnx(path, env)` reads model.onnx (`path` is the file or a directory holding it), checks that
it is a plain inference graph of standard ONNX operators with every tensor inside the file, and
returns a `Policy` whose `predict` takes the env's raw observations and returns SB3's deterministic
action (`baselines.rl.export` writes the file and checks that equality).

The file (format "arm_envs.onnx_policy", version 1):

    inputs     one per observation entry, named by its key ("observation" for a Box space), of the
               space's dtype (float64 for arm_envs) and shape (batch, *shape), batch dynamic
    output     "action": float32 (batch, *action_shape), inside the action space's bounds
    graph      the VecNormalize step as training applied it (x <- clip((x - mean) / sqrt(var + eps),
               -clip_obs, clip_obs) in float64 for the normalised keys, then float32), the
               features (GoalErrorPolicy appends 10 * (desired - achieved)), the actor network, and
               the step SB3's predict takes after it: PPO clips the Gaussian mean to the bounds;
               SAC rescales tanh(mean) from [-1, 1] to the bounds
    metadata   metadata_props, each a string: arm_envs.format, arm_envs.format_version,
               arm_envs.algo ("ppo" | "sac"), arm_envs.observation (JSON: {"type": "Dict",
               "shapes": {key: [dims]}} or {"type": "Box", "shape": [dims]}), arm_envs.action
               (JSON: {"shape", "low", "high"}) are required; arm_envs.normalization (JSON, for the
               reader: the statistics themselves are graph constants), arm_envs.env_id,
               arm_envs.env_kwargs (JSON object), arm_envs.control_mode and arm_envs.source
               (JSON: model_file, model_sha256, num_timesteps, versions) say where it came from;
               baselines.rl.export always writes env_id, env_kwargs and control_mode

Loading into an env checks more than the spaces, since torque, torque_gravcomp, joint_position
and joint_delta all take 7 numbers in [-1, 1]: the file must record a control mode, equal to the
env's (a file without one is refused for an env that has a control mode; load it with env=None
to get the file's own spaces); the env's id must be the recorded env_id (where the env has a
spec); and the kwargs that scale the action in that mode (frame_skip in every mode, ee_max_step
in ee_delta, joint_max_step in joint_delta, kp and kd in the position modes:
`ACTION_SCALING_KWARGS`) must equal the recorded env_kwargs' values, a key the file does not
record standing for the env id's registered default.

Why loading a stranger's file runs none of their code: the file is parsed as protobuf (no pickle,
no import); models with operators outside the standard domains ("", "ai.onnx", "ai.onnx.ml"),
with local functions or training graphs, and with tensors stored outside the file (external data
names arbitrary paths) are refused before `onnx.checker` validates the rest; the session gets the
bytes that were checked (not the path), the CPU provider only and no custom-op library. Every
refusal is an AgentLoadError naming the file and what was wrong.

numpy, gymnasium, onnx and onnxruntime only (`pip install -e ".[onnx]"`).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NoReturn, cast

import gymnasium as gym
import numpy as np
import onnx
import onnxruntime as ort
from google.protobuf.message import DecodeError
from gymnasium import spaces

from baselines.policy import Observation, Policy, _entries, _entry_shapes
from baselines.rundir import (
    MAX_ONNX_BYTES,
    ONNX_FILE,
    AgentLoadError,
    agent_export,
    load_json_bounded,
)

FORMAT = "arm_envs.onnx_policy"
FORMAT_VERSION = 1
#: the prefix of this project's metadata_props keys
META = "arm_envs."
REQUIRED_METADATA = ("format", "format_version", "algo", "observation", "action")
OPTIONAL_METADATA = ("normalization", "env_id", "env_kwargs", "control_mode", "source")
ALGOS = ("ppo", "sac")
#: the operator domains of the ONNX standard, whose operators onnxruntime implements itself
STANDARD_DOMAINS = ("", "ai.onnx", "ai.onnx.ml")
ACTION_OUTPUT = "action"
#: per control mode, the env kwargs that change what an action means (its scale, the gains that
#: turn it into torque, how long it is held: frame_skip physics steps): they must be the ones the
#: actor was trained with
ACTION_SCALING_KWARGS: dict[str, tuple[str, ...]] = {
    "torque": ("frame_skip",),
    "torque_gravcomp": ("frame_skip",),
    "joint_position": ("frame_skip", "kp", "kd"),
    "joint_delta": ("frame_skip", "joint_max_step", "kp", "kd"),
    "ee_delta": ("frame_skip", "ee_max_step", "kp", "kd"),
}
#: the largest file this loader reads (a 64x64 actor is about 30 kB)
MAX_BYTES = MAX_ONNX_BYTES
_DTYPES: dict[int, np.dtype] = {
    onnx.TensorProto.FLOAT: np.dtype(np.float32),
    onnx.TensorProto.DOUBLE: np.dtype(np.float64),
}


# ======================================================================= checking the file
def _fail(path: Path, message: str) -> NoReturn:
    raise AgentLoadError(f"{path}: {message}")


def all_graphs(graph: onnx.GraphProto) -> Iterator[onnx.GraphProto]:
    """`graph` and every subgraph of its nodes (If/Loop/Scan bodies), depth first."""
    yield graph
    for node in graph.node:
        for attribute in node.attribute:
            if attribute.type == onnx.AttributeProto.GRAPH:
                yield from all_graphs(attribute.g)
            elif attribute.type == onnx.AttributeProto.GRAPHS:
                for sub in attribute.graphs:
                    yield from all_graphs(sub)


def _tensors(graph: onnx.GraphProto) -> Iterator[tuple[str, onnx.TensorProto]]:
    """(where, tensor) of every tensor stored in `graph`: initializers and node attributes."""
    for tensor in graph.initializer:
        yield f"initializer {tensor.name!r}", tensor
    for sparse in graph.sparse_initializer:
        yield f"sparse initializer {sparse.values.name!r}", sparse.values
        yield f"sparse initializer {sparse.values.name!r}", sparse.indices
    for node in graph.node:
        for attribute in node.attribute:
            where = f"attribute {attribute.name!r} of node {node.name or node.op_type!r}"
            if attribute.type == onnx.AttributeProto.TENSOR:
                yield where, attribute.t
            elif attribute.type == onnx.AttributeProto.TENSORS:
                for tensor in attribute.tensors:
                    yield where, tensor
            elif attribute.type == onnx.AttributeProto.SPARSE_TENSOR:
                yield where, attribute.sparse_tensor.values
                yield where, attribute.sparse_tensor.indices
            elif attribute.type == onnx.AttributeProto.SPARSE_TENSORS:
                for sparse in attribute.sparse_tensors:
                    yield where, sparse.values
                    yield where, sparse.indices


def check_model_safety(model: onnx.ModelProto, path: Path) -> None:
    """Refuse what could make onnxruntime run code or read files that are not this file's.

    Operators outside the standard domains would need a custom-op library (native code of the
    author's); local functions and training graphs are not what an exported actor holds; an
    external-data tensor names a file path to read. Then `onnx.checker` validates the graph
    (operator schemas, types, shapes) so that a malformed file fails here, not mid-episode.
    """
    if len(model.training_info):
        _fail(path, "holds a training graph (training_info); expected an inference model only")
    if len(model.functions):
        names = sorted(f"{function.domain}.{function.name}" for function in model.functions)
        _fail(
            path,
            f"defines local functions {names}; expected a plain graph of standard ONNX operators",
        )
    for graph in all_graphs(model.graph):
        for node in graph.node:
            if node.domain not in STANDARD_DOMAINS:
                _fail(
                    path,
                    f"node {node.name or node.op_type!r} uses the operator "
                    f"{node.domain}.{node.op_type}, outside the standard ONNX domains "
                    f"{list(STANDARD_DOMAINS)}; custom operators need native code of the "
                    "author's and are not loaded",
                )
        for where, tensor in _tensors(graph):
            if tensor.data_location == onnx.TensorProto.EXTERNAL or len(tensor.external_data):
                location = {entry.key: entry.value for entry in tensor.external_data}
                _fail(
                    path,
                    f"{where} is stored outside the file (external data, location "
                    f"{location.get('location')!r}); expected every tensor inside the .onnx file",
                )
    for opset in model.opset_import:
        if opset.domain not in STANDARD_DOMAINS:
            _fail(
                path,
                f"imports the operator set {opset.domain!r} (version {opset.version}); this "
                f"loader runs only the standard ONNX domains {list(STANDARD_DOMAINS)}",
            )
    try:
        onnx.checker.check_model(model, full_check=True)
    except (onnx.checker.ValidationError, onnx.shape_inference.InferenceError) as error:
        _fail(path, f"not a valid ONNX model ({str(error).strip().splitlines()[0]})")


def _json(path: Path, key: str, text: str) -> Any:
    """A metadata value's JSON: strict (no NaN / Infinity), its nesting bounded."""
    try:
        return load_json_bounded(text, f"metadata {META}{key}", constants=False)
    except AgentLoadError as error:
        _fail(path, str(error))


def _shape(path: Path, field: str, value: Any) -> tuple[int, ...]:
    if (
        not isinstance(value, list)
        or not value
        or not all(isinstance(d, int) and not isinstance(d, bool) and d >= 1 for d in value)
    ):
        _fail(
            path, f"metadata {field}: expected a non-empty list of positive integers, got {value!r}"
        )
    return tuple(value)


def read_metadata(model: onnx.ModelProto, path: Path) -> dict[str, Any]:
    """The arm_envs metadata_props, parsed and validated (JSON values decoded)."""
    props: dict[str, str] = {}
    for prop in model.metadata_props:
        if prop.key in props:
            _fail(path, f"metadata key {prop.key!r} appears twice")
        props[prop.key] = prop.value
    ours = {key[len(META) :]: value for key, value in props.items() if key.startswith(META)}
    if not ours:
        _fail(
            path,
            f"has no {META}* metadata: not an actor exported by baselines.rl.export "
            "(python -m baselines.rl.export RUN_DIR writes one)",
        )
    unknown = sorted(set(ours) - set(REQUIRED_METADATA) - set(OPTIONAL_METADATA))
    if unknown:
        valid = sorted(META + key for key in (*REQUIRED_METADATA, *OPTIONAL_METADATA))
        _fail(path, f"unknown metadata key(s) {[META + key for key in unknown]}; valid: {valid}")
    missing = [META + key for key in REQUIRED_METADATA if key not in ours]
    if missing:
        _fail(path, f"missing metadata key(s) {missing}")
    if ours["format"] != FORMAT:
        _fail(path, f"metadata {META}format: expected {FORMAT!r}, got {ours['format']!r}")
    if ours["format_version"] != str(FORMAT_VERSION):
        _fail(
            path,
            f"metadata {META}format_version: this loader reads {FORMAT_VERSION}, "
            f"got {ours['format_version']!r}",
        )
    if ours["algo"] not in ALGOS:
        _fail(path, f"metadata {META}algo: unknown value {ours['algo']!r}; valid: {list(ALGOS)}")
    meta: dict[str, Any] = {"algo": ours["algo"]}

    observation = _json(path, "observation", ours["observation"])
    field = f"{META}observation"
    if isinstance(observation, dict) and observation.get("type") == "Dict":
        shapes = observation.get("shapes")
        if set(observation) != {"type", "shapes"} or not isinstance(shapes, dict) or not shapes:
            _fail(path, f"metadata {field}: expected {{'type': 'Dict', 'shapes': {{key: [dims]}}}}")
        meta["shapes"] = {
            key: _shape(path, f"{field}.shapes.{key}", v) for key, v in shapes.items()
        }
        meta["dict"] = True
    elif isinstance(observation, dict) and observation.get("type") == "Box":
        if set(observation) != {"type", "shape"}:
            _fail(path, f"metadata {field}: expected {{'type': 'Box', 'shape': [dims]}}")
        meta["shapes"] = {"observation": _shape(path, f"{field}.shape", observation["shape"])}
        meta["dict"] = False
    else:
        _fail(path, f"metadata {field}: expected a Dict or Box description, got {observation!r}")

    action = _json(path, "action", ours["action"])
    field = f"{META}action"
    if not isinstance(action, dict) or set(action) != {"shape", "low", "high"}:
        _fail(path, f"metadata {field}: expected an object with keys shape, low, high")
    shape = _shape(path, f"{field}.shape", action["shape"])
    bounds = {}
    for bound in ("low", "high"):
        values = action[bound]
        if (
            not isinstance(values, list)
            or len(values) != int(np.prod(shape))
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
        ):
            _fail(path, f"metadata {field}.{bound}: expected {int(np.prod(shape))} numbers")
        bounds[bound] = np.asarray(values, dtype=np.float32).reshape(shape)
    if not (np.all(np.isfinite(bounds["low"])) and np.all(bounds["low"] < bounds["high"])):
        _fail(path, f"metadata {field}: low must be finite and below high in every dimension")
    meta["action_shape"], meta["low"], meta["high"] = shape, bounds["low"], bounds["high"]

    for key in ("normalization", "env_kwargs", "source"):
        meta[key] = _json(path, key, ours[key]) if key in ours else None
    for key in ("env_kwargs", "source"):
        if meta[key] is not None and not isinstance(meta[key], dict):
            _fail(path, f"metadata {META}{key}: expected a JSON object, got {meta[key]!r}")
    meta["env_id"] = ours.get("env_id") or None
    meta["control_mode"] = ours.get("control_mode") or None
    return meta


def _signature(model: onnx.ModelProto, meta: dict[str, Any], path: Path) -> dict[str, np.dtype]:
    """The graph's inputs must be the observation entries and its one output the action:
    returns input name -> the dtype it takes."""
    initializers = {tensor.name for tensor in model.graph.initializer}
    inputs = {i.name: i for i in model.graph.input if i.name not in initializers}
    shapes = meta["shapes"]
    if set(inputs) != set(shapes):
        _fail(
            path,
            f"the graph's inputs are {sorted(inputs)}, but {META}observation describes "
            f"{sorted(shapes)}",
        )
    dtypes = {}
    for name, value in inputs.items():
        tensor = value.type.tensor_type
        if tensor.elem_type not in _DTYPES:
            _fail(
                path,
                f"input {name!r} is {onnx.helper.tensor_dtype_to_np_dtype(tensor.elem_type)}, "
                "expected float32 or float64",
            )
        dims = [d.dim_value if d.HasField("dim_value") else None for d in tensor.shape.dim]
        if dims[1:] != list(shapes[name]):
            _fail(
                path,
                f"input {name!r} has shape {dims}, expected (batch, *{list(shapes[name])})",
            )
        dtypes[name] = _DTYPES[tensor.elem_type]
    outputs = list(model.graph.output)
    if [o.name for o in outputs] != [ACTION_OUTPUT]:
        _fail(path, f"the graph's outputs are {[o.name for o in outputs]}, expected ['action']")
    tensor = outputs[0].type.tensor_type
    dims = [d.dim_value if d.HasField("dim_value") else None for d in tensor.shape.dim]
    if tensor.elem_type != onnx.TensorProto.FLOAT or dims[1:] != list(meta["action_shape"]):
        _fail(
            path,
            f"output 'action' is {onnx.helper.tensor_dtype_to_np_dtype(tensor.elem_type)} "
            f"{dims}, expected float32 (batch, *{list(meta['action_shape'])})",
        )
    return dtypes


def _spaces(meta: dict[str, Any]) -> tuple[spaces.Space, spaces.Box]:
    boxes: dict[str, spaces.Space] = {
        key: spaces.Box(-np.inf, np.inf, shape, np.float64) for key, shape in meta["shapes"].items()
    }
    observation: spaces.Space = spaces.Dict(boxes) if meta["dict"] else boxes["observation"]
    return observation, spaces.Box(meta["low"], meta["high"], dtype=np.float32)


def check_env(meta: dict[str, Any], env: gym.Env, path: Path) -> None:
    """The env must be one the actor was exported for: observation keys and shapes, action shape
    and bounds, the control mode (which the file must record when the env has one), the env id
    and the action-scaling kwargs (see the module docstring)."""
    trained = ""
    if meta["env_id"]:
        trained = (
            f" (exported from a model trained on {meta['env_id']} with env_kwargs "
            f"{meta['env_kwargs'] or {}})"
        )
    space = env.observation_space
    if meta["dict"] != isinstance(space, spaces.Dict):
        kind = "Dict" if meta["dict"] else "Box"
        _fail(path, f"a {kind} observation {meta['shapes']}, but the env's is {space}{trained}")
    try:
        env_shapes = _entry_shapes(space)
    except TypeError:
        _fail(path, f"the env's observation space {space} is not made of Boxes{trained}")
    if env_shapes != meta["shapes"]:
        _fail(
            path,
            f"observation shapes {meta['shapes']} do not match the env's observation space "
            f"{space}{trained}",
        )
    # Spaces alone do not tell torque, torque_gravcomp, joint_position and joint_delta apart
    # (7 numbers in [-1, 1] each): the file must say which mode its actions are for.
    mode = getattr(env.unwrapped, "control_mode", None)
    if isinstance(mode, str) and not meta["control_mode"]:
        _fail(
            path,
            f"records no {META}control_mode, so it cannot be checked against the env's "
            f"({mode!r}; torque, torque_gravcomp, joint_position and joint_delta share one action "
            "space); re-export it with python -m baselines.rl.export, which records the mode",
        )
    if meta["control_mode"] and isinstance(mode, str) and mode != meta["control_mode"]:
        _fail(
            path,
            f"exported for control_mode {meta['control_mode']!r}, but the env runs {mode!r}"
            f"{trained}",
        )
    action = env.action_space
    if not isinstance(action, spaces.Box) or action.shape != meta["action_shape"]:
        _fail(
            path,
            f"action shape {list(meta['action_shape'])} does not match the env's action space "
            f"{action}{trained}",
        )
    for bound in ("low", "high"):
        theirs = np.asarray(getattr(action, bound), dtype=np.float32)
        if not np.array_equal(meta[bound], theirs):
            _fail(
                path,
                f"action {bound} {meta[bound].tolist()} does not match the env's action space "
                f"{bound} {theirs.tolist()}{trained}",
            )
    spec = getattr(env.unwrapped, "spec", None) or env.spec
    if spec is None or not meta["env_id"]:
        return  # (an env made without gym.make, or a file without an env id: nothing to compare)
    env_id = str(meta["env_id"]).split(":")[-1]
    if spec.id.split(":")[-1] != env_id:
        _fail(path, f"exported for {meta['env_id']}, but the env is {spec.id}{trained}")
    recorded = meta["env_kwargs"] or {}
    try:
        defaults = gym.spec(env_id).kwargs
    except gym.error.Error:
        defaults = {}
    for key in ACTION_SCALING_KWARGS.get(meta["control_mode"] or "", ()):
        if key not in spec.kwargs or (key not in recorded and key not in defaults):
            continue
        ours = recorded.get(key, defaults.get(key))
        if not _same_value(ours, spec.kwargs[key]):
            origin = "recorded" if key in recorded else "the registered default, unrecorded"
            _fail(
                path,
                f"exported for {key}={ours!r} ({origin}), but the env has "
                f"{key}={spec.kwargs[key]!r}: the same action means another motion{trained}",
            )


def _same_value(a: Any, b: Any) -> bool:
    """Whether two env kwargs are equal: None only equals None; numbers and per-joint lists
    compare as float arrays (300 equals 300.0, a number equals a list of it)."""
    if a is None or b is None:
        return a is None and b is None
    try:
        first, second = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float))
    except (TypeError, ValueError):
        return bool(a == b)
    return bool(np.array_equal(first, second))


# ================================================================================ the policy
class OnnxPolicy(Policy):
    """An exported actor run by onnxruntime, behind the `Policy` interface.

    `predict` takes raw env observations (one or a batch) and returns SB3's deterministic action,
    float32. The actors are feed-forward: `state` passes through, `episode_start` needs no action.
    Only the deterministic action is exported, so `deterministic=False` is an error rather than a
    silent change of behaviour; load the SB3 model.zip to sample.
    """

    def __init__(
        self,
        session: ort.InferenceSession,
        meta: dict[str, Any],
        dtypes: dict[str, np.dtype],
        observation_space: spaces.Space,
        action_space: spaces.Box,
        name: str,
    ) -> None:
        super().__init__(observation_space, action_space)
        self.session = session
        self.metadata = meta
        self.algo: str = meta["algo"]
        self.name = name
        self._dtypes = dtypes
        self._shapes = meta["shapes"]
        self._action_shape = meta["action_shape"]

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
        arrays, rows, batched = _entries(observation, self.observation_space, self._shapes)
        if episode_start is not None and np.asarray(episode_start).size != rows:
            raise ValueError(
                f"episode_start must have one entry per observation row ({rows}), "
                f"got shape {np.shape(episode_start)}"
            )
        feeds = {
            key: np.ascontiguousarray(arrays[key], dtype=self._dtypes[key]).reshape(rows, *shape)
            for key, shape in self._shapes.items()
        }
        (actions,) = self.session.run([ACTION_OUTPUT], feeds)
        actions = np.asarray(actions).reshape(rows, *self._action_shape)
        return (actions if batched else actions[0]), state

    def __repr__(self) -> str:
        return f"OnnxPolicy({self.name})"


def load_onnx(path: str | Path, env: gym.Env | None = None, threads: int = 1) -> OnnxPolicy:
    """The exported actor at `path` (a .onnx file, or a directory holding model.onnx) as a Policy.

    Runs none of the file's code (see the module docstring). Raises FileNotFoundError for a
    missing file and AgentLoadError, naming the file, for anything refused, malformed or not
    fitting `env`'s spaces. With `env=None` the spaces come from the file's metadata (unbounded
    observations). `threads`: onnxruntime's intra-op threads (one suits a small MLP best).
    """
    given = Path(path)
    # (a directory: its export as agent_export finds it, which refuses a broken one)
    file = (agent_export(given) or given / ONNX_FILE) if given.is_dir() else given
    if not file.is_file():
        hint = ""
        if given.is_dir():
            hint = (
                f" (the directory holds no {ONNX_FILE}: export a run with python -m "
                f"baselines.rl.export {given}, or load its SB3 files with ppo:PATH / sac:PATH if "
                "you trust them)"
            )
        elif os.path.lexists(file):
            _fail(file, "not a regular file (a directory, a dangling link, a device)")
        raise FileNotFoundError(f"ONNX policy not found: {file}{hint}")
    try:  # (read at most one byte past the bound: the file may grow, or lie in its size)
        with file.open("rb") as stream:
            data = stream.read(MAX_BYTES + 1)
    except OSError as error:
        _fail(file, f"cannot be read ({error})")
    return load_onnx_bytes(data, env, threads, file)


def load_onnx_bytes(
    data: bytes, env: gym.Env | None = None, threads: int = 1, name: str | Path = "<bytes>"
) -> OnnxPolicy:
    """`load_onnx` of a file's contents held in memory (the export checks its bytes before it
    writes them); `name` stands for the file in error messages and the policy's name."""
    file = Path(name)
    if len(data) > MAX_BYTES:
        _fail(file, f"{len(data)} bytes, larger than this loader reads ({MAX_BYTES})")
    try:
        model = onnx.load_model_from_string(data)
    except (DecodeError, ValueError, RuntimeError) as error:
        _fail(file, f"not an ONNX model ({type(error).__name__}: {error})")
    check_model_safety(model, file)
    meta = read_metadata(model, file)
    dtypes = _signature(model, meta, file)
    if env is None:
        observation_space, action_space = _spaces(meta)
    else:
        check_env(meta, env, file)
        observation_space, action_space = env.observation_space, cast(spaces.Box, env.action_space)
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    # The bytes checked above, parsed as ONNX (never as ORT's own format); no custom-op library
    # is registered, and the CPU provider only (others load plugin libraries).
    options.add_session_config_entry("session.load_model_format", "ONNX")
    try:
        session = ort.InferenceSession(data, options, providers=["CPUExecutionProvider"])
    except Exception as error:  # onnxruntime raises its own exception classes, not exported
        _fail(file, f"onnxruntime cannot load it ({type(error).__name__}: {error})")
    return OnnxPolicy(session, meta, dtypes, observation_space, action_space, name=f"onnx:{file}")


__all__ = [
    "ACTION_SCALING_KWARGS",
    "FORMAT",
    "FORMAT_VERSION",
    "ONNX_FILE",
    "STANDARD_DOMAINS",
    "AgentLoadError",
    "OnnxPolicy",
    "all_graphs",
    "check_env",
    "check_model_safety",
    "load_onnx",
    "load_onnx_bytes",
    "read_metadata",
]
