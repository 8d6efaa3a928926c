"""Smoke tests of the benchmark code (bench_planner, bench_scale, run_all) at minimal sizes, so
the suite cannot rot. No timing assertions: this machine is shared and noisy."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType

import pytest

HERE = Path(__file__).resolve().parent


def _load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"_bench_{name}", HERE / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def bench_planner() -> ModuleType:
    return _load("bench_planner")


@pytest.fixture(scope="module")
def run_all() -> ModuleType:
    return _load("run_all")


def test_planner_bench_runs(bench_planner: ModuleType) -> None:
    res = bench_planner.run(cycles=25, repeats=1)
    assert set(res) >= {"bench", "config", "rows", "ratios", "targets", "breakdown"}
    names = {r["name"] for r in res["rows"]}
    for p in bench_planner.PLANNERS:
        assert f"{p} (no rows)" in names and f"{p} (bare)" in names
    for p in bench_planner.KE_PLANNERS:
        assert f"{p} (rows)" in names
    assert {"pink solve_ik (no rows)", "daqp floor (rows)", "daqp floor (no rows)"} <= names
    for r in res["rows"]:
        assert r["n"] == 25 and r["median_us"] > 0 and r["p99_us"] >= r["median_us"]
    assert all(sum(r["statuses"].values()) == 25 for r in res["rows"] if "statuses" in r)
    ratio_names = {q["name"] for q in res["ratios"]}
    assert {"ke-qp (rows) / pink (no rows)", "ke-alm (rows) / ke-qp (rows)"} <= ratio_names
    assert all(math.isfinite(q["value"]) for q in res["ratios"])
    assert len(res["breakdown"]) == 4
    for b in res["breakdown"]:
        assert set(b["median_us"]) == set(bench_planner.PARTS)
    bench_planner.print_report(res, out=open("/dev/null", "w"))  # noqa: SIM115


def test_pink_and_floor_solve(bench_planner: ModuleType) -> None:
    """The baselines do real work: pink returns a finite velocity, daqp exits ok."""
    from planner.world.scenario import load_scenario

    sc = load_scenario("bridge-i")
    inputs = bench_planner.recorded_inputs(sc, 5)
    v = bench_planner.pink_cycle(sc)(inputs[-1])
    assert v is not None and v.shape == (5,) and all(math.isfinite(x) for x in v)
    import daqp

    for args in bench_planner.daqp_problems(sc, inputs, "rows"):
        assert daqp.solve(*args)[2] in (1, 2)


def test_loop_bench_runs(run_all: ModuleType) -> None:
    """The whole-loop benchmark at minimal size: every loop, the replay and both baselines are
    timed cycle by cycle, the recorder's own time is inside the loop's, and run_all renders it."""
    bench_loop = _load("bench_loop")
    res = bench_loop.run(quick=True, cycles=20, repeats=1, planners=("ke-qp",))
    by = {r["name"]: r for r in res["rows"]}
    assert set(by) >= {
        "ke-qp (drop)",
        "ke-qp (log)",
        "ke-qp closed-loop replay (log)",
        "pink solve_ik (no rows)",
        "daqp floor (rows)",
    }
    for key in ("ke-qp (drop)", "ke-qp (log)", "ke-qp closed-loop replay (log)"):
        r = by[key]
        assert 0 <= r["median_us"] <= r["p99_us"] and r["cycles_per_s"] > 0
        assert r["mean_us"] > 0
    assert by["ke-qp (drop)"]["median_us"] > 0  # a record per cycle to the dropping sink
    for key in ("ke-qp (log)", "ke-qp closed-loop replay (log)"):
        # the Recorder takes the blocks whole: every cycle of a block ends with it (median gap
        # 0), and each is given the block's time in the recorder over its cycles
        assert by[key]["recorder"]["median_us"] > 0
        assert by[key]["recorder"]["mean_us"] < by[key]["mean_us"]
    names = {q["name"] for q in res["ratios"]}
    assert "pink / ke-qp (log) whole loop" in names
    assert "ke-qp (log) whole loop / daqp floor" in names
    assert {t["name"] for t in res["targets"]} >= {"ke-qp (log) whole loop mean µs"}
    md = run_all.loop_details(res)
    assert "ke-qp (log)" in md and "Recorder.write" in md
    bench_loop.print_report(res, out=open("/dev/null", "w"))  # noqa: SIM115


def test_open_loop_bench_runs() -> None:
    bench = _load("bench_open_loop")
    res = bench.run(cycles=40, repeats=1)
    assert {r["name"] for r in res["rows"]} >= {"batched", "cycle by cycle", "daqp floor (rows)"}
    assert all(r["cpu_us"] > 0 and r["wall_us"] > 0 for r in res["rows"])
    assert all(math.isfinite(q["value"]) for q in res["ratios"])
    assert res["config"]["cycles"] == 40 and res["targets"][-1]["met"]
    bench.print_report(res)


def test_read_bench_runs() -> None:
    bench = _load("bench_read")
    res = bench.run(cycles=300, sim_cycles=40, repeat=1)
    assert [r["cycles"] for r in res["rows"]] == [300, 300, 40, 40]
    assert [r["compression"] for r in res["rows"]] == ["lz4", "zstd", "lz4", "zstd"]
    assert all(math.isfinite(q["value"]) and q["value"] > 0 for q in res["ratios"])
    bench.print_report(res)


@pytest.mark.slow
def test_scale_bench_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("BIRM_BENCH_CACHE", str(tmp_path))
    bench_scale = _load("bench_scale")
    monkeypatch.setattr(bench_scale, "TILE_CYCLES", 40)
    res = bench_scale.run(sizes=[100, 200], tasks=("compare", "report"))
    assert set(res) >= {"bench", "config", "rows", "ratios", "targets"}
    assert {(r["task"], r["cycles"]) for r in res["rows"]} == {
        (t, n) for t in ("compare", "report") for n in (100, 200)
    }
    for r in res["rows"]:
        if r["task"] == "compare":
            assert r["ok"], r
        if r["ok"]:
            assert r["seconds"] > 0 and r["peak_rss_mb"] >= r["base_rss_mb"] > 0
        else:  # `birm report` may not have landed yet
            assert "report" in r["error"]
    compare_rows = [r for r in res["rows"] if r["task"] == "compare"]
    assert all(r["result_size"] == r["cycles"] for r in compare_rows)
    names = {q["name"] for q in res["ratios"]}
    assert "compare: time/cycle 200 vs 100" in names


def test_tiled_records_are_monotonic() -> None:
    bench_scale = _load("bench_scale")
    import dataclasses

    @dataclasses.dataclass
    class R:
        t: float
        index: int
        tag: int

    recs = [R(0.0, 0, i) for i in range(3)]
    out = list(bench_scale.tiled(recs, 8, 0.5))
    assert [r.index for r in out] == list(range(8))
    assert [r.t for r in out] == [0.5 * k for k in range(8)]
    assert [r.tag for r in out] == [0, 1, 2, 2, 1, 0, 0, 1]  # forward, backward, forward


DISTANCE_OUT = """\
case                            ours med  ours p99  coal med  coal p99  ratio  max |d-d_coal|
point, single query                 12.0µ     20.0µ      6.0µ      9.0µ    2.0        1.00e-09
capsule, batched 6x8/cycle           3.0µ      4.0µ     12.0µ     15.0µ    0.2             nan
"""

LOGS_OUT = """\
write (5000 cycles, best of 1)
  plain mcap_protobuf Writer loop :   40.00 µs/cycle
  birm Recorder (flush 1 s)       :   10.00 µs/cycle  (4.00x faster)
  birm Recorder, no time flush    :    9.00 µs/cycle

