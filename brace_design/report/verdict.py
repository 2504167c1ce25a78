"""The report's first line: one plain sentence saying whether the brace can be printed and used,
what it cannot do, and what to do next - built from the run's checks and the design's recorded
catalogue suggestions, in words an orthotist uses (no internal actuator codes without saying what
they are).

Checks are ``run.json`` dicts ``{name, passed, detail}`` (optional ``value``, ``threshold``,
``unit``) or objects with those attributes; both are read the same way.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from ..model import MODULE_NAMES
from ..results import Provenance, metric_key
from .words import actuator_label, best_fix, closest_alternative, fix_words, pct

__all__ = ["Verdict", "verdict", "actuator_label", "check_field"]

def check_field(c, key: str, default=None):
    """A field of a check given as a dict (run.json) or as an object (typed check)."""
    if isinstance(c, dict):
        return c.get(key, default)
    return getattr(c, key, default)


@dataclass(frozen=True)
class Verdict:
    """level: ``"pass"`` (printable, every check passes), ``"partial"`` (printable, some check
    fails) or ``"fail"`` (not printable: a stage failed or a part check failed). sentence: the
    one-line verdict. problems, fixes: the plain-language items it is built from."""

    level: str
    sentence: str
    problems: tuple[str, ...] = ()
    fixes: tuple[str, ...] = ()


def _suggestions(design, module: str) -> list[str]:
    if design is None:
        return []
    rec = (design.provenance or {}).get("modules", {}).get(module, {})
    return [s["name"] for s in rec.get("actuators_reaching_scale_1", []) or []
            if s.get("scale", 0) >= 1.0]


def _closest(design, module: str) -> str:
    """", closest: <actuator> (N %)" when a catalogue actuator beats the fitted one, else ""."""
    if design is None:
        return ""
    rec = (design.provenance or {}).get("modules", {}).get(module, {})
    tried = rec.get("actuators_reaching_scale_1") or []
    now = float(design.metrics.get(metric_key(module, "scale"), 0.0))
    best = max(tried, key=lambda s: s.get("scale", 0), default=None)
    if best is None or best.get("scale", 0) <= now + 1e-9:
        return ""
    return f" (the closest, {actuator_label(best['name'])}, reaches {100 * best['scale']:.0f} %)"


def _stroke_need(design, module: str):
    """(stroke the actuator has, stroke the legs need) in mm from the optimiser's diagnosis, or None."""
    if design is None:
        return None
    rec = (design.provenance or {}).get("modules", {}).get(module, {})
    for line in rec.get("diagnosis", []) or []:
        m = re.search(r"stroke (\d+) mm, task space needs (\d+) mm", str(line))
        if m:
            return m.group(1), m.group(2)
    return None


def _wide_prov(design) -> Provenance | None:
    """The design's provenance when the wider search made it (and so evaluated its fixes)."""
    if design is None:
        return None
    try:
        prov = Provenance.from_design(design)
    except (KeyError, TypeError, ValueError, AttributeError):
        return None
    return prov if prov.wide else None


def _fix_phrase(f) -> str:
    """An evaluated fix as a clause: "upper module: lower ..." -> "for the upper module, lower ..."."""
    words = fix_words(f)
    head = f"{f.module} module: "
    if f.module and words.startswith(head):
        words = f"for the {f.module} module, {words[len(head):]}"
    return words


def _evaluated_fix(prov: Provenance, m: str) -> tuple[str, str]:
    """(short, full) fix of module ``m`` from the wider search's evaluated fixes: the smallest
    one that met the prescription, else the statement that none did and the closest design."""
    f = best_fix(prov, m)
    if f is not None:
        words = _fix_phrase(f)
        return (f"{words}, which was evaluated to meet it",
                f"{words} - evaluated: the design then meets the prescription (section 2 lists "
                "every change evaluated)")
    n = len(prov.fixes)
    alt = closest_alternative(prov)
    closest = (f"; the closest other design, {fix_words(alt)}, reaches {pct(alt.scale[0])} / "
               f"{pct(alt.scale[1])} (lower / upper)" if alt is not None else "")
    return (f"none of the {n} changes evaluated meets it for the {m} module; lower the prescribed "
            "motion or choose an actuator outside the catalogue",
            f"{m} module: none of the {n} changes evaluated (other ring heights, actuators, mounts, "
            f"lower amplitudes) meets the prescription{closest}; lower the prescribed motion "
            "further or add an actuator (--actuators-file) and run again")


