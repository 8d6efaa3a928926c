"""The metric specification (birm_logs/analysis/metric_spec.py) is what compare, the report table,
the runs dataset and the sample fixtures use, and it keeps the keys others rely on."""

from __future__ import annotations

import numpy as np

from birm_logs.analysis import metric_spec as spec
from birm_logs.analysis.metrics import compare_frame
from birm_logs.runs import dataset
from birm_logs.viz import metrics_table
from tests.analysis.test_metrics_synthetic import BOX, frame, info

DESIGN_KEYS = (
    "log",
    "planner",
    "cycles",
    "kinetic_energy_mean",
    "kinetic_energy_max",
    "kinetic_energy_integral",
    "mechanical_energy",
    "tracking_error_rms",
    "tracking_error_max",
    "min_clearance",
    "collision_cycles",
    "position_violations",
    "velocity_violations",
    "acceleration_violations",
    "infeasible_cycles",
    "relaxed_cycles",
    "solve_time_p50",
    "solve_time_p99",
    "iterations_mean",
    "iterations_max",
)


def test_compare_returns_exactly_the_specified_keys_in_order_with_their_kinds() -> None:
    n = 40
    rng = np.random.default_rng(0)
    q = rng.uniform(-0.2, 0.2, (n, 5))
    row = compare_frame(frame(q, np.zeros((n, 5))), info([{"name": "box", "vertices": BOX}]))
    assert list(row) == [m.key for m in (*spec.METRICS, *spec.joint_metrics(5))]
    py = {"int": int, "float": float, "str": str}
    for m in (*spec.METRICS, *spec.joint_metrics(5)):
        v = row[m.key]
        assert v is None or isinstance(v, py[m.kind]), (m.key, v)
        if m.kind == "float" and v is not None:
            assert not isinstance(v, bool)


def test_the_promised_keys_come_first_unchanged() -> None:
    assert spec.METRIC_KEYS == DESIGN_KEYS
    assert [m.key for m in spec.METRICS[: len(DESIGN_KEYS)]] == list(DESIGN_KEYS)
    assert len(spec.BY_KEY) == len(spec.METRICS)  # no key twice


def test_views_are_generated_from_the_spec() -> None:
    assert metrics_table.TABLE_COLUMNS == spec.REPORT_TABLE
    assert all(spec.BY_KEY[k].header for k, _, _ in metrics_table.TABLE_COLUMNS)
    assert (
        tuple(k for k in spec.DATASET_KEYS if spec.BY_KEY[k].kind == "int") == dataset.INT_METRICS
    )
    assert set(dataset.INT_METRICS) | set(dataset.FLOAT_METRICS) == set(spec.DATASET_KEYS)
    assert spec.MACHINE_DEPENDENT_KEYS == (
        "log",
        "solve_time_p50",
        "solve_time_p99",
        "solve_time_max",
    )
    # the dataset's schema keeps its column order (files already written must still concatenate)
    names = dataset.RUNS_SCHEMA.names
    cols = [
        c
        for c in names
        if c in spec.BY_KEY and c not in ("log", "planner", "solver", "scenario", "dt")
    ]
    assert cols == list(spec.DATASET_KEYS)
