"""ArmTrack-v0: checkers, the reference in the observation, feasibility, episode length, options."""

import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import arm_envs  # noqa: F401  (registers the ids)
from arm_envs.env import ArmTrackEnv
from arm_envs.tasks.track import segment_axis_distance
from arm_envs.trajectories import PEAK_VELOCITY_FACTOR, min_jerk

CASES = [
    ("joint", "torque"),
    ("joint", "joint_position"),
    ("task", "torque"),
    ("task", "joint_position"),
    ("task", "ee_delta"),
]
START = np.array([0.2, 0.6, -0.3, -1.2, 0.4, 0.8, -0.5])
GOAL = np.array([-0.4, 0.9, 0.2, -0.8, -0.3, 0.4, 0.6])


def make(**kwargs) -> gym.Env:
    return gym.make("ArmTrack-v0", **kwargs)


def computed_torque(env: gym.Env, obs: np.ndarray) -> np.ndarray:
    """The classical computed-torque law, reading the observation by name (kp 400, kd 40)."""
    layout = env.unwrapped.observation_layout
    arm = env.unwrapped.arm
    q, dq = obs[layout["q"]], obs[layout["dq"]]
    ddq = obs[layout["ddq_ref"]] + 400.0 * (obs[layout["q_ref"]] - q)
    ddq += 40.0 * (obs[layout["dq_ref"]] - dq)
    return arm.inverse_dynamics(q, dq, ddq) / arm.torque_limits


def rollout(env: gym.Env, seed: int, steps: int = 25) -> list:
    obs, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    trace = [(obs, info)]
    for _ in range(steps):
        trace.append(env.step(env.action_space.sample()))
    return trace


# ---------------------------------------------------------------- checkers
@pytest.mark.parametrize(("reference", "mode"), CASES)
def test_checkers(reference, mode):
    env = make(reference=reference, control_mode=mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # As in Gymnasium's own MuJoCo tests: unbounded observation Boxes are expected.
        warnings.filterwarnings("ignore", message=".*Box observation space (maximum|minimum).*")
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)


def test_ee_delta_cannot_track_a_joint_reference():
    valid = r"valid: \['torque', 'torque_gravcomp', 'joint_position', 'joint_delta'\]"
    with pytest.raises(ValueError, match=valid):
        make(reference="joint", control_mode="ee_delta")
    with pytest.raises(
        ValueError, match=r"control_mode 'force' is not available.*valid: \['torque'"
    ):
        make(reference="task", control_mode="force")


# ---------------------------------------------------------- observation
def test_observation_layout_and_reference():
    env = make()
    layout = env.unwrapped.observation_layout
    assert list(layout) == ["q", "dq", "ee_pos", "ee_vel", "q_ref", "dq_ref", "ddq_ref", "phase"]
    assert env.observation_space.shape == (42,) and env.observation_space.dtype == np.float64
    assert layout["phase"] == slice(41, 42)
    obs, _ = env.reset(seed=0, options={"reference": {"start_qpos": START, "goal_qpos": GOAL}})
    np.testing.assert_array_equal(obs[layout["q"]], START)
    np.testing.assert_array_equal(obs[layout["q_ref"]], START)
    assert not obs[layout["dq"]].any() and obs[layout["phase"]][0] == 0.0
    dt = env.unwrapped.dt
    for k in range(1, 130):
        obs, *_ = env.step(np.zeros(7))
        pos, vel, acc = min_jerk(START, GOAL, 2.0, k * dt)
        np.testing.assert_allclose(obs[layout["q_ref"]], pos, atol=1e-12)
        np.testing.assert_allclose(obs[layout["dq_ref"]], vel, atol=1e-12)
        np.testing.assert_allclose(obs[layout["ddq_ref"]], acc, atol=1e-11)
        assert obs[layout["phase"]][0] == pytest.approx(min(k * dt / 2.0, 1.0))
        np.testing.assert_array_equal(obs[layout["q"]], env.unwrapped.data.qpos)


