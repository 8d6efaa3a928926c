"""Hostile inputs, built byte by byte from a sample log: zstd and lz4 bombs, forged indexes,
metadata that is deep, huge or meaningless (with a valid checksum), URDFs with a DTD, special
files, out-of-range and misspelt scenario values. `cases(folder)` writes them and returns the case
list that tests/hostile/test_hostile.py runs (and `python -m tests.hostile.table` tabulates).

The MCAP records are written here by hand (not by birm's writer) because a forger does not
follow the writer's rules: a chunk index may point at one chunk three times, a chunk may claim
1 GiB, a footer may point at no summary.
"""

from __future__ import annotations

import json
import os
import re
import struct
import subprocess
import sys
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path

import lz4.frame  # type: ignore[import-not-found]
import zstandard

from birm_logs.format.run_metadata import _checksum
from birm_logs.io.log_file import LogFile
from birm_logs.mcap.reader import OP_CHUNK, OP_MESSAGE, ChunkData, McapFile, chunk_records
from planner.world.scenario import builtin_scenario_text

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "sample_logs" / "bridge-i.ke-alm.mcap"
MAGIC = b"\x89MCAP0\r\n"
GIB = 1 << 30


@dataclass
class Case:
    """One hostile input and what must happen: exit `code` with `expect` (a regex) found in
    `stream`; on stderr that is the one line `birm: error: ...` (nothing else may be there)."""

    klass: str
    name: str
    argv: list[str]
    expect: str
    code: int = 1
    stream: str = "stderr"
    api: str = ""
    """A function of birm_logs called on argv instead of the CLI (the Python API)."""


def err(klass: str, name: str, argv: list[str], expect: str, api: str = "") -> Case:
    return Case(klass, name, argv, expect, api=api)


def out(klass: str, name: str, argv: list[str], expect: str, code: int, api: str = "") -> Case:
    return Case(klass, name, argv, expect, code, "stdout", api)


