"""Forward kinematics of a serial chain as a compiled loop, for the per-cycle collision kernel.

`chain_frames(q, *SerialChain.arrays[:5])` gives every joint frame (R (n, 3, 3), p (n, 3)) in the
base frame, composed as pinocchio's forwardKinematics does (oMi_k = oMi_parent · placement_k ·
exp(axis_k q_k)). pinocchio (`RobotModel`) is the reference; tests/planner/test_collision_kernel.py
holds the two equal to rounding.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit

FloatArray = NDArray[np.float64]


@njit
def chain_frames(
    q: FloatArray,
    parent: NDArray[np.int64],
    place_R: FloatArray,
    place_p: FloatArray,
    axis: FloatArray,
    prismatic: NDArray[np.bool_],
) -> tuple[FloatArray, FloatArray]:
    """Joint frames (R (n, 3, 3), p (n, 3)) in the base frame; parent[k] < k, −1 for the base."""
    n = q.shape[0]
    R = np.empty((n, 3, 3))
    p = np.empty((n, 3))
    chain_frames_into(
        q,
        parent,
        place_R,
        place_p,
        axis,
        prismatic,
        R,
        p,
        np.empty((3, 3)),
        np.empty((3, 3)),
        np.empty(3),
    )
    return R, p


@njit
def chain_frames_into(
    q: FloatArray,
    parent: NDArray[np.int64],
    place_R: FloatArray,
    place_p: FloatArray,
    axis: FloatArray,
    prismatic: NDArray[np.bool_],
    R: FloatArray,
    p: FloatArray,
    M: FloatArray,
    L: FloatArray,
    lp: FloatArray,
) -> None:
    """`chain_frames` into R (n, 3, 3) and p (n, 3), allocating nothing (M, L (3, 3) and lp (3,):
    scratch), for loops over many states (birm_logs' measured columns)."""
    for k in range(q.shape[0]):
        w0, w1, w2 = axis[k, 0], axis[k, 1], axis[k, 2]
        t0 = 0.0
        t1 = 0.0
        t2 = 0.0
        if prismatic[k]:
            for i in range(3):
                for j in range(3):
                    M[i, j] = 0.0
                M[i, i] = 1.0
            t0 = w0 * q[k]
            t1 = w1 * q[k]
            t2 = w2 * q[k]
        else:
            c = math.cos(q[k])
            s = math.sin(q[k])
            v = 1.0 - c
            M[0, 0] = c + v * w0 * w0
            M[0, 1] = v * w0 * w1 - s * w2
            M[0, 2] = v * w0 * w2 + s * w1
            M[1, 0] = v * w1 * w0 + s * w2
            M[1, 1] = c + v * w1 * w1
            M[1, 2] = v * w1 * w2 - s * w0
            M[2, 0] = v * w2 * w0 - s * w1
            M[2, 1] = v * w2 * w1 + s * w0
            M[2, 2] = c + v * w2 * w2
        # local = placement · motion
        PR = place_R[k]
        for i in range(3):
            for j in range(3):
                L[i, j] = PR[i, 0] * M[0, j] + PR[i, 1] * M[1, j] + PR[i, 2] * M[2, j]
            lp[i] = place_p[k, i] + PR[i, 0] * t0 + PR[i, 1] * t1 + PR[i, 2] * t2
        a = parent[k]
        if a < 0:
            for i in range(3):
                for j in range(3):
                    R[k, i, j] = L[i, j]
                p[k, i] = lp[i]
        else:
            for i in range(3):
                for j in range(3):
                    R[k, i, j] = R[a, i, 0] * L[0, j] + R[a, i, 1] * L[1, j] + R[a, i, 2] * L[2, j]
                p[k, i] = R[a, i, 0] * lp[0] + R[a, i, 1] * lp[1] + R[a, i, 2] * lp[2] + p[a, i]
