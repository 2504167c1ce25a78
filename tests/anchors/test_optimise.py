"""optimise_anchors end to end on synthetic torsos (small budgets; long runs marked slow)."""
import numpy as np
import pytest

from brace_design import model
from brace_design.actuators import get_actuator
from brace_design.anchors.optimise import MODULES, optimise_anchors
from brace_design.anchors.requirements import Requirements, module_wrenches
from brace_design.anchors.verify import check_poses
from brace_design.cli import main
from brace_design.errors import DesignError
from brace_design.examples import girl_158_rings
from brace_design.kinematics.taskspace import dense_samples
from brace_design.model import ActuatorSpec, CorrectiveLoad, Ring, RingSet, TaskSpace

from .planted import I3, THIN_TRUNK, circle_rings, thin_trunk

# band clearance off: the planted problem is about the symmetric optimum of 1/kappa on circles
# (bands are checked by their own tests). The search runs on the thin trunk as a ring surrogate
# (the compiled kernel); the engine re-checks below measure against the plain cylinder callable
PLANTED_REQ = Requirements(keepouts=(), surface_distance=THIN_TRUNK, band_margin=None)
CHECK_REQ = Requirements(keepouts=(), surface_distance=thin_trunk, band_margin=None)
PLANTED_TASK = TaskSpace(scale=0.5)


@pytest.fixture(scope="module")
def planted():
    return optimise_anchors(circle_rings(), "L16-50-150", PLANTED_TASK, requirements=PLANTED_REQ,
                            seed=3, budget=0.15, suggest_actuators=False)


def _objective(d, prefix=""):
    return sum(d.metrics[f"{prefix}{m}.scale"] + 0.02 * d.metrics[f"{prefix}{m}.worst_inv_kappa"]
               for m in MODULES)


def test_planted_circles_recover_the_symmetric_optimum(planted):
    """On circles the best symmetric 6-6 layout is the reference optimum for 1/kappa (by
    symmetry); the optimiser must reach full scale and at least that conditioning (within 3%).
    The reference is an independent fine sweep of the classic layout's separation."""
    from brace_design.anchors.baseline import symmetric_design
    from brace_design.kinematics.taskspace import sample_task_space
    rings = circle_rings()
    act = get_actuator("L16-50-150")
    w = module_wrenches(rings, CorrectiveLoad())
    q = sample_task_space(PLANTED_TASK, seed=5)
    best = {m: 0.0 for m in MODULES}
    for sep in np.deg2rad(np.arange(4, 57, 2.0)):
        for dzp, dzu in ((0.0, 0.0), (-0.045, 0.045)):
            d = symmetric_design(rings, act, separation=sep, dz_pelvic=dzp, dz_upper=dzu)
            for m in MODULES:
                ch = check_poses(d.module(m), q, CHECK_REQ, thin_trunk, w[m], 1.5,
                                 T_P_lower=rings[{"lower": "pelvic", "upper": "mid"}[m]].T_PR)
                if (ch.margins >= 0).all():
                    best[m] = max(best[m], float(ch.inv_kappa.min()))
    assert all(b > 0 for b in best.values())
    for m in MODULES:
        assert planted.metrics[f"{m}.scale"] == 1.0
        assert planted.metrics[f"{m}.worst_inv_kappa"] >= 0.97 * best[m], (m, best[m])


