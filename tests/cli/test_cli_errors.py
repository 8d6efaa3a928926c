"""Bad input: one line on stderr, a non-zero exit, never a traceback — through
Typer's CliRunner and through the installed `birm` script."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cli.app import app
from planner.world.scenario import builtin_scenario_text


def _assert_one_line_error(result: object, code: int = 1) -> str:
    exit_code = result.exit_code  # type: ignore[attr-defined]
    stderr = result.stderr  # type: ignore[attr-defined]
    assert exit_code == code, (exit_code, stderr, result.stdout)  # type: ignore[attr-defined]
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, stderr
    assert lines[0].startswith("birm: error: ")
    assert "Traceback" not in stderr
    return lines[0]


@pytest.fixture()
def not_mcap(tmp_path: Path) -> Path:
    p = tmp_path / "notes.mcap"
    p.write_text("these are field notes, not a log\n")
    return p


@pytest.fixture()
def bad_scenario(tmp_path: Path) -> Path:
    p = tmp_path / "bad.toml"
    p.write_text(builtin_scenario_text("bridge-i").replace("dt = 0.02", "dt = -1.0", 1))
    return p


LOG_COMMANDS = [
    ["info"],
    ["check"],
    ["compare"],
    ["export", "-o", "{tmp}/x.parquet"],
    ["recover", "-o", "{tmp}/x.mcap"],
    ["report", "-o", "{tmp}/rep"],
    ["view", "--save", "{tmp}/x.rrd"],
    ["replay", "-p", "ke-qp", "-o", "{tmp}/rp"],
]


@pytest.mark.parametrize("cmd", LOG_COMMANDS, ids=lambda c: c[0])
def test_missing_file(runner: CliRunner, tmp_path: Path, cmd: list[str]) -> None:
    args = [cmd[0], str(tmp_path / "absent.mcap"), *[a.format(tmp=tmp_path) for a in cmd[1:]]]
    line = _assert_one_line_error(runner.invoke(app, args))
    assert "absent.mcap" in line


@pytest.mark.parametrize("cmd", LOG_COMMANDS, ids=lambda c: c[0])
def test_not_an_mcap_file(
    runner: CliRunner, tmp_path: Path, not_mcap: Path, cmd: list[str]
) -> None:
    args = [cmd[0], str(not_mcap), *[a.format(tmp=tmp_path) for a in cmd[1:]]]
    _assert_one_line_error(runner.invoke(app, args))


def test_unknown_planner(runner: CliRunner, tmp_path: Path) -> None:
    line = _assert_one_line_error(
        runner.invoke(app, ["simulate", "bridge-i", "-p", "nope", "-o", str(tmp_path / "a.mcap")])
    )
    assert "unknown planner 'nope'" in line and "ke-alm" in line
    assert not (tmp_path / "a.mcap").exists()


def test_unknown_planner_on_replay(runner: CliRunner, tmp_path: Path, short_log: Path) -> None:
    line = _assert_one_line_error(
        runner.invoke(app, ["replay", str(short_log), "-p", "nope", "-o", str(tmp_path)])
    )
    assert "unknown planner" in line


def test_bad_scenario_key(runner: CliRunner, tmp_path: Path, bad_scenario: Path) -> None:
    line = _assert_one_line_error(
        runner.invoke(app, ["simulate", str(bad_scenario), "-o", str(tmp_path / "a.mcap")])
    )
    assert "'dt'" in line


def test_unknown_builtin_scenario(runner: CliRunner) -> None:
    line = _assert_one_line_error(runner.invoke(app, ["scenario", "show", "bridge-x"]))
    assert "bridge-i" in line


def _birm() -> list[str]:
    exe = shutil.which("birm") or str(Path(sys.executable).with_name("birm"))
    return [exe]


@pytest.mark.parametrize(
    "args",
    [
        ["info", "/nonexistent/run.mcap"],
        ["simulate", "bridge-i", "-p", "nope", "-o", "/tmp/never.mcap"],
        ["scenario", "show", "nope"],
    ],
)
def test_installed_script_errors_are_one_line(args: list[str]) -> None:
    proc = subprocess.run([*_birm(), *args], capture_output=True, text=True, timeout=120)
    _assert_one_line_error(ProcResult(proc))


class ProcResult:
    """Adapts a CompletedProcess to the CliRunner result shape."""

    def __init__(self, proc: subprocess.CompletedProcess[str]) -> None:
        self.exit_code = proc.returncode
        self.stderr = proc.stderr
        self.stdout = proc.stdout


def test_installed_script_help_lists_every_command() -> None:
    proc = subprocess.run([*_birm(), "--help"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0
    for command in [
        "simulate", "scenario", "planners", "info", "check", "recover",
        "replay", "compare", "report", "view", "export", "demo",
    ]:  # fmt: skip
        assert command in proc.stdout


@pytest.mark.parametrize(
    ("args", "command"),
    [
        (["info", "--bogus"], "birm info"),
        (["info"], "birm info"),
        (["simulate", "bridge-i", "-p", "ke-qp"], "birm simulate"),
        (["nosuch"], "birm"),
    ],
)
def test_installed_script_usage_errors_are_one_line(args: list[str], command: str) -> None:
    """Usage errors keep click's exit code 2 but are one line like every other error."""
    proc = subprocess.run([*_birm(), *args], capture_output=True, text=True, timeout=120)
    line = _assert_one_line_error(ProcResult(proc), code=2)
    assert f"(see '{command} --help')" in line


def test_a_closed_pipe_ends_birm_quietly() -> None:
    """`birm scenario show bridge-i | head -1`: the reader leaving is not an error of ours."""
    proc = subprocess.Popen(
        [*_birm(), "scenario", "show", "bridge-i"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()  # before birm writes anything
    stderr = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141, stderr
    assert stderr == ""
