"""solve_ik / solve_ik_batch: success on random reachable targets, limits, the nullspace posture,
full poses, unreachable targets, bad input, determinism, the batch, the options (IKOptions) and
the recorded answers of a set of solves (bit for bit).

Thresholds are set below what was measured (seeds 0 and 1, 300 targets each: 100 % position,
100 % full pose, 100 % nullspace success; median 6 iterations, 9 for full poses).
"""

from __future__ import annotations

import dataclasses
import gc
import hashlib
import math
import weakref

import numpy as np
import pytest

from arm_envs import ik
from arm_envs.ik import (
    DEFAULT_OPTIONS,
    BatchIKResult,
    IKOptions,
    IKResult,
    IKSolver,
    solve_ik,
    solve_ik_batch,
)
from arm_envs.robot import COURSE_POSTURE, HOME_QPOS, Arm

COUNT = 300
#: Shoulder (joint 2 axis) height and the reach from it to the flange, straight arm (m).
SHOULDER = np.array([0.0, 0.0, 0.36])
#: Shoulder to the end-effector site (the tool plate's face), the arm straight: 0.42 + 0.40 +
#: 0.126 (wrist to flange) + 0.01 (the plate).
REACH = 0.42 + 0.40 + 0.126 + 0.01


@pytest.fixture(scope="module")
def arm() -> Arm:
    return Arm.from_xml()


@pytest.fixture(scope="module")
def poses(arm: Arm) -> tuple[np.ndarray, np.ndarray]:
    """FK of uniform random joint configurations within the limits: reachable by construction."""
    rng = np.random.default_rng(12345)
    configs = rng.uniform(arm.joint_limits[:, 0], arm.joint_limits[:, 1], size=(COUNT, arm.n))
    positions, rotations = zip(*(arm.fk(q) for q in configs), strict=True)
    return np.array(positions), np.array(rotations)


@pytest.fixture(scope="module")
def plain(arm, poses) -> list[IKResult]:
    return [solve_ik(arm, p) for p in poses[0]]


def rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    skew = a.T @ b - b.T @ a
    sin = np.linalg.norm([skew[2, 1], skew[0, 2], skew[1, 0]]) / 2.0
    return math.atan2(sin, (np.trace(a.T @ b) - 1.0) / 2.0)


# ------------------------------------------------------------------------ random targets
def test_position_ik_on_random_reachable_targets(arm, poses, plain):
    positions = poses[0]
    success = np.mean([r.converged for r in plain])
    assert success >= 0.99
    for result, target in zip(plain, positions, strict=True):
        assert arm.within_limits(result.q, tol=0.0)
        # the reported residual is the true one at the returned q
        assert result.error == pytest.approx(
            np.linalg.norm(arm.fk(result.q)[0] - target), abs=1e-15
        )
        if result.converged:
            assert result.error <= 1e-4
        assert math.isnan(result.rotation_error)
    iterations = np.array([r.iterations for r in plain])
    assert np.median(iterations) <= 12  # measured: 6
    assert np.percentile(iterations, 90) <= 30  # tens, not thousands


def test_first_attempt_mostly_succeeds_without_restarts(arm, poses):
    results = [solve_ik(arm, p, restarts=0) for p in poses[0][:150]]
    assert np.mean([r.converged for r in results]) >= 0.97  # measured 0.997 on 1000
    assert all(r.restarts == 0 and r.iterations <= 100 for r in results)


def test_restarts_do_not_change_easy_targets(arm, poses, plain):
    for target, result in zip(poses[0][:100], plain[:100], strict=True):
        first = solve_ik(arm, target, restarts=0)
        if first.converged:
            assert result.restarts == 0
            np.testing.assert_array_equal(first.q, result.q)


def test_tighter_tolerance_is_met(arm, poses):
    results = [solve_ik(arm, p, tol=1e-8) for p in poses[0][:50]]
    assert np.mean([r.converged for r in results]) >= 0.98
    assert max(r.error for r in results if r.converged) <= 1e-8


def test_nullspace_solutions_are_nearer_the_posture(arm, poses, plain):
    positions = poses[0]
    shaped = [solve_ik(arm, p, posture=COURSE_POSTURE) for p in positions]
    assert np.mean([r.converged for r in shaped]) >= 0.99
    assert all(arm.within_limits(r.q, tol=0.0) for r in shaped)
    distance_plain = np.mean([np.linalg.norm(r.q - COURSE_POSTURE) for r in plain])
    distance_shaped = np.mean([np.linalg.norm(r.q - COURSE_POSTURE) for r in shaped])
    assert distance_shaped < 0.8 * distance_plain  # measured 1.7 rad against 2.7 rad
    assert np.median([r.iterations for r in shaped]) <= 20  # measured: 8


