"""The benchmark suite of issue 7, one command:

    python tests/benchmarks/run_all.py [--quick] [--only planner,logs] [--results PATH]

Runs every tests/benchmarks/bench_*.py in its own subprocess (one after the other: the machine
is shared and has 2 cores), prints one summary table of ratios against the baselines measured
in the same run, and writes tests/benchmarks/RESULTS.md (machine, command, table, details).
`--quick` uses reduced sizes and writes its results to a temporary file unless `--results` is
given, so it never overwrites the recorded full run.

A benchmark that accepts `--json PATH` (see `--help`) is read from that file, which holds
{"rows": [...], "ratios": [{"name", "value", "baseline", "goal", "met"}],
"targets": [{"name", "value", "limit", "met"}]}; for the others the printed table is parsed
(see PARSERS) and the full output is kept in RESULTS.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shlex
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
RESULTS = HERE / "RESULTS.md"
PACKAGES = (
    "birm",
    "numpy",
    "scipy",
    "pin",
    "coal",
    "daqp",
    "proxsuite",
    "pin-pink",
    "qpsolvers",
    "mcap",
    "mcap-protobuf-support",
    "protobuf",
    "zstandard",
    "pandas",
    "pyarrow",
    "matplotlib",
    "distributed",
    "foxglove-sdk",
    "foxglove-schemas-protobuf",
)

Row = dict[str, Any]


# ---------------------------------------------------------------------------- benchmarks
@dataclass
class Bench:
    key: str
    script: str
    what: str
    quick: list[str] = field(default_factory=list)
    full: list[str] = field(default_factory=list)
    timeout_s: float = 3 * 3600


BENCHES = (
    Bench(
        "planner",
        "bench_planner.py",
        "planner cycle vs pink solve_ik and a direct daqp call",
        ["--quick"],
        ["--profile"],
    ),
    Bench(
        "loop",
        "bench_loop.py",
        "whole closed loop (simulate / closed-loop replay) vs pink solve_ik and a direct daqp call",
        ["--quick"],
    ),
    Bench("distance", "bench_distance.py", "point/capsule-polytope distances vs coal", ["--quick"]),
    Bench("collision", "bench_collision.py", "collision rows", ["--quick"]),
    Bench(
        "logs",
        "bench_logs.py",
        "recorder, reader, file size vs plain mcap-protobuf",
        ["--quick", "--cycles", "20000", "--write-cycles", "5000", "--repeat", "1"],
    ),
    Bench(
        "read",
        "bench_read.py",
        "read_cycles_arrow (lz4 and zstd logs) vs decompression, + CRC-32, the plain decode loop",
        ["--quick"],
        ["--cycles", "100000"],
    ),
    Bench("fleet", "bench_fleet.py", "fleet replay/compare", ["--quick"]),
    Bench(
        "open_loop",
        "bench_open_loop.py",
        "open-loop replay: batched vs cycle by cycle, pink solve_ik, daqp floor",
        ["--quick"],
    ),
    Bench(
        "foxglove",
        "bench_foxglove.py",
        "recorder with/without Foxglove channels, live view with/without a client",
        ["--quick"],
    ),
    Bench("scale", "bench_scale.py", "compare/report time and memory vs log length", ["--quick"]),
)


def _help(script: Path) -> str:
    try:
        p = subprocess.run(
            [sys.executable, str(script), "--help"],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=ROOT,
            check=False,
        )
    except subprocess.TimeoutExpired:
        return ""
    return p.stdout if p.returncode == 0 else ""


def _supported(args: list[str], help_text: str) -> list[str]:
    """Keep only the options the script's --help mentions (with their values)."""
    out: list[str] = []
    i = 0
    while i < len(args):
        a = args[i]
        takes_value = i + 1 < len(args) and not args[i + 1].startswith("--")
        if re.search(rf"(^|\s|\[){re.escape(a)}\b", help_text):
            out += args[i : i + 2] if takes_value else [a]
        i += 2 if takes_value else 1
    return out


# ------------------------------------------------------------ parsers of printed tables
_NUM = r"([-+]?\d[\d,]*\.?\d*(?:[eE][-+]?\d+)?)"


def _f(s: str) -> float:
    return float(s.replace(",", ""))


def _ratio(
    name: str, value: float, baseline: str, goal: str | None = None, met: bool | None = None
) -> Row:
    return {"name": name, "value": value, "baseline": baseline, "goal": goal, "met": met}


