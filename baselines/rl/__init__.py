"""Stable-Baselines3 agents on arm_envs: training, loading, and an ONNX export.

The modules, each importing only those above it:

    onnx_policy       an exported model.onnx as a `Policy` (onnxruntime): `load_onnx`
    agents            trained SB3 models as a `Policy` (`load_agent`), GoalErrorPolicy
    export            the SB3 -> model.onnx writer (python -m baselines.rl.export)
    zoo_config        hyperparameter files in RL Zoo's format (`load_run_config`)
    train_envs        the vectorised envs a run trains and evaluates on
    curves            learning_curve.csv and its plot
    callbacks         evaluation, checkpoints and progress while training
    training          a training run (`train`), python -m baselines.train's engine
    vec_env           SB3's VecEnv over arm_envs' own vector env

The run directory's files and atomic writes are `baselines.rundir`'s. All need the `rl` extra
(stable-baselines3, torch, onnx, onnxscript, ...) except onnx_policy, which needs the `onnx`
extra only (onnx, onnxruntime). The names below are imported on first use, so that importing
`baselines.rl` or onnx_policy does not pull in torch and SB3. The classical half of `baselines`
imports nothing from here, so it works without torch.
"""

from __future__ import annotations

from typing import Any

from baselines.rundir import AgentLoadError

_FROM_AGENTS = ("ALGOS", "SB3Agent", "load_agent")
_FROM_ONNX_POLICY = ("OnnxPolicy", "load_onnx")


def __getattr__(name: str) -> Any:
    # Deferred so that `import baselines.rl` stays light: agents imports torch and SB3.
    if name in _FROM_AGENTS:
        from baselines.rl import agents

        return getattr(agents, name)
    if name in _FROM_ONNX_POLICY:
        from baselines.rl import onnx_policy

        return getattr(onnx_policy, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["ALGOS", "AgentLoadError", "OnnxPolicy", "SB3Agent", "load_agent", "load_onnx"]
