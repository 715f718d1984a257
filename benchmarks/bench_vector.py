"""Vector stepping: the native vector env against its physics ceiling, SyncVectorEnv and
AsyncVectorEnv, for every env.

    python benchmarks/bench_vector.py [--envs 1 4 16] [--steps 300] [--repeat 8] [--threads T]
        [--cases reach track_joint track_task impedance] [--parts] [--sensor-cost]
        [--json FILE] [--quick] [--plot PNG]

In one run, per env (`CASES`: reach, track with the joint and the task reference, impedance; all
in torque mode with random actions) and N, on the same arms and frame skip:
- native: `gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")`, whose arms
  step in one `mujoco.batch.Batch.rollout` per env step (every substep recorded and judged);
- ceiling: the native env's very physics (the rows its batch started every rollout from,
  recorded in an untimed run of the same steps) replayed through a `Batch` of the same models
  on the same threads, with the same records into preallocated arrays, one rollout per env step
  and nothing in between but the copy of that step's rows into the batch;
- sync: Gymnasium's SyncVectorEnv over N single envs (with their wrappers);
- async2: Gymnasium's AsyncVectorEnv with 2 worker processes (one env each).
Rounds alternate native, ceiling and sync; the best of each is kept. Reports env steps per
second (total) and the ratios.

--parts: where the native env's time goes at each N, from a separate run of its step with a
timer around every part (the rollout, the final stages, the task's evaluation, the judging,
the rest): per-arm microseconds, for the reading, not a throughput.
--sensor-cost: what impedance's contact sensor costs per env step: the same recorded physics
through a batch of the impedance model with and without the sensor (compiled without it),
interleaved rounds, best of each.

--json (benchmarks/common.py's schema): `rows` {env, env_id, num_envs, threads, ceiling, native,
sync, async2} (env steps/s), `tables["parts"]` (--parts: per-arm us by part), `values["sensor"]`
(--sensor-cost, else null).

`ceiling`, `rollout_threads` and `throughput` also serve bench_scaling.py, whose ceiling is
`mujoco.rollout` replaying the native env's states and controls (ArmReach-v0).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any, cast

import common  # benchmarks/common.py (benchmarks/ is on sys.path when run)
import gymnasium as gym
import mujoco
import numpy as np
from mujoco import batch as mujoco_batch
from mujoco import rollout

import arm_envs  # noqa: F401
from arm_envs.env import ArmEnv
from arm_envs.physics import ROW_STATE
from arm_envs.tasks.impedance import CONTACT_SENSOR
from arm_envs.vector import ArmVectorEnv

ENV_ID = "ArmReach-v0"
#: The envs measured: name -> (id, kwargs).
CASES: dict[str, tuple[str, dict[str, Any]]] = {
    "reach": ("ArmReach-v0", {}),
    "track_joint": ("ArmTrack-v0", {"reference": "joint"}),
    "track_task": ("ArmTrack-v0", {"reference": "task"}),
    "impedance": ("ArmImpedance-v0", {}),
}


def actions_for(vec: gym.vector.VectorEnv, steps: int) -> np.ndarray:
    """The actions `throughput` feeds: a warm-up step, then `steps` timed ones (seed 0)."""
    rng = np.random.default_rng(0)
    shape = cast(gym.spaces.Box, vec.action_space).shape
    actions = rng.uniform(-1, 1, size=(steps, *shape)).astype(np.float32)
    return np.concatenate((actions[:1], actions))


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


def native(
    num_envs: int, env_id: str = ENV_ID, threads: int | None = None, **kwargs: Any
) -> ArmVectorEnv:
    """The native vector env (arm_envs.vector.ArmVectorEnv)."""
    return cast(
        ArmVectorEnv,
        gym.make_vec(
            env_id,
            num_envs=num_envs,
            vectorization_mode="vector_entry_point",
            num_threads=threads,
            **kwargs,
        ),
    )


def sync(num_envs: int, env_id: str = ENV_ID, **kwargs: Any) -> gym.vector.VectorEnv:
    """Gymnasium's SyncVectorEnv over `num_envs` single envs."""
    return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="sync", **kwargs)


