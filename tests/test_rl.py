"""RL baselines: the training CLI, checkpoints and --resume, loading as a Policy, configs.

The runs here are tiny (a few hundred to a thousand env steps, nets of 8 units): they check the
plumbing, not learning. Learning itself is benchmarked by the shipped agents in data/agents/.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

import arm_envs  # noqa: F401
from baselines import load_policy
from baselines.config import ConfigError
from baselines.evaluate import evaluate
from baselines.rl.agents import GoalErrorExtractor, GoalErrorPolicy, SB3Agent, load_agent
from baselines.rl.callbacks import LearningCurveCallback
from baselines.rl.curves import read_curve
from baselines.rl.training import train
from baselines.rl.zoo_config import load_config_file, parse_zoo_value
from baselines.rundir import AgentLoadError, atomic_write
from baselines.train import main

torch.set_num_threads(1)

pytestmark = pytest.mark.slow  # (training runs)

EE_DELTA = {"control_mode": "ee_delta"}

PPO_YML = """
ArmReach-v0:
  env_kwargs: {control_mode: ee_delta}
  n_envs: 2
  n_timesteps: 1024
  policy: MultiInputPolicy
  normalize: true
  n_steps: 128
  batch_size: 128
  n_epochs: 1
  policy_kwargs: "dict(net_arch=[8], activation_fn=nn.Tanh)"
"""

SAC_YML = """
ArmReach-v0:
  env_kwargs: {control_mode: ee_delta}
  n_envs: 1
  n_timesteps: 600
  policy: MultiInputPolicy
  normalize: "dict(norm_obs=True, norm_reward=False)"
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  buffer_size: 2000
  learning_starts: 160
  batch_size: 32
  gamma: 0.95
  policy_kwargs: "dict(net_arch=[8])"
"""


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


QUIET = {"progress_bar": False, "verbose": 0, "eval_episodes": 2}


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A PPO run through the CLI: 1024 steps, evaluations and checkpoints every 512."""
    root = tmp_path_factory.mktemp("ppo")
    config = _write(root / "ppo.yml", PPO_YML)
    out = root / "run"
    args = ["--algo", "ppo", "--env", "ArmReach-v0", "--config", str(config), "--out", str(out)]
    args += ["--eval-freq", "512", "--checkpoint-freq", "512", "--eval-episodes", "2"]
    assert main([*args, "--seed", "3", "--no-progress-bar", "-v", "0"]) == 0
    return out


