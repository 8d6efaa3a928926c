"""Logs written by earlier releases (tests/fixtures/logs/<version>/) still read, check, compare
and replay the same with the current code, and no frozen fixture ever changes.

What "the same" means is in tests/fixtures/README.md; the tolerances of `compare --json` are in
`tolerance` below, one rule per kind of metric, with its reason.
"""

from __future__ import annotations

import contextlib
import math
import re
from pathlib import Path

import numpy as np
import pytest
from freeze_fixtures import (
    LOGS,
    MANIFEST,
    SCHEMAS,
    cycles_digest,
    freeze,
    manifest_lines,
    observe,
    read_manifest,
    read_observations,
    sha256_file,
)
from typer.testing import CliRunner

import birm_logs
from birm_logs import recover
from cli.app import app

FROZEN_MANIFESTS = {
    "logs/0.1.0": "b2fee3c725f7e0486ea39c459c0cbb148cbc97b9bd8d02e0683be451f8f3ce2d",
    "schemas/0.1.0": "6f534547aa3834d6f328c1602b545ab394ac24170e3f59327632a9601a46c2a5",
}
"""sha256 of each frozen directory's MANIFEST.sha256: a release that freezes a new version adds
its two lines here (so neither a fixture nor its manifest can be edited unnoticed)."""

FIXTURE_DIRS = sorted(p for root in (LOGS, SCHEMAS) for p in root.iterdir() if p.is_dir())
LOG_FILES = sorted(LOGS.glob("*/*.mcap"))


def _id(path: Path) -> str:
    return f"{path.parent.name}/{path.stem}"


# ------------------------------------------------------------------ nothing frozen changes


