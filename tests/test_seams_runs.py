"""Run directories at their seams (issue 18, class 4): one writer, resume, interrupts.

Properties, in the style of tests/test_properties.py (a clear error that names the file and
field, or a valid result; never a KeyError/TypeError traceback, never a silently wrong run):

- one writer per run directory (`baselines.rl.run_lock`): any interleaving of lock takers has at
  most one holder; a second training into a held directory fails at once, naming the directory
  and the holder's pid, and leaves every file as it was; a dead holder's lock is free again;
- resume (`baselines.rl.run_records`): any corruption of run.json or checkpoints/latest.json
  (a field deleted or set to any JSON value, the file garbled) either resumes the run the
  directory really holds, or fails with an error naming the file, before anything is written;
  another run's model, a path out of the run directory, a step count the model does not have,
  are refused;
- Ctrl-C (`callbacks.DeferredInterrupt`): a SIGINT at any step leaves a checkpoint on a rollout
  boundary (never one counting steps that were not trained on), whose weights are those of an
  uninterrupted run at that step; a second SIGINT stops at once without a new checkpoint; with
  SubprocVecEnv a Ctrl-C to the process group ends with status 130 and no traceback.

`ARM_ENVS_HYPOTHESIS_EXAMPLES=N` sets max_examples of every test to N (fresh random examples).
The cases tried per test are printed at the end of the module (`pytest -s`).
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import pytest
from hypothesis import given
from hypothesis import strategies as st
from seam_cases import CaseCounts, examples

pytest.importorskip("stable_baselines3")
import torch

from baselines.rl.agents import load_model
from baselines.rl.callbacks import ProgressFileCallback, TrainingInterrupted
from baselines.rl.run_lock import LOCK_FILE, RunDirectoryLockedError, RunLock
from baselines.rl.run_records import RunRecordError
from baselines.rl.training import train
from baselines.train import main

torch.set_num_threads(1)

ROOT = Path(__file__).resolve().parent.parent
N_ENVS = 2
N_STEPS = 32
ROLLOUT = N_ENVS * N_STEPS  # env steps per PPO rollout
TOTAL = 4 * ROLLOUT
CONFIG = f"""
ArmReach-v0:
  env_kwargs: {{control_mode: ee_delta}}
  n_envs: {N_ENVS}
  n_timesteps: {TOTAL}
  policy: MultiInputPolicy
  normalize: true
  n_steps: {N_STEPS}
  batch_size: 64
  n_epochs: 1
  policy_kwargs: "dict(net_arch=[8])"
"""
QUIET: dict[str, Any] = {"progress_bar": False, "verbose": 0, "eval_episodes": 1}
#: what a clear error is here (AgentLoadError, RunRecordError and ConfigError are ValueErrors)
CLEAR_ERRORS = (ValueError, TypeError, FileNotFoundError, gym.error.Error)
COUNTS = CaseCounts("hypothesis cases tried per input (test_seams_runs):")
record = COUNTS.record
_report_counts = COUNTS.fixture()


def _config(directory: Path) -> Path:
    path = directory / "ppo.yml"
    path.write_text(CONFIG)
    return path


def _holder(run_dir: Path) -> str:
    """The pid in the run directory's lock file ('' while there is none)."""
    try:
        return (run_dir / LOCK_FILE).read_text().strip()
    except FileNotFoundError:
        return ""


def _snapshot(directory: Path) -> dict[str, str]:
    """Every file under `directory` (but the lock file) and its content's hash."""
    return {
        str(path.relative_to(directory)): hashlib.sha256(path.read_bytes()).hexdigest()
        for path in sorted(directory.rglob("*"))
        if path.is_file() and path.name != LOCK_FILE
    }


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A PPO run of 4 rollouts, checkpoints at each (kept: the last 3, at 128, 192, 256)."""
    base = tmp_path_factory.mktemp("seams_runs")
    out = base / "run"
    train(
        "ppo",
        "ArmReach-v0",
        config=_config(base),
        out=out,
        timesteps=TOTAL,
        checkpoint_freq=ROLLOUT,
        eval_freq=TOTAL,
        **QUIET,
    )
    return out


@pytest.fixture(scope="module")
def other_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Another run of the same settings but its seed."""
    base = tmp_path_factory.mktemp("seams_other")
    out = base / "run"
    train(
        "ppo",
        "ArmReach-v0",
        config=_config(base),
        out=out,
        seed=7,
        timesteps=TOTAL,
        checkpoint_freq=ROLLOUT,
        eval_freq=TOTAL,
        **QUIET,
    )
    return out


