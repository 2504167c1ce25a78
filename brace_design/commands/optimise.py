"""`brace-design optimise RINGS.json --out DIR`: place the anchors of both modules.

Writes (atomically) ``design.json`` (model.to_json), ``convergence.png``, ``anchors.png`` (the
joints on the three rings, top and side views) and ``metrics.txt`` (mm / deg / N, optimum beside
the symmetric baseline as ratios); prints the table. A module that cannot reach its whole task
space (scale < 1) is an error naming the failing requirement, by how much, and the catalogue
actuators that would reach it (exit 2, nothing written) unless ``--accept-partial``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import typer

_ROWS = [  # (metric suffix, label, factor, format)
    ("scale", "task-space scale reached", 1.0, "{:.3f}"),
    ("worst_inv_kappa", "worst 1/kappa(J_h)", 1.0, "{:.3f}"),
    ("gci", "GCI (mean 1/kappa)", 1.0, "{:.3f}"),
    ("min_force_capacity_N", "force capacity, weakest dir. (N)", 1.0, "{:.0f}"),
    ("min_moment_capacity_Nm", "moment capacity, weakest dir. (N m)", 1.0, "{:.1f}"),
    ("max_leg_force_N", "largest leg force for the load (N)", 1.0, "{:.1f}"),
    ("min_stroke_margin_m", "stroke margin left (mm)", 1e3, "{:.1f}"),
    ("max_bend_rad", "largest U-joint bend (deg)", float(np.rad2deg(1.0)), "{:.1f}"),
    ("min_leg_leg_margin_m", "leg-leg clearance left (mm)", 1e3, "{:.1f}"),
    ("min_torso_margin_m", "leg-torso clearance left (mm)", 1e3, "{:.1f}"),
    ("min_band_clearance_m", "actuator to ring band clearance (mm)", 1e3, "{:.1f}"),
    ("leg_length_min_m", "shortest leg (mm)", 1e3, "{:.1f}"),
    ("leg_length_max_m", "longest leg (mm)", 1e3, "{:.1f}"),
]


def metrics_table(design) -> str:
    """Plain-text table of the optimum beside the baseline (mm, deg, N at the edge)."""
    m = design.metrics
    lines = [f"{'metric':38s} {'module':6s} {'optimum':>9s} {'baseline':>9s} {'ratio':>7s}"]
    for mod in ("lower", "upper"):
        for key, label, f, fmt in _ROWS:
            v = m.get(f"{mod}.{key}")
            b = m.get(f"baseline.{mod}.{key}")
            if v is None:
                continue
            vs = fmt.format(v * f)
            bs = fmt.format(b * f) if b is not None else "-"
            # a ratio only where the baseline's value is meaningful: a zero bend at a scale-0
            # baseline (its single centre pose) would print as 1e15
            tiny = b is not None and abs(b * f) < 1e-6
            r = (f"{v / b:.2f}" if b is not None and not tiny and np.isfinite(v / b) else
                 ("inf" if tiny and key == "scale" and v > 0 else "-"))
            lines.append(f"{label:38s} {mod:6s} {vs:>9s} {bs:>9s} {r:>7s}")
        k_eq = m.get(f"{mod}.worst_inv_kappa_at_baseline_scale")
        if k_eq is not None:
            kb = m[f"baseline.{mod}.worst_inv_kappa"]
            feas = m.get(f"baseline.{mod}.feasible_at_its_scale", 1.0) > 0
            lines.append(f"{'worst 1/kappa at the baseline scale':38s} {mod:6s} {k_eq:9.3f} {kb:9.3f} "
                         f"{k_eq / kb if kb > 0 else float('inf'):7.2f}"
                         + ("" if feas else "  (baseline violates a constraint even there)"))
    cm = m.get("cross.min_leg_leg_margin_m")
    if cm is not None:
        cb = m.get("baseline.cross.min_leg_leg_margin_m")
        lines.append(f"{'leg-leg clearance between modules (mm)':38s} {'both':6s} {cm * 1e3:9.1f} "
                     f"{(f'{cb * 1e3:.1f}' if cb is not None else '-'):>9s} {'-':>7s}")
    prov = design.provenance.get("modules", {})
    for mod in ("lower", "upper"):
        p = prov.get(mod, {})
        lines.append(f"{mod} module: binding constraints: {', '.join(p.get('binding', [])) or 'none'}")
        for d in p.get("diagnosis", []):
            lines.append(f"  {d}")
        sug = p.get("actuators_reaching_scale_1")
        if sug is not None:
            ok = [s["name"] for s in sug if s["scale"] >= 1.0]
            best = ", ".join(f"{s['name']} {s['scale']:.2f}" for s in sug[:4])
            lines.append(f"  catalogue actuators reaching scale 1: {', '.join(ok) or 'none'} "
                         f"(best scales: {best})")
        for f in p.get("verification_failures", []):
            lines.append(f"  dense verification: {f['constraint']} fails at the optimiser's scale "
                         f"{p.get('claimed_scale', 1):.3f} (reported scale is the verified one)")
    lines.append(f"seed {design.seed}, objective {design.provenance.get('objective')}, "
                 f"time {m.get('optimise_time_s', float('nan')):.1f} s")
    return "\n".join(lines)


def plot_convergence(design, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    h = np.array(design.provenance["search"]["history"], float)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    if len(h):
        ax.plot(h[:, 1], -h[:, 2], "o-", ms=3)
    ax.set_xlabel("candidate layouts evaluated")
    ax.set_ylabel("objective (sum over modules of scale + 0.02 (1/kappa + [scale=1]))")
    ax.set_title("anchor search convergence (last point: polish on a finer pose set)", fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_anchors(design, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rings = design.rings
    fig, axs = plt.subplots(1, 3, figsize=(12, 4.2))
    th = np.linspace(0, 2 * np.pi, 200)
    colors = {"lower": "tab:blue", "upper": "tab:orange"}
    for ax, lvl in zip(axs, ("pelvic", "mid", "upper")):
        r = rings[lvl]
        pin = r.point(th)
        pout = r.point(th, r.thickness)
        ax.plot(pin[:, 0] * 1e3, pin[:, 1] * 1e3, "k-", lw=1)
        ax.plot(pout[:, 0] * 1e3, pout[:, 1] * 1e3, "k-", lw=0.5)
        for k in design.provenance.get("requirements", {}).get("keepouts", []):
            if k["ring"] == lvl:
                t = np.linspace(k["centre"] - k["half_width"], k["centre"] + k["half_width"], 30)
                pk = r.point(t, r.thickness + 0.03)
                ax.plot(pk[:, 0] * 1e3, pk[:, 1] * 1e3, "r-", lw=4, alpha=0.4)
        for mt in design.mounts:
            if mt.ring != lvl:
                continue
            for j in mt.joints:
                ax.plot(j.p_R[0] * 1e3, j.p_R[1] * 1e3, "o", color=colors[j.module], ms=6)
            ax.annotate(mt.name.split("_")[-1], (mt.joints[0].p_R[0] * 1e3, mt.joints[0].p_R[1] * 1e3),
                        fontsize=7, xytext=(3, 3), textcoords="offset points")
        ax.set_aspect("equal")
        ax.set_title(f"{lvl} ring (x right, y anterior, mm); red = keep-out", fontsize=9)
        ax.grid(alpha=0.3)
    axs[0].plot([], [], "o", color="tab:blue", label="lower module joints")
    axs[0].plot([], [], "o", color="tab:orange", label="upper module joints")
    axs[0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def torso_field(rings, rings_path: Path, scan: Optional[Path], no_scan: bool, limits):
    """The trunk the leg-torso clearance is checked against: the scan the rings were fitted to
    (``scan``, or the file recorded in rings.json when it is found with the same sha256, looked up
    as given and beside rings.json), or with ``no_scan`` the ring surrogate.
    Returns (TrunkDistanceField or None, a one-line note for the user)."""
    from ..anchors.requirements import scan_trunk_distance
    from ..scans.distance import ScanMismatch, scan_in_patient_frame

    if no_scan:
        return None, "ring surrogate (--no-scan): the trunk between rings is interpolated"
    src = rings.source or {}
    if scan is None:
        rec = src.get("file")
        cands = [Path(rec), Path(rings_path).parent / Path(rec).name] if rec else []
        found = [c for c in cands if c.is_file()]
        if not found:
            return None, (f"ring surrogate: the scan {rec or '(not recorded)'} was not found; pass "
                          "--scan FILE to check the clearance against the scan itself")
        try:  # scan_in_patient_frame checks the sha256 (one read and hash, not two)
            patient_scan = scan_in_patient_frame(found[0], src)
        except ScanMismatch:
            return None, (f"ring surrogate: {found[0]} has changed since the rings were fitted; "
                          "pass --scan FILE (the scan that was fitted)")
        scan = found[0]
    else:
        patient_scan = scan_in_patient_frame(scan, src)
    field = scan_trunk_distance(patient_scan, rings, limits)
    extra = f"; {field.notes[0]}" if field.notes else ""
    return field, f"scan {Path(scan).name} ({field.describe()}){extra}"


def run_optimise(rings_path: Path, out: Path, *, actuator: Optional[str] = None,
                 actuator_upper: Optional[str] = None, seed: int = 0, budget: float = 1.0,
                 objective: str = "lex", separate_mounts: bool = False, asymmetric: bool = False,
                 hole_pitch_mm: Optional[float] = None, stroke_margin_mm: float = 2.0,
                 leg_margin_mm: float = 3.0, torso_margin_mm: float = 5.0,
                 band_margin_mm: Optional[float] = None, min_inv_kappa: Optional[float] = None,
                 bend_limit_deg: float = 40.0, no_keepouts: bool = False,
                 accept_partial: bool = False, suggest: bool = True, threads: int = 2,
                 scan: Optional[Path] = None, no_scan: bool = False,
                 quiet: bool = False, console=None):
    """The command's body as a function (CLI, pipeline, tests). Returns the BraceDesign."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from .. import model
    from ..anchors.layout import LayoutOptions
    from ..anchors.optimise import optimise_anchors
    from ..anchors.requirements import Requirements
    from ..errors import DesignError
    from ..io import atomic_output_dir, atomic_write_text, read_model

    console = console or Console(highlight=False)
    rings = read_model(rings_path, model.RingSet)
    req = Requirements(stroke_margin=stroke_margin_mm / 1e3, leg_margin=leg_margin_mm / 1e3,
                       torso_margin=torso_margin_mm / 1e3,
                       band_margin=None if band_margin_mm is None else band_margin_mm / 1e3,
                       min_inv_kappa=min_inv_kappa,
                       bend_limit=np.deg2rad(bend_limit_deg),
                       **({"keepouts": ()} if no_keepouts else {}))
    field, note = torso_field(rings, rings_path, scan, no_scan, req.limits)
    if field is not None:
        import dataclasses
        req = dataclasses.replace(req, surface_distance=field)
    if not quiet:
        console.print(f"leg-torso clearance: {note}")
    lay = LayoutOptions(shared_mid=not separate_mounts, symmetric=not asymmetric,
                        hole_pitch=None if hole_pitch_mm is None else hole_pitch_mm / 1e3)
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[best]}"),
                  TimeElapsedColumn(), console=console, disable=quiet, transient=True) as prog:
        task_id = prog.add_task("optimising anchors", total=None, best="")

        def progress(stage, done, total, best):
            prog.update(task_id, description=f"{stage}", completed=done, total=total,
                        best="" if not np.isfinite(best) else f"objective {best:.4f}")

        design = optimise_anchors(rings, actuator, load=None, actuator_upper=actuator_upper,
                                  requirements=req, layout=lay, objective=objective, seed=seed,
                                  budget=budget, threads=threads, progress=progress,
                                  suggest_actuators=suggest)
    table = metrics_table(design)
    short = [m for m in ("lower", "upper") if design.metrics[f"{m}.scale"] < 1.0]
    if short and not accept_partial:
        msgs = []
        for m in short:
            p = design.provenance["modules"][m]
            first = p["diagnosis"][0] if p["diagnosis"] else f"{m} module misses its task space"
            sug = [s["name"] for s in p.get("actuators_reaching_scale_1", []) if s["scale"] >= 1.0]
            msgs.append(f"{first}; largest feasible scale {design.metrics[f'{m}.scale']:.2f}"
                        + (f"; reaches scale 1 with {', '.join(sug)}" if sug else
                           "; no catalogue actuator reaches scale 1"))
        if not quiet:
            console.print(table)
        raise DesignError(" | ".join(msgs) + " (use --actuator/--actuator-upper, a smaller task "
                          "space, or --accept-partial to write the best partial design)")
    with atomic_output_dir(out) as tmp:
        atomic_write_text(tmp / "design.json", model.to_json(design))
        atomic_write_text(tmp / "metrics.txt", table + "\n")
        plot_convergence(design, tmp / "convergence.png")
        plot_anchors(design, tmp / "anchors.png")
    if not quiet:
        console.print(table)
        console.print(f"wrote {out}/design.json, metrics.txt, convergence.png, anchors.png")
    return design


