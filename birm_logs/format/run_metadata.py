"""The run description (``birm.run`` metadata + attachments) to and from MCAP metadata strings."""

from __future__ import annotations

import json
import zlib
from typing import Any

from birm_logs.errors import CorruptLogError, SchemaVersionError
from birm_logs.format.names import SCHEMA_VERSION, RunKey
from planner.planners.cycle_record import RunInfo


def _num(x: float) -> str:
    return repr(float(x))


def _checksum(items: dict[str, str]) -> str:
    payload = json.dumps(
        {k: v for k, v in items.items() if k != RunKey.CHECKSUM}, sort_keys=True
    ).encode()
    return f"{zlib.crc32(payload):08x}"


def run_metadata(info: RunInfo, start_time_ns: int) -> dict[str, str]:
    """The string map of the ``birm.run`` metadata record for ``info``."""
    items = {
        RunKey.PLANNER: info.planner,
        RunKey.SOLVER: info.solver,
        RunKey.EE_FRAME: info.ee_frame,
        RunKey.DT: _num(info.dt),
        RunKey.LIMITS: json.dumps(info.limits),
        RunKey.OBSTACLES: json.dumps(info.obstacles),
        RunKey.D_S: _num(info.d_s),
        RunKey.DELTA: _num(info.delta),
        RunKey.SCENARIO: info.scenario,
        RunKey.SOFTWARE_VERSION: info.software_version,
        RunKey.SCHEMA_VERSION: str(SCHEMA_VERSION),
        RunKey.SETTINGS: json.dumps(info.settings),
        RunKey.START_TIME_NS: str(start_time_ns),
    }
    items[RunKey.CHECKSUM] = _checksum(items)
    return items


def check_schema_version(value: str | None, path: Any = None) -> int:
    """The schema version in ``value``; SchemaVersionError if missing, bad or too new."""
    if value is None:
        raise SchemaVersionError(
            "no schema_version in the birm.run metadata", path, supported=SCHEMA_VERSION
        )
    try:
        version = int(value)
    except ValueError:
        raise SchemaVersionError(
            f"schema_version {value!r} is not an integer",
            path,
            found=value,
            supported=SCHEMA_VERSION,
        ) from None
    if version > SCHEMA_VERSION or version < 1:
        raise SchemaVersionError(
            f"schema version {version} is not supported (this birm_logs reads 1..{SCHEMA_VERSION});"
            " upgrade birm"
            if version > SCHEMA_VERSION
            else f"invalid schema version {version}",
            path,
            found=value,
            supported=SCHEMA_VERSION,
        )
    return version


def parse_run(items: dict[str, str], urdf: str, scenario_toml: str, path: Any = None) -> RunInfo:
    """RunInfo from the ``birm.run`` strings and the two attachments (checked, exact)."""
    check_schema_version(items.get(RunKey.SCHEMA_VERSION), path)
    stored = items.get(RunKey.CHECKSUM)
    if stored is not None and stored != _checksum(items):
        raise CorruptLogError("birm.run metadata fails its checksum", path)
    try:
        limits = json.loads(items[RunKey.LIMITS])
        obstacles = json.loads(items[RunKey.OBSTACLES])
        settings = json.loads(items.get(RunKey.SETTINGS, "{}"))
        info = RunInfo(
            planner=items[RunKey.PLANNER],
            solver=items[RunKey.SOLVER],
            ee_frame=items[RunKey.EE_FRAME],
            dt=float(items[RunKey.DT]),
            limits=limits,
            obstacles=obstacles,
            d_s=float(items[RunKey.D_S]),
            delta=float(items[RunKey.DELTA]),
            scenario=items[RunKey.SCENARIO],
            scenario_toml=scenario_toml,
            urdf=urdf,
            software_version=items[RunKey.SOFTWARE_VERSION],
            settings=settings,
        )
    except KeyError as exc:
        raise CorruptLogError(f"birm.run metadata lacks key {exc.args[0]!r}", path) from None
    except ValueError as exc:  # json.JSONDecodeError is a ValueError
        raise CorruptLogError(f"birm.run metadata has a malformed value: {exc}", path) from None
    if not isinstance(limits, dict) or not isinstance(obstacles, list):
        raise CorruptLogError("birm.run limits/obstacles have the wrong JSON type", path)
    return info


def start_time_ns(items: dict[str, str]) -> int:
    try:
        return int(items.get(RunKey.START_TIME_NS, "0"))
    except ValueError:
        return 0
