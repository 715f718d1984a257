"""Export a trained Stable-Baselines3 agent to ONNX (model.onnx), and check the export.

    python -m baselines.rl.export RUN_DIR [OUT_DIR]

writes OUT_DIR/model.onnx (default: beside the run's model.zip) from a run directory or a model
.zip and its VecNormalize statistics. The serialised bytes are checked in memory first: loaded
through `baselines.rl.onnx_policy` (onnxruntime), their actions must equal
`model.predict(obs, deterministic=True)` to TOLERANCE on `--check` observations; only then are
they written (atomically), so a failed export leaves an existing model.onnx as it was. The file
records the env id, env kwargs and control mode the model was trained with (from the model's run
record, or --env / --env-kwargs for a model trained elsewhere, e.g. by rl_zoo3): an export
without a control mode is refused, since the loader needs it to tell torque, torque_gravcomp,
joint_position and joint_delta apart. The file's layout (inputs, output, metadata) is described
in `baselines.rl.onnx_policy`.

The export follows SB3's guide ("Exporting models"): `torch.onnx.export` of a module that wraps
the policy's actor, to which this module adds what `predict` does around the network, so that the
graph maps raw env observations to the env's action: the frozen VecNormalize step (per key, as in
training) in front, and PPO's clipping to the action bounds / SAC's rescaling of tanh(mean) to the
bounds behind. The features extractor is traced as it is (GoalErrorPolicy's goal error included).

Exporting loads RUN_DIR, which unpickles it: export what you trust (your own runs); what you give
others is model.onnx. Needs the `rl` extra (torch, SB3, onnx, onnxscript, onnxruntime).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import logging
import shutil
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np
import onnx
import stable_baselines3
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecNormalize
from stable_baselines3.sac.policies import Actor
from torch import nn

import arm_envs  # noqa: F401  (registers the env ids whose control mode the metadata records)
from baselines.policy import Observation, _entry_shapes
from baselines.rl.onnx_policy import (
    ACTION_OUTPUT,
    FORMAT,
    FORMAT_VERSION,
    META,
    ONNX_FILE,
    OnnxPolicy,
    all_graphs,
    load_onnx,
    load_onnx_bytes,
)
from baselines.rundir import RUN_JSON, AgentLoadError, atomic_write, resolve_agent_path

#: actions of the export and of the SB3 model may differ by float32 rounding, no more
TOLERANCE = 1e-5
#: the ONNX operator set written (18: what torch's exporter targets by default)
OPSET = 18
#: the keys of the source record in the metadata (each may be null)
SOURCE_KEYS = ("model_file", "model_sha256", "num_timesteps", "versions")


class ExportError(ValueError):
    """An SB3 model this export cannot represent (say which part), or an export that disagrees."""


@dataclass
class ExportReport:
    """What an export wrote and how closely it reproduces the SB3 model."""

    path: Path
    max_abs_diff: float
    n_checked: int

    def __str__(self) -> str:
        return (
            f"wrote {self.path}; on {self.n_checked} observations its actions differ from the "
            f"SB3 model's by at most {self.max_abs_diff:.2e}"
        )


# ============================================================================ the graph
class OnnxableActor(nn.Module):
    """Raw observation entries in (one tensor per key, in `keys` order), SB3's deterministic
    action out: the module that `torch.onnx.export` traces.

    The statistics are buffers (graph constants): mean and sqrt(var + epsilon) in float64, as
    VecNormalize.normalize_obs computes them, then the float32 cast that SB3's obs_as_tensor
    applies. Only the actor runs (no value network, no distribution object, whose argument
    validation does not trace).
    """

    def __init__(self, model: BaseAlgorithm, vecnormalize: VecNormalize | None) -> None:
        super().__init__()
        space = model.observation_space
        self.is_dict = isinstance(space, spaces.Dict)
        boxes = cast(spaces.Dict, space).spaces if self.is_dict else {"observation": space}
        self.keys = list(boxes)
        self.shapes: dict[str, tuple[int, ...]] = {}
        self.dtypes: dict[str, np.dtype] = {}
        for key, box in boxes.items():
            if not isinstance(box, spaces.Box) or box.dtype not in (np.float32, np.float64):
                raise ExportError(
                    f"cannot export: observation {key!r} is {box}; expected a float Box"
                )
            self.dtypes[key] = np.dtype(box.dtype)
            self.shapes[key] = box.shape
        action_space = model.action_space
        if not isinstance(action_space, spaces.Box):
            raise ExportError(f"cannot export: the action space {action_space} is not a Box")
        if not (np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))):
            raise ExportError(f"cannot export: the action space {action_space} is unbounded")
        self.action_space = action_space
        self.low: th.Tensor
        self.high: th.Tensor
        self.register_buffer("low", th.as_tensor(np.asarray(action_space.low, np.float32)))
        self.register_buffer("high", th.as_tensor(np.asarray(action_space.high, np.float32)))

        self.normalized: list[str] = []
        self.epsilon = self.clip_obs = 0.0
        if vecnormalize is not None and vecnormalize.norm_obs:
            self.epsilon, self.clip_obs = float(vecnormalize.epsilon), float(vecnormalize.clip_obs)
            if self.is_dict:
                # (VecNormalize fills norm_obs_keys for a Dict observation)
                self.normalized = list(vecnormalize.norm_obs_keys or [])
                statistics = cast("dict[str, RunningMeanStd]", vecnormalize.obs_rms)
            else:
                self.normalized = ["observation"]
                # (SB3 declares obs_rms as the dict of a Dict observation: a Box one has one)
                statistics = {"observation": cast(RunningMeanStd, vecnormalize.obs_rms)}
            for i, key in enumerate(self.normalized):
                rms = statistics[key]
                std = np.sqrt(np.asarray(rms.var, np.float64) + self.epsilon)
                self.register_buffer(f"mean_{i}", th.as_tensor(np.asarray(rms.mean, np.float64)))
                self.register_buffer(f"std_{i}", th.as_tensor(std))

        self.ppo: ActorCriticPolicy | None = None
        self.sac: Actor | None = None
        if isinstance(model, PPO):
            self.algo = "ppo"
            policy = model.policy
            if policy.use_sde or policy.squash_output:
                raise ExportError("cannot export a PPO policy with gSDE or squashed output")
            if not isinstance(policy.action_dist, DiagGaussianDistribution):
                raise ExportError(
                    f"cannot export a PPO policy with {type(policy.action_dist).__name__}"
                )
            self.ppo = policy
        elif isinstance(model, SAC):
            self.algo = "sac"
            actor = model.policy.actor
            if actor.use_sde:
                raise ExportError("cannot export a SAC actor with gSDE")
            self.sac = actor
        else:
            raise ExportError(f"cannot export a {type(model).__name__} model; valid: PPO, SAC")

    def forward(self, *entries: th.Tensor) -> th.Tensor:
        obs = dict(zip(self.keys, entries, strict=True))
        for i, key in enumerate(self.normalized):
            mean: th.Tensor = getattr(self, f"mean_{i}")
            std: th.Tensor = getattr(self, f"std_{i}")
            obs[key] = th.clamp((obs[key] - mean) / std, -self.clip_obs, self.clip_obs)
        inputs: Any = {key: value.to(th.float32) for key, value in obs.items()}
        if not self.is_dict:
            inputs = inputs["observation"]
        if self.ppo is not None:
            policy = self.ppo
            # what ActorCriticPolicy.get_distribution computes; the deterministic action is the
            # Gaussian's mean, which predict then clips to the bounds
            features = BasePolicy.extract_features(policy, inputs, policy.pi_features_extractor)
            mean = policy.action_net(policy.mlp_extractor.forward_actor(features))
            return th.clamp(mean, self.low, self.high)
        actor = cast(Actor, self.sac)  # (one of the two is set)
        # what Actor.get_action_dist_params computes, without log_std; the deterministic action
        # is tanh(mean), which predict rescales from [-1, 1] to the bounds (unscale_action)
        features = actor.extract_features(inputs, actor.features_extractor)
        squashed = th.tanh(actor.mu(actor.latent_pi(features)))
        return self.low + 0.5 * (squashed + 1.0) * (self.high - self.low)

    def example_inputs(self, rows: int = 2) -> tuple[th.Tensor, ...]:
        """Zero observations of `rows` rows, one tensor per entry (what the export traces)."""
        return tuple(
            th.zeros((rows, *self.shapes[key]), dtype=getattr(th, self.dtypes[key].name))
            for key in self.keys
        )


def _strict_json(value: Any) -> str:
    """Metadata as strict JSON: the loader refuses NaN and Infinity, so the export does not
    write them (a ValueError here, not a file no one can load)."""
    return json.dumps(value, allow_nan=False)


def _metadata(
    actor: OnnxableActor,
    source: dict[str, Any],
    env_id: str | None,
    env_kwargs: dict[str, Any] | None,
) -> dict[str, str]:
    """The metadata_props (strings; JSON where structured) that `onnx_policy` reads."""
    shapes = actor.shapes
    observation: dict[str, Any] = (
        {"type": "Dict", "shapes": {key: list(shape) for key, shape in shapes.items()}}
        if actor.is_dict
        else {"type": "Box", "shape": list(shapes["observation"])}
    )
    low = np.asarray(actor.action_space.low, np.float32).reshape(-1)
    high = np.asarray(actor.action_space.high, np.float32).reshape(-1)
    action = {
        "shape": list(actor.action_space.shape),
        "low": [float(v) for v in low],
        "high": [float(v) for v in high],
    }
    normalization = (
        {
            "keys": actor.normalized if actor.is_dict else None,
            "epsilon": actor.epsilon,
            "clip_obs": actor.clip_obs,
        }
        if actor.normalized
        else None
    )
    meta = {
        "format": FORMAT,
        "format_version": str(FORMAT_VERSION),
        "algo": actor.algo,
        "observation": _strict_json(observation),
        "action": _strict_json(action),
        "normalization": _strict_json(normalization),
        "source": _strict_json({key: source.get(key) for key in SOURCE_KEYS}),
    }
    if not env_id:
        raise ExportError(
            "cannot export without the env id and env kwargs the model was trained with: the "
            "file must record its control mode (torque, torque_gravcomp, joint_position and "
            "joint_delta share one action space); pass env_id and env_kwargs (--env and "
            "--env-kwargs)"
        )
    meta["env_id"] = env_id
    meta["env_kwargs"] = _strict_json(env_kwargs or {})
    meta["control_mode"] = _control_mode(actor, env_id, env_kwargs or {})
    return {META + key: value for key, value in meta.items()}


def _control_mode(actor: OnnxableActor, env_id: str, env_kwargs: dict[str, Any]) -> str:
    """The control mode the env runs in with these kwargs (its default included), whose spaces
    must be the model's; where the env cannot be made, env_kwargs' control_mode; else an
    ExportError."""
    given = env_kwargs.get("control_mode")
    try:
        env = gym.make(env_id, **env_kwargs)
    except Exception as error:  # (an env id of another package, kwargs of another version)
        if isinstance(given, str) and given:
            return given
        raise ExportError(
            f"cannot record the control mode: gym.make({env_id!r}, **{env_kwargs}) failed "
            f"({type(error).__name__}: {error}) and env_kwargs names no control_mode"
        ) from error
    try:
        mode = getattr(env.unwrapped, "control_mode", None)
        if not isinstance(mode, str):
            if isinstance(given, str) and given:
                return given
            raise ExportError(
                f"cannot record the control mode: {env_id} has no control_mode attribute and "
                "env_kwargs names none"
            )
        _check_fits(actor, env, f"{env_id} with env_kwargs {env_kwargs}")
        return mode
    finally:
        env.close()


def _check_fits(actor: OnnxableActor, env: gym.Env, what: str) -> None:
    """The model's spaces must be the env's: else the recorded env id, kwargs or mode are not
    the ones it was trained with."""
    try:
        shapes = _entry_shapes(env.observation_space)
    except TypeError:
        shapes = None
    action = env.action_space
    fits = (
        shapes == actor.shapes
        and isinstance(action, spaces.Box)
        and action.shape == actor.action_space.shape
        and np.array_equal(
            np.asarray(action.low, np.float32), np.asarray(actor.action_space.low, np.float32)
        )
        and np.array_equal(
            np.asarray(action.high, np.float32), np.asarray(actor.action_space.high, np.float32)
        )
    )
    if not fits:
        raise ExportError(
            f"the model does not fit {what} (observation {shapes}, action {action}; the model "
            f"has {actor.shapes}, {actor.action_space}): not the env it was trained in"
        )


def onnx_model(
    model: BaseAlgorithm,
    vecnormalize: VecNormalize | None,
    source: dict[str, Any] | None = None,
    env_id: str | None = None,
    env_kwargs: dict[str, Any] | None = None,
) -> onnx.ModelProto:
    """`model`'s deterministic actor, with its observation normalisation, as an ONNX model."""
    unknown = sorted(set(source or {}) - set(SOURCE_KEYS))
    if unknown:
        raise ValueError(f"unknown source key(s) {unknown}; valid: {list(SOURCE_KEYS)}")
    model.policy.set_training_mode(False)
    actor = OnnxableActor(model, vecnormalize).to("cpu").eval()
    # (first: a missing env id or control mode fails before the trace)
    metadata = _metadata(actor, source or {}, env_id, env_kwargs)
    batch = th.export.Dim("batch")
    # torch's exporter reports its progress on stdout and warns about things of its own (a
    # missing torchvision, axis renaming): quiet here, errors still raise.
    quiet = io.StringIO()
    onnx_logger = logging.getLogger("torch.onnx")
    level = onnx_logger.level
    onnx_logger.setLevel(logging.ERROR)
    try:
        with contextlib.redirect_stdout(quiet), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            program = th.onnx.export(
                actor,
                actor.example_inputs(),
                input_names=actor.keys,
                output_names=[ACTION_OUTPUT],
                # (forward takes *entries: one structure for them all)
                dynamic_shapes=(tuple({0: batch} for _ in actor.keys),),
                opset_version=OPSET,
                dynamo=True,
                external_data=False,
                verbose=False,
            )
    finally:
        onnx_logger.setLevel(level)
    if program is None:  # (the dynamo exporter returns its program)
        raise ExportError("torch.onnx.export returned no program")
    proto = program.model_proto
    # The exporter annotates every node with its torch provenance (stack traces with this
    # machine's paths, FX nodes): not what a shared file should carry, and half its size.
    for graph in all_graphs(proto.graph):
        del graph.metadata_props[:]
        for node in graph.node:
            del node.metadata_props[:]
    proto.producer_name = "baselines.rl.export"
    proto.doc_string = (
        f"The deterministic {actor.algo.upper()} actor of an arm_envs agent: raw observation "
        "entries in, the action SB3's predict(deterministic=True) returns out (format "
        f"{FORMAT} {FORMAT_VERSION}, see baselines/rl/onnx_policy.py)."
    )
    del proto.metadata_props[:]
    for key, value in metadata.items():
        proto.metadata_props.add(key=key, value=value)
    onnx.checker.check_model(proto, full_check=True)
    return proto


