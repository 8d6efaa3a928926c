"""A recorder killed with SIGKILL loses at most the last flush interval."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import birm_logs
import birm_logs.testing

CHILD = r"""
import sys, time
sys.path.insert(0, {root!r})
import birm_logs
import birm_logs.testing
from birm_logs.testing import synthetic_cycles, synthetic_run_info
rec = birm_logs.Recorder({path!r}, synthetic_run_info(), flush_interval_s={interval!r})
t_next = time.monotonic()
for r in synthetic_cycles(10**7):
    rec.write(r)
    # after write() returns: this cycle is in the recorder, with its wall-clock time
    sys.stdout.write(f"{{r.index}} {{time.monotonic():.6f}}\n")
    sys.stdout.flush()
    t_next += 0.001  # a 1 kHz controller loop
    d = t_next - time.monotonic()
    if d > 0:
        time.sleep(d)
"""

pytestmark = pytest.mark.skipif(os.name != "posix", reason="SIGKILL")


def test_sigkill_loses_at_most_the_flush_interval(tmp_path: Path) -> None:
    interval = 0.3
    path = tmp_path / "killed.mcap"
    root = str(Path(birm_logs.__file__).resolve().parents[1])
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD.format(root=root, path=str(path), interval=interval)],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    written: list[tuple[int, float]] = []
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        k, ts = line.split()
        written.append((int(k), float(ts)))
        if len(written) == 1:
            start = time.monotonic()
        if len(written) > 1 and time.monotonic() - start > 1.6:
            break
    proc.send_signal(signal.SIGKILL)
    kill_time = time.monotonic()
    proc.wait()
    proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL
    assert len(written) > 200, "the child did not run"

    with pytest.raises(birm_logs.TruncatedLogError):
        birm_logs.read_cycles(path)
    report = birm_logs.recover(path, tmp_path / "recovered.mcap")
    assert birm_logs.check(tmp_path / "recovered.mcap").problems == []
    df = birm_logs.read_cycles(tmp_path / "recovered.mcap")
    got = set(df["index"].tolist())
    old_enough = [k for k, ts in written if ts < kill_time - interval]
    assert old_enough, "nothing older than the flush interval"
    missing = [k for k in old_enough if k not in got]
    assert not missing, f"{len(missing)} cycles older than {interval} s lost: {missing[:5]}"
    assert list(df["index"]) == list(range(len(df)))  # a prefix, in order
    assert report.cycles == len(df)
    assert birm_logs.read_run(tmp_path / "recovered.mcap") == birm_logs.testing.synthetic_run_info()
