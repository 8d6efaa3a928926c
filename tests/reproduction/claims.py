"""What of the paper's Sec. V reproduces: `python -m tests.reproduction.claims [--workers N]`.

Runs ke-alm (the paper's method as published), ke-qp (the same QP, daqp), wpinv (Method 1) and
pnn (Method 2) closed loop over the whole path under the project's assumptions (Bridge-I and
Bridge-II) and under each assumption that may flip a verdict (tests/reproduction/variants.py),
judges each claim of Sec. V from the `birm compare` metrics of the logs
(tests/reproduction/verdicts.py), prints the Markdown and writes it to
tests/reproduction/RESULTS.md (atomically: a failed run leaves the previous file intact).
"""

from __future__ import annotations

import cli  # noqa: F401  (sets one BLAS thread before numpy is first imported, as `birm` runs)

# isort: split
import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import birm_logs
from birm_logs.analysis.metrics import compare_metrics
from birm_logs.runs.recorded_runs import record_simulation
from tests.reproduction.variants import ALL_VARIANTS, PROJECT, Variant, build_scenario
from tests.reproduction.verdicts import (
    CLAIMS,
    METHOD_1,
    METHOD_2,
    OURS,
    OURS_REFERENCE,
    PLANNERS,
    Claim,
    Verdict,
)

RESULTS = Path(__file__).with_name("RESULTS.md")
COMMAND = "python -m tests.reproduction.claims"
SHORT = {OURS: "ke-alm", OURS_REFERENCE: "ke-qp", METHOD_1: "wpinv (M1)", METHOD_2: "pnn (M2)"}
N_JOINTS = 5

RunMetrics = dict[str, Any]
Results = Mapping[str, Mapping[str, RunMetrics]]
"""variant key -> planner -> metrics."""


def variant_by_key(key: str) -> Variant:
    for v in ALL_VARIANTS:
        if v.key == key:
            return v
    raise KeyError(f"no variant '{key}' (known: {', '.join(v.key for v in ALL_VARIANTS)})")


def run_one(
    variant_key: str,
    planner: str,
    log_dir: str,
    cycles: int | None = None,
    seed: int = 0,
    variant: Variant | None = None,
) -> RunMetrics:
    """One closed-loop run recorded to MCAP, and its metrics read back from the log."""
    v = variant if variant is not None else variant_by_key(variant_key)
    sc = build_scenario(v)
    path = Path(log_dir) / f"{v.key}__{planner}.mcap"
    t0 = time.perf_counter()
    record_simulation(sc, planner, path, cycles=cycles, seed=seed)
    m = compare_metrics(path)
    df = birm_logs.read_cycles(path)
    q = df[[f"q_{i}" for i in range(N_JOINTS)]].to_numpy()
    m["q_range"] = (q.max(axis=0) - q.min(axis=0)).tolist()
    m["q_min"] = q.min(axis=0).tolist()
    m["q_max"] = q.max(axis=0).tolist()
    m["wall_s"] = time.perf_counter() - t0
    m["variant"] = v.key
    return m


def run_all(
    variants: Sequence[Variant],
    log_dir: str,
    *,
    workers: int = 1,
    cycles: int | None = None,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
) -> dict[str, dict[str, RunMetrics]]:
    jobs = [(v.key, p) for v in variants for p in PLANNERS]
    out: dict[str, dict[str, RunMetrics]] = {v.key: {} for v in variants}

    def done(m: RunMetrics) -> None:
        out[m["variant"]][m["planner"]] = m
        if progress is not None:
            progress(f"{m['variant']:<14} {m['planner']:<7} {m['wall_s']:6.1f} s")

    if workers <= 1:
        by_key = {v.key: v for v in variants}
        for key, p in jobs:
            done(run_one(key, p, log_dir, cycles, seed, variant=by_key[key]))
    else:
        with ProcessPoolExecutor(workers) as ex:
            futures = [ex.submit(run_one, key, p, log_dir, cycles, seed) for key, p in jobs]
            for f in futures:
                done(f.result())
    return out


# ------------------------------------------------------------------------------ verdicts
@dataclass(frozen=True)
class Judged:
    claim: Claim
    variant: Variant
    ours: Verdict
    reference: Verdict
    """The same claim with ke-qp in place of ke-alm."""


def judge_all(variants: Sequence[Variant], results: Results) -> list[Judged]:
    return [
        Judged(
            c,
            v,
            c.judge(results[v.key], OURS),
            c.judge(results[v.key], OURS_REFERENCE),
        )
        for c in CLAIMS
        for v in variants
    ]


def _verdict_cell(j: Judged, project: Judged | None) -> str:
    s = f"**{j.ours.status}**"
    if project is not None and j.ours.status != project.ours.status:
        s += " ⇄"
    if j.reference.status != j.ours.status:
        s += f" (ke-qp: {j.reference.status})"
    return s


