"""A full disk (a small tmpfs): a recording keeps every flushed cycle in a recoverable file and
says so in one line; a derived output leaves the earlier file as it was."""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from fault_tools import SAMPLES, birm, cycles_of, finish, one_line

import birm_logs
from birm_logs.io.outputs import find_partials
from birm_logs.testing import synthetic_cycles, synthetic_run_info

SIZE = "1500k"


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    mnt = tmp_path / "disk"
    mnt.mkdir()
    try:
        done = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={SIZE}", "tmpfs", str(mnt)],
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        pytest.skip(f"cannot mount a tmpfs here: {exc}")
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here (needs root): {done.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True, timeout=10)


def test_recording_onto_a_full_disk_keeps_the_flushed_cycles(
    small_disk: Path, tmp_path: Path
) -> None:
    earlier = small_disk / "run.mcap"
    with birm_logs.Recorder(earlier, synthetic_run_info()) as rec:
        for r in synthetic_cycles(50):
            rec.write(r)
    earlier_bytes = earlier.read_bytes()
    rc, err = finish(
        birm("simulate", "bridge-i", "-o", "run.mcap", "--cycles", "100000", cwd=small_disk)
    )
    assert rc == 1, err
    assert one_line(err) and "No space left on device" in err, err
    assert earlier.read_bytes() == earlier_bytes
    (part,) = find_partials(earlier)
    assert str(part.name) in err  # the error names where the data is
    shutil.copyfile(part, tmp_path / "part.mcap")
    part.unlink()  # room for the recovery
    rep = birm_logs.recover(tmp_path / "part.mcap", tmp_path / "rec.mcap")
    got = cycles_of(tmp_path / "rec.mcap")
    assert rep.cycles == len(got) > 0
    assert got == set(range(len(got)))  # every flushed cycle, from the first


def test_export_onto_a_full_disk_keeps_the_earlier_file(small_disk: Path) -> None:
    out = small_disk / "cycles.parquet"
    out.write_bytes(b"an earlier export\n")
    filler = small_disk / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT)
    try:  # fill the disk, then leave a few kB: the export starts, then fails
        while os.write(fd, b"\0" * 65536):
            pass
    except OSError:
        pass
    finally:
        os.close(fd)
    os.truncate(filler, max(0, filler.stat().st_size - 8192))
    rc, err = finish(birm("export", SAMPLES / "bridge-i.ke-alm.mcap", "-o", out, cwd=small_disk))
    assert rc == 1 and one_line(err) and "No space left" in err, err
    assert out.read_bytes() == b"an earlier export\n"
    assert find_partials(out) == []
