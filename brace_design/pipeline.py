"""The end-to-end run: torso scan -> rings -> optimised design -> printable kit -> validation.

``run_pipeline(scan, out, options)`` calls each stage's command function in order, each writing its
own sub-folder of ``out`` atomically::

    out/1_rings/    rings.json, profile.png, section_*.png           (brace-design fit)
    out/2_design/   design.json, metrics.txt, convergence.png, anchors.png  (brace-design optimise)
    out/3_kit/      STL per part (mm), brace.3mf, bom.csv, kit.json, brace.png (brace-design export)
    out/4_sim/      simlog.npz, brace.xml, summary.json, plots        (brace-design simulate)
    out/report.html the orthotist's summary with pass/fail per check
    out/run.json    what ran, with settings, timings, the checks and their results

Nothing is lost if a stage fails half-way: the stages that finished keep their complete folders,
the failing stage leaves none, and ``run.json`` / ``report.html`` say which stage failed and why.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__
from .errors import BraceDesignError
from .io import atomic_write_text


@dataclass(frozen=True)
class PipelineOptions:
    """Settings of a run, at the user's edge units (mm, degrees) as the CLI takes them."""

    units: str | None = None
    up: str | None = None
    front: str | None = None
    clearance_mm: float = 5.0
    actuator: str | None = None
    actuator_upper: str | None = None
    seed: int = 0
    budget: float = 1.0
    suggest_actuators: bool = True  # also try the catalogue when a module misses its task space
    simulate: bool = True
    sim_duration_s: float = 4.0
    sim_motion: str = "flexion"
    sim_amplitude: float = 3.0
    sim_freq_hz: float = 0.5


@dataclass
class StageResult:
    name: str
    folder: str
    ok: bool = False
    seconds: float = 0.0
    error: str = ""


@dataclass
class Check:
    """One pass/fail line of the report."""

    name: str
    passed: bool
    detail: str


@dataclass
class PipelineResult:
    out: Path
    stages: list[StageResult] = field(default_factory=list)
    checks: list[Check] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(s.ok for s in self.stages) and all(c.passed for c in self.checks)

    @property
    def failed_stage(self) -> StageResult | None:
        return next((s for s in self.stages if not s.ok), None)


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def run_pipeline(scan: str | Path, out: str | Path, options: PipelineOptions | None = None,
                 console=None) -> PipelineResult:
    """Run every stage on ``scan`` into ``out`` (see module doc). Returns the result with its
    checks; raises nothing for a stage failure (it is recorded), only for unusable arguments."""
    from rich.console import Console

    from .commands.fit import run_fit
    from .commands.optimise import run_optimise

    o = options or PipelineOptions()
    console = console or Console(highlight=False)
    scan = Path(scan)
    if not scan.is_file():
        raise BraceDesignError(f"scan {scan} does not exist; give the path of an STL/PLY/OBJ/OFF/"
                               "GLB/3MF mesh or a PLY/XYZ point cloud")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    res = PipelineResult(out=out)
    ctx: dict = {}

    def stage(name: str, folder: str, fn) -> bool:
        st = StageResult(name, folder)
        res.stages.append(st)
        console.rule(f"[bold]{name}")
        t = time.perf_counter()
        try:
            ctx[name] = fn(out / folder)
            st.ok = True
        except BraceDesignError as e:
            st.error = str(e)
        except Exception as e:  # noqa: BLE001 - recorded and reported, never a lost run
            st.error = f"internal error: {type(e).__name__}: {e}"
            ctx.setdefault("tracebacks", {})[name] = traceback.format_exc()
        st.seconds = time.perf_counter() - t
        if not st.ok:
            console.print(f"[red]{name} failed:[/red] {st.error}")
        return st.ok

    ok = stage("fit", "1_rings", lambda d: run_fit(
        scan, d, units=o.units, up=o.up, front=o.front, clearance_mm=o.clearance_mm,
        console=console))
    ok = ok and stage("optimise", "2_design", lambda d: run_optimise(
        out / "1_rings" / "rings.json", d, actuator=o.actuator, actuator_upper=o.actuator_upper,
        seed=o.seed, budget=o.budget, accept_partial=True, suggest=o.suggest_actuators,
        scan=scan, console=console))
    ok = ok and stage("export", "3_kit", lambda d: _export(out / "2_design" / "design.json", d,
                                                           console))
    if ok and o.simulate:
        from .commands.simulate import run_simulate
        stage("simulate", "4_sim", lambda d: run_simulate(
            out / "2_design" / "design.json", d, duration=o.sim_duration_s, motion=o.sim_motion,
            amplitude=o.sim_amplitude, freq=o.sim_freq_hz, seed=o.seed, console=console))
    res.checks = _checks(ctx, res)
    _write_summary(scan, o, res, ctx)
    return res


def _export(design_json: Path, out: Path, console):
    from .io import read_model
    from .model import BraceDesign
    from .parts import build_parts, write_kit

    design = read_model(design_json, BraceDesign)
    parts = build_parts(design)
    write_kit(design, parts, out)
    console.print(f"wrote {out}: {len(parts.rings)} ring part(s), {len(parts.mounts)} mounts; every "
                  "part passed the print checks")
    return parts