def export_onnx(
    model: BaseAlgorithm,
    vecnormalize: VecNormalize | None,
    out: str | Path,
    source: dict[str, Any] | None = None,
    env_id: str | None = None,
    env_kwargs: dict[str, Any] | None = None,
    check: int = 1000,
    seed: int = 0,
) -> ExportReport:
    """Write `model`'s deterministic actor to OUT/model.onnx (or to OUT itself if it names a
    .onnx file), once its bytes pass the check.

    `env_id` and `env_kwargs` (required) are what the model was trained with: the file records
    them and the control mode. The check loads the serialised bytes through the loader
    (`load_onnx_bytes`: the same refusals as for a stranger's file) and compares their actions
    with `model.predict(deterministic=True)` on `check` observations sampled from the model's
    observation space; a difference above TOLERANCE, or any failure, raises ExportError (or the
    failure) with nothing written: an existing file at the path stays as it was. The write is
    atomic.
    """
    out = Path(out)
    path = out if out.suffix == ".onnx" else out / ONNX_FILE
    data = onnx_model(model, vecnormalize, source, env_id, env_kwargs).SerializeToString()
    try:
        policy = load_onnx_bytes(data, name=path)
    except AgentLoadError as error:
        raise ExportError(
            f"the export fails its own loader, nothing was written: {error}"
        ) from error
    difference = 0.0
    if check > 0:
        difference = compare_with_sb3(policy, model, vecnormalize, check, seed)
        if not difference < TOLERANCE:
            raise ExportError(
                f"the exported actor's actions differ from the SB3 model's by {difference:.3g} "
                f"(> {TOLERANCE}); nothing was written"
            )
    atomic_write(path, lambda temporary: Path(temporary).write_bytes(data))
    return ExportReport(path, difference, check)


