"""The MCAP sink of the planner: one ``birm.Cycle`` message per control cycle.

Crash safety (bounded loss). Messages are gathered into a chunk in memory (lz4-compressed by
default; ``compression="zstd"``: files 10-20 % smaller, ~4x slower to decompress); a chunk is
closed, compressed and handed to the OS with one ``write`` when it is ``flush_interval_s / 2``
old (checked on every ``write`` and by a watchdog thread every ``flush_interval_s / 4``, so a
stalled controller loop does not hold data back) or when it reaches ``chunk_size`` bytes.
Hence every cycle written more than ``flush_interval_s`` ago is in the file even if the
process is then killed with SIGKILL: the OS keeps what was written. Against power loss, pass
``fsync=True`` (each chunk is then fsync'ed). Each chunk repeats the schemas, channels and
name table, so every complete chunk of a truncated file is readable on its own and
``birm_logs.recover`` turns such a file back into a valid indexed log. A ``with`` block left by
an exception finishes the file too, after an event ``status: interrupted by SIGINT after N
cycles`` (KeyboardInterrupt) or ``status: failed ...`` (`birm info` shows it); the CLI's
temporary names, renaming and signal handling are in ``birm_logs.runs.recorded_runs.record_to``.
"""

from __future__ import annotations

import contextlib
import math
import struct
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType

import numpy as np

from birm_logs.errors import LogError, RecorderClosedError, RecordError
from birm_logs.format.cycle_encoder import (
    check_lengths,
    encode_cycle,
    encode_measured,
    uint_bytes,
)
from birm_logs.format.names import (
    CHANNEL_SCHEMA_VERSION_KEY,
    COMPRESSION,
    MESSAGE_ENCODING,
    PROFILE,
    REPLAN_EVENT_PREFIX,
    SCHEMA_ENCODING,
    SCHEMA_VERSION,
    STATUS_INTERRUPTED,
    STATUS_PREFIX,
    VERSION,
    Attachment,
    Compression,
    LogSource,
    Metadata,
    SchemaName,
    Topic,
)
from birm_logs.format.proto import cycle_pb2
from birm_logs.format.run_metadata import run_metadata
from birm_logs.format.schema import file_descriptor_set
from birm_logs.io.block_frames import BlockColumns, compile_frame_cycles, write_cycles
from birm_logs.io.cycle_frames import NO_FIT, OK, CycleFrames
from birm_logs.io.foxglove_channels import FoxgloveChannels
from birm_logs.mcap.writer import McapFileWriter
from planner.errors import ModelError
from planner.planners.cycle_block import CycleBlock
from planner.planners.cycle_record import CycleRecord, RunInfo
from planner.robot.model import urdf_joints

LIBRARY = f"birm_logs/{VERSION}"
_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4}
_ZSTD_LEVEL = 1
"""The recorder's zstd level (the writer's default, 3, costs the I/O thread more CPU)."""


