"""The action-space study: PPO and SAC + HER on ArmReach-v0 in every control mode, same budget.

    python -m baselines.action_space --out results/action_space
        [--algos ppo sac] [--modes torque torque_gravcomp joint_position joint_delta ee_delta]
        [--ppo-steps 300000] [--sac-steps 20000] [--episodes 100] [--seed 0] [--quick]

For each algorithm and control mode, `baselines.train` trains an agent with the algorithm's
ArmReach-v0 entry of configs/<algo>.yml, only `control_mode` changed, for the algorithm's budget
of env steps (the same for every mode), evaluating it 10 times along the way (20 episodes on
fixed seeds: the learning curve). A run already complete in OUT is not trained again; one that
was cut off resumes from its last checkpoint. Each final agent is then evaluated by
`baselines.evaluate` as the comparison does (`--episodes` episodes from `--seed`; kept in the run
directory, so a later call with other --algos or --modes evaluates only what changed). The table
holds every complete run in OUT, whichever call trained it.

Writes OUT/action_space.md (the table), OUT/action_space.json and OUT/action_space.png (the
curves' `final_within_1cm_rate`, the fraction of evaluation episodes whose final distance is at
most 1 cm, and their success rate at 5 cm, against env steps and against wall-clock seconds,
one line per algorithm and mode), and a run directory per agent (OUT/<algo>_<mode>; a run of
another seed there is refused). Runs of a mode or algorithm not asked for this time join the
table when they are complete at this call's budget.

The table's columns are `baselines.evaluate`'s: `success_rate` (the env's 5 cm rule at the end),
`success_rate_at_1cm` (within 1 cm over the last 0.5 s), the final distance, and the safety
rates (the fraction of steps past a joint's velocity limit, of episodes with any violation).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path
from typing import Any

from baselines.outputs import check_output_arguments, finite_json_value, strict_json
from baselines.rundir import atomic_write_text

ENV_ID = "ArmReach-v0"
MODES = ("torque", "torque_gravcomp", "joint_position", "joint_delta", "ee_delta")
ALGOS = ("ppo", "sac")
#: Env steps per run, the same for every control mode.
BUDGETS = {"ppo": 300_000, "sac": 20_000}
QUICK_BUDGETS = {"ppo": 4096, "sac": 600}
EVALUATIONS = 10
#: In each run directory: the final evaluation's metrics and what they were measured on.
EVALUATION_FILE = "action_space_evaluation.json"
CURVE_EPISODES = 20
#: What the study writes in OUT (besides a run directory per agent).
OUTPUT_FILES = ("action_space.md", "action_space.json", "action_space.png")
COLUMNS = (
    "success_rate",
    "success_rate_at_1cm",
    "final_distance_mean",
    "joint_velocity_violation_rate",
    "episodes_with_violation_rate",
    "torque_saturation_rate",
    "torque_rms_nm_mean",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.action_space", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--out", default="results/action_space", help="output folder")
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=ALGOS)
    parser.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    parser.add_argument("--ppo-steps", type=int, default=None, help="PPO's budget (env steps)")
    parser.add_argument("--sac-steps", type=int, default=None, help="SAC's budget (env steps)")
    parser.add_argument("--episodes", type=int, default=100, help="final evaluation episodes")
    parser.add_argument("--seed", type=int, default=0, help="training seed (and eval seed)")
    parser.add_argument(
        "--quick", action="store_true", help="tiny budgets and 5 episodes: a smoke run"
    )
    return parser


def run_study(
    out: Path,
    algos: tuple[str, ...] | list[str] = ALGOS,
    modes: tuple[str, ...] | list[str] = MODES,
    budgets: dict[str, int] | None = None,
    episodes: int = 100,
    seed: int = 0,
    curve_episodes: int = CURVE_EPISODES,
) -> list[dict[str, Any]]:
    """Train and evaluate every (algo, mode); the rows of the table, also written to OUT."""
    from baselines.evaluate import evaluate
    from baselines.rl.curves import read_curve
    from baselines.rl.training import train

    budgets = {**BUDGETS, **(budgets or {})}
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    for algo in ALGOS:
        for mode in MODES:
            run_dir = out / f"{algo}_{mode}"
            steps = int(budgets[algo])
            _check_seed(run_dir, seed)
            if not (algo in algos and mode in modes):  # another call's run, if it finished
                if not _complete(run_dir, steps):
                    continue
            elif not _complete(run_dir, steps):
                started = time.perf_counter()
                train(
                    algo,
                    ENV_ID,
                    timesteps=steps,
                    seed=seed,
                    out=run_dir,
                    resume=(run_dir / "run.json").is_file(),
                    env_kwargs={"control_mode": mode},
                    eval_freq=max(steps // EVALUATIONS, 1),
                    eval_episodes=curve_episodes,
                    checkpoint_freq=max(steps // 5, 1),
                    progress_bar=False,
                    verbose=0,
                )
                print(
                    f"{algo} {mode}: trained {steps} steps in "
                    f"{time.perf_counter() - started:.0f} s",
                    file=sys.stderr,
                )
            meta = json.loads((run_dir / "run.json").read_text())
            metrics = _evaluation(run_dir, algo, mode, episodes, seed, meta, evaluate)
            final = meta.get("final_eval") or {}
            rows.append(
                {
                    "algo": algo,
                    "control_mode": mode,
                    "env_steps": int(meta.get("num_timesteps", steps)),
                    "train_s": final.get("train_s"),
                    "wall_clock_s": final.get("wall_clock_s"),
                    "metrics": {key: metrics.get(key) for key in COLUMNS},
                    "curve": read_curve(run_dir / "learning_curve.csv"),
                    "run_dir": str(run_dir),
                }
            )
    write_outputs(out, rows, episodes, seed, budgets)
    return rows


def _evaluation(
    run_dir: Path,
    algo: str,
    mode: str,
    episodes: int,
    seed: int,
    meta: dict[str, Any],
    evaluate: Any,
) -> dict[str, float]:
    """The final agent's metrics (`baselines.evaluate`), kept in the run directory
    (EVALUATION_FILE) for the model, episodes and seed they were measured with, so that a
    study continued later evaluates only the runs that changed."""
    model = hashlib.sha256((run_dir / "model.zip").read_bytes()).hexdigest()
    key = {"model_sha256": model, "episodes": episodes, "seed": seed}
    cached = run_dir / EVALUATION_FILE
    if cached.is_file():
        saved = json.loads(cached.read_text())
        if saved.get("key") == key:
            return dict(saved["metrics"])
    result = evaluate(
        ENV_ID, f"{algo}:{run_dir}", episodes=episodes, seed=seed, env_kwargs={"control_mode": mode}
    )
    metrics = dict(result["metrics"])
    atomic_write_text(cached, strict_json({"key": key, "metrics": metrics}, indent=None))
    return metrics


def _check_seed(run_dir: Path, seed: int) -> None:
    """Refuse to continue or reuse a run of another seed (its run.json's)."""
    meta_path = run_dir / "run.json"
    if meta_path.is_file():
        trained = json.loads(meta_path.read_text()).get("seed")
        if trained != seed:
            raise ValueError(
                f"{run_dir} holds a run of seed {trained}, not --seed {seed}: "
                "use another --out (or remove it)"
            )


def _complete(run_dir: Path, steps: int) -> bool:
    """Whether `run_dir` holds a finished run of at least `steps` env steps."""
    meta_path = run_dir / "run.json"
    if not (meta_path.is_file() and (run_dir / "model.zip").is_file()):
        return False
    meta = json.loads(meta_path.read_text())
    return int(meta.get("num_timesteps") or 0) >= steps and bool(meta.get("final_eval"))


def write_outputs(
    out: Path, rows: list[dict[str, Any]], episodes: int, seed: int, budgets: dict[str, int]
) -> None:
    """OUT/action_space.md, .json and .png."""
    header = ["algo", "control mode", "env steps", "train s", *COLUMNS]
    lines = [
        f"### Action-space study on {ENV_ID}: {episodes} episodes, "
        f"seeds {seed}..{seed + episodes - 1}",
        "",
        "Budget per run: "
        + ", ".join(f"{algo.upper()} {budgets[algo]} env steps" for algo in sorted(budgets)),
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    for row in rows:
        cells = [
            row["algo"].upper() + ("+HER" if row["algo"] == "sac" else ""),
            row["control_mode"],
            str(row["env_steps"]),
            "" if row["train_s"] is None else f"{row['train_s']:.0f}",
            *(_cell(row["metrics"][key]) for key in COLUMNS),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    atomic_write_text(out / "action_space.md", "\n".join(lines) + "\n")
    atomic_write_text(  # strict JSON: a NaN is written as null
        out / "action_space.json",
        strict_json(
            {"env": ENV_ID, "episodes": episodes, "seed": seed, "budgets": budgets, "rows": rows},
            indent=1,
        ),
    )
    _plot(out / "action_space.png", rows)


def _finite(value: Any) -> Any:
    """`value` with every NaN or infinity (nested in dicts and lists) replaced by None (as
    `baselines.outputs.finite_json_value`, which the JSON files are written with)."""
    return finite_json_value(value)


def _cell(value: float | None) -> str:
    if value is None or value != value:  # (NaN)
        return ""
    return f"{value:.3g}" if abs(value) < 1000 else f"{value:.0f}"


def _plot(path: Path, rows: list[dict[str, Any]]) -> None:
    """Two rows of panels, against env steps and wall-clock seconds: the curves' fraction of
    episodes ending within 1 cm (`final_within_1cm_rate`), and their success rate (the env's
    5 cm rule)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(2, 2, figsize=(11, 7), sharey=True)
    colours = dict(
        zip(MODES, ("tab:red", "tab:orange", "tab:blue", "tab:purple", "tab:green"), strict=True)
    )
    curves = (
        ("final_within_1cm_rate", "final distance <= 1 cm (%)"),
        ("success_rate", "success at 5 cm (%)"),
    )
    for row in rows:
        curve = row["curve"]
        if not curve:
            continue
        algo = row["algo"].upper() + ("+HER" if row["algo"] == "sac" else "")
        style = "-" if row["algo"] == "ppo" else "--"
        for line, (key, _) in enumerate(curves):
            values = [100.0 * point.get(key, float("nan")) for point in curve]
            for column, x in enumerate(("steps", "wall_clock_s")):
                axes[line, column].plot(
                    [point[x] for point in curve],
                    values,
                    style,
                    marker="o",
                    markersize=3,
                    color=colours.get(row["control_mode"], "black"),
                    label=f"{algo} {row['control_mode']}",
                )
    for line, (_, label) in enumerate(curves):
        axes[line, 0].set_ylabel(label)
        for axis in axes[line]:
            axis.set_xscale("log")
            axis.set_ylim(-2, 102)
            axis.grid(alpha=0.3)
    axes[1, 0].set_xlabel("env steps")
    axes[1, 1].set_xlabel("wall-clock s (training + evaluation)")
    axes[0, 1].legend(fontsize=7, loc="upper left")
    figure.suptitle(
        f"{ENV_ID} by control mode (PPO solid, SAC+HER dashed; the learning curves' episodes)"
    )
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    # Before any training: a --out found unusable after hours of it would lose the study.
    out = Path(args.out)
    check_output_arguments(
        parser,
        folders={"--out": args.out},  # (the text: an empty one is refused, not ".")
        files={f"--out's {name}": out / name for name in OUTPUT_FILES},
    )
    budgets = dict(QUICK_BUDGETS) if args.quick else dict(BUDGETS)
    if args.ppo_steps is not None:
        budgets["ppo"] = args.ppo_steps
    if args.sac_steps is not None:
        budgets["sac"] = args.sac_steps
    for name, value in budgets.items():
        if value <= 0:
            print(f"error: --{name}-steps must be a positive number of env steps, got {value}")
            return 2
    import torch

    torch.set_num_threads(1)
    try:
        rows = run_study(
            Path(args.out),
            args.algos,
            args.modes,
            budgets,
            episodes=5 if args.quick else args.episodes,
            seed=args.seed,
            curve_episodes=5 if args.quick else CURVE_EPISODES,
        )
    except ValueError as error:  # (a run of another seed in --out)
        print(f"error: {error}")
        return 2
    print((Path(args.out) / "action_space.md").read_text())
    return 0 if rows else 1


if __name__ == "__main__":
    sys.exit(main())
