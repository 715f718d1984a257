"""A native vector env: N arms stepped in one process, batched observations and rewards.

`gym.make_vec("ArmReach-v0", num_envs=N, vectorization_mode="vector_entry_point")` builds an
`ArmVectorEnv`. Each sub-env is a full `ArmEnv` (its own model and MjData, its own random
generator), so sub-env i reset with seed s + i plays exactly the episode a single env reset with
seed s + i plays, bit for bit. What the vector env saves is everything around the physics: one
validation of the (N, ...) action batch, no wrapper stack, no inter-process round trips,
observations written straight into preallocated batch arrays, infos batched per key at once.

Physics: all stepping arms advance in one call of MuJoCo's `batch` (`mujoco.batch.Batch`,
each arm on its own model, on `num_threads` threads that include the calling thread; where
MuJoCo has no batch module, `mujoco.rollout` on its pool, or on the calling thread for one
thread), which releases the GIL (`mj_step` called from Python does not). Tasks scored arm by
arm on one thread step each arm with its env's own physics instead. The physics' inputs are
kept between steps, row i for arm i: its initial state is the final state of the arm's last
step (read from its data with `mj_getState` only after a reset, an own physics step or a
hand-over, see `ArmVectorEnv._refresh`), and batched controls are written straight into its
control row (the sub-envs' `data.ctrl` gets them only where it is read). For reach, the
end-effector positions of all final states come from one forward-kinematics call over copies
of the arm (`BatchKinematics`), and each arm's data gets its final state
(`ArmEnv.adopt_state`) only when its env works on it itself; for the other tasks every final
state goes back into the arm's data at once, with what the task measures there. The physics
starts the constraint solver cold, and so does `ArmEnv` (warm start is off in its model), so an
arm reaches the state a single env's physics reaches, bit for bit. An arm whose physics
diverges (MuJoCo resets it mid-step, or its final state would fail MuJoCo's checks) steps again
on its own data, where its env sees MuJoCo's warning as a single env does; so does every arm in
the first step of its episode, where such a reset would not show in the clock. The physics leaves
the calling thread's caches cold, so the Python after it is kept to few calls.

Sub-envs between steps: `envs`, `call` and `get_attr` hand them over (their own state brought up
to date, their data read again at the next step), so that `set_state`, or a write to their data,
made through them reaches the physics. A sub-env or its data kept from before a step is not
handed over again: take it from `envs` again.

Scoring: tasks that can score a batch (`batch_attributes`, see `arm_envs.tasks.base`; reach) are
scored for all arms with one call of each task method, and stateless control modes (torque,
joint_position) compute all arms' controls at once; then the sub-envs' own per-step state is
brought up to date only when something reads it (`call`, `get_attr`, a per-arm step). Other
tasks are scored arm by arm by their env.

Autoreset follows Gymnasium's default NEXT_STEP mode: after a sub-env terminates or truncates,
the next `step` resets it (its action is ignored) and returns the first observation of the new
episode with reward 0 and terminated = truncated = False.

The time limit is the registered `max_episode_steps`, applied per sub-env (truncated = True).
"""

from __future__ import annotations

import copy
import os
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from mujoco import rollout

try:  # MuJoCo's batch of simulations (mujoco >= 4): threads that include the caller's
    from mujoco import batch as mujoco_batch
except ImportError:  # an older MuJoCo: mujoco.rollout's pool alone
    mujoco_batch = None

from arm_envs.env import ArmEnv, ArmImpedanceEnv, ArmReachEnv, ArmTrackEnv, diverging
from arm_envs.numeric import clip
from arm_envs.tasks.base import ArmState, step_scorer

#: The most copies of the arm in `BatchKinematics`' model (more arms go through it in chunks).
KINEMATICS_COPIES = 32
#: The default physics threads: one per this many arms (at least one, at most one per CPU).
ARMS_PER_THREAD = 8
_FULL_PHYSICS = mujoco.mjtState.mjSTATE_FULLPHYSICS
#: What is written into the data before the physics: the actuator controls, then the rest of the
#: user inputs (applied forces, equality activations, mocap poses, userdata), which the task or a
#: user may write (mj_getState orders the parts by their bits, ctrl first).
_CONTROL_SPEC = mujoco.mjtState.mjSTATE_USER
#: The part of `_CONTROL_SPEC` after the controls: the other user inputs.
_OTHER_INPUTS = int(mujoco.mjtState.mjSTATE_USER) & ~int(mujoco.mjtState.mjSTATE_CTRL)


