"""Isolation: many envs and policies in one process share no mutable state; envs cross processes.

- Each env owns its simulation: stepping (or querying the arm model of) one env never changes
  another env's observations or trajectory; observations are fresh arrays that the env never
  writes again, and the env keeps no reference to the caller's arrays (actions, reset options).
- Two policies of the same name keep separate plans; predict never touches the env it acts in.
- Envs cross process boundaries the way users need: `AsyncVectorEnv(..., context="spawn")` and
  SB3's `SubprocVecEnv(..., start_method="spawn")` with env factories, and `pickle` /
  `copy.deepcopy` of an env itself.

Bugs found here and not fixed yet are in `KNOWN_ISSUES`; a test that hits one reports it as an
expected failure (`pytest -ra` lists the reason). Remove the name from `OPEN_ISSUES` once it is
fixed, and the test is strict again.
"""

from __future__ import annotations

import copy
import functools
import pickle
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from arm_envs import ENV_IDS
from arm_envs.control import CONTROL_MODES
from arm_envs.ik import solve_ik
from arm_envs.robot import Arm
from baselines import make_policy, policy_names

KNOWN_ISSUES: dict[str, str] = {
    "pickled-env-ignores-actions": (
        "pickle.loads(pickle.dumps(env)) and copy.deepcopy(env) give an env whose actions do "
        "nothing: the control mode keeps `_ctrl = data.ctrl`, a view that pickling turns into a "
        "separate array, so the copy's MjData.ctrl stays 0 (control.py bind())"
    ),
    "target-option-aliased": (
        "reset(options={'target': arr}) keeps `arr` itself as the task's target (as_position "
        "returns np.asarray(arr)): changing arr afterwards moves the goal of the running episode"
    ),
    "default-gains-shared": (
        "env.unwrapped.control.kp / .kd are the module-level DEFAULT_KP / DEFAULT_KD arrays "
        "(_as_gain returns np.asarray(default)): every position-mode env shares them, and "
        "writing one env's gains writes every env's and the defaults"
    ),
    "policy-gains-aliased": (
        "make_policy(name, env, kp=arr) keeps `arr` itself as policy.kp (as_gain returns "
        "np.asarray(arr)): changing arr afterwards changes the running controller"
    ),
}
OPEN_ISSUES: set[str] = set()  # all fixed; a regression now fails


def known_issue(name: str, broken: bool, detail: str = "") -> None:
    """Fail if `broken` (xfail while `name` is an open known issue)."""
    if not broken:
        return
    message = f"known issue {name}: {KNOWN_ISSUES[name]}" + (f" ({detail})" if detail else "")
    if name in OPEN_ISSUES:
        pytest.xfail(message)
    raise AssertionError(message)


# ----------------------------------------------------------------------------- helpers
VARIANTS: dict[str, list[dict[str, Any]]] = {"ArmTrack-v0": [{}, {"reference": "task"}]}


def _cases() -> list[tuple[str, str, dict[str, Any]]]:
    cases = []
    for env_id in ENV_IDS:
        for variant in VARIANTS.get(env_id, [{}]):
            for mode in CONTROL_MODES:
                try:
                    gym.make(env_id, control_mode=mode, **variant).close()
                except ValueError:
                    continue
                cases.append((env_id, mode, variant))
    return cases


CASES = _cases()
IDS = [
    "-".join([env_id, mode, *(f"{k}={v}" for k, v in variant.items())])
    for env_id, mode, variant in CASES
]


def make(case: tuple[str, str, dict[str, Any]]) -> gym.Env:
    env_id, mode, variant = case
    return gym.make(env_id, control_mode=mode, **variant)


def flat(observation: Any) -> np.ndarray:
    if isinstance(observation, dict):
        return np.concatenate([np.ravel(observation[key]) for key in sorted(observation)])
    return np.ravel(observation).copy()


def actions(env: gym.Env, count: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.uniform(-1, 1, env.action_space.shape).astype(np.float32) for _ in range(count)]


