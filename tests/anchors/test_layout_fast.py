"""Parametrisation, requirements and the fast path against independent computations."""
import numpy as np
import pytest

from brace_design.actuators import get_actuator
from brace_design.anchors.fast import ModuleProblem
from brace_design.anchors.layout import Layout, LayoutOptions
from brace_design.anchors.optimise import _encode_design, baseline_for, build_design
from brace_design.anchors.requirements import (KeepOut, Requirements, bands_near, module_wrenches,
                                               trunk_distance)
from brace_design.anchors.verify import check_poses
from brace_design.errors import DesignError
from brace_design.examples import girl_158_rings
from brace_design.kinematics.stewart import leg_lengths
from brace_design.model import CorrectiveLoad, TaskSpace

RINGS = girl_158_rings()
ACT = get_actuator("L16-50-150")
RNG = np.random.default_rng(11)


def _layout(**kw):
    return Layout(RINGS, LayoutOptions(**kw), Requirements())


def test_keepouts_hold_for_every_vector_and_symmetry_mirrors():
    lay = _layout()
    X = RNG.uniform(lay.lower_bounds, lay.upper_bounds, (500, lay.dim))
    dec = lay.decode(X)
    for k in Requirements().keepouts:
        idx = [i for i, m in enumerate(lay.mounts) if m[0] == k.ring]
        d = np.abs(np.angle(np.exp(1j * (dec.theta[:, idx] - k.centre))))
        assert d.min() >= k.half_width - 1e-9
    for m in ("lower", "upper"):
        A, B = dec.anchors[m]
        # legs 3..5 are the mirror images (x -> -x) of legs 0..2
        assert np.allclose(A[:, 3:] * [-1, 1, 1], A[:, :3])
        assert np.allclose(B[:, 3:] * [-1, 1, 1], B[:, :3])
    # shared middle mounts: lower platform joint and upper base joint at the same angle, the
    # upper one at least joint_gap above
    Bl, Au = dec.anchors["lower"][1], dec.anchors["upper"][0]
    assert np.allclose(np.arctan2(Bl[..., 1], Bl[..., 0]), np.arctan2(Au[..., 1], Au[..., 0]))
    assert (Au[..., 2] - Bl[..., 2] >= Requirements().limits.joint_gap - 1e-12).all()


def test_joint_points_match_ring_point_and_bounds():
    lay = _layout(symmetric=False, shared_mid=False)
    X = RNG.uniform(lay.lower_bounds, lay.upper_bounds, (20, lay.dim))
    dec = lay.decode(X)
    lim = Requirements().limits
    for k, (lvl, leg, joints) in enumerate(lay.mounts):
        r = RINGS[lvl]
        for mod, end in joints:
            A, B = dec.anchors[mod]
            pts = (A if end == "base" else B)[:, leg]
            ref = r.point(dec.theta[:, k], r.thickness + dec.standoff[:, k], dec.dz[(mod, end)][:, leg])
            assert np.allclose(pts, ref)
            assert (np.abs(pts[:, 2]) <= r.band_width / 2 + lim.dz_reach + 1e-12).all()
    assert (dec.standoff >= lim.standoff_min).all() and (dec.standoff <= lim.standoff_max).all()
    assert len(lay.mounts) == 24 and len(_layout().mounts) == 18


def test_hole_pitch_snaps_to_holes():
    lay = _layout(hole_pitch=0.010)
    X = RNG.uniform(lay.lower_bounds, lay.upper_bounds, (50, lay.dim))
    dec = lay.decode(X)
    for k, (lvl, _, _) in enumerate(lay.mounts):
        holes = lay.maps[lvl].holes
        d = np.abs(dec.theta[:, k][:, None] - holes[None]).min(1)
        assert d.max() < 1e-9
    # holes are 10 mm apart along the inner ellipse (chords of 10 mm arcs), mirror-symmetric
    h = lay.maps["pelvic"].holes
    p = RINGS.pelvic.point(h)
    gaps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    regular = (gaps > 0.0099) & (gaps < 0.0101)
    assert regular.mean() > 0.9      # the rest: the anterior opening's gap and the posterior join
    assert np.abs(np.angle(np.exp(1j * ((np.pi - h)[:, None] - h[None])))).min(1).max() < 1e-9


def test_trunk_distance_exact_on_circles():
    from brace_design.model import Ring, RingSet
    I = np.eye(3)
    rs = RingSet(Ring("pelvic", [0, 0, 0], I, 0.1, 0.1, clearance=0.005),
                 Ring("mid", [0, 0, 0.15], I, 0.1, 0.1, clearance=0.005),
                 Ring("upper", [0, 0, 0.25], I, 0.1, 0.1, clearance=0.005))
    f = trunk_distance(rs)
    pts = np.c_[RNG.uniform(-0.2, 0.2, (100, 2)), RNG.uniform(0, 0.25, 100)]
    assert np.allclose(f(pts), np.linalg.norm(pts[:, :2], axis=1) - 0.095)


