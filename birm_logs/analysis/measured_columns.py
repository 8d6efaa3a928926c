"""The measured columns of the cycles table (``kinetic_energy``, ``tracking_error``,
``clearance``) for a whole table at once, through the compiled loop of
birm_logs/analysis/measured_kernel.py; None when that loop does not apply (a joint that is not
a 1-DoF rotation or translation about a fixed axis, or a cycle whose geometry is not finite),
and the caller then takes the reference path (birm_logs/analysis/series.py), which handles
every case. Where it applies, the values are the reference's to rounding. The compiled model of
a log (`compiled_model`) is kept per distinct robot and obstacle set in the process."""

from __future__ import annotations

import json
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from birm_logs.analysis.bounded_distance import feature_facets
from birm_logs.analysis.clearance import PRUNE_SLACK
from birm_logs.analysis.logged_model import POSE_COLS, XREF_COLS, LoggedModel, cols, logged_model
from birm_logs.analysis.measured_kernel import measured_cycles
from birm_logs.analysis.series import GAP_TOLERANCE
from birm_logs.errors import LogError
from planner.errors import PlannerError
from planner.geometry.polytope import ConvexPolytope
from planner.planners.cycle_record import RunInfo

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
K = TypeVar("K", bound=Hashable)
V = TypeVar("V")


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
    facets: tuple[Any, ...]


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


MODEL_CACHE_SIZE = 8
"""Distinct robots (URDF, end-effector frame, limits, Δt) with obstacle sets whose compiled
model a process keeps, so that reading many logs of one robot builds its model (pinocchio's
URDF model, the obstacles' hulls: ~6 ms for Bridge-I) once."""


@dataclass(frozen=True)
class CompiledModel:
    """What the compiled loop needs of a log's model: ``kernel`` (None when the chain is not
    one it takes) and the robot's joint count."""

    kernel: KernelModel | None
    n: int


class KeptValues(Generic[K, V]):
    """The values of the last ``size`` distinct keys asked for (least recently used first out),
    for threads too (a value is built outside the lock: two threads may both build one)."""

    def __init__(self, size: int) -> None:
        self._size = size
        self._values: OrderedDict[K, V] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: K, build: Callable[[], V]) -> V:
        with self._lock:
            if key in self._values:
                self._values.move_to_end(key)
                return self._values[key]
        value = build()
        with self._lock:
            self._values[key] = value
            while len(self._values) > self._size:
                self._values.popitem(last=False)
        return value

    def clear(self) -> None:
        with self._lock:
            self._values.clear()


_models: KeptValues[str, CompiledModel | str] = KeptValues(MODEL_CACHE_SIZE)


def model_key(info: RunInfo) -> str | None:
    """The exact text of what `logged_model` reads (floats as repr: round trip), or None when
    a field is not plain JSON data (a caller's own RunInfo): then nothing is kept."""
    try:
        return json.dumps([info.urdf, info.ee_frame, info.limits, info.obstacles, info.dt])
    except (TypeError, ValueError):
        return None


def _build(info: RunInfo) -> CompiledModel | str:
    try:
        lm = logged_model(info)
    except (LogError, PlannerError) as exc:
        return str(exc)
    try:
        kernel = kernel_model(lm)
    except (PlannerError, ValueError, ArithmeticError):
        kernel = None  # the reference path says what is wrong
    return CompiledModel(kernel, lm.n)


def compiled_model(info: RunInfo) -> CompiledModel | str:
    """The compiled loop's model of the log described by ``info``, or why it has none (the
    message of the error `logged_model` raises): built once per distinct robot and obstacle
    set in the process (the last MODEL_CACHE_SIZE of them are kept; their arrays are only read)."""
    return kept_model(model_key(info), info)


def kept_model(key: str | None, info: RunInfo) -> CompiledModel | str:
    """`compiled_model` of ``info`` whose `model_key` is ``key`` (a caller that keeps ``info``
    may keep its key: it is ~60 us of JSON a read for Bridge-I's obstacles)."""
    return _build(info) if key is None else _models.get(key, lambda: _build(info))


def clear_model_cache() -> None:
    """Forget every kept model (what a process's first read of a log pays, for the benchmark)."""
    _models.clear()


