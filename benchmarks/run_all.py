"""Run every benchmark, then judge the issues' targets and write the reports and the docs page.

    python benchmarks/run_all.py [--out results/bench] [--quick] [--only NAME ...] [--strict]
        [--timeout S] [--docs docs/benchmarks.md] [--report-only]

Each benchmark (bench_env, bench_vector, bench_ik, bench_policies, bench_scaling, bench_render)
runs as its own subprocess with `--json OUT/NAME.json` (and `--plot OUT/NAME.png` where it draws
one), so that the scripts stay independent and one crash does not take the others down; its
printed tables go to OUT/NAME.md and its stderr to OUT/NAME.log. A full run passes each script
the options in `BENCHMARKS`; --quick passes `--quick` alone (each script's own smoke sizes, too
noisy to judge a target by). Every script takes the flags run_all passes (tests/
test_bench_runner.py parses them with the scripts' own parsers), so none is dropped.

Every JSON is read in the one schema of benchmarks/common.py and nothing else: a file of another
schema, benchmark or shape is refused, and the targets it would have judged are "missing" with
the reason. Then every target of issue 6 (and issue 19's frame time) is checked (the `check_*`
functions, listed in `TARGET_CHECKS`): "met", "not met", or "missing" when the JSON it needs is
absent or lacks a field (the report says which). Written to OUT:

- results.md: the targets table, then every benchmark's printed tables and plots;
- results.json: the run (date, machine, mink, seconds, command, quick, runs), the targets, and
  every benchmark's JSON under "benchmarks";
- benchmarks.md: the docs page (benchmarks/docs_page.py: the prose of
  benchmarks/docs_template.md around tables made from the JSON), also written to --docs PATH
  (`make bench` passes docs/benchmarks.md; refused with --quick or --only: the page is a full
  run's).

--report-only runs nothing: it rebuilds the three from OUT's results.json and NAME.json files
(after an edit of the checks or of the page's prose). The full run takes about 9 minutes on a
2-core machine. The exit status is 1 if a benchmark failed, or with --strict if any target is
not met; else 0.

mink (the IK comparison) comes from the `bench` extra: `pip install -e ".[bench]"`.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import json
import math
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import common
import docs_page

from baselines.outputs import check_output_arguments
from baselines.rundir import atomic_write_text

BENCH_DIR = Path(__file__).resolve().parent
REPO_ROOT = BENCH_DIR.parent

MET, NOT_MET, MISSING = "met", "not met", "missing"

#: An option and its values, e.g. ("--steps", "5000").
Option = tuple[str, ...]


@dataclass(frozen=True)
class Benchmark:
    name: str  # the JSON is OUT/<name>.json, its "benchmark" field the same
    script: str  # in benchmarks/
    title: str
    options: tuple[Option, ...]  # the full run's (--quick passes --quick instead)
    plot: str | None = None  # --plot OUT/<plot>, in both runs; shown in the report


BENCHMARKS: tuple[Benchmark, ...] = (
    Benchmark(
        "env",
        "bench_env.py",
        "env.step overhead (target 1)",
        options=(("--steps", "1500"), ("--repeat", "10")),
    ),
    Benchmark(
        "vector",
        "bench_vector.py",
        "Native vector env (target 2)",
        options=(("--envs", "1", "4", "16"), ("--steps", "1000")),
        plot="vector.png",
    ),
    Benchmark(
        "ik",
        "bench_ik.py",
        "IK, with mink + daqp side by side (target 3)",
        options=(("--n", "1000"), ("--seed", "0"), ("--repeat", "3")),
    ),
    Benchmark(
        "policies",
        "bench_policies.py",
        "Policy predict, single and batched (target 4)",
        # every policy on every env it is compared on (configs/compare.yaml), not reach alone
        options=(("--all-envs",), ("--repeat", "15")),
    ),
    Benchmark(
        "scaling",
        "bench_scaling.py",
        "Scaling with N envs and threads (target 5)",
        options=(),
        plot="scaling.png",
    ),
    Benchmark(
        "render",
        "bench_render.py",
        "Offscreen frame time, before and after issue 19, next to Reacher-v5",
        options=(("--rounds", "5"), ("--frames", "10")),
    ),
)


# =============================================================================== reading
class MissingDataError(Exception):
    """The JSON a check needs is absent, refused, or lacks a field; the message says what."""


def _require(results: Mapping[str, Any], name: str) -> Mapping[str, Any]:
    """Benchmark `name`'s result, checked against the schema."""
    data = results.get(name)
    if data is None:
        raise MissingDataError(
            f"{name}: no JSON (the benchmark did not run, failed, or wrote unreadable JSON)"
        )
    problem = common.schema_problem(data, name)
    if problem:
        raise MissingDataError(f"{name}: JSON refused: {problem}")
    return data


