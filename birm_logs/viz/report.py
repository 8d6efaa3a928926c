"""`birm report`: the paper's Fig. 6(b), 7, 8(b), 8(c) for a set of logs, and the metrics table.

Each log is read once, in chunks (`analysis.iter_log_chunks`); the same pass feeds the compare
metrics and a min/max envelope of the per-cycle series, so memory is bounded however long a log
is. Plots of a log longer than ENVELOPE_BUCKETS cycles draw, for each of ENVELOPE_BUCKETS
consecutive buckets of cycles, the minimum and the maximum of the bucket (so peaks, e.g. a limit
violation, stay visible); the paths of Fig. 6(b) use the first cycle of each bucket. Shorter logs
are drawn cycle by cycle.

Figures are sized for an IEEE column (3.5 in; Fig. 7 spans both columns), 8-pt text, and written
as PNG (300 dpi) and PDF with the Agg backend (no display needed).
"""

from __future__ import annotations

import csv
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

from birm_logs.analysis.metric_spec import REPORT_TABLE
from birm_logs.analysis.metrics import (
    DEFAULT_CHUNK_ROWS,
    N_JOINTS,
    ChunkSeries,
    LoggedModel,
    MetricsAccumulator,
    iter_log_chunks,
    iter_series,
    logged_model,
    quat_to_matrices,
    read_run,
)
from birm_logs.io.outputs import atomic_output, refuse_inputs_as_outputs

FloatArray = NDArray[np.float64]

ENVELOPE_BUCKETS = 4000
COLUMN_WIDTH_IN = 3.5
PAGE_WIDTH_IN = 7.16
ROBOT_INSTANTS = (0.0, 1 / 3, 2 / 3, 1.0)
"""Fractions of the run at which Fig. 6(b) draws the robot (of the first log)."""

JOINT_UNITS = ("rad", "rad", "m", "rad", "rad")
STYLE: Any = {
    "font.size": 8,
    "axes.titlesize": 8,
    "axes.labelsize": 8,
    "legend.fontsize": 7,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "lines.linewidth": 1.0,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "savefig.dpi": 300,
    "pdf.fonttype": 42,
}
PLANNER_COLORS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000")
JOINT_COLORS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00")

TABLE_COLUMNS: tuple[tuple[str, str, float], ...] = REPORT_TABLE
"""The Markdown table's columns (key, header, scale); the CSV has every metric key."""


# ------------------------------------------------------------------------------ envelope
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


# columns the envelope keeps, in order
_SERIES = (
    ["index", "t"]
    + [f"q_{i}" for i in range(N_JOINTS)]
    + [f"dq_{i}" for i in range(N_JOINTS)]
    + [f"ddq_{i}" for i in range(N_JOINTS)]
    + ["x_0", "x_1", "x_2", "x_ref_0", "x_ref_1", "x_ref_2"]
    + ["kinetic_energy", "tracking_error", "clearance"]
    + [f"base_pose_{i}" for i in range(7)]
)
_COL = {name: i for i, name in enumerate(_SERIES)}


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
        return arr[:, _COL[name]] if arr.size else np.zeros(0)

    def envelope_xy(self, x_name: str, y_name: str) -> tuple[FloatArray, FloatArray]:
        """A polyline through each bucket's min and max (exact when a bucket is one cycle)."""
        x = self.col(x_name)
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
        Path(path), info.planner, lm, acc.result(str(path)), first, lo, hi, env.bucket
    )


# ------------------------------------------------------------------------------ figures
FIGURES = ("fig6b_cross_section", "fig7_joints", "fig8b_kinetic_energy", "fig8c_tracking_error")
FIGURE_FORMATS = ("png", "pdf")
TABLES = ("metrics.md", "metrics.csv")


def report_files(out_dir: str | Path) -> list[Path]:
    """Every file `write_report` writes into ``out_dir``."""
    out = Path(out_dir)
    return [out / f"{s}.{e}" for s in FIGURES for e in FIGURE_FORMATS] + [out / t for t in TABLES]


