"""The native vector env validates actions exactly as the single env does (issue 18, class 7):
for any dtype and value, a batch of one action per arm is accepted exactly when each single env
accepts its action, and then both apply the same numbers."""

from __future__ import annotations

import datetime
import warnings

import gymnasium as gym
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import arm_envs.env
from arm_envs.vector import ArmVectorEnv

ARMS = 2
DTYPES = [
    np.float64,
    np.float32,
    np.float16,
    np.longdouble,
    np.int64,
    np.int8,
    np.uint8,
    np.bool_,
    np.complex128,
    np.dtype("U3"),
    np.dtype("datetime64[s]"),
    np.dtype("timedelta64[s]"),
    np.dtype(object),
]
EXTRA_VALUES = [
    "1.0",
    True,
    None,
    1 + 2j,
    datetime.datetime(2020, 1, 1),
    10**400,
    float("nan"),
    float("inf"),
    [0.0] * 6,
]

_vector = ArmVectorEnv(arm_envs.env.ArmReachEnv, ARMS)
_single = gym.make("ArmReach-v0").unwrapped


def _outcome(call):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return "accepted", call()
        except (TypeError, ValueError) as error:
            return type(error).__name__, None


def _array_actions():
    def build(dtype):
        if dtype == np.dtype(object):
            return st.lists(
                st.lists(st.sampled_from([0.1, -2.0, 1, None, "x", 3j]), min_size=7, max_size=7),
                min_size=ARMS,
                max_size=ARMS,
            ).map(lambda rows: np.array(rows, dtype=object))
        if np.dtype(dtype).kind in "USmM":
            return st.just(np.zeros((ARMS, 7), dtype=dtype))
        return hnp.arrays(dtype, (ARMS, 7))

    return st.sampled_from(DTYPES).flatmap(build)


def _row_actions():
    return st.lists(
        st.one_of(st.sampled_from(EXTRA_VALUES), st.floats(), st.integers(-(10**20), 10**20)),
        min_size=7,
        max_size=7,
    )


@settings(max_examples=150, deadline=None, derandomize=True)
@given(st.one_of(_array_actions(), st.lists(_row_actions(), min_size=ARMS, max_size=ARMS)))
def test_the_vector_env_accepts_what_every_single_env_accepts(actions):
    _vector.reset(seed=0)
    _single.reset(seed=0)
    rows = list(actions)
    single = [_outcome(lambda row=row: _single._validate_action(row)) for row in rows]
    vector = _outcome(lambda: _vector._validate(actions))
    accepted = all(kind == "accepted" for kind, _ in single)
    assert (vector[0] == "accepted") == accepted, (actions, single, vector)
    if accepted:
        np.testing.assert_array_equal(vector[1], np.stack([value for _, value in single]))
    else:
        assert vector[0] in {kind for kind, _ in single}
