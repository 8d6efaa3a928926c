"""Platform pose handling: world (bridge) frame ↔ robot-base frame.

A pose is a length-7 array: position xyz (m) and quaternion xyzw, world frame. The quaternion to
rotation matrix formula is planner/robot/quaternion.py's; `quat_matrix` is it compiled.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit, njit_inline
from planner.robot.quaternion import rotation_entries

FloatArray = NDArray[np.float64]

IDENTITY_POSE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])


def pose_from_xy_yaw(x: float, y: float, yaw: float, z: float = 0.0) -> FloatArray:
    return np.array([x, y, z, 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)])


def quat_to_matrix(qxyzw: FloatArray) -> FloatArray:
    """Rotation matrix of a unit quaternion xyzw (any array-like of 4 numbers)."""
    return quat_matrix(np.asarray(qxyzw, dtype=float))


_rotation_entries = njit_inline(rotation_entries)


@njit
def quat_matrix(q: FloatArray) -> FloatArray:
    """Rotation matrix of a unit quaternion xyzw, float array (`rotation_entries` compiled:
    planner/jit.py)."""
    R = np.empty((3, 3))
    quat_matrix_into(q, R)
    return R


@njit
def quat_matrix_into(q: FloatArray, R: FloatArray) -> None:
    """`quat_matrix` into R (3, 3), allocating nothing (the per-cycle kernels' scratch)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotation_entries(q[0], q[1], q[2], q[3])
    R[0, 0] = r00
    R[0, 1] = r01
    R[0, 2] = r02
    R[1, 0] = r10
    R[1, 1] = r11
    R[1, 2] = r12
    R[2, 0] = r20
    R[2, 1] = r21
    R[2, 2] = r22


def pose_rotation_translation(pose: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(R, p): base-frame vector v ↦ world R v + p."""
    return quat_to_matrix(pose[3:7]), np.asarray(pose[:3], dtype=float)
