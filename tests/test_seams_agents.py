"""Property tests (hypothesis) of what an agent directory's files may do (issue 18: 1, 2, 8).

In the style of `tests/test_properties.py`: each property is tried on generated cases, and the
cases tried per input (accepted / refused with the loader's error) are counted and printed at the
end of the module. The cases are built from a shipped agent (data/agents/ArmReach-v0_ppo: model
zip, statistics, ONNX export, run.json) copied to a temporary folder, so no training is needed.

1. Side files never change how an agent is scored: whatever run.json lies in the agent's
   directory, its parent or grandparent (any content, valid or not), `trained_env_kwargs` gives
   the kwargs the loaded file records itself, and of those only `AGENT_ENV_KWARGS`.
2. A directory whose export is there but unusable (a model.onnx that is a directory or a
   dangling link, a case variant, half of the removed actor.json + actor.npz format, a killed
   export's temporary) is refused with an AgentLoadError naming it and the explicit route
   (ppo:DIR/model.zip); pickle, cloudpickle and torch.load are patched to fail the test if the
   loader falls back to the SB3 files.
3. Every malformed model zip (bytes flipped, truncated, recompressed and corrupted, encrypted,
   an unknown compression method, a data part nested deeply, not an object, not UTF-8, members
   duplicated or too many) gives an AgentLoadError naming the file, from the JSON-only reader and
   from the SB3 loader alike, or loads; so does every checkpoint record (latest.json), which
   never names a file outside its checkpoint.

`ARM_ENVS_HYPOTHESIS_EXAMPLES=N` sets max_examples of every test to N (fresh random examples).
"""

from __future__ import annotations

import json
import pickle
import shutil
import struct
import tempfile
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import cloudpickle
import gymnasium as gym
import numpy as np
import onnx
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st
from seam_cases import CaseCounts, examples

import arm_envs  # noqa: F401  (registers the env ids)
from baselines.evaluate import evaluate
from baselines.rl.agents import SB3Agent, load_agent, load_model, read_run_info
from baselines.rl.onnx_policy import OnnxPolicy, load_onnx
from baselines.rundir import (
    AGENT_ENV_KWARGS,
    CHECKPOINT_DIR,
    LATEST_FILE,
    MAX_ARCHIVE_MEMBERS,
    MAX_JSON_DEPTH,
    MODEL_FILE,
    ONNX_FILE,
    RUN_JSON,
    AgentLoadError,
    checkpoint_paths,
    read_latest_checkpoint,
    trained_env_kwargs,
)

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = ROOT / "data" / "agents" / "ArmReach-v0_ppo"
#: what the shipped agent records about itself (model zip and export agree)
RECORDED = {"control_mode": "ee_delta"}
COUNTS = CaseCounts("hypothesis cases tried per input (test_seams_agents):")
record = COUNTS.record
_report_counts = COUNTS.fixture()


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("seams_agents")


@pytest.fixture(scope="module")
def env() -> Iterator[gym.Env]:
    made = gym.make("ArmReach-v0", **RECORDED)
    yield made
    made.close()


def fresh_agent(workdir: Path, files: tuple[str, ...] = ()) -> Path:
    """A copy of the shipped agent in runs/<new>/agent under `workdir` (only `files` of it,
    every file when empty): the agent directory, with a parent and a grandparent of its own."""
    agent = Path(tempfile.mkdtemp(dir=workdir)) / "runs" / "agent"
    agent.mkdir(parents=True)
    for path in SHIPPED.iterdir():
        if not files or path.name in files:
            shutil.copyfile(path, agent / path.name)
    return agent


class UnpickledError(AssertionError):
    """The loader unpickled something where it must not."""


@contextmanager
def no_unpickling() -> Iterator[None]:
    """Every way SB3 and our loader unpickle (pickle, cloudpickle, torch.load) fails the test."""

    def refuse(*args: Any, **kwargs: Any) -> Any:
        raise UnpickledError("the loader unpickled the SB3 files of a directory with an export")

    with pytest.MonkeyPatch.context() as patch:
        for module, name in (
            (pickle, "load"),
            (pickle, "loads"),
            (cloudpickle, "load"),
            (cloudpickle, "loads"),
            (torch, "load"),
        ):
            patch.setattr(module, name, refuse)
        yield


