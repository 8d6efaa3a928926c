"""A birm log opens in rerun-sdk's MCAP reader with birm.Cycle decoded to Arrow.

rerun-sdk 0.41 has ``rerun.chunk.McapReader(path, decoders=[...])``; its ``stream()`` yields
chunks whose ``birm.Cycle:message`` column is a struct of every Cycle field (protobuf decoder).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

rr_chunk = pytest.importorskip("rerun.chunk")


def test_rerun_mcap_reader_decodes_birm_cycle(sample_log: tuple[Path, list]) -> None:  # type: ignore[type-arg]
    path, records = sample_log
    reader = rr_chunk.McapReader(path, decoders=["protobuf"], include_topic_regex=["^/birm/cycle$"])
    info = reader.info()
    cyc = [c for c in info.channels if c.topic == "/birm/cycle"]
    assert cyc and cyc[0].schema is not None and cyc[0].schema.name == "birm.Cycle"
    assert cyc[0].message_count == len(records)
    batches = []
    for chunk in reader.stream().to_chunks():
        rb = chunk.to_record_batch()
        if "birm.Cycle:message" in rb.schema.names:
            batches.append(rb.column("birm.Cycle:message"))
    rows = pa.chunked_array(batches).combine_chunks()  # one list<birm.Cycle> per row
    assert len(rows) == len(records)
    msgs = rows.flatten()
    assert len(msgs) == len(records)
    t = msgs.field("t").to_numpy()
    index = msgs.field("index").to_numpy()
    order = np.argsort(index)
    assert np.array_equal(index[order], [r.index for r in records])
    assert np.array_equal(t[order], [r.t for r in records])
    q = msgs.field("q").to_pylist()
    assert np.allclose(q[int(order[7])], records[7].q, rtol=0, atol=0)
    assert msgs.field("status")[int(order[0])].as_py()["name"] == "STATUS_RELAXED"
