"""MP4 clips (baselines.video) from evaluate's and compare's --video and from watch without a
display: files of known length and size read back with imageio, the video folder checked before
any episode runs, the viewer loop with a stand-in viewer."""

from __future__ import annotations

import contextlib
import json
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import imageio.v2 as imageio
import numpy as np
import pytest

import baselines.compare as compare
import baselines.evaluate as evaluate_module
import baselines.watch as watch
from baselines import load_policy
from baselines.evaluate import evaluate
from baselines.video import (
    CLIP_SAMPLES,
    ClipWriter,
    EpisodeRecorder,
    VideoError,
    check_video_dir,
    require_writer,
)

pytestmark = pytest.mark.slow  # (rendered clips)

SMALL = {"width": 96, "height": 64}  # small frames: quick to render and to encode


def read_clip(path: Path) -> tuple[list[np.ndarray], float]:
    """Every frame of an MP4 and its frame rate."""
    reader = imageio.get_reader(path, format="FFMPEG")
    try:
        fps = float(reader.get_meta_data()["fps"])
        frames = [np.asarray(frame) for frame in reader]
    finally:
        reader.close()
    return frames, fps


def no_episodes(*args: Any, **kwargs: Any) -> Any:
    raise AssertionError("an episode ran before the video folder was checked")


def test_clip_writer_pads_odd_sizes_and_writes_atomically(tmp_path: Path):
    frames = [np.full((21, 33, 3), 40 * i, dtype=np.uint8) for i in range(5)]
    with ClipWriter(tmp_path / "odd.mp4", fps=25) as writer:
        for frame in frames:
            writer.add(frame)
        assert not (tmp_path / "odd.mp4").exists()  # only the hidden temporary file so far
    back, fps = read_clip(tmp_path / "odd.mp4")
    assert len(back) == 5 and back[0].shape == (22, 34, 3) and fps == 25
    assert abs(float(back[4].mean()) - 160) < 3  # the frames in their order
    assert [p.name for p in tmp_path.iterdir()] == ["odd.mp4"]  # no temporary file left


def test_a_failed_clip_leaves_no_file(tmp_path: Path):
    with pytest.raises(RuntimeError), ClipWriter(tmp_path / "broken.mp4", fps=50) as writer:
        writer.add(np.zeros((16, 16, 3), dtype=np.uint8))
        raise RuntimeError("the episode failed")
    assert list(tmp_path.iterdir()) == []
    writer = ClipWriter(tmp_path / "empty.mp4", fps=50)
    with pytest.raises(VideoError, match="no frames"):
        writer.close()
    with pytest.raises(VideoError, match="uint8"):
        ClipWriter(tmp_path / "x.mp4", fps=50).add(np.zeros((4, 4, 3)))
    with pytest.raises(VideoError, match="fps"):
        ClipWriter(tmp_path / "x.mp4", fps=0)


def test_video_dir_checked_with_clear_errors(tmp_path: Path, monkeypatch):
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    with pytest.raises(VideoError, match="is not a folder"):
        check_video_dir(a_file)
    with pytest.raises(VideoError, match="cannot write videos to"):
        check_video_dir(a_file / "videos")
    made = check_video_dir(tmp_path / "new" / "videos")
    assert made.is_dir() and list(made.iterdir()) == []
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # as if not installed
    with pytest.raises(VideoError, match=r"imageio-ffmpeg.*\.\[video\]"):
        require_writer()


