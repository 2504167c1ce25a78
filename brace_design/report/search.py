"""The report's account of the wider search (``provenance["wide"]``, read through
:class:`~brace_design.results.Provenance`): where the rings moved from the fitted heights and
inside which anatomical window, the actuator chosen per module, shared or separate middle mounts
and why, the reach per prescribed mode and per axis against the prescription, the designs
searched and the evaluated fixes - all in the orthotist's words (mm, degrees, %, no catalogue
codes without their meaning).

The fixes' words are in :mod:`.words`, shared with the verdict.
"""

from __future__ import annotations

import html
import math

from ..model import MODULE_NAMES
from ..prescription import MODE_WORDS, MODES
from ..results import Provenance, metric_key, reach_axis_key, reach_key
from .words import RING_MOVE, actuator_label, fix_result, fix_size, fix_words, move_words, pct

__all__ = ["search_section", "reach_tables", "mounts_words"]

_AXES = ("x", "y", "z", "rx", "ry", "rz")
_AXIS_WORDS = {"x": "sideways (x)", "y": "front-back (y)", "z": "up-down (z)",
               "rx": "flexion (about x)", "ry": "lateral bending (about y)",
               "rz": "axial rotation (about z)"}


def _e(x) -> str:
    return html.escape(str(x))


def mounts_words(prov: Provenance) -> str:
    """Why the middle mounts are shared or separate, from the two searched designs that differ
    only in that (else the search's recorded reason)."""
    chosen = next((s for s in prov.searched if s.chosen), None)
    if chosen is None:
        return prov.mounts_reason
    twin = next((s for s in prov.searched if not s.chosen and s.rings == chosen.rings
                 and (s.actuator_lower, s.actuator_upper) == (chosen.actuator_lower, chosen.actuator_upper)
                 and s.mounts != chosen.mounts), None)
    n = {"shared": 18, "separate": 24}
    head = f"{chosen.mounts.capitalize()} middle mounts ({n.get(chosen.mounts, '?')} mounting parts)"
    if twin is None or len(twin.scale) != 2 or len(chosen.scale) != 2:
        return f"{head}: {prov.mounts_reason}" if prov.mounts_reason else head
    diffs = []
    for k, m in enumerate(MODULE_NAMES):
        a, b = chosen.scale[k], twin.scale[k]
        if abs(a - b) < 0.005:
            diffs.append(f"the {m} module reaches {pct(a)} either way")
        else:
            diffs.append(f"the {m} module reaches {pct(a)} with them against {pct(b)} with "
                         f"{twin.mounts} mounts")
    return f"{head}: " + "; ".join(diffs) + "."


def _rings_rows(prov: Provenance) -> str:
    rows = []
    for h in prov.ring_heights:
        lo, hi = h.window_lo_mm, h.window_hi_mm
        win = f"{lo:.0f}-{hi:.0f}" if lo is not None and hi is not None else "-"
        edge = ""
        if lo is not None and hi is not None and hi - lo > 1 and abs(h.move_mm) >= 0.5:
            if abs(h.chosen_mm - lo) < 0.5:
                edge = " (the lowest its window allows)"
            elif abs(h.chosen_mm - hi) < 0.5:
                edge = " (the highest its window allows)"
        rows.append(f"<tr><td class=l>{h.level}</td><td>{h.fitted_mm:.0f}</td><td>{h.chosen_mm:.0f}</td>"
                    f"<td>{h.move_mm:+.0f}</td><td>{win}</td><td class=l>"
                    f"{_e(move_words(h.level, h.move_mm, h.window) + edge)}</td></tr>")
    if not rows:
        return ""
    return ("<h3>Ring heights</h3><table id=ring-moves><tr><th class=l>ring</th><th>fitted (mm)</th>"
            "<th>chosen (mm)</th><th>move (mm)</th><th>window (mm)</th><th class=l>in words</th></tr>"
            + "".join(rows) + "</table><p class=note>Heights in mm above the scan's lowest point; "
            "each ring may move inside its window between anatomical landmarks and is re-fitted "
            "from the scan section at its new height with the same clearance. Section 1 shows "
            "the rings as fitted; the kit is built on the chosen rings.</p>")