def parse_distance(text: str) -> list[Row]:
    rows = []
    pat = re.compile(rf"^(\S.*?)\s+{_NUM}µ\s+{_NUM}µ\s+{_NUM}µ\s+{_NUM}µ\s+{_NUM}", re.M)
    for m in pat.finditer(text):
        ours, coal = _f(m.group(2)), _f(m.group(4))
        rows.append(
            _ratio(
                f"{m.group(1).strip()}: ours / coal",
                ours / coal if coal else float("nan"),
                f"coal ({coal:.2f} µs median)",
            )
        )
    return rows


def parse_logs(text: str) -> list[Row]:
    rows: list[Row] = []
    plain = re.search(rf"plain mcap_protobuf Writer loop\s*:\s*{_NUM}", text)
    if plain:
        base = _f(plain.group(1))
        for m in re.finditer(
            rf"^\s*(birm Recorder[^:]*?|flush every[^:]*?)\s*:\s*{_NUM} µs", text, re.M
        ):
            rows.append(
                _ratio(
                    f"write: {m.group(1).strip()} / plain writer",
                    _f(m.group(2)) / base,
                    f"plain mcap_protobuf writer ({base:.1f} µs/cycle)",
                    "<= 1",
                )
            )
            rows[-1]["met"] = bool(rows[-1]["value"] <= 1.0)
    read = re.search(rf"plain iter_decoded_messages loop\s*:\s*{_NUM}", text)
    if read:
        base = _f(read.group(1))
        for m in re.finditer(
            rf"^\s*(read_cycles[^:]*?|iter_cycles[^:]*?|parquet[^:]*?)"
            rf"\s*:\s*{_NUM} rows/s",
            text,
            re.M,
        ):
            rows.append(
                _ratio(
                    f"read: {m.group(1).strip()} time / plain decode loop",
                    base / _f(m.group(2)),
                    f"plain mcap_protobuf decode ({base:,.0f} rows/s)",
                )
            )
    size = re.search(
        rf"size:\s*{_NUM} B/cycle -> {_NUM} GB per hour.*?plain writer:\s*{_NUM}", text
    )
    if size:
        rows.append(
            _ratio(
                f"size: {_f(size.group(2)):.2f} GB/hour at 1 kHz, bytes/cycle vs plain writer",
                _f(size.group(1)) / _f(size.group(3)),
                f"plain writer ({_f(size.group(3)):.0f} B/cycle)",
            )
        )
    return rows


def parse_generic(text: str) -> list[Row]:
    """Lines like `name ... 1.23x` or `ratio = 1.23`: a best effort for unknown tables."""
    rows = []
    for m in re.finditer(rf"^\s*(\S[^\n]*?)\s*[:=(]\s*{_NUM}\s*x\b", text, re.M):
        rows.append(_ratio(m.group(1).strip(), _f(m.group(2)), "(see output)"))
    return rows


PARSERS: dict[str, Callable[[str], list[Row]]] = {
    "distance": parse_distance,
    "logs": parse_logs,
}


# ---------------------------------------------------------------------------- running
@dataclass
class Outcome:
    bench: Bench
    command: list[str]
    seconds: float
    returncode: int
    stdout: str
    stderr: str
    data: dict[str, Any] | None
    ratios: list[Row]
    targets: list[Row]


@dataclass
class Started:
    """A benchmark subprocess in flight."""

    bench: Bench
    command: list[str]
    proc: subprocess.Popen[str]
    json_path: Path | None
    t0: float