def test_evaluate_video_has_steps_plus_one_frames_per_episode(tmp_path: Path):
    result = evaluate(
        "ArmReach-v0",
        "ik",
        episodes=2,
        seed=5,
        env_kwargs=SMALL,
        video_dir=tmp_path,
        video_episodes=2,
    )
    path = Path(result["video"])
    assert path == tmp_path / "ArmReach-v0_width-96_height-64_ik.mp4"
    frames, fps = read_clip(path)
    steps = result["metrics"]["episode_steps_mean"] * 2
    assert len(frames) == steps + 2  # each episode: the state after reset, then every step
    assert frames[0].shape == (64, 96, 3)
    env = gym.make("ArmReach-v0")
    assert fps == pytest.approx(1.0 / env.unwrapped.dt)  # the env's rate
    # Recording changes nothing the policy or the metrics see.
    plain = evaluate("ArmReach-v0", "ik", episodes=2, seed=5, env_kwargs=SMALL)
    timing = {"predict_us_median"}
    assert {k: v for k, v in plain["metrics"].items() if k not in timing} == {
        k: v for k, v in result["metrics"].items() if k not in timing
    }


def test_evaluate_cli_video(tmp_path: Path, capsys):
    out = tmp_path / "clips"
    code = evaluate_module.main(
        [
            "--env",
            "ArmImpedance-v0",
            "--policy",
            "impedance",
            "--episodes",
            "1",
            "--env-kwargs",
            json.dumps(SMALL),
            "--video",
            str(out),
            "--json",
            str(tmp_path / "result.json"),
        ]
    )
    assert code == 0
    path = out / "ArmImpedance-v0_width-96_height-64_impedance.mp4"
    assert f"wrote {path}" in capsys.readouterr().out
    frames, _ = read_clip(path)
    steps = json.loads((tmp_path / "result.json").read_text())["metrics"]["episode_steps_mean"]
    assert len(frames) == steps + 1 and frames[0].shape == (64, 96, 3)


def test_compare_video_one_clip_per_policy_on_the_same_seed(tmp_path: Path, monkeypatch):
    monkeypatch.setattr(compare, "shipped_agents", lambda env_id, env_kwargs: [])  # classical only
    config = tmp_path / "tiny.yaml"
    config.write_text(
        "comparisons:\n"
        "  - env: ArmTrack-v0\n"
        "    env_kwargs: {reference: joint, width: 64, height: 48}\n"
        "    policies: [joint_trajectory, computed_torque]\n"
        "    episodes: 1\n"
        "    seed: 2\n"
    )
    videos = tmp_path / "videos"
    code = compare.main(
        ["--config", str(config), "--out", str(tmp_path / "out"), "--video", str(videos)]
    )
    assert code == 0
    results = json.loads((tmp_path / "out" / "comparison.json").read_text())
    stem = "ArmTrack-v0_joint_width-64_height-48"
    clips = {}
    for result in results:
        path = videos / f"{stem}_{result['policy']}.mp4"
        assert result["video"] == str(path)
        clips[result["policy"]], _ = read_clip(path)
        assert len(clips[result["policy"]]) == result["metrics"]["episode_steps_mean"] + 1
        assert clips[result["policy"]][0].shape == (48, 64, 3)
    assert sorted(p.name for p in videos.iterdir()) == sorted(
        f"{stem}_{name}.mp4" for name in ("joint_trajectory", "computed_torque")
    )
    # The same seed: the first frames (the state after reset) agree below the caption.
    first = [clip[0][-20:].astype(float) for clip in clips.values()]
    assert np.abs(first[0] - first[1]).mean() < 3.0


