"""Offscreen frame time: ms per `env.render()` (rgb_array) of every env, next to Reacher-v5.

    python benchmarks/bench_render.py [--sizes 480x480 320x240] [--frames 10] [--rounds 5] \
        [--envs ArmReach-v0 ...] [--no-before] [--json FILE] [--quick]

For every size and env id, three cases of the same scene, each set on the compiled model before
its first frame: as shipped (`scene`: what rgb_array frames cost), as the videos of
baselines.video draw it (`clip`: 4x multisampling), and with the render settings it had before
issue 19 (`before`: 4x multisampling, a 4096 shadow map for the top light, a floor reflectance
of 0.2; the 1280x960 offscreen buffer is unchanged), so that each speed-up is measured in one
run on one machine. Gymnasium's Reacher-v5 (its MuJoCo env: 4x multisampling, no shadows, as it
has no light of its own) is measured at the same sizes, for scale.

Each case is one env made, reset (seed 0) and rendered `--warmup` frames (the first frame
compiles llvmpipe's shaders and is reported apart as `first_frame_ms`), then `--frames`
frames timed, then closed, so that one GL context lives at a time. The rounds go over every case
in turn (round 1 of every case, then round 2, ...), so that a burst of load costs each case a
round; the median round is reported, with the fastest beside it. On a machine without a GPU,
MUJOCO_GL=egl renders on Mesa's llvmpipe (set by default here); these machines' speed varies
from day to day, so compare only figures of one run.

--json (benchmarks/common.py's schema): `rows` {env, case, width, height, ms_per_frame (the
median round), ms_min, ms_rounds, first_frame_ms, over_reacher, speedup (our envs' scene and clip
rows, with the before case: before's median / this row's)}; `values` {sizes, frames, rounds,
warmup, before}; the renderer (MUJOCO_GL) is in `machine`.
"""

from __future__ import annotations

import argparse
import os
import time
from typing import TYPE_CHECKING, Any, cast

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco makes a GL context

import common  # a sibling module (benchmarks/ is on sys.path when run)
import gymnasium as gym
import mujoco
import numpy as np

from arm_envs import ENV_IDS

if TYPE_CHECKING:
    from arm_envs.env import ArmEnv

REFERENCE_ENV = "Reacher-v5"
SCENE, CLIP, BEFORE = "scene", "clip", "before"
#: The render settings of arm_envs/assets/scene.xml before issue 19 (what `before` restores).
BEFORE_SHADOW_SIZE = 4096
BEFORE_FLOOR_REFLECTANCE = 0.2
BEFORE_SAMPLES = 4
FLOOR_MATERIAL = "groundplane"


def parse_size(text: str) -> tuple[int, int]:
    """'480x480' -> (480, 480) (width x height)."""
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError as error:
        raise argparse.ArgumentTypeError(
            f"a size is WIDTHxHEIGHT, e.g. 480x480: {text!r}"
        ) from error
    if width < 1 or height < 1:
        raise argparse.ArgumentTypeError(f"a size must be positive, got {text!r}")
    return width, height


def apply_clip(model: mujoco.MjModel) -> None:
    """The videos' render settings (baselines.video's multisampling) on a compiled model."""
    from baselines.video import CLIP_SAMPLES

    model.vis.quality.offsamples = CLIP_SAMPLES


def apply_before(model: mujoco.MjModel) -> None:
    """The pre-issue-19 render settings on a compiled model of our scene (before any frame)."""
    model.vis.quality.offsamples = BEFORE_SAMPLES
    model.vis.quality.shadowsize = BEFORE_SHADOW_SIZE
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MATERIAL, FLOOR_MATERIAL)
    if floor < 0:
        raise ValueError(f"material {FLOOR_MATERIAL!r} not found in the scene")
    model.mat_reflectance[floor] = BEFORE_FLOOR_REFLECTANCE


def measure(
    env_id: str, case: str, size: tuple[int, int], frames: int, warmup: int
) -> tuple[float, float]:
    """(ms per frame over `frames` frames, ms of the first frame) of one fresh env."""
    width, height = size
    env = gym.make(env_id, render_mode="rgb_array", width=width, height=height)
    try:
        if case == BEFORE:
            apply_before(cast("ArmEnv", env.unwrapped).model)  # (our envs only)
        elif case == CLIP:
            apply_clip(cast("ArmEnv", env.unwrapped).model)
        env.reset(seed=0)
        started = time.perf_counter()
        frame = cast("np.ndarray | None", env.render())  # (render_mode rgb_array)
        first = time.perf_counter() - started
        if frame is None or frame.shape != (height, width, 3):
            raise RuntimeError(
                f"{env_id}: expected a ({height}, {width}, 3) frame, got "
                f"{None if frame is None else frame.shape}"
            )
        for _ in range(max(0, warmup - 1)):
            env.render()
        started = time.perf_counter()
        for _ in range(frames):
            env.render()
        per_frame = (time.perf_counter() - started) / frames
    finally:
        env.close()
    return per_frame * 1e3, first * 1e3