def test_wrenches_balance_three_point_load():
    load = CorrectiveLoad(lateral_force=76.0, derotation_moment=2.0, upper_share=0.4)
    w = module_wrenches(RINGS, load)
    # body forces: +F at mid, reactions on the pelvis = what the lower legs pass down minus
    # what the upper legs add; net force on the upper ring from its legs = -s F
    assert np.allclose(w["upper"][:3], [-0.4 * 76, 0, 0]) and np.isclose(w["upper"][5], -0.8)
    # moment balance of the middle ring about its centre: lower legs + upper legs' reaction
    # (force +sF at the upper ring's centre) - brace load (F, M) = 0
    r = RINGS.upper.p_PR - RINGS.mid.p_PR
    m_up_on_mid = -w["upper"][3:] + np.cross(r, -w["upper"][:3])
    assert np.allclose(w["lower"][3:] + m_up_on_mid - [0, 0, 2.0], 0, atol=1e-12)
    assert np.allclose(w["lower"][:3] - w["upper"][:3] - [76, 0, 0], 0)


def test_fast_path_agrees_with_the_kinematics_engine():
    # enforce the band check and a 1/kappa floor so both paths compute them
    req = Requirements(band_margin=0.002, min_inv_kappa=0.05)
    lay = _layout()
    acts = {"lower": ACT, "upper": ACT}
    tasks = {"lower": TaskSpace(), "upper": TaskSpace()}
    load = CorrectiveLoad()
    bd, _ = baseline_for(RINGS, acts, tasks, load, req)
    x0 = _encode_design(lay, bd)
    X = np.clip(x0 + RNG.normal(0, 0.05, (6, lay.dim)) * (lay.upper_bounds - lay.lower_bounds),
                lay.lower_bounds, lay.upper_bounds)
    w = module_wrenches(RINGS, load)
    trunk = trunk_distance(RINGS)
    for x in X:
        d = build_design(RINGS, lay, x, acts, tasks, load, req)
        for m in ("lower", "upper"):
            prob = ModuleProblem(RINGS, m, ACT, TaskSpace(), w[m], req, trunk, leg_points=21,
                                 band_points=13) \
                .with_safety(load.safety_factor)
            prob.exact_floor = np.inf           # no clipping: every column exact
            A, B = lay.decode(x[None]).anchors[m]
            r = prob.evaluate(A, B)
            g = d.module(m)
            # the design built for parts carries the same joints as the fast path's arrays
            assert np.allclose(np.sort(leg_lengths(g.p_base, g.p_platform, g.T_home)),
                               np.sort(leg_lengths(A[0], B[0], g.T_home)))
            ch = check_poses(g, prob.q, req, trunk, w[m], load.safety_factor,
                             T_P_lower=RINGS[{"lower": "pelvic", "upper": "mid"}[m]].T_PR,
                             bands=bands_near(RINGS, m, req.limits))
            # stroke, bend, leg-leg, force: same formulas, so equal to rounding
            for k in (0, 1, 2, 4):
                assert np.allclose(r.raw[0, :, k], ch.margins[:, k], rtol=1e-6, atol=1e-7), k
            # torso: same points along the outline (sample_plan at L_max / 20) -> equal
            assert np.allclose(r.raw[0, :, 3], ch.margins[:, 3], atol=1e-9)
            # leg-band: same sampling and golden-section steps per outline segment, but the
            # engine's own leg segments and frames -> equal to rounding
            assert np.allclose(r.raw[0, :, 5], ch.margins[:, 5], atol=1e-9)
            assert np.isfinite(ch.margins[:, 5]).all()
            # conditioning floor: the same 1/kappa on both paths
            assert np.allclose(r.raw[0, :, 6], ch.margins[:, 6], atol=1e-8)
            assert np.allclose(r.inv_kappa[0], ch.inv_kappa, atol=1e-8)
            assert np.allclose(r.force_cap[0], ch.force_cap, rtol=1e-6)


def test_bad_input_named():
    with pytest.raises(DesignError, match="stroke margin must be > 0"):
        Requirements(stroke_margin=0.0).check()
    with pytest.raises(DesignError, match="torso margin must be > 0"):
        Requirements(torso_margin=-0.001).check()
    full = (KeepOut("upper", 0.0, np.deg2rad(100)), KeepOut("upper", np.pi, np.deg2rad(85)))
    with pytest.raises(DesignError, match="upper ring: keep-outs leave"):
        Layout(RINGS, LayoutOptions(), Requirements(keepouts=full))
