"""Running a function over many items at once: serially, on local processes, or on a Dask
cluster (what `birm_logs.runs.fleet` runs its replays and compares on).

One function, `map_tasks`, runs a module-level function over a list of items on one of three
backends, and returns the results in the order of the items:

- serial (``workers=1``, the default): in this process, one after the other;
- local processes (``workers=N``, N >= 2, or 0 for one per CPU): a
  ``concurrent.futures.ProcessPoolExecutor`` started with ``forkserver`` (no fork of a process
  that already runs threads, such as the CLI's progress bar);
- a Dask distributed cluster (``scheduler="tcp://HOST:PORT"`` or a ``distributed.Client``):
  needs the optional extra ``birm[fleet]``; every worker must have birm installed (the same
  version) and see the logs and the output directory at the same absolute paths (a shared
  file system), since tasks carry paths, not file contents.

The local pool starts its workers from the main module like any ``multiprocessing`` code: a
script that calls these functions must do so under ``if __name__ == "__main__":``.

Results are the same on every backend: each task is a pure function of its log (the planners are
deterministic; only the measured ``solve_time`` of a cycle and the wall-clock stamps of the MCAP
container differ from one run to the next, see
`birm_logs.runs.log_diff.NONDETERMINISTIC_COLUMNS`).

Failures. An error raised by a task (a bad log, an unknown planner) does not stop the other
tasks; after all have run, `FleetError` lists the failed ones and carries the results of the
others. A worker process that dies mid-task (SIGKILL, out of memory) is not an error: Dask
reschedules the task on another worker (up to ``distributed.scheduler.allowed-failures`` times),
and the local pool is restarted and runs the unfinished tasks again (up to ``restarts`` times).
A task rerun after a killed worker must therefore be idempotent (the replays of
`birm_logs.runs.fleet` are).
"""

from __future__ import annotations

import functools
import hashlib
import multiprocessing
import os
import sys
import uuid
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, TypeVar

from birm_logs.errors import LogError

T = TypeVar("T")
R = TypeVar("R")

Progress = Callable[[int, int], None]
"""``progress(done, total)``: called with 0 first and after each finished task."""
DEFAULT_RESTARTS = 3


class FleetError(LogError):
    """Some tasks of a fleet run failed. ``failures`` is ``[(item, "Type: message"), ...]``;
    ``results`` holds the result of every task, None for the failed ones."""

    def __init__(
        self, message: str, failures: list[tuple[Any, str]], results: list[Any] | None = None
    ) -> None:
        self.failures = failures
        self.results = results or []
        super().__init__(message)

    def __reduce__(self) -> tuple[Any, ...]:
        return (FleetError, (self.message, self.failures, self.results))


# ------------------------------------------------------------------ the backends


@dataclass
class _Outcome(Generic[R]):
    ok: bool
    value: R | None = None
    error: str = ""
    code: str = ""


def _call(fn: Callable[[T], R], item: T) -> _Outcome[R]:
    """Run ``fn(item)`` and carry an exception back as text (custom exception classes need not
    unpickle on the client, and an error is not worth a retry: it would fail again)."""
    try:
        return _Outcome(True, fn(item), code=code_fingerprint())
    except Exception as exc:
        return _Outcome(False, error=f"{type(exc).__name__}: {exc}", code=code_fingerprint())


@functools.cache
def code_fingerprint() -> str:
    """SHA-256 (16 hex digits) of the source and data files of `planner` and `birm_logs` as this
    process found them when first asked: at the import of this module, close to when the
    process imported the rest of birm.

    Every task reports its worker's; `map_tasks` refuses results computed by other code than
    the caller's (a worker with another birm installed, or a tree edited between the start of
    the caller and of a worker), since those need not be the same results.
    """
    import planner

    h = hashlib.sha256()
    for pkg in (Path(planner.__file__).parent, Path(__file__).parents[1]):
        for f in sorted(pkg.rglob("*")):
            if f.suffix in (".py", ".urdf", ".toml") and "__pycache__" not in f.parts:
                h.update(f"{pkg.name}/{f.relative_to(pkg)}\0".encode())
                h.update(f.read_bytes())
    return h.hexdigest()[:16]


