"""The velocity-level QP (21) as plain data, built apart from solving it.

    minimise    ½ q̇ᵀ H q̇ + fᵀ q̇
    subject to  J q̇ = ẋ            (task equality, m rows; may be empty)
                A q̇ ≤ b            (collision dampers, j rows; may be empty)
                lower ≤ q̇ ≤ upper  (Ω⁻, Ω⁺)

For the paper's problem H = M(q) and f = 0. A relaxed cycle (tracking given up
for safety) moves the equality into the cost: H = M + w JᵀJ, f = −w Jᵀẋ, J empty.
Units: q̇ in rad/s (m/s for the prismatic joint 3), ẋ in m/s.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def _empty_rows(n: int) -> FloatArray:
    return np.zeros((0, n))


@dataclass(frozen=True)
class VelocityQP:
    H: FloatArray
    J: FloatArray
    xdot: FloatArray
    lower: FloatArray
    upper: FloatArray
    A: FloatArray = field(default_factory=lambda: _empty_rows(5))
    b: FloatArray = field(default_factory=lambda: np.zeros(0))
    f: FloatArray | None = None

    @property
    def n(self) -> int:
        return int(self.H.shape[0])

    @property
    def linear(self) -> FloatArray:
        return np.zeros(self.n) if self.f is None else self.f

    def objective(self, dq: FloatArray) -> float:
        return float(0.5 * dq @ self.H @ dq + self.linear @ dq)

    def equality_residual(self, dq: FloatArray) -> float:
        """‖J q̇ − ẋ‖∞ (0 when there is no equality)."""
        if self.J.shape[0] == 0:
            return 0.0
        return float(np.max(np.abs(self.J @ dq - self.xdot)))

    def bound_violation(self, dq: FloatArray) -> float:
        """Largest amount by which q̇ leaves [lower, upper] (0 when inside)."""
        return float(max(0.0, np.max(self.lower - dq), np.max(dq - self.upper)))

    def inequality_violation(self, dq: FloatArray) -> float:
        """Largest amount by which A q̇ exceeds b (0 when inside or no rows)."""
        if self.A.shape[0] == 0:
            return 0.0
        return float(max(0.0, np.max(self.A @ dq - self.b)))

    def active_set(self, dq: FloatArray, tol: float = 1e-7) -> list[int]:
        """Active constraints by the log's convention: i = lower bound of joint i,
        n + i = upper bound of joint i, 2n + r = row r of A."""
        n = self.n
        active = [i for i in range(n) if dq[i] - self.lower[i] <= tol]
        active += [n + i for i in range(n) if self.upper[i] - dq[i] <= tol]
        if self.A.shape[0]:
            slack = self.b - self.A @ dq
            active += [2 * n + r for r in range(self.A.shape[0]) if slack[r] <= tol]
        return active
