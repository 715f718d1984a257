"""Config files at the seams (issue 18, class 3): every YAML reader bounded, keys unique and
strings, class names allow-listed before any import, comparison entries refused, not coerced.

Property tests in the style of tests/test_properties.py (hypothesis, its `examples` settings and
its `time_limit` alarm): generated YAML text (random mappings, anchors and aliases up to and past
the expansion bound, duplicate keys, non-string keys, files around the size bound), random
dotted class paths in zoo hyperparameter files, random comparison entries. Each case either
loads to the value the text means or raises a `ConfigError` naming the file, within
`SECONDS` seconds, and never imports a module off the allow-list. An oracle written here from
the YAML spec (what the text means, how many nodes it expands to) says which.

The readers: `baselines.config.load_yaml` and what reads through it (`controller_gains` /
`make_policy(config=)` for controllers.yaml, `compare.load_entries` for compare.yaml,
`zoo_config.load_run_config` / `load_config_file` for the zoo's .yml files).
"""

from __future__ import annotations

import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import event, given
from hypothesis import strategies as st
from test_properties import HangError, examples, time_limit

import baselines.compare as compare
from baselines import controller_gains, make_policy, policy_names
from baselines.config import (
    MAX_CONFIG_BYTES,
    MAX_CONFIG_DEPTH,
    MAX_CONFIG_NODES,
    ConfigError,
    load_yaml,
)
from baselines.rl.zoo_config import ALLOWED_CLASS_MODULES, load_config_file, load_run_config

#: Seconds one read may take (a refused alias bomb takes milliseconds; 1 MB of YAML about 1 s).
SECONDS = 10.0


def _write(directory: str | Path, content: str | bytes, name: str = "config.yaml") -> Path:
    path = Path(directory) / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    return path


def _read(call: Callable[[], Any], what: str) -> tuple[Any, ConfigError | None]:
    """(value, None) or (None, the ConfigError), under the alarm; any other error fails."""
    started = time.perf_counter()
    try:
        with time_limit(SECONDS, what):
            return call(), None
    except HangError:
        raise
    except ConfigError as error:
        return None, error
    finally:
        assert time.perf_counter() - started < SECONDS + 1, what


# =============================================================== generated YAML documents
#: Characters YAML prints as they are (letters, digits, punctuation, spaces).
_TEXT = st.text(
    st.characters(categories=("L", "N", "P", "Zs"), exclude_characters="\x85\u2028\u2029"),
    max_size=10,
)
_KEY = st.text(
    st.characters(categories=("L", "N"), max_codepoint=0x2FF) | st.sampled_from("_-. "),
    min_size=1,
    max_size=8,
)
_SCALAR = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=False, allow_infinity=False),
    _TEXT,
)
_VALUE = st.recursive(
    _SCALAR,
    lambda children: st.lists(children, max_size=4) | st.dictionaries(_KEY, children, max_size=4),
    max_leaves=16,
)
_DOCUMENT = st.dictionaries(_KEY, _VALUE, max_size=6)


def _flow(value: Any) -> str:
    """`value` as one line of flow YAML (dumped inside a list, whose brackets are cut)."""
    return yaml.safe_dump([value], default_flow_style=True, width=10**9, allow_unicode=True)[1:-2]


def _nodes(value: Any) -> int:
    """How many YAML nodes `value` is (a mapping's keys are nodes too)."""
    if isinstance(value, list):
        return 1 + sum(_nodes(item) for item in value)
    if isinstance(value, dict):
        return 1 + sum(1 + _nodes(item) for item in value.values())
    return 1


def _has_non_string_key(value: Any) -> bool:
    if isinstance(value, list):
        return any(_has_non_string_key(item) for item in value)
    if isinstance(value, dict):
        return any(not isinstance(k, str) or _has_non_string_key(v) for k, v in value.items())
    return False


