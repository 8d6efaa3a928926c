"""`check` on the kinds of log: a field log passes without planner fields and fails with one; a
birm planner's log still fails when a planner field is missing; a field present in some cycles
only fails in any kind of log."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

import birm_logs
from birm_logs.format.names import LogSource
from birm_logs.testing import synthetic_cycles, synthetic_run_info


def _write(path: Path, info: birm_logs.RunInfo, edit: object = None, *, raw: bool = False) -> Path:
    with birm_logs.Recorder(path, info, watchdog=False) as rec:
        if raw:  # write every field of the record as a planner log would, whatever the kind
            rec._measured_only = False
        for k, r in enumerate(synthetic_cycles(30)):
            if callable(edit):
                edit(k, r)
            rec.write(r)
    return path


def _shape_problems(path: Path) -> list[str]:
    return [p.message for p in birm_logs.check(path).problems if p.kind == "shape"]


FIELD = dataclasses.replace(synthetic_run_info("field"), source=LogSource.FIELD)


def test_a_field_log_is_clean_without_planner_fields(tmp_path: Path) -> None:
    log = _write(tmp_path / "f.mcap", FIELD)
    assert birm_logs.check(log).ok
    assert "dq_cmd_0" not in birm_logs.read_cycles(log)


def test_a_field_log_with_a_planner_field_is_not(tmp_path: Path) -> None:
    log = _write(tmp_path / "f.mcap", FIELD, raw=True)
    assert any("planner field dq_cmd" in m for m in _shape_problems(log))


def _drop_command(_k: int, r: birm_logs.CycleRecord) -> None:
    r.dq_cmd = np.zeros(0)


def test_a_birm_planner_log_without_its_command_is_not_clean(tmp_path: Path) -> None:
    log = _write(tmp_path / "p.mcap", synthetic_run_info("ke-alm"), _drop_command)
    assert any(
        m.startswith("dq_cmd has 0 entries, not 5, in 30 cycles") for m in _shape_problems(log)
    )
    # the same data from a user's own loop (not a birm planner) simply has no command
    own = _write(tmp_path / "own.mcap", synthetic_run_info("own-loop"), _drop_command)
    assert birm_logs.check(own).ok


def test_a_field_in_some_cycles_only_is_not_clean(tmp_path: Path) -> None:
    def drop_some(k: int, r: birm_logs.CycleRecord) -> None:
        if k % 7 == 3:
            r.x_ref = np.zeros(0)

    for info in (FIELD, synthetic_run_info("own-loop")):
        log = _write(tmp_path / f"{info.planner}.mcap", info, drop_some)
        assert any(
            m.startswith("x_ref has 0 entries, not 3, in 4 cycles") for m in _shape_problems(log)
        )
