"""The clinical prescription: what each module of the brace must allow or impose.

A :class:`Prescription` names, per module, the motion modes the brace must reach (Ray et al. 2023
section 5.2: flexion, lateral bending, axial rotation, the three-point mode = axial rotation with a
shift along y, and plain translations), each with an amplitude in mm or degrees, plus an optional
held correction (the centre the motion is taken about). It is what an orthotist writes; the
optimiser needs a ``model.TaskSpace`` per module, which :meth:`Prescription.task` builds as
``combine`` says:

* ``"blends"`` (the default, ``kinematics.taskspace.mode_hull_task_space``): every mode at full
  amplitude in both directions, one at a time, and every blend of modes whose fractions of their
  amplitudes sum to at most 1 (half flexion with half axial rotation): the modes' convex hull;
* ``"ellipsoid"`` (``kinematics.taskspace.mode_task_space``; the only reading of schema version 1
  files): the axis-aligned ellipsoid whose semi-axes are the single-axis amplitudes, grown until
  every combined mode's extreme lies inside it; it also asks for any two modes at 71 % of their
  amplitudes at once.

Either way every mode is inside the task space, so "the design reaches the task space at scale 1"
implies "every mode is reached at full amplitude". Why the default is ``blends``:
``docs/prescription.md``.

Units: mm and degrees here (the user's edge), SI in the ``TaskSpace``. Files: JSON or TOML with
``schema_version`` (see ``docs/prescription.md``)::

    schema_version = 2
    name = "mine"
    combine = "blends"    # or "ellipsoid"
    [lower.modes]
    flexion = 6           # deg
    lateral_shift = 20    # mm
    three_point = [6, 4]  # [mm along y, deg about z]
    [lower.correction]
    y = 5                 # mm, held
    [upper.modes]
    axial_rotation = 10

Axes (the module's lower ring frame, ``kinematics.taskspace.displaced_pose``): x lateral,
y antero-posterior, z up; rx = flexion/extension, ry = lateral bending, rz = axial rotation.
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import BraceDesignError
from .kinematics.taskspace import mode_hull_task_space, mode_task_space
from .model import TaskSpace

#: Version 2 added ``combine``; a version 1 file meant the ellipsoid (its only reading then).
SCHEMA_VERSION = 2
#: How a module's modes combine into its task space (``Prescription.combine``):
#: ``"blends"``: every mode at full amplitude, one at a time, and every blend of them with the
#: fractions of their amplitudes summing to at most 1 (the modes' convex hull,
#: ``kinematics.taskspace.mode_hull_task_space``); ``"ellipsoid"``: the ellipsoid through the
#: single-axis amplitudes (``mode_task_space``), which also asks for any two modes at 71 % at once.
COMBINE = ("blends", "ellipsoid")
MODULES = ("lower", "upper")
AXES = ("x", "y", "z", "rx", "ry", "rz")
#: mode name -> (DOF indices, unit per DOF). The three-point mode moves y and rz together.
MODES: dict[str, tuple[tuple[int, ...], tuple[str, ...]]] = {
    "lateral_shift": ((0,), ("mm",)),
    "ap_shift": ((1,), ("mm",)),
    "heave": ((2,), ("mm",)),
    "flexion": ((3,), ("deg",)),
    "lateral_bending": ((4,), ("deg",)),
    "axial_rotation": ((5,), ("deg",)),
    "three_point": ((1, 5), ("mm", "deg")),
}
#: plain words for reports
MODE_WORDS = {"lateral_shift": "lateral shift", "ap_shift": "antero-posterior shift",
              "heave": "vertical shift", "flexion": "flexion", "lateral_bending": "lateral bending",
              "axial_rotation": "axial rotation", "three_point": "three-point (y shift with rotation)"}
#: largest amplitudes accepted (beyond them the number is a typo, not a brace)
MAX_MM, MAX_DEG = 60.0, 30.0


class PrescriptionError(BraceDesignError):
    """A prescription that cannot be used (unknown mode, bad amplitude, bad file)."""


def _unit_scale(unit: str) -> float:
    return 1e-3 if unit == "mm" else np.deg2rad(1.0)


@dataclass(frozen=True)
class Mode:
    """One motion mode: ``name`` (a key of :data:`MODES`) and its amplitudes, one per DOF of the
    mode in the units of :data:`MODES` (e.g. ``("three_point", (6.0, 4.0))`` = 6 mm along y with
    4 deg about z). The mode is reached in both directions (+-amplitude) about the centre."""

    name: str
    amplitude: tuple[float, ...]

    def __post_init__(self) -> None:
        if self.name not in MODES:
            raise PrescriptionError(f"unknown motion mode {self.name!r}; use one of "
                                    f"{', '.join(MODES)}")
        amp = self.amplitude
        if np.isscalar(amp):
            amp = (amp,)
        try:
            amp = tuple(float(a) for a in amp)
        except (TypeError, ValueError):
            raise PrescriptionError(f"mode {self.name}: amplitude {self.amplitude!r} is not a "
                                    "number; give mm or degrees") from None
        dofs, units = MODES[self.name]
        if len(amp) != len(dofs):
            want = " and ".join(units)
            raise PrescriptionError(f"mode {self.name} takes {len(dofs)} amplitude(s) ({want}), got "
                                    f"{len(amp)}; e.g. {self.name} = "
                                    f"{[6, 4] if len(dofs) == 2 else 10}")
        for a, u in zip(amp, units):
            lim = MAX_MM if u == "mm" else MAX_DEG
            if not np.isfinite(a) or a < 0:
                raise PrescriptionError(f"mode {self.name}: amplitude {a:g} {u} must be >= 0 "
                                        "(motion is taken both ways about the centre)")
            if a > lim:
                raise PrescriptionError(f"mode {self.name}: amplitude {a:g} {u} is more than the "
                                        f"{lim:g} {u} a brace module can carry; check the units")
        object.__setattr__(self, "amplitude", amp)

    @property
    def extreme(self) -> np.ndarray:
        """(6,) the + extreme of the mode as a displacement from the centre (m, rad)."""
        q = np.zeros(6)
        dofs, units = MODES[self.name]
        for i, a, u in zip(dofs, self.amplitude, units):
            q[i] = a * _unit_scale(u)
        return q

    def describe(self) -> str:
        units = MODES[self.name][1]
        return " with ".join(f"+-{a:g} {'deg' if u == 'deg' else 'mm'}" for a, u in zip(self.amplitude, units))


@dataclass(frozen=True)
class ModulePrescription:
    """Modes of one module and its held correction ``correction`` (6,): the centre of the motion,
    [x, y, z] mm and [rx, ry, rz] deg from the module's home pose (default 0)."""

    modes: tuple[Mode, ...] = ()
    correction: tuple[float, ...] = (0.0,) * 6

    def __post_init__(self) -> None:
        c = tuple(float(v) for v in self.correction)
        if len(c) != 6:
            raise PrescriptionError(f"correction needs 6 values (x, y, z mm, rx, ry, rz deg), got {len(c)}")
        for v, ax in zip(c, AXES):
            u = "deg" if ax.startswith("r") else "mm"
            lim = MAX_DEG if u == "deg" else MAX_MM
            if not np.isfinite(v) or abs(v) > lim:
                raise PrescriptionError(f"held correction {ax} = {v:g} {u} is beyond +-{lim:g} {u}; "
                                        "check the units")
        names = [m.name for m in self.modes]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise PrescriptionError(f"mode {sorted(dup)[0]} is given twice; give each mode once")
        object.__setattr__(self, "correction", c)
        object.__setattr__(self, "modes", tuple(self.modes))

    @property
    def centre(self) -> np.ndarray:
        """(6,) the held correction in SI (m, rad)."""
        return np.array([v * _unit_scale("deg" if ax.startswith("r") else "mm")
                         for v, ax in zip(self.correction, AXES)])

    def task(self, combine: str = "blends") -> TaskSpace:
        """The task space of these modes combined as ``combine`` says (:data:`COMBINE`)."""
        if not any(np.any(m.extreme > 0) for m in self.modes):
            raise PrescriptionError("a module's prescription has no motion (no mode with an amplitude "
                                    "> 0); give at least one mode")
        E = np.array([m.extreme for m in self.modes])
        if combine == "ellipsoid":
            return mode_task_space(E, self.centre)
        return mode_hull_task_space(E, self.centre)

    def to_dict(self) -> dict:
        return {"modes": {m.name: (list(m.amplitude) if len(m.amplitude) > 1 else m.amplitude[0])
                          for m in self.modes},
                "correction": {ax: v for ax, v in zip(AXES, self.correction) if v != 0.0}}

    @classmethod
    def from_dict(cls, d: dict, where: str = "module") -> "ModulePrescription":
        if not isinstance(d, dict):
            raise PrescriptionError(f"{where}: expected a table with 'modes' (and 'correction')")
        extra = set(d) - {"modes", "correction"}
        if extra:
            raise PrescriptionError(f"{where}: unknown key {sorted(extra)[0]!r}; use modes and correction")
        modes = d.get("modes", {})
        if not isinstance(modes, dict):
            raise PrescriptionError(f"{where}.modes: expected a table mode = amplitude")
        corr = d.get("correction", {}) or {}
        bad = set(corr) - set(AXES)
        if bad:
            raise PrescriptionError(f"{where}.correction: unknown axis {sorted(bad)[0]!r}; use "
                                    f"{', '.join(AXES)}")
        return cls(tuple(Mode(k, v) for k, v in modes.items()),
                   tuple(float(corr.get(ax, 0.0)) for ax in AXES))


