"""env.step cost next to raw mj_step on the same model, in the same process.

    python benchmarks/bench_env.py [--steps 1500] [--repeat 10] [--json FILE] [--quick]

For every registered env id and control mode: raw `mj_step(model, data, nstep=frame_skip)` per
env step, replaying the very controls, applied forces and start states of an env run;
`env.unwrapped.step` (the env itself); `gym.make(...)` with its default wrappers (TimeLimit,
OrderEnforcing, PassiveEnvChecker); the overhead per step (unwrapped minus raw mj_step: the
issue's figure); the env's own physics calls replayed alone, as the env makes them (a batch of
one: one `mujoco.batch` rollout recording every substep, the final state's mj_step1, plus the
actuation stage where the task reads joint torques), and so the Python work alone (unwrapped
minus those: the action, the measurement, the scoring, the limits' judgement); and `reset`
cost. Gymnasium's Reacher-v5 is measured the same way in the
same run, for scale.
Episodes run to their registered length; only the steps are timed (resets are reported apart).
Actions are pre-sampled so that sampling is not timed. Raw and env timings alternate in
`--repeat` short rounds of `--steps` steps and the best round of each is kept: the noise of a
shared VM comes in bursts, which many short rounds leave out and a few long ones average in.
The rounds go over every case in turn (the first round of every env and mode, then the second,
...), so that a burst lasting seconds costs each case a round, not all of its rounds.

--json (benchmarks/common.py's schema): `rows` {env, mode ("(its own)" for Reacher-v5),
raw_mj_step_us, env_step_us, wrapped_step_us, overhead_us, mujoco_calls_us, python_us,
env_steps_per_s, raw_steps_per_s, reset_us}.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, cast

import common  # a sibling module (benchmarks/ is on sys.path when run)
import gymnasium as gym
import mujoco
import numpy as np

from arm_envs import ENV_IDS

if TYPE_CHECKING:
    from arm_envs.env import ArmEnv

MODES = ("torque", "joint_position", "ee_delta")


def record(
    env: ArmEnv, actions: np.ndarray, episode: int
) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Step `env` through `actions` (a reset every `episode` steps, the first with seed 0) and
    keep its start states and the controls and applied forces the physics saw at every step.
    (An ArmEnv, or a Gymnasium MujocoEnv: the model, data and frame_skip are all it reads.)"""
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    starts, controls, forces = [], [], []
    for i, action in enumerate(actions):
        if i % episode == 0:
            env.reset(seed=0 if i == 0 else None)
            start = np.empty(mujoco.mj_stateSize(env.model, full))
            mujoco.mj_getState(env.model, env.data, start, full)
            starts.append(start)
        env.step(action)
        controls.append(env.data.ctrl.copy())
        forces.append(env.data.xfrc_applied.copy())
    return starts, np.array(controls), np.array(forces)


#: Gymnasium's own MuJoCo env, measured alongside for scale (its issue-quoted overhead: ~14 us).
REFERENCE_ENV = "Reacher-v5"


#: One round's timings, seconds: raw mj_step, the env's physics calls, env.step and the wrapped
#: env's step (each per step), and reset.
Round = tuple[float, float, float, float, float]


def bench(
    env_id: str,
    mode: str | None,
    steps: int,
    repeat: int = 3,
    prepare: Callable[[ArmEnv], None] | None = None,
) -> dict[str, float] | None:
    """Timings of `env_id` in control `mode` (None: the env's only mode), the best of `repeat`
    rounds, or None if the env does not offer the mode (see `round_timer`)."""
    one_round = round_timer(env_id, mode, steps, prepare)
    return None if one_round is None else summary([one_round() for _ in range(repeat)])


