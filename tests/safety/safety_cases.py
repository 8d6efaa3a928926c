"""The closed-loop safety cases of issue 3, shared by the test suite (a reduced set) and the
full-length script (`python -m tests.safety.safety_cases`, ≥ 20 seeds × drift {0, 0.1, 0.2, 0.3} m
× both scenarios, ke-alm with and without collision rows).

Every check is made from the simulated states, not from the planner's claims:
- clearance: every cycle's min_clearance (all shape × member pairs) against d_s − Δt·v_rel,max
  (`planner.safety.collision.clearance_floor`) and against 0 (collision);
- positions vs q_min/q_max, measured velocities vs dq_max, accelerations as finite differences of
  the measured velocity vs ddq_max (a small relative tolerance for rounding);
- the cycles the planner flagged `relaxed` (tracking given up, or a bound pinned) and `infeasible`.

Drift level M: lateral offset of magnitude M (m) and heading of magnitude HEADING_PER_M · M (rad)
— ASSUMPTION: a platform that wanders 0.3 m sideways also yaws by up to 0.015 rad (0.86°). The
wander's acceleration is bounded by the scenario's `[platform] drift_accel_max_mps2`
(planner/world/disturbance.py); pass a Scenario without it for an unbounded drift.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass

# One BLAS thread, as the CLI and the test suite run: threaded BLAS on the cycle's 5×5
# problems costs milliseconds per call once the path layer's large products have woken its
# threads (a ke-plan drift run: 45 s → 5.5 s for 2000 cycles, measured); set before numpy.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from planner.planners.cycle_record import ListSink  # noqa: E402
from planner.planners.registry import make_planner  # noqa: E402
from planner.safety.collision import clearance_floor  # noqa: E402
from planner.sim.simulator import simulate  # noqa: E402
from planner.world.disturbance import make_disturbance  # noqa: E402
from planner.world.scenario import Scenario, load_scenario  # noqa: E402

HEADING_PER_M = 0.05
"""rad of heading drift per metre of lateral drift (ASSUMPTION, see the module docstring)."""
ACC_TOL = 1e-6
"""Relative tolerance on the acceleration check (finite differences of the measured velocity)."""


@dataclass
class CaseResult:
    scenario: str
    rows: bool
    drift_m: float
    seed: int
    cycles: int
    min_clearance: float
    collision_cycles: int
    below_floor_cycles: int
    below_ds_cycles: int
    relaxed_cycles: int
    infeasible_cycles: int
    position_violations: int
    position_overshoot_max: float
    """Largest excursion past q_min/q_max over all joints and cycles (rad or m), 0 if none."""
    velocity_violations: int
    acceleration_violations: int
    acceleration_dropped_cycles: int
    """Cycles flagged `relaxed` whose solved bounds leave the acceleration band |q̇ − q̇_k| ≤
    q̈_max Δt: the documented fallbacks that put position or collision first."""
    unflagged_acceleration_violations: int
    """Acceleration violations not caused by such a cycle (the same or the previous one): an
    acceleration limit broken silently. Must be 0."""
    tracking_error_max: float
    worst_pair: str
    seconds: float
    planner: str = "ke-alm"
    kinetic_energy_integral: float = float("nan")
    """∫ ½ q̇ᵀM(q)q̇ dt of the measured motion (J·s)."""


def run_case(
    scenario: str | Scenario,
    drift_m: float,
    seed: int,
    rows: bool = True,
    planner: str = "ke-alm",
    cycles: int | None = None,
) -> CaseResult:
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    p = make_planner(planner, sc, collision=rows)
    dist = make_disturbance(
        seed,
        sc.path.duration,
        drift_m,
        HEADING_PER_M * drift_m,
        0.0,
        sc.drift.period_s,
        sc.drift.accel_max_mps2,
    )
    sink = ListSink()
    t0 = time.perf_counter()
    simulate(sc, p, sink, cycles=cycles, seed=seed, base_poses=lambda _k, t: dist.pose(t))
    seconds = time.perf_counter() - t0
    close = getattr(p, "close", None)
    if callable(close):
        close()
    model = sc.model()
    recs = sink.records
    lim = sc.limits
    q = np.array([r.q for r in recs])
    dq = np.array([r.dq for r in recs])
    acc = np.abs(np.diff(dq, axis=0)) / sc.dt
    mc = np.array([r.min_clearance for r in recs])
    err = np.array([np.linalg.norm(r.x - r.x_ref) for r in recs])
    status = [r.status for r in recs]
    band = lim.ddq_max * sc.dt + 1e-12
    dropped = np.array(
        [
            r.status == "relaxed"
            and bool(np.any(r.lower < r.dq - band) or np.any(r.upper > r.dq + band))
            for r in recs
        ]
    )
    # acc[k] is the change of measured velocity from record k to k + 1: commands k and k − 1
    # (the servo lags by about a cycle) are its cause
    acc_bad = np.any(acc > lim.ddq_max * (1 + ACC_TOL), axis=1)
    cause = dropped[:-1].copy()
    cause[1:] |= dropped[:-2]
    k = int(np.argmin(mc))
    # the pair's own row (a feature row, `<shape>@…`, can tie with it to rounding)
    pair_rows = [j for j, name in enumerate(recs[k].distance_points) if "@" not in name]
    i = pair_rows[int(np.argmin(recs[k].distances[pair_rows]))]
    floor = clearance_floor(sc.safety.d_s, sc.dt)
    return CaseResult(
        scenario=sc.name,
        rows=rows,
        drift_m=drift_m,
        seed=seed,
        cycles=len(recs),
        min_clearance=float(mc.min()),
        collision_cycles=int((mc < 0).sum()),
        below_floor_cycles=int((mc < floor).sum()),
        below_ds_cycles=int((mc < sc.safety.d_s - 1e-9).sum()),
        relaxed_cycles=status.count("relaxed"),
        infeasible_cycles=status.count("infeasible") + status.count("error"),
        position_violations=int(
            np.any((q < lim.q_min - 1e-9) | (q > lim.q_max + 1e-9), axis=1).sum()
        ),
        position_overshoot_max=float(max(0.0, np.max(np.maximum(lim.q_min - q, q - lim.q_max)))),
        velocity_violations=int(np.any(np.abs(dq) > lim.dq_max * (1 + ACC_TOL), axis=1).sum()),
        acceleration_violations=int(acc_bad.sum()),
        acceleration_dropped_cycles=int(dropped.sum()),
        unflagged_acceleration_violations=int((acc_bad & ~cause).sum()),
        tracking_error_max=float(err.max()),
        worst_pair=f"{recs[k].distance_points[i]}/{recs[k].distance_obstacles[i]}@t={recs[k].t:.1f}",
        seconds=seconds,
        planner=planner,
        kinetic_energy_integral=sc.dt * sum(model.kinetic_energy(r.q, r.dq) for r in recs),
    )


def _run(args: tuple[str, float, int, bool, str]) -> CaseResult:
    return run_case(args[0], args[1], args[2], args[3], planner=args[4])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument(
        "--first-seed", type=int, default=0, help="seeds first-seed .. first-seed + seeds - 1"
    )
    ap.add_argument("--drifts", type=float, nargs="+", default=[0.0, 0.1, 0.2, 0.3])
    ap.add_argument("--scenarios", nargs="+", default=["bridge-i", "bridge-ii"])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", default=None, help="write every case's result here")
    ap.add_argument(
        "--planner",
        default="ke-alm",
        help="planner to sweep; only ke-alm is also run without its collision rows",
    )
    ap.add_argument("--rows-only", action="store_true", help="ke-alm with its rows only")
    ns = ap.parse_args(argv)
    row_modes = (True, False) if ns.planner == "ke-alm" and not ns.rows_only else (True,)
    jobs = [
        (s, d, seed, rows, ns.planner)
        for s in ns.scenarios
        for d in ns.drifts
        for rows in row_modes
        # the servo's time constants are seeded too (drift 0)
        for seed in range(ns.first_seed, ns.first_seed + ns.seeds)
    ]
    results: list[CaseResult] = []
    with ProcessPoolExecutor(ns.workers) as ex:
        for r in ex.map(_run, jobs):
            results.append(r)
            print(json.dumps(asdict(r)), flush=True)
    if ns.json:
        with open(ns.json, "w", encoding="utf-8") as f:
            json.dump([asdict(r) for r in results], f, indent=1)
    print(
        "\nscenario  drift rows seeds collide(min clr)  below-floor  relaxed  pos/vel/acc viol"
        "  (acc: runs, band-dropping cycles, unflagged)"
    )
    for s in ns.scenarios:
        for d in ns.drifts:
            for rows in (True, False):
                g = [r for r in results if r.scenario == s and r.drift_m == d and r.rows == rows]
                if not g:
                    continue
                clr = min(r.min_clearance for r in g)
                hit = sum(r.collision_cycles > 0 for r in g)
                viol = "/".join(
                    str(sum(getattr(r, f) for r in g))
                    for f in (
                        "position_violations",
                        "velocity_violations",
                        "acceleration_violations",
                    )
                )
                print(
                    f"{s:9s} {d:4.1f}  {'on ' if rows else 'off'}  {len(g):3d}"
                    f"  {hit:3d} ({clr:+.3f})"
                    f"  {sum(r.below_floor_cycles for r in g):6d}"
                    f"  {sum(r.relaxed_cycles for r in g):7d}  {viol}"
                    f"  err max {max(r.tracking_error_max for r in g):.3f}"
                    f"  ({sum(r.acceleration_violations > 0 for r in g)},"
                    f" {sum(r.acceleration_dropped_cycles for r in g)},"
                    f" {sum(r.unflagged_acceleration_violations for r in g)})"
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
