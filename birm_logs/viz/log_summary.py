"""One pass over a log for the report: its compare metrics and a min/max envelope of its
per-cycle series (bounded memory however long the log is; see `birm_logs.viz.report`)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from birm_logs.analysis.metrics import (
    DEFAULT_CHUNK_ROWS,
    ChunkSeries,
    LoggedModel,
    MetricsAccumulator,
    iter_log_chunks,
    iter_series,
    logged_model,
    read_run,
)

FloatArray = NDArray[np.float64]

ENVELOPE_BUCKETS = 4000


@dataclass
class Envelope:
    """Min/max/first of each column over buckets of consecutive cycles, bucket size doubling
    whenever there are more than 2·target buckets (bounded memory, one pass)."""

    target: int = ENVELOPE_BUCKETS
    bucket: int = 1
    first: list[FloatArray] = field(default_factory=list)
    lo: list[FloatArray] = field(default_factory=list)
    hi: list[FloatArray] = field(default_factory=list)
    _pending: FloatArray | None = None
    _count: int = 0

    def add(self, rows: FloatArray) -> None:
        if self._pending is not None and self._pending.size:
            rows = np.vstack([self._pending, rows])
        nb = rows.shape[0] // self.bucket
        if nb:
            full = rows[: nb * self.bucket].reshape(nb, self.bucket, -1)
            self._push(full[:, 0], _nanreduce(np.nanmin, full), _nanreduce(np.nanmax, full))
        self._pending = rows[nb * self.bucket :]
        while self._count > 2 * self.target:
            self._halve()

    def _push(self, first: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        self.first.append(first)
        self.lo.append(lo)
        self.hi.append(hi)
        self._count += first.shape[0]

    def _halve(self) -> None:
        """Merge neighbouring buckets pairwise (an odd last bucket stays as it is: buckets are
        placed by their first cycle's index, so sizes may differ)."""
        f, lo, hi = (np.vstack(a) for a in (self.first, self.lo, self.hi))
        m = f.shape[0] // 2 * 2
        self.first, self.lo, self.hi, self._count = [], [], [], 0
        self._push(f[0:m:2], np.fmin(lo[0:m:2], lo[1:m:2]), np.fmax(hi[0:m:2], hi[1:m:2]))
        if m < f.shape[0]:
            self._push(f[m:], lo[m:], hi[m:])
        self.bucket *= 2

    def arrays(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(first, min, max) per bucket, including the final partial bucket."""
        parts_f, parts_lo, parts_hi = list(self.first), list(self.lo), list(self.hi)
        if self._pending is not None and self._pending.size:
            p = self._pending[None]
            parts_f.append(p[:, 0])
            parts_lo.append(_nanreduce(np.nanmin, p))
            parts_hi.append(_nanreduce(np.nanmax, p))
        if not parts_f:
            return np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0))
        return np.vstack(parts_f), np.vstack(parts_lo), np.vstack(parts_hi)


def _nanreduce(fn: Any, a: FloatArray) -> FloatArray:
    """nanmin/nanmax over axis 1 without the all-NaN-slice warning (such a slice gives NaN)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.asarray(fn(a, axis=1))


@cache
def series_columns(n_joints: int) -> dict[str, int]:
    """The columns the envelope keeps for a robot of n joints -> their position."""
    names = (
        ["index", "t"]
        + [f"{p}_{i}" for p in ("q", "dq", "ddq") for i in range(n_joints)]
        + ["x_0", "x_1", "x_2", "x_ref_0", "x_ref_1", "x_ref_2"]
        + ["kinetic_energy", "tracking_error", "clearance"]
        + [f"base_pose_{i}" for i in range(7)]
    )
    return {name: i for i, name in enumerate(names)}


def _series_rows(s: ChunkSeries) -> FloatArray:
    return np.column_stack(
        [
            s.index.astype(float),
            s.t,
            s.q,
            s.dq,
            s.ddq,
            s.x,
            s.x_ref_now,
            s.kinetic_energy,
            s.tracking_error,
            s.clearance,
            s.pose,
        ]
    )


@dataclass
class LogSummary:
    """What the report needs of one log, from one pass over it."""

    path: Path
    label: str
    model: LoggedModel
    metrics: dict[str, Any]
    first: FloatArray
    lo: FloatArray
    hi: FloatArray
    bucket: int

    def col(self, name: str, which: str = "first") -> FloatArray:
        arr = {"first": self.first, "lo": self.lo, "hi": self.hi}[which]
        return arr[:, series_columns(self.model.n)[name]] if arr.size else np.zeros(0)

    def elapsed(self) -> FloatArray:
        """t − t₀ (s) of each bucket's first cycle: time since the log's first cycle, the axis
        on which logs of any rate and start time line up."""
        t = self.col("t")
        return t - t[0] if t.size else t

    def envelope_xy(self, x_name: str, y_name: str) -> tuple[FloatArray, FloatArray]:
        """A polyline through each bucket's min and max (exact when a bucket is one cycle);
        ``x_name`` ``elapsed`` is t − t₀."""
        x = self.elapsed() if x_name == "elapsed" else self.col(x_name)
        if self.bucket == 1:
            return x, self.col(y_name)
        lo, hi = self.col(y_name, "lo"), self.col(y_name, "hi")
        return np.repeat(x, 2), np.column_stack([lo, hi]).reshape(-1)


def summarize_log(
    path: str | Path, *, chunk_rows: int = DEFAULT_CHUNK_ROWS, buckets: int = ENVELOPE_BUCKETS
) -> LogSummary:
    """One pass over a log: its compare metrics and the envelope of its per-cycle series."""
    info = read_run(path)
    lm = logged_model(info)
    acc = MetricsAccumulator(lm)
    env = Envelope(target=buckets)
    for s, raw in iter_series(lm, iter_log_chunks(path, chunk_rows=chunk_rows)):
        acc.update(s, raw)
        env.add(_series_rows(s))
    first, lo, hi = env.arrays()
    return LogSummary(
        Path(path),
        info.planner or Path(path).stem,  # a log of no birm planner: its file name
        lm,
        acc.result(str(path)),
        first,
        lo,
        hi,
        env.bucket,
    )
