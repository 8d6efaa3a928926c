"""A convex prism extruded along the bridge axis x: the shape of every parametric bridge member.

`PrismPolytope(name, section, x_min, x_max)`: `section` is a strictly convex polygon (k, 2) in the
(y, z) plane, stored counter-clockwise; the solid is section × [x_min, x_max] (metres), also kept as
the 3-D `polytope` for the general distance path. Construction raises GeometryError for a
non-finite, degenerate or non-convex section or an empty x-range. Distances to many prisms at once:
`planner.geometry.prism_distance.PrismSet`, over the packed `PrismTables` (also the compiled
collision kernel's input).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

from planner.geometry.polytope import ConvexPolytope, GeometryError

FloatArray = NDArray[np.float64]

__all__ = ["PrismPolytope", "PrismTables", "prism_tables"]


def _polygon2_ccw(poly: FloatArray, name: str) -> FloatArray:
    if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3 or not np.all(np.isfinite(poly)):
        raise GeometryError(
            name, f"cross-section must be a finite (k, 2) polygon, k ≥ 3, got {poly.shape}"
        )
    try:
        h = ConvexHull(poly)
    except QhullError as exc:
        raise GeometryError(name, f"degenerate cross-section: {exc}".splitlines()[0]) from exc
    if len(h.vertices) != poly.shape[0]:
        raise GeometryError(
            name, "cross-section is not strictly convex (a vertex inside or on an edge)"
        )
    return np.asarray(poly[h.vertices], dtype=float)  # qhull 2-D: counter-clockwise


@dataclass(frozen=True, eq=False)
class PrismPolytope:
    """A convex prism: polygon `section` (k, 2) in (y, z), extruded over x ∈ [x_min, x_max]."""

    name: str
    section: FloatArray
    x_min: float
    x_max: float
    polytope: ConvexPolytope = field(init=False, repr=False)

    def __post_init__(self) -> None:
        sec = _polygon2_ccw(np.asarray(self.section, dtype=float), self.name)
        if not (np.isfinite(self.x_min) and np.isfinite(self.x_max) and self.x_max > self.x_min):
            raise GeometryError(self.name, f"need x_min < x_max, got {self.x_min}, {self.x_max}")
        V = np.vstack(
            [np.column_stack([np.full(len(sec), x), sec]) for x in (self.x_min, self.x_max)]
        )
        object.__setattr__(self, "section", sec)
        object.__setattr__(self, "x_min", float(self.x_min))
        object.__setattr__(self, "x_max", float(self.x_max))
        object.__setattr__(self, "polytope", ConvexPolytope(self.name, V))


# A separation vector shorter than this (relative to the prism's size) gives no direction.
_NORMAL_TOL = 1e-12


class PrismTables(NamedTuple):
    """P prisms packed for the vectorised and compiled distance paths, padded to K vertices.

    A polygon with k < K vertices repeats its first vertex: the padding edges have zero length and
    edge 0's direction and normal, so they add only duplicates of existing candidates.
    """

    V: FloatArray
    """(P, K, 2) section vertices, counter-clockwise."""
    Eh: FloatArray
    """(P, K, 2) unit edge directions V_k → V_{k+1}."""
    L: FloatArray
    """(P, K) edge lengths."""
    N: FloatArray
    """(P, K, 2) outward unit edge normals."""
    c: FloatArray
    """(P, K) edge offsets: the section is {y : N_k · y ≤ c_k for all k}."""
    x0: FloatArray
    """(P,) x_min of each prism."""
    x1: FloatArray
    """(P,) x_max of each prism."""
    tiny: FloatArray
    """(P,) the shortest separation that still gives a normal (relative to the prism's size)."""
    cmin: FloatArray
    """(P, K, K) min over the polygon of N_k · y (the support of −N_k), for cap-edge directions."""
    scale: FloatArray
    """(P,) size, as the general path measures it (max vertex distance from the vertex mean)."""


def prism_tables(prisms: Sequence[PrismPolytope]) -> PrismTables:
    """Pack `prisms` (at least one) into PrismTables."""
    P = len(prisms)
    K = max(len(p.section) for p in prisms)
    V = np.zeros((P, K, 2))
    Eh = np.zeros((P, K, 2))
    L = np.zeros((P, K))
    for i, pr in enumerate(prisms):
        sec = pr.section  # counter-clockwise (validated by PrismPolytope)
        k = len(sec)
        d = np.roll(sec, -1, axis=0) - sec
        ln = np.linalg.norm(d, axis=1)
        V[i, :k] = sec
        V[i, k:] = sec[0]
        Eh[i, :k] = d / ln[:, None]
        Eh[i, k:] = Eh[i, 0]
        L[i, :k] = ln
    N = np.stack([Eh[..., 1], -Eh[..., 0]], axis=-1)  # outward for a ccw polygon
    c = np.einsum("pkj,pkj->pk", N, V)
    x0 = np.array([p.x_min for p in prisms])
    x1 = np.array([p.x_max for p in prisms])
    cen = V.mean(axis=1, keepdims=True)
    rr = np.einsum("pkj,pkj->pk", V - cen, V - cen).max(axis=1)
    scale = np.sqrt(rr + (0.5 * (x1 - x0)) ** 2)
    return PrismTables(
        V=V,
        Eh=Eh,
        L=L,
        N=N,
        c=c,
        x0=x0,
        x1=x1,
        tiny=_NORMAL_TOL * scale,
        cmin=np.einsum("pkj,pmj->pkm", N, V).min(axis=-1),
        scale=scale,
    )
