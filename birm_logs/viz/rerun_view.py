"""`birm view`: a log in Rerun (an .rrd file, or a spawned viewer).

Entity tree (world = bridge frame, z up; n joints and their names from the logged URDF, a
prismatic joint's values in metres):

    /world/bridge/<member>                       Mesh3D, static (convex hull of the logged vertices)
    /world/robot                                 Transform3D per cycle: the platform pose
    /world/robot/<link>/…/<link>                 Transform3D per cycle: each joint frame relative to
                                                 its parent (the kinematic tree of the URDF)
    /world/robot/…/<link>/collision/<shape>      Capsules3D, static, in the joint frame (URDF)
    /world/ee/reference, /world/ee/actual        LineStrips3D, static: x_ref(t_k) and FK(q_k) paths
    /world/ee/now                                Points3D per cycle: FK(q_k)
    /plots/q/j1..jn                              q (rad; m for a prismatic joint)
    /plots/dq/jN/{measured,command,lower,upper}  q̇ with the Ω± bands (rad/s; m/s)
    /plots/energy/kinetic                        K = ½ q̇ᵀM(q)q̇ (J), recomputed from the log
    /plots/clearance/{min,d_s}                   recomputed minimum clearance (m) and d_s
    /plots/tracking/error                        ‖x_ref − FK(q)‖ (m)
    /plots/solver/{iterations,solve_time}        solver statistics
    /constraints/…, /log/…, /plots/distance/…,   the active set, status and events as text, pair
    /plots/damper/…, /plots/dq/jN/*_active       distances and damper rows: rerun_constraints.py

Timelines: `time` (the log's t, a duration in s) and `cycle` (the record index). Static data is
logged once; per-cycle data goes in bulk with `send_columns`, one call per entity per chunk of the
log (bounded memory). The blueprint opens on the 3-D scene beside kinetic energy, tracking error
and clearance; the other plots and the text logs are tabs. `rerun_live.RerunLiveSink` logs the
same entities record by record during a simulation. Nothing else in birm_logs imports rerun.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import NDArray

from birm_logs.analysis.metrics import (
    DEFAULT_CHUNK_ROWS,
    NEEDED_COLUMNS,
    ChunkSeries,
    LoggedModel,
    iter_log_chunks,
    iter_series,
    logged_model,
    read_run,
)
from birm_logs.errors import LogError
from birm_logs.viz.rerun_constraints import (
    LIST_COLUMNS,
    ConstraintChunk,
    ConstraintLogger,
    log_events,
)
from birm_logs.viz.rerun_scene import link_paths, log_scene, path_strip, relative_transforms
from planner.robot.model import RobotModel

FloatArray = NDArray[np.float64]

APPLICATION_ID = "birm"
TIMELINE = "time"
SEQUENCE = "cycle"
JOINT_COLORS = (  # Okabe–Ito, colour-blind safe; joint j takes colour j mod 8
    (0, 114, 178),
    (213, 94, 0),
    (0, 158, 115),
    (204, 121, 167),
    (230, 159, 0),
    (86, 180, 233),
    (240, 228, 66),
    (0, 0, 0),
)
JOINT_VECTORS = ("q", "dq", "dq_cmd", "lower", "upper")


def joint_color(j: int) -> tuple[int, int, int]:
    return JOINT_COLORS[j % len(JOINT_COLORS)]


def view_columns(n: int) -> tuple[str, ...]:
    """The `read_cycles` columns the view reads, for a robot of n joints."""
    joints = [f"{p}_{i}" for p in JOINT_VECTORS for i in range(n)]
    return tuple(dict.fromkeys([*NEEDED_COLUMNS, *joints, *LIST_COLUMNS]))


def joint_units(robot: RobotModel, unit: str = "rad", linear: str = "m") -> str:
    """`rad`, or `rad; m for j3` when some joints are prismatic (joint numbers from 1)."""
    lin = [j + 1 for j, kind in enumerate(robot.joint_types) if kind == "prismatic"]
    if not lin:
        return unit
    if len(lin) == robot.n:
        return linear
    return f"{unit}; {linear} for " + ", ".join(f"j{j}" for j in lin)


def blueprint(robot: RobotModel) -> rrb.Blueprint:
    """The 3-D scene beside kinetic energy, tracking error and clearance; below those, tabs
    with the joint plots, the constraint plots and the text logs."""
    q_unit = joint_units(robot)
    dq_unit = joint_units(robot, "rad/s", "m/s")
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/world", name="robot and bridge"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/plots/energy", name="kinetic energy (J)"),
                rrb.TimeSeriesView(origin="/plots/tracking", name="tracking error (m)"),
                rrb.TimeSeriesView(origin="/plots/clearance", name="clearance (m)"),
                rrb.Tabs(
                    rrb.TimeSeriesView(origin="/plots/q", name=f"q ({q_unit})"),
                    rrb.TimeSeriesView(
                        origin="/plots/dq", name=f"q̇, Ω± and active bounds ({dq_unit})"
                    ),
                    rrb.TimeSeriesView(origin="/plots/distance", name="pair distances (m)"),
                    rrb.TimeSeriesView(origin="/plots/damper", name="damper rows A q̇ ≤ b"),
                    rrb.TimeSeriesView(origin="/plots/solver", name="solver"),
                    rrb.TextDocumentView(origin="/constraints", name="status and active set"),
                    rrb.TextLogView(origin="/log", name="status, active set and events"),
                ),
                row_shares=[1, 1, 1, 2],
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=False,
    )


def log_static(rec: rr.RecordingStream, lm: LoggedModel, d_s: float | None = None) -> None:
    """The scene (bridge, capsules) and the series styles (once, static)."""
    log_scene(rec, lm)
    for j, name in enumerate(lm.robot.joint_names):
        color = joint_color(j)
        rec.log(
            f"/plots/q/j{j + 1}",
            rr.SeriesLines(colors=[color], names=[f"q{j + 1} {name}"]),
            static=True,
        )
        for part, width, alpha in (("measured", 1.5, 255), ("command", 1.0, 160)):
            rec.log(
                f"/plots/dq/j{j + 1}/{part}",
                rr.SeriesLines(
                    colors=[(*color, alpha)], widths=[width], names=[f"q̇{j + 1} {part}"]
                ),
                static=True,
            )
        for part in ("lower", "upper"):
            rec.log(
                f"/plots/dq/j{j + 1}/{part}",
                rr.SeriesLines(
                    colors=[(*color, 90)],
                    widths=[0.5],
                    names=[f"Ω{'-' if part == 'lower' else '+'} {j + 1}"],
                ),
                static=True,
            )
    rec.log("/plots/energy/kinetic", rr.SeriesLines(names=["K (J)"]), static=True)
    rec.log("/plots/clearance/min", rr.SeriesLines(names=["min clearance (m)"]), static=True)
    if d_s is not None:
        rec.log(
            "/plots/clearance/d_s", rr.SeriesLines(colors=[(200, 0, 0)], names=["d_s"]), static=True
        )
    rec.log("/plots/tracking/error", rr.SeriesLines(names=["‖x_ref − FK(q)‖ (m)"]), static=True)
    rec.log("/plots/solver/iterations", rr.SeriesLines(names=["iterations"]), static=True)
    rec.log("/plots/solver/solve_time", rr.SeriesLines(names=["solve time (s)"]), static=True)


def _scalar(rec: rr.RecordingStream, path: str, idx: list[Any], values: FloatArray) -> None:
    if not np.isfinite(values).any():
        return  # a field this log does not carry (a measured-only log has no command or band)
    rec.send_columns(
        path, indexes=idx, columns=rr.Scalars.columns(scalars=np.asarray(values, float))
    )


def _send_chunk(
    rec: rr.RecordingStream,
    lm: LoggedModel,
    s: ChunkSeries,
    extra: dict[str, FloatArray],
    iterations: FloatArray,
    solve_time: FloatArray,
    paths: list[str],
) -> int:
    """The per-cycle scene and plots of the chunk's valid cycles; returns how many."""
    ok = s.valid
    if not ok.any():
        return 0
    t = s.t[ok]
    idx = [rr.TimeColumn(TIMELINE, duration=t), rr.TimeColumn(SEQUENCE, sequence=s.index[ok])]
    pose = s.pose[ok]
    rec.send_columns(
        "/world/robot",
        indexes=idx,
        columns=rr.Transform3D.columns(translation=pose[:, :3], quaternion=pose[:, 3:7]),
    )
    trans, rot = relative_transforms(lm.robot, s.joint_H[ok])
    for j, path in enumerate(paths):
        rec.send_columns(
            path,
            indexes=idx,
            columns=rr.Transform3D.columns(translation=trans[:, j], mat3x3=rot[:, j]),
        )
    rec.send_columns("/world/ee/now", indexes=idx, columns=rr.Points3D.columns(positions=s.x[ok]))
    for j in range(lm.robot.n):
        _scalar(rec, f"/plots/q/j{j + 1}", idx, s.q[ok, j])
        _scalar(rec, f"/plots/dq/j{j + 1}/measured", idx, s.dq[ok, j])
        for name in ("command", "lower", "upper"):
            arr = extra.get(name)
            if arr is not None:
                _scalar(rec, f"/plots/dq/j{j + 1}/{name}", idx, arr[ok, j])
    _scalar(rec, "/plots/energy/kinetic", idx, s.kinetic_energy[ok])
    _scalar(rec, "/plots/clearance/min", idx, s.clearance[ok])
    if lm.info.d_s is not None:
        _scalar(rec, "/plots/clearance/d_s", idx, np.full(int(ok.sum()), float(lm.info.d_s)))
    _scalar(rec, "/plots/tracking/error", idx, s.tracking_error[ok])
    _scalar(rec, "/plots/solver/iterations", idx, iterations[ok])
    _scalar(rec, "/plots/solver/solve_time", idx, solve_time[ok])
    return int(ok.sum())


