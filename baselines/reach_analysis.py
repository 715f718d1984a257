"""Reachability analysis of desired end-effector positions (the course's exercise, as a tool).

    python -m baselines.reach_analysis data/desired_end_effector_positions.npy [--json OUT]

For each target (an N x 3 array of positions in metres, world frame) it solves position IK with
and without the nullspace posture term, then decides whether the target is reachable *in the
scene*: IK alone would happily put the flange below the floor or fold the arm into its base, so a
converged solution still has to be free of contact with the floor and base. It prints per target:
reachable or not and why, the residual distance, the joint solution, its distance to the posture,
and the iterations.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from arm_envs.ik import solve_ik
from arm_envs.robot import COURSE_POSTURE, HOME_QPOS, SCENE_XML, Arm
from arm_envs.workspace import Workspace


def load_targets(path: str | Path) -> np.ndarray:
    """An (N, 3) float array of finite positions from a .npy file, or a clear error."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"targets file not found: {path}")
    try:
        targets = np.load(path, allow_pickle=False)
    except (ValueError, OSError) as error:
        raise ValueError(f"{path}: not a numeric .npy array ({error})") from error
    if targets.ndim != 2 or targets.shape[1] != 3 or not np.issubdtype(targets.dtype, np.number):
        raise ValueError(f"{path}: expected an N x 3 array of positions, got shape {targets.shape}")
    if not np.all(np.isfinite(targets)):
        bad = np.flatnonzero(~np.all(np.isfinite(targets), axis=1)).tolist()
        raise ValueError(f"{path}: rows {bad} are not finite")
    return targets.astype(np.float64)


def _collisions(model: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray) -> list[str]:
    """Names of the scene geoms the arm touches at configuration q."""
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    touched = set()
    for contact in data.contact[: data.ncon]:
        for geom in (contact.geom1, contact.geom2):
            body = model.geom_bodyid[geom]
            if body == 0:  # a world geom: the floor
                touched.add(model.geom(geom).name or f"geom {geom}")
    return sorted(touched)


def analyse(targets: np.ndarray, posture: np.ndarray = COURSE_POSTURE) -> list[dict[str, Any]]:
    """One record per target, in input order."""
    model = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    arm = Arm(model)
    data = mujoco.MjData(model)
    workspace = Workspace.of(arm)
    records = []
    for index, target in enumerate(targets):
        solves: dict[str, dict[str, Any]] = {}
        for name, use_posture in (("plain", None), ("nullspace", posture)):
            result = solve_ik(arm, target, q0=HOME_QPOS, posture=use_posture)
            solves[name] = {
                "converged": bool(result.converged),
                "residual": float(result.error),
                "q": [round(float(v), 6) for v in result.q],
                "posture_distance": float(np.linalg.norm(result.q - posture)),
                "iterations": int(result.iterations),
                "collides_with": _collisions(model, data, result.q),
            }
        distance = float(np.linalg.norm(target - workspace.shoulder))
        free = [s for s in solves.values() if s["converged"] and not s["collides_with"]]
        outside = workspace.unreachable(target)
        if outside is not None:
            reachable, reason = False, outside
        elif free:
            reachable, reason = True, "IK converged to a collision-free configuration"
        elif any(s["converged"] for s in solves.values()):
            reachable = False
            touched = sorted({g for s in solves.values() for g in s["collides_with"]})
            reason = f"IK solutions exist but touch {touched}"
        else:
            reachable, reason = False, "IK did not converge (near the workspace boundary)"
        best = min(solves.values(), key=lambda s: s["residual"])
        # A target below the floor or in the base may be 'reached' by IK through the obstacle:
        # the honest residual is the distance to the nearest allowed point in that case.
        residual = best["residual"]
        if not reachable and target[2] < 0.0:
            residual = max(residual, float(-target[2]))
        records.append(
            {
                "index": index,
                "target": [float(v) for v in target],
                "reachable": reachable,
                "reason": reason,
                "residual": residual,
                "shoulder_distance": distance,
                **solves,
            }
        )
    return records


def format_records(records: list[dict[str, Any]]) -> str:
    lines = [
        "| # | target (m) | reachable | reason | residual plain / nullspace (m) "
        "| iterations plain / nullspace | distance to the posture plain / nullspace (rad) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in records:
        p, n = r["plain"], r["nullspace"]
        lines.append(
            f"| {r['index']} | ({r['target'][0]:.2f}, {r['target'][1]:.2f}, {r['target'][2]:.2f}) "
            f"| {'yes' if r['reachable'] else 'no'} | {r['reason']} "
            f"| {p['residual']:.2e} / {n['residual']:.2e} | {p['iterations']} / {n['iterations']} "
            f"| {p['posture_distance']:.2f} / {n['posture_distance']:.2f} |"
        )
    lines.append("")
    lines.append("Joint solutions (rad), nullspace IK:")
    for r in records:
        lines.append(f"  {r['index']}: {np.array(r['nullspace']['q']).round(3).tolist()}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.reach_analysis", description=__doc__.split("\n")[0]
    )
    parser.add_argument("targets", help="an N x 3 .npy file of end-effector positions (m)")
    parser.add_argument("--json", default=None, help="write the records as a JSON list here")
    args = parser.parse_args(argv)
    try:
        records = analyse(load_targets(args.targets))
    except (ValueError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(format_records(records))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(records, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
