"""Soak test: every env id and control mode for many steps of random and adversarial actions.

    python benchmarks/soak.py [--steps 1000000] [--json FILE] [--quick] [--seed 0]
                              [--rss-tolerance-mb 16] [--warmup-fraction 0.3]

The steps are shared out over every (env id, control mode) in chunks, round robin, so that every
case runs throughout. Each episode draws an action pattern:

- `random`: uniform in [-1, 1];
- `bang_bang`: a random vector of +-1, saturated, held for the whole episode;
- `alternating`: a random sign vector, flipped at every step (+1, -1, +1, ...);
- `sticky`: a random extreme held for 1 to 20 steps, then another;
- `out_of_range`: uniform in [-1000, 1000] (finite, clipped by the env);
- `zero`.

Resets come at the end of every episode and, with probability 1/200 per step, in the middle of
one; a third of them pass options (a random `qpos` within the joint limits, which can start the
arm inside the floor; a reachable `target` on reach; `disturbance` on impedance). Every 50
episodes of a case its env is closed and built again (leaks in construction show up too).

Every env id also runs in torque mode with `safety_stop=True`, so that the safety stop ends
episodes (adversarial torques drive the joints past their velocity limits) and the env goes on
from there.

Checked at every step: the observation is finite, the reward is finite, nothing raises, the
limit report (`arm_envs.limits.LIMIT_KEYS`, judged at every physics substep) is in the info with
a finite peak speed ratio, and a safety stop ends its episode naming the joint; a divergence
(`info["diverged"]`) is counted and followed by a reset. Limit violations and safety stops are
counted per case. Resident memory (VmRSS from
/proc/self/status, else ru_maxrss) and Python's allocated blocks are sampled 20 times, after
`gc.collect()` and glibc's `malloc_trim(0)`: without the trim, RSS climbs in steps of ~5 MiB
with env rebuilds (freed MuJoCo arenas that malloc keeps for reuse; 1,200 rebuilds end where 200
did once trimmed), which would hide a real leak or fake one. Growth is the floor (minimum) of
the last 5 samples minus the floor of the first 5 after the warm-up (`--warmup-fraction`, 30 %
by default, so that every case has been rebuilt once): a leak raises the floor, fragmentation
only adds spikes. The run fails (exit status 1) if RSS grows by more than `--rss-tolerance-mb`
or the blocks by more than `--blocks-tolerance`, or on any non-finite value or exception.
`--inject-leak-kb` keeps that many kB per step alive, to show that the check catches a leak;
`--only TEXT` runs the matching cases; `--quick` is 20,000 steps.

Its JSON (--json) is not benchmarks/common.py's schema: it is the soak's report, the object
`run_soak` returns (its fields, `ok`, `steps`, `cases`, `rss_mb`, ..., are what tests/test_soak.py
reads), written as strict JSON by `common.dumps` (NaN or infinity as null).
"""

from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import gc
import math
import platform
import resource
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import common  # a sibling module (benchmarks/ is on sys.path when run)
import gymnasium as gym
import numpy as np

import arm_envs  # noqa: F401  (registers the ids)
from arm_envs import ENV_IDS
from arm_envs.control import CONTROL_MODES
from arm_envs.limits import LIMIT_KEYS
from baselines.rundir import atomic_write_text

if TYPE_CHECKING:
    from arm_envs.env import ArmEnv

PATTERNS = ("random", "bang_bang", "alternating", "sticky", "out_of_range", "zero")
#: kwargs variants that unlock more control modes
VARIANTS: dict[str, list[dict[str, Any]]] = {"ArmTrack-v0": [{}, {"reference": "task"}]}
#: an extra case per env id: torque mode with the safety stop on
SAFETY_STOP_CASE = ("torque", {"safety_stop": True})
CHUNK = 500
REBUILD_EVERY = 50
MID_EPISODE_RESET = 1.0 / 200.0
OPTIONS_SHARE = 1.0 / 3.0
#: memory samples per run, and how many of them make a floor (after the warm-up, and at the end)
SAMPLES = 20
FLOOR_SAMPLES = 5


