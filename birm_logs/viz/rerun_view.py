"""`birm view`: a log (or a live run) in Rerun.

Entity tree (world = bridge frame, z up; joint 3's values are metres):

    /world/bridge/<member>                       Mesh3D, static (convex hull of the logged vertices)
    /world/robot                                 Transform3D per cycle: the platform pose
    /world/robot/link1/…/link5                   Transform3D per cycle: each joint frame relative to
                                                 its parent (the kinematic tree of the URDF)
    /world/robot/link1/…/linkJ/collision/<shape> Capsules3D, static, in the joint frame (URDF)
    /world/ee/reference, /world/ee/actual        LineStrips3D, static: x_ref(t_k) and FK(q_k) paths
    /world/ee/now                                Points3D per cycle: FK(q_k)
    /plots/q/j1..j5                              q (rad; m for j3)
    /plots/dq/jN/{measured,command,lower,upper}  q̇ with the Ω± bands (rad/s; m/s for j3)
    /plots/energy/kinetic                        K = ½ q̇ᵀM(q)q̇ (J), recomputed from the log
    /plots/clearance/{min,d_s}                   recomputed minimum clearance (m) and d_s
    /plots/tracking/error                        ‖x_ref − FK(q)‖ (m)
    /plots/solver/{iterations,status,solve_time} solver statistics (status code: 1 ok, 2 relaxed,
                                                 3 infeasible, 4 error)

Timelines: `time` (the log's t, a duration in s) and `cycle` (the record index). Static data is
logged once; per-cycle data goes in bulk with `send_columns`, one call per entity per chunk of the
log (bounded memory). `RerunLiveSink` logs the same entities record by record during a simulation.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

from birm_logs.analysis.metrics import (
    DEFAULT_CHUNK_ROWS,
    N_JOINTS,
    NEEDED_COLUMNS,
    ChunkSeries,
    LoggedModel,
    iter_log_chunks,
    iter_series,
    logged_model,
    read_run,
)
from planner.planners.cycle_record import CycleRecord, RunInfo
from planner.robot.model import RobotModel
from planner.world.scenario import Scenario

FloatArray = NDArray[np.float64]

APPLICATION_ID = "birm"
TIMELINE = "time"
SEQUENCE = "cycle"
STATUS_CODE = {"unspecified": 0, "ok": 1, "relaxed": 2, "infeasible": 3, "error": 4}
JOINT_COLORS = ((0, 114, 178), (213, 94, 0), (0, 158, 115), (204, 121, 167), (230, 159, 0))
VIEW_COLUMNS = (
    *NEEDED_COLUMNS,
    *(f"dq_cmd_{i}" for i in range(N_JOINTS)),
    *(f"lower_{i}" for i in range(N_JOINTS)),
    *(f"upper_{i}" for i in range(N_JOINTS)),
)


def link_paths(robot: RobotModel) -> list[str]:
    """Entity path of each joint frame, nested along the kinematic tree (parent joints)."""
    model = robot.model
    paths: list[str] = []
    for j in range(1, robot.n + 1):
        parent = int(model.parents[j])
        child = _child_link_name(robot, j - 1)
        base = "/world/robot" if parent == 0 else paths[parent - 1]
        paths.append(f"{base}/{child}")
    return paths


def _child_link_name(robot: RobotModel, joint_index: int) -> str:
    import xml.etree.ElementTree as ET

    root = ET.fromstring(robot.urdf_text)
    name = robot.joint_names[joint_index]
    for joint in root.iter("joint"):
        if joint.get("name") == name:
            child = joint.find("child")
            if child is not None and child.get("link"):
                return str(child.get("link"))
    return name


def blueprint() -> rrb.Blueprint:
    """The default layout: the 3-D scene beside the time series."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/world", name="robot and bridge"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/plots/q", name="q (rad; m for j3)"),
                rrb.TimeSeriesView(origin="/plots/dq", name="q̇ with Ω± (rad/s; m/s for j3)"),
                rrb.TimeSeriesView(origin="/plots/energy", name="kinetic energy (J)"),
                rrb.Horizontal(
                    rrb.TimeSeriesView(origin="/plots/clearance", name="clearance (m)"),
                    rrb.TimeSeriesView(origin="/plots/tracking", name="tracking error (m)"),
                ),
                rrb.TimeSeriesView(origin="/plots/solver", name="solver"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=False,
    )


