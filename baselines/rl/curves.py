"""The learning curve of a run: learning_curve.csv (one row per evaluation) and its plot.

A row holds the env steps, the wall-clock and training seconds, the success rate and the mean of
each final task metric over the evaluation's episodes (`baselines.rl.callbacks` writes them).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from baselines.rundir import atomic_write, atomic_write_text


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
    # deferred: matplotlib is heavy, and only the end of a run draws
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


__all__ = ["first_reaching", "plot_learning_curve", "read_curve", "run_title", "write_curve"]
