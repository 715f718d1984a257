"""Hyperparameter files in RL Baselines3 Zoo's format, read by the zoo's own code.

`load_run_config("ppo", "ArmReach-v0")` is the env's entry of configs/ppo.yml as a `RunConfig`.
The file is read by `baselines.config.load_yaml` (bounded size and alias expansion, duplicate
and non-string keys refused), the entry picked as rl_zoo3's `read_hyperparameters` picks it (the
env's entry, else a `default` one), and rl_zoo3's `ExperimentManager` preprocesses the entry
(`_preprocess_hyperparams`: n_envs, n_timesteps, env_kwargs, normalize, schedules such as
"lin_0.001", train_freq lists, a policy class by dotted path, env_wrapper, callback); action
noise is the zoo's too (`RunConfig.model_kwargs`, which needs the env's action space). So
`python -m baselines.train` and `python -m rl_zoo3.train --conf-file configs/ppo.yml` read a
file the same way.

What this module adds to the zoo's reading, and why:

- Nothing from a config is eval()ed. The zoo evaluates the strings of policy_kwargs,
  replay_buffer_class, replay_buffer_kwargs, normalize and monitor_kwargs as Python in its own
  namespace, so a config file from a stranger could run any code. Here such strings are turned
  into values first, by `parse_zoo_value` (literals, `dict(...)` and the names in
  `ALLOWED_NAMES`) and `REPLAY_BUFFERS`, and the zoo is handed no string to evaluate. Only
  .yml/.yaml files are read (the zoo exec()s a .py config).
- A dotted path (policy, env_wrapper, callback) must name a class defined in one of the project's
  modules for that kind (`ALLOWED_CLASS_MODULES`: baselines.rl.agents, baselines.rl.wrappers,
  baselines.rl.callbacks), checked as a string before anything is imported, in every entry of
  the file (not only the one a run reads), then a subclass of the expected base: the zoo
  constructs these with the keyword arguments the YAML gives, and an arbitrary class (SB3's
  CheckpointCallback, gymnasium's RecordVideo) would write files wherever its arguments say.
  The project's own classes still take their arguments from the config (ProgressFileCallback's
  path, AtomicCheckpointCallback's run_dir: files they write), so training with a stranger's
  config writes where it says; reading one runs nothing.
- Errors that name the key and the file: an unknown key (a typo the zoo would hand to the
  algorithm's constructor) with the valid ones; an env_kwargs that is no YAML mapping (the zoo
  hands it to gym.make as is); zoo keys baselines.train cannot honour (`UNSUPPORTED_ZOO_KEYS`:
  evaluation and `load_agent` would not reproduce them), refused rather than ignored.
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import copy
import importlib
import inspect
import io
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch as th
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

import arm_envs  # (registers the env ids, which the zoo's ExperimentManager looks up)
from baselines.config import CONFIG_DIR, ConfigError, load_yaml
from baselines.rl.agents import algo_class


@contextlib.contextmanager
def gymnasium_kept_as_is() -> Iterator[None]:
    """Undo, on leaving, what importing rl_zoo3 does to other libraries: rl_zoo3.gym_patches
    replaces Gymnasium's TimeLimit (so every env made afterwards adds
    info["TimeLimit.truncated"] at its time limit) and sets numpy.bool8. The project reads
    configs with the zoo's code but keeps Gymnasium's envs as they are; `python -m
    rl_zoo3.train` and `baselines.zoo` run the zoo with its patch, as it expects."""
    import gymnasium.envs.registration
    import gymnasium.wrappers
    import gymnasium.wrappers.common
    import numpy

    places = (gymnasium.wrappers, gymnasium.wrappers.common, gymnasium.envs.registration)
    # (what each module held under the name before: the registration module holds none)
    saved = [vars(place).get("TimeLimit", _ABSENT) for place in places]
    had_bool8 = "bool8" in vars(numpy)
    try:
        yield
    finally:
        for place, original in zip(places, saved, strict=True):
            if original is _ABSENT:
                vars(place).pop("TimeLimit", None)
            else:
                vars(place)["TimeLimit"] = original
        if not had_bool8:
            vars(numpy).pop("bool8", None)


_ABSENT = object()

with gymnasium_kept_as_is():
    from rl_zoo3.exp_manager import ExperimentManager

#: The repository root (configs/' parent): run.json records a config inside it relative to it.
REPO_ROOT = CONFIG_DIR.parent

#: Keys of a zoo entry that are not constructor arguments of the algorithm.
ZOO_KEYS = (
    "n_envs",
    "n_timesteps",
    "policy",
    "normalize",
    "env_wrapper",
    "env_kwargs",
    "callback",
    "policy_kwargs",
    "replay_buffer_class",
    "replay_buffer_kwargs",
    "noise_type",
    "noise_std",
)
#: Zoo keys baselines.train refuses: what they do to observations (frame stacking, a VecEnv
#: wrapper) is not redone where an agent is evaluated or loaded; monitor_kwargs would replace the
#: Monitor's info_keywords, which the learning curve's success rate needs.
UNSUPPORTED_ZOO_KEYS = ("frame_stack", "vec_env_wrapper", "monitor_kwargs")
#: Constructor arguments the CLI sets itself (--seed, --out, ...), so a config may not.
RESERVED_KEYS = ("env", "seed", "verbose", "tensorboard_log", "device", "_init_setup_model")
#: The file types read: the zoo would exec() a .py config, or import a module named otherwise.
CONFIG_SUFFIXES = (".yml", ".yaml")
#: The modules whose classes a config may name by dotted path, per key (a class defined there,
#: not one they import): the zoo constructs them with the config's keyword arguments. Policies
#: are otherwise named by the algorithm's aliases (MlpPolicy, MultiInputPolicy, ...).
ALLOWED_CLASS_MODULES: dict[str, tuple[str, ...]] = {
    "policy": ("baselines.rl.agents",),
    "env_wrapper": ("baselines.rl.wrappers",),
    "callback": ("baselines.rl.callbacks",),
}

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


@dataclass
class RunConfig:
    """One env's entry of an algorithm's config file, as the zoo preprocesses it.

    `raw` is the entry as written (recorded in run.json, re-read on --resume); `algo_kwargs` the
    algorithm's constructor arguments (noise_type/noise_std still as written: see model_kwargs).
    """

    algo: str
    env_id: str
    source: str
    raw: dict[str, Any]
    manager: ExperimentManager = field(repr=False)
    n_envs: int = 1
    n_timesteps: int = 100_000
    policy: str | type = "MultiInputPolicy"
    normalize: dict[str, Any] | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    env_wrapper: Callable[[gym.Env], gym.Env] | None = None
    callbacks: list[BaseCallback] = field(default_factory=list)
    algo_kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def uses_her(self) -> bool:
        return self.algo_kwargs.get("replay_buffer_class") is HerReplayBuffer

    def model_kwargs(self, env: VecEnv) -> dict[str, Any]:
        """The constructor arguments for `env`: algo_kwargs with the zoo's action noise."""
        with _quiet():
            return self.manager._preprocess_action_noise(dict(self.algo_kwargs), {}, env)


