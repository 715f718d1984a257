"""Batched prediction of the classical policies equals one policy per env, row by row, exactly.

A classical policy acts on a batch of env rows at once (one predict on a single observation is a
batch of one). Every env of configs/compare.yaml and every policy it lists: N envs of different
seeds run in lockstep on the batched policy's actions, some rows start new episodes mid-way, and
N single policies (one per row, each fed its own row) must give the same actions bit for bit. No
timing here: the speed lives in benchmarks/bench_policies.py.
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import arm_envs  # noqa: F401
from arm_envs.robot import Arm, ArmRows
from arm_envs.trajectories import MinJerk
from baselines import make_policy
from baselines.classical.common import MinJerkRows, solve_spd
from baselines.compare import COMPARE_YAML, load_entries
from baselines.policy import ObservationError

ROWS = 4
STEPS = 60
#: (step, row): that row's env resets to a new seed at that step (episode_start where marked)
RESETS = {(20, 1): True, (35, 3): True, (45, 2): False}


def cases() -> list[tuple[str, dict, str]]:
    found = [
        (entry["env"], entry.get("env_kwargs") or {}, name)
        for entry in load_entries(COMPARE_YAML)
        for name in entry["policies"]
    ]
    # the joint-space controllers also drive the env's own joint PD
    found += [
        ("ArmReach-v0", {"control_mode": "joint_position"}, name)
        for name in ("ik", "joint_trajectory", "resolved_rate")
    ]
    return found


CASES = cases()


def case_id(case: tuple[str, dict, str]) -> str:
    env_id, kwargs, name = case
    return "-".join([name, env_id, *(str(v) for v in kwargs.values())])


def stack(observations: list):
    if isinstance(observations[0], dict):
        return {key: np.stack([o[key] for o in observations]) for key in observations[0]}
    return np.stack(observations)


@pytest.mark.parametrize("case", CASES, ids=[case_id(c) for c in CASES])
def test_batched_predict_equals_one_policy_per_row(case: tuple[str, dict, str]) -> None:
    env_id, kwargs, name = case
    envs = [gym.make(env_id, **kwargs) for _ in range(ROWS)]
    batched = make_policy(name, envs[0])
    singles = [make_policy(name, env) for env in envs]
    observations = [env.reset(seed=100 + i)[0] for i, env in enumerate(envs)]
    goal_conditioned = isinstance(observations[0], dict)
    starts = np.ones(ROWS, dtype=bool)
    seeds = iter(range(200, 300))
    for step in range(STEPS):
        actions, state = batched.predict(stack(observations), episode_start=starts.copy())
        assert state is None
        assert actions.shape == (ROWS, *envs[0].action_space.shape)
        assert actions.dtype == envs[0].action_space.dtype
        for row, policy in enumerate(singles):
            single, _ = policy.predict(observations[row], episode_start=starts[row : row + 1])
            np.testing.assert_array_equal(
                actions[row], single, err_msg=f"{name}: row {row} at step {step}"
            )
            reference = batched.last_reference(row)
            expected = policy.last_reference(0)
            assert reference.keys() == expected.keys()
            for key in reference:
                np.testing.assert_array_equal(reference[key], expected[key])
        starts[:] = False
        for row, env in enumerate(envs):
            observations[row], _, terminated, truncated, _ = env.step(actions[row])
            marked = RESETS.get((step, row))
            if terminated or truncated or marked is not None:
                observations[row], _ = env.reset(seed=next(seeds))
                # Without episode_start, a goal-conditioned row replans on its new goal; the
                # others need episode_start (their observation does not tell).
                starts[row] = bool(marked) or marked is None or not goal_conditioned


@pytest.mark.parametrize("name", ["impedance", "osc"])
def test_batched_predict_equals_single_through_the_touch_down(name: str) -> None:
    """ArmImpedance-v0 past the press (the guarded approach holds the reference back, rows
    start at different times): the batched task-space controllers still equal single ones."""
    envs = [gym.make("ArmImpedance-v0") for _ in range(3)]
    batched = make_policy(name, envs[0])
    singles = [make_policy(name, env) for env in envs]
    observations = [env.reset(seed=300 + i)[0] for i, env in enumerate(envs)]
    starts = np.ones(3, dtype=bool)
    touched = np.zeros(3, dtype=bool)
    held = False
    for step in range(160):
        actions, _ = batched.predict(stack(observations), episode_start=starts.copy())
        for row, policy in enumerate(singles):
            single, _ = policy.predict(observations[row], episode_start=starts[row : row + 1])
            np.testing.assert_array_equal(actions[row], single, err_msg=f"row {row} step {step}")
            np.testing.assert_array_equal(
                batched.controller_state.guard_depth[row], policy.controller_state.guard_depth[0]
            )
        reference = batched.last_reference(0)["x"]
        held |= not np.array_equal(reference, observations[0][batched.layout["ee_pos_ref"]])
        starts[:] = False
        for row, env in enumerate(envs):
            observations[row], _, _, _, info = env.step(actions[row])
            touched[row] |= info["contact_force"] > 0
        if step == 30:  # row 2 starts a new episode: it presses later than the others
            observations[2], _ = envs[2].reset(seed=400)
            starts[2] = True
    assert touched.all() and held


@pytest.mark.parametrize("name", ["ik", "resolved_rate", "osc"])
def test_a_batch_of_one_is_a_single_call(name: str) -> None:
    env = gym.make("ArmReach-v0")
    single, batched = make_policy(name, env), make_policy(name, env)
    observation, _ = env.reset(seed=3)
    for _ in range(10):
        action, _ = single.predict(observation)
        actions, _ = batched.predict({k: v[np.newaxis] for k, v in observation.items()})
        assert action.shape == (7,) and actions.shape == (1, 7)
        np.testing.assert_array_equal(actions[0], action)
        observation, *_ = env.step(action)


def test_an_empty_batch_gives_no_actions() -> None:
    env = gym.make("ArmReach-v0")
    policy = make_policy("osc", env)
    observation, _ = env.reset(seed=0)
    empty = {key: np.zeros((0, *value.shape)) for key, value in observation.items()}
    actions, _ = policy.predict(empty)
    assert actions.shape == (0, 7)


def test_a_new_batch_size_starts_every_row_afresh() -> None:
    env = gym.make("ArmReach-v0")
    policy = make_policy("joint_trajectory", env)
    fresh = make_policy("joint_trajectory", env)
    observation, _ = env.reset(seed=0)
    two = stack([observation, observation])
    for _ in range(5):
        policy.predict(two)
    three = stack([observation] * 3)
    np.testing.assert_array_equal(policy.predict(three)[0], fresh.predict(three)[0])


def test_a_non_finite_row_is_named() -> None:
    env = gym.make("ArmReach-v0")
    policy = make_policy("ik", env)
    observations = [env.reset(seed=i)[0] for i in range(3)]
    batch = stack(observations)
    batch["observation"][2, 4] = np.nan
    with pytest.raises(ObservationError, match=r"observation\[2\] must be finite"):
        policy.predict(batch)
    with pytest.raises(ValueError, match=r"episode_start must have one entry per observation row"):
        policy.predict(stack(observations), episode_start=np.ones(2, dtype=bool))


def test_a_row_that_cannot_act_is_named_and_replans() -> None:
    env = gym.make("ArmReach-v0")
    policy = make_policy("computed_torque", env)
    observations = [env.reset(seed=i)[0] for i in range(3)]
    policy.predict(stack(observations))
    huge = stack(observations)
    huge["observation"][1, 7:14] = 1e300  # joint velocities no arm reaches: the bias overflows
    with pytest.raises(ObservationError, match="cannot act on observation row 1"):
        policy.predict(huge)
    assert policy.planned.tolist() == [True, False, True]
    actions, _ = policy.predict(stack(observations))
    assert np.isfinite(actions).all()


# ------------------------------------------------------------------ the batched building blocks
def test_arm_rows_equal_arm_evaluate_row_by_row() -> None:
    arm = Arm.from_xml()
    rng = np.random.default_rng(0)
    q = rng.uniform(arm.joint_limits[:, 0], arm.joint_limits[:, 1], size=(5, arm.n))
    dq = rng.normal(size=(5, arm.n))
    rows = ArmRows(arm, jacobian=True, mass=True, gravity=True, bias=True)(q, dq)
    minv = ArmRows(arm, jacobian_minv=True)(q)
    for i in range(len(q)):
        expected = arm.evaluate(q[i], dq[i], mass=True, gravity=True, bias=True)
        np.testing.assert_array_equal(rows.position[i], expected.position)
        np.testing.assert_array_equal(rows.jacobian[i], expected.jacobian[:3])
        np.testing.assert_array_equal(rows.mass[i], expected.mass)
        np.testing.assert_array_equal(rows.gravity[i], expected.gravity)
        np.testing.assert_array_equal(rows.bias[i], expected.bias)
        np.testing.assert_array_equal(minv.jacobian[i], expected.jacobian[:3])
        np.testing.assert_allclose(
            minv.jacobian_minv[i],
            np.linalg.solve(expected.mass, expected.jacobian[:3].T).T,
            rtol=1e-10,
            atol=1e-12,
        )


def test_min_jerk_rows_equal_min_jerk() -> None:
    rng = np.random.default_rng(1)
    dt, rows = 0.02, 6
    start, goal = rng.normal(size=(rows, 7)), rng.normal(size=(rows, 7))
    duration = np.array([1e-3, 0.5, 1.0, 1.37, 2.0, 2.2])
    motions = MinJerkRows(rows, 7, dt, max_duration=2.2)
    motions.plan(np.arange(rows), start, goal, duration)
    for step in [0, 1, 24, 25, 26, 68, 109, 110, 111, 1000]:
        position, velocity, acceleration = motions(np.full(rows, step))
        for i in range(rows):
            motion = MinJerk(start[i], goal[i], duration[i])
            # to rounding, relative to the motion's scale (its peaks), not the current value
            # (near the ends the velocity is a difference of much larger terms)
            scales = (
                np.abs([start[i], goal[i]]).max(),
                motion.peak_velocity.max(),
                motion.peak_acceleration.max(),
            )
            got = (position[i], velocity[i], acceleration[i])
            for value, want, scale in zip(got, motion(step * dt), scales, strict=True):
                np.testing.assert_allclose(value, want, rtol=0, atol=1e-13 * scale)
            if step == 0:
                np.testing.assert_array_equal(position[i], start[i])
            if step == 0 or step * dt >= duration[i]:  # at rest: exactly
                assert not velocity[i].any() and not acceleration[i].any()
    # a row planned on its own is the same row
    alone = MinJerkRows(1, 7, dt, max_duration=2.2)
    alone.plan(np.arange(1), start[3:4], goal[3:4], duration[3:4])
    for got, want in zip(alone(np.array([30])), motions(np.full(rows, 30)), strict=True):
        np.testing.assert_array_equal(got[0], want[3])


def test_solve_spd_solves_and_survives_a_singular_matrix() -> None:
    rng = np.random.default_rng(2)
    a = rng.normal(size=(4, 3, 3))
    matrices = a @ a.transpose(0, 2, 1) + 1e-3 * np.eye(3)
    vectors = rng.normal(size=(4, 3))
    expected = np.linalg.solve(matrices, vectors[..., np.newaxis])[..., 0]
    np.testing.assert_allclose(solve_spd(matrices.copy(), vectors), expected, rtol=1e-9)
    singular = np.zeros((1, 3, 3))
    singular[0, 0, 0] = 1.0
    assert mujoco.mjMINVAL > 0
    assert np.isfinite(solve_spd(singular, np.ones((1, 3)))).all()
