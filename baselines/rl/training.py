"""Training SB3 agents on arm_envs: configs (RL Zoo format), envs, callbacks, checkpoints, curves.

`train("ppo", "ArmReach-v0", out="runs/reach_ppo")` reads the env's entry of configs/ppo.yml,
builds vectorised envs (with VecNormalize where the config asks), trains with a progress bar and
TensorBoard logs, evaluates on a separate env at intervals (the learning curve: success rate and
the final task metrics against env steps and wall-clock seconds), and checkpoints atomically, so
that `train(..., resume=True)` continues a killed run from its last checkpoint: model, replay
buffer, VecNormalize statistics, step count and clock.

Configs are read the way RL Baselines3 Zoo reads its hyperparameter files, so `rl_zoo3 train
--gym-packages arm_envs --conf-file configs/ppo.yml` trains on the same settings; the zoo's
string-valued dicts ("dict(net_arch=[64, 64])") are parsed with `ast.literal_eval` on their
contents and a short list of allowed names (activation functions, replay buffer classes), never
with `eval`.
"""

from __future__ import annotations

import ast
import csv
import hashlib
import importlib
import inspect
import io
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecNormalize

import arm_envs  # noqa: F401  (registers the env ids)
from baselines.config import CONFIG_DIR, ConfigError, load_yaml
from baselines.rl.agents import (
    CHECKPOINT_DIR,
    CORRUPT_FILE_ERRORS,
    LATEST_FILE,
    MODEL_FILE,
    RUN_INFO_ATTRIBUTE,
    VECNORMALIZE_FILE,
    AgentLoadError,
    algo_class,
    checkpoint_paths,
    load_model,
    read_latest_checkpoint,
)
from baselines.rl.export import ACTOR_JSON, ExportReport, export_sb3

CURVE_CSV = "learning_curve.csv"
CURVE_PNG = "learning_curve.png"
RUN_JSON = "run.json"
TB_DIR = "tb"
#: Seed of the evaluation episodes: the same targets at every point of every run's curve.
EVAL_SEED = 10_000

#: Keys of a zoo entry that are not constructor arguments of the algorithm.
ZOO_KEYS = (
    "n_envs",
    "n_timesteps",
    "policy",
    "normalize",
    "env_wrapper",
    "env_kwargs",
    "policy_kwargs",
    "replay_buffer_class",
    "replay_buffer_kwargs",
    "noise_type",
    "noise_std",
)
#: Zoo keys our CLI does not implement: an error says so rather than silently ignoring them.
UNSUPPORTED_ZOO_KEYS = ("frame_stack", "callback", "vec_env_wrapper", "monitor_kwargs")
#: Constructor arguments the CLI sets itself (--seed, --out, ...), so a config may not.
RESERVED_KEYS = ("env", "seed", "verbose", "tensorboard_log", "device", "_init_setup_model")
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")
VEC_ENVS: dict[str, type[VecEnv]] = {"dummy": DummyVecEnv, "subproc": SubprocVecEnv}

#: Names a zoo dict-string may use besides literals (zoo configs write `nn.ReLU`, `th.nn.Tanh`).
_ACTIVATIONS = ("ReLU", "Tanh", "ELU", "LeakyReLU", "GELU", "SiLU", "Sigmoid")
ALLOWED_NAMES: dict[str, Any] = {
    **{f"nn.{name}": getattr(th.nn, name) for name in _ACTIVATIONS},
    **{f"th.nn.{name}": getattr(th.nn, name) for name in _ACTIVATIONS},
    "HerReplayBuffer": HerReplayBuffer,
    "ReplayBuffer": ReplayBuffer,
    "DictReplayBuffer": DictReplayBuffer,
    "None": None,
    "True": True,
    "False": False,
}
REPLAY_BUFFERS: dict[str, type[ReplayBuffer]] = {
    "HerReplayBuffer": HerReplayBuffer,
    "ReplayBuffer": ReplayBuffer,
    "DictReplayBuffer": DictReplayBuffer,
}
GOAL_KEYS = ("observation", "achieved_goal", "desired_goal")


# =============================================================================== configs
def parse_zoo_value(text: str, where: str) -> Any:
    """A zoo string like "dict(net_arch=[64, 64], activation_fn=nn.ReLU)" as a Python value.

    `dict(...)` calls with keyword arguments, literals (via `ast.literal_eval`) and the names in
    `ALLOWED_NAMES` are accepted; anything else (other calls, attributes, operators) is a
    ConfigError naming `where`: a config file must not be able to run code.
    """
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as error:
        raise ConfigError(f"{where}: cannot parse {text!r}: {error.msg}") from error
    return _convert(tree.body, text, where)


def _convert(node: ast.expr, text: str, where: str) -> Any:
    if isinstance(node, ast.Call):
        if not (isinstance(node.func, ast.Name) and node.func.id == "dict") or node.args:
            raise ConfigError(
                f"{where}: only dict(key=value, ...) calls are allowed in {text!r}, "
                f"found {ast.unparse(node)!r}"
            )
        if any(keyword.arg is None for keyword in node.keywords):
            raise ConfigError(f"{where}: '**' is not allowed in {text!r}")
        return {kw.arg: _convert(kw.value, text, where) for kw in node.keywords}
    if isinstance(node, (ast.Name, ast.Attribute)):
        name = ast.unparse(node)
        if name not in ALLOWED_NAMES:
            raise ConfigError(
                f"{where}: unknown name {name!r} in {text!r}; allowed: {sorted(ALLOWED_NAMES)}"
            )
        return ALLOWED_NAMES[name]
    if isinstance(node, (ast.List, ast.Tuple)):
        items = [_convert(item, text, where) for item in node.elts]
        return items if isinstance(node, ast.List) else tuple(items)
    if isinstance(node, ast.Dict):
        if any(key is None for key in node.keys):
            raise ConfigError(f"{where}: '**' is not allowed in {text!r}")
        return {
            _convert(key, text, where): _convert(value, text, where)  # type: ignore[arg-type]
            for key, value in zip(node.keys, node.values, strict=True)
        }
    try:
        return ast.literal_eval(node)
    except ValueError as error:
        raise ConfigError(
            f"{where}: {ast.unparse(node)!r} in {text!r} is not a literal, dict(...) or an "
            f"allowed name"
        ) from error


