"""Run every benchmark, then write one Markdown report and one JSON file with the issues' targets.

    python benchmarks/run_all.py [--out results/bench] [--quick] [--only NAME ...] [--strict]

Each benchmark (bench_env, bench_vector, bench_ik, bench_policies, bench_scaling, bench_render)
runs as its own subprocess with `--json OUT/NAME.json`, so that the scripts stay independent and
one crash does not take the others down; its printed tables go to OUT/NAME.md and its stderr to
OUT/NAME.log. Then every target of issue 6 (and issue 19's frame time) is checked against those
JSON files (the checks are the `check_*` functions below, listed in `TARGET_CHECKS`) and
OUT/results.md (the targets table, then every benchmark's tables and plots) and
OUT/results.json (every benchmark's JSON and the targets) are written. The full run takes a few
minutes on a 2-core machine; --quick is a smoke run (well under a minute or two, numbers too
noisy to judge targets by).

A target is "met", "not met", or "missing" when the JSON it needs is absent or lacks a field
(the report says which). The exit status is 1 if a benchmark failed, or with --strict if any
target is not met; else 0.

mink (the IK comparison) comes from the `bench` extra: `pip install -e ".[bench]"`.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import json
import math
import os
import platform
import re
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

BENCH_DIR = Path(__file__).resolve().parent
REPO_ROOT = BENCH_DIR.parent

MET, NOT_MET, MISSING = "met", "not met", "missing"

#: An option and its values, e.g. ("--steps", "5000"); a value "OUT/x" becomes the out folder's x.
Option = tuple[str, ...]


@dataclass(frozen=True)
class Benchmark:
    name: str  # the JSON is OUT/<name>.json
    script: str  # in benchmarks/
    title: str
    options: tuple[Option, ...]  # full run
    quick_options: tuple[Option, ...]  # --quick
    plot: str | None = None  # a PNG the benchmark writes (OUT-relative), shown in the report


BENCHMARKS: tuple[Benchmark, ...] = (
    Benchmark(
        "env",
        "bench_env.py",
        "env.step overhead (target 1)",
        options=(("--steps", "1500"), ("--repeat", "10")),
        quick_options=(("--steps", "300"),),
    ),
    Benchmark(
        "vector",
        "bench_vector.py",
        "Native vector env (target 2)",
        options=(("--envs", "1", "4", "16"), ("--steps", "1000"), ("--plot", "OUT/vector.png")),
        quick_options=(("--envs", "1", "16"), ("--steps", "60"), ("--plot", "OUT/vector.png")),
        plot="vector.png",
    ),
    Benchmark(
        "ik",
        "bench_ik.py",
        "IK, with mink + daqp side by side (target 3)",
        options=(("--n", "1000"), ("--seed", "0"), ("--repeat", "3")),
        quick_options=(("--n", "100"), ("--seed", "0"), ("--repeat", "1")),
    ),
    Benchmark(
        "policies",
        "bench_policies.py",
        "Policy predict, single and batched (target 4)",
        # every policy on every env it is compared on (configs/compare.yaml), not reach alone
        options=(("--all-envs",), ("--repeat", "15")),
        quick_options=(("--steps", "64"), ("--all-envs",)),
    ),
    Benchmark(
        "scaling",
        "bench_scaling.py",
        "Scaling with N envs and threads (target 5)",
        options=(("--plot", "OUT/scaling.png"),),
        quick_options=(("--quick",), ("--plot", "OUT/scaling.png")),
        plot="scaling.png",
    ),
    Benchmark(
        "render",
        "bench_render.py",
        "Offscreen frame time, before and after issue 19, next to Reacher-v5",
        options=(("--rounds", "5"), ("--frames", "10")),
        quick_options=(("--rounds", "1"), ("--frames", "3")),
    ),
)


# =============================================================================== targets
@dataclass(frozen=True)
class TargetResult:
    target: str  # the target, in words
    measured: str
    threshold: str
    status: str  # MET, NOT_MET or MISSING
    source: str  # the benchmark whose JSON was read
    note: str = ""


class MissingDataError(Exception):
    """The JSON a check needs is absent, or lacks a field; the message says what."""


def _status(ok: bool) -> str:
    return MET if ok else NOT_MET


def _number(row: Mapping[str, Any], name: str, where: str) -> float:
    value = row.get(name)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MissingDataError(f"{where}: no finite '{name}' (keys: {sorted(row)})")
    return float(value)


def _rows(data: Any, where: str) -> list[Mapping[str, Any]]:
    """The result rows of a benchmark JSON: the list itself, or its "rows"."""
    rows = data.get("rows") if isinstance(data, Mapping) else data
    if not isinstance(rows, list) or not all(isinstance(r, Mapping) for r in rows):
        raise MissingDataError(f"{where}: expected a list of rows (or a 'rows' list)")
    return rows


def _pick(row: Mapping[str, Any], candidates: Sequence[str], fuzzy: Callable[[str], bool]) -> str:
    """The field of `row` that holds a value: a known name first, else the one fuzzy match."""
    for name in candidates:
        if name in row:
            return name
    matches = [key for key in row if fuzzy(key.lower())]
    if len(matches) == 1:
        return matches[0]
    raise MissingDataError(
        f"none of the fields {list(candidates)} (nor a single similar one: {matches}) in a row "
        f"with keys {sorted(row)}"
    )


def check_env_overhead(results: Mapping[str, Any]) -> list[TargetResult]:
    """Target 1: Python work per env.step beyond its mj_step calls <= 10 us (torque, every env)."""
    rows = _rows(_require(results, "env"), "env")
    torque = [r for r in rows if r.get("mode") == "torque"]
    if not torque:
        raise MissingDataError("env: no torque-mode rows")
    out = []
    for row in torque:
        overhead = _number(row, "overhead_us", "env")
        measured = f"{overhead:.1f} us"
        python = row.get("python_us")  # beside it: the Python alone (not the env's extra C)
        if isinstance(python, (int, float)) and math.isfinite(python):
            measured += f" (Python alone {python:.1f} us)"
        out.append(
            TargetResult(
                f"1. env.step overhead, {row.get('env', '?')} (torque)",
                measured,
                "<= 10 us",
                _status(overhead <= 10.0),
                "env",
            )
        )
    return out


def check_vector(results: Mapping[str, Any]) -> list[TargetResult]:
    """Target 2: native vector env at N = 16 >= 0.8 of the ceiling and >= 2.5x AsyncVectorEnv(2)."""
    rows = _rows(_require(results, "vector"), "vector")
    row = next((r for r in rows if r.get("num_envs") == 16), None)
    if row is None:
        raise MissingDataError("vector: no row with num_envs = 16")
    native = _number(row, "native", "vector")
    of_ceiling = native / _number(row, "ceiling", "vector")
    over_async = native / _number(row, "async2", "vector")
    sync = _number(row, "sync", "vector")  # SyncVectorEnv over the same envs, for the reading
    rate = f"{native:.0f} env steps/s"
    measured = (
        f"{of_ceiling:.3f} ({rate}, ceiling {row['ceiling']:.0f}); "
        f"{native / sync:.2f}x SyncVectorEnv ({sync:.0f})"
    )
    return [
        TargetResult(
            "2. vector env N=16 vs physics ceiling (mujoco.batch rollout, same threads)",
            measured,
            ">= 0.8",
            _status(of_ceiling >= 0.8),
            "vector",
        ),
        TargetResult(
            "2. vector env N=16 vs AsyncVectorEnv, 2 workers",
            f"{over_async:.3f}x ({rate}, async {row['async2']:.0f})",
            ">= 2.5x",
            _status(over_async >= 2.5),
            "vector",
        ),
    ]


def check_ik(results: Mapping[str, Any]) -> list[TargetResult]:
    """Target 3: position IK (success, median, p95, vs mink) and full-pose IK (success, median)."""
    data = _require(results, "ik")
    by_method = {r.get("method"): r for r in _rows(data, "ik")}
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
        ratios = data.get("ratios") if isinstance(data, Mapping) else None
        if not isinstance(ratios, Mapping) or "position IK" not in ratios:
            why = data.get("mink") if isinstance(data, Mapping) else None
            raise MissingDataError(f"ik: no mink ratio ({why or 'mink rows absent'})")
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


#: bench_policies' field names, the current ones first (the script is being rewritten).
SINGLE_FIELDS = ("single_us", "single_predict_us", "single_us_per_call")
BATCHED_FIELDS = ("batched_per_row_us", "batched_us_per_row", "batched_row_us")
RATIO_FIELDS = ("batched_over_single", "batched_per_single", "ratio")


def _is_single(key: str) -> bool:
    return "single" in key and "batch" not in key and "ratio" not in key


def _is_batched(key: str) -> bool:
    return "batch" in key and "row" in key and "ratio" not in key and "single" not in key


def _is_ratio(key: str) -> bool:
    return "ratio" in key or ("batch" in key and "single" in key)


def check_policies(results: Mapping[str, Any]) -> list[TargetResult]:
    """Target 4: every policy's predict <= 50 us, and batched per row cheaper than single."""
    rows = _rows(_require(results, "policies"), "policies")
    if not rows:
        raise MissingDataError("policies: no rows")
    singles: dict[str, float] = {}
    ratios: dict[str, float] = {}
    for row in rows:
        name = str(row.get("policy", "?"))
        if "env" in row:
            name = f"{name} ({row['env']})"
        # A policy measured in several envs or batch sizes: its worst row counts.
        single = _number(row, _pick(row, SINGLE_FIELDS, _is_single), "policies")
        try:
            ratio = _number(row, _pick(row, RATIO_FIELDS, _is_ratio), "policies")
        except MissingDataError:  # no ratio field: compute it from the batched time per row
            ratio = _number(row, _pick(row, BATCHED_FIELDS, _is_batched), "policies") / single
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
    if not isinstance(data, Mapping):
        raise MissingDataError("scaling: expected an object")
    for part in ("env_steps", "ik", "evaluation"):
        section = data.get(part)
        keys = ("batch_rows", "worker_rows") if part == "ik" else ("rows",)
        if not isinstance(section, Mapping) or not all(section.get(key) for key in keys):
            error = section.get("error") if isinstance(section, Mapping) else None
            raise MissingDataError(
                f"scaling: no '{part}' results" + (f" ({error})" if error else "")
            )
    plot = (data.get("args") or {}).get("plot")
    plotted = isinstance(plot, str) and Path(plot).is_file()
    env_rows = data["env_steps"]["rows"]
    first, last = env_rows[0], env_rows[-1]
    native = [_number(row, "native", "scaling env_steps") for row in (first, last)]
    measured = (
        f"native env steps/s from N={first['num_envs']} to N={last['num_envs']}: "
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
    rows = _rows(_require(results, "render"), "render")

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


def _require(results: Mapping[str, Any], name: str) -> Any:
    data = results.get(name)
    if data is None:
        raise MissingDataError(f"{name}: no JSON (the benchmark did not run or failed)")
    return data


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
            # Malformed JSON (another shape than the checks know): reported, not a crash.
            why = f"unexpected JSON shape: {type(error).__name__}: {error}"
            out.append(TargetResult(label, "-", "-", MISSING, source, why))
    return out


def targets_table(targets: Sequence[TargetResult]) -> str:
    lines = [
        "| target | measured | threshold | status | source | note |",
        "|---|---|---|---|---|---|",
    ]
    shown = {MET: "met", NOT_MET: "**not met**", MISSING: "*missing*"}
    for t in targets:
        note = t.note.replace("|", "\\|")
        lines.append(
            f"| {t.target} | {t.measured} | {t.threshold} | {shown[t.status]} | {t.source} "
            f"| {note} |"
        )
    return "\n".join(lines)


# =============================================================================== running
@dataclass
class Run:
    name: str
    command: list[str]
    returncode: int | None  # None: it timed out
    seconds: float
    dropped_options: list[str] = field(default_factory=list)
    stdout_file: str = ""
    stderr_file: str = ""


def supported_flags(script: Path) -> set[str]:
    """The --flags that `script --help` lists (the scripts change; an old flag is dropped)."""
    try:
        done = subprocess.run(
            [sys.executable, str(script), "--help"],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=REPO_ROOT,
            check=False,
        )
    except subprocess.TimeoutExpired:
        return set()
    return set(re.findall(r"--[a-z][a-z0-9-]*", done.stdout))


def command_for(bench: Benchmark, out: Path, quick: bool) -> tuple[list[str], list[str]]:
    """(the command line, the options dropped because the script no longer takes them)."""
    script = BENCH_DIR / bench.script
    flags = supported_flags(script)
    command = [sys.executable, str(script.relative_to(REPO_ROOT))]
    dropped = []
    for option in bench.quick_options if quick else bench.options:
        if flags and option[0] not in flags:
            dropped.append(option[0])
            continue
        command += [
            str(out / value.removeprefix("OUT/")) if value.startswith("OUT/") else value
            for value in option
        ]
    command += ["--json", str(out / f"{bench.name}.json")]
    return command, dropped


def run_benchmark(bench: Benchmark, out: Path, quick: bool, timeout: float) -> Run:
    command, dropped = command_for(bench, out, quick)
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
    return Run(
        bench.name, command, returncode, seconds, dropped, str(stdout_file), str(stderr_file)
    )


def load_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def machine() -> dict[str, Any]:
    def git(*args: str) -> str:
        try:
            done = subprocess.run(
                ["git", *args], capture_output=True, text=True, cwd=REPO_ROOT, check=False
            )
            return done.stdout.strip()
        except OSError:
            return ""

    versions = {}
    for module in ("mujoco", "gymnasium", "numpy", "mink"):
        try:
            versions[module] = __import__(module).__version__
        except (ImportError, AttributeError):
            versions[module] = None
    return {
        "cpu_count": os.cpu_count(),
        "load_average": list(os.getloadavg()),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "versions": versions,
        "git_commit": git("rev-parse", "--short", "HEAD"),
        "git_dirty": bool(git("status", "--porcelain", "--untracked-files=no")),
    }


def mink_status() -> str:
    missing = [m for m in ("mink", "daqp") if importlib.util.find_spec(m) is None]
    if missing:
        return (
            f"not installed ({', '.join(missing)}): the mink comparison is skipped; "
            'install with `.venv/bin/pip install -e ".[bench]"`'
        )
    return "installed (mink + daqp): compared side by side"


def write_report(
    out: Path,
    argv: Sequence[str],
    runs: Sequence[Run],
    results: Mapping[str, Any],
    targets: Sequence[TargetResult],
    info: Mapping[str, Any],
    quick: bool,
) -> None:
    counts = {s: sum(t.status == s for t in targets) for s in (MET, NOT_MET, MISSING)}
    lines = [
        "# Benchmark results",
        "",
        f"Command: `python benchmarks/run_all.py {' '.join(argv)}`".rstrip() + "  ",
        f"Date: {info['date']}; total {info['seconds']:.0f} s"
        + (" (--quick: a smoke run, too short to judge the targets by)" if quick else ""),
        "",
        f"Machine: {info['machine']['cpu_count']} CPUs, load average "
        f"{', '.join(f'{x:.2f}' for x in info['machine']['load_average'])} at the start; "
        f"Python {info['machine']['python']}, "
        + ", ".join(f"{k} {v}" for k, v in info["machine"]["versions"].items() if v)
        + f"; commit {info['machine']['git_commit']}"
        + (" with uncommitted changes" if info["machine"]["git_dirty"] else "")
        + ".  ",
        f"mink: {info['mink']}.",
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
        shown = " ".join("python" if c == sys.executable else c for c in run.command)
        lines += ["", f"## {bench.title}", "", f"`{shown}` ({run.seconds:.0f} s, {status})", ""]
        if run.dropped_options:
            lines += [f"Options the script no longer takes, left out: {run.dropped_options}", ""]
        stdout = Path(run.stdout_file).read_text().strip() if run.stdout_file else ""
        lines.append(stdout or "(no output)")
        if run.returncode != 0:
            tail = Path(run.stderr_file).read_text().strip().splitlines()[-15:]
            lines += ["", "stderr (last lines):", "", "```", *tail, "```"]
        if results.get(run.name) is None:
            lines += ["", f"No JSON from this benchmark ({run.name}.json missing or unreadable)."]
        if bench.plot and (out / bench.plot).is_file():
            lines += ["", f"![{bench.name}]({bench.plot})"]
    (out / "results.md").write_text("\n".join(lines) + "\n")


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
    args = parser.parse_args(argv)
    out: Path = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    timeout = args.timeout or (300.0 if args.quick else 900.0)
    info: dict[str, Any] = {
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "machine": machine(),
        "mink": mink_status(),
    }
    print(f"[run_all] mink: {info['mink']}", flush=True)

    started = time.perf_counter()
    selected = [b for b in BENCHMARKS if args.only is None or b.name in args.only]
    runs = [run_benchmark(b, out, args.quick, timeout) for b in selected]
    info["seconds"] = time.perf_counter() - started
    results = {run.name: load_json(out / f"{run.name}.json") for run in runs}
    targets = check_targets(results)
    if args.only:  # targets of benchmarks that were not asked for are not "missing"
        targets = [t for t in targets if t.source in args.only]

    write_report(out, argv, runs, results, targets, info, args.quick)
    report = {
        **info,
        "command": ["python", "benchmarks/run_all.py", *argv],
        "quick": args.quick,
        "runs": [asdict(run) for run in runs],
        "targets": [asdict(t) for t in targets],
        "benchmarks": results,
    }
    (out / "results.json").write_text(json.dumps(report, indent=2))
    print(targets_table(targets))
    print(f"[run_all] wrote {out / 'results.md'} and {out / 'results.json'}")
    failed = [run.name for run in runs if run.returncode != 0]
    if failed:
        print(f"[run_all] failed: {failed}", file=sys.stderr)
        return 1
    if args.strict and any(t.status != MET for t in targets):
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