# ================================================================== one writer per directory
@examples(150)
@given(
    operations=st.lists(
        st.tuples(st.integers(0, 3), st.sampled_from(["acquire", "release"])), max_size=30
    ),
    exists=st.booleans(),
)
def test_any_interleaving_of_lock_takers_has_at_most_one_holder(
    operations: list[tuple[int, str]], exists: bool
) -> None:
    with tempfile.TemporaryDirectory() as scratch:
        run_dir = Path(scratch) / "run"
        if exists:
            run_dir.mkdir()
        locks = [RunLock(run_dir) for _ in range(4)]
        for index, operation in operations:
            lock = locks[index]
            holders = [other for other in locks if other.held]
            if operation == "release":
                lock.release()
                continue
            if lock.held or not holders:
                lock.acquire()
                assert lock.held
                assert (run_dir / LOCK_FILE).read_text().strip() == str(os.getpid())
                COUNTS[("lock interleavings", "acquired")] += 1
            else:
                with pytest.raises(RunDirectoryLockedError) as caught:
                    lock.acquire()
                message = str(caught.value)
                assert str(run_dir) in message and f"pid {os.getpid()}" in message
                assert not lock.held
                COUNTS[("lock interleavings", "refused")] += 1
            assert sum(other.held for other in locks) <= 1
        for lock in locks:
            lock.release()
        # the lock file goes with its holder; a directory the locks made goes when left empty
        assert not (run_dir / LOCK_FILE).exists()
        if not exists:
            assert not run_dir.exists()


def test_a_lock_on_a_file_path_names_it(tmp_path: Path) -> None:
    target = tmp_path / "a_file"
    target.write_text("x")
    with pytest.raises(FileExistsError, match=f"out: {target} exists and is not a directory"):
        RunLock(target).acquire()


def test_a_dead_holders_lock_is_free_again(tmp_path: Path) -> None:
    """A holder killed with SIGKILL leaves its lock file, but the kernel freed its flock."""
    source = ROOT / "baselines" / "rl" / "run_lock.py"  # (stdlib only: loads in a bare Python)
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import importlib.util, sys, time\n"
            f"spec = importlib.util.spec_from_file_location('run_lock', {str(source)!r})\n"
            "module = importlib.util.module_from_spec(spec); spec.loader.exec_module(module)\n"
            f"module.RunLock({str(tmp_path)!r}).acquire(); print('held', flush=True)\n"
            "time.sleep(60)\n",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        with pytest.raises(RunDirectoryLockedError, match=f"pid {holder.pid}"):
            RunLock(tmp_path).acquire()
    finally:
        holder.kill()
        holder.wait()
    assert (tmp_path / LOCK_FILE).exists()  # left by the killed holder: stale, not held
    with RunLock(tmp_path) as lock:
        assert lock.held