def rollout(env: gym.Env, seed: int, steps: list[np.ndarray]) -> list[np.ndarray]:
    observation, _ = env.reset(seed=seed)
    trajectory = [flat(observation)]
    for action in steps:
        observation, *_ = env.step(action)
        trajectory.append(flat(observation))
    return trajectory


def arrays_of(value: Any) -> list[np.ndarray]:
    if isinstance(value, dict):
        return [a for v in value.values() for a in arrays_of(v)]
    return [value] if isinstance(value, np.ndarray) else []


# ----------------------------------------------------------------------------- envs
@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_stepping_one_env_never_changes_another(case: tuple[str, str, dict[str, Any]]) -> None:
    """Interleaved with other envs of the same id, an env plays exactly what it plays alone."""
    alone = make(case)
    steps = actions(alone, 25, seed=1)
    reference = rollout(alone, 7, steps)

    envs = [make(case) for _ in range(3)]
    observations = [env.reset(seed=seed)[0] for env, seed in zip(envs, (5, 7, 9), strict=True)]
    kept = flat(observations[1])
    noise = actions(envs[0], 25, seed=2)
    trajectory = [kept]
    for i, action in enumerate(steps):
        envs[0].step(noise[i])  # the other envs move in between, with other actions
        envs[2].step(-noise[i])
        np.testing.assert_array_equal(flat(observations[1]), kept)  # the old obs untouched
        observations[1], *_ = envs[1].step(action)
        kept = flat(observations[1])
        trajectory.append(kept)
        envs[0].unwrapped.arm.fk(envs[0].unwrapped.arm.joint_limits[:, 1])  # arm queries too
    np.testing.assert_array_equal(np.array(trajectory), np.array(reference))


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_each_env_owns_its_simulation(case: tuple[str, str, dict[str, Any]]) -> None:
    first, second = make(case).unwrapped, make(case).unwrapped
    assert first.data is not second.data and first.model is not second.model
    assert first.arm.data is not first.data, "the env's Arm must have its own MjData"
    assert first.arm.data is not second.arm.data
    assert not np.shares_memory(first.data.qpos, second.data.qpos)
    assert first.action_space is not second.action_space
    assert first.observation_space is not second.observation_space
    first.reset(seed=0)
    second.reset(seed=0)
    assert first.np_random is not second.np_random
    # Model parameters the env derives per instance are its own, not module-level arrays.
    control_arrays = {
        name: value for name, value in vars(first.control).items() if isinstance(value, np.ndarray)
    }
    for name, value in control_arrays.items():
        other = getattr(second.control, name)
        shared = np.shares_memory(value, other)
        if name in ("kp", "kd"):
            known_issue("default-gains-shared", shared, f"control.{name}")
        assert not shared, f"control.{name} is shared between two envs"


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_arm_queries_do_not_disturb_the_simulation(case: tuple[str, str, dict[str, Any]]) -> None:
    """FK / Jacobian / dynamics on env.unwrapped.arm between steps change nothing."""
    alone = make(case)
    steps = actions(alone, 15, seed=3)
    reference = rollout(alone, 2, steps)
    env = make(case)
    observation, _ = env.reset(seed=2)
    arm = env.unwrapped.arm
    rng = np.random.default_rng(0)
    trajectory = [flat(observation)]
    for action in steps:
        q = rng.uniform(arm.joint_limits[:, 0], arm.joint_limits[:, 1])
        arm.fk(q)
        arm.jacobian(q)
        arm.mass_matrix(q)
        arm.inverse_dynamics(q, rng.normal(size=arm.n), rng.normal(size=arm.n))
        solve_ik(arm, arm.fk(q)[0], restarts=1)
        observation, *_ = env.step(action)
        trajectory.append(flat(observation))
    np.testing.assert_array_equal(np.array(trajectory), np.array(reference))


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_observations_are_fresh_arrays(case: tuple[str, str, dict[str, Any]]) -> None:
    """No observation shares memory with the simulation, another entry or a later observation;
    writing into one changes nothing."""
    alone = make(case)
    steps = actions(alone, 10, seed=4)
    reference = rollout(alone, 3, steps)
    env = make(case)
    base = env.unwrapped
    observation, info = env.reset(seed=3)
    handed_out: list[np.ndarray] = []
    trajectory = [flat(observation)]
    for action in steps:
        entries = arrays_of(observation) + arrays_of(info)
        for array in entries:
            for state in (base.data.qpos, base.data.qvel, base.data.site_xpos, base.data.ctrl):
                assert not np.shares_memory(array, state)
        for i, a in enumerate(entries):
            for b in entries[i + 1 :]:
                assert not np.shares_memory(a, b), "two observation entries share memory"
        for array in arrays_of(observation):
            array[...] = 1e6  # a caller scribbling on its observation
            handed_out.append(array)
        observation, _, _, _, info = env.step(action)
        trajectory.append(flat(observation))
    for array in handed_out:
        assert np.all(array == 1e6), "the env wrote into an observation it had handed out"
    np.testing.assert_array_equal(np.array(trajectory), np.array(reference))


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_env_keeps_no_reference_to_caller_arrays(case: tuple[str, str, dict[str, Any]]) -> None:
    """Changing an action or a reset option array after the call changes nothing."""
    alone = make(case)
    steps = actions(alone, 10, seed=5)
    reference = rollout(alone, 4, steps)
    env = make(case)
    observation, _ = env.reset(seed=4)
    trajectory = [flat(observation)]
    for action in steps:
        mine = np.array(action, dtype=np.float64)
        observation, *_ = env.step(mine)
        mine[:] = -mine  # after the step: must not matter
        trajectory.append(flat(observation))
    np.testing.assert_array_equal(np.array(trajectory), np.array(reference))

    # Reset options: the start and (reach) the target given as arrays that change afterwards.
    alone.reset(seed=4)
    options: dict[str, np.ndarray] = {"qpos": alone.unwrapped.data.qpos.copy()}
    if "target" in env.unwrapped.task.option_keys:
        options["target"] = alone.unwrapped.task.target.copy()
    expected = rollout_with_options(alone, options, steps)
    given = {key: value.copy() for key, value in options.items()}
    observation, _ = env.reset(seed=4, options=given)
    for value in given.values():
        value += 0.1
    trajectory = [flat(observation)]
    for action in steps:
        observation, *_ = env.step(action)
        trajectory.append(flat(observation))
    differs = not np.array_equal(np.array(trajectory), np.array(expected))
    if "target" in options:
        known_issue("target-option-aliased", differs)
    assert not differs, "the env kept a reference to a reset option array"