# ------------------------------------------------ the ceiling: the native env's batch physics
class BatchReplay:
    """The physics of a native env's `throughput` run, replayed through `mujoco.batch`.

    An untimed run of the native env (deterministic, so the timed runs compute exactly this)
    records, at every env step, which arms its batch stepped and the rows (state and inputs)
    they started from. `run` replays them through a batch of the same models on the same
    threads, recording the same fields into preallocated arrays: one rollout per env step,
    nothing in between but the copy of the step's rows into the batch.
    """

    def __init__(self, num_envs: int, steps: int, env_id: str, threads: int | None, **kwargs: Any):
        vec = native(num_envs, env_id, threads, **kwargs)
        physics = vec.physics
        self.models = list(physics.models)
        self.nthread = physics.nthread
        self.recorded = vec.recorded
        self.frame_skip = vec.envs[0].frame_skip
        self.calls: list[tuple[np.ndarray | None, np.ndarray]] = []
        step = physics.rollout

        def recording(nstep: int, **options: Any) -> dict:
            ids = options.get("ids")
            rows = physics.state if ids is None else physics.state[ids]
            self.calls.append((None if ids is None else ids.copy(), rows.copy()))
            return step(nstep, **options)

        physics.rollout = recording  # (an attribute of this instance only)
        vec.reset(seed=0)
        for action in actions_for(vec, steps):
            vec.step(action)
        vec.close()
        self.calls = self.calls[1:]  # the warm-up step is not timed
        self.env_steps = sum(
            num_envs if ids is None else len(ids) for ids, _ in self.calls
        )  # (an autoreset step steps the others only, as the native env)

    def batch(self, models: list[mujoco.MjModel] | None = None) -> mujoco_batch.Batch:
        """A batch of the replay's models (or of `models`), on its threads."""
        models = self.models if models is None else models
        physics = mujoco_batch.Batch(models[0], nsim=len(models), nthread=self.nthread)
        physics.set_models(models)
        return physics

    def run(self, physics: mujoco_batch.Batch | None = None) -> float:
        """Env steps/s of the recorded physics through `physics` (default: a fresh batch)."""
        physics = self.batch() if physics is None else physics
        outs: dict[int, dict[Any, np.ndarray]] = {}
        for ids, rows in self.calls:
            count = len(rows)
            if count not in outs:
                outs[count] = physics.rollout(
                    self.frame_skip, record=self.recorded, ids=None if ids is None else ids
                )
        state = physics.state
        started = time.perf_counter()
        for ids, rows in self.calls:
            if ids is None:
                state[...] = rows
            else:
                state[ids] = rows
            physics.rollout(self.frame_skip, record=self.recorded, ids=ids, out=outs[len(rows)])
        return self.env_steps / (time.perf_counter() - started)


# --------------------------------------------------------------- where the native time goes
PARTS = ("rollout", "final stages", "evaluate", "judge", "rest")


def native_parts(vec: ArmVectorEnv, steps: int) -> dict[str, float]:
    """Microseconds per arm and env step in each part of the native env's step (`PARTS`), from
    a run with a timer around every part (the timers cost a little themselves): the batch's
    rollout, its final stages (`Batch.forward` at the final states), the task's evaluation,
    the judging of the limits, and the rest (the actions' checks, the controls and inputs,
    the measured states, resets, observations and infos) from the step's total."""
    totals = dict.fromkeys(PARTS, 0.0)
    clock = time.perf_counter

    def timed(part: str, function: Callable[..., Any]) -> Callable[..., Any]:
        def call(*args: Any, **kwargs: Any) -> Any:
            started = clock()
            result = function(*args, **kwargs)
            totals[part] += clock() - started
            return result

        return call

    import arm_envs.env as env_module

    batch, task = vec.physics, vec.envs[0].task  # (the task that scores every arm)
    batch.rollout = timed("rollout", batch.rollout)
    batch.forward = timed("final stages", batch.forward)
    task.evaluate = timed("evaluate", task.evaluate)  # type: ignore[method-assign]  # (this run)
    judge = env_module.judge
    env_module.judge = timed("judge", judge)
    try:
        vec.reset(seed=0)
        actions = actions_for(vec, steps)
        vec.step(actions[0])
        for part in totals:
            totals[part] = 0.0
        started = clock()
        for action in actions[1:]:
            vec.step(action)
        elapsed = clock() - started
    finally:
        env_module.judge = judge
        del batch.rollout, batch.forward, task.evaluate
    totals["rest"] = elapsed - sum(totals.values())
    per = 1e6 / (steps * vec.num_envs)
    return {part: value * per for part, value in totals.items()}