def test_full_pose_ik_on_random_poses(arm, poses):
    positions, rotations = poses
    results = [
        solve_ik(arm, p, orientation=r, tol=1e-5, rot_tol=1e-4)
        for p, r in zip(positions[:150], rotations[:150], strict=True)
    ]
    assert np.mean([r.converged for r in results]) >= 0.99
    for result, p, rot in zip(results, positions, rotations, strict=False):
        assert arm.within_limits(result.q, tol=0.0)
        p_fk, r_fk = arm.fk(result.q)
        assert result.error == pytest.approx(np.linalg.norm(p_fk - p), abs=1e-15)
        assert result.rotation_error == pytest.approx(rotation_angle(r_fk, rot), abs=1e-9)
        if result.converged:
            assert result.error <= 1e-5 and result.rotation_error <= 1e-4
    assert np.median([r.iterations for r in results]) <= 20  # measured: 9


def test_pose_of_the_start_needs_no_iteration(arm):
    position, rotation = arm.fk(HOME_QPOS)
    result = solve_ik(arm, position, orientation=rotation)
    assert result.converged and result.iterations == 0 and result.restarts == 0
    np.testing.assert_array_equal(result.q, HOME_QPOS)
    assert result.error == 0.0 and result.rotation_error <= 1e-12


def test_orientation_error_handles_half_turns(arm):
    # The target rotated by pi about the flange axis: the quaternion difference must not flip.
    q_goal = HOME_QPOS + np.array([0.3, -0.2, 0.1, 0.3, 0.0, -0.4, 0.0])
    position, rotation = arm.fk(q_goal)
    half_turn = rotation @ np.diag([-1.0, -1.0, 1.0])
    result = solve_ik(arm, position, orientation=half_turn)
    assert result.converged
    assert rotation_angle(arm.fk(result.q)[1], half_turn) <= 1e-4


# ------------------------------------------------------------------------ the DLS update itself
@pytest.mark.parametrize("error_damping", [0.0, 0.15, 2.0])
def test_one_update_is_the_damped_least_squares_step(arm, error_damping):
    q0 = HOME_QPOS.copy()
    target = arm.fk(q0)[0] + np.array([0.01, -0.02, 0.015])
    damping = 1e-3
    result = solve_ik(
        arm, target, q0, max_iters=1, restarts=0, damping=damping, error_damping=error_damping
    )
    position, _, jacobian = arm.fk_jacobian(q0)
    j = jacobian[:3]
    error = target - position
    # lambda = damping + error_damping |e|^2 (0: the course's plain DLS step)
    lam = damping + error_damping * (error @ error)
    expected = q0 + j.T @ np.linalg.solve(j @ j.T + lam * np.eye(3), error)
    np.testing.assert_allclose(result.q, expected, atol=1e-12)
    assert result.iterations == 1


def test_one_update_with_posture_is_the_course_nullspace_step(arm):
    q0 = HOME_QPOS.copy()
    target = arm.fk(q0)[0] + np.array([0.01, 0.01, -0.01])
    damping, gain = 1e-4, 0.1
    result = solve_ik(
        arm,
        target,
        q0,
        COURSE_POSTURE,
        max_iters=1,
        restarts=0,
        damping=damping,
        error_damping=0.0,
        posture_gain=gain,
    )
    position, _, jacobian = arm.fk_jacobian(q0)
    j = jacobian[:3]
    dq = j.T @ np.linalg.solve(j @ j.T + damping * np.eye(3), target - position)
    dq += (np.eye(7) - np.linalg.pinv(j) @ j) @ (gain * (COURSE_POSTURE - q0))
    np.testing.assert_allclose(result.q, q0 + dq, atol=1e-10)


def test_step_is_limited(arm):
    far = arm.fk(-HOME_QPOS)[0]
    result = solve_ik(arm, far, max_iters=1, restarts=0, max_step=0.1)
    assert np.linalg.norm(result.q - HOME_QPOS) <= 0.1 + 1e-12


