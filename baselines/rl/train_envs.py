"""The vectorised envs a training run learns and is evaluated on.

`build_vec_env` makes `n_envs` monitored copies of a config's env (gym.make plus the config's
wrappers; the Monitor records `is_success`, which the learning curve reads); `check_goal_env`
refuses HER on an env without goals before any file is written.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, cast

import gymnasium as gym
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecMonitor

import arm_envs  # noqa: F401  (registers the env ids)
from baselines.rl.vec_env import ArmSB3VecEnv
from baselines.rl.zoo_config import RunConfig

VEC_ENVS: dict[str, type[VecEnv]] = {
    "dummy": DummyVecEnv,
    "subproc": SubprocVecEnv,
    "native": ArmSB3VecEnv,  # arm_envs' own vector env: all arms' physics in one batch
}
GOAL_KEYS = ("observation", "achieved_goal", "desired_goal")


def make_env_factory(
    env_id: str, wrapper: Callable[[gym.Env], gym.Env] | None = None
) -> Callable[..., gym.Env]:
    """A picklable-enough env constructor: gym.make plus the config's env_wrapper (the zoo's
    `get_wrapper_class` callable, which applies every wrapper the entry names)."""
    spec = gym.spec(env_id)

    def make(**kwargs: Any) -> gym.Env:
        env = spec.make(**kwargs)
        return env if wrapper is None else wrapper(env)

    return make


def check_goal_env(env: gym.Env, env_id: str) -> None:
    """HER needs a goal-conditioned env: a Dict observation with goals, and compute_reward."""
    space = env.observation_space
    if not (isinstance(space, gym.spaces.Dict) and all(key in space.spaces for key in GOAL_KEYS)):
        raise ValueError(
            f"SAC+HER (replay_buffer_class: HerReplayBuffer) needs a goal-conditioned env with a "
            f"Dict observation {list(GOAL_KEYS)}; {env_id} observes {space}. Use PPO, or a config "
            f"entry without HerReplayBuffer"
        )
    if not callable(getattr(env.unwrapped, "compute_reward", None)):
        raise ValueError(
            f"SAC+HER needs {env_id} to define compute_reward(achieved, desired, info)"
        )


def build_vec_env(
    config: RunConfig,
    env_kwargs: dict[str, Any],
    n_envs: int,
    seed: int,
    vec_env: str = "native",
) -> VecEnv:
    """`n_envs` monitored copies of the env (success rate in the episode records): SB3's
    DummyVecEnv or SubprocVecEnv over single envs, or the native vector env (`native`, one
    process, the arms' physics batched; it takes no env wrappers)."""
    if vec_env == "native":
        if config.env_wrapper is not None:
            raise ValueError(
                f"the native vector env runs the registered env without wrappers; "
                f"{config.env_id}'s config has env_wrapper {config.raw.get('env_wrapper')!r}: "
                "use --vec-env dummy or subproc"
            )
        native = VecMonitor(
            ArmSB3VecEnv.make(config.env_id, n_envs, **env_kwargs), info_keywords=("is_success",)
        )
        native.seed(seed)
        return native
    return make_vec_env(
        make_env_factory(config.env_id, config.env_wrapper),
        n_envs=n_envs,
        seed=seed,
        env_kwargs=env_kwargs,
        # (dummy or subproc: native returned above)
        vec_env_cls=cast("type[DummyVecEnv] | type[SubprocVecEnv]", VEC_ENVS[vec_env]),
        monitor_kwargs={"info_keywords": ("is_success",)},
    )


__all__ = ["GOAL_KEYS", "VEC_ENVS", "build_vec_env", "check_goal_env", "make_env_factory"]
