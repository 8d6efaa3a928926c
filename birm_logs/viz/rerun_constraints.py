"""What constrained each cycle, in Rerun: the active set (as text, and as markers on the joint's
Ω± band), each robot↔bridge pair's distance and damper row, the solver status by name, and the
log's events.

Entities (n = the logged URDF's joint count; a pair is a robot point and a bridge member):

    /constraints/active                     TextDocument per cycle: status and active set
    /log/status                             TextLog when the status changes (ok INFO, relaxed WARN,
                                            infeasible / error ERROR)
    /log/active                             TextLog when the active set changes
    /log/events                             TextLog per /birm/event record, at its level
    /plots/dq/jN/{lower,upper}_active       SeriesPoints: Ω⁻/Ω⁺ of joint N where that bound is
                                            active (rad/s; m/s for a prismatic joint)
    /plots/distance/<point>/<member>        the pair's distance d (m)
    /plots/damper/<point>/<member>/{a_dq,b} the pair's damper row A_r q̇_cmd ≤ b_r (m/s)
    /plots/damper/<point>/<member>/active   SeriesPoints at b_r where row r is active

The active-set convention is CycleRecord's: i < n lower bound of joint i, n ≤ i < 2n upper bound
of joint i − n, 2n + r damper row r, and row r belongs to distance pair r.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import rerun as rr
from numpy.typing import NDArray

from planner.planners.cycle_record import CycleRecord

FloatArray = NDArray[np.float64]

STATUS_LEVELS = {  # rerun TextLogLevel names; any other status (unknown) is WARN
    "unspecified": "INFO",  # no solver status: a measured-only (field) log
    "ok": "INFO",
    "relaxed": "WARN",
    "infeasible": "ERROR",
    "error": "ERROR",
}
EVENT_LEVELS = {
    "debug": "DEBUG",
    "info": "INFO",
    "warning": "WARN",
    "error": "ERROR",
}
ACTIVE_COLOR = (200, 0, 0)
LIST_COLUMNS = ("a_rows", "b", "distances", "distance_points", "distance_obstacles", "active")


@dataclass
class ConstraintChunk:
    """The constraint fields of consecutive cycles (ragged per cycle, as the log holds them)."""

    t: FloatArray
    index: NDArray[np.int64]
    status: Sequence[str]
    active: Sequence[NDArray[Any]]
    distances: Sequence[FloatArray]
    points: Sequence[Sequence[str]]
    obstacles: Sequence[Sequence[str]]
    a_rows: Sequence[FloatArray]
    """Each cycle's A, flattened row-major (rows × n)."""
    b: Sequence[FloatArray]
    dq_cmd: FloatArray | None
    """(N, n), or None when the log has no command."""
    lower: FloatArray | None
    upper: FloatArray | None

    @classmethod
    def from_frame(cls, df: pd.DataFrame, n: int) -> ConstraintChunk:
        """From a `read_cycles` chunk (list columns absent from the frame count as empty)."""
        rows = len(df)

        def lists(name: str) -> Sequence[Any]:
            if name in df.columns:
                return [np.zeros(0) if v is None else np.asarray(v) for v in df[name].to_numpy()]
            return [np.zeros(0)] * rows

        def mat(prefix: str) -> FloatArray | None:
            cols = [f"{prefix}_{i}" for i in range(n)]
            if all(c in df.columns for c in cols):
                return df[cols].to_numpy(dtype=float)
            return None

        return cls(
            t=df["t"].to_numpy(dtype=float),
            index=df["index"].to_numpy(dtype=np.int64),
            status=[str(s) for s in df["status"].to_numpy()],
            active=lists("active"),
            distances=lists("distances"),
            points=lists("distance_points"),
            obstacles=lists("distance_obstacles"),
            a_rows=lists("a_rows"),
            b=lists("b"),
            dq_cmd=mat("dq_cmd"),
            lower=mat("lower"),
            upper=mat("upper"),
        )

    @classmethod
    def from_record(cls, r: CycleRecord) -> ConstraintChunk:
        n = np.size(r.q)

        def row(v: Any) -> FloatArray | None:  # None: the loop has no such vector
            a = np.asarray(v, dtype=float)
            return a.reshape(1, n) if a.size == n else None

        return cls(
            t=np.array([float(r.t)]),
            index=np.array([int(r.index)], dtype=np.int64),
            status=[str(r.status)],
            active=[np.asarray(r.active, dtype=np.int64)],
            distances=[np.asarray(r.distances, dtype=float)],
            points=[list(r.distance_points)],
            obstacles=[list(r.distance_obstacles)],
            a_rows=[np.asarray(r.a_rows, dtype=float).ravel()],
            b=[np.asarray(r.b, dtype=float)],
            dq_cmd=row(r.dq_cmd),
            lower=row(r.lower),
            upper=row(r.upper),
        )


