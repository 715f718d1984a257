"""Train a Stable-Baselines3 agent on an arm_envs env (hyperparameters: configs/, RL Zoo format).

    python -m baselines.train --algo ppo --env ArmReach-v0 [--config FILE] [--timesteps N] \
        [--seed S] [--n-envs K] [--out DIR] [--resume] [--eval-freq N] [--checkpoint-freq N] \
        [--env-kwargs JSON] [--export] [--progress-file FILE]

OUT (default runs/<env>_<algo>_s<seed>) receives model.zip + vecnormalize.pkl (the trained agent:
`python -m baselines.evaluate --policy ppo:OUT`), learning_curve.csv/.png (success rate and final
task metrics against env steps and wall-clock seconds), run.json (settings, versions, command),
checkpoints/ (atomic; `--resume` continues from the newest) and tb/ (TensorBoard). With
--export, also model.onnx: the deterministic policy in ONNX, normalisation inside, checked
against the SB3 model (baselines.rl.export); it loads with onnxruntime, without torch or
unpickling (`--policy onnx:OUT`), and `--policy ALGO:OUT` then prefers it.

One training at a time per OUT: a second one fails at once (exit status 2), naming the pid that
holds the directory. Ctrl-C finishes the current rollout and its update, writes a checkpoint and
exits with status 130 (a second Ctrl-C stops at once, without a checkpoint of the cut rollout);
`--resume` continues from the newest checkpoint, after checking run.json and
checkpoints/latest.json field by field.
"""

from __future__ import annotations

import argparse
import shlex
import sys

import gymnasium as gym

from baselines.config import ConfigError
from baselines.evaluate import parse_json_arg
from baselines.rundir import AgentLoadError


def build_parser() -> argparse.ArgumentParser:
    from baselines.rl.agents import ALGOS  # deferred: torch and SB3 (the `rl` extra)

    parser = argparse.ArgumentParser(
        prog="python -m baselines.train", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--algo", required=True, help=f"one of {sorted(ALGOS)}")
    parser.add_argument("--env", default="ArmReach-v0", help="env id (default ArmReach-v0)")
    parser.add_argument(
        "--config", default=None, help="hyperparameter file (default configs/<algo>.yml)"
    )
    parser.add_argument(
        "--timesteps",
        type=int,
        default=None,
        help="the run's total env steps (default: the config's n_timesteps); with --resume, "
        "training continues up to this total",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--n-envs", type=int, default=None, help="vectorised envs (default: config)"
    )
    parser.add_argument(
        "--out", default=None, help="run directory (default runs/<env>_<algo>_s<seed>)"
    )
    parser.add_argument(
        "--resume", action="store_true", help="continue the run in --out from its newest checkpoint"
    )
    parser.add_argument(
        "--eval-freq",
        type=int,
        default=None,
        help="env steps between evaluations (default: total/20)",
    )
    parser.add_argument(
        "--eval-episodes", type=int, default=None, help="episodes per evaluation (default 50)"
    )
    parser.add_argument(
        "--checkpoint-freq",
        type=int,
        default=None,
        help="env steps between checkpoints (default: total/10)",
    )
    parser.add_argument(
        "--env-kwargs", default=None, help="JSON object of env kwargs, over the config's env_kwargs"
    )
    parser.add_argument(
        "--vec-env",
        default="native",
        choices=["native", "dummy", "subproc"],
        help="arm_envs' native vector env (default: one process, the arms' physics batched; no "
        "env_wrapper), or SB3's DummyVecEnv or SubprocVecEnv over single envs",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads (default 1: small nets gain nothing from more)",
    )
    parser.add_argument("--no-progress-bar", action="store_true", help="no tqdm/rich progress bar")
    parser.add_argument(
        "--export",
        action="store_true",
        help="also write model.onnx (ONNX, loads without torch or unpickling: safe to share) "
        "beside model.zip",
    )
    parser.add_argument(
        "--progress-file",
        default=None,
        help="a file kept holding the current step count (rewritten every env step)",
    )
    parser.add_argument(
        "-v",
        "--verbose",
        type=int,
        default=1,
        help="0 quiet, 1 evaluations and checkpoints, 2 also SB3's tables",
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        return _main(argv)
    except KeyboardInterrupt:  # Ctrl-C before or after the training (its own are handled there)
        print("\ninterrupted", file=sys.stderr)
        return 130


def _main(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    try:  # deferred: torch and SB3, so that a missing `rl` extra gets this message
        from baselines.rl.training import train
    except ImportError as error:  # the `rl` extra is missing
        print(f"error: {error}; install the rl extra: pip install -e '.[rl]'", file=sys.stderr)
        return 2
    command = "python -m baselines.train " + shlex.join(sys.argv[1:] if argv is None else argv)
    try:
        result = train(
            args.algo,
            args.env,
            config=args.config,
            timesteps=args.timesteps,
            seed=args.seed,
            n_envs=args.n_envs,
            out=args.out,
            resume=args.resume,
            eval_freq=args.eval_freq,
            checkpoint_freq=args.checkpoint_freq,
            env_kwargs=parse_json_arg(args.env_kwargs, "--env-kwargs") or None,
            eval_episodes=args.eval_episodes,
            vec_env=args.vec_env,
            progress_bar=not args.no_progress_bar,
            threads=args.threads,
            verbose=args.verbose,
            command=command,
            progress_file=args.progress_file,
            export=args.export,
        )
    except KeyboardInterrupt:
        return 130
    except (
        ConfigError,
        AgentLoadError,
        ValueError,
        TypeError,
        FileNotFoundError,
        FileExistsError,
        gym.error.Error,
    ) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    final = result.final or {}
    print(
        f"{result.run_dir}: {result.num_timesteps} steps; final success rate "
        f"{final.get('success_rate', float('nan')):.1%}; evaluate with "
        f"python -m baselines.evaluate --env {args.env} "
        f"--policy {args.algo.lower()}:{result.run_dir}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
