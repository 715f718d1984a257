"""The comparison: every classical policy and every shipped agent on each env, the same episodes.

    python -m baselines.compare [--config configs/compare.yaml] [--episodes N] [--out results/]
        [--video DIR [--video-episodes N]]

For each entry of the config (an env id with env kwargs, a list of classical policies, and the
shipped agents found under data/agents/), every policy meets the same seeds. Writes one Markdown
table per entry and all results as JSON to OUT, a bar chart per entry (success, error, effort,
compute time) and an example trajectory per policy, and prints the tables. `--video DIR`: one MP4
per policy and entry in DIR (`<entry>_<policy>.mp4`, the first `--video-episodes` episodes,
default 1), every policy on the same seeds, so clips of one entry compare side by side.

What OUT receives, `<entry>` being `entry_slug(env, env_kwargs)` (e.g. ArmTrack-v0_torque_task):

    comparison.md                    every entry's table, one after the other (what it prints)
    <entry>.md                       one entry's table and its bar chart, for the README to link
    comparison.json                  every result with every metric (the tables show a selection)
    <entry>.png                      the entry's bar chart
    trajectories/<entry>/<policy>/   the first episode's plots (baselines.plots)
"""

from __future__ import annotations

import argparse
import inspect
import json
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import arm_envs
from baselines import policy_names
from baselines.config import CONFIG_DIR, ConfigError, load_yaml
from baselines.evaluate import evaluate, format_table
from baselines.output_names import entry_slug
from baselines.outputs import check_output_arguments, write_json
from baselines.rundir import (
    MODEL_FILE,
    ONNX_FILE,
    agent_identity,
    atomic_write_text,
    trained_env_kwargs,
)
from baselines.video import check_video_dir

# entry_slug is defined in baselines.output_names; baselines.watch imports it from here.

AGENTS_DIR = Path(__file__).resolve().parent.parent / "data" / "agents"
COMPARE_YAML = CONFIG_DIR / "compare.yaml"
ENTRY_KEYS = ("env", "env_kwargs", "policies", "episodes", "seed", "metrics")
#: The safety columns every env's table shows: the fraction of steps with each violation, the
#: fraction of episodes with any, and the largest joint speed over its limit.
VIOLATION_COLUMNS = (
    "joint_velocity_violation_rate",
    "joint_limit_violation_rate",
    "torque_saturation_rate",
    "episodes_with_violation_rate",
    "peak_joint_speed_ratio_max",
)
#: The columns of each env's table (those its results report), in this order; every metric stays
#: in the JSON. An entry's `metrics` replaces them.
TABLE_METRICS: dict[str, tuple[str, ...]] = {
    "ArmReach-v0": (
        "success_rate",
        "success_rate_at_1cm",
        "success_rate_at_1mm",
        "final_distance_mean",
        "final_distance_p95",
        *VIOLATION_COLUMNS,
        "torque_rms_nm_mean",
        "predict_us_median",
    ),
    "ArmTrack-v0": (
        "success_rate",
        "success_rate_at_1cm",
        "success_rate_at_1mm",
        "joint_error_rms_mean",
        "ee_error_rms_mean",
        "joint_error_peak_max",
        "ee_error_peak_max",
        *VIOLATION_COLUMNS,
    ),
    "ArmImpedance-v0": (
        "success_rate",
        "success_rate_at_1cm",
        "press_contact_fraction_mean",
        "press_force_mean",
        "peak_contact_force_max",
        "peak_contact_force_final_substep_max",
        "tilt_at_contact_deg_mean",
        "tilt_at_contact_deg_max",
        *VIOLATION_COLUMNS,
    ),
}
#: The columns for an env id not in TABLE_METRICS (those it reports), in this order.
DEFAULT_METRICS = (
    "success_rate",
    "success_rate_at_1cm",
    "success_rate_at_1mm",
    "final_distance_mean",
    "final_distance_p95",
    "time_to_success_mean",
    "joint_error_rms_mean",
    "ee_error_rms_mean",
    "position_error_rms_mean",
    "joint_error_peak_max",
    "ee_error_peak_max",
    "peak_contact_force_max",
    "peak_contact_force_final_substep_max",
    "tilt_at_contact_deg_mean",
    "settle_time_mean",
    *VIOLATION_COLUMNS,
    "torque_rms_nm_mean",
    "peak_joint_velocity_max",
    "predict_us_median",
)


