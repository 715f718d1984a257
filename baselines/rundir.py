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

What an agent directory may change about how the agent is scored: only what the agent itself
records, in the file it is loaded from (model.onnx's metadata, else the model zip's
`arm_envs_run`), and of that only the kwargs that define what its actions and observations mean
(`AGENT_ENV_KWARGS`). A run.json beside it is for people: nothing checks it against the model,
so `trained_env_kwargs` never reads it. Which file an agent path loads from is decided in one
place, `agent_export`, which refuses a directory whose export is there but unusable rather than
falling back to the pickled SB3 files. Model zips are read through `read_model_data`, which
checks every member (size, compression, encryption, CRC) and bounds the JSON part's size and
nesting before anything else reads the archive.

The standard library only, and nothing else of ours (onnx, deferred, to read an export's
metadata): evaluation, the comparison and the ONNX loader read these files without torch or
Stable-Baselines3.
"""

from __future__ import annotations

import json
import os
import pickle
import re
import struct
import subprocess
import zipfile
import zlib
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
ONNX_FILE = "model.onnx"
#: the removed weights-only export (actor.json + actor.npz), replaced by model.onnx
OLD_EXPORT_FILES = ("actor.json", "actor.npz")
#: the env kwargs an agent's own record may set when it is scored: those that define what its
#: actions mean (the control mode, its gains and step sizes, how long an action is held) and
#: what its observations hold (ArmTrack-v0's reference, which changes the observation layout).
#: Not the task's judging settings (distance_threshold, success_*_rms, ...), the scene
#: (xml_file) or rendering: those are the caller's to choose (`trained_env_kwargs`).
AGENT_ENV_KWARGS = (
    "control_mode",
    "frame_skip",
    "kp",
    "kd",
    "ee_max_step",
    "joint_max_step",
    "reference",
)
#: bounds on a model zip (a 64x64 actor-critic's is about 200 kB; its JSON part about 25 kB)
MAX_ARCHIVE_MEMBERS = 64
MAX_ARCHIVE_BYTES = 1 << 30  # uncompressed, all members together
MAX_DATA_BYTES = 16 << 20  # the JSON part ("data")
#: the deepest JSON nesting read from an agent's files (SB3's data part nests 4 levels)
MAX_JSON_DEPTH = 32
#: the largest model.onnx read (a 64x64 actor's is about 30 kB)
MAX_ONNX_BYTES = 256 << 20
#: the largest latest.json read (one is about 300 bytes)
MAX_RECORD_BYTES = 1 << 20
#: the compressions Python's zipfile reads; others raise NotImplementedError deep inside it
_READABLE_COMPRESSION = {
    zipfile.ZIP_STORED: "stored",
    zipfile.ZIP_DEFLATED: "deflate",
    zipfile.ZIP_BZIP2: "bzip2",
    zipfile.ZIP_LZMA: "lzma",
}
try:  # (Python may be built without liblzma)
    from lzma import LZMAError as _LZMAError
except ImportError:  # pragma: no cover
    _LZMAError = OSError  # type: ignore[assignment,misc]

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
    # what a corrupt compressed zip member raises (neither is an OSError or ValueError)
    zlib.error,
    _LZMAError,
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
    half-written file, whatever moment a run was killed at. Every field is checked before it is
    used: num_timesteps a non-negative int; files an object naming, by key (model required,
    vecnormalize and replay_buffer optional), the plain file names of this checkpoint in the
    checkpoints folder (`checkpoint_paths` of num_timesteps), so that the record cannot name
    another run's model or a checkpoint of another step count; wall_clock_s and eval_s, where
    present, non-negative finite numbers. Anything else is an AgentLoadError naming the file.
    """
    latest = Path(run_dir) / CHECKPOINT_DIR / LATEST_FILE
    if not latest.is_file():
        raise FileNotFoundError(f"no checkpoint to resume from: {latest} does not exist")
    text = read_bounded(latest, MAX_RECORD_BYTES, "a checkpoint record")
    record = load_json_bounded(text, str(latest), constants=False)

    def invalid(message: str) -> AgentLoadError:
        return AgentLoadError(f"{latest}: not a valid checkpoint record: {message}")

    if not isinstance(record, dict):
        raise invalid(f"expected a JSON object, got {type(record).__name__}")
    steps = record.get("num_timesteps")
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
        raise invalid(f"num_timesteps must be a non-negative integer, got {steps!r}")
    for key in ("wall_clock_s", "eval_s"):
        value = record.get(key, 0.0)
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not (0 <= value < float("inf"))
        ):
            raise invalid(f"{key} must be a non-negative number of seconds, got {value!r}")
    files = record.get("files")
    if not isinstance(files, dict):
        raise invalid(f"files must be an object of file names, got {files!r}")
    unknown = sorted(set(files) - {"model", "vecnormalize", "replay_buffer"})
    if unknown:
        raise invalid(
            f"files has unknown key(s) {unknown}; valid: model, vecnormalize, replay_buffer"
        )
    model = files.get("model")
    match = _CHECKPOINT_NAME.match(model) if isinstance(model, str) else None
    if match is None or Path(str(model)).name != model:
        raise invalid(
            f"files.model must name a checkpoint zip (PREFIX_<N>_steps.zip) in {latest.parent}, "
            f"got {model!r}"
        )
    expected = checkpoint_paths(latest.parent, steps, match["prefix"])
    paths = {}
    for key, name in files.items():
        if name is None or name == "":
            continue  # (not saved: no normalisation, or an on-policy algorithm's buffer)
        if name != expected[key].name:
            raise invalid(
                f"files.{key} is {name!r}, but the checkpoint of num_timesteps {steps} is "
                f"{expected[key].name!r}"
            )
        paths[key] = expected[key]
    record["files"] = paths
    for key, path in record["files"].items():
        if not path.is_file():
            raise FileNotFoundError(f"{latest} names a missing {key} file: {path}")
    return record