def default_config_path(algo: str) -> Path:
    """configs/<algo>.yml: the hyperparameter file `baselines.train` reads by default."""
    return CONFIG_DIR / f"{algo.lower()}.yml"


def load_config_file(algo: str, path: str | Path | None = None) -> dict[str, RunConfig]:
    """Every env entry of an algorithm's config file, preprocessed (an error names the key and
    the file). A `default` entry (the zoo's fallback for envs without one) is checked as such:
    preprocessed as the entry of an arm_envs env that has none of its own (the first in
    `arm_envs.ENV_IDS`'s order; the first of them if every one has its own), and returned under
    the key "default" with env_id "default"."""
    algo_class(algo)
    path = _config_path(algo, path)
    content = _read_file(path)
    configs = {}
    for env_id in content:  # (load_yaml refuses keys that are not strings)
        if env_id == "default":
            configs[env_id] = _read_default(algo, content[env_id], path, content)
            continue
        if env_id not in gym.registry:
            raise ConfigError(
                f"{path}: entry {env_id!r} is not a registered env id (nor 'default'); "
                f"arm_envs registers {sorted(arm_envs.ENV_IDS)}"
            )
        configs[env_id] = _read_entry(algo, env_id, path, content)
    return configs


def _read_default(algo: str, entry: Any, path: Path, content: dict[Any, Any]) -> RunConfig:
    if not isinstance(entry, dict):
        raise ConfigError(f"{path}: entry 'default' must be a mapping of hyperparameters")
    without = [env_id for env_id in arm_envs.ENV_IDS if env_id not in content]
    probe = (without or list(arm_envs.ENV_IDS))[0]
    return _preprocess(algo, "default", entry, str(path), _manager(algo, probe, None))


def load_run_config(algo: str, env_id: str, path: str | Path | None = None) -> RunConfig:
    """The preprocessed entry for `env_id` in `path` (default configs/<algo>.yml)."""
    algo_class(algo)
    return _read_entry(algo, env_id.split(":")[-1], _config_path(algo, path))


