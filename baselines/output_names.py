"""How the evaluation tools name their output files, so that they name the same things alike.

`baselines.compare` names each entry's chart, table and trajectories after `entry_slug(env,
env_kwargs)`, and `baselines.evaluate` and `baselines.watch` name their videos the same way, so
that a clip of one policy sits beside the comparison's clips of the others. The standard library
only, and nothing else of ours.
"""

from __future__ import annotations

from typing import Any


def entry_slug(env_id: str, env_kwargs: dict[str, Any]) -> str:
    """The file name stem of an entry's outputs: the env id, then each string kwarg's value
    (ArmTrack-v0_torque_task), each true flag's name and each other kwarg as name-value
    (ArmReach-v0_torque_safety_stop), so that entries differing in any kwarg get their own."""
    parts = [env_id]
    for key, value in env_kwargs.items():
        if isinstance(value, str):
            parts.append(value)
        elif value is True:
            parts.append(str(key))
        else:
            parts.append(f"{key}-{value}")
    return "_".join(parts)


__all__ = ["entry_slug"]