def rollout_with_options(
    env: gym.Env, options: dict[str, np.ndarray], steps: list[np.ndarray]
) -> list[np.ndarray]:
    observation, _ = env.reset(seed=4, options={k: v.copy() for k, v in options.items()})
    trajectory = [flat(observation)]
    for action in steps:
        observation, *_ = env.step(action)
        trajectory.append(flat(observation))
    return trajectory


# ----------------------------------------------------------------------------- policies
POLICY_ENV = ("ArmReach-v0", "torque", {})


@pytest.mark.parametrize("name", policy_names())
def test_two_policies_of_the_same_name_keep_separate_plans(name: str) -> None:
    """Two policies of one name on two envs, interleaved, act exactly as each does alone."""

    def episode_alone(seed: int) -> list[np.ndarray]:
        env = make(POLICY_ENV)
        policy = make_policy(name, env)
        observation, _ = env.reset(seed=seed)
        acted = []
        for _ in range(30):
            action, _ = policy.predict(observation)
            acted.append(action.copy())
            observation, *_ = env.step(action)
        return acted

    expected = {seed: episode_alone(seed) for seed in (10, 11)}
    envs = {seed: make(POLICY_ENV) for seed in (10, 11)}
    policies = {seed: make_policy(name, envs[seed]) for seed in (10, 11)}
    observations = {seed: envs[seed].reset(seed=seed)[0] for seed in (10, 11)}
    acted: dict[int, list[np.ndarray]] = {10: [], 11: []}
    for _ in range(30):
        for seed in (10, 11):
            action, _ = policies[seed].predict(observations[seed])
            acted[seed].append(action.copy())
            observations[seed], *_ = envs[seed].step(action)
    for seed in (10, 11):
        np.testing.assert_array_equal(np.array(acted[seed]), np.array(expected[seed]))
    first, second = policies[10], policies[11]
    assert first.controller_state is not second.controller_state
    for name_, mine, theirs in state_arrays(first.controller_state, second.controller_state):
        assert not np.shares_memory(mine, theirs), f"{name_} is shared"
    assert first.arm.data is not second.arm.data


