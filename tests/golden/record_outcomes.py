"""Record what the envs return, bit for bit, for a fixed list of cases: the golden outcomes that
`tests/test_golden_behaviour.py` holds the current code to.

    PYTHONPATH=/tmp/pre .venv/bin/python /tmp/pre/tests/golden/record_outcomes.py --source /tmp/pre

records against the checkout in --source (a worktree of the reference commit, d8889bc: `git
worktree add /tmp/pre d8889bc`) and writes tests/golden/outcomes.json. Re-record only when a
change of behaviour is intended (or MuJoCo / numpy changed), and say so in the commit.

A case is a run of events: the reset ("R"), then steps ("S"), with a reset after every episode
end of a single env (a vector env autoresets itself). Every event is hashed in parts: each
observation array (dtype, shape, bytes), the reward (its type and float64 bytes), terminated,
truncated and every info value (its type and bytes; numpy arrays by dtype, shape and bytes,
object arrays element by element). The file keeps per case:

    events: one letter per event ("R" or "S");
    hashes: per event, the first 16 hex digits of the sha256 over all its parts;
    parts: per part name ("observation", "observation.<key>", "reward", "terminated",
        "truncated", "info.<key>"), PART_HEX hex digits per event, "-" * PART_HEX where the
        event has no such part: which part differs, at which event;
    part_types: per part, the type labels it took over the case (float vs numpy.float64,
        ndarray[float32](20,)): whether a difference is one of type or of value;
    reset_info_types, step1_info_types: the info keys and their types at the first reset and
        the first step.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import platform
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
OUTCOMES = HERE / "outcomes.json"
#: Hex digits kept of each part's hash (the whole event's hash keeps 16).
PART_HEX = 8
FORMAT = 1
#: The commit the recording is of (the behaviour the refactor keeps); re-recording from another
#: commit changes it here.
REFERENCE_COMMIT = "83e38ea"

# ------------------------------------------------------------------ the cases
#: The full episodes (the registered max_episode_steps, the TimeLimit's truncation).
EPISODE = {"ArmReach-v0": 150, "ArmTrack-v0": 125, "ArmImpedance-v0": 250}
SHORT = 40

Q_REACH = [0.1, 0.5, 0.0, -1.0, 0.0, 0.5, 0.0]
#: 3.3 cm from the end effector at Q_REACH: within the sparse reward's 5 cm threshold.
TARGET_NEAR = [0.74, 0.09, 0.72]
TRACK_START = [0.2, 0.6, -0.3, -1.2, 0.4, 0.8, -0.5]
TRACK_GOAL = [-0.4, 0.9, 0.2, -0.8, -0.3, 0.4, 0.6]
IMPEDANCE_START = [0.05, 0.5, 0.0, -1.5, 0.0, 1.14, 0.0]


def _case(name: str, env_id: str, steps: int, **fields: Any) -> dict[str, Any]:
    """A case: `env_id` made with `kwargs` (by gym.make, or gym.make_vec with 3 envs where
    `vector`), reset with `seed` and `options`, then `steps` steps of seeded random actions
    (`action_seed`, times `action_scale`; the env clips to [-1, 1]). `save_at`/`restore_at`:
    get_state() after that step, set_state(saved) before that step. `diverge_at`: before that
    step set_state(qpos, qvel = 1e12) (on sub-env 1 of a vector env), beyond MuJoCo's bounds."""
    case = {
        "name": name,
        "id": env_id,
        "kwargs": {},
        "vector": False,
        "num_envs": 3,
        "seed": 0,
        "options": None,
        "steps": steps,
        "action_seed": 0,
        "action_scale": 1.0,
        "save_at": None,
        "restore_at": None,
        "diverge_at": None,
    }
    unknown = set(fields) - set(case)
    if unknown:
        raise ValueError(f"unknown case fields {sorted(unknown)}")
    case.update(fields)
    return case


