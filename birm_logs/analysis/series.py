"""Per-cycle series of one logged run, chunk by chunk: from the cycle columns (`RawChunk`) to
kinetic energy, mechanical power, accelerations, FK in the world frame, tracking error and
clearance (`ChunkSeries`). A chunk sees the last row of the previous chunk and the first of the
next, so the series do not depend on where chunks end. Definitions: docs/analysis.md."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import pinocchio as pin
from numpy.typing import NDArray

from birm_logs.analysis.clearance import min_clearance
from birm_logs.analysis.logged_model import POSE_COLS, XREF_COLS, LoggedModel, cols
from birm_logs.format.names import STATUS_NAMES
from planner.robot.quaternion import quat_to_matrices

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

GAP_TOLERANCE = 0.5
"""A time step outside (1 ± GAP_TOLERANCE)·Δt, or an index jump ≠ 1, is a gap."""


@dataclass
class RawChunk:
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

    def row(self, i: int) -> RawChunk:
        s = slice(i, i + 1) if i >= 0 else slice(len(self) + i, len(self) + i + 1)
        return RawChunk(*(getattr(self, f)[s] for f in _RAW_FIELDS))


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
        return np.array([STATUS_NAMES.get(int(v), str(v)) for v in col.to_numpy()], dtype=object)
    return col.astype(str).to_numpy(dtype=object)


IDENTITY_POSE = np.array([0.0, 0, 0, 0, 0, 0, 1])


def _raw_from_frame(df: pd.DataFrame, n_joints: int) -> RawChunk:
    def arr(names: Sequence[str]) -> FloatArray:
        if not all(c in df for c in names):
            return np.full((n, len(names)), np.nan)
        return np.ascontiguousarray(df[list(names)].to_numpy(dtype=float))

    n = len(df)
    pose = arr(POSE_COLS).copy()
    # a record without a platform pose (a fixed robot) stands at the world origin
    pose[np.isnan(pose).all(axis=1)] = IDENTITY_POSE
    return RawChunk(
        t=df["t"].to_numpy(dtype=float),
        index=(
            df["index"].to_numpy(dtype=np.int64) if "index" in df else np.arange(n, dtype=np.int64)
        ),
        q=arr(cols("q", n_joints)),
        dq=arr(cols("dq", n_joints)),
        x_ref=arr(XREF_COLS),  # all NaN when the log has no reference
        pose=pose,
        # a measured-only log has no solver: its cycles are neither ok nor solved in no time
        status=(
            _status_strings(df["status"]) if "status" in df else np.full(n, "unspecified", object)
        ),
        iterations=(
            df["iterations"].to_numpy(dtype=float) if "iterations" in df else np.full(n, np.nan)
        ),
        solve_time=(
            df["solve_time"].to_numpy(dtype=float) if "solve_time" in df else np.full(n, np.nan)
        ),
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
    """NaN where undefined: first cycle, after a gap, or no reference x_ref logged."""
    has_reference: BoolArray
    """The record carries a finite x_ref (a measured-only log may carry none)."""
    hold: FloatArray
    """How long each cycle's values hold (s), the weight of the time integrals: until the next
    stamp, t_{k+1} − t_k, when that step is no gap; Δt at the end of the log and across a gap
    (the data between is missing, nothing is extrapolated over it)."""
    x: FloatArray
    """FK(q) in the world frame (N, 3)."""
    x_ref_now: FloatArray
    """x_ref(t_k) (N, 3) (the previous record's target), NaN when undefined."""
    clearance: FloatArray
    valid: BoolArray
    """q, q̇, the platform pose and t are finite (the x_ref is not needed)."""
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


def state_ok(raw: RawChunk) -> BoolArray:
    return _finite_rows(raw.q, raw.dq, raw.pose) & np.isfinite(raw.t)


def _steps_ok(
    index_a: NDArray[np.int64],
    t_a: FloatArray,
    index_b: NDArray[np.int64],
    t_b: FloatArray,
    dt: float,
) -> BoolArray:
    """The steps a → b that are no gap: index + 1 and a time step within (1 ± GAP_TOLERANCE)·Δt."""
    with np.errstate(invalid="ignore"):
        return (index_b - index_a == 1) & (np.abs((t_b - t_a) - dt) <= GAP_TOLERANCE * dt)


def base_rotations(raw: RawChunk, valid: BoolArray) -> FloatArray:
    """The platform rotation (N, 3, 3) of each cycle (identity where the state is invalid)."""
    return quat_to_matrices(np.where(valid[:, None], raw.pose, [0, 0, 0, 0, 0, 0, 1.0])[:, 3:7])


def tracking(
    raw: RawChunk,
    prev: RawChunk | None,
    valid: BoolArray,
    x_base: FloatArray,
    dt: float,
    rotations: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(x_world, x_ref_now, tracking error) of a chunk from the end-effector positions x_base
    (N, 3) in the robot base: FK moved by the platform pose, the previous record's x_ref where
    the step to it is no gap, and the distance between the two. ``rotations``: the chunk's
    `base_rotations`, when the caller has them already."""
    t_prev = np.concatenate([prev.t if prev else [np.nan], raw.t[:-1]])
    valid_prev = np.concatenate([state_ok(prev) if prev else [False], valid[:-1]])
    xref_prev = np.vstack([prev.x_ref if prev else np.full((1, 3), np.nan), raw.x_ref[:-1]])
    idx_prev = np.concatenate([prev.index if prev else [-(2**62)], raw.index[:-1]])
    if rotations is None:
        rotations = base_rotations(raw, valid)
    x_world = np.einsum("nij,nj->ni", rotations, x_base) + raw.pose[:, :3]
    step_ok = valid & valid_prev & _steps_ok(idx_prev, t_prev, raw.index, raw.t, dt)
    x_ref_now = np.where(step_ok[:, None], xref_prev, np.nan)
    return x_world, x_ref_now, np.linalg.norm(x_ref_now - x_world, axis=1)


def _chunk_series(
    lm: LoggedModel, raw: RawChunk, prev: RawChunk | None, nxt: RawChunk | None
) -> ChunkSeries:
    """Everything per cycle for `raw`, with the last row of the previous chunk and the first of
    the next one as context (None at the ends of the log)."""
    n = len(raw)
    nj = lm.n
    dt = lm.dt
    valid = state_ok(raw)
    # the neighbours of each row
    t_next = np.concatenate([raw.t[1:], nxt.t if nxt else [np.nan]])
    dq_next = np.vstack([raw.dq[1:], nxt.dq if nxt else np.full((1, nj), np.nan)])
    idx_next = np.concatenate([raw.index[1:], nxt.index if nxt else [-(2**62)]])

    dt_fwd = t_next - raw.t
    valid_next = np.concatenate([valid[1:], state_ok(nxt) if nxt else [False]])
    interval_ok = valid & valid_next & (dt_fwd > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        ddq = np.where(interval_ok[:, None], (dq_next - raw.dq) / dt_fwd[:, None], np.nan)
    hold = np.where(_steps_ok(raw.index, raw.t, idx_next, t_next, dt), dt_fwd, dt)

    model, data = lm.robot.model, lm.robot.data
    ee = lm.robot.ee_frame_id
    M = np.full((n, nj, nj), np.nan)
    power = np.full(n, np.nan)
    x_base = np.full((n, 3), np.nan)
    H = np.full((n, nj, 4, 4), np.nan)
    oMi = data.oMi
    frames = range(1, nj + 1)  # pinocchio joint ids of q's entries (1-DoF joints only)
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
    iu, ju = np.triu_indices(nj, 1)
    M[:, ju, iu] = M[:, iu, ju]
    ke = 0.5 * np.einsum("ki,kij,kj->k", raw.dq, M, raw.dq)  # ½ q̇ᵀ M q̇
    x_world, x_ref_now, err = tracking(raw, prev, valid, x_base, dt)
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
        has_reference=np.asarray(np.isfinite(raw.x_ref).all(axis=1)),
        hold=hold,
        x=x_world,
        x_ref_now=x_ref_now,
        clearance=clearance,
        valid=valid,
        interval_ok=interval_ok,
        joint_H=H,
        pose=raw.pose,
    )


def _windows(
    chunks: Iterable[RawChunk],
) -> Iterator[tuple[RawChunk | None, RawChunk, RawChunk | None]]:
    """(last row of the previous chunk, chunk, first row of the next chunk)."""
    prev_row: RawChunk | None = None
    cur: RawChunk | None = None
    for c in chunks:
        if len(c) == 0:
            continue
        if cur is not None:
            yield prev_row, cur, c.row(0)
            prev_row = cur.row(-1)
        cur = c
    if cur is not None:
        yield prev_row, cur, None


def iter_series(
    lm: LoggedModel, chunks: Iterable[pd.DataFrame]
) -> Iterator[tuple[ChunkSeries, RawChunk]]:
    """Per-cycle series of consecutive DataFrame chunks of one log (in order)."""
    for prev, raw, nxt in _windows(_raw_from_frame(c, lm.n) for c in chunks):
        yield _chunk_series(lm, raw, prev, nxt), raw