def _idx(timeline: str, sequence: str, t: FloatArray, index: NDArray[np.int64]) -> list[Any]:
    return [rr.TimeColumn(timeline, duration=t), rr.TimeColumn(sequence, sequence=index)]


class ConstraintLogger:
    """Sends ConstraintChunks of one log, in order, to a recording. Keeps what spans chunks:
    the last status and active set (the text logs record changes) and the series already
    styled (a style is logged, static, the first time a series gets data)."""

    def __init__(
        self,
        rec: rr.RecordingStream,
        joint_names: Sequence[str],
        *,
        timeline: str,
        sequence: str,
    ) -> None:
        self.rec = rec
        self.joint_names = list(joint_names)
        self.n = len(self.joint_names)
        self.timeline = timeline
        self.sequence = sequence
        self._last_status: str | None = None
        self._last_active: str | None = None
        self._styled: set[str] = set()
        self._pair_ids: dict[tuple[str, str], int] = {}
        self._pairs: list[tuple[str, str]] = []
        self.rows = 0

    # -- text ------------------------------------------------------------------------------
    def describe(self, code: int, points: Sequence[str], obstacles: Sequence[str]) -> str:
        """One active constraint in words: `Ω⁺ j5 (joint5)` or `row 3 mast ↔ deck`."""
        n = self.n
        if 0 <= code < 2 * n:
            j = code % n
            return f"Ω{'⁻' if code < n else '⁺'} j{j + 1} ({self.joint_names[j]})"
        r = code - 2 * n
        if 0 <= r < min(len(points), len(obstacles)):
            return f"row {r} {points[r]} ↔ {obstacles[r]}"
        return f"row {r}"

    def active_text(self, c: ConstraintChunk, i: int) -> str:
        codes = [int(a) for a in c.active[i]]
        if not codes:
            return "none"
        return "; ".join(self.describe(a, c.points[i], c.obstacles[i]) for a in codes)

    def _changes(self, values: list[str], last: str | None) -> tuple[NDArray[np.intp], str | None]:
        prev = [last, *values[:-1]]
        at = np.array([k for k, (v, p) in enumerate(zip(values, prev, strict=True)) if v != p])
        return at.astype(np.intp), (values[-1] if values else last)

    def _text_log(
        self, path: str, at: NDArray[np.intp], c: ConstraintChunk, text: list[str], level: list[str]
    ) -> None:
        if at.size:
            self.rec.send_columns(
                path,
                indexes=_idx(self.timeline, self.sequence, c.t[at], c.index[at]),
                columns=rr.TextLog.columns(text=text, level=level),
            )

    # -- per chunk -------------------------------------------------------------------------
    def send(self, c: ConstraintChunk) -> None:
        rows = np.flatnonzero(np.isfinite(c.t))  # a cycle without a time has no place
        if not rows.size:
            return
        if rows.size < c.t.size:
            c = _take(c, rows)
        self.rows += int(c.t.size)
        idx = _idx(self.timeline, self.sequence, c.t, c.index)
        status = list(c.status)
        active = [self.active_text(c, i) for i in range(c.t.size)]
        self.rec.send_columns(
            "/constraints/active",
            indexes=idx,
            columns=rr.TextDocument.columns(
                text=[f"status: {s}\nactive: {a}" for s, a in zip(status, active, strict=True)]
            ),
        )
        at, self._last_status = self._changes(status, self._last_status)
        self._text_log(
            "/log/status",
            at,
            c,
            [f"status {status[k]}" for k in at],
            [STATUS_LEVELS.get(status[k], "WARN") for k in at],
        )
        at, self._last_active = self._changes(active, self._last_active)
        self._text_log(
            "/log/active",
            at,
            c,
            [f"active: {active[k]}" for k in at],
            ["INFO"] * at.size,
        )
        self._send_bands(c)
        self._send_pairs(c)

    def _style(self, path: str, archetype: Any) -> None:
        if path not in self._styled:
            self._styled.add(path)
            self.rec.log(path, archetype, static=True)

    def _points(self, path: str, name: str, c: ConstraintChunk, rows: Any, y: FloatArray) -> None:
        self._style(
            path,
            rr.SeriesPoints(
                colors=[ACTIVE_COLOR], names=[name], markers=["circle"], marker_sizes=[3.0]
            ),
        )
        self.rec.send_columns(
            path,
            indexes=_idx(self.timeline, self.sequence, c.t[rows], c.index[rows]),
            columns=rr.Scalars.columns(scalars=np.asarray(y, dtype=float)),
        )

    def _send_bands(self, c: ConstraintChunk) -> None:
        n = self.n
        counts = np.array([len(a) for a in c.active])
        if not counts.any():
            return
        codes = np.concatenate([np.asarray(a, dtype=np.int64) for a in c.active])
        row_of = np.repeat(np.arange(c.t.size), counts)
        for side, band, offset in (("lower", c.lower, 0), ("upper", c.upper, n)):
            if band is None:
                continue
            for j in range(n):
                rows = np.unique(row_of[codes == offset + j])
                if rows.size:
                    self._points(
                        f"/plots/dq/j{j + 1}/{side}_active",
                        f"Ω{'⁻' if side == 'lower' else '⁺'} {j + 1} active",
                        c,
                        rows,
                        band[rows, j],
                    )

    def _send_pairs(self, c: ConstraintChunk) -> None:
        """Each pair's distance, and its damper row where the cycle has one per pair."""
        n = self.n
        counts = np.array([len(d) for d in c.distances])
        if not counts.any():
            return
        row_of = np.repeat(np.arange(c.t.size), counts)
        pair = np.array(
            [
                self._pair_id(p, o)
                for i in range(c.t.size)
                for p, o in zip(c.points[i], c.obstacles[i], strict=False)
            ],
            dtype=np.intp,
        )
        if pair.size != counts.sum():
            return  # names and distances disagree in length: no pair to attribute them to
        d = np.concatenate([np.asarray(x, dtype=float) for x in c.distances])
        b = np.full(d.size, np.nan)
        a_dq = np.full(d.size, np.nan)
        active = np.zeros(d.size, dtype=bool)
        start = 0
        for i in range(c.t.size):
            k = int(counts[i])
            bi = np.asarray(c.b[i], dtype=float)
            A = np.asarray(c.a_rows[i], dtype=float)
            if bi.size == k and A.size == k * n and c.dq_cmd is not None:
                b[start : start + k] = bi
                a_dq[start : start + k] = A.reshape(k, n) @ c.dq_cmd[i]
                rows = np.asarray(c.active[i], dtype=np.int64) - 2 * n
                active[start + rows[(rows >= 0) & (rows < k)]] = True
            start += k
        for u in np.unique(pair):
            key, label = self._pairs[int(u)]
            mine = pair == u
            sel = np.flatnonzero(mine & np.isfinite(d))
            if sel.size:
                self._series(f"/plots/distance/{key}", f"d {label} (m)", c, row_of[sel], d[sel])
            sel = np.flatnonzero(mine & np.isfinite(b) & np.isfinite(a_dq))
            if not sel.size:
                continue
            base = f"/plots/damper/{key}"
            self._series(f"{base}/a_dq", f"A q̇ {label}", c, row_of[sel], a_dq[sel])
            self._series(f"{base}/b", f"b {label}", c, row_of[sel], b[sel])
            on = sel[active[sel]]
            if on.size:
                self._points(f"{base}/active", f"row active {label}", c, row_of[on], b[on])

    def _pair_id(self, point: str, obstacle: str) -> int:
        """A number per (robot point, member) pair, kept across chunks, with its entity path
        part and label."""
        k = self._pair_ids.get((point, obstacle))
        if k is None:
            k = self._pair_ids[(point, obstacle)] = len(self._pairs)
            esc = rr.escape_entity_path_part
            self._pairs.append((f"{esc(str(point))}/{esc(str(obstacle))}", f"{point} ↔ {obstacle}"))
        return k

    def _series(self, path: str, name: str, c: ConstraintChunk, rows: Any, y: FloatArray) -> None:
        self._style(path, rr.SeriesLines(names=[name]))
        self.rec.send_columns(
            path,
            indexes=_idx(self.timeline, self.sequence, c.t[rows], c.index[rows]),
            columns=rr.Scalars.columns(scalars=np.asarray(y, dtype=float)),
        )


