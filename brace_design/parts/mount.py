"""Mounting parts: a conforming pad bolted to the ring and one clevis per universal joint.

All geometry is built in the mount's ring frame (m). For a joint with centre ``c`` (the design's
anchor) and unit axis ``d`` (leg's mean direction, see :mod:`.axes`) the clevis frame is
``e = d x n / |d x n|`` (pin axis; ``n`` = the ring's outward normal there, so the pin lies in
the band's tangent plane and both pin ends are reachable), ``f = d x e``. The clevis has two ears
``ujoint_width`` apart across ``e`` holding a pin through ``c`` and a floor ``swing_radius`` below
``c`` along ``-d``; the U-joint's centre is the middle of the pin between the ears, i.e. ``c``.
The web joining the clevis floors to the pad is a union of convex pieces that keep out the space
the U-joints and legs sweep (swing, free cone around ``d``, pin-screw access), see
:func:`_convex_web`; the ring (plus ``print_tolerance``) is subtracted last, so the pad follows the
band's outer surface. ``web="cut"`` builds the earlier web (hull of pad and floors minus slot,
front box and cone), a fallback ``parts.build.build_mount_part`` may try.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from manifold3d import CrossSection, Manifold, OpType

from ..errors import DesignError
from ..model import Mount, Ring
from .axes import JointAxis
from .geometry import (RingCurve, band_solid, box, cylinder, frame, hull_points, intersection_volume,
                       placed)
from .options import ACCESS_LENGTH, PartOptions, access_radius, bolt_room, spot_face_radius

_BIG = 0.3  # m, "far enough" for cutters
#: The nut's seat is a flat spot face this deep (m) in the curved pad top.
SPOT_DEPTH = 0.2e-3


@dataclass(frozen=True, eq=False)
class Seat:
    """One universal-joint seat (ring frame, m): joint centre, axis along the leg, pin axis, and
    the manifold ``original_id`` of the pin-hole cutter (its faces in the part are the pin hole)."""

    module: str
    leg: int
    end: str
    centre: np.ndarray
    axis: np.ndarray
    pin_axis: np.ndarray
    pin_id: int
    max_dev: float
    free_half_angle: float


@dataclass(frozen=True, eq=False)
class Bolt:
    """A ring-mount fastener: point on the band's outer surface and outward axis (ring frame, m)."""

    point: np.ndarray
    axis: np.ndarray
    theta: float
    z: float
    hole_id: int = -1   # manifold original_id of the mount's hole cutter (its faces = the hole)


@dataclass(frozen=True, eq=False)
class MountGeometry:
    solid: Manifold
    seats: tuple[Seat, ...]
    bolts: tuple[Bolt, ...]
    s_range: tuple[float, float]   # occupied arc-length range on the outer curve, rel. to s(0)
    clevis: Manifold


def heel_halfwidth(swing_radius: float, base_thickness: float, beta: float,
                   min_wall: float) -> float:
    """Half-width (m, along f) of the heel plate behind a clevis floor: where the plane tangent
    to the free cone (apex radius ``swing_radius``, half-angle ``beta``) crosses the plate's back
    face, plus two walls."""
    return ((swing_radius + (swing_radius + base_thickness) * np.sin(beta)) / np.cos(beta)
            + 2 * min_wall)


