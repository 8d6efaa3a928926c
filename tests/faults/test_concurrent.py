"""Two writers of one output at once, for every command that writes: the second is refused in
one line (the writer's lock), or both finish one after the other; the output is one complete
file either way, and no temporary or lock file is left."""

from __future__ import annotations

from pathlib import Path

import pyarrow.parquet as pq
from fault_tools import SAMPLES, birm, complete_figure, finish, leftovers, one_line

import birm_logs
from birm_logs.viz.report import report_files

LOG = SAMPLES / "bridge-i.ke-alm.mcap"
DAMAGED = SAMPLES / "bridge-i.ke-alm.truncated.mcap"


def _judge(results: list[tuple[int, str]]) -> int:
    """Each ended well or was refused as a second writer; returns how many were refused."""
    refused = 0
    for rc, err in results:
        if rc != 0:
            assert rc == 1 and one_line(err) and "another process" in err, err
            refused += 1
    assert refused < 2, results
    return refused


def test_two_writers_per_output_command(tmp_path: Path) -> None:
    from birm_logs.runs.fleet import plan_replays

    replay_dir = tmp_path / "replays"
    (replay_out,) = [t.out for t in plan_replays([LOG], ["wpinv"], replay_dir, "open-loop")]
    commands: dict[str, list[str | Path]] = {
        "simulate": ["simulate", "bridge-i", "-o", "sim.mcap", "--cycles", "400"],
        "replay": ["replay", LOG, "-p", "wpinv", "--mode", "open-loop", "-o", replay_dir],
        "export": ["export", LOG, "-o", "cycles.parquet"],
        "export --dataset": ["export", LOG, "--dataset", "-o", "ds"],
        "recover": ["recover", DAMAGED, "-o", "rec.mcap"],
        "report": ["report", LOG, "-o", "report"],
    }
    started = {
        name: [birm(*args, cwd=tmp_path) for _ in range(2)] for name, args in commands.items()
    }
    refused = {name: _judge([finish(p) for p in procs]) for name, procs in started.items()}

    for f in (tmp_path / "sim.mcap", replay_out, tmp_path / "rec.mcap"):
        assert birm_logs.check(f).cycles > 0, f
        assert leftovers(f) == []
    assert birm_logs.check(tmp_path / "sim.mcap").ok
    assert pq.read_table(tmp_path / "cycles.parquet").num_rows > 0
    assert leftovers(tmp_path / "cycles.parquet") == []
    parts = [p for p in (tmp_path / "ds").rglob("*") if p.is_file()]
    assert parts and all(not p.name.startswith(".") for p in parts), parts
    for p in parts:
        pq.read_table(p)
    for f in report_files(tmp_path / "report"):
        data = f.read_bytes()
        if f.suffix in (".png", ".pdf"):
            assert complete_figure(data, f.suffix[1:]), f
        assert leftovers(f) == []
    # how often the second writer was refused rather than serialized (the closing note's table)
    print("refused second writers:", refused)
