"""Vector stepping: the native vector env against the physics ceiling and AsyncVectorEnv.

    python benchmarks/bench_vector.py [--envs 1 2 4 8 16] [--steps 300] [--repeat 8]
                                      [--json FILE] [--plot PNG]

In one run, on the same arms, frame skip and torque-mode actions:
- ceiling: the native env's very physics (its arms' states and controls, step by step, recorded
  in an untimed run) replayed through `mujoco.rollout` on 2 threads, no Python in between (the
  physics alone, as fast as MuJoCo goes here);
- native: `gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")`, which steps
  each sub-env through its own `step` on the calling thread (every physics substep judged, one
  call each);
- sync: Gymnasium's SyncVectorEnv over N single envs (the same envs, with their wrappers, and
  Gymnasium's batching around them);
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


FULL_PHYSICS = mujoco.mjtState.mjSTATE_FULLPHYSICS
CONTROL_SPEC = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED


def actions_for(vec: gym.vector.VectorEnv, steps: int) -> np.ndarray:
    """The actions `throughput` feeds: a warm-up step, then `steps` timed ones (seed 0)."""
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(steps, *vec.action_space.shape)).astype(np.float32)
    return np.concatenate((actions[:1], actions))


def record_physics(num_envs: int, steps: int) -> list[tuple[list, np.ndarray, np.ndarray]]:
    """The physics of the native env's `throughput` run, step by step: which arms stepped (the
    others were autoreset), their states before the step and the controls they held.

    The native env is deterministic, so this untimed run records exactly what the timed runs
    compute."""
    vec = native(num_envs)
    model = vec.envs[0].model
    state_size = mujoco.mj_stateSize(model, FULL_PHYSICS)
    control_size = mujoco.mj_stateSize(model, CONTROL_SPEC)
    vec.reset(seed=0)
    records = []
    for action in actions_for(vec, steps):
        before = np.empty((num_envs, state_size))
        for i, env in enumerate(vec.envs):
            mujoco.mj_getState(env.model, env.data, before[i], FULL_PHYSICS)
        vec.step(action)
        stepped, controls = [], np.empty((num_envs, control_size))
        for i, env in enumerate(vec.envs):
            mujoco.mj_getState(env.model, env.data, controls[i], CONTROL_SPEC)
            if env.data.time > before[i, 0]:  # an autoreset sets the clock back to 0
                stepped.append(i)
        records.append((stepped, before[stepped], controls[stepped]))
    vec.close()
    return records[1:]  # the warm-up step is not timed


RolloutCall = tuple[list, np.ndarray, np.ndarray, np.ndarray]


def prepare_ceiling(num_envs: int, steps: int) -> list[RolloutCall]:
    """The rollout calls of the ceiling: per env step of the native run, the models, states and
    held controls of the arms that stepped, and a preallocated output."""
    env = gym.make(ENV_ID).unwrapped
    model, frame_skip = env.model, env.frame_skip
    state_size = mujoco.mj_stateSize(model, FULL_PHYSICS)
    calls = []
    for stepped, initial, controls in record_physics(num_envs, steps):
        if not stepped:  # every arm was autoreset: no physics this step (nor in the native env)
            continue
        held = np.ascontiguousarray(np.repeat(controls[:, np.newaxis], frame_skip, axis=1))
        states = np.empty((len(stepped), frame_skip, state_size))
        calls.append(([model] * len(stepped), np.ascontiguousarray(initial), held, states))
    return calls


def run_ceiling(calls: list[RolloutCall], nthread: int) -> float:
    """Env steps/s of `calls` through one `Rollout(nthread)` (0: the calling thread)."""
    model = calls[0][0][0]
    frame_skip = calls[0][2].shape[1]
    datas = [mujoco.MjData(model) for _ in range(max(nthread, 1))]
    with rollout.Rollout(nthread=nthread) as pool:
        models, initial, held, states = calls[0]
        pool.rollout(models, datas, initial, held, control_spec=CONTROL_SPEC, nstep=frame_skip)
        started = time.perf_counter()
        for models, initial, held, states in calls:
            pool.rollout(
                models,
                datas,
                initial,
                held,
                control_spec=CONTROL_SPEC,
                skip_checks=True,
                nstep=frame_skip,
                state=states,
            )
        elapsed = time.perf_counter() - started
    return sum(len(call[0]) for call in calls) / elapsed


def ceiling(num_envs: int, steps: int, nthread: int = 2) -> float:
    """Env steps/s of the physics alone: the very steps of the native env's run (same arms,
    states, controls, autoresets left out as the native env leaves them out) through
    `mujoco.rollout`, one call per env step, no Python in between but the loop.

    `nthread` is passed to `Rollout` as is (0: the calling thread). Inputs and outputs are
    preallocated and `skip_checks=True`.
    """
    return run_ceiling(prepare_ceiling(num_envs, steps), nthread)


def throughput(vec: gym.vector.VectorEnv, steps: int) -> float:
    """Env steps/s of `vec` over `steps` steps of random actions, after one warm-up step."""
    vec.reset(seed=0)
    actions = actions_for(vec, steps)
    vec.step(actions[0])
    started = time.perf_counter()
    for action in actions[1:]:
        vec.step(action)
    elapsed = time.perf_counter() - started
    vec.close()
    return vec.num_envs * steps / elapsed


def native(num_envs: int) -> gym.vector.VectorEnv:
    """The native vector env (arm_envs.vector.ArmVectorEnv)."""
    return gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point")


def sync(num_envs: int) -> gym.vector.VectorEnv:
    """Gymnasium's SyncVectorEnv over `num_envs` single envs."""
    return gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="sync")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--envs", type=int, nargs="+", default=[1, 2, 4, 8, 16])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--repeat", type=int, default=8, help="rounds; the best of each is kept")
    parser.add_argument("--json", default=None)
    parser.add_argument("--plot", default=None)
    args = parser.parse_args()
    async_rate = max(
        throughput(gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="async"), args.steps)
        for _ in range(min(args.repeat, 3))
    )
    rows = []
    print(f"AsyncVectorEnv, 2 workers: {async_rate:.0f} env steps/s (best of rounds)\n")
    print(
        "| N | ceiling (rollout, 2 threads) | native | native / ceiling | native / async(2) "
        "| SyncVectorEnv | native / sync |"
    )
    print("|---|---|---|---|---|---|---|")
    for n in args.envs:
        calls = prepare_ceiling(n, args.steps)
        # Rounds alternate the measurements, so that a burst of load elsewhere (this machine is
        # a shared VM) hits them alike; the best of each is kept.
        rounds = [
            (
                run_ceiling(calls, 2),
                throughput(native(n), args.steps),
                throughput(sync(n), args.steps),
            )
            for _ in range(args.repeat)
        ]
        ceiling_rate, native_rate, sync_rate = (max(column) for column in zip(*rounds, strict=True))
        rows.append(
            {
                "num_envs": n,
                "ceiling": ceiling_rate,
                "native": native_rate,
                "sync": sync_rate,
                "async2": async_rate,
            }
        )
        print(
            f"| {n} | {ceiling_rate:.0f} | {native_rate:.0f} | {native_rate / ceiling_rate:.2f} "
            f"| {native_rate / async_rate:.2f} | {sync_rate:.0f} | {native_rate / sync_rate:.2f} |",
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
