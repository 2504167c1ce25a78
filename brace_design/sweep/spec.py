"""The sweep's specification: a typed, frozen :class:`SweepSpec`, loaded from TOML, and its cases.

At the edge (TOML) lengths are in mm and angles in degrees, and the keys say so
(``stature_mm``, ``hole_pitch_mm``, ``axial_rotation_deg``); inside everything is SI (m, rad) and
the attribute names say so (``stature_m``, ``hole_pitch_m``, ``axial_rotation_rad``).

Every *axis* (a key whose value may vary between cases) is given as a scalar, a list of values, or
a range table ``{min = .., max = .., n = ..}``: in a grid a range is ``n`` evenly spaced values
including both ends; in random sampling a range without ``n`` is drawn uniformly (integers for
integer axes), with ``n`` it is a choice among those values, and a list is a uniform choice.

A case is one point of the design space: one patient, one actuator choice, one task-space scale,
one layout, one optimiser setting and seed. Its ``case_id`` is a hash of its SI inputs (file
inputs by their content's sha256, actuators by their datasheet fields), so the same inputs always
give the same id and a sweep can be resumed, extended or re-run elsewhere.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, Optional, Union

import numpy as np
import tomli_w
from pydantic import (AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, StrictBool,
                      StrictStr, StringConstraints, TypeAdapter, ValidationError, create_model)

from ..defaults import WIDE_TOP_K
from ..errors import BraceDesignError
from ..io import resolve_named_scan, sha256_file

#: largest number of cases a spec may expand to (a typo such as n = 1000 on four axes)
MAX_CASES = 200_000
#: stature standard deviation (m) used to turn percentiles into statures: CDC growth-chart SDs
#: for 12-18 year olds are ~6-7 cm (girls) and ~7-8 cm (boys); ANSUR II adults 6.4 / 6.9 cm.
#: An approximation (a normal distribution about the generator's median stature), documented.
STATURE_SD = {"F": 0.065, "M": 0.073}
SAME = "same"
#: leg-torso clearance models: "auto" = the scan's trunk field when the patient has a scan
#: (synthetic and scan patients always; a rings.json when the scan it records is found unchanged),
#: else the ring surrogate - what `brace-design optimise` / `run` do; "scan" insists on the scan
#: (a rings.json without one is a failed row); "rings" = the ring ellipse surrogate.
TORSO_MODELS = ("auto", "scan", "rings")
#: row columns derived from the spec's torso_model that are not part of the case id: the id
#: follows the model actually used (``torso_model``), so "auto" and "scan" on a synthetic patient
#: are one case
TORSO_NOTE_COLUMNS = ("torso_model_requested", "torso_model_note")
#: the optimise stage's default prescription; not part of the case id (sweeps written before the
#: prescription axis ran at it, and their case ids stay valid)
DEFAULT_PRESCRIPTION = "default"
#: the wider search's full searches per case (``anchors.wide.WideOptions.top_k``, as
#: ``brace-design optimise``); not part of the case id at this value
DEFAULT_WIDE_TOP_K = WIDE_TOP_K
#: the anchor searches a case may run (see DesignSpace)
SEARCHES = ("fixed", "wide")


class SpecError(BraceDesignError):
    """A sweep spec that cannot be used; the message names the field and the fix."""


@dataclass(frozen=True)
class Range:
    """A continuous axis in SI units: ``n`` evenly spaced values from ``min`` to ``max``
    (grid; random with ``n``) or uniform draws in [min, max] (random without ``n``)."""

    min: float
    max: float
    n: int | None = None

    def values(self, integer: bool = False) -> tuple:
        if self.n is None:
            raise ValueError("a range without n has no grid values")
        v = np.linspace(self.min, self.max, self.n)
        return tuple(int(round(x)) for x in v) if integer else tuple(float(x) for x in v)


Axis = tuple | Range


# ------------------------------------------------------------------------------------------------
# field tables: TOML key (edge units) <-> attribute (SI)
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _F:
    key: str                 # TOML key (edge units)
    attr: str                # attribute (SI)
    kind: str                # float | int | str | bool | age | path | paths
    axis: bool = False
    factor: float = 1.0      # SI = edge / factor  (mm: 1000, deg: 180/pi)
    lo: float | None = None  # limits in edge units (inclusive)
    hi: float | None = None
    choices: tuple | None = None
    unit: str = ""
    optional: bool = False   # may be absent (None)


_DEG = 180.0 / math.pi

_SYNTH = (
    _F("age", "age", "age", axis=True, lo=10, hi=18),
    _F("sex", "sex", "str", axis=True, choices=("F", "M")),
    _F("stature_mm", "stature_m", "float", axis=True, factor=1000.0, lo=1000, hi=2200, unit="mm",
       optional=True),
    _F("stature_percentile", "stature_percentile", "float", axis=True, lo=1, hi=99, optional=True),
    _F("girth_scale", "girth_scale", "float", axis=True, lo=0.6, hi=1.6),
    _F("lateral_shift_mm", "lateral_shift_m", "float", axis=True, factor=1000.0, lo=-50, hi=50,
       unit="mm"),
    _F("axial_rotation_deg", "axial_rotation_rad", "float", axis=True, factor=_DEG, lo=-30, hi=30,
       unit="deg"),
    _F("arms", "arms", "bool"),
    _F("n_around", "n_around", "int", lo=48, hi=400),
    _F("dz_mm", "dz_m", "float", factor=1000.0, lo=1, hi=20, unit="mm"),
    _F("noise_mm", "noise_m", "float", factor=1000.0, lo=0, hi=2, unit="mm"),
    _F("torso_seed", "torso_seed", "int", lo=0),
)
_FILES = (
    _F("scans", "scans", "paths"),
    _F("rings", "rings", "paths"),
    _F("units", "units", "str", choices=("mm", "cm", "m"), optional=True),
    _F("up", "up", "str", optional=True),
    _F("front", "front", "str", optional=True),
)
_DESIGN = (
    _F("actuator", "actuator", "str", axis=True),
    _F("actuator_upper", "actuator_upper", "str", axis=True),
    _F("task_scale", "task_scale", "float", axis=True, lo=1e-3, hi=5),
    _F("shared_mid", "shared_mid", "bool", axis=True),
    _F("symmetric", "symmetric", "bool", axis=True),
    _F("hole_pitch_mm", "hole_pitch_m", "float", axis=True, factor=1000.0, lo=0, hi=200, unit="mm"),
    _F("clearance_mm", "clearance_m", "float", axis=True, factor=1000.0, lo=0, hi=100, unit="mm"),
    _F("torso_model", "torso_model", "str", axis=True, choices=TORSO_MODELS),
    _F("prescription", "prescription", "str", axis=True),
    _F("search", "search", "str", axis=True, choices=SEARCHES),
    _F("actuators_file", "actuators_file", "path", optional=True),
)
_OPT = (
    _F("budget", "budget", "float", axis=True, lo=1e-4, hi=100),
    _F("objective", "objective", "str", axis=True, choices=("lex", "gci", "force")),
    _F("seeds", "seeds", "int", axis=True, lo=0, hi=2**31 - 1),
    _F("polish", "polish", "bool"),
    _F("suggest_actuators", "suggest_actuators", "bool"),
    _F("baseline", "baseline", "bool"),
    _F("wide_top_k", "wide_top_k", "int", lo=1, hi=8),
)
_OUT = (
    _F("save_designs", "save_designs", "bool"),
    _F("batch_size", "batch_size", "int", lo=1, hi=100_000),
)
_TOP = (
    _F("name", "name", "str"),
    _F("sampling", "sampling", "str", choices=("grid", "random")),
    _F("n_samples", "n_samples", "int", lo=1, hi=MAX_CASES, optional=True),
    _F("seed", "seed", "int", lo=0, hi=2**63 - 1),
)


# ------------------------------------------------------------------------------------------------
# the spec
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SyntheticPatients:
    """Synthetic torsos (``scans.synthetic.anthropometric_params`` + ``make_torso``), SI.

    age: years 10..18 or ``"adult"``. stature_m / stature_percentile: at most one of the two
    (None = the generator's median stature for the age and sex); a percentile p gives
    median + z(p) * STATURE_SD[sex]. lateral_shift_m / axial_rotation_rad: scoliotic thorax shift
    (m, + to the patient's left, the generator's convention) and rotation (rad). n_around, dz_m:
    mesh resolution (coarse defaults: fast, rings within ~1 mm of the fine mesh). noise_m: surface
    noise s.d.; torso_seed: the generator's seed (noise, holes).
    """

    age: Axis = (15,)
    sex: Axis = ("F",)
    stature_m: Axis | None = None
    stature_percentile: Axis | None = None
    girth_scale: Axis = (1.0,)
    lateral_shift_m: Axis = (0.0,)
    axial_rotation_rad: Axis = (0.0,)
    arms: bool = True
    n_around: int = 120
    dz_m: float = 0.005
    noise_m: float = 0.0
    torso_seed: int = 1


@dataclass(frozen=True)
class FilePatients:
    """Existing inputs: torso scans (fitted with ``fitting.fit_scan_file``; ``units``/``up``/
    ``front`` as ``brace-design fit``) and ``rings.json`` files (used as they are). Absolute paths."""

    scans: tuple[str, ...] = ()
    rings: tuple[str, ...] = ()
    units: str | None = None
    up: str | None = None
    front: str | None = None


@dataclass(frozen=True)
class DesignSpace:
    """actuator / actuator_upper: catalogue names (``actuators.catalogue``) or names in
    ``actuators_file`` (``actuators.load_actuators`` format, SI); ``"same"`` = the lower module's.
    task_scale: factor on the default task ellipsoid (both modules). shared_mid: 18 mounts (True)
    or 24. hole_pitch_m: 0 = continuous angles, else holes at this pitch (m). clearance_m: ring
    padding clearance for fitted patients (m; rings.json inputs keep theirs). torso_model:
    leg-torso clearance against the scan's trunk signed-distance field (``"scan"``,
    ``scans.distance``; ~2 s more per patient and process), the rings' ellipse surrogate
    (``"rings"``), or ``"auto"`` (default): the scan whenever the patient has one, as
    ``brace-design optimise`` does (see :data:`TORSO_MODELS`). prescription: preset names
    (``prescription.PRESETS``) or prescription files (absolute paths once read; relative ones
    are relative to the spec file); the search meets it at task_scale 1 (``prescription.met``
    and the ``<module>.reach_axis.<axis>`` columns), a task_scale other than 1 scales the default
    ellipsoid instead, as ``brace-design optimise --task-scale``. search: ``"fixed"`` (the
    fitted rings, the fast search) or ``"wide"`` (``anchors.wide``: the ring heights move in
    their windows, as ``brace-design optimise`` does with a scan; the case's actuator and mount
    sharing are kept; needs the patient's scan, slower)."""

    actuator: Axis = ("L16-50-150",)
    actuator_upper: Axis = (SAME,)
    task_scale: Axis = (1.0,)
    shared_mid: Axis = (True,)
    symmetric: Axis = (True,)
    hole_pitch_m: Axis = (0.0,)
    clearance_m: Axis = (0.005,)
    torso_model: Axis = ("auto",)
    prescription: Axis = (DEFAULT_PRESCRIPTION,)
    search: Axis = ("fixed",)
    actuators_file: str | None = None


@dataclass(frozen=True)
class OptimiserOptions:
    """``anchors.optimise.optimise_anchors`` settings: budget (1 ~ 30 s per case on one core of
    the example), objective, seeds (an axis: one case per seed), polish, catalogue suggestions for
    modules short of scale 1 (slow; off by default) and the tuned symmetric baseline (its metrics
    are the ``baseline.*`` / ``ratio.*`` columns, and the search starts from it). wide_top_k:
    ring / actuator combinations the wider search (``search = "wide"``) gives a full, verified
    anchor search (``anchors.wide.WideOptions.top_k``; 2, the default, is what ``brace-design
    optimise`` does; 1 searches only the best-screened combination: about a third less time per
    case, and a case it reports not met might be met by the second combination)."""

    budget: Axis = (0.1,)
    objective: Axis = ("lex",)
    seeds: Axis = (0,)
    polish: bool = True
    suggest_actuators: bool = False
    baseline: bool = True
    wide_top_k: int = DEFAULT_WIDE_TOP_K


@dataclass(frozen=True)
class SweepSpec:
    """A design-space sweep (SI units inside). ``sampling``: ``"grid"`` (cartesian product of
    every axis, the patients listed first) or ``"random"`` (``n_samples`` draws, each axis drawn
    independently from ``numpy.random.default_rng(seed)``; duplicate draws are merged).
    ``save_designs``: write each case's design.json; ``batch_size``: rows per Parquet file."""

    name: str = "sweep"
    sampling: str = "grid"
    n_samples: int | None = None
    seed: int = 0
    synthetic: SyntheticPatients | None = None
    files: FilePatients | None = None
    design: DesignSpace = field(default_factory=DesignSpace)
    optimiser: OptimiserOptions = field(default_factory=OptimiserOptions)
    save_designs: bool = False
    batch_size: int = 8

    # -- I/O --------------------------------------------------------------------------------
    @classmethod
    def from_toml(cls, path: str | Path) -> "SweepSpec":
        """Read and check a spec file; relative paths are resolved against its folder."""
        path = Path(path)
        try:
            text = path.read_text()
        except FileNotFoundError:
            raise SpecError(f"{path}: no such sweep spec; give a TOML file (see "
                            "examples/sweeps/example.toml)") from None
        except (IsADirectoryError, UnicodeDecodeError, PermissionError) as e:
            raise SpecError(f"{path}: cannot read the sweep spec ({e}); give a TOML file") from None
        return cls.from_toml_text(text, base_dir=path.parent, where=str(path))

    @classmethod
    def from_toml_text(cls, text: str, base_dir: str | Path = ".", where: str = "spec") -> "SweepSpec":
        try:
            doc = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise SpecError(f"{where}: not valid TOML ({e}); fix the syntax") from None
        return cls.from_dict(doc, base_dir=base_dir, where=where)

    @classmethod
    def from_dict(cls, doc: dict, base_dir: str | Path = ".", where: str = "spec") -> "SweepSpec":
        """Build from a TOML-shaped dict (edge units: mm, deg). Raises SpecError."""
        return _from_dict(doc, Path(base_dir), where)

    def to_dict(self) -> dict:
        """TOML-shaped dict in edge units (mm, deg); ``from_dict(to_dict())`` gives the spec back."""
        return _to_dict(self)

    def to_toml(self) -> str:
        """The spec as TOML text (edge units, absolute paths)."""
        return dumps_toml(self.to_dict(), header=f"brace-design sweep spec {self.name!r} "
                          "(lengths in mm, angles in degrees)")

    @property
    def sha256(self) -> str:
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()

    def cases(self) -> list["Case"]:
        """The cases this spec expands to (see :func:`expand_cases`)."""
        return expand_cases(self)

    def validated(self) -> "SweepSpec":
        """The spec checked as if read from TOML (for specs built in Python): every value in
        range, cross-field rules, axes normalised to tuples (a bare ``task_scale=0.3`` becomes
        ``(0.3,)``), relative paths resolved against the working directory. Raises SpecError."""
        return _from_dict(self.to_dict(), Path.cwd(), "spec")


def load_spec(spec: "SweepSpec | str | Path") -> SweepSpec:
    """A SweepSpec (checked with :meth:`SweepSpec.validated`), or one read from a TOML path."""
    return spec.validated() if isinstance(spec, SweepSpec) else SweepSpec.from_toml(spec)


# ------------------------------------------------------------------------------------------------
# parsing and checking
# ------------------------------------------------------------------------------------------------


def _fmt(x) -> str:
    return f"{x:g}" if isinstance(x, float) else repr(x) if isinstance(x, str) else str(x)


def _range_hint(f: _F) -> str:
    if f.choices:
        return "one of " + ", ".join(repr(c) for c in f.choices)
    parts = []
    if f.kind == "age":
        return "an age in years 10..18 or 'adult'"
    if f.lo is not None and f.hi is not None:
        parts.append(f"{_fmt(f.lo)}..{_fmt(f.hi)}{(' ' + f.unit) if f.unit else ''}")
    elif f.lo is not None:
        parts.append(f">= {_fmt(f.lo)}{(' ' + f.unit) if f.unit else ''}")
    return {"float": "a number", "int": "an integer", "bool": "true or false", "str": "a string",
            "path": "a file path", "paths": "a list of file paths"}[f.kind] + \
        (f" in {parts[0]}" if parts else "")


# The declared schema: each field table above becomes a pydantic model of its TOML section
# (edge units) - types, ranges (inclusive), choices and unknown keys are checked by pydantic;
# a failure is turned into one line naming the field, the value and what is allowed.


def _no_bool_or_str(v):
    # TOML true / "3" are not numbers here (pydantic's lax mode would take them)
    if isinstance(v, (bool, str)):
        raise ValueError("not a number")
    return v


def _integral(v):
    v = _no_bool_or_str(v)
    if isinstance(v, float) and (not math.isfinite(v) or v != int(v)):
        raise ValueError("not an integer")
    return v


def _age(v):
    if isinstance(v, str) and v.lower() == "adult":
        return "adult"
    return _integral(v)


def _sex(v):
    return v.upper() if isinstance(v, str) else v


def _scalar_type(f: _F):
    """The pydantic type of one edge-unit value of field ``f``."""
    if f.kind == "bool":
        return StrictBool
    if f.kind in ("str", "path", "paths"):
        if f.choices:
            return Annotated[Literal[f.choices], BeforeValidator(_sex)] if f.attr == "sex" \
                else Literal[f.choices]
        return Annotated[StrictStr, StringConstraints(strip_whitespace=False, min_length=1),
                         AfterValidator(_non_blank)]
    if f.kind == "age":
        return Annotated[Union[Literal["adult"], Annotated[int, Field(ge=10, le=18)]],
                         BeforeValidator(_age)]
    lim = {k: v for k, v in (("ge", f.lo), ("le", f.hi)) if v is not None}
    if f.kind == "int":
        return Annotated[int, BeforeValidator(_integral), Field(**lim)]
    return Annotated[float, BeforeValidator(_no_bool_or_str), Field(allow_inf_nan=False, **lim)]


def _non_blank(v: str) -> str:
    if not v.strip():
        raise ValueError("blank")
    return v


class _RangeToml(BaseModel):
    """A range table ``{min = .., max = .., n = ..}`` (its bounds are checked as the field)."""

    model_config = ConfigDict(extra="forbid")
    min: Any
    max: Any
    n: Annotated[int, BeforeValidator(_integral), Field(ge=1)] | None = None


def _field_type(f: _F):
    t = _scalar_type(f)
    if f.kind == "paths":
        return Union[t, Annotated[list[t], Field(min_length=0)]]
    if not f.axis:
        return t
    if f.kind in ("float", "int", "age"):
        return Union[t, Annotated[list[t], Field(min_length=1)], _RangeToml]
    return Union[t, Annotated[list[t], Field(min_length=1)]]


_MODELS: dict = {}


def _model(fields: tuple):
    """The pydantic model of a section (cached per field table)."""
    key = id(fields)
    if key not in _MODELS:
        _MODELS[key] = create_model(
            "Section_" + "_".join(f.key for f in fields[:2]),
            __config__=ConfigDict(extra="forbid"),
            **{f.key: (Optional[_field_type(f)], None) for f in fields})
    return _MODELS[key]


def _explain(f: _F, v, name: str, where: str) -> SpecError:
    """The one-line error for a value of ``f`` that failed the schema: the offending element
    (list member, range bound) and what is allowed."""
    ok = TypeAdapter(_scalar_type(f))

    def fails(x) -> bool:
        try:
            ok.validate_python(x)
        except ValidationError:
            return True
        return False

    hint = _range_hint(f)
    if f.kind == "paths":
        if not isinstance(v, (str, list)):
            return SpecError(f"{where}: {name} must be a list of file paths")
        v = [v] if isinstance(v, str) else v
        bad = next((x for x in v if fails(x)), v)
        return SpecError(f"{where}: {name} = {bad!r} is not valid; use {_range_hint(dataclasses.replace(f, kind='path'))}")
    if isinstance(v, (list, dict)) and not f.axis:
        return SpecError(f"{where}: {name} takes one value, not a list or range; give {hint}")
    if isinstance(v, dict):
        if f.kind not in ("float", "int", "age"):
            return SpecError(f"{where}: {name} cannot be a range; give a list of values")
        if set(v) - {"min", "max", "n"} or not {"min", "max"} <= set(v):
            return SpecError(f"{where}: {name} range must be {{min = .., max = .., n = ..}} "
                             f"(n optional for random sampling); got keys {sorted(v)}")
        # the bounds were checked before the model (_check_range_bounds): n is what is left
        return SpecError(f"{where}: {name}.n = {v.get('n')!r} must be an integer >= 1")
    if isinstance(v, list):
        if not v:
            return SpecError(f"{where}: {name} is an empty list; give at least one value")
        v = next((x for x in v if fails(x)), v[0])
    return SpecError(f"{where}: {name} = {v!r} is not valid; use {hint}")


def _check_range_bounds(f: _F, v: dict, name: str, where: str) -> None:
    g = dataclasses.replace(f, kind="float" if f.kind == "float" else "int")
    ta = TypeAdapter(_scalar_type(g))
    for b in ("min", "max"):
        try:
            ta.validate_python(v[b])
        except ValidationError:
            raise SpecError(f"{where}: {name}.{b} = {v[b]!r} is not valid; use "
                            f"{_range_hint(g)}") from None


def _path(v: str, name: str, where: str, base: Path) -> str:
    p = (base / v).resolve() if not Path(v).is_absolute() else Path(v)
    if not p.is_file():
        raise SpecError(f"{where}: {name} = {v!r}: no such file ({p}); fix the path (relative "
                        "paths are relative to the spec file)")
    return str(p)


def _si(f: _F, v, name: str, where: str, base: Path):
    """A value that passed the schema -> its SI attribute value (tuples for axes, Range for a
    range table, absolute paths)."""
    if f.kind == "paths":
        return tuple(_path(x, name, where, base) for x in ([v] if isinstance(v, str) else v))
    if f.kind == "path":
        return _path(v, name, where, base)

    def one(x):
        return float(x) / f.factor if f.kind == "float" else int(x) if f.kind == "int" else x

    if not f.axis:
        return one(v)
    if isinstance(v, _RangeToml):
        lo, hi = one(v.min), one(v.max)
        if hi < lo:
            raise SpecError(f"{where}: {name} range has max < min; swap them")
        return Range(float(lo), float(hi), v.n)
    out = tuple(one(x) for x in (v if isinstance(v, list) else [v]))
    if len(set(out)) != len(out):
        raise SpecError(f"{where}: {name} lists a value twice; remove the duplicate")
    return out


def _section(doc: Any, fields: tuple, cls, name: str, where: str, base: Path):
    """A TOML section checked against its pydantic model, as ``cls`` (SI) or SpecError."""
    if doc is None:
        return None
    if not isinstance(doc, dict):
        raise SpecError(f"{where}: [{name}] must be a table")
    known = {f.key: f for f in fields}
    pre = name + "." if name else ""
    for k in doc:
        if k not in known:
            near = [f.key for f in fields if f.key.split("_")[0] == str(k).split("_")[0]]
            raise SpecError(f"{where}: unknown key {pre}{k}; "
                            + (f"did you mean {near[0]}? " if near else "")
                            + f"known keys: {', '.join(known)}")
    for k, v in doc.items():            # range bounds first: a range's own message names them
        if isinstance(v, dict) and known[k].axis and known[k].kind in ("float", "int", "age") \
                and {"min", "max"} <= set(v) and not set(v) - {"min", "max", "n"}:
            _check_range_bounds(known[k], v, pre + k, where)
    try:
        got = _model(fields).model_validate(doc)
    except ValidationError as e:
        k = str(e.errors()[0]["loc"][0])
        raise _explain(known[k], doc[k], pre + k, where) from None
    kw = {known[k].attr: _si(known[k], getattr(got, k), pre + k, where, base)
          for k in doc}
    return cls(**kw)


def _from_dict(doc: dict, base: Path, where: str) -> SweepSpec:
    if not isinstance(doc, dict):
        raise SpecError(f"{where}: expected a table at the top level")
    doc = dict(doc)
    sections = {k: doc.pop(k) for k in ("patients", "design", "optimiser", "output") if k in doc}
    top = _section(doc, _TOP, dict, "", where, base)
    pats = sections.get("patients", {})
    if not isinstance(pats, dict):
        raise SpecError(f"{where}: [patients] must be a table with [patients.synthetic] and/or "
                        "[patients.files]")
    for k in pats:
        if k not in ("synthetic", "files"):
            raise SpecError(f"{where}: unknown key patients.{k}; use [patients.synthetic] "
                            "(generated torsos) or [patients.files] (scans, rings.json)")
    synth = _section(pats.get("synthetic"), _SYNTH, SyntheticPatients, "patients.synthetic",
                     where, base)
    files = _section(pats.get("files"), _FILES, FilePatients, "patients.files", where, base)
    design = _section(sections.get("design", {}), _DESIGN, DesignSpace, "design", where, base)
    design = dataclasses.replace(design, prescription=tuple(
        _prescription(v, base, where) for v in design.prescription))
    opt = _section(sections.get("optimiser", {}), _OPT, OptimiserOptions, "optimiser", where, base)
    out = _section(sections.get("output", {}), _OUT, dict, "output", where, base)
    spec = SweepSpec(synthetic=synth, files=files, design=design, optimiser=opt,
                     **top, **out)
    check_spec(spec, where)
    return spec


def _prescription(v: str, base: Path, where: str) -> str:
    """A preset name as is, a prescription file as an absolute path, checked by reading it."""
    from ..prescription import PRESETS, load_prescription

    if v in PRESETS:
        return v
    if Path(v).suffix.lower() not in (".json", ".toml"):
        raise SpecError(f"{where}: design.prescription = {v!r} is neither a preset "
                        f"({', '.join(PRESETS)}) nor a .json / .toml prescription file")
    p = Path(v) if Path(v).is_absolute() else (base / v).resolve()
    try:
        load_prescription(p)
    except BraceDesignError as e:
        raise SpecError(f"{where}: design.prescription = {v!r}: {e} (relative files are "
                        "relative to the spec)") from None
    return str(p)


def check_spec(spec: SweepSpec, where: str = "spec") -> None:
    """Cross-field checks (each raises SpecError naming the field and the fix)."""
    s, fl = spec.synthetic, spec.files
    n_files = len(fl.scans) + len(fl.rings) if fl else 0
    if s is None and n_files == 0:
        raise SpecError(f"{where}: no patients; add [patients.synthetic] (e.g. age = [15]) or "
                        "[patients.files] scans = [...] / rings = [...]")
    if s is not None and s.stature_m is not None and s.stature_percentile is not None:
        raise SpecError(f"{where}: patients.synthetic gives both stature_mm and "
                        "stature_percentile; keep one")
    if spec.sampling == "grid":
        if spec.n_samples is not None:
            raise SpecError(f"{where}: n_samples is for sampling = 'random'; remove it or set "
                            "sampling = 'random'")
        for name, v in _axes(spec):
            if isinstance(v, Range) and v.n is None:
                raise SpecError(f"{where}: {name} is a range without n; a grid needs "
                                "{min = .., max = .., n = ..} (or sampling = 'random')")
    else:
        if spec.n_samples is None:
            raise SpecError(f"{where}: sampling = 'random' needs n_samples (the number of draws)")
        if s is not None and n_files:
            raise SpecError(f"{where}: random sampling draws synthetic patients or picks among "
                            "files, not both; split the spec into two sweeps")
    from ..actuators import catalogue, load_actuators
    table = dict(catalogue())
    if spec.design.actuators_file:
        table.update(load_actuators(spec.design.actuators_file))
    for key in ("actuator", "actuator_upper"):
        v = getattr(spec.design, key)
        for name in (v if isinstance(v, tuple) else ()):
            if name not in table and not (key == "actuator_upper" and name == SAME):
                raise SpecError(f"{where}: design.{key} = {name!r} is not a known actuator; choose "
                                f"from {', '.join(sorted(table))}"
                                + (" or 'same'" if key == "actuator_upper" else "")
                                + " or add it with design.actuators_file")
    n = count_cases(spec)
    if n > MAX_CASES:
        raise SpecError(f"{where}: the spec expands to {n} cases (limit {MAX_CASES}); use fewer "
                        "values or sampling = 'random'")


# ------------------------------------------------------------------------------------------------
# writing TOML (tomllib only reads; tomli_w writes)
# ------------------------------------------------------------------------------------------------


def _edge(f: _F, v):
    """SI value -> edge value (rounded to 12 significant digits so round trips are exact)."""
    if v is None:
        return None
    if isinstance(v, Range):
        d = {"min": _edge(f, v.min), "max": _edge(f, v.max)}
        if f.kind in ("int", "age"):
            d = {k: int(x) for k, x in d.items()}
        if v.n is not None:
            d["n"] = v.n
        return d
    if isinstance(v, (tuple, list)):
        return [_edge(f, x) for x in v]
    if f.kind == "float" and isinstance(v, (float, int)) and not isinstance(v, bool):
        return float(f"{v * f.factor:.12g}")
    return v


def _emit(obj, fields) -> dict:
    out = {}
    for f in fields:
        v = obj[f.attr] if isinstance(obj, dict) else getattr(obj, f.attr)
        if v is None or (f.kind == "paths" and not v):
            continue
        out[f.key] = ([v] if isinstance(v, str) else list(v)) if f.kind == "paths" else _edge(f, v)
    return out


def _to_dict(spec: SweepSpec) -> dict:
    top = _emit({"name": spec.name, "sampling": spec.sampling, "n_samples": spec.n_samples,
                 "seed": spec.seed}, _TOP)
    doc: dict = dict(top)
    pats = {}
    if spec.synthetic is not None:
        pats["synthetic"] = _emit(spec.synthetic, _SYNTH)
    if spec.files is not None:
        pats["files"] = _emit(spec.files, _FILES)
    doc["patients"] = pats
    doc["design"] = _emit(spec.design, _DESIGN)
    doc["optimiser"] = _emit(spec.optimiser, _OPT)
    doc["output"] = _emit({"save_designs": spec.save_designs, "batch_size": spec.batch_size}, _OUT)
    return doc


def dumps_toml(doc: dict, header: str = "") -> str:
    """A spec-shaped dict as TOML text (``tomli_w``; a range table is written as its own
    ``[section.key]`` table, which reads back as the same dict), after a ``# header`` line."""
    return (f"# {header}\n" if header else "") + tomli_w.dumps(doc)


# ------------------------------------------------------------------------------------------------
# cases
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    """One point of the design space.

    index: position in the spec's expansion. case_id: 16 hex digits of the sha256 of the inputs
    (file inputs by content hash, actuators by their fields). inputs: flat dict of the row's input
    columns (SI, units in the names; NaN / "" where not applicable). run: what the worker needs
    beyond the columns (file paths, generator resolution, actuator datasheets as dicts).
    """

    index: int
    case_id: str
    inputs: dict
    run: dict


def _axes(spec: SweepSpec) -> list[tuple[str, Axis]]:
    """(name, axis) for every axis, in expansion order (patients first, seeds last)."""
    out = []
    if spec.synthetic is not None:
        for f in _SYNTH:
            if f.axis and getattr(spec.synthetic, f.attr) is not None:
                out.append((f"patients.synthetic.{f.key}", getattr(spec.synthetic, f.attr)))
    for sec, fields, obj in (("design", _DESIGN, spec.design), ("optimiser", _OPT, spec.optimiser)):
        for f in fields:
            if f.axis:
                out.append((f"{sec}.{f.key}", getattr(obj, f.attr)))
    return out


def _file_patients(spec: SweepSpec) -> list[dict]:
    fl = spec.files
    if fl is None:
        return []
    return ([{"kind": "scan", "path": p} for p in fl.scans]
            + [{"kind": "rings", "path": p} for p in fl.rings])


def _kind_of(name: str) -> str:
    key = name.rsplit(".", 1)[1]
    for f in _SYNTH + _DESIGN + _OPT:
        if f.key == key:
            return f.kind
    return "float"


def count_cases(spec: SweepSpec) -> int:
    """Number of cases before duplicate merging (grid: the product of the axis lengths)."""
    if spec.sampling == "random":
        return int(spec.n_samples or 0)
    n = 1
    pat_axes = [v for k, v in _axes(spec) if k.startswith("patients.")]
    n_syn = 0
    if spec.synthetic is not None:
        n_syn = 1
        for v in pat_axes:
            n_syn *= len(v) if isinstance(v, tuple) else int(v.n)
    n = n_syn + len(_file_patients(spec))
    for k, v in _axes(spec):
        if not k.startswith("patients."):
            n *= len(v) if isinstance(v, tuple) else int(v.n)
    return n


def _grid_values(name: str, v: Axis) -> tuple:
    if isinstance(v, Range):
        return v.values(integer=_kind_of(name) in ("int", "age"))
    return v


def _draw(rng: np.random.Generator, name: str, v: Axis):
    kind = _kind_of(name)
    if isinstance(v, Range):
        if v.n is not None:
            vals = v.values(integer=kind in ("int", "age"))
            return vals[int(rng.integers(len(vals)))]
        if kind in ("int", "age"):
            return int(rng.integers(int(v.min), int(v.max) + 1))
        return float(rng.uniform(v.min, v.max))
    return v[int(rng.integers(len(v)))]


def expand_cases(spec: SweepSpec) -> list[Case]:
    """All cases of ``spec``, in a stable order, duplicates (same case id) merged.

    Grid: patients (synthetic product, then files) x design axes x optimiser axes (seeds last).
    Random: ``n_samples`` draws from ``default_rng(spec.seed)``, axis by axis in a fixed order.
    """
    axes = _axes(spec)
    pat = [(k, v) for k, v in axes if k.startswith("patients.")]
    rest = [(k, v) for k, v in axes if not k.startswith("patients.")]
    files = _file_patients(spec)
    points: list[tuple[dict, dict]] = []  # (patient choice, design choice) by axis name
    if spec.sampling == "grid":
        patients = []
        if spec.synthetic is not None:
            for combo in itertools.product(*(_grid_values(k, v) for k, v in pat)):
                patients.append({"kind": "synthetic", **dict(zip((k for k, _ in pat), combo))})
        patients += files
        for p in patients:
            for combo in itertools.product(*(_grid_values(k, v) for k, v in rest)):
                points.append((p, dict(zip((k for k, _ in rest), combo))))
    else:
        rng = np.random.default_rng(spec.seed)
        for _ in range(int(spec.n_samples)):
            if spec.synthetic is not None:
                p = {"kind": "synthetic", **{k: _draw(rng, k, v) for k, v in pat}}
            else:
                p = files[int(rng.integers(len(files)))]
            points.append((p, {k: _draw(rng, k, v) for k, v in rest}))
    actuators = _actuator_table(spec)
    cases, seen = [], set()
    for p, d in points:
        inputs, run = _case_inputs(spec, p, d, actuators)
        cid = case_id(inputs, run)
        if cid in seen:
            continue
        seen.add(cid)
        cases.append(Case(len(cases), cid, inputs, run))
    return cases


def _actuator_table(spec: SweepSpec) -> dict:
    from ..actuators import catalogue, load_actuators
    table = dict(catalogue())
    if spec.design.actuators_file:
        table.update(load_actuators(spec.design.actuators_file))
    return table


_FILE_SHA: dict = {}


def file_sha256(path: str) -> str:
    """``io.sha256_file``, remembered per (path, size, mtime): a spec names a scan once per case."""
    st = Path(path).stat()
    key = (path, st.st_size, st.st_mtime_ns)
    if key not in _FILE_SHA:
        _FILE_SHA[key] = sha256_file(path)
    return _FILE_SHA[key]


def recorded_scan(rings_path: str) -> tuple[str | None, str]:
    """The scan a rings.json was fitted to, found as ``brace-design optimise`` finds it
    (``io.resolve_named_scan``: the recorded path, then beside the rings.json, only if unchanged)
    and placeable (``T_scan_patient`` recorded). Returns (absolute path, "") or (None, why not
    in one line)."""
    name = Path(rings_path).name
    try:
        src = json.loads(Path(rings_path).read_text()).get("data", {}).get("source") or {}
    except (OSError, ValueError, AttributeError):
        return None, f"{name} cannot be read as a rings.json"
    if not isinstance(src, dict):
        return None, f"{name} cannot be read as a rings.json"
    found = resolve_named_scan(rings_path, src)
    if found.path is None:
        return None, found.how
    if "T_scan_patient" not in src:
        return None, f"{name} records no scan placement (T_scan_patient); re-fit it with brace-design fit"
    return str(found.path), ""


def synthetic_stature(age, sex: str, stature_m, percentile) -> tuple[float, float]:
    """(stature m, percentile) for a synthetic patient: given, from the percentile, or the
    generator's median for the age and sex (percentile 50)."""
    from scipy.stats import norm

    from ..scans.synthetic import anthropometric_params
    median = anthropometric_params(age, sex).stature
    if stature_m is not None:
        return float(stature_m), float("nan")
    if percentile is None:
        return float(median), 50.0
    return float(median + norm.ppf(percentile / 100.0) * STATURE_SD[sex]), float(percentile)


def _case_inputs(spec: SweepSpec, p: dict, d: dict, actuators: dict) -> tuple[dict, dict]:
    nan = float("nan")
    S = "patients.synthetic."
    if p["kind"] == "synthetic":
        age, sex = p[S + "age"], p[S + "sex"]
        stature, pct = synthetic_stature(age, sex, p.get(S + "stature_mm"),
                                         p.get(S + "stature_percentile"))
        sy = spec.synthetic
        patient = dict(patient_kind="synthetic", patient_file="", patient_file_sha256="",
                       age_y=nan if age == "adult" else float(age), adult=age == "adult", sex=sex,
                       stature_m=stature, stature_percentile=pct,
                       girth_scale=float(p[S + "girth_scale"]),
                       lateral_shift_m=float(p[S + "lateral_shift_mm"]),
                       axial_rotation_rad=float(p[S + "axial_rotation_deg"]))
        run = {"synthetic": dict(age=age, sex=sex, stature=stature,
                                 girth_scale=patient["girth_scale"],
                                 lateral_shift=patient["lateral_shift_m"],
                                 axial_rotation=patient["axial_rotation_rad"], arms=sy.arms,
                                 n_around=sy.n_around, dz=sy.dz_m, noise=sy.noise_m,
                                 seed=sy.torso_seed)}
        pid = f"synthetic {sex} {'adult' if age == 'adult' else f'{age}y'} {stature * 1000:.0f}mm"
    else:
        fl = spec.files
        sha = file_sha256(p["path"])
        patient = dict(patient_kind=p["kind"], patient_file=p["path"], patient_file_sha256=sha,
                       age_y=nan, adult=False, sex="", stature_m=nan, stature_percentile=nan,
                       girth_scale=nan, lateral_shift_m=nan, axial_rotation_rad=nan)
        run = {"file": p["path"], "file_kind": p["kind"],
               "fit": dict(units=fl.units, up=fl.up, front=fl.front)}
        pid = Path(p["path"]).name
    asked = d["design.torso_model"]
    torso_note = ""
    if p["kind"] != "rings":
        torso = "rings" if asked == "rings" else "scan"       # a fitted patient has its scan
    elif asked == "rings":
        torso = "rings"
    else:
        scan_file, why = recorded_scan(p["path"])
        if scan_file is not None:
            torso = "scan"
            run["scan_file"] = scan_file
        elif asked == "auto":
            torso, torso_note = "rings", f"auto: {why}; ring surrogate used"
        else:
            torso, torso_note = "scan", why                 # the worker fails the case with it
    act = d["design.actuator"]
    act_up = d["design.actuator_upper"]
    act_up = act if act_up == SAME else act_up
    is_rings = p["kind"] == "rings"
    inputs = dict(
        patient=pid, **patient,
        actuator=act, actuator_upper=act_up,
        task_scale=float(d["design.task_scale"]),
        shared_mid=bool(d["design.shared_mid"]), symmetric=bool(d["design.symmetric"]),
        hole_pitch_m=float(d["design.hole_pitch_mm"]), torso_model=torso,
        torso_model_requested=asked, torso_model_note=torso_note,
        clearance_m=nan if is_rings else float(d["design.clearance_mm"]),
        budget=float(d["optimiser.budget"]), objective=d["optimiser.objective"],
        polish=spec.optimiser.polish, baseline=spec.optimiser.baseline,
        suggest_actuators=spec.optimiser.suggest_actuators,
        seed=int(d["optimiser.seeds"]),
        prescription=d["design.prescription"],
        search=d["design.search"],
        wide_top_k=int(spec.optimiser.wide_top_k),
    )
    if inputs["prescription"] != DEFAULT_PRESCRIPTION and Path(inputs["prescription"]).is_file():
        run["prescription_sha256"] = file_sha256(inputs["prescription"])
    run["actuators"] = {"lower": dataclasses.asdict(actuators[act]),
                        "upper": dataclasses.asdict(actuators[act_up])}
    return inputs, run


def _canon(x):
    if isinstance(x, float):
        return "nan" if math.isnan(x) else float(f"{x:.12g}")
    if isinstance(x, dict):
        return {k: _canon(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_canon(v) for v in x]
    return x


def case_id(inputs: dict, run: dict) -> str:
    """16 hex digits of sha256 over the canonical JSON of the case's inputs (floats to 12
    significant digits; file paths replaced by their content hash; actuator datasheets in full;
    the torso model by the one used, not the one asked for: :data:`TORSO_NOTE_COLUMNS`; the
    default prescription, the fixed search and the default wide_top_k (or any, with the fixed
    search, which does not use it) left out, so ids from before those settings hold)."""
    ins = {k: v for k, v in inputs.items()
           if k not in ("patient_file", "patient") + TORSO_NOTE_COLUMNS
           and not (k == "prescription" and v == DEFAULT_PRESCRIPTION)
           and not (k == "search" and v == "fixed")
           and not (k == "wide_top_k" and (v == DEFAULT_WIDE_TOP_K or inputs.get("search") != "wide"))}
    if "prescription_sha256" in run:              # a file counts by its content, not its path
        ins.pop("prescription")
    r = {k: v for k, v in run.items() if k not in ("file", "scan_file")}
    text = json.dumps({"inputs": _canon(ins), "run": _canon(r)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]
