"""benchmarks/run_all.py reading benchmarks/common.py's one JSON schema: the target checks on
small synthetic results, the refusal of anything else, the flags it passes (parsed by the
scripts' own parsers), the strict JSON, the docs page, and one run of a stand-in benchmark
(no timing)."""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
from pathlib import Path
from typing import Any

import pytest

# benchmarks/ is a folder of scripts, not a package: import them as they import each other.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import common
import docs_page
import run_all
from run_all import MET, MISSING, NOT_MET, check_targets

BENCH_DIR = Path(run_all.__file__).parent
MACHINE = common.machine()  # once: every synthetic result gets the same


def result(
    name: str,
    rows: list[dict[str, Any]],
    *,
    tables: dict[str, list[dict[str, Any]]] | None = None,
    values: dict[str, Any] | None = None,
    errors: dict[str, str] | None = None,
) -> dict[str, Any]:
    """A result as common.write_result writes it (strict JSON values)."""
    data = common.result(
        argparse.Namespace(), name, rows, tables=tables, values=values, errors=errors
    )
    return common.finite({**data, "machine": MACHINE})


def env_result(overhead_us: float) -> dict[str, Any]:
    return result(
        "env",
        [
            {"env": "ArmReach-v0", "mode": "torque", "overhead_us": overhead_us, "python_us": 8.0},
            {"env": "ArmReach-v0", "mode": "ee_delta", "overhead_us": 500.0, "python_us": 1.0},
            {"env": "ArmTrack-v0", "mode": "torque", "overhead_us": 4.0, "python_us": 3.0},
        ],
    )


def vector_rows(native_16: float) -> list[dict[str, Any]]:
    return [
        {"num_envs": 1, "ceiling": 10000.0, "native": 1.0, "sync": 1.0, "async2": 3000.0},
        {"num_envs": 16, "ceiling": 10000.0, "native": native_16, "sync": 1.0, "async2": 3000.0},
    ]


def vector_result(native_16: float) -> dict[str, Any]:
    return result("vector", vector_rows(native_16), tables={"parts": []}, values={"sensor": None})


def ik_result(median_ms: float, mink_ratio: float | None, within: bool = True) -> dict[str, Any]:
    def row(method: str, median: float) -> dict[str, Any]:
        return {
            "method": method,
            "success": 1.0,
            "within_limits": within,
            "median_ms": median,
            "p95_ms": 0.2,
        }

    if mink_ratio is None:
        values = {"ratios": {}, "mink": "skipped: mink is not installed"}
    else:
        values = {"ratios": {"position IK": mink_ratio, "full-pose IK": 4.0}, "mink": "compared"}
    return result("ik", [row("position IK", median_ms), row("full-pose IK", 0.2)], values=values)


def policy_result(single: float, batched: float) -> dict[str, Any]:
    def row(policy: str, single: float, batched: float) -> dict[str, Any]:
        return {
            "policy": policy,
            "env": "ArmReach-v0",
            "single_us": single,
            "batched_per_row_us": batched,
            "batched_over_single": batched / single,
        }

    return result("policies", [row("ik", 20.0, 10.0), row("osc", single, batched)])


def scaling_result(plot: str | None) -> dict[str, Any]:
    return result(
        "scaling",
        [
            {"num_envs": 1, "ceiling": {"1": 2.0}, "native": 1.0},
            {"num_envs": 32, "ceiling": {"1": 4.0}, "native": 3.0},
        ],
        tables={
            "ik_batch": [{"batch_size": 1, "calls": 5, "solves_per_s": 1e4, "success": 1.0}],
            "ik_workers": [{"kind": "threads", "workers": 1, "solves_per_s": 1e4}],
            "evaluation": [
                {"policy": "ik", "loop": "x", "num_envs": 1, "episodes": 1, "episodes_per_s": 9.0}
            ],
        },
        values={"env_id": "ArmReach-v0", "threads": [1], "plot": plot},
    )


