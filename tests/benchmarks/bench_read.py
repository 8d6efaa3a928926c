"""Reading a log into Arrow (`read_cycles_arrow`) against its floors, in one run: the
decompression of the log's chunks alone, decompression plus the CRC-32 a strict reader checks
(of all chunks, and of the chunks the reader opens plus the data-section CRC), and the plain
mcap-protobuf decode loop.

Run:  python tests/benchmarks/bench_read.py [--quick] [--cycles N] [--repeat R] [--json OUT]

Two logs: synthetic cycles (birm_logs.testing, 8 distance pairs, random values: they compress
poorly, an upper bound of the bytes per cycle) and a recorded closed-loop `ke-qp` run of
`bridge-i` (the Foxglove channels included, as every birm log carries them, in chunks of their
own that the reader leaves closed: the "needed chunks" floor is what it must decompress and
check; with zlib's CRC-32, as the floor was first measured, and with the one the reader uses,
ISA-L's). Each is written twice, with the recorder's default chunk compression (lz4: the
issue's target is read on these) and with zstd (``<name>.zstd.mcap``), the same cycles.
Decompression is the reader's: zstd into a new buffer (the reader reuses one, at the same speed),
lz4 into one buffer reused for
every chunk (birm_logs/mcap/lz4_frames.py). Times are the process's CPU time, best of the
repeats (the code is single-threaded: "per core").
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import zstandard
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_logs import birm_write, plain_read

import birm_logs
from birm_logs.analysis.cycle_table import clear_run_cache
from birm_logs.analysis.logged_model import logged_model
from birm_logs.analysis.measured_columns import clear_model_cache
from birm_logs.format.names import COMPRESSION, Compression
from birm_logs.io.log_file import LogFile
from birm_logs.io.log_reader import clear_kept, read_run
from birm_logs.io.log_reader import read_cycles_arrow as logged_cycles_arrow
from birm_logs.io.single_read import single_read
from birm_logs.mcap.crc import crc32 as reader_crc32
from birm_logs.mcap.lz4_frames import decompress_into
from birm_logs.mcap.reader import McapFile
from birm_logs.runs.recorded_runs import record_simulation
from birm_logs.testing import synthetic_cycles
from planner.world.scenario import load_scenario

TARGET_CYCLES_PER_S = 1_000_000.0
DECOMPRESS = "decompress"
"""Every chunk of the log decompressed (the Foxglove ones too), nothing checked."""
DECOMPRESS_CRC = "decompress + crc32"
NEEDED = "decompress + crc32, needed chunks"
"""The integrity floor of the strict reader: decompress and check the chunks it opens (those
holding the birm channels) and, when it leaves others closed, the file's data-section CRC."""
NEEDED_READER = "decompress + reader's crc32, needed"
"""The same floor with the CRC-32 the reader checks with (birm_logs/mcap/crc.py: ISA-L's where
installed), the floor of the reader as it is built."""
LOGGED = "logged columns only"
"""`birm_logs.io.log_reader.read_cycles_arrow`: the table of what the log holds, without the
columns the analysis derives per cycle (measured kinetic energy, tracking error, clearance:
forward kinematics, M(q) and capsule–polytope distances, birm_logs/analysis/measured_kernel.py)
that `birm_logs.read_cycles_arrow` adds."""
CHUNKS = "reader: chunks read + checked"
"""The strict reader's own chunk loop (birm_logs/io/single_read.py where the log's Foxglove
chunks are left closed, else `LogFile.chunk_contents`, cycles only, into reused buffers): the
floor as the reader does it, plus finding the messages in each chunk."""
PER_LOG = "per log: run model"
"""What a read costs once per log whatever its length: the run description, the logged URDF's
model and the obstacles' feature arrays (`logged_model`), in µs per cycle of this log."""
FIRST_READ = "read_cycles_arrow, first read"
"""`read_cycles_arrow` with what the process keeps forgotten (`clear_model_cache`,
`clear_run_cache`, `log_reader.clear_kept`): the first read of a log of its robot and
obstacles in a process, which parses the run description and builds the model."""
OTHER_LOG = "read_cycles_arrow, other log"
"""`read_cycles_arrow` with the kept run descriptions and summaries forgotten, the model kept:
a log of a robot and obstacles already read (a fleet's next log: its run description and its
summary are its own); the read_cycles_arrow row reads the same log again (all kept)."""
COMPRESSIONS = (COMPRESSION, *(c for c in Compression.ALL if c != COMPRESSION))
"""Each log is written with the default compression first, then with the others."""
BIRM_TOPICS = {"/birm/cycle", "/birm/names", "/birm/event"}
MESSAGE_RECORD = 9 + 22
"""An MCAP Message record's bytes before its data (opcode, length, channel, sequence, times)."""


