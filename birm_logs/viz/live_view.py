"""A live view of a running controller: the log's Foxglove channels (and /birm/cycle) served
over the Foxglove WebSocket protocol by foxglove-sdk.

``LiveView`` is a `CycleSink`: hand it to a planner loop beside the recorder (``birm simulate
--live`` does). The loop is never slowed by a client: a cycle is encoded and sent at most
``display_hz`` times per second of wall time (the others cost one clock read), only when some
client is subscribed, and foxglove-sdk's send is a non-blocking hand-off to its own thread (a
slow client loses its oldest messages, never holds the loop; `message_backlog_size`).
tests/benchmarks/bench_foxglove.py measures the cycle cost with and without a client.
"""

from __future__ import annotations

import threading
import time
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np

from birm_logs.format.cycle_encoder import encode_cycle
from birm_logs.format.foxglove_run import FoxgloveRun, foxglove_schemas
from birm_logs.format.names import (
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    FoxgloveTopic,
    SchemaName,
    Topic,
)
from birm_logs.format.schema import file_descriptor_set
from planner.planners.cycle_block import CycleBlock
from planner.planners.cycle_record import CycleRecord, RunInfo

if TYPE_CHECKING:
    from planner.world.scenario import Scenario

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
DISPLAY_HZ = 30.0
_STATIC = (FoxgloveTopic.ROBOT_DESCRIPTION, FoxgloveTopic.SCENE)


class _Subscriptions:
    """foxglove-sdk's server listener: counts subscriptions, so the loop knows when a client
    arrived (to send it the static messages) without asking the server."""

    def __init__(self) -> None:
        self.count = 0
        self.generation = 0
        self.changed = threading.Event()

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.count += 1
        self.generation += 1
        self.changed.set()

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self.count = max(0, self.count - 1)


class LiveView:
    """Serves a run on ``ws://host:port`` (``port=0``: any free port; `port` says which).

    >>> with LiveView(run_info) as live:  # doctest: +SKIP
    ...     for record in loop:
    ...         recorder.write(record)
    ...         live.write(record)
    """

    def __init__(
        self,
        info: RunInfo,
        *,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        display_hz: float = DISPLAY_HZ,
        start_time_ns: int | None = None,
    ) -> None:
        import foxglove

        if not display_hz > 0:
            raise ValueError("display_hz must be > 0")
        self._period_s = 1.0 / display_hz
        self._t0_ns = time.time_ns() if start_time_ns is None else int(start_time_ns)
        self._run = FoxgloveRun(info)
        self._ctx = foxglove.Context()
        schemas = [(s.topic, s.name, s.data) for s in foxglove_schemas()]
        schemas.append((Topic.CYCLE, SchemaName.CYCLE, file_descriptor_set()))
        self._ch = {
            topic: foxglove.Channel(
                topic,
                schema=foxglove.Schema(name=name, encoding=SCHEMA_ENCODING, data=data),
                message_encoding=MESSAGE_ENCODING,
                context=self._ctx,
            )
            for topic, name, data in schemas
        }
        self._static = self._run.static_messages(self._t0_ns)
        self._subs = _Subscriptions()
        self._sent_generation = 0
        self._next = 0.0
        self._last: CycleRecord | None = None
        self.cycles_sent = 0
        self._server = foxglove.start_server(
            name=f"birm {info.scenario} {info.planner}",
            host=host,
            port=port,
            context=self._ctx,
            server_listener=self._subs,  # type: ignore[arg-type]  # the two callbacks it uses
        )
        self.host = host
        self.port = int(self._server.port)

    @classmethod
    def for_scenario(cls, scenario: Scenario, planner: str, **kw: Any) -> LiveView:
        from planner.planners.registry import make_planner
        from planner.sim.run_info import run_info_for

        return cls(run_info_for(scenario, make_planner(planner, scenario)), **kw)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def wait_for_client(self, timeout_s: float) -> bool:
        """Block until a client has subscribed (and ~0.2 s more for the rest of its
        subscriptions), at most ``timeout_s``; whether one did."""
        if not self._subs.changed.wait(timeout_s):
            return False
        while True:  # subscriptions come one by one; settle
            gen = self._subs.generation
            time.sleep(0.2)
            if gen == self._subs.generation:
                return True

    def write(self, record: CycleRecord) -> None:
        self._log_status(record)
        self._display(record)

    def write_block(self, block: CycleBlock) -> None:
        """A compiled block of the closed loop: the same status lines as `write` of each of its
        records (every change), and its last cycle displayed when one is due. Only the cycles
        that change the status and the last one become records: the display shows a few
        dozen cycles a second, so the per-cycle `write` was most of the live view's cost."""
        if block.count == 0:
            return
        names, codes = block.status_names, block.status[: block.count]
        previous = self._run.status
        for j in (0, *(np.flatnonzero(codes[1:] != codes[:-1]) + 1).tolist()):
            if names[codes[j]] != previous:
                record = block.record(j)
                previous = record.status
                self._log_status(record)
        self._display(block.record(block.count - 1))

    def _log_status(self, record: CycleRecord) -> None:
        status = self._run.status_log(record, self._t0_ns + round(record.t * 1e9))
        if status is not None and self._subs.count:  # every change, not only displayed ones
            self._ch[FoxgloveTopic.LOG].log(status, log_time=self._t0_ns + round(record.t * 1e9))

    def _display(self, record: CycleRecord) -> None:
        now = time.monotonic()
        if now < self._next:
            self._last = record
            return
        self._next = now + self._period_s
        self._last = None
        if self._subs.count:
            self._send(record)

    def _send(self, record: CycleRecord) -> None:
        t_ns = self._t0_ns + round(record.t * 1e9)
        ch = self._ch
        if self._subs.generation != self._sent_generation:  # a client arrived: it has none
            self._sent_generation = self._subs.generation
            for topic, data in self._static:
                ch[topic].log(data, log_time=t_ns)
        for topic, data in self._run.cycle(record, t_ns, status=False):
            ch[topic].log(data, log_time=t_ns)
        ch[Topic.CYCLE].log(encode_cycle(record, b"", b""), log_time=t_ns)
        self.cycles_sent += 1

    def close(self) -> None:
        """Send the last cycle (the state the run ended in), then stop the server."""
        if self._last is not None and self._subs.count:
            self._send(self._last)
            time.sleep(0.1)  # let the server's thread hand it out
        self._server.stop()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