def _as_mapping(value: Any, where: str) -> dict[str, Any]:
    if isinstance(value, str):
        value = parse_zoo_value(value, where)
    if not isinstance(value, dict):
        raise ConfigError(f'{where}: expected a mapping or a "dict(...)" string, got {value!r}')
    return dict(value)


@dataclass
class RunConfig:
    """One env's entry of an algorithm's config file, validated and turned into Python objects."""

    algo: str
    env_id: str
    source: str
    raw: dict[str, Any]
    n_envs: int = 1
    n_timesteps: int = 100_000
    policy: str | type = "MultiInputPolicy"
    normalize: dict[str, Any] | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    env_wrappers: list[tuple[Callable[..., gym.Env], dict[str, Any]]] = field(default_factory=list)
    noise: tuple[str, float] | None = None
    algo_kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def uses_her(self) -> bool:
        return self.algo_kwargs.get("replay_buffer_class") is HerReplayBuffer


def default_config_path(algo: str) -> Path:
    return CONFIG_DIR / f"{algo.lower()}.yml"


def load_config_file(algo: str, path: str | Path | None = None) -> dict[str, RunConfig]:
    """Every entry of an algorithm's config file, validated (an error names the key and file)."""
    algo_class(algo)
    path = Path(default_config_path(algo) if path is None else path)
    content = load_yaml(path)
    configs = {}
    for env_id, entry in content.items():
        if not isinstance(entry, dict):
            raise ConfigError(f"{path}: entry {env_id!r} must be a mapping of hyperparameters")
        configs[str(env_id)] = parse_entry(algo, str(env_id), entry, str(path))
    return configs


def load_run_config(algo: str, env_id: str, path: str | Path | None = None) -> RunConfig:
    """The validated entry for `env_id` in `path` (default configs/<algo>.yml)."""
    configs = load_config_file(algo, path)
    key = env_id.split(":")[-1]
    if key not in configs:
        source = default_config_path(algo) if path is None else path
        raise ConfigError(
            f"{source}: no {algo.upper()} hyperparameters for {key!r}; it has {sorted(configs)}. "
            f"Add an entry (copy a similar env's) or pass --config FILE"
        )
    return configs[key]


def algo_parameters(algo: str) -> list[str]:
    """The constructor arguments of the algorithm a config entry may set."""
    parameters = inspect.signature(algo_class(algo).__init__).parameters
    return [name for name in parameters if name not in ("self", "policy", *RESERVED_KEYS)]


def parse_entry(algo: str, env_id: str, entry: dict[str, Any], source: str) -> RunConfig:
    """A zoo hyperparameter entry -> RunConfig, or a ConfigError naming the key and the file."""
    where = f"{source}: {env_id}"
    cls = algo_class(algo)
    valid = algo_parameters(algo)
    for key in entry:
        if key in UNSUPPORTED_ZOO_KEYS:
            raise ConfigError(
                f"{where}: key {key!r} is an RL Zoo option baselines.train does not support"
            )
        if key in RESERVED_KEYS:
            raise ConfigError(f"{where}: key {key!r} is set by the command line, not the config")
        if key not in ZOO_KEYS and key not in valid:
            raise ConfigError(
                f"{where}: unknown key {key!r} for {algo.upper()}; "
                f"valid: {sorted([*ZOO_KEYS, *valid])}"
            )
    config = RunConfig(algo=algo.lower(), env_id=env_id, source=source, raw=dict(entry))
    kwargs = {key: value for key, value in entry.items() if key not in ZOO_KEYS}

    config.n_envs = _positive_int(entry.get("n_envs", 1), f"{where}: n_envs")
    if "n_timesteps" not in entry:
        raise ConfigError(f"{where}: n_timesteps is required (the run's length in env steps)")
    config.n_timesteps = _positive_int(entry["n_timesteps"], f"{where}: n_timesteps")

    policy = entry.get("policy", "MultiInputPolicy")
    if isinstance(policy, str) and "." in policy:  # a policy class by dotted path, as in the zoo
        config.policy = _import_class(policy, BasePolicy, f"{where}: policy")
    elif policy in cls.policy_aliases:
        config.policy = policy
    else:
        raise ConfigError(
            f"{where}: unknown policy {policy!r} for {algo.upper()}; "
            f"valid: {sorted(cls.policy_aliases)} or a dotted path to a policy class"
        )

    normalize = entry.get("normalize", False)
    if isinstance(normalize, bool):
        config.normalize = {} if normalize else None
    else:
        config.normalize = _as_mapping(normalize, f"{where}: normalize")
        valid_norm = [
            p
            for p in inspect.signature(VecNormalize.__init__).parameters
            if p not in ("self", "venv", "training")
        ]
        unknown = sorted(set(config.normalize) - set(valid_norm))
        if unknown:
            raise ConfigError(f"{where}: normalize: unknown key(s) {unknown}; valid: {valid_norm}")
    if config.normalize is not None and "gamma" in kwargs:
        config.normalize.setdefault("gamma", float(kwargs["gamma"]))  # as the zoo does

    if "env_kwargs" in entry:
        config.env_kwargs = _as_mapping(entry["env_kwargs"], f"{where}: env_kwargs")
    if "env_wrapper" in entry:
        config.env_wrappers = _wrappers(entry["env_wrapper"], f"{where}: env_wrapper")

    if "policy_kwargs" in entry:
        kwargs["policy_kwargs"] = _as_mapping(entry["policy_kwargs"], f"{where}: policy_kwargs")
    if "replay_buffer_class" in entry:
        if "replay_buffer_class" not in valid:
            raise ConfigError(f"{where}: {algo.upper()} has no replay buffer (replay_buffer_class)")
        name = entry["replay_buffer_class"]
        if name not in REPLAY_BUFFERS:
            raise ConfigError(
                f"{where}: unknown replay_buffer_class {name!r}; valid: {sorted(REPLAY_BUFFERS)}"
            )
        kwargs["replay_buffer_class"] = REPLAY_BUFFERS[name]
    if "replay_buffer_kwargs" in entry:
        kwargs["replay_buffer_kwargs"] = _as_mapping(
            entry["replay_buffer_kwargs"], f"{where}: replay_buffer_kwargs"
        )
    if "noise_type" in entry:
        if "action_noise" not in valid:
            raise ConfigError(f"{where}: {algo.upper()} takes no action noise (noise_type)")
        noise_type = str(entry["noise_type"]).strip()
        if noise_type not in ("normal", "ornstein-uhlenbeck"):
            raise ConfigError(
                f"{where}: unknown noise_type {noise_type!r}; "
                "valid: ['normal', 'ornstein-uhlenbeck']"
            )
        config.noise = (
            noise_type,
            _positive_float(entry.get("noise_std", 0.1), f"{where}: noise_std"),
        )
    for key in SCHEDULE_KEYS:
        if isinstance(kwargs.get(key), str):
            kwargs[key] = _schedule(kwargs[key], f"{where}: {key}")
    if isinstance(kwargs.get("train_freq"), list):
        kwargs["train_freq"] = tuple(kwargs["train_freq"])
    for key in ("buffer_size", "batch_size", "n_steps", "n_epochs", "learning_starts"):
        if key in kwargs:
            kwargs[key] = _positive_int(
                kwargs[key], f"{where}: {key}", allow_zero=key == "learning_starts"
            )
    config.algo_kwargs = kwargs
    return config


