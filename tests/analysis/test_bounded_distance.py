"""The bounded segment–polytope distance (birm_logs/analysis/bounded_distance.py) is
`clearance_kernel.segment_distance`, which computes every candidate, bit for bit: on random
segments against random hulls, boxes (axis-aligned and turned), flat polygons, segments and
points, with the segments placed where candidates tie or nearly tie (parallel to a facet, along
an edge, ends on a plane, through a vertex, inside), and with the slack the clearance uses and
none. Every candidate the bounds may skip is a distance that a bound wrongly computed would
change: wrong facets given to the bounds are caught (the planted case below)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from birm_logs.analysis.bounded_distance import bounded_segment_distance, feature_facets
from birm_logs.analysis.clearance import PRUNE_SLACK
from birm_logs.analysis.clearance_kernel import segment_distance
from planner.geometry.polytope import ConvexPolytope, PolytopeFeatures, PolytopeSet


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _polytopes(rng: np.random.Generator) -> list[ConvexPolytope]:
    box = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    shapes = [
        ConvexPolytope("box", box * [0.6, 0.4, 0.3] + [0.1, -0.2, 0.0]),
        ConvexPolytope("turned box", (box - 0.5) @ _rotation(rng).T * [0.5, 0.3, 0.7]),
        ConvexPolytope("hull", rng.normal(size=(12, 3)) * 0.4),
        ConvexPolytope("tetra", rng.normal(size=(4, 3)) * 0.5),
        ConvexPolytope("wedge", rng.normal(size=(6, 3)) * [0.5, 0.5, 0.1]),
        ConvexPolytope("polygon", np.column_stack([rng.normal(size=(5, 2)), np.zeros(5)]) * 0.4),
        ConvexPolytope("triangle", rng.normal(size=(3, 3)) * 0.5),
        ConvexPolytope("segment", rng.normal(size=(2, 3)) * 0.5),
        ConvexPolytope("point", rng.normal(size=(1, 3)) * 0.3),
        ConvexPolytope("far box", box * 30.0 + [-15.0, -9.9, -0.9]),
    ]
    return shapes


def _segments(rng: np.random.Generator, poly: ConvexPolytope, n: int) -> np.ndarray:
    """(n, 2, 3) segments about the polytope: random ones, and ones placed on its features
    (an end on a facet or an edge or a vertex, parallel to a facet at a small offset, along an
    edge, through the inside), where candidates of equal value meet."""
    V = poly.extreme_vertices
    c = V.mean(axis=0)
    size = max(float(np.abs(V - c).max()), 0.1)
    out = np.empty((n, 2, 3))
    f = poly.features
    for i in range(n):
        kind = i % 6
        if kind == 0:
            a, b = c + rng.normal(size=(2, 3)) * 2 * size
        elif kind == 1:  # from a vertex or near one
            v = V[rng.integers(len(V))]
            a = v + rng.normal(size=3) * size * rng.choice([0.0, 1e-9, 1e-3, 0.3])
            b = a + rng.normal(size=3) * size
        elif kind == 2:  # along an edge, pushed off it a little
            e = rng.integers(f.edge_a.shape[1])
            a0, d = f.edge_a[0, e], f.edge_d[0, e]
            off = rng.normal(size=3) * size * rng.choice([0.0, 1e-12, 1e-6, 0.05])
            a = a0 + rng.uniform(-0.5, 0.5) * d + off
            b = a0 + rng.uniform(0.5, 1.5) * d + off
        elif kind == 3 and f.normals.shape[1] > 0:  # parallel to a facet, at a small height
            k = rng.integers(f.normals.shape[1])
            nrm = f.normals[0, k]
            h = rng.choice([0.0, 1e-10, 1e-4, 0.02, -0.01])
            v = V[rng.integers(len(V))]
            t = np.cross(nrm, rng.normal(size=3))
            a = v + (h - (nrm @ v - f.offsets[0, k])) * nrm + rng.normal(size=3) * 0.1 * size
            a = a - (nrm @ a - f.offsets[0, k] - h) * nrm
            b = a + t * size
        elif kind == 4:  # through the inside or into it
            a = c + rng.normal(size=3) * 0.2 * size
            b = a + rng.normal(size=3) * rng.choice([0.01, 1.0, 3.0]) * size
        else:  # a point, or a very short segment
            a = c + rng.normal(size=3) * size
            b = a + rng.normal(size=3) * rng.choice([0.0, 1e-13, 1e-7])
        out[i] = a, b
    return out


def _kernel_arrays(f: PolytopeFeatures) -> tuple[np.ndarray, ...]:
    """The feature arrays the exact distance kernels take, in their argument order."""
    return tuple(
        np.ascontiguousarray(a)
        for a in (
            f.normals, f.offsets, f.hp_normals, f.hp_offsets, f.edge_a, f.edge_d, f.edge_inv,
            f.verts, f.solid.astype(np.bool_), f.flat.astype(np.bool_),
        )
    )  # fmt: skip


def _compare(
    polys: list[ConvexPolytope],
    segs: list[np.ndarray],
    slack: float,
    facets_of: Callable[..., tuple[np.ndarray, ...]] = feature_facets,
) -> int:
    """Both distances of every segment to its polytope; returns how many differed."""
    f = PolytopeSet(polys).features
    arrays = _kernel_arrays(f)
    facets = facets_of(arrays[0], arrays[1], arrays[4], arrays[5], arrays[7])
    F = arrays[0].shape[1]
    planes = np.empty((3, F + 1))
    r0, r1 = np.empty(F), np.empty(F)
    wrong = 0
    for p, ab in enumerate(segs):
        A = np.ascontiguousarray(ab[:, 0])
        B = np.ascontiguousarray(ab[:, 1])
        for i in range(len(A)):
            want = segment_distance(A, B, i, p, *arrays, r0, r1)
            got = bounded_segment_distance(A, B, i, p, *arrays, facets, slack, planes)
            wrong += np.float64(got).tobytes() != np.float64(want).tobytes()
    return wrong


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("slack", [PRUNE_SLACK, 0.0, np.inf])
def test_the_bounded_distance_is_the_brute_force_one_bit_for_bit(seed: int, slack: float) -> None:
    rng = np.random.default_rng(seed)
    polys = _polytopes(rng)
    segs = [_segments(rng, p, 240) for p in polys]
    assert _compare(polys, segs, slack) == 0


def test_the_edges_and_vertices_lie_on_their_facets() -> None:
    """A box's edge lies on two facets and its vertex on three; a polygon's on both its
    faces; a segment's and a point's on none that bounds (the dummy facet reads 0)."""
    rng = np.random.default_rng(2)
    polys = _polytopes(rng)
    f = PolytopeSet(polys).features
    edge_facets, vert_facets, reach, complete = feature_facets(
        f.normals, f.offsets, f.edge_a, f.edge_d, f.verts
    )
    F = f.normals.shape[1]
    for p, m in np.ndindex(vert_facets.shape[:2]):
        for k in vert_facets[p, m]:
            if k < F:
                assert abs(f.normals[p, k] @ f.verts[p, m] - f.offsets[p, k]) < 1e-9
    for p, poly in enumerate(polys):
        nf = poly.facet_normals.shape[0]
        for e in range(f.edge_a.shape[1]):
            for k in edge_facets[p, e]:
                if k < F:
                    for x in (f.edge_a[p, e], f.edge_a[p, e] + f.edge_d[p, e]):
                        assert abs(f.normals[p, k] @ x - f.offsets[p, k]) < 1e-9
        assert complete[p, 0] == (edge_facets[p] < F).all()
        if poly.is_solid:
            assert complete[p].all()
            assert (edge_facets[p, :, 0] != edge_facets[p, :, 1]).all()
        elif nf == 2:
            assert (edge_facets[p] < F).all()
        assert reach[p] == np.abs(f.verts[p]).max()


def test_a_normal_not_of_unit_length_turns_the_bounds_off() -> None:
    rng = np.random.default_rng(3)
    f = PolytopeSet(_polytopes(rng)[:2]).features
    normals = f.normals.copy()
    normals[1, 0] *= 1.0 + 1e-9
    _, _, reach, _ = feature_facets(normals, f.offsets, f.edge_a, f.edge_d, f.verts)
    assert np.isfinite(reach[0]) and reach[1] == np.inf


def test_a_wrong_bound_is_caught() -> None:
    """Planted: each edge and vertex given the facets of the next one (bounds that do not
    hold). The comparison sees the skipped candidates."""
    rng = np.random.default_rng(0)
    polys = _polytopes(rng)
    segs = [_segments(rng, p, 120) for p in polys]

    def shifted(*args: np.ndarray) -> tuple[np.ndarray, ...]:
        edge_facets, vert_facets, reach, complete = feature_facets(*args)
        return np.roll(edge_facets, 1, axis=1), np.roll(vert_facets, 1, axis=1), reach, complete

    assert _compare(polys, segs, PRUNE_SLACK, shifted) > 0
