"""The pure scene description against independent computations (no server)."""
from __future__ import annotations

import dataclasses

import numpy as np

from brace_design.kinematics.interference import LEG_PAIRS
import pytest

from brace_design.kinematics import BraceKinematics, leg_lengths, segment_distance
from brace_design.kinematics.taskspace import displaced_pose
from brace_design.model import RING_LEVELS
from brace_design.viewer.scene import (AMBER, GREEN, MAGENTA, RED, BracePose, pose_checks, build_scene, closest_points,
                                       jump_targets, pose_view, ring_band_mesh, slider_ranges,
                                       z_to_wxyz)


def _rods(view):
    return [c for c in view.legs if c.kind == "rod"]


def _random_q(design, module, rng, frac=1.0):
    r = slider_ranges(design, module) * frac
    return rng.uniform(r[:, 0], r[:, 1])


def test_home_legs_run_between_the_mounts_joint_centres(design):
    view = build_scene(design).home
    rods = _rods(view)
    assert len(rods) == 12 and len(view.joints) == 24
    seen = 0
    for mount in design.mounts:
        T = design.rings[mount.ring].T_PR
        for j in mount.joints:
            k = 6 * ("lower", "upper").index(j.module) + j.leg
            c = T[:3, :3] @ j.p_R + T[:3, 3]
            end = rods[k].start if j.end == "base" else rods[k].end
            np.testing.assert_allclose(end, c, atol=1e-12)
            seen += 1
    assert seen == 24
    np.testing.assert_allclose([r.length for r in rods], BraceKinematics.from_design(design).home_lengths(),
                               atol=1e-12)
    # at home the ring meshes do not move
    for lvl in RING_LEVELS:
        np.testing.assert_allclose(view.ring_delta[lvl], np.eye(4), atol=1e-12)


def test_slider_pose_lengths_are_the_engines_ik_and_rings_its_fk(design):
    rng = np.random.default_rng(3)
    bk = BraceKinematics.from_design(design)
    for _ in range(12):
        q_lo, q_up = _random_q(design, "lower", rng), _random_q(design, "upper", rng)
        view = pose_view(design, BracePose.from_displacements(design, q_lo, q_up))
        # per-module IK, computed independently of the chain (module pose = displaced home)
        L_lo = leg_lengths(design.lower.p_base, design.lower.p_platform, displaced_pose(design.lower.T_home, q_lo))
        L_up = leg_lengths(design.upper.p_base, design.upper.p_platform, displaced_pose(design.upper.T_home, q_up))
        np.testing.assert_allclose(view.L, np.concatenate([L_lo, L_up]), atol=1e-12)
        # the drawn cylinders have those lengths
        np.testing.assert_allclose([r.length for r in _rods(view)], view.L, atol=1e-12)
        # FK of the drawn lengths returns the drawn ring frames
        fk = bk.forward(np.array([r.length for r in _rods(view)]), L_min=None, L_max=None)
        assert fk.status == 0
        np.testing.assert_allclose(fk.T_mid, view.ring_T["mid"], atol=1e-9)
        np.testing.assert_allclose(fk.T_upper, view.ring_T["upper"], atol=1e-9)
        # meshes placed at T_PR follow the ring frame
        for lvl in RING_LEVELS:
            np.testing.assert_allclose(view.ring_delta[lvl] @ design.rings[lvl].T_PR, view.ring_T[lvl],
                                       atol=1e-12)
        # and the pose maps back to the slider values
        q2 = view.pose.displacements(design)
        np.testing.assert_allclose(np.concatenate(q2), np.concatenate([q_lo, q_up]), atol=1e-12)


def test_upper_ring_rides_on_the_mid_ring(design):
    q = np.array([0.01, -0.005, 0.003, 0.02, -0.03, 0.05])
    view = pose_view(design, BracePose.from_displacements(design, q, None))
    home = pose_view(design)
    # the upper module is not displaced: its six lengths do not change, the upper ring moves rigidly
    np.testing.assert_allclose(view.L[6:], home.L[6:], atol=1e-12)
    np.testing.assert_allclose(view.ring_delta["upper"], view.ring_delta["mid"], atol=1e-12)
    assert not np.allclose(view.L[:6], home.L[:6])