@dataclass(frozen=True)
class Prescription:
    """Both modules' prescriptions. ``name`` is recorded with the design; ``note`` says where the
    numbers come from; ``combine``: how the modes combine into a task space (:data:`COMBINE`)."""

    name: str = "default"
    lower: ModulePrescription = field(default_factory=lambda: _default_module())
    upper: ModulePrescription = field(default_factory=lambda: _default_module())
    note: str = ""
    combine: str = "blends"

    def __post_init__(self) -> None:
        if self.combine not in COMBINE:
            raise PrescriptionError(f"combine = {self.combine!r} is not one of {', '.join(COMBINE)}; "
                                    "use blends (modes one at a time and blended) or ellipsoid")

    def module(self, m: str) -> ModulePrescription:
        if m not in MODULES:
            raise PrescriptionError(f"unknown module {m!r}; use lower or upper")
        return getattr(self, m)

    def task(self, m: str) -> TaskSpace:
        """The ``model.TaskSpace`` (SI) module ``m`` must reach (see module doc)."""
        return self.module(m).task(self.combine)

    def tasks(self) -> dict[str, TaskSpace]:
        return {m: self.task(m) for m in MODULES}

    def with_amplitude_factor(self, module: str, mode: str, factor: float) -> "Prescription":
        """The same prescription with one module's mode amplitude(s) multiplied by ``factor``."""
        mp = self.module(module)
        modes = tuple(Mode(md.name, tuple(a * factor for a in md.amplitude)) if md.name == mode else md
                      for md in mp.modes)
        new = ModulePrescription(modes, mp.correction)
        return Prescription(self.name + f" ({module} {mode} x{factor:.2f})",
                            **{k: (new if k == module else self.module(k)) for k in MODULES},
                            note=self.note, combine=self.combine)

    def to_dict(self) -> dict:
        return {"schema_version": SCHEMA_VERSION, "kind": "Prescription", "name": self.name,
                "note": self.note, "combine": self.combine, "lower": self.lower.to_dict(),
                "upper": self.upper.to_dict()}

    @classmethod
    def from_dict(cls, d: dict, where: str = "prescription") -> "Prescription":
        if not isinstance(d, dict):
            raise PrescriptionError(f"{where}: expected a table")
        v = d.get("schema_version", SCHEMA_VERSION)
        if v not in (1, SCHEMA_VERSION):
            raise PrescriptionError(f"{where}: schema_version {v} is not supported (this version "
                                    f"reads 1 and {SCHEMA_VERSION}); re-save it with this version")
        extra = set(d) - {"schema_version", "kind", "name", "note", "lower", "upper", "combine"}
        if extra or (v == 1 and "combine" in d):
            raise PrescriptionError(f"{where}: unknown key {sorted(extra or {'combine'})[0]!r}; use "
                                    "name, note, combine (schema_version 2), lower and upper")
        # version 1 files had one reading: the ellipsoid
        combine = d.get("combine", "blends" if v == SCHEMA_VERSION else "ellipsoid")
        if not isinstance(combine, str):
            raise PrescriptionError(f"{where}: combine must be a string ({' or '.join(COMBINE)})")
        mods = {}
        for m in MODULES:
            if m not in d:
                raise PrescriptionError(f"{where}: no [{m}] table; give both modules' modes")
            mods[m] = ModulePrescription.from_dict(d[m], f"{where}: {m}")
        return cls(str(d.get("name", "custom")), mods["lower"], mods["upper"], str(d.get("note", "")),
                   combine)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)

    def to_toml(self) -> str:
        def fmt(v):
            return "[" + ", ".join(f"{a:g}" for a in v) + "]" if isinstance(v, list) else f"{v:g}"
        lines = [f"schema_version = {SCHEMA_VERSION}", f"name = {json.dumps(self.name)}",
                 f"note = {json.dumps(self.note)}", f"combine = {json.dumps(self.combine)}"]
        for m in MODULES:
            d = self.module(m).to_dict()
            lines.append(f"\n[{m}.modes]")
            lines += [f"{k} = {fmt(v)}" for k, v in d["modes"].items()]
            if d["correction"]:
                lines.append(f"\n[{m}.correction]")
                lines += [f"{k} = {v:g}" for k, v in d["correction"].items()]
        return "\n".join(lines) + "\n"

    def describe(self, module: str) -> str:
        """One line: 'lateral shift +-20 mm, flexion +-6 deg, ...'."""
        mp = self.module(module)
        parts = [f"{MODE_WORDS[m.name]} {m.describe()}" for m in mp.modes]
        if any(mp.correction):
            parts.append("held at " + ", ".join(f"{ax} {v:+g} {'deg' if ax.startswith('r') else 'mm'}"
                                                for ax, v in zip(AXES, mp.correction) if v))
        return ", ".join(parts)