# ===================================================================== checking an export
def sample_observations(
    space: spaces.Space, n: int, seed: int = 0
) -> np.ndarray | dict[str, np.ndarray]:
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
    box = cast(spaces.Box, space)  # (a Box: the export takes Boxes and Dicts of them only)
    return spaces.Box(box.low, box.high, box.shape, box.dtype)


def compare_with_sb3(
    policy: OnnxPolicy,
    model: BaseAlgorithm,
    vecnormalize: VecNormalize | None,
    observations: Observation | int,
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
            else observations  # type: ignore[arg-type]  # (SB3 says ndarray: takes array-likes)
        )
    # (SB3 says ndarray or dict of them: it converts array-likes)
    expected, _ = model.predict(normalized, deterministic=True)  # type: ignore[arg-type]
    actual, _ = policy.predict(observations, deterministic=True)
    if actual.shape != expected.shape or actual.dtype != expected.dtype:
        raise ExportError(
            f"the exported actor returns {actual.dtype}{actual.shape}, the SB3 model "
            f"{expected.dtype}{expected.shape}"
        )
    return float(np.max(np.abs(actual.astype(np.float64) - expected.astype(np.float64))))


def _like_training(
    observations: np.ndarray | dict[str, np.ndarray], vecnormalize: VecNormalize, seed: int
) -> np.ndarray | dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)

    def draw(rms: RunningMeanStd, like: np.ndarray) -> np.ndarray:
        z = rng.standard_normal(like.shape)
        return (rms.mean + np.sqrt(rms.var) * z).astype(like.dtype)

    if isinstance(observations, dict):
        drawn = dict(observations)
        statistics = cast("dict[str, RunningMeanStd]", vecnormalize.obs_rms)
        for key in vecnormalize.norm_obs_keys or []:  # (VecNormalize fills it for a Dict)
            drawn[key] = draw(statistics[key], observations[key])
        return drawn
    # (SB3 declares obs_rms as the dict of a Dict observation: a Box one has one)
    return draw(cast(RunningMeanStd, vecnormalize.obs_rms), observations)