def test_start_outside_limits_is_clipped(arm, poses):
    q0 = arm.joint_limits[:, 1] + 0.5
    result = solve_ik(arm, poses[0][0], q0)
    assert arm.within_limits(result.q, tol=0.0)
    assert result.converged


def test_default_start_is_home(arm, poses):
    a = solve_ik(arm, poses[0][3])
    b = solve_ik(arm, poses[0][3], HOME_QPOS)
    np.testing.assert_array_equal(a.q, b.q)


# ------------------------------------------------------------------------ unreachable targets
@pytest.mark.parametrize(
    "target",
    [[3.0, 0.0, 0.36], [0.0, 0.0, -1.5], SHOULDER.tolist()],
    ids=["3 m away", "far below the floor", "at the shoulder, inside the base"],
)
def test_unreachable_target_returns_closest_found(arm, target):
    result = solve_ik(arm, target)
    assert not result.converged
    assert arm.within_limits(result.q, tol=0.0)
    true_residual = np.linalg.norm(arm.fk(result.q)[0] - np.asarray(target))
    assert result.error == pytest.approx(true_residual, abs=1e-15)
    assert result.error > 0.1
    assert result.restarts == 20


def test_unreachable_residual_is_about_the_distance_beyond_reach(arm):
    target = np.array([3.0, 0.0, 0.36])
    beyond = np.linalg.norm(target - SHOULDER) - REACH
    result = solve_ik(arm, target)
    assert beyond - 1e-9 <= result.error <= beyond + 0.02  # measured 2.063 against 2.054


@pytest.mark.parametrize("scale", [1e5, 1e200, 1e308])
def test_absurdly_far_target_gives_a_finite_true_residual(arm, scale):
    target = np.array([scale, -scale, 0.5 * scale])
    solve_ik(Arm.from_xml(), [0.4, 0.2, 0.5])  # other history on another arm
    result = solve_ik(arm, target)
    assert not result.converged and arm.within_limits(result.q, tol=0.0)
    position = arm.fk(result.q)[0]
    assert result.error == pytest.approx(math.hypot(*(target - position)), rel=1e-12)
    # independent of what this arm's solver did before
    solve_ik(arm, [0.4, -0.3, 0.6], orientation=np.eye(3))
    np.testing.assert_array_equal(solve_ik(arm, target).q, result.q)


def test_extreme_options_still_return_a_valid_answer(arm, poses):
    target = poses[0][5]
    for options in (
        {"damping": 1e-300},
        {"damping": 1e-300, "max_step": 1e300},
        {"tol": 1e-300, "restarts": 1},
        {"damping": 1e3},
        {"error_damping": 0.0},
        {"error_damping": 1e300},
        {"max_iters": 1, "restarts": 0},
    ):
        result = solve_ik(arm, target, **options)
        assert arm.within_limits(result.q, tol=0.0), options
        assert np.isfinite(result.q).all() and math.isfinite(result.error), options
        assert result.error == pytest.approx(
            np.linalg.norm(arm.fk(result.q)[0] - target), abs=1e-15
        )


def test_posture_outside_the_limits_is_clipped(arm, poses):
    target = poses[0][2]
    outside = solve_ik(arm, target, posture=np.full(7, 1e300))
    inside = solve_ik(arm, target, posture=arm.joint_limits[:, 1])
    np.testing.assert_array_equal(outside.q, inside.q)
    assert outside.converged