def render_rows(speedup: float) -> list[dict[str, Any]]:
    def row(env: str, case: str, size: tuple[int, int], ms: float, **extra: Any) -> dict:
        return {
            "env": env,
            "case": case,
            "width": size[0],
            "height": size[1],
            "ms_per_frame": ms,
            **extra,
        }

    return [
        row("ArmReach-v0", "scene", (480, 480), 20.0, speedup=speedup),
        row("ArmReach-v0", "clip", (480, 480), 40.0, speedup=2.0),  # not a target
        row("ArmReach-v0", "before", (480, 480), 20.0 * speedup),
        row("ArmReach-v0", "scene", (320, 240), 10.0, speedup=1.0),  # not a target
        row("ArmTrack-v0", "scene", (480, 480), 18.0, speedup=8.0),
        row("Reacher-v5", "scene", (480, 480), 16.0),
    ]


def render_result(speedup: float) -> dict[str, Any]:
    return result("render", render_rows(speedup))


def statuses(results: dict[str, Any], source: str) -> dict[str, str]:
    return {t.target: t.status for t in check_targets(results) if t.source == source}


def of(results: dict[str, Any], source: str) -> list[run_all.TargetResult]:
    return [t for t in check_targets(results) if t.source == source]


# =============================================================================== the checks
def test_env_overhead_checks_every_torque_env_only():
    got = statuses({"env": env_result(overhead_us=9.5)}, "env")
    assert got == {
        "1. env.step overhead, ArmReach-v0 (torque)": MET,
        "1. env.step overhead, ArmTrack-v0 (torque)": MET,
    }
    got = statuses({"env": env_result(overhead_us=10.5)}, "env")
    assert got["1. env.step overhead, ArmReach-v0 (torque)"] == NOT_MET
    assert got["1. env.step overhead, ArmTrack-v0 (torque)"] == MET
    (reach, _) = of({"env": env_result(9.5)}, "env")
    assert reach.measured == "9.5 us (Python alone 8.0 us)"


def test_vector_ratios_at_16_envs():
    met = statuses({"vector": vector_result(native_16=8000.0)}, "vector")
    assert list(met.values()) == [MET, MET]  # 0.8 of the ceiling, 2.67x async
    slow = statuses({"vector": vector_result(native_16=7000.0)}, "vector")
    assert list(slow.values()) == [NOT_MET, NOT_MET]  # 0.7, 2.33x


def test_vector_reads_one_schema():
    # The native env's rate is "native", SyncVectorEnv's "sync": both in what the target says.
    (target, _) = of({"vector": vector_result(8000.0)}, "vector")
    assert "8000 env steps/s" in target.measured and "SyncVectorEnv (1)" in target.measured
    # Rows of another shape (the native rate per thread count, no sync) are missing, not guessed.
    old = [
        {"num_envs": 16, "ceiling": 1e4, "native_1_thread": 8e3, "native_2_threads": 9e3},
        {"num_envs": 16, "ceiling": 1e4, "native": 8e3, "async2": 3e3},
    ]
    for row in old:
        targets = of({"vector": result("vector", [row])}, "vector")
        assert [t.status for t in targets] == [MISSING], row
        assert "native" in targets[0].note or "sync" in targets[0].note
    # bench_vector's JSON before the schema ({"rows", "parts", "sensor"}): refused, not read.
    before = {"rows": vector_rows(8000.0), "parts": [], "sensor": None}
    (target,) = of({"vector": before}, "vector")
    assert target.status == MISSING and "schema" in target.note


def test_vector_reads_bench_vectors_rows_of_every_env():
    """bench_vector's rows come per env (reach's first); the target reads the first row of 16
    arms, reach's."""
    rows = [
        {"env": name, **row}
        for name, native_16 in (("reach", 8000.0), ("impedance", 5000.0))
        for row in vector_rows(native_16)
    ]
    results = {"vector": result("vector", rows, tables={"parts": []})}
    assert list(statuses(results, "vector").values()) == [MET, MET]
    results["vector"]["rows"].sort(key=lambda row: row["env"] != "impedance")  # impedance's first
    assert list(statuses(results, "vector").values()) == [NOT_MET, NOT_MET]


