"""The validation run of a design: a test motion about the design's **home pose**, and the figures
that say whether the actuators really followed it.

The MuJoCo model is built at the home leg lengths (inverse kinematics of each module's ``T_home``,
so the rings start exactly where they were fitted) with the torso relaxed there, and the test
motion is a sine about home. :class:`SimFigures` condenses a :class:`~brace_design.sim.SimLog` into
what a reader needs - tracking error, voltage saturation, force and speed against the actuator's
datasheet limits, loop closure - and :func:`sim_check_values` turns them into pass/fail lines with
thresholds and units (one line per limit; ``SIM_LIMITS`` says why each threshold is what it is).

SI inside; the check values are in the user's units (mm, %, N, mm/s) as labelled.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .. import defaults as D
from ..errors import BraceDesignError
from ..kinematics import leg_lengths
from ..model import MODULE_NAMES, BraceDesign
from .options import SimOptions
from .reference import HoldTrajectory, PoseSineTrajectory, ProportionalController, SineLegTrajectory
from .runner import BraceSim, SimLog, simulate

__all__ = ["MOTIONS", "SIM_LIMITS", "SimLimit", "SimFigures", "home_lengths", "home_options",
           "run_test_motion", "sim_figures", "sim_check_values", "test_motion_frequency",
           "leg_actuator_arrays"]

#: name -> (pose index, unit) of a sinusoidal motion of both modules about home.
MOTIONS = {"flexion": (3, "deg"), "lateral": (4, "deg"), "rotation": (5, "deg"),
           "sway": (0, "mm"), "surge": (1, "mm"), "heave": (2, "mm")}

#: A voltage counts as saturated at this fraction of the supply (the controller clips at 100 %).
SATURATION_LEVEL = 0.999


@dataclass(frozen=True)
class SimLimit:
    """A pass/fail threshold of the simulation check: ``value <= threshold`` passes. unit: the
    unit of value and threshold as shown; why: the reason for the number (shown in docs/sim.md)."""

    name: str
    threshold: float
    unit: str
    why: str


SIM_LIMITS = {
    "tracking": SimLimit(
        "simulated tracking error", 2.0, "mm",
        "largest |true - commanded| leg length. Beyond 2 mm on a leg the ring pose is off by about "
        "a degree and the corrective load is no longer the prescribed one. The run assumes the "
        "potentiometers calibrated at assembly (SensorOptions.pot_calibrated): the L16's is linear "
        "only to 2 % of its stroke, 2 mm on a 100 mm stroke, which uncalibrated would take the "
        "whole limit (simulate --uncalibrated shows it)"),
    "saturation": SimLimit(
        "simulated voltage saturation", 10.0, "% of the time",
        "share of the run the worst leg's motor sits at the supply voltage. Brief saturation at a "
        "reversal is normal; above 10 % the motor is running flat out most of a cycle, i.e. the "
        "motion is faster than the actuator can follow"),
    "force": SimLimit(
        "simulated actuator force", 100.0, "% of max force",
        "peak axial leg force (load cell) over the actuator's datasheet force limit (max_force): "
        "above 100 % the gearbox is asked for more than its rating"),
    "speed": SimLimit(
        "simulated commanded speed", 80.0, "% of no-load speed",
        "peak commanded leg speed over the actuator's no-load speed. A DC gear motor's speed falls "
        "linearly with load to zero at stall, so above 80 % of no-load speed it has less than 20 % "
        "of its force left to carry the brace"),
    "loop": SimLimit(
        "simulated loop closure", 0.5, "mm",
        "largest gap between a rod's top joint and its ring anchor: above 0.5 mm the simulated "
        "brace has come apart numerically and its figures mean nothing (the run is declared "
        "diverged at SimOptions.max_violation, 5 mm)"),
}


def home_lengths(design: BraceDesign) -> np.ndarray:
    """(12,) leg lengths (m) at the design's home pose: closed-form IK of each module's
    ``T_home`` (lower legs 0-5, upper legs 6-11)."""
    return np.concatenate([leg_lengths(design.module(m).p_base, design.module(m).p_platform,
                                       np.asarray(design.module(m).T_home)) for m in MODULE_NAMES])


def home_options(design: BraceDesign, options: SimOptions | None = None) -> SimOptions:
    """``options`` (default SimOptions()) with the model built at the home leg lengths and the
    torso relaxed at home, so a run starts at rest with the rings where they were fitted.
    BraceDesignError when home is outside a leg's stroke (names the leg)."""
    L = home_lengths(design)
    for j, m in enumerate(MODULE_NAMES):
        a = design.module(m).actuator
        for i in range(6):
            x = L[6 * j + i]
            if not (a.L_min - 1e-9 <= x <= a.L_max + 1e-9):
                raise BraceDesignError(
                    f"{m} leg {i} is {x * 1e3:.1f} mm at the design's home pose, outside the "
                    f"{a.name} stroke [{a.L_min * 1e3:.1f}, {a.L_max * 1e3:.1f}] mm; re-run "
                    "`brace-design optimise` or pick a longer actuator")
    return dataclasses.replace(options or SimOptions(), nominal_lengths=tuple(float(x) for x in L),
                               torso_rest="home")


