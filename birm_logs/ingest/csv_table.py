"""Reading a CSV of joint data (a vendor controller's export): a header row, then one row per
sample. Columns: ``t`` (s), one position column per joint named by the URDF joint name (or a
recorded name mapped by ``joint_map``) or ``q_I`` (I = the joint's 0-based position in the
URDF), and optionally a velocity column per joint, ``dq_`` + the same name (all joints or
none)."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

from birm_logs.errors import ImportInputError
from birm_logs.ingest.measured import Measured, check_joints
from birm_logs.ingest.robot import joint_order

MAX_CSV_BYTES = 1 << 30
TIME_COLUMN = "t"


def _rows(path: Path) -> tuple[list[str], np.ndarray]:
    if not path.is_file():
        raise ImportInputError("no such CSV file" if not path.exists() else "not a file", path)
    if path.stat().st_size > MAX_CSV_BYTES:
        raise ImportInputError(f"larger than the limit of {MAX_CSV_BYTES} bytes", path)
    try:
        with path.open(newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ImportInputError(f"cannot read the CSV: {exc}", path) from None
    if not rows:
        raise ImportInputError("the CSV file is empty", path)
    header = [h.strip() for h in rows[0]]
    body = [r for r in rows[1:] if any(cell.strip() for cell in r)]
    for i, r in enumerate(body):
        if len(r) != len(header):
            raise ImportInputError(
                f"row {i + 1} has {len(r)} cells, the header {len(header)}", path
            )
    try:
        data = np.array([[float(c) if c.strip() else np.nan for c in r] for r in body], float)
    except ValueError as exc:
        raise ImportInputError(f"a cell is not a number: {exc}", path) from None
    return header, data.reshape(len(body), len(header))


def _joint(name: str, prefix: str, urdf_joints: list[str]) -> str:
    """The joint a column names: ``PREFIX + I`` is the URDF's joint I, ``PREFIX + NAME`` (or,
    for positions, a bare NAME) is NAME."""
    rest = name.removeprefix(prefix)
    if rest != name and rest.isdigit() and int(rest) < len(urdf_joints):
        return urdf_joints[int(rest)]
    return rest if prefix == "dq_" else name


def read_csv_table(
    path: Path, urdf_joints: list[str], joint_map: dict[str, str]
) -> tuple[Measured, dict[str, Any]]:
    """The measured joints (URDF order) of a CSV file, and what was read."""
    header, data = _rows(path)
    if TIME_COLUMN not in header:
        raise ImportInputError(f"no {TIME_COLUMN!r} column (seconds) in the header", path)
    if len(set(header)) != len(header):
        raise ImportInputError("the header names a column twice", path)
    t = data[:, header.index(TIME_COLUMN)]
    if not np.isfinite(t).all():
        raise ImportInputError(f"the {TIME_COLUMN!r} column holds a non-number", path)
    pos_cols = [i for i, h in enumerate(header) if h != TIME_COLUMN and not h.startswith("dq_")]
    vel_cols = [i for i, h in enumerate(header) if h.startswith("dq_")]
    pos_names = [_joint(header[i], "q_", urdf_joints) for i in pos_cols]
    order = joint_order(pos_names, urdf_joints, joint_map, "CSV header", path)
    q = data[:, pos_cols][:, order]
    dq = None
    if vel_cols:
        vel_names = [_joint(header[i], "dq_", urdf_joints) for i in vel_cols]
        vorder = joint_order(vel_names, urdf_joints, joint_map, "CSV velocity columns", path)
        dq = data[:, vel_cols][:, vorder]
    stamps = np.round(t * 1e9).astype(np.int64)
    check_joints(stamps, q, dq, urdf_joints, "the CSV", path)
    settings = {"imported_from": str(path), "format": "csv", "joint_map": joint_map}
    return Measured(stamps, q, dq, "csv t column"), settings