def state_arrays(first: Any, second: Any, prefix: str = "state") -> list:
    """(name, array of first, array of second) for every array in two policies' row states."""
    pairs = []
    for key, value in vars(first).items():
        other = vars(second)[key]
        if isinstance(value, np.ndarray):
            pairs.append((f"{prefix}.{key}", value, other))
        elif hasattr(value, "__dict__"):  # a trajectory of the rows, say
            pairs += state_arrays(value, other, f"{prefix}.{key}")
        elif isinstance(value, dict):
            pairs += [(f"{prefix}.{key}[{k!r}]", v, other[k]) for k, v in value.items()]
    return pairs


@pytest.mark.parametrize("name", policy_names())
def test_predict_never_touches_the_env(name: str) -> None:
    """A policy reads only the observation: the env's MjData, its Arm and its model are as
    they were, however often it predicts."""
    env = make(POLICY_ENV)
    base = env.unwrapped
    policy = make_policy(name, env)
    assert policy.arm.data is not base.data and policy.arm.data is not base.arm.data
    observation, _ = env.reset(seed=0)
    for _ in range(5):
        state = {
            "qpos": base.data.qpos.copy(),
            "qvel": base.data.qvel.copy(),
            "ctrl": base.data.ctrl.copy(),
            "time": np.array(base.data.time),
            "arm_qpos": base.arm.data.qpos.copy(),
        }
        model = {
            "body_mass": base.model.body_mass.copy(),
            "actuator_gainprm": base.model.actuator_gainprm.copy(),
            "jnt_range": base.model.jnt_range.copy(),
            "timestep": np.array(base.model.opt.timestep),
        }
        for _ in range(3):
            action, _ = policy.predict(observation)
        now = {
            "qpos": base.data.qpos,
            "qvel": base.data.qvel,
            "ctrl": base.data.ctrl,
            "time": np.array(base.data.time),
            "arm_qpos": base.arm.data.qpos,
        }
        for key, value in state.items():
            np.testing.assert_array_equal(now[key], value, err_msg=key)
        np.testing.assert_array_equal(base.model.body_mass, model["body_mass"])
        np.testing.assert_array_equal(base.model.actuator_gainprm, model["actuator_gainprm"])
        np.testing.assert_array_equal(base.model.jnt_range, model["jnt_range"])
        assert base.model.opt.timestep == model["timestep"]
        observation, *_ = env.step(action)


@pytest.mark.parametrize(
    ("name", "gain", "size"),
    [
        ("ik", "kd", 7),
        ("resolved_rate", "p_gain", 3),
        ("impedance", "stiffness", 3),
        ("osc", "kp", 3),
    ],
)
def test_policy_keeps_no_reference_to_caller_gains(name: str, gain: str, size: int) -> None:
    """Changing a gain array after make_policy changes nothing."""
    env = make(POLICY_ENV)
    value = float(make_policy(name, env).__dict__[gain][0])
    mine = np.full(size, value)
    policy = make_policy(name, env, **{gain: mine})
    reference = make_policy(name, env, **{gain: np.full(size, value)})
    mine[:] = 0.0
    observation, _ = env.reset(seed=0)
    differs = False
    for _ in range(6):
        action, _ = policy.predict(observation)
        expected, _ = reference.predict(observation)
        differs = differs or not np.array_equal(action, expected)
        observation, *_ = env.step(expected)
    known_issue("policy-gains-aliased", differs, f"{name}: {gain}")


