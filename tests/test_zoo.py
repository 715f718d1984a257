"""RL Baselines3 Zoo as a client of configs/*.yml, and baselines.train reading them the zoo's way.

Fast: every entry of configs/ppo.yml and configs/sac.yml, read by rl_zoo3's ExperimentManager as
`python -m rl_zoo3.train` reads it, builds its SB3 model for its env, with the same constructor
arguments baselines.train reads; the strings the zoo would eval() are never evaluated by
baselines.train, and code-shaped configs are refused. Slow: the README's zoo commands run in
subprocesses (train, enjoy, record_video) on every env.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import pytest
import yaml

# (first through baselines.rl.zoo_config, which undoes rl_zoo3's patch of Gymnasium's TimeLimit
# for this process: the other test modules' envs must stay as they are)
from baselines.rl.zoo_config import gymnasium_kept_as_is

with gymnasium_kept_as_is():
    pytest.importorskip("rl_zoo3")
    import rl_zoo3.exp_manager
    from rl_zoo3.exp_manager import ExperimentManager
import torch

import arm_envs  # noqa: F401
from baselines.config import CONFIG_DIR, ConfigError
from baselines.rl.callbacks import ProgressFileCallback, ZooLearningCurveCallback
from baselines.rl.curves import read_curve
from baselines.rl.training import train
from baselines.rl.zoo_config import (
    REPO_ROOT,
    config_record,
    load_config_file,
    load_run_config,
    recorded_config_path,
)
from baselines.zoo import main as zoo_main

torch.set_num_threads(1)

ROOT = Path(__file__).resolve().parent.parent


#: The shipped configs and the algorithm each is for. ppo_track_task.yml holds ArmTrack-v0 with
#: the task reference (the zoo keys an entry by env id alone).
CONFIG_FILES = {"ppo.yml": "ppo", "sac.yml": "sac", "ppo_track_task.yml": "ppo"}


def _cases() -> list[tuple[str, str, str]]:
    """(config file, algo, env id): every entry of the shipped configs."""
    return [
        (name, algo, env_id)
        for name, algo in CONFIG_FILES.items()
        for env_id in yaml.safe_load((CONFIG_DIR / name).read_text())
    ]


CASES = _cases()
IDS = [f"{name.removesuffix('.yml')}-{env_id}" for name, _, env_id in CASES]


def _cli_env_kwargs(config: str, env_id: str) -> dict[str, Any]:
    """What the README has a zoo user pass with --env-kwargs: the entry's env_kwargs."""
    entry = yaml.safe_load((CONFIG_DIR / config).read_text())[env_id]
    return dict(entry.get("env_kwargs", {}))


def _zoo_manager(config: str, algo: str, env_id: str, env_kwargs: dict[str, Any], log: Path) -> Any:
    """An ExperimentManager set up as `python -m rl_zoo3.train --conf-file configs/CONFIG
    --env-kwargs ...` sets it up (eval_freq -1: no evaluation env)."""
    return ExperimentManager(
        argparse.Namespace(),
        algo,
        env_id,
        str(log),
        eval_freq=-1,
        env_kwargs=dict(env_kwargs),
        config=str(CONFIG_DIR / config),
        verbose=0,
        device="cpu",
    )


def _comparable(kwargs: dict[str, Any]) -> dict[str, str]:
    return {key: repr(value) for key, value in kwargs.items()}  # (schedules have no __eq__)


