"""Controller cost: each classical policy's predict per env per step, single and batched.

    python benchmarks/bench_policies.py [--batch 16] [--steps 150] [--repeat 5] [--all-envs]
                                        [--json FILE] [--quick]

Observations come from real episodes of each policy's env (the first configured entry of
configs/compare.yaml that lists it; every entry with --all-envs): `--batch` episodes (seeds
0, 1, ...) of up to `--steps` steps each, driven by the policy itself. "single" is one predict per
observation along the first episode; "batched" is one predict per step on the observations of all
episodes stacked, reported per row. Each is timed on later passes over the same observations, so
the per-episode plan (an IK solve, a trajectory) is not counted, and the best of `--repeat`
passes is reported; the passes go in rounds over all policies, so that a slow spell of the
shared CPU (single passes vary by +-30 %) does not decide a row.

Targets (issue 6): single predict at most 50 us, and batched cheaper per row than single.

--json (benchmarks/common.py's schema): `rows` {policy, env, env_kwargs, batch, steps, single_us,
batched_per_row_us, batched_over_single, single_within_target, batched_cheaper_per_row}; `values`
{batch, single_target_us}.
"""

from __future__ import annotations

import argparse
import gc
import time
from dataclasses import dataclass

import common  # a sibling module (benchmarks/ is on sys.path when run)
import gymnasium as gym
import numpy as np

import arm_envs  # noqa: F401
from baselines import make_policy
from baselines.compare import COMPARE_YAML, load_entries

#: single predict must cost at most this (us per env per step)
SINGLE_TARGET_US = 50.0


def episode(env: gym.Env, name: str, seed: int, steps: int) -> list:
    """The observations of one episode of policy `name` (up to `steps`)."""
    policy = make_policy(name, env)
    obs, _ = env.reset(seed=seed)
    collected = []
    for _ in range(steps):
        collected.append(obs)
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    return collected


def stack(batch: list):
    if isinstance(batch[0], dict):
        return {key: np.stack([o[key] for o in batch]) for key in batch[0]}
    return np.stack(batch)


def timed_pass(policy, observations: list) -> float:
    """Seconds per predict call over one pass (garbage collection off, as in timeit)."""
    gc.disable()
    try:
        started = time.perf_counter()
        for o in observations:
            policy.predict(o)
        return (time.perf_counter() - started) / len(observations)
    finally:
        gc.enable()


@dataclass
class Case:
    """One policy in one env: its observations, its policies, and the best times so far."""

    name: str
    env_id: str
    env_kwargs: dict
    length: int
    single: tuple  # (policy, observations along one episode)
    batched: tuple  # (policy, one stacked batch per step)
    best_single: float = float("inf")
    best_batched: float = float("inf")


def prepare(env_id: str, env_kwargs: dict, name: str, args: argparse.Namespace) -> Case:
    env = gym.make(env_id, **env_kwargs)
    episodes = [episode(env, name, seed, args.steps) for seed in range(args.batch)]
    length = min(len(e) for e in episodes)
    batches = [stack([e[k] for e in episodes]) for k in range(length)]
    case = Case(
        name,
        env_id,
        env_kwargs,
        length,
        single=(make_policy(name, env), episodes[0][:length]),
        batched=(make_policy(name, env), batches),
    )
    for policy, observations in (case.single, case.batched):
        timed_pass(policy, observations)  # warm-up: plans (IK solves) at the episode start
    return case


def row(case: Case, batch: int) -> dict:
    single, per_row = case.best_single, case.best_batched / batch
    return {
        "policy": case.name,
        "env": case.env_id,
        "env_kwargs": case.env_kwargs,
        "batch": batch,
        "steps": case.length,
        "single_us": single * 1e6,
        "batched_per_row_us": per_row * 1e6,
        "batched_over_single": per_row / single,
        "single_within_target": bool(single * 1e6 <= SINGLE_TARGET_US),
        "batched_cheaper_per_row": bool(per_row < single),
    }


#: --quick's sizes (a smoke run): every env still, so that run_all's targets see every row.
QUICK = {"steps": 64, "repeat": 2, "all_envs": True}


def parser() -> argparse.ArgumentParser:
    result = common.parser(__doc__)  # --json FILE, --quick
    result.add_argument("--batch", type=int, default=16, help="rows of a batched predict")
    result.add_argument("--steps", type=int, default=150, help="steps per episode (at most)")
    result.add_argument("--repeat", type=int, default=5, help="timed passes; the best counts")
    result.add_argument(
        "--all-envs", action="store_true", help="every env of compare.yaml, not just the first"
    )
    return result


def main(argv: list[str] | None = None) -> None:
    arguments = parser()
    args = common.parse(arguments, argv, quick=QUICK)
    for flag in ("batch", "steps", "repeat"):
        if getattr(args, flag) < 1:
            arguments.error(f"--{flag} must be at least 1")
    seen, cases = set(), []
    for entry in load_entries(COMPARE_YAML):
        for name in entry.get("policies", []):
            if name in seen and not args.all_envs:
                continue
            seen.add(name)
            cases.append(prepare(entry["env"], entry.get("env_kwargs") or {}, name, args))
    # In rounds: each case's passes spread over the whole run.
    for _ in range(args.repeat):
        for case in cases:
            case.best_single = min(case.best_single, timed_pass(*case.single))
            case.best_batched = min(case.best_batched, timed_pass(*case.batched))
    rows = [row(case, args.batch) for case in cases]
    print(
        f"| policy | env | single predict (us) | batched of {args.batch} (us per row) "
        f"| batched / single | single <= {SINGLE_TARGET_US:g} us | batched cheaper per row |"
    )
    print("|---|---|---|---|---|---|---|")
    for result in rows:
        env = result["env"] + "".join(f" {k}={v}" for k, v in result["env_kwargs"].items())
        print(
            f"| {result['policy']} | {env} | {result['single_us']:.1f} "
            f"| {result['batched_per_row_us']:.1f} | {result['batched_over_single']:.2f} "
            f"| {'yes' if result['single_within_target'] else 'NO'} "
            f"| {'yes' if result['batched_cheaper_per_row'] else 'NO'} |"
        )
    values = {"batch": args.batch, "single_target_us": SINGLE_TARGET_US}
    common.write_result(args, "policies", rows, values=values)


if __name__ == "__main__":
    main()
