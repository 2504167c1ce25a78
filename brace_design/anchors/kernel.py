"""The fast path's compiled kernel: one fused loop over (candidate, pose, leg) for the per-pose
constraint margins, the statics and the Jacobians, instead of numpy's dozens of (P, N, 6, ...)
temporaries. ``fast.ModuleProblem.evaluate`` uses it when the trunk is one of the two models it
knows (the scan's grid field, the ring surrogate) and the band check is not enforced; otherwise,
and as the reference the tests compare it with, the numpy code in ``fast.py`` runs.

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

#: Trunk models the kernel evaluates itself (``torso_kind``).
TORSO_GRID = 0        # scans.distance.TrunkDistanceField: trilinear on a regular grid
TORSO_RINGS = 1       # anchors.requirements.RingSurrogate: ring ellipses interpolated in height

_PAIRS = np.array([(i, j) for i in range(6) for j in range(i + 1, 6)], dtype=np.int64)


@njit(cache=True, nogil=True)
def _segment_distance(p1, q1, p2, q2):
    """Shortest distance between segments p1-q1 and p2-q2 (3,) (m); the numpy path's
    ``fast.segment_distance`` (Ericson 5.1.9), scalar."""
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
def evaluate_module(A, B, R, p, Rq, R_home, p_home, R_lo, p_lo, frac, pairs,
                    L_min, L_max, trim, body_d, stroke_margin, bend_limit, leg_margin,
                    torso_margin, max_force, F_allow, wrench, Kq, has_K,
                    torso_kind, grid, g_origin, g_upper, g_spacing, zs, cx, cy, aa, bb,
                    raw, tau_max, fcap, J, det_ok):
    """Fill the outputs for P candidates at N poses (the numpy ``ModuleProblem.evaluate``).

    A (P, 6, 3) base joints (lower ring frame), B (P, 6, 3) platform joints (upper ring frame), m;
    R (N, 3, 3), p (N, 3): displaced upper-ring poses in the lower ring frame; Rq (N, 3, 3): the
    displacement rotations; R_home, p_home: the home pose; R_lo, p_lo: lower ring -> patient
    frame; frac (F,): points along each leg body for the torso check; wrench (6,), Kq (N, 6):
    load and stiffness load (``has_K``). Outputs: raw (P, N, 7) SI margins (columns stroke, bend,
    leg_leg, torso, force; band and conditioning are left to the caller), tau_max (P, N) N,
    fcap (P, N) N, J (P, N, 6, 6) leg Jacobian rows ``[u, (R b) x u]``, det_ok (P, N)."""
    P = A.shape[0]
    N = R.shape[0]
    F = frac.shape[0]
    n_pairs = pairs.shape[0]
    uh = np.empty((6, 3))
    up = np.empty(3)
    Lk = np.empty(6)
    U = np.empty((6, 3))
    Rb = np.empty(3)
    P1 = np.empty((6, 3))
    Q1 = np.empty((6, 3))
    JT = np.empty((6, 6))
    Minv = np.empty((6, 6))
    pt = np.empty(3)
    X = np.empty(3)
    xk = np.empty(3)
    xn = np.empty(3)
    zh = max(p_home[2], 1e-9)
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
            torso = np.inf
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
                for c in range(3):
                    P1[k, c] = A[ip, k, c] + trim * U[k, c]
                    Q1[k, c] = A[ip, k, c] + (L - trim) * U[k, c]
                # leg body points -> the trunk where it is at home (it follows the rings:
                # kinematics.interference.trunk_points, three fixed-point steps) -> patient
                # frame -> trunk distance
                for f in range(F):
                    s_f = trim + frac[f] * (L - 2 * trim)
                    for c in range(3):
                        X[c] = A[ip, k, c] + s_f * U[k, c]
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
                    torso = min(torso, d)
            raw[ip, n, 0] = stroke - stroke_margin
            raw[ip, n, 1] = bend_limit - math.acos(min(max(cmin, -1.0), 1.0))
            dmin = np.inf
            for q in range(n_pairs):
                i, j = pairs[q, 0], pairs[q, 1]
                dmin = min(dmin, _segment_distance(P1[i], Q1[i], P1[j], Q1[j]))
            raw[ip, n, 2] = dmin - (body_d + leg_margin)
            raw[ip, n, 3] = torso - body_d / 2 - torso_margin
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
