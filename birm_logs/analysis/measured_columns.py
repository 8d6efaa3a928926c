"""The measured columns of the cycles table (``kinetic_energy``, ``tracking_error``,
``clearance``) for a whole table at once, through the compiled loop of
birm_logs/analysis/measured_kernel.py; None when that loop does not apply (a joint that is not
a 1-DoF rotation or translation about a fixed axis, or a cycle whose geometry is not finite),
and the caller then takes the reference path (birm_logs/analysis/series.py), which handles
every case. Where it applies, the values are the reference's to rounding."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from birm_logs.analysis.clearance import PRUNE_SLACK
from birm_logs.analysis.logged_model import POSE_COLS, XREF_COLS, LoggedModel, cols
from birm_logs.analysis.measured_kernel import measured_cycles
from birm_logs.analysis.series import (
    IDENTITY_POSE,
    RawChunk,
    base_rotations,
    state_ok,
    tracking,
)
from planner.geometry.polytope import ConvexPolytope

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class KernelModel:
    """The logged model as the compiled loop's arrays."""

    chain: tuple[Any, ...]
    bodies: tuple[FloatArray, FloatArray, FloatArray]
    ee_joint: int
    ee_p: FloatArray
    shapes: tuple[Any, ...]
    polys: tuple[Any, ...]
    bounds: tuple[Any, ...]


def kernel_model(lm: LoggedModel) -> KernelModel | None:
    """``lm`` for the compiled loop, or None when its chain is not one it handles."""
    chain = lm.robot.serial_chain()
    if chain is None:
        return None
    model = lm.robot.model
    n = lm.n
    inertias = [model.inertias[k] for k in range(1, n + 1)]
    mass = np.array([float(i.mass) for i in inertias])
    lever = np.array([np.asarray(i.lever, float) for i in inertias]).reshape(n, 3)
    rot = np.array([np.asarray(i.inertia, float) for i in inertias]).reshape(n, 3, 3)
    frame = model.frames[lm.robot.ee_frame_id]
    ee_p = np.ascontiguousarray(frame.placement.translation, dtype=float)
    shapes = (
        np.ascontiguousarray(lm.shape_joint, np.int64),
        np.ascontiguousarray(lm.shape_a, float),
        np.ascontiguousarray(lm.shape_b, float),
        np.ascontiguousarray(lm.shape_radius, float),
    )
    return KernelModel(
        tuple(np.ascontiguousarray(a) for a in chain.arrays),
        (mass, lever, rot),
        int(frame.parentJoint) - 1,
        ee_p,
        shapes,
        *_obstacle_arrays(lm),
    )


def _obstacle_arrays(lm: LoggedModel) -> tuple[tuple[Any, ...], tuple[Any, ...]]:
    """The obstacles' stacked features and the facet planes of the clearance lower bounds (each
    polytope's own, padded by repeating its first; ``none``: it has none, bound −inf)."""
    if lm.obstacles is None:
        z3 = np.zeros((0, 1, 3))
        z = np.zeros((0, 1))
        zb = np.zeros(0, np.bool_)
        nothing: tuple[Any, ...] = (
            z3, z, np.zeros((0, 1, 1, 3)), np.zeros((0, 1, 1)), z3, z3, z, z3, zb, zb,
        )  # fmt: skip
        return nothing, (z3, z, zb, np.zeros((0, 3)), np.zeros(0))
    f = lm.obstacles.features
    polys = tuple(
        np.ascontiguousarray(a)
        for a in (
            f.normals,
            f.offsets,
            f.hp_normals,
            f.hp_offsets,
            f.edge_a,
            f.edge_d,
            f.edge_inv,
            f.verts,
            f.solid.astype(np.bool_),
            f.flat.astype(np.bool_),
        )
    )
    planes = [(p.facet_normals, p.facet_offsets) for p in lm.obstacles.polytopes]
    width = max(1, max(len(o) for _, o in planes))
    normals = np.zeros((len(planes), width, 3))
    offsets = np.zeros((len(planes), width))
    none = np.zeros(len(planes), np.bool_)
    for k, (nrm, off) in enumerate(planes):
        if not len(off):
            none[k] = True
            continue
        idx = np.concatenate([np.arange(len(off)), np.zeros(width - len(off), np.intp)])
        normals[k] = nrm[idx]
        offsets[k] = off[idx]
    return polys, (normals, offsets, none, *obstacle_balls(lm.obstacles.polytopes))


