"""The paper's Fig. 6(b), 7, 8(b), 8(c) drawn from `LogSummary` objects.

Sized for an IEEE column (3.5 in; Fig. 7 spans both columns), 8-pt text, and written as PNG
(300 dpi) and PDF with the Agg backend (no display needed).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from scipy.spatial import ConvexHull, QhullError

from birm_logs.analysis.metrics import LoggedModel, quat_to_matrices
from birm_logs.io.outputs import atomic_output
from birm_logs.viz.log_summary import FloatArray, LogSummary

COLUMN_WIDTH_IN = 3.5
PAGE_WIDTH_IN = 7.16
ROBOT_INSTANTS = (0.0, 1 / 3, 2 / 3, 1.0)
"""Fractions of the run at which Fig. 6(b) draws the robot (of the first log)."""

X_AXES = ("time", "index")
"""`time`: t − t₀ in seconds (default; logs of any rate line up); `index`: the paper's discrete
point index k."""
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
JOINT_COLORS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000")
TIME_LABEL = "t − t₀ (s)"


def _joint_color(j: int) -> str:
    return JOINT_COLORS[j % len(JOINT_COLORS)]


def _unit_label(symbol: str, lm: LoggedModel, rad: str, m: str) -> str:
    """e.g. "q (rad; m for lift)": the unit of a revolute joint, and of any prismatic one."""
    linear = [
        n for n, t in zip(lm.joint_names, lm.robot.joint_types, strict=True) if t == "prismatic"
    ]
    if not linear:
        return f"{symbol} ({rad})"
    if len(linear) == lm.n:
        return f"{symbol} ({m})"
    return f"{symbol} ({rad}; {m} for {', '.join(linear)})"


FIGURES = ("fig6b_cross_section", "fig7_joints", "fig8b_kinetic_energy", "fig8c_tracking_error")
FIGURE_FORMATS = ("png", "pdf")


def write_figures(
    summaries: Sequence[LogSummary], out_dir: Path, *, x_axis: str = "time"
) -> list[Path]:
    """Every figure of ``FIGURES`` for ``summaries``, as PNG and PDF in ``out_dir``; the time
    series against ``x_axis`` (one of X_AXES)."""
    if x_axis not in X_AXES:
        raise ValueError(f"x_axis must be one of {', '.join(X_AXES)}, not {x_axis!r}")
    files: list[Path] = []
    with plt.rc_context(STYLE):
        figs = (fig6b(summaries), fig7(summaries, x_axis), fig8b(summaries, x_axis))
        for stem, fig in zip(FIGURES, (*figs, fig8c(summaries, x_axis)), strict=True):
            files += _save(fig, out_dir, stem)
    return files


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
            q = np.array([first.col(f"q_{i}")[b] for i in range(lm0.n)])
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
                label=f"{first.label} at t − t₀ = {first.elapsed()[b]:.0f} s"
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


def _x(s: LogSummary, x_axis: str, y_name: str) -> tuple[FloatArray, FloatArray]:
    return s.envelope_xy("elapsed" if x_axis == "time" else "index", y_name)


def _x_label(x_axis: str) -> str:
    return TIME_LABEL if x_axis == "time" else "discrete point index k"


def fig7(logs: Sequence[LogSummary], x_axis: str = "time") -> Figure:
    """Joint position, velocity and acceleration per planner (one column each), every joint of
    the logged URDF, with the logged limits (dashed, joint colours)."""
    ncol = len(logs)
    fig, axes = plt.subplots(
        3, ncol, figsize=(max(PAGE_WIDTH_IN, 1.9 * ncol), 5.2), sharex="col", squeeze=False
    )
    lm0 = logs[0].model
    rows = (
        (
            "q",
            "position\n" + _unit_label("q", lm0, "rad", "m"),
            lambda lm: (lm.limits.q_min, lm.limits.q_max),
        ),
        (
            "dq",
            "velocity\n" + _unit_label("q̇", lm0, "rad/s", "m/s"),
            lambda lm: (-lm.limits.dq_max, lm.limits.dq_max),
        ),
        (
            "ddq",
            "acceleration\n" + _unit_label("q̈", lm0, "rad/s²", "m/s²"),
            lambda lm: (-lm.limits.ddq_max, lm.limits.ddq_max),
        ),
    )
    for c, s in enumerate(logs):
        for r, (name, ylabel, lims) in enumerate(rows):
            ax = axes[r, c]
            lo_all, hi_all = math.inf, -math.inf
            lo_lim, hi_lim = lims(s.model)
            names = s.model.joint_names
            for j in range(s.model.n):
                x, y = _x(s, x_axis, f"{name}_{j}")
                ax.plot(x, y, color=_joint_color(j), lw=0.8, label=f"{j}: {names[j]}")
                fin = y[np.isfinite(y)]
                if fin.size:
                    lo_all, hi_all = min(lo_all, float(fin.min())), max(hi_all, float(fin.max()))
            drawn: set[float] = set()
            for j in range(s.model.n):
                for v in (lo_lim[j], hi_lim[j]):
                    key = round(float(v), 12)
                    ls = (0, (4, 2)) if key not in drawn else (2, (4, 2))
                    drawn.add(key)
                    ax.axhline(v, color=_joint_color(j), ls=ls, lw=0.6, alpha=0.8)
            if math.isfinite(lo_all):
                _limit_ylim(ax, lo_all, hi_all, [*lo_lim, *hi_lim], always=name == "ddq")
            if c == 0:
                ax.set_ylabel(ylabel)
            if r == 0:
                ax.set_title(s.label)
            if r == 2:
                ax.set_xlabel(_x_label(x_axis))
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
    logs: Sequence[LogSummary],
    name: str,
    ylabel: str,
    title: str,
    x_axis: str,
    scale: float = 1.0,
) -> Figure:
    fig, ax = plt.subplots(figsize=(COLUMN_WIDTH_IN, 2.4))
    positive = []
    for i, s in enumerate(logs):
        x, y = _x(s, x_axis, name)
        reason = s.metrics.get(f"{name}_reason")  # e.g. no reference logged: nothing to draw
        label = f"{s.label} (none: {reason})" if reason else s.label
        ax.plot(x, y * scale, color=_color(i), lw=0.8, label=label)
        fin = y[np.isfinite(y) & (y > 0)]
        if fin.size:
            positive.append(float(np.median(fin)))
    if len(positive) > 1 and max(positive) / max(min(positive), 1e-300) > 30:
        ax.set_yscale("log")
    ax.set_xlabel(_x_label(x_axis))
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(loc="best", framealpha=0.85)
    return fig


def fig8b(logs: Sequence[LogSummary], x_axis: str = "time") -> Figure:
    return _series_fig(
        logs,
        "kinetic_energy",
        "kinetic energy K (J)",
        "Fig. 8(b): kinetic energy ½ q̇ᵀM(q)q̇",
        x_axis,
    )


def fig8c(logs: Sequence[LogSummary], x_axis: str = "time") -> Figure:
    return _series_fig(
        logs,
        "tracking_error",
        "tracking error (mm)",
        "Fig. 8(c): end-effector tracking error ‖x_ref − FK(q)‖",
        x_axis,
        scale=1e3,
    )
