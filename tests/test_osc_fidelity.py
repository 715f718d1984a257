"""OSC on its nominal model: the task acceleration it commands is the one the arm gets.

The env runs the bundled scene, so the simulated arm is the controller's nominal model. At every
control step, before stepping, the test copies the env's state into a scratch MjData, writes the
policy's torques into ctrl and runs mj_forward: the site acceleration at the instant the torque
starts to act is then a = J qacc + Jdot qvel (position and angular rows, from MuJoCo directly;
implicitfast does not change mj_forward's qacc, and the armature is part of M). OSC commands
ddx_cmd (`last_reference()["ddx_cmd"]`); with the Jdot dq term they agree to rounding, without it
they do not. Where OSC's joint-limit handling changed the torques (`last_reference()["limited"]`:
a joint would have left its velocity or range bounds), ddx_cmd is the command as limited, and the
comparison is with that one; the comparison of the two variants with each other leaves those steps
out (each was limited its own way).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import arm_envs  # noqa: F401
from arm_envs.robot import SCENE_XML, Arm, ArmRows
from baselines import make_policy
from baselines.classical.task_space import SINGULARITY_FLOOR

#: (env id, env kwargs, orientation)
CASES = [
    ("ArmReach-v0", {"control_mode": "torque"}, "hold"),
    ("ArmTrack-v0", {"control_mode": "torque", "reference": "task"}, "hold"),
    ("ArmReach-v0", {"control_mode": "torque"}, "free"),
]
SEEDS = range(5)
#: a command below this norm (m/s^2 and rad/s^2) is not compared (its relative error is noise)
TINY_COMMAND = 0.1


class AchievedAcceleration:
    """J qacc + Jdot qvel at the env's current state under given joint torques (scratch data)."""

    def __init__(self, base: gym.Env) -> None:
        self.base = base
        self.model = base.model
        self.scratch = mujoco.MjData(self.model)
        self.site = base.arm.site_id
        self.body = int(self.model.site_bodyid[self.site])
        nv = self.model.nv
        self.jac = np.zeros((6, nv))
        self.jac_dot = np.zeros((6, nv))
        self.mass = np.zeros((nv, nv))

    def __call__(self, torques: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(acceleration [linear; angular] (6,), Jdot qvel (6,)); refreshes the scratch state."""
        model, data = self.model, self.scratch
        mujoco.mj_copyData(data, model, self.base.data)
        data.ctrl[:] = torques
        mujoco.mj_forward(model, data)
        mujoco.mj_jacSite(model, data, self.jac[:3], self.jac[3:], self.site)
        point = data.site_xpos[self.site]
        mujoco.mj_jacDot(model, data, self.jac_dot[:3], self.jac_dot[3:], point, self.body)
        drift = self.jac_dot @ data.qvel
        return self.jac @ data.qacc + drift, drift

    def smallest_inverse_inertia(self, rows: int) -> float:
        """The smallest eigenvalue of J M^-1 J^T (the task's rows) at the scratch state."""
        mujoco.mj_fullM(self.model, self.scratch, self.mass)
        jac = self.jac[:rows]
        return float(np.linalg.eigvalsh(jac @ np.linalg.solve(self.mass, jac.T))[0])


def run_and_compare(env_id: str, kwargs: dict, orientation: str) -> dict[str, np.ndarray]:
    env = gym.make(env_id, **kwargs)
    base = env.unwrapped
    assert Path(base.xml_file) == SCENE_XML  # the sim is the nominal model
    policy = make_policy("osc", env, orientation=orientation)
    without = make_policy("osc", env, orientation=orientation, jacobian_dot=False)
    achieved = AchievedAcceleration(base)
    torque_scale = base.arm.torque_limits
    errors, errors_without, drift_ratio = [], [], []
    skipped = {"constraint": 0, "saturated": 0, "tiny": 0, "singular": 0}
    limited_steps = 0
    for seed in SEEDS:
        observation, _ = env.reset(seed=seed)
        done = False
        while not done:
            action, _ = policy.predict(observation)
            other, _ = without.predict(observation)
            reference = policy.last_reference(0)
            command = reference["ddx_cmd"]
            limited = bool(reference["limited"] or without.last_reference(0)["limited"])
            rows = len(command)
            assert rows == (3 if orientation == "free" else 6)
            accel, drift = achieved(action.astype(np.float64) * torque_scale)
            constrained = achieved.scratch.nefc > 0
            singular = achieved.smallest_inverse_inertia(rows) < SINGULARITY_FLOOR
            accel_without, _ = achieved(other.astype(np.float64) * torque_scale)
            norm = np.linalg.norm(command)
            if constrained:  # joint limit or contact: not the free-space dynamics OSC inverts
                skipped["constraint"] += 1
            elif np.max(np.abs(action)) >= 1.0 or np.max(np.abs(other)) >= 1.0:
                skipped["saturated"] += 1
            elif norm < TINY_COMMAND:
                skipped["tiny"] += 1
            elif singular:  # Lambda bounded there by design
                skipped["singular"] += 1
            else:
                errors.append(np.linalg.norm(accel[:rows] - command) / norm)
                if limited:
                    limited_steps += 1
                else:
                    errors_without.append(np.linalg.norm(accel_without[:rows] - command) / norm)
                    drift_ratio.append(np.linalg.norm(drift[:rows]) / norm)
            observation, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
    return {
        "errors": np.array(errors),
        "errors_without": np.array(errors_without),
        "drift_ratio": np.array(drift_ratio),
        "skipped": skipped,
        "limited_steps": limited_steps,
    }


@pytest.mark.parametrize(("env_id", "kwargs", "orientation"), CASES)
def test_osc_achieves_the_commanded_task_acceleration(env_id, kwargs, orientation) -> None:
    result = run_and_compare(env_id, kwargs, orientation)
    errors, without = result["errors"], result["errors_without"]
    assert len(errors) >= 200, result["skipped"]
    # with Jdot dq: the commanded acceleration to rounding (measured max 1e-5, the float32
    # action's rounding)
    assert errors.max() < 0.01, f"max relative error {errors.max():.3g}"
    # without it the arm accelerates by Jdot dq less than commanded: far off at speed
    # (measured max 9-23, median 0.5-1.2)
    assert without.max() > 1.0
    assert np.median(without) > 0.1
    # ... which is the Jdot dq term itself
    np.testing.assert_allclose(without, result["drift_ratio"], rtol=0.02, atol=1e-3)


def test_jacobian_dot_matches_finite_differences() -> None:
    arm = Arm.from_xml()
    rng = np.random.default_rng(4)
    q = rng.uniform(-1.5, 1.5, size=(4, arm.n))
    dq = rng.normal(size=(4, arm.n))
    rows = ArmRows(arm, angular=True, jacobian_dot=True)(q, dq)
    three = ArmRows(arm, jacobian_dot=True)(q, dq)
    h = 1e-6
    for i in range(len(q)):
        jdot = arm.jacobian_dot(q[i], dq[i])
        numeric = (arm.jacobian(q[i] + h * dq[i]) - arm.jacobian(q[i] - h * dq[i])) / (2 * h)
        np.testing.assert_allclose(jdot, numeric, rtol=0, atol=1e-7 * np.abs(numeric).max())
        np.testing.assert_allclose(rows.jacobian_dot_dq[i], jdot @ dq[i], rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(three.jacobian_dot_dq[i], rows.jacobian_dot_dq[i, :3])
        np.testing.assert_array_equal(rows.jacobian[i], arm.jacobian(q[i]))
        np.testing.assert_array_equal(rows.rotation[i], arm.fk(q[i])[1])
