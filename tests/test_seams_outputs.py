"""Seams, outputs (issue 18, classes 5 and 6): output paths, strict JSON, and rendered frames.

Properties:

- Output paths (`--json`, `--plot`, `--out` of evaluate, reach_analysis, action_space and
  the benchmarks; `--video` is check_video_dir's, tested in tests/test_video.py): for any path
  (missing folders, files or FIFOs or dangling links where a folder should be, a folder where
  the file should be, names too long for the file system, NUL bytes, empty), the tool either
  refuses it at once (exit status 2, the message naming the option) and never starts the
  expensive work (monkeypatched here to record its calls), or it does the work and then writes
  the output. Never a path that passes the check and fails (or, a FIFO, blocks) at the write,
  after the work.
- JSON outputs hold strict JSON (no NaN / Infinity tokens; a non-finite number is null) for
  any numbers the work gives, NaN and infinities injected: parsed with a parser that refuses
  those tokens.
- Renders: for any frame size and offscreen buffer (shrunk after the env was made, as anyone
  holding the model can) and any free-camera setting, a recorder's frames either come out
  whole (the right size, no all-black row or column) or are refused with a clear error naming
  the setting.

In the style of tests/test_properties.py (`examples`, case counts printed at the end), sized
for the fast tier.
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from seam_cases import CaseCounts, examples

import arm_envs  # noqa: F401  (registers the env ids)
from baselines import action_space, reach_analysis
from baselines import evaluate as evaluate_cli
from baselines.video import VideoError, check_render_settings

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import common

TARGETS = "data/desired_end_effector_positions.npy"
COUNTS = CaseCounts("hypothesis cases tried per input (test_seams_outputs):")
record = COUNTS.record
_report_counts = COUNTS.fixture()


def strict_loads(text: str) -> Any:
    """json.loads refusing NaN / Infinity / -Infinity (what jq and JSON.parse refuse)."""

    def refuse(token: str) -> Any:
        raise ValueError(f"not JSON: {token}")

    return json.loads(text, parse_constant=refuse)


# ----------------------------------------------------------------------------- paths
NAMES = st.sampled_from(["a", "out.json", "plots", "x" * 240, "y" * 256])
STATES = st.sampled_from(
    ["missing", "missing", "dir", "dir", "file", "fifo", "dangling-link", "link-to-dir"]
)


def build_path(root: Path, parts: list[tuple[str, str]]) -> Path:
    """`root`/name/name/..., each part made as its state says where its parent allows."""
    current, possible = root, True
    for name, state in parts:
        current = current / name
        possible = possible and len(name) <= 255 and current.parent.is_dir()
        if not possible or state == "missing":
            continue
        if state == "dir":
            current.mkdir(exist_ok=True)
        elif state == "file":
            current.write_text("already here")
        elif state == "fifo":
            os.mkfifo(current)
        elif state == "dangling-link":
            current.symlink_to(root / "nowhere")
        elif state == "link-to-dir":
            (root / "elsewhere").mkdir(exist_ok=True)
            current.symlink_to(root / "elsewhere")
    return current


paths = st.one_of(
    st.lists(st.tuples(NAMES, STATES), min_size=1, max_size=3).map(lambda parts: ("tree", parts)),
    st.sampled_from(["", "a\0b"]).map(lambda raw: ("raw", raw)),
)


def materialise(root: Path, drawn: tuple[str, Any]) -> str:
    kind, value = drawn
    return value if kind == "raw" else str(build_path(root, value))


def nan_metrics() -> dict[str, float]:
    return {"success_rate": 0.0, "time_to_success_mean": math.nan, "peak": math.inf}


class Work:
    """The expensive part of a tool, replaced: records that it ran, does what the real one
    does to its output folders, and returns numbers with NaN and infinities in them."""

    def __init__(self) -> None:
        self.calls = 0

    def evaluate(self, env_id: str, policy: str, **kwargs: Any) -> dict[str, Any]:
        self.calls += 1
        result: dict[str, Any] = {
            "env": env_id,
            "policy": policy,
            "episodes": 1,
            "seed": 0,
            "env_kwargs": {},
            "metrics": nan_metrics(),
        }
        if kwargs.get("plot_dir") is not None:  # plot_episode: mkdir, then the PNGs
            folder = Path(kwargs["plot_dir"])
            folder.mkdir(parents=True, exist_ok=True)
            (folder / "joints.png").write_bytes(b"png")
            result["plots"] = [str(folder / "joints.png")]
        return result

    def analyse(self, targets: Any, **kwargs: Any) -> list[dict[str, Any]]:
        self.calls += 1
        side = {"residual": math.nan, "iterations": 1, "posture_distance": math.inf, "q": [0.0]}
        return [
            {
                "index": 0,
                "target": [0.0, 0.0, 0.0],
                "reachable": False,
                "reason": "x",
                "residual": math.inf,
                "plain": side,
                "nullspace": side,
            }
        ]

    def study(self, out: Path, *args: Any, **kwargs: Any) -> list[dict[str, Any]]:
        self.calls += 1
        rows = [
            {
                "algo": "ppo",
                "control_mode": "torque",
                "env_steps": 1,
                "train_s": math.nan,
                "wall_clock_s": None,
                "metrics": dict.fromkeys(action_space.COLUMNS, math.nan),
                "curve": [],
                "run_dir": str(out / "ppo_torque"),
            }
        ]
        out.mkdir(parents=True, exist_ok=True)  # as run_study does
        action_space.write_outputs(out, rows, 1, 0, {"ppo": 1})
        return rows


def run_tool(tool: str, path: str, work: Work, monkeypatch: pytest.MonkeyPatch) -> int:
    """Run `tool` with its output option at `path`: the exit status (SystemExit's too)."""
    monkeypatch.setattr(evaluate_cli, "evaluate", work.evaluate)
    monkeypatch.setattr(reach_analysis, "analyse", work.analyse)
    monkeypatch.setattr(action_space, "run_study", work.study)
    monkeypatch.setattr(action_space, "_plot", lambda target, rows: target.write_bytes(b"png"))
    try:
        if tool == "evaluate --json":
            return evaluate_cli.main(["--policy", "ik", "--episodes", "1", "--json", path])
        if tool == "evaluate --plot":
            return evaluate_cli.main(["--policy", "ik", "--episodes", "1", "--plot", path])
        if tool == "reach_analysis --json":
            return reach_analysis.main([TARGETS, "--json", path])
        if tool == "action_space --out":
            return action_space.main(["--out", path, "--quick"])
        if tool in ("benchmark --json", "benchmark --plot"):
            parser = common.parser("a benchmark")
            parser.add_argument("--plot", default=None)
            option = tool.split()[1]
            args = common.parse(parser, [option, path])
            work.calls += 1  # (the measuring)
            common.write_result(args, "seams", [nan_metrics()])
            if option == "--plot":
                Path(args.plot).write_bytes(b"png")  # savefig, into the folder parse made
            return 0
    except SystemExit as exit_:
        return int(exit_.code or 0)
    raise AssertionError(tool)


def written(tool: str, path: str) -> Path:
    """The file the tool's output option made."""
    if tool == "evaluate --plot":
        return Path(path) / "joints.png"
    if tool == "action_space --out":
        return Path(path) / "action_space.json"
    return Path(path)


TOOLS = [
    "evaluate --json",
    "evaluate --plot",
    "reach_analysis --json",
    "action_space --out",
    "benchmark --json",
    "benchmark --plot",
]


@pytest.mark.parametrize("tool", TOOLS)
@examples(40)
@given(drawn=paths)
def test_an_output_path_is_refused_before_the_work_or_written_after_it(
    tool: str,
    drawn: tuple[str, Any],
    tmp_path_factory: pytest.TempPathFactory,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    path = materialise(tmp_path_factory.mktemp("out"), drawn)
    work = Work()
    status = run_tool(tool, path, work, monkeypatch)
    error = capsys.readouterr().err
    option = tool.split()[1]
    if status == 2:
        assert work.calls == 0, f"{tool} {path!r}: refused only after the work"
        assert option in error, f"the error does not name {option}: {error}"
        record(tool, "refused before the work")
        return
    assert status == 0, f"{tool} {path!r}: exit {status}: {error}"
    assert work.calls == 1
    output = written(tool, path)
    assert output.is_file(), f"{tool} {path!r}: nothing written at {output}"
    if tool.endswith("--json") or tool == "action_space --out":
        strict_loads(output.read_text())
    record(tool, "written")


def test_output_paths_are_checked_before_the_env_is_made(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The real evaluate (not replaced): a bad --plot is refused before gym.make."""
    made: list[Any] = []
    monkeypatch.setattr(gym, "make", lambda *args, **kwargs: made.append(args))
    blocker = tmp_path / "plain"
    blocker.write_text("x")
    with pytest.raises(SystemExit):
        evaluate_cli.main(["--policy", "ik", "--plot", str(blocker)])
    with pytest.raises(ValueError, match="plot_dir must be a folder"):
        evaluate_cli.evaluate("ArmReach-v0", "ik", episodes=1, plot_dir=blocker)
    assert made == []
    capsys.readouterr()


# ----------------------------------------------------------------------------- strict JSON
numbers = st.one_of(
    st.floats(),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -0.0]),
    st.integers(-(2**60), 2**60),
)
metric_dicts = st.dictionaries(st.text("abcdef_", min_size=1, max_size=8), numbers, max_size=8)


def same(original: Any, read: Any) -> bool:
    if isinstance(original, float) and not math.isfinite(original):
        return read is None
    return bool(original == read)


@examples(60)
@given(metrics=metric_dicts)
def test_evaluate_json_is_strict_for_any_metrics(
    metrics: dict[str, float],
    tmp_path_factory: pytest.TempPathFactory,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path_factory.mktemp("json") / "result.json"

    def fake(env_id: str, policy: str, **kwargs: Any) -> dict[str, Any]:
        return {"env": env_id, "policy": policy, "episodes": 1, "seed": 0, "env_kwargs": {}}

    monkeypatch.setattr(
        evaluate_cli, "evaluate", lambda *args, **kwargs: {**fake(*args), "metrics": metrics}
    )
    assert evaluate_cli.main(["--policy", "ik", "--episodes", "1", "--json", str(out)]) == 0
    capsys.readouterr()
    loaded = strict_loads(out.read_text())["metrics"]
    assert list(loaded) == list(metrics)
    assert all(same(metrics[key], loaded[key]) for key in metrics)
    record("evaluate --json values", "strict")


@examples(40)
@given(residuals=st.lists(numbers, min_size=1, max_size=4))
def test_reach_analysis_and_benchmark_json_are_strict(
    residuals: list[float],
    tmp_path_factory: pytest.TempPathFactory,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    folder = tmp_path_factory.mktemp("json")
    records = [{"index": i, "residual": value} for i, value in enumerate(residuals)]
    monkeypatch.setattr(reach_analysis, "analyse", lambda *args, **kwargs: records)
    monkeypatch.setattr(reach_analysis, "format_records", lambda records: "")
    assert reach_analysis.main([TARGETS, "--json", str(folder / "reach.json")]) == 0
    loaded = strict_loads((folder / "reach.json").read_text())
    assert all(same(a["residual"], b["residual"]) for a, b in zip(records, loaded, strict=True))
    args = common.parse(common.parser("a benchmark"), ["--json", str(folder / "bench.json")])
    common.write_result(args, "seams", records, values={"x": residuals})
    bench = strict_loads((folder / "bench.json").read_text())
    assert all(same(a, b) for a, b in zip(residuals, bench["values"]["x"], strict=True))
    capsys.readouterr()
    record("reach_analysis and benchmark JSON values", "strict")


def test_a_real_evaluation_without_success_writes_null_not_nan(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """No episode succeeds: time_to_success_mean is NaN, written as null."""
    out = tmp_path / "result.json"
    argv = ["--policy", "ik", "--episodes", "1", "--json", str(out)]
    argv += ["--env-kwargs", '{"distance_threshold": 1e-9}']
    assert evaluate_cli.main(argv) == 0
    capsys.readouterr()
    text = out.read_text()
    assert "NaN" not in text
    assert strict_loads(text)["metrics"]["time_to_success_mean"] is None


# ----------------------------------------------------------------------------- renders
CAMERA_NUMBERS = st.one_of(
    st.floats(-10.0, 10.0),
    st.sampled_from([math.nan, math.inf, -math.inf, 0.0, 1e6, -1e6]),
)
cameras = st.fixed_dictionaries(
    {},
    optional={
        "distance": st.one_of(st.floats(0.5, 8.0), CAMERA_NUMBERS),
        "azimuth": CAMERA_NUMBERS.map(lambda v: v * 36),
        "elevation": CAMERA_NUMBERS.map(lambda v: v * 9),
        "lookat": st.lists(CAMERA_NUMBERS.map(lambda v: v / 10), min_size=3, max_size=3),
    },
)


def black_bands(frame: np.ndarray) -> tuple[int, int]:
    """How many rows and columns of `frame` are black throughout."""
    lit = frame.max(axis=2) > 0
    return int((~lit.any(axis=1)).sum()), int((~lit.any(axis=0)).sum())


def _finite_camera(camera: dict[str, Any]) -> bool:
    return all(np.all(np.isfinite(np.asarray(v, dtype=float))) for v in camera.values())


@examples(14)
@given(
    width=st.integers(1, 400),
    height=st.integers(1, 400),
    shrink=st.tuples(st.floats(0.1, 1.0), st.floats(0.1, 1.0)) | st.none(),
    camera=cameras,
    rendered_first=st.booleans(),
)
def test_a_recorded_frame_is_whole_or_refused(
    width: int,
    height: int,
    shrink: tuple[float, float] | None,
    camera: dict[str, Any],
    rendered_first: bool,
) -> None:
    """A non-finite camera setting is refused where it is given (the env's constructor), naming
    it; otherwise the frame is whole, the buffer grown back to the frame size by the env's
    render (and the recorder's check, `check_render_settings`, before its first frame), the
    renderer made anew where one was made with the small buffer."""
    try:
        env = gym.make(
            "ArmReach-v0",
            render_mode="rgb_array",
            width=width,
            height=height,
            default_camera_config=camera or None,
        )
    except ValueError as error:
        assert "default_camera_config" in str(error)
        assert not _finite_camera(camera)
        record("render", "refused (non-finite camera)")
        return
    try:
        env.reset(seed=0)
        base = env.unwrapped
        if rendered_first and _finite_camera(camera):
            env.render()  # a renderer made with the full buffer, before the shrink
        if shrink is not None:
            offscreen = base.model.vis.global_
            offscreen.offwidth = max(1, int(width * shrink[0]))
            offscreen.offheight = max(1, int(height * shrink[1]))
        try:
            check_render_settings(env)
        except VideoError as error:
            assert "default_camera_config" in str(error)
            assert not _finite_camera(camera)
            record("render", "refused (non-finite camera)")
            return
        assert _finite_camera(camera), f"a non-finite camera passed: {camera}"
        frame = env.render()
        assert frame.shape == (height, width, 3)
        assert black_bands(frame) == (0, 0), f"black bands in a {width}x{height} frame {camera}"
        record("render", "whole")
    finally:
        env.close()


def test_a_large_frame_after_the_buffer_shrank_is_whole_in_the_clip(tmp_path: Path) -> None:
    from baselines.video import EpisodeRecorder

    env = gym.make("ArmReach-v0", render_mode="rgb_array", width=1280, height=1024)
    env.reset(seed=0)
    offscreen = env.unwrapped.model.vis.global_
    offscreen.offwidth, offscreen.offheight = 320, 240
    # what the issue saw, partly black, the env's render now grows the buffer back
    assert black_bands(env.render()) == (0, 0)
    offscreen.offwidth, offscreen.offheight = 320, 240
    recorder = EpisodeRecorder(env, tmp_path / "clip.mp4", caption=False)
    assert black_bands(env.render()) == (0, 0)
    recorder.abort()
    env.close()


@pytest.mark.parametrize("camera", [{"distance": math.nan}, {"lookat": [0.0, math.inf, 0.0]}])
def test_the_env_refuses_a_non_finite_camera_where_it_is_given(camera: dict[str, Any]) -> None:
    with pytest.raises(ValueError, match="default_camera_config"):
        gym.make("ArmReach-v0", render_mode="rgb_array", default_camera_config=camera)


def test_compare_checks_its_out_before_any_episode(tmp_path: Path, monkeypatch) -> None:
    from baselines import compare

    def never(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("an episode ran before --out was checked")

    monkeypatch.setattr(compare, "run_entry", never)
    monkeypatch.setattr(compare, "load_entries", never)
    blocker = tmp_path / "plain"
    blocker.write_text("x")
    for out in (blocker, blocker / "below"):
        with pytest.raises(SystemExit) as exit_info:
            compare.main(["--out", str(out)])
        assert exit_info.value.code == 2


def test_compare_writes_strict_json(tmp_path: Path, monkeypatch) -> None:
    from baselines import compare

    entry = {"env": "ArmReach-v0", "env_kwargs": {}, "policies": ["ik"], "episodes": 1}
    monkeypatch.setattr(compare, "load_entries", lambda path: [entry])
    monkeypatch.setattr(compare, "check_entry_envs", lambda entries, path: None)
    result = {"env": "ArmReach-v0", "policy": "ik", "metrics": {"success_rate": math.nan}}
    monkeypatch.setattr(compare, "run_entry", lambda *args, **kwargs: ("section", [result]))
    assert compare.main(["--out", str(tmp_path)]) == 0

    def refuse(token: str) -> None:
        raise ValueError(token)

    written = json.loads((tmp_path / "comparison.json").read_text(), parse_constant=refuse)
    assert written[0]["metrics"]["success_rate"] is None


def test_evaluate_refuses_a_bool_episode_count() -> None:
    from baselines.evaluate import evaluate

    with pytest.raises(ValueError, match="episodes must be a positive int"):
        evaluate("ArmReach-v0", "ik", episodes=True)