# ------------------------------------------------------------------------ bad input
@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"target": [0.5, 0.0]}, ValueError, r"target .*shape \(3,\).*got shape \(2,\)"),
        ({"target": [0.5, 0.0, math.nan]}, ValueError, r"target .*finite.*nan"),
        ({"target": [0.5, 0.0, math.inf]}, ValueError, r"target .*finite"),
        ({"target": "here"}, TypeError, r"target must be a position.*'here'"),
        ({"target": None}, ValueError, r"target .*shape"),
        ({"q0": np.zeros(6)}, ValueError, r"q0 .*7 values.*got shape \(6,\)"),
        ({"q0": [0, 0, 0, math.inf, 0, 0, 0]}, ValueError, r"q0 .*finite"),
        ({"posture": np.zeros((7, 1))}, ValueError, r"posture .*shape \(7,\).*\(7, 1\)"),
        ({"posture": [math.nan] * 7}, ValueError, r"posture .*finite"),
        ({"orientation": np.eye(4)}, ValueError, r"orientation .*3x3.*\(4, 4\)"),
        ({"orientation": np.full((3, 3), math.nan)}, ValueError, r"orientation .*finite"),
        ({"orientation": 2 * np.eye(3)}, ValueError, r"orientation must be a rotation"),
        ({"orientation": np.diag([1.0, 1.0, -1.0])}, ValueError, r"orientation .*det = -1"),
        ({"tol": 0.0}, ValueError, r"tol must be a positive finite number, got 0.0"),
        ({"tol": -1e-4}, ValueError, r"tol must be"),
        ({"tol": math.nan}, ValueError, r"tol must be .*nan"),
        ({"rot_tol": math.inf}, ValueError, r"rot_tol must be .*inf"),
        ({"damping": 0.0}, ValueError, r"damping must be a positive finite number"),
        ({"damping": -1.0}, ValueError, r"damping must be"),
        ({"damping": math.nan}, ValueError, r"damping must be"),
        ({"error_damping": -0.1}, ValueError, r"error_damping must be a non-negative finite"),
        ({"error_damping": math.inf}, ValueError, r"error_damping must be .*inf"),
        ({"error_damping": math.nan}, ValueError, r"error_damping must be"),
        ({"error_damping": False}, ValueError, r"error_damping must be"),
        ({"max_step": 0.0}, ValueError, r"max_step must be"),
        ({"posture_gain": -0.5}, ValueError, r"posture_gain must be"),
        ({"tol": "1e-4"}, ValueError, r"tol must be .*'1e-4'"),
        ({"tol": True}, ValueError, r"tol must be"),
        ({"max_iters": 0}, ValueError, r"max_iters must be an integer >= 1, got 0"),
        ({"max_iters": -5}, ValueError, r"max_iters must be"),
        ({"max_iters": 10.5}, ValueError, r"max_iters must be .*10.5"),
        ({"max_iters": math.inf}, ValueError, r"max_iters must be"),
        ({"restarts": -1}, ValueError, r"restarts must be an integer >= 0"),
        ({"seed": 0.5}, ValueError, r"seed must be a non-negative integer, got 0.5"),
        ({"seed": -1}, ValueError, r"seed must be a non-negative integer, got -1"),
        ({"target": [10**400, 0, 0]}, ValueError, r"target .*finite entries, got \[1000"),
        ({"tol": 10**400}, ValueError, r"tol must be a positive finite number, got 1000"),
        ({"q0": [[1, 2]] * 7}, ValueError, r"q0 .*\(7, 2\)"),
        ({"q0": ["a"] * 7}, TypeError, r"q0 must be joint angles"),
    ],
)
def test_bad_input_raises_naming_the_argument(arm, kwargs, error, match):
    call = {"target": [0.5, 0.1, 0.6], **kwargs}
    with pytest.raises(error, match=match):
        solve_ik(arm, **call)


def test_error_messages_stay_short(arm):
    with pytest.raises(ValueError) as raised:
        solve_ik(arm, [0.5, 0.1, 0.6], q0=[10**400] * 7)
    assert len(str(raised.value)) < 250


def test_arm_must_be_an_arm():
    with pytest.raises(TypeError, match=r"arm must be an arm_envs.robot.Arm, got str"):
        solve_ik("iiwa", [0.5, 0.0, 0.5])


def test_numpy_scalars_are_accepted(arm, poses):
    result = solve_ik(
        arm, poses[0][0], tol=np.float64(1e-4), max_iters=np.int64(50), seed=np.int32(1)
    )
    assert result.converged


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"targets": [0.5, 0.0, 0.5]}, r"targets .*shape \(N, 3\).*got shape \(3,\)"),
        ({"targets": np.zeros((4, 2))}, r"targets .*shape \(N, 3\).*\(4, 2\)"),
        ({"targets": [[0.5, 0.0, math.nan]]}, r"targets .*finite"),
        ({"q0": np.zeros((3, 7))}, r"q0 .*\(N, n\).*\(2, 7\).*got shape \(3, 7\)"),
        ({"q0": np.zeros(5)}, r"q0 .*7 values.*\(5,\)"),
        ({"orientations": np.zeros((2, 3))}, r"orientations .*\(2, 3, 3\)"),
        ({"orientations": np.stack([np.eye(3), 3 * np.eye(3)])}, r"orientations\[1\] must be a"),
        ({"max_iters": 0}, r"max_iters must be"),
    ],
)
def test_batch_bad_input_raises_naming_the_argument(arm, kwargs, match):
    call = {"targets": [[0.5, 0.1, 0.6], [0.4, -0.2, 0.5]], **kwargs}
    with pytest.raises(ValueError, match=match):
        solve_ik_batch(arm, **call)


