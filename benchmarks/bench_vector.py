"""Vector stepping: the native vector env against the physics ceiling and AsyncVectorEnv.

    python benchmarks/bench_vector.py [--envs 1 2 4 8 16] [--steps 300] [--json FILE] [--plot PNG]

In one run, on the same arms, frame skip and torque-mode actions:
- ceiling: `mujoco.rollout` on 2 threads stepping N arms frame_skip substeps per env step, with
  no Python in between (the physics alone, as fast as MuJoCo goes here);
- native: `gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")`;
- sync: Gymnasium's SyncVectorEnv over N single envs;
- async: Gymnasium's AsyncVectorEnv with 2 worker processes (one env each), the issue's yardstick.
Reports total env steps per second for each, and the ratios.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import mujoco
import numpy as np
from mujoco import rollout

import arm_envs  # noqa: F401

ENV_ID = "ArmReach-v0"


def ceiling(num_envs: int, steps: int, nthread: int = 2) -> float:
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=0)
    model = env.model
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.zeros((num_envs, mujoco.mj_stateSize(model, spec)))
    for i in range(num_envs):
        mujoco.mj_getState(model, env.data, state[i], spec)
    control = np.zeros((num_envs, env.frame_skip, model.nu))
    with rollout.Rollout(nthread=nthread) as pool:
        datas = [mujoco.MjData(model) for _ in range(max(nthread, 1))]
        pool.rollout(model, datas, state, control, nstep=env.frame_skip)  # warm-up
        started = time.perf_counter()
        for _ in range(steps):
            out, _ = pool.rollout(model, datas, state, control, nstep=env.frame_skip)
            state = out[:, -1, :]
        elapsed = time.perf_counter() - started
    return num_envs * steps / elapsed


def throughput(vec: gym.vector.VectorEnv, steps: int) -> float:
    vec.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(steps, *vec.action_space.shape)).astype(np.float32)
    vec.step(actions[0])
    started = time.perf_counter()
    for i in range(steps):
        vec.step(actions[i])
    elapsed = time.perf_counter() - started
    vec.close()
    return vec.num_envs * steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--envs", type=int, nargs="+", default=[1, 2, 4, 8, 16])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--json", default=None)
    parser.add_argument("--plot", default=None)
    args = parser.parse_args()
    async_rate = throughput(
        gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="async"), args.steps
    )
    rows = []
    print(f"AsyncVectorEnv, 2 workers: {async_rate:.0f} env steps/s")
    print(
        "| N | ceiling (rollout, 2 threads) | native | native / ceiling | native / async(2) "
        "| SyncVectorEnv |"
    )
    print("|---|---|---|---|---|---|")
    for n in args.envs:
        ceiling_rate = ceiling(n, args.steps)
        native = throughput(
            gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point"), args.steps
        )
        sync = throughput(gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="sync"), args.steps)
        rows.append(
            {
                "num_envs": n,
                "ceiling": ceiling_rate,
                "native": native,
                "sync": sync,
                "async2": async_rate,
            }
        )
        print(
            f"| {n} | {ceiling_rate:.0f} | {native:.0f} | {native / ceiling_rate:.2f} "
            f"| {native / async_rate:.2f} | {sync:.0f} |",
            flush=True,
        )
    if args.json:
        with open(args.json, "w") as stream:
            json.dump(rows, stream, indent=2)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4))
        ns = [r["num_envs"] for r in rows]
        for key, label in (
            ("ceiling", "physics ceiling (rollout, 2 threads)"),
            ("native", "native vector env"),
            ("sync", "SyncVectorEnv"),
        ):
            ax.plot(ns, [r[key] for r in rows], marker="o", label=label)
        ax.axhline(async_rate, ls="--", color="gray", label="AsyncVectorEnv, 2 workers")
        ax.set_xscale("log", base=2)
        ax.set_xlabel("number of envs N")
        ax.set_ylabel("env steps per second (total)")
        ax.set_title(f"{ENV_ID}, torque mode, frame_skip 10")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
        fig.tight_layout()
        fig.savefig(args.plot, dpi=100)


if __name__ == "__main__":
    main()
