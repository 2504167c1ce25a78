"""Leg-band clearance: the sampled segment-to-band distance against brute force (dense points on
the segment, the exact distance to an annular cylinder on circles, a dense surface cloud on
ellipses)."""
import numpy as np
from scipy.spatial import cKDTree

from brace_design.kinematics.interference import segment_band_distance


def _annulus_distance_circle(P, r0, t, hw):
    """Exact distance from points (M, 3) to the solid r0 <= rho <= r0 + t, |z| <= hw."""
    rho = np.hypot(P[:, 0], P[:, 1])
    h = np.maximum(np.maximum(rho - (r0 + t), r0 - rho), 0.0)
    v = np.maximum(np.abs(P[:, 2]) - hw, 0.0)
    return np.hypot(h, v)


def _random_segments(rng, n, R):
    S = np.c_[rng.uniform(-1.3, 1.3, (n, 2)) * R, rng.uniform(-0.06, 0.06, n)]
    E = np.c_[rng.uniform(-1.3, 1.3, (n, 2)) * R, rng.uniform(-0.06, 0.06, n)]
    return S, E


def test_circle_band_distance_matches_brute_force():
    rng = np.random.default_rng(0)
    r0, t, w = 0.12, 0.006, 0.04
    S, E = _random_segments(rng, 400, r0)
    d = segment_band_distance(S, E, r0, r0, t, w, reach=0.034, n_points=41)
    s = np.linspace(0, 1, 4001)
    for k in range(len(S)):
        P = S[k] + s[:, None] * (E[k] - S[k])
        true = _annulus_distance_circle(P, r0, t, w / 2).min()
        if true < 0.034:  # within reach the sampled value is the distance, to sampling accuracy
            assert abs(d[k] - true) < 1e-3, (k, d[k], true)
        else:             # beyond reach it is a lower bound that still says "far"
            assert d[k] >= 0.034 - 1e-9 or abs(d[k] - true) < 1e-3


def test_ellipse_band_distance_and_intersection():
    rng = np.random.default_rng(1)
    a, b, t, w = 0.15, 0.10, 0.006, 0.04
    # dense cloud over the band's surface (inner, outer walls and the two annular faces)
    th = np.linspace(0, 2 * np.pi, 1500, endpoint=False)
    zz = np.linspace(-w / 2, w / 2, 41)
    walls = [np.c_[np.repeat((a + o) * np.cos(th)[None], len(zz), 0).ravel(),
                   np.repeat((b + o) * np.sin(th)[None], len(zz), 0).ravel(),
                   np.repeat(zz[:, None], len(th), 1).ravel()] for o in (0.0, t)]
    faces = [np.c_[((a + o) * np.cos(th)), ((b + o) * np.sin(th)), np.full(len(th), z)]
             for o in np.linspace(0, t, 7) for z in (-w / 2, w / 2)]
    tree = cKDTree(np.concatenate(walls + faces))
    S, E = _random_segments(rng, 150, a)
    d = segment_band_distance(S, E, a, b, t, w, reach=0.034, n_points=41)
    s = np.linspace(0, 1, 2001)
    checked = 0
    for k in range(len(S)):
        P = S[k] + s[:, None] * (E[k] - S[k])
        true = tree.query(P)[0].min()
        inside_z = np.abs(P[:, 2]) <= w / 2
        rho_o = (P[:, 0] / (a + t)) ** 2 + (P[:, 1] / (b + t)) ** 2
        rho_i = (P[:, 0] / a) ** 2 + (P[:, 1] / b) ** 2
        crosses = (inside_z & (rho_o <= 1) & (rho_i >= 1)).any()
        if crosses:
            assert d[k] < 1e-3, k                      # the segment enters the band
        elif 0.002 < true < 0.03:
            # first-order ellipse distance: within 5 % (+ the cloud's 0.3 mm spacing)
            assert abs(d[k] - true) < 0.05 * true + 6e-4, (k, d[k], true)
            checked += 1
    assert checked > 20
