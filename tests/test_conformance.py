"""Every registered env id in every control mode it supports: the checkers, dm_control's checks."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from arm_envs import ENV_IDS
from arm_envs.control import CONTROL_MODES

MODES = list(CONTROL_MODES)


def supported(env_id: str) -> list[str]:
    modes = []
    for mode in MODES:
        try:
            gym.make(env_id, control_mode=mode).close()
        except ValueError:
            continue
        modes.append(mode)
    return modes


CASES = [(env_id, mode) for env_id in ENV_IDS for mode in supported(env_id)]


@pytest.mark.parametrize(("env_id", "mode"), CASES)
def test_gymnasium_check_env(env_id, mode):
    env = gym.make(env_id, control_mode=mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # As in Gymnasium's own MuJoCo tests: unbounded observation Boxes are expected.
        warnings.filterwarnings("ignore", message=".*Box observation space (maximum|minimum).*")
        check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize(("env_id", "mode"), CASES)
def test_sb3_check_env(env_id, mode):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(gym.make(env_id, control_mode=mode).unwrapped, warn=False)


@pytest.mark.parametrize(("env_id", "mode"), CASES)
def test_observations_finite_in_space_and_not_constant(env_id, mode):
    env = gym.make(env_id, control_mode=mode)
    env.action_space.seed(0)
    observations = []
    for episode in range(3):
        obs, _ = env.reset(seed=episode)
        observations.append(obs)
        for _ in range(20):
            obs, reward, *_ = env.step(env.action_space.sample())
            assert np.isfinite(reward)
            assert env.observation_space.contains(obs)
            observations.append(obs)
    flat = np.array([gym.spaces.flatten(env.observation_space, o) for o in observations])
    assert np.all(np.isfinite(flat))
    assert np.all(flat.std(axis=0) > 0), "an observation entry never changes"


@pytest.mark.parametrize("env_id", list(ENV_IDS))
@pytest.mark.parametrize("render_mode", ["rgb_array", "depth_array"])
def test_offscreen_render(env_id, render_mode):
    env = gym.make(env_id, render_mode=render_mode, width=160, height=120)
    env.reset(seed=0)
    frame = env.render()
    env.close()
    if render_mode == "rgb_array":
        assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
        assert frame.std() > 10  # not blank
    else:
        assert frame.shape == (120, 160)
        assert frame.max() > frame.min()


def test_human_render_without_display_is_a_clear_error(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = gym.make("ArmReach-v0", render_mode="human")
    with pytest.raises(RuntimeError, match="needs a display"):
        env.reset(seed=0)