def run(
    env_ids: list[str],
    sizes: list[tuple[int, int]],
    frames: int,
    rounds: int,
    warmup: int,
    before: bool,
) -> list[dict[str, Any]]:
    """One row per env, case and size (Reacher-v5's last), with `speedup` (the `before`
    case's median over this row's) on our envs' `scene` and `clip` rows."""
    ours = (SCENE, CLIP, BEFORE) if before else (SCENE, CLIP)
    cases = [(env_id, case, size) for size in sizes for env_id in env_ids for case in ours]
    cases += [(REFERENCE_ENV, SCENE, size) for size in sizes]
    measured = common.rounds(
        {case: lambda case=case: measure(*case, frames=frames, warmup=warmup) for case in cases},  # type: ignore[misc]  # (mypy cannot type a lambda's default arguments)
        rounds,
    )
    per_frame = {case: [ms for ms, _ in times] for case, times in measured.items()}
    first = {case: [first_ms for _, first_ms in times] for case, times in measured.items()}
    rows = []
    for env_id, case, size in cases:
        key = (env_id, case, size)
        reference = float(np.median(per_frame[(REFERENCE_ENV, SCENE, size)]))
        median = float(np.median(per_frame[key]))
        row: dict[str, Any] = {
            "env": env_id,
            "case": case,
            "width": size[0],
            "height": size[1],
            "ms_per_frame": median,
            "ms_min": float(np.min(per_frame[key])),
            "ms_rounds": per_frame[key],
            "first_frame_ms": float(np.median(first[key])),
            "over_reacher": median / reference,
        }
        if before and env_id != REFERENCE_ENV and case != BEFORE:
            row["speedup"] = float(np.median(per_frame[(env_id, BEFORE, size)])) / median
        rows.append(row)
    return rows


def table(rows: list[dict[str, Any]], before: bool) -> str:
    """One line per env and size: the cases' ms per frame (median round), the speed-ups over
    `before`, the `scene` case over Reacher-v5 and its first frame."""
    by_key = {(r["env"], r["case"], r["width"], r["height"]): r for r in rows}
    header = ["size", "env", "scene ms/frame (fastest round)", "clip ms/frame"]
    if before:
        header += ["before issue 19", "speed-up: scene", "speed-up: clip"]
    header += ["scene / Reacher-v5", "first frame (ms)"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]

    def ms(row: dict[str, Any] | None) -> str:
        return "-" if row is None else f"{row['ms_per_frame']:.1f}"

    for row in rows:
        if row["case"] != SCENE:
            continue
        size = (row["width"], row["height"])
        clip = by_key.get((row["env"], CLIP, *size))
        cells = [
            f"{size[0]}x{size[1]}",
            row["env"],
            f"{row['ms_per_frame']:.1f} ({row['ms_min']:.1f})",
            ms(clip),
        ]
        if before:
            old = by_key.get((row["env"], BEFORE, *size))
            cells += [
                ms(old),
                f"{row['speedup']:.1f}x" if "speedup" in row else "-",
                f"{clip['speedup']:.1f}x" if clip and "speedup" in clip else "-",
            ]
        cells += [f"{row['over_reacher']:.2f}", f"{row['first_frame_ms']:.0f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: --quick's sizes (a smoke run).
QUICK = {"rounds": 1, "frames": 3}


def parser() -> argparse.ArgumentParser:
    result = common.parser(__doc__)  # --json FILE, --quick
    result.add_argument(
        "--sizes", nargs="+", type=parse_size, default=[(480, 480), (320, 240)], metavar="WxH"
    )
    result.add_argument("--frames", type=int, default=10, help="timed frames per case and round")
    result.add_argument("--rounds", type=int, default=5, help="rounds over every case")
    result.add_argument("--warmup", type=int, default=2, help="frames before timing (>= 1)")
    result.add_argument("--envs", nargs="+", default=list(ENV_IDS), help="env ids (ours)")
    result.add_argument(
        "--no-before", action="store_true", help="skip the pre-issue-19 settings' case"
    )
    return result


def main(argv: list[str] | None = None) -> int:
    arguments = parser()
    args = common.parse(arguments, argv, quick=QUICK)
    if args.frames < 1 or args.rounds < 1 or args.warmup < 1:
        arguments.error("--frames, --rounds and --warmup must be positive")
    unknown = sorted(set(args.envs) - set(ENV_IDS))
    if unknown:
        arguments.error(f"unknown env id(s) {unknown}; valid: {list(ENV_IDS)}")
    before = not args.no_before
    started = time.perf_counter()
    rows = run(args.envs, args.sizes, args.frames, args.rounds, args.warmup, before)
    seconds = time.perf_counter() - started
    print(
        f"Offscreen rgb_array frames (MUJOCO_GL={os.environ.get('MUJOCO_GL')}), median of "
        f"{args.rounds} rounds of {args.frames} frames; {seconds:.0f} s\n"
    )
    print(table(rows, before))
    values = {
        "sizes": [f"{w}x{h}" for w, h in args.sizes],
        "frames": args.frames,
        "rounds": args.rounds,
        "warmup": args.warmup,
        "before": before,
    }
    common.write_result(args, "render", rows, values=values)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