# ================================================================ a model and its statistics
def resolve_agent_path(path: str | Path) -> tuple[Path, Path | None]:
    """(model zip, its VecNormalize statistics or None) for a run directory or a model .zip.

    A directory gives its model.zip, else its latest checkpoint's model; a model.zip that is
    there but not a regular file (a directory, a dangling link) is an AgentLoadError, not a
    reason to load an older checkpoint instead.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"agent path not found: {path}")
    if path.is_dir():
        model = path / MODEL_FILE
        if not model.is_file() and os.path.lexists(model):
            raise AgentLoadError(
                f"{model} is {_kind_of(model)}, not a model file; the directory's latest "
                "checkpoint is not loaded in its place (name it if you mean it: "
                f"ALGO:{path / CHECKPOINT_DIR}/rl_model_<N>_steps.zip)"
            )
        if not model.is_file():
            if (path / CHECKPOINT_DIR / LATEST_FILE).is_file():
                model = read_latest_checkpoint(path)["files"]["model"]
            else:
                raise FileNotFoundError(
                    f"agent directory {path} holds neither {MODEL_FILE} nor "
                    f"{CHECKPOINT_DIR}/{LATEST_FILE}; pass a model .zip or a training run's --out"
                )
    else:
        model = path
    return model, statistics_beside(model)


def _kind_of(path: Path) -> str:
    """What `path` is, for an error that says why it is not a usable file."""
    if path.is_symlink() and not path.exists():
        return f"a dangling symbolic link (to {os.readlink(path)!r})"
    if path.is_dir():
        return "a directory"
    if not path.exists():
        return "missing"
    return "not a regular file"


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


# ================================================================== model zips and their JSON
def read_bounded(path: Path, limit: int, bound: str) -> bytes:
    """`path`'s bytes, at most `limit` of them (one past the bound is read: a file may grow, or
    lie in its size), or an AgentLoadError naming it: unreadable, or "larger than `bound`"."""
    try:
        with path.open("rb") as stream:
            data = stream.read(limit + 1)
    except OSError as error:
        raise AgentLoadError(f"{path}: cannot be read ({error})") from error
    if len(data) > limit:
        raise AgentLoadError(f"{path}: larger than {bound} ({limit} bytes)")
    return data


def load_json_bounded(
    data: bytes | str, where: str, max_depth: int = MAX_JSON_DEPTH, constants: bool = True
) -> Any:
    """JSON text from an agent's file, parsed with its nesting bounded, or an AgentLoadError
    naming `where`. `constants=False` also refuses NaN and Infinity (not JSON).

    The parse itself is bounded by the interpreter's recursion limit (json raises
    RecursionError, caught here); the result is then walked without recursion and refused if
    it nests deeper than `max_depth`, before any other code (SB3's own reader) walks it.
    """

    def reject(constant: str) -> Any:
        raise ValueError(f"{constant} is not valid JSON")

    try:
        text = data.decode("utf-8") if isinstance(data, bytes) else data
        value = json.loads(text) if constants else json.loads(text, parse_constant=reject)
    except RecursionError:
        raise AgentLoadError(f"{where}: JSON nested deeper than {max_depth} levels") from None
    except (ValueError, MemoryError) as error:  # (JSONDecodeError, UnicodeDecodeError)
        raise AgentLoadError(f"{where}: not valid JSON ({error})") from None
    stack = [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, (dict, list)):
            if depth > max_depth:
                raise AgentLoadError(f"{where}: JSON nested deeper than {max_depth} levels")
            children = item.values() if isinstance(item, dict) else item
            stack.extend((child, depth + 1) for child in children)
    return value


def read_model_data(model_path: str | Path) -> dict[str, Any]:
    """The JSON part ("data") of an SB3 model zip, after checking the whole archive.

    Checked before anything else reads the archive (SB3's loader, torch): at most
    MAX_ARCHIVE_MEMBERS members, no name twice, none encrypted, each compressed in a way zipfile
    reads, MAX_ARCHIVE_BYTES uncompressed in all; every member is read through once, so that
    corrupt compressed data or a wrong CRC fails here; the data part is at most MAX_DATA_BYTES
    of UTF-8 JSON, an object nested at most MAX_JSON_DEPTH deep. Raises FileNotFoundError for a
    missing file and AgentLoadError, naming the file, for everything else. Unpickles nothing.
    """
    path = Path(model_path)

    def fail(message: str) -> AgentLoadError:
        return AgentLoadError(f"{path}: not a Stable-Baselines3 model archive ({message})")

    if not path.exists():
        raise FileNotFoundError(f"model file not found: {path}")
    if not path.is_file():
        raise fail(f"{_kind_of(path)}, not a file")
    data = None
    try:
        with zipfile.ZipFile(path) as archive:
            members = archive.infolist()
            if len(members) > MAX_ARCHIVE_MEMBERS:
                raise fail(f"{len(members)} members, more than {MAX_ARCHIVE_MEMBERS}")
            names = [member.filename for member in members]
            twice = sorted({name for name in names if names.count(name) > 1})
            if twice:
                raise fail(f"member(s) {twice} appear more than once")
            total = sum(member.file_size for member in members)
            if total > MAX_ARCHIVE_BYTES:
                raise fail(f"{total} bytes uncompressed, more than {MAX_ARCHIVE_BYTES}")
            for member in members:
                if member.flag_bits & 0x1:
                    raise fail(f"member {member.filename!r} is encrypted")
                if member.compress_type not in _READABLE_COMPRESSION:
                    raise fail(
                        f"member {member.filename!r} uses compression method "
                        f"{member.compress_type}; readable: "
                        f"{sorted(_READABLE_COMPRESSION.values())}"
                    )
                if member.filename == "data" and member.file_size > MAX_DATA_BYTES:
                    raise fail(
                        f"its data part is {member.file_size} bytes, more than {MAX_DATA_BYTES}"
                    )
                content = _read_member(archive, member, fail)
                if member.filename == "data":
                    data = content
    except AgentLoadError:
        raise
    except CORRUPT_FILE_ERRORS as error:
        raise fail(f"{type(error).__name__}: {error}") from error
    if data is None:
        raise fail("no data member")
    parsed = load_json_bounded(data, f"{path} (its data part)")
    if not isinstance(parsed, dict):
        raise fail(f"its data part is a JSON {type(parsed).__name__}, expected an object")
    return parsed


def _read_member(
    archive: zipfile.ZipFile, member: zipfile.ZipInfo, fail: Callable[[str], AgentLoadError]
) -> bytes | None:
    """Read `member` through (zipfile checks its CRC at the end); its bytes if it is the data
    part, else None. Never more than its declared size, whatever its compressed data says."""
    kept: list[bytes] | None = [] if member.filename == "data" else None
    size = 0
    try:
        with archive.open(member) as stream:
            while chunk := stream.read(1 << 20):
                size += len(chunk)
                if size > member.file_size:
                    raise fail(f"member {member.filename!r} is larger than it declares")
                if kept is not None:
                    kept.append(chunk)
    except AgentLoadError:
        raise
    except CORRUPT_FILE_ERRORS as error:
        raise fail(f"member {member.filename!r}: {type(error).__name__}: {error}") from error
    return b"".join(kept) if kept is not None else None


# ============================================================== which file an agent loads from
def agent_export(path: str | Path, algo: str | None = None) -> Path | None:
    """The model.onnx that the agent path `path` loads from, None where it loads SB3 files.

    A .onnx file gives itself; another file (a model .zip) gives None: naming the zip is how a
    caller asks for the pickled SB3 files. A directory gives its model.onnx, None if it holds
    no export in any form. A directory that holds an export which cannot be loaded is refused
    (AgentLoadError naming the file), never silently loaded from its pickles instead: a
    model.onnx that is a directory, a dangling link or no regular file; a case variant such as
    MODEL.ONNX (alone, or beside model.onnx); the removed actor.json / actor.npz format (whole or
    half); the temporary of an export that was killed or is being written. `algo` (ppo, sac)
    only words the hint that says how to load the pickles explicitly.
    """
    path = Path(path)
    if not path.is_dir():
        if path.suffix.lower() != ".onnx":
            return None
        if path.is_file():
            return path
        if os.path.lexists(path):
            raise AgentLoadError(f"{path} is {_kind_of(path)}, not an ONNX file")
        raise FileNotFoundError(f"ONNX policy not found: {path}")
    exact = path / ONNX_FILE
    try:
        names = sorted(os.listdir(path))
    except OSError as error:
        raise AgentLoadError(f"agent directory {path} cannot be listed ({error})") from error
    variants = [
        name
        for name in names
        if name.casefold() == ONNX_FILE
        and name != ONNX_FILE
        and not _same_file(path / name, exact)  # (a case-insensitive file system)
    ]
    pickles = f"{algo}:{path / MODEL_FILE}" if algo else f"ppo:{path / MODEL_FILE} (or sac:)"
    explicit = (
        f"re-export with python -m baselines.rl.export {path}, or, if you trust its pickled "
        f"SB3 files, load them by name: {pickles}"
    )
    if variants:
        listed = ", ".join(variants + ([ONNX_FILE] if os.path.lexists(exact) else []))
        raise AgentLoadError(
            f"agent directory {path} holds {listed}: an export, but not one file named exactly "
            f"{ONNX_FILE}; rename it to {ONNX_FILE} or name the file (onnx:{path / variants[0]}); "
            f"its SB3 files are not loaded in its place: {explicit}"
        )
    if exact.is_file():
        return exact
    if os.path.lexists(exact):
        raise AgentLoadError(
            f"{exact} is {_kind_of(exact)}: the directory holds an export that cannot be read, "
            f"and its SB3 files are not loaded in its place: {explicit}"
        )
    old = [name for name in names if name.casefold() in OLD_EXPORT_FILES]
    if old:
        raise AgentLoadError(
            f"agent directory {path} holds {', '.join(old)}, the removed weights-only export "
            f"(actor.json + actor.npz, replaced by {ONNX_FILE}); its SB3 files are not loaded in "
            f"its place: {explicit}"
        )
    temporaries = [
        name for name in names if name.startswith(f".{ONNX_FILE}.") and name.endswith(".tmp")
    ]
    if temporaries:
        raise AgentLoadError(
            f"agent directory {path} holds {temporaries[0]}, an export being written or killed "
            f"while it was; its SB3 files are not loaded in its place: {explicit}"
        )
    return None


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:  # (either missing, or a dangling link)
        return False


# ============================================================= the env settings of an agent
def trained_env_kwargs(path: str | Path) -> dict[str, Any]:
    """The env kwargs the agent at `path` acts in: the `AGENT_ENV_KWARGS` it records itself.

    Read from the file it is loaded from (`agent_export`): model.onnx's arm_envs.env_kwargs
    metadata, else the model zip's arm_envs_run (the checkpoint's for a directory without
    model.zip). Never from a run.json (beside the model, or above it): nothing ties one to the
    model, and what it says (a distance_threshold, an xml_file, a render mode) would change how
    the agent is scored. Other recorded kwargs (task settings such as distance_threshold) are
    left to the caller, who passes them explicitly to score the agent there.

    Empty for a path that does not exist (the loader says so); AgentLoadError, naming the file,
    for an export or archive that cannot be read.
    """
    location = Path(path)
    if not os.path.lexists(location):
        return {}
    export = agent_export(location)
    if export is not None:
        recorded, where = _export_env_kwargs(export), f"{export} (metadata arm_envs.env_kwargs)"
    else:
        model = resolve_agent_path(location)[0]
        run = read_model_data(model).get("arm_envs_run")
        where = f"{model} (arm_envs_run)"
        if run is not None and not isinstance(run, dict):
            raise AgentLoadError(f"{where}: expected a JSON object, got {run!r}")
        recorded = (run or {}).get("env_kwargs")
        where = f"{model} (arm_envs_run.env_kwargs)"
    if recorded is None:
        return {}
    if not isinstance(recorded, dict):
        raise AgentLoadError(f"{where}: expected a JSON object of env kwargs, got {recorded!r}")
    return {key: recorded[key] for key in AGENT_ENV_KWARGS if key in recorded}


def agent_identity(path: str | Path) -> tuple[str | None, str | None]:
    """(algorithm, env id) the agent at `path` records about itself, from the file it is loaded
    from (as `trained_env_kwargs`): model.onnx's arm_envs.algo / arm_envs.env_id metadata, else
    the model zip's arm_envs_run. Never from a run.json. AgentLoadError for an unreadable file."""
    location = Path(path)
    export = agent_export(location)
    if export is not None:
        metadata = _export_metadata(export)
        return metadata.get("arm_envs.algo"), metadata.get("arm_envs.env_id")
    model = resolve_agent_path(location)[0]
    run = read_model_data(model).get("arm_envs_run")
    if not isinstance(run, dict):
        return None, None
    algo, env_id = run.get("algo"), run.get("env_id")
    return (
        algo if isinstance(algo, str) else None,
        env_id if isinstance(env_id, str) else None,
    )


def _export_env_kwargs(file: Path) -> Any:
    """The decoded arm_envs.env_kwargs metadata of an ONNX file (None without one)."""
    metadata = _export_metadata(file)
    value = metadata.get("arm_envs.env_kwargs")
    return (
        None
        if value is None
        else load_json_bounded(value, f"{file} (metadata arm_envs.env_kwargs)")
    )


def _export_metadata(file: Path) -> dict[str, str]:
    """An ONNX file's metadata_props (key -> value; a key twice is an AgentLoadError)."""
    try:
        import onnx  # (deferred: only exports need it, and onnx is an optional dependency)
    except ImportError as error:
        raise AgentLoadError(
            f'{file}: reading an ONNX export needs onnx (pip install -e ".[onnx]")'
        ) from error
    data = read_bounded(file, MAX_ONNX_BYTES, "this loader reads")
    try:
        model = onnx.load_model_from_string(data)
    except Exception as error:  # protobuf's DecodeError and onnx's own errors
        raise AgentLoadError(f"{file}: not an ONNX model ({type(error).__name__})") from error
    metadata: dict[str, str] = {}
    for prop in model.metadata_props:
        if prop.key in metadata:
            raise AgentLoadError(f"{file}: metadata key {prop.key!r} appears twice")
        metadata[prop.key] = prop.value
    return metadata


__all__ = [
    "AGENT_ENV_KWARGS",
    "CHECKPOINT_DIR",
    "CORRUPT_FILE_ERRORS",
    "CURVE_CSV",
    "CURVE_PNG",
    "LATEST_FILE",
    "MAX_ARCHIVE_BYTES",
    "MAX_ARCHIVE_MEMBERS",
    "MAX_DATA_BYTES",
    "MAX_JSON_DEPTH",
    "MAX_ONNX_BYTES",
    "MODEL_FILE",
    "OLD_EXPORT_FILES",
    "ONNX_FILE",
    "RUN_JSON",
    "TB_DIR",
    "VECNORMALIZE_FILE",
    "AgentLoadError",
    "agent_export",
    "atomic_write",
    "atomic_write_text",
    "checkpoint_paths",
    "expected_statistics",
    "load_json_bounded",
    "read_latest_checkpoint",
    "read_model_data",
    "remove_stale_temporaries",
    "resolve_agent_path",
    "statistics_beside",
    "trained_env_kwargs",
]
