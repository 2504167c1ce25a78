"""The validation run starts at the design's home pose and its check fails on a motion the
actuators cannot follow."""

import numpy as np
import pytest

from brace_design.actuators import get_actuator
from brace_design.anchors.baseline import symmetric_design
from brace_design.errors import BraceDesignError
from brace_design.examples import girl_158_rings
from brace_design.kinematics import BraceKinematics
from brace_design.sim import BraceSim
from brace_design.sim.validation import (SIM_LIMITS, home_lengths, home_options, run_test_motion,
                                         sim_check_values, sim_figures)


def test_home_start_is_the_fitted_rings(home_design):
    d = home_design
    sim = BraceSim(d, home_options(d))
    L_home = home_lengths(d)
    np.testing.assert_allclose(sim.lengths, L_home, atol=1e-9)          # model built at home
    P = sim.ring_poses()
    for lvl in ("pelvic", "mid", "upper"):                                 # rings where fitted
        np.testing.assert_allclose(P[lvl], d.rings[lvl].T_PR, atol=1e-6)
    # independent: the engine's IK of the simulated ring poses = the initial leg lengths
    L_ik = BraceKinematics.from_design(d).leg_lengths(P["mid"], P["upper"])
    np.testing.assert_allclose(L_ik, sim.lengths, atol=1e-6)
    log, _ = run_test_motion(d, motion="hold", duration=0.05)
    np.testing.assert_allclose(log.L_cmd[0], L_home, atol=1e-12)
    np.testing.assert_allclose(log.ring_poses[0, 1], d.rings.mid.T_PR, atol=1e-4)


def test_home_outside_stroke_is_a_one_line_error():
    d = symmetric_design(girl_158_rings(), actuator=get_actuator("L16-50-150"))   # 150-200 mm
    with pytest.raises(BraceDesignError, match="lower leg 0 is 138.2 mm at the design's home pose"):
        home_options(d)


def test_gentle_motion_passes_and_fast_motion_fails(home_design):
    d = home_design
    slow = sim_check_values(sim_figures(run_test_motion(d, amplitude=1.0, freq=0.2, duration=0.6)[0], d))
    assert all(c["passed"] for c in slow), slow
    fast_log, _ = run_test_motion(d, amplitude=3.0, freq=3.0, duration=0.4)
    fig = sim_figures(fast_log, d)
    fast = {c["name"]: c for c in sim_check_values(fig)}
    assert fast["simulation ran to the end"]["passed"]       # it runs, but cannot follow
    for key in ("tracking", "saturation", "speed"):
        c = fast[SIM_LIMITS[key].name]
        assert not c["passed"] and c["value"] > c["threshold"], c
    # the figures against an independent reading of the log
    err = np.abs(fast_log.L_true - fast_log.L_cmd).max()
    assert fast[SIM_LIMITS["tracking"].name]["value"] == pytest.approx(err * 1e3, abs=1e-3)
    sat = (np.abs(fast_log.voltage) >= 0.999 * 12.0).mean(0).max()
    assert fast[SIM_LIMITS["saturation"].name]["value"] == pytest.approx(100 * sat, abs=1e-3)
    # commanded speed: the trajectory's own finite differences of the commanded lengths
    v = np.abs(np.diff(fast_log.L_cmd, axis=0) / np.diff(fast_log.t)[:, None]).max()
    assert fig.peak_cmd_speed.max() == pytest.approx(v, rel=2e-3)


def test_check_values_build_the_runs_typed_checks(home_design):
    from brace_design.results import Check

    d = home_design
    fig = sim_figures(run_test_motion(d, amplitude=3.0, freq=3.0, duration=0.2)[0], d)
    for v in sim_check_values(fig):
        c = Check(**v)                                  # the same fields as the run's check list
        assert Check.from_dict(c.to_dict()) == c
        if v["threshold"] is not None and v["value"] is not None:
            # the typed check's own rule gives the same verdict on the same figure
            ref = Check.measured(v["name"], v["value"], v["threshold"], v["unit"], v["detail"],
                                 sense=v["sense"])
            assert ref.passed == v["passed"], v


def test_automatic_frequency_keeps_every_leg_within_half_its_no_load_speed(home_design):
    # independent check: finite differences of the commanded lengths over one period at the
    # chosen frequency, against each leg's own actuator's no-load speed
    from brace_design.sim.reference import PoseSineTrajectory
    from brace_design.sim.validation import AUTO_SPEED_SHARE, home_lengths, test_motion_frequency
    d = home_design
    f = test_motion_frequency(d, "flexion", 3.0)
    assert 0 < f <= 0.5
    T = {m: np.asarray(d.module(m).T_home) for m in ("lower", "upper")}
    a = np.array([0, 0, 0, np.deg2rad(3.0), 0, 0])
    traj = PoseSineTrajectory(d, T, a, a, f)
    t = np.linspace(0, 1 / f, 4001)
    L = traj.lengths(t)
    v = np.abs(np.diff(L, axis=0) / np.diff(t)[:, None]).max(0)
    v0 = np.repeat([d.lower.actuator.no_load_speed, d.upper.actuator.no_load_speed], 6)
    assert np.all(v <= AUTO_SPEED_SHARE * v0 * 1.001)
    assert f == 0.5 or np.isclose((v / v0).max(), AUTO_SPEED_SHARE, rtol=0.01)
    assert np.allclose(L[0], home_lengths(d))
