"""The files of a training run directory, and the atomic writes that keep each of them whole.

What `python -m baselines.train --out DIR` leaves in DIR:

    model.zip                 the final model (SB3 format, with the run metadata inside)
    vecnormalize.pkl          its observation-normalisation statistics (absent when not normalised)
    run.json                  the settings, versions and command, and the final evaluation
    learning_curve.csv/.png   the evaluations during training
    checkpoints/latest.json   the newest complete checkpoint: rl_model_<N>_steps.zip, its
                              rl_model_vecnormalize_<N>_steps.pkl (and, for off-policy
                              algorithms, rl_model_replay_buffer_<N>_steps.pkl)
    tb/                       TensorBoard logs
    model.onnx                with --export: the deterministic actor in ONNX, normalisation inside
                              (baselines.rl.export; loads without torch or unpickling)

Every file is replaced through `atomic_write`, so a run killed at any moment leaves either the old
file or the complete new one; `remove_stale_temporaries` deletes what killed writers left.

The standard library only, and nothing else of ours: evaluation, the comparison and the ONNX
loader read these files without torch or Stable-Baselines3.
"""

from __future__ import annotations

import json
import os
import pickle
import re
import struct
import subprocess
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

MODEL_FILE = "model.zip"
VECNORMALIZE_FILE = "vecnormalize.pkl"
RUN_JSON = "run.json"
CURVE_CSV = "learning_curve.csv"
CURVE_PNG = "learning_curve.png"
TB_DIR = "tb"
CHECKPOINT_DIR = "checkpoints"
LATEST_FILE = "latest.json"

_CHECKPOINT_NAME = re.compile(r"^(?P<prefix>.+)_(?P<steps>\d+)_steps\.zip$")
#: errors that a truncated, garbage or foreign file raises somewhere inside zipfile/pickle/torch
CORRUPT_FILE_ERRORS = (
    zipfile.BadZipFile,
    pickle.UnpicklingError,
    EOFError,
    KeyError,
    ValueError,
    RuntimeError,
    TypeError,
    AttributeError,
    ImportError,
    IndexError,
    OSError,
    # what unpickling arbitrary bytes can also raise
    OverflowError,
    MemoryError,
    RecursionError,
    struct.error,
)


class AgentLoadError(ValueError):
    """A model, statistics or exported file that is missing, unreadable, or does not fit the env.

    Defined in this leaf module so that every reader of a run directory, the ONNX loader
    included, raises the same error without importing torch or SB3.
    """


# ============================================================================ atomic writes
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


def code_version(root: str | Path) -> dict[str, Any]:
    """The code in the git checkout at `root`: its commit and whether tracked files differ from
    it (None for both outside a git checkout, e.g. an installed wheel). What a run records of the
    code it trained with, and a benchmark of the code it measured."""

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(
                ["git", *args], capture_output=True, text=True, cwd=root, check=False, timeout=30
            )
        except (OSError, subprocess.TimeoutExpired):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no") if commit else None
    return {"git_commit": commit, "git_dirty": None if status is None else bool(status)}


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


# ============================================================================== checkpoints
def checkpoint_paths(directory: Path, steps: int, prefix: str = "rl_model") -> dict[str, Path]:
    """The files of the checkpoint at `steps` (SB3 CheckpointCallback's naming)."""
    return {
        "model": directory / f"{prefix}_{steps}_steps.zip",
        "vecnormalize": directory / f"{prefix}_vecnormalize_{steps}_steps.pkl",
        "replay_buffer": directory / f"{prefix}_replay_buffer_{steps}_steps.pkl",
    }


