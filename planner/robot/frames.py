"""Platform pose handling: world (bridge) frame ↔ robot-base frame.

A pose is a length-7 array: position xyz (m) and quaternion xyzw, world frame.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit

FloatArray = NDArray[np.float64]

IDENTITY_POSE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])


def pose_from_xy_yaw(x: float, y: float, yaw: float, z: float = 0.0) -> FloatArray:
    return np.array([x, y, z, 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)])


def quat_to_matrix(qxyzw: FloatArray) -> FloatArray:
    """Rotation matrix of a unit quaternion xyzw (any array-like of 4 numbers)."""
    return quat_matrix(np.asarray(qxyzw, dtype=float))


@njit
def quat_matrix(q: FloatArray) -> FloatArray:
    """Rotation matrix of a unit quaternion xyzw, float array (compiled: planner/jit.py)."""
    x, y, z, w = q[0], q[1], q[2], q[3]
    R = np.empty((3, 3))
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - z * w)
    R[0, 2] = 2 * (x * z + y * w)
    R[1, 0] = 2 * (x * y + z * w)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - x * w)
    R[2, 0] = 2 * (x * z - y * w)
    R[2, 1] = 2 * (y * z + x * w)
    R[2, 2] = 1 - 2 * (x * x + y * y)
    return R


def pose_rotation_translation(pose: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(R, p): base-frame vector v ↦ world R v + p."""
    return quat_to_matrix(pose[3:7]), np.asarray(pose[:3], dtype=float)
