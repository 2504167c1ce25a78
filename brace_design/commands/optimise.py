"""`brace-design optimise RINGS.json --out DIR`: place the anchors of both modules.

The typer adapter of :func:`brace_design.stages.optimise.run_optimise`. Writes (atomically)
``design.json`` (model.to_json), ``convergence.png``, ``anchors.png`` (the joints on the three
rings, top and side views) and ``metrics.txt`` (mm / deg / N, optimum beside the symmetric
baseline as ratios); prints the table. A module that cannot reach its whole task space
(scale < 1) is an error naming the failing requirement, by how much, and what was evaluated to
make it feasible (exit 2, nothing written) unless ``--accept-partial``. By default, when the
scan the rings were fitted to is found, the wider search moves the rings inside their landmark
windows and chooses the actuators and mount sharing; ``--fixed-rings`` keeps the fitted rings.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.console import Console

from .. import defaults as D
from ..progress import search_progress
from ..stages.options import MAX_BUDGET, OptimiseOptions
from .fit import MID_WINDOW, PELVIC_WINDOW, UPPER_WINDOW, windows_mm

#: the search options shared by optimise and run
PRESCRIPTION = typer.Option("default", "--prescription", metavar="NAME|FILE", help=(
    "What each module must reach: a preset (default, three-point, flexion, motion) or a "
    "TOML/JSON prescription file; amplitudes in mm and degrees. Default: default (+-20 mm x/y, "
    "+-10 mm z, +-6 deg flexion and lateral bending, +-10 deg axial rotation, three-point)."))
FIXED_RINGS = typer.Option(False, "--fixed-rings", help=(
    "Keep the fitted rings and the given actuator (the fast search). Default: when the scan is "
    "found, move the rings inside their windows, choose the actuator per module and the mount "
    "sharing (slower, feasible more often)."))
MOUNTS = typer.Option("auto", "--mounts", help=(
    "Middle mounts: auto (chosen by the result, reason reported), shared (18 parts) or separate "
    "(24 parts). Default auto; with --fixed-rings auto means shared."))
ACTUATORS_FILE = typer.Option(None, "--actuators-file", help=(
    "TOML/JSON file of extra actuators (SI fields of ActuatorSpec) the search may choose besides "
    "the catalogue."))
TOP_K = typer.Option(D.WIDE_TOP_K, "--top-k", help=(
    "Ring/actuator combinations the wider search searches in full, best screened first (1-8; "
    f"default {D.WIDE_TOP_K}). Fewer is faster and searches less of the design space."))
SEPARATE_MOUNTS = typer.Option(False, "--separate-mounts", help="Same as --mounts separate (24 "
                               "mounting parts instead of 18)")


def optimise(rings: Path, out: Path, opts: OptimiseOptions, quiet: bool = False):
    """Run the stage with the search's progress (counts and ETA, :mod:`brace_design.progress`)
    and print the metrics table."""
    from ..report.design import metrics_table
    from ..stages.optimise import run_optimise  # the optimiser: seconds of import

    console = Console(highlight=False)
    with search_progress(console, disable=quiet) as progress:
        design = run_optimise(rings, out, opts, progress=progress,
                              note=None if quiet else console.print,
                              show=None if quiet else lambda d: console.print(metrics_table(d)))
    if not quiet:
        console.print(f"wrote {out}/design.json, metrics.txt, convergence.png, anchors.png")
    return design


def register(app: typer.Typer) -> None:
    @app.command("optimise")
    def optimise_cmd(
        rings: Path = typer.Argument(..., help="rings.json from brace-design fit"),
        out: Path = typer.Option(..., "--out", "-o", help="Output folder (written atomically)"),
        actuator: Optional[str] = typer.Option(None, "--actuator", help="Catalogue actuator for "
                                               "both modules (default: chosen by the search; "
                                               "L16-50-150 with --fixed-rings)"),
        actuator_upper: Optional[str] = typer.Option(None, "--actuator-upper", help="Actuator "
                                                     "for the upper module if different"),
        seed: int = typer.Option(0, "--seed", help="Random seed (the run is deterministic)"),
        budget: float = typer.Option(1.0, "--budget", help="Search effort in (0, "
                                    f"{MAX_BUDGET:g}]; run time grows with it"),
        objective: str = typer.Option("lex", "--objective", help="lex (scale, then worst "
                                      "1/kappa) | gci | force"),
        separate_mounts: bool = SEPARATE_MOUNTS,
        prescription: str = PRESCRIPTION,
        fixed_rings: bool = FIXED_RINGS,
        pelvic_window_mm: Optional[str] = PELVIC_WINDOW,
        mid_window_mm: Optional[str] = MID_WINDOW,
        upper_window_mm: Optional[str] = UPPER_WINDOW,
        mounts: str = MOUNTS,
        actuators_file: Optional[Path] = ACTUATORS_FILE,
        top_k: int = TOP_K,
        asymmetric: bool = typer.Option(False, "--asymmetric", help="No sagittal mirror symmetry"),
        hole_pitch_mm: Optional[float] = typer.Option(None, "--hole-pitch-mm", help="Discrete "
                                                      "holes at this pitch along the rings"),
        stroke_margin_mm: float = typer.Option(D.STROKE_MARGIN * 1e3, "--stroke-margin-mm",
                                               help="Each leg stays this far inside its stroke (mm)"),
        leg_margin_mm: float = typer.Option(D.LEG_MARGIN * 1e3, "--leg-margin-mm",
                                            help="Clearance between actuator bodies (mm)"),
        torso_margin_mm: float = typer.Option(D.TORSO_MARGIN * 1e3, "--torso-margin-mm",
                                              help="Clearance between actuator bodies and the "
                                              "trunk (mm)"),
        band_margin_mm: float = typer.Option(2.0, "--band-margin-mm", help="Clearance between "
                                             "the actuator outline and every ring band (mm), "
                                             "enforced in the search"),
        bend_limit_deg: float = typer.Option(40.0, "--bend-limit-deg",
                                             help="Largest U-joint bend (deg)"),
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
        quiet: bool = typer.Option(False, "--quiet", "-q", help="No table or progress display"),
    ) -> None:
        """Optimise anchor-hole placement on fitted rings -> design.json + plots + metrics table."""
        opts = OptimiseOptions(
            actuator=actuator, actuator_upper=actuator_upper, seed=seed, budget=budget,
            objective=objective, separate_mounts=separate_mounts, asymmetric=asymmetric,
            hole_pitch_mm=hole_pitch_mm, stroke_margin_mm=stroke_margin_mm,
            leg_margin_mm=leg_margin_mm, torso_margin_mm=torso_margin_mm,
            band_margin_mm=band_margin_mm, min_inv_kappa=min_inv_kappa,
            bend_limit_deg=bend_limit_deg, no_keepouts=no_keepouts, accept_partial=accept_partial,
            suggest=not no_suggest, scan_path=scan, no_scan=no_scan, prescription=prescription,
            fixed_rings=fixed_rings, mounts=mounts, actuators_file=actuators_file, top_k=top_k,
            windows_mm=windows_mm(pelvic_window_mm, mid_window_mm, upper_window_mm))
        optimise(rings, out, opts, quiet=quiet)
