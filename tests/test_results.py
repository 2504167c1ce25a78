"""Typed results: the one adapter from the optimiser's flat metric names, JSON round trips,
checks' pass/fail from their figures, and the scan resolver of ``io``."""
import dataclasses
import json
import math
import os

import numpy as np
import pytest

from brace_design.errors import BraceDesignError
from brace_design.io import resolve_named_scan, sha256_file
from brace_design.results import (Check, DesignMetrics, ModuleMetrics, binding_column, metric_key,
                                  reach_axis_key, reach_key)
from brace_design.stages.checks import design_checks, kit_checks
from brace_design.results import KitSummary, Provenance, RingClearance


def _flat(rng, baseline=True):
    m = {}
    prefixes = ["lower", "upper"] + (["baseline.lower", "baseline.upper"] if baseline else [])
    for p in prefixes:
        for f in dataclasses.fields(ModuleMetrics):
            m[p + "." + f.name] = float(rng.integers(1, 500)) if f.name == "verified_poses" else float(rng.uniform(0.01, 2))
    m["cross.min_leg_leg_margin_m"] = 0.02
    if baseline:
        m["baseline.cross.min_leg_leg_margin_m"] = 0.01
        for mod in ("lower", "upper"):
            m[mod + ".worst_inv_kappa_at_baseline_scale"] = 0.3
            m["baseline." + mod + ".feasible_at_its_scale"] = 1.0
            # the optimiser's ratios, written out independently here
            for k in ("scale", "worst_inv_kappa", "gci", "min_force_capacity_N"):
                m["ratio." + mod + "." + k] = m[mod + "." + k] / m["baseline." + mod + "." + k]
            m["ratio." + mod + ".worst_inv_kappa_at_equal_scale"] = 0.3 / m["baseline." + mod + ".worst_inv_kappa"]
    m["optimise_time_s"] = 12.5
    return m


@pytest.mark.parametrize("baseline", [True, False])
def test_flat_metrics_round_trip_through_the_typed_form(baseline):
    flat = _flat(np.random.default_rng(3), baseline)
    met = DesignMetrics.from_flat(flat)
    assert met.upper.scale == flat["upper.scale"] and met.lower.verified_poses == int(flat["lower.verified_poses"])
    back = met.to_flat()
    want = {k: v for k, v in flat.items() if k != "optimise_time_s"}
    assert set(back) == set(want)
    for k, v in want.items():
        assert back[k] == pytest.approx(v, rel=1e-12), k
    # JSON (strict: no NaN) and back
    again = DesignMetrics.from_dict(json.loads(json.dumps(met.to_dict(), allow_nan=False)))
    assert again == met


def test_missing_or_misspelt_metric_is_one_line_error():
    flat = _flat(np.random.default_rng(0))
    del flat["upper.min_torso_margin_m"]
    with pytest.raises(BraceDesignError, match="upper.min_torso_margin_m.*re-run brace-design optimise"):
        DesignMetrics.from_flat(flat)
    with pytest.raises(AttributeError):
        DesignMetrics.from_flat(_flat(np.random.default_rng(0))).upper.min_torso_margin  # no unit: no field


def test_metric_keys_are_the_flat_names_and_refuse_misspellings():
    """The key builders spell exactly the names the typed form reads and writes (the flat dict
    above is written out by hand), and a misspelt figure, mode, axis or module is a KeyError."""
    flat = _flat(np.random.default_rng(1))
    built = {metric_key(m, f.name, of) for m in ("lower", "upper") for of in ("design", "baseline")
             for f in dataclasses.fields(ModuleMetrics)}
    built |= {metric_key(m, k, "ratio") for m in ("lower", "upper")
              for k in ("scale", "worst_inv_kappa", "gci", "min_force_capacity_N",
                        "worst_inv_kappa_at_equal_scale")}
    built |= {metric_key(m, "worst_inv_kappa_at_baseline_scale") for m in ("lower", "upper")}
    built |= {metric_key(m, "feasible_at_its_scale", "baseline") for m in ("lower", "upper")}
    assert built == set(flat) - {"cross.min_leg_leg_margin_m", "baseline.cross.min_leg_leg_margin_m",
                                 "optimise_time_s"}
    assert reach_key("upper", "axial_rotation", "minus") == "upper.reach.axial_rotation.minus"
    assert reach_axis_key("lower", "rz") == "lower.reach_axis.rz"
    assert binding_column("upper") == "upper.binding"
    for bad in (lambda: metric_key("lower", "scal"), lambda: metric_key("middle", "scale"),
                lambda: metric_key("lower", "scale", "base"), lambda: reach_key("lower", "twist"),
                lambda: reach_key("lower", "flexion", "up"), lambda: reach_axis_key("upper", "w")):
        with pytest.raises(KeyError):
            bad()


