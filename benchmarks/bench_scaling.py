"""Scaling: env steps/s, IK solves/s and evaluation episodes/s against N envs and threads.

    python benchmarks/bench_scaling.py [--quick] [--json FILE] [--plot PNG]
        [--envs 1 2 4 8 16 32] [--threads 1 2] [--env-steps 9600] [--repeat 2]
        [--ik-targets 1000] [--ik-batches 1 10 100 1000] [--ik-workers 2]
        [--eval-envs 1 4 16] [--eval-rounds 3] [--policies ik joint_trajectory]

(a) Env steps/s: the native vector env, `gym.make_vec("ArmReach-v0", num_envs=N,
    vectorization_mode="vector_entry_point")` in torque mode with random actions (it steps its
    sub-envs in turn on the calling thread, each through its own `step`, every physics substep
    judged), next to the physics ceiling on each of T threads: `mujoco.rollout` stepping the same
    N arms frame_skip substeps per env step with the same actions, no Python in between
    (bench_vector.ceiling; one thread is `Rollout(nthread=0)`, the calling thread). Each N steps
    `--env-steps` env steps in total (at least 50 vector steps).
(b) IK solves/s: `solve_ik_batch` (position IK, 1e-4 m) over `--ik-targets` FK-of-random-
    configuration targets (bench_ik.random_poses, seed 0, from HOME_QPOS) in calls of N targets;
    then the same targets shared out over T worker threads (concurrent.futures, one `Arm` per
    thread, as ik.py requires) and over a pool of `--ik-workers` processes (spawned and warmed up
    before the clock starts; the targets travel to the workers inside the timed part). MuJoCo's
    Python calls hold the GIL, so the thread rows show how much of that is left to overlap.
(c) Evaluation episodes/s: each classical policy in `--policies` (built by baselines.make_policy
    on a single ArmReach-v0 env) drives the native vector env of N envs, one batched predict over
    the N observations per step, for `--eval-rounds` 150-step episodes per env (the autoreset
    step included); for N = 1 also the single-env loop of baselines.evaluate.run_episode.

Every rate is the best of `--repeat` runs (the machine is shared; the best is the least
disturbed). Prints Markdown tables; --json writes every number, --plot a PNG of the three.
A part that raises is reported (its error in the JSON, exit status 1) and the others still run.

--json (benchmarks/common.py's schema): `rows` (a) {num_envs, vector_steps, ceiling: {threads T
as a string: env steps/s}, native}; `tables` {ik_batch: (b) {batch_size, calls, solves_per_s,
success}, ik_workers: (b) {kind ("threads" or "processes"), workers, solves_per_s},
evaluation: (c) {policy, loop, num_envs, episodes, episodes_per_s}}; `values` {env_id,
control_mode, threads, rollout_nthread, ik_targets, ik_method, plot (the PNG written, else
null)}; `errors` {part: "Type: message"} for a part that raised (its rows empty).
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import common  # sibling modules (benchmarks/ is on sys.path when run)
import gymnasium as gym
import numpy as np
from bench_ik import random_poses
from bench_vector import ENV_ID, ceiling, rollout_threads, throughput

import arm_envs  # noqa: F401  (registers the ids)
from arm_envs.ik import solve_ik_batch
from arm_envs.robot import Arm

CONTROL_MODE = "torque"

FULL = {
    "envs": [1, 2, 4, 8, 16, 32],
    "threads": [1, 2],
    "env_steps": 9600,
    "repeat": 2,
    "ik_targets": 1000,
    "ik_batches": [1, 10, 100, 1000],
    "ik_workers": 2,
    "eval_envs": [1, 4, 16],
    "eval_rounds": 3,
    "policies": ["ik", "joint_trajectory"],
}
#: --quick's sizes (a smoke run); the defaults are FULL's.
QUICK = {
    "envs": [1, 4, 16],
    "env_steps": 800,
    "repeat": 1,
    "ik_targets": 200,
    "ik_batches": [1, 10, 200],
    "eval_envs": [1, 4],
    "eval_rounds": 1,
}


def make_native(num_envs: int) -> gym.vector.VectorEnv:
    """The native vector env of `num_envs` arms, in torque mode."""
    return gym.make_vec(
        ENV_ID,
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        control_mode=CONTROL_MODE,
    )


# ----------------------------------------------------------------------- (a) env steps
def env_scaling(
    envs: Sequence[int], threads: Sequence[int], env_steps: int, repeat: int
) -> dict[str, Any]:
    rows = []
    for n in envs:
        steps = max(50, env_steps // n)
        row: dict[str, Any] = {"num_envs": n, "vector_steps": steps, "ceiling": {}}
        for t in threads:
            nthread = rollout_threads(t)
            row["ceiling"][str(t)] = common.best_rate(
                repeat,
                lambda n=n, s=steps, k=nthread: ceiling(n, s, k),  # type: ignore[misc]  # (mypy cannot type a lambda's default arguments)
            )
        row["native"] = common.best_rate(repeat, lambda n=n, s=steps: throughput(make_native(n), s))  # type: ignore[misc]  # (mypy cannot type a lambda's default arguments)
        rows.append(row)
        print(f"  env steps: N={n} done", file=sys.stderr, flush=True)
    return {
        "env_id": ENV_ID,
        "control_mode": CONTROL_MODE,
        "threads": list(threads),
        "rollout_nthread": {str(t): rollout_threads(t) for t in threads},
        "rows": rows,
    }


def env_table(result: dict[str, Any]) -> str:
    threads = result["threads"]
    headers = ["N"]
    headers += [f"ceiling, {t} thread{'s' if t > 1 else ''}" for t in threads]
    headers += ["native (one thread)"]
    headers += [f"native / ceiling T={t}" for t in threads]
    lines = [
        f"Env steps/s (total over N envs), {result['env_id']}, {result['control_mode']} mode; "
        "ceiling: mujoco.rollout, 1 thread = Rollout(nthread=0), the calling thread; the native "
        "env steps its sub-envs in turn on the calling thread.",
        "",
        "| " + " | ".join(headers) + " |",
        "|" + "---|" * len(headers),
    ]
    for row in result["rows"]:
        cells = [str(row["num_envs"])]
        cells += [f"{row['ceiling'][str(t)]:.0f}" for t in threads]
        cells += [f"{row['native']:.0f}"]
        cells += [f"{row['native'] / row['ceiling'][str(t)]:.2f}" for t in threads]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


# ----------------------------------------------------------------------- (b) IK solves
def _solve_share(arm: Arm, targets: np.ndarray) -> int:
    """Position IK for every target (one batch call); the number that converged."""
    return int(solve_ik_batch(arm, targets).converged.sum())


_WORKER_ARM: Arm | None = None  # each pool process's own Arm (built by _init_worker)


def _init_worker(ready: Any) -> None:
    global _WORKER_ARM
    _WORKER_ARM = Arm.from_xml()
    solve_ik_batch(_WORKER_ARM, np.array([[0.5, 0.0, 0.6]]))  # warm the solver cache
    ready.wait(timeout=120)  # all workers (and the parent) meet here: the pool is up


def _solve_in_worker(targets: np.ndarray) -> int:
    assert _WORKER_ARM is not None, "_init_worker did not run"
    return _solve_share(_WORKER_ARM, targets)


def ik_scaling(
    count: int, batches: Sequence[int], threads: Sequence[int], processes: int, repeat: int
) -> dict[str, Any]:
    arm = Arm.from_xml()
    _, positions, _ = random_poses(arm, count, seed=0)
    solve_ik_batch(arm, positions[:20])  # warm up (solver buffers), untimed
    expected = _solve_share(arm, positions)  # what every split of the work must converge on

    def check(converged: int, how: str) -> None:
        if converged != expected:
            raise RuntimeError(f"IK {how} converged on {converged} targets, one call on {expected}")

    batch_rows = []
    for size in [b for b in batches if b <= count]:
        chunks = [positions[i : i + size] for i in range(0, count, size)]
        seconds, converged = common.best_seconds(
            repeat,
            lambda chunks=chunks: sum(_solve_share(arm, chunk) for chunk in chunks),  # type: ignore[misc]  # (mypy cannot type a lambda's default arguments)
        )
        check(converged, f"in batches of {size}")
        batch_rows.append(
            {
                "batch_size": size,
                "calls": len(chunks),
                "solves_per_s": count / seconds,
                "success": converged / count,
            }
        )

    worker_rows = []
    pool: ThreadPoolExecutor | multiprocessing.pool.Pool  # (threads, then processes)
    for t in threads:
        arms = [Arm.from_xml() for _ in range(t)]  # ik.py: one Arm per thread
        for worker_arm in arms:
            solve_ik_batch(worker_arm, positions[:5])  # warm each arm's solver, untimed
        shares = np.array_split(positions, t)
        # Starting the threads (~0.1 ms) is inside the clock: negligible next to the solves.
        with ThreadPoolExecutor(max_workers=t) as pool:
            seconds, converged = common.best_seconds(
                repeat,
                lambda pool=pool, arms=arms, shares=shares: sum(  # type: ignore[misc]  # (mypy cannot type a lambda's default arguments)
                    pool.map(_solve_share, arms, shares)
                ),
            )
        check(converged, f"on {t} threads")
        worker_rows.append({"kind": "threads", "workers": t, "solves_per_s": count / seconds})
    if processes >= 1:
        # spawn: a clean interpreter per worker (no forked MuJoCo thread pools or locks).
        context = multiprocessing.get_context("spawn")
        ready = context.Barrier(processes + 1)
        shares = np.array_split(positions, processes)
        with context.Pool(processes, initializer=_init_worker, initargs=(ready,)) as pool:
            ready.wait(timeout=120)  # every worker has imported, built its Arm and warmed up
            seconds, converged = common.best_seconds(
                repeat, lambda: sum(pool.map(_solve_in_worker, shares, chunksize=1))
            )
        check(converged, f"in {processes} processes")
        worker_rows.append(
            {"kind": "processes", "workers": processes, "solves_per_s": count / seconds}
        )
    print("  IK done", file=sys.stderr, flush=True)
    return {
        "targets": count,
        "method": "solve_ik_batch, position IK to 1e-4 m, from HOME_QPOS",
        "batch_rows": batch_rows,
        "worker_rows": worker_rows,
    }


def ik_table(result: dict[str, Any]) -> str:
    lines = [
        f"IK solves/s, {result['method']}, {result['targets']} random reachable targets.",
        "",
        "| batch size N | calls | solves/s | us per solve | success |",
        "|---|---|---|---|---|",
    ]
    for row in result["batch_rows"]:
        lines.append(
            f"| {row['batch_size']} | {row['calls']} | {row['solves_per_s']:.0f} "
            f"| {1e6 / row['solves_per_s']:.1f} | {100 * row['success']:.1f} % |"
        )
    one_thread = next((r["solves_per_s"] for r in result["worker_rows"] if r["workers"] == 1), None)
    lines += [
        "",
        "| parallel | workers | solves/s | vs 1 thread |",
        "|---|---|---|---|",
    ]
    for row in result["worker_rows"]:
        speedup = "" if one_thread is None else f"{row['solves_per_s'] / one_thread:.2f}x"
        lines.append(
            f"| {row['kind']} | {row['workers']} | {row['solves_per_s']:.0f} | {speedup} |"
        )
    return "\n".join(lines)


# ----------------------------------------------------------------------- (c) evaluation
def _vector_episodes(policy_name: str, num_envs: int, rounds: int) -> tuple[float, int]:
    """(episodes/s, episodes) of `policy_name` on the native vector env of N envs."""
    from baselines import make_policy

    single = gym.make(ENV_ID, control_mode=CONTROL_MODE)
    policy = make_policy(policy_name, single)
    vec = make_native(num_envs)
    assert single.spec is not None and single.spec.max_episode_steps is not None  # (registered)
    episode_steps = single.spec.max_episode_steps
    single.close()
    obs, _ = vec.reset(seed=0)
    starts = np.ones(num_envs, dtype=bool)
    ended = np.zeros(num_envs, dtype=bool)
    episodes = 0
    # NEXT_STEP autoreset: a row that ended is reset by the next step (its action ignored), so
    # each episode takes episode_steps + 1 calls; the last one's reset step is not needed.
    calls = rounds * (episode_steps + 1) - 1
    started = time.perf_counter()
    for _ in range(calls):
        actions, _ = policy.predict(obs, episode_start=starts, deterministic=True)
        obs, _, terminated, truncated, _ = vec.step(actions)
        starts = ended  # rows reset by this step start an episode at the next predict
        ended = terminated | truncated
        episodes += int(ended.sum())
    elapsed = time.perf_counter() - started
    vec.close()
    return episodes / elapsed, episodes


def _single_loop_episodes(policy_name: str, episodes: int) -> float:
    """Episodes/s of baselines.evaluate's own loop (run_episode) on one env."""
    from baselines import make_policy
    from baselines.evaluate import run_episode

    env = gym.make(ENV_ID, control_mode=CONTROL_MODE)
    policy = make_policy(policy_name, env)
    started = time.perf_counter()
    for seed in range(episodes):
        run_episode(env, policy, seed=seed, record=False)
    elapsed = time.perf_counter() - started
    env.close()
    return episodes / elapsed


