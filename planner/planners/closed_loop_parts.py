"""The closed loop's own steps in compiled code, around a planner's compiled cycle: the reference
x_ref(t_{k+1}) of the waypoint path, the platform pose (the seeded drift or a recorded table),
M(q) of the serial chain and the first-order servo. The compiled blocks of `ke-qp`
(planner/sim/closed_loop_kernel.py `ke_qp_block`) and of `ke-alm` (ke_alm_kernel.py
`ke_alm_block`) share them, so both feed their cycle the same inputs.

Each function repeats its Python reference operation for operation (`WaypointPath.sample`,
`DriftSignal.__call__`, `pose_from_xy_yaw`, `FirstOrderServo.step`), so the inputs of every cycle
are the ones `simulate`'s per-cycle loop computes; M(q) is `chain_mass.mass_matrix_into`'s
(pinocchio's to rounding). They sit beside the cycles (not in planner/sim) because `ke-alm`'s
per-cycle step calls the same compiled entry as its blocks (one compile of the ALM chain).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit, njit_inline
from planner.robot.chain_frames import chain_frames
from planner.robot.chain_mass import mass_matrix_into

FloatArray = NDArray[np.float64]

POSE_IDENTITY, POSE_DRIFT, POSE_TABLE, POSE_GIVEN = 0, 1, 2, 3
"""How a block gets each cycle's platform pose: IDENTITY_POSE, the drift at t, table row k; or
(`ke_alm_block` only) one cycle whose inputs, pose included, the caller gives."""

NO_PATH = (np.zeros(2), np.zeros((1, 3)), np.zeros((1, 3)), np.ones(1), np.zeros((2, 3)))
"""A path table, drift table and pose table (`cycle_inputs`' arguments) for a pose mode that
does not read them: of the types the read ones have, so the kernels are compiled once."""
NO_DRIFT = (
    np.zeros(3),
    np.zeros((3, 4)),
    np.ones((3, 4)),
    np.zeros((3, 4)),
    np.zeros(3),
    np.ones(3),
)
NO_TABLE = np.zeros((1, 7))


@njit
def path_sample(
    t: float,
    starts: FloatArray,
    w0: FloatArray,
    delta: FloatArray,
    durations: FloatArray,
    waypoints: FloatArray,
    x_ref: FloatArray,
    xdot_ref: FloatArray,
) -> None:
    """`WaypointPath.sample(t)` into x_ref, xdot_ref (starts: the segments' start times and the
    end; w0, delta: each segment's first point and its step to the next)."""
    last = starts.shape[0] - 1
    if t <= starts[0] or t >= starts[last]:
        row = 0 if t <= starts[0] else waypoints.shape[0] - 1
        for i in range(3):
            x_ref[i] = waypoints[row, i]
            xdot_ref[i] = 0.0
        return
    # bisect_right(starts, t) − 1, clamped to a segment
    lo, hi = 0, starts.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if t < starts[mid]:
            hi = mid
        else:
            lo = mid + 1
    seg = min(max(lo - 1, 0), last - 1)
    T = durations[seg]
    tau = min(max((t - starts[seg]) / T, 0.0), 1.0)
    s = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
    ds = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau)
    v = ds / T
    for i in range(3):
        x_ref[i] = w0[seg, i] + s * delta[seg, i]
        xdot_ref[i] = v * delta[seg, i]


@njit
def drift_value(
    t: float,
    scale: float,
    amplitudes: FloatArray,
    periods: FloatArray,
    phases: FloatArray,
    at_zero: float,
    ramp_s: float,
) -> float:
    """`DriftSignal.__call__(t)` for its four drawn terms."""
    if scale == 0.0:
        return 0.0
    c = 2 * math.pi * t
    raw = amplitudes[0] * math.sin(c / periods[0] + phases[0])
    for i in range(1, amplitudes.shape[0]):
        raw = raw + amplitudes[i] * math.sin(c / periods[i] + phases[i])
    raw -= at_zero
    ramp = 1.0 if t >= ramp_s else 0.5 - 0.5 * math.cos(math.pi * t / ramp_s)
    return scale * raw * ramp


@njit
def drift_pose(t: float, drift: tuple[Any, ...], pose: FloatArray) -> None:
    """`PlatformDisturbance.pose(t)` into pose; drift = (scale (3,), amplitudes, periods, phases
    (3, 4), at_zero (3,), ramp_s (3,)) of the along, lateral and heading signals, in that order."""
    scale, amplitudes, periods, phases, at_zero, ramp_s = drift
    along = drift_value(t, scale[0], amplitudes[0], periods[0], phases[0], at_zero[0], ramp_s[0])
    lateral = drift_value(t, scale[1], amplitudes[1], periods[1], phases[1], at_zero[1], ramp_s[1])
    yaw = drift_value(t, scale[2], amplitudes[2], periods[2], phases[2], at_zero[2], ramp_s[2])
    pose[0] = along
    pose[1] = lateral
    pose[2] = 0.0
    pose[3] = 0.0
    pose[4] = 0.0
    pose[5] = math.sin(0.5 * yaw)
    pose[6] = math.cos(0.5 * yaw)


@njit_inline
def cycle_inputs(
    j: int,
    k: int,
    dt: float,
    q_next: FloatArray,
    dq_next: FloatArray,
    path: tuple[Any, ...],
    pose_mode: int,
    drift: tuple[Any, ...],
    pose_table: FloatArray,
    inputs: tuple[Any, ...],
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Cycle k's (q, q̇, x_ref, ẋ_ref, pose), written to row j of inputs = (q, q̇, x_ref, ẋ_ref,
    pose) (b, ·): the measured state q_next, q̇_next, the path at t_{k+1} (path = (starts, w0,
    delta, durations, waypoints), `path_sample`) and the pose by `pose_mode`."""
    q_in, dq_in, xref_in, xdref_in, pose_in = inputs
    starts, w0, delta, durations, waypoints = path
    t = k * dt
    q = q_in[j]
    dq = dq_in[j]
    for i in range(q.shape[0]):
        q[i] = q_next[i]
        dq[i] = dq_next[i]
    x_ref = xref_in[j]
    xdot_ref = xdref_in[j]
    path_sample(t + dt, starts, w0, delta, durations, waypoints, x_ref, xdot_ref)
    pose = pose_in[j]
    if pose_mode == POSE_DRIFT:
        drift_pose(t, drift, pose)
    elif pose_mode == POSE_TABLE:
        src = min(k, pose_table.shape[0] - 1)
        for i in range(7):
            pose[i] = pose_table[src, i]
    else:
        for i in range(6):
            pose[i] = 0.0
        pose[6] = 1.0
    return q, dq, x_ref, xdot_ref, pose


@njit_inline
def planner_memory(
    j: int,
    anchor0: FloatArray,
    command_anchor: bool,
    before0: FloatArray,
    has_prev0: bool,
    dq_cmd: FloatArray,
    pose_in: FloatArray,
    dq: FloatArray,
    pose: FloatArray,
) -> tuple[FloatArray, FloatArray, bool]:
    """Cycle j's acceleration band centre, previous pose and whether there is one: the planner's
    memory (anchor0: its previous command, before0 its previous pose, read when has_prev0) for
    the block's first cycle, the block's own previous cycle (dq_cmd, pose_in rows) after it."""
    if j == 0:
        anchor = anchor0 if command_anchor else dq
        before = before0 if has_prev0 else pose
        return anchor, before, has_prev0
    anchor = dq_cmd[j - 1] if command_anchor else dq
    return anchor, pose_in[j - 1], True


@njit_inline
def chain_mass(
    q: FloatArray, chain: tuple[Any, ...], bodies: tuple[Any, ...], H: FloatArray
) -> None:
    """M(q) into H from the chain's arrays (`model[0]` of the cycles) and its bodies = (mass,
    lever, inertia, armature) (`chain_mass.chain_bodies`)."""
    parent, place_R, place_p, axis, prismatic, support = chain
    mass, lever, inertia, armature = bodies
    Rj, pj = chain_frames(q, parent, place_R, place_p, axis, prismatic)
    mass_matrix_into(Rj, pj, parent, axis, prismatic, support, mass, lever, inertia, armature, H)


@njit_inline
def servo_step(
    q: FloatArray,
    dq: FloatArray,
    cmd: FloatArray,
    dt: float,
    servo: tuple[FloatArray, FloatArray],
    q_next: FloatArray,
    dq_next: FloatArray,
) -> None:
    """`FirstOrderServo.step`, joint by joint, into q_next, q̇_next; servo = (gain, decay) (n,)."""
    gain, decay = servo
    for i in range(q.shape[0]):
        c = cmd[i]
        diff = dq[i] - c
        q_next[i] = q[i] + c * dt + diff * gain[i]
        dq_next[i] = c + diff * decay[i]