#: The automatic test-motion frequency keeps every leg's peak commanded speed at or below this
#: share of its actuator's no-load speed (the speed check fails above 80 %, see SIM_LIMITS).
AUTO_SPEED_SHARE = 0.5
#: ... and never above this frequency (Hz): a brace follows the patient's slow motions.
AUTO_MAX_FREQ = D.SIM_FREQ


def leg_actuator_arrays(design: BraceDesign) -> tuple[np.ndarray, np.ndarray]:
    """(12,) no-load speed (m/s) and (12,) supply voltage (V) of each leg's actuator (lower legs
    0-5, upper legs 6-11): the two modules may carry different actuators."""
    acts = [design.module(m).actuator for m in MODULE_NAMES]
    return (np.repeat([a.no_load_speed for a in acts], 6),
            np.repeat([a.supply_voltage for a in acts], 6))


def _trajectory(design: BraceDesign, L0: np.ndarray, motion: str, amplitude: float, freq: float,
                mirror: bool):
    if motion == "hold":
        return HoldTrajectory(L0)
    if motion == "legs":
        return SineLegTrajectory(L0, np.full(12, amplitude / 1000.0), freq)
    if motion in MOTIONS:
        i, unit = MOTIONS[motion]
        a = np.zeros(6)
        a[i] = np.deg2rad(amplitude) if unit == "deg" else amplitude / 1000.0
        T_home = {m: np.asarray(design.module(m).T_home) for m in MODULE_NAMES}
        return PoseSineTrajectory(design, T_home, a, -a if mirror else a, freq)
    raise BraceDesignError(f"motion {motion!r} is not one of hold, legs, {', '.join(MOTIONS)}")


def test_motion_frequency(design: BraceDesign, motion: str = "flexion", amplitude: float = 3.0,
                          mirror: bool = False) -> float:
    """The frequency (Hz) :func:`run_test_motion` uses when none is given: the highest at which
    every leg's peak commanded speed stays within ``AUTO_SPEED_SHARE`` of its actuator's no-load
    speed, capped at ``AUTO_MAX_FREQ``. Commanded speeds scale with the frequency, so they are
    sampled once at 1 Hz (400 points of a period) and scaled."""
    traj = _trajectory(design, home_lengths(design), motion, amplitude, 1.0, mirror)
    _, Ld, _ = traj.sample(np.linspace(0.0, 1.0, 400, endpoint=False))
    v1 = np.abs(Ld).max(0)                                       # (12,) m/s at 1 Hz
    v0, _ = leg_actuator_arrays(design)
    moving = v1 > 1e-12
    if not moving.any():
        return AUTO_MAX_FREQ
    return float(min(AUTO_MAX_FREQ, np.min(AUTO_SPEED_SHARE * v0[moving] / v1[moving])))


