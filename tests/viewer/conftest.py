"""Shared fixtures of the viewer tests: an in-stroke baseline design (hand-made rings) and a design
fitted to a rotated, shifted copy of the example scan (so T_scan_patient is not trivial)."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from brace_design.anchors.baseline import symmetric_design
from brace_design.examples import girl_158_rings
from brace_design.kinematics import BraceKinematics
from brace_design.model import ActuatorSpec

REPO = Path(__file__).resolve().parents[2]
EXAMPLE_SCAN = REPO / "scans" / "example_torso.ply"


def in_stroke_actuator(design, margin: float = 0.015, name: str = "test-actuator") -> ActuatorSpec:
    """An actuator whose stroke holds every home length of ``design`` with ``margin`` (m) to spare."""
    L = BraceKinematics.from_design(design).home_lengths()
    act = design.lower.actuator
    closed = L.min() - margin - act.joint_extra
    stroke = (L.max() - L.min()) + 2 * margin
    return dataclasses.replace(act, name=name, closed_length=float(closed), stroke=float(stroke))


@pytest.fixture(scope="session")
def design():
    """Baseline design on the 1.58 m girl's rings, with an actuator that is in stroke at home
    (the L16-50's 150 mm minimum is longer than these home legs)."""
    base = symmetric_design(girl_158_rings())
    return symmetric_design(girl_158_rings(), actuator=in_stroke_actuator(base))


@pytest.fixture(scope="session")
def fitted(tmp_path_factory):
    """(design, scan file, R, t): the example scan rotated so the body's up is the file's -y and
    its front the file's +z, shifted by t (mm), fitted with explicit axes."""
    import trimesh

    from brace_design.fitting.rings import FitOptions, fit_scan_file

    d = tmp_path_factory.mktemp("scan")
    m = trimesh.load(EXAMPLE_SCAN, process=False)
    # proper rotation: body up (+z) -> file -y, body front (+y) -> file +z, right (+x) -> +x
    R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    t = np.array([120.0, -40.0, 300.0])
    V = np.asarray(m.vertices) @ R.T + t
    out = d / "rotated_torso.ply"
    trimesh.Trimesh(V, np.asarray(m.faces), process=False).export(out)
    rings, _ = fit_scan_file(out, FitOptions(units="mm", up="-y", front="+z"))
    base = symmetric_design(rings)
    des = symmetric_design(rings, actuator=in_stroke_actuator(base))
    return des, out, R, t
