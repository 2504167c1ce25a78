"""The orthotist's report of a pipeline run, one self-contained ``report.html`` (images embedded, no
network, readable at 800 px and in print) and a PDF next to it (:mod:`.pdf`).

Story order: the verdict in one plain sentence with the next steps, patient id, scan hash, date and
toolkit version; the checks (measured value against limit, with units); the torso with the brace
from the front, side and back; the fitted rings (sections with their ellipses); the actuator
placement (reach per axis when recorded, the joints on the rings, the search); the printable kit
(bill of materials); the simulation (figures per leg, plots). Every figure has a caption and every
number a unit; nothing is printed as raw JSON.

Inputs: the run folder ``out`` and its ``run.json`` content ``doc`` (``checks``: list of
``{name, passed, detail}`` plus optional ``value``, ``threshold``, ``unit``; ``stages``; optional
``patient_id``, ``date``). Older run folders without those fields still render.
"""

from __future__ import annotations

import base64
import csv
import datetime as _dt
import html
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from ..model import MODULE_NAMES
from ..results import metric_key
from .search import search_section
from .verdict import Verdict, actuator_label, check_field, verdict

__all__ = ["Report", "build_report", "render_report", "CAPTIONS"]

_CSS = """
*{box-sizing:border-box}
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;font-size:16px;line-height:1.45;
max-width:62rem;margin:0 auto;padding:1rem;color:#1d1d1f;overflow-wrap:break-word}
h1{font-size:1.6rem;margin:.2rem 0 .6rem}h2{font-size:1.3rem;margin:1.8rem 0 .5rem;
border-bottom:2px solid #ddd;padding-bottom:.2rem}h3{font-size:1.05rem;margin:1.1rem 0 .3rem}
.verdict{font-size:1.15rem;padding:.8rem 1rem;border-radius:.4rem;margin:.4rem 0 .8rem}
.v-pass{background:#e3f4e6;border-left:.5rem solid #0a7d20}.v-partial{background:#fff4d6;
border-left:.5rem solid #c98a00}.v-fail{background:#fde4e6;border-left:.5rem solid #b00020}
.next{margin:.2rem 0 1rem 1.2rem;padding:0}.next li{margin:.2rem 0}
table{border-collapse:collapse;margin:.4rem 0 1rem;width:100%;font-size:.92rem}
td,th{border:1px solid #ccc;padding:.25rem .45rem;text-align:right;vertical-align:top}
th{background:#f3f3f3}td.l,th.l{text-align:left}
table.meta td,table.meta th{text-align:left}table.meta th{width:11rem}
.pass{color:#0a7d20;font-weight:700}.fail{color:#b00020;font-weight:700}
figure{margin:.8rem 0 1.2rem;break-inside:avoid}figure img{display:block;max-width:100%;height:auto;
border:1px solid #ddd}figcaption{font-size:.92rem;color:#444;margin-top:.3rem}
.grid{display:grid;grid-template-columns:repeat(auto-fit,minmax(18rem,1fr));gap:0 1rem}
.note{color:#555;font-size:.92rem}
@media print{body{max-width:none;font-size:11pt}h2{break-after:avoid}table,figure{break-inside:avoid}
a{color:inherit;text-decoration:none}}
"""

