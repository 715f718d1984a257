"""The reachable workspace: its radii against sampled configurations, and the refused targets."""

import numpy as np
import pytest

from arm_envs.robot import Arm
from arm_envs.workspace import Workspace
from baselines.reach_analysis import analyse


@pytest.fixture(scope="module")
def arm() -> Arm:
    return Arm.from_xml()


def test_the_radii_bound_every_sampled_configuration_and_are_reached(arm):
    workspace = Workspace.of(arm)
    rng = np.random.default_rng(0)
    low, high = arm.joint_limits.T
    distances = []
    for _ in range(5000):
        q = rng.uniform(low, high)
        if rng.random() < 0.5:  # elbow fully bent: the inner radius' neighbourhood
            q[3] = rng.choice([low[3], high[3]])
        distances.append(np.linalg.norm(arm.fk(q)[0] - workspace.shoulder))
    distances = np.array(distances)
    assert distances.min() >= workspace.inner_radius - 1e-9
    assert distances.min() < workspace.inner_radius + 0.01  # and gets close to it
    assert distances.max() <= workspace.outer_radius + 1e-9
    straight = np.linalg.norm(arm.fk(np.zeros(7))[0] - workspace.shoulder)
    assert straight == pytest.approx(workspace.outer_radius, abs=1e-12)
    np.testing.assert_allclose(workspace.shoulder, [0.0, 0.0, 0.36], atol=1e-12)


@pytest.mark.parametrize(
    ("point", "reason"),
    [
        ([0.5, 0.0, -0.01], "below the floor"),
        ([0.05, 0.05, 0.1], "inside the base"),
        ([2.0, 0.0, 0.4], "beyond the arm's reach"),
        ([0.1, 0.1, 0.45], "inside the workspace's inner hollow"),
    ],
)
def test_refused_points_name_the_reason_as_reach_analysis_does(arm, point, reason):
    workspace = Workspace.of(arm)
    assert reason in workspace.unreachable(np.array(point))
    with pytest.raises(ValueError, match=f"target {point!r}".replace("[", r"\[") + ".*" + reason):
        workspace.check(np.array(point, dtype=float), "target")
    (record,) = analyse(np.array([point], dtype=float))
    assert not record["reachable"] and reason in record["reason"]


def test_a_reachable_point_passes(arm):
    assert Workspace.of(arm).unreachable(np.array([0.5, 0.0, 0.4])) is None
