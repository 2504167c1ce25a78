"""Interference checks against brute-force sampling and analytic cases."""
import dataclasses

import numpy as np
import pytest

from brace_design.kinematics import leg_lengths
from brace_design.kinematics.interference import (LEG_PAIRS, check_interference, joint_bend_angles,
                                                  leg_leg_distances, leg_segments, leg_torso_clearance,
                                                  segment_distance)
from brace_design.kinematics.taskspace import displaced_pose

from .conftest import random_q


def _brute(P0, P1, Q0, Q1, n=301):
    t = np.linspace(0, 1, n)
    X = P0 + t[:, None] * (P1 - P0)
    Y = Q0 + t[:, None] * (Q1 - Q0)
    return np.min(np.linalg.norm(X[:, None] - Y[None], axis=-1))


def test_segment_distance_against_brute_force(rng):
    P0, P1, Q0, Q1 = (rng.normal(size=(120, 3)) for _ in range(4))
    # include parallel, collinear-overlapping, crossing and degenerate cases
    nrm = np.cross(P1[0] - P0[0], [0.3, -0.2, 1.0])
    nrm /= np.linalg.norm(nrm)
    Q0[0], Q1[0] = P0[0] + nrm, P1[0] + nrm                                     # parallel, 1 apart
    Q0[1], Q1[1] = P0[1] + 0.3 * (P1[1] - P0[1]), P1[1] + 0.3 * (P1[1] - P0[1])  # overlapping
    Q1[2] = Q0[2]                                                               # Q a point
    P1[3] = P0[3]                                                               # P a point
    P1[4], Q1[4] = P0[4], Q0[4]                                                 # both points
    d = segment_distance(P0, P1, Q0, Q1)
    for k in range(120):
        ref = _brute(P0[k], P1[k], Q0[k], Q1[k])
        step = (np.linalg.norm(P1[k] - P0[k]) + np.linalg.norm(Q1[k] - Q0[k])) / 300
        assert d[k] <= ref + 1e-12 and d[k] >= ref - step
    assert d[0] == pytest.approx(1.0, abs=1e-12) and d[1] == pytest.approx(0.0, abs=1e-12)
    # two crossing segments
    assert segment_distance([-1, 0, 0], [1, 0, 0], [0, -1, 0.25], [0, 1, 0.25]) == pytest.approx(0.25)


def test_leg_leg_distances_vs_per_pair_brute_force(design, rng):
    g = design.lower
    T = displaced_pose(g.T_home, random_q(rng, 2))
    D = leg_leg_distances(g, T, trim=0.01)
    S, E = leg_segments(g, T, trim=0.01)
    for n in range(2):
        for k, (i, j) in enumerate(LEG_PAIRS):
            assert D[n, k] == pytest.approx(_brute(S[n, i], E[n, i], S[n, j], E[n, j]), abs=2e-4)
    # trimmed segments lie on the legs and are shorter by 2 * trim
    L = leg_lengths(g.p_base, g.p_platform, T)
    assert np.allclose(np.linalg.norm(E - S, axis=-1), L - 0.02, atol=1e-15)


def test_bend_angles_zero_at_home_and_match_geometry(design, rng):
    g = design.upper
    bb, bp = joint_bend_angles(g, g.T_home[None])
    assert np.abs(bb).max() < 1e-7 and np.abs(bp).max() < 1e-7
    q = np.zeros((1, 6))
    q[0, 5] = 0.2   # pure yaw: the base end turns by the angle between home and yawed legs
    T = displaced_pose(g.T_home, q)
    bb, bp = joint_bend_angles(g, T)
    l0 = g.T_home[:3, 3] + g.p_platform @ g.T_home[:3, :3].T - g.p_base
    l1 = T[0, :3, 3] + g.p_platform @ T[0, :3, :3].T - g.p_base
    cosb = np.sum(l0 * l1, 1) / np.linalg.norm(l0, axis=1) / np.linalg.norm(l1, axis=1)
    assert np.allclose(bb[0], np.arccos(np.clip(cosb, -1, 1)), atol=1e-7)
    # explicit vertical axes: bend = leg inclination from vertical at home
    gz = dataclasses.replace(g, axis_base=np.tile([0, 0, 1.0], (6, 1)), axis_platform=np.tile([0, 0, 1.0], (6, 1)))
    bb, bp = joint_bend_angles(gz, g.T_home[None])
    incl = np.arccos(l0[:, 2] / np.linalg.norm(l0, axis=1))
    assert np.allclose(bb[0], incl, atol=1e-12) and np.allclose(bp[0], incl, atol=1e-12)


