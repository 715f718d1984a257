"""A native vector env: N arms stepped in one process, their physics in one MuJoCo call.

`gym.make_vec("ArmReach-v0", num_envs=N, vectorization_mode="vector_entry_point")` builds an
`ArmVectorEnv`. Each sub-env is a full `ArmEnv` (its own model and MjData, its own random
generator), so sub-env i reset with seed s + i plays exactly the episode a single env reset with
seed s + i plays, bit for bit, with every physics substep judged as a single env judges it (the
limit report, impedance's substep contact forces).

Between steps the arms' physics states live in the rows of one `mujoco.batch.Batch`
(`arm_envs.physics.StepPhysics`, resident). A step of the arms that step (the others are
autoreset):

1. the actions are checked for the whole batch at once (as a single env checks one), and the
   controls written into the rows: computed for all arms at once for the stateless control
   modes (torque, joint_position), by each arm's control mode for ee_delta; a task's external
   forces (impedance's pulses) by each arm's task (`Task.before_step`);
2. one `Batch.rollout` steps them all frame_skip substeps on `num_threads` threads (the calling
   thread included), recording every substep, and `Batch.forward` computes their final states'
   kinematics (and actuation, where the task reads joint torques);
3. `arm_envs.env.score_arms`, the single env's scoring path, takes the final states from the
   batch's outputs, evaluates the task over all rows at once and judges every substep against
   each arm's limits.

The sub-envs' tasks keep their episodes in rows of arrays the vector env shares
(`ArmEnv.share_rows`), so one evaluation scores every arm; the info comes out in columns
(`arm_envs.infos`). The states are bit for bit those of single envs (see `arm_envs.physics`).
The tasks share one configuration, that of the vector env's kwargs: the task of sub-env 0
scores every arm (per arm, only the episode's rows and `follows_time_limit` differ).

Sub-envs between steps: `envs`, `call`, `get_attr`, `set_attr`, `render`, and anything that
reads a sub-env's `data` or calls its `step`, `reset`, `get_state`, `set_state` or `render`
(also through a reference kept from before), first bring every sub-env's data up to date
from the batch (its last state and what mj_step1 and the actuation compute there); the next
step takes the states and inputs back from the data, so `set_state`, writes to their data and
changes of their models act as on a single env, from the next step's first substep.

An ArmVectorEnv cannot be pickled or copied (its states live in the batch); its sub-envs can.

Autoreset follows Gymnasium's default NEXT_STEP mode: after a sub-env terminates or truncates,
the next `step` resets it (its action is ignored) and returns the first observation of the new
episode with reward 0 and terminated = truncated = False.

The time limit is the registered `max_episode_steps`, applied per sub-env (truncated = True).
"""

from __future__ import annotations

import os
from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from mujoco import batch as mujoco_batch

from arm_envs import checks
from arm_envs.env import (
    ArmEnv,
    ArmImpedanceEnv,
    ArmReachEnv,
    ArmTrackEnv,
    diverging,
    row_info,
    row_observation,
    score_arms,
)
from arm_envs.infos import columns_info, merge_infos
from arm_envs.limits import ArmLimits
from arm_envs.numeric import clip
from arm_envs.physics import StepPhysics