class BatchKinematics:
    """The end-effector positions of `count` arms in few MuJoCo calls.

    A model with up to `KINEMATICS_COPIES` copies of the arm's kinematic tree (its root body and
    everything below, attached from the env's own MJCF), on one MjData: one `mj_kinematics`
    computes every copy's forward kinematics, bit for bit what each arm's own model gives (the
    same bodies, the same arithmetic), where one call per arm from Python would cost several
    times more. More arms go through it in chunks (MuJoCo's compile time grows faster than the
    copies: 0.4 s for 16, 7 s for 256 here). Used only for positions; the physics stays on each
    arm's own model.
    """

    def __init__(self, env: ArmEnv, count: int) -> None:
        model = env.model
        site_body = int(model.site_bodyid[env._site_id])
        root = model.body(int(model.body_rootid[site_body])).name
        site = model.site(env._site_id).name
        copies = min(count, KINEMATICS_COPIES)
        arm = mujoco.MjSpec.from_file(str(env.xml_file))
        spec = mujoco.MjSpec()
        spec.copy_during_attach = True  # the same body, attached again and again
        spec.option.integrator = arm.option.integrator  # (attach warns where they differ)
        for i in range(copies):
            spec.worldbody.add_frame().attach_body(arm.body(root), f"arm{i}/", "")
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        if self.model.nq != copies * model.nq:
            raise ValueError(f"the arm's tree has {self.model.nq // copies} of the {model.nq} qpos")
        self._count, self._copies = count, copies
        self._qpos = self.data.qpos.reshape(copies, model.nq)  # a view: row i is copy i's
        self._sites = np.array(
            [
                mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, f"arm{i}/{site}")
                for i in range(copies)
            ]
        )
        self._site_id = env._site_id

    def positions(self, qpos: np.ndarray) -> np.ndarray:
        """The site position of each arm (a fresh (count, 3) array) at joint positions `qpos`
        (count, nq)."""
        if self._count == self._copies:  # the usual case: one call
            np.copyto(self._qpos, qpos)
            mujoco.mj_kinematics(self.model, self.data)
            return self.data.site_xpos[self._sites]
        out = np.empty((self._count, 3))
        for start in range(0, self._count, self._copies):
            rows = qpos[start : start + self._copies]
            self._qpos[: len(rows)] = rows
            mujoco.mj_kinematics(self.model, self.data)
            out[start : start + len(rows)] = self.data.site_xpos[self._sites[: len(rows)]]
        return out

    def matches(self, models: list[mujoco.MjModel], scratch: mujoco.MjData, seed: int = 0) -> bool:
        """Whether each arm's own model (row i: `models[i]`) gives the very positions at a few
        random configurations: false once a model's kinematics were changed."""
        rng = np.random.default_rng(seed)
        for _ in range(3):
            qpos = rng.uniform(-np.pi, np.pi, size=(self._count, self._qpos.shape[1]))
            expected = self.positions(qpos)
            for model, row, position in zip(models, qpos, expected, strict=True):
                scratch.qpos[:] = row
                mujoco.mj_kinematics(model, scratch)
                if not np.array_equal(scratch.site_xpos[self._site_id], position):
                    return False
        return True


