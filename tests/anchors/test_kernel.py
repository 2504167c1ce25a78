"""The compiled kernel (anchors/kernel.py) against the numpy path it replaces and against the
kinematics engine: same margins (the actuator outline's leg-leg, torso and band clearances
included), Jacobians, statics and force capacities to rounding, for both trunk models it knows,
with a stiffness load, on infeasible layouts and at a singular pose."""
import functools

import numpy as np
import pytest

from brace_design.actuators import get_actuator
from brace_design.anchors.fast import ModuleProblem, clip_margins
from brace_design.anchors.layout import Layout, LayoutOptions
from brace_design.anchors.optimise import _encode_design, baseline_for, build_design
from brace_design.anchors.requirements import (MODULE_RINGS, Requirements, RingSurrogate,
                                               bands_near, module_wrenches, trunk_distance)
from brace_design.anchors.verify import check_poses
from brace_design.examples import girl_158_rings
from brace_design.model import CorrectiveLoad, TaskSpace
from brace_design.scans.distance import TrunkDistanceField

from .planted import THIN_TRUNK, circle_rings, thin_trunk

RINGS = girl_158_rings()
ACT = get_actuator("L16-50-150")
TASKS = {"lower": TaskSpace(), "upper": TaskSpace()}
ACTS = {"lower": ACT, "upper": ACT}


def _grid_field(spacing=0.004, shrink=0.03) -> TrunkDistanceField:
    """A grid field sampled from the ring surrogate, on a box that stops short of the leg reach
    in x and z (``shrink`` m), so queries outside the box are exercised too."""
    sur = trunk_distance(RINGS)
    zs = sur.zs
    lo = np.array([-0.20, -0.16, zs[0] - 0.02])
    hi = np.array([0.20 - shrink, 0.16, zs[-1] + 0.02 - shrink])
    axes = [np.arange(lo[i], hi[i] + 1e-12, spacing) for i in range(3)]
    G = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    return TrunkDistanceField(values=sur(G).astype(np.float32), origin=lo, spacing=spacing)


@functools.lru_cache(maxsize=1)
def _baseline_x0() -> np.ndarray:
    """The tuned baseline's design vector (shared by the tests: the grid search takes seconds)."""
    lay = Layout(RINGS, LayoutOptions(), Requirements())
    bd, _ = baseline_for(RINGS, ACTS, TASKS, CorrectiveLoad(), Requirements(band_margin=None))
    return _encode_design(lay, bd)


def _layouts(n_near=6, n_random=10, seed=3, n_band=0):
    """Design vectors near the tuned baseline (tuned without the band check: mostly feasible
    otherwise) and uniform in the bounds (mostly not), so both sides of every constraint are
    compared; plus the ``n_band`` of 500 uniform layouts whose lower module clears the ring
    bands best (few layouts do: a leg beside a band needs the housing radius of standoff)."""
    rng = np.random.default_rng(seed)
    lay = Layout(RINGS, LayoutOptions(), Requirements())
    x0 = _baseline_x0()
    span = lay.upper_bounds - lay.lower_bounds
    near = np.clip(x0 + rng.normal(0, 0.05, (n_near, lay.dim)) * span, lay.lower_bounds, lay.upper_bounds)
    far = rng.uniform(lay.lower_bounds, lay.upper_bounds, (n_random, lay.dim))
    out = [near, far]
    if n_band:
        pool = rng.uniform(lay.lower_bounds, lay.upper_bounds, (500, lay.dim))
        w = module_wrenches(RINGS, CorrectiveLoad())["lower"]
        prob = ModuleProblem(RINGS, "lower", ACT, TaskSpace(), w, Requirements(), trunk_distance(RINGS))
        band = prob._raw_kernel(*lay.decode(pool).anchors["lower"])[0][..., 5].max(1)
        out.append(pool[np.argsort(band)[-n_band:]])
    return lay, np.concatenate(out)


def _compare(prob: ModuleProblem, A, B):
    raw_k, J_k, ok_k, tau_k, cap_k = prob._raw_kernel(A, B)
    raw_n, J_n, ok_n, tau_n, cap_n = prob._raw_numpy(A, B)
    assert np.array_equal(ok_k, ok_n)
    # stroke, bend, leg-leg, torso: the same formulas in double precision (bend: arccos near 0
    # turns a 1e-16 rounding of the cosine into ~2e-8 rad; the torso grid holds float32, which
    # scipy's interpolation returns as float32: ~1e-9 m)
    for k, atol in ((0, 1e-12), (1, 1e-7), (2, 1e-12), (3, 2e-8), (5, 1e-9)):
        assert np.allclose(raw_k[..., k], raw_n[..., k], rtol=0, atol=atol), k
    assert np.allclose(J_k, J_n, rtol=0, atol=1e-12)
    ok = ok_n
    # statics: Gauss-Jordan here vs LAPACK there; near-singular poses amplify rounding
    assert np.allclose(tau_k[ok], tau_n[ok], rtol=1e-7, atol=1e-9)
    assert np.allclose(cap_k[ok], cap_n[ok], rtol=1e-7, atol=1e-9)
    assert np.isinf(tau_k[~ok]).all() and (cap_k[~ok] == 0).all()
    return raw_k


