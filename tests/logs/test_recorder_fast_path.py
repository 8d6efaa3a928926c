"""The recorder's compiled encoder takes every record that `simulate` and closed-loop replay
produce for the compiled ke-qp cycle: a record it refuses goes to the reference encoder, which
is right but ~50x slower (a read-only pose vector from a replayed log's Arrow columns was
refused at ~0.8 ms a cycle). `simulate`'s compiled blocks reach the recorder whole
(`Recorder.write_block`): their cycles go by `block_frames.write_cycles`, a few by `write`.
The check counts refusals and paths, it does not time anything."""

from __future__ import annotations

from pathlib import Path

import pytest

from birm_logs.io import cycle_frames, recorder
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


@pytest.fixture
def paths(monkeypatch: pytest.MonkeyPatch) -> dict[str, int]:
    """Cycles written by the reference encoder and by `write_cycles` (compiled, per block)."""
    seen = {"reference": 0, "blocks": 0}
    reference = recorder.Recorder._reference_write
    write_cycles = recorder.write_cycles

    def counting_reference(self: recorder.Recorder, record: object) -> None:
        seen["reference"] += 1
        reference(self, record)  # type: ignore[arg-type]

    def counting_blocks(*args: object) -> int:
        got = write_cycles(*args)  # type: ignore[arg-type]
        seen["blocks"] += got
        return got

    monkeypatch.setattr(recorder.Recorder, "_reference_write", counting_reference)
    monkeypatch.setattr(recorder, "write_cycles", counting_blocks)
    return seen


def test_simulated_and_replayed_ke_qp_records_take_the_compiled_encoder(
    tmp_path: Path, refusals: list[int], paths: dict[str, int]
) -> None:
    sim = record_simulation(load_scenario("bridge-i"), "ke-qp", tmp_path / "sim.mcap", cycles=60)
    replay = replay_closed_loop(ROOT / "bridge-i.ke-qp.mcap", "ke-qp", tmp_path / "replay.mcap")
    total = sim.cycles + replay.cycles
    assert sim.block_cycles == sim.cycles and replay.block_cycles == replay.cycles
    # the first cycle of each name table new to the log (a handful) by the reference encoder,
    # a Foxglove scene line's cycle by `write` (compiled), the rest by the blocks' calls
    assert paths["reference"] <= 6
    assert refusals.count(cycle_frames.NO_FIT) == 0
    assert paths["blocks"] + refusals.count(cycle_frames.OK) + paths["reference"] == total
    assert paths["blocks"] > 0.9 * total


def test_open_loop_replayed_records_take_the_compiled_encoder(
    tmp_path: Path, refusals: list[int]
) -> None:
    replay_open_loop(ROOT / "bridge-i.ke-qp.mcap", "ke-qp", tmp_path / "open.mcap")
    assert len(refusals) > 60
    assert refusals.count(cycle_frames.NO_FIT) <= 2
