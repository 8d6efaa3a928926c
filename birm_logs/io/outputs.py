"""Writing output files safely: never onto an input, never half-done, one writer at a time.

Every file birm derives (a recording, a replay, a Parquet export, dataset parts, a recovered log,
report figures and tables) goes through `atomic_output`:

- it is written to a temporary name beside the output, ``.NAME.partial-PID`` (same directory,
  so the final rename is atomic and never crosses file systems), and renamed onto ``NAME`` only
  when complete; a failure, a signal or SIGKILL leaves the previous ``NAME`` as it was;
- while it is written, the writer holds an exclusive ``fcntl.flock`` on ``.NAME.lock``; a second
  writer to the same output is refused with `OutputBusyError` instead of racing the first (the
  lock dies with its process, so a killed writer never blocks the next one).

`refuse_inputs_as_outputs` compares files by device and inode (``os.stat``), so the same file
reached through another spelling, a symlink or a hard link counts as the same.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import signal
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path

from birm_logs.errors import LogError

PARTIAL_INFIX = ".partial-"


class OutputIsInputError(LogError):
    """An output path names a file that is also an input of the same command."""


class OutputBusyError(LogError):
    """Another process is writing the same output right now."""


def _identity(path: Path) -> tuple[int, int] | None:
    try:
        st = os.stat(path)
    except (FileNotFoundError, NotADirectoryError):
        return None
    except OSError:
        return None
    return st.st_dev, st.st_ino


def refuse_inputs_as_outputs(inputs: Iterable[str | Path], outputs: Iterable[str | Path]) -> None:
    """Raise `OutputIsInputError` when an output is one of the inputs (same device and inode:
    the same path, a symlink or a hard link). Outputs that do not exist yet cannot be inputs."""
    ids: dict[tuple[int, int], Path] = {}
    for p in inputs:
        ident = _identity(Path(p))
        if ident is not None:
            ids.setdefault(ident, Path(p))
    for out in outputs:
        ident = _identity(Path(out))
        if ident is not None and ident in ids:
            src = ids[ident]
            how = "is" if Path(out) == src else "is the same file as"
            raise OutputIsInputError(
                f"the output {how} the input {src}; choose another output", out
            )


def partial_path(path: str | Path, pid: int | None = None) -> Path:
    """The temporary name of ``path`` while a process ``pid`` writes it."""
    path = Path(path)
    return path.with_name(f".{path.name}{PARTIAL_INFIX}{os.getpid() if pid is None else pid}")


def find_partials(path: str | Path) -> list[Path]:
    """Temporary files left beside ``path`` by writers that did not finish (killed, or failed
    with the data kept), newest first."""
    path = Path(path)
    try:
        found = list(path.parent.glob(f".{path.name}{PARTIAL_INFIX}*"))
    except OSError:
        return []
    stamped = []
    for p in found:
        try:
            stamped.append((p.stat().st_mtime_ns, p))
        except OSError:
            continue
    return [p for _, p in sorted(stamped, reverse=True)]


def lock_path(path: str | Path) -> Path:
    path = Path(path)
    return path.with_name(f".{path.name}.lock")


@contextlib.contextmanager
def output_lock(path: str | Path) -> Iterator[None]:
    """Hold the exclusive writer's lock of ``path``; `OutputBusyError` when another process
    holds it. The lock file is removed on release."""
    lp = lock_path(path)
    fd = -1
    held = _hold_signals()  # a Ctrl-C between open and try/finally would leave the lock behind
    holding = True
    try:
        fd = _take_lock(lp, path)
        holding = False
        _release_signals(held)  # a signal that came meanwhile is raised here, inside the try
        yield
    finally:
        if not holding:  # (holding: _take_lock failed, and ``held`` is not yet given back)
            held = _hold_signals()
        if fd >= 0:
            with contextlib.suppress(OSError):
                os.unlink(lp)  # while still holding the lock, see _take_lock
            os.close(fd)
        _release_signals(held)


def _take_lock(lp: Path, path: str | Path) -> int:
    while True:
        try:
            fd = os.open(lp, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise LogError(f"cannot create the output: {exc.strerror or exc}", path) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_pid(fd)
            os.close(fd)
            by = f" (pid {holder})" if holder else ""
            raise OutputBusyError(
                f"another process{by} is writing this output; wait for it or choose another",
                path,
            ) from None
        # the holder before us may have removed the file between our open and our lock:
        # then we hold a lock nobody else can see, and must take the new file's lock instead
        if _identity(lp) == _fd_identity(fd):
            with contextlib.suppress(OSError):
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())
            return fd
        os.close(fd)


_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _HeldSignals:
    """SIGINT/SIGTERM that arrived while held, and the handlers to give back."""

    def __init__(self) -> None:
        self.pending: list[int] = []
        self.handlers: dict[int, object] = {}

    def defer(self, signum: int, _frame: object) -> None:
        self.pending.append(signum)


def _hold_signals() -> _HeldSignals:
    """Defer SIGINT/SIGTERM: they are noted instead of raising in the middle of taking or
    dropping a lock or a temporary file, and handled by `_release_signals`.

    The Python handlers are swapped, not the thread's signal mask: a process-directed signal
    reaches any thread that leaves it unblocked (pyarrow's and BLAS's threads do), and Python
    then runs its handler in the main thread whatever the main thread's mask says. Off the
    main thread handlers cannot be swapped, but signals are handled only there anyway."""
    held = _HeldSignals()
    if threading.current_thread() is threading.main_thread():
        for s in _SIGNALS:
            held.handlers[s] = signal.signal(s, held.defer)
    return held


def _release_signals(held: _HeldSignals) -> None:
    """Give back the handlers; a signal that came meanwhile is handled now, here."""
    for s, handler in held.handlers.items():
        signal.signal(s, handler)  # type: ignore[arg-type]
    for s in dict.fromkeys(held.pending):
        signal.raise_signal(s)


def _fd_identity(fd: int) -> tuple[int, int]:
    st = os.fstat(fd)
    return st.st_dev, st.st_ino


def _read_pid(fd: int) -> int | None:
    try:
        text = os.pread(fd, 32, 0).decode().strip()
        return int(text) if text else None
    except (OSError, ValueError):
        return None


class KeepPartial(Exception):
    """Raised through `atomic_output` to keep the temporary file (renamed nowhere) and raise
    ``error`` instead: a recording that failed keeps the data it holds."""

    def __init__(self, error: BaseException) -> None:
        super().__init__(str(error))
        self.error = error


@contextlib.contextmanager
def atomic_output(
    path: str | Path,
    *,
    lock: bool = True,
    commit_on: tuple[type[BaseException], ...] = (),
) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` when the block completes.

    On an exception the temporary file is removed and ``path`` is untouched, except that
    ``commit_on`` exceptions (after which the file is complete, such as a recording finished
    on SIGINT) still rename it, and `KeepPartial` keeps it where it is (its ``error`` is
    raised). With ``lock`` (the default) a second concurrent writer of ``path`` gets
    `OutputBusyError` before any work."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = partial_path(path)
    with output_lock(path) if lock else contextlib.nullcontext():
        keep = False
        try:
            yield tmp
        except KeepPartial as kp:
            keep = tmp.exists()
            raise kp.error from None
        except commit_on:
            if tmp.exists():
                os.replace(tmp, path)
            raise
        else:
            os.replace(tmp, path)
        finally:
            held = _hold_signals()  # the clean-up must not itself be cut short
            if not keep:
                with contextlib.suppress(FileNotFoundError):
                    tmp.unlink()
            _release_signals(held)
