"""IK speed and success on random reachable targets, with mink + daqp side by side.

    python benchmarks/bench_ik.py [--n 1000] [--seed 0] [--repeat 3] [--json FILE] [--quick]
        [--no-mink] [--mink-iters 100]

Targets are the forward kinematics of `n` joint configurations drawn uniformly within the limits
(so every target is reachable); every solve starts from `HOME_QPOS`. Rows:

- position IK: `solve_ik(arm, p)`, tol 1e-4 m (and with restarts=0: the first attempt alone);
- nullspace IK: `solve_ik(arm, p, posture=COURSE_POSTURE)`, tol 1e-4 m (and the mean distance
  of the solutions to the posture, next to the plain solutions');
- full-pose IK: `solve_ik(arm, p, orientation=R, tol=1e-5)`, rot_tol 1e-4 rad (also restarts=0);
- batched position IK: `solve_ik_batch(arm, targets)`, one call; only its mean time per solve
  (the call's total / n) is measured, so compare it with the mean column of position IK;
- mink (if installed): `mink.FrameTask` on the same site (orientation_cost 0 for position IK),
  `mink.solve_ik(configuration, [task], 1.0, "daqp", damping=1e-3)` with its default joint-limit
  constraint (mink's examples' damping), integrated until the same tolerance is met (at most
  `--mink-iters` updates; mink has no restarts), from the same start, on the same targets.

Success and the error are measured the same way for every method: |p - fk(q).position| and the
angle of R^T fk(q).rotation. Times are per solve; each solve is timed `--repeat` times and its
fastest time kept, which removes the noise of other processes without hiding slow targets. The
passes go in rounds over all methods (each method warmed up first), so that a slow spell of the
shared CPU, which lasts seconds, costs a method one of its passes rather than all of them.

--json (benchmarks/common.py's schema): `rows` {method, n, success, within_limits,
max_limit_violation, median_ms, p95_ms, mean_ms, median_iterations, max_position_error} (the
batched row's median_ms and p95_ms null); `values` {ratios: {"position IK": mink median / ours,
"full-pose IK": ...} (empty without mink), mink: "compared" or why it was skipped,
posture_distance_plain, posture_distance_nullspace, batch_equals_single}.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import common  # a sibling module (benchmarks/ is on sys.path when run)
import mujoco
import numpy as np

from arm_envs.ik import solve_ik, solve_ik_batch
from arm_envs.robot import COURSE_POSTURE, HOME_QPOS, Arm

POSITION_TOL = 1e-4
POSE_POSITION_TOL = 1e-5
ROTATION_TOL = 1e-4
#: seconds of untimed solves before each method is timed
WARM_UP_S = 0.5


def random_poses(arm: Arm, count: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(configurations, positions, rotations) for `count` uniform random configurations."""
    rng = np.random.default_rng(seed)
    configs = rng.uniform(arm.joint_limits[:, 0], arm.joint_limits[:, 1], size=(count, arm.n))
    positions = np.empty((count, 3))
    rotations = np.empty((count, 3, 3))
    for i, q in enumerate(configs):
        positions[i], rotations[i] = arm.fk(q)
    return configs, positions, rotations


def rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    """The angle (rad) of the rotation between rotation matrices a and b."""
    cos = (np.trace(a.T @ b) - 1.0) / 2.0
    # arccos loses precision near 0; the norm of the skew part is exact there.
    skew = a.T @ b - b.T @ a
    sin = np.linalg.norm([skew[2, 1], skew[0, 2], skew[1, 0]]) / 2.0
    return float(math.atan2(sin, cos))


def residuals(
    arm: Arm, qs: np.ndarray, positions: np.ndarray, rotations: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """Position and rotation residuals of each solution, recomputed from FK (not trusted)."""
    pos = np.empty(len(qs))
    rot = np.full(len(qs), math.nan)
    for i, q in enumerate(qs):
        p, r = arm.fk(q)
        pos[i] = np.linalg.norm(p - positions[i])
        if rotations is not None:
            rot[i] = rotation_angle(r, rotations[i])
    return pos, rot


Solve = Callable[[int], tuple[np.ndarray, int]]


@dataclass
class Case:
    """One method: solve(i) -> (q, iterations) for target i, and its per-target results."""

    name: str
    solve: Solve
    rotations: np.ndarray | None  # the orientations it is scored on (None: position only)
    tol: float
    seconds: np.ndarray = field(default_factory=lambda: np.zeros(0))
    qs: np.ndarray = field(default_factory=lambda: np.zeros(0))
    iterations: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))


