"""SIGINT and SIGTERM during a recording: stop between two cycles, never inside one.

Python turns SIGINT into ``KeyboardInterrupt`` at whatever bytecode runs next. Inside compiled
(numba) code that surfaces as ``SystemError`` and can cut a cycle half-recorded. While a recording
runs, `deferred_interrupts` replaces both handlers by one that only notes the signal; the
recording loop calls `raise_if_interrupted` after handing each cycle to the log, so the log ends
on a whole cycle and the recorder can finish it (summary, index, a status event).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

from planner.planners.cycle_block import CycleBlock
from planner.planners.cycle_record import CycleRecord, CycleSink

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """A run stopped by SIGINT or SIGTERM; ``signum`` says which, ``note`` what was kept."""

    def __init__(self, signum: int, note: str = "") -> None:
        self.signum = signum
        self.note = note
        super().__init__(signal.Signals(signum).name)

    @property
    def signame(self) -> str:
        return signal.Signals(self.signum).name


_pending: list[int] = []
_received: list[int] = []


def _note(signum: int, _frame: FrameType | None) -> None:
    _pending.append(signum)
    _received.append(signum)


def _raise(signum: int, _frame: FrameType | None) -> None:
    _received.append(signum)
    raise Interrupted(signum)


def install_handlers() -> None:
    """For a command line process: SIGTERM, like SIGINT, raises (`Interrupted`), so cleanup
    (temporary files, locks) runs instead of the process just vanishing."""
    if threading.current_thread() is threading.main_thread():
        for s in SIGNALS:
            signal.signal(s, _raise)


def received_signal() -> int | None:
    """The first SIGINT/SIGTERM this process got (an error after it is its consequence, e.g. a
    ``SystemError`` out of compiled code the signal landed in)."""
    return _received[0] if _received else None


def interrupt_pending() -> bool:
    """Whether a deferred SIGINT/SIGTERM waits to be acted on (work that can stop early, such as
    the compile in `warm_up`, asks between its steps)."""
    return bool(_pending)


def raise_if_interrupted() -> None:
    if _pending:
        raise Interrupted(_pending[0])


@contextlib.contextmanager
def deferred_interrupts() -> Iterator[None]:
    """Within the block, SIGINT/SIGTERM only set a flag (see `raise_if_interrupted`). Outside the
    main thread signals cannot be handled here and the block runs unchanged."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _note) for s in SIGNALS}
    try:
        yield
    except BaseException:
        _pending.clear()
        raise
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    if _pending:
        # the signal came after the last look at the flag: the work is done, but the user
        # asked to stop, and hears that it did
        signum = _pending[0]
        _pending.clear()
        raise Interrupted(signum)


class InterruptibleSink:
    """Passes each cycle on, then stops the run if a signal came in meanwhile."""

    def __init__(self, sink: CycleSink) -> None:
        self.sink = sink

    def write(self, record: CycleRecord) -> None:
        self.sink.write(record)
        raise_if_interrupted()

    def write_block(self, block: CycleBlock) -> None:
        """A block whole to a sink that takes one, then the look at the flag. A signal already
        in (it came while the block was computed) stops the run after the block's first cycle,
        as record by record; so does one during a sink's `write` of a record."""
        write_block = getattr(self.sink, "write_block", None)
        if write_block is None or _pending:
            for record in block.records():
                self.write(record)
            return
        write_block(block)
        raise_if_interrupted()