def _table(data: Mapping[str, Any], name: str, table: str) -> list[Mapping[str, Any]]:
    if table not in data["tables"]:
        raise MissingDataError(f"{name}: no table {table!r} (tables: {sorted(data['tables'])})")
    return data["tables"][table]


def _number(row: Mapping[str, Any], field: str, where: str) -> float:
    value = row.get(field)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MissingDataError(f"{where}: no finite '{field}' (keys: {sorted(row)})")
    return float(value)


# =============================================================================== targets
@dataclass(frozen=True)
class TargetResult:
    target: str  # the target, in words
    measured: str
    threshold: str
    status: str  # MET, NOT_MET or MISSING
    source: str  # the benchmark whose JSON was read
    note: str = ""


def _status(ok: bool) -> str:
    return MET if ok else NOT_MET


def check_env_overhead(results: Mapping[str, Any]) -> list[TargetResult]:
    """Target 1: Python work per env.step beyond its mj_step calls <= 10 us (torque, every env)."""
    torque = [r for r in _require(results, "env")["rows"] if r.get("mode") == "torque"]
    if not torque:
        raise MissingDataError("env: no torque-mode rows")
    out = []
    for row in torque:
        overhead = _number(row, "overhead_us", "env")
        python = _number(row, "python_us", "env")  # beside it: the Python alone (no extra C)
        out.append(
            TargetResult(
                f"1. env.step overhead, {row.get('env', '?')} (torque)",
                f"{overhead:.1f} us (Python alone {python:.1f} us)",
                "<= 10 us",
                _status(overhead <= 10.0),
                "env",
            )
        )
    return out


def check_vector(results: Mapping[str, Any]) -> list[TargetResult]:
    """Target 2: native vector env at N = 16 >= 0.8 of the ceiling and >= 2.5x AsyncVectorEnv(2)
    (the first row of 16 arms: reach's)."""
    rows = _require(results, "vector")["rows"]
    row = next((r for r in rows if r.get("num_envs") == 16), None)
    if row is None:
        raise MissingDataError("vector: no row with num_envs = 16")
    native = _number(row, "native", "vector")
    ceiling = _number(row, "ceiling", "vector")
    async2 = _number(row, "async2", "vector")
    sync = _number(row, "sync", "vector")  # SyncVectorEnv over the same envs, for the reading
    of_ceiling, over_async = native / ceiling, native / async2
    rate = f"{native:.0f} env steps/s"
    return [
        TargetResult(
            "2. vector env N=16 vs physics ceiling (mujoco.batch rollout, same threads)",
            f"{of_ceiling:.3f} ({rate}, ceiling {ceiling:.0f}); "
            f"{native / sync:.2f}x SyncVectorEnv ({sync:.0f})",
            ">= 0.8",
            _status(of_ceiling >= 0.8),
            "vector",
        ),
        TargetResult(
            "2. vector env N=16 vs AsyncVectorEnv, 2 workers",
            f"{over_async:.3f}x ({rate}, async {async2:.0f})",
            ">= 2.5x",
            _status(over_async >= 2.5),
            "vector",
        ),
    ]


