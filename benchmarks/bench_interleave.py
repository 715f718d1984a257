"""What Python between physics steps costs: a fixed numpy snippet alone and between `mj_step`s.

    python benchmarks/bench_interleave.py [--steps 250] [--repeat 40] [--json FILE] [--quick]

For every registered env id (torque mode), the physics of one recorded episode (as `bench_env`
records it: the env's controls, applied forces and start state) is replayed through `mj_step`
alone, and again with a fixed snippet of numpy work after every step (an addition, a product, a
concatenation and a small dict: four calls of the kind an env step makes). The snippet is also
timed alone, in a warm loop. What it adds to the physics loop, against what it costs alone, is
the price of running Python between two physics steps, which `env.step`'s overhead pays: each
evicts the other's code and data from the caches and the branch predictors. Best of `--repeat`
rounds, the three alternating.

--json (benchmarks/common.py's schema): `rows` {env, raw_mj_step_us, snippet_alone_us,
added_between_steps_us, ratio (added / alone)}.
"""

from __future__ import annotations

import argparse
import time
from typing import TYPE_CHECKING, cast

import common  # sibling modules (benchmarks/ is on sys.path when run)
import gymnasium as gym
import mujoco
import numpy as np
from bench_env import record

from arm_envs import ENV_IDS

if TYPE_CHECKING:
    from arm_envs.env import ArmEnv

_ARRAYS = [np.random.default_rng(0).random(20) for _ in range(3)]


def snippet() -> dict[str, float]:
    """Four numpy calls and a dict, like a small task's scoring."""
    a, b, c = _ARRAYS
    total = a + b
    product = total * c
    joined = np.concatenate((total, product))
    return {"first": float(joined[0]), "last": float(joined[-1])}


def bench(env_id: str, steps: int, repeat: int) -> dict[str, str | float]:
    wrapped = gym.make(env_id, control_mode="torque")
    env = cast("ArmEnv", wrapped.unwrapped)
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, *env.action_space.shape))
    starts, controls, forces = record(env, actions.astype(np.float32), steps)
    model, frame_skip = env.model, env.frame_skip
    data = mujoco.MjData(model)
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS

    def physics(with_snippet: bool) -> float:
        mujoco.mj_setState(model, data, starts[0], full)
        started = time.perf_counter()
        for i in range(steps):
            data.ctrl[:] = controls[i]
            data.xfrc_applied[:] = forces[i]
            mujoco.mj_step(model, data, frame_skip)
            if with_snippet:
                snippet()
        return (time.perf_counter() - started) / steps

    def alone() -> float:
        started = time.perf_counter()
        for _ in range(steps):
            snippet()
        return (time.perf_counter() - started) / steps

    cases = {"raw": lambda: physics(False), "interleaved": lambda: physics(True), "warm": alone}
    raw, interleaved, warm = map(min, common.rounds(cases, repeat).values())
    return {
        "env": env_id,
        "raw_mj_step_us": raw * 1e6,
        "snippet_alone_us": warm * 1e6,
        "added_between_steps_us": (interleaved - raw) * 1e6,
        "ratio": (interleaved - raw) / warm,
    }


#: --quick's sizes (a smoke run).
QUICK = {"steps": 100, "repeat": 5}


def parser() -> argparse.ArgumentParser:
    result = common.parser(__doc__)  # --json FILE, --quick
    result.add_argument("--steps", type=int, default=250)
    result.add_argument("--repeat", type=int, default=40)
    return result


def main(argv: list[str] | None = None) -> None:
    args = common.parse(parser(), argv, quick=QUICK)
    rows = []
    print(
        "| env | raw mj_step (us/step) | the snippet alone (us) "
        "| what it adds between steps (us) | ratio |"
    )
    print("|---|---|---|---|---|")
    for env_id in ENV_IDS:
        row = bench(env_id, args.steps, args.repeat)
        rows.append(row)
        print(
            f"| {env_id} | {row['raw_mj_step_us']:.1f} | {row['snippet_alone_us']:.2f} "
            f"| {row['added_between_steps_us']:.2f} | {row['ratio']:.1f} |",
            flush=True,
        )
    common.write_result(args, "interleave", rows)


if __name__ == "__main__":
    main()
