"""Benchmark of birm_logs against the plain mcap-protobuf-support loops, in one run.

    python tests/benchmarks/bench_logs.py [--cycles 200000] [--pairs 8]

Prints: write µs/cycle (birm Recorder vs the plain mcap_protobuf Writer loop building a
cycle_pb2.Cycle per cycle), the cost of time flushing, read rows/s (read_cycles_arrow,
read_cycles, iter_cycles vs the plain ``iter_decoded_messages`` loop reading every field),
and file size per hour at 1 kHz. Synthetic cycles from birm_logs.testing (random values: the
size is an upper bound; smooth real trajectories compress better).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.writer import Writer as PbWriter

import birm_logs
from birm_logs.format.proto import cycle_pb2
from birm_logs.testing import synthetic_cycles, synthetic_run_info

STATUS = {"ok": 1, "relaxed": 2, "infeasible": 3, "error": 4}


def plain_write(path: Path, records: list) -> float:  # type: ignore[type-arg]
    t0 = time.perf_counter()
    with open(path, "wb") as f, PbWriter(f) as w:
        names: dict[str, int] = {}
        for r in records:
            m = cycle_pb2.Cycle(
                t=r.t,
                index=r.index,
                iterations=r.iterations,
                residual=r.residual,
                solve_time=r.solve_time,
                status=STATUS[r.status],
                kinetic_energy=r.kinetic_energy,
                min_clearance=r.min_clearance,
            )
            for name in (
                "q",
                "dq",
                "dq_cmd",
                "lower",
                "upper",
                "x",
                "x_ref",
                "xdot_ref",
                "xdot_task",
                "b",
                "distances",
                "base_pose",
            ):
                getattr(m, name).extend(getattr(r, name))
            m.a_rows.extend(r.a_rows.ravel())
            m.distance_points.extend(names.setdefault(p, len(names)) for p in r.distance_points)
            m.distance_obstacles.extend(
                names.setdefault(p, len(names)) for p in r.distance_obstacles
            )
            m.active.extend(r.active)
            w.write_message("/birm/cycle", m, log_time=int(r.t * 1e9), publish_time=int(r.t * 1e9))
    return time.perf_counter() - t0


def birm_write(path: Path, records: list, **kw: object) -> tuple[float, int]:  # type: ignore[type-arg]
    t0 = time.perf_counter()
    with birm_logs.Recorder(path, synthetic_run_info(), **kw) as rec:  # type: ignore[arg-type]
        for r in records:
            rec.write(r)
    return time.perf_counter() - t0, rec.flushes


def plain_read(path: Path) -> tuple[float, int]:
    t0 = time.perf_counter()
    rows = []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, _, m in reader.iter_decoded_messages(topics=["/birm/cycle"]):
            rows.append(
                (
                    m.t,
                    m.index,
                    list(m.q),
                    list(m.dq),
                    list(m.dq_cmd),
                    list(m.lower),
                    list(m.upper),
                    list(m.x),
                    list(m.x_ref),
                    list(m.xdot_ref),
                    list(m.xdot_task),
                    list(m.a_rows),
                    list(m.b),
                    list(m.distances),
                    list(m.distance_points),
                    list(m.distance_obstacles),
                    list(m.active),
                    m.iterations,
                    m.residual,
                    m.solve_time,
                    m.status,
                    m.kinetic_energy,
                    list(m.base_pose),
                    m.min_clearance,
                )
            )
    return time.perf_counter() - t0, len(rows)


def best(fn, repeat: int):  # type: ignore[no-untyped-def]
    return min((fn() for _ in range(repeat)), key=lambda x: x[0] if isinstance(x, tuple) else x)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cycles", type=int, default=200_000)
    ap.add_argument("--write-cycles", type=int, default=50_000)
    ap.add_argument("--pairs", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_logs_"))
    print(f"building {args.cycles} synthetic cycles ({args.pairs} distance pairs each)...")
    records = list(synthetic_cycles(args.cycles, pairs=args.pairs))
    wrec = records[: args.write_cycles]
    nw = len(wrec)

    # -- write ---------------------------------------------------------------------------
    t_plain = min(plain_write(tmp / "plain.mcap", wrec) for _ in range(args.repeat))
    t_birm, _ = best(lambda: birm_write(tmp / "w.mcap", wrec, flush_interval_s=1.0), args.repeat)
    t_noflush, _ = best(
        lambda: birm_write(tmp / "w.mcap", wrec, flush_interval_s=float("inf")), args.repeat
    )
    # a controller at 1 kHz closes a chunk every flush_interval/2; force that rate here with a
    # tiny chunk count: flush every 500 cycles like 1 kHz with flush_interval_s = 1.0
    t_sync, _ = best(
        lambda: birm_write(tmp / "w.mcap", wrec, background=False, flush_interval_s=1.0),
        args.repeat,
    )

    def every_500() -> float:
        t0 = time.perf_counter()
        with birm_logs.Recorder(
            tmp / "f.mcap", synthetic_run_info(), flush_interval_s=float("inf")
        ) as rec:
            for i, r in enumerate(wrec):
                rec.write(r)
                if i % 500 == 499:
                    rec.flush()
        return time.perf_counter() - t0

    t_500 = min(every_500() for _ in range(args.repeat))
    us = 1e6 / nw
    print(f"\nwrite ({nw} cycles, best of {args.repeat})")
    print(f"  plain mcap_protobuf Writer loop : {t_plain * us:7.2f} µs/cycle")
    print(
        f"  birm Recorder (flush 1 s)       : {t_birm * us:7.2f} µs/cycle  "
        f"({t_plain / t_birm:.2f}x faster)"
    )
    print(f"  birm Recorder, no time flush    : {t_noflush * us:7.2f} µs/cycle")
    print(f"  birm Recorder, no I/O thread    : {t_sync * us:7.2f} µs/cycle")
    print(
        f"  flush every 500 cycles (1 kHz)  : {t_500 * us:7.2f} µs/cycle  "
        f"(flush cost {(t_500 - t_noflush) * us:+.2f} µs/cycle)"
    )

    # -- read ----------------------------------------------------------------------------
    path = tmp / "r.mcap"
    birm_write(path, records, flush_interval_s=float("inf"))
    n = len(records)
    size = os.path.getsize(path)
    print(f"\nread ({n} cycles, {size / 1e6:.1f} MB, best of {args.repeat})")
    t_pr, rows = best(lambda: plain_read(path), max(1, args.repeat - 1))
    assert rows == n
    base = n / t_pr
    print(f"  plain iter_decoded_messages loop: {base:12,.0f} rows/s")
    for name, fn in (
        ("read_cycles_arrow", birm_logs.read_cycles_arrow),
        ("read_cycles (pandas)", birm_logs.read_cycles),
    ):

        def run(fn=fn) -> float:  # type: ignore[no-untyped-def]
            t0 = time.perf_counter()
            out = fn(path)
            assert len(out) == n
            return time.perf_counter() - t0

        t = min(run() for _ in range(args.repeat))
        print(f"  {name:32s}: {n / t:12,.0f} rows/s  ({n / t / base:5.1f}x)")
    t0 = time.perf_counter()
    k = sum(1 for _ in birm_logs.iter_cycles(path))
    t = time.perf_counter() - t0
    assert k == n
    print(f"  {'iter_cycles (CycleRecord)':32s}: {n / t:12,.0f} rows/s  ({n / t / base:5.1f}x)")
    try:  # an option measured, not used: rerun-sdk's Rust MCAP reader decoding to Arrow
        from rerun.chunk import McapReader

        t0 = time.perf_counter()
        reader = McapReader(path, decoders=["protobuf"], include_topic_regex=["^/birm/cycle$"])
        k = 0
        for chunk in reader.stream().to_chunks():
            rb = chunk.to_record_batch()
            if "birm.Cycle:message" in rb.schema.names:
                k += rb.num_rows
        t = time.perf_counter() - t0
        print(
            f"  {'rerun McapReader (Arrow chunks)':32s}: {k / t:12,.0f} rows/s  "
            f"({k / t / base:5.1f}x)"
        )
    except ImportError:
        pass
    pq = tmp / "r.parquet"
    birm_logs.export_parquet(path, pq)
    import pyarrow.parquet as papq

    t0 = time.perf_counter()
    papq.read_table(pq)
    t = time.perf_counter() - t0
    print(f"  {'parquet re-read':32s}: {n / t:12,.0f} rows/s  ({n / t / base:5.1f}x)")

    # -- size ----------------------------------------------------------------------------
    per_cycle = size / n
    print(
        f"\nsize: {per_cycle:.0f} B/cycle -> {per_cycle * 3600 * 1000 / 1e9:.2f} GB per hour "
        f"at 1 kHz (plain writer: {os.path.getsize(tmp / 'plain.mcap') / nw:.0f} B/cycle); "
        f"parquet {os.path.getsize(pq) / n:.0f} B/cycle"
    )


if __name__ == "__main__":
    main()
