"""Regenerate the sample logs and their expected `birm compare --json` output.

    python sample_logs/generate.py            # rewrite sample_logs/ in place
    python sample_logs/generate.py --out DIR  # write a fresh set elsewhere (the drift test does)
    python sample_logs/generate.py --full --out DIR  # the same runs over the whole path

The committed logs are the first SAMPLE_CYCLES cycles of each run (the directory stays within
BUDGET_BYTES); `--full` runs every sample over the whole path P1–P4 (about 120 s, 30 MB in all).

Every log is made by the project's own simulator; see sample_logs/README.md for what each is for.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

from birm_logs.analysis import metric_spec

HERE = Path(__file__).resolve().parent

MACHINE_DEPENDENT_KEYS = (
    metric_spec.MACHINE_DEPENDENT_KEYS + metric_spec.PLAN_MACHINE_DEPENDENT_KEYS
)
"""Keys of `compare --json` that depend on the machine or the path, not on the run."""


SAMPLE_CYCLES = 1250
"""Cycles of a committed sample (25 s at Δt = 0.02 s: the start of the path P1 → P2)."""
BUDGET_BYTES = 8_000_000
"""The committed sample_logs/ directory stays within this (tests/test_sample_logs.py)."""


@dataclass(frozen=True)
class Sample:
    name: str
    scenario: str
    planner: str
    seed: int = 0
    drift_m: float | None = None
    cycles: int = SAMPLE_CYCLES
    truncate_fraction: float | None = None
    """Keep this fraction of the file's bytes (a log cut mid-chunk, for `birm recover`)."""


SAMPLES: tuple[Sample, ...] = (
    Sample("bridge-i.ke-alm", "bridge-i", "ke-alm"),
    Sample("bridge-i.ke-qp", "bridge-i", "ke-qp"),
    # long enough for Method (1)'s first acceleration violation (cycle 1744)
    Sample("bridge-i.wpinv", "bridge-i", "wpinv", cycles=1800),
    Sample("bridge-i.pnn", "bridge-i", "pnn"),
    *(Sample(f"bridge-ii.{p}", "bridge-ii", p) for p in ("ke-alm", "ke-qp", "wpinv", "pnn")),
    Sample("bridge-i.ke-alm.drift-0.2", "bridge-i", "ke-alm", seed=1, drift_m=0.2),
    Sample("bridge-i.ke-alm.truncated", "bridge-i", "ke-alm", truncate_fraction=0.55),
    # 15 s: the platform drifts from 5 s on, three re-plans (replan events, plan versions 1-4)
    Sample("bridge-i.ke-plan.drift-0.1", "bridge-i", "ke-plan", seed=1, drift_m=0.1, cycles=750),
)


def expected_compare(log: Path) -> dict[str, object]:
    from birm_logs.analysis.metrics import compare_metrics

    row = compare_metrics(log)
    row["log"] = log.name
    return row


def generate(out: Path, only: list[str] | None = None, *, full: bool = False) -> list[Path]:
    from birm_logs.io.recovery import recover
    from birm_logs.runs.recorded_runs import record_simulation
    from planner.world.scenario import load_scenario

    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for s in SAMPLES:
        if only and s.name not in only:
            continue
        path = out / f"{s.name}.mcap"
        record_simulation(
            load_scenario(s.scenario),
            s.planner,
            path,
            cycles=None if full else s.cycles,
            seed=s.seed,
            platform_drift_m=s.drift_m,
        )
        if s.truncate_fraction is not None:
            data = path.read_bytes()
            path.write_bytes(data[: int(len(data) * s.truncate_fraction)])
            recovered = out / f"{s.name}.recovered.mcap"
            recover(path, recovered)
            row = expected_compare(recovered)
            recovered.unlink()
        else:
            row = expected_compare(path)
        (out / f"{s.name}.compare.json").write_text(
            json.dumps(row, indent=2, sort_keys=True) + "\n"
        )
        written.append(path)
    return written


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE)
    parser.add_argument("--only", nargs="*", help="sample names to regenerate")
    parser.add_argument(
        "--full", action="store_true", help="whole-path runs (not for sample_logs/)"
    )
    args = parser.parse_args()
    if args.full and args.out.resolve() == HERE:
        parser.error("--full logs exceed the sample budget; write them elsewhere with --out DIR")
    for p in generate(args.out, args.only, full=args.full):
        print(f"{p} ({p.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