@pytest.mark.parametrize("directory", FIXTURE_DIRS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_frozen_directory_is_unchanged(directory: Path) -> None:
    key = f"{directory.parent.name}/{directory.name}"
    assert key in FROZEN_MANIFESTS, f"{key}: add the sha256 of its MANIFEST.sha256 to this test"
    assert sha256_file(directory / MANIFEST) == FROZEN_MANIFESTS[key], f"{key}: manifest edited"
    assert manifest_lines(directory) == read_manifest(directory), (
        f"{key}: a frozen fixture was edited, added or removed (never regenerate a version)"
    )


def test_every_frozen_manifest_is_present() -> None:
    present = {f"{p.parent.name}/{p.name}" for p in FIXTURE_DIRS}
    assert present == set(FROZEN_MANIFESTS)


def test_freezing_refuses_an_existing_version() -> None:
    for version in {p.name for p in FIXTURE_DIRS}:
        with pytest.raises(SystemExit, match="refusing to overwrite"):
            freeze(version)


# ------------------------------------------------------------------ the current code on them


def tolerance(key: str) -> tuple[float, float]:
    """(rel, abs) tolerance of a `compare --json` value on a frozen log.

    - Counts (ints) are exact, and so is any non-number (planner, solver, scenario).
    - Everything else is a float computed from the logged doubles, some through the model the
      log carries (inverse dynamics for `mechanical_energy`, FK for tracking error): another
      numpy, BLAS or pinocchio build may round those sums differently, nothing more, hence
      rel 1e-9 / abs 1e-12 (a behaviour or definition change moves them by far more).
      `solve_time_*` are the recording machine's logged wall times read back, so they obey the
      same tolerance on any machine.
    - A release that changes a metric's definition adds its key here with the tolerance that
      the change needs and the reason, and names the change in CHANGELOG.md.
    """
    changed: dict[str, tuple[float, float]] = {}
    return changed.get(key, (1e-9, 1e-12))


KEY_RENAMES = {
    f"{kind}_violations_j{j + 1}": f"{kind}_violations_{j}"
    for kind in ("position", "velocity", "acceleration")
    for j in range(5)
}
"""`compare --json` keys a release renamed on purpose (old -> new; the value must not move).
0.2.0 (issue 16): one joint-indexing convention, 0-based as the q_0..q_{n-1} columns DESIGN.md
promises, and one key per joint of the log's URDF (any robot, not five); DESIGN.md lists no
per-joint key as relied on."""

COLUMN_RENAMES = {"kinetic_energy": "ke_command"}
"""read_cycles columns a release renamed on purpose (old -> new; the data must not move).
0.2.0 (issue 16): the logged `kinetic_energy` is the planner's ½ q̇_cmdᵀM(q)q̇_cmd, the energy of
its command; it is now named `ke_command`, and `kinetic_energy` is the measured K_k from q, q̇
and the URDF, the series behind compare's `kinetic_energy_mean` (SQL avg(kinetic_energy)
disagreed with compare before). DESIGN.md promises `t`, `q_0..q_4`, not this column."""
CHANGED_COLUMNS = {
    "kinetic_energy": "0.2.0 (issue 16): now the measured kinetic energy (see COLUMN_RENAMES); "
    "test_measured_kinetic_energy_column_is_compares below pins what it is"
}
"""read_cycles columns whose data changed on purpose, with the release and the reason."""

EXIT_CHANGES = {
    ("info", 1, 0): "0.2.0: `info` on a damaged or truncated log reports its readable cycles and "
    "the lost ranges instead of refusing it (CHANGELOG.md, issue 14); `check` still fails on it",
}
"""Exit-code changes of commands other than `check` that a release made on purpose, with the
release and the reason (the `check` verdict itself may never change)."""


def _same(key: str, old: object, new: object) -> bool:
    if isinstance(old, float) and isinstance(new, int | float):
        if math.isnan(old) or math.isinf(old):
            return old == new or (math.isnan(old) and math.isnan(float(new)))
        rel, abs_ = tolerance(key)
        return math.isclose(old, float(new), rel_tol=rel, abs_tol=abs_)
    return old == new


_ROW = re.compile(r"^(\S.*?)\s{2,}(.*)$")


def _info_rows(text: str) -> dict[str, str]:
    """The `key  value` rows of `birm info` (indented detail lines are left out: their wording
    is free to improve)."""
    return {m[1]: m[2] for line in text.splitlines() if (m := _ROW.match(line))}


@pytest.mark.parametrize("log", LOG_FILES, ids=_id)
def test_frozen_log_reads_the_same(log: Path) -> None:
    frozen = read_observations(log)
    now = observe(log)

    assert now["exit"]["check"] == frozen["exit"]["check"]  # the check verdict never moves
    for command, old_exit in frozen["exit"].items():
        if command != "check" and now["exit"][command] != old_exit:
            assert (command, old_exit, now["exit"][command]) in EXIT_CHANGES, (
                f"`{command}` exit {old_exit} -> {now['exit'][command]} is no documented change"
            )

    old_cycles, new_cycles = frozen["cycles"], now["cycles"]
    assert new_cycles["readable"] == old_cycles["readable"]
    if old_cycles["readable"]:
        assert new_cycles["rows"] == old_cycles["rows"]
        changed = {
            col: digest
            for col, digest in old_cycles["columns"].items()
            if new_cycles["columns"].get(COLUMN_RENAMES.get(col, col)) != digest
            and col not in CHANGED_COLUMNS
        }
        assert not changed, f"read_cycles columns changed or gone: {sorted(changed)}"

    if frozen["compare"] is not None:
        (old_row,), (new_row,) = frozen["compare"], now["compare"]
        old_row = {KEY_RENAMES.get(k, k): v for k, v in old_row.items()}
        missing = set(old_row) - set(new_row)
        assert not missing, f"compare --json lost keys {sorted(missing)}"
        drift = {
            k: (old_row[k], new_row[k]) for k in old_row if not _same(k, old_row[k], new_row[k])
        }
        assert not drift, f"compare --json values moved: {drift}"

    if frozen["info"] is not None:
        old_info, new_info = _info_rows(frozen["info"]), _info_rows(now["info"])
        old_info.pop("log")
        moved = {k: (v, new_info.get(k)) for k, v in old_info.items() if new_info.get(k) != v}
        assert not moved, f"birm info rows changed: {moved}"


READABLE = [p for p in LOG_FILES if read_observations(p)["cycles"]["readable"]]


@pytest.mark.parametrize("log", READABLE[:1], ids=_id)
def test_measured_kinetic_energy_column_is_compares(log: Path) -> None:
    df = birm_logs.read_cycles(log)
    (frozen,) = read_observations(log)["compare"]
    assert math.isclose(df["kinetic_energy"].mean(), frozen["kinetic_energy_mean"], rel_tol=1e-9)
    assert not np.allclose(df["kinetic_energy"], df["ke_command"])  # a different quantity


@pytest.mark.parametrize("log", READABLE, ids=_id)
def test_open_loop_replay_runs_on_a_frozen_log(log: Path, tmp_path: Path) -> None:
    result = CliRunner().invoke(
        app, ["replay", str(log), "-p", "ke-qp", "--mode", "open-loop", "-o", str(tmp_path)]
    )
    assert result.exit_code == 0, result.output
    (out,) = tmp_path.glob("*.mcap")
    replayed = birm_logs.read_cycles(out)
    recorded = birm_logs.read_cycles(log)
    assert np.array_equal(replayed["index"], recorded["index"])
    assert np.array_equal(replayed["t"], recorded["t"])
    commands = replayed[[f"dq_cmd_{i}" for i in range(5)]].to_numpy()
    assert np.isfinite(commands).all()
    assert birm_logs.check(out).ok


TRUNCATED = [p for p in LOG_FILES if p.stem.endswith(".truncated")]


@pytest.mark.parametrize("log", TRUNCATED, ids=_id)
def test_recover_salvages_what_the_release_salvaged(log: Path, tmp_path: Path) -> None:
    twin = log.with_name(log.name.replace(".truncated", ".recovered"))
    frozen = read_observations(twin)["cycles"]
    with pytest.raises(birm_logs.LogError):
        birm_logs.read_cycles(log)
    out = tmp_path / "recovered.mcap"
    recover(log, out)
    with contextlib.chdir(tmp_path):
        now = cycles_digest(Path(out.name))
    assert now["rows"] == frozen["rows"]
    for col, digest in frozen["columns"].items():
        if col not in CHANGED_COLUMNS:
            assert now["columns"][COLUMN_RENAMES.get(col, col)] == digest, col