# ----------------------------------------------------------------------------- raw records
def _rec(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def _str(x: str) -> bytes:
    b = x.encode()
    return struct.pack("<I", len(b)) + b


def _map(d: dict[str, str]) -> bytes:
    body = b"".join(_str(k) + _str(v) for k, v in d.items())
    return struct.pack("<I", len(body)) + body


@dataclass
class RawChunk:
    start: int
    end: int
    usize: int
    compressed: bytes
    crc: int = 0
    compression: str = "zstd"

    def body(self) -> bytes:
        return (
            struct.pack("<QQQI", self.start, self.end, self.usize, self.crc)
            + _str(self.compression)
            + struct.pack("<Q", len(self.compressed))
            + self.compressed
        )


@dataclass
class Base:
    """What is taken from the sample log: its chunks (decompressed), schemas and channels as
    raw record bodies, the birm.run items and the attachments."""

    chunks: list[tuple[int, int, bytes]] = field(default_factory=list)
    schema_bodies: list[bytes] = field(default_factory=list)
    channel_bodies: list[bytes] = field(default_factory=list)
    run: dict[str, str] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    cycle_channel: int = 0

    def cycles_in(self, data: bytes) -> int:
        return sum(
            1
            for op, a, _b in chunk_records(ChunkData(0, data, 0, 0), SAMPLE)
            if op == OP_MESSAGE and struct.unpack_from("<H", data, a)[0] == self.cycle_channel
        )


def load_base(n_chunks: int = 3) -> Base:
    base = Base()
    with LogFile(SAMPLE) as log:
        base.run, base.attachments = log.run_records()  # type: ignore[assignment]
        base.cycle_channel = log.cycle_channel
        assert log.summary is not None
        for ci in sorted(log.summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[:n_chunks]:
            cd = log.f.chunk(ci)
            base.chunks.append((cd.message_start_time, cd.message_end_time, cd.data))
    with McapFile(SAMPLE) as f:
        footer = f.footer()
        assert footer is not None
        start = footer.summary_start
        data = f.read_at(start, f.size - 8 - 29 - start)
    p = 0
    while p < len(data):
        op, ln = struct.unpack_from("<BQ", data, p)
        body = data[p + 9 : p + 9 + ln]
        if op == 3:
            base.schema_bodies.append(body)
        elif op == 4:
            base.channel_bodies.append(body)
        p += 9 + ln
    return base


def real_chunk(start: int, end: int, data: bytes) -> RawChunk:
    return RawChunk(start, end, len(data), zstandard.compress(data), zlib.crc32(data))


def with_checksum(items: dict[str, str]) -> dict[str, str]:
    out = {k: v for k, v in items.items() if k != "checksum"}
    out["checksum"] = _checksum(out)
    return out


def write_mcap(
    path: Path,
    base: Base,
    chunks: list[RawChunk],
    *,
    run: dict[str, str] | None = None,
    attachments: dict[str, bytes] | None = None,
    summary: bool = True,
    index_order: list[int] | None = None,
) -> Path:
    """A log of `chunks`, the run record and attachments; with a summary (schemas, channels,
    chunk indexes in `index_order`, metadata and attachment indexes) or without one."""
    out = bytearray(MAGIC + _rec(1, _str("") + _str("birm-hostile")))
    chunk_at: list[tuple[int, int]] = []
    for c in chunks:
        rec = _rec(OP_CHUNK, c.body())
        chunk_at.append((len(out), len(rec)))
        out += rec
    meta_body = _str("birm.run") + _map(with_checksum(run if run is not None else base.run))
    meta_at = (len(out), 9 + len(meta_body))
    out += _rec(12, meta_body)
    att_at = []
    for name, data in (attachments if attachments is not None else base.attachments).items():
        media = "application/xml" if name.endswith(".urdf") else "application/toml"
        body = struct.pack("<QQ", 0, 0) + _str(name) + _str(media)
        body += struct.pack("<Q", len(data)) + data
        body += struct.pack("<I", zlib.crc32(body))
        att_at.append((len(out), 9 + len(body), name, media, len(data)))
        out += _rec(9, body)
    out += _rec(15, struct.pack("<I", 0))
    summary_start = 0
    if summary:
        summary_start = len(out)
        for b in base.schema_bodies:
            out += _rec(3, b)
        for b in base.channel_bodies:
            out += _rec(4, b)
        for i in index_order if index_order is not None else range(len(chunks)):
            c, (off, ln) = chunks[i], chunk_at[i]
            body = struct.pack("<QQQQ", c.start, c.end, off, ln) + struct.pack("<I", 0)
            body += struct.pack("<Q", 0) + _str("zstd")
            body += struct.pack("<QQ", len(c.compressed), c.usize)
            out += _rec(8, body)
        out += _rec(13, struct.pack("<QQ", *meta_at) + _str("birm.run"))
        for off, ln, name, media, size in att_at:
            body = struct.pack("<QQQQQ", off, ln, 0, 0, size) + _str(name) + _str(media)
            out += _rec(10, body)
    out += _rec(2, struct.pack("<QQI", summary_start, 0, 0)) + MAGIC
    path.write_bytes(bytes(out))
    return path


# ----------------------------------------------------------------------------- bombs
def zeros_bomb(usize: int) -> bytes:
    """A zstd frame of `usize` bytes: one record of an opcode birm ignores (0x80) spanning the
    whole chunk, so the reader meets one record, not millions. Declares its content size."""
    head = struct.pack("<BQ", 0x80, usize - 9)
    cctx = zstandard.ZstdCompressor(level=3)
    chunker = cctx.chunker(size=usize, chunk_size=1 << 20)
    parts = list(chunker.compress(head))
    block = bytes(1 << 24)
    left = usize - len(head)
    while left:
        n = min(left, len(block))
        parts += list(chunker.compress(block[:n]))
        left -= n
    parts += list(chunker.finish())
    return b"".join(parts)


# ----------------------------------------------------------------------------- cases
def lz4_bomb(inflated: int) -> bytes:
    """An lz4 frame of ``inflated`` zero bytes that does not say its content size (the frame
    format lets it), so only decompressing it shows how far it inflates: 1 GiB is 4.4 MB."""
    compressor = lz4.frame.LZ4FrameCompressor()
    parts = [compressor.begin()]
    block = bytes(1 << 24)
    for _ in range(inflated // len(block)):
        parts.append(compressor.compress(block))
    parts.append(compressor.flush())
    return b"".join(parts)


def _birm(*args: object) -> list[str]:
    return [str(a) for a in args]


def log_cases(folder: Path, base: Base) -> list[Case]:
    real = [real_chunk(*c) for c in base.chunks]
    t_end = base.chunks[-1][1]
    n0 = base.cycles_in(base.chunks[0][2])
    cases: list[Case] = []
    k = "decompression bomb"

    # 1 GiB from about 40 kB, with and without a summary, one and two of them
    gib = zeros_bomb(GIB)
    bomb = RawChunk(t_end + 1, t_end + 2, GIB, gib)
    bomb2 = RawChunk(t_end + 3, t_end + 4, GIB, gib)
    for name, chunks, summary in (
        ("bomb-summary", [real[0], bomb], True),
        ("bomb-nosummary", [real[0], bomb], False),
        ("bomb2-nosummary", [real[0], bomb, bomb2], False),
    ):
        p = write_mcap(folder / f"{name}.mcap", base, chunks, summary=summary)
        lost = rf"{n0} readable cycles(.|\n)*would inflate"
        cases.append(out(k, f"{name}: check", _birm("check", p), lost, 1))
        cases.append(out(k, f"{name}: info", _birm("info", p), r"readable(.|\n)*would inflate", 0))
        cases.append(err(k, f"{name}: read_cycles", [str(p)], "would inflate", "read_cycles"))
        cases.append(err(k, f"{name}: compare", _birm("compare", p), "would inflate"))
    # 20 chunks of 60 MiB each (under the floor, so each is inflated): 1.2 GiB if all were held
    # at once, as the reader did for a log without summary
    mid = zeros_bomb(60 << 20)
    many = [real[0]] + [
        RawChunk(t_end + 1 + 2 * i, t_end + 2 + 2 * i, 60 << 20, mid) for i in range(20)
    ]
    p = write_mcap(folder / "inflate-20x60MiB.mcap", base, many, summary=False)
    name = "20 chunks of 60 MiB, no summary"
    cases.append(out(k, f"{name}: check", _birm("check", p), rf"{n0} cycles, .*clean", 0))
    # an lz4 frame that does not say its content size, in a chunk that declares 1 MiB: only
    # inflating it shows that it is 1 GiB (the reader stops 1 byte past the declared size)
    lz4_gib = RawChunk(t_end + 1, t_end + 2, 1 << 20, lz4_bomb(GIB), compression="lz4")
    for summary in (True, False):
        name = f"lz4 bomb ({'with' if summary else 'no'} summary)"
        p = write_mcap(
            folder / f"lz4-bomb-{summary}.mcap", base, [real[0], lz4_gib], summary=summary
        )
        lost = rf"{n0} readable cycles(.|\n)*decompresses to more than its"
        cases.append(out(k, f"{name}: check", _birm("check", p), lost, 1))
        cases.append(err(k, f"{name}: read_cycles", [str(p)], "more than its", "read_cycles"))
        cases.append(err(k, f"{name}: compare", _birm("compare", p), "more than its"))

    k = "forged index"
    p = write_mcap(folder / "index-3x.mcap", base, real[:1], index_order=[0, 0, 0])
    cases.append(err(k, "a chunk listed 3 times: read_cycles", [str(p)], "twice", "read_cycles"))
    cases.append(err(k, "a chunk listed 3 times: iter_cycles", [str(p)], "twice", "iter_cycles"))
    cases.append(out(k, "a chunk listed 3 times: check", _birm("check", p), "twice", 1))
    # a chunk stored twice is what the file says (a writer may write one cycle twice): both
    # copies are returned, and check names the repeated indexes
    for summary in (True, False):
        name = f"a chunk stored twice ({'with' if summary else 'no'} summary)"
        p = write_mcap(folder / f"copy-{summary}.mcap", base, [real[0], real[0]], summary=summary)
        cases.append(out(k, f"{name}: read_cycles", [str(p)], rf"^{2 * n0}$", 0, "read_cycles"))
        cases.append(out(k, f"{name}: check", _birm("check", p), "index not increasing", 1))
    p = write_mcap(folder / "index-dup.mcap", base, real, index_order=[0, 1, 1, 2])
    export = _birm("export", p, "-o", folder / "dup.parquet")
    cases.append(err(k, "chunk 2 of 3 listed twice: export", export, "twice"))
    cases.append(err(k, "chunk 2 of 3 listed twice: compare", _birm("compare", p), "twice"))

    k = "damaged log counts"
    broken = bytearray(real[1].compressed)
    broken[len(broken) // 2] ^= 0xFF
    # the chunk keeps its CRC: a flipped byte that zstd still inflates is caught by it
    bad = [
        real[0],
        RawChunk(real[1].start, real[1].end, real[1].usize, bytes(broken), real[1].crc),
        real[2],
    ]
    p = write_mcap(folder / "bad-1-of-3.mcap", base, bad)
    readable = n0 + base.cycles_in(base.chunks[2][2])
    first_lost = n0  # the sample's indexes start at 0
    last_lost = n0 + base.cycles_in(base.chunks[1][2]) - 1
    lost = rf"{readable} readable cycles(.|\n)*cycle indexes {first_lost}\.\.{last_lost} lost"
    cases.append(out(k, "1 bad chunk of 3: check", _birm("check", p), lost, 1))
    cases.append(out(k, "1 bad chunk of 3: info", _birm("info", p), rf"{readable} readable", 0))

    def meta(klass: str, name: str, expect: str, every: bool = False, **items: str) -> None:
        """check, report and view (`every`: also info, compare, export and read_run) on a log
        whose birm.run holds `items` (checksum valid)."""
        slug = re.sub(r"\W+", "-", name).strip("-")
        p = write_mcap(folder / f"{slug}.mcap", base, real[:1], run={**base.run, **items})
        cases.append(out(klass, f"{name}: check", _birm("check", p), f"run: .*{expect}", 1))
        cmds = [["report", "-o", folder / f"{slug}-report"], ["view", "--save", folder / "m.rrd"]]
        if every:
            cmds += [["info"], ["compare"], ["export", "-o", folder / f"{slug}.parquet"]]
            cases.append(err(klass, f"{name}: read_run", [str(p)], expect, "read_run"))
        for cmd in cmds:
            cases.append(err(klass, f"{name}: {cmd[0]}", _birm(cmd[0], p, *cmd[1:]), expect))

    k = "deep/huge metadata"
    meta(
        k, "limits nested 200,000 deep", "nested deeper", True, limits="[" * 200_000 + "]" * 200_000
    )
    meta(
        k,
        "settings nested 50,000 deep",
        "nested deeper",
        settings='{"a":' * 50_000 + "1" + "}" * 50_000,
    )
    many_obs = [{"name": f"o{i}", "vertices": [[0, 0, i]]} for i in range(300_000)]
    meta(k, "300,000 obstacles (10 MB)", "over the limit", obstacles=json.dumps(many_obs))
    k = "huge obstacle lists"
    obs = [{"name": f"o{i}", "vertices": [[0, 0, i]] * 4} for i in range(5_000)]
    meta(k, "5,000 obstacles", r"limit of 100\b", True, obstacles=json.dumps(obs))
    obs = [{"name": "o", "vertices": [[0, 0, i] for i in range(5_000)]}]
    meta(k, "an obstacle of 5,000 vertices", r"limit of 200\b", obstacles=json.dumps(obs))
    k = "meaningless metadata"
    strings = json.dumps({key: ["a"] * 5 for key in ("q_min", "q_max", "dq_max", "ddq_max")})
    meta(k, "limits {}", "limits must be", True, limits="{}")
    meta(k, "limits of strings", "must be a number", limits=strings)
    meta(k, "dt = 0", "dt must lie in", dt="0")
    meta(k, "dt = fast", "dt is not a number", dt="fast")
    meta(k, "d_s = nan", "d_s must be a finite", d_s="nan")
    meta(k, "obstacles {}", "obstacles must be a JSON list", obstacles="{}")
    meta(k, "settings [1]", "settings must be a JSON object", settings="[1]")

    k = "URDF attachment"
    ents = "".join(f'<!ENTITY {chr(98 + i)} "{f"&{chr(97 + i)};" * 10}">' for i in range(8))
    laughs = f'<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaaaaaaaa">{ents}]><robot>&i;</robot>'
    for name, urdf, expect in (
        ("urdf-dtd", laughs.encode(), "DTD"),
        ("urdf-5MiB", b"<robot>" + b" " * (5 << 20) + b"</robot>", "larger than the limit"),
    ):
        atts = {**base.attachments, "robot.urdf": urdf}
        p = write_mcap(folder / f"{name}.mcap", base, real[:1], attachments=atts)
        cases.append(out(k, f"{name}: check", _birm("check", p), f"run: .*{expect}", 1))
        for cmd in (
            ["report", "-o", folder / f"{name}-report"],
            ["view", "--save", folder / "u.rrd"],
        ):
            cases.append(err(k, f"{name}: {cmd[0]}", _birm(cmd[0], p, *cmd[1:]), expect))
    return cases


def scenario_cases(folder: Path) -> list[Case]:
    text = builtin_scenario_text("bridge-i")
    mcap = folder / "out.mcap"
    cases: list[Case] = []

    def edit(klass: str, name: str, old: str, new: str, expect: str) -> None:
        assert old in text, old
        p = folder / f"scenario-{len(cases)}.toml"
        p.write_text(text.replace(old, new, 1))
        cases.append(err(klass, name, _birm("simulate", p, "-o", mcap, "--cycles", 2), expect))

    k = "huge obstacle lists"
    for name, members in (
        ("a scenario of 150 members", 150),
        ("a scenario member of 500 vertices", 1),
    ):
        n = 500 if members == 1 else 4
        pts = ", ".join(f"[{i % 2}, {(i // 2) % 2}, {i // 4}]" for i in range(n))
        extra = "".join(
            f'\n[[bridge.members]]\nname = "m{i}"\nvertices = [{pts}]\n' for i in range(members)
        )
        p = folder / f"members-{members}.toml"
        p.write_text(text + extra)
        expect = r"bridge.members': has 150 entries" if members > 1 else r"members\[0\].vertices"
        cases.append(err(k, name, _birm("simulate", p, "-o", mcap, "--cycles", 2), expect))

    k = "special files as URDF"
    fifo = folder / "fifo.urdf"
    os.mkfifo(fifo)
    big = folder / "big.urdf"
    big.write_bytes(b"<robot>" + b" " * (5 << 20) + b"</robot>")
    dtd = folder / "dtd.urdf"
    dtd.write_text('<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "b">]><robot name="r">&a;</robot>')
    for name, target, expect in (
        ("urdf = /dev/zero", "/dev/zero", "not a regular file"),
        ("urdf = a FIFO", str(fifo), "not a regular file"),
        ("urdf = a directory", str(folder), "not a regular file"),
        ("urdf of 5 MiB", str(big), "larger than the limit"),
        ("urdf with a DTD", str(dtd), "DTD"),
    ):
        edit(k, name, 'urdf = "builtin:birm"', f'urdf = "{target}"', expect)
    sfifo = folder / "scenario-fifo.toml"
    os.mkfifo(sfifo)
    for name, target in (("scenario = /dev/zero", "/dev/zero"), ("scenario = a FIFO", sfifo)):
        cases.append(err(k, name, _birm("simulate", target, "-o", mcap), "not a regular file"))

    k = "out-of-range scenario values"
    for name, old, new, expect in (
        ("dt = 1e300", "dt = 0.02", "dt = 1e300", r"'dt': must lie in"),
        ("dt = 1e-300", "dt = 0.02", "dt = 1e-300", r"'dt': must lie in"),
        ("dt = 0", "dt = 0.02", "dt = 0", r"'dt': must lie in"),
        ("dt = nan", "dt = 0.02", "dt = nan", r"'dt': must be a finite"),
        (
            "durations = [30, 1e300, 30]",
            "durations = [30.0, 60.0, 30.0]",
            "durations = [30, 1e300, 30]",
            r"path.durations\[1\]",
        ),
        (
            "a path of 6e7 cycles",
            "durations = [30.0, 60.0, 30.0]",
            "durations = [300000.0, 600000.0, 300000.0]",
            "limit of 5,000,000",
        ),
        ("kp = -1", "kp = 2.0", "kp = -1.0", "controller.kp"),
        (
            'braking_bounds = "false"',
            "braking_bounds = true",
            'braking_bounds = "false"',
            "TOML boolean",
        ),
        ("feature_rows = 1", "feature_rows = true", "feature_rows = 1", "TOML boolean"),
        ("d_s = 1e9", "d_s = 0.05", "d_s = 1e9", "safety.d_s"),
        (
            "ddq_max[0] = 1e308",
            "ddq_max = [0.0043633231,",
            "ddq_max = [1e308,",
            r"limits.ddq_max\[0\]",
        ),
        (
            "drift_heading_rad = 10",
            "drift_heading_rad = 0.0",
            "drift_heading_rad = 10.0",
            "drift_heading_rad",
        ),
        ("girder depth = 1e20", "depth = 2.0", "depth = 1e20", r"bridge.girders\[0\].depth"),
    ):
        edit(k, name, old, new, expect)
    for name, extra, expect in (
        ("--cycles 10^12", ["--cycles", str(10**12)], r"cycles: must be a whole number in 1\.\."),
        ("--seed -5", ["--seed", "-5"], "seed: must be a whole number"),
        ("--seed 2^40", ["--seed", str(2**40)], "seed: must be a whole number"),
    ):
        cases.append(err(k, name, _birm("simulate", "bridge-i", "-o", mcap, *extra), expect))

    k = "unknown keys"
    for name, old, new, expect in (
        (
            "[[bridge.girder]] (a typo)",
            "[[bridge.girders]]      # B3",
            "[[bridge.girder]]      # B3",
            "did you mean 'girders'",
        ),
        ("[platfrom]", "[platform]", "[platfrom]", "did you mean 'platform'"),
        ("controller.kpp", "kp = 2.0", "kpp = 2.0", "did you mean 'kp'"),
        ("safety.influnce", "influence = 0.8", "influnce = 0.8", "did you mean 'influence'"),
        ("girder key hieght", "depth = 2.0", "hieght = 2.0", r"girders\[0\]\.hieght"),
        (
            "a box-girder key on a slab bridge",
            "deck_thickness = 0.3",
            "deck_thickness = 0.3\nweb_run = 0.5",
            "not a key of a bridge of type 'slab-on-girder'",
        ),
        ("top-level dtt", "dt = 0.02", "dt = 0.02\ndtt = 0.01", "did you mean 'dt'"),
    ):
        edit(k, name, old, new, expect)
    return cases


def cases(folder: Path) -> list[Case]:
    folder.mkdir(parents=True, exist_ok=True)
    return log_cases(folder, load_base()) + scenario_cases(folder)


def judge(case: Case, result: dict[str, object]) -> str:
    """Why `result` does not handle `case` ("" when it does): the exit code, the one error line
    or the expected answer, no traceback, under 30 s and 1 GB."""
    stdout, stderr = str(result["stdout"]), str(result["stderr"])
    if result["killed"]:
        return "killed after 30 s"
    if float(result["maxrss_mb"]) >= 1024:  # type: ignore[arg-type]
        return f"peak RSS {result['maxrss_mb']:.0f} MB"
    if "Traceback" in stdout + stderr or "internal error" in stderr:
        return "a traceback or internal error reached the user"
    if result["code"] != case.code:
        return f"exit {result['code']}, expected {case.code}"
    if case.stream == "stderr":
        lines = stderr.splitlines()
        if len(lines) != 1 or not lines[0].startswith("birm: error: "):
            return f"not one error line: {stderr!r:.200}"
        if not re.search(case.expect, lines[0]):
            return f"error line does not match {case.expect!r}: {lines[0]!r:.200}"
    elif not re.search(case.expect, stdout, re.M):
        return f"output does not match {case.expect!r}: {stdout!r:.300}"
    return ""


def run_driver(case_list: list[Case], folder: Path) -> list[dict[str, object]]:
    """Every case through tests/hostile/driver.py (one process, a fork per case)."""
    cases_json, results_json = folder / "cases.json", folder / "results.json"
    cases_json.write_text(json.dumps([asdict(c) for c in case_list]))
    env = {**os.environ, "MPLBACKEND": "Agg"}
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    driver = Path(__file__).with_name("driver.py")
    subprocess.run(
        [sys.executable, str(driver), str(cases_json), str(results_json)],
        check=True,
        timeout=900,
        env=env,
        cwd=ROOT,
    )
    results: list[dict[str, object]] = json.loads(results_json.read_text())
    return results