@pytest.mark.parametrize("resume", [False, True])
def test_a_second_training_into_a_held_directory_fails_at_once_and_touches_nothing(
    finished_run: Path, tmp_path: Path, resume: bool, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    shutil.copytree(finished_run, out)
    before = _snapshot(out)
    with RunLock(out):  # (what a live training holds)
        started = time.perf_counter()
        with pytest.raises(RunDirectoryLockedError, match=f"pid {os.getpid()}"):
            train("ppo", "ArmReach-v0", out=out, resume=resume, timesteps=TOTAL, **QUIET)
        argv = ["--algo", "ppo", "--out", str(out), "--timesteps", str(TOTAL)]
        assert main([*argv, "--resume"] if resume else argv) == 2
        assert time.perf_counter() - started < 10  # refused before any env or model is built
    error = capsys.readouterr().err
    assert f"error: {out} is in use" in error and f"pid {os.getpid()}" in error
    assert _snapshot(out) == before


def test_two_trainings_into_one_directory_one_refused_the_other_intact(tmp_path: Path) -> None:
    """Two real trainings at once into the same --out: the second is refused while the first
    runs, and the directory then holds the first run only (model, run.json, checkpoints)."""
    config = _config(tmp_path)
    out = tmp_path / "run"
    outcome: dict[str, Any] = {}

    def first() -> None:
        try:
            outcome["result"] = train(
                "ppo", "ArmReach-v0", config=config, out=out, seed=1, timesteps=TOTAL, **QUIET
            )
        except BaseException as error:  # (reported by the assertion below)
            outcome["error"] = error

    thread = threading.Thread(target=first)
    thread.start()
    deadline = time.monotonic() + 60
    while not _holder(out) and time.monotonic() < deadline:  # (its pid: the lock is taken)
        time.sleep(0.001)
    with pytest.raises(RunDirectoryLockedError, match=str(out)):
        train("ppo", "ArmReach-v0", config=config, out=out, seed=2, timesteps=TOTAL, **QUIET)
    thread.join()
    assert "error" not in outcome, outcome
    run = json.loads((out / "run.json").read_text())
    model = load_model("ppo", out / "model.zip")
    assert run["seed"] == 1 and model.arm_envs_run["seed"] == 1
    assert model.arm_envs_run["run_id"] == run["run_id"]
    assert run["num_timesteps"] == model.num_timesteps == TOTAL
    assert not (out / LOCK_FILE).exists()


# ==================================================================================== resume
json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**70), 2**70)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=6,
)
DELETE = object()
RUN_FIELDS = [
    "algo",
    "env_id",
    "env_kwargs",
    "hyperparams",
    "n_envs",
    "seed",
    "total_timesteps",
    "eval_freq",
    "checkpoint_freq",
    "eval_episodes",
    "run_id",
    "command",
]
LATEST_FIELDS = [
    "num_timesteps",
    "wall_clock_s",
    "eval_s",
    "files",
    "files.model",
    "files.vecnormalize",
    "files.replay_buffer",
    "files.extra",
]
#: plausible values: other steps, other checkpoint names, another seed, paths out of the run
PLAUSIBLE = st.sampled_from(
    [
        128,
        192,
        3 * ROLLOUT + 1,
        7,
        1,
        2**32,
        "rl_model_128_steps.zip",
        "rl_model_192_steps.zip",
        "rl_model_vecnormalize_128_steps.pkl",
        "../run.json",
        "/etc/passwd",
        "ArmTrack-v0",
        "sac",
        {"control_mode": "joint_delta"},
        {"control_mode": "ee_delta", "distance_threshold": 1.0},
        {"model": "rl_model_256_steps.zip"},
    ]
)
garbles = st.sampled_from(
    [b"", b"{", b"[]", b"null", b'{"a": 1, "a": 2}', b"[" * 5000, b"\xff\xfe{}", b"NaN", b"{}"]
)


def _set(record: dict[str, Any], dotted: str, value: Any) -> None:
    *parents, key = dotted.split(".")
    for parent in parents:
        record = record.get(parent) if isinstance(record.get(parent), dict) else {}
        if not record:
            return
    if value is DELETE:
        record.pop(key, None)
    else:
        record[key] = value


def _resume_outcome(test: str, out: Path, names: tuple[str, ...]) -> Any:
    """Resume `out`; a clear error naming one of `names` (nothing written), or the result."""
    before = _snapshot(out)
    try:
        result = train("ppo", "ArmReach-v0", out=out, resume=True, timesteps=TOTAL, **QUIET)
    except CLEAR_ERRORS as error:
        message = str(error)
        assert any(name in message for name in names), f"{type(error).__name__}: {message}"
        assert _snapshot(out) == before, "a refused resume wrote into the run directory"
        COUNTS[(test, f"refused ({type(error).__name__})")] += 1
        return error
    COUNTS[(test, "resumed")] += 1
    return result