def register(app: typer.Typer) -> None:
    @app.command("optimise")
    def optimise_cmd(
        rings: Path = typer.Argument(..., help="rings.json from brace-design fit"),
        out: Path = typer.Option(..., "--out", "-o", help="Output folder (written atomically)"),
        actuator: Optional[str] = typer.Option(None, "--actuator", help="Catalogue actuator for "
                                               "both modules (default L16-50-150)"),
        actuator_upper: Optional[str] = typer.Option(None, "--actuator-upper", help="Actuator "
                                                     "for the upper module if different"),
        seed: int = typer.Option(0, "--seed", help="Random seed (the run is deterministic)"),
        budget: float = typer.Option(1.0, "--budget", help="Search effort (1 ~ 40 s on 2 cores)"),
        objective: str = typer.Option("lex", "--objective", help="lex (scale, then worst "
                                      "1/kappa) | gci | force"),
        separate_mounts: bool = typer.Option(False, "--separate-mounts", help="24 mounting "
                                             "parts instead of 18 (no shared middle mounts)"),
        asymmetric: bool = typer.Option(False, "--asymmetric", help="No sagittal mirror symmetry"),
        hole_pitch_mm: Optional[float] = typer.Option(None, "--hole-pitch-mm", help="Discrete "
                                                      "holes at this pitch along the rings"),
        stroke_margin_mm: float = typer.Option(2.0, "--stroke-margin-mm"),
        leg_margin_mm: float = typer.Option(3.0, "--leg-margin-mm"),
        torso_margin_mm: float = typer.Option(5.0, "--torso-margin-mm"),
        band_margin_mm: Optional[float] = typer.Option(None, "--band-margin-mm", help="Enforce "
                                                       "this actuator-body to ring-band clearance "
                                                       "(default: reported, not enforced)"),
        bend_limit_deg: float = typer.Option(40.0, "--bend-limit-deg"),
        no_keepouts: bool = typer.Option(False, "--no-keepouts", help="Drop the default arm and "
                                         "anterior-opening keep-outs"),
        accept_partial: bool = typer.Option(False, "--accept-partial", help="Write the design "
                                            "even if a module reaches scale < 1"),
        no_suggest: bool = typer.Option(False, "--no-suggest", help="Skip the catalogue search "
                                        "for modules short of scale 1 (faster)"),
        min_inv_kappa: Optional[float] = typer.Option(None, "--min-inv-kappa", help="Require "
                                                      "worst 1/kappa(J_h) >= this at every pose "
                                                      "(default: no floor)"),
        scan: Optional[Path] = typer.Option(None, "--scan", help="The scan the rings were fitted "
                                            "to, for the leg-torso clearance (default: the file "
                                            "recorded in rings.json, if found unchanged)"),
        no_scan: bool = typer.Option(False, "--no-scan", help="Check leg-torso clearance against "
                                     "the ring surrogate instead of the scan"),
        quiet: bool = typer.Option(False, "--quiet", "-q"),
    ) -> None:
        """Optimise anchor-hole placement on fitted rings -> design.json + plots + metrics table."""
        run_optimise(rings, out, actuator=actuator, actuator_upper=actuator_upper, seed=seed,
                     budget=budget, objective=objective, separate_mounts=separate_mounts,
                     asymmetric=asymmetric, hole_pitch_mm=hole_pitch_mm,
                     stroke_margin_mm=stroke_margin_mm, leg_margin_mm=leg_margin_mm,
                     torso_margin_mm=torso_margin_mm, band_margin_mm=band_margin_mm,
                     min_inv_kappa=min_inv_kappa,
                     bend_limit_deg=bend_limit_deg,
                     no_keepouts=no_keepouts, accept_partial=accept_partial,
                     suggest=not no_suggest, scan=scan, no_scan=no_scan, quiet=quiet)