def test_ik_targets_met_and_not_met():
    assert set(statuses({"ik": ik_result(0.05, mink_ratio=6.0)}, "ik").values()) == {MET}
    got = statuses({"ik": ik_result(0.15, mink_ratio=3.0, within=False)}, "ik")
    assert got["3. position IK median per solve"] == NOT_MET
    assert got["3. position IK vs mink + daqp (median)"] == NOT_MET
    assert got["3. position IK (1e-4 m) success, every solution within limits"] == NOT_MET
    # The full-pose target asks for success only; its median (0.2 ms) is within 0.3 ms.
    assert got["3. full-pose IK (1e-5 m, 1e-4 rad) success"] == MET
    assert got["3. full-pose IK median per solve"] == MET


def test_ik_without_mink_is_missing_not_failed():
    by_name = {t.target: t for t in of({"ik": ik_result(0.05, None)}, "ik")}
    versus = by_name["3. position IK vs mink + daqp (median)"]
    assert versus.status == MISSING
    assert "mink is not installed" in versus.note
    assert all(t.status == MET for t in by_name.values() if t is not versus)


def test_policy_targets():
    assert set(statuses({"policies": policy_result(40.0, 30.0)}, "policies").values()) == {MET}
    targets = of({"policies": policy_result(60.0, 70.0)}, "policies")
    assert [t.status for t in targets] == [NOT_MET, NOT_MET]
    assert "osc" in targets[0].note and "osc" in targets[1].note
    assert "ik" not in targets[0].note


def test_policy_fields_have_one_spelling():
    # The fields are read by their one name: a row with other spellings (bench_policies' older
    # names) is MISSING, the note naming the field that is not there; no field is guessed.
    renamed = [{"policy": "ik", "single_predict_us": 20.0, "batched_over_single": 0.5}]
    (target,) = of({"policies": result("policies", renamed)}, "policies")
    assert target.status == MISSING and "'single_us'" in target.note
    no_ratio = [{"policy": "ik", "single_us": 20.0, "batched_us_per_row": 25.0}]
    (target,) = of({"policies": result("policies", no_ratio)}, "policies")
    assert target.status == MISSING and "'batched_over_single'" in target.note
    assert "batched_us_per_row" in target.note  # the keys the row has, to see the drift by


def test_scaling_needs_its_plot(tmp_path: Path):
    png = tmp_path / "scaling.png"
    png.write_bytes(b"\x89PNG")
    assert statuses({"scaling": scaling_result(str(png))}, "scaling") == {
        "5. scaling over N envs and threads: table and PNG plot": MET
    }
    absent = statuses({"scaling": scaling_result(str(tmp_path / "none.png"))}, "scaling")
    assert list(absent.values()) == [NOT_MET]
    assert list(statuses({"scaling": scaling_result(None)}, "scaling").values()) == [NOT_MET]
    (target,) = of({"scaling": scaling_result(str(png))}, "scaling")
    assert "from N=1 to N=32: 1 -> 3" in target.measured
    # The native rate per thread count (a dict) is not the schema: missing, not a crash.
    per_thread = scaling_result(str(png))
    for row in per_thread["rows"]:
        row["native"] = {"default": row["native"]}
    assert list(statuses({"scaling": per_thread}, "scaling").values()) == [MISSING]
    # A part that raised: its rows empty, its error in "errors", which the note quotes.
    broken = scaling_result(str(png))
    broken["tables"]["evaluation"] = []
    broken["errors"] = {"evaluation": "TypeError: no such policy"}
    (target,) = of({"scaling": broken}, "scaling")
    assert target.status == MISSING
    assert "evaluation" in target.note and "no such policy" in target.note
    no_table = scaling_result(str(png))
    del no_table["tables"]["ik_workers"]
    (target,) = of({"scaling": no_table}, "scaling")
    assert target.status == MISSING and "ik_workers" in target.note


