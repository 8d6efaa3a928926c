"""Platform pose handling: world (bridge) frame ↔ robot-base frame.

A pose is a length-7 array: position xyz (m) and quaternion xyzw, world frame.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

IDENTITY_POSE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])


def pose_from_xy_yaw(x: float, y: float, yaw: float, z: float = 0.0) -> FloatArray:
    return np.array([x, y, z, 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)])


def quat_to_matrix(qxyzw: FloatArray) -> FloatArray:
    x, y, z, w = qxyzw
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def pose_rotation_translation(pose: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(R, p): base-frame vector v ↦ world R v + p."""
    return quat_to_matrix(pose[3:7]), np.asarray(pose[:3], dtype=float)
