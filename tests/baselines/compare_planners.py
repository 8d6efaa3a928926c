"""The paper's simulation comparison (section V.A, Fig. 7–8): the proposed planner
(`ke-alm`, and `ke-qp` = the same QP by daqp) against Method (1) `wpinv` and
Method (2) `pnn`, on the built-in bridges, same seed, with and without platform
drift. Prints a Markdown table of the metrics and a verdict on each of the
paper's claims, with the numbers behind it.

    python tests/baselines/compare_planners.py                 # whole path (~10 min)
    python tests/baselines/compare_planners.py --cycles 1500   # a shortened run

Every number comes from the closed-loop simulator's per-cycle records (measured
q, q̇ of the simulated servos; the planner's own solve time) through the pure
functions of planner/sim/metrics.py.
"""

from __future__ import annotations

import argparse
import ast
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

# One BLAS thread, as the CLI and the test suite run (threaded BLAS on 5×5 problems costs
# milliseconds per call); set before numpy is imported.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from planner.errors import PlannerError  # noqa: E402
from planner.planners.cycle_record import CycleRecord, ListSink  # noqa: E402
from planner.planners.registry import make_planner  # noqa: E402
from planner.sim import metrics  # noqa: E402
from planner.sim.simulator import simulate  # noqa: E402
from planner.world.scenario import Scenario, builtin_scenario_names, load_scenario  # noqa: E402

PLANNERS = ("ke-alm", "ke-qp", "wpinv", "pnn")
# Controls that isolate a cause (a planner spec is NAME or NAME:key=value,...):
# the proposed QP without its collision rows (the like-for-like KE comparison with the
# baselines, which have none), and Method (2) with a short, unprojected network.
VARIANTS = ("ke-qp:collision=False", "pnn:network_steps=30,clip_output=False")
NOCOL = "ke-qp:collision=False"
RAWPNN = "pnn:network_steps=30,clip_output=False"


def parse_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """`NAME` or `NAME:key=value,...` (values: Python literals) → (name, settings)."""
    name, _, rest = spec.partition(":")
    settings: dict[str, Any] = {}
    for item in filter(None, rest.split(",")):
        key, _, value = item.partition("=")
        settings[key.strip()] = ast.literal_eval(value.strip())
    return name, settings


SCENARIOS = ("bridge-i", "bridge-ii")
DRIFTS = (0.0, 0.2)


@dataclass
class Run:
    scenario: str
    planner: str
    drift: float
    cycles: int
    wall_s: float
    m: dict[str, Any]


def run_metrics(sc: Scenario, records: list[CycleRecord]) -> dict[str, Any]:
    """All the comparison's numbers for one run (per-joint arrays kept as arrays)."""
    model = sc.model()
    dt = sc.dt
    q = np.array([r.q for r in records])
    dq = np.array([r.dq for r in records])
    K = metrics.kinetic_energy_series(metrics.mass_matrices(model, q), dq)
    ke = metrics.energy_stats(K, dt)
    # a record's x_ref is x_ref(t_{k+1}) (the cycle's target) and x is x(t_k): compare the arm
    # at t_k with the reference at t_k, i.e. x of record k with x_ref of record k − 1
    x_ref = np.array([r.x_ref for r in records])
    x = np.array([r.x for r in records])
    track = metrics.tracking_error(x_ref[:-1], x[1:])
    viol = metrics.limit_violations(q, dq, sc.limits, dt)
    clear = metrics.clearance_stats(np.array([r.min_clearance for r in records]))
    p50, p99 = metrics.percentiles(np.array([r.solve_time for r in records]))
    rng, length = metrics.joint_motion(q, dq, dt)
    status: dict[str, int] = {}
    for r in records:
        status[r.status] = status.get(r.status, 0) + 1
    iters = np.array([r.iterations for r in records])
    return {
        "ke_mean": ke.mean,
        "ke_max": ke.max,
        "ke_int": ke.integral,
        "mech": metrics.mechanical_energy_of_run(model, q, dq, dt),
        "err_rms": track.rms,
        "err_max": track.max,
        "pos_viol": viol.position,
        "vel_viol": viol.velocity,
        "acc_viol": viol.acceleration,
        "acc_ratio": viol.max_acceleration_ratio,
        "acc_cycles": viol.acceleration_cycles,
        "pos_cycles": viol.position_cycles,
        "vel_cycles": viol.velocity_cycles,
        "min_clear": clear.min_clearance,
        "collisions": clear.collision_cycles,
        "p50": p50,
        "p99": p99,
        "iters_mean": float(iters.mean()),
        "range": rng,
        "length": length,
        "status": status,
    }


def _joints(a: np.ndarray) -> str:
    return "/".join(str(int(v)) for v in a)


def _fmt_clear(c: float) -> str:
    return "—" if not np.isfinite(c) else f"{c:.3f}"


