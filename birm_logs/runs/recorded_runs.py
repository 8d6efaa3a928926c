"""Runs that produce logs: a closed-loop simulation recorded to MCAP, and the
two replays of a recorded log through other planners.

Closed loop re-runs the log's own scenario (its scenario.toml with the
robot.urdf it carries), its recorded platform poses and its seed, from its
initial state. Open loop feeds every recorded measured state to the planner
and records what that planner would have commanded.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

import numpy as np

from birm_logs.errors import LogError
from birm_logs.format.names import COMPRESSION, LogSource
from birm_logs.io.outputs import KeepPartial, atomic_output
from birm_logs.runs.interrupts import Interrupted, InterruptibleSink, deferred_interrupts
from planner.planners.base import Planner
from planner.planners.cycle_block import CycleBlock, write_records
from planner.planners.cycle_record import CycleRecord, CycleSink, RunInfo
from planner.planners.open_loop import RecordedStates, open_loop_records
from planner.planners.registry import make_planner
from planner.sim.closed_loop_block import PoseTable
from planner.sim.run_info import run_info_for
from planner.sim.simulator import SimulationResult, simulate
from planner.world.scenario import Scenario, parse_scenario

if TYPE_CHECKING:
    import pandas as pd

Progress = Callable[[int, int], None]
R = TypeVar("R")


class TeeSink:
    """Hands each record to several sinks (the log and a live view)."""

    def __init__(self, *sinks: CycleSink) -> None:
        self.sinks = sinks

    def write(self, record: CycleRecord) -> None:
        for s in self.sinks:
            s.write(record)

    def write_block(self, block: CycleBlock) -> None:
        """The block whole to each sink that takes one (the recorder, the live view), record
        by record to the others."""
        for s in self.sinks:
            write_block = getattr(s, "write_block", None)
            if write_block is None:
                write_records(s.write, block)
            else:
                write_block(block)


def record_to(
    out: Path,
    info: RunInfo,
    body: Callable[[CycleSink], R],
    *,
    live: CycleSink | None = None,
    foxglove: bool = True,
    compression: str = COMPRESSION,
) -> R:
    """Record ``body(sink)`` (a simulation or a replay) to ``out`` through a temporary file that
    is renamed onto ``out`` when done.

    SIGINT/SIGTERM stop the run after a whole cycle; the log is then finished (summary, index,
    a ``status: interrupted`` event) and renamed onto ``out`` like a complete one before
    `Interrupted` is re-raised: the user asked for that recording, and it is valid. Any other
    failure (a full disk, a planner error) leaves the temporary file with the cycles flushed
    before it, named in the error, and an older ``out`` as it was; so does SIGKILL, and
    ``birm info/check/recover OUT`` then find the temporary file. ``foxglove`` and
    ``compression`` are the `Recorder`'s."""
    from birm_logs.io.recorder import Recorder

    cycles = 0
    try:
        with (
            atomic_output(out, commit_on=(Interrupted,)) as tmp,
            deferred_interrupts(),
        ):
            try:
                with Recorder(tmp, info, foxglove=foxglove, compression=compression) as rec:
                    sink = InterruptibleSink(rec if live is None else TeeSink(rec, live))
                    try:
                        return body(sink)
                    finally:
                        cycles = rec.cycles_written
            except Interrupted:
                raise
            except OSError as exc:
                raise KeepPartial(
                    LogError(
                        f"{exc.strerror or exc} while recording; the cycles flushed before it "
                        f"are kept in {tmp} (`birm recover` makes a valid log of it)",
                        out,
                    )
                ) from None
            except Exception as exc:
                if cycles == 0:
                    raise
                raise KeepPartial(exc) from None
    except Interrupted as exc:
        exc.note = f"wrote {out} ({cycles} cycles, status interrupted)"
        raise


