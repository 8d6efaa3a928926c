"""Fixtures of the fleet tests: small logs, and a real Dask cluster on 127.0.0.1."""

from __future__ import annotations

import shutil
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from fleet_cluster import DaskCluster, make_logs


@pytest.fixture(scope="session")
def fleet_logs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Three small logs on two bridges."""
    return make_logs(
        tmp_path_factory.mktemp("fleet-logs"),
        [("bridge-i", "ke-alm", 0), ("bridge-i", "ke-alm", 1), ("bridge-ii", "ke-alm", 0)],
    )


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[DaskCluster]:
    pytest.importorskip("distributed")
    if shutil.which("dask", path=str(Path(sys.executable).parent)) is None:
        pytest.importorskip("distributed.cli.dask_scheduler")
    cluster = DaskCluster(tmp_path_factory.mktemp("dask"))
    try:
        cluster.start(2)
        yield cluster
    finally:
        cluster.stop()
