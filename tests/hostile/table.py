"""The closing-note table of the hostile-input suite: `python -m tests.hostile.table`.

Builds every case in a temporary folder, runs them (tests/hostile/driver.py) and prints, per
case class, the cases tried, how many were handled, the slowest and the largest peak RSS, and
one example command.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from tests.hostile.build import cases, judge, run_driver


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        case_list = cases(folder / "files")
        results = run_driver(case_list, folder)
        print("| case class | tried | handled | slowest (s) | peak RSS (MB) | example |")
        print("|---|---|---|---|---|---|")
        classes = dict.fromkeys(c.klass for c in case_list)
        for klass in classes:
            mine = [(c, r) for c, r in zip(case_list, results, strict=True) if c.klass == klass]
            handled = sum(not judge(c, r) for c, r in mine)
            slowest = max(float(r["wall_s"]) for _, r in mine)  # type: ignore[arg-type]
            rss = max(float(r["maxrss_mb"]) for _, r in mine)  # type: ignore[arg-type]
            c = mine[0][0]
            example = (
                f"`{c.api}({Path(c.argv[0]).name})`"
                if c.api
                else "`birm " + " ".join(Path(a).name if "/" in a else a for a in c.argv) + "`"
            )
            print(f"| {klass} | {len(mine)} | {handled} | {slowest:.2f} | {rss:.0f} | {example} |")
        for c, r in zip(case_list, results, strict=True):
            why = judge(c, r)
            if why:
                print(f"NOT HANDLED {c.klass}: {c.name}: {why}")


if __name__ == "__main__":
    main()