def _schedule(value: str, where: str) -> LinearSchedule:
    kind, _, number = value.partition("_")
    try:
        start = float(number)
    except ValueError:
        start = math.nan
    if kind != "lin" or not math.isfinite(start):
        raise ConfigError(
            f"{where}: a schedule must look like 'lin_0.001' (linear to 0), got {value!r}"
        )
    return LinearSchedule(start=start, end=0.0, end_fraction=1.0)


def _wrappers(value: Any, where: str) -> list[tuple[Callable[..., gym.Env], dict[str, Any]]]:
    """Zoo env_wrapper forms: "module.Class", {"module.Class": {kwargs}}, or a list of those."""
    items = value if isinstance(value, list) else [value]
    wrappers = []
    for item in items:
        if isinstance(item, str):
            name, kwargs = item, {}
        elif isinstance(item, dict) and len(item) == 1:
            name, kwargs = next(iter(item.items()))
            kwargs = _as_mapping(kwargs or {}, f"{where}: {name}")
        else:
            raise ConfigError(
                f"{where}: expected 'module.Class' or {{'module.Class': {{...}}}}, got {item!r}"
            )
        wrappers.append((_import_class(str(name), gym.Wrapper, where), kwargs))
    return wrappers


def _import_class(name: str, base: type, where: str) -> Any:
    """The class at dotted path `name` (importlib, no eval), which must subclass `base`."""
    module_name, _, class_name = name.rpartition(".")
    try:
        found = getattr(importlib.import_module(module_name), class_name)
    except (ImportError, AttributeError, ValueError) as error:
        raise ConfigError(f"{where}: cannot import {name!r}: {error}") from error
    if not (isinstance(found, type) and issubclass(found, base)):
        raise ConfigError(f"{where}: {name!r} is not a {base.__module__}.{base.__name__} subclass")
    return found


def _positive_int(value: Any, where: str, allow_zero: bool = False) -> int:
    number = value
    if isinstance(value, float) and value.is_integer():
        number = int(value)
    if isinstance(number, bool) or not isinstance(number, int) or number < (0 if allow_zero else 1):
        raise ConfigError(
            f"{where} must be a {'non-negative' if allow_zero else 'positive'} integer, "
            f"got {value!r}"
        )
    return number