def record_simulation(
    scenario: Scenario,
    planner_name: str,
    out: Path,
    *,
    cycles: int | None = None,
    seed: int = 0,
    platform_drift_m: float | None = None,
    collision: bool = True,
    progress: Progress | None = None,
    live: CycleSink | None = None,
    planner_settings: dict[str, Any] | None = None,
    foxglove: bool = True,
    compression: str = COMPRESSION,
) -> SimulationResult:
    """Simulate `planner_name` on `scenario`, recording every cycle to `out` (MCAP)."""
    planner = make_planner(planner_name, scenario, collision=collision, **(planner_settings or {}))
    drift = scenario.drift.lateral_m if platform_drift_m is None else platform_drift_m
    info = run_info_for(
        scenario,
        planner,
        {"seed": seed, "platform_drift_m": drift, "mode": "simulate"},
    )
    return record_to(
        out,
        info,
        lambda sink: simulate(
            scenario,
            planner,
            sink,
            cycles=cycles,
            seed=seed,
            platform_drift_m=drift,
            progress=progress,
        ),
        live=live,
        foxglove=foxglove,
        compression=compression,
    )


def scenario_of_log(run: RunInfo, log: Path | None = None) -> Scenario:
    """The scenario a log was recorded with, on the robot model the log carries. A field log
    (``birm import --scenario``) is replayed at its own median period, not the scenario's."""
    if run.source != LogSource.FIELD:
        return parse_scenario(run.scenario_toml, urdf_text=run.urdf)
    if not run.scenario_toml:
        raise LogError(
            "a field log imported with --urdf has no scenario (bridge, path, limits) to replay "
            "in; import it with --scenario",
            log,
        )
    return dataclasses.replace(parse_scenario(run.scenario_toml, urdf_text=run.urdf), dt=run.dt)


def _columns(frame: pd.DataFrame, key: str, n: int) -> np.ndarray | None:
    """The (rows, n) values of ``key_0..key_{n-1}``; None when the log does not carry them (a
    field log without that measurement)."""
    names = [f"{key}_{i}" for i in range(n)]
    if not all(c in frame for c in names):
        return None
    return frame[names].to_numpy(dtype=float)


def _nominal_poses(rows: int) -> np.ndarray:
    return np.tile([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], (rows, 1))


def _seed(run: RunInfo) -> int:
    value = run.settings.get("seed", 0)
    return int(value) if isinstance(value, int | float) else 0


REPLAYED_VECTORS = frozenset({"q", "dq", "x_ref", "xdot_ref", "base_pose"})
"""The vector fields a replay reads from a log (columns ``q_0`` …), with ``t`` and ``index``."""


def _replayed(column: str) -> bool:
    if column in ("t", "index"):
        return True
    field, _, i = column.rpartition("_")
    return field in REPLAYED_VECTORS and i.isdigit()


def _replay_inputs(
    log: Path, planner_name: str, mode: str, *, require_cycles: bool
) -> tuple[RunInfo, Scenario, pd.DataFrame, Planner, RunInfo]:
    """The recorded run, its scenario and cycles, the planner to replay them with, and the
    replay's own run description."""
    from birm_logs.io.log_reader import read_cycles_arrow, read_run

    run = read_run(log)
    scenario = scenario_of_log(run, log)
    table = read_cycles_arrow(log)
    # only the columns a replay feeds the planner: the list columns (a_rows, names, ...) cost
    # ~25 us a cycle in pandas, 5x the whole read
    frame = table.select([c for c in table.column_names if _replayed(c)]).to_pandas()
    if require_cycles and len(frame) == 0:
        raise LogError(f"{log}: no cycles to replay", log)
    planner = make_planner(planner_name, scenario)
    info = run_info_for(
        scenario, planner, {"seed": _seed(run), "mode": mode, "source_log": str(log)}
    )
    return run, scenario, frame, planner, info


def replay_closed_loop(
    log: Path,
    planner_name: str,
    out: Path,
    progress: Progress | None = None,
    *,
    foxglove: bool = True,
    compression: str = COMPRESSION,
) -> SimulationResult:
    """Re-run the log's scenario, platform poses and seed with another planner."""
    run, scenario, frame, planner, info = _replay_inputs(
        log, planner_name, "replay-closed-loop", require_cycles=True
    )
    n = len(run.limits["q_min"])
    poses = _columns(frame, "base_pose", 7)
    if poses is None:  # a field log without a platform pose: the nominal one
        poses = _nominal_poses(len(frame))
    # a table (writeable, as a simulated pose is: the recorder's compiled encoder refuses
    # read-only vectors, Arrow's zero-copy columns are): the compiled blocks read it directly
    base_pose = PoseTable(poses)
    q0 = frame[[f"q_{i}" for i in range(n)]].iloc[0].to_numpy(dtype=float)
    dq0 = frame[[f"dq_{i}" for i in range(n)]].iloc[0].to_numpy(dtype=float)

    return record_to(
        out,
        info,
        lambda sink: simulate(
            scenario,
            planner,
            sink,
            cycles=len(frame),
            seed=_seed(run),
            base_poses=base_pose,
            q0=q0,
            dq0=dq0,
            progress=progress,
        ),
        foxglove=foxglove,
        compression=compression,
    )


