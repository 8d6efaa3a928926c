"""Compiled parts of the `ke-qp` cycle (ke_qp_kernel.py) that `ke-alm`'s (ke_alm_kernel.py)
shares: the cycle's QP data before the solve (`cycle_setup`), the command's outputs after it
(`write_command`), the relaxed fallbacks' cost, and small helpers (finiteness tests, the identity
pose, the end effector's position and Jacobian from the chain's frames, a monotonic clock)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit, njit_inline
from planner.robot.chain_frames import chain_frames_into
from planner.robot.frames import quat_matrix_into
from planner.robot.velocity_bounds import _bounds_into
from planner.safety.collision_kernel import OK, damper_work, measure_pairs, platform_feed
from planner.safety.damper_rows import kept_rows_into

FloatArray = NDArray[np.float64]


@njit
def _is_identity(pose: FloatArray) -> bool:
    """The pose is IDENTITY_POSE bit for bit (`prepare` compares the bytes: −0.0 is not 0.0)."""
    bits = pose.view(np.int64)
    for i in range(6):
        if bits[i] != 0:
            return False
    return bool(pose[6] == 1.0)


@njit_inline
def _finite(a: FloatArray) -> bool:
    """Every entry finite (a loop: `np.isfinite(a).all()` allocates a temporary per call)."""
    ok = True
    for i in range(a.shape[0]):
        ok = ok and np.isfinite(a[i])
    return ok


@njit_inline
def _finite2(a: FloatArray) -> bool:
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if not np.isfinite(a[i, j]):
                return False
    return True


@njit
def _ee_kinematics(
    Rj: FloatArray,
    pj: FloatArray,
    axis: FloatArray,
    prismatic: NDArray[np.bool_],
    support: NDArray[np.bool_],
    ee_joint: int,
    ee_p: FloatArray,
    x: FloatArray,
    J: FloatArray,
) -> None:
    """End-effector position x (3,) and position Jacobian J (3, n) in the base frame."""
    n = axis.shape[0]
    for i in range(3):
        x[i] = pj[ee_joint, i] + (
            Rj[ee_joint, i, 0] * ee_p[0]
            + Rj[ee_joint, i, 1] * ee_p[1]
            + Rj[ee_joint, i, 2] * ee_p[2]
        )
    for k in range(n):
        if not support[ee_joint, k]:
            for i in range(3):
                J[i, k] = 0.0
            continue
        zx = Rj[k, 0, 0] * axis[k, 0] + Rj[k, 0, 1] * axis[k, 1] + Rj[k, 0, 2] * axis[k, 2]
        zy = Rj[k, 1, 0] * axis[k, 0] + Rj[k, 1, 1] * axis[k, 1] + Rj[k, 1, 2] * axis[k, 2]
        zz = Rj[k, 2, 0] * axis[k, 0] + Rj[k, 2, 1] * axis[k, 1] + Rj[k, 2, 2] * axis[k, 2]
        if prismatic[k]:
            J[0, k], J[1, k], J[2, k] = zx, zy, zz
        else:  # z × (x − o)
            rx, ry, rz = x[0] - pj[k, 0], x[1] - pj[k, 1], x[2] - pj[k, 2]
            J[0, k] = zy * rz - zz * ry
            J[1, k] = zz * rx - zx * rz
            J[2, k] = zx * ry - zy * rx


@njit
def _now_ns() -> int:
    """A monotonic clock for the per-cycle solve time (compiled code has no time.perf_counter)."""
    return now_ns_into(np.zeros(2, dtype=np.int64))


@njit_inline
def now_ns_into(ts: NDArray[np.int64]) -> int:
    """`_now_ns` with the caller's (2,) int64 scratch for the timespec (allocating nothing)."""
    _clock_gettime(_CLOCK_MONOTONIC, ts.ctypes.data)
    return int(ts[0] * 1_000_000_000 + ts[1])


@njit
def _not_ready() -> tuple[
    bool, FloatArray, FloatArray, NDArray[np.bool_], FloatArray, FloatArray, int
]:
    none = np.zeros(0)
    return False, none, none, np.zeros(0, dtype=np.bool_), none, none, 0