#: file (relative to the run folder) -> (figure title, caption); the report shows them in this order
CAPTIONS = {
    "1_rings/profile.png": ("Trunk profile and ring levels",
                            "Width and depth of the trunk up the scan, with the heights chosen "
                            "for the three rings (pelvic, mid, upper). Lengths in mm."),
    "1_rings/section_pelvic.png": ("Pelvic ring section", "Trunk section at the pelvic ring with "
                                   "the fitted ring ellipse (inner surface) and the clearance asked."),
    "1_rings/section_mid.png": ("Mid ring section", "Trunk section at the mid ring with its "
                                "fitted ellipse."),
    "1_rings/section_upper.png": ("Upper ring section", "Trunk section at the upper ring with its "
                                  "fitted ellipse."),
    "2_design/anchors.png": ("Actuator joints on the rings", "Where each module's actuator joints "
                             "sit on the three rings, seen from above (x = patient's right, y = "
                             "anterior, mm); red arcs are keep-out zones."),
    "2_design/convergence.png": ("Placement search", "How the search improved the joint layout "
                                 "with the number of layouts tried (higher is better)."),
    "3_kit/brace.png": ("Printable kit", "The printed rings and mounting parts as exported (STL, mm)."),
    "4_sim/lengths.png": ("Simulated leg lengths", "Commanded (dashed) and measured leg lengths in "
                          "the MuJoCo simulation of the test motion; a measured curve that "
                          "flattens below its command means the actuator cannot keep up."),
    "4_sim/voltages.png": ("Simulated motor voltages", "Motor voltage per leg; a trace stuck at the "
                           "supply voltage (12 V) is saturated: the motor is running flat out."),
    "4_sim/forces.png": ("Simulated leg forces", "Axial force in each leg's load cell "
                         "(> 0 = compression), N."),
    "4_sim/currents.png": ("Simulated motor currents", "Motor current per leg, A."),
    "4_sim/rings.png": ("Simulated ring motion", "Pose of the mid and upper rings relative to "
                        "their start, mm and degrees."),
    "4_sim/violation.png": ("Simulation loop closure", "Largest gap between a rod end and its "
                            "ring anchor: a numerical-health figure, should stay near 0 mm."),
}


@dataclass(frozen=True)
class Report:
    """html: the page; verdict: its :class:`Verdict`; figures: (title, caption, PNG bytes) in
    page order (the PDF reuses them); notes: what could not be shown and why."""

    html: str
    verdict: Verdict
    figures: tuple = ()
    notes: tuple[str, ...] = ()
    meta: dict = field(default_factory=dict)
    checks: tuple = ()


def _e(x) -> str:
    return html.escape(str(x))


def _num(v, nd=1) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        return f"{v:.{nd}f}"
    return _e(v)


def _figure(fig_no: int, title: str, caption: str, png: bytes, file: str = "") -> str:
    """A numbered, captioned figure with the PNG embedded; ``file``: the run-folder file it shows."""
    b64 = base64.b64encode(png).decode("ascii")
    src = f' <span class=note>({_e(file)})</span>' if file else ""
    return (f'<figure><img src="data:image/png;base64,{b64}" alt="{_e(title)}" data-file="{_e(file)}">'
            f"<figcaption><b>Figure {fig_no}. {_e(title)}.</b> {_e(caption)}{src}</figcaption></figure>")


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _load_design(out: Path):
    from ..errors import BraceDesignError
    from ..io import read_model
    from ..model import BraceDesign

    p = out / "2_design" / "design.json"
    if not p.is_file():
        return None
    try:
        return read_model(p, BraceDesign)
    except (BraceDesignError, OSError, ValueError, KeyError, TypeError):
        return None


