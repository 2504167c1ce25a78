"""The end-to-end run: torso scan -> rings -> optimised design -> printable kit -> validation.

``run_pipeline(scan, out, options)`` calls each stage's library function (:mod:`brace_design.stages`)
in order, each writing its own sub-folder of ``out`` atomically::

    out/1_rings/    rings.json, profile.png, section_*.png           (brace-design fit)
    out/2_design/   design.json, metrics.txt, convergence.png, anchors.png  (brace-design optimise)
    out/3_kit/      STL per part (mm), brace.3mf, bom.csv, kit.json, brace.png (brace-design export)
    out/4_sim/      simlog.npz, brace.xml, summary.json, plots        (brace-design simulate)
    out/report.html the orthotist's summary with pass/fail per check (and report.pdf, see docs/report.md)
    out/run.json    what ran: settings, per-stage input / output sha256, timings, the checks

A run is a transaction. Before a stage starts, its folder and every downstream stage's folder,
``report.html`` and ``run.json`` of an earlier run are removed (the console says which), so a
killed or failed re-run never leaves a new design beside an old kit or report. ``run.json``
records, per stage, the sha256 of every input and output file (paths relative to ``out``; the
scan keeps its own path); the report is drawn only from stages whose hashes chain (see
:func:`chained_stages`). Stages that finished keep their complete folders, a failing stage
leaves none, and ``run.json`` / ``report.html`` say which stage failed and why.
"""

from __future__ import annotations

import dataclasses
import shutil
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from rich.console import Console

from . import __version__, outdir
from . import defaults as D
from .errors import BraceDesignError
from .io import atomic_write_text, claim_output_dir, dumps_json, sha256_file
from .progress import search_progress
from .report import render_report, write_report  # noqa: F401 - pipeline.render_report stays importable
from .results import (MODULES, RUN_SCHEMA_VERSION, Check, DesignMetrics, Provenance, RingClearance,
                      StageRecord, read_run)
from .stages.checks import design_checks
from .stages.options import ExportOptions, FitOptions, OptimiseOptions, SimulateOptions

#: (stage name, folder) in run order
STAGES = (("fit", "1_rings"), ("optimise", "2_design"), ("export", "3_kit"), ("simulate", "4_sim"))
#: the file each downstream stage reads from an upstream one
_READS = {"optimise": "1_rings/rings.json", "export": "2_design/design.json",
          "simulate": "2_design/design.json"}


@dataclass(frozen=True)
class PipelineOptions:
    """Settings of a run, at the user's edge units (mm, degrees, s, Hz) as the CLI takes them.

    Validated at construction through the stage option types (:meth:`fit`, :meth:`optimise`,
    :meth:`simulate_options`): a bad value is one BraceDesignError line."""

    units: str | None = None
    up: str | None = None
    front: str | None = None
    clearance_mm: float = D.RING_CLEARANCE * 1e3
    actuator: str | None = None
    actuator_upper: str | None = None
    seed: int = 0
    budget: float = D.BUDGET
    suggest_actuators: bool = True  # fixed rings: also try the catalogue when a module misses
    prescription: Any = "default"   # preset name, file or Prescription
    fixed_rings: bool = False       # True: the fitted rings and the given actuator (fast search)
    windows_mm: dict = field(default_factory=dict)  # {level: "LO:HI" | (lo, hi)} mm
    offsets_mm: dict = field(default_factory=dict)  # {level: mm} added to the detected ring levels
    mounts: str = "auto"
    actuators_file: Any = None
    top_k: int = D.WIDE_TOP_K       # combinations the wider search searches in full
    envelope: str = "plane"
    band_width_mm: float | None = None
    simulate: bool = True
    sim_duration_s: float = D.SIM_DURATION
    sim_motion: str = D.SIM_MOTION
    sim_amplitude: float = D.SIM_AMPLITUDE
    sim_freq_hz: float | None = None   # None: within what the actuators can follow

    def __post_init__(self) -> None:
        if isinstance(self.actuators_file, Path):  # run.json records the options as JSON
            object.__setattr__(self, "actuators_file", str(self.actuators_file))
        self.fit(), self.optimise(), self.export(), self.simulate_options()

    def fit(self) -> FitOptions:
        return FitOptions(units=self.units, up=self.up, front=self.front,
                          clearance_mm=self.clearance_mm, windows_mm=self.windows_mm,
                          offsets_mm=self.offsets_mm, envelope=self.envelope,
                          band_width_mm=self.band_width_mm)

    def optimise(self, scan: Path | None = None) -> OptimiseOptions:
        # a run always writes its design (partial or not): the report says what is missing
        return OptimiseOptions(actuator=self.actuator, actuator_upper=self.actuator_upper,
                               seed=self.seed, budget=self.budget, accept_partial=True,
                               suggest=self.suggest_actuators, scan_path=scan,
                               prescription=self.prescription, fixed_rings=self.fixed_rings,
                               windows_mm=self.windows_mm, mounts=self.mounts,
                               actuators_file=self.actuators_file, top_k=self.top_k)

    def export(self) -> ExportOptions:
        return ExportOptions()

    def simulate_options(self) -> SimulateOptions:
        return SimulateOptions(duration_s=self.sim_duration_s, motion=self.sim_motion,
                               amplitude=self.sim_amplitude, freq_hz=self.sim_freq_hz, seed=self.seed)


