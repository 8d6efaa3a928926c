"""The Foxglove channels of a birm log, on the recorder's MCAP writer (``Recorder(...,
foxglove=True)``, the default): /tf, /joint_states, /birm/scene, /robot_description, /birm/log.

Readers and analyses never look at them (they read /birm/cycle); they are there so that
Foxglove's 3D, joint and log panels and rerun's MCAP loader show the run without birm.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from birm_logs.format.foxglove_messages import log_message
from birm_logs.format.foxglove_run import FoxgloveRun, foxglove_schemas
from birm_logs.format.names import MESSAGE_ENCODING, SCHEMA_ENCODING, FoxgloveTopic
from birm_logs.io.cycle_frames import CycleFrames
from birm_logs.mcap.writer import McapFileWriter
from planner.planners.cycle_record import CycleRecord, RunInfo


class FoxgloveChannels:
    """Registers the channels on ``w`` and writes the run's static messages at ``t0_ns``."""

    def __init__(self, w: McapFileWriter, info: RunInfo, t0_ns: int) -> None:
        self._w = w
        self.run = FoxgloveRun(info)
        self._ch: dict[str, int] = {}
        for s in foxglove_schemas():
            sid = w.register_schema(s.name, SCHEMA_ENCODING, s.data)
            self._ch[s.topic] = w.register_channel(s.topic, MESSAGE_ENCODING, sid, {})
            w.keep_apart(self._ch[s.topic])  # chunks of their own: readers of /birm/cycle skip them
        run, ch = self.run, self._ch
        self._per_cycle: tuple[tuple[Callable[[CycleRecord, int], bytes | None], int], ...] = (
            (run.tf, ch[FoxgloveTopic.TF]),
            (run.joint_states, ch[FoxgloveTopic.JOINT_STATES]),
            (run.scene, ch[FoxgloveTopic.SCENE]),
            (run.status_log, ch[FoxgloveTopic.LOG]),
        )
        self._tf, self._js = ch[FoxgloveTopic.TF], ch[FoxgloveTopic.JOINT_STATES]
        self._log = ch[FoxgloveTopic.LOG]
        for topic, data in self.run.static_messages(t0_ns):
            w.add_message(self._ch[topic], t0_ns, t0_ns, data)

    def in_cycle_frames(self, frames: CycleFrames) -> bool:
        """Let ``frames`` write /tf and /joint_states with each cycle (compiled) when the run's
        frame tree allows it; then call `after_cycle_frames`, not `cycle`, for the rest."""
        run = self.run
        if run.frames is None or run.frames.chain is None or run.n != frames.n_joints:
            return False
        frames.with_foxglove(self._tf, self._js, run.packed)
        return True

    def after_cycle_frames(self, record: CycleRecord, t_ns: int, publish_ns: int) -> None:
        """The cycle's Foxglove messages but /tf and /joint_states (see `in_cycle_frames`)."""
        run = self.run
        try:
            if record.t < run.next_scene_t and record.status == run.status:
                return  # (most cycles: no nearest-pair line due, no status change)
            for make, channel in self._per_cycle[2:]:
                data = make(record, t_ns)
                if data is not None:
                    self._w.chunk.put_message(channel, t_ns, publish_ns, data, 0)
        except (ValueError, TypeError, IndexError, OverflowError):
            pass

    def cycle(self, record: CycleRecord, t_ns: int, publish_ns: int) -> None:
        """The cycle's Foxglove messages, into the open chunk after its /birm/cycle message (the
        caller seals the chunk when it is full: a cycle's messages share a chunk). A record they
        cannot show (arrays of other sizes than the URDF's, say) is left out of them:
        /birm/cycle has it all."""
        try:  # noqa: SIM105 - a try costs nothing per cycle, contextlib.suppress ~0.3 µs
            self._cycle(record, t_ns, publish_ns)
        except (ValueError, TypeError, IndexError, OverflowError):
            pass

    def _cycle(self, record: CycleRecord, t_ns: int, publish_ns: int) -> None:
        put = self._w.chunk.put_message

        def add(channel: int, t_ns: int, publish_ns: int, data: bytes) -> None:
            put(channel, t_ns, publish_ns, data, 0)

        both = self.run.tf_and_joint_states(record, t_ns)
        if both is not None:
            add(self._tf, t_ns, publish_ns, both[0])
            add(self._js, t_ns, publish_ns, both[1])
            parts = self._per_cycle[2:]
        else:
            parts = self._per_cycle
        for make, channel in parts:
            data = make(record, t_ns)
            if data is not None:
                add(channel, t_ns, publish_ns, data)

    def event(self, t_ns: int, level: str, text: str) -> None:
        self._w.add_message(self._log, t_ns, time.time_ns(), log_message(t_ns, level, text))