def _save(fig: Figure, out_dir: Path, stem: str) -> list[Path]:
    files = []
    for ext in FIGURE_FORMATS:
        p = out_dir / f"{stem}.{ext}"
        with atomic_output(p) as tmp:
            fig.savefig(tmp, bbox_inches="tight", format=ext)
        files.append(p)
    plt.close(fig)
    return files


def _color(i: int) -> str:
    return PLANNER_COLORS[i % len(PLANNER_COLORS)]


def _section_polygon(vertices: FloatArray) -> FloatArray | None:
    """The (y, z) outline of an obstacle: the convex hull of its vertices projected on y–z."""
    yz = np.asarray(vertices, dtype=float)[:, 1:3]
    try:
        hull = ConvexHull(yz)
    except (QhullError, ValueError):
        return None
    return yz[hull.vertices]


def _robot_segments_world(
    lm: LoggedModel, q: FloatArray, pose: FloatArray
) -> tuple[FloatArray, list[tuple[FloatArray, FloatArray, float]]]:
    """Joint origins + end effector (world, (n + 2, 3) from the base) and the collision capsules
    (a, b, radius) in the world frame, at one configuration."""
    robot = lm.robot
    placements = robot.joint_placements(q)
    x = robot.fk(q)
    R = quat_to_matrices(pose[None, 3:7])[0]
    p = pose[:3]
    chain = np.vstack([np.zeros(3), [t for _, t in placements], x]) @ R.T + p
    caps = []
    for s in robot.collision_shapes:
        Rj, pj = placements[s.joint_index]
        a = R @ (Rj @ s.a + pj) + p
        b = R @ (Rj @ s.b + pj) + p
        caps.append((a, b, s.radius))
    return chain, caps


