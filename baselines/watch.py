"""Watch a policy act: MuJoCo's interactive viewer in real time, or an MP4 without a display.

    python -m baselines.watch --env ArmReach-v0 --policy ik [--env-kwargs JSON] [--gains JSON] \
        [--seed N] [--episodes N] [--video DIR] [--offscreen]

SPEC is what `baselines.evaluate` takes: a classical policy name or ALGO:PATH (a trained agent).
Episode i starts from reset(seed=seed + i), as in `baselines.evaluate`.

Where a display exists (DISPLAY or WAYLAND_DISPLAY set), `mujoco.viewer.launch_passive` opens
the viewer on the env's own model and data; the policy acts at the env's rate (one env.step per
dt of wall time, `viewer.sync()` after each) until the episodes are done or the window is closed.
The window shows the scene with the top light's shadows and the floor's reflection, which the
offscreen frames leave out (see arm_envs/assets/scene.xml). On macOS run it with `mjpython`.

Without a display (or with --offscreen) it says so and records the episodes into an MP4 instead,
with the writer of `--video` in evaluate and compare: in DIR, or in a new temporary folder whose
path it prints.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import gymnasium as gym
import mujoco
import numpy as np

import arm_envs  # noqa: F401  (registers the env ids)
from baselines.evaluate import parse_json_arg, run_episode, trained_env_kwargs

if TYPE_CHECKING:
    from arm_envs.env import ArmEnv

#: What the interactive viewer shows beyond the offscreen frames (it renders on the display's
#: GPU): the top light's shadow map size, and the floor material's reflectance.
VIEWER_SHADOW_SIZE = 4096
VIEWER_FLOOR_REFLECTANCE = 0.2
FLOOR_MATERIAL = "groundplane"


def has_display() -> bool:
    """Whether a window can be opened: DISPLAY (X11) or WAYLAND_DISPLAY is set."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def no_display_message(video_dir: Path) -> str:
    return (
        "no display (DISPLAY and WAYLAND_DISPLAY are unset), so MuJoCo's viewer cannot open: "
        f"recording the episodes as an MP4 in {video_dir} instead"
    )


def make_env(
    env_id: str, policy_spec: str, env_kwargs: dict[str, Any], render_mode: str | None
) -> gym.Env:
    kwargs = dict(env_kwargs)
    if ":" in policy_spec:  # a trained agent acts in the env settings it was trained with
        kwargs = {**trained_env_kwargs(policy_spec.partition(":")[2]), **kwargs}
    if render_mode is not None:
        given = kwargs.setdefault("render_mode", render_mode)
        if given != render_mode:
            raise ValueError(
                f"watch sets the render mode itself; leave render_mode ({given!r}) out of "
                "--env-kwargs"
            )
    return gym.make(env_id, **kwargs)


def place_marker(base: Any) -> None:
    """Put the target marker at the task's reference now, as the env does for a frame it
    draws (the viewer draws the data as it is): the "target" mocap body, then kinematics."""
    marker_position = getattr(base.task, "marker_position", None)
    body = mujoco.mj_name2id(base.model, mujoco.mjtObj.mjOBJ_BODY, "target")
    if marker_position is None or body < 0 or base.model.body_mocapid[body] < 0:
        return
    position = marker_position()
    if position is None:
        return
    base.data.mocap_pos[base.model.body_mocapid[body]] = position
    mujoco.mj_kinematics(base.model, base.data)


def viewer_look(model: mujoco.MjModel) -> None:
    """The windowed look: shadows and the floor's reflection (see VIEWER_SHADOW_SIZE)."""
    model.vis.quality.shadowsize = VIEWER_SHADOW_SIZE
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MATERIAL, FLOOR_MATERIAL)
    if floor >= 0:
        model.mat_reflectance[floor] = VIEWER_FLOOR_REFLECTANCE


