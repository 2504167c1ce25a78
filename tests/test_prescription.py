"""Prescription: modes -> task space, round trips, presets, bad input."""

import json

import numpy as np
import pytest

from brace_design.errors import BraceDesignError
from brace_design.kinematics.taskspace import hull_vertices, mode_task_space, sample_task_space
from brace_design.model import DEFAULT_TASK_SEMI_AXES, TaskSpace
from brace_design.prescription import (PRESETS, Mode, ModulePrescription, Prescription,
                                       PrescriptionError, default_prescription, load_prescription)


def test_default_contains_todays_single_axis_extremes():
    # the default (modes blended: their convex hull) has today's single-axis extremes as its
    # vertices, both signs, and nothing beyond them along any axis
    for m in ("lower", "upper"):
        t = default_prescription().task(m)
        assert t.kind == "hull"
        np.testing.assert_allclose(t.semi_axes, DEFAULT_TASK_SEMI_AXES, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(t.centre, np.zeros(6))
        V = hull_vertices(t.poses)
        want = np.concatenate([np.diag(DEFAULT_TASK_SEMI_AXES), -np.diag(DEFAULT_TASK_SEMI_AXES)])
        assert sorted(map(tuple, np.round(V, 12))) == sorted(map(tuple, np.round(want, 12)))


def test_ellipsoid_preset_is_todays_task_space():
    for m in ("lower", "upper"):
        t = load_prescription("ellipsoid").task(m)
        assert t.kind == "ellipsoid"
        np.testing.assert_allclose(t.semi_axes, TaskSpace().semi_axes, rtol=0, atol=1e-15)


def test_blends_lie_inside_the_ellipsoid_and_hold_every_mode():
    # independent check of the hull's samples: each is sum w_m e_m with sum |w_m| <= 1 over the
    # single-axis extremes (L1 norm in semi-axis units), so inside the ellipsoid (L2 <= L1)
    t = default_prescription().task("upper")
    s = np.asarray(t.semi_axes)
    q = sample_task_space(t, n_boundary=256, n_interior=128, seed=3)
    l1 = np.abs(q / s).sum(1)
    assert l1.max() <= 1 + 1e-12 and np.sum(l1 > 1 - 1e-12) >= 256   # boundary samples on it
    assert np.sqrt(((q / s) ** 2).sum(1)).max() <= 1 + 1e-12
    # the three-point mode (6 mm with 4 deg) is inside: 6/20 + 4/10 = 0.7
    e = Mode("three_point", (6.0, 4.0)).extreme
    assert np.abs(e / np.where(s > 0, s, 1)).sum() == pytest.approx(0.7)


def test_schema_1_files_meant_the_ellipsoid():
    d = default_prescription().to_dict()
    d.pop("combine")
    d["schema_version"] = 1
    assert Prescription.from_dict(d).combine == "ellipsoid"
    with pytest.raises(PrescriptionError, match="combine"):
        Prescription.from_dict(dict(d, combine="blends"))


def test_every_mode_extreme_lies_in_the_task_space():
    # a combined mode larger than the single axes grows them; every mode extreme (both signs)
    # must then be inside the ellipsoid, and the grown mode exactly on its boundary
    mp = ModulePrescription((Mode("ap_shift", 5.0), Mode("axial_rotation", 3.0),
                             Mode("three_point", (8.0, 6.0)), Mode("flexion", 2.0)),
                            correction=(0, 4.0, 0, 0, 0, 2.0))
    t = mp.task("ellipsoid")
    c, s = np.asarray(t.centre), np.asarray(t.semi_axes)
    np.testing.assert_allclose(c, [0, 0.004, 0, 0, 0, np.deg2rad(2.0)])
    for md in mp.modes:
        e = md.extreme
        on = s > 0
        r = np.sum((e[on] / s[on]) ** 2)
        assert r <= 1 + 1e-12
        assert np.all(e[~on] == 0)
    e = mp.modes[2].extreme
    assert np.sum((e[[1, 5]] / s[[1, 5]]) ** 2) == pytest.approx(1.0)
    # independent check: the ellipsoid's boundary samples never exceed the semi-axes
    q = sample_task_space(t, n_boundary=64, n_interior=0) - c
    assert np.all(np.abs(q) <= s + 1e-12)


def test_combined_mode_alone_lies_on_the_boundary():
    # no single-axis mode: the axes start at the mode's amplitudes, where the mode's extreme
    # is at radius sqrt(2), so both grow by sqrt(2) and the extreme is exactly on the boundary
    e = np.array([0, 0.006, 0, 0, 0, np.deg2rad(4)])
    t = mode_task_space(e[None])
    np.testing.assert_allclose(t.semi_axes, np.sqrt(2) * e)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_round_trips(name, tmp_path):
    p = PRESETS[name]
    d = p.to_dict()
    q = Prescription.from_dict(json.loads(json.dumps(d)))
    assert q.to_dict() == d
    f = tmp_path / "p.toml"
    f.write_text(p.to_toml())
    r = load_prescription(f)
    assert r.to_dict() == d
    f2 = tmp_path / "p.json"
    f2.write_text(p.to_json())
    assert load_prescription(f2).to_dict() == d
    for m in ("lower", "upper"):
        np.testing.assert_allclose(r.task(m).semi_axes, p.task(m).semi_axes)


def test_presets_by_name_and_describe():
    assert load_prescription("three-point").name == "three-point"
    assert load_prescription(None).name == "default"
    line = default_prescription().describe("lower")
    assert "lateral shift +-20 mm" in line and "axial rotation +-10 deg" in line


def test_amplitude_factor():
    p = default_prescription().with_amplitude_factor("upper", "axial_rotation", 0.5)
    assert p.task("upper").semi_axes[5] == pytest.approx(np.deg2rad(5.0))
    assert p.task("lower").semi_axes[5] == pytest.approx(np.deg2rad(10.0))


@pytest.mark.parametrize("build, words", [
    (lambda: Mode("twist", 3.0), "unknown motion mode 'twist'"),
    (lambda: Mode("flexion", -2.0), "must be >= 0"),
    (lambda: Mode("lateral_shift", 75.0), "more than the 60 mm"),
    (lambda: Mode("axial_rotation", 45.0), "more than the 30 deg"),
    (lambda: Mode("three_point", 5.0), "takes 2 amplitude(s)"),
    (lambda: ModulePrescription((Mode("flexion", 0.0),)).task(), "no motion"),
    (lambda: Prescription.from_dict({"schema_version": 9, "lower": {}, "upper": {}}), "schema_version 9"),
    (lambda: Prescription.from_dict({"lower": {"modes": {"flexion": 3}}}), "no [upper] table"),
    (lambda: Prescription.from_dict({"lower": {"modes": {}, "correction": {"w": 1}},
                                     "upper": {"modes": {}}}), "unknown axis 'w'"),
    (lambda: load_prescription("nonsense"), "neither a preset"),
    (lambda: Prescription(combine="together"), "combine = 'together'"),
])
def test_bad_prescriptions_one_line_errors(build, words):
    with pytest.raises(PrescriptionError) as e:
        build()
    assert isinstance(e.value, BraceDesignError)
    msg = str(e.value)
    assert words in msg and "\n" not in msg


def test_bad_file(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[lower.modes\nflexion = 3")
    with pytest.raises(PrescriptionError, match="cannot read it"):
        load_prescription(f)
    with pytest.raises(PrescriptionError, match="not found"):
        load_prescription(tmp_path / "missing.json")


def test_task_space_is_the_models():
    assert isinstance(default_prescription().task("lower"), TaskSpace)
