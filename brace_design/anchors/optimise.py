"""``optimise_anchors``: place the 24 leg ends on the rings (the entry point).

Pipeline: checks of the input -> the search (``pattern``: multi-start compass from the baseline
grid's layouts (``grid``), differential evolution, compass polish, on the objective of
``objective``, all on one frozen ``problem.AnchorProblem``) -> verification of each module on the
engine's dense set -> metrics, binding constraints, diagnosis of unreachable task spaces
(``diagnosis``) and optionally which catalogue actuators would reach them -> the symmetric
baseline evaluated the same way. The wider search over ring heights, actuators and mount
sharing against a prescription is ``wide.optimise_brace``.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Callable

import numpy as np

from ..actuators import DEFAULT_ACTUATOR, catalogue, get_actuator
from ..errors import DesignError
from ..prescription import load_prescription
from ..results import metric_key
from ..model import ActuatorSpec, BraceDesign, CorrectiveLoad, RingSet, TaskSpace
from .diagnosis import ModuleReport, _checks_at_scale, _claimed_poses, _failing, diagnose, module_metrics
from .fast import ModuleProblem, objective_terms
# _encode_design, baseline_for, build_design: re-exported for existing callers
from .grid import _encode_design, baseline_and_starts, baseline_for  # noqa: F401
from .layout import Layout, LayoutOptions
from .objective import LAMBDA, MODULES, OBJECTIVES, module_value
from .pattern import SEARCH, _compass, _Focused, _run_search, _separate_starts, focus_columns
from .problem import AnchorProblem, build_design  # noqa: F401
from .reach import design_reach
from .requirements import (MODULE_RINGS, Requirements, bands_near, module_wrenches, opening_keepouts,
                           torso_model_record, trunk_distance)
from .verify import verify_module
from .wide import optimise_brace


def check_spacing(rings: RingSet, actuators: dict, req: Requirements) -> None:
    """A ring pair no leg of the actuator can span, whatever the layout, is an error: the
    shortest possible joint-to-joint distance must be <= L_max and the longest >= L_min."""
    for m in MODULES:
        lim = req.limits_for((m,))
        lo, up = (rings[lvl] for lvl in MODULE_RINGS[m])
        act = actuators[m]
        H = lo.band_width / 2 + lim.dz_reach + up.band_width / 2 + lim.dz_reach
        gap = abs(up.p_PR[2] - lo.p_PR[2])
        shortest = max(gap - H, 0.0)
        rmax = max(lo.a, lo.b, up.a, up.b) + max(lo.thickness, up.thickness) + lim.standoff_max
        longest = np.hypot(gap + H, 2 * rmax)
        if shortest > act.L_max - req.stroke_margin:
            raise DesignError(
                f"{m} module: rings {gap * 1e3:.0f} mm apart, the closest joints are "
                f"{shortest * 1e3:.0f} mm apart but {act.name} reaches only "
                f"{(act.L_max - req.stroke_margin) * 1e3:.0f} mm; choose a longer actuator or "
                "move the rings closer")
        if longest < act.L_min + req.stroke_margin:
            raise DesignError(
                f"{m} module: rings {gap * 1e3:.0f} mm apart, the farthest joints are "
                f"{longest * 1e3:.0f} mm apart but {act.name} is {(act.L_min + req.stroke_margin) * 1e3:.0f} mm "
                "long retracted; choose a shorter actuator or space the rings further")


def check_task(task: TaskSpace, name: str) -> None:
    if task.kind != "poses" and not np.any(np.asarray(task.semi_axes) * task.scale > 0):
        raise DesignError(f"{name} task space is a single pose (all semi-axes zero); give it a size")


def optimise_anchors(rings: RingSet, actuator: ActuatorSpec | str | None = None,
                     task: TaskSpace | None = None, load: CorrectiveLoad | None = None, *,
                     task_upper: TaskSpace | None = None,
                     actuator_upper: ActuatorSpec | str | None = None,
                     requirements: Requirements | None = None,
                     layout: LayoutOptions | None = None, objective: str = "lex", seed: int = 0,
                     budget: float = 1.0, threads: int = 2, polish: bool = True,
                     suggest_actuators: bool = True, baseline: bool = True,
                     progress: Callable | None = None, prescription=None, wide=None,
                     scan=None, starts: list | None = None, focus: str | None = None,
                     mount_rules=None) -> BraceDesign:
    """Optimise the anchor layout of both modules on ``rings``.

    rings: the fitted rings (patient frame). actuator / actuator_upper: ActuatorSpec or catalogue
    name for the lower module / the upper module (default: the same; default actuator
    ``actuators.DEFAULT_ACTUATOR``). task / task_upper: required task space of each module
    (default ``TaskSpace()``; ``task_upper`` defaults to ``task``). load: corrective load
    (default ``CorrectiveLoad()``). requirements: margins, keep-outs, mount limits, optional scan
    surface distance. layout: shared/separate middle mounts, symmetry, hole pitch. objective:
    ``"lex"``, ``"gci"`` or ``"force"`` (see module doc). seed: the run is deterministic for a seed.
    budget: search effort (1.0 ~ 20 s on 2 cores for the example, with the compiled kernel
    warm; evaluations scale with sqrt(budget), DE generations with budget).
    threads: threads evaluating the population (the compiled kernel runs without the GIL). progress:
    ``callback(stage, done, total, best_value)``. prescription: a ``prescription.Prescription``,
    preset name or file instead of ``task`` / ``task_upper``; the design then also carries the
    per-mode and per-axis reach (``anchors.reach``) and ``prescription.met``. wide: a
    ``wide.WideOptions`` runs the wider search instead (``wide.optimise_brace``: ring heights
    from ``scan``, the scan in the rings' patient frame, actuator per module from
    ``wide.actuators`` or the catalogue, mount sharing chosen), at the prescription (default
    preset when None); ``actuator`` / ``task`` arguments are then not used and must be None.
    starts: design vectors (this layout's encoding, e.g. a previous run's
    ``provenance["design_vector"]``) the search starts from, before the baseline's; with them
    and ``baseline=False`` a run continues a previous one. focus: ``"lower"`` or ``"upper"``
    with ``starts``: only that module's joints move (``pattern.focus_columns``), the rest of the
    design stays at ``starts[0]``; for continuing a design whose other module already reaches its
    task space. mount_rules: the printed mounts' ``mount_rules.MountRules`` the search enforces
    (``objective.SEARCH_RULE_COLUMNS``), or None (the mount limits of ``requirements`` only).

    Returns a BraceDesign whose ``metrics`` (SI, names with units) hold, per module, the verified
    scale and metrics at it, the baseline's and the ratios; ``provenance`` holds the settings,
    convergence history, binding constraints, verification failures at the claimed scale,
    diagnosis of a scale < 1 and the catalogue actuators that would reach scale 1.
    """
    if wide is not None:
        if task is not None or task_upper is not None or actuator is not None or actuator_upper is not None:
            raise DesignError("the wider search chooses the actuators and takes a prescription; "
                              "pass actuators in WideOptions(actuators=...) and no task spaces")
        return optimise_brace(rings, scan=scan, prescription=prescription, options=wide, load=load,
                              requirements=requirements, layout=layout, objective=objective,
                              seed=seed, budget=budget, threads=threads, polish=polish,
                              progress=progress)
    t_start = time.perf_counter()
    req = requirements or Requirements()
    req.check()
    if mount_rules is not None:
        req = dataclasses.replace(req, keepouts=opening_keepouts(req.keepouts, rings, mount_rules))
    lay_opt = layout or LayoutOptions()
    if objective not in OBJECTIVES:
        raise DesignError(f"objective {objective!r} is not one of {', '.join(OBJECTIVES)}")
    if not budget > 0:
        raise DesignError(f"budget must be > 0, got {budget}")
    if focus is not None and (focus not in MODULES or not starts):
        raise DesignError(f"focus {focus!r}: give 'lower' or 'upper' and the design vector to "
                          "continue (starts=[...])")
    load = load or CorrectiveLoad()
    if prescription is not None:
        if task is not None or task_upper is not None:
            raise DesignError("give either a prescription or task spaces, not both")
        prescription = load_prescription(prescription)
        task, task_upper = prescription.task("lower"), prescription.task("upper")
    task = task or TaskSpace()
    tasks = {"lower": task, "upper": task_upper or task}
    for m in MODULES:
        check_task(tasks[m], m)

    def _act(a):
        if a is None:
            return get_actuator(DEFAULT_ACTUATOR)
        if isinstance(a, str):
            try:
                return get_actuator(a)
            except ValueError as e:
                raise DesignError(str(e)) from None
        return a

    act_lo = _act(actuator)
    actuators = {"lower": act_lo, "upper": _act(actuator_upper) if actuator_upper is not None else act_lo}
    check_spacing(rings, actuators, req)
    lay = Layout(rings, lay_opt, req)
    problem = AnchorProblem(rings, lay, actuators, tasks, load, req, objective, seed, threads,
                            prescription, mount_rules)

    base_design, base_params = (None, None)
    x0 = [np.asarray(x, float) for x in starts] if starts else None
    if baseline:
        base_design, base_params, base_starts = baseline_and_starts(
            rings, actuators, tasks, load, req, objective, seed, SEARCH["n_starts"])
        x0 = (x0 or []) + [_encode_design(lay, d) for d in base_starts]
        if not lay_opt.shared_mid and not starts:
            x0 = _separate_starts(problem, budget, base_starts) + x0
    x, res, history, polish_info, fine = _run_search(problem, budget, progress, x0, polish, focus)
    claimed = {m: float(np.clip(fine.terms(x[None])[m]["scale"][0], 0.0, 1.0)) for m in MODULES}
    design = problem.build(x)
    if progress is not None:
        progress("verify", 0, 1, float("nan"))
    reports = _verify_design(design, req, load, claimed)
    repair = {}
    if any(r.verification.failures for r in reports.values()):
        # Repair once: the dense poses that failed at the claimed scale become extra rays of the
        # polish problem (the fast path missed them between its rays), then polish and verify again.
        extra = {}
        for m, r in reports.items():
            v = r.verification
            c = np.asarray(tasks[m].centre)
            q0 = _claimed_poses(design.module(m), tasks[m], v.claimed_scale)
            bad = _failing(design, m, q0, req, load)
            if len(bad) and v.claimed_scale > 0:
                extra[m] = (bad - c) / v.claimed_scale
        if extra:
            if progress is not None:
                progress("repair", 0, 1, float("nan"))
            fine2 = problem.search(n_dirs=48, t_grid=(0.5, 1.0), seed=seed + 1, extra_rays=extra)
            cols = np.arange(lay.dim) if focus is None else focus_columns(lay, focus)[0]
            sub = _Focused(fine2, x, cols)
            xs2, f2, ev2 = _compass(sub.value, x[cols], lay.lower_bounds[cols], lay.upper_bounds[cols],
                                    max_evals=int(SEARCH["polish_evals"] * max(budget, 0.2) ** 0.5 / 3),
                                    step0=0.01)
            x2 = sub.full(xs2[None])[0]
            claimed2 = {m: float(np.clip(fine2.terms(x2[None])[m]["scale"][0], 0.0, 1.0)) for m in MODULES}
            design2 = problem.build(x2)
            reports2 = _verify_design(design2, req, load, claimed2)
            old_v = sum(module_value(r.verification.scale, float(r.checks_inv_min)) for r in reports.values())
            new_v = sum(module_value(r.verification.scale, float(r.checks_inv_min)) for r in reports2.values())
            repair = {"extra_rays": {m: len(e) for m, e in extra.items()}, "evals": ev2,
                      "verified_value_before": old_v, "verified_value_after": new_v}
            if new_v >= old_v:
                x, design, reports, claimed = x2, design2, reports2, claimed2
    metrics = {}
    prov_modules = {}
    for m, r in reports.items():
        metrics.update(r.metrics)
        prov_modules[m] = {"binding": r.verification.binding,
                           "claimed_scale": r.verification.claimed_scale,
                           "verification_failures": [
                               {"constraint": n, "worst_margin_SI": w, "pose": p.tolist()}
                               for n, w, p in r.verification.failures],
                           "diagnosis": r.diagnosis}
    cross = cross_module_check(design, {m: r.verification.scale for m, r in reports.items()}, req)
    metrics["cross.min_leg_leg_margin_m"] = cross["margin_m"]
    # catalogue suggestions for modules short of scale 1
    if suggest_actuators:
        for m, r in reports.items():
            if r.verification.scale < 1.0:
                if progress is not None:
                    progress("catalogue", 0, 1, float("nan"))
                prov_modules[m]["actuators_reaching_scale_1"] = suggest(
                    rings, m, actuators, tasks, load, req, lay_opt, objective, seed,
                    budget=min(0.2, budget), threads=threads, starts=[x])
    if baseline:
        base_reports = _verify_design(base_design, req, load,
                                      _fast_scales(base_design, req, load, seed))
        for m, r in base_reports.items():
            for k, v in r.metrics.items():        # the module report's own keys, "<m>.<name>"
                metrics["baseline." + k] = v
            prov_modules[m]["baseline_binding"] = r.verification.binding
        metrics["baseline.cross.min_leg_leg_margin_m"] = cross_module_check(
            base_design, {m: r.verification.scale for m, r in base_reports.items()}, req)["margin_m"]
        for m in MODULES:
            for k in ("scale", "worst_inv_kappa", "gci", "min_force_capacity_N"):
                b = metrics[metric_key(m, k, "baseline")]
                metrics[metric_key(m, k, "ratio")] = metrics[metric_key(m, k)] / b if b > 0 else float("inf")
            # the comparison at equal scale: the optimum's worst 1/kappa over the task
            # space at the baseline's verified scale (at scale 0, the centre pose), and whether
            # the baseline holds even that (a scale-0 baseline may violate a constraint at the
            # centre itself)
            rb = base_reports[m]
            s_b = rb.verification.scale
            ch = _checks_at_scale(design, m, req, load, s_b)
            k_opt = float(ch.inv_kappa.min())
            metrics[metric_key(m, "worst_inv_kappa_at_baseline_scale")] = k_opt
            metrics[metric_key(m, "feasible_at_its_scale", "baseline")] = float(
                not (rb.verification.checks.margins < 0).any())
            kb = metrics[metric_key(m, "worst_inv_kappa", "baseline")]
            metrics[metric_key(m, "worst_inv_kappa_at_equal_scale", "ratio")] = \
                k_opt / kb if kb > 0 else float("inf")
    if prescription is not None:
        reach, lines = design_reach(design, prescription, req)
        metrics.update(reach)
        metrics["prescription.met"] = float(all(metrics[metric_key(m, "scale")] >= 1.0 for m in MODULES))
        for m in MODULES:
            prov_modules[m]["reach"] = lines[m]
    metrics["optimise_time_s"] = time.perf_counter() - t_start
    provenance = {
        "stage": "anchors.optimise_anchors",
        "package": _package_version(),
        "objective": objective, "lambda": LAMBDA, "seed": seed, "budget": budget, "focus": focus,
        "mount_rules": None if mount_rules is None else mount_rules.actuator,
        "layout": dataclasses.asdict(lay_opt),
        "requirements": {"stroke_margin_m": req.stroke_margin, "bend_limit_rad": req.bend_limit,
                         "leg_margin_m": req.leg_margin, "torso_margin_m": req.torso_margin,
                         "band_margin_m": req.band_margin, "min_inv_kappa": req.min_inv_kappa,
                         "keepouts": [dataclasses.asdict(k) for k in req.keepouts],
                         "limits": dataclasses.asdict(req.limits),
                         "module_limits": None if req.module_limits is None else {
                             m: dataclasses.asdict(lim) for m, lim in req.module_limits.items()},
                         "torso_model": torso_model_record(req)},
        "actuators": {m: a.name for m, a in actuators.items()},
        "design_vector": x.tolist(), "parameter_names": lay.names,
        "search": {"generations": int(res.nit), "evaluations": int(polish_info.get("evals", 0)) + int(polish_info["de_evals"]),
                   "de_best": -float(res.fun), "polish": polish_info, "repair": repair,
                   "history": [list(h) for h in history]},
        "modules": prov_modules,
        "cross_module": cross,
        "baseline": base_params,
        "rings_source": rings.source,
    }
    if prescription is not None:
        provenance["prescription"] = prescription.to_dict()
    return dataclasses.replace(design, metrics=metrics, seed=seed, provenance=provenance)


def cross_module_check(design: BraceDesign, scales: dict, req: Requirements,
                       n_dirs: int = 16, seed: int = 1) -> dict:
    """Clearance between the lower module's and the upper module's actuator bodies (they share
    the middle ring and move independently), by the engine
    (``kinematics.interference.cross_module_leg_distances``), over every pair of a lower and an
    upper pose: each module's task centre and boundary rays (``sample_task_space`` with
    ``n_dirs`` random directions, ~90 poses) at its verified scale ``scales[m]``. Margin = axis
    distance - (both body radii + ``req.leg_margin``), as within a module. Returns
    {"margin_m", "lower_pose", "upper_pose", "legs": (lower leg, upper leg), "pose_pairs"}."""
    from ..kinematics.interference import cross_module_leg_distances
    from ..kinematics.taskspace import displaced_pose, sample_task_space
    q = {}
    for m in MODULES:
        task = design.task(m)
        c = np.asarray(task.centre)
        unit = sample_task_space(task.scaled(task.scale), n_boundary=n_dirs, n_interior=0, seed=seed)
        q[m] = np.concatenate([c[None], c + (unit - c) * max(float(scales[m]), 0.0)])
    lo, up = design.module("lower"), design.module("upper")
    d, pair = cross_module_leg_distances(lo, up, displaced_pose(lo.T_home, q["lower"]),
                                         displaced_pose(up.T_home, q["upper"]))
    need = 0.5 * (lo.actuator.body_diameter + up.actuator.body_diameter) + req.leg_margin
    i, j = np.unravel_index(int(np.argmin(d)), d.shape)
    return {"margin_m": float(d[i, j] - need), "lower_pose": q["lower"][i].tolist(),
            "upper_pose": q["upper"][j].tolist(), "legs": [int(pair[i, j, 0]), int(pair[i, j, 1])],
            "pose_pairs": int(d.size)}


def _fast_scales(design: BraceDesign, req: Requirements, load: CorrectiveLoad, seed: int) -> dict:
    """The fast path's (fine pose set) scale estimate per module of a finished design, in [0, 1],
    used as the scale the dense verification starts from."""
    rings = design.rings
    trunk = req.surface_distance or trunk_distance(rings)
    w = module_wrenches(rings, load)
    out = {}
    for m in MODULES:
        g = design.module(m)
        prob = ModuleProblem(rings, m, g.actuator, design.task(m), w[m], req, trunk, load.stiffness,
                             n_dirs=48, t_grid=(0.5, 1.0), seed=seed + 1, search_margin=0.0
                             ).with_safety(load.safety_factor)
        t = objective_terms(prob, np.asarray(g.p_base)[None], np.asarray(g.p_platform)[None])
        out[m] = float(np.clip(t["scale"][0], 0.0, 1.0))
    return out


def _package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return f"brace-design {version('brace-design')}"
    except PackageNotFoundError:
        return "brace-design (not installed)"


def _verify_design(design: BraceDesign, req: Requirements, load: CorrectiveLoad,
                   claimed: dict) -> dict[str, ModuleReport]:
    rings = design.rings
    trunk = req.surface_distance or trunk_distance(rings)
    w = module_wrenches(rings, load)
    out = {}
    for m in MODULES:
        g = design.module(m)
        T_lo = rings[MODULE_RINGS[m][0]].T_PR
        bands = bands_near(rings, m, req.limits_for((m,)))
        v = verify_module(g, design.task(m), req, trunk, w[m], load.safety_factor, claimed[m],
                          load.stiffness, T_lo, bands=bands)
        rep = ModuleReport(m, v, module_metrics(g, v, load.safety_factor))
        if v.scale < 1.0:
            rep.diagnosis = diagnose(g, design.task(m), req, trunk, w[m], load, T_lo, bands)
        out[m] = rep
    return out


def suggest(rings, module, actuators, tasks, load, req, lay_opt, objective, seed, budget=0.5,
            threads=2, starts: list | None = None) -> list[dict]:
    """Catalogue actuators with which ``module`` reaches scale 1 (verified on the dense set):
    one short search per stroke/length family with its strongest gear, then every gear ratio of
    the family is checked on that layout. Returns [{name, scale}] for all tried, best first.
    starts: design vectors the searches start from (``optimise_anchors`` passes its optimum, so
    the design's own actuator family is never suggested below what the design reached; from a
    Sobol start alone the short search found scale 0 for the upper module where the design had
    0.6, with separate mounts on the example)."""
    fams: dict = {}
    for a in catalogue().values():
        fams.setdefault((a.closed_length, a.stroke, a.joint_extra, a.body_diameter), []).append(a)
    out = []
    for fam in fams.values():
        strongest = max(fam, key=lambda a: a.max_force)
        acts = dict(actuators)
        acts[module] = strongest
        try:
            check_spacing(rings, acts, req)
        except DesignError:
            out += [{"name": a.name, "scale": 0.0} for a in fam]
            continue
        prob = AnchorProblem(rings, Layout(rings, lay_opt, req), acts, tasks, load, req, objective,
                             seed, threads)
        x, *_ , fine = _run_search(prob, budget, None, starts, True)
        for a in fam:
            d = prob.with_actuator(module, a).build(x)
            v = _verify_design(d, req, load, {m: 1.0 for m in MODULES})[module].verification
            out.append({"name": a.name, "scale": v.scale})
    out.sort(key=lambda r: -r["scale"])
    return out