def fig6b(logs: Sequence[LogSummary]) -> Figure:
    """Bridge cross-section (y–z) with the polytopes, the reference path, each planner's
    end-effector path and the robot of the first log at a few instants."""
    fig, ax = plt.subplots(figsize=(COLUMN_WIDTH_IN, 3.0))
    lm0 = logs[0].model
    for k, o in enumerate(lm0.info.obstacles):
        poly = _section_polygon(np.asarray(o["vertices"], dtype=float))
        if poly is None:
            continue
        ax.fill(
            poly[:, 0],
            poly[:, 1],
            color="0.8",
            ec="0.45",
            lw=0.6,
            zorder=1,
            label="bridge (polytopes)" if k == 0 else None,
        )
    # robot at a few instants (first log)
    first = logs[0]
    view_pts: list[FloatArray] = []
    n_b = first.first.shape[0]
    if n_b:
        for j, frac in enumerate(ROBOT_INSTANTS):
            b = min(n_b - 1, round(frac * (n_b - 1)))
            q = np.array([first.col(f"q_{i}")[b] for i in range(N_JOINTS)])
            pose = np.array([first.col(f"base_pose_{i}")[b] for i in range(7)])
            if not (np.isfinite(q).all() and np.isfinite(pose).all()):
                continue
            chain, caps = _robot_segments_world(lm0, q, pose)
            view_pts.append(chain[:, 1:3])
            shade = 0.25 + 0.5 * j / max(1, len(ROBOT_INSTANTS) - 1)
            for a, bb, r in caps:
                ax.plot(
                    [a[1], bb[1]],
                    [a[2], bb[2]],
                    color=str(shade),
                    alpha=0.35,
                    lw=max(1.0, 72 * 2 * r / 3.0 * 0.35),
                    solid_capstyle="round",
                    zorder=2,
                )
            ax.plot(
                chain[:, 1],
                chain[:, 2],
                "-o",
                color=str(shade),
                ms=1.8,
                lw=0.7,
                zorder=3,
                label=f"{first.label} at t = {first.col('t')[b]:.0f} s"
                if j in (0, len(ROBOT_INSTANTS) - 1)
                else None,
            )
    ref_y, ref_z = first.col("x_ref_1"), first.col("x_ref_2")
    ax.plot(ref_y, ref_z, "k--", lw=1.2, label="reference $x_{ref}$", zorder=4)
    for i, s in enumerate(logs):
        view_pts.append(np.column_stack([s.col("x_1"), s.col("x_2")]))
        ax.plot(
            s.col("x_1"),
            s.col("x_2"),
            color=_color(i),
            lw=0.9,
            label=f"{s.label} (end effector)",
            zorder=5,
        )
    pts = np.vstack([np.column_stack([ref_y, ref_z]), *view_pts])
    pts = pts[np.isfinite(pts).all(axis=1)]
    if pts.size:
        lo, hi = pts.min(axis=0) - 0.4, pts.max(axis=0) + 0.4
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("y (m)")
    ax.set_ylabel("z (m)")
    ax.set_title(f"Fig. 6(b): {lm0.info.scenario} cross-section (y–z)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
    return fig


def _limit_ylim(
    ax: Any, data_lo: float, data_hi: float, limits: Sequence[float], always: bool
) -> None:
    """y-range covering the data and the limit lines within 3× the data's extent (all of them
    when `always`)."""
    ext = max(abs(data_lo), abs(data_hi), 1e-12)
    lo, hi = data_lo, data_hi
    for v in limits:
        if math.isfinite(v) and (always or abs(v) <= 3.0 * ext):
            lo, hi = min(lo, v), max(hi, v)
    pad = 0.08 * max(hi - lo, 1e-12)
    ax.set_ylim(lo - pad, hi + pad)


def fig7(logs: Sequence[LogSummary]) -> Figure:
    """Joint position, velocity and acceleration per planner (one column each), five joints,
    with the logged limits (dashed, joint colours)."""
    ncol = len(logs)
    fig, axes = plt.subplots(
        3, ncol, figsize=(max(PAGE_WIDTH_IN, 1.9 * ncol), 5.2), sharex="col", squeeze=False
    )
    rows = (
        ("q", "position\nq (rad; m for j3)", lambda lm: (lm.limits.q_min, lm.limits.q_max)),
        ("dq", "velocity\nq̇ (rad/s; m/s for j3)", lambda lm: (-lm.limits.dq_max, lm.limits.dq_max)),
        (
            "ddq",
            "acceleration\nq̈ (rad/s²; m/s² for j3)",
            lambda lm: (-lm.limits.ddq_max, lm.limits.ddq_max),
        ),
    )
    for c, s in enumerate(logs):
        for r, (name, ylabel, lims) in enumerate(rows):
            ax = axes[r, c]
            lo_all, hi_all = math.inf, -math.inf
            lo_lim, hi_lim = lims(s.model)
            for j in range(N_JOINTS):
                x, y = s.envelope_xy("t", f"{name}_{j}")
                ax.plot(x, y, color=JOINT_COLORS[j], lw=0.8, label=f"joint {j + 1}")
                fin = y[np.isfinite(y)]
                if fin.size:
                    lo_all, hi_all = min(lo_all, float(fin.min())), max(hi_all, float(fin.max()))
            drawn: set[float] = set()
            for j in range(N_JOINTS):
                for v in (lo_lim[j], hi_lim[j]):
                    key = round(float(v), 12)
                    ls = (0, (4, 2)) if key not in drawn else (2, (4, 2))
                    drawn.add(key)
                    ax.axhline(v, color=JOINT_COLORS[j], ls=ls, lw=0.6, alpha=0.8)
            if math.isfinite(lo_all):
                _limit_ylim(ax, lo_all, hi_all, [*lo_lim, *hi_lim], always=name == "ddq")
            if c == 0:
                ax.set_ylabel(ylabel)
            if r == 0:
                ax.set_title(s.label)
            if r == 2:
                ax.set_xlabel("t (s)")
            ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3))
    handles, labels = axes[0, 0].get_legend_handles_labels()
    handles.append(matplotlib.lines.Line2D([], [], color="0.3", ls=(0, (4, 2)), lw=0.6))
    labels.append("limit (off-scale ones not shown)")
    fig.legend(
        handles, labels, loc="lower center", ncol=6, frameon=False, bbox_to_anchor=(0.5, -0.01)
    )
    fig.suptitle("Fig. 7: joint position, velocity and acceleration (measured)", y=0.995)
    fig.tight_layout(rect=(0, 0.04, 1, 0.98))
    return fig