def _convex_web(pad_pts: np.ndarray, pad_c: np.ndarray, heels: list[np.ndarray], planes: list,
                sw: float) -> Manifold:
    """The web as a union of convex pieces, each the hull of the pad and one joint's heel cut by
    one half-space per joint of the mount that keeps that joint's free space out:

    * *behind* joint k: ``d_k . (x - c_k) <= -sw`` (behind its clevis floor: its swing
      cylinder, pin access and free cone all lie in front);
    * *beside* joint k, on the pad's side: ``n_t . (x - c_k) >= sw`` with
      ``n_t = sigma f_k cos(beta_k) - d_k sin(beta_k)``, the plane tangent to the free cone
      (apex radius sw, half-angle beta) that also clears the swing and the access (both within
      sw of the pin axis, which is perpendicular to n_t).

    A convex piece has no thin wall except at its acute edges, and the union of convex pieces is
    at least as thick along any surface normal as the piece that surface belongs to; the earlier
    "hull minus free space" left wedges wherever a cutter's face crossed the hull at a shallow
    angle (0.8 mm walls beside a leg leaning towards its own pad). pad_pts (N, 3), heels
    [(8, 3)], planes [(c, d, f, beta)] in the ring frame (m); pad_c (3,): the pad's nominal
    centre (band surface at the mount's angle, mid-plane), which picks the side sigma as
    ``mount_rules`` does."""
    pieces = []
    for hp in heels:
        cur = [hull_points(np.concatenate([pad_pts, hp]))]
        for c, d, f, beta in planes:
            sig = 1.0 if f @ (pad_c - c) >= 0 else -1.0
            nt = sig * f * np.cos(beta) - d * np.sin(beta)
            nxt = []
            for P in cur:
                for q in (P.trim_by_plane(tuple(-d), float(sw - d @ c)),
                          P.trim_by_plane(tuple(nt), float(sw + nt @ c))):
                    if not q.is_empty() and q.volume() > 1e-10:
                        nxt.append(q)
            cur = nxt
        pieces += cur
    return Manifold.batch_boolean(pieces, OpType.Add) if pieces else Manifold()


def _keepout(ring: Ring, opts: PartOptions, phase: float = 0.0) -> Manifold:
    """Everything inside the band's outer surface plus the print tolerance (ring frame); its
    polygon's vertices sit at ``(k + phase) * 2 pi / ring_samples``."""
    th = (np.arange(opts.ring_samples) + phase) * (2 * np.pi / opts.ring_samples)
    pts = ring.point(th, ring.thickness + opts.print_tolerance)[:, :2]
    return CrossSection([pts]).extrude(2 * _BIG).translate((0, 0, -_BIG))


def _rel_s(curve: RingCurve, theta, theta0: float) -> np.ndarray:
    ds = curve.s_of(theta) - curve.s_of(theta0)
    P = curve.perimeter
    return (ds + P / 2) % P - P / 2


