"""baselines.outputs: output paths checked before work starts, strict JSON."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from baselines.outputs import output_file, output_folder, strict_json, write_json

_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner),
    max_leaves=20,
)


@given(_values)
def test_strict_json_is_json_with_null_for_non_finite(value):
    text = strict_json(value)

    # json.loads with parse_constant refuses NaN / Infinity / -Infinity tokens
    def refuse(token):
        raise ValueError(token)

    loaded = json.loads(text, parse_constant=refuse)

    def same(original, read):
        if isinstance(original, float) and not math.isfinite(original):
            return read is None
        if isinstance(original, dict):
            return list(map(str, original)) == list(read) and all(
                same(v, read[str(k)]) for k, v in original.items()
            )
        if isinstance(original, list):
            return len(original) == len(read) and all(map(same, original, read))
        return original == read

    assert same(value, loaded)


def test_numpy_values_become_json():
    text = strict_json({"a": np.float32(1.5), "b": np.array([np.nan, 2.0]), "c": np.int64(3)})
    assert json.loads(text) == {"a": 1.5, "b": [None, 2.0], "c": 3}


def test_write_json_writes_the_file(tmp_path):
    path = write_json(tmp_path / "sub" / "out.json", {"x": float("inf")})
    assert json.loads(path.read_text()) == {"x": None}


def test_output_file_refuses_a_directory_and_a_file_parent(tmp_path):
    with pytest.raises(ValueError, match="--json must be a file path"):
        output_file(tmp_path, "--json")
    blocker = tmp_path / "plain"
    blocker.write_text("x")
    with pytest.raises(ValueError, match=r"--json: .*plain is a file"):
        output_file(blocker / "out.json", "--json")
    assert output_file(tmp_path / "new" / "deeper" / "out.json", "--json").name == "out.json"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_output_file_refuses_a_read_only_folder(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        with pytest.raises(ValueError, match="not writable"):
            output_file(folder / "out.json", "--json")
    finally:
        folder.chmod(0o700)


def test_output_folder_refuses_a_file(tmp_path):
    blocker = tmp_path / "plain"
    blocker.write_text("x")
    with pytest.raises(ValueError, match="--plot must be a folder"):
        output_folder(blocker, "--plot")
    with pytest.raises(ValueError, match="is a file"):
        output_folder(blocker / "below", "--plot")
    assert output_folder(tmp_path / "new", "--plot") == tmp_path / "new"
