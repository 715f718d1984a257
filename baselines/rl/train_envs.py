"""The vectorised envs a training run learns and is evaluated on.

`build_vec_env` makes `n_envs` monitored copies of a config's env (gym.make plus the config's
wrappers; the Monitor records `is_success`, which the learning curve reads); `check_goal_env`
refuses HER on an env without goals before any file is written.

SubprocVecEnv's workers ignore Ctrl-C: a terminal sends SIGINT to the whole process group, and
a worker that took it would end its loop (SB3's `_worker` breaks on KeyboardInterrupt), or die
starting up, so the parent's next step or close meets a reset pipe (ConnectionResetError)
instead of saving its checkpoint. Only the training process handles the interrupt
(`callbacks.DeferredInterrupt`). The workers are started with SIGINT blocked, which they keep
from their first instruction on (the "spawn" start method: exec keeps the signal mask; SB3's
default, "forkserver", forks them from a server whose mask is clear, and they would die to a
Ctrl-C while importing), and ignore it once their env factory runs.
"""

from __future__ import annotations

import signal
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from multiprocessing import resource_tracker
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
#: how SubprocVecEnv's workers start: with the parent's signal mask (see the module notes)
SUBPROCESS_START = "spawn"


def make_env_factory(
    env_id: str,
    wrapper: Callable[[gym.Env], gym.Env] | None = None,
    ignore_interrupts: bool = False,
) -> Callable[..., gym.Env]:
    """A picklable-enough env constructor: gym.make plus the config's env_wrapper (the zoo's
    `get_wrapper_class` callable, which applies every wrapper the entry names).

    `ignore_interrupts`: the process that calls it ignores SIGINT from then on (for a
    SubprocVecEnv worker, which calls it once, before its command loop; see the module notes).
    """
    spec = gym.spec(env_id)

    def make(**kwargs: Any) -> gym.Env:
        if ignore_interrupts:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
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
    subprocesses = vec_env == "subproc"
    with _interrupts_held(subprocesses):
        return make_vec_env(
            make_env_factory(config.env_id, config.env_wrapper, ignore_interrupts=subprocesses),
            n_envs=n_envs,
            seed=seed,
            env_kwargs=env_kwargs,
            # (dummy or subproc: native returned above)
            vec_env_cls=cast("type[DummyVecEnv] | type[SubprocVecEnv]", VEC_ENVS[vec_env]),
            vec_env_kwargs={"start_method": SUBPROCESS_START} if subprocesses else None,
            monitor_kwargs={"info_keywords": ("is_success",)},
        )


@contextmanager
def _interrupts_held(hold: bool) -> Iterator[None]:
    """SIGINT blocked in this thread while the block runs (where `hold`), then delivered.

    Processes started meanwhile inherit the blocked signal (fork and exec keep the signal mask),
    which covers a worker from its start until its env factory ignores SIGINT; this process
    receives a Ctrl-C pressed meanwhile once the block ends.
    """
    if not hold or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    # Started first: starting multiprocessing's resource tracker (which every spawn needs)
    # unblocks SIGINT in the thread that starts it, so the workers would get a clear mask.
    resource_tracker.ensure_running()
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


__all__ = [
    "GOAL_KEYS",
    "SUBPROCESS_START",
    "VEC_ENVS",
    "build_vec_env",
    "check_goal_env",
    "make_env_factory",
]
