"""The platform disturbance (section III.C): the mobile platform does not hold
its nominal pose, so the bridge moves in the robot-base frame.

ASSUMPTION (paper silent on the disturbance): a smooth, seeded, band-limited
random process — a sum of four sinusoids with random phases and periods in
[period/2, 2·period], scaled so the largest |offset| over the run equals the
set magnitude — for the lateral offset (world y, m), the heading (yaw, rad) and
optionally the along-track offset (world x, m). It starts at zero with a
smooth ramp (no jump at t = 0), so every run starts on the nominal pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.frames import pose_from_xy_yaw

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class DriftSignal:
    amplitudes: FloatArray
    periods: FloatArray
    phases: FloatArray
    scale: float
    ramp_s: float

    def __call__(self, t: float) -> float:
        if self.scale == 0.0:
            return 0.0
        raw = float(np.sum(self.amplitudes * np.sin(2 * math.pi * t / self.periods + self.phases)))
        raw -= float(np.sum(self.amplitudes * np.sin(self.phases)))  # zero at t = 0
        ramp = 1.0 if t >= self.ramp_s else 0.5 - 0.5 * math.cos(math.pi * t / self.ramp_s)
        return self.scale * raw * ramp


def _signal(
    rng: np.random.Generator, magnitude: float, period: float, duration: float
) -> DriftSignal:
    amps = rng.uniform(0.5, 1.0, 4)
    periods = period * np.exp(rng.uniform(math.log(0.5), math.log(2.0), 4))
    phases = rng.uniform(0, 2 * math.pi, 4)
    ramp = min(0.25 * period, max(duration, 1e-9))
    probe = DriftSignal(amps, periods, phases, 1.0, ramp)
    ts = np.linspace(0.0, max(duration, 1e-9), 2001)
    peak = max(abs(probe(float(t))) for t in ts) or 1.0
    return DriftSignal(amps, periods, phases, magnitude / peak if magnitude else 0.0, ramp)


@dataclass(frozen=True)
class PlatformDisturbance:
    lateral: DriftSignal
    heading: DriftSignal
    along: DriftSignal

    def pose(self, t: float) -> FloatArray:
        """Platform pose in the world frame at time t (s): xyz + quaternion xyzw."""
        return pose_from_xy_yaw(self.along(t), self.lateral(t), self.heading(t))


def make_disturbance(
    seed: int,
    duration_s: float,
    lateral_m: float,
    heading_rad: float = 0.0,
    along_m: float = 0.0,
    period_s: float = 20.0,
) -> PlatformDisturbance:
    rng = np.random.default_rng(seed)
    return PlatformDisturbance(
        lateral=_signal(rng, lateral_m, period_s, duration_s),
        heading=_signal(rng, heading_rad, period_s, duration_s),
        along=_signal(rng, along_m, period_s, duration_s),
    )
