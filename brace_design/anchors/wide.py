"""The wider design search: ring heights, actuator per module and middle-mount sharing as design
variables, against a clinical prescription.

``optimise_brace(rings, scan=..., prescription=...)``:

1. **Candidates** (``fitting.candidates``): each ring re-fitted from the scan at a few heights of
   its window, once; with no scan, the given rings only.
2. **Screening**: per module, per (lower-ring candidate, upper-ring candidate, actuator family)
   the classic symmetric layouts of a small grid (pair separation x joint heights, the module's
   own rings only) are scored by the fast path on the prescription's task space (the objective
   of ``anchors.objective``: scale, negative = violation at the centre); a family is screened
   with its strongest gear. A ring combination's score is the sum of its two modules' best.
3. **Search**: the full anchor search (``optimise_anchors``) on the ``top_k`` best
   combinations, each with shared and then separate middle mounts, at a share of the budget
   each, verified on the dense set, stopping once a design meets the prescription and exports;
   the most promising design (exports, then the summed objective) is continued once from its
   own layout when none does. The design kept is the best verified (exports first, then both
   modules at scale 1, then the summed objective); fewer parts (shared, 18) win ties.
4. **Fixes** when the prescription is not met: the alternatives that were searched (other
   rings, actuators, separate mounts) with their verified outcome, and for each short module the
   prescription with its shortest mode lowered to what the design reaches, verified on the
   design: every fix listed was run.

The returned design is re-expressed on the rings ``brace-design fit`` gives at the chosen heights
(its own patient frame), so it can be exported as if those rings had been fitted.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from ..actuators import DEFAULT_ACTUATOR, catalogue, get_actuator
from ..defaults import WIDE_TOP_K
from ..errors import DesignError, FitError, ScanError
from ..model import ActuatorSpec, BraceDesign, CorrectiveLoad, ModuleGeometry, RingSet
from ..mount_rules import MountRules, export_check
from ..prescription import MODE_WORDS, MODES, Prescription, load_prescription
from ..results import metric_key, reach_key
from .baseline import symmetric_anchors
from .fast import ModuleProblem, evaluate_chunked, objective_terms
from .objective import module_value
from .layout import LayoutOptions
from .reach import design_reach
from .requirements import (MODULE_RINGS, MountLimits, Requirements, RingSurrogate, bands_near,
                           limits_from_rules, module_wrenches, trunk_distance)
from .verify import verify_module

MODULES = ("lower", "upper")
#: share of one design's search done when ``optimise_anchors`` reports each step (progress)
_STEP_SHARE = {"start": 0.0, "polish": 0.85, "verify": 0.9, "repair": 0.95}


@dataclass(frozen=True)
class WideOptions:
    """Settings of the wider search. n_heights: candidate heights per ring window ({level: n} or
    one n); windows: {level: (z_min, z_max) m above the scan's lowest point} narrowing the
    allowed windows (a fixed ring: equal ends); actuators: the actuators the search may choose
    from (default: the catalogue); mounts: ``"auto"`` (chosen by the result), ``"shared"`` or
    ``"separate"``; top_k: ring/actuator combinations given the full search; amplitude_fixes:
    when the prescription is not met, verify the design on lowered amplitudes for the report's
    "what would make it feasible" (a few dense verifications; batch studies that do not report
    fixes turn it off)."""

    n_heights: int | dict = dataclasses.field(default_factory=lambda: {"pelvic": 3, "mid": 4, "upper": 2})
    windows: dict | None = None
    actuators: tuple | None = None
    mounts: str = "auto"
    top_k: int = WIDE_TOP_K
    amplitude_fixes: bool = True

    def check(self) -> None:
        if self.mounts not in ("auto", "shared", "separate"):
            raise DesignError(f"mounts {self.mounts!r} is not auto, shared or separate")
        if self.top_k < 1:
            raise DesignError(f"top_k must be >= 1, got {self.top_k}")


def families(actuators) -> list[tuple[ActuatorSpec, tuple]]:
    """Actuators grouped by body (closed length, stroke, joint extra, diameter): [(strongest,
    members)], the strongest screening the family."""
    fams: dict = {}
    for a in actuators:
        fams.setdefault((a.closed_length, a.stroke, a.joint_extra, a.body_diameter), []).append(a)
    return [(max(f, key=lambda a: a.max_force), tuple(f)) for f in fams.values()]


def _pick_gear(members: tuple, preferred_ratio: float) -> ActuatorSpec:
    """The family member with the preferred gear ratio (the default actuator's), else the
    strongest (force margins are verified afterwards either way)."""
    for a in members:
        if a.gear_ratio == preferred_ratio:
            return a
    return max(members, key=lambda a: a.max_force)


def _module_reachable(rings: RingSet, m: str, act: ActuatorSpec, req: Requirements) -> bool:
    """The geometric test of ``optimise.check_spacing`` for one module."""
    lim = req.limits_for((m,))
    lo, up = (rings[lvl] for lvl in MODULE_RINGS[m])
    H = lo.band_width / 2 + lim.dz_reach + up.band_width / 2 + lim.dz_reach
    gap = abs(up.p_PR[2] - lo.p_PR[2])
    rmax = max(lo.a, lo.b, up.a, up.b) + max(lo.thickness, up.thickness) + lim.standoff_max
    return (max(gap - H, 0.0) <= act.L_max - req.stroke_margin
            and np.hypot(gap + H, 2 * rmax) >= act.L_min + req.stroke_margin)


def grid_layouts(rings: RingSet, m: str, limits) -> tuple[np.ndarray, np.ndarray]:
    """Symmetric layouts of module m for the screen: pair separation 12-48 deg x the joint heights
    of the module's two rings (mid-band, the band edge facing the other ring, beyond it),
    standoff 12 mm. Returns anchors A (K, 6, 3), B (K, 6, 3) in the module's ring frames."""
    lo_lvl, up_lvl = MODULE_RINGS[m]
    lo, up = rings[lo_lvl], rings[up_lvl]
    H_lo, H_up = lo.band_width / 2 + limits.dz_reach, up.band_width / 2 + limits.dz_reach
    stand = float(np.clip(0.012, limits.standoff_min, limits.standoff_max))
    A, B = [], []
    for dlo in (lo.band_width / 2, 0.0, -H_lo):
        for dup in (-up.band_width / 2, 0.0, H_up):
            for sep in np.deg2rad(np.arange(12.0, 49.0, 12.0)):
                # the heights of symmetric_design's keywords; only module m's joints are used
                dz = ((dlo, dup, 0.0, 0.0) if m == "lower"
                      else (0.0, dlo - limits.joint_gap, dlo, dup))
                a, b = symmetric_anchors(rings, np.deg2rad(90.0), float(sep), stand, *dz)[0][m]
                A.append(a)
                B.append(b)
    return np.stack(A), np.stack(B)


#: how much thinner than the real trunk the screen's trunk is (m)
SCREEN_SLACK = 0.015


def _slack_trunk(trunk, rings: RingSet):
    """The trunk model ``SCREEN_SLACK`` thinner, as a type the compiled kernel reads."""
    from ..scans.distance import TrunkDistanceField
    if isinstance(trunk, TrunkDistanceField):
        return dataclasses.replace(trunk, values=np.asarray(trunk.values) + np.float32(SCREEN_SLACK))
    sur = trunk if isinstance(trunk, RingSurrogate) else trunk_distance(rings)
    return dataclasses.replace(sur, aa=np.maximum(sur.aa - SCREEN_SLACK, 1e-3),
                               bb=np.maximum(sur.bb - SCREEN_SLACK, 1e-3))


def module_grid_value(rings: RingSet, m: str, act: ActuatorSpec, task, load: CorrectiveLoad,
                      req: Requirements, seed: int = 0, layouts=None, threads: int = 2,
                      screen_trunk=None) -> float:
    """Best fast-path module value ``S + lam (1/kappa + [S >= 1])`` (S < 0: violation at the
    centre) against a trunk ``SCREEN_SLACK`` thinner, over the symmetric layouts of :func:`grid_layouts`
    (or ``layouts`` = (A, B) from it); ``screen_trunk``: that thinner trunk when precomputed
    (:func:`_slack_trunk`)."""
    # the screen's trunk is SCREEN_SLACK thinner than the real one: a symmetric layout nearly
    # always touches the real trunk at the task centre, which says little about what the search
    # reaches by turning the mounts around the ring, while leaving the trunk out entirely made
    # long actuators (whose legs wrap deep into the trunk) win every screen on the example
    thin = screen_trunk if screen_trunk is not None else _slack_trunk(
        req.surface_distance or trunk_distance(rings), rings)
    req = dataclasses.replace(req, surface_distance=None)
    w = module_wrenches(rings, load)[m]
    prob = ModuleProblem(rings, m, act, task, w, req, thin, load.stiffness, seed=seed
                         ).with_safety(load.safety_factor)
    A, B = layouts if layouts is not None else grid_layouts(rings, m, req.limits_for((m,)))
    parts = evaluate_chunked(lambda s: objective_terms(prob, A[s], B[s]), len(A), max(1, len(A) // 2),
                             threads)
    S = np.concatenate([p["scale"] for p in parts])
    k = np.nan_to_num(np.concatenate([p["worst_inv_kappa"] for p in parts]))
    return float(module_value(S, k).max())


#: Weight (1/m) of a ring gap's shortfall against the actuator's shortest leg in a module's
#: screened value when no screened layout is feasible (:func:`screen_value`).
SHORT_GAP_WEIGHT = 10.0


def screen_value(v: float, rings: RingSet, m: str, act: ActuatorSpec) -> float:
    """The screened value ``v`` of module m (:func:`module_grid_value`), less
    ``SHORT_GAP_WEIGHT`` x how far the ring gap falls short of the actuator's shortest leg
    when no symmetric layout is feasible (``v < 0``). Below 0 the screen's violation at the task
    centre says little about what a full search reaches: on a 10-year-old's scan the upper
    module screened -0.21 and -0.22 on ring pairs 89 and 138 mm apart, and the full search
    reached 0.18 on the first and 1.0 on the second, where the 134 mm legs need not lean."""
    if v >= 0:
        return v
    lo, up = (rings[lvl] for lvl in MODULE_RINGS[m])
    short = max(act.L_min - abs(up.p_PR[2] - lo.p_PR[2]), 0.0)
    return v - SHORT_GAP_WEIGHT * short


def search_limits(req: Requirements, actuators) -> MountLimits:
    """The mount bounds the search uses: those of the printed mounts' rule set
    (``mount_rules.MountRules`` for the actuators, via ``requirements.limits_from_rules``), unless
    the requirements carry non-default limits (the caller's choice wins)."""
    if req.limits != MountLimits():
        return req.limits
    return limits_from_rules(MountRules.for_actuator(list(actuators)))


def search_requirements(req: Requirements, a_lower: ActuatorSpec, a_upper: ActuatorSpec
                        ) -> Requirements:
    """``req`` with the mount bounds of a search for these two actuators: each module's mounts
    sized for its own actuator (``module_limits``; a shared middle mount keeps to both), or the
    caller's limits for every mount when the requirements carry non-default ones. Per module
    because the lever arm a printed mount may have falls with the force it carries: on a
    10-12-year-old's short upper gap the 45 N seed000-210 upper module reached scale 1 with its
    joints up to 35 mm beyond the band, and did not when held to the 200 N lower actuator's
    24 mm."""
    if req.limits != MountLimits() or req.module_limits is not None:
        return req
    return dataclasses.replace(req, limits=search_limits(req, (a_lower, a_upper)),
                               module_limits={"lower": search_limits(req, (a_lower,)),
                                              "upper": search_limits(req, (a_upper,))})


def mount_rule_check(design: BraceDesign) -> str:
    """'ok' when ``design`` will export (``mount_rules.export_check``: every mount rule with the
    real joint axes, the bolts' fit, the rings' openings and splits; no mesh booleans), else the
    one-line reason ``brace-design export`` would give."""
    r = export_check(design)
    return "ok" if r.ok else r.reason


def _value(design: BraceDesign) -> tuple[int, float]:
    """(modules at scale 1, summed objective) of a searched design."""
    met = sum(design.metrics[metric_key(m, "scale")] >= 1.0 for m in MODULES)
    v = sum(module_value(design.metrics[metric_key(m, "scale")],
                         design.metrics[metric_key(m, "worst_inv_kappa")]) for m in MODULES)
    return met, v


def _rank(run: tuple) -> tuple:
    """Order of searched (design, record) pairs: a design that exports first (a design that
    cannot be printed is no answer), then :func:`_value`."""
    d, rec = run
    return (rec["mount_rules"] == "ok",) + _value(d)


def _trunk_field(scan, cands, rings: RingSet, dz_reach: float):
    """The scan's trunk distance field over every height a leg of any candidate can reach
    (joints up to ``dz_reach`` beyond a band)."""
    from ..scans.distance import trunk_distance_field
    zs = [r.p_PR[2] for lvl in cands.rings for r in cands.rings[lvl]] + [r.p_PR[2] for r in rings]
    reach = max(r.band_width for r in rings) / 2 + dz_reach + 0.02
    return trunk_distance_field(scan, min(zs) - reach, max(zs) + reach)


def _shift_field(field, shift: np.ndarray):
    """The same field in a frame whose origin is at ``shift`` (m) of the old one."""
    return dataclasses.replace(field, origin=np.asarray(field.origin) - shift)


def optimise_brace(rings: RingSet, *, scan=None, prescription: Prescription | str | None = None,
                   options: WideOptions | None = None, load: CorrectiveLoad | None = None,
                   requirements: Requirements | None = None, layout: LayoutOptions | None = None,
                   objective: str = "lex", seed: int = 0, budget: float = 1.0, threads: int = 2,
                   polish: bool = True, progress=None) -> BraceDesign:
    """The wider search (module doc). rings: the fitted rings (their source records the fitted
    heights); scan: the scan in the rings' patient frame (``scans.distance.scan_in_patient_frame``)
    or None (rings fixed, trunk from ``requirements.surface_distance`` or the ring surrogate).
    polish: each full search ends with the compass polish on the fine pose set (``optimise_anchors``).
    Returns the best design; ``metrics`` add the per-mode reach (``anchors.reach``) and
    ``prescription.met``; ``provenance["wide"]`` holds the candidates, the screening table,
    the searched alternatives, the mount choice and its reason, and the evaluated fixes."""
    from .optimise import optimise_anchors

    t0 = time.perf_counter()
    opt = options or WideOptions()
    opt.check()
    presc = load_prescription(prescription)
    tasks = presc.tasks()
    load = load or CorrectiveLoad()
    req = requirements or Requirements()
    req.check()
    lay = layout or LayoutOptions()
    acts = tuple(opt.actuators) if opt.actuators else tuple(catalogue().values())
    pref_ratio = get_actuator(DEFAULT_ACTUATOR).gear_ratio
    tick = progress or (lambda *a: None)

    # 1. candidates
    cands = None
    if scan is not None:
        from ..fitting.candidates import candidate_rings, ring_windows
        tick("rings", 0, 1, float("nan"))
        cands = candidate_rings(scan, rings, ring_windows(rings, opt.windows), opt.n_heights)
        reach = max([req.widest_reach] + [search_requirements(req, a, a).widest_reach for a in acts])
        field = _trunk_field(scan, cands, rings, reach)
        req = dataclasses.replace(req, surface_distance=field)
        ring_opts = {lvl: cands.rings[lvl] for lvl in ("pelvic", "mid", "upper")}
    else:
        ring_opts = {lvl: (rings[lvl],) for lvl in ("pelvic", "mid", "upper")}
    t_cand = time.perf_counter() - t0

    # 2. screening per module
    fams = families(acts)
    # each family screened within the mounts its own force allows
    fam_req = [search_requirements(req, rep, rep) for rep, _ in fams]
    screen = {}
    tick("screen", 0, 1, float("nan"))
    thin = _slack_trunk(req.surface_distance, rings) if req.surface_distance is not None else None
    for m in MODULES:
        lo_lvl, up_lvl = MODULE_RINGS[m]
        for i, r_lo in enumerate(ring_opts[lo_lvl]):
            for j, r_up in enumerate(ring_opts[up_lvl]):
                if r_lo.p_PR[2] + r_lo.band_width > r_up.p_PR[2]:
                    continue
                rs = _pair_set(rings, m, r_lo, r_up)
                layouts = {}     # by mount limits: families of one force share their layouts
                for f, (rep, _) in enumerate(fams):
                    req_f = fam_req[f]
                    if not _module_reachable(rs, m, rep, req_f):
                        continue
                    lim = req_f.limits_for((m,))
                    if lim not in layouts:
                        layouts[lim] = grid_layouts(rs, m, lim)
                    v = module_grid_value(rs, m, rep, tasks[m], load, req_f, seed, layouts[lim],
                                          threads, thin)
                    screen[(m, i, j, f)] = screen_value(v, rs, m, rep)
    t_screen = time.perf_counter() - t0 - t_cand
    combos = []
    n = {lvl: len(ring_opts[lvl]) for lvl in ring_opts}
    for p in range(n["pelvic"]):
        for k in range(n["mid"]):
            for u in range(n["upper"]):
                lo_v = [(v, f) for (m, i, j, f), v in screen.items() if m == "lower" and i == p and j == k]
                up_v = [(v, f) for (m, i, j, f), v in screen.items() if m == "upper" and i == k and j == u]
                combos += [(combo_rank(vl, vu), p, k, u, fl, fu) for vl, fl in lo_v for vu, fu in up_v]
    if not combos:
        raise DesignError("no ring heights and catalogue actuator can span the rings; widen the ring "
                          "windows or add an actuator of a fitting length")
    combos.sort(key=lambda c: c[0], reverse=True)
    top = _diverse_top(combos, opt.top_k)

    # 3. full searches
    runs = []
    n_sep = min(len(top), 2) if opt.mounts == "auto" else 0
    # + 1: continuing the most promising design when none meets the prescription
    n_runs = len(top) + n_sep + 1
    b_run = budget / n_runs

    def run(c, shared: bool, run_seed: int, starts=None):
        _, p, k, u, fl, fu = c
        rs = RingSet(ring_opts["pelvic"][p], ring_opts["mid"][k], ring_opts["upper"][u], rings.source)
        a_lo = _pick_gear(fams[fl][1], pref_ratio)
        a_up = _pick_gear(fams[fu][1], pref_ratio)
        ts = time.perf_counter()
        rules = MountRules.for_actuator([a_lo, a_up])
        req_run = search_requirements(req, a_lo, a_up)
        k_run = len(runs)

        def inner(stage, d_done, d_total, best):
            # this search's own steps as a fraction of one design: the display counts
            # designs and estimates the time left from the rate
            f = _STEP_SHARE.get(stage, 0.0)
            if stage == "search" and d_total:
                f = 0.1 + 0.7 * min(d_done / d_total, 1.0)
            tick("search", k_run + f, n_runs, best)

        d = optimise_anchors(rs, a_lo, tasks["lower"], load, task_upper=tasks["upper"],
                             actuator_upper=a_up, requirements=req_run,
                             layout=dataclasses.replace(lay, shared_mid=shared), objective=objective,
                             seed=run_seed, budget=b_run, threads=threads, polish=polish,
                             suggest_actuators=False, baseline=starts is None, starts=starts,
                             mount_rules=rules,
                             progress=inner)
        rec = {"rings": _combo_words(cands, p, k, u), "ring_index": [p, k, u],
               "top_index": top.index(c),
               "actuators": [a_lo.name, a_up.name], "mounts": "shared" if shared else "separate",
               "scale": [d.metrics[metric_key(m, "scale")] for m in MODULES],
               "worst_inv_kappa": [d.metrics[metric_key(m, "worst_inv_kappa")] for m in MODULES],
               "mount_rules": mount_rule_check(d), "seed": run_seed,
               "continued": starts is not None,
               "seconds": time.perf_counter() - ts}
        runs.append((d, rec))
        return d

    def done_ok(r) -> bool:                    # meets the prescription and exports
        return _rank(r)[:2] == (True, 2)

    # shared then separate mounts per combination, best screened first, stopping as soon as a
    # design meets the prescription and exports
    plan = []
    for ci, c in enumerate(top):
        if opt.mounts in ("auto", "shared"):
            plan.append((c, True, seed + ci))
        if opt.mounts == "separate" or (opt.mounts == "auto" and ci < n_sep):
            plan.append((c, False, seed + len(top) + ci))
    best = None
    for c, shared, run_seed in plan:
        tick("search", len(runs), n_runs, float("nan"))
        run(c, shared, run_seed)
        best = max(runs, key=_rank)
        if done_ok(best):
            break
    # the design continued at the end is the most promising one: exports, then the summed
    # objective (~ the sum of both scales), not the modules already met (on the example a
    # 1.0 / 0.16 design ranked above 0.92 / 0.71 by that, and its continuation reached 0.16)
    promising = max(runs, key=lambda r: (r[1]["mount_rules"] == "ok", _value(r[0])[1]))
    if not done_ok(best):
        # the searches are short and their outcome noisy; continuing one from its own layout (a
        # fresh seed, no baseline starts) is what closed the example's gap: its upper module
        # went from 0.81 to 1.0 in one continuation at budget 0.25
        d, rec = promising
        tick("search", len(runs), n_runs, float("nan"))
        run(top[rec["top_index"]], rec["mounts"] == "shared", seed + 2 * len(top) + 1,
            starts=[d.provenance["design_vector"]])
        best = max(runs, key=_rank)
    best_d, best_rec = best

    why = lambda r: "" if r[1]["mount_rules"] == "ok" else ", does not export"  # noqa: E731
    if opt.mounts != "auto":
        mount_reason = f"{opt.mounts} middle mounts requested"
    else:
        sh = [r for r in runs if r[1]["mounts"] == "shared"]
        sp = [r for r in runs if r[1]["mounts"] == "separate"]
        if not sp:
            mount_reason = ("shared middle mounts (18 parts) already meet the prescription; separate "
                            "mounts were not needed")
        else:
            best_sep, best_shared = max(sp, key=_rank), max(sh, key=_rank)
            vs, vh = _value(best_sep[0]), _value(best_shared[0])
            if best_rec["mounts"] == "separate":
                mount_reason = (f"separate middle mounts (24 parts): modules met {vs[0]}/2, objective "
                                f"{vs[1]:.3f}{why(best_sep)}, vs shared {vh[0]}/2, {vh[1]:.3f}"
                                f"{why(best_shared)}")
            else:
                mount_reason = (f"shared middle mounts (18 parts): separate mounts reached no more "
                                f"(met {vs[0]}/2, objective {vs[1]:.3f}{why(best_sep)} vs {vh[0]}/2, "
                                f"{vh[1]:.3f}{why(best_shared)})")
    if best_rec["continued"]:
        mount_reason += "; the best design was then searched once more from its own layout"
    tick("search", n_runs, n_runs, float("nan"))
    met = _value(best_d)[0] == 2

    # 4. evaluated fixes
    fixes = []
    if not met:
        for d, rec in runs:
            if rec is best_rec:
                continue
            words = (f"{rec['rings']}, actuators {rec['actuators'][0]} / {rec['actuators'][1]}, "
                     f"{rec['mounts']} mounts" + (" (continued search)" if rec["continued"] else ""))
            fixes.append({"kind": "alternative", "what": words, "met": _value(d)[0] == 2,
                          "scale": rec["scale"], "evaluated": "full search + dense verification"})
    reach_metrics, reach_lines = design_reach(best_d, presc, req)
    if not met and opt.amplitude_fixes:
        tick("fixes", 0, 1, float("nan"))
        fixes += _amplitude_fixes(best_d, presc, reach_metrics, req, load)

    # 5. re-express on the rings fit gives at the chosen heights
    final = best_d
    heights = None
    if cands is not None:
        from ..fitting.candidates import refit
        p, k, u = best_rec["ring_index"]
        heights = {"pelvic": cands.heights["pelvic"][p], "mid": cands.heights["mid"][k],
                   "upper": cands.heights["upper"][u]}
        try:
            tick("refit", 0, 1, float("nan"))
            rs_new, shift = refit(scan, rings, heights)
        except (FitError, ScanError) as e:  # fitted once already; a failure here is a bug
            raise DesignError(f"re-fitting the chosen rings failed: {e}") from None
        final = _reframe(best_d, rs_new)
        req = dataclasses.replace(req, surface_distance=_shift_field(req.surface_distance, shift))
    metrics = dict(final.metrics)
    metrics.update(reach_metrics)
    metrics["prescription.met"] = float(met)
    metrics["optimise_time_s"] = time.perf_counter() - t0
    prov = dict(final.provenance)
    prov["prescription"] = presc.to_dict()
    prov["wide"] = {
        "candidates": None if cands is None else {
            "heights_mm": {lvl: [h * 1e3 for h in cands.heights[lvl]] for lvl in cands.heights},
            "fitted_heights_mm": {lvl: v * 1e3 for lvl, v in cands.base_heights.items()},
            "windows_mm": {lvl: [w.z_min * 1e3, w.z_max * 1e3, w.reason] for lvl, w in cands.windows.items()},
            "failed": [list(f) for f in cands.failed]},
        "chosen_heights_mm": None if heights is None else {k: v * 1e3 for k, v in heights.items()},
        "screening": [{"module": m, "rings": [i, j], "family": fams[f][0].name, "value": v}
                      for (m, i, j, f), v in sorted(screen.items(), key=lambda kv: -kv[1])],
        "searched": [rec for _, rec in runs],
        "chosen": best_rec,
        "mounts_reason": mount_reason,
        "reach_lines": reach_lines,
        "fixes": fixes,
        "timing_s": {"candidates": t_cand, "screening": t_screen,
                     "total": time.perf_counter() - t0},
    }
    return dataclasses.replace(final, metrics=metrics, provenance=prov)


def combo_rank(v_lower: float, v_upper: float) -> tuple[float, float]:
    """Sort key (larger first) of a ring/actuator combination from its two screened module
    values: the weaker module first, then the sum. Both modules must reach the prescription, so
    the weaker one decides; by the sum, an easy lower module (a value above 1 on a long pelvic
    gap) outranked the combinations whose upper module the full search could bring to scale 1:
    on a 10-year-old's scan the sum's first choice (mid ring 24 mm down) reached 0.31 for the
    upper module, the weaker-module choice (mid ring at the bottom of its window) 1.0."""
    return (min(v_lower, v_upper), v_lower + v_upper)


def _diverse_top(combos: list, k: int) -> list:
    """The ``k`` combinations (rank, p, k_mid, u, f_lo, f_up), best first, searched in full:
    each new one differs from every one taken in its middle ring or its actuator pair. The
    screen ranks ring heights and actuators only roughly (symmetric layouts, a thinner trunk: on
    the example a ring pair and actuator it ranked below its top 20 for the upper module reached
    scale 1 in a full search), so the searches are spread over distinct choices rather than spent
    on near-duplicates."""
    top = []
    for c in combos:
        if all(c[2] != t[2] or (c[4], c[5]) != (t[4], t[5]) for t in top):
            top.append(c)
        if len(top) >= k:
            break
    return top or combos[:1]


def _pair_set(rings: RingSet, m: str, r_lo, r_up) -> RingSet:
    """A ring set with module m's two rings replaced (the third kept when it stays ordered, else
    moved out of the way: it plays no part in module m's evaluation)."""
    d = {"pelvic": rings.pelvic, "mid": rings.mid, "upper": rings.upper}
    lo_lvl, up_lvl = MODULE_RINGS[m]
    d[lo_lvl], d[up_lvl] = r_lo, r_up
    if m == "lower" and not d["mid"].p_PR[2] < d["upper"].p_PR[2]:
        d["upper"] = dataclasses.replace(d["upper"], p_PR=d["mid"].p_PR + [0, 0, 0.1])
    if m == "upper" and not d["pelvic"].p_PR[2] < d["mid"].p_PR[2]:
        d["pelvic"] = dataclasses.replace(d["pelvic"], p_PR=d["mid"].p_PR - [0, 0, 0.1])
    return RingSet(**d, source=rings.source)


def _combo_words(cands, p, k, u) -> str:
    if cands is None:
        return "rings as fitted"
    parts = []
    for lvl, i in (("pelvic", p), ("mid", k), ("upper", u)):
        off = cands.offset_mm(lvl, i)
        parts.append(f"{lvl} ring {'as fitted' if abs(off) < 0.5 else f'{off:+.0f} mm'}")
    return ", ".join(parts)


def _reframe(design: BraceDesign, rs: RingSet) -> BraceDesign:
    """The design on ring set ``rs`` (the same rings in another patient frame)."""
    geoms = {m: ModuleGeometry(m, design.module(m).p_base, design.module(m).p_platform,
                               rs.T_lower_upper(m), design.module(m).actuator,
                               bend_limit=design.module(m).bend_limit) for m in MODULES}
    return dataclasses.replace(design, rings=rs, lower=geoms["lower"], upper=geoms["upper"])


def _amplitude_fixes(design: BraceDesign, presc: Prescription, reach: dict, req: Requirements,
                     load: CorrectiveLoad) -> list[dict]:
    """For each module short of the prescription: lower its least-reached mode to the amplitude
    the design reaches along it (rounded down to 0.5 mm / deg), then verify the design's module
    on the reduced prescription's task space (dense set). Up to three modes per module, least
    reached first, accumulating."""
    rings = design.rings
    trunk = req.surface_distance or trunk_distance(rings)
    w = module_wrenches(rings, load)
    out = []
    for m in MODULES:
        if design.metrics[metric_key(m, "scale")] >= 1.0:
            continue
        mp = presc.module(m)
        S = float(design.metrics[metric_key(m, "scale")])
        if S > 0:
            # the verified scale is the largest uniform reduction the dense set holds
            ex = ", ".join(f"{MODE_WORDS[md.name]} +-{max(md.amplitude) * S:.1f}" for md in mp.modes[:2])
            out.append({"kind": "lower amplitudes", "module": m,
                        "what": f"{m} module: lower every amplitude to {np.floor(S * 100):.0f} % "
                                f"(e.g. {ex})", "met": True, "scale": S,
                        "evaluated": "the design's dense verification at that scale"})
        order = sorted((reach.get(reach_key(m, md.name), 1.0), md.name) for md in mp.modes)
        p = presc
        lowered = []
        for r, name in order[:3]:
            if r >= 1.0:
                break
            md = next(x for x in mp.modes if x.name == name)
            amp = max(md.amplitude)
            new_amp = np.floor(2 * amp * r) / 2
            factor = new_amp / amp if amp > 0 else 0.0
            p = p.with_amplitude_factor(m, name, factor)
            lowered.append(f"{MODE_WORDS[name]} to {', '.join(f'{a * factor:g}' for a in md.amplitude)}"
                           f" {'/'.join(MODES[name][1])}")
            g = design.module(m)
            v = verify_module(g, p.task(m), req, trunk, w[m], load.safety_factor, 1.0, load.stiffness,
                              rings[MODULE_RINGS[m][0]].T_PR, bisect=True,
                              bands=bands_near(rings, m, req.limits_for((m,))))
            out.append({"kind": "lower amplitudes", "module": m, "what": f"{m} module: lower "
                        + "; ".join(lowered), "met": v.scale >= 1.0, "scale": v.scale,
                        "evaluated": "this design verified on the reduced prescription (dense set)"})
            if v.scale >= 1.0:
                break
    return out