#: The most episodes one entry may ask for (the shipped entries ask for 50-100), so that a
#: config cannot ask for a run without end.
MAX_EPISODES = 100_000
#: Seeds are drawn as numpy / Gymnasium seeds of episodes seed, seed + 1, ...
MAX_SEED = 2**32 - 1
#: Keyword arguments gym.make takes itself, besides the env's constructor's.
MAKE_KWARGS = ("max_episode_steps", "disable_env_checker")


def load_entries(path: str | Path) -> list[dict[str, Any]]:
    """The entries of a comparison config (configs/compare.yaml's form), every value checked
    before any episode runs: an error names the file, the entry (index and env id) and the key,
    and a value of the wrong type is refused, never coerced (episodes: "3", 2.5 or true).

    Nothing a config names is imported or loaded from elsewhere: `env` must be a registered env
    id (Gymnasium's "module:Env-v0" form would import the module), `policies` the classical
    policies by name (trained agents come from data/agents/ only, `shipped_agents`)."""
    config = load_yaml(path)
    entries = config.get("comparisons")
    if not isinstance(entries, list) or not entries:
        raise ConfigError(f"{path}: needs a non-empty list under 'comparisons'")
    unknown_top = sorted(set(config) - {"comparisons"})
    if unknown_top:
        raise ConfigError(f"{path}: unknown key(s) {unknown_top}; valid: ['comparisons']")
    for i, entry in enumerate(entries):
        _check_entry(entry, f"{path}: comparisons[{i}]")
    return entries


def _check_entry(entry: Any, where: str) -> None:
    """One entry of a comparison config, or a ConfigError that starts with `where`."""
    if not isinstance(entry, dict):
        raise ConfigError(f"{where} must be a mapping, got {_shown(entry)}")
    unknown = sorted(set(entry) - set(ENTRY_KEYS))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; valid: {list(ENTRY_KEYS)}")
    if "env" not in entry:
        raise ConfigError(f"{where} needs an 'env'")
    env_id = entry["env"]
    if not isinstance(env_id, str) or ":" in env_id or env_id not in gym.registry:
        raise ConfigError(
            f"{where}: env: {_shown(env_id)} is not a registered env id (a config names no "
            f"module to import); arm_envs registers {sorted(arm_envs.ENV_IDS)}"
        )
    where = f"{where} ({env_id})"
    env_kwargs = entry.get("env_kwargs")
    if env_kwargs is not None:
        if not isinstance(env_kwargs, dict):
            raise ConfigError(
                f"{where}: env_kwargs must be a mapping such as {{control_mode: torque}}, "
                f"got {_shown(env_kwargs)}"
            )
        valid = env_kwarg_names(env_id)
        unknown = sorted(set(env_kwargs) - set(valid))
        if unknown:
            raise ConfigError(
                f"{where}: env_kwargs: unknown key(s) {unknown} for {env_id}; valid: {valid}"
            )
        if "render_mode" in env_kwargs:
            raise ConfigError(
                f"{where}: env_kwargs: render_mode is not a comparison setting (pass --video "
                "DIR to record the episodes)"
            )
    policies = entry.get("policies")
    if policies is not None:
        names = policy_names()
        if not isinstance(policies, list):
            raise ConfigError(
                f"{where}: policies must be a list of classical policy names (e.g. [ik, osc]), "
                f"got {_shown(policies)}"
            )
        for policy in policies:
            if not isinstance(policy, str) or policy not in names:
                raise ConfigError(
                    f"{where}: policies: {_shown(policy)} is not a classical policy; valid: "
                    f"{names} (trained agents are added from data/agents/ by themselves)"
                )
        repeated = sorted({p for p in policies if policies.count(p) > 1})
        if repeated:
            raise ConfigError(f"{where}: policies: {repeated} listed more than once")
    if "episodes" in entry:
        _check_int(entry["episodes"], f"{where}: episodes", 1, MAX_EPISODES)
    if "seed" in entry:
        _check_int(entry["seed"], f"{where}: seed", 0, MAX_SEED)
    metrics = entry.get("metrics")
    if metrics is not None and not (
        isinstance(metrics, list) and all(isinstance(m, str) for m in metrics)
    ):
        raise ConfigError(
            f"{where}: 'metrics' must be a list of metric names "
            f"(e.g. [success_rate, success_rate_at_1cm]), got {_shown(metrics)}"
        )


