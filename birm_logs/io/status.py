"""How a recording ended, in one phrase (for `birm info`)."""

from __future__ import annotations

from pathlib import Path

from birm_logs.errors import LogError
from birm_logs.format.names import STATUS_PREFIX
from birm_logs.mcap.reader import McapFile


def recording_status(path: str | Path) -> str:
    """``complete``; or the ``status:`` event a recording cut short ends with (``interrupted by
    SIGINT after N cycles``); or ``unfinished`` when the file has no summary (the writer was
    killed or its disk filled: ``birm recover`` turns it into a valid log)."""
    try:
        with McapFile(path) as f:
            footer = f.footer()
            finished = footer is not None and f.summary(footer) is not None
    except LogError:
        finished = False
    if not finished:
        return "unfinished: no summary (writer killed or disk full; `birm recover` salvages it)"
    from birm_logs.io.log_reader import read_events

    try:
        events = read_events(path)
    except LogError:
        return "complete (events unreadable)"
    said = [t for t in events["text"] if isinstance(t, str) and t.startswith(STATUS_PREFIX)]
    return said[-1].removeprefix(STATUS_PREFIX) if said else "complete"
