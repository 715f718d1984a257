"""kill -9 during training, then --resume: a real subprocess, real SIGKILLs.

What is guaranteed (baselines.rl.callbacks.AtomicCheckpointCallback): checkpoints are taken at the
start of a rollout, the first one at or after each multiple of --checkpoint-freq F, once the
previous rollout has been trained on; every file is written to a temporary and renamed into place,
and latest.json is replaced last. So a run killed at any moment resumes from the newest complete
checkpoint, and the steps it loses (the step count it had reached, minus the checkpoint it resumes
from) are at most F rounded up to whole rollouts (n_steps * n_envs); here F is a multiple of the
rollout, so at most F. A kill during a checkpoint write loses exactly F (the old checkpoint stays
the latest) and leaves a temporary file, which the next --resume removes.

The step count reached at the kill is read from --progress-file (rewritten at every env step)
while the process is stopped (SIGSTOP, then SIGKILL), so it is exact to one vectorised step.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")
import torch

from baselines.rl.agents import load_model, load_vecnormalize
from baselines.rl.callbacks import read_progress_file
from baselines.rl.training import train
from baselines.rundir import read_latest_checkpoint

torch.set_num_threads(1)

pytestmark = pytest.mark.slow  # (training runs killed and resumed)

ROOT = Path(__file__).resolve().parent.parent
N_ENVS = 2
N_STEPS = 32
ROLLOUT = N_ENVS * N_STEPS  # env steps per PPO rollout
CONFIG = f"""
ArmReach-v0:
  env_kwargs: {{control_mode: ee_delta}}
  n_envs: {N_ENVS}
  n_timesteps: 4096
  policy: MultiInputPolicy
  normalize: true
  n_steps: {N_STEPS}
  batch_size: 64
  n_epochs: 1
  policy_kwargs: "dict(net_arch=[8])"
