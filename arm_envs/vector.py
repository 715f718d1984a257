"""A native vector env: N arms stepped in one process, their physics in one MuJoCo call.

`gym.make_vec("ArmReach-v0", num_envs=N, vectorization_mode="vector_entry_point")` builds an
`ArmVectorEnv`. Each sub-env is a full `ArmEnv` (its own model and MjData, its own random
generator), so sub-env i reset with seed s + i plays exactly the episode a single env reset with
seed s + i plays, bit for bit, with every physics substep judged as a single env judges it (the
limit report, impedance's substep contact forces).

A step of the arms that step (the others are autoreset):

1. each arm's env does its own work before the physics (`ArmEnv.begin_step`: the action's
   checks, the controls, the task's inputs), and the arm's physics state and inputs are read
   from its data into its row of a `mujoco.batch.Batch` (each arm on its own model);
2. one `Batch.rollout` steps them all frame_skip substeps, on `num_threads` threads that include
   the calling thread, recording after every substep the physics state, the actuator forces
   and, where the task reads sensors, the sensor readings;
3. every arm's substeps are judged against its limits at once (`arm_envs.limits.judge`, the
   function a single env's own records end in);
4. each arm's data takes its final state with what the env's own step computes there
   (`ArmEnv.adopt_state`: mj_step1 and the task's `measure_reads`), and its env scores the
   step from its records (`ArmEnv.end_step`).

The batch steps each arm from the state and inputs its data holds, with plain `mj_step`s, and
the env's model starts the constraint solver cold (warm start is off): the states are bit for
bit those of the env's own physics. A simulation whose MuJoCo warning counters rise in the
rollout (a diverging arm, which MuJoCo resets mid-step; or any other warning) stops stepping
there, and one in which MuJoCo raises an error keeps its state; such an arm steps again on its
own data (`ArmEnv.step_physics`), which still holds its state before the step, so that its env
sees MuJoCo's warning (or error) as a single env does. That covers an episode's first step too,
whose clock alone would not show a reset in its first substep.

Sub-envs between steps: `envs`, `call`, `get_attr` and `set_attr` reach the sub-envs
themselves, whose data always hold their last state (and what mj_step1 computes there).
`set_state`, writes to their data, and changes of their model made through them act as on a
single env; a model change acts from the next step's first substep (as after
`ArmEnv.model_changed`).

Autoreset follows Gymnasium's default NEXT_STEP mode: after a sub-env terminates or truncates,
the next `step` resets it (its action is ignored) and returns the first observation of the new
episode with reward 0 and terminated = truncated = False.

The time limit is the registered `max_episode_steps`, applied per sub-env (truncated = True).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from mujoco import batch as mujoco_batch

from arm_envs.env import (
    ADOPTED_STATE,
    ArmEnv,
    ArmImpedanceEnv,
    ArmReachEnv,
    ArmTrackEnv,
    SubstepRecords,
)
from arm_envs.limits import RECORDED_STATE, ArmLimits, judge
from arm_envs.numeric import clip

#: The default physics threads: one per this many arms (at least one, at most one per CPU).
ARMS_PER_THREAD = 8
#: What the batch records after every substep: the physics state (`RECORDED_STATE`) and the
#: actuator forces, for the limits, and the sensor readings where the task reads them.
_SENSORS = "sensordata"


class ArmVectorEnv(VectorEnv):
    """`num_envs` copies of one `ArmEnv` class, stepped in one process.

    Args:
        env_class: the `ArmEnv` subclass (the registered ids pass theirs).
        num_envs: how many arms.
        max_episode_steps: the per-sub-env time limit (truncated = True), or None.
        num_threads: physics threads, the calling thread included (default: one per
            `ARMS_PER_THREAD` arms, at least one, at most the CPU count).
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
        num_threads: int | None = None,
        **env_kwargs: Any,
    ) -> None:
        if not (isinstance(num_envs, (int, np.integer)) and num_envs >= 1):
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        if num_threads is not None and (
            isinstance(num_threads, bool)
            or not isinstance(num_threads, (int, np.integer))
            or not 1 <= num_threads <= 1024
        ):
            raise ValueError(
                f"num_threads must be an int in [1, 1024] or None, got {num_threads!r}"
            )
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
        if max_episode_steps is not None:  # the limit decides, as under gym.make's TimeLimit
            for env in self._envs:
                env.follows_time_limit = True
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
        self._all_envs = list(range(self.num_envs))
        self._every = np.ones(self.num_envs, dtype=bool)  # an info mask, copied for each key
        self._dict_obs = isinstance(self.single_observation_space, gym.spaces.Dict)
        self._observations = self._empty_observations()

        if num_threads is None:
            # A second thread pays off from 16 arms on (2 threads of 8 arms each), on the
            # 2-core benchmark machine (benchmarks/bench_vector.py); ask for more with
            # num_threads.
            num_threads = max(1, min(os.cpu_count() or 1, self.num_envs // ARMS_PER_THREAD))
        self.num_threads = int(min(num_threads, self.num_envs))
        self._frame_skip = first.frame_skip
        self._models = [env.model for env in self._envs]
        self._physics = mujoco_batch.Batch(
            first.model, nsim=self.num_envs, nthread=self.num_threads
        )
        self._physics.set_models(self._models)
        # Row i of the batch's state is arm i's (mjSTATE_INTEGRATION, `ADOPTED_STATE`): read
        # from its data before every rollout, set back into it after.
        if self._physics.nstate != mujoco.mj_stateSize(first.model, ADOPTED_STATE):
            raise RuntimeError("mujoco.batch.Batch's rows are not mjSTATE_INTEGRATION vectors")
        self._rows = list(self._physics.state)
        self._warnings = self._physics.warning[:, :, 1]  # (nsim, mjNWARNING) warning counts
        model = first.model
        # The records' sizes per substep, by record item.
        self._record_sizes = {
            RECORDED_STATE: mujoco.mj_stateSize(model, RECORDED_STATE),
            "actuator_force": model.nu,
        }
        if first.reads_substep_sensors and model.nsensordata:
            self._record_sizes[_SENSORS] = model.nsensordata
        self._recorded = tuple(self._record_sizes)
        self._records: dict[int, dict[Any, np.ndarray]] = {}  # by the number of arms stepped
        self._limits = ArmLimits.stack([env.limits for env in self._envs])
        self._handed_over = False  # see `_hand_over`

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
        if self._handed_over:
            self._take_back()
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        infos: list[tuple[int, dict[str, Any]]] = []
        stepping = self._all_envs  # the usual step: every arm steps (never mutated)
        if self._needs_reset.any():
            stepping = []
            for i, env in enumerate(self._envs):
                if self._needs_reset[i]:
                    obs, info = env.reset()
                    self._started(i, obs)
                    infos.append((i, info))
                else:
                    stepping.append(i)
        if stepping:
            results = self._step_arms(stepping, actions)
            observations, step_rewards, step_terminated, step_truncated, step_infos = zip(
                *results, strict=True
            )
            for i, obs in zip(stepping, observations, strict=True):
                self._write(i, obs)
            rows = slice(None) if stepping is self._all_envs else stepping
            rewards[rows] = step_rewards
            terminated[rows] = step_terminated
            truncated[rows] = step_truncated
            self._elapsed[rows] += 1
            infos.extend(zip(stepping, step_infos, strict=True))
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
    def physics(self) -> mujoco_batch.Batch:
        """The `mujoco.batch.Batch` that steps the arms (simulation i: sub-env i's arm)."""
        return self._physics

    @property
    def recorded(self) -> tuple[Any, ...]:
        """What `physics` records after every substep (`Batch.rollout`'s record items)."""
        return self._recorded

    @property
    def envs(self) -> list[ArmEnv]:
        """The sub-envs themselves (handed over: see `_hand_over`)."""
        self._hand_over()
        return self._envs

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Call a method (or read an attribute) of every sub-env."""
        self._hand_over()
        results = []
        for env in self._envs:
            attribute = getattr(env, name)
            results.append(attribute(*args, **kwargs) if callable(attribute) else attribute)
        return tuple(results)

    def get_attr(self, name: str) -> tuple[Any, ...]:
        self._hand_over()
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
        self._hand_over()
        for env, value in zip(self._envs, values, strict=True):
            setattr(env, name, value)

    # -------------------------------------------------------------- physics
    def _step_arms(self, stepping: list[int], actions: np.ndarray) -> list[Any]:
        """Step the arms in `stepping` (sorted sub-env indices): their envs' work before the
        physics, one batched physics call, their envs' scoring; returns their step outcomes."""
        envs, rows = self._envs, self._rows
        applied = []
        for i in stepping:
            env = envs[i]
            applied.append(env.begin_step(actions[i]))
            mujoco.mj_getState(env.model, env.data, rows[i], ADOPTED_STATE)
        records, again = self._rollout(stepping)
        states, forces = records[RECORDED_STATE], records["actuator_force"]
        sensors = records.get(_SENSORS, states[:, :, :0])  # (none read: empty rows)
        limits = self._limits if stepping is self._all_envs else self._limits.rows(stepping)
        verdicts = judge(states, forces, limits)
        outcomes = []
        for row, i in enumerate(stepping):
            env = envs[i]
            if again[row]:  # its env's own physics, on its data (see the module's docs)
                env.step_physics()
                outcomes.append(env.end_step(applied[row]))
            else:
                env.adopt_state(rows[i])
                outcomes.append(
                    env.end_step(applied[row], SubstepRecords(verdicts, row, sensors[row]))
                )
        return outcomes

    def _rollout(self, stepping: list[int]) -> tuple[dict[Any, np.ndarray], list[bool]]:
        """The arms in `stepping` through one env step of physics in the batch, from their rows.
        Returns the records (each (len(stepping), frame_skip, ...)) and, per arm, whether it
        must step again on its own data (its simulation's warning counters rose, or MuJoCo
        raised an error in it)."""
        count = len(stepping)
        records = self._records.get(count)
        if records is None:  # the arrays to record into, made once per count of arms
            records = {
                item: np.zeros((count, self._frame_skip, size))
                for item, size in self._record_sizes.items()
            }
            self._records[count] = records
        ids = None if stepping is self._all_envs else np.array(stepping, dtype=np.int32)
        self._warnings[...] = 0
        failed: Sequence[int] = ()
        try:
            self._physics.rollout(self._frame_skip, record=self._recorded, ids=ids, out=records)
        except mujoco_batch.SimulationError as error:  # the others ran to completion
            failed = error.ids.tolist()
        warned = self._warnings.any(axis=1)
        again = (warned if ids is None else warned[ids]).tolist()
        for i in failed:
            again[stepping.index(i)] = True
        return records, again

    def _hand_over(self) -> None:
        """The sub-envs go out of the vector env's hands until the next step, where anything
        may be done to them: take them back then (`_take_back`)."""
        self._handed_over = True

    def _take_back(self) -> None:
        """At the first step after a hand-over: the batch runs each arm on its model again (as
        `mujoco.batch.Batch.set_models` asks after an edit), the arms' limits are read again,
        and every env's next own physics step (one that steps again on its data) computes
        everything from the state, so that a model change acts from the first substep on
        every path."""
        self._handed_over = False
        self._models = [env.model for env in self._envs]
        self._physics.set_models(self._models)
        self._limits = ArmLimits.stack([env.limits for env in self._envs])
        for env in self._envs:
            env.model_changed()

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
        if self._same_keys_from_every_arm(infos):  # the usual step: one column per key
            keys = tuple(infos[0][1])
            columns = zip(*(info.values() for _, info in infos), strict=True)
            for key, column in zip(keys, columns, strict=True):
                first = column[0]
                kind = type(first)
                if _is_number(kind):
                    batched[key], batched[f"_{key}"] = np.array(column, kind), self._every.copy()
                elif kind is np.ndarray and all(
                    type(value) is np.ndarray
                    and value.shape == first.shape
                    and value.dtype == first.dtype
                    for value in column
                ):  # (impedance's substep forces): the rows `_add_info` would fill, at once
                    batched[key], batched[f"_{key}"] = np.stack(column), self._every.copy()
                else:
                    for i, value in enumerate(column):
                        batched = self._add_info(batched, {key: value}, i)
            return batched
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

    def _same_keys_from_every_arm(self, infos: Sequence[tuple[int, dict[str, Any]]]) -> bool:
        """Whether `infos` holds one info per arm, in the order of the arms, all with the same
        keys in the same order: then each key's values are one column, batched at once."""
        if len(infos) != self.num_envs or [i for i, _ in infos] != self._all_envs:
            return False
        keys = tuple(infos[0][1])
        return all(tuple(info) == keys for _, info in infos)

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
        num_envs: int = 1,
        max_episode_steps: int | None = None,
        num_threads: int | None = None,
        **kwargs: Any,
    ) -> ArmVectorEnv:
        return ArmVectorEnv(
            env_class,
            num_envs=num_envs,
            max_episode_steps=max_episode_steps,
            num_threads=num_threads,
            **kwargs,
        )

    make.__name__ = f"make_{env_class.__name__}_vector"
    make.__doc__ = f"The vector entry point of {env_class.__name__}."
    return make


make_reach_vector = _entry(ArmReachEnv)
make_track_vector = _entry(ArmTrackEnv)
make_impedance_vector = _entry(ArmImpedanceEnv)
