"""A training run of an SB3 agent on arm_envs, from its config to the files it leaves.

`train("ppo", "ArmReach-v0", out="runs/reach_ppo")` reads the env's entry of configs/ppo.yml
(through RL Zoo's own reading: `baselines.rl.zoo_config`), builds vectorised envs
(`baselines.rl.train_envs`: arm_envs' native vector env by default, with VecNormalize where the
config asks), trains with a progress bar and TensorBoard logs, evaluates on a separate
env at intervals (the learning curve: success rate and the final task metrics against env steps
and wall-clock seconds, `baselines.rl.curves`), and checkpoints atomically
(`baselines.rl.callbacks`), so that `train(..., resume=True)` continues a killed run from its last
checkpoint: model, replay buffer, VecNormalize statistics, step count and clock. What the run
directory holds is listed in `baselines.rundir`.

A run holds its directory's lock (`baselines.rl.run_lock`) from before it reads anything there to
its last write: a second training into the same directory fails at once. A resume trusts no
field of run.json or checkpoints/latest.json unchecked (`baselines.rl.run_records`): the
checkpoint must be this run's, in its directory, of the step count latest.json gives. Ctrl-C
waits for the end of the current rollout and update (`callbacks.DeferredInterrupt`), so the
checkpoint it writes holds weights trained on every step it counts; a second Ctrl-C stops at
once, without one.
"""

from __future__ import annotations

import hashlib
import json
import sys
import uuid
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import stable_baselines3
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from baselines.config import ConfigError
from baselines.outputs import finite_json_value
from baselines.rl.agents import RUN_INFO_ATTRIBUTE, algo_class, load_model, read_run_info
from baselines.rl.callbacks import (
    AtomicCheckpointCallback,
    DeferredInterrupt,
    InterruptCallback,
    LearningCurveCallback,
    ProgressFileCallback,
    RunClock,
    TrainingInterrupted,
    read_progress_file,
)
from baselines.rl.curves import (
    first_reaching,
    plot_learning_curve,
    read_curve,
    run_title,
    write_curve,
)
from baselines.rl.export import ONNX_FILE, ExportReport, export_onnx, versions
from baselines.rl.run_lock import RunLock
from baselines.rl.run_records import (
    SEED_LIMIT,
    RunRecordError,
    check_checkpoint_run,
    check_checkpoint_steps,
    read_checkpoint_record,
    read_resumed_curve,
    read_run_record,
)
from baselines.rl.train_envs import VEC_ENVS, build_vec_env, check_goal_env, make_env_factory
from baselines.rl.zoo_config import (
    ALLOWED_NAMES,
    REPO_ROOT,
    RunConfig,
    config_record,
    load_config_file,
    load_run_config,
    parse_entry,
    parse_zoo_value,
)
from baselines.rundir import (
    CHECKPOINT_DIR,
    CORRUPT_FILE_ERRORS,
    CURVE_PNG,
    LATEST_FILE,
    MODEL_FILE,
    RUN_JSON,
    TB_DIR,
    VECNORMALIZE_FILE,
    AgentLoadError,
    atomic_write,
    atomic_write_text,
    code_version,
    remove_stale_temporaries,
)

#: Seed of the evaluation episodes: the same targets at every point of every run's curve.
EVAL_SEED = 10_000


@dataclass
class TrainResult:
    """What a training run produced."""

    model: BaseAlgorithm
    run_dir: Path
    num_timesteps: int
    curve: list[dict[str, float]]
    resumed_from: int | None = None

    @property
    def final(self) -> dict[str, float] | None:
        return self.curve[-1] if self.curve else None