# ------------------------------------------------------------------------ determinism, aliasing
def test_same_call_twice_gives_identical_answers(arm, poses):
    positions, rotations = poses
    # include targets that needed restarts, where the seeded draws decide the answer
    for p, r in zip(positions[:40], rotations[:40], strict=True):
        a = solve_ik(arm, p, orientation=r, tol=1e-5)
        b = solve_ik(arm, p, orientation=r, tol=1e-5)
        np.testing.assert_array_equal(a.q, b.q)
        assert (a.iterations, a.restarts, a.error) == (b.iterations, b.restarts, b.error)
    unreachable = [solve_ik(arm, [3.0, 0.0, 0.36]) for _ in range(2)]
    np.testing.assert_array_equal(unreachable[0].q, unreachable[1].q)


def test_inputs_are_not_modified_and_results_do_not_alias(arm, poses):
    target = poses[0][0].copy()
    q0 = HOME_QPOS.copy()
    first = solve_ik(arm, target, q0, COURSE_POSTURE.copy())
    kept = first.q.copy()
    solve_ik(arm, poses[0][1], q0)
    np.testing.assert_array_equal(target, poses[0][0])
    np.testing.assert_array_equal(q0, HOME_QPOS)
    np.testing.assert_array_equal(first.q, kept)  # a later solve does not overwrite it


def test_solutions_are_valid_for_another_arm_instance(arm, poses):
    # the solver's cached buffers are per arm: a second Arm gives the same answers
    other = Arm.from_xml()
    for p in poses[0][:10]:
        np.testing.assert_array_equal(solve_ik(arm, p).q, solve_ik(other, p).q)


# ------------------------------------------------------------------------ batch
def test_batch_equals_single_solves_row_by_row(arm, poses, plain):
    positions = poses[0]
    batch = solve_ik_batch(arm, positions)
    assert isinstance(batch, BatchIKResult) and len(batch) == COUNT
    assert batch.q.shape == (COUNT, 7) and batch.converged.dtype == bool
    for i, single in enumerate(plain):
        np.testing.assert_array_equal(batch.q[i], single.q)
        assert batch.converged[i] == single.converged
        assert batch.error[i] == single.error
        assert batch.iterations[i] == single.iterations
        row = batch[i]
        assert isinstance(row, IKResult) and row.error == single.error
    assert batch.success_rate == np.mean([r.converged for r in plain])


def test_batch_with_starts_posture_and_orientations_equals_single(arm, poses):
    positions, rotations = poses[0][:20], poses[1][:20]
    rng = np.random.default_rng(7)
    starts = rng.uniform(arm.joint_limits[:, 0], arm.joint_limits[:, 1], size=(20, 7))
    batch = solve_ik_batch(arm, positions, starts, COURSE_POSTURE, orientations=rotations)
    for i in range(20):
        single = solve_ik(arm, positions[i], starts[i], COURSE_POSTURE, orientation=rotations[i])
        np.testing.assert_array_equal(batch.q[i], single.q)
        assert batch.rotation_error[i] == single.rotation_error
        assert batch[i].restarts == single.restarts
    shared = solve_ik_batch(arm, positions[:5], starts[0])
    for i in range(5):
        np.testing.assert_array_equal(shared.q[i], solve_ik(arm, positions[i], starts[0]).q)


def test_the_arms_own_qpos_may_be_the_start(arm, poses):
    # the solver iterates in arm.data.qpos: a start that is that very array is read first
    positions = poses[0][:4]
    arm.data.qpos[:] = HOME_QPOS + 0.2
    start = arm.data.qpos.copy()
    single = solve_ik(arm, positions[0], arm.data.qpos)
    np.testing.assert_array_equal(single.q, solve_ik(arm, positions[0], start).q)
    arm.data.qpos[:] = start
    batch = solve_ik_batch(arm, positions, arm.data.qpos)
    np.testing.assert_array_equal(batch.q, solve_ik_batch(arm, positions, start).q)


