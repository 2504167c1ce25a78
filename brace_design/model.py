"""The data model: frozen dataclasses passed between the pipeline's stages.

Every quantity is SI (metres, radians, newtons, seconds, kilograms). Frames follow
``docs/architecture.md``:

* **patient frame P**: origin at the pelvic ring centre, x to the patient's right, y anterior, z up
  (right-handed; Ray et al.'s (2023) "x left" with y anterior and z up is left-handed, see docs);
* **ring frame R** (one per ring): origin at the ellipse centre, z normal to the ring plane (up),
  x along the lateral semi-axis ``a``, y along the antero-posterior semi-axis ``b``.

A point on a ring's inner ellipse at angle ``theta`` (radians, from +x towards +y, i.e. 0 = right,
pi/2 = anterior, pi = left, 3pi/2 = posterior) is ``(a cos theta, b sin theta, 0)`` in R.

Arrays stored in the model are made read-only so a frozen object stays frozen. Objects serialise
to versioned JSON with :func:`to_json` / :func:`from_json`; ``SCHEMA_VERSION`` changes whenever a
field changes meaning.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from . import defaults as D

SCHEMA_VERSION = 1

RingLevel = Literal["pelvic", "mid", "upper"]
RING_LEVELS: tuple[str, ...] = ("pelvic", "mid", "upper")
#: the rings each module spans: (lower ring, upper ring): base joints on the first, platform
#: joints on the second
MODULE_RINGS = {"lower": ("pelvic", "mid"), "upper": ("mid", "upper")}
ModuleName = Literal["lower", "upper"]
MODULE_NAMES: tuple[str, ...] = ("lower", "upper")


def _frozen_array(x: Any, shape: tuple[int, ...] | None = None, name: str = "array") -> np.ndarray:
    """Copy ``x`` to a read-only float64 array, checking shape and finiteness."""
    arr = np.array(x, dtype=float, copy=True)
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    arr.setflags(write=False)
    return arr


def _set(obj: Any, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)


# --------------------------------------------------------------------------------------------
# Rings
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RingFit:
    """How well a ring's ellipse fits its trunk section (filled in by ``fitting``).

    rms_residual: RMS algebraic-fit residual of the section points to the section's own
        least-squares ellipse (m); says how elliptical the trunk is at this level.
    min_clearance: smallest distance from the trunk section to the ring's inner ellipse (m),
        measured, not assumed; >= the requested clearance minus the solver tolerance.
    n_points: number of section points used.
    method: e.g. ``"enclosing-logdet-clarabel"``.
    """

    rms_residual: float
    min_clearance: float
    n_points: int
    method: str


@dataclass(frozen=True, eq=False)
class Ring:
    """One elliptical ring of the brace.

    level: ``"pelvic"``, ``"mid"`` or ``"upper"``.
    p_PR: (3,) origin of the ring frame (ellipse centre) in the patient frame (m).
    R_PR: (3, 3) rotation from ring frame to patient frame (columns = ring axes in P).
    a, b: semi-axes of the ring's **inner** ellipse (m) along ring x (lateral) and y (AP);
        the inner ellipse already includes the padding clearance.
    band_width: height of the band along ring z (m); the band spans z in [-w/2, +w/2].
    thickness: radial thickness of the band (m), outward from the inner ellipse.
    clearance: padding clearance between trunk and inner ellipse that was requested (m).
    landmark: anatomical landmark the level was placed at (e.g. ``"iliac_crest"``).
    fit: fit quality, or None for rings entered by hand.
    """

    level: str
    p_PR: np.ndarray
    R_PR: np.ndarray
    a: float
    b: float
    band_width: float = 0.040
    thickness: float = 0.006
    clearance: float = D.RING_CLEARANCE
    landmark: str = ""
    fit: RingFit | None = None

    def __post_init__(self) -> None:
        if self.level not in RING_LEVELS:
            raise ValueError(f"ring level {self.level!r} is not one of {RING_LEVELS}")
        _set(self, "p_PR", _frozen_array(self.p_PR, (3,), f"{self.level} ring p_PR"))
        R = _frozen_array(self.R_PR, (3, 3), f"{self.level} ring R_PR")
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise ValueError(f"{self.level} ring R_PR is not a rotation matrix")
        _set(self, "R_PR", R)
        for name in ("a", "b", "band_width", "thickness"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"{self.level} ring {name} must be > 0, got {v}")
            _set(self, name, v)

    @property
    def T_PR(self) -> np.ndarray:
        """(4, 4) homogeneous pose of the ring frame in the patient frame."""
        T = np.eye(4)
        T[:3, :3] = self.R_PR
        T[:3, 3] = self.p_PR
        return T

    @property
    def height(self) -> float:
        """Height of the ring centre above the pelvic ring centre (m)."""
        return float(self.p_PR[2])

    def point(self, theta: np.ndarray | float, radial: np.ndarray | float = 0.0,
              dz: np.ndarray | float = 0.0) -> np.ndarray:
        """Points in the ring frame at angle ``theta`` (rad), offset along the ellipse's outward
        normal by ``radial`` (m) and along ring z by ``dz`` (m). Shapes broadcast; returns (..., 3).
        """
        theta, radial, dz = np.broadcast_arrays(np.asarray(theta, float), np.asarray(radial, float),
                                                np.asarray(dz, float))
        c, s = np.cos(theta), np.sin(theta)
        n = np.stack([self.b * c, self.a * s], axis=-1)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        xy = np.stack([self.a * c, self.b * s], axis=-1) + radial[..., None] * n
        return np.concatenate([xy, dz[..., None]], axis=-1)


@dataclass(frozen=True, eq=False)
class RingSet:
    """The three rings of one brace, in the patient frame (origin at the pelvic ring centre).

    source: free-form provenance (scan file, its sha256, units and axes chosen, levels ...).
    """

    pelvic: Ring
    mid: Ring
    upper: Ring
    source: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for lvl in RING_LEVELS:
            if getattr(self, lvl).level != lvl:
                raise ValueError(f"RingSet.{lvl} holds a ring of level {getattr(self, lvl).level!r}")
        if not (self.pelvic.height < self.mid.height < self.upper.height):
            raise ValueError("rings must be ordered pelvic < mid < upper in height")

    def __iter__(self):
        return iter((self.pelvic, self.mid, self.upper))

    def __getitem__(self, level: str) -> Ring:
        if level not in RING_LEVELS:
            raise KeyError(level)
        return getattr(self, level)

    def T_lower_upper(self, module: str) -> np.ndarray:
        """(4, 4) home pose of a module: its upper ring frame in its lower ring frame."""
        lo, up = {"lower": (self.pelvic, self.mid), "upper": (self.mid, self.upper)}[module]
        return np.linalg.inv(lo.T_PR) @ up.T_PR


# --------------------------------------------------------------------------------------------
# Actuators and modules
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ActuatorSpec:
    """A linear actuator and the joints that carry it.

    closed_length: hole-to-hole length fully retracted (m), from the datasheet.
    stroke: travel (m).
    joint_extra: length the two universal joints and the load cell add to the hole-to-hole
        length (m); the effective leg length is joint centre to joint centre.
    max_force: force limit (N) the design may ask of it (datasheet peak/stall force).
    no_load_speed: speed with no load at ``supply_voltage`` (m/s).
    backdrive_force: force needed to back-drive the unpowered gearbox (N).
    side_load: datasheet side-load limit (N).
    body_diameter: diameter of the actuator body (m) for leg-leg interference; the L16's body
        is a 24 x 15 mm section, its circumscribed diameter is used by default.
    mass: actuator mass (kg).
    gear_ratio: gearbox ratio (e.g. 150 for 150:1).
    supply_voltage: nominal voltage (V).
    pot_linearity: potentiometer linearity as a fraction of stroke.
    backlash: mechanical backlash (m).
    duty_cycle: allowed duty cycle (fraction).
    source: where the numbers come from.
    """

    name: str
    closed_length: float
    stroke: float
    max_force: float
    no_load_speed: float
    joint_extra: float = 0.030
    backdrive_force: float = 0.0
    side_load: float = 0.0
    body_diameter: float = 0.028
    mass: float = 0.06
    gear_ratio: float = 1.0
    supply_voltage: float = 12.0
    pot_linearity: float = 0.02
    backlash: float = 0.00025
    duty_cycle: float = 0.2
    source: str = ""

    def __post_init__(self) -> None:
        for name in ("closed_length", "stroke", "max_force", "no_load_speed"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"actuator {self.name!r}: {name} must be > 0, got {v}")

    @property
    def L_min(self) -> float:
        """Shortest effective leg length, joint centre to joint centre (m)."""
        return self.closed_length + self.joint_extra

    @property
    def L_max(self) -> float:
        """Longest effective leg length (m)."""
        return self.L_min + self.stroke


@dataclass(frozen=True, eq=False)
class ModuleGeometry:
    """One Stewart-Gough module: any 6-6 geometry.

    name: ``"lower"`` (pelvic -> mid) or ``"upper"`` (mid -> upper).
    p_base: (6, 3) base joint centres a_i in the lower ring frame (m).
    p_platform: (6, 3) platform joint centres b_i in the upper ring frame (m).
    T_home: (4, 4) home pose of the upper ring frame in the lower ring frame.
    actuator: the actuator on every leg.
    bend_limit: largest universal-joint bend angle (rad) between leg and joint axis, both ends.
    axis_base, axis_platform: (6, 3) unit joint axes (mount directions) in their ring frames;
        None -> the leg direction at the home pose.
    """

    name: str
    p_base: np.ndarray
    p_platform: np.ndarray
    T_home: np.ndarray
    actuator: ActuatorSpec
    bend_limit: float = np.deg2rad(40.0)
    axis_base: np.ndarray | None = None
    axis_platform: np.ndarray | None = None

    def __post_init__(self) -> None:
        _set(self, "p_base", _frozen_array(self.p_base, (6, 3), f"{self.name} module p_base"))
        _set(self, "p_platform", _frozen_array(self.p_platform, (6, 3), f"{self.name} module p_platform"))
        _set(self, "T_home", _frozen_array(self.T_home, (4, 4), f"{self.name} module T_home"))
        for nm in ("axis_base", "axis_platform"):
            v = getattr(self, nm)
            if v is not None:
                v = np.array(v, float)
                v = v / np.linalg.norm(v, axis=-1, keepdims=True)
                _set(self, nm, _frozen_array(v, (6, 3), f"{self.name} module {nm}"))
        for nm, pts in (("p_base", self.p_base), ("p_platform", self.p_platform)):
            d = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(6)
            if d.min() < 1e-6:
                raise ValueError(f"{self.name} module {nm}: two anchors coincide")
            if np.linalg.matrix_rank(pts - pts.mean(0), tol=1e-6) < 2:
                raise ValueError(f"{self.name} module {nm}: anchors are collinear")


# --------------------------------------------------------------------------------------------
# Task space and loads
# --------------------------------------------------------------------------------------------

#: Default semi-axes of the required task-space ellipsoid (x, y, z in m; rx, ry, rz in rad).
DEFAULT_TASK_SEMI_AXES = (0.020, 0.020, 0.010, np.deg2rad(6.0), np.deg2rad(6.0), np.deg2rad(10.0))


@dataclass(frozen=True, eq=False)
class TaskSpace:
    """Poses a module must reach, as displacements ``q = [x, y, z, rx, ry, rz]`` of its upper ring
    from its home pose (see ``kinematics.taskspace.displaced_pose`` for the composition).

    kind: ``"ellipsoid"`` (sum (q_i - c_i)^2 / s_i^2 <= 1), ``"box"`` (|q_i - c_i| <= s_i),
        ``"poses"`` (exactly the listed displacements) or ``"hull"`` (the convex hull of
        ``c +- g_m`` for the generators g_m in ``poses``: every generator at full amplitude in
        both directions and every blend ``c + sum w_m g_m`` with ``sum |w_m| <= 1``; the motion
        modes of a prescription, ``kinematics.taskspace.mode_hull_task_space``).
    semi_axes: (6,) semi-axes / half-widths s (m, rad). Zero means the DOF is held at its centre.
        For ``"hull"``: the region's half-extent along each DOF (max_m |g_m,i|), for display.
    centre: (6,) centre c of the region, e.g. a prescribed correction (m, rad).
    poses: (N, 6) explicit displacements for ``kind="poses"``; (M, 6) generators for ``"hull"``
        (displacements from the centre).
    scale: factor applied to semi-axes (and to listed poses / generators about the centre).
    """

    kind: str = "ellipsoid"
    semi_axes: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_TASK_SEMI_AXES))
    centre: np.ndarray = field(default_factory=lambda: np.zeros(6))
    poses: np.ndarray | None = None
    scale: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in ("ellipsoid", "box", "poses", "hull"):
            raise ValueError(f"task space kind {self.kind!r} is not ellipsoid, box, poses or hull")
        _set(self, "semi_axes", _frozen_array(self.semi_axes, (6,), "task semi_axes"))
        _set(self, "centre", _frozen_array(self.centre, (6,), "task centre"))
        if np.any(self.semi_axes < 0):
            raise ValueError("task semi_axes must be >= 0")
        if self.kind in ("poses", "hull"):
            if self.poses is None:
                raise ValueError(f"task space kind {self.kind!r} needs poses (N, 6)")
            p = np.asarray(self.poses, float)
            if p.ndim != 2 or p.shape[1] != 6 or len(p) == 0:
                raise ValueError(f"task poses: expected shape (N, 6), got {p.shape}")
            _set(self, "poses", _frozen_array(p, None, "task poses"))
        if not (np.isfinite(self.scale) and self.scale >= 0):
            raise ValueError("task scale must be >= 0")

    def scaled(self, scale: float) -> "TaskSpace":
        return dataclasses.replace(self, scale=float(scale))


@dataclass(frozen=True, eq=False)
class CorrectiveLoad:
    """The corrective load the brace must hold (three-point principle).

    A wrench on the middle ring (force along patient x, moment about patient z), reacted by the
    pelvic and upper rings. Defaults are assumptions, documented in ``docs/architecture.md``:
    76 N lateral = Boston brace total pad force 58 +- 18 N, mean + 1 SD (Chase et al., Spine 1989);
    2 N m derotation.

    lateral_force: N, along +x of the patient frame (sign picks the side of the convexity).
    derotation_moment: N m about +z.
    upper_share: fraction of the lateral reaction carried by the upper ring (rest by the pelvis).
    stiffness: optional (6, 6) torso stiffness between consecutive rings (N/m, N m/rad) so the
        load grows with displacement; None = constant load.
    safety_factor: actuator force limit is divided by this when checking the load.
    """

    lateral_force: float = 76.0
    derotation_moment: float = 2.0
    upper_share: float = 0.5
    stiffness: np.ndarray | None = None
    safety_factor: float = 1.5

    def __post_init__(self) -> None:
        if self.stiffness is not None:
            _set(self, "stiffness", _frozen_array(self.stiffness, (6, 6), "load stiffness"))
        if not (0.0 <= self.upper_share <= 1.0):
            raise ValueError("upper_share must be in [0, 1]")
        if self.safety_factor <= 0:
            raise ValueError("safety_factor must be > 0")


# --------------------------------------------------------------------------------------------
# Mounting parts and the whole design
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class MountJoint:
    """One universal-joint centre carried by a mount.

    module, leg: which leg (``"lower"``/``"upper"``, 0..5).
    end: ``"base"`` (the leg's lower end) or ``"platform"`` (its upper end).
    p_R: (3,) joint centre in the mount's ring frame (m). Equals the module's anchor.
    """

    module: str
    leg: int
    end: str
    p_R: np.ndarray

    def __post_init__(self) -> None:
        _set(self, "p_R", _frozen_array(self.p_R, (3,), "mount joint p_R"))
        if self.end not in ("base", "platform"):
            raise ValueError(f"mount joint end {self.end!r} is not base or platform")


@dataclass(frozen=True, eq=False)
class Mount:
    """A printed mounting part on a ring, holding one or two universal joints.

    name: e.g. ``"mount_mid_03"``.
    ring: ring level it sits on.
    theta: angle of the mount on the ring's ellipse (rad, ring frame convention above).
    dz: height offset of the joint centre(s) from the ring's mid-plane (m); for a shared mount the
        joints have their own ``p_R`` and this is the mount's reference.
    standoff: radial distance of the joint centre outside the band's outer surface (m).
    joints: the joints it carries.
    """

    name: str
    ring: str
    theta: float
    dz: float
    standoff: float
    joints: tuple[MountJoint, ...]


@dataclass(frozen=True, eq=False)
class BraceDesign:
    """A complete brace design: what ``optimise_anchors`` returns and ``design.json`` holds.

    modules: the lower and upper module geometries (their anchors in ring frames).
    mounts: the printed mounting parts and the joints they carry.
    task: required task space per module name.
    metrics: evaluated figures (names with units in them, e.g. ``"lower.stroke_margin_m"``).
    seed: the random seed of the optimiser.
    provenance: versions, inputs and their hashes, settings.
    """

    rings: RingSet
    lower: ModuleGeometry
    upper: ModuleGeometry
    mounts: tuple[Mount, ...]
    task_lower: TaskSpace = field(default_factory=TaskSpace)
    task_upper: TaskSpace = field(default_factory=TaskSpace)
    load: CorrectiveLoad = field(default_factory=CorrectiveLoad)
    metrics: dict = field(default_factory=dict)
    seed: int = 0
    provenance: dict = field(default_factory=dict)

    def module(self, name: str) -> ModuleGeometry:
        if name not in MODULE_NAMES:
            raise KeyError(name)
        return getattr(self, name)

    def task(self, name: str) -> TaskSpace:
        return {"lower": self.task_lower, "upper": self.task_upper}[name]


# --------------------------------------------------------------------------------------------
# Validation between stages: physical bounds and the consistency of a design
# --------------------------------------------------------------------------------------------


class ModelError(ValueError):
    """A model object that is well-formed but physically impossible or inconsistent.

    A ``ValueError`` so :func:`brace_design.io.read_model` turns it into the user's one-line
    error naming the file (the CLI exits 2)."""


@dataclass(frozen=True)
class Bounds:
    """Physical bounds a model must be within to cross a stage boundary (SI).

    The ring ranges cover children to large adults with padding (trunk half-widths 60-250 mm
    plus clearance); ring spacing is between consecutive ring centres. Change them here (or
    pass your own ``Bounds`` to :func:`validate`) for unusual patients; every reader uses
    :data:`DEFAULT_BOUNDS`.

    semi_axis: (min, max) inner-ellipse semi-axes a, b (m).
    spacing: (min, max) distance between consecutive ring centres (m).
    band_width, thickness: (min, max) band height and radial thickness (m).
    clearance: (min, max) requested padding clearance (m).
    max_tilt: largest angle between a ring's normal and the patient z axis (rad).
    standoff: (min, max) mount standoff outside the band (m).
    joint_reach: largest height of a joint centre above/below its ring's mid-plane (m).
    anchor_tol: how far a joint centre may sit from its ring-frame place (m).
    rigid_tol: tolerance on R^T R = I and on T_home matching the rings (m, and unitless).
    actuator_length: (min, max) actuator closed length and stroke (m); force (N); speed (m/s).
    """

    semi_axis: tuple[float, float] = (0.030, 0.350)
    spacing: tuple[float, float] = (0.020, 0.600)
    band_width: tuple[float, float] = (0.005, 0.200)
    thickness: tuple[float, float] = (0.001, 0.050)
    clearance: tuple[float, float] = (0.0, 0.050)
    max_tilt: float = np.deg2rad(45.0)
    standoff: tuple[float, float] = (0.0, 0.100)
    joint_reach: float = 0.150
    anchor_tol: float = 1e-3
    rigid_tol: float = 1e-6
    actuator_length: tuple[float, float] = (0.005, 1.0)
    actuator_force: tuple[float, float] = (0.1, 1e4)
    actuator_speed: tuple[float, float] = (1e-4, 1.0)


DEFAULT_BOUNDS = Bounds()

#: which ring carries each leg end
END_RING = {("lower", "base"): "pelvic", ("lower", "platform"): "mid",
            ("upper", "base"): "mid", ("upper", "platform"): "upper"}


def _mm(v: float) -> str:
    return f"{v * 1e3:.1f} mm"


def _in(name: str, v: float, lo_hi: tuple[float, float], fix: str) -> None:
    lo, hi = lo_hi
    if not (np.isfinite(v) and lo <= v <= hi):
        raise ModelError(f"{name} {_mm(v) if np.isfinite(v) else v} is outside "
                         f"{_mm(lo)}-{_mm(hi)}; {fix}")


def _check_rigid(T: np.ndarray, name: str, tol: float) -> None:
    R = T[:3, :3]
    if not (np.allclose(T[3], [0, 0, 0, 1], atol=tol) and np.allclose(R.T @ R, np.eye(3), atol=tol)
            and np.linalg.det(R) > 0):
        raise ModelError(f"{name} is not a rigid transform (rotation part not orthonormal with "
                         f"det +1, or last row not [0 0 0 1]); re-run the stage that wrote it")


def validate_ring(r: Ring, b: Bounds = DEFAULT_BOUNDS) -> Ring:
    """Raise :class:`ModelError` unless ``r`` is within ``b``; returns ``r``."""
    fix = "check the scan's units (--units) or the ring's values"
    _in(f"{r.level} ring semi-axis a", r.a, b.semi_axis, fix)
    _in(f"{r.level} ring semi-axis b", r.b, b.semi_axis, fix)
    _in(f"{r.level} ring band width", r.band_width, b.band_width, fix)
    _in(f"{r.level} ring thickness", r.thickness, b.thickness, fix)
    _in(f"{r.level} ring clearance", float(r.clearance), b.clearance, fix)
    tilt = float(np.arccos(np.clip(r.R_PR[2, 2], -1.0, 1.0)))
    if tilt > b.max_tilt:
        raise ModelError(f"{r.level} ring is tilted {np.rad2deg(tilt):.0f} deg from the patient's "
                         f"vertical (limit {np.rad2deg(b.max_tilt):.0f} deg); check --up")
    return r


def validate_rings(rs: RingSet, b: Bounds = DEFAULT_BOUNDS) -> RingSet:
    """Each ring within bounds and consecutive ring centres ``b.spacing`` apart."""
    for r in rs:
        validate_ring(r, b)
    for lo, up in (("pelvic", "mid"), ("mid", "upper")):
        d = float(np.linalg.norm(rs[up].p_PR - rs[lo].p_PR))
        _in(f"spacing of the {lo} and {up} rings", d, b.spacing,
            "check the ring heights (--height) and the scan's units")
    return rs


def validate_actuator(a: ActuatorSpec, b: Bounds = DEFAULT_BOUNDS,
                      known: dict | None = None) -> ActuatorSpec:
    """A catalogue actuator must carry the catalogue's datasheet numbers; any other must say where
    its numbers come from (``source``) and be within ``b``. ``known``: extra accepted specs."""
    from .actuators import catalogue  # actuators imports model: deferred to avoid the cycle

    table = {**catalogue(), **(known or {})}
    names = ", ".join(sorted(catalogue()))
    ref = table.get(a.name)
    if ref is not None:
        for f in ("closed_length", "stroke", "max_force", "no_load_speed"):
            if not np.isclose(getattr(a, f), getattr(ref, f), rtol=1e-9, atol=0):
                raise ModelError(f"actuator {a.name!r}: {f} {getattr(a, f):g} differs from the "
                                 f"datasheet's {getattr(ref, f):g} (SI); rename a modified "
                                 f"actuator and give its source")
    elif not str(a.source).strip():
        raise ModelError(f"unknown actuator {a.name!r}: not in the catalogue ({names}) and no "
                         f"source for its numbers; use a catalogue actuator or set its source "
                         f"(datasheet)")
    for f in ("closed_length", "stroke", "joint_extra", "body_diameter"):
        lo = 0.0 if f == "joint_extra" else b.actuator_length[0]
        _in(f"actuator {a.name!r} {f}", float(getattr(a, f)), (lo, b.actuator_length[1]),
            "fix the actuator's datasheet numbers (SI: metres)")
    for f, rng in (("max_force", b.actuator_force), ("no_load_speed", b.actuator_speed)):
        v = float(getattr(a, f))
        if not (np.isfinite(v) and rng[0] <= v <= rng[1]):
            raise ModelError(f"actuator {a.name!r} {f} {v:g} is outside {rng[0]:g}-{rng[1]:g} (SI); "
                             f"fix the actuator's datasheet numbers")
    for f in ("backdrive_force", "side_load", "mass", "gear_ratio", "supply_voltage",
              "pot_linearity", "backlash", "duty_cycle"):
        v = float(getattr(a, f))
        if not (np.isfinite(v) and v >= 0):
            raise ModelError(f"actuator {a.name!r} {f} {v:g} must be finite and >= 0")
    return a


def _ring_offset(r: Ring, p: np.ndarray) -> float:
    """Signed distance (m) of the point's (x, y) outside the ring's inner ellipse, by a dense
    angle search (the ellipse's nearest point), for the anchor-on-ring check."""
    th = np.linspace(0.0, 2 * np.pi, 4096, endpoint=False)
    e = np.stack([r.a * np.cos(th), r.b * np.sin(th)], 1)
    d = np.linalg.norm(e - p[:2], axis=1).min()
    inside = (p[0] / r.a) ** 2 + (p[1] / r.b) ** 2 < 1.0
    return float(-d if inside else d)


def validate_design(d: BraceDesign, b: Bounds = DEFAULT_BOUNDS, known_actuators: dict | None = None
                    ) -> BraceDesign:
    """Raise :class:`ModelError` unless ``d`` is a complete, physically possible brace:

    rings within bounds; each module's ``T_home`` rigid and equal to the rings' relative pose;
    known actuators; exactly the mounts the layout requires (18 when the middle-ring mounts carry both modules' joints, 24 when not),
    each of the 24 leg ends on exactly one mount of the right ring, at its module's anchor, on
    the outside of its ring's band within ``b.standoff``.
    """
    validate_rings(d.rings, b)
    for m in MODULE_NAMES:
        g = d.module(m)
        _check_rigid(g.T_home, f"{m} module T_home", b.rigid_tol)
        T_ref = d.rings.T_lower_upper(m)
        err = np.abs(g.T_home - T_ref).max()
        if err > max(b.rigid_tol, 1e-9) * 10:
            raise ModelError(f"{m} module T_home differs from its rings' relative pose by "
                             f"{err:.3g} (m / rotation entries); the design and its rings do not "
                             f"belong together - re-run optimise")
        validate_actuator(g.actuator, b, known_actuators)
    for name, task in (("task_lower", d.task_lower), ("task_upper", d.task_upper)):
        if not np.isfinite(task.scale):
            raise ModelError(f"{name} scale is not finite")
    for nm in ("lateral_force", "derotation_moment", "upper_share", "safety_factor"):
        if not np.isfinite(float(getattr(d.load, nm))):
            raise ModelError(f"load {nm} is not finite")
    # mounts: every leg end exactly once, on the ring that carries it, at its anchor
    seen: dict[tuple[str, int, str], str] = {}
    for mt in d.mounts:
        if mt.ring not in RING_LEVELS:
            raise ModelError(f"mount {mt.name}: ring {mt.ring!r} is not one of {RING_LEVELS}")
        for nm in ("theta", "dz", "standoff"):
            if not np.isfinite(float(getattr(mt, nm))):
                raise ModelError(f"mount {mt.name}: {nm} is not finite")
        _in(f"mount {mt.name} standoff", float(mt.standoff), b.standoff, "re-run optimise")
        if not 1 <= len(mt.joints) <= 2:
            raise ModelError(f"mount {mt.name} carries {len(mt.joints)} joints (1 or 2 expected)")
        ring = d.rings[mt.ring]
        for j in mt.joints:
            key = (j.module, j.leg, j.end)
            if j.module not in MODULE_NAMES or not (isinstance(j.leg, (int, np.integer))
                                                    and 0 <= j.leg < 6):
                raise ModelError(f"mount {mt.name}: joint {j.module!r} leg {j.leg!r} does not exist")
            if END_RING[(j.module, j.end)] != mt.ring:
                raise ModelError(f"mount {mt.name} on the {mt.ring} ring carries the {j.module} "
                                 f"module's {j.end} joint of leg {j.leg}, which belongs on the "
                                 f"{END_RING[(j.module, j.end)]} ring")
            if key in seen:
                raise ModelError(f"{j.module} leg {j.leg} {j.end} joint is on two mounts "
                                 f"({seen[key]}, {mt.name})")
            seen[key] = mt.name
            g = d.module(j.module)
            anchor = (g.p_base if j.end == "base" else g.p_platform)[j.leg]
            gap = float(np.linalg.norm(j.p_R - anchor))
            if gap > b.anchor_tol:
                raise ModelError(f"mount {mt.name}: {j.module} leg {j.leg} {j.end} joint is "
                                 f"{_mm(gap)} from the module's anchor; re-run optimise")
            off = _ring_offset(ring, anchor) - ring.thickness
            if not (b.standoff[0] - b.anchor_tol <= off <= b.standoff[1] + b.anchor_tol) \
                    or abs(anchor[2]) > b.joint_reach:
                raise ModelError(f"{j.module} leg {j.leg} {j.end} joint is not on the {mt.ring} "
                                 f"ring ({_mm(off)} outside its band, {_mm(anchor[2])} from its "
                                 f"mid-plane); re-run optimise")
    missing = [f"{m} leg {i} {e}" for m in MODULE_NAMES for i in range(6)
               for e in ("base", "platform") if (m, i, e) not in seen]
    mids = [len(mt.joints) for mt in d.mounts if mt.ring == "mid"]
    layout = d.provenance.get("layout") if isinstance(d.provenance, dict) else None
    shared = layout.get("shared_mid") if isinstance(layout, dict) else None
    if shared is None:
        shared = bool(mids) and max(mids) == 2
    need = 18 if shared else 24
    if missing or len(d.mounts) != need:
        raise ModelError(f"the design has {len(d.mounts)} mounts, its "
                         f"{'shared' if shared else 'separate'} middle-ring layout needs {need}"
                         + (f"; no mount carries {', '.join(missing[:3])}"
                            + (f" and {len(missing) - 3} more" if len(missing) > 3 else "")
                            if missing else "")
                         + "; re-run optimise")
    return d


def validate(obj: Any, bounds: Bounds = DEFAULT_BOUNDS) -> Any:
    """Validate any model object that crosses a stage boundary (see the ``validate_*``)."""
    if isinstance(obj, BraceDesign):
        return validate_design(obj, bounds)
    if isinstance(obj, RingSet):
        return validate_rings(obj, bounds)
    if isinstance(obj, Ring):
        return validate_ring(obj, bounds)
    if isinstance(obj, ActuatorSpec):
        return validate_actuator(obj, bounds)
    return obj


# --------------------------------------------------------------------------------------------
# JSON (versioned)
# --------------------------------------------------------------------------------------------


def to_dict(obj: Any) -> Any:
    """Plain-JSON form of a model object (arrays -> nested lists)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, (list, tuple)):
        return [to_dict(x) for x in obj]
    if isinstance(obj, dict):
        return {str(k): to_dict(v) for k, v in obj.items()}
    return obj


_MAX_DEPTH = 12  # deeper than any model file: a guard against hostile nesting


def _shape_error(where: str, want: str, value: Any) -> ValueError:
    got = type(value).__name__ if not isinstance(value, (list, dict)) else (
        "a list" if isinstance(value, list) else "an object")
    return ValueError(f"{where}: expected {want}, got {got}")


def _depth(x: Any, limit: int) -> int:
    """Nesting depth of lists/dicts in ``x``, counting no further than ``limit``."""
    if limit <= 0 or not isinstance(x, (list, dict)):
        return 0
    vals = x.values() if isinstance(x, dict) else x
    return 1 + max((_depth(v, limit - 1) for v in vals), default=0)


def _from_value(tp: Any, value: Any, where: str) -> Any:
    if value is None:
        return None
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return _from_value(args[0], value, where)
    if origin is tuple:
        if not isinstance(value, list):
            raise _shape_error(where, "a list", value)
        (inner, *_) = typing.get_args(tp)
        return tuple(_from_value(inner, v, f"{where}[{k}]") for k, v in enumerate(value))
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return from_dict(tp, value, where)
    if tp is np.ndarray:
        if not isinstance(value, (list, int, float)) or isinstance(value, bool) \
                or _depth(value, 4) > 3:
            raise _shape_error(where, "a number array", value)
        try:
            return np.asarray(value, float)
        except (TypeError, ValueError):
            raise _shape_error(where, "a rectangular number array", value) from None
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _shape_error(where, "a number", value)
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value):
            raise _shape_error(where, "an integer", value)
        return int(value)
    if tp is str and not isinstance(value, str):
        raise _shape_error(where, "a string", value)
    if (tp is dict or typing.get_origin(tp) is dict) and not isinstance(value, dict):
        raise _shape_error(where, "an object", value)
    return value


def from_dict(cls: type, data: dict, where: str | None = None) -> Any:
    """Inverse of :func:`to_dict` for the dataclass ``cls``; unknown keys, wrong JSON shapes and
    wrong types are a ``ValueError`` naming the field (``where`` = its path so far)."""
    where = where or cls.__name__
    if not isinstance(data, dict):
        raise _shape_error(where, f"an object of {cls.__name__} fields", data)
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {sorted(unknown)}")
    required = {f.name for f in dataclasses.fields(cls)
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING}
    if required - set(data):
        raise ValueError(f"{where}: missing field(s) {sorted(required - set(data))}")
    kw = {k: _from_value(hints[k], v, f"{where}.{k}") for k, v in data.items()}
    if cls is BraceDesign and isinstance(kw.get("metrics"), dict):
        # strict JSON writes non-finite metrics as null: read them back as NaN ("not finite")
        kw["metrics"] = {k: (float("nan") if v is None else v) for k, v in kw["metrics"].items()}
    try:
        return cls(**kw)
    except TypeError as e:
        raise ValueError(f"{where}: {e}") from None


_KINDS = {c.__name__: c for c in (RingSet, BraceDesign, ActuatorSpec, ModuleGeometry, TaskSpace)}


def to_json(obj: Any, indent: int = 1) -> str:
    """Versioned, strict JSON text: ``{"schema_version", "kind", "units": "SI", "data"}``.

    Non-finite numbers (NaN, +-inf, e.g. a metric that could not be computed or is unbounded)
    are written as ``null`` so any JSON reader accepts the file; :func:`from_json` reads a
    ``null`` metric back as NaN."""
    from .io import dumps_json  # io imports nothing of this module at import time

    kind = type(obj).__name__
    if kind not in _KINDS:
        raise TypeError(f"cannot serialise {kind}")
    doc = {"schema_version": SCHEMA_VERSION, "kind": kind, "units": "SI (m, rad, N, s, kg)",
           "data": to_dict(obj)}
    return dumps_json(doc, indent=indent)


def from_json(text: str, expect: type | None = None) -> Any:
    """Parse text written by :func:`to_json`; checks schema version and (optionally) the kind.
    Any malformed content (not JSON, nested too deep, wrong shapes or types) is a ``ValueError``."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"not valid JSON ({e.msg} at line {e.lineno})") from None
    except RecursionError:
        raise ValueError("JSON nested too deeply to be a brace-design file") from None
    if not isinstance(doc, dict) or "schema_version" not in doc or "kind" not in doc:
        raise ValueError("not a brace-design JSON file (no schema_version/kind)")
    if doc["schema_version"] != SCHEMA_VERSION:
        raise ValueError(f"schema_version {doc['schema_version']} is not supported "
                         f"(this brace-design reads {SCHEMA_VERSION}); re-run the stage that wrote it")
    cls = _KINDS.get(doc["kind"]) if isinstance(doc["kind"], str) else None
    if cls is None:
        raise ValueError(f"unknown kind {doc['kind']!r}")
    if expect is not None and cls is not expect:
        raise ValueError(f"expected a {expect.__name__} file, got a {doc['kind']} file")
    if _depth(doc.get("data"), _MAX_DEPTH + 1) > _MAX_DEPTH:
        raise ValueError(f"data nested deeper than {_MAX_DEPTH} levels; not a brace-design file")
    try:
        return from_dict(cls, doc["data"] if "data" in doc else None, "data")
    except RecursionError:
        raise ValueError("data nested too deeply to be a brace-design file") from None