def _cpu(fn: Callable[[], Any], repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        c0 = time.process_time()
        fn()
        best = min(best, time.process_time() - c0)
    return best


def _chunks(path: Path) -> list[Chunk]:
    with open(path, "rb") as f:
        return [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]


def _needed(path: Path, chunks: list[Chunk]) -> tuple[list[Chunk], bool]:
    """The chunks holding /birm/cycle, /birm/names or /birm/event (what the strict reader
    decompresses), and whether it skips others (and checks the data-section CRC instead)."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    wanted = {c.id for c in summary.channels.values() if c.topic in BIRM_TOPICS}
    order = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    keep = [
        c for c, ci in zip(chunks, order, strict=True) if wanted & set(ci.message_index_offsets)
    ]
    return keep, len(keep) < len(chunks)


def channel_bytes(path: Path, cycles: int) -> dict[str, float]:
    """Uncompressed bytes per cycle of each channel's Message records (header included)."""
    out: dict[str, float] = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            out[channel.topic] = out.get(channel.topic, 0.0) + MESSAGE_RECORD + len(message.data)
    return {k: v / cycles for k, v in sorted(out.items(), key=lambda kv: -kv[1])}


def _decoder(chunks: list[Chunk]) -> Callable[[Chunk], bytes | memoryview]:
    """A chunk's decompressed bytes, decompressed as the reader does (lz4: into one reused
    buffer; the bytes are valid until the next chunk)."""
    dz = zstandard.ZstdDecompressor()
    out = memoryview(bytearray(max((c.uncompressed_size for c in chunks), default=0)))

    def decode(c: Chunk) -> bytes | memoryview:
        if c.compression == Compression.ZSTD:
            return dz.decompress(c.data, max_output_size=c.uncompressed_size)  # type: ignore[no-any-return]
        into = out[: c.uncompressed_size]
        assert c.compression == Compression.LZ4 and decompress_into(memoryview(c.data), into)
        return into

    return decode


def measure(path: Path, repeat: int, plain: bool) -> dict[str, Any]:
    chunks = _chunks(path)
    n = len(birm_logs.read_cycles_arrow(path))
    raw = sum(c.uncompressed_size for c in chunks)
    decode = _decoder(chunks)

    def decompress() -> None:
        for c in chunks:
            decode(c)

    def decompress_crc() -> None:
        for c in chunks:
            zlib.crc32(decode(c))

    needed, skips = _needed(path, chunks)

    with McapFile(path) as f:
        footer = f.footer()
        assert footer is not None and (not skips or f.data_section_intact(footer))
        data_end = footer.summary_start - 13  # the DataEnd record: its CRC covers what is before

    def needed_with(crc: Callable[[bytes, int], int]) -> Callable[[], None]:
        def run() -> None:
            for c in needed:
                crc(decode(c), 0)
            if skips:  # the data-section CRC that vouches for the chunks left closed
                value = 0
                with open(path, "rb") as f:
                    for at in range(0, data_end, 8 << 20):
                        value = crc(f.read(min(8 << 20, data_end - at)), value)

        return run

    def arrow() -> None:
        birm_logs.read_cycles_arrow(path)

    def reader_chunks() -> None:
        with LogFile(path) as log:
            once = single_read(log)
            chunks = log.chunk_contents(cycles_only=True, reuse_buffers=True)
            for _ in chunks if once is None else once:
                pass

    def run_model() -> None:
        logged_model(read_run(path))

    def logged() -> None:
        logged_cycles_arrow(path)

    def first_read() -> None:
        clear_model_cache()
        clear_run_cache()
        clear_kept()
        birm_logs.read_cycles_arrow(path)

    def other_log() -> None:
        clear_run_cache()
        clear_kept(summaries_only=True)  # another log's summary is another's bytes
        birm_logs.read_cycles_arrow(path)

    row: dict[str, Any] = {
        "log": path.name,
        "compression": chunks[0].compression if chunks else "",
        "cycles": n,
        "file_mb": os.path.getsize(path) / 1e6,
        "bytes_per_cycle": raw / n,
    }
    row["needed_bytes_per_cycle"] = sum(c.uncompressed_size for c in needed) / n
    for name, fn in (
        (DECOMPRESS, decompress),
        (DECOMPRESS_CRC, decompress_crc),
        (NEEDED, needed_with(zlib.crc32)),
        (NEEDED_READER, needed_with(reader_crc32)),
        (CHUNKS, reader_chunks),
        (PER_LOG, run_model),
        (LOGGED, logged),
        ("read_cycles_arrow", arrow),
        (FIRST_READ, first_read),
        (OTHER_LOG, other_log),
    ):
        row[name] = _cpu(fn, repeat)
    if plain:
        row["plain decode loop"] = _cpu(lambda: plain_read(path), 1)
    row["decompress GB/s"] = raw / row[DECOMPRESS] / 1e9
    row["data section MB"] = data_end / 1e6
    row["bytes per cycle by channel"] = channel_bytes(path, n)
    return row


def run(cycles: int, sim_cycles: int, repeat: int) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="bench-read-") as tmp:
        records = list(synthetic_cycles(cycles, pairs=8))
        paths = []
        for name, write in (
            ("synthetic", lambda path, how: birm_write(
                path, records, flush_interval_s=float("inf"), compression=how
            )),
            ("bridge-i.ke-qp", lambda path, how: record_simulation(
                load_scenario("bridge-i"), "ke-qp", path, cycles=sim_cycles, compression=how
            )),
        ):  # fmt: skip
            for how in COMPRESSIONS:
                suffix = "" if how == COMPRESSION else f".{how}"
                paths.append(Path(tmp) / f"{name}{suffix}.mcap")
                write(paths[-1], how)
        load = [os.getloadavg()[0]]
        rows = [measure(path, repeat, plain=True) for path in paths]
        load.append(os.getloadavg()[0])
    ratios: list[dict[str, Any]] = []
    targets: list[dict[str, Any]] = []
    for r in rows:
        arrow = r["read_cycles_arrow"]
        for base in (
            DECOMPRESS,
            DECOMPRESS_CRC,
            NEEDED,
            NEEDED_READER,
            CHUNKS,
            LOGGED,
            "plain decode loop",
        ):
            if base in r:
                ratios.append(
                    {
                        "name": f"read {r['log']}: read_cycles_arrow / {base} (CPU time)",
                        "value": arrow / r[base],
                        "baseline": f"{base} ({r['cycles'] / r[base]:,.0f} cycles/s)",
                        "goal": None,
                        "met": None,
                    }
                )
        if r["compression"] != COMPRESSION:
            default = next(
                d for d in rows if d["log"] == r["log"].replace(f".{r['compression']}", "")
            )
            for key in ("read_cycles_arrow", NEEDED_READER):
                ratios.append(
                    {
                        "name": f"read {r['log']} / {default['log']}: {key} (CPU time)",
                        "value": r[key] / default[key],
                        "baseline": f"{key} of the {COMPRESSION} log",
                        "goal": None,
                        "met": None,
                    }
                )
            continue  # the target is read on the logs the recorder writes by default
        for key, what in (
            ("read_cycles_arrow", ""),
            (FIRST_READ, ", first read of its robot"),
            (OTHER_LOG, ", another log of a robot read"),
        ):
            us = r[key] / r["cycles"] * 1e6
            targets.append(
                {
                    "name": f"read {r['log']}: read_cycles_arrow{what} µs/cycle (CPU) "
                    "[issue 18: >= 1M cycles/s]",
                    "value": us,
                    "limit": 1e6 / TARGET_CYCLES_PER_S,
                    "met": bool(us <= 1e6 / TARGET_CYCLES_PER_S),
                }
            )
    return {
        "bench": "read",
        "config": {"repeat": repeat, "load_average": load},
        "rows": rows,
        "ratios": ratios,
        "targets": targets,
    }