def parse_entry(algo: str, env_id: str, entry: dict[str, Any], source: str) -> RunConfig:
    """A zoo hyperparameter entry (say, run.json's) -> RunConfig, or a ConfigError naming the
    key and `source`."""
    algo_class(algo)
    key = env_id.split(":")[-1]
    return _preprocess(algo, key, entry, source, _manager(algo, key, None))


def config_record(source: str | Path) -> str:
    """How run.json records the config file a run read: relative to the repository root when
    the file lies inside it (say "configs/ppo.yml"), else its absolute path."""
    path = Path(source).resolve()
    try:
        return path.relative_to(REPO_ROOT).as_posix()
    except ValueError:
        return str(path)


def recorded_config_path(record: str | Path) -> Path:
    """The config file that run.json's `config` names: an absolute path as it is, a relative one
    (`config_record`'s form) under the repository root."""
    path = Path(record)
    return path if path.is_absolute() else REPO_ROOT / path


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


# ============================================================================ reading
def _config_path(algo: str, path: str | Path | None) -> Path:
    path = Path(default_config_path(algo) if path is None else path)
    if path.suffix not in CONFIG_SUFFIXES:
        raise ConfigError(
            f"{path}: a hyperparameter file must be YAML ({' or '.join(CONFIG_SUFFIXES)}); "
            f"got {path.suffix or 'no suffix'!r} (RL Zoo would run a .py config as code)"
        )
    return path


def _read_file(path: Path) -> dict[str, Any]:
    """The file's entries (`load_yaml`: bounded, no duplicate or non-string keys), every
    entry's class names checked against the allow-list (strings only, nothing imported)."""
    content = load_yaml(path)
    for key, entry in content.items():
        if isinstance(entry, dict):
            _check_names(entry, f"{path}: {key}")
    return content


def _read_entry(
    algo: str, env_id: str, path: Path, content: dict[str, Any] | None = None
) -> RunConfig:
    """`env_id`'s entry in `path` (the entry, else `default`, as the zoo's read_hyperparameters
    picks it), with errors that name the key and the file. `content`: the file as `_read_file`
    read it (read here if None).

    The file is read by `load_yaml` only, not by the zoo's read_hyperparameters: that re-reads
    it with PyYAML's plain safe_load (no bounds; duplicate keys last-wins) and pprints the
    entry, which expands whatever the entry's aliases share."""
    if content is None:
        content = _read_file(path)
    if env_id not in content and "default" not in content:
        raise ConfigError(
            f"{path}: no {algo.upper()} hyperparameters for {env_id!r}; it has "
            f"{sorted(content)}. Add an entry (copy a similar env's) or pass --config FILE"
        )
    entry = content[env_id] if env_id in content else content["default"]
    if not isinstance(entry, dict):
        raise ConfigError(f"{path}: entry {env_id!r} must be a mapping of hyperparameters")
    manager = _manager(algo, env_id, path)
    return _preprocess(algo, env_id, entry, str(path), manager)


def _manager(algo: str, env_id: str, path: Path | None) -> ExperimentManager:
    """An ExperimentManager that only reads: its log folder is os.devnull, so it finds no runs
    and, as nothing here calls setup_experiment, creates no folder."""
    if env_id not in gym.registry:  # (the manager looks the id up; a clear error instead)
        raise ConfigError(
            f"unknown env id {env_id!r}; arm_envs registers {sorted(arm_envs.ENV_IDS)}"
        )
    return ExperimentManager(
        argparse.Namespace(),
        algo.lower(),
        env_id,
        log_folder=os.devnull,
        config=None if path is None else str(path),
        verbose=0,
    )