# ====================================================================== configs (fast)
@pytest.mark.parametrize(("config", "algo", "env_id"), CASES, ids=IDS)
def test_every_entry_builds_its_model_as_rl_zoo_reads_it(
    config: str, algo: str, env_id: str, tmp_path: Path
) -> None:
    env_kwargs = _cli_env_kwargs(config, env_id)
    zoo = _zoo_manager(config, algo, env_id, env_kwargs, tmp_path / "read")
    zoo_kwargs, _, _, _ = zoo._preprocess_hyperparams(zoo.read_hyperparameters()[0])
    ours = load_run_config(algo, env_id, CONFIG_DIR / config)
    # the zoo (eval()ing its strings) and baselines.train (no eval) read the same arguments
    assert ours.env_kwargs == env_kwargs
    assert _comparable({"policy": ours.policy, **ours.algo_kwargs}) == _comparable(zoo_kwargs)
    assert ours.n_envs == zoo.n_envs and ours.n_timesteps == zoo.n_timesteps
    assert ours.normalize == (zoo.normalize_kwargs if zoo.normalize else None)

    # and the zoo builds the model from them: valid SB3 arguments for the env
    built = _zoo_manager(config, algo, env_id, env_kwargs, tmp_path / "logs").setup_experiment()
    assert built is not None
    model = built[0]
    env = gym.make(env_id, **env_kwargs)
    assert model.action_space == env.action_space
    assert model.observation_space == env.observation_space
    assert model.n_envs == ours.n_envs
    if isinstance(ours.policy, type):
        assert isinstance(model.policy, ours.policy)
    model.env.close()


def test_reading_configs_leaves_gymnasium_unpatched() -> None:
    """rl_zoo3's import replaces Gymnasium's TimeLimit (its envs then add
    info["TimeLimit.truncated"]); the project's reading undoes it, so importing baselines.train
    changes no env."""
    import gymnasium.wrappers
    import numpy

    assert gymnasium.wrappers.TimeLimit.__module__.startswith("gymnasium.")
    assert "TimeLimit" not in vars(gym.envs.registration)
    assert "bool8" not in vars(numpy)
    env = gym.make("ArmReach-v0")
    env.reset(seed=0)
    for _ in range(150):
        *_, truncated, info = env.step(env.action_space.sample())
    assert truncated and "TimeLimit.truncated" not in info


def test_baselines_train_evaluates_no_config_string(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The zoo eval()s string-valued policy_kwargs, normalize, replay_buffer_*: baselines.train
    hands it values instead (parsed as literals), so the zoo's eval is never reached."""

    def refuse(*args: Any) -> Any:
        raise AssertionError(f"eval{args}")

    monkeypatch.setattr(rl_zoo3.exp_manager, "eval", refuse, raising=False)
    for algo in ("ppo", "sac"):
        assert load_config_file(algo)["ArmReach-v0"].env_kwargs == {"control_mode": "ee_delta"}
    path = tmp_path / "sac.yml"
    path.write_text(
        "ArmReach-v0:\n"
        "  env_kwargs: {control_mode: ee_delta}\n"
        "  n_timesteps: 100\n"
        "  policy: MultiInputPolicy\n"
        '  normalize: "dict(norm_obs=True, norm_reward=False)"\n'
        "  replay_buffer_class: HerReplayBuffer\n"
        "  replay_buffer_kwargs: \"dict(goal_selection_strategy='future', n_sampled_goal=2)\"\n"
        '  policy_kwargs: "dict(net_arch=[8], activation_fn=nn.Tanh)"\n'
        "  learning_rate: lin_0.001\n"
    )
    config = load_config_file("sac", path)["ArmReach-v0"]
    assert config.uses_her
    assert config.normalize == {"norm_obs": True, "norm_reward": False}
    assert config.algo_kwargs["policy_kwargs"] == {"net_arch": [8], "activation_fn": torch.nn.Tanh}
    assert config.algo_kwargs["replay_buffer_kwargs"]["n_sampled_goal"] == 2
    assert config.algo_kwargs["learning_rate"](0.5) == pytest.approx(0.0005)  # the zoo's schedule


ENTRY = "ArmReach-v0:\n  n_timesteps: 100\n  policy: MultiInputPolicy\n"


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("replay_buffer_class: \"__import__('os').getcwd()\"", "unknown replay_buffer_class"),
        ("normalize: \"__import__('os').getcwd()\"", "only dict"),
        ("policy_kwargs: \"dict(net_arch=open('f'))\"", "only dict"),
        ("callback: os.system", r"callback: 'os.system' is not allowed"),
        ("env_wrapper: os.path.join", r"env_wrapper: 'os.path.join' is not allowed"),
        ("env_kwargs: \"dict(control_mode='ee_delta')\"", "env_kwargs must be a YAML mapping"),
        ("frame_stack: 4", "'frame_stack' is an RL Zoo option baselines.train does not support"),
        ("noise_type: pink", "unknown noise_type 'pink'"),
        ("learnin_rate: 0.1", "unknown key 'learnin_rate'"),
    ],
)
def test_code_shaped_or_unsupported_entries_are_refused(
    line: str, message: str, tmp_path: Path
) -> None:
    path = tmp_path / "sac.yml"
    path.write_text(ENTRY + f"  {line}\n")
    with pytest.raises(ConfigError, match=message):
        load_config_file("sac", path)


