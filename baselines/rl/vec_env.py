"""SB3's VecEnv interface over arm_envs' native (Gymnasium) vector env.

SB3 expects a sub-env that finishes to be reset within the same `step` (its done flag and
`infos[i]["terminal_observation"]` carry the last observation of the episode); Gymnasium's vector
envs reset on the next step instead. `ArmSB3VecEnv` converts between the two, so
`PPO("MultiInputPolicy", ArmSB3VecEnv.make("ArmReach-v0", 16))` trains N arms in one process.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, cast

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvObs, VecEnvStepReturn

import arm_envs  # noqa: F401
from arm_envs.vector import ArmVectorEnv


class ArmSB3VecEnv(VecEnv):
    """An `ArmVectorEnv` behind SB3's VecEnv API (auto-reset within the step)."""

    def __init__(self, vector_env: ArmVectorEnv) -> None:
        if not isinstance(vector_env, ArmVectorEnv):
            raise TypeError(f"vector_env must be an ArmVectorEnv, got {type(vector_env).__name__}")
        self.vector_env = vector_env
        super().__init__(
            vector_env.num_envs, vector_env.single_observation_space, vector_env.single_action_space
        )
        self._actions: np.ndarray | None = None
        self._seed: int | None = None
        self._dict_obs = isinstance(vector_env.single_observation_space, gym.spaces.Dict)

    @classmethod
    def make(cls, env_id: str, num_envs: int, **env_kwargs: Any) -> ArmSB3VecEnv:
        vector_env = gym.make_vec(
            env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **env_kwargs
        )
        return cls(cast(ArmVectorEnv, vector_env))  # (__init__ checks it)

    # --------------------------------------------------------------- VecEnv API
    def reset(self) -> VecEnvObs:
        obs, _ = self.vector_env.reset(seed=self._seed)
        self._seed = None  # SB3 seeds once; later resets continue each sub-env's generator
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, terminated, truncated, info = self.vector_env.step(self._actions)
        dones = terminated | truncated
        infos = self._split_info(info)
        if dones.any():
            for i in np.flatnonzero(dones):
                infos[i]["terminal_observation"] = self._row(obs, i)
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            fresh, _ = self.vector_env.reset(options={"reset_mask": dones})
            if self._dict_obs:
                for key in obs:
                    obs[key][dones] = fresh[key][dones]
            else:
                obs[dones] = fresh[dones]
        return obs, rewards.astype(np.float32), dones, infos

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def close(self) -> None:
        self.vector_env.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.vector_env.envs[i], attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        for i in self._get_indices(indices):
            setattr(self.vector_env.envs[i], attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
    ) -> list[Any]:
        return [
            getattr(self.vector_env.envs[i], method_name)(*method_args, **method_kwargs)
            for i in self._get_indices(indices)
        ]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return list(self.vector_env.render() or [None] * self.num_envs)

    # --------------------------------------------------------------- helpers
    def _row(self, obs: Any, i: int | np.integer) -> Any:
        if self._dict_obs:
            return {key: value[i].copy() for key, value in obs.items()}
        return obs[i].copy()

    def _split_info(self, info: dict[str, Any]) -> list[dict[str, Any]]:
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for key, values in info.items():
            if key.startswith("_"):
                continue
            mask = info.get(f"_{key}", np.ones(self.num_envs, dtype=bool))
            for i in np.flatnonzero(mask):
                value = values[i]
                infos[i][key] = value.item() if isinstance(value, np.generic) else value
        return infos
