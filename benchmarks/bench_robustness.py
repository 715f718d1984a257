"""The robustness study on 1 and on 2 workers: the speed-up Ray's workers give on this machine,
and that the results are the same bit for bit.

    python benchmarks/bench_robustness.py [--episodes 10] [--rounds 2] [--workers 1 2]
        [--config configs/robustness.yaml] [--json FILE] [--quick]

Each round runs `python -m baselines.robustness --quick --episodes N --workers W --out DIR` (the
config's quick slice, with more episodes per cell) as a whole process, once per worker count in
turn (the rounds alternate them, so that a burst of load on the shared machine costs each a round,
not all of them), and keeps the best round of each. Two times per run: the process's wall-clock
(Python start, imports, Ray's start and shutdown, the sweep, the reports) and the sweep's own
(from the study's first cell to its last, as the study prints it). `--workers 1` runs in the
study's process without Ray.

--json (benchmarks/common.py's schema): `rows` {workers, cells, process_seconds (best round),
sweep_seconds (best round), speedup_process / speedup_sweep (over the first worker count's),
same_results (robustness.json byte-equal to the first worker count's, every round),
rounds_process_seconds, rounds_sweep_seconds}.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import common  # benchmarks/common.py (benchmarks/ is on sys.path when run)

QUICK = {"episodes": 2, "rounds": 1}
_SWEEP = re.compile(r"robustness: (\d+) cells in ([0-9.]+) s")


def parser() -> argparse.ArgumentParser:
    result = common.parser(__doc__)
    result.add_argument("--episodes", type=int, default=10, help="episodes per cell")
    result.add_argument("--rounds", type=int, default=2, help="rounds over the worker counts")
    result.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    result.add_argument("--config", default=None, help="the study (default: the shipped one)")
    return result


def run_once(
    workers: int, episodes: int, config: str | None, out: Path
) -> tuple[float, float, int]:
    """(process seconds, sweep seconds, cells) of one run of the study's quick slice."""
    command = [
        sys.executable,
        "-m",
        "baselines.robustness",
        "--quick",
        "--episodes",
        str(episodes),
        "--workers",
        str(workers),
        "--out",
        str(out),
    ]
    if config is not None:
        command += ["--config", config]
    started = time.perf_counter()
    finished = subprocess.run(
        command,
        cwd=common.REPO_ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")},
        check=False,
    )
    elapsed = time.perf_counter() - started
    if finished.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed:\n{finished.stdout}\n{finished.stderr}")
    match = _SWEEP.search(finished.stdout)
    if match is None:
        raise RuntimeError(f"no sweep time in the study's output:\n{finished.stdout}")
    return elapsed, float(match.group(2)), int(match.group(1))


def main(argv: list[str] | None = None) -> dict:
    args = common.parse(parser(), argv, quick=QUICK)
    process: dict[int, list[float]] = {w: [] for w in args.workers}
    sweep: dict[int, list[float]] = {w: [] for w in args.workers}
    outputs: dict[int, list[bytes]] = {w: [] for w in args.workers}
    cells = 0
    with tempfile.TemporaryDirectory(prefix="bench_robustness_") as scratch:
        for round_index in range(args.rounds):
            for workers in args.workers:
                out = Path(scratch) / f"w{workers}_r{round_index}"
                seconds, swept, cells = run_once(workers, args.episodes, args.config, out)
                process[workers].append(seconds)
                sweep[workers].append(swept)
                outputs[workers].append((out / "robustness.json").read_bytes())
                print(
                    f"round {round_index + 1}: {workers} worker(s): process {seconds:6.1f} s, "
                    f"sweep {swept:6.1f} s",
                    flush=True,
                )
    base = args.workers[0]
    reference = outputs[base][0]
    rows = []
    for workers in args.workers:
        rows.append(
            {
                "workers": workers,
                "cells": cells,
                "episodes_per_cell": args.episodes,
                "process_seconds": min(process[workers]),
                "sweep_seconds": min(sweep[workers]),
                "speedup_process": min(process[base]) / min(process[workers]),
                "speedup_sweep": min(sweep[base]) / min(sweep[workers]),
                "same_results": all(output == reference for output in outputs[workers]),
                "rounds_process_seconds": process[workers],
                "rounds_sweep_seconds": sweep[workers],
            }
        )
    print(
        common.markdown_table(
            [
                "workers",
                "cells",
                "process s",
                "sweep s",
                "speed-up (process)",
                "speed-up (sweep)",
                "same results",
            ],
            [
                [
                    row["workers"],
                    row["cells"],
                    f"{row['process_seconds']:.1f}",
                    f"{row['sweep_seconds']:.1f}",
                    f"{row['speedup_process']:.2f}x",
                    f"{row['speedup_sweep']:.2f}x",
                    row["same_results"],
                ]
                for row in rows
            ],
        )
    )
    return common.write_result(args, "robustness", rows)


if __name__ == "__main__":
    main()