def above_floor(r: dict[str, Any]) -> str:
    """Where read_cycles_arrow's time goes above its integrity floor, per cycle."""
    us = {k: v / r["cycles"] * 1e6 for k, v in r.items() if isinstance(v, float) and k != "file_mb"}
    floor, read, logged = us[NEEDED_READER], us["read_cycles_arrow"], us[LOGGED]
    return (
        f"  floor ({r['compression']} + the reader's CRC of the needed chunks, data-section CRC) "
        f"{floor:.2f} µs/cycle: read_cycles_arrow is {read / floor:.2f}x it, {read - floor:.2f}"
        f" µs above: the reader's chunk loop {us[CHUNKS] - floor:+.2f}, parsing and Arrow "
        f"{logged - us[CHUNKS]:.2f}, the measured columns and timestamps {read - logged:.2f} "
        f"(the same log read again: its run description and model kept; another log of the "
        f"robot reads at {us[OTHER_LOG]:.2f} µs/cycle, a first read at {us[FIRST_READ]:.2f}, "
        f"the per-log model alone {us[PER_LOG]:.2f}); 1 µs/cycle is {1 / floor:.2f}x the floor"
    )


def print_report(res: dict[str, Any]) -> None:
    load = res["config"]["load_average"]
    print(
        f"read into Arrow, CPU time best of {res['config']['repeat']}; load average "
        f"{load[0]:.2f} -> {load[1]:.2f} (2 cores shared)"
    )
    for r in res["rows"]:
        n = r["cycles"]
        print(
            f"\n{r['log']}: {n:,} cycles, {r['file_mb']:.1f} MB, "
            f"{r['bytes_per_cycle']:.0f} B/cycle uncompressed (all channels), "
            f"{r['needed_bytes_per_cycle']:.0f} in the chunks the reader opens; "
            f"{r['compression']} {r['decompress GB/s']:.2f} GB/s of output, data section "
            f"{r['data section MB']:.1f} MB"
        )
        for key in (
            DECOMPRESS,
            DECOMPRESS_CRC,
            NEEDED,
            NEEDED_READER,
            CHUNKS,
            PER_LOG,
            LOGGED,
            "read_cycles_arrow",
            FIRST_READ,
            OTHER_LOG,
            "plain decode loop",
        ):
            if key in r:
                print(
                    f"  {key:30s}: {n / r[key]:12,.0f} cycles/s  {r[key] / n * 1e6:8.3f} µs/cycle"
                    f"  (x{r[key] / r['read_cycles_arrow']:.3g} of read_cycles_arrow's time)"
                )
        print(above_floor(r))
        by_channel = ", ".join(f"{k} {v:.0f}" for k, v in r["bytes per cycle by channel"].items())
        print(f"  uncompressed bytes per cycle by channel: {by_channel}")
    print()
    for q in res["ratios"]:
        print(f"{q['name']}: {q['value']:.3g}")


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="20,000 synthetic, 1,500 recorded")
    ap.add_argument("--cycles", type=int, default=None, help="synthetic cycles (200,000)")
    ap.add_argument("--sim-cycles", type=int, default=None, help="recorded cycles (6,000)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None, help="write the results as JSON")
    args = ap.parse_args(argv)
    cycles = args.cycles or (20_000 if args.quick else 200_000)
    sim = args.sim_cycles or (1_500 if args.quick else 6_000)
    res = run(cycles, sim, args.repeat)
    print_report(res)
    if args.json is not None:
        args.json.write_text(json.dumps(res, indent=1), encoding="utf-8")
    return res


if __name__ == "__main__":
    main()