#: (key, YAML value, what the error says): classes a config may not name, since the zoo
#: constructs them with the config's arguments (most of these write files where they are told)
REFUSED_CLASSES = [
    (
        "callback",
        "{stable_baselines3.common.callbacks.CheckpointCallback: {save_freq: 1, save_path: /x}}",
        "'stable_baselines3.common.callbacks.CheckpointCallback' is not allowed",
    ),
    (
        "env_wrapper",
        "{gymnasium.wrappers.RecordVideo: {video_folder: /x}}",
        "'gymnasium.wrappers.RecordVideo' is not allowed",
    ),
    # imported into the project's module, not defined there
    (
        "callback",
        "{baselines.rl.callbacks.EvalCallback: {eval_env: null, log_path: /x}}",
        "'baselines.rl.callbacks.EvalCallback' is not a class defined in baselines.rl.callbacks",
    ),
    # a project class of another kind's module
    (
        "env_wrapper",
        "baselines.rl.callbacks.ProgressFileCallback",
        "env_wrapper: 'baselines.rl.callbacks.ProgressFileCallback' is not allowed",
    ),
    (
        "policy",
        "stable_baselines3.common.policies.MultiInputActorCriticPolicy",
        "policy: 'stable_baselines3.common.policies.MultiInputActorCriticPolicy' is not allowed",
    ),
    (
        "policy",
        "baselines.rl.agents.SB3Agent",
        r"'baselines.rl.agents.SB3Agent' is not a .*BasePolicy subclass",
    ),
    (
        "callback",
        "baselines.rl.callbacks.os.system",
        "'baselines.rl.callbacks.os.system' is not allowed",
    ),
]


@pytest.mark.parametrize(("key", "value", "message"), REFUSED_CLASSES)
def test_a_config_names_only_the_projects_classes(
    key: str, value: str, message: str, tmp_path: Path
) -> None:
    path = tmp_path / "ppo.yml"
    policy = "" if key == "policy" else "  policy: MultiInputPolicy\n"
    path.write_text(f"ArmReach-v0:\n  n_timesteps: 100\n{policy}  {key}: {value}\n")
    with pytest.raises(ConfigError, match=rf"{path}: ArmReach-v0: .*{message}"):
        load_config_file("ppo", path)


