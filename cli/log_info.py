"""The rows `birm info` prints: what a log is, how much of it is readable, and what is in it."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from cli.files import recording_status

if TYPE_CHECKING:
    from birm_logs import RunInfo


def info_rows(log: Path) -> list[tuple[str, str]]:
    """(key, value) rows for `birm info`, a ke-plan log's plan rows included."""
    from birm_logs import read_run
    from birm_logs.io.integrity import check as check_log

    report = check_log(log)
    status = recording_status(log)
    unfinished = status.startswith("unfinished")
    run = report.run
    if run is None and not unfinished:
        run = read_run(log)  # raises what kept check from reading it
    lost = f" readable ({report.lost_chunks} chunk(s) lost)" if report.lost_chunks else ""
    rows = [
        ("log", str(log)),
        ("status", status),
        ("duration", f"{report.duration_s:.3f} s"),
        ("cycles", f"{report.cycles}{lost}"),
    ]
    if run is not None:
        rows += [
            ("scenario", run.scenario),
            _source_row(run),
            ("dt", f"{run.dt} s"),
            ("software", f"birm {run.software_version}, schema v{report.schema_version}"),
        ]
    if unfinished:
        # an unfinished file has no summary; recover turns it into a valid log
        rows.append(("recover", f"birm recover {log} -o OUT.mcap"))
    rows += [(f"channel {topic}", f"{count} messages") for topic, count in _channel_counts(log)]
    if report.ok and not unfinished:
        rows += _plan_rows(log)
    rows.append(("integrity", "clean" if report.ok else f"{len(report.problems)} problem(s)"))
    for problem in report.problems[:10]:
        rows.append(("", str(problem)))
    return rows


def _plan_rows(log: Path) -> list[tuple[str, str]]:
    """A ke-plan log's plan states and re-plans (nothing for a planner without a plan layer)."""
    from birm_logs.analysis.plan_metrics import PLAN_STATES, plan_metrics

    plan = plan_metrics(log)
    if not plan:
        return []
    states = ", ".join(f"{s} {plan[f'plan_{s}_cycles']}" for s in PLAN_STATES)
    replans = f"{plan['replans']} ({plan['replans_accepted']} accepted, "
    replans += f"{plan['replans_rejected']} rejected)"
    if plan["replan_solve_time_max"] is not None:
        replans += (
            f", solve time median {plan['replan_solve_time_p50']:.3f} s,"
            f" max {plan['replan_solve_time_max']:.3f} s"
        )
    return [("plan cycles", states), ("re-plans", replans)]


def _source_row(run: RunInfo) -> tuple[str, str]:
    """What made the log: a planner (and its solver), or field data brought in by `import`."""
    from birm_logs.format.names import LogSource

    if run.source == LogSource.FIELD:
        s = run.settings
        return (
            "source",
            f"field data from {s.get('imported_from', '?')} ({s.get('format', '?')}), "
            f"velocities {s.get('velocity', '?')}",
        )
    return ("planner", f"{run.planner} (solver {run.solver})")


def _channel_counts(log: Path) -> list[tuple[str, int]]:
    """Messages per channel from the file's summary (empty when the summary is missing)."""
    from mcap.reader import make_reader

    try:
        with log.open("rb") as f:
            summary = make_reader(f).get_summary()
    except Exception:  # a damaged summary is reported by `integrity`, not here
        return []
    if summary is None or summary.statistics is None:
        return []
    counts = summary.statistics.channel_message_counts
    return [(ch.topic, counts.get(cid, 0)) for cid, ch in sorted(summary.channels.items())]
