"""The analysis behind `birm compare` and `birm report`: metrics of one logged run, computed from
the logged data with the logged model, never from the planner's own claims.

What each metric is (SI units; joint 3 is prismatic, so its rad ↔ m):

- kinetic energy K_k = ½ q̇_kᵀ M(q_k) q̇_k from the *measured* q_k, q̇_k and the URDF the log
  carries (eq. 7a, Fig. 8b). `kinetic_energy_integral` = Σ_k K_k Δt (J·s).
- mechanical energy Σ_k Σ_i |τ_ik q̇_ik| Δt (J), τ_k = RNEA(q_k, q̇_k, q̈_k) of the logged model
  (gravity along −z of the robot base), q̈_k = (q̇_{k+1} − q̇_k) / (t_{k+1} − t_k) (forward
  differences of the measured q̇, the quantity eq. 11c bounds; the last cycle has none).
  Integrals use the rectangle rule over the log's Δt (each cycle's value holds for its period, as
  the commands do) — the conventions of `planner.sim.metrics`, whose `kinetic_energy_series` this
  module calls, so `birm compare` and the baseline comparison agree.
- tracking error e_k = ‖x_ref(t_k) − FK(q_k)‖ in the world frame, FK from the logged model and
  moved by the logged platform pose (Fig. 8c). A cycle's record holds x_ref(t_{k+1}) (the target
  of its command), so x_ref(t_k) is the previous record's x_ref: the error of cycle k is the
  distance between where the arm is at t_k and where the previous cycle asked it to be at t_k.
  Undefined (NaN, left out of the statistics) for the first cycle and after a gap.
- clearance: the exact signed distance, recomputed for every cycle (no subsampling), from each
  URDF collision capsule/sphere (`RobotModel.collision_shapes`) under FK(q_k) and the logged
  platform pose to each logged obstacle polytope (`planner.geometry.polytope_distance`, exact
  H-rep/edge
  enumeration, vectorised over cycles); `min_clearance` is the minimum over cycles and pairs,
  `collision_cycles` counts cycles whose clearance is < 0.
- limit violations, counted per cycle (a cycle counts once however many joints leave the limit)
  and per joint (`*_violations_j1..j5`), against the *logged* limits: position q ∉ [q_min, q_max];
  velocity |q̇| > q̇_max (measured q̇); acceleration |q̈_k| > q̈_max with the forward difference
  above (counted at cycle k; undefined for the last cycle). Across a gap the difference is the
  mean acceleration over the gap, a lower bound on the peak, so a violation reported there is
  real. Tolerance: a value counts as outside when it passes the limit by more than
  VIOLATION_RTOL·max(|lo|, |hi|) + VIOLATION_ATOL = 1e-6 of the limit + 1e-12 (round-off at an
  active bound; the convention of `planner.sim.metrics.limit_violations`).
- solver statistics from the logged status, iterations and solve time.

Missing data: a cycle with a non-finite q, q̇, x_ref or platform pose (`nan_cycles`) is left out
of every per-cycle statistic; an integral interval touching such a cycle is left out (so the
integrals cover the valid data only). `gaps` counts places where the cycle index jumps by more
than 1 or the time step is not within 50 % of Δt; `missing_cycles` the cycles the index skips.
A time step ≤ 0 makes its interval invalid (not integrated, no acceleration).

Cost: one pass; per cycle one pinocchio forward kinematics (+ the end-effector frame), one CRBA
(M) and one RNEA (τ); the rest is numpy over chunks of cycles. Memory:
O(chunk) plus 8 bytes per cycle for the exact solve-time percentiles.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pinocchio as pin
from numpy.typing import NDArray

from planner.geometry.polytope_distance import (
    ConvexPolytope,
    PolytopeSet,
    capsules_polytopes_distance,
)
from planner.planners.cycle_record import RunInfo
from planner.robot.model import JointLimits, RobotModel
from planner.sim import metrics

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

N_JOINTS = 5
VIOLATION_ATOL = 1e-12
VIOLATION_RTOL = 1e-6
GAP_TOLERANCE = 0.5
"""A time step outside (1 ± GAP_TOLERANCE)·Δt, or an index jump ≠ 1, is a gap."""
DEFAULT_CHUNK_ROWS = 4096
_DISTANCE_ROWS = 1024
"""Cycles per vectorised distance call (bounds the (cycles × shapes × polytopes × features)
intermediates to a few tens of MB)."""

STATUS_CODES = {0: "unspecified", 1: "ok", 2: "relaxed", 3: "infeasible", 4: "error"}

METRIC_KEYS: tuple[str, ...] = (
    "log",
    "planner",
    "cycles",
    "kinetic_energy_mean",
    "kinetic_energy_max",
    "kinetic_energy_integral",
    "mechanical_energy",
    "tracking_error_rms",
    "tracking_error_max",
    "min_clearance",
    "collision_cycles",
    "position_violations",
    "velocity_violations",
    "acceleration_violations",
    "infeasible_cycles",
    "relaxed_cycles",
    "solve_time_p50",
    "solve_time_p99",
    "iterations_mean",
    "iterations_max",
)
"""The keys DESIGN.md promises for `birm compare --json` (more follow them, see compare_frame)."""


def _cols(prefix: str, n: int) -> list[str]:
    return [f"{prefix}_{i}" for i in range(n)]


Q_COLS = _cols("q", N_JOINTS)
DQ_COLS = _cols("dq", N_JOINTS)
XREF_COLS = _cols("x_ref", 3)
POSE_COLS = _cols("base_pose", 7)
NEEDED_COLUMNS: tuple[str, ...] = (
    "t",
    "index",
    *Q_COLS,
    *DQ_COLS,
    *XREF_COLS,
    *POSE_COLS,
    "status",
    "iterations",
    "solve_time",
    "min_clearance",
)
"""The columns the analysis reads (a reader may load only these)."""


# ------------------------------------------------------------------------------ the model
@dataclass
class LoggedModel:
    """What the log carries once, ready for computation: the robot, the limits, the bridge."""

    robot: RobotModel
    limits: JointLimits
    obstacles: PolytopeSet | None
    dt: float
    info: RunInfo
    shape_joint: NDArray[np.intp] = field(init=False)
    shape_a: FloatArray = field(init=False)
    shape_b: FloatArray = field(init=False)
    shape_radius: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        shapes = self.robot.collision_shapes
        self.shape_joint = np.array([s.joint_index for s in shapes], dtype=np.intp)
        self.shape_a = np.array([s.a for s in shapes], dtype=float).reshape(-1, 3)
        self.shape_b = np.array([s.b for s in shapes], dtype=float).reshape(-1, 3)
        self.shape_radius = np.array([s.radius for s in shapes], dtype=float)

    @property
    def shape_names(self) -> list[str]:
        return [s.name for s in self.robot.collision_shapes]


def logged_model(info: RunInfo) -> LoggedModel:
    """Build the robot (the log's URDF and end-effector frame), limits and obstacles of a log."""
    robot = RobotModel(info.urdf, info.ee_frame)
    limits = JointLimits.from_dict(info.limits)
    polys = [
        ConvexPolytope(str(o["name"]), np.asarray(o["vertices"], dtype=float))
        for o in info.obstacles
    ]
    return LoggedModel(robot, limits, PolytopeSet(polys) if polys else None, float(info.dt), info)


def quat_to_matrices(qxyzw: FloatArray) -> FloatArray:
    """(N, 4) quaternions xyzw → (N, 3, 3) rotation matrices
    (planner.robot.frames.quat_to_matrix)."""
    x, y, z, w = (qxyzw[:, i] for i in range(4))
    R = np.empty((qxyzw.shape[0], 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - z * w)
    R[:, 0, 2] = 2 * (x * z + y * w)
    R[:, 1, 0] = 2 * (x * y + z * w)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - x * w)
    R[:, 2, 0] = 2 * (x * z - y * w)
    R[:, 2, 1] = 2 * (y * z + x * w)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def shape_segments_world(
    lm: LoggedModel, joint_H: FloatArray, base_pose: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Capsule axis end points (N, S, 3) in the world frame from the joint placements
    `joint_H` (N, n, 4, 4) in the base frame and the platform poses (N, 7)."""
    H = joint_H[:, lm.shape_joint]  # (N, S, 4, 4)
    R, p = H[..., :3, :3], H[..., :3, 3]
    a = np.einsum("nsij,sj->nsi", R, lm.shape_a) + p
    b = np.einsum("nsij,sj->nsi", R, lm.shape_b) + p
    Rb = quat_to_matrices(base_pose[:, 3:7])
    pb = base_pose[:, None, :3]
    return np.einsum("nij,nsj->nsi", Rb, a) + pb, np.einsum("nij,nsj->nsi", Rb, b) + pb


def clearance_pairs(lm: LoggedModel, joint_H: FloatArray, base_pose: FloatArray) -> FloatArray:
    """Signed distances (N, S, P) of every robot shape to every obstacle (m)."""
    n = joint_H.shape[0]
    S = lm.shape_radius.size
    if lm.obstacles is None or S == 0:
        return np.full((n, S, 0), np.inf)
    P = len(lm.obstacles)
    out = np.empty((n, S, P))
    for s in range(0, n, _DISTANCE_ROWS):
        e = min(n, s + _DISTANCE_ROWS)
        A, B = shape_segments_world(lm, joint_H[s:e], base_pose[s:e])
        res = capsules_polytopes_distance(
            A.reshape(-1, 3), B.reshape(-1, 3), np.tile(lm.shape_radius, e - s), lm.obstacles
        )
        out[s:e] = res.distance.reshape(e - s, S, P)
    return out


def _lower_bounds(A: FloatArray, B: FloatArray, r: FloatArray, poly: ConvexPolytope) -> FloatArray:
    """A cheap lower bound (Q,) on the signed capsule–polytope distance: the largest, over the
    facet planes nᵀx ≤ b, of the smaller end-point value of nᵀx − b (a linear function's minimum
    over a segment is at an end point), minus the radius. It also bounds a penetration from
    below, since the exact depth is at most the support in a facet direction."""
    N, off = poly.facet_normals, poly.facet_offsets
    if not N.shape[0]:
        return np.full(A.shape[0], -np.inf)
    return np.asarray(np.minimum(A @ N.T - off, B @ N.T - off).max(axis=1) - r)


_PRUNE_SLACK = 1e-9
"""m: a pair is computed exactly unless its lower bound exceeds the cycle's best upper bound by
more than this (round-off guard; the pruning never changes the result)."""


def _exact_pairs(
    A: FloatArray,
    B: FloatArray,
    r: FloatArray,
    polys: Sequence[ConvexPolytope],
    todo: BoolArray,
    exact: FloatArray,
) -> None:
    """Fill exact[c, s·P + j] for the marked (cycle c, shape s, polytope j) pairs."""
    m, SP = todo.shape
    P = len(polys)
    S = SP // P
    t3 = todo.reshape(m, S, P)
    e3 = exact.reshape(m, S, P)
    for j, poly in enumerate(polys):
        c, sh = np.nonzero(t3[:, :, j])
        if c.size:
            k = c * S + sh
            res = capsules_polytopes_distance(A[k], B[k], r[k], [poly])
            e3[c, sh, j] = res.distance[:, 0]


def min_clearance(lm: LoggedModel, joint_H: FloatArray, base_pose: FloatArray) -> FloatArray:
    """Exact per-cycle minimum (N,) over all shape × obstacle pairs of the signed distance (m).

    Equal to the minimum of `clearance_pairs`, computed faster: pairs whose cheap lower bound
    (facet planes) exceeds the exact distance of the cycle's most promising pair cannot be the
    minimum and are skipped; the others get the exact `planner.geometry.polytope_distance` capsule
    computation.
    inf when nothing can be measured.
    """
    n = joint_H.shape[0]
    S = lm.shape_radius.size
    if lm.obstacles is None or S == 0 or n == 0:
        return np.full(n, np.inf)
    polys = lm.obstacles.polytopes
    out = np.empty(n)
    for s0 in range(0, n, _DISTANCE_ROWS):
        e0 = min(n, s0 + _DISTANCE_ROWS)
        m = e0 - s0
        A, B = shape_segments_world(lm, joint_H[s0:e0], base_pose[s0:e0])
        A, B = A.reshape(-1, 3), B.reshape(-1, 3)
        r = np.tile(lm.shape_radius, m)
        P = len(polys)
        lb = np.stack([_lower_bounds(A, B, r, poly) for poly in polys], axis=1).reshape(m, S * P)
        exact = np.full((m, S * P), np.inf)
        # the pair with the smallest lower bound, computed exactly, bounds the minimum from above
        first = np.argmin(lb, axis=1)
        todo = np.zeros((m, S * P), dtype=bool)
        todo[np.arange(m), first] = True
        _exact_pairs(A, B, r, polys, todo, exact)
        best = exact.min(axis=1)
        todo = (lb <= (best + _PRUNE_SLACK)[:, None]) & ~np.isfinite(exact)
        _exact_pairs(A, B, r, polys, todo, exact)
        out[s0:e0] = exact.reshape(m, -1).min(axis=1)
    return out


# ------------------------------------------------------------------------------ one chunk
@dataclass
class _Raw:
    """The needed columns of a run of consecutive cycles, as arrays."""

    t: FloatArray
    index: NDArray[np.int64]
    q: FloatArray
    dq: FloatArray
    x_ref: FloatArray
    pose: FloatArray
    status: NDArray[np.object_]
    iterations: FloatArray
    solve_time: FloatArray
    logged_clearance: FloatArray

    def __len__(self) -> int:
        return int(self.t.size)

    def row(self, i: int) -> _Raw:
        s = slice(i, i + 1) if i >= 0 else slice(len(self) + i, len(self) + i + 1)
        return _Raw(*(getattr(self, f)[s] for f in _RAW_FIELDS))


_RAW_FIELDS = (
    "t",
    "index",
    "q",
    "dq",
    "x_ref",
    "pose",
    "status",
    "iterations",
    "solve_time",
    "logged_clearance",
)


def _status_strings(col: pd.Series) -> NDArray[np.object_]:
    if pd.api.types.is_numeric_dtype(col):
        return np.array([STATUS_CODES.get(int(v), str(v)) for v in col.to_numpy()], dtype=object)
    return col.astype(str).to_numpy(dtype=object)


def _raw_from_frame(df: pd.DataFrame) -> _Raw:
    def arr(cols: Sequence[str]) -> FloatArray:
        return np.ascontiguousarray(df[list(cols)].to_numpy(dtype=float))

    n = len(df)
    return _Raw(
        t=df["t"].to_numpy(dtype=float),
        index=(
            df["index"].to_numpy(dtype=np.int64) if "index" in df else np.arange(n, dtype=np.int64)
        ),
        q=arr(Q_COLS),
        dq=arr(DQ_COLS),
        x_ref=arr(XREF_COLS),
        pose=(
            arr(POSE_COLS)
            if all(c in df for c in POSE_COLS)
            else np.tile([0.0, 0, 0, 0, 0, 0, 1], (n, 1))
        ),
        status=_status_strings(df["status"]) if "status" in df else np.full(n, "ok", object),
        iterations=(df["iterations"].to_numpy(dtype=float) if "iterations" in df else np.zeros(n)),
        solve_time=(df["solve_time"].to_numpy(dtype=float) if "solve_time" in df else np.zeros(n)),
        logged_clearance=(
            df["min_clearance"].to_numpy(dtype=float)
            if "min_clearance" in df
            else np.full(n, np.inf)
        ),
    )


@dataclass
class ChunkSeries:
    """Per-cycle results of one chunk (arrays of its length)."""

    t: FloatArray
    index: NDArray[np.int64]
    q: FloatArray
    dq: FloatArray
    ddq: FloatArray
    """q̈_k = (q̇_{k+1} − q̇_k)/(t_{k+1} − t_k), the quantity of eq. (11c); NaN when undefined."""
    kinetic_energy: FloatArray
    mechanical_power: FloatArray
    """Σ|τ_i q̇_i| (W)."""
    tracking_error: FloatArray
    x: FloatArray
    """FK(q) in the world frame (N, 3)."""
    x_ref_now: FloatArray
    """x_ref(t_k) (N, 3) (the previous record's target), NaN when undefined."""
    clearance: FloatArray
    valid: BoolArray
    interval_ok: BoolArray
    """The interval (k, k+1) is usable (both ends valid, Δt > 0): q̈_k and τ_k are defined."""
    joint_H: FloatArray
    pose: FloatArray

    def frame(self) -> pd.DataFrame:
        data: dict[str, Any] = {"index": self.index, "t": self.t}
        for name, a in (("q", self.q), ("dq", self.dq), ("ddq", self.ddq), ("x", self.x)):
            for i in range(a.shape[1]):
                data[f"{name}_{i}"] = a[:, i]
        for i in range(3):
            data[f"x_ref_{i}"] = self.x_ref_now[:, i]
        data["kinetic_energy"] = self.kinetic_energy
        data["mechanical_power"] = self.mechanical_power
        data["tracking_error"] = self.tracking_error
        data["clearance"] = self.clearance
        return pd.DataFrame(data)


def _finite_rows(*arrays: FloatArray) -> BoolArray:
    ok = np.ones(arrays[0].shape[0], dtype=bool)
    for a in arrays:
        ok &= np.isfinite(a).all(axis=1)
    return ok


def _chunk_series(lm: LoggedModel, raw: _Raw, prev: _Raw | None, nxt: _Raw | None) -> ChunkSeries:
    """Everything per cycle for `raw`, with the last row of the previous chunk and the first of
    the next one as context (None at the ends of the log)."""
    n = len(raw)
    dt = lm.dt
    valid = _finite_rows(raw.q, raw.dq, raw.x_ref, raw.pose) & np.isfinite(raw.t)
    # the neighbours of each row
    t_prev = np.concatenate([prev.t if prev else [np.nan], raw.t[:-1]])
    t_next = np.concatenate([raw.t[1:], nxt.t if nxt else [np.nan]])
    dq_next = np.vstack([raw.dq[1:], nxt.dq if nxt else np.full((1, N_JOINTS), np.nan)])
    valid_prev = np.concatenate(
        [
            (_finite_rows(prev.q, prev.dq, prev.x_ref, prev.pose) & np.isfinite(prev.t))
            if prev
            else [False],
            valid[:-1],
        ]
    )
    xref_prev = np.vstack([prev.x_ref if prev else np.full((1, 3), np.nan), raw.x_ref[:-1]])
    idx_prev = np.concatenate([prev.index if prev else [-(2**62)], raw.index[:-1]])

    dt_back = raw.t - t_prev
    dt_fwd = t_next - raw.t
    valid_next = np.concatenate(
        [
            valid[1:],
            (_finite_rows(nxt.q, nxt.dq, nxt.x_ref, nxt.pose) & np.isfinite(nxt.t))
            if nxt
            else [False],
        ]
    )
    interval_ok = valid & valid_next & (dt_fwd > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        ddq = np.where(interval_ok[:, None], (dq_next - raw.dq) / dt_fwd[:, None], np.nan)

    model, data = lm.robot.model, lm.robot.data
    ee = lm.robot.ee_frame_id
    M = np.full((n, N_JOINTS, N_JOINTS), np.nan)
    power = np.full(n, np.nan)
    x_base = np.full((n, 3), np.nan)
    H = np.full((n, N_JOINTS, 4, 4), np.nan)
    oMi = data.oMi
    frames = range(1, N_JOINTS + 1)
    fk, upd, crba, rnea = pin.forwardKinematics, pin.updateFramePlacement, pin.crba, pin.rnea
    for i in np.flatnonzero(valid):
        q = raw.q[i]
        fk(model, data, q)
        upd(model, data, ee)
        x_base[i] = data.oMf[ee].translation
        H[i] = [oMi[j].homogeneous for j in frames]
        M[i] = crba(model, data, q)  # upper triangle filled (pinocchio), mirrored below
        if interval_ok[i]:
            tau = rnea(model, data, q, raw.dq[i], ddq[i])
            power[i] = np.abs(tau * raw.dq[i]).sum()
    iu, ju = np.triu_indices(N_JOINTS, 1)
    M[:, ju, iu] = M[:, iu, ju]
    ke = metrics.kinetic_energy_series(M, raw.dq)
    Rb = quat_to_matrices(np.where(valid[:, None], raw.pose, [0, 0, 0, 0, 0, 0, 1.0])[:, 3:7])
    x_world = np.einsum("nij,nj->ni", Rb, x_base) + raw.pose[:, :3]
    step_ok = (
        valid
        & valid_prev
        & (raw.index - idx_prev == 1)
        & (np.abs(dt_back - dt) <= GAP_TOLERANCE * dt)
    )
    x_ref_now = np.where(step_ok[:, None], xref_prev, np.nan)
    err = np.linalg.norm(x_ref_now - x_world, axis=1)
    clearance = np.full(n, np.nan)
    vi = np.flatnonzero(valid)
    if vi.size:
        clearance[vi] = min_clearance(lm, H[vi], raw.pose[vi])
    return ChunkSeries(
        t=raw.t,
        index=raw.index,
        q=raw.q,
        dq=raw.dq,
        ddq=ddq,
        kinetic_energy=ke,
        mechanical_power=power,
        tracking_error=err,
        x=x_world,
        x_ref_now=x_ref_now,
        clearance=clearance,
        valid=valid,
        interval_ok=interval_ok,
        joint_H=H,
        pose=raw.pose,
    )


def _windows(chunks: Iterable[_Raw]) -> Iterator[tuple[_Raw | None, _Raw, _Raw | None]]:
    """(last row of the previous chunk, chunk, first row of the next chunk)."""
    prev_row: _Raw | None = None
    cur: _Raw | None = None
    for c in chunks:
        if len(c) == 0:
            continue
        if cur is not None:
            yield prev_row, cur, c.row(0)
            prev_row = cur.row(-1)
        cur = c
    if cur is not None:
        yield prev_row, cur, None


def _raw_chunks_of_frame(df: pd.DataFrame, rows: int) -> Iterator[_Raw]:
    for s in range(0, len(df), rows):
        yield _raw_from_frame(df.iloc[s : s + rows])


# ------------------------------------------------------------------------------ accumulation
def _over(x: FloatArray, lo: FloatArray, hi: FloatArray) -> BoolArray:
    """Per joint: x outside [lo, hi] by more than VIOLATION_RTOL·max(|lo|, |hi|) + VIOLATION_ATOL
    (the convention of planner.sim.metrics); NaN is never outside."""
    tol = VIOLATION_RTOL * np.maximum(np.abs(lo), np.abs(hi)) + VIOLATION_ATOL
    with np.errstate(invalid="ignore"):
        return np.asarray((x < lo - tol) | (x > hi + tol))


class MetricsAccumulator:
    """Folds ChunkSeries of one log, in order, into the compare metrics."""

    def __init__(self, lm: LoggedModel) -> None:
        self.lm = lm
        self.cycles = 0
        self.nan_cycles = 0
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
        self.viol_joint = {k: np.zeros(N_JOINTS, dtype=np.int64) for k in self.viol}
        self.ratio_max = {k: 0.0 for k in ("velocity", "acceleration")}
        self.status: dict[str, int] = {}
        self.iter_sum = 0.0
        self.iter_max = 0.0
        self.solve_times: list[FloatArray] = []
        self._prev_index: int | None = None
        self._prev_t = math.nan

    def update(self, s: ChunkSeries, raw: _Raw) -> None:
        n = s.t.size
        lim = self.lm.limits
        self.cycles += n
        self.nan_cycles += int((~s.valid).sum())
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
        # rectangle rule: each cycle's value holds for its period Δt (planner.sim.metrics)
        self.ke_int += float(ke[fin].sum()) * self.lm.dt
        self.mech += float(s.mechanical_power[s.interval_ok].sum()) * self.lm.dt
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
        # solver
        for name, count in zip(*np.unique(raw.status.astype(str), return_counts=True), strict=True):
            self.status[str(name)] = self.status.get(str(name), 0) + int(count)
        it = raw.iterations[np.isfinite(raw.iterations)]
        self.iter_sum += float(it.sum())
        if it.size:
            self.iter_max = max(self.iter_max, float(it.max()))
        self.solve_times.append(raw.solve_time[np.isfinite(raw.solve_time)].copy())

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
            "iterations_mean": self.iter_sum / self.cycles if self.cycles else None,
            "iterations_max": int(self.iter_max),
            "nan_cycles": self.nan_cycles,
            "gaps": self.gaps,
            "missing_cycles": self.missing_cycles,
        }
        for kind in ("position", "velocity", "acceleration"):
            for j in range(N_JOINTS):
                out[f"{kind}_violations_j{j + 1}"] = int(self.viol_joint[kind][j])
        first = {k: out[k] for k in METRIC_KEYS}
        return first | {k: v for k, v in out.items() if k not in first}


# ------------------------------------------------------------------------------ public API
def iter_series(
    lm: LoggedModel, chunks: Iterable[pd.DataFrame]
) -> Iterator[tuple[ChunkSeries, _Raw]]:
    """Per-cycle series of consecutive DataFrame chunks of one log (in order)."""
    for prev, raw, nxt in _windows(_raw_from_frame(c) for c in chunks):
        yield _chunk_series(lm, raw, prev, nxt), raw


def _frame_chunks(df: pd.DataFrame, rows: int) -> Iterator[pd.DataFrame]:
    for s in range(0, len(df), rows):
        yield df.iloc[s : s + rows]


def compare_frame(
    df: pd.DataFrame, info: RunInfo, log: str = "", *, chunk_rows: int = DEFAULT_CHUNK_ROWS
) -> dict[str, Any]:
    """The compare metrics of an already-read log (columns as `birm_logs.read_cycles`).

    Keys: METRIC_KEYS first, then `solver`, `scenario`, `duration`, `dt`,
    `min_clearance_logged` (the planner's own claim, for cross-checking), `*_limit_ratio_max`,
    `ok_cycles`, `error_cycles`, `solve_time_max`, `nan_cycles`, `gaps`, `missing_cycles` and
    `{position,velocity,acceleration}_violations_j1..j5`. Undefined values are None (JSON null).
    """
    return compare_chunks(_frame_chunks(df, chunk_rows), info, log)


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
    parts = [s.frame() for s, _ in iter_series(lm, _frame_chunks(df, chunk_rows))]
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
    """Consecutive DataFrame chunks (≤ chunk_rows rows, only `columns`) of a log's cycles.

    Streams the reader's decoded batches (a few MB of messages each) so memory stays bounded;
    `birm_logs` has no public chunked-frame reader yet, so this uses its batch iterator and falls
    back to `read_cycles` (whole table) if those internals change.
    """
    try:
        from birm_logs.io import log_reader as _r

        log_cls, names_cls = _r._Log, _r._NameTable
        iter_columns, to_arrow = _r._iter_columns, _r.columns_to_arrow
    except (ImportError, AttributeError):  # pragma: no cover - reader internals moved
        from birm_logs.io.log_reader import read_cycles

        df = read_cycles(path)
        yield from _frame_chunks(df[[c for c in columns if c in df.columns]], chunk_rows)
        return
    names = names_cls()
    with log_cls(path) as log:
        for cols in iter_columns(log, names):
            table = to_arrow(cols, names, log.path, log.schema_version)
            keep = [c for c in columns if c in table.column_names]
            yield from _frame_chunks(table.select(keep).to_pandas(), chunk_rows)


def compare_metrics(path: str | Path, *, chunk_rows: int = DEFAULT_CHUNK_ROWS) -> dict[str, Any]:
    """`birm compare` for one log: see compare_frame for the keys."""
    info = read_run(path)
    return compare_chunks(iter_log_chunks(path, chunk_rows=chunk_rows), info, str(path))