# ------------------------------------------------------------------ the contact sensor's cost
def without_contact_sensor(env: ArmEnv) -> mujoco.MjModel:
    """The impedance env's model compiled again without its contact sensor (the rest alike)."""
    spec = mujoco.MjSpec.from_file(str(env.xml_file))
    env.task.build(spec)
    env.control.configure(spec)
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_WARMSTART
    spec.delete(spec.sensor(CONTACT_SENSOR))
    model = spec.compile()
    if model.nsensordata != 0 or mujoco.mj_stateSize(model, ROW_STATE) != mujoco.mj_stateSize(
        env.model, ROW_STATE
    ):
        raise RuntimeError("the model without the sensor differs beyond the sensor")
    return model


def sensor_cost(num_envs: int, steps: int, repeat: int, threads: int | None) -> dict[str, float]:
    """Microseconds per env step (one arm) of impedance's physics with and without its contact
    sensor: the native env's recorded physics (`BatchReplay`) through batches of the two
    models, rounds interleaved, the best of each."""
    env_id, kwargs = CASES["impedance"]
    replay = BatchReplay(num_envs, steps, env_id, threads, **kwargs)
    plain = without_contact_sensor(cast(ArmEnv, gym.make(env_id, **kwargs).unwrapped))
    with_sensor = replay.batch()
    without = replay.batch([plain] * num_envs)
    rates = [(replay.run(with_sensor), replay.run(without)) for _ in range(repeat)]
    best_with, best_without = (max(column) for column in zip(*rates, strict=True))
    return {
        "with_sensor_us": 1e6 / best_with,
        "without_sensor_us": 1e6 / best_without,
        "sensor_us": 1e6 / best_with - 1e6 / best_without,
    }


# ----------------------------------------------------------------------------------- main
#: --quick's sizes (a smoke run).
QUICK = {"envs": [1, 16], "steps": 60, "repeat": 2}


def parser() -> argparse.ArgumentParser:
    result = common.parser(__doc__)  # --json FILE, --quick
    result.add_argument("--envs", type=int, nargs="+", default=[1, 4, 16])
    result.add_argument("--steps", type=int, default=300)
    result.add_argument("--repeat", type=int, default=8, help="rounds; the best of each is kept")
    result.add_argument("--threads", type=int, default=None, help="num_threads (default: env's)")
    result.add_argument("--cases", nargs="+", choices=list(CASES), default=list(CASES))
    result.add_argument("--parts", action="store_true", help="where the native env's time goes")
    result.add_argument("--sensor-cost", action="store_true", help="impedance's contact sensor")
    result.add_argument("--plot", default=None)
    return result


