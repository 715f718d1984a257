"""Export a trained Stable-Baselines3 agent to the weights-only actor format, and check it.

    python -m baselines.rl.export SB3_PATH OUT

writes OUT/actor.json and OUT/actor.npz (the format: `baselines.rl.actor_format`) from a run
directory or a model .zip (and its VecNormalize statistics), then checks the export against the
SB3 model: the actions of the loaded export (`baselines.rl.exported_policy`) must equal the
model's deterministic actions to TOLERANCE. Exporting loads SB3_PATH, which unpickles it: export
what you trust (your own runs); what you give others is the export.

Importing this module imports neither torch nor SB3 (the writer imports them when it runs), so
`from baselines.rl.export import load_exported`, the name the loader has always had, stays as
light as the loader itself.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import shutil
import sys
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from gymnasium import spaces

from baselines.policy import Observation
from baselines.rl.actor_format import (
    ACTOR_JSON,
    ACTOR_NPZ,
    EXPORTED_ALGO,
    FORMAT,
    FORMAT_VERSION,
    SOURCE_KEYS,
    file_sha256,
    find_exported,
    statistics_prefix,
)
from baselines.rl.exported_policy import ExportedPolicy, load_exported
from baselines.rundir import RUN_JSON, AgentLoadError, atomic_write, resolve_agent_path

if TYPE_CHECKING:  # the writer's own imports of SB3 and torch wait until it runs (see above)
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.running_mean_std import RunningMeanStd
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
    from stable_baselines3.common.vec_env import VecNormalize
    from stable_baselines3.sac.policies import SACPolicy
    from torch import nn

#: actions of the export and of the SB3 model may differ by float32 rounding, no more
TOLERANCE = 1e-5


class ExportError(ValueError):
    """An SB3 model this format cannot represent (say which part), or an export that disagrees."""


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


def _module_name(module: nn.Module) -> str:
    return f"{type(module).__module__}.{type(module).__qualname__}"


def _activation_record(module: nn.Module) -> dict[str, Any]:
    from torch import nn  # deferred: torch (see the module docstring)

    kind = type(module)
    simple = {nn.Tanh: "tanh", nn.ReLU: "relu", nn.Sigmoid: "sigmoid", nn.SiLU: "silu"}
    if kind in simple:
        return {"name": simple[kind]}
    if kind is nn.ELU:
        return {"name": "elu", "alpha": float(cast(nn.ELU, module).alpha)}
    if kind is nn.LeakyReLU:
        slope = cast(nn.LeakyReLU, module).negative_slope
        return {"name": "leaky_relu", "negative_slope": float(slope)}
    if kind is nn.GELU:
        return {"name": "gelu", "approximate": str(module.approximate)}
    raise ExportError(f"cannot export the activation {_module_name(module)}")


def _mlp_layers(
    modules: Sequence[nn.Module], head: nn.Module, where: str
) -> list[tuple[nn.Linear, dict[str, Any] | None]]:
    """(Linear, activation record or None) of an SB3 MLP (Linear/activation pairs) plus its head."""
    from torch import nn  # deferred: torch (see the module docstring)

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


def _features_record(
    extractor: BaseFeaturesExtractor, observation_space: spaces.Space
) -> dict[str, Any]:
    # deferred: torch, SB3 and baselines.rl.agents, which imports them (see the module docstring)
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
        extractors = cast(CombinedExtractor, extractor).extractors
        for key, module in extractors.items():
            if type(module) is not nn.Flatten:
                raise ExportError(f"cannot export: observation {key!r} goes through {module}")
        return {"keys": list(extractors), "goal_error": None}
    if kind is GoalErrorExtractor:
        goal_error = cast(GoalErrorExtractor, extractor)
        return {
            "keys": list(goal_error.keys),
            "goal_error": {
                "desired": "desired_goal",
                "achieved": "achieved_goal",
                "scale": float(goal_error.error_scale),
            },
        }
    raise ExportError(f"cannot export the features extractor {_module_name(extractor)}")


def actor_record(
    model: BaseAlgorithm, vecnormalize: VecNormalize | None
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The JSON record (without weights and source) and the arrays of `model`'s actor."""
    # deferred: SB3 (see the module docstring)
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
        actor_critic = cast("ActorCriticPolicy", policy)  # (a PPO model's policy)
        extractor = actor_critic.pi_features_extractor
        layers = _mlp_layers(
            list(actor_critic.mlp_extractor.policy_net),
            actor_critic.action_net,
            "the PPO policy network",
        )
        squash = None
    elif isinstance(model, SAC):
        algo = "sac"
        actor = cast("SACPolicy", policy).actor  # (a SAC model's policy)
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
            "shapes": {
                key: list(cast("tuple[int, ...]", sub.shape))
                for key, sub in observation_space.spaces.items()
            },
        }
    else:
        observation = {
            "type": "Box",
            "shape": list(cast("tuple[int, ...]", observation_space.shape)),
        }

    arrays: dict[str, np.ndarray] = {}
    normalization = None
    normalized_keys = getattr(vecnormalize, "norm_obs_keys", None)
    if isinstance(observation_space, spaces.Dict) and not normalized_keys:
        vecnormalize = None  # a Dict observation with no key normalised: nothing to apply
    if vecnormalize is not None and vecnormalize.norm_obs:
        if isinstance(observation_space, spaces.Dict):
            # (VecNormalize fills norm_obs_keys for a Dict; none normalised was dropped above)
            assert vecnormalize.norm_obs_keys is not None
            dict_keys = list(vecnormalize.norm_obs_keys)
            statistics: dict[str | None, RunningMeanStd] = {
                key: vecnormalize.obs_rms[key] for key in dict_keys
            }
            keys: list[str] | None = dict_keys
        else:
            keys = None
            # (SB3 declares obs_rms as the dict of a Dict observation: a Box one has one)
            statistics = {None: cast("RunningMeanStd", vecnormalize.obs_rms)}
        for key, rms in statistics.items():
            prefix = statistics_prefix(key)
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
    record, arrays = actor_record(model, vecnormalize)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data = _npz_bytes(arrays)
    record["weights"] = {"file": ACTOR_NPZ, "sha256": hashlib.sha256(data).hexdigest()}
    record["source"] = {key: (source or {}).get(key) for key in SOURCE_KEYS}
    unknown = sorted(set(source or {}) - set(SOURCE_KEYS))
    if unknown:
        raise ValueError(f"unknown source key(s) {unknown}; valid: {list(SOURCE_KEYS)}")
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
    policy: ExportedPolicy,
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
        assert vecnormalize.norm_obs_keys is not None  # (VecNormalize fills it for a Dict)
        for key in vecnormalize.norm_obs_keys:
            drawn[key] = draw(vecnormalize.obs_rms[key], observations[key])
        return drawn
    # (SB3 declares obs_rms as the dict of a Dict observation: a Box one has one)
    return draw(cast("RunningMeanStd", vecnormalize.obs_rms), observations)