def _first_stroke_exit(design, module, direction):
    """Scale s at which a leg of ``module`` first leaves its stroke along q = s * direction, by
    bisection on the module's own IK (not the viewer's)."""
    g = design.module(module)

    def worst(s):
        L = leg_lengths(g.p_base, g.p_platform, displaced_pose(g.T_home, s * direction))
        return np.minimum(L - g.actuator.L_min, g.actuator.L_max - L).min()
    lo, hi = 0.0, 1.0
    while worst(hi) >= 0:
        hi *= 2
        assert hi < 1e3
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if worst(mid) >= 0 else (lo, mid)
    return lo, hi


@pytest.mark.parametrize("module,axis", [("lower", 2), ("upper", 0), ("upper", 5)])
def test_legs_turn_red_exactly_when_they_leave_the_stroke(design, module, axis):
    d = np.zeros(6)
    d[axis] = 0.01 if axis < 3 else np.deg2rad(1.0)
    lo, hi = _first_stroke_exit(design, module, d)
    # step 1e-9 (relative; ~1e-12 m of leg length) off the bisected edge: there the viewer's and
    # the module's IK may round to opposite sides (seen on an AMD EPYC, not on a Xeon)
    lo, hi = lo * (1 - 1e-9), hi * (1 + 1e-9)
    qs = {"lower": None, "upper": None}
    colours = {}
    for s in (lo, hi):
        qs[module] = s * d
        view = pose_view(design, BracePose.from_displacements(design, qs["lower"], qs["upper"]))
        colours[s] = [r.color for r in _rods(view)]
        # bodies share the rod's stroke colour unless they clash (magenta, see test_clash_*)
        assert [b.color for b in view.legs if b.kind == "body"] == [
            MAGENTA if view.clash[k] else c for k, c in enumerate(colours[s])]
    assert RED not in colours[lo]
    assert RED in colours[hi]
    k = [i for i, c in enumerate(colours[hi]) if c == RED]
    assert all(6 * ("lower", "upper").index(module) <= i < 6 * ("lower", "upper").index(module) + 6 for i in k)


