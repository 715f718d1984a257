"""What the classical controllers share: reading the observation, their own Arm, gains, outputs.

A controller sees only the observation and a model of the arm: its own *nominal* `Arm`, built
from an MJCF file (`model_xml`; by default the bundled iiwa 14 for the bundled scene, else the
env's `xml_file` read from disk again), never the env's compiled model, so that a change to the
simulated arm at run time (a payload, a different damping) is a model error the controller must
cope with, not something it knows. It reads the env's *specification* once (control mode,
control period, observation layout, the task's declared constants), and never touches the env's
simulation while acting.

Controllers act on a batch of env rows at once (see `baselines.policy.ClassicalPolicy`): every
quantity has a leading row axis, the control laws are numpy expressions over all rows, and only
what MuJoCo computes per configuration (kinematics, Jacobian, mass matrix, RNEA, the small
Cholesky solves) runs row by row, in `arm_envs.robot.ArmRows` and `solve_spd`.

A row of a batch equals the same observation predicted alone bit for bit (tests/
test_policy_batching.py): every operation is elementwise, a matrix product per row (stacked
np.matmul, which runs the same product for each row whatever their number) or a MuJoCo call per
row; nothing sums across rows, so no reduction order depends on the batch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import gymnasium as gym
import mujoco
import numpy as np

from arm_envs.robot import IIWA14_XML, SCENE_XML, Arm
from arm_envs.trajectories import PEAK_VELOCITY_FACTOR
from baselines.policy import Batch, ClassicalPolicy


def as_gain(value: object, size: int, name: str) -> np.ndarray:
    """A non-negative finite gain: a number (broadcast) or `size` numbers."""
    try:
        gain = np.array(value, dtype=np.float64)  # a copy: never the caller's array
    except (TypeError, ValueError, OverflowError) as error:
        raise TypeError(
            f"gain {name!r} must be a number or {size} numbers, got {value!r}"
        ) from error
    if gain.ndim == 0:
        gain = np.full(size, float(gain))
    if gain.shape != (size,):
        raise ValueError(
            f"gain {name!r} must be a number or {size} numbers, got shape {gain.shape}"
        )
    if not np.all(np.isfinite(gain)) or np.any(gain < 0) or np.any(gain > MAX_GAIN):
        raise ValueError(
            f"gain {name!r} must be finite, non-negative and at most {MAX_GAIN:g}, "
            f"got {gain.tolist()}"
        )
    return gain


#: Far beyond any useful gain, small enough that products with physical quantities stay finite.
MAX_GAIN = 1e9


def as_positive(value: object, name: str, minimum: float = 0.0, maximum: float = 1e9) -> float:
    """A finite number in (0, maximum] (and >= minimum), or a ValueError naming `name`."""
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not np.isfinite(value)
        or value <= 0
        or value < minimum
        or value > maximum
    ):
        bound = f" in [{minimum:g}, {maximum:g}]" if minimum else f" at most {maximum:g}"
        raise ValueError(f"{name!r} must be a positive number{bound}, got {value!r}")
    return float(value)


def as_duration(value: object, name: str) -> float:
    """A planning duration in seconds: at least a millisecond."""
    return as_positive(value, name, minimum=1e-3)


# ------------------------------------------------------------------ batched linear algebra
def as_row(values: np.ndarray) -> np.ndarray:
    """A per-coordinate constant (n,) as one row (1, n) (a copy): numpy combines it with (R, n)
    arrays at about half the cost of broadcasting an (n,) array."""
    return np.array(values, dtype=np.float64).reshape(1, -1)


def matvec(matrices: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """A[i] @ x[i] for every row: (R, k, n) and (R, n) -> (R, k)."""
    return np.matmul(matrices, vectors[..., np.newaxis])[..., 0]


def matvec_t(matrices: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """A[i].T @ y[i] for every row: (R, k, n) and (R, k) -> (R, n)."""
    return np.matmul(vectors[..., np.newaxis, :], matrices)[..., 0, :]


def gram(jacobians: np.ndarray, damping_identity: np.ndarray) -> np.ndarray:
    """J[i] J[i]^T + damping^2 I for every row (damping_identity = damping^2 I)."""
    product = np.matmul(jacobians, jacobians.transpose(0, 2, 1))
    product += damping_identity
    return product


#: Cholesky pivots below this are clamped (mju_cholFactor's mindiag): a singular system still
#: gets a finite answer instead of an error.
MIN_PIVOT = mujoco.mjMINVAL


def solve_spd(
    matrices: np.ndarray, vectors: np.ndarray, min_pivot: float = MIN_PIVOT
) -> np.ndarray:
    """x[i] = A[i]^-1 b[i] for small symmetric positive-definite A (R, k, k), b (R, k).

    Cholesky per row, by MuJoCo's mju_cholFactor / mju_cholSolve: about 1 us a row, where
    np.linalg.solve costs ~4 us per call in Python overhead (and raises at a singular matrix).
    `matrices` is overwritten by its factors. Pivots below `min_pivot` are raised to it: every
    pivot is at least A's smallest eigenvalue, so where that is >= min_pivot the solve is exact,
    and near a singular A the answer stays bounded.
    """
    vectors = np.ascontiguousarray(vectors)
    out = np.empty_like(vectors)
    for i in range(len(vectors)):
        mujoco.mju_cholFactor(matrices[i], min_pivot)
        mujoco.mju_cholSolve(out[i], matrices[i], vectors[i])
    return out


# ------------------------------------------------------------------ the arm, row by row
# ------------------------------------------------------------------ references
#: The min-jerk profile sigma(s) = 10 s^3 - 15 s^4 + 6 s^5 and its first two derivatives as
#: polynomials: column j holds the coefficients of s^0 .. s^5 of d^j sigma / ds^j.
_PROFILE = np.array(
    [
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 60.0],
        [0.0, 30.0, -180.0],
        [10.0, -60.0, 120.0],
        [-15.0, 30.0, 0.0],
        [6.0, 0.0, 0.0],
    ]
)


class MinJerkRows:
    """One minimum-jerk motion per row (start, goal: (R, d); duration: (R,) s, at most
    `max_duration`), at the control steps k dt since its start, for all rows at once.

    Row i at step k equals `MinJerk(start[i], goal[i], duration[i])(k * dt)` to rounding: the
    time scaling (sigma and its time derivatives) is tabulated per row at planning, for the
    steps until every motion is over, so that a step costs a look-up, a product and a sum; the
    position is start + sigma (goal - start). After the duration: the goal, with exactly zero
    velocity and acceleration.
    """

    def __init__(self, rows: int, dims: int, dt: float, max_duration: float) -> None:
        self.dt = dt
        # From this step on every motion is over (one spare step against rounding).
        self.last = math.ceil(max_duration / dt) + 1
        self.profile = np.zeros((rows, self.last + 1, 3, 1))  # sigma, dsigma/dt, d2sigma/dt2
        self.base = np.zeros((rows, 3, dims))  # (start, 0, 0): position, velocity, acceleration
        self.delta = np.zeros((rows, 1, dims))  # goal - start
        self._rows = np.arange(rows)

    def plan(
        self, rows: np.ndarray, start: np.ndarray, goal: np.ndarray, duration: np.ndarray
    ) -> None:
        """New motions for rows `rows` (durations validated by the caller: 1 ms to max)."""
        steps = np.arange(self.last + 1)
        s = np.minimum(steps * (self.dt / duration[:, np.newaxis]), 1.0)  # (k, steps)
        chain = np.stack([np.ones_like(duration), 1.0 / duration, duration**-2.0], 1)
        # (k, steps, 6) @ (6, 3): the same products for a row planned alone or with others
        profile = np.matmul(s[..., np.newaxis] ** np.arange(6.0), _PROFILE)
        self.profile[rows] = (profile * chain[:, np.newaxis, :])[..., np.newaxis]
        self.base[rows, 0] = start
        self.delta[rows, 0] = goal - start

    def __call__(self, steps: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, acceleration) of every row at its step (R,), each (R, d)."""
        profile = self.profile[self._rows, np.minimum(steps, self.last)]  # (R, 3, 1)
        motion = self.base + profile * self.delta
        return motion[:, 0], motion[:, 1], motion[:, 2]


