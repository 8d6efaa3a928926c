"""The keys a scenario TOML may hold, their types and ranges: checked before anything is built.

A key that is not listed here is an error that names it and the closest valid key (a typo in a
bridge member's table would otherwise silently drop that member from the obstacles). Booleans
must be TOML booleans, strings TOML strings, and every number lies in a stated range, so a value
that would give a NaN log or an endless run is refused with its key named. The structural
checks (convexity, q_min < q_max, one duration per segment, ...) stay with the code that builds
each part; this module only knows keys, types and ranges.

The ranges are generous bounds of physical sense, not tuning advice (SI units: m, s, rad).
"""

from __future__ import annotations

import difflib
import math
import operator
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from planner.errors import RunLimitError, ScenarioError

MAX_RUN_CYCLES = 5_000_000
"""Upper bound on one run's cycles (27.8 h at the built-ins' 50 Hz; a log of about 15 GB)."""
MAX_SEED = 2**32 - 1
ACCEL_BANDS = ("measured", "command")
"""Where the acceleration band of Ω± is centred (planner/robot/velocity_bounds.py): on the
measured velocity (the paper's form) or on the previous command (servo-aware)."""
MAX_WAYPOINTS = 1_000
MAX_MEMBERS = 100
"""Bridge members of one scenario (and obstacles of one log's run description): the built-ins
have 4 and 5. Analysis time grows with members x cycles (measured: 1,000 members made `compare`
of 684 cycles take 120 s), so the bound keeps a hostile log from running for hours."""
MAX_VERTICES = 100
"""Vertices (or section points) of one bridge member."""
MAX_OBSTACLE_VERTICES = 2 * MAX_VERTICES
"""Vertices of one obstacle in a log (a prism has twice its section's points)."""
MAX_GIRDERS = 100
MAX_COORD_M = 1.0e4
MAX_TIME_S = 1.0e6


def _too_many(key: str, n: int, limit: int) -> ScenarioError:
    return ScenarioError(key, f"has {n} entries, more than the limit of {limit}")