#: The default physics threads: one per this many arms (at least one, at most one per CPU).
ARMS_PER_THREAD = 8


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

    # (no ClassVar: Gymnasium declares metadata an instance attribute, and __init__ sets it)
    metadata: dict[str, Any] = {  # noqa: RUF012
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
        num_envs = checks.integer("num_envs", num_envs, low=1, expected="a positive int")
        if num_threads is not None:
            checks.integer(
                "num_threads", num_threads, low=1, high=1024, expected="an int in [1, 1024] or None"
            )
        if max_episode_steps is not None:
            checks.integer("max_episode_steps", max_episode_steps, low=1, expected="a positive int")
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
        self._never_reset = np.ones(self.num_envs, dtype=bool)
        self._driving = False  # (while the vector env itself calls its sub-envs: `_looked_at`)
        self._all_envs = list(range(self.num_envs))
        self._dict_obs = isinstance(self.single_observation_space, gym.spaces.Dict)
        self._observations = self._empty_observations()

        if num_threads is None:
            # A second thread pays off from 16 arms on (2 threads of 8 arms each), on the
            # 2-core benchmark machine (benchmarks/bench_vector.py); ask for more with
            # num_threads.
            num_threads = max(1, min(os.cpu_count() or 1, self.num_envs // ARMS_PER_THREAD))
        self.num_threads = int(min(num_threads, self.num_envs))
        task = first.task
        self._task = task
        # Every sub-env's episode rows and measured state in rows of shared arrays.
        self._rows = task.rows.stacked(self.num_envs)
        self._measured = np.zeros((self.num_envs, first.measured.shape[1]))
        self._measured_time = np.zeros(self.num_envs)
        self._models = [env.model for env in self._envs]
        self._datas = [env.data for env in self._envs]
        for i, env in enumerate(self._envs):
            env.share_rows(self._rows, self._measured, self._measured_time, i, self._looked_at)
        self._physics = StepPhysics(
            self._models,
            first.frame_skip,
            record_sensors=task.reads_sensors,
            joint_torques=task.reads_joint_torque,
            num_threads=self.num_threads,
        )
        self._limits = ArmLimits.stack([env.limits for env in self._envs])
        self._handed_over = False  # see `_hand_over`
        # The arms' states live in the batch's rows between steps (`StepPhysics.load`); the
        # inputs are written there, the final states read from there.
        self._layout = first.layout
        self._site = first.arm.site_id
        self._control = first.control  # (every sub-env's has the same configuration)
        batch = self._physics.batch
        self._ctrl = batch.bind("ctrl")
        self._xfrc = batch.bind("xfrc_applied")
        self._outputs = self._physics.final_outputs()

    # ------------------------------------------------------------------ API
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset every sub-env (or those of `options["reset_mask"]`, a bool array of
        `num_envs`); an int seed s seeds sub-env i with s + i (as SyncVectorEnv), a list seeds
        each."""
        seeds = self._checked_seeds(seed)
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"options must be a dict or None, got {type(options).__name__}")
        mask = None if options is None else options.get("reset_mask")
        if options is not None and mask is not None:
            options = {k: v for k, v in options.items() if k != "reset_mask"} or None
            mask = np.asarray(mask)
            if mask.dtype != bool or mask.shape != (self.num_envs,):
                raise ValueError(
                    f"options['reset_mask'] must be a bool array of shape ({self.num_envs},), "
                    f"got {mask.dtype} of shape {mask.shape}"
                )
        infos: list[tuple[int, dict[str, Any]]] = []
        self._driving = True
        try:
            for i, env in enumerate(self._envs):
                if mask is not None and not mask[i]:
                    continue
                obs, info = env.reset(seed=seeds[i], options=options)
                self._physics.load(i, env.model, self._datas[i])
                self._started(i, obs)
                infos.append((i, info))
        finally:
            self._driving = False
        return self._copy_observations(), merge_infos(infos, self.num_envs)

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if self._never_reset.any():
            never = np.flatnonzero(self._never_reset).tolist()
            raise gym.error.ResetNeeded(
                f"call reset() before step(): sub-env(s) {never} were never reset"
            )
        actions = self._validate(actions)
        if self._handed_over:
            self._take_back()
        self._driving = True
        try:
            return self._step(actions)
        finally:
            self._driving = False

    def _step(
        self, actions: np.ndarray
    ) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        resets: list[tuple[int, dict[str, Any]]] = []
        stepping = self._all_envs  # the usual step: every arm steps (never mutated)
        if self._needs_reset.any():
            stepping = []
            for i, env in enumerate(self._envs):
                if self._needs_reset[i]:
                    obs, info = env.reset()
                    self._physics.load(i, env.model, self._datas[i])
                    self._started(i, obs)
                    resets.append((i, info))
                else:
                    stepping.append(i)
        info = {}
        if stepping:
            info = self._step_arms(stepping, actions, rewards, terminated, truncated, resets)
        elif resets:
            info = merge_infos(resets, self.num_envs)
        if self.max_episode_steps is not None:
            truncated |= self._elapsed >= self.max_episode_steps
        self._needs_reset = terminated | truncated
        return self._copy_observations(), rewards, terminated, truncated, info

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode='rgb_array'")
            return None
        self._hand_over()  # (the frames draw the sub-envs' data)
        return cast("tuple[np.ndarray, ...]", tuple(env.render() for env in self._envs))

    def close_extras(self, **kwargs: Any) -> None:
        for env in self._envs:
            env.close()

    @property
    def physics(self) -> mujoco_batch.Batch:
        """The `mujoco.batch.Batch` that steps the arms (simulation i: sub-env i's arm)."""
        return self._physics.batch

    @property
    def recorded(self) -> tuple[int | str, ...]:
        """What `physics` records after every substep (`Batch.rollout`'s record items)."""
        return self._physics.recorded

    @property
    def envs(self) -> list[ArmEnv]:
        """The sub-envs themselves (handed over: see `_hand_over`)."""
        self._hand_over()
        return self._envs

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Call a method (or read an attribute) of every sub-env. `call("reset", ...)` starts
        each sub-env's episode anew for the vector env too (its time limit, its observation)."""
        self._hand_over()
        results = []
        for i, env in enumerate(self._envs):
            attribute = getattr(env, name)
            result = attribute(*args, **kwargs) if callable(attribute) else attribute
            if name == "reset":
                self._started(i, result[0])
            results.append(result)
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
    def _step_arms(
        self,
        stepping: list[int],
        actions: np.ndarray,
        rewards: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        resets: list[tuple[int, dict[str, Any]]],
    ) -> dict[str, Any]:
        """Step the arms in `stepping` (sorted sub-env indices; the others were just reset, with
        the infos `resets`): their controls and inputs, one batched physics call, one scoring
        call. Writes their observations, rewards and episode ends; returns the step's info."""
        envs = self._envs
        every = stepping is self._all_envs
        at = slice(None) if every else stepping
        self._write_inputs(stepping, at, actions)
        models, datas = self._models, self._datas
        if not every:
            models, datas = [models[i] for i in stepping], [datas[i] for i in stepping]
        records, fell_back = self._physics.step_resident(None if every else stepping, models, datas)
        out, layout = self._outputs, self._layout
        fresh = np.empty((len(stepping), self._measured.shape[1]))
        fresh[:, : layout.nq] = out["qpos"][at]
        fresh[:, layout.nq : layout.nq + layout.nv] = out["qvel"][at]
        fresh[:, layout.ee_pos] = out["site_xpos"][at, self._site]
        fresh[:, layout.ee_rot] = out["site_xmat"][at, self._site]
        if self._task.reads_joint_torque:
            fresh[:, layout.joint_torque] = out["qfrc_actuator"][at]
        times = out["time"][at].copy()
        warned = None
        if fell_back:  # (only an arm that stepped on its own data can have warned)
            warned = np.zeros(len(stepping), dtype=bool)
            for row in fell_back:
                warned[row] = diverging(datas[row])
        if every:
            rows, measured, measured_time = self._rows, self._measured, self._measured_time
            limits, stepped_actions = self._limits, actions
        else:
            rows = self._rows.take(stepping)
            measured, measured_time = self._measured[stepping], self._measured_time[stepping]
            limits, stepped_actions = self._limits.rows(stepping), actions[stepping]
        scored = score_arms(
            self._task,
            rows,
            stepped_actions,
            records,
            limits,
            fresh,
            times,
            warned,
            measured,
            measured_time,
            layout,
        )
        if not every:
            self._rows.put(stepping, rows)
            self._measured[stepping], self._measured_time[stepping] = measured, measured_time
        evaluation, verdicts = scored.evaluation, scored.verdicts
        # Where an arm diverged, its last observation (still in the batch) stands in.
        diverged = {stepping[row]: row for row in scored.diverged}
        last = {i: _copied(row_observation(self._observations, i)) for i in diverged}
        self._write(at, evaluation.observation)
        for i in stepping:
            if envs[i].noisy_observations and i not in diverged:
                envs[i].observe_noisily(row_observation(self._observations, i))
        rewards[at] = evaluation.reward
        terminated[at] = evaluation.terminated
        truncated[at] = evaluation.truncated
        self._elapsed[at] += 1
        stops: dict[int, str] = {}
        if self.safety_stop_arms:
            for row, i in enumerate(stepping):
                if envs[i].safety_stop and i not in diverged:
                    violation = verdicts.violation(row, float(times[row]))
                    if violation is not None:
                        stops[i] = violation
                        terminated[i] = True
        columns = {**evaluation.info, **verdicts.columns()}
        if every and not diverged and not stops:  # the usual step: one column per key
            return columns_info(columns, self.num_envs)
        infos = list(resets)
        for row, i in enumerate(stepping):
            if i in diverged:
                obs, rewards[i], terminated[i], truncated[i], arm_info = envs[i].diverged_outcome(
                    last[i]
                )
                self._write(i, obs)
            else:
                arm_info = row_info(columns, row)
                if i in stops:
                    arm_info["safety_stop"] = stops[i]
            infos.append((i, arm_info))
        return merge_infos(infos, self.num_envs)

    def _write_inputs(self, stepping: list[int], at: Any, actions: np.ndarray) -> None:
        """The stepping arms' controls and task inputs, into their batch rows: computed for
        all at once where the control mode is stateless, else by each arm's env on its data."""
        envs, nq = self._envs, self._layout.nq
        if self._control.stateless:
            # (stateless: torque or joint_position control, which have controls())
            self._ctrl[at] = self._control.controls(actions[at])  # type: ignore[union-attr]
        else:
            for i in stepping:
                env = envs[i]
                env.control.apply(actions[i], self._measured[i, :nq])
                self._ctrl[i] = self._datas[i].ctrl
        if self._task.applies_forces:
            for i in stepping:
                env = envs[i]
                data = self._datas[i]
                env.task.before_step(data, float(self._measured_time[i]))
                self._xfrc[i] = data.xfrc_applied

    @property
    def safety_stop_arms(self) -> bool:
        """Whether any sub-env stops at a limit violation (`ArmEnv.safety_stop`)."""
        return any(env.safety_stop for env in self._envs)

    def _hand_over(self) -> None:
        """The sub-envs go out of the vector env's hands until the next step, where anything
        may be done to them: take them back then (`_take_back`). Each gets its last observation
        (what its `get_state` saves), which the vector env keeps between hand-overs."""
        if self._handed_over:
            return
        self._handed_over = True
        for i, env in enumerate(self._envs):
            self._physics.unload(i, env.model, self._datas[i])
            env.last_observation = _copied(row_observation(self._observations, i))

    def _take_back(self) -> None:
        """At the first step after a hand-over: the batch runs each arm on its model again (as
        `mujoco.batch.Batch.set_models` asks after an edit) and the arms' limits are read
        again, and each arm's state and inputs are taken from its data again (where they may
        have been changed)."""
        self._handed_over = False
        self._models = [env.model for env in self._envs]
        self._physics.set_models(self._models)
        self._limits = ArmLimits.stack([env.limits for env in self._envs])
        for i, env in enumerate(self._envs):
            self._physics.load(i, env.model, self._datas[i])

    # -------------------------------------------------------------- helpers
    def _started(self, i: int, obs: Any) -> None:
        """Sub-env i has just been reset to `obs`."""
        self._write(i, obs)
        self._elapsed[i] = 0
        self._needs_reset[i] = False
        self._never_reset[i] = False

    def _checked_seeds(self, seed: Any) -> list[int | None]:
        """One seed (or None) per sub-env from `reset`'s `seed`, or a clear error."""
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
            return [int(seed) + i for i in range(self.num_envs)]
        if not isinstance(seed, (list, tuple)):
            raise TypeError(
                f"seed must be an int, a list of {self.num_envs} ints (or None) or None, got "
                f"{type(seed).__name__}"
            )
        if len(seed) != self.num_envs:
            raise ValueError(f"seed must be an int or {self.num_envs} seeds, got {len(seed)}")
        return [
            None
            if value is None
            else checks.integer(f"seed[{i}]", value, low=0, expected="a non-negative int")
            for i, value in enumerate(seed)
        ]

    def _looked_at(self) -> None:
        """A sub-env's data is being read or written from outside: hand the sub-envs over
        (their data brought up to date from the batch, taken back at the next step), unless the
        vector env itself is driving them."""
        if not self._driving:
            self._hand_over()

    def __getstate__(self) -> dict[str, Any]:
        raise TypeError(
            "an ArmVectorEnv cannot be pickled or copied (its arms' states live in a "
            "mujoco.batch.Batch); copy its sub-envs (`envs`) or make a new one"
        )

    def _validate(self, actions: Any) -> np.ndarray:
        """The (num_envs, ...) float64 actions, clipped as every single env clips them, or the
        error a single env gives for the same input (named for the batch)."""
        if type(actions) is np.ndarray and actions.dtype.kind in "fiu":
            given = actions  # (what agents send)
        else:  # the checks the single env makes: no strings, bools, objects, ragged lists
            given = checks.real_array(
                "actions",
                actions,
                dtype=None,
                finite=False,
                expected=f"real numbers with shape {self._action_shape}",
            )
        array = np.array(given, dtype=np.float64)  # a copy, clipped in place below
        if array.shape != self._action_shape:
            raise ValueError(f"actions must have shape {self._action_shape}, got {array.shape}")
        if not np.isfinite(array).all():
            bad = np.flatnonzero(~np.isfinite(array).reshape(self.num_envs, -1).all(axis=1))
            raise ValueError(f"actions must be finite; rows {bad.tolist()} are not")
        return clip(array, -1.0, 1.0, out=array)

    def _empty_observations(self) -> Any:
        space: Any = self.single_observation_space  # a Box, or (dict observations) a Dict of Boxes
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


def _copied(observation: Any) -> Any:
    if isinstance(observation, dict):
        return {key: value.copy() for key, value in observation.items()}
    return observation.copy()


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
