"""The run description (``birm.run`` metadata + attachments) to and from MCAP metadata strings."""

from __future__ import annotations

import json
import re
import zlib
from typing import Any

import numpy as np

from birm_logs.errors import CorruptLogError, SchemaVersionError
from birm_logs.format.names import LOG_SOURCES, SCHEMA_VERSION, Attachment, LogSource, RunKey
from planner.errors import ModelError, ScenarioError
from planner.planners.cycle_record import RunInfo
from planner.robot.model import check_urdf_text
from planner.world.scenario import MAX_SCENARIO_BYTES
from planner.world.scenario_schema import (
    LIMITS,
    MAX_COORD_M,
    MAX_MEMBERS,
    MAX_OBSTACLE_VERTICES,
    MEMBER,
    SAFETY,
    TOP,
    Num,
    Nums,
)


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
        RunKey.SCENARIO: info.scenario,
        RunKey.SOFTWARE_VERSION: info.software_version,
        RunKey.SCHEMA_VERSION: str(SCHEMA_VERSION),
        RunKey.SETTINGS: json.dumps(info.settings),
        RunKey.START_TIME_NS: str(start_time_ns),
    }
    if info.d_s is not None:
        items[RunKey.D_S] = _num(info.d_s)
    if info.delta is not None:
        items[RunKey.DELTA] = _num(info.delta)
    if info.source != LogSource.PLANNER:  # a planner log's birm.run stays what it always was
        items[RunKey.SOURCE] = info.source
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


MAX_RUN_BYTES = 8 << 20
"""Largest ``birm.run`` metadata record read (a built-in run's is about 5 kB)."""
MAX_JSON_DEPTH = 16
"""Deepest nesting of a JSON value in ``birm.run`` (the format needs 3: obstacles' vertices)."""
_JSON_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"')
_OPEN, _CLOSE = np.frombuffer(b"[{", np.uint8), np.frombuffer(b"]}", np.uint8)


def _json(items: dict[str, str], key: str, default: str, path: Any) -> Any:
    """``items[key]`` parsed as JSON, refused when nested deeper than MAX_JSON_DEPTH (the
    parser would recurse until Python's stack limit)."""
    text = items.get(key, default)
    raw = np.frombuffer(_JSON_STRING.sub(b'""', text.encode()), np.uint8)
    depth = np.cumsum(np.isin(raw, _OPEN).astype(np.int32) - np.isin(raw, _CLOSE))
    if depth.size and int(depth.max()) > MAX_JSON_DEPTH:
        raise CorruptLogError(
            f"birm.run {key} is nested deeper than the limit of {MAX_JSON_DEPTH} levels", path
        )
    try:
        return json.loads(text)
    except ValueError as exc:  # json.JSONDecodeError is a ValueError
        raise CorruptLogError(f"birm.run {key} is not valid JSON: {exc}", path) from None


def _check(spec: Any, value: Any, key: str, path: Any) -> None:
    try:
        spec.check(value, key)
    except ScenarioError as exc:
        raise CorruptLogError(f"birm.run {exc.key} {exc.message}", path) from None


def _float(items: dict[str, str], key: str, spec: Any, path: Any) -> float:
    try:
        value = float(items[key])
    except ValueError:
        raise CorruptLogError(f"birm.run {key} is not a number: {items[key]!r:.40}", path) from None
    _check(spec, value, key, path)
    return value


def _check_limits(limits: Any, path: Any) -> None:
    if not isinstance(limits, dict) or set(limits) != set(LIMITS):
        raise CorruptLogError(
            f"birm.run limits must be a JSON object with exactly {', '.join(sorted(LIMITS))}", path
        )
    for k, spec in LIMITS.items():
        _check(spec, limits[k], f"limits.{k}", path)
    n = len(limits["q_min"])
    if n == 0 or any(len(v) != n for v in limits.values()):
        raise CorruptLogError("birm.run limits must hold one value per joint in each list", path)
    if any(lo >= hi for lo, hi in zip(limits["q_min"], limits["q_max"], strict=True)):
        raise CorruptLogError("birm.run limits.q_max must exceed q_min for every joint", path)