def test_empty_batch(arm):
    batch = solve_ik_batch(arm, np.zeros((0, 3)))
    assert len(batch) == 0 and batch.q.shape == (0, 7)


def test_cached_solver_does_not_keep_the_arm_alive():
    temporary = Arm.from_xml()
    solve_ik(temporary, [0.5, 0.1, 0.6])
    solve_ik(temporary, [0.5, 0.1, 0.6], orientation=np.eye(3))
    ref = weakref.ref(temporary)
    del temporary
    gc.collect()
    assert ref() is None


# ------------------------------------------------------------------------ the prepared solver
def test_prepared_solver_equals_solve_ik(arm, poses):
    positions, rotations = poses[0][:30], poses[1][:30]
    rng = np.random.default_rng(3)
    starts = rng.uniform(arm.joint_limits[:, 0], arm.joint_limits[:, 1], size=(30, 7))
    options = {"tol": 1e-5, "restarts": 2, "seed": 4, "error_damping": 0.1}
    solver = IKSolver(arm, **options)
    for i in range(30):
        for kwargs in ({}, {"orientation": rotations[i]}):
            # interleaved with solve_ik calls of other options on the same arm
            solve_ik(arm, positions[-1 - i], restarts=0)
            mine = solver.solve(positions[i], starts[i], **kwargs)
            theirs = solve_ik(arm, positions[i], starts[i], **kwargs, **options)
            np.testing.assert_array_equal(mine.q, theirs.q)
            assert (mine.converged, mine.error, mine.iterations, mine.restarts) == (
                theirs.converged,
                theirs.error,
                theirs.iterations,
                theirs.restarts,
            )
    batch = solver.solve_batch(positions, starts, COURSE_POSTURE, orientations=rotations)
    expected = solve_ik_batch(
        arm, positions, starts, COURSE_POSTURE, orientations=rotations, **options
    )
    np.testing.assert_array_equal(batch.q, expected.q)
    np.testing.assert_array_equal(batch.iterations, expected.iterations)


def test_prepared_solver_validates_at_construction_and_per_call(arm):
    with pytest.raises(ValueError, match=r"tol must be a positive finite number"):
        IKSolver(arm, tol=0.0)
    with pytest.raises(TypeError, match=r"arm must be an arm_envs.robot.Arm"):
        IKSolver("iiwa")
    solver = IKSolver(arm)
    with pytest.raises(ValueError, match=r"target .*finite"):
        solver.solve([0.5, 0.0, math.nan])
    with pytest.raises(ValueError, match=r"q0 .*7 values"):
        solver.solve([0.5, 0.0, 0.5], np.zeros(6))


def test_prepared_solver_follows_new_joint_limits():
    arm = Arm.from_xml()
    solver = IKSolver(arm)
    solver.solve([0.5, 0.1, 0.6])
    arm.joint_limits = arm.joint_limits * 0.5  # a new array: narrower limits
    result = solver.solve([0.5, 0.1, 0.6])
    assert arm.within_limits(result.q, tol=0.0)


# ------------------------------------------------------------------------ the options
def test_options_are_one_frozen_validated_dataclass(arm, poses):
    options = IKOptions(tol=np.float64(1e-5), max_iters=np.int64(50), seed=np.int32(2))
    assert (options.tol, options.max_iters, options.seed) == (1e-5, 50, 2)
    assert type(options.tol) is float and type(options.max_iters) is int
    assert type(options.seed) is int
    with pytest.raises(dataclasses.FrozenInstanceError):
        options.tol = 1.0  # type: ignore[misc]
    assert IKOptions() == DEFAULT_OPTIONS
    assert options.replace(tol=1e-4, max_iters=100, seed=0) == DEFAULT_OPTIONS
    assert options.replace() is options
    with pytest.raises(ValueError, match=r"max_step must be a positive finite number, got -1"):
        IKOptions(max_step=-1.0)
    with pytest.raises(ValueError, match=r"restarts must be an integer >= 0, got True"):
        DEFAULT_OPTIONS.replace(restarts=True)
    with pytest.raises(TypeError, match=r"unknown IK option\(s\) \['tl'\]; valid: \['tol'"):
        DEFAULT_OPTIONS.replace(tl=1e-5)
    with pytest.raises(TypeError, match=r"unknown IK option\(s\) \['tl'\]"):
        solve_ik(arm, poses[0][0], tl=1e-5)
    with pytest.raises(TypeError, match=r"options must be an arm_envs.ik.IKOptions or None"):
        solve_ik(arm, poses[0][0], options={"tol": 1e-5})
    # no options remembered between calls (the module keeps no last options)
    assert not [name for name in vars(ik) if "LAST" in name.upper()]


