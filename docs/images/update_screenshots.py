"""Re-take the screenshots of the docs from a run folder (default ``out/example``, from ``make
demo``) in headless Chromium (Playwright driving the system's Chromium):

    python docs/images/update_screenshots.py [RUN_DIR]

writes report_first_screen.png (800 x 1000), report_torso.png (the report's Figure 1),
report_search.png (what the wider search chose: ring moves, actuators, mounts, reach per mode
against the prescription; 800 px wide), report_fixes.png (the fixes it evaluated),
viewer_browser.png (1400 x 1000, home), viewer_browser_out.png (after the first jump button,
lower module then upper, that drives a leg out of stroke, else the one failing the most checks) and viewer_scene.png (the matplotlib
snapshot) next to this file."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from playwright.sync_api import sync_playwright

from brace_design.commands.view import build_view
from brace_design.report.pdf import find_chromium
from brace_design.viewer.app import start_server
from brace_design.viewer.load import load_run_checks
from brace_design.viewer.scene import BracePose, jump_targets, pose_checks, pose_view
from brace_design.viewer.snapshot import render_png

HERE = Path(__file__).resolve().parent


#: scroll the GUI panel (every scrolling ancestor of the status block) back to its top
_PANEL_TO_TOP = """() => { const e = document.querySelector('[data-role=status]');
  if (!e) return false;
  for (let p = e.parentElement; p; p = p.parentElement)
    if (p.scrollHeight > p.clientHeight + 2) p.scrollTop = 0;
  return true; }"""


def out_of_stroke_jump(design):
    """(module index, button label) of the first axis-extreme jump that drives a leg out of
    stroke, else of the jump that fails the most checks at its pose."""
    best, n_best = None, -1
    for m, name in enumerate(("lower", "upper")):
        for label, q in jump_targets(design, name).items():
            if not label[0] in "+-":
                continue
            qs = (q, None) if m == 0 else (None, q)
            view = pose_view(design, BracePose.from_displacements(design, *qs))
            if "out" in view.leg_state:
                return m, label.split(" ")[0]
            n_bad = sum(not c["passed"] for c in pose_checks(view, design))
            if n_bad > n_best:
                best, n_best = (m, label.split(" ")[0]), n_bad
    return best


def settle(page, seconds=8.0):
    """Let the WebGL canvas draw, and close viser's 'software WebGL' notice if it is shown."""
    time.sleep(seconds)
    close = page.locator(".mantine-Notification-closeButton")
    if close.count():
        close.first.click()
        time.sleep(1.0)


def main(run: Path) -> None:
    b = build_view(run)
    (HERE / "viewer_scene.png").write_bytes(render_png(b.scene))
    server, app = start_server(b.scene, port=0, simlog=b.log, notes=b.notes)
    app.set_run_checks(load_run_checks(b.inputs.design_path)[0])
    try:
        with sync_playwright() as p:
            br = p.chromium.launch(executable_path=find_chromium(), args=["--no-sandbox",
                                                                          "--enable-unsafe-swiftshader"])
            page = br.new_page(viewport={"width": 800, "height": 1000})
            page.set_default_timeout(180_000)
            page.goto((run / "report.html").resolve().as_uri())
            page.screenshot(path=str(HERE / "report_first_screen.png"))
            page.locator("figure").first.screenshot(path=str(HERE / "report_torso.png"))
            if page.locator("#search").count():
                # page coordinates (the element screenshot above scrolled the page)
                top, bottom = page.evaluate(
                    "() => [document.querySelector('#search').getBoundingClientRect().top,"
                    " document.querySelector('#reach-modes').getBoundingClientRect().bottom]"
                    ".map(v => v + window.scrollY)")
                page.screenshot(path=str(HERE / "report_search.png"), full_page=True,
                                clip={"x": 0, "y": top - 64, "width": 800, "height": bottom - top + 80})
                page.locator("#fixes-block").screenshot(path=str(HERE / "report_fixes.png"))
            page = br.new_page(viewport={"width": 1400, "height": 1000})
            page.set_default_timeout(180_000)
            page.goto(f"http://127.0.0.1:{server.get_port()}")
            page.locator("[data-role=status]").wait_for()
            page.locator("canvas").first.wait_for()
            settle(page)
            page.screenshot(path=str(HERE / "viewer_browser.png"))
            m, label = out_of_stroke_jump(b.scene.design)
            page.get_by_role("button", name=label, exact=True).nth(m).click()
            t0 = time.perf_counter()
            while app.view is b.scene.home and time.perf_counter() - t0 < 60:   # until the jump lands
                time.sleep(0.2)
            page.mouse.move(5, 5)   # no button tooltip in the picture
            for _ in range(20):     # viser swaps the panel's element when its text changes
                if page.evaluate(_PANEL_TO_TOP):
                    break
                time.sleep(0.5)
            settle(page, 5.0)
            page.screenshot(path=str(HERE / "viewer_browser_out.png"))
            print(f"after the {('lower', 'upper')[m]} module's {label} jump: legs "
                  f"{'out of stroke' if 'out' in app.view.leg_state else 'in stroke'}")
            br.close()
    finally:
        server.stop()


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "out/example"))
