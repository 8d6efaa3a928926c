"""Closed-loop safety of ke-alm with collision rows, on both scenarios, with and without platform
drift — a reduced but real version of the headline experiment (full length runs, fewer seeds and
drift levels). The full set (≥ 20 seeds × drift {0, 0.1, 0.2, 0.3} m × both scenarios, rows on
and off) is `python -m tests.safety.safety_cases`; its figures are in the issue's closing note.
"""

from __future__ import annotations

import dataclasses

import pytest

from planner.world.scenario import Scenario, load_scenario
from tests.safety.safety_cases import CaseResult, run_case

CASES = [("bridge-i", 0.0, 0), ("bridge-i", 0.3, 1), ("bridge-ii", 0.0, 0), ("bridge-ii", 0.3, 1)]
_cache: dict[tuple[str, float, int, bool, str], CaseResult] = {}


def _variant(name: str, variant: str) -> Scenario:
    """The built-in scenario; "unbounded": without its drift acceleration bound; "one-witness":
    also without the rows per feature (one row per capsule/member pair, the classic damper)."""
    sc = load_scenario(name)
    if variant in ("unbounded", "one-witness"):
        sc = dataclasses.replace(sc, drift=dataclasses.replace(sc.drift, accel_max_mps2=None))
    if variant == "one-witness":
        raw = dict(sc.raw)
        raw["safety"] = {**raw["safety"], "feature_rows": False}
        sc = dataclasses.replace(sc, raw=raw)
    return sc


def _case(name: str, drift: float, seed: int, rows: bool, variant: str = "") -> CaseResult:
    key = (name, drift, seed, rows, variant)
    if key not in _cache:
        _cache[key] = run_case(_variant(name, variant), drift, seed, rows)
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
    # behind the braking bound, with and without rows — planner/robot/velocity_bounds.py, not the
    # collision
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
    # Bridge-II, 0.3 m drift, seed 13, the drift's acceleration bound removed: the platform
    # carries the box girder toward the boom faster (up to 15 mm/s²) than the literal 0.25 deg/s²
    # limit lets the arm get away (tests/safety/SWEEP.md has 4 such runs of 160). The documented
    # priority: clearance first, then the acceleration limit, and every cycle that gives up the
    # limit is flagged `relaxed`.
    r = _case("bridge-ii", 0.3, 13, True, "unbounded")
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
    assert r.acceleration_violations > 0  # the case does test the fallback


@pytest.mark.slow
def test_rows_per_feature_see_the_nearest_point_jump_along_the_boom() -> None:
    # Bridge-II, 0.2 m drift, seed 4, drift unbounded: the boom rides at d_s under the cantilever
    # with its end nearest; then the cantilever's edge becomes the nearest point of the boom's
    # middle, approaching at 25 mm/s. With one row per pair that row appears only at the jump and
    # asks for 400 times the acceleration band; with rows per feature it was braked in time.
    one = _case("bridge-ii", 0.2, 4, True, "one-witness")
    per_feature = _case("bridge-ii", 0.2, 4, True, "unbounded")
    print(
        f"acceleration violations: one row per pair {one.acceleration_violations}, "
        f"rows per feature {per_feature.acceleration_violations}"
    )
    assert one.acceleration_violations > 0
    assert per_feature.acceleration_violations == 0
    assert per_feature.collision_cycles == 0 and per_feature.below_floor_cycles == 0
