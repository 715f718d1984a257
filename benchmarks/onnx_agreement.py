"""ONNX export agreement and latency: each shipped agent's model.onnx against its SB3 model.

    python benchmarks/onnx_agreement.py [--agents DIR] [--observations 1000] [--calls 2000]
                                        [--json FILE] [--quick]

For every agent directory in data/agents/ (model.zip + model.onnx + run.json; one with a
model.zip and no model.onnx is listed and fails the run): half of
`--observations` are real env observations, from episodes (seeds 0, 1, ...) that the exported
policy drives in the env and settings the agent was trained in; the other half are sampled from
the observation space, the normalised entries drawn like the training data (mean + std * N(0, 1)
of the VecNormalize statistics, as the export's own check does). On each, the ONNX action
(onnxruntime, `baselines.rl.onnx_policy`) is compared with SB3's
`model.predict(normalised obs, deterministic=True)`: the max |difference| over every entry.

Latency: one `predict` on a single raw env observation through the `Policy` interface (shape
checks, normalisation included), the median over `--calls` calls on the rollout observations, for
the ONNX policy (onnxruntime, one thread) and for the SB3 agent (torch, one thread).

--json (benchmarks/common.py's schema): `rows` {agent, algo, observations, rollout_max_abs_diff,
space_max_abs_diff, max_abs_diff, within_tolerance, onnx_predict_us, sb3_predict_us,
sb3_over_onnx}; `values` {tolerance}.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path
from typing import Any

import common  # a sibling module (benchmarks/ is on sys.path when run)
import gymnasium as gym
import numpy as np
import torch

import arm_envs  # noqa: F401
from baselines.rl.agents import SB3Agent, load_sb3
from baselines.rl.export import TOLERANCE, compare_with_sb3
from baselines.rl.onnx_policy import ONNX_FILE, OnnxPolicy, load_onnx
from baselines.rundir import agent_identity, trained_env_kwargs

ROOT = Path(__file__).resolve().parent.parent


def parser() -> argparse.ArgumentParser:
    p = common.parser(__doc__)
    p.add_argument("--agents", type=Path, default=ROOT / "data" / "agents")
    p.add_argument("--observations", type=int, default=1000)
    p.add_argument("--calls", type=int, default=2000)
    return p


def rollout_observations(policy: OnnxPolicy, env: gym.Env, n: int) -> list[Any]:
    """`n` observations from episodes the policy drives (seeds 0, 1, ...)."""
    rows: list[Any] = []
    seed = 0
    while len(rows) < n:
        obs, _ = env.reset(seed=seed)
        done = False
        while not done and len(rows) < n:
            rows.append(obs)
            obs, _, terminated, truncated, _ = env.step(policy.predict(obs)[0])
            done = terminated or truncated
        seed += 1
    return rows


def stack(rows: list[Any]) -> Any:
    if isinstance(rows[0], dict):
        return {key: np.stack([row[key] for row in rows]) for key in rows[0]}
    return np.stack(rows)


def median_us(predict: Any, observations: list[Any], calls: int) -> float:
    for obs in observations[:50]:  # warm-up: allocations, first-call paths
        predict(obs)
    times = []
    for i in range(calls):
        obs = observations[i % len(observations)]
        started = time.perf_counter()
        predict(obs)
        times.append(time.perf_counter() - started)
    return statistics.median(times) * 1e6


def measure(directory: Path, n: int, calls: int) -> dict[str, Any]:
    # (what the agent records about itself, not its run.json: baselines.rundir)
    algo, env_id = agent_identity(directory)
    if algo is None or env_id is None:
        raise ValueError(f"{directory}: the agent records no algorithm or env id")
    env = gym.make(env_id, **trained_env_kwargs(directory))
    exported = load_onnx(directory / ONNX_FILE, env)
    model, vecnormalize, _, _ = load_sb3(algo, directory / "model.zip")
    agent = SB3Agent(model, env.observation_space, env.action_space, vecnormalize)  # type: ignore[arg-type]
    rows = rollout_observations(exported, env, n - n // 2)
    rollout = compare_with_sb3(exported, model, vecnormalize, stack(rows))
    space = compare_with_sb3(exported, model, vecnormalize, n // 2, seed=0)
    onnx_us = median_us(exported.predict, rows, calls)
    sb3_us = median_us(lambda obs: agent.predict(obs, deterministic=True), rows, calls)
    env.close()
    worst = max(rollout, space)
    return {
        "agent": directory.name,
        "algo": algo,
        "observations": n,
        "rollout_max_abs_diff": rollout,
        "space_max_abs_diff": space,
        "max_abs_diff": worst,
        "within_tolerance": worst < TOLERANCE,
        "onnx_predict_us": onnx_us,
        "sb3_predict_us": sb3_us,
        "sb3_over_onnx": sb3_us / onnx_us,
    }


def main(argv: list[str] | None = None) -> int:
    args = common.parse(parser(), argv, quick={"observations": 100, "calls": 200})
    torch.set_num_threads(1)
    directories = sorted(
        path.parent
        for path in args.agents.glob(f"*/{ONNX_FILE}")
        if (path.parent / "model.zip").is_file()
    )
    if not directories:
        raise SystemExit(f"no agent with model.zip and {ONNX_FILE} under {args.agents}")
    # every shipped agent is covered: one with a model.zip and no export is a failure
    unexported = sorted(
        path.parent.name
        for path in args.agents.glob("*/model.zip")
        if not (path.parent / ONNX_FILE).is_file()
    )
    results = [measure(directory, args.observations, args.calls) for directory in directories]
    header = ["agent", "algo", "obs", "max |diff| rollout", "max |diff| space", "ONNX us", "SB3 us"]
    table = [
        [
            r["agent"],
            r["algo"],
            r["observations"],
            f"{r['rollout_max_abs_diff']:.2e}",
            f"{r['space_max_abs_diff']:.2e}",
            f"{r['onnx_predict_us']:.1f}",
            f"{r['sb3_predict_us']:.1f}",
        ]
        for r in results
    ]
    print(common.markdown_table(header, table))
    print(f"(tolerance {TOLERANCE}; predict: median of {args.calls} single-observation calls)")
    if unexported:
        print(f"not exported (no {ONNX_FILE}, not measured): {', '.join(unexported)}")
    common.write_result(args, "onnx_agreement", results, values={"tolerance": TOLERANCE})
    return 0 if all(r["within_tolerance"] for r in results) and not unexported else 1


if __name__ == "__main__":
    raise SystemExit(main())