def test_torso_clearance_with_an_analytic_cylinder(design):
    g = design.lower
    r = 0.05   # a vertical cylinder of radius 5 cm about the patient z axis
    sdf = lambda P: np.hypot(P[:, 0], P[:, 1]) - r  # noqa: E731
    c = leg_torso_clearance(g, g.T_home[None], design.rings.pelvic.T_PR, sdf, n_points=2001, trim=0.0)
    S, E = leg_segments(g, g.T_home[None], trim=0.0)
    # exact distance from the z axis to each leg segment, minus radius and body radius
    for i in range(6):
        d = segment_distance(S[0, i, :2].tolist() + [0.0], E[0, i, :2].tolist() + [0.0], [0, 0, 0], [0, 0, 0])
        assert c[0, i] == pytest.approx(d - r - g.actuator.body_diameter / 2, abs=1e-6)
    rep = check_interference(g, g.T_home, T_P_lower=design.rings.pelvic.T_PR, surface_distance=sdf)
    assert rep.torso.shape == (1, 6) and np.isfinite(rep.min_torso_margin)
    with pytest.raises(ValueError, match="T_P_lower"):
        check_interference(g, g.T_home, surface_distance=sdf)
    with pytest.raises(ValueError, match="NaN"):
        leg_torso_clearance(g, g.T_home[None], np.eye(4), lambda P: np.full(len(P), np.nan))


def _to_mid_frame_brute(design, q_lo, q_up, n=201):
    """Independent route to the lower/upper body distance: sample every body densely, carry the
    lower module's points through the *inverse of the 4x4 pose matrix* (np.linalg.inv, not the
    transpose rule the code uses) into the middle ring frame, nearest points by brute force."""
    lo, up = design.lower, design.upper
    Tl = displaced_pose(lo.T_home, q_lo)
    Tu = displaced_pose(up.T_home, q_up)
    S, E = leg_segments(lo, Tl[None])
    t = np.linspace(0, 1, n)[:, None]
    X = np.concatenate([S[0, i] + t * (E[0, i] - S[0, i]) for i in range(6)])
    X = (np.hstack([X, np.ones((len(X), 1))]) @ np.linalg.inv(Tl).T)[:, :3]
    S2, E2 = leg_segments(up, Tu[None])
    Y = np.concatenate([S2[0, j] + t * (E2[0, j] - S2[0, j]) for j in range(6)])
    return np.min(np.linalg.norm(X[:, None] - Y[None], axis=-1))


def test_cross_module_distances_vs_brute_force(design, rng):
    from brace_design.kinematics.interference import cross_module_leg_distances
    q_lo, q_up = random_q(rng, 3), random_q(rng, 4)
    d, pair = cross_module_leg_distances(design.lower, design.upper,
                                         displaced_pose(design.lower.T_home, q_lo),
                                         displaced_pose(design.upper.T_home, q_up))
    assert d.shape == (3, 4) and pair.shape == (3, 4, 2)
    for a in range(3):
        for b in range(4):
            ref = _to_mid_frame_brute(design, q_lo[a], q_up[b])
            assert ref - 1e-3 <= d[a, b] <= ref + 1e-12, (a, b, d[a, b], ref)


