"""SB3 on the native vector env: the VecEnv adapter equals DummyVecEnv over single envs."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

import arm_envs  # noqa: F401
from baselines.rl.vec_env import ArmSB3VecEnv

torch.set_num_threads(1)


def test_adapter_matches_dummy_vec_env_through_autoresets():
    n = 2
    native = ArmSB3VecEnv.make("ArmTrack-v0", n)
    dummy = DummyVecEnv([lambda: gym.make("ArmTrack-v0") for _ in range(n)])
    native.seed(3)
    dummy.seed(3)
    obs_native, obs_dummy = native.reset(), dummy.reset()
    rng = np.random.default_rng(0)
    finished = 0
    for _ in range(130):  # the episode is 125 steps
        np.testing.assert_array_equal(obs_native, obs_dummy)
        actions = rng.uniform(-1, 1, size=(n, 7)).astype(np.float32)
        obs_native, r_native, d_native, i_native = native.step(actions)
        obs_dummy, r_dummy, d_dummy, i_dummy = dummy.step(actions)
        np.testing.assert_array_equal(r_native, r_dummy)
        np.testing.assert_array_equal(d_native, d_dummy)
        for a, b, done in zip(i_native, i_dummy, d_native, strict=True):
            if done:
                finished += 1
                np.testing.assert_array_equal(a["terminal_observation"], b["terminal_observation"])
                assert a["TimeLimit.truncated"] == b["TimeLimit.truncated"]
    assert finished == n


def test_ppo_learns_on_the_native_vector_env():
    env = ArmSB3VecEnv.make("ArmReach-v0", 4, control_mode="ee_delta")
    model = PPO(
        "MultiInputPolicy",
        env,
        n_steps=64,
        batch_size=64,
        n_epochs=1,
        seed=0,
        policy_kwargs={"net_arch": [32]},
        device="cpu",
    )
    model.learn(512)
    assert model.num_timesteps == 512
    obs = env.reset()
    actions, _ = model.predict(obs, deterministic=True)
    assert actions.shape == (4, 3)


@pytest.mark.slow
def test_training_on_the_native_vector_env_equals_training_on_dummy_vec_env(tmp_path):
    """`python -m baselines.train --vec-env native` learns exactly what it learns on
    DummyVecEnv with the same seed: the same observations reach the same network, so the
    trained weights are equal bit for bit."""
    from baselines.train import main

    weights = {}
    for kind in ("native", "dummy"):
        out = tmp_path / kind
        main(
            [
                "--algo",
                "ppo",
                "--env",
                "ArmReach-v0",
                "--timesteps",
                "512",
                "--n-envs",
                "2",
                "--vec-env",
                kind,
                "--out",
                str(out),
                "--no-progress-bar",
                "--seed",
                "4",
            ]
        )
        weights[kind] = PPO.load(out / "model.zip", device="cpu").policy.state_dict()
    assert weights["native"].keys() == weights["dummy"].keys()
    for name, tensor in weights["native"].items():
        assert torch.equal(tensor, weights["dummy"][name]), name