def _checks(ctx: dict, res: PipelineResult) -> list[Check]:
    """The report's pass/fail lines, from what the stages returned."""
    checks: list[Check] = []
    rings = ctx.get("fit")
    if rings is not None:
        worst = min(rings, key=lambda r: r.fit.min_clearance - r.clearance)
        checks.append(Check(
            "ring clearance", worst.fit.min_clearance >= worst.clearance - 0.5e-3,
            f"smallest trunk-ring clearance {worst.fit.min_clearance * 1e3:.2f} mm at the "
            f"{worst.level} ring (asked {worst.clearance * 1e3:.1f} mm)"))
    design = ctx.get("optimise")
    if design is not None:
        for m in ("lower", "upper"):
            s = design.metrics.get(f"{m}.scale", float("nan"))
            act = design.module(m).actuator.name
            sug = [x["name"] for x in design.provenance.get("modules", {}).get(m, {})
                   .get("actuators_reaching_scale_1", []) if x["scale"] >= 1.0]
            detail = (f"{m} module ({act}) reaches {100 * s:.0f}% of the required task space "
                      f"(x, y +-20 mm, z +-10 mm, rx, ry +-6 deg, rz +-10 deg)")
            if s < 1.0:
                detail += ("; catalogue actuators that reach 100%: " + ", ".join(sug) if sug
                           else "; no catalogue actuator reaches 100%")
            checks.append(Check(f"{m} module task space", bool(s >= 1.0), detail))
            tm = design.metrics.get(f"{m}.min_torso_margin_m")
            if tm is not None:
                model_ = design.provenance.get("requirements", {}).get("torso_model", {})
                against = ("the scan" if isinstance(model_, dict) and model_.get("sha256")
                           else "the ring surrogate (no scan)")
                req_mm = design.provenance.get("requirements", {}).get("torso_margin_m", 0.005) * 1e3
                checks.append(Check(f"{m} module leg-torso clearance", bool(tm >= 0),
                                    f"closest actuator body {req_mm + tm * 1e3:.1f} mm from the trunk "
                                    f"(required {req_mm:.0f} mm), checked against {against} over "
                                    "the reached task space"))
            bc = design.metrics.get(f"{m}.min_band_clearance_m")
            if bc is not None and np.isfinite(bc):
                checks.append(Check(f"{m} module actuator-ring clearance", bool(bc >= 0),
                                    f"closest actuator body {bc * 1e3:.1f} mm from a ring band "
                                    f"(a {design.module(m).actuator.body_diameter * 1e3:.0f} mm "
                                    "cylinder from the clevis: conservative near the "
                                    "joints, where the real actuator is narrower; if negative, "
                                    "check the printed kit)"))
            ik = design.metrics.get(f"{m}.worst_inv_kappa")
            if ik is not None:
                checks.append(Check(f"{m} module conditioning", bool(ik > 0.02),
                                    f"worst-case 1/kappa(J_h) {ik:.3f} over the task space "
                                    "(0 = singular, 1 = isotropic; 0.02 is the floor used here)"))
        cm = design.metrics.get("cross.min_leg_leg_margin_m")
        if cm is not None:
            req_mm = design.provenance.get("requirements", {}).get("leg_margin_m", 0.003) * 1e3
            checks.append(Check("legs of the two modules", bool(cm >= 0),
                                f"closest lower-module and upper-module actuator bodies {req_mm + cm * 1e3:.1f} mm "
                                f"apart (required {req_mm:.0f} mm), over every pair of their poses "
                                "on the task-space boundaries at the reached scales"))
    parts = ctx.get("export")
    if parts is not None:
        checks.append(Check("printable parts", True,
                            f"{len(parts)} parts manifold, watertight, within walls and bed, "
                            "no overlaps"))
    log = ctx.get("simulate")
    if log is not None:
        viol = float(np.nanmax(log.violation)) if len(log.violation) else float("nan")
        checks.append(Check("MuJoCo simulation", bool(log.ok),
                            f"status {log.status}; peak loop-closure violation {viol * 1e3:.3f} mm"))
    for st in res.stages:
        if not st.ok:
            checks.append(Check(f"stage {st.name}", False, st.error))
    return checks


def _write_summary(scan: Path, o: PipelineOptions, res: PipelineResult, ctx: dict) -> None:
    from .report.html import render_report

    doc = {
        "brace_design_version": __version__,
        "scan": {"path": str(scan), "sha256": _sha256(scan)},
        "options": dataclasses.asdict(o),
        "ok": res.ok,
        "stages": [dataclasses.asdict(s) for s in res.stages],
        "checks": [dataclasses.asdict(c) for c in res.checks],
        "tracebacks": ctx.get("tracebacks", {}),
    }
    atomic_write_text(res.out / "run.json", json.dumps(doc, indent=1))
    atomic_write_text(res.out / "report.html", render_report(res.out, doc))