def check_ik(results: Mapping[str, Any]) -> list[TargetResult]:
    """Target 3: position IK (success, median, p95, vs mink) and full-pose IK (success, median)."""
    data = _require(results, "ik")
    by_method = {r.get("method"): r for r in data["rows"]}
    out: list[TargetResult] = []

    def method(name: str) -> Mapping[str, Any]:
        if name not in by_method:
            raise MissingDataError(f"ik: no '{name}' row (methods: {sorted(map(str, by_method))})")
        return by_method[name]

    def add(target: str, measure: Callable[[], tuple[str, bool]], threshold: str) -> None:
        # Each target on its own: a field missing for one leaves the others checked.
        try:
            measured, ok = measure()
            out.append(TargetResult(target, measured, threshold, _status(ok), "ik"))
        except MissingDataError as error:
            out.append(TargetResult(target, "-", threshold, MISSING, "ik", str(error)))

    def success(name: str, need_limits: bool) -> tuple[str, bool]:
        row = method(name)
        rate = _number(row, "success", f"ik '{name}'")
        within = row.get("within_limits")
        if not isinstance(within, bool):
            raise MissingDataError(f"ik '{name}': no boolean 'within_limits'")
        limits = "all within limits" if within else "NOT all within limits"
        ok = rate >= 0.999 and (within or not need_limits)
        return f"{100 * rate:.1f} %, {limits}", ok

    def median(name: str, bound: float) -> tuple[str, bool]:
        value = _number(method(name), "median_ms", f"ik '{name}'")
        return f"{value:.3f} ms", value <= bound

    def p95(name: str, bound: float) -> tuple[str, bool]:
        value = _number(method(name), "p95_ms", f"ik '{name}'")
        return f"{value:.3f} ms", value <= bound

    def versus_mink() -> tuple[str, bool]:
        ratios = data["values"].get("ratios")
        if not isinstance(ratios, Mapping) or "position IK" not in ratios:
            why = data["values"].get("mink")
            raise MissingDataError(f"ik: no mink ratio (mink: {why or 'no status'})")
        ratio = _number(ratios, "position IK", "ik ratios")
        return f"{ratio:.2f}x (mink median / ours)", ratio >= 5.0

    add(
        "3. position IK (1e-4 m) success, every solution within limits",
        lambda: success("position IK", need_limits=True),
        ">= 99.9 %, all within limits",
    )
    add("3. position IK median per solve", lambda: median("position IK", 0.1), "<= 0.1 ms")
    add("3. position IK vs mink + daqp (median)", versus_mink, ">= 5x faster")
    add("3. position IK p95 per solve", lambda: p95("position IK", 0.5), "<= 0.5 ms")
    add(
        "3. full-pose IK (1e-5 m, 1e-4 rad) success",
        lambda: success("full-pose IK", need_limits=False),
        ">= 99.9 %",
    )
    add("3. full-pose IK median per solve", lambda: median("full-pose IK", 0.3), "<= 0.3 ms")
    return out


def check_policies(results: Mapping[str, Any]) -> list[TargetResult]:
    """Target 4: every policy's predict <= 50 us, and batched per row cheaper than single."""
    rows = _require(results, "policies")["rows"]
    if not rows:
        raise MissingDataError("policies: no rows")
    singles: dict[str, float] = {}
    ratios: dict[str, float] = {}
    for row in rows:
        name = f"{row.get('policy', '?')} ({row.get('env', '?')})"
        # A policy measured in several envs' variants (kwargs): its worst row counts.
        single = _number(row, "single_us", "policies")
        ratio = _number(row, "batched_over_single", "policies")
        singles[name] = max(single, singles.get(name, -math.inf))
        ratios[name] = max(ratio, ratios.get(name, -math.inf))

    slowest = max(singles, key=singles.__getitem__)
    over = sorted(name for name, value in singles.items() if value > 50.0)
    worst = max(ratios, key=ratios.__getitem__)
    not_cheaper = sorted(name for name, value in ratios.items() if value >= 1.0)
    count = len(singles)
    return [
        TargetResult(
            "4. every classical policy's predict (single call, per env per step)",
            f"max {singles[slowest]:.1f} us ({slowest}); {len(over)} of {count} over",
            "<= 50 us",
            _status(not over),
            "policies",
            f"over: {', '.join(over)}" if over else "",
        ),
        TargetResult(
            "4. batched predict per row vs single predict, every policy",
            f"worst {ratios[worst]:.3f} ({worst}); {len(not_cheaper)} of {count} not cheaper",
            "< 1.00",
            _status(not not_cheaper),
            "policies",
            f"not cheaper: {', '.join(not_cheaper)}" if not_cheaper else "",
        ),
    ]


