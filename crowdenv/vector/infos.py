"""Batched ``info`` dicts: what Gymnasium's ``VectorEnv._add_info`` builds env by env, in one
pass per key (its per-env, per-key calls were about a tenth of a batched step)."""

from __future__ import annotations

from typing import Any

import numpy as np


def batch_infos(entries: list[tuple[int, dict[str, Any]]], num_envs: int) -> dict[str, Any]:
    """The vector info of the per-env infos ``entries`` ``(env index, info)``, equal to calling
    ``VectorEnv._add_info`` on each in order: every key an array over the ``num_envs`` envs of
    the type of its first value (numbers: that dtype; arrays: stacked; anything else: an object
    array; dicts: batched alike; ``final_obs``: an object array), and a bool mask ``_key`` of
    the envs that have it."""
    values: dict[str, list[tuple[int, Any]]] = {}
    for i, info in entries:
        for key, value in info.items():
            values.setdefault(key, []).append((i, value))
    out: dict[str, Any] = {}
    for key, items in values.items():
        rows = [i for i, _ in items]
        first = items[0][1]
        if key != "final_obs" and isinstance(first, dict):
            array: Any = batch_infos([(i, v) for i, v in items], num_envs)
        elif key != "final_obs" and (type(first) in (int, float, bool) or isinstance(first, np.number)):
            array = np.zeros(num_envs, dtype=type(first))
            array[rows] = [v for _, v in items]
        elif key != "final_obs" and isinstance(first, np.ndarray):
            array = np.zeros((num_envs, *first.shape), dtype=first.dtype)
            for i, v in items:
                array[i] = v
        else:
            array = np.full(num_envs, fill_value=None, dtype=object)
            for i, v in items:
                array[i] = v
        mask = np.zeros(num_envs, dtype=np.bool_)
        mask[rows] = True
        out[key], out[f"_{key}"] = array, mask
    return out
