"""Small compiled helpers of the `ke-qp` cycle (ke_qp_kernel.py): finiteness tests, the
identity pose, the end effector's position and Jacobian from the chain's frames, and a monotonic
clock for the solve time."""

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
