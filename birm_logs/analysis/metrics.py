"""The metrics of one logged run behind `birm compare` and `birm report`, computed from the
logged data with the logged model, never from the planner's own claims.

`compare_metrics(path)` (or `compare_frame` / `compare_chunks` on data already read) returns one
dict whose keys, units and order are birm_logs/analysis/metric_spec.py's (undefined values are
None); `MetricsAccumulator` folds the per-cycle series (analysis/series.py) chunk by chunk, so
memory is bounded. The reference for the per-cycle definitions is tests/oracles/metrics.py;
their derivation, conventions and cost: docs/analysis.md.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from birm_logs.analysis import metric_spec
from birm_logs.analysis.logged_model import (
    NEEDED_COLUMNS,
    LoggedModel,
    cols,
    logged_model,
)
from birm_logs.analysis.metric_spec import METRIC_KEYS, joint_key
from birm_logs.analysis.plan_metrics import PlanCounter
from birm_logs.analysis.series import GAP_TOLERANCE, ChunkSeries, RawChunk, iter_series
from planner.planners.cycle_record import RunInfo
from planner.robot.quaternion import quat_to_matrices

__all__ = [
    "DEFAULT_CHUNK_ROWS",
    "METRIC_KEYS",
    "NEEDED_COLUMNS",
    "ChunkSeries",
    "LoggedModel",
    "MetricsAccumulator",
    "cols",
    "compare_chunks",
    "compare_frame",
    "compare_metrics",
    "cycle_series",
    "iter_log_chunks",
    "iter_series",
    "logged_model",
    "quat_to_matrices",
    "read_run",
]
"""Also the names birm_logs/viz imports from here (they live in the modules above)."""

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

VIOLATION_ATOL = 1e-12
VIOLATION_RTOL = 1e-6
DEFAULT_CHUNK_ROWS = 4096


def _over(x: FloatArray, lo: FloatArray, hi: FloatArray) -> BoolArray:
    """Per joint: x outside [lo, hi] by more than VIOLATION_RTOL·max(|lo|, |hi|) + VIOLATION_ATOL
    (the convention of tests/oracles/metrics.py); NaN is never outside."""
    tol = VIOLATION_RTOL * np.maximum(np.abs(lo), np.abs(hi)) + VIOLATION_ATOL
    with np.errstate(invalid="ignore"):
        return np.asarray((x < lo - tol) | (x > hi + tol))


class MetricsAccumulator:
    """Folds ChunkSeries of one log, in order, into the compare metrics."""

    def __init__(self, lm: LoggedModel) -> None:
        self.lm = lm
        self.cycles = 0
        self.nan_cycles = 0
        self.no_reference_cycles = 0  # valid state, no finite x_ref
        self.reference_cycles = 0
        self.solver_cycles = 0  # cycles with a solver status (not "unspecified")
        self.gaps = 0
        self.missing_cycles = 0
        self.t_first = math.nan
        self.t_last = math.nan
        self.ke_sum = 0.0
        self.ke_n = 0
        self.ke_max = -math.inf
        self.ke_int = 0.0
        self.mech = 0.0
        self.err_sq = 0.0
        self.err_n = 0
        self.err_max = -math.inf
        self.clear_min = math.inf
        self.clear_logged_min = math.inf
        self.collisions = 0
        self.viol = {k: 0 for k in ("position", "velocity", "acceleration")}
        self.viol_joint = {k: np.zeros(lm.n, dtype=np.int64) for k in self.viol}
        self.ratio_max = {k: 0.0 for k in ("velocity", "acceleration")}
        self.status: dict[str, int] = {}
        self.iter_sum = 0.0
        self.iter_max = 0.0
        self.solve_times: list[FloatArray] = []
        self._prev_index: int | None = None
        self._prev_t = math.nan

    def update(self, s: ChunkSeries, raw: RawChunk) -> None:
        n = s.t.size
        lim = self.lm.limits
        self.cycles += n
        self.nan_cycles += int((~s.valid).sum())
        self.no_reference_cycles += int((s.valid & ~s.has_reference).sum())
        self.reference_cycles += int(s.has_reference.sum())
        if n:
            if math.isnan(self.t_first):
                self.t_first = float(s.t[0])
            self.t_last = float(s.t[-1])
        # gaps
        idx_prev = np.concatenate(
            [[self._prev_index] if self._prev_index is not None else [], s.index[:-1]]
        ).astype(np.int64)
        idx_cur = s.index[-idx_prev.size :] if idx_prev.size else s.index[:0]
        t_prev = np.concatenate([[self._prev_t] if self._prev_index is not None else [], s.t[:-1]])
        t_cur = s.t[-t_prev.size :] if t_prev.size else s.t[:0]
        jump = idx_cur - idx_prev
        dtt = t_cur - t_prev
        with np.errstate(invalid="ignore"):
            gap = (jump != 1) | ~(np.abs(dtt - self.lm.dt) <= GAP_TOLERANCE * self.lm.dt)
        self.gaps += int(gap.sum())
        self.missing_cycles += int(np.clip(jump - 1, 0, None).sum())
        if n:
            self._prev_index = int(s.index[-1])
            self._prev_t = float(s.t[-1])
        # energy
        ke = s.kinetic_energy
        fin = np.isfinite(ke)
        self.ke_sum += float(ke[fin].sum())
        self.ke_n += int(fin.sum())
        if fin.any():
            self.ke_max = max(self.ke_max, float(ke[fin].max()))
        # rectangle rule over the logged stamps: a cycle's value holds until the next stamp
        # (Δt at the end and across a gap); on uniform stamps Σ K_k Δt, tests/oracles/metrics.py
        self.ke_int += float((ke[fin] * s.hold[fin]).sum())
        ok = s.interval_ok
        self.mech += float((s.mechanical_power[ok] * s.hold[ok]).sum())
        # tracking
        e = s.tracking_error[np.isfinite(s.tracking_error)]
        self.err_sq += float((e * e).sum())
        self.err_n += int(e.size)
        if e.size:
            self.err_max = max(self.err_max, float(e.max()))
        # clearance
        c = s.clearance[np.isfinite(s.clearance) | (s.clearance == np.inf)]
        if c.size:
            self.clear_min = min(self.clear_min, float(c.min()))
        self.collisions += int((s.clearance < 0).sum())
        lc = raw.logged_clearance[~np.isnan(raw.logged_clearance)]
        if lc.size:
            self.clear_logged_min = min(self.clear_logged_min, float(lc.min()))
        # limits
        for kind, over in (
            ("position", _over(s.q, lim.q_min, lim.q_max)),
            ("velocity", _over(s.dq, -lim.dq_max, lim.dq_max)),
            ("acceleration", _over(s.ddq, -lim.ddq_max, lim.ddq_max)),
        ):
            self.viol[kind] += int(over.any(axis=1).sum())
            self.viol_joint[kind] += over.sum(axis=0)
        for kind, x, cap in (("velocity", s.dq, lim.dq_max), ("acceleration", s.ddq, lim.ddq_max)):
            r = np.abs(x) / cap
            r = r[np.isfinite(r)]
            if r.size:
                self.ratio_max[kind] = max(self.ratio_max[kind], float(r.max()))
        # solver: only cycles a solver marked (a measured-only record has no status)
        status = raw.status.astype(str)
        for name, count in zip(*np.unique(status, return_counts=True), strict=True):
            self.status[str(name)] = self.status.get(str(name), 0) + int(count)
        solved = status != "unspecified"
        self.solver_cycles += int(solved.sum())
        it = raw.iterations[solved & np.isfinite(raw.iterations)]
        self.iter_sum += float(it.sum())
        if it.size:
            self.iter_max = max(self.iter_max, float(it.max()))
        self.solve_times.append(raw.solve_time[solved & np.isfinite(raw.solve_time)].copy())

    def result(self, log: str) -> dict[str, Any]:
        info = self.lm.info
        st = np.concatenate(self.solve_times) if self.solve_times else np.zeros(0)

        def fin(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        out: dict[str, Any] = {
            "log": log,
            "planner": info.planner,
            "solver": info.solver,
            "scenario": info.scenario,
            "cycles": self.cycles,
            "duration": fin(self.t_last - self.t_first + self.lm.dt) if self.cycles else 0.0,
            "dt": self.lm.dt,
            "kinetic_energy_mean": fin(self.ke_sum / self.ke_n) if self.ke_n else None,
            "kinetic_energy_max": fin(self.ke_max),
            "kinetic_energy_integral": self.ke_int,
            "mechanical_energy": self.mech,
            "tracking_error_rms": fin(math.sqrt(self.err_sq / self.err_n)) if self.err_n else None,
            "tracking_error_max": fin(self.err_max),
            "tracking_error_reason": self._tracking_reason(),
            "min_clearance": fin(self.clear_min),
            "min_clearance_logged": fin(self.clear_logged_min),
            "collision_cycles": self.collisions,
            "position_violations": self.viol["position"],
            "velocity_violations": self.viol["velocity"],
            "acceleration_violations": self.viol["acceleration"],
            "velocity_limit_ratio_max": self.ratio_max["velocity"],
            "acceleration_limit_ratio_max": self.ratio_max["acceleration"],
            "ok_cycles": self.status.get("ok", 0),
            "relaxed_cycles": self.status.get("relaxed", 0),
            "infeasible_cycles": self.status.get("infeasible", 0),
            "error_cycles": self.status.get("error", 0),
            "solve_time_p50": float(np.percentile(st, 50)) if st.size else None,
            "solve_time_p99": float(np.percentile(st, 99)) if st.size else None,
            "solve_time_max": float(st.max()) if st.size else None,
            "iterations_mean": self.iter_sum / self.solver_cycles if self.solver_cycles else None,
            "iterations_max": int(self.iter_max) if self.solver_cycles else None,
            # a missing x_ref is a NaN cycle only in a log that has a reference at all
            "nan_cycles": self.nan_cycles
            + (self.no_reference_cycles if self.reference_cycles else 0),
            "gaps": self.gaps,
            "missing_cycles": self.missing_cycles,
        }
        for kind in ("position", "velocity", "acceleration"):
            for j in range(self.lm.n):
                out[joint_key(kind, j)] = int(self.viol_joint[kind][j])
        return metric_spec.ordered(out)

    def _tracking_reason(self) -> str | None:
        """Why the tracking error is null (None when it is defined)."""
        if self.err_n:
            return None
        if not self.reference_cycles:
            return "no reference: the log carries no x_ref"
        return "no two consecutive valid cycles (x_ref(t_k) is the previous record's x_ref)"


def frame_chunks(df: pd.DataFrame, rows: int) -> Iterator[pd.DataFrame]:
    for s in range(0, len(df), rows):
        yield df.iloc[s : s + rows]


def compare_frame(
    df: pd.DataFrame, info: RunInfo, log: str = "", *, chunk_rows: int = DEFAULT_CHUNK_ROWS
) -> dict[str, Any]:
    """The compare metrics of an already-read log (columns as `birm_logs.read_cycles`).

    Keys: METRIC_KEYS first, then `solver`, `scenario`, `duration`, `dt`,
    `min_clearance_logged` (the planner's own claim, for cross-checking), `*_limit_ratio_max`,
    `ok_cycles`, `error_cycles`, `solve_time_max`, `nan_cycles`, `gaps`, `missing_cycles` and
    `{position,velocity,acceleration}_violations_0..{n-1}` (one per joint of the log's URDF, 0-based
    as the q_i columns). Undefined values are None (JSON null); `tracking_error_reason` says why
    the tracking error is.
    """
    return compare_chunks(frame_chunks(df, chunk_rows), info, log)


def compare_chunks(chunks: Iterable[pd.DataFrame], info: RunInfo, log: str = "") -> dict[str, Any]:
    """The compare metrics from consecutive DataFrame chunks of one log (bounded memory)."""
    lm = logged_model(info)
    acc = MetricsAccumulator(lm)
    for s, raw in iter_series(lm, chunks):
        acc.update(s, raw)
    return acc.result(log)


def cycle_series(
    df: pd.DataFrame, info: RunInfo, *, chunk_rows: int = DEFAULT_CHUNK_ROWS
) -> pd.DataFrame:
    """Per-cycle series for the figures: index, t, q_i, dq_i, ddq_i (forward difference),
    x_0..2 (FK in the world frame), x_ref_0..2 (x_ref(t_k)), kinetic_energy (J),
    mechanical_power (W), tracking_error (m), clearance (m)."""
    lm = logged_model(info)
    parts = [s.frame() for s, _ in iter_series(lm, frame_chunks(df, chunk_rows))]
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


# ------------------------------------------------------------------------------ from a file
def read_run(path: str | Path) -> RunInfo:
    """The run description of a log (`birm_logs.read_run`)."""
    from birm_logs.io.log_reader import read_run as _read_run

    return _read_run(path)


def iter_log_chunks(
    path: str | Path,
    *,
    chunk_rows: int = DEFAULT_CHUNK_ROWS,
    columns: Sequence[str] = NEEDED_COLUMNS,
) -> Iterator[pd.DataFrame]:
    """Consecutive DataFrame chunks (≤ chunk_rows rows, only `columns`) of a log's cycles,
    streamed from the reader's decoded pieces (`birm_logs.iter_cycles_arrow`, bounded memory).
    A per-joint family `columns` lists (``q_0``, ``dq_cmd_2``, …) is read for all the log's
    joints, however many `columns` names."""
    from birm_logs.io.log_reader import iter_cycles_arrow

    for table in iter_cycles_arrow(path):
        keep = _widened(columns, table.column_names)
        yield from frame_chunks(table.select(keep).to_pandas(), chunk_rows)


def _widened(columns: Sequence[str], present: Sequence[str]) -> list[str]:
    families = {c.rsplit("_", 1)[0] for c in columns if c.rsplit("_", 1)[-1].isdigit()}
    return [
        c
        for c in present
        if c in columns or (c.rsplit("_", 1)[-1].isdigit() and c.rsplit("_", 1)[0] in families)
    ]


def compare_metrics(path: str | Path, *, chunk_rows: int = DEFAULT_CHUNK_ROWS) -> dict[str, Any]:
    """`birm compare` for one log: see compare_frame for the keys; a log with plan fields
    (ke-plan) adds birm_logs.analysis.plan_metrics' keys at the end."""
    info = read_run(path)
    plan = PlanCounter()
    columns = (*NEEDED_COLUMNS, "plan_status")
    chunks = iter_log_chunks(path, chunk_rows=chunk_rows, columns=columns)
    out = compare_chunks((plan.counted(c) for c in chunks), info, str(path))
    if plan.seen:  # a planner with a plan layer (ke-plan): its plan states and re-plans
        from birm_logs.io.log_reader import read_events

        out |= plan.result(read_events(path)["text"])
    return out