def check_entry_envs(entries: list[dict[str, Any]], path: str | Path) -> None:
    """Make (and close) each entry's env once, before any episode: a bad env_kwargs value (a
    control mode that does not exist, a negative threshold) is an error naming the file and the
    entry now, not after the entries before it have run for an hour."""
    for i, entry in enumerate(entries):
        try:
            gym.make(entry["env"], **(entry.get("env_kwargs") or {})).close()
        except (ValueError, TypeError, gym.error.Error, FileNotFoundError) as error:
            raise ConfigError(
                f"{path}: comparisons[{i}] ({entry['env']}): env_kwargs: {error}"
            ) from error


def env_kwarg_names(env_id: str) -> list[str]:
    """The keyword arguments `gym.make(env_id, ...)` takes: the env constructor's (every
    registered kwarg among them) and gym.make's own."""
    spec = gym.spec(env_id)
    creator = gym.envs.registration.load_env_creator(spec.entry_point)  # type: ignore[arg-type]
    parameters = inspect.signature(creator).parameters
    return sorted({*parameters, *spec.kwargs, *MAKE_KWARGS})


def _check_int(value: Any, where: str, low: int, high: int) -> None:
    # (bool is an int in Python, and YAML's `true`; a float or "3" is refused, not rounded)
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ConfigError(f"{where} must be an integer in [{low}, {high}], got {_shown(value)}")


def _shown(value: Any) -> str:
    """`value` for an error message: its repr, cut short (a config may hold a long string)."""
    text = repr(value)
    return text if len(text) <= 80 else f"{text[:77]}..."


def table_columns(entry: dict[str, Any], results: list[dict[str, Any]]) -> list[str]:
    """The table's columns for `entry`: its `metrics`, else its env's TABLE_METRICS (else
    DEFAULT_METRICS), plus `safety_stop_rate` where the entry runs with `safety_stop`; only
    those that some result reports."""
    wanted = list(entry.get("metrics") or TABLE_METRICS.get(entry["env"], DEFAULT_METRICS))
    if (entry.get("env_kwargs") or {}).get("safety_stop") and "safety_stop_rate" not in wanted:
        wanted.append("safety_stop_rate")
    return [m for m in wanted if any(m in r["metrics"] for r in results)]


#: The env kwargs that belong to an agent rather than to the task: its control mode and the
#: mode's settings (servo gains, step sizes). An agent runs with its own; the other kwargs are
#: task settings, which an entry's must match.
AGENT_KWARGS = ("control_mode", "kp", "kd", "ee_max_step", "joint_max_step")


def env_defaults(env_id: str) -> dict[str, Any]:
    """The env kwargs `gym.make(env_id)` uses when given none: the registered ones over the env
    class's own defaults."""
    spec = gym.spec(env_id)
    creator = gym.envs.registration.load_env_creator(spec.entry_point)  # type: ignore[arg-type]
    defaults = {
        name: parameter.default
        for name, parameter in inspect.signature(creator).parameters.items()
        if parameter.default is not inspect.Parameter.empty
    }
    return {**defaults, **spec.kwargs}


