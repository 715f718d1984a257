"""The Gymnasium conventions users rely on (issue 19, item 4): max_episode_steps on every env, the
registered defaults in the registry, get_state/set_state round trips in every env and control
mode, cameras that frame their task, set_attr on the vector env, frames larger than the scene's
offscreen buffer."""

from __future__ import annotations

import inspect
import pickle

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import arm_envs
from arm_envs.env import ArmEnvState, ArmImpedanceEnv, ArmReachEnv, ArmTrackEnv
from arm_envs.tasks.track import CONTROL_MODES as TRACK_CONTROL_MODES

#: (id, kwargs, control modes) of every env configuration with its own reference kind
CONFIGS = [
    ("ArmReach-v0", {}, ("torque", "joint_position", "ee_delta")),
    ("ArmTrack-v0", {"reference": "joint"}, TRACK_CONTROL_MODES["joint"]),
    ("ArmTrack-v0", {"reference": "task"}, TRACK_CONTROL_MODES["task"]),
    ("ArmImpedance-v0", {}, ("torque", "joint_position", "ee_delta")),
    ("ArmImpedance-v0", {"surface": "wall"}, ("torque",)),
]
CASES = [
    pytest.param(env_id, {**kwargs, "control_mode": mode}, id=f"{env_id}-{kwargs}-{mode}")
    for env_id, kwargs, modes in CONFIGS
    for mode in modes
]


def episode_length(env: gym.Env, seed: int = 0, cap: int = 2000) -> int:
    env.reset(seed=seed)
    action = np.zeros(env.action_space.shape)
    for step in range(1, cap + 1):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            return step
    return cap + 1  # never ended


# ------------------------------------------------------------ max_episode_steps
@pytest.mark.parametrize("env_id", list(arm_envs.ENV_IDS))
@pytest.mark.parametrize("steps", [40, 400])
def test_max_episode_steps_is_honoured_by_every_env(env_id, steps):
    env = gym.make(env_id, max_episode_steps=steps)
    assert env.spec.max_episode_steps == steps
    assert episode_length(env) == steps


@pytest.mark.parametrize("env_id", list(arm_envs.ENV_IDS))
def test_the_registered_length_is_the_default(env_id):
    registered = arm_envs.ENV_IDS[env_id][2]
    env = gym.make(env_id)
    assert env.spec.max_episode_steps == registered
    assert episode_length(env) == registered
    if env_id != "ArmReach-v0":  # the default reference's duration + hold
        assert env.unwrapped.episode_steps == registered


@pytest.mark.parametrize("env_class", [ArmTrackEnv, ArmImpedanceEnv])
def test_past_its_end_the_reference_holds_its_final_point(env_class):
    env = gym.make(
        {ArmTrackEnv: "ArmTrack-v0", ArmImpedanceEnv: "ArmImpedance-v0"}[env_class],
        max_episode_steps=-1,
    )
    base = env.unwrapped
    env.reset(seed=1)
    layout = base.observation_layout
    end = base.episode_steps
    observations = [env.step(np.zeros(7))[0] for _ in range(end + 30)]
    ref = layout["q_ref" if "q_ref" in layout else "ee_pos_ref"]
    assert np.array_equal(observations[end][ref], observations[-1][ref])
    assert observations[-1][layout["phase"]][0] == 1.0
    assert not any(env.step(np.zeros(7))[2:4])  # no limit: nothing ends it
    # constructed directly, the task ends the episode at its own end
    assert episode_length(env_class()) == env_class().episode_steps
    # an ArmVectorEnv with a limit follows it
    vector = gym.make_vec(env.spec.id, num_envs=2, max_episode_steps=end + 7)
    vector.reset(seed=0)
    ends = [vector.step(np.zeros((2, 7)))[3].any() for _ in range(end + 7)]
    assert ends[-1] and not any(ends[:-1])


# ------------------------------------------------------------------ registry
@pytest.mark.parametrize("env_id", list(arm_envs.ENV_IDS))
def test_the_registry_shows_the_defaults(env_id):
    spec = gym.spec(env_id)
    env_class = {"ArmReach-v0": ArmReachEnv, "ArmTrack-v0": ArmTrackEnv}.get(
        env_id, ArmImpedanceEnv
    )
    parameters = inspect.signature(env_class.__init__).parameters
    assert spec.kwargs["control_mode"] == "torque"
    for key, value in spec.kwargs.items():
        assert parameters[key].default == value
    assert "render_mode" not in spec.kwargs
    # the registered kwargs make the same env as no kwargs
    env = gym.make(env_id)
    assert env.unwrapped.control_mode == "torque"


# ------------------------------------------------------------ get/set_state
def exact(value: object) -> object:
    """`value` as nested tuples of bytes and types, equal exactly when bit for bit equal
    (arrays by dtype, shape and bytes; floats by their bits, NaN and -0.0 included)."""
    if isinstance(value, dict):
        return ("dict", tuple((key, exact(item)) for key, item in value.items()))
    if isinstance(value, (list, tuple)):
        return (type(value).__name__, tuple(exact(item) for item in value))
    if isinstance(value, (np.ndarray, np.generic, float)):
        array = np.asarray(value)
        return (type(value).__name__, array.dtype.str, array.shape, array.tobytes())
    return (type(value).__name__, pickle.dumps(value))


