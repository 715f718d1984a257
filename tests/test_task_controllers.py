"""The classical solutions of ArmTrack-v0 and ArmImpedance-v0 meet their measured thresholds.

Measured with `python -m baselines.evaluate --episodes 50 --seed 0` (see the README); these tests
run 5 other episodes each and leave a margin.
"""

import gymnasium as gym
import numpy as np
import pytest

import arm_envs  # noqa: F401
from baselines import make_policy
from baselines.evaluate import episode_metrics, run_episode


def metrics_of(env_id: str, policy_name: str, episodes: int = 5, **env_kwargs) -> dict[str, float]:
    env = gym.make(env_id, **env_kwargs)
    policy = make_policy(policy_name, env)
    base = env.unwrapped
    tolerance = float(getattr(base.task, "return_tolerance", 0.03))
    per_episode = [
        episode_metrics(
            run_episode(env, policy, seed=500 + i, record=False),
            base.dt,
            base.arm.torque_limits,
            tolerance,
        )
        for i in range(episodes)
    ]
    return {key: float(np.mean([m[key] for m in per_episode])) for key in per_episode[0]}


def test_joint_trajectory_tracks_and_computed_torque_does_better():
    pd = metrics_of("ArmTrack-v0", "joint_trajectory", reference="joint")
    ct = metrics_of("ArmTrack-v0", "computed_torque", reference="joint")
    assert pd["joint_error_rms"] < 0.05  # measured 0.028 rad
    assert ct["joint_error_rms"] < 0.005  # measured 0.0016 rad
    assert ct["joint_error_rms"] < 0.2 * pd["joint_error_rms"]
    assert pd["success"] == 1.0 and ct["success"] == 1.0


@pytest.mark.parametrize(
    ("name", "rms_below"),
    [("resolved_rate", 0.003), ("resolved_rate_nullspace", 0.015), ("osc", 0.01)],
)
def test_task_space_tracking(name, rms_below):
    result = metrics_of("ArmTrack-v0", name, reference="task")
    assert result["ee_error_rms"] < rms_below  # measured 0.0008 / 0.0036 / 0.0030 m
    assert result["success"] >= 0.8


def test_impedance_keeps_contact_force_under_the_limit_and_stiff_control_does_not():
    impedance = metrics_of("ArmImpedance-v0", "impedance")
    stiff = metrics_of("ArmImpedance-v0", "stiff_joint")
    limit = gym.make("ArmImpedance-v0").unwrapped.task.force_limit
    assert impedance["peak_contact_force"] < limit  # measured 25.5 N mean, limit 30 N
    assert impedance["success"] >= 0.6
    assert impedance["settle_time"] < 0.5
    assert stiff["peak_contact_force"] > 5 * limit  # measured ~300 N
    assert stiff["success"] == 0.0


@pytest.mark.parametrize(
    ("env_id", "kwargs", "name", "message"),
    [
        ("ArmTrack-v0", {"reference": "task"}, "joint_trajectory", "needs q_ref or a goal"),
        ("ArmTrack-v0", {"reference": "joint"}, "impedance", "needs ee_pos_ref or a goal"),
        ("ArmImpedance-v0", {}, "ik", "needs a goal-conditioned target"),
    ],
)
def test_controller_that_does_not_fit_the_env_says_so(env_id, kwargs, name, message):
    with pytest.raises(ValueError, match=message):
        make_policy(name, gym.make(env_id, **kwargs))


def test_settle_time_metric():
    from baselines.evaluate import settle_times

    infos = [
        {"external_force": f, "position_error": e}
        for f, e in [(0, 0.0), (30, 0.01), (30, 0.05), (0, 0.06), (0, 0.04), (0, 0.02), (0, 0.01)]
    ]
    assert settle_times(infos, dt=0.02, tolerance=0.03) == [pytest.approx(0.04)]