def _cases() -> list[dict[str, Any]]:
    reach, track, imp = "ArmReach-v0", "ArmTrack-v0", "ArmImpedance-v0"
    cases = [
        # ---- reach
        _case("reach/torque/episode/seed0", reach, EPISODE[reach] + 2),
        _case("reach/torque/episode/seed1", reach, EPISODE[reach], seed=1, action_seed=1),
        _case("reach/torque/seed2", reach, SHORT, seed=2, action_seed=2),
        _case("reach/joint_position", reach, SHORT, kwargs={"control_mode": "joint_position"}),
        _case("reach/ee_delta", reach, SHORT, kwargs={"control_mode": "ee_delta"}),
        _case("reach/torque_gravcomp", reach, SHORT, kwargs={"control_mode": "torque_gravcomp"}),
        _case("reach/joint_delta", reach, SHORT, kwargs={"control_mode": "joint_delta"}),
        _case("reach/sparse", reach, SHORT, kwargs={"reward_type": "sparse"}),
        _case(
            "reach/sparse/ee_delta/near_target",
            reach,
            SHORT,
            kwargs={"reward_type": "sparse", "control_mode": "ee_delta"},
            options={"qpos": Q_REACH, "target": TARGET_NEAR},
            action_scale=0.2,
        ),
        _case("reach/ctrl_cost", reach, SHORT, kwargs={"ctrl_cost_weight": 0.1}),
        _case(
            "reach/options/qpos_target",
            reach,
            SHORT,
            options={"qpos": Q_REACH, "target": [0.5, 0.2, 0.4]},
        ),
        _case("reach/safety_stop", reach, 30, kwargs={"safety_stop": True}),
        _case(
            "reach/safety_stop/small_actions",
            reach,
            SHORT,
            kwargs={"safety_stop": True},
            action_scale=0.1,
        ),
        _case(
            "reach/safety_stop/joint_position",
            reach,
            20,
            kwargs={"safety_stop": True, "control_mode": "joint_position"},
        ),
        _case("reach/get_set_state", reach, 100, save_at=30, restore_at=60),
        _case(
            "reach/get_set_state/ee_delta",
            reach,
            60,
            kwargs={"control_mode": "ee_delta"},
            save_at=20,
            restore_at=40,
        ),
        _case("reach/diverge", reach, 10, diverge_at=5),
        # ---- track
        _case("track/joint/torque/episode/seed0", track, EPISODE[track] + 2),
        _case("track/joint/torque/episode/seed1", track, EPISODE[track], seed=1, action_seed=1),
        _case("track/task/torque/episode", track, EPISODE[track], kwargs={"reference": "task"}),
        _case(
            "track/joint/joint_position", track, SHORT, kwargs={"control_mode": "joint_position"}
        ),
        _case("track/task/torque/seed2", track, SHORT, kwargs={"reference": "task"}, seed=2),
        _case(
            "track/task/joint_position",
            track,
            SHORT,
            kwargs={"reference": "task", "control_mode": "joint_position"},
        ),
        _case(
            "track/task/ee_delta",
            track,
            SHORT,
            kwargs={"reference": "task", "control_mode": "ee_delta"},
        ),
        _case(
            "track/joint/options/reference_qpos",
            track,
            SHORT,
            options={
                "reference": {"start_qpos": TRACK_START, "goal_qpos": TRACK_GOAL},
                "qpos": [x + 0.05 for x in TRACK_START],
            },
            action_scale=0.2,
        ),
        _case(
            "track/task/options/reference",
            track,
            SHORT,
            kwargs={"reference": "task"},
            options={"reference": {"start_qpos": TRACK_START, "goal_pos": [0.5, 0.3, 0.5]}},
            action_scale=0.2,
        ),
        _case("track/safety_stop", track, 30, kwargs={"safety_stop": True}),
        _case(
            "track/task/safety_stop/small_actions",
            track,
            SHORT,
            kwargs={"reference": "task", "safety_stop": True},
            action_scale=0.1,
        ),
        _case("track/get_set_state", track, 100, save_at=30, restore_at=60),
        _case(
            "track/task/get_set_state/ee_delta",
            track,
            60,
            kwargs={"reference": "task", "control_mode": "ee_delta"},
            save_at=20,
            restore_at=40,
        ),
        _case("track/diverge", track, 10, diverge_at=5),
        # ---- impedance
        _case("impedance/table/torque/episode/seed0", imp, EPISODE[imp] + 2),
        _case("impedance/table/torque/episode/seed1", imp, EPISODE[imp], seed=1, action_seed=1),
        _case(
            "impedance/wall/torque/episode",
            imp,
            EPISODE[imp],
            kwargs={"surface": "wall"},
            action_scale=0.1,
        ),
        _case(
            "impedance/table/joint_position/episode",
            imp,
            EPISODE[imp],
            kwargs={"control_mode": "joint_position"},
            action_scale=0.05,
        ),
        _case("impedance/table/ee_delta", imp, 60, kwargs={"control_mode": "ee_delta"}),
        _case(
            "impedance/wall/ee_delta",
            imp,
            60,
            kwargs={"surface": "wall", "control_mode": "ee_delta"},
        ),
        _case("impedance/none/torque", imp, 60, kwargs={"surface": None}),
        _case(
            "impedance/none/joint_position",
            imp,
            SHORT,
            kwargs={"surface": None, "control_mode": "joint_position"},
        ),
        _case("impedance/disturbance_false", imp, 60, options={"disturbance": False}),
        _case("impedance/disturbance_true", imp, 60, seed=3, options={"disturbance": True}),
        _case(
            "impedance/wall/disturbance_false",
            imp,
            SHORT,
            kwargs={"surface": "wall"},
            options={"disturbance": False},
        ),
        _case(
            "impedance/disturbance_list",
            imp,
            60,
            options={
                "disturbance": [
                    {"time": 0.1, "duration": 0.1, "force": [0.0, 30.0, -10.0]},
                    {"time": 0.6, "duration": 0.2, "force": [0.0, 60.0, 0.0]},
                ]
            },
            action_scale=0.05,
        ),
        _case(
            "impedance/options/reference_qpos",
            imp,
            60,
            options={
                "reference": {
                    "start_qpos": IMPEDANCE_START,
                    "free_move": [0.05, 0.1, 0.0],
                    "slide": [-0.08, 0.0, 0.0],
                },
                "qpos": [x + 0.02 for x in IMPEDANCE_START],
            },
            action_scale=0.05,
        ),
        _case("impedance/safety_stop", imp, 30, kwargs={"safety_stop": True}),
        _case(
            "impedance/safety_stop/small_actions",
            imp,
            SHORT,
            kwargs={"safety_stop": True},
            action_scale=0.1,
        ),
        _case("impedance/get_set_state", imp, 100, save_at=30, restore_at=60),
        _case(
            "impedance/get_set_state/ee_delta",
            imp,
            60,
            kwargs={"control_mode": "ee_delta"},
            save_at=20,
            restore_at=40,
        ),
        _case("impedance/diverge", imp, 10, diverge_at=5),
    ]
    # ---- the native vector env (3 arms), across an autoreset
    for env_id, short in ((reach, "reach"), (track, "track"), (imp, "impedance")):
        cases.append(_case(f"vector/{short}/torque", env_id, EPISODE[env_id] + 5, vector=True))
        cases.append(
            _case(
                f"vector/{short}/safety_stop",
                env_id,
                SHORT,
                vector=True,
                kwargs={"safety_stop": True},
                action_scale=0.1,
            )
        )
    cases += [
        _case(
            "vector/reach/ee_delta/threads3",
            reach,
            SHORT,
            vector=True,
            kwargs={"control_mode": "ee_delta", "num_threads": 3},
        ),
        _case(
            "vector/track/task/joint_position",
            track,
            SHORT,
            vector=True,
            kwargs={"reference": "task", "control_mode": "joint_position"},
        ),
        _case(
            "vector/impedance/wall/threads3",
            imp,
            SHORT,
            vector=True,
            kwargs={"surface": "wall", "num_threads": 3},
            action_scale=0.1,
        ),
        _case("vector/reach/diverge", reach, 8, vector=True, diverge_at=4),
        _case("vector/impedance/diverge", imp, 8, vector=True, diverge_at=4),
    ]
    names = [case["name"] for case in cases]
    if len(set(names)) != len(names):
        raise ValueError("case names must be unique")
    return cases