# ============================================================================ an agent on disk
def export_agent(
    path: str | Path,
    out: str | Path | None = None,
    algo: str | None = None,
    check: int = 1000,
    env_id: str | None = None,
    env_kwargs: dict[str, Any] | None = None,
) -> ExportReport:
    """Export the SB3 agent at `path` (a run directory or a model .zip) to OUT/model.onnx.

    OUT defaults to the directory of the model zip. Loading `path` unpickles it (the model zip
    and vecnormalize.pkl): export only what you trust. The env id and kwargs recorded are the
    model's run record's (baselines.train saves it in the zip); `env_id` and `env_kwargs`, where
    given, replace them (a model trained elsewhere has none). The run's run.json is copied to
    OUT when OUT has none, so that `baselines.evaluate` finds the env kwargs the agent was
    trained with.
    """
    from baselines.rl.agents import RUN_INFO_ATTRIBUTE, load_sb3, trained_algo

    model_path = resolve_agent_path(path)[0]
    if algo is None:
        algo = trained_algo(model_path)
        if algo is None:
            raise ExportError(f"{path}: cannot tell which algorithm trained it; pass --algo")
    model, vecnormalize, model_path, _ = load_sb3(algo, path)
    out = Path(out) if out is not None else model_path.parent
    run = getattr(model, RUN_INFO_ATTRIBUTE, None) or {}
    source = {
        "model_file": model_path.name,
        "model_sha256": file_sha256(model_path),
        "num_timesteps": int(model.num_timesteps),
        "versions": versions(),
    }
    report = export_onnx(
        model,
        vecnormalize,
        out,
        source=source,
        env_id=env_id if env_id is not None else run.get("env_id"),
        env_kwargs=env_kwargs if env_kwargs is not None else run.get("env_kwargs"),
        check=check,
    )
    directory = report.path.parent
    if not (directory / RUN_JSON).exists():
        for candidate in (model_path.parent / RUN_JSON, model_path.parent.parent / RUN_JSON):
            if candidate.is_file():
                shutil.copyfile(candidate, directory / RUN_JSON)
                break
    return report


