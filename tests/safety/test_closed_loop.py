"""Closed-loop safety of ke-alm with collision rows, on both scenarios, with and without platform
drift — a reduced but real version of the headline experiment (full length runs, fewer seeds and
drift levels). The full set (≥ 20 seeds × drift {0, 0.1, 0.2, 0.3} m × both scenarios, rows on
and off) is `python -m tests.safety.safety_cases`; its figures are in the issue's closing note.
"""

from __future__ import annotations

import pytest

from tests.safety.safety_cases import CaseResult, run_case

CASES = [("bridge-i", 0.0, 0), ("bridge-i", 0.3, 1), ("bridge-ii", 0.0, 0), ("bridge-ii", 0.3, 1)]
_cache: dict[tuple[str, float, int, bool], CaseResult] = {}


def _case(name: str, drift: float, seed: int, rows: bool) -> CaseResult:
    key = (name, drift, seed, rows)
    if key not in _cache:
        _cache[key] = run_case(name, drift, seed, rows)
    return _cache[key]


@pytest.mark.slow
@pytest.mark.parametrize(("name", "drift", "seed"), CASES)
def test_with_rows_no_collision_no_clearance_below_the_floor_no_limit_violation(
    name: str, drift: float, seed: int
) -> None:
    r = _case(name, drift, seed, True)
    print(r)  # shown with -s / on failure: relaxed cycles and tracking error are reported
    assert r.collision_cycles == 0
    assert r.below_floor_cycles == 0, r.worst_pair
    assert r.velocity_violations == 0
    assert r.acceleration_violations == 0
    assert r.unflagged_acceleration_violations == 0
    assert r.infeasible_cycles == 0
    # Position: joint 5 can pass its -pi limit by < 1e-6 rad for a few cycles (the servo's lag
    # behind the braking bound, with and without rows — planner/bounds.py, not the collision
    # rows); counted in r.position_violations, bounded here.
    assert r.position_overshoot_max <= 1e-5


@pytest.mark.slow
def test_without_rows_the_same_cases_collide() -> None:
    hits = [c for c in CASES if _case(*c, False).collision_cycles > 0]
    assert hits, "no case collides without rows: the scenarios would not test the rows"
    for c in CASES:
        assert _case(*c, False).rows is False


@pytest.mark.slow
def test_where_clearance_needs_more_than_the_acceleration_limit_it_is_broken_flagged() -> None:
    # Bridge-II, 0.3 m drift, seed 13: the platform carries the box girder toward the boom faster
    # than the literal 0.25 deg/s² limit lets the arm get away (the full sweep, tests/safety/
    # SWEEP.md, has 8 such runs of 160). The documented priority: clearance first, then the
    # acceleration limit, and every cycle that gives up the limit is flagged `relaxed`.
    r = _case("bridge-ii", 0.3, 13, True)
    print(
        f"acceleration violations {r.acceleration_violations} (unflagged"
        f" {r.unflagged_acceleration_violations}), band-dropping cycles"
        f" {r.acceleration_dropped_cycles}, relaxed {r.relaxed_cycles} of {r.cycles}"
    )
    assert r.collision_cycles == 0
    assert r.below_floor_cycles == 0, r.worst_pair
    assert r.velocity_violations == 0
    assert r.infeasible_cycles == 0
    assert r.unflagged_acceleration_violations == 0
    assert r.acceleration_violations <= r.acceleration_dropped_cycles
