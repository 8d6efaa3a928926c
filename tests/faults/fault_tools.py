"""Helpers of the fault-injection suite: real `birm` processes, signals timed by watching their
output grow, and what a file holds (cycle indexes salvageable from a copy taken at that moment)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import birm_logs
from birm_logs.io.log_reader import read_cycles_arrow as read_logged_columns
from birm_logs.io.outputs import find_partials, lock_path

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ROOT / "sample_logs"
EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGKILL: -signal.SIGKILL}


def birm(*args: str | Path, cwd: Path, env: dict[str, str] | None = None) -> subprocess.Popen[str]:
    """Start `birm ARGS` (the console script's `main`, with its signal handlers)."""
    return subprocess.Popen(
        [sys.executable, "-c", "from cli.app import main; main()", *map(str, args)],
        cwd=cwd,
        env={**os.environ, **(env or {})},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def finish(proc: subprocess.Popen[str], timeout: float = 600) -> tuple[int, str]:
    """Exit code and stderr of a started process (the timeout only guards against a hang: a
    loaded machine runs these slowly)."""
    _, err = proc.communicate(timeout=timeout)
    return proc.returncode, err


def wait_until(
    cond: Callable[[], bool],
    proc: subprocess.Popen[str],
    timeout: float = 600,
    period: float = 0.005,
) -> bool:
    """Poll ``cond`` until true; False when ``proc`` ended first (or on timeout)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        if proc.poll() is not None:
            return cond()
        time.sleep(period)
    return False


def partial_of(out: Path) -> Path | None:
    found = find_partials(out)
    return found[0] if found else None


def indexes(path: Path) -> set[int]:
    """Cycle indexes salvageable from ``path`` as it is now (a copy is recovered, so a file
    still being written can be looked at)."""
    with tempfile.TemporaryDirectory() as d:
        snap = Path(d) / "snap.mcap"
        try:
            shutil.copyfile(path, snap)
        except FileNotFoundError:
            return set()
        try:
            birm_logs.recover(snap, Path(d) / "rec.mcap")
        except birm_logs.LogError:
            return set()
        return cycles_of(Path(d) / "rec.mcap")


def cycles_of(path: Path) -> set[int]:
    """The cycle indexes of a log: its logged columns' (the measured columns, which the tests
    that watch a growing file would compute for every look, add nothing to the indexes)."""
    return set(read_logged_columns(path).column("index").to_pylist())


def one_line(err: str) -> bool:
    """stderr is one `birm: error:` line (notes allowed before it), no traceback."""
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("birm: note:")]
    return len(lines) == 1 and lines[0].startswith("birm: error: ") and "Traceback" not in err


def leftovers(out: Path) -> list[Path]:
    """Temporary and lock files beside ``out``."""
    lp = lock_path(out)
    return find_partials(out) + ([lp] if lp.exists() else [])


def tree_bytes(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def complete_figure(data: bytes, ext: str) -> bool:
    if ext == "png":
        return data.startswith(b"\x89PNG") and data[-12:-4] == b"\x00\x00\x00\x00IEND"
    return data.startswith(b"%PDF") and data.rstrip().endswith(b"%%EOF")