def warm_up(count: int, solve: Solve, seconds: float = 0.0) -> None:
    """Untimed solves, at least 20 and for at least `seconds`: first-call allocations and
    caches, and (given seconds) the CPU itself, which runs the first ~0.5 s of work in a process
    slower (the first method timed after 20 warm-up solves measured ~20 % slower than the same
    solves timed later in the run)."""
    warm_until = time.perf_counter() + seconds
    i = 0
    while i < 20 or time.perf_counter() < warm_until:
        solve(i % count)
        i += 1


def time_rounds(cases: list[Case], count: int, repeat: int) -> None:
    """Every case solves every target `repeat` times, in rounds over the cases; each case keeps
    its per-target fastest time, and the q and iterations of its last pass."""
    for index, case in enumerate(cases):
        warm_up(count, case.solve, WARM_UP_S if index == 0 else 0.0)
        case.seconds = np.full(count, math.inf)
        case.iterations = np.zeros(count, dtype=np.int64)
    for _ in range(repeat):
        for case in cases:
            best, solve = case.seconds, case.solve
            qs = []
            for i in range(count):
                started = time.perf_counter()
                q, its = solve(i)
                elapsed = time.perf_counter() - started
                if elapsed < best[i]:
                    best[i] = elapsed
                qs.append(q)
                case.iterations[i] = its
            case.qs = np.array(qs)


def summarise(
    name: str,
    arm: Arm,
    seconds: np.ndarray,
    qs: np.ndarray,
    iterations: np.ndarray,
    positions: np.ndarray,
    rotations: np.ndarray | None,
    tol: float,
) -> dict[str, Any]:
    pos, rot = residuals(arm, qs, positions, rotations)
    success = pos <= tol
    if rotations is not None:
        success &= rot <= ROTATION_TOL
    return {
        "method": name,
        "n": len(qs),
        "success": float(success.mean()),
        # 1e-9 rad of slack: mink's QP limits leave ~1e-14 rad of round-off (ours are clipped).
        "within_limits": bool(all(arm.within_limits(q, tol=1e-9) for q in qs)),
        "max_limit_violation": float(
            max(
                0.0,
                np.max(qs - arm.joint_limits[:, 1]),
                np.max(arm.joint_limits[:, 0] - qs),
            )
        ),
        "median_ms": float(np.median(seconds) * 1e3),
        "p95_ms": float(np.percentile(seconds, 95) * 1e3),
        "mean_ms": float(np.mean(seconds) * 1e3),
        "median_iterations": float(np.median(iterations)),
        "max_position_error": float(pos.max()),
    }


# ------------------------------------------------------------------------------------- ours
def cases_ours(arm: Arm, positions, rotations) -> list[Case]:
    def position(i: int) -> tuple[np.ndarray, int]:
        result = solve_ik(arm, positions[i])
        return result.q, result.iterations

    def position_first(i: int) -> tuple[np.ndarray, int]:
        result = solve_ik(arm, positions[i], restarts=0)
        return result.q, result.iterations

    def nullspace(i: int) -> tuple[np.ndarray, int]:
        result = solve_ik(arm, positions[i], posture=COURSE_POSTURE)
        return result.q, result.iterations

    def pose(i: int) -> tuple[np.ndarray, int]:
        result = solve_ik(arm, positions[i], orientation=rotations[i], tol=POSE_POSITION_TOL)
        return result.q, result.iterations

    def pose_first(i: int) -> tuple[np.ndarray, int]:
        result = solve_ik(
            arm, positions[i], orientation=rotations[i], tol=POSE_POSITION_TOL, restarts=0
        )
        return result.q, result.iterations

    return [
        Case("position IK", position, None, POSITION_TOL),
        Case("position IK, restarts=0", position_first, None, POSITION_TOL),
        Case("nullspace IK", nullspace, None, POSITION_TOL),
        Case("full-pose IK", pose, rotations, POSE_POSITION_TOL),
        Case("full-pose IK, restarts=0", pose_first, rotations, POSE_POSITION_TOL),
    ]


