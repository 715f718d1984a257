"""What a run does while it trains, as SB3 callbacks: evaluate, checkpoint, report progress.

`LearningCurveCallback` evaluates at fixed env-step intervals on the same episodes each time and
writes the learning curve; `AtomicCheckpointCallback` writes checkpoints that a killed run resumes
from; `ProgressFileCallback` keeps a file holding the step count. `RunClock` measures the run's
wall-clock time across resumes, the evaluation time apart. `DeferredInterrupt` and
`InterruptCallback` move a Ctrl-C to the next point where a checkpoint is consistent.

RL Zoo constructs a config's `callback:` entries from their YAML keyword arguments alone, before
any env exists. `AtomicCheckpointCallback` and `ProgressFileCallback` need nothing more;
`ZooLearningCurveCallback` builds its evaluation env when training starts. So a zoo run can
write the same checkpoints and learning curve as `python -m baselines.train`:

    callback:
      - baselines.rl.callbacks.ZooLearningCurveCallback: {run_dir: logs/curve, eval_freq: 10000}
      - baselines.rl.callbacks.AtomicCheckpointCallback: {run_dir: logs/curve, save_freq: 50000}
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path
from types import FrameType, TracebackType
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from baselines.rl.curves import plot_learning_curve, run_title, write_curve
from baselines.rundir import (
    CHECKPOINT_DIR,
    CURVE_CSV,
    CURVE_PNG,
    LATEST_FILE,
    atomic_write,
    atomic_write_text,
    checkpoint_paths,
)


class RunClock:
    """Wall-clock seconds of a run, continued across resumes; evaluation time kept apart."""

    def __init__(self, wall_offset: float = 0.0, eval_offset: float = 0.0) -> None:
        self._started = time.perf_counter()
        self._wall_offset = float(wall_offset)
        self.eval_seconds = float(eval_offset)

    def wall(self) -> float:
        return self._wall_offset + time.perf_counter() - self._started

    def train(self) -> float:
        """Seconds not spent in evaluation (collection, updates, checkpoints)."""
        return self.wall() - self.eval_seconds


# ============================================================================ callbacks
_SKIPPED_INFO_KEYS = ("is_success", "TimeLimit.truncated", "episode", "terminal_observation")
#: The end-effector error each env reports (m): ArmReach-v0's distance to the target, ArmTrack-v0's
#: tracking error, ArmImpedance-v0's position error. A curve's `final_within_1cm_rate` is the
#: fraction of evaluation episodes whose final error is at most 1 cm.
FINAL_ERROR_KEYS = ("distance", "ee_error", "position_error")


class LearningCurveCallback(EvalCallback):
    """SB3's EvalCallback, plus the curve: success rate and final task metrics per evaluation.

    Every evaluation resets the eval env with the same seed, so each point of the curve scores the
    same episodes (same targets); rows go to learning_curve.csv (rewritten atomically each time)
    and to TensorBoard (eval/success_rate, eval/final_<metric>).
    """

    def __init__(
        self,
        eval_env: VecEnv,
        run_dir: Path,
        clock: RunClock,
        eval_seed: int,
        n_eval_episodes: int,
        eval_freq: int,
        rows: list[dict[str, float]] | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(
            eval_env,
            n_eval_episodes=n_eval_episodes,
            eval_freq=1,  # our _on_step decides when; EvalCallback's evaluates on every call
            deterministic=True,
            verbose=max(verbose - 1, 0),  # SB3's own eval lines only at -v 2
        )
        self.report = verbose
        self.eval_every = int(eval_freq)
        self._last_bucket = -1
        self.run_dir = run_dir
        self.clock = clock
        self.eval_seed = eval_seed
        self.rows: list[dict[str, float]] = list(rows or [])
        self._finals: dict[str, list[float]] = {}

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        super()._log_success_callback(locals_, globals_)
        if locals_["done"]:
            for key, value in locals_["info"].items():
                if key in _SKIPPED_INFO_KEYS or key.startswith("reward_"):
                    continue
                if isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(
                    value, bool
                ):
                    self._finals.setdefault(key, []).append(float(value))

    def _init_callback(self) -> None:
        super()._init_callback()
        if self._last_bucket < 0:
            self._last_bucket = self.model.num_timesteps // max(self.eval_every, 1)

    def _on_step(self) -> bool:
        # On multiples of eval_every env steps (not calls), so a resumed run keeps the grid.
        if self.eval_every > 0 and self.num_timesteps // self.eval_every > self._last_bucket:
            self._last_bucket = self.num_timesteps // self.eval_every
            return self.evaluate_now()
        return True

    def evaluate_now(self) -> bool:
        """Evaluate at the current step (also used for the final point of a run)."""
        if self.rows and self.rows[-1]["steps"] == self.num_timesteps:
            return True
        started = time.perf_counter()
        self.eval_env.seed(self.eval_seed)
        self._finals = {}
        continue_training = super()._on_step()
        self.clock.eval_seconds += time.perf_counter() - started
        successes = self._is_success_buffer
        row: dict[str, float] = {
            "steps": float(self.num_timesteps),
            "wall_clock_s": round(self.clock.wall(), 2),
            "train_s": round(self.clock.train(), 2),
            "episodes": float(self.n_eval_episodes),
            "success_rate": float(np.mean(successes)) if successes else math.nan,
            "mean_reward": float(self.last_mean_reward),
        }
        for key, values in sorted(self._finals.items()):
            row[f"final_{key}_mean"] = float(np.mean(values))
            self.logger.record(f"eval/final_{key}", row[f"final_{key}_mean"])
        for key in FINAL_ERROR_KEYS:  # the env's end-effector error, where it reports one
            if key in self._finals:
                errors = np.asarray(self._finals[key])
                row["final_within_1cm_rate"] = float(np.mean(errors <= 0.01))
                self.logger.record("eval/final_within_1cm_rate", row["final_within_1cm_rate"])
                break
        self.rows.append(row)
        write_curve(self.run_dir / CURVE_CSV, self.rows)
        if self.report:
            metrics = ", ".join(f"{k}={v:.4g}" for k, v in row.items() if k.startswith("final_"))
            print(
                f"eval @ {self.num_timesteps} steps ({row['wall_clock_s'] / 60:.1f} min): "
                f"success {row['success_rate']:.1%}, {metrics}"
            )
        return continue_training


class AtomicCheckpointCallback(BaseCallback):
    """Checkpoints every `save_freq` env steps, each file written atomically, then `latest.json`.

    A checkpoint is rl_model_<N>_steps.zip, rl_model_vecnormalize_<N>_steps.pkl and, for
    off-policy algorithms, rl_model_replay_buffer_<N>_steps.pkl (SB3 CheckpointCallback's names).
    `latest.json` is replaced only after all of them are on disk, so resuming never meets a
    half-written checkpoint. The `keep` newest models are kept, and only the newest replay buffer
    (the big file).

    Checkpoints are taken at the start of a rollout, the first one at or after each multiple of
    `save_freq`: there the previous rollout has been collected *and* trained on (PPO's update,
    SAC's gradient steps), and a replay buffer holds exactly num_timesteps transitions. A
    checkpoint at the last step of a PPO rollout would count that rollout's steps while holding
    weights that never learnt from them. So a run killed at any moment resumes having lost at
    most `save_freq` steps rounded up to whole rollouts (n_steps * n_envs for PPO).
    """

    def __init__(
        self,
        run_dir: str | Path,
        save_freq: int,
        clock: RunClock | None = None,
        keep: int = 3,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.directory = Path(run_dir) / CHECKPOINT_DIR
        self.save_freq = int(save_freq)
        self.clock = RunClock() if clock is None else clock
        self.keep = max(1, int(keep))
        self.last_saved = -1

    def _init_callback(self) -> None:
        self.directory.mkdir(parents=True, exist_ok=True)
        if self.last_saved < 0:
            self.last_saved = self.model.num_timesteps

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        self._maybe_save()

    def _maybe_save(self) -> None:
        # On multiples of save_freq env steps, so a resumed run keeps the same grid.
        steps = self.model.num_timesteps
        if self.save_freq > 0 and steps // self.save_freq > self.last_saved // self.save_freq:
            self.save()

    def save(self) -> dict[str, Any]:
        """Write a checkpoint of the current state; return its latest.json record."""
        steps = int(self.model.num_timesteps)
        paths = checkpoint_paths(self.directory, steps)
        files: dict[str, str | None] = {"model": None, "vecnormalize": None, "replay_buffer": None}
        atomic_write(paths["model"], self.model.save)
        files["model"] = paths["model"].name
        vecnormalize = self.model.get_vec_normalize_env()
        if vecnormalize is not None:
            atomic_write(paths["vecnormalize"], vecnormalize.save)
            files["vecnormalize"] = paths["vecnormalize"].name
        if isinstance(self.model, OffPolicyAlgorithm) and self.model.replay_buffer is not None:
            atomic_write(paths["replay_buffer"], self.model.save_replay_buffer)
            files["replay_buffer"] = paths["replay_buffer"].name
        record = {
            "num_timesteps": steps,
            "wall_clock_s": self.clock.wall(),
            "eval_s": self.clock.eval_seconds,
            "files": files,
        }
        # strict JSON, as the readers of latest.json insist (a NaN is refused there)
        atomic_write_text(
            self.directory / LATEST_FILE, json.dumps(record, indent=2, allow_nan=False)
        )
        self.last_saved = steps
        self._prune(steps)
        if self.verbose:
            print(f"checkpoint @ {steps} steps: {paths['model']}")
        return record

    def _prune(self, newest: int) -> None:
        steps = sorted(
            int(path.name.split("_")[-2])
            for path in self.directory.glob("rl_model_*_steps.zip")
            if path.name.split("_")[-2].isdigit()
        )
        for old in steps:
            paths = checkpoint_paths(self.directory, old)
            if old != newest:
                paths["replay_buffer"].unlink(missing_ok=True)
            if old in steps[: -self.keep]:
                paths["model"].unlink(missing_ok=True)
                paths["vecnormalize"].unlink(missing_ok=True)


class ZooLearningCurveCallback(BaseCallback):
    """`LearningCurveCallback` for a run RL Zoo drives: named in a config's `callback:` entry.

    When training starts it builds the evaluation env from the training env's own spec (id and
    kwargs, so the control mode is the one trained in: rl_zoo3 2.9.2's own evaluation env misses
    a config's env_kwargs), `min(n_eval_episodes, 10)` monitored copies, behind frozen
    VecNormalize where the training env normalises (EvalCallback copies the statistics over at
    each evaluation). It then writes learning_curve.csv into `run_dir` as baselines.train does,
    and learning_curve.png when training ends. A config's env_wrapper is not reapplied.
    """

    def __init__(
        self,
        run_dir: str | Path,
        eval_freq: int,
        n_eval_episodes: int = 50,
        eval_seed: int = 10_000,
        verbose: int = 1,
    ) -> None:
        super().__init__(verbose)
        for name, value in (("eval_freq", eval_freq), ("n_eval_episodes", n_eval_episodes)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive int, got {value!r}")
        self.run_dir = Path(run_dir)
        self.eval_freq = eval_freq
        self.n_eval_episodes = n_eval_episodes
        self.eval_seed = int(eval_seed)
        self.curve: LearningCurveCallback | None = None
        self.title = ""
        self._ended = False

    def _init_callback(self) -> None:
        spec = self.training_env.get_attr("spec", indices=[0])[0]
        env_kwargs = {key: value for key, value in spec.kwargs.items() if key != "render_mode"}
        eval_env: VecEnv = make_vec_env(
            lambda: gym.make(spec.id, **env_kwargs),
            n_envs=min(self.n_eval_episodes, 10),
            monitor_kwargs={"info_keywords": ("is_success",)},
        )
        normalized = self.model.get_vec_normalize_env()
        if normalized is not None:
            eval_env = VecNormalize(
                eval_env,
                training=False,
                norm_obs=normalized.norm_obs,
                norm_reward=False,
                norm_obs_keys=normalized.norm_obs_keys,
                clip_obs=normalized.clip_obs,
            )
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.curve = LearningCurveCallback(
            eval_env,
            self.run_dir,
            RunClock(),
            self.eval_seed,
            self.n_eval_episodes,
            eval_freq=self.eval_freq,
            verbose=self.verbose,
        )
        self.curve.init_callback(self.model)
        self.title = run_title(type(self.model).__name__, spec.id, _title_kwargs(spec))

    def _on_step(self) -> bool:
        assert self.curve is not None  # (built by _init_callback)
        self.curve.update_locals(self.locals)
        return self.curve.on_step()

    def _on_training_end(self) -> None:
        # (rl_zoo3 calls the first callback's on_training_end once more after learn: once is done)
        if self.curve is None or self._ended:
            return
        self._ended = True
        self.curve.num_timesteps = self.model.num_timesteps
        self.curve.evaluate_now()
        self.curve.eval_env.close()
        plot_learning_curve(self.curve.rows, self.run_dir / CURVE_PNG, title=self.title)


def _title_kwargs(spec: Any) -> dict[str, Any]:
    """The training env's kwargs a title shows: its control mode, then what differs from the
    registered defaults (as baselines.train's title shows the run's env kwargs)."""
    kwargs = {key: value for key, value in spec.kwargs.items() if key != "render_mode"}
    try:
        defaults = gym.spec(spec.id).kwargs
    except gym.error.Error:  # (a spec that is not registered: all its kwargs)
        defaults = {}
    shown = {"control_mode": kwargs["control_mode"]} if "control_mode" in kwargs else {}
    for key, value in kwargs.items():
        if key not in shown and (key not in defaults or defaults[key] != value):
            shown[key] = value
    return shown


class ProgressFileCallback(BaseCallback):
    """Keeps `path` holding the run's current num_timesteps (one small pwrite per env step).

    For watchdogs and the kill/resume test: what a run had reached when it died, to compare with
    the checkpoint it resumes from. The write goes to the page cache (no fsync), so it survives
    the process being killed, and costs about a microsecond.
    """

    def __init__(self, path: str | Path) -> None:
        super().__init__(0)
        self.path = Path(path)
        self._fd: int | None = None

    def _write(self) -> None:
        if self._fd is not None:
            os.pwrite(self._fd, f"{int(self.model.num_timesteps):>20}\n".encode(), 0)

    def _on_training_start(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT, 0o644)
        self._write()

    def _on_step(self) -> bool:
        self._write()
        return True

    def _on_training_end(self) -> None:
        self._write()
        self.close()

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


class TrainingInterrupted(KeyboardInterrupt):
    """The deferred Ctrl-C, raised where a checkpoint is consistent (see `DeferredInterrupt`)."""


class DeferredInterrupt:
    """Ctrl-C (SIGINT) during training, deferred to the next point where a checkpoint holds
    exactly what it counts.

    A KeyboardInterrupt raised wherever the signal strikes lands mid-rollout: PPO's weights have
    not learnt from the steps collected so far, SAC's replay buffer holds transitions that no
    gradient step has used, VecNormalize has counted them. A checkpoint saved there counts
    steps that were never trained on. So, while this is entered (main thread only: Python runs
    signal handlers there), the first SIGINT only sets `requested`; `InterruptCallback` raises
    `TrainingInterrupted` at the start of the next rollout (after the update), where
    `AtomicCheckpointCallback` takes its checkpoints too. A second SIGINT raises
    KeyboardInterrupt at once: the run stops without a new checkpoint (the newest complete one
    stays the latest).
    """

    def __init__(self, stream: Any = None) -> None:
        self.requested = False
        self._previous: Any = None
        self._installed = False
        self._stream = stream

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print(
            "\ninterrupt: stopping after the current rollout and update, with a checkpoint "
            "(Ctrl-C again to stop at once, without one)",
            file=self._stream or sys.stderr,
            flush=True,
        )

    def __enter__(self) -> DeferredInterrupt:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
            self._installed = True
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        if self._installed:
            # (None: a handler not installed from Python; the default is the closest)
            previous = signal.SIG_DFL if self._previous is None else self._previous
            signal.signal(signal.SIGINT, previous)
            self._installed = False


class InterruptCallback(BaseCallback):
    """Raises `TrainingInterrupted` at the start of a rollout once `interrupt.requested`.

    The start of a rollout is the consistent point of both kinds of algorithm: the previous
    rollout has been collected and trained on (PPO's update, SAC's gradient steps), as for
    `AtomicCheckpointCallback`'s checkpoints.
    """

    def __init__(self, interrupt: DeferredInterrupt) -> None:
        super().__init__(0)
        self.interrupt = interrupt

    def _on_rollout_start(self) -> None:
        if self.interrupt.requested:
            raise TrainingInterrupted(f"interrupted at {self.model.num_timesteps} steps")

    def _on_step(self) -> bool:
        return True


def read_progress_file(path: str | Path) -> int:
    """The step count a ProgressFileCallback last wrote to `path`."""
    return int(Path(path).read_text().strip())


__all__ = [
    "AtomicCheckpointCallback",
    "DeferredInterrupt",
    "InterruptCallback",
    "LearningCurveCallback",
    "ProgressFileCallback",
    "RunClock",
    "TrainingInterrupted",
    "ZooLearningCurveCallback",
    "read_progress_file",
]