def test_options_argument_equals_the_keywords(arm, poses):
    positions, rotations = poses[0][:20], poses[1][:20]
    options = IKOptions(tol=1e-5, restarts=1, seed=5, max_step=0.5)
    for i in range(20):
        by_keywords = solve_ik(
            arm, positions[i], orientation=rotations[i], tol=1e-5, restarts=1, seed=5, max_step=0.5
        )
        given = solve_ik(arm, positions[i], orientation=rotations[i], options=options)
        # keywords over options=
        mixed = solve_ik(
            arm, positions[i], orientation=rotations[i], options=options.replace(tol=1.0), tol=1e-5
        )
        for other in (given, mixed):
            np.testing.assert_array_equal(other.q, by_keywords.q)
            assert other.iterations == by_keywords.iterations
    batch = solve_ik_batch(arm, positions, options=options)
    np.testing.assert_array_equal(batch.q, IKSolver(arm, options=options).solve_batch(positions).q)
    assert IKSolver(arm, options=options, tol=1e-3).options == options.replace(tol=1e-3)


#: The digest of the answers of `recorded_solves` (q, error, rotation_error, converged,
#: iterations, restarts of every solve, as float64 / int64 bytes), recorded at b6bb028 (before
#: IKOptions): 335 solves, 7004 iterations in all, 316 converged. Another CPU or MuJoCo build
#: may round differently; re-record there only from code known to give the same answers.
RECORDED_DIGEST = "2490a4b6af2720536691a7f7247cd8a7d6354d9522281cfb725a669f679b422e"


def recorded_solves(arm: Arm) -> list[IKResult]:
    """Solves of reachable and unreachable targets through every entry point and many options."""
    rng = np.random.default_rng(2024)
    q = rng.uniform(arm.joint_limits[:, 0], arm.joint_limits[:, 1], size=(40, arm.n))
    pos = np.array([arm.fk(x)[0] for x in q])
    rot = np.array([arm.fk(x)[1] for x in q])
    far = np.array([[3.0, 0.0, 0.36], [0.0, 0.05, 0.2], [0.9, 0.3, 0.1]])
    targets = np.concatenate([pos, far])
    starts = rng.uniform(-1, 1, size=(len(targets), arm.n))
    out = []
    for p in targets:
        out.append(solve_ik(arm, p))
        out.append(solve_ik(arm, p, posture=COURSE_POSTURE))
    for p, r in zip(pos, rot, strict=True):
        out.append(solve_ik(arm, p, orientation=r, tol=1e-5))
        out.append(solve_ik(arm, p, HOME_QPOS, COURSE_POSTURE, orientation=r, restarts=0))
    options = {
        "damping": 1e-4,
        "error_damping": 0.0,
        "max_step": 0.3,
        "restarts": 3,
        "seed": 7,
        "max_iters": 30,
        "tol": 1e-6,
    }
    for p, s in zip(targets, starts, strict=True):
        out.append(solve_ik(arm, p, s, **options))
    batch = solve_ik_batch(arm, targets, starts, COURSE_POSTURE, posture_gain=0.2, restarts=2)
    out.extend(batch[i] for i in range(len(batch)))
    batch = solve_ik_batch(arm, pos, None, orientations=rot, rot_tol=1e-3)
    out.extend(batch[i] for i in range(len(batch)))
    solver = IKSolver(arm, tol=1e-5, restarts=1, seed=3)
    for p, s in zip(targets, starts, strict=True):
        out.append(solver.solve(p, s))
    return out


def test_answers_are_bit_for_bit_the_recorded_ones():
    results = recorded_solves(Arm.from_xml())
    digest = hashlib.sha256()
    for r in results:
        digest.update(np.ascontiguousarray(r.q, dtype=np.float64).tobytes())
        digest.update(np.array([r.error, r.rotation_error], dtype=np.float64).tobytes())
        digest.update(np.array([r.converged, r.iterations, r.restarts], dtype=np.int64).tobytes())
    summary = (len(results), sum(r.iterations for r in results), sum(r.converged for r in results))
    assert summary == (335, 7004, 316)
    assert digest.hexdigest() == RECORDED_DIGEST
