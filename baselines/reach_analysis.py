"""Reachability analysis of desired end-effector positions (the course's exercise, as a tool).

    python -m baselines.reach_analysis data/desired_end_effector_positions.npy [--json OUT]
        [--max-targets N]

For each target (an N x 3 array of positions in metres, world frame) it solves position IK with
and without the nullspace posture term, then decides whether the target is reachable *in the
scene*: IK alone would happily put the flange below the floor or fold the arm into its base, so a
converged solution still has to be free of contact with the floor and base. It prints per target:
reachable or not and why, the residual distance, the joint solution, its distance to the posture,
and the iterations.

The targets file is a `.npy` file of one array (`np.save`), read without unpickling anything: an
(N, 3) array of finite numbers, 1 <= N <= `MAX_TARGETS` (`--max-targets` raises the bound; each
target takes two IK solves, about 20 ms). Real floating-point dtypes up to 64 bits (float16,
float32, float64, either byte order) and integers are converted to float64, exactly (an integer
that float64 cannot hold exactly is refused); every other dtype (bool, complex, long double,
strings, datetimes, objects, structured records) and every other format (.npz archives, pickles,
text) is refused with an error naming the file and what it holds. A progress bar (tqdm, where it
is installed) shows on stderr while the targets are solved. `--json` is strict JSON (no NaN or
Infinity tokens), written atomically; its path is checked before the first solve.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, Any

import mujoco
import numpy as np

from arm_envs.checks import real_array
from arm_envs.ik import solve_ik
from arm_envs.robot import COURSE_POSTURE, HOME_QPOS, SCENE_XML, Arm
from arm_envs.workspace import Workspace
from baselines.outputs import check_output_arguments, write_json

#: The most targets one analysis takes unless told otherwise (`max_targets`, `--max-targets`):
#: about half an hour of IK solves on one core, shown with a progress bar.
MAX_TARGETS = 100_000
#: How a file of another format starts, to name it in the error.
_FOREIGN_MAGIC = (
    (b"PK\x03\x04", "a zip archive (an .npz of several arrays?): save one array with np.save"),
    (b"PK\x05\x06", "an empty zip archive"),
    (b"\x80", "a pickle, which is never unpickled: save a numeric array with np.save"),
)


class TargetsError(ValueError):
    """A targets file or array that is not an (N, 3) set of finite positions; the message names
    the file (or `targets`) and what was found."""


def load_targets(path: str | os.PathLike[str], max_targets: int = MAX_TARGETS) -> np.ndarray:
    """An (N, 3) float64 array of finite positions from a .npy file, or a clear error (a
    FileNotFoundError where the file is missing, else a `TargetsError`, a ValueError, naming the
    file). The header is read first: a file of the wrong dtype, shape or size is refused before
    its data is read, and nothing is ever unpickled."""
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"targets must be a path to a .npy file, got {type(path).__name__}")
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"targets file not found: {path}")
    if not path.is_file():
        raise TargetsError(f"{path}: not a file (a .npy file of an N x 3 array is expected)")
    try:
        with path.open("rb") as stream:
            shape, dtype = _npy_header(stream, path)
            _check_layout(shape, dtype, str(path), max_targets)
            stream.seek(0)
            targets = np.lib.format.read_array(stream, allow_pickle=False)
    except OSError as error:
        raise TargetsError(f"{path}: cannot be read ({error.strerror or error})") from error
    except (ValueError, EOFError) as error:
        if isinstance(error, TargetsError):
            raise
        raise TargetsError(f"{path}: not a whole .npy array ({error})") from error
    return check_targets(targets, str(path), max_targets)


def check_targets(
    targets: Any, source: str = "targets", max_targets: int = MAX_TARGETS
) -> np.ndarray:
    """`targets` as a C-contiguous (N, 3) float64 array of finite positions (the dtypes the
    module docstring lists, converted exactly), or a `TargetsError` naming `source`."""
    if isinstance(targets, np.ndarray):
        array = targets
    else:
        try:
            # (the project's one notion of real numbers: no bools or strings among the numbers,
            # which numpy would turn into numbers)
            array = real_array(source, targets, dtype=None, finite=False)
        except (ValueError, TypeError) as error:  # ragged lists, bools, strings, objects
            raise TargetsError(f"{source}: not an N x 3 array of positions ({error})") from error
    _check_layout(array.shape, array.dtype, source, max_targets)
    if array.dtype.kind in "iu" and np.any((array > 2**53) | (array < -(2**53))):
        raise TargetsError(
            f"{source}: integer positions beyond 2**53 cannot be held exactly as float64"
        )
    converted = np.ascontiguousarray(array, dtype=np.float64)
    finite = np.isfinite(converted).all(axis=1)
    if not finite.all():
        bad = np.flatnonzero(~finite)
        listed = bad[:10].tolist()
        more = f" (and {bad.size - 10} more)" if bad.size > 10 else ""
        raise TargetsError(f"{source}: rows {listed}{more} are not finite")
    return converted


def _npy_header(stream: IO[bytes], path: Path) -> tuple[tuple[int, ...], np.dtype[Any]]:
    """The shape and dtype of the .npy file open in `stream` (its header only), or a
    TargetsError naming another format."""
    start = stream.read(8)
    if not start:
        raise TargetsError(f"{path}: the file is empty (a .npy file of an N x 3 array is expected)")
    for magic, what in _FOREIGN_MAGIC:
        if start.startswith(magic) and what:
            raise TargetsError(f"{path}: {what}, not a .npy file")
    if not start.startswith(b"\x93NUMPY"):
        raise TargetsError(
            f"{path}: not a .npy file (text or another format: {start[:8]!r}...); save the "
            "targets with np.save(path, array)"
        )
    stream.seek(0)
    try:
        version = np.lib.format.read_magic(stream)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(stream)
        elif version == (2, 0):
            shape, _, dtype = np.lib.format.read_array_header_2_0(stream)
        else:  # (3.0 differs only for structured field names, which are refused anyway)
            raise TargetsError(f"{path}: .npy format version {version} is not supported")
    except (ValueError, SyntaxError, EOFError) as error:
        if isinstance(error, TargetsError):
            raise
        raise TargetsError(f"{path}: a broken .npy header ({error})") from error
    return tuple(shape), np.dtype(dtype)


def _check_layout(
    shape: tuple[int, ...], dtype: np.dtype[Any], source: str, max_targets: int
) -> None:
    """A TargetsError naming `source` unless `shape` is (N, 3) with 1 <= N <= max_targets and
    `dtype` one the module docstring accepts."""
    if dtype.names is not None or dtype.hasobject:
        what = "an object (pickled)" if dtype.hasobject else "a structured"
        raise TargetsError(
            f"{source}: expected an N x 3 array of numbers, got {what} array of dtype {dtype}"
        )
    accepted = (dtype.kind == "f" and dtype.itemsize <= 8) or dtype.kind in "iu"
    if not accepted:
        raise TargetsError(
            f"{source}: expected real numbers (float16/32/64 or integers), got dtype {dtype}"
        )
    if len(shape) != 2 or shape[1] != 3:
        raise TargetsError(
            f"{source}: expected an N x 3 array of positions, got shape {tuple(shape)}"
        )
    if shape[0] < 1:
        raise TargetsError(f"{source}: holds no targets (shape {tuple(shape)})")
    if shape[0] > max_targets:
        raise TargetsError(
            f"{source}: {shape[0]} targets, more than the {max_targets} one analysis takes "
            f"(about {20 * shape[0] / 1000 / 60:.0f} min of IK solves); split the file or "
            "raise the bound (--max-targets)"
        )


def _collisions(model: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray) -> list[str]:
    """Names of the scene geoms the arm touches at configuration q."""
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    touched = set()
    for contact in data.contact[: data.ncon]:
        for geom in (contact.geom1, contact.geom2):
            body = model.geom_bodyid[geom]
            if body == 0:  # a world geom: the floor
                touched.add(model.geom(geom).name or f"geom {geom}")
    return sorted(touched)


def analyse(
    targets: Any,
    posture: np.ndarray = COURSE_POSTURE,
    max_targets: int = MAX_TARGETS,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """One record per target, in input order. `targets` is checked as `check_targets` checks
    it (an (N, 3) array, at most `max_targets` rows); `progress`: a progress bar on stderr."""
    targets = check_targets(targets, "targets", max_targets)
    model = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    arm = Arm(model)
    data = mujoco.MjData(model)
    workspace = Workspace.of(arm)
    records = []
    rows: Iterable[np.ndarray] = _progress(targets) if progress else targets
    for index, target in enumerate(rows):
        solves: dict[str, dict[str, Any]] = {}
        for name, use_posture in (("plain", None), ("nullspace", posture)):
            result = solve_ik(arm, target, q0=HOME_QPOS, posture=use_posture)
            solves[name] = {
                "converged": bool(result.converged),
                "residual": float(result.error),
                "q": [round(float(v), 6) for v in result.q],
                "posture_distance": float(np.linalg.norm(result.q - posture)),
                "iterations": int(result.iterations),
                "collides_with": _collisions(model, data, result.q),
            }
        distance = float(np.linalg.norm(target - workspace.shoulder))
        free = [s for s in solves.values() if s["converged"] and not s["collides_with"]]
        outside = workspace.unreachable(target)
        if outside is not None:
            reachable, reason = False, outside
        elif free:
            reachable, reason = True, "IK converged to a collision-free configuration"
        elif any(s["converged"] for s in solves.values()):
            reachable = False
            touched = sorted({g for s in solves.values() for g in s["collides_with"]})
            reason = f"IK solutions exist but touch {touched}"
        else:
            reachable, reason = False, "IK did not converge (near the workspace boundary)"
        best = min(solves.values(), key=lambda s: s["residual"])
        # A target below the floor or in the base may be 'reached' by IK through the obstacle:
        # the honest residual is the distance to the nearest allowed point in that case.
        residual = best["residual"]
        if not reachable and target[2] < 0.0:
            residual = max(residual, float(-target[2]))
        records.append(
            {
                "index": index,
                "target": [float(v) for v in target],
                "reachable": reachable,
                "reason": reason,
                "residual": residual,
                "shoulder_distance": distance,
                **solves,
            }
        )
    return records


def _progress(targets: np.ndarray) -> Iterator[np.ndarray]:
    """The rows of `targets`, with a progress bar on stderr: tqdm's where it is installed (the
    rl extra), else a line every 5 %."""
    try:
        from tqdm import tqdm
    except ImportError:
        count = len(targets)
        every = max(1, count // 20)
        for index, target in enumerate(targets):
            yield target
            if (index + 1) % every == 0 or index + 1 == count:
                print(f"reach_analysis: {index + 1}/{count} targets", file=sys.stderr)
        return
    yield from tqdm(targets, desc="targets", unit="target", file=sys.stderr, leave=False)


def format_records(records: list[dict[str, Any]]) -> str:
    lines = [
        "| # | target (m) | reachable | reason | residual plain / nullspace (m) "
        "| iterations plain / nullspace | distance to the posture plain / nullspace (rad) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in records:
        p, n = r["plain"], r["nullspace"]
        lines.append(
            f"| {r['index']} | ({r['target'][0]:.2f}, {r['target'][1]:.2f}, {r['target'][2]:.2f}) "
            f"| {'yes' if r['reachable'] else 'no'} | {r['reason']} "
            f"| {p['residual']:.2e} / {n['residual']:.2e} | {p['iterations']} / {n['iterations']} "
            f"| {p['posture_distance']:.2f} / {n['posture_distance']:.2f} |"
        )
    lines.append("")
    lines.append("Joint solutions (rad), nullspace IK:")
    for r in records:
        lines.append(f"  {r['index']}: {np.array(r['nullspace']['q']).round(3).tolist()}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.reach_analysis", description=__doc__.split("\n")[0]
    )
    parser.add_argument("targets", help="an N x 3 .npy file of end-effector positions (m)")
    parser.add_argument("--json", default=None, help="write the records as a JSON list here")
    parser.add_argument(
        "--max-targets",
        type=int,
        default=MAX_TARGETS,
        metavar="N",
        help=f"refuse a file of more targets than this (default {MAX_TARGETS}, ~20 ms each)",
    )
    args = parser.parse_args(argv)
    if args.max_targets < 1:
        parser.error(f"--max-targets must be a positive integer, got {args.max_targets}")
    check_output_arguments(parser, files={"--json": args.json})  # before the first solve
    try:
        targets = load_targets(args.targets, args.max_targets)
        records = analyse(targets, max_targets=args.max_targets, progress=True)
    except (ValueError, TypeError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(format_records(records))
    if args.json:  # strict JSON (a non-finite number as null), written atomically
        write_json(args.json, records)
    return 0


if __name__ == "__main__":
    sys.exit(main())