@dataclass(frozen=True)
class Num:
    """A finite number in [lo, hi] (lo excluded when `open_lo`)."""

    lo: float
    hi: float
    unit: str = ""
    open_lo: bool = False

    def check(self, value: Any, key: str) -> None:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ScenarioError(key, f"must be a number{self._in()}, got {value!r}")
        if not math.isfinite(value):
            raise ScenarioError(key, f"must be a finite number{self._in()}, got {value!r}")
        low_bad = value <= self.lo if self.open_lo else value < self.lo
        if low_bad or value > self.hi:
            raise ScenarioError(key, f"must lie in {self._range()}, got {value!r}")

    def _range(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return f"{'(' if self.open_lo else '['}{self.lo:g}, {self.hi:g}]{unit}"

    def _in(self) -> str:
        return f" in {self._range()}"


@dataclass(frozen=True)
class Nums:
    """A list (of lists, `depth` levels) of numbers, each checked by `item`; at most
    `max_len` entries at the outer level."""

    item: Num
    max_len: int = 64
    depth: int = 1

    def check(self, value: Any, key: str) -> None:
        self._walk(value, key, self.depth)

    def _walk(self, value: Any, key: str, depth: int) -> None:
        what = "a list of numbers" if depth == 1 else f"a list of {depth}-level lists of numbers"
        if not isinstance(value, list):
            raise ScenarioError(key, f"must be {what}, got {value!r:.60}")
        if depth == self.depth and len(value) > self.max_len:
            raise _too_many(key, len(value), self.max_len)
        for i, v in enumerate(value):
            if depth == 1:
                self.item.check(v, f"{key}[{i}]")
            else:
                self._walk(v, f"{key}[{i}]", depth - 1)


@dataclass(frozen=True)
class Bool:
    def check(self, value: Any, key: str) -> None:
        if not isinstance(value, bool):
            raise ScenarioError(key, f"must be true or false (a TOML boolean), got {value!r}")


@dataclass(frozen=True)
class Str:
    choices: tuple[str, ...] = ()
    max_len: int = 4096

    def check(self, value: Any, key: str) -> None:
        if not isinstance(value, str):
            raise ScenarioError(key, f"must be a string, got {value!r:.60}")
        if len(value) > self.max_len:
            raise ScenarioError(key, f"is longer than {self.max_len} characters")
        if self.choices and value not in self.choices:
            raise ScenarioError(key, f"must be one of {', '.join(self.choices)}, got {value!r}")


@dataclass(frozen=True)
class Table:
    keys: Mapping[str, Any]

    def check(self, value: Any, key: str) -> None:
        if not isinstance(value, Mapping):
            raise ScenarioError(key, f"must be a table, got {value!r:.60}")
        check_table(value, self.keys, key)


@dataclass(frozen=True)
class Tables:
    """An array of tables (`[[name]]`), each with `keys`, at most `max_len` of them."""

    keys: Mapping[str, Any]
    max_len: int

    def check(self, value: Any, key: str) -> None:
        if not isinstance(value, list):
            raise ScenarioError(key, "must be an array of tables")
        if len(value) > self.max_len:
            raise _too_many(key, len(value), self.max_len)
        for i, item in enumerate(value):
            if not isinstance(item, Mapping):
                raise ScenarioError(f"{key}[{i}]", "must be a table")
            check_table(item, self.keys, f"{key}[{i}]")


_METRES = Num(-MAX_COORD_M, MAX_COORD_M, "m")
_POS_M = Num(0.0, MAX_COORD_M, "m", open_lo=True)
_JOINT = Num(-1.0e3, 1.0e3, "rad or m")
_JOINT_RATE = Num(0.0, 1.0e3, "rad/s^k or m/s^k", open_lo=True)
_SECONDS = Num(0.0, MAX_TIME_S, "s")
_POS_S = Num(0.0, MAX_TIME_S, "s", open_lo=True)

ROBOT = {"urdf": Str(), "ee_frame": Str(max_len=256), "q0": Nums(_JOINT)}
LIMITS = {
    "ddq_max": Nums(_JOINT_RATE),
    "dq_max": Nums(_JOINT_RATE),
    "q_min": Nums(_JOINT),
    "q_max": Nums(_JOINT),
}
PATH = {
    "waypoints": Nums(_METRES, MAX_WAYPOINTS, depth=2),
    "durations": Nums(_POS_S, MAX_WAYPOINTS),
    "hold_start": _SECONDS,
    "hold_end": _SECONDS,
}
CONTROLLER = {
    "kp": Num(0.0, 1.0e3, "1/s"),
    "servo_tau": Num(0.0, 10.0, "s", open_lo=True),
    "braking_bounds": Bool(),
    "relax_weight": Num(0.0, 1.0e12, open_lo=True),
    "braking_margin_s": Num(0.0, 10.0, "s"),
    "accel_band": Str(ACCEL_BANDS),
}
SAFETY = {
    "d_s": Num(0.0, 10.0, "m"),
    "delta": Num(0.0, 1.0e3, "1/s", open_lo=True),
    "influence": Num(0.0, 100.0, "m", open_lo=True),
    "platform_feedforward": Bool(),
    "record_all_pairs": Bool(),
    "max_platform_speed": Num(0.0, 100.0, "m/s", open_lo=True),
    "braking_share": Num(0.0, 1.0, open_lo=True),
    "feature_rows": Bool(),
}
PLATFORM = {
    "drift_lateral_m": Num(0.0, 100.0, "m"),
    "drift_heading_rad": Num(0.0, math.pi, "rad"),
    "drift_period_s": _POS_S,
    "drift_along_m": Num(0.0, 100.0, "m"),
    "drift_accel_max_mps2": Num(0.0, 100.0, "m/s^2", open_lo=True),
}
GIRDER = {"name": Str(max_len=256), "y_min": _METRES, "y_max": _METRES, "depth": _METRES}
MEMBER = {
    "name": Str(max_len=256),
    "section": Nums(_METRES, MAX_VERTICES, depth=2),
    "vertices": Nums(_METRES, MAX_VERTICES, depth=2),
    "x_min": _METRES,
    "x_max": _METRES,
}
_PARAPET = {"parapet_height": _METRES, "parapet_width": _METRES}
_DECK = {"deck_edge_y": _METRES, "deck_top_z": _METRES, "deck_width": _METRES}
BRIDGE_TYPES: dict[str, dict[str, Any]] = {
    "slab-on-girder": {
        **_DECK,
        **_PARAPET,
        "deck_thickness": _METRES,
        "girders": Tables(GIRDER, MAX_GIRDERS),
    },
    "box-girder": {
        **_DECK,
        **_PARAPET,
        "cantilever_length": _METRES,
        "cantilever_root_thickness": _METRES,
        "cantilever_tip_thickness": _METRES,
        "box_top_width": _METRES,
        "box_depth": _METRES,
        "web_run": _METRES,
    },
    "members": {},
}
_BRIDGE_TYPE = Str(tuple(BRIDGE_TYPES))
BRIDGE_COMMON = {
    "type": _BRIDGE_TYPE,
    "length": _POS_M,
    "members": Tables(MEMBER, MAX_MEMBERS),
}
TOP = {
    "name": Str(max_len=256),
    "description": Str(),
    "dt": Num(1.0e-4, 1.0, "s"),
    "robot": Table(ROBOT),
    "limits": Table(LIMITS),
    "path": Table(PATH),
    "controller": Table(CONTROLLER),
    "safety": Table(SAFETY),
    "platform": Table(PLATFORM),
}
"""Top-level keys; `[bridge]` is checked by `check_bridge` (its keys depend on its type)."""


def _suggest(key: str, valid: list[str]) -> str:
    close = difflib.get_close_matches(key, valid, n=1, cutoff=0.6)
    return f"; did you mean '{close[0]}'?" if close else f" (valid: {', '.join(sorted(valid))})"


def check_table(data: Mapping[str, Any], keys: Mapping[str, Any], where: str) -> None:
    """Every key of `data` is one of `keys` and of the right type and range."""
    prefix = f"{where}." if where else ""
    for k, value in data.items():
        spec = keys.get(k)
        if spec is None:
            raise ScenarioError(f"{prefix}{k}", "is not a scenario key" + _suggest(k, list(keys)))
        spec.check(value, f"{prefix}{k}")


def check_bridge(bridge: Any) -> None:
    if not isinstance(bridge, Mapping):
        raise ScenarioError("bridge", "table is missing")
    kind = bridge.get("type", "slab-on-girder")
    _BRIDGE_TYPE.check(kind, "bridge.type")
    keys = {**BRIDGE_COMMON, **BRIDGE_TYPES[kind]}
    for k in bridge:
        if k not in keys and any(k in other for other in BRIDGE_TYPES.values()):
            raise ScenarioError(
                f"bridge.{k}",
                f"is not a key of a bridge of type '{kind}'" + _suggest(k, list(keys)),
            )
    check_table(bridge, keys, "bridge")


@dataclass(frozen=True)
class _Bridge:
    def check(self, value: Any, key: str) -> None:
        check_bridge(value)


def check_scenario_data(data: Mapping[str, Any]) -> None:
    """Keys, types and ranges of a parsed scenario TOML (ScenarioError naming the key)."""
    check_table(data, {**TOP, "bridge": _Bridge()}, "")
    if "bridge" not in data:
        raise ScenarioError("bridge", "table is missing")


def _whole(value: Any) -> int | None:
    if isinstance(value, bool):
        return None
    try:
        return operator.index(value)
    except TypeError:
        return None


def check_run_cycles(cycles: Any) -> int:
    """`cycles` (asked for by the caller) is a count one run may hold."""
    n = _whole(cycles)
    if n is None or not 1 <= n <= MAX_RUN_CYCLES:
        raise RunLimitError(
            "cycles",
            f"must be a whole number in 1..{MAX_RUN_CYCLES} (the limit of one run), got {cycles!r}",
        )
    return n


def check_seed(seed: Any) -> int:
    n = _whole(seed)
    if n is None or not 0 <= n <= MAX_SEED:
        raise RunLimitError("seed", f"must be a whole number in 0..{MAX_SEED}, got {seed!r}")
    return n
