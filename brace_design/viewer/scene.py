"""Pure scene description of a brace for the viewer: frozen primitives, no server, no I/O.

Everything here is SI (m, rad) in the **patient frame P** (x = patient's right, y anterior, z up;
origin at the pelvic ring centre). The viser adapter (:mod:`brace_design.viewer.app`) only turns
these primitives into scene nodes; the logic lives here so it is unit-testable without a server.

Two layers:

* :func:`build_scene` -> :class:`Scene`: the static parts (scan, rings, mounts) as meshes whose
  vertices are in P **at the home pose**, each ``attached_to`` the ring that carries it
  (``"patient"`` = never moves), plus the ring frames and the legs at the home pose.
* :func:`pose_view` -> :class:`PoseView`: for ring poses of the mid and upper rings, the rigid
  motion of every ring's meshes from home (``ring_delta``), the 12 legs as cylinders between their
  joint centres, the joint markers, leg-leg clearance markers, and the engine's figures (lengths
  by the kinematics engine's IK, stroke margins, U-joint bends, leg-leg clearance, violations).

Poses come from sliders as task-space displacements of each module (``BracePose.from_displacements``,
the composition of :func:`brace_design.kinematics.taskspace.displaced_pose`) or from a SimLog's
ring poses (``BracePose(T_P_mid, T_P_upper)``).

Colours (RGB 0-255): a leg is red when out of its stroke, amber within ``STROKE_WARN`` (5 mm) of an
end, green otherwise; a joint marker the same against the U-joint bend limit (amber within 5 deg);
a clearance marker joins the closest points of two actuator bodies closer than ``CLEARANCE_WARN``
(5 mm; red when they overlap). An actuator body that clashes - with another body, a ring band, or
the trunk (closer than the required margin) - is drawn magenta whatever its stroke colour, so the
legs the readout lists are the legs marked in 3D. :func:`pose_checks` gives the pose's checks as
pass/fail lines with value, threshold and unit (the viewer's readout).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..kinematics import (BraceKinematics, check_interference, leg_segments, leg_torso_clearance,
                          matrix_to_pose)
from ..kinematics.interference import LEG_PAIRS
from ..kinematics.metrics import stroke_margin
# the shared quaternion helpers, under the names this module's callers (app.py) import
from ..kinematics.pose import matrix_to_quat as matrix_to_wxyz
from ..kinematics.pose import quat_z_to as z_to_wxyz
from ..kinematics.taskspace import displaced_pose
from ..model import MODULE_NAMES, RING_LEVELS, BraceDesign, Ring

__all__ = ["GREEN", "AMBER", "RED", "MAGENTA", "STROKE_WARN", "BEND_WARN", "CLEARANCE_WARN",
           "MeshPrim", "PointsPrim", "CylinderPrim", "SpherePrim", "SegmentsPrim", "FramePrim",
           "BracePose", "PoseView", "Scene", "ScanGeometry", "KitMesh", "TorsoCheck",
           "torso_check", "design_torso_model", "TORSO_MARGIN",
           "build_scene", "pose_view", "pose_checks", "ring_band_mesh", "status_colour", "leg_status",
           "slider_ranges", "jump_targets", "z_to_wxyz", "matrix_to_wxyz", "closest_points"]

RGB = tuple[int, int, int]
GREEN: RGB = (46, 160, 67)
AMBER: RGB = (240, 160, 0)
RED: RGB = (215, 38, 38)
MAGENTA: RGB = (200, 0, 200)        #: an actuator body that clashes (leg-leg, leg-band, leg-torso)
SCAN_COLOUR: RGB = (225, 190, 160)
RING_COLOURS: dict[str, RGB] = {"pelvic": (76, 114, 176), "mid": (85, 168, 104), "upper": (196, 78, 82)}
MOUNT_COLOUR: RGB = (221, 132, 82)

STROKE_WARN = 0.005                 #: m, amber when a leg is closer than this to a stroke end
BEND_WARN = float(np.deg2rad(5.0))  #: rad, amber when a U-joint is within this of its limit
CLEARANCE_WARN = 0.005              #: m, show a marker when two bodies are closer than this
ROD_RADIUS = 0.003                  #: m, radius of the thin joint-to-joint rod cylinder
JOINT_RADIUS = 0.006                #: m, radius of a joint marker sphere


def _ro(a, dtype=float) -> np.ndarray:
    a = np.array(a, dtype=dtype, copy=True)
    a.setflags(write=False)
    return a


# ---------------------------------------------------------------------------------- primitives
@dataclass(frozen=True, eq=False)
class MeshPrim:
    """A triangle mesh. vertices (V, 3) m in P at the home pose; faces (F, 3) int.
    attached_to: ``"patient"`` (static) or a ring level whose motion it follows.
    kind: ``"scan"``, ``"ring"`` or ``"mount"``; opacity in (0, 1]."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    color: RGB
    kind: str
    attached_to: str = "patient"
    opacity: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "vertices", _ro(self.vertices))
        object.__setattr__(self, "faces", _ro(self.faces, np.int64))


@dataclass(frozen=True, eq=False)
class PointsPrim:
    """A point cloud (a scan without faces): points (N, 3) m in P; point_size m."""

    name: str
    points: np.ndarray
    color: RGB
    kind: str = "scan"
    attached_to: str = "patient"
    point_size: float = 0.002

    def __post_init__(self) -> None:
        object.__setattr__(self, "points", _ro(self.points))


