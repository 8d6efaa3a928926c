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


def predicted_pose(pose: FloatArray, rate: FloatArray, tau_s: float) -> FloatArray:
    """The pose after `tau_s` at the constant rate `rate`: the position moved by ṗ τ, the
    orientation turned by the rotation vector ω τ (left-multiplied, world frame).

    In plain floats: the re-planner asks for it every cycle, and as numpy on 3- and 4-vectors it
    cost ~30 µs (12 calls) where this takes ~3 µs."""
    px, py, pz, qx, qy, qz, qw = np.asarray(pose, dtype=float).tolist()
    vx, vy, vz, wx, wy, wz = np.asarray(rate, dtype=float).tolist()
    tau = float(tau_s)
    out = [px + vx * tau, py + vy * tau, pz + vz * tau, qx, qy, qz, qw]
    tx, ty, tz = wx * tau, wy * tau, wz * tau
    angle = math.sqrt(tx * tx + ty * ty + tz * tz)
    if angle > 0.0:
        half = 0.5 * angle
        s = math.sin(half)
        ax, ay, az, aw = tx / angle * s, ty / angle * s, tz / angle * s, math.cos(half)
        # (ax, ay, az, aw) ⊗ (qx, qy, qz, qw), both xyzw
        rx = aw * qx + ax * qw + ay * qz - az * qy
        ry = aw * qy - ax * qz + ay * qw + az * qx
        rz = aw * qz + ax * qy - ay * qx + az * qw
        rw = aw * qw - ax * qx - ay * qy - az * qz
        norm = math.sqrt(rx * rx + ry * ry + rz * rz + rw * rw)
        out[3:] = [rx / norm, ry / norm, rz / norm, rw / norm]
    return np.array(out)