def test_ik_answers_do_not_depend_on_other_arms_or_calls() -> None:
    """Solver buffers are per arm; returned q arrays are fresh."""
    arm, other = Arm.from_xml(), Arm.from_xml()
    target = np.array([0.5, 0.2, 0.6])
    first = solve_ik(arm, target)
    solve_ik(other, [0.3, -0.4, 0.4])
    solve_ik(arm, [0.2, 0.5, 0.3], orientation=np.eye(3))
    first.q[:] = 0.0  # the caller owns its result
    again = solve_ik(arm, target)
    np.testing.assert_array_equal(again.q, solve_ik(Arm.from_xml(), target).q)


# ----------------------------------------------------------------------------- processes
def _reach_factory() -> gym.Env:
    return gym.make("ArmReach-v0")


@pytest.mark.slow
def test_async_vector_env_with_spawn() -> None:
    """AsyncVectorEnv(context="spawn") with env factories: a module-level function and a
    `partial(gym.make, "arm_envs:...")` that a child resolves without importing this module."""
    factories = [_reach_factory, functools.partial(gym.make, "arm_envs:ArmReach-v0")]
    vector = gym.vector.AsyncVectorEnv(factories, context="spawn")
    try:
        observations, _ = vector.reset(seed=[0, 1])
        singles = [gym.make("ArmReach-v0") for _ in range(2)]
        expected = [env.reset(seed=i)[0] for i, env in enumerate(singles)]
        steps = actions(singles[0], 5, seed=6)
        for action in steps:
            observations, rewards, *_ = vector.step(np.stack([action, -action]))
            expected = [singles[0].step(action)[0], singles[1].step(-action)[0]]
            assert np.all(np.isfinite(rewards))
        for i in range(2):
            for key in expected[i]:
                np.testing.assert_array_equal(observations[key][i], expected[i][key])
    finally:
        vector.close()


@pytest.mark.slow
def test_sb3_subproc_vec_env_with_spawn() -> None:
    from stable_baselines3.common.vec_env import SubprocVecEnv

    env_id = list(ENV_IDS)[-1]
    factories = [functools.partial(gym.make, f"arm_envs:{env_id}") for _ in range(2)]
    vector = SubprocVecEnv(factories, start_method="spawn")
    try:
        vector.seed(3)
        observations = vector.reset()
        singles = [gym.make(env_id) for _ in range(2)]
        expected = [flat(env.reset(seed=3 + i)[0]) for i, env in enumerate(singles)]
        for i in range(2):
            row = (
                {k: v[i] for k, v in observations.items()}
                if isinstance(observations, dict)
                else (observations[i])
            )
            np.testing.assert_array_equal(flat(row), expected[i])
        for action in actions(singles[0], 5, seed=7):
            observations, rewards, _, _ = vector.step(np.stack([action, action]))
            assert np.all(np.isfinite(rewards))
    finally:
        vector.close()


@pytest.mark.parametrize("env_id", list(ENV_IDS))
@pytest.mark.parametrize("method", ["pickle", "deepcopy"])
def test_env_copies_play_like_the_original(env_id: str, method: str) -> None:
    """pickle.loads(pickle.dumps(env)) / copy.deepcopy(env) works and plays like the original."""
    original = gym.make(env_id)
    duplicate = (
        pickle.loads(pickle.dumps(original)) if method == "pickle" else copy.deepcopy(original)
    )
    steps = actions(original, 10, seed=8)
    played = rollout(original, 5, steps)
    copied = rollout(duplicate, 5, steps)
    known_issue(
        "pickled-env-ignores-actions",
        not np.array_equal(np.array(played), np.array(copied)),
        f"{method} of {env_id}",
    )