def obstacle_balls(polytopes: Sequence[ConvexPolytope]) -> tuple[FloatArray, FloatArray]:
    """A ball holding each polytope: the mean of its extreme points and their largest distance
    from it (grown by 1e-12 of itself against rounding), for the clearance's lower bounds."""
    centres = np.zeros((len(polytopes), 3))
    radii = np.zeros(len(polytopes))
    for k, poly in enumerate(polytopes):
        v = np.asarray(poly.extreme_vertices, float).reshape(-1, 3)
        centres[k] = v.mean(axis=0)
        radii[k] = np.sqrt(((v - centres[k]) ** 2).sum(axis=1)).max() * (1 + 1e-12)
    return centres, radii


def _column_block(table: pa.Table, names: list[str]) -> FloatArray:
    """The float columns ``names`` as an (N, k) array, nulls NaN; all NaN if one is missing."""
    n = table.num_rows
    if not all(c in table.column_names for c in names):
        return np.full((n, len(names)), np.nan)
    out = np.empty((n, len(names)))
    for i, c in enumerate(names):
        out[:, i] = table.column(c).to_numpy().astype(float, copy=False)
    return out


def raw_from_table(table: pa.Table, n_joints: int) -> RawChunk:
    """The columns the measured series read, as series._raw_from_frame takes them from a
    DataFrame (a missing column: NaN; no platform pose: the world origin)."""
    n = table.num_rows
    pose = _column_block(table, POSE_COLS)
    pose[np.isnan(pose).all(axis=1)] = IDENTITY_POSE
    index = (
        table.column("index").to_numpy().astype(np.int64)
        if "index" in table.column_names
        else np.arange(n, dtype=np.int64)
    )
    nothing = np.zeros(0)
    return RawChunk(
        t=table.column("t").to_numpy().astype(float, copy=False),
        index=index,
        q=_column_block(table, cols("q", n_joints)),
        dq=_column_block(table, cols("dq", n_joints)),
        x_ref=_column_block(table, XREF_COLS),
        pose=pose,
        status=np.zeros(0, object),
        iterations=nothing,
        solve_time=nothing,
        logged_clearance=nothing,
    )


def measured_columns(lm: LoggedModel, table: pa.Table) -> dict[str, FloatArray] | None:
    """``kinetic_energy``, ``tracking_error`` and ``clearance`` (N,) of the cycles table, NaN
    where undefined (inf: nothing to measure); None when the compiled loop does not apply."""
    km = kernel_model(lm)
    if km is None:
        return None
    raw = raw_from_table(table, lm.n)
    n = len(raw)
    valid = state_ok(raw)
    ke = np.full(n, np.nan)
    x_base = np.full((n, 3), np.nan)
    clearance = np.full(n, np.nan)
    rotations = np.ascontiguousarray(base_rotations(raw, valid))
    ok = measured_cycles(
        raw.q,
        raw.dq,
        rotations,
        np.ascontiguousarray(raw.pose[:, :3]),
        valid,
        km.chain,
        km.bodies,
        km.ee_joint,
        km.ee_p,
        km.shapes,
        km.polys,
        km.bounds,
        PRUNE_SLACK,
        ke,
        x_base,
        clearance,
    )
    if not ok:
        return None
    _, _, err = tracking(raw, None, valid, x_base, lm.dt, rotations)
    return {"kinetic_energy": ke, "tracking_error": err, "clearance": clearance}