@njit
def setup_work(x: FloatArray, J: FloatArray, max_rows: int) -> tuple[Any, ...]:
    """Scratch of `cycle_setup` for the end effector's x (3,) and J (3, n) and up to `max_rows`
    damper rows: x, J, the joint frames and their scratch, the pose's R, the bounds, the
    dampers' (`collision_kernel.damper_work`); made once per block (or call), so a cycle
    allocates nothing."""
    n = J.shape[1]
    return (
        x,
        J,
        np.empty((n, 3, 3)),  # joint frames: R
        np.empty((n, 3)),  # p
        np.empty((3, 3)),  # chain_frames_into's scratch
        np.empty((3, 3)),
        np.empty(3),
        np.empty((3, 3)),  # R of the platform pose
        np.empty(n),  # lower
        np.empty(n),  # upper
        np.zeros(n, dtype=np.bool_),  # crossed
        np.empty(n),  # safe lower
        np.empty(n),  # safe upper
        damper_work(max_rows),
    )


@njit
def cycle_setup(
    q: FloatArray,
    dq: FloatArray,
    anchor: FloatArray,
    x_ref: FloatArray,
    xdot_ref: FloatArray,
    pk: FloatArray,
    before: FloatArray,
    has_prev: bool,
    H: FloatArray,
    frames_given: bool | np.bool_,
    model: tuple[Any, ...],
    cycle: tuple[Any, ...],
    collision: tuple[Any, ...],
    scratch: tuple[Any, ...],
    out: tuple[Any, ...],
    k: int,
) -> tuple[bool, FloatArray, FloatArray, NDArray[np.bool_], FloatArray, FloatArray, int]:
    """The QP data of one cycle, before its solve (`ke_qp_kernel.ke_qp_cycle`'s arguments and
    outputs): the end effector (x, J, base frame: scratch[0], scratch[1]; `scratch` is
    `setup_work`'s), slot k's x_world, xdot_task and damper rows
    (n_rows, row_idx, row_set, G, h, d, min_clr), and (ready, lower, upper, crossed, safe_lower,
    safe_upper, rows given to the solver); not ready when an input or QP datum is not finite or
    the damper kernel does not answer (the general path's cycle). `frames_given`: scratch's joint
    frames (scratch[2], scratch[3]) already hold q's, as `chain_frames_into` makes them (a caller
    that computed M(q) from them); callers pass it as `np.bool_(...)`: numba compiles a function
    once per value of a literal True / False argument, and this one is large."""
    chain, ee_joint, ee_p = model
    parent, place_R, place_p, axis, prismatic, support = chain
    q_min, q_max, dq_max, ddq_max, dt, braking, margin_s, kp = cycle
    use_rows, feedforward, shapes, prisms, damper, ddq_prof, n_fixed = collision
    x_world, xdot_task, n_rows, row_idx, row_set, G_out, h_out, d_out, min_clr = out[4:13]
    x, J, Rj, pj, fM, fL, flp, Rb, lo, hi, crossed, safe_lo, safe_hi, dwork = scratch
    if not (
        _finite(q)
        and _finite(dq)
        and _finite(anchor)
        and _finite(x_ref)
        and _finite(xdot_ref)
        and _finite(pk)
        and _finite(before)
    ):
        return _not_ready()  # the general path names the field
    if not frames_given:
        chain_frames_into(q, parent, place_R, place_p, axis, prismatic, Rj, pj, fM, fL, flp)
    _ee_kinematics(Rj, pj, axis, prismatic, support, ee_joint, ee_p, x, J)
    identity = _is_identity(pk)
    quat_matrix_into(pk[3:7], Rb)
    xt = xdot_task[k]
    for i in range(3):
        if identity:
            xb = x_ref[i]
            vb = xdot_ref[i]
        else:
            xb = Rb[0, i] * (x_ref[0] - pk[0]) + Rb[1, i] * (x_ref[1] - pk[1])
            xb += Rb[2, i] * (x_ref[2] - pk[2])
            vb = Rb[0, i] * xdot_ref[0] + Rb[1, i] * xdot_ref[1] + Rb[2, i] * xdot_ref[2]
        xt[i] = vb + kp * (xb - vb * dt - x[i])
    for i in range(3):
        if identity:
            x_world[k, i] = x[i]
        else:
            x_world[k, i] = Rb[i, 0] * x[0] + Rb[i, 1] * x[1] + Rb[i, 2] * x[2] + pk[i]
    _bounds_into(
        q, dq, anchor, q_min, q_max, dq_max, ddq_max, dt, braking, margin_s,
        lo, hi, crossed, safe_lo, safe_hi,
    )  # fmt: skip
    # the dampers (`collision_kernel.damper_into`'s steps, called from here: a compiled call
    # costs a reference-count update per array it is given, and damper_into would be given ~40
    # every cycle): the pairs measured into dwork, the kept rows straight into slot k (the
    # frames and R shared with the above)
    dist_all, normal_all, rpt_all, opt_all, R0 = dwork
    S = shapes.joint.shape[0]
    P = prisms.c.shape[0]
    dist = dist_all[: S * P].reshape((S, P))
    normal = normal_all[: S * P].reshape((S, P, 3))
    rpt = rpt_all[: S * P].reshape((S, P, 3))
    opt = opt_all[: S * P].reshape((S, P, 3))
    prev = before if has_prev else pk
    feed = platform_feed(
        pk, prev, has_prev and feedforward, Rb, R0, damper.dt, damper.max_platform_speed
    )
    pb = pk[:3]
    # the vectors of the pairs within influence only: kept_rows_into reads no others
    status, mc = measure_pairs(
        Rj, pj, Rb, pb, shapes, prisms, damper.influence, dist, normal, rpt, opt, np.bool_(False)
    )
    if status != OK:
        return _not_ready()
    rows = kept_rows_into(
        Rj, pj, Rb, pb, R0, prev[:3], feed, axis, prismatic, support, shapes.joint, dist,
        normal, rpt, opt, damper, ddq_prof, n_fixed, row_idx[k], G_out[k], h_out[k], d_out[k],
    )  # fmt: skip
    n_rows[k] = rows
    min_clr[k] = mc
    bits = 0
    for r in range(rows):
        i = row_idx[k, r]
        if i < 63:
            bits |= 1 << i
    row_set[k] = bits
    p = rows if use_rows else 0
    G = G_out[k, :p]
    h = h_out[k, :p]
    if not (
        _finite2(H)
        and _finite2(J)
        and _finite(xt)
        and _finite2(G)
        and _finite(h)
        and _finite(lo)
        and _finite(hi)
    ):
        return _not_ready()
    return True, lo, hi, crossed, safe_lo, safe_hi, p