def export_agent(
    path: str | Path, out: str | Path, algo: str | None = None, check: int = 256
) -> ExportReport:
    """Export the SB3 agent at `path` (a run directory or a model .zip) to OUT.

    Loading `path` unpickles it (the model zip and vecnormalize.pkl): export only what you trust.
    The run's run.json is copied to OUT when OUT has none, so that `baselines.evaluate` finds the
    env kwargs the agent was trained with.
    """
    # deferred: baselines.rl.agents imports torch and SB3 (see the module docstring)
    from baselines.rl.agents import RUN_INFO_ATTRIBUTE, load_sb3, trained_algo

    if algo is None:
        algo = trained_algo(resolve_agent_path(path)[0])
        if algo is None:
            raise ExportError(f"{path}: cannot tell which algorithm trained it; pass --algo")
    model, vecnormalize, model_path, _ = load_sb3(algo, path)
    run = getattr(model, RUN_INFO_ATTRIBUTE, None) or {}
    source = {
        "model_file": model_path.name,
        "model_sha256": file_sha256(model_path),
        "num_timesteps": int(model.num_timesteps),
        "env_id": run.get("env_id"),
        "env_kwargs": run.get("env_kwargs"),
        "versions": _versions(),
    }
    report = export_sb3(model, vecnormalize, out, source=source, check=check)
    out = Path(out)
    if not (out / RUN_JSON).exists():
        for candidate in (model_path.parent / RUN_JSON, model_path.parent.parent / RUN_JSON):
            if candidate.is_file():
                shutil.copyfile(candidate, out / RUN_JSON)
                break
    return report


def _versions() -> dict[str, str]:
    # deferred: SB3 and torch (see the module docstring)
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
    "TOLERANCE",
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
