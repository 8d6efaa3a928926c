"""Test-session settings shared by every test (see cli/__init__.py for why one BLAS thread)."""

import os

import pytest

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


def pytest_sessionstart(session: pytest.Session) -> None:
    """With xdist workers (`-n`), this process fills numba's cache before they start (xdist
    starts them after this hook): on a cold cache every worker would otherwise compile the same
    kernels at the same time, each for itself. The compile runs in processes side by side
    (planner/sim/warmup_lanes.py), the CLI's lanes (the recorder's and the reader's code too);
    the workers then load the kernels from the cache."""
    config = session.config
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return
    from cli.progress import COMPILE_LANES
    from planner.sim import warmup_lanes

    if warmup_lanes.worth_compiling_in_parallel():
        warmup_lanes.compile_in_parallel(lanes=COMPILE_LANES)
