"""The name-list columns built from the name indexes (birm_logs/io/name_lists.py) are Arrow's
``take`` of the name table, to the Arrow IPC byte."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from birm_logs.io.name_lists import names_array


def _ipc(values: pa.Array) -> bytes:
    """An IPC stream of a list<string> column of ``values`` in lists of 3 (and the rest)."""
    n = len(values)
    offsets = pa.array(np.array([*range(0, n, 3), n], np.int32))
    table = pa.table({"names": pa.ListArray.from_arrays(offsets, values)})
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as w:
        w.write_table(table)
    return sink.getvalue().to_pybytes()


@pytest.mark.parametrize(
    "names",
    [
        ["boom", "boom@b", "mast", "turret@a"],
        ["", "a", "", "a much longer name of a robot point, past sixteen bytes"],
        ["pont-levis é", "梁", "x"],
        ["only"],
        ["1234567", "12345678", "123456789", "1234567890abcdef", "1234567890abcdefg"],  # words
    ],
)
@pytest.mark.parametrize("n", [0, 1, 7, 5000])
def test_the_names_of_the_indexes_are_takes(names: list[str], n: int) -> None:
    ids = np.random.default_rng(n).integers(0, len(names), n).astype(np.uint32)
    got = names_array(ids, names)
    want = pa.array(names, pa.string()).take(pa.array(ids))
    assert got.type == pa.string()
    assert got.to_pylist() == [names[i] for i in ids]
    assert got.equals(want)
    assert _ipc(got) == _ipc(want)


def test_indexes_of_another_type_are_taken_by_arrow() -> None:
    ids = np.array([2, 0, 1, 1], np.int64)
    got = names_array(ids, ["a", "bb", "ccc"])
    assert got.to_pylist() == ["ccc", "a", "bb", "bb"]
