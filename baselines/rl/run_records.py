"""What `--resume` reads from a run directory, each field checked before it is used.

A resumed run trusts two small JSON files: run.json (the settings: algorithm, env, env kwargs,
seed, number of envs, hyperparameters, schedule) and checkpoints/latest.json (the newest
checkpoint: step count, clock and file names). Anything can have happened to them (a hand edit,
a copy from another run, a truncated disk), so every field resume uses is checked here, with an
error that names the file and the field (`RunRecordError`), never a KeyError or TypeError from
deep inside:

- types and ranges of every field (a seed numpy accepts, positive counts, finite clocks);
- that each file latest.json names is the checkpoint file of *its* step count, by name, in this
  run's checkpoints/ folder, and a regular file there (a path elsewhere, `..`, an absolute path
  or a link out of the run directory is refused): resume never loads another run's model;
- that the files the run needs are all named (VecNormalize statistics where the run normalises,
  the replay buffer of an off-policy algorithm) and no others;
- that the model records the same run (algorithm, env, env kwargs, seed, n_envs, run id) as
  run.json (`check_checkpoint_run`, before it is unpickled) and, once loaded, has trained the
  steps latest.json counts (`check_checkpoint_steps`).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

from baselines.rundir import (
    CHECKPOINT_DIR,
    CURVE_CSV,
    LATEST_FILE,
    RUN_JSON,
    AgentLoadError,
    checkpoint_paths,
)

#: the largest run.json / latest.json read (ours are about 3 kB and 300 bytes)
MAX_RUN_JSON_BYTES = 16 << 20
MAX_LATEST_BYTES = 1 << 20
MAX_CURVE_BYTES = 64 << 20
#: numpy's (and so SB3's set_random_seed's) seeds: 0 <= seed < 2**32
SEED_LIMIT = 2**32
CHECKPOINT_FILE_KEYS = ("model", "vecnormalize", "replay_buffer")
#: run.json's fields that the model zip's run record (agents.RUN_INFO_ATTRIBUTE) repeats
SHARED_RUN_FIELDS = ("algo", "env_id", "env_kwargs", "seed", "n_envs", "run_id")


class RunRecordError(AgentLoadError):
    """A run directory's run.json, checkpoints/latest.json or learning curve that `--resume`
    cannot trust: unreadable, a field missing or of the wrong type or range, or files that do
    not belong to the run. The message names the file and the field."""


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    record: dict[str, Any] = {}
    for key, value in pairs:
        if key in record:
            raise ValueError(f"duplicate key {key!r}")
        record[key] = value
    return record


def read_json_object(path: Path, max_bytes: int) -> dict[str, Any]:
    """The JSON object in `path` (at most `max_bytes`, no duplicate keys), or a RunRecordError;
    FileNotFoundError where there is no file."""
    try:
        size = path.stat().st_size
        if not path.is_file():
            raise RunRecordError(f"{path}: not a regular file")
        if size > max_bytes:
            raise RunRecordError(f"{path}: {size} bytes, more than the {max_bytes} a run reads")
        text = path.read_bytes().decode("utf-8")
        record = json.loads(text, object_pairs_hook=_no_duplicates)
    except FileNotFoundError:
        raise
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as error:
        if isinstance(error, RunRecordError):
            raise
        raise RunRecordError(f"{path}: not a readable JSON file ({error})") from error
    if not isinstance(record, dict):
        raise RunRecordError(f"{path}: expected a JSON object, got {type(record).__name__}")
    return record


def _field_error(path: Path, name: str, expected: str, record: dict[str, Any]) -> RunRecordError:
    given = f"got {_shown(record[name])}" if name in record else "it is missing"
    return RunRecordError(f"{path}: field {name!r} must be {expected}; {given}")


def _int(
    record: dict[str, Any],
    path: Path,
    name: str,
    minimum: int,
    limit: int | None = None,
    optional: bool = False,
) -> int | None:
    value = record.get(name)
    if optional and value is None:
        return None
    if (
        isinstance(value, int)
        and not isinstance(value, bool)
        and value >= minimum
        and (limit is None or value < limit)
    ):
        return value
    bound = f"an int >= {minimum}" + (f" and < {limit}" if limit is not None else "")
    raise _field_error(path, name, bound + (" (or null)" if optional else ""), record)


def _seconds(record: dict[str, Any], path: Path, name: str) -> float:
    value = record.get(name, 0.0)
    if (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and math.isfinite(value)
        and value >= 0
    ):
        return float(value)
    raise _field_error(path, name, "a finite number of seconds >= 0", record)


def _string(record: dict[str, Any], path: Path, name: str, optional: bool = False) -> str | None:
    value = record.get(name)
    if optional and value is None:
        return None
    if isinstance(value, str) and value:
        return value
    raise _field_error(
        path, name, "a non-empty string" + (" (or null)" if optional else ""), record
    )


def _mapping(record: dict[str, Any], path: Path, name: str) -> dict[str, Any]:
    value = record.get(name)
    if isinstance(value, dict):  # (JSON object keys are always strings)
        return dict(value)
    raise _field_error(path, name, "a JSON object", record)


# ================================================================================= run.json
def read_run_record(run_dir: Path) -> dict[str, Any]:
    """run.json of the run in `run_dir`, with every field resume uses checked (see the module
    notes). FileNotFoundError where there is none."""
    path = run_dir / RUN_JSON
    try:
        record = read_json_object(path, MAX_RUN_JSON_BYTES)
    except FileNotFoundError:
        raise FileNotFoundError(f"cannot resume: {path} is missing") from None
    checked: dict[str, Any] = dict(record)
    checked["algo"] = _string(record, path, "algo")
    checked["env_id"] = _string(record, path, "env_id")
    checked["env_kwargs"] = _mapping(record, path, "env_kwargs")
    checked["hyperparams"] = _mapping(record, path, "hyperparams")
    checked["n_envs"] = _int(record, path, "n_envs", 1)
    checked["seed"] = _int(record, path, "seed", 0, SEED_LIMIT)
    checked["total_timesteps"] = _int(record, path, "total_timesteps", 1)
    for name in ("eval_freq", "checkpoint_freq", "eval_episodes"):
        checked[name] = _int(record, path, name, 1, optional=True)
    checked["run_id"] = _string(record, path, "run_id", optional=True)
    return checked


# ============================================================================ latest.json
def read_checkpoint_record(run_dir: Path, normalized: bool, off_policy: bool) -> dict[str, Any]:
    """checkpoints/latest.json of the run in `run_dir`, checked (see the module notes), with the
    files as absolute paths: {"num_timesteps", "wall_clock_s", "eval_s", "files": {key: Path}}.

    `normalized`: the run normalises observations (so the statistics must be named);
    `off_policy`: its algorithm keeps a replay buffer (so the buffer must be named).
    """
    directory = run_dir / CHECKPOINT_DIR
    path = directory / LATEST_FILE
    try:
        record = read_json_object(path, MAX_LATEST_BYTES)
    except FileNotFoundError:
        raise FileNotFoundError(f"no checkpoint to resume from: {path} does not exist") from None
    steps = _int(record, path, "num_timesteps", 0)
    assert steps is not None
    names = _mapping(record, path, "files")
    unknown = sorted(set(names) - set(CHECKPOINT_FILE_KEYS))
    if unknown:
        raise RunRecordError(
            f"{path}: field 'files' has unknown keys {unknown}; valid: {list(CHECKPOINT_FILE_KEYS)}"
        )
    needed = {"model": True, "vecnormalize": normalized, "replay_buffer": off_policy}
    expected = checkpoint_paths(directory, steps)
    inside = run_dir.resolve()
    files: dict[str, Path] = {}
    for key, required in needed.items():
        name = names.get(key)
        field = f"files.{key}"
        if name is None:
            if required:
                raise RunRecordError(
                    f"{path}: field {field!r} is missing, but the run needs its {key} file "
                    f"({expected[key].name})"
                )
            continue
        if not required:
            raise RunRecordError(
                f"{path}: field {field!r} names {_shown(name)}, but the run has no {key} "
                f"({'it does not normalise' if key == 'vecnormalize' else 'on-policy'})"
            )
        if name != expected[key].name:
            raise RunRecordError(
                f"{path}: field {field!r} must be {expected[key].name!r}, the {key} file of the "
                f"checkpoint at num_timesteps {steps} in {directory}; got {_shown(name)}"
            )
        file = expected[key]
        resolved = file.resolve()
        if not resolved.is_relative_to(inside):
            raise RunRecordError(
                f"{path}: {field} {file} leads out of the run directory {run_dir} (to {resolved})"
            )
        if not file.is_file():
            raise FileNotFoundError(f"{path} names a missing {key} file: {file}")
        files[key] = file
    return {
        "num_timesteps": steps,
        "wall_clock_s": _seconds(record, path, "wall_clock_s"),
        "eval_s": _seconds(record, path, "eval_s"),
        "files": files,
    }


# ============================================================================ the model
def _comparable(value: Any) -> Any:
    """As JSON has it (tuples as lists), so that run.json's and the model's records compare."""
    return json.loads(json.dumps(value, default=str))


def check_checkpoint_run(
    model_run: dict[str, Any], checkpoint: dict[str, Any], run_record: dict[str, Any], run_dir: Path
) -> None:
    """The checkpoint's model records (`model_run`: its zip's run record, read without
    unpickling) the run that run.json describes; a RunRecordError otherwise. A model of before
    the run ids has none: its other fields still have to agree."""
    differing = [
        f"{key} {_shown(model_run[key])} (run.json: {_shown(run_record.get(key))})"
        for key in SHARED_RUN_FIELDS
        if key in model_run and _comparable(model_run[key]) != _comparable(run_record.get(key))
    ]
    if differing:
        raise RunRecordError(
            f"{checkpoint['files']['model']} is not a checkpoint of the run that "
            f"{run_dir / RUN_JSON} describes; the model records " + "; ".join(differing)
        )


def check_checkpoint_steps(model_steps: int, checkpoint: dict[str, Any], run_dir: Path) -> None:
    """The loaded checkpoint model has trained the steps latest.json counts."""
    if model_steps != checkpoint["num_timesteps"]:
        raise RunRecordError(
            f"{run_dir / CHECKPOINT_DIR / LATEST_FILE}: field 'num_timesteps' is "
            f"{checkpoint['num_timesteps']}, but the model it names "
            f"({checkpoint['files']['model']}) has trained {model_steps} steps"
        )


# ====================================================================== the learning curve
def read_resumed_curve(run_dir: Path, done: int) -> list[dict[str, float]]:
    """The learning curve's rows up to `done` steps (where the resumed run continues it); empty
    without a learning_curve.csv. Every value must be a number and every row have its steps."""
    path = run_dir / CURVE_CSV
    if not path.is_file():
        return []
    if path.stat().st_size > MAX_CURVE_BYTES:
        raise RunRecordError(f"{path}: more than the {MAX_CURVE_BYTES} bytes a run reads")
    rows: list[dict[str, float]] = []
    try:
        with path.open(newline="", encoding="utf-8") as stream:
            for number, raw in enumerate(csv.DictReader(stream), start=2):
                row: dict[str, float] = {}
                for key, value in raw.items():
                    if value in ("", None):
                        continue
                    if key is None or not isinstance(value, str):
                        raise RunRecordError(f"{path}: line {number} has more values than columns")
                    try:
                        row[key] = float(value)
                    except ValueError:
                        raise RunRecordError(
                            f"{path}: line {number}, column {key!r}: {_shown(value)} is not "
                            "a number"
                        ) from None
                steps = row.get("steps")
                if steps is None or not math.isfinite(steps):
                    raise RunRecordError(f"{path}: line {number} has no finite 'steps' value")
                if steps <= done:
                    rows.append(row)
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise RunRecordError(f"{path}: not a readable learning curve ({error})") from error
    return rows


__all__ = [
    "CHECKPOINT_FILE_KEYS",
    "SEED_LIMIT",
    "RunRecordError",
    "check_checkpoint_run",
    "check_checkpoint_steps",
    "read_checkpoint_record",
    "read_json_object",
    "read_resumed_curve",
    "read_run_record",
]