def _task_fix(design, m: str, detail: str) -> tuple[str, str]:
    """(short fix for the sentence, full fix for the list) of a module missing its task space:
    from the wider search's evaluated fixes when it made the design, else from the fixed-ring
    search's catalogue re-runs and diagnosis."""
    prov = _wide_prov(design)
    if prov is not None and prov.fixes:
        return _evaluated_fix(prov, m)
    sug = _suggestions(design, m)
    if not sug:      # older run folders: the names are in the check's detail
        tail = detail.split("reach 100%:", 1)
        sug = [x.strip() for x in tail[1].split(",")] if len(tail) == 2 else []
    if sug:
        fix = f"fit {actuator_label(sug[0])} to the {m} module"
        return fix, fix + " (it reaches the whole prescribed motion)"
    need = _stroke_need(design, m)
    if need:
        short = (f"an actuator with at least {need[1]} mm of stroke that still fits between the "
                 f"rings for the {m} module, or a smaller prescribed motion")
        full = (f"{m} module: no catalogue actuator reaches all of the motion"
                f"{_closest(design, m)}; its legs need {need[1]} mm of stroke where the actuator "
                f"has {need[0]} mm - use an actuator with more stroke that still fits between the "
                "rings, or reduce the prescribed motion")
        return short, full
    return (f"a smaller prescribed motion for the {m} module",
            f"{m} module: no catalogue actuator reaches all of the motion{_closest(design, m)}; "
            "reduce the prescribed motion or re-run the optimisation with a larger budget")


#: check name (without the module) -> (plain problem, fix) for the module-level checks
_MODULE_PROBLEMS = {
    "leg-torso clearance": ("an actuator comes closer to the trunk than allowed",
                            "re-run the optimisation, or check the fit on the patient"),
    "actuator-ring clearance": ("an actuator body touches a ring band",
                                "check the printed kit on the assembly (the check models the "
                                "actuator body as a full-diameter cylinder, conservative near its "
                                "joints), or "
                                "re-run the optimisation"),
    "conditioning": ("a module is close to a weak (singular) configuration",
                     "re-run the optimisation with a larger budget"),
}


#: the checks that decide "printable" -> the fix to name when one fails
_KIT_CHECKS = {"printable parts": "re-export the kit with thicker walls (brace-design export) or "
                                  "check the failing parts before printing",
               "complete kit": "re-export the kit so every leg-end joint has its mount"}


def _kit_problem(c) -> str:
    """A failing kit check in plain words (the thin-wall case spelt out, else its name)."""
    detail = str(check_field(c, "detail", ""))
    m = re.search(r"thinnest[^;]*?wall ([\d.]+) mm \(minimum ([\d.]+) mm\)", detail)
    if check_field(c, "name") == "printable parts" and m:
        return f"the thinnest printed wall is {m.group(1)} mm, below the {m.group(2)} mm minimum"
    if check_field(c, "name") == "complete kit":
        return "the kit does not hold every actuator joint"
    return f"a printed part fails its print check ({detail.rstrip('.')})"


def _module_list(mods: list[str]) -> str:
    return "both modules" if len(mods) == 2 else f"the {mods[0]} module"


