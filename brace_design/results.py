"""Typed results of the stages: what a run measured, with the units in the field names.

The anchor optimiser still hands its figures over as ``BraceDesign.metrics``, a flat dict whose
keys are ``"<module>.<name>"`` (``"lower.scale"``, ``"baseline.upper.gci"``,
``"cross.min_leg_leg_margin_m"``). :meth:`DesignMetrics.from_design` is the one place that reads
that dict: everything downstream (pipeline, report, commands, sweep rows) works with the typed
objects, so a misspelt metric is an ``AttributeError`` at once, never a silent NaN.

Every type here is frozen and has ``to_dict()`` / ``from_dict()`` (plain JSON: floats, ints,
strings, lists; non-finite floats become ``None``), used for ``run.json``.

Run record (``run.json``) versions: :data:`RUN_SCHEMA_VERSION` is written; :func:`read_run`
also reads version 1 (the format without ``schema_version``, stage hashes or typed checks).
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from typing import Any

from .errors import BraceDesignError
from .prescription import AXES, MODES, Prescription

MODULES = ("lower", "upper")
LEVELS = ("pelvic", "mid", "upper")

#: ``run.json`` format written by this version; :func:`read_run` reads 1 and 2
RUN_SCHEMA_VERSION = 2


def _json_float(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None  # strict JSON: no NaN / Infinity
    return x


def _plain(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [_plain(x) for x in obj]
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, float):
        return _json_float(obj)
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):  # numpy scalars
        return _json_float(obj.item())
    return obj


def _build(cls: type, data: dict) -> Any:
    """Inverse of :func:`_plain` for the frozen result type ``cls`` (None -> NaN for floats)."""
    if not isinstance(data, dict):
        raise BraceDesignError(f"{cls.__name__}: expected a JSON object, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise BraceDesignError(f"{cls.__name__}: unknown field(s) {sorted(unknown)}")
    kw = {}
    for k, v in data.items():
        tp = hints[k]
        sub = [a for a in typing.get_args(tp) if dataclasses.is_dataclass(a)]
        if dataclasses.is_dataclass(tp) and v is not None:
            v = _build(tp, v)
        elif typing.get_origin(tp) is tuple:  # before the Optional case: tuple[X, ...] has X too
            inner = typing.get_args(tp)[0]
            v = tuple(_build(inner, x) if dataclasses.is_dataclass(inner) else x for x in v or ())
        elif sub and v is not None:
            v = _build(sub[0], v)
        elif tp is tuple:
            v = tuple(v or ())
        elif tp is float and v is None:
            v = math.nan
        kw[k] = v
    return cls(**kw)


class _Result:
    def to_dict(self) -> dict:
        return _plain(self)

    @classmethod
    def from_dict(cls, data: dict):
        return _build(cls, data)


# --------------------------------------------------------------------------------------------
# Design metrics (the optimiser's figures)
# --------------------------------------------------------------------------------------------

#: per-module figures of ``BraceDesign.metrics`` beyond :class:`ModuleMetrics`' fields: the
#: optimum's worst 1/kappa at the baseline's scale, whether the baseline holds its own scale,
#: and the ratio of the two worst 1/kappa at that equal scale
EXTRA_MODULE_FIGURES = ("worst_inv_kappa_at_baseline_scale", "feasible_at_its_scale",
                        "worst_inv_kappa_at_equal_scale")
_OF = {"design": "", "baseline": "baseline.", "ratio": "ratio."}


def _check_module(module: str) -> None:
    if module not in MODULES:
        raise KeyError(f"module {module!r} is not one of {MODULES}")


def metric_key(module: str, name: str, of: str = "design") -> str:
    """The ``BraceDesign.metrics`` key of module ``module``'s figure ``name``: ``"lower.scale"``
    (of ``"design"``), ``"baseline.lower.scale"`` (``"baseline"``: the symmetric baseline's),
    ``"ratio.lower.scale"`` (``"ratio"``: optimum / baseline). name: a :class:`ModuleMetrics`
    field or one of :data:`EXTRA_MODULE_FIGURES`. The one place the flat names are spelt: a
    misspelt figure is a KeyError here, not a missing key (a silent NaN) further on."""
    _check_module(module)
    if name not in _MODULE_FIELDS and name not in EXTRA_MODULE_FIGURES:
        raise KeyError(f"{name!r} is not a module figure (ModuleMetrics fields, {EXTRA_MODULE_FIGURES})")
    if of not in _OF:
        raise KeyError(f"of={of!r} is not one of {tuple(_OF)}")
    return f"{_OF[of]}{module}.{name}"


def reach_key(module: str, mode: str, side: str | None = None) -> str:
    """``"<module>.reach.<mode>"`` (fraction of the mode's amplitude reached, worse sign) or with
    side ``"plus"`` / ``"minus"`` that sign's (``anchors.reach``); mode: a ``prescription.MODES``
    name."""
    _check_module(module)
    if mode not in MODES:
        raise KeyError(f"{mode!r} is not a prescription mode ({', '.join(MODES)})")
    if side not in (None, "plus", "minus"):
        raise KeyError(f"side {side!r} is not plus, minus or None")
    return f"{module}.reach.{mode}" + (f".{side}" if side else "")


def reach_axis_key(module: str, axis: str) -> str:
    """``"<module>.reach_axis.<axis>"``: fraction of the prescription's semi-axis reached along
    ``axis`` (one of ``prescription.AXES``), the worse sign."""
    _check_module(module)
    if axis not in AXES:
        raise KeyError(f"{axis!r} is not an axis ({', '.join(AXES)})")
    return f"{module}.reach_axis.{axis}"


def binding_column(module: str) -> str:
    """The sweep row column naming module ``module``'s binding constraints (comma-separated)."""
    _check_module(module)
    return f"{module}.binding"


@dataclass(frozen=True)
class ModuleMetrics(_Result):
    """One module's figures at its verified task-space scale (SI, units in the names).

    scale: fraction of the required task space reached (1 = all of it). worst_inv_kappa / gci:
    worst and mean 1/kappa(J_h) over the verified poses (0 singular, 1 isotropic).
    min_band_clearance_m: inf when no ring band is in reach. ``*_margin_m``: clearance left over
    the requirement (negative = violated).
    """

    scale: float
    worst_inv_kappa: float
    gci: float
    min_force_capacity_N: float
    min_moment_capacity_Nm: float
    max_leg_force_N: float
    force_limit_N: float
    min_stroke_margin_m: float
    max_bend_rad: float
    min_leg_leg_margin_m: float
    min_torso_margin_m: float
    min_band_clearance_m: float
    leg_length_min_m: float
    leg_length_max_m: float
    stroke_used_m: float
    verified_poses: int

    @classmethod
    def from_flat(cls, metrics: dict, prefix: str) -> "ModuleMetrics":
        """Read ``{prefix}.{field}`` for every field (the optimiser's metric names)."""
        kw = {}
        missing = []
        for f in dataclasses.fields(cls):
            key = prefix + "." + f.name
            if key not in metrics:
                missing.append(key)
                continue
            kw[f.name] = int(metrics[key]) if f.type in (int, "int") else float(metrics[key])
        if missing:
            raise BraceDesignError(f"design metrics lack {', '.join(missing[:3])}"
                                   + (" ..." if len(missing) > 3 else "")
                                   + "; re-run brace-design optimise to write a complete design.json")
        return cls(**kw)

    def to_flat(self, prefix: str) -> dict[str, float]:
        return {prefix + "." + f.name: float(getattr(self, f.name)) for f in dataclasses.fields(self)}


_MODULE_FIELDS = frozenset(f.name for f in dataclasses.fields(ModuleMetrics))


@dataclass(frozen=True)
class DesignMetrics(_Result):
    """Every figure the optimiser computed for a design, typed.

    lower / upper: the optimum's modules. cross_min_leg_leg_margin_m: clearance left between the
    two modules' actuator bodies (None when not computed). baseline_*: the symmetric baseline's
    figures (None when the baseline was not evaluated). worst_inv_kappa_at_baseline_scale: the
    optimum's worst 1/kappa at the baseline's scale, per module. baseline_feasible: per module,
    whether the baseline holds every constraint at its own scale. optimise_time_s: wall time.
    """

    lower: ModuleMetrics
    upper: ModuleMetrics
    cross_min_leg_leg_margin_m: float | None = None
    baseline_lower: ModuleMetrics | None = None
    baseline_upper: ModuleMetrics | None = None
    baseline_cross_min_leg_leg_margin_m: float | None = None
    lower_worst_inv_kappa_at_baseline_scale: float | None = None
    upper_worst_inv_kappa_at_baseline_scale: float | None = None
    lower_baseline_feasible: bool | None = None
    upper_baseline_feasible: bool | None = None
    optimise_time_s: float | None = None
    #: at a prescription: {"<module>.reach.<mode>[.plus|.minus]" / "<module>.reach_axis.<axis>":
    #: fraction of the prescribed amplitude reached} (``anchors.reach``), and 1.0 / 0.0 met
    reach: dict = field(default_factory=dict)
    prescription_met: float | None = None

    def module(self, name: str) -> ModuleMetrics:
        if name not in MODULES:
            raise KeyError(name)
        return getattr(self, name)

    def baseline(self, name: str) -> ModuleMetrics | None:
        if name not in MODULES:
            raise KeyError(name)
        return getattr(self, "baseline_" + name)

    @property
    def min_scale(self) -> float:
        return min(self.lower.scale, self.upper.scale)

    @classmethod
    def from_flat(cls, m: dict) -> "DesignMetrics":
        """The one adapter from the optimiser's flat ``metrics`` dict (see the module doc)."""
        if not isinstance(m, dict):
            raise BraceDesignError("design metrics are not a JSON object; re-run brace-design optimise")

        def opt(key):
            v = m.get(key)
            return None if v is None else float(v)

        has_base = all(("baseline." + mod + ".scale") in m for mod in MODULES)
        kw: dict = {"lower": ModuleMetrics.from_flat(m, "lower"),
                    "upper": ModuleMetrics.from_flat(m, "upper"),
                    "cross_min_leg_leg_margin_m": opt("cross.min_leg_leg_margin_m"),
                    "baseline_cross_min_leg_leg_margin_m": opt("baseline.cross.min_leg_leg_margin_m"),
                    "optimise_time_s": opt("optimise_time_s"),
                    "reach": {k: float(v) for k, v in m.items()
                              if k.split(".")[0] in MODULES and k.split(".")[1:2] in (["reach"], ["reach_axis"])},
                    "prescription_met": opt("prescription.met")}
        for mod in MODULES:
            kw["baseline_" + mod] = ModuleMetrics.from_flat(m, "baseline." + mod) if has_base else None
            kw[mod + "_worst_inv_kappa_at_baseline_scale"] = opt(
                mod + ".worst_inv_kappa_at_baseline_scale")
            feas = opt("baseline." + mod + ".feasible_at_its_scale")
            kw[mod + "_baseline_feasible"] = None if feas is None else feas > 0
        return cls(**kw)

    @classmethod
    def from_design(cls, design) -> "DesignMetrics":
        """Typed metrics of a :class:`~brace_design.model.BraceDesign`."""
        return cls.from_flat(design.metrics)

    def to_flat(self) -> dict[str, float]:
        """The optimiser's flat names again (the sweep's Parquet columns), ratios included."""
        out: dict[str, float] = {}
        for mod in MODULES:
            out.update(self.module(mod).to_flat(mod))
            b = self.baseline(mod)
            if b is not None:
                out.update(b.to_flat("baseline." + mod))
                for k in ("scale", "worst_inv_kappa", "gci", "min_force_capacity_N"):
                    bv = getattr(b, k)
                    out["ratio." + mod + "." + k] = getattr(self.module(mod), k) / bv if bv > 0 else math.inf
            k_eq = getattr(self, mod + "_worst_inv_kappa_at_baseline_scale")
            if k_eq is not None:
                out[mod + ".worst_inv_kappa_at_baseline_scale"] = k_eq
                if b is not None:
                    out["ratio." + mod + ".worst_inv_kappa_at_equal_scale"] = (
                        k_eq / b.worst_inv_kappa if b.worst_inv_kappa > 0 else math.inf)
            feas = getattr(self, mod + "_baseline_feasible")
            if feas is not None:
                out["baseline." + mod + ".feasible_at_its_scale"] = float(feas)
        if self.cross_min_leg_leg_margin_m is not None:
            out["cross.min_leg_leg_margin_m"] = self.cross_min_leg_leg_margin_m
        if self.baseline_cross_min_leg_leg_margin_m is not None:
            out["baseline.cross.min_leg_leg_margin_m"] = self.baseline_cross_min_leg_leg_margin_m
        out.update(self.reach)
        if self.prescription_met is not None:
            out["prescription.met"] = self.prescription_met
        return out


def _scales(v) -> tuple:
    """A fix's verified scale(s): per module (lower, upper) for an alternative design, one
    number for an amplitude fix of one module."""
    if v is None:
        return ()
    if isinstance(v, (int, float)):
        return (float(v),)
    return tuple(float(x) for x in v)


@dataclass(frozen=True)
class Fix(_Result):
    """An evaluated fix of a design short of its prescription: what was changed (user's words),
    whether it then met the prescription, and the verified scale: per module (lower, upper) for
    another searched design, one number for lowered amplitudes of one module.

    kind: ``"alternative"`` (another searched design: rings, actuators, mounts) or ``"lower
    amplitudes"`` (the same design on a reduced prescription of ``module``); evaluated: how the
    figure was obtained (e.g. "full search + dense verification")."""

    what: str = ""
    met: bool = False
    scale: tuple = ()
    kind: str = ""
    module: str = ""
    evaluated: str = ""


@dataclass(frozen=True)
class RingHeight(_Result):
    """One ring's height in the wider search, mm above the scan's lowest point (the frame of
    ``scans.levels``): where ``fit`` put it, where the search chose it, and the anatomical window
    it could move in (``window``: the window's landmarks in words)."""

    level: str
    fitted_mm: float
    chosen_mm: float
    window_lo_mm: float | None = None
    window_hi_mm: float | None = None
    window: str = ""

    @property
    def move_mm(self) -> float:
        """Chosen minus fitted height (mm, + = higher)."""
        return self.chosen_mm - self.fitted_mm


@dataclass(frozen=True)
class SearchedDesign(_Result):
    """One design the wider search optimised in full: its rings (moves in words), actuators,
    middle mounts (``shared`` / ``separate``), verified scale and worst 1/kappa per module
    (lower, upper), the mount rules' verdict (``"ok"`` or the first broken rule), wall time (s)
    and whether it is the design returned."""

    rings: str
    actuator_lower: str
    actuator_upper: str
    mounts: str
    scale: tuple = ()
    worst_inv_kappa: tuple = ()
    mount_rules: str = ""
    seconds: float | None = None
    chosen: bool = False

    @classmethod
    def from_record(cls, rec: dict, chosen: bool) -> "SearchedDesign":
        acts = list(rec.get("actuators") or ("", ""))
        sec = rec.get("seconds")
        return cls(rings=str(rec.get("rings", "")), actuator_lower=str(acts[0]),
                   actuator_upper=str(acts[-1]), mounts=str(rec.get("mounts", "")),
                   scale=_scales(rec.get("scale")), worst_inv_kappa=_scales(rec.get("worst_inv_kappa")),
                   mount_rules=str(rec.get("mount_rules", "")),
                   seconds=None if sec is None else float(sec), chosen=chosen)


@dataclass(frozen=True)
class Provenance(_Result):
    """Where a design came from: toolkit version, seed and search settings, actuators, the
    requirements it was checked against (m) and the torso model of the leg-torso clearance
    (``"scan"`` with the scan's sha256, or ``"rings"``, the ring surrogate).

    suggestions_<module>: catalogue actuators that reach scale 1 for that module (empty when
    it already does or the catalogue was not searched).

    At a prescription: prescription_met (1.0 / 0.0, NaN for a design without one); required_<m>:
    the prescription's words for the module (``Prescription.describe``); reach_<m>: the per-mode
    and per-axis reach lines. From the wider search (``provenance["wide"]``): mounts (``shared``
    / ``separate``) and mounts_reason; mount_rules (``"ok"`` or the first broken rule);
    ring_moves_mm {level: chosen minus fitted height, mm}; fixes: the evaluated fixes
    (:class:`Fix`); ring_heights: fitted and chosen height and window per ring
    (:class:`RingHeight`); searched: the designs optimised in full (:class:`SearchedDesign`);
    search_time_s: the wider search's wall time. wide: whether the wider search made the design."""

    package: str = ""
    seed: int = 0
    objective: str = ""
    budget: float = math.nan
    actuator_lower: str = ""
    actuator_upper: str = ""
    torso_margin_m: float = math.nan
    leg_margin_m: float = math.nan
    stroke_margin_m: float = math.nan
    torso_model: str = "rings"
    torso_scan_sha256: str = ""
    suggestions_lower: tuple = ()
    suggestions_upper: tuple = ()
    prescription_met: float = math.nan
    required_lower: str = ""
    required_upper: str = ""
    reach_lower: tuple = ()
    reach_upper: tuple = ()
    wide: bool = False
    mounts: str = ""
    mounts_reason: str = ""
    mount_rules: str = ""
    ring_moves_mm: dict = dataclasses.field(default_factory=dict)
    fixes: tuple[Fix, ...] = ()
    ring_heights: tuple[RingHeight, ...] = ()
    searched: tuple[SearchedDesign, ...] = ()
    search_time_s: float | None = None

    @classmethod
    def from_design(cls, design) -> "Provenance":
        p = design.provenance if isinstance(design.provenance, dict) else {}
        req = p.get("requirements") or {}
        tm = req.get("torso_model") or {}
        mods = p.get("modules") or {}

        def sug(m):
            return tuple(s["name"] for s in (mods.get(m) or {}).get("actuators_reaching_scale_1", [])
                         if s.get("scale", 0.0) >= 1.0)

        def num(v):
            return math.nan if v is None else float(v)

        sha = tm.get("sha256") if isinstance(tm, dict) else None
        wide = p.get("wide") or {}
        chosen = wide.get("chosen") or {}
        presc = p.get("prescription")
        required = {m: "" for m in ("lower", "upper")}
        if presc:
            pr = Prescription.from_dict(presc)
            required = {m: pr.describe(m) for m in required}
        lines = wide.get("reach_lines") or {m: (mods.get(m) or {}).get("reach") or ()
                                            for m in ("lower", "upper")}
        moves = {}
        chosen_h = wide.get("chosen_heights_mm") or {}
        fitted_h = (wide.get("candidates") or {}).get("fitted_heights_mm") or {}
        for lvl, h in chosen_h.items():
            if lvl in fitted_h:
                moves[lvl] = float(h) - float(fitted_h[lvl])
        metrics = design.metrics if isinstance(getattr(design, "metrics", None), dict) else {}
        fixes = tuple(Fix(what=str(f.get("what", "")), met=bool(f.get("met", False)),
                          scale=_scales(f.get("scale")), kind=str(f.get("kind", "")),
                          module=str(f.get("module", "")), evaluated=str(f.get("evaluated", "")))
                      for f in wide.get("fixes") or ())
        windows = (wide.get("candidates") or {}).get("windows_mm") or {}
        heights = []
        for lvl in LEVELS:
            if lvl in chosen_h and lvl in fitted_h:
                w = list(windows.get(lvl) or ())
                heights.append(RingHeight(lvl, float(fitted_h[lvl]), float(chosen_h[lvl]),
                                          float(w[0]) if len(w) > 1 else None,
                                          float(w[1]) if len(w) > 1 else None,
                                          str(w[2]) if len(w) > 2 else ""))
        searched = tuple(SearchedDesign.from_record(r, r == chosen)
                         for r in wide.get("searched") or () if isinstance(r, dict))
        t_total = (wide.get("timing_s") or {}).get("total")
        return cls(package=str(p.get("package", "")), seed=int(design.seed),
                   objective=str(p.get("objective", "")), budget=num(p.get("budget")),
                   actuator_lower=design.lower.actuator.name,
                   actuator_upper=design.upper.actuator.name,
                   torso_margin_m=num(req.get("torso_margin_m")),
                   leg_margin_m=num(req.get("leg_margin_m")),
                   stroke_margin_m=num(req.get("stroke_margin_m")),
                   torso_model="scan" if sha else "rings", torso_scan_sha256=sha or "",
                   suggestions_lower=sug("lower"), suggestions_upper=sug("upper"),
                   prescription_met=num(metrics.get("prescription.met")),
                   required_lower=required["lower"], required_upper=required["upper"],
                   reach_lower=tuple(lines.get("lower") or ()),
                   reach_upper=tuple(lines.get("upper") or ()),
                   wide=bool(wide), mounts=str(chosen.get("mounts", "")),
                   mounts_reason=str(wide.get("mounts_reason", "")),
                   mount_rules=str(chosen.get("mount_rules", "")), ring_moves_mm=moves,
                   fixes=fixes, ring_heights=tuple(heights), searched=searched,
                   search_time_s=None if t_total is None else float(t_total))

    def suggestions(self, module: str) -> tuple:
        return getattr(self, "suggestions_" + module)

    def required(self, module: str) -> str:
        """The prescription's words for ``module`` ("" for a design without one)."""
        return getattr(self, "required_" + module)

    def reach(self, module: str) -> tuple:
        """The per-mode / per-axis reach lines of ``module``."""
        return getattr(self, "reach_" + module)


# --------------------------------------------------------------------------------------------
# Rings, kit and simulation summaries (what the checks read)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RingClearance(_Result):
    """A fitted ring's trunk clearance: measured minimum and asked (m)."""

    level: str
    min_clearance_m: float
    asked_clearance_m: float

    @classmethod
    def from_rings(cls, rings) -> tuple["RingClearance", ...]:
        return tuple(cls(r.level, float(r.fit.min_clearance) if r.fit is not None else math.nan,
                         float(r.clearance)) for r in rings)


@dataclass(frozen=True)
class KitSummary(_Result):
    """What the export's print checks measured, per kit.

    parts: printed parts built. parts_checked: parts whose watertightness (trimesh) and wall
    thickness (ray method) were measured. min_wall_p1_m: smallest 1st-percentile wall over those
    parts; min_wall_m: the required minimum. parts_on_bed: parts whose print-orientation extent
    fits the bed. joints_carried / joints_required: universal-joint seats in the mount parts
    against the two modules' 2 x 6 x 2 leg ends. mounts / mounts_in_design: mount parts built
    against the design's mounts. overlap_pairs_tested: part pairs intersected exactly."""

    parts: int
    parts_checked: int
    min_wall_p1_m: float
    min_wall_m: float
    parts_on_bed: int
    joints_carried: int
    joints_required: int
    mounts: int
    mounts_in_design: int
    overlap_pairs_tested: int

    @classmethod
    def from_parts(cls, design, parts) -> "KitSummary":
        """From a :class:`~brace_design.parts.PartSet` as ``build_parts`` returns it."""
        o = parts.options
        bed = sorted(float(b) for b in o.bed)
        walls, checked, on_bed = [], 0, 0
        for p in parts:
            c = p.checks or {}
            if "wall_p1_m" in c and "volume_trimesh_m3" in c:
                checked += 1
                walls.append(float(c["wall_p1_m"]))
            ext = c.get("bed_extent_m")
            # the part's extent in its print orientation, within the bed axis by axis
            if ext is not None and all(e <= b + 1e-9 for e, b in zip(ext, o.bed)):
                on_bed += 1
        seats = {(s.module, s.leg, s.end) for p in parts.mounts for s in p.seats}
        return cls(parts=len(parts), parts_checked=checked,
                   min_wall_p1_m=min(walls) if walls else math.nan, min_wall_m=float(o.min_wall),
                   parts_on_bed=on_bed, joints_carried=len(seats),
                   joints_required=2 * 6 * 2, mounts=len(parts.mounts),
                   mounts_in_design=len(design.mounts),
                   overlap_pairs_tested=int(parts.report.get("overlap_pairs_tested") or 0))


@dataclass(frozen=True)
class SimSummary(_Result):
    """The MuJoCo run's headline figures (SI): status ("ok" / "diverged"), simulated time,
    peak loop-closure gap, peak tracking error |L_true - L_cmd| and the fraction of samples
    with a saturated motor voltage."""

    status: str
    duration_s: float
    peak_loop_violation_m: float
    tracking_max_m: float
    voltage_saturated_fraction: float

    @property
    def ok(self) -> bool:
        return self.status == "ok"


# --------------------------------------------------------------------------------------------
# Checks and the run record
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Check(_Result):
    """One pass/fail line: the measured ``value`` against ``threshold`` in ``unit``.

    ``passed`` is ``value >= threshold`` (or ``<=`` with ``sense="max"``) for a finite value; a
    check without a measured figure (a failed stage) has ``value`` None. ``subject`` names what
    was checked (a module, a ring, the kit), for the viewer to highlight it."""

    name: str
    passed: bool
    value: float | None
    threshold: float | None
    unit: str
    detail: str
    sense: str = "min"
    subject: str = ""

    @classmethod
    def measured(cls, name: str, value: float, threshold: float, unit: str, detail: str,
                 sense: str = "min", subject: str = "") -> "Check":
        v = float(value)
        ok = math.isfinite(v) and (v >= threshold if sense == "min" else v <= threshold)
        return cls(name, bool(ok), v, float(threshold), unit, detail, sense, subject)


@dataclass(frozen=True)
class StageRecord(_Result):
    """One stage of a run, as ``run.json`` records it.

    folder: the stage's sub-folder of the run folder. inputs / outputs: ``{path: sha256}``, paths
    relative to the run folder (an input outside it, such as the scan, keeps its absolute path).
    A stage's record is *chained* when every input it names was the output of an earlier stage
    with the same hash (or is the run's scan) and its outputs are still on disk with those hashes.
    """

    name: str
    folder: str
    ok: bool = False
    seconds: float = 0.0
    error: str = ""
    inputs: dict = field(default_factory=dict)
    outputs: dict = field(default_factory=dict)


def read_run(doc: dict) -> dict:
    """A ``run.json`` document in the current form (version 2). Version 1 (no ``schema_version``,
    stages without hashes, checks with name / passed / detail only) is upgraded: hashes empty,
    checks without measured values. Raises BraceDesignError for anything else."""
    if not isinstance(doc, dict):
        raise BraceDesignError("run.json is not a JSON object; re-run brace-design run")
    ver = doc.get("schema_version", 1)
    if ver == RUN_SCHEMA_VERSION:
        return doc
    if ver != 1:
        raise BraceDesignError(f"run.json schema_version {ver} is not supported (this brace-design "
                               f"reads 1 and {RUN_SCHEMA_VERSION}); re-run brace-design run")
    up = dict(doc)
    up["schema_version"] = RUN_SCHEMA_VERSION
    up["stages"] = [StageRecord(s["name"], s["folder"], bool(s.get("ok")), float(s.get("seconds", 0.0)),
                                s.get("error", "")).to_dict() for s in doc.get("stages", [])]
    up["checks"] = [Check(c["name"], bool(c["passed"]), None, None, "", c.get("detail", "")).to_dict()
                    for c in doc.get("checks", [])]
    return up
