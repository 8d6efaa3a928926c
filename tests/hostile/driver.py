"""Run hostile cases, each in its own forked process: `python driver.py CASES.json RESULTS.json`.

The parent imports birm once (the CLI, the readers, report and Rerun modules), then forks one
child per case, so a case costs its own work and not a Python start. `os.wait4` gives each
child's own peak RSS (it includes the pages inherited from the parent, so it is an upper
bound). A child still running after the time limit is killed and reported as such.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "sample_logs" / "bridge-i.ke-alm.mcap"
TIME_LIMIT_S = 30.0


def _child(case: dict[str, object], out: Path, err: Path) -> None:
    fd_out = os.open(out, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    fd_err = os.open(err, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    os.dup2(fd_out, 1)
    os.dup2(fd_err, 2)
    code = 0
    try:
        argv = [str(a) for a in case["argv"]]  # type: ignore[attr-defined]
        if case["api"]:
            code = _api(str(case["api"]), argv)
        else:
            from cli.app import app

            try:
                app(args=argv, prog_name="birm")
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else 1
    except BaseException:
        traceback.print_exc()
        code = 3
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def _api(name: str, argv: list[str]) -> int:
    """A birm_logs function on argv: its result's length on stdout, or one error line."""
    import birm_logs
    from birm_logs.errors import LogError
    from planner.errors import PlannerError

    try:
        result = getattr(birm_logs, name)(*argv)
        print(len(list(result)) if name.startswith("iter_") else len(result))
    except (LogError, PlannerError) as exc:
        print(f"birm: error: {exc}", file=sys.stderr)
        return 1
    return 0


def run(cases: list[dict[str, object]], scratch: Path) -> list[dict[str, object]]:
    results = []
    for i, case in enumerate(cases):
        out, err = scratch / f"{i}.out", scratch / f"{i}.err"
        t0 = time.monotonic()
        pid = os.fork()
        if pid == 0:
            _child(case, out, err)
        killed = False
        while True:
            got, status, usage = os.wait4(pid, os.WNOHANG)
            if got:
                break
            if time.monotonic() - t0 > TIME_LIMIT_S and not killed:
                os.kill(pid, signal.SIGKILL)
                killed = True
            time.sleep(0.005)
        results.append(
            {
                "code": os.waitstatus_to_exitcode(status),
                "killed": killed,
                "wall_s": time.monotonic() - t0,
                "maxrss_mb": usage.ru_maxrss / 1024.0,
                "stdout": out.read_text(errors="replace"),
                "stderr": err.read_text(errors="replace"),
            }
        )
    return results


def _warm_up() -> None:
    """Typer imports its value converters on the first parse, and numba loads the readers'
    compiled code from its cache on first use (about 0.4 s of CPU, mostly numba's own set-up):
    both once, here, on the intact sample log, so each forked case costs its own work."""
    from cli.app import app

    out, err = sys.stdout, sys.stderr
    with open(os.devnull, "w") as sys.stdout, open(os.devnull, "w") as sys.stderr:
        for argv in (
            ["simulate", "/nonexistent.toml", "-o", "/nonexistent.mcap", "--cycles", "2"],
            ["check", "/nonexistent.mcap"],
            ["check", str(SAMPLE)],
            ["info", str(SAMPLE)],
            ["compare", str(SAMPLE)],
        ):
            with contextlib.suppress(SystemExit):
                app(args=argv, prog_name="birm")
    sys.stdout, sys.stderr = out, err


def main() -> None:
    sys.path.insert(0, str(ROOT))
    os.environ.setdefault("MPLBACKEND", "Agg")
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    # imported once here, shared by every child
    import birm_logs.runs.fleet
    import birm_logs.runs.recorded_runs  # numba, through the planners
    import birm_logs.viz.report
    import birm_logs.viz.rerun_view  # noqa: F401
    import cli.app  # noqa: F401

    _warm_up()
    cases_path, results_path = Path(sys.argv[1]), Path(sys.argv[2])
    cases = json.loads(cases_path.read_text())
    scratch = results_path.parent / "driver-io"
    scratch.mkdir(exist_ok=True)
    results_path.write_text(json.dumps(run(cases, scratch)))


if __name__ == "__main__":
    main()
