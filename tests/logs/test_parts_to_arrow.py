"""The cycles table built from the decoded chunks (`cycle_columns.parts_to_arrow`, what
`read_cycles_arrow` uses) equals the one of the chunks joined first (`columns_to_arrow` of
`Columns.concat`), ragged vector fields included, and takes its direct path on a usual log."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from birm_logs.format.columns import Columns
from birm_logs.io import cycle_columns
from birm_logs.io.cycle_columns import (
    NameTable,
    columns_to_arrow,
    iter_columns,
    log_joints,
    parts_to_arrow,
)
from birm_logs.io.log_file import LogFile
from birm_logs.io.log_reader import read_cycles_arrow

ROOT = Path(__file__).resolve().parents[2] / "sample_logs"
LOGS = ["bridge-i.ke-qp.mcap", "bridge-i.ke-plan.drift-0.1.mcap", "bridge-i.ke-alm.drift-0.2.mcap"]


def _parts(name: str) -> tuple[list[Columns], NameTable, LogFile]:
    log = LogFile(ROOT / name)
    names = NameTable()
    return list(iter_columns(log, names, per_chunk=True)), names, log


def _both(parts: list[Columns], names: NameTable, log: LogFile) -> None:
    joints = log_joints(log)
    ref = columns_to_arrow(Columns.concat(parts), names, log.path, log.schema_version, joints)
    got = parts_to_arrow(parts, names, log.path, log.schema_version, joints)
    assert got.schema.equals(ref.schema, check_metadata=True)
    assert got.equals(ref)


@pytest.mark.parametrize("name", LOGS)
def test_the_same_table_as_the_joined_chunks(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    parts, names, log = _parts(name)
    with log:
        assert len(parts) >= 2
        _both(parts, names, log)
        calls = []
        joined = cycle_columns._fixed_columns
        monkeypatch.setattr(
            cycle_columns, "_fixed_columns", lambda *a: calls.append(a[0]) or joined(*a)
        )
        parts_to_arrow(parts, names, log.path, log.schema_version, log_joints(log))
        assert calls == []  # every vector field written straight into its columns
        assert read_cycles_arrow(ROOT / name).num_rows == sum(p.n for p in parts)
        assert calls == []  # and so does the reader


def test_a_ragged_vector_field_takes_the_joined_path() -> None:
    """One cycle of one chunk with a joint value missing (a field log's or a damaged writer's):
    the columns are padded with nulls as the joined table pads them."""
    parts, names, log = _parts("bridge-i.ke-qp.mcap")
    with log:
        offsets, values = parts[1].lists["dq"]
        cut = int(offsets[3]) + 2
        values = np.delete(values, cut)
        offsets = offsets.copy()
        offsets[4:] -= 1
        parts[1].lists["dq"] = (offsets, values)
        _both(parts, names, log)
        table = parts_to_arrow(parts, names, log.path, log.schema_version, log_joints(log))
        assert table.column("dq_4").null_count == 1