def _default_module() -> ModulePrescription:
    # today's single-axis extremes (DESIGN section 4) plus Ray et al.'s (2023) three-point mode at the
    # amplitude of its motion test (6 mm, 4 deg), which lies inside them
    return ModulePrescription((Mode("lateral_shift", 20.0), Mode("ap_shift", 20.0), Mode("heave", 10.0),
                               Mode("flexion", 6.0), Mode("lateral_bending", 6.0),
                               Mode("axial_rotation", 10.0), Mode("three_point", (6.0, 4.0))))


def _preset_module(**modes) -> ModulePrescription:
    return ModulePrescription(tuple(Mode(k, v) for k, v in modes.items()))


#: Presets by name (``--prescription NAME``); see docs/prescription.md for their reasoning.
PRESETS: dict[str, Prescription] = {
    "default": Prescription("default", note="single-axis extremes of the DESIGN task space "
                            "(+-20 mm x/y, +-10 mm z, +-6 deg flexion and lateral bending, +-10 deg "
                            "axial rotation) and Ray et al.'s (2023) three-point mode, both modules"),
    "ellipsoid": Prescription(
        "ellipsoid", note="the default's modes combined as the ellipsoid through them (the task "
        "space brace-design designed for before prescriptions: TaskSpace())", combine="ellipsoid"),
    "three-point": Prescription(
        "three-point", _preset_module(three_point=(10.0, 6.0), flexion=3.0, lateral_bending=3.0),
        _preset_module(three_point=(10.0, 6.0), flexion=3.0, lateral_bending=3.0),
        note="corrective three-point mode (Ray et al. 2023, section 5.2) with room for small flexion and "
             "lateral bending"),
    "flexion": Prescription(
        "flexion", _preset_module(flexion=6.0, lateral_bending=6.0),
        _preset_module(flexion=6.0, lateral_bending=6.0),
        note="sagittal and frontal bending only (Ray et al. 2023, section 5.2's flexion tests)"),
    "motion": Prescription(
        "motion", _preset_module(flexion=6.0, lateral_bending=6.0, axial_rotation=10.0),
        _preset_module(flexion=6.0, lateral_bending=6.0, axial_rotation=10.0),
        note="the patient's own rotations (flexion, lateral bending, axial rotation), no translation"),
}


def default_prescription() -> Prescription:
    return PRESETS["default"]


def load_prescription(spec: "str | Path | Prescription | None") -> Prescription:
    """A preset name, a ``.json`` / ``.toml`` file, a Prescription or None (the default)."""
    if spec is None:
        return default_prescription()
    if isinstance(spec, Prescription):
        return spec
    s = str(spec)
    if s in PRESETS:
        return PRESETS[s]
    p = Path(s)
    if p.suffix.lower() not in (".json", ".toml"):
        raise PrescriptionError(f"prescription {s!r} is neither a preset ({', '.join(PRESETS)}) nor a "
                                ".json / .toml file")
    if not p.is_file():
        raise PrescriptionError(f"{p}: prescription file not found")
    try:
        d = tomllib.loads(p.read_text()) if p.suffix.lower() == ".toml" else json.loads(p.read_text())
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as e:
        raise PrescriptionError(f"{p}: cannot read it ({e}); check the syntax") from None
    return Prescription.from_dict(d, str(p.name))