@dataclass(frozen=True, eq=False)
class CylinderPrim:
    """A cylinder from ``start`` to ``end`` ((3,) m in P) of ``radius`` m.
    kind: ``"rod"`` (joint centre to joint centre) or ``"body"`` (the actuator body the leg-leg
    check models: the leg axis less ``joint_extra / 2`` at each end, diameter ``body_diameter``).
    leg: brace leg index 0-11."""

    name: str
    start: np.ndarray
    end: np.ndarray
    radius: float
    color: RGB
    kind: str
    leg: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", _ro(self.start))
        object.__setattr__(self, "end", _ro(self.end))

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.end - self.start))

    @property
    def midpoint(self) -> np.ndarray:
        return 0.5 * (self.start + self.end)

    @property
    def wxyz(self) -> np.ndarray:
        """(4,) unit quaternion (w, x, y, z) turning +z onto the cylinder axis."""
        return z_to_wxyz(self.end - self.start)


@dataclass(frozen=True, eq=False)
class SpherePrim:
    """A joint marker: centre (3,) m in P, radius m; end ``"base"``/``"platform"``, leg 0-11."""

    name: str
    centre: np.ndarray
    radius: float
    color: RGB
    leg: int
    end: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", _ro(self.centre))


@dataclass(frozen=True, eq=False)
class SegmentsPrim:
    """Line segments: points (N, 2, 3) m in P, colors (N, 3) uint8; labels (N,) text."""

    name: str
    points: np.ndarray
    colors: np.ndarray
    labels: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "points", _ro(np.reshape(self.points, (-1, 2, 3))))
        object.__setattr__(self, "colors", _ro(np.reshape(self.colors, (-1, 3)), np.uint8))


@dataclass(frozen=True, eq=False)
class FramePrim:
    """A coordinate frame: T (4, 4), the ring's ``T_PR`` in P; attached_to its ring level (moves
    with ``PoseView.ring_delta``, so in the world it is ``PoseView.ring_T``)."""

    name: str
    T: np.ndarray
    attached_to: str
    axes_length: float = 0.05

    def __post_init__(self) -> None:
        object.__setattr__(self, "T", _ro(self.T))


# ---------------------------------------------------------------------------------- inputs
@dataclass(frozen=True, eq=False)
class ScanGeometry:
    """A torso scan already mapped into P: vertices (V, 3) m, faces (F, 3) int or None (points),
    as displayed (possibly decimated). source: the file it came from (for the summary); sha256:
    its content hash ("" unknown). patient_scan: the same file re-read at full resolution as a
    ``scans.Scan`` in P by ``scans.distance.scan_in_patient_frame`` (the optimiser's input for
    its trunk distance field), or None (then the field is built from ``vertices``/``faces``)."""

    vertices: np.ndarray
    faces: np.ndarray | None
    source: str = ""
    sha256: str = ""
    patient_scan: object = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "vertices", _ro(self.vertices))
        if self.faces is not None:
            object.__setattr__(self, "faces", _ro(self.faces, np.int64))


@dataclass(frozen=True, eq=False)
class KitMesh:
    """One printed part of a kit in P at the home pose: vertices (V, 3) m, faces (F, 3).
    kind ``"ring"``/``"mount"``; ring: the level it sits on."""

    name: str
    kind: str
    ring: str
    vertices: np.ndarray
    faces: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "vertices", _ro(self.vertices))
        object.__setattr__(self, "faces", _ro(self.faces, np.int64))


TORSO_MARGIN = 0.005   #: m, required leg-torso clearance when the design records none (the optimiser's default)
TORSO_POINTS = 21      #: points per leg body in the leg-torso check (the optimiser's dense verification)
SCAN_FIELD_KIND = "scan signed-distance field"   #: ``torso_model["kind"]`` of a scan-checked design


@dataclass(frozen=True, eq=False)
class TorsoCheck:
    """The torso the viewer's leg-torso clearance is measured against, chosen to be the one the
    design was checked against (its ``provenance["requirements"]["torso_model"]``).

    distance: signed distance (m, > 0 outside) from points (..., 3) in P (m) to the trunk: a
    ``scans.distance.TrunkDistanceField`` built like ``brace-design optimise`` builds it
    (``anchors.requirements.scan_trunk_distance`` of the scan in the patient frame, arms
    excluded), or the ring surrogate ``anchors.requirements.trunk_distance(rings)``.
    kind: ``"scan"`` or ``"rings"``. margin: required clearance (m; the design's
    ``torso_margin_m``). n_points: samples per leg body (``kinematics.leg_torso_clearance``).
    label: what the readout calls it. same_as_design: True when it is the very torso model the
    design's metrics were computed against (same scan sha256 / ring surrogate), so the figures
    agree with ``metrics["<module>.min_torso_margin_m"] + margin`` at the same pose."""

    distance: object
    kind: str
    margin: float = TORSO_MARGIN
    n_points: int = TORSO_POINTS
    label: str = ""
    same_as_design: bool = False

    def __call__(self, points: np.ndarray) -> np.ndarray:
        return self.distance(points)


def design_torso_model(design: BraceDesign) -> dict:
    """The design's record of the torso its leg-torso clearance was checked against ({} if none;
    designs written before the record was a dict hold a string, e.g. "ring ellipses minus
    clearance, interpolated", returned as ``{"kind": that string}``)."""
    req = (design.provenance or {}).get("requirements") or {}
    rec = req.get("torso_model")
    if isinstance(rec, str):
        return {"kind": rec}
    return dict(rec) if isinstance(rec, dict) else {}


