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


def rollout_threads(threads: int) -> int:
    """The `Rollout(nthread=...)` that runs the physics on `threads` threads.

    nthread=0 runs on the calling thread (no pool): the honest 1-thread baseline, since a pool
    of one worker thread adds a hand-off per call and is measurably slower here.
    """
    if threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")
    return 0 if threads == 1 else threads


def ceiling(num_envs: int, steps: int, nthread: int = 2) -> float:
    """Env steps/s of the physics alone: N arms through `mujoco.rollout`, no Python in between.

    Each env step is one rollout call of frame_skip substeps for all N arms, the same work as
    the vector env's physics, driven by the same torque-mode actions as `throughput` (seed 0,
    uniform in [-1, 1], scaled to the motors' ranges, held for the frame skip). `nthread` is
    passed to `Rollout` as is (0: the calling thread). Outputs are preallocated and
    `skip_checks=True` (with one model per arm, as that fast path requires), so that the Python
    cost per call is a few microseconds rather than the argument checks' tens.
    """
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=0)
    model, frame_skip = env.model, env.frame_skip
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state_size = mujoco.mj_stateSize(model, spec)
    initial = np.zeros((num_envs, state_size))
    for i in range(num_envs):
        mujoco.mj_getState(model, env.data, initial[i], spec)
    env.close()
    actions = np.random.default_rng(0).uniform(-1, 1, size=(steps + 1, num_envs, model.nu))
    torques = actions * model.actuator_ctrlrange[:, 1]
    # (steps + 1, N, frame_skip, nu), C-contiguous: controls[k] is the k-th call's input as is.
    controls = np.repeat(torques[:, :, np.newaxis, :], frame_skip, axis=2)
    states = np.empty((num_envs, frame_skip, state_size))
    sensordata = np.empty((num_envs, frame_skip, model.nsensordata))
    models = [model] * num_envs
    datas = [mujoco.MjData(model) for _ in range(max(nthread, 1))]

    with rollout.Rollout(nthread=nthread) as pool:

        def env_step(k: int) -> None:
            pool.rollout(
                models,
                datas,
                initial,
                controls[k],
                nstep=frame_skip,
                state=states,
                sensordata=sensordata,
                skip_checks=True,
            )
            initial[:] = states[:, -1, :]  # the next env step starts where this one ended

        env_step(steps)  # warm-up (thread start, first-touch allocations), untimed
        started = time.perf_counter()
        for k in range(steps):
            env_step(k)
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
    print(f"AsyncVectorEnv, 2 workers: {async_rate:.0f} env steps/s\n")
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
