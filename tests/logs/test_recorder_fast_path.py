"""The recorder's compiled encoder takes every record that `simulate` and closed-loop replay
produce for the compiled ke-qp cycle: a record it refuses goes to the reference encoder, which
is right but ~50x slower (a read-only pose vector from a replayed log's Arrow columns was
refused at ~0.8 ms a cycle). The check counts refusals, it does not time anything."""

from __future__ import annotations

from pathlib import Path

import pytest

from birm_logs.io import cycle_frames
from birm_logs.runs.recorded_runs import record_simulation, replay_closed_loop, replay_open_loop
from planner.world.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2] / "sample_logs"


@pytest.fixture
def refusals(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    seen: list[int] = []
    write = cycle_frames.CycleFrames.write

    def counting(self: cycle_frames.CycleFrames, *args: object, **kw: object) -> int:
        got = write(self, *args, **kw)  # type: ignore[arg-type]
        seen.append(got)
        return got

    monkeypatch.setattr(cycle_frames.CycleFrames, "write", counting)
    return seen


def test_simulated_and_replayed_ke_qp_records_take_the_compiled_encoder(
    tmp_path: Path, refusals: list[int]
) -> None:
    record_simulation(load_scenario("bridge-i"), "ke-qp", tmp_path / "sim.mcap", cycles=60)
    replay_closed_loop(ROOT / "bridge-i.ke-qp.mcap", "ke-qp", tmp_path / "replay.mcap")
    assert len(refusals) > 60
    assert refusals.count(cycle_frames.NO_FIT) <= 2  # the first cycle of a new name table


def test_open_loop_replayed_records_take_the_compiled_encoder(
    tmp_path: Path, refusals: list[int]
) -> None:
    replay_open_loop(ROOT / "bridge-i.ke-qp.mcap", "ke-qp", tmp_path / "open.mcap")
    assert len(refusals) > 60
    assert refusals.count(cycle_frames.NO_FIT) <= 2
