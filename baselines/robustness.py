"""The robustness study: who degrades how when the simulated world departs from the arm's model.

    python -m baselines.robustness [--config configs/robustness.yaml] [--out results]
        [--workers N | --address ADDRESS] [--quick] [--episodes N]

A sweep of entries (an env and its policies: classical controllers and trained agents) x
perturbation axes (payload, link masses, friction, damping, torque gain, delay, observation
noise, contact; `arm_envs.perturbations`) x levels x seeds. A cell is one policy on one entry at
one axis level, evaluated on the config's seeds (`baselines.evaluate.evaluate`: the same
episodes for every cell); the nominal level is run once per entry and policy. Each classical
controller keeps its nominal model; each agent acts in the control mode it was trained in.

The cells run as Ray tasks: `ray.init()` on this machine with `--workers` CPUs (default: all),
or `--address` to join an existing Ray cluster (the same code either way; every node needs this
package installed); `--workers 1` runs in this process without Ray. A cell's result depends on
its inputs only (the episodes are seeded, the policies deterministic, the timing metrics left
out), and results are collected in cell order, so the outputs are identical bit for bit whatever
the number of workers or the order they finish in.

Writes to OUT: robustness.json (every cell with every metric), robustness.md (per entry and axis,
the success rate and a few metrics per level and policy), and robustness_<env slug>.png per entry
(success against level, one panel per axis, one line per policy).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from arm_envs.perturbations import FIELD_NAMES, INTEGER_FIELDS, checked
from baselines import policy_names
from baselines.config import CONFIG_DIR, ConfigError, load_yaml
from baselines.output_names import entry_slug
from baselines.outputs import output_file, output_folder, strict_json
from baselines.rundir import AGENT_ENV_KWARGS, atomic_write_text, trained_env_kwargs

ROBUSTNESS_YAML = CONFIG_DIR / "robustness.yaml"
#: Metrics that measure this machine rather than the policy: left out, so that results are the
#: same whatever the workers (and comparable between machines).
TIMING_METRICS = ("predict_us_median",)
#: The metrics the Markdown tables show per env (all of them are in the JSON), where reported.
TABLE_METRICS: dict[str, tuple[str, ...]] = {
    "ArmReach-v0": ("success_rate", "success_rate_at_1cm", "final_distance_mean"),
    "ArmTrack-v0": ("success_rate", "joint_error_rms_mean", "ee_error_rms_mean"),
    "ArmImpedance-v0": (
        "success_rate",
        "peak_contact_force_max",
        "press_contact_fraction_mean",
        "position_error_rms_mean",
    ),
}
SHARED_METRICS = ("episodes_with_violation_rate", "torque_rms_nm_mean", "diverged_episodes")
AXIS_KEYS = ("label", "field", "fields", "fixed", "levels", "envs")
ENTRY_KEYS = ("env", "env_kwargs", "policies", "agents")
TOP_KEYS = ("episodes", "seed", "axes", "entries", "quick")
QUICK_KEYS = ("episodes", "axes", "levels", "entries")
MAX_EPISODES = 10_000
#: What a cluster run leaves out of the checkout Ray ships to the nodes (environments, outputs,
#: history; Ray refuses a working_dir over 500 MB).
CLUSTER_EXCLUDES = (".venv", ".git", "runs", "results", "logs", "*.egg-info", "__pycache__")


# ===================================================================================== config
@dataclass(frozen=True)
class Axis:
    """One perturbation axis: the perturbation of each level."""

    name: str
    label: str
    levels: tuple[float, ...]
    factors: dict[str, float]  # field -> factor: the field is set to level x factor
    fixed: dict[str, Any] = field(default_factory=dict)
    envs: tuple[str, ...] | None = None  # None: every env

    def perturbation(self, level: float) -> dict[str, Any]:
        """The perturbation of `level` (an int level for integer fields)."""
        values: dict[str, Any] = dict(self.fixed)
        for name, factor in self.factors.items():
            value = level * factor
            values[name] = round(value) if name in INTEGER_FIELDS else float(value)
        return values

    def applies_to(self, env_id: str) -> bool:
        return self.envs is None or env_id in self.envs


@dataclass(frozen=True)
class Entry:
    env: str
    env_kwargs: dict[str, Any]
    policies: tuple[str, ...]

    @property
    def slug(self) -> str:
        return entry_slug(self.env, self.env_kwargs)

    def policy_kwargs(self, policy: str) -> dict[str, Any]:
        """The env kwargs `policy` runs with: the entry's; for an agent, without those its own
        record sets (its control mode, the mode's settings, its observation's reference), which
        the agent brings (`baselines.rundir.AGENT_ENV_KWARGS`)."""
        if ":" not in policy:
            return dict(self.env_kwargs)
        return {k: v for k, v in self.env_kwargs.items() if k not in AGENT_ENV_KWARGS}

    def control_mode(self, policy: str) -> str:
        """The control mode `policy` acts in (an agent's: the one it was trained in)."""
        if ":" in policy:
            recorded = trained_env_kwargs(policy.partition(":")[2])
            return str(recorded.get("control_mode", "torque"))
        return str(self.env_kwargs.get("control_mode", "torque"))


@dataclass(frozen=True)
class Study:
    episodes: int
    seed: int
    axes: tuple[Axis, ...]
    entries: tuple[Entry, ...]


@dataclass(frozen=True)
class Cell:
    """One evaluation: `policy` on `env` with `env_kwargs` (the perturbation among them), the
    seeds seed .. seed + episodes - 1. Picklable, for a Ray task."""

    env: str
    policy: str
    env_kwargs: dict[str, Any]
    episodes: int
    seed: int

    @property
    def key(self) -> str:
        return strict_json([self.env, self.policy, self.env_kwargs, self.episodes, self.seed], None)


def load_study(path: str | Path, quick: bool = False, episodes: int | None = None) -> Study:
    """The study in the YAML file `path` (its `quick` slice with `quick`), checked: every error
    names the file and the key."""
    config = load_yaml(path)
    _known(config, TOP_KEYS, f"{path}")
    for key in ("axes", "entries"):
        if key not in config:
            raise ConfigError(f"{path}: missing {key!r}")
    count = _int(config.get("episodes", 30), f"{path}: episodes", 1, MAX_EPISODES)
    seed = _int(config.get("seed", 0), f"{path}: seed", 0, 2**31 - 1)
    axes_config = config["axes"]
    if not isinstance(axes_config, dict) or not axes_config:
        raise ConfigError(
            f"{path}: axes must be a mapping of axis name -> axis, got {axes_config!r}"
        )
    axes = [_axis(name, spec, f"{path}: axes.{name}") for name, spec in axes_config.items()]
    entries_config = config["entries"]
    if quick:
        slice_config = config.get("quick")
        if not isinstance(slice_config, dict):
            raise ConfigError(f"{path}: --quick needs a 'quick' mapping, got {slice_config!r}")
        _known(slice_config, QUICK_KEYS, f"{path}: quick")
        count = _int(
            slice_config.get("episodes", count), f"{path}: quick.episodes", 1, MAX_EPISODES
        )
        names = slice_config.get("axes", [axis.name for axis in axes])
        if not isinstance(names, list) or any(name not in axes_config for name in names):
            raise ConfigError(
                f"{path}: quick.axes must be a list of axis names from {list(axes_config)}, "
                f"got {names!r}"
            )
        axes = [axis for axis in axes if axis.name in names]
        keep = _int(slice_config.get("levels", 3), f"{path}: quick.levels", 2, 100)
        axes = [_fewer_levels(axis, keep) for axis in axes]
        entries_config = slice_config.get("entries", entries_config)
        where = f"{path}: quick.entries"
    else:
        where = f"{path}: entries"
    if not isinstance(entries_config, list) or not entries_config:
        raise ConfigError(f"{where} must be a non-empty list of entries, got {entries_config!r}")
    entries = [_entry(spec, f"{where}[{i}]") for i, spec in enumerate(entries_config)]
    for i, entry in enumerate(entries):
        _check_axes_fit(entry, axes, f"{where}[{i}]")
    if episodes is not None:
        count = _int(episodes, "--episodes", 1, MAX_EPISODES)
    return Study(count, seed, tuple(axes), tuple(entries))


def _known(mapping: Any, keys: Sequence[str], where: str) -> None:
    if not isinstance(mapping, dict):
        raise ConfigError(f"{where} must be a mapping, got {mapping!r}")
    unknown = sorted(str(key) for key in mapping if key not in keys)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; valid: {list(keys)}")


def _int(value: Any, where: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ConfigError(f"{where} must be an integer in [{low}, {high}], got {value!r}")
    return value


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def _axis(name: Any, spec: Any, where: str) -> Axis:
    if not isinstance(name, str):
        raise ConfigError(f"{where}: an axis name must be a string, got {name!r}")
    _known(spec, AXIS_KEYS, where)
    if ("field" in spec) == ("fields" in spec):
        raise ConfigError(
            f"{where}: give one of 'field' (a field name) or 'fields' ({{field: factor}})"
        )
    factors = {spec["field"]: 1.0} if "field" in spec else spec["fields"]
    if not isinstance(factors, dict) or not factors:
        raise ConfigError(f"{where}: fields must be a mapping field -> factor, got {factors!r}")
    for key, factor in factors.items():
        if key not in FIELD_NAMES:
            raise ConfigError(
                f"{where}: {key!r} is not a perturbation field; valid: {list(FIELD_NAMES)}"
            )
        _number(factor, f"{where}: fields.{key}")
    levels = spec.get("levels")
    if not isinstance(levels, list) or len(levels) < 2:
        raise ConfigError(f"{where}: levels must be a list of at least 2 numbers, got {levels!r}")
    checked_levels = tuple(
        _number(level, f"{where}: levels[{i}]") for i, level in enumerate(levels)
    )
    fixed = spec.get("fixed", {})
    if not isinstance(fixed, dict) or any(key not in FIELD_NAMES for key in fixed):
        raise ConfigError(f"{where}: fixed must be a mapping of perturbation fields, got {fixed!r}")
    envs = spec.get("envs")
    if envs is not None and not (isinstance(envs, list) and all(isinstance(e, str) for e in envs)):
        raise ConfigError(f"{where}: envs must be a list of env ids, got {envs!r}")
    label = spec.get("label", name)
    if not isinstance(label, str):
        raise ConfigError(f"{where}: label must be a string, got {label!r}")
    axis = Axis(
        name,
        label,
        checked_levels,
        {key: float(value) for key, value in factors.items()},
        dict(fixed),
        None if envs is None else tuple(envs),
    )
    # every level's perturbation must be one the envs accept (bounds, integer delays)
    for level in checked_levels:
        values = axis.perturbation(level)
        for key in axis.factors:
            if key in INTEGER_FIELDS and not float(level * axis.factors[key]).is_integer():
                raise ConfigError(f"{where}: {key} needs integer levels, got {level!r}")
        try:
            checked(values, "perturbation", 7)
        except (ValueError, TypeError) as error:
            raise ConfigError(f"{where}: level {level!r}: {error}") from error
    return axis


#: The agent-recorded kwargs that set how it drives the arm: an agent keeps its own, whatever the
#: entry's (the classical policies') are.
_DRIVE_KWARGS = tuple(key for key in AGENT_ENV_KWARGS if key != "reference")


def _check_axes_fit(entry: Entry, axes: Sequence[Axis], where: str) -> None:
    """Make the entry's env once per axis at its last level: a field the env cannot take (a
    surface on an env without one) is an error now, naming the axis, not a failed cell later."""
    import gymnasium as gym

    for axis in axes:
        if not axis.applies_to(entry.env):
            continue
        perturbation = axis.perturbation(axis.levels[-1])
        try:
            gym.make(entry.env, **entry.env_kwargs, perturbation=perturbation).close()
        except (ValueError, TypeError) as error:
            raise ConfigError(
                f"{where}: axis {axis.name!r} on {entry.env}: {error} (limit the axis with `envs:`)"
            ) from error


def _fewer_levels(axis: Axis, keep: int) -> Axis:
    """`axis` with `keep` of its levels, evenly spread, first and last included."""
    if keep >= len(axis.levels):
        return axis
    picks = np.linspace(0, len(axis.levels) - 1, keep).round().astype(int)
    levels = tuple(axis.levels[i] for i in sorted(set(picks.tolist())))
    return Axis(axis.name, axis.label, levels, axis.factors, axis.fixed, axis.envs)


def _entry(spec: Any, where: str) -> Entry:
    import gymnasium as gym

    import arm_envs  # noqa: F401  (registers the ids)

    _known(spec, ENTRY_KEYS, where)
    env_id = spec.get("env")
    if not isinstance(env_id, str) or env_id not in gym.registry:
        raise ConfigError(f"{where}: env must be a registered env id, got {env_id!r}")
    env_kwargs = spec.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise ConfigError(f"{where}: env_kwargs must be a mapping, got {env_kwargs!r}")
    for banned in ("perturbation", "randomize"):
        if banned in env_kwargs:
            raise ConfigError(f"{where}: env_kwargs: {banned!r} is the study's to set, per cell")
    names = policy_names()
    policies = spec.get("policies") or []
    agents = spec.get("agents") or []
    if not isinstance(policies, list) or any(p not in names for p in policies):
        raise ConfigError(
            f"{where}: policies must be a list of classical policies from {names}, got {policies!r}"
        )
    if not isinstance(agents, list) or any(not isinstance(a, str) or ":" not in a for a in agents):
        raise ConfigError(
            f"{where}: agents must be a list of policy specs (onnx:PATH, ppo:DIR, ...), "
            f"got {agents!r}"
        )
    if not policies and not agents:
        raise ConfigError(f"{where}: no policies and no agents")
    for agent in agents:  # (found now, not after an hour of other cells)
        location = Path(agent.partition(":")[2])
        if not location.exists():
            raise ConfigError(f"{where}: agents: {agent!r}: {location} not found")
        try:
            recorded = trained_env_kwargs(location)
        except ValueError as error:
            raise ConfigError(f"{where}: agents: {agent!r}: {error}") from error
        # a task setting the agent's observation depends on (ArmTrack's reference) must be the
        # entry's, or the agent would be scored on another task than the entry's policies
        for key in set(recorded) & set(env_kwargs) - set(_DRIVE_KWARGS):
            if recorded[key] != env_kwargs[key]:
                raise ConfigError(
                    f"{where}: agents: {agent!r} was trained with {key}={recorded[key]!r}, the "
                    f"entry's env_kwargs say {env_kwargs[key]!r}"
                )
    try:
        gym.make(env_id, **env_kwargs).close()
    except (ValueError, TypeError, gym.error.Error, FileNotFoundError) as error:
        raise ConfigError(f"{where}: env_kwargs: {error}") from error
    return Entry(env_id, dict(env_kwargs), (*policies, *agents))


# ====================================================================================== cells
def cells_of(study: Study) -> list[tuple[Entry, Cell, str, float | None]]:
    """Every (entry, cell, axis name, level) of the study; the nominal cell of each entry and
    policy appears once, with axis name "nominal" and level None."""
    rows: list[tuple[Entry, Cell, str, float | None]] = []
    for entry in study.entries:
        for policy in entry.policies:
            kwargs = entry.policy_kwargs(policy)
            rows.append(
                (
                    entry,
                    Cell(entry.env, policy, kwargs, study.episodes, study.seed),
                    "nominal",
                    None,
                )
            )
            for axis in study.axes:
                if not axis.applies_to(entry.env):
                    continue
                for level in axis.levels:
                    perturbation = axis.perturbation(level)
                    if _is_nominal(perturbation):
                        continue
                    cell = Cell(
                        entry.env,
                        policy,
                        {**kwargs, "perturbation": perturbation},
                        study.episodes,
                        study.seed,
                    )
                    rows.append((entry, cell, axis.name, level))
    return rows


def _is_nominal(perturbation: dict[str, Any]) -> bool:
    return checked(perturbation, "perturbation", 7).is_nominal


def run_cell(cell: Cell) -> dict[str, Any]:
    """One cell's metrics (every metric of `baselines.evaluate`, the timing ones left out); a
    cell that fails gives {"error": ...} instead, and the study goes on."""
    try:
        if ":" in cell.policy and not cell.policy.startswith("onnx:"):  # an SB3 agent: torch
            import torch

            torch.set_num_threads(1)  # (one thread per worker: the workers are the parallelism)
        from baselines.evaluate import evaluate

        result = evaluate(
            cell.env,
            cell.policy,
            episodes=cell.episodes,
            seed=cell.seed,
            env_kwargs=cell.env_kwargs,
        )
    except Exception as error:  # (one broken cell must not lose the others' hour of work)
        return {"metrics": {}, "error": f"{type(error).__name__}: {error}"}
    metrics = {k: v for k, v in result["metrics"].items() if k not in TIMING_METRICS}
    return {"metrics": metrics, "safety_stops": result.get("safety_stops", {})}


def run_cells(
    cells: Sequence[Cell],
    workers: int,
    address: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Each cell's result, in the order of `cells`: in this process for one worker, else as Ray
    tasks (on a local Ray with `workers` CPUs, or on the cluster at `address`)."""
    if workers == 1 and address is None:
        in_process = []
        for done, cell in enumerate(cells, start=1):
            in_process.append(run_cell(cell))
            if progress:
                progress(done, len(cells))
        return in_process
    try:
        import ray
    except ImportError as error:
        raise SystemExit(
            "baselines.robustness: --workers > 1 and --address run on Ray, which is not "
            "installed: pip install -e '.[scale]' (or --workers 1)"
        ) from error
    started_here = not ray.is_initialized()
    if started_here:
        environment = {
            "OMP_NUM_THREADS": "1",
            "MKL_NUM_THREADS": "1",
            "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
        }
        if address is None:
            ray.init(
                num_cpus=workers,
                include_dashboard=False,
                log_to_driver=False,
                runtime_env={"env_vars": environment},
            )
        else:
            # On a cluster the workers run in a copy of this checkout that Ray ships to every
            # node (its working_dir): the same code, configs and agent files, at the same
            # relative paths. The nodes need the Python packages (pip install -e ".[rl,scale]").
            ray.init(
                address=address,
                log_to_driver=False,
                runtime_env={
                    "env_vars": environment,
                    "working_dir": str(Path.cwd()),
                    "excludes": list(CLUSTER_EXCLUDES),
                },
            )
    try:
        task = ray.remote(num_cpus=1)(run_cell)
        pending = {task.remote(cell): i for i, cell in enumerate(cells)}
        results: list[dict[str, Any] | None] = [None] * len(cells)
        waiting = list(pending)
        try:
            while waiting:
                ready, waiting = ray.wait(waiting, num_returns=1)
                for reference in ready:
                    try:
                        results[pending[reference]] = ray.get(reference)
                    except ray.exceptions.RayError as error:  # (a crashed worker, say)
                        message = str(error).strip().splitlines()[-1][:500]
                        results[pending[reference]] = {
                            "metrics": {},
                            "error": f"{type(error).__name__}: {message}",
                        }
                if progress:
                    progress(len(cells) - len(waiting), len(cells))
        finally:
            for reference in waiting:  # (an interrupt: leave no task running on a cluster)
                ray.cancel(reference, force=True)
        return [result for result in results if result is not None]
    finally:
        if started_here:
            ray.shutdown()


# ==================================================================================== reports
def study_results(
    study: Study, rows: list[tuple[Entry, Cell, str, float | None]], results: list[dict[str, Any]]
) -> dict[str, Any]:
    """The JSON record: per entry, per policy, the nominal cell and every axis's levels."""
    by_cell: dict[tuple[str, str, str, float | None], dict[str, Any]] = {
        (entry.slug, cell.policy, axis_name, level): result
        for (entry, cell, axis_name, level), result in zip(rows, results, strict=True)
    }
    entries = []
    for entry in study.entries:
        axes = {}
        for axis in study.axes:
            if not axis.applies_to(entry.env):
                continue
            per_policy: dict[str, list[dict[str, Any]]] = {}
            for policy in entry.policies:
                levels = []
                for level in axis.levels:
                    perturbation = axis.perturbation(level)
                    key: tuple[str, str, str, float | None] = (entry.slug, policy, axis.name, level)
                    if _is_nominal(perturbation):
                        key = (entry.slug, policy, "nominal", None)
                    result = by_cell[key]
                    levels.append({"level": level, "perturbation": perturbation, **result})
                per_policy[policy] = levels
            axes[axis.name] = {
                "label": axis.label,
                "levels": list(axis.levels),
                "policies": per_policy,
            }
        nominal = {
            policy: by_cell[(entry.slug, policy, "nominal", None)] for policy in entry.policies
        }
        entries.append(
            {
                "env": entry.env,
                "env_kwargs": entry.env_kwargs,
                "slug": entry.slug,
                "labels": {
                    policy: f"{policy_label(policy)} ({entry.control_mode(policy)})"
                    for policy in entry.policies
                },
                "nominal": nominal,
                "axes": axes,
            }
        )
    return {"episodes": study.episodes, "seed": study.seed, "entries": entries}


def output_names(study: Study) -> list[str]:
    """The files the study writes into its --out folder."""
    figures = [f"robustness_{entry.slug}.png" for entry in study.entries]
    return ["robustness.json", "robustness.md", *figures]


def policy_label(policy: str) -> str:
    """A short name: a classical policy's own, an agent's directory name."""
    if ":" not in policy:
        return policy
    path = Path(policy.partition(":")[2])
    return path.parent.name if path.suffix else path.name


def markdown(record: dict[str, Any]) -> str:
    lines = [
        "# Robustness: classical control vs RL under a perturbed world",
        "",
        f"Each cell: {record['episodes']} episodes, seeds {record['seed']}.."
        f"{record['seed'] + record['episodes'] - 1} (the same for every cell). Success is the "
        "env's own `is_success` at the episode's end.",
        "",
    ]
    for entry in record["entries"]:
        lines += [f"## {entry['env']} {strict_json(entry['env_kwargs'], None).strip()}", ""]
        lines += _breaking_points(entry)
        shown = [*TABLE_METRICS.get(entry["env"], ("success_rate",)), *SHARED_METRICS]
        for name, axis in entry["axes"].items():
            lines += [f"### {name}: {axis['label']}", ""]
            header = (
                "| policy | metric | " + " | ".join(_level_text(v) for v in axis["levels"]) + " |"
            )
            lines += [header, "|" + "---|" * (len(axis["levels"]) + 2)]
            for policy, levels in axis["policies"].items():
                for metric in shown:
                    values = [level["metrics"].get(metric) for level in levels]
                    if all(value is None for value in values):
                        continue
                    cells = " | ".join(_value_text(value) for value in values)
                    label = entry["labels"][policy] if metric == shown[0] else ""
                    lines.append(f"| {label} | {metric} | {cells} |")
            lines.append("")
    failed = [
        f"- {entry['env']} {entry['labels'][policy]}, {name} = {_level_text(level['level'])}: "
        f"{level['error']}"
        for entry in record["entries"]
        for name, axis in entry["axes"].items()
        for policy, levels in axis["policies"].items()
        for level in levels
        if "error" in level
    ]
    if failed:
        lines += ["## Cells that failed (no metrics)", "", *failed, ""]
    return "\n".join(lines)


#: A policy fails a level where its success rate there is below this.
FAILING_SUCCESS = 0.5


def failing_levels(levels: list[dict[str, Any]]) -> list[float]:
    """The levels whose success rate is below `FAILING_SUCCESS`, in the axis's order."""
    return [
        float(level["level"])
        for level in levels
        if level["metrics"].get("success_rate", 0.0) < FAILING_SUCCESS
    ]


def _breaking_points(entry: dict[str, Any]) -> list[str]:
    """The summary table: each policy's nominal success and, per axis, the levels it fails."""
    axes = entry["axes"]
    policies = list(next(iter(axes.values()))["policies"]) if axes else []
    lines = [
        f"The levels at which each policy's success rate falls below {FAILING_SUCCESS:g} "
        "('none': it holds at every level; 'nominal': it fails unperturbed).",
        "",
        "| policy | nominal success | " + " | ".join(axes) + " |",
        "|" + "---|" * (len(axes) + 2),
    ]
    for policy in policies:
        nominal = entry["nominal"][policy]["metrics"].get("success_rate")
        cells = []
        for axis in axes.values():
            if nominal is None or nominal < FAILING_SUCCESS:
                cells.append("nominal")
                continue
            failing = failing_levels(axis["policies"][policy])
            cells.append(", ".join(_level_text(level) for level in failing) or "none")
        label = entry["labels"][policy]
        row = f"| {label} | {_value_text(nominal)} | " + " | ".join(cells) + " |"
        lines.append(row)
    return [*lines, ""]


def _level_text(value: float) -> str:
    return f"{value:g}"


def _value_text(value: Any) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


def plot(record: dict[str, Any], out: Path) -> list[Path]:
    """One figure per entry: success rate against level, one panel per axis, one line per
    policy (agents dashed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for entry in record["entries"]:
        axes = entry["axes"]
        count = len(axes)
        columns = min(3, count)
        rows_count = math.ceil(count / columns)
        figure, panels = plt.subplots(
            rows_count, columns, figsize=(4.2 * columns, 3.2 * rows_count), squeeze=False
        )
        for panel, (name, axis) in zip(panels.flat, axes.items(), strict=False):
            for policy, levels in axis["policies"].items():
                success = [level["metrics"].get("success_rate", float("nan")) for level in levels]
                style = "--" if ":" in policy else "-"
                label = entry["labels"][policy]
                panel.plot(axis["levels"], success, style, marker="o", label=label)
            panel.set_title(name, fontsize=10)
            panel.set_xlabel(axis["label"], fontsize=8)
            panel.set_ylabel("success rate")
            panel.set_ylim(-0.05, 1.05)
            panel.grid(alpha=0.3)
        for panel in list(panels.flat)[count:]:
            panel.axis("off")
        handles, labels = panels.flat[0].get_legend_handles_labels()
        figure.legend(handles, labels, loc="lower center", ncol=min(len(labels), 4), fontsize=8)
        figure.suptitle(f"{entry['env']} {strict_json(entry['env_kwargs'], None).strip()}")
        figure.tight_layout(rect=(0, 0.04 + 0.025 * math.ceil(len(labels) / 4), 1, 0.97))
        path = out / f"robustness_{entry['slug']}.png"
        figure.savefig(path, dpi=90)
        plt.close(figure)
        paths.append(path)
    return paths


# ================================================================================== command line
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.robustness",
        description="Classical controllers and RL agents under payload, model error, friction, "
        "delay, noise and contact changes, swept as Ray tasks.",
    )
    parser.add_argument("--config", default=str(ROBUSTNESS_YAML), help="the study (YAML)")
    parser.add_argument("--out", default="results", help="folder for robustness.md/.json/*.png")
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="Ray workers on this machine (default: its CPU count); 1: in this process, no Ray",
    )
    parser.add_argument("--address", default=None, help="an existing Ray cluster's address")
    parser.add_argument("--quick", action="store_true", help="the config's quick slice (CI)")
    parser.add_argument("--episodes", type=int, default=None, help="episodes per cell")
    args = parser.parse_args(argv)
    try:
        out = output_folder(args.out, "--out")
        if args.workers is not None and not 1 <= args.workers <= 4096:
            raise ValueError(f"--workers must be an integer in [1, 4096], got {args.workers}")
        if args.address is not None and args.workers is not None:
            raise ValueError("--address joins a cluster with its own CPUs: leave --workers out")
        study = load_study(args.config, quick=args.quick, episodes=args.episodes)
        # every file the study will write, before the sweep: one found unusable after it would
        # lose the sweep
        for name in output_names(study):
            output_file(out / name, f"--out's {name}")
    except (ValueError, FileNotFoundError) as error:
        parser.error(str(error))
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    rows = cells_of(study)
    cells = [cell for _, cell, _, _ in rows]
    print(
        f"robustness: {len(cells)} cells x {study.episodes} episodes on "
        + (f"Ray at {args.address}" if args.address else f"{workers} worker(s)"),
        flush=True,
    )
    started = time.perf_counter()

    def progress(done: int, total: int) -> None:
        if done == total or done % max(1, total // 20) == 0:
            elapsed = time.perf_counter() - started
            print(f"  {done}/{total} cells, {elapsed:.0f} s", flush=True)

    results = run_cells(cells, workers, args.address, progress)
    elapsed = time.perf_counter() - started
    record = study_results(study, rows, results)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "robustness.json", strict_json(record))
    text = markdown(record)
    atomic_write_text(out / "robustness.md", text + "\n")
    figures = plot(record, out)
    print(
        f"robustness: {len(cells)} cells in {elapsed:.1f} s; wrote {out / 'robustness.md'}, "
        f"{out / 'robustness.json'}, " + ", ".join(str(p) for p in figures)
    )
    errors = [result["error"] for result in results if "error" in result]
    if errors:
        print(f"robustness: {len(errors)} cell(s) failed (listed in robustness.md): {errors[0]}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