def planned_durations(
    delta: np.ndarray, max_velocity: np.ndarray, duration: float, max_duration: float
) -> np.ndarray:
    """Per row of delta (R, d): `duration`, lengthened so that the min-jerk peak velocity stays
    within `max_velocity`, capped at `max_duration`."""
    needed = np.max(PEAK_VELOCITY_FACTOR * np.abs(delta) / max_velocity, axis=1)
    return np.minimum(np.maximum(needed, duration), max_duration)


def ee_line_durations(
    start: np.ndarray, goal: np.ndarray, max_speed: float, duration: float, max_duration: float
) -> np.ndarray:
    """Durations of min-jerk straight end-effector lines (R rows of 3-D points), slow enough for
    `max_speed` (m/s)."""
    distance = np.linalg.norm(goal - start, axis=1)[:, np.newaxis]
    return planned_durations(distance, np.array([max_speed]), duration, max_duration)


@dataclass(slots=True)
class Measured:
    """The arm's state as read from a batch of observations (R rows)."""

    q: np.ndarray
    dq: np.ndarray
    ee_pos: np.ndarray


def nominal_model_path(env: gym.Env, model_xml: str | Path | None = None) -> Path:
    """The MJCF file a controller's nominal model comes from.

    `model_xml` where given; else the bundled KUKA LBR iiwa 14 (`arm_envs.robot.IIWA14_XML`)
    when the env runs the bundled scene, else the env's own `xml_file` (the path its user gave,
    read from disk again: the controller never shares the env's compiled model).
    """
    if model_xml is not None:
        if not isinstance(model_xml, (str, Path)):
            raise TypeError(
                "'model_xml' must be the path of an MJCF file (str or Path) or None, "
                f"got {type(model_xml).__name__}"
            )
        return Path(model_xml)
    xml_file = getattr(env.unwrapped, "xml_file", None)
    if xml_file is None or Path(xml_file).resolve() == SCENE_XML.resolve():
        return IIWA14_XML
    return Path(xml_file)


