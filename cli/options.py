"""Options shared by several commands (one definition, one help text)."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from birm_logs.format.names import COMPRESSION, Compression

PlannerName = Annotated[
    str,
    typer.Option("--planner", "-p", help="Planner name (see `birm planners`).", show_default=True),
]
PlannerNames = Annotated[
    list[str],
    typer.Option("--planner", "-p", help="Planner name; repeat for several (see `birm planners`)."),
]
LogPath = Annotated[Path, typer.Argument(help="An MCAP log written by birm.", show_default=False)]
LogPaths = Annotated[
    list[Path], typer.Argument(help="One or more MCAP logs written by birm.", show_default=False)
]
OutFile = Annotated[Path, typer.Option("--output", "-o", help="File to write.")]
OutDir = Annotated[Path, typer.Option("--output", "-o", help="Directory to write into (created).")]
Seed = Annotated[int, typer.Option(help="Seed of the servo spread and the platform disturbance.")]
Drift = Annotated[
    float | None,
    typer.Option(
        "--platform-drift",
        help="Platform disturbance: largest lateral offset in m (default: the scenario's);"
        " played slowly enough to keep the scenario's [platform] drift_accel_max_mps2.",
        min=0.0,
    ),
]
Workers = Annotated[
    int,
    typer.Option(
        "--workers",
        "-j",
        min=0,
        help="Local worker processes (1: in this process; 0: one per CPU).",
    ),
]
Scheduler = Annotated[
    str | None,
    typer.Option(
        "--scheduler",
        show_default=False,
        help="Dask scheduler tcp://HOST:PORT (pip install 'birm[fleet]'); every worker needs the "
        "same birm and sees the same paths.",
    ),
]
Foxglove = Annotated[
    bool,
    typer.Option(
        "--foxglove/--no-foxglove",
        help="Write Foxglove's channels (/tf, /joint_states, /birm/scene, /robot_description, "
        "/birm/log) beside /birm/cycle; --no-foxglove: a minimal log.",
    ),
]


ChunkCompression = StrEnum(  # type: ignore[misc]
    "ChunkCompression", {name: name for name in Compression.ALL}
)
"""The chunk compressions a log can be written with (`birm_logs.format.names.Compression`)."""

CompressionOption = Annotated[
    ChunkCompression,
    typer.Option(
        "--compression",
        help="Chunk compression of the log written: lz4 decompresses ~4x faster (a read's "
        "floor ~0.45 µs a cycle against ~1.25 with zstd); zstd makes files 10-20 % smaller.",
        case_sensitive=False,
    ),
]
DEFAULT_COMPRESSION = ChunkCompression(COMPRESSION)
