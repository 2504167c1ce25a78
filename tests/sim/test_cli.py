import json

import numpy as np
import pytest

from brace_design.cli import main
from brace_design.model import to_json
from brace_design.sim import SimLog
from brace_design.sim.validation import SIM_LIMITS, home_lengths
from brace_design.stages.checks import design_checks
from brace_design.stages.options import SimulateOptions
from brace_design.stages.simulate import run_simulate


def test_simulate_cli_writes_log_and_plots(home_design, tmp_path):
    p = tmp_path / "design.json"
    p.write_text(to_json(home_design))
    out = tmp_path / "sim"
    assert main(["simulate", str(p), "--out", str(out), "--duration", "0.3", "--motion", "lateral",
                 "--amplitude", "2", "-q"]) == 0
    names = {f.name for f in out.iterdir()}
    assert {"simlog.npz", "brace.xml", "summary.json", "lengths.png", "forces.png",
            "violation.png", "rings.png"} <= names
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and s["peak_loop_violation_mm"] < 0.1
    log = SimLog.load(out / "simlog.npz")
    assert len(log.t) == 301 and np.isfinite(log.L_meas).all()
    # the stage runs from the design's home pose (closed-form IK of T_home), not mid-stroke
    np.testing.assert_allclose(log.L_true[0], home_lengths(home_design), atol=2e-4)
    # summary.json is strict JSON and carries the figures the checks judge, read back from the log
    json.loads((out / "summary.json").read_text(), parse_constant=_no_constant)
    fig = s["figures"]
    assert fig["tracking_max_mm"] == pytest.approx(
        list(np.abs(log.L_true - log.L_cmd).max(0) * 1e3), abs=2e-3)
    assert len(fig["voltage_saturated_percent"]) == 12 and fig["status"] == "ok"


def _no_constant(name):
    raise AssertionError(f"summary.json holds {name}: not strict JSON")


def test_simulate_stage_checks_fail_on_a_motion_the_actuators_cannot_follow(home_design, tmp_path):
    p = tmp_path / "design.json"
    p.write_text(to_json(home_design))
    _, summary, figures = run_simulate(p, tmp_path / "sim", SimulateOptions(
        duration_s=0.3, amplitude=3.0, freq_hz=3.0))
    checks = {c.name: c for c in design_checks(sim=figures)}
    assert checks["simulation ran to the end"].passed      # it runs, but cannot follow
    for key in ("tracking", "saturation", "speed"):
        c = checks[SIM_LIMITS[key].name]
        assert not c.passed and c.value > c.threshold and c.unit == SIM_LIMITS[key].unit, c
    # the tracking figure is the one summary.json shows (mm, worst leg)
    assert checks[SIM_LIMITS["tracking"].name].value == pytest.approx(
        max(summary["figures"]["tracking_max_mm"]), abs=1e-2)


def test_simulate_cli_bad_input_is_one_line_exit_2(home_design, tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    out = tmp_path / "sim"
    assert main(["simulate", str(bad), "--out", str(out)]) == 2
    assert "not a readable design.json" in capsys.readouterr().err
    assert not out.exists()
    p = tmp_path / "design.json"
    p.write_text(to_json(home_design))
    # at 0.5 Hz the 4 s run passes the +-40 mm peaks, beyond the stroke
    assert main(["simulate", str(p), "--out", str(out), "--motion", "legs", "--amplitude", "40",
                 "--freq", "0.5"]) == 2
    assert "outside its stroke" in capsys.readouterr().err
    assert not out.exists()


def test_the_options_accept_exactly_the_motions_the_simulation_runs():
    # stages.options keeps its own copy so that validating --motion does not import MuJoCo
    from brace_design.sim import validation
    from brace_design.stages import options

    assert options.MOTIONS == validation.MOTIONS
