"""Gymnasium's vector info layout, from per-arm infos or from columns.

`info[key]` is an array over the envs and `info["_key"]` the mask of the envs that reported it
(Gymnasium's `VectorEnv._add_info` layout). Numbers and numpy bools take the type of the first
value; per-arm arrays of one shape stack; anything else (strings, ragged arrays) goes into an
object array, as `_add_info` puts it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np


def columns_info(columns: Mapping[str, np.ndarray], num_envs: int) -> dict[str, Any]:
    """The info of a step every env reported with the same keys: `columns[key]` row i env i's
    value (an (num_envs, ...) array), every mask true."""
    every = np.ones(num_envs, dtype=bool)
    batched: dict[str, Any] = {}
    for key, column in columns.items():
        batched[key], batched[f"_{key}"] = column, every.copy()
    return batched


def merge_infos(infos: Sequence[tuple[int, Mapping[str, Any]]], num_envs: int) -> dict[str, Any]:
    """The info of a step from `(env index, info)` pairs, each env at most once, any keys."""
    batched: dict[str, Any] = {}
    for key in dict.fromkeys(key for _, info in infos for key in info):
        rows = [(i, info[key]) for i, info in infos if key in info]
        indices = [i for i, _ in rows]
        mask = np.zeros(num_envs, dtype=bool)
        mask[indices] = True
        first = rows[0][1]
        kind = type(first)
        if _is_number(kind):
            values = np.zeros(num_envs, dtype=kind)
            values[indices] = [value for _, value in rows]
        elif kind is np.ndarray and all(
            type(value) is np.ndarray and value.shape == first.shape and value.dtype == first.dtype
            for _, value in rows
        ):
            values = np.zeros((num_envs, *first.shape), dtype=first.dtype)
            values[indices] = [value for _, value in rows]
        else:
            values = np.full(num_envs, None, dtype=object)
            for i, value in rows:
                values[i] = value
        batched[key], batched[f"_{key}"] = values, mask
    return batched


def _is_number(kind: type) -> bool:
    """Whether info values of this type batch into a plain array of it: numbers, as
    `VectorEnv._add_info` does, and numpy bools too (which it would put in an object array)."""
    return kind in (int, float, bool) or issubclass(kind, np.number | np.bool_)