def test_task_reference_observation():
    env = make(reference="task")
    layout = env.unwrapped.observation_layout
    assert list(layout)[4:] == ["ee_pos_ref", "ee_vel_ref", "ee_acc_ref", "phase"]
    assert env.observation_space.shape == (30,)
    obs, _ = env.reset(seed=3)
    task = env.unwrapped.task
    # the arm starts at rest in the configuration whose forward kinematics is the line's start
    np.testing.assert_array_equal(obs[layout["q"]], task.start_qpos)
    np.testing.assert_allclose(obs[layout["ee_pos"]], task.motion.start, atol=1e-12)
    np.testing.assert_allclose(obs[layout["ee_pos_ref"]], task.motion.start, atol=1e-12)
    for _ in range(60):
        obs, _, _, _, info = env.step(np.zeros(7))
    time = env.unwrapped.data.time
    pos, vel, acc = min_jerk(task.motion.start, task.motion.goal, 2.0, time)
    np.testing.assert_allclose(obs[layout["ee_pos_ref"]], pos, atol=1e-12)
    np.testing.assert_allclose(obs[layout["ee_vel_ref"]], vel, atol=1e-12)
    np.testing.assert_allclose(obs[layout["ee_acc_ref"]], acc, atol=1e-11)
    assert info["ee_error"] == pytest.approx(np.linalg.norm(obs[layout["ee_pos"]] - pos))
    assert "joint_error" not in info


# ---------------------------------------------------------- sampling
def test_joint_references_are_feasible():
    env = make()
    arm = env.unwrapped.arm
    limits = arm.joint_limits[:, 1] * 0.7
    for seed in range(15):
        env.reset(seed=seed)
        motion = env.unwrapped.task.motion
        assert np.all(np.abs(motion.start) <= limits + 1e-12)
        assert np.all(np.abs(motion.goal) <= limits + 1e-12)
        assert np.all(motion.peak_velocity <= 0.8 * arm.velocity_limits + 1e-12)
        for time in np.linspace(0.0, 2.0, 21):
            q, dq, ddq = motion(time)
            assert arm.fk(q)[0][2] >= 0.1
            assert np.all(np.abs(arm.inverse_dynamics(q, dq, ddq)) <= arm.torque_limits)


def test_task_references_respect_the_workspace():
    env = make(reference="task")
    arm = env.unwrapped.arm
    for seed in range(15):
        env.reset(seed=seed)
        task = env.unwrapped.task
        a, b = task.motion.start, task.motion.goal
        np.testing.assert_allclose(arm.fk(task.start_qpos)[0], a, atol=1e-12)
        assert a[2] >= 0.1 and b[2] >= 0.1
        assert 0.15 <= np.linalg.norm(b - a) <= 0.5
        assert segment_axis_distance(a, b) >= 0.3
        assert PEAK_VELOCITY_FACTOR * np.linalg.norm(b - a) / 2.0 <= 1.0


def test_computed_torque_tracks_the_reference():
    """The reference is feasible: the classical law with q_ref, dq_ref, ddq_ref follows it."""
    env = make()
    obs, _ = env.reset(seed=4)
    worst = 0.0
    while True:
        obs, _, terminated, truncated, info = env.step(computed_torque(env, obs))
        worst = max(worst, info["joint_error"])
        if terminated or truncated:
            break
    assert worst < 0.01 and info["is_success"] and info["tracking_rms"] < 0.005
    assert info["ee_error"] < 0.005


def test_doing_nothing_fails():
    env = make()
    env.reset(seed=4)
    for _ in range(125):
        *_, truncated, info = env.step(np.zeros(7))
    assert truncated and not info["is_success"] and info["tracking_rms"] > 0.05


def test_reward_is_the_weighted_sum_of_its_terms():
    env = make(tracking_weight=2.0, effort_weight=0.5)
    obs, _ = env.reset(seed=1)
    for _ in range(5):
        obs, reward, _, _, info = env.step(computed_torque(env, obs))
        expected = 2.0 * info["reward_tracking"] + 0.5 * info["reward_effort"]
        assert reward == pytest.approx(expected, rel=1e-12)
        assert info["reward_tracking"] == -info["joint_error"]
        torque = env.unwrapped.data.qfrc_actuator / env.unwrapped.arm.torque_limits
        assert info["reward_effort"] == pytest.approx(-torque @ torque)


