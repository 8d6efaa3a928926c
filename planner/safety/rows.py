"""The constraint-row type every safety row source returns and the QP builder stacks: G q̇ ≤ h."""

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


EMPTY_ROWS_N5 = ConstraintRows(np.zeros((0, 5)), np.zeros(0))
