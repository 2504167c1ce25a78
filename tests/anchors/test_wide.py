"""The wider search on a planted problem: the actuator is chosen inside the search, the mount
choice and the fixes are recorded, every fix listed was evaluated."""

import dataclasses
import json

import pytest

from brace_design.actuators import catalogue
from brace_design.anchors.optimise import optimise_anchors
from brace_design.anchors.requirements import Requirements
from brace_design.anchors.wide import WideOptions, _diverse_top, combo_rank, families, optimise_brace
from brace_design.errors import DesignError
from brace_design.prescription import Mode, ModulePrescription, Prescription

from .planted import THIN_TRUNK, circle_rings

# band check off: these test the search's choices (bands have their own tests); the thin trunk
# as a ring surrogate, so the search and its screen run the compiled kernel on that very trunk
REQ = Requirements(keepouts=(), surface_distance=THIN_TRUNK, band_margin=None)
SMALL = ModulePrescription((Mode("flexion", 3.0), Mode("axial_rotation", 3.0)))
PRESC = Prescription("small", SMALL, SMALL)


@pytest.fixture(scope="module")
def long_lower():
    # the lower rings are 300 mm apart: no L16-50 (150-200 mm) or seed000-210 (134-184 mm) leg
    # spans them, the 100 mm and 140 mm stroke families can
    acts = tuple(a for a in catalogue().values() if a.name in ("L16-50-150", "L16-100-150", "seed000-210"))
    return optimise_brace(circle_rings(0.30, spacing_upper=0.17), prescription=PRESC, requirements=REQ,
                          options=WideOptions(actuators=acts, top_k=1), budget=0.1, seed=0)


def test_actuator_chosen_by_the_search(long_lower):
    w = long_lower.provenance["wide"]
    assert long_lower.lower.actuator.name == "L16-100-150"
    # the screen never scored a family that cannot span the lower rings
    assert {s["family"] for s in w["screening"] if s["module"] == "lower"} == {"L16-100-150"}
    assert w["chosen"]["actuators"][0] == "L16-100-150"
    assert w["mounts_reason"]


def test_result_consistent(long_lower):
    d = long_lower
    met = all(d.metrics[f"{m}.scale"] >= 1.0 for m in ("lower", "upper"))
    assert d.metrics["prescription.met"] == float(met)
    assert len(d.mounts) == (18 if d.provenance["wide"]["chosen"]["mounts"] == "shared" else 24)
    # every fix listed was evaluated (searched or verified), none guessed
    for f in d.provenance["wide"]["fixes"]:
        assert f["evaluated"] and "met" in f
    assert "lower" in d.provenance["wide"]["reach_lines"]


def test_entry_point_delegates_and_rejects_mixed_arguments():
    with pytest.raises(DesignError, match="chooses the actuators"):
        optimise_anchors(circle_rings(0.17), "L16-50-150", wide=WideOptions())
    with pytest.raises(DesignError, match="mounts"):
        WideOptions(mounts="some").check()


def test_weaker_module_decides_the_ranking():
    """Both modules must reach the prescription: a combination whose weaker module screens
    better ranks first, however easy the other module is (the screened values of a
    10-year-old's scan: lower 1.02 / upper -0.27 against lower 0.47 / upper -0.22)."""
    easy_lower = (combo_rank(1.02, -0.27), 0, 2, 1, 0, 3)
    better_upper = (combo_rank(0.47, -0.22), 0, 0, 1, 3, 3)
    combos = sorted([easy_lower, better_upper], key=lambda c: c[0], reverse=True)
    assert combos[0] is better_upper
    assert _diverse_top(combos, 1) == [better_upper]
    # equal weaker modules: the sum breaks the tie
    assert combo_rank(0.9, 0.2) > combo_rank(0.3, 0.2)


def test_families_group_gears():
    fams = families(catalogue().values())
    names = {rep.name for rep, _ in fams}
    assert "L16-50-150" in names and len(fams) == 4   # 3 L16 strokes + seed000-210


def test_typed_adapter_and_checks_read_the_wide_record(long_lower):
    """The checks see the wide search only through Provenance: the chosen mounts and their
    reason, the mount-rule verdict, every evaluated fix, the prescription's own words."""
    from brace_design.results import Provenance
    from brace_design.stages.checks import prescription_checks

    w = long_lower.provenance["wide"]
    p = Provenance.from_design(long_lower)
    assert p.wide and p.mounts == w["chosen"]["mounts"] and p.mounts_reason == w["mounts_reason"]
    assert p.mount_rules == w["chosen"]["mount_rules"]
    assert [f.what for f in p.fixes] == [f["what"] for f in w["fixes"]]
    assert p.required("lower") == PRESC.describe("lower") and p.reach("upper") == tuple(w["reach_lines"]["upper"])
    assert p.ring_moves_mm == {}          # no scan: the rings stay where they were fitted
    assert Provenance.from_dict(p.to_dict()) == p
    checks = {c.name: c for c in prescription_checks(p)}
    assert checks["prescription"].passed == (long_lower.metrics["prescription.met"] == 1.0)
    assert checks["mount rules"].passed == (w["chosen"]["mount_rules"] == "ok")


def test_stage_options_build_the_wide_options(tmp_path):
    """--actuator fixes the search's actuator; --actuators-file adds to the catalogue; windows
    in mm become m; --separate-mounts is --mounts separate."""
    from brace_design.stages.options import OptimiseOptions

    f = tmp_path / "acts.json"
    spec = dataclasses.asdict(catalogue()["L16-50-150"])
    spec.pop("name")
    f.write_text(json.dumps({"mine": spec}))
    w = OptimiseOptions(actuators_file=f, windows_mm={"mid": "300:340"}).wide()
    assert [a.name for a in w.actuators][-1] == "mine" and len(w.actuators) == len(catalogue()) + 1
    assert w.windows == {"mid": pytest.approx((0.300, 0.340))} and w.mounts == "auto"
    w = OptimiseOptions(actuator="L16-100-150", separate_mounts=True).wide()
    assert {a.name for a in w.actuators} == {"L16-100-150"} and w.mounts == "separate"
    assert OptimiseOptions().wide().actuators is None     # the catalogue


@pytest.mark.parametrize("module", ["lower", "upper"])
def test_screen_layouts_are_the_symmetric_designs_joints(module):
    """The screen's layouts (``grid_layouts``, built from ``baseline.symmetric_anchors`` without
    a design) are exactly the joints of the symmetric designs they stand for."""
    import numpy as np

    from brace_design.anchors.baseline import symmetric_design
    from brace_design.anchors.requirements import MODULE_RINGS, MountLimits
    from brace_design.anchors.wide import grid_layouts
    rings, lim = circle_rings(0.17), MountLimits()
    A, B = grid_layouts(rings, module, lim)
    lo, up = (rings[lvl] for lvl in MODULE_RINGS[module])
    k = 0
    for dlo in (lo.band_width / 2, 0.0, -(lo.band_width / 2 + lim.dz_reach)):
        for dup in (-up.band_width / 2, 0.0, up.band_width / 2 + lim.dz_reach):
            for sep in np.deg2rad(np.arange(12.0, 49.0, 12.0)):
                kw = ({"dz_pelvic": dlo, "dz_mid_lower": dup} if module == "lower" else
                      {"dz_mid_upper": dlo, "dz_upper": dup, "dz_mid_lower": dlo - lim.joint_gap})
                g = symmetric_design(rings, separation=float(sep), standoff=0.012, **kw).module(module)
                assert np.array_equal(A[k], g.p_base) and np.array_equal(B[k], g.p_platform)
                k += 1
    assert k == len(A)
