"""benchmarks/run_all.py's target checks on small synthetic benchmark JSON (no timing, no runs)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import pytest

# benchmarks/ is a folder of scripts, not a package: import run_all as its own scripts do.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import run_all
from run_all import MET, MISSING, NOT_MET, check_targets


def env_rows(overhead_us: float) -> list[dict[str, Any]]:
    return [
        {"env": "ArmReach-v0", "mode": "torque", "overhead_us": overhead_us},
        {"env": "ArmReach-v0", "mode": "ee_delta", "overhead_us": 500.0},  # not a target
        {"env": "ArmTrack-v0", "mode": "torque", "overhead_us": 4.0},
    ]


def vector_rows(native_16: float) -> list[dict[str, Any]]:
    return [
        {"num_envs": 1, "ceiling": 10000.0, "native": 1.0, "sync": 1.0, "async2": 3000.0},
        {"num_envs": 16, "ceiling": 10000.0, "native": native_16, "sync": 1.0, "async2": 3000.0},
    ]


def ik_result(median_ms: float, mink_ratio: float | None, within: bool = True) -> dict[str, Any]:
    def row(method: str, median: float) -> dict[str, Any]:
        return {
            "method": method,
            "success": 1.0,
            "within_limits": within,
            "median_ms": median,
            "p95_ms": 0.2,
        }

    result: dict[str, Any] = {
        "rows": [row("position IK", median_ms), row("full-pose IK", 0.2)],
        "ratios": {},
    }
    if mink_ratio is None:
        result["mink"] = "skipped: mink is not installed"
    else:
        result["ratios"] = {"position IK": mink_ratio, "full-pose IK": 4.0}
    return result


def policy_rows(single: float, batched: float) -> list[dict[str, Any]]:
    return [
        {"policy": "ik", "env": "ArmReach-v0", "single_us": 20.0, "batched_per_row_us": 10.0},
        {"policy": "osc", "env": "ArmReach-v0", "single_us": single, "batched_per_row_us": batched},
    ]


def scaling_result(plot: str | None) -> dict[str, Any]:
    return {
        "args": {"plot": plot},
        "env_steps": {
            "threads": [1],
            "rows": [
                {"num_envs": 1, "ceiling": {"1": 2.0}, "native": 1.0},
                {"num_envs": 32, "ceiling": {"1": 4.0}, "native": 3.0},
            ],
        },
        "ik": {"batch_rows": [{"batch_size": 1}], "worker_rows": [{"kind": "threads"}]},
        "evaluation": {"rows": [{"policy": "ik"}]},
    }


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


def statuses(results: dict[str, Any], source: str) -> dict[str, str]:
    return {t.target: t.status for t in check_targets(results) if t.source == source}


def test_env_overhead_checks_every_torque_env_only():
    got = statuses({"env": env_rows(overhead_us=9.5)}, "env")
    assert got == {
        "1. env.step overhead, ArmReach-v0 (torque)": MET,
        "1. env.step overhead, ArmTrack-v0 (torque)": MET,
    }
    got = statuses({"env": env_rows(overhead_us=10.5)}, "env")
    assert got["1. env.step overhead, ArmReach-v0 (torque)"] == NOT_MET
    assert got["1. env.step overhead, ArmTrack-v0 (torque)"] == MET


def test_vector_ratios_at_16_envs():
    met = statuses({"vector": vector_rows(native_16=8000.0)}, "vector")
    assert list(met.values()) == [MET, MET]  # 0.8 of the ceiling, 2.67x async
    slow = statuses({"vector": vector_rows(native_16=7000.0)}, "vector")
    assert list(slow.values()) == [NOT_MET, NOT_MET]  # 0.7, 2.33x


def test_vector_reads_one_schema():
    # The native env's rate is "native", SyncVectorEnv's "sync": both in what the target says.
    (target, _) = [
        t for t in check_targets({"vector": vector_rows(8000.0)}) if t.source == "vector"
    ]
    assert "8000 env steps/s" in target.measured and "SyncVectorEnv (1)" in target.measured
    # Rows of another shape (the native rate per thread count, no sync) are missing, not guessed.
    old = [
        {"num_envs": 16, "ceiling": 1e4, "native_1_thread": 8e3, "native_2_threads": 9e3},
        {"num_envs": 16, "ceiling": 1e4, "native": 8e3, "async2": 3e3},
    ]
    for row in old:
        targets = [t for t in check_targets({"vector": [row]}) if t.source == "vector"]
        assert [t.status for t in targets] == [MISSING], row
        assert "native" in targets[0].note or "sync" in targets[0].note


def test_vector_reads_bench_vectors_rows_of_every_env():
    """bench_vector writes {"rows": [...], "parts": [...], "sensor": ...}, its rows per env
    (reach's first); the target reads the first row of 16 arms, reach's."""
    rows = [
        {"env": name, **row}
        for name, native_16 in (("reach", 8000.0), ("impedance", 5000.0))
        for row in vector_rows(native_16)
    ]
    results = {"vector": {"rows": rows, "parts": [], "sensor": None}}
    assert list(statuses(results, "vector").values()) == [MET, MET]
    rows.sort(key=lambda row: row["env"] != "impedance")  # impedance's first: not met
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
    targets = [t for t in check_targets({"ik": ik_result(0.05, None)}) if t.source == "ik"]
    by_name = {t.target: t for t in targets}
    versus = by_name["3. position IK vs mink + daqp (median)"]
    assert versus.status == MISSING
    assert "mink is not installed" in versus.note
    assert all(t.status == MET for t in targets if t is not versus)


def test_policy_targets():
    assert set(statuses({"policies": policy_rows(40.0, 30.0)}, "policies").values()) == {MET}
    targets = [
        t for t in check_targets({"policies": policy_rows(60.0, 70.0)}) if t.source == "policies"
    ]
    assert [t.status for t in targets] == [NOT_MET, NOT_MET]
    assert "osc" in targets[0].note and "osc" in targets[1].note
    assert "ik" not in targets[0].note


def test_policy_fields_read_defensively():
    # A renamed field and an explicit ratio are found; no single-call field at all is MISSING.
    renamed = [{"policy": "ik", "single_predict_us": 20.0, "batched_over_single": 0.5}]
    assert set(statuses({"policies": renamed}, "policies").values()) == {MET}
    wrapped = {"rows": [{"policy": "ik", "single_us": 20.0, "batched_us_per_row": 25.0}]}
    assert list(statuses({"policies": wrapped}, "policies").values()) == [MET, NOT_MET]
    lacking = [{"policy": "ik", "batched_per_row_us": 10.0}]
    (target,) = [t for t in check_targets({"policies": lacking}) if t.source == "policies"]
    assert target.status == MISSING
    assert "single_us" in target.note and "batched_per_row_us" in target.note


def test_scaling_needs_its_plot(tmp_path: Path):
    png = tmp_path / "scaling.png"
    png.write_bytes(b"\x89PNG")
    assert statuses({"scaling": scaling_result(str(png))}, "scaling") == {
        "5. scaling over N envs and threads: table and PNG plot": MET
    }
    absent = statuses({"scaling": scaling_result(str(tmp_path / "none.png"))}, "scaling")
    assert list(absent.values()) == [NOT_MET]
    results = {"scaling": scaling_result(str(png))}
    (target,) = [t for t in check_targets(results) if t.source == "scaling"]
    assert "from N=1 to N=32: 1 -> 3" in target.measured
    # The native rate per thread count (a dict) is not the schema: missing, not a crash.
    per_thread = scaling_result(str(png))
    for row in per_thread["env_steps"]["rows"]:
        row["native"] = {"default": row["native"]}
    assert list(statuses({"scaling": per_thread}, "scaling").values()) == [MISSING]
    broken = scaling_result(str(png))
    broken["evaluation"] = {"error": "TypeError: no such policy"}
    (target,) = [t for t in check_targets({"scaling": broken}) if t.source == "scaling"]
    assert target.status == MISSING
    assert "evaluation" in target.note and "no such policy" in target.note


def test_render_target_is_every_env_at_480_against_before():
    targets = [t for t in check_targets({"render": render_rows(10.0)}) if t.source == "render"]
    assert [t.status for t in targets] == [MET, MET]  # reach and track; clip, 320x240: not
    assert "ArmReach-v0" in targets[0].target and "ArmTrack-v0" in targets[1].target
    assert "10.0x" in targets[0].measured and "before 200.0 ms" in targets[0].measured
    assert "Reacher-v5 16.0 ms" in targets[0].measured
    slow = statuses({"render": render_rows(3.9)}, "render")
    assert sorted(slow.values()) == sorted([NOT_MET, MET])
    no_speedup = [{k: v for k, v in r.items() if k != "speedup"} for r in render_rows(5.0)]
    assert set(statuses({"render": {"rows": no_speedup}}, "render").values()) == {MISSING}


@pytest.mark.parametrize("source", ["env", "vector", "ik", "policies", "scaling", "render"])
def test_absent_or_malformed_json_is_missing(source: str):
    for data in (None, {"unexpected": 1}, [{"num_envs": "sixteen"}]):
        targets = [t for t in check_targets({source: data}) if t.source == source]
        assert targets, source
        assert all(t.status == MISSING for t in targets), (source, data, targets)
        assert all(t.note for t in targets)


def test_every_benchmark_has_a_check_and_a_table():
    names = {bench.name for bench in run_all.BENCHMARKS}
    assert {source for _, source, _ in run_all.TARGET_CHECKS} == names
    table = run_all.targets_table(check_targets({}))
    assert table.count("\n") == 1 + len(run_all.TARGET_CHECKS)  # header, rule, a row each
    assert "*missing*" in table


def test_options_a_script_no_longer_takes_are_dropped(monkeypatch, tmp_path: Path):
    monkeypatch.setattr(run_all, "supported_flags", lambda script: {"--json", "--plot"})
    bench = run_all.Benchmark(
        "scaling",
        "bench_scaling.py",
        "t",
        options=(("--steps", "5"), ("--plot", "OUT/x.png")),
        quick_options=(),
    )
    command, dropped = run_all.command_for(bench, tmp_path, quick=False)
    assert dropped == ["--steps"]
    assert command[-4:] == [
        "--plot",
        str(tmp_path / "x.png"),
        "--json",
        str(tmp_path / "scaling.json"),
    ]
