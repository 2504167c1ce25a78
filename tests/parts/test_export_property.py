"""Property: a whole design ``export_check`` passes is one ``build_parts`` builds (what
``brace-design export`` runs), and the optimised designs that did not export are refused by
``export_check`` with the build's own reason.

The designs are those a search could return (``conftest.random_whole_design``: the symmetric
layout at random phases, pair separations, standoffs and joint heights, shared or separate
middle mounts) on the example rings and two fitted synthetic torsos: unlike random design
vectors (which break ``spacing`` almost always) most pass every rule, so both verdicts are
exercised, including the ring's opening between crowded anterior mounts. Fast: two designs.
``-m slow``: 8 per ring set; it prints the tally (docs/parts.md) and asserts no design that
passed ``export_check`` failed to build beyond the measured residual rate.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from brace_design.errors import BraceDesignError, DesignError
from brace_design.model import BraceDesign, from_json
from brace_design.mount_rules import (MARGIN_COLUMNS, MountRules, check_mounts, design_mount_arrays,
                                      export_check, search_margin)
from brace_design.parts import PartOptions, build_parts
from brace_design.parts.axes import joint_axes, leg_directions_home

DATA = Path(__file__).parent / "data"

#: Two designs ``anchors.wide.optimise_brace`` returned (``benchmarks/feasibility.py``,
#: budget 0.5, default prescription) that ``brace-design export`` refused, and how the build
#: refuses them.
OPTIMISED = {"F 16 y, separate mounts": ("wide_F16_separate.json",
                                          "ring_mid: no room for the opening within 45 deg"),
             "M 11 y scol., shared mounts": ("wide_M11_scol_shared.json",
                                             "mount_mid_01: breaks the mount rule 'joint_clash'")}


def load(name: str) -> BraceDesign:
    return from_json((DATA / name).read_text(), BraceDesign)


@pytest.mark.parametrize("case", sorted(OPTIMISED))
def test_optimised_designs_that_do_not_export_are_refused_with_the_build_s_reason(case):
    file, start = OPTIMISED[case]
    d = load(file)
    with pytest.raises(DesignError) as e:
        build_parts(d)
    assert str(e.value).startswith(start)
    r = export_check(d)
    assert not r.ok
    assert r.reason == str(e.value)


@pytest.mark.slow
@pytest.mark.parametrize("file, part", [("wide_M14_scol_shared.json", "mount_mid_03"),
                                        ("wide_F16_ellipsoid_shared.json", "mount_mid_00")])
def test_a_mount_with_an_edge_below_float_precision_still_exports(file, part):
    """``benchmarks/feasibility.py`` (budget 1): the M 14 y scol. design (default prescription)
    and the F 16 y design (``ellipsoid``) each had a middle mount whose STL kept an edge below
    float precision between two boolean operands' faces, which ``simplify`` keeps at 0.1 um;
    ``build.stl_safe`` drops the operands' ids and collapses it (F 16 y: at 1 um), and the kit
    builds."""
    ps = build_parts(load(file))
    assert part in {p.name for p in ps.parts}


def test_search_margin_with_home_axes_sees_the_shared_mount_clash():
    """The rules the search's box cannot hold, from the legs' home directions as a search
    has them: negative exactly where the parts' task-space-mean axes are (M 11's mid ring)."""
    d = load(OPTIMISED["M 11 y scol., shared mounts"][0])
    ring = d.rings.mid
    home = {m: leg_directions_home(d, m) for m in ("lower", "upper")}
    mounts, theta, stand, dz, _, _ = design_mount_arrays(d, "mid")
    axis = np.array([[home[j.module][0 if j.end == "base" else 1][j.leg] for j in m.joints]
                     for m in mounts])
    got = search_margin(MountRules.for_design(d), ring, theta[None], stand[None], dz[None],
                        axis[None], columns=("joint_clash",))
    parts = check_mounts(MountRules.for_design(d), d, joint_axes(d), raise_on_violation=False)
    want = parts["mid"][:, MARGIN_COLUMNS.index("joint_clash")].min()
    assert want < -3e-3                      # the clash the build refuses (4.1 mm)
    assert got.shape == (1,)
    assert got[0] == pytest.approx(want, abs=0.3e-3)


def tally(ring_sets, whole_design, per_set: int, seed: int) -> dict:
    """{verdict pair: [labels]} over ``per_set`` designs on each ring set: keys
    ("ok", "built"), ("ok", "failed: ..."), ("refused", "built"), ("refused", "failed")."""
    out: dict = {}
    rng = np.random.default_rng(seed)
    for name, rings in ring_sets.items():
        for k in range(per_set):
            d = whole_design(rings, rng)
            fast = export_check(d, PartOptions())
            try:
                build_parts(d, PartOptions())
                built = "built"
            except BraceDesignError as e:
                built = f"failed: {str(e)[:90]}"
            key = ("ok" if fast.ok else "refused", built if fast.ok else built.split(":")[0])
            out.setdefault(key, []).append(f"{name} #{k} ({len(d.mounts)} mounts): "
                                           f"{fast.reason[:90]} / {built}")
    return out


def test_designs_export_check_passes_build(ring_sets, whole_design):
    t = tally({"example": ring_sets["example"]}, whole_design, 2, 11)
    ok = sum(len(v) for k, v in t.items() if k[0] == "ok")
    assert ok >= 1, t                         # the sample exercises the build
    bad = [x for k, v in t.items() if k[0] == "ok" and k[1] != "built" for x in v]
    assert not bad, bad


@pytest.mark.slow
def test_designs_export_check_passes_build_population(ring_sets, whole_design):
    t = tally(ring_sets, whole_design, 8, 200)
    print()
    for k in sorted(t):
        print(f"export_check {k[0]}, build {k[1]}: {len(t[k])}")
        for x in t[k]:
            print("   ", x)
    ok = sum(len(v) for k, v in t.items() if k[0] == "ok")
    bad = [x for k, v in t.items() if k[0] == "ok" and k[1] != "built" for x in v]
    assert ok >= 12
    assert len(bad) <= 0.05 * ok, bad
