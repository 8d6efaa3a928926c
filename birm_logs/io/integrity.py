"""``check``: validate a log, every finding a ``Problem`` in a ``CheckReport``."""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from birm_logs.errors import LogError
from birm_logs.format.names import MEASURED_OPTIONAL, MEASURED_VECTORS, LogSource
from birm_logs.io.cycle_columns import POSE_WIDTH, NameTable, iter_columns
from birm_logs.io.log_file import LogFile, LostChunk
from birm_logs.io.log_reader import log_run
from birm_logs.mcap.reader import (
    OP_DATA_END,
    McapFile,
)
from planner.planners.cycle_record import RunInfo


# ---------------------------------------------------------------------------------------------
@dataclass
class Problem:
    kind: str  # "corrupt", "schema", "order", "gap", "nan", "run", ...
    message: str

    def __str__(self) -> str:
        return f"{self.kind}: {self.message}"


@dataclass
class CheckReport:
    """What ``check`` found. ``ok`` is True only for a clean log."""

    path: Path
    cycles: int = 0
    chunks: int = 0
    duration_s: float = 0.0
    schema_version: int | None = None
    first_index: int | None = None
    last_index: int | None = None
    problems: list[Problem] = field(default_factory=list)
    lost_chunks: int = 0
    """Chunks that could not be read; ``cycles`` counts the readable cycles of the others."""
    run: RunInfo | None = None
    """The run description, when it could be read (also from a truncated log)."""

    @property
    def ok(self) -> bool:
        return not self.problems

    def summary(self) -> str:
        readable = " readable" if self.lost_chunks or not self.ok else ""
        head = (
            f"{self.path}: {self.cycles}{readable} cycles, {self.chunks} chunks, "
            f"{self.duration_s:.3f} s, schema v{self.schema_version}"
        )
        if self.ok:
            return head + ", clean"
        return head + "".join(f"\n  {p}" for p in self.problems)


_MAX_LISTED = 5


def check(path: str | Path) -> CheckReport:
    """Validate a log: footer, summary and chunk CRCs, data-section CRC, attachment CRCs and
    the run metadata checksum, schema version, strictly increasing ``t``, ``index`` +1 per
    cycle (gaps), time gaps over 1.5 dt, NaN/inf in the float fields. Never raises for a bad
    file: every finding is a ``Problem`` in the report."""
    rep = CheckReport(Path(path))
    try:
        _check(rep)
    except LogError as exc:
        rep.problems.append(Problem(_kind(exc), exc.message))
    return rep


def _kind(exc: LogError) -> str:
    return {
        "SchemaVersionError": "schema",
        "TruncatedLogError": "truncated",
        "NotMcapError": "format",
        "NotBirmLogError": "format",
        "MissingChannelError": "format",
    }.get(type(exc).__name__, "corrupt")


def _check(rep: CheckReport) -> None:
    names = NameTable()
    ts: list[np.ndarray] = []
    idx: list[np.ndarray] = []
    nan_counts: dict[str, int] = {}
    counts: dict[str, list[np.ndarray]] = {name: [] for name in _SHAPED}
    lost: list[LostChunk] = []
    with LogFile(rep.path, lost=lost) as log:
        if log.truncation is not None:
            rep.problems.append(Problem("truncated", log.truncation.message))
        rep.problems += [Problem("corrupt", msg) for msg in log.index_problems]
        rep.schema_version = log.schema_version
        size = log.f.size
        rep.chunks = len(log.summary.chunk_indexes) if log.summary else 0
        for cols in iter_columns(log, names):
            ts.append(cols.scalars["t"])
            idx.append(cols.scalars["index"])
            for name, arr in cols.scalars.items():
                if arr.dtype.kind == "f":
                    bad = ~np.isfinite(arr)
                    if name == "min_clearance":
                        bad = np.isnan(arr)  # +inf means "no pair measured"
                    nan_counts[name] = nan_counts.get(name, 0) + int(bad.sum())
            for name in _SHAPED:
                counts[name].append(np.diff(cols.lists[name][0]))
            for name, (_, vals) in cols.lists.items():
                if vals.dtype.kind == "f":
                    nan_counts[name] = nan_counts.get(name, 0) + int((~np.isfinite(vals)).sum())
        _check_data_crc(log.f, rep)
        stats = log.summary.statistics if log.summary else None
        try:
            run: RunInfo | None = log_run(log)
            run_problem = None
        except LogError as exc:
            run, run_problem = None, exc.message
    t = np.concatenate(ts) if ts else np.zeros(0)
    k = np.concatenate(idx) if idx else np.zeros(0, np.uint64)
    rep.cycles = int(t.size)
    if log.truncated_at is not None:
        lost.append(LostChunk(log.truncated_at, size, "the file ends inside it", rep.cycles))
    rep.lost_chunks = len(lost)
    rep.problems += [Problem("lost", _lost_message(loss, k)) for loss in lost]
    if stats is not None:
        counted = stats.channel_message_counts.get(log.cycle_channel)
        if counted is not None and counted != rep.cycles:
            rep.problems.append(
                Problem(
                    "corrupt", f"statistics count {counted} cycles, the chunks hold {rep.cycles}"
                )
            )
    rep.run = run
    if run_problem is not None:
        rep.problems.append(Problem("run", run_problem))
    if run is not None:
        joined = {k: np.concatenate(v) if v else np.zeros(0, np.int64) for k, v in counts.items()}
        rep.problems += _shape_problems(joined, run)
    dt = run.dt if run is not None else float("nan")
    if t.size:
        rep.duration_s = float(t[-1] - t[0])
        rep.first_index, rep.last_index = int(k[0]), int(k[-1])
        dtt = np.diff(t)
        bad = np.flatnonzero(~(dtt > 0))
        if bad.size:
            rep.problems.append(
                Problem(
                    "order",
                    f"t not strictly increasing at {bad.size} "
                    f"cycles, first at row {int(bad[0]) + 1}",
                )
            )
        dk = np.diff(k.astype(np.int64))
        back = np.flatnonzero(dk <= 0)
        if back.size:
            rep.problems.append(
                Problem(
                    "order",
                    f"index not increasing at {back.size} cycles, first at row {int(back[0]) + 1}",
                )
            )
        gaps = np.flatnonzero(dk > 1)
        if gaps.size:
            listed = ", ".join(f"{int(k[g]) + 1}..{int(k[g + 1]) - 1}" for g in gaps[:_MAX_LISTED])
            rep.problems.append(
                Problem(
                    "gap",
                    f"{int((dk[gaps] - 1).sum())} missing cycle "
                    f"indexes in {gaps.size} gaps: {listed}",
                )
            )
        if dt == dt and dt > 0:
            tg = np.flatnonzero(dtt > 1.5 * dt)
            if tg.size:
                rep.problems.append(
                    Problem(
                        "gap",
                        f"{tg.size} time steps longer than 1.5 dt "
                        f"(first at t={float(t[tg[0]]):.6f})",
                    )
                )
    for name, c in nan_counts.items():
        if c:
            rep.problems.append(Problem("nan", f"{c} non-finite values in {name}"))


