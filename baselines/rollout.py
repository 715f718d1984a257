"""One episode of a policy on an env, step by step: the rollout and the trace it records.

`run_episode(env, policy, seed)` resets the env with `seed`, asks the policy for an action every
step (timing each `predict`) and returns an `EpisodeTrace`: the joint and end-effector states
read from the observation (through the task's observation layout), the reference to plot them
against, the actuator forces, and every step's `info`. `baselines.evaluate` turns traces into
metrics, `baselines.plots` into figures, `baselines.watch` shows them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, cast

import gymnasium as gym
import numpy as np

from baselines.policy import Policy

if TYPE_CHECKING:  # for the annotation only: baselines.video needs nothing from here
    from arm_envs.env import ArmEnv
    from baselines.video import EpisodeRecorder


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
    #: the env step (s), the physics substep (s), and the task's force limit (N) if it has one
    dt: float = 0.0
    substep_seconds: float = 0.0
    force_limit: float | None = None


def run_episode(
    env: gym.Env,
    policy: Policy,
    seed: int,
    record: bool = True,
    video: EpisodeRecorder | None = None,
) -> EpisodeTrace:
    """One episode of `policy` on `env` from reset(seed=seed). `video`: a recorder that gets
    a frame after the reset and after every step (steps + 1 frames)."""
    base = cast("ArmEnv", env.unwrapped)
    layout = base.task.observation_layout
    trace = EpisodeTrace(
        dt=float(base.dt),
        substep_seconds=float(base.model.opt.timestep),
        force_limit=_optional_float(getattr(base.task, "force_limit", None)),
    )
    obs, info = env.reset(seed=seed)
    if video is not None:
        video.start_episode(seed)
        video.frame(info)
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
            _record_state(
                trace, obs, layout, step * base.dt, desired_reference(policy, obs, layout)
            )
        obs, reward, terminated, truncated, info = env.step(action)
        step += 1
        trace.rewards.append(float(reward))
        trace.tau.append(base.data.qfrc_actuator.copy())
        if "contact_force_substeps" in info:  # own copy: an env may reuse its buffer
            info = {**info, "contact_force_substeps": np.array(info["contact_force_substeps"])}
        trace.infos.append(info)
        if video is not None:
            video.frame(info)
        if info.get("is_success"):
            trace.success_steps.append(step)
        if terminated or truncated:
            break
    if record:  # the final state too
        _record_state(trace, obs, layout, step * base.dt, trace.desired[-1])
    return trace


def _optional_float(value: Any) -> float | None:
    """`value` (a task attribute of whatever type) as a float; None where it is not a number."""
    try:
        return None if value is None else float(value)
    except (TypeError, ValueError):
        return None


def desired_reference(
    policy: Policy, obs: np.ndarray | dict[str, np.ndarray], layout: dict[str, slice]
) -> dict[str, np.ndarray]:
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


__all__ = ["EpisodeTrace", "desired_reference", "run_episode"]


def _record_state(
    trace: EpisodeTrace, obs: Any, layout: dict[str, slice], time: float, desired: Any
) -> None:
    """Append the measured state in `obs` (and the reference the policy aimed at) to `trace`."""
    vector = obs["observation"] if isinstance(obs, dict) else obs
    trace.time.append(time)
    trace.q.append(vector[layout["q"]].copy())
    trace.dq.append(vector[layout["dq"]].copy())
    trace.ee_pos.append(vector[layout["ee_pos"]].copy())
    trace.ee_vel.append(vector[layout["ee_vel"]].copy())
    trace.desired.append(desired)
