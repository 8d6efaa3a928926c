"""Small compiled helpers of the `ke-qp` cycle (ke_qp_kernel.py): finiteness tests, the
identity pose, the end effector's position and Jacobian from the chain's frames, a monotonic
clock for the solve time, and the mass matrix of a serial chain (for the closed-loop blocks,
planner/sim/closed_loop_kernel.py)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit

FloatArray = NDArray[np.float64]


@njit
def _is_identity(pose: FloatArray) -> bool:
    """The pose is IDENTITY_POSE bit for bit (`prepare` compares the bytes: −0.0 is not 0.0)."""
    bits = pose.view(np.int64)
    for i in range(6):
        if bits[i] != 0:
            return False
    return bool(pose[6] == 1.0)


@njit
def _finite(a: FloatArray) -> bool:
    """Every entry finite (a loop: `np.isfinite(a).all()` allocates a temporary per call)."""
    ok = True
    for i in range(a.shape[0]):
        ok = ok and np.isfinite(a[i])
    return ok


@njit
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
    ts = np.zeros(2, dtype=np.int64)
    _clock_gettime(_CLOCK_MONOTONIC, ts.ctypes.data)
    return int(ts[0] * 1_000_000_000 + ts[1])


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


@njit
def _mass_matrix(
    Rj: FloatArray,
    pj: FloatArray,
    axis: FloatArray,
    prismatic: NDArray[np.bool_],
    support: NDArray[np.bool_],
    mass: FloatArray,
    lever: FloatArray,
    inertia: FloatArray,
    H: FloatArray,
) -> None:
    """M(q) (n, n) of a serial chain into H, from the joint frames in the base frame
    (`chain_frames`) and each joint's body (pinocchio's `model.inertias[k + 1]`: mass, centre of
    mass `lever` and rotational inertia about it, in the joint's frame): the sum over the bodies of
    m_b J_v,bᵀ J_v,b + J_ω,bᵀ I_b J_ω,b, J_v,b the Jacobian of its centre of mass. The same matrix
    as `pin.crba` to rounding (another order of operations; no armature: a model with one keeps
    `pin.crba`)."""
    n = axis.shape[0]
    z = np.empty((n, 3))
    for k in range(n):
        for i in range(3):
            z[k, i] = Rj[k, i, 0] * axis[k, 0] + Rj[k, i, 1] * axis[k, 1] + Rj[k, i, 2] * axis[k, 2]
    for i in range(n):
        for j in range(n):
            H[i, j] = 0.0
    v = np.empty((n, 3))
    w = np.empty((n, 3))
    Iw = np.empty((3, 3))
    RI = np.empty((3, 3))
    c = np.empty(3)
    for b in range(n):
        m = mass[b]
        for i in range(3):
            c[i] = pj[b, i] + (
                Rj[b, i, 0] * lever[b, 0] + Rj[b, i, 1] * lever[b, 1] + Rj[b, i, 2] * lever[b, 2]
            )
        for i in range(3):
            for j in range(3):
                RI[i, j] = (
                    Rj[b, i, 0] * inertia[b, 0, j]
                    + Rj[b, i, 1] * inertia[b, 1, j]
                    + Rj[b, i, 2] * inertia[b, 2, j]
                )
        for i in range(3):
            for j in range(3):
                Iw[i, j] = RI[i, 0] * Rj[b, j, 0] + RI[i, 1] * Rj[b, j, 1] + RI[i, 2] * Rj[b, j, 2]
        for k in range(n):
            if not support[b, k]:
                continue
            if prismatic[k]:
                for i in range(3):
                    v[k, i] = z[k, i]
                    w[k, i] = 0.0
            else:  # z × (c − o)
                rx, ry, rz = c[0] - pj[k, 0], c[1] - pj[k, 1], c[2] - pj[k, 2]
                v[k, 0] = z[k, 1] * rz - z[k, 2] * ry
                v[k, 1] = z[k, 2] * rx - z[k, 0] * rz
                v[k, 2] = z[k, 0] * ry - z[k, 1] * rx
                for i in range(3):
                    w[k, i] = z[k, i]
        for k in range(n):
            if not support[b, k]:
                continue
            for j in range(k, n):
                if not support[b, j]:
                    continue
                s = m * (v[k, 0] * v[j, 0] + v[k, 1] * v[j, 1] + v[k, 2] * v[j, 2])
                for i in range(3):
                    s += w[k, i] * (Iw[i, 0] * w[j, 0] + Iw[i, 1] * w[j, 1] + Iw[i, 2] * w[j, 2])
                H[k, j] += s
    for k in range(n):
        for j in range(k + 1, n):
            H[j, k] = H[k, j]