CASES = _cases()


def case_spec(case: dict[str, Any]) -> str:
    """The case as one canonical string: the recording holds it, so that a case edited since
    its recording is told apart from a change of behaviour."""
    return json.dumps(case, sort_keys=True, separators=(",", ":"))


# ----------------------------------------------------------------- hashing
def type_label(value: Any) -> str:
    """The value's type as the diff reports it: arrays with their dtype and shape; numpy
    float64, bool and int64 scalars as the Python float, bool and int they equal (the envs
    report per-arm scalars as Python numbers; a value that is bit for bit the same in a numpy
    scalar is the same behaviour), other numpy scalars as numpy.<name>."""
    if isinstance(value, np.ndarray):
        return f"ndarray[{value.dtype}]{tuple(value.shape)}"
    if isinstance(value, (np.float64, np.bool_, np.int64)):
        return type(value.item()).__name__
    if isinstance(value, np.generic):
        return f"numpy.{type(value).__name__}"
    return type(value).__name__


def encode(value: Any) -> bytes:
    """Bytes that pin `value` down exactly: its type label, then its contents."""
    if isinstance(value, (np.float64, np.bool_, np.int64)):  # as the Python number it equals
        value = value.item()
    label = type_label(value).encode()
    if isinstance(value, np.ndarray):
        if value.dtype == object:
            body = b"".join(_framed(encode(item)) for item in value.ravel(order="C"))
        else:
            body = value.dtype.str.encode() + np.ascontiguousarray(value).tobytes()
    elif isinstance(value, np.generic):  # (before float: np.float64 is a float)
        body = value.dtype.str.encode() + value.tobytes()
    elif isinstance(value, bool):
        body = b"\x01" if value else b"\x00"
    elif isinstance(value, int):
        body = str(value).encode()
    elif isinstance(value, float):
        body = struct.pack("<d", value)
    elif isinstance(value, str):
        body = value.encode("utf-8")
    elif value is None:
        body = b""
    elif isinstance(value, dict):
        body = b"".join(
            _framed(str(key).encode()) + _framed(encode(value[key]))
            for key in sorted(value, key=str)
        )
    elif isinstance(value, (list, tuple)):
        body = b"".join(_framed(encode(item)) for item in value)
    else:
        raise TypeError(f"no encoding for {type(value).__name__}: {value!r}")
    return _framed(label) + body


