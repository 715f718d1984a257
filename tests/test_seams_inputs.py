"""Seams, inputs (issue 18, class 7, the target-file half): target files and arrays.

The property, for any file given as `reach_analysis`'s targets (any dtype, shape, values, or
another format: .npz, pickles, text, empty, truncated, random bytes, a folder): either it loads as
a C-contiguous (N, 3) float64 array of finite numbers equal to what was saved (the documented
exact conversion of float16/32/64 and integers), or it raises a clear error (a `TargetsError`,
a ValueError, or FileNotFoundError) that names the file. Never a crash from inside numpy, a
silent conversion (complex's imaginary part dropped, bools as 0/1, long double narrowed), an
unpickling, or a read of data beyond the documented bound (`MAX_TARGETS`).

In the style of tests/test_properties.py (its `examples` settings and case counts, printed at
the end of the module), sized to run in the fast tier: a few seconds a test.
"""

from __future__ import annotations

import math
import pickle
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from seam_cases import CaseCounts, examples

from arm_envs.robot import Arm
from arm_envs.workspace import Workspace
from baselines import reach_analysis
from baselines.reach_analysis import MAX_TARGETS, TargetsError, analyse, check_targets, load_targets

COUNTS = CaseCounts("hypothesis cases tried per input (test_seams_inputs):")
record = COUNTS.record
_report_counts = COUNTS.fixture()


# ----------------------------------------------------------------------------- strategies
ACCEPTED_DTYPES = [
    np.float16,
    np.float32,
    np.float64,
    ">f8",  # (the other byte order)
    np.int8,
    np.int32,
    np.int64,
    np.uint8,
    np.uint64,
]
REFUSED_DTYPES = [
    np.longdouble,
    np.bool_,
    np.complex64,
    np.complex128,
    "U4",
    "S4",
    "datetime64[s]",
    "timedelta64[s]",
]


def weighted(*choices: tuple[int, st.SearchStrategy[Any]]) -> st.SearchStrategy[Any]:
    """One of the strategies, each `weight` times in sum(weights) (st.one_of draws evenly)."""
    table = [strategy for weight, strategy in choices for _ in range(weight)]
    return st.integers(0, len(table) - 1).flatmap(lambda i: table[i])


def shapes() -> st.SearchStrategy[tuple[int, ...]]:
    """(N, 3) mostly, and its relatives: (3,), (N, 2), (0, 3), (N, 3, 1), any small shape."""
    return weighted(
        (6, st.integers(1, 12).map(lambda n: (n, 3))),
        (2, st.sampled_from([(3,), (0, 3), (4, 2), (2, 4), (3, 3, 1), (1, 3, 1), ()])),
        (2, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=5)),
    )