def table(runs: list[Run]) -> str:
    head = (
        "| scenario | drift m | planner | KE mean J | KE max J | ∫KE J·s | mech. energy J "
        "| track RMS mm | track max mm | pos viol (j1..j5) | vel viol | acc viol "
        "| max q̈/q̈max j2 | collisions | min clear m | solve p50 µs | p99 µs | status |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in runs:
        m = r.m
        status = ", ".join(f"{k} {v}" for k, v in sorted(m["status"].items()))
        lines.append(
            f"| {r.scenario} | {r.drift:g} | {r.planner} | {m['ke_mean']:.2e} | {m['ke_max']:.2e} "
            f"| {m['ke_int']:.4g} | {m['mech']:.2f} | {1e3 * m['err_rms']:.3f} "
            f"| {1e3 * m['err_max']:.3f} | {_joints(m['pos_viol'])} | {_joints(m['vel_viol'])} "
            f"| {_joints(m['acc_viol'])} | {m['acc_ratio'][1]:.2f} | {m['collisions']} "
            f"| {_fmt_clear(m['min_clear'])} | {1e6 * m['p50']:.0f} | {1e6 * m['p99']:.0f} "
            f"| {status} |"
        )
    return "\n".join(lines)


def motion_table(runs: list[Run]) -> str:
    lines = [
        "| scenario | drift m | planner | range j1 rad | j2 rad | j3 m | j4 rad | j5 rad "
        "| ∫|q̇| j1..j5 | max q̈/q̈max j1..j5 |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        rg, ln, ar = r.m["range"], r.m["length"], r.m["acc_ratio"]
        lines.append(
            f"| {r.scenario} | {r.drift:g} | {r.planner} | "
            + " | ".join(f"{v:.3f}" for v in rg)
            + " | "
            + "/".join(f"{v:.2f}" for v in ln)
            + " | "
            + "/".join(f"{v:.2f}" for v in ar)
            + " |"
        )
    return "\n".join(lines)


def claims(runs: list[Run]) -> str:
    by = {(r.scenario, r.drift, r.planner): r.m for r in runs}
    keys = sorted({(r.scenario, r.drift) for r in runs})
    out: list[str] = []

    def have(*names: str) -> list[tuple[str, float]]:
        return [k for k in keys if all((k[0], k[1], n) in by for n in names)]

    # 1. Methods (1) and (2) exceed joint 2's acceleration limit
    out.append("1. *Method (1) and (2) exceed joint 2's acceleration limit.*")
    for sc, d in have("wpinv", "pnn", "ke-alm"):
        w, p, k = by[sc, d, "wpinv"], by[sc, d, "pnn"], by[sc, d, "ke-alm"]
        verdict = {
            n: ("yes" if by[sc, d, n]["acc_viol"][1] > 0 else "no") for n in ("wpinv", "pnn")
        }
        out.append(
            f"   - {sc}, drift {d:g} m: wpinv max|q̈₂|/q̈max = {w['acc_ratio'][1]:.2f} "
            f"({w['acc_viol'][1]} cycles over) → {verdict['wpinv']}; pnn {p['acc_ratio'][1]:.2f} "
            f"({p['acc_viol'][1]}) → {verdict['pnn']}; ke-alm {k['acc_ratio'][1]:.2f} "
            f"({k['acc_viol'][1]}). Largest ratio over all joints: wpinv "
            f"{w['acc_ratio'].max():.2f} (joint {int(np.argmax(w['acc_ratio'])) + 1}), pnn "
            f"{p['acc_ratio'].max():.2f}, ke-alm {k['acc_ratio'].max():.2f}."
            + (
                f" Control `{RAWPNN}`: max q̈₂ ratio {by[sc, d, RAWPNN]['acc_ratio'][1]:.2f}, "
                f"over all joints {by[sc, d, RAWPNN]['acc_ratio'].max():.2f} "
                f"({by[sc, d, RAWPNN]['acc_cycles']} cycles over)."
                if (sc, d, RAWPNN) in by
                else ""
            )
        )
    # 2. They fail where obstacles matter
    out.append("2. *Method (1) and (2) fail where obstacles matter (no collision constraint).*")
    for sc, d in have("wpinv", "pnn", "ke-alm"):
        parts = [
            f"{n}: {by[sc, d, n]['collisions']} collision cycles, min clearance "
            f"{_fmt_clear(by[sc, d, n]['min_clear'])} m"
            for n in ("ke-alm", "ke-qp", "wpinv", "pnn", NOCOL)
            if (sc, d, n) in by
        ]
        out.append(f"   - {sc}, drift {d:g} m: " + "; ".join(parts) + ".")
    # 3. They use more kinetic energy than the proposed planner
    out.append("3. *Method (1) and (2) use more kinetic energy than the proposed planner.*")
    for sc, d in have("wpinv", "pnn", "ke-alm"):
        k = by[sc, d, "ke-alm"]
        rel = {
            n: by[sc, d, n]["ke_int"] / k["ke_int"] - 1.0 if k["ke_int"] > 0 else float("nan")
            for n in ("wpinv", "pnn")
        }
        out.append(
            f"   - {sc}, drift {d:g} m: ∫KE ke-alm {k['ke_int']:.4g} J·s, wpinv "
            f"{by[sc, d, 'wpinv']['ke_int']:.4g} ({100 * rel['wpinv']:+.1f} %), pnn "
            f"{by[sc, d, 'pnn']['ke_int']:.4g} ({100 * rel['pnn']:+.1f} %); mechanical energy "
            f"ke-alm {k['mech']:.2f} J, wpinv {by[sc, d, 'wpinv']['mech']:.2f} J, pnn "
            f"{by[sc, d, 'pnn']['mech']:.2f} J."
            + (
                f" Like for like (`{NOCOL}`, no collision rows): ∫KE "
                f"{by[sc, d, NOCOL]['ke_int']:.4g} J·s → wpinv "
                f"{100 * (by[sc, d, 'wpinv']['ke_int'] / by[sc, d, NOCOL]['ke_int'] - 1):+.1f} %, "
                f"pnn {100 * (by[sc, d, 'pnn']['ke_int'] / by[sc, d, NOCOL]['ke_int'] - 1):+.1f} %;"
                f" mechanical {by[sc, d, NOCOL]['mech']:.2f} J."
                if (sc, d, NOCOL) in by
                else ""
            )
        )
    # 4. The proposed planner moves the low-inertia joints 3-5
    out.append("4. *The proposed planner tends to move the low-inertia joints 3–5.*")
    for sc, d in have("ke-alm"):
        k = by[sc, d, "ke-alm"]
        rg = k["range"]
        out.append(
            f"   - {sc}, drift {d:g} m, ke-alm range j1..j5 = "
            + ", ".join(f"{v:.3f}" for v in rg)
            + " (rad; m for j3): "
            + ("yes" if min(rg[2:]) > max(rg[:2]) + 1e-6 else "no")
            + f" — min over j3–j5 {min(rg[2:]):.3f} vs max over j1–j2 {max(rg[:2]):.3f}."
        )
    # 5. Fig. 8(c): Method (1)'s tracking error is larger than Method (2)'s and ours
    out.append("5. *(Fig. 8c) Method (1)'s tracking error exceeds Method (2)'s and ours.*")
    for sc, d in have("wpinv", "pnn", "ke-alm"):
        e = {n: by[sc, d, n]["err_max"] for n in ("ke-alm", "wpinv", "pnn")}
        out.append(
            f"   - {sc}, drift {d:g} m: max ‖x_ref − x‖ ke-alm {1e3 * e['ke-alm']:.3f} mm, "
            f"wpinv {1e3 * e['wpinv']:.3f} mm, pnn {1e3 * e['pnn']:.3f} mm → "
            + ("yes" if e["wpinv"] > max(e["pnn"], e["ke-alm"]) else "no")
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=None, help="cycles per run (default: whole path)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--planners", nargs="+", default=[*PLANNERS, *VARIANTS])
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--drifts", nargs="+", type=float, default=list(DRIFTS))
    args = ap.parse_args(argv)
    available = builtin_scenario_names()
    runs: list[Run] = []
    failures: list[str] = []
    missing = [s for s in args.scenarios if s not in available and not Path(s).exists()]
    for sc_name in args.scenarios:
        if sc_name in missing:
            continue
        sc = load_scenario(sc_name)
        for drift in args.drifts:
            for name in args.planners:
                base, settings = parse_spec(name)
                planner = make_planner(base, sc, **settings)
                sink = ListSink()
                t0 = time.perf_counter()
                error = ""
                try:
                    simulate(
                        sc,
                        planner,
                        sink,
                        cycles=args.cycles,
                        seed=args.seed,
                        platform_drift_m=drift,
                    )
                except PlannerError as exc:  # a planner that stops the run is a result too
                    error = f"stopped at cycle {len(sink.records)}: {type(exc).__name__}: {exc}"
                wall = time.perf_counter() - t0
                n = len(sink.records)
                if n:
                    runs.append(Run(sc_name, name, drift, n, wall, run_metrics(sc, sink.records)))
                    runs[-1].m["error"] = error
                if error:
                    failures.append(f"{sc_name}, drift {drift:g} m, {name}: {error}")
                print(
                    f"  ran {sc_name} drift={drift:g} {name}: {n} cycles, {wall:.1f} s",
                    file=sys.stderr,
                )
    cyc = sorted({r.cycles for r in runs})
    print(f"## Planner comparison (seed {args.seed}, cycles per run: {', '.join(map(str, cyc))})\n")
    if missing:
        print(f"Not run (scenario not available here): {', '.join(missing)}\n")
    print(
        "Violations count cycles where the measured state leaves the limit, per joint j1/…/j5; "
        "accelerations are forward differences of the measured joint velocities.\n"
    )
    print(table(runs))
    if failures:
        print("\nRuns that stopped early (metrics above cover the cycles before the stop):\n")
        print("\n".join(f"- {f}" for f in failures))
    print("\n### Joint motion (range max q − min q, path length ∫|q̇|dt, peak acceleration ratio)\n")
    print(motion_table(runs))
    print("\n### The paper's claims\n")
    print(claims(runs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
