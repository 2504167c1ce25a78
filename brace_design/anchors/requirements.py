"""What an anchor layout must satisfy: margins, keep-out arcs, mount limits, the corrective load.

All values SI (m, rad, N). Defaults are documented assumptions (see ``docs/anchors.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .. import defaults as D
from ..errors import DesignError
from ..kinematics.interference import ellipse_signed_distance
from ..model import MODULE_RINGS, CorrectiveLoad, RingSet  # noqa: F401  (MODULE_RINGS re-exported)

#: Default actuator-body to ring-band clearance (m): the print tolerance of the kit (FDM parts
#: are within ~0.5 mm of the model and the band of a printed ring bows by about as much once
#: strapped on; 2 mm leaves room for both on each side). docs/anchors.md.
BAND_MARGIN = 0.002

#: module -> (lower ring level, upper ring level)


@dataclass(frozen=True)
class KeepOut:
    """An arc of a ring where no mount may sit.

    ring: ``"pelvic"``, ``"mid"`` or ``"upper"``; centre: arc centre angle (rad, ring frame,
    0 = patient's right, pi/2 = anterior); half_width: half the arc's angular width (rad); reason: shown
    in reports.
    """

    ring: str
    centre: float
    half_width: float
    reason: str = ""

    def mirrored(self) -> "KeepOut":
        """Mirror image about the sagittal (y-z) plane: theta -> pi - theta."""
        return KeepOut(self.ring, float(np.mod(np.pi - self.centre, 2 * np.pi)), self.half_width,
                       self.reason)


#: ``KeepOut.reason`` of the arcs kept free for each ring's opening (widened to what the parts
#: need by :func:`opening_keepouts`).
OPENING = "anterior opening"


def default_keepouts() -> tuple[KeepOut, ...]:
    """No mounts under the arms at the upper ring (lateral, 0 and 180 deg, +-20 deg) where the arms
    swing, and none on the anterior opening (90 deg, +-10 deg) of every ring where it is put on."""
    arms = (KeepOut("upper", 0.0, np.deg2rad(20.0), "right arm"),
            KeepOut("upper", np.pi, np.deg2rad(20.0), "left arm"))
    opening = tuple(KeepOut(lvl, np.pi / 2, np.deg2rad(10.0), OPENING)
                    for lvl in ("pelvic", "mid", "upper"))
    return arms + opening


def opening_keepouts(keepouts: tuple[KeepOut, ...], rings: RingSet, rules) -> tuple[KeepOut, ...]:
    """``keepouts`` with every opening arc (reason :data:`OPENING`) widened to at least what the
    printed parts need beside it (``mount_rules.opening_keepout``: the pads' reach plus the cut's
    half-width, for the ring's own size and the rules' clevis). Without it a layout with mounts
    10 deg either side of anterior left no room for the opening on a child's middle ring (12
    separate mounts): ``export`` refused it after the search had reached scale 1."""
    from ..mount_rules import opening_keepout
    out = []
    for k in keepouts:
        if k.reason == OPENING:
            k = KeepOut(k.ring, k.centre, max(k.half_width, opening_keepout(rules, rings[k.ring],
                                                                             centre=k.centre)),
                        k.reason)
        out.append(k)
    return tuple(out)


@dataclass(frozen=True)
class MountLimits:
    """What a printed mounting part can carry (its geometry bounds the design variables).

    standoff_min, standoff_max: radial distance of a joint centre outside the band's outer
        surface (m). The minimum leaves room for the U-joint's yoke.
    dz_reach: how far a joint centre may sit above or below the band's edge (m); the joint's
        height offset from the ring mid-plane is bounded by ``band_width / 2 + dz_reach``.
        With ``standoff_max`` this keeps the cantilever lever arm <= ~40 mm: a PETG arm of
        20 x 10 mm section (W = 333 mm^3, sigma_allow ~ 20 MPa -> 6.7 N m) carries the largest
        catalogue force over safety factor (200 N / 1.5 = 133 N) at <= 50 mm.
    joint_gap: vertical distance between the two joints of a shared middle-ring mount (m);
        the upper module's base joint sits at least this far above the lower module's
        platform joint (two U-joint yokes stacked). 30 mm default: the printed clevises of
        ``parts`` (M3 pin, 9.5 mm yoke block) clash below ~26 mm at the example's leg angles
        (measured by building the parts of an optimised example design at 22-40 mm gaps).
    mount_width: smallest arc length between the centres of two mounts on one ring (m).
    """

    standoff_min: float = 0.004
    standoff_max: float = 0.025
    dz_reach: float = 0.025
    joint_gap: float = 0.030
    mount_width: float = 0.024

    def check(self) -> None:
        for name in ("standoff_min", "joint_gap", "mount_width"):
            v = getattr(self, name)
            if not v > 0:
                raise DesignError(f"mount limit {name} must be > 0 mm, got {v * 1e3:.1f} mm")
        if self.standoff_max < self.standoff_min:
            raise DesignError(f"mount standoff_max {self.standoff_max * 1e3:.1f} mm < standoff_min "
                              f"{self.standoff_min * 1e3:.1f} mm; raise standoff_max")
        if self.dz_reach < 0:
            raise DesignError(f"mount dz_reach must be >= 0 mm, got {self.dz_reach * 1e3:.1f} mm")

    def stricter(self, other: "MountLimits") -> "MountLimits":
        """What a mount holding to both ``self`` and ``other`` may do (e.g. a shared middle
        mount carrying both modules' actuators): the larger minimums, the smaller maximums."""
        return MountLimits(standoff_min=max(self.standoff_min, other.standoff_min),
                           standoff_max=min(self.standoff_max, other.standoff_max),
                           dz_reach=min(self.dz_reach, other.dz_reach),
                           joint_gap=max(self.joint_gap, other.joint_gap),
                           mount_width=max(self.mount_width, other.mount_width))


def limits_from_rules(rules) -> MountLimits:
    """The search's layout bounds from the parts' rule set (``mount_rules.MountRules``): standoff
    range (the clevis' need to its lever-arm cap), joint reach beyond the band, joint gap of a
    shared mount and mount spacing. The one adapter between the two: the lever arm and the band
    wall are checked on the finished design (``mount_rules.check_mounts``). The lever arm
    ``hypot(standoff, |dz| - band / 2) <= lever_arm_max`` is a box here: standoff and reach
    beyond the band each at most ``lever_arm_max / sqrt(2)``, so every layout the search can
    encode holds it."""
    box = float(rules.lever_arm_max / np.sqrt(2.0))
    return MountLimits(standoff_min=float(rules.standoff_min),
                       standoff_max=max(min(float(rules.standoff_max), box), float(rules.standoff_min)),
                       dz_reach=min(float(rules.dz_reach), box), joint_gap=float(rules.joint_gap),
                       mount_width=float(rules.min_mount_spacing))


#: Signed distance from points (..., 3) in the patient frame (m) to the torso surface (m),
#: positive outside the body. E.g. built from a scan with trimesh's proximity queries.
SurfaceDistance = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Requirements:
    """Constraints every pose of the task space must satisfy (plus the layout rules).

    stroke_margin: each leg stays this far inside [L_min, L_max] (m).
    bend_limit: largest U-joint bend between leg and joint axis, both ends (rad).
    leg_margin: leg-leg distance >= actuator body diameter + this (m).
    torso_margin: leg-torso clearance >= this (m).
    band_margin: clearance between an actuator body and any ring's band >= this (m; default
        :data:`BAND_MARGIN`, 2 mm), or None: computed and reported but not enforced. The body
        is the actuator's outline (``actuator_body``: U-joints, clevis, housing, rod, rod end,
        load cell as capsules); the U-joint a mount holds is left out against that mount's own
        ring (the mount rules' standoff keeps it clear). See docs/anchors.md.
    min_inv_kappa: optional floor on 1/kappa(J_h) at every pose (force transmission; None =
        off, the default). The lexicographic objective buys reach with conditioning (the
        example's upper module ends near 0.07); a floor keeps a full-reach design from going
        near-singular.
    keepouts: arcs without mounts.
    limits: mount geometry bounds (of every mount, unless ``module_limits`` is given).
    module_limits: optional {module: MountLimits} for the mounts holding only that module's
        joints, e.g. each sized for its own module's actuator (a 45 N actuator's mount may
        reach further from the band than a 200 N one's: ``mount_rules``' lever arm); a mount
        holding joints of both modules keeps to both (:meth:`limits_for`). None: ``limits``.
    surface_distance: optional torso signed-distance callable from a scan; None -> the trunk is
        approximated by the rings' inner ellipses minus their clearance, interpolated in height.
    """

    stroke_margin: float = D.STROKE_MARGIN
    bend_limit: float = D.BEND_LIMIT
    leg_margin: float = D.LEG_MARGIN
    torso_margin: float = D.TORSO_MARGIN
    band_margin: float | None = BAND_MARGIN
    min_inv_kappa: float | None = None
    keepouts: tuple[KeepOut, ...] = field(default_factory=default_keepouts)
    limits: MountLimits = field(default_factory=MountLimits)
    module_limits: dict | None = None
    surface_distance: SurfaceDistance | None = None

    def limits_for(self, modules) -> MountLimits:
        """The limits of a mount holding joints of ``modules`` (names, e.g. ``("lower",)`` or
        ``("lower", "upper")``): the stricter of their ``module_limits``, else ``limits``."""
        if self.module_limits is None:
            return self.limits
        out = None
        for m in dict.fromkeys(modules):
            lim = self.module_limits[m]
            out = lim if out is None else out.stricter(lim)
        return out if out is not None else self.limits

    @property
    def widest_reach(self) -> float:
        """The largest joint reach beyond a band any mount may have (m): how far above and
        below the rings the trunk model and the band checks must look."""
        lims = [self.limits] + list((self.module_limits or {}).values())
        return max(lim.dz_reach for lim in lims)

    def check(self) -> None:
        """Raise DesignError for a zero or negative margin or limit."""
        for name, unit, f in (("stroke_margin", "mm", 1e3), ("leg_margin", "mm", 1e3),
                              ("torso_margin", "mm", 1e3), ("band_margin", "mm", 1e3),
                              ("bend_limit", "deg", np.rad2deg(1.0))):
            v = getattr(self, name)
            if v is None and name == "band_margin":
                continue
            if not (np.isfinite(v) and v > 0):
                raise DesignError(f"{name.replace('_', ' ')} must be > 0 {unit}, got {v * f:g} {unit}; "
                                  "a zero margin leaves no tolerance for printing and fitting")
        if self.min_inv_kappa is not None and not (0.0 < self.min_inv_kappa < 1.0):
            raise DesignError(f"min 1/kappa must be in (0, 1), got {self.min_inv_kappa:g}; 0.1-0.3 "
                              "is a usual range")
        for k in self.keepouts:
            if k.ring not in ("pelvic", "mid", "upper"):
                raise DesignError(f"keep-out ring {k.ring!r} is not pelvic, mid or upper")
            if not (0 <= k.half_width < np.pi):
                raise DesignError(f"keep-out {k.reason or k.ring}: half width must be in [0, 180) deg")
        self.limits.check()
        if self.module_limits is not None:
            unknown = set(self.module_limits) - {"lower", "upper"}
            if unknown or len(self.module_limits) != 2:
                raise DesignError(f"module limits need exactly 'lower' and 'upper', got "
                                  f"{sorted(self.module_limits)}")
            for lim in self.module_limits.values():
                lim.check()


def module_wrenches(rings: RingSet, load: CorrectiveLoad) -> dict[str, np.ndarray]:
    """(6,) platform wrench ``[force; moment about the platform origin]`` each module's legs must
    apply, in the module's lower ring frame (N, N m), for the three-point corrective load.

    The brace pushes the body with ``F = lateral_force * x_P`` and ``M = derotation_moment * z_P``
    at the middle ring; the upper ring reacts ``s = upper_share`` of both and the pelvic ring the
    rest. Free bodies (forces at ring centres): upper ring -> upper legs apply ``(-s F, -s M)``;
    middle ring -> lower legs apply ``((1 - s) F, (1 - s) M - r x (s F))`` about the middle ring's
    centre, with ``r`` from the middle to the upper ring centre. The sign of F does not matter for
    the force check (|tau| is the same for -w) unless a stiffness term is added.
    """
    s = load.upper_share
    F = np.array([load.lateral_force, 0.0, 0.0])
    M = np.array([0.0, 0.0, load.derotation_moment])
    r = rings.upper.p_PR - rings.mid.p_PR
    w_lo_P = np.concatenate([(1 - s) * F, (1 - s) * M - np.cross(r, s * F)])
    w_up_P = np.concatenate([-s * F, -s * M])
    out = {}
    for name, w in (("lower", w_lo_P), ("upper", w_up_P)):
        R = rings[MODULE_RINGS[name][0]].R_PR.T  # patient -> module lower ring frame
        out[name] = np.concatenate([R @ w[:3], R @ w[3:]])
    return out


def bands_near(rings: RingSet, module: str, limits: "MountLimits", reach: float = 0.05) -> list:
    """The rings whose band a leg of ``module`` could touch: every ring whose band's height range
    comes within ``reach`` (m) of the module's joint height range (its two rings' levels
    -+ band / 2 + dz_reach). On real trunks: the module's own two rings."""
    lo, up = (rings[lvl] for lvl in MODULE_RINGS[module])
    z0 = lo.p_PR[2] - lo.band_width / 2 - limits.dz_reach - reach
    z1 = up.p_PR[2] + up.band_width / 2 + limits.dz_reach + reach
    return [r for r in rings if r.p_PR[2] + r.band_width / 2 >= z0 and r.p_PR[2] - r.band_width / 2 <= z1]


@dataclass(frozen=True)
class RingSurrogate:
    """The trunk surrogate when no scan is given: at height z the section is the ellipse obtained
    by interpolating the rings' centres (``cx``, ``cy``) and inner semi-axes minus their padding
    clearance (``aa``, ``bb``) linearly between ring levels ``zs`` (constant beyond the end
    rings), all (3,) in m, patient frame. Called with points (..., 3) in the patient frame ->
    approximate signed distance (m, positive outside), ``F / |grad F|`` with
    ``F = sqrt((x/a)^2 + (y/b)^2) - 1`` (exact on circles, first order on ellipses). A dataclass
    rather than a closure so the compiled kernel (``anchors.kernel``) can evaluate it itself."""

    zs: np.ndarray
    cx: np.ndarray
    cy: np.ndarray
    aa: np.ndarray
    bb: np.ndarray

    def __call__(self, pts: np.ndarray) -> np.ndarray:
        pts = np.asarray(pts, float)
        z = pts[..., 2]
        x = pts[..., 0] - np.interp(z, self.zs, self.cx)
        y = pts[..., 1] - np.interp(z, self.zs, self.cy)
        return ellipse_signed_distance(x, y, np.interp(z, self.zs, self.aa),
                                       np.interp(z, self.zs, self.bb))


def trunk_distance(rings: RingSet) -> RingSurrogate:
    """The ring surrogate of the trunk (:class:`RingSurrogate`) for a ring set."""
    return RingSurrogate(zs=np.array([r.p_PR[2] for r in rings]),
                         cx=np.array([r.p_PR[0] for r in rings]),
                         cy=np.array([r.p_PR[1] for r in rings]),
                         aa=np.array([r.a - r.clearance for r in rings]),
                         bb=np.array([r.b - r.clearance for r in rings]))


def scan_trunk_distance(scan, rings: RingSet, limits: MountLimits | None = None,
                        spacing: float = 0.004):
    """The trunk signed-distance field of a scan (``scans.Scan`` in the rings' patient frame, e.g.
    ``scans.distance.scan_in_patient_frame``) over every height a leg can reach: from below the
    lowest joint to above the highest (ring levels -+ band / 2 + dz_reach + 20 mm).
    Returns a ``scans.distance.TrunkDistanceField`` (callable like :data:`SurfaceDistance`)."""
    from ..scans.distance import trunk_distance_field

    lim = limits or MountLimits()
    zs = [r.p_PR[2] for r in rings]
    reach = max(r.band_width for r in rings) / 2 + lim.dz_reach + 0.02
    return trunk_distance_field(scan, min(zs) - reach, max(zs) + reach, spacing=spacing)


def torso_model_record(req: "Requirements") -> dict:
    """How the leg-torso clearance was computed, for a design's provenance."""
    sd = req.surface_distance
    if sd is None:
        return {"kind": "ring ellipses minus clearance, interpolated in height (no scan)"}
    rec = dict(getattr(sd, "source", {}) or {"kind": "user surface distance callable"})
    if hasattr(sd, "describe"):
        rec["description"] = sd.describe()
    if getattr(sd, "notes", ()):
        rec["notes"] = list(sd.notes)
    return rec