def file_sha256(path: Path) -> str:
    """The SHA-256 (hex) of the file at `path`."""
    import hashlib

    digest = hashlib.sha256()
    with path.open("rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def versions() -> dict[str, str]:
    """The versions of what wrote an export (recorded in its metadata)."""
    return {
        "stable_baselines3": stable_baselines3.__version__,
        "torch": th.__version__,
        "onnx": onnx.__version__,
        "numpy": np.__version__,
    }


# ================================================================================== CLI
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.rl.export",
        description="Export a trained SB3 agent to model.onnx: raw observations in, the "
        "deterministic action out, normalisation inside; it loads with onnxruntime, no torch, "
        "no unpickling (--policy onnx:OUT_DIR).",
    )
    parser.add_argument("sb3_path", help="a training run directory or a model .zip (trusted)")
    parser.add_argument(
        "out",
        nargs="?",
        default=None,
        help="directory to write model.onnx into (default: the model's own directory)",
    )
    parser.add_argument("--algo", default=None, help="ppo or sac (default: read from the model)")
    parser.add_argument(
        "--check",
        type=int,
        default=1000,
        help="observations on which to compare the export with the SB3 model (default 1000)",
    )
    parser.add_argument(
        "--env",
        default=None,
        help="the env id the model was trained on (default: the model's run record)",
    )
    parser.add_argument(
        "--env-kwargs",
        type=json.loads,
        default=None,
        help='its env kwargs as a JSON object, e.g. \'{"control_mode": "ee_delta"}\' '
        "(default: the model's run record)",
    )
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    try:
        if args.env_kwargs is not None and not isinstance(args.env_kwargs, dict):
            raise ValueError(f"--env-kwargs must be a JSON object, got {args.env_kwargs!r}")
        report = export_agent(
            args.sb3_path, args.out, args.algo, args.check, args.env, args.env_kwargs
        )
    except (AgentLoadError, ExportError, FileNotFoundError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(report)
    print(f"load it without torch or unpickling: --policy onnx:{report.path.parent}")
    return 0


if __name__ == "__main__":
    sys.exit(main())


__all__ = [
    "ONNX_FILE",
    "TOLERANCE",
    "AgentLoadError",
    "ExportError",
    "ExportReport",
    "OnnxPolicy",
    "OnnxableActor",
    "compare_with_sb3",
    "export_agent",
    "export_onnx",
    "load_onnx",
    "onnx_model",
    "sample_observations",
]