@dataclass
class _Settings:
    """What a run trains with: from the config for a new run, from run.json for a resumed one."""

    run_config: RunConfig
    env_kwargs: dict[str, Any]
    n_envs: int
    seed: int
    total: int
    eval_freq: int | None
    checkpoint_freq: int | None
    eval_episodes: int | None
    #: the latest checkpoint's record (run_records.read_checkpoint_record) of a resumed run
    checkpoint: dict[str, Any] | None = None
    #: a resumed run's run.json (run_records.read_run_record), else None
    record: dict[str, Any] | None = None
    #: what tells this run's files from another's (run.json and the model's run record); None
    #: for a resumed run of before run ids
    run_id: str | None = None

    @property
    def done(self) -> int:
        """The env steps already trained: the checkpoint's, 0 for a new run."""
        return self.checkpoint["num_timesteps"] if self.checkpoint else 0


def default_run_dir(algo: str, env_id: str, seed: int) -> Path:
    return Path("runs") / f"{env_id.split(':')[-1]}_{algo.lower()}_s{seed}"


def train(
    algo: str,
    env_id: str,
    config: str | Path | None = None,
    timesteps: int | None = None,
    seed: int = 0,
    n_envs: int | None = None,
    out: str | Path | None = None,
    resume: bool = False,
    eval_freq: int | None = None,
    checkpoint_freq: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    eval_episodes: int | None = None,
    vec_env: str = "native",
    progress_bar: bool = True,
    threads: int | None = 1,
    verbose: int = 1,
    command: str | None = None,
    progress_file: str | Path | None = None,
    export: bool = False,
) -> TrainResult:
    """Train (or, with `resume`, continue) an agent; see the module docstring.

    `timesteps` is the run's total length in env steps (default: the config's n_timesteps); a
    resumed run trains what is left of it. `eval_freq` and `checkpoint_freq` are in env steps
    (summed over the vectorised envs); defaults: 20 evaluations of 50 episodes and 10 checkpoints
    per run. On resume, the hyperparameters, env kwargs, n_envs and seed come from the run's
    run.json, and so do the evaluation and checkpoint settings unless given.

    `vec_env`: "native" (arm_envs' own vector env, all arms' physics in one batch; it takes no
    env_wrapper), "dummy" or "subproc" (SB3's, over single envs). A config's `callback` entries
    run beside the run's own callbacks.
    `progress_file`: a file kept holding the current step count (see ProgressFileCallback).
    `export`: also write model.onnx (baselines.rl.export: the deterministic actor with its
    normalisation, checked against the SB3 model) beside model.zip; a run directory that already
    holds one is re-exported at the end of every run, so that it never describes an older model
    than model.zip.
    """
    algo = algo.lower() if isinstance(algo, str) else algo
    algo_class(algo)
    if vec_env not in VEC_ENVS:
        raise ValueError(f"unknown vec_env {vec_env!r}; valid: {sorted(VEC_ENVS)}")
    gym.spec(env_id)  # an unknown id fails here, before anything is written
    if threads:
        th.set_num_threads(int(threads))
    run_dir = Path(out) if out is not None else default_run_dir(algo, env_id, seed)
    schedule_given = {
        "eval_freq": eval_freq,
        "checkpoint_freq": checkpoint_freq,
        "eval_episodes": eval_episodes,
    }
    # One writer per run directory, from before its files are read (a resume reads them) to
    # the last one written: a second run into it fails here, having touched nothing.
    with RunLock(run_dir):
        if resume:
            settings = _resumed_settings(
                run_dir, algo, env_id, config, timesteps, env_kwargs, n_envs, schedule_given
            )
        else:
            settings = _new_settings(
                run_dir, algo, env_id, config, timesteps, seed, env_kwargs, n_envs, schedule_given
            )
        _complete_and_check(settings)
        _probe_env(env_id, settings, run_dir)
        with DeferredInterrupt() as interrupt:  # (see _run: Ctrl-C waits for a rollout's end)
            train_env, eval_env = _build_envs(settings, vec_env)
            try:
                return _run(
                    settings,
                    algo,
                    env_id,
                    run_dir,
                    train_env,
                    eval_env,
                    interrupt,
                    vec_env=vec_env,
                    progress_bar=progress_bar,
                    verbose=verbose,
                    command=command,
                    progress_file=progress_file,
                    export=export,
                )
            finally:
                train_env.close()
                eval_env.close()


