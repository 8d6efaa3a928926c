"""A birm log's cycles as decoded columns (bounded batches of chunks), then as an Arrow table
or as ``CycleRecord`` objects."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
from google.protobuf.message import DecodeError

from birm_logs.errors import CorruptLogError, LogError
from birm_logs.format.cycle_decoder import Columns, decode_fast, decode_reference
from birm_logs.format.names import (
    MEASURED_OPTIONAL,
    MEASURED_VECTORS,
    PLAN_STATUS_NAMES,
    STATUS_NAMES,
    Attachment,
    LogSource,
    RunKey,
    SchemaKey,
)
from birm_logs.format.proto import cycle_pb2
from birm_logs.io import log_file
from birm_logs.io.log_file import ChunkContent, LogFile, LostChunk
from birm_logs.io.name_lists import names_array
from birm_logs.io.table_fields import arrow_array, table_fields
from planner.errors import ModelError
from planner.planners.cycle_record import CycleRecord
from planner.robot.model import urdf_joints

JOINT_FIELDS = ("q", "dq", "dq_cmd", "lower", "upper")
"""Vector fields with one entry per joint of the log's URDF (columns ``q_0`` … ``q_{n-1}``)."""
VECTOR_WIDTHS = {
    "x": 3,
    "x_ref": 3,
    "xdot_ref": 3,
    "xdot_task": 3,
}
POSE_WIDTH = 7
LIST_FIELDS = ("a_rows", "b", "distances", "distance_points", "distance_obstacles", "active")
SCALARS_AFTER = (
    "iterations",
    "residual",
    "solve_time",
    "status",
    "kinetic_energy",
    "min_clearance",
)
RENAMED = {"kinetic_energy": "ke_command"}
"""Cycle fields whose column is named for what it is: the planner's logged kinetic energy is
that of its command, ½ q̇_cmdᵀM(q)q̇_cmd, not the measured one (birm_logs.read_cycles adds the
measured ``kinetic_energy``, as compare computes it)."""
STATUS_CATEGORIES = [*STATUS_NAMES.values(), "unknown"]


class NameTable:
    """The robot-point and obstacle names the cycles' distance indexes refer to, grown from
    the log's birm.NameTable messages (which must agree with each other)."""

    def __init__(self) -> None:
        self.points: list[str] = []
        self.obstacles: list[str] = []

    def update(self, payloads: list[bytes], path: Path) -> None:
        for p in payloads:
            try:
                t = cycle_pb2.NameTable.FromString(p)
            except DecodeError:
                raise CorruptLogError("a birm.NameTable does not parse", path) from None
            for mine, theirs in (
                (self.points, list(t.robot_points)),
                (self.obstacles, list(t.obstacles)),
            ):
                k = min(len(mine), len(theirs))
                if mine[:k] != theirs[:k]:
                    raise CorruptLogError("birm.NameTable messages disagree", path)
                mine.extend(theirs[k:])


def _decode_chunk(cc: ChunkContent, path: Path) -> Columns:
    """The cycles of one decompressed chunk, decoded while its bytes are still in the cache
    (the compiled parser reads the chunk's own bytes: no copy into a batch buffer)."""
    buf = np.frombuffer(cc.data, np.uint8)
    cols = decode_fast(buf, cc.starts, cc.ends)
    if cols is None:
        payloads = [bytes(buf[s:e]) for s, e in zip(cc.starts, cc.ends, strict=True)]
        try:
            cols = decode_reference(payloads)
        except DecodeError:
            raise CorruptLogError("a birm.Cycle message does not parse", path) from None
    return cols


def iter_columns(
    log: LogFile,
    names: NameTable,
    events: list[bytes] | None = None,
    *,
    per_chunk: bool = False,
) -> Iterator[Columns]:
    """The cycles of an open log as ``Columns``, a batch of about ``log_file.BATCH_BYTES`` of
    chunks at a time (``per_chunk``: one chunk at a time), updating ``names`` (and collecting
    event payloads into ``events``) as it goes. A log opened tolerantly costs only its
    unreadable chunks, each appended to its ``lost`` list with the number of readable cycles
    before it."""
    if log.lost is not None:
        yield from _iter_columns_tolerant(log, names, events, log.lost)
        return
    parts: list[Columns] = []
    size = 0
    # each chunk is decoded (its values copied out) before the next is read into the buffers
    for cc in log.chunk_contents(cycles_only=True, reuse_buffers=True):
        names.update(cc.names, log.path)
        if events is not None:
            events.extend(cc.events)
        if not len(cc.starts):
            continue
        cols = _decode_chunk(cc, log.path)
        if per_chunk:
            yield cols
            continue
        parts.append(cols)
        size += len(cc.data)
        if size >= log_file.BATCH_BYTES:
            yield Columns.concat(parts)
            parts, size = [], 0
    if parts:
        yield Columns.concat(parts)