# ------------------------------------------------------ episode length
def test_registered_length_and_task_truncation():
    env = make()
    assert env.spec.max_episode_steps == 125
    assert env.unwrapped.dt == pytest.approx(0.02) and env.unwrapped.episode_steps == 125
    env.reset(seed=0)
    flags = [env.step(np.zeros(7))[3] for _ in range(125)]
    assert flags[-1] and not any(flags[:-1])
    # under gym.make the TimeLimit decides: a shorter motion holds its end until then
    env = make(duration=1.0, hold=0.2)
    env.reset(seed=0)
    flags = [env.step(np.zeros(7))[3] for _ in range(125)]
    assert env.unwrapped.episode_steps == 60 and flags[-1] and not any(flags[:-1])
    # a longer one, with a longer limit
    env = make(duration=3.0, max_episode_steps=175)
    env.reset(seed=0)
    flags = [env.step(np.zeros(7))[3] for _ in range(175)]
    assert flags[-1] and not any(flags[:-1])
    # constructed directly, the task ends the episode at its own end
    from arm_envs.env import ArmTrackEnv

    env = ArmTrackEnv(duration=1.0, hold=0.2)
    env.reset(seed=0)
    flags = [env.step(np.zeros(7))[3] for _ in range(60)]
    assert flags[-1] and not any(flags[:-1])


# -------------------------------------------------------- determinism
@pytest.mark.parametrize(("reference", "mode"), [("joint", "torque"), ("task", "ee_delta")])
def test_same_seed_same_episode(reference, mode):
    first = rollout(make(reference=reference, control_mode=mode), seed=7)
    second = rollout(make(reference=reference, control_mode=mode), seed=7)
    np.testing.assert_array_equal(first[0][0], second[0][0])
    for a, b in zip(first[1:], second[1:], strict=True):
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1:4] == b[1:4] and a[4] == b[4]
    other = rollout(make(reference=reference, control_mode=mode), seed=8, steps=0)
    assert not np.array_equal(other[0][0], first[0][0])


# ------------------------------------------------------- reset options
def test_reset_options_honoured():
    env = make()
    layout = env.unwrapped.observation_layout
    obs, _ = env.reset(seed=0, options={"reference": {"goal_qpos": GOAL}})
    np.testing.assert_array_equal(env.unwrapped.task.motion.goal, GOAL)
    obs, _ = env.reset(seed=0, options={"reference": {"start_qpos": START}})
    np.testing.assert_array_equal(obs[layout["q"]], START)
    qpos = START + 0.05
    obs, info = env.reset(seed=0, options={"reference": {"start_qpos": START}, "qpos": qpos})
    np.testing.assert_array_equal(obs[layout["q"]], qpos)
    np.testing.assert_array_equal(obs[layout["q_ref"]], START)
    assert info["joint_error"] == pytest.approx(np.linalg.norm(qpos - START))

    env = make(reference="task")
    goal = np.array([0.5, 0.3, 0.5])
    obs, _ = env.reset(seed=0, options={"reference": {"start_qpos": START, "goal_pos": goal}})
    np.testing.assert_array_equal(obs[env.unwrapped.observation_layout["q"]], START)
    np.testing.assert_array_equal(env.unwrapped.task.motion.goal, goal)


