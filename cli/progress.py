"""A rich progress bar for any work longer than a second (on stderr, so stdout stays clean)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from planner.sim.warmup_lanes import LANES as LANES_OF_THE_PLANNER

stderr = Console(stderr=True)


@contextmanager
def progress_bar(description: str, total: int) -> Iterator[Callable[[int, int], None]]:
    """Yields `update(done, total)`; hidden when stderr is not a terminal."""
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=stderr,
        transient=True,
        disable=not stderr.is_terminal,
    ) as bar:
        task = bar.add_task(description, total=total)

        def update(done: int, total_: int) -> None:
            bar.update(task, completed=done, total=total_)

        yield update


COMPILE_LANES = (
    *LANES_OF_THE_PLANNER,
    ("birm_logs.runs.recording_warmup:record_and_read",),
)
"""The warm-up's worker processes on a cold cache (planner/sim/warmup_lanes.py): the planner's,
and one for the recorder and the reader, which every recording command uses next."""


def prepare_planner_code() -> None:
    """Compile (first run on this machine) or load the planner's compiled code, with a status
    line, before a progress bar starts."""
    from birm_logs.runs.interrupts import deferred_interrupts, interrupt_pending
    from planner.sim.warmup import warm_up

    # a signal during the compile only sets a flag, acted on when it ends: raised at once it can
    # land in llvmlite's object-cache callback, where ctypes prints the exception and drops it
    # (the command then ran on), or in compiled code as a SystemError; the compile's worker
    # processes are ended within 50 ms, and in-process loading stops at the next of its steps
    with (
        stderr.status("preparing the planner's compiled code (built once per machine, ~1 min)"),
        deferred_interrupts(),
    ):
        warm_up(stop=interrupt_pending, lanes=COMPILE_LANES)
