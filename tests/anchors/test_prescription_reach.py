"""Per-mode reach of a design against a prescription, checked against analytic answers and an
independent dense sweep; planted prescriptions reached exactly and provably out of stroke."""

import numpy as np
import pytest

from brace_design.actuators import get_actuator
from brace_design.anchors.baseline import symmetric_design
from brace_design.anchors.reach import design_reach, module_ok_fn, ray_reach
from brace_design.anchors.requirements import Requirements
from brace_design.anchors.verify import check_poses
from brace_design.kinematics.stewart import leg_lengths
from brace_design.kinematics.taskspace import displaced_pose
from brace_design.prescription import Mode, ModulePrescription, Prescription

from .planted import circle_rings, thin_trunk

ACT = get_actuator("L16-50-150")


REQ = Requirements(keepouts=(), surface_distance=thin_trunk)


@pytest.fixture(scope="module")
def design():
    return symmetric_design(circle_rings(), ACT, separation=np.deg2rad(20.0))


def _heave_limit(geom, req):
    """Analytic: under pure heave z every leg of the symmetric design has the same length
    sqrt(rho^2 + (h + z)^2); the + heave that brings it to L_max - stroke margin."""
    A = np.asarray(geom.p_base)
    B = (np.asarray(geom.T_home)[:3, :3] @ np.asarray(geom.p_platform).T).T + np.asarray(geom.T_home)[:3, 3]
    d = B - A
    rho, h = np.hypot(d[:, 0], d[:, 1]), d[:, 2]
    assert np.allclose(rho, rho[0]) and np.allclose(h, h[0])
    L_top = geom.actuator.L_max - req.stroke_margin
    return float(np.sqrt(L_top ** 2 - rho[0] ** 2) - h[0])


def _stroke_ok(geom, req):
    act = geom.actuator

    def ok(q):
        L = leg_lengths(geom.p_base, geom.p_platform, displaced_pose(geom.T_home, q))
        return ((L >= act.L_min + req.stroke_margin) & (L <= act.L_max - req.stroke_margin)).all(1)
    return ok


def test_planted_heave_reached_exactly(design):
    g = design.module("lower")
    z_star = _heave_limit(g, REQ)
    assert 0.001 < z_star < 0.06
    # a heave amplitude the design reaches exactly at its edge, and one 25 % beyond it
    for amp, want in ((z_star, 1.0), (1.25 * z_star, 0.8)):
        mp = ModulePrescription((Mode("heave", amp * 1e3),))
        task = mp.task()
        r = ray_reach(_stroke_ok(g, REQ), task, np.array([md.extreme for md in mp.modes]))
        assert r[0, 0] == pytest.approx(want, abs=1.0 / (32 * 64) + 1e-9)


def test_provably_out_of_stroke(design):
    # heave of +-30 mm needs 60 mm of leg travel on a near-vertical leg: more than the 50 mm
    # stroke, whatever the layout; the engine's dense verification cannot reach scale 1
    from brace_design.anchors.requirements import module_wrenches
    from brace_design.anchors.verify import verify_module
    g = design.module("lower")
    mp = ModulePrescription((Mode("heave", 30.0),))
    task = mp.task()
    q = np.array([[0, 0, 0.03, 0, 0, 0], [0, 0, -0.03, 0, 0, 0]])
    L = leg_lengths(g.p_base, g.p_platform, displaced_pose(g.T_home, q))
    assert (L[0] - L[1]).min() > ACT.stroke            # the requirement alone exceeds the stroke
    v = verify_module(g, task, REQ, thin_trunk, module_wrenches(design.rings, design.load)["lower"],
                      1.5, 1.0, T_P_lower=design.rings.pelvic.T_PR)
    assert v.scale < 1.0 and "stroke" in v.binding
    r = ray_reach(_stroke_ok(g, REQ), task, np.array([md.extreme for md in mp.modes]))
    assert r.min() < 1.0


def test_design_reach_matches_dense_sweep(design):
    # the reach of every mode (grid + bisection) against an independent dense sweep along the
    # same rays (2001 points, first failing point) with the engine's full checks
    p = Prescription("t", ModulePrescription((Mode("lateral_shift", 50.0), Mode("axial_rotation", 25.0),
                                              Mode("three_point", (30.0, 20.0)), Mode("heave", 40.0))),
                     ModulePrescription((Mode("flexion", 25.0), Mode("lateral_bending", 25.0))))
    import dataclasses
    d = dataclasses.replace(design, task_lower=p.task("lower"), task_upper=p.task("upper"))
    metrics, lines = design_reach(d, p, REQ)
    assert len(lines["lower"]) == 4 and "of +-50 mm" in lines["lower"][0]
    t = np.linspace(0, 1, 2001)
    some_short = False
    for m in ("lower", "upper"):
        ok = module_ok_fn(d, m, REQ)
        c = np.asarray(d.task(m).centre)
        for md in p.module(m).modes:
            for sgn, key in ((1, "plus"), (-1, "minus")):
                okt = ok(c + sgn * t[:, None] * md.extreme)
                dense = 1.0 if okt.all() else t[max(int(np.argmin(okt)) - 1, 0)]
                got = metrics[f"{m}.reach.{md.name}.{key}"]
                assert got == pytest.approx(dense, abs=1.0 / 2000 + 1.0 / (32 * 64)), (m, md.name, key)
                some_short |= dense < 1.0
    assert some_short   # the case exercises a real edge, not only full reach
    # per-axis keys: the single-axis rays at the task space's semi-axes
    assert metrics["lower.reach_axis.x"] == pytest.approx(metrics["lower.reach.lateral_shift"])


def test_reach_of_failing_centre_is_zero(design):
    g = design.module("lower")
    p = ModulePrescription((Mode("flexion", 5.0),), correction=(0, 0, 40.0, 0, 0, 0))  # far off stroke
    r = ray_reach(_stroke_ok(g, REQ), p.task(), np.array([p.modes[0].extreme]))
    assert np.all(r == 0.0)


def test_check_poses_agrees_with_stroke_only_inside(design):
    # sanity for the planted tests: at the heave edge only the stroke binds (no other check fails)
    g = design.module("lower")
    z = _heave_limit(g, REQ) * 0.999
    from brace_design.anchors.requirements import module_wrenches
    ch = check_poses(g, np.array([[0, 0, z, 0, 0, 0]]), REQ, thin_trunk,
                     module_wrenches(design.rings, design.load)["lower"], 1.5,
                     T_P_lower=design.rings.pelvic.T_PR)
    assert (ch.margins >= 0).all()