def watch_in_viewer(
    env: gym.Env,
    policy: Any,
    seed: int,
    episodes: int,
    launch: Any = None,
    sleep: Any = time.sleep,
    clock: Any = time.perf_counter,
) -> list[dict[str, Any]]:
    """Run `episodes` episodes in MuJoCo's passive viewer at the env's rate; a summary per
    episode (seed, steps, return, success). Stops early when the window is closed. `launch`,
    `sleep`, `clock`: the viewer launcher and timing (mujoco.viewer.launch_passive,
    time.sleep, time.perf_counter), replaceable for tests."""
    if launch is None:
        import mujoco.viewer

        launch = mujoco.viewer.launch_passive
    base = cast("ArmEnv", env.unwrapped)
    viewer_look(base.model)
    dt = float(base.dt)
    summaries: list[dict[str, Any]] = []
    with launch(base.model, base.data) as viewer:
        for i in range(episodes):
            if not viewer.is_running():
                break
            obs, info = env.reset(seed=seed + i)
            place_marker(base)
            viewer.sync()
            episode_start = np.ones(1, dtype=bool)
            total, steps, success = 0.0, 0, False
            next_time = clock() + dt
            while viewer.is_running():
                action, _ = policy.predict(obs, episode_start=episode_start, deterministic=True)
                episode_start = np.zeros(1, dtype=bool)
                with viewer.lock():  # the viewer thread reads data while it draws
                    obs, reward, terminated, truncated, info = env.step(action)
                total += float(reward)
                steps += 1
                success = bool(info.get("is_success", False))
                place_marker(base)
                viewer.sync()
                wait = next_time - clock()
                if wait > 0:
                    sleep(wait)
                else:  # slower than real time: do not try to catch up
                    next_time = clock()
                next_time += dt
                if terminated or truncated:
                    break
            summaries.append(
                {"seed": seed + i, "steps": steps, "return": total, "success": success}
            )
            print(_summary_line(summaries[-1]))
    return summaries


def record_offscreen(
    env: gym.Env,
    policy: Any,
    seed: int,
    episodes: int,
    video_path: Path,
    label: str,
) -> tuple[Path, list[dict[str, Any]]]:
    """Record `episodes` episodes into one MP4 at `video_path`; (the path, a summary per
    episode)."""
    from baselines.video import EpisodeRecorder

    summaries = []
    with EpisodeRecorder(env, video_path, label=label) as recorder:
        for i in range(episodes):
            trace = run_episode(env, policy, seed=seed + i, record=False, video=recorder)
            summaries.append(
                {
                    "seed": seed + i,
                    "steps": len(trace.infos),
                    "return": float(np.sum(trace.rewards)),
                    "success": bool(trace.infos[-1].get("is_success", False)),
                }
            )
            print(_summary_line(summaries[-1]))
    return video_path, summaries


def _summary_line(summary: dict[str, Any]) -> str:
    return (
        f"episode seed {summary['seed']}: {summary['steps']} steps, return "
        f"{summary['return']:.3f}, success {summary['success']}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.watch", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--env", default="ArmReach-v0", help="env id (default ArmReach-v0)")
    parser.add_argument(
        "--policy",
        required=True,
        help="a classical policy name, or ppo:PATH / sac:PATH / onnx:PATH (an exported model.onnx)",
    )
    parser.add_argument("--env-kwargs", default=None, help="JSON object of env kwargs")
    parser.add_argument("--gains", default=None, help="JSON object of controller gains")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument(
        "--video",
        default=None,
        metavar="DIR",
        help="where the MP4 goes without a display (default: a new temporary folder)",
    )
    parser.add_argument(
        "--offscreen",
        action="store_true",
        help="record the MP4 even where a display exists (no window)",
    )
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be a positive integer, got {args.episodes}")
    from baselines import load_policy
    from baselines.output_names import entry_slug
    from baselines.video import VideoError, check_video_dir, policy_stem, safe_stem

    env_kwargs = parse_json_arg(args.env_kwargs, "--env-kwargs")
    gains = parse_json_arg(args.gains, "--gains")
    windowed = has_display() and not args.offscreen
    try:
        if windowed:
            env = make_env(args.env, args.policy, env_kwargs, render_mode=None)
            try:
                policy = load_policy(args.policy, env, **gains)
                watch_in_viewer(env, policy, args.seed, args.episodes)
            finally:
                env.close()
            return 0
        if args.video is None:
            video_dir = Path(tempfile.mkdtemp(prefix="arm_envs_watch_"))
        else:
            video_dir = Path(args.video)
        video_dir = check_video_dir(video_dir)  # writable, the writer installed: before episodes
        if args.offscreen:
            print(f"--offscreen: recording the episodes as an MP4 in {video_dir}", file=sys.stderr)
        else:
            print(no_display_message(video_dir), file=sys.stderr)
        env = make_env(args.env, args.policy, env_kwargs, render_mode="rgb_array")
        try:
            policy = load_policy(args.policy, env, **gains)
            stem = safe_stem(f"{entry_slug(args.env, env_kwargs)}_{policy_stem(args.policy)}")
            path, _ = record_offscreen(
                env,
                policy,
                args.seed,
                args.episodes,
                video_dir / f"{stem}.mp4",
                label=policy_stem(args.policy),
            )
        finally:
            env.close()
    except (VideoError, ValueError, TypeError, FileNotFoundError, gym.error.Error) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
