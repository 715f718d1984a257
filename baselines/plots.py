"""The course's figures: desired vs actual joint and end-effector positions and velocities."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")  # files only; no display needed
import matplotlib.pyplot as plt
import numpy as np

if TYPE_CHECKING:
    from baselines.evaluate import EpisodeTrace


def _desired(trace: EpisodeTrace, key: str) -> np.ndarray | None:
    values = [d.get(key) for d in trace.desired]
    if any(v is None for v in values):
        return None
    return np.array(values)


def _grid(
    time: np.ndarray,
    actual: np.ndarray,
    desired: np.ndarray | None,
    labels: list[str],
    ylabel: str,
    title: str,
    path: Path,
    constant: np.ndarray | None = None,
) -> Path:
    count = actual.shape[1]
    cols = 1 if count <= 3 else 2
    rows = int(np.ceil(count / cols))
    fig, axes = plt.subplots(
        rows, cols, figsize=(6 * cols, 2.0 * rows + 0.8), sharex=True, squeeze=False
    )
    for i in range(rows * cols):
        ax = axes[i // cols][i % cols]
        if i >= count:
            ax.axis("off")
            continue
        ax.plot(time, actual[:, i], label="actual", color="tab:blue")
        if desired is not None:
            ax.plot(time, desired[:, i], "--", label="desired", color="tab:orange")
        if constant is not None:
            ax.axhline(constant[i], ls=":", color="tab:green", label="target")
        ax.set_ylabel(f"{labels[i]} [{ylabel}]")
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(loc="best", fontsize="small")
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_episode(trace: EpisodeTrace, out_dir: Path, title: str = "") -> list[Path]:
    """Four PNGs for one episode: joint positions, joint velocities, ee position, ee velocity."""
    out_dir.mkdir(parents=True, exist_ok=True)
    time = np.array(trace.time)
    joints = [f"q{i + 1}" for i in range(np.array(trace.q).shape[1])]
    target = _desired(trace, "target")
    return [
        _grid(
            time,
            np.array(trace.q),
            _desired(trace, "q"),
            joints,
            "rad",
            f"joint positions: {title}",
            out_dir / "joint_positions.png",
        ),
        _grid(
            time,
            np.array(trace.dq),
            _desired(trace, "dq"),
            [f"dq{i + 1}" for i in range(len(joints))],
            "rad/s",
            f"joint velocities: {title}",
            out_dir / "joint_velocities.png",
        ),
        _grid(
            time,
            np.array(trace.ee_pos),
            _desired(trace, "x"),
            ["x", "y", "z"],
            "m",
            f"end-effector position: {title}",
            out_dir / "ee_position.png",
            constant=None if target is None else target[0],
        ),
        _grid(
            time,
            np.array(trace.ee_vel),
            _desired(trace, "dx"),
            ["vx", "vy", "vz"],
            "m/s",
            f"end-effector velocity: {title}",
            out_dir / "ee_velocity.png",
        ),
    ]
