"""The recorder's and the reader's compiled code built ahead of a job (cli/progress.py runs this
in one of the warm-up's worker processes, planner/sim/warmup_lanes.py): a recording's encoder
(`cycle_frames.frame_cycle`, the Foxglove messages) and the log reader and metrics (`compare`)
compiled cold take about as long as a planner's cycle."""

from __future__ import annotations

import tempfile
from pathlib import Path

from birm_logs.analysis.metrics import compare_metrics
from birm_logs.io.log_reader import read_cycles_arrow
from birm_logs.runs.recorded_runs import record_simulation
from planner.world.scenario import Scenario


def record_and_read(scenario: Scenario) -> None:
    """Record two cycles of `wpinv` (no compiled cycle of its own, so this waits on no planner's
    compile) with the Foxglove channels, then compare the log and read its cycles table (the
    one-pass reader replay and diff read logs with, birm_logs/io/direct_kernel.py), in a
    temporary directory."""
    with tempfile.TemporaryDirectory(prefix="birm-warm-up-") as d:
        log = Path(d) / "warm-up.mcap"
        record_simulation(scenario, "wpinv", log, cycles=2)
        compare_metrics(log)
        read_cycles_arrow(log)
