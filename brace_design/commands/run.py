"""`brace-design run SCAN --out DIR`: the whole pipeline in one command (see brace_design.pipeline)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from .. import defaults as D
from ..pipeline import PipelineOptions, run_pipeline
from ..stages.options import MAX_BUDGET
from .common import FORCE_HELP
from .fit import BAND_WIDTH, ENVELOPE, MID_WINDOW, PELVIC_WINDOW, UPPER_WINDOW, _pictures, windows_mm
from .optimise import ACTUATORS_FILE, FIXED_RINGS, MOUNTS, PRESCRIPTION, SEPARATE_MOUNTS, TOP_K


def register(app: typer.Typer) -> None:
    @app.command("run")
    def run_cmd(
        scan: Path = typer.Argument(..., help="torso scan: STL, PLY, OBJ, OFF, GLB/GLTF, 3MF mesh "
                                    "or PLY/XYZ point cloud"),
        out: Path = typer.Option(..., "--out", help="run folder (one sub-folder per stage, "
                                 "report.html, run.json)"),
        units: Optional[str] = typer.Option(None, help="scan units mm|cm|m (default: detected "
                                            "from the body's size)"),
        up: Optional[str] = typer.Option(None, help="scan axis pointing up, e.g. z, y, -y "
                                         "(default: guessed from the scan's shape, refused when unsure)"),
        front: Optional[str] = typer.Option(None, help="scan axis pointing anterior, e.g. y, z "
                                            "(default: guessed from the scan's shape, refused when unsure)"),
        clearance_mm: float = typer.Option(D.RING_CLEARANCE * 1e3, help="padding clearance "
                                           "trunk -> ring (mm)"),
        actuator: Optional[str] = typer.Option(None, help="actuator of both modules (catalogue "
                                               "name, e.g. L16-50-150; default: chosen by the "
                                               "search, L16-50-150 with --fixed-rings)"),
        actuator_upper: Optional[str] = typer.Option(None, help="actuator of the upper module, "
                                                     "if different"),
        seed: int = typer.Option(0, help="random seed (recorded in design.json)"),
        budget: float = typer.Option(D.BUDGET, help=f"anchor search effort in (0, {MAX_BUDGET:g}]; "
                                     "run time grows with it"),
        prescription: str = PRESCRIPTION,
        fixed_rings: bool = FIXED_RINGS,
        pelvic_window_mm: Optional[str] = PELVIC_WINDOW,
        mid_window_mm: Optional[str] = MID_WINDOW,
        upper_window_mm: Optional[str] = UPPER_WINDOW,
        mounts: str = MOUNTS,
        separate_mounts: bool = SEPARATE_MOUNTS,
        actuators_file: Optional[Path] = ACTUATORS_FILE,
        top_k: int = TOP_K,
        envelope: str = ENVELOPE,
        band_width_mm: Optional[float] = BAND_WIDTH,
        simulate: bool = typer.Option(True, help="validate in the MuJoCo simulation"),
        patient_id: Optional[str] = typer.Option(None, "--patient-id", help="patient identifier "
                                                 "shown on the report and kept in run.json "
                                                 "(default: the scan's file name without suffix)"),
        force: bool = typer.Option(False, "--force", help=FORCE_HELP),
    ) -> None:
        """Scan -> rings -> optimised anchors -> printable kit -> simulation, with a report.

        Exit code 0 when every check passes, 3 when the run finished but a check failed (the
        report says which), 2 for bad input."""
        res = run_pipeline(scan, out, PipelineOptions(
            units=units, up=up, front=front, clearance_mm=clearance_mm, actuator=actuator,
            actuator_upper=actuator_upper, seed=seed, budget=budget, simulate=simulate,
            prescription=prescription, fixed_rings=fixed_rings,
            windows_mm=windows_mm(pelvic_window_mm, mid_window_mm, upper_window_mm),
            mounts="separate" if separate_mounts else mounts, actuators_file=actuators_file,
            top_k=top_k, envelope=envelope, band_width_mm=band_width_mm),
            fit_pictures=_pictures, force=force, patient_id=patient_id)
        typer.echo("")
        for c in res.checks:
            typer.echo(f"  {'pass' if c.passed else 'FAIL'}  {c.name}: {c.detail}")
        typer.echo(f"report: {out / 'report.html'} (and report.pdf)")
        if not res.ok:
            failed = res.failed_stage
            if failed is not None:
                typer.echo(f"stage {failed.name} failed: {failed.error}; the finished stages' "
                           f"folders are kept in {out}", err=True)
            raise typer.Exit(3)