@examples(120)
@given(
    base=_VALUE,
    width=st.integers(1, 12),
    levels=st.integers(0, 6),
    use=st.booleans(),
)
def test_aliases_load_within_the_bound_and_are_refused_past_it(
    base: Any, width: int, levels: int, use: bool
) -> None:
    """A chain of anchors, each a list of `width` aliases of the one before ("billion laughs"
    for width 10, 9 levels): loads to the value it means while it expands to at most
    MAX_CONFIG_NODES nodes, else refused fast, without expanding."""
    lines = [f"l0: &l0 {_flow(base)}"]
    expected: dict[str, Any] = {"l0": base}
    sizes = [_nodes(base)]
    for level in range(1, levels + 1):
        lines.append(f"l{level}: &l{level} [{', '.join([f'*l{level - 1}'] * width)}]")
        expected[f"l{level}"] = [expected[f"l{level - 1}"]] * width
        sizes.append(1 + width * sizes[-1])
    if use:  # (an alias of the last anchor under another key, as a config would reuse one)
        lines.append(f"again: *l{levels}")
        expected["again"] = expected[f"l{levels}"]
        sizes.append(sizes[-1])
    if isinstance(base, dict):  # a merge key, overridden: YAML's form of "base, but k: 1"
        lines.append("merged: {<<: *l0, k: 1}")
        expected["merged"] = {**base, "k": 1}
        sizes.append(1 + (1 + sizes[0]) + 2)
    total = 1 + sum(1 + size for size in sizes)  # (the root mapping, each key and its value)
    with tempfile.TemporaryDirectory() as directory:
        path = _write(directory, "\n".join(lines) + "\n")
        started = time.perf_counter()
        value, error = _read(lambda: load_yaml(path), "load_yaml (aliases)")
        elapsed = time.perf_counter() - started
    event("loaded" if error is None else "refused")
    if total <= MAX_CONFIG_NODES:
        assert error is None, error
        assert value == expected
    else:
        assert error is not None, f"{total} nodes loaded"
        assert str(path) in str(error) and f"more than {MAX_CONFIG_NODES}" in str(error)
        assert elapsed < 2.0  # (refused while composed, not after building the expansion)


@examples(60)
@given(depth=st.integers(1, 2 * MAX_CONFIG_DEPTH), kind=st.sampled_from(["[", "{a: "]))
def test_nesting_is_bounded(depth: int, kind: str) -> None:
    close = "]" if kind == "[" else "}"
    text = "top: " + kind * depth + "1" * (kind != "[") + close * depth + "\n"
    with tempfile.TemporaryDirectory() as directory:
        path = _write(directory, text)
        value, error = _read(lambda: load_yaml(path), "load_yaml (deep)")
    # levels: the root mapping, the `depth` collections, and for mappings the innermost scalars
    if depth + 1 + (kind != "[") <= MAX_CONFIG_DEPTH:
        assert error is None, error
        assert isinstance(value, dict) and list(value) == ["top"]
    else:
        assert error is not None and str(path) in str(error) and "levels deep" in str(error)


@examples(100)
@given(
    document=st.dictionaries(_KEY, _VALUE, min_size=1, max_size=5),
    data=st.data(),
    nested=st.booleans(),
)
def test_a_duplicate_key_is_refused_with_its_line(
    document: dict[str, Any], data: st.DataObject, nested: bool
) -> None:
    key = data.draw(st.sampled_from(sorted(document)))
    again = data.draw(_SCALAR)
    body = yaml.safe_dump(document, allow_unicode=True, sort_keys=False)
    body += yaml.safe_dump({key: again}, allow_unicode=True)
    if nested:  # the same, one level down
        body = "outer:\n" + "".join(f"  {line}\n" for line in body.splitlines())
    with tempfile.TemporaryDirectory() as directory:
        path = _write(directory, body)
        _, error = _read(lambda: load_yaml(path), "load_yaml (duplicate)")
    assert error is not None, "a duplicate key was accepted"
    message = str(error)
    assert message.startswith(f"{path}: line ") and f"duplicate key {key!r}" in message


_ANY_KEY = st.one_of(
    _KEY,
    st.integers(-100, 100),
    st.booleans(),
    st.none(),
    st.floats(allow_nan=False, allow_infinity=False),
)


@examples(200)
@given(
    document=_DOCUMENT
    | st.dictionaries(
        _ANY_KEY,
        st.recursive(
            _SCALAR,
            lambda c: st.lists(c, max_size=3) | st.dictionaries(_ANY_KEY, c, max_size=3),
            max_leaves=8,
        ),
        max_size=5,
    ),
    flow=st.booleans(),
)
def test_a_mapping_loads_as_written_unless_a_key_is_not_a_string(
    document: dict[Any, Any], flow: bool
) -> None:
    """Random mappings, block or flow style: those with string keys only load as written;
    those with a `1:`, `true:`, `null:` or `1.5:` key anywhere (YAML 1.1 reads `on:` / `yes:` as
    true too) are refused, naming the file."""
    with tempfile.TemporaryDirectory() as directory:
        text = yaml.safe_dump(
            document, default_flow_style=flow, allow_unicode=True, sort_keys=False
        )
        path = _write(directory, text)
        value, error = _read(lambda: load_yaml(path), "load_yaml (keys)")
    event("loaded" if error is None else "refused")
    if _has_non_string_key(document):
        assert error is not None and str(path) in str(error) and "is not a string" in str(error)
    else:
        assert error is None, error
        assert value == document