def _scan_from_geometry(scan: ScanGeometry):
    """A ``scans.Scan`` (already in P) from displayed geometry, for the distance field."""
    from ..scans.scan import Scan

    return Scan(np.asarray(scan.vertices, float), np.asarray(scan.faces), np.eye(4),
                {"file": scan.source, "sha256": scan.sha256 or None, "kind": "mesh"})


def torso_check(design: BraceDesign, scan: ScanGeometry | None = None) -> tuple[TorsoCheck | None, list[str]]:
    """The leg-torso check of ``design`` (see :class:`TorsoCheck`) and notes for the user.

    * The design was checked against the ring surrogate (``torso_model`` kind "ring ellipses
      ...", e.g. ``optimise --no-scan``): the same surrogate, scan or not.
    * Against a scan, or the design records nothing (hand-made): the scan's trunk distance field
      with the design's recorded grid spacing and mount limits, from ``scan.patient_scan`` (the
      full-resolution scan re-read by ``scans.distance.scan_in_patient_frame``: the optimiser's
      exact input) or else from the displayed mesh (with a note when the figures may differ).
    * No mesh scan: no check (None), with a note."""
    from ..anchors.requirements import scan_trunk_distance, trunk_distance
    from ..errors import BraceDesignError

    rec = design_torso_model(design)
    req = (design.provenance or {}).get("requirements") or {}
    margin = float(req.get("torso_margin_m", TORSO_MARGIN))
    kind = str(rec.get("kind", ""))
    notes: list[str] = []
    if kind.startswith("ring"):
        return TorsoCheck(trunk_distance(design.rings), "rings", margin,
                          label="ring surrogate (ring ellipses minus clearance, interpolated; the "
                                "torso this design was checked against, not the scan)",
                          same_as_design=True), notes
    if scan is None or scan.faces is None:
        why = "no scan" if scan is None else "a point-cloud scan has no surface"
        if kind == SCAN_FIELD_KIND:
            notes.append(f"no leg-torso check: the design was checked against the scan "
                         f"{Path(str(rec.get('file', ''))).name or '(unnamed)'} and {why} is loaded "
                         "here; give it with --scan")
        elif scan is not None:
            notes.append("point-cloud scan: no leg-torso check (needs a surface)")
        return None, notes
    if kind and kind != SCAN_FIELD_KIND:
        notes.append(f"the design's torso model ({kind}) cannot be rebuilt here; the leg-torso "
                     "figure uses the scan's trunk distance field instead")
    limits = _recorded_limits(req.get("limits"))
    spacing = float(rec.get("spacing_m", 0.004))
    full = scan.patient_scan is not None
    candidates = [scan.patient_scan] if full else [_scan_from_geometry(scan)]
    if not full:        # a raw file may be inside-out: the sections need outward winding
        s0 = candidates[0]
        candidates.append(type(s0)(s0.vertices, s0.faces[:, ::-1], s0.T_scan_aligned, s0.info))
    field, err = None, None
    for sc in candidates:
        try:
            field = scan_trunk_distance(sc, design.rings, limits, spacing=spacing)
            break
        except BraceDesignError as e:
            err = e
    if field is None:
        notes.append(f"no leg-torso check: {err}")
        return None, notes
    same = (kind == SCAN_FIELD_KIND and full and bool(scan.sha256)
            and rec.get("sha256") == scan.sha256)
    if kind == SCAN_FIELD_KIND and not same:
        notes.append("the leg-torso figure is measured to "
                     + ("the displayed scan" if not full else Path(scan.source).name)
                     + ", not exactly the scan field the design was checked against (another file "
                     "or not re-read); it may differ from the design's metrics")
    if same and rec.get("z_range_m") is not None and not np.allclose(
            field.source.get("z_range_m", []), rec["z_range_m"], atol=1e-9):
        same = False
        notes.append("the trunk distance field covers other heights than the design's; the "
                     "leg-torso figure may differ from the design's metrics")
    notes += [f"trunk field: {n}" for n in field.notes]
    what = "the optimiser's field" if same else "trunk signed-distance field"
    return TorsoCheck(field, "scan", margin,
                      label=f"scanned trunk, arms excluded ({what}, {field.spacing * 1e3:g} mm grid, "
                            "~0.2 mm from the exact surface)",
                      same_as_design=same), notes


# ---------------------------------------------------------------------------------- helpers
def status_colour(margin: np.ndarray | float, warn: float) -> list[RGB]:
    """Colour per margin (any shape, flattened): RED < 0 <= AMBER < warn <= GREEN."""
    m = np.atleast_1d(np.asarray(margin, float)).ravel()
    return [RED if v < 0 else AMBER if v < warn else GREEN for v in m]


def leg_status(margin: np.ndarray | float, warn: float = STROKE_WARN) -> list[str]:
    """``"out"`` (margin < 0), ``"warn"`` (< warn) or ``"ok"`` per margin (m)."""
    m = np.atleast_1d(np.asarray(margin, float)).ravel()
    return ["out" if v < 0 else "warn" if v < warn else "ok" for v in m]