def _capsule_pose(a: FloatArray, b: FloatArray) -> tuple[float, FloatArray, FloatArray]:
    """(length, translation, quaternion xyzw) placing a +z capsule on the segment a→b."""
    d = b - a
    length = float(np.linalg.norm(d))
    if length < 1e-12:
        return 0.0, a, np.array([0.0, 0.0, 0.0, 1.0])
    u = d / length
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ u)
    if c < -1.0 + 1e-12:
        return length, a, np.array([1.0, 0.0, 0.0, 0.0])
    axis = np.cross(z, u)
    q = np.array([*axis, 1.0 + c])
    return length, a, q / np.linalg.norm(q)


def log_static(rec: rr.RecordingStream, lm: LoggedModel, d_s: float | None = None) -> None:
    """Bridge polytopes, robot collision capsules and series styles (once, static)."""
    for o in lm.info.obstacles:
        V = np.asarray(o["vertices"], dtype=float)
        try:
            hull = ConvexHull(V)
            tri = hull.simplices.astype(np.uint32)
        except (QhullError, ValueError):
            continue
        rec.log(
            f"/world/bridge/{o['name']}",
            rr.Mesh3D(vertex_positions=V, triangle_indices=tri, albedo_factor=(150, 150, 160, 140)),
            static=True,
        )
    paths = link_paths(lm.robot)
    for s in lm.robot.collision_shapes:
        length, t, quat = _capsule_pose(np.asarray(s.a), np.asarray(s.b))
        rec.log(
            f"{paths[s.joint_index]}/collision/{s.name}",
            rr.Capsules3D(
                lengths=[length],
                radii=[s.radius],
                translations=[t],
                quaternions=[rr.Quaternion(xyzw=quat)],
                colors=[(230, 159, 0, 200)],
            ),
            static=True,
        )
    for j in range(N_JOINTS):
        color = JOINT_COLORS[j]
        rec.log(
            f"/plots/q/j{j + 1}", rr.SeriesLines(colors=[color], names=[f"q{j + 1}"]), static=True
        )
        for name, width, alpha in (("measured", 1.5, 255), ("command", 1.0, 160)):
            rec.log(
                f"/plots/dq/j{j + 1}/{name}",
                rr.SeriesLines(
                    colors=[(*color, alpha)], widths=[width], names=[f"q̇{j + 1} {name}"]
                ),
                static=True,
            )
        for name in ("lower", "upper"):
            rec.log(
                f"/plots/dq/j{j + 1}/{name}",
                rr.SeriesLines(
                    colors=[(*color, 90)],
                    widths=[0.5],
                    names=[f"Ω{'-' if name == 'lower' else '+'} {j + 1}"],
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
    rec.log("/plots/solver/status", rr.SeriesPoints(names=["status code"]), static=True)
    rec.log("/plots/solver/solve_time", rr.SeriesLines(names=["solve time (s)"]), static=True)


def _relative_transforms(robot: RobotModel, H: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Joint frames relative to their parents: (N, n, 3) translations, (N, n, 3, 3) rotations,
    from the base-frame placements H (N, n, 4, 4)."""
    parents = [int(p) for p in robot.model.parents[1 : robot.n + 1]]
    rel = np.empty_like(H)
    for j, parent in enumerate(parents):
        if parent == 0:
            rel[:, j] = H[:, j]
        else:
            P = H[:, parent - 1]
            Rt = np.swapaxes(P[:, :3, :3], 1, 2)
            rel[:, j, :3, :3] = Rt @ H[:, j, :3, :3]
            rel[:, j, :3, 3] = np.einsum("nij,nj->ni", Rt, H[:, j, :3, 3] - P[:, :3, 3])
            rel[:, j, 3] = H[:, j, 3]
    return rel[:, :, :3, 3], rel[:, :, :3, :3]


def _scalar(rec: rr.RecordingStream, path: str, idx: list[Any], values: FloatArray) -> None:
    rec.send_columns(
        path, indexes=idx, columns=rr.Scalars.columns(scalars=np.asarray(values, float))
    )


def _send_chunk(
    rec: rr.RecordingStream,
    lm: LoggedModel,
    s: ChunkSeries,
    extra: dict[str, FloatArray],
    status: Sequence[str],
    iterations: FloatArray,
    solve_time: FloatArray,
    paths: list[str],
) -> None:
    ok = s.valid
    if not ok.any():
        return
    t = s.t[ok]
    idx = [rr.TimeColumn(TIMELINE, duration=t), rr.TimeColumn(SEQUENCE, sequence=s.index[ok])]
    pose = s.pose[ok]
    rec.send_columns(
        "/world/robot",
        indexes=idx,
        columns=rr.Transform3D.columns(translation=pose[:, :3], quaternion=pose[:, 3:7]),
    )
    trans, rot = _relative_transforms(lm.robot, s.joint_H[ok])
    for j, path in enumerate(paths):
        rec.send_columns(
            path,
            indexes=idx,
            columns=rr.Transform3D.columns(translation=trans[:, j], mat3x3=rot[:, j]),
        )
    rec.send_columns("/world/ee/now", indexes=idx, columns=rr.Points3D.columns(positions=s.x[ok]))
    for j in range(N_JOINTS):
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
    codes = np.array([STATUS_CODE.get(str(x), 0) for x in status], dtype=float)
    _scalar(rec, "/plots/solver/status", idx, codes[ok])
    _scalar(rec, "/plots/solver/solve_time", idx, solve_time[ok])


def _path_strip(points: list[FloatArray], max_points: int = 20000) -> FloatArray:
    P = np.vstack(points) if points else np.zeros((0, 3))
    P = P[np.isfinite(P).all(axis=1)]
    step = max(1, P.shape[0] // max_points)
    return P[::step]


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
    it is disconnected, the file complete)."""
    info = read_run(path)
    lm = logged_model(info)
    rec = recording or rr.RecordingStream(APPLICATION_ID, recording_id=str(Path(path).name))
    bp = blueprint()
    if save is not None:
        Path(save).parent.mkdir(parents=True, exist_ok=True)
        rec.save(save, default_blueprint=bp)
    elif spawn:
        rec.spawn(default_blueprint=bp)
    rec.send_recording_name(f"{info.planner} · {info.scenario} · {Path(path).name}")
    log_static(rec, lm, info.d_s)
    paths = link_paths(lm.robot)
    ref: list[FloatArray] = []
    act: list[FloatArray] = []
    step = 1
    chunks = iter_log_chunks(path, chunk_rows=chunk_rows, columns=VIEW_COLUMNS)
    frames: list[Any] = []

    def remember(chunks_in: Any) -> Any:
        for c in chunks_in:
            if len(c):  # iter_series skips empty chunks
                frames.append(c)
                yield c

    for s, raw in iter_series(lm, remember(chunks)):
        df = frames.pop(0)
        extra = {}
        for name, prefix in (("command", "dq_cmd"), ("lower", "lower"), ("upper", "upper")):
            cols = [f"{prefix}_{i}" for i in range(N_JOINTS)]
            if all(c in df.columns for c in cols):
                extra[name] = df[cols].to_numpy(dtype=float)
        _send_chunk(rec, lm, s, extra, list(raw.status), raw.iterations, raw.solve_time, paths)
        ref.append(s.x_ref_now[::step])
        act.append(s.x[::step])
        if sum(a.shape[0] for a in act) > 200_000:  # keep the static paths bounded
            ref, act = [_path_strip(ref, 100_000)], [_path_strip(act, 100_000)]
            step *= 2
    rec.log(
        "/world/ee/reference",
        rr.LineStrips3D([_path_strip(ref)], colors=[(0, 0, 0)], radii=[0.01]),
        static=True,
    )
    rec.log(
        "/world/ee/actual",
        rr.LineStrips3D([_path_strip(act)], colors=[(0, 114, 178)], radii=[0.01]),
        static=True,
    )
    rec.flush()
    if save is not None:
        rec.disconnect()  # finishes the .rrd (footer and manifest) now, not at interpreter exit
    return rec


# ------------------------------------------------------------------------------ live
class RerunLiveSink:
    """A `planner.planners.cycle_record.CycleSink` that streams each cycle to Rerun as the
    controller runs
    (`birm simulate --rerun`): the same entities as `log_to_rerun`, logged record by record.

    Kinetic energy and clearance shown live are the record's own (the planner's) values; the
    recomputed ones are in `birm view` of the finished log.
    """

    def __init__(
        self,
        info: RunInfo,
        *,
        spawn: bool = True,
        save: str | Path | None = None,
        recording: rr.RecordingStream | None = None,
    ) -> None:
        self.lm = logged_model(info)
        self.rec = recording or rr.RecordingStream(APPLICATION_ID)
        self._save = save is not None
        if save is not None:
            self.rec.save(save, default_blueprint=blueprint())
        elif spawn:
            self.rec.spawn(default_blueprint=blueprint())
        self.rec.send_recording_name(f"{info.planner} · {info.scenario} · live")
        log_static(self.rec, self.lm, info.d_s)
        self.paths = link_paths(self.lm.robot)
        self._parents = [int(p) for p in self.lm.robot.model.parents[1 : self.lm.robot.n + 1]]
        self._path: list[FloatArray] = []

    @classmethod
    def for_scenario(
        cls, scenario: Scenario, planner: str, *, spawn: bool = True, save: str | Path | None = None
    ) -> RerunLiveSink:
        """For a `planner.world.scenario.Scenario` and a planner name (what `simulate --rerun`
        has)."""
        from planner.planners.registry import make_planner
        from planner.sim.run_info import run_info_for

        return cls(run_info_for(scenario, make_planner(planner, scenario)), spawn=spawn, save=save)

    def write(self, record: CycleRecord) -> None:
        rec = self.rec
        rec.set_time(TIMELINE, duration=float(record.t))
        rec.set_time(SEQUENCE, sequence=int(record.index))
        pose = np.asarray(record.base_pose, dtype=float)
        rec.log(
            "/world/robot",
            rr.Transform3D(translation=pose[:3], quaternion=rr.Quaternion(xyzw=pose[3:7])),
        )
        robot = self.lm.robot
        q = np.asarray(record.q, dtype=float)
        if np.isfinite(q).all():
            import pinocchio as pin

            pin.forwardKinematics(robot.model, robot.data, q)
            for j, path in enumerate(self.paths):
                M = robot.data.liMi[j + 1]
                rec.log(
                    path,
                    rr.Transform3D(
                        translation=np.asarray(M.translation), mat3x3=np.asarray(M.rotation)
                    ),
                )
        x = np.asarray(record.x, dtype=float)
        rec.log("/world/ee/now", rr.Points3D([x], radii=[0.03]))
        self._path.append(x)
        if len(self._path) % 25 == 0:
            rec.log("/world/ee/actual", rr.LineStrips3D([np.array(self._path)], radii=[0.01]))
        for j in range(min(N_JOINTS, q.size)):
            rec.log(f"/plots/q/j{j + 1}", rr.Scalars(float(q[j])))
            rec.log(f"/plots/dq/j{j + 1}/measured", rr.Scalars(float(record.dq[j])))
            rec.log(f"/plots/dq/j{j + 1}/command", rr.Scalars(float(record.dq_cmd[j])))
            rec.log(f"/plots/dq/j{j + 1}/lower", rr.Scalars(float(record.lower[j])))
            rec.log(f"/plots/dq/j{j + 1}/upper", rr.Scalars(float(record.upper[j])))
        rec.log("/plots/energy/kinetic", rr.Scalars(float(record.kinetic_energy)))
        if np.isfinite(record.min_clearance):
            rec.log("/plots/clearance/min", rr.Scalars(float(record.min_clearance)))
        rec.log("/plots/solver/iterations", rr.Scalars(float(record.iterations)))
        rec.log("/plots/solver/status", rr.Scalars(float(STATUS_CODE.get(record.status, 0))))
        rec.log("/plots/solver/solve_time", rr.Scalars(float(record.solve_time)))

    def close(self) -> None:
        if self._path:
            self.rec.log("/world/ee/actual", rr.LineStrips3D([np.array(self._path)], radii=[0.01]))
        self.rec.flush()
        if self._save:
            self.rec.disconnect()  # finishes the .rrd file
