"""A user's own control loop for a robot that is not the BIRM (the 3- and 7-joint test arms
here), recorded with birm_logs.Recorder: no birm planner, no scenario, no bridge."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import birm_logs
from planner.robot.model import RobotModel

HERE = Path(__file__).parent
ARMS = {3: HERE / "arm3.urdf", 7: HERE / "arm7.urdf"}


def urdf_text(n: int) -> str:
    return ARMS[n].read_text(encoding="utf-8")


def run_info(n: int, dt: float) -> birm_logs.RunInfo:
    model = RobotModel(urdf_text(n))
    q_lo, q_hi, dq_max = model.urdf_limits()
    return birm_logs.RunInfo(
        urdf=urdf_text(n),
        dt=dt,
        limits={
            "q_min": q_lo.tolist(),
            "q_max": q_hi.tolist(),
            "dq_max": dq_max.tolist(),
            "ddq_max": (4.0 * dq_max).tolist(),
        },
        planner="own-loop",
    )


def motion(n: int, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """q(t), q̇(t) of a smooth motion inside every test arm's limits: (len(t), n) each."""
    amp = 0.2 + 0.05 * np.arange(n)
    w = 1.0 + 0.3 * np.arange(n)
    mid = np.where(np.arange(n) == 1, 0.25, 0.0) if n == 3 else np.zeros(n)  # arm3's lift ≥ 0
    q = mid + amp * np.sin(np.outer(t, w))
    dq = amp * w * np.cos(np.outer(t, w))
    return q, dq


def stamps(cycles: int, dt: float, jitter_s: float = 0.0, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.arange(cycles) * dt + rng.uniform(-jitter_s, jitter_s, cycles)


def record(
    path: Path,
    n: int,
    *,
    cycles: int = 200,
    dt: float = 0.01,
    jitter_s: float = 0.0,
    reference: bool = True,
) -> Path:
    """Record ``cycles`` cycles of the motion; x_ref (the end effector's next position, which
    the loop tracks) only with ``reference``; nothing of a planner (command, bounds, rows)."""
    model = RobotModel(urdf_text(n))
    t = stamps(cycles, dt, jitter_s)
    q, dq = motion(n, t)
    with birm_logs.Recorder(path, run_info(n, dt), watchdog=False) as rec:
        for k in range(cycles):
            x = model.fk(q[k])
            x_next = model.fk(q[min(k + 1, cycles - 1)])
            rec.write(
                birm_logs.CycleRecord(
                    t=float(t[k]),
                    index=k,
                    q=q[k],
                    dq=dq[k],
                    dq_cmd=np.zeros(0),
                    lower=np.zeros(0),
                    upper=np.zeros(0),
                    x=x,
                    x_ref=x_next if reference else np.zeros(0),
                    xdot_ref=np.zeros(0),
                    xdot_task=np.zeros(0),
                    a_rows=np.zeros((0, n)),
                )
            )
    return path