def agent_label(spec: str, kwargs: dict[str, Any], env_id: str) -> str:
    """ "ppo (ee_delta)", or "ppo (ee_delta; kp, kd)" for an agent run with other than the
    default settings of its control mode; an agent in data/agents/<env id>_<name> is called by
    its name ("ppo_dr (ee_delta)")."""
    defaults = env_defaults(env_id)
    changed = [
        key for key in AGENT_KWARGS[1:] if key in kwargs and kwargs[key] != defaults.get(key)
    ]
    mode = kwargs.get("control_mode", defaults.get("control_mode", "torque"))
    algo, _, location = spec.partition(":")
    folder = Path(location).name
    name = folder.removeprefix(f"{env_id}_") if folder.startswith(f"{env_id}_") else algo
    return f"{name} ({mode}{'; ' + ', '.join(changed) if changed else ''})"


def shipped_agents(
    env_id: str, env_kwargs: dict[str, Any] | None = None
) -> list[tuple[str, dict[str, Any]]]:
    """(policy spec, env kwargs to run it with) of every agent in data/agents/ trained on
    `env_id` with the task settings of `env_kwargs`.

    An agent acts in the control mode it was trained in (with that mode's settings,
    `AGENT_KWARGS`), on the entry's settings; an agent trained with other task settings
    (ArmTrack-v0's task reference, where the entry asks for the joint one) belongs to another
    entry and is left out."""
    env_kwargs = dict(env_kwargs or {})
    found = []
    for folder in sorted(p for p in AGENTS_DIR.iterdir() if p.is_dir()):
        if not any((folder / name).exists() for name in (MODEL_FILE, ONNX_FILE)):
            continue  # (not an agent)
        # what the agent records about itself (its model.onnx's metadata, else its model zip's),
        # never a run.json's: nothing ties a run.json to the model (baselines.rundir)
        algo, trained_env = agent_identity(folder)
        if trained_env != env_id or algo is None:
            continue
        trained = trained_env_kwargs(folder)
        # Both sides resolved against the env's defaults: a setting one of them leaves out is
        # its default (an agent trained on the defaults does not fit an entry on a wall).
        defaults = env_defaults(env_id)
        keys = (set(trained) | set(env_kwargs)) - set(AGENT_KWARGS)
        if any(
            trained.get(key, defaults.get(key)) != env_kwargs.get(key, defaults.get(key))
            for key in keys
        ):
            continue
        found.append((f"{algo}:{folder}", {**env_kwargs, **trained}))
    return found


def run_entry(
    entry: dict[str, Any],
    episodes: int | None,
    out: Path,
    video_dir: Path | None = None,
    video_episodes: int = 1,
) -> tuple[str, list[dict]]:
    env_id = entry["env"]
    env_kwargs = dict(entry.get("env_kwargs") or {})
    count = int(episodes or entry.get("episodes", 50))
    seed = int(entry.get("seed", 0))
    title = env_id + (f" {json.dumps(env_kwargs)}" if env_kwargs else "")
    slug = entry_slug(env_id, env_kwargs)
    results = []
    jobs = [(name, env_kwargs) for name in entry.get("policies", [])]
    jobs += shipped_agents(env_id, env_kwargs)
    for spec, kwargs in jobs:
        started = time.perf_counter()
        # agents by their directory name (ArmReach-v0_ppo, ..._ppo_torque), policies by name
        plot_name = Path(spec.partition(":")[2]).name if ":" in spec else spec
        plot_dir = out / "trajectories" / slug / plot_name
        # a trained agent: named by algorithm and control mode, and the mode's settings it
        # changed (its servo gains, its step size), which the entry's title does not show
        name = agent_label(spec, kwargs, env_id) if ":" in spec else spec
        result = evaluate(
            env_id,
            spec,
            episodes=count,
            seed=seed,
            env_kwargs=kwargs,
            plot_dir=plot_dir,
            video_dir=video_dir,
            video_episodes=video_episodes,
            video_name=f"{slug}_{plot_name}",
            video_label=name,
        )
        result["wall_seconds"] = time.perf_counter() - started
        result["policy"] = name
        results.append(result)
        print(f"  {result['policy']}: {result['wall_seconds']:.1f} s", file=sys.stderr)
    columns = table_columns(entry, results)
    for result in results:
        result["table_metrics"] = {m: result["metrics"].get(m, float("nan")) for m in columns}
    table = format_table([{**r, "metrics": r["table_metrics"]} for r in results])
    header = f"### {title}: {count} episodes, seeds {seed}..{seed + count - 1}"
    section = f"{header}\n\n{table}\n"
    chart = out / f"{slug}.png"
    _bar_chart(results, columns, chart, header)
    write_entry_table(out / f"{slug}.md", section, chart if columns else None)
    return section, results