def _run(
    settings: _Settings,
    algo: str,
    env_id: str,
    run_dir: Path,
    train_env: VecEnv,
    eval_env: VecEnv,
    interrupt: DeferredInterrupt,
    vec_env: str,
    progress_bar: bool,
    verbose: int,
    command: str | None,
    progress_file: str | Path | None,
    export: bool,
) -> TrainResult:
    """The run itself, in a locked run directory, its envs built (and closed by the caller).

    Ctrl-C: `interrupt` (entered by the caller) defers the first one to the start of the next
    rollout, where the checkpoint is consistent: it is saved there, and TrainingInterrupted
    (a KeyboardInterrupt) raised. A second Ctrl-C stops at once, without a checkpoint of the
    rollout it cut (the newest complete checkpoint stays the latest).
    """
    assert settings.eval_freq is not None and settings.checkpoint_freq is not None
    assert settings.eval_episodes is not None  # (all filled in by _complete_and_check)
    run_config, done = settings.run_config, settings.done
    run_info = {
        "algo": algo,
        "env_id": env_id,
        "env_kwargs": settings.env_kwargs,
        "normalize": run_config.normalize is not None,
        "seed": settings.seed,
        "n_envs": settings.n_envs,
        "config": config_record(run_config.source),
    }
    if settings.run_id is not None:  # (a run of before run ids, resumed, has none)
        run_info["run_id"] = settings.run_id
    if settings.checkpoint:
        assert settings.record is not None  # (a resumed run's run.json)
        model, clock, rows = _restore(algo, settings, train_env, run_dir, verbose)
    else:
        model = _new_model(run_config, train_env, settings.seed, max(verbose - 1, 0), run_dir)
        clock, rows = RunClock(), []
        schedule = {
            "eval_freq": settings.eval_freq,
            "eval_episodes": settings.eval_episodes,
            "checkpoint_freq": settings.checkpoint_freq,
        }
        _write_run_json(
            run_dir, run_config, {**run_info, **schedule}, settings.total, vec_env, command
        )
    setattr(model, RUN_INFO_ATTRIBUTE, run_info)

    curve = LearningCurveCallback(
        eval_env,
        run_dir,
        clock,
        EVAL_SEED,
        settings.eval_episodes,
        eval_freq=settings.eval_freq,
        rows=rows,
        verbose=verbose,
    )
    checkpoints = AtomicCheckpointCallback(
        run_dir, settings.checkpoint_freq, clock, verbose=verbose
    )
    checkpoints.model = model
    checkpoints.last_saved = done
    progress = ProgressFileCallback(progress_file) if progress_file is not None else None
    # (the interrupt last: the rollout's checkpoint, when one is due, is written first)
    callbacks: list[BaseCallback] = [
        curve,
        checkpoints,
        *run_config.callbacks,
        InterruptCallback(interrupt),
    ]
    if progress is not None:
        callbacks.insert(0, progress)
    remaining = settings.total - done
    if remaining > 0:
        try:
            model.learn(
                total_timesteps=remaining,
                callback=callbacks,
                reset_num_timesteps=settings.checkpoint is None,
                tb_log_name="run",
                progress_bar=progress_bar,
            )
            # (training done, its last rollout trained on: a consistent checkpoint, and the
            # final evaluation below need not be waited for to keep it)
            if checkpoints.last_saved != model.num_timesteps:
                checkpoints.save()
            if interrupt.requested:
                raise TrainingInterrupted(f"interrupted at {model.num_timesteps} steps")
        except TrainingInterrupted:
            steps = int(model.num_timesteps)
            if steps == done and settings.checkpoint is None:
                what = "before its first step; nothing to checkpoint. Start it again"
            else:
                if checkpoints.last_saved != steps:
                    checkpoints.save()
                what = "after the rollout's update; checkpoint written. Continue with --resume"
            print(f"\ninterrupted at {steps} steps, {what} --out {run_dir}", file=sys.stderr)
            raise
        except KeyboardInterrupt:
            print(
                f"\ninterrupted at {model.num_timesteps} steps, mid-rollout: not checkpointed "
                f"(its steps were not trained on); the newest checkpoint is at "
                f"{checkpoints.last_saved} steps. Continue with --resume --out {run_dir}",
                file=sys.stderr,
            )
            raise
        finally:
            if progress is not None:
                progress.close()
        curve.evaluate_now()  # the run's last point, unless an evaluation just happened
    else:
        if verbose:
            print(
                f"{run_dir}: already at {done} >= {settings.total} steps; rewriting the final "
                "files only"
            )
    if checkpoints.last_saved != model.num_timesteps:
        checkpoints.save()
    _save_final(model, run_dir)
    title = run_title(algo, env_id, settings.env_kwargs, run_config.uses_her)
    plot_learning_curve(curve.rows, run_dir / CURVE_PNG, title=title)
    # run.json complete before the export, which may fail (and leaves model.zip usable)
    _update_run_json(run_dir, curve.rows, int(model.num_timesteps), settings.total)
    if export or (run_dir / ONNX_FILE).exists():
        report = export_trained(model, run_dir)
        if verbose:
            print(report)
    return TrainResult(
        model,
        run_dir,
        int(model.num_timesteps),
        curve.rows,
        resumed_from=done if settings.checkpoint else None,
    )


