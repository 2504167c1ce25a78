"""The viewer's status panel lists every check of the pose and of the run; capture writes a PNG."""
from brace_design.viewer.scene import BracePose, build_scene, jump_targets, pose_checks, pose_view
from brace_design.viewer.status import capture_png, status_html


def test_panel_lists_every_check_and_says_fail(design):
    home = pose_view(design)
    h = status_html(home, design, run_checks=[{"name": "upper module task space", "passed": False,
                                               "detail": "18%"}])
    for c in pose_checks(home, design):
        assert c["name"] in h
    assert "upper module task space" in h and "1 FAIL" in h and "shared by every open tab" in h
    # a unitless figure keeps its digits (1/kappa 0.029 against 0.02 must not read "0.0")
    k = status_html(home, design, run_checks=[{"name": "lower module conditioning", "passed": True,
                                               "value": 0.02947, "threshold": 0.02, "unit": ""}])
    assert ">0.0295<" in k
    q = jump_targets(design, "upper")["+rz (10 deg)"]
    v = pose_view(design, BracePose.from_displacements(design, None, q))
    n_bad = sum(not c["passed"] for c in pose_checks(v, design))
    assert n_bad >= 1 and f"this pose: {n_bad} check" in status_html(v, design)


def test_capture_without_a_browser_writes_the_snapshot(design, tmp_path):
    scene = build_scene(design)
    p = capture_png(scene, scene.home, None, folder=tmp_path, n=3)
    assert p.parent == tmp_path and p.name.endswith("_03.png")
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    class Broken:                       # a client that cannot render falls back too
        def get_render(self, **kw):
            raise TimeoutError
    assert capture_png(scene, scene.home, Broken(), tmp_path / "x.png").read_bytes()[:4] == b"\x89PNG"