def read_latest_checkpoint(run_dir: str | Path) -> dict[str, Any]:
    """The record of the newest complete checkpoint in `run_dir`, with absolute file paths.

    The record is written last and atomically (after every file it names), so it never names a
    half-written file, whatever moment a run was killed at.
    """
    latest = Path(run_dir) / CHECKPOINT_DIR / LATEST_FILE
    if not latest.is_file():
        raise FileNotFoundError(f"no checkpoint to resume from: {latest} does not exist")
    try:
        record = json.loads(latest.read_text())
        files = record["files"]
        record["files"] = {key: latest.parent / name for key, name in files.items() if name}
        record["num_timesteps"] = int(record["num_timesteps"])
    except (ValueError, KeyError, TypeError, AttributeError) as error:
        raise AgentLoadError(f"{latest}: not a valid checkpoint record ({error})") from error
    for key, path in record["files"].items():
        if not path.is_file():
            raise FileNotFoundError(f"{latest} names a missing {key} file: {path}")
    return record


# ================================================================ a model and its statistics
def resolve_agent_path(path: str | Path) -> tuple[Path, Path | None]:
    """(model zip, its VecNormalize statistics or None) for a run directory or a model .zip.

    A directory gives its model.zip, else its latest checkpoint's model.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"agent path not found: {path}")
    if path.is_dir():
        if (path / MODEL_FILE).is_file():
            model = path / MODEL_FILE
        elif (path / CHECKPOINT_DIR / LATEST_FILE).is_file():
            model = read_latest_checkpoint(path)["files"]["model"]
        else:
            raise FileNotFoundError(
                f"agent directory {path} holds neither {MODEL_FILE} nor "
                f"{CHECKPOINT_DIR}/{LATEST_FILE}; pass a model .zip or a training run's --out"
            )
    else:
        model = path
    return model, statistics_beside(model)


def statistics_beside(model: Path) -> Path | None:
    """The VecNormalize statistics that belong to the model zip `model`, None if there are none:
    a checkpoint's own (rl_model_vecnormalize_<N>_steps.pkl), else <stem>_vecnormalize.pkl, else
    the directory's vecnormalize.pkl."""
    match = _CHECKPOINT_NAME.match(model.name)
    if match:
        paths = checkpoint_paths(model.parent, int(match["steps"]), match["prefix"])
        candidates = [paths["vecnormalize"]]
    else:
        candidates = [model.with_name(f"{model.stem}_{VECNORMALIZE_FILE}")]
    candidates.append(model.parent / VECNORMALIZE_FILE)
    return next((c for c in candidates if c.is_file()), None)


def expected_statistics(model: Path) -> Path:
    """Where the statistics of the model zip `model` should be (for an error that says so)."""
    match = _CHECKPOINT_NAME.match(model.name)
    if match:
        return checkpoint_paths(model.parent, int(match["steps"]), match["prefix"])["vecnormalize"]
    return model.parent / VECNORMALIZE_FILE


# ================================================================================= run.json
def trained_env_kwargs(path: str | Path) -> dict[str, Any]:
    """The env kwargs recorded in a training run's run.json (beside the model or in the run
    directory); empty if there is none."""
    location = Path(path)
    for candidate in (
        location / RUN_JSON,
        location.parent / RUN_JSON,
        location.parent.parent / RUN_JSON,
    ):
        if candidate.is_file():
            try:
                return dict(json.loads(candidate.read_text()).get("env_kwargs") or {})
            except (json.JSONDecodeError, AttributeError, TypeError):
                return {}
    return {}


__all__ = [
    "CHECKPOINT_DIR",
    "CORRUPT_FILE_ERRORS",
    "CURVE_CSV",
    "CURVE_PNG",
    "LATEST_FILE",
    "MODEL_FILE",
    "RUN_JSON",
    "TB_DIR",
    "VECNORMALIZE_FILE",
    "AgentLoadError",
    "atomic_write",
    "atomic_write_text",
    "checkpoint_paths",
    "expected_statistics",
    "read_latest_checkpoint",
    "remove_stale_temporaries",
    "resolve_agent_path",
    "statistics_beside",
    "trained_env_kwargs",
]
