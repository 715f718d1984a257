"""arm-envs: Gymnasium tasks on a simulated, torque-controlled KUKA LBR iiwa 14 (MuJoCo).

`import arm_envs` registers the env ids with Gymnasium; `gym.make("arm_envs:ArmReach-v0")` works
without the import, since Gymnasium imports the module named before the colon.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

#: id -> (entry point, vector entry point, max_episode_steps)
ENV_IDS: dict[str, tuple[str, str, int]] = {
    "ArmReach-v0": ("arm_envs.env:ArmReachEnv", "arm_envs.vector:make_reach_vector", 150),
    # duration 2.0 s + hold 0.5 s at 50 Hz; the task truncates at its own duration + hold
    "ArmTrack-v0": ("arm_envs.env:ArmTrackEnv", "arm_envs.vector:make_track_vector", 125),
    # five reference segments (4.4 s) + hold 0.6 s at 50 Hz; the task truncates there too
    "ArmImpedance-v0": (
        "arm_envs.env:ArmImpedanceEnv",
        "arm_envs.vector:make_impedance_vector",
        250,
    ),
}


def _register_all() -> None:
    for env_id, (entry_point, vector_entry_point, max_episode_steps) in ENV_IDS.items():
        if env_id not in registry:
            register(
                id=env_id,
                entry_point=entry_point,
                vector_entry_point=vector_entry_point,
                max_episode_steps=max_episode_steps,
            )


_register_all()

__all__ = ["ENV_IDS", "__version__"]