def _open_loop_inputs(
    frame: pd.DataFrame, run: RunInfo | None, scenario: Scenario | None, log: Path | None
) -> dict[str, np.ndarray]:
    """q, dq, x_ref, xdot_ref and base_pose of every recorded cycle. A field log without a
    reference takes the scenario's path at t_{k+1} (as a simulation would), without a platform
    pose the nominal one."""
    n = (
        len(run.limits["q_min"])
        if run is not None
        else sum(1 for c in frame.columns if c.removeprefix("q_").isdigit())
    )
    widths = {"q": n, "dq": n, "x_ref": 3, "xdot_ref": 3, "base_pose": 7}
    found = {key: _columns(frame, key, w) for key, w in widths.items()}
    q, dq, x_ref, xdot_ref, pose = (found[k] for k in widths)
    if q is None or dq is None:
        raise LogError("the log has no joint positions or velocities to replay", log)
    if x_ref is None or xdot_ref is None:
        if scenario is None:
            raise LogError("the log has no reference to replay against", log)
        t = frame["t"].to_numpy(dtype=float)
        dt = run.dt if run is not None else scenario.dt
        t_next = np.append(t[1:], t[-1:] + dt)
        ref = [scenario.path.sample(float(tk)) for tk in t_next]
        x_ref = np.array([r[0] for r in ref]).reshape(-1, 3)
        xdot_ref = np.array([r[1] for r in ref]).reshape(-1, 3)
    if pose is None:
        pose = _nominal_poses(len(frame))
    found = {"q": q, "dq": dq, "x_ref": x_ref, "xdot_ref": xdot_ref, "base_pose": pose}
    # writeable copies: the records hold views of them, and the recorder's compiled encoder
    # refuses read-only vectors (Arrow's zero-copy columns are) for its ~50x slower reference
    return {k: np.array(v, dtype=np.float64, order="C") for k, v in found.items()}


def recorded_states(
    frame: pd.DataFrame,
    run: RunInfo | None = None,
    scenario: Scenario | None = None,
    log: Path | None = None,
) -> RecordedStates:
    """The measured states and references of a `read_cycles` frame, as open loop feeds them
    (with ``run`` and ``scenario``, a field log's missing reference and pose filled in as
    `_open_loop_inputs` says)."""
    cols = _open_loop_inputs(frame, run, scenario, log)
    return RecordedStates(
        frame["t"].to_numpy(dtype=float),
        frame["index"].to_numpy(),
        cols["q"],
        cols["dq"],
        cols["x_ref"],
        cols["xdot_ref"],
        cols["base_pose"],
    )


def replay_open_loop(
    log: Path,
    planner_name: str,
    out: Path,
    progress: Progress | None = None,
    *,
    batched: bool = True,
    foxglove: bool = True,
    compression: str = COMPRESSION,
) -> int:
    """Re-solve every recorded cycle from its recorded state; returns the cycle count.

    `batched` solves the cycles in compiled blocks where the planner allows it
    (planner/planners/open_loop.py; the same records as cycle by cycle)."""
    run, scenario, frame, planner, info = _replay_inputs(
        log, planner_name, "replay-open-loop", require_cycles=False
    )
    states = recorded_states(frame, run, scenario, log)
    total = len(states)
    every = max(1, total // 200)

    def body(rec: CycleSink) -> None:
        for k, record in enumerate(open_loop_records(planner, states, batched=batched)):
            rec.write(record)
            if progress is not None and (k % every == 0 or k == total - 1):
                progress(k + 1, total)

    record_to(out, info, body, foxglove=foxglove, compression=compression)
    return total


class ReplayMode(Protocol):
    def __call__(
        self,
        log: Path,
        planner_name: str,
        out: Path,
        progress: Progress | None = None,
        *,
        foxglove: bool = True,
        compression: str = COMPRESSION,
    ) -> object: ...


REPLAY_MODES: dict[str, ReplayMode] = {
    "closed-loop": replay_closed_loop,
    "open-loop": replay_open_loop,
}