def test_optimum_satisfies_every_constraint_on_a_fresh_dense_set(planted):
    """Re-check with the kinematics engine on a dense set the optimiser never saw (other seed)."""
    rings = planted.rings
    w = module_wrenches(rings, planted.load)
    for m in MODULES:
        g = planted.module(m)
        s = planted.metrics[f"{m}.scale"]
        t = planted.task(m)
        q = dense_samples(t.scaled(t.scale * s), seed=12345)
        ch = check_poses(g, q, CHECK_REQ, thin_trunk, w[m], planted.load.safety_factor,
                         T_P_lower=rings[{"lower": "pelvic", "upper": "mid"}[m]].T_PR)
        # verification is sample-based (2 633 poses); between samples a constraint may dip by
        # a fraction of a millimetre: stroke/leg/torso 0.3 mm, bend 0.2 deg, force 0.5 N
        tol = np.array([3e-4, np.deg2rad(0.2), 3e-4, 3e-4, 0.5, 3e-4, 1e-3])  # band, kappa: off (inf)
        assert (ch.margins >= -tol).all(), ch.margins.min(0)
    # mounts carry exactly the modules' joints
    for mt in planted.mounts:
        for j in mt.joints:
            g = planted.module(j.module)
            p = (g.p_base if j.end == "base" else g.p_platform)[j.leg]
            assert np.allclose(j.p_R, p)
    assert len(planted.mounts) == 18
    # round trip through design.json
    back = model.from_json(model.to_json(planted), expect=model.BraceDesign)
    assert np.allclose(back.upper.p_platform, planted.upper.p_platform)


@pytest.mark.slow  # a second full optimisation; determinism of the search
def test_same_seed_same_design(planted):
    again = optimise_anchors(circle_rings(), "L16-50-150", PLANTED_TASK, requirements=PLANTED_REQ,
                             seed=3, budget=0.15, suggest_actuators=False, threads=1)
    assert np.array_equal(np.asarray(again.provenance["design_vector"]),
                          np.asarray(planted.provenance["design_vector"]))
    assert np.array_equal(again.lower.p_base, planted.lower.p_base)


@pytest.mark.slow  # a study on a second patient
def test_beats_the_baseline_on_a_short_trunk():
    """girl_158: the tuned symmetric baseline cannot even hold the task centre; the optimum does
    better on the selected (lexicographic) objective."""
    d = optimise_anchors(girl_158_rings(), seed=0, budget=0.15, suggest_actuators=False)
    assert _objective(d) > _objective(d, "baseline.")
    assert sum(d.metrics[f"{m}.scale"] for m in MODULES) > \
        sum(d.metrics[f"baseline.{m}.scale"] for m in MODULES)


def test_infeasible_task_space_is_diagnosed(tmp_path):
    short = ActuatorSpec("short-10", closed_length=0.14, stroke=0.010, max_force=200.0,
                         no_load_speed=0.008, joint_extra=0.032)
    # no polish, a small budget: the diagnosis and the verified edge are under test, not the
    # search's last digits
    d = optimise_anchors(circle_rings(), short, PLANTED_TASK.scaled(1.0), requirements=PLANTED_REQ,
                         seed=0, budget=0.02, suggest_actuators=False, baseline=False, polish=False)
    for m in MODULES:
        assert 0.0 <= d.metrics[f"{m}.scale"] < 1.0
        diag = d.provenance["modules"][m]["diagnosis"]
        assert any(s.startswith(f"{m} module: stroke 10 mm, task space needs") for s in diag), diag
        assert "stroke" in d.provenance["modules"][m]["binding"]
    # the verified scale really is the edge: a little more fails on the dense set
    w = module_wrenches(d.rings, d.load)
    g = d.lower
    s = d.metrics["lower.scale"]
    q = dense_samples(d.task_lower.scaled(d.task_lower.scale * min(1.0, s + 0.02)), seed=1)
    ch = check_poses(g, q, CHECK_REQ, thin_trunk, w["lower"], 1.5)
    assert (ch.margins < 0).any()


