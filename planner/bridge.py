"""The bridge as convex polytopes (V-representation, eq. 13) built from a few
structural parameters, in the world (bridge) frame.

World frame: x along the bridge (the platform's direction of travel), y across
it (positive toward the outside of the deck edge the robot reaches over), z up.
The robot base sits at the world origin when the platform is on its nominal
path. Every member is a prism extruded along x over `length`, so the distance
problem reduces to 2-D in the cross-section (the paper's conclusion).

ASSUMPTION (paper silent on B1–B4 and Bridge-II): the member dimensions are the
scenario's `[bridge]` table; see planner/scenarios/*.toml for the values and
what each one stands for.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.errors import ScenarioError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class BridgeMember:
    name: str
    vertices: FloatArray
    """(m, 3) world-frame vertices (m)."""


def prism(name: str, section_yz: list[tuple[float, float]], length: float) -> BridgeMember:
    """A member with a convex cross-section (y, z) extruded over x ∈ [−length/2, length/2]."""
    half = 0.5 * length
    verts = [(x, y, z) for x in (-half, half) for (y, z) in section_yz]
    return BridgeMember(name, np.array(verts, dtype=float))


def box_yz(name: str, y0: float, y1: float, z0: float, z1: float, length: float) -> BridgeMember:
    return prism(name, [(y0, z0), (y1, z0), (y1, z1), (y0, z1)], length)


def _num(params: Mapping[str, Any], key: str, positive: bool = False) -> float:
    if key not in params:
        raise ScenarioError(f"bridge.{key}", "is missing")
    value = params[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        raise ScenarioError(f"bridge.{key}", f"must be a number, got {value!r}")
    if positive and value <= 0:
        raise ScenarioError(f"bridge.{key}", f"must be > 0 (m), got {value}")
    return float(value)


def build_bridge(params: Mapping[str, Any]) -> list[BridgeMember]:
    """Members of a slab-on-girder bridge cross-section.

    Keys (metres): `length`; `deck_edge_y` (B1, deck edge from the robot axis);
    `deck_top_z`, `deck_thickness` (B2); `parapet_height`, `parapet_width`;
    and `[[bridge.girders]]` each with `y_min`, `y_max`, `depth` (B3: depth below
    the deck soffit; B4: their spacing is the difference of their y).
    """
    length = _num(params, "length", positive=True)
    edge = _num(params, "deck_edge_y")
    top = _num(params, "deck_top_z")
    thick = _num(params, "deck_thickness", positive=True)
    soffit = top - thick
    width = _num(params, "deck_width", positive=True) if "deck_width" in params else 12.0
    members = [box_yz("deck", edge - width, edge, soffit, top, length)]
    if params.get("parapet_height", 0.0):
        ph = _num(params, "parapet_height", positive=True)
        pw = _num(params, "parapet_width", positive=True)
        members.append(box_yz("parapet", edge - pw, edge, top, top + ph, length))
    girders = params.get("girders", [])
    if not isinstance(girders, list):
        raise ScenarioError("bridge.girders", "must be an array of tables")
    for i, g in enumerate(girders):
        if not isinstance(g, Mapping):
            raise ScenarioError(f"bridge.girders[{i}]", "must be a table with y_min, y_max, depth")
        y0 = _num(g, "y_min")
        y1 = _num(g, "y_max")
        depth = _num(g, "depth", positive=True)
        if y1 <= y0:
            raise ScenarioError(f"bridge.girders[{i}].y_max", f"must exceed y_min ({y0}), got {y1}")
        name = str(g.get("name", f"girder{i + 1}"))
        members.append(box_yz(name, y0, y1, soffit - depth, soffit, length))
    return members