def closest_points(P0, P1, Q0, Q1, iterations: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """Closest points of segments [P0, P1] and [Q0, Q1], all (..., 3) -> ((..., 3), (..., 3)).

    The distance from P(s) to the segment Q is convex in s, so a golden-section search over
    s in [0, 1] with the exact point-segment projection converges to the minimum (the marker
    only needs sub-micrometre accuracy; the engine's ``segment_distance`` gives the figure)."""
    P0, P1, Q0, Q1 = (np.asarray(x, float) for x in (P0, P1, Q0, Q1))
    dQ = Q1 - Q0
    eQ = np.einsum("...i,...i->...", dQ, dQ)

    def on_q(X):
        t = np.einsum("...i,...i->...", X - Q0, dQ) / np.where(eQ > 0, eQ, 1.0)
        t = np.clip(np.where(eQ > 0, t, 0.0), 0.0, 1.0)
        return Q0 + t[..., None] * dQ

    def f(s):
        X = P0 + s[..., None] * (P1 - P0)
        return np.linalg.norm(X - on_q(X), axis=-1)

    g = (np.sqrt(5.0) - 1) / 2
    shape = np.broadcast_shapes(P0.shape, Q0.shape)[:-1]
    lo, hi = np.zeros(shape), np.ones(shape)
    for _ in range(iterations):
        a, b = hi - g * (hi - lo), lo + g * (hi - lo)
        left = f(a) <= f(b)
        hi = np.where(left, b, hi)
        lo = np.where(left, lo, a)
    s = 0.5 * (lo + hi)
    X = P0 + s[..., None] * (P1 - P0)
    return X, on_q(X)


def ring_band_mesh(ring: Ring, n: int = 180) -> tuple[np.ndarray, np.ndarray]:
    """The ring's band as a closed tube (stand-in when no kit is given): inner ellipse
    (``a``, ``b``) to its offset by ``thickness``, ``band_width`` tall. Returns vertices
    (4 n, 3) m in P and faces (8 n, 3), outward-facing."""
    th = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    h = ring.band_width / 2
    # section corners, counter-clockwise seen along the tangent: inner-low, outer-low, outer-high, inner-high
    corners = [(0.0, -h), (ring.thickness, -h), (ring.thickness, h), (0.0, h)]
    V = np.concatenate([ring.point(th, r, dz) for r, dz in corners])       # (4n, 3) ring frame
    V = V @ ring.R_PR.T + ring.p_PR
    F = []
    i = np.arange(n)
    j = (i + 1) % n
    for c in range(4):
        c2 = (c + 1) % 4
        a0, a1, b0, b1 = c * n + i, c * n + j, c2 * n + i, c2 * n + j
        F.append(np.stack([a0, b0, a1], 1))
        F.append(np.stack([a1, b0, b1], 1))
    F = np.concatenate(F)
    # orient outward: flip if the signed volume is negative
    tri = V[F]
    vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6
    if vol < 0:
        F = F[:, ::-1]
    return V, F


# ---------------------------------------------------------------------------------- poses
@dataclass(frozen=True, eq=False)
class BracePose:
    """Ring poses the viewer shows: T_P_mid, T_P_upper (4, 4) in P (the pelvic ring is fixed)."""

    T_P_mid: np.ndarray
    T_P_upper: np.ndarray

    def __post_init__(self) -> None:
        for nm in ("T_P_mid", "T_P_upper"):
            T = np.asarray(getattr(self, nm), float)
            if T.shape != (4, 4) or not np.all(np.isfinite(T)):
                raise ValueError(f"{nm} must be a finite (4, 4) transform")
            object.__setattr__(self, nm, _ro(T))

    @classmethod
    def home(cls, design: BraceDesign) -> "BracePose":
        return cls(*BraceKinematics.from_design(design).home_ring_poses())

    @classmethod
    def from_displacements(cls, design: BraceDesign, q_lower=None, q_upper=None) -> "BracePose":
        """Task-space displacements (6,) ``[x, y, z, rx, ry, rz]`` (m, rad) of each module's upper
        ring from its home pose (``displaced_pose``: translation in the module's lower ring frame,
        rotation about the upper ring's origin); the upper module rides on the mid ring."""
        q_lo = np.zeros(6) if q_lower is None else np.asarray(q_lower, float)
        q_up = np.zeros(6) if q_upper is None else np.asarray(q_upper, float)
        bk = BraceKinematics.from_design(design)
        T_lo = displaced_pose(design.lower.T_home, q_lo)
        T_up = displaced_pose(design.upper.T_home, q_up)
        return cls(*bk.ring_poses(T_lo, T_up))

    def displacements(self, design: BraceDesign) -> tuple[np.ndarray, np.ndarray]:
        """Inverse of :meth:`from_displacements`: (q_lower (6,), q_upper (6,)) in m, rad."""
        bk = BraceKinematics.from_design(design)
        out = []
        for geom, T in zip((design.lower, design.upper), bk.module_poses(self.T_P_mid, self.T_P_upper)):
            T0 = np.asarray(geom.T_home)
            q = np.empty(6)
            q[:3] = T[:3, 3] - T0[:3, 3]
            D = np.eye(4)
            D[:3, :3] = T[:3, :3] @ T0[:3, :3].T
            q[3:] = matrix_to_pose(D)[3:]
            out.append(q)
        return out[0], out[1]


def _joint_centres(design: BraceDesign, pose: BracePose) -> tuple[np.ndarray, np.ndarray]:
    """(12, 3) base and platform joint centres in P for ring poses ``pose``."""
    T = {"pelvic": design.rings.pelvic.T_PR, "mid": np.asarray(pose.T_P_mid),
         "upper": np.asarray(pose.T_P_upper)}
    a, b = [], []
    for geom, (lo, up) in ((design.lower, ("pelvic", "mid")), (design.upper, ("mid", "upper"))):
        a.append(geom.p_base @ T[lo][:3, :3].T + T[lo][:3, 3])
        b.append(geom.p_platform @ T[up][:3, :3].T + T[up][:3, 3])
    return np.concatenate(a), np.concatenate(b)


@dataclass(frozen=True, eq=False)
class PoseView:
    """What the viewer shows for one pose (all SI, P frame unless noted).

    ring_T: level -> (4, 4) ring frame in P. ring_delta: level -> (4, 4) rigid motion taking the
    ring's meshes (placed at the ring's ``T_PR``) to this pose (``ring_T[lvl] @ inv(T_PR)``;
    identity at home when the modules' ``T_home`` agree with the rings, as designs do).
    L: (12,) leg lengths by the engine's IK (m); stroke_margin: (12,) ``min(L - L_min, L_max - L)``.
    leg_state: (12,) ``"ok"``/``"warn"``/``"out"``. bend: (12, 2) U-joint bend (rad) at base and
    platform; bend_limit: (12,). clearance: (2, 15) body-to-body clearance (m, between the
    actuator outlines, ``kinematics.interference.leg_leg_clearances``, the checks' body model)
    of the pairs ``LEG_PAIRS`` per module (< 0 = bodies overlap).
    legs: 12 rods + 12 bodies; joints: 24 spheres; markers: clearance segments (may be empty).
    violations: one line per violated constraint (mm, deg). torso: (12,) leg body to trunk
    clearance (m, ``leg_torso_clearance`` against the :class:`TorsoCheck` of the scene: the scan's
    trunk field or the ring surrogate, whichever the design was checked against) or None.
    band: (12,) leg body to ring band clearance (m, ``kinematics.leg_band_clearance`` against
    the bands a module's legs can reach, ``anchors.requirements.bands_near``, placed at this pose;
    < 0 = the body cuts a band) or None. band_margin: required band clearance (m).
    clash: (12,) True where the leg's body clashes (leg-leg overlap, band or torso violation).
    """

    pose: BracePose
    ring_T: dict
    ring_delta: dict
    L: np.ndarray
    stroke_margin: np.ndarray
    leg_state: tuple[str, ...]
    bend: np.ndarray
    bend_limit: np.ndarray
    clearance: np.ndarray
    legs: tuple[CylinderPrim, ...]
    joints: tuple[SpherePrim, ...]
    markers: SegmentsPrim
    violations: tuple[str, ...]
    torso: np.ndarray | None = None
    band: np.ndarray | None = None
    band_margin: float = 0.0
    clash: tuple[bool, ...] = (False,) * 12

    @property
    def ok(self) -> bool:
        return not self.violations


def _leg_label(k: int) -> str:
    return f"{MODULE_NAMES[k // 6]} leg {k % 6}"


def pose_view(design: BraceDesign, pose: BracePose | None = None,
              torso: "TorsoCheck | None" = None) -> PoseView:
    """Legs, joints, clearance markers and the engine's checks for ``pose`` (default: home).
    With ``torso`` (a :class:`TorsoCheck`, see :func:`torso_check`; a bare signed-distance callable
    counts as a scan with margin ``TORSO_MARGIN``) the legs' torso clearance is checked too
    (``kinematics.leg_torso_clearance`` with ``torso.n_points`` per leg, required
    ``torso.margin``), each module against the trunk placed with its lower ring at this pose."""
    if torso is not None and not isinstance(torso, TorsoCheck):
        torso = TorsoCheck(torso, "scan", label="signed distance given")
    pose = pose or BracePose.home(design)
    bk = BraceKinematics.from_design(design)
    T_pel = np.asarray(design.rings.pelvic.T_PR)
    ring_T = {"pelvic": T_pel, "mid": np.asarray(pose.T_P_mid), "upper": np.asarray(pose.T_P_upper)}
    # meshes are placed with the rings' own frames (kit parts use T_patient_from_ring = T_PR)
    ring_delta = {lvl: ring_T[lvl] @ np.linalg.inv(design.rings[lvl].T_PR) for lvl in RING_LEVELS}

    L = np.asarray(bk.leg_lengths(pose.T_P_mid, pose.T_P_upper), float)          # engine IK
    geoms = (design.lower, design.upper)
    L_min = np.repeat([g.actuator.L_min for g in geoms], 6)
    L_max = np.repeat([g.actuator.L_max for g in geoms], 6)
    margin = np.concatenate([stroke_margin(L[6 * m:6 * m + 6], L_min[6 * m], L_max[6 * m])
                             for m in range(2)])
    states = tuple(leg_status(margin))
    colours = status_colour(margin, STROKE_WARN)

    T_mod = bk.module_poses(pose.T_P_mid, pose.T_P_upper)
    T_lower_ring = (T_pel, np.asarray(pose.T_P_mid))
    a, b = _joint_centres(design, pose)
    bend = np.zeros((12, 2))
    clearance = np.zeros((2, 15))
    bodies_S, bodies_E = np.zeros((12, 3)), np.zeros((12, 3))
    for m, (geom, T) in enumerate(zip(geoms, T_mod)):
        rep = check_interference(geom, T[None])
        bend[6 * m:6 * m + 6, 0] = rep.bend_base[0]
        bend[6 * m:6 * m + 6, 1] = rep.bend_platform[0]
        clearance[m] = rep.leg_leg_clearance[0]       # the actuator outlines (the checks' model)
        S, E = leg_segments(geom, T[None])
        Tl = T_lower_ring[m]
        bodies_S[6 * m:6 * m + 6] = S[0] @ Tl[:3, :3].T + Tl[:3, 3]
        bodies_E[6 * m:6 * m + 6] = E[0] @ Tl[:3, :3].T + Tl[:3, 3]
    bend_limit = np.repeat([g.bend_limit for g in geoms], 6)
    torso_cl = None
    if torso is not None:
        # the trunk follows the rings (kinematics.interference.trunk_points): a module's legs
        # are measured in trunk coordinates, where its lower ring sits at its fitted pose,
        # as the optimiser measures them; the scan drawn stays where it was scanned
        T_trunk = (T_pel, np.asarray(design.rings.mid.T_PR))
        torso_cl = np.concatenate([leg_torso_clearance(g, T[None], T_trunk[m], torso.distance,
                                                       n_points=torso.n_points)[0]
                                   for m, (g, T) in enumerate(zip(geoms, T_mod))])

    band_cl, band_margin = _band_clearance(design, geoms, T_mod, T_lower_ring, ring_T)
    clash = np.zeros(12, bool)
    for m in range(2):
        for p, (i, j) in enumerate(LEG_PAIRS):
            if clearance[m, p] < 0:
                clash[[6 * m + i, 6 * m + j]] = True
    if band_cl is not None:
        clash |= band_cl < band_margin
    if torso_cl is not None:
        clash |= torso_cl < torso.margin

    legs = []
    for k in range(12):
        legs.append(CylinderPrim(f"/legs/rod_{k:02d}", a[k], b[k], ROD_RADIUS, colours[k], "rod", k))
    for k in range(12):
        D = geoms[k // 6].actuator.body_diameter
        legs.append(CylinderPrim(f"/legs/body_{k:02d}", bodies_S[k], bodies_E[k], D / 2,
                                 MAGENTA if clash[k] else colours[k], "body", k))
    joints = []
    for k in range(12):
        for e, (c, ang) in enumerate(((a[k], bend[k, 0]), (b[k], bend[k, 1]))):
            end = ("base", "platform")[e]
            col = status_colour(bend_limit[k] - ang, BEND_WARN)[0]
            joints.append(SpherePrim(f"/joints/{end}_{k:02d}", c, JOINT_RADIUS, col, k, end))

    pts, cols, labels = [], [], []
    for m in range(2):
        for p, (i, j) in enumerate(LEG_PAIRS):
            c = clearance[m, p]
            if c < CLEARANCE_WARN:
                ki, kj = 6 * m + i, 6 * m + j
                X, Y = closest_points(bodies_S[ki], bodies_E[ki], bodies_S[kj], bodies_E[kj])
                pts.append(np.stack([X, Y]))
                cols.append(RED if c < 0 else AMBER)
                labels.append(f"{MODULE_NAMES[m]} legs {i}-{j}: {c * 1e3:+.1f} mm")
    markers = SegmentsPrim("/clearance", np.reshape(pts, (-1, 2, 3)), np.reshape(cols, (-1, 3)),
                           tuple(labels))

    viol = []
    for k in range(12):
        if L[k] < L_min[k]:
            viol.append(f"stroke: {_leg_label(k)} {L[k] * 1e3:.1f} mm < L_min {L_min[k] * 1e3:.1f} mm "
                        f"(short by {(L_min[k] - L[k]) * 1e3:.1f} mm)")
        elif L[k] > L_max[k]:
            viol.append(f"stroke: {_leg_label(k)} {L[k] * 1e3:.1f} mm > L_max {L_max[k] * 1e3:.1f} mm "
                        f"(long by {(L[k] - L_max[k]) * 1e3:.1f} mm)")
    for k in range(12):
        for e, end in enumerate(("base", "platform")):
            if bend[k, e] > bend_limit[k]:
                viol.append(f"U-joint bend: {_leg_label(k)} {end} {np.rad2deg(bend[k, e]):.1f} deg > "
                            f"{np.rad2deg(bend_limit[k]):.1f} deg")
    for m in range(2):
        for p, (i, j) in enumerate(LEG_PAIRS):
            if clearance[m, p] < 0:
                viol.append(f"leg-leg: {MODULE_NAMES[m]} legs {i}-{j} bodies overlap by "
                            f"{-clearance[m, p] * 1e3:.1f} mm")
    if torso_cl is not None:
        for k in range(12):
            if torso_cl[k] < torso.margin:
                what = "the ring surrogate" if torso.kind == "rings" else "the scanned trunk"
                viol.append(f"leg-torso: {_leg_label(k)} body {torso_cl[k] * 1e3:+.1f} mm from {what} "
                            f"(< {torso.margin * 1e3:g} mm)")
    if band_cl is not None:
        for k in range(12):
            if band_cl[k] < band_margin:
                viol.append(f"leg-band: {_leg_label(k)} body {band_cl[k] * 1e3:+.1f} mm from a ring band "
                            f"(< {band_margin * 1e3:g} mm)")
    return PoseView(pose, ring_T, ring_delta, _ro(L), _ro(margin), states, _ro(bend),
                    _ro(bend_limit), _ro(clearance), tuple(legs), tuple(joints), markers, tuple(viol),
                    None if torso_cl is None else _ro(torso_cl),
                    None if band_cl is None else _ro(band_cl), band_margin,
                    tuple(bool(x) for x in clash))


def _recorded_limits(rec):
    """The ``anchors.requirements.MountLimits`` a design's provenance records (a dict of its
    fields), or None when absent or from another version."""
    from ..anchors.requirements import MountLimits
    try:
        return MountLimits(**rec) if isinstance(rec, dict) else None
    except TypeError:
        return None


def _band_clearance(design: BraceDesign, geoms, T_mod, T_lower_ring, ring_T):
    """(12,) leg body to ring band clearance (m) at a pose and the required clearance (m): the
    bands each module's legs can reach (``bands_near`` with the design's recorded mount limits,
    as the optimiser checks them), each ring placed at ``ring_T``. (None, 0) without bands."""
    from ..anchors.requirements import MountLimits, bands_near
    from ..kinematics.interference import leg_band_clearance

    req = (design.provenance or {}).get("requirements") or {}
    limits = _recorded_limits(req.get("limits")) or MountLimits()
    per_module = req.get("module_limits") if isinstance(req.get("module_limits"), dict) else {}
    margin = req.get("band_margin_m", req.get("band_margin"))
    margin = float(margin) if isinstance(margin, (int, float)) else 0.0
    out = np.full(12, np.inf)
    for m, (name, geom, T) in enumerate(zip(MODULE_NAMES, geoms, T_mod)):
        bands = [dataclasses.replace(r, p_PR=ring_T[r.level][:3, 3], R_PR=ring_T[r.level][:3, :3])
                 for r in bands_near(design.rings, name, _recorded_limits(per_module.get(name)) or limits)]
        if bands:
            out[6 * m:6 * m + 6] = leg_band_clearance(geom, T[None], T_lower_ring[m], bands)[0]
    return (out, margin) if np.isfinite(out).any() else (None, 0.0)


def pose_checks(view: PoseView, design: BraceDesign, torso: "TorsoCheck | None" = None) -> list[dict]:
    """The pose's checks as pass/fail lines ``{name, passed, value, threshold, unit, detail,
    sense, subject}`` (the fields of the run's typed check; subject: the worst leg or pair)
    (value: the worst leg's figure in ``unit``; passes when it is on the right side of
    ``threshold``): stroke margin, U-joint bend, leg-leg, leg-band and (with a torso) leg-torso
    clearance. The same figures as ``view.violations``, one line per check."""
    out = []

    def line(name, vals, thr, unit, scale, what, higher_is_better=True):
        v = np.asarray(vals, float) * scale
        k = int(np.argmin(v) if higher_is_better else np.argmax(v))
        ok = bool(v[k] >= thr if higher_is_better else v[k] <= thr)
        out.append({"name": name, "passed": ok, "value": round(float(v[k]), 2), "threshold": thr,
                    "unit": unit, "detail": f"worst: {what(k)} {v[k]:+.1f} {unit}",
                    "sense": "min" if higher_is_better else "max", "subject": what(k)})

    line("stroke margin", view.stroke_margin, 0.0, "mm", 1e3, _leg_label)
    bend_left = (view.bend_limit[:, None] - view.bend).min(1)
    line("U-joint bend left", bend_left, 0.0, "deg", float(np.rad2deg(1.0)), _leg_label)
    pairs = [f"{MODULE_NAMES[m]} legs {i}-{j}" for m in range(2) for (i, j) in LEG_PAIRS]
    line("leg-leg clearance", view.clearance.reshape(-1), 0.0, "mm", 1e3, lambda k: pairs[k])
    if view.band is not None:
        line("leg-band clearance", view.band, view.band_margin * 1e3, "mm", 1e3, _leg_label)
    if view.torso is not None:
        thr = (torso.margin if torso is not None else TORSO_MARGIN) * 1e3
        line("leg-torso clearance", view.torso, thr, "mm", 1e3, _leg_label)
    return out


# ---------------------------------------------------------------------------------- sliders
def slider_ranges(design: BraceDesign, module: str, factor: float = 1.5) -> np.ndarray:
    """(6, 2) slider bounds [lo, hi] of a module's displacement (m, rad): the task space's
    centre +- ``factor`` x its (scaled) semi-axes (for ``kind="poses"``: the listed poses' span
    about the centre x ``factor``), widened to include home (0). A DOF with a zero semi-axis gets
    +-1 mm / +-1 deg so the slider still exists."""
    task = design.task(module)
    floor = np.array([1e-3] * 3 + [np.deg2rad(1.0)] * 3)
    c = np.asarray(task.centre, float)
    if task.kind == "poses":              # the listed poses' span about the centre, x factor
        q = c + (np.asarray(task.poses) - c) * task.scale
        lo, hi = c + factor * (q.min(0) - c), c + factor * (q.max(0) - c)
        lo, hi = np.minimum(lo, c - floor), np.maximum(hi, c + floor)
    else:
        s = np.asarray(task.semi_axes) * task.scale * factor
        s = np.where(s > 0, s, floor)
        lo, hi = c - s, c + s
    return np.stack([np.minimum(lo, 0.0), np.maximum(hi, 0.0)], axis=1)


def jump_targets(design: BraceDesign, module: str) -> dict[str, np.ndarray]:
    """Named displacements (6,) (m, rad) of a module for the "jump to" buttons: home, the task
    centre, the twelve axis extremes of the task space (centre +- semi-axis along one DOF, on the
    boundary of an ellipsoid or box; for a pose list, the listed poses reaching furthest along each
    DOF) and the worst sampled pose (smallest stroke margin over ``sample_task_space``; a sample,
    not the verified optimum)."""
    from ..kinematics import leg_lengths
    from ..kinematics.taskspace import sample_task_space

    task = design.task(module)
    c = np.asarray(task.centre, float)
    s = np.asarray(task.semi_axes) * task.scale
    out = {"home": np.zeros(6), "task centre": c.copy()}
    names = ("x", "y", "z", "rx", "ry", "rz")
    if task.kind == "poses":              # listed poses: the ones reaching furthest along each DOF
        q = c + (np.asarray(task.poses) - c) * task.scale
        for i, nm in enumerate(names):
            if np.ptp(q[:, i]) > 0:
                for sign, k in ((+1, int(np.argmax(q[:, i]))), (-1, int(np.argmin(q[:, i])))):
                    out[f"{'max' if sign > 0 else 'min'} {nm} (listed pose {k})"] = q[k]
    for i, nm in enumerate(names):
        if task.kind != "poses" and s[i] > 0:
            for sign in (+1, -1):
                q = c.copy()
                q[i] += sign * s[i]
                val = s[i] * 1e3 if i < 3 else np.rad2deg(s[i])
                out[f"{'+' if sign > 0 else '-'}{nm} ({val:.0f} {'mm' if i < 3 else 'deg'})"] = q
    geom = design.module(module)
    q = sample_task_space(task, n_boundary=256, n_interior=64, seed=0)
    L = leg_lengths(geom.p_base, geom.p_platform, displaced_pose(geom.T_home, q))
    m = stroke_margin(L, geom.actuator.L_min, geom.actuator.L_max).min(-1)
    out["worst sampled (stroke)"] = q[int(np.argmin(m))]
    return out


# ---------------------------------------------------------------------------------- scene
@dataclass(frozen=True, eq=False)
class Scene:
    """The static scene plus the home pose.

    meshes: scan, rings and mounts (``MeshPrim``/``PointsPrim``) in P at home; frames: the ring
    frames at home; home: :func:`pose_view` at the home pose; parts: what is shown, for the
    summary (e.g. ``{"scan": 1, "ring": 6, "mount": 18}``); notes: what is not shown and why.
    """

    design: BraceDesign
    meshes: tuple
    frames: tuple[FramePrim, ...]
    home: PoseView
    parts: dict = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    torso: TorsoCheck | None = None

    def update(self, pose: BracePose) -> PoseView:
        """The pose-dependent primitives for ``pose`` (see :func:`pose_view`), with the torso
        check of :func:`torso_check` when there is one."""
        return pose_view(self.design, pose, self.torso)


def build_scene(design: BraceDesign, *, scan: ScanGeometry | None = None,
                kit: tuple[KitMesh, ...] | None = None, scan_opacity: float = 0.35) -> Scene:
    """The scene of ``design``: the scan (semi-transparent, static), the rings (the kit's ring
    parts if ``kit`` has any, else bands from the Ring dataclass), the mounts (kit parts; without a
    kit the joint markers stand for them), ring frames and the legs at home."""
    meshes: list = []
    parts: dict[str, int] = {}
    notes: list[str] = []
    torso, tnotes = torso_check(design, scan)
    notes += tnotes
    if scan is not None:
        if scan.faces is not None:
            meshes.append(MeshPrim("/scan", scan.vertices, scan.faces, SCAN_COLOUR, "scan",
                                   "patient", scan_opacity))
        else:
            meshes.append(PointsPrim("/scan", scan.vertices, SCAN_COLOUR))
        parts["scan"] = 1
    else:
        notes.append("no scan shown")
    kit = tuple(kit or ())
    kit_rings = [k for k in kit if k.kind == "ring"]
    kit_mounts = [k for k in kit if k.kind == "mount"]
    if kit_rings:
        for k in kit_rings:
            meshes.append(MeshPrim(f"/brace/{k.ring}/{k.name}", k.vertices, k.faces,
                                   RING_COLOURS.get(k.ring, (150, 150, 150)), "ring", k.ring))
        parts["ring"] = len(kit_rings)
    else:
        for ring in design.rings:
            V, F = ring_band_mesh(ring)
            meshes.append(MeshPrim(f"/brace/{ring.level}/band_{ring.level}", V, F,
                                   RING_COLOURS[ring.level], "ring", ring.level))
        parts["ring"] = 3
        notes.append("rings drawn as bands from the design (no kit ring parts)")
    if kit_mounts:
        for k in kit_mounts:
            meshes.append(MeshPrim(f"/brace/{k.ring}/{k.name}", k.vertices, k.faces, MOUNT_COLOUR,
                                   "mount", k.ring))
        parts["mount"] = len(kit_mounts)
    else:
        notes.append(f"{len(design.mounts)} mounts not drawn (no kit); joint centres shown as spheres")
    # a ring frame node sits at T_PR under its ring's motion node: in the world it is ring_T
    frames = tuple(FramePrim(f"/brace/{r.level}/frame", r.T_PR, r.level) for r in design.rings)
    home = pose_view(design, None, torso)
    parts["leg"] = 12
    return Scene(design, tuple(meshes), frames, home, parts, tuple(notes), torso)
