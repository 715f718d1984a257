"""Evaluate a policy on an arm_envs env: a metrics table, JSON, and the course's plots.

    python -m baselines.evaluate --env ArmReach-v0 --policy ik --episodes 100 --seed 0 \
        [--env-kwargs '{"control_mode": "torque"}'] [--gains '{"kp": 300}'] \
        [--json FILE] [--plot DIR]

Episode i is reset with seed + i, so every policy meets the same targets and disturbances.
Metrics are computed by the evaluator from `info` and the simulation's actuator forces; the policy
sees only observations.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import arm_envs  # noqa: F401  (registers the env ids)
from baselines.policy import Policy


@dataclass
class EpisodeTrace:
    """What one episode did, step by step (for metrics and plots)."""

    time: list[float] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)
    dq: list[np.ndarray] = field(default_factory=list)
    ee_pos: list[np.ndarray] = field(default_factory=list)
    ee_vel: list[np.ndarray] = field(default_factory=list)
    tau: list[np.ndarray] = field(default_factory=list)
    desired: list[dict[str, np.ndarray]] = field(default_factory=list)
    infos: list[dict[str, Any]] = field(default_factory=list)
    predict_seconds: list[float] = field(default_factory=list)
    success_steps: list[int] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)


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


def trained_env_kwargs(path: str) -> dict[str, Any]:
    """The env kwargs recorded in a training run's run.json (beside the model or in the run
    directory); empty if there is none."""
    location = Path(path)
    for candidate in (
        location / "run.json",
        location.parent / "run.json",
        location.parent.parent / "run.json",
    ):
        if candidate.is_file():
            try:
                return dict(json.loads(candidate.read_text()).get("env_kwargs") or {})
            except (json.JSONDecodeError, AttributeError, TypeError):
                return {}
    return {}


def run_episode(env: gym.Env, policy: Policy, seed: int, record: bool = True) -> EpisodeTrace:
    """One episode of `policy` on `env` from reset(seed=seed)."""
    base = env.unwrapped
    layout = base.task.observation_layout
    trace = EpisodeTrace()
    obs, info = env.reset(seed=seed)
    episode_start = np.ones(1, dtype=bool)
    policy_reset = getattr(policy, "reset", None)
    if policy_reset is not None:
        policy_reset()
    step = 0
    while True:
        started = time.perf_counter()
        action, _ = policy.predict(obs, episode_start=episode_start, deterministic=True)
        trace.predict_seconds.append(time.perf_counter() - started)
        episode_start = np.zeros(1, dtype=bool)
        if record:
            vector = obs["observation"] if isinstance(obs, dict) else obs
            trace.time.append(step * base.dt)
            trace.q.append(vector[layout["q"]].copy())
            trace.dq.append(vector[layout["dq"]].copy())
            trace.ee_pos.append(vector[layout["ee_pos"]].copy())
            trace.ee_vel.append(vector[layout["ee_vel"]].copy())
            trace.desired.append(desired_reference(policy, obs, layout))
        obs, reward, terminated, truncated, info = env.step(action)
        step += 1
        trace.rewards.append(float(reward))
        trace.tau.append(base.data.qfrc_actuator.copy())
        trace.infos.append(info)
        if info.get("is_success"):
            trace.success_steps.append(step)
        if terminated or truncated:
            break
    if record:  # the final state too
        vector = obs["observation"] if isinstance(obs, dict) else obs
        trace.time.append(step * base.dt)
        trace.q.append(vector[layout["q"]].copy())
        trace.dq.append(vector[layout["dq"]].copy())
        trace.ee_pos.append(vector[layout["ee_pos"]].copy())
        trace.ee_vel.append(vector[layout["ee_vel"]].copy())
        trace.desired.append(trace.desired[-1])
    return trace


def desired_reference(policy: Policy, obs: Any, layout: dict[str, slice]) -> dict[str, np.ndarray]:
    """The reference to plot against: the policy's own (if it exposes one), else the env's."""
    desired: dict[str, np.ndarray] = {}
    vector = obs["observation"] if isinstance(obs, dict) else obs
    for key, name in (("q", "q_ref"), ("dq", "dq_ref"), ("x", "ee_pos_ref"), ("dx", "ee_vel_ref")):
        if name in layout:
            desired[key] = vector[layout[name]].copy()
    if isinstance(obs, dict) and "desired_goal" in obs:
        desired.setdefault("target", obs["desired_goal"].copy())
    own = getattr(policy, "last_reference", None)
    if callable(own):
        for key, value in (own(0) or {}).items():
            desired.setdefault(key, np.array(value))
    return desired


def episode_metrics(
    trace: EpisodeTrace, dt: float, torque_limits: np.ndarray, tolerance: float = 0.03
) -> dict[str, float]:
    infos = trace.infos
    final = infos[-1]
    tau = np.array(trace.tau)
    dq = np.array(trace.dq) if trace.dq else np.zeros((1, len(torque_limits)))
    metrics: dict[str, float] = {
        "success": float(bool(final.get("is_success", False))),
        "return": float(np.sum(trace.rewards)),
        "torque_rms_nm": float(np.sqrt(np.mean(tau**2))),
        "torque_effort": float(np.mean(np.sum((tau / torque_limits) ** 2, axis=1))),
        "peak_joint_velocity": float(np.max(np.abs(dq))),
        "predict_us": float(np.median(trace.predict_seconds) * 1e6),
        "diverged": float(any(info.get("diverged", False) for info in infos)),
    }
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
    if "contact_force" in final:
        metrics["peak_contact_force"] = float(max(info.get("contact_force", 0.0) for info in infos))
    if "external_force" in final and "position_error" in final:
        settle = settle_times(infos, dt, tolerance)
        metrics["settle_time"] = float(np.mean(settle)) if settle else float("nan")
        metrics["pulses_recovered"] = float(final.get("pulses_recovered", 0))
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
    """Episode metrics -> the table's numbers (means, and the 95th percentile where it matters)."""
    keys = per_episode[0].keys()
    summary: dict[str, float] = {}
    for key in keys:
        values = np.array([m[key] for m in per_episode], dtype=np.float64)
        finite = values[np.isfinite(values)]
        if key == "success":
            summary["success_rate"] = float(values.mean())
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
        elif key.endswith("_peak") or key == "peak_contact_force":
            summary[f"{key}_max"] = float(values.max())
            summary[f"{key}_mean"] = float(values.mean())
        else:
            summary[key if key.endswith("_mean") else f"{key}_mean"] = float(
                finite.mean() if finite.size else np.nan
            )
    return summary


