"""The course's figures: desired vs actual joint and end-effector positions and velocities, and
for contact tasks the contact force over time at physics-substep resolution.

Drawn from an episode's `EpisodeTrace` (`baselines.rollout`); `baselines.evaluate --plot` writes
them for its first episode.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no display needed
import matplotlib.pyplot as plt
import numpy as np

from baselines.rollout import EpisodeTrace

#: The force limit (N) drawn on the contact-force plot when the task names none.
DEFAULT_FORCE_LIMIT = 30.0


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


def contact_force_series(trace: EpisodeTrace) -> tuple[np.ndarray, np.ndarray, bool]:
    """(times s, forces N, per_substep) of the episode's arm-surface contact force.

    From `contact_force_substeps` where the env reports it: substep j of step k (the force
    that acted from t_k + j * timestep, computed at that substep's start state) at
    t_k + j * timestep, t_k the step's start; otherwise the per-step `contact_force` at
    each step's end (per_substep False). Empty arrays when the env reports neither.
    """
    infos = trace.infos
    dt, starts = _step_starts(trace)
    if any("contact_force_substeps" in info for info in infos):
        times, forces = [], []
        for start, info in zip(starts, infos, strict=True):
            substeps = np.asarray(info.get("contact_force_substeps", []), dtype=np.float64)
            if substeps.size == 0:
                continue
            timestep = trace.substep_seconds or dt / substeps.size
            times.append(start + np.arange(substeps.size) * timestep)
            forces.append(substeps)
        if times:
            return np.concatenate(times), np.concatenate(forces), True
    if any("contact_force" in info for info in infos):
        values = np.array([float(info.get("contact_force", 0.0)) for info in infos])
        return np.array(starts) + dt, values, False
    return np.zeros(0), np.zeros(0), False


def _step_starts(trace: EpisodeTrace) -> tuple[float, np.ndarray]:
    """(dt, the start time of each step of `trace.infos`)."""
    dt = trace.dt or (trace.time[1] - trace.time[0] if len(trace.time) > 1 else 0.0)
    count = len(trace.infos)
    if len(trace.time) >= count:
        return dt, np.array(trace.time[:count], dtype=np.float64)
    return dt, np.arange(count) * dt


def plot_contact_force(trace: EpisodeTrace, path: Path, title: str = "") -> Path | None:
    """Contact force vs time (every physics substep where the env reports them), the force at
    each step's final substep (what a per-step reading sees) as dots, and the task's force
    limit (30 N where the task names none) as a horizontal line. None without contact forces."""
    times, forces, per_substep = contact_force_series(trace)
    if times.size == 0:
        return None
    limit = trace.force_limit if trace.force_limit is not None else DEFAULT_FORCE_LIMIT
    fig, ax = plt.subplots(figsize=(9, 3.6))
    label = "every physics substep" if per_substep else "per step"
    ax.plot(times, forces, color="tab:blue", lw=0.9, label=f"contact force ({label})")
    if per_substep:
        dt, starts = _step_starts(trace)
        reported = [k for k, info in enumerate(trace.infos) if "contact_force" in info]
        step_ends = starts[reported] + dt
        finals = np.array([float(trace.infos[k]["contact_force"]) for k in reported])
        ax.plot(step_ends, finals, ".", ms=3, color="tab:orange", label="final substep of a step")
    ax.axhline(limit, ls="--", color="tab:red", label=f"force limit {limit:g} N")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("contact force [N]")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    ax.set_title(f"contact force: {title}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_episode(trace: EpisodeTrace, out_dir: Path, title: str = "") -> list[Path]:
    """PNGs for one episode: joint positions, joint velocities, ee position, ee velocity, and,
    where the env reports contact forces, the contact force over time."""
    out_dir.mkdir(parents=True, exist_ok=True)
    time = np.array(trace.time)
    joints = [f"q{i + 1}" for i in range(np.array(trace.q).shape[1])]
    target = _desired(trace, "target")
    contact = plot_contact_force(trace, out_dir / "contact_force.png", title)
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
        *([] if contact is None else [contact]),
    ]
