"""The course's controllers (and OSC) as deterministic policies behind the shared interface."""

from baselines.classical.joint_space import (
    IKController,
    JointTrajectoryController,
    ResolvedRateController,
    StiffJointController,
)
from baselines.classical.task_space import ImpedanceController, OSCController

__all__ = [
    "IKController",
    "ImpedanceController",
    "JointTrajectoryController",
    "OSCController",
    "ResolvedRateController",
    "StiffJointController",
]
