"""Typed, validated options of each stage, at the user's edge units (mm, degrees, s, Hz).

Every option type is a frozen dataclass that checks every field when it is built: a number must
be finite and within its range, and a bad value is one
:class:`~brace_design.errors.BraceDesignError` line naming the option (as the CLI spells it), the
value, the allowed range and the fix; the CLI turns it into exit code 2. So ``--budget inf``,
``--budget 1e9``, ``--face-budget -1``, ``--duration 1e6`` or ``seed: "abc"`` stop before any
work starts.

The ranges are generous physical or practical bounds (a budget that would run for hours, a
simulation that would not fit in memory), not design advice; each names its reason.
Defaults come from :mod:`brace_design.defaults`.

Imports of the stage packages (anchors, parts, fitting) are deferred to the methods that need
them: each costs 3-9 s of import time (measured on 2 loaded cores), and the CLI builds these
options for ``--help``-fast commands too.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from .. import defaults as D
from ..errors import BraceDesignError

#: largest anchor-search budget: ten times the default effort (the search's generations grow
#: linearly with it, so a budget of 1e9 would never return)
MAX_BUDGET = 10.0
#: largest simulation: samples are logged at every step, so steps bound the memory (~100 MB)
MAX_SIM_STEPS = 2_000_000
MAX_SIM_DURATION = 600.0
MAX_SEED = 2**32 - 1

MOTIONS = {  # name: (pose index, unit) of a sinusoidal motion of both modules
    "flexion": (3, "deg"), "lateral": (4, "deg"), "rotation": (5, "deg"),
    "sway": (0, "mm"), "surge": (1, "mm"), "heave": (2, "mm"),
}
SIM_MOTIONS = ("hold", "legs", *MOTIONS)
GRAVITIES = ("standing", "supine", "prone", "none")
LEVELS = ("pelvic", "mid", "upper")


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def check_number(name: str, value: Any, lo: float, hi: float, *, lo_open: bool = False,
                 hi_open: bool = False, integer: bool = False, flag: str | None = None,
                 why: str = "") -> float | int:
    """``value`` as a float (int with ``integer``) within [lo, hi] (open ends as asked), else a
    one-line BraceDesignError naming ``flag``, the range and the fix."""
    flag = flag or _flag(name)
    lo_s = ("(" if lo_open else "[") + f"{lo:g}"
    hi_s = f"{hi:g}" + (")" if hi_open else "]")
    rng = f"{lo_s}, {hi_s}" + (f" ({why})" if why else "")
    if isinstance(value, bool) or not isinstance(value, (int, float)) and not hasattr(value, "__float__"):
        raise BraceDesignError(f"{flag} {value!r}: not a number; give "
                               f"{'an integer' if integer else 'a number'} in {rng}")
    if integer:
        if isinstance(value, float) and not value.is_integer():
            raise BraceDesignError(f"{flag} {value!r}: not an integer; give an integer in {rng}")
        try:
            v: float | int = int(value)
        except (OverflowError, ValueError):
            raise BraceDesignError(f"{flag} {value!r}: not a finite integer; give one in {rng}") from None
    else:
        v = float(value)
        if not math.isfinite(v):
            raise BraceDesignError(f"{flag} {value!r}: not a finite number; give one in {rng}")
    bad = (v <= lo if lo_open else v < lo) or (v >= hi if hi_open else v > hi)
    if bad:
        raise BraceDesignError(f"{flag} {value!r} is out of range; give a value in {rng}")
    return v


def _choice(name: str, value: Any, choices, flag: str | None = None) -> str:
    if value not in choices:
        raise BraceDesignError(f"{flag or _flag(name)} {value!r} is not one of {', '.join(map(str, choices))}")
    return value


def _opt_number(obj, name, lo, hi, **kw) -> None:
    v = getattr(obj, name)
    if v is not None:
        object.__setattr__(obj, name, check_number(name, v, lo, hi, **kw))


def _number(obj, name, lo, hi, **kw) -> None:
    object.__setattr__(obj, name, check_number(name, getattr(obj, name), lo, hi, **kw))


def parse_window(level: str, value: Any) -> tuple[float, float]:
    """``"LO:HI"`` (mm above the scan's lowest point) or a (lo, hi) pair -> (lo, hi) mm, checked."""
    flag = f"--{level}-window-mm"
    if isinstance(value, str):
        parts = value.split(":")
        try:
            if len(parts) != 2:
                raise ValueError
            lo, hi = float(parts[0]), float(parts[1])
        except ValueError:
            raise BraceDesignError(f"{flag} {value!r}: give LO:HI in mm above the scan's lowest "
                                   "point, e.g. 850:930") from None
    else:
        try:
            lo, hi = value
        except (TypeError, ValueError):
            raise BraceDesignError(f"{flag} {value!r}: give LO:HI in mm, e.g. 850:930") from None
    lo = check_number("window", lo, 0.0, 3000.0, flag=flag, why="mm above the scan's lowest point")
    hi = check_number("window", hi, 0.0, 3000.0, flag=flag, why="mm above the scan's lowest point")
    if hi < lo:
        raise BraceDesignError(f"{flag} {value!r}: the upper end is below the lower; give LO:HI "
                               "with LO <= HI (equal ends fix the ring)")
    return (lo, hi)


def check_windows(windows: dict | None) -> dict:
    """{level: (lo, hi) mm} checked (levels of :data:`LEVELS`, ``None`` values dropped)."""
    out = {}
    for lvl, v in dict(windows or {}).items():
        _choice("ring level", lvl, LEVELS, flag="ring level")
        if v is not None:
            out[lvl] = parse_window(lvl, v)
    return out


def windows_m(windows_mm: dict) -> dict:
    """{level: (lo, hi) mm} -> {level: (lo, hi) m}."""
    return {lvl: (lo / 1e3, hi / 1e3) for lvl, (lo, hi) in windows_mm.items()}


def _seed(obj, name: str = "seed") -> None:
    _number(obj, name, 0, MAX_SEED, integer=True, why="a 32-bit unsigned seed")


@dataclass(frozen=True)
class FitOptions:
    """``brace-design fit``: scan orientation and ring levels (mm).

    heights_mm: {level: mm above the scan's lowest point} (None = detected); offsets_mm: {level:
    mm, + up, from the detected landmark}. face_budget: decimate meshes above this many faces.
    windows_mm: {level: (lo, hi) mm above the scan's lowest point} narrowing the landmark window
    a ring is placed in (and, for ``optimise``/``run``, searched in). envelope: ``"plane"`` (the
    ring encloses its mid-plane section) or ``"band"`` (the hull of the band's sections).
    band_width_mm: the ring band's height (None = the ring default).
    """

    units: str | None = None
    up: str | None = None
    front: str | None = None
    clearance_mm: float = D.RING_CLEARANCE * 1e3
    heights_mm: dict = field(default_factory=dict)
    offsets_mm: dict = field(default_factory=dict)
    face_budget: int = D.FACE_BUDGET
    method: str = "clarabel"
    max_semi_axis_mm: float = D.MAX_SEMI_AXIS * 1e3
    windows_mm: dict = field(default_factory=dict)
    envelope: str = "plane"
    band_width_mm: float | None = None

    def __post_init__(self) -> None:
        _number(self, "clearance_mm", 0.0, 100.0, why="padding between trunk and ring")
        _choice("envelope", self.envelope, ("plane", "band"))
        _opt_number(self, "band_width_mm", 5.0, 200.0, why="the ring band's height")
        object.__setattr__(self, "windows_mm", check_windows(self.windows_mm))
        _number(self, "face_budget", 1000, 20_000_000, integer=True,
                why="at least 1000 faces for a torso; at most 20 M to fit in memory")
        _number(self, "max_semi_axis_mm", 50.0, 1000.0)
        _choice("method", self.method, ("clarabel", "khachiyan"))
        for attr, lo, hi, what in (("heights_mm", 0.0, 3000.0, "height"), ("offsets_mm", -500.0, 500.0, "offset")):
            d = dict(getattr(self, attr) or {})
            for lvl, v in list(d.items()):
                _choice("ring level", lvl, LEVELS, flag="ring level")
                if v is not None:
                    d[lvl] = check_number(attr, v, lo, hi, flag=f"--{lvl}-{what}-mm")
            object.__setattr__(self, attr, d)

    def to_fitting(self):
        """The fitter's SI options (``fitting.FitOptions``)."""
        from ..fitting.rings import FitOptions as RingFitOptions

        def m(d):
            return {k: None if v is None else v / 1e3 for k, v in d.items()}

        return RingFitOptions(units=self.units, up=self.up, front=self.front,
                              clearance=self.clearance_mm / 1e3, heights=m(self.heights_mm),
                              offsets=m(self.offsets_mm), face_budget=int(self.face_budget),
                              method=self.method, max_semi_axis=self.max_semi_axis_mm / 1e3,
                              windows=windows_m(self.windows_mm), envelope=self.envelope,
                              **({} if self.band_width_mm is None
                                 else {"band_width": self.band_width_mm / 1e3}))


@dataclass(frozen=True)
class OptimiseOptions:
    """``brace-design optimise``: actuators, search effort and requirements (mm, degrees).

    actuator / actuator_upper: catalogue names or ``ActuatorSpec`` objects (None = the default /
    the lower module's). task_scale: the required task space scaled by this. budget: search
    effort (dimensionless, see :data:`MAX_BUDGET`). threads: threads evaluating the population.
    scan_path / no_scan: the scan for the leg-torso clearance (default: the one the rings
    record, found by :func:`brace_design.io.resolve_named_scan`) or the ring surrogate.
    prescription: preset name, file or ``Prescription`` (``prescription.load_prescription``),
    read once here. fixed_rings: keep the fitted rings and the given actuator (the fast search);
    otherwise, when the scan is found, the wider search (``anchors.wide``) moves the rings inside
    their windows and chooses the actuator per module and the mount sharing. windows_mm:
    {level: (lo, hi) mm above the scan's lowest point} narrowing the ring windows. mounts:
    ``auto`` | ``shared`` | ``separate`` (``separate_mounts=True`` means ``separate``).
    actuators_file: a TOML/JSON actuator file whose entries the wider search may choose besides
    the catalogue; ``actuator`` given with the wider search fixes both modules' actuator. top_k:
    ring/actuator combinations the wider search gives a full search (1..8; fewer: faster, a
    narrower search). amplitude_fixes: the wider search verifies lowered amplitudes when the
    prescription is not met (the report's fixes; sweeps, which do not report them, skip it).
    """

    actuator: Any = None
    actuator_upper: Any = None
    seed: int = 0
    budget: float = D.BUDGET
    objective: str = "lex"
    task_scale: float = 1.0
    separate_mounts: bool = False
    asymmetric: bool = False
    hole_pitch_mm: float | None = None
    stroke_margin_mm: float = D.STROKE_MARGIN * 1e3
    leg_margin_mm: float = D.LEG_MARGIN * 1e3
    torso_margin_mm: float = D.TORSO_MARGIN * 1e3
    band_margin_mm: float | None = 2.0   # anchors.requirements.BAND_MARGIN; None: reported only
    min_inv_kappa: float | None = None
    bend_limit_deg: float = math.degrees(D.BEND_LIMIT)
    no_keepouts: bool = False
    accept_partial: bool = False
    suggest: bool = True
    polish: bool = True
    baseline: bool = True
    threads: int = 2
    scan_path: Any = None
    no_scan: bool = False
    prescription: Any = "default"
    fixed_rings: bool = False
    windows_mm: dict = field(default_factory=dict)
    mounts: str = "auto"
    actuators_file: Any = None
    top_k: int = D.WIDE_TOP_K
    amplitude_fixes: bool = True

    def __post_init__(self) -> None:
        _seed(self)
        _choice("mounts", self.mounts, ("auto", "shared", "separate"))
        if self.separate_mounts:
            if self.mounts == "shared":
                raise BraceDesignError("--separate-mounts contradicts --mounts shared; give one")
            object.__setattr__(self, "mounts", "separate")
        object.__setattr__(self, "windows_mm", check_windows(self.windows_mm))
        _number(self, "budget", 0.0, MAX_BUDGET, lo_open=True,
                why=f"1 is the default effort, {MAX_BUDGET:g} ten times it; the search time grows with it")
        _number(self, "task_scale", 0.0, 10.0, lo_open=True, flag="task scale")
        _number(self, "top_k", 1, 8, integer=True,
                why="ring/actuator combinations searched in full; each costs about a search")
        _opt_number(self, "hole_pitch_mm", 0.0, 200.0, lo_open=True)
        for name in ("stroke_margin_mm", "leg_margin_mm", "torso_margin_mm"):
            _number(self, name, 0.0, 100.0, lo_open=True)
        _opt_number(self, "band_margin_mm", 0.0, 100.0, lo_open=True)
        _opt_number(self, "min_inv_kappa", 0.0, 1.0, lo_open=True, hi_open=True)
        _number(self, "bend_limit_deg", 0.0, 90.0, lo_open=True, hi_open=True)
        _number(self, "threads", 1, 256, integer=True)
        from ..actuators import get_actuator
        from ..anchors.optimise import OBJECTIVES   # after the numbers: a typo fails fast

        from ..actuators import load_actuators
        from ..prescription import load_prescription

        _choice("objective", self.objective, OBJECTIVES)
        for name in ("actuator", "actuator_upper"):
            v = getattr(self, name)
            if isinstance(v, str):
                get_actuator(v)  # an unknown name fails here, naming the catalogue
        # read once: a bad file fails before any work, and the run uses what was checked
        object.__setattr__(self, "prescription", load_prescription(self.prescription))
        if self.actuators_file is not None and not isinstance(self.actuators_file, tuple):
            object.__setattr__(self, "actuators_file",
                               tuple(load_actuators(self.actuators_file).values()))

    def wide(self):
        """``anchors.wide.WideOptions`` of the wider search: windows in m, the actuators it may
        choose from (one fixed by ``actuator``; else the catalogue plus ``actuators_file``)."""
        from ..actuators import catalogue, get_actuator
        from ..anchors.wide import WideOptions

        if self.actuator is not None:
            acts = tuple(get_actuator(a) if isinstance(a, str) else a
                         for a in (self.actuator, self.actuator_upper or self.actuator))
        elif self.actuators_file:
            acts = tuple(catalogue().values()) + tuple(self.actuators_file)
        else:
            acts = None
        return WideOptions(windows=windows_m(self.windows_mm) or None, actuators=acts,
                           mounts=self.mounts, top_k=self.top_k,
                           amplitude_fixes=self.amplitude_fixes)

    def requirements(self, surface_distance=None):
        """``anchors.requirements.Requirements`` in SI."""
        from ..anchors.requirements import Requirements

        return Requirements(stroke_margin=self.stroke_margin_mm / 1e3,
                            leg_margin=self.leg_margin_mm / 1e3,
                            torso_margin=self.torso_margin_mm / 1e3,
                            band_margin=None if self.band_margin_mm is None else self.band_margin_mm / 1e3,
                            min_inv_kappa=self.min_inv_kappa,
                            bend_limit=math.radians(self.bend_limit_deg),
                            surface_distance=surface_distance,
                            **({"keepouts": ()} if self.no_keepouts else {}))

    def layout(self):
        from ..anchors.layout import LayoutOptions

        return LayoutOptions(shared_mid=self.mounts != "separate", symmetric=not self.asymmetric,
                             hole_pitch=None if self.hole_pitch_mm is None else self.hole_pitch_mm / 1e3)


@dataclass(frozen=True)
class ExportOptions:
    """``brace-design export``: fasteners, tolerances (mm), ring opening (degrees or
    ``"anterior"``), print bed (mm), material and density (kg/m^3, 0 = the material's)."""

    fastener: str = "M3"
    clearance_mm: float = D.HOLE_CLEARANCE * 1e3
    tolerance_mm: float = D.PRINT_TOLERANCE * 1e3
    opening: str | float = "anterior"
    bed_mm: tuple = tuple(b * 1e3 for b in D.PRINT_BED)
    material: str = "PETG"
    density: float = 0.0
    png: bool = True

    def __post_init__(self) -> None:
        _number(self, "clearance_mm", 0.0, 2.0)
        _number(self, "tolerance_mm", 0.0, 2.0)
        if isinstance(self.opening, str):
            if self.opening.strip().lower() == "anterior":
                object.__setattr__(self, "opening", "anterior")
            else:
                try:
                    deg = float(self.opening)
                except ValueError:
                    raise BraceDesignError(f"--opening {self.opening!r}: give degrees or 'anterior'") from None
                object.__setattr__(self, "opening", check_number("opening", deg, -360.0, 360.0))
        else:
            _number(self, "opening", -360.0, 360.0)
        bed = self.bed_mm
        if isinstance(bed, str):
            try:
                bed = tuple(float(x) for x in bed.lower().split("x"))
            except ValueError:
                bed = ()
        if len(tuple(bed)) != 3:
            raise BraceDesignError(f"--bed-mm {self.bed_mm!r}: expected three sizes like 250x210x210")
        object.__setattr__(self, "bed_mm", tuple(check_number("bed_mm", b, 10.0, 5000.0) for b in bed))
        if self.density != 0:
            _number(self, "density", 100.0, 20000.0, why="kg/m^3; 0 = the material's")
        from ..parts.options import MATERIALS       # after the numbers: a typo fails fast

        object.__setattr__(self, "material", str(self.material).upper())
        if self.material not in MATERIALS:
            raise BraceDesignError(f"unknown material {self.material!r}; use one of "
                                   f"{', '.join(MATERIALS)} or give --density")

    def to_parts(self):
        """``parts.options.PartOptions`` in SI."""
        from ..parts.options import MATERIALS, PartOptions

        rho = self.density if self.density > 0 else MATERIALS[self.material]
        op = self.opening if self.opening == "anterior" else math.radians(self.opening)
        return PartOptions(fastener=self.fastener, hole_clearance=self.clearance_mm / 1e3,
                           print_tolerance=self.tolerance_mm / 1e3, opening=op,
                           bed=tuple(b / 1e3 for b in self.bed_mm), density=rho,
                           material=self.material)


@dataclass(frozen=True)
class SimulateOptions:
    """``brace-design simulate``: the test motion (amplitude in deg for rotations, mm for
    translations and ``legs``; ``freq_hz`` None = the fastest the slowest leg's actuator follows
    at half its no-load speed, at most 0.5 Hz: ``sim.validation.test_motion_frequency``),
    controller and MuJoCo settings (s, Hz, V/m)."""

    duration_s: float = D.SIM_DURATION
    motion: str = D.SIM_MOTION
    amplitude: float = D.SIM_AMPLITUDE
    freq_hz: float | None = None
    mirror: bool = False
    rate_hz: float = D.SIM_RATE
    kp: float = D.SIM_KP
    seed: int = 0
    gravity: str = "standing"
    timestep_s: float = D.SIM_TIMESTEP
    #: potentiometers calibrated against a gauge at assembly (docs/sim.md): an uncalibrated L16
    #: pot bows up to 2 % of its stroke, 2 mm on a 100 mm stroke, the whole tracking limit
    calibrated_sensors: bool = True

    def __post_init__(self) -> None:
        _seed(self)
        _choice("motion", self.motion, SIM_MOTIONS)
        _choice("gravity", self.gravity, GRAVITIES)
        _number(self, "duration_s", 0.0, MAX_SIM_DURATION, lo_open=True, flag="--duration",
                why="seconds of simulated time")
        _number(self, "timestep_s", 1e-5, 0.01, flag="--timestep")
        unit = MOTIONS.get(self.motion, (0, "mm"))[1]
        _number(self, "amplitude", 0.0, 45.0 if unit == "deg" else 50.0,
                why="deg" if unit == "deg" else "mm")
        if self.freq_hz is not None:
            _number(self, "freq_hz", 0.0, 10.0, lo_open=True, flag="--freq",
                    why="a brace moves slower than 10 Hz")
        _number(self, "rate_hz", 10.0, 10000.0)
        _number(self, "kp", 0.0, 1e6, lo_open=True, why="V/m")
        steps = self.duration_s / self.timestep_s
        if steps > MAX_SIM_STEPS:
            raise BraceDesignError(
                f"--duration {self.duration_s:g} s at --timestep {self.timestep_s:g} s is "
                f"{steps:.3g} steps, more than {MAX_SIM_STEPS:,} (the log would not fit in memory); "
                "shorten --duration or raise --timestep")


@dataclass(frozen=True)
class ControlStudyOptions:
    """``brace-design control-study``: ``quick`` runs short motions and two modes (minutes)."""

    quick: bool = False


def replace(opts, **changes):
    """``dataclasses.replace`` that validates again (the option types check in __post_init__)."""
    return dataclasses.replace(opts, **changes)