def test_colours_follow_the_stroke_limits_at_random_poses(design):
    rng = np.random.default_rng(7)
    g = design.lower
    n_red = n_amber = 0
    for _ in range(60):
        q_lo, q_up = _random_q(design, "lower", rng, 2.5), _random_q(design, "upper", rng, 2.5)
        view = pose_view(design, BracePose.from_displacements(design, q_lo, q_up))
        for r in _rods(view):
            act = design.module(("lower", "upper")[r.leg // 6]).actuator
            L = r.length
            want = RED if (L < act.L_min or L > act.L_max) else \
                AMBER if min(L - act.L_min, act.L_max - L) < 0.005 else GREEN
            assert r.color == want
            n_red += want == RED
            n_amber += want == AMBER
        assert any("stroke" in v for v in view.violations) == any(r.color == RED for r in _rods(view))
    assert n_red > 0 and n_amber > 0 and g.actuator.L_min > 0   # the sample reached every colour


def test_leg_leg_clearance_markers_and_violations():
    from brace_design.anchors.baseline import symmetric_design
    from brace_design.examples import girl_158_rings
    from brace_design.kinematics import leg_leg_distances
    from brace_design.kinematics.interference import LEG_PAIRS

    base = symmetric_design(girl_158_rings())
    # 90 mm bodies collide; a family without an outline, so the body is the plain cylinder
    fat = dataclasses.replace(base.lower.actuator, name="fat-50-150", body_diameter=0.09)
    d = symmetric_design(girl_158_rings(), actuator=fat)
    view = pose_view(d)
    dist = np.stack([leg_leg_distances(d.lower, d.lower.T_home[None])[0],
                     leg_leg_distances(d.upper, d.upper.T_home[None])[0]])
    np.testing.assert_allclose(view.clearance, dist - 0.09, atol=1e-12)
    overl = [(m, p) for m in range(2) for p in range(15) if view.clearance[m, p] < 0]
    assert overl, "90 mm bodies should overlap somewhere"
    assert sum("leg-leg" in v for v in view.violations) == len(overl)
    n_close = int((view.clearance < 0.005).sum())
    assert len(view.markers.points) == n_close
    # each marker joins the closest points: its length is the engine's axis distance
    close = [(m, p) for m in range(2) for p in range(15) if view.clearance[m, p] < 0.005]
    for seg, col, (m, p) in zip(view.markers.points, view.markers.colors, close):
        assert np.linalg.norm(seg[1] - seg[0]) == pytest.approx(dist[m, p], abs=1e-7)
        assert tuple(col) == (RED if view.clearance[m, p] < 0 else AMBER)
        i, j = LEG_PAIRS[p]
        assert f"legs {i}-{j}" in view.markers.labels[close.index((m, p))]


def test_closest_points_match_segment_distance():
    rng = np.random.default_rng(0)
    P0, P1, Q0, Q1 = rng.normal(size=(4, 500, 3))
    Q1[:50] = Q0[:50] + (P1[:50] - P0[:50]) * 0.7          # parallel pairs
    Q1[50:60] = Q0[50:60]                                   # degenerate (a point)
    X, Y = closest_points(P0, P1, Q0, Q1)
    np.testing.assert_allclose(np.linalg.norm(X - Y, axis=-1), segment_distance(P0, P1, Q0, Q1), atol=1e-9)


def test_joint_markers_flag_bends_beyond_the_limit(design):
    d = dataclasses.replace(design, lower=dataclasses.replace(design.lower, bend_limit=np.deg2rad(3.0)))
    q = np.array([0.0, 0.0, 0.0, np.deg2rad(6.0), 0.0, 0.0])
    view = pose_view(d, BracePose.from_displacements(d, q, None))
    rods = _rods(view)
    home = _rods(pose_view(d))
    T_lo = np.asarray(view.ring_T["mid"])
    for k in range(6):
        # base axis (axis_base None): the home leg direction; the platform axis turns with the ring
        u = (rods[k].end - rods[k].start) / rods[k].length
        u0 = (home[k].end - home[k].start) / home[k].length
        ang_b = np.arccos(np.clip(u @ u0, -1, 1))
        R_delta = T_lo[:3, :3] @ d.rings.mid.R_PR.T
        ang_p = np.arccos(np.clip(u @ (R_delta @ u0), -1, 1))
        np.testing.assert_allclose(view.bend[k], [ang_b, ang_p], atol=1e-9)
        for e, ang in enumerate((ang_b, ang_p)):
            sph = view.joints[2 * k + e]
            assert sph.color == (RED if ang > np.deg2rad(3) else AMBER if ang > np.deg2rad(3) - np.deg2rad(5)
                                 else GREEN)
    assert any("U-joint bend" in v for v in view.violations)


def test_ring_band_mesh_is_a_closed_band_of_the_right_volume(design):
    import trimesh

    from brace_design.scans.synthetic import ellipse_perimeter

    for ring in design.rings:
        V, F = ring_band_mesh(ring, n=720)
        m = trimesh.Trimesh(V, F, process=True)
        assert m.is_watertight and m.is_winding_consistent and m.volume > 0
        # Steiner: area between an ellipse and its offset by t is P t + pi t^2
        t, w = ring.thickness, ring.band_width
        want = (ellipse_perimeter(ring.a, ring.b) * t + np.pi * t * t) * w
        assert m.volume == pytest.approx(want, rel=2e-4)
        # the inner surface lies on the ring's inner ellipse, in the ring frame
        Vr = (V - ring.p_PR) @ ring.R_PR
        inner = Vr[: 720]
        np.testing.assert_allclose((inner[:, 0] / ring.a) ** 2 + (inner[:, 1] / ring.b) ** 2, 1, atol=1e-12)


def test_z_to_wxyz_turns_z_onto_the_leg():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(1)
    for d in list(rng.normal(size=(50, 3))) + [np.array([0, 0, -2.0]), np.array([0, 0, 3.0])]:
        w, x, y, z = z_to_wxyz(d)
        R = Rotation.from_quat([x, y, z, w]).as_matrix()
        np.testing.assert_allclose(R @ [0, 0, 1], d / np.linalg.norm(d), atol=1e-12)


def test_slider_ranges_and_jump_targets(design):
    task = design.task_lower
    r = slider_ranges(design, "lower")
    np.testing.assert_allclose(r[:, 1], 1.5 * task.semi_axes * task.scale + task.centre)
    assert np.all(r[:, 0] <= 0) and np.all(r[:, 1] >= 0)
    t = jump_targets(design, "lower")
    assert np.all(t["home"] == 0)
    g = design.lower
    extremes = [k for k in t if k[0] in "+-"]
    assert len(extremes) == 12
    margins = {}
    for k, q in t.items():
        z = (q - task.centre) / (task.semi_axes * task.scale)
        if k in extremes:
            assert np.sum(z ** 2) == pytest.approx(1.0)
        L = leg_lengths(g.p_base, g.p_platform, displaced_pose(g.T_home, q))
        margins[k] = np.minimum(L - g.actuator.L_min, g.actuator.L_max - L).min()
    assert np.sum(((t["worst sampled (stroke)"] - task.centre) / task.semi_axes) ** 2) <= 1 + 1e-9
    assert margins["worst sampled (stroke)"] <= min(margins[k] for k in extremes) + 1e-12


def _cylinder_scan(R=0.11, n=300, dz=0.004, z0=-0.2, z1=0.55, flip=False):
    import trimesh

    from brace_design.viewer.scene import ScanGeometry

    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    z = np.arange(z0, z1 + 1e-9, dz)
    V = np.column_stack([np.tile(R * np.cos(th), len(z)), np.tile(R * np.sin(th), len(z)),
                         np.repeat(z, n)])                                 # open tube, z rows
    i, k = np.meshgrid(np.arange(n), np.arange(len(z) - 1))
    a, b = (k * n + i).ravel(), (k * n + (i + 1) % n).ravel()
    F = np.concatenate([np.stack([a, b, a + n], 1), np.stack([b, b + n, a + n], 1)])
    assert trimesh.Trimesh(V, F).is_winding_consistent
    return ScanGeometry(V, F[:, ::-1] if flip else F)


@pytest.fixture(scope="module")
def cylinder_field(design):
    """The optimiser's trunk field of the outward-wound cylinder, built once for both windings."""
    from brace_design.anchors.requirements import scan_trunk_distance
    from brace_design.scans.scan import Scan

    scan = _cylinder_scan(0.11)
    return scan_trunk_distance(Scan(scan.vertices, scan.faces, np.eye(4), {}), design.rings)


@pytest.mark.parametrize("flip", [False, True])
def test_torso_field_on_an_analytic_cylinder(design, flip, cylinder_field):
    """A cylinder 'torso' (radius 0.11 m, either winding): the scene's leg-torso check is the
    scans stage's trunk distance field (the optimiser's), equal to rho - R within 0.3 mm; the legs'
    clearance is the engine's ``leg_torso_clearance`` with that field (21 points per leg, as the
    optimiser's verification), within 0.3 mm of the analytic clearance, and the legs below the
    margin are exactly the ones reported."""
    from brace_design.actuator_body import outline_for
    from brace_design.kinematics import leg_segments, leg_torso_clearance
    from brace_design.scans.distance import TrunkDistanceField
    from brace_design.viewer.scene import TORSO_MARGIN, TORSO_POINTS

    R = 0.11
    scan = _cylinder_scan(R, flip=flip)
    sc = build_scene(design, scan=scan)
    td = sc.torso
    assert td.kind == "scan" and isinstance(td.distance, TrunkDistanceField)
    assert td.margin == TORSO_MARGIN and td.n_points == TORSO_POINTS == 21
    # built as the optimiser does, from the outward winding whichever way the file is wound
    np.testing.assert_array_equal(td.distance.values, cylinder_field.values)
    rng = np.random.default_rng(2)
    ang = rng.uniform(0, 2 * np.pi, 300)
    rho = rng.uniform(0.07, 0.15, 300)                      # within the field's 50 mm reach
    P = np.column_stack([rho * np.cos(ang), rho * np.sin(ang), rng.uniform(-0.05, 0.27, 300)])  # inside the box
    np.testing.assert_allclose(td(P), rho - R, atol=3e-4)
    # clearance of every leg body at home and at a displaced pose: the engine with the same
    # field, and the analytic cylinder distance of the same sample points
    for q_lo, q_up in ((None, None), (np.r_[rng.uniform(-0.01, 0.01, 3), 0, 0, 0.05], None)):
        pose = BracePose.from_displacements(design, q_lo, q_up)
        view = sc.update(pose)
        Tm = BraceKinematics.from_design(design).module_poses(pose.T_P_mid, pose.T_P_upper)
        # trunk coordinates: each module's lower ring where it was fitted (the trunk follows)
        Tl = [design.rings.pelvic.T_PR, design.rings.mid.T_PR]
        geoms = (design.lower, design.upper)
        want = np.concatenate([leg_torso_clearance(g, Tm[i][None], Tl[i], td.distance, n_points=21)[0]
                               for i, g in enumerate(geoms)])
        np.testing.assert_array_equal(view.torso, want)
        if q_lo is not None:
            continue     # displaced, the trunk follows the rings: no longer a fixed cylinder
        # at home: every segment of the actuator outline (its own radius) sampled densely
        # against the analytic cylinder
        exact = []
        for i, g in enumerate(geoms):
            o = outline_for(g.actuator)
            S, E = leg_segments(g, Tm[i][None], trim=0.0)
            L = np.linalg.norm(E - S, axis=-1)[0]
            t0, t1, r = o.stations(L)
            for k in range(6):
                u = (E[0, k] - S[0, k]) / L[k]
                best = np.inf
                for a, b, rad in zip(t0[k], t1[k], r):
                    if b <= a:
                        continue
                    pts = S[0, k] + np.linspace(a, b, 201)[:, None] * u
                    pts = pts @ Tl[i][:3, :3].T + Tl[i][:3, 3]
                    best = min(best, (np.hypot(pts[:, 0], pts[:, 1]) - R).min() - rad)
                exact.append(best)
        np.testing.assert_allclose(view.torso, exact, atol=3e-4)
    view = sc.home
    bad = {k for k in range(12) if view.torso[k] < TORSO_MARGIN}
    # the baseline's leg bodies (radius 14 mm) pass 110-150 mm from the z axis: a 0.11 m torso
    # comes closer than the 5 mm margin to some of them, not all
    assert bad and len(bad) < 12
    assert sum("leg-torso" in v and "scanned trunk" in v for v in view.violations) == len(bad)


def test_the_torso_the_design_was_checked_against_is_used(design):
    """A design checked against the ring surrogate (its provenance says so) is shown against the
    same surrogate (``anchors.requirements.trunk_distance``), with or without a scan, with its own
    torso margin; a design checked against a scan that is not loaded gets no figure and a note."""
    from brace_design.anchors.requirements import trunk_distance
    from brace_design.kinematics import leg_torso_clearance
    from brace_design.viewer.app import readout_markdown

    prov = {"requirements": {"torso_margin_m": 0.012, "torso_model": {
        "kind": "ring ellipses minus clearance, interpolated in height (no scan)"}}}
    d = dataclasses.replace(design, provenance=prov)
    sur = trunk_distance(design.rings)
    for scan in (None, _cylinder_scan()):
        sc = build_scene(d, scan=scan)
        assert sc.torso.kind == "rings" and sc.torso.same_as_design and sc.torso.margin == 0.012
        P = np.random.default_rng(0).normal(size=(50, 3)) * 0.1 + [0, 0, 0.15]
        np.testing.assert_array_equal(sc.torso(P), sur(P))
        want = np.concatenate([leg_torso_clearance(g, g.T_home[None], T, sur, n_points=21)[0]
                               for g, T in ((d.lower, d.rings.pelvic.T_PR), (d.upper, d.rings.mid.T_PR))])
        np.testing.assert_allclose(sc.home.torso, want, atol=1e-12)
        bad = [k for k in range(12) if want[k] < 0.012]
        assert sum("ring surrogate (< 12 mm)" in v for v in sc.home.violations) == len(bad)
        text = readout_markdown(sc.home, d, torso=sc.torso)
        assert "ring surrogate" in text and "required 12 mm" in text
    # designs from before the record was a dict name the surrogate in a string
    old = {"requirements": {"torso_model": "ring ellipses minus clearance, interpolated"}}
    assert build_scene(dataclasses.replace(design, provenance=old), scan=_cylinder_scan()).torso.kind == "rings"
    rec = {"requirements": {"torso_model": {"kind": "scan signed-distance field", "file": "/x/girl.ply",
                                            "sha256": "0" * 64}}}
    sc = build_scene(dataclasses.replace(design, provenance=rec))
    assert sc.torso is None and sc.home.torso is None
    assert any("girl.ply" in n and "--scan" in n for n in sc.notes)
    # a displayed mesh that is not the recorded scan: a figure, and a note that it may differ
    sc = build_scene(dataclasses.replace(design, provenance=rec), scan=_cylinder_scan())
    assert sc.torso.kind == "scan" and not sc.torso.same_as_design
    assert any("may differ from the design's metrics" in n for n in sc.notes)


def test_pose_list_task_spaces_get_sliders_and_targets(design):
    from brace_design.model import TaskSpace

    poses = np.array([[0.02, 0, 0, 0, 0, 0], [-0.01, 0.005, 0, 0, np.deg2rad(4), 0], [0, 0, 0.003, 0, 0, 0]])
    d = dataclasses.replace(design, task_upper=TaskSpace(kind="poses", poses=poses))
    r = slider_ranges(d, "upper")
    np.testing.assert_allclose(r[0], [-0.015, 0.03])          # 1.5 x the listed span in x
    assert r[3, 0] == pytest.approx(-np.deg2rad(1.0)) and r[4, 1] == pytest.approx(1.5 * np.deg2rad(4))
    t = jump_targets(d, "upper")
    np.testing.assert_allclose(t["max x (listed pose 0)"], poses[0])
    np.testing.assert_allclose(t["min x (listed pose 1)"], poses[1])
    assert any(np.allclose(t["worst sampled (stroke)"], p) for p in poses)


def test_point_cloud_scans_are_drawn_as_points(design):
    from brace_design.viewer.scene import PointsPrim, ScanGeometry

    pts = np.random.default_rng(0).normal(size=(500, 3)) * 0.1
    sc = build_scene(design, scan=ScanGeometry(pts, None))
    (p,) = [m for m in sc.meshes if m.kind == "scan"]
    assert isinstance(p, PointsPrim) and np.array_equal(p.points, pts)
    assert sc.torso is None and any("point-cloud" in n for n in sc.notes)


def test_band_clearance_is_live_and_clashing_bodies_are_magenta(design):
    from brace_design.anchors.requirements import MountLimits, bands_near
    from brace_design.kinematics.interference import leg_band_clearance

    home = pose_view(design)
    # at home the rings sit at T_PR: the same figure as the engine's on the design's own rings
    for m, (name, g) in enumerate((("lower", design.lower), ("upper", design.upper))):
        T_lo = design.rings["pelvic" if name == "lower" else "mid"].T_PR
        ref = leg_band_clearance(g, np.asarray(g.T_home)[None], T_lo,
                                 bands_near(design.rings, name, MountLimits()))[0]
        np.testing.assert_allclose(home.band[6 * m:6 * m + 6], ref, atol=1e-12)
    # drive the upper module sideways until some body cuts a band or another body
    q = np.zeros(6)
    for x in np.linspace(0, 0.06, 31):
        q[0] = x
        view = pose_view(design, BracePose.from_displacements(design, None, q))
        if any(view.clash):
            break
    assert any(view.clash)
    checks = {c["name"]: c for c in pose_checks(view, design)}
    bodies = [b for b in view.legs if b.kind == "body"]
    for k in range(12):
        band_bad = view.band[k] < view.band_margin
        leg_bad = any(view.clearance[k // 6, p] < 0 for p, pr in enumerate(LEG_PAIRS) if k % 6 in pr)
        assert view.clash[k] == (band_bad or leg_bad)
        assert (bodies[k].color == MAGENTA) == view.clash[k]
    assert checks["leg-band clearance"]["passed"] == (view.band.min() >= view.band_margin)
    assert checks["leg-band clearance"]["passed"] == (not any("leg-band" in v for v in view.violations))
    assert checks["leg-leg clearance"]["passed"] == (not any("leg-leg" in v for v in view.violations))
    assert checks["stroke margin"]["passed"] == (not any("stroke" in v for v in view.violations))
