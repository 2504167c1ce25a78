"""What a printed mounting part can hold: one rule set shared by the anchor search (as
constraints) and the parts stage (as checks before anything is built).

Every number is derived from the geometry :mod:`brace_design.parts.mount` really builds (the
clevis of ``PartOptions``, its fastener, the nut's spot face, the pad) and from the actuator's
force (the lever arm). SI units: metres, radians, newtons.

Frames and variables are those of :class:`~brace_design.model.Mount`: a mount sits on a ring at the
ellipse angle ``theta``; its joint centres stand ``standoff`` outside the band's outer surface
(along the ellipse's outward normal at ``theta``) at heights ``dz`` above the ring's mid-plane.

Use::

    rules = MountRules.for_actuator(actuator, fastener="M3")        # or .for_design(design)
    M = mount_rule_margins(rules, ring, theta, standoff, dz, axis)  # (..., n, len(MARGIN_COLUMNS))
    ok = (M >= 0).all(axis=-1)

Margins are metres, >= 0 means the rule holds (see :data:`MARGIN_COLUMNS`). Pass the joint axes
the design will carry (``ModuleGeometry.axis_base`` / ``axis_platform``, ring frames): the parts
stage builds its clevises along those axes when a design has them, so both sides then evaluate the
same numbers. Three rules (``joint_clash``, ``web_room`` and the tilt part of ``standoff_min``)
need the axes (and ``web_room`` each leg's free-cone half-angle). :func:`export_check` evaluates
everything the parts stage checks before building, for a whole design, in ~0.1-0.6 s; what only
the built solids show (wall thickness, STL precision, exact overlaps) is
:data:`RESIDUAL_RISK`, measured by the property tests (docs/parts.md). For a search:
:func:`search_margin` (the rules its box bounds cannot hold, from the legs' directions) and
:func:`opening_keepout` (the arc the ring's opening needs free of mount centres).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .errors import DesignError
from .model import ActuatorSpec, BraceDesign, Ring
from .parts.axes import joint_axes
from .parts.geometry import RingCurve
from .parts.leg_room import leg_arcs
from .parts.options import (ACCESS_LENGTH, PartOptions, access_radius, bolt_room,
                            spot_face_radius)
from .parts.mount import (MOUNT_VARIANTS, SPOT_MARGIN, SpotGeometry, bolt_candidates,
                          bolt_sites, choose_bolt_pair, clevis_frame, mount_territory,
                          pad_target, spot_clearance)
from .parts.ring import choose_cuts, cut_halfwidth

#: Margin columns of :func:`mount_rule_margins`, in order (all metres, >= 0 = the rule holds).
#:
#: * ``standoff_min``: standoff minus what the clevis needs to clear the band (its ears and floor,
#:   ``print_tolerance`` and ``standoff_clearance`` away from the band's outer surface);
#: * ``standoff_max``: ``standoff_max`` minus the standoff;
#: * ``reach``: ``band_width / 2 + dz_reach`` minus the largest joint height ``|dz|``;
#: * ``lever_arm``: ``lever_arm_max`` minus the joint's distance from the band's outer edge
#:   ``hypot(standoff, max(|dz| - band_width / 2, 0))`` (the web's cantilever);
#: * ``joint_gap``: smallest height difference between two joints of one mount minus
#:   ``joint_gap`` (1 m when the mount has one joint);
#: * ``spacing``: arc length (band's outer surface) to the nearest other mount of the same call
#:   minus ``min_mount_spacing`` (room for both mounts' pads and ring bolts; 1 m if alone);
#: * ``wall``: the band's own room for a countersunk ring bolt: the smaller of
#:   ``thickness - (countersink depth + min_wall)`` and ``band_width - (countersink diameter +
#:   2 min_wall)`` (a property of the ring and fastener, the same for every mount on it);
#: * ``joint_clash``: with the joint axes, the clearance between one joint's clevis box and the
#:   other joints' U-joint swing and pin-access capsules (1 m without axes or with one joint);
#: * ``web_room``: with the joint axes, how far the best point of the mount's nominal pad (its
#:   top face, ``bolt_room`` either side of the mount angle, the band's height) lies outside
#:   every joint's free space -- behind the joint's clevis floor or beyond the plane tangent to
#:   its free cone -- minus ``min_web_room`` (1 m without axes). Negative: the leg aims at its
#:   own pad and the web cannot reach the pad beside it.
#: * ``bolts``: with the joint axes, room for the mount's two ring bolts as ``parts.mount``
#:   places them: the largest distance between two candidate bolt positions (1.5 mm grid along
#:   the band within half-way to the neighbours, heights 0 and +-band/4) whose nut spot face
#:   (``spot_r`` + 0.3 mm) clears every clevis and, up to 3 mm above the pad, every joint's
#:   swing box, pin access and free cone, minus the spot faces' spacing ``2 spot_r + 1 mm``
#:   (1 m without axes or without ``bolt_search``).
MARGIN_COLUMNS = ("standoff_min", "standoff_max", "reach", "lever_arm", "joint_gap", "spacing",
                  "wall", "joint_clash", "web_room", "bolts")

#: What to change when a column is negative (for error messages).
FIXES = {
    "standoff_min": "raise the standoff",
    "standoff_max": "lower the standoff",
    "reach": "move the joint closer to the band's mid-plane (lower |dz|)",
    "lever_arm": "bring the joint closer to the band (lower the standoff or |dz|)",
    "joint_gap": "move the mount's two joints further apart in height or use separate mounts",
    "spacing": "move the mounts apart along the ring",
    "wall": "use a smaller fastener or a thicker/wider ring",
    "joint_clash": "move the mount's two joints further apart or use separate mounts",
    "web_room": "move the joint so its leg does not aim at its own pad (change its height or "
                "standoff, or the mount's angle)",
    "bolts": "move the mounts apart or the joint away from the band (its clevis or leg covers "
             "the bolt positions)",
}

#: A margin above -1 um holds: the joint positions a design stores are rounded, and a layout the
#: search put exactly on a bound (standoff_min) otherwise reads as broken "by 0.0 mm".
RULE_TOLERANCE = 1e-6

#: Not applicable (a mount with one joint, a ring with one mount): a margin far from binding.
NOT_APPLICABLE = 1.0

# Cantilever of the web: the section and allowable stress assumed for a printed PETG arm
# (20 x 10 mm rectangle, W = b h^2 / 6 = 333 mm^3; 20 MPa allowable, ~2.5x below the layer-line
# tensile strength of PETG prints). Assumed values, documented in docs/parts.md.
_WEB_SECTION_W = 20e-3 * 10e-3 ** 2 / 6
_WEB_ALLOWABLE_STRESS = 20e6


@dataclass(frozen=True)
class MountRules:
    """Bounds a printed mount imposes on its joints (m, rad), see the module doc.

    actuator: name(s) of the actuator(s) the lever arm was sized for; fastener: ring-bolt size.
    clevis_radius: half-width of a clevis ear around its pin (``PartOptions.ear_radius``).
    clevis_depth: how far the clevis floor reaches behind the joint centre along the joint axis
        (``swing_radius + base_thickness``).
    print_tolerance: gap kept between printed surfaces (pad on band).
    standoff_clearance: extra clearance between the clevis and the band the search must keep
        (so a joint exactly at ``standoff_min`` still builds after meshing and rounding).
    max_radial_tilt: largest radial tilt (angle between the joint axis and the band's tangent
        plane, positive outwards) ``standoff_min`` is sized for when the axes are not given.
    standoff_min: smallest standoff for a joint axis tilted up to ``max_radial_tilt``.
    standoff_max: largest standoff (``PartOptions.max_standoff``, capped by the lever arm).
    dz_reach: how far a joint centre may sit beyond the band's edge in height.
    lever_arm_max: largest distance from the band's outer edge to a joint centre:
        ``allowable stress x section modulus / actuator max force`` for an assumed 20 x 10 mm PETG
        web section at 20 MPa, capped by ``standoff_max``.
    joint_gap: smallest height difference between the two joints of one shared mount, for
        joint axes along the ring's axis: the clevis floor of one (``clevis_depth``) below the
        other's U-joint swing or pin access (the larger of ``swing_radius`` and
        ``access_radius``) and ``min_wall``. Tilted axes need more: the ``joint_clash`` margin.
    bolt_room: arc length along the band a mount needs on each side of its centre for its pad
        and ring bolts: the clevis half-width along the pin, ``min_wall``, the nut's spot face
        radius and the pad's edge.
    min_mount_spacing: smallest arc length between the centres of two mounts on one ring
        (``2 * bolt_room``: both neighbours' pads and bolts fit between them).
    min_wall: smallest printed wall.
    countersink_depth, countersink_diameter: the ring bolt's countersink in the band.
    access_radius: radius kept free along the pin for the pin screw's head and nut.
    access_length: how far beyond each ear that access is kept free (the driver's reach).
    swing_radius: radius the U-joint sweeps about its pin.
    clevis_half_width: half the clevis width along its pin (ears and slot).
    slot_width: the U-joint block's width between the ears.
    pad_top: the pad's top face above the band's outer surface (print tolerance + pad).
    spot_radius: radius of a ring bolt's nut spot face (nut corners + 2 mm for a driver).
    pad_edge: material from a spot face to the pad's edge.
    min_web_room: how far (m) some point of the pad must lie outside the legs' free space for
        the web to join clevis and pad (``web_room``); measured on random layouts, see
        docs/parts.md.
    free_cone_margin: half-angle added to a leg's largest bend to size its free cone (rad).
    default_half_angle: free-cone half-angle assumed when only the axes are given (rad).
    max_standoff: the printed mount's largest joint distance from the band
        (``PartOptions.max_standoff``), the cap of every lever arm (:meth:`carrying`).
    """

    actuator: str
    fastener: str
    clevis_radius: float
    clevis_depth: float
    print_tolerance: float
    standoff_clearance: float
    max_radial_tilt: float
    standoff_min: float
    standoff_max: float
    dz_reach: float
    lever_arm_max: float
    joint_gap: float
    bolt_room: float
    min_mount_spacing: float
    min_wall: float
    countersink_depth: float
    countersink_diameter: float
    access_radius: float
    access_length: float
    swing_radius: float
    clevis_half_width: float
    slot_width: float
    pad_top: float = 4.1e-3
    spot_radius: float = 5.18e-3
    pad_edge: float = 3.0e-3
    min_web_room: float = 0.0
    free_cone_margin: float = float(np.deg2rad(8.0))
    default_half_angle: float = float(np.deg2rad(20.0))
    max_standoff: float = 0.050

    columns = MARGIN_COLUMNS

    @classmethod
    def for_actuator(cls, actuator: ActuatorSpec | Sequence[ActuatorSpec], fastener: str = "M3",
                     options: PartOptions | None = None, standoff_clearance: float = 0.5e-3,
                     max_radial_tilt: float = np.deg2rad(35.0)) -> "MountRules":
        """Rules for mounts carrying ``actuator`` (or the strongest of several, e.g. both modules'
        on a shared middle mount), ring bolts ``fastener`` and the parts built with ``options``
        (default ``PartOptions(fastener=fastener)``; its fastener wins if given)."""
        acts = [actuator] if isinstance(actuator, ActuatorSpec) else list(actuator)
        if not acts:
            raise DesignError("mount rules need at least one actuator")
        opts = options if options is not None else PartOptions(fastener=fastener)
        r = opts.ear_radius
        L = opts.swing_radius + opts.base_thickness
        tol = opts.print_tolerance
        s_max = np.sin(max_radial_tilt)
        standoff_min = _clevis_need(np.array(s_max), r, L, max_worst=True) + tol + standoff_clearance
        lever = _lever_arm(acts, opts.max_standoff)
        standoff_max = min(opts.max_standoff, lever)
        screw = opts.screw
        access_r = access_radius(opts)
        # vertical axes: the clevis floor of one joint below the other's swing (or pin access)
        # and a wall; tilted axes need more, which the joint_clash margin measures
        joint_gap = L + max(opts.swing_radius, access_r) + opts.min_wall
        # parts.mount: the pad reaches past the clevis' half-width along its pin by a wall, a
        # nut spot face's radius and the pad edge (its bolts then sit at the band's quarter
        # heights beside the clevis). Checked on the symmetric layout: mounts 36 mm apart build,
        # 32 mm apart leave 2.6 % of a mount's surface thinner than min_wall.
        room = bolt_room(opts)
        dk = screw.csk_dk + 2 * opts.print_tolerance
        csk_depth = dk / 2 - opts.hole_diameter / 2
        return cls(actuator="+".join(sorted({a.name for a in acts})), fastener=opts.fastener,
                   clevis_radius=r, clevis_depth=L, print_tolerance=tol,
                   standoff_clearance=standoff_clearance, max_radial_tilt=float(max_radial_tilt),
                   standoff_min=float(standoff_min), standoff_max=float(standoff_max),
                   dz_reach=float(lever), lever_arm_max=float(lever), joint_gap=float(joint_gap),
                   bolt_room=float(room), min_mount_spacing=float(2 * room),
                   min_wall=opts.min_wall, countersink_depth=float(csk_depth),
                   countersink_diameter=float(dk), access_radius=float(access_r),
                   access_length=ACCESS_LENGTH, swing_radius=opts.swing_radius,
                   clevis_half_width=opts.ujoint_width / 2 + opts.ear_thickness,
                   slot_width=opts.ujoint_width,
                   pad_top=opts.print_tolerance + opts.pad_thickness,
                   spot_radius=float(spot_face_radius(opts)), pad_edge=opts.pad_edge,
                   free_cone_margin=float(opts.free_cone_margin),
                   max_standoff=float(opts.max_standoff))

    def carrying(self, actuators: Sequence[ActuatorSpec]) -> "MountRules":
        """These rules for a mount whose joints carry only ``actuators``: the lever arm, standoff
        cap and reach of their strongest force (the web is sized by the force it carries: a
        mount holding a 45 N actuator may reach further from the band than one holding a 200 N
        one), everything else (clevis, bolts, spacing) unchanged."""
        lever = _lever_arm(actuators, self.max_standoff)
        return dataclasses.replace(self, actuator="+".join(sorted({a.name for a in actuators})),
                                   standoff_max=min(self.max_standoff, lever), dz_reach=lever,
                                   lever_arm_max=lever)

    @classmethod
    def for_design(cls, design: BraceDesign, options: PartOptions | None = None) -> "MountRules":
        """Rules for a whole design: the strongest of its two modules' actuators
        (:func:`check_mounts` holds each mount to :meth:`carrying` its own actuators)."""
        opts = options or PartOptions()
        return cls.for_actuator([design.lower.actuator, design.upper.actuator], opts.fastener, opts)

    def clevis_standoff(self, radial_tilt_sin: np.ndarray) -> np.ndarray:
        """Smallest standoff (m) for joint axes whose outward radial component (sine of the
        radial tilt, ``n . u``) is ``radial_tilt_sin`` (...): ``standoff_min``, or more where
        the axis tilts outwards beyond ``max_radial_tilt`` and the clevis floor swings towards
        the band. Never less than ``standoff_min``: below it the clevis may clear the band but
        the web joining it to the pad is cut through by the leg's free space (measured: the
        example's parts fall apart at 5 mm standoff with inward-leaning legs)."""
        need = (_clevis_need(np.asarray(radial_tilt_sin, float), self.clevis_radius,
                             self.clevis_depth) + self.print_tolerance + self.standoff_clearance)
        return np.maximum(need, self.standoff_min)

    @property
    def pad_reach(self) -> float:
        """How far (m, along the band) a pad reaches from its mount's centre when its bolts sit
        just beside a clevis whose pin lies along the band (the usual case on optimised
        designs): the clevis half-width, a wall and ``SPOT_MARGIN`` to the spot face, the spot
        face's diameter, the pad edge. ``bolt_room`` is the pad with its bolts at the clevis
        floor's side; a pad is this long where a leg keeps its bolts off the clevis' own side
        (the optimised "F 16 y" design's mid ring: 21.7-23.2 mm)."""
        return (self.clevis_half_width + self.min_wall + SPOT_MARGIN + 2 * self.spot_radius
                + self.pad_edge)

    def column(self, name: str) -> int:
        """Index of a margin column."""
        return MARGIN_COLUMNS.index(name)


def _lever_arm(actuators: Sequence[ActuatorSpec], max_standoff: float) -> float:
    """Largest distance (m) from the band's edge to a joint centre for a web carrying the
    strongest of ``actuators``' peak force (section and stress above), at most ``max_standoff``."""
    f_max = max(a.max_force for a in actuators)
    return min(_WEB_ALLOWABLE_STRESS * _WEB_SECTION_W / f_max, max_standoff)


def _clevis_need(s: np.ndarray, r: float, L: float, max_worst: bool = False) -> np.ndarray:
    """How far (m) the clevis reaches inwards (towards the band, along the outward normal n)
    from its joint centre, for a joint axis u with ``s = n . u`` and the pin perpendicular to n.
    The clevis is the hull of the ear disc (radius r about the pin) and the floor rectangle
    reaching L behind the centre along -u, half-width r: its most inward point is the floor's
    corner, ``L s + r sqrt(1 - s^2)``, or the ear's rim, ``r``. With ``max_worst``: the worst
    case over all axes with ``n . u <= s``."""
    s = np.clip(s, -1.0, 1.0)
    if max_worst:
        s_star = L / np.hypot(L, r)   # the tilt at which the floor's corner reaches furthest in
        s = np.minimum(s, s_star)
    return np.maximum(L * s + r * np.sqrt(1.0 - s * s), r)


@lru_cache(maxsize=32)
def _arc_table(a: float, b: float, radial: float, n: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    th = np.linspace(0.0, 2 * np.pi, n + 1)
    c, s = np.cos(th), np.sin(th)
    nx, ny = b * c, a * s
    nn = np.hypot(nx, ny)
    x, y = a * c + radial * nx / nn, b * s + radial * ny / nn
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    return th, arc


def arc_length(ring: Ring, theta: np.ndarray) -> tuple[np.ndarray, float]:
    """Arc length (m) along the band's outer surface from theta = 0 to ``theta`` (...), and the
    perimeter (m)."""
    th, arc = _arc_table(float(ring.a), float(ring.b), float(ring.thickness))
    return np.interp(np.mod(theta, 2 * np.pi), th, arc), float(arc[-1])


def mount_rule_margins(rules: MountRules, ring: Ring, theta: np.ndarray, standoff: np.ndarray,
                       dz: np.ndarray, axis: np.ndarray | None = None,
                       half_angle: np.ndarray | None = None, bolt_search: bool = False
                       ) -> np.ndarray:
    """Margins (m, >= 0 = ok) of the mounts on one ring against ``rules``.

    theta (..., n): mount angles (rad, ring frame); standoff (..., n) or per joint (..., n, k):
    joint standoff outside the band's outer surface (m); dz (..., n, k): joint heights above the
    ring's mid-plane (m), NaN for unused slots (a one-joint mount next to two-joint ones);
    axis (..., n, k, 3), optional: unit joint axes (along the leg, ring frame) -- with them
    ``standoff_min`` uses each joint's real radial tilt, without them the rules'
    ``max_radial_tilt`` worst case; half_angle (..., n, k), optional with ``axis``: each leg's
    free-cone half-angle (rad; largest bend + ``free_cone_margin``, as ``parts.mount`` sizes
    it), default ``rules.default_half_angle``; bolt_search: evaluate the ``bolts`` column (a
    Python loop over mounts, ~5 ms each; :func:`check_mounts` does, a search's inner loop
    need not: otherwise 1 m). Leading dimensions are batch dimensions (e.g. a population);
    ``spacing`` is taken among the n mounts of a batch entry, so pass every mount of the ring.
    Returns (..., n, len(MARGIN_COLUMNS)), columns :data:`MARGIN_COLUMNS`. Vectorised: no Python
    loop over mounts.
    """
    theta = np.asarray(theta, float)
    dz = np.asarray(dz, float)
    if dz.ndim == theta.ndim:
        dz = dz[..., None]
    theta = np.broadcast_to(theta, dz.shape[:-1])
    st = np.asarray(standoff, float)
    st = np.broadcast_to(st if st.ndim == dz.ndim else st[..., None], dz.shape)   # (..., n, k)
    n = theta.shape[-1]
    w = ring.band_width
    used = np.isfinite(dz)
    adz = np.where(used, np.abs(dz), 0.0)
    if axis is None:
        need = rules.standoff_min
    else:
        u = np.asarray(axis, float)
        c, s = np.cos(theta), np.sin(theta)
        nx, ny = ring.b * c, ring.a * s
        nn = np.hypot(nx, ny)
        s_rad = u[..., 0] * (nx / nn)[..., None] + u[..., 1] * (ny / nn)[..., None]  # (..., n, k)
        need = rules.clevis_standoff(s_rad)
    big = NOT_APPLICABLE + 1.0

    def worst(x):   # smallest margin over a mount's used joints
        return np.min(np.where(used, x, big), axis=-1)

    lever = np.hypot(st, np.maximum(adz - w / 2, 0.0))
    # Height gaps between the joints of one mount (k is 1 or 2: all pairs).
    k = dz.shape[-1]
    gap = np.full(theta.shape, NOT_APPLICABLE + rules.joint_gap)
    for i in range(k):
        for j in range(i + 1, k):
            d = np.abs(dz[..., i] - dz[..., j])
            gap = np.where(np.isfinite(d), np.minimum(gap, d), gap)
    # Nearest neighbour along the ring (periodic arc length).
    s_arc, P = arc_length(ring, theta)
    if n > 1:
        ds = s_arc[..., :, None] - s_arc[..., None, :]
        ds = np.abs((ds + P / 2) % P - P / 2) + np.eye(n) * (NOT_APPLICABLE + P)
        near = ds.min(axis=-1)
    else:
        near = np.full(theta.shape, NOT_APPLICABLE + rules.min_mount_spacing)
    wall = min(ring.thickness - (rules.countersink_depth + rules.min_wall),
               w - (rules.countersink_diameter + 2 * rules.min_wall))
    if axis is None or k < 2:
        clash = np.full(theta.shape, NOT_APPLICABLE)
    else:
        clash = _clash(rules, ring, theta, st, dz, u)
    if axis is None:
        room = np.full(theta.shape, NOT_APPLICABLE + rules.min_web_room)
        bolts = np.full(theta.shape, NOT_APPLICABLE)
    else:
        beta = (np.full(dz.shape, rules.default_half_angle) if half_angle is None
                else np.broadcast_to(np.asarray(half_angle, float), dz.shape))
        room = _web_room(rules, ring, theta, st, np.where(used, dz, 0.0), u, beta, used)
        bolts = (_bolt_margin(rules, ring, theta, st, np.where(used, dz, 0.0), u, beta, used)
                 if bolt_search else np.full(theta.shape, NOT_APPLICABLE))
    cols = [
        worst(st - need),
        worst(rules.standoff_max - st),
        worst((w / 2 + rules.dz_reach) - adz),
        worst(rules.lever_arm_max - lever),
        gap - rules.joint_gap,
        near - rules.min_mount_spacing,
        np.full(theta.shape, wall),
        clash,
        room - rules.min_web_room,
        bolts,
    ]
    return np.stack(cols, axis=-1)


def _clevis_frames(ring: Ring, theta, u):
    """Clevis frames as parts.mount builds them: pin e = u x n / |u x n| (n the band's outward
    normal), f = u x e. theta (..., n), u (..., n, k, 3) -> e, f (..., n, k, 3)."""
    c, s = np.cos(theta), np.sin(theta)
    nx, ny = ring.b * c, ring.a * s
    nn = np.hypot(nx, ny)
    n = np.stack([nx / nn, ny / nn, np.zeros_like(nn)], -1)[..., None, :]
    e = np.cross(u, np.broadcast_to(n, u.shape))
    small = np.linalg.norm(e, axis=-1, keepdims=True) < 0.2
    e = np.where(small, np.cross(u, [0.0, 0.0, 1.0]), e)
    e = e / np.linalg.norm(e, axis=-1, keepdims=True)
    return e, np.cross(u, e)


def _clash(rules: MountRules, ring: Ring, theta, st, dz, u, n_s: int = 12) -> np.ndarray:
    """(..., n) smallest clearance (m) between a joint's clevis box and the other joints' swing
    and access capsules, over the ordered joint pairs of each mount (NaN slots skipped)."""
    k = dz.shape[-1]
    used = np.isfinite(dz)
    c = _points(ring, theta[..., None], ring.thickness + st, np.where(used, dz, 0.0))
    e, f = _clevis_frames(ring, theta, u)
    r, L, h = rules.clevis_radius, rules.clevis_depth, rules.clevis_half_width
    lo = np.array([-r, -L, -h])
    hi = np.array([r, r, h])
    # capsule axes of the other joint: swing (across the slot) and the two accesses
    w = np.linspace(0.0, 1.0, n_s)
    a0, a1 = h, h + rules.access_length
    spans = [(-rules.slot_width / 2, rules.slot_width / 2, rules.swing_radius),
             (a0, a1, rules.access_radius), (-a1, -a0, rules.access_radius)]
    out = np.full(theta.shape, NOT_APPLICABLE)
    for i in range(k):
        for j in range(k):
            if i == j:
                continue
            ok = used[..., i] & used[..., j]
            for s0, s1, rad in spans:
                q = (c[..., j, None, :] + (s0 + (s1 - s0) * w)[:, None] * e[..., j, None, :])
                v = q - c[..., i, None, :]                                  # (..., n, S, 3)
                loc = np.stack([np.einsum("...si,...i->...s", v, f[..., i, :]),
                                np.einsum("...si,...i->...s", v, u[..., i, :]),
                                np.einsum("...si,...i->...s", v, e[..., i, :])], -1)
                gap = np.maximum(np.maximum(lo - loc, loc - hi), 0.0)
                d = np.linalg.norm(gap, axis=-1).min(-1) - rad
                out = np.where(ok, np.minimum(out, d), out)
    return out


def _web_room(rules: MountRules, ring: Ring, theta, st, dz, u, beta, used,
              n_s: int = 9, n_z: int = 5) -> np.ndarray:
    """(..., n) how far (m) the best of n_s x n_z points on the nominal pad's top face lies
    outside the free space of every used joint of its mount, the two half-spaces
    ``parts.mount._convex_web`` builds the web in: behind the clevis floor,
    ``-u . v - swing_radius``, or beside the free cone on the pad's side,
    ``sigma f . v cos(beta) - u . v sin(beta) - swing_radius`` (v = point - joint centre,
    sigma = the side of the pad's nominal centre)."""
    c = _points(ring, theta[..., None], ring.thickness + st, dz)                 # (..., n, k, 3)
    e, f = _clevis_frames(ring, theta, u)
    # pad sample points: arc offsets within +-bolt_room on the band's outer surface (as the
    # parts measure the pad), band heights
    r_out = ring.thickness + rules.pad_top
    ds = np.linspace(-rules.bolt_room, rules.bolt_room, n_s)
    zz = np.linspace(-ring.band_width / 2, ring.band_width / 2, n_z)
    th_tab, s_tab = _arc_table(float(ring.a), float(ring.b), float(ring.thickness))
    s_m, P_len = arc_length(ring, theta)
    th_p = np.interp(np.mod(s_m[..., None] + ds, P_len), s_tab, th_tab)          # (..., n, S)
    P = _points(ring, th_p[..., :, None], r_out, zz)                             # (..., n, S, Z, 3)
    P = P.reshape(P.shape[:-3] + (n_s * n_z, 3))                                 # (..., n, Q, 3)
    p_nom = _points(ring, theta, ring.thickness + rules.pad_top / 2, 0.0)       # (..., n, 3)
    v = P[..., None, :, :] - c[..., :, None, :]                                  # (..., n, k, Q, 3)
    vu = np.einsum("...kqi,...ki->...kq", v, u)
    vf = np.einsum("...kqi,...ki->...kq", v, f)
    sig = np.sign(np.einsum("...ki,...ki->...k", p_nom[..., None, :] - c, f))
    sig = np.where(sig == 0, 1.0, sig)
    cb, sb = np.cos(beta)[..., None], np.sin(beta)[..., None]
    sw = rules.swing_radius
    ok = np.maximum(-vu - sw, sig[..., None] * vf * cb - vu * sb - sw)           # (..., n, k, Q)
    ok = np.where(used[..., None], ok, np.inf)
    return ok.min(axis=-2).max(axis=-1)


def _spot_geometry(rules: MountRules) -> SpotGeometry:
    """The clevis and free-space sizes ``parts.mount.spot_clearance`` needs, from the rules."""
    return SpotGeometry(rules.clevis_radius, rules.clevis_depth, rules.clevis_half_width,
                        rules.swing_radius, rules.slot_width, rules.access_radius,
                        rules.access_length, rules.pad_top, rules.spot_radius)


def _bolt_margin(rules: MountRules, ring: Ring, theta, st, dz, u, beta, used) -> np.ndarray:
    """(..., n) the ``bolts`` column (see :data:`MARGIN_COLUMNS`): the bolt-position search of
    ``parts.mount.build_mount`` (its candidates, ``parts.mount.bolt_candidates``) with
    distances instead of booleans (:func:`_spot_clearance` >= ``SPOT_MARGIN``). Loops over the
    n mounts of the batch's last axis."""
    theta = np.asarray(theta, float)
    out = np.empty(theta.shape)
    n_all = theta.shape[-1]
    s_arc, P_len = arc_length(ring, theta)
    min_sep = 2 * rules.spot_radius + 1e-3
    curve = RingCurve(ring, ring.thickness)
    c_all = _points(ring, theta[..., None], ring.thickness + st, dz)              # (..., n, k, 3)
    e_all, f_all = _clevis_frames(ring, theta, u)
    for idx in np.ndindex(theta.shape[:-1]):
        for i in range(n_all):
            ii = idx + (i,)
            ds = ((np.ravel(s_arc[idx]) - s_arc[ii] + P_len / 2) % P_len) - P_len / 2
            others = np.delete(ds, i)
            left = max([d for d in others if d < 0], default=-P_len / 2) / 2
            right = min([d for d in others if d > 0], default=P_len / 2) / 2
            C, _, _ = bolt_candidates((left, right), ring.band_width, rules.spot_radius,
                                      rules.pad_edge, rules.min_wall)
            if len(C) == 0:
                out[ii] = -min_sep
                continue
            base, nrm = bolt_sites(curve, float(s_arc[ii]), C)
            joints = [(c_all[ii + (j,)], u[ii + (j,)], e_all[ii + (j,)], f_all[ii + (j,)],
                       beta[ii + (j,)]) for j in range(dz.shape[-1]) if used[ii + (j,)]]
            sz = C[spot_clearance(_spot_geometry(rules), base, nrm, joints)[0] >= SPOT_MARGIN]
            if len(sz) < 2:
                out[ii] = -min_sep
                continue
            D = np.linalg.norm(sz[:, None] - sz[None], axis=-1)
            out[ii] = float(D.max()) - min_sep
    return out


def _points(ring: Ring, theta, radial, dz) -> np.ndarray:
    """Batched ``Ring.point`` (ring frame, m): (...) -> (..., 3)."""
    theta, radial, dz = np.broadcast_arrays(theta, radial, dz)
    c, s = np.cos(theta), np.sin(theta)
    nx, ny = ring.b * c, ring.a * s
    nn = np.hypot(nx, ny)
    return np.stack([ring.a * c + radial * nx / nn, ring.b * s + radial * ny / nn, dz], axis=-1)


def design_mount_arrays(design: BraceDesign, level: str, axes: dict | None = None,
                        free_cone_margin: float = np.deg2rad(8.0)):
    """The mounts of ``design`` on ring ``level`` as the arrays :func:`mount_rule_margins` takes,
    measured from the joint centres themselves: (mounts, theta (n,), standoff (n, k), dz (n, k),
    axis (n, k, 3) or None, half_angle (n, k) or None). ``axes`` keyed ``(module, leg, end)``:
    (3,) joint axes, or ``parts.axes.JointAxis`` (axis and largest bend ``max_dev``, from which
    the free-cone half-angle ``max_dev + free_cone_margin``, capped at 75 deg, as the parts
    build it)."""
    ring = design.rings[level]
    mounts = [m for m in design.mounts if m.ring == level]
    k = max((len(m.joints) for m in mounts), default=1)
    theta = np.zeros(len(mounts))
    stand = np.full((len(mounts), k), np.nan)
    dz = np.full((len(mounts), k), np.nan)
    ax = np.zeros((len(mounts), k, 3))
    beta = np.full((len(mounts), k), np.nan)
    for i, m in enumerate(mounts):
        ths = []
        for j, jt in enumerate(m.joints):
            p = np.asarray(jt.p_R, float)
            th = _nearest_theta(ring, p)
            ths.append(th)
            stand[i, j] = _standoff_of(ring, p, th)
            dz[i, j] = p[2]
            if axes is not None:
                a = axes[(jt.module, jt.leg, jt.end)]
                if hasattr(a, "max_dev"):
                    beta[i, j] = min(a.max_dev + free_cone_margin, np.deg2rad(75.0))
                    a = a.axis
                ax[i, j] = a
        theta[i] = float(np.angle(np.mean(np.exp(1j * np.array(ths))))) % (2 * np.pi)
    stand = np.where(np.isfinite(stand), stand, 0.0)
    has_beta = axes is not None and bool(np.isfinite(beta[np.isfinite(dz)]).all())
    return (mounts, theta, stand, dz, (ax if axes is not None else None),
            (np.where(np.isfinite(beta), beta, 0.0) if has_beta else None))


def check_mounts(rules: MountRules, design: BraceDesign, axes: dict | None = None,
                 raise_on_violation: bool = True) -> dict[str, np.ndarray]:
    """Every mount of ``design`` against ``rules``: raises :class:`DesignError` naming the rule
    broken by the most and the mount breaking it most (with by how much and the fix); returns the margins per ring
    (n_mounts_on_ring, len(MARGIN_COLUMNS)). ``axes`` keyed ``(module, leg, end)``, ring frame:
    ``parts.axes.joint_axes(design)`` (axes and largest bends: every column evaluated as the
    parts build), bare (3,) axes (free cones at ``default_half_angle``), or None (worst-case
    radial tilt; ``joint_clash`` and ``web_room`` not evaluated -- see :func:`export_check`).
    ``raise_on_violation=False``: only return the margins."""
    out = {}
    for ring in design.rings:
        mounts, theta, stand, dz, ax, beta = design_mount_arrays(design, ring.level, axes,
                                                                 rules.free_cone_margin)
        if not mounts:
            continue
        # each mount against the rules of the actuators it carries (its lever arm); the
        # columns between mounts (spacing, bolts) see every mount of the ring either way
        own = [rules.carrying([design.module(j.module).actuator for j in m.joints])
               for m in mounts]
        M = np.zeros((len(mounts), len(MARGIN_COLUMNS)))
        for r in dict.fromkeys(own):
            rows = [i for i, o in enumerate(own) if o == r]
            M[rows] = mount_rule_margins(r, ring, theta, stand, dz, ax, beta, bolt_search=True)[rows]
        if raise_on_violation and (M < -RULE_TOLERANCE).any():
            # the worst violation: the rule broken by the most, on the mount that breaks it most
            c = int(np.argmin(M.min(axis=0)))
            i = int(np.argmin(M[:, c]))
            name = MARGIN_COLUMNS[c]
            raise DesignError(f"{mounts[i].name}: breaks the mount rule {name!r} by "
                              f"{-M[i, c] * 1e3:.1f} mm ({describe(own[i], name, ring)}); "
                              f"{FIXES[name]}")
        out[ring.level] = M
    return out


def check_layout(design: BraceDesign) -> None:
    """The mounts' bookkeeping: unique names, known rings, every joint once, on its module's
    ring and at its module's anchor. Raises :class:`DesignError` naming the mount."""
    names = [m.name for m in design.mounts]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise DesignError(f"mount name(s) {sorted(dup)} used twice; give every mount its own name")
    seen: dict[tuple, str] = {}
    for m in design.mounts:
        if m.ring not in ("pelvic", "mid", "upper"):
            raise DesignError(f"{m.name}: ring {m.ring!r} is not pelvic, mid or upper")
        for j in m.joints:
            key = (j.module, j.leg, j.end)
            if key in seen:
                raise DesignError(f"{m.name}: joint {key} is also carried by {seen[key]}")
            seen[key] = m.name
            mod = design.module(j.module)
            want_ring = {("lower", "base"): "pelvic", ("lower", "platform"): "mid",
                         ("upper", "base"): "mid", ("upper", "platform"): "upper"}[(j.module, j.end)]
            if m.ring != want_ring:
                raise DesignError(f"{m.name}: the {j.module} {j.end} joint belongs on the "
                                  f"{want_ring} ring, not {m.ring}")
            anchor = (mod.p_base if j.end == "base" else mod.p_platform)[j.leg]
            if np.linalg.norm(anchor - j.p_R) > 1e-6:
                raise DesignError(f"{m.name}: joint p_R differs from the {j.module} module's anchor "
                                  f"{j.leg} by {np.linalg.norm(anchor - j.p_R) * 1e3:.2f} mm; "
                                  f"regenerate the mounts")


def check_fastener(ring: Ring, opts: PartOptions) -> None:
    """The ring bolt's countersink and hole fit the band (thickness and width); raises
    :class:`DesignError` naming the ring."""
    s = opts.screw
    dk = s.csk_dk + 2 * opts.print_tolerance
    depth = dk / 2 - opts.hole_diameter / 2
    if depth + opts.min_wall > ring.thickness or opts.hole_diameter >= ring.thickness:
        raise DesignError(f"ring_{ring.level}: {s.name} fastener is too large for the "
                          f"{ring.thickness * 1e3:.1f} mm thick ring (its countersink needs "
                          f"{(depth + opts.min_wall) * 1e3:.1f} mm); use a smaller fastener or a "
                          f"thicker ring")
    if dk + 2 * opts.min_wall > ring.band_width:
        raise DesignError(f"ring_{ring.level}: {s.name} countersink ({dk * 1e3:.1f} mm) does not "
                          f"fit the {ring.band_width * 1e3:.0f} mm band; use a smaller fastener")


def describe(rules: MountRules, column: str, ring: Ring | None = None) -> str:
    """The rule behind a margin column in words, mm."""
    w = ring.band_width if ring is not None else None
    mm = lambda v: f"{v * 1e3:.1f} mm"  # noqa: E731
    return {
        "standoff_min": f"the clevis needs >= {mm(rules.standoff_min)} standoff, more for a "
                        f"joint axis tilted outwards beyond {np.rad2deg(rules.max_radial_tilt):.0f} "
                        "deg",
        "standoff_max": f"standoff <= {mm(rules.standoff_max)}",
        "reach": f"|dz| <= band half-width + {mm(rules.dz_reach)}"
                 + (f" = {mm(w / 2 + rules.dz_reach)}" if w else ""),
        "lever_arm": f"joint <= {mm(rules.lever_arm_max)} from the band's edge for "
                     f"{rules.actuator}",
        "joint_gap": f"joints of one mount >= {mm(rules.joint_gap)} apart in height",
        "spacing": f"mount centres >= {mm(rules.min_mount_spacing)} apart along the band",
        "joint_clash": "one joint's clevis must clear the other's U-joint swing and pin access",
        "web_room": f"the leg's free space must leave a pad point >= {mm(rules.min_web_room)} "
                    "outside it for the web",
        "bolts": "two ring bolts' nut spot faces must clear the clevis and the legs' free space "
                 "beside it",
        "wall": f"the {rules.fastener} countersink needs {mm(rules.countersink_depth)} depth and "
                f"{mm(rules.countersink_diameter)} width plus {mm(rules.min_wall)} walls",
    }[column]


def _nearest_theta(ring: Ring, p: np.ndarray) -> float:
    """Ellipse angle whose outward normal line passes nearest to the ring-frame point p (3,)."""
    th = np.linspace(0.0, 2 * np.pi, 2048, endpoint=False)
    q = ring.point(th, ring.thickness)[:, :2]
    i = int(np.argmin(np.sum((q - p[:2]) ** 2, axis=1)))
    # refine by golden-section-free local search on a fine grid around the coarse minimum
    th2 = th[i] + np.linspace(-np.pi / 1024, np.pi / 1024, 257)
    q2 = ring.point(th2, ring.thickness)[:, :2]
    return float(th2[int(np.argmin(np.sum((q2 - p[:2]) ** 2, axis=1)))] % (2 * np.pi))


def _standoff_of(ring: Ring, p: np.ndarray, theta: float) -> float:
    c, s = np.cos(theta), np.sin(theta)
    n = np.array([ring.b * c, ring.a * s])
    n /= np.linalg.norm(n)
    return float((p[:2] - ring.point(theta, ring.thickness)[:2]) @ n)


#: What :func:`export_check` does not evaluate (the built solids decide), measured by
#: ``tests/parts/test_mount_property.py`` and ``test_export_property.py`` (``-m slow``, see
#: docs/parts.md).
RESIDUAL_RISK = ("not evaluated without building: wall thickness and STL precision of the "
                 "built solids (which web variant builds), exact part overlaps; the occupied "
                 "band arcs for the ring's opening and splits are an upper bound (every web "
                 "variant's bolts, the pad at its full length), so a crowded ring may be "
                 "refused although its parts would leave room")


@dataclass(frozen=True)
class ExportCheck:
    """Verdict of :func:`export_check`. ok: no rule broken; reason: ``"ok"`` or the one-line
    reason (the ``DesignError`` text the parts stage would raise); margins: per ring
    (n_mounts, len(MARGIN_COLUMNS)) in m (empty when the layout itself is refused); residual:
    what was not checked; seconds: wall time of the check."""

    ok: bool
    reason: str
    margins: dict
    residual: str
    seconds: float


def export_check(design: BraceDesign, options: PartOptions | None = None) -> ExportCheck:
    """Will ``design`` export? Everything the parts stage refuses before building, without a
    mesh boolean: the mounts' bookkeeping (:func:`check_layout`), the ring bolts' fit
    (:func:`check_fastener`), every rule column with the joint axes and free cones the parts
    use (``parts.axes.joint_axes``: ``joint_clash`` between any two joints of a mount, also of
    the two modules on a shared one, the tilt-dependent ``standoff_min`` and ``web_room``
    included), two joints on different rings whose clevises would collide, and the ring's
    opening and splits (``parts.ring.choose_cuts``, the build's own code) on the arcs the
    mounts will occupy (:func:`mount_occupancy`: the bolts ``build_mount`` chooses, by the
    same clearances) avoiding, where it can, those the legs pass within a tab's reach (``parts.leg_room``). ~0.1-0.6 s for a 24-mount design. What it cannot see is
    :data:`RESIDUAL_RISK`; for certainty build the parts (``parts.build_check``, seconds)."""
    t0 = time.perf_counter()
    opts = options or PartOptions()
    margins: dict = {}

    def verdict(ok: bool, reason: str) -> ExportCheck:
        return ExportCheck(ok, reason, margins, RESIDUAL_RISK, time.perf_counter() - t0)

    try:
        check_layout(design)
        for ring in design.rings:
            check_fastener(ring, opts)
        axes = joint_axes(design, opts.axis)
        rules = MountRules.for_design(design, opts)
        margins.update(check_mounts(rules, design, axes, raise_on_violation=False))
        if any((M < -RULE_TOLERANCE).any() for M in margins.values()):
            check_mounts(rules, design, axes)        # raises naming the worst violation
        _check_cross_ring(design, rules)
        for ring in design.rings:
            curve = RingCurve(ring, ring.thickness)
            busy = mount_occupancy(design, ring, rules, axes, opts, curve)   # upper bound
            avoid = leg_arcs(design, ring, curve, opts)     # as the build: tabs clear the legs
            try:   # flat and axis-aligned bed orientations first: a full search is slow
                choose_cuts(ring, f"ring_{ring.level}", busy, opts, curve, quick_fit=True,
                            avoid=avoid)
            except DesignError:
                choose_cuts(ring, f"ring_{ring.level}", busy, opts, curve, avoid=avoid)
    except DesignError as e:
        return verdict(False, str(e))
    return verdict(True, "ok")


def mount_occupancy(design: BraceDesign, ring: Ring, rules: MountRules, axes: dict,
                    opts: PartOptions, curve: RingCurve | None = None
                    ) -> list[tuple[float, float, str]]:
    """Arc-length ranges (absolute, on the band's outer curve ``RingCurve(ring,
    ring.thickness)``, m) the mounts on ``ring`` will occupy, as ``parts.build`` measures them
    on the built mounts (``MountGeometry.s_range``) for the ring's opening and splits, with
    their names. Predicted without booleans: the bolt pair ``build_mount`` chooses
    (``parts.mount.choose_bolt_pair`` on :func:`_spot_clearance`), the pad extended to
    ``parts.mount.pad_target`` beyond it (the most the builder extends it), and the clevis
    boxes projected onto the band. ``axes``: ``parts.axes.joint_axes(design)``."""
    curve = curve or RingCurve(ring, ring.thickness)
    out = []
    edge = rules.spot_radius + rules.pad_edge
    r, L, h = rules.clevis_radius, rules.clevis_depth, rules.clevis_half_width
    corners = np.array([(x, y, z) for x in (-r, r) for y in (-L, r) for z in (-h, h)])  # f, d, e
    for m in design.mounts:
        if m.ring != ring.level:
            continue
        s_m = float(curve.s_of(m.theta))
        terr = mount_territory(design, m, curve)
        joints, box_pts = [], []
        for j in m.joints:
            ja = axes[(j.module, j.leg, j.end)]
            c = np.asarray(j.p_R, float)
            n = curve.normal(float(curve.nearest_theta(c[None])[0]))
            d = np.asarray(ja.axis, float)
            e, f = clevis_frame(d, n)      # the pin, as parts.mount builds it
            beta = min(ja.max_dev + opts.free_cone_margin, np.deg2rad(75.0))
            joints.append((c, d, e, f, beta))
            box_pts.append(c + corners @ np.stack([f, d, e]))
        C, _, _ = bolt_candidates(terr, ring.band_width, rules.spot_radius, rules.pad_edge,
                                  rules.min_wall)
        base, nrm = bolt_sites(curve, s_m, C)
        want = pad_target(terr, opts)
        lo, hi = want
        # every web variant's bolts: the variants differ in how far above the pad the spot
        # faces stay clear, and which one builds is decided by its walls (unknown here)
        heights = sorted({v[1] for v in MOUNT_VARIANTS})
        clears = (spot_clearance(_spot_geometry(rules), base, nrm, joints, heights) if len(C)
                  else np.zeros((len(heights), 0)))
        for clear in clears:
            pick = choose_bolt_pair(C, rules.spot_radius, rules.min_wall, clear)
            if pick is None:       # no room for the bolts (the 'bolts' rule): the territory
                lo, hi = min(lo, terr[0]), max(hi, terr[1])
                continue
            s1, s2 = sorted(float(C[i, 0]) for i in pick)
            lo, hi = min(lo, s1 - edge), max(hi, s2 + edge)
        ds = curve.s_of(curve.nearest_theta(np.concatenate(box_pts))) - s_m
        ds = (ds + curve.perimeter / 2) % curve.perimeter - curve.perimeter / 2
        out.append((s_m + min(lo, float(ds.min())), s_m + max(hi, float(ds.max())), m.name))
    return out


#: The columns the anchor search cannot hold by its box bounds (they need the joint axes):
#: what :func:`search_margin` evaluates by default.
SEARCH_COLUMNS = ("standoff_min", "joint_clash", "web_room")


def search_margin(rules: MountRules, ring: Ring, theta: np.ndarray, standoff: np.ndarray,
                  dz: np.ndarray, axis: np.ndarray, half_angle: np.ndarray | None = None,
                  columns: Sequence[str] = SEARCH_COLUMNS) -> np.ndarray:
    """(...,) smallest margin (m, >= 0 = every rule holds) over the n mounts of each batch entry
    and the rule ``columns``, for a search's inner loop: :func:`mount_rule_margins` with the
    joint axes (no bolt search). Shapes as there: theta (..., n), standoff (..., n[, k]),
    dz (..., n, k), axis (..., n, k, 3) unit joint axes in the ring frame, e.g. each leg's
    direction at the home pose (``parts.axes.leg_directions_home``; on the optimised designs
    within 0.1 mm of the task-space mean the parts use for ``joint_clash``)."""
    M = mount_rule_margins(rules, ring, theta, standoff, dz, axis, half_angle)
    idx = [MARGIN_COLUMNS.index(c) for c in columns]
    return M[..., idx].min(axis=(-2, -1))


def opening_keepout(rules: MountRules, ring: Ring, options: PartOptions | None = None,
                    centre: float = np.pi / 2) -> float:
    """Half-width (rad of ellipse angle) of the arc around ``centre`` (default anterior, where
    the parts put the opening) that no mount centre should enter so the opening's cut always
    fits beside the pads: ``pad_reach`` plus the cut's half-width of arc along the band's outer
    surface either side (the larger angle of the two sides). A bound the search can hold; the
    opening may still fit elsewhere within 45 deg, which :func:`export_check` sees."""
    opts = options or PartOptions()
    curve = RingCurve(ring, ring.thickness)
    need = rules.pad_reach + cut_halfwidth(opts)
    s0 = float(curve.s_of(centre))
    ahead = float(np.mod(curve.theta_of(s0 + need) - centre, 2 * np.pi))
    behind = float(np.mod(centre - curve.theta_of(s0 - need), 2 * np.pi))
    return max(ahead, behind)


def _check_cross_ring(design: BraceDesign, rules: MountRules) -> None:
    """Two joints on different rings closer than two clevises' circumscribed radii plus a
    U-joint swing: their mounts would overlap (the parts stage measures the exact overlap)."""
    r_clevis = float(np.linalg.norm([rules.clevis_radius, rules.clevis_depth,
                                     rules.clevis_half_width]))
    need = 2 * r_clevis + rules.swing_radius
    pts, names = [], []
    for m in design.mounts:
        T = design.rings[m.ring].T_PR
        for j in m.joints:
            pts.append(T[:3, :3] @ np.asarray(j.p_R) + T[:3, 3])
            names.append((m.name, m.ring))
    P = np.array(pts)
    D = np.linalg.norm(P[:, None] - P[None], axis=-1)
    for i in range(len(P)):
        for k in range(i + 1, len(P)):
            if names[i][1] != names[k][1] and D[i, k] < need:
                raise DesignError(f"{names[i][0]} and {names[k][0]}: joints {D[i, k] * 1e3:.0f} mm "
                                  f"apart on different rings, their clevises need "
                                  f"{need * 1e3:.0f} mm; move one of the mounts")
