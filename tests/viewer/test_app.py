"""Smoke test of the viser adapter on a real server (free port, no browser), read back from the
scene handles; and a clean stop (no threads left behind)."""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from brace_design.kinematics import BraceKinematics
from brace_design.model import MODULE_NAMES, RING_LEVELS
from brace_design.viewer.scene import RED, build_scene

viser = pytest.importorskip("viser")


def _quat_matrix(wxyz):
    from scipy.spatial.transform import Rotation
    w, x, y, z = wxyz
    return Rotation.from_quat([x, y, z, w]).as_matrix()


def _node_T(h):
    T = np.eye(4)
    T[:3, :3] = _quat_matrix(h.wxyz)
    T[:3, 3] = h.position
    return T


def _cylinder_ends(h):
    """Endpoints of a viser cylinder handle: height along its local z, centred on its position."""
    axis = _quat_matrix(h.wxyz) @ np.array([0.0, 0.0, 1.0])
    c = np.asarray(h.position)
    return c - 0.5 * h.height * axis, c + 0.5 * h.height * axis


class _Log:
    """A two-pose stand-in SimLog: home, then the lower module moved."""

    def __init__(self, design, pose):
        from brace_design.viewer.scene import BracePose
        home = BracePose.home(design)
        T_pel = design.rings.pelvic.T_PR
        self.t = np.array([0.0, 0.5, 1.0])
        self.ring_poses = np.stack([np.stack([T_pel, home.T_P_mid, home.T_P_upper]),
                                    np.stack([T_pel, pose.T_P_mid, pose.T_P_upper]),
                                    np.stack([T_pel, pose.T_P_mid, pose.T_P_upper])])
        bk = BraceKinematics.from_design(design)
        self.L_true = bk.leg_lengths(self.ring_poses[:, 1], self.ring_poses[:, 2])
        self.violation = np.zeros(3)