@pytest.mark.parametrize("tool", ["evaluate", "compare", "watch"])
def test_bad_video_path_fails_before_any_episode(tool: str, tmp_path: Path, monkeypatch, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    bad = str(a_file / "videos")
    monkeypatch.setattr(evaluate_module, "run_episode", no_episodes)
    monkeypatch.setattr(watch, "run_episode", no_episodes)
    if tool == "evaluate":
        code = evaluate_module.main(["--env", "ArmReach-v0", "--policy", "ik", "--video", bad])
    elif tool == "compare":
        config = tmp_path / "c.yaml"
        config.write_text("comparisons:\n  - env: ArmReach-v0\n    policies: [ik]\n")
        code = compare.main(["--config", str(config), "--out", str(tmp_path), "--video", bad])
    else:
        monkeypatch.delenv("DISPLAY", raising=False)
        monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
        code = watch.main(["--env", "ArmReach-v0", "--policy", "ik", "--video", bad])
    assert code == 2
    error = capsys.readouterr().err
    assert "cannot write videos to" in error and bad in error


def test_watch_without_display_records_an_mp4(tmp_path: Path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(watch.tempfile, "tempdir", str(tmp_path))  # where the default goes
    code = watch.main(["--env", "ArmReach-v0", "--policy", "ik", "--env-kwargs", json.dumps(SMALL)])
    assert code == 0
    captured = capsys.readouterr()
    assert "no display" in captured.err and "DISPLAY" in captured.err
    (folder,) = tmp_path.glob("arm_envs_watch_*")  # the temporary folder it made
    path = folder / "ArmReach-v0_width-96_height-64_ik.mp4"
    assert str(folder) in captured.err and f"wrote {path}" in captured.out
    frames, _ = read_clip(path)
    assert len(frames) == 150 + 1 and frames[0].shape == (64, 96, 3)  # 150 steps (3 s)


class FakeViewer:
    """Stands in for mujoco.viewer.launch_passive's handle; closes after `open_for` syncs."""

    def __init__(self, open_for: int = 10**9) -> None:
        self.syncs = 0
        self.open_for = open_for
        self.model: Any = None

    def __call__(self, model: Any, data: Any) -> FakeViewer:
        self.model = model
        return self

    def __enter__(self) -> FakeViewer:
        return self

    def __exit__(self, *args: Any) -> None:
        return None

    def is_running(self) -> bool:
        return self.syncs < self.open_for

    def sync(self) -> None:
        self.syncs += 1

    def lock(self) -> contextlib.AbstractContextManager[None]:
        return contextlib.nullcontext()


class FakeTime:
    """A clock that a step advances by `work` s per reading and `sleep` by what it sleeps."""

    def __init__(self, work: float) -> None:
        self.now, self.work, self.sleeps = 0.0, work, []

    def clock(self) -> float:
        self.now += self.work
        return self.now

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now += seconds


def test_watch_viewer_loop_steps_in_real_time():
    env = gym.make("ArmReach-v0")
    policy = load_policy("ik", env)
    viewer, time = FakeViewer(), FakeTime(work=0.001)
    summaries = watch.watch_in_viewer(
        env, policy, seed=3, episodes=2, launch=viewer, sleep=time.sleep, clock=time.clock
    )
    steps = [s["steps"] for s in summaries]
    assert [s["seed"] for s in summaries] == [3, 4] and steps == [150, 150]
    assert viewer.syncs == sum(steps) + 2  # after each reset and each step
    dt = env.unwrapped.dt
    assert len(time.sleeps) == sum(steps)  # to the env's rate: dt per step, less the work
    assert np.allclose(time.sleeps, dt - 0.001)
    assert viewer.model.vis.quality.shadowsize == watch.VIEWER_SHADOW_SIZE  # the windowed look
    closed = FakeViewer(open_for=20)  # the window closed during the first episode
    summaries = watch.watch_in_viewer(
        env, policy, seed=0, episodes=3, launch=closed, sleep=lambda s: None
    )
    assert len(summaries) == 1 and summaries[0]["steps"] == 19


def test_recorder_needs_rgb_array_and_sets_clip_samples(tmp_path: Path):
    env = gym.make("ArmReach-v0")
    with pytest.raises(VideoError, match="rgb_array"):
        EpisodeRecorder(env, tmp_path / "x.mp4")
    env = gym.make("ArmImpedance-v0", render_mode="rgb_array", **SMALL)
    recorder = EpisodeRecorder(env, tmp_path / "x.mp4", label="impedance")
    assert env.unwrapped.model.vis.quality.offsamples == CLIP_SAMPLES
    assert recorder.contacts  # a task with a force limit: its contacts drawn
    lines = [text for text, _ in recorder.caption_lines({"contact_force_peak": 31.0})]
    assert any("31.0 N / 30 N limit" in text and "OVER" in text for text in lines)
    recorder.abort()
    env.close()