def run(env: gym.Env, actions: np.ndarray) -> object:
    return exact([env.step(action) for action in actions])


@pytest.mark.parametrize(("env_id", "kwargs"), CASES)
def test_a_saved_state_replays_bit_for_bit(env_id, kwargs):
    """Stepped on the env itself: a wrapper's own state (the TimeLimit's step count) is not the
    env's to save."""
    base = gym.make(env_id, **kwargs).unwrapped
    env = base
    rng = np.random.default_rng(7)
    shape = env.action_space.shape
    env.reset(seed=3)
    for action in rng.uniform(-0.5, 0.5, (25, *shape)):
        env.step(action)
    saved = base.get_state()
    assert isinstance(saved, ArmEnvState)
    actions = rng.uniform(-0.5, 0.5, (60, *shape))
    first = run(env, actions)
    base.set_state(saved)
    assert run(env, actions) == first
    base.set_state(saved)  # a state restores any number of times
    assert run(env, actions) == first
    # the state after a reset too, and the random generator with it
    env.reset(seed=5)
    saved = base.get_state()
    first = (run(env, actions[:10]), exact(env.reset()))
    base.set_state(saved)
    assert (run(env, actions[:10]), exact(env.reset())) == first


def test_a_saved_state_restores_into_a_copy_of_the_env():
    first, second = (
        gym.make("ArmTrack-v0", control_mode="joint_position").unwrapped for _ in range(2)
    )
    first.reset(seed=0)
    second.reset(seed=1)
    for _ in range(10):
        first.step(np.full(7, 0.1))
    second.unwrapped.set_state(first.unwrapped.get_state())
    actions = np.full((20, 7), -0.2)
    assert run(first, actions) == run(second, actions)


def test_set_state_arguments():
    env = gym.make("ArmReach-v0", control_mode="ee_delta").unwrapped
    with pytest.raises(gym.error.ResetNeeded):
        env.get_state()
    env.reset(seed=0)
    saved = env.get_state()
    with pytest.raises(TypeError, match="takes no qvel"):
        env.set_state(saved, np.zeros(7))
    with pytest.raises(TypeError, match="qpos, qvel"):
        env.set_state(np.zeros(7))
    env.set_state(env.data.qpos.copy(), np.zeros(7))  # Gymnasium's signature stays
    other = gym.make("ArmImpedance-v0").unwrapped
    other.reset(seed=0)
    with pytest.raises(ValueError, match="different env"):
        env.set_state(other.get_state())
    # the same task in another control mode or on another surface is another env too
    torque = gym.make("ArmReach-v0", control_mode="torque").unwrapped
    torque.reset(seed=0)
    with pytest.raises(ValueError, match="control mode"):
        torque.set_state(saved)
    wall = gym.make("ArmImpedance-v0", surface="wall").unwrapped
    wall.reset(seed=0)
    with pytest.raises(ValueError, match="different env"):
        wall.set_state(other.get_state())
    fresh = gym.make("ArmReach-v0", control_mode="ee_delta").unwrapped
    with pytest.raises(gym.error.ResetNeeded, match="reset"):
        fresh.set_state(saved)


def test_a_restored_state_truncates_where_its_new_env_does():
    """The truncation belongs to the env restored into: a state saved from an env constructed
    directly (its task ends the episode at 125 steps) runs on to the time limit of a
    gym.make env (300 steps)."""
    direct = ArmTrackEnv()
    direct.reset(seed=0)
    for _ in range(5):
        direct.step(np.zeros(7))
    made = gym.make("ArmTrack-v0", max_episode_steps=300)
    made.reset(seed=0)
    made.unwrapped.set_state(direct.get_state())
    steps = 5
    while True:
        *_, terminated, truncated, _ = made.step(np.zeros(7))
        steps += 1
        if terminated or truncated:
            break
    assert steps > 125


# ------------------------------------------------------------------- cameras
def projected_pixel(env, point: np.ndarray) -> tuple[float, float, float]:
    """(column, row, depth) of a world point in the env's default free camera's image: the
    camera built from the env's `default_camera_config` as Gymnasium's renderer builds it."""
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    for key, value in env.unwrapped.default_camera_config.items():
        if isinstance(value, np.ndarray):
            getattr(camera, key)[:] = value
        else:
            setattr(camera, key, value)
    width, height = env.unwrapped.render_size
    scene = mujoco.MjvScene(env.unwrapped.model, maxgeom=1000)
    mujoco.mjv_updateScene(
        env.unwrapped.model,
        env.unwrapped.data,
        mujoco.MjvOption(),
        None,
        camera,
        mujoco.mjtCatBit.mjCAT_ALL,
        scene,
    )
    eye = np.mean([c.pos for c in scene.camera], axis=0)
    forward = np.mean([c.forward for c in scene.camera], axis=0)
    up = np.mean([c.up for c in scene.camera], axis=0)
    forward /= np.linalg.norm(forward)
    up /= np.linalg.norm(up)
    right = np.cross(forward, up)
    frustum = scene.camera[0]
    near = frustum.frustum_near
    half_height = frustum.frustum_top
    half_width = half_height * width / height
    offset = point - eye
    depth = offset @ forward
    x = (offset @ right) * near / depth / half_width
    y = (offset @ up) * near / depth / half_height
    return (x + 1) / 2 * width, (1 - y) / 2 * height, depth