def eval_scaling(
    policies: Sequence[str], envs: Sequence[int], rounds: int, repeat: int
) -> dict[str, Any]:
    rows = []
    for name in policies:
        if 1 in envs:
            rate = common.best_rate(repeat, lambda name=name: _single_loop_episodes(name, rounds))  # type: ignore[misc]  # (mypy cannot type a lambda's default arguments)
            rows.append(
                {
                    "policy": name,
                    "loop": "single env (run_episode)",
                    "num_envs": 1,
                    "episodes": rounds,
                    "episodes_per_s": rate,
                }
            )
        for n in envs:
            measured = [_vector_episodes(name, n, rounds) for _ in range(repeat)]
            rate, count = max(measured, key=lambda m: m[0])
            rows.append(
                {
                    "policy": name,
                    "loop": "native vector env, batched predict",
                    "num_envs": n,
                    "episodes": count,
                    "episodes_per_s": rate,
                }
            )
        print(f"  evaluation: {name} done", file=sys.stderr, flush=True)
    return {
        "env_id": ENV_ID,
        "control_mode": CONTROL_MODE,
        "rows": rows,
    }


def eval_table(result: dict[str, Any]) -> str:
    single = {
        r["policy"]: r["episodes_per_s"] for r in result["rows"] if r["loop"].startswith("single")
    }
    lines = [
        f"Evaluation episodes/s, {result['env_id']} ({result['control_mode']} mode, 150 steps "
        "an episode).",
        "",
        "| policy | loop | N envs | episodes | episodes/s | vs single-env loop |",
        "|---|---|---|---|---|---|",
    ]
    for row in result["rows"]:
        reference = single.get(row["policy"])
        ratio = "" if reference is None else f"{row['episodes_per_s'] / reference:.2f}x"
        lines.append(
            f"| {row['policy']} | {row['loop']} | {row['num_envs']} "
            f"| {row['episodes']} | {row['episodes_per_s']:.1f} | {ratio} |"
        )
    return "\n".join(lines)


