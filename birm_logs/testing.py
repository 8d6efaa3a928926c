"""Synthetic runs and cycles for tests, benchmarks and examples (no planner needed)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from planner.planners.cycle_record import CycleRecord, RunInfo
from planner.robot.model import default_urdf_text

POINTS = ("link2", "link3", "link4", "ee")
OBSTACLES = ("deck", "girder_left", "girder_right")


def synthetic_run_info(planner: str = "ke-alm") -> RunInfo:
    return RunInfo(
        planner=planner,
        solver="phr-alm",
        ee_frame="ee",
        dt=0.001,
        limits={
            "q_min": [-3.1, -1.5, 0.0, -2.0, -3.1],
            "q_max": [3.1, 1.5, 1.2, 2.0, 3.1],
            "dq_max": [0.5, 0.5, 0.2, 0.5, 1.0],
            "ddq_max": [0.25, 0.25, 0.1, 0.25, 0.5],
        },
        obstacles=[
            {
                "name": n,
                "vertices": [[0.0, 0.0, float(i)], [1.0, 0.0, float(i)], [0.0, 1.0, float(i)]],
            }
            for i, n in enumerate(OBSTACLES)
        ],
        d_s=0.05,
        delta=0.01,
        scenario="synthetic",
        scenario_toml='name = "synthetic"\n# test data\n',
        urdf=default_urdf_text(),  # the records are the BIRM's five joints
        software_version="0.1.0",
        settings={"tol": 1e-8, "max_iter": 50},
    )


def synthetic_cycles(
    n: int, *, seed: int = 0, dt: float = 0.001, pairs: int = 8
) -> Iterator[CycleRecord]:
    """``n`` plausible cycles of a 5-joint arm with ``pairs`` distance pairs each."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1, 1, 5)
    names_p = [POINTS[i % len(POINTS)] for i in range(pairs)]
    names_o = [OBSTACLES[i % len(OBSTACLES)] for i in range(pairs)]
    for k in range(n):
        dq = rng.normal(0, 0.1, 5)
        q = q + dq * dt
        j = pairs
        a = rng.normal(0, 1, (j, 5))
        d = rng.uniform(0.01, 1.0, j)
        yield CycleRecord(
            t=k * dt,
            index=k,
            q=q.copy(),
            dq=dq,
            dq_cmd=dq + rng.normal(0, 1e-3, 5),
            lower=-np.full(5, 0.5),
            upper=np.full(5, 0.5),
            x=rng.normal(0, 1, 3),
            x_ref=rng.normal(0, 1, 3),
            xdot_ref=rng.normal(0, 0.1, 3),
            xdot_task=rng.normal(0, 0.1, 3),
            a_rows=a,
            b=rng.normal(0, 1, j),
            distances=d,
            distance_points=names_p,
            distance_obstacles=names_o,
            active=[1, 7] if k % 3 else [],
            iterations=int(rng.integers(1, 30)),
            residual=float(rng.uniform(0, 1e-6)),
            solve_time=float(rng.uniform(1e-5, 1e-4)),
            status="ok" if k % 50 else "relaxed",
            kinetic_energy=float(rng.uniform(0, 1)),
            base_pose=np.array([0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0]),
            min_clearance=float(d.min()) if j else float("inf"),
        )
