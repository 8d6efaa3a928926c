"""The merged facets of a hull (planner/geometry/polytope.py `_merged_facets`, vectorised over
the facets of one vertex count) are the per-facet computation's, float for float: each facet's
vertices in ascending order, sorted counter-clockwise by their angle in the facet's plane basis,
and `_polygon_halfplanes` of that polygon. Random boxes (turned and not), prisms and hulls of
lattice points (many coplanar, collinear vertices on facet edges)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from planner.geometry.polytope import (
    _MERGE_TOL,
    _merged_facets,
    _plane_basis,
    _polygon_halfplanes,
)

BOX = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)


def _points(rng: np.random.Generator, kind: int) -> np.ndarray:
    if kind == 0:
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        return (BOX - 0.5) * rng.uniform(0.1, 5, 3) @ q.T + rng.normal(size=3) * 10
    if kind == 1:
        return BOX * rng.uniform(0.1, 30, 3) + rng.normal(size=3)
    if kind == 2:
        m = int(rng.integers(3, 9))
        a = np.sort(rng.uniform(0, 2 * np.pi, m))
        base = np.column_stack([np.cos(a), np.sin(a), np.zeros(m)])
        return np.concatenate([base, base + np.array([0.0, 0.0, rng.uniform(0.1, 3)])])
    return np.round(rng.normal(size=(int(rng.integers(6, 20)), 3)) * 2) / 2


def _groups(V: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The hull's triangles, their coplanar groups and each group's first plane, as
    `_build_features` finds them."""
    hull = ConvexHull(V)
    eqs = hull.equations
    scale = float(np.max(np.linalg.norm(V - V.mean(axis=0), axis=1)))
    close = (np.abs(eqs[:, None, :3] - eqs[None, :, :3]).max(axis=-1) < _MERGE_TOL) & (
        np.abs(eqs[:, None, 3] - eqs[None, :, 3]) < _MERGE_TOL * scale
    )
    label = np.full(len(eqs), -1)
    ng = 0
    for i in range(len(eqs)):
        if label[i] < 0:
            label[close[i] & (label < 0)] = ng
            ng += 1
    first = [int(np.flatnonzero(label == k)[0]) for k in range(ng)]
    return hull.simplices, label, eqs[first, :3]


@pytest.mark.parametrize("kind", range(4))
def test_the_vectorised_facets_are_the_per_facet_ones(kind: int) -> None:
    rng = np.random.default_rng(kind)
    merged = 0
    for _ in range(60):
        V = _points(rng, kind)
        simp, label, normals = _groups(V)
        if label.max() + 1 == len(label):
            continue  # no coplanar triangles: not the merged path
        merged += 1
        got, pairs = _merged_facets(V, simp, label, normals)
        want_pairs = []
        for k, nrm in enumerate(normals):
            idx = np.unique(simp[label == k])
            u, w = _plane_basis(nrm)
            q = V[idx] - V[idx].mean(axis=0)
            idx = idx[np.argsort(np.arctan2(q @ w, q @ u))]
            m, c = _polygon_halfplanes(V[idx], nrm)
            assert got[k][0].tobytes() == m.tobytes() and got[k][0].shape == m.shape
            assert got[k][1].tobytes() == c.tobytes()
            want_pairs += [(int(a), int(b)) for a, b in zip(idx, np.roll(idx, -1), strict=True)]
        assert sorted(map(tuple, pairs.tolist())) == sorted(want_pairs)
    assert merged >= 20