def _series_fig(
    logs: Sequence[LogSummary], name: str, ylabel: str, title: str, scale: float = 1.0
) -> Figure:
    fig, ax = plt.subplots(figsize=(COLUMN_WIDTH_IN, 2.4))
    positive = []
    for i, s in enumerate(logs):
        x, y = s.envelope_xy("index", name)
        ax.plot(x, y * scale, color=_color(i), lw=0.8, label=s.label)
        fin = y[np.isfinite(y) & (y > 0)]
        if fin.size:
            positive.append(float(np.median(fin)))
    if len(positive) > 1 and max(positive) / max(min(positive), 1e-300) > 30:
        ax.set_yscale("log")
    ax.set_xlabel("discrete point index k")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(loc="best", framealpha=0.85)
    return fig


def fig8b(logs: Sequence[LogSummary]) -> Figure:
    return _series_fig(
        logs, "kinetic_energy", "kinetic energy K (J)", "Fig. 8(b): kinetic energy ½ q̇ᵀM(q)q̇"
    )


def fig8c(logs: Sequence[LogSummary]) -> Figure:
    return _series_fig(
        logs,
        "tracking_error",
        "tracking error (mm)",
        "Fig. 8(c): end-effector tracking error ‖x_ref − FK(q)‖",
        scale=1e3,
    )


# ------------------------------------------------------------------------------ tables
def _fmt(value: Any, scale: float) -> str:
    if value is None:
        return "–"
    if isinstance(value, bool) or (isinstance(value, int) and scale == 1.0):
        return str(value)
    if isinstance(value, int | float):
        return f"{float(value) * scale:.4g}"
    return str(value)


def metrics_markdown(rows: Sequence[dict[str, Any]]) -> str:
    header = "| " + " | ".join(h for _, h, _ in TABLE_COLUMNS) + " |"
    sep = "|" + "|".join("---" if k == "planner" else "---:" for k, _, _ in TABLE_COLUMNS) + "|"
    lines = [header, sep]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r.get(k), sc) for k, _, sc in TABLE_COLUMNS) + " |")
    notes = (
        "\nComputed from the logged measured joint data with the logged model and limits "
        "(birm_logs.analysis.metrics). Logs: "
        + ", ".join(f"`{Path(str(r['log'])).name}`" for r in rows)
        + ".\n"
    )
    return "\n".join(lines) + "\n" + notes


def write_metrics_csv(rows: Sequence[dict[str, Any]], path: Path) -> None:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})


def _labels(summaries: list[LogSummary]) -> None:
    names = [s.label for s in summaries]
    for s in summaries:
        if names.count(s.label) > 1:
            s.label = f"{s.label} ({s.path.stem})"


def write_report(
    paths: Sequence[str | Path], out_dir: str | Path, *, chunk_rows: int = DEFAULT_CHUNK_ROWS
) -> list[Path]:
    """Fig. 6(b), 7, 8(b), 8(c) (PNG + PDF) and metrics.md / metrics.csv for `paths` into
    `out_dir` (created). Returns the written files."""
    if not paths:
        raise ValueError("write_report needs at least one log")
    out = Path(out_dir)
    refuse_inputs_as_outputs(paths, report_files(out))
    out.mkdir(parents=True, exist_ok=True)
    summaries = [summarize_log(p, chunk_rows=chunk_rows) for p in paths]
    _labels(summaries)
    files: list[Path] = []
    with plt.rc_context(STYLE):
        for stem, draw in zip(FIGURES, (fig6b, fig7, fig8b, fig8c), strict=True):
            files += _save(draw(summaries), out, stem)
    rows = [s.metrics for s in summaries]
    md = out / TABLES[0]
    with atomic_output(md) as tmp:
        tmp.write_text(metrics_markdown(rows), encoding="utf-8")
    csv_path = out / TABLES[1]
    with atomic_output(csv_path) as tmp:
        write_metrics_csv(rows, tmp)
    return [*files, md, csv_path]