def members_of(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as archive:
        return {info.filename: archive.read(info) for info in archive.infolist()}


def write_zip(
    path: Path, members: dict[str, bytes] | list[tuple[str, bytes]], compression: int
) -> None:
    items = members.items() if isinstance(members, dict) else members
    with zipfile.ZipFile(path, "w", compression) as archive:
        for name, content in items:
            archive.writestr(name, content)


# ============================================================ 1. side files and scoring kwargs
json_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(max_size=12),
)
#: env kwargs a run.json (or a model's record) might carry: the score-relevant and the harmful
kwarg_names = st.sampled_from(
    [
        *AGENT_ENV_KWARGS,
        "distance_threshold",
        "xml_file",
        "render_mode",
        "width",
        "success_joint_rms",
        "safety_stop",
        "reward_type",
    ]
)
kwarg_values = st.one_of(
    json_scalars,
    st.sampled_from([10.0, "human", "/etc/passwd", "rgb_array", "torque", "ee_delta", 0.5]),
    st.lists(st.floats(-10, 10), max_size=7),
)
env_kwargs_strategy = st.dictionaries(kwarg_names, kwarg_values, max_size=6)
run_json_text = st.one_of(
    env_kwargs_strategy.map(lambda kwargs: json.dumps({"env_kwargs": kwargs})),
    st.recursive(
        json_scalars, lambda inner: st.lists(inner) | st.dictionaries(st.text(), inner)
    ).map(json.dumps),
    st.binary(max_size=40).map(lambda raw: raw.decode("latin-1")),
)


@examples(60)
@given(
    runs=st.lists(st.tuples(st.sampled_from([0, 1, 2]), run_json_text), max_size=3),
    form=st.sampled_from(["directory", "directory without export", "model zip", "onnx file"]),
)
def test_no_run_json_changes_the_scoring_kwargs(workdir: Path, runs: list, form: str) -> None:
    """Whatever run.json lies at the agent, its parent or grandparent, the kwargs are the loaded
    file's own record (the shipped agent's: control_mode ee_delta)."""
    record("run.json beside an agent", "tried")
    agent = fresh_agent(workdir)
    if form == "directory without export":
        (agent / ONNX_FILE).unlink()
    for level, text in runs:
        folder = [agent, agent.parent, agent.parent.parent][level]
        (folder / RUN_JSON).write_text(text)
    path = {"model zip": agent / MODEL_FILE, "onnx file": agent / ONNX_FILE}.get(form, agent)
    assert trained_env_kwargs(path) == RECORDED
    record("run.json beside an agent", "ignored")


@examples(40)
@given(recorded=env_kwargs_strategy, through=st.sampled_from(["zip", "onnx"]))
def test_only_the_agents_own_interface_kwargs_are_taken(
    workdir: Path, recorded: dict[str, Any], through: str
) -> None:
    """What the loaded file records (zip's arm_envs_run, or the export's metadata) gives the
    AGENT_ENV_KWARGS in it and nothing else: not distance_threshold, xml_file, render_mode."""
    record("recorded env kwargs", "tried")
    agent = fresh_agent(workdir, (MODEL_FILE, ONNX_FILE, RUN_JSON))
    (agent / RUN_JSON).write_text(json.dumps({"env_kwargs": {"distance_threshold": 10.0}}))
    if through == "zip":
        (agent / ONNX_FILE).unlink()
        members = members_of(agent / MODEL_FILE)
        data = json.loads(members["data"])
        data["arm_envs_run"]["env_kwargs"] = recorded
        members["data"] = json.dumps(data).encode()
        write_zip(agent / MODEL_FILE, members, zipfile.ZIP_STORED)
    else:
        model = onnx.load(agent / ONNX_FILE)
        for prop in model.metadata_props:
            if prop.key == "arm_envs.env_kwargs":
                prop.value = json.dumps(recorded)
        (agent / ONNX_FILE).write_bytes(model.SerializeToString())
    got = trained_env_kwargs(agent)
    assert got == {key: value for key, value in recorded.items() if key in AGENT_ENV_KWARGS}
    record("recorded env kwargs", "accepted" if got else "accepted (none applicable)")


