"""Run metrics as small pure functions over per-cycle arrays (no I/O).

Conventions (SI units; N cycles, n joints; arrays are cycle-major):
* `q`, `dq` are the *measured* joint states of cycles 0..N−1 (what the record's
  `q`, `dq` hold), sampled every `dt`.
* Accelerations are forward differences of the measured velocities,
  q̈_k = (q̇_{k+1} − q̇_k)/Δt for k = 0..N−2 — the quantity eq. (11c) bounds.
* Energies integrate per-cycle samples with the rectangle rule over Δt (each
  cycle's value holds for its period, as the commands do).
* Limit checks allow a relative tolerance `rtol` of the limit (plus `atol`)
  so round-off at an active bound is not counted as a violation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.robot.model import JointLimits, RobotModel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def kinetic_energy_series(M: FloatArray, dq: FloatArray) -> FloatArray:
    """K_k = ½ q̇_kᵀ M_k q̇_k for M of shape (N, n, n) and dq (N, n)."""
    return 0.5 * np.einsum("ki,kij,kj->k", dq, M, dq)


def mass_matrices(model: RobotModel, q: FloatArray) -> FloatArray:
    """M(q_k) for every row of q: (N, n, n)."""
    return np.stack([model.mass_matrix(qk) for qk in np.atleast_2d(q)])


@dataclass(frozen=True)
class EnergyStats:
    mean: float
    max: float
    integral: float


def energy_stats(series: FloatArray, dt: float) -> EnergyStats:
    """Mean, max and ∫ dt (rectangle rule) of a per-cycle energy or power series."""
    s = np.asarray(series, dtype=float)
    if s.size == 0:
        return EnergyStats(0.0, 0.0, 0.0)
    return EnergyStats(float(s.mean()), float(s.max()), float(s.sum() * dt))


def forward_difference(v: FloatArray, dt: float) -> FloatArray:
    """(v_{k+1} − v_k)/Δt, one row fewer than v."""
    return np.diff(np.asarray(v, dtype=float), axis=0) / dt


def joint_torques(model: RobotModel, q: FloatArray, dq: FloatArray, ddq: FloatArray) -> FloatArray:
    """τ_k = RNEA(q_k, q̇_k, q̈_k) for every row (N, n)."""
    return np.stack([model.inverse_dynamics(a, b, c) for a, b, c in zip(q, dq, ddq, strict=True)])


def mechanical_energy(tau: FloatArray, dq: FloatArray, dt: float) -> float:
    """∫ Σ_i |τ_i q̇_i| dt (J): the actuators' absolute mechanical work."""
    return float(np.sum(np.abs(np.asarray(tau) * np.asarray(dq))) * dt)


def mechanical_energy_of_run(model: RobotModel, q: FloatArray, dq: FloatArray, dt: float) -> float:
    """Mechanical energy from measured states: q̈ by forward difference, τ by inverse
    dynamics at cycles 0..N−2."""
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    if q.shape[0] < 2:
        return 0.0
    ddq = forward_difference(dq, dt)
    tau = joint_torques(model, q[:-1], dq[:-1], ddq)
    return mechanical_energy(tau, dq[:-1], dt)


@dataclass(frozen=True)
class TrackingStats:
    rms: float
    max: float


def tracking_error(x_ref: FloatArray, x: FloatArray) -> TrackingStats:
    """RMS and max of ‖x_ref − x‖ over the cycles (m)."""
    e = np.linalg.norm(np.asarray(x_ref, dtype=float) - np.asarray(x, dtype=float), axis=1)
    if e.size == 0:
        return TrackingStats(0.0, 0.0)
    return TrackingStats(float(np.sqrt(np.mean(e**2))), float(e.max()))


def _outside(
    values: FloatArray, lo: FloatArray, hi: FloatArray, rtol: float, atol: float
) -> NDArray[np.bool_]:
    span = np.maximum(np.abs(lo), np.abs(hi))
    tol = rtol * span + atol
    return (values < lo - tol) | (values > hi + tol)


@dataclass(frozen=True)
class LimitViolations:
    """Per-joint counts of cycles outside each limit, and cycles where any joint is outside."""

    position: IntArray
    velocity: IntArray
    acceleration: IntArray
    position_cycles: int
    velocity_cycles: int
    acceleration_cycles: int
    max_acceleration_ratio: FloatArray
    """max_k |q̈_k,i| / q̈_max,i per joint (> 1: the limit was exceeded)."""


def limit_violations(
    q: FloatArray,
    dq: FloatArray,
    limits: JointLimits,
    dt: float,
    rtol: float = 1.0e-6,
    atol: float = 1.0e-12,
) -> LimitViolations:
    """Violations of the position, velocity and acceleration limits by measured states."""
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    n = q.shape[1]
    ddq = forward_difference(dq, dt) if q.shape[0] > 1 else np.zeros((0, n))
    pos = _outside(q, limits.q_min, limits.q_max, rtol, atol)
    vel = _outside(dq, -limits.dq_max, limits.dq_max, rtol, atol)
    acc = _outside(ddq, -limits.ddq_max, limits.ddq_max, rtol, atol)
    ratio = np.max(np.abs(ddq), axis=0) / limits.ddq_max if ddq.shape[0] else np.zeros(n)
    return LimitViolations(
        pos.sum(axis=0).astype(np.int64),
        vel.sum(axis=0).astype(np.int64),
        acc.sum(axis=0).astype(np.int64),
        int(pos.any(axis=1).sum()),
        int(vel.any(axis=1).sum()),
        int(acc.any(axis=1).sum()),
        ratio,
    )


@dataclass(frozen=True)
class ClearanceStats:
    min_clearance: float
    collision_cycles: int


def clearance_stats(min_clearance: FloatArray) -> ClearanceStats:
    """Smallest clearance (m, inf if nothing was measured) and cycles with clearance < 0."""
    c = np.asarray(min_clearance, dtype=float)
    if c.size == 0:
        return ClearanceStats(float("inf"), 0)
    return ClearanceStats(float(np.min(c)), int(np.sum(c < 0.0)))


def percentiles(values: FloatArray, qs: tuple[float, ...] = (50.0, 99.0)) -> tuple[float, ...]:
    """Percentiles of a per-cycle series (e.g. solve time); NaN for an empty series."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return tuple(float("nan") for _ in qs)
    return tuple(float(x) for x in np.percentile(v, qs))


def joint_motion(q: FloatArray, dq: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    """Per joint: range max q − min q, and path length ∫|q̇| dt (rad; m for joint 3)."""
    q = np.asarray(q, dtype=float)
    return q.max(axis=0) - q.min(axis=0), np.abs(np.asarray(dq, dtype=float)).sum(axis=0) * dt
