"""The bridge as convex polytopes (V-representation, eq. 13) built from a few
structural parameters, in the world (bridge) frame.

World frame: x along the bridge (the platform's direction of travel), y across
it (positive toward the outside of the deck edge the robot reaches over), z up.
The robot base sits at the world origin when the platform is on its nominal
path. Every parametric member is a prism: a convex cross-section in (y, z)
extruded along x over `length`, so the distance problem reduces to 2-D in the
cross-section (the paper's conclusion); `BridgeMember.section` keeps that
polygon for the fast 2-D distance path of planner/safety/collision.py.

Three ways to describe a bridge in the scenario's `[bridge]` table:

* `type = "slab-on-girder"` (Bridge-I): a deck slab, a parapet at its edge and
  `[[bridge.girders]]` (rectangular girders hanging under the deck);
* `type = "box-girder"` (Bridge-II): a deck slab over a trapezoidal box girder
  with a tapered cantilever wing reaching out to the deck edge, and a parapet;
* `[[bridge.members]]` (with either type, or alone with `type = "members"`):
  extra solids, each `name` plus either `section = [[y, z], ...]` (a convex
  polygon, extruded over `length` or `x_min`..`x_max`) or
  `vertices = [[x, y, z], ...]` (a convex polytope given by its vertices).

Bad values raise ScenarioError naming the key: a missing or non-numeric value,
a negative or zero dimension, a non-convex or degenerate (flat, collinear)
member, a repeated member name.

ASSUMPTION (paper silent on B1–B4 and Bridge-II): the member dimensions are the
scenario's `[bridge]` table; see planner/world/scenarios/*.toml for the values and
what each one stands for.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

from planner.errors import ScenarioError
from planner.world.toml_values import toml_number

FloatArray = NDArray[np.float64]

# Relative tolerance (to the member's size) for "this vertex is not extreme" and flatness.
_CONVEX_TOL = 1e-9


@dataclass(frozen=True, eq=False)
class BridgeMember:
    name: str
    vertices: FloatArray
    """(m, 3) world-frame vertices (m)."""
    section: FloatArray | None = None
    """(k, 2) counter-clockwise convex cross-section in (y, z) when the member is a prism along x
    over [x_min, x_max]; None for a general polytope."""
    x_min: float = -math.inf
    x_max: float = math.inf


def _ccw_convex_section(name: str, key: str, section: FloatArray) -> FloatArray:
    """Validate a (k, 2) polygon: finite, ≥ 3 vertices, non-degenerate, convex; return it CCW."""
    if section.ndim != 2 or section.shape[1] != 2 or section.shape[0] < 3:
        raise ScenarioError(key, f"member '{name}': a section needs ≥ 3 [y, z] points")
    if not np.all(np.isfinite(section)):
        raise ScenarioError(key, f"member '{name}': section values must be finite")
    scale = float(np.max(np.ptp(section, axis=0)))
    try:
        hull = ConvexHull(section)
    except QhullError as exc:
        raise ScenarioError(
            key, f"member '{name}': degenerate section (its points are collinear or coincide)"
        ) from exc
    if hull.volume <= (_CONVEX_TOL * max(scale, 1.0)) ** 2:
        raise ScenarioError(key, f"member '{name}': degenerate section (zero area)")
    if len(hull.vertices) != section.shape[0]:
        inner = sorted(set(range(section.shape[0])) - {int(i) for i in hull.vertices})
        raise ScenarioError(
            key,
            f"member '{name}': section is not convex (point(s) {inner} lie inside or on the hull)",
        )
    return np.asarray(section[hull.vertices], dtype=float)  # qhull 2-D order: counter-clockwise


def prism(
    name: str,
    section_yz: list[tuple[float, float]] | FloatArray,
    length: float | None = None,
    *,
    x_min: float | None = None,
    x_max: float | None = None,
    key: str = "bridge",
) -> BridgeMember:
    """A member with a convex cross-section (y, z) extruded over x ∈ [−length/2, length/2]
    (or [x_min, x_max])."""
    sec = _ccw_convex_section(name, key, np.asarray(section_yz, dtype=float))
    if x_min is None or x_max is None:
        if length is None or not length > 0:
            raise ScenarioError(f"{key}.length", f"member '{name}': needs a length > 0")
        x_min, x_max = -0.5 * length, 0.5 * length
    if not (math.isfinite(x_min) and math.isfinite(x_max) and x_max > x_min):
        raise ScenarioError(f"{key}.x_max", f"member '{name}': needs x_min < x_max")
    verts = [(x, y, z) for x in (x_min, x_max) for (y, z) in sec]
    return BridgeMember(name, np.array(verts, dtype=float), sec, float(x_min), float(x_max))


def box_yz(name: str, y0: float, y1: float, z0: float, z1: float, length: float) -> BridgeMember:
    return prism(name, [(y0, z0), (y1, z0), (y1, z1), (y0, z1)], length)


def polytope_member(name: str, vertices: FloatArray, key: str) -> BridgeMember:
    """A general convex member from its vertices (validated: solid and convex)."""
    V = np.asarray(vertices, dtype=float)
    if V.ndim != 2 or V.shape[1] != 3 or V.shape[0] < 4:
        raise ScenarioError(key, f"member '{name}': needs ≥ 4 [x, y, z] vertices")
    if not np.all(np.isfinite(V)):
        raise ScenarioError(key, f"member '{name}': vertices must be finite")
    centred = V - V.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    if sv.size < 3 or sv[2] <= _CONVEX_TOL * max(float(sv[0]), 1.0):
        raise ScenarioError(
            key, f"member '{name}': degenerate polytope (its vertices are coplanar: no volume)"
        )
    try:
        hull = ConvexHull(V)
    except QhullError as exc:  # pragma: no cover - the SVD test catches the flat cases
        raise ScenarioError(key, f"member '{name}': degenerate polytope ({exc})") from exc
    if len(hull.vertices) != V.shape[0]:
        inner = sorted(set(range(V.shape[0])) - {int(i) for i in hull.vertices})
        raise ScenarioError(
            key,
            f"member '{name}': not a convex polytope's vertex list (vertex/vertices {inner}"
            " lie inside or on the hull)",
        )
    return BridgeMember(name, V)


# ---------------------------------------------------------------------- value helpers


def _num(
    params: Mapping[str, Any], key: str, positive: bool = False, where: str = "bridge"
) -> float:
    return toml_number(params, key, f"{where}.{key}", positive, " (m)")


def _opt(params: Mapping[str, Any], key: str, default: float, positive: bool = False) -> float:
    return _num(params, key, positive) if key in params else default


def _nonneg(params: Mapping[str, Any], key: str, default: float) -> float:
    value = _opt(params, key, default)
    if value < 0:
        raise ScenarioError(f"bridge.{key}", f"must be ≥ 0 (m), got {value}")
    return value


def _parapet(
    params: Mapping[str, Any], edge: float, top: float, length: float
) -> list[BridgeMember]:
    if "parapet_height" not in params or _num(params, "parapet_height") == 0.0:
        return []
    ph = _num(params, "parapet_height", positive=True)
    pw = _num(params, "parapet_width", positive=True)
    return [box_yz("parapet", edge - pw, edge, top, top + ph, length)]


# ---------------------------------------------------------------------- cross-sections


def _slab_on_girder(params: Mapping[str, Any], length: float) -> list[BridgeMember]:
    """Deck slab, parapet, rectangular girders.

    Keys (m): `deck_edge_y` (B1, deck edge from the robot's turret axis), `deck_top_z`,
    `deck_thickness` (B2), `deck_width` (default 12), `parapet_height`, `parapet_width`, and
    `[[bridge.girders]]` with `name`, `y_min`, `y_max`, `depth` (B3: depth below the soffit;
    B4: the clear spacing between them follows from their y).
    """
    edge = _num(params, "deck_edge_y")
    top = _num(params, "deck_top_z")
    thick = _num(params, "deck_thickness", positive=True)
    soffit = top - thick
    width = _opt(params, "deck_width", 12.0, positive=True)
    members = [box_yz("deck", edge - width, edge, soffit, top, length)]
    members += _parapet(params, edge, top, length)
    girders = params.get("girders", [])
    if not isinstance(girders, list):
        raise ScenarioError("bridge.girders", "must be an array of tables")
    for i, g in enumerate(girders):
        where = f"bridge.girders[{i}]"
        if not isinstance(g, Mapping):
            raise ScenarioError(where, "must be a table with y_min, y_max, depth")
        y0 = _num(g, "y_min", where=where)
        y1 = _num(g, "y_max", where=where)
        depth = _num(g, "depth", positive=True, where=where)
        if y1 <= y0:
            raise ScenarioError(f"{where}.y_max", f"must exceed y_min ({y0}), got {y1}")
        name = str(g.get("name", f"girder{i + 1}"))
        members.append(box_yz(name, y0, y1, soffit - depth, soffit, length))
    return members


def _box_girder(params: Mapping[str, Any], length: float) -> list[BridgeMember]:
    """Deck slab over a trapezoidal box girder, a tapered cantilever wing, a parapet.

    Keys (m): `deck_edge_y` (edge of the cantilever wing), `deck_top_z`, `deck_width`,
    `cantilever_length` (wing, from the edge to the outer web's top), `cantilever_root_thickness`,
    `cantilever_tip_thickness` (≤ root), `box_top_width` (between the outer faces of the webs at
    the soffit), `box_depth` (soffit of the wing root to the bottom slab's underside),
    `web_run` (horizontal inset of each inclined web from top to bottom, ≥ 0),
    `parapet_height`, `parapet_width`.
    """
    edge = _num(params, "deck_edge_y")
    top = _num(params, "deck_top_z")
    width = _opt(params, "deck_width", 12.0, positive=True)
    cl = _num(params, "cantilever_length", positive=True)
    t_root = _num(params, "cantilever_root_thickness", positive=True)
    t_tip = _num(params, "cantilever_tip_thickness", positive=True)
    if t_tip > t_root:
        raise ScenarioError(
            "bridge.cantilever_tip_thickness",
            f"must not exceed cantilever_root_thickness ({t_root}), got {t_tip}",
        )
    box_w = _num(params, "box_top_width", positive=True)
    depth = _num(params, "box_depth", positive=True)
    run = _nonneg(params, "web_run", 0.0)
    if 2.0 * run >= box_w:
        raise ScenarioError("bridge.web_run", f"2·web_run must be < box_top_width ({box_w})")
    root_y = edge - cl
    if width <= cl + box_w:
        raise ScenarioError("bridge.deck_width", "must exceed cantilever_length + box_top_width")
    soffit = top - t_root
    members = [
        # wing: tapered from the root (at the outer web) to the tip (deck edge)
        prism(
            "cantilever",
            [(root_y, top - t_root), (edge, top - t_tip), (edge, top), (root_y, top)],
            length,
        ),
        box_yz("deck", edge - width, root_y, soffit, top, length),
        prism(
            "box_girder",
            [
                (root_y - box_w, soffit),
                (root_y, soffit),
                (root_y - run, soffit - depth),
                (root_y - box_w + run, soffit - depth),
            ],
            length,
        ),
    ]
    members += _parapet(params, edge, top, length)
    return members


_TYPES: dict[str, Callable[[Mapping[str, Any], float], list[BridgeMember]]] = {
    "slab-on-girder": _slab_on_girder,
    "box-girder": _box_girder,
    "members": lambda _p, _l: [],
}


def _explicit(params: Mapping[str, Any], length: float) -> list[BridgeMember]:
    raw = params.get("members", [])
    if not isinstance(raw, list):
        raise ScenarioError("bridge.members", "must be an array of tables")
    out = []
    for i, m in enumerate(raw):
        key = f"bridge.members[{i}]"
        if not isinstance(m, Mapping):
            raise ScenarioError(key, "must be a table with name and section or vertices")
        name = m.get("name")
        if not isinstance(name, str) or not name:
            raise ScenarioError(f"{key}.name", "must be a non-empty string")
        has_s, has_v = "section" in m, "vertices" in m
        if has_s == has_v:
            raise ScenarioError(key, f"member '{name}': give exactly one of section or vertices")
        try:
            data = np.array(m["section" if has_s else "vertices"], dtype=float)
        except (TypeError, ValueError) as exc:
            raise ScenarioError(
                f"{key}.{'section' if has_s else 'vertices'}", "must be lists of numbers"
            ) from exc
        if has_s:
            if "x_min" in m or "x_max" in m:
                x0 = _num(m, "x_min", where=key)
                x1 = _num(m, "x_max", where=key)
                out.append(prism(name, data, x_min=x0, x_max=x1, key=f"{key}.section"))
            else:
                out.append(prism(name, data, length, key=f"{key}.section"))
        else:
            out.append(polytope_member(name, data, f"{key}.vertices"))
    return out


def build_bridge(params: Mapping[str, Any]) -> list[BridgeMember]:
    """The bridge members of a scenario's `[bridge]` table (see the module docstring)."""
    kind = params.get("type", "slab-on-girder")
    if kind not in _TYPES:
        raise ScenarioError("bridge.type", f"must be one of {', '.join(_TYPES)}, got {kind!r}")
    length = _num(params, "length", positive=True)
    members = _TYPES[str(kind)](params, length) + _explicit(params, length)
    if not members:
        raise ScenarioError("bridge", "describes no members")
    seen: set[str] = set()
    for m in members:
        if m.name in seen:
            raise ScenarioError("bridge", f"member name '{m.name}' is used twice")
        seen.add(m.name)
    return members
