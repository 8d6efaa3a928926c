"""Freeze the format fixtures of this release: small logs written by this birm, and what this
birm says about them, under tests/fixtures/logs/<version>/ and tests/fixtures/schemas/<version>/.

    python tests/compat/freeze_fixtures.py      # once per release that changes the log format

It refuses to touch a version directory that exists: a frozen fixture is never regenerated or
edited (tests/compat/test_frozen_logs.py fails if one changes). The same `observe` computes the
expected outputs here and, with the code of a later release, in the test.

What is observed of a log (file names relative to the version directory):

- `NAME.exit.json`: the exit codes of `birm info NAME`, `birm compare NAME --json` and
  `birm check NAME`, run from the version directory (`check`'s is its verdict);
- `NAME.info.txt`: what `birm info NAME` printed (absent when it failed);
- `NAME.compare.json`: what `birm compare NAME --json` printed (absent when it failed);
- `NAME.cycles.json`: `birm_logs.read_cycles(NAME)`: its row count and, per column, a sha256
  (see `column_sha256`), or `"readable": false` when read_cycles raises LogError.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import sys
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[2]
LOGS = ROOT / "tests" / "fixtures" / "logs"
SCHEMAS = ROOT / "tests" / "fixtures" / "schemas"
MANIFEST = "MANIFEST.sha256"
DESCRIPTOR = "birm.cycle.fds.binpb"
"""The serialized FileDescriptorSet of schemas/birm/cycle.proto, as every log embeds it."""

CYCLES = 400
"""Cycles per log: 8 s of the path at Δt = 20 ms, a few hundred kB per log."""


@dataclass(frozen=True)
class Fixture:
    """One frozen log's recipe. Like sample_logs/generate.py's Sample on purpose, not shared
    with it: the sample set changes with every physics change, this script's definitions
    stay with the fixtures they made."""

    name: str
    scenario: str
    planner: str
    seed: int = 0
    drift_m: float | None = None
    truncate_fraction: float | None = None
    """Keep this fraction of the file's bytes: the recording stopped mid-file. Such a log is
    recorded in 16 KiB chunks (the recorder's default, 1 MiB, would hold all 400 cycles in one
    chunk and leave `recover` nothing to salvage)."""
    recovered_from: str | None = None
    """`birm recover` of that (truncated) fixture."""


FIXTURES: tuple[Fixture, ...] = (
    Fixture("bridge-i.ke-alm", "bridge-i", "ke-alm"),
    Fixture("bridge-ii.ke-qp", "bridge-ii", "ke-qp"),
    Fixture("bridge-i.ke-alm.drift-0.2", "bridge-i", "ke-alm", seed=1, drift_m=0.2),
    Fixture("bridge-i.wpinv.truncated", "bridge-i", "wpinv", truncate_fraction=0.55),
    Fixture(
        "bridge-i.wpinv.recovered", "bridge-i", "wpinv", recovered_from="bridge-i.wpinv.truncated"
    ),
)


# ------------------------------------------------------------------ what is observed of a log


def column_sha256(values: pd.Series) -> str:
    """sha256 of a read_cycles column, defined so that only a change of the values moves it.

    Numbers (any int, uint, float or bool dtype) are hashed as little-endian float64 bytes,
    bit for bit (a reader decodes stored doubles exactly, so no rounding is needed, and an
    integer column that becomes int64 or float keeps its hash). Per-cycle arrays are hashed
    row by row as their length (int64) and then their elements, numbers as above and text as
    UTF-8 with a NUL after each. Any other column (status) is hashed as the text of each
    value with a NUL after it.
    """
    h = hashlib.sha256()
    if values.dtype.kind in "biuf":
        h.update(np.ascontiguousarray(values.to_numpy(), dtype="<f8").tobytes())
        return h.hexdigest()
    for v in values:
        if isinstance(v, np.ndarray | list | tuple):
            arr = np.asarray(v)
            h.update(np.int64(len(arr)).astype("<i8").tobytes())
            if arr.dtype.kind in "biuf":
                h.update(np.ascontiguousarray(arr, dtype="<f8").tobytes())
            else:
                h.update(b"".join(str(x).encode() + b"\0" for x in arr))
        else:
            h.update(str(v).encode() + b"\0")
    return h.hexdigest()


def cycles_digest(log: Path) -> dict[str, Any]:
    import birm_logs

    try:
        df = birm_logs.read_cycles(log)
    except birm_logs.LogError:
        return {"readable": False}
    return {
        "readable": True,
        "rows": len(df),
        "columns": {str(c): column_sha256(df[c]) for c in df.columns},
    }


def _cli(args: list[str]) -> tuple[int, str]:
    from typer.testing import CliRunner

    from cli.app import app

    result = CliRunner().invoke(app, args)
    return result.exit_code, result.stdout


def observe(log: Path) -> dict[str, Any]:
    """What the current code says about `log`, run from the log's directory with its bare name
    (so no path of this machine enters the output)."""
    with contextlib.chdir(log.parent):
        info_code, info = _cli(["info", log.name])
        compare_code, compare = _cli(["compare", log.name, "--json"])
        check_code, _ = _cli(["check", log.name])
        cycles = cycles_digest(Path(log.name))
    return {
        "exit": {"info": info_code, "compare": compare_code, "check": check_code},
        "info": info if info_code == 0 else None,
        "compare": json.loads(compare) if compare_code == 0 else None,
        "cycles": cycles,
    }


def _files(log: Path) -> dict[str, Path]:
    base = log.parent / log.stem
    return {
        "exit": Path(f"{base}.exit.json"),
        "info": Path(f"{base}.info.txt"),
        "compare": Path(f"{base}.compare.json"),
        "cycles": Path(f"{base}.cycles.json"),
    }


def write_observations(log: Path, seen: dict[str, Any]) -> None:
    for key, path in _files(log).items():
        if seen[key] is None:
            continue
        text = seen[key] if key == "info" else json.dumps(seen[key], indent=2) + "\n"
        path.write_text(text)


def read_observations(log: Path) -> dict[str, Any]:
    seen: dict[str, Any] = {}
    for key, path in _files(log).items():
        if not path.exists():
            seen[key] = None
        else:
            seen[key] = path.read_text() if key == "info" else json.loads(path.read_text())
    return seen


# ------------------------------------------------------------------ integrity of what is frozen


def sha256_file(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def manifest_lines(directory: Path) -> list[str]:
    """`sha256  name` of every file in `directory` but the manifest, sorted by name."""
    files = sorted(p for p in directory.iterdir() if p.is_file() and p.name != MANIFEST)
    return [f"{sha256_file(p)}  {p.name}" for p in files]


def write_manifest(directory: Path) -> None:
    header = (
        "# Frozen: written once by tests/compat/freeze_fixtures.py. Never edit, regenerate or\n"
        "# delete anything in this directory; tests/compat/test_frozen_logs.py fails if you do.\n"
    )
    (directory / MANIFEST).write_text(header + "\n".join(manifest_lines(directory)) + "\n")


def read_manifest(directory: Path) -> list[str]:
    text = (directory / MANIFEST).read_text()
    return [line for line in text.splitlines() if line and not line.startswith("#")]


# ------------------------------------------------------------------ freezing


def release_version() -> str:
    version = metadata.version("birm")
    if "+" in version or "dev" in version:
        raise SystemExit(f"refusing to freeze fixtures of a non-release version {version}")
    return version


def freeze_schema(directory: Path) -> None:
    from birm_logs.format.schema import file_descriptor_set

    directory.mkdir(parents=True)
    (directory / DESCRIPTOR).write_bytes(file_descriptor_set())
    write_manifest(directory)


def _record_small_chunks(fx: Fixture, path: Path) -> None:
    """`record_simulation`'s run (same run description), recorded in 16 KiB chunks."""
    from birm_logs import Recorder
    from planner import load_scenario, make_planner, run_info_for, simulate

    scenario = load_scenario(fx.scenario)
    planner = make_planner(fx.planner, scenario)
    drift = scenario.drift.lateral_m if fx.drift_m is None else fx.drift_m
    extra = {"seed": fx.seed, "platform_drift_m": drift, "mode": "simulate"}
    with Recorder(path, run_info_for(scenario, planner, extra), chunk_size=16 << 10) as rec:
        simulate(scenario, planner, rec, cycles=CYCLES, seed=fx.seed, platform_drift_m=drift)