def _obstacle_arrays(
    lm: LoggedModel,
) -> tuple[tuple[Any, ...], tuple[Any, ...], tuple[Any, ...]]:
    """The obstacles' stacked features and what the clearance's lower bounds read: the facet
    planes (each polytope's own, padded by repeating its first; ``none``: it has none, bound
    −inf), a ball about each and its box (the least and largest coordinates of its extreme
    points), and the facets each edge and vertex lies on (`bounded_distance.feature_facets`)."""
    if lm.obstacles is None:
        z3 = np.zeros((0, 1, 3))
        z = np.zeros((0, 1))
        zb = np.zeros(0, np.bool_)
        nothing: tuple[Any, ...] = (
            z3, z, np.zeros((0, 1, 1, 3)), np.zeros((0, 1, 1)), z3, z3, z, z3, zb, zb,
        )  # fmt: skip
        return (
            nothing,
            (
                z3,
                z,
                zb,
                np.zeros((0, 3)),
                np.zeros(0),
                np.zeros((0, 3)),
                np.zeros((0, 3)),
            ),
            (
                np.zeros((0, 1, 2), np.int64),
                np.zeros((0, 1, 3), np.int64),
                np.zeros(0),
                np.zeros((0, 2), np.bool_),
            ),
        )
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
    boxes = [np.asarray(p.extreme_vertices, float).reshape(-1, 3) for p in lm.obstacles.polytopes]
    lo = np.array([v.min(axis=0) for v in boxes]).reshape(-1, 3)
    hi = np.array([v.max(axis=0) for v in boxes]).reshape(-1, 3)
    bounds = (normals, offsets, none, *obstacle_balls(lm.obstacles.polytopes), lo, hi)
    return polys, bounds, feature_facets(f.normals, f.offsets, f.edge_a, f.edge_d, f.verts)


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


def stacked_columns(table: pa.Table, n_joints: int) -> tuple[FloatArray, IntArray]:
    """The float columns the compiled loop reads, one row each (t, q_0…, dq_0…, x_ref_0…2,
    base_pose_0…6; nulls NaN, a family with a missing column all NaN, as
    series._raw_from_frame takes them from a DataFrame), and the cycle indexes (int64; their
    row numbers when the table has no ``index``)."""
    n = table.num_rows
    have = set(table.column_names)
    families = (cols("q", n_joints), cols("dq", n_joints), XREF_COLS, POSE_COLS)
    out = np.empty((1 + sum(len(f) for f in families), n))
    out[0] = table.column("t").to_numpy().astype(float, copy=False)
    row = 1
    for names in families:
        if not have.issuperset(names):
            out[row : row + len(names)] = np.nan
        else:
            for i, c in enumerate(names):
                out[row + i] = table.column(c).to_numpy().astype(float, copy=False)
        row += len(names)
    index = (
        table.column("index").to_numpy().astype(np.int64)
        if "index" in have
        else np.arange(n, dtype=np.int64)
    )
    return out, index


def measured_columns(lm: LoggedModel, table: pa.Table) -> dict[str, FloatArray] | None:
    """``kinetic_energy``, ``tracking_error`` and ``clearance`` (N,) of the cycles table, NaN
    where undefined (inf: nothing to measure); None when the compiled loop does not apply."""
    km = kernel_model(lm)
    return None if km is None else kernel_columns(km, lm.n, lm.dt, table)


def kernel_columns(
    km: KernelModel, n_joints: int, dt: float, table: pa.Table, prune_slack: float = PRUNE_SLACK
) -> dict[str, FloatArray] | None:
    """`measured_columns` from the model's compiled form ``km`` (of a robot of ``n_joints``,
    cycles ``dt`` s apart), pruning the clearance's pairs with ``prune_slack`` (m; inf: every
    pair computed, for the tests)."""
    columns, index = stacked_columns(table, n_joints)
    n = table.num_rows
    ke = np.empty(n)
    err = np.empty(n)
    clearance = np.empty(n)
    ok = measured_cycles(
        columns,
        index,
        (dt, GAP_TOLERANCE * dt),
        km.chain,
        km.bodies,
        km.ee_joint,
        km.ee_p,
        km.shapes,
        km.polys,
        km.bounds,
        km.facets,
        prune_slack,
        ke,
        err,
        clearance,
    )
    if not ok:
        return None
    return {"kinetic_energy": ke, "tracking_error": err, "clearance": clearance}