@dataclass
class PipelineResult:
    out: Path
    stages: list[StageRecord] = field(default_factory=list)
    checks: list[Check] = field(default_factory=list)
    removed: list[str] = field(default_factory=list)   # stale outputs of an earlier run

    @property
    def ok(self) -> bool:
        return all(s.ok for s in self.stages) and all(c.passed for c in self.checks)

    @property
    def failed_stage(self) -> StageRecord | None:
        return next((s for s in self.stages if not s.ok), None)


def _rel(path: Path, out: Path) -> str:
    try:
        return path.absolute().relative_to(out.absolute()).as_posix()
    except ValueError:
        return str(path.absolute())


def folder_hashes(folder: Path, out: Path) -> dict[str, str]:
    """{path relative to ``out``: sha256} of every file under ``folder``."""
    if not folder.is_dir():
        return {}
    return {_rel(p, out): sha256_file(p) for p in sorted(folder.rglob("*")) if p.is_file()}


def invalidate_from(out: Path, stage: str, notify: Callable[[str], None] | None = None) -> list[str]:
    """Remove the folders of ``stage`` and every stage after it, and the run's report and
    record, left by an earlier run. A stage folder is deleted only when brace-design owns it (its
    ``.brace-design`` marker names that stage and it holds nothing else, see
    :mod:`brace_design.outdir`); anything else under that name is moved aside to
    ``NAME.old-STAMP`` and ``notify`` says where. Returns what was removed or moved (paths
    relative to ``out``)."""
    names = [n for n, _ in STAGES]
    removed = []
    for name, folder in STAGES[names.index(stage):]:
        p = out / folder
        if not (p.exists() or p.is_symlink()):
            continue
        if outdir.inspect_target(p, name).state in ("owned", "empty"):
            shutil.rmtree(p)
            removed.append(folder + "/")
        else:
            dest = outdir.move_aside(p, notify or outdir.stderr_notify)
            removed.append(f"{folder}/ (moved to {dest.name})")
    for f in ("report.html", "report.pdf", "run.json"):
        if (out / f).is_file():
            (out / f).unlink()
            removed.append(f)
    return removed