def test_cross_module_distance_sees_a_planted_crossing(design):
    """Move one upper base joint down past the middle ring so its leg runs through a lower
    leg's body: the distance must drop to ~0 and name that pair."""
    from brace_design.kinematics.interference import cross_module_leg_distances
    lo, up = design.lower, design.upper
    home = np.zeros((1, 6))
    Tl = displaced_pose(lo.T_home, home)
    # a point on lower leg 2's body, 40 % of the way from its base, in the middle ring frame
    S, E = leg_segments(lo, Tl)
    p_P = S[0, 2] + 0.6 * (E[0, 2] - S[0, 2])
    p_M = (np.linalg.inv(Tl[0]) @ np.append(p_P, 1.0))[:3]
    # put upper leg 4's base joint so that its leg passes through p_M
    b_M = up.T_home[:3, :3] @ np.asarray(up.p_platform[4]) + up.T_home[:3, 3]
    a_new = p_M + (p_M - b_M) * 0.3          # beyond p_M, on the line from the platform joint
    p_base = np.array(up.p_base, float)
    p_base[4] = a_new
    up2 = dataclasses.replace(up, p_base=p_base)
    d, pair = cross_module_leg_distances(lo, up2, Tl, displaced_pose(up2.T_home, home))
    assert d[0, 0] < 1e-9 and tuple(pair[0, 0]) == (2, 4)
    d0, _ = cross_module_leg_distances(lo, up, Tl, displaced_pose(up.T_home, home))
    assert d0[0, 0] > 0.02           # the symmetric design's modules are well apart


def test_trunk_points_invert_the_trunk_following_the_rings():
    # forward model, written independently: a trunk point x at home moves by t(x) = z / z_home of
    # what a point fixed to the upper ring moves; trunk_points must recover x from where it went
    from brace_design.kinematics.interference import trunk_points
    from brace_design.kinematics.pose import pose_to_matrix
    rng = np.random.default_rng(4)
    R0, p0 = np.eye(3), np.array([0.0, 0.0, 0.16])
    q = np.array([[0.02, -0.02, 0.01, np.deg2rad(6), np.deg2rad(-6), np.deg2rad(10)]])
    D = pose_to_matrix(q)[0]
    R, p = D[:3, :3] @ R0, p0 + D[:3, 3]
    x = rng.uniform([-0.15, -0.12, 0.0], [0.15, 0.12, 0.16], (200, 3))
    t = np.clip(x[:, 2] / p0[2], 0, 1)[:, None]
    X = x + t * (p + (x - p0) @ (R @ R0.T).T - x)
    got = trunk_points(X[None], R[None], p[None], R0, p0)[0]
    assert np.abs(got - x).max() < 1e-3                       # 3 fixed-point steps: < 1 mm
    assert np.abs(trunk_points(X[None], R[None], p[None], R0, p0, iterations=12)[0] - x).max() < 1e-7
    # at the lower ring (z = 0) nothing moves; a pure sideways shift is exact after one step
    assert np.allclose(trunk_points(np.array([[[0.1, 0, 0]]]), R[None], p[None], R0, p0), [0.1, 0, 0])
    Rs, ps = np.eye(3)[None], (p0 + [0.02, 0, 0])[None]
    y = trunk_points(np.array([[[0.1, 0.0, 0.08]]]), Rs, ps, R0, p0, iterations=1)
    assert np.allclose(y, [[[0.09, 0.0, 0.08]]])


