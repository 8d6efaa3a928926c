"""The claims of the paper's Sec. V and how each is judged from measured metrics.

The paper does not letter its claims; (a)-(e) follow the order of Sec. V.A-B (Fig. 7, then
Fig. 8), and (f) is the one claim of Sec. V the issue's five leave out (planning time). Every
verdict is computed from the `birm compare` metrics of closed-loop runs (plus each joint's
motion range read from the same logs), never from a planner's own claims.

A claim made of several checkable parts holds when every part holds, does not hold when none
does, and holds partly otherwise. Where the paper says "significantly", we ask for a factor of
2 in motion range; a comparison of energy, error or time counts only a difference of more than
10 % (our choices; the paper gives no number).

`metrics` below maps a planner name to its metrics: the `birm compare --json` keys, and
`q_range` (max − min of each joint's measured position over the run; rad, m for joint 3).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

OURS = "ke-alm"
"""The paper's method as published (PHR-ALM)."""
OURS_REFERENCE = "ke-qp"
"""The same QP solved by daqp: a verdict that differs between the two is a solver artefact."""
METHOD_1 = "wpinv"
METHOD_2 = "pnn"
PLANNERS = (OURS, OURS_REFERENCE, METHOD_1, METHOD_2)

HOLDS = "holds"
PARTLY = "partly"
FAILS = "does not hold"

SIGNIFICANT_RANGE_FACTOR = 2.0
"""Joints 3-5 'significantly' out-move joints 1-2: each by at least this factor."""
STILL_RANGE = 1e-6
"""A joint whose range (rad or m) is below this has not moved (solver noise)."""
MARGIN = 0.1
"""A quantity is 'below' (better than) another only by more than this share of it: closer
values are a tie (the paper's figures cannot show finer differences, and solver noise moves
∫K and sub-millimetre errors by a few per cent)."""
TRACKING_HELD_M = 1e-3
"""The equality J q̇ = ẋ counts as kept when the end effector stays this close to the path (m):
the planner's `relaxed` flag also marks cycles that only pinned a bound (joint 5 braking
onto its limit) while tracking exactly, so it is reported, not judged."""

Metrics = Mapping[str, Mapping[str, Any]]


Parts = tuple[tuple[str, bool], ...]
"""A claim's checkable parts: (what, whether it holds)."""


@dataclass(frozen=True)
class Verdict:
    status: str
    evidence: str
    """The numbers behind the status, short."""
    parts: Parts = ()

    @property
    def failed(self) -> list[str]:
        return [what for what, ok in self.parts if not ok]


@dataclass(frozen=True)
class Claim:
    key: str
    title: str
    where: str
    quote: str
    judge: Callable[[Metrics, str], Verdict]
    """(metrics by planner, name of the planner judged as 'ours') -> verdict."""


def combine(parts: Sequence[bool]) -> str:
    if all(parts):
        return HOLDS
    if not any(parts):
        return FAILS
    return PARTLY


def _judged(parts: Parts, evidence: str, status: str | None = None) -> Verdict:
    return Verdict(combine([ok for _, ok in parts]) if status is None else status, evidence, parts)


def below(a: float, b: float) -> bool:
    """a is below b by more than MARGIN of b."""
    return a < (1.0 - MARGIN) * b


def _num(x: float) -> str:
    return f"{x:.3f}" if abs(x) >= 0.01 or x == 0 else f"{x:.2e}"


def _mm(x: float | None) -> str:
    return "n/a" if x is None else f"{1e3 * x:.2f} mm"


def collisions_without_rows(m: Metrics, ours: str = OURS) -> Verdict:
    c = {p: int(m[p]["collision_cycles"]) for p in (ours, METHOD_1, METHOD_2)}
    parts: Parts = (
        ("ours collision-free", c[ours] == 0),
        ("M1 collides", c[METHOD_1] > 0),
        ("M2 collides", c[METHOD_2] > 0),
    )
    return _judged(
        parts,
        f"collision cycles: ours {c[ours]} (min clearance {_mm(m[ours]['min_clearance'])}), "
        f"M1 {c[METHOD_1]} (min {_mm(m[METHOD_1]['min_clearance'])}), "
        f"M2 {c[METHOD_2]} (min {_mm(m[METHOD_2]['min_clearance'])})",
    )


