"""The report's account of the wider search, from a design the wider search wrote on the
example torso (``data/wide_design.json``: screening table and search history trimmed): ring moves
in words, actuators, mounts and why, reach per mode and axis against the prescription, the
evaluated fixes, and the verdict's "to fix" taken from those fixes only."""
import dataclasses
import re
from pathlib import Path

import pytest

from brace_design.io import read_model
from brace_design.model import BraceDesign
from brace_design.report import build_report
from brace_design.report.search import mounts_words, search_section
from brace_design.report.verdict import verdict
from brace_design.report.words import best_fix, plain
from brace_design.results import Provenance

DATA = Path(__file__).parent / "data" / "wide_design.json"
PRINTABLE = {"name": "printable parts", "passed": True, "detail": "24 parts"}


@pytest.fixture(scope="module")
def design():
    return read_model(DATA, BraceDesign)


@pytest.fixture(scope="module")
def wide(design):
    return design.provenance["wide"]


def _with_fixes(design, fixes):
    prov = dict(design.provenance, wide=dict(design.provenance["wide"], fixes=fixes))
    return dataclasses.replace(design, provenance=prov)


def test_typed_reader_matches_the_record(design, wide):
    p = Provenance.from_design(design)
    assert [h.level for h in p.ring_heights] == ["pelvic", "mid", "upper"]
    for h in p.ring_heights:
        assert h.move_mm == pytest.approx(wide["chosen_heights_mm"][h.level]
                                          - wide["candidates"]["fitted_heights_mm"][h.level])
        assert (h.window_lo_mm, h.window_hi_mm) == tuple(wide["candidates"]["windows_mm"][h.level][:2])
    assert len(p.searched) == len(wide["searched"]) and sum(s.chosen for s in p.searched) == 1
    chosen = next(s for s in p.searched if s.chosen)
    assert (chosen.actuator_lower, chosen.actuator_upper) == tuple(wide["chosen"]["actuators"])
    assert [f.kind for f in p.fixes] == [f["kind"] for f in wide["fixes"]]
    assert Provenance.from_dict(p.to_dict()) == p


def test_section_says_what_moved_was_chosen_and_why(design, wide):
    h = search_section(design)
    fitted = wide["candidates"]["fitted_heights_mm"]["pelvic"]
    drop = round(fitted - wide["chosen_heights_mm"]["pelvic"])
    assert f"pelvic ring {drop} mm lower than fitted, between greater trochanter and iliac crest" in h
    for m in ("lower", "upper"):
        assert design.module(m).actuator.name in h
    # mounts: the twin design that differs only in the mounts gives the reason, in %
    sh = next(s for s in wide["searched"] if s["mounts"] == "shared" and s["rings"] == wide["chosen"]["rings"]
              and s["actuators"] == wide["chosen"]["actuators"])
    words = mounts_words(Provenance.from_design(design))
    assert words.startswith(f"{wide['chosen']['mounts'].capitalize()} middle mounts")
    assert (f"upper module reaches {100 * wide['chosen']['scale'][1]:.0f} % with them against "
            f"{100 * sh['scale'][1]:.0f} % with shared mounts") in words
    assert "+-" not in h and "{" not in h


def test_reach_table_against_the_prescription(design):
    h = search_section(design)
    table = h.split("<table id=reach-modes>")[1].split("</table>")[0]
    m = design.metrics
    amp = design.provenance["prescription"]["upper"]["modes"]["lateral_shift"]
    plus, minus = m["upper.reach.lateral_shift.plus"], m["upper.reach.lateral_shift.minus"]
    # the two directions differ: each shown in mm from its own fraction, % the smaller one
    row = next(r for r in table.split("<tr>") if r.startswith("<td class=l>lateral shift"))
    assert f"+{amp * plus:.0f} / −{amp * minus:.0f} mm" in row
    assert f"{100 * min(plus, minus):.0f} %" in row and f"±{amp:g} mm" in row
    assert table.count("class=fail") == sum(m[f"upper.reach.{k}"] < 1 for k in
                                             design.provenance["prescription"]["upper"]["modes"]) + 1
    axes = h.split("<table id=reach-axes>")[1].split("</table>")[0]
    assert f"{100 * m['upper.reach_axis.rz']:.0f} %" in axes


def test_fixes_listed_met_first_in_plain_words(design, wide):
    h = search_section(design)
    t = h.split("<table id=fixes>")[1].split("</table>")[0]
    rows = t.split("<tr>")[2:]
    assert len(rows) == len(wide["fixes"])
    met = [">yes<" in r for r in rows]
    assert met == sorted(met, reverse=True)                       # met ones first
    assert "L16 with 50 mm stroke (L16-50-150) on both modules" in t
    assert re.search(r"pelvic ring \d+ mm lower, mid ring \d+ mm lower", t)


def test_plain_words():
    assert plain("pelvic ring -133 mm, mid ring as fitted, upper ring +12 mm, actuators L16-50-150 / "
                 "L16-100-150, separate mounts") == (
        "pelvic ring 133 mm lower, upper ring 12 mm higher than fitted, mid ring as fitted; L16 with "
        "50 mm stroke (L16-50-150) on the lower module, L16 with 100 mm stroke (L16-100-150) on the "
        "upper; separate middle mounts (24 parts)")
    assert plain("upper module: lower heave to 5 mm") == "upper module: lower heave to 5 mm"


def test_verdict_fix_comes_from_the_evaluated_fixes(design, wide):
    task = {"name": "upper module task space", "passed": False,
            "detail": "upper module reaches 32% of the required task space"}
    v = verdict([PRINTABLE, task], (), design)
    f = best_fix(Provenance.from_design(design), "upper")
    assert f is not None and f.met
    assert "to fix: for the upper module, " + f.what.split(": ", 1)[1].replace("+-", "±") in v.sentence
    # the smallest change that met it wins over 'every amplitude'
    small = {"kind": "lower amplitudes", "module": "upper", "what": "upper module: lower heave to 5 mm",
             "met": True, "scale": 1.0, "evaluated": "dense set"}
    v2 = verdict([PRINTABLE, task], (), _with_fixes(design, wide["fixes"] + [small]))
    assert "to fix: for the upper module, lower heave to 5 mm" in v2.sentence
    # none met: no guess - says so, with the closest searched design
    none_met = [dict(f, met=False) for f in wide["fixes"]]
    v3 = verdict([PRINTABLE, task], (), _with_fixes(design, none_met))
    assert f"none of the {len(none_met)} changes evaluated meets it" in v3.sentence
    assert "closest other design" in " ".join(v3.fixes)


def test_report_shows_the_section_in_section_2(design, tmp_path):
    (tmp_path / "2_design").mkdir()
    doc = {"brace_design_version": "t", "scan": {"path": "t.ply", "sha256": "ab" * 32},
           "options": {"seed": 0}, "stages": [{"name": "optimise", "folder": "2_design", "ok": True,
                                               "seconds": 1.0, "error": ""}],
           "checks": [PRINTABLE, {"name": "prescription", "passed": False,
                                  "detail": "the prescription is not met"}]}
    h = build_report(tmp_path, doc, design=design, torso=False).html
    sec2 = h.split("<h2>2. ")[1]
    assert sec2.index("id=search") < sec2.index("Design figures")
    # the prescription check is not a reach problem alone here: its fix is an evaluated one
    assert "which was evaluated to meet it" in h.split("id=verdict>")[1].split("</div>")[0]
