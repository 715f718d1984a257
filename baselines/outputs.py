"""Output files of the command-line tools: checked before the work starts, written as strict JSON.

A tool that runs for minutes and only then finds that its `--json` path is a directory, or lies in
a folder it cannot write, loses the run: `output_file` checks a path at argument time. JSON outputs
go through `strict_json`, which writes a non-finite number (NaN, inf) as `null`: Python's `json`
module writes them as `NaN` / `Infinity` by default, which is not JSON (RFC 8259) and which strict
readers (jq, JavaScript's JSON.parse) refuse.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from baselines.rundir import atomic_write_text


def output_file(path: str | Path, argument: str) -> Path:
    """`path` as a file the tool can write (creating missing parent folders), or a ValueError
    naming `argument`: it must not be a directory, and its folder must be writable."""
    target = Path(path)
    if target.is_dir():
        raise ValueError(f"{argument} must be a file path, got the directory {target}")
    folder = _existing_ancestor(target.parent)
    if not folder.is_dir():
        raise ValueError(f"{argument}: {folder} is a file, so {target} cannot be made below it")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ValueError(f"{argument}: the folder {folder} is not writable")
    if target.exists() and not os.access(target, os.W_OK):
        raise ValueError(f"{argument}: {target} exists and is not writable")
    return target


def output_folder(path: str | Path, argument: str) -> Path:
    """`path` as a folder the tool can write files into (it may not exist yet), or a ValueError
    naming `argument`."""
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise ValueError(f"{argument} must be a folder, got the file {target}")
    folder = _existing_ancestor(target)
    if not folder.is_dir():
        raise ValueError(f"{argument}: {folder} is a file, so {target} cannot be made below it")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ValueError(f"{argument}: the folder {folder} is not writable")
    return target


def _existing_ancestor(path: Path) -> Path:
    """The nearest of `path` and its parents that exists (what a mkdir would be made under)."""
    current = path if str(path) else Path(".")
    while not current.exists() and current != current.parent:
        current = current.parent
    return current


def finite_json_value(value: Any) -> Any:
    """`value` with numpy scalars and arrays as Python numbers and lists, tuples as lists, and
    every non-finite float as None (JSON's null)."""
    if isinstance(value, Mapping):
        return {str(key): finite_json_value(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_json_value(item) for item in value]
    if isinstance(value, np.ndarray):
        return finite_json_value(value.tolist())
    if isinstance(value, np.generic):
        return finite_json_value(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


def strict_json(value: Any, indent: int | None = 2) -> str:
    """`value` as strict JSON text (non-finite numbers as null; see `finite_json_value`)."""
    return json.dumps(finite_json_value(value), indent=indent, allow_nan=False) + "\n"


def write_json(path: str | Path, value: Any, indent: int | None = 2) -> Path:
    """Write `value` to `path` as strict JSON, atomically (the old file or the whole new one)."""
    return atomic_write_text(path, strict_json(value, indent))


__all__ = ["finite_json_value", "output_file", "output_folder", "strict_json", "write_json"]
