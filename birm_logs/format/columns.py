"""Decoded cycles in columnar form (`Columns`: scalar fields as arrays of length N, repeated
fields as (offsets[N + 1], values)) and the field numbers of schemas/cycle.proto each column
comes from (the decoders' one map of the schema)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

I64 = NDArray[np.int64]
Offsets = NDArray[np.signedinteger[Any]]

DOUBLE_SCALARS = {
    1: "t",
    19: "residual",
    20: "solve_time",
    22: "kinetic_energy",
    24: "min_clearance",
}
FIXED64_SCALARS = {2: "index"}
FIXED32_SCALARS = {18: "iterations", 26: "plan_version"}
VARINT_SCALARS = {21: "status", 27: "plan_status"}
DOUBLE_LISTS = {
    3: "q",
    4: "dq",
    5: "dq_cmd",
    6: "lower",
    7: "upper",
    8: "x",
    9: "x_ref",
    10: "xdot_ref",
    11: "xdot_task",
    12: "a_rows",
    13: "b",
    14: "distances",
    23: "base_pose",
    25: "plan_velocity",
}
UINT_LISTS = {15: "distance_points", 16: "distance_obstacles", 17: "active"}


@dataclass
class Columns:
    n: int
    scalars: dict[str, np.ndarray] = field(default_factory=dict)
    lists: dict[str, tuple[Offsets, np.ndarray]] = field(default_factory=dict)
    """Per repeated field, (offsets, values): int64 offsets, or int32 from the one-pass
    reader (birm_logs/io/direct_columns.py), which counts them as the table does."""

    @staticmethod
    def concat(parts: list[Columns]) -> Columns:
        out = Columns(sum(p.n for p in parts))
        if not parts:
            return empty_columns()
        for name in parts[0].scalars:
            out.scalars[name] = np.concatenate([p.scalars[name] for p in parts])
        for name in parts[0].lists:
            offs = [parts[0].lists[name][0]]
            base = offs[0][-1]
            for p in parts[1:]:
                o = p.lists[name][0]
                offs.append(o[1:] + base)
                base += o[-1]
            out.lists[name] = (
                np.concatenate(offs),
                np.concatenate([p.lists[name][1] for p in parts]),
            )
        return out


def empty_columns() -> Columns:
    c = Columns(0)
    for name in DOUBLE_SCALARS.values():
        c.scalars[name] = np.zeros(0)
    c.scalars["index"] = np.zeros(0, np.uint64)
    for name in FIXED32_SCALARS.values():
        c.scalars[name] = np.zeros(0, np.uint32)
    for name in VARINT_SCALARS.values():
        c.scalars[name] = np.zeros(0, np.int32)
    for name in DOUBLE_LISTS.values():
        c.lists[name] = (np.zeros(1, np.int64), np.zeros(0))
    for name in UINT_LISTS.values():
        c.lists[name] = (np.zeros(1, np.int64), np.zeros(0, np.uint32))
    return c