def test_non_finite_values_are_null_in_json_and_nan_after():
    mm = ModuleMetrics.from_flat({("lower." + f.name): 1.0 for f in dataclasses.fields(ModuleMetrics)}, "lower")
    mm = dataclasses.replace(mm, min_band_clearance_m=math.inf)
    d = mm.to_dict()
    assert d["min_band_clearance_m"] is None
    json.dumps(d, allow_nan=False)
    assert math.isnan(ModuleMetrics.from_dict(d).min_band_clearance_m)


def test_checks_pass_exactly_when_the_figure_meets_the_limit():
    assert Check.measured("x", 5.0, 5.0, "mm", "").passed
    assert not Check.measured("x", 4.999, 5.0, "mm", "").passed
    assert not Check.measured("x", float("nan"), 5.0, "mm", "").passed
    assert Check.measured("x", 2.0, 3.0, "mm", "", sense="max").passed
    rc = design_checks(rings=(RingClearance("mid", 0.0049, 0.005), RingClearance("upper", 0.0047, 0.005)))
    assert rc[0].subject == "upper" and rc[0].value == pytest.approx(4.7) and not rc[0].passed
    rc = design_checks(rings=(RingClearance("mid", 0.00485, 0.005),))
    assert rc[0].passed and rc[0].threshold == pytest.approx(4.8)   # 0.2 mm fitting tolerance


def test_an_incomplete_kit_fails_its_checks():
    full = KitSummary(parts=21, parts_checked=21, min_wall_p1_m=0.0015, min_wall_m=0.0012, parts_on_bed=21,
                      joints_carried=24, joints_required=24, mounts=18, mounts_in_design=18,
                      overlap_pairs_tested=40)
    assert all(c.passed for c in kit_checks(full))
    short = dataclasses.replace(full, joints_carried=16, mounts=12)
    p, c = kit_checks(short)
    assert p.passed and not c.passed and c.value == 16 and c.threshold == 24
    thin = dataclasses.replace(full, min_wall_p1_m=0.001)
    assert not kit_checks(thin)[0].passed
    unmeasured = dataclasses.replace(full, parts_checked=20)
    assert not kit_checks(unmeasured)[0].passed


def test_scan_named_by_a_file_is_found_relative_to_it_then_by_hash(tmp_path, monkeypatch):
    scan = tmp_path / "patient" / "torso.ply"
    scan.parent.mkdir()
    scan.write_bytes(b"ply\n" + os.urandom(256))
    run = tmp_path / "patient" / "run" / "1_rings"
    run.mkdir(parents=True)
    rings = run / "rings.json"
    rings.write_text("{}")
    src = {"file": "../../torso.ply", "sha256": sha256_file(scan)}
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)                 # the working directory must not matter
    got = resolve_named_scan(rings, src)
    assert got.path == scan.absolute()
    # recorded as an absolute path that has moved: found by its sha256 in the run folder
    moved = run.parent / "renamed.ply"
    scan.rename(moved)
    got = resolve_named_scan(rings, {"file": str(tmp_path / "gone" / "torso.ply"), "sha256": src["sha256"]})
    assert got.path == moved.absolute() and "sha256" in got.how
    # a changed file with the recorded name is refused, not used
    (run / "torso.ply").write_bytes(b"ply\nother")
    moved.unlink()
    got = resolve_named_scan(rings, {"file": "torso.ply", "sha256": src["sha256"]})
    assert got.path is None and "has changed" in got.how
    assert resolve_named_scan(rings, {}).path is None


def test_provenance_reads_suggestions_and_torso_model():
    class D:  # the fields Provenance.from_design reads, nothing else
        seed = 4
        provenance = {"objective": "lex", "budget": 0.5, "package": "0.1.0",
                      "requirements": {"torso_margin_m": 0.006, "leg_margin_m": 0.003,
                                       "torso_model": {"kind": "scan", "sha256": "ab" * 32}},
                      "modules": {"upper": {"actuators_reaching_scale_1": [
                          {"name": "L16-100-63", "scale": 1.0}, {"name": "L16-50-35", "scale": 0.4}]}}}
        lower = upper = type("M", (), {"actuator": type("A", (), {"name": "L16-50-150"})})()
    p = Provenance.from_design(D)
    assert p.torso_model == "scan" and p.suggestions("upper") == ("L16-100-63",) and p.suggestions("lower") == ()
    assert Provenance.from_dict(p.to_dict()) == p