def test_cli_errors_exit_2_and_write_nothing(tmp_path, capsys):
    far = RingSet(Ring("pelvic", [0, 0, 0], I3, 0.12, 0.1), Ring("mid", [0, 0, 0.40], I3, 0.12, 0.1),
                  Ring("upper", [0, 0, 0.5], I3, 0.12, 0.1))
    p = tmp_path / "rings.json"
    p.write_text(model.to_json(far))
    out = tmp_path / "out"
    assert main(["optimise", str(p), "--out", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    assert "lower module: rings 400 mm apart" in err and "L16-50-150 reaches only" in err
    assert not out.exists()
    assert main(["optimise", str(p), "--out", str(out), "--stroke-margin-mm", "0", "-q"]) == 2
    assert "--stroke-margin-mm 0.0 is out of range" in capsys.readouterr().err
    with pytest.raises(DesignError, match="objective"):
        optimise_anchors(far, objective="nope")


def test_cli_writes_design_plots_and_table(planted, tmp_path, monkeypatch):
    """`brace-design optimise` on rings without a scan hands its options to the fixed-ring search
    and writes the design that search returns, its plots and its table. The search is stood in
    for by the planted optimum (a real optimise_anchors design): the real search behind the CLI
    runs in the error test above and in test_pipeline's wider-search test."""
    import brace_design.stages.optimise as stage      # the name the optimise stage calls

    seen = {}

    def search(rings, actuator=None, **kw):
        seen.update(kw, rings=rings, actuator=actuator)
        return planted
    monkeypatch.setattr(stage, "optimise_anchors", search)
    p = tmp_path / "rings.json"
    p.write_text(model.to_json(circle_rings()))
    out = tmp_path / "out"
    assert main(["optimise", str(p), "--out", str(out), "--budget", "0.05", "--no-keepouts",
                 "--accept-partial", "--no-suggest", "-q"]) == 0
    # the options reached the search, in SI
    assert seen["budget"] == 0.05 and seen["seed"] == 0 and seen["suggest_actuators"] is False
    assert seen["requirements"].keepouts == () and seen["actuator"] in (None, "L16-50-150")  # default
    assert seen["requirements"].surface_distance is None          # no scan: the ring surrogate
    assert np.allclose(seen["rings"].mid.p_PR, circle_rings().mid.p_PR)
    assert sorted(x.name for x in out.iterdir()) == [".brace-design", "anchors.png", "convergence.png",
                                                      "design.json", "metrics.txt"]
    d = model.from_json((out / "design.json").read_text(), expect=model.BraceDesign)
    assert d.provenance["seed"] == planted.provenance["seed"] and "lower.worst_inv_kappa" in d.metrics
    assert np.array_equal(d.upper.p_platform, planted.upper.p_platform)
    txt = (out / "metrics.txt").read_text()
    assert "stroke margin left (mm)" in txt and "baseline" in txt


@pytest.mark.slow  # a study; the floor binding is checked fast below
def test_conditioning_floor_holds_on_the_dense_set():
    """With Requirements(min_inv_kappa=k) a verified design keeps 1/kappa >= k at every dense
    pose of its verified scale (checked again on a fresh set)."""
    req = Requirements(keepouts=(), surface_distance=THIN_TRUNK, min_inv_kappa=0.2, band_margin=None)
    d = optimise_anchors(circle_rings(), "L16-50-150", PLANTED_TASK, requirements=req, seed=1,
                         budget=0.1, suggest_actuators=False)
    w = module_wrenches(d.rings, d.load)
    checked = 0
    for m in MODULES:
        s = d.metrics[f"{m}.scale"]
        t = d.task(m)
        q = dense_samples(t.scaled(t.scale * s), seed=777)
        ch = check_poses(d.module(m), q, req, thin_trunk, w[m], 1.5,
                         T_P_lower=d.rings[{"lower": "pelvic", "upper": "mid"}[m]].T_PR)
        if s == 0.0 and (ch.margins < 0).any():
            continue  # not even the centre is feasible: nothing verified to hold
        assert d.metrics[f"{m}.worst_inv_kappa"] >= 0.2 - 1e-9
        assert ch.inv_kappa.min() > 0.2 - 5e-3, (m, ch.inv_kappa.min())
        checked += 1
    assert checked >= 1
    with pytest.raises(DesignError, match="min 1/kappa must be in"):
        Requirements(min_inv_kappa=1.5).check()


def test_conditioning_floor_binds_in_the_verification(planted):
    """A floor the free optimum breaks at the edge of its task space but not at the centre (half
    way between its centre and worst 1/kappa) must cut the verified scale below 1, name
    conditioning as binding, and hold at every dense pose of the scale it reports. This is the
    floor the end-to-end test above cannot make bind on circles (their 1/kappa stays >= 0.5)."""
    from brace_design.anchors.verify import verify_module
    rings = planted.rings
    w = module_wrenches(rings, planted.load)
    for m in MODULES:
        g = planted.module(m)
        t = planted.task(m)
        T_lo = rings[{"lower": "pelvic", "upper": "mid"}[m]].T_PR
        free = check_poses(g, dense_samples(t, seed=1), CHECK_REQ, thin_trunk, w[m], 1.5,
                           T_P_lower=T_lo)
        centre = check_poses(g, np.asarray(t.centre)[None], CHECK_REQ, thin_trunk, w[m], 1.5,
                             T_P_lower=T_lo)
        k = 0.5 * (free.inv_kappa.min() + centre.inv_kappa[0])
        assert free.inv_kappa.min() < k < centre.inv_kappa[0]
        req = Requirements(keepouts=(), surface_distance=thin_trunk, min_inv_kappa=float(k),
                           band_margin=None)
        v = verify_module(g, t, req, thin_trunk, w[m], 1.5, claimed_scale=1.0, T_P_lower=T_lo)
        assert v.failures and v.failures[0][0] == "conditioning"
        assert 0.0 < v.scale < 1.0 and "conditioning" in v.binding, (m, v.scale, v.binding)
        assert v.checks.inv_kappa.min() >= k
        # just above the reported scale some dense pose breaks the floor
        c = np.asarray(t.centre)
        q = c + (dense_samples(t, seed=1) - c) * min(1.0, v.scale + 1.0 / 64)
        above = check_poses(g, q, req, thin_trunk, w[m], 1.5, T_P_lower=T_lo)
        assert above.inv_kappa.min() < k


@pytest.fixture(scope="module")
def separate():
    from brace_design.anchors.layout import LayoutOptions
    return optimise_anchors(girl_158_rings(), seed=0, budget=0.05,
                            layout=LayoutOptions(shared_mid=False), suggest_actuators=False)


@pytest.mark.slow  # a separate-mount optimisation
def test_separate_mounts_keep_the_modules_apart(separate):
    """24 separate parts on the short trunk: 24 mounts, the two modules' middle-ring mounts at
    least a mount width apart, the cross-module clearance (engine, every pose pair) kept."""
    d, rings = separate, girl_158_rings()
    assert len(d.mounts) == 24
    assert d.metrics["cross.min_leg_leg_margin_m"] >= 0.0, d.provenance["cross_module"]
    mids = [m for m in d.mounts if m.ring == "mid"]
    assert len(mids) == 12
    pts = np.array([rings["mid"].point(m.theta, 0.0, 0.0)[:2] for m in mids])   # as Layout.spacing_margin
    dist = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(12)
    assert dist.min() >= Requirements().limits.mount_width - 1e-6


@pytest.mark.slow
def test_separate_mounts_beat_the_baseline_starts_alone(separate):
    """Starting from the shared optimum does at least as well as the same search started from
    the baseline alone (as the search did before the multi-start; 0.27 vs 0.96 on the example)."""
    from brace_design.anchors import optimise as O
    from brace_design.anchors.layout import LayoutOptions
    old = O._separate_starts
    try:
        O._separate_starts = lambda *a, **k: []
        d0 = optimise_anchors(girl_158_rings(), seed=0, budget=0.05,
                              layout=LayoutOptions(shared_mid=False), suggest_actuators=False)
    finally:
        O._separate_starts = old
    assert _objective(separate) >= _objective(d0) - 1e-9, (_objective(separate), _objective(d0))