"""
#: the figures of the last runs, for the report (pytest -s prints them)
FIGURES: dict[str, object] = {}


def _command(run: Path, config: Path, total: int, freq: int, resume: bool) -> list[str]:
    command = [sys.executable, "-m", "baselines.train", "--algo", "ppo", "--env", "ArmReach-v0"]
    command += ["--out", str(run), "--timesteps", str(total), "--threads", "1"]
    command += ["--no-progress-bar", "--progress-file", str(run / "progress")]
    if resume:
        return [*command, "--resume"]
    command += ["--config", str(config), "--n-envs", str(N_ENVS), "--checkpoint-freq", str(freq)]
    return [*command, "--eval-freq", str(total), "--eval-episodes", "1", "--seed", "0"]


def _start(command: list[str], log: Path) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
    with log.open("ab") as stream:
        return subprocess.Popen(command, cwd=ROOT, env=env, stdout=stream, stderr=subprocess.STDOUT)


def _latest_steps(run: Path) -> int | None:
    try:
        return int(json.loads((run / "checkpoints" / "latest.json").read_text())["num_timesteps"])
    except (FileNotFoundError, ValueError, KeyError):
        return None


def _wait_for(condition, process: subprocess.Popen, log: Path, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if process.poll() is not None:
            pytest.fail(f"training ended (rc {process.returncode}) first:\n{log.read_text()}")
        if time.monotonic() > deadline:
            process.kill()
            process.wait()
            pytest.fail(f"timed out waiting for the run:\n{log.read_text()}")
        time.sleep(0.0005)


def _kill(process: subprocess.Popen, run: Path) -> tuple[int, int]:
    """SIGSTOP, read (steps reached, latest checkpoint) while frozen, SIGKILL."""
    os.kill(process.pid, signal.SIGSTOP)
    reached = read_progress_file(run / "progress")
    latest = _latest_steps(run)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert process.returncode == -signal.SIGKILL
    assert latest is not None
    return reached, latest


def _temporaries(run: Path) -> list[Path]:
    return [*run.glob(".*.tmp"), *(run / "checkpoints").glob(".*.tmp")]


def _check_latest_loads(run: Path) -> int:
    """Every file latest.json names exists and loads; returns its step count."""
    record = read_latest_checkpoint(run)
    model = load_model("ppo", record["files"]["model"])
    assert model.num_timesteps == record["num_timesteps"]
    statistics = load_vecnormalize(record["files"]["vecnormalize"])
    assert statistics.obs_rms["observation"].count > 0
    return record["num_timesteps"]


def _resume_to_completion(run: Path, config: Path, total: int, log: Path) -> int:
    """Run --resume to the end; return the step count it says it resumed from."""
    process = _start(_command(run, config, total, 0, resume=True), log)
    try:
        process.wait(timeout=90)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        pytest.fail(f"--resume did not finish:\n{log.read_text()}")
    output = log.read_text()
    assert process.returncode == 0, output
    resumed = [line for line in output.splitlines() if line.startswith("resuming ")]
    assert resumed, output
    return int(resumed[-1].split(" from the checkpoint at ")[1].split()[0])


def _check_finished(run: Path, total: int) -> None:
    run_json = json.loads((run / "run.json").read_text())
    assert run_json["num_timesteps"] == total
    assert _latest_steps(run) == total
    assert load_model("ppo", run / "model.zip").num_timesteps == total
    assert _check_latest_loads(run) == total
    assert _temporaries(run) == []  # the killed runs' temporaries were cleaned up


def test_kill_9_then_resume_loses_at_most_one_checkpoint_interval(tmp_path: Path) -> None:
    freq = 2 * ROLLOUT  # a checkpoint every two rollouts
    total = 16 * ROLLOUT
    config = tmp_path / "ppo.yml"
    config.write_text(CONFIG)
    run, log = tmp_path / "run", tmp_path / "train.log"
    process = _start(_command(run, config, total, freq, resume=False), log)
    _wait_for(lambda: (_latest_steps(run) or 0) >= 2 * freq, process, log)  # two checkpoints
    time.sleep(random.uniform(0.0, 0.15))  # then anywhere in the following interval
    reached, latest = _kill(process, run)

    lost = reached - latest
    assert latest % freq == 0 and latest >= 2 * freq
    assert 0 <= lost <= freq, f"reached {reached}, latest checkpoint {latest}"
    assert _check_latest_loads(run) == latest
    assert reached < total, "the run finished before the kill; make it longer"

    resumed_from = _resume_to_completion(run, config, total, tmp_path / "resume.log")
    assert resumed_from == latest
    _check_finished(run, total)
    FIGURES["single_kill"] = {"reached": reached, "resumed_from": latest, "lost": lost}
    print(f"\nkill -9 at {reached} steps, resumed from {latest}: {lost} steps lost (<= {freq})")


def test_kills_during_checkpoint_writes_leave_a_complete_latest_checkpoint(tmp_path: Path) -> None:
    """Kill whenever a checkpoint temporary appears (mid-write), or at a random moment; every
    time, latest.json names complete, loadable files and --resume continues from it."""
    freq = ROLLOUT  # a checkpoint every rollout: much of the time goes to writing them
    total = 32 * ROLLOUT
    config = tmp_path / "ppo.yml"
    config.write_text(CONFIG)
    run, log = tmp_path / "run", tmp_path / "train.log"
    rng = random.Random(0)
    kills: list[dict[str, object]] = []
    for attempt in range(8):  # 4 kills, more only while none has landed mid-write (bounded)
        if attempt >= 4 and any(kill["temporaries_left"] for kill in kills):
            break
        process = _start(_command(run, config, total, freq, resume=attempt > 0), log)
        start = _latest_steps(run) or 0
        _wait_for(lambda start=start: (_latest_steps(run) or 0) > start, process, log)
        mid_write = attempt % 2 == 0 or attempt >= 4
        if mid_write:  # the moment a checkpoint's temporary file exists
            _wait_for(lambda: bool(_temporaries(run)), process, log, timeout=30)
        else:
            time.sleep(rng.uniform(0.0, 0.1))
        reached, latest = _kill(process, run)
        left = [path.name for path in _temporaries(run)]
        assert _check_latest_loads(run) == latest
        assert reached - latest <= freq
        kills.append({"reached": reached, "latest": latest, "temporaries_left": left})
        if reached >= total - 2 * ROLLOUT:
            break
    landed = [kill for kill in kills if kill["temporaries_left"]]
    assert landed, f"no kill landed during a checkpoint write: {kills}"
    resumed_from = _resume_to_completion(run, config, total, tmp_path / "resume.log")
    assert resumed_from == kills[-1]["latest"]
    _check_finished(run, total)
    FIGURES["kill_loop"] = kills
    print(f"\n{len(kills)} kills, {len(landed)} during a checkpoint write:")
    for kill in kills:
        print(f"  {kill}")


def test_a_ppo_checkpoint_holds_the_weights_trained_on_every_step_it_counts(
    tmp_path: Path,
) -> None:
    """The checkpoint at the end of a run (taken at the last rollout's end, before PPO's update,
    until this was fixed) must equal the final model: resuming from it loses no update."""
    config = tmp_path / "ppo.yml"
    config.write_text(CONFIG)
    out = tmp_path / "run"
    quiet = {"progress_bar": False, "verbose": 0, "eval_episodes": 1, "eval_freq": 4 * ROLLOUT}
    train(
        "ppo",
        "ArmReach-v0",
        config=config,
        out=out,
        timesteps=4 * ROLLOUT,
        checkpoint_freq=2 * ROLLOUT,
        **quiet,
    )
    record = read_latest_checkpoint(out)
    assert record["num_timesteps"] == 4 * ROLLOUT
    checkpoint = load_model("ppo", record["files"]["model"]).policy.state_dict()
    final = load_model("ppo", out / "model.zip").policy.state_dict()
    assert all(torch.equal(checkpoint[name], final[name]) for name in final)
