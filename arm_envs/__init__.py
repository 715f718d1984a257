"""arm-envs: Gymnasium tasks on a simulated, torque-controlled KUKA LBR iiwa 14 (MuJoCo).

`import arm_envs` registers the env ids with Gymnasium; `gym.make("arm_envs:ArmReach-v0")` works
without the import, since Gymnasium imports the module named before the colon.
"""

from __future__ import annotations

import importlib
import inspect
from typing import Any

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

#: id -> (entry point, vector entry point, max_episode_steps)
ENV_IDS: dict[str, tuple[str, str, int]] = {
    "ArmReach-v0": ("arm_envs.env:ArmReachEnv", "arm_envs.vector:make_reach_vector", 150),
    # duration 2.0 s + hold 0.5 s at 50 Hz. Under gym.make the TimeLimit alone ends the
    # episode (ArmEnv.follows_time_limit): max_episode_steps=N is honoured.
    "ArmTrack-v0": ("arm_envs.env:ArmTrackEnv", "arm_envs.vector:make_track_vector", 125),
    # five reference segments (4.4 s) + hold 0.6 s at 50 Hz; likewise
    "ArmImpedance-v0": (
        "arm_envs.env:ArmImpedanceEnv",
        "arm_envs.vector:make_impedance_vector",
        250,
    ),
}


#: Constructor arguments left out of the registered kwargs: rendering is gym.make's own
#: argument (render_mode) or a per-run choice, not part of the task's definition.
_UNREGISTERED = ("render_mode", "width", "height", "camera_name", "default_camera_config")


def default_kwargs(entry_point: str) -> dict[str, Any]:
    """The keyword defaults of an env class's constructor (`module:Class`), as registered, so
    that `gym.spec(id).kwargs` and `gym.pprint_registry()` show them (control_mode, ...)."""
    module, name = entry_point.split(":")
    env_class = getattr(importlib.import_module(module), name)
    return {
        key: parameter.default
        for key, parameter in inspect.signature(env_class.__init__).parameters.items()
        if parameter.default is not inspect.Parameter.empty and key not in _UNREGISTERED
    }


def _register_all() -> None:
    for env_id, (entry_point, vector_entry_point, max_episode_steps) in ENV_IDS.items():
        if env_id not in registry:
            register(
                id=env_id,
                entry_point=entry_point,
                vector_entry_point=vector_entry_point,
                max_episode_steps=max_episode_steps,
                kwargs=default_kwargs(entry_point),
            )


_register_all()

__all__ = ["ENV_IDS", "__version__", "default_kwargs"]
