"""The one list of pass/fail checks of a design, from typed results.

``run.json``, the report (and later ``view --check`` and the viewer's readout) all show
:func:`design_checks`' list, so they cannot disagree. Each :class:`~brace_design.results.Check`
carries the measured value, the threshold and the unit; the detail line says what was measured,
in mm / % / dimensionless at the user's edge.
"""

from __future__ import annotations

import math

from .. import defaults as D
from ..actuator_body import outline_for
from ..actuators import catalogue
from ..anchors.requirements import BAND_MARGIN
from ..results import MODULES, Check, DesignMetrics, KitSummary, Provenance, RingClearance

#: the task space the scale refers to when a design has no prescription (TaskSpace defaults)
_TASK = "x, y +-20 mm, z +-10 mm, rx, ry +-6 deg, rz +-10 deg"


def ring_checks(rings: tuple[RingClearance, ...]) -> list[Check]:
    """Trunk-ring clearance of the worst ring, against the clearance asked minus the fitter's
    tolerance (:data:`brace_design.defaults.RING_CLEARANCE_TOL`)."""
    if not rings:
        return []
    worst = min(rings, key=lambda r: r.min_clearance_m - r.asked_clearance_m)
    need = worst.asked_clearance_m - D.RING_CLEARANCE_TOL
    return [Check.measured(
        "ring clearance", worst.min_clearance_m * 1e3, need * 1e3, "mm",
        f"smallest trunk-ring clearance {worst.min_clearance_m * 1e3:.2f} mm at the {worst.level} "
        f"ring (asked {worst.asked_clearance_m * 1e3:.1f} mm, tolerance "
        f"{D.RING_CLEARANCE_TOL * 1e3:.1f} mm)", subject=worst.level)]


def design_metric_checks(met: DesignMetrics, prov: Provenance, body_diameter_m: dict) -> list[Check]:
    """Task space, leg-torso and actuator-ring clearance, conditioning per module, and the
    clearance between the two modules' legs. body_diameter_m: {module: actuator body diameter}."""
    out: list[Check] = []
    against = "the scan" if prov.torso_model == "scan" else "the ring surrogate (no scan)"
    torso_req = prov.torso_margin_m if math.isfinite(prov.torso_margin_m) else D.TORSO_MARGIN
    leg_req = prov.leg_margin_m if math.isfinite(prov.leg_margin_m) else D.LEG_MARGIN
    for m in MODULES:
        mm = met.module(m)
        act = prov.actuator_lower if m == "lower" else prov.actuator_upper
        required = prov.required(m) or _TASK
        detail = (f"{m} module ({act}) reaches {100 * mm.scale:.0f}% of the required task space "
                  f"({required})")
        if prov.reach(m):
            detail += "; reach per mode and axis: " + "; ".join(prov.reach(m))
        if mm.scale < 1.0 and not prov.wide:
            # the wider search chose the actuator itself: its fixes are in prescription_checks
            sug = prov.suggestions(m)
            detail += ("; catalogue actuators that reach 100%: " + ", ".join(sug) if sug
                       else "; no catalogue actuator reaches 100%")
        out.append(Check.measured(f"{m} module task space", 100 * mm.scale, 100.0, "%", detail,
                                  subject=m))
        out.append(Check.measured(
            f"{m} module leg-torso clearance", (torso_req + mm.min_torso_margin_m) * 1e3,
            torso_req * 1e3, "mm",
            f"closest actuator body {(torso_req + mm.min_torso_margin_m) * 1e3:.1f} mm from the "
            f"trunk (required {torso_req * 1e3:.0f} mm), checked against {against} over the "
            "reached task space", subject=m))
        if math.isfinite(mm.min_band_clearance_m):
            band_req = getattr(prov, "band_margin_m", math.nan)
            band_req = band_req if math.isfinite(band_req) else BAND_MARGIN
            out.append(Check.measured(
                f"{m} module actuator-ring clearance", mm.min_band_clearance_m * 1e3,
                band_req * 1e3, "mm",
                f"closest actuator body {mm.min_band_clearance_m * 1e3:.1f} mm from a ring band "
                f"(required {band_req * 1e3:.0f} mm) over the reached task space; body model: "
                f"{body_model_text(act, body_diameter_m.get(m))} as capsules, the U-joint a "
                "mount holds left out against that mount's ring", subject=m))
        # strictly above the floor: a design exactly at it is on the edge of singular
        out.append(Check(f"{m} module conditioning", bool(mm.worst_inv_kappa > D.MIN_INV_KAPPA_REPORT),
                         mm.worst_inv_kappa, D.MIN_INV_KAPPA_REPORT, "",
                         f"worst-case 1/kappa(J_h) {mm.worst_inv_kappa:.3f} over the task space "
                         f"(0 = singular, 1 = isotropic; {D.MIN_INV_KAPPA_REPORT} is the floor used "
                         "here)", subject=m))
    out += prescription_checks(prov)
    cm = met.cross_min_leg_leg_margin_m
    if cm is not None:
        out.append(Check.measured(
            "legs of the two modules", (leg_req + cm) * 1e3, leg_req * 1e3, "mm",
            f"closest lower-module and upper-module actuator bodies {(leg_req + cm) * 1e3:.1f} mm "
            f"apart (required {leg_req * 1e3:.0f} mm), over every pair of their poses on the "
            "task-space boundaries at the reached scales", subject="both modules"))
    return out