# ======================================================================= the settings
def _resumed_settings(
    run_dir: Path,
    algo: str,
    env_id: str,
    config: str | Path | None,
    timesteps: int | None,
    env_kwargs: dict[str, Any] | None,
    n_envs: int | None,
    schedule: dict[str, int | None],
) -> _Settings:
    """The settings of the run in `run_dir` (its run.json and latest checkpoint), with
    `timesteps` and the schedule's given values over the saved ones."""
    if config is not None:
        raise ValueError(
            f"--resume continues {run_dir} with the hyperparameters in its {RUN_JSON}; "
            "drop --config"
        )
    latest = run_dir / CHECKPOINT_DIR / LATEST_FILE
    if not latest.is_file():  # (the first thing a resume needs, so the first it names)
        raise FileNotFoundError(f"no checkpoint to resume from: {latest} does not exist")
    saved = read_run_record(run_dir)
    _check_resume_matches(saved, algo, env_id, env_kwargs, n_envs, run_dir)
    hyperparams = dict(saved["hyperparams"])
    if "env_kwargs" in hyperparams:
        # the env kwargs the run used (config and --env-kwargs merged): also for a run.json of
        # before the configs held YAML mappings, whose env_kwargs is a "dict(...)" string
        hyperparams["env_kwargs"] = dict(saved["env_kwargs"])
    run_config = parse_entry(algo, saved["env_id"], hyperparams, str(run_dir / RUN_JSON))
    checkpoint = read_checkpoint_record(
        run_dir,
        normalized=run_config.normalize is not None,
        off_policy=issubclass(algo_class(algo), OffPolicyAlgorithm),
    )
    remove_stale_temporaries(run_dir)
    return _Settings(
        run_config=run_config,
        env_kwargs=dict(saved["env_kwargs"]),
        n_envs=saved["n_envs"],
        seed=saved["seed"],
        total=int(timesteps if timesteps is not None else saved["total_timesteps"]),
        eval_freq=_given_or_saved(schedule, saved, "eval_freq"),
        checkpoint_freq=_given_or_saved(schedule, saved, "checkpoint_freq"),
        eval_episodes=_given_or_saved(schedule, saved, "eval_episodes"),
        checkpoint=checkpoint,
        record=saved,
        run_id=saved["run_id"],
    )


def _given_or_saved(given: dict[str, int | None], saved: dict[str, Any], key: str) -> int | None:
    return saved.get(key) if given[key] is None else given[key]


