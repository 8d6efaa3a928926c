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
from planner.jit import njit


class FoxgloveTopic:
    TF: Final = "/tf"
    SCENE: Final = "/birm/scene"
    JOINT_STATES: Final = "/joint_states"
    ROBOT_DESCRIPTION: Final = "/robot_description"
    LOG: Final = "/birm/log"


STRING_SCHEMA: Final = "std_msgs.String"
"""The URDF travels as ``std_msgs.String {string data = 1}``: Foxglove has no string schema of
its own; this is ROS's std_msgs/String in protobuf (declared here, one field)."""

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


_SEC_CACHE: dict[int, bytes] = {}


def timestamp_fields(t_ns: int) -> bytes:
    """The fields of a google.protobuf.Timestamp of ``t_ns`` (ns since the epoch), both always
    written (so its length depends only on the two varints)."""
    sec, n = divmod(int(t_ns), 1_000_000_000)
    head = _SEC_CACHE.get(sec)
    if head is None:  # once per second of log time
        if len(_SEC_CACHE) > 64:
            _SEC_CACHE.clear()
        head = _SEC_CACHE[sec] = b"\x08" + varint(sec) + b"\x10"
    # nanos < 2**30: at most 5 varint bytes, written out without a loop
    if n < 1 << 14:
        return head + (bytes((n,)) if n < 128 else bytes((n & 127 | 128, n >> 7)))
    if n < 1 << 21:
        return head + bytes((n & 127 | 128, (n >> 7) & 127 | 128, n >> 14))
    if n < 1 << 28:
        return head + bytes((n & 127 | 128, (n >> 7) & 127 | 128, (n >> 14) & 127 | 128, n >> 21))
    return head + bytes(
        (n & 127 | 128, (n >> 7) & 127 | 128, (n >> 14) & 127 | 128, (n >> 21) & 127 | 128, n >> 28)
    )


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
    ``encode(timestamp_fields(t_ns), values)`` returns the bytes of ``build(timestamp(t_ns),
    values)`` (but for explicit zeros).
    """

    def __init__(self, build: Builder, n_values: int, n_stamps: int) -> None:
        self._build = build
        self.n_values = n_values
        self._n_stamps = n_stamps
        self._markers = _markers(n_values)
        self._layouts: dict[int, tuple[NDArray[np.uint8], NDArray[np.intp], NDArray[np.intp]]] = {}

    def _layout(self, ts: bytes) -> tuple[NDArray[np.uint8], NDArray[np.intp], NDArray[np.intp]]:
        # a template timestamp of the same encoded length with no zero field (the class would
        # leave a zero out)
        n_sec, n_nanos = _varint_lengths(ts)
        sec = (1 << (7 * (n_sec - 1))) | 0x55
        nanos = (1 << (7 * (n_nanos - 1))) | 0x2A
        probe = b"\x08" + varint(sec) + b"\x10" + varint(nanos)
        raw = self._build(Timestamp(seconds=sec, nanos=nanos), self._markers).SerializeToString()
        ts_at = _all(raw, probe)
        val_at = [_all(raw, np.float64(m).tobytes()) for m in self._markers]
        if (
            len(probe) != len(ts)
            or len(ts_at) != self._n_stamps
            or any(len(a) != 1 for a in val_at)
        ):
            raise AssertionError("template markers are not unique")  # pragma: no cover
        layout = (
            np.frombuffer(raw, np.uint8).copy(),
            np.asarray(ts_at, np.intp),
            np.asarray([a[0] for a in val_at], np.intp),
        )
        self._layouts[len(ts)] = layout
        return layout

    def encode(self, ts: bytes, values: np.ndarray) -> bytes:
        """The message with timestamp ``ts`` (`timestamp_fields` bytes) and ``values`` (a
        contiguous float64 array of ``n_values``)."""
        layout = self._layouts.get(len(ts))
        if layout is None:
            layout = self._layout(ts)
        raw, ts_at, val_at = layout
        return _patch(raw, np.frombuffer(ts, np.uint8), ts_at, values, val_at).tobytes()


@njit
def _patch(
    raw: NDArray[np.uint8],
    ts: NDArray[np.uint8],
    ts_at: NDArray[np.intp],
    values: NDArray[np.float64],
    val_at: NDArray[np.intp],
) -> NDArray[np.uint8]:
    """A copy of ``raw`` with ``ts`` at each of ``ts_at`` and value k at ``val_at[k]``."""
    out = raw.copy()
    n = ts.shape[0]
    for i in range(ts_at.shape[0]):
        o = ts_at[i]
        for j in range(n):
            out[o + j] = ts[j]
    vb = values.view(np.uint8)
    for i in range(val_at.shape[0]):
        o = val_at[i]
        for j in range(8):
            out[o + j] = vb[8 * i + j]
    return out


def _varint_lengths(ts: bytes) -> tuple[int, int]:
    """(bytes of the seconds varint, bytes of the nanos varint) of `timestamp_fields` bytes."""
    i = 1
    while ts[i] & 0x80:
        i += 1
    return i, len(ts) - 2 - i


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