# ----------------------------------------------------------------------- report
def integer_ticks(ax: Any, values: Sequence[int]) -> None:
    """Ticks at exactly the measured values, written as plain integers (not 2^k)."""
    ax.set_xticks(list(values), [str(v) for v in values])
    ax.minorticks_off()


def plot(results: dict[str, Any], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    env = results["env_steps"]
    ax = axes[0, 0]
    ns = [r["num_envs"] for r in env["rows"]]
    # One colour per thread count of the ceiling (dashed); the native env (solid) runs on one.
    colours = {str(t): f"C{i}" for i, t in enumerate(env["threads"])}
    for t in env["threads"]:
        ax.plot(
            ns,
            [r["ceiling"][str(t)] for r in env["rows"]],
            ls="--",
            marker="s",
            color=colours[str(t)],
            label=f"physics ceiling, {t} thread{'s' if t > 1 else ''}",
        )
    ax.plot(
        ns,
        [r["native"] for r in env["rows"]],
        marker="o",
        color=colours.get("1", "black"),
        label="native vector env (one thread)",
    )
    ax.set_xscale("log", base=2)
    integer_ticks(ax, ns)
    ax.set_xlabel("N envs")
    ax.set_ylabel("env steps/s (total)")
    ax.set_title(f"(a) {env['env_id']} stepping, {env['control_mode']} mode")

    ik = results["ik"]
    ax = axes[0, 1]
    sizes = [r["batch_size"] for r in ik["batch_rows"]]
    ax.plot(sizes, [r["solves_per_s"] for r in ik["batch_rows"]], marker="o", label="one thread")
    ax.set_xscale("log")
    integer_ticks(ax, sizes)
    ax.set_xlabel("targets per solve_ik_batch call")
    ax.set_ylabel("IK solves/s")
    ax.set_title(f"(b) position IK by batch size ({ik['targets']} targets)")

    ax = axes[1, 0]
    for kind, marker in (("threads", "o"), ("processes", "s")):
        rows = [r for r in ik["worker_rows"] if r["kind"] == kind]
        if rows:
            ax.plot(
                [r["workers"] for r in rows],
                [r["solves_per_s"] for r in rows],
                marker=marker,
                label=kind,
            )
    integer_ticks(ax, sorted({r["workers"] for r in ik["worker_rows"]}))
    ax.set_xlabel("workers")
    ax.set_ylabel("IK solves/s")
    ax.set_title("(b) position IK over workers")

    evaluation = results["evaluation"]
    ax = axes[1, 1]
    eval_ns: set[int] = set()
    for name in dict.fromkeys(r["policy"] for r in evaluation["rows"]):
        rows = [r for r in evaluation["rows"] if r["policy"] == name]
        group = [r for r in rows if not r["loop"].startswith("single")]
        eval_ns.update(r["num_envs"] for r in group)
        (line,) = ax.plot(
            [r["num_envs"] for r in group],
            [r["episodes_per_s"] for r in group],
            marker="o",
            label=name,
        )
        color = line.get_color()  # one colour per policy
        for r in rows:
            if r["loop"].startswith("single"):
                ax.plot(
                    [1], [r["episodes_per_s"]], marker="x", ms=10, ls="", color=color or "black"
                )
    ax.plot([], [], marker="x", ls="", color="gray", label="single-env loop (run_episode)")
    ax.set_xscale("log", base=2)
    integer_ticks(ax, sorted(eval_ns))
    ax.set_xlabel("N envs")
    ax.set_ylabel("episodes/s")
    ax.set_title("(c) evaluation, batched predict on the native vector env")

    for ax in axes.flat:
        ax.grid(alpha=0.3)
        ax.set_ylim(bottom=0)
        ax.legend(fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def parser() -> argparse.ArgumentParser:
    result = common.parser(__doc__)  # --json FILE, --quick
    result.add_argument("--plot", default=None, help="write the plot (PNG) here")
    result.add_argument("--envs", type=int, nargs="+", help="N envs for the env steps")
    result.add_argument(
        "--threads", type=int, nargs="+", help="thread counts T (the ceiling's, the IK workers')"
    )
    result.add_argument("--env-steps", type=int, help="env steps in total per N")
    result.add_argument("--repeat", type=int, help="runs per measurement (best kept)")
    result.add_argument("--ik-targets", type=int, help="number of random IK targets")
    result.add_argument("--ik-batches", type=int, nargs="+", help="targets per batch call")
    result.add_argument("--ik-workers", type=int, help="processes of the IK process pool (0: none)")
    result.add_argument("--eval-envs", type=int, nargs="+", help="N envs for the evaluation")
    result.add_argument("--eval-rounds", type=int, help="episodes per env in the evaluation")
    result.add_argument("--policies", nargs="+", help="classical policies for the evaluation")
    result.set_defaults(**FULL)
    return result


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    arguments = parser()
    args = common.parse(arguments, argv, quick=QUICK)
    positive = {
        "--envs": args.envs,
        "--threads": args.threads,
        "--ik-batches": args.ik_batches,
        "--eval-envs": args.eval_envs,
        "--env-steps": [args.env_steps],
        "--repeat": [args.repeat],
        "--ik-targets": [args.ik_targets],
        "--eval-rounds": [args.eval_rounds],
    }
    for flag, values in positive.items():
        if min(values) < 1:
            arguments.error(f"{flag} must be >= 1, got {values}")
    if args.ik_workers < 0:
        arguments.error(f"--ik-workers must be >= 0, got {args.ik_workers}")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    results: dict[str, Any] = {}
    sections: list[tuple[str, Callable[[], dict[str, Any]], Callable[[dict[str, Any]], str]]] = [
        (
            "env_steps",
            lambda: env_scaling(args.envs, args.threads, args.env_steps, args.repeat),
            env_table,
        ),
        (
            "ik",
            lambda: ik_scaling(
                args.ik_targets, args.ik_batches, args.threads, args.ik_workers, args.repeat
            ),
            ik_table,
        ),
        (
            "evaluation",
            lambda: eval_scaling(args.policies, args.eval_envs, args.eval_rounds, args.repeat),
            eval_table,
        ),
    ]
    failed = []
    for name, measure, table in sections:
        # One broken part (say, a policy that no longer builds) leaves the others measured.
        try:
            results[name] = measure()
        except Exception as error:
            traceback.print_exc()
            results[name] = {"error": f"{type(error).__name__}: {error}"}
            failed.append(name)
            print(f"{name}: FAILED ({results[name]['error']})\n", flush=True)
            continue
        print(table(results[name]) + "\n", flush=True)
    plotted = None
    if args.plot and not failed:
        plot(results, args.plot)
        plotted = args.plot
        print(f"Plot: {args.plot}")
    elif args.plot:
        print(f"No plot: {', '.join(failed)} failed")
    env, ik = results["env_steps"], results["ik"]
    common.write_result(
        args,
        "scaling",
        env.get("rows", []),
        tables={
            "ik_batch": ik.get("batch_rows", []),
            "ik_workers": ik.get("worker_rows", []),
            "evaluation": results["evaluation"].get("rows", []),
        },
        values={
            "env_id": ENV_ID,
            "control_mode": CONTROL_MODE,
            "threads": args.threads,
            "rollout_nthread": env.get("rollout_nthread"),
            "ik_targets": args.ik_targets,
            "ik_method": ik.get("method"),
            "plot": plotted,
        },
        errors={name: results[name]["error"] for name in failed},
    )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