def _capsule_surface(S0, S1, r, n_ax=24, n_ar=24):
    """(M, 3) points on the capsule of radius r around S0-S1 (cylinder side and both caps)."""
    u = S1 - S0
    L = np.linalg.norm(u)
    u = u / L
    e1 = np.cross(u, [0.0, 0.0, 1.0] if abs(u[2]) < 0.9 else [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    a = np.linspace(0, 2 * np.pi, n_ar, endpoint=False)
    ring = np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * e2
    side = S0 + np.linspace(0, L, n_ax)[:, None, None] * u + r * ring[None]
    th = np.linspace(0, np.pi / 2, n_ax // 2)[:, None, None]
    caps = [c + r * (np.cos(th) * ring[None] + sgn * np.sin(th) * u) for c, sgn in ((S0, -1), (S1, 1))]
    return np.concatenate([side.reshape(-1, 3)] + [c.reshape(-1, 3) for c in caps])


def test_outline_leg_leg_clearance_against_brute_force(design, rng):
    """The outline's leg-leg clearance (capsules) against two independent computations: points
    on every capsule surface of leg i to the nearest capsule of leg j (point-segment distance
    minus radius), and the point-sampled distance between the outlines' cylinder surfaces
    (``actuator_body.leg_leg_clearance``), which the capsules may only under-estimate. The
    pruned minimum (:func:`leg_leg_min_clearance`) equals the full one."""
    from brace_design.actuator_body import leg_leg_clearance, outline_for
    from brace_design.kinematics.interference import (leg_leg_clearances, leg_leg_min_clearance,
                                                      outline_segments)
    from brace_design.kinematics.stewart import leg_state

    g = design.lower
    o = outline_for(g.actuator)
    T = displaced_pose(g.T_home, random_q(rng, 3))
    got = leg_leg_clearances(g, T)
    assert np.array_equal(leg_leg_min_clearance(g, T), got.min(1))
    s = leg_state(g.p_base, g.p_platform, T)
    A = np.broadcast_to(g.p_base, s.l.shape)
    S0, S1, empty = outline_segments(o, A, s.u, s.L)
    r = o.arrays.radius
    for n in range(len(T)):
        for p, (i, j) in enumerate(LEG_PAIRS):
            if got[n, p] > 0.03:
                continue                      # far pairs: a coarse check is enough below
            pts = np.concatenate([_capsule_surface(S0[n, i, a], S1[n, i, a], r[a])
                                  for a in range(len(r)) if not empty[n, i, a]])
            d = np.min([np.linalg.norm(pts[:, None] - _closest(S0[n, j, b], S1[n, j, b], pts)[:, None],
                                       axis=-1)[:, 0] - r[b]
                        for b in range(len(r)) if not empty[n, j, b]], axis=0)
            # surface points of i: their distance to j's capsules is >= the clearance, equal
            # at the closest point to sampling accuracy (24 x 24 per capsule: < 1 mm)
            assert got[n, p] <= d.min() + 1e-9 and d.min() - got[n, p] < 1e-3, (n, p)
            surf = float(leg_leg_clearance(o, A[n, i], A[n, i] + s.l[n, i], o, A[n, j],
                                           A[n, j] + s.l[n, j], spacing=2e-3))
            assert got[n, p] <= surf + 1e-6, (n, p, got[n, p], surf)
    assert (got < 0.03).any()


def _closest(P0, P1, X):
    """(M, 3) closest points of segment P0-P1 to points X (M, 3)."""
    d = P1 - P0
    t = np.clip((X - P0) @ d / (d @ d), 0.0, 1.0)
    return P0 + t[:, None] * d


def test_outline_torso_clearance_on_a_cylinder_trunk(design):
    """A vertical cylinder trunk (radius 0.10 m) has an exact distance: the outline's torso
    clearance equals the dense (2001 points per segment) minimum of distance minus radius to
    second order in the sample spacing, and never exceeds it by more."""
    from brace_design.actuator_body import outline_for
    from brace_design.kinematics.interference import outline_segments
    from brace_design.kinematics.stewart import leg_state

    g = design.lower
    o = outline_for(g.actuator)
    T_lo = design.rings.pelvic.T_PR
    c = design.rings.pelvic.p_PR[:2]
    R = 0.10

    def trunk(P):
        return np.hypot(P[:, 0] - c[0], P[:, 1] - c[1]) - R

    got = leg_torso_clearance(g, g.T_home[None], T_lo, trunk, n_points=21)[0]
    s = leg_state(g.p_base, g.p_platform, g.T_home[None])
    A = np.broadcast_to(g.p_base, s.l.shape)
    S0, S1, empty = outline_segments(o, A, s.u, s.L)
    f = np.linspace(0, 1, 2001)[:, None]
    for k in range(6):
        ref = min(trunk((S0[0, k, a] + f * (S1[0, k, a] - S0[0, k, a])) @ T_lo[:3, :3].T
                        + T_lo[:3, 3]).min() - r for a, r in enumerate(o.arrays.radius))
        assert ref - 1e-9 <= got[k] <= ref + 5e-4, (k, got[k], ref)
