"""Foxglove's well-known messages, encoded with the published schemas (foxglove-schemas-protobuf).

The rare messages (scene, log lines, the URDF) are built with the package's classes. The two
that go out every cycle (``/tf``, ``/joint_states``) would cost ~15 µs and ~4 µs each that way,
more than the whole birm.Cycle; so `PatchedMessage` lets the published class serialize a message
once with marker values, and per cycle only the timestamp bytes and the doubles are written into
a copy of those bytes (the layout of a message with the same names and the same timestamp
length does not change). The result is what the class itself would produce, except that a 0.0
is written out instead of left implicit (valid protobuf; every parser reads the same message);
tests/viz/test_foxglove_channels.py decodes them with the published classes.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Final

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointState_pb2 import JointState
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf import descriptor_pb2
from google.protobuf.descriptor import Descriptor, FileDescriptor
from google.protobuf.message import Message
from google.protobuf.timestamp_pb2 import Timestamp
from numpy.typing import NDArray

from birm_logs.format.cycle_encoder import varint
from birm_logs.format.cycle_wire import put_varint
from birm_logs.format.names import FoxgloveTopic
from planner.jit import njit, njit_inline

FOXGLOVE_DESCRIPTORS: Final[dict[str, Descriptor]] = {
    FoxgloveTopic.TF: FrameTransforms.DESCRIPTOR,
    FoxgloveTopic.SCENE: SceneUpdate.DESCRIPTOR,
    FoxgloveTopic.JOINT_STATES: JointStates.DESCRIPTOR,
    FoxgloveTopic.LOG: Log.DESCRIPTOR,
}

LOG_LEVELS: Final[dict[str, Log.Level.ValueType]] = {
    "debug": Log.DEBUG,
    "info": Log.INFO,
    "warning": Log.WARNING,
    "error": Log.ERROR,
}


def descriptor_set(desc: Descriptor) -> bytes:
    """The FileDescriptorSet of ``desc``'s file and everything it imports (an MCAP protobuf
    schema: self-describing, so a reader needs no copy of the .proto files)."""
    fds = descriptor_pb2.FileDescriptorSet()
    seen: set[str] = set()

    def add(fd: FileDescriptor) -> None:
        if fd.name in seen:
            return
        seen.add(fd.name)
        for dep in fd.dependencies:
            add(dep)
        fd.CopyToProto(fds.file.add())

    add(desc.file)
    return fds.SerializeToString()


def string_descriptor_set() -> bytes:
    """The FileDescriptorSet of `STRING_SCHEMA`."""
    f = descriptor_pb2.FileDescriptorProto(name="std_msgs/String.proto", package="std_msgs")
    f.syntax = "proto3"
    msg = f.message_type.add(name="String")
    msg.field.add(
        name="data",
        number=1,
        type=descriptor_pb2.FieldDescriptorProto.TYPE_STRING,
        label=descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL,
    )
    return descriptor_pb2.FileDescriptorSet(file=[f]).SerializeToString()


def string_message(text: str) -> bytes:
    """``std_msgs.String{data: text}``."""
    data = text.encode()
    return b"\x0a" + varint(len(data)) + data if data else b""


def timestamp(t_ns: int) -> Timestamp:
    sec, nanos = divmod(int(t_ns), 1_000_000_000)
    return Timestamp(seconds=sec, nanos=nanos)


def _markers(n: int) -> list[float]:
    # distinct doubles; `_layout` checks that each occurs once in the template
    return [
        float.fromhex(f"0x1.{0x3A5A5A5A5A5A5 + 0x111 * k:013x}p{(k % 64) - 20:+d}")
        for k in range(n)
    ]


Builder = Callable[[Timestamp, Sequence[float]], Message]


class PatchedMessage:
    """A message serialized once by its published class, then re-used with new values.

    ``build(stamp, values)`` makes the message with timestamp ``stamp`` (in every place that
    takes the message's timestamp) and the ``n_values`` doubles ``values`` in its double fields;
    ``encode(t_ns, values)`` returns the bytes of ``build(timestamp(t_ns), values)`` (but for
    explicit zeros). The layout depends on the lengths of the two varints of the timestamp: one
    template per nanoseconds length (1–5 bytes) for the seconds length of the current time,
    all filled in by one compiled call.
    """

    def __init__(self, build: Builder, n_values: int, n_stamps: int) -> None:
        self._build = build
        self.n_values = n_values
        self._n_stamps = n_stamps
        self._markers = _markers(n_values)
        self._sec_range = (0, -1)  # seconds whose varint has the templates' length

    def _layouts(self, sec: int) -> None:
        n_sec = len(varint(sec))
        lo = 0 if n_sec == 1 else 1 << (7 * (n_sec - 1))
        probe_sec = lo | 0x55  # no zero field: the class would leave a zero out
        raws, ts_at, val_at = [], [], []
        for n_nanos in range(1, 6):
            nanos = (1 << (7 * (n_nanos - 1))) | 0x2A if n_nanos > 1 else 0x2A
            probe = b"\x08" + varint(probe_sec) + b"\x10" + varint(nanos)
            stamp = Timestamp(seconds=probe_sec, nanos=nanos)
            raw = self._build(stamp, self._markers).SerializeToString()
            at = _all(raw, probe)
            vals = [_all(raw, np.float64(m).tobytes()) for m in self._markers]
            if len(at) != self._n_stamps or any(len(a) != 1 for a in vals):
                raise AssertionError("template markers are not unique")  # pragma: no cover
            raws.append(raw)
            ts_at.append(at)
            val_at.append([a[0] for a in vals])
        width = max(len(r) for r in raws)
        self._tpl = np.zeros((5, width), np.uint8)
        for i, raw in enumerate(raws):
            self._tpl[i, : len(raw)] = np.frombuffer(raw, np.uint8)
        self._len = np.array([len(r) for r in raws], np.int64)
        self._ts_at = np.array(ts_at, np.int64).reshape(5, self._n_stamps)
        self._val_at = np.array(val_at, np.int64).reshape(5, self.n_values)
        self._sec_range = (lo, 1 << (7 * n_sec))

    @property
    def seconds_range(self) -> tuple[int, int]:
        """The seconds [lo, hi) of the timestamps the current layout is for."""
        return self._sec_range

    def encode(self, t_ns: int, values: NDArray[np.float64]) -> bytes:
        """The message at ``t_ns`` (ns since the epoch, < 2**63) with ``values`` (a contiguous
        float64 array of ``n_values``)."""
        return patch(t_ns, values, *self.layout(t_ns)).tobytes()

    def layout(
        self, t_ns: int
    ) -> tuple[NDArray[np.uint8], NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
        """The arrays `_patch` takes after ``t_ns`` and ``values`` (for a compiled caller)."""
        sec = t_ns // 1_000_000_000
        lo, hi = self._sec_range
        if not lo <= sec < hi:
            self._layouts(sec)
        return self._tpl, self._len, self._ts_at, self._val_at


@njit
def patch(
    t_ns: int,
    values: NDArray[np.float64],
    tpl: NDArray[np.uint8],
    lens: NDArray[np.int64],
    ts_at: NDArray[np.int64],
    val_at: NDArray[np.int64],
) -> NDArray[np.uint8]:
    """The template for the timestamp's nanoseconds length, with the timestamp fields
    (``0x08 <seconds> 0x10 <nanos>``) at each of its ``ts_at`` and value k at ``val_at``."""
    out = np.empty(tpl.shape[1], np.uint8)
    end = put_patched(out, 0, t_ns, values, tpl, lens, ts_at, val_at)
    return out[:end]


@njit_inline
def put_patched(
    buf: NDArray[np.uint8],
    at: int,
    t_ns: int,
    values: NDArray[np.float64],
    tpl: NDArray[np.uint8],
    lens: NDArray[np.int64],
    ts_at: NDArray[np.int64],
    val_at: NDArray[np.int64],
) -> int:
    """`patch`'s message written at ``buf[at]`` (room for ``tpl.shape[1]`` bytes); the index
    after it."""
    n_stamps, n_values = ts_at.shape[1], val_at.shape[1]
    stamps, vals = ts_at.reshape(5 * n_stamps), val_at.reshape(5 * n_values)
    return put_template(
        buf, at, t_ns, values, tpl, 0, lens, 0, stamps, 0, n_stamps, vals, 0, n_values
    )


@njit_inline
def put_patched_packed(
    buf: NDArray[np.uint8],
    at: int,
    t_ns: int,
    values: NDArray[np.float64],
    tpl: NDArray[np.uint8],
    column: int,
    lay: NDArray[np.int64],
    o: int,
    n_stamps: int,
    n_values: int,
) -> int:
    """`put_patched` of a template whose rows start at ``tpl[:, column]`` and whose lengths,
    stamp and value positions follow each other in ``lay`` from ``lay[o]``
    (foxglove_robot.pack_layouts)."""
    o_ts = o + 5
    o_val = o_ts + 5 * n_stamps
    return put_template(
        buf, at, t_ns, values, tpl, column, lay, o, lay, o_ts, n_stamps, lay, o_val, n_values
    )


@njit_inline
def put_template(
    buf: NDArray[np.uint8],
    at: int,
    t_ns: int,
    values: NDArray[np.float64],
    tpl: NDArray[np.uint8],
    column: int,
    lens: NDArray[np.int64],
    o_len: int,
    stamps: NDArray[np.int64],
    o_ts: int,
    n_stamps: int,
    vals: NDArray[np.int64],
    o_val: int,
    n_values: int,
) -> int:
    """The template row for the timestamp's nanoseconds length (``tpl[row, column:]``, of
    ``lens[o_len + row]`` bytes) at ``buf[at]``, with ``0x08 <seconds> 0x10 <nanos>`` at
    each of its stamp positions (``stamps[o_ts + row * n_stamps + i]``) and value k's bytes at
    ``vals[o_val + row * n_values + k]``; the index after it."""
    sec = t_ns // 1_000_000_000
    nanos = t_ns - sec * 1_000_000_000
    row = 0
    v = nanos
    while v >= 128:
        v >>= 7
        row += 1
    size = lens[o_len + row]
    for j in range(size):
        buf[at + j] = tpl[row, column + j]
    for i in range(n_stamps):
        o = at + stamps[o_ts + row * n_stamps + i]
        buf[o] = 8
        o = put_varint(buf, o + 1, sec)
        buf[o] = 16
        put_varint(buf, o + 1, nanos)
    vb = values.view(np.uint8)
    for i in range(n_values):
        o = at + vals[o_val + row * n_values + i]
        for j in range(8):
            buf[o + j] = vb[8 * i + j]
    return at + size


def _all(raw: bytes, pat: bytes) -> list[int]:
    out, p = [], raw.find(pat)
    while p != -1:
        out.append(p)
        p = raw.find(pat, p + 1)
    return out


# ---------------------------------------------------------------------- the per-cycle messages
Pose7 = Sequence[float]  # x, y, z, qx, qy, qz, qw


def frame_transforms(
    edges: Sequence[tuple[str, str]], fixed: Mapping[int, Pose7], n_moving: int
) -> PatchedMessage:
    """``/tf`` for the parent→child ``edges``: those at the indexes in ``fixed`` carry those
    poses, the others (``n_moving``, in order) take 7 values each per message."""

    def build(stamp: Timestamp, values: Sequence[float]) -> Message:
        msg = FrameTransforms()
        k = 0
        for i, (parent, child) in enumerate(edges):
            pose = fixed.get(i)
            if pose is None:
                pose = values[7 * k : 7 * k + 7]
                k += 1
            tf: FrameTransform = msg.transforms.add(parent_frame_id=parent, child_frame_id=child)
            tf.timestamp.CopyFrom(stamp)
            tf.translation.x, tf.translation.y, tf.translation.z = pose[:3]
            r = tf.rotation
            r.x, r.y, r.z, r.w = pose[3:7]
        return msg

    return PatchedMessage(build, 7 * n_moving, len(edges))


def joint_states(names: Sequence[str]) -> PatchedMessage:
    """``/joint_states``: per message the positions, then the velocities, of ``names``."""
    n = len(names)

    def build(stamp: Timestamp, values: Sequence[float]) -> Message:
        return JointStates(
            timestamp=stamp,
            joints=[
                JointState(name=name, position=values[i], velocity=values[n + i])
                for i, name in enumerate(names)
            ],
        )

    return PatchedMessage(build, 2 * n, 1)


# ---------------------------------------------------------------------- the rare messages
def log_message(t_ns: int, level: str, text: str, name: str = "birm") -> bytes:
    return Log(
        timestamp=timestamp(t_ns), level=LOG_LEVELS.get(level, Log.INFO), message=text, name=name
    ).SerializeToString()


def rgba(r: float, g: float, b: float, a: float = 1.0) -> Color:
    return Color(r=r, g=g, b=b, a=a)


def clearance_color(distance_m: float, d_s: float) -> Color:
    """Red at or below d_s (the damper's stop distance), yellow up to 4 d_s, green beyond."""
    if not distance_m > d_s:
        return rgba(0.9, 0.1, 0.1)
    if distance_m < 4 * d_s:
        return rgba(0.95, 0.8, 0.1)
    return rgba(0.2, 0.8, 0.3)