def bench_batch(arm: Arm, positions, repeat: int) -> tuple[float, Any]:
    """(seconds of the fastest of `repeat` calls, its result) of solve_ik_batch on all targets."""
    solve_ik_batch(arm, positions[:20])  # warm up, untimed
    batch_seconds = math.inf
    for _ in range(repeat):
        started = time.perf_counter()
        batch = solve_ik_batch(arm, positions)
        batch_seconds = min(batch_seconds, time.perf_counter() - started)
    return batch_seconds, batch


# ------------------------------------------------------------------------------------- mink
def cases_mink(arm: Arm, positions, rotations, max_iters: int) -> list[Case] | str:
    """mink + daqp on the same targets; a string saying why when it cannot run."""
    try:
        import mink
        import qpsolvers
    except ImportError as error:  # mink is optional (the [bench] extra)
        return f"skipped: mink is not installed ({error})"

    if "daqp" not in qpsolvers.available_solvers:
        return f"skipped: daqp is not available to qpsolvers ({qpsolvers.available_solvers})"

    model = arm.model
    configuration = mink.Configuration(model)
    limits = [mink.ConfigurationLimit(model)]
    site = arm.site_id

    def make_solve(with_orientation: bool, tol: float) -> Callable[[int], tuple[np.ndarray, int]]:
        task = mink.FrameTask(
            frame_name=arm.ee_site,
            frame_type="site",
            position_cost=1.0,
            orientation_cost=1.0 if with_orientation else 0.0,
        )
        quat_target, quat_site, rot_vec = np.zeros(4), np.zeros(4), np.zeros(3)

        def solve(i: int) -> tuple[np.ndarray, int]:
            if with_orientation:
                target = mink.SE3.from_rotation_and_translation(
                    mink.SO3.from_matrix(rotations[i]), positions[i]
                )
                mujoco.mju_mat2Quat(quat_target, rotations[i].reshape(9))
            else:  # orientation_cost 0: the target rotation is ignored
                target = mink.SE3.from_translation(positions[i])
            task.set_target(target)
            configuration.update(HOME_QPOS)
            data = configuration.data
            for k in range(max_iters + 1):
                # The same convergence test as ours: Euclidean position error, rotation angle.
                pos_err = np.linalg.norm(positions[i] - data.site_xpos[site])
                done = pos_err <= tol
                if done and with_orientation:
                    mujoco.mju_mat2Quat(quat_site, data.site_xmat[site])
                    mujoco.mju_subQuat(rot_vec, quat_target, quat_site)
                    done = np.linalg.norm(rot_vec) <= ROTATION_TOL
                if done or k == max_iters:
                    return data.qpos.copy(), k
                velocity = mink.solve_ik(
                    configuration, [task], 1.0, "daqp", damping=1e-3, limits=limits
                )
                configuration.integrate_inplace(velocity, 1.0)
            raise AssertionError("unreachable")

        return solve

    return [
        Case("mink position IK", make_solve(False, POSITION_TOL), None, POSITION_TOL),
        Case(
            "mink full-pose IK", make_solve(True, POSE_POSITION_TOL), rotations, POSE_POSITION_TOL
        ),
    ]


# ------------------------------------------------------------------------------------- report
def table(rows: list[dict], ratios: dict[str, float]) -> str:
    lines = [
        "| method | success | all within limits | median ms | p95 ms | mean ms | median iters "
        "| mink median / ours |",
        "|---|---|---|---|---|---|---|---|",
    ]

    def ms(value: float | None) -> str:
        return "-" if value is None else f"{value:.3f}"

    for row in rows:
        ratio = ratios.get(row["method"])
        lines.append(
            f"| {row['method']} | {100 * row['success']:.1f} % | "
            f"{'yes' if row['within_limits'] else 'NO'} | {ms(row['median_ms'])} | "
            f"{ms(row['p95_ms'])} | {ms(row['mean_ms'])} | {row['median_iterations']:.0f} | "
            f"{'' if ratio is None else f'{ratio:.1f}x'} |"
        )
    return "\n".join(lines)


