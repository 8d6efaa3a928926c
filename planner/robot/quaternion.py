"""Unit quaternion xyzw → rotation matrix: the formula once, in plain arithmetic (no compiler).

`rotation_entries(x, y, z, w)` gives the nine entries of R, row by row, for floats or for numpy
arrays (elementwise); `quat_to_matrices` applies it to (N, 4) quaternions → (N, 3, 3). The
compiled per-cycle form is `planner.robot.frames.quat_matrix`, the same function compiled.
Importing this module loads no compiler (the log analysis uses it).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def rotation_entries(x: Any, y: Any, z: Any, w: Any) -> tuple[Any, ...]:
    """R00, R01, R02, R10, …, R22 of the unit quaternion (x, y, z, w) (floats or arrays)."""
    return (
        1 - 2 * (y * y + z * z),
        2 * (x * y - z * w),
        2 * (x * z + y * w),
        2 * (x * y + z * w),
        1 - 2 * (x * x + z * z),
        2 * (y * z - x * w),
        2 * (x * z - y * w),
        2 * (y * z + x * w),
        1 - 2 * (x * x + y * y),
    )


def quat_to_matrices(qxyzw: ArrayLike) -> FloatArray:
    """(N, 4) unit quaternions xyzw → (N, 3, 3) rotation matrices."""
    q = np.asarray(qxyzw, dtype=float)
    R = np.stack(rotation_entries(q[:, 0], q[:, 1], q[:, 2], q[:, 3]), axis=-1)
    return np.asarray(R.reshape(q.shape[0], 3, 3), dtype=float)