def verdict_table(variants: Sequence[Variant], judged: Sequence[Judged]) -> str:
    cell = {(j.claim.key, j.variant.key): j for j in judged}
    head = "| claim | " + " | ".join(v.label for v in variants) + " |"
    rule = "|---|" + "---|" * len(variants)
    rows = [head, rule]
    for c in CLAIMS:
        project = cell[(c.key, PROJECT.key)] if PROJECT in variants else None
        cells = [
            _verdict_cell(cell[(c.key, v.key)], None if v.base != PROJECT.base else project)
            for v in variants
        ]
        rows.append(f"| ({c.key}) {c.title} ({c.where}) | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def evidence_sections(variants: Sequence[Variant], judged: Sequence[Judged]) -> str:
    cell = {(j.claim.key, j.variant.key): j for j in judged}
    out: list[str] = []
    for c in CLAIMS:
        out.append(f"**({c.key}) {c.title}** ({c.where}): {c.quote}\n")
        project = cell.get((c.key, PROJECT.key))
        for v in variants:
            j = cell[(c.key, v.key)]
            flip = ""
            if project is not None and v.base == PROJECT.base and v is not PROJECT:
                flip = " — flips it" if j.ours.status != project.ours.status else " — no flip"
            ref = (
                ""
                if j.reference.status == j.ours.status
                else f" With ke-qp: **{j.reference.status}**, {j.reference.evidence}."
            )
            unmet = "; ".join(f"“{what}”" for what in j.ours.failed)
            unmet = f" Parts not met: {unmet}." if unmet else ""
            out.append(f"- {v.label}: **{j.ours.status}**{flip}. {j.ours.evidence}.{unmet}{ref}")
        out.append("")
    return "\n".join(out)


def metrics_table(variants: Sequence[Variant], results: Results) -> str:
    rows = [
        "| variant | planner | ∫K (J·s) | tracking rms / max (mm) | relaxed | "
        "pos. / vel. / accel. violations | accel. j2 | collisions | min clearance (mm) | "
        "q5 range (rad) | solve p50 (ms) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for v in variants:
        for p in PLANNERS:
            m = results[v.key][p]
            rows.append(
                f"| {v.label} | {SHORT[p]} | {m['kinetic_energy_integral']:.3f} | "
                f"{1e3 * m['tracking_error_rms']:.2f} / {1e3 * m['tracking_error_max']:.2f} | "
                f"{m['relaxed_cycles']} | {m['position_violations']} / "
                f"{m['velocity_violations']} / {m['acceleration_violations']} | "
                f"{m['acceleration_violations_1']} | {m['collision_cycles']} | "
                f"{1e3 * m['min_clearance']:.1f} | "
                f"[{m['q_min'][4]:.2f}, {m['q_max'][4]:.2f}] | "
                f"{1e3 * m['solve_time_p50']:.3f} |"
            )
    return "\n".join(rows)


def _commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=Path(__file__).parent,
            capture_output=True,
            text=True,
            check=True,
        )
        dirty = subprocess.run(
            [
                "git",
                "status",
                "--porcelain",
                "--",
                "planner",
                "birm_logs",
                *(f"tests/reproduction/{m}.py" for m in ("claims", "variants", "verdicts")),
            ],
            cwd=Path(__file__).parents[2],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        return out.stdout.strip() + (" (with uncommitted changes)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def render(
    variants: Sequence[Variant],
    results: Results,
    *,
    wall_s: float,
    cycles: int | None,
    seed: int,
    workers: int,
) -> str:
    judged = judge_all(variants, results)
    cyc = {v.key: results[v.key][OURS]["cycles"] for v in variants}
    length = "the whole path" if cycles is None else f"the first {cycles} cycles"
    changes = "\n".join(f"- **{v.label}** (`{v.key}`): {v.changes}." for v in variants)
    return f"""# What of the paper's Sec. V reproduces

Generated by `{COMMAND}` (do not edit by hand) at commit {_commit()},
{datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")}; {len(variants) * len(PLANNERS)} closed-loop
runs over {length} (Bridge-I {cyc.get(PROJECT.key, "-")} cycles), seed {seed}, no platform drift,
{workers} worker(s), {wall_s:.0f} s wall.

Each verdict is computed from the `birm compare` metrics of the runs' logs (and each joint's
measured motion range); "ours" is `ke-alm`, the paper's PHR-ALM planner as published. ⇄ marks a
verdict that differs from the project's Bridge-I one; "(ke-qp: …)" a verdict that differs when
the same QP is solved by daqp. Holds = every checkable part of the claim holds, partly = some
do, does not hold = none does (tests/reproduction/verdicts.py says which parts).

## Verdicts

{verdict_table(variants, judged)}

Variants (one assumption changed at a time from the project's, README "Assumptions"):

{changes}

## The numbers behind each verdict

{evidence_sections(variants, judged)}
## Measured metrics

{metrics_table(variants, results)}
"""


def write_atomic(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--workers", type=int, default=1, help="parallel runs (default 1)")
    ap.add_argument("--cycles", type=int, default=None, help="shorten every run (default: whole)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--variants",
        default=",".join(v.key for v in ALL_VARIANTS),
        help="comma-separated variant keys (default: all)",
    )
    ap.add_argument("-o", "--output", type=Path, default=RESULTS, help="Markdown file to write")
    ap.add_argument("--keep-logs", type=Path, default=None, help="keep the MCAP logs here")
    ns = ap.parse_args(argv)
    try:
        variants = [variant_by_key(k) for k in ns.variants.split(",") if k]
    except KeyError as exc:
        print(f"claims: error: {exc.args[0]}", file=sys.stderr)
        return 1
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="birm-claims-") as tmp:
        log_dir = ns.keep_logs if ns.keep_logs is not None else Path(tmp)
        log_dir.mkdir(parents=True, exist_ok=True)
        results = run_all(
            variants,
            str(log_dir),
            workers=ns.workers,
            cycles=ns.cycles,
            seed=ns.seed,
            progress=lambda s: print(s, file=sys.stderr, flush=True),
        )
    text = render(
        variants,
        results,
        wall_s=time.perf_counter() - t0,
        cycles=ns.cycles,
        seed=ns.seed,
        workers=ns.workers,
    )
    write_atomic(ns.output, text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
