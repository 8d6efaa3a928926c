"""No production module over 500 lines (one clear job each); generated protobuf code aside."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 500


def module_lines() -> dict[str, int]:
    out = {}
    for pkg in ("planner", "birm_logs", "cli"):
        for p in (ROOT / pkg).rglob("*.py"):
            if "proto" not in p.parts:
                out[p.relative_to(ROOT).as_posix()] = len(p.read_text().splitlines())
    return out


def test_no_module_is_over_the_limit() -> None:
    lines = module_lines()
    assert len(lines) > 50
    over = {m: n for m, n in lines.items() if n > MAX_LINES}
    assert over == {}