def _iter_columns_tolerant(
    log: LogFile, names: NameTable, events: list[bytes] | None, lost: list[LostChunk]
) -> Iterator[Columns]:
    """One chunk at a time, so a chunk whose records do not parse costs only itself and each
    loss knows how many cycles came before it."""
    cycles = 0
    for cc in log.chunk_contents():
        for loss in lost:
            if loss.cycles_before < 0:
                loss.cycles_before = cycles
        try:
            names.update(cc.names, log.path)
            cols = _decode_chunk(cc, log.path) if len(cc.starts) else None
        except LogError as exc:
            lost.append(LostChunk(cc.offset, cc.offset + cc.length, exc.message, cycles))
            continue
        if events is not None:
            events.extend(cc.events)
        if cols is not None:
            cycles += cols.n
            yield cols
    for loss in lost:
        if loss.cycles_before < 0:
            loss.cycles_before = cycles


Joints = tuple[tuple[str, str], ...]
"""(name, type) of each joint of a log's URDF, in the order of q."""


def log_joints(log: LogFile) -> Joints | None:
    """The joints of the log's robot.urdf attachment; None when it is missing or does not
    build a model (the per-joint columns are then as wide as the data; ``check`` reports it)."""
    try:
        _, atts = log.run_records()
        return urdf_joints(atts[Attachment.URDF].decode("utf-8"))
    except (LogError, ModelError, KeyError, UnicodeDecodeError):
        return None


def read_columns(path: str | Path) -> tuple[Columns, NameTable, int, Joints | None]:
    """All cycles of a log read strictly, with its name table, schema version and joints."""
    names = NameTable()
    with LogFile(path) as log:
        joints = log_joints(log)
        parts = list(iter_columns(log, names))
        version = log.schema_version
    return Columns.concat(parts), names, version, joints


def _fixed_columns(
    name: str, offsets: np.ndarray, values: np.ndarray, n: int, nominal: int
) -> list[tuple[str, pa.Array]]:
    counts = np.diff(offsets)
    width = max(nominal, int(counts.max()) if n else 0)
    if n and (counts == width).all():
        mat = values.reshape(n, width)
        return [(f"{name}_{i}", arrow_array(np.ascontiguousarray(mat[:, i]))) for i in range(width)]
    mat = np.full((n, width), np.nan)
    mask = np.ones((n, width), bool)
    rows = np.repeat(np.arange(n), counts)
    cols = np.arange(values.size) - np.repeat(offsets[:-1], counts)
    mat[rows, cols] = values
    mask[rows, cols] = False
    return [(f"{name}_{i}", pa.array(mat[:, i], mask=mask[:, i])) for i in range(width)]


FixedParts = dict[str, list[tuple[np.ndarray, np.ndarray]]]
"""A vector field's (offsets, values) in each decoded chunk, in order (`parts_to_arrow`)."""


def _fixed_columns_of_parts(
    name: str, parts: list[tuple[np.ndarray, np.ndarray]], n: int, nominal: int
) -> list[tuple[str, pa.Array]]:
    """`_fixed_columns` of the parts concatenated, written straight into the columns when every
    cycle has the same width (the usual log): no concatenation of the field's values first."""
    counts = [np.diff(o) for o, _ in parts]
    width = max([nominal, *(int(c.max()) for c in counts if c.size)])
    if not n or not all((c == width).all() for c in counts):
        offsets, values = _concat_list(parts)
        return _fixed_columns(name, offsets, values, n, nominal)
    columns = [np.empty(n) for _ in range(width)]
    at = 0
    for c, (_, values) in zip(counts, parts, strict=True):
        m = c.size
        mat = values.reshape(m, width)
        for i in range(width):
            columns[i][at : at + m] = mat[:, i]
        at += m
    return [(f"{name}_{i}", arrow_array(columns[i])) for i in range(width)]


