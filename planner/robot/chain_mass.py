"""The joint-space inertia matrix M(q) of a serial chain in compiled code: the matrix pinocchio's
`crba` gives (its Python binding's symmetric one) to rounding, without a Python call per cycle.
The closed-loop blocks (planner/sim/closed_loop_kernel.py) and the batched open-loop replay
(planner/planners/open_loop_kernel.py) share it."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from planner.jit import njit

FloatArray = NDArray[np.float64]


def chain_bodies(model: pin.Model) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(mass (n,) kg, centre of mass (n, 3) m, rotational inertia about it (n, 3, 3) kg·m²,
    armature (n,)) of the body each joint moves (pinocchio's `model.inertias[k + 1]`, in joint
    k's frame, fixed links already merged), as `mass_matrix_into` takes them."""
    bodies = list(model.inertias)[1:]  # body k moved by joint k (0: the universe)
    return (
        np.array([b.mass for b in bodies], dtype=float),
        np.array([b.lever for b in bodies], dtype=float).reshape(-1, 3),
        np.array([b.inertia for b in bodies], dtype=float).reshape(-1, 3, 3),
        np.array(model.armature, dtype=float),
    )


@njit
def mass_matrix_into(
    R: FloatArray,
    p: FloatArray,
    parent: NDArray[np.int64],
    axis: FloatArray,
    prismatic: NDArray[np.bool_],
    support: NDArray[np.bool_],
    mass: FloatArray,
    lever: FloatArray,
    inertia: FloatArray,
    armature: FloatArray,
    M: FloatArray,
) -> None:
    """M(q) (n, n) into M, by composite rigid bodies, from the joint frames (R, p) in the base
    frame (`chain_frames`) and the chain's bodies (`chain_bodies`); armature added to the
    diagonal as crba adds it.

    Everything is expressed in the base frame about its origin: body k's centre c, first moment
    h = m c, inertia about the origin I_O = R I Rᵀ + m (|c|² E − c cᵀ); the composites summed
    from the tip; joint j's motion (v_O, ω) = (o_j × z_j, z_j) (revolute) or (z_j, 0)
    (prismatic), and M[i, j] = v_i · p_j + ω_i · L_j for i on j's path to the base, with (p_j, L_j)
    the momentum of j's composite moving with joint j's unit motion. The same matrix as
    pinocchio's to rounding (its sums run in local frames)."""
    n = axis.shape[0]
    cm = np.empty(n)
    ch = np.empty((n, 3))
    cI = np.empty((n, 3, 3))
    v = np.empty((n, 3))
    w = np.empty((n, 3))
    c = np.empty(3)
    RI = np.empty((3, 3))
    for b in range(n):
        m = mass[b]
        for i in range(3):
            c[i] = p[b, i] + R[b, i, 0] * lever[b, 0] + R[b, i, 1] * lever[b, 1]
            c[i] += R[b, i, 2] * lever[b, 2]
        for i in range(3):
            for j in range(3):
                RI[i, j] = (
                    R[b, i, 0] * inertia[b, 0, j]
                    + R[b, i, 1] * inertia[b, 1, j]
                    + R[b, i, 2] * inertia[b, 2, j]
                )
        cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2]
        for i in range(3):
            for j in range(3):
                s = RI[i, 0] * R[b, j, 0] + RI[i, 1] * R[b, j, 1] + RI[i, 2] * R[b, j, 2]
                s -= m * c[i] * c[j]
                if i == j:
                    s += m * cc
                cI[b, i, j] = s
            ch[b, i] = m * c[i]
        cm[b] = m
    for b in range(n - 1, -1, -1):
        a = parent[b]
        if a >= 0:
            cm[a] += cm[b]
            for i in range(3):
                ch[a, i] += ch[b, i]
                for j in range(3):
                    cI[a, i, j] += cI[b, i, j]
    for j in range(n):
        z0 = R[j, 0, 0] * axis[j, 0] + R[j, 0, 1] * axis[j, 1] + R[j, 0, 2] * axis[j, 2]
        z1 = R[j, 1, 0] * axis[j, 0] + R[j, 1, 1] * axis[j, 1] + R[j, 1, 2] * axis[j, 2]
        z2 = R[j, 2, 0] * axis[j, 0] + R[j, 2, 1] * axis[j, 1] + R[j, 2, 2] * axis[j, 2]
        if prismatic[j]:
            v[j, 0], v[j, 1], v[j, 2] = z0, z1, z2
            w[j, 0], w[j, 1], w[j, 2] = 0.0, 0.0, 0.0
        else:
            o0, o1, o2 = p[j, 0], p[j, 1], p[j, 2]
            v[j, 0] = o1 * z2 - o2 * z1
            v[j, 1] = o2 * z0 - o0 * z2
            v[j, 2] = o0 * z1 - o1 * z0
            w[j, 0], w[j, 1], w[j, 2] = z0, z1, z2
    for j in range(n):
        m = cm[j]
        v0, v1, v2 = v[j, 0], v[j, 1], v[j, 2]
        w0, w1, w2 = w[j, 0], w[j, 1], w[j, 2]
        h0, h1, h2 = ch[j, 0], ch[j, 1], ch[j, 2]
        # p = m v + ω × h;  L = h × v + I_O ω
        p0 = m * v0 + (w1 * h2 - w2 * h1)
        p1 = m * v1 + (w2 * h0 - w0 * h2)
        p2 = m * v2 + (w0 * h1 - w1 * h0)
        L0 = (h1 * v2 - h2 * v1) + (cI[j, 0, 0] * w0 + cI[j, 0, 1] * w1 + cI[j, 0, 2] * w2)
        L1 = (h2 * v0 - h0 * v2) + (cI[j, 1, 0] * w0 + cI[j, 1, 1] * w1 + cI[j, 1, 2] * w2)
        L2 = (h0 * v1 - h1 * v0) + (cI[j, 2, 0] * w0 + cI[j, 2, 1] * w1 + cI[j, 2, 2] * w2)
        for i in range(n):
            if i == j or (i < j and support[j, i]):
                e = v[i, 0] * p0 + v[i, 1] * p1 + v[i, 2] * p2
                e += w[i, 0] * L0 + w[i, 1] * L1 + w[i, 2] * L2
                M[i, j] = e
                M[j, i] = e
            elif i < j:
                M[i, j] = 0.0
                M[j, i] = 0.0
        M[j, j] += armature[j]
