"""Classical controllers as policies: they reach, fit SB3's predict protocol, refuse bad input."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

import arm_envs  # noqa: F401
from baselines import make_policy, policy_names
from baselines.config import ConfigError
from baselines.evaluate import episode_metrics, run_episode
from baselines.policy import ObservationError

POLICIES = policy_names()
#: Measured on 100 episodes (seeds 0..99, `python -m baselines.evaluate --episodes 100`): success
#: 0.98-1.00 for every controller, median final distance under 1 mm, p95 under 17 mm. The
#: thresholds for these 10 other episodes leave a margin.
SUCCESS_AT_LEAST = 0.9
FINAL_DISTANCE_MEDIAN_BELOW = 0.005


def test_the_course_controllers_are_all_there():
    for name in (
        "ik",
        "ik_nullspace",
        "joint_trajectory",
        "computed_torque",
        "resolved_rate",
        "resolved_rate_nullspace",
        "impedance",
        "osc",
    ):
        assert name in POLICIES


@pytest.mark.parametrize("name", POLICIES)
def test_controller_reaches_in_torque_mode(name):
    env = gym.make("ArmReach-v0", control_mode="torque")
    policy = make_policy(name, env)
    metrics = [
        episode_metrics(
            run_episode(env, policy, seed=100 + i, record=False),
            env.unwrapped.dt,
            env.unwrapped.arm.torque_limits,
        )
        for i in range(10)
    ]
    success = np.mean([m["success"] for m in metrics])
    distance = np.median([m["final_distance"] for m in metrics])
    assert success >= SUCCESS_AT_LEAST, f"{name}: success {success}"
    assert distance < FINAL_DISTANCE_MEDIAN_BELOW, f"{name}: final distance {distance}"
    assert not any(m["diverged"] for m in metrics)


@pytest.mark.parametrize("name", POLICIES)
def test_sb3_evaluate_policy_on_a_vec_env_of_two(name):
    vec_env = make_vec_env("ArmReach-v0", n_envs=2, seed=0)
    policy = make_policy(name, vec_env.envs[0])
    rewards, lengths = evaluate_policy(
        policy, vec_env, n_eval_episodes=2, return_episode_rewards=True
    )
    assert len(rewards) == 2 and all(length == 150 for length in lengths)
    assert all(np.isfinite(rewards))


@pytest.mark.parametrize("name", ["joint_trajectory", "resolved_rate", "impedance", "osc"])
def test_batched_predict_equals_row_by_row(name):
    envs = [gym.make("ArmReach-v0") for _ in range(3)]
    observations = [env.reset(seed=10 + i)[0] for i, env in enumerate(envs)]
    batched_policy = make_policy(name, envs[0])
    single_policies = [make_policy(name, envs[0]) for _ in envs]
    starts = np.ones(3, dtype=bool)
    for _ in range(15):
        batch = {key: np.stack([o[key] for o in observations]) for key in observations[0]}
        actions, _ = batched_policy.predict(batch, episode_start=starts)
        for i, policy in enumerate(single_policies):
            single, _ = policy.predict(observations[i], episode_start=starts[i : i + 1])
            np.testing.assert_array_equal(actions[i], single)
        starts[:] = False
        observations = [env.step(actions[i])[0] for i, env in enumerate(envs)]


def test_episode_start_resets_the_plan():
    env = gym.make("ArmReach-v0")
    policy = make_policy("joint_trajectory", env)
    obs, _ = env.reset(seed=0)
    first, _ = policy.predict(obs, episode_start=np.array([True]))
    for _ in range(20):
        action, _ = policy.predict(obs, episode_start=np.array([False]))
    # The same observation mid-episode asks for something else (the trajectory moved on) ...
    assert not np.allclose(action, first)
    # ... and after episode_start the plan starts over.
    again, _ = policy.predict(obs, episode_start=np.array([True]))
    np.testing.assert_array_equal(again, first)


def test_new_target_without_episode_start_replans():
    env = gym.make("ArmReach-v0")
    policy = make_policy("ik", env)
    obs, _ = env.reset(seed=0)
    policy.predict(obs)
    goal_a = policy.controller_state.q_goal[0].copy()
    obs, _ = env.reset(seed=1)
    policy.predict(obs)
    assert not np.allclose(policy.controller_state.q_goal[0], goal_a)


def test_nullspace_variants_stay_nearer_the_posture():
    env = gym.make("ArmReach-v0")
    distances = {}
    for name in ("ik", "ik_nullspace"):
        policy = make_policy(name, env)
        total = 0.0
        for seed in range(10):
            obs, _ = env.reset(seed=seed)
            policy.predict(obs, episode_start=np.array([True]))
            total += np.linalg.norm(
                policy.controller_state.q_goal[0] - np.array([1, 1, -1, -1, 1, 1, 1])
            )
        distances[name] = total
    assert distances["ik_nullspace"] < distances["ik"]


@pytest.mark.parametrize("name", ["ik", "joint_trajectory", "resolved_rate"])
def test_joint_position_mode_is_supported(name):
    env = gym.make("ArmReach-v0", control_mode="joint_position")
    policy = make_policy(name, env)
    trace = run_episode(env, policy, seed=3, record=False)
    assert trace.infos[-1]["distance"] < 0.02


def test_torque_only_controller_rejects_other_modes():
    env = gym.make("ArmReach-v0", control_mode="ee_delta")
    with pytest.raises(ValueError, match=r"ImpedanceController drives control_mode \['torque'\]"):
        make_policy("impedance", env)


def test_gains_from_kwargs_override_the_config():
    env = gym.make("ArmReach-v0")
    policy = make_policy("impedance", env, stiffness=[100, 200, 300])
    np.testing.assert_array_equal(policy.stiffness, [100, 200, 300])
    assert make_policy("impedance", env).stiffness[0] == 400.0  # configs/controllers.yaml


# ------------------------------------------------------------------ bad input
def test_unknown_policy_lists_the_valid_ones():
    with pytest.raises(ValueError, match=r"unknown policy 'pid'; valid: \['ik', 'ik_nullspace'"):
        make_policy("pid", gym.make("ArmReach-v0"))


@pytest.mark.parametrize(
    ("gains", "error", "message"),
    [
        ({"kp": -1.0}, ValueError, "gain 'kp' must be finite, non-negative and at most 1e\\+09"),
        ({"kd": 5e-324}, ValueError, "gain 'kd' must be at least 1e-6"),
        ({"posture": ["ab"] * 7}, TypeError, "'posture' must be 'course' or 7 joint angles"),
        (
            {"kp": [1.0, 2.0]},
            ValueError,
            r"gain 'kp' must be a number or 7 numbers, got shape \(2,\)",
        ),
        ({"kd": 0.0}, ValueError, "gain 'kd' must be at least"),
        ({"kp": "stiff"}, TypeError, "gain 'kp' must be a number or 7 numbers"),
        # real numbers only (arm_envs.checks.real_array): no strings or bools converted
        ({"kp": "100"}, TypeError, "gain 'kp' must be a number or 7 numbers, got dtype <U3"),
        ({"kd": [True] * 7}, TypeError, "gain 'kd' must be a number or 7 numbers, got dtype bool"),
        ({"posture": ["0.5"] * 7}, TypeError, "'posture' must be 'course' or 7 joint angles"),
        ({"duration": True}, ValueError, "'duration' must be a positive number"),
        ({"duration": -2.0}, ValueError, "'duration' must be a positive number"),
        ({"stifness": 1.0}, ConfigError, r"unknown gain\(s\) \['stifness'\]"),
    ],
)
def test_bad_gains(gains, error, message):
    name = "joint_trajectory" if "stifness" not in gains else "impedance"
    with pytest.raises(error, match=message):
        make_policy(name, gym.make("ArmReach-v0"), **gains)


def test_bad_config_file(tmp_path):
    env = gym.make("ArmReach-v0")
    with pytest.raises(ConfigError, match=r"config file not found: .*nope\.yaml"):
        make_policy("ik", env, config=tmp_path / "nope.yaml")
    bad = tmp_path / "gains.yaml"
    bad.write_text("ik:\n  kq: 1.0\n")
    with pytest.raises(ConfigError, match=r"gains.yaml: ik: unknown gain\(s\) \['kq'\]"):
        make_policy("ik", env, config=bad)
    bad.write_text("!!python/object/apply:os.system ['echo hacked']\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        make_policy("ik", env, config=bad)


@pytest.mark.parametrize(
    ("observation", "message"),
    [
        (
            {
                "observation": np.zeros(19),
                "achieved_goal": np.zeros(3),
                "desired_goal": np.zeros(3),
            },
            r"observation must have shape \(20,\) or \(batch, \*\(20,\)\), got \(19,\)",
        ),
        (
            {"observation": np.zeros(20), "achieved_goal": np.zeros(3)},
            r"missing key\(s\) \['desired_goal'\]",
        ),
        (np.zeros(26), "observation must be a dict with keys"),
        (
            {
                "observation": np.array(["a"] * 20),
                "achieved_goal": np.zeros(3),
                "desired_goal": np.zeros(3),
            },
            "observation must be real numbers",
        ),
        (
            {
                "observation": np.full(20, np.nan),
                "achieved_goal": np.zeros(3),
                "desired_goal": np.zeros(3),
            },
            "observation must be finite",
        ),
    ],
)
def test_bad_observation(observation, message):
    policy = make_policy("ik", gym.make("ArmReach-v0"))
    with pytest.raises(ObservationError, match=message):
        policy.predict(observation)


def test_bad_value_in_config_names_file_and_key(tmp_path):
    bad = tmp_path / "gains.yaml"
    bad.write_text("impedance:\n  stiffness: [1, 2]\n")
    with pytest.raises(ConfigError, match=r"gains.yaml: impedance.stiffness: gain 'stiffness'"):
        make_policy("impedance", gym.make("ArmReach-v0"), config=bad)
    bad.write_text("impedance:\n  duration: fast\n")
    with pytest.raises(ConfigError, match=r"impedance.duration: 'duration' must be a positive"):
        make_policy("impedance", gym.make("ArmReach-v0"), config=bad)
