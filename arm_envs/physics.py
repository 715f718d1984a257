"""The physics of one env step for a batch of arms, every substep recorded.

`StepPhysics` steps each arm's MuJoCo state `frame_skip` substeps in one
`mujoco.batch.Batch.rollout` (each arm on its own model, on the batch's threads), recording after
every substep what the step is judged on:

- the physics state the substep produced (`RECORDED_STATE`: time, qpos, qvel, ...);
- the joint torques the actuators delivered during it (`qfrc_actuator`, the torque limits'
  clip included, with MuJoCo's gravity compensation where it goes through the actuators:
  MuJoCo computes it at the state the substep starts from and holds it through the substep);
- the sensor readings (`sensordata`), where the task reads them: each row holds what the
  substep computed at the state it started from, so a force sensor reads the force that acted
  during it.

For a single env (`step`), the final state then goes back into the env's own `MjData`, where
MuJoCo's position and velocity stages (`mj_step1`: kinematics, with MuJoCo's checks of qpos and
qvel) and the actuation stage are computed, so that the env measures it there. A vector env
keeps its arms' states in the batch's rows instead (`step_resident`: the final stages computed
in the batch, `load` and `unload` to move a state between a row and an arm's data).

The batch steps each arm with plain `mj_step`s from the state and inputs its data holds, and the
env's models start the constraint solver cold (warm start is off), so the states are bit for bit
those of `mj_step` on the arm's own data. An arm whose MuJoCo warning counters rise in the
rollout (a diverging arm, which MuJoCo resets mid-step, or any other warning) stops stepping
there, and one in which MuJoCo raises an error keeps its state; such an arm steps again on its
own data, recording the same way, so that its env sees MuJoCo's warning (or error) exactly as
plain `mj_step`s would show it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import mujoco
import numpy as np
from mujoco import batch as mujoco_batch

from arm_envs.limits import RECORDED_STATE

#: What a batch row holds: the physics state and the user inputs (controls, applied forces).
ROW_STATE = int(mujoco.mjtState.mjSTATE_INTEGRATION)
_SENSORS = "sensordata"


class StepRecords(NamedTuple):
    """One env step's substep records of n arms, row i arm i's: `state` (n, substeps,
    nstate) as `RECORDED_STATE`, `qfrc_actuator` (n, substeps, nv), `sensordata`
    (n, substeps, nsensordata; no columns where the task reads no sensors)."""

    state: np.ndarray
    qfrc_actuator: np.ndarray
    sensordata: np.ndarray


class StepPhysics:
    """Steps a batch of arms' physics one env step at a time (see the module's docs).

    Args:
        models: each arm's model (they must share MjData's layout: one scene, maybe edited).
        frame_skip: substeps per env step.
        record_sensors: record `sensordata` after every substep.
        joint_torques: whether the task reads joint torques: a vector env's batch then computes
            the actuation stage at the final states too (a single env's data always has it).
        num_threads: the batch's threads, the calling thread included.
    """

    def __init__(
        self,
        models: Sequence[mujoco.MjModel],
        frame_skip: int,
        record_sensors: bool,
        joint_torques: bool,
        num_threads: int = 1,
    ) -> None:
        first = models[0]
        self.frame_skip = int(frame_skip)
        self._models = list(models)
        self._num_threads = int(num_threads)
        self._make_batch()
        self._joint_torques = bool(joint_torques)
        self._sizes: dict[int | str, int] = {  # by rollout record item
            RECORDED_STATE: mujoco.mj_stateSize(first, RECORDED_STATE),
            "qfrc_actuator": first.nv,
            _SENSORS: first.nsensordata if record_sensors else 0,
        }
        self._recorded = tuple(item for item, size in self._sizes.items() if size)
        self._records: dict[int, StepRecords] = {}  # by the number of arms stepped
        self._outs: dict[int, dict[int | str, np.ndarray]] = {}  # (rollout's `out`, by count)

    def _make_batch(self) -> None:
        self._batch = mujoco_batch.Batch(
            self._models[0], nsim=len(self._models), nthread=self._num_threads
        )
        self._batch.set_models(self._models)
        self._rows = list(self._batch.state)
        self._warnings = self._batch.warning[:, :, 1]  # (arms, mjNWARNING) warning counts

    def set_models(self, models: Sequence[mujoco.MjModel]) -> None:
        """Run arm i on models[i] from now on (after a model was replaced or edited)."""
        self._models = list(models)
        self._batch.set_models(self._models)

    def __getstate__(self) -> dict[str, Any]:
        # The batch (a thread pool and its buffers) is rebuilt on the models, which pickle.
        state = dict(vars(self))
        for name in ("_batch", "_rows", "_warnings"):
            del state[name]
        state["_records"], state["_outs"] = {}, {}
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        vars(self).update(state)
        self._make_batch()

    @property
    def recorded(self) -> tuple[int | str, ...]:
        """What the rollout records after every substep (`Batch.rollout`'s record items)."""
        return self._recorded

    @property
    def batch(self) -> mujoco_batch.Batch:
        """The `mujoco.batch.Batch` that steps the arms (simulation i: arm i)."""
        return self._batch

    def step(self, models: Sequence[mujoco.MjModel], datas: Sequence[mujoco.MjData]) -> StepRecords:
        """One env step of every arm (`models` and `datas` theirs, in row order) from the state
        and inputs its data holds: rollout, final states back into the datas, their final
        stages. Returns the records, row r arm r's (the arrays are reused by the next call:
        copy what you keep)."""
        records = self._records_for(len(datas))
        rows = self._rows
        for model, data, row in zip(models, datas, rows, strict=True):
            mujoco.mj_getState(model, data, row, ROW_STATE)
        again = self._rollout(records, None, None)
        for arm, (model, data, row) in enumerate(zip(models, datas, rows, strict=True)):
            if again is not None and again[arm]:
                self._step_own(model, data, records, arm)
            else:
                mujoco.mj_setState(model, data, row, ROW_STATE)
            self.final_stages(model, data)
        return records

    # ------------------------------------------------------------ resident
    # A vector env keeps its arms' states in the batch's rows between steps (the rows are the
    # truth; each arm's MjData is brought up to date only when someone looks at it: `unload`),
    # so that a step of N arms makes no per-arm call at all.
    def load(self, arm: int, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Take arm `arm`'s state and inputs from its data into its row."""
        mujoco.mj_getState(model, data, self._rows[arm], ROW_STATE)

    def unload(self, arm: int, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Put arm `arm`'s row into its data, with the final stages computed there."""
        mujoco.mj_setState(model, data, self._rows[arm], ROW_STATE)
        self.final_stages(model, data)

    def step_resident(
        self,
        ids: Sequence[int] | None,
        models: Sequence[mujoco.MjModel],
        datas: Sequence[mujoco.MjData],
    ) -> tuple[StepRecords, list[int]]:
        """One env step of the arms `ids` (all when None) from their rows (their inputs written
        there): rollout, then the final stages in the batch (`final_outputs` reads them).
        `models`/`datas` are those arms' (in that order), used only by an arm that steps again
        on its own data (see the module's docs), which then holds its final state. Returns the
        records and those arms' positions in `ids`."""
        count = len(datas)
        records = self._records_for(count)
        batch_ids = None if ids is None else np.asarray(ids, dtype=np.int32)
        rows = self._batch.state if batch_ids is None else self._batch.state[batch_ids]
        before = rows.copy()
        again = self._rollout(records, batch_ids, ids)
        fell_back = [] if again is None else [arm for arm, flag in enumerate(again) if flag]
        for arm in fell_back:
            model, data = models[arm], datas[arm]
            row = arm if ids is None else ids[arm]
            mujoco.mj_setState(model, data, before[arm], ROW_STATE)
            self._step_own(model, data, records, arm)
            mujoco.mj_getState(model, data, self._rows[row], ROW_STATE)
        stage = mujoco.mjtStage.mjSTAGE_ACC if self._joint_torques else mujoco.mjtStage.mjSTAGE_VEL
        self._batch.forward(batch_ids, stage=int(stage))
        return records, fell_back

    def final_outputs(self) -> dict[str, np.ndarray]:
        """The batch's rows and what its last call computed, (arms, ...) each: qpos, qvel, time
        (views of the rows) and site_xpos, site_xmat, qfrc_actuator (after `step_resident`,
        at the final states)."""
        batch = self._batch
        return {
            name: batch.bind(name)
            for name in ("qpos", "qvel", "time", "site_xpos", "site_xmat", "qfrc_actuator")
        }

    def _records_for(self, count: int) -> StepRecords:
        """The arrays to record `count` arms into (made once per count)."""
        records = self._records.get(count)
        if records is None:
            records = StepRecords(
                *(np.zeros((count, self.frame_skip, size)) for size in self._sizes.values())
            )
            self._records[count] = records
            self._outs[count] = {
                item: array
                for item, array in zip(self._sizes, records, strict=True)
                if item in self._recorded
            }
        return records

    def _rollout(
        self, records: StepRecords, batch_ids: np.ndarray | None, ids: Sequence[int] | None
    ) -> list[bool] | None:
        """The rollout of the arms `batch_ids` (all when None) into `records`; returns, per
        arm, whether it must step again on its own data (its warning counters rose, or
        MuJoCo raised an error in it), or None where none must."""
        warnings = self._warnings
        warnings.fill(0)
        out = self._outs[records.state.shape[0]]
        failed: Sequence[int] = ()
        try:
            self._batch.rollout(self.frame_skip, record=self._recorded, ids=batch_ids, out=out)
        except mujoco_batch.SimulationError as error:  # the others ran to completion
            failed = error.ids.tolist()
        if not failed and not warnings.any():  # the usual step
            return None
        warned = warnings.any(axis=1)
        again = (warned if batch_ids is None else warned[batch_ids]).tolist()
        for sim in failed:
            again[sim if ids is None else list(ids).index(sim)] = True
        return again

    def final_stages(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """What `data` holds of a step's final state: mj_step1's stages (kinematics,
        collisions, inertia, with MuJoCo's checks of qpos and qvel) and the actuation stage
        (the actuator forces and joint torques of the controls there); the acceleration
        stage's fields (qacc, constraint forces) are not computed."""
        mujoco.mj_step1(model, data)
        mujoco.mj_fwdActuation(model, data)

    def _step_own(
        self, model: mujoco.MjModel, data: mujoco.MjData, records: StepRecords, arm: int
    ) -> None:
        """The step on the arm's own data (its state before the step), recorded into row
        `arm`: plain mj_steps, so MuJoCo's warnings and resets act as they would anyway."""
        sensors = _SENSORS in self._recorded
        for substep in range(self.frame_skip):
            mujoco.mj_step(model, data)
            mujoco.mj_getState(model, data, records.state[arm, substep], RECORDED_STATE)
            records.qfrc_actuator[arm, substep] = data.qfrc_actuator
            if sensors:
                records.sensordata[arm, substep] = data.sensordata