@examples(16)
@given(
    size=st.one_of(
        st.integers(5, 2000),
        st.integers(MAX_CONFIG_BYTES - 64, MAX_CONFIG_BYTES + 64),
        st.integers(2 * MAX_CONFIG_BYTES, 3 * MAX_CONFIG_BYTES),
    )
)
def test_a_file_over_the_size_bound_is_refused(size: int) -> None:
    text = "a: " + "x" * (size - 4) + "\n"  # (size bytes)
    with tempfile.TemporaryDirectory() as directory:
        path = _write(directory, text)
        value, error = _read(lambda: load_yaml(path), "load_yaml (size)")
    if size <= MAX_CONFIG_BYTES:
        assert error is None, error
        assert value == {"a": "x" * (size - 4)}
    else:
        assert error is not None
        assert str(error) == (
            f"{path}: {size} bytes; a config file may hold at most {MAX_CONFIG_BYTES} bytes"
        )


# ======================================================= every reader goes through load_yaml
_BOMB = "a: &a [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{c}: &{c} [{', '.join([f'*{p}'] * 10)}]\n"
    for p, c in zip("abcdefgh", "bcdefghi", strict=True)
)
#: (file name, a valid file, a reader); the test puts an alias bomb or a duplicate key in it
READERS: list[tuple[str, str, Callable[[Path], Any]]] = [
    ("gains.yaml", "ik:\n  kp: 100.0\n", lambda p: controller_gains("ik", "ArmReach-v0", p)),
    ("gains.yaml", "ik:\n  kp: 100.0\n", lambda p: make_policy("ik", _reach_env(), config=p)),
    (
        "compare.yaml",
        "comparisons:\n  - env: ArmReach-v0\n    policies: [ik]\n",
        compare.load_entries,
    ),
    (
        "ppo.yml",
        "ArmReach-v0:\n  n_timesteps: 100\n  policy: MultiInputPolicy\n",
        lambda p: load_run_config("ppo", "ArmReach-v0", p),
    ),
    (
        "ppo.yml",
        "ArmReach-v0:\n  n_timesteps: 100\n  policy: MultiInputPolicy\n",
        lambda p: load_config_file("ppo", p),
    ),
]
READER_IDS = ["controller_gains", "make_policy", "load_entries", "load_run_config", "load_file"]
_ENVS: list[Any] = []


def _reach_env() -> Any:
    if not _ENVS:
        import gymnasium as gym

        _ENVS.append(gym.make("ArmReach-v0"))
    return _ENVS[0]


@pytest.mark.parametrize(("name", "valid", "reader"), READERS, ids=READER_IDS)
def test_every_reader_refuses_an_alias_bomb_and_a_duplicate_key(
    name: str, valid: str, reader: Callable[[Path], Any], tmp_path: Path
) -> None:
    path = _write(tmp_path, valid, name)
    _, error = _read(lambda: reader(path), name)
    assert error is None, error  # (the valid file reads)
    # the bomb under an unknown key would be refused as unknown: put it under the first
    # entry's last key (a mapping's value), as a value the reader would walk or copy
    path.write_text(_BOMB + valid.rstrip("\n").rsplit(":", 1)[0] + ": *i\n")
    _, error = _read(lambda: reader(path), f"{name} (bomb)")
    assert error is not None and f"more than {MAX_CONFIG_NODES} YAML nodes" in str(error)
    assert str(path) in str(error)
    last_line = valid.splitlines()[-1]
    path.write_text(valid + last_line + "\n")
    _, error = _read(lambda: reader(path), f"{name} (duplicate)")
    assert error is not None and "duplicate key" in str(error) and str(path) in str(error)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("a: &a [1, *a]\n", "alias *a refers to a node that contains it"),
        ("a: &a {b: *a}\n", "alias *a refers to a node that contains it"),
        ("on: 1\n", "mapping key 'on' is not a string (YAML reads it as bool)"),
        ("? [a, b]\n: 1\n", "a mapping key that is a list or mapping"),
    ],
)
def test_malformed_yaml_names_the_file(text: str, message: str, tmp_path: Path) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError, match=f"^{path}") as error:
        load_yaml(path)
    assert message in str(error.value)


