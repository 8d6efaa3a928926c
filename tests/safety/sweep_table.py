"""The Markdown table of tests/safety/SWEEP.md from the results of `safety_cases` runs.

    python -m tests.safety.sweep_table RESULTS ...

Each RESULTS file is what `safety_cases --json` wrote (a JSON list) or its standard output
(one JSON object per line; other lines are skipped). One row per planner × scenario × drift
(the collision-row-free ke-alm runs get their own rows), in the order first seen.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path
from typing import Any


def load(paths: list[Path]) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    for path in paths:
        text = path.read_text(encoding="utf-8")
        if text.lstrip().startswith("["):
            out.extend(json.loads(text))
            continue
        out.extend(json.loads(line) for line in text.splitlines() if line.startswith("{"))
    return out


def _seeds(seeds: list[int]) -> str:
    seeds = sorted(seeds)
    if seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}–{seeds[-1]}" if len(seeds) > 1 else str(seeds[0])
    return ", ".join(map(str, seeds))


def rows(results: list[dict[str, Any]]) -> list[str]:
    groups: dict[tuple[str, str, float, bool], list[dict[str, Any]]] = {}
    for r in results:
        key = (r.get("planner", "ke-alm"), r["scenario"], float(r["drift_m"]), bool(r["rows"]))
        groups.setdefault(key, []).append(r)
    out = []
    for (planner, scenario, drift, has_rows), g in groups.items():
        name = planner if has_rows else f"{planner} (no rows)"
        err = [1e3 * r["tracking_error_max"] for r in g]
        viol = "/".join(
            str(sum(r[f"{k}_violations"] for r in g))
            for k in ("position", "velocity", "acceleration")
        )
        out.append(
            f"| {name} | {scenario} | {drift:.1f} | {len(g)} ({_seeds([r['seed'] for r in g])})"
            f" | {sum(r['collision_cycles'] > 0 for r in g)}"
            f" ({min(r['min_clearance'] for r in g):+.3f})"
            f" | {sum(r['relaxed_cycles'] for r in g)} | {viol}"
            f" | {sum(r['unflagged_acceleration_violations'] for r in g)}"
            f" | {max(err):.1f} / {statistics.median(err):.1f}"
            f" | {statistics.fmean(r['kinetic_energy_integral'] for r in g):.3f} |"
        )
    return out


HEADER = (
    "| planner | scenario | drift (m) | runs (seeds) | collided (min clearance, m) | relaxed cycles"
    " | pos/vel/acc violations | unflagged acc. | tracking max (mm), worst / median run"
    " | ∫K mean (J·s) |\n|---|---|---|---|---|---|---|---|---|---|"
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="+", type=Path)
    ns = ap.parse_args(argv)
    print(HEADER)
    for line in rows(load(ns.results)):
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