def _concat_list(parts: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """One field's (offsets, values) of the parts as `Columns.concat` joins them."""
    joined = Columns.concat([_one_list("f", o, v) for o, v in parts])
    return joined.lists["f"]


def _one_list(name: str, offsets: np.ndarray, values: np.ndarray) -> Columns:
    c = Columns(len(offsets) - 1)
    c.lists[name] = (offsets, values)
    return c


FIXED_FIELDS = (*JOINT_FIELDS, *VECTOR_WIDTHS, "base_pose", "plan_velocity")
"""The vector fields the table has one column per entry of."""


def parts_to_arrow(
    parts: list[Columns],
    names: NameTable,
    path: Path,
    schema_version: int,
    joints: Joints | None,
    *,
    measured_only: bool = False,
) -> pa.Table:
    """``columns_to_arrow(Columns.concat(parts), ...)``, the same table, without joining the
    vector fields of the chunks before they are split into their columns (a copy of ~40 % of a
    cycle's bytes into memory used once)."""
    if measured_only or len(parts) < 2:
        return columns_to_arrow(
            Columns.concat(parts), names, path, schema_version, joints, measured_only=measured_only
        )
    rest = Columns.concat(
        [
            Columns(p.n, p.scalars, {k: v for k, v in p.lists.items() if k not in FIXED_FIELDS})
            for p in parts
        ]
    )
    fixed = {name: [p.lists[name] for p in parts] for name in FIXED_FIELDS}
    return columns_to_arrow(rest, names, path, schema_version, joints, fixed_parts=fixed)


_STATUS_DICTIONARY = pa.array(STATUS_CATEGORIES)


def _list_array(offsets: np.ndarray, values: pa.Array) -> pa.Array:
    if offsets[-1] < 2**31 - 1:
        return pa.ListArray.from_arrays(arrow_array(offsets.astype(np.int32, copy=False)), values)
    return pa.LargeListArray.from_arrays(arrow_array(offsets), values)


def _names_array(ids: np.ndarray, table: list[str], what: str, path: Path) -> pa.Array:
    if ids.size and int(ids.max()) >= len(table):
        raise CorruptLogError(f"a {what} index is outside the name table", path)
    return names_array(ids, table)


def is_field_log(log: LogFile) -> bool:
    """The log's ``birm.run`` says ``source = "field"`` (measured data, no planner fields)."""
    meta, _ = log.run_records(attachments=False)
    return (meta or {}).get(RunKey.SOURCE, LogSource.PLANNER) == LogSource.FIELD


def measured_fields(cols: Columns) -> list[str]:
    """The vector fields a field log's table has: q and dq, and those of MEASURED_OPTIONAL
    that the log carries."""
    present = [name for name in MEASURED_OPTIONAL if cols.n and cols.lists[name][0][-1] > 0]
    return [*MEASURED_VECTORS, *present]


def columns_to_arrow(
    cols: Columns,
    names: NameTable,
    path: Path,
    schema_version: int,
    joints: Joints | None,
    *,
    measured_only: bool = False,
    fixed_parts: FixedParts | None = None,
    vectors: dict[str, list[np.ndarray]] | None = None,
) -> pa.Table:
    """The cycles table; per-joint columns are as wide as ``joints`` (the URDF's), or as the
    widest record when the log's URDF is unusable. ``measured_only`` (a field log): ``t``,
    ``index`` and the vector columns of ``measured_fields``; the planner's columns are absent,
    not NaN. ``fixed_parts`` (`parts_to_arrow`): the vector fields of FIXED_FIELDS per chunk,
    ``cols`` holding the others; ``vectors`` (birm_logs.io.direct_columns): those fields as
    their columns already, each as wide as the table's."""
    if measured_only:
        return _measured_table(cols, path, schema_version, joints)
    n = cols.n

    def fixed_columns(name: str, width: int) -> list[tuple[str, pa.Array]]:
        if vectors is not None:
            return [(f"{name}_{i}", arrow_array(c)) for i, c in enumerate(vectors[name])]
        if fixed_parts is not None:
            return _fixed_columns_of_parts(name, fixed_parts[name], n, width)
        return _fixed_columns(name, *cols.lists[name], n, width)

    n_joints = len(joints) if joints else 0
    out: list[tuple[str, pa.Array]] = [
        ("t", arrow_array(cols.scalars["t"])),
        ("index", arrow_array(cols.scalars["index"])),
    ]
    for name in JOINT_FIELDS:
        out += fixed_columns(name, n_joints)
    for name, width in VECTOR_WIDTHS.items():
        out += fixed_columns(name, width)
    for name in LIST_FIELDS:
        offsets, values = cols.lists[name]
        if name == "distance_points":
            arr = _names_array(values, names.points, "robot point", path)
        elif name == "distance_obstacles":
            arr = _names_array(values, names.obstacles, "obstacle", path)
        else:
            arr = arrow_array(values)
        out.append((name, _list_array(offsets, arr)))
    status = cols.scalars["status"]
    codes = np.where(
        (status >= 0) & (status < len(STATUS_NAMES)), status, len(STATUS_NAMES)
    ).astype(np.int8)
    for name in SCALARS_AFTER:
        if name == "status":
            out.append(
                (name, pa.DictionaryArray.from_arrays(arrow_array(codes), _STATUS_DICTIONARY))
            )
        else:
            out.append((RENAMED.get(name, name), arrow_array(cols.scalars[name])))
    out += fixed_columns("base_pose", POSE_WIDTH)
    plan_status = cols.scalars["plan_status"]
    if plan_status.size and (plan_status != 0).any():
        # a planner with a plan layer (ke-plan): its columns, absent from every other log
        out += fixed_columns("plan_velocity", n_joints)
        out.append(("plan_version", arrow_array(cols.scalars["plan_version"])))
        out.append(
            (
                "plan_status",
                pa.array([PLAN_STATUS_NAMES.get(int(v), "unknown") for v in plan_status]),
            )
        )
    return _finish(out, path, schema_version, joints)


def _finish(
    out: list[tuple[str, pa.Array]], path: Path, schema_version: int, joints: Joints | None
) -> pa.Table:
    """The table of ``out`` with each field's SI unit as its metadata ``{"unit": ...}``
    (birm_logs.format.units) and the schema metadata, made in one step (a table, then a
    table with units, then one with the metadata cost ~0.3 ms a read more)."""
    arrays = [a for _, a in out]
    meta = {SchemaKey.SCHEMA_VERSION: str(schema_version), SchemaKey.SOURCE: str(path)}
    if joints:
        meta[SchemaKey.JOINT_NAMES] = json.dumps([j for j, _ in joints])
    return pa.Table.from_arrays(arrays, schema=pa.schema(table_fields(out, joints), metadata=meta))


def _measured_table(
    cols: Columns, path: Path, schema_version: int, joints: Joints | None
) -> pa.Table:
    n = cols.n
    out: list[tuple[str, pa.Array]] = [
        ("t", arrow_array(cols.scalars["t"])),
        ("index", arrow_array(cols.scalars["index"])),
    ]
    widths = {**dict.fromkeys(JOINT_FIELDS, len(joints) if joints else 0), **VECTOR_WIDTHS}
    widths["base_pose"] = POSE_WIDTH
    for name in measured_fields(cols):
        out += _fixed_columns(name, *cols.lists[name], n, widths[name])
    return _finish(out, path, schema_version, joints)


def records(
    cols: Columns, names: NameTable, path: Path, joints: Joints | None
) -> Iterator[CycleRecord]:
    """The cycles of ``cols`` as ``CycleRecord`` objects, names resolved through ``names``;
    ``a_rows`` has one column per joint of ``joints`` (per entry of q without them)."""
    s = cols.scalars
    lists = {k: (o.tolist(), v) for k, (o, v) in cols.lists.items()}
    t, index, it = s["t"].tolist(), s["index"].tolist(), s["iterations"].tolist()
    res, st, ke, mc = (
        s["residual"].tolist(),
        s["solve_time"].tolist(),
        s["kinetic_energy"].tolist(),
        s["min_clearance"].tolist(),
    )
    status = s["status"].tolist()
    plan_version, plan_status = s["plan_version"].tolist(), s["plan_status"].tolist()
    for i in range(cols.n):

        def arr(name: str, i: int = i) -> np.ndarray:
            o, v = lists[name]
            return v[o[i] : o[i + 1]].copy()

        a, q = arr("a_rows"), arr("q")
        width = len(joints) if joints else max(q.size, 1)
        if a.size % width:
            raise CorruptLogError(
                f"cycle {index[i]}: a_rows has {a.size} entries, not a multiple of {width}", path
            )
        try:
            dp = [names.points[j] for j in arr("distance_points").tolist()]
            do = [names.obstacles[j] for j in arr("distance_obstacles").tolist()]
        except IndexError:
            raise CorruptLogError("a distance name index is outside the name table", path) from None
        yield CycleRecord(
            t=t[i],
            index=index[i],
            q=q,
            dq=arr("dq"),
            dq_cmd=arr("dq_cmd"),
            lower=arr("lower"),
            upper=arr("upper"),
            x=arr("x"),
            x_ref=arr("x_ref"),
            xdot_ref=arr("xdot_ref"),
            xdot_task=arr("xdot_task"),
            a_rows=a.reshape(-1, width),
            b=arr("b"),
            distances=arr("distances"),
            distance_points=dp,
            distance_obstacles=do,
            active=arr("active").astype(int).tolist(),
            iterations=it[i],
            residual=res[i],
            solve_time=st[i],
            status=STATUS_NAMES.get(status[i], "unknown"),  # type: ignore[arg-type]
            kinetic_energy=ke[i],
            base_pose=arr("base_pose"),
            min_clearance=mc[i],
            plan_velocity=arr("plan_velocity"),
            plan_version=plan_version[i],
            plan_status=PLAN_STATUS_NAMES.get(plan_status[i], "unknown"),
        )