def _positive_float(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise ConfigError(f"{where} must be a positive number, got {value!r}")
    return float(value)


# ========================================================================= file helpers
def atomic_write(path: str | Path, write: Callable[[str], Any]) -> Path:
    """Write `path` through `write(temporary_path)`, then rename it into place.

    The temporary file sits in the same directory (so `os.replace` is an atomic rename) and is
    synced first: a kill at any moment leaves either the old file or the complete new one.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(str(temporary))
        with temporary.open("rb+") as stream:
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    _fsync_directory(path.parent)
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write(path, lambda temporary: Path(temporary).write_text(text))


def _fsync_directory(directory: Path) -> None:
    try:
        descriptor = os.open(directory, os.O_RDONLY)
    except OSError:  # not possible everywhere (e.g. Windows); the rename is still atomic
        return
    try:
        os.fsync(descriptor)
    except OSError:
        pass
    finally:
        os.close(descriptor)


# ============================================================================ the clock
class RunClock:
    """Wall-clock seconds of a run, continued across resumes; evaluation time kept apart."""

    def __init__(self, wall_offset: float = 0.0, eval_offset: float = 0.0) -> None:
        self._started = time.perf_counter()
        self._wall_offset = float(wall_offset)
        self.eval_seconds = float(eval_offset)

    def wall(self) -> float:
        return self._wall_offset + time.perf_counter() - self._started

    def train(self) -> float:
        """Seconds not spent in evaluation (collection, updates, checkpoints)."""
        return self.wall() - self.eval_seconds


# ============================================================================ callbacks
_SKIPPED_INFO_KEYS = ("is_success", "TimeLimit.truncated", "episode", "terminal_observation")


class LearningCurveCallback(EvalCallback):
    """SB3's EvalCallback, plus the curve: success rate and final task metrics per evaluation.

    Every evaluation resets the eval env with the same seed, so each point of the curve scores the
    same episodes (same targets); rows go to learning_curve.csv (rewritten atomically each time)
    and to TensorBoard (eval/success_rate, eval/final_<metric>).
    """

    def __init__(
        self,
        eval_env: VecEnv,
        run_dir: Path,
        clock: RunClock,
        eval_seed: int,
        n_eval_episodes: int,
        eval_freq: int,
        rows: list[dict[str, float]] | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(
            eval_env,
            n_eval_episodes=n_eval_episodes,
            eval_freq=1,  # our _on_step decides when; EvalCallback's evaluates on every call
            deterministic=True,
            verbose=max(verbose - 1, 0),  # SB3's own eval lines only at -v 2
        )
        self.report = verbose
        self.eval_every = int(eval_freq)
        self._last_bucket = -1
        self.run_dir = run_dir
        self.clock = clock
        self.eval_seed = eval_seed
        self.rows: list[dict[str, float]] = list(rows or [])
        self._finals: dict[str, list[float]] = {}

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        super()._log_success_callback(locals_, globals_)
        if locals_["done"]:
            for key, value in locals_["info"].items():
                if key in _SKIPPED_INFO_KEYS or key.startswith("reward_"):
                    continue
                if isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(
                    value, bool
                ):
                    self._finals.setdefault(key, []).append(float(value))

    def _init_callback(self) -> None:
        super()._init_callback()
        if self._last_bucket < 0:
            self._last_bucket = self.model.num_timesteps // max(self.eval_every, 1)

    def _on_step(self) -> bool:
        # On multiples of eval_every env steps (not calls), so a resumed run keeps the grid.
        if self.eval_every > 0 and self.num_timesteps // self.eval_every > self._last_bucket:
            self._last_bucket = self.num_timesteps // self.eval_every
            return self.evaluate_now()
        return True

    def evaluate_now(self) -> bool:
        """Evaluate at the current step (also used for the final point of a run)."""
        if self.rows and self.rows[-1]["steps"] == self.num_timesteps:
            return True
        started = time.perf_counter()
        self.eval_env.seed(self.eval_seed)
        self._finals = {}
        continue_training = super()._on_step()
        self.clock.eval_seconds += time.perf_counter() - started
        successes = self._is_success_buffer
        row: dict[str, float] = {
            "steps": float(self.num_timesteps),
            "wall_clock_s": round(self.clock.wall(), 2),
            "train_s": round(self.clock.train(), 2),
            "episodes": float(self.n_eval_episodes),
            "success_rate": float(np.mean(successes)) if successes else math.nan,
            "mean_reward": float(self.last_mean_reward),
        }
        for key, values in sorted(self._finals.items()):
            row[f"final_{key}_mean"] = float(np.mean(values))
            self.logger.record(f"eval/final_{key}", row[f"final_{key}_mean"])
        self.rows.append(row)
        write_curve(self.run_dir / CURVE_CSV, self.rows)
        if self.report:
            metrics = ", ".join(f"{k}={v:.4g}" for k, v in row.items() if k.startswith("final_"))
            print(
                f"eval @ {self.num_timesteps} steps ({row['wall_clock_s'] / 60:.1f} min): "
                f"success {row['success_rate']:.1%}, {metrics}"
            )
        return continue_training


class AtomicCheckpointCallback(BaseCallback):
    """Checkpoints every `save_freq` env steps, each file written atomically, then `latest.json`.

    A checkpoint is rl_model_<N>_steps.zip, rl_model_vecnormalize_<N>_steps.pkl and, for
    off-policy algorithms, rl_model_replay_buffer_<N>_steps.pkl (SB3 CheckpointCallback's names).
    `latest.json` is replaced only after all of them are on disk, so resuming never meets a
    half-written checkpoint. The `keep` newest models are kept, and only the newest replay buffer
    (the big file).

    Checkpoints are taken at the start of a rollout, the first one at or after each multiple of
    `save_freq`: there the previous rollout has been collected *and* trained on (PPO's update,
    SAC's gradient steps), and a replay buffer holds exactly num_timesteps transitions. A
    checkpoint at the last step of a PPO rollout would count that rollout's steps while holding
    weights that never learnt from them. So a run killed at any moment resumes having lost at
    most `save_freq` steps rounded up to whole rollouts (n_steps * n_envs for PPO).
    """

    def __init__(
        self, run_dir: Path, save_freq: int, clock: RunClock, keep: int = 3, verbose: int = 0
    ) -> None:
        super().__init__(verbose)
        self.directory = run_dir / CHECKPOINT_DIR
        self.save_freq = int(save_freq)
        self.clock = clock
        self.keep = max(1, int(keep))
        self.last_saved = -1

    def _init_callback(self) -> None:
        self.directory.mkdir(parents=True, exist_ok=True)
        if self.last_saved < 0:
            self.last_saved = self.model.num_timesteps

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        self._maybe_save()

    def _maybe_save(self) -> None:
        # On multiples of save_freq env steps, so a resumed run keeps the same grid.
        steps = self.model.num_timesteps
        if self.save_freq > 0 and steps // self.save_freq > self.last_saved // self.save_freq:
            self.save()

    def save(self) -> dict[str, Any]:
        """Write a checkpoint of the current state; return its latest.json record."""
        steps = int(self.model.num_timesteps)
        paths = checkpoint_paths(self.directory, steps)
        files: dict[str, str | None] = {"model": None, "vecnormalize": None, "replay_buffer": None}
        atomic_write(paths["model"], self.model.save)
        files["model"] = paths["model"].name
        vecnormalize = self.model.get_vec_normalize_env()
        if vecnormalize is not None:
            atomic_write(paths["vecnormalize"], vecnormalize.save)
            files["vecnormalize"] = paths["vecnormalize"].name
        if isinstance(self.model, OffPolicyAlgorithm) and self.model.replay_buffer is not None:
            atomic_write(paths["replay_buffer"], self.model.save_replay_buffer)
            files["replay_buffer"] = paths["replay_buffer"].name
        record = {
            "num_timesteps": steps,
            "wall_clock_s": self.clock.wall(),
            "eval_s": self.clock.eval_seconds,
            "files": files,
        }
        atomic_write_text(self.directory / LATEST_FILE, json.dumps(record, indent=2))
        self.last_saved = steps
        self._prune(steps)
        if self.verbose:
            print(f"checkpoint @ {steps} steps: {paths['model']}")
        return record

    def _prune(self, newest: int) -> None:
        steps = sorted(
            int(path.name.split("_")[-2])
            for path in self.directory.glob("rl_model_*_steps.zip")
            if path.name.split("_")[-2].isdigit()
        )
        for old in steps:
            paths = checkpoint_paths(self.directory, old)
            if old != newest:
                paths["replay_buffer"].unlink(missing_ok=True)
            if old in steps[: -self.keep]:
                paths["model"].unlink(missing_ok=True)
                paths["vecnormalize"].unlink(missing_ok=True)


class ProgressFileCallback(BaseCallback):
    """Keeps `path` holding the run's current num_timesteps (one small pwrite per env step).

    For watchdogs and the kill/resume test: what a run had reached when it died, to compare with
    the checkpoint it resumes from. The write goes to the page cache (no fsync), so it survives
    the process being killed, and costs about a microsecond.
    """

    def __init__(self, path: str | Path) -> None:
        super().__init__(0)
        self.path = Path(path)
        self._fd: int | None = None

    def _write(self) -> None:
        if self._fd is not None:
            os.pwrite(self._fd, f"{int(self.model.num_timesteps):>20}\n".encode(), 0)

    def _on_training_start(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT, 0o644)
        self._write()

    def _on_step(self) -> bool:
        self._write()
        return True

    def _on_training_end(self) -> None:
        self._write()
        self.close()

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def read_progress_file(path: str | Path) -> int:
    """The step count a ProgressFileCallback last wrote to `path`."""
    return int(Path(path).read_text().strip())


def remove_stale_temporaries(run_dir: Path) -> list[Path]:
    """Delete the temporary files (.NAME.PID.tmp) that killed runs left in `run_dir`.

    Only those of processes that no longer exist: the temporary of a live writer is its business.
    """
    removed = []
    for directory in (run_dir, run_dir / CHECKPOINT_DIR):
        for path in directory.glob(".*.tmp"):
            pid = path.name.rsplit(".", 2)[-2]
            if not pid.isdigit() or int(pid) == os.getpid() or _alive(int(pid)):
                continue
            path.unlink(missing_ok=True)
            removed.append(path)
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


# ========================================================================= the curve
def write_curve(path: Path, rows: Sequence[dict[str, float]]) -> None:
    """The learning curve as CSV (one row per evaluation), written atomically."""
    columns: list[str] = []
    for row in rows:
        columns += [key for key in row if key not in columns]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, restval="")
    writer.writeheader()
    for row in rows:
        writer.writerow({key: _csv_number(value) for key, value in row.items()})
    atomic_write_text(path, buffer.getvalue())


def _csv_number(value: float) -> str:
    if float(value).is_integer() and abs(value) < 1e15:
        return str(int(value))
    return f"{value:.6g}"


def read_curve(path: str | Path) -> list[dict[str, float]]:
    """The rows of a learning_curve.csv (empty if there is none)."""
    path = Path(path)
    if not path.is_file():
        return []
    with path.open(newline="") as stream:
        return [
            {key: float(value) for key, value in row.items() if value not in ("", None)}
            for row in csv.DictReader(stream)
        ]


def first_reaching(
    rows: Sequence[dict[str, float]], threshold: float = 0.95
) -> dict[str, float] | None:
    """The first evaluation whose success rate reaches `threshold` (None if none does)."""
    return next((row for row in rows if row.get("success_rate", 0.0) >= threshold), None)


def run_title(algo: str, env_id: str, env_kwargs: dict[str, Any], her: bool = False) -> str:
    """E.g. "SAC+HER on ArmReach-v0 (control_mode=ee_delta)"."""
    kwargs = ", ".join(f"{key}={value}" for key, value in env_kwargs.items())
    return f"{algo.upper()}{'+HER' if her else ''} on {env_id}" + (f" ({kwargs})" if kwargs else "")


def plot_learning_curve(
    rows: Sequence[dict[str, float]], path: str | Path, title: str = "", threshold: float = 0.95
) -> Path:
    """Success rate against env steps and against wall-clock minutes (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = np.array([row["steps"] for row in rows])
    minutes = np.array([row["wall_clock_s"] for row in rows]) / 60.0
    success = np.array([row.get("success_rate", math.nan) for row in rows]) * 100.0
    figure, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for axis, x, label in (
        (axes[0], steps, "env steps"),
        (axes[1], minutes, "wall-clock time (min, training + evaluation)"),
    ):
        axis.plot(x, success, marker="o", markersize=3)
        axis.axhline(
            threshold * 100.0, color="grey", linestyle="--", linewidth=1, label=f"{threshold:.0%}"
        )
        axis.set_xlabel(label)
        axis.set_ylim(-2, 102)
        axis.grid(alpha=0.3)
    axes[0].set_ylabel("success rate (%)")
    axes[0].legend(loc="lower right")
    figure.suptitle(title)
    figure.tight_layout()
    path = Path(path)
    atomic_write(path, lambda temporary: figure.savefig(temporary, dpi=90, format="png"))
    plt.close(figure)
    return path


# ============================================================================ envs
def make_env_factory(
    env_id: str, wrappers: Sequence[tuple[Callable[..., gym.Env], dict[str, Any]]]
) -> Callable[..., gym.Env]:
    """A picklable-enough env constructor: gym.make plus the config's wrappers."""
    spec = gym.spec(env_id)

    def make(**kwargs: Any) -> gym.Env:
        env = spec.make(**kwargs)
        for wrapper, wrapper_kwargs in wrappers:
            env = wrapper(env, **wrapper_kwargs)
        return env

    return make


def check_goal_env(env: gym.Env, env_id: str) -> None:
    """HER needs a goal-conditioned env: a Dict observation with goals, and compute_reward."""
    space = env.observation_space
    if not (isinstance(space, gym.spaces.Dict) and all(key in space.spaces for key in GOAL_KEYS)):
        raise ValueError(
            f"SAC+HER (replay_buffer_class: HerReplayBuffer) needs a goal-conditioned env with a "
            f"Dict observation {list(GOAL_KEYS)}; {env_id} observes {space}. Use PPO, or a config "
            f"entry without HerReplayBuffer"
        )
    if not callable(getattr(env.unwrapped, "compute_reward", None)):
        raise ValueError(
            f"SAC+HER needs {env_id} to define compute_reward(achieved, desired, info)"
        )


def build_vec_env(
    config: RunConfig,
    env_kwargs: dict[str, Any],
    n_envs: int,
    seed: int,
    vec_env: str = "dummy",
) -> VecEnv:
    """`n_envs` monitored copies of the env (success rate in the episode records)."""
    return make_vec_env(
        make_env_factory(config.env_id, config.env_wrappers),
        n_envs=n_envs,
        seed=seed,
        env_kwargs=env_kwargs,
        vec_env_cls=VEC_ENVS[vec_env],
        monitor_kwargs={"info_keywords": ("is_success",)},
    )


# ========================================================================== training
@dataclass
class TrainResult:
    """What a training run produced."""

    model: BaseAlgorithm
    run_dir: Path
    num_timesteps: int
    curve: list[dict[str, float]]
    resumed_from: int | None = None

    @property
    def final(self) -> dict[str, float] | None:
        return self.curve[-1] if self.curve else None


def default_run_dir(algo: str, env_id: str, seed: int) -> Path:
    return Path("runs") / f"{env_id.split(':')[-1]}_{algo.lower()}_s{seed}"


def train(
    algo: str,
    env_id: str,
    config: str | Path | None = None,
    timesteps: int | None = None,
    seed: int = 0,
    n_envs: int | None = None,
    out: str | Path | None = None,
    resume: bool = False,
    eval_freq: int | None = None,
    checkpoint_freq: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    eval_episodes: int | None = None,
    vec_env: str = "dummy",
    progress_bar: bool = True,
    threads: int | None = 1,
    verbose: int = 1,
    command: str | None = None,
    progress_file: str | Path | None = None,
    export: bool = False,
) -> TrainResult:
    """Train (or, with `resume`, continue) an agent; see the module docstring.

    `timesteps` is the run's total length in env steps (default: the config's n_timesteps); a
    resumed run trains what is left of it. `eval_freq` and `checkpoint_freq` are in env steps
    (summed over the vectorised envs); defaults: 20 evaluations of 50 episodes and 10 checkpoints
    per run. On resume, the hyperparameters, env kwargs, n_envs and seed come from the run's
    run.json, and so do the evaluation and checkpoint settings unless given.

    `progress_file`: a file kept holding the current step count (see ProgressFileCallback).
    `export`: also write the weights-only actor.json + actor.npz (baselines.rl.export) beside
    model.zip; a run directory that already holds them is re-exported at the end of every run,
    so that they never describe an older model than model.zip.
    """
    algo = algo.lower() if isinstance(algo, str) else algo
    algo_class(algo)
    if vec_env not in VEC_ENVS:
        raise ValueError(f"unknown vec_env {vec_env!r}; valid: {sorted(VEC_ENVS)}")
    gym.spec(env_id)  # an unknown id fails here, before anything is written
    if threads:
        th.set_num_threads(int(threads))
    run_dir = Path(out) if out is not None else default_run_dir(algo, env_id, seed)

    checkpoint: dict[str, Any] | None = None
    if resume and config is not None:
        raise ValueError(
            f"--resume continues {run_dir} with the hyperparameters in its {RUN_JSON}; "
            "drop --config"
        )
    if resume:
        checkpoint = read_latest_checkpoint(run_dir)
        remove_stale_temporaries(run_dir)
        saved = _read_run_json(run_dir)
        _check_resume_matches(saved, algo, env_id, env_kwargs, n_envs, run_dir)
        run_config = parse_entry(
            algo, saved["env_id"], saved["hyperparams"], str(run_dir / RUN_JSON)
        )
        env_kwargs = dict(saved["env_kwargs"])
        n_envs = int(saved["n_envs"])
        seed = int(saved["seed"])
        total = int(timesteps if timesteps is not None else saved["total_timesteps"])
        eval_freq = saved.get("eval_freq") if eval_freq is None else eval_freq
        checkpoint_freq = (
            saved.get("checkpoint_freq") if checkpoint_freq is None else checkpoint_freq
        )
        eval_episodes = saved.get("eval_episodes") if eval_episodes is None else eval_episodes
    else:
        existing = [
            p for p in (run_dir / MODEL_FILE, run_dir / CHECKPOINT_DIR / LATEST_FILE) if p.exists()
        ]
        if existing:
            raise FileExistsError(
                f"{run_dir} already holds a run ({existing[0]}); pass --resume to continue it, "
                f"or choose another --out"
            )
        run_config = load_run_config(algo, env_id, config)
        env_kwargs = {**run_config.env_kwargs, **(env_kwargs or {})}
        n_envs = run_config.n_envs if n_envs is None else int(n_envs)
        total = int(timesteps if timesteps is not None else run_config.n_timesteps)
    if n_envs < 1:
        raise ValueError(f"n_envs must be a positive int, got {n_envs!r}")
    if total < 1:
        raise ValueError(f"timesteps must be a positive int, got {total!r}")
    eval_freq = max(total // 20, 1) if eval_freq is None else eval_freq
    checkpoint_freq = max(total // 10, 1) if checkpoint_freq is None else checkpoint_freq
    eval_episodes = 50 if eval_episodes is None else eval_episodes
    for name, value in (
        ("eval_freq", eval_freq),
        ("checkpoint_freq", checkpoint_freq),
        ("eval_episodes", eval_episodes),
    ):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive int, got {value!r}")

    # A probe env: the goal check and a clear error for bad env kwargs, before any file is made.
    probe = make_env_factory(env_id, run_config.env_wrappers)(**env_kwargs)
    try:
        if run_config.uses_her:
            check_goal_env(probe, env_id)
    finally:
        probe.close()

    run_dir.mkdir(parents=True, exist_ok=True)
    done = checkpoint["num_timesteps"] if checkpoint else 0
    env_seed = seed + done  # a resumed run meets new episodes, not a replay of the first ones
    train_env = build_vec_env(run_config, env_kwargs, n_envs, env_seed, vec_env)
    if run_config.normalize is not None:
        stats = checkpoint["files"].get("vecnormalize") if checkpoint else None
        if stats is not None:
            train_env = _load_vecnormalize(stats, train_env)
        else:
            train_env = VecNormalize(train_env, **run_config.normalize)
    n_eval_envs = min(eval_episodes, 10)
    eval_env = build_vec_env(run_config, env_kwargs, n_eval_envs, EVAL_SEED, "dummy")
    if run_config.normalize is not None:
        eval_kwargs = {**run_config.normalize, "norm_reward": False}
        eval_env = VecNormalize(eval_env, training=False, **eval_kwargs)

    run_info = {
        "algo": algo,
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "normalize": run_config.normalize is not None,
        "seed": seed,
        "n_envs": n_envs,
        "config": run_config.source,
    }
    schedule = {
        "eval_freq": eval_freq,
        "eval_episodes": eval_episodes,
        "checkpoint_freq": checkpoint_freq,
    }
    if checkpoint:
        model = load_model(
            algo,
            checkpoint["files"]["model"],
            env=train_env,
            tensorboard_log=str(run_dir / TB_DIR),
            verbose=max(verbose - 1, 0),
        )
        model.set_random_seed(seed + done)
        buffer = checkpoint["files"].get("replay_buffer")
        if isinstance(model, OffPolicyAlgorithm) and buffer is not None:
            try:
                with warnings.catch_warnings():  # the envs restart: cutting the episode is right
                    warnings.filterwarnings("ignore", "The last trajectory in the replay buffer")
                    model.load_replay_buffer(buffer, truncate_last_traj=True)
            except CORRUPT_FILE_ERRORS as error:
                raise AgentLoadError(
                    f"{buffer}: not a readable replay buffer ({error!r})"
                ) from error
        clock = RunClock(checkpoint.get("wall_clock_s", 0.0), checkpoint.get("eval_s", 0.0))
        rows = [row for row in read_curve(run_dir / CURVE_CSV) if row["steps"] <= done]
        if verbose:
            print(f"resuming {run_dir} from the checkpoint at {done} steps", flush=True)
    else:
        model = _new_model(run_config, train_env, seed, max(verbose - 1, 0), run_dir)
        clock = RunClock()
        rows = []
        _write_run_json(run_dir, run_config, {**run_info, **schedule}, total, vec_env, command)
    setattr(model, RUN_INFO_ATTRIBUTE, run_info)

    curve = LearningCurveCallback(
        eval_env,
        run_dir,
        clock,
        EVAL_SEED,
        eval_episodes,
        eval_freq=eval_freq,
        rows=rows,
        verbose=verbose,
    )
    checkpoints = AtomicCheckpointCallback(run_dir, checkpoint_freq, clock, verbose=verbose)
    checkpoints.model = model
    checkpoints.last_saved = done
    callbacks: list[BaseCallback] = [curve, checkpoints]
    progress = ProgressFileCallback(progress_file) if progress_file is not None else None
    if progress is not None:
        callbacks.insert(0, progress)
    remaining = total - done
    if remaining > 0:
        try:
            model.learn(
                total_timesteps=remaining,
                callback=callbacks,
                reset_num_timesteps=checkpoint is None,
                tb_log_name="run",
                progress_bar=progress_bar,
            )
        except KeyboardInterrupt:
            checkpoints.save()
            print(
                f"\ninterrupted at {model.num_timesteps} steps; checkpoint written. Continue with "
                f"--resume --out {run_dir}",
                file=sys.stderr,
            )
            raise
        finally:
            train_env.close()
            if progress is not None:
                progress.close()
        curve.evaluate_now()  # the run's last point, unless an evaluation just happened
    else:
        train_env.close()
        if verbose:
            print(f"{run_dir}: already at {done} >= {total} steps; rewriting the final files only")
    eval_env.close()
    if checkpoints.last_saved != model.num_timesteps:
        checkpoints.save()
    _save_final(model, run_dir)
    if export or (run_dir / ACTOR_JSON).exists():
        report = export_trained(model, run_dir)
        if verbose:
            print(report)
    title = run_title(algo, env_id, env_kwargs, run_config.uses_her)
    plot_learning_curve(curve.rows, run_dir / CURVE_PNG, title=title)
    _update_run_json(run_dir, curve.rows, int(model.num_timesteps), total)
    return TrainResult(
        model,
        run_dir,
        int(model.num_timesteps),
        curve.rows,
        resumed_from=done if checkpoint else None,
    )


def _new_model(
    config: RunConfig, env: VecEnv, seed: int, verbose: int, run_dir: Path
) -> BaseAlgorithm:
    kwargs = dict(config.algo_kwargs)
    if config.noise is not None:
        noise_type, std = config.noise
        n = int(np.prod(env.action_space.shape))
        noise_cls = NormalActionNoise if noise_type == "normal" else OrnsteinUhlenbeckActionNoise
        kwargs["action_noise"] = noise_cls(mean=np.zeros(n), sigma=std * np.ones(n))
    try:
        return algo_class(config.algo)(
            config.policy,
            env,
            seed=seed,
            verbose=verbose,
            device="cpu",
            tensorboard_log=str(run_dir / TB_DIR),
            **kwargs,
        )
    except (TypeError, ValueError, AssertionError) as error:
        raise ConfigError(f"{config.source}: {config.env_id}: {error}") from error


def export_trained(model: BaseAlgorithm, run_dir: Path) -> ExportReport:
    """Export the run's final model (just saved as model.zip) to actor.json + actor.npz."""
    run = getattr(model, RUN_INFO_ATTRIBUTE, None) or {}
    model_path = run_dir / MODEL_FILE
    source = {
        "model_file": MODEL_FILE,
        "model_sha256": hashlib.sha256(model_path.read_bytes()).hexdigest(),
        "num_timesteps": int(model.num_timesteps),
        "env_id": run.get("env_id"),
        "env_kwargs": run.get("env_kwargs"),
        "versions": {key: _versions()[key] for key in ("stable_baselines3", "torch")},
    }
    return export_sb3(model, model.get_vec_normalize_env(), run_dir, source=source)


def _load_vecnormalize(path: Path, venv: VecEnv) -> VecNormalize:
    try:
        stats = VecNormalize.load(str(path), venv)
    except CORRUPT_FILE_ERRORS as error:
        raise AgentLoadError(f"{path}: not readable VecNormalize statistics ({error})") from error
    stats.training = True
    return stats


def _save_final(model: BaseAlgorithm, run_dir: Path) -> None:
    atomic_write(run_dir / MODEL_FILE, model.save)
    vecnormalize = model.get_vec_normalize_env()
    if vecnormalize is not None:
        atomic_write(run_dir / VECNORMALIZE_FILE, vecnormalize.save)


def _versions() -> dict[str, str]:
    import mujoco
    import stable_baselines3

    return {
        "python": sys.version.split()[0],
        "stable_baselines3": stable_baselines3.__version__,
        "torch": th.__version__,
        "gymnasium": gym.__version__,
        "mujoco": mujoco.__version__,
    }


def _write_run_json(
    run_dir: Path,
    config: RunConfig,
    info: dict[str, Any],
    total: int,
    vec_env: str,
    command: str | None,
) -> None:
    record = {
        **info,
        "total_timesteps": total,
        "vec_env": vec_env,
        "hyperparams": config.raw,
        "command": command,
        "versions": _versions(),
    }
    atomic_write_text(run_dir / RUN_JSON, json.dumps(record, indent=2, default=str))


def _read_run_json(run_dir: Path) -> dict[str, Any]:
    path = run_dir / RUN_JSON
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"cannot resume: {path} is missing") from None
    except ValueError as error:
        raise AgentLoadError(f"{path}: not valid JSON ({error})") from error


def _update_run_json(run_dir: Path, rows: list[dict[str, float]], steps: int, total: int) -> None:
    record = _read_run_json(run_dir)
    reached = first_reaching(rows)
    record["num_timesteps"] = steps
    record["total_timesteps"] = total
    record["final_eval"] = rows[-1] if rows else None
    record["first_95"] = reached
    atomic_write_text(run_dir / RUN_JSON, json.dumps(record, indent=2, default=str))


def _check_resume_matches(
    saved: dict[str, Any],
    algo: str,
    env_id: str,
    env_kwargs: dict[str, Any] | None,
    n_envs: int | None,
    run_dir: Path,
) -> None:
    mismatches = []
    if saved.get("algo") != algo:
        mismatches.append(f"algo {algo!r} (the run is {saved.get('algo')!r})")
    if saved.get("env_id", "").split(":")[-1] != env_id.split(":")[-1]:
        mismatches.append(f"env {env_id!r} (the run is {saved.get('env_id')!r})")
    if env_kwargs and {**saved.get("env_kwargs", {}), **env_kwargs} != saved.get("env_kwargs"):
        mismatches.append(f"env_kwargs {env_kwargs} (the run has {saved.get('env_kwargs')})")
    if n_envs is not None and n_envs != saved.get("n_envs"):
        mismatches.append(f"n_envs {n_envs} (the run has {saved.get('n_envs')})")
    if mismatches:
        raise ValueError(f"--resume {run_dir}: " + "; ".join(mismatches))


__all__ = [
    "ALLOWED_NAMES",
    "AtomicCheckpointCallback",
    "LearningCurveCallback",
    "ProgressFileCallback",
    "RunClock",
    "RunConfig",
    "TrainResult",
    "atomic_write",
    "first_reaching",
    "load_config_file",
    "load_run_config",
    "parse_entry",
    "parse_zoo_value",
    "plot_learning_curve",
    "read_curve",
    "read_progress_file",
    "remove_stale_temporaries",
    "train",
    "write_curve",
]