def _take(c: ConstraintChunk, rows: NDArray[np.intp]) -> ConstraintChunk:
    """The cycles ``rows`` of ``c`` (arrays indexed, per-cycle lists picked, None kept)."""
    parts: dict[str, Any] = {}
    for f in dataclasses.fields(c):
        v = getattr(c, f.name)
        if v is None or isinstance(v, np.ndarray):
            parts[f.name] = None if v is None else v[rows]
        else:
            parts[f.name] = [v[int(i)] for i in rows]
    return ConstraintChunk(**parts)


def log_events(
    rec: rr.RecordingStream, events: pd.DataFrame, *, timeline: str, sequence: str
) -> int:
    """The log's /birm/event records (`birm_logs.read_events`) as TextLog at their own time
    and cycle. Returns how many were sent."""
    ev = events[np.isfinite(events["t"].to_numpy(dtype=float))]
    if ev.empty:
        return 0
    rec.send_columns(
        "/log/events",
        indexes=_idx(
            timeline,
            sequence,
            ev["t"].to_numpy(dtype=float),
            ev["index"].to_numpy(dtype=np.int64),
        ),
        columns=rr.TextLog.columns(
            text=[str(x) for x in ev["text"]],
            level=[EVENT_LEVELS.get(str(v), "INFO") for v in ev["level"]],
        ),
    )
    return len(ev)
