"""The trunk signed-distance field against trimesh's exact mesh signed distance, and the re-read of
the scan a ring set was fitted to."""
import numpy as np
import pytest
import trimesh

from brace_design.errors import ScanError
from brace_design.fitting.rings import fit_scan_file
from brace_design.fitting.truth import coarse
from brace_design.scans.distance import scan_in_patient_frame, trunk_distance_field
from brace_design.scans.scan import Scan
from brace_design.scans.synthetic import make_torso


@pytest.fixture(scope="module")
def armless(tmp_path_factory):
    """A synthetic trunk without arms (so the whole mesh is the trunk the field describes), its
    scan in a z-up frame (m) and the field between 40 % and 75 % of its height."""
    t = make_torso(coarse(arms=False, lateral_shift=-0.01, axial_rotation=np.deg2rad(6.0),
                          n_around=96))
    V = np.asarray(t.mesh.vertices) - [0.0, 0.0, t.mesh.vertices[:, 2].min()]
    scan = Scan(V, np.asarray(t.mesh.faces), np.eye(4), {"file": "synthetic", "sha256": "-"})
    h = V[:, 2].max()
    field = trunk_distance_field(scan, 0.25 * h, 0.75 * h)
    return t, scan, field


def _exact(scan, q):
    m = trimesh.Trimesh(scan.vertices, scan.faces, process=False)
    return -trimesh.proximity.signed_distance(m, q)  # trimesh: positive inside


def test_field_matches_exact_mesh_distance_near_the_surface(armless):
    t, scan, field = armless
    m = trimesh.Trimesh(scan.vertices, scan.faces, process=False)
    rng = np.random.default_rng(3)
    p, fi = trimesh.sample.sample_surface(m, 6000, seed=4)
    zl, zh = field.origin[2] + 0.01, field.upper[2] - 0.01
    keep = (p[:, 2] > zl) & (p[:, 2] < zh)
    p, n = p[keep][:1500], m.face_normals[fi[keep]][:1500]
    off = rng.uniform(-0.008, 0.04, len(p))  # 8 mm inside to 40 mm outside
    q = p + n * off[:, None]
    err = field(q) - _exact(scan, q)
    # the mesh between slices and samples is curved; the stated bound is ~0.1 mm at 5 mm
    near = np.abs(off) > 0.003
    assert np.median(np.abs(err)) < 1e-4   # measured 0.02 mm
    assert np.abs(err[near]).max() < 4e-4   # measured 0.13 mm
    assert np.abs(err).max() < 6e-4        # measured 0.22 mm


def test_sign_and_far_points(armless):
    t, scan, field = armless
    c = scan.vertices.mean(0)
    zc = 0.5 * (field.origin[2] + field.upper[2])
    assert field(np.array([c[0], c[1], zc])) < -0.04          # deep inside: negative
    far = np.array([c[0] + 0.6, c[1], zc])                     # outside the grid box
    assert field(far) > 0.4                                    # a lower bound, still far
    # shapes: (..., 3) -> (...)
    assert field(np.zeros((2, 3, 4, 3))).shape == (2, 3, 4)


def test_scan_reread_in_the_rings_patient_frame(tmp_path):
    t = make_torso(coarse(lateral_shift=-0.01, n_around=96))
    f = tmp_path / "scan.ply"
    t.save(f, units="mm")
    rings, rep = fit_scan_file(f)
    again = scan_in_patient_frame(f, rings.source)
    assert np.abs(again.vertices - rep.scan.vertices).max() < 1e-9
    # the mid ring's inner ellipse encloses the trunk section at its height (clearance > 0)
    field = trunk_distance_field(again, -0.02, rings.upper.p_PR[2] + 0.02)
    r = rings.mid
    th = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    ring_pts = np.stack([r.p_PR + r.R_PR @ np.array([r.a * np.cos(a), r.b * np.sin(a), 0.0])
                         for a in th])
    d = field(ring_pts)
    assert d.min() > r.clearance - 1e-3
    # a different file is refused, by name
    g = tmp_path / "other.ply"
    make_torso(coarse(lateral_shift=0.02, n_around=96)).save(g, units="mm")
    with pytest.raises(ScanError, match="not the scan the rings were fitted to"):
        scan_in_patient_frame(g, rings.source)
    with pytest.raises(ScanError, match="not found"):
        scan_in_patient_frame(tmp_path / "missing.ply", rings.source)