class ArmVectorEnv(VectorEnv):
    """`num_envs` copies of one `ArmEnv` class, stepped in one process.

    Args:
        env_class: the `ArmEnv` subclass (the registered ids pass theirs).
        num_envs: how many arms.
        max_episode_steps: the per-sub-env time limit (truncated = True), or None.
        num_threads: physics threads (default: one per `ARMS_PER_THREAD` arms, at least one,
            at most the CPU count).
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
        self._all_envs = list(range(self.num_envs))
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)
        self._every = np.ones(self.num_envs, dtype=bool)  # an info mask, copied for each key
        self._handed_over = False  # see `_hand_over`
        self._dict_obs = isinstance(self.single_observation_space, gym.spaces.Dict)
        self._observations = self._empty_observations()

        if num_threads is None:
            # A second thread pays off from 16 arms on (2 threads of 8 arms each): with fewer,
            # handing work to the other core costs more than it gives on the 2-core benchmark
            # machine (benchmarks/bench_vector.py, best of rounds, with MuJoCo's batch: at
            # N = 16, 2 threads are ahead for every task; at N = 8, for reach only, and by less
            # than track and impedance lose). Ask for more with num_threads.
            num_threads = max(1, min(os.cpu_count() or 1, self.num_envs // ARMS_PER_THREAD))
        self.num_threads = int(min(num_threads, self.num_envs))
        self._models = [env.model for env in self._envs]
        self._inverse_dt = first._inverse_dt
        self._control = first.control
        self._nu = first.model.nu
        self._frame_skip = first.frame_skip
        self._timestep = float(first.model.opt.timestep)
        model = first.model
        self._nstate = nstate = mujoco.mj_stateSize(model, _FULL_PHYSICS)
        # mj_getState concatenates the parts in the order of their mjtState bits: time, qpos,
        # qvel, ...; qpos and qvel are also what MuJoCo's state checks look at.
        start = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME)
        self._qpos = slice(start, start + model.nq)
        self._qvel = slice(start + model.nq, start + model.nq + model.nv)
        self._checked = slice(start, start + model.nq + model.nv)
        task = first.task
        scores_in_batch = bool(
            getattr(task, "batch_attributes", None)
            and first._task_measure is None
            and first._task_truncated is None
        )
        # The rollout path: MuJoCo's pool with 2 threads or more; with one thread, for tasks
        # scored in batch, a rollout on the calling thread (nthread=0: no pool, no hand-offs),
        # which steps all arms in one call and keeps their inputs between steps (faster than
        # each arm's own physics from Python: bench_vector). Tasks scored arm by arm step each
        # arm with its env's own physics on one thread, which also computes what they measure
        # at the final state (a rollout's final state would need mj_step1 and those stages once
        # more per arm, see `ArmEnv.adopt_state`).
        self._pool: rollout.Rollout | Any | None = None
        self._batch: Any = None  # a mujoco.batch.Batch, when `_pool` is one
        if self.num_threads > 1 or scores_in_batch:
            ncontrol = mujoco.mj_stateSize(model, _CONTROL_SPEC)
            # `_pool` steps all arms in one call. With MuJoCo's `batch` the physics runs there
            # rather than in `mujoco.rollout`: its threads include the calling thread, which
            # starts at once, where the rollout pool's workers are woken for every call (50-100
            # us a hand-off on the 2-core benchmark VM, which made 2 rollout threads slower than
            # 1 at N = 16); and it holds the controls over the substeps without copying them.
            self._batch = self._make_batch(model, nstate)
            self._pool = (
                self._batch
                if self._batch is not None
                else rollout.Rollout(nthread=self.num_threads if self.num_threads > 1 else 0)
            )
            self._scratch = [mujoco.MjData(model) for _ in range(self.num_threads)]
            # Row i of each array is arm i's (the rollout's own rows, in the order of the
            # arms that step, are these very arrays on a step of every arm, else copies).
            # `_initial[i]`: arm i's physics state, its data's, wherever `_known[i]` (see
            # `_refresh`): the rollout's final state is kept there for the next step.
            self._initial = np.zeros((self.num_envs, nstate))
            self._initial_rows = list(self._initial)  # row views, for the per-arm C calls
            self._known = np.zeros(self.num_envs, dtype=bool)
            # `_controls[i]`: the controls arm i holds over the step's substeps. With batched
            # controls, the ctrl part (`[..., :nu]`) is written here and not to the arm's data;
            # `_controls[i, 0, :nu]` is always what its `data.ctrl` holds in a single env, and
            # goes there when the arm steps on its own data or is handed over (`_hand_over`).
            self._controls = np.zeros((self.num_envs, self._frame_skip, ncontrol))
            self._rolled = np.zeros((self.num_envs, self._frame_skip, nstate))
            self._adopt = [env.adopt_state for env in self._envs]
            # Batched scoring reads the end-effector positions only (its tasks measure nothing
            # else in the data, see `_batch_task`): the usual step sets each arm's state and
            # computes its kinematics with the C calls directly. That skips what adopt_state
            # also does, telling the env that its data has no mj_step1 stages for its next own
            # step: `_env_takes_data` tells it, through adopt_state, before any such step.
            self._adopt_pairs: list[tuple[mujoco.MjModel, mujoco.MjData]] | None = None

        # A task that scores batches (its per-episode attributes stacked over the arms, see
        # ReachTask) is scored for all arms in one call; the others arm by arm.
        self._batch_task = None
        if scores_in_batch:
            self._batch_task = copy.copy(task)
            self._batch_score = step_scorer(self._batch_task)
            self._episode_attributes: dict[str, np.ndarray] = {}
            # The arms' last states, batched; a sub-env's own ArmState is rebuilt from its row
            # (`_sync`) only when it is read.
            self._phys = np.zeros((self.num_envs, nstate))  # time, qpos, qvel (mj_getState's)
            self._ee_pos = np.zeros((self.num_envs, 3))
            self._ee_vel = np.zeros((self.num_envs, 3))
            self._memory_shared = False  # see `_remember`
            self._stale = np.zeros(self.num_envs, dtype=bool)
            # The end effector's position in each arm's data (views stay valid for the data's
            # lifetime, and ArmEnv keeps its data): all arms' read with one numpy call.
            self._ee_views = [env.data.site_xpos[env._site_id] for env in self._envs]
        if self._pool is not None and self._batch_task is not None:
            self._adopt_pairs = [(env.model, env.data) for env in self._envs]
        # With batched scoring on the rollout path, the usual step reads all end-effector
        # positions from one forward-kinematics call (`BatchKinematics`) instead of setting
        # each arm's state into its data and computing its kinematics there (two C calls per
        # arm, on 16 MjData the rollout threads have left cold in the caches: ~80 us per step
        # at N = 16, against ~25 us warm). An arm's data then keeps its state from before the
        # step until its env works on it itself (`_env_takes_data`). The batch model is checked
        # against every arm's own model, at construction and after every hand-over (a sub-env's
        # model may have been changed); where it differs, the arms are adopted one by one.
        self._kinematics: BatchKinematics | None = None
        self._batch_ee: np.ndarray | None = None  # the usual step's positions, for scoring
        if self._pool is not None and self._adopt_pairs is not None:
            try:
                kinematics = BatchKinematics(first, self.num_envs)
            except (ValueError, KeyError, AttributeError, TypeError, OSError):
                kinematics = None  # a scene the copies cannot be built from: one by one
            if kinematics is not None and kinematics.matches(self._models, self._scratch[0]):
                self._kinematics = kinematics
        # Stateless controls without task inputs before the physics: all arms' controls at once.
        self._batch_controls = (
            self._batch_task is not None
            and hasattr(first.control, "controls")
            and first._task_before_step is None
            and not first._moving_marker
        )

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
            self._needs_reset[i] = False
            infos.append((i, info))
        return self._copy_observations(), self._batch_infos(infos)

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        actions = self._validate(actions)
        if self._handed_over:
            self._take_back()
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        infos: list[tuple[Any, dict[str, Any]]] = []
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
        # The time limit before the physics (it does not depend on it): fewer numpy calls after
        # the rollout, whose threads leave the caches cold (see `_physics`).
        if stepping is self._all_envs:
            self._elapsed += 1
        elif stepping:
            self._elapsed[stepping] += 1
        if self.max_episode_steps is not None:
            np.greater_equal(self._elapsed, self.max_episode_steps, truncated)
        self._set_controls(stepping, actions)
        final, on_own_data = self._physics(stepping)
        one_by_one = stepping
        if self._batch_task is not None and stepping:
            one_by_one = self._score_batch(
                stepping, final, on_own_data, actions, rewards, terminated, infos
            )
        # Per arm: Python values into lists; into the batch arrays at once below.
        results = []
        for i in one_by_one:
            self._sync(i)
            env = self._envs[i]
            obs, reward, term, trunc, info = env._finish_step(actions[i])
            self._write(i, obs)
            if self._batch_task is not None and env._state is not None:
                self._remember_env(i)
            results.append((reward, term, trunc))
            infos.append((i, info))
        if results:
            step_rewards, step_terminated, step_truncated = zip(*results, strict=True)
            rewards[one_by_one] = step_rewards
            terminated[one_by_one] = step_terminated
            truncated[one_by_one] |= step_truncated  # or the time limit's, set above
        self._needs_reset = terminated | truncated
        return self._copy_observations(), rewards, terminated, truncated, self._batch_infos(infos)

    def _set_controls(self, stepping: list[int], actions: np.ndarray) -> None:
        """Write the controls (and task inputs) of the arms in `stepping`."""
        if self._batch_controls and stepping:
            every = len(stepping) == self.num_envs
            controls = self._control.controls(actions if every else actions[stepping])
            if self._pool is None:
                for row, i in enumerate(stepping):
                    self._envs[i].data.ctrl[:] = controls[row]
            elif every:
                # Straight into the rollout's control array, held over the substeps (the
                # arms' data.ctrl is written only where it is read: see `_controls`).
                self._controls[:, :, : self._nu] = controls[:, np.newaxis]
            else:
                self._controls[stepping, :, : self._nu] = controls[:, np.newaxis]
            return
        for i in stepping:
            self._sync(i)
            self._envs[i]._set_controls(actions[i])

    def _make_batch(self, model: mujoco.MjModel, nstate: int) -> Any:
        """A `mujoco.batch.Batch` of the arms (each on its own model), or None where MuJoCo has
        none or its state rows do not start with the mjSTATE_FULLPHYSICS part (a model with
        actuator activations, history or plugin state: `mujoco.rollout` steps those)."""
        if mujoco_batch is None or nstate != 1 + model.nq + model.nv:
            return None
        physics = mujoco_batch.Batch(model, nsim=self.num_envs, nthread=self.num_threads)
        physics.set_models(self._models)
        # The state rows are mjSTATE_INTEGRATION: time, qpos, qvel, ..., then the user inputs
        # (`_CONTROL_SPEC`, ctrl first) in one block, which is written from `_controls`.
        state = physics.state
        start = (
            physics.bind("ctrl").__array_interface__["data"][0]
            - state.__array_interface__["data"][0]
        ) // state.itemsize
        size = mujoco.mj_stateSize(model, _CONTROL_SPEC)
        if start + size > state.shape[1]:  # not the layout assumed: the rollout instead
            return None
        self._batch_state, self._batch_inputs = state, state[:, start : start + size]
        return physics

    def _batch_step(
        self, stepping: list[int], every: bool, initial: np.ndarray, controls: np.ndarray
    ) -> np.ndarray:
        """The arms in `stepping` through frame_skip `mj_step`s in `mujoco.batch`, from their
        states `initial` (mjSTATE_FULLPHYSICS rows, in the order of `stepping`) under
        `controls` (their first substep's); returns their final states, the same rows."""
        full = initial.shape[1]
        if every:
            ids = None
            self._batch_inputs[...] = controls[:, 0]
            self._batch_state[:, :full] = initial
        else:
            ids = np.array(stepping, dtype=np.int32)
            self._batch_inputs[ids] = controls[:, 0]
            self._batch_state[ids, :full] = initial
        self._batch.step(ids, nstep=self._frame_skip)
        if every:
            return self._batch_state[:, :full]
        return self._batch_state[ids, :full]

    def _physics(self, stepping: list[int]) -> tuple[np.ndarray | None, list[bool] | None]:
        """Advance the arms in `stepping` by one env step (frame_skip substeps each).

        Returns their final physics states (mjSTATE_FULLPHYSICS rows in the order of
        `stepping`, for batched scoring; None when nothing scores in batch: only read before the
        next step), and per arm whether it was stepped by its env's own physics (else its state
        came from a rollout and no MuJoCo warning reached its data); None: no arm was.
        """
        count = len(stepping)
        want_final = self._batch_task is not None
        self._batch_ee = None
        if self._pool is None or count < 2:
            return self._own_physics(stepping, want_final), [True] * count
        every = count == self.num_envs
        if not every or not self._known.all():
            self._refresh(stepping)
        initial, controls, rolled = self._initial, self._controls, self._rolled
        models = self._models
        if not every:  # some arms reset this step: roll out only the others
            models = [models[i] for i in stepping]
            initial, controls, rolled = initial[stepping], controls[stepping], rolled[:count]
        if not self._batch_controls:  # the controls each env wrote into its data
            for row, i in enumerate(stepping):
                env = self._envs[i]
                mujoco.mj_getState(env.model, env.data, controls[row, 0], _CONTROL_SPEC)
            if self._batch is None:  # the controls hold over the env step's substeps
                controls[:, 1:] = controls[:, :1]
        # The clocks a rollout without a MuJoCo warning ends at (see below): the same float
        # additions as mj_step's. Computed before the rollout, whose threads leave the caches
        # cold for the calling thread: what follows it is kept to few numpy calls.
        expected_time = initial[:, 0].copy()
        fresh = expected_time == 0.0  # an episode's first step (see below)
        for _ in range(self._frame_skip):
            expected_time += self._timestep
        if self._batch is not None:
            last = self._batch_step(stepping, every, initial, controls)
        else:
            self._pool.rollout(
                models,
                self._scratch,
                initial,
                controls,
                control_spec=_CONTROL_SPEC,
                skip_checks=True,  # shapes and dtypes are ours, fixed at construction
                nstep=self._frame_skip,
                state=rolled,
            )
            last = rolled[:, -1]
        # A rollout that meets a MuJoCo warning (a diverging arm, which MuJoCo resets to t = 0)
        # stops stepping, so the arm's clock misses the time that frame_skip substeps add
        # (`expected_time`). A final state that MuJoCo's qpos/qvel checks
        # would reject (NaN or beyond mjMAXVAL) passes the rollout, since those checks run at
        # the start of a substep, but its env checks it at the end of its step. Both kinds of
        # arm step again on their own data, which still holds the state before the step, where
        # their env sees MuJoCo's warning as a single env does. A divergence reset in the first
        # substep of a step that starts at t = 0 (an episode's first) ends at the clock of a
        # good step, though (MuJoCo's batch steps on after a reset, and neither it nor the
        # rollout counts that warning per arm): those steps are taken on the arms' own data.
        rows = self._initial_rows
        # (The maximum is NaN where any entry is: that fails the test as it should.)
        if (
            every
            and not fresh.any()
            and (last[:, 0] == expected_time).all()
            and np.abs(last[:, self._checked]).max() <= mujoco.mjMAXVAL
        ):  # the usual step
            np.copyto(self._initial, last)
            if self._kinematics is not None:  # (see `_kinematics`)
                self._batch_ee = self._kinematics.positions(last[:, self._qpos])
            elif self._adopt_pairs is None:
                for adopt, state in zip(self._adopt, rows, strict=True):
                    adopt(state)
            else:  # `ArmEnv.adopt_state`'s C calls, in one loop (see `_adopt_pairs`)
                for (model, data), state in zip(self._adopt_pairs, rows, strict=True):
                    mujoco.mj_setState(model, data, state, _FULL_PHYSICS)
                    mujoco.mj_kinematics(model, data)
            return self._initial, None
        accepted = (last[:, 0] == expected_time) & (
            np.abs(last[:, self._checked]) <= mujoco.mjMAXVAL
        ).all(axis=1)
        accepted &= ~fresh
        for row, i in enumerate(stepping):
            if accepted[row]:
                rows[i][:] = last[row]
                self._adopt[i](rows[i])
            else:
                self._step_own_data(i)
                env = self._envs[i]
                mujoco.mj_getState(env.model, env.data, rows[i], _FULL_PHYSICS)
        final = self._initial if every else self._initial[stepping]
        return (final if want_final else None), (~accepted).tolist()

    def _own_physics(self, stepping: list[int], want_final: bool) -> np.ndarray | None:
        """Step each arm in `stepping` with its env's own physics, on its own data; return their
        final physics states if `want_final`."""
        final = np.empty((len(stepping), self._nstate)) if want_final else None
        for row, i in enumerate(stepping):
            self._step_own_data(i)
            if final is not None:
                env = self._envs[i]
                mujoco.mj_getState(env.model, env.data, final[row], _FULL_PHYSICS)
        if self._pool is not None:
            self._known[stepping] = False  # `_initial` holds their states before the step
        return final

    def _step_own_data(self, i: int) -> None:
        """Arm i's env's own physics step, on its data (which holds its state before the
        step, as the rollout path keeps it)."""
        env = self._envs[i]
        self._env_takes_data(i)
        if self._pool is not None and self._batch_controls:
            held = self._controls[i, 0, : self._nu]
            env.data.ctrl[:] = held  # the batched controls went to the rollout only
            env._step_physics()
            held[:] = env.data.ctrl  # what MuJoCo left there (it zeroes a diverging arm's)
        else:
            env._step_physics()

    def _env_takes_data(self, i: int, everything: bool = False) -> None:
        """Before arm i's env works on its data itself (its own physics step, a hand-over):
        a state the usual step kept for it (its data may still hold the one before the step)
        is set there through `adopt_state`, so that the env knows what its data holds. For a
        hand-over (`everything`), all that `mj_forward` computes is brought up to date too, as
        anything may be read there."""
        if self._pool is not None and self._adopt_pairs is not None and self._known[i]:
            env = self._envs[i]
            env.adopt_state(self._initial_rows[i])
            if everything:
                mujoco.mj_forward(env.model, env.data)

    def _refresh(self, stepping: list[int]) -> None:
        """Read the physics state (and, with batched controls, the other user inputs) of the arms
        in `stepping` whose `_initial` row is not known to be their data's.

        The rule: after a rollout step, `_initial[i]` is the state just set into arm i's data
        (or read from it after its own step), and nothing else changes that data between
        steps, except what `_started` (a reset) and `_hand_over` (the sub-envs handed out
        through `envs`, `call` or `get_attr`) mark unknown, and an arm's own physics step
        (`_own_physics`). Those rows are read back here, from the data, before the rollout.
        """
        known = self._known
        for i in stepping:
            if known[i]:
                continue
            env = self._envs[i]
            mujoco.mj_getState(env.model, env.data, self._initial_rows[i], _FULL_PHYSICS)
            if self._batch_controls:
                # ctrl comes from the actions; the rest of the control spec (applied forces and
                # the other user inputs, which nothing in the step writes) from the data, held
                # over the substeps.
                inputs = self._controls[i, 0, self._nu :]
                mujoco.mj_getState(env.model, env.data, inputs, _OTHER_INPUTS)
                self._controls[i, 1:, self._nu :] = inputs
            known[i] = True

    def _score_batch(
        self,
        stepping: list[int],
        final: np.ndarray,
        on_own_data: list[bool] | None,
        actions: np.ndarray,
        rewards: np.ndarray,
        terminated: np.ndarray,
        infos: list[tuple[Any, dict[str, Any]]],
    ) -> list[int]:
        """Measure the arms in `stepping` and score them with one call of each task method, as
        `ArmEnv._finish_step` does for one arm; return the arms left to score one by one (those
        whose own mj_step raised a MuJoCo warning: their env handles the divergence)."""
        rows, kept, left = stepping, None, []
        if on_own_data is not None and any(on_own_data):
            rows, kept = [], []
            for row, (i, own) in enumerate(zip(stepping, on_own_data, strict=True)):
                if own and diverging(self._envs[i].data):
                    left.append(i)
                    continue
                rows.append(i)
                kept.append(row)
            if not rows:
                return left
        physics = final if kept is None or len(kept) == len(stepping) else final[kept]
        # Fresh arrays for the batched state, as a single env's are: a task may keep them.
        physics = physics.copy()
        task = self._batch_task
        if len(rows) == self.num_envs:  # the usual step: as below, in fewer numpy calls
            # Every arm's physics (own or adopted) left its kinematics current.
            ee_pos = self._batch_ee
            if ee_pos is None:
                ee_pos = np.concatenate(self._ee_views).reshape(self.num_envs, 3)
            ee_vel = np.subtract(ee_pos, self._ee_pos)
            ee_vel *= self._inverse_dt
            state = ArmState(
                physics[:, self._qpos], physics[:, self._qvel], ee_pos, ee_vel, physics[:, 0]
            )
            for name, values in self._episode_attributes.items():
                setattr(task, name, values)
            observation = task.observation(state)
            reward, info = self._batch_score(state, actions)
            self._write(slice(None), observation)
            rewards[:] = reward
            terminated[:] = task.terminated(state)
            infos.append((self._all_envs, info))
            # The batch's last states are these fresh arrays, kept as they are (no copy):
            # `_remember` copies them before it writes any row.
            self._phys, self._ee_pos, self._ee_vel = physics, ee_pos, ee_vel
            self._memory_shared = True
            self._stale[:] = True
            return left
        ee_pos = np.concatenate([self._ee_views[i] for i in rows]).reshape(len(rows), 3)
        infos.append((rows, {}))  # the info entries of these arms, filled in below
        ee_vel = ee_pos - self._ee_pos[rows]
        ee_vel *= self._inverse_dt
        state = ArmState(
            physics[:, self._qpos], physics[:, self._qvel], ee_pos, ee_vel, physics[:, 0]
        )
        for name, values in self._episode_attributes.items():
            setattr(task, name, values[rows])
        observation = task.observation(state)
        reward, info = self._batch_score(state, actions[rows])
        self._write(rows, observation)
        rewards[rows] = reward
        terminated[rows] = task.terminated(state)
        infos[-1][1].update(info)
        self._remember(rows, physics, ee_pos, ee_vel, stale=True)
        return left

    def _started(self, i: int, obs: Any) -> None:
        """Sub-env i has just been reset to `obs`."""
        self._write(i, obs)
        self._elapsed[i] = 0
        if self._pool is not None:
            self._known[i] = False  # the reset wrote its data
            if self._batch_controls:
                self._controls[i, 0, : self._nu] = self._envs[i].data.ctrl
        if self._batch_task is not None:
            self._read_back(i)

    def _read_back(self, i: int) -> None:
        """Take sub-env i's per-episode task attributes and last state into the batch arrays."""
        env = self._envs[i]
        for name in self._batch_task.batch_attributes:
            value = np.asarray(getattr(env.task, name))
            if name not in self._episode_attributes:
                shape = (self.num_envs, *value.shape)
                self._episode_attributes[name] = np.zeros(shape, dtype=value.dtype)
            self._episode_attributes[name][i] = value
        self._remember_env(i)

    def _remember(
        self, rows: Any, physics: np.ndarray, ee_pos: np.ndarray, ee_vel: np.ndarray, stale: bool
    ) -> None:
        """Keep the physics state(s) and end-effector position(s) and velocity(s) as the last
        state of `rows` (an env index, or an index list with batched values); `stale`: the
        envs' own states are not this one yet."""
        if self._memory_shared:  # the arrays of a batched state (see `_score_batch`)
            self._phys, self._ee_pos = self._phys.copy(), self._ee_pos.copy()
            self._ee_vel = self._ee_vel.copy()
            self._memory_shared = False
        self._phys[rows] = physics
        self._ee_pos[rows], self._ee_vel[rows] = ee_pos, ee_vel
        self._stale[rows] = stale

    def _remember_env(self, i: int) -> None:
        """Keep sub-env i's own last state (after its reset or own step) as the batch's."""
        state = self._envs[i]._state
        physics = np.empty(self._nstate)
        physics[0], physics[self._qpos], physics[self._qvel] = state.time, state.q, state.dq
        self._remember(i, physics, state.ee_pos, state.ee_vel, stale=False)

    def _sync(self, i: int) -> None:
        """Bring sub-env i's own last state and observation up to date after batched steps."""
        if self._batch_task is None or not self._stale[i]:
            return
        env = self._envs[i]
        env._state = ArmState(
            self._phys[i, self._qpos].copy(),
            self._phys[i, self._qvel].copy(),
            self._ee_pos[i].copy(),
            self._ee_vel[i].copy(),
            float(self._phys[i, 0]),
        )
        if self._dict_obs:
            env._last_observation = {k: v[i].copy() for k, v in self._observations.items()}
        else:
            env._last_observation = self._observations[i].copy()
        self._stale[i] = False

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode='rgb_array'")
            return None
        return tuple(env.render() for env in self.envs)  # (handed over: their data current)

    def close_extras(self, **kwargs: Any) -> None:
        if self._pool is not None:
            self._hand_over()  # the sub-envs' data as the last step left them
            if self._batch is None:
                self._pool.close()  # the rollout pool's threads (a batch frees its own)
            # (The views of the batch's rows would keep it, and its threads, alive.)
            self._batch_state = self._batch_inputs = None
            self._pool = self._batch = None
        for env in self._envs:
            env.close()

    @property
    def envs(self) -> list[ArmEnv]:
        """The sub-envs, handed over (`_hand_over`): what is done to them before the next step
        (`set_state`, writes to their data) reaches it. A sub-env or its data kept across steps
        is not handed over again: take them from `envs` (or use `call`) after every step."""
        self._hand_over()
        return self._envs

    def _hand_over(self) -> None:
        """The sub-envs go out of the vector env's hands until the next step: bring their own
        state up to date (`_sync`, `data.ctrl`), and at the next step take their states back
        (`_take_back`) and read their data again (`_refresh`), whatever was done in between."""
        for i in range(self.num_envs):
            self._sync(i)
        self._handed_over = True
        for i in range(self.num_envs):
            self._env_takes_data(i, everything=True)
            # Anything may change an arm's data or model while it is handed out: its next own
            # physics step (one by one, or after a divergence) computes mj_step1's stages anew,
            # so that such a change acts from the first substep, as in the rollout's steps.
            self._envs[i]._stages_current = False
        if self._pool is not None:
            if self._batch_controls:
                for env, held in zip(self._envs, self._controls[:, 0, : self._nu], strict=True):
                    env.data.ctrl[:] = held
            self._known[:] = False

    def _take_back(self) -> None:
        """At the first step after a hand-over: the sub-envs' own states and task attributes
        (which `set_state` or a call may have changed) are the batch's again."""
        self._handed_over = False
        if self._batch is not None:
            # MuJoCo's batch reads the arms' models as they were set: set them again, since a
            # sub-env's model may have been edited (as mujoco.batch.Batch.set_models asks).
            self._batch.set_models(self._models)
        if self._kinematics is not None and not self._kinematics.matches(
            self._models, self._scratch[0]
        ):
            self._kinematics = None  # a sub-env's model changed: its own kinematics from now on
        if self._batch_task is None:
            return
        for i, env in enumerate(self._envs):
            if env._state is not None:  # else a diverged arm, reset at this step
                self._read_back(i)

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

    # -------------------------------------------------------------- helpers
    def _validate(self, actions: Any) -> np.ndarray:
        try:
            array = np.array(actions, dtype=np.float64)  # a copy, clipped in place below
        except (TypeError, ValueError) as error:
            raise TypeError(f"actions must be numeric with shape {self._action_shape}") from error
        if array.shape != self._action_shape:
            raise ValueError(f"actions must have shape {self._action_shape}, got {array.shape}")
        if not np.isfinite(array).all():
            bad = np.flatnonzero(~np.isfinite(array).reshape(self.num_envs, -1).all(axis=1))
            raise ValueError(f"actions must be finite; rows {bad.tolist()} are not")
        # The clip every single env applies, once for the batch (the same float64 operations,
        # so the same values).
        return clip(array, -1.0, 1.0, out=array)

    def _batch_infos(self, infos: list[tuple[Any, dict[str, Any]]]) -> dict[str, Any]:
        """Gymnasium's vector info layout (`info[key]` an array over envs, `info["_key"]` the
        mask of envs that reported it), built key by key for all envs at once.

        Each entry is (env index, that env's info) or (list of env indices, an info of arrays
        over them, from a batched task). Numbers take the dtype of the first value, as
        `VectorEnv._add_info` does; anything else (arrays, nested dicts) goes through
        `_add_info` itself.
        """
        batched: dict[str, Any] = {}
        if len(infos) == 1 and infos[0][0] == self._all_envs:  # every arm scored in one batch
            for key, value in infos[0][1].items():
                values = np.asarray(value)
                if values.shape == (self.num_envs,) and _is_number(values.dtype.type):
                    batched[key], batched[f"_{key}"] = values, self._every.copy()
                else:
                    for i, item in self._per_env(self._all_envs, value):
                        batched = self._add_info(batched, {key: item}, i)
            return batched
        if self._same_keys_from_every_arm(infos):  # the usual step of tasks scored arm by arm
            keys = tuple(infos[0][1])
            columns = zip(*(info.values() for _, info in infos), strict=True)
            for key, column in zip(keys, columns, strict=True):
                kind = type(column[0])
                if key != "final_obs" and _is_number(kind):
                    batched[key], batched[f"_{key}"] = np.array(column, kind), self._every.copy()
                else:
                    for i, value in enumerate(column):
                        batched = self._add_info(batched, {key: value}, i)
            return batched
        for key in dict.fromkeys(key for _, info in infos for key in info):
            rows = [(index, info[key]) for index, info in infos if key in info]
            first_index, first = rows[0]
            kind = first.dtype.type if isinstance(first_index, list) else type(first)
            if key == "final_obs" or not _is_number(kind):
                for index, value in rows:
                    for i, item in self._per_env(index, value):
                        batched = self._add_info(batched, {key: item}, i)
                continue
            values = np.zeros(self.num_envs, dtype=kind)
            mask = np.zeros(self.num_envs, dtype=bool)
            singles = [(index, value) for index, value in rows if not isinstance(index, list)]
            if singles:  # one assignment for all single-env entries
                indices, items = zip(*singles, strict=True)
                values[list(indices)] = items
                mask[list(indices)] = True
            for index, value in rows:
                if isinstance(index, list):
                    values[index] = value
                    mask[index] = True
            batched[key], batched[f"_{key}"] = values, mask
        return batched

    def _same_keys_from_every_arm(self, infos: list[tuple[Any, dict[str, Any]]]) -> bool:
        """Whether `infos` holds one info per arm, in the order of the arms, all with the same
        keys in the same order: then each key's values are one column, batched at once."""
        if len(infos) != self.num_envs or [index for index, _ in infos] != self._all_envs:
            return False
        keys = tuple(infos[0][1])
        return all(tuple(info) == keys for _, info in infos)

    @staticmethod
    def _per_env(index: Any, value: Any) -> list[tuple[int, Any]]:
        if isinstance(index, list):
            return list(zip(index, value, strict=True))
        return [(index, value)]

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
