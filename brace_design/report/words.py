"""Plain words for the report and its verdict: catalogue codes with their meaning, ring moves as
"133 mm lower than fitted", the evaluated fixes of the wider search as the user would say them,
and the choice of the fix the verdict names (the smallest one evaluated to meet the
prescription - never a guess)."""

from __future__ import annotations

import math
import re

from ..results import Fix, Provenance

__all__ = ["actuator_label", "actuator_short", "rings_words", "RING_MOVE", "move_words", "plain", "fix_words", "fix_result", "fix_size",
           "best_fix", "closest_alternative", "pct"]

_L16 = re.compile(r"^L16-(\d+)-(\d+)$")


def actuator_label(name: str, short: bool = False) -> str:
    """A catalogue code in plain words: ``"L16-100-63"`` -> "the Actuonix L16 with 100 mm stroke
    and 63:1 gearbox (L16-100-63)" (``short``: "L16 with 100 mm stroke (L16-100-63)");
    ``"seed000-210"`` -> "the seed brace's Actuonix 210:1 actuator (seed000-210)" (``short``:
    without "Actuonix"); other names unchanged."""
    m = _L16.match(name)
    if m:
        return (f"L16 with {m.group(1)} mm stroke ({name})" if short else
                f"the Actuonix L16 with {m.group(1)} mm stroke and {m.group(2)}:1 gearbox ({name})")
    if name.startswith("seed000-"):
        return (f"the seed brace's {'' if short else 'Actuonix '}{name.split('-', 1)[1]}:1 "
                f"actuator ({name})")
    return name


def actuator_short(name: str) -> str:
    """:func:`actuator_label` in few words."""
    return actuator_label(name, short=True)


def pct(v) -> str:
    """A fraction as "42 %" ("-" when missing)."""
    return "-" if v is None or not math.isfinite(v) else f"{100 * v:.0f} %"


def move_words(level: str, move_mm: float, window: str = "") -> str:
    """``"pelvic ring 133 mm lower than fitted, between greater trochanter and iliac crest"``
    (``window``: the window's landmarks); ``"mid ring as fitted"`` under 0.5 mm."""
    if abs(move_mm) < 0.5:
        return f"{level} ring as fitted"
    return (f"{level} ring {abs(move_mm):.0f} mm {'lower' if move_mm < 0 else 'higher'} than fitted"
            + (f", {window}" if window else ""))


RING_MOVE = re.compile(r"\b(pelvic|mid|upper) ring ([+-]\d+(?:\.\d+)?) mm|\b(pelvic|mid|upper) ring as fitted")
_RINGS_HEAD = re.compile(r"^(?:(?:pelvic|mid|upper) ring (?:[+-]\d+(?:\.\d+)? mm|as fitted)(?:, |$))+")


def rings_words(text: str) -> str:
    """``"pelvic ring -133 mm, mid ring as fitted, upper ring -39 mm"`` -> "pelvic ring 133 mm
    lower, upper ring 39 mm lower than fitted, mid ring as fitted"."""
    moved, kept = [], []
    for m in RING_MOVE.finditer(text):
        lvl = m.group(1) or m.group(3)
        v = float(m.group(2)) if m.group(2) else 0.0
        if abs(v) >= 0.5:
            moved.append(f"{lvl} ring {abs(v):.0f} mm {'lower' if v < 0 else 'higher'}")
        else:
            kept.append(f"{lvl} ring as fitted")
    if not moved and not kept:
        return text
    return ", ".join(([", ".join(moved) + " than fitted"] if moved else []) + kept)


def plain(text: str) -> str:
    """The search's terse words for people: ring offsets as lower / higher, ``+-`` as ``±``,
    catalogue codes with their meaning, mounts with their part count; the clauses of an
    alternative design (rings, actuators, mounts) separated by "; "."""
    head = _RINGS_HEAD.match(text)
    if head:
        rest = text[head.end():].strip(", ")
        text = rings_words(head.group(0)) + ("; " + rest if rest else "")
    text = text.replace("rings as fitted, ", "rings as fitted; ").replace("+-", "±")

    def acts(m):
        a, b = m.group(1), m.group(2)
        if a == b:
            return f"{actuator_short(a)} on both modules"
        return f"{actuator_short(a)} on the lower module, {actuator_short(b)} on the upper"
    text = re.sub(r"actuators (\S+) / (\S+?)(?:, (?=\w+ mounts)|(?=;|$))",
                  lambda m: acts(m) + ("; " if m.group(0).endswith(", ") else ""), text)
    return re.sub(r"\b(shared|separate) mounts\b",
                  lambda m: f"{m.group(1)} middle mounts ({'18' if m.group(1) == 'shared' else '24'} parts)",
                  text)


def fix_words(f: Fix) -> str:
    """What the fix changes, in the user's words (no catalogue codes unexplained)."""
    return plain(f.what)


def fix_result(f: Fix) -> str:
    """What the fix reached when evaluated."""
    if f.met:
        return "meets the prescription"
    if f.kind == "alternative" and len(f.scale) == 2:
        return (f"does not meet it: lower module {pct(f.scale[0])}, upper module "
                f"{pct(f.scale[1])} of the prescribed motion")
    if f.scale:
        return f"does not meet it: reaches {pct(f.scale[0])} of the lowered motion"
    return "does not meet it"


def fix_size(f: Fix) -> int:
    """How much a fix changes (smaller first): amplitudes lowered, 'every amplitude' last."""
    if "every amplitude" in f.what:
        return 100
    return f.what.count(";") + 1


def best_fix(prov: Provenance, module: str | None = None) -> Fix | None:
    """The smallest evaluated fix that met the prescription (of ``module`` when given:
    alternatives, or amplitude changes of that module), or None."""
    met = [f for f in prov.fixes if f.met and (module is None or f.module in ("", module))]
    return min(met, key=fix_size) if met else None


def closest_alternative(prov: Provenance) -> Fix | None:
    """The other searched design (an evaluated fix of kind "alternative") whose weaker module came
    closest to the prescription, or None."""
    alts = [f for f in prov.fixes if f.kind == "alternative" and len(f.scale) == 2]
    return max(alts, key=lambda f: min(f.scale)) if alts else None