def test_evaluate_scores_an_agent_with_its_own_kwargs_not_a_run_jsons(workdir: Path) -> None:
    """The red-team case end to end: a run.json setting distance_threshold 10 m (any reach a
    success) and a render mode in the parent changes nothing evaluate runs or reports."""
    agent = fresh_agent(workdir)
    tampered = {"env_kwargs": {**RECORDED, "distance_threshold": 10.0, "render_mode": "human"}}
    for folder in (agent, agent.parent):
        (folder / RUN_JSON).write_text(json.dumps(tampered))
    for spec in (f"ppo:{agent}", f"onnx:{agent}", f"ppo:{agent / MODEL_FILE}"):
        result = evaluate("ArmReach-v0", spec, episodes=1)
        assert result["env_kwargs"] == RECORDED, spec
    # what the caller passes still applies, over the agent's record
    result = evaluate(
        "ArmReach-v0", f"onnx:{agent}", episodes=1, env_kwargs={"reward_type": "sparse"}
    )
    assert result["env_kwargs"] == {**RECORDED, "reward_type": "sparse"}


# ============================================================== 2. a broken export, no pickles
def _variant_names() -> st.SearchStrategy[str]:
    """Spellings of model.onnx other than the exact one (MODEL.ONNX, Model.onnx, ...)."""
    return (
        st.lists(st.booleans(), min_size=len(ONNX_FILE), max_size=len(ONNX_FILE))
        .map(
            lambda upper: "".join(
                c.upper() if up else c for c, up in zip(ONNX_FILE, upper, strict=True)
            )
        )
        .filter(lambda name: name != ONNX_FILE)
    )


BROKEN_EXPORTS: dict[str, Callable[[Path, Any], None]] = {
    "model.onnx is a directory": lambda d, _: (d / ONNX_FILE).mkdir(),
    "model.onnx is a dangling link": lambda d, _: (d / ONNX_FILE).symlink_to(d / "gone.onnx"),
    "model.onnx links to a directory": lambda d, _: (
        (d / "folder").mkdir(),
        (d / ONNX_FILE).symlink_to(d / "folder"),
    ),
    "a case variant alone": lambda d, name: shutil.copyfile(SHIPPED / ONNX_FILE, d / name),
    "a case variant beside model.onnx": lambda d, name: (
        shutil.copyfile(SHIPPED / ONNX_FILE, d / ONNX_FILE),
        shutil.copyfile(SHIPPED / ONNX_FILE, d / name),
    ),
    "actor.json only": lambda d, _: (d / "actor.json").write_text("{}"),
    "actor.npz only": lambda d, _: (d / "actor.npz").write_bytes(b"PK"),
    "actor.json + actor.npz": lambda d, _: (
        (d / "actor.json").write_text("{}"),
        (d / "actor.npz").write_bytes(b"PK"),
    ),
    "an export's temporary": lambda d, _: (d / f".{ONNX_FILE}.4242.tmp").write_bytes(b"\x08"),
}


