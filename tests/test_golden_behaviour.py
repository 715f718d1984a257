"""The envs behave bit for bit as at 83e38ea (as at 919b2a9, but for ArmImpedance-v0's
contact-asking reward and success, its press info, the new modes' cases, and, from 83e38ea,
its table in a static body of its own, which moves its contacts' numbers in the last bits):
every case of tests/golden/record_outcomes.py, run with the current code, returns what was
recorded there (tests/golden/outcomes.json):
the same observations, rewards, flags and infos, values and types, at every reset and step.

On a difference the failure names the case, the first event that differs (the reset or the
step, its index) and what differs there: each observation array, the reward, terminated,
truncated, each info key (new, gone, its type or its value). To re-record after an intended
change (say so in the commit): see tests/golden/record_outcomes.py.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest

_PATH = Path(__file__).resolve().parent / "golden" / "record_outcomes.py"
_spec = importlib.util.spec_from_file_location("golden_record_outcomes", _PATH)
golden = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = golden
_spec.loader.exec_module(golden)

RECORDED = json.loads(golden.OUTCOMES.read_text())
CASES = {case["name"]: case for case in golden.CASES}


def test_the_recording_is_of_the_reference_commit_and_has_every_case():
    assert RECORDED["format"] == golden.FORMAT
    assert RECORDED["part_hex"] == golden.PART_HEX
    assert (RECORDED["recorded_from"]["commit"] or "").startswith(golden.REFERENCE_COMMIT)
    assert sorted(RECORDED["cases"]) == sorted(CASES), (
        "tests/golden/outcomes.json and the CASES of record_outcomes.py disagree: re-record"
    )


@pytest.mark.parametrize("name", list(CASES))
def test_outcomes_match_the_recording(name: str) -> None:
    case = CASES[name]
    recorded = RECORDED["cases"].get(name)
    if recorded is None:
        pytest.fail(
            f"case {name!r} is not in outcomes.json: re-record at {golden.REFERENCE_COMMIT}"
        )
    if recorded["spec"] != golden.case_spec(case):
        pytest.fail(
            f"case {name!r} was edited since it was recorded: re-record at "
            f"{golden.REFERENCE_COMMIT}\n"
            f"recorded: {recorded['spec']}\nnow:      {golden.case_spec(case)}"
        )
    now = golden.run_case(case)
    if now.hashes == recorded["hashes"] and "".join(now.events) == recorded["events"]:
        return
    pytest.fail(describe_difference(name, recorded, now))


def describe_difference(name: str, recorded: dict[str, Any], now: Any) -> str:
    """Which event first differs, and which of its parts, and how."""
    events_now = "".join(now.events)
    length = min(len(recorded["hashes"]), len(now.hashes))
    first = next(
        (
            i
            for i in range(length)
            if recorded["hashes"][i] != now.hashes[i] or recorded["events"][i] != events_now[i]
        ),
        length,
    )
    differing = sum(recorded["hashes"][i] != now.hashes[i] for i in range(length)) + abs(
        len(recorded["hashes"]) - len(now.hashes)
    )
    lines = [
        f"case {name!r}: {differing} of {len(recorded['hashes'])} recorded events differ; "
        f"the first is event {first} ({_event_label(recorded['events'], first)})"
    ]
    if first == length:
        lines.append(
            f"  the run has {len(now.hashes)} events, the recording {len(recorded['hashes'])}"
        )
    elif recorded["events"][first] != events_now[first]:
        lines.append(
            f"  event kinds: recorded {recorded['events'][first]!r}, now {events_now[first]!r} "
            "(R: reset, S: step): an episode ended at another step"
        )
    else:
        lines += [f"  {line}" for line in _part_differences(recorded, now, first)]
    versions = golden.versions(mujoco, np, gym)
    if versions != RECORDED["versions"]:
        lines.append(
            f"  note: recorded with {RECORDED['versions']}, running {versions}: a new MuJoCo or "
            f"numpy may change results; re-record at {golden.REFERENCE_COMMIT} with these "
            "versions to tell"
        )
    return "\n".join(lines)


def _event_label(events: str, index: int) -> str:
    if index >= len(events):
        return "past the recording's end"
    steps = events[: index + 1].count("S")
    if events[index] == "R":
        return f"the reset after step {steps}" if steps else "the first reset"
    return f"step {steps} of the case"


def _part_differences(recorded: dict[str, Any], now: Any, event: int) -> list[str]:
    digits = golden.PART_HEX
    absent = "-" * digits
    span = slice(event * digits, (event + 1) * digits)
    before = {
        part: hashes[span] for part, hashes in recorded["parts"].items() if hashes[span] != absent
    }
    after = now.part_hashes[event]
    types_now = now.part_types[event]
    lines = []
    for part in list(after) + [p for p in before if p not in after]:  # (the event's order)
        if part not in after:
            lines.append(f"{part}: gone (recorded types {recorded['part_types'][part]})")
        elif part not in before:
            lines.append(f"{part}: new, type {types_now[part]}")
        elif before[part] != after[part]:
            seen = recorded["part_types"].get(part, "").split("|")
            if types_now[part] not in seen:
                lines.append(f"{part}: type changed, {'|'.join(seen)} -> {types_now[part]}")
            else:
                shown = now.shown[event].get(part)
                value = "" if shown is None else f", now {shown[:80]}"
                lines.append(f"{part}: value changed (type {types_now[part]}{value})")
    return lines or ["no part differs: the event's parts hash as recorded (a hash collision?)"]
