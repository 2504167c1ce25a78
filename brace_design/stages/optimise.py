"""Optimise stage: rings -> anchor layout of both modules -> ``design.json``, below the CLI.

:func:`optimise_design` computes (no files), :func:`run_optimise` also writes ``design.json``,
``metrics.txt``, ``convergence.png`` and ``anchors.png`` atomically. The sweep worker and the
pipeline both call :func:`optimise_design`, so a case of a sweep and a ``run`` optimise alike.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path

from .. import model
from ..actuators import DEFAULT_ACTUATOR, get_actuator
from ..anchors.optimise import optimise_anchors
from ..anchors.requirements import scan_trunk_distance
from ..anchors.wide import search_limits
from ..errors import DesignError
from ..io import atomic_output_dir, atomic_write_text, read_model, resolve_named_scan
from ..model import TaskSpace
from ..report.design import metrics_table, plot_anchors, plot_convergence
from ..results import MODULES, DesignMetrics, Provenance
from ..scans.distance import ScanMismatch, scan_in_patient_frame
from .options import OptimiseOptions


@dataclasses.dataclass(frozen=True, eq=False)
class TorsoModel:
    """The trunk the leg-torso clearance is checked against.

    field: a ``scans.distance.TrunkDistanceField`` of the scan, or None for the ring surrogate.
    scan_path: the scan file used (None for the surrogate). note: one line for the user.
    scan: the scan in the rings' patient frame (``scan_in_patient_frame``; m), None for the
    surrogate: the wider search re-fits the rings from it."""

    field: object
    scan_path: Path | None
    note: str
    scan: object = None


def fixed_search_limits(o: OptimiseOptions, req):
    """The mount limits of the fixed-ring search: the printed mounts' rule set for the chosen
    actuators (``anchors.wide.search_limits``), unless ``req`` carries limits of its own."""
    acts = [get_actuator(a) if isinstance(a, str) else a
            for a in (o.actuator or DEFAULT_ACTUATOR, o.actuator_upper or o.actuator or DEFAULT_ACTUATOR)]
    return search_limits(req, acts)


def torso_model(rings: model.RingSet, rings_path: str | Path | None, options: OptimiseOptions,
                limits) -> TorsoModel:
    """The scan the rings were fitted to (``options.scan_path``, else the file the rings record,
    found by :func:`brace_design.io.resolve_named_scan` relative to ``rings_path``), or the ring
    surrogate with ``options.no_scan`` or when that scan is not found unchanged."""
    if options.no_scan:
        return TorsoModel(None, None, "ring surrogate (--no-scan): the trunk between rings is "
                                      "interpolated")
    src = rings.source or {}
    scan = options.scan_path
    if scan is None:
        if rings_path is None:
            return TorsoModel(None, None, "ring surrogate: no rings.json to find the scan from; "
                                          "pass --scan FILE")
        found = resolve_named_scan(rings_path, src)
        if found.path is None:
            return TorsoModel(None, None, f"ring surrogate: {found.how}; pass --scan FILE to check "
                                          "the clearance against the scan itself")
        scan = found.path
    try:
        patient_scan = scan_in_patient_frame(scan, src)
    except ScanMismatch:
        if options.scan_path is not None:
            raise                         # the user named it: it must be the fitted scan
        return TorsoModel(None, None, f"ring surrogate: {scan} has changed since the rings were "
                                      "fitted; pass --scan FILE (the scan that was fitted)")
    field = scan_trunk_distance(patient_scan, rings, limits)
    extra = f"; {field.notes[0]}" if field.notes else ""
    return TorsoModel(field, Path(scan), f"scan {Path(scan).name} ({field.describe()}){extra}",
                      patient_scan)


#: ``progress(stage, done, total, best_objective)`` of the anchor search
Progress = Callable[[str, int, int, float], None]


def optimise_design(rings: model.RingSet, options: OptimiseOptions | None = None, *,
                    requirements=None, scan=None,
                    progress: Progress | None = None) -> model.BraceDesign:
    """``optimise_anchors`` with the stage's options, at ``options.prescription``.

    requirements: SI Requirements (default ``options.requirements()``, the ring surrogate).
    scan: the scan in the rings' patient frame (m): with it and without ``options.fixed_rings``
    the wider search runs (ring heights in their windows, actuator per module, mount sharing;
    ``anchors.wide``), its design on the re-fitted rings; otherwise the fixed-ring search with
    ``options.actuator``. Raises DesignError when the prescription is not met unless
    ``options.accept_partial``."""
    o = options or OptimiseOptions()
    req = requirements or o.requirements()
    if scan is not None and not o.fixed_rings:
        design = optimise_anchors(rings, prescription=o.prescription, wide=o.wide(), scan=scan,
                                  requirements=req, layout=o.layout(), objective=o.objective,
                                  seed=o.seed, budget=o.budget, threads=o.threads,
                                  polish=o.polish, progress=progress)
    else:
        # the printed mounts' rule set bounds this search too, so its designs export
        req = dataclasses.replace(req, limits=fixed_search_limits(o, req))
        # a task_scale (the sweeps' axis) scales the default ellipsoid, as it always has
        scaled = o.task_scale != 1.0
        design = optimise_anchors(rings, o.actuator, actuator_upper=o.actuator_upper,
                                  task=TaskSpace(scale=o.task_scale) if scaled else None,
                                  prescription=None if scaled else o.prescription, requirements=req, layout=o.layout(),
                                  objective=o.objective, seed=o.seed, budget=o.budget,
                                  threads=o.threads, polish=o.polish, suggest_actuators=o.suggest,
                                  baseline=o.baseline, progress=progress)
    if not o.accept_partial:
        refuse_partial(design)
    return design


def refuse_partial(design: model.BraceDesign) -> None:
    """DesignError when the design does not meet its prescription (``prescription.met``; a
    design without one: a module short of scale 1), naming per short module the failing
    requirement and the scale reached, then what would make it feasible: the wider search's
    evaluated fixes, else the catalogue actuators that reach scale 1."""
    met = DesignMetrics.from_design(design)
    prov = Provenance.from_design(design)
    short = [m for m in MODULES if met.module(m).scale < 1.0]
    if prov.prescription_met >= 1.0 or (math.isnan(prov.prescription_met) and not short):
        return
    msgs = []
    for m in short:
        diag = (design.provenance.get("modules", {}).get(m, {}) or {}).get("diagnosis") or []
        first = diag[0] if diag else f"{m} module misses its task space"
        msg = f"{first}; largest feasible scale {met.module(m).scale:.2f} of {prov.required(m) or 'the task space'}"
        if not prov.wide:
            sug = prov.suggestions(m)
            msg += (f"; reaches scale 1 with {', '.join(sug)}" if sug else
                    "; no catalogue actuator reaches scale 1")
        msgs.append(msg)
    good = [f.what for f in prov.fixes if f.met]
    if prov.wide:
        msgs.append("evaluated fixes that meet the prescription: " + "; ".join(good) if good
                    else "no evaluated fix (other rings, actuators, mounts, lower amplitudes) meets it")
    raise DesignError(" | ".join(msgs) + " (use --prescription with smaller amplitudes, "
                      "--actuator, --mounts separate, wider ring windows, or --accept-partial to "
                      "write the best partial design)")


def write_design(design: model.BraceDesign, out: str | Path) -> None:
    """``out/design.json``, ``metrics.txt``, ``convergence.png``, ``anchors.png`` atomically."""
    with atomic_output_dir(out) as tmp:
        atomic_write_text(tmp / "design.json", model.to_json(design))
        atomic_write_text(tmp / "metrics.txt", metrics_table(design) + "\n")
        plot_convergence(design, tmp / "convergence.png")
        plot_anchors(design, tmp / "anchors.png")


def run_optimise(rings_path: str | Path, out: str | Path, options: OptimiseOptions | None = None,
                 *, progress: Progress | None = None,
                 note: Callable[[str], None] | None = None,
                 show: Callable[[model.BraceDesign], None] | None = None) -> model.BraceDesign:
    """Read ``rings_path``, optimise, write ``out`` (see :func:`write_design`). A module short of
    scale 1 is a DesignError (nothing written) unless ``options.accept_partial``. ``note(line)``
    receives the torso model used; ``show(design)`` is called once the design exists, before it
    is refused or written (the CLI prints its table). Returns the BraceDesign."""
    o = options or OptimiseOptions()
    rings = read_model(rings_path, model.RingSet)
    # the trunk field covers the heights the mounts may reach: build it with the limits the
    # search will use (and record), so the viewer rebuilds the very same field
    limits = fixed_search_limits(o, o.requirements()) if o.fixed_rings else o.requirements().limits
    torso = torso_model(rings, rings_path, o, limits)
    if note is not None:
        note(f"leg-torso clearance: {torso.note}")
    design = optimise_design(rings, dataclasses.replace(o, accept_partial=True),
                             requirements=o.requirements(torso.field), scan=torso.scan,
                             progress=progress)
    if show is not None:
        show(design)
    if not o.accept_partial:
        refuse_partial(design)
    write_design(design, out)
    return design
