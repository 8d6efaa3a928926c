"""The end-effector reference x_ref(t), ẋ_ref(t) along the waypoints P1 → … → Pn.

ASSUMPTION (paper silent on the time law): straight segments between
waypoints, each with a quintic (minimum-jerk) time law s(τ) = 10τ³ − 15τ⁴ + 6τ⁵
over its own duration, so the end effector starts and stops at rest at every
waypoint (the four phases of Fig. 7), with an optional hold before the first
and after the last. Positions in metres, world (bridge) frame; time in seconds.
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.errors import ScenarioError

FloatArray = NDArray[np.float64]


def quintic(tau: float) -> tuple[float, float, float]:
    """s, ds/dτ, d²s/dτ² of the minimum-jerk law at τ ∈ [0, 1]."""
    t = min(max(tau, 0.0), 1.0)
    s = t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
    ds = 30.0 * t * t * (1.0 - t) * (1.0 - t)
    dds = 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t)
    return s, ds, dds


@dataclass(frozen=True)
class WaypointPath:
    waypoints: FloatArray
    """(k, 3) world-frame points (m)."""
    durations: FloatArray
    """(k − 1,) seconds per segment."""
    hold_start: float = 0.0
    hold_end: float = 0.0

    def __post_init__(self) -> None:
        w = np.asarray(self.waypoints, dtype=float)
        d = np.asarray(self.durations, dtype=float)
        if w.ndim != 2 or w.shape[1] != 3 or w.shape[0] < 2:
            raise ScenarioError("path.waypoints", "needs at least two [x, y, z] points")
        if d.shape != (w.shape[0] - 1,):
            raise ScenarioError(
                "path.durations", f"needs {w.shape[0] - 1} values (one per segment), got {d.size}"
            )
        if not np.all(np.isfinite(w)):
            raise ScenarioError("path.waypoints", "must be finite numbers")
        if not np.all(np.isfinite(d)) or np.any(d <= 0):
            raise ScenarioError("path.durations", "must be positive seconds")
        if self.hold_start < 0 or self.hold_end < 0:
            raise ScenarioError("path.hold", "hold times must be ≥ 0 s")
        object.__setattr__(self, "waypoints", w)
        object.__setattr__(self, "durations", d)
        starts = self.hold_start + np.concatenate(([0.0], np.cumsum(d)))
        object.__setattr__(self, "_starts", starts)
        # the per-cycle lookup in plain floats: `sample` is called every control cycle, and each
        # numpy call on a 3-vector costs about a microsecond, the arithmetic a few nanoseconds
        object.__setattr__(self, "_start_list", starts.tolist())
        object.__setattr__(
            self,
            "_segments",
            [(w[i].tolist(), (w[i + 1] - w[i]).tolist(), float(d[i])) for i in range(d.size)],
        )

    @property
    def duration(self) -> float:
        """Total time (s) from start to the end of the final hold."""
        return float(self.hold_start + self.durations.sum() + self.hold_end)

    def segment_at(self, t: float) -> int:
        starts: list[float] = self._start_list  # type: ignore[attr-defined]
        return min(max(bisect_right(starts, t) - 1, 0), len(starts) - 2)

    def sample(self, t: float) -> tuple[FloatArray, FloatArray]:
        """x_ref(t) (m) and ẋ_ref(t) (m/s)."""
        starts: list[float] = self._start_list  # type: ignore[attr-defined]
        if t <= starts[0]:
            return self.waypoints[0].copy(), np.zeros(3)
        if t >= starts[-1]:
            return self.waypoints[-1].copy(), np.zeros(3)
        i = self.segment_at(t)
        w, delta, T = self._segments[i]  # type: ignore[attr-defined]
        s, ds, _ = quintic((t - starts[i]) / T)
        v = ds / T
        # the same IEEE operations, element by element, as w_i + s (w_{i+1} − w_i) on arrays
        return (
            np.array([w[0] + s * delta[0], w[1] + s * delta[1], w[2] + s * delta[2]]),
            np.array([v * delta[0], v * delta[1], v * delta[2]]),
        )

    def peak_speed(self) -> float:
        """Largest reference speed (m/s): 1.875 L/T for the quintic law."""
        lengths = np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1)
        return float(np.max(1.875 * lengths / self.durations))
