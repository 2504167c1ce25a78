"""Simulate stage: ``design.json`` -> a MuJoCo run through a test motion, below the CLI.

The run starts at the design's home pose (:func:`brace_design.sim.validation.run_test_motion`).
Writes (atomically) ``simlog.npz`` (+ ``simlog.parquet`` with pyarrow), ``brace.xml``,
``summary.json`` (strict JSON; ``figures``: tracking, saturation, force and speed per leg, see
docs/sim.md) and PNG plots. A diverged run still writes its (truncated) log, then raises
BraceDesignError saying where and why.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .. import model
from ..errors import BraceDesignError
from ..io import atomic_output_dir, atomic_write_text, check_output_dir, dumps_json, read_model
from ..report.sim import sim_plots
from ..results import SimSummary
from ..sim import SimOptions
from ..sim.options import SensorOptions
from ..sim.validation import run_test_motion, sim_figures, test_motion_frequency
from .options import SimulateOptions


def summary_of(log, o: SimulateOptions, design: model.BraceDesign) -> dict:
    """``summary.json``: the run's figures in mm / N / s (per leg where a list). A motor counts
    as saturated at a sample when its voltage is within 1 mV of its actuator's supply."""
    err = log.L_true - log.L_cmd
    supply = np.repeat([design.lower.actuator.supply_voltage, design.upper.actuator.supply_voltage], 6)
    return {"status": log.status, "stop_time_s": log.stop_time, "cause": log.cause,
            "motion": o.motion, "amplitude": o.amplitude, "freq_hz": o.freq_hz,
            "calibrated_sensors": o.calibrated_sensors,
            "duration_s": float(log.t[-1]) if len(log.t) else 0.0,
            "peak_loop_violation_mm": float(log.violation.max() * 1000),
            "tracking_rms_mm": [float(x) for x in np.sqrt((err**2).mean(0)) * 1000],
            "tracking_max_mm": float(np.abs(err).max() * 1000),
            "peak_force_N": [float(x) for x in np.abs(log.F_true).max(0)],
            "peak_speed_mm_s": [float(x) for x in np.abs(log.velocity).max(0) * 1000],
            "voltage_saturated_fraction": float((np.abs(log.voltage) >= supply - 1e-3).mean()),
            **{k: v for k, v in log.meta.items() if k in ("seed", "rate_hz", "timestep", "actuators")}}


def sim_summary(summary: dict) -> SimSummary:
    """The typed headline figures (SI) of a ``summary.json`` dict."""
    return SimSummary(status=summary["status"], duration_s=float(summary["duration_s"]),
                      peak_loop_violation_m=summary["peak_loop_violation_mm"] / 1e3,
                      tracking_max_m=summary["tracking_max_mm"] / 1e3,
                      voltage_saturated_fraction=float(summary["voltage_saturated_fraction"]))


def run_simulate(design_path: str | Path, out: str | Path, options: SimulateOptions | None = None,
                 *, show: Callable[[dict], None] | None = None, force: bool = False):
    """Simulate the design at ``design_path`` from its home pose and write ``out`` (an output
    folder brace-design owns; ``force``: move a foreign one aside, see
    :func:`brace_design.io.atomic_output_dir`). ``show(summary)`` is called once the folder is
    written, before a diverged run raises. Returns (SimLog, summary dict, SimFigures): the
    figures are what :func:`brace_design.stages.checks.sim_checks` judges."""
    o = options or SimulateOptions()
    # a refused --out costs nothing: checked before the (seconds-long) run, again when writing
    check_output_dir(out, command="simulate", force=force, inputs=[design_path])
    design = read_model(design_path, model.BraceDesign)
    if o.freq_hz is None:
        o = dataclasses.replace(o, freq_hz=test_motion_frequency(design, o.motion, o.amplitude,
                                                                 o.mirror))
    log, sim = run_test_motion(design, motion=o.motion, amplitude=o.amplitude, freq=o.freq_hz,
                               duration=o.duration_s, mirror=o.mirror, rate_hz=o.rate_hz, kp=o.kp,
                               seed=o.seed,
                               options=SimOptions(timestep=o.timestep_s, gravity=o.gravity,
                                                  sensors=SensorOptions(pot_calibrated=o.calibrated_sensors)))
    figures = sim_figures(log, design)
    summary = {**summary_of(log, o, design), "figures": figures.as_dict()}
    with atomic_output_dir(out, force=force, command="simulate", inputs=[design_path]) as tmp:
        log.save(tmp / "simlog")
        atomic_write_text(tmp / "brace.xml", sim.xml)
        atomic_write_text(tmp / "summary.json", dumps_json(summary))
        for name, data in sim_plots(log).items():
            (tmp / name).write_bytes(data)
    if show is not None:
        show(summary)
    if not log.ok:
        raise BraceDesignError(f"simulation diverged at t = {log.stop_time:.3f} s ({log.cause}); the "
                               f"log up to there is in {out}; reduce --timestep")
    return log, summary, figures