def _check_urdf(urdf: str, path: Any) -> None:
    try:
        check_urdf_text(urdf)
    except ModelError as exc:
        raise CorruptLogError(f"the {Attachment.URDF} attachment: {exc}", path) from None


def _check_obstacles(obstacles: Any, path: Any) -> None:
    if not isinstance(obstacles, list):
        raise CorruptLogError("birm.run obstacles must be a JSON list", path)
    if len(obstacles) > MAX_MEMBERS:
        raise CorruptLogError(
            f"birm.run holds {len(obstacles)} obstacles, more than the limit of {MAX_MEMBERS}", path
        )
    for i, o in enumerate(obstacles):
        key = f"obstacles[{i}]"
        if not isinstance(o, dict) or set(o) != {"name", "vertices"}:
            raise CorruptLogError(f"birm.run {key} must be an object with name and vertices", path)
        _check(_NAME, o["name"], f"{key}.name", path)
        _check(_VERTICES, o["vertices"], f"{key}.vertices", path)
        if not o["vertices"] or any(len(v) != 3 for v in o["vertices"]):
            raise CorruptLogError(f"birm.run {key}.vertices must be [x, y, z] points", path)


_NAME = MEMBER["name"]
_METRES_LOG = Num(-MAX_COORD_M, MAX_COORD_M, "m")
_VERTICES = Nums(_METRES_LOG, MAX_OBSTACLE_VERTICES, depth=2)


_REQUIRED = (RunKey.EE_FRAME, RunKey.DT, RunKey.LIMITS, RunKey.SOFTWARE_VERSION)
"""The robot's keys; the planner's (planner, solver, scenario, obstacles, d_s, delta, settings)
may be absent, as in a log of a loop that is not a birm planner."""


def parse_run(items: dict[str, str], urdf: str, scenario_toml: str, path: Any = None) -> RunInfo:
    """RunInfo from the ``birm.run`` strings and the two attachments, checked as strictly as a
    scenario (types, ranges, sizes), so every reader agrees on what is broken."""
    check_schema_version(items.get(RunKey.SCHEMA_VERSION), path)
    stored = items.get(RunKey.CHECKSUM)
    if stored is not None and stored != _checksum(items):
        raise CorruptLogError("birm.run metadata fails its checksum", path)
    missing = [k for k in _REQUIRED if k not in items]
    if missing:
        raise CorruptLogError(f"birm.run metadata lacks key {missing[0]!r}", path)
    if len(scenario_toml) > MAX_SCENARIO_BYTES:
        raise CorruptLogError(
            f"the {Attachment.SCENARIO} attachment is larger than the limit of "
            f"{MAX_SCENARIO_BYTES} bytes",
            path,
        )
    limits = _json(items, RunKey.LIMITS, "", path)
    _check_limits(limits, path)
    _check_urdf(urdf, path)
    obstacles = _json(items, RunKey.OBSTACLES, "[]", path)
    _check_obstacles(obstacles, path)
    settings = _json(items, RunKey.SETTINGS, "{}", path)
    if not isinstance(settings, dict):
        raise CorruptLogError("birm.run settings must be a JSON object", path)
    source = items.get(RunKey.SOURCE, LogSource.PLANNER)
    if source not in LOG_SOURCES:
        raise CorruptLogError(
            f"birm.run source {source!r:.40} is not one of {', '.join(LOG_SOURCES)}", path
        )
    return RunInfo(
        planner=items.get(RunKey.PLANNER, ""),
        solver=items.get(RunKey.SOLVER, ""),
        ee_frame=items[RunKey.EE_FRAME],
        dt=_float(items, RunKey.DT, TOP["dt"], path),
        limits=limits,
        obstacles=obstacles,
        d_s=_float(items, RunKey.D_S, SAFETY["d_s"], path) if RunKey.D_S in items else None,
        delta=_float(items, RunKey.DELTA, SAFETY["delta"], path) if RunKey.DELTA in items else None,
        scenario=items.get(RunKey.SCENARIO, ""),
        scenario_toml=scenario_toml,
        urdf=urdf,
        software_version=items[RunKey.SOFTWARE_VERSION],
        settings=settings,
        source=source,
    )


def start_time_ns(items: dict[str, str]) -> int:
    try:
        return int(items.get(RunKey.START_TIME_NS, "0"))
    except ValueError:
        return 0
