"""The full 3-D segment–prism problem and the penetration depth, for the pairs that the 2-D
reduction of `prism_distance.PrismSet` cannot answer (a segment past a prism's x-range, or one
that may meet a prism). Inputs: the packed prisms (`PrismTables`) and n pairs (segment a_i → b_i
against prism j_i), world frame, metres; outputs flat over the pairs. Candidates and proof:
docs/geometry.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.geometry.prism import PrismTables

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]

__all__ = ["PrismPairs", "pairs_3d", "penetration"]

# Edge × segment directions shorter than this (relative to |u|) are skipped (as the general path).
_CROSS_TOL = 1e-12


@dataclass
class PrismPairs:
    """Per-pair results of the axis segment (no radius), flat over n pairs."""

    distance: FloatArray  # (n,)
    normal: FloatArray  # (n, 3)
    s: FloatArray  # (n,)
    seg: FloatArray  # (n, 3)
    poly: FloatArray  # (n, 3)
    maybe_inside: BoolArray  # (n,) segment meets the closed prism (candidates for penetration)


def pairs_3d(tab: PrismTables, a: FloatArray, b: FloatArray, j: IntArray) -> PrismPairs:
    """The full prism problem for n pairs (segment a_i→b_i vs prism j_i), see the module
    docstring for the candidates."""
    n = a.shape[0]
    K = tab.V.shape[1]
    V, Eh, Lk, N, c = tab.V[j], tab.Eh[j], tab.L[j], tab.N[j], tab.c[j]
    x0, x1 = tab.x0[j], tab.x1[j]
    u = b - a
    ux = u[:, 0]
    uyz = u[:, 1:]
    Ls = np.hypot(uyz[:, 0], uyz[:, 1])
    uu3 = ux * ux + Ls * Ls
    has = Ls > 0.0
    Linv = np.divide(1.0, Ls, out=np.zeros_like(Ls), where=has)
    e1 = uyz * Linv[:, None]
    e1[:, 0] += ~has
    e2 = np.stack([-e1[:, 1], e1[:, 0]], axis=1)
    # (1) end points and the crossings of x0, x1, against the whole prism
    hasx = ux != 0.0
    uxi = np.divide(1.0, ux, out=np.zeros_like(ux), where=hasx)
    sx0 = np.where(hasx, np.clip((x0 - a[:, 0]) * uxi, 0.0, 1.0), 0.0)
    sx1 = np.where(hasx, np.clip((x1 - a[:, 0]) * uxi, 0.0, 1.0), 1.0)
    sp = np.stack([np.zeros(n), np.ones(n), sx0, sx1], axis=1)  # (n, 4)
    X4 = a[:, None, :] + sp[..., None] * u[:, None, :]
    X4[:, 1] = b  # exactly
    W = X4[:, :, None, 1:] - V[:, None]  # (n, 4, K, 2)
    tau = np.einsum("nmkj,nkj->nmk", W, Eh)
    h = np.einsum("nmkj,nkj->nmk", W, N)
    cl = np.minimum(np.maximum(tau, 0.0), Lk[:, None])
    r = tau - cl
    de2 = h * h + r * r
    ke = de2.argmin(axis=-1)  # (n, 4)
    ii = np.arange(n)[:, None]
    out_yz = h.max(axis=-1) > 0.0
    qyz = np.where(
        out_yz[..., None],
        V[ii, ke] + cl[ii, np.arange(4)[None, :], ke][..., None] * Eh[ii, ke],
        X4[..., 1:],
    )
    dyz2 = np.where(out_yz, de2[ii, np.arange(4)[None, :], ke], 0.0)
    xc = np.minimum(np.maximum(X4[..., 0], x0[:, None]), x1[:, None])
    dx = X4[..., 0] - xc
    d2_pts = dyz2 + dx * dx
    q_pts = np.concatenate([xc[..., None], qyz], axis=-1)  # (n, 4, 3)
    # (2) side edges (V_k extruded) vs the segment, nearest segment point within [x0, x1]
    Wv = V - a[:, None, 1:]
    sig = np.einsum("nkj,nj->nk", Wv, e1)
    nu = np.einsum("nkj,nj->nk", Wv, e2)
    clv = np.minimum(np.maximum(sig, 0.0), Ls[:, None])
    s_side = clv * Linv[:, None]
    x_side = a[:, 0, None] + s_side * ux[:, None]
    ok_side = (x_side >= x0[:, None]) & (x_side <= x1[:, None])
    rv = sig - clv
    d2_side = np.where(ok_side, nu * nu + rv * rv, np.inf)
    q_side = np.concatenate([x_side[..., None], V], axis=-1)
    # (3) the 2K prism vertices (x_c, V_k) vs the segment, 3-D projection
    xcap = np.stack([x0, x1], axis=1)  # (n, 2)
    dxc = xcap - a[:, 0, None]
    uu3i = np.divide(1.0, uu3, out=np.zeros_like(uu3), where=uu3 > 0.0)
    t = (dxc[:, :, None] * ux[:, None, None] + (sig * Ls[:, None])[:, None, :]) * uu3i[
        :, None, None
    ]
    t = np.minimum(np.maximum(t, 0.0), 1.0)  # (n, 2, K)
    rx = dxc[:, :, None] - t * ux[:, None, None]
    ra = sig[:, None, :] - t * Ls[:, None, None]
    d2_vert = rx * rx + (nu * nu)[:, None, :] + ra * ra
    q_vert = np.concatenate(
        [
            np.broadcast_to(xcap[:, :, None, None], (n, 2, K, 1)),
            np.broadcast_to(V[:, None], (n, 2, K, 2)),
        ],
        axis=-1,
    )
    # (4) the 2K cap edges vs the segment, both parameters interior
    ta, tb = tau[:, 0], tau[:, 1]  # along-edge coordinates of a and b
    ha, hb = h[:, 0], h[:, 1]
    ue = tb - ta  # u_yz · ê_k
    un = hb - ha  # u_yz · N_k
    dd = ux[:, None, None] * (-dxc)[:, :, None] - (sig * Ls[:, None])[:, None, :]  # U · w0
    den = uu3[:, None] - ue * ue  # (n, K)
    okd = den > 1e-14 * uu3[:, None]
    dens = np.where(okd, den, 1.0)
    se = (ue[:, None, :] * ta[:, None, :] - dd) / dens[:, None, :]
    te = (uu3[:, None, None] * ta[:, None, :] - ue[:, None, :] * dd) / dens[:, None, :]
    ok_e = okd[:, None, :] & (se > 0.0) & (se < 1.0) & (te > 0.0) & (te < Lk[:, None, :])
    ex = -dxc[:, :, None] + se * ux[:, None, None]
    ee = ta[:, None, :] + se * ue[:, None, :] - te
    en = ha[:, None, :] + se * un[:, None, :]
    d2_edge = np.where(ok_e, ex * ex + ee * ee + en * en, np.inf)
    q_edge = np.concatenate(
        [
            np.broadcast_to(xcap[:, :, None, None], (n, 2, K, 1)),
            (V[:, None] + te[..., None] * Eh[:, None]),
        ],
        axis=-1,
    )
    d2_all = np.concatenate(
        [d2_pts, d2_side, d2_vert.reshape(n, 2 * K), d2_edge.reshape(n, 2 * K)], axis=1
    )
    s_all = np.concatenate(
        [sp, s_side, t.reshape(n, 2 * K), np.clip(se, 0.0, 1.0).reshape(n, 2 * K)], axis=1
    )
    q_all = np.concatenate(
        [q_pts, q_side, q_vert.reshape(n, 2 * K, 3), q_edge.reshape(n, 2 * K, 3)], axis=1
    )
    kc = d2_all.argmin(axis=1)
    i1 = np.arange(n)
    s = s_all[i1, kc]
    q = q_all[i1, kc]
    seg = a + s[:, None] * u
    seg[kc == 1] = b[kc == 1]
    gap = seg - q
    dist = np.linalg.norm(gap, axis=1)
    ok = dist > tab.tiny[j]
    # fallback direction at contact: the most violated facet at the segment point
    hs = np.einsum("nkj,nj->nk", N, seg[:, 1:]) - c
    kf = hs.argmax(axis=1)
    fb = np.zeros((n, 3))
    fb[:, 1:] = N[i1, kf]
    cap_lo, cap_hi = x0 - seg[:, 0], seg[:, 0] - x1
    hf = hs[i1, kf]
    use_lo = (cap_lo > hf) & (cap_lo >= cap_hi)
    use_hi = (cap_hi > hf) & ~use_lo
    fb[use_lo] = (-1.0, 0.0, 0.0)
    fb[use_hi] = (1.0, 0.0, 0.0)
    normal = np.where(ok[:, None], gap / np.where(ok, dist, 1.0)[:, None], fb)
    # Cyrus–Beck: does the segment meet the closed prism?  α s ≤ β for every facet
    alpha = np.concatenate([un, -ux[:, None], ux[:, None]], axis=1)
    beta = np.concatenate([-ha, (a[:, 0] - x0)[:, None], (x1 - a[:, 0])[:, None]], axis=1)
    pos, neg = alpha > 0.0, alpha < 0.0
    ratio = beta / np.where(pos | neg, alpha, 1.0)
    s_lo = np.maximum(np.where(neg, ratio, -np.inf).max(axis=1), 0.0)
    s_hi = np.minimum(np.where(pos, ratio, np.inf).min(axis=1), 1.0)
    meets = (s_lo <= s_hi) & np.all(pos | neg | (beta >= 0.0), axis=1)
    return PrismPairs(dist, normal, s, seg, q, meets)


def penetration(
    tab: PrismTables, a: FloatArray, b: FloatArray, j: IntArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Minimum translation distance of segments a→b out of prisms j (n pairs): depth (> 0 when
    the segment meets the interior), unit direction (prism → robot), segment parameter."""
    n = a.shape[0]
    V, Eh, N, c, cmin = tab.V[j], tab.Eh[j], tab.N[j], tab.c[j], tab.cmin[j]
    x0, x1, scale = tab.x0[j], tab.x1[j], tab.scale[j]
    u = b - a
    ux = u[:, 0]
    uyz = u[:, 1:]
    un_ = np.sqrt(ux * ux + np.einsum("nj,nj->n", uyz, uyz))
    ha = np.einsum("nkj,nj->nk", N, a[:, 1:]) - c
    hb = np.einsum("nkj,nj->nk", N, b[:, 1:]) - c
    un = hb - ha  # N_k · u_yz
    # facets: K sides, caps +x, −x
    d_side = -np.minimum(ha, hb)
    d_cap = np.stack([x1 - np.minimum(a[:, 0], b[:, 0]), np.maximum(a[:, 0], b[:, 0]) - x0], 1)
    # e_x × u = (0, −u_z, u_y): the segment's normal in (y, z), ± ; support of V along it
    Ls = np.hypot(uyz[:, 0], uyz[:, 1])
    ok_w = Ls > _CROSS_TOL * un_
    m = np.stack([-uyz[:, 1], uyz[:, 0]], axis=1) / np.where(ok_w, Ls, 1.0)[:, None]
    pv = np.einsum("nkj,nj->nk", V, m) - np.einsum("nj,nj->n", a[:, 1:], m)[:, None]
    d_w = np.where(ok_w[:, None], np.stack([pv.max(axis=1), -pv.min(axis=1)], 1), np.inf)
    # (0, ê_k) × u = (−un_k, u_x N_k) (unnormalised), ±
    wn = np.sqrt(un * un + ux[:, None] ** 2)
    ok_k = wn > _CROSS_TOL * un_[:, None]
    wni = 1.0 / np.where(ok_k, wn, 1.0)
    uxc = ux[:, None]
    hO_p = np.maximum(-un * x0[:, None], -un * x1[:, None]) + np.where(
        uxc >= 0.0, uxc * c, uxc * cmin
    )
    hO_m = np.maximum(un * x0[:, None], un * x1[:, None]) - np.where(
        uxc >= 0.0, uxc * cmin, uxc * c
    )
    wa = -un * a[:, 0, None] + uxc * (ha + c)
    wb = -un * b[:, 0, None] + uxc * (hb + c)
    d_kp = np.where(ok_k, (hO_p - np.minimum(wa, wb)) * wni, np.inf)
    d_km = np.where(ok_k, (hO_m + np.maximum(wa, wb)) * wni, np.inf)
    K = tab.V.shape[1]
    allv = np.concatenate([d_side, d_cap, d_w, d_kp, d_km], axis=1)  # (n, 3K + 4)
    jh = allv.argmin(axis=1)
    i1 = np.arange(n)
    depth = allv[i1, jh]
    # directions and contact parameters
    ustar = np.zeros((n, 3))
    s_in = np.zeros(n)
    tie_tol = 1e-12 * np.maximum(scale, un_)
    g = jh < K  # side facet k
    if g.any():
        k = jh[g]
        ustar[g, 1:] = N[i1[g], k]
        du = -un[i1[g], k]  # ustar·a − ustar·b
        s_in[g] = np.where(np.abs(du) <= tie_tol[g], 0.5, np.where(du < 0.0, 0.0, 1.0))
    for col, sgn in ((K, 1.0), (K + 1, -1.0)):  # caps
        g = jh == col
        if g.any():
            ustar[g, 0] = sgn
            du = -sgn * ux[g]
            s_in[g] = np.where(np.abs(du) <= tie_tol[g], 0.5, np.where(du < 0.0, 0.0, 1.0))
    for col, sgn in ((K + 2, 1.0), (K + 3, -1.0)):  # e_x × u: contact at the support vertex
        g = jh == col
        if g.any():
            kv = pv[g].argmax(axis=1) if sgn > 0 else pv[g].argmin(axis=1)
            ustar[g, 1:] = sgn * m[g]
            Wv = V[i1[g], kv] - a[g, 1:]
            s_in[g] = np.clip(np.einsum("nj,nj->n", Wv, uyz[g]) / (Ls[g] ** 2), 0.0, 1.0)
    g = jh >= K + 4  # cap edge k × u
    if g.any():
        gi = i1[g]
        col = jh[g] - (K + 4)
        sgns = np.where(col < K, 1.0, -1.0)
        k = col % K
        unk, uxg = un[gi, k], ux[gi]
        w = np.empty((len(gi), 3))
        w[:, 0] = -unk
        w[:, 1:] = uxg[:, None] * N[gi, k]
        w *= (sgns * wni[gi, k])[:, None]
        ustar[g] = w
        # the supporting cap edge line: cap x where sgn·(−un)·x is largest, and edge k itself
        # when sgn·u_x ≥ 0, else the parallel edge through the polygon's far vertex
        xs = np.where(sgns * -unk >= 0.0, x1[gi], x0[gi])
        own = sgns * uxg >= 0.0
        far = np.einsum("nj,nmj->nm", N[gi, k], V[gi]).argmin(axis=1)
        vk = np.where(own[:, None], V[gi, k], V[gi, far])
        ek = Eh[gi, k]
        w0 = a[g] - np.concatenate([xs[:, None], vk], axis=1)
        U = u[g]
        Dv = np.concatenate([np.zeros((len(gi), 1)), ek], axis=1)
        A_ = np.einsum("nj,nj->n", U, U)
        B_ = np.einsum("nj,nj->n", U, Dv)
        d_ = np.einsum("nj,nj->n", U, w0)
        e_ = np.einsum("nj,nj->n", Dv, w0)
        den = A_ - B_ * B_
        s_in[g] = np.clip((B_ * e_ - d_) / np.where(den > 0.0, den, 1.0), 0.0, 1.0)
    s_in = np.where(un_ > 0.0, s_in, 0.0)
    return depth, ustar, s_in