def _meta(out: Path, doc: dict) -> dict:
    scan = doc.get("scan") or {}
    sha = str(scan.get("sha256", ""))
    pid = doc.get("patient_id") or (doc.get("options") or {}).get("patient_id")
    scan_name = Path(str(scan.get("path", ""))).name
    date = doc.get("date") or doc.get("finished_utc") or doc.get("started_utc")
    if isinstance(date, str) and "T" in date:        # ISO 8601 from run.json -> "YYYY-MM-DD HH:MM UTC"
        try:
            date = (_dt.datetime.fromisoformat(date.replace("Z", "+00:00")).astimezone(_dt.timezone.utc)
                    .strftime("%Y-%m-%d %H:%M UTC"))
        except ValueError:
            pass
    if not date:
        p = out / "run.json"
        t = p.stat().st_mtime if p.is_file() else _dt.datetime.now(_dt.timezone.utc).timestamp()
        date = _dt.datetime.fromtimestamp(t, _dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return {"patient": pid or f"not given (scan file {scan_name or 'unknown'})",
            "scan": f"{scan_name} (sha256 {sha[:16]}...)" if sha else (scan_name or "unknown"),
            "date": date, "version": str(doc.get("brace_design_version", "unknown")),
            "seed": (doc.get("options") or {}).get("seed", "-")}


def _limit(c, thr, unit) -> str:
    if thr is None:
        return "-"
    sense = check_field(c, "sense")
    op = {"min": "&ge; ", "max": "&le; "}.get(sense, "")
    return f"{op}{_num(thr, 2)} {_e(unit)}"


def _detail(text) -> str:
    """A check's detail as the page shows it: ``±`` for ``+-``, and the per-mode reach list that
    section 2 tabulates replaced by a pointer to it."""
    text = str(text)
    head, sep, _ = text.partition("; reach per mode and axis:")
    return (head + ("; reach per mode and axis: see section 2" if sep else "")).replace("+-", "±")


def _checks_table(checks) -> str:
    measured = any(check_field(c, "value") is not None or check_field(c, "threshold") is not None
                   for c in checks)        # older run.json files have no figures
    rows = []
    for c in checks:
        ok = bool(check_field(c, "passed"))
        unit = check_field(c, "unit") or ""
        val, thr = check_field(c, "value"), check_field(c, "threshold")
        rows.append(f"<tr><td class=l>{_e(check_field(c, 'name', ''))}</td>"
                    f"<td class={'pass' if ok else 'fail'}>{'pass' if ok else 'FAIL'}</td>"
                    + (f"<td>{_num(val, 2)} {_e(unit) if val is not None else ''}</td>"
                       f"<td>{_limit(c, thr, unit)}</td>" if measured else "")
                    + f"<td class=l>{_e(_detail(check_field(c, 'detail', '')))}</td></tr>")
    return ("<table><tr><th class=l>check</th><th>result</th>"
            + ("<th>measured</th><th>limit</th>" if measured else "") + "<th class=l>detail</th></tr>" + "".join(rows) + "</table>")


def _rings_table(out: Path) -> str:
    d = _read_json(out / "1_rings" / "rings.json")
    if not isinstance(d, dict) or "data" not in d:
        return ""
    rows = []
    for lvl in ("pelvic", "mid", "upper"):
        r = d["data"].get(lvl)
        if not r:
            continue
        f = r.get("fit") or {}
        mc = f.get("min_clearance")
        rows.append(
            f"<tr><td class=l>{lvl}</td><td>{r['p_PR'][2] * 1e3:.0f}</td><td>{2 * r['a'] * 1e3:.0f}</td>"
            f"<td>{2 * r['b'] * 1e3:.0f}</td><td>{r['band_width'] * 1e3:.0f}</td>"
            f"<td>{r['thickness'] * 1e3:.1f}</td><td>{r['clearance'] * 1e3:.1f}</td>"
            f"<td>{_num(mc * 1e3 if mc is not None else None, 1)}</td>"
            f"<td class=l>{_e(str(r.get('landmark', '')).replace('_', ' '))}</td></tr>")
    return ("<table><tr><th class=l>ring</th><th>height (mm)</th><th>inner width (mm)</th>"
            "<th>inner depth (mm)</th><th>band (mm)</th><th>wall (mm)</th><th>clearance asked "
            "(mm)</th><th>clearance measured (mm)</th><th class=l>landmark</th></tr>"
            + "".join(rows) + "</table><p class=note>Height above the pelvic ring; width side to "
            "side and depth front to back of the ring's inner ellipse.</p>")


#: design metric suffix -> (label, factor to the shown unit, unit, decimals)
_METRICS = (
    ("scale", "share of the prescribed motion reached", 100.0, "%", 0),
    ("min_stroke_margin_m", "stroke left at the worst pose", 1e3, "mm", 1),
    ("leg_length_min_m", "shortest leg", 1e3, "mm", 0),
    ("leg_length_max_m", "longest leg", 1e3, "mm", 0),
    ("max_leg_force_N", "largest leg force for the corrective load", 1.0, "N", 0),
    ("force_limit_N", "actuator force limit", 1.0, "N", 0),
    ("min_force_capacity_N", "force capacity, weakest direction", 1.0, "N", 0),
    ("min_moment_capacity_Nm", "moment capacity, weakest direction", 1.0, "N m", 1),
    ("max_bend_rad", "largest universal-joint bend", 180 / math.pi, "deg", 0),
    ("min_leg_leg_margin_m", "leg-leg clearance left", 1e3, "mm", 1),
    ("min_torso_margin_m", "leg-trunk clearance left", 1e3, "mm", 1),
    ("min_band_clearance_m", "actuator to ring band clearance", 1e3, "mm", 1),
    ("worst_inv_kappa", "conditioning, worst (0 singular, 1 ideal)", 1.0, "", 2),
)


def _design_table(design) -> str:
    if design is None:
        return ""
    m = design.metrics or {}
    rows = ["<tr><td class=l>actuator</td>" + "".join(
        f"<td class=l>{_e(actuator_label(design.module(mod).actuator.name))}</td>" for mod in MODULE_NAMES)
        + "<td></td></tr>"]
    for key, label, f, unit, nd in _METRICS:
        vals = [m.get(metric_key(mod, key)) for mod in MODULE_NAMES]
        if all(v is None for v in vals):
            continue
        cells = "".join(f"<td>{_num(v * f if isinstance(v, (int, float)) else None, nd)}</td>" for v in vals)
        rows.append(f"<tr><td class=l>{_e(label)}</td>{cells}<td class=l>{_e(unit)}</td></tr>")
    diag = []
    for mod in MODULE_NAMES:
        for d in ((design.provenance or {}).get("modules", {}).get(mod, {}) or {}).get("diagnosis", []) or []:
            diag.append(f"<li>{_e(d)}</li>")
    return ("<table><tr><th class=l>figure</th><th>lower module</th><th>upper module</th>"
            "<th class=l>unit</th></tr>" + "".join(rows) + "</table>"
            + (f"<h3>What limits the reach</h3><ul>{''.join(diag)}</ul>" if diag else ""))


def _bom_table(out: Path) -> str:
    path = out / "3_kit" / "bom.csv"
    if not path.is_file():
        return ""
    with path.open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return ""
    body = []
    for r in rows:
        qty = f"{r.get('quantity', '')} {r.get('unit', '')}".strip()
        extra = ", ".join(x for x in (f"{r['volume_cm3']} cm3" if r.get("volume_cm3") else "",
                                      f"{r['mass_g']} g" if r.get("mass_g") else "") if x)
        body.append(f"<tr><td class=l>{_e(r.get('item', ''))}</td><td class=l>{_e(r.get('spec', ''))}"
                    f"{(' (' + _e(extra) + ')') if extra else ''}</td><td>{_e(qty)}</td>"
                    f"<td class=l>{_e(r.get('notes', ''))}</td></tr>")
    return ("<table><tr><th class=l>item</th><th class=l>specification</th><th>quantity</th>"
            "<th class=l>notes</th></tr>" + "".join(body) + "</table>")


def _sim_limits_table(out: Path, design) -> str:
    """The simulated figures against the actuator's limits (``sim.validation``), from the log."""
    from ..sim import SimLog
    from ..sim.validation import sim_check_values, sim_figures

    f = out / "4_sim" / "simlog.npz"
    if design is None or not f.is_file():
        return ""
    try:
        figs = sim_figures(SimLog.load(f), design)
    except (OSError, ValueError, KeyError):
        return ""
    return ("<h3>Did the actuators follow?</h3>" + _checks_table(sim_check_values(figs))
            + "<p class=note>From the simulation log against the limits of docs/sim.md "
            "(tracking error, voltage saturation, force and speed against the datasheet).</p>")


def _sim_tables(out: Path, design=None) -> str:
    s = _read_json(out / "4_sim" / "summary.json")
    if not isinstance(s, dict):
        return ""
    scal = [("status", s.get("status"), ""), ("test motion", f"{s.get('motion', '')} "
             f"{_num(s.get('amplitude'), 1)} at {_num(s.get('freq_hz'), 2)} Hz", ""),
            ("simulated time", _num(s.get("duration_s"), 1), "s"),
            ("largest tracking error", _num(s.get("tracking_max_mm"), 2), "mm"),
            ("voltage saturated", _num(100 * s["voltage_saturated_fraction"], 0)
             if isinstance(s.get("voltage_saturated_fraction"), (int, float)) else "-", "% of leg-samples"),
            ("largest loop-closure gap", _num(s.get("peak_loop_violation_mm"), 3), "mm")]
    head = "".join(f"<tr><td class=l>{_e(a)}</td><td>{b if isinstance(b, str) else _e(b)}</td>"
                   f"<td class=l>{_e(u)}</td></tr>" for a, b, u in scal if b not in (None, "-", "None"))
    per = [("tracking rms (mm)", s.get("tracking_rms_mm"), 2), ("peak force (N)", s.get("peak_force_N"), 1),
           ("peak speed (mm/s)", s.get("peak_speed_mm_s"), 1)]
    per = [p for p in per if isinstance(p[1], list) and len(p[1]) == 12]
    legs = ""
    if per:
        hdr = "".join(f"<th>{_e(n)}</th>" for n, _, _ in per)
        body = "".join(f"<tr><td class=l>{MODULE_NAMES[k // 6]} {k % 6}</td>"
                       + "".join(f"<td>{_num(v[k], nd)}</td>" for _, v, nd in per) + "</tr>"
                       for k in range(12))
        legs = f"<table><tr><th class=l>leg</th>{hdr}</tr>{body}</table>"
    return (f"<table><tr><th class=l>figure</th><th>value</th><th class=l>unit</th></tr>{head}</table>"
            + _sim_limits_table(out, design) + legs)


def _stages_table(doc: dict) -> str:
    rows = "".join(
        f"<tr><td class=l>{_e(s.get('name', ''))}</td><td class={'pass' if s.get('ok') else 'fail'}>"
        f"{'done' if s.get('ok') else 'failed'}</td><td>{_num(s.get('seconds'), 0)}</td>"
        f"<td class=l>{_e(s.get('folder', ''))}/</td><td class=l>{_e(s.get('error', ''))}</td></tr>"
        for s in doc.get("stages", []))
    return ("<table><tr><th class=l>step</th><th>status</th><th>time (s)</th><th class=l>folder</th>"
            f"<th class=l>error</th></tr>{rows}</table>")


def build_report(out: str | Path, doc: dict, *, design=None, torso: bool = True,
                 shown: set[str] | None = None) -> Report:
    """The :class:`Report` of run folder ``out`` with ``run.json`` content ``doc``. ``design``:
    the BraceDesign (default: read from ``2_design/design.json``); ``torso``: draw the torso
    views (matplotlib 3D, ~10 s); ``shown``: the stage folders whose files may be drawn (the
    pipeline passes those whose sha256 chain holds; the others get a line saying why they are
    not shown); None = all."""
    from .figures import per_axis_reach, reach_plot, torso_views

    out = Path(out)
    design = design if design is not None else _load_design(out)
    checks = list(doc.get("checks", []))
    v = verdict(checks, doc.get("stages", []), design)
    meta = _meta(out, doc)
    figs: list[tuple[str, str, bytes]] = []
    notes: list[str] = []
    body: list[str] = []

    def fig(title, caption, png, file=""):
        figs.append((title, caption, png))
        return _figure(len(figs), title, caption, png, file)

    ran = {s.get("folder") for s in doc.get("stages", [])}

    def hidden(prefix: str) -> str:
        """"" when the stage's files may be shown, else the line saying why not."""
        if shown is None or prefix in shown:
            return ""
        return (f"<p class=fail>{prefix}/ not shown: this step did not finish, or its files are "
                "not the ones this run recorded (sha256); re-run to refresh them.</p>")

    def stage_figs(prefix: str, grid: bool = False) -> str:
        have = sorted((out / prefix).glob("*.png")) if (out / prefix).is_dir() else []
        known = [k for k in CAPTIONS if k.startswith(prefix + "/")]
        order = [out / k for k in known if (out / k).is_file()] + [p for p in have if f"{prefix}/{p.name}" not in CAPTIONS]
        parts = []
        for p in order:
            title, cap = CAPTIONS.get(f"{prefix}/{p.name}", (p.stem.replace("_", " "), f"{p.name} from the {prefix} step."))
            parts.append(fig(title, cap, p.read_bytes(), f"{prefix}/{p.name}"))
        return f"<div class=grid>{''.join(parts)}</div>" if grid and parts else "".join(parts)

    what, _, fix = v.sentence.partition(" - to fix: ")
    body.append(f"<h1>Brace design report</h1><div class='verdict v-{v.level}' id=verdict><b>{_e(what)}</b>"
                + (f" - to fix: {_e(fix)}" if fix else "") + "</div>")
    if v.fixes:
        body.append("<b>Next steps</b><ol class=next>" + "".join(f"<li>{_e(f)}</li>" for f in v.fixes) + "</ol>")
    body.append("<table class=meta>" + "".join(
        f"<tr><th>{a}</th><td>{_e(b)}</td></tr>" for a, b in (
            ("patient", meta["patient"]), ("scan", meta["scan"]), ("date", meta["date"]),
            ("toolkit", f"brace-design {meta['version']} (seed {meta['seed']})"))) + "</table>")
    body.append("<h2>Checks</h2>" + _checks_table(checks))

    if torso and (out / "2_design" / "design.json").is_file() and (shown is None or "2_design" in shown):
        png, note = torso_views(out, design)
        if png is not None:
            body.append("<h2>The brace on the patient</h2>" + fig(
                "Torso with rings and brace", "The scan with the printed rings (blue pelvic, green "
                "mid, red upper), the mounting parts (orange) and the twelve actuators at the home "
                "pose, from the front, the patient's right and the back; actuators green = in "
                "stroke, amber = < 5 mm from a stroke end, red = out of stroke, magenta = the "
                "actuator body clashes with a ring band, the trunk or another actuator. Same scale "
                "in all three views." + (f" ({note})" if note else ""), png))
        elif note:
            notes.append(note)

    sections = {
        "1_rings": lambda: _rings_table(out) + stage_figs("1_rings", grid=True),
        "2_design": lambda: (search_html() + "<h3>Design figures</h3>" + _design_table(design)
                             + reach_html() + stage_figs("2_design")),
        "3_kit": lambda: stage_figs("3_kit") + _bom_table(out),
        "4_sim": lambda: _sim_tables(out, design) + stage_figs("4_sim", grid=True),
    }
    titles = {"1_rings": "1. Rings fitted to the scan", "2_design": "2. Design search and actuator placement",
              "3_kit": "3. Printable kit", "4_sim": "4. Simulation (MuJoCo, DC-motor actuators)"}

    def search_html() -> str:
        body = search_section(design)
        return f"<div id=search>{body}</div>" if body else ""

    def reach_html() -> str:
        if design is None:
            return ""
        reach = per_axis_reach(design)
        if reach:
            return fig("Reach per axis", "Share of the prescribed motion each module reaches "
                       "along one axis at a time (the prescribed amplitude is in the label); "
                       "green bars reach it all.", reach_plot(reach, design))
        return ("<p class=note>This design does not record its reach per axis (an older "
                "optimiser); the table gives the share of the whole prescribed motion.</p>")

    for prefix, make in sections.items():
        if prefix in ran or (out / prefix).is_dir():
            body.append(f"<h2>{titles[prefix]}</h2>" + (hidden(prefix) or make()))
    body.append("<h2>Run details</h2>" + _stages_table(doc))
    body.append("<p class=note>Lengths in mm, angles in degrees, forces in N. Patient frame: x to "
                "the patient's right, y anterior, z up, origin at the pelvic ring centre."
                + "".join(f" {_e(n)}." for n in notes) + "</p>")
    page = ("<!doctype html><html lang=en><head><meta charset=utf-8>"
            "<meta name=viewport content='width=device-width,initial-scale=1'>"
            f"<title>Brace design report - {_e(meta['patient'])}</title><style>{_CSS}</style></head>"
            "<body>" + "\n".join(b for b in body if b) + "</body></html>")
    return Report(page, v, tuple(figs), tuple(notes), meta, tuple(checks))


def render_report(out: Path, doc: dict, **kw) -> str:
    """HTML text of the report for the run folder ``out`` and its ``run.json`` content ``doc``
    (see :func:`build_report`)."""
    return build_report(out, doc, **kw).html
