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
from typing import TYPE_CHECKING, ClassVar, cast

import gymnasium as gym
import mujoco
import numpy as np
from numpy.typing import ArrayLike

from arm_envs.checks import instance, positive_number, real_array, real_number
from arm_envs.robot import IIWA14_XML, SCENE_XML, Arm
from arm_envs.trajectories import PEAK_VELOCITY_FACTOR
from baselines.policy import Batch, ClassicalPolicy

if TYPE_CHECKING:
    from arm_envs.env import ArmEnv


def as_gain(value: float | ArrayLike, size: int, name: str) -> np.ndarray:
    """A non-negative finite gain, at most MAX_GAIN: a number (broadcast) or `size` numbers (a
    fresh array, never the caller's)."""
    label = f"gain {name!r}"
    gain = real_array(label, value, finite=False, copy=True, expected=f"a number or {size} numbers")
    if gain.ndim == 0:
        gain = np.full(size, float(gain))
    if gain.shape != (size,):
        raise ValueError(f"{label} must be a number or {size} numbers, got shape {gain.shape}")
    if not np.all(np.isfinite(gain)) or np.any(gain < 0) or np.any(gain > MAX_GAIN):
        raise ValueError(
            f"{label} must be finite, non-negative and at most {MAX_GAIN:g}, got {gain.tolist()}"
        )
    return gain


#: Far beyond any useful gain, small enough that products with physical quantities stay finite.
MAX_GAIN = 1e9


def as_positive(value: float, name: str, minimum: float = 0.0, maximum: float = 1e9) -> float:
    """A finite number in (0, maximum] (and >= minimum), or a ValueError naming `name`."""
    if minimum:
        expected = f"a positive number in [{minimum:g}, {maximum:g}]"
        return real_number(repr(name), value, low=minimum, high=maximum, expected=expected)
    expected = f"a positive number at most {maximum:g}"
    return positive_number(repr(name), value, high=maximum, expected=expected)


def as_duration(value: float, name: str) -> float:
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


# ------------------------------------------------------------------ the drives' limits
#: Defaults of the limit handling every classical controller shares (configs/controllers.yaml
#: sets them per controller): the fraction of each drive's velocity limit a controller plans and
#: commands up to, the distance (rad) it keeps from each end of a joint's range, and the joint
#: deceleration (rad/s^2) it brakes with in front of a range's end.
VELOCITY_MARGIN = 0.9
JOINT_MARGIN = 0.05
BRAKING_ACCELERATION = 10.0
#: A joint past its margin (inside the margin band) is brought back at this rate (1/s) at most.
RETURN_RATE = 5.0