def map_tasks(
    fn: Callable[[T], R],
    items: Sequence[T],
    *,
    workers: int = 1,
    scheduler: Any = None,
    progress: Progress | None = None,
    restarts: int = DEFAULT_RESTARTS,
    label: str = "birm",
) -> list[R]:
    """``[fn(item) for item in items]`` on the chosen backend (see the module docstring).

    ``fn`` must be a module-level function (it is pickled by reference) and its results
    picklable. Raises FleetError when any task failed, after all tasks ran.
    """
    items = list(items)
    if scheduler is not None and workers not in (1, None):
        raise ValueError("give either workers (local processes) or scheduler (Dask), not both")
    if workers is not None and workers < 0:
        raise ValueError(f"workers must be >= 0 (0: one per CPU), not {workers}")
    mine = code_fingerprint()  # before any worker starts (close to what this process imported)
    if progress is not None:
        progress(0, len(items))
    if scheduler is not None:
        outcomes = _run_dask(fn, items, scheduler, progress, label)
    else:
        n = workers or (os.cpu_count() or 1)
        n = min(n, max(len(items), 1))
        if n <= 1:
            outcomes = _run_serial(fn, items, progress)
        else:
            outcomes = _run_pool(fn, items, n, progress, restarts)
    failures = [(item, o.error) for item, o in zip(items, outcomes, strict=True) if not o.ok]
    results = [o.value for o in outcomes]
    if any(o.ok and o.code != mine for o in outcomes):
        theirs = sorted({o.code for o in outcomes if o.ok and o.code != mine})
        raise FleetError(
            f"workers ran other birm code (planner + birm_logs files {', '.join(theirs)}) than "
            f"this process ({mine}); install the same birm on every worker (or restart the "
            "workers after editing the tree)",
            [
                (item, "other code")
                for item, o in zip(items, outcomes, strict=True)
                if o.code != mine
            ],
            results,
        )
    if failures:
        head = "; ".join(f"{item}: {err}" for item, err in failures[:3])
        more = f" (and {len(failures) - 3} more)" if len(failures) > 3 else ""
        raise FleetError(
            f"{len(failures)} of {len(items)} tasks failed: {head}{more}", failures, results
        )
    return results  # type: ignore[return-value]


def _run_serial(
    fn: Callable[[T], R], items: list[T], progress: Progress | None
) -> list[_Outcome[R]]:
    outcomes = []
    for i, item in enumerate(items):
        outcomes.append(_call(fn, item))
        if progress is not None:
            progress(i + 1, len(items))
    return outcomes


def _mp_context() -> Any:
    if sys.platform.startswith("linux"):
        return multiprocessing.get_context("forkserver")
    return multiprocessing.get_context("spawn")


BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def _one_blas_thread() -> Iterator[None]:
    """Worker processes started inside get one BLAS thread unless the caller chose otherwise
    (as the CLI does for itself, see cli/__init__.py: on 5x5 matrices BLAS threads only cost;
    N processes with N threads each also oversubscribe the cores)."""
    added = [v for v in BLAS_THREAD_VARS if v not in os.environ]
    for v in added:
        os.environ[v] = "1"
    try:
        yield
    finally:
        for v in added:
            os.environ.pop(v, None)


def _run_pool(
    fn: Callable[[T], R], items: list[T], n: int, progress: Progress | None, restarts: int
) -> list[_Outcome[R]]:
    with _one_blas_thread():
        return _run_pool_in(fn, items, n, progress, restarts)


def _run_pool_in(
    fn: Callable[[T], R], items: list[T], n: int, progress: Progress | None, restarts: int
) -> list[_Outcome[R]]:
    outcomes: dict[int, _Outcome[R]] = {}
    pending = list(range(len(items)))
    broken = 0
    while pending:
        with ProcessPoolExecutor(max_workers=n, mp_context=_mp_context()) as pool:
            futures: dict[Future[_Outcome[R]], int] = {
                pool.submit(_call, fn, items[i]): i for i in pending
            }
            try:
                remaining = set(futures)
                while remaining:
                    done, remaining = wait(remaining, return_when=FIRST_COMPLETED)
                    for fut in done:
                        try:
                            outcomes[futures[fut]] = fut.result()
                        except BrokenProcessPool:
                            continue
                        if progress is not None:
                            progress(len(outcomes), len(items))
            except BaseException:
                pool.shutdown(wait=False, cancel_futures=True)
                raise
        pending = [i for i in pending if i not in outcomes]
        if pending:
            broken += 1
            if broken > restarts:
                for i in pending:
                    outcomes[i] = _Outcome(
                        False,
                        error="a worker process died on every attempt",
                        code=code_fingerprint(),
                    )
                break
    return [outcomes[i] for i in range(len(items))]


def _run_dask(
    fn: Callable[[T], R], items: list[T], scheduler: Any, progress: Progress | None, label: str
) -> list[_Outcome[R]]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise LogError(
            "a Dask scheduler needs the package `distributed`: pip install 'birm[fleet]'"
        ) from None
    own = not isinstance(scheduler, Client)
    if own:
        try:
            client = Client(str(scheduler), timeout="10s", set_as_default=False)
        except OSError as exc:
            raise LogError(f"cannot connect to the Dask scheduler {scheduler}: {exc}") from None
    else:
        client = scheduler
    run = uuid.uuid4().hex[:8]
    futures = []
    try:
        futures = [
            client.submit(_call, fn, item, key=f"{label}-{run}-{i}", pure=False)
            for i, item in enumerate(items)
        ]
        index = {f.key: i for i, f in enumerate(futures)}
        outcomes: dict[int, _Outcome[R]] = {}
        for fut in as_completed(futures, loop=client.loop):
            i = index[fut.key]
            try:
                outcomes[i] = fut.result()
            except Exception as exc:  # KilledWorker: the task killed too many workers
                outcomes[i] = _Outcome(
                    False, error=f"{type(exc).__name__}: {exc}", code=code_fingerprint()
                )
            if progress is not None:
                progress(len(outcomes), len(items))
        return [outcomes[i] for i in range(len(items))]
    except BaseException:
        if futures and not own:
            client.cancel(futures)
        raise
    finally:
        if own:
            client.close()


code_fingerprint()  # now, while the files are (close to) those this process imported
