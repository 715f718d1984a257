"""Every classical controller keeps to the drives' limits: no joint beyond its velocity limit or
its range at any physics substep (the env's own judgement, `info["joint_velocity_violation"]`,
`info["joint_limit_violation"]`), on each env it applies to, in torque mode.

The seeds are the hardest found (100 episodes on ArmReach-v0, 50 on ArmTrack-v0 and
ArmImpedance-v0, seeds from 0): the episodes with the highest peak speed ratio before the limits
were handled (ik 1.46 on seed 14, osc 5.3 on seed 47 on ArmReach-v0 and 7.4 on seed 5 on
ArmImpedance-v0, ...). Left out: ArmReach-v0 seeds 69 and 96, whose targets lie just above the
floor: the arm's tool plate or link 6 touches the floor on the way (no controller here models
collisions), and the impact can throw a joint past its limit.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import arm_envs  # noqa: F401
from baselines import make_policy
from baselines.classical.common import JointLimits
from baselines.evaluate import run_episode

REACH = ("ArmReach-v0", {"control_mode": "torque"})
TRACK_JOINT = ("ArmTrack-v0", {"control_mode": "torque", "reference": "joint"})
TRACK_TASK = ("ArmTrack-v0", {"control_mode": "torque", "reference": "task"})
IMPEDANCE = ("ArmImpedance-v0", {"control_mode": "torque"})

#: (env, policy, seeds)
CASES = [
    (REACH, "ik", (14, 63)),
    (REACH, "ik_nullspace", (33, 11)),
    (REACH, "joint_trajectory", (28, 6)),
    (REACH, "computed_torque", (88, 70)),
    (REACH, "resolved_rate", (49, 41)),
    (REACH, "resolved_rate_nullspace", (41, 67)),
    (REACH, "impedance", (70, 47)),
    (REACH, "osc", (47, 20)),
    (REACH, "stiff_joint", (78, 76)),
    (TRACK_JOINT, "joint_trajectory", (0, 1)),
    (TRACK_JOINT, "computed_torque", (0, 1)),
    (TRACK_TASK, "resolved_rate_nullspace", (17, 10)),
    (TRACK_TASK, "impedance", (10,)),
    (TRACK_TASK, "osc", (10, 12)),
    (IMPEDANCE, "impedance", (38, 21)),
    (IMPEDANCE, "osc", (5, 13)),
]


@pytest.mark.parametrize(
    ("env_case", "name", "seeds"),
    CASES,
    ids=[f"{env_id}-{kw.get('reference', '')}-{name}" for (env_id, kw), name, _ in CASES],
)
def test_no_joint_velocity_or_range_violation(env_case, name, seeds) -> None:
    env_id, kwargs = env_case
    env = gym.make(env_id, **kwargs)
    policy = make_policy(name, env)
    for seed in seeds:
        infos = run_episode(env, policy, seed=seed, record=False).infos
        peak = max(info["peak_joint_speed_ratio"] for info in infos)
        speed = [i for i, info in enumerate(infos) if info["joint_velocity_violation"]]
        beyond = [i for i, info in enumerate(infos) if info["joint_limit_violation"]]
        assert not speed, f"{name} seed {seed}: too fast at steps {speed[:5]} (peak {peak:.3f})"
        assert not beyond, f"{name} seed {seed}: beyond the range at steps {beyond[:5]}"
        assert peak < 1.0


def test_safety_stop_never_ends_these_episodes() -> None:
    env = gym.make("ArmReach-v0", control_mode="torque", safety_stop=True)
    for name in ("ik", "osc"):
        policy = make_policy(name, env)
        trace = run_episode(env, policy, seed=14, record=False)
        assert not trace.infos[-1].get("safety_stop"), trace.infos[-1].get("safety_stop")
        assert trace.infos[-1]["is_success"]


# ------------------------------------------------------------------ the bounds themselves
@pytest.fixture(scope="module")
def limits() -> JointLimits:
    env = gym.make("ArmReach-v0")
    return make_policy("ik", env).limits


def test_velocity_bounds_shrink_in_front_of_a_range_end(limits: JointLimits) -> None:
    arm_high = limits.high + limits.joint_margin
    middle = 0.5 * (limits.low + limits.high)
    v_lo, v_hi = limits.velocity_bounds(middle)
    np.testing.assert_array_equal(v_hi, limits.velocity)
    np.testing.assert_array_equal(v_lo, -limits.velocity)
    # approaching the (shrunk) upper end: slow enough to stop there at braking_acceleration
    distance = 0.01
    _, v_hi = limits.velocity_bounds(limits.high - distance)
    np.testing.assert_allclose(
        v_hi[0], np.minimum(np.sqrt(2 * limits.braking_acceleration * distance), distance / 0.02)
    )
    # at the end: no speed towards it; past it (inside the margin): back into the range
    assert np.all(limits.velocity_bounds(limits.high)[1] == 0.0)
    v_lo, v_hi = limits.velocity_bounds(0.5 * (limits.high + arm_high))
    assert np.all(v_hi < 0.0) and np.all(v_lo <= v_hi)
    # accelerations: those that reach the velocity bounds within one control period
    dq = 0.5 * limits.velocity
    a_lo, a_hi = limits.acceleration_bounds(middle, dq)
    np.testing.assert_allclose(a_hi, (limits.velocity - dq) / 0.02)
    np.testing.assert_allclose(a_lo, (-limits.velocity - dq) / 0.02)


@pytest.mark.parametrize(
    ("gains", "message"),
    [
        ({"velocity_margin": 1.2}, r"'velocity_margin' must be a positive number at most 1"),
        ({"velocity_margin": 0.0}, r"'velocity_margin' must be a positive number"),
        ({"joint_margin": -0.1}, r"'joint_margin' must be a number of radians in \[0, "),
        ({"joint_margin": 3.0}, r"'joint_margin' must be a number of radians in \[0, "),
        ({"braking_acceleration": "hard"}, r"'braking_acceleration' must be a positive number"),
    ],
)
def test_bad_limit_gains(gains, message) -> None:
    for name in ("ik", "osc"):
        with pytest.raises(ValueError, match=message):
            make_policy(name, gym.make("ArmReach-v0"), **gains)
