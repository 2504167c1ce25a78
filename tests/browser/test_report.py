"""The report in headless Chromium at 800 px: the verdict is on the first screen, every image
loads (they are embedded: the page works offline), nothing scrolls sideways, and it prints."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from brace_design.anchors.baseline import symmetric_design
from brace_design.examples import girl_158_rings
from brace_design.io import read_model
from brace_design.model import BraceDesign, to_json
from brace_design.report import build_report
from brace_design.report.plots import line_plot


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A small run folder: a design, one stage picture and a run.json whose upper module misses
    its task space with a catalogue actuator that would reach it."""
    out = tmp_path_factory.mktemp("run")
    design = symmetric_design(girl_158_rings())
    (out / "2_design").mkdir()
    (out / "2_design" / "design.json").write_text(to_json(design))
    (out / "1_rings").mkdir()
    z = np.linspace(0, 0.3, 20)
    (out / "1_rings" / "profile.png").write_bytes(line_plot(z, {"width": 0.25 + 0 * z}, title="profile"))
    doc = {"brace_design_version": "test", "scan": {"path": "scans/torso.ply", "sha256": "ab" * 32},
           "options": {"seed": 0}, "patient_id": "P-0042", "ok": False,
           "stages": [{"name": "fit", "folder": "1_rings", "ok": True, "seconds": 1.0, "error": ""}],
           "checks": [{"name": "printable parts", "passed": True, "detail": "24 parts"},
                      {"name": "upper module task space", "passed": False,
                       "detail": "upper module reaches 18% of the required task space; catalogue "
                                 "actuators that reach 100%: seed000-210"}]}
    (out / "run.json").write_text(json.dumps(doc))
    # without the torso views (matplotlib, ~10 s; tests/report draws them): the page's pictures
    # are then the profile alone - enough to see every embedded image load
    (out / "report.html").write_text(build_report(out, doc, torso=False).html)
    return out


def test_report_in_chromium(browser, run_dir, pixels):
    out = run_dir
    page = browser.new_page(viewport={"width": 800, "height": 1000})
    page.goto((out / "report.html").as_uri())
    v = page.locator("#verdict")
    text = v.inner_text()
    assert text.startswith("Printable, but the upper module reaches only 18 %")
    assert "the seed brace's Actuonix 210:1 actuator (seed000-210)" in text
    box = v.bounding_box()
    assert box["y"] + box["height"] < 1000                        # first screen
    assert "P-0042" in page.locator("table.meta").inner_text()
    n, loaded = page.evaluate("() => [document.images.length, Array.from(document.images)"
                              ".filter(i => i.complete && i.naturalWidth > 0).length]")
    assert n >= 1 and loaded == n
    assert all(s.startswith("data:image/png;base64,") for s in
               page.evaluate("() => Array.from(document.images).map(i => i.src)"))
    assert page.evaluate("() => document.documentElement.scrollWidth") <= 800
    shot = pixels.rgb(page.screenshot())
    assert pixels.non_background_fraction(shot) > 0.05
    pdf = page.pdf(format="A4")
    assert pdf.startswith(b"%PDF")
    page.close()


def test_search_section_readable_at_800px(browser, run_dir):
    """The wider search's section (a design the search wrote on the example torso): present,
    every table inside the 800 px page, text at least 12 px, no sideways scroll."""
    design = read_model(Path(__file__).parents[1] / "report" / "data" / "wide_design.json", BraceDesign)
    doc = json.loads((run_dir / "run.json").read_text())
    page_file = run_dir / "report_wide.html"
    page_file.write_text(build_report(run_dir, doc, design=design, torso=False).html)
    page = browser.new_page(viewport={"width": 800, "height": 1000})
    page.goto(page_file.as_uri())
    sec = page.locator("#search")
    assert sec.is_visible()
    assert "pelvic ring 133 mm lower than fitted, between greater trochanter and iliac crest" in sec.inner_text()
    for tid in ("ring-moves", "actuators", "reach-modes", "reach-axes", "searched", "fixes"):
        box = page.locator(f"#{tid}").bounding_box()
        assert box is not None and box["x"] >= 0 and box["x"] + box["width"] <= 800, tid
    smallest = page.evaluate("() => Math.min(...Array.from(document.querySelectorAll('#search td, "
                             "#search th, #search p, #search li')).map(e => parseFloat("
                             "getComputedStyle(e).fontSize)))")
    assert smallest >= 12
    assert page.evaluate("() => document.documentElement.scrollWidth") <= 800
    page.close()
