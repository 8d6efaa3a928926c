"""Many closed-loop `ke-qp` cycles in one compiled call: the reference x_ref(t_{k+1}) of the
waypoint path, the platform pose (the seeded drift or a recorded table), M(q) of the serial chain,
the cycle itself (planner/planners/ke_qp_kernel.py `ke_qp_cycle`) and the first-order servo.

Why: `simulate` spent about two thirds of a ke-qp cycle in Python around the one compiled cycle
call (the path and drift in floats, `CycleInput`, `pin.crba`, unboxing ~60 arrays of the kernel's
tables per call, the servo). Here those tables are unboxed once per block of cycles.

Each function repeats its Python reference operation for operation (`WaypointPath.sample`,
`DriftSignal.__call__`, `pose_from_xy_yaw`, `FirstOrderServo.step`), so the inputs of every cycle
are the ones `simulate`'s per-cycle loop computes; M(q) is `chain_mass.mass_matrix_into`'s
(pinocchio's to rounding). planner/sim/closed_loop_block.py builds the tables and the records.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit
from planner.planners.ke_qp_kernel import NOT_DONE, cycle_work, ke_qp_cycle
from planner.robot.chain_frames import chain_frames
from planner.robot.chain_mass import mass_matrix_into

FloatArray = NDArray[np.float64]

POSE_IDENTITY, POSE_DRIFT, POSE_TABLE = 0, 1, 2
"""How a block gets each cycle's platform pose: IDENTITY_POSE, the drift at t, table row k."""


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


@njit
def ke_qp_block(
    k0: int,
    todo: int,
    dt: float,
    q0: FloatArray,
    dq0: FloatArray,
    anchor0: FloatArray,
    command_anchor: bool,
    before0: FloatArray,
    has_prev0: bool,
    path: tuple[Any, ...],
    pose_mode: int,
    drift: tuple[Any, ...],
    pose_table: FloatArray,
    servo: tuple[Any, ...],
    bodies: tuple[Any, ...],
    model: tuple[Any, ...],
    cycle: tuple[Any, ...],
    collision: tuple[Any, ...],
    settings_address: int,
    check_tol: float,
    relax_weight: float,
    out: tuple[Any, ...],
    inputs: tuple[Any, ...],
    q_next: FloatArray,
    dq_next: FloatArray,
) -> int:
    """Cycles k0, k0 + 1, … (up to `todo`) from the measured state q0, q̇0; the cycles done (all
    of them, or up to the first `ke_qp_cycle` does not finish: that one is left to the caller).

    Slot j of `out` (`block_out`) and of inputs = (q, q̇, x_ref, ẋ_ref, pose) (j, ·) is cycle
    k0 + j; q_next, q̇_next: the state after the last cycle done (the servo's), i.e. the measured
    state of the next cycle. anchor0: the previous command (`command_anchor`, the acceleration
    band's centre) and before0 the previous pose (read when `has_prev0`), the planner's memory.
    path = (starts, w0, delta, durations, waypoints) (`path_sample`); servo = (gain, decay) (n,);
    bodies = (mass, lever, inertia, armature) of the chain's bodies (`chain_mass.chain_bodies`);
    model, cycle, collision: `ke_qp_cycle`'s."""
    starts, w0, delta, durations, waypoints = path
    gain, decay = servo
    mass, lever, inertia, armature = bodies
    chain = model[0]
    parent, place_R, place_p, axis, prismatic, support = chain
    q_in, dq_in, xref_in, xdref_in, pose_in = inputs
    dq_cmd = out[1]
    n = q0.shape[0]
    work = cycle_work(n, out[7].shape[1])
    H = np.empty((n, n))
    for i in range(n):
        q_next[i] = q0[i]
        dq_next[i] = dq0[i]
    rows = pose_table.shape[0]
    for j in range(todo):
        k = k0 + j
        t = k * dt
        q = q_in[j]
        dq = dq_in[j]
        for i in range(n):
            q[i] = q_next[i]
            dq[i] = dq_next[i]
        x_ref = xref_in[j]
        xdot_ref = xdref_in[j]
        path_sample(t + dt, starts, w0, delta, durations, waypoints, x_ref, xdot_ref)
        pose = pose_in[j]
        if pose_mode == POSE_DRIFT:
            drift_pose(t, drift, pose)
        elif pose_mode == POSE_TABLE:
            src = min(k, rows - 1)
            for i in range(7):
                pose[i] = pose_table[src, i]
        else:
            for i in range(6):
                pose[i] = 0.0
            pose[6] = 1.0
        if j == 0:
            anchor = anchor0 if command_anchor else dq
            before = before0 if has_prev0 else pose
            has_prev = has_prev0
        else:
            anchor = dq_cmd[j - 1] if command_anchor else dq
            before = pose_in[j - 1]
            has_prev = True
        Rj, pj = chain_frames(q, parent, place_R, place_p, axis, prismatic)
        mass_matrix_into(
            Rj, pj, parent, axis, prismatic, support, mass, lever, inertia, armature, H
        )
        code = ke_qp_cycle(
            q,
            dq,
            anchor,
            x_ref,
            xdot_ref,
            pose,
            before,
            has_prev,
            H,
            model,
            cycle,
            collision,
            settings_address,
            check_tol,
            relax_weight,
            work,
            out,
            j,
        )
        if code == NOT_DONE:
            return j
        # FirstOrderServo.step, joint by joint
        for i in range(n):
            c = dq_cmd[j, i]
            diff = dq[i] - c
            q_next[i] = q[i] + c * dt + diff * gain[i]
            dq_next[i] = c + diff * decay[i]
    return todo


@njit
def block_inputs(b: int, n: int) -> tuple[Any, ...]:
    """The per-cycle inputs of `ke_qp_block` for b cycles (their rows are the records' vectors)."""
    return (
        np.empty((b, n)),
        np.empty((b, n)),
        np.empty((b, 3)),
        np.empty((b, 3)),
        np.empty((b, 7)),
    )
