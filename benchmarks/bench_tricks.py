"""What each speed trick left in the env's step buys, against the plain code it replaces.

    python benchmarks/bench_tricks.py [--repeat 30] [--number 2000] [--json FILE] [--quick]

A trick stays only where it buys at least `KEEP_US` microseconds per env step (or 5 % of a
throughput): measured here, per call, in interleaved rounds (best of `--repeat`), on the arrays
an ArmReach-v0 / ArmImpedance-v0 step uses. Each row: the trick, the plain version, their times
and the saving per step (calls per step x the saving per call).

--json (benchmarks/common.py's schema): `rows` {trick, plain, calls_per_step, trick_us, plain_us,
saving_us_per_step, keep}; `values` {keep_us}.
"""

from __future__ import annotations

import argparse
import math
import timeit
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast

import common  # (benchmarks/ is on sys.path when run)
import gymnasium as gym
import mujoco
import numpy as np

import arm_envs  # noqa: F401
from arm_envs.env import StateReader
from arm_envs.numeric import clip

if TYPE_CHECKING:
    from arm_envs.env import ArmEnv

#: The least a trick must buy per env step to stay (us).
KEEP_US = 0.5


def _cases() -> list[tuple[str, str, int, Callable[[], Any], Callable[[], Any]]]:
    """(trick, plain version, calls per env step, trick, plain)."""
    env = cast("ArmEnv", gym.make("ArmImpedance-v0").unwrapped)
    env.reset(seed=0)
    data, site = env.data, env.arm.site_id
    reader = StateReader(data, site, joint_torque=True)
    out = np.empty(reader.size)
    spare = np.zeros(3)

    def gathered() -> Any:
        return reader.read(out=out)

    def concatenated() -> Any:
        return np.concatenate(
            (
                data.qpos,
                data.qvel,
                data.site_xpos[site],
                spare,
                data.site_xmat[site],
                data.qfrc_actuator,
            ),
            out=out,
        )

    action = np.random.default_rng(0).uniform(-2, 2, size=7)
    low, high = np.array(-1.0), np.array(1.0)
    clipped = np.empty(7)

    def ufunc_clip() -> Any:
        return clip(action, low, high, clipped)

    def numpy_clip() -> Any:
        return np.clip(action, -1.0, 1.0, out=clipped)

    def ufunc_clip_floats() -> Any:
        return clip(action, -1.0, 1.0, clipped)

    def dot_finite() -> Any:
        return math.isfinite(mujoco.mju_dot(action, action))

    def isfinite_all() -> Any:
        return bool(np.isfinite(action).all())

    reach = cast("ArmEnv", gym.make("ArmReach-v0").unwrapped)
    reach.reset(seed=0)
    agent_action = np.random.default_rng(1).uniform(-1, 1, size=7).astype(np.float32)

    def fast_path() -> Any:
        return reach._validate_action(agent_action)

    def always_converted() -> Any:
        array = reach._convert_action(agent_action)
        clipped = array.astype(np.float64)
        if not math.isfinite(mujoco.mju_dot(clipped, clipped)) and not np.isfinite(array).all():
            raise ValueError("not finite")
        return clip(clipped, -1.0, 1.0, out=clipped)

    return [
        (
            "action fast path (an array of the shape)",
            "the general conversion",
            1,
            fast_path,
            always_converted,
        ),
        (
            "StateReader gather (as_strided + take)",
            "np.concatenate of the fields",
            1,
            gathered,
            concatenated,
        ),
        ("clip ufunc (np._core.umath.clip)", "np.clip", 1, ufunc_clip, numpy_clip),
        (
            "0-d clip bounds (removed: too little)",
            "Python float bounds",
            1,
            ufunc_clip,
            ufunc_clip_floats,
        ),
        ("finite check by mju_dot", "np.isfinite(a).all()", 1, dot_finite, isfinite_all),
    ]


def measure(repeat: int, number: int) -> list[dict[str, Any]]:
    rows = []
    for name, plain_name, calls, trick, plain in _cases():
        best = {"trick": math.inf, "plain": math.inf}
        for _ in range(repeat):  # interleaved: the machine's drift hits both alike
            for key, function in (("trick", trick), ("plain", plain)):
                seconds = timeit.timeit(function, number=number) / number
                best[key] = min(best[key], seconds * 1e6)
        saving = (best["plain"] - best["trick"]) * calls
        rows.append(
            {
                "trick": name,
                "plain": plain_name,
                "calls_per_step": calls,
                "trick_us": best["trick"],
                "plain_us": best["plain"],
                "saving_us_per_step": saving,
                "keep": saving >= KEEP_US,
            }
        )
    return rows


#: --quick's sizes (a smoke run).
QUICK = {"repeat": 3, "number": 500}


def parser() -> argparse.ArgumentParser:
    result = common.parser(__doc__)  # --json FILE, --quick
    result.add_argument("--repeat", type=int, default=30, help="rounds; the best is kept")
    result.add_argument("--number", type=int, default=2000, help="calls per round")
    return result


def main(argv: list[str] | None = None) -> None:
    args = common.parse(parser(), argv, quick=QUICK)
    rows = measure(args.repeat, args.number)
    header = ("trick", "instead of", "trick (us)", "plain (us)", "saves per step (us)", "keep")
    table = common.markdown_table(
        header,
        [
            (
                row["trick"],
                row["plain"],
                f"{row['trick_us']:.3f}",
                f"{row['plain_us']:.3f}",
                f"{row['saving_us_per_step']:.3f}",
                "yes" if row["keep"] else "no",
            )
            for row in rows
        ],
    )
    print(table)
    common.write_result(args, "tricks", rows, values={"keep_us": KEEP_US})


if __name__ == "__main__":
    main()