def build_mount(mount: Mount, ring: Ring, axes: dict[tuple[str, int, str], JointAxis],
                opts: PartOptions, outer: RingCurve,
                territory: tuple[float, float] = (-0.04, 0.04),
                spot_clear_height: float = 3e-3, jitter: int = 0,
                web: str = "convex") -> MountGeometry:
    """Solid of one mounting part in its ring frame (m); see the module doc. ``territory``:
    arc-length range (m, on the band's outer surface, relative to the mount's angle) its bolts
    and pad may use, e.g. half-way to the neighbouring mounts. ``spot_clear_height``: how far
    above the pad (m) the nut's spot face must keep clear of the legs' free space. ``jitter``
    (0, 1, 2, ...) widens the web's opening in front of each clevis by 37 um steps: a cut that
    meets another face by chance within float precision leaves an edge an STL cannot hold, and
    the caller then rebuilds with the next jitter. ``web``: ``"convex"`` (default; see
    :func:`_convex_web`) or ``"cut"`` (the hull of pad and clevis floors minus the free space,
    the earlier construction, kept as a fallback the caller may try)."""
    name = mount.name
    t, w = ring.thickness, ring.band_width
    tol, gap, ear_t = opts.print_tolerance, opts.ujoint_width, opts.ear_thickness
    ear_r, sw, base_t = opts.ear_radius, opts.swing_radius, opts.base_thickness
    segs = opts.circle_segments
    screw = opts.screw
    access_r = access_radius(opts)
    keep = _keepout(ring, opts, (0.37 * jitter) % 1.0)
    if not mount.joints:
        raise DesignError(f"{name}: carries no joint; remove it from the design")

    seats, ears_l, blocks_l, frees, needs, cutters = [], [], [], [], [], []
    planes = []   # per joint (convex web): centre c, axis d, f = d x e, free-cone half-angle
    heels = []    # per joint (convex web): (8, 3) corners of the heel plate behind the floor
    clear = []   # free space the ring bolts' spot faces must keep clear of
    for j in mount.joints:
        key = (j.module, j.leg, j.end)
        if key not in axes:
            raise DesignError(f"{name}: joint {key} is not a leg of the design")
        c = np.asarray(j.p_R, float)
        th_c = float(outer.nearest_theta(c[None])[0])
        n = outer.normal(th_c)
        stand = float((c[:2] - outer.ring.point(th_c, outer.radial)[:2]) @ n[:2])
        label = f"{name} ({j.module} leg {j.leg} {j.end} joint)"
        if stand > opts.max_standoff:
            raise DesignError(f"{label}: joint centre is {stand * 1e3:.1f} mm outside the band, "
                              f"more than max_standoff {opts.max_standoff * 1e3:.0f} mm; move the "
                              f"anchor closer to the ring")
        if abs(c[2]) > w / 2 + opts.max_standoff:
            raise DesignError(f"{label}: joint centre is {c[2] * 1e3:.1f} mm from the band's "
                              f"mid-plane, beyond the band by more than max_standoff; lower dz")
        ja = axes[key]
        d = ja.axis
        e = np.cross(d, n)
        if np.linalg.norm(e) < 0.2:
            e = np.cross(d, [0.0, 0.0, 1.0])
        e /= np.linalg.norm(e)
        f = np.cross(d, e)
        F = frame(c, f, d, e)          # local x = f, y = d, z = e (right-handed)
        # (the square stops 0.5 mm below the pin so its corners do not duplicate circle points)
        prof = CrossSection.circle(ear_r, segs) + CrossSection.square(
            (2 * ear_r, base_t + sw - 0.5e-3)).translate((-ear_r, -sw - base_t))
        prof = prof.hull()
        ear = prof.extrude(ear_t)
        # Ears and floor are united in the local frame (exact shared faces), then placed once.
        # The floor sits 10 um inside the ears' outer faces: faces that would coincide only up
        # to rounding leave pinched slivers in the union.
        i10 = 10e-6
        block_local = box((-ear_r + i10, -sw - base_t + i10, -gap / 2 - ear_t + i10),
                          (ear_r - i10, -sw, gap / 2 + ear_t - i10))
        ears = placed(ear.translate((0, 0, gap / 2)) + ear.translate((0, 0, -gap / 2 - ear_t))
                      + block_local, F)
        block = np.asarray(placed(block_local, F).to_mesh64().vert_properties)[:, :3]
        beta = min(ja.max_dev + opts.free_cone_margin, np.deg2rad(75.0))
        cone = cylinder(c, c + d * _BIG, sw, sw + _BIG * np.tan(beta), 48)
        # Cutters overlap the solids re-added after them by 10 um instead of sharing their
        # faces (shared faces placed by different transforms leave pinched slivers).
        eps = 10e-6
        # Slot: the space the U-joint's moving half sweeps about the pin (within 2 swing radii
        # of the centre; beyond, the free cone keeps the leg's path clear).
        slot = box((-2 * sw, -sw - eps, -gap / 2 - eps), (2 * sw, 2 * sw, gap / 2 + eps), F)
        h = gap / 2 + ear_t
        access = (cylinder(c + e * (h - eps), c + e * (h + ACCESS_LENGTH), access_r, None, segs)
                  + cylinder(c - e * (h - eps), c - e * (h + ACCESS_LENGTH), access_r, None, segs))
        # What the web loses in front of the clevis floor: the slot, the pin access and the
        # cone's root in one box open towards the leg, so no thin fin or lid of web is left
        # between them (the ears are added back afterwards).
        # (at least the ear's radius + 0.5 mm wide: a web left around the access hole beside
        # the ear would be a wall thinner than the ear-to-hole gap, ~0.8 mm for M3)
        fw = max(ear_r, access_r) + 0.5e-3 + jitter * 37e-6
        d0 = -sw - (2 + jitter) * eps
        front = slot + box((-fw, d0, -h - ACCESS_LENGTH), (fw, ACCESS_LENGTH,
                                                           h + ACCESS_LENGTH), F)
        pin = cylinder(c - e * (h + 0.5e-3), c + e * (h + 0.5e-3), opts.pin_hole_diameter / 2,
                       None, segs).as_original()
        if intersection_volume(ears, keep) > 1e-10:
            need = stand + (ear_r + 0.5e-3)
            raise DesignError(f"{label}: the clevis cuts into the ring: the joint stands "
                              f"{stand * 1e3:.1f} mm off the band, the clevis needs about "
                              f"{need * 1e3:.0f} mm here; raise the standoff")
        seats.append(Seat(j.module, j.leg, j.end, c.copy(), d.copy(), e.copy(),
                          int(pin.original_id()), ja.max_dev, float(beta)))
        ears_l.append(ears)
        blocks_l.append(block)
        frees.append(cone + front)
        planes.append((c, d, f, beta))
        # The heel: a plate behind the clevis floor (same depth) reaching past the free cone's
        # tangent plane by two walls, so the web beside the cone meets the clevis over a
        # >= 2 min_wall wide face instead of a corner (a corner meeting leaves knife-thin wedges).
        W = heel_halfwidth(sw, base_t, beta, opts.min_wall)
        heels.append(np.asarray(placed(box((-W, -sw - base_t + i10, -gap / 2 - ear_t + i10),
                                           (W, -sw - 60e-6, gap / 2 + ear_t - i10)), F)
                                .to_mesh64().vert_properties)[:, :3])
        clear.append(cone + slot + access)
        # What must physically stay free of other parts: the swing of the U-joint about the
        # pin, the leg's cone and the pin screw's access.
        swing = placed(Manifold.cylinder(gap, sw, -1, segs).translate((0, 0, -gap / 2)), F)
        needs.append(cone + swing + access)
        cutters.append(pin)

    for a in range(len(seats)):
        for b in range(len(seats)):
            if a != b and intersection_volume(ears_l[a], needs[b]) > 1e-10:
                sa, sb = seats[a], seats[b]
                raise DesignError(f"{name}: the clevis of {sa.module} leg {sa.leg} sits in the "
                                  f"path of {sb.module} leg {sb.leg}; separate the two joints")
    clevis = Manifold.batch_boolean(ears_l, OpType.Add)

    # Bolts: two positions on the band (arc offset s from the mount angle, height z) whose spot
    # face (flat seat for the nut and room for a nut driver, open outwards) keeps a min_wall
    # wall from the clevis and, up to ``spot_clear_height`` above the pad, from the legs' free space; the
    # narrowest pad wins.
    spot_r = spot_face_radius(opts)
    th0 = float(mount.theta)
    s_m = float(outer.s_of(th0))
    near = band_solid(ring, t, t + tol + opts.pad_thickness + spot_clear_height, -w, w, 180)
    obst = clevis + (Manifold.batch_boolean(clear, OpType.Add) ^ near)
    z_opts = [0.0] + ([-w / 4, w / 4] if w / 4 + spot_r <= w / 2 - opts.min_wall else [])
    reach = spot_r + opts.pad_edge
    s_lo, s_hi = max(territory[0], -0.04) + reach, min(territory[1], 0.04) - reach
    cands = [(float(s), float(z)) for z in z_opts for s in np.arange(-0.039, 0.0391, 0.0015)
             if s_lo <= s <= s_hi]
    min_sep = 2 * spot_r + 1e-3
    C = np.array(cands).reshape(-1, 2)
    I, K = np.triu_indices(len(C), 1)
    sa, za, sb, zb = C[I, 0], C[I, 1], C[K, 0], C[K, 1]
    ok = np.hypot(sa - sb, za - zb) >= min_sep
    lo = np.minimum(np.minimum(sa, sb), 0.0)
    hi = np.maximum(np.maximum(sa, sb), 0.0)
    cost = np.abs(sa - sb) + 0.5 * (hi - lo) + 1e-3 * (np.abs(za) + np.abs(zb))
    sel = np.flatnonzero(ok)[np.argsort(cost[ok], kind="stable")]
    pairs = [(cost[q], cands[I[q]], cands[K[q]]) for q in sel]
    # The narrowest pad whose spot faces clear the obstacles; among pairs at most 6 mm wider,
    # one that also keeps a min_wall wall to them is preferred (thin walls otherwise).
    caches: dict[float, dict] = {}

    def free(sz: tuple[float, float], margin: float) -> tuple[bool, float]:
        cache = caches.setdefault(margin, {})
        if sz not in cache:
            th = float(outer.theta_of(s_m + sz[0]))
            p0 = outer.ring.point(th, t + tol + opts.pad_thickness - SPOT_DEPTH, sz[1])
            spot = cylinder(p0, p0 + outer.normal(th) * 0.1, spot_r + margin, None, 16)
            cache[sz] = (intersection_volume(spot, obst) <= 1e-10, th)
        return cache[sz]

    def first(margin: float, max_cost: float = np.inf):
        return next(((c, (a[0], a[1], free(a, margin)[1]), (b[0], b[1], free(b, margin)[1]))
                     for c, a, b in pairs if c <= max_cost
                     and free(a, margin)[0] and free(b, margin)[0]), None)

    best = first(0.3e-3)
    if best is not None:
        best = first(opts.min_wall + 0.3e-3, best[0] + 6e-3) or best
    if best is None:
        raise DesignError(f"{name}: no room for two ring bolts beside the clevis between "
                          f"{s_lo * 1e3:.0f} and {s_hi * 1e3:.0f} mm along the band (half-way to the "
                          f"neighbouring mounts); move the mounts apart or widen the band")
    bolts, hole_cutters = [], []
    for s, z, th in sorted(best[1:], key=lambda x: x[0]):
        pb, nb = outer.ring.point(th, t, z), outer.normal(th)
        hole = cylinder(pb - nb * 0.5e-3, pb + nb * (tol + opts.pad_thickness + 0.5e-3),
                        opts.hole_diameter / 2, None, segs).as_original()
        bolts.append(Bolt(pb, nb, th, z, int(hole.original_id())))
        hole_cutters.append(hole)
    s1, s2 = min(best[1][0], best[2][0]), max(best[1][0], best[2][0])
    vall = np.asarray(clevis.to_mesh64().vert_properties)[:, :3]
    s_all = _rel_s(outer, outer.nearest_theta(vall), th0)
    edge = spot_r + opts.pad_edge
    # At least bolt_room either side of the mount (within half-way to the neighbours, less
    # 0.5 mm): the web beside a leg's free cone reaches the pad where mount_rules' web_room
    # looks for it, not only between the bolts.
    # ... but never into a leg's free space (the pad is not trimmed by it): each end is moved
    # back in quarter steps until the added length clears every joint's cone, slot and access.
    room = bolt_room(opts)
    s_pad = [s1 - edge, s2 + edge]
    free_all = Manifold.batch_boolean(clear, OpType.Add)
    for side, want in ((0, max(-room, territory[0] + 0.5e-3)), (1, min(room, territory[1] - 0.5e-3))):
        have = s_pad[side]
        for frac in (1.0, 0.75, 0.5, 0.25):
            new = have + frac * (want - have)
            if (new - have) * (1 if side else -1) <= 0:
                break
            a, b = sorted((have, new))
            ta, tb = outer.theta_of(s_m + np.array([a, b]))
            tb = tb if tb > ta else tb + 2 * np.pi
            extra = band_solid(ring, t + tol, t + tol + opts.pad_thickness, -w / 2, w / 2, 8,
                               float(ta), float(tb))
            if intersection_volume(extra, free_all) <= 1e-10:
                s_pad[side] = new
                break
    s_pad = (s_pad[0], s_pad[1])
    th_pad = outer.theta_of(outer.s_of(th0) + np.array(s_pad))
    th_pad1 = th_pad[1] if th_pad[1] > th_pad[0] else th_pad[1] + 2 * np.pi
    arc_per_rad = float(np.linalg.norm(outer.ring.point(th0 + 1e-4, t)[:2]
                                       - outer.ring.point(th0, t)[:2])) / 1e-4
    n_pad = max(8, int(np.ceil((th_pad1 - th_pad[0]) / (2 * np.pi) * opts.ring_samples))) + jitter
    # The pad reaches 1 mm into the ring's keep-out, which is subtracted last: the pad's inner
    # face is then exactly the keep-out surface (no two differently sampled near-coincident
    # surfaces, which would leave sub-micron slivers).
    pad = band_solid(ring, t + tol - 1e-3, t + tol + opts.pad_thickness, -w / 2, w / 2, n_pad,
                     float(th_pad[0]), float(th_pad1))
    # The web's hull is spanned by points 50 um inside the pad and the clevis floors, so that
    # hull and solids never share edges or corners (shared ones end as pinched vertices that
    # an STL reader merges into a non-manifold mesh).
    inset = 50e-6
    pad_in = band_solid(ring, t + tol - 1e-3, t + tol + opts.pad_thickness - inset,
                        -w / 2 + inset, w / 2 - inset, n_pad,
                        float(th_pad[0]) + inset / arc_per_rad, float(th_pad1) - inset / arc_per_rad)
    pad_pts = np.asarray(pad_in.to_mesh64().vert_properties)[:, :3]
    if web == "convex":
        pad_c = ring.point(th0, t + tol + opts.pad_thickness / 2, 0.0)
        web_solid = _convex_web(pad_pts, pad_c, heels, planes, sw)
    else:
        webs = []
        for bpts in blocks_l:
            cen = bpts.mean(axis=0)
            dirs = cen - bpts
            bpts = bpts + inset * dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
            webs.append(hull_points(np.concatenate([pad_pts, bpts])))
        web_solid = Manifold.batch_boolean(webs, OpType.Add)
        web_solid = Manifold.batch_boolean([web_solid] + frees, OpType.Subtract)
    # The pad is structure: the free space only trims the web above it (thin wedges left
    # between a free cone and the pad then sit on the pad instead of floating as slivers).
    solid = Manifold.batch_boolean([web_solid, pad, clevis], OpType.Add)

    cut = [keep] + list(cutters) + hole_cutters
    for b in bolts:
        p0 = b.point + b.axis * (tol + opts.pad_thickness - SPOT_DEPTH)
        pocket = cylinder(p0, p0 + b.axis * 0.1, spot_r, None, segs)
        if intersection_volume(pocket, clevis) > 1e-10:
            raise DesignError(f"{name}: no room for the nut of a ring bolt beside the clevis; "
                              f"widen the band or move the joint")
        cut.append(pocket)
    solid = Manifold.batch_boolean([solid] + cut, OpType.Subtract)
    pieces = solid.decompose()
    if len(pieces) > 1:
        # Drop debris: zero-volume slivers of coincident faces, and loose crumbs (< 1 % of the
        # part) the free space cuts off the web's hull -- no clevis or pad is ever that small.
        total = sum(q.volume() for q in pieces)
        pieces = [q for q in pieces if q.volume() > max(1e-9, 0.01 * total)]
        solid = pieces[0] if len(pieces) == 1 else solid
    if len(pieces) != 1:
        vols = sorted((p.volume() * 1e9 for p in pieces), reverse=True)
        raise DesignError(f"{name}: the part falls apart into {len(pieces)} pieces (the free space "
                          f"of a leg cuts the web); raise the standoff or move the joint "
                          f"(piece volumes {', '.join(f'{v:.0f}' for v in vols)} mm^3)")
    s_occ = (min(s_pad[0], float(s_all.min())), max(s_pad[1], float(s_all.max())))
    return MountGeometry(solid, tuple(seats), tuple(bolts), s_occ, clevis)