def test_server_builds_the_scene_follows_the_sliders_and_stops_cleanly(design):
    from brace_design.viewer.app import start_server
    from brace_design.viewer.scene import BracePose

    before = set(threading.enumerate())
    pose = BracePose.from_displacements(design, [0.0, 0.0, 0.004, 0.0, 0.0, 0.0])
    server, app = start_server(build_scene(design), host="127.0.0.1", port=0, simlog=_Log(design, pose))
    try:
        assert server.get_port() > 0
        assert len(app.leg_nodes) == 24 and len(app.joint_nodes) == 24
        assert set(app.ring_nodes) == set(RING_LEVELS) and len(app.mesh_nodes) == 3   # bands
        assert [len(app.sliders[m]) for m in MODULE_NAMES] == [6, 6]
        bk = BraceKinematics.from_design(design)

        def check_against_engine():
            rods = [app.leg_nodes[f"/legs/rod_{k:02d}"] for k in range(12)]
            L = np.array([h.height for h in rods])
            T_mid = _node_T(app.ring_nodes["mid"]) @ _node_T(app.frame_nodes["mid"])
            T_up = _node_T(app.ring_nodes["upper"]) @ _node_T(app.frame_nodes["upper"])
            # drawn lengths = engine IK of the drawn ring frames; FK of them = the drawn frames
            np.testing.assert_allclose(L, bk.leg_lengths(T_mid, T_up), atol=1e-6)
            fk = bk.forward(L, L_min=None, L_max=None)
            np.testing.assert_allclose(fk.T_mid, T_mid, atol=1e-5)
            np.testing.assert_allclose(fk.T_upper, T_up, atol=1e-5)
            # each rod ends at its joint markers
            for k, h in enumerate(rods):
                a, b = _cylinder_ends(h)
                np.testing.assert_allclose(a, app.joint_nodes[f"/joints/base_{k:02d}"].position, atol=1e-6)
                np.testing.assert_allclose(b, app.joint_nodes[f"/joints/platform_{k:02d}"].position, atol=1e-6)
            return L, T_mid, T_up

        L0, _, _ = check_against_engine()
        np.testing.assert_allclose(L0, bk.home_lengths(), atol=1e-6)
        # move the lower module 8 mm up and tilt the upper one 4 deg: sliders are mm / deg
        app.sliders["lower"][2].value = 8.0
        app.sliders["upper"][4].value = 4.0
        L1, T_mid, _ = check_against_engine()
        assert T_mid[2, 3] - bk.home_ring_poses()[0][2, 3] == pytest.approx(0.008, abs=1e-9)
        assert "| lo 0 |" in app.readout.content
        assert f"{L1[0] * 1e3:.1f}" in app.readout.content
        # jump to an extreme with the dropdown + button
        app.jump_dropdowns["upper"].value = "+rz (10 deg)"
        app.jump_buttons["upper"].value = True                     # a click
        assert [h.value for h in app.sliders["upper"]] == pytest.approx([0, 0, 0, 0, 0, 10.0])
        assert app.sliders["lower"][2].value == pytest.approx(8.0)  # the other module kept
        check_against_engine()
        # one-click extremes: the rotation button group
        trans, rot = app.jump_groups["lower"]
        rot.value = "-ry"                                          # a click on "-ry"
        assert [h.value for h in app.sliders["lower"]] == pytest.approx([0, 0, 0, 0, -6.0, 0])
        trans.value = "+y"
        assert [h.value for h in app.sliders["lower"]] == pytest.approx([0, 20.0, 0, 0, 0, 0])
        check_against_engine()
        # far out of stroke: legs red in the scene, the readout says so
        app.apply(BracePose.from_displacements(design, [0, 0, 0.05, 0, 0, 0]))     # 50 mm heave
        reds = [k for k in range(12) if tuple(app.leg_nodes[f"/legs/rod_{k:02d}"].color) == RED]
        act = design.lower.actuator
        assert reds and reds == [k for k in range(12) if not act.L_min <= app.view.L[k] <= act.L_max]
        assert "**OUT**" in app.readout.content and "stroke: lower leg" in app.readout.content
        # playback: the time slider shows the log's ring poses
        app.time_slider.value = 0.5
        np.testing.assert_allclose(_node_T(app.ring_nodes["mid"]) @ _node_T(app.frame_nodes["mid"]),
                                   pose.T_P_mid, atol=1e-6)
        app.play.value = True
        app.tick(0.7)
        assert app.time_slider.value == pytest.approx(0.2, abs=1e-9)     # wrapped round
        assert "SimLog t = " in app.readout.content
        app.home_button.value = True
        np.testing.assert_allclose([h.height for k, h in app.leg_nodes.items() if "rod" in k],
                                   bk.home_lengths(), atol=1e-6)
    finally:
        server.stop()
    deadline = time.time() + 10
    while time.time() < deadline:
        left = [t for t in set(threading.enumerate()) - before if t.is_alive()]
        if not left:
            break
        time.sleep(0.1)
    assert not left, f"threads left running after stop(): {[t.name for t in left]}"


def test_point_cloud_scan_and_kit_meshes_become_nodes(design):
    from brace_design.viewer.app import start_server
    from brace_design.viewer.scene import KitMesh, ScanGeometry

    import trimesh
    box = trimesh.creation.box(extents=(0.02, 0.02, 0.02))
    m = next(mt for mt in design.mounts if mt.ring == "mid")
    kit = (KitMesh(m.name, "mount", m.ring, box.vertices + design.rings[m.ring].p_PR, box.faces),)
    scene = build_scene(design, scan=ScanGeometry(np.random.default_rng(0).normal(size=(300, 3)) * 0.1, None),
                        kit=kit)
    server, app = start_server(scene, port=0)
    try:
        assert "/scan" in app.mesh_nodes and f"/brace/{m.ring}/{m.name}" in app.mesh_nodes
        assert app.time_slider is None and app.play is None
        app.tick(0.1)                                   # no SimLog: playback is a no-op
        # the mid-ring mount follows its ring: 10 mm sway of the lower module moves it by 10 mm
        app.sliders["lower"][0].value = 10.0
        moved = np.asarray(app.ring_nodes["mid"].position)
        np.testing.assert_allclose(moved, design.rings.pelvic.R_PR @ [0.010, 0, 0], atol=1e-9)
        np.testing.assert_allclose(app.ring_nodes["pelvic"].position, 0, atol=1e-12)
    finally:
        server.stop()