def start_bench(b: Bench, quick: bool) -> Started | None:
    script = HERE / b.script
    if not script.exists():
        return None
    help_text = _help(script)
    args = _supported(b.quick if quick else b.full, help_text)
    json_path = None
    if "--json" in help_text:
        fd, name = tempfile.mkstemp(prefix=f"bench-{b.key}-", suffix=".json")
        os.close(fd)
        json_path = Path(name)
        args += ["--json", str(json_path)]
    cmd = [sys.executable, str(script.relative_to(ROOT)), *args]
    print(f"\n=== {b.key}: {shlex.join(cmd[1:])}", flush=True)
    proc = subprocess.Popen(
        cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    return Started(b, cmd, proc, json_path, time.perf_counter())


def finish_bench(st: Started) -> Outcome:
    b = st.bench
    try:
        out, err = st.proc.communicate(
            timeout=max(1.0, b.timeout_s - (time.perf_counter() - st.t0))
        )
        rc = st.proc.returncode
    except subprocess.TimeoutExpired:
        st.proc.kill()
        out, err = st.proc.communicate()
        rc, err = -9, f"timeout after {b.timeout_s:.0f} s"
    seconds = time.perf_counter() - st.t0
    print(f"\n--- {b.key} ({seconds:.0f} s)\n{out}", end="", flush=True)
    if rc != 0:
        print(f"[{b.key}] exit {rc}: {(err.strip().splitlines() or [''])[-1]}", flush=True)
    data = None
    jp = st.json_path
    if jp is not None and jp.exists() and jp.stat().st_size:
        try:
            data = json.loads(jp.read_text(encoding="utf-8"))
        except json.JSONDecodeError:
            data = None
    if jp is not None and jp.exists():
        jp.unlink()
    if data is not None:
        ratios, targets = list(data.get("ratios", [])), list(data.get("targets", []))
    else:
        ratios, targets = PARSERS.get(b.key, parse_generic)(out), []
    return Outcome(b, st.command, seconds, rc, out, err, data, ratios, targets)


def run_bench(b: Bench, quick: bool) -> Outcome | None:
    st = start_bench(b, quick)
    return None if st is None else finish_bench(st)


# ---------------------------------------------------------------------------- machine
def _lscpu() -> dict[str, str]:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
    except OSError:
        return {}
    return {k.strip(): v.strip() for k, _, v in (ln.partition(":") for ln in out.splitlines())}


def machine() -> dict[str, str]:
    cpu = _lscpu()
    mem = ""
    try:
        with open("/proc/meminfo") as f:
            kb = int(f.readline().split()[1])
        mem = f"{kb / 2**20:.1f} GiB"
    except (OSError, ValueError, IndexError):
        pass
    versions = {}
    for pkg in PACKAGES:
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            continue
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=False,
        ).stdout.strip()
    except OSError:
        commit = ""
    return {
        "cpu": cpu.get("Model name", platform.processor() or "?"),
        "cores": f"{os.cpu_count()} logical ({cpu.get('Thread(s) per core', '?')} thread(s) "
        f"per core, {cpu.get('Socket(s)', '?')} socket(s))",
        "memory": mem,
        "os": f"{platform.system()} {platform.release()}",
        "python": f"{platform.python_implementation()} {platform.python_version()}",
        "packages": ", ".join(f"{k} {v}" for k, v in versions.items()),
        "commit": commit,
    }


# ---------------------------------------------------------------------------- tables
def _fmt(v: Any, digits: int = 3) -> str:
    if isinstance(v, float):
        if v != v:  # nan
            return "n/a"
        return f"{v:.{digits}g}" if abs(v) < 1e4 else f"{v:,.0f}"
    return "" if v is None else str(v)


def _status(met: bool | None) -> str:
    return "" if met is None else ("met" if met else "**missed**")


def summary_rows(outcomes: Sequence[Outcome]) -> list[list[str]]:
    rows = []
    for o in outcomes:
        if o.returncode != 0 and not o.ratios:
            rows.append([o.bench.key, f"failed (exit {o.returncode})", "", "", "", ""])
            continue
        for q in o.ratios:
            rows.append(
                [
                    o.bench.key,
                    q["name"],
                    _fmt(q["value"]),
                    str(q.get("baseline", "")),
                    str(q.get("goal") or ""),
                    _status(q.get("met")),
                ]
            )
        for t in o.targets:
            if isinstance(t.get("limit"), bool):
                rows.append(
                    [
                        o.bench.key,
                        t["name"],
                        str(t["value"]),
                        "check",
                        f"== {t['limit']}",
                        _status(t.get("met")),
                    ]
                )
                continue
            rows.append(
                [
                    o.bench.key,
                    t["name"],
                    _fmt(t["value"], 4),
                    "absolute",
                    f"<= {_fmt(t['limit'], 4)}",
                    _status(t.get("met")),
                ]
            )
    return rows


def md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in rows]
    return "\n".join(lines)


def text_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    w = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]
    fmt = "  ".join(f"{{:{n}}}" for n in w)
    return "\n".join(
        [fmt.format(*header), fmt.format(*("-" * n for n in w)), *(fmt.format(*r) for r in rows)]
    )


SUMMARY_HEADER = (
    "bench",
    "measure (ratios of medians)",
    "value",
    "baseline (same run)",
    "goal",
    "status",
)


