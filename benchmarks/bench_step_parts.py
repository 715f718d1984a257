"""Where env.step's overhead goes: the env's own work, its limits' judgement and its task's
scoring, per env (torque mode).

    python benchmarks/bench_step_parts.py [--steps 1500] [--repeat 10] [--json FILE] [--quick]

For every registered env id, `bench_env`'s overhead (env.step minus raw `mj_step` on the same
physics, best of `--repeat` rounds, which go over every case in turn) three times in one run:

- as the env is;
- without the task's work: its `evaluate` replaced by a constant (the reset's observation,
  reward 0, an empty info);
- without the limits' judgement: `arm_envs.limits.judge` replaced by a stand-in that finds
  no violation (its every-substep comparisons left out; the records are still made).

The differences are what the task's observation, reward, info and flags cost, and what judging
the limits at every substep costs, on top of the physics. What is left without both is the env's
own work per step: validating and applying the action, the task's inputs before the physics
(impedance's pulses), the physics as a batch of one, the measured state. Beside them: the env's
physics calls beyond raw `mj_step` (bench_env's replay of the env's MuJoCo calls minus raw
`mj_step(model, data, frame_skip)`): the price of recording every substep in a batch rollout.

--json (benchmarks/common.py's schema): `rows` {env, overhead_us, without_task_scoring_us,
task_scoring_us, without_limit_monitor_us, limit_monitor_us, mujoco_calls_beyond_raw_us} (the
"limit_monitor" fields: the limits' judgement).
"""

from __future__ import annotations

import argparse
import warnings
from typing import TYPE_CHECKING, Any, cast

import common  # bench_env, common: sibling modules (benchmarks/ is on sys.path when run)
import numpy as np
from bench_env import round_timer, summary

from arm_envs import ENV_IDS
from arm_envs.limits import LIMIT_KEYS
from arm_envs.tasks.base import Evaluation

if TYPE_CHECKING:
    from arm_envs.env import ArmEnv
    from arm_envs.limits import LimitVerdicts


def without_task_scoring(env: ArmEnv) -> None:
    """Make `env`'s task evaluate every step to a constant (the reset's observation, reward 0,
    no info) instead of scoring it: what is left is the env's work around the task."""
    _, _ = env.reset(seed=0)
    task = env.task
    reset = task.evaluate(
        task.rows,
        env.state,
        None,
        None if not task.reads_sensors else np.zeros((1, 1, env.model.nsensordata)),
    )
    never = np.zeros(1, dtype=bool)

    def constant(rows: Any, state: Any, action: Any, sensordata: Any) -> Evaluation:
        # (the reward terms only, which a reset's info drops)
        info = {term: np.zeros(1) for term in task.reward_terms}
        return Evaluation(reset.observation, np.zeros(1), never, never, info)

    task.evaluate = constant  # type: ignore[method-assign]  # (this env's task only)


class _NoViolations:
    """Limit verdicts that find nothing (for `judge`'s stand-in)."""

    def __init__(self, arms: int) -> None:
        self._columns = {key: np.zeros(arms, dtype=bool) for key in LIMIT_KEYS}
        self._columns["peak_joint_speed_ratio"] = np.zeros(arms)

    def info(self, arm: int) -> dict[str, Any]:
        return {key: value[arm].item() for key, value in self._columns.items()}

    def columns(self) -> dict[str, np.ndarray]:
        return dict(self._columns)

    def violation(self, arm: int, time: float) -> None:
        return None


def without_limit_judging(env: ArmEnv) -> None:
    """Judge `env`'s limits by a stand-in that finds nothing, instead of `judge` (every
    substep's records against the joint ranges, speeds and torque limits)."""
    import arm_envs.env as env_module

    end_step = env.end_step

    def unjudged(action: Any, records: Any) -> Any:
        judge = env_module.judge
        # (_NoViolations: a stand-in with LimitVerdicts' methods)
        env_module.judge = lambda states, forces, limits: cast(
            "LimitVerdicts", _NoViolations(states.shape[0])
        )
        try:
            return end_step(action, records)
        finally:
            env_module.judge = judge

    env.end_step = unjudged  # type: ignore[method-assign]  # (this env only: a stand-in)


#: The cases measured per env id: (name, what `round_timer` is given to prepare the env).
CASES = (("whole", None), ("no_task", without_task_scoring), ("no_limits", without_limit_judging))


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
        "| without the limits' judgement (us) | the limits' judgement (us) "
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
                assert one_round is not None  # (every env id offers torque control)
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
