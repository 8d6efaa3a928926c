"""Analysis, report and Rerun view on real simulated logs."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

import birm_logs
from birm_logs.analysis.clearance import clearance_pairs, min_clearance
from birm_logs.analysis.metrics import (
    METRIC_KEYS,
    compare_frame,
    compare_metrics,
    cycle_series,
    iter_series,
    logged_model,
)
from tests.analysis.conftest import CYCLES


def test_recomputed_clearance_equals_the_planners(sim_logs: dict[str, Path]) -> None:
    for path in sim_logs.values():
        df = birm_logs.read_cycles(path)
        info = birm_logs.read_run(path)
        s = cycle_series(df, info)
        logged = df["min_clearance"].to_numpy()
        assert np.isfinite(logged).all()
        assert np.max(np.abs(s["clearance"].to_numpy() - logged)) <= 1e-9
        # and FK under the logged platform pose equals the logged x
        x = df[["x_0", "x_1", "x_2"]].to_numpy()
        assert np.max(np.abs(s[["x_0", "x_1", "x_2"]].to_numpy() - x)) <= 1e-9


def test_pruned_minimum_equals_all_pairs(sim_logs: dict[str, Path]) -> None:
    path = sim_logs["ke-qp"]
    df = birm_logs.read_cycles(path)
    lm = logged_model(birm_logs.read_run(path))
    s, _ = next(iter_series(lm, [df]))
    pairs = clearance_pairs(lm, s.joint_H, s.pose)
    assert pairs.shape == (len(df), 4, len(lm.info.obstacles))
    assert np.array_equal(min_clearance(lm, s.joint_H, s.pose), pairs.reshape(len(df), -1).min(1))


def test_compare_from_file_equals_from_frame(sim_logs: dict[str, Path]) -> None:
    for name, path in sim_logs.items():
        m = compare_metrics(path, chunk_rows=64)
        assert list(m)[: len(METRIC_KEYS)] == list(METRIC_KEYS)
        assert m["planner"] == name and m["cycles"] == CYCLES and m["log"] == str(path)
        f = compare_frame(birm_logs.read_cycles(path), birm_logs.read_run(path), str(path))
        for k, v in f.items():
            assert m[k] == (pytest.approx(v, rel=1e-12) if isinstance(v, float) else v), k
        assert m["collision_cycles"] == 0 and m["min_clearance"] > 0
        assert m["kinetic_energy_mean"] > 0 and m["mechanical_energy"] > 0
        assert m["nan_cycles"] == 0 and m["gaps"] == 0


def test_kinetic_energy_agrees_with_planner_metrics(sim_logs: dict[str, Path]) -> None:
    """The same definitions as tests/oracles/metrics.py (used by the baseline comparison)."""
    from planner.robot.model import JointLimits, RobotModel
    from tests.oracles import metrics

    path = sim_logs["wpinv"]
    df = birm_logs.read_cycles(path)
    info = birm_logs.read_run(path)
    q = df[[f"q_{i}" for i in range(5)]].to_numpy()
    dq = df[[f"dq_{i}" for i in range(5)]].to_numpy()
    model = RobotModel(info.urdf, info.ee_frame)
    K = metrics.kinetic_energy_series(metrics.mass_matrices(model, q), dq)
    e = metrics.energy_stats(K, info.dt)
    v = metrics.limit_violations(q, dq, JointLimits.from_dict(info.limits), info.dt)
    m = compare_metrics(path)
    assert m["kinetic_energy_mean"] == pytest.approx(e.mean, rel=1e-12)
    assert m["kinetic_energy_integral"] == pytest.approx(e.integral, rel=1e-12)
    assert m["mechanical_energy"] == pytest.approx(
        metrics.mechanical_energy_of_run(model, q, dq, info.dt), rel=1e-9
    )
    assert m["acceleration_violations"] == v.acceleration_cycles
    assert m["position_violations"] == v.position_cycles
    assert [m[f"acceleration_violations_{j}"] for j in range(5)] == v.acceleration.tolist()


def test_report_writes_readable_figures(sim_logs: dict[str, Path], tmp_path: Path) -> None:
    from birm_logs.viz.report import write_report

    files = write_report([sim_logs["ke-qp"], sim_logs["wpinv"]], tmp_path / "report")
    names = {f.name for f in files}
    for stem in (
        "fig6b_cross_section",
        "fig7_joints",
        "fig8b_kinetic_energy",
        "fig8c_tracking_error",
    ):
        assert {f"{stem}.png", f"{stem}.pdf"} <= names
        img = mpimg.imread(tmp_path / "report" / f"{stem}.png")
        assert img.ndim == 3 and img.shape[0] > 400 and img.shape[1] > 600
        # non-trivial content: many distinct colours, not a blank page
        flat = img[..., :3].reshape(-1, 3)
        assert (flat < 0.9).any(axis=1).mean() > 0.01
        assert len(np.unique((flat * 255).astype(np.uint8), axis=0)) > 50
        assert (tmp_path / "report" / f"{stem}.pdf").read_bytes()[:5] == b"%PDF-"
    md = (tmp_path / "report" / "metrics.md").read_text(encoding="utf-8")
    assert md.count("\n| ke-qp") == 1 and md.count("\n| wpinv") == 1
    import csv

    rows = list(csv.DictReader((tmp_path / "report" / "metrics.csv").open(encoding="utf-8")))
    assert [r["planner"] for r in rows] == ["ke-qp", "wpinv"]
    assert set(METRIC_KEYS) <= set(rows[0])


def test_envelope_keeps_peaks() -> None:
    from birm_logs.viz.log_summary import Envelope

    rng = np.random.default_rng(0)
    x = rng.normal(0, 1, (100_003, 2))
    x[54_321, 1] = 50.0
    env = Envelope(target=500)
    for s in range(0, x.shape[0], 997):
        env.add(x[s : s + 997])
    first, lo, hi = env.arrays()
    assert first.shape[0] <= 1001 and env.bucket > 1
    assert hi[:, 1].max() == 50.0 and lo[:, 0].min() == x[:, 0].min()
    assert hi[:, 0].max() == x[:, 0].max()
    assert first[0, 0] == x[0, 0]


def test_rrd_reads_back(sim_logs: dict[str, Path], tmp_path: Path) -> None:
    from rerun.chunk import RrdReader

    from birm_logs.viz.rerun_view import log_to_rerun

    out = tmp_path / "view.rrd"
    log_to_rerun(sim_logs["ke-qp"], save=out)
    reader = RrdReader(out)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) >= 1
    rows: dict[str, int] = {}
    static: dict[str, bool] = {}
    for chunk in reader.stream().to_chunks():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + (
            0 if chunk.is_static else chunk.num_rows
        )
        static[chunk.entity_path] = static.get(chunk.entity_path, False) or chunk.is_static
    for member in ("deck", "parapet", "main_girder", "edge_girder"):
        assert static[f"/world/bridge/{member}"]
    links = "/world/robot/link1/link2/link3/link4/link5"
    for depth in range(1, 6):
        path = "/".join(links.split("/")[: 3 + depth])
        assert rows[path] == CYCLES, path
    assert static[f"{links}/collision/platform"] and static["/world/robot/link1/collision/turret"]
    assert rows["/world/robot"] == CYCLES and rows["/world/ee/now"] == CYCLES
    for path in (
        "/plots/q/j1",
        "/plots/dq/j5/lower",
        "/plots/dq/j5/upper",
        "/plots/energy/kinetic",
        "/plots/clearance/min",
        "/plots/solver/iterations",
        "/constraints/active",
    ):
        assert rows[path] == CYCLES, path
    assert static["/world/ee/reference"] and static["/world/ee/actual"]
    assert rows["/log/status"] >= 1 and "/plots/solver/status" not in rows  # a name, not a code
    # the drift run's collision rows: every measured pair has a distance and a damper row
    assert rows["/plots/distance/platform/deck"] == CYCLES
    assert rows["/plots/damper/platform/deck/b"] == CYCLES


def test_live_sink_writes_the_same_entities(tmp_path: Path) -> None:
    from rerun.chunk import RrdReader

    from birm_logs.viz.rerun_live import RerunLiveSink
    from planner.planners.registry import make_planner
    from planner.sim.simulator import simulate
    from planner.world.scenario import load_scenario

    sc = load_scenario("bridge-i")
    out = tmp_path / "live.rrd"
    sink = RerunLiveSink.for_scenario(sc, "wpinv", spawn=False, save=out)
    simulate(sc, make_planner("wpinv", sc), sink, cycles=20)
    sink.close()
    paths = {c.entity_path for c in RrdReader(out).stream().to_chunks()}
    assert {
        "/world/robot/link1/link2",
        "/plots/q/j3",
        "/plots/dq/j1/upper",
        "/world/bridge/deck",
        "/constraints/active",
        "/log/status",
        "/plots/distance/platform/deck",
    } <= paths