def planner_details(data: dict[str, Any]) -> str:
    cfg = data["config"]
    rows = [
        [
            r["name"],
            _fmt(r["median_us"], 4),
            _fmt(r["p99_us"], 4),
            _fmt(r.get("raw_p99_us", float("nan")), 4),
        ]
        for r in data["rows"]
    ]
    parts = data.get("breakdown", [])
    out = [
        f"{cfg['cycles']} cycles of a recorded closed-loop `ke-qp` run on `{cfg['scenario']}` "
        f"(Δt = {cfg['dt']} s), {cfg['repeats']} repeats interleaved in blocks; median and p99 "
        "of each cycle's best repeat (preemption filtered), raw p99 over all samples.",
        "",
        md_table(("contender", "median µs", "p99 µs", "raw p99 µs"), rows),
    ]
    if parts:
        names = [b["name"] for b in parts]
        keys = list(parts[0]["median_us"])
        prow = [[k, *(_fmt(b["median_us"][k], 3) for b in parts)] for k in keys]
        prow.append(["= step (median)", *(_fmt(b["step_median_us"], 4) for b in parts)])
        out += [
            "",
            "Where the time goes (median µs per part; `record + rest` = step median − "
            "the parts' medians, so it also absorbs their skew):",
            "",
            md_table(("part", *names), prow),
        ]
    if data.get("profile"):
        out += [
            "",
            "<details><summary>cProfile of ke-alm (rows), by own time</summary>",
            "",
            "```",
            data["profile"].strip(),
            "```",
            "</details>",
        ]
    return "\n".join(out)


def scale_details(data: dict[str, Any]) -> str:
    rows = []
    for r in data["rows"]:
        if r.get("ok"):
            rows.append(
                [
                    r["task"],
                    f"{r['cycles']:,}",
                    _fmt(r["log_mb"], 4),
                    _fmt(r["seconds"], 4),
                    _fmt(r["us_per_cycle"], 4),
                    _fmt(r["peak_rss_mb"], 4),
                    _fmt(r["base_rss_mb"], 4),
                ]
            )
        else:
            rows.append(
                [
                    r["task"],
                    f"{r['cycles']:,}",
                    _fmt(r.get("log_mb"), 4),
                    f"failed: {r.get('error', '')}",
                    "",
                    "",
                    "",
                ]
            )
    return md_table(
        ("task", "cycles", "log MB", "seconds", "µs/cycle", "peak RSS MB", "RSS after imports MB"),
        rows,
    )


def loop_details(data: dict[str, Any]) -> str:
    cfg = data["config"]
    rows = []
    for r in data["rows"]:
        rec = r.get("recorder")
        rows.append(
            [
                r["name"],
                _fmt(r.get("mean_us", r["median_us"]), 4),
                _fmt(r["median_us"], 4),
                _fmt(r.get("p99_us", float("nan")), 4),
                _fmt(r.get("raw_p99_us", float("nan")), 4),
                _fmt(r["cycles_per_s"], 4),
                "" if rec is None else f"{_fmt(rec['median_us'], 3)} / {_fmt(rec['p99_us'], 3)}",
            ]
        )
    return "\n".join(
        [
            f"`simulate` on `{cfg['scenario']}` with collision rows, {cfg['cycles']} cycles, "
            f"{cfg['repeats']} repeats interleaved with the baselines; mean: the best repeat's "
            "time per cycle (ke-qp runs in compiled blocks: the gap before a block's first record "
            "holds the block); per cycle the best repeat (median and p99 of that; raw p99 over all "
            "samples); cycles/s = 1 / mean, one core. "
            "`drop`: a sink that keeps nothing; `log`: the MCAP Recorder as `birm simulate` uses "
            "it (its `write` time in the last column). pink and daqp run on the states of the "
            "recorded `ke-qp` run.",
            "",
            md_table(
                (
                    "loop",
                    "mean µs",
                    "median µs",
                    "p99 µs",
                    "raw p99 µs",
                    "cycles/s",
                    "Recorder.write median / p99 µs",
                ),
                rows,
            ),
        ]
    )


DETAILS: dict[str, Callable[[dict[str, Any]], str]] = {
    "loop": loop_details,
    "planner": planner_details,
    "scale": scale_details,
}


