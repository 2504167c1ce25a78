"""Leg-torso clearance from the scan: the optimiser's design keeps its margin against the exact
mesh distance (trimesh), not only against its own interpolated field; the CLI finds the scan the
rings record, refuses another one, and says which torso model it used."""
import numpy as np
import pytest
import trimesh

from brace_design import model
from brace_design.anchors.optimise import MODULES, optimise_anchors
from brace_design.anchors.requirements import MODULE_RINGS, Requirements, scan_trunk_distance
from brace_design.cli import main
from brace_design.fitting.rings import FitOptions, fit_scan_file
from brace_design.fitting.truth import coarse
from brace_design.kinematics.interference import leg_torso_clearance
from brace_design.kinematics.taskspace import dense_samples, displaced_pose
from brace_design.scans.synthetic import make_torso


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    d = tmp_path_factory.mktemp("scan_torso")
    f = d / "girl.ply"
    p = coarse(arms=False, lateral_shift=-0.008, n_around=96)
    make_torso(p).save(f, units="mm")
    # armless: say the axes, and the levels (the landmark detector needs the arms to find the
    # axilla): the synthetic landmarks, above the mesh's lowest point (its trunk starts at 0.48 S)
    z0 = 0.48 * p.stature
    heights = {"pelvic": p.level("iliac_crest") - z0, "mid": p.level("xiphoid") - z0,
               "upper": p.level("axilla") - 0.025 - z0}
    rings, rep = fit_scan_file(f, FitOptions(units="mm", up="+z", front="+y", heights=heights))
    (d / "rings.json").write_text(model.to_json(rings))
    return d, f, rings, rep.scan


@pytest.mark.slow  # exact-mesh distance over every verified pose
def test_design_keeps_its_torso_margin_against_the_exact_mesh(fitted):
    d, f, rings, scan = fitted
    field = scan_trunk_distance(scan, rings)
    req = Requirements(surface_distance=field)
    des = optimise_anchors(rings, "L16-50-150", requirements=req, seed=0, budget=0.1,
                           suggest_actuators=False)
    assert des.provenance["requirements"]["torso_model"]["kind"] == "scan signed-distance field"
    mesh = trimesh.Trimesh(scan.vertices, scan.faces, process=False)

    def exact(p):
        return -trimesh.proximity.signed_distance(mesh, np.asarray(p).reshape(-1, 3))

    for m in MODULES:
        s = des.metrics[f"{m}.scale"]
        task = des.task(m)
        c = np.asarray(task.centre)
        q = c + (dense_samples(task, seed=5)[::8] - c) * s     # a fresh sample set, subsampled
        T_lo = rings[MODULE_RINGS[m][0]].T_PR
        g = des.module(m)
        clear = leg_torso_clearance(g, displaced_pose(g.T_home, q), T_lo, exact).min()
        # the field is within ~0.2 mm of the exact distance; leg points are sampled (9 per leg
        # here, 7 in the search), so allow 0.5 mm below the 5 mm margin
        assert clear > req.torso_margin - 5e-4, (m, clear)


@pytest.mark.slow  # two optimise runs through the CLI (~70 s on the loaded 2-core machine)
def test_cli_uses_the_recorded_scan_and_refuses_another(fitted, tmp_path, capsys):
    d, f, rings, scan = fitted
    out = tmp_path / "auto"
    assert main(["optimise", str(d / "rings.json"), "--out", str(out), "--budget", "0.03",
                 "--fixed-rings", "--accept-partial", "--no-suggest"]) == 0
    said = capsys.readouterr().out
    assert "leg-torso clearance: scan girl.ply" in said
    des = model.from_json((out / "design.json").read_text(), expect=model.BraceDesign)
    assert des.provenance["requirements"]["torso_model"]["sha256"] == rings.source["sha256"]
    other = tmp_path / "other.ply"
    make_torso(coarse(lateral_shift=0.02, n_around=96)).save(other, units="mm")
    bad = tmp_path / "bad"
    assert main(["optimise", str(d / "rings.json"), "--out", str(bad), "--scan", str(other),
                 "--budget", "0.03", "--fixed-rings", "--accept-partial", "--no-suggest",
                 "-q"]) == 2
    assert "not the scan the rings were fitted to" in capsys.readouterr().err
    assert not bad.exists()
    sur = tmp_path / "sur"
    assert main(["optimise", str(d / "rings.json"), "--out", str(sur), "--no-scan",
                 "--budget", "0.03", "--fixed-rings", "--accept-partial", "--no-suggest"]) == 0
    assert "ring surrogate (--no-scan)" in capsys.readouterr().out