#: --quick's sizes (a smoke run).
QUICK = {"n": 100, "repeat": 1}


def parser() -> argparse.ArgumentParser:
    result = common.parser(__doc__)  # --json FILE, --quick
    result.add_argument("--n", type=int, default=1000, help="number of random targets")
    result.add_argument("--seed", type=int, default=0, help="seed of the random targets")
    result.add_argument("--repeat", type=int, default=3, help="timings per solve (fastest kept)")
    result.add_argument("--no-mink", action="store_true", help="skip the mink comparison")
    result.add_argument("--mink-iters", type=int, default=100, help="mink updates per solve")
    return result


def main(argv: list[str] | None = None) -> dict[str, Any]:
    arguments = parser()
    args = common.parse(arguments, argv, quick=QUICK)
    if args.n < 1 or args.repeat < 1:
        arguments.error("--n and --repeat must be >= 1")

    arm = Arm.from_xml()
    _, positions, rotations = random_poses(arm, args.n, args.seed)
    ours = cases_ours(arm, positions, rotations)
    mink_cases = (
        "skipped (--no-mink)"
        if args.no_mink
        else cases_mink(arm, positions, rotations, args.mink_iters)
    )
    theirs = mink_cases if isinstance(mink_cases, list) else []
    time_rounds(ours + theirs, args.n, args.repeat)
    batch_seconds, batch = bench_batch(arm, positions, args.repeat)

    def row_of(case: Case) -> dict[str, Any]:
        return summarise(
            case.name,
            arm,
            case.seconds,
            case.qs,
            case.iterations,
            positions,
            case.rotations,
            case.tol,
        )

    by_name = {case.name: case for case in ours}
    plain_q, null_q = by_name["position IK"].qs, by_name["nullspace IK"].qs
    row = summarise(
        "batched position IK",
        arm,
        np.full(args.n, batch_seconds / args.n),
        batch.q,
        batch.iterations,
        positions,
        None,
        POSITION_TOL,
    )
    row["median_ms"] = row["p95_ms"] = None  # one call: only its mean per solve is measured
    rows = [*map(row_of, ours), row, *map(row_of, theirs)]
    extras = {
        "posture_distance_plain": float(np.linalg.norm(plain_q - COURSE_POSTURE, axis=1).mean()),
        "posture_distance_nullspace": float(np.linalg.norm(null_q - COURSE_POSTURE, axis=1).mean()),
        "batch_equals_single": bool(np.array_equal(batch.q, plain_q)),
    }
    ratios: dict[str, float] = {}
    if theirs:
        by_method = {row["method"]: row for row in rows}
        for mink_name, our_name in (
            ("mink position IK", "position IK"),
            ("mink full-pose IK", "full-pose IK"),
        ):
            ratios[our_name] = by_method[mink_name]["median_ms"] / by_method[our_name]["median_ms"]

    print(
        f"IK on {args.n} random reachable targets (seed {args.seed}) from HOME_QPOS; "
        f"position tol {POSITION_TOL:g} m, full pose {POSE_POSITION_TOL:g} m / "
        f"{ROTATION_TOL:g} rad; fastest of {args.repeat} timings per solve.\n"
    )
    print(table(rows, ratios))
    print()
    print(
        f"Mean distance to COURSE_POSTURE: plain {extras['posture_distance_plain']:.3f} rad, "
        f"nullspace {extras['posture_distance_nullspace']:.3f} rad. "
        f"Batch equals single solves: {extras['batch_equals_single']}. "
        "The batch is one call: its time is the call's total / n (a mean, with restarts)."
    )
    if isinstance(mink_cases, str):
        print(f"mink: {mink_cases}")
    mink = mink_cases if isinstance(mink_cases, str) else "compared"
    return common.write_result(args, "ik", rows, values={"ratios": ratios, "mink": mink, **extras})


if __name__ == "__main__":
    main()
