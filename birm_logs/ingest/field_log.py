"""Writing a field log: the measured cycles of a recording as a birm log of
``source = "field"``, under the atomic output rule (nothing is left at the output when any
step fails)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from birm_logs.errors import ImportInputError, LogError
from birm_logs.format.names import COMPRESSION, VERSION, LogSource
from birm_logs.format.run_metadata import parse_run, run_metadata
from birm_logs.ingest.measured import Measured, pose_rows, reference_rows, velocities
from birm_logs.ingest.robot import FieldRobot
from birm_logs.io.outputs import atomic_output, refuse_inputs_as_outputs
from planner.errors import ScenarioError
from planner.planners.cycle_record import CycleRecord, RunInfo
from planner.world.scenario_schema import TOP

FIELD_PLANNER = "field"
"""The ``planner`` of a field log's run description (no planner ran: the data was measured)."""


@dataclass(frozen=True)
class FieldLogSummary:
    out: Path
    cycles: int
    duration_s: float
    dt: float
    velocity: str


def _dt(stamps_ns: np.ndarray, path: Path) -> float:
    """The nominal period: the median step of the stamps (the log keeps every stamp as is)."""
    dt = float(np.median(np.diff(stamps_ns))) / 1e9
    spec: Any = TOP["dt"]
    try:
        spec.check(dt, "dt")
    except ScenarioError as exc:
        raise ImportInputError(f"the median time step {exc.message}", path) from None
    return dt


def write_field_log(
    out: Path,
    robot: FieldRobot,
    measured: Measured,
    *,
    source: Path,
    settings: dict[str, Any],
    foxglove: bool = True,
    compression: str = COMPRESSION,
) -> FieldLogSummary:
    """Write ``measured`` as a field log at ``out``. ``t`` of each cycle is its stamp minus the
    first stamp (the log's ``start_time_ns``), so the original stamps are kept exactly;
    ``settings`` (what was imported, from where) go into the run description beside how the
    velocities were obtained."""
    from birm_logs.io.recorder import Recorder

    refuse_inputs_as_outputs([source], [out])
    stamps = measured.stamps_ns
    dt = _dt(stamps, source)
    dq, how = velocities(measured)
    empty = np.zeros(0)
    x_ref = xdot_ref = pose = None
    if measured.reference is not None:
        x_ref, xdot_ref = reference_rows(measured.reference, stamps)
    if measured.pose is not None:
        pose = pose_rows(measured.pose, stamps)
    info = RunInfo(
        **robot.run_fields,
        dt=dt,
        planner=FIELD_PLANNER,
        software_version=VERSION,
        settings={
            **settings,
            **robot.notes,
            "joint_names": robot.joint_names,
            "velocity": how,
            "stamps": measured.stamps,
            "dt": "median step of the stamps",
        },
        source=LogSource.FIELD,
    )
    try:  # what a reader will check, checked before anything is written
        parse_run(run_metadata(info, int(stamps[0])), info.urdf, info.scenario_toml)
    except LogError as exc:
        raise ImportInputError(f"the run description would not be valid: {exc}", source) from None
    t = (stamps - stamps[0]) / 1e9
    try:
        with (
            atomic_output(out) as tmp,
            Recorder(
                tmp,
                info,
                start_time_ns=int(stamps[0]),
                watchdog=False,
                foxglove=foxglove,
                compression=compression,
            ) as rec,
        ):
            for k in range(t.size):
                rec.write(
                    CycleRecord(
                        t=float(t[k]),
                        index=k,
                        q=measured.q[k],
                        dq=dq[k],
                        x_ref=empty if x_ref is None else x_ref[k],
                        xdot_ref=empty if xdot_ref is None else xdot_ref[k],
                        base_pose=empty if pose is None else pose[k],
                    )
                )
    except OSError as exc:
        raise LogError(f"cannot write the log: {exc.strerror or exc}", out) from None
    return FieldLogSummary(out, int(t.size), float(t[-1]), dt, how)