class Recorder:
    """Records a run to ``path`` (a ``planner.planners.cycle_record.CycleSink``).

    >>> with Recorder("run.mcap", run_info, flush_interval_s=1.0) as rec:  # doctest: +SKIP
    ...     for record in loop:
    ...         rec.write(record)

    ``robot_points`` seeds the name table of ``CycleRecord.distance_points`` (names met later
    are added as they come); obstacles are seeded from ``run_info.obstacles`` in order.
    The file is finished (summary and index written) on ``close``/exit of the ``with`` block,
    also when the block raises. ``foxglove=False`` leaves out Foxglove's channels (/tf,
    /joint_states, /birm/scene, /robot_description, /birm/log) for a minimal log.
    ``compression``: the chunks' (``names.Compression``: lz4 by default, or zstd), at
    ``compression_level`` (default: lz4's 0, zstd's 1).
    """

    def __init__(
        self,
        path: str | Path,
        run_info: RunInfo,
        *,
        flush_interval_s: float = 1.0,
        fsync: bool = False,
        chunk_size: int = 1 << 20,
        compression: str = COMPRESSION,
        compression_level: int | None = None,
        robot_points: Sequence[str] = (),
        start_time_ns: int | None = None,
        watchdog: bool = True,
        background: bool = True,
        foxglove: bool = True,
    ) -> None:
        if not flush_interval_s > 0:
            raise ValueError("flush_interval_s must be > 0 (math.inf disables time flushing)")
        self.path = Path(path)
        self.run_info = run_info
        try:
            self.joint_names = [name for name, _ in urdf_joints(run_info.urdf)]
        except ModelError as exc:
            raise LogError(f"the run's URDF: {exc}", path) from None
        self.flush_interval_s = float(flush_interval_s)
        self._max_age = self.flush_interval_s / 2
        self._t0_ns = time.time_ns() if start_time_ns is None else int(start_time_ns)
        self._lock = threading.Lock()
        self._closed = False
        self._count = 0
        self._flushes = 0
        self._last_log_time = self._t0_ns
        self._chunk_born = math.inf  # monotonic time the open chunk got its first cycle
        self._measured_only = run_info.source == LogSource.FIELD
        try:
            self._w = McapFileWriter(
                self.path,
                library=LIBRARY,
                profile=PROFILE,
                chunk_size=chunk_size,
                compression=compression,
                compression_level=_ZSTD_LEVEL
                if compression_level is None and compression == Compression.ZSTD
                else compression_level,
                fsync=fsync,
                background=background,
            )
        except OSError as exc:
            raise LogError(f"cannot create the log: {exc.strerror or exc}", path) from exc
        w = self._w
        now = self._t0_ns
        w.add_attachment(
            Attachment.URDF, Attachment.URDF_MEDIA_TYPE, run_info.urdf.encode(), now, now
        )
        w.add_attachment(
            Attachment.SCENARIO,
            Attachment.SCENARIO_MEDIA_TYPE,
            run_info.scenario_toml.encode(),
            now,
            now,
        )
        w.add_metadata(Metadata.RUN, run_metadata(run_info, self._t0_ns))
        fds = file_descriptor_set()
        meta = {CHANNEL_SCHEMA_VERSION_KEY: str(SCHEMA_VERSION)}
        sid = {
            name: w.register_schema(name, SCHEMA_ENCODING, fds)
            for name in (SchemaName.CYCLE, SchemaName.NAMES, SchemaName.EVENT)
        }
        self._ch_cycle = w.register_channel(
            Topic.CYCLE, MESSAGE_ENCODING, sid[SchemaName.CYCLE], meta
        )
        self._ch_names = w.register_channel(
            Topic.NAMES, MESSAGE_ENCODING, sid[SchemaName.NAMES], meta
        )
        self._ch_event = w.register_channel(
            Topic.EVENT, MESSAGE_ENCODING, sid[SchemaName.EVENT], meta
        )
        self._points: dict[str, int] = {}
        self._obstacles: dict[str, int] = {}
        self._last_dp: list[str] = []
        self._last_dp_bytes = b""
        self._last_do: list[str] = []
        self._last_do_bytes = b""
        for name in robot_points:
            self._points.setdefault(str(name), len(self._points))
        for obs in run_info.obstacles:
            self._obstacles.setdefault(str(obs.get("name", "")), len(self._obstacles))
        self._names_changed = True
        self._write_names(self._t0_ns)
        # the usual record's /birm/cycle message in one compiled call (the reference encoder
        # stays the path for any other record and words the errors)
        self._frames = (
            None
            if self._measured_only
            else CycleFrames(w.chunk, self._ch_cycle, len(self.joint_names))
        )
        if self._frames is not None:
            compile_frame_cycles(len(self.joint_names))  # (blocks' path: before, not in the run)
        # Foxglove's well-known channels (birm_logs.io.foxglove_channels); off: a minimal log
        self._fox = FoxgloveChannels(w, run_info, self._t0_ns) if foxglove else None
        self._fox_in_frames = (
            self._fox is not None
            and self._frames is not None
            and self._fox.in_cycle_frames(self._frames)
        )
        if w.chunk_open:  # its static messages opened the first chunk: it ages from now
            self._chunk_born = time.monotonic()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if watchdog and math.isfinite(self.flush_interval_s):
            self._thread = threading.Thread(
                target=self._watch, name="birm-recorder-flush", daemon=True
            )
            self._thread.start()

    # -- the sink ---------------------------------------------------------------------------
    def write(self, record: CycleRecord) -> None:
        """Append one cycle. Raises RecordError (and writes nothing of it) for a record that
        cannot be encoded or whose lengths do not fit the run's URDF."""
        dp = record.distance_points
        do = record.distance_obstacles
        with self._lock:
            if self._closed:
                raise RecorderClosedError("write() on a closed recorder", self.path)
            if dp != self._last_dp or do != self._last_do:
                self._new_names(dp, do)
            frames = self._frames
            if frames is None or self._names_changed:
                self._reference_write(record)
            else:
                # the usual record: its messages by one compiled call (cycle_frames)
                t_ns = self._log_time(record.t, commit=False)
                w = self._w
                now = time.monotonic()
                if not w.chunk_open:
                    w.begin_chunk(t_ns)
                    self._chunk_born = now
                pub = time.time_ns()
                got = frames.write(record, self._count, t_ns, pub)
                if got == NO_FIT:
                    self._reference_write(record)
                else:
                    self._last_log_time = t_ns
                    fox = self._fox
                    if fox is not None:
                        if got == OK and self._fox_in_frames:
                            fox.after_cycle_frames(record, t_ns, pub)
                        else:
                            fox.cycle(record, t_ns, pub)
                    self._count += 1
                    w.chunk_written()
                    if now - self._chunk_born >= self._max_age:
                        self._flush_locked()
        if record.plan_events:
            self._plan_events(record)

    def write_block(self, block: CycleBlock) -> None:
        """Append a block's cycles in order (a `planner.planners.cycle_block.BlockSink`): the
        messages `write` of each of its records gives, byte for byte, the publish time aside
        (one per compiled run of cycles). Runs of usual cycles go by one compiled call
        (birm_logs.io.block_frames); a cycle that needs more (distance names new to the log, a
        Foxglove scene or status line due) by `write` of its record. A failure (RecordError,
        a closed recorder, the file's error) leaves the block's cycles before it written, as
        `write` record by record does."""
        cols = None
        if self._frames is not None and (self._fox is None or self._fox_in_frames):
            cols = BlockColumns.of(block, self._t0_ns)
        j, n = 0, block.count
        while j < n:
            if cols is not None:
                with self._lock:
                    if self._closed:
                        raise RecorderClosedError("write_block() on a closed recorder", self.path)
                    done = self._write_run(cols, j)
                if done:
                    j += done
                    continue
            self.write(block.record(j))
            j += 1

    def _write_run(self, cols: BlockColumns, first: int) -> int:
        """Cycles from ``first`` of ``cols.block`` up to the next one that needs its record (or
        the chunk's end), by one compiled call; how many (0: ``first`` needs its record)."""
        block, frames = cols.block, self._frames
        assert frames is not None
        dp, do = block.names(first)
        if dp != self._last_dp or do != self._last_do:
            self._new_names(dp, do)
        if self._names_changed:
            return 0  # a name the table has not got: `write` sends the table first
        changes = block.name_changes
        after = int(np.searchsorted(changes, first, "right"))
        stop = int(changes[after]) if after < len(changes) else block.count
        fox = self._fox
        if fox is not None:
            stop = cols.quiet_until(first, stop, fox.run.next_scene_t, fox.run.status)
            if stop == first:
                return 0
        log_ns = np.maximum.accumulate(np.maximum(cols.log_ns[first:stop], self._last_log_time))
        w = self._w
        now = time.monotonic()
        if not w.chunk_open:
            w.begin_chunk(int(log_ns[0]))
            self._chunk_born = now
        done = write_cycles(
            frames, cols, first, stop, log_ns, self._count, time.time_ns(), w.chunk_size
        )
        if done:
            self._last_log_time = int(log_ns[done - 1])
            self._count += done
            w.chunk_written()
            if now - self._chunk_born >= self._max_age:
                self._flush_locked()
        return done

    def _reference_write(self, record: CycleRecord) -> None:
        """`write` by the reference encoder: any record; the errors are worded here."""
        try:
            check_lengths(record, len(self.joint_names))
            data = (
                encode_measured(record)
                if self._measured_only
                else encode_cycle(record, self._last_dp_bytes, self._last_do_bytes)
            )
        except RecordError as exc:
            raise RecordError(f"cycle {record.index!r} {exc.message}", self.path) from None
        except (TypeError, ValueError, OverflowError, AttributeError, struct.error) as exc:
            raise RecordError(
                f"cycle {record.index!r} cannot be encoded: {exc}", self.path
            ) from exc
        t_ns = self._log_time(record.t)
        if self._names_changed:
            self._write_names(t_ns)
        w = self._w
        now = time.monotonic()
        if not w.chunk_open:
            w.begin_chunk(t_ns)
            self._chunk_born = now
        pub = time.time_ns()
        w.chunk.put_message(self._ch_cycle, t_ns, pub, data, self._count)
        if self._fox is not None:
            self._fox.cycle(record, t_ns, pub)
        self._count += 1
        w.chunk_written()  # (after the cycle's Foxglove messages: they share its chunk)
        if now - self._chunk_born >= self._max_age:
            self._flush_locked()

    def _plan_events(self, record: CycleRecord) -> None:
        for text in record.plan_events:
            self.event(REPLAN_EVENT_PREFIX + text, t=record.t, index=int(record.index))

    def event(
        self, text: str, level: str = "info", *, t: float | None = None, index: int | None = None
    ) -> None:
        """Record a free-form event on /birm/event (at the last cycle's time by default)."""
        if level not in _LEVELS:
            raise ValueError(f"level must be one of {sorted(_LEVELS)}")
        with self._lock:
            if self._closed:
                raise RecorderClosedError("event() on a closed recorder", self.path)
            t_ns = self._last_log_time if t is None else self._log_time(t)
            msg = cycle_pb2.Event(
                t=(t_ns - self._t0_ns) / 1e9 if t is None else t,
                index=max(self._count - 1, 0) if index is None else index,
                level=_LEVELS[level],  # type: ignore[arg-type]
                text=text,
            )
            if not self._w.chunk_open:
                self._chunk_born = time.monotonic()
            self._w.add_message(self._ch_event, t_ns, time.time_ns(), msg.SerializeToString())
            if self._fox is not None:
                self._fox.event(t_ns, level, text)

    def flush(self) -> None:
        """Put everything written so far into the file now: on return it is written (the
        flushes by age in the loop do not wait for the I/O side)."""
        with self._lock:
            if not self._closed:
                self._flush_locked(wait=True)

    def close(self) -> None:
        """Finish the file: last chunk, summary, indexes, footer. Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
        with self._lock:
            self._w.finish()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc is not None:
            self._note_status(exc)
        self.close()

    def _note_status(self, exc: BaseException) -> None:
        # a run cut short says so in the log itself (`birm info` shows it); a normal end
        # needs no event: the summary is there
        if isinstance(exc, OSError) or self._w.error is not None:
            return  # the file cannot take more (disk full): nothing to add
        if isinstance(exc, KeyboardInterrupt):
            how = f"{STATUS_INTERRUPTED} by {exc}" if str(exc) else STATUS_INTERRUPTED
            text, level = f"{STATUS_PREFIX}{how} after {self._count} cycles", "warning"
        else:
            text, level = f"{STATUS_PREFIX}failed after {self._count} cycles: {exc!r}", "error"
        with contextlib.suppress(LogError, OSError):
            self.event(text, level)

    @property
    def cycles_written(self) -> int:
        return self._count

    @property
    def flushes(self) -> int:
        """Chunks closed by time (for measuring the cost of crash safety)."""
        return self._flushes

    # -- internals --------------------------------------------------------------------------
    def _log_time(self, t: float, commit: bool = True) -> int:
        # MCAP log time = start wall clock + t, forced monotonic and into u64; the authoritative
        # time is Cycle.t in the message. ``commit=False``: the time of a cycle not yet written.
        try:
            ns = self._t0_ns + round(t * 1e9)
        except (OverflowError, ValueError, TypeError):
            ns = self._last_log_time
        if ns < self._last_log_time:
            ns = self._last_log_time
        elif ns >= 1 << 64:
            ns = (1 << 64) - 1
        if commit:
            self._last_log_time = ns
        return ns

    def _new_names(self, dp: Sequence[str], do: Sequence[str]) -> None:
        if dp != self._last_dp:
            self._last_dp_bytes = self._ids(dp, self._points)
            self._last_dp = list(dp)
        if do != self._last_do:
            self._last_do_bytes = self._ids(do, self._obstacles)
            self._last_do = list(do)
        if self._frames is not None:
            self._frames.set_names(
                self._last_dp_bytes, len(self._last_dp), self._last_do_bytes, len(self._last_do)
            )

    def _ids(self, names: Sequence[str], table: dict[str, int]) -> bytes:
        ids = []
        for name in names:
            i = table.get(name)
            if i is None:
                if not isinstance(name, str):
                    raise RecordError(f"distance name {name!r} is not a string", self.path)
                i = table[name] = len(table)
                self._names_changed = True
            ids.append(i)
        return uint_bytes(ids)

    def _write_names(self, t_ns: int) -> None:
        data = cycle_pb2.NameTable(
            robot_points=list(self._points), obstacles=list(self._obstacles)
        ).SerializeToString()
        self._w.set_prologue(self._ch_names, data)
        if self._w.chunk_open:  # a new chunk starts with the prologue anyway
            self._w.add_message(self._ch_names, t_ns, time.time_ns(), data)
        self._names_changed = False

    def _flush_locked(self, wait: bool = False) -> None:
        if self._w.chunk_open:
            self._w.flush(wait=wait)
            self._flushes += 1
        elif wait:  # a chunk sealed by age may still be on its way to the file
            self._w.flush(wait=True)
        self._chunk_born = math.inf

    def _watch(self) -> None:
        period = self.flush_interval_s / 4
        while not self._stop.wait(period):
            with self._lock:
                if self._closed:
                    return
                if time.monotonic() - self._chunk_born >= self._max_age:
                    try:
                        self._flush_locked()
                    except BaseException:
                        return
