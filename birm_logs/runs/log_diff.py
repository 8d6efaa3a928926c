"""Whether two logs hold the same run: their decoded cycles compared column by column."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import pyarrow as pa

NONDETERMINISTIC_COLUMNS: tuple[str, ...] = ("solve_time",)
"""Cycle columns that are measured on the machine (wall-clock solver time), not computed."""


def cycle_differences(
    a: Path | pa.Table,
    b: Path | pa.Table,
    ignore: Sequence[str] = NONDETERMINISTIC_COLUMNS,
) -> list[str]:
    """The columns in which two logs' decoded cycles differ (empty: the same run), ignoring the
    measured columns ``ignore``. Values are compared exactly (NaN equals NaN)."""
    from birm_logs.io.log_reader import read_cycles_arrow

    ta = read_cycles_arrow(a) if isinstance(a, str | Path) else a
    tb = read_cycles_arrow(b) if isinstance(b, str | Path) else b
    if ta.num_rows != tb.num_rows:
        return [f"<rows: {ta.num_rows} != {tb.num_rows}>"]
    diffs = sorted(set(ta.column_names) ^ set(tb.column_names))
    for name in ta.column_names:
        if name in ignore or name not in tb.column_names:
            continue
        if not _same_array(ta[name].combine_chunks(), tb[name].combine_chunks()):
            diffs.append(name)
    return diffs


def _same_array(x: pa.Array, y: pa.Array) -> bool:
    import numpy as np
    import pyarrow as pa

    if x.type != y.type or len(x) != len(y):
        return False
    if pa.types.is_dictionary(x.type):
        return _same_array(x.dictionary_decode(), y.dictionary_decode())
    if pa.types.is_list(x.type) or pa.types.is_large_list(x.type):
        if not x.is_null().equals(y.is_null()):
            return False
        lx = x.value_lengths().fill_null(0)
        return lx.equals(y.value_lengths().fill_null(0)) and _same_array(x.flatten(), y.flatten())
    if pa.types.is_floating(x.type):
        return bool(
            x.is_null().equals(y.is_null())
            and np.array_equal(
                x.to_numpy(zero_copy_only=False), y.to_numpy(zero_copy_only=False), equal_nan=True
            )
        )
    return bool(x.equals(y))
