"""The action-space study end to end on tiny budgets, and the training-throughput benchmark."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

from baselines import action_space

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_the_study_trains_evaluates_and_writes_its_table_curves_and_figure(tmp_path):
    argv = ["--out", str(tmp_path), "--quick", "--modes", "torque_gravcomp", "joint_delta"]
    assert action_space.main(argv) == 0
    data = json.loads((tmp_path / "action_space.json").read_text())
    rows = data["rows"]
    assert [(r["algo"], r["control_mode"]) for r in rows] == [
        ("ppo", "torque_gravcomp"),
        ("ppo", "joint_delta"),
        ("sac", "torque_gravcomp"),
        ("sac", "joint_delta"),
    ]
    budgets = action_space.QUICK_BUDGETS
    for row in rows:
        assert row["env_steps"] >= budgets[row["algo"]]
        assert set(row["metrics"]) == set(action_space.COLUMNS)
        assert 0.0 <= row["metrics"]["success_rate"] <= 1.0
        assert row["curve"] and all("final_within_1cm_rate" in point for point in row["curve"])
    table = (tmp_path / "action_space.md").read_text()
    assert table.count("\n| PPO |") == 2 and table.count("\n| SAC+HER |") == 2
    assert (tmp_path / "action_space.png").stat().st_size > 0
    # a second call trains nothing again: the runs are complete
    before = {r["run_dir"]: (Path(r["run_dir"]) / "model.zip").stat().st_mtime for r in rows}
    assert action_space.main(argv) == 0
    after = {r: (Path(r) / "model.zip").stat().st_mtime for r in before}
    assert after == before


def test_a_run_of_another_seed_is_refused(tmp_path, capsys):
    run = tmp_path / "ppo_torque"
    run.mkdir()
    (run / "run.json").write_text(json.dumps({"seed": 3}))
    assert action_space.main(["--out", str(tmp_path), "--quick", "--algos", "ppo"]) == 2
    assert "holds a run of seed 3, not --seed 0" in capsys.readouterr().out


def test_a_bad_budget_is_refused(capsys):
    assert action_space.main(["--ppo-steps", "0"]) == 2
    assert "--ppo-steps must be a positive number" in capsys.readouterr().out


def test_the_json_writer_is_strict():
    assert action_space._finite({"a": [math.nan, 1.0], "b": math.inf}) == {
        "a": [None, 1.0],
        "b": None,
    }


@pytest.mark.slow
def test_the_training_benchmark_runs_every_vector_env_and_compares_their_weights(tmp_path):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import bench_training
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    out = tmp_path / "training.json"
    data = bench_training.main(["--quick", "--rounds", "2", "--json", str(out)])
    assert json.loads(out.read_text()) == data
    rows = {row["vec_env"]: row for row in data["rows"]}
    assert set(rows) == {"native", "subproc", "dummy"}
    for row in rows.values():
        assert row["timesteps"] == 4096 and row["seconds"] > 0 and len(row["rounds_seconds"]) == 2
        assert row["same_weights_every_round"] is True  # each training is deterministic
    assert rows["native"]["same_weights_as_dummy"] is True  # the same training, bit for bit
    # (SubprocVecEnv hands PPO float64 rewards, DummyVecEnv float32: its weights may differ)


@pytest.mark.slow
def test_subprocvecenv_steps_the_same_episodes_as_dummyvecenv():
    """What docs/rl.md says of SubprocVecEnv: the same observations bit for bit; only the
    rewards' dtype differs (float64 against DummyVecEnv's float32), by at most a float32 ulp."""
    import numpy as np
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    def run(cls):
        venv = make_vec_env(
            "arm_envs:ArmReach-v0",  # (the workers import arm_envs, which registers the id)
            n_envs=2,
            seed=0,
            vec_env_cls=cls,
            env_kwargs={"control_mode": "ee_delta"},
        )
        rng = np.random.default_rng(0)
        observations, rewards = [venv.reset()["observation"].copy()], []
        for _ in range(160):  # past an episode's end (150 steps): the autoreset too
            obs, reward, _, _ = venv.step(rng.uniform(-1, 1, (2, 3)).astype(np.float32))
            observations.append(obs["observation"].copy())
            rewards.append(reward.copy())
        venv.close()
        return np.array(observations), np.array(rewards)

    dummy_obs, dummy_rewards = run(DummyVecEnv)
    subproc_obs, subproc_rewards = run(SubprocVecEnv)
    np.testing.assert_array_equal(subproc_obs, dummy_obs)
    assert dummy_rewards.dtype == np.float32 and subproc_rewards.dtype == np.float64
    np.testing.assert_array_equal(subproc_rewards.astype(np.float32), dummy_rewards)