def target_arrays() -> st.SearchStrategy[np.ndarray]:
    """Arrays of any dtype that np.save writes without pickling, any values (NaN, inf,
    extremes, integers near 2**53 and beyond)."""
    accepted = st.sampled_from(ACCEPTED_DTYPES).flatmap(
        lambda dtype: shapes().flatmap(lambda shape: hnp.arrays(np.dtype(dtype), shape))
    )
    refused = st.sampled_from(REFUSED_DTYPES).flatmap(
        lambda dtype: shapes().flatmap(lambda shape: hnp.arrays(np.dtype(dtype), shape))
    )
    structured = st.integers(1, 4).map(
        lambda n: np.zeros(n, dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")])
    )
    return weighted((6, accepted), (3, refused), (1, structured))


def write_file(folder: Path, kind: str, array: np.ndarray, junk: bytes) -> Path:
    """`array` (or `junk`) written as `kind`; the path."""
    path = folder / f"targets-{kind}.npy"
    if kind == "npy":
        np.save(path, array, allow_pickle=False)
    elif kind == "object-npy":  # a pickled object array inside a .npy
        np.save(path, array.astype(object), allow_pickle=True)
    elif kind == "npz":
        np.savez(path.with_suffix(""), targets=array)
        path.with_suffix(".npz").rename(path)
    elif kind == "pickle":
        path.write_bytes(pickle.dumps(array))
    elif kind == "text":
        path.write_text("\n".join(str(row) for row in np.atleast_1d(array).tolist()))
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "truncated":
        np.save(path, array, allow_pickle=False)
        data = path.read_bytes()
        path.write_bytes(data[: max(1, len(data) - 1 - len(junk) % 9)])
    elif kind == "junk":
        path.write_bytes(junk)
    elif kind == "junk-after-magic":
        path.write_bytes(b"\x93NUMPY" + junk)
    elif kind == "zip":
        with zipfile.ZipFile(path, "w") as archive:
            archive.writestr("x.txt", junk)
    elif kind == "folder":
        path.mkdir()
    else:  # pragma: no cover
        raise AssertionError(kind)
    return path


FILE_KINDS = st.sampled_from(
    ["npy"] * 6
    + ["object-npy", "npz", "pickle", "text", "empty", "truncated", "junk"]
    + ["junk-after-magic", "zip", "folder"]
)


def exact_float64(array: np.ndarray) -> np.ndarray | None:
    """What a correct loader returns for a saved `array`: it as float64 where that is exact
    and documented, else None (refused)."""
    dtype = array.dtype
    if dtype.names is not None or array.ndim != 2 or array.shape[1] != 3 or array.shape[0] < 1:
        return None
    if dtype.kind == "f" and dtype.itemsize <= 8:
        values = array.astype(np.float64)
    elif dtype.kind in "iu":
        if np.any((array > 2**53) | (array < -(2**53))):
            return None
        values = array.astype(np.float64)
    else:
        return None
    return values if np.isfinite(values).all() else None


# ----------------------------------------------------------------------------- the property
@examples(250)
@given(array=target_arrays(), kind=FILE_KINDS, junk=st.binary(max_size=64))
def test_a_targets_file_loads_exactly_or_is_refused_naming_it(
    tmp_path_factory: pytest.TempPathFactory, array: np.ndarray, kind: str, junk: bytes
) -> None:
    folder = tmp_path_factory.mktemp("targets")
    path = write_file(folder, kind, array, junk)
    record("targets file", f"tried {kind}")
    unpickled: list[Any] = []

    def no_unpickling(*args: Any, **kwargs: Any) -> Any:  # nothing of a stranger's is run
        unpickled.append(args)
        raise AssertionError("load_targets unpickled something")

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # (a ComplexWarning is a silent conversion)
        original = pickle.load
        pickle.load = no_unpickling  # type: ignore[assignment]
        try:
            loaded = load_targets(path)
        except (TargetsError, FileNotFoundError) as error:
            assert str(path) in str(error), f"the error does not name the file: {error}"
            assert kind != "npy" or exact_float64(array) is None, f"refused a good file: {error}"
            record("targets file", "refused")
            return
        finally:
            pickle.load = original  # type: ignore[assignment]
    assert not unpickled
    assert kind == "npy", f"a {kind} file loaded"
    expected = exact_float64(array)
    assert expected is not None, f"accepted {array.dtype} {array.shape}: {array!r}"
    assert loaded.dtype == np.float64 and loaded.flags.c_contiguous
    assert loaded.shape == expected.shape
    np.testing.assert_array_equal(loaded, expected)
    record("targets file", "loaded")


@examples(150)
@given(array=target_arrays())
def test_a_targets_array_is_checked_as_a_file_is(array: np.ndarray) -> None:
    """`analyse` and `check_targets` take an array by the same rules as the file."""
    record("targets array", "tried")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            checked = check_targets(array)
        except TargetsError as error:
            assert "targets" in str(error)
            assert exact_float64(array) is None, f"refused a good array: {error}"
            record("targets array", "refused")
            return
    expected = exact_float64(array)
    assert expected is not None, f"accepted {array.dtype} {array.shape}"
    np.testing.assert_array_equal(checked, expected)
    assert checked.dtype == np.float64 and checked.flags.c_contiguous
    record("targets array", "accepted")


@pytest.mark.parametrize(
    "value",
    [
        [[0.5, 0.0, 0.5], [0.1]],  # ragged
        [[0.5, "a", 0.5]],
        "targets.npy",
        None,
        {"x": 1},
        [[0.5, 0.0, 0.5 + 1j]],
        [[True, False, True]],
    ],
)
def test_analyse_refuses_what_is_not_an_n_by_3_array(value: Any) -> None:
    with pytest.raises(TargetsError, match="targets"):
        analyse(value)


# ----------------------------------------------------------------------------- the bound
def _npy_claiming(path: Path, rows: int) -> Path:
    """A .npy file whose header says (rows, 3) float64 but holds one row only."""
    header = {"descr": "<f8", "fortran_order": False, "shape": (rows, 3)}
    with path.open("wb") as stream:
        np.lib.format.write_array_header_1_0(stream, header)
        stream.write(np.zeros(3).tobytes())
    return path


def test_more_targets_than_the_bound_are_refused_before_reading_them(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _npy_claiming(tmp_path / "huge.npy", 10**12)  # 24 TB, as its header says

    def read_array(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("the data was read")

    monkeypatch.setattr(np.lib.format, "read_array", read_array)
    with pytest.raises(TargetsError, match=rf"{10**12} targets, more than the {MAX_TARGETS}"):
        load_targets(path)
    with pytest.raises(TargetsError, match="more than the 5 one analysis takes"):
        check_targets(np.zeros((6, 3)), max_targets=5)


def test_a_header_that_lies_about_its_size_is_refused(tmp_path: Path) -> None:
    path = _npy_claiming(tmp_path / "short.npy", 4)
    with pytest.raises(TargetsError, match=r"short\.npy: not a whole \.npy array"):
        load_targets(path)


def test_the_cli_refuses_more_than_max_targets_and_solves_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "six.npy"
    np.save(path, np.full((6, 3), 0.5))
    monkeypatch.setattr(reach_analysis, "solve_ik", _never)
    assert reach_analysis.main([str(path), "--max-targets", "5"]) == 2
    assert "6 targets, more than the 5" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        reach_analysis.main([str(path), "--max-targets", "0"])


def _never(*args: Any, **kwargs: Any) -> Any:
    raise AssertionError("the expensive work ran")


def test_a_long_analysis_shows_a_progress_bar(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("tqdm")
    records = analyse(np.array([[0.5, 0.0, 0.5], [0.0, 0.0, 3.0]]), progress=True)
    assert len(records) == 2
    assert "targets" in capsys.readouterr().err  # tqdm's bar, on stderr
    analyse(np.array([[0.5, 0.0, 0.5]]))  # (and none unless asked)
    assert capsys.readouterr().err == ""


# ----------------------------------------------------------------------------- the workspace
WORKSPACE = Workspace.of(Arm.from_xml())


@examples(200)
@given(
    point=hnp.arrays(
        np.float64,
        (3,),
        elements=st.one_of(
            st.floats(allow_nan=False, allow_infinity=False),
            st.sampled_from([1e154, -1e154, 1e300, -1e300, 1.7e308, 0.0]),
        ),
    )
)
def test_the_workspace_judges_any_finite_point_without_overflow(point: np.ndarray) -> None:
    """A target far beyond reach is "beyond the arm's reach" at its true distance: no overflow
    warning (np.linalg.norm squared the coordinates) and no "inf m" unless the distance itself
    exceeds float64."""
    record("workspace point", "tried")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        reason = WORKSPACE.unreachable(point)
    true_distance = math.hypot(*(float(v) for v in point - WORKSPACE.shoulder))
    assume(math.isfinite(true_distance))
    if reason is not None:
        assert "inf" not in reason and "nan" not in reason, reason
        assert len(reason) < 300, reason  # (not a length printed to 300 digits)
        record("workspace point", "unreachable")