def run_test_motion(design: BraceDesign, *, motion: str = "flexion", amplitude: float = 3.0,
                    freq: float | None = None, duration: float = 4.0, mirror: bool = False,
                    rate_hz: float = 1000.0, kp: float = D.SIM_KP, seed: int = 0,
                    options: SimOptions | None = None) -> tuple[SimLog, BraceSim]:
    """Simulate a test motion about home: ``motion`` one of ``MOTIONS`` (amplitude in deg for
    rotations, mm for translations), ``"legs"`` (every leg +- amplitude mm) or ``"hold"``;
    ``freq`` Hz (None: :func:`test_motion_frequency`, within what the slowest leg's actuator can
    follow); ``mirror``: the upper module does the opposite motion. Joint P control with
    velocity feed-forward (``ProportionalController``, kp V/m; each leg's feed-forward gain and
    supply are its own actuator's). Returns (log, sim); ``log.meta["freq_hz"]`` holds the
    frequency used when the log has a meta dict."""
    if freq is None:
        freq = test_motion_frequency(design, motion, amplitude, mirror)
    sim = BraceSim(design, home_options(design, options), seed=seed)
    L0 = sim.L_nominal                       # = home_lengths(design)
    traj = _trajectory(design, L0, motion, amplitude, freq, mirror)
    v0, supply = leg_actuator_arrays(design)
    ctl = ProportionalController(traj, kp=kp, kv=supply / v0, rate_hz=rate_hz, supply=supply)
    log = simulate(design, ctl, traj, duration, options=sim.options, seed=seed, sim=sim)
    return log, sim


@dataclass(frozen=True)
class SimFigures:
    """What a simulated run did, per leg k = 0-11 (lower 0-5, upper 6-11). SI units.

    tracking_max: (12,) largest |L_true - L_cmd| (m); tracking_rms: (12,) m.
    saturated: (12,) fraction of the control periods with |V| >= 99.9 % of the supply.
    peak_force: (12,) largest |axial leg force| (N); max_force: (12,) the actuator's limit (N).
    peak_speed: (12,) largest |true leg speed| (m/s); peak_cmd_speed: (12,) largest commanded
    speed (m/s); no_load_speed: (12,) the actuator's (m/s). loop_gap: largest loop-closure gap (m).
    status: the log's ("ok"/"diverged"); cause: why it diverged; duration: simulated time (s).
    """

    tracking_max: np.ndarray
    tracking_rms: np.ndarray
    saturated: np.ndarray
    peak_force: np.ndarray
    max_force: np.ndarray
    peak_speed: np.ndarray
    peak_cmd_speed: np.ndarray
    no_load_speed: np.ndarray
    loop_gap: float
    status: str
    cause: str
    duration: float

    def as_dict(self) -> dict:
        """JSON-ready figures in the user's units (mm, %, N, mm/s), per leg lists."""
        return {"status": self.status, "cause": self.cause, "duration_s": self.duration,
                "tracking_max_mm": _mm(self.tracking_max), "tracking_rms_mm": _mm(self.tracking_rms),
                "voltage_saturated_percent": [round(100 * float(x), 2) for x in self.saturated],
                "peak_force_N": [round(float(x), 2) for x in self.peak_force],
                "max_force_N": [round(float(x), 2) for x in self.max_force],
                "peak_speed_mm_s": _mm(self.peak_speed), "peak_cmd_speed_mm_s": _mm(self.peak_cmd_speed),
                "no_load_speed_mm_s": _mm(self.no_load_speed),
                "loop_gap_mm": round(self.loop_gap * 1e3, 4)}


def _mm(a) -> list[float]:
    return [round(float(x) * 1e3, 3) for x in a]


