"""Training throughput: the shipped PPO reach recipe on the native vector env, SubprocVecEnv and
DummyVecEnv, same seed, same steps, in one run.

    python benchmarks/bench_training.py [--timesteps 100000] [--rounds 2]
        [--vec-envs native subproc dummy] [--json FILE] [--quick]

Each round trains `baselines.train`'s PPO on ArmReach-v0 with configs/ppo.yml's entry (8 envs,
ee_delta, VecNormalize, GoalErrorPolicy) for `--timesteps` env steps on each vector env in
turn (rounds alternate the vector envs, so that a burst of load on the shared machine costs
each a round, not all of them). The time is the run's own `train_s` (run.json: its wall-clock
less the evaluations, which differ between the vector envs: the learning curve's evaluation env
is of the training env's kind), with no evaluation or checkpoint inside the run but the final
one and no progress bar: collecting the rollouts plus PPO's updates (and saving the model). The
best round of each is kept. One torch thread, as `baselines.train` uses.

Each row says whether its final policy weights equal DummyVecEnv's, bit for bit. The native env
trains the same agent (its steps equal DummyVecEnv's). SubprocVecEnv's episodes are the same too
(observations equal bit for bit), but its rewards reach PPO as float64 (it stacks the workers'
Python floats) where DummyVecEnv stores float32, so its updates differ in the last bits and so
do its weights.

--json (benchmarks/common.py's schema): `rows` {vec_env, timesteps (the env steps run: whole
rollouts), seconds (best round), steps_per_second, speedup_vs_dummy, same_weights_every_round
(the rounds' final weights equal: the run is deterministic), same_weights_as_dummy,
rounds_seconds (every round)}.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import tempfile
from pathlib import Path

import common  # benchmarks/common.py (benchmarks/ is on sys.path when run)
import torch as th

VEC_ENVS = ("native", "subproc", "dummy")


def parser() -> argparse.ArgumentParser:
    result = common.parser(__doc__)
    result.add_argument("--timesteps", type=int, default=100_000, help="env steps per run")
    result.add_argument("--rounds", type=int, default=2, help="rounds over the vector envs")
    result.add_argument("--vec-envs", nargs="+", default=list(VEC_ENVS), choices=VEC_ENVS)
    result.add_argument("--seed", type=int, default=0)
    return result


def weights_digest(model_zip: Path) -> str:
    """A digest of the final policy's parameters (not of the zip, whose metadata hold times)."""
    from stable_baselines3 import PPO

    model = PPO.load(model_zip, device="cpu")
    digest = hashlib.sha256()
    for name, tensor in sorted(model.policy.state_dict().items()):
        digest.update(name.encode())
        digest.update(tensor.detach().cpu().numpy().tobytes())
    return digest.hexdigest()


def train_once(vec_env: str, timesteps: int, seed: int, out: Path) -> tuple[float, int, str]:
    """Training seconds of one run (its evaluations left out), the env steps it took (whole
    rollouts: at least `timesteps`) and its final weights' digest."""
    from baselines.rl.training import train

    train(
        "ppo",
        "ArmReach-v0",
        timesteps=timesteps,
        seed=seed,
        out=out,
        vec_env=vec_env,
        progress_bar=False,
        eval_freq=10 * timesteps,  # beyond the run: no evaluation inside the timed part
        checkpoint_freq=10 * timesteps,
        verbose=0,
    )
    meta = json.loads((out / "run.json").read_text())
    seconds = float(meta["final_eval"]["train_s"])
    return seconds, int(meta["num_timesteps"]), weights_digest(out / "model.zip")


def main(argv: list[str] | None = None) -> dict:
    args = common.parse(parser(), argv, quick={"timesteps": 4096, "rounds": 1})
    th.set_num_threads(1)
    seconds: dict[str, list[float]] = {name: [] for name in args.vec_envs}
    digests: dict[str, list[str]] = {name: [] for name in args.vec_envs}
    steps: dict[str, int] = {}
    with tempfile.TemporaryDirectory(prefix="bench_training_") as scratch:
        for round_index in range(args.rounds):
            for name in args.vec_envs:
                out = Path(scratch) / f"{name}_{round_index}"
                elapsed, steps[name], digest = train_once(name, args.timesteps, args.seed, out)
                seconds[name].append(elapsed)
                digests[name].append(digest)
                print(f"round {round_index + 1}: {name:8s} {elapsed:7.1f} s", flush=True)
    dummy = min(seconds["dummy"]) if "dummy" in seconds else None
    rows = []
    for name in args.vec_envs:
        best = min(seconds[name])
        rows.append(
            {
                "vec_env": name,
                "timesteps": steps[name],
                "seconds": best,
                "steps_per_second": steps[name] / best,
                "speedup_vs_dummy": None if dummy is None else dummy / best,
                "same_weights_every_round": len(set(digests[name])) == 1,
                "same_weights_as_dummy": (
                    None if "dummy" not in digests else digests[name][0] == digests["dummy"][0]
                ),
                "rounds_seconds": seconds[name],
            }
        )
    print(
        common.markdown_table(
            ["vec env", "env steps", "seconds", "env steps/s", "vs dummy", "same weights"],
            [
                [
                    row["vec_env"],
                    row["timesteps"],
                    f"{row['seconds']:.1f}",
                    f"{row['steps_per_second']:.0f}",
                    "" if row["speedup_vs_dummy"] is None else f"{row['speedup_vs_dummy']:.2f}x",
                    row["same_weights_as_dummy"],
                ]
                for row in rows
            ],
        )
    )
    return common.write_result(args, "training", rows)


if __name__ == "__main__":
    main()
