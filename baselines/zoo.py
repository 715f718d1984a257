"""RL Baselines3 Zoo's scripts with arm_envs' ids registered: `python -m baselines.zoo SCRIPT ...`

rl_zoo3.train and rl_zoo3.enjoy import env packages themselves (`--gym-packages arm_envs`) and
run as they are. rl_zoo3.record_video (2.9.2) has no such option (DLR-RM/rl-baselines3-zoo#396)
and looks the env id up in Gymnasium's registry before anything could import arm_envs, so
`python -m rl_zoo3.record_video --env ArmReach-v0` stops at a KeyError. This imports arm_envs,
then runs the zoo's script, unchanged, on the remaining arguments:

    MUJOCO_GL=egl python -m baselines.zoo record_video --algo ppo --env ArmReach-v0 -f logs \
        -n 300 --env-kwargs control_mode:"'ee_delta'"

(train and enjoy work here too, the same as with `python -m rl_zoo3.SCRIPT --gym-packages
arm_envs`.)
"""

from __future__ import annotations

import runpy
import sys

#: The rl_zoo3 modules this runs as scripts (`python -m rl_zoo3.NAME`).
SCRIPTS = ("train", "enjoy", "record_video")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] not in SCRIPTS:
        given = repr(argv[0]) if argv else "nothing"
        print(
            f"usage: python -m baselines.zoo SCRIPT [ARGS...]: SCRIPT is one of "
            f"{list(SCRIPTS)} (rl_zoo3's), got {given}",
            file=sys.stderr,
        )
        return 2
    import arm_envs  # noqa: F401  (registers the env ids before the script looks them up)

    script = f"rl_zoo3.{argv[0]}"
    sys.argv = [script, *argv[1:]]  # (as `python -m rl_zoo3.SCRIPT ARGS` would set it)
    runpy.run_module(script, run_name="__main__", alter_sys=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
