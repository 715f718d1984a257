"""Inverse kinematics: damped least squares with joint limits, a nullspace posture and restarts.

The course's update, iterated from a start configuration until the end-effector error is within
tolerance::

    dq = J^T (J J^T + lambda I)^-1 e                                   (damped least squares)
    dq += (I - J^+ J) posture_gain (posture - q)                       (optional nullspace term)

with `e` the position error (3-D) or the position and orientation error (6-D, the rotation as a
world-frame rotation vector), J^+ = J^T (J J^T)^-1, and the joint step limited to `max_step`.
The damping lambda = damping + error_damping |e|^2 grows with the error (Levenberg-Marquardt
with the squared error as damping, as in Sugihara's IK, IEEE T-RO 2011): far from the target the
step leans towards the gradient J^T e and stays where the linearisation holds, near it the update
is Gauss-Newton and converges quadratically. With error_damping 0.15 against 0 (plain DLS) the
solves from HOME_QPOS below take 5.8 instead of 6.4 updates on average (95th percentile 8
instead of 11) and need no restarts (6 in 1000 did), and the attempts at unreachable targets end
at least as near them.

Joint limits: every iterate is clipped into `arm.joint_limits`, and a joint that a step clipped
is held at its limit (its Jacobian column left out of the solve) while the error still pushes it
outwards, so that the other joints take the full step instead of one that clipping cuts short
on every iteration. When an attempt stalls anyway (a local minimum, or a solution branch that
the limits rule out), the solve restarts from seeded random configurations: results are
deterministic for a given `seed`, and a target solved by the first attempt is never affected by
the restarts. Collisions (the floor, the arm's own links) are not modelled.

The options (tolerances, damping, step, restarts, seed) are one frozen `IKOptions`, validated
when made: `IKSolver` and an `options=` argument validate them once, keywords to `solve_ik` on
each call. Only `solve_ik` / `solve_ik_batch` / `IKSolver` validate their arguments; the inner
loop calls MuJoCo directly on the arm's own `MjData` with preallocated buffers (it overwrites
`arm.data`, never an env's), and solves the small SPD system by Cholesky (MuJoCo's
mju_cholFactor / mju_cholSolve), which is np.linalg.solve's answer at about a fifth of its
per-call cost.

Measured on 1000 random reachable targets from HOME_QPOS (benchmarks/bench_ik.py, 2 cores):
position IK to 1e-4 m 100 % in ~0.05 ms median (6 updates of ~7 us), full pose to 1e-5 m /
1e-4 rad 100 % in ~0.12 ms median (8 updates); mink + daqp takes ~6x as long for position IK,
~5x for full poses, and fails more often.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Mapping
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from arm_envs.checks import instance, integer, non_negative_number, positive_number, real_array
from arm_envs.numeric import clip
from arm_envs.robot import HOME_QPOS, Arm

__all__ = [
    "DEFAULT_OPTIONS",
    "BatchIKResult",
    "IKOptions",
    "IKResult",
    "IKSolver",
    "solve_ik",
    "solve_ik_batch",
]

#: Rotation matrices must satisfy max|R^T R - I| <= this, and det(R) > 0.
ORTHONORMAL_TOL = 1e-6
#: A solve counts as stalled when its best error has not shrunk by this factor ...
_STALL_FACTOR = 0.9
#: ... within this many iterations; it then restarts instead of using up `max_iters`.
_STALL_PATIENCE = 10
#: Position errors longer than this (m) enter the step scaled down to it (the arm reaches ~1 m),
#: which keeps the linear algebra finite for absurdly far targets.
_FAR = 1e3
#: Pivot floor of the Cholesky factor of J J^T (m^2) for the nullspace projector at singularities.
_NULL_MINDIAG = 1e-12


@dataclass(frozen=True)
class IKResult:
    """The outcome of one IK solve.

    Attributes:
        q: the joint configuration (n,), always within `arm.joint_limits`. When the solve did not
            converge it is the closest configuration found (see `solve_ik`).
        converged: whether `error <= tol` (and `rotation_error <= rot_tol` for a full pose).
        error: the position residual |target - fk(q).position| in metres.
        iterations: DLS updates taken, summed over all attempts (0 if q0 already solves it).
        rotation_error: the angle of the rotation from fk(q) to the target orientation in rad;
            NaN when no orientation was requested (it was not measured, not zero).
        restarts: random restarts used (0 when the first attempt from q0 succeeded).
    """

    q: np.ndarray
    converged: bool
    error: float
    iterations: int
    rotation_error: float = math.nan
    restarts: int = 0


@dataclass(frozen=True)
class BatchIKResult:
    """The outcomes of `solve_ik_batch`, one row per target (same meaning as `IKResult`)."""

    q: np.ndarray  # (N, n)
    converged: np.ndarray  # (N,) bool
    error: np.ndarray  # (N,) metres
    iterations: np.ndarray  # (N,) int
    rotation_error: np.ndarray  # (N,) rad, NaN where no orientation was requested
    restarts: np.ndarray  # (N,) int

    def __len__(self) -> int:
        return len(self.converged)

    def __getitem__(self, i: int) -> IKResult:
        return IKResult(
            q=self.q[i].copy(),
            converged=bool(self.converged[i]),
            error=float(self.error[i]),
            iterations=int(self.iterations[i]),
            rotation_error=float(self.rotation_error[i]),
            restarts=int(self.restarts[i]),
        )

    @property
    def success_rate(self) -> float:
        return float(np.mean(self.converged)) if len(self) else math.nan


# ------------------------------------------------------------------------------ options
def _positive(name: str, value: object) -> float:
    # (`type(...) is` first: the common case, a float, in ~50 ns; an option may be given on
    # every call)
    if type(value) is float and 0.0 < value < math.inf:
        return value
    return positive_number(name, value, expected="a positive finite number")


def _non_negative(name: str, value: object) -> float:
    if type(value) is float and 0.0 <= value < math.inf:
        return value
    return non_negative_number(name, value, expected="a non-negative finite number")


def _at_least_one(name: str, value: object) -> int:
    if type(value) is int and value >= 1:
        return value
    return integer(name, value, low=1)


def _count(name: str, value: object) -> int:
    if type(value) is int and value >= 0:
        return value
    return integer(name, value, low=0)


def _seed(name: str, value: object) -> int:
    if type(value) is int and value >= 0:
        return value
    return integer(name, value, low=0, expected="a non-negative integer")


#: The check of each option (see IKOptions), in the order of its fields.
_CHECKS = {
    "tol": _positive,
    "rot_tol": _positive,
    "max_iters": _at_least_one,
    "damping": _positive,
    "error_damping": _non_negative,
    "max_step": _positive,
    "posture_gain": _positive,
    "restarts": _count,
    "seed": _seed,
}


@dataclass(frozen=True)
class IKOptions:
    """The options of an IK solve, validated when made and immutable after.

    `solve_ik`, `solve_ik_batch` and `IKSolver` take them as `options=IKOptions(...)` or as
    keywords (`solve_ik(arm, target, tol=1e-5)`: the fields below, over `options` where both
    are given). Numbers are stored as Python floats and ints (a numpy scalar is converted).

    Attributes:
        tol: the position tolerance, metres (positive).
        rot_tol: the rotation tolerance, rad (positive; only with an orientation).
        max_iters: DLS updates per attempt (an integer >= 1).
        damping: the least damping, m^2 (rad^2 for the rotation rows), which is what remains
            as the error vanishes (positive). Small, so that solves near a singularity (a
            straight elbow) still converge fast: with 1e-4 such full-pose solves crawl, and
            0.1 % of random poses failed; with 1e-6, none in 5000.
        error_damping: the damping added per squared error, error_damping |e|^2 (|e| in m,
            with the rotation rows' rad; non-negative); 0 gives plain DLS with `damping`. 0.15
            took the fewest updates on random targets while keeping the residuals on
            unreachable ones (0.1: a little fewer updates but ~1 cm farther from targets beyond
            reach; 0.3 and more: more updates).
        max_step: the largest joint step per update (Euclidean norm over joints), rad
            (positive).
        posture_gain: the nullspace gain per update (positive; only with a posture).
        restarts: random restarts after a failed attempt from q0 (an integer >= 0; 0: none).
        seed: seeds the restart configurations (a non-negative integer).

    Raises:
        ValueError: a non-positive or non-finite tol, rot_tol, damping, max_step or
            posture_gain, a negative or non-finite error_damping, or a bad max_iters, restarts
            or seed (bools are not numbers here); the message names the option, what it must
            be and what was given.
    """

    tol: float = 1e-4
    rot_tol: float = 1e-4
    max_iters: int = 100
    damping: float = 1e-6
    error_damping: float = 0.15
    max_step: float = 1.5
    posture_gain: float = 0.5
    restarts: int = 20
    seed: int = 0

    def __post_init__(self) -> None:
        fields = self.__dict__  # (a frozen dataclass: set its fields through its __dict__)
        for name, check in _CHECKS.items():
            fields[name] = check(name, fields[name])

    def replace(self, **changes: float) -> IKOptions:
        """These options with `changes` (fields by name), validated; `self` without changes.

        Raises TypeError for a name that is not an option (as a misspelt keyword argument
        would), naming it and the valid ones, and ValueError for a bad value (see the class).
        """
        return self._replaced(changes) if changes else self

    def _replaced(self, changes: Mapping[str, object]) -> IKOptions:
        # Only the changes are checked (self is valid), into a copy of the fields made without
        # __init__: ~0.5 us for one change, where IKOptions(**fields) checks all nine in ~2.5 us
        # (an option given on every call, as in `solve_ik(arm, target, restarts=0)`).
        options = object.__new__(IKOptions)
        fields = options.__dict__
        fields.update(self.__dict__)
        try:
            for name, value in changes.items():
                fields[name] = _CHECKS[name](name, value)
        except KeyError:
            unknown = sorted(str(key) for key in changes if key not in _CHECKS)
            if not unknown:
                raise  # (from a check: not a misspelt name)
            raise TypeError(f"unknown IK option(s) {unknown}; valid: {list(_CHECKS)}") from None
        return options


#: The options of a call that gives none (an immutable constant, not a cache).
DEFAULT_OPTIONS = IKOptions()


def _options(options: IKOptions | None, changes: Mapping[str, object]) -> IKOptions:
    """The options of a call: `options` (None: the defaults) with the keyword `changes`."""
    if options is None:
        options = DEFAULT_OPTIONS
    elif type(options) is not IKOptions:
        instance("options", options, IKOptions, "an arm_envs.ik.IKOptions or None")
    return options._replaced(changes) if changes else options


# ------------------------------------------------------------------------------ validation
def _rotation(value: ArrayLike, name: str) -> np.ndarray:
    matrix = real_array(name, value, (3, 3), expected="a 3x3 rotation matrix", restate=True)
    largest = float(np.abs(matrix).max())
    if largest > 1.0 + ORTHONORMAL_TOL:  # (checked first: R^T R could overflow)
        raise ValueError(
            f"{name} must be a rotation matrix (orthonormal, det +1), whose entries lie in "
            f"[-1, 1]: got an entry of magnitude {largest:.6g}"
        )
    deviation = float(np.max(np.abs(matrix.T @ matrix - np.eye(3))))
    if deviation > ORTHONORMAL_TOL or np.linalg.det(matrix) <= 0:
        raise ValueError(
            f"{name} must be a rotation matrix (orthonormal, det +1): got max|R^T R - I| = "
            f"{deviation:.3g}, det = {np.linalg.det(matrix):.6g}"
        )
    return matrix


def _check_arm(arm: Arm) -> Arm:
    if type(arm) is Arm:
        return arm
    return instance("arm", arm, Arm, "an arm_envs.robot.Arm")


# ------------------------------------------------------------------------------ the solver
class _Solver:
    """Preallocated buffers and the DLS loop for one arm; its inputs are already validated.

    One per (arm, position-only / full pose) is cached: building the buffers costs about as much
    as two iterations, and a solve takes only a handful of iterations.
    """

    def __init__(self, arm: Arm, pose: bool) -> None:
        # No reference to `arm` itself: the cache's weak key would never be released.
        self.model, self.data, self.site = arm.model, arm.data, arm.site_id
        n = arm.n
        self.pose = pose
        k = 6 if pose else 3
        self.jac = np.zeros((k, n))  # rows [linear; angular], filled in place by mj_jacSite
        self.jacp = self.jac[:3]  # row slices of a C-ordered array: contiguous, as MuJoCo needs
        self.jacr = self.jac[3:] if pose else None
        self.err = np.zeros(k)  # [position error; world-frame rotation error (axis * angle)]
        self.err_pos = self.err[:3]
        self.err_rot = self.err[3:]
        self.eye = np.eye(k).reshape(k * k)  # flat, as MuJoCo's vector functions take it
        self.gram = np.zeros((k, k))  # J J^T + lambda I, then its Cholesky factor
        self.gram_flat = self.gram.reshape(k * k)  # (a view)
        self.gram_null = np.zeros((k, k))  # J J^T, then its Cholesky factor (nullspace term)
        self.x = np.zeros(k)
        self.y = np.zeros(k)
        self.jz = np.zeros(k)
        self.dq = np.zeros(n)
        self.z = np.zeros(n)
        self.best_q = np.zeros(n)
        self.q_free = np.zeros(n)  # the iterate plus the step, before clipping to the limits
        # Joints held at a limit: side +1 at the upper, -1 at the lower limit, 0 when free.
        self.side = np.zeros(n)
        # Float masks (a product with a bool mask costs ~5x as much, for the cast):
        self.held = np.zeros(n)  # 1.0 for a held joint that the error still pushes outwards
        self.free = np.ones(n)  # 1.0 for a free joint, 0.0 for a held one
        self.grad = np.zeros(n)
        self.posture_buf = np.zeros(n)
        self.quat_site = np.zeros(4)
        self.quat_target = np.zeros(4)
        self.rot_local = np.zeros(3)
        self.target = np.zeros(3)
        # The iterate lives in the arm's own qpos, where mj_kinematics reads it (no copy in per
        # iteration); these are views of the MjData buffers, valid while the solver holds it.
        self.qpos = self.data.qpos
        self.xpos = self.data.site_xpos[self.site]
        self.xmat = self.data.site_xmat[self.site]
        self.params: IKOptions = DEFAULT_OPTIONS
        self.posture: np.ndarray | None = None
        self.limits: np.ndarray | None = None
        self.lo = self.hi = np.zeros(n)

    def configure(self, arm: Arm, params: IKOptions, posture: np.ndarray | None) -> None:
        self.params = params
        # The limits are a public attribute of the arm: follow a new array assigned to it (the
        # views below see changes made in place).
        limits = arm.joint_limits
        if limits is not self.limits:
            self.limits = limits
            self.lo, self.hi = limits[:, 0], limits[:, 1]
        if posture is None:
            self.posture = None
        else:
            # A posture outside the limits only pulls joints into them: use the nearest inside.
            clip(posture, self.lo, self.hi, out=self.posture_buf)
            self.posture = self.posture_buf

    def set_target(self, target: np.ndarray, orientation: np.ndarray | None) -> None:
        self.target[:] = target
        if orientation is not None:
            mujoco.mju_mat2Quat(self.quat_target, orientation.reshape(9))

    def solve(self, q0: np.ndarray) -> IKResult:
        """Attempt from q0 (clipped into the limits), then seeded random restarts if it fails."""
        p = self.params
        best = self._attempt(q0, p.max_iters)
        iterations = best[3]
        restarts = 0
        if not best[4] and p.restarts:
            # Created only now: most solves never need it, and it costs ~10 us.
            rng = np.random.default_rng(p.seed)
            # Restart samples: uniform within the limits; an unlimited joint samples [-pi, pi].
            low = np.where(np.isfinite(self.lo), self.lo, -np.pi)
            high = np.where(np.isfinite(self.hi), self.hi, np.pi)
            for attempt in range(1, p.restarts + 1):
                restarts = attempt
                result = self._attempt(rng.uniform(low, high), p.max_iters)
                iterations += result[3]
                if result[4] or result[0] < best[0]:
                    best = result
                if result[4]:
                    break
        _, pos_err, rot_err, _, converged, q_best = best
        # (positional: ~0.3 us less than keywords for a frozen dataclass)
        return IKResult(
            q_best, converged, pos_err, iterations, rot_err if self.pose else math.nan, restarts
        )

    def _attempt(
        self, q0: np.ndarray, max_iters: int
    ) -> tuple[float, float, float, int, bool, np.ndarray]:
        """Iterate DLS from q0 clipped into the limits (q0 itself is not modified; the iterate
        lives in the arm's qpos).

        Returns (metric, position error, rotation error, iterations, converged, q) of the best
        iterate, where metric = max(error / tol, rotation_error / rot_tol) ranks iterates.
        """
        # Locals: an attribute look-up costs ~30 ns, an iteration ~6 us.
        m, d, site = self.model, self.data, self.site
        p = self.params
        tol, rot_tol, max_step = p.tol, p.rot_tol, p.max_step
        damping, error_damping = p.damping, p.error_damping
        lo, hi = self.lo, self.hi
        jac, jacp, jacr = self.jac, self.jacp, self.jacr
        err, err_pos, err_rot = self.err, self.err_pos, self.err_rot
        gram, gram_flat, gram_null, eye = self.gram, self.gram_flat, self.gram_null, self.eye
        x, y, dq = self.x, self.y, self.dq
        pose, posture, gain, z, jz = self.pose, self.posture, p.posture_gain, self.z, self.jz
        target, quat_site, quat_target = self.target, self.quat_site, self.quat_target
        rot_local = self.rot_local
        q, xpos, xmat = self.qpos, self.xpos, self.xmat  # q: the iterate, in the arm's qpos
        best_q, q_free, side, grad = self.best_q, self.q_free, self.side, self.grad
        held, free = self.held, self.free
        clip(q0, lo, hi, out=q)
        side.fill(0.0)
        locked: bool | np.bool = False  # whether some joint is held at a limit (side != 0)
        best = best_pos = best_rot = math.inf
        stall_ref, stall_since = math.inf, 0
        k = 0
        for k in range(max_iters + 1):  # k: the updates taken so far
            mujoco.mj_kinematics(m, d)
            np.subtract(target, xpos, out=err_pos)
            pos_err = mujoco.mju_norm3(err_pos)
            if pos_err > _FAR:
                # Absurdly far (|target| up to 1e308): the exact, overflow-free distance for the
                # report, and an error of the same direction but _FAR long for the step.
                pos_err = math.hypot(*err_pos)
                err_pos *= _FAR / pos_err
            if pose:
                # World-frame rotation vector: R_site log(q_site^-1 q_target) = axis * angle.
                mujoco.mju_mat2Quat(quat_site, xmat)
                mujoco.mju_subQuat(rot_local, quat_target, quat_site)
                mujoco.mju_mulMatVec3(err_rot, xmat, rot_local)
                rot_err = mujoco.mju_norm3(err_rot)
                metric = max(pos_err / tol, rot_err / rot_tol)
            else:
                rot_err = 0.0
                metric = pos_err / tol
            if metric < best or k == 0:  # (k == 0: the metric may be inf for huge errors)
                best, best_pos, best_rot = metric, pos_err, rot_err
                best_q[...] = q
            if metric <= 1.0:
                return best, best_pos, best_rot, k, True, best_q.copy()
            if k == max_iters:
                break
            # Stalled (blocked by a limit, or in a local minimum): stop early so that the caller
            # restarts, rather than spend the remaining iterations here.
            if best < stall_ref * _STALL_FACTOR:
                stall_ref, stall_since = best, k
            elif k - stall_since >= _STALL_PATIENCE:
                if posture is None:
                    break
                # The posture is the secondary objective: where its pull holds the task back
                # (typically by pressing a joint into its limit), drop it and finish the task
                # from this posture-shaped configuration.
                posture = None
                stall_ref, stall_since = best, k

            mujoco.mj_comPos(m, d)  # cdof and subtree_com, which mj_jacSite needs
            mujoco.mj_jacSite(m, d, jacp, jacr, site)
            if locked:
                # Joints held at a limit stay out of the solve while the error gradient J^T e
                # still pushes them outwards; the rest then take a full step, instead of a step
                # that clipping cuts short on every iteration (slow, and it stalls).
                mujoco.mju_mulMatTVec(grad, jac, err)
                grad *= side  # > 0 where a held joint is still pushed outwards
                np.greater(grad, 0.0, out=held)
                side *= held  # release the others
                locked = np.count_nonzero(held) > 0
                if locked:
                    np.subtract(1.0, held, out=free)
                    jac *= free
            # J J^T + lambda I is a small (3x3 or 6x6) SPD system, solved by Cholesky: the same
            # solve as np.linalg.solve(gram, err), but ~0.5 us instead of ~3.5 us of numpy
            # overhead per call, which would be half of an iteration. (MuJoCo's products of a
            # matrix with its transpose cost about half of np.dot's with a transposed view.)
            mujoco.mju_mulMatMatT(gram, jac, jac)
            if posture is not None:
                gram_null[:] = gram
            # lambda = damping + error_damping |e|^2, with the error the step uses (at most _FAR)
            squared_error = min(pos_err, _FAR) ** 2 + rot_err * rot_err
            mujoco.mju_addToScl(gram_flat, eye, damping + error_damping * squared_error)
            mujoco.mju_cholFactor(gram, mujoco.mjMINVAL)
            mujoco.mju_cholSolve(x, gram, err)
            mujoco.mju_mulMatTVec(dq, jac, x)  # dq = J^T (J J^T + lambda I)^-1 e
            if posture is not None:
                # dq += (I - J^+ J) z with z = gain (posture - q). J^+ = J^T (J J^T)^-1 is the
                # undamped pseudo-inverse: the damped one leaks damping (J J^T)^-1 J z into the
                # task on every update, and the error stalls where that balances the correction
                # (about 1e-2 m at damping 1e-4).
                np.subtract(posture, q, out=z)
                z *= gain
                if locked:
                    z *= free
                mujoco.mju_mulMatVec(jz, jac, z)
                mujoco.mju_cholFactor(gram_null, _NULL_MINDIAG)
                mujoco.mju_cholSolve(y, gram_null, jz)
                dq += z
                mujoco.mju_mulMatTVec(z, jac, y)
                dq -= z
            # Limit the joint step (Euclidean norm, rad): the linearisation holds only locally,
            # and near a singularity the DLS step can be large.
            step = mujoco.mju_norm(dq)
            if not step <= max_step:  # (also true for NaN)
                if not math.isfinite(step):
                    break  # overflow with an absurdly small damping: keep the best iterate
                dq *= max_step / step
            np.add(q, dq, out=q_free)
            clip(q_free, lo, hi, out=q)
            np.subtract(q_free, q, out=z)  # nonzero where the step was clipped
            if np.count_nonzero(z):
                # Hold the clipped joints at their limits from the next iteration on.
                side += np.sign(z)
                locked = True
        return best, best_pos, best_rot, k, False, best_q.copy()


_SOLVERS: weakref.WeakKeyDictionary[Arm, dict[bool, _Solver]] = weakref.WeakKeyDictionary()


def _configured(
    solvers: dict[bool, _Solver],
    arm: Arm,
    pose: bool,
    options: IKOptions,
    posture: np.ndarray | None,
) -> _Solver:
    """The solver in `solvers` for position-only or full-pose IK on `arm`, set up for this call
    (made or remade when missing or built on another model or MjData)."""
    solver = solvers.get(pose)
    if solver is None or solver.data is not arm.data or solver.model is not arm.model:
        solver = solvers[pose] = _Solver(arm, pose)
    solver.configure(arm, options, posture)
    return solver


def _solve(
    arm: Arm,
    options: IKOptions,
    solvers: dict[bool, _Solver],
    target: ArrayLike,
    q0: ArrayLike | None,
    posture: ArrayLike | None,
    orientation: ArrayLike | None,
) -> IKResult:
    """One solve with validated options: `solve_ik` and `IKSolver.solve`."""
    # (Read, never kept: set_target copies the target and turns the rotation into a quaternion.)
    target_vec = real_array(
        "target", target, (3,), expected="a position (x, y, z) in metres", restate=True
    )
    start = _default_start(arm) if q0 is None else _joint_vector(arm, q0, "q0")
    posture_vec = None if posture is None else _joint_vector(arm, posture, "posture")
    rotation = None if orientation is None else _rotation(orientation, "orientation")
    solver = _configured(solvers, arm, rotation is not None, options, posture_vec)
    solver.set_target(target_vec, rotation)
    return solver.solve(start)


def _solve_batch(
    arm: Arm,
    options: IKOptions,
    solvers: dict[bool, _Solver],
    targets: ArrayLike,
    q0: ArrayLike | None,
    posture: ArrayLike | None,
    orientations: ArrayLike | None,
) -> BatchIKResult:
    """Solves of every row with validated options: `solve_ik_batch` and `IKSolver.solve_batch`.

    The targets, starts and orientations are copied: a row's solve overwrites the arm's MjData,
    which they may be views of.
    """
    targets_arr = real_array(
        "targets", targets, (-1, 3), expected="positions in metres", restate=True, copy=True
    )
    count, n = len(targets_arr), arm.n
    if q0 is None:
        starts = np.broadcast_to(_default_start(arm), (count, n))
    elif _ndim(q0) == 1:
        # A copy: q0 may be the arm's own qpos, which every row's solve overwrites.
        starts = np.broadcast_to(_joint_vector(arm, q0, "q0").copy(), (count, n))
    else:
        starts = real_array(
            "q0",
            q0,
            (count, n),
            expected=f"joint angles, (n,) or (N, n) with n={n}",
            restate=True,
            copy=True,
        )
    posture_vec = None if posture is None else _joint_vector(arm, posture, "posture")
    rotations = None
    if orientations is not None:
        rotations = real_array(
            "orientations",
            orientations,
            (count, 3, 3),
            expected="rotation matrices",
            restate=True,
            copy=True,
        )
        for i, rotation in enumerate(rotations):
            _rotation(rotation, f"orientations[{i}]")

    solver = _configured(solvers, arm, rotations is not None, options, posture_vec)
    q_out = np.zeros((count, n))
    converged = np.zeros(count, dtype=bool)
    error = np.zeros(count)
    iterations = np.zeros(count, dtype=np.int64)
    rotation_error = np.full(count, math.nan)
    restarts_out = np.zeros(count, dtype=np.int64)
    for i in range(count):
        solver.set_target(targets_arr[i], None if rotations is None else rotations[i])
        result = solver.solve(starts[i])
        q_out[i] = result.q
        converged[i] = result.converged
        error[i] = result.error
        iterations[i] = result.iterations
        rotation_error[i] = result.rotation_error
        restarts_out[i] = result.restarts
    return BatchIKResult(q_out, converged, error, iterations, rotation_error, restarts_out)


def _cached_solvers(arm: Arm) -> dict[bool, _Solver]:
    """`arm`'s solvers for `solve_ik` / `solve_ik_batch`, kept while the arm lives."""
    solvers = _SOLVERS.get(arm)
    if solvers is None:
        solvers = _SOLVERS[arm] = {}
    return solvers


# ------------------------------------------------------------------------------ public API
def solve_ik(
    arm: Arm,
    target: ArrayLike,
    q0: ArrayLike | None = None,
    posture: ArrayLike | None = None,
    *,
    orientation: ArrayLike | None = None,
    options: IKOptions | None = None,
    **changes: float,
) -> IKResult:
    """Joint angles that put the end-effector site at `target` (and optionally `orientation`).

    Damped least squares, dq = J^T (J J^T + lambda I)^-1 e with the damping lambda = damping +
    error_damping |e|^2 (see the module docstring), the joint step limited to `max_step`
    (Euclidean norm, rad) and every iterate clipped into `arm.joint_limits`; a joint
    that a step clips is held at its limit (left out of the next solve) for as long as the error
    keeps pushing it outwards. If the attempt from `q0` has not converged after `max_iters`
    updates, or stalls earlier (no 10 % progress in 10 updates), the solve restarts from up to
    `restarts` configurations drawn uniformly within the limits by `np.random.default_rng(seed)`.
    The same call therefore always returns the same answer, and a target that the attempt from
    `q0` solves is not affected by restarts.

    Args:
        arm: the arm model. Its own MjData is used as scratch space (never an env's).
        target: the end-effector site position (3,) in the world frame, metres.
        q0: the start configuration (n,); None means `HOME_QPOS` (zeros for an arm with another
            number of joints). It is clipped into the joint limits.
        posture: None for plain DLS; else a configuration (n,), e.g. `COURSE_POSTURE`, that the
            nullspace term (I - J^+ J) posture_gain (posture - q) pulls towards without moving the
            end-effector (J^+ = J^T (J J^T)^-1, the pseudo-inverse). The posture is secondary:
            where its pull stalls the task (a joint pressed into a limit), it is dropped for the
            rest of that attempt. A posture outside the limits is clipped into them.
        orientation: None for position only; else the site's target rotation matrix (3, 3) in the
            world frame. The error is then 6-D: position and the world-frame rotation vector
            (axis * angle, from MuJoCo's quaternion difference).
        options: the solver's options (`IKOptions`: tolerances, damping, step, restarts, seed);
            None: the defaults.
        **changes: options by name over `options` (`tol=1e-5, restarts=0`; see `IKOptions`).
            A call that repeats the same changes validates them on every call: an `IKSolver`
            or an `options=` made once validates them once.

    Returns:
        An `IKResult`. When no attempt converges (an unreachable target, for example) it holds
        the closest configuration found, ranked by max(error / tol, rotation_error / rot_tol),
        with converged=False and its true residual; unreachable targets never raise, however
        far (up to float64's range: the residual is computed without overflow).

    Not thread-safe for one `arm` (its MjData and the cached buffers are shared); use one Arm
    per thread.

    Raises:
        TypeError, ValueError: a wrongly shaped or non-finite target, q0, posture or orientation
            (or an orientation that is not a rotation, or one that is not real numbers), a bad
            option (see `IKOptions`; TypeError for a name that is not one). The message names
            the argument, the expected form and what was given.
    """
    arm = _check_arm(arm)
    if options is None:  # (the common calls, without a function call more)
        options = DEFAULT_OPTIONS._replaced(changes) if changes else DEFAULT_OPTIONS
    else:
        options = _options(options, changes)
    return _solve(arm, options, _cached_solvers(arm), target, q0, posture, orientation)


def _ndim(value: ArrayLike) -> int:
    """np.ndim, with ragged nesting reported as "not one vector" (the shape check then names it)."""
    try:
        return np.ndim(value)
    except ValueError:
        return -1


def solve_ik_batch(
    arm: Arm,
    targets: ArrayLike,
    q0: ArrayLike | None = None,
    posture: ArrayLike | None = None,
    *,
    orientations: ArrayLike | None = None,
    options: IKOptions | None = None,
    **changes: float,
) -> BatchIKResult:
    """`solve_ik` for each row of `targets` (N, 3): row i equals `solve_ik(arm, targets[i], ...)`.

    q0 is None (`HOME_QPOS`), one configuration (n,) for every row, or one per row (N, n);
    `orientations` is None or one rotation matrix per row (N, 3, 3); `posture` and the options
    are shared and mean what they mean for `solve_ik`. Every row restarts from the same `seed`,
    so each equals its single solve exactly. Arguments are validated once and the solver's
    buffers are reused, which saves the per-call overhead of `solve_ik` (~5 us a row).
    """
    arm = _check_arm(arm)
    options = _options(options, changes)
    return _solve_batch(arm, options, _cached_solvers(arm), targets, q0, posture, orientations)


class IKSolver:
    """`solve_ik` and `solve_ik_batch` with the arm and the options fixed.

    The options are validated once, here, so that a solve per control step (a controller that
    re-solves for a moving target) pays only for checking its own target and start:
    `IKSolver(arm, **options).solve(target, q0, posture, orientation=R)` returns exactly what
    `solve_ik(arm, target, q0, posture, orientation=R, **options)` returns, and `solve_batch`
    what `solve_ik_batch` returns. The options (`self.options`, an `IKOptions`) are given as
    `options=IKOptions(...)`, as keywords, or both (the keywords over `options`).

    Like `solve_ik`, it uses the arm's own MjData as scratch space and is not thread-safe for
    one arm.
    """

    def __init__(self, arm: Arm, *, options: IKOptions | None = None, **changes: float) -> None:
        self.arm = _check_arm(arm)
        self.options = _options(options, changes)
        # Its own solvers (buffers), set up once for these options.
        self._solvers: dict[bool, _Solver] = {}

    def solve(
        self,
        target: ArrayLike,
        q0: ArrayLike | None = None,
        posture: ArrayLike | None = None,
        *,
        orientation: ArrayLike | None = None,
    ) -> IKResult:
        """`solve_ik(self.arm, target, q0, posture, orientation=orientation, **options)`."""
        return _solve(self.arm, self.options, self._solvers, target, q0, posture, orientation)

    def solve_batch(
        self,
        targets: ArrayLike,
        q0: ArrayLike | None = None,
        posture: ArrayLike | None = None,
        *,
        orientations: ArrayLike | None = None,
    ) -> BatchIKResult:
        """`solve_ik_batch(self.arm, targets, q0, posture, orientations=..., **options)`."""
        return _solve_batch(
            self.arm, self.options, self._solvers, targets, q0, posture, orientations
        )


def _default_start(arm: Arm) -> np.ndarray:
    # HOME_QPOS is the iiwa's; an arm with another number of joints starts at zero.
    return HOME_QPOS if arm.n == len(HOME_QPOS) else np.zeros(arm.n)


def _joint_vector(arm: Arm, value: ArrayLike, name: str) -> np.ndarray:
    return real_array(
        name, value, (arm.n,), expected=f"joint angles ({arm.n} values, rad)", restate=True
    )