def _actuator_rows(design, prov: Provenance) -> str:
    tried = {m: sorted({getattr(s, "actuator_" + m) for s in prov.searched}) for m in MODULE_NAMES}
    rows = []
    for m in MODULE_NAMES:
        a = design.module(m).actuator
        others = [actuator_label(x) for x in tried[m] if x != a.name]
        rows.append(f"<tr><td class=l>{m}</td><td class=l>{_e(actuator_label(a.name))}</td>"
                    f"<td>{a.stroke * 1e3:.0f}</td><td>{a.L_min * 1e3:.0f}-{a.L_max * 1e3:.0f}</td>"
                    f"<td>{a.max_force:.0f}</td><td class=l>{_e(', '.join(others) or '-')}</td></tr>")
    return ("<h3>Actuators</h3><table id=actuators><tr><th class=l>module</th><th class=l>chosen "
            "actuator</th><th>stroke (mm)</th><th>leg length (mm)</th><th>force limit (N)</th>"
            "<th class=l>also searched in full</th></tr>" + "".join(rows) + "</table>"
            "<p class=note>Leg length: joint centre to joint centre, fully retracted to fully "
            "extended. Every catalogue family was screened for every pair of ring heights before "
            "the best few combinations were searched in full.</p>")


def _cell(frac_plus, frac_minus, amps, units) -> str:
    """"+12 / -8 of ±20 mm (42 %)" from the reach fractions of each direction."""
    if frac_plus is None or frac_minus is None:
        return "-"
    r = min(frac_plus, frac_minus)
    parts = []
    for a, u in zip(amps, units):
        nd = 0 if u == "mm" else 1
        unit = "mm" if u == "mm" else "°"
        p, q = a * frac_plus, a * frac_minus
        got = f"±{p:.{nd}f}" if abs(p - q) < 10 ** -nd / 2 else f"+{p:.{nd}f} / −{q:.{nd}f}"
        parts.append(f"{got} {unit}")
    ok = r >= 1.0 - 1e-9
    return (f"<td class=l><span class={'pass' if ok else 'fail'}>{pct(r)}</span> "
            f"{_e(' with '.join(parts))}</td>")


def _amp(amps, units) -> str:
    return " with ".join(f"±{a:g} {'mm' if u == 'mm' else '°'}" for a, u in zip(amps, units))