def prescription_checks(prov: Provenance) -> list[Check]:
    """The prescription as a whole (met or not, with the evaluated fixes) and, for the wider
    search, the mount rules of the chosen design; nothing for a design without a prescription."""
    out: list[Check] = []
    if not math.isnan(prov.prescription_met):
        met = prov.prescription_met >= 1.0
        detail = ("both modules reach every prescribed mode at full amplitude" if met else
                  "the prescription is not met")
        if prov.wide:
            detail += (f"; actuators {prov.actuator_lower} / {prov.actuator_upper}, "
                       f"{prov.mounts} middle mounts ({prov.mounts_reason})")
            if prov.ring_moves_mm:
                detail += "; rings moved " + ", ".join(
                    f"{lvl} {v:+.0f} mm" for lvl, v in prov.ring_moves_mm.items())
        if not met:
            good = [f.what for f in prov.fixes if f.met]
            rest = [f"{f.what} (reaches {'/'.join(f'{100 * s:.0f}%' for s in f.scale)})"
                    for f in prov.fixes if not f.met]
            if good:
                detail += "; evaluated fixes that meet it: " + "; ".join(good)
            elif rest:
                detail += "; no evaluated fix meets it; closest: " + "; ".join(rest[:3])
            else:
                detail += "; no fix was evaluated"
        out.append(Check("prescription", met, prov.prescription_met, 1.0, "", detail,
                         subject="both modules"))
    if prov.wide and prov.mount_rules:
        out.append(Check("mount rules", prov.mount_rules == "ok", None, None, "",
                         "the chosen layout keeps every printed-mount rule (standoff, lever arm, "
                         "joint gap, bolt room, wall)" if prov.mount_rules == "ok"
                         else f"the chosen layout breaks a printed-mount rule: {prov.mount_rules}",
                         subject="both modules"))
    return out


def body_model_text(actuator_name: str, body_diameter_m: float | None = None) -> str:
    """The body model the clearance checks used for a catalogue actuator (its outline's
    segments), or the cylinder an actuator without an outline gets."""
    act = catalogue().get(actuator_name)
    if act is not None:
        return outline_for(act).describe()
    d = f"{body_diameter_m * 1e3:.0f} mm " if body_diameter_m else ""
    return f"the actuator's outline if its family has one, else a {d}cylinder between the joints"