def main(argv: list[str] | None = None) -> None:
    args = common.parse(parser(), argv, quick=QUICK)
    rows: list[dict[str, Any]] = []
    parts: list[dict[str, Any]] = []
    for name in args.cases:
        env_id, kwargs = CASES[name]
        async_rate = max(
            throughput(
                gym.make_vec(env_id, num_envs=2, vectorization_mode="async", **kwargs), args.steps
            )
            for _ in range(min(args.repeat, 3))
        )
        print(f"\n{name} ({env_id} {kwargs}): AsyncVectorEnv, 2 workers: {async_rate:.0f}")
        print(
            "| N | threads | ceiling (batch rollout) | native | native / ceiling "
            "| SyncVectorEnv | native / sync | native / async(2) |"
        )
        print("|---|---|---|---|---|---|---|---|")
        for n in args.envs:
            replay = BatchReplay(n, args.steps, env_id, args.threads, **kwargs)
            physics = replay.batch()
            # Rounds alternate the measurements, so that a burst of load elsewhere (this
            # machine is shared) hits them alike; the best of each is kept.
            rounds = [
                (
                    replay.run(physics),
                    throughput(native(n, env_id, args.threads, **kwargs), args.steps),
                    throughput(sync(n, env_id, **kwargs), args.steps),
                )
                for _ in range(args.repeat)
            ]
            ceiling_rate, native_rate, sync_rate = (
                max(column) for column in zip(*rounds, strict=True)
            )
            row = {
                "env": name,
                "env_id": env_id,
                "num_envs": n,
                "threads": replay.nthread,
                "ceiling": ceiling_rate,
                "native": native_rate,
                "sync": sync_rate,
                "async2": async_rate,
            }
            rows.append(row)
            print(
                f"| {n} | {replay.nthread} | {ceiling_rate:.0f} | {native_rate:.0f} "
                f"| {native_rate / ceiling_rate:.2f} | {sync_rate:.0f} "
                f"| {native_rate / sync_rate:.2f} | {native_rate / async_rate:.2f} |",
                flush=True,
            )
        if args.parts:
            print(f"\n{name}: where the native env's time goes (us per arm and env step)")
            print("| N | " + " | ".join(PARTS) + " |")
            print("|---|" + "---|" * len(PARTS))
            for n in args.envs:
                best: dict[str, float] | None = None
                for _ in range(args.repeat):
                    measured = native_parts(native(n, env_id, args.threads, **kwargs), args.steps)
                    if best is None or sum(measured.values()) < sum(best.values()):
                        best = measured
                assert best is not None
                parts.append({"env": name, "num_envs": n, **best})
                print(f"| {n} | " + " | ".join(f"{best[p]:.1f}" for p in PARTS) + " |")
    sensor = None
    if args.sensor_cost:
        n = max(args.envs)
        sensor = sensor_cost(n, args.steps, args.repeat, args.threads)
        print(
            f"\nimpedance's contact sensor at N={n}: {sensor['with_sensor_us']:.2f} us per env "
            f"step with it, {sensor['without_sensor_us']:.2f} without: "
            f"{sensor['sensor_us']:.2f} us"
        )
    # common's schema: rows (run_all reads their first row of 16 arms: reach's), the parts in
    # tables["parts"], the sensor's cost (or null) in values["sensor"].
    common.write_result(args, "vector", rows, tables={"parts": parts}, values={"sensor": sensor})
    if args.plot:
        plot(rows, args.plot)


def plot(rows: list[dict[str, Any]], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(row["env"] for row in rows))
    fig, axes = plt.subplots(1, len(names), figsize=(4.5 * len(names), 4), squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        mine = [row for row in rows if row["env"] == name]
        ns = [row["num_envs"] for row in mine]
        for key, label in (
            ("ceiling", "physics ceiling (batch rollout)"),
            ("native", "native vector env"),
            ("sync", "SyncVectorEnv"),
        ):
            ax.plot(ns, [row[key] for row in mine], marker="o", label=label)
        ax.axhline(mine[0]["async2"], ls="--", color="gray", label="AsyncVectorEnv, 2 workers")
        ax.set_xscale("log", base=2)
        ax.set_xlabel("number of envs N")
        ax.set_ylabel("env steps per second (total)")
        ax.set_title(f"{name}, torque mode")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=100)


# ------------------------------------ bench_scaling's ceiling (mujoco.rollout, ArmReach-v0)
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


def record_physics(num_envs: int, steps: int) -> list[tuple[list, np.ndarray, np.ndarray]]:
    """The physics of the native env's `throughput` run, step by step: which arms stepped (the
    others were autoreset), their states before the step and the controls they held."""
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
    """The rollout calls of bench_scaling's ceiling: per env step of the native run, the models,
    states and held controls of the arms that stepped, and a preallocated output."""
    env = cast(ArmEnv, gym.make(ENV_ID).unwrapped)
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
    """bench_scaling's ceiling: env steps/s of the physics alone, the very steps of the native
    env's run (ArmReach-v0) through `mujoco.rollout`, one call per env step (`nthread` as
    `Rollout` takes it, 0: the calling thread; inputs and outputs preallocated)."""
    return run_ceiling(prepare_ceiling(num_envs, steps), nthread)


if __name__ == "__main__":
    main()