def reach_tables(design, prov_doc: dict | None = None) -> str:
    """Per prescribed mode and per axis, what each module reaches against the prescription
    (metrics ``<module>.reach.<mode>[.plus|.minus]``, ``<module>.reach_axis.<axis>``, the
    prescription in ``provenance["prescription"]``); "" when the design records no per-mode reach."""
    from ..prescription import Prescription

    m = design.metrics or {}
    p = prov_doc if prov_doc is not None else (design.provenance or {}).get("prescription")
    if not p or not any(k.split(".")[1:2] == ["reach"] for k in m if "." in k):
        return ""
    presc = Prescription.from_dict(p)
    modes = []
    for mod in MODULE_NAMES:
        for md in presc.module(mod).modes:
            if md.name not in modes:
                modes.append(md.name)
    rows = []
    for name in modes:
        cells = []
        for mod in MODULE_NAMES:
            md = next((x for x in presc.module(mod).modes if x.name == name), None)
            if md is None:
                cells.append("<td class=l>not prescribed</td><td class=l>-</td>")
                continue
            units = MODES[name][1]
            plus, minus = m.get(reach_key(mod, name, "plus")), m.get(reach_key(mod, name, "minus"))
            if plus is None:     # only the two-sided figure recorded
                plus = minus = m.get(reach_key(mod, name))
            cells.append(f"<td class=l>{_e(_amp(md.amplitude, units))}</td>"
                         + _cell(plus, minus, md.amplitude, units))
        rows.append(f"<tr><td class=l>{_e(MODE_WORDS[name])}</td>{''.join(cells)}</tr>")
    how = {"ellipsoid": "of the ellipsoid through the modes' extremes",
           "hull": "of every blend of the modes"}
    comb = "".join(f"<td class=l>all modes together</td><td class=l><span class="
                   f"{'pass' if m.get(metric_key(mod, 'scale'), 0) >= 1 else 'fail'}>"
                   f"{pct(min(m.get(metric_key(mod, 'scale'), math.nan), 1.0))}"
                   f"</span> {how.get(design.task(mod).kind, 'of the prescribed task space')}</td>"
                   for mod in MODULE_NAMES)
    rows.append(f"<tr><td class=l>combined</td>{comb}</tr>")
    head = ("<tr><th class=l rowspan=2>motion</th><th colspan=2>lower module</th><th colspan=2>upper "
            "module</th></tr><tr><th class=l>prescribed</th><th class=l>reached</th>"
            "<th class=l>prescribed</th><th class=l>reached</th></tr>")
    out = ("<h3>Reach against the prescription</h3><table id=reach-modes>" + head + "".join(rows)
           + "</table><p class=note>Each mode on its own, in both directions (+ / − when they "
           "differ); % is the smaller direction's share of the prescribed amplitude. "
           "<i>Combined</i>: the share of the whole prescribed motion - the modes blended, or the "
           "ellipsoid through their extremes, as the prescription asks - that stays inside every "
           "limit.</p>")
    axis_rows = []
    for i, ax in enumerate(_AXES):
        vals = [m.get(reach_axis_key(mod, ax)) for mod in MODULE_NAMES]
        if all(v is None for v in vals):
            continue
        cells = []
        for mod, v in zip(MODULE_NAMES, vals):
            s = design.task(mod).semi_axes[i] * design.task(mod).scale * (1e3 if i < 3 else math.degrees(1))
            unit = "mm" if i < 3 else "°"
            if v is None or s <= 0:
                cells.append("<td>-</td><td class=l>-</td>")
                continue
            nd = 0 if i < 3 else 1
            cells.append(f"<td>±{s:.{nd}f} {unit}</td><td class=l><span class="
                         f"{'pass' if v >= 1 - 1e-9 else 'fail'}>{pct(v)}</span> "
                         f"±{v * s:.{nd}f} {unit}</td>")
        axis_rows.append(f"<tr><td class=l>{_AXIS_WORDS[ax]}</td>{''.join(cells)}</tr>")
    if axis_rows:
        out += ("<table id=reach-axes><tr><th class=l rowspan=2>axis alone</th><th colspan=2>lower "
                "module</th><th colspan=2>upper module</th></tr><tr><th>prescribed</th><th class=l>"
                "reached</th><th>prescribed</th><th class=l>reached</th></tr>" + "".join(axis_rows)
                + "</table><p class=note>One axis of the upper ring relative to the lower at a "
                "time (x to the patient's right, y anterior, z up), to the prescription's extreme "
                "along that axis.</p>")
    return out


def _moves_cell(text: str) -> str:
    """"pelvic ring -133 mm, mid ring as fitted, ..." -> "−133 / 0 / −39" (pelvic / mid / upper)."""
    got = {m.group(1) or m.group(3): (float(m.group(2)) if m.group(2) else 0.0) for m in RING_MOVE.finditer(text)}
    if not got:
        return _e(text)
    return " / ".join(f"{got[lvl]:+.0f}".replace("-", "−") if lvl in got else "?" for lvl in
                      ("pelvic", "mid", "upper"))


