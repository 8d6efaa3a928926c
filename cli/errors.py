"""One line on stderr and a non-zero exit for every error a user can cause.

PlannerError and LogError (and OS errors on the files named) become
`birm: error: …` and exit code 1; anything else is a bug, reported in one line
with exit code 2 (set BIRM_DEBUG=1 to see the traceback).
"""

from __future__ import annotations

import functools
import os
import signal
import sys
from collections.abc import Callable
from typing import Any, TypeVar

import typer

from birm_logs.errors import LogError
from birm_logs.runs.interrupts import Interrupted, received_signal
from planner.errors import PlannerError

F = TypeVar("F", bound=Callable[..., Any])


class CliError(Exception):
    """A usage problem the CLI itself detects (e.g. no display for `view`)."""


def fail(message: str, code: int = 1) -> typer.Exit:
    print(f"birm: error: {message}", file=sys.stderr)
    return typer.Exit(code)


def _interrupted(exc: BaseException) -> typer.Exit:
    """SIGINT/SIGTERM: one line saying what was kept, exit 128 + the signal number."""
    signum = exc.signum if isinstance(exc, Interrupted) else received_signal() or signal.SIGINT
    name = signal.Signals(signum).name
    note = exc.note if isinstance(exc, Interrupted) else ""
    return fail(f"interrupted by {name}" + (f"; {note}" if note else ""), 128 + signum)


def _reader_went_away() -> typer.Exit:
    """`birm info LOG | head`: the reader closed the pipe, which is not an error of ours. Exit
    quietly as the shell's own tools do (128 + SIGPIPE), with stdout pointed at /dev/null so
    the interpreter's final flush does not fail again."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    return typer.Exit(128 + signal.SIGPIPE)


def usage_error_line(exc: typer.TyperException) -> str:
    """A usage error (unknown option, missing argument) as the one line every other error is,
    with the command whose --help explains it."""
    ctx = getattr(exc, "ctx", None)
    command = ctx.command_path if ctx is not None else "birm"
    return f"{exc.format_message()} (see '{command} --help')"


def handle_errors(func: F) -> F:
    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except (typer.Exit, typer.Abort):
            raise
        except (PlannerError, LogError, CliError) as exc:
            raise fail(str(exc).splitlines()[0] if str(exc) else type(exc).__name__) from None
        except BrokenPipeError:
            raise _reader_went_away() from None
        except OSError as exc:
            where = f" {exc.filename}" if exc.filename else ""
            raise fail(f"{exc.strerror or exc}:{where}") from None
        except KeyboardInterrupt as exc:
            raise _interrupted(exc) from None
        except Exception as exc:
            if received_signal() is not None:  # e.g. SystemError out of compiled code it hit
                raise _interrupted(exc) from None
            if os.environ.get("BIRM_DEBUG"):
                raise
            raise fail(
                f"internal error: {type(exc).__name__}: {exc} (BIRM_DEBUG=1 shows more)", 2
            ) from None

    return wrapper  # type: ignore[return-value]