def _preprocess(
    algo: str, env_id: str, entry: dict[str, Any], source: str, manager: ExperimentManager
) -> RunConfig:
    """Check `entry` (from `source`), turn the strings the zoo would evaluate into values, then
    hand it to the zoo's _preprocess_hyperparams."""
    where = f"{source}: {env_id}"
    _check_keys(algo, entry, where)
    raw = copy.deepcopy(entry)
    # (a deep copy: the zoo and SB3 change what they are given, e.g. normalize gets gamma and
    # SAC's policy_kwargs use_sde, and `raw` must stay as written)
    hyperparams = _defused(copy.deepcopy(entry), where)
    n_envs = _positive_int(hyperparams.get("n_envs", 1), f"{where}: n_envs")
    if "n_timesteps" not in hyperparams:
        raise ConfigError(f"{where}: n_timesteps is required (the run's length in env steps)")
    n_timesteps = _positive_int(hyperparams["n_timesteps"], f"{where}: n_timesteps")
    if "policy" not in hyperparams:
        raise ConfigError(f"{where}: policy is required (e.g. MultiInputPolicy)")
    _check_policy(algo, hyperparams["policy"], where)
    _check_classes(hyperparams.get("env_wrapper"), gym.Wrapper, where, "env_wrapper")
    _check_classes(hyperparams.get("callback"), BaseCallback, where, "callback")
    try:
        with _quiet():
            kwargs, env_wrapper, callbacks, _ = manager._preprocess_hyperparams(hyperparams)
    except (ValueError, TypeError, KeyError, AttributeError, ImportError, AssertionError) as error:
        raise ConfigError(f"{where}: {type(error).__name__}: {error}") from error
    normalize = dict(manager.normalize_kwargs) if manager.normalize else None
    if normalize is not None:
        valid = [
            name
            for name in inspect.signature(VecNormalize.__init__).parameters
            if name not in ("self", "venv", "training")
        ]
        unknown = sorted(set(normalize) - set(valid))
        if unknown:
            raise ConfigError(f"{where}: normalize: unknown key(s) {unknown}; valid: {valid}")
    return RunConfig(
        algo=algo.lower(),
        env_id=env_id,
        source=source,
        raw=raw,
        manager=manager,
        n_envs=n_envs,
        n_timesteps=n_timesteps,
        policy=kwargs.pop("policy"),
        normalize=normalize,
        env_kwargs=dict(manager.env_kwargs),
        env_wrapper=env_wrapper,
        callbacks=callbacks,
        algo_kwargs=kwargs,
    )


def _check_keys(algo: str, entry: dict[str, Any], where: str) -> None:
    parameters = inspect.signature(algo_class(algo).__init__).parameters
    valid = [name for name in parameters if name not in ("self", "policy", *RESERVED_KEYS)]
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


def _defused(hyperparams: dict[str, Any], where: str) -> dict[str, Any]:
    """`hyperparams` with every string the zoo would eval() replaced by its value."""
    env_kwargs = hyperparams.get("env_kwargs", {})
    if not isinstance(env_kwargs, dict):
        raise ConfigError(
            f"{where}: env_kwargs must be a YAML mapping such as {{control_mode: ee_delta}} "
            f"(RL Zoo passes it to gym.make as is), got {env_kwargs!r}"
        )
    for key in ("policy_kwargs", "replay_buffer_kwargs", "normalize"):
        if isinstance(hyperparams.get(key), str):
            hyperparams[key] = _as_mapping(hyperparams[key], f"{where}: {key}")
    normalize = hyperparams.get("normalize", False)
    if not isinstance(normalize, (bool, dict)):
        raise ConfigError(
            f'{where}: normalize must be true, false, a mapping or a "dict(...)" string, '
            f"got {normalize!r}"
        )
    noise_type = hyperparams.get("noise_type")
    if noise_type is not None:  # (the zoo raises a bare RuntimeError or KeyError here)
        if str(noise_type).strip() not in ("normal", "ornstein-uhlenbeck"):
            raise ConfigError(
                f"{where}: unknown noise_type {noise_type!r}; "
                "valid: ['normal', 'ornstein-uhlenbeck']"
            )
        if "noise_std" not in hyperparams:
            raise ConfigError(f"{where}: noise_type needs noise_std (the noise's scale)")
    name = hyperparams.get("replay_buffer_class")
    if isinstance(name, str):
        if name not in REPLAY_BUFFERS:
            raise ConfigError(
                f"{where}: unknown replay_buffer_class {name!r}; valid: {sorted(REPLAY_BUFFERS)}"
            )
        hyperparams["replay_buffer_class"] = REPLAY_BUFFERS[name]
    return hyperparams


def _check_names(entry: dict[str, Any], where: str) -> None:
    """Every class an entry names by dotted path (policy, env_wrapper, callback) must be on the
    allow-list: a check of the strings, before anything is imported. Done for every entry of a
    file, not only the one a run reads: `python -m rl_zoo3.train` with the same file would
    import what the others name."""
    policy = entry.get("policy")
    if isinstance(policy, str) and "." in policy:
        _check_allowed(policy, where, "policy")
    for key in ("env_wrapper", "callback"):
        for name in _class_names(entry.get(key), where, key):
            _check_allowed(name, where, key)
    if "vec_env_wrapper" in entry:  # (the zoo imports it; baselines.train supports none)
        raise ConfigError(
            f"{where}: key 'vec_env_wrapper' is an RL Zoo option baselines.train does not support"
        )


