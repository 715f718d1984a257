"""Trained Stable-Baselines3 agents behind the shared `Policy` interface.

`load_agent("ppo", "runs/ArmReach-v0_ppo_s0", env)` returns a `Policy` whose `predict` takes the
env's raw observations: the VecNormalize statistics saved next to the model are applied inside the
policy, so `baselines.evaluate`, `evaluate_policy` and plain `env.step` loops all feed it what the
env produces, exactly as they feed the classical controllers.

A PATH given to `load_agent` may be a training run directory (model.zip, else the latest
checkpoint; the layout is `baselines.rundir`'s) or any model .zip; the statistics are found beside
it by the same naming rules. The model zip records how it was trained in `arm_envs_run`.

Both SB3 files are pickles: loading one runs whatever code its author put in it. A directory that
also holds an ONNX export (model.onnx, `baselines.rl.onnx_policy`) is loaded from that instead,
without unpickling anything (and refused if it was not exported from the model.zip beside it);
`onnx:PATH` insists on the ONNX file, and `ppo:DIR/model.zip` on the SB3 one. A directory whose
export is there but unusable (a model.onnx that is a directory or a dangling link, MODEL.ONNX,
half of the removed actor.json + actor.npz format, a killed export's temporary) is refused,
never loaded from its pickles instead (`baselines.rundir.agent_export`). A model zip is checked
whole (`baselines.rundir.read_model_data`: members, sizes, compression, CRCs, the JSON part's
size and nesting) before SB3 reads it, so a malformed archive is an AgentLoadError naming it.
"""

from __future__ import annotations

import hashlib
import pickle
import re
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy, MultiInputActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import VecNormalize

from baselines.policy import Observation, Policy, _batch_size
from baselines.rl.onnx_policy import OnnxPolicy, load_onnx
from baselines.rundir import (
    CORRUPT_FILE_ERRORS,
    MODEL_FILE,
    AgentLoadError,
    agent_export,
    expected_statistics,
    read_latest_checkpoint,
    read_model_data,
    resolve_agent_path,
)

#: algorithm name (as in `--algo` and `ALGO:PATH`) -> SB3 class
ALGOS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}

#: the attribute of the SB3 model (saved inside its zip) that records how it was trained
RUN_INFO_ATTRIBUTE = "arm_envs_run"
#: the algorithm name of `onnx:PATH`: an ONNX export only (of either algorithm), never a pickle
ONNX_ALGO = "onnx"
#: the old weights-only format's name, now refused with a pointer to its replacement
REMOVED_ALGOS = {
    "exported": "exported:PATH (actor.json + actor.npz) was replaced by ONNX: load model.onnx with "
    "onnx:PATH, after exporting it with python -m baselines.rl.export RUN_DIR [OUT_DIR]"
}


def algo_class(algo: str) -> type[BaseAlgorithm]:
    """The SB3 class of `algo`, or a ValueError listing the valid names."""
    if not isinstance(algo, str) or algo.lower() not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}; valid: {sorted(ALGOS)}")
    return ALGOS[algo.lower()]


# ------------------------------------------------------------------ model files
def read_run_info(model_path: str | Path) -> dict[str, Any]:
    """What a model zip says about itself without building it: our run metadata and its policy.

    Returns {"run": the arm_envs_run dict or {}, "policy_module": "stable_baselines3.sac.policies"
    or the like}. The whole archive is checked first (`baselines.rundir.read_model_data`: every
    member read through, the JSON part bounded), so a corrupt, encrypted, oversized or deeply
    nested archive is an AgentLoadError naming the file, here and before SB3 reads it.
    """
    data = read_model_data(model_path)
    policy = data.get("policy_class")
    module = policy.get("__module__", "") if isinstance(policy, dict) else ""
    run = data.get(RUN_INFO_ATTRIBUTE)
    return {"run": run if isinstance(run, dict) else {}, "policy_module": module}


