"""A polytope's hull and feature arrays (planner/geometry/polytope.py) are built with its own
cross product and successor helpers (`_cross`, `_next`), cheaper than numpy's on a few facets:
every array is bit for bit what np.cross and np.roll give, for boxes, random hulls (with and
without coplanar facets), flat polygons, segments, points and every scenario's obstacles."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from planner.geometry import polytope
from planner.geometry.polytope import ConvexPolytope
from planner.world.scenario import load_scenario


def _numpy_next(a: np.ndarray, axis: int = 0) -> np.ndarray:
    return np.roll(a, -1, axis=axis)


def _vertex_sets() -> list[np.ndarray]:
    rng = np.random.default_rng(8)
    sets = []
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    for _ in range(20):  # boxes of any size, turned and moved: coplanar facet pairs
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        sets.append((corners * rng.uniform(0.01, 30, 3)) @ q.T + rng.normal(scale=50, size=3))
    for m in (4, 5, 9, 30):  # random hulls: triangles, each its own facet
        sets += [rng.normal(size=(m, 3)) * rng.uniform(0.1, 5) for _ in range(5)]
    for m in (3, 4, 7):  # flat polygons in turned planes
        for _ in range(4):
            flat = np.column_stack([rng.normal(size=(m, 2)), np.zeros(m)])
            q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
            sets.append(flat @ q.T + rng.normal(size=3))
    sets.append(np.array([[0.0, 0, 0], [1, 2, 3], [2, 4, 6]]))  # a segment
    sets.append(np.array([[1.0, 2, 3]] * 3))  # a point
    return sets


def _scenario_obstacles() -> list[np.ndarray]:
    root = Path(__file__).resolve().parents[2]
    out = []
    for name in ("bridge-i", "bridge-ii"):
        out += [np.asarray(m.vertices) for m in load_scenario(name).bridge]
    out += [
        np.asarray(m.vertices)
        for f in sorted((root / "tests" / "scenarios").glob("*.toml"))
        for m in load_scenario(f).bridge
    ]
    return out


@pytest.mark.parametrize("case", range(len(_vertex_sets()) + 1))
def test_the_features_are_numpys_bit_for_bit(case: int, monkeypatch: pytest.MonkeyPatch) -> None:
    sets = _vertex_sets() if case < len(_vertex_sets()) else _scenario_obstacles()
    chosen = [sets[case]] if case < len(sets) else sets
    assert chosen
    for V in chosen:
        got = ConvexPolytope("p", V)
        with monkeypatch.context() as m:
            m.setattr(polytope, "_cross", np.cross)
            m.setattr(polytope, "_next", _numpy_next)
            want = ConvexPolytope("p", V)
        assert got.affine_dim == want.affine_dim
        assert got.extreme_vertices.tobytes() == want.extreme_vertices.tobytes()
        for name in polytope.PolytopeFeatures.__dataclass_fields__:
            a, b = getattr(got.features, name), getattr(want.features, name)
            assert a.shape == b.shape and a.dtype == b.dtype, name
            assert a.tobytes() == b.tobytes(), name
