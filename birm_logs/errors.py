"""Errors of birm_logs: one root, `LogError`, with a subclass per kind of failure.

Every failure to read a file raises a `LogError` subclass carrying the path and a clear one-line
message (the CLI prints ``str(error)``); nothing else escapes for a bad file.
"""

from __future__ import annotations

from pathlib import Path


class LogError(Exception):
    """Root of every birm_logs error. ``path`` is the log concerned (or None)."""

    def __init__(self, message: str, path: str | Path | None = None) -> None:
        self.path = None if path is None else Path(path)
        self.message = message
        super().__init__(f"{self.path}: {message}" if self.path is not None else message)


class NotMcapError(LogError):
    """The file is not MCAP (bad magic, empty, or a directory)."""


class NotBirmLogError(LogError):
    """A valid MCAP file, but not a birm log (no `birm.run` metadata or no birm channel)."""


class SchemaVersionError(LogError):
    """The log's schema version is missing, malformed or newer than this reader supports."""

    def __init__(
        self, message: str, path: str | Path | None = None, *, found: str = "", supported: int = 0
    ) -> None:
        self.found = found
        self.supported = supported
        super().__init__(message, path)


class MissingChannelError(NotBirmLogError):
    """A channel the operation needs (e.g. /birm/cycle) is not in the log."""

    def __init__(self, message: str, path: str | Path | None = None, *, topic: str = "") -> None:
        self.topic = topic
        super().__init__(message, path)


class CorruptLogError(LogError):
    """The file is damaged: a CRC mismatch, an impossible record, undecodable data."""

    def __init__(
        self, message: str, path: str | Path | None = None, *, offset: int | None = None
    ) -> None:
        self.offset = offset
        super().__init__(message if offset is None else f"{message} (at byte {offset})", path)


class TruncatedLogError(CorruptLogError):
    """The file ends early (no footer or summary): a crashed or still-running recording.
    `birm_logs.recover` salvages its complete cycles."""


class CorruptChunkError(CorruptLogError):
    """A chunk fails its CRC or does not decompress or parse."""


class ImportInputError(LogError):
    """Field data given to ``birm import`` (a ROS 2 bag, a CSV file) that cannot become a birm
    log: a missing topic, an unknown or missing joint, stamps out of order, NaN, no data.
    ``path`` is the input."""


class RecordError(LogError, ValueError):
    """A record handed to the recorder cannot be written (e.g. a negative index)."""


class RecorderClosedError(LogError):
    """``write`` was called on a recorder that is closed."""


__all__ = [
    "CorruptChunkError",
    "CorruptLogError",
    "ImportInputError",
    "LogError",
    "MissingChannelError",
    "NotBirmLogError",
    "NotMcapError",
    "RecordError",
    "RecorderClosedError",
    "SchemaVersionError",
    "TruncatedLogError",
]