@pytest.mark.parametrize("trunk_kind", ["grid", "rings"])
def test_kernel_matches_the_numpy_path(trunk_kind):
    trunk = _grid_field() if trunk_kind == "grid" else trunk_distance(RINGS)
    lay, X = _layouts(n_band=3)
    dec = lay.decode(X)
    load = CorrectiveLoad(stiffness=np.diag([300.0, 300, 200, 5, 5, 5]))
    w = module_wrenches(RINGS, load)
    sides = np.zeros((2, 6), bool)      # (passes, fails) seen per constraint
    for m in ("lower", "upper"):
        # no torso margin: these layouts sit within 5 mm of the trunk at their centre, and with
        # the trunk following the rings no displaced pose takes them further away, so at the
        # default margin the torso column would never pass
        prob = ModuleProblem(RINGS, m, ACT, TASKS[m], w[m], Requirements(torso_margin=0.0), trunk,
                             stiffness=load.stiffness, n_dirs=16).with_safety(load.safety_factor)
        assert prob.path == "kernel"
        A, B = dec.anchors[m]
        raw = _compare(prob, A, B)
        sides[0] |= (raw[..., :6] >= 0).any(axis=(0, 1))
        sides[1] |= (raw[..., :6] < 0).any(axis=(0, 1))
    # the comparison covered both sides of every constraint
    assert sides.all(), sides


def test_kernel_path_agrees_with_the_kinematics_engine():
    """The kernel (not the numpy path) against ``verify.check_poses``: the engine's own legs,
    Jacobian, statics and interference code, with the scan-like grid field as the trunk."""
    field = _grid_field()
    req = Requirements(surface_distance=field, min_inv_kappa=0.05)
    lay, X = _layouts(n_near=4, n_random=2)
    load = CorrectiveLoad()
    w = module_wrenches(RINGS, load)
    for x in X:
        d = build_design(RINGS, lay, x, ACTS, TASKS, load, req)
        for m in ("lower", "upper"):
            prob = ModuleProblem(RINGS, m, ACT, TaskSpace(), w[m], req, field,
                                 leg_points=21).with_safety(load.safety_factor)
            assert prob.path == "kernel"
            A, B = lay.decode(x[None]).anchors[m]
            r = prob.evaluate(A, B)
            ch = check_poses(d.module(m), prob.q, req, field, w[m], load.safety_factor,
                             T_P_lower=RINGS[MODULE_RINGS[m][0]].T_PR, band_points=7,
                             bands=bands_near(RINGS, m, req.limits))
            want = clip_margins(ch.margins.copy(), prob.exact_floor)
            for k in (0, 1, 2, 4):
                assert np.allclose(r.raw[0, :, k], want[:, k], rtol=1e-6, atol=1e-7), k
            assert np.allclose(r.raw[0, :, 3], want[:, 3], atol=1e-8)
            # band: the same sampling and refinement; bands from the patient frame there
            assert np.allclose(r.raw[0, :, 5], want[:, 5], atol=1e-8)
            assert np.allclose(r.raw[0, :, 6], ch.margins[:, 6], atol=1e-8)
            assert np.allclose(r.force_cap[0], ch.force_cap, rtol=1e-6)


def test_singular_pose_is_flagged_like_the_numpy_path():
    # all six legs vertical through one vertical plane: J's moment columns are rank-deficient
    prob = ModuleProblem(RINGS, "lower", ACT, TaskSpace(kind="poses", poses=np.zeros((1, 6))),
                         np.array([76.0, 0, 0, 0, 0, 2.0]), Requirements(), trunk_distance(RINGS))
    assert prob.path == "kernel"
    B = np.zeros((1, 6, 3))
    B[0, :, 0] = np.linspace(-0.1, 0.1, 6)          # upper ring frame, on its x axis
    R_h, p_h = prob.T_home[:3, :3], prob.T_home[:3, 3]
    A = (p_h + B @ R_h.T) - R_h[:, 2] * 0.17         # each leg 170 mm along the upper ring's z
    raw_k, _, ok_k, tau_k, cap_k = prob._raw_kernel(A, B)
    raw_n, _, ok_n, tau_n, cap_n = prob._raw_numpy(A, B)
    assert not ok_k[0, 0] and not ok_n[0, 0]
    assert np.isinf(tau_k[0, 0]) and np.isinf(tau_n[0, 0]) and cap_k[0, 0] == cap_n[0, 0] == 0.0
    assert raw_k[0, 0, 4] == raw_n[0, 0, 4] == -np.inf


def test_numpy_path_runs_where_the_kernel_cannot():
    w = module_wrenches(RINGS, CorrectiveLoad())["lower"]
    sur = trunk_distance(RINGS)
    assert isinstance(sur, RingSurrogate)
    custom = ModuleProblem(RINGS, "lower", ACT, TaskSpace(), w, Requirements(), lambda p: sur(p))
    assert custom.path == "numpy"
    # the band check runs in the kernel, enforced or not
    for margin in (None, 0.002):
        band = ModuleProblem(RINGS, "lower", ACT, TaskSpace(), w, Requirements(band_margin=margin), sur)
        assert band.path == "kernel"