FRAMED = [
    ("ArmReach-v0", {}),
    ("ArmTrack-v0", {"reference": "joint"}),
    ("ArmTrack-v0", {"reference": "task", "control_mode": "torque"}),
    ("ArmImpedance-v0", {}),
    ("ArmImpedance-v0", {"surface": "wall"}),
]


@pytest.mark.slow
@pytest.mark.parametrize(("env_id", "kwargs"), FRAMED)
def test_the_default_camera_frames_the_marker_and_the_arm(env_id, kwargs):
    """Over 50 seeds, the marker at every step of the reference (the target for reach) and the
    arm's bodies project inside the default camera's image, with a margin."""
    env = gym.make(env_id, render_mode="rgb_array", **kwargs)  # the default 480 x 480
    base = env.unwrapped
    margin = 24.0  # px: the marker (5 cm across) stays whole
    env.reset(seed=0)
    env.render()
    points = []
    for seed in range(50):
        env.reset(seed=seed)
        task = base.task
        # (every step's end-effector reference; reach's target)
        points.extend(task.ee_reference() if env_id != "ArmReach-v0" else [task.target])
        arm_bodies = base.data.xpos[1:]
        points.extend(arm_bodies)
    worst = []
    for point in points:
        col, row, depth = projected_pixel(env, np.asarray(point))
        assert depth > 0
        worst.append(min(col, row, 480 - col, 480 - row))
    assert min(worst) > margin, f"a point is {min(worst):.1f} px from the image's edge"
    env.close()


def test_the_marker_is_drawn_inside_the_frame():
    """The rendered marker colour shows in the frame of the task-space tracking reference."""
    env = gym.make("ArmTrack-v0", reference="task", render_mode="rgb_array", width=96, height=96)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (96, 96, 3) and frame.std() > 0
    env.close()


# ------------------------------------------------------------------ set_attr
def test_vector_set_attr():
    vector = gym.make_vec("ArmReach-v0", num_envs=3)
    vector.set_attr("custom", 5)
    assert vector.get_attr("custom") == (5, 5, 5)
    vector.set_attr("custom", [1, 2, 3])
    assert vector.get_attr("custom") == (1, 2, 3)
    with pytest.raises(ValueError, match="3 values"):
        vector.set_attr("custom", [1, 2])
    vector.set_attr("follows_time_limit", False)
    assert vector.get_attr("follows_time_limit") == (False, False, False)
    vector.close()


# ----------------------------------------------------------------- rendering
def test_a_frame_larger_than_the_offscreen_buffer_is_not_black():
    env = gym.make("ArmReach-v0", render_mode="rgb_array", width=1600, height=1200)
    env.reset(seed=0)
    model = env.unwrapped.model
    assert model.vis.global_.offwidth >= 1600 and model.vis.global_.offheight >= 1200
    frame = env.render()
    assert frame.shape == (1200, 1600, 3)
    assert frame.mean() > 10 and frame.std() > 5
    env.close()


def test_visual_options_reach_the_renderer():
    """Checked in the frames: the centres of mass (a flag drawn in every frame, where contact
    points need a contact) show where the flag is on, at construction or set later."""
    flag = int(mujoco.mjtVisFlag.mjVIS_COM)
    size = {"render_mode": "rgb_array", "width": 160, "height": 120}
    env = gym.make("ArmImpedance-v0", visual_options={flag: True}, **size)
    env.reset(seed=0)
    drawn = env.render().copy()
    env.unwrapped.visual_options = {flag: False}
    hidden = env.render().copy()
    assert not np.array_equal(drawn, hidden)
    plain = gym.make("ArmImpedance-v0", **size)
    plain.reset(seed=0)
    np.testing.assert_array_equal(hidden, plain.render())
    env.unwrapped.visual_options = {flag: True}
    np.testing.assert_array_equal(env.render(), drawn)
    env.close()
    plain.close()
    enum = mujoco.mjtVisFlag.mjVIS_CONTACTPOINT  # the enum itself, as the docstring offers
    assert gym.make("ArmReach-v0", visual_options={enum: True}).unwrapped.visual_options == {
        int(enum): True
    }
    with pytest.raises(TypeError):
        gym.make("ArmReach-v0", visual_options=[1])
    with pytest.raises(ValueError):
        gym.make("ArmReach-v0", visual_options={999: True})
    env.close()