def _check_resumed(result: Any, out: Path) -> None:
    """A resume that went through continued this run from a checkpoint it really holds."""
    latest = json.loads((out / "checkpoints" / "latest.json").read_text())
    assert result.resumed_from in (2 * ROLLOUT, 3 * ROLLOUT, 4 * ROLLOUT)
    assert result.num_timesteps == latest["num_timesteps"] >= TOTAL
    model = load_model("ppo", out / "model.zip")
    assert model.num_timesteps == result.num_timesteps
    json.loads((out / "run.json").read_text(), parse_constant=pytest.fail)  # strict JSON


@examples(40)
@given(
    field=st.sampled_from(RUN_FIELDS),
    value=st.one_of(st.just(DELETE), json_values, PLAUSIBLE),
    garble=st.one_of(st.none(), garbles),
)
def test_resume_with_any_run_json(
    finished_run: Path, field: str, value: Any, garble: bytes | None
) -> None:
    _resume_with_a_changed_record(finished_run, "run.json", field, value, garble)


@examples(40)
@given(
    field=st.sampled_from(LATEST_FIELDS),
    value=st.one_of(st.just(DELETE), json_values, PLAUSIBLE),
    garble=st.one_of(st.none(), garbles),
)
def test_resume_with_any_latest_json(
    finished_run: Path, field: str, value: Any, garble: bytes | None
) -> None:
    _resume_with_a_changed_record(finished_run, "checkpoints/latest.json", field, value, garble)


def _resume_with_a_changed_record(
    finished_run: Path, relative: str, field: str, value: Any, garble: bytes | None
) -> None:
    """Resume a copy of the finished run whose record `relative` has `field` set to `value`
    (or its bytes replaced by `garble`): a clear error naming the file, or a real resume."""
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(scratch) / "run"
        shutil.copytree(finished_run, out)
        path = out / relative
        if garble is not None:
            path.write_bytes(garble)
        else:
            record = json.loads(path.read_text())
            _set(record, field, value)
            path.write_text(json.dumps(record))
        outcome = _resume_outcome(f"resume: {path.name}", out, (str(path),))
        if not isinstance(outcome, BaseException):
            _check_resumed(outcome, out)


def _latest(out: Path) -> dict[str, Any]:
    return json.loads((out / "checkpoints" / "latest.json").read_text())


def _write_latest(out: Path, record: dict[str, Any]) -> Path:
    path = out / "checkpoints" / "latest.json"
    path.write_text(json.dumps(record))
    return path


@pytest.mark.parametrize(
    "case",
    [
        "another run's checkpoint, same name",
        "another run's checkpoint, by absolute path",
        "an older checkpoint under the newest name",
        "a link out of the run directory",
        "an oversized latest.json",
        "a garbled learning curve",
    ],
)
def test_resume_refuses_files_of_another_run(
    finished_run: Path, other_run: Path, tmp_path: Path, case: str
) -> None:
    out = tmp_path / "run"
    shutil.copytree(finished_run, out)
    checkpoints = out / "checkpoints"
    latest = _latest(out)
    model = checkpoints / latest["files"]["model"]
    other = other_run / "checkpoints" / latest["files"]["model"]
    names: tuple[str, ...] = (str(checkpoints / "latest.json"),)
    if case == "another run's checkpoint, same name":
        shutil.copy(other, model)
        names = (str(model),)
        expected = "is not a checkpoint of the run"
    elif case == "another run's checkpoint, by absolute path":
        _write_latest(out, {**latest, "files": {**latest["files"], "model": str(other)}})
        expected = "must be 'rl_model_256_steps.zip'"
    elif case == "an older checkpoint under the newest name":
        shutil.copy(checkpoints / "rl_model_128_steps.zip", model)
        expected = "has trained 128 steps"
    elif case == "a link out of the run directory":
        model.unlink()
        model.symlink_to(other)
        expected = "leads out of the run directory"
    elif case == "an oversized latest.json":
        (checkpoints / "latest.json").write_text(" " * (1 << 20) + json.dumps(latest))
        expected = "more than the"
    else:
        names = (str(out / "learning_curve.csv"),)
        with (out / "learning_curve.csv").open("a") as stream:
            stream.write("abc,1,2\n")
        expected = "is not a number"
    error = _resume_outcome("resume: another run's files", out, names)
    assert isinstance(error, RunRecordError), error
    assert expected in str(error)