def chained_stages(out: Path, doc: dict) -> dict[str, str]:
    """{stage name: problem} for the stages of ``run.json`` content ``doc`` whose hashes do not
    chain; a stage chains when it finished, every output it records is on disk with the recorded
    sha256, and every input it records is the run's scan (same sha256) or the output of a stage
    before it with the same sha256. Stages not in the dict chain."""
    doc = read_run(doc)
    produced: dict[str, str] = {}
    scan = doc.get("scan") or {}
    if scan.get("path"):
        produced[str(scan["path"])] = scan.get("sha256", "")
    broken: dict[str, str] = {}
    for s in doc["stages"]:
        name = s["name"]
        if not s.get("ok"):
            broken[name] = "did not finish"
            continue
        if not s.get("outputs"):
            broken[name] = "records no output hashes"
            continue
        for rel, sha in s.get("inputs", {}).items():
            if produced.get(rel) != sha:
                broken[name] = f"input {rel} is not what the run produced"
                break
        for rel, sha in s.get("outputs", {}).items():
            p = Path(rel) if Path(rel).is_absolute() else out / rel
            if not p.is_file():
                broken.setdefault(name, f"output {rel} is missing")
            elif sha256_file(p) != sha:
                broken.setdefault(name, f"output {rel} has changed since the run (sha256)")
        if name not in broken:
            produced.update(s.get("outputs", {}))
    return broken


def run_pipeline(scan: str | Path, out: str | Path, options: PipelineOptions | None = None,
                 console: Console | None = None,
                 fit_pictures: Callable | None = None, force: bool = False,
                 patient_id: str | None = None) -> PipelineResult:
    """Run every stage on ``scan`` into ``out`` (see module doc). Returns the result with its
    checks; raises nothing for a stage failure (it is recorded), only for unusable arguments
    (and for an ``out`` brace-design does not own, see :func:`brace_design.io.claim_output_dir`;
    ``force`` moves it aside instead). fit_pictures: ``(rings, report) -> {name: PNG bytes}``
    drawn into ``1_rings`` (the CLI passes the fit command's pictures). patient_id: shown on the
    report and recorded in ``run.json`` (default: the scan's file stem)."""
    # the stage modules import their packages (seconds); a bad scan path fails before that
    o = options or PipelineOptions()
    console = console or Console(highlight=False)
    scan = Path(scan)
    if not scan.is_file():
        raise BraceDesignError(f"scan {scan} does not exist; give the path of an STL/PLY/OBJ/OFF/"
                               "GLB/3MF mesh or a PLY/XYZ point cloud")
    from .stages.export import run_export
    from .stages.fit import run_fit
    from .stages.optimise import run_optimise
    from .stages.simulate import run_simulate

    out = claim_output_dir(out, command="run", owns=("report.html", "report.pdf", "run.json"), inputs=[scan],
                           force=force, notify=console.print)
    res = PipelineResult(out=out)
    ctx: dict = {}
    started = datetime.now(timezone.utc).isoformat(timespec="seconds")
    scan_rec = {"path": str(scan.absolute()), "sha256": sha256_file(scan)}

    def stage(name: str, folder: str, inputs: list[Path], fn) -> bool:
        gone = invalidate_from(out, name, notify=console.print)
        if gone:
            res.removed += gone
            console.print(f"removed the earlier run's {', '.join(gone)} (superseded by this run)")
        ins = {(scan_rec["path"] if p == scan else _rel(p, out)): sha256_file(p) for p in inputs}
        console.rule(f"[bold]{name}")
        t = time.perf_counter()
        ok, error = False, ""
        try:
            ctx[name] = fn(out / folder)
            ok = True
        except BraceDesignError as e:
            error = str(e)
        except Exception as e:  # noqa: BLE001 - recorded and reported, never a lost run
            error = f"internal error: {type(e).__name__}: {e}"
            ctx.setdefault("tracebacks", {})[name] = traceback.format_exc()
        outs = folder_hashes(out / folder, out) if ok else {}
        res.stages.append(StageRecord(name, folder, ok, time.perf_counter() - t, error, ins, outs))
        if not ok:
            console.print(f"[red]{name} failed:[/red] {error}")
        return ok

    def optimise(d: Path):
        with search_progress(console) as tick:      # counts and ETA of the search
            return run_optimise(out / _READS["optimise"], d, o.optimise(scan), progress=tick,
                                note=console.print)

    ok = stage("fit", "1_rings", [scan],
               lambda d: run_fit(scan, d, o.fit(), pictures=fit_pictures)[0])
    ok = ok and stage("optimise", "2_design", [out / _READS["optimise"], scan], optimise)
    ok = ok and stage("export", "3_kit", [out / _READS["export"]],
                      lambda d: run_export(out / _READS["export"], d, o.export())[1])
    if ok and "export" in ctx:
        console.print(f"kit: {ctx['export'].parts} parts, {ctx['export'].mounts} mounts")
    if ok and o.simulate:
        stage("simulate", "4_sim", [out / _READS["simulate"]],
              lambda d: run_simulate(out / _READS["simulate"], d, o.simulate_options())[2])
    res.checks = _checks(ctx, res)
    _write_summary(scan_rec, o, res, ctx, started, patient_id or scan.stem)
    return res


