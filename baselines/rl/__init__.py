"""Stable-Baselines3 agents on arm_envs: training (`training.train`), loading (`load_agent`),
and a weights-only export that loads without unpickling (`export.load_exported`).

Needs the `rl` extra (stable-baselines3, torch, tensorboard, tqdm, rich), except
`baselines.rl.export`'s loader, which needs numpy only. The names below are imported on first
use, so that importing `baselines.rl.export` does not pull in torch and SB3. The classical half
of `baselines` imports nothing from here, so it works without torch.
"""

from __future__ import annotations

import importlib
from typing import Any

_WHERE = {
    "ALGOS": "baselines.rl.agents",
    "SB3Agent": "baselines.rl.agents",
    "load_agent": "baselines.rl.agents",
    "AgentLoadError": "baselines.rl.export",
    "ExportedPolicy": "baselines.rl.export",
    "load_exported": "baselines.rl.export",
}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["ALGOS", "AgentLoadError", "ExportedPolicy", "SB3Agent", "load_agent", "load_exported"]
