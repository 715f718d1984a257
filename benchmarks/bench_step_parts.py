"""Where env.step's overhead goes: the env's own work, its limit monitor's and its task's, per
env (torque mode).

    python benchmarks/bench_step_parts.py [--steps 1500] [--repeat 10] [--json FILE] [--quick]

For every registered env id, `bench_env`'s overhead (env.step minus raw `mj_step` on the same
physics, best of `--repeat` rounds, which go over every case in turn) three times in one run:

- as the env is;
- without the task's work: its per-step scoring replaced by a constant outcome (the reset's
  observation, reward 0, an empty info) and its reads after every physics substep
  (`after_substeps`: impedance's contact forces) left out;
- without the limit monitor: `arm_envs.limits.LimitMonitor` replaced by one that records
  nothing and reports a constant (no violations), so that its copy of the state after every
  substep and its judgement after the step are left out (the empty calls to it remain).

The differences are what the task's observation, reward, info, flags and substep reads cost, and
what judging the limits at every substep costs, on top of the physics. What is left without both
is the env's own work per step: validating and applying the action, the task's inputs before the
physics (impedance's pulses), the physics one substep per call with the force stages the task
reads at the final state, and the measured state. Beside them: the env's physics calls beyond
raw `mj_step` (bench_env's replay of the env's split physics, a substep per call, minus raw
`mj_step(model, data, frame_skip)`), the price of stepping the substeps one by one from Python.

--json (benchmarks/common.py's schema): `rows` {env, overhead_us, without_task_scoring_us,
task_scoring_us, without_limit_monitor_us, limit_monitor_us, mujoco_calls_beyond_raw_us}.
"""

from __future__ import annotations

import argparse
import warnings
from typing import Any

import common  # bench_env, common: sibling modules (benchmarks/ is on sys.path when run)
import gymnasium as gym
from bench_env import round_timer, summary

from arm_envs import ENV_IDS
from arm_envs.limits import LIMIT_KEYS
from arm_envs.tasks.base import StepOutcome


def without_task_scoring(env: gym.Env) -> None:
    """Make `env`'s steps return a constant outcome instead of the task's (see ArmEnv's
    `_task_outcome`, which every step calls where it is set) and leave out the task's reads
    after every step (`_task_after_substeps`, its substeps' sensor readings), which only its
    outcome uses."""
    observation, _ = env.reset(seed=0)

    def constant(state: Any, data: Any, action: Any) -> StepOutcome:
        return observation, 0.0, False, False, {}  # a fresh info: the env adds to it

    env._task_outcome = constant
    env._task_after_substeps = None
    env._record_sensors = False


class _SilentMonitor:
    """A limit monitor that records nothing and always reports no violation."""

    def __init__(self) -> None:
        self._info = dict.fromkeys(LIMIT_KEYS, False)
        self._info["peak_joint_speed_ratio"] = 0.0

    def start(self) -> None:
        pass

    def record(self) -> None:
        pass

    def verdicts(self) -> _SilentMonitor:
        return self  # (as LimitVerdicts: its info and violation for arm 0)

    def info(self, arm: int) -> dict[str, Any]:
        return dict(self._info)

    def violation(self, arm: int, time: float) -> None:
        return None


def without_limit_monitor(env: gym.Env) -> None:
    """Replace `env`'s limit monitor (see ArmEnv's `step_physics` and `end_step`)."""
    env._limits = _SilentMonitor()


#: The cases measured per env id: (name, what `round_timer` is given to prepare the env).
CASES = (("whole", None), ("no_task", without_task_scoring), ("no_limits", without_limit_monitor))


#: --quick's sizes (a smoke run).
QUICK = {"steps": 300, "repeat": 3}


def parser() -> argparse.ArgumentParser:
    result = common.parser(__doc__)  # --json FILE, --quick
    result.add_argument("--steps", type=int, default=1500)
    result.add_argument("--repeat", type=int, default=10)
    return result


def main(argv: list[str] | None = None) -> None:
    args = common.parse(parser(), argv, quick=QUICK)
    rows = []
    print(
        "| env | overhead (us) | without the task's work (us) | the task's work (us) "
        "| without the limit monitor (us) | the limit monitor (us) "
        "| the env's physics calls beyond raw mj_step (us) |"
    )
    print("|---|---|---|---|---|---|---|")
    timers = {}
    for env_id in ENV_IDS:
        for name, prepare in CASES:
            timers[env_id, name] = round_timer(env_id, "torque", args.steps, prepare)
    # Round by round over every case (as bench_env does), so that a burst of load costs each
    # case a round, not all of them.
    rounds: dict[tuple[str, str], list] = {case: [] for case in timers}
    with warnings.catch_warnings():  # the wrapped env's checker sees the constant outcome
        warnings.simplefilter("ignore")
        for _ in range(args.repeat):
            for case, one_round in timers.items():
                rounds[case].append(one_round())
    for env_id in ENV_IDS:
        whole, no_task, no_limits = (summary(rounds[env_id, name]) for name, _ in CASES)
        row = {
            "env": env_id,
            "overhead_us": whole["overhead_us"],
            "without_task_scoring_us": no_task["overhead_us"],
            "task_scoring_us": whole["overhead_us"] - no_task["overhead_us"],
            "without_limit_monitor_us": no_limits["overhead_us"],
            "limit_monitor_us": whole["overhead_us"] - no_limits["overhead_us"],
            "mujoco_calls_beyond_raw_us": whole["mujoco_calls_us"] - whole["raw_mj_step_us"],
        }
        rows.append(row)
        print(
            f"| {env_id} | {row['overhead_us']:.1f} | {row['without_task_scoring_us']:.1f} "
            f"| {row['task_scoring_us']:.1f} | {row['without_limit_monitor_us']:.1f} "
            f"| {row['limit_monitor_us']:.1f} | {row['mujoco_calls_beyond_raw_us']:.1f} |",
            flush=True,
        )
    common.write_result(args, "step_parts", rows)


if __name__ == "__main__":
    main()