def _framed(data: bytes) -> bytes:
    return struct.pack("<Q", len(data)) + data


def _hex(data: bytes, digits: int) -> str:
    return hashlib.sha256(data).hexdigest()[:digits]


def event_parts(outcome: tuple[Any, ...]) -> dict[str, Any]:
    """An event's parts by name: (obs, info) of a reset, (obs, reward, terminated, truncated,
    info) of a step."""
    if len(outcome) == 2:
        obs, info = outcome
        parts: dict[str, Any] = {}
    else:
        obs, reward, terminated, truncated, info = outcome
        # The reward as float64 bytes and its type (float, numpy.float64, or an array).
        if isinstance(reward, np.ndarray):
            reward_value: Any = reward
        else:
            reward_value = (type_label(reward), float(reward))
        parts = {"reward": reward_value, "terminated": terminated, "truncated": truncated}
    if isinstance(obs, dict):
        observation = {f"observation.{key}": obs[key] for key in sorted(obs)}
    else:
        observation = {"observation": obs}
    return {
        **observation,
        **parts,
        **{f"info.{key}": info[key] for key in sorted(info)},
    }


def _shown(value: Any) -> bool:
    return not isinstance(value, (np.ndarray, dict, list))


def part_type(name: str, value: Any) -> str:
    if name == "reward" and isinstance(value, tuple):
        return value[0]
    return type_label(value)


class Recording:
    """A case's events as they are hashed (see the module's docstring)."""

    def __init__(self) -> None:
        self.events: list[str] = []
        self.hashes: list[str] = []
        self.part_hashes: list[dict[str, str]] = []
        self.part_types: list[dict[str, str]] = []
        self.info_types: list[dict[str, str]] = []
        #: per event, the reprs of its parts that are not arrays (for a failure's message)
        self.shown: list[dict[str, str]] = []

    def add(self, kind: str, outcome: tuple[Any, ...]) -> None:
        parts = event_parts(outcome)
        encoded = {name: _framed(name.encode()) + encode(value) for name, value in parts.items()}
        self.events.append(kind)
        self.hashes.append(_hex(b"".join(encoded.values()), 16))
        self.part_hashes.append({name: _hex(data, PART_HEX) for name, data in encoded.items()})
        self.part_types.append({name: part_type(name, value) for name, value in parts.items()})
        self.shown.append({name: repr(value) for name, value in parts.items() if _shown(value)})
        info = outcome[-1]
        self.info_types.append({key: type_label(info[key]) for key in info})

    def to_json(self, case: dict[str, Any]) -> dict[str, Any]:
        names = list(dict.fromkeys(name for parts in self.part_hashes for name in parts))
        absent = "-" * PART_HEX
        types: dict[str, list[str]] = {}
        for event_types in self.part_types:
            for name, label in event_types.items():
                seen = types.setdefault(name, [])
                if label not in seen:
                    seen.append(label)
        first_step = self.events.index("S") if "S" in self.events else None
        return {
            "spec": case_spec(case),
            "events": "".join(self.events),
            "hashes": self.hashes,
            "parts": {
                name: "".join(parts.get(name, absent) for parts in self.part_hashes)
                for name in names
            },
            "part_types": {name: "|".join(labels) for name, labels in types.items()},
            "reset_info_types": self.info_types[0],
            "step1_info_types": None if first_step is None else self.info_types[first_step],
        }