def freeze_logs(directory: Path) -> None:
    from birm_logs import recover
    from birm_logs.runs.recorded_runs import record_simulation
    from planner import load_scenario

    directory.mkdir(parents=True)
    for fx in FIXTURES:
        path = directory / f"{fx.name}.mcap"
        if fx.recovered_from is not None:
            recover(directory / f"{fx.recovered_from}.mcap", path)
        elif fx.truncate_fraction is None:
            record_simulation(
                load_scenario(fx.scenario),
                fx.planner,
                path,
                cycles=CYCLES,
                seed=fx.seed,
                platform_drift_m=fx.drift_m,
            )
        else:
            _record_small_chunks(fx, path)
            data = path.read_bytes()
            path.write_bytes(data[: int(len(data) * fx.truncate_fraction)])
        write_observations(path, observe(path))
        print(f"{path} ({path.stat().st_size / 1e3:.0f} kB)")
    write_manifest(directory)


def freeze(version: str) -> None:
    """Write the fixtures of `version`; exit without writing anything if either exists."""
    targets = [LOGS / version, SCHEMAS / version]
    existing = [t for t in targets if t.exists()]
    if existing:
        sys.exit(f"refusing to overwrite frozen fixtures: {', '.join(map(str, existing))} exist")
    freeze_schema(SCHEMAS / version)
    freeze_logs(LOGS / version)


def main() -> None:
    freeze(release_version())


if __name__ == "__main__":
    main()