def _open(
    path: str | Path,
    lm: LoggedModel,
    save: str | Path | None,
    spawn: bool,
    recording: rr.RecordingStream | None,
) -> rr.RecordingStream:
    rec = recording or rr.RecordingStream(APPLICATION_ID, recording_id=str(Path(path).name))
    bp = blueprint(lm.robot)
    if save is not None:
        Path(save).parent.mkdir(parents=True, exist_ok=True)
        rec.save(save, default_blueprint=bp)
    elif spawn:
        rec.spawn(default_blueprint=bp)
    return rec


def log_to_rerun(
    path: str | Path,
    save: str | Path | None = None,
    spawn: bool = False,
    *,
    chunk_rows: int = DEFAULT_CHUNK_ROWS,
    recording: rr.RecordingStream | None = None,
) -> rr.RecordingStream:
    """Send a log to Rerun: to an .rrd file (`save`, works headless), to a spawned viewer
    (`spawn`), or to the given `recording`. Returns the recording stream (flushed; after `save`
    it is disconnected, the file complete). Raises `LogError` when the log has no cycle with a
    finite joint state (the recording would hold the scene and nothing per cycle); the caller
    owns the half-written `save` then (`birm view` writes through `atomic_output`)."""
    from birm_logs.io.log_reader import read_events

    info = read_run(path)
    lm = logged_model(info)
    rec = _open(path, lm, save, spawn, recording)
    try:
        rec.send_recording_name(f"{info.planner} · {info.scenario} · {Path(path).name}")
        log_static(rec, lm, info.d_s)
        shown, cycles = _send_cycles(rec, lm, path, chunk_rows)
        if not shown:
            what = "no cycles" if not cycles else f"no cycle with a finite joint state ({cycles})"
            raise LogError(f"nothing to view: the log has {what}", path)
        log_events(rec, read_events(path), timeline=TIMELINE, sequence=SEQUENCE)
        rec.flush()
    finally:
        if save is not None:
            rec.disconnect()  # finishes the .rrd (footer and manifest) now, not at exit
    return rec