def _new_settings(
    run_dir: Path,
    algo: str,
    env_id: str,
    config: str | Path | None,
    timesteps: int | None,
    seed: int,
    env_kwargs: dict[str, Any] | None,
    n_envs: int | None,
    schedule: dict[str, int | None],
) -> _Settings:
    """The settings of a new run from `config` (default configs/<algo>.yml) and the arguments
    over it; a FileExistsError where `run_dir` already holds a run."""
    existing = [
        p for p in (run_dir / MODEL_FILE, run_dir / CHECKPOINT_DIR / LATEST_FILE) if p.exists()
    ]
    if existing:
        raise FileExistsError(
            f"{run_dir} already holds a run ({existing[0]}); pass --resume to continue it, "
            f"or choose another --out"
        )
    run_config = load_run_config(algo, env_id, config)
    return _Settings(
        run_config=run_config,
        env_kwargs={**run_config.env_kwargs, **(env_kwargs or {})},
        n_envs=run_config.n_envs if n_envs is None else int(n_envs),
        seed=seed,
        total=int(timesteps if timesteps is not None else run_config.n_timesteps),
        eval_freq=schedule["eval_freq"],
        checkpoint_freq=schedule["checkpoint_freq"],
        eval_episodes=schedule["eval_episodes"],
        run_id=uuid.uuid4().hex,
    )