@pytest.fixture(scope="module")
def sac_runs(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """A SAC+HER run trained to 300 steps, then resumed to 600 from its checkpoint at 300."""
    root = tmp_path_factory.mktemp("sac")
    config = _write(root / "sac.yml", SAC_YML)
    out = root / "run"
    first = train(
        "sac",
        "ArmReach-v0",
        config=config,
        out=out,
        timesteps=300,
        eval_freq=300,
        checkpoint_freq=100,
        **QUIET,
    )
    buffer_before = first.model.replay_buffer.size()
    second = train("sac", "ArmReach-v0", out=out, resume=True, timesteps=600, **QUIET)
    return {"out": out, "first": first, "second": second, "buffer_before": buffer_before}


# ------------------------------------------------------------------------------ training
def test_ppo_run_writes_model_statistics_curve_and_checkpoints(ppo_run: Path) -> None:
    for name in (
        "model.zip",
        "vecnormalize.pkl",
        "learning_curve.csv",
        "learning_curve.png",
        "run.json",
    ):
        assert (ppo_run / name).is_file(), name
    assert any((ppo_run / "tb").rglob("events.out.tfevents.*"))
    rows = read_curve(ppo_run / "learning_curve.csv")
    assert [row["steps"] for row in rows] == [512, 1024]
    assert {"wall_clock_s", "success_rate", "final_distance_mean"} <= set(rows[0])
    assert rows[1]["wall_clock_s"] > rows[0]["wall_clock_s"] > 0
    latest = json.loads((ppo_run / "checkpoints" / "latest.json").read_text())
    assert latest["num_timesteps"] == 1024
    assert (ppo_run / "checkpoints" / latest["files"]["vecnormalize"]).is_file()
    run = json.loads((ppo_run / "run.json").read_text())
    assert run["seed"] == 3 and run["env_kwargs"] == EE_DELTA and run["num_timesteps"] == 1024


def test_sac_her_resume_continues_from_the_last_checkpoint(sac_runs: dict) -> None:
    first, second = sac_runs["first"], sac_runs["second"]
    assert first.num_timesteps == 300
    assert second.resumed_from == 300  # the newest of the checkpoints at 100, 200, 300
    assert second.num_timesteps == 600 > first.num_timesteps
    # the replay buffer came back with the checkpoint: 300 stored steps plus 300 new ones
    assert sac_runs["buffer_before"] == 300
    assert second.model.replay_buffer.size() == 600
    assert [row["steps"] for row in second.curve] == [300, 600]
    checkpoints = sac_runs["out"] / "checkpoints"
    assert (checkpoints / "rl_model_replay_buffer_600_steps.pkl").is_file()
    assert not (checkpoints / "rl_model_replay_buffer_300_steps.pkl").exists()  # newest only


GOAL_ERROR_YML = PPO_YML.replace(
    "policy: MultiInputPolicy", "policy: baselines.rl.agents.GoalErrorPolicy"
).replace("normalize: true", "normalize: \"dict(norm_obs_keys=['observation'])\"")


def test_ppo_resume_continues_the_step_count(tmp_path: Path) -> None:
    out = tmp_path / "run"
    config = _write(tmp_path / "ppo.yml", GOAL_ERROR_YML)  # the shipped config's policy
    before = train(
        "ppo",
        "ArmReach-v0",
        config=config,
        out=out,
        timesteps=512,
        checkpoint_freq=256,
        eval_freq=512,
        **QUIET,
    )
    after = train("ppo", "ArmReach-v0", out=out, resume=True, timesteps=1024, **QUIET)
    assert after.resumed_from == before.num_timesteps == 512
    assert after.num_timesteps == 1024 > before.num_timesteps
    assert [row["steps"] for row in after.curve] == [512, 1024]
    # the statistics continued too: they have seen more than the first run's steps
    statistics = after.model.get_vec_normalize_env()
    assert statistics.obs_rms["observation"].count > 1024
    assert statistics.norm_obs_keys == ["observation"]  # goals stay in metres
    agent = load_agent("ppo", out, gym.make("ArmReach-v0", **EE_DELTA))
    assert isinstance(agent.model.policy, GoalErrorPolicy)
    assert agent.predict(gym.make("ArmReach-v0", **EE_DELTA).reset(seed=0)[0])[0].shape == (3,)


def test_goal_error_extractor_appends_the_scaled_goal_error() -> None:
    env = gym.make("ArmReach-v0", **EE_DELTA)
    extractor = GoalErrorExtractor(env.observation_space, error_scale=10.0)
    obs, _ = env.reset(seed=0)
    batch = {key: torch.as_tensor(value[None], dtype=torch.float32) for key, value in obs.items()}
    features = extractor(batch)
    assert features.shape == (1, extractor.features_dim) and extractor.features_dim == 26 + 3
    expected = 10.0 * (obs["desired_goal"] - obs["achieved_goal"])
    np.testing.assert_allclose(features[0, -3:].numpy(), expected, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="achieved_goal and desired_goal"):
        GoalErrorExtractor(gym.spaces.Box(-1, 1, (4,)))


def test_interrupted_run_leaves_a_checkpoint_to_resume_from(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def ctrl_c(self: LearningCurveCallback) -> bool:
        raise KeyboardInterrupt

    config = _write(tmp_path / "ppo.yml", PPO_YML)
    out = tmp_path / "run"
    with monkeypatch.context() as patch:
        patch.setattr(LearningCurveCallback, "evaluate_now", ctrl_c)
        with pytest.raises(KeyboardInterrupt):
            train("ppo", "ArmReach-v0", config=config, out=out, eval_freq=300, **QUIET)
    latest = json.loads((out / "checkpoints" / "latest.json").read_text())
    # a KeyboardInterrupt mid-rollout (not the deferred SIGINT) checkpoints nothing of the cut
    # rollout: the newest checkpoint is the one at its start
    assert latest["num_timesteps"] == 256
    resumed = train("ppo", "ArmReach-v0", out=out, resume=True, timesteps=512, **QUIET)
    assert resumed.resumed_from == 256
    assert resumed.num_timesteps >= 512  # PPO finishes its last rollout (256 steps here)


def test_a_second_run_into_the_same_directory_needs_resume(ppo_run: Path) -> None:
    with pytest.raises(FileExistsError, match="--resume"):
        train("ppo", "ArmReach-v0", out=ppo_run, timesteps=256, **QUIET)


def test_resume_without_a_checkpoint_names_the_path(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "checkpoints" / "latest.json")):
        train("ppo", "ArmReach-v0", out=tmp_path, resume=True, **QUIET)


def test_resume_from_a_corrupt_checkpoint_names_the_file(ppo_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "copy"
    out.mkdir()
    for name in ("run.json", "learning_curve.csv"):
        (out / name).write_bytes((ppo_run / name).read_bytes())
    (out / "checkpoints").mkdir()
    latest = json.loads((ppo_run / "checkpoints" / "latest.json").read_text())
    (out / "checkpoints" / "latest.json").write_text(json.dumps(latest))
    model = out / "checkpoints" / latest["files"]["model"]
    model.write_bytes(np.random.default_rng(1).integers(0, 256, size=300, dtype=np.uint8).tobytes())
    (out / "checkpoints" / latest["files"]["vecnormalize"]).write_bytes(
        (ppo_run / "checkpoints" / latest["files"]["vecnormalize"]).read_bytes()
    )
    with pytest.raises(AgentLoadError, match=str(model)):
        train("ppo", "ArmReach-v0", out=out, resume=True, **QUIET)


def test_resume_from_a_corrupt_replay_buffer_names_the_file(sac_runs: dict, tmp_path: Path) -> None:
    out = tmp_path / "copy"
    shutil.copytree(sac_runs["out"], out)
    latest = json.loads((out / "checkpoints" / "latest.json").read_text())
    buffer = out / "checkpoints" / latest["files"]["replay_buffer"]
    garbage = np.random.default_rng(0).integers(0, 256, size=100, dtype=np.uint8).tobytes()
    buffer.write_bytes(b"\x80\x04" + garbage)  # a pickle header, then noise
    with pytest.raises(AgentLoadError, match=str(buffer)):
        train("sac", "ArmReach-v0", out=out, resume=True, timesteps=900, **QUIET)


def test_atomic_write_keeps_the_old_file_when_writing_fails(tmp_path: Path) -> None:
    target = tmp_path / "model.zip"
    target.write_bytes(b"complete old checkpoint")

    def killed_halfway(path: str) -> None:
        Path(path).write_bytes(b"half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(target, killed_halfway)
    assert target.read_bytes() == b"complete old checkpoint"
    assert list(tmp_path.iterdir()) == [target]  # no temporary file left behind


# ------------------------------------------------------------------------------- loading
@pytest.mark.parametrize("which", ["dir", "zip", "checkpoint"])
def test_loaded_ppo_agent_predicts_batched_and_unbatched(ppo_run: Path, which: str) -> None:
    path = {
        "dir": ppo_run,
        "zip": ppo_run / "model.zip",
        "checkpoint": ppo_run / "checkpoints" / "rl_model_512_steps.zip",
    }[which]
    env = gym.make("ArmReach-v0", **EE_DELTA)
    agent = load_agent("ppo", path, env)
    assert isinstance(agent, SB3Agent) and agent.vecnormalize is not None
    obs, _ = env.reset(seed=0)
    action, state = agent.predict(obs, deterministic=True)
    assert action.shape == (3,) and state is None
    assert env.action_space.contains(action.astype(np.float32))
    again, _ = agent.predict(obs, episode_start=np.ones(1, dtype=bool), deterministic=True)
    np.testing.assert_array_equal(action, again)
    batch = {key: np.stack([value] * 4) for key, value in obs.items()}
    actions, _ = agent.predict(batch, episode_start=np.ones(4, dtype=bool))
    assert actions.shape == (4, 3)
    np.testing.assert_allclose(actions[0], action, atol=1e-6)
    env.step(action)
    env.close()


def test_agent_applies_the_saved_normalisation(ppo_run: Path) -> None:
    env = gym.make("ArmReach-v0", **EE_DELTA)
    agent = load_agent("ppo", ppo_run, env)
    obs, _ = env.reset(seed=1)
    normalised = agent.vecnormalize.normalize_obs(obs)
    expected, _ = agent.model.predict(normalised, deterministic=True)
    np.testing.assert_allclose(agent.predict(obs)[0], expected)
    raw, _ = agent.model.predict(obs, deterministic=True)
    assert not np.allclose(raw, expected)  # the statistics matter, so they must be applied


def test_loaded_sac_her_agent_predicts(sac_runs: dict) -> None:
    env = gym.make("ArmReach-v0", **EE_DELTA)
    agent = load_agent("sac", sac_runs["out"], env)
    obs, _ = env.reset(seed=0)
    action, _ = agent.predict(obs)
    assert action.shape == (3,) and np.all(np.abs(action) <= 1.0)
    assert agent.model.replay_buffer is None or agent.model.replay_buffer.buffer_size == 1


def test_agent_runs_through_sb3_evaluate_policy_on_two_envs(ppo_run: Path) -> None:
    venv = make_vec_env("ArmReach-v0", n_envs=2, seed=0, env_kwargs=EE_DELTA)
    agent = load_policy(f"ppo:{ppo_run}", gym.make("ArmReach-v0", **EE_DELTA))
    rewards, lengths = evaluate_policy(agent, venv, n_eval_episodes=2, return_episode_rewards=True)
    assert len(rewards) == 2 and lengths == [150, 150]
    assert all(np.isfinite(rewards))
    venv.close()


def test_agent_runs_through_baselines_evaluate(sac_runs: dict) -> None:
    result = evaluate("ArmReach-v0", f"sac:{sac_runs['out']}", episodes=1, env_kwargs=EE_DELTA)
    metrics = result["metrics"]
    assert 0.0 <= metrics["success_rate"] <= 1.0 and np.isfinite(metrics["final_distance_mean"])


def test_garbage_model_file_is_a_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "model.zip"
    bad.write_bytes(np.random.default_rng(2).integers(0, 256, size=512, dtype=np.uint8).tobytes())
    env = gym.make("ArmReach-v0", **EE_DELTA)
    with pytest.raises(AgentLoadError, match=str(bad)):
        load_agent("ppo", bad, env)
    with pytest.raises(AgentLoadError, match=str(bad)):
        load_agent("ppo", tmp_path, env)  # the directory's model.zip


def test_garbage_statistics_file_is_a_clear_error(ppo_run: Path, tmp_path: Path) -> None:
    (tmp_path / "model.zip").write_bytes((ppo_run / "model.zip").read_bytes())
    stats = tmp_path / "vecnormalize.pkl"
    stats.write_bytes(b"\x80\x04garbage" + bytes(range(64)))
    with pytest.raises(AgentLoadError, match=str(stats)):
        load_agent("ppo", tmp_path, gym.make("ArmReach-v0", **EE_DELTA))
    stats.unlink()  # trained with VecNormalize: missing statistics are an error, not a guess
    with pytest.raises(AgentLoadError, match="statistics are missing"):
        load_agent("ppo", tmp_path, gym.make("ArmReach-v0", **EE_DELTA))


def test_missing_agent_path_names_the_path(tmp_path: Path) -> None:
    env = gym.make("ArmReach-v0", **EE_DELTA)
    missing = tmp_path / "nothing_here.zip"
    with pytest.raises(FileNotFoundError, match=str(missing)):
        load_agent("ppo", missing, env)
    with pytest.raises(FileNotFoundError, match=str(tmp_path)):
        load_agent("ppo", tmp_path, env)  # a directory with no model in it


def test_wrong_algo_or_env_is_a_clear_error(ppo_run: Path) -> None:
    with pytest.raises(AgentLoadError, match="holds a PPO model, not SAC"):
        load_agent("sac", ppo_run, gym.make("ArmReach-v0", **EE_DELTA))
    with pytest.raises(AgentLoadError, match="action space"):
        load_agent("ppo", ppo_run, gym.make("ArmReach-v0", control_mode="torque"))
    with pytest.raises(ValueError, match=r"unknown algo 'dqn'; valid: \['ppo', 'sac'\]"):
        load_agent("dqn", ppo_run, gym.make("ArmReach-v0", **EE_DELTA))


# ------------------------------------------------------------------------------- configs
def test_shipped_configs_parse() -> None:
    for algo in ("ppo", "sac"):
        configs = load_config_file(algo)
        assert configs["ArmReach-v0"].env_kwargs == EE_DELTA
    assert load_config_file("sac")["ArmReach-v0"].uses_her


def test_unknown_config_key_names_the_key_and_file(tmp_path: Path) -> None:
    path = _write(tmp_path / "ppo.yml", PPO_YML + "  learnin_rate: 0.001\n")
    with pytest.raises(ConfigError, match=rf"{path}: ArmReach-v0: unknown key 'learnin_rate'"):
        load_config_file("ppo", path)
    with pytest.raises(ConfigError, match=f"{path}.*unknown key 'learnin_rate'"):
        train("ppo", "ArmReach-v0", config=path, out=tmp_path / "run", **QUIET)
    assert not (tmp_path / "run").exists()


def test_zoo_strings_are_parsed_without_eval() -> None:
    value = parse_zoo_value(
        "dict(net_arch=dict(pi=[64, 64], vf=[32]), activation_fn=nn.ReLU, log_std_init=-1.5)", "x"
    )
    assert value == {
        "net_arch": {"pi": [64, 64], "vf": [32]},
        "activation_fn": torch.nn.ReLU,
        "log_std_init": -1.5,
    }
    for text in (
        "dict(a=__import__('os').getcwd())",
        "dict(a=open('f'))",
        "dict(a=os.sep)",
        "dict(**x)",
    ):
        with pytest.raises(ConfigError, match="where"):
            parse_zoo_value(text, "where")


def test_policy_by_dotted_path_must_be_a_policy_class(tmp_path: Path) -> None:
    path = _write(tmp_path / "ppo.yml", PPO_YML.replace("MultiInputPolicy", "os.path.join"))
    with pytest.raises(ConfigError, match=r"policy: 'os.path.join' is not allowed"):
        load_config_file("ppo", path)
    path = _write(
        tmp_path / "ppo.yml", PPO_YML.replace("MultiInputPolicy", "baselines.rl.agents.SB3Agent")
    )
    with pytest.raises(ConfigError, match=r"'baselines.rl.agents.SB3Agent' is not a .*BasePolicy"):
        load_config_file("ppo", path)
    path = _write(tmp_path / "ppo.yml", PPO_YML.replace("MultiInputPolicy", "MlpPolicyy"))
    with pytest.raises(ConfigError, match="unknown policy 'MlpPolicyy'"):
        load_config_file("ppo", path)


def test_unknown_algo_lists_the_valid_ones(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--algo", "dqn", "--env", "ArmReach-v0"]) == 2
    assert "unknown algo 'dqn'; valid: ['ppo', 'sac']" in capsys.readouterr().err


def test_her_on_a_non_goal_env_is_a_clear_error(tmp_path: Path) -> None:
    # (ArmTrack-v0's observation is a flat Box; a config may not name gymnasium's wrappers)
    flat = SAC_YML.replace("ArmReach-v0:", "ArmTrack-v0:").replace("ee_delta", "joint_delta")
    path = _write(tmp_path / "sac.yml", flat)
    with pytest.raises(ValueError, match="needs a goal-conditioned env"):
        train("sac", "ArmTrack-v0", config=path, out=tmp_path / "run", **QUIET)
    assert not (tmp_path / "run").exists()


def test_env_without_config_entry_is_a_clear_error(tmp_path: Path) -> None:
    path = _write(tmp_path / "ppo.yml", PPO_YML)
    with pytest.raises(ConfigError, match=r"no PPO hyperparameters for 'Pendulum-v1'.*ArmReach-v0"):
        train("ppo", "Pendulum-v1", config=path, out=tmp_path / "run", **QUIET)


# -------------------------------------------------------------------------- shipped agents
AGENTS = Path(__file__).resolve().parent.parent / "data" / "agents"


@pytest.mark.parametrize("name", ["ArmReach-v0_ppo", "ArmReach-v0_sac"])
def test_shipped_agent_loads_and_reaches(name: str) -> None:
    path = AGENTS / name
    if not (path / "model.zip").is_file():
        pytest.skip(f"{path} not shipped")
    run = json.loads((path / "run.json").read_text())
    env = gym.make(run["env_id"], **run["env_kwargs"])
    agent = load_agent(run["algo"], path, env)
    obs, _ = env.reset(seed=0)
    for _ in range(env.spec.max_episode_steps):
        obs, _, terminated, truncated, info = env.step(agent.predict(obs)[0])
        if terminated or truncated:
            break
    assert info["is_success"], (
        f"{name} no longer reaches the seed-0 target (final distance {info['distance']:.3f} m): "
        "did the env change? Retrain with the command in its README.md"
    )


def test_a_run_records_the_code_it_trained_with():
    """run.json's "code": the checkout's commit (from git itself, independently) and whether
    tracked files differed from it."""
    import subprocess

    from baselines.rl.zoo_config import REPO_ROOT
    from baselines.rundir import code_version

    done = subprocess.run(
        ["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=REPO_ROOT, check=False
    )
    code = code_version(REPO_ROOT)
    if done.returncode != 0:  # (not a git checkout: nothing to record)
        assert code == {"git_commit": None, "git_dirty": None}
        return
    assert code["git_commit"] == done.stdout.strip()
    assert isinstance(code["git_dirty"], bool)
