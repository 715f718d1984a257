"""What every benchmark script shares: its command line, its one JSON schema, its timing rounds.

A script builds its parser here, parses through `parse` and ends through `write_result`:

    def parser() -> argparse.ArgumentParser:
        p = common.parser(__doc__)  # --json FILE and --quick, on every script
        p.add_argument("--steps", type=int, default=1500)
        return p

    args = common.parse(parser(), argv, quick={"steps": 300})
    ...
    common.write_result(args, "env", rows, tables={...}, values={...})

`--quick` replaces the defaults of the options not given on the command line by the script's
`quick` values (a smoke run; its numbers are too noisy to judge a target by). `parser()` is a
function of its own in every script so that tests can check the flags run_all passes without
running anything.

The JSON (`--json FILE`), schema 1, is one object with exactly these fields:

    {
      "benchmark": "env",          # the name run_all knows it by (OUT/<benchmark>.json)
      "schema": 1,                 # SCHEMA; a reader refuses any other
      "command": ["python", "benchmarks/bench_env.py", "--steps", "300", ...],
      "quick": false,              # run with --quick
      "seconds": 41.2,             # wall time of the run (from `parse` to `write_result`)
      "machine": {                 # `machine()` at the end: where and on what it ran
        "cpu_count": 2, "load_average": [0.5, 0.4, 0.3], "python": "3.12.3",
        "platform": "Linux-...", "mujoco_gl": "egl",
        "versions": {"mujoco": "3.3.7", "gymnasium": "1.2.0", "numpy": "2.3.4", "mink": null},
        "git_commit": "919b2a9", "git_dirty": false
      },
      "rows": [{...}, ...],        # the main table: one object per measured case
      "tables": {"parts": [{...}, ...]},  # further tables by name (each a list of objects)
      "values": {"ratios": {...}}, # single results by name: numbers, strings, small objects
      "errors": {"evaluation": "TypeError: ..."}  # parts of the run that raised, by name
    }

Every field is always there ({} or [] when empty). What a script puts in its rows, tables and
values, field by field, is said in its own docstring; run_all reads exactly those names. The
JSON is strict: a NaN or an infinity is written as null (`finite`), never as the NaN/Infinity
that `json.dumps` writes by default and other readers refuse; numpy numbers and arrays become
plain numbers and lists.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Hashable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

from baselines.outputs import check_output_arguments, finite_json_value
from baselines.rundir import atomic_write_text, code_version

SCHEMA = 1
#: The fields of a result, in the order written.
FIELDS = (
    "benchmark",
    "schema",
    "command",
    "quick",
    "seconds",
    "machine",
    "rows",
    "tables",
    "values",
    "errors",
)
REPO_ROOT = Path(__file__).resolve().parent.parent

Key = TypeVar("Key", bound=Hashable)
Value = TypeVar("Value")

_STARTED = time.perf_counter()  # `seconds`, where `parse` did not run
_UNSET = object()


# =============================================================================== command line
def parser(doc: str | None) -> argparse.ArgumentParser:
    """An ArgumentParser described by the first line of `doc`, with --json and --quick."""
    result = argparse.ArgumentParser(description=(doc or "").strip().split("\n")[0])
    result.add_argument(
        "--json",
        type=Path,
        default=None,
        metavar="FILE",
        help="also write the results here (benchmarks/common.py's schema)",
    )
    result.add_argument(
        "--quick", action="store_true", help="small sizes: a smoke run, too noisy to judge by"
    )
    return result


def parse(
    parser: argparse.ArgumentParser,
    argv: Sequence[str] | None = None,
    quick: Mapping[str, Any] | None = None,
) -> argparse.Namespace:
    """The parsed arguments; with --quick, `quick` (dest -> value) replaces the defaults of the
    options that the command line does not give. The command and the start time are kept for
    `write_result`."""
    argv = list(sys.argv[1:] if argv is None else argv)
    started = time.perf_counter()
    quick = dict(quick or {})
    dests = {action.dest for action in parser._actions}
    unknown = sorted(set(quick) - dests)
    if unknown:
        raise ValueError(f"quick values for options the parser lacks: {unknown}")
    # argparse leaves an attribute already in the namespace alone unless the option is given:
    # what is still _UNSET afterwards was not on the command line.
    args = parser.parse_args(argv, argparse.Namespace(**dict.fromkeys(quick, _UNSET)))
    for dest, value in quick.items():
        if getattr(args, dest) is _UNSET:
            setattr(args, dest, value if args.quick else parser.get_default(dest))
    script = Path(sys.argv[0]) if sys.argv and sys.argv[0] else Path("?")
    if script.is_absolute() and script.is_relative_to(REPO_ROOT):
        script = script.relative_to(REPO_ROOT)
    args._command = ["python", str(script), *argv]
    args._started = started
    # Before the measuring: a --json (or --plot) path found unusable after minutes of it would
    # lose the results. parser.error: exit status 2, the message naming the option. Their
    # folders are made here (the scripts' savefig makes none).
    outputs = {f"--{name}": getattr(args, name, None) for name in ("json", "plot")}
    check_output_arguments(parser, files=outputs)
    for path in outputs.values():
        if path is not None:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
    return args


# =============================================================================== the JSON
def finite(data: Any) -> Any:
    """`data` as strict JSON values (`baselines.outputs.finite_json_value`: non-finite floats ->
    None, numpy numbers and arrays -> Python numbers and lists, tuples -> lists, paths ->
    strings, mapping keys -> strings); anything else is left for json.dumps to refuse."""
    return finite_json_value(data)


def dumps(data: Any) -> str:
    """Strict JSON text of `data` (see `finite`), indented."""
    return json.dumps(finite(data), indent=2, allow_nan=False)


def machine() -> dict[str, Any]:
    """Where the benchmark ran: CPUs, load, Python, the versions that matter, the commit."""

    code = code_version(REPO_ROOT)
    versions: dict[str, str | None] = {}
    for package in ("mujoco", "gymnasium", "numpy", "mink"):
        try:
            versions[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            versions[package] = None
    return {
        "cpu_count": os.cpu_count(),
        "load_average": list(os.getloadavg()),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "mujoco_gl": os.environ.get("MUJOCO_GL"),
        "versions": versions,
        "git_commit": (code["git_commit"] or "")[:7],
        "git_dirty": bool(code["git_dirty"]),
    }


def result(
    args: argparse.Namespace,
    benchmark: str,
    rows: Sequence[Mapping[str, Any]],
    *,
    tables: Mapping[str, Sequence[Mapping[str, Any]]] | None = None,
    values: Mapping[str, Any] | None = None,
    errors: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """The result object of the schema (not yet made strict: see `dumps`)."""
    return {
        "benchmark": benchmark,
        "schema": SCHEMA,
        "command": list(getattr(args, "_command", ["python", *sys.argv])),
        "quick": bool(getattr(args, "quick", False)),
        "seconds": time.perf_counter() - getattr(args, "_started", _STARTED),
        "machine": machine(),
        "rows": list(rows),
        "tables": {name: list(table) for name, table in (tables or {}).items()},
        "values": dict(values or {}),
        "errors": dict(errors or {}),
    }


def write_result(
    args: argparse.Namespace,
    benchmark: str,
    rows: Sequence[Mapping[str, Any]],
    *,
    tables: Mapping[str, Sequence[Mapping[str, Any]]] | None = None,
    values: Mapping[str, Any] | None = None,
    errors: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """The result (strict, as written), written to `args.json` when it is set."""
    data = finite(result(args, benchmark, rows, tables=tables, values=values, errors=errors))
    if getattr(args, "json", None):  # atomically: the old file or the whole new one
        atomic_write_text(args.json, dumps(data) + "\n")
    return data


def schema_problem(data: Any, benchmark: str) -> str | None:
    """Why `data` is not `benchmark`'s result in this schema (None: it is). Every field is
    checked for its type; a field more or less is a problem too. What readers (run_all) call
    before they read a field."""
    if not isinstance(data, Mapping):
        return f"expected a JSON object, got {type(data).__name__}"
    if set(data) != set(FIELDS):
        lacking, unknown = sorted(set(FIELDS) - set(data)), sorted(set(data) - set(FIELDS))
        return f"not benchmarks/common.py's schema (lacking {lacking}, unknown {unknown})"
    if data["schema"] != SCHEMA:
        return f"schema {data['schema']!r}, expected {SCHEMA}"
    if data["benchmark"] != benchmark:
        return f"the JSON of benchmark {data['benchmark']!r}, expected {benchmark!r}"

    def is_rows(value: Any) -> bool:
        return isinstance(value, list) and all(isinstance(row, Mapping) for row in value)

    tables, errors = data["tables"], data["errors"]
    if not is_rows(data["rows"]):
        return "'rows' is not a list of objects"
    if not isinstance(tables, Mapping) or not all(map(is_rows, tables.values())):
        return "'tables' is not an object of lists of objects"
    if not isinstance(data["values"], Mapping):
        return "'values' is not an object"
    if not isinstance(errors, Mapping) or not all(isinstance(e, str) for e in errors.values()):
        return "'errors' is not an object of strings"
    return None


# =============================================================================== timing
def rounds(cases: Mapping[Key, Callable[[], Value]], repeat: int) -> dict[Key, list[Value]]:
    """Every case measured `repeat` times, round by round over all cases (round 1 of every
    case, then round 2, ...): a burst of load on a shared machine (they last seconds) then
    costs each case a round or two, not all of its rounds."""
    measured: dict[Key, list[Value]] = {key: [] for key in cases}
    for _ in range(repeat):
        for key, measure in cases.items():
            measured[key].append(measure())
    return measured


def best_rate(repeat: int, measure: Callable[[], float]) -> float:
    """The highest of `repeat` measured rates (the run least disturbed by other processes)."""
    return max(measure() for _ in range(repeat))


def best_seconds(repeat: int, run: Callable[[], Value]) -> tuple[float, Value]:
    """The shortest wall time of `repeat` calls of `run`, and what the last call returned."""
    fastest = math.inf
    outcome: Any = None
    for _ in range(repeat):
        started = time.perf_counter()
        outcome = run()
        fastest = min(fastest, time.perf_counter() - started)
    return fastest, outcome


# =============================================================================== Markdown
def markdown_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A Markdown table: the header, the rule, a line per row (cells as str, '|' escaped)."""

    def line(cells: Sequence[Any]) -> str:
        return "| " + " | ".join(str(cell).replace("|", "\\|") for cell in cells) + " |"

    return "\n".join([line(header), "|" + "---|" * len(header), *map(line, rows)])
