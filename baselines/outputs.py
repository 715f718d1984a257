"""Output files of the command-line tools: checked before the work starts, written as strict JSON.

A tool that runs for minutes and only then finds that its `--json` path is a directory, or lies in
a folder it cannot write, loses the run: `output_file` checks a path at argument time. JSON outputs
go through `strict_json`, which writes a non-finite number (NaN, inf) as `null`: Python's `json`
module writes them as `NaN` / `Infinity` by default, which is not JSON (RFC 8259) and which strict
readers (jq, JavaScript's JSON.parse) refuse.
"""

from __future__ import annotations

import argparse
import errno
import json
import math
import os
import stat
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from baselines.rundir import atomic_write_text

#: What `baselines.rundir.atomic_write` adds to a file's name for its temporary
#: (".NAME.PID.tmp", a PID of up to 7 digits): a name that fits only without it would pass the
#: check and fail at the write.
_TEMPORARY_NAME_EXTRA = len("..") + 7 + len(".tmp")


def output_file(path: str | Path, argument: str) -> Path:
    """`path` as a file the tool can write (creating missing parent folders), or a ValueError
    naming `argument`: it must not be a directory or another non-regular file (a device, a
    FIFO), its name must fit the file system (with the atomic writer's temporary suffix), and
    its folder must be writable."""
    target = _as_path(path, argument)
    try:
        if target.is_dir():
            raise ValueError(f"{argument} must be a file path, got the directory {target}")
        if target.exists() and not stat.S_ISREG(target.stat().st_mode):
            raise ValueError(
                f"{argument} must be a regular file path, got {target} (a device, FIFO or socket)"
            )
        folder = _writable_ancestor(target.parent, target, argument)
        _check_name(target.name, folder, argument, extra=_TEMPORARY_NAME_EXTRA)
        if target.exists() and not os.access(target, os.W_OK):
            raise ValueError(f"{argument}: {target} exists and is not writable")
    except OSError as error:  # a name too long for the system, a symlink loop, ...
        raise ValueError(f"{argument}: {target} cannot be used: {_reason(error)}") from error
    return target


def output_folder(path: str | Path, argument: str) -> Path:
    """`path` as a folder the tool can write files into (it may not exist yet), or a ValueError
    naming `argument`."""
    target = _as_path(path, argument)
    try:
        if target.exists() and not target.is_dir():
            raise ValueError(f"{argument} must be a folder, got the file {target}")
        _writable_ancestor(target, target, argument)
    except OSError as error:
        raise ValueError(f"{argument}: {target} cannot be used: {_reason(error)}") from error
    return target


def check_output_arguments(
    parser: argparse.ArgumentParser,
    files: Mapping[str, str | Path | None] | None = None,
    folders: Mapping[str, str | Path | None] | None = None,
) -> None:
    """Check a command line's output paths right after parsing, before any work: `files` and
    `folders` map an option ("--json") to its value (None: not given). A bad one ends the
    program through `parser.error` (exit status 2, the message naming the option)."""
    try:  # (the folders first: a file below a bad folder is refused as the folder)
        for argument, value in (folders or {}).items():
            if value is not None:
                output_folder(value, argument)
        for argument, value in (files or {}).items():
            if value is not None:
                output_file(value, argument)
    except ValueError as error:
        parser.error(str(error))


def _as_path(path: Any, argument: str) -> Path:
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"{argument} must be a path (str or Path), got {type(path).__name__}")
    text = os.fspath(path)
    if isinstance(text, bytes) or not text:
        raise ValueError(f"{argument} must be a non-empty path, got {path!r}")
    if "\0" in text:
        raise ValueError(f"{argument} must not contain a NUL character, got {text!r}")
    return Path(text)


def _writable_ancestor(folder: Path, target: Path, argument: str) -> Path:
    """The nearest existing folder at or above `folder`, checked writable (what a mkdir of the
    missing ones, or the file itself, is made in), or a ValueError naming `argument`."""
    existing = _existing_ancestor(folder)
    if not existing.is_dir():
        what = "a broken link" if existing.is_symlink() and not existing.exists() else "a file"
        raise ValueError(f"{argument}: {existing} is {what}, so {target} cannot be made below it")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ValueError(f"{argument}: the folder {existing} is not writable")
    for part in _missing_parts(folder, existing):
        _check_name(part, existing, argument)
    return existing


def _existing_ancestor(path: Path) -> Path:
    """The nearest of `path` and its parents that exists (what a mkdir would be made under)."""
    current = path if str(path) else Path(".")
    # lexists: a dangling link is there (mkdir below or at it fails), though exists() says no
    while not os.path.lexists(current) and current != current.parent:
        current = current.parent
    return current


def _missing_parts(folder: Path, existing: Path) -> list[str]:
    parts: list[str] = []
    current = folder
    while current != existing and current != current.parent:
        parts.append(current.name)
        current = current.parent
    return parts


def _check_name(name: str, folder: Path, argument: str, extra: int = 0) -> None:
    """A ValueError naming `argument` when `name` (plus `extra` bytes) is longer than the file
    system under `folder` allows."""
    try:
        limit = os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError, AttributeError):  # (not knowable everywhere, e.g. Windows)
        limit = 255
    size = len(os.fsencode(name))
    if size + extra > limit:
        raise ValueError(
            f"{argument}: the name {name[:40]!r}... is {size} bytes, longer than the "
            f"{limit - extra} bytes a file name may have there"
        )


def _reason(error: OSError) -> str:
    return error.strerror or errno.errorcode.get(error.errno or 0, "") or str(error)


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


__all__ = [
    "check_output_arguments",
    "finite_json_value",
    "output_file",
    "output_folder",
    "strict_json",
    "write_json",
]