_JOINT_VECTORS = ("q", "dq", "dq_cmd", "lower", "upper")
_TASK_VECTORS = ("x", "x_ref", "xdot_ref", "xdot_task")
_SHAPED = (*_JOINT_VECTORS, *_TASK_VECTORS, "base_pose")


def _shape_problems(counts: dict[str, np.ndarray], run: RunInfo) -> list[Problem]:
    """The per-cycle lengths of the vector fields against what the log's kind promises. A log
    of a birm planner has every field at full length in every cycle. A field log has q and dq,
    each of MEASURED_OPTIONAL in every cycle or in none, and no planner field. Any other loop
    (a user's own, recorded with the Recorder) has q and dq and each other field in every cycle
    or in none. A field, when there, has its full length."""
    from planner.planners.registry import planner_names

    n = len(run.limits["q_min"])
    width = {**dict.fromkeys(_JOINT_VECTORS, n), **dict.fromkeys(_TASK_VECTORS, 3)}
    width["base_pose"] = POSE_WIDTH
    field_log = run.source == LogSource.FIELD
    birm_planner = not field_log and run.planner in planner_names()
    problems = []
    for name, c in counts.items():
        if not c.size:
            continue
        if field_log and name not in (*MEASURED_VECTORS, *MEASURED_OPTIONAL):
            if c.any():
                problems.append(Problem("shape", f"a field log carries the planner field {name}"))
            continue
        may_be_absent = name not in MEASURED_VECTORS and not birm_planner
        allowed = [width[name], 0] if may_be_absent and not c.any() else [width[name]]
        bad = np.flatnonzero(~np.isin(c, allowed))
        if bad.size:
            problems.append(
                Problem(
                    "shape",
                    f"{name} has {int(c[bad[0]])} entries, not {width[name]}, in {bad.size} "
                    f"cycles, first at row {int(bad[0])}",
                )
            )
    return problems


def _lost_message(loss: LostChunk, k: np.ndarray) -> str:
    """The byte range of an unreadable chunk and the cycle indexes it took with it, from the
    readable cycles either side."""
    n, before = k.size, loss.cycles_before
    if n == 0:
        which = "no cycle of the log is readable"
    elif before == 0:
        which = f"the cycles before index {int(k[0])} lost"
    elif before >= n:
        which = f"the cycles after index {int(k[-1])} lost"
    else:
        a, b = int(k[before - 1]) + 1, int(k[before]) - 1
        which = f"cycle indexes {a}..{b} lost" if a <= b else "no cycle index missing around it"
    return f"bytes {loss.start}..{loss.end} unreadable ({loss.reason}); {which}"


def _check_data_crc(f: McapFile, rep: CheckReport) -> None:
    """The DataEnd CRC covers every byte before it; find DataEnd just before the summary."""
    footer = f.footer()
    if footer is None or footer.summary_start == 0:
        return
    end = footer.summary_start - 13
    if end < 8:
        return
    rec = f.read_at(end, 13)
    if rec[0] != OP_DATA_END or struct.unpack_from("<Q", rec, 1)[0] != 4:
        rep.problems.append(Problem("corrupt", "no DataEnd record before the summary"))
        return
    (crc,) = struct.unpack_from("<I", rec, 9)
    if crc == 0:
        return
    got = 0
    pos = 0
    while pos < end:
        n = min(8 << 20, end - pos)
        got = zlib.crc32(f.read_at(pos, n), got)
        pos += n
    if got != crc:
        rep.problems.append(Problem("corrupt", "data section fails its CRC"))