def sim_figures(log: SimLog, design: BraceDesign) -> SimFigures:
    """The :class:`SimFigures` of ``log`` (a run of ``design``)."""
    acts = [design.module(m).actuator for m in MODULE_NAMES for _ in range(6)]
    supply = np.array([a.supply_voltage for a in acts])
    n = len(log.t)
    if n == 0:
        z = np.full(12, np.nan)
        return SimFigures(z, z, z, z, np.array([a.max_force for a in acts]), z, z,
                          np.array([a.no_load_speed for a in acts]), float("nan"), log.status,
                          log.cause, 0.0)
    err = np.abs(np.asarray(log.L_true) - np.asarray(log.L_cmd))
    sat = (np.abs(np.asarray(log.voltage)) >= SATURATION_LEVEL * supply).mean(0)
    return SimFigures(
        tracking_max=err.max(0), tracking_rms=np.sqrt((err ** 2).mean(0)), saturated=sat,
        peak_force=np.abs(np.asarray(log.F_true)).max(0), max_force=np.array([a.max_force for a in acts]),
        peak_speed=np.abs(np.asarray(log.velocity)).max(0),
        peak_cmd_speed=np.abs(np.asarray(log.Ldot_cmd)).max(0),
        no_load_speed=np.array([a.no_load_speed for a in acts]),
        loop_gap=float(np.max(log.violation)), status=log.status, cause=log.cause,
        duration=float(log.t[-1]))


def _leg(k: int) -> str:
    return f"{MODULE_NAMES[k // 6]} leg {k % 6}"


def sim_check_values(fig: SimFigures) -> list[dict]:
    """Pass/fail lines of the simulation, each ``{name, passed, value, threshold, unit, detail,
    sense, subject}`` - the fields of the run's typed check (``sense="max"``: passes when
    ``value <= threshold``, and only if the run did not diverge; ``subject``: the module of the
    worst leg). Value and threshold are in ``unit``. The first line is the run's status.
    Thresholds and reasons: ``SIM_LIMITS``."""
    out = [{"name": "simulation ran to the end", "passed": fig.status == "ok",
            "value": round(fig.duration, 3), "threshold": None, "unit": "s",
            "detail": ("the MuJoCo run completed" if fig.status == "ok"
                       else f"the MuJoCo run diverged at {fig.duration:.3f} s: {fig.cause}"),
            "sense": "min", "subject": "brace"}]
    per_leg = {
        "tracking": (fig.tracking_max * 1e3,
                     lambda k, v: f"{_leg(k)} strays {v:.2f} mm from its command "
                                  f"(rms {fig.tracking_rms[k] * 1e3:.2f} mm)"),
        "saturation": (fig.saturated * 100,
                       lambda k, v: f"{_leg(k)}'s motor is at the supply voltage {v:.0f} % of the time"),
        "force": (fig.peak_force / fig.max_force * 100,
                  lambda k, v: f"{_leg(k)} carries up to {fig.peak_force[k]:.1f} N, {v:.0f} % of its "
                               f"{fig.max_force[k]:.0f} N limit"),
        "speed": (fig.peak_cmd_speed / fig.no_load_speed * 100,
                  lambda k, v: f"{_leg(k)} is commanded up to {fig.peak_cmd_speed[k] * 1e3:.1f} mm/s, "
                               f"{v:.0f} % of its {fig.no_load_speed[k] * 1e3:.1f} mm/s no-load speed"),
    }
    for key, (vals, text) in per_leg.items():
        lim = SIM_LIMITS[key]
        if not np.all(np.isfinite(vals)):
            out.append({"name": lim.name, "passed": False, "value": None, "threshold": lim.threshold,
                        "unit": lim.unit, "detail": "no samples (the run stopped at once)",
                        "sense": "max", "subject": "brace"})
            continue
        k = int(np.argmax(vals))
        v = float(vals[k])
        out.append({"name": lim.name, "passed": bool(v <= lim.threshold and fig.status == "ok"),
                    "value": round(v, 3), "threshold": lim.threshold, "unit": lim.unit,
                    "detail": f"worst: {text(k, v)} (limit {lim.threshold:g} {lim.unit})",
                    "sense": "max", "subject": MODULE_NAMES[k // 6]})
    lim = SIM_LIMITS["loop"]
    gap = fig.loop_gap * 1e3
    out.append({"name": lim.name, "passed": bool(np.isfinite(gap) and gap <= lim.threshold),
                "value": round(gap, 4) if np.isfinite(gap) else None, "threshold": lim.threshold,
                "unit": lim.unit, "detail": f"largest rod-to-ring gap {gap:.3f} mm (limit "
                                            f"{lim.threshold:g} mm)", "sense": "max", "subject": "brace"})
    return out
