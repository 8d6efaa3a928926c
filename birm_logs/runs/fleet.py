"""Many replays and compares at once, on the backends of `birm_logs.runs.task_executor`
(serial, local processes or a Dask cluster; its docs say how failures and killed workers are
handled).

Tasks are idempotent: each writes its output through `birm_logs.io.outputs.atomic_output`
(a temporary name, renamed onto the final one when complete), so a killed task leaves no
half-written output, and running it again replaces the output whole. Temporary files left by
killed workers are removed when the run finishes.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from birm_logs.errors import LogError
from birm_logs.format.names import COMPRESSION
from birm_logs.runs.task_executor import DEFAULT_RESTARTS, Progress, map_tasks

# ------------------------------------------------------------------ tasks


@dataclass(frozen=True)
class ReplayTask:
    """Replay ``log`` through ``planner`` in ``mode`` (see
    `birm_logs.runs.recorded_runs.REPLAY_MODES`),
    writing ``out``."""

    log: Path
    planner: str
    mode: str
    out: Path
    foxglove: bool = True
    """Write Foxglove's channels beside /birm/cycle (birm_logs.io.foxglove_channels)."""
    compression: str = COMPRESSION
    """The output's chunk compression (`birm_logs.format.names.Compression`)."""

    def __str__(self) -> str:
        return f"{self.log.name} {self.planner} {self.mode}"


@dataclass(frozen=True)
class ReplayResult:
    task: ReplayTask
    cycles: int
    seconds: float
    """Wall-clock time of the task on its worker."""
    worker: str
    """``host:pid`` of the process that ran it (the last attempt, after a retry)."""
    status_counts: dict[str, int] = field(default_factory=dict)
    cpu_seconds: float = 0.0
    """CPU time of the task's process during the task (``seconds`` minus waiting for a core)."""


def replay_output_name(log: Path, planner: str, mode: str) -> str:
    """The file name of a replay's output: ``<log stem>.<planner>.<mode>.mcap``."""
    return f"{Path(log).stem}.{planner}.{mode}.mcap"


def plan_replays(
    logs: Iterable[Path],
    planners: Sequence[str],
    out_dir: Path,
    mode: str = "closed-loop",
    *,
    foxglove: bool = True,
    compression: str = COMPRESSION,
) -> list[ReplayTask]:
    """One task per (log, planner), outputs named by `replay_output_name` in ``out_dir``.

    Paths are made absolute (a cluster worker has another working directory). Raises LogError
    for an unknown mode, a missing log, or two tasks that would write the same file (two logs
    with the same name from different directories).
    """
    from birm_logs.runs.recorded_runs import REPLAY_MODES

    if mode not in REPLAY_MODES:
        raise LogError(f"unknown replay mode {mode!r} (known: {', '.join(REPLAY_MODES)})")
    out_dir = Path(out_dir).absolute()
    tasks: list[ReplayTask] = []
    seen: dict[Path, Path] = {}
    for log in logs:
        log = Path(log).absolute()
        if not log.is_file():
            raise LogError("no such log", log)
        for name in planners:
            out = out_dir / replay_output_name(log, name, mode)
            if out in seen and seen[out] != log:
                raise LogError(
                    f"{seen[out]} and {log} would both be replayed to {out.name}; "
                    "rename one or replay them into different directories"
                )
            seen[out] = log
            tasks.append(ReplayTask(log, name, mode, out, foxglove, compression))
    return tasks


def replay_task(task: ReplayTask) -> ReplayResult:
    """Run one replay (on whichever process the backend chose)."""
    from birm_logs.runs.recorded_runs import REPLAY_MODES

    t0, c0 = time.perf_counter(), time.process_time()
    result: Any = REPLAY_MODES[task.mode](
        task.log, task.planner, task.out, None, foxglove=task.foxglove, compression=task.compression
    )
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    if isinstance(result, int):  # open loop returns the cycle count
        cycles, counts = result, {}
    else:
        cycles = int(result.cycles)
        counts = {str(k): int(v) for k, v in dict(getattr(result, "status_counts", {})).items()}
    return ReplayResult(task, cycles, seconds, _worker_id(), counts, cpu)


def compare_task(log: Path) -> dict[str, Any]:
    """The `compare` metrics of one log (`birm_logs.analysis.metrics.compare_metrics`)."""
    from birm_logs.analysis.metrics import compare_metrics

    return dict(compare_metrics(log))


def _worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


# ------------------------------------------------------------------ entry points


def run_replays(
    tasks: Sequence[ReplayTask],
    *,
    workers: int = 1,
    scheduler: Any = None,
    progress: Progress | None = None,
    restarts: int = DEFAULT_RESTARTS,
) -> list[ReplayResult]:
    """Run replay tasks (see `plan_replays`); results in the order of ``tasks``.

    Raises FleetError after all tasks ran if any failed (the others' outputs are complete).
    """
    for out_dir in {t.out.parent for t in tasks}:
        out_dir.mkdir(parents=True, exist_ok=True)
    try:
        return map_tasks(
            replay_task,
            list(tasks),
            workers=workers,
            scheduler=scheduler,
            progress=progress,
            restarts=restarts,
            label="birm-replay",
        )
    finally:
        remove_partials([t.out for t in tasks])


def compare_logs(
    logs: Sequence[Path],
    *,
    workers: int = 1,
    scheduler: Any = None,
    progress: Progress | None = None,
) -> list[dict[str, Any]]:
    """`compare_metrics` of every log, in the order of ``logs`` (``log`` as given: the tasks
    themselves get absolute paths)."""
    rows = map_tasks(
        compare_task,
        [Path(p).absolute() for p in logs],
        workers=workers,
        scheduler=scheduler,
        progress=progress,
        label="birm-compare",
    )
    for row, log in zip(rows, logs, strict=True):
        if "log" in row:
            row["log"] = str(log)
    return rows


def remove_partials(outputs: Iterable[Path]) -> list[Path]:
    """Delete the temporary files that killed workers left beside ``outputs``.

    `atomic_output` removes its temporary file on any exception, so only a killed process leaves
    one (``.<name>.partial-<pid>``). One is removed when the final output exists and was
    completed after the temporary file was last written: the task was rerun elsewhere, and the
    file is an abandoned attempt (a writer still running would keep its file newer).
    """
    removed = []
    for out in outputs:
        out = Path(out)
        try:
            done = out.stat().st_mtime_ns
        except FileNotFoundError:
            continue
        for tmp in out.parent.glob(f".{out.name}.partial-*"):
            try:
                if tmp.stat().st_mtime_ns <= done:
                    tmp.unlink()
                    removed.append(tmp)
            except FileNotFoundError:
                pass
    return removed