class JointLimits:
    """The arm's joint range and drive velocity limits as a controller respects them, with margin.

    With v_max = velocity_margin * (the drives' velocity limits), the range [low, high] shrunk by
    `joint_margin` at each end, d_hi = high - q and d_lo = q - low, the joint velocities allowed
    at q are [v_lo, v_hi] with

        v_hi = min(v_max, sqrt(2 a_b d_hi), d_hi / dt)    (d_hi >= 0),
        v_hi = max(RETURN_RATE d_hi, -v_max)              (d_hi < 0: back into the range),

    and v_lo likewise (mirrored): never faster than v_max, and slow enough in front of a range's
    end to stop there braking at `braking_acceleration` a_b (the sqrt: v^2 = 2 a_b d) and
    within one control period (d / dt). The joint accelerations allowed for the next control
    period dt are then [(v_lo - dq) / dt, (v_hi - dq) / dt]: those after which the joint
    velocity is within the bounds, on the controller's model, by the end of the period.

    All arrays are (R, n) rows; every operation is elementwise (a row's bounds do not depend on
    the batch).
    """

    def __init__(
        self,
        arm: Arm,
        dt: float,
        velocity_margin: float = VELOCITY_MARGIN,
        joint_margin: float = JOINT_MARGIN,
        braking_acceleration: float = BRAKING_ACCELERATION,
    ) -> None:
        self.velocity_margin = as_positive(velocity_margin, "velocity_margin", maximum=1.0)
        low, high = arm.joint_limits[:, 0], arm.joint_limits[:, 1]
        half_range = float(np.min(0.5 * (high - low)))
        self.joint_margin = real_number(
            "'joint_margin'",
            joint_margin,
            low=0.0,
            high=half_range,
            high_open=True,
            expected=(
                f"a number of radians in [0, {half_range:g}) (less than half the smallest "
                "joint range)"
            ),
        )
        self.braking_acceleration = as_positive(braking_acceleration, "braking_acceleration")
        self.dt = float(dt)
        #: v_max (1, n), and the shrunk range (1, n)
        self.velocity = as_row(self.velocity_margin * arm.velocity_limits)
        self.low = as_row(low + self.joint_margin)
        self.high = as_row(high - self.joint_margin)
        self._negative_velocity = -self.velocity
        self._two_braking = 2.0 * self.braking_acceleration
        self._rate = 1.0 / self.dt

    def clip_positions(self, q: np.ndarray) -> np.ndarray:
        """q clipped into the shrunk range (a new array)."""
        return np.minimum(np.maximum(q, self.low), self.high)

    def clip_velocities(self, dq: np.ndarray) -> np.ndarray:
        """dq clipped to +-v_max (a new array)."""
        return np.minimum(np.maximum(dq, self._negative_velocity), self.velocity)

    def _towards(self, distance: np.ndarray) -> np.ndarray:
        """The fastest allowed speed towards a range end `distance` (R, n) away (signed: < 0
        means moving away from it, past the end)."""
        ahead = np.maximum(distance, 0.0)
        speed = np.minimum(
            np.minimum(self.velocity, np.sqrt(self._two_braking * ahead)), ahead * self._rate
        )
        return np.maximum(speed + RETURN_RATE * np.minimum(distance, 0.0), self._negative_velocity)

    def velocity_bounds(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(v_lo, v_hi) (R, n) at the joint positions q (R, n); v_lo <= v_hi."""
        v_hi = self._towards(self.high - q)
        v_lo = -self._towards(q - self.low)
        return np.minimum(v_lo, v_hi), v_hi

    def acceleration_bounds(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(a_lo, a_hi) (R, n): the joint accelerations that bring dq within the velocity bounds
        at q by the end of the next control period."""
        v_lo, v_hi = self.velocity_bounds(q)
        return (v_lo - dq) * self._rate, (v_hi - dq) * self._rate

    def limit_torques(
        self,
        tau: np.ndarray,
        mass: np.ndarray,
        passive: np.ndarray,
        q: np.ndarray,
        dq: np.ndarray,
        disturbance: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Torques that keep every joint's acceleration within `acceleration_bounds`, changing
        the torques of the joints that would leave them and of no other: (tau', lambda, ddq'),
        each (R, n), ddq' the joint accelerations expected under tau'.

        On the controller's model a torque tau accelerates the joints by
        ddq = M^-1 (tau - passive) + d (`passive`: c(q, dq) + g(q) + D dq, the torque at zero
        acceleration; `disturbance` d: what the model misses, as `DisturbanceEstimate` gives
        it; None: 0). Where some joints' ddq leaves [a_lo, a_hi], lambda acts on those joints
        alone (S) and brings them to their bound:

            (M^-1)_SS lambda_S = clip(ddq, a_lo, a_hi)_S - ddq_S,   tau' = tau + lambda,

        as a joint's own brake or limit stop would (the other joints move on under tau, and
        under the coupling M^-1 lambda); a joint that this pushes past its own bound joins S
        (at most n rounds). Rows with every joint within its bounds are returned unchanged.
        """
        rhs = tau - passive
        ddq = solve_spd(mass.copy(), rhs)
        if disturbance is not None:
            ddq += disturbance
        a_lo, a_hi = self.acceleration_bounds(q, dq)
        outside = (ddq < a_lo) | (ddq > a_hi)
        change = np.zeros(tau.shape)
        if not np.count_nonzero(outside):
            return tau, change, ddq
        tau = tau.copy()
        ddq = ddq.copy()
        n = tau.shape[1]
        for row in np.flatnonzero(outside.any(axis=1)):
            inverse = np.linalg.inv(mass[row])
            active = outside[row].copy()
            target = np.minimum(np.maximum(ddq[row], a_lo[row]), a_hi[row])
            for _ in range(n):
                index = np.flatnonzero(active)
                torque = np.linalg.solve(
                    inverse[np.ix_(index, index)], target[index] - ddq[row, index]
                )
                moved = ddq[row] + inverse[:, index] @ torque
                beyond = ((moved < a_lo[row]) | (moved > a_hi[row])) & ~active
                if not beyond.any():
                    break
                active |= beyond
                target[beyond] = np.minimum(
                    np.maximum(moved[beyond], a_lo[row, beyond]), a_hi[row, beyond]
                )
            change[row, index] = torque
            ddq[row] = moved
        tau += change
        return tau, change, ddq


#: The share of each control period's new evidence a disturbance estimate takes in (a first-
#: order filter with time constant dt / DISTURBANCE_GAIN - dt: 20 ms at 50 Hz); 1 (the last
#: period's alone) rings at half the control rate against the limiter's one-period braking.
DISTURBANCE_GAIN = 0.5


class DisturbanceEstimate:
    """What the controller's model misses, per joint (a disturbance observer in acceleration
    units): the joint acceleration the arm had over the last control period,
    (dq - dq_last) / dt, less the one the model expected of the torques it was given, filtered,

        d_k = d_{k-1} + DISTURBANCE_GAIN ((dq_k - dq_{k-1}) / dt - expected_{k-1}),

    expected_{k-1} = M^-1 (tau - passive) + d_{k-1}. It holds the unmodelled torques (a
    payload, an external push, a contact, the velocity products a law leaves out) so that
    `JointLimits.limit_torques` bounds what the arm will do rather than what the model alone
    says; 0 at an episode's first step. Rows (R, n), elementwise.
    """

    def __init__(self, rows: int, n: int, dt: float) -> None:
        self.rate = 1.0 / float(dt)
        self.last_dq = np.zeros((rows, n))
        self.expected = np.zeros((rows, n))
        self.estimate = np.zeros((rows, n))
        self.known = np.zeros((rows, 1), dtype=bool)

    def start(self, rows: np.ndarray) -> None:
        """Episodes start in `rows`: nothing known yet."""
        self.known[rows] = False

    def __call__(self, dq: np.ndarray) -> np.ndarray:
        """The estimate at the measured velocities dq (R, n) (updated: call once a step)."""
        innovation = (dq - self.last_dq) * self.rate - self.expected
        self.estimate = np.where(self.known, self.estimate + DISTURBANCE_GAIN * innovation, 0.0)
        return self.estimate

    def record(self, dq: np.ndarray, expected: np.ndarray) -> None:
        """This step's velocities and the model's expected accelerations (with the estimate)."""
        self.last_dq = dq.copy()
        self.expected = expected.copy()
        self.known[:] = True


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
        instance(
            "'model_xml'", model_xml, (str, Path), "the path of an MJCF file (str or Path) or None"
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
    base = cast("ArmEnv", env.unwrapped)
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
    # (the modes with one action per joint)
    if getattr(base, "control_mode", None) in (
        "torque",
        "torque_gravcomp",
        "joint_position",
        "joint_delta",
    ):
        expected["the action"] = int(np.prod(cast(gym.spaces.Box, env.action_space).shape))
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
    `velocity_margin`, `joint_margin` and `braking_acceleration` (every classical controller
    takes them) set `self.limits`, the drives' limits the controller keeps to (`JointLimits`).
    """

    control_modes: ClassVar[tuple[str, ...]] = ("torque",)

    def __init__(
        self,
        env: gym.Env,
        model_xml: str | Path | None = None,
        velocity_margin: float = VELOCITY_MARGIN,
        joint_margin: float = JOINT_MARGIN,
        braking_acceleration: float = BRAKING_ACCELERATION,
    ) -> None:
        super().__init__(env)
        base = cast("ArmEnv", env.unwrapped)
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
        self.limits = JointLimits(
            self.arm, self.dt, velocity_margin, joint_margin, braking_acceleration
        )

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
        # (goal_conditioned: obs is a dict of arrays, else an array)
        return obs["observation"] if self.goal_conditioned else obs  # type: ignore[return-value]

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
        """Joint targets as joint_position-mode actions, within the range shrunk by the joint
        margin (`self.limits`)."""
        q_target = self.limits.clip_positions(q_target)
        return 2.0 * (q_target - self._low) / (self._high - self._low) - 1.0
