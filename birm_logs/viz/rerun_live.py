"""`birm simulate --rerun`: the entities of `birm view` (rerun_view.py), logged record by record
while a controller loop runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
from numpy.typing import NDArray

from birm_logs.analysis.logged_model import logged_model
from birm_logs.viz.rerun_constraints import ConstraintChunk, ConstraintLogger
from birm_logs.viz.rerun_scene import link_paths
from birm_logs.viz.rerun_view import APPLICATION_ID, SEQUENCE, TIMELINE, blueprint, log_static
from planner.planners.cycle_record import CycleRecord, RunInfo
from planner.world.scenario import Scenario

FloatArray = NDArray[np.float64]


class RerunLiveSink:
    """A `planner.planners.cycle_record.CycleSink` that streams each cycle to Rerun as the
    controller runs: the same entities as `log_to_rerun`, logged record by record.

    Kinetic energy and clearance shown live are the record's own (the planner's) values; the
    recomputed ones are in `birm view` of the finished log.
    """

    def __init__(
        self,
        info: RunInfo,
        *,
        spawn: bool = True,
        save: str | Path | None = None,
        recording: rr.RecordingStream | None = None,
    ) -> None:
        self.lm = logged_model(info)
        robot = self.lm.robot
        self.rec = recording or rr.RecordingStream(APPLICATION_ID)
        self._save = save is not None
        if save is not None:
            self.rec.save(save, default_blueprint=blueprint(robot))
        elif spawn:
            self.rec.spawn(default_blueprint=blueprint(robot))
        self.rec.send_recording_name(f"{info.planner} · {info.scenario} · live")
        log_static(self.rec, self.lm, info.d_s)
        self.paths = link_paths(robot)
        self.constraints = ConstraintLogger(
            self.rec, robot.joint_names, timeline=TIMELINE, sequence=SEQUENCE
        )
        self._path: list[FloatArray] = []

    @classmethod
    def for_scenario(
        cls, scenario: Scenario, planner: str, *, spawn: bool = True, save: str | Path | None = None
    ) -> RerunLiveSink:
        """For a `planner.world.scenario.Scenario` and a planner name (what `simulate --rerun`
        has)."""
        from planner.planners.registry import make_planner
        from planner.sim.run_info import run_info_for

        return cls(run_info_for(scenario, make_planner(planner, scenario)), spawn=spawn, save=save)

    def write(self, record: CycleRecord) -> None:
        rec = self.rec
        rec.set_time(TIMELINE, duration=float(record.t))
        rec.set_time(SEQUENCE, sequence=int(record.index))
        pose = np.asarray(record.base_pose, dtype=float)
        rec.log(
            "/world/robot",
            rr.Transform3D(translation=pose[:3], quaternion=rr.Quaternion(xyzw=pose[3:7])),
        )
        robot = self.lm.robot
        q = np.asarray(record.q, dtype=float)
        if q.shape == (robot.n,) and np.isfinite(q).all():
            import pinocchio as pin

            pin.forwardKinematics(robot.model, robot.data, q)
            for j, path in enumerate(self.paths):
                M = robot.data.liMi[j + 1]
                rec.log(
                    path,
                    rr.Transform3D(
                        translation=np.asarray(M.translation), mat3x3=np.asarray(M.rotation)
                    ),
                )
        x = np.asarray(record.x, dtype=float)
        rec.log("/world/ee/now", rr.Points3D([x], radii=[0.03]))
        self._path.append(x)
        if len(self._path) % 25 == 0:
            rec.log("/world/ee/actual", rr.LineStrips3D([np.array(self._path)], radii=[0.01]))
        series = {"measured": record.dq, "command": record.dq_cmd}
        series.update(lower=record.lower, upper=record.upper)
        vectors = {k: np.asarray(v, dtype=float) for k, v in series.items()}
        for j in range(min(robot.n, q.size)):
            rec.log(f"/plots/q/j{j + 1}", rr.Scalars(float(q[j])))
            for name, v in vectors.items():
                if v.size == q.size:  # a loop without a planner has no command or band
                    rec.log(f"/plots/dq/j{j + 1}/{name}", rr.Scalars(float(v[j])))
        rec.log("/plots/energy/kinetic", rr.Scalars(float(record.kinetic_energy)))
        if np.isfinite(record.min_clearance):
            rec.log("/plots/clearance/min", rr.Scalars(float(record.min_clearance)))
        rec.log("/plots/solver/iterations", rr.Scalars(float(record.iterations)))
        rec.log("/plots/solver/solve_time", rr.Scalars(float(record.solve_time)))
        self.constraints.send(ConstraintChunk.from_record(record))

    def close(self) -> None:
        if self._path:
            self.rec.log("/world/ee/actual", rr.LineStrips3D([np.array(self._path)], radii=[0.01]))
        self.rec.flush()
        if self._save:
            self.rec.disconnect()  # finishes the .rrd file
