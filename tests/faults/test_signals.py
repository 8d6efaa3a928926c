"""SIGINT, SIGTERM and SIGKILL at several moments of `simulate`, `replay`, `export --dataset` and
`report`, in real processes. After each: the user's file (or, after SIGKILL, the unfinished
recording `birm recover NAME` finds) holds every cycle flushed before the signal, and no earlier
output was destroyed. Signals are timed by watching the output grow, not by sleeping."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from fault_tools import (
    EXIT,
    SAMPLES,
    birm,
    complete_figure,
    cycles_of,
    finish,
    indexes,
    leftovers,
    one_line,
    partial_of,
    tree_bytes,
    wait_until,
)

import birm_logs
from birm_logs.io.status import recording_status
from birm_logs.viz.report import report_files

pytestmark = pytest.mark.skipif(os.name != "posix", reason="POSIX signals")

EARLIER = b"an earlier output, to be kept\n"
INT, TERM, KILL = signal.SIGINT, signal.SIGTERM, signal.SIGKILL


def _signal_after_flushes(
    runs: list[tuple[int, int, Path, subprocess.Popen[str]]],
) -> list[set[int]]:
    """Send each run (signal, flushes, out, process) its signal once the recording of ``out``
    holds cycles of ``flushes`` flushes (1: any cycle; 2: more than at the first look); the
    cycles each held then. (A copy is salvaged only when the file grew: chunks land a few times
    a second.)

    All are watched at once: the commands run side by side, and waiting for one after another
    let the last one end before its turn on a loaded machine (each look salvages and reads a
    copy of a growing file: a replay ended its 300,000 cycles while the test still waited for
    the second flush of the one before)."""
    seen: list[set[int]] = [set() for _ in runs]
    sizes = [-1] * len(runs)
    first: list[int | None] = [None] * len(runs)
    sent: list[set[int] | None] = [None] * len(runs)
    deadline = time.monotonic() + 600
    while any(s is None for s in sent) and time.monotonic() < deadline:
        for i, (sig, flushes, out, proc) in enumerate(runs):
            if sent[i] is not None:
                continue
            ended = proc.poll() is not None
            p = partial_of(out)
            now = p.stat().st_size if p is not None else -1
            if now != sizes[i] and p is not None:
                sizes[i] = now
                seen[i] = indexes(p)
            if first[i] is None and seen[i]:
                first[i] = len(seen[i])
            if first[i] is not None and (flushes == 1 or len(seen[i]) > first[i]):
                proc.send_signal(sig)
                sent[i] = seen[i]
            elif ended:
                raise AssertionError(f"{out}: ended before {flushes} flushes were seen")
        time.sleep(0.02)
    assert all(s is not None for s in sent), "the recordings did not grow within 600 s"
    return [s for s in sent if s is not None]


def _check_interrupted(out: Path, sig: int, rc: int, err: str, before: set[int]) -> None:
    assert rc == EXIT[sig], err
    assert one_line(err) and f"interrupted by {signal.Signals(sig).name}" in err, err
    assert birm_logs.check(out).ok, birm_logs.check(out).summary()
    assert before <= cycles_of(out), "cycles flushed before the signal are missing"
    assert recording_status(out).startswith(f"interrupted by {signal.Signals(sig).name}")
    assert leftovers(out) == []


def test_signals_during_simulate(tmp_path: Path) -> None:
    # (signal, flushes seen before it, an earlier output at the name)
    cases = [(INT, 1, True), (TERM, 2, True), (KILL, 1, False), (KILL, 2, True)]
    runs = []
    for i, (sig, flushes, earlier) in enumerate(cases):
        d = tmp_path / f"case{i}"
        d.mkdir()
        if earlier:
            (d / "run.mcap").write_bytes(EARLIER)
        # a planner that runs cycle by cycle (as ke-alm, the default, did before its compiled
        # blocks): still running at its signal, and its recording grows slowly enough for the
        # waits above (each recovers and reads the whole partial file)
        proc = birm(
            "simulate", "bridge-i", "-p", "wpinv", "-o", "run.mcap", "--cycles", "100000", cwd=d
        )
        runs.append((sig, flushes, earlier, d, proc))
    flushed = _signal_after_flushes([(s, f, d / "run.mcap", p) for s, f, _, d, p in runs])
    recovers = []
    for (sig, _, earlier, d, proc), before in zip(runs, flushed, strict=True):
        rc, err = finish(proc)
        out = d / "run.mcap"
        if sig != KILL:
            _check_interrupted(out, sig, rc, err, before)
            continue
        assert rc == EXIT[KILL]
        part = partial_of(out)
        assert part is not None
        if earlier:  # a killed run never replaces the earlier output; its data is beside it
            assert out.read_bytes() == EARLIER
            assert before <= indexes(part)
        else:  # `recover NAME` finds and names the unfinished recording of NAME
            recovers.append((birm("recover", "run.mcap", "-o", "rec.mcap", cwd=d), d, before))
    for proc, d, before in recovers:
        rc, err = finish(proc)
        assert rc == 0, err
        assert before <= cycles_of(d / "rec.mcap")


def test_signals_during_the_first_compile(tmp_path: Path) -> None:
    """A cold numba cache: the signal lands while the planner's code is being compiled (or runs
    compiled code in the warm-up); never a SystemError, nothing half-written. (SIGKILL there
    is covered by the SIGKILL cases of a recording: nothing is recorded before the compile.)
    SIGINT only: SIGTERM goes through the same deferred handler (`interrupts.SIGNALS`), and each
    signal costs a cold compile of every kernel (1–2 min of a core), the suite's longest test."""
    runs = []
    for sig in (INT,):
        d = tmp_path / signal.Signals(sig).name
        cache = d / "numba-cache"  # one per process: its own compile, not the other's
        cache.mkdir(parents=True)
        (d / "run.mcap").write_bytes(EARLIER)
        env = {"NUMBA_CACHE_DIR": str(cache)}
        proc = birm("simulate", "bridge-i", "-o", "run.mcap", "--cycles", "50", cwd=d, env=env)
        runs.append((sig, d, proc))
    for sig, d, proc in runs:
        cache = d / "numba-cache"
        assert wait_until(lambda cache=cache: any(cache.rglob("*.nbi")), proc), "no compile"  # type: ignore[misc]
        proc.send_signal(sig)
    for sig, d, proc in runs:
        rc, err = finish(proc)
        assert rc == EXIT[sig], err
        assert one_line(err) and "interrupted by" in err and "SystemError" not in err, err
        assert (d / "run.mcap").read_bytes() == EARLIER
        assert leftovers(d / "run.mcap") == []
        # the compile's worker processes (planner/sim/warmup_lanes.py) ended with it
        assert _warm_up_workers_of(proc.pid) == [], "a compile worker outlived its command"