@pytest.mark.parametrize(
    ("reference", "options", "error", "message"),
    [
        ("joint", {"target": [0, 0, 0]}, ValueError, r"unknown reset option.*valid: \['reference'"),
        ("joint", {"reference": {"goal_pos": [0.5, 0, 0.5]}}, ValueError, "valid: .'start_qpos'"),
        ("task", {"reference": {"goal_qpos": GOAL}}, ValueError, "'goal_pos'"),
        ("joint", {"reference": [START, GOAL]}, TypeError, "must be a dict"),
        ("joint", {"reference": {"start_qpos": np.full(7, 3.1)}}, ValueError, "joint limits"),
        ("joint", {"reference": {"goal_qpos": np.zeros(6)}}, ValueError, r"shape \(7,\)"),
        ("joint", {"qpos": [np.nan] * 7}, ValueError, "options\\['qpos'\\] must be finite"),
        ("task", {"reference": {"goal_pos": [2.0, 0, 0.5]}}, ValueError, "out of reach"),
        ("task", {"reference": {"goal_pos": [0.5, 0, -0.1]}}, ValueError, "out of reach"),
    ],
)
def test_bad_reset_options(reference, options, error, message):
    env = make(reference=reference)
    with pytest.raises(error, match=message):
        env.reset(seed=0, options=options)


# ---------------------------------------------------------- bad kwargs
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"reference": "cartesian"}, r"unknown reference 'cartesian'; valid: \['joint', 'task'\]"),
        ({"duration": 0.0}, "duration must be a positive number"),
        ({"duration": float("nan")}, "duration must be a positive number"),
        ({"hold": -0.1}, "hold must be a non-negative number"),
        ({"joint_fraction": 1.5}, r"joint_fraction must be a number in \(0, 1\]"),
        ({"speed_fraction": 0.0}, r"speed_fraction must be a number in \(0, 1\]"),
        ({"tracking_weight": -1.0}, "tracking_weight must be a non-negative"),
        ({"success_ee_rms": 0.0}, "success_ee_rms must be a positive"),
        ({"min_distance": 0.6, "max_distance": 0.5}, "min_distance .* must not exceed"),
        ({"duration": "2"}, "duration must be a positive number, got '2'"),
    ],
)
def test_bad_kwargs(kwargs, message):
    with pytest.raises(ValueError, match=message):
        make(**kwargs)


def test_unknown_kwarg_is_a_type_error():
    with pytest.raises(TypeError, match="durration"):
        ArmTrackEnv(durration=2.0)


def test_bad_action():
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(np.full(7, np.nan))
    with pytest.raises(ValueError, match=r"got shape \(3,\)"):
        env.step(np.zeros(3))


# ------------------------------------------------ divergence, rendering
def test_divergence_truncates_and_reset_is_clean():
    env = make()
    env.reset(seed=0)
    # beyond MuJoCo's bounds on purpose
    env.unwrapped.set_state(env.unwrapped.data.qpos, np.full(7, 1e12))
    obs, reward, terminated, truncated, info = env.step(np.zeros(7))
    assert truncated and not terminated and info["diverged"]
    assert np.all(np.isfinite(obs)) and reward == 0.0
    obs, info = env.reset(seed=0)
    assert info["tracking_rms"] == 0.0
    obs, _, _, truncated, info = env.step(np.zeros(7))
    assert not truncated and "diverged" not in info


def test_marker_follows_the_reference():
    """The marker (visual only) is placed when a frame is drawn, at the current reference;
    placing it leaves the episode bit for bit as it is without rendering."""
    env = make(render_mode="rgb_array", width=64, height=48)
    plain = make()
    env.reset(seed=2)
    plain.reset(seed=2)
    unwrapped = env.unwrapped
    body = mujoco.mj_name2id(unwrapped.model, mujoco.mjtObj.mjOBJ_BODY, "target")
    for _ in range(40):
        observation = env.step(np.zeros(7))[0]
        env.render()
        np.testing.assert_array_equal(observation, plain.step(np.zeros(7))[0])
    task = unwrapped.task
    q_ref = task.motion(unwrapped.data.time)[0]
    expected = unwrapped.arm.fk(q_ref)[0]
    np.testing.assert_allclose(unwrapped.data.xpos[body], expected, atol=1e-9)


def test_rgb_frame_renders():
    env = make(render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    env.step(np.zeros(7))
    frame = env.render()
    env.close()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert frame.std() > 10
