"""Controller cost: each classical policy's predict per env per step, single and batched.

    python benchmarks/bench_policies.py [--batch 16] [--steps 300] [--json FILE]

Observations come from real episodes of each policy's env (the first configured entry of
configs/compare.yaml that lists it), so the controllers do their real work; each is timed on a
second pass, so the per-episode plan (an IK solve, a trajectory) is not counted.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np

import arm_envs  # noqa: F401
from baselines import make_policy
from baselines.compare import COMPARE_YAML, load_entries


def observations(env: gym.Env, policy, count: int) -> list:
    obs, _ = env.reset(seed=0)
    collected = []
    start = np.array([True])
    for _ in range(count):
        collected.append(obs)
        action, _ = policy.predict(obs, episode_start=start)
        start = np.array([False])
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            obs, _ = env.reset()
    return collected


def stack(batch: list):
    if isinstance(batch[0], dict):
        return {key: np.stack([o[key] for o in batch]) for key in batch[0]}
    return np.stack(batch)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    seen, rows = set(), []
    print(
        f"| policy | env | single predict (us) | batched predict of {args.batch} (us per row) "
        "| batched / single |"
    )
    print("|---|---|---|---|---|")
    for entry in load_entries(COMPARE_YAML):
        for name in entry.get("policies", []):
            if name in seen:
                continue
            seen.add(name)
            env = gym.make(entry["env"], **(entry.get("env_kwargs") or {}))
            policy = make_policy(name, env)
            obs = observations(env, make_policy(name, env), args.steps)
            for o in obs:  # warm-up pass: plans (IK solves) happen at episode starts
                policy.predict(o)
            started = time.perf_counter()
            for o in obs:
                policy.predict(o)
            single = (time.perf_counter() - started) / len(obs)
            batched_policy = make_policy(name, env)
            batches = [
                stack(obs[i : i + args.batch])
                for i in range(0, len(obs) - args.batch + 1, args.batch)
            ]
            for b in batches:
                batched_policy.predict(b)
            started = time.perf_counter()
            for b in batches:
                batched_policy.predict(b)
            per_row = (time.perf_counter() - started) / (len(batches) * args.batch)
            rows.append(
                {
                    "policy": name,
                    "env": entry["env"],
                    "single_us": single * 1e6,
                    "batched_per_row_us": per_row * 1e6,
                }
            )
            print(
                f"| {name} | {entry['env']} | {single * 1e6:.1f} | {per_row * 1e6:.1f} "
                f"| {per_row / single:.2f} |",
                flush=True,
            )
    if args.json:
        with open(args.json, "w") as stream:
            json.dump(rows, stream, indent=2)


if __name__ == "__main__":
    main()
