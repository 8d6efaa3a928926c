"""The SI unit of each column of the cycles table, written as Arrow field metadata
(``{"unit": "J"}``) so Parquet files and datasets carry them. A per-joint column's unit follows
its joint's type in the URDF (rad for a revolute joint, m for a prismatic one)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

UNIT_KEY: Final = b"unit"

_FIXED: Final[dict[str, str]] = {
    "t": "s",
    "x": "m",
    "x_ref": "m",
    "xdot_ref": "m/s",
    "xdot_task": "m/s",
    "distances": "m",
    "b": "m/s",
    "solve_time": "s",
    "ke_command": "J",
    "kinetic_energy": "J",
    "min_clearance": "m",
    "clearance": "m",
    "tracking_error": "m",
}
_JOINT_POSITION: Final = ("q",)
_JOINT_RATE: Final = ("dq", "dq_cmd", "lower", "upper", "plan_velocity")


def _family(name: str) -> tuple[str, int | None]:
    stem, _, i = name.rpartition("_")
    return (stem, int(i)) if stem and i.isdigit() else (name, None)


def column_unit(name: str, joint_types: Sequence[str]) -> str | None:
    """The unit of column ``name`` (None: a count, a name, a ratio or mixed units)."""
    stem, i = _family(name)
    if i is not None and (stem in _JOINT_POSITION or stem in _JOINT_RATE):
        if i >= len(joint_types):
            return None
        linear = joint_types[i] == "prismatic"
        base = "m" if linear else "rad"
        return base if stem in _JOINT_POSITION else f"{base}/s"
    if stem == "base_pose" and i is not None:
        return "m" if i < 3 else "1"  # xyz, then a unit quaternion xyzw
    return _FIXED.get(stem if i is not None else name)
