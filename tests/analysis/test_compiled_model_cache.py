"""The per-process cache of the measured columns' compiled model
(birm_logs/analysis/measured_columns.py `compiled_model`): a read through a kept model gives the
table a first read gives, a model is kept per distinct robot, limits, Δt and obstacle set (a
change of one bit of any of them builds another), at most MODEL_CACHE_SIZE of them, and a model
that cannot be built is kept as its reason; the run description parsed from the same records is
kept too, a failure never (`KeptValues`)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

import birm_logs
from birm_logs.analysis.logged_model import logged_model
from birm_logs.analysis.measured_columns import (
    MODEL_CACHE_SIZE,
    KeptValues,
    clear_model_cache,
    compiled_model,
)
from planner.errors import PlannerError
from planner.planners.cycle_record import RunInfo

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
LOGS = [SAMPLES / "bridge-i.ke-qp.mcap", SAMPLES / "bridge-ii.ke-qp.mcap"]


def _first_read(path: Path) -> pa.Table:
    clear_model_cache()
    return birm_logs.read_cycles_arrow(path)


def _same(a: pa.Table, b: pa.Table) -> None:
    assert a.schema.equals(b.schema, check_metadata=True)
    for name in ("kinetic_energy", "tracking_error", "clearance"):
        x, y = a.column(name).combine_chunks(), b.column(name).combine_chunks()
        assert x.buffers()[1] == y.buffers()[1], name  # the values' bytes, nulls' included
        assert x.is_null().equals(y.is_null()), name
    assert a.equals(b)


def test_a_kept_model_reads_the_table_a_first_read_gives() -> None:
    first = {p: _first_read(p) for p in LOGS}
    clear_model_cache()
    for p in [*LOGS, *LOGS]:  # bridge-ii's obstacles after bridge-i's, then both again, kept
        _same(birm_logs.read_cycles_arrow(p), first[p])
    a, b = (birm_logs.read_run(p) for p in LOGS)
    assert compiled_model(a) is compiled_model(a)
    assert compiled_model(a) is not compiled_model(b)


def _info() -> RunInfo:
    return birm_logs.read_run(LOGS[0])


def _one_ulp_off(info: RunInfo) -> RunInfo:
    obstacles = [dict(o) for o in info.obstacles]
    v = np.array(obstacles[0]["vertices"], dtype=float)
    v[0, 0] = np.nextafter(v[0, 0], np.inf)
    obstacles[0]["vertices"] = v.tolist()
    return dataclasses.replace(info, obstacles=obstacles)


@pytest.mark.parametrize(
    "change",
    [
        lambda i: dataclasses.replace(i, dt=np.nextafter(i.dt, 1.0)),
        lambda i: dataclasses.replace(i, limits={**i.limits, "q_min": [-9.0] * 5}),
        lambda i: dataclasses.replace(i, urdf=i.urdf.replace("<robot", "<!-- x --><robot", 1)),
        _one_ulp_off,
    ],
    ids=["dt", "limits", "urdf", "one vertex one ulp"],
)
def test_a_change_of_any_input_builds_another_model(change: object) -> None:
    info = _info()
    kept = compiled_model(info)
    other = change(info)  # type: ignore[operator]
    assert compiled_model(other) is not kept
    assert compiled_model(other) is compiled_model(other)


def test_at_most_model_cache_size_models_are_kept() -> None:
    clear_model_cache()
    info = _info()
    dts = [0.001 * (1 + k / 64) for k in range(MODEL_CACHE_SIZE + 1)]
    models = [compiled_model(dataclasses.replace(info, dt=dt)) for dt in dts]
    last = dataclasses.replace(info, dt=dts[-1])
    assert compiled_model(last) is models[-1]
    # the least recently used one went when the cache was full
    assert compiled_model(dataclasses.replace(info, dt=dts[0])) is not models[0]
    assert compiled_model(dataclasses.replace(info, dt=dts[2])) is models[2]


def test_a_model_that_cannot_be_built_is_kept_as_its_reason() -> None:
    info = dataclasses.replace(
        _info(), obstacles=[{"name": "bad", "vertices": [[0.0, 0.0]]}]
    )  # not (m, 3)
    with pytest.raises(PlannerError) as exc:
        logged_model(info)
    assert compiled_model(info) == str(exc.value)
    assert compiled_model(info) is compiled_model(info)


def test_a_run_description_that_is_not_plain_data_is_built_each_time() -> None:
    info = _info()
    arrays = [{**o, "vertices": np.asarray(o["vertices"])} for o in info.obstacles]
    own = dataclasses.replace(info, obstacles=arrays)
    a, b, plain = compiled_model(own), compiled_model(own), compiled_model(info)
    assert a is not b
    assert not isinstance(a, str) and not isinstance(plain, str)
    assert a.kernel is not None and plain.kernel is not None
    for x, y in zip(a.kernel.polys, plain.kernel.polys, strict=True):
        np.testing.assert_array_equal(x, y)


def test_kept_values_keep_no_failure_and_the_last_ones_used() -> None:
    kept: KeptValues[int, str] = KeptValues(2)
    calls: list[int] = []

    def build(k: int) -> str:
        calls.append(k)
        if k < 0:
            raise ValueError(k)
        return str(k)

    for k in (1, 2, 1, 3, 1, 2):  # 2 goes when 3 comes (1 was used since), then comes again
        assert kept.get(k, lambda k=k: build(k)) == str(k)  # type: ignore[misc]
    assert calls == [1, 2, 3, 2]
    for _ in range(2):
        with pytest.raises(ValueError):
            kept.get(-1, lambda: build(-1))
    assert calls == [1, 2, 3, 2, -1, -1]  # a failure is built again, not kept
