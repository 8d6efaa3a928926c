"""Regenerate the sample logs and their expected `birm compare --json` output.

    python sample_logs/generate.py            # rewrite sample_logs/ in place
    python sample_logs/generate.py --out DIR  # write a fresh set elsewhere (the drift test does)

Every log is made by the project's own simulator; see sample_logs/README.md for what each is for.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent

MACHINE_DEPENDENT_KEYS = ("log", "solve_time_p50", "solve_time_p99", "solve_time_max")
"""Keys of `compare --json` that depend on the machine or the path, not on the run."""


@dataclass(frozen=True)
class Sample:
    name: str
    scenario: str
    planner: str
    seed: int = 0
    drift_m: float | None = None
    truncate_fraction: float | None = None
    """Keep this fraction of the file's bytes (a log cut mid-chunk, for `birm recover`)."""


SAMPLES: tuple[Sample, ...] = (
    *(Sample(f"bridge-i.{p}", "bridge-i", p) for p in ("ke-alm", "ke-qp", "wpinv", "pnn")),
    *(Sample(f"bridge-ii.{p}", "bridge-ii", p) for p in ("ke-alm", "ke-qp", "wpinv", "pnn")),
    Sample("bridge-i.ke-alm.drift-0.2", "bridge-i", "ke-alm", seed=1, drift_m=0.2),
    Sample("bridge-i.ke-alm.truncated", "bridge-i", "ke-alm", truncate_fraction=0.55),
)


def expected_compare(log: Path) -> dict[str, object]:
    from birm_logs.analysis.metrics import compare_metrics

    row = compare_metrics(log)
    row["log"] = log.name
    return row


def generate(out: Path, only: list[str] | None = None) -> list[Path]:
    from birm_logs.io.integrity import recover
    from birm_logs.runs.recorded_runs import record_simulation
    from planner.world.scenario import load_scenario

    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for s in SAMPLES:
        if only and s.name not in only:
            continue
        path = out / f"{s.name}.mcap"
        record_simulation(
            load_scenario(s.scenario), s.planner, path, seed=s.seed, platform_drift_m=s.drift_m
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
    args = parser.parse_args()
    for p in generate(args.out, args.only):
        print(f"{p} ({p.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
