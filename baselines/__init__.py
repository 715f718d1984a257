"""Policies that act in arm_envs: classical controllers (and, with the `rl` extra, SB3 agents).

`make_policy(name, env, **gains)` builds any of them by name; gains come from the keyword
arguments, else from configs/controllers.yaml. Every classical policy acts on its own nominal
model of the arm, from `model_xml` (default: the bundled iiwa 14 for the bundled scene, else the
env's `xml_file`; never the env's compiled model, see `baselines.classical.common`).
"""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any

import gymnasium as gym

from baselines.classical import (
    IKController,
    ImpedanceController,
    JointTrajectoryController,
    OSCController,
    ResolvedRateController,
    StiffJointController,
)
from baselines.config import CONFIG_DIR, ConfigError, load_yaml
from baselines.policy import ClassicalPolicy, Policy

#: policy name -> (class, fixed arguments that define the variant)
CLASSICAL_POLICIES: dict[str, tuple[type[ClassicalPolicy], dict[str, Any]]] = {
    "ik": (IKController, {}),
    "ik_nullspace": (IKController, {}),
    "joint_trajectory": (JointTrajectoryController, {"feedforward": False}),
    "computed_torque": (JointTrajectoryController, {"feedforward": True}),
    "resolved_rate": (ResolvedRateController, {}),
    "resolved_rate_nullspace": (ResolvedRateController, {}),
    "impedance": (ImpedanceController, {}),
    "osc": (OSCController, {}),
    "stiff_joint": (StiffJointController, {}),
}

CONTROLLERS_YAML = CONFIG_DIR / "controllers.yaml"


def policy_names() -> list[str]:
    return list(CLASSICAL_POLICIES)


def controller_gains(
    name: str, env_id: str | None = None, path: str | Path = CONTROLLERS_YAML
) -> dict[str, Any]:
    """The configured gains of policy `name` (with the overrides for `env_id`), validated."""
    config = load_yaml(path)
    unknown = sorted(str(key) for key in set(config) - set(CLASSICAL_POLICIES))
    if unknown:
        raise ConfigError(f"{path}: unknown policy name(s) {unknown}; valid: {policy_names()}")
    entry = config.get(name) or {}
    if not isinstance(entry, dict):
        raise ConfigError(f"{path}: {name} must map gain names to values, got {entry!r}")
    entry = dict(entry)
    overrides = entry.pop("env", {}) or {}
    if not isinstance(overrides, dict) or not all(
        isinstance(v, dict) or v is None for v in overrides.values()
    ):
        raise ConfigError(f"{path}: {name}.env must map env ids to mappings of gains")
    gains = {**entry, **(overrides.get(env_id) or {})}
    _check_arguments(name, gains, source=f"{path}: {name}")
    return gains


def _check_arguments(name: str, gains: dict[str, Any], source: str) -> None:
    cls, fixed = CLASSICAL_POLICIES[name]
    valid = [p for p in inspect.signature(cls.__init__).parameters if p not in ("self", "env")]
    valid = [p for p in valid if p not in fixed]
    unknown = sorted(str(key) for key in set(gains) - set(valid))
    if unknown:
        raise ConfigError(f"{source}: unknown gain(s) {unknown} for {name!r}; valid: {valid}")


def make_policy(
    name: str,
    env: gym.Env,
    config: str | Path | None = None,
    model_xml: str | Path | None = None,
    **gains: Any,
) -> Policy:
    """A policy by name, for `env` (its spaces, control mode and observation layout).

    Classical names: see `policy_names()`. Gains from `gains`, falling back to `config`
    (default configs/controllers.yaml). `model_xml`: the MJCF of the controller's nominal model
    (None: the bundled iiwa 14 where the env runs the bundled scene, else the env's xml_file).
    """
    if not isinstance(name, str):
        raise TypeError(f"policy name must be a string, got {name!r}")
    if name not in CLASSICAL_POLICIES:
        raise ValueError(f"unknown policy {name!r}; valid: {policy_names()}")
    env_id = env.spec.id if env.spec is not None else None
    configured = controller_gains(name, env_id, CONTROLLERS_YAML if config is None else config)
    if model_xml is not None:
        gains = {**gains, "model_xml": model_xml}
    _check_arguments(name, gains, source="make_policy")
    cls, fixed = CLASSICAL_POLICIES[name]
    try:
        return cls(env, **{**configured, **gains, **fixed})
    except (ValueError, TypeError) as error:
        from_file = [key for key in configured if key not in gains and f"'{key}'" in str(error)]
        if from_file:  # a bad value in the YAML: say which file and key
            source = CONTROLLERS_YAML if config is None else config
            raise ConfigError(f"{source}: {name}.{from_file[0]}: {error}") from error
        raise


def load_policy(spec: str, env: gym.Env, **gains: Any) -> Policy:
    """A classical policy by name, or a trained agent given as `ALGO:PATH`.

    `onnx:PATH` (a .onnx file or a directory holding model.onnx) runs an exported actor with
    onnxruntime and imports neither torch nor SB3; `ppo:PATH` / `sac:PATH` load a run directory
    (its model.onnx when it has one, see `baselines.rl.agents.load_agent`) or a model .zip.
    """
    if isinstance(spec, str) and ":" in spec:
        algo, _, path = spec.partition(":")
        if gains:
            raise ValueError(f"gains apply to classical policies, not to the agent {spec!r}")
        if algo.lower() == "onnx":  # before baselines.rl.agents, which imports torch and SB3
            from baselines.rl.onnx_policy import load_onnx

            return load_onnx(path, env)
        from baselines.rl.agents import load_agent

        return load_agent(algo, path, env)
    return make_policy(spec, env, **gains)


__all__ = [
    "CLASSICAL_POLICIES",
    "Policy",
    "controller_gains",
    "load_policy",
    "make_policy",
    "policy_names",
]