def _warm_up_workers_of(pid: int) -> list[str]:
    """Command lines of the running warm-up workers started by process `pid` (their first
    argument), from /proc."""
    found = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            args = cmdline.read_bytes().split(b"\0")
        except OSError:  # ended meanwhile
            continue
        if b"planner.sim.warmup" in args and str(pid).encode() in args:
            found.append(b" ".join(args).decode(errors="replace"))
    return found


@pytest.fixture(scope="module")
def long_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A Bridge-I run of 300,000 cycles (the path, then holding at P4): its replay is still
    running when the signals come (a replay of the 1250-cycle sample logs can end before its
    first flush; with the blocks handed to the recorder whole, a 100,000-cycle replay ended
    between the second flush and the test's signal). ke-qp's compiled blocks record it in
    about the time wpinv took for 100,000."""
    from birm_logs.runs.recorded_runs import record_simulation
    from planner.world.scenario import load_scenario

    log = tmp_path_factory.mktemp("long") / "bridge-i.ke-qp.mcap"
    record_simulation(load_scenario("bridge-i"), "ke-qp", log, cycles=300_000)
    return log


def test_signals_during_replay(tmp_path: Path, long_log: Path) -> None:
    from birm_logs.runs.fleet import plan_replays

    log = long_log
    cases = [(INT, 1), (TERM, 2), (KILL, 1)]
    runs = []
    for i, (sig, flushes) in enumerate(cases):
        d = tmp_path / f"case{i}"
        (out,) = [t.out for t in plan_replays([log], ["ke-qp"], d / "replays", "closed-loop")]
        out.parent.mkdir(parents=True)
        out.write_bytes(EARLIER)
        proc = birm("replay", log, "-p", "ke-qp", "-o", d / "replays", cwd=d)
        runs.append((sig, flushes, out, proc))
    flushed = _signal_after_flushes(runs)
    for (sig, _, out, proc), before in zip(runs, flushed, strict=True):
        rc, err = finish(proc)
        if sig == KILL:
            assert rc == EXIT[KILL]
            assert out.read_bytes() == EARLIER
            p = partial_of(out)
            assert p is not None and before <= indexes(p)
        else:
            _check_interrupted(out, sig, rc, err, before)


def _busy(root: Path) -> bool:
    return any(".partial-" in p.name or p.name.endswith(".lock") for p in root.rglob(".*"))


def _signal_when_busy(runs: list[tuple[int, Path, subprocess.Popen[str]]]) -> None:
    """Send each its signal once a temporary or lock file shows it writing under its root; then
    each ended well or as that signal, in one line, leaving nothing temporary (but SIGKILL).

    All are watched at once: the commands run side by side, so their writing windows overlap,
    and waiting for one after another missed the later ones' (a dataset export of the Bridge-II
    samples writes for ~0.4 s)."""
    hit = 0
    waiting = list(runs)
    deadline = time.monotonic() + 600
    while waiting and time.monotonic() < deadline:
        for run in list(waiting):
            sig, root, proc = run
            ended = proc.poll() is not None
            if _busy(root):
                proc.send_signal(sig)
                hit += 1
                waiting.remove(run)
            elif ended:
                waiting.remove(run)
        time.sleep(0.005)
    assert hit >= 2, "the commands finished before any signal could land"
    print(f"signals landed while writing: {hit} of {len(runs)}")
    for sig, root, proc in runs:
        rc, err = finish(proc)
        assert rc in (0, EXIT[sig]), err
        if sig != KILL:
            assert not _busy(root), "temporary or lock files left behind"
            assert rc == 0 or one_line(err), err


def test_signals_during_export_dataset(tmp_path: Path) -> None:
    from birm_logs.runs.dataset import export_dataset

    earlier = tmp_path / "earlier"
    export_dataset([SAMPLES / "bridge-i.wpinv.mcap"], earlier)
    before = tree_bytes(earlier)
    logs = [SAMPLES / f"bridge-ii.{p}.mcap" for p in ("ke-alm", "ke-qp", "pnn", "wpinv")]
    runs = []
    for sig in (INT, TERM, KILL):
        d = tmp_path / signal.Signals(sig).name
        shutil.copytree(earlier, d / "ds")
        runs.append((sig, d / "ds", birm("export", *logs, "--dataset", "-o", d / "ds", cwd=d)))
    _signal_when_busy(runs)
    for _, ds, _ in runs:
        now = tree_bytes(ds)
        for name, data in before.items():
            assert now[name] == data, f"{name} of the earlier dataset changed"
        for p in ds.rglob("*.parquet"):
            if not p.name.startswith("."):
                pq.read_table(p)  # every part in place is complete


def test_signals_during_report(tmp_path: Path) -> None:
    log = SAMPLES / "bridge-i.ke-alm.mcap"
    runs = []
    for sig in (INT, TERM, KILL):
        d = tmp_path / signal.Signals(sig).name
        for f in report_files(d / "report"):
            f.parent.mkdir(parents=True, exist_ok=True)
            f.write_bytes(EARLIER)
        runs.append((sig, d / "report", birm("report", log, "-o", d / "report", cwd=d)))
    _signal_when_busy(runs)
    for _, rep, _ in runs:
        for f in report_files(rep):
            data = f.read_bytes()
            ext = f.suffix[1:]
            if ext in ("png", "pdf"):
                assert data == EARLIER or complete_figure(data, ext), f"{f.name} is half-written"
            else:
                assert data == EARLIER or data.endswith(b"\n"), f"{f.name} is half-written"