@njit_inline
def write_command(
    xs: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    act: NDArray[np.int64],
    iters: int,
    worst: float,
    H: FloatArray,
    out: tuple[Any, ...],
    k: int,
) -> None:
    """Slot k's command xs, its bounds, active set, iterations, residual and kinetic energy."""
    n = xs.shape[0]
    dq_cmd, lower_out, upper_out = out[1:4]
    n_active, active_out, iterations, residual, kinetic_energy = out[13:18]
    for c in range(n):
        dq_cmd[k, c] = xs[c]
        lower_out[k, c] = lo[c]
        upper_out[k, c] = hi[c]
    n_active[k] = act.shape[0]
    for i in range(act.shape[0]):
        active_out[k, i] = act[i]
    iterations[k] = iters
    residual[k] = worst
    # ½ q̇ᵀ M q̇ in the order numpy evaluates `0.5 * dq @ M @ dq`
    ke = 0.0
    for j in range(n):
        s = 0.0
        for i in range(n):
            s += 0.5 * xs[i] * H[i, j]
        ke += s * xs[j]
    kinetic_energy[k] = ke


@njit
def relaxed_cost(
    H: FloatArray, J: FloatArray, xt: FloatArray, w: float, Hr: FloatArray, fr: FloatArray
) -> None:
    """`KineticEnergyPlanner._relaxed`'s cost: Hr = H + w JᵀJ, fr = −w Jᵀẋ (task in the cost)."""
    n = H.shape[0]
    m = J.shape[0]
    for i in range(n):
        s = 0.0
        for r in range(m):
            s += J[r, i] * xt[r]
        fr[i] = 0.0 - w * s
        for j in range(n):
            s = 0.0
            for r in range(m):
                s += J[r, i] * J[r, j]
            Hr[i, j] = H[i, j] + w * s


def _clock() -> tuple[Any, int]:
    import ctypes

    import llvmlite.binding as llvm
    from numba import types

    libc = ctypes.CDLL(None)
    llvm.add_symbol("clock_gettime", ctypes.cast(libc.clock_gettime, ctypes.c_void_p).value)
    return types.ExternalFunction("clock_gettime", types.intc(types.intc, types.intp)), 1


_clock_gettime, _CLOCK_MONOTONIC = _clock()


def _disabled_jit() -> bool:
    from numba import config

    return bool(getattr(config, "DISABLE_JIT", False))


if _disabled_jit():  # NUMBA_DISABLE_JIT=1 (planner/jit.py): the same clock, from Python
    import time as _time

    def _now_ns() -> int:  # the compiled one above calls clock_gettime through numba
        return _time.monotonic_ns()

    def now_ns_into(ts: NDArray[np.int64]) -> int:
        return _time.monotonic_ns()