def _send_cycles(
    rec: rr.RecordingStream, lm: LoggedModel, path: str | Path, chunk_rows: int
) -> tuple[int, int]:
    """Every cycle of the log, chunk by chunk; (cycles shown in 3-D and plots, cycles read)."""
    n = lm.robot.n
    paths = link_paths(lm.robot)
    constraints = ConstraintLogger(rec, lm.robot.joint_names, timeline=TIMELINE, sequence=SEQUENCE)
    ref: list[FloatArray] = []
    act: list[FloatArray] = []
    step = 1
    frames: list[pd.DataFrame] = []
    shown = cycles = 0

    def remember(chunks_in: Iterator[pd.DataFrame]) -> Iterator[pd.DataFrame]:
        for c in chunks_in:
            if len(c):  # iter_series skips empty chunks
                frames.append(c)
                yield c

    chunks = iter_log_chunks(path, chunk_rows=chunk_rows, columns=view_columns(n))
    for s, raw in iter_series(lm, remember(chunks)):
        df = frames.pop(0)
        cycles += len(df)
        extra = {}
        for name, prefix in (("command", "dq_cmd"), ("lower", "lower"), ("upper", "upper")):
            cols = [f"{prefix}_{i}" for i in range(n)]
            if all(c in df.columns for c in cols):
                extra[name] = df[cols].to_numpy(dtype=float)
        shown += _send_chunk(rec, lm, s, extra, raw.iterations, raw.solve_time, paths)
        constraints.send(ConstraintChunk.from_frame(df, n))
        ref.append(s.x_ref_now[::step])
        act.append(s.x[::step])
        if sum(a.shape[0] for a in act) > 200_000:  # keep the static paths bounded
            ref, act = [path_strip(ref, 100_000)], [path_strip(act, 100_000)]
            step *= 2
    _log_paths(rec, ref, act)
    return shown, cycles


def _log_paths(
    rec: rr.RecordingStream, ref: Sequence[FloatArray], act: Sequence[FloatArray]
) -> None:
    rec.log(
        "/world/ee/reference",
        rr.LineStrips3D([path_strip(list(ref))], colors=[(0, 0, 0)], radii=[0.01]),
        static=True,
    )
    rec.log(
        "/world/ee/actual",
        rr.LineStrips3D([path_strip(list(act))], colors=[(0, 114, 178)], radii=[0.01]),
        static=True,
    )
