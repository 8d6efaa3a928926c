"""The platform disturbance (section III.C): the mobile platform does not hold
its nominal pose, so the bridge moves in the robot-base frame.

ASSUMPTION (paper silent on the disturbance): a smooth, seeded, band-limited
random process — a sum of four sinusoids with random phases and periods in
[period/2, 2·period], scaled so the largest |offset| over the run equals the
set magnitude — for the lateral offset (world y, m), the heading (yaw, rad) and
optionally the along-track offset (world x, m). It starts at zero with a
smooth ramp (no jump at t = 0), so every run starts on the nominal pose.

Optionally the platform's acceleration is bounded (`accel_max_mps2`): the
acceleration of a bridge point `HEADING_LEVER_M` from the turret axis, summed
over the three components' peaks, stays at or below the bound. The drawn
disturbance is then played slower (all periods and the ramp stretched by one
common factor, the magnitudes kept), as a platform that wanders the same
distance at a lower speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from planner.errors import PlannerError
from planner.robot.frames import pose_from_xy_yaw

FloatArray = NDArray[np.float64]

HEADING_LEVER_M = 2.5
"""m: distance from the turret axis at which a heading acceleration is counted as linear
acceleration for the bound (the bridge members within the arm's reach are ≤ 2.5 m away)."""
_DRAWN_TERMS = 4
"""Sinusoids per drawn signal (`_signal`)."""
_GRID_S = 0.02
"""s: the bound is checked on this grid, the simulator's control period."""


@dataclass(frozen=True)
class DriftSignal:
    amplitudes: FloatArray
    periods: FloatArray
    phases: FloatArray
    scale: float
    ramp_s: float

    def __post_init__(self) -> None:
        # the per-cycle value in plain floats (called every control cycle for each component:
        # eight numpy calls on 4-vectors cost microseconds, the arithmetic nanoseconds)
        object.__setattr__(
            self,
            "_terms",
            list(
                zip(
                    self.amplitudes.tolist(),
                    self.periods.tolist(),
                    self.phases.tolist(),
                    strict=True,
                )
            )
            if self.amplitudes.size == _DRAWN_TERMS
            else None,  # another count: np.sum may add in another order, the array path is used
        )
        object.__setattr__(self, "_at_zero", float(np.sum(self.amplitudes * np.sin(self.phases))))

    def __call__(self, t: float) -> float:
        if self.scale == 0.0:
            return 0.0
        # Σ a_i sin(2π t / T_i + φ_i) term by term in the order np.sum adds 4 terms, the same
        # IEEE operations as the array expression (libm's sin, which numpy's float64 sin calls)
        terms = self._terms  # type: ignore[attr-defined]
        if terms is None:
            raw = float(
                np.sum(self.amplitudes * np.sin(2 * math.pi * t / self.periods + self.phases))
            )
            raw -= self._at_zero  # type: ignore[attr-defined]
            ramp = 1.0 if t >= self.ramp_s else 0.5 - 0.5 * math.cos(math.pi * t / self.ramp_s)
            return self.scale * raw * ramp
        c = 2 * math.pi * t
        raw = 0.0
        for i, (a, period, phase) in enumerate(terms):
            term = a * math.sin(c / period + phase)
            raw = term if i == 0 else raw + term
        raw -= self._at_zero  # type: ignore[attr-defined]  # zero at t = 0
        ramp = 1.0 if t >= self.ramp_s else 0.5 - 0.5 * math.cos(math.pi * t / self.ramp_s)
        return self.scale * raw * ramp

    def derivatives(self, ts: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Value and second time derivative at the times `ts` (s): exact, product rule on
        the sinusoids and the raised-cosine ramp."""
        w = 2 * math.pi / self.periods
        arg = np.outer(ts, w) + self.phases
        raw = np.sin(arg) @ self.amplitudes - float(np.sum(self.amplitudes * np.sin(self.phases)))
        d1 = np.cos(arg) @ (self.amplitudes * w)
        d2 = -(np.sin(arg) @ (self.amplitudes * w * w))
        c = math.pi / self.ramp_s
        inside = ts < self.ramp_s
        r = np.where(inside, 0.5 - 0.5 * np.cos(c * ts), 1.0)
        r1 = np.where(inside, 0.5 * c * np.sin(c * ts), 0.0)
        r2 = np.where(inside, 0.5 * c * c * np.cos(c * ts), 0.0)
        return self.scale * raw * r, self.scale * (d2 * r + 2 * d1 * r1 + raw * r2)

    def stretched(self, factor: float) -> DriftSignal:
        return replace(self, periods=self.periods * factor, ramp_s=self.ramp_s * factor)


def _normalised(sig: DriftSignal, magnitude: float, duration: float) -> DriftSignal:
    """The signal scaled so its largest |value| over [0, duration] is `magnitude`."""
    if magnitude == 0.0:
        return replace(sig, scale=0.0)
    ts = np.linspace(0.0, max(duration, 1e-9), 2001)
    value, _ = replace(sig, scale=1.0).derivatives(ts)
    peak = float(np.max(np.abs(value))) or 1.0
    return replace(sig, scale=magnitude / peak)


def _signal(
    rng: np.random.Generator, magnitude: float, period: float, duration: float
) -> DriftSignal:
    amps = rng.uniform(0.5, 1.0, _DRAWN_TERMS)
    periods = period * np.exp(rng.uniform(math.log(0.5), math.log(2.0), _DRAWN_TERMS))
    phases = rng.uniform(0, 2 * math.pi, _DRAWN_TERMS)
    ramp = min(0.25 * period, max(duration, 1e-9))
    return _normalised(DriftSignal(amps, periods, phases, 1.0, ramp), magnitude, duration)


@dataclass(frozen=True)
class PlatformDisturbance:
    lateral: DriftSignal
    heading: DriftSignal
    along: DriftSignal

    def pose(self, t: float) -> FloatArray:
        """Platform pose in the world frame at time t (s): xyz + quaternion xyzw."""
        return pose_from_xy_yaw(self.along(t), self.lateral(t), self.heading(t))

    def peak_accel_mps2(self, duration_s: float) -> float:
        """Sum of the components' peak accelerations over [0, duration_s] (m/s²), the
        heading's counted at `HEADING_LEVER_M`: what the bound `accel_max_mps2` limits."""
        ts = np.arange(0.0, max(duration_s, 0.0) + _GRID_S, _GRID_S)
        total = 0.0
        for sig, lever in ((self.lateral, 1.0), (self.heading, HEADING_LEVER_M), (self.along, 1.0)):
            if sig.scale != 0.0:
                total += lever * float(np.max(np.abs(sig.derivatives(ts)[1])))
        return total


_MAX_STRETCH = 1000.0
"""Beyond this the drawn periods dwarf any run: the wander would be a slow creep, and then the
bound, not the drawing, decides its shape, so the bound is refused as too low instead."""


def _bounded(
    dist: PlatformDisturbance, magnitudes: tuple[float, float, float], duration: float, bound: float
) -> PlatformDisturbance:
    """`dist` played slower until its peak acceleration is within `bound` (m/s²)."""
    stretch = 1.0
    base = dist
    best = peak = dist.peak_accel_mps2(duration)
    while peak > bound:
        # a stretch by s divides the acceleration by s² at a fixed scale; the renormalisation
        # to the magnitude over the (fixed-length) run takes part of that back, hence the loop
        if stretch >= _MAX_STRETCH:
            raise PlannerError(
                f"platform drift: an acceleration bound of {bound} m/s² is too low for this"
                f" wander ({magnitudes[0]} m, {magnitudes[1]} rad) within {duration} s: played"
                f" up to {_MAX_STRETCH:.0f} times slower it still peaks at {best:.3g} m/s²"
            )
        stretch = min(stretch * max(math.sqrt(peak / bound), 1.01), _MAX_STRETCH)
        lat, head, along = (
            _normalised(s.stretched(stretch), m, duration)
            for s, m in zip((base.lateral, base.heading, base.along), magnitudes, strict=True)
        )
        dist = PlatformDisturbance(lat, head, along)
        peak = dist.peak_accel_mps2(duration)
        best = min(best, peak)
    return dist


def make_disturbance(
    seed: int,
    duration_s: float,
    lateral_m: float,
    heading_rad: float = 0.0,
    along_m: float = 0.0,
    period_s: float = 20.0,
    accel_max_mps2: float | None = None,
) -> PlatformDisturbance:
    rng = np.random.default_rng(seed)
    dist = PlatformDisturbance(
        lateral=_signal(rng, lateral_m, period_s, duration_s),
        heading=_signal(rng, heading_rad, period_s, duration_s),
        along=_signal(rng, along_m, period_s, duration_s),
    )
    if accel_max_mps2 is None:
        return dist
    if not accel_max_mps2 > 0.0:
        raise PlannerError(f"platform drift: accel_max_mps2 must be > 0, got {accel_max_mps2}")
    return _bounded(dist, (lateral_m, heading_rad, along_m), duration_s, accel_max_mps2)
