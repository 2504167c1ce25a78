"""`brace-design simulate DESIGN.json --out DIR`: run the brace in MuJoCo through a test motion
(the typer adapter of :func:`brace_design.stages.simulate.run_simulate`).

Writes (atomically) ``simlog.npz`` (+ ``simlog.parquet`` with pyarrow), ``brace.xml`` (the MJCF,
opens in ``python -m mujoco.viewer``), ``summary.json`` and PNG plots; prints a table in mm / N.
A diverged run still writes its (truncated) log, then exits with code 2 and says where and why.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from .. import defaults as D
from ..stages.options import MAX_SIM_DURATION, SimulateOptions
from .common import FORCE_HELP


def _table(console, s, out) -> None:
    t = Table(title=f"simulate: {s['motion']} {s['amplitude']} at {s['freq_hz']} Hz, "
                    f"{s['duration_s']:.2f} s, status {s['status']}")
    for c in ("leg", "module", "track rms (mm)", "peak |F| (N)", "peak speed (mm/s)"):
        t.add_column(c, justify="right")
    for k in range(12):
        t.add_row(str(k), "lower" if k < 6 else "upper", f"{s['tracking_rms_mm'][k]:.2f}",
                  f"{s['peak_force_N'][k]:.1f}", f"{s['peak_speed_mm_s'][k]:.2f}")
    console.print(t)
    console.print(f"peak loop-closure violation {s['peak_loop_violation_mm']:.4f} mm; voltage saturated "
                  f"{100 * s['voltage_saturated_fraction']:.0f} % of the time; written to {out}")


def register(app: typer.Typer) -> None:
    @app.command("simulate")
    def simulate_cmd(
        design: Path = typer.Argument(..., help="design.json (a BraceDesign)."),
        out: Path = typer.Option(..., "--out", "-o", help="Output folder (written atomically): "
                                 "simlog.npz/.parquet, brace.xml, summary.json, PNG plots."),
        duration: float = typer.Option(D.SIM_DURATION, "--duration", help="Simulated time (s), "
                                       f"at most {MAX_SIM_DURATION:g}."),
        motion: str = typer.Option("flexion", "--motion", help="Test motion of both modules: "
                                   "flexion, lateral, rotation (deg), sway, surge, heave (mm), "
                                   "legs (every leg, mm) or hold."),
        amplitude: float = typer.Option(3.0, "--amplitude", help="Motion amplitude (deg for "
                                        "rotations, mm for translations and legs)."),
        freq: Optional[float] = typer.Option(
            None, "--freq", help="Motion frequency (Hz). Default: the fastest at which every "
            "leg's commanded speed stays within half its actuator's no-load speed, at most 0.5 Hz."),
        mirror: bool = typer.Option(False, "--mirror", help="Upper module does the opposite motion "
                                    "(mirroring) instead of repeating it (following)."),
        rate_hz: float = typer.Option(1000.0, "--rate-hz", help="Controller rate (Hz)."),
        kp: float = typer.Option(D.SIM_KP, "--kp", help="Proportional gain (V/m) of the test controller."),
        gravity: str = typer.Option("standing", "--gravity", help="standing, supine, prone or none."),
        timestep: float = typer.Option(0.001, "--timestep", help="MuJoCo timestep (s)."),
        uncalibrated: bool = typer.Option(
            False, "--uncalibrated", help="Potentiometers as delivered (a bow of up to 2 % of the "
            "stroke) instead of calibrated at assembly (5 % of that bow left)."),
        seed: int = typer.Option(0, "--seed", help="Sensor-noise seed."),
        quiet: bool = typer.Option(False, "--quiet", "-q", help="No table."),
        force: bool = typer.Option(False, "--force", help=FORCE_HELP),
    ) -> None:
        """Simulate the brace (MuJoCo, DC-motor actuators, sensors, torso) through a test motion
        about the design's home pose."""
        from ..stages.simulate import run_simulate  # MuJoCo: seconds of import

        opts = SimulateOptions(duration_s=duration, motion=motion, amplitude=amplitude,
                               freq_hz=freq, mirror=mirror, rate_hz=rate_hz, kp=kp, seed=seed,
                               gravity=gravity, timestep_s=timestep,
                               calibrated_sensors=not uncalibrated)
        run_simulate(design, out, opts, show=None if quiet else (
            lambda s: _table(Console(highlight=False), s, out)), force=force)