def test_render_target_is_every_env_at_480_against_before():
    targets = of({"render": render_result(10.0)}, "render")
    assert [t.status for t in targets] == [MET, MET]  # reach and track; clip, 320x240: not
    assert "ArmReach-v0" in targets[0].target and "ArmTrack-v0" in targets[1].target
    assert "10.0x" in targets[0].measured and "before 200.0 ms" in targets[0].measured
    assert "Reacher-v5 16.0 ms" in targets[0].measured
    slow = statuses({"render": render_result(3.9)}, "render")
    assert sorted(slow.values()) == sorted([NOT_MET, MET])
    no_speedup = [{k: v for k, v in r.items() if k != "speedup"} for r in render_rows(5.0)]
    assert set(statuses({"render": result("render", no_speedup)}, "render").values()) == {MISSING}


SOURCES = ["env", "vector", "ik", "policies", "scaling", "render"]


@pytest.mark.parametrize("source", SOURCES)
def test_absent_refused_or_malformed_json_is_missing(source: str):
    other = "env" if source != "env" else "vector"
    good = result(source, [{"num_envs": "sixteen"}])
    cases = {
        "absent": None,
        "another shape": {"unexpected": 1},
        "a bare list": [{"num_envs": 16}],
        "another benchmark's": result(other, []),
        "another schema": {**good, "schema": 2},
        "a field more": {**good, "extra": 1},
        "rows not objects": {**good, "rows": [1, 2]},
        "malformed rows": good,
    }
    for case, data in cases.items():
        targets = of({source: data}, source)
        assert targets, (source, case)
        assert all(t.status == MISSING for t in targets), (source, case, targets)
        assert all(t.note for t in targets), (source, case)
    (target, *_) = of({source: {**good, "schema": 2}}, source)
    assert "schema 2, expected 1" in target.note
    (target, *_) = of({source: result(other, [])}, source)
    assert f"benchmark '{other}'" in target.note


def test_every_benchmark_has_a_check_and_a_table():
    names = {bench.name for bench in run_all.BENCHMARKS}
    assert {source for _, source, _ in run_all.TARGET_CHECKS} == names
    table = run_all.targets_table(check_targets({}))
    assert table.count("\n") == 1 + len(run_all.TARGET_CHECKS)  # header, rule, a row each
    assert "*missing*" in table


# =============================================================================== the flags
def script(name: str) -> Any:
    return importlib.import_module(name.removesuffix(".py"))


@pytest.mark.parametrize("bench", run_all.BENCHMARKS, ids=lambda bench: bench.name)
@pytest.mark.parametrize("quick", [False, True], ids=["full", "quick"])
def test_every_script_takes_the_flags_run_all_passes(bench, quick: bool, tmp_path: Path):
    """run_all drops nothing and reads no --help: each script's own parser takes its command."""
    command = run_all.command_for(bench, tmp_path, quick=quick)
    assert command[1] == f"benchmarks/{bench.script}"
    assert command[-2:] == ["--json", str(tmp_path / f"{bench.name}.json")]
    assert ("--quick" in command) == quick
    if bench.plot:
        assert command[command.index("--plot") + 1] == str(tmp_path / bench.plot)
    module = script(bench.script)
    args = common.parse(module.parser(), command[2:], quick=getattr(module, "QUICK", None))
    assert args.json == tmp_path / f"{bench.name}.json" and args.quick is quick


@pytest.mark.parametrize(
    "name",
    [*sorted(path.name for path in BENCH_DIR.glob("bench*.py")), "soak.py"],
)
def test_every_script_has_the_shared_flags_and_quick_sizes(name: str):
    module = script(name)
    parser = module.parser()
    flags = {flag for action in parser._actions for flag in action.option_strings}
    assert {"--json", "--quick"} <= flags, name
    quick = getattr(module, "QUICK", None) or {}
    args = common.parse(parser, ["--quick"], quick=quick)  # every quick value names an option
    assert all(getattr(args, key) == value for key, value in quick.items())
    full = common.parse(module.parser(), [], quick=quick)
    assert not full.quick


