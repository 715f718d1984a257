"""Hyperparameter files in RL Baselines3 Zoo's format, read safely and validated.

`load_run_config("ppo", "ArmReach-v0")` is the env's entry of configs/ppo.yml as a `RunConfig`:
the zoo keys (n_envs, n_timesteps, policy, normalize, env_kwargs, env_wrapper, noise, ...) turned
into Python objects, and the rest checked against the algorithm's constructor. An error names the
key and the file.

Configs are read the way the zoo reads them, so `rl_zoo3 train --gym-packages arm_envs
--conf-file configs/ppo.yml` trains on the same settings; the zoo's string-valued dicts
("dict(net_arch=[64, 64])") are parsed with `ast.literal_eval` on their contents and a short list
of allowed names (activation functions, replay buffer classes), never with `eval`.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch as th
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecNormalize

from baselines.config import CONFIG_DIR, ConfigError, load_yaml
from baselines.rl.agents import algo_class

#: An env_wrapper of a config: the wrapper class (called as wrapper(env, **kwargs)) and its kwargs.
EnvWrapper = tuple[Callable[..., gym.Env], dict[str, Any]]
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
    env_wrappers: list[EnvWrapper] = field(default_factory=list)
    noise: tuple[str, float] | None = None
    algo_kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def uses_her(self) -> bool:
        return self.algo_kwargs.get("replay_buffer_class") is HerReplayBuffer


def default_config_path(algo: str) -> Path:
    """configs/<algo>.yml: the hyperparameter file `baselines.train` reads by default."""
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


def _wrappers(value: Any, where: str) -> list[EnvWrapper]:
    """Zoo env_wrapper forms: "module.Class", {"module.Class": {kwargs}}, or a list of those."""
    items = value if isinstance(value, list) else [value]
    wrappers: list[EnvWrapper] = []
    for item in items:
        kwargs: dict[str, Any]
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


def _import_class(name: str, base: type, where: str) -> type:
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


__all__ = [
    "ALLOWED_NAMES",
    "REPLAY_BUFFERS",
    "EnvWrapper",
    "RunConfig",
    "algo_parameters",
    "default_config_path",
    "load_config_file",
    "load_run_config",
    "parse_entry",
    "parse_zoo_value",
]