def rss_mb() -> float:
    """Resident set size of this process in MiB."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # kB on Linux, bytes on macOS
    return peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0


def _libc_trim() -> Any:
    name = ctypes.util.find_library("c")
    try:
        return getattr(ctypes.CDLL(name), "malloc_trim", None) if name else None
    except OSError:
        return None


_MALLOC_TRIM = _libc_trim()


def live_rss_mb() -> tuple[float, float]:
    """(RSS, RSS after gc and glibc's malloc_trim) in MiB.

    Freed memory that the C allocator keeps for reuse (MuJoCo's arenas of closed envs) counts in
    the raw RSS and can stay high after a burst of env rebuilds; the trimmed figure is what the
    process still holds on to, so the growth check uses that.
    """
    gc.collect()
    raw = rss_mb()
    if _MALLOC_TRIM is not None:
        _MALLOC_TRIM(0)
    return raw, rss_mb()


def cases() -> list[tuple[str, str, dict[str, Any]]]:
    """(env id, control mode, kwargs) for every env id and every control mode it supports."""
    found = []
    for env_id in ENV_IDS:
        for variant in VARIANTS.get(env_id, [{}]):
            for mode in CONTROL_MODES:
                try:
                    gym.make(env_id, control_mode=mode, **variant).close()
                except ValueError:
                    continue
                found.append((env_id, mode, variant))
        mode, variant = SAFETY_STOP_CASE
        found.append((env_id, mode, dict(variant)))
    return found


def label(case: tuple[str, str, dict[str, Any]]) -> str:
    env_id, mode, variant = case
    return "-".join([env_id, mode, *(f"{k}={v}" for k, v in variant.items())])


@dataclass
class CaseState:
    """One case's env and counters."""

    case: tuple[str, str, dict[str, Any]]
    rng: np.random.Generator
    env: gym.Env | None = None
    steps: int = 0
    episodes: int = 0
    resets: int = 0
    resets_with_options: int = 0
    rebuilds: int = 0
    divergences: int = 0
    joint_limit_steps: int = 0
    joint_velocity_steps: int = 0
    saturated_steps: int = 0
    safety_stops: int = 0
    step_seconds: float = 0.0
    pattern: str = "random"
    held: np.ndarray | None = None
    hold_left: int = 0
    sign: float = 1.0
    patterns: dict[str, int] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)

    # ------------------------------------------------------------------ env
    def build(self) -> None:
        if self.env is not None:
            self.env.close()
            self.rebuilds += 1
        env_id, mode, variant = self.case
        self.env = gym.make(env_id, control_mode=mode, **variant)
        self.env.action_space.seed(int(self.rng.integers(2**31)))
        self.reset()

    def options(self) -> dict[str, Any] | None:
        if self.rng.random() >= OPTIONS_SHARE:
            return None
        assert self.env is not None  # (made by build)
        base = cast("ArmEnv", self.env.unwrapped)
        keys = base.task.option_keys
        arm = base.arm
        options: dict[str, Any] = {}
        if "qpos" in keys:
            options["qpos"] = self.rng.uniform(arm.joint_limits[:, 0], arm.joint_limits[:, 1])
        if "target" in keys:
            for _ in range(100):
                q = self.rng.uniform(0.9 * arm.joint_limits[:, 0], 0.9 * arm.joint_limits[:, 1])
                target, _ = arm.fk(q)
                if target[2] >= 0.05:
                    options["target"] = target
                    break
        if "disturbance" in keys:
            options["disturbance"] = bool(self.rng.random() < 0.5)
        return options

    def reset(self) -> Any:
        options = self.options()
        seed = int(self.rng.integers(2**31))
        assert self.env is not None  # (made by build)
        try:
            observation, _ = self.env.reset(seed=seed, options=options)
        except Exception as error:  # a failed reset is a failure; report it and go on
            self.fail(f"reset(seed={seed}, options={options!r}) raised {error!r}")
            observation, _ = self.env.reset(seed=seed)
            options = None
        self.resets += 1
        self.resets_with_options += options is not None
        self.check(observation, 0.0, "reset")
        self.new_pattern()
        return observation

    # -------------------------------------------------------------- actions
    def new_pattern(self) -> None:
        self.pattern = PATTERNS[int(self.rng.integers(len(PATTERNS)))]
        self.patterns[self.pattern] = self.patterns.get(self.pattern, 0) + 1
        assert self.env is not None  # (made by build)
        shape = cast(gym.spaces.Box, self.env.action_space).shape
        self.held = self.rng.choice([-1.0, 1.0], size=shape).astype(np.float32)
        self.hold_left = int(self.rng.integers(1, 21))
        self.sign = 1.0

    def action(self) -> np.ndarray:
        assert self.env is not None and self.held is not None  # (made by build, new_pattern)
        shape = cast(gym.spaces.Box, self.env.action_space).shape
        pattern = self.pattern
        if pattern == "random":
            return self.rng.uniform(-1.0, 1.0, shape).astype(np.float32)
        if pattern == "bang_bang":
            return self.held
        if pattern == "alternating":
            self.sign = -self.sign
            return self.held * np.float32(self.sign)
        if pattern == "sticky":
            self.hold_left -= 1
            if self.hold_left <= 0:
                self.held = self.rng.choice([-1.0, 1.0], size=shape).astype(np.float32)
                self.hold_left = int(self.rng.integers(1, 21))
            return self.held
        if pattern == "out_of_range":
            return self.rng.uniform(-1000.0, 1000.0, shape)
        return np.zeros(shape, dtype=np.float32)

    # --------------------------------------------------------------- checks
    def fail(self, message: str) -> None:
        if len(self.failures) < 20:
            self.failures.append(f"{label(self.case)}: {message}")

    def check(self, observation: Any, reward: float, where: str) -> None:
        values = observation.values() if isinstance(observation, dict) else (observation,)
        for value in values:
            if not np.isfinite(value).all():
                self.fail(f"non-finite observation after {where} (pattern {self.pattern})")
        if not math.isfinite(reward):
            self.fail(f"non-finite reward {reward} after {where} (pattern {self.pattern})")

    def check_limits(self, info: dict[str, Any], terminated: bool) -> None:
        """The step's limit report is there and sane; count its violations and safety stops."""
        missing = [key for key in LIMIT_KEYS if key not in info]
        if missing:
            self.fail(f"info lacks the limit keys {missing} (pattern {self.pattern})")
            return
        ratio = info["peak_joint_speed_ratio"]
        if not (math.isfinite(ratio) and ratio >= 0.0):
            self.fail(f"peak_joint_speed_ratio {ratio!r} (pattern {self.pattern})")
        self.joint_limit_steps += bool(info["joint_limit_violation"])
        self.joint_velocity_steps += bool(info["joint_velocity_violation"])
        self.saturated_steps += bool(info["torque_saturation"])
        stop = info.get("safety_stop")
        if stop is not None:
            self.safety_stops += 1
            if not (terminated and isinstance(stop, str) and "joint" in stop):
                self.fail(f"safety stop {stop!r} with terminated={terminated}")

    # ---------------------------------------------------------------- steps
    def run(self, steps: int, leak: list[bytes], leak_bytes: int) -> None:
        env = self.env
        assert env is not None  # (made by build)
        clock = time.perf_counter
        for _ in range(steps):
            action = self.action()
            start = clock()
            try:
                observation, reward, terminated, truncated, info = env.step(action)
            except Exception as error:
                self.fail(f"step raised {error!r} (pattern {self.pattern})")
                self.reset()
                continue
            self.step_seconds += clock() - start
            self.steps += 1
            if leak_bytes:
                leak.append(bytes(leak_bytes))
            self.check(observation, float(reward), "step")
            self.check_limits(info, bool(terminated))
            if info.get("diverged"):
                self.divergences += 1
            if terminated or truncated or info.get("diverged"):
                self.episodes += 1
                if self.episodes % REBUILD_EVERY == 0:
                    self.build()
                    env = self.env
                    assert env is not None  # (made by build)
                else:
                    self.reset()
            elif self.rng.random() < MID_EPISODE_RESET:
                self.reset()

    def summary(self) -> dict[str, Any]:
        return {
            "steps": self.steps,
            "episodes": self.episodes,
            "resets": self.resets,
            "resets_with_options": self.resets_with_options,
            "rebuilds": self.rebuilds,
            "divergences": self.divergences,
            "joint_limit_steps": self.joint_limit_steps,
            "joint_velocity_steps": self.joint_velocity_steps,
            "saturated_steps": self.saturated_steps,
            "safety_stops": self.safety_stops,
            "env_step_us": 1e6 * self.step_seconds / max(self.steps, 1),
            "patterns": self.patterns,
            "failures": self.failures,
        }


def run_soak(
    steps: int,
    seed: int = 0,
    rss_tolerance_mb: float = 16.0,
    warmup_fraction: float = 0.3,
    blocks_tolerance: int = 100_000,
    inject_leak_kb: float = 0.0,
    progress: bool = False,
    only: str | None = None,
) -> dict[str, Any]:
    """Run the soak; returns the report (report["ok"] says whether it passed)."""
    if steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    if not 0.0 <= warmup_fraction < 1.0:
        raise ValueError(f"warmup_fraction must be in [0, 1), got {warmup_fraction!r}")
    rss_start_raw, rss_start = live_rss_mb()
    wall_start = time.perf_counter()
    cpu_start = time.process_time()
    root = np.random.default_rng(seed)
    selected = [case for case in cases() if only is None or only in label(case)]
    if not selected:
        raise ValueError(f"no case matches {only!r}; cases: {[label(c) for c in cases()]}")
    states = [CaseState(case, np.random.default_rng(root.integers(2**63))) for case in selected]
    for state in states:
        state.build()
    per_case = [steps // len(states) + (i < steps % len(states)) for i in range(len(states))]
    # chunks of up to CHUNK steps per case and round, at least 20 rounds (short runs sample well)
    chunk = max(1, min(CHUNK, steps // (20 * len(states))))
    warmup = int(warmup_fraction * steps)
    leak: list[bytes] = []
    leak_bytes = int(inject_leak_kb * 1024)
    samples: list[tuple[int, float, float, int]] = [
        (0, rss_start_raw, rss_start, sys.getallocatedblocks())
    ]
    done = 0
    every = max(steps // SAMPLES, 1)
    next_sample = every
    while done < steps:
        for state, quota in zip(states, per_case, strict=True):
            todo = min(chunk, quota - state.steps)
            if todo > 0:
                state.run(todo, leak, leak_bytes)
                done += todo
        if done >= next_sample or done >= steps:
            samples.append((done, *live_rss_mb(), sys.getallocatedblocks()))
            next_sample += every
            if progress:
                rate = done / (time.perf_counter() - wall_start)
                print(
                    f"  {done} steps, RSS {samples[-1][1]:.1f} MiB ({samples[-1][2]:.1f} after "
                    f"malloc_trim), {samples[-1][3]} Python blocks, {rate:.0f} steps/s",
                    flush=True,
                )
    wall = time.perf_counter() - wall_start
    cpu = time.process_time() - cpu_start
    # Growth = the floor of the last samples minus the floor of the first ones after the warm-up:
    # a leak raises the floor, allocator noise (fragmentation) only adds spikes above it.
    after = [sample for sample in samples if sample[0] >= warmup] or samples[-1:]
    head, tail = after[:FLOOR_SAMPLES], after[-FLOOR_SAMPLES:]
    rss_after_warmup = min(sample[2] for sample in head)
    rss_end = min(sample[2] for sample in tail)
    growth = rss_end - rss_after_warmup
    blocks_growth = min(s[3] for s in tail) - min(s[3] for s in head)
    failures = [f for state in states for f in state.failures]
    if growth > rss_tolerance_mb:
        failures.append(
            f"RSS grew by {growth:.1f} MiB after the warm-up ({rss_after_warmup:.1f} -> "
            f"{rss_end:.1f} MiB, floors of the first and last {FLOOR_SAMPLES} samples), more "
            f"than the tolerance of {rss_tolerance_mb} MiB"
        )
    if blocks_growth > blocks_tolerance:
        failures.append(
            f"Python's allocated blocks grew by {blocks_growth} after the warm-up, more than "
            f"the tolerance of {blocks_tolerance}"
        )
    summaries = {label(state.case): state.summary() for state in states}
    return {
        "ok": not failures,
        "steps": sum(state.steps for state in states),
        "episodes": sum(state.episodes for state in states),
        "resets": sum(state.resets for state in states),
        "resets_with_options": sum(state.resets_with_options for state in states),
        "rebuilds": sum(state.rebuilds for state in states),
        "divergences": sum(state.divergences for state in states),
        "safety_stops": sum(state.safety_stops for state in states),
        "wall_s": wall,
        "cpu_s": cpu,
        "steps_per_s": sum(state.steps for state in states) / wall,
        "steps_per_cpu_s": sum(state.steps for state in states) / max(cpu, 1e-9),
        "rss_mb": {
            "start": rss_start,
            "after_warmup": rss_after_warmup,
            "end": rss_end,
            "growth_after_warmup": growth,
            "tolerance": rss_tolerance_mb,
            "raw_start": rss_start_raw,
            "raw_end": samples[-1][1],
            "peak": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            "trimmed": _MALLOC_TRIM is not None,
            "samples_steps_raw_trimmed_blocks": samples,
        },
        "python_blocks": {
            "start": samples[0][3],
            "end": samples[-1][3],
            "growth_after_warmup": blocks_growth,
            "tolerance": blocks_tolerance,
        },
        "warmup_steps": warmup,
        "inject_leak_kb": inject_leak_kb,
        "seed": seed,
        "cases": summaries,
        "failures": failures,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "gymnasium": gym.__version__,
    }


def parser() -> argparse.ArgumentParser:
    result = common.parser(__doc__)  # --json FILE, --quick
    result.add_argument("--steps", type=int, default=1_000_000, help="env steps in total")
    result.add_argument("--seed", type=int, default=0)
    result.add_argument("--rss-tolerance-mb", type=float, default=16.0)
    result.add_argument("--warmup-fraction", type=float, default=0.3)
    result.add_argument("--blocks-tolerance", type=int, default=100_000)
    result.add_argument("--inject-leak-kb", type=float, default=0.0, help=argparse.SUPPRESS)
    result.add_argument("--only", help="run only the cases whose label contains this text")
    result.add_argument("--quiet", action="store_true")
    return result


def main(argv: list[str] | None = None) -> int:
    args = common.parse(parser(), argv, quick={"steps": 20_000})
    report = run_soak(
        args.steps,
        seed=args.seed,
        rss_tolerance_mb=args.rss_tolerance_mb,
        warmup_fraction=args.warmup_fraction,
        blocks_tolerance=args.blocks_tolerance,
        inject_leak_kb=args.inject_leak_kb,
        progress=not args.quiet,
        only=args.only,
    )
    rss = report["rss_mb"]
    print(
        f"soak: {report['steps']} steps over {len(report['cases'])} cases in "
        f"{report['wall_s']:.1f} s ({report['steps_per_s']:.0f} steps/s; "
        f"{report['cpu_s']:.1f} CPU s, {report['steps_per_cpu_s']:.0f} steps per CPU s); "
        f"{report['episodes']} episodes, {report['resets']} resets "
        f"({report['resets_with_options']} with options), {report['rebuilds']} rebuilds, "
        f"{report['divergences']} divergences caught, {report['safety_stops']} safety stops; "
        f"RSS {rss['start']:.1f} MiB at the start, "
        f"{rss['after_warmup']:.1f} after the warm-up, {rss['end']:.1f} at the end "
        f"(growth {rss['growth_after_warmup']:+.1f} MiB, tolerance {rss['tolerance']}; "
        f"raw RSS before malloc_trim {rss['raw_start']:.1f} -> {rss['raw_end']:.1f} MiB, "
        f"peak {rss['peak']:.1f} MiB); Python blocks {report['python_blocks']['start']} -> "
        f"{report['python_blocks']['end']} (growth after the warm-up "
        f"{report['python_blocks']['growth_after_warmup']:+d})"
    )
    for failure in report["failures"]:
        print(f"FAIL {failure}")
    if args.json:
        atomic_write_text(args.json, common.dumps(report) + "\n")
    return 0 if report["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