def evaluate(
    env_id: str,
    policy_spec: str,
    episodes: int = 100,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    gains: dict[str, Any] | None = None,
    plot_dir: str | Path | None = None,
) -> dict[str, Any]:
    """Run `episodes` episodes and return {"env", "policy", "episodes", "seed", "metrics", ...}."""
    from baselines import load_policy

    if not (isinstance(episodes, int) and episodes > 0):
        raise ValueError(f"episodes must be a positive int, got {episodes!r}")
    env_kwargs = dict(env_kwargs or {})
    if ":" in policy_spec:  # a trained agent acts in the env settings it was trained with
        env_kwargs = {**trained_env_kwargs(policy_spec.partition(":")[2]), **env_kwargs}
    env = gym.make(env_id, **env_kwargs)
    policy = load_policy(policy_spec, env, **(gains or {}))
    base = env.unwrapped
    per_episode = []
    first_trace = None
    for i in range(episodes):
        trace = run_episode(env, policy, seed=seed + i, record=(i == 0))
        if i == 0:
            first_trace = trace
        tolerance = float(getattr(base.task, "return_tolerance", 0.03))
        per_episode.append(episode_metrics(trace, base.dt, base.arm.torque_limits, tolerance))
    env.close()
    result = {
        "env": env_id,
        "policy": policy_spec,
        "episodes": episodes,
        "seed": seed,
        "env_kwargs": env_kwargs,
        "metrics": summarise(per_episode),
    }
    if plot_dir is not None and first_trace is not None:
        from baselines.plots import plot_episode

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
        "--policy", required=True, help="a classical policy name, or ppo:PATH / sac:PATH"
    )
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--env-kwargs", default=None, help="JSON object of env kwargs")
    parser.add_argument("--gains", default=None, help="JSON object of controller gains")
    parser.add_argument("--json", default=None, help="write the result as JSON to this file")
    parser.add_argument("--plot", default=None, help="write the first episode's plots (PNG) here")
    args = parser.parse_args(argv)
    try:
        result = evaluate(
            args.env,
            args.policy,
            episodes=args.episodes,
            seed=args.seed,
            env_kwargs=parse_json_arg(args.env_kwargs, "--env-kwargs"),
            gains=parse_json_arg(args.gains, "--gains"),
            plot_dir=args.plot,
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
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result, indent=2))
    for plot in result.get("plots", []):
        print(f"wrote {plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