def verdict(checks, stages=(), design=None) -> Verdict:
    """The :class:`Verdict` of a run: ``checks`` (dicts or typed checks), ``stages`` (run.json
    ``stages`` dicts: name, ok, error), ``design`` (the BraceDesign, optional: its recorded
    catalogue suggestions and diagnosis name the fix)."""
    checks = list(checks)
    failed_stage = next((s for s in stages if not s.get("ok", True)), None)
    if failed_stage is not None and failed_stage.get("name") in ("fit", "optimise", "export"):
        err = str(failed_stage.get("error", "")).rstrip(".")
        head = f"Not printable: the {failed_stage['name']} step failed - {err}."
        problems, fixes = [f"the {failed_stage['name']} step failed"], ["fix the input the error names and run again"]
        # a design was made (export failed): what it cannot do still matters to the next run
        rest = [c for c in checks if not str(check_field(c, "name", "")).startswith("stage ")]
        if failed_stage.get("name") == "export" and any(not check_field(c, "passed") for c in rest):
            design_v = verdict(rest + [{"name": "printable parts", "passed": True}], (), design)
            if design_v.problems:
                head += " The design also falls short: " + "; ".join(design_v.problems) + "."
                problems += design_v.problems
                fixes += design_v.fixes
        return Verdict("fail", head, tuple(problems), tuple(dict.fromkeys(fixes)))
    kit_checks = [c for c in checks if check_field(c, "name") in _KIT_CHECKS]
    kit_bad = [c for c in kit_checks if not bool(check_field(c, "passed"))]
    bad = [c for c in checks if not bool(check_field(c, "passed")) and c not in kit_bad]
    if not kit_checks:
        return Verdict("fail", "Not printable: no kit was built - see the steps below.",
                       ("no printable kit",), ("run the export step",))
    if not bad and not kit_bad:
        return Verdict("pass", "Printable and meets the prescription.")
    problems: list[str] = []
    short: list[str] = []
    fixes: list[str] = []
    # 1. task space: worst module first, in one clause
    reach = []
    for c in bad:
        for m in MODULE_NAMES:
            if check_field(c, "name") == f"{m} module task space":
                d = str(check_field(c, "detail", ""))
                pct = re.search(r"reaches (\d+)%", d)
                reach.append((int(pct.group(1)) if pct else 0, m, d))
    reach.sort()
    if reach:
        head = f"the {reach[0][1]} module reaches only {reach[0][0]} %"
        rest = "".join(f" (the {m} module {p} %)" for p, m, _ in reach[1:])
        problems.append(head + rest + " of the prescribed corrective motion")
        for p, m, d in reach:
            s_fix, f_fix = _task_fix(design, m, d)
            short.append(s_fix)
            fixes.append(f_fix)
    # 2. module-level clearances, grouped over the modules
    for key, (problem, fix) in _MODULE_PROBLEMS.items():
        mods = [m for m in MODULE_NAMES if any(check_field(c, "name") == f"{m} module {key}" for c in bad)]
        if mods:
            problems.append(f"{problem} ({_module_list(mods)})")
            fixes.append(fix)
            short.append(fix)
    # 3. everything else by name
    known = {f"{m} module {k}" for m in MODULE_NAMES for k in ("task space", *_MODULE_PROBLEMS)}
    for c in bad:
        name = str(check_field(c, "name", ""))
        if name in known or (name == "prescription" and reach):   # said by the task-space clause
            continue
        detail = str(check_field(c, "detail", ""))
        if name == "legs of the two modules":
            p, f = ("actuators of the lower and upper modules collide",
                    "re-run the optimisation (the two modules' legs must stay apart)")
        elif name == "ring clearance":
            p, f = "a ring sits closer to the trunk than asked", "re-fit the rings with more clearance"
        elif name == "prescription":
            prov = _wide_prov(design)
            f = best_fix(prov) if prov is not None else None
            p = "a prescribed mode is not reached in full"
            f = (f"{_fix_phrase(f)}, which was evaluated to meet it" if f is not None
                 else "see the reach table in section 2")
        elif name.startswith("simulat") or name.startswith("MuJoCo"):
            p, f = (f"in simulation the actuators do not follow the test motion ({detail})",
                    "use a faster actuator, or a slower correction")
        elif name.startswith("stage "):
            p, f = f"the {name[6:]} step failed ({detail})", "see that step's error below"
        else:
            p, f = f"{name} fails ({detail})", "see the checks below"
        if p not in problems:
            problems.append(p)
            fixes.append(f)
            short.append(f)
    if kit_bad:
        kp = [_kit_problem(c) for c in kit_bad]
        kf = [_KIT_CHECKS[check_field(c, "name")] for c in kit_bad]
        more = " (all steps below)" if problems else ""
        sentence = (f"Not printable: {'; '.join(kp)}" + (f"; also {'; '.join(problems)}" if problems else "")
                    + f" - to fix: {kf[0]}{more}.")
        return Verdict("fail", sentence, tuple(kp + problems), tuple(dict.fromkeys(kf + fixes)))
    more = " (all steps below)" if len(fixes) > 1 else ""
    sentence = "Printable, but " + "; ".join(problems) + f" - to fix: {short[0]}{more}."
    return Verdict("partial", sentence, tuple(problems), tuple(dict.fromkeys(fixes)))
