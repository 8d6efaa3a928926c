"""Planner cycle: ours against pink's `solve_ik` and against a direct daqp call on the same QPs.

Run:  python tests/benchmarks/bench_planner.py [--quick] [--cycles N] [--json OUT] [--profile]

Method. One closed-loop simulation of `ke-qp` (collision rows on) on `bridge-i` is recorded
(planner.planners.cycle_record.ListSink); its measured states become the `CycleInput`s every
contender is timed
on, in order, one `time.perf_counter_ns` pair per cycle. Contenders:

* ``ke-alm``, ``ke-qp``, ``wpinv``, ``pnn`` from `make_planner`, each as
  ``rows``    collision rows given to the solver (``collision=True``),
  ``no rows`` rows not given to the solver, distances still measured for the log
              (``collision=False``; the baselines never take rows, so this is their only mode),
  ``bare``    no constraint objects at all: model update + bounds + QP + record, the cycle that
              issue 2's targets (≤ 60 µs / ≤ 300 µs median) are about;
* ``pink``: `pink.solve_ik` on the same URDF, a position-only `FrameTask` on "ee", pink's
  `ConfigurationLimit`, `VelocityLimit` and `AccelerationLimit` at the same Δt and limits,
  backend daqp through qpsolvers; per cycle `Configuration.update(q)` + target + solve;
* ``daqp floor``: `daqp.solve` alone on the identical QPs that `ke-qp` builds
  (`KineticEnergyPlanner.build_qp` after `prepare`), arguments prepared beforehand, exactly as
  planner/qp/solvers/reference.py passes them: the least a Python cycle on this QP can cost.

Where the time goes: the `ke-*` cycles are split into parts (manual timers around the planner's
own methods: input checks + frame maths, model update, bounds, collision rows, QP build, QP
solve, record building = step − the rest; means, which add up) and, with ``--profile``, a
cProfile listing of `step`.
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import io
import json
import pstats
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from planner.errors import PlannerError
from planner.planners.base import CycleInput
from planner.planners.cycle_record import ListSink
from planner.planners.registry import make_planner
from planner.robot.velocity_bounds import velocity_bounds
from planner.sim.simulator import simulate
from planner.world.scenario import Scenario, load_scenario

PLANNERS = ("ke-alm", "ke-qp", "wpinv", "pnn")
KE_PLANNERS = ("ke-alm", "ke-qp")
MODES = ("rows", "no rows", "bare")
DEFAULT_CYCLES = 3000
QUICK_CYCLES = 300
PARTS = (
    "checks + frames",
    "model update",
    "bounds",
    "collision rows",
    "QP build",
    "QP solve",
    "record + rest",
)


# ---------------------------------------------------------------------------- helpers
def recorded_inputs(scenario: Scenario, cycles: int, seed: int = 0) -> list[CycleInput]:
    """The measured states of one closed-loop `ke-qp` run (collision rows on)."""
    sink = ListSink()
    simulate(
        scenario, make_planner("ke-qp", scenario, collision=True), sink, cycles=cycles, seed=seed
    )
    return [
        CycleInput(
            r.t,
            r.index,
            r.q.copy(),
            r.dq.copy(),
            r.x_ref.copy(),
            r.xdot_ref.copy(),
            r.base_pose.copy(),
        )
        for r in sink.records
    ]


def make_contender(name: str, scenario: Scenario, mode: str) -> Any:
    planner = make_planner(name, scenario, collision=(mode == "rows"))
    if mode == "bare":
        planner.constraints = []  # type: ignore[attr-defined]
    return planner


Cycle = Callable[[Any], Any]


@dataclass
class Contender:
    """One timed thing: `make()` returns a fresh per-cycle callable (a new planner, so every
    repeat starts from the same state), `items` what it is called on, cycle by cycle."""

    name: str
    planner: str
    mode: str
    make: Callable[[], Cycle]
    items: Sequence[Any]
    info: dict[str, Any] = field(default_factory=dict)


def measure(
    contenders: Sequence[Contender], repeats: int, block: int = 50, warmup: int = 20
) -> dict[str, np.ndarray]:
    """ns per call, shape (repeats, cycles) per contender.

    The contenders run interleaved in blocks of `block` cycles (each keeps its own state and
    sees its items in order), so a burst of load on this shared machine hits all of them
    alike and the ratios survive it."""
    out = {c.name: np.zeros((repeats, len(c.items)), dtype=np.int64) for c in contenders}
    clock = time.perf_counter_ns
    n = min(len(c.items) for c in contenders)
    for r in range(repeats):
        fns = []
        for c in contenders:
            fn = c.make()
            for it in c.items[:warmup]:
                fn(it)
            fns.append(fn)
        fns = [c.make() for c in contenders]  # fresh state after the warm-up calls
        for s in range(0, n, block):
            for c, fn in zip(contenders, fns, strict=True):
                row = out[c.name][r]
                items = c.items
                for k in range(s, min(s + block, n)):
                    it = items[k]
                    t0 = clock()
                    fn(it)
                    row[k] = clock() - t0
    return out


def summarize(ns: np.ndarray) -> dict[str, float]:
    """median and p99 of the per-cycle minimum over repeats (the cycle's own cost, preemption
    by other jobs filtered out), and the p99 of all raw samples for comparison."""
    per_cycle = ns.min(axis=0).astype(float) / 1e3
    raw = ns.astype(float).ravel() / 1e3
    return {
        "median_us": float(np.median(per_cycle)),
        "p99_us": float(np.percentile(per_cycle, 99)),
        "max_us": float(per_cycle.max()),
        "raw_median_us": float(np.median(raw)),
        "raw_p99_us": float(np.percentile(raw, 99)),
        "n": int(per_cycle.size),
        "repeats": int(ns.shape[0]),
    }


def planner_contender(
    name: str, scenario: Scenario, inputs: Sequence[CycleInput], mode: str
) -> Contender:
    statuses: dict[str, int] = {}

    def make() -> Cycle:
        planner = make_contender(name, scenario, mode)
        planner.reset()
        statuses.clear()

        def step(inp: CycleInput) -> None:
            rec = planner.step(inp)
            statuses[rec.status] = statuses.get(rec.status, 0) + 1

        return step

    return Contender(f"{name} ({mode})", name, mode, make, inputs, {"statuses": statuses})


# ---------------------------------------------------------------------------- pink
def pink_cycle(scenario: Scenario, info: dict[str, Any] | None = None) -> Cycle:
    """A per-cycle callable doing what a pink user's controller does, on our URDF and limits:
    `Configuration.update(q)` (FK + Jacobians), the target x_ref in the base frame, the previous
    velocity for the acceleration limit, `solve_ik`."""
    import pinocchio as pin
    import qpsolvers
    from pink import Configuration, solve_ik
    from pink.exceptions import PinkError
    from pink.limits import ConfigurationLimit, VelocityLimit
    from pink.tasks import FrameTask

    from planner.robot.frames import pose_rotation_translation

    try:
        from pink.limits import AccelerationLimit
    except ImportError:  # older pink: no acceleration limit
        AccelerationLimit = None  # type: ignore[assignment,misc]

    info = {} if info is None else info
    solver = "daqp" if "daqp" in qpsolvers.available_solvers else qpsolvers.available_solvers[0]
    model = pin.buildModelFromXML(scenario.urdf_text)
    lim = scenario.limits
    model.lowerPositionLimit = lim.q_min.copy()
    model.upperPositionLimit = lim.q_max.copy()
    model.velocityLimit = lim.dq_max.copy()
    data = model.createData()
    dt = scenario.dt
    configuration = Configuration(model, data, np.array(scenario.q0, dtype=float))
    task = FrameTask(scenario.ee_frame, position_cost=1.0, orientation_cost=0.0)
    limits: list[Any] = [ConfigurationLimit(model), VelocityLimit(model, lim.dq_max)]
    accel = AccelerationLimit(model, lim.ddq_max.copy()) if AccelerationLimit else None
    if accel is not None:
        limits.append(accel)
    target = pin.SE3.Identity()
    info.update(solver=solver, acceleration_limit=accel is not None, failures=0)

    def cycle(inp: CycleInput) -> Any:
        configuration.update(inp.q)
        R, p = pose_rotation_translation(inp.base_pose)
        target.translation = R.T @ (inp.x_ref - p)
        task.set_target(target)
        if accel is not None:
            accel.set_last_integration(inp.dq, dt)
        try:
            return solve_ik(
                configuration, [task], dt, solver=solver, limits=limits, safety_break=False
            )
        except PinkError:
            info["failures"] += 1
            return None

    return cycle


def pink_contender(scenario: Scenario, inputs: Sequence[CycleInput]) -> Contender:
    import logging

    logging.getLogger().setLevel(logging.ERROR)  # pink warns per cycle when slightly outside
    info: dict[str, Any] = {}
    return Contender(
        "pink solve_ik (no rows)",
        "pink",
        "no rows",
        lambda: pink_cycle(scenario, info),
        inputs,
        info,
    )


# ---------------------------------------------------------------------------- daqp floor
def daqp_problems(
    scenario: Scenario, inputs: Sequence[CycleInput], mode: str
) -> list[tuple[Any, ...]]:
    """daqp.solve arguments of the QPs ke-qp builds for `inputs` (as reference.py passes them)."""
    planner = make_contender("ke-qp", scenario, mode)
    probs = []
    for inp in inputs:
        ctx = planner.prepare(inp)
        qp = planner.build_qp(ctx)
        n, m, p = qp.n, qp.J.shape[0], qp.A.shape[0]
        sense = np.zeros(n + m + p, dtype=np.intc)
        sense[n : n + m] = 5
        A = np.ascontiguousarray(np.concatenate((qp.J, qp.A)) if p else qp.J)
        bu = np.concatenate((qp.upper, qp.xdot, qp.b))
        bl = np.concatenate((qp.lower, qp.xdot, np.full(p, -1e30)))
        probs.append((np.ascontiguousarray(qp.H), np.asarray(qp.linear, float), A, bu, bl, sense))
    return probs


def daqp_contender(scenario: Scenario, inputs: Sequence[CycleInput], mode: str) -> Contender:
    import daqp

    solve = daqp.solve
    opts = {"primal_tol": 1e-10}
    flags: dict[int, int] = {}

    def make() -> Cycle:
        flags.clear()

        def call(args: tuple[Any, ...]) -> None:
            flag = int(solve(*args, **opts)[2])
            flags[flag] = flags.get(flag, 0) + 1

        return call

    return Contender(
        f"daqp floor ({mode})",
        "daqp",
        mode,
        make,
        daqp_problems(scenario, inputs, mode),
        {"exit_flags": flags},
    )


# ---------------------------------------------------------------------------- breakdown
def breakdown_contender(
    name: str, scenario: Scenario, inputs: Sequence[CycleInput], mode: str
) -> tuple[Contender, dict[str, list[list[int]]]]:
    """A contender doing one `name` cycle in timed parts, with the planner's own methods in
    the order of `VelocityPlannerBase.prepare`/`step`; the parts' ns go to the returned dict
    (one list per repeat). `record + rest` is the step's median minus the parts' medians."""
    clock = time.perf_counter_ns
    parts: dict[str, list[list[int]]] = {k: [] for k in PARTS if k != "record + rest"}

    def make() -> Cycle:
        pl = make_contender(name, scenario, mode)
        pl.reset()
        rows_fn = getattr(pl, "_constraint_rows", None)
        cur = {k: [] for k in parts}  # type: dict[str, list[int]]
        for k, v in cur.items():
            parts[k].append(v)
        has_rows = rows_fn is not None and bool(pl.constraints)

        def cycle(inp: CycleInput) -> None:
            t0 = clock()
            ctx = pl.prepare(inp)
            t1 = clock()
            kin = pl.model.kinematics(ctx.kin.q)  # same q: pinocchio data as the rows need it
            t2 = clock()
            velocity_bounds(
                ctx.kin.q,
                np.asarray(inp.dq, float),
                pl.limits,
                pl.dt,
                pl.braking_bounds,
                pl.braking_margin_s,
            )
            t3 = clock()
            if has_rows and rows_fn is not None:
                rows_fn(kin, np.asarray(inp.base_pose, float))
            t4 = clock()
            qp = pl.build_qp(ctx)
            t5 = clock()
            with contextlib.suppress(PlannerError):  # infeasible: fallback in "record + rest"
                pl.solver.solve(qp)
            t6 = clock()
            kin_ns, bnd_ns, rows_ns = t2 - t1, t3 - t2, t4 - t3
            cur["checks + frames"].append(max(0, (t1 - t0) - kin_ns - bnd_ns - rows_ns))
            cur["model update"].append(kin_ns)
            cur["bounds"].append(bnd_ns)
            cur["collision rows"].append(rows_ns)
            cur["QP build"].append(t5 - t4)
            cur["QP solve"].append(t6 - t5)

        return cycle

    return Contender(f"parts of {name} ({mode})", name, mode, make, inputs), parts


def summarize_parts(
    parts: dict[str, list[list[int]]],
    n: int,
    step_median_us: float,
) -> dict[str, float]:
    """Median µs per part of the per-cycle minimum over repeats (the last n cycles of each
    repeat: the warm-up calls come first)."""
    out: dict[str, float] = {}
    for k, reps in parts.items():
        arr = np.array([r[-n:] for r in reps if len(r) >= n], dtype=float)
        out[k] = float(np.median(arr.min(axis=0))) / 1e3 if arr.size else float("nan")
    out["record + rest"] = step_median_us - sum(out.values())
    return out


def profile_text(
    name: str, scenario: Scenario, inputs: Sequence[CycleInput], mode: str = "rows", top: int = 18
) -> str:
    pl = make_contender(name, scenario, mode)
    pl.reset()
    prof = cProfile.Profile()
    prof.enable()
    for inp in inputs:
        pl.step(inp)
    prof.disable()
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(top)
    return buf.getvalue()


# ---------------------------------------------------------------------------- the suite
def ratio(
    name: str,
    num: float,
    den: float,
    baseline: str,
    goal: float | None = None,
) -> dict[str, Any]:
    value = num / den if den > 0 else float("nan")
    return {
        "name": name,
        "value": value,
        "baseline": baseline,
        "goal": None if goal is None else f"<= {goal:.3g}",
        "met": None if goal is None else bool(value <= goal),
    }


def target(name: str, value: float, limit: float) -> dict[str, Any]:
    return {"name": name, "value": value, "limit": limit, "met": bool(value <= limit)}


def run(
    quick: bool = False,
    cycles: int | None = None,
    scenario_name: str = "bridge-i",
    profile: bool = False,
    repeats: int | None = None,
    planners: Sequence[str] = PLANNERS,
) -> dict[str, Any]:
    """All planner-cycle measurements; returns {'bench', 'config', 'rows', 'ratios',
    'targets', 'breakdown', 'profile'} (times in µs)."""
    n = cycles if cycles is not None else (QUICK_CYCLES if quick else DEFAULT_CYCLES)
    reps = repeats if repeats is not None else (2 if quick else 3)
    scenario = load_scenario(scenario_name)
    t0 = time.perf_counter()
    inputs = recorded_inputs(scenario, n)
    sim_s = time.perf_counter() - t0

    contenders: list[Contender] = []
    for name in planners:
        modes = MODES if name in KE_PLANNERS else ("no rows", "bare")
        contenders += [planner_contender(name, scenario, inputs, m) for m in modes]
    contenders.append(pink_contender(scenario, inputs))
    contenders += [daqp_contender(scenario, inputs, m) for m in ("rows", "no rows")]
    part_dicts: dict[str, dict[str, list[list[int]]]] = {}
    for name in (p for p in KE_PLANNERS if p in planners):
        for mode in ("rows", "bare"):
            c, d = breakdown_contender(name, scenario, inputs, mode)
            contenders.append(c)
            part_dicts[f"{name} ({mode})"] = d
    t0 = time.perf_counter()
    ns = measure(contenders, reps)
    measure_s = time.perf_counter() - t0

    rows: list[dict[str, Any]] = []
    by: dict[str, dict[str, Any]] = {}
    for c in contenders:
        if c.name.startswith("parts of "):
            continue
        r = {
            "name": c.name,
            "planner": c.planner,
            "mode": c.mode,
            **summarize(ns[c.name]),
            **{k: (dict(v) if isinstance(v, dict) else v) for k, v in c.info.items()},
        }
        rows.append(r)
        by[c.name] = r

    def med(key: str) -> float:
        return float(by[key]["median_us"]) if key in by else float("nan")

    pink = med("pink solve_ik (no rows)")
    f_rows, f_none = med("daqp floor (rows)"), med("daqp floor (no rows)")
    ratios = [
        ratio("ke-qp (rows) / pink (no rows)", med("ke-qp (rows)"), pink, "pink", 1 / 1.5),
        ratio(
            "ke-alm (rows) / ke-qp (rows)", med("ke-alm (rows)"), med("ke-qp (rows)"), "ke-qp", 5.0
        ),
        ratio(
            "ke-alm (bare) / ke-qp (bare)", med("ke-alm (bare)"), med("ke-qp (bare)"), "ke-qp", 5.0
        ),
        ratio("ke-qp (bare) / pink (no rows)", med("ke-qp (bare)"), pink, "pink"),
        ratio("ke-qp (rows) / daqp floor (rows)", med("ke-qp (rows)"), f_rows, "daqp floor"),
        ratio("ke-alm (rows) / daqp floor (rows)", med("ke-alm (rows)"), f_rows, "daqp floor"),
        ratio("ke-qp (bare) / daqp floor (no rows)", med("ke-qp (bare)"), f_none, "daqp floor"),
        ratio("ke-alm (bare) / daqp floor (no rows)", med("ke-alm (bare)"), f_none, "daqp floor"),
        ratio("pink / daqp floor (no rows)", pink, f_none, "daqp floor"),
        ratio(
            "wpinv (no rows) / ke-qp (no rows)",
            med("wpinv (no rows)"),
            med("ke-qp (no rows)"),
            "ke-qp",
        ),
        ratio(
            "pnn (no rows) / ke-qp (no rows)", med("pnn (no rows)"), med("ke-qp (no rows)"), "ke-qp"
        ),
    ]
    ratios = [q for q in ratios if np.isfinite(q["value"])]

    def p99(key: str) -> float:
        return float(by[key]["p99_us"]) if key in by else float("nan")

    targets = [
        target("ke-qp (bare) median µs [issue 2]", med("ke-qp (bare)"), 60.0),
        target("ke-alm (bare) median µs [issue 2]", med("ke-alm (bare)"), 300.0),
        target("ke-alm (bare) p99 µs [issue 2]", p99("ke-alm (bare)"), 1000.0),
        target("ke-qp (rows) median µs [full cycle]", med("ke-qp (rows)"), 60.0),
        target("ke-alm (rows) median µs [full cycle]", med("ke-alm (rows)"), 300.0),
        target("ke-alm (rows) p99 µs [full cycle]", p99("ke-alm (rows)"), 1000.0),
    ]
    targets = [t for t in targets if np.isfinite(t["value"])]
    breakdown = [
        {"name": key, "step_median_us": med(key), "median_us": summarize_parts(d, n, med(key))}
        for key, d in part_dicts.items()
    ]
    prof = profile_text("ke-alm", scenario, inputs) if profile else ""
    return {
        "bench": "planner",
        "config": {
            "scenario": scenario_name,
            "cycles": n,
            "repeats": reps,
            "dt": scenario.dt,
            "record_simulation_s": sim_s,
            "measure_s": measure_s,
        },
        "rows": rows,
        "ratios": ratios,
        "targets": targets,
        "breakdown": breakdown,
        "profile": prof,
    }


def print_report(res: dict[str, Any], out: Any = None) -> None:
    out = out or sys.stdout
    cfg = res["config"]
    print(
        f"planner cycle on {cfg['scenario']}: {cfg['cycles']} recorded cycles (Δt = "
        f"{cfg['dt']} s) x {cfg['repeats']} repeats, interleaved; median / p99 of each "
        "cycle's best repeat, raw p99 over all samples",
        file=out,
    )
    print(
        f"  {'contender':30s} {'median µs':>10s} {'p99 µs':>10s} {'raw p99':>10s}  notes", file=out
    )
    for r in res["rows"]:
        note = ""
        if "statuses" in r:
            note = ", ".join(f"{k} {v}" for k, v in sorted(r["statuses"].items()))
        elif "failures" in r:
            note = (
                f"qpsolvers/{r['solver']}, acceleration limit "
                f"{'on' if r['acceleration_limit'] else 'n/a'}, {r['failures']} failures"
            )
        elif "exit_flags" in r:
            flags = r["exit_flags"]
            note = "daqp exit flags " + ", ".join(f"{k}: {v}" for k, v in sorted(flags.items()))
        print(
            f"  {r['name']:30s} {r['median_us']:10.1f} {r['p99_us']:10.1f} "
            f"{r['raw_p99_us']:10.1f}  {note}",
            file=out,
        )
    print("\nratios (of medians)", file=out)
    for q in res["ratios"]:
        met = "" if q["met"] is None else ("  met" if q["met"] else "  MISSED")
        goal = "" if q["goal"] is None else f"  goal {q['goal']}"
        print(f"  {q['name']:40s} {q['value']:8.3f}{goal}{met}", file=out)
    print("\nabsolute targets (one core of this shared machine)", file=out)
    for t in res["targets"]:
        print(
            f"  {t['name']:40s} {t['value']:9.1f}  <= {t['limit']:.0f}  "
            f"{'met' if t['met'] else 'MISSED'}",
            file=out,
        )
    print_breakdown(res["breakdown"], out)
    if res.get("profile"):
        print("\ncProfile of ke-alm (rows) step, by own time:", file=out)
        print(res["profile"], file=out)


def print_breakdown(breakdown: Sequence[dict[str, Any]], out: Any) -> None:
    print(
        "\nwhere the time goes (median µs per part; record + rest = step median - parts)", file=out
    )
    names = [b["name"] for b in breakdown]
    print(f"  {'part':18s}" + "".join(f"{n:>16s}" for n in names), file=out)
    for part in PARTS:
        print(
            f"  {part:18s}" + "".join(f"{b['median_us'][part]:16.1f}" for b in breakdown), file=out
        )
    print(
        f"  {'= step (median)':18s}" + "".join(f"{b['step_median_us']:16.1f}" for b in breakdown),
        file=out,
    )


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help=f"{QUICK_CYCLES} cycles")
    ap.add_argument("--cycles", type=int, default=None, help=f"default {DEFAULT_CYCLES}")
    ap.add_argument("--scenario", default="bridge-i")
    ap.add_argument("--profile", action="store_true", help="cProfile listing of ke-alm step")
    ap.add_argument("--repeats", type=int, default=None, help="default 3 (quick: 2)")
    ap.add_argument("--json", type=Path, default=None, help="write the results as JSON")
    args = ap.parse_args(argv)
    res = run(args.quick, args.cycles, args.scenario, args.profile, args.repeats)
    print_report(res)
    if args.json:
        args.json.write_text(json.dumps(res, indent=1, default=str), encoding="utf-8")
    return res


if __name__ == "__main__":
    main()
