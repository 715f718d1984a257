"""Stable-Baselines3 agents on arm_envs: training (`training.train`), loading (`load_agent`).

Needs the `rl` extra (stable-baselines3, torch, tensorboard, tqdm, rich). The classical half of
`baselines` imports nothing from here, so it works without torch.
"""

from __future__ import annotations

from baselines.rl.agents import ALGOS, AgentLoadError, SB3Agent, load_agent

__all__ = ["ALGOS", "AgentLoadError", "SB3Agent", "load_agent"]