def load_vecnormalize(path: str | Path) -> VecNormalize:
    """Unpickle VecNormalize statistics (no env attached), or an AgentLoadError naming the file."""
    path = Path(path)
    try:
        with path.open("rb") as stream:
            statistics = pickle.load(stream)
    except FileNotFoundError:
        raise FileNotFoundError(f"VecNormalize statistics not found: {path}") from None
    except CORRUPT_FILE_ERRORS as error:
        raise AgentLoadError(
            f"{path}: not readable VecNormalize statistics ({type(error).__name__}: {error})"
        ) from error
    if not isinstance(statistics, VecNormalize):
        raise AgentLoadError(
            f"{path}: expected pickled VecNormalize statistics, got {type(statistics)}"
        )
    return statistics


def load_model(
    algo: str, model_path: str | Path, env: GymEnv | None = None, **kwargs: Any
) -> BaseAlgorithm:
    """`ALGO.load` with the errors of a missing, corrupt or mismatched file made clear.

    With `env=None` (inference) the replay buffer is built empty and tiny: a HER buffer needs an
    env, and a full-size buffer is not needed to act.
    """
    cls = algo_class(algo)
    model_path = Path(model_path)
    if not model_path.is_file():
        raise FileNotFoundError(f"model file not found: {model_path}")
    info = read_run_info(model_path)  # (checks the archive before SB3 unpickles from it)
    trained_algo = info["run"].get("algo") or _algo_of_module(info["policy_module"])
    if not (trained_algo is None or (isinstance(trained_algo, str) and trained_algo in ALGOS)):
        raise AgentLoadError(
            f"{model_path}: its arm_envs_run records algo {trained_algo!r}; valid: {sorted(ALGOS)}"
        )
    if trained_algo is not None and trained_algo != algo.lower():
        raise AgentLoadError(
            f"{model_path} holds a {trained_algo.upper()} model, not {algo.upper()}; "
            f"use {trained_algo}:{model_path}"
        )
    custom_objects: dict[str, Any] = {}
    if env is None:
        # Schedules are closures pickled by the Python that trained them; inference needs none.
        custom_objects = {
            "learning_rate": 0.0,
            "lr_schedule": lambda _: 0.0,
            "clip_range": lambda _: 0.0,
        }
        if issubclass(cls, SAC):
            custom_objects.update(
                {"replay_buffer_class": None, "replay_buffer_kwargs": {}, "buffer_size": 1}
            )
    try:
        return cls.load(model_path, env=env, device="cpu", custom_objects=custom_objects, **kwargs)
    except CORRUPT_FILE_ERRORS as error:
        if env is not None and "spaces do not match" in str(error).lower():
            raise AgentLoadError(f"{model_path}: {error}") from error
        raise AgentLoadError(
            f"{model_path}: could not load a {algo.upper()} model ({type(error).__name__}: {error})"
        ) from error


def _algo_of_module(module: str) -> str | None:
    for name, cls in ALGOS.items():
        if module.startswith(cls.__module__.rsplit(".", 1)[0] + "."):
            return name
    return None


# ------------------------------------------------------- networks for goal-conditioned envs
class GoalErrorExtractor(BaseFeaturesExtractor):
    """Flattens a goal-conditioned Dict observation and appends the goal error, desired - achieved.

    Why: an MLP given the two goals separately must learn to subtract them to centimetre
    precision over the whole workspace, which PPO on ArmReach-v0 does not manage in 300k steps
    (it stalls at 10-20 cm); handed the difference, it reaches the 5 cm threshold. The error is
    computed from the goals as the network receives them, so normalise only `observation` with
    VecNormalize (norm_obs_keys: ['observation']) and keep the goals in metres; `error_scale`
    (1/m) brings a 5 cm error to order one. Hindsight relabelling stays consistent, since the
    error is recomputed from whatever desired goal the batch holds.
    """

    def __init__(self, observation_space: spaces.Dict, error_scale: float = 10.0) -> None:
        spaces_ = getattr(observation_space, "spaces", {})
        if not (
            isinstance(observation_space, spaces.Dict)
            and "achieved_goal" in spaces_
            and "desired_goal" in spaces_
        ):
            raise ValueError(
                f"GoalErrorExtractor needs a Dict observation with achieved_goal and desired_goal, "
                f"got {observation_space}"
            )
        self.keys = sorted(observation_space.spaces)
        boxes = cast("dict[str, spaces.Box]", observation_space.spaces)  # (checked above)
        goal_dim = int(np.prod(boxes["desired_goal"].shape))
        flat = sum(int(np.prod(boxes[key].shape)) for key in self.keys)
        super().__init__(observation_space, features_dim=flat + goal_dim)
        self.error_scale = float(error_scale)

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        parts = [th.flatten(observations[key], start_dim=1) for key in self.keys]
        error = observations["desired_goal"] - observations["achieved_goal"]
        return th.cat([*parts, th.flatten(error, start_dim=1) * self.error_scale], dim=1)