# ----------------------------------------------------------------- running
def _actions(rng: np.random.Generator, space: Any, scale: float) -> np.ndarray:
    return (scale * rng.uniform(-1.0, 1.0, size=space.shape)).astype(space.dtype)


def run_case(case: dict[str, Any]) -> Recording:
    """Run one case with whichever `arm_envs` is imported; return its recording."""
    import gymnasium as gym

    import arm_envs  # noqa: F401  (registers the ids)

    recording = Recording()
    rng = np.random.default_rng(case["action_seed"])
    scale = case["action_scale"]
    options = case["options"]
    if case["vector"]:
        env = gym.make_vec(
            case["id"],
            num_envs=case["num_envs"],
            vectorization_mode="vector_entry_point",
            **case["kwargs"],
        )
    else:
        env = gym.make(case["id"], **case["kwargs"])
    try:
        recording.add("R", env.reset(seed=case["seed"], options=options))
        saved = None
        for step in range(1, case["steps"] + 1):
            if step == case["restore_at"]:
                env.unwrapped.set_state(saved)
            if step == case["diverge_at"]:
                target = env.envs[1] if case["vector"] else env.unwrapped
                target.set_state(target.data.qpos.copy(), np.full(target.model.nv, 1e12))
            outcome = env.step(_actions(rng, env.action_space, scale))
            recording.add("S", outcome)
            if not case["vector"] and (outcome[2] or outcome[3]):
                recording.add("R", env.reset(options=options))
            if step == case["save_at"]:
                saved = env.unwrapped.get_state()
    finally:
        env.close()
    return recording


def record_all(cases: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    import gymnasium as gym
    import mujoco

    import arm_envs

    recorded = {}
    for case in CASES if cases is None else cases:
        recorded[case["name"]] = run_case(case).to_json(case)
    source = Path(arm_envs.__file__).resolve().parent.parent
    return {
        "format": FORMAT,
        "recorded_from": {"source": str(source), "commit": _commit(source)},
        "versions": versions(mujoco, np, gym),
        "part_hex": PART_HEX,
        "cases": recorded,
    }


def versions(mujoco: Any, numpy: Any, gymnasium: Any) -> dict[str, str]:
    return {
        "mujoco": mujoco.__version__,
        "numpy": numpy.__version__,
        "gymnasium": gymnasium.__version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
    }


def _commit(source: Path) -> str | None:
    try:
        result = subprocess.run(
            ["git", "-C", str(source), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        )
    except (OSError, subprocess.CalledProcessError):
        return None
    return result.stdout.strip()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--source",
        type=Path,
        required=True,
        help="the checkout whose arm_envs is recorded (e.g. a worktree of d8889bc)",
    )
    parser.add_argument("--out", type=Path, default=OUTCOMES)
    args = parser.parse_args(argv)
    source = args.source.resolve()
    sys.path.insert(0, str(source))
    import arm_envs

    imported = Path(arm_envs.__file__).resolve()
    if source not in imported.parents:
        parser.error(f"arm_envs was imported from {imported}, not from --source {source}")
    outcomes = record_all()
    args.out.write_text(json.dumps(outcomes, indent=1) + "\n")
    events = sum(len(case["events"]) for case in outcomes["cases"].values())
    print(
        f"{len(outcomes['cases'])} cases, {events} events, from {imported.parent} "
        f"({outcomes['recorded_from']['commit']}) -> {args.out} "
        f"({args.out.stat().st_size / 1e6:.2f} MB)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