def round_timer(
    env_id: str,
    mode: str | None,
    steps: int,
    prepare: Callable[[ArmEnv], None] | None = None,
) -> Callable[[], Round] | None:
    """A function that times one round of `env_id` in control `mode` (None: the env's only
    mode), or None if the env does not offer the mode. `prepare`, if given, is called with the
    unwrapped env before anything is recorded or timed (`bench_step_parts` changes what its
    step does so)."""
    try:
        wrapped = gym.make(env_id) if mode is None else gym.make(env_id, control_mode=mode)
    except ValueError:
        return None
    # (or Reacher-v5's MujocoEnv: only its model, data and frame_skip are read unguarded)
    env = cast("ArmEnv", wrapped.unwrapped)
    if prepare is not None:
        prepare(env)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(steps, *env.action_space.shape)).astype(np.float32)
    assert wrapped.spec is not None and wrapped.spec.max_episode_steps is not None  # (registered)
    episode = wrapped.spec.max_episode_steps

    # The raw baseline replays the physics of one env run exactly: the same start states, the
    # same controls and applied forces at every step, through mj_step alone. Random torques drive
    # the arm into its joint limits, so stepping from rest with zero controls would time cheaper
    # physics than the env really runs.
    starts, controls, forces = record(env, actions, episode)

    # Only the steps are timed: resets (and the raw loop's state restores) happen between the
    # timed blocks, since `reset` is reported on its own ("reset_us") and is not part of the
    # per-step overhead the issue asks for.
    def raw() -> float:
        model, frame_skip = env.model, env.frame_skip
        data = mujoco.MjData(model)
        full = mujoco.mjtState.mjSTATE_FULLPHYSICS
        elapsed = 0.0
        for first in range(0, steps, episode):
            mujoco.mj_setState(model, data, starts[first // episode], full)
            started = time.perf_counter()
            for i in range(first, min(first + episode, steps)):
                data.ctrl[:] = controls[i]
                data.xfrc_applied[:] = forces[i]
                mujoco.mj_step(model, data, frame_skip)  # (positional: the cheapest call)
            elapsed += time.perf_counter() - started
        return elapsed / steps

    def same_calls() -> float:
        """The env's own physics calls per step, replayed without its Python: a batch of one
        (`arm_envs.physics.StepPhysics`): the state into the batch's row, one
        `mujoco.batch.Batch.rollout` of frame_skip substeps recording what the env records, the
        final state back into the data, its mj_step1 and, for tasks that read joint torques,
        its actuation stage. env.step minus this is the Python work alone."""
        from mujoco import batch as mujoco_batch

        from arm_envs.physics import ROW_STATE

        model, frame_skip = env.model, env.frame_skip
        data = mujoco.MjData(model)
        full = mujoco.mjtState.mjSTATE_FULLPHYSICS
        physics = mujoco_batch.Batch(model, nsim=1, nthread=1)
        physics.set_models([model])
        row = physics.state[0]
        record = env.physics.recorded
        out = physics.rollout(frame_skip, record=record)
        torques = env.task.reads_joint_torque
        elapsed = 0.0
        for first in range(0, steps, episode):
            mujoco.mj_setState(model, data, starts[first // episode], full)
            mujoco.mj_forward(model, data)  # as reset leaves the env's data
            started = time.perf_counter()
            for i in range(first, min(first + episode, steps)):
                data.ctrl[:] = controls[i]
                data.xfrc_applied[:] = forces[i]
                mujoco.mj_getState(model, data, row, ROW_STATE)
                physics.rollout(frame_skip, record=record, out=out)
                mujoco.mj_setState(model, data, row, ROW_STATE)
                mujoco.mj_step1(model, data)
                if torques:
                    mujoco.mj_fwdActuation(model, data)
            elapsed += time.perf_counter() - started
        return elapsed / steps

    if not hasattr(env, "physics"):  # Reacher-v5: its own calls are plain mj_steps
        same_calls = raw

    def stepping(target: gym.Env) -> float:
        elapsed = 0.0
        for first in range(0, steps, episode):
            target.reset(seed=0 if first == 0 else None)
            end = min(first + episode, steps)
            started = time.perf_counter()
            for i in range(first, end):
                _, _, terminated, truncated, _ = target.step(actions[i])
                if (terminated or truncated) and i + 1 < end:
                    # The raw loop replays whole episodes: an early end would time other physics.
                    raise RuntimeError(f"{target} ended its episode early, at step {i}")
            elapsed += time.perf_counter() - started
        return elapsed / steps

    def resetting() -> float:
        started = time.perf_counter()
        for seed in range(200):
            env.reset(seed=seed)
        return (time.perf_counter() - started) / 200

    def one_round() -> Round:
        # The four alternate, so that a burst of load elsewhere hits them alike.
        return raw(), same_calls(), stepping(env), stepping(wrapped), resetting()

    return one_round


def summary(rounds: list[Round]) -> dict[str, float]:
    """The best of the rounds, column by column, as the benchmark reports it."""
    raw_s, same_s, env_s, wrapped_s, reset_s = (min(column) for column in zip(*rounds, strict=True))
    return {
        "raw_mj_step_us": raw_s * 1e6,
        "env_step_us": env_s * 1e6,
        "wrapped_step_us": wrapped_s * 1e6,
        "overhead_us": (env_s - raw_s) * 1e6,
        "mujoco_calls_us": same_s * 1e6,
        "python_us": (env_s - same_s) * 1e6,
        "env_steps_per_s": 1.0 / env_s,
        "raw_steps_per_s": 1.0 / raw_s,
        "reset_us": reset_s * 1e6,
    }


#: --quick's sizes (a smoke run).
QUICK = {"steps": 300, "repeat": 3}

#: The printed table's columns after env and mode: (header, field, format).
COLUMNS = (
    ("raw mj_step (us/step)", "raw_mj_step_us", "{:.1f}"),
    ("env.step (us)", "env_step_us", "{:.1f}"),
    ("wrapped step (us)", "wrapped_step_us", "{:.1f}"),
    ("overhead (us)", "overhead_us", "{:.1f}"),
    ("the env's MuJoCo calls (us)", "mujoco_calls_us", "{:.1f}"),
    ("Python alone (us)", "python_us", "{:.1f}"),
    ("env steps/s", "env_steps_per_s", "{:.0f}"),
    ("raw steps/s", "raw_steps_per_s", "{:.0f}"),
    ("reset (us)", "reset_us", "{:.0f}"),
)


def parser() -> argparse.ArgumentParser:
    result = common.parser(__doc__)  # --json FILE, --quick
    result.add_argument("--steps", type=int, default=1500)
    result.add_argument("--repeat", type=int, default=10)
    return result


def main(argv: list[str] | None = None) -> None:
    args = common.parse(parser(), argv, quick=QUICK)
    cases = [(env_id, mode) for env_id in ENV_IDS for mode in MODES]
    timers = {}
    for env_id, mode in [*cases, (REFERENCE_ENV, None)]:
        one_round = round_timer(env_id, mode, args.steps)
        if one_round is not None:
            timers[env_id, mode] = one_round
    rows = [
        {"env": env_id, "mode": mode or "(its own)", **summary(case_rounds)}
        for (env_id, mode), case_rounds in common.rounds(timers, args.repeat).items()
    ]
    cells = [[row["env"], row["mode"], *(f.format(row[k]) for _, k, f in COLUMNS)] for row in rows]
    print(common.markdown_table(["env", "mode", *(header for header, _, _ in COLUMNS)], cells))
    common.write_result(args, "env", rows)


if __name__ == "__main__":
    main()
