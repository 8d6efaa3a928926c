"""The pieces of the cycles table that every read makes alike: arrays of numpy columns
(`arrow_array`) and the fields with their units (`table_fields`, kept for the next read)."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from birm_logs.format.units import UNIT_KEY, column_unit
from birm_logs.mcap.kept import Kept

_ARROW_TYPES = {
    np.dtype(t): pa.from_numpy_dtype(t)
    for t in (np.float64, np.int64, np.uint64, np.int32, np.uint32, np.int8)
}


def arrow_array(values: np.ndarray) -> pa.Array:
    """``pa.array(values)`` (no nulls, the same buffer), made straight from the values' buffer
    when they are a 1-d contiguous array of a type it keeps as is: ``pa.array`` takes ~0.8 us
    more an array for its general checks, and a table has ~60 columns."""
    typ = _ARROW_TYPES.get(values.dtype)
    if typ is None or values.ndim != 1 or not values.flags.c_contiguous:
        return pa.array(values)
    return pa.Array.from_buffers(typ, len(values), [None, pa.py_buffer(values)], null_count=0)


def table_fields(
    out: list[tuple[str, pa.Array]], joints: tuple[tuple[str, str], ...] | None
) -> list[pa.Field]:
    """The table's fields, each with its unit: those made before for the same column names,
    types and joints (every read of a robot's logs makes the same ~60 again: ~0.15 ms)."""
    key = (tuple(name for name, _ in out), joints)
    types = [a.type for _, a in out]
    kept = _kept_fields.get(key)
    if kept is not None and kept[0] == types:
        return list(kept[1])  # the caller's own list
    joint_types = [t for _, t in joints or ()]
    fields = []
    for (name, _), typ in zip(out, types, strict=True):
        unit = column_unit(name, joint_types)
        fields.append(pa.field(name, typ, metadata={UNIT_KEY: unit.encode()} if unit else None))
    _kept_fields.put(key, (types, fields))
    return fields


FIELDS_KEPT = 16
_kept_fields: Kept[tuple[object, ...], tuple[list[pa.DataType], list[pa.Field]]] = Kept(FIELDS_KEPT)
"""`table_fields`' lists by column names and joints, with their types (used for the same types
only); a field is immutable, so they are shared. The FIELDS_KEPT last used (a few kB each)."""


def clear_kept_fields() -> None:
    """Forget the kept fields (a process's first read, for the benchmark)."""
    _kept_fields.clear()