# ================================================================================ interrupts
def _interrupting(steps: tuple[int, ...]) -> Any:
    """A ProgressFileCallback._on_step that sends this process SIGINT at each of `steps`."""
    original = ProgressFileCallback._on_step

    def on_step(self: ProgressFileCallback) -> bool:
        if self.model.num_timesteps in steps:
            os.kill(os.getpid(), signal.SIGINT)
        return original(self)

    return on_step


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> dict[int, dict[str, Any]]:
    """The weights of an uninterrupted run at each rollout boundary (checkpoint every rollout)."""
    base = tmp_path_factory.mktemp("seams_uninterrupted")
    out = base / "run"
    train(
        "ppo",
        "ArmReach-v0",
        config=_config(base),
        out=out,
        timesteps=TOTAL,
        checkpoint_freq=ROLLOUT,
        eval_freq=10 * TOTAL,
        **{**QUIET, "eval_episodes": 1},
    )
    return {
        steps: load_model(
            "ppo", out / "checkpoints" / f"rl_model_{steps}_steps.zip"
        ).policy.state_dict()
        for steps in (2 * ROLLOUT, 3 * ROLLOUT, 4 * ROLLOUT)
    }


@examples(6)
@given(  # (steps as num_timesteps counts them: N_ENVS per vectorised step)
    at=st.integers(ROLLOUT, TOTAL // 2 - 1).map(lambda step: 2 * step),
    again=st.one_of(st.none(), st.integers(1, ROLLOUT // 2).map(lambda step: 2 * step)),
)
def test_sigint_at_any_step_checkpoints_on_a_rollout_boundary(
    monkeypatch: pytest.MonkeyPatch,
    uninterrupted: dict[int, dict[str, Any]],
    at: int,
    again: int | None,
) -> None:
    """SIGINT at step `at` (and, with `again`, a second one that many steps later)."""
    steps = (at,) if again is None else (at, at + again)
    with tempfile.TemporaryDirectory() as scratch:
        base = Path(scratch)
        out = base / "run"
        with monkeypatch.context() as patch:
            patch.setattr(ProgressFileCallback, "_on_step", _interrupting(steps))
            with pytest.raises(KeyboardInterrupt) as caught:
                train(
                    "ppo",
                    "ArmReach-v0",
                    config=_config(base),
                    out=out,
                    timesteps=TOTAL,
                    # checkpoints of their own only before the interrupts (at 128)
                    checkpoint_freq=2 * ROLLOUT,
                    eval_freq=10 * TOTAL,
                    progress_file=out / "progress",
                    **QUIET,
                )
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
        latest = _latest(out)["num_timesteps"]
        boundary = -(-at // ROLLOUT) * ROLLOUT  # the rollout's end that the first one awaits
        if again is not None and at + again <= boundary:
            # the second Ctrl-C stops at once: no checkpoint of the rollout it cut
            assert not isinstance(caught.value, TrainingInterrupted)
            assert latest == 2 * ROLLOUT
            COUNTS[("sigint at a random step", "twice: stopped at once")] += 1
        else:
            assert isinstance(caught.value, TrainingInterrupted)
            assert latest == boundary, (at, latest)
            COUNTS[("sigint at a random step", "deferred to the rollout's end")] += 1
        assert latest % ROLLOUT == 0
        weights = load_model("ppo", out / "checkpoints" / f"rl_model_{latest}_steps.zip")
        expected = uninterrupted[latest]
        state = weights.policy.state_dict()
        assert all(torch.equal(state[name], expected[name]) for name in expected)
        assert not (out / LOCK_FILE).exists()
        resumed = train("ppo", "ArmReach-v0", out=out, resume=True, timesteps=TOTAL, **QUIET)
        assert resumed.resumed_from == latest and resumed.num_timesteps == TOTAL


def _cli(out: Path, config: Path, extra: list[str]) -> list[str]:
    command = [sys.executable, "-m", "baselines.train", "--algo", "ppo", "--env", "ArmReach-v0"]
    command += ["--config", str(config), "--out", str(out), "--threads", "1", "-v", "0"]
    command += ["--no-progress-bar", "--eval-episodes", "1", "--eval-freq", "1000000"]
    return command + extra


@pytest.mark.slow  # (training processes with SubprocVecEnv workers, started and interrupted)
@pytest.mark.parametrize("when", ["starting", "training"])
def test_ctrl_c_with_subprocess_envs_ends_cleanly_with_a_checkpoint(
    tmp_path: Path, when: str
) -> None:
    """SIGINT to the whole process group (what a terminal's Ctrl-C does): status 130, no
    traceback from the training process or its workers, the checkpoint on a rollout boundary."""
    config = _config(tmp_path)
    out = tmp_path / "run"
    command = _cli(out, config, ["--vec-env", "subproc", "--timesteps", "10000000"])
    command += ["--checkpoint-freq", str(ROLLOUT)]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
    process = subprocess.Popen(
        command,
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        if when == "starting":  # the workers are starting (importing torch, SB3, arm_envs)
            while not (out / "run.json").exists() and time.monotonic() < deadline:
                time.sleep(0.005)
        else:
            while not (out / "checkpoints" / "latest.json").exists():
                assert time.monotonic() < deadline and process.poll() is None
                time.sleep(0.05)
            time.sleep(0.5)
        os.killpg(process.pid, signal.SIGINT)
        output, _ = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    text = output.decode(errors="replace")
    assert process.returncode == 130, text
    assert "Traceback" not in text, text
    latest = out / "checkpoints" / "latest.json"
    if when == "training":
        assert "checkpoint written" in text, text
        assert json.loads(latest.read_text())["num_timesteps"] % ROLLOUT == 0
    COUNTS[("ctrl-c with SubprocVecEnv", when)] += 1


@pytest.mark.slow  # (two training processes)
def test_two_cli_trainings_into_one_out(tmp_path: Path) -> None:
    config = _config(tmp_path)
    out = tmp_path / "run"
    first = subprocess.Popen(
        _cli(out, config, ["--timesteps", str(40 * ROLLOUT), "--seed", "1"]),
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    deadline = time.monotonic() + 120
    while not _holder(out):
        assert time.monotonic() < deadline and first.poll() is None
        time.sleep(0.01)
    # The first run is held still while the second starts (its imports take seconds, in which
    # the first could finish and the second would meet a finished run instead of a held lock).
    os.kill(first.pid, signal.SIGSTOP)
    try:
        second = subprocess.run(
            _cli(out, config, ["--timesteps", str(ROLLOUT), "--seed", "2"]),
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        os.kill(first.pid, signal.SIGCONT)
    first_output, _ = first.communicate(timeout=300)
    assert second.returncode == 2, second.stderr
    assert f"{out} is in use" in second.stderr and f"pid {first.pid}" in second.stderr
    assert "Traceback" not in second.stderr
    assert first.returncode == 0, first_output
    run = json.loads((out / "run.json").read_text())
    assert run["seed"] == 1 and run["num_timesteps"] == 40 * ROLLOUT
    assert load_model("ppo", out / "model.zip").arm_envs_run["run_id"] == run["run_id"]


def test_run_lock_module_needs_only_the_standard_library() -> None:
    """(test_a_dead_holders_lock_is_free_again loads it in a bare Python.)"""
    spec = importlib.util.spec_from_file_location(
        "bare_run_lock", ROOT / "baselines" / "rl" / "run_lock.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.LOCK_FILE == LOCK_FILE


def test_a_planted_link_at_the_lock_path_is_refused_and_its_target_kept(tmp_path: Path) -> None:
    precious = tmp_path / "precious.txt"
    precious.write_text("precious data")
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / LOCK_FILE).symlink_to(precious)
    with pytest.raises(OSError, match="symbolic link"):
        RunLock(run_dir).acquire()
    assert precious.read_text() == "precious data"
    (run_dir / LOCK_FILE).unlink()
    (run_dir / LOCK_FILE).mkdir()  # not a regular file either
    with pytest.raises(OSError):
        RunLock(run_dir).acquire()
