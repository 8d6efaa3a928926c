"""The platform's motion as the controller can know it: its rate from two measured poses, and the
pose that rate predicts a little later (ke-plan's feedforward and its re-planning under drift).

Poses are world-frame xyz + quaternion xyzw (planner/robot/frames.py); a rate is (6,): the linear
velocity (m/s) then the angular velocity ω (rad/s), both in the world frame.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from planner.robot.frames import pose_rotation_translation

FloatArray = NDArray[np.float64]

ZERO_RATE = np.zeros(6)
ZERO_RATE.flags.writeable = False


def pose_rate(earlier: FloatArray, later: FloatArray, span_s: float) -> FloatArray:
    """[ṗ; ω] from two poses `span_s` apart (the skew part of R_later R_earlierᵀ: first order in
    the turn, which for a platform is a few milliradians per second)."""
    R0, p0 = pose_rotation_translation(np.asarray(earlier, dtype=float))
    R1, p1 = pose_rotation_translation(np.asarray(later, dtype=float))
    turn = R1 @ R0.T
    skew = 0.5 * (turn - turn.T)
    omega = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
    return np.concatenate([(p1 - p0) / span_s, omega / span_s])


def _quat_multiply(a: FloatArray, b: FloatArray) -> FloatArray:
    """a ⊗ b, both xyzw."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def predicted_pose(pose: FloatArray, rate: FloatArray, tau_s: float) -> FloatArray:
    """The pose after `tau_s` at the constant rate `rate`."""
    pose = np.asarray(pose, dtype=float)
    out = pose.copy()
    out[:3] = pose[:3] + rate[:3] * tau_s
    turn = rate[3:] * tau_s
    angle = float(np.linalg.norm(turn))
    if angle > 0.0:
        half = 0.5 * angle
        dq = np.concatenate([turn / angle * math.sin(half), [math.cos(half)]])
        q = _quat_multiply(dq, pose[3:7])
        out[3:7] = q / np.linalg.norm(q)
    return out