def load_nominal_arm(env: gym.Env, model_xml: str | Path | None = None) -> Arm:
    """The controller's own Arm, from `nominal_model_path(env, model_xml)`, checked against the
    env's specification: one degree of freedom per entry of the observation's q (and of the
    action, in the joint-level control modes), and the env's end-effector site."""
    path = nominal_model_path(env, model_xml)
    base = env.unwrapped
    if not path.is_file():
        raise FileNotFoundError(f"'model_xml': MJCF file not found: {path}")
    ee_site = base.arm.ee_site  # the env's ee_site argument
    try:
        arm = Arm.from_xml(path, ee_site=ee_site)
    except ValueError as error:
        raise ValueError(
            f"'model_xml' must be an MJCF model of the arm alone (hinge/slide joints, a site "
            f"{ee_site!r}); {path}: {error}"
        ) from error
    layout = base.task.observation_layout
    expected: dict[str, int] = {}
    if "q" in layout:
        expected["the observation's q"] = layout["q"].stop - layout["q"].start
    if getattr(base, "control_mode", None) in ("torque", "joint_position"):
        expected["the action"] = int(np.prod(env.action_space.shape))
    wrong = [f"{size} ({what})" for what, size in expected.items() if size != arm.n]
    if wrong or not expected:
        wanted = " and ".join(wrong) or "one per joint (the env's observation has no q)"
        raise ValueError(
            f"'model_xml' must have one degree of freedom per joint of the env: expected "
            f"{wanted}, {path} has {arm.n}"
        )
    return arm


class ArmController(ClassicalPolicy):
    """Base of the classical controllers: observation access and mapping torques to actions.

    Subclasses list the control modes they can drive in `control_modes`; the first is preferred.
    `model_xml` (every classical controller takes it) is the MJCF of the controller's nominal
    model (see `nominal_model_path`); `self.arm` is built from it and is never the env's model.
    """

    control_modes: ClassVar[tuple[str, ...]] = ("torque",)

    def __init__(self, env: gym.Env, model_xml: str | Path | None = None) -> None:
        super().__init__(env)
        base = env.unwrapped
        mode = getattr(base, "control_mode", None)
        if mode not in self.control_modes:
            raise ValueError(
                f"{type(self).__name__} drives control_mode {list(self.control_modes)}, "
                f"the env uses {mode!r}"
            )
        self.control_mode: str = mode
        self.dt = float(base.dt)
        self.layout: dict[str, slice] = dict(base.task.observation_layout)
        self.model_xml: Path = nominal_model_path(env, model_xml)
        self.arm = load_nominal_arm(env, model_xml)
        self.goal_conditioned = isinstance(env.observation_space, gym.spaces.Dict)
        n = self.arm.n
        self.n = n
        self._torque_scale = as_row(1.0 / self.arm.torque_limits)
        self._low = as_row(self.arm.joint_limits[:, 0])
        self._high = as_row(self.arm.joint_limits[:, 1])

    def require_goal_or(self, *fields: str) -> None:
        """Fail at construction (not mid-episode) if the env offers neither a goal nor `fields`."""
        if self.goal_conditioned or any(field in self.layout for field in fields):
            return
        wanted = " or ".join([*fields, "a goal-conditioned target"])
        raise ValueError(
            f"{type(self).__name__} needs {wanted} in the observation; this env's observation "
            f"has {list(self.layout)}"
        )

    # -------------------------------------------------------------- reading
    def vector(self, obs: Batch) -> np.ndarray:
        return obs["observation"] if self.goal_conditioned else obs

    def read(self, obs: Batch, name: str) -> np.ndarray:
        """The named part of every row (R, d): a layout entry, or "target" (the goal)."""
        if name == "target" and self.goal_conditioned:
            return obs["desired_goal"]
        if name not in self.layout:
            raise KeyError(f"this env's observation has no {name!r}; it has {list(self.layout)}")
        return self.vector(obs)[:, self.layout[name]]

    def measure(self, obs: Batch) -> Measured:
        vector = self.vector(obs)
        layout = self.layout
        return Measured(
            q=vector[:, layout["q"]], dq=vector[:, layout["dq"]], ee_pos=vector[:, layout["ee_pos"]]
        )

    # ------------------------------------------------------------- outputs
    def torque_action(self, tau: np.ndarray) -> np.ndarray:
        """Joint torques (N m) as torque-mode actions (clipped to the limits by predict)."""
        return tau * self._torque_scale

    def position_action(self, q_target: np.ndarray) -> np.ndarray:
        """Joint targets as joint_position-mode actions."""
        q_target = np.minimum(np.maximum(q_target, self._low), self._high)
        return 2.0 * (q_target - self._low) / (self._high - self._low) - 1.0
