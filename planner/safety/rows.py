"""The constraint-row type every safety row source returns and the QP builder stacks: G q̇ ≤ h,
and the pair distances the collision rows are built from (`PairDistances`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass
class ConstraintRows:
    """Inequality rows G q̇ ≤ h for this cycle plus what was measured to build them."""

    G: FloatArray
    h: FloatArray
    distances: FloatArray = field(default_factory=lambda: np.zeros(0))
    points: list[str] = field(default_factory=list)
    obstacles: list[str] = field(default_factory=list)
    min_clearance: float = float("inf")


@dataclass(frozen=True)
class PairDistances:
    """Every (shape, member) pair of one cycle, robot-base frame, pairs in row-major order
    (shape i, member j) ↦ i · n_members + j."""

    shape_names: tuple[str, ...]
    member_names: tuple[str, ...]
    distance: FloatArray
    """(S, P) signed distance (m), radius subtracted; < 0 is penetration. inf for a feature row
    (`<shape>@…`) left out: its pair is beyond the influence distance, or it is at the pair's own
    nearest point."""
    normal: FloatArray
    """(S, P, 3) unit normal from the member to the shape."""
    robot_point: FloatArray
    """(S, P, 3) robot-side witness on the shape's axis (segment point)."""
    obstacle_point: FloatArray
    """(S, P, 3) member-side witness."""

    @property
    def min_clearance(self) -> float:
        return float(self.distance.min()) if self.distance.size else float("inf")

    def closest_pair(self) -> tuple[str, str, float]:
        i, j = np.unravel_index(int(np.argmin(self.distance)), self.distance.shape)
        return self.shape_names[i], self.member_names[j], float(self.distance[i, j])