class GoalErrorPolicy(MultiInputActorCriticPolicy):
    """PPO/A2C's MultiInputPolicy with `GoalErrorExtractor`.

    A policy class, not a policy_kwargs entry, so that a config names it by its dotted path
    (`policy: baselines.rl.agents.GoalErrorPolicy`), which RL Zoo also understands.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", GoalErrorExtractor)
        super().__init__(*args, **kwargs)


class TrackingErrorExtractor(BaseFeaturesExtractor):
    """Passes a flat observation through and appends tracking errors, reference - measured.

    Why: as for `GoalErrorExtractor`, an MLP handed the reference and the measured state
    separately must learn to subtract them to the precision the task judges (0.05 rad RMS on
    ArmTrack-v0's joint reference, 2 cm on its task reference), which PPO does not manage in 1M
    steps; handed the errors, a tracking policy is close to linear feedback on its inputs.

    `pairs` lists (reference_start, measured_start, length) index triples into the observation
    vector, e.g. ArmTrack-v0's joint reference `[[20, 0, 7], [27, 7, 7]]` (q_ref - q and
    dq_ref - dq; see the task's `observation_layout`). The errors are taken from the
    observation as the network receives it, so use it without VecNormalize (the observations
    are joint angles, speeds and metres, already of order one); `error_scale` brings an error
    at the tasks' thresholds (centimetres, hundredths of a radian) to order one.
    """

    reference_index: th.Tensor  # (registered buffers, typed for readers and mypy)
    measured_index: th.Tensor

    def __init__(
        self,
        observation_space: spaces.Box,
        pairs: list[list[int]] | tuple[tuple[int, int, int], ...],
        error_scale: float = 10.0,
    ) -> None:
        if not (isinstance(observation_space, spaces.Box) and len(observation_space.shape) == 1):
            raise ValueError(
                f"TrackingErrorExtractor needs a flat Box observation, got {observation_space}"
            )
        size = int(observation_space.shape[0])
        triples = [tuple(int(v) for v in pair) for pair in pairs]
        for triple in triples:
            if len(triple) != 3:
                raise ValueError(
                    f"pairs must hold (reference_start, measured_start, length) triples, "
                    f"got {list(pairs)!r}"
                )
            reference, measured, length = triple
            inside = min(reference, measured) >= 0 and max(reference, measured) + length <= size
            if length <= 0 or not inside:
                raise ValueError(f"pair {list(triple)} does not fit an observation of size {size}")
        if not triples:
            raise ValueError("TrackingErrorExtractor needs at least one pair")
        if isinstance(error_scale, bool) or not (
            isinstance(error_scale, (int, float)) and np.isfinite(error_scale) and error_scale > 0
        ):
            raise ValueError(f"error_scale must be a positive number, got {error_scale!r}")
        reference_index = np.concatenate([np.arange(r, r + n) for r, _, n in triples])
        measured_index = np.concatenate([np.arange(m, m + n) for _, m, n in triples])
        super().__init__(observation_space, features_dim=size + len(reference_index))
        self.pairs = triples
        self.error_scale = float(error_scale)
        # Buffers, so that they move with the module and are part of an exported graph.
        self.register_buffer("reference_index", th.as_tensor(reference_index, dtype=th.long))
        self.register_buffer("measured_index", th.as_tensor(measured_index, dtype=th.long))

    def forward(self, observations: th.Tensor) -> th.Tensor:
        error = observations[:, self.reference_index] - observations[:, self.measured_index]
        return th.cat([observations, error * self.error_scale], dim=1)


class TrackingErrorPolicy(ActorCriticPolicy):
    """PPO/A2C's MlpPolicy with `TrackingErrorExtractor` (`pairs` in features_extractor_kwargs)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", TrackingErrorExtractor)
        super().__init__(*args, **kwargs)


# ------------------------------------------------------------------------ Policy
class SB3Agent(Policy):
    """A trained SB3 model (and its observation statistics) as a `Policy`.

    `predict` normalises raw env observations with the training run's VecNormalize statistics
    (frozen), then asks the model; batched and unbatched observations both work, as in SB3.
    The agents are feed-forward, so `state` passes through and `episode_start` is accepted and
    needs no action.
    """

    def __init__(
        self,
        model: BaseAlgorithm,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        vecnormalize: VecNormalize | None = None,
        name: str = "agent",
    ) -> None:
        super().__init__(observation_space, action_space)
        self.model = model
        self.vecnormalize = vecnormalize
        self.name = name
        if vecnormalize is not None:
            vecnormalize.training = False  # frozen: evaluation must not move the statistics

    def normalize(self, observation: Observation) -> np.ndarray | dict[str, np.ndarray]:
        """The observation as the network saw it during training."""
        if self.vecnormalize is None:
            return observation  # type: ignore[return-value]  # (as given: SB3 converts it)
        if isinstance(observation, dict):
            observation = {key: np.asarray(value) for key, value in observation.items()}
        return self.vecnormalize.normalize_obs(observation)  # type: ignore[arg-type]

    def predict(
        self,
        observation: Observation,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        rows, _ = _batch_size(observation, self.observation_space)
        if episode_start is not None and np.asarray(episode_start).size != rows:
            raise ValueError(
                f"episode_start must have one entry per observation row ({rows}), "
                f"got shape {np.shape(episode_start)}"
            )
        if isinstance(observation, dict):  # SB3 rejects keys its policy does not know
            keys = cast(spaces.Dict, self.observation_space).spaces
            observation = {key: observation[key] for key in keys}
        action, _ = self.model.predict(
            self.normalize(observation),
            state=None,
            episode_start=episode_start,
            deterministic=deterministic,
        )
        return action, state

    def __repr__(self) -> str:
        return f"SB3Agent({self.name})"


def load_agent(algo: str, path: str | Path, env: gym.Env) -> Policy:
    """The trained agent at `path` as a Policy for `env`.

    `algo` "ppo" / "sac": `path` may be a run directory, a model .zip or a model.onnx. A directory
    holding a model.onnx is loaded from it (onnxruntime, no pickle), else from its SB3 files; a
    model .zip is always loaded with SB3. `algo` "onnx" accepts the ONNX export only, of either
    algorithm (`baselines.rl.onnx_policy.load_onnx`, which `baselines.load_policy` calls without
    importing this module, torch or SB3).

    Raises FileNotFoundError for a missing path and AgentLoadError (a ValueError) for a corrupt
    file, a model of another algorithm, or spaces that do not match `env` (each names the path).
    """
    if isinstance(algo, str) and algo.lower() in REMOVED_ALGOS:
        raise ValueError(REMOVED_ALGOS[algo.lower()])
    onnx_only = isinstance(algo, str) and algo.lower() == ONNX_ALGO
    if onnx_only:
        return load_onnx(path, env)
    algo_class(algo)
    # The one decision of which file `path` loads from: an export that is there but unusable is
    # refused (naming it, and how to load the pickles by name), never replaced by the pickles.
    exported = agent_export(path, algo.lower())
    if exported is None:
        model, vecnormalize, model_path, _ = load_sb3(algo, path)
        _check_spaces(model, env, model_path, _run_record(model))
        label = f"{algo.lower()}:{path}"
        action_space = cast(spaces.Box, env.action_space)
        return SB3Agent(model, env.observation_space, action_space, vecnormalize, name=label)
    policy = load_onnx(exported, env)
    if policy.algo != algo.lower():
        raise AgentLoadError(
            f"{exported} holds a {policy.algo.upper()} actor, not {algo.upper()}; "
            f"use {policy.algo}:{path} or onnx:{path}"
        )
    if Path(path).is_dir():
        _check_export_matches_model(exported, Path(path) / MODEL_FILE, policy)
    return policy


def load_sb3(
    algo: str, path: str | Path
) -> tuple[BaseAlgorithm, VecNormalize | None, Path, Path | None]:
    """(model, its frozen statistics or None, model path, statistics path) of the SB3 files at
    `path` (a run directory or a model .zip). Unpickles them: for files you trust."""
    model_path, statistics_path = resolve_agent_path(path)
    model = load_model(algo, model_path)
    run = _run_record(model)
    if run.get("normalize") and statistics_path is None:
        raise AgentLoadError(
            f"{model_path} was trained with VecNormalize but its statistics are missing: "
            f"expected {expected_statistics(model_path)}"
        )
    vecnormalize = load_vecnormalize(statistics_path) if statistics_path is not None else None
    if vecnormalize is not None:
        vecnormalize.training = False
    return model, vecnormalize, model_path, statistics_path


def _run_record(model: BaseAlgorithm) -> dict[str, Any]:
    """The model's arm_envs_run record ({} where it has none, or one that is no object)."""
    run = getattr(model, RUN_INFO_ATTRIBUTE, None)
    return run if isinstance(run, dict) else {}


def trained_algo(model_path: str | Path) -> str | None:
    """The algorithm a model zip was trained with, read from its JSON part (no unpickling)."""
    info = read_run_info(model_path)
    return info["run"].get("algo") or _algo_of_module(info["policy_module"])


def _check_export_matches_model(exported: Path, model_path: Path, policy: OnnxPolicy) -> None:
    """A directory's model.onnx must come from its model.zip, or loading the directory is
    ambiguous (say, a run resumed after the export)."""
    if not model_path.is_file():
        return
    exported_from = (policy.metadata["source"] or {}).get("model_sha256")
    if exported_from is None:
        return
    if not (isinstance(exported_from, str) and re.fullmatch(r"[0-9a-f]{64}", exported_from)):
        raise AgentLoadError(
            f"{exported}: metadata arm_envs.source.model_sha256 must be a SHA-256 (64 hex "
            f"digits), got {exported_from!r}"
        )
    try:
        digest_of = hashlib.sha256()
        with model_path.open("rb") as stream:
            while chunk := stream.read(1 << 20):
                digest_of.update(chunk)
        digest = digest_of.hexdigest()
    except OSError as error:
        raise AgentLoadError(f"{model_path}: cannot be read ({error})") from error
    if digest != exported_from:
        directory = model_path.parent
        raise AgentLoadError(
            f"{exported} was exported from another model than {model_path} (SHA-256 "
            f"{exported_from[:12]}... vs {digest[:12]}...): re-export with python -m "
            f"baselines.rl.export {directory}, or name the file you mean: "
            f"onnx:{exported} or {policy.algo}:{model_path}"
        )


def _check_spaces(model: BaseAlgorithm, env: gym.Env, path: Path, run: dict[str, Any]) -> None:
    trained = (
        f" (trained on {run.get('env_id')} with env_kwargs {run.get('env_kwargs', {})})"
        if run
        else ""
    )
    for what, model_space, env_space in (
        ("observation", model.observation_space, env.observation_space),
        ("action", model.action_space, env.action_space),
    ):
        if not _same_shape(model_space, env_space):
            raise AgentLoadError(
                f"{path}: the model's {what} space {model_space} does not match the env's "
                f"{env_space}{trained}"
            )


def _same_shape(a: spaces.Space, b: spaces.Space) -> bool:
    if isinstance(a, spaces.Dict) or isinstance(b, spaces.Dict):
        return (
            isinstance(a, spaces.Dict)
            and isinstance(b, spaces.Dict)
            and set(a.spaces) == set(b.spaces)
            and all(_same_shape(a[key], b[key]) for key in a.spaces)
        )
    return type(a) is type(b) and a.shape == b.shape


__all__ = [
    "ALGOS",
    "ONNX_ALGO",
    "RUN_INFO_ATTRIBUTE",
    "AgentLoadError",
    "GoalErrorExtractor",
    "GoalErrorPolicy",
    "SB3Agent",
    "algo_class",
    "load_agent",
    "load_model",
    "load_sb3",
    "load_vecnormalize",
    "read_latest_checkpoint",
    "read_run_info",
    "resolve_agent_path",
    "trained_algo",
]