def check_scaling(results: Mapping[str, Any]) -> list[TargetResult]:
    """Target 5: env steps/s, IK solves/s and evaluation episodes/s over N and threads: a table
    and a PNG plot."""
    data = _require(results, "scaling")
    parts = {  # the part of the run (its name in "errors") -> its rows
        "env_steps": [data["rows"]],
        "ik": [_table(data, "scaling", "ik_batch"), _table(data, "scaling", "ik_workers")],
        "evaluation": [_table(data, "scaling", "evaluation")],
    }
    for part, tables in parts.items():
        if not all(tables):
            error = data["errors"].get(part)
            raise MissingDataError(
                f"scaling: no '{part}' results" + (f" ({error})" if error else "")
            )
    plot = data["values"].get("plot")
    plotted = isinstance(plot, str) and Path(plot).is_file()
    first, last = data["rows"][0], data["rows"][-1]
    native = [_number(row, "native", "scaling rows") for row in (first, last)]
    measured = (
        f"native env steps/s from N={first.get('num_envs')} to N={last.get('num_envs')}: "
        f"{native[0]:.0f} -> {native[1]:.0f}; {'plot written' if plotted else 'NO plot'}"
    )
    return [
        TargetResult(
            "5. scaling over N envs and threads: table and PNG plot",
            measured,
            "env steps/s, IK solves/s, episodes/s; table + plot",
            _status(plotted),
            "scaling",
        )
    ]


def check_render(results: Mapping[str, Any]) -> list[TargetResult]:
    """Issue 19: every env's 480x480 rgb_array frame >= 4x faster than with the scene's render
    settings before the issue (measured in the same run), Reacher-v5's frame beside it."""
    rows = _require(results, "render")["rows"]

    def at_480(row: Mapping[str, Any]) -> bool:
        return row.get("case") == "scene" and row.get("width") == 480 and row.get("height") == 480

    scene = [r for r in rows if at_480(r)]
    reacher = next((r for r in scene if r.get("env") == "Reacher-v5"), None)
    ours = [r for r in scene if r.get("env") != "Reacher-v5"]
    if not ours:
        raise MissingDataError("render: no 480x480 'scene' rows of our envs")
    reference = (
        f", Reacher-v5 {_number(reacher, 'ms_per_frame', 'render'):.1f} ms" if reacher else ""
    )
    out = []
    for row in ours:
        ms = _number(row, "ms_per_frame", "render")
        speedup = _number(row, "speedup", "render")
        out.append(
            TargetResult(
                f"19. offscreen 480x480 frame, {row.get('env', '?')}, vs the settings before",
                f"{speedup:.1f}x ({ms:.1f} ms, before {ms * speedup:.1f} ms{reference})",
                ">= 4x faster",
                _status(speedup >= 4.0),
                "render",
            )
        )
    return out


#: Every target check, in the issue's order: (what it covers, its benchmark, the function).
TARGET_CHECKS: tuple[tuple[str, str, Callable[[Mapping[str, Any]], list[TargetResult]]], ...] = (
    ("1. env.step overhead <= 10 us (torque, every env)", "env", check_env_overhead),
    ("2. vector env N=16: >= 0.8 ceiling, >= 2.5x async(2)", "vector", check_vector),
    ("3. IK success, median, p95, vs mink", "ik", check_ik),
    ("4. policy predict <= 50 us, batched per row < single", "policies", check_policies),
    ("5. scaling table and plot", "scaling", check_scaling),
    ("19. offscreen 480x480 frame >= 4x faster than before", "render", check_render),
)


def check_targets(results: Mapping[str, Any]) -> list[TargetResult]:
    """Every target's result; a check whose data is missing yields one MISSING row saying why."""
    out: list[TargetResult] = []
    for label, source, check in TARGET_CHECKS:
        try:
            out.extend(check(results))
        except MissingDataError as error:
            out.append(TargetResult(label, "-", "-", MISSING, source, str(error)))
        except (KeyError, TypeError, ValueError, IndexError, ZeroDivisionError) as error:
            # A value of another type inside the schema's rows: reported, not a crash.
            why = f"unexpected JSON content: {type(error).__name__}: {error}"
            out.append(TargetResult(label, "-", "-", MISSING, source, why))
    return out


