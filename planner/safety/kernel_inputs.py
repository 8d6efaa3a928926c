"""The compiled collision kernel's inputs as named structures (numba takes NamedTuples as they
are): the measured shapes (`KernelShapes`), the damper settings (`DamperParams`); the prisms are
`planner.geometry.prism.PrismTables` and the chain `SerialChain.arrays`."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class KernelShapes(NamedTuple):
    """The measured shapes, end points in their joint's frame: the robot's shapes first, then
    their features (see `measure_pairs`)."""

    joint: NDArray[np.int64]
    """(S,) joint frame each shape rides on."""
    a: FloatArray
    """(S, 3) axis start."""
    b: FloatArray
    """(S, 3) axis end (== a for a sphere)."""
    radius: FloatArray
    """(S,) radius (m)."""
    features: NDArray[np.int64]
    """(S0, 3) rows of each robot shape's end sphere a, end sphere b and nearest prism edge
    (−1: none)."""


class DamperParams(NamedTuple):
    """The damper's settings (SI units)."""

    d_s: float
    """safety distance (m)."""
    delta: float
    """damping gain δ (1/s)."""
    influence: float
    """distance within which a pair gets a row (m)."""
    dt: float
    """control period (s)."""
    max_platform_speed: float
    """above this (m/s or rad/s) the platform's motion is not fed forward."""
    braking_share: float
    """share of the acceleration limit the braking profile may use."""
    min_accel: float
    """floor of the braking profile's deceleration."""