def _complete_and_check(settings: _Settings) -> None:
    """Fill in the schedule's defaults (20 evaluations of 50 episodes, 10 checkpoints per run)
    and check that every count is a positive int."""
    if settings.n_envs < 1:
        raise ValueError(f"n_envs must be a positive int, got {settings.n_envs!r}")
    if settings.total < 1:
        raise ValueError(f"timesteps must be a positive int, got {settings.total!r}")
    if settings.eval_freq is None:
        settings.eval_freq = max(settings.total // 20, 1)
    if settings.checkpoint_freq is None:
        settings.checkpoint_freq = max(settings.total // 10, 1)
    if settings.eval_episodes is None:
        settings.eval_episodes = 50
    for name in ("eval_freq", "checkpoint_freq", "eval_episodes"):
        value = getattr(settings, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive int, got {value!r}")


def _probe_env(env_id: str, settings: _Settings, run_dir: Path) -> None:
    """One env made and closed: the goal check and a clear error for bad env kwargs, before any
    file is made (naming run.json where a resumed run's kwargs come from)."""
    try:
        probe = make_env_factory(env_id, settings.run_config.env_wrapper)(**settings.env_kwargs)
    except (ValueError, TypeError, gym.error.Error) as error:
        if settings.record is None:
            raise
        raise RunRecordError(
            f"{run_dir / RUN_JSON}: field 'env_kwargs' {settings.env_kwargs!r} does not make "
            f"{env_id}: {error}"
        ) from error
    try:
        if settings.run_config.uses_her:
            check_goal_env(probe, env_id)
    finally:
        probe.close()


def _check_resume_matches(
    saved: dict[str, Any],
    algo: str,
    env_id: str,
    env_kwargs: dict[str, Any] | None,
    n_envs: int | None,
    run_dir: Path,
) -> None:
    mismatches = []
    # (saved: read_run_record's, every field below checked)
    if saved["algo"] != algo:
        mismatches.append(f"algo {algo!r} (the run is {saved['algo']!r})")
    if saved["env_id"].split(":")[-1] != env_id.split(":")[-1]:
        mismatches.append(f"env {env_id!r} (the run is {saved['env_id']!r})")
    if env_kwargs and {**saved["env_kwargs"], **env_kwargs} != saved["env_kwargs"]:
        mismatches.append(f"env_kwargs {env_kwargs} (the run has {saved['env_kwargs']})")
    if n_envs is not None and n_envs != saved["n_envs"]:
        mismatches.append(f"n_envs {n_envs} (the run has {saved['n_envs']})")
    if mismatches:
        raise ValueError(
            f"--resume {run_dir}: " + "; ".join(mismatches) + f" (from {run_dir / RUN_JSON})"
        )


# ====================================================================== envs and model
def _build_envs(settings: _Settings, vec_env: str) -> tuple[VecEnv, VecEnv]:
    """(the training envs, the evaluation envs), each behind VecNormalize where the config asks:
    the training statistics restored from a resumed run's checkpoint, the evaluation ones frozen
    and without reward normalisation."""
    assert settings.eval_episodes is not None  # (filled in by _complete_and_check)
    run_config = settings.run_config
    # a resumed run meets new episodes, not a replay of the first ones
    env_seed = _offset_seed(settings.seed, settings.done)
    train_env = build_vec_env(run_config, settings.env_kwargs, settings.n_envs, env_seed, vec_env)
    if run_config.normalize is not None:
        checkpoint = settings.checkpoint
        stats = checkpoint["files"].get("vecnormalize") if checkpoint else None
        if stats is not None:
            train_env = _load_vecnormalize(stats, train_env)
        else:
            train_env = VecNormalize(train_env, **run_config.normalize)
    n_eval_envs = min(settings.eval_episodes, 10)
    # (evaluated in the training env's kind, so that normalisation statistics sync through the
    # same wrappers; a subprocess pool is not worth it for evaluation)
    eval_kind = "native" if vec_env == "native" else "dummy"
    eval_env = build_vec_env(run_config, settings.env_kwargs, n_eval_envs, EVAL_SEED, eval_kind)
    if run_config.normalize is not None:
        eval_kwargs = {**run_config.normalize, "norm_reward": False}
        eval_env = VecNormalize(eval_env, training=False, **eval_kwargs)
    return train_env, eval_env


def _offset_seed(seed: int, steps: int) -> int:
    """`seed + steps` where numpy takes it (a seed < 2**32): a resumed run's new seed."""
    return (seed + steps) % SEED_LIMIT


def _restore(
    algo: str,
    settings: _Settings,
    train_env: VecEnv,
    run_dir: Path,
    verbose: int,
) -> tuple[BaseAlgorithm, RunClock, list[dict[str, float]]]:
    """(model, clock, curve rows) of a resumed run, from its latest checkpoint's record; the
    model checked against latest.json and run.json (run_records.check_restored_model)."""
    checkpoint, record = settings.checkpoint, settings.record
    assert checkpoint is not None and record is not None
    done = checkpoint["num_timesteps"]
    model_path = checkpoint["files"]["model"]
    # another run's model is refused before anything of it is unpickled
    check_checkpoint_run(read_run_info(model_path)["run"], checkpoint, record, run_dir)
    model = load_model(
        algo,
        model_path,
        env=train_env,
        tensorboard_log=str(run_dir / TB_DIR),
        verbose=max(verbose - 1, 0),
    )
    check_checkpoint_steps(int(model.num_timesteps), checkpoint, run_dir)
    model.set_random_seed(_offset_seed(settings.seed, done))
    buffer = checkpoint["files"].get("replay_buffer")
    if isinstance(model, OffPolicyAlgorithm) and buffer is not None:
        try:
            with warnings.catch_warnings():  # the envs restart: cutting the episode is right
                warnings.filterwarnings("ignore", "The last trajectory in the replay buffer")
                model.load_replay_buffer(buffer, truncate_last_traj=True)
        except CORRUPT_FILE_ERRORS as error:
            raise AgentLoadError(f"{buffer}: not a readable replay buffer ({error!r})") from error
    clock = RunClock(checkpoint["wall_clock_s"], checkpoint["eval_s"])
    rows = read_resumed_curve(run_dir, done)
    if verbose:
        print(f"resuming {run_dir} from the checkpoint at {done} steps", flush=True)
    return model, clock, rows


def _new_model(
    config: RunConfig, env: VecEnv, seed: int, verbose: int, run_dir: Path
) -> BaseAlgorithm:
    try:
        kwargs = config.model_kwargs(env)  # (the zoo's action noise needs the action space)
        return algo_class(config.algo)(
            config.policy,
            env,
            seed=seed,
            verbose=verbose,
            device="cpu",
            tensorboard_log=str(run_dir / TB_DIR),
            **kwargs,
        )
    except (TypeError, ValueError, AssertionError) as error:
        raise ConfigError(f"{config.source}: {config.env_id}: {error}") from error


def _load_vecnormalize(path: Path, venv: VecEnv) -> VecNormalize:
    try:
        stats = VecNormalize.load(str(path), venv)
    except CORRUPT_FILE_ERRORS as error:
        raise AgentLoadError(f"{path}: not readable VecNormalize statistics ({error})") from error
    stats.training = True
    return stats


# ======================================================================= the final files
def export_trained(model: BaseAlgorithm, run_dir: Path) -> ExportReport:
    """Export the run's final model (just saved as model.zip) to model.onnx beside it."""
    run = getattr(model, RUN_INFO_ATTRIBUTE, None) or {}
    model_path = run_dir / MODEL_FILE
    source = {
        "model_file": MODEL_FILE,
        "model_sha256": hashlib.sha256(model_path.read_bytes()).hexdigest(),
        "num_timesteps": int(model.num_timesteps),
        "versions": versions(),
    }
    return export_onnx(
        model,
        model.get_vec_normalize_env(),
        run_dir,
        source=source,
        env_id=run.get("env_id"),
        env_kwargs=run.get("env_kwargs"),
    )


def _save_final(model: BaseAlgorithm, run_dir: Path) -> None:
    atomic_write(run_dir / MODEL_FILE, model.save)
    vecnormalize = model.get_vec_normalize_env()
    if vecnormalize is not None:
        atomic_write(run_dir / VECNORMALIZE_FILE, vecnormalize.save)


def _versions() -> dict[str, str]:
    return {
        "python": sys.version.split()[0],
        "stable_baselines3": stable_baselines3.__version__,
        "torch": th.__version__,
        "gymnasium": gym.__version__,
        "mujoco": mujoco.__version__,
    }


def _write_run_json(
    run_dir: Path,
    config: RunConfig,
    info: dict[str, Any],
    total: int,
    vec_env: str,
    command: str | None,
) -> None:
    record = {
        **info,
        "total_timesteps": total,
        "vec_env": vec_env,
        "hyperparams": config.raw,
        "command": command,
        "versions": _versions(),
        "code": code_version(REPO_ROOT),
    }
    atomic_write_text(run_dir / RUN_JSON, _strict_json(record))


def _strict_json(record: dict[str, Any]) -> str:
    """JSON (RFC 8259): a non-finite number (an evaluation's NaN success rate) as null, not
    Python's NaN; what is not JSON (a config value) as its str."""
    return json.dumps(finite_json_value(record), indent=2, allow_nan=False, default=str) + "\n"


def _read_run_json(run_dir: Path) -> dict[str, Any]:
    path = run_dir / RUN_JSON
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"cannot resume: {path} is missing") from None
    except ValueError as error:
        raise AgentLoadError(f"{path}: not valid JSON ({error})") from error


def _update_run_json(run_dir: Path, rows: list[dict[str, float]], steps: int, total: int) -> None:
    record = _read_run_json(run_dir)
    reached = first_reaching(rows)
    record["num_timesteps"] = steps
    record["total_timesteps"] = total
    record["final_eval"] = rows[-1] if rows else None
    record["first_95"] = reached
    atomic_write_text(run_dir / RUN_JSON, _strict_json(record))


# The names this module offered before the configs, callbacks and curves got modules of their
# own; scripts and tests import them from here.
__all__ = [
    "ALLOWED_NAMES",
    "AtomicCheckpointCallback",
    "LearningCurveCallback",
    "ProgressFileCallback",
    "RunClock",
    "RunConfig",
    "TrainResult",
    "atomic_write",
    "export_trained",
    "first_reaching",
    "load_config_file",
    "load_run_config",
    "parse_entry",
    "parse_zoo_value",
    "plot_learning_curve",
    "read_curve",
    "read_progress_file",
    "remove_stale_temporaries",
    "train",
    "write_curve",
]
