"""Where env.step's overhead goes: the env's own work and its task's, per env (torque mode).

    python benchmarks/bench_step_parts.py [--steps 1500] [--repeat 10] [--json FILE]

For every registered env id, `bench_env`'s overhead (env.step minus raw `mj_step` on the same
physics, best of `--repeat` rounds, which go over every case in turn) twice in one run: as the
env is, and with the task's per-step scoring replaced by a constant outcome (the reset's
observation, reward 0, an empty info). What is left then is the env's own work per step:
validating and applying the action, the task's inputs before the physics (impedance's pulses),
the split physics with the force stages the task reads at the final state, and the measured
state. The difference is what the task's observation, reward, info and flags cost at every
step, on top of the physics.
"""

from __future__ import annotations

import argparse
import json
import warnings
from typing import Any

import gymnasium as gym

# (bench_env: a sibling script; benchmarks/ is on sys.path when run)
from bench_env import round_timer, summary

from arm_envs import ENV_IDS
from arm_envs.tasks.base import StepOutcome


def without_task_scoring(env: gym.Env) -> None:
    """Make `env`'s steps return a constant outcome instead of the task's (see ArmEnv's
    `_task_outcome`, which every step calls where it is set)."""
    observation, _ = env.reset(seed=0)
    outcome: StepOutcome = (observation, 0.0, False, False, {})

    def constant(state: Any, data: Any, action: Any) -> StepOutcome:
        return outcome

    env._task_outcome = constant


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=1500)
    parser.add_argument("--repeat", type=int, default=10)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    rows = []
    print(
        "| env | overhead (us) | without the task's scoring (us) | the task's scoring (us) "
        "| the env's MuJoCo calls beyond raw mj_step (us) |"
    )
    print("|---|---|---|---|---|")
    timers = {}
    for env_id in ENV_IDS:
        timers[env_id, "whole"] = round_timer(env_id, "torque", args.steps)
        timers[env_id, "alone"] = round_timer(env_id, "torque", args.steps, without_task_scoring)
    # Round by round over every case (as bench_env does), so that a burst of load costs each
    # case a round, not all of them.
    rounds: dict[tuple[str, str], list] = {case: [] for case in timers}
    with warnings.catch_warnings():  # the wrapped env's checker sees the constant outcome
        warnings.simplefilter("ignore")
        for _ in range(args.repeat):
            for case, one_round in timers.items():
                rounds[case].append(one_round())
    for env_id in ENV_IDS:
        whole, alone = summary(rounds[env_id, "whole"]), summary(rounds[env_id, "alone"])
        row = {
            "env": env_id,
            "overhead_us": whole["overhead_us"],
            "without_task_scoring_us": alone["overhead_us"],
            "task_scoring_us": whole["overhead_us"] - alone["overhead_us"],
            "mujoco_calls_beyond_raw_us": whole["mujoco_calls_us"] - whole["raw_mj_step_us"],
        }
        rows.append(row)
        print(
            f"| {env_id} | {row['overhead_us']:.1f} | {row['without_task_scoring_us']:.1f} "
            f"| {row['task_scoring_us']:.1f} | {row['mujoco_calls_beyond_raw_us']:.1f} |",
            flush=True,
        )
    if args.json:
        with open(args.json, "w") as stream:
            json.dump(rows, stream, indent=2)


if __name__ == "__main__":
    main()