def results_markdown(
    outcomes: Sequence[Outcome],
    command: str,
    quick: bool,
    total_s: float,
    load_start: float | None = None,
) -> str:
    m = machine()
    load = f"{'?' if load_start is None else f'{load_start:.2f}'} / {os.getloadavg()[0]:.2f}"
    now = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    out = [
        "# Benchmark results" + (" (quick run)" if quick else ""),
        "",
        "Generated by `run_all.py` (everything above the hand-written notes at the end, which"
        " it keeps). Absolute times on this shared, noisy "
        "machine are indicative only: read the ratios, whose baselines were measured in the "
        "same run.",
        "",
        f"- command: `{command}` ({total_s / 60:.1f} min, {now}, commit {m['commit']})",
        f"- CPU: {m['cpu']}, {m['cores']}, {m['memory']} RAM",
        f"- OS: {m['os']}; Python: {m['python']}",
        f"- load average (1 min) at the start / end of the run: {load}, on "
        f"{os.cpu_count()} cores shared with other work",
        f"- packages: {m['packages']}",
        "",
        "## Summary",
        "",
        md_table(SUMMARY_HEADER, summary_rows(outcomes)),
    ]
    for o in outcomes:
        out += [
            "",
            f"## {o.bench.key}: {o.bench.what}",
            "",
            f"`{shlex.join(o.command[1:])}` — {o.seconds:.0f} s, exit {o.returncode}",
        ]
        if o.data is not None and o.bench.key in DETAILS:
            out += ["", DETAILS[o.bench.key](o.data)]
        else:
            out += ["", "```", o.stdout.strip() or "(no output)", "```"]
        if o.returncode != 0:
            tail = "\n".join(o.stderr.strip().splitlines()[-5:])
            out += ["", "stderr (last lines):", "", "```", tail, "```"]
    return "\n".join(out) + "\n"


NOTES_MARKER = "## Notes (hand-written, kept across runs)"


def kept_notes(path: Path) -> str:
    """The hand-written section at the end of an existing RESULTS.md (from NOTES_MARKER on)."""
    try:
        old = path.read_text(encoding="utf-8")
    except OSError:
        return ""
    i = old.find(NOTES_MARKER)
    return "" if i < 0 else "\n" + old[i:]


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="issue 7 benchmark suite")
    ap.add_argument("--quick", action="store_true", help="reduced sizes (minutes, not hours)")
    ap.add_argument(
        "--only", default="", help="comma-separated keys: " + ",".join(b.key for b in BENCHES)
    )
    ap.add_argument("--skip", default="", help="comma-separated keys to leave out")
    ap.add_argument(
        "--results",
        type=Path,
        default=None,
        help="Markdown output (default: tests/benchmarks/RESULTS.md; --quick: a temporary file)",
    )
    ap.add_argument(
        "--overlap-scale",
        action="store_true",
        help="start the scale benchmark (memory and growth ratios, long at 1M "
        "cycles) first and run the others meanwhile: about half the wall time on "
        "2 cores, at the price of sharing them",
    )
    args = ap.parse_args(argv)
    only = {s for s in args.only.split(",") if s}
    skip = {s for s in args.skip.split(",") if s}
    t0 = time.perf_counter()
    load_start = os.getloadavg()[0]
    chosen = [b for b in BENCHES if not ((only and b.key not in only) or b.key in skip)]
    early: dict[str, Started | None] = {}
    if args.overlap_scale:
        early = {b.key: start_bench(b, args.quick) for b in chosen if b.key == "scale"}
    outcomes = []
    for b in chosen:
        o = (
            finish_bench(st)
            if (st := early.get(b.key))
            else (None if b.key in early else run_bench(b, args.quick))
        )
        if o is None:
            print(f"\n=== {b.key}: {b.script} not present, skipped")
            continue
        outcomes.append(o)
    total = time.perf_counter() - t0
    print("\n=== summary (ratios of medians against baselines measured in this run)\n")
    print(text_table(SUMMARY_HEADER, summary_rows(outcomes)))
    command = "python tests/benchmarks/run_all.py" + (
        " " + shlex.join(argv or sys.argv[1:]) if (argv or sys.argv[1:]) else ""
    )
    target = args.results
    if target is None:
        target = (Path(tempfile.gettempdir()) / "birm-RESULTS-quick.md") if args.quick else RESULTS
    text = results_markdown(outcomes, command, args.quick, total, load_start)
    target.write_text(text + kept_notes(target), encoding="utf-8")
    print(f"\nresults written to {target}")
    return 0 if all(o.returncode == 0 for o in outcomes) else 1


if __name__ == "__main__":
    sys.exit(main())