def write_entry_table(path: Path, section: str, chart: Path | None) -> Path:
    """One entry's Markdown file: its section of comparison.md and, where there is one, its bar
    chart (linked by a path relative to the file)."""
    text = section
    if chart is not None:
        text += f"\n![{chart.stem}]({chart.relative_to(path.parent).as_posix()})\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, text)
    return path


def _bar_chart(results: list[dict], columns: list[str], path: Path, title: str) -> None:
    # deferred: matplotlib is heavy, and only a comparison's end draws
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not columns:
        return
    names = [r["policy"] for r in results]
    per_row = min(len(columns), 6)
    rows = -(-len(columns) // per_row)
    fig, axes = plt.subplots(rows, per_row, figsize=(2.6 * per_row, 3.8 * rows), squeeze=False)
    flat = axes.ravel()
    for ax in flat[len(columns) :]:
        ax.axis("off")
    for ax, column in zip(flat, columns, strict=False):
        values = [r["table_metrics"][column] for r in results]
        ax.bar(range(len(names)), np.nan_to_num(values), color="tab:blue")
        ax.set_xticks(range(len(names)), names, rotation=70, ha="right", fontsize=7)
        ax.set_title(column, fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.compare", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--config", default=str(COMPARE_YAML))
    parser.add_argument("--episodes", type=int, default=None, help="override every entry's count")
    parser.add_argument("--out", default="results")
    parser.add_argument(
        "--video",
        default=None,
        metavar="DIR",
        help="one MP4 per policy and entry in DIR (created if missing)",
    )
    parser.add_argument(
        "--video-episodes",
        type=int,
        default=1,
        metavar="N",
        help="how many episodes each clip holds, back to back (default 1)",
    )
    args = parser.parse_args(argv)
    if args.video is None and args.video_episodes != 1:
        parser.error("--video-episodes needs --video DIR")
    if args.episodes is not None and not 1 <= args.episodes <= MAX_EPISODES:
        parser.error(f"--episodes must be an integer in [1, {MAX_EPISODES}], got {args.episodes}")
    if args.video_episodes < 1:
        parser.error(f"--video-episodes must be a positive integer, got {args.video_episodes}")
    out = Path(args.out)
    # (before any episode: an --out found unusable after the whole comparison would lose it)
    check_output_arguments(
        parser,
        folders={"--out": out},
        files={f"--out's {name}": out / name for name in ("comparison.md", "comparison.json")},
    )
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    try:
        entries = load_entries(args.config)
        check_entry_envs(entries, args.config)
        video_dir = None
        if args.video is not None:  # before any episode: a bad folder fails at once
            video_dir = check_video_dir(args.video)
        sections, everything = [], []
        for entry in entries:
            print(f"{entry['env']} {entry.get('env_kwargs') or ''}", file=sys.stderr)
            section, results = run_entry(
                entry, args.episodes, out, video_dir=video_dir, video_episodes=args.video_episodes
            )
            sections.append(section)
            everything.extend(results)
    except (ValueError, TypeError, FileNotFoundError, gym.error.Error) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    markdown = "\n".join(sections)
    atomic_write_text(out / "comparison.md", markdown)
    write_json(out / "comparison.json", everything)  # strict JSON: a missing value is null
    print(markdown)
    videos = [r["video"] for r in everything if "video" in r]
    print(
        f"wrote {out / 'comparison.md'} (and each entry's table, {out / '<entry>.md'}), "
        f"{out / 'comparison.json'} and PNGs"
        + (f", {len(videos)} videos in {args.video}" if videos else "")
        + f" in {time.perf_counter() - started:.0f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
