"""No output replaces an input (same path, symlink, hard link), for every command with inputs
and outputs: refused in one line before any work. The shared writer (`atomic_output`) leaves the
earlier file on failure and refuses a second writer."""

from __future__ import annotations

import os
import signal
from collections.abc import Callable
from pathlib import Path

import pytest
from fault_tools import SAMPLES
from typer.testing import CliRunner

from birm_logs.io.outputs import (
    KeepPartial,
    OutputBusyError,
    atomic_output,
    find_partials,
    lock_path,
    output_lock,
)
from birm_logs.viz.report import report_files
from cli.app import app
from planner.world.scenario import builtin_scenario_text

LOG = SAMPLES / "bridge-i.wpinv.mcap"
LINKS: dict[str, Callable[[Path, Path], None]] = {
    "same path": lambda src, dst: None,
    "symlink": lambda src, dst: dst.symlink_to(src),
    "hard link": lambda src, dst: os.link(src, dst),
}


def _refused(args: list[str], victim: Path) -> None:
    before = victim.read_bytes()
    result = CliRunner().invoke(app, args)
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert result.exit_code == 1, (result.exit_code, result.stderr, result.stdout)
    assert len(lines) == 1 and lines[0].startswith("birm: error: "), result.stderr
    assert "is the input" in lines[0] or "same file as the input" in lines[0], lines[0]
    assert victim.read_bytes() == before


def _input(tmp_path: Path, how: str, name: str, src_data: bytes) -> tuple[Path, Path]:
    """An input file and the output path that reaches it ``how``."""
    src = tmp_path / name
    src.write_bytes(src_data)
    if how == "same path":
        return src, src
    out = tmp_path / f"out-{name}"
    LINKS[how](src, out)
    return src, out


@pytest.mark.parametrize("how", list(LINKS))
def test_every_command_refuses_to_replace_its_input(tmp_path: Path, how: str) -> None:
    log_bytes = LOG.read_bytes()
    # simulate: the scenario file and the URDF it names
    toml, out = _input(tmp_path, how, "my.toml", builtin_scenario_text("bridge-i").encode())
    _refused(["simulate", str(toml), "-o", str(out)], toml)
    log, out = _input(tmp_path, how, "victim.mcap", log_bytes)
    _refused(["export", str(log), "-o", str(out)], log)
    _refused(["recover", str(log), "-o", str(out)], log)
    _refused(["view", str(log), "--save", str(out)], log)
    # outputs named by the command inside a directory
    rep = tmp_path / f"report-{how}"
    metrics = report_files(rep)[-1]
    metrics.parent.mkdir()
    LINKS[how if how != "same path" else "hard link"](log, metrics)
    _refused(["report", str(metrics), "-o", str(rep)], log)


def test_a_scenario_cannot_overwrite_its_urdf(tmp_path: Path) -> None:
    urdf = tmp_path / "robot.urdf"
    from planner.robot.model import default_urdf_text

    urdf.write_text(default_urdf_text())
    toml = tmp_path / "s.toml"
    text = builtin_scenario_text("bridge-i")
    assert 'urdf = "builtin:birm"' in text
    toml.write_text(text.replace('urdf = "builtin:birm"', 'urdf = "robot.urdf"', 1))
    _refused(["simulate", str(toml), "-o", str(tmp_path / "robot.urdf")], urdf)


def test_replay_and_dataset_refuse_a_log_at_their_output(tmp_path: Path) -> None:
    from birm_logs.runs.fleet import plan_replays

    log = tmp_path / "in.mcap"
    log.write_bytes(LOG.read_bytes())
    (out,) = [t.out for t in plan_replays([log], ["wpinv"], tmp_path / "r", "open-loop")]
    out.parent.mkdir()
    os.link(log, out)
    _refused(["replay", str(log), "-p", "wpinv", "--mode", "open-loop", "-o", str(out.parent)], log)
    _refused(["export", str(log), "--dataset", "-o", str(log)], log)


def test_atomic_output_keeps_the_earlier_file_on_failure(tmp_path: Path) -> None:
    out = tmp_path / "out.bin"
    out.write_bytes(b"earlier")
    with pytest.raises(RuntimeError), atomic_output(out) as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError("disk on fire")
    assert out.read_bytes() == b"earlier"
    assert find_partials(out) == [] and not lock_path(out).exists()
    with pytest.raises(ValueError), atomic_output(out) as tmp:
        tmp.write_bytes(b"kept data")
        raise KeepPartial(ValueError("kept"))
    assert out.read_bytes() == b"earlier"
    (part,) = find_partials(out)
    assert part.read_bytes() == b"kept data"
    with atomic_output(out) as tmp:
        tmp.write_bytes(b"new")
    assert out.read_bytes() == b"new" and not lock_path(out).exists()


def test_a_second_writer_is_refused_and_a_stale_lock_does_not_block(tmp_path: Path) -> None:
    out = tmp_path / "out.bin"
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, [])
    handlers = [signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)]
    with (
        output_lock(out),
        pytest.raises(OutputBusyError, match=f"pid {os.getpid()}"),
        atomic_output(out),
    ):
        pass
    # the signals held while the lock was tried are given back (a process started later
    # inherits the mask: SIGINT blocked there would make it deaf to Ctrl-C), handlers too
    assert signal.pthread_sigmask(signal.SIG_BLOCK, []) == mask
    assert [signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)] == handlers
    lock_path(out).write_text("12345\n")  # left by a killed writer: its flock died with it
    with atomic_output(out) as tmp:
        tmp.write_bytes(b"x")
    assert out.read_bytes() == b"x" and not lock_path(out).exists()


def test_a_signal_that_comes_while_held_is_handled_after_release() -> None:
    """Held means deferred for the whole process (not one thread's mask: another thread may
    receive the signal and Python still runs the handler in the main thread)."""
    from birm_logs.io.outputs import _hold_signals, _release_signals

    got: list[int] = []
    old = signal.signal(signal.SIGTERM, lambda s, _f: got.append(s))
    try:
        held = _hold_signals()
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(100):  # give the interpreter a chance to run a handler
            pass
        assert got == []
        _release_signals(held)
        assert got == [signal.SIGTERM]
    finally:
        signal.signal(signal.SIGTERM, old)