def test_quick_values_yield_to_the_command_line():
    parser = common.parser("a test")
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=10)
    args = common.parse(parser, ["--quick", "--steps", "7"], quick={"steps": 50, "repeat": 2})
    assert (args.steps, args.repeat) == (7, 2)
    assert common.parse(parser, ["--steps", "7"], quick={"repeat": 2}).repeat == 10
    with pytest.raises(ValueError, match="lacks"):
        common.parse(common.parser("x"), ["--quick"], quick={"nope": 1})


# =============================================================================== strict JSON
def test_the_written_json_is_strict(tmp_path: Path):
    import numpy as np

    args = common.parse(common.parser("a test"), ["--json", str(tmp_path / "x.json")])
    rows = [{"a": math.nan, "b": np.float64(2.5), "c": np.arange(2), "d": (1, math.inf)}]
    data = common.write_result(args, "x", rows, values={"v": -math.inf})
    text = (tmp_path / "x.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    written = json.loads(text)
    assert written == data
    assert written["rows"] == [{"a": None, "b": 2.5, "c": [0, 1], "d": [1, None]}]
    assert written["values"] == {"v": None}
    assert list(written) == list(common.FIELDS)
    assert common.schema_problem(written, "x") is None
    assert written["command"][2:] == ["--json", str(tmp_path / "x.json")]
    # run_all refuses the non-standard constants that json.dumps writes by default.
    (tmp_path / "nan.json").write_text(json.dumps({**written, "seconds": math.nan}))
    assert run_all.load_json(tmp_path / "nan.json") is None
    assert run_all.load_json(tmp_path / "x.json") == written


# =============================================================================== the page
def info() -> dict[str, Any]:
    return {
        "date": "2026-01-01T00:00:00+00:00",
        "machine": MACHINE,
        "mink": "not installed",
        "seconds": 12.0,
        "command": ["python", "benchmarks/run_all.py", "--out", "results/bench"],
        "quick": False,
        "only": None,
    }


def all_results(tmp_path: Path) -> dict[str, Any]:
    return {
        "env": env_result(45.0),
        "vector": vector_result(8000.0),
        "ik": ik_result(0.05, None),
        "policies": policy_result(60.0, 30.0),
        "scaling": scaling_result(str(tmp_path / "none.png")),
        "render": render_result(9.0),
    }


def test_the_docs_page_is_made_from_the_json(tmp_path: Path):
    results = all_results(tmp_path)
    targets = check_targets(results)
    page = docs_page.render(info(), targets, results, run_all.targets_table(targets))
    assert "${" not in page and "<!--" not in page and page.startswith("# Benchmarks")
    assert run_all.targets_table(targets) in page
    assert "| ArmReach-v0 | torque | - | - | - | 45.0 | - | 8.0 |" in page  # the env table
    assert "4-45 us per step beyond the physics" in page  # the torque rows of our envs
    assert "| 16 | - | 10000 | 8000 | 0.80 |" in page  # the vector table
    assert "single predict up to 60 us (osc on ArmReach-v0)" in page
    assert "targets 1, 4 and 5 not met in this run" in page
    assert "| 480x480 | ArmReach-v0 | 20.0 (-) | 40.0 | 180.0 | 9.0x | 2.0x |" in page
    assert "Not measured" not in page
    assert "Load average (1 min) at each benchmark's end: env " in page


def test_the_page_says_when_the_machine_was_busy(tmp_path: Path):
    results = all_results(tmp_path)
    quiet, busy = info(), info()
    quiet["machine"] = {**MACHINE, "cpu_count": 2, "load_average": [0.5, 0.5, 0.5]}
    busy["machine"] = {**MACHINE, "cpu_count": 2, "load_average": [3.5, 3.0, 2.0]}
    for data in results.values():
        data["machine"] = {**MACHINE, "load_average": [1.2, 1.0, 1.0]}
    assert "busy" not in docs_page.load_sentence(quiet, results)
    assert "env 1.20, vector 1.20" in docs_page.load_sentence(quiet, results)
    assert "load up to 3.5 on 2 CPUs" in docs_page.load_sentence(busy, results)
    results["render"]["machine"] = {**MACHINE, "load_average": [4.0, 1.0, 1.0]}
    assert "load up to 4.0 on 2 CPUs" in docs_page.load_sentence(quiet, results)


def test_a_partial_run_makes_a_page_that_says_what_it_lacks(tmp_path: Path):
    results = {"env": env_result(45.0), "vector": {"rows": []}, "ik": None}
    targets = check_targets(results)
    page = docs_page.render(info(), targets, results, run_all.targets_table(targets))
    assert "${" not in page
    refused = "*Not measured in this run: vector.json refused: not benchmarks/common.py's schema"
    assert refused in page
    assert "*Not measured in this run: no JSON from ik" in page
    assert "scores it arm by arm in Python: n/a of" in page  # no vector figures
    assert "43-68 us" not in page and "4-45 us per step beyond the physics" in page


# =============================================================================== a run
STAND_IN = """
import sys
sys.path.insert(0, {bench_dir!r})
import common

parser = common.parser("a stand-in for bench_env")
parser.add_argument("--steps", type=int, default=1500)
parser.add_argument("--repeat", type=int, default=10)
args = common.parse(parser, quick={{"steps": 3}})
rows = [{{"env": "ArmReach-v0", "mode": "torque", "overhead_us": 9.0, "python_us": float("nan"),
          "steps": args.steps}}]
common.write_result(args, "env", rows)
print("| the stand-in's table |")
"""


def test_a_run_writes_the_reports_and_rebuilds_them(tmp_path: Path, monkeypatch):
    stand_in = tmp_path / "stand_in.py"
    stand_in.write_text(STAND_IN.format(bench_dir=str(BENCH_DIR)))
    monkeypatch.setattr(
        run_all,
        "command_for",
        lambda bench, out, quick: [
            sys.executable,
            str(stand_in),
            *(["--quick"] if quick else ["--steps", "1500"]),
            "--json",
            str(out / f"{bench.name}.json"),
        ],
    )
    out, docs = tmp_path / "out", tmp_path / "docs" / "benchmarks.md"
    with pytest.raises(SystemExit):  # the docs page is a full run's
        run_all.main(["--out", str(out), "--only", "env", "--docs", str(docs)])
    assert run_all.main(["--out", str(out), "--only", "env"]) == 0
    report = json.loads((out / "results.json").read_text())
    assert report["benchmarks"]["env"]["rows"][0]["steps"] == 1500
    # The NaN the stand-in measured is null, and the target it feeds is missing, not met.
    (target,) = report["targets"]
    assert target["status"] == MISSING and "'python_us'" in target["note"]
    assert "| the stand-in's table |" in (out / "results.md").read_text()
    assert (out / "benchmarks.md").is_file()
    # --report-only runs nothing and reads OUT again (here: a fixed row).
    data = json.loads((out / "env.json").read_text())
    data["rows"][0]["python_us"] = 2.0
    (out / "env.json").write_text(common.dumps(data))
    monkeypatch.setattr(run_all, "run_benchmark", None)  # must not be called
    assert run_all.main(["--out", str(out), "--report-only"]) == 0
    (target,) = json.loads((out / "results.json").read_text())["targets"]
    assert target["status"] == MET
    # A full (not --only) run's page goes to --docs too.
    monkeypatch.setattr(run_all, "BENCHMARKS", run_all.BENCHMARKS[:1])
    monkeypatch.setattr(run_all, "run_benchmark", real_run_benchmark)
    assert run_all.main(["--out", str(out), "--docs", str(docs)]) == 0
    assert docs.read_text() == (out / "benchmarks.md").read_text()
    assert "python benchmarks/run_all.py --out" in docs.read_text()


real_run_benchmark = run_all.run_benchmark