def kit_clearance_checks(kit: KitSummary) -> list[Check]:
    """Per module: the actuator outlines against the exported ring and mount parts (manifold
    distance on the meshes, ``actuator_body.kit_clearances``); passes when no printed part is
    touched. Nothing for a summary without the measurement."""
    out: list[Check] = []
    for c in getattr(kit, "clearance", ()) or ():
        worst = min(c.ring_m, c.mount_m)
        where = (f"ring part {c.ring_part} (leg {c.ring_leg})" if c.ring_m <= c.mount_m
                 else f"mount {c.mount_part} (leg {c.mount_leg})")
        assumed = f"; outline numbers assumed: {', '.join(c.assumed)}" if c.assumed else ""
        out.append(Check.measured(
            f"{c.module} module actuator-kit clearance", worst * 1e3, 0.0, "mm",
            f"closest actuator outline {worst * 1e3:.1f} mm from the printed {where} (rings "
            f"{c.ring_m * 1e3:.1f} mm, other legs' mounts {c.mount_m * 1e3:.1f} mm; distances "
            f"beyond 30 mm not resolved), measured on the exported meshes at {c.poses} poses of "
            f"the reached task space ({100 * c.scale:.0f}%); a leg's own mounts and the U-joint "
            f"each mount holds against its ring are left out{assumed}", subject=c.module))
    return out


def kit_checks(kit: KitSummary) -> list[Check]:
    """Printable parts (every part measured watertight and thick enough, on the bed) and a
    complete kit (every leg end has its joint seat in a mount part)."""
    measured_ok = kit.parts_checked == kit.parts and kit.parts_on_bed == kit.parts and kit.parts > 0
    printable = Check(
        "printable parts", bool(measured_ok and kit.min_wall_p1_m >= kit.min_wall_m),
        float(kit.parts_checked), float(kit.parts), "parts",
        f"{kit.parts_checked} of {kit.parts} parts manifold and watertight (trimesh), "
        f"{kit.parts_on_bed} fit the print bed; thinnest 1st-percentile wall "
        f"{kit.min_wall_p1_m * 1e3:.2f} mm (minimum {kit.min_wall_m * 1e3:.1f} mm); "
        f"{kit.overlap_pairs_tested} part pairs tested for overlap", subject="kit")
    complete = Check(
        "complete kit", bool(kit.joints_carried == kit.joints_required
                             and kit.mounts == kit.mounts_in_design),
        float(kit.joints_carried), float(kit.joints_required), "joints",
        f"{kit.joints_carried} of the {kit.joints_required} leg-end joints have a seat in the "
        f"{kit.mounts} mount parts (the design lists {kit.mounts_in_design} mounts)", subject="kit")
    return [printable, complete] + kit_clearance_checks(kit)


def sim_checks(sim) -> list[Check]:
    """The simulation's pass/fail lines from its figures (a
    :class:`brace_design.sim.validation.SimFigures`): the run finished, tracking error, voltage
    saturation, force and commanded speed of the worst leg against their limits, loop closure
    (thresholds and units: ``sim.validation.SIM_LIMITS``, docs/sim.md)."""
    # imported here, not at the top: sim.validation loads MuJoCo, and the viewer's and
    # `view --check`'s design checks must not pay for it
    from ..sim.validation import sim_check_values

    return [Check(**v) for v in sim_check_values(sim)]


def design_checks(*, rings: tuple[RingClearance, ...] | None = None,
                  metrics: DesignMetrics | None = None, provenance: Provenance | None = None,
                  body_diameter_m: dict | None = None, kit: KitSummary | None = None,
                  sim=None, failed_stages: tuple = ()) -> list[Check]:
    """Every check of whatever results exist, in report order; ``sim``: the simulation's
    ``SimFigures``; ``failed_stages``: (name, error) pairs, each a failed check."""
    out: list[Check] = []
    if rings is not None:
        out += ring_checks(rings)
    if metrics is not None and provenance is not None:
        out += design_metric_checks(metrics, provenance, body_diameter_m or {})
    if kit is not None:
        out += kit_checks(kit)
    if sim is not None:
        out += sim_checks(sim)
    for name, error in failed_stages:
        out.append(Check(f"stage {name}", False, None, None, "", error, subject=name))
    return out


def checks_of_design(design) -> list[Check]:
    """The design's own checks (for ``view --check`` and the viewer): rings and metrics."""
    return design_checks(rings=RingClearance.from_rings(design.rings),
                         metrics=DesignMetrics.from_design(design),
                         provenance=Provenance.from_design(design),
                         body_diameter_m={m: design.module(m).actuator.body_diameter for m in MODULES})
