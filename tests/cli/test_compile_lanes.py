"""The CLI's cold-compile lanes (cli/progress.py): every step they name exists, and the
recorder's step records and reads a log without leaving it behind."""

from __future__ import annotations

import importlib
import tempfile
from pathlib import Path

import pytest

from birm_logs.runs.recording_warmup import record_and_read
from cli.progress import COMPILE_LANES
from planner.sim.warmup import LANE_STEPS
from planner.sim.warmup_lanes import LANES
from planner.world.scenario import load_scenario


def test_every_step_of_the_lanes_exists() -> None:
    assert set(LANES) <= set(COMPILE_LANES)
    named = [name for lane in COMPILE_LANES for name in lane]
    assert len(named) == len(set(named))  # no step compiled by two workers
    for name in named:
        if ":" in name:
            module, function = name.split(":")
            assert callable(getattr(importlib.import_module(module), function)), name
        else:
            assert name in LANE_STEPS, name
    # every planner step is in some lane: a cold cache compiles all of them in the workers
    assert set(LANE_STEPS) <= set(named)


def test_the_recorder_step_leaves_nothing_behind(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # a private temp dir: other processes' warm-ups (the CLI tests, other checkouts) make
    # their own birm-warm-up-* directories in the shared one meanwhile
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    record_and_read(load_scenario("bridge-i"))
    assert list(tmp_path.iterdir()) == []