def test_planted_thin_trunk_surrogate_is_the_cylinder():
    """The planted tests search on THIN_TRUNK (a ring surrogate, read by the kernel) in place of
    the plain cylinder callable thin_trunk: the same signed distance everywhere a leg can be,
    inside and outside the trunk, below, between and above the ring levels."""
    rng = np.random.default_rng(7)
    p = np.c_[rng.uniform(-0.3, 0.3, (20000, 2)), rng.uniform(-0.5, 1.5, 20000)]
    near = np.c_[rng.uniform(-0.07, 0.07, (2000, 2)), rng.uniform(0.0, 0.5, 2000)]
    for q in (p, near):
        assert np.allclose(THIN_TRUNK(q), thin_trunk(q), rtol=0, atol=1e-9)
    assert (thin_trunk(near) < 0).any() and (thin_trunk(near) > 0).any()


def test_callable_trunk_numpy_path_equals_the_kernel_path():
    """A plain callable trunk runs the numpy path; the same trunk as a ring surrogate runs the
    kernel: every margin, 1/kappa and force capacity agree on planted circles (band check on),
    on layouts that pass and fail the torso clearance."""
    rings = circle_rings()
    req = Requirements(keepouts=(), torso_margin=0.0)
    lay = Layout(rings, LayoutOptions(), req)
    X = np.random.default_rng(2).uniform(lay.lower_bounds, lay.upper_bounds, (12, lay.dim))
    w = module_wrenches(rings, CorrectiveLoad())
    torso_sides = np.zeros(2, bool)
    for m in ("lower", "upper"):
        A, B = lay.decode(X).anchors[m]
        res = {}
        for name, trunk in (("numpy", thin_trunk), ("kernel", THIN_TRUNK)):
            prob = ModuleProblem(rings, m, ACT, TaskSpace(scale=0.5), w[m], req, trunk, n_dirs=8)
            assert prob.path == name
            prob.exact_floor = np.inf           # no clipping: every column exact
            res[name] = prob.evaluate(A, B)
        n, k = res["numpy"], res["kernel"]
        # bend: arccos near 0 turns a 1e-16 rounding of the cosine into ~1e-8 rad; force: the
        # statics (Gauss-Jordan there, LAPACK here) to a relative 1e-7 near singular poses
        for c, (rtol, atol) in enumerate(((0, 1e-12), (0, 1e-7), (0, 1e-12), (0, 1e-9),
                                          (1e-7, 1e-6), (0, 1e-9), (0, 1e-9))):
            assert np.allclose(n.raw[..., c], k.raw[..., c], rtol=rtol, atol=atol), c
        assert np.allclose(n.inv_kappa, k.inv_kappa, atol=1e-9)
        assert np.allclose(n.force_cap, k.force_cap, rtol=1e-7)
        torso_sides |= [(k.raw[..., 3] >= 0).any(), (k.raw[..., 3] < 0).any()]
    assert torso_sides.all()


def test_search_cross_module_clearance_matches_the_engine():
    """fast.CrossProblem (kernel pair loop) against kinematics.interference's
    cross_module_leg_distances on the same pose pairs, for separate middle mounts."""
    from brace_design.anchors.fast import CrossProblem
    from brace_design.kinematics.interference import cross_module_leg_distances
    from brace_design.kinematics.taskspace import displaced_pose
    rng = np.random.default_rng(5)
    req = Requirements()
    lay = Layout(RINGS, LayoutOptions(shared_mid=False), req)
    X = rng.uniform(lay.lower_bounds, lay.upper_bounds, (6, lay.dim))
    dec = lay.decode(X)
    load = CorrectiveLoad()
    w = module_wrenches(RINGS, load)
    probs = {m: ModuleProblem(RINGS, m, ACT, TASKS[m], w[m], req, trunk_distance(RINGS))
             for m in ("lower", "upper")}
    cp = CrossProblem(probs)
    S_l, S_u = rng.uniform(0, 1, 6), rng.uniform(0, 1, 6)
    got = cp.margins(*dec.anchors["lower"], *dec.anchors["upper"], S_l, S_u)
    for i in range(6):
        d = build_design(RINGS, lay, X[i], ACTS, TASKS, load, req)
        lo, up = d.module("lower"), d.module("upper")
        ql = probs["lower"].centre + S_l[i] * cp.rays["lower"]
        qu = probs["upper"].centre + S_u[i] * cp.rays["upper"]
        ref, _ = cross_module_leg_distances(lo, up, displaced_pose(lo.T_home, ql),
                                            displaced_pose(up.T_home, qu))
        assert got[i] == pytest.approx(ref.min() - cp.need, abs=1e-12)
    # the scale factor: 1 where the pairs clear, the linear-interpolation factor where only the
    # reached scales clash, the normalised centre margin where even the centres clash
    f = cp.scale_factor(*dec.anchors["lower"], *dec.anchors["upper"], S_l, S_u)
    ok = got - cp.search_margin >= 0
    assert (f[ok] == 1.0).all() and (f[~ok] < 1.0).all()
