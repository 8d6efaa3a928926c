"""The lower bound a pair's exact clearance distance carries to later cycles
(birm_logs/analysis/carried_bound.py) holds: on random segments about random polytopes of every
kind (boxes, hulls, polygons, segments, points; inside and out), moved by one ulp up to half a
metre, turned about either end, the bound never says the segment is now farther than the
distance computed at its new place. Without its rounding margin, or with the displacement of
one end only, or half of it, the same check fails (the planted cases below). And the compiled
clearance column that prunes with it is the minimum over every pair bit for bit, on slow,
creeping, resting and jumping trajectories, penetrating and clear."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

import birm_logs.testing
from birm_logs.analysis.bounded_distance import bounded_segment_distance, feature_facets
from birm_logs.analysis.carried_bound import apart, carried_bound, carried_lower
from birm_logs.analysis.clearance import PRUNE_SLACK
from birm_logs.analysis.logged_model import LoggedModel
from planner.geometry.polytope import ConvexPolytope, PolytopeSet
from tests.analysis.test_bounded_distance import _kernel_arrays, _polytopes, _rotation, _segments
from tests.analysis.test_measured_kernel import (
    DEGENERATE,
    _bridge_model,
    _clearance,
    _with_obstacles,
)


def _moved(rng: np.random.Generator, a: np.ndarray, b: np.ndarray) -> list[np.ndarray]:
    """(2, 3) segments near a–b: every coordinate a few ulps off, shifted by 1e-15 … 0.5 m,
    turned about either end by 1e-12 … 0.3 rad (one end fixed, the other moved)."""
    out = []
    for ulps in (1, 3):
        steps = rng.integers(-ulps, ulps + 1, size=(2, 3))
        ab = np.array([a, b])
        for _ in range(ulps):
            ab = np.where(steps > 0, np.nextafter(ab, np.inf), ab)
            ab = np.where(steps < 0, np.nextafter(ab, -np.inf), ab)
            steps = steps - np.sign(steps)
        out.append(ab)
    for size in (1e-15, 1e-12, 1e-9, 1e-6, 1e-3, 0.05, 0.5):
        out.append(np.array([a, b]) + rng.normal(size=(2, 3)) * size)
    for angle in (1e-12, 1e-6, 1e-2, 0.3):
        turn = _small_turn(rng, angle)
        out.append(np.array([a, a + turn @ (b - a)]))
        out.append(np.array([b + turn @ (a - b), b]))
    return out


def _small_turn(rng: np.random.Generator, angle: float) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def _cases(seed: int) -> tuple[list[ConvexPolytope], list[tuple[int, np.ndarray, np.ndarray]]]:
    """(polytope, segment then, segment now) triples about every kind of polytope."""
    rng = np.random.default_rng(seed)
    polys = _polytopes(rng)
    polys.append(ConvexPolytope("tilted far box", (_polytopes(rng)[-1].extreme_vertices - 10.0)
                                @ _rotation(rng).T))  # fmt: skip
    cases = []
    for p, poly in enumerate(polys):
        for ab in _segments(rng, poly, 60):
            for now in _moved(rng, ab[0], ab[1]):
                cases.append((p, ab, now))
    return polys, cases


def _violations(
    seed: int, margin: bool = True, ends: str = "both", scale_of_move: float = 1.0
) -> tuple[int, int]:
    """How many cases the carried bound calls apart while the distance computed at the new
    place is not beyond the limit it was asked about (that distance itself: the tightest
    limit), and how many it calls apart at 1 mm less (what it is good for). Planted:
    ``margin`` False gives the bound the computed distance itself and no rounding; ``ends``
    "a" measures the move of the first end only; ``scale_of_move`` shrinks the move
    measured."""
    polys, cases = _cases(seed)
    f = PolytopeSet(polys).features
    arrays = _kernel_arrays(f)
    facets = feature_facets(arrays[0], arrays[1], arrays[4], arrays[5], arrays[7])
    planes = np.empty((3, arrays[0].shape[1] + 1))
    reach = np.abs(f.verts).reshape(len(polys), -1).max(axis=1)
    wrong = useful = 0
    for p, then, now in cases:
        A = np.ascontiguousarray(np.array([then[0], now[0]]))
        B = np.ascontiguousarray(np.array([then[1], now[1]]))
        d_then = bounded_segment_distance(A, B, 0, p, *arrays, facets, PRUNE_SLACK, planes)
        d_now = bounded_segment_distance(A, B, 1, p, *arrays, facets, PRUNE_SLACK, planes)
        scale_then = 1.0 + max(np.abs(then).max(), reach[p])
        scale_now = 1.0 + max(np.abs(now).max(), reach[p])
        u = then[1] - then[0]
        uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
        bound = carried_bound(d_then, uu, scale_then) if margin else d_then
        then_a = A[:1].copy()
        then_b = (B[:1] if ends == "both" else B[1:]).copy()
        if scale_of_move != 1.0:
            then_a = A[1:] + (then_a - A[1:]) * scale_of_move
            then_b = B[1:] + (then_b - B[1:]) * scale_of_move
        lower = carried_lower(A, B, 1, then_a, then_b, 0, bound)
        rounding = scale_now if margin else 0.0
        # d_now is not beyond d_now: any "apart" is wrong
        wrong += apart(lower, rounding, d_now)
        useful += apart(lower, rounding, d_now - 1e-3)
    return wrong, useful


@pytest.mark.parametrize("seed", [0, 1])
def test_the_carried_bound_never_passes_the_new_distance(seed: int) -> None:
    wrong, useful = _violations(seed)
    assert wrong == 0
    assert useful > 1000  # of 11220 cases, about half: clear, moved by < 1 mm


@pytest.mark.parametrize(
    ("planted", "kwargs"),
    [
        ("no rounding margin", {"margin": False}),
        ("one end's move only", {"ends": "a"}),
        ("half the move", {"scale_of_move": 0.5}),
    ],
)
def test_a_wrong_carried_bound_is_caught(planted: str, kwargs: dict[str, object]) -> None:
    wrong, _ = _violations(0, **kwargs)  # type: ignore[arg-type]
    assert wrong > 0, planted


def _trajectory_table(lm: LoggedModel, n: int, seed: int, step: float, spread: float) -> pa.Table:
    """Random walks of the joints (``step`` rad a cycle) and of the platform (``step`` m,
    started ``spread`` m about the origin), restarted every 200 cycles; each state held for a
    few cycles now and then (the segments at rest)."""
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(lm.limits.q_min), np.asarray(lm.limits.q_max)
    starts = np.arange(n) // 200
    q0 = lo + rng.uniform(0, 1, (starts[-1] + 1, lm.n)) * (hi - lo)
    p0 = rng.normal(0, spread, (starts[-1] + 1, 3))
    walk_q = rng.normal(0, step, (n, lm.n))
    walk_p = rng.normal(0, step, (n, 3))
    hold = rng.uniform(size=n) < 0.2
    walk_q[hold] = 0.0
    walk_p[hold] = 0.0
    q = np.empty((n, lm.n))
    pos = np.empty((n, 3))
    for s in range(starts[-1] + 1):
        rows = starts == s
        q[rows] = q0[s] + np.cumsum(walk_q[rows], axis=0)
        pos[rows] = p0[s] + np.cumsum(walk_p[rows], axis=0)
    quat = np.column_stack([np.zeros((n, 2)), np.sin(pos[:, :1]) * 0.05, np.ones(n)])
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    cols: dict[str, object] = {"t": np.arange(n) * lm.dt, "index": np.arange(n, dtype=np.uint64)}
    for i in range(lm.n):
        cols[f"q_{i}"] = q[:, i]
        cols[f"dq_{i}"] = np.zeros(n)
    for i in range(3):
        cols[f"x_ref_{i}"] = np.zeros(n)
    pose = np.column_stack([pos, quat])
    for i in range(7):
        cols[f"base_pose_{i}"] = pose[:, i]
    return pa.table(cols)


@pytest.mark.parametrize(
    "obstacles", [None, DEGENERATE, "synthetic"], ids=["boxes", "degenerate", "triangles"]
)
@pytest.mark.parametrize(
    "step", [1e-13, 1e-5, 3e-3, 0.3], ids=["creeping", "slow", "moving", "jumping"]
)
def test_the_pruned_minimum_stays_the_exhaustive_one_on_trajectories(
    obstacles: object, step: float
) -> None:
    lm = _bridge_model()
    if obstacles == "synthetic":
        lm = _with_obstacles(lm, birm_logs.testing.synthetic_run_info().obstacles)
    elif obstacles is not None:
        lm = _with_obstacles(lm, obstacles)  # type: ignore[arg-type]
    table = _trajectory_table(lm, 2000, seed=7, step=step, spread=0.4)
    every = _clearance(lm, table, np.inf)
    assert (every < 0).any() and (every > 0).any()  # penetrating and clear cycles both seen
    for slack in (PRUNE_SLACK, 0.0):
        np.testing.assert_array_equal(_clearance(lm, table, slack), every)