read (20000 cycles, 9.4 MB, best of 1)
  plain iter_decoded_messages loop:      100,000 rows/s
  read_cycles_arrow               :    2,000,000 rows/s  ( 20.0x)
  read_cycles (pandas)            :    1,000,000 rows/s  ( 10.0x)

size: 500 B/cycle -> 1.80 GB per hour at 1 kHz (plain writer: 1000 B/cycle); parquet 300 B/cycle
"""


def test_run_all_parsers(run_all: ModuleType) -> None:
    d = {r["name"]: r["value"] for r in run_all.parse_distance(DISTANCE_OUT)}
    assert d == {
        "point, single query: ours / coal": 2.0,
        "capsule, batched 6x8/cycle: ours / coal": 0.25,
    }
    lg = {r["name"]: r["value"] for r in run_all.parse_logs(LOGS_OUT)}
    assert lg["write: birm Recorder (flush 1 s) / plain writer"] == pytest.approx(0.25)
    assert lg["read: read_cycles (pandas) time / plain decode loop"] == pytest.approx(0.1)
    assert any(k.startswith("size: 1.80 GB/hour") and v == 0.5 for k, v in lg.items())


def test_run_all_tables_and_options(run_all: ModuleType, tmp_path: Path) -> None:
    help_text = "usage: x [--quick] [--cycles CYCLES] [--json JSON]"
    assert run_all._supported(["--quick", "--cycles", "5", "--repeat", "1"], help_text) == [
        "--quick",
        "--cycles",
        "5",
    ]
    b = run_all.Bench("logs", "bench_logs.py", "logs")
    o = run_all.Outcome(
        b,
        ["python", "tests/benchmarks/bench_logs.py"],
        1.0,
        0,
        LOGS_OUT,
        "",
        None,
        run_all.parse_logs(LOGS_OUT),
        [],
    )
    md = run_all.results_markdown([o], "python tests/benchmarks/run_all.py", False, 1.0)
    assert "## Summary" in md and "CPU:" in md and "Python" in md and "plain writer" in md
    assert "load average" in md
    m = run_all.machine()
    assert set(m) >= {"cpu", "cores", "python", "packages"}
    assert "numpy" in m["packages"]


def test_run_all_keeps_notes(run_all: ModuleType, tmp_path: Path) -> None:
    p = tmp_path / "RESULTS.md"
    assert run_all.kept_notes(p) == ""
    p.write_text(f"# old table\n\n{run_all.NOTES_MARKER}\n\nwhy it is slow\n")
    assert run_all.kept_notes(p).strip().endswith("why it is slow")
    assert "old table" not in run_all.kept_notes(p)