def _check_policy(algo: str, policy: Any, where: str) -> None:
    aliases = algo_class(algo).policy_aliases
    if isinstance(policy, str) and "." in policy:  # a policy class by dotted path, as in the zoo
        _import_class(policy, BasePolicy, where, "policy")
    elif not isinstance(policy, str) or policy not in aliases:
        raise ConfigError(
            f"{where}: unknown policy {policy!r} for {algo.upper()}; "
            f"valid: {sorted(aliases)} or a dotted path to a policy class"
        )


def _check_classes(value: Any, base: type, where: str, key: str) -> None:
    """The zoo's forms of env_wrapper and callback ("module.Class", {"module.Class": {kwargs}},
    or a list of those): each name must be an allowed class (`_import_class`) of `base`."""
    names = _class_names(value, where, key)
    for name in names:  # (every name checked against the allow-list before any import)
        _check_allowed(name, where, key)
    for name in names:
        _import_class(name, base, where, key)


def _class_names(value: Any, where: str, key: str) -> list[str]:
    """The class names of the zoo's forms of env_wrapper / callback ("module.Class",
    {"module.Class": {kwargs}}, or a list of those); a ConfigError for any other form."""
    if value is None:
        return []
    names = []
    for item in value if isinstance(value, list) else [value]:
        if isinstance(item, dict) and len(item) == 1:
            name, kwargs = next(iter(item.items()))
            if not isinstance(kwargs, dict):  # (the zoo calls Class(**kwargs))
                raise ConfigError(
                    f"{where}: {key}: {name!r}'s arguments must be a mapping, got {kwargs!r}"
                )
            item = name
        if not isinstance(item, str):
            raise ConfigError(
                f"{where}: {key}: expected 'module.Class' or {{'module.Class': {{...}}}}, "
                f"got {item!r}"
            )
        names.append(item)
    return names


def _check_allowed(name: str, where: str, key: str) -> None:
    """`name` must be "<allowed module>.<Class>" for `key`: a string check, nothing imported."""
    modules = ALLOWED_CLASS_MODULES[key]
    module_name, _, class_name = name.rpartition(".")
    if module_name not in modules or not class_name.isidentifier():
        allowed = [f"{module}.<Class>" for module in modules]
        raise ConfigError(
            f"{where}: {key}: {name!r} is not allowed; a config may name only the project's "
            f"classes {allowed} (nothing else is imported: the zoo would construct it with the "
            "config's arguments)"
        )


def _import_class(name: str, base: type, where: str, key: str) -> type:
    """The allowed class at dotted path `name` (importlib, no eval), which must be defined in
    its module (not imported into it) and subclass `base`."""
    _check_allowed(name, where, key)
    module_name, _, class_name = name.rpartition(".")
    try:
        found = getattr(importlib.import_module(module_name), class_name)
    except (ImportError, AttributeError, ValueError) as error:
        raise ConfigError(f"{where}: {key}: cannot import {name!r}: {error}") from error
    if not isinstance(found, type) or found.__module__ != module_name:
        raise ConfigError(
            f"{where}: {key}: {name!r} is not a class defined in {module_name} (the allow-list "
            "takes the project's own classes, not what its modules import)"
        )
    if not issubclass(found, base):
        raise ConfigError(
            f"{where}: {key}: {name!r} is not a {base.__module__}.{base.__name__} subclass"
        )
    return found


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """The zoo prints what it reads (the file's name, the entry, the noise); keep it quiet."""
    with contextlib.redirect_stdout(io.StringIO()):
        yield


# ================================================================ dict-strings, no eval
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


def _positive_int(value: Any, where: str) -> int:
    number = value
    if isinstance(value, float) and value.is_integer():
        number = int(value)
    if isinstance(number, bool) or not isinstance(number, int) or number < 1:
        raise ConfigError(f"{where} must be a positive integer, got {value!r}")
    return number


__all__ = [
    "ALLOWED_CLASS_MODULES",
    "ALLOWED_NAMES",
    "CONFIG_SUFFIXES",
    "REPLAY_BUFFERS",
    "REPO_ROOT",
    "UNSUPPORTED_ZOO_KEYS",
    "RunConfig",
    "config_record",
    "default_config_path",
    "load_config_file",
    "load_run_config",
    "parse_entry",
    "parse_zoo_value",
    "recorded_config_path",
]