@pytest.mark.parametrize("broken", sorted(BROKEN_EXPORTS))
@examples(6)
@given(variant=_variant_names(), extra_run_json=st.booleans())
def test_a_broken_export_is_refused_never_replaced_by_the_pickles(
    workdir: Path, env: gym.Env, broken: str, variant: str, extra_run_json: bool
) -> None:
    record("broken export", "tried")
    agent = fresh_agent(
        workdir,
        (MODEL_FILE, "vecnormalize.pkl", RUN_JSON)
        if extra_run_json
        else (MODEL_FILE, "vecnormalize.pkl"),
    )
    BROKEN_EXPORTS[broken](agent, variant)
    with no_unpickling():
        with pytest.raises(AgentLoadError) as refused:
            load_agent("ppo", agent, env)
        message = str(refused.value)
        assert str(agent) in message, message
        if "case variant" not in broken:  # (the variant's hint: rename it, or onnx:FILE)
            assert f"ppo:{agent / MODEL_FILE}" in message, message
        # the scoring kwargs are not read from elsewhere either
        with pytest.raises(AgentLoadError):
            trained_env_kwargs(agent)
    record("broken export", f"refused: {broken}")
    # Repaired (a good model.onnx, the rest left as it was: the removed format's files beside
    # it are then ignored), the directory loads its export, still without a pickle; naming the
    # model zip is how to ask for the SB3 files.
    for path in agent.iterdir():
        if path.name.casefold() == ONNX_FILE or path.name.startswith(f".{ONNX_FILE}"):
            shutil.rmtree(path) if path.is_dir() and not path.is_symlink() else path.unlink()
    shutil.copyfile(SHIPPED / ONNX_FILE, agent / ONNX_FILE)
    with no_unpickling():
        assert isinstance(load_agent("ppo", agent, env), OnnxPolicy)
        assert trained_env_kwargs(agent) == RECORDED
    if broken == "model.onnx is a directory":  # (once: SB3 takes a second to load)
        assert isinstance(load_agent("ppo", agent / MODEL_FILE, env), SB3Agent)


def test_a_model_zip_that_is_no_file_does_not_load_the_latest_checkpoint(workdir: Path) -> None:
    agent = fresh_agent(workdir, (RUN_JSON,))
    checkpoints = agent / CHECKPOINT_DIR
    checkpoints.mkdir()
    shutil.copyfile(SHIPPED / MODEL_FILE, checkpoints / "rl_model_8_steps.zip")
    files = {"model": "rl_model_8_steps.zip", "vecnormalize": None, "replay_buffer": None}
    (checkpoints / LATEST_FILE).write_text(json.dumps({"num_timesteps": 8, "files": files}))
    assert trained_env_kwargs(agent) == RECORDED  # (the checkpoint's own record)
    (agent / MODEL_FILE).symlink_to(agent / "gone.zip")
    with pytest.raises(AgentLoadError, match="dangling symbolic link"):
        trained_env_kwargs(agent)


# ====================================================================== 3. malformed archives
def _flip(raw: bytes, offsets: list[int]) -> bytes:
    data = bytearray(raw)
    for offset in offsets:
        data[offset % len(data)] ^= 0xFF
    return bytes(data)


def _set_header_field(raw: bytes, local: int, central: int, value: int, width: str) -> bytes:
    """Write `value` into a field of every local (offset `local`) and central (`central`)
    header: the encryption flag, the compression method."""
    data = bytearray(raw)
    for signature, offset in ((b"PK\x03\x04", local), (b"PK\x01\x02", central)):
        start = data.find(signature)
        while start >= 0:
            size = struct.calcsize(width)
            field = struct.unpack_from(width, data, start + offset)[0]
            struct.pack_into(
                width, data, start + offset, value(field) if callable(value) else value
            )
            start = data.find(signature, start + 4 + size)
    return bytes(data)


class Archive(bytes):
    """The bytes of a generated archive, shown by their size (hypothesis prints a failing
    example, and 200 kB of bytes say nothing)."""

    def __repr__(self) -> str:
        return f"<{len(self)} bytes>"


MALFORMATIONS = (
    "bytes flipped",
    "truncated",
    "compressed, then corrupted",
    "encrypted flag",
    "unknown compression",
    "data nested deeply",
    "data not an object",
    "data not UTF-8",
    "member twice",
    "too many members",
    "no data member",
    "garbage",
)


@st.composite
def malformed_archives(draw: st.DrawFn, kind: str) -> tuple[str, Archive]:
    kind, raw = draw(_malformed_archives(kind))
    return kind, Archive(raw)