def _pos_vel(m: Mapping[str, Any]) -> int:
    return int(m["position_violations"]) + int(m["velocity_violations"])


def _accel_joints(m: Mapping[str, Any]) -> str:
    # the paper's joints 1..5 are the keys' 0..4
    hit = [f"j{j} {m[f'acceleration_violations_{j - 1}']}" for j in range(1, 6)]
    hit = [h for h in hit if not h.endswith(" 0")]
    return ", ".join(hit) if hit else "none"


def limits_and_joint2(m: Metrics, ours: str = OURS) -> Verdict:
    o = m[ours]
    flagged = int(o["relaxed_cycles"]) + int(o["infeasible_cycles"])
    off_path = float(o["tracking_error_max"])
    parts: Parts = (
        (
            "all three within position and velocity limits",
            all(_pos_vel(m[p]) == 0 for p in (ours, METHOD_1, METHOD_2)),
        ),
        ("ours within the acceleration limit", int(o["acceleration_violations"]) == 0),
        (
            f"ours keeps the equality J q̇ = ẋ (tracking max ≤ {1e3 * TRACKING_HELD_M:g} mm)",
            off_path <= TRACKING_HELD_M,
        ),
        (
            "M1 exceeds joint 2's acceleration limit",
            int(m[METHOD_1]["acceleration_violations_1"]) > 0,
        ),
        (
            "M2 exceeds joint 2's acceleration limit",
            int(m[METHOD_2]["acceleration_violations_1"]) > 0,
        ),
    )
    pv = "/".join(str(_pos_vel(m[p])) for p in (ours, METHOD_1, METHOD_2))
    return _judged(
        parts,
        f"position+velocity violation cycles ours/M1/M2 {pv}; ours: acceleration violation "
        f"cycles {o['acceleration_violations']}, tracking max {_mm(off_path)}, cycles it "
        f"flagged relaxed or infeasible {flagged}; "
        f"acceleration violation cycles by joint, M1: {_accel_joints(m[METHOD_1])} "
        f"(×{float(m[METHOD_1]['acceleration_limit_ratio_max']):.1f} the limit at most), "
        f"M2: {_accel_joints(m[METHOD_2])}",
    )


def _ratio(x: float, ref: float) -> float:
    """x / ref, where a range below STILL_RANGE counts as no motion at all."""
    if ref >= STILL_RANGE:
        return x / ref
    return math.inf if x >= STILL_RANGE else 0.0


def _times(x: float) -> str:
    return "∞" if math.isinf(x) else f"{x:.1f}×"


def low_inertia_joints_move_most(m: Metrics, ours: str = OURS) -> Verdict:
    r = [float(x) for x in m[ours]["q_range"]]
    ratios = [_ratio(x, max(r[0], r[1])) for x in r[2:5]]
    parts: Parts = tuple(
        (
            f"joint {j} moves ≥ {SIGNIFICANT_RANGE_FACTOR:g}× joints 1-2",
            x >= SIGNIFICANT_RANGE_FACTOR,
        )
        for j, x in zip((3, 4, 5), ratios, strict=True)
    )
    # Partly also when every joint 3-5 out-moves joints 1-2, only not by the factor.
    status = combine([ok for _, ok in parts])
    if status == FAILS and max(ratios) > 1.0:
        status = PARTLY
    return _judged(
        parts,
        "ranges j1..j5 " + " / ".join(f"{x:.2f}" for x in r) + " (rad; m for j3); j3-j5 over "
        "max(j1, j2): " + " / ".join(_times(x) for x in ratios),
        status,
    )