def _searched_rows(prov: Provenance) -> str:
    if not prov.searched:
        return ""
    rows = []
    for k, s in enumerate(prov.searched, 1):
        lo, up = (s.scale + (math.nan, math.nan))[:2]
        kap = " / ".join(f"{x:.2f}" for x in s.worst_inv_kappa) or "-"
        rows.append(f"<tr{' class=chosen' if s.chosen else ''}><td class=l>{k}"
                    f"{' (chosen)' if s.chosen else ''}</td><td>{_moves_cell(s.rings)}</td>"
                    f"<td class=l>{_e(s.actuator_lower)} / {_e(s.actuator_upper)}</td>"
                    f"<td class=l>{_e(s.mounts)}</td><td>{pct(lo)}</td><td>{pct(up)}</td>"
                    f"<td>{kap}</td></tr>")
    t = f" in {prov.search_time_s:.0f} s" if prov.search_time_s is not None else ""
    return ("<h3>Designs searched in full</h3><table id=searched><tr><th class=l>design</th>"
            "<th>ring moves (mm): pelvic / mid / upper</th><th class=l>actuators: lower / upper</th>"
            "<th class=l>middle mounts</th><th>lower reach</th><th>upper reach</th>"
            "<th>worst 1/&kappa;: lower / upper</th></tr>"
            + "".join(rows) + f"</table><p class=note>{len(prov.searched)} designs optimised and "
            f"verified on the dense pose set{t}. Ring moves: chosen minus fitted height (− = "
            "lower). Actuator codes as in the actuators table (L16-50-150: the Actuonix L16 with "
            "50 mm stroke and 150:1 gearbox; seed000-210: the seed brace's 210:1 actuator). Reach: share of the whole prescribed motion; "
            "1/&kappa;: conditioning at the worst pose (0 singular, 1 ideal).</p>")


def _fixes_rows(prov: Provenance, met: bool) -> str:
    if met:
        return ("<div id=fixes-block><h3>Fixes evaluated</h3><p id=fixes>None needed: the design "
                "meets the prescription.</p></div>")
    if not prov.fixes:
        return ""
    order = sorted(prov.fixes, key=lambda f: (not f.met, fix_size(f)))
    rows = "".join(
        f"<tr><td class={'pass' if f.met else 'fail'}>{'yes' if f.met else 'no'}</td>"
        f"<td class=l>{_e(fix_words(f))}</td><td class=l>{_e(fix_result(f))}</td>"
        f"<td class=l>{_e(f.evaluated)}</td></tr>" for f in order)
    n_met = sum(f.met for f in prov.fixes)
    lead = (f"{n_met} of {len(prov.fixes)} evaluated changes {'meets' if n_met == 1 else 'meet'} the prescription."
            if n_met else f"None of the {len(prov.fixes)} evaluated changes meets the prescription.")
    return (f"<div id=fixes-block><h3>Fixes evaluated</h3><p>{lead} Each was evaluated, not estimated: another "
            "design searched in full, or this design verified on the lowered prescription.</p>"
            "<table id=fixes><tr><th>meets it</th><th class=l>change</th><th class=l>result</th>"
            f"<th class=l>how it was evaluated</th></tr>{rows}</table></div>")


def search_section(design) -> str:
    """HTML of what the wider search chose and evaluated ("" for a design it did not make)."""
    if design is None:
        return ""
    prov = Provenance.from_design(design)
    if not prov.wide:
        return ""
    met = prov.prescription_met == 1.0
    items = []
    if prov.ring_heights:
        moves = [move_words(h.level, h.move_mm, h.window) for h in prov.ring_heights
                 if abs(h.move_mm) >= 0.5]
        items.append("Rings: " + ("; ".join(moves) if moves else "kept where they were fitted") + ".")
    items.append("Actuators: " + "; ".join(f"{actuator_label(design.module(m).actuator.name)} for "
                                          f"the {m} module" for m in MODULE_NAMES) + ".")
    if prov.mounts:
        items.append(f"Middle mounts: {prov.mounts}.")
    verdict = ("The design meets the prescription." if met else
               "The design does not meet the whole prescription; the fixes evaluated are listed below.")
    parts = ["<div id=search-summary><p>The search chose, inside the anatomical windows and the "
             "catalogue:</p><ul>" + "".join(f"<li>{_e(i)}</li>" for i in items)
             + f"</ul><p>{verdict}</p></div>",
             _rings_rows(prov), _actuator_rows(design, prov)]
    if prov.mounts:
        parts.append(f"<h3>Middle mounts</h3><p id=mounts>{_e(mounts_words(prov))}</p>")
    parts += [reach_tables(design), _searched_rows(prov), _fixes_rows(prov, met)]
    return "".join(p for p in parts if p)
