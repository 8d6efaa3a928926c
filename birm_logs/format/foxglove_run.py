"""The Foxglove channels of one run, whatever carries them (an MCAP file, a live server).

`FoxgloveRun` turns the run description and each `CycleRecord` into messages on the topics of
`FoxgloveTopic`; a recorder (birm_logs.io.foxglove_channels) or a live view
(birm_logs.viz.live_view) puts them on its own channels. Per cycle: /tf and /joint_states
(always), the nearest pair on /birm/scene at most `scene_rate_hz` in log time (it is measured, see
foxglove_scene), a /birm/log line when the status changes. Once: /robot_description and the
static /birm/scene.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np

from birm_logs.format.foxglove_messages import (
    FOXGLOVE_DESCRIPTORS,
    STRING_SCHEMA,
    FoxgloveTopic,
    descriptor_set,
    frame_transforms,
    joint_states,
    log_message,
    string_descriptor_set,
    string_message,
    timestamp_fields,
)
from birm_logs.format.foxglove_robot import robot_frames
from birm_logs.format.foxglove_scene import NearestPair, nearest_pair_update, static_scene
from planner.errors import PlannerError
from planner.planners.cycle_record import CycleRecord, RunInfo

SCENE_RATE_HZ: Final = 5.0
"""Default rate (per second of log time) of the nearest-pair line: ~100 µs to measure, so every
cycle at 50 Hz would double a controller's recording cost; 5 Hz follows the motion smoothly."""

_STATUS_LEVEL: Final = {"ok": "info", "relaxed": "warning", "infeasible": "error", "error": "error"}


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
        if f is None:
            self._tf = frame_transforms([("world", "platform")], {}, 1)
        else:
            self._tf = frame_transforms(f.edges, f.fixed, 1 + f.n)
        self._tf_values = np.zeros(self._tf.n_values)
        self._moving = self._tf_values[7:].reshape(self.n, 7)
        self._js = None if f is None else joint_states(f.joint_names)
        self._js_values = np.zeros(2 * self.n)
        self._period_s = 1.0 / scene_rate_hz if scene_rate_hz > 0 else math.inf
        self._next_scene_t = -math.inf
        self._status = "ok"
        self._ts_ns = -1
        self._ts = b""
        self._nearest: NearestPair | None = None
        if f is not None and info.obstacles:
            try:
                self._nearest = NearestPair(info, f)
            except (PlannerError, ValueError, KeyError, TypeError):
                self._nearest = None  # a scenario the planner cannot rebuild: no line

    def static_messages(self, t_ns: int) -> list[tuple[str, bytes]]:
        """/robot_description and the static /birm/scene (bridge, capsules)."""
        capsules = [] if self.frames is None else self.frames.capsules()
        return [
            (FoxgloveTopic.ROBOT_DESCRIPTION, string_message(self.info.urdf)),
            (FoxgloveTopic.SCENE, static_scene(self.info, capsules, t_ns)),
        ]

    def _stamp(self, t_ns: int) -> bytes:
        if t_ns != self._ts_ns:  # /tf and /joint_states of a cycle share it
            self._ts_ns, self._ts = t_ns, timestamp_fields(t_ns)
        return self._ts

    def tf(self, record: CycleRecord, t_ns: int) -> bytes | None:
        q = record.q
        v = self._tf_values
        v[:7] = record.base_pose
        if self.n:
            if len(q) != self.n:
                return None
            self.frames.moving(np.asarray(q, float), self._moving)  # type: ignore[union-attr]
        return self._tf.encode(self._stamp(t_ns), v)

    def joint_states(self, record: CycleRecord, t_ns: int) -> bytes | None:
        if self._js is None or len(record.q) != self.n or len(record.dq) != self.n:
            return None
        v = self._js_values
        v[: self.n] = record.q
        v[self.n :] = record.dq
        return self._js.encode(self._stamp(t_ns), v)

    def scene(self, record: CycleRecord, t_ns: int) -> bytes | None:
        """The nearest-pair line when its period has passed (log time), else None."""
        if self._nearest is None or record.t < self._next_scene_t:
            return None
        self._next_scene_t = record.t + self._period_s
        try:
            got = self._nearest.measure(record)
        except (PlannerError, ValueError):
            return None
        if got is None:
            return None
        a, b, d, label = got
        return nearest_pair_update(t_ns, a, b, d, self.info.d_s, label)

    def status_log(self, record: CycleRecord, t_ns: int) -> bytes | None:
        """A /birm/log line when the cycle's status differs from the previous cycle's."""
        status = record.status
        if status == self._status:
            return None
        previous, self._status = self._status, status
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