def kinetic_energy_lowest(m: Metrics, ours: str = OURS) -> Verdict:
    k = {p: float(m[p]["kinetic_energy_integral"]) for p in (ours, METHOD_1, METHOD_2)}
    parts: Parts = (
        ("ours clearly below M1", below(k[ours], k[METHOD_1])),
        ("ours clearly below M2", below(k[ours], k[METHOD_2])),
    )
    return _judged(
        parts,
        f"∫K ours {_num(k[ours])}, M1 {_num(k[METHOD_1])}, M2 {_num(k[METHOD_2])} J·s "
        f"(ours/M1 {k[ours] / k[METHOD_1]:.2f}, ours/M2 {k[ours] / k[METHOD_2]:.2f})",
    )


def method1_tracks_worst(m: Metrics, ours: str = OURS) -> Verdict:
    rms = {p: m[p]["tracking_error_rms"] for p in (ours, METHOD_1, METHOD_2)}
    mx = {p: m[p]["tracking_error_max"] for p in (ours, METHOD_1, METHOD_2)}
    parts: Parts = (
        ("M1's rms error clearly above M2's", below(float(rms[METHOD_2]), float(rms[METHOD_1]))),
        ("M1's rms error clearly above ours", below(float(rms[ours]), float(rms[METHOD_1]))),
    )
    return _judged(
        parts,
        f"tracking error rms (max): ours {_mm(rms[ours])} ({_mm(mx[ours])}), "
        f"M1 {_mm(rms[METHOD_1])} ({_mm(mx[METHOD_1])}), M2 {_mm(rms[METHOD_2])} "
        f"({_mm(mx[METHOD_2])})",
    )


def planning_time_lowest(m: Metrics, ours: str = OURS) -> Verdict:
    t = {p: float(m[p]["solve_time_p50"]) for p in (ours, METHOD_1, METHOD_2)}
    parts: Parts = (
        ("ours clearly faster than M1", below(t[ours], t[METHOD_1])),
        ("ours clearly faster than M2", below(t[ours], t[METHOD_2])),
    )
    return _judged(
        parts,
        f"solve time per cycle, median: ours {1e3 * t[ours]:.3f}, M1 {1e3 * t[METHOD_1]:.3f}, "
        f"M2 {1e3 * t[METHOD_2]:.3f} ms (this machine, shared)",
    )


CLAIMS: tuple[Claim, ...] = (
    Claim(
        "a",
        "baselines fail without collision rows",
        "V.A, Fig. 7",
        "“Due to the absence of obstacle constraints in Method (1) and Method (2), there were "
        "failures in the planning results” (ours: collision-free)",
        collisions_without_rows,
    ),
    Claim(
        "b",
        "limits kept, joint 2 of M1 and M2 over",
        "V.A, Fig. 7",
        "“the joint positions and velocities of the three methods are within the limitation "
        "range. However, the acceleration of joint 2 in Method (1) and Method (2) exceeds this "
        "limitation”; ours “can satisfy equality, inequality, and boundary constraints and can "
        "effectively meet acceleration constraints”",
        limits_and_joint2,
    ),
    Claim(
        "c",
        "joints 3-5 move most",
        "V.A, Fig. 7",
        "“the motion range of joints 3, 4, and 5 is significantly greater than the other "
        "joints” (minimal kinetic energy moves the low-inertia joints)",
        low_inertia_joints_move_most,
    ),
    Claim(
        "d",
        "lowest kinetic energy",
        "V.B, Fig. 8(b)",
        "“the kinetic energy of our method is significantly better than that of the other methods”",
        kinetic_energy_lowest,
    ),
    Claim(
        "e",
        "M1 tracks worst",
        "V.B, Fig. 8(c)",
        "“The end-effector error of Method (1) is larger than that of Method (2) and our method”",
        method1_tracks_worst,
    ),
    Claim(
        "f",
        "fastest planning",
        "V.A, Fig. 7",
        "“the planning time of our proposed method is significantly better than that of the "
        "other methods”",
        planning_time_lowest,
    ),
)