def targets_table(targets: Sequence[TargetResult]) -> str:
    shown = {MET: "met", NOT_MET: "**not met**", MISSING: "*missing*"}
    return common.markdown_table(
        ("target", "measured", "threshold", "status", "source", "note"),
        [(t.target, t.measured, t.threshold, shown[t.status], t.source, t.note) for t in targets],
    )


# =============================================================================== running
@dataclass
class Run:
    name: str
    command: list[str]
    returncode: int | None  # None: it timed out
    seconds: float
    stdout_file: str = ""
    stderr_file: str = ""


def command_for(bench: Benchmark, out: Path, quick: bool) -> list[str]:
    """The command line of `bench`: its full run's options or --quick, its plot, its JSON."""
    command = [sys.executable, str(Path("benchmarks") / bench.script)]
    command += ["--quick"] if quick else [value for option in bench.options for value in option]
    if bench.plot:
        command += ["--plot", str(out / bench.plot)]
    return [*command, "--json", str(out / f"{bench.name}.json")]


def run_benchmark(bench: Benchmark, out: Path, quick: bool, timeout: float) -> Run:
    command = command_for(bench, out, quick)
    stdout_file, stderr_file = out / f"{bench.name}.md", out / f"{bench.name}.log"
    (out / f"{bench.name}.json").unlink(missing_ok=True)  # never report a stale result
    print(f"[run_all] {' '.join(command)}", flush=True)
    started = time.perf_counter()
    with stdout_file.open("w") as stdout, stderr_file.open("w") as stderr:
        try:
            returncode: int | None = subprocess.run(
                command, stdout=stdout, stderr=stderr, cwd=REPO_ROOT, timeout=timeout, check=False
            ).returncode
        except subprocess.TimeoutExpired:
            returncode = None
    seconds = time.perf_counter() - started
    status = "timed out" if returncode is None else f"exit {returncode}"
    print(f"[run_all] {bench.name}: {status} after {seconds:.0f} s", flush=True)
    return Run(bench.name, command, returncode, seconds, str(stdout_file), str(stderr_file))


def load_json(path: Path) -> Any:
    """The strict JSON in `path` (NaN and infinities refused), or None if absent or unreadable."""

    def refuse(constant: str) -> None:
        raise ValueError(f"non-standard JSON constant {constant}")

    try:
        return json.loads(path.read_text(), parse_constant=refuse)
    except (OSError, ValueError):
        return None


def mink_status() -> str:
    missing = [m for m in ("mink", "daqp") if importlib.util.find_spec(m) is None]
    if missing:
        return (
            f"not installed ({', '.join(missing)}): the mink comparison is skipped; "
            'install with `.venv/bin/pip install -e ".[bench]"`'
        )
    return "installed (mink + daqp): compared side by side"


# =============================================================================== reports
def write_report(
    out: Path,
    runs: Sequence[Run],
    results: Mapping[str, Any],
    targets: Sequence[TargetResult],
    info: Mapping[str, Any],
) -> None:
    """OUT/results.md: the run, the targets, every benchmark's printed tables and plots."""
    counts = {s: sum(t.status == s for t in targets) for s in (MET, NOT_MET, MISSING)}
    lines = [
        "# Benchmark results",
        "",
        f"Command: `{docs_page.shown_command(info['command'])}`  ",
        docs_page.run_sentence(info),
        "",
        docs_page.machine_sentence(info),
        docs_page.load_sentence(info, results),
        "",
        "## Targets (issue 6; 19: the frame time)",
        "",
        f"{counts[MET]} met, {counts[NOT_MET]} not met, {counts[MISSING]} missing.",
        "",
        targets_table(targets),
    ]
    titles = {b.name: b for b in BENCHMARKS}
    for run in runs:
        bench = titles[run.name]
        status = "timed out" if run.returncode is None else f"exit status {run.returncode}"
        shown = docs_page.shown_command(run.command)
        lines += ["", f"## {bench.title}", "", f"`{shown}` ({run.seconds:.0f} s, {status})", ""]
        stdout = Path(run.stdout_file)
        lines.append((stdout.read_text().strip() if stdout.is_file() else "") or "(no output)")
        stderr = Path(run.stderr_file)
        if run.returncode != 0 and stderr.is_file():
            tail = stderr.read_text().strip().splitlines()[-15:]
            lines += ["", "stderr (last lines):", "", "```", *tail, "```"]
        data = results.get(run.name)
        problem = "missing or unreadable" if data is None else common.schema_problem(data, run.name)
        if problem:
            lines += ["", f"No usable JSON from this benchmark ({run.name}.json: {problem})."]
        if bench.plot and (out / bench.plot).is_file():
            lines += ["", f"![{bench.name}]({bench.plot})"]
    atomic_write_text(out / "results.md", "\n".join(lines) + "\n")