def test_a_folder_or_non_utf8_file_names_the_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=f"{tmp_path}: not a regular file"):
        load_yaml(tmp_path)
    path = _write(tmp_path, b"a: \xff\n")
    with pytest.raises(ConfigError, match=f"{path}: not UTF-8 text"):
        load_yaml(path)


def test_the_zoo_config_is_read_once_by_load_yaml(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """rl_zoo3's read_hyperparameters re-read the file with plain safe_load (no bounds,
    duplicate keys last-wins) and pprinted the entry (expanding shared aliases)."""
    from rl_zoo3.exp_manager import ExperimentManager

    def refuse(self: Any) -> Any:
        raise AssertionError("the zoo read the config file itself")

    monkeypatch.setattr(ExperimentManager, "read_hyperparameters", refuse)
    path = _write(
        tmp_path,
        "default:\n  n_timesteps: 300\n  policy: MultiInputPolicy\n"
        "ArmReach-v0:\n  n_timesteps: 200\n  policy: MultiInputPolicy\n",
        "ppo.yml",
    )
    assert load_run_config("ppo", "ArmReach-v0", path).n_timesteps == 200
    assert load_run_config("ppo", "ArmTrack-v0", path).n_timesteps == 300  # (the fallback)


# ========================================================= dotted class paths in zoo configs
@contextmanager
def _planted_modules(directory: Path, names: list[str]) -> Iterator[Path]:
    """Modules `names` in `directory`, first on sys.path and the working directory, each
    writing `directory`/imported-<name> when imported (and defining every class a config may
    name); yields the directory. sys.path, sys.modules and the cwd are restored after."""
    import os

    for name in names:
        (directory / f"{name}.py").write_text(
            f"open({str(directory / f'imported-{name}')!r}, 'w').close()\n"
            "import gymnasium as gym\n"
            "from stable_baselines3.common.callbacks import BaseCallback\n"
            "from stable_baselines3.common.policies import MultiInputActorCriticPolicy\n"
            "class Planted(BaseCallback):\n    pass\n"
            "class Wrapper(gym.Wrapper):\n    pass\n"
            "class Policy(MultiInputActorCriticPolicy):\n    pass\n"
        )
    cwd = os.getcwd()
    sys.path.insert(0, str(directory))
    os.chdir(directory)
    try:
        yield directory
    finally:
        os.chdir(cwd)
        sys.path.remove(str(directory))
        for name in names:
            sys.modules.pop(name, None)


PLANTED = ["planted_mod", "evil"]
_MODULES = [
    *PLANTED,
    *(module for modules in ALLOWED_CLASS_MODULES.values() for module in modules),
    "os.path",
    "os",
    "stable_baselines3.common.callbacks",
    "stable_baselines3.common.policies",
    "gymnasium.wrappers",
    "baselines.rl",
    "baselines.rl.agents.sub",
    "planted_mod.sub",
]
_CLASSES = [
    "Planted",
    "Wrapper",
    "Policy",
    "join",
    "system",
    "CheckpointCallback",
    "ProgressFileCallback",
    "JointSpeedPenalty",
    "GoalErrorPolicy",
    "SB3Agent",
    "EvalCallback",
    "",
    "1x",
]
_DOTTED = st.one_of(
    st.builds(lambda m, c: f"{m}.{c}", st.sampled_from(_MODULES), st.sampled_from(_CLASSES)),
    st.lists(st.sampled_from(["evil", "planted_mod", "x", "", "os"]), min_size=2, max_size=4).map(
        ".".join
    ),
)
_CLASS_VALUE = st.one_of(
    _DOTTED,
    st.builds(lambda name: {name: {}}, _DOTTED),
    st.lists(st.one_of(_DOTTED, st.builds(lambda name: {name: {}}, _DOTTED)), max_size=3),
)
_ZOO_ENTRY = st.fixed_dictionaries(
    {"n_timesteps": st.just(100)},
    optional={
        "policy": st.one_of(st.sampled_from(["MultiInputPolicy", "MlpPolicy"]), _DOTTED),
        "env_wrapper": _CLASS_VALUE,
        "callback": _CLASS_VALUE,
    },
)


def _class_names(value: Any) -> list[str]:
    items = value if isinstance(value, list) else [value]
    return [next(iter(item)) if isinstance(item, dict) else item for item in items]


def _refused_names(entry: dict[str, Any]) -> list[str]:
    """The dotted names of `entry` off the allow-list (the oracle: a name is allowed when it
    is "<allowed module>.<identifier>" for its key)."""
    found = []
    named = [("policy", [entry["policy"]])] if "." in str(entry.get("policy", "")) else []
    named += [
        (key, _class_names(entry[key])) for key in ("env_wrapper", "callback") if key in entry
    ]
    for key, names in named:
        for name in names:
            module, _, cls = name.rpartition(".")
            if module not in ALLOWED_CLASS_MODULES[key] or not cls.isidentifier():
                found.append(name)
    return found


@examples(80)
@given(
    used=_ZOO_ENTRY,
    others=st.dictionaries(st.sampled_from(["ArmTrack-v0", "ArmImpedance-v0"]), _ZOO_ENTRY),
)
def test_no_class_off_the_allow_list_is_imported_from_any_entry(
    used: dict[str, Any], others: dict[str, dict[str, Any]]
) -> None:
    """Random dotted paths in every entry: a name off the allow-list in any entry (not only the
    one read) is refused, naming the file, the entry and the name, and nothing is imported:
    the planted modules (on sys.path and in the cwd) never run."""
    used = {"policy": "MultiInputPolicy", **used}
    content = {"ArmReach-v0": used, **others}
    with tempfile.TemporaryDirectory() as directory, _planted_modules(Path(directory), PLANTED):
        path = _write(directory, yaml.safe_dump(content, sort_keys=False), "ppo.yml")
        for read in (
            lambda: load_run_config("ppo", "ArmReach-v0", path),
            lambda: load_config_file("ppo", path),
        ):
            _, error = _read(read, "zoo config (dotted paths)")
            imported = sorted(p.name for p in Path(directory).glob("imported-*"))
            assert not imported, f"a planted module ran: {imported}"
            assert not any(name in sys.modules for name in PLANTED)
            refused = {env_id: _refused_names(entry) for env_id, entry in content.items()}
            event(
                "accepted"
                if error is None
                else "off the allow-list"
                if any(refused.values())
                else "allowed names, refused later"
            )
            if any(refused.values()):
                assert error is not None, f"accepted {refused}"
                message = str(error)
                assert message.startswith(f"{path}: ") and "is not allowed" in message
                assert any(
                    message.startswith(f"{path}: {env_id}: ")
                    and any(repr(n) in message for n in names)
                    for env_id, names in refused.items()
                    if names
                ), message
            elif error is not None:  # allowed names of classes that are not there, or unfit
                assert str(error).startswith(f"{path}: "), error


# ============================================================== comparison entries (compare)
_BAD = object()  # (the oracle's mark for a value load_entries must refuse)
_VALID_ENV = st.sampled_from(["ArmReach-v0", "ArmTrack-v0", "ArmImpedance-v0"])
_ENV = st.one_of(
    _VALID_ENV,
    _VALID_ENV,
    _VALID_ENV,
    _VALID_ENV,
    st.sampled_from(["evil:ArmReach-v0", "Nope-v0", "", "armreach-v0"]).map(lambda v: (_BAD, v)),
    st.sampled_from([5, None, ["ArmReach-v0"], True]).map(lambda v: (_BAD, v)),
)
_COUNT_BAD = st.sampled_from(["3", 2.5, 2.0, True, False, None, [3], {"n": 3}])


def _count(low: int, high: int) -> st.SearchStrategy[Any]:
    return st.one_of(
        st.integers(low, min(high, low + 500)),
        st.integers(low, min(high, low + 500)),
        st.integers(low, min(high, low + 500)),
        st.integers(high - 5, high),
        st.integers(high + 1, high + 10**6).map(lambda v: (_BAD, v)),
        st.integers(low - 10**6, low - 1).map(lambda v: (_BAD, v)),
        _COUNT_BAD.map(lambda v: (_BAD, v)),
    )


_VALID_POLICIES = st.lists(st.sampled_from(policy_names()), max_size=4, unique=True)
_POLICIES = st.one_of(
    _VALID_POLICIES,
    _VALID_POLICIES,
    _VALID_POLICIES,
    st.lists(st.sampled_from(policy_names()), min_size=1, max_size=3).map(
        lambda names: (_BAD, [*names, names[0]])  # (a name listed twice)
    ),
    st.sampled_from(["ik", "ik, osc", 0, 5, {"ik": 1}]).map(lambda v: (_BAD, v)),
    st.sampled_from([["ppo:/tmp/agent"], ["onnx:model.onnx"], ["ik", "nope"], [1], [None]]).map(
        lambda v: (_BAD, v)
    ),
)
_ENV_KWARGS = st.one_of(
    st.none(),
    st.none(),
    st.fixed_dictionaries(
        {}, optional={"control_mode": st.just("torque"), "frame_skip": st.just(5)}
    ),
    st.sampled_from(
        [{"render_mode": "human"}, {"contol_mode": "torque"}, [1], "torque", {"x": 1}]
    ).map(lambda v: (_BAD, v)),
)
_METRICS = st.one_of(
    st.lists(_TEXT, max_size=3),
    st.lists(_TEXT, max_size=3),
    st.sampled_from(["success_rate", [1], {"a": 1}]).map(lambda v: (_BAD, v)),
)
_ENTRY = st.fixed_dictionaries(
    {"env": _ENV},
    optional={
        "env_kwargs": _ENV_KWARGS,
        "policies": _POLICIES,
        "episodes": _count(1, compare.MAX_EPISODES),
        "seed": _count(0, compare.MAX_SEED),
        "metrics": _METRICS,
    },
).flatmap(  # (an unknown key in about one entry in five)
    lambda entry: st.sampled_from([entry, entry, entry, entry, {**entry, "episods": (_BAD, 3)}])
)


#: Entries of valid values only (the oracle's "accept" side, which random mixes rarely reach)
_VALID_ENTRY = st.fixed_dictionaries(
    {"env": _VALID_ENV},
    optional={
        "env_kwargs": st.none()
        | st.fixed_dictionaries({}, optional={"control_mode": st.just("torque")}),
        "policies": _VALID_POLICIES,
        "episodes": st.integers(1, compare.MAX_EPISODES),
        "seed": st.integers(0, compare.MAX_SEED),
        "metrics": st.lists(_TEXT, max_size=3),
    },
)


def _split(entry: dict[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """(the entry as written, the keys the oracle marked bad)."""
    written, bad = {}, []
    for key, value in entry.items():
        if isinstance(value, tuple) and value and value[0] is _BAD:
            written[key] = value[1]
            bad.append(key)
        else:
            written[key] = value
    if "env" in bad:  # (for an env that is not one, only the keys' names are looked at)
        bad = [key for key in bad if key in ("env", "episods")]
    return written, bad


@examples(150)
@given(
    entries=st.lists(_VALID_ENTRY, min_size=1, max_size=3)
    | st.lists(_ENTRY, min_size=1, max_size=3)
)
def test_a_comparison_entry_is_checked_not_coerced(entries: list[dict[str, Any]]) -> None:
    """Random entries, each value valid or not by the oracle: load_entries returns them as
    written when every one is valid; else the ConfigError names the file, the first bad entry
    (index, env id) and one of its bad keys."""
    split = [_split(entry) for entry in entries]
    written = [entry for entry, _ in split]
    with tempfile.TemporaryDirectory() as directory:
        path = _write(directory, yaml.safe_dump({"comparisons": written}, sort_keys=False))
        value, error = _read(lambda: compare.load_entries(path), "load_entries")
    bad = [(i, keys) for i, (_, keys) in enumerate(split) if keys]
    event("accepted" if error is None else "refused")
    if not bad:
        assert error is None, error
        assert value == written
        return
    assert error is not None, f"accepted {written}"
    index, keys = bad[0]
    message = str(error)
    assert message.startswith(f"{path}: comparisons[{index}]"), message
    forms = {"episods": ["unknown key(s) ['episods']"]}
    assert any(
        form in message
        for key in keys
        for form in forms.get(key, [f"{key}: ", f"{key} must", f"'{key}' must"])
    ), (keys, message)


def test_a_comparison_config_is_refused_before_any_episode(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """compare's CLI: a bad entry (here the second, a value the env refuses) stops the run
    before the first entry's episodes, with the file, the entry and the key."""
    ran: list[str] = []
    monkeypatch.setattr(compare, "evaluate", lambda *a, **k: ran.append("evaluate"))
    monkeypatch.setattr(compare, "shipped_agents", lambda env_id, env_kwargs: [])
    path = _write(
        tmp_path,
        "comparisons:\n  - env: ArmReach-v0\n    policies: [ik]\n"
        "  - env: ArmReach-v0\n    env_kwargs: {control_mode: warp}\n    policies: [ik]\n",
    )
    assert compare.main(["--config", str(path), "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert f"{path}: comparisons[1] (ArmReach-v0): env_kwargs:" in error and "warp" in error
    assert ran == []
