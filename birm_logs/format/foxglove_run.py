"""The Foxglove channels of one run, whatever carries them (an MCAP file, a live server).

`FoxgloveRun` turns the run description and each `CycleRecord` into messages on the topics of
`FoxgloveTopic`; a recorder (birm_logs.io.foxglove_channels) or a live view
(birm_logs.viz.live_view) puts them on its own channels. Per cycle: /tf and /joint_states
(always), the nearest pair on /birm/scene at most `scene_rate_hz` in log time (it is measured, see
foxglove_scene), a /birm/log line when the status changes. Once: /robot_description, the
static /birm/scene and the /tf entries of fixed links.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from birm_logs.format.foxglove_messages import (
    FOXGLOVE_DESCRIPTORS,
    PatchedMessage,
    descriptor_set,
    frame_transforms,
    joint_states,
    log_message,
    string_descriptor_set,
    string_message,
)
from birm_logs.format.foxglove_robot import pack_layouts, robot_frames, tf_and_joint_states
from birm_logs.format.foxglove_scene import NearestPair, nearest_pair_update, static_scene
from birm_logs.format.names import STRING_SCHEMA, FoxgloveTopic
from planner.errors import PlannerError
from planner.planners.cycle_record import CycleRecord, RunInfo

SCENE_RATE_HZ: Final = 0.5
"""Default rate (per second of log time) of the nearest-pair line: finding its end points takes
~50 µs warm and 250–400 µs inside a recording loop (cold caches between calls), many times the
recorder's whole cycle (~15 µs); every 2 s of log time it adds ~2 µs per 50 Hz cycle and keeps the
recorder with the Foxglove channels under 2x the recorder without them
(tests/benchmarks/bench_foxglove.py). The capsules follow /tf every cycle."""

_STATUS_LEVEL: Final = {"ok": "info", "relaxed": "warning", "infeasible": "error", "error": "error"}


def _f64(x: object) -> np.ndarray:
    """``x`` as a float64 array (the planner's records already are: no copy)."""
    if type(x) is np.ndarray and x.dtype == np.float64:
        return x
    return np.atleast_1d(np.asarray(x, np.float64))


@dataclass(frozen=True)
class FoxgloveSchema:
    topic: str
    name: str
    data: bytes
    """A protobuf FileDescriptorSet."""


def foxglove_schemas() -> list[FoxgloveSchema]:
    """Every Foxglove topic of a birm log with its schema, in channel order."""
    out = [
        FoxgloveSchema(topic, desc.full_name, descriptor_set(desc))
        for topic, desc in FOXGLOVE_DESCRIPTORS.items()
    ]
    out.append(
        FoxgloveSchema(FoxgloveTopic.ROBOT_DESCRIPTION, STRING_SCHEMA, string_descriptor_set())
    )
    return out


class FoxgloveRun:
    """Encodes one run's Foxglove messages (not thread-safe: one per recorder or live view)."""

    def __init__(self, info: RunInfo, *, scene_rate_hz: float = SCENE_RATE_HZ) -> None:
        self.info = info
        self.frames = robot_frames(info.urdf, info.ee_frame)
        f = self.frames
        self.n = 0 if f is None else f.n
        # per cycle what moves; the fixed links (the platform mount, fixed joints) once, at the
        # start (a viewer keeps a transform until a newer one comes)
        if f is None:
            self._tf = frame_transforms([("world", "platform")], {}, 1)
            self._tf_fixed: PatchedMessage | None = None
        else:
            moving = [e for i, e in enumerate(f.edges) if i not in f.fixed]
            self._tf = frame_transforms(moving, {}, 1 + f.n)
            fixed = [f.edges[i] for i in f.fixed]
            poses = {k: f.fixed[i] for k, i in enumerate(f.fixed)}
            self._tf_fixed = frame_transforms(fixed, poses, 0) if fixed else None
        self._tf_values = np.zeros(self._tf.n_values)
        self._js = None if f is None else joint_states(f.joint_names)
        self._js_values = np.zeros(2 * self.n)
        self._packed: tuple[np.ndarray, NDArray[np.uint8], NDArray[np.int64]] | None = None
        self._packed_ns = (0, 0)
        self._period_s = 1.0 / scene_rate_hz if scene_rate_hz > 0 else math.inf
        self.next_scene_t = -math.inf
        """Log time (s) from which the next nearest-pair line is due."""
        self.status = "ok"
        """The last cycle's status (a /birm/log line when it changes)."""
        self._nearest: NearestPair | None = None
        if f is not None and info.obstacles and info.d_s is not None:
            try:
                self._nearest = NearestPair(info, f)
            except (PlannerError, ValueError, KeyError, TypeError):
                self._nearest = None  # a scenario the planner cannot rebuild: no line
        if self._nearest is None:
            self.next_scene_t = math.inf  # never due

    def static_messages(self, t_ns: int) -> list[tuple[str, bytes]]:
        """/robot_description, the static /birm/scene (bridge, capsules) and the fixed links on
        /tf."""
        capsules = [] if self.frames is None else self.frames.capsules()
        out = [
            (FoxgloveTopic.ROBOT_DESCRIPTION, string_message(self.info.urdf)),
            (FoxgloveTopic.SCENE, static_scene(self.info, capsules, t_ns)),
        ]
        if self._tf_fixed is not None:
            out.append((FoxgloveTopic.TF, self._tf_fixed.encode(t_ns, np.zeros(0))))
        return out

    def tf(self, record: CycleRecord, t_ns: int) -> bytes | None:
        q, pose = _f64(record.q), _f64(record.base_pose)
        v = self._tf_values
        if len(pose) != 7:
            return None
        if self.frames is None:
            v[:] = pose
        elif len(q) != self.n:
            return None
        else:
            self.frames.entries(pose, q, self._tf_values.reshape(1 + self.n, 7))
        return self._tf.encode(t_ns, v)

    def tf_and_joint_states(self, record: CycleRecord, t_ns: int) -> tuple[bytes, bytes] | None:
        """`tf` and `joint_states` in one compiled call for the usual record (float64 arrays
        of the URDF's sizes, a serial chain); None otherwise (then call them one by one)."""
        args = self.kernel_inputs(record, t_ns)
        if args is None:
            return None
        tf, js = tf_and_joint_states(t_ns, *args)
        return tf.tobytes(), js.tobytes()

    def kernel_inputs(self, record: CycleRecord, t_ns: int) -> tuple[Any, ...] | None:
        """The arguments after ``t_ns`` of `foxglove_robot.tf_and_joint_states` for ``record``
        (base pose, q, q̇, the chain, the value buffers, both templates' layouts), or None
        when the record is not the usual one (see `tf_and_joint_states`)."""
        f, q, dq, pose = self.frames, record.q, record.dq, record.base_pose
        if (
            f is None
            or f.chain is None
            or self._js is None
            or type(q) is not np.ndarray
            or type(dq) is not np.ndarray
            or type(pose) is not np.ndarray
            or q.dtype != np.float64
            or dq.dtype != np.float64
            or pose.dtype != np.float64
            or len(q) != self.n
            or len(dq) != self.n
            or len(pose) != 7
        ):
            return None
        return (
            pose,
            q,
            dq,
            f.kernel_chain,
            self._tf_values,
            self._js_values,
            *self._tf.layout(t_ns),
            *self._js.layout(t_ns),
        )

    def packed(self, t_ns: int) -> tuple[np.ndarray, NDArray[np.uint8], NDArray[np.int64]] | None:
        """(chain, templates, layout) of `foxglove_robot.put_tf` / `put_joint_states` for a
        message at ``t_ns``, or None without a serial chain (then use `tf_and_joint_states`'s
        callers). Rebuilt only when the seconds' varint length changes."""
        lo, hi = self._packed_ns
        if lo <= t_ns < hi:
            return self._packed
        f = self.frames
        if f is None or f.chain is None or self._js is None:
            return None
        tpl, lay = pack_layouts(self._tf.layout(t_ns), self._js.layout(t_ns))
        sec_lo, sec_hi = self._tf.seconds_range
        self._packed = (f.kernel_chain, tpl, lay)
        self._packed_ns = (sec_lo * 1_000_000_000, sec_hi * 1_000_000_000)
        return self._packed

    def joint_states(self, record: CycleRecord, t_ns: int) -> bytes | None:
        q, dq, n = record.q, record.dq, self.n
        if self._js is None or len(q) != n or len(dq) != n:
            return None
        v = self._js_values
        v[:n] = q
        v[n:] = dq
        return self._js.encode(t_ns, v)

    def scene(self, record: CycleRecord, t_ns: int) -> bytes | None:
        """The nearest-pair line when its period has passed (log time), else None."""
        if self._nearest is None or record.t < self.next_scene_t:
            return None
        self.next_scene_t = record.t + self._period_s
        try:
            got = self._nearest.measure(record)
        except (PlannerError, ValueError):
            return None
        if got is None:
            return None
        a, b, d = got
        return nearest_pair_update(t_ns, a, b, d, float(self.info.d_s or 0.0))

    def status_log(self, record: CycleRecord, t_ns: int) -> bytes | None:
        """A /birm/log line when the cycle's status differs from the previous cycle's."""
        status = record.status
        if status == self.status:
            return None
        previous, self.status = self.status, status
        text = f"cycle {record.index}: status {previous} -> {status}"
        return log_message(t_ns, _STATUS_LEVEL.get(status, "warning"), text)

    def cycle(
        self, record: CycleRecord, t_ns: int, *, status: bool = True
    ) -> list[tuple[str, bytes]]:
        """Every message of one cycle (the live view's path; the recorder calls the parts);
        ``status=False`` leaves out the status line (a caller that checks every cycle)."""
        out = []
        parts = [
            (FoxgloveTopic.TF, self.tf),
            (FoxgloveTopic.JOINT_STATES, self.joint_states),
            (FoxgloveTopic.SCENE, self.scene),
        ]
        if status:
            parts.append((FoxgloveTopic.LOG, self.status_log))
        for topic, make in parts:
            data = make(record, t_ns)
            if data is not None:
                out.append((topic, data))
        return out
