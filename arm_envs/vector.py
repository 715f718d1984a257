"""A native vector env: N arms stepped in one process, batched observations and infos.

`gym.make_vec("ArmReach-v0", num_envs=N, vectorization_mode="vector_entry_point")` builds an
`ArmVectorEnv`. Each sub-env is a full `ArmEnv` (its own model and MjData, its own random
generator) stepped through its own `step`, so sub-env i reset with seed s + i plays exactly the
episode a single env reset with seed s + i plays, bit for bit, with every physics substep judged
as a single env judges it (the limit monitor, impedance's substep contact forces). What the
vector env saves is everything around the envs: one validation of the (N, ...) action batch, no
wrapper stack, no inter-process round trips, observations written into preallocated batch
arrays, infos batched key by key.

The physics runs arm by arm on the calling thread. (MuJoCo's `mujoco.batch.Batch` can step all
arms in one call and record every substep's fields with `Batch.rollout(record=...)`, which is
what a batched physics path would need to judge the substeps as the single env does.)

Sub-envs between steps: `envs`, `call`, `get_attr` and `set_attr` reach the sub-envs
themselves; `set_state` or a change of a sub-env's model made through them acts as it acts on a
single env.

Autoreset follows Gymnasium's default NEXT_STEP mode: after a sub-env terminates or truncates,
the next `step` resets it (its action is ignored) and returns the first observation of the new
episode with reward 0 and terminated = truncated = False.

The time limit is the registered `max_episode_steps`, applied per sub-env (truncated = True).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from arm_envs.env import ArmEnv, ArmImpedanceEnv, ArmReachEnv, ArmTrackEnv
from arm_envs.numeric import clip


class ArmVectorEnv(VectorEnv):
    """`num_envs` copies of one `ArmEnv` class, stepped in one process.

    Args:
        env_class: the `ArmEnv` subclass (the registered ids pass theirs).
        num_envs: how many arms.
        max_episode_steps: the per-sub-env time limit (truncated = True), or None.
        **env_kwargs: passed to every sub-env.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": ["rgb_array"],
    }

    def __init__(
        self,
        env_class: type[ArmEnv],
        num_envs: int,
        max_episode_steps: int | None = None,
        **env_kwargs: Any,
    ) -> None:
        if not (isinstance(num_envs, (int, np.integer)) and num_envs >= 1):
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        if max_episode_steps is not None and not (
            isinstance(max_episode_steps, (int, np.integer)) and max_episode_steps >= 1
        ):
            raise ValueError(f"max_episode_steps must be a positive int, got {max_episode_steps!r}")
        render_mode = env_kwargs.get("render_mode")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(
                f"ArmVectorEnv renders 'rgb_array' only, got render_mode={render_mode!r}"
            )
        self._envs: list[ArmEnv] = [env_class(**env_kwargs) for _ in range(int(num_envs))]
        first = self._envs[0]
        self.num_envs = int(num_envs)
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {**self.metadata, "render_fps": first.metadata["render_fps"]}
        self._action_shape = (self.num_envs, *self.single_action_space.shape)
        self._elapsed = np.zeros(self.num_envs, dtype=np.int64)
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)
        self._dict_obs = isinstance(self.single_observation_space, gym.spaces.Dict)
        self._observations = self._empty_observations()

    # ------------------------------------------------------------------ API
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset every sub-env; an int seed s seeds sub-env i with s + i (as SyncVectorEnv)."""
        if seed is None or isinstance(seed, (int, np.integer)):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or {self.num_envs} seeds, got {len(seeds)}")
        mask = None if options is None else options.get("reset_mask")
        if mask is not None:
            options = {k: v for k, v in options.items() if k != "reset_mask"} or None
            mask = np.asarray(mask, dtype=bool)
            if mask.shape != (self.num_envs,):
                raise ValueError(f"options['reset_mask'] must have shape ({self.num_envs},)")
        infos: list[tuple[int, dict[str, Any]]] = []
        for i, env in enumerate(self._envs):
            if mask is not None and not mask[i]:
                continue
            obs, info = env.reset(seed=seeds[i], options=options)
            self._started(i, obs)
            infos.append((i, info))
        return self._copy_observations(), self._batch_infos(infos)

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        actions = self._validate(actions)
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        infos: list[tuple[int, dict[str, Any]]] = []
        for i, env in enumerate(self._envs):
            if self._needs_reset[i]:
                obs, info = env.reset()
                self._started(i, obs)
            else:
                obs, rewards[i], terminated[i], truncated[i], info = env.step(actions[i])
                self._elapsed[i] += 1
                self._write(i, obs)
            infos.append((i, info))
        if self.max_episode_steps is not None:
            truncated |= self._elapsed >= self.max_episode_steps
        self._needs_reset = terminated | truncated
        return self._copy_observations(), rewards, terminated, truncated, self._batch_infos(infos)

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode='rgb_array'")
            return None
        return tuple(env.render() for env in self._envs)

    def close_extras(self, **kwargs: Any) -> None:
        for env in self._envs:
            env.close()

    @property
    def envs(self) -> list[ArmEnv]:
        """The sub-envs themselves."""
        return self._envs

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Call a method (or read an attribute) of every sub-env."""
        results = []
        for env in self._envs:
            attribute = getattr(env, name)
            results.append(attribute(*args, **kwargs) if callable(attribute) else attribute)
        return tuple(results)

    def get_attr(self, name: str) -> tuple[Any, ...]:
        return tuple(getattr(env, name) for env in self._envs)

    def set_attr(self, name: str, values: Any) -> None:
        """Set attribute `name` of every sub-env: to values[i] for a list or tuple of
        `num_envs` values, else to `values` for all."""
        if isinstance(values, (list, tuple)):
            if len(values) != self.num_envs:
                raise ValueError(
                    f"values must be one value or {self.num_envs} values, got {len(values)}"
                )
        else:
            values = [values] * self.num_envs
        for env, value in zip(self._envs, values, strict=True):
            setattr(env, name, value)

    # -------------------------------------------------------------- helpers
    def _started(self, i: int, obs: Any) -> None:
        """Sub-env i has just been reset to `obs`."""
        self._write(i, obs)
        self._elapsed[i] = 0
        self._needs_reset[i] = False

    def _validate(self, actions: Any) -> np.ndarray:
        """The (num_envs, ...) float64 actions, clipped as every single env clips them, or the
        error a single env gives for the same input (named for the batch)."""
        array = np.asarray(actions) if not isinstance(actions, np.ndarray) else actions
        if array.dtype.kind not in "fiu":
            raise TypeError(
                f"actions must be real numbers with shape {self._action_shape}, got dtype "
                f"{array.dtype}"
            )
        array = np.array(array, dtype=np.float64)  # a copy, clipped in place below
        if array.shape != self._action_shape:
            raise ValueError(f"actions must have shape {self._action_shape}, got {array.shape}")
        if not np.isfinite(array).all():
            bad = np.flatnonzero(~np.isfinite(array).reshape(self.num_envs, -1).all(axis=1))
            raise ValueError(f"actions must be finite; rows {bad.tolist()} are not")
        return clip(array, -1.0, 1.0, out=array)

    def _batch_infos(self, infos: Sequence[tuple[int, dict[str, Any]]]) -> dict[str, Any]:
        """Gymnasium's vector info layout (`info[key]` an array over envs, `info["_key"]` the
        mask of envs that reported it). Numbers (and numpy bools) take the type of the first
        value; anything else (strings, arrays) goes through `VectorEnv._add_info`."""
        batched: dict[str, Any] = {}
        for key in dict.fromkeys(key for _, info in infos for key in info):
            rows = [(i, info[key]) for i, info in infos if key in info]
            kind = type(rows[0][1])
            if not _is_number(kind):
                for i, value in rows:
                    batched = self._add_info(batched, {key: value}, i)
                continue
            values = np.zeros(self.num_envs, dtype=kind)
            mask = np.zeros(self.num_envs, dtype=bool)
            indices = [i for i, _ in rows]
            values[indices] = [value for _, value in rows]
            mask[indices] = True
            batched[key], batched[f"_{key}"] = values, mask
        return batched

    def _empty_observations(self) -> Any:
        space = self.single_observation_space
        if self._dict_obs:
            return {
                key: np.zeros((self.num_envs, *sub.shape), dtype=sub.dtype)
                for key, sub in space.spaces.items()
            }
        return np.zeros((self.num_envs, *space.shape), dtype=space.dtype)

    def _write(self, i: Any, obs: Any) -> None:
        """Sub-env(s) i's observation(s) into the batch (i: an index, index list or slice)."""
        if self._dict_obs:
            for key, value in obs.items():
                self._observations[key][i] = value
        else:
            self._observations[i] = obs

    def _copy_observations(self) -> Any:
        # Fresh arrays every call: users keep what they are given.
        if self._dict_obs:
            return {key: value.copy() for key, value in self._observations.items()}
        return self._observations.copy()


def _is_number(kind: type) -> bool:
    """Whether info values of this type batch into a plain array of it: numbers, as
    `VectorEnv._add_info` does, and numpy bools too (which it would put in an object array)."""
    return kind in (int, float, bool) or issubclass(kind, np.number | np.bool_)


def _entry(env_class: type[ArmEnv]):
    def make(
        num_envs: int = 1, max_episode_steps: int | None = None, **kwargs: Any
    ) -> ArmVectorEnv:
        return ArmVectorEnv(
            env_class, num_envs=num_envs, max_episode_steps=max_episode_steps, **kwargs
        )

    make.__name__ = f"make_{env_class.__name__}_vector"
    make.__doc__ = f"The vector entry point of {env_class.__name__}."
    return make


make_reach_vector = _entry(ArmReachEnv)
make_track_vector = _entry(ArmTrackEnv)
make_impedance_vector = _entry(ArmImpedanceEnv)
