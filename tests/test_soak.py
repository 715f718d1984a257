"""A short soak (benchmarks/soak.py) in CI: every env id and control mode, adversarial actions,
resets with options; no exception, no non-finite value, no memory growth. And the memory check
itself: an injected leak must fail the run.

The long run is `python benchmarks/soak.py --steps 1000000` (see its docstring).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # (long runs)

SOAK = Path(__file__).resolve().parents[1] / "benchmarks" / "soak.py"


def run_soak(tmp_path: Path, *args: str) -> tuple[int, dict, str]:
    report = tmp_path / "soak.json"
    done = subprocess.run(
        [sys.executable, str(SOAK), "--quiet", "--json", str(report), *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    output = done.stdout + done.stderr
    assert report.is_file(), output
    return done.returncode, json.loads(report.read_text()), output


def test_short_soak_passes(tmp_path: Path) -> None:
    code, report, output = run_soak(tmp_path, "--steps", "20000", "--seed", "1")
    assert code == 0, output
    assert report["ok"] and not report["failures"]
    assert report["steps"] == 20000
    cases = report["cases"]
    assert len(cases) >= 3 and all(case["steps"] > 0 for case in cases.values())
    assert report["resets"] > len(cases) and report["resets_with_options"] > 0
    # every action pattern ran somewhere
    patterns = {p for case in cases.values() for p in case["patterns"]}
    assert patterns == {"random", "bang_bang", "alternating", "sticky", "out_of_range", "zero"}
    rss, blocks = report["rss_mb"], report["python_blocks"]
    assert rss["growth_after_warmup"] <= rss["tolerance"]
    assert blocks["growth_after_warmup"] <= blocks["tolerance"]


@pytest.mark.parametrize("leak_kb", [8])
def test_the_memory_check_catches_a_leak(tmp_path: Path, leak_kb: int) -> None:
    code, report, output = run_soak(
        tmp_path, "--steps", "8000", "--inject-leak-kb", str(leak_kb), "--rss-tolerance-mb", "16"
    )
    assert code == 1, output
    assert not report["ok"]
    assert any("RSS grew" in failure for failure in report["failures"]), report["failures"]
