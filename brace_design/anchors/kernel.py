"""The fast path's compiled kernel: one fused loop over (candidate, pose, leg) for the per-pose
constraint margins, the statics and the Jacobians, instead of numpy's dozens of (P, N, 6, ...)
temporaries. ``fast.ModuleProblem.evaluate`` uses it when the trunk is one of the two models it
knows (the scan's grid field, the ring surrogate); otherwise, and as the reference the tests
compare it with, the numpy code in ``fast.py`` runs.

The leg body is the actuator's outline (``actuator_body.OutlineArrays``): S coaxial segments
whose stations follow the leg length, each a capsule of its own radius. Leg-leg, leg-torso and
leg-band clearances are computed segment by segment (``kinematics.interference``'s formulas);
the leg-leg and leg-band loops skip what a lower bound shows cannot beat the pose's smallest
value so far (the whole leg's capsule of the largest radius; a segment's height gap to a band),
which leaves the minimum unchanged.

Same formulas as the numpy path (Ray et al. 2023, eq. 1-6 and 12, the statics ``w = J^T tau``), in the
same order where rounding matters; the results agree to rounding (``tests/anchors/test_kernel.py``).

Compiled with numba on first use and cached on disk next to this file (``cache=True``): the first
call in a fresh install compiles for a few seconds, later processes load the cache. ``nogil=True``
lets ``fast.evaluate_chunked``'s threads run it in parallel.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Bound on how fast either trunk model's distance changes along a leg (m per m): a true
#: distance changes at rate 1; the grid's trilinear interpolant of one by up to sqrt(3), plus 1
#: outside the grid's box (the distance to the box is added); the ring surrogate a little over
#: 1 where the rings change size with height; the trunk following the rings
#: (``trunk_points``) stretches distances along the leg by a few per cent at most.
LIPSCHITZ = 3.0

#: Trunk models the kernel evaluates itself (``torso_kind``).
TORSO_GRID = 0        # scans.distance.TrunkDistanceField: trilinear on a regular grid
TORSO_RINGS = 1       # anchors.requirements.RingSurrogate: ring ellipses interpolated in height

_PAIRS = np.array([(i, j) for i in range(6) for j in range(i + 1, 6)], dtype=np.int64)
_GOLD = 0.6180339887498949       # kinematics.interference's golden-section ratio


@njit(cache=True, nogil=True)
def _segment_distance(p1, q1, p2, q2):
    """Shortest distance between segments p1-q1 and p2-q2 (3,) (m); the numpy path's
    ``kinematics.interference.segment_distance`` (Ericson 5.1.9), scalar."""
    a = e = f = c = b = 0.0
    for k in range(3):
        d1 = q1[k] - p1[k]
        d2 = q2[k] - p2[k]
        r = p1[k] - p2[k]
        a += d1 * d1
        e += d2 * d2
        f += d2 * r
        c += d1 * r
        b += d1 * d2
    den = a * e - b * b
    if den > 1e-14 * a * e:
        s = min(max((b * f - c * e) / (den if den > 0 else 1.0), 0.0), 1.0)
    else:
        s = 0.0
    t = (b * s + f) / e
    if t < 0:
        s = min(max(-c / a, 0.0), 1.0)
    elif t > 1:
        s = min(max((b - c) / a, 0.0), 1.0)
    t = min(max(t, 0.0), 1.0)
    acc = 0.0
    for k in range(3):
        dv = p1[k] + (q1[k] - p1[k]) * s - p2[k] - (q2[k] - p2[k]) * t
        acc += dv * dv
    return math.sqrt(acc)


@njit(cache=True, nogil=True)
def _grid_distance(x, y, z, values, origin, upper, spacing):
    """Trilinear signed distance of the grid field at (x, y, z) (m), points outside the box get
    the nearest box point's value plus their distance to the box (``TrunkDistanceField``)."""
    cx = min(max(x, origin[0]), upper[0])
    cy = min(max(y, origin[1]), upper[1])
    cz = min(max(z, origin[2]), upper[2])
    out = math.sqrt((x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2)
    nx, ny, nz = values.shape
    fi = (cx - origin[0]) / spacing
    fj = (cy - origin[1]) / spacing
    fk = (cz - origin[2]) / spacing
    i = min(int(math.floor(fi)), nx - 2)
    j = min(int(math.floor(fj)), ny - 2)
    k = min(int(math.floor(fk)), nz - 2)
    i, j, k = max(i, 0), max(j, 0), max(k, 0)
    ti, tj, tk = fi - i, fj - j, fk - k
    v = 0.0
    for di in range(2):
        wi = ti if di else 1.0 - ti
        for dj in range(2):
            wj = tj if dj else 1.0 - tj
            for dk in range(2):
                wk = tk if dk else 1.0 - tk
                v += wi * wj * wk * values[i + di, j + dj, k + dk]
    return v + out


@njit(cache=True, nogil=True)
def _ring_surrogate_distance(x, y, z, zs, cx, cy, aa, bb):
    """The ring surrogate (``requirements.RingSurrogate``) at (x, y, z) (m): the ellipse of the
    rings' centres and semi-axes interpolated linearly in height (constant beyond the end rings),
    first-order signed distance (``kinematics.interference.ellipse_signed_distance``)."""
    a = np.interp(z, zs, aa)
    b = np.interp(z, zs, bb)
    xa = (x - np.interp(z, zs, cx)) / a
    yb = (y - np.interp(z, zs, cy)) / b
    rho = math.sqrt(xa * xa + yb * yb) + 1e-12
    g = math.sqrt((xa / a) ** 2 + (yb / b) ** 2) / rho
    return (rho - 1.0) / g


@njit(cache=True, nogil=True)
def _ellipse_sd(x, y, a, b):
    """``kinematics.interference.ellipse_signed_distance``, scalar."""
    xa = x / a
    yb = y / b
    rho = math.sqrt(xa * xa + yb * yb) + 1e-12
    g = math.sqrt((xa / a) ** 2 + (yb / b) ** 2) / rho
    return (rho - 1.0) / g


@njit(cache=True, nogil=True)
def _band_point(S, E, s, a, b, th, hw):
    """``kinematics.interference.band_point_distance`` at S + s (E - S) (ring frame, m)."""
    x = S[0] + s * (E[0] - S[0])
    y = S[1] + s * (E[1] - S[1])
    z = S[2] + s * (E[2] - S[2])
    h = _ellipse_sd(x, y, a + th, b + th)
    if h <= 0:                  # inside the outer ellipse: the inner one decides
        r_in = _ellipse_sd(x, y, a, b)
        h = -r_in if r_in < 0 else 0.0
    v = max(abs(z) - hw, 0.0)
    return math.sqrt(h * h + v * v)


@njit(cache=True, nogil=True)
def _band_coarse(S, E, a, b, th, hw, reach, n_points, r, best, info):
    """The sampling half of ``kinematics.interference.segment_band_distance`` for segment S-E
    (3,) in the ring frame, as a capsule of radius r: returns ``min(best, coarse clearance)``
    (``best`` unchanged when the height gap shows it cannot be smaller). info (4,) gets the
    golden-section bracket (x_lo, x_hi), the lower bound the refinement cannot go below (the
    sampled minimum less twice the sample spacing) and 1.0 if the numpy path refines here
    (sampled minimum < reach), else 0.0."""
    info[3] = 0.0
    zS = S[2]
    dz = E[2] - S[2]
    if abs(dz) < 1e-12:
        near = abs(zS) <= hw + reach
        lo, hi = 0.0, 1.0
    else:
        s0 = (-(hw + reach) - zS) / dz
        s1 = ((hw + reach) - zS) / dz
        lo = min(max(min(s0, s1), 0.0), 1.0)
        hi = min(max(max(s0, s1), 0.0), 1.0)
        near = hi > lo
    if not near:
        return min(best, min(abs(zS), abs(E[2])) - hw - r)
    # the vertical excess alone bounds the distance from below
    zmin = 0.0 if zS * E[2] <= 0 else min(abs(zS), abs(E[2]))
    if max(zmin - hw, 0.0) - r >= best:
        return best
    dmin = np.inf
    kbest = 0
    for i in range(n_points):
        t = i / (n_points - 1) if n_points > 1 else 0.0
        d = _band_point(S, E, lo + (hi - lo) * t, a, b, th, hw)
        if d < dmin:
            dmin = d
            kbest = i
    if n_points > 1 and dmin < reach:
        seglen = math.sqrt((E[0] - S[0]) ** 2 + (E[1] - S[1]) ** 2 + dz * dz)
        info[0] = lo + (hi - lo) * (max(kbest - 1, 0) / (n_points - 1))
        info[1] = lo + (hi - lo) * (min(kbest + 1, n_points - 1) / (n_points - 1))
        info[2] = dmin - r - 2.0 * (hi - lo) / (n_points - 1) * seglen
        info[3] = 1.0
    return min(best, dmin - r)


@njit(cache=True, nogil=True)
def _band_refine(S, E, a, b, th, hw, x_lo, x_hi, steps):
    """The golden-section half of ``segment_band_distance``: min(f1, f2) after ``steps``."""
    x1 = x_hi - _GOLD * (x_hi - x_lo)
    x2 = x_lo + _GOLD * (x_hi - x_lo)
    f1 = _band_point(S, E, x1, a, b, th, hw)
    f2 = _band_point(S, E, x2, a, b, th, hw)
    for _ in range(steps):
        if f1 < f2:
            x_hi = x2
            x2 = x1
            f2 = f1
            x1 = x_hi - _GOLD * (x_hi - x_lo)
            f1 = _band_point(S, E, x1, a, b, th, hw)
        else:
            x_lo = x1
            x1 = x2
            f1 = f2
            x2 = x_lo + _GOLD * (x_hi - x_lo)
            f2 = _band_point(S, E, x2, a, b, th, hw)
    return min(f1, f2)


@njit(cache=True, nogil=True)
def _invert6(M, out):
    """Gauss-Jordan inverse of the 6x6 M with partial pivoting into ``out``; False if singular."""
    W = np.empty((6, 12))
    for i in range(6):
        for j in range(6):
            W[i, j] = M[i, j]
            W[i, 6 + j] = 1.0 if i == j else 0.0
    for col in range(6):
        piv, best = col, abs(W[col, col])
        for r in range(col + 1, 6):
            if abs(W[r, col]) > best:
                piv, best = r, abs(W[r, col])
        if best == 0.0:
            return False
        if piv != col:
            for j in range(12):
                tmp = W[col, j]
                W[col, j] = W[piv, j]
                W[piv, j] = tmp
        inv_p = 1.0 / W[col, col]
        for j in range(12):
            W[col, j] *= inv_p
        for r in range(6):
            if r != col:
                fct = W[r, col]
                if fct != 0.0:
                    for j in range(12):
                        W[r, j] -= fct * W[col, j]
    for i in range(6):
        for j in range(6):
            out[i, j] = W[i, 6 + j]
    return True


@njit(cache=True, nogil=True)
def evaluate_module(A, B, R, p, Rq, R_home, p_home, R_lo, p_lo, pairs,
                    L_min, L_max, seg_anchor, seg_off, seg_r, tp_seg, tp_frac, tp_r, stroke_margin,
                    bend_limit, leg_margin, torso_margin, max_force, F_allow, wrench, Kq, has_K,
                    torso_kind, grid, g_origin, g_upper, g_spacing, zs, cx, cy, aa, bb,
                    band_on, band_R, band_p, band_geo, band_skip, seg_held, seg_band_npts,
                    band_steps, band_margin, exact_floor, raw, tau_max, fcap, J, det_ok):
    """Fill the outputs for P candidates at N poses (the numpy ``ModuleProblem.evaluate``).

    A (P, 6, 3) base joints (lower ring frame), B (P, 6, 3) platform joints (upper ring frame), m;
    R (N, 3, 3), p (N, 3): displaced upper-ring poses in the lower ring frame; Rq (N, 3, 3): the
    displacement rotations; R_home, p_home: the home pose; R_lo, p_lo: lower ring -> patient
    frame. Outline (S segments, ``actuator_body.OutlineArrays``): seg_anchor (S, 2) int64,
    seg_off (S, 2) m, seg_r (S,) m, seg_held (S,) int64; the torso points (``sample_plan``)
    tp_seg (M,) int64, tp_frac (M,), tp_r (M,) m. seg_band_npts (S,): band samples per segment crossing. Bands (nb): band_R (nb, 3, 3) lower ring frame -> ring frame axes, band_p (nb, 3)
    ring origins (lower ring frame), band_geo (nb, 4) a, b, thickness, half width (m),
    band_skip (nb,) the held code whose segments skip that band (0 none); band_on: compute the
    band column. The leg-leg and torso columns are clipped from above at ``cap = max(stroke
    column, exact_floor)``, the band column at ``max(min(stroke, leg-leg, torso columns), exact_floor)``
    (``fast.ModuleProblem`` explains why that leaves the search unchanged): the loops stop as
    soon as a bound shows a pair or segment cannot come below the cap. wrench (6,), Kq (N, 6): load and stiffness load (``has_K``). Outputs: raw
    (P, N, 7) SI margins (columns stroke, bend, leg_leg, torso, force, band; conditioning is left
    to the caller), tau_max (P, N) N, fcap (P, N) N, J (P, N, 6, 6) leg Jacobian rows
    ``[u, (R b) x u]``, det_ok (P, N)."""
    P = A.shape[0]
    N = R.shape[0]
    S = seg_r.shape[0]
    NB = band_R.shape[0]
    n_pairs = pairs.shape[0]
    rmax = 0.0
    for s_ in range(S):
        rmax = max(rmax, seg_r[s_])
    uh = np.empty((6, 3))
    up = np.empty(3)
    Lk = np.empty(6)
    U = np.empty((6, 3))
    Rb = np.empty(3)
    M = tp_seg.shape[0]
    T0 = np.empty((6, S))
    T1 = np.empty((6, S))
    S0 = np.empty((6, S, 3))
    S1 = np.empty((6, S, 3))
    full = np.zeros(6 * S, np.bool_).reshape(6, S)
    H0 = np.empty((6, 3))
    H1 = np.empty((6, 3))
    JT = np.empty((6, 6))
    Minv = np.empty((6, 6))
    pt = np.empty(3)
    X = np.empty(3)
    xk = np.empty(3)
    xn = np.empty(3)
    zh = max(p_home[2], 1e-9)
    SR = np.empty(3)
    ER = np.empty(3)
    lbq = np.empty(n_pairs)
    lbb = np.empty(S)
    info = np.empty(4)
    cand_i = np.empty((max(NB, 1) * 6 * S, 2), np.int64)
    cand_x = np.empty((max(NB, 1) * 6 * S, 9))
    order = np.empty(n_pairs, np.int64)
    for ip in range(P):
        # home leg directions = U-joint axes (ModuleGeometry default)
        for k in range(6):
            n2 = 0.0
            for c in range(3):
                v = p_home[c] - A[ip, k, c]
                for j in range(3):
                    v += R_home[c, j] * B[ip, k, j]
                uh[k, c] = v
                n2 += v * v
            nn = math.sqrt(n2)
            for c in range(3):
                uh[k, c] /= nn
        for n in range(N):
            stroke = np.inf
            cmin = np.inf
            for k in range(6):
                L2 = 0.0
                for c in range(3):
                    rb = 0.0
                    for j in range(3):
                        rb += R[n, c, j] * B[ip, k, j]
                    Rb[c] = rb
                    v = p[n, c] + rb - A[ip, k, c]
                    U[k, c] = v
                    L2 += v * v
                L = math.sqrt(L2)
                Lk[k] = L
                for c in range(3):
                    U[k, c] /= L
                stroke = min(stroke, min(L - L_min, L_max - L))
                # bend at the base (home axis) and the platform (home axis carried by Rq)
                cb = 0.0
                cp = 0.0
                for c in range(3):
                    cb += U[k, c] * uh[k, c]
                    s = 0.0
                    for j in range(3):
                        s += Rq[n, c, j] * uh[k, j]
                    up[c] = s
                    cp += U[k, c] * s
                cmin = min(cmin, min(cb, cp))
                # Jacobian row k = [u, Rb x u]; JT is its transpose
                for c in range(3):
                    J[ip, n, k, c] = U[k, c]
                J[ip, n, k, 3] = Rb[1] * U[k, 2] - Rb[2] * U[k, 1]
                J[ip, n, k, 4] = Rb[2] * U[k, 0] - Rb[0] * U[k, 2]
                J[ip, n, k, 5] = Rb[0] * U[k, 1] - Rb[1] * U[k, 0]
                # outline segments along the leg (stations follow the length), their hull
                tlo = np.inf
                thi = -np.inf
                for s_ in range(S):
                    t0 = seg_off[s_, 0] if seg_anchor[s_, 0] == 0 else L - seg_off[s_, 0]
                    t1 = seg_off[s_, 1] if seg_anchor[s_, 1] == 0 else L - seg_off[s_, 1]
                    t1 = max(t1, t0)
                    full[k, s_] = t1 - t0 > 0
                    if full[k, s_]:
                        tlo = min(tlo, t0)
                        thi = max(thi, t1)
                    for c in range(3):
                        S0[k, s_, c] = A[ip, k, c] + t0 * U[k, c]
                        S1[k, s_, c] = A[ip, k, c] + t1 * U[k, c]
                    T0[k, s_] = t0
                    T1[k, s_] = t1
                for c in range(3):
                    H0[k, c] = A[ip, k, c] + tlo * U[k, c]
                    H1[k, c] = A[ip, k, c] + thi * U[k, c]
            raw[ip, n, 0] = stroke - stroke_margin
            raw[ip, n, 1] = bend_limit - math.acos(min(max(cmin, -1.0), 1.0))
            # torso: clipped from above at cap (fast.ModuleProblem), like leg-leg
            cap = max(raw[ip, n, 0], exact_floor)
            torso = cap + torso_margin
            for k in range(6):
                # leg body points -> patient frame -> trunk distance, minus the radius; a point
                # is skipped when the last evaluated one shows it cannot come below the clip
                # (both trunk models change by at most LIPSCHITZ per metre)
                t_last = 0.0
                d_last = -np.inf                 # nothing evaluated yet: no bound
                for m in range(M):
                    s_ = tp_seg[m]
                    tf = T0[k, s_] + tp_frac[m] * (T1[k, s_] - T0[k, s_])
                    if d_last - LIPSCHITZ * abs(tf - t_last) - tp_r[m] >= torso:
                        continue
                    # the point on the trunk where it is at home (it follows the rings:
                    # kinematics.interference.trunk_points, three fixed-point steps)
                    for c in range(3):
                        X[c] = A[ip, k, c] + tf * U[k, c]
                        xk[c] = X[c]
                    for it in range(3):
                        tz = min(max(xk[2] / zh, 0.0), 1.0)
                        for c in range(3):
                            dd = p[n, c] - xk[c]
                            for j in range(3):
                                dd += Rq[n, c, j] * (xk[j] - p_home[j])
                            xn[c] = X[c] - tz * dd
                        for c in range(3):
                            xk[c] = xn[c]
                    for c in range(3):
                        v = p_lo[c]
                        for j in range(3):
                            v += R_lo[c, j] * xk[j]
                        pt[c] = v
                    if torso_kind == 0:
                        d = _grid_distance(pt[0], pt[1], pt[2], grid, g_origin, g_upper, g_spacing)
                    else:
                        d = _ring_surrogate_distance(pt[0], pt[1], pt[2], zs, cx, cy, aa, bb)
                    t_last = tf
                    d_last = d
                    torso = min(torso, d - tp_r[m])
            # leg-leg: segment capsules; pairs in the order of their hull capsules' (largest
            # radius) distance, a lower bound that ends the loop once it exceeds the minimum
            for q in range(n_pairs):
                lbq[q] = _segment_distance(H0[pairs[q, 0]], H1[pairs[q, 0]], H0[pairs[q, 1]],
                                           H1[pairs[q, 1]]) - 2 * rmax
                order[q] = q
            for q in range(1, n_pairs):              # insertion sort of 15 bounds
                x = order[q]
                z = q - 1
                while z >= 0 and lbq[order[z]] > lbq[x]:
                    order[z + 1] = order[z]
                    z -= 1
                order[z + 1] = x
            dmin = cap + leg_margin
            for qq in range(n_pairs):
                q = order[qq]
                if lbq[q] >= dmin:
                    break
                i, j = pairs[q, 0], pairs[q, 1]
                for b in range(S):               # leg i's hull to each segment of leg j
                    lbb[b] = (_segment_distance(H0[i], H1[i], S0[j, b], S1[j, b]) - rmax - seg_r[b]
                              if full[j, b] else np.inf)
                for a in range(S):
                    if not full[i, a]:
                        continue
                    if _segment_distance(S0[i, a], S1[i, a], H0[j], H1[j]) - seg_r[a] - rmax >= dmin:
                        continue
                    for b in range(S):
                        if lbb[b] < dmin:
                            d = _segment_distance(S0[i, a], S1[i, a], S0[j, b], S1[j, b])
                            dmin = min(dmin, d - seg_r[a] - seg_r[b])
            raw[ip, n, 2] = dmin - leg_margin
            raw[ip, n, 3] = torso - torso_margin
            # leg-band: every segment capsule against every band in reach, except the joint
            # segments a mount holds against the ring carrying that mount
            nc = 0
            if band_on:
                band = max(min(raw[ip, n, 0], min(raw[ip, n, 2], raw[ip, n, 3])), exact_floor) \
                    + band_margin
                for bi in range(NB):
                    hw = band_geo[bi, 3]
                    for k in range(6):
                        # the whole leg's height gap to the band bounds all its segments
                        z0 = 0.0
                        z1 = 0.0
                        for j in range(3):
                            z0 += (H0[k, j] - band_p[bi, j]) * band_R[bi, j, 2]
                            z1 += (H1[k, j] - band_p[bi, j]) * band_R[bi, j, 2]
                        zlo = 0.0 if z0 * z1 <= 0 else min(abs(z0), abs(z1))
                        if max(zlo - hw, 0.0) - rmax >= band:
                            continue
                        for s_ in range(S):
                            if not full[k, s_] or (band_skip[bi] != 0 and seg_held[s_] == band_skip[bi]):
                                continue
                            for c in range(3):
                                vs = 0.0
                                ve = 0.0
                                for j in range(3):
                                    vs += (S0[k, s_, j] - band_p[bi, j]) * band_R[bi, j, c]
                                    ve += (S1[k, s_, j] - band_p[bi, j]) * band_R[bi, j, c]
                                SR[c] = vs
                                ER[c] = ve
                            band = _band_coarse(SR, ER, band_geo[bi, 0], band_geo[bi, 1],
                                                band_geo[bi, 2], hw, seg_r[s_] + 0.02,
                                                seg_band_npts[s_], seg_r[s_], band, info)
                            if info[3] > 0:
                                cand_i[nc, 0] = bi
                                cand_i[nc, 1] = s_
                                for c in range(3):
                                    cand_x[nc, c] = SR[c]
                                    cand_x[nc, 3 + c] = ER[c]
                                cand_x[nc, 6] = info[0]
                                cand_x[nc, 7] = info[1]
                                cand_x[nc, 8] = info[2]
                                nc += 1
                # refine only where the sampled minimum could hide a smaller one
                for q in range(nc):
                    if cand_x[q, 8] < band:
                        bi, s_ = cand_i[q, 0], cand_i[q, 1]
                        f = _band_refine(cand_x[q, 0:3], cand_x[q, 3:6], band_geo[bi, 0],
                                         band_geo[bi, 1], band_geo[bi, 2], band_geo[bi, 3],
                                         cand_x[q, 6], cand_x[q, 7], band_steps)
                        band = min(band, f - seg_r[s_])
                raw[ip, n, 5] = band - band_margin
            else:
                raw[ip, n, 5] = np.inf
            # statics: tau = J^-T w; capacity from the force columns of J^-T
            for r in range(6):
                for c in range(6):
                    JT[r, c] = J[ip, n, c, r]
            ok = _invert6(JT, Minv)
            if ok:
                big = 0.0
                for r in range(6):
                    for c in range(6):
                        x = Minv[r, c]
                        if not math.isfinite(x):
                            ok = False
                        big = max(big, abs(x))
                ok = ok and big < 1e9
            det_ok[ip, n] = ok
            if not ok:
                tau_max[ip, n] = np.inf
                raw[ip, n, 4] = F_allow - np.inf
                fcap[ip, n] = 0.0
                continue
            tmax = 0.0
            rowF = 0.0
            for r in range(6):
                t = 0.0
                for c in range(6):
                    t += Minv[r, c] * wrench[c]
                t = abs(t)
                if has_K:
                    tk = 0.0
                    for c in range(6):
                        tk += Minv[r, c] * Kq[n, c]
                    t += abs(tk)
                tmax = max(tmax, t)
                rowF = max(rowF, math.sqrt(Minv[r, 0] ** 2 + Minv[r, 1] ** 2 + Minv[r, 2] ** 2))
            tau_max[ip, n] = tmax
            raw[ip, n, 4] = F_allow - tmax
            fcap[ip, n] = max_force / rowF if rowF > 0 else 0.0


@njit(cache=True, nogil=True)
def cross_min_distance(S1, E1, S2, E2, out):
    """out[p] = smallest distance between any segment S1[p, a, i]-E1[p, a, i] and any segment
    S2[p, b, j]-E2[p, b, j]; S1, E1 (P, K1, 6, 3), S2, E2 (P, K2, 6, 3) (m): the lower module's
    bodies at K1 poses and the upper module's at K2, in the middle ring frame
    (``fast.CrossProblem``)."""
    P, K1, n1 = S1.shape[0], S1.shape[1], S1.shape[2]
    K2, n2 = S2.shape[1], S2.shape[2]
    for p in range(P):
        best = np.inf
        for a in range(K1):
            for b in range(K2):
                for i in range(n1):
                    for j in range(n2):
                        d = _segment_distance(S1[p, a, i], E1[p, a, i], S2[p, b, j], E2[p, b, j])
                        if d < best:
                            best = d
        out[p] = best