@st.composite
def _malformed_archives(draw: st.DrawFn, kind: str) -> tuple[str, bytes]:
    """(what was done, the bytes of a model zip made from the shipped one by `kind`)."""
    members = members_of(SHIPPED / MODEL_FILE)
    raw = (SHIPPED / MODEL_FILE).read_bytes()
    if kind == "bytes flipped":
        offsets = draw(st.lists(st.integers(0, len(raw) - 1), min_size=1, max_size=8))
        return kind, _flip(raw, offsets)
    if kind == "truncated":
        return kind, raw[: draw(st.integers(0, len(raw) - 1))]
    if kind == "garbage":
        return kind, draw(st.binary(max_size=200))
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / MODEL_FILE
        if kind == "compressed, then corrupted":
            method = draw(
                st.sampled_from([zipfile.ZIP_DEFLATED, zipfile.ZIP_BZIP2, zipfile.ZIP_LZMA])
            )
            write_zip(path, members, method)
            built = path.read_bytes()
            # inside the members' compressed data (past the first local header's name)
            offsets = draw(st.lists(st.integers(60, len(built) // 2), min_size=1, max_size=6))
            return f"{kind} ({method})", _flip(built, offsets)
        if kind == "data nested deeply":
            depth = draw(st.integers(MAX_JSON_DEPTH + 1, 200_000))
            members["data"] = b'{"a": ' + b"[" * depth + b"]" * depth + b"}"
        elif kind == "data not an object":
            members["data"] = json.dumps(
                draw(st.one_of(json_scalars, st.lists(json_scalars)))
            ).encode()
        elif kind == "data not UTF-8":
            members["data"] = b"\xff\xfe" + members["data"]
        elif kind == "no data member":
            del members["data"]
        if kind == "member twice":
            name = draw(st.sampled_from(sorted(members)))
            write_zip(path, [*members.items(), (name, members[name])], zipfile.ZIP_STORED)
        elif kind == "too many members":
            extra = [(f"junk{i}", b"") for i in range(MAX_ARCHIVE_MEMBERS)]
            write_zip(path, [*members.items(), *extra], zipfile.ZIP_STORED)
        else:
            write_zip(path, members, zipfile.ZIP_STORED)
        built = path.read_bytes()
    if kind == "encrypted flag":
        return kind, _set_header_field(built, 6, 8, lambda flags: flags | 0x1, "<H")
    if kind == "unknown compression":
        method = draw(st.sampled_from([1, 6, 9, 97, 98, 99]))
        return f"{kind} ({method})", _set_header_field(built, 8, 10, method, "<H")
    return kind, built


@pytest.mark.parametrize("malformation", MALFORMATIONS)
@examples(8)
@given(data=st.data())
def test_a_malformed_model_zip_gives_the_loaders_error(
    workdir: Path, env: gym.Env, malformation: str, data: st.DataObject
) -> None:
    kind, raw = data.draw(malformed_archives(malformation), label="archive")
    record("malformed model zip", "tried")
    path = Path(tempfile.mkdtemp(dir=workdir)) / MODEL_FILE
    path.write_bytes(raw)
    shutil.copyfile(SHIPPED / "vecnormalize.pkl", path.parent / "vecnormalize.pkl")
    outcomes = []
    for name, call in (
        ("read_run_info", lambda: read_run_info(path)),
        ("trained_env_kwargs", lambda: trained_env_kwargs(path)),
        ("load_model", lambda: load_model("ppo", path)),
        ("load_agent", lambda: load_agent("ppo", path, env)),
    ):
        try:
            call()
        except AgentLoadError as error:
            assert str(path) in str(error), f"{kind}, {name}: {error}"
            outcomes.append("refused")
        except Exception as error:
            raise AssertionError(
                f"{kind}: {name} raised {type(error).__name__}, not AgentLoadError: {error}"
            ) from error
        else:
            outcomes.append("loaded")
    # The JSON-only reader checks the whole archive (CRCs included): what it accepts holds the
    # shipped members byte for byte (a flip in a field nothing reads, such as a local header's
    # time, changes none), and SB3 loads it.
    if outcomes[0] == "loaded":
        assert kind.startswith(("bytes flipped", "compressed, then corrupted")), kind
        assert members_of(path) == members_of(SHIPPED / MODEL_FILE), kind
        assert outcomes == ["loaded"] * 4, (kind, outcomes)
    record("malformed model zip", f"{outcomes[0]}: {kind.split(' (')[0]}")


def test_a_deeply_nested_onnx_metadata_value_is_refused(workdir: Path, env: gym.Env) -> None:
    """The export's JSON metadata is read with the same bound (json's RecursionError was raw)."""
    for depth in (MAX_JSON_DEPTH + 1, 100_000):
        agent = fresh_agent(workdir, (ONNX_FILE,))
        model = onnx.load(agent / ONNX_FILE)
        for prop in model.metadata_props:
            if prop.key == "arm_envs.env_kwargs":
                prop.value = "[" * depth + "]" * depth
        (agent / ONNX_FILE).write_bytes(model.SerializeToString())
        for call in (load_onnx, trained_env_kwargs):
            with pytest.raises(AgentLoadError, match=rf"{agent / ONNX_FILE}.*nested deeper"):
                call(agent, env) if call is load_onnx else call(agent)


# ============================================================== checkpoint records (latest.json)
record_values = st.one_of(
    json_scalars,
    st.just(8),
    st.lists(json_scalars, max_size=3),
    st.dictionaries(st.text(max_size=5), json_scalars, max_size=3),
)
file_names = st.one_of(
    st.none(),
    st.sampled_from(
        [
            "rl_model_8_steps.zip",
            "rl_model_16_steps.zip",
            "rl_model_vecnormalize_8_steps.pkl",
            "../../other/model.zip",
            "/etc/passwd",
            "sub/rl_model_8_steps.zip",
            "rl_model_8_steps.zip/..",
            "",
        ]
    ),
    json_scalars,
)
VALID_LATEST = {
    "num_timesteps": 8,
    "wall_clock_s": 1.5,
    "eval_s": 0.5,
    "files": {
        "model": "rl_model_8_steps.zip",
        "vecnormalize": "rl_model_vecnormalize_8_steps.pkl",
        "replay_buffer": None,
    },
}


@st.composite
def latest_records(draw: st.DrawFn) -> Any:
    """A valid checkpoint record with up to three of its fields (or files' entries) replaced
    by other values, removed or added; now and then no record at all (any JSON value)."""
    if draw(st.integers(0, 9)) == 0:
        return draw(record_values)
    latest = json.loads(json.dumps(VALID_LATEST))
    for _ in range(draw(st.integers(0, 3))):
        where = draw(st.sampled_from(["top", "files"]))
        target = (
            latest
            if where == "top" or not isinstance(latest.get("files"), dict)
            else latest["files"]
        )
        keys = sorted(target) + (["other"] if where == "top" else ["other", "model"])
        key = draw(st.sampled_from(keys))
        if draw(st.integers(0, 4)) == 0:
            target.pop(key, None)
        elif where == "files":
            target[key] = draw(file_names)
        else:
            target[key] = draw(st.one_of(st.just(16), record_values))
    return latest


@examples(150)
@given(latest=latest_records())
def test_a_checkpoint_record_names_only_its_own_files(workdir: Path, latest: Any) -> None:
    record("latest.json", "tried")
    run = Path(tempfile.mkdtemp(dir=workdir))
    (run / "other").mkdir()
    (run / "other" / MODEL_FILE).write_bytes(b"another run's model")
    checkpoints = run / CHECKPOINT_DIR
    checkpoints.mkdir()
    for steps in (8, 16):
        for path in checkpoint_paths(checkpoints, steps).values():
            path.write_bytes(b"a checkpoint file")
    (checkpoints / LATEST_FILE).write_text(json.dumps(latest))
    try:
        got = read_latest_checkpoint(run)
    except (AgentLoadError, FileNotFoundError) as error:
        assert str(checkpoints / LATEST_FILE) in str(error), error
        record("latest.json", "refused")
        return
    steps = got["num_timesteps"]
    assert isinstance(steps, int) and not isinstance(steps, bool) and steps >= 0
    assert "model" in got["files"]
    for key, path in got["files"].items():
        assert path == checkpoint_paths(checkpoints, steps)[key], (key, path)
    assert np.isfinite(got.get("wall_clock_s", 0.0)) and got.get("wall_clock_s", 0.0) >= 0
    record("latest.json", "accepted")