def test_a_refused_class_is_not_imported(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The allow-list is checked on the string, before any import (an import runs the
    module's code), for every name of a list before the first import."""
    marker = tmp_path / "imported"
    (tmp_path / "planted.py").write_text(
        f"open({str(marker)!r}, 'w').close()\n"
        "from stable_baselines3.common.callbacks import BaseCallback\n"
        "class Planted(BaseCallback):\n    pass\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    path = tmp_path / "ppo.yml"
    path.write_text(
        "ArmReach-v0:\n  n_timesteps: 100\n  policy: MultiInputPolicy\n  callback:\n"
        "    - baselines.rl.callbacks.ProgressFileCallback: {path: progress}\n"
        "    - planted.Planted\n"
    )
    with pytest.raises(ConfigError) as error:
        load_config_file("ppo", path)
    message = str(error.value)
    assert message.startswith(f"{path}: ArmReach-v0: callback: 'planted.Planted' is not allowed")
    assert "['baselines.rl.callbacks.<Class>']" in message  # the allow-list
    assert not marker.exists() and "planted" not in sys.modules


def test_a_default_entry_is_checked(tmp_path: Path) -> None:
    """The zoo's fallback for envs without an entry of their own."""
    path = tmp_path / "ppo.yml"
    path.write_text(
        "default:\n  n_timesteps: 100\n  policy: MultiInputPolicy\n  n_steps: 64\n"
        "ArmReach-v0:\n  n_timesteps: 200\n  policy: MultiInputPolicy\n"
    )
    configs = load_config_file("ppo", path)
    assert configs["default"].env_id == "default" and configs["default"].n_timesteps == 100
    assert configs["default"].algo_kwargs["n_steps"] == 64
    assert load_run_config("ppo", "ArmTrack-v0", path).n_timesteps == 100  # (its fallback)
    path.write_text("default:\n  n_timesteps: 100\n  policy: MultiInputPolicy\n  n_step: 64\n")
    with pytest.raises(ConfigError, match=rf"{path}: default: unknown key 'n_step'"):
        load_config_file("ppo", path)
    path.write_text("default: 3\n")
    with pytest.raises(ConfigError, match="entry 'default' must be a mapping"):
        load_config_file("ppo", path)


def test_run_json_records_a_repository_config_relative_to_the_root(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    shipped = CONFIG_DIR / "ppo.yml"
    assert config_record(shipped) == "configs/ppo.yml"
    monkeypatch.chdir(REPO_ROOT)
    assert config_record("configs/ppo.yml") == "configs/ppo.yml"
    outside = tmp_path / "ppo.yml"
    assert config_record(outside) == str(outside.resolve())
    monkeypatch.chdir(tmp_path)
    # both forms read back: the relative one (new runs) and the machine path (older run.json)
    assert recorded_config_path("configs/ppo.yml") == shipped
    assert recorded_config_path(str(shipped)) == shipped
    assert recorded_config_path(str(outside)) == outside


def test_the_zoo_curves_title_names_the_control_mode(tmp_path: Path) -> None:
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env(
        "ArmReach-v0", n_envs=1, env_kwargs={"control_mode": "ee_delta", "ee_max_step": 0.03}
    )
    model = PPO("MultiInputPolicy", venv, n_steps=64, device="cpu")
    callback = ZooLearningCurveCallback(tmp_path, eval_freq=64, n_eval_episodes=1)
    callback.init_callback(model)
    assert callback.title == "PPO on ArmReach-v0 (control_mode=ee_delta, ee_max_step=0.03)"
    assert callback.curve is not None
    callback.curve.eval_env.close()
    venv.close()


def test_a_python_config_is_not_run(tmp_path: Path) -> None:
    """The zoo exec()s a .py config; baselines.train reads YAML files only."""
    marker = tmp_path / "ran"
    path = tmp_path / "sac.py"
    path.write_text(f"hyperparams: open({str(marker)!r}, 'w')\n")  # valid YAML and Python
    with pytest.raises(ConfigError, match=r"must be YAML \(.yml or .yaml\)"):
        load_run_config("sac", "ArmReach-v0", path)
    assert not marker.exists()


def test_zoo_shim_names_its_scripts(capsys: pytest.CaptureFixture[str]) -> None:
    assert zoo_main(["record-video"]) == 2
    assert "one of ['train', 'enjoy', 'record_video']" in capsys.readouterr().err


# ============================================================ baselines.train (slow)
@pytest.mark.slow
def test_baselines_train_runs_a_configs_callbacks_on_the_native_vector_env(
    tmp_path: Path,
) -> None:
    progress = tmp_path / "progress"
    path = tmp_path / "ppo.yml"
    path.write_text(
        "ArmReach-v0:\n"
        "  env_kwargs: {control_mode: ee_delta}\n"
        "  n_envs: 2\n"
        "  n_timesteps: 256\n"
        "  policy: baselines.rl.agents.GoalErrorPolicy\n"
        "  normalize: {norm_obs_keys: [observation]}\n"
        "  n_steps: 64\n"
        "  batch_size: 64\n"
        "  n_epochs: 1\n"
        "  policy_kwargs: {net_arch: [8]}\n"
        f"  callback:\n    - baselines.rl.callbacks.ProgressFileCallback: {{path: {progress}}}\n"
    )
    assert isinstance(
        load_config_file("ppo", path)["ArmReach-v0"].callbacks[0], ProgressFileCallback
    )
    result = train(
        "ppo",
        "ArmReach-v0",
        config=path,
        out=tmp_path / "run",
        progress_bar=False,
        verbose=0,
        eval_episodes=2,
    )
    assert int(progress.read_text()) == result.num_timesteps == 256
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["vec_env"] == "native"
    assert run["hyperparams"]["env_kwargs"] == {"control_mode": "ee_delta"}


# =================================================================== zoo commands (slow)
def _run(args: list[str], cwd: Path, timeout: float = 300) -> str:
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    done = subprocess.run(
        [sys.executable, "-m", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert done.returncode == 0, f"{' '.join(args)}\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done.stdout


def _zoo_kwargs(env_kwargs: dict[str, Any]) -> list[str]:
    """--env-kwargs as the README writes it: key:"'value'" (the zoo eval()s each value)."""
    return ["--env-kwargs", *(f"{key}:{value!r}" for key, value in env_kwargs.items())]


@pytest.mark.slow
@pytest.mark.parametrize(("config_name", "algo", "env_id"), CASES, ids=IDS)
def test_zoo_train_enjoy_and_record_video(
    config_name: str, algo: str, env_id: str, tmp_path: Path
) -> None:
    """The README's commands, shortened: one PPO rollout (or 300 SAC steps), an evaluation."""
    env_kwargs = _zoo_kwargs(_cli_env_kwargs(config_name, env_id))
    config = str(CONFIG_DIR / config_name)
    steps = "300" if algo == "sac" else str(_ppo_rollout(config_name, env_id))
    common = ["--algo", algo, "--env", env_id, "-f", "logs"]
    _run(
        [
            "rl_zoo3.train",
            *common,
            "--gym-packages",
            "arm_envs",
            "--conf-file",
            config,
            *env_kwargs,
            "-n",
            steps,
            "--eval-freq",
            steps,
            "--eval-episodes",
            "1",
            "--num-threads",
            "1",
        ],
        tmp_path,
    )
    run = tmp_path / "logs" / algo / f"{env_id}_1"
    assert (run / f"{env_id}.zip").is_file()
    out = _run(
        [
            "rl_zoo3.enjoy",
            *common,
            "--gym-packages",
            "arm_envs",
            "-n",
            "20",
            "--no-render",
            "--num-threads",
            "1",
        ],
        tmp_path,
    )
    assert "Loading" in out
    _run(["baselines.zoo", "record_video", *common, "-n", "10"], tmp_path)
    videos = list((run / "videos").glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 0


def _ppo_rollout(config: str, env_id: str) -> int:
    entry = yaml.safe_load((CONFIG_DIR / config).read_text())[env_id]
    return int(entry["n_envs"]) * int(entry["n_steps"])


@pytest.mark.slow
def test_a_zoo_run_writes_the_projects_learning_curve_and_checkpoints(tmp_path: Path) -> None:
    """The project's callbacks named in a config's `callback:` entry, in a zoo run."""
    entry = yaml.safe_load((CONFIG_DIR / "ppo.yml").read_text())["ArmReach-v0"]
    curve = tmp_path / "curve"
    entry["callback"] = [
        {
            "baselines.rl.callbacks.ZooLearningCurveCallback": {
                "run_dir": str(curve),
                "eval_freq": 2048,
                "n_eval_episodes": 2,
            }
        },
        {
            "baselines.rl.callbacks.AtomicCheckpointCallback": {
                "run_dir": str(curve),
                "save_freq": 2048,
            }
        },
    ]
    config = tmp_path / "ppo.yml"
    config.write_text(yaml.safe_dump({"ArmReach-v0": entry}))
    _run(
        [
            "rl_zoo3.train",
            "--algo",
            "ppo",
            "--env",
            "ArmReach-v0",
            "-f",
            "logs",
            "--gym-packages",
            "arm_envs",
            "--conf-file",
            str(config),
            *_zoo_kwargs(entry["env_kwargs"]),
            "-n",
            "4096",
            "--eval-freq",
            "-1",
            "--num-threads",
            "1",
        ],
        tmp_path,
    )
    rows = read_curve(curve / "learning_curve.csv")
    assert [row["steps"] for row in rows] == [2048, 4096]
    assert "final_distance_mean" in rows[0]
    assert (curve / "learning_curve.png").is_file()
    latest = json.loads((curve / "checkpoints" / "latest.json").read_text())
    assert latest["num_timesteps"] == 2048
    assert (curve / "checkpoints" / latest["files"]["vecnormalize"]).is_file()