def _checks(ctx: dict, res: PipelineResult) -> list[Check]:
    """The one check list (:func:`brace_design.stages.checks.design_checks`) of what the stages
    returned: rings, the design's typed metrics, the kit's print-check figures, the simulation."""
    design = ctx.get("optimise")
    # the wider search re-fits the rings: the design's rings are the ones that get built
    rings = design.rings if design is not None else ctx.get("fit")
    return design_checks(
        rings=RingClearance.from_rings(rings) if rings is not None else None,
        metrics=DesignMetrics.from_design(design) if design is not None else None,
        provenance=Provenance.from_design(design) if design is not None else None,
        body_diameter_m=({m: design.module(m).actuator.body_diameter for m in MODULES}
                         if design is not None else None),
        kit=ctx.get("export"), sim=ctx.get("simulate"),
        failed_stages=tuple((s.name, s.error) for s in res.stages if not s.ok))


def _rings_record(ctx: dict) -> dict | None:
    """Which rings the design is built on: ``1_rings/rings.json`` (fitted at the landmark levels)
    or, after the wider search moved them, the design's re-fitted rings in ``2_design/design.json``
    with each ring's move (mm, + up, chosen minus fitted height above the scan's lowest point)."""
    design = ctx.get("optimise")
    if design is None:
        return None
    prov = Provenance.from_design(design)
    moved = any(abs(v) > 1e-6 for v in prov.ring_moves_mm.values())
    return {"design_rings": "2_design/design.json" if moved else "1_rings/rings.json",
            "match_1_rings": not moved,
            "moves_mm": prov.ring_moves_mm,
            "note": ("the wider search moved the rings; 2_design/design.json holds the rings to "
                     "build (brace-design fit with these heights reproduces them)") if moved
                    else "the design uses the fitted rings"}


def _write_summary(scan_rec: dict, o: PipelineOptions, res: PipelineResult, ctx: dict,
                   started: str, patient_id: str) -> None:
    doc = {
        "schema_version": RUN_SCHEMA_VERSION,
        "kind": "brace-design-run",
        "brace_design_version": __version__,
        "started_utc": started,
        "finished_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "patient_id": patient_id,
        "scan": scan_rec,
        "options": dataclasses.asdict(o),
        "ok": res.ok,
        "stages": [s.to_dict() for s in res.stages],
        "checks": [c.to_dict() for c in res.checks],
        "rings": _rings_record(ctx),
        "removed_from_earlier_run": res.removed,
        "tracebacks": ctx.get("tracebacks", {}),
    }
    broken = chained_stages(res.out, doc)
    atomic_write_text(res.out / "run.json", dumps_json(doc))
    # the report is drawn only from stages whose recorded hashes chain (a run is a transaction)
    shown = {f for n, f in STAGES if n not in broken and any(s.name == n for s in res.stages)}
    write_report(res.out, doc, design=ctx.get("optimise") if "2_design" in shown else None,
                 shown=shown)
