"""Shared fixtures: short simulated Bridge-I logs recorded to MCAP (the real pipeline)."""

from __future__ import annotations

from pathlib import Path

import pytest

CYCLES = 300


@pytest.fixture(scope="session")
def sim_logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """ke-qp with platform drift (the collision rows matter) and wpinv, 300 cycles each."""
    from birm_logs.runs.recorded_runs import record_simulation
    from planner.world.scenario import load_scenario

    out = tmp_path_factory.mktemp("analysis_logs")
    sc = load_scenario("bridge-i")
    logs = {}
    for name, drift in (("ke-qp", 0.3), ("wpinv", None)):
        path = out / f"bridge-i.{name}.mcap"
        record_simulation(sc, name, path, cycles=CYCLES, seed=2, platform_drift_m=drift)
        logs[name] = path
    return logs
