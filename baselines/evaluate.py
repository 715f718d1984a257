"""Evaluate a policy on an arm_envs env: a metrics table, JSON, and the course's plots.

    python -m baselines.evaluate --env ArmReach-v0 --policy ik --episodes 100 --seed 0 \
        [--env-kwargs '{"control_mode": "torque"}'] [--gains '{"kp": 300}'] \
        [--json FILE] [--plot DIR] [--video DIR [--video-episodes N]]

Episode i is reset with seed + i, so every policy meets the same targets and disturbances.
`--video DIR` records the first N episodes (`--video-episodes`, default 1) into one MP4 in DIR
(see `baselines.video`; needs the `video` extra): the same seeds for every policy, so clips of
two policies compare side by side.
Metrics are computed by the evaluator from `info` and the simulation's actuator forces; the policy
sees only observations. A metric whose `info` key an env does not report is left out (no column),
never guessed. `--json` is strict JSON, written atomically: a metric without a value (NaN, e.g.
the time to success where no episode succeeded) is `null`. The `--json`, `--plot` and `--video`
paths are checked before the first episode.

- `success_rate`: the fraction of episodes that succeed by the env's own rule (the final
  `is_success`: on ArmImpedance-v0 the force limit, the recoveries and the contact too) and were
  not ended by a safety stop (a halted robot has not done its task, whatever its state then).
- `success_rate_at_1cm`, `success_rate_at_1mm`: the fraction of episodes that succeed (as
  `success_rate` counts them) and whose end-effector error (`distance` on ArmReach,
  `ee_error` on ArmTrack, `position_error` on ArmImpedance) is within the threshold (<=) at
  every step whose end time lies within the last 0.5 s of the episode (with 0.02 s steps: the
  last 26 step ends, T - 0.5 s ... T). An episode shorter than 0.5 s never counts.
- `peak_contact_force_max` / `_mean`: the largest arm-surface force over every physics substep
  (`contact_force_peak`); `peak_contact_force_final_substep_max` / `_mean`: the same from the
  force during each step's last substep only (`contact_force`): what a once-per-step reading
  sees.
- `press_contact_fraction_mean`: of the press steps (`pressing`: the reference at least half
  its penetration inside the surface), the fraction with any arm-surface force
  (`contact_force_peak` > 0), averaged over episodes; `press_force_mean`: the mean peak force
  over those steps. ArmImpedance-v0's success asks for contact at half of them at least.
- `tilt_at_contact_deg_mean` / `_max`: the tool's tilt from the surface normal (`tool_tilt`),
  over every step with contact (`contact_force_peak` > 0) of every episode.
- `joint_velocity_violation_rate`, `joint_limit_violation_rate`, `torque_saturation_rate`: the
  fraction of all steps (of all episodes) with that flag; `episodes_with_violation_rate`: the
  fraction of episodes with a joint-velocity or joint-limit violation at any step (torque
  saturation is the drives' own limit at work, reported apart, as the env's safety stop treats
  it); `peak_joint_speed_ratio_max`: the
  largest |dq_i| / limit_i; `safety_stop_rate`: the fraction of episodes a safety stop ended.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import gymnasium as gym
import numpy as np

import arm_envs  # noqa: F401  (registers the env ids)
from baselines import load_policy
from baselines.output_names import entry_slug
from baselines.outputs import check_output_arguments, output_folder, write_json
from baselines.rollout import EpisodeTrace, run_episode
from baselines.rundir import trained_env_kwargs
from baselines.video import EpisodeRecorder, check_video_dir, policy_stem, safe_stem

if TYPE_CHECKING:
    from arm_envs.env import ArmEnv

# EpisodeTrace, run_episode (baselines.rollout) and trained_env_kwargs (baselines.rundir) are
# also imported from here by baselines.watch, the benchmarks and the tests.

#: The per-step end-effector error (m) the strict success rates read, by the first key present:
#: ArmReach-v0's `distance`, ArmTrack-v0's `ee_error`, ArmImpedance-v0's `position_error`.
ERROR_KEYS = ("distance", "ee_error", "position_error")
#: Strict success: the error stays within each threshold (m) over the episode's last
#: `STRICT_WINDOW_SECONDS`.
STRICT_THRESHOLDS = {"1cm": 0.01, "1mm": 0.001}
STRICT_WINDOW_SECONDS = 0.5
#: The per-step safety flags (bool); each gives `<key>_rate`, the fraction of steps with it.
VIOLATION_KEYS = ("joint_velocity_violation", "joint_limit_violation", "torque_saturation")
#: Step rates pooled over every step of every episode in `summarise` (weighted by steps).
STEP_RATE_KEYS = tuple(f"{key}_rate" for key in VIOLATION_KEYS)


def parse_json_arg(text: str | None, name: str) -> dict[str, Any]:
    if not text:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise SystemExit(  # noqa: B904 - argparse-style exit: the message is the whole story
            f'{name} must be a JSON object, e.g. \'{{"control_mode": "torque"}}\': {error}'
        )
    if not isinstance(value, dict):
        raise SystemExit(f"{name} must be a JSON object, got {text!r}")
    return value


def episode_metrics(
    trace: EpisodeTrace, dt: float, torque_limits: np.ndarray, tolerance: float = 0.03
) -> dict[str, float]:
    """One episode's numbers (see the module docstring for the definitions); keys whose `info`
    keys the env does not report are left out."""
    infos = trace.infos
    final = infos[-1]
    tau = np.array(trace.tau)
    dq = np.array(trace.dq) if trace.dq else np.zeros((1, len(torque_limits)))
    stopped = any(info.get("safety_stop") for info in infos)
    succeeded = bool(final.get("is_success", False)) and not stopped
    metrics: dict[str, float] = {
        "success": float(succeeded),
        "return": float(np.sum(trace.rewards)),
        "torque_rms_nm": float(np.sqrt(np.mean(tau**2))),
        "torque_effort": float(np.mean(np.sum((tau / torque_limits) ** 2, axis=1))),
        "peak_joint_velocity": float(np.max(np.abs(dq))),
        "predict_us": float(np.median(trace.predict_seconds) * 1e6),
        "diverged": float(any(info.get("diverged", False) for info in infos)),
        "episode_steps": float(len(infos)),
    }
    error_key = next((key for key in ERROR_KEYS if key in final), None)
    if error_key is not None:
        errors = np.array([info.get(error_key, np.nan) for info in infos], dtype=np.float64)
        for name, threshold in STRICT_THRESHOLDS.items():
            held = succeeded and held_within(errors, dt, threshold)
            metrics[f"success_at_{name}"] = float(held)
    if "distance" in final:
        metrics["final_distance"] = float(final["distance"])
        metrics["time_to_success"] = (
            float(trace.success_steps[0] * dt) if trace.success_steps else float("nan")
        )
    for key in ("joint_error", "ee_error", "position_error"):
        if key in final:
            values = np.array([info[key] for info in infos if key in info])
            metrics[f"{key}_rms"] = float(np.sqrt(np.mean(values**2)))
            metrics[f"{key}_peak"] = float(np.max(values))
    metrics.update(contact_metrics(infos))
    metrics.update(violation_metrics(infos))
    if "external_force" in final and "position_error" in final:
        settle = settle_times(infos, dt, tolerance)
        metrics["settle_time"] = float(np.mean(settle)) if settle else float("nan")
        metrics["pulses_recovered"] = float(final.get("pulses_recovered", 0))
    return metrics


def held_within(
    errors: np.ndarray, dt: float, threshold: float, window: float = STRICT_WINDOW_SECONDS
) -> bool:
    """Whether `errors` (one per step, step k ending at (k + 1) * dt) is <= `threshold` at every
    step whose end time lies within `window` s of the episode's end (inclusive: with dt = 0.02
    and window = 0.5, the last 26 steps). An episode shorter than `window` has not held the
    error that long and gives False; so does a NaN error in the window."""
    count = len(errors)
    if count == 0 or count * dt < window * (1 - 1e-9):
        return False
    steps_back = int(np.floor(window / dt + 1e-9))  # step ends at T - m * dt, m = 0..steps_back
    tail = np.asarray(errors[max(0, count - 1 - steps_back) :], dtype=np.float64)
    return bool(np.all(tail <= threshold))


def _reports(infos: list[dict[str, Any]], key: str) -> bool:
    return any(key in info for info in infos)


def contact_metrics(infos: list[dict[str, Any]]) -> dict[str, float]:
    """Peak contact force over every substep and at the final substeps, and the tool's tilt
    over the steps with contact; {} for an env without contact forces."""
    metrics: dict[str, float] = {}
    if not _reports(infos, "contact_force"):
        return metrics
    final_substep = np.array([float(info.get("contact_force", 0.0)) for info in infos])
    if _reports(infos, "contact_force_peak"):
        peak = np.array([float(info.get("contact_force_peak", 0.0)) for info in infos])
    elif _reports(infos, "contact_force_substeps"):
        peak = np.array(
            [
                float(np.max(info.get("contact_force_substeps", [0.0]), initial=0.0))
                for info in infos
            ]
        )
    else:  # an env that reports only the final substep: the peak as it was reported before
        peak = final_substep
    metrics["peak_contact_force"] = float(peak.max())
    metrics["peak_contact_force_final_substep"] = float(final_substep.max())
    if _reports(infos, "pressing"):
        # The press steps (the env's: its reference at least half the penetration inside the
        # surface), where the task asks the arm to touch it.
        pressing = np.array([bool(info.get("pressing", False)) for info in infos])
        if pressing.any():
            metrics["press_contact_fraction"] = float(np.mean(peak[pressing] > 0.0))
            metrics["press_force_mean"] = float(np.mean(peak[pressing]))
    if _reports(infos, "tool_tilt"):
        tilt = np.degrees([float(info.get("tool_tilt", np.nan)) for info in infos])
        in_contact = tilt[peak > 0.0]
        metrics["contact_steps"] = float(in_contact.size)
        metrics["tilt_at_contact_deg_mean"] = (
            float(np.mean(in_contact)) if in_contact.size else float("nan")
        )
        metrics["tilt_at_contact_deg_max"] = (
            float(np.max(in_contact)) if in_contact.size else float("nan")
        )
    return metrics


def violation_metrics(infos: list[dict[str, Any]]) -> dict[str, float]:
    """The fraction of steps with each safety flag, whether a joint-velocity or joint-limit
    violation happened (torque saturation is not one: see the module docstring), the peak joint
    speed ratio and whether a safety stop ended the episode; {} for an env without them."""
    metrics: dict[str, float] = {}
    present = [key for key in VIOLATION_KEYS if _reports(infos, key)]
    violated = np.zeros(len(infos), dtype=bool)
    for key in present:
        flags = np.array([bool(info.get(key, False)) for info in infos])
        metrics[f"{key}_rate"] = float(flags.mean())
        if key != "torque_saturation":
            violated |= flags
    if present:
        metrics["violation"] = float(violated.any())
        metrics["safety_stop"] = float(any(bool(info.get("safety_stop")) for info in infos))
    if _reports(infos, "peak_joint_speed_ratio"):
        metrics["peak_joint_speed_ratio"] = float(
            max(float(info.get("peak_joint_speed_ratio", 0.0)) for info in infos)
        )
    return metrics


def settle_times(infos: list[dict[str, Any]], dt: float, tolerance: float) -> list[float]:
    """Seconds from the end of each external force pulse until the position error is first
    back within `tolerance` (the rest of the episode if it never is). Pulses come only in free
    motion, so contact with the surface later on does not count against the recovery."""
    force = np.array([info.get("external_force", 0.0) for info in infos]) > 0.0
    error = np.array([info["position_error"] for info in infos])
    ends = np.flatnonzero(force[:-1] & ~force[1:]) + 1  # first step without the force
    times = []
    for end in ends:
        inside = np.flatnonzero(error[end:] <= tolerance)
        times.append(float(inside[0] * dt) if inside.size else float((len(error) - end) * dt))
    return times


def summarise(per_episode: list[dict[str, float]]) -> dict[str, float]:
    """Episode metrics -> the table's numbers (means, and the 95th percentile where it matters).

    Rates of steps (the violation rates) and the tilt at contact are pooled over every step of
    every episode (weighted by `episode_steps` and `contact_steps`), not averaged per episode:
    an episode a safety stop cut short weighs by the steps it had. A key missing from some
    episodes counts as NaN there.
    """
    keys: list[str] = []
    for metrics in per_episode:
        keys.extend(key for key in metrics if key not in keys)
    steps = _column(per_episode, "episode_steps")
    contact_steps = _column(per_episode, "contact_steps")
    summary: dict[str, float] = {}
    for key in keys:
        values = _column(per_episode, key)
        finite = values[np.isfinite(values)]
        if key == "success":
            summary["success_rate"] = float(values.mean())
        elif key.startswith("success_at_"):
            summary[f"success_rate_at_{key.removeprefix('success_at_')}"] = float(values.mean())
        elif key == "final_distance":
            summary["final_distance_mean"] = float(values.mean())
            summary["final_distance_p95"] = float(np.percentile(values, 95))
        elif key == "time_to_success":
            summary["time_to_success_mean"] = float(finite.mean()) if finite.size else float("nan")
        elif key == "peak_joint_velocity":
            summary["peak_joint_velocity_max"] = float(values.max())
        elif key in ("predict_us",):
            summary["predict_us_median"] = float(np.median(values))
        elif key == "diverged":
            summary["diverged_episodes"] = float(values.sum())
        elif key in STEP_RATE_KEYS:
            summary[key] = _weighted_mean(values, steps)
        elif key == "violation":
            summary["episodes_with_violation_rate"] = float(values.mean())
        elif key == "safety_stop":
            summary["safety_stop_rate"] = float(values.mean())
        elif key == "tilt_at_contact_deg_mean":
            summary[key] = _weighted_mean(values, contact_steps)
        elif key == "tilt_at_contact_deg_max":
            summary[key] = float(finite.max()) if finite.size else float("nan")
        elif (
            key.endswith("_peak")
            or key.startswith("peak_contact_force")
            or key == "peak_joint_speed_ratio"
        ):
            summary[f"{key}_max"] = float(values.max())
            summary[f"{key}_mean"] = float(values.mean())
        else:
            summary[key if key.endswith("_mean") else f"{key}_mean"] = float(
                finite.mean() if finite.size else np.nan
            )
    return summary


def _column(per_episode: list[dict[str, float]], key: str) -> np.ndarray:
    return np.array([m.get(key, np.nan) for m in per_episode], dtype=np.float64)


def _weighted_mean(values: np.ndarray, weights: np.ndarray) -> float:
    """sum(values * weights) / sum(weights) over the episodes where both are finite and the
    weight positive (the plain mean of the finite values where no weights are known)."""
    usable = np.isfinite(values) & np.isfinite(weights) & (weights > 0)
    if usable.any():
        return float(np.sum(values[usable] * weights[usable]) / np.sum(weights[usable]))
    finite = values[np.isfinite(values)]
    return float(finite.mean()) if finite.size and not np.isfinite(weights).any() else float("nan")


def evaluate(
    env_id: str,
    policy_spec: str,
    episodes: int = 100,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    gains: dict[str, Any] | None = None,
    plot_dir: str | Path | None = None,
    video_dir: str | Path | None = None,
    video_episodes: int = 1,
    video_name: str | None = None,
    video_label: str | None = None,
) -> dict[str, Any]:
    """Run `episodes` episodes and return {"env", "policy", "episodes", "seed", "metrics", ...}.

    `video_dir`: also record the first `video_episodes` episodes (seeds seed, seed + 1, ...)
    into one MP4 there, `video_name`.mp4 (default: the env id, its kwargs and the policy, as
    compare names its files), captioned with `video_label` (default: the policy's name); the
    result's "video" is its path. The folder is checked before any episode runs. Recording
    changes nothing the policy or the metrics see (frames are drawn between steps).
    `plot_dir` is checked (a folder, writable) before any episode runs too: a bad one found
    only after the evaluation would lose it."""
    if isinstance(episodes, bool) or not (isinstance(episodes, int) and episodes > 0):
        raise ValueError(f"episodes must be a positive int, got {episodes!r}")
    if plot_dir is not None:
        plot_dir = output_folder(plot_dir, "plot_dir")
    if video_dir is not None:
        if isinstance(video_episodes, bool) or not (
            isinstance(video_episodes, int) and video_episodes > 0
        ):
            raise ValueError(f"video_episodes must be a positive int, got {video_episodes!r}")
        video_dir = check_video_dir(video_dir)
    env_kwargs = dict(env_kwargs or {})
    user_kwargs = dict(env_kwargs)
    if ":" in policy_spec:  # a trained agent acts in the env settings it was trained with
        env_kwargs = {**trained_env_kwargs(policy_spec.partition(":")[2]), **env_kwargs}
    make_kwargs = dict(env_kwargs)
    if video_dir is not None:
        mode = make_kwargs.setdefault("render_mode", "rgb_array")
        if mode != "rgb_array":
            raise ValueError(
                f"video_dir records rgb_array frames; env_kwargs render_mode={mode!r} "
                "cannot be recorded (leave render_mode out)"
            )
    env = gym.make(env_id, **make_kwargs)
    recorder = None
    video_path: Path | None = None
    try:
        policy = load_policy(policy_spec, env, **(gains or {}))
        base = cast("ArmEnv", env.unwrapped)
        if video_dir is not None:
            stem = video_name or f"{entry_slug(env_id, user_kwargs)}_{policy_stem(policy_spec)}"
            recorder = EpisodeRecorder(
                env,
                Path(video_dir) / f"{safe_stem(stem)}.mp4",
                label=video_label or policy_stem(policy_spec),
            )
        per_episode = []
        first_trace = None
        stops: dict[str, int] = {}
        for i in range(episodes):
            video = recorder if recorder is not None and i < video_episodes else None
            trace = run_episode(env, policy, seed=seed + i, record=(i == 0), video=video)
            if i == 0:
                first_trace = trace
            if recorder is not None and i + 1 == min(video_episodes, episodes):
                video_path = recorder.close()  # the clip is whole: write it now
                recorder = None
            tolerance = float(getattr(base.task, "return_tolerance", 0.03))
            per_episode.append(episode_metrics(trace, base.dt, base.arm.torque_limits, tolerance))
            reason = trace.infos[-1].get("safety_stop")
            if reason:
                stops[str(reason)] = stops.get(str(reason), 0) + 1
    finally:
        if recorder is not None:  # an episode failed before the clip was complete
            recorder.abort()
        env.close()
    result = {
        "env": env_id,
        "policy": policy_spec,
        "episodes": episodes,
        "seed": seed,
        "env_kwargs": env_kwargs,
        "metrics": summarise(per_episode),
    }
    if stops:  # which joint and limit stopped how many episodes
        result["safety_stops"] = stops
    if video_dir is not None:
        result["video"] = str(video_path)
    if plot_dir is not None and first_trace is not None:
        from baselines.plots import plot_episode  # deferred: matplotlib, for --plot only

        result["plots"] = [
            str(p)
            for p in plot_episode(first_trace, Path(plot_dir), title=f"{policy_spec} on {env_id}")
        ]
    return result


def format_table(results: list[dict[str, Any]]) -> str:
    """A Markdown table: one row per result, one column per metric."""
    keys: list[str] = []
    for result in results:
        for key in result["metrics"]:
            if key not in keys:
                keys.append(key)
    header = "| policy | " + " | ".join(keys) + " |"
    rule = "|---|" + "---|" * len(keys)
    rows = [
        "| "
        + result["policy"]
        + " | "
        + " | ".join(_format(result["metrics"].get(key, float("nan"))) for key in keys)
        + " |"
        for result in results
    ]
    return "\n".join([header, rule, *rows])


def _format(value: float) -> str:
    if not np.isfinite(value):
        return "-"
    if abs(value) >= 100:
        return f"{value:.0f}"
    if abs(value) >= 1:
        return f"{value:.2f}"
    return f"{value:.4f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.evaluate", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--env", default="ArmReach-v0", help="env id (default ArmReach-v0)")
    parser.add_argument(
        "--policy",
        required=True,
        help="a classical policy name, or ppo:PATH / sac:PATH / onnx:PATH (an exported model.onnx)",
    )
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--env-kwargs", default=None, help="JSON object of env kwargs")
    parser.add_argument("--gains", default=None, help="JSON object of controller gains")
    parser.add_argument("--json", default=None, help="write the result as JSON to this file")
    parser.add_argument("--plot", default=None, help="write the first episode's plots (PNG) here")
    parser.add_argument(
        "--video",
        default=None,
        metavar="DIR",
        help="record the first episode(s) as an MP4 in DIR (created if missing)",
    )
    parser.add_argument(
        "--video-episodes",
        type=int,
        default=1,
        metavar="N",
        help="how many episodes the clip holds, back to back (default 1)",
    )
    args = parser.parse_args(argv)
    if args.video is None and args.video_episodes != 1:
        parser.error("--video-episodes needs --video DIR")
    if args.video_episodes < 1:
        parser.error(f"--video-episodes must be a positive integer, got {args.video_episodes}")
    # Before any episode: a --json or --plot path found unusable after the run would lose it
    # (--video is checked by `evaluate` itself, writer included, before its first episode).
    check_output_arguments(parser, files={"--json": args.json}, folders={"--plot": args.plot})
    try:
        result = evaluate(
            args.env,
            args.policy,
            episodes=args.episodes,
            seed=args.seed,
            env_kwargs=parse_json_arg(args.env_kwargs, "--env-kwargs"),
            gains=parse_json_arg(args.gains, "--gains"),
            plot_dir=args.plot,
            video_dir=args.video,
            video_episodes=args.video_episodes,
        )
    except (ValueError, TypeError, FileNotFoundError, gym.error.Error) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(
        f"{result['policy']} on {result['env']} {result['env_kwargs'] or ''}: "
        f"{result['episodes']} episodes, "
        f"seeds {result['seed']}..{result['seed'] + result['episodes'] - 1}"
    )
    print(format_table([result]))
    if args.json:  # strict JSON (a NaN metric as null), written atomically
        write_json(args.json, result)
    for plot in result.get("plots", []):
        print(f"wrote {plot}")
    if "video" in result:
        print(f"wrote {result['video']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