def write_reports(
    out: Path,
    runs: Sequence[Run],
    results: Mapping[str, Any],
    info: Mapping[str, Any],
    only: Sequence[str] | None,
    docs: Path | None,
) -> list[TargetResult]:
    """Check the targets and write results.md, results.json, benchmarks.md (and `docs`)."""
    targets = check_targets(results)
    if only:  # targets of benchmarks that were not asked for are not "missing"
        targets = [t for t in targets if t.source in only]
    write_report(out, runs, results, targets, info)
    report = {
        **info,
        "runs": [asdict(run) for run in runs],
        "targets": [asdict(t) for t in targets],
        "benchmarks": results,
    }
    atomic_write_text(out / "results.json", common.dumps(report) + "\n")
    page = docs_page.render(info, targets, results, targets_table(targets))
    written = [out / "results.md", out / "results.json", out / "benchmarks.md"]
    atomic_write_text(out / "benchmarks.md", page)
    if docs is not None:
        docs.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(docs, page)
        written.append(docs)
    print(targets_table(targets))
    print(f"[run_all] wrote {', '.join(map(str, written))}")
    return targets


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=REPO_ROOT / "results" / "bench")
    parser.add_argument("--quick", action="store_true", help="short runs: a smoke test")
    parser.add_argument(
        "--only", nargs="+", choices=[b.name for b in BENCHMARKS], help="run only these"
    )
    parser.add_argument("--strict", action="store_true", help="exit 1 if a target is not met")
    parser.add_argument("--timeout", type=float, default=None, help="seconds per benchmark")
    parser.add_argument("--docs", type=Path, default=None, help="write the docs page here too")
    parser.add_argument(
        "--report-only", action="store_true", help="run nothing: rebuild the reports from OUT"
    )
    args = parser.parse_args(argv)
    # Before any benchmark runs: an --out or --docs found unusable afterwards loses the runs.
    check_output_arguments(parser, folders={"--out": args.out}, files={"--docs": args.docs})
    out: Path = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    if args.docs is not None and (args.quick or args.only):
        parser.error("--docs writes the docs page of a full run: not with --quick or --only")

    if args.report_only:
        previous = load_json(out / "results.json")
        if not isinstance(previous, Mapping):
            parser.error(f"--report-only: no readable {out / 'results.json'} (run first)")
        if args.docs is not None and (previous.get("quick") or previous.get("only")):
            parser.error("--docs: the run in OUT was a --quick or --only run")
        info = {key: previous[key] for key in docs_page.INFO_FIELDS}
        runs = [Run(**run) for run in previous["runs"]]
        only = previous.get("only")
    else:
        info = {
            "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
            "machine": common.machine(),
            "mink": mink_status(),
            "seconds": 0.0,
            "command": ["python", "benchmarks/run_all.py", *argv],
            "quick": args.quick,
            "only": args.only,
        }
        print(f"[run_all] mink: {info['mink']}", flush=True)
        timeout = args.timeout or (300.0 if args.quick else 900.0)
        started = time.perf_counter()
        selected = [b for b in BENCHMARKS if args.only is None or b.name in args.only]
        runs = [run_benchmark(b, out, args.quick, timeout) for b in selected]
        info["seconds"] = time.perf_counter() - started
        only = args.only
    results = {run.name: load_json(out / f"{run.name}.json") for run in runs}
    targets = write_reports(out, runs, results, info, only, args.docs)

    failed = [run.name for run in runs if run.returncode != 0]
    if failed:
        print(f"[run_all] failed: {failed}", file=sys.stderr)
        return 1
    if args.strict and any(t.status != MET for t in targets):
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
