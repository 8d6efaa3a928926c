"""Table I of the paper as a product of exponentials: the independent oracle for
the URDF's kinematics (tests compare pinocchio's FK and Jacobian with this).

T(q) = e^[S1]q1 · … · e^[S5]q5 · M, with screw axes S_i = (ω_i, v_i) in the base frame.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

L1, L2, L3, L4, L5 = 0.614, 2.4585, 0.173, 4.03, 4.52885
"""Table I's structural lengths (m)."""

EE_OFFSET_M = 0.3
"""ASSUMPTION (paper silent): the detection platform point is 0.3 m above the joint-5 axis."""

SCREW_AXES = np.array(
    [
        # ω                v
        [0, 0, 1, 0, 0, 0],
        [1, 0, 0, 0, L1, -L2],
        [0, 0, 0, 0, 0, -1],
        [1, 0, 0, 0, L1 - L4, -L2 - L3],
        [1, 0, 0, 0, L1 - L4 + 0.327, -L2 - L3 + L5],
    ],
    dtype=float,
)

HOME_EE = np.array([0.0, L2 + L3 - L5, L1 - L4 + 0.327 + EE_OFFSET_M])
"""End-effector position at q = 0 (the translation of M)."""


def _skew(w: FloatArray) -> FloatArray:
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def screw_exp(screw: FloatArray, theta: float) -> FloatArray:
    """4×4 matrix exponential of a unit screw times θ (Lynch & Park, Prop. 3.25)."""
    w, v = screw[:3], screw[3:]
    T = np.eye(4)
    if np.linalg.norm(w) < 1e-12:
        T[:3, 3] = v * theta
        return T
    W = _skew(w)
    R = np.eye(3) + np.sin(theta) * W + (1 - np.cos(theta)) * W @ W
    G = np.eye(3) * theta + (1 - np.cos(theta)) * W + (theta - np.sin(theta)) * W @ W
    T[:3, :3] = R
    T[:3, 3] = G @ v
    return T


def _adjoint(T: FloatArray) -> FloatArray:
    R, p = T[:3, :3], T[:3, 3]
    Ad = np.zeros((6, 6))
    Ad[:3, :3] = R
    Ad[3:, 3:] = R
    Ad[3:, :3] = _skew(p) @ R
    return Ad


def poe_fk(q: FloatArray) -> FloatArray:
    """End-effector position (m) by the PoE formula."""
    T = np.eye(4)
    for screw, theta in zip(SCREW_AXES, q, strict=True):
        T = T @ screw_exp(screw, float(theta))
    return T[:3, :3] @ np.zeros(3) + T[:3, 3] + T[:3, :3] @ HOME_EE


def poe_position_jacobian(q: FloatArray) -> FloatArray:
    """∂x/∂q (3, 5) from the space Jacobian: ẋ = v_s + ω_s × x."""
    T = np.eye(4)
    Js = np.zeros((6, 5))
    for i, (screw, theta) in enumerate(zip(SCREW_AXES, q, strict=True)):
        Js[:, i] = _adjoint(T) @ screw
        T = T @ screw_exp(screw, float(theta))
    x = poe_fk(q)
    w, v = Js[:3], Js[3:]
    return np.asarray(v + np.cross(w.T, x).T)
