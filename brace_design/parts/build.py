"""``build_parts(design, options) -> PartSet``: every printed part of a brace, checked.

Pure: no file I/O. Solids are manifold3d ``Manifold`` objects in their ring's frame, in metres;
``Part.T_PR`` places a part in the patient frame and ``Part.T_print`` on the print bed.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import trimesh
from manifold3d import Manifold

from ..errors import BraceDesignError, DesignError
from ..model import BraceDesign, Ring
from .. import mount_rules
from .axes import joint_axes
from .checks import (check_bed, check_manifold, check_overlaps, check_stl, check_wall,
                     check_watertight, min_edge, stl_round_trip_ok, thin_fraction)
from .geometry import RingCurve, placed, to_trimesh
from .leg_room import leg_arcs
from .mount import MOUNT_VARIANTS, Bolt, Seat, build_mount
from .mount import mount_territory as _territory
from .options import PartOptions
from .ring import Cut, build_ring, choose_cuts

Progress = Callable[[str, int, int], None]


@dataclass(frozen=True, eq=False)
class Part:
    """One printed part.

    name: file stem, e.g. ``"mount_mid_03"``, ``"ring_pelvic"``, ``"ring_pelvic_seg0"``.
    kind: ``"ring"`` or ``"mount"``; ring: the ring level it belongs to.
    solid: the solid in the ring frame (m).
    T_PR: (4, 4) ring frame -> patient frame.
    T_print: (4, 4) ring frame -> print-bed frame (m): oriented to fit, resting on z = 0 at the
        bed's corner (x, y >= 0).
    bolts: ring-mount fasteners through the part (ring frame).
    seats: universal-joint seats (mounts only).
    cuts: band cuts bounding the part (rings only).
    volume: m^3; checks: results of the print checks (SI).
    """

    name: str
    kind: str
    ring: str
    solid: Manifold
    T_PR: np.ndarray
    T_print: np.ndarray
    volume: float
    bolts: tuple[Bolt, ...] = ()
    seats: tuple[Seat, ...] = ()
    cuts: tuple[Cut, ...] = ()
    checks: dict = field(default_factory=dict)

    def mass(self, density: float) -> float:
        return self.volume * density

    def in_patient(self) -> Manifold:
        return placed(self.solid, self.T_PR)

    def mesh(self, where: str = "ring", mm: bool = False) -> trimesh.Trimesh:
        """Triangle mesh in the ``"ring"``, ``"patient"`` or ``"print"`` frame, m or mm."""
        T = {"ring": None, "patient": self.T_PR, "print": self.T_print}[where]
        return to_trimesh(self.solid, T, 1e3 if mm else 1.0)


@dataclass(frozen=True, eq=False)
class PartSet:
    """All printed parts of a design plus what the kit writer needs (options, cuts per ring)."""

    design: BraceDesign
    options: PartOptions
    parts: tuple[Part, ...]
    cuts: dict[str, tuple[Cut, ...]]
    report: dict

    def __getitem__(self, name: str) -> Part:
        for p in self.parts:
            if p.name == name:
                return p
        raise KeyError(name)

    def __iter__(self):
        return iter(self.parts)

    def __len__(self) -> int:
        return len(self.parts)

    @property
    def mounts(self) -> tuple[Part, ...]:
        return tuple(p for p in self.parts if p.kind == "mount")

    @property
    def rings(self) -> tuple[Part, ...]:
        return tuple(p for p in self.parts if p.kind == "ring")


def _print_frame(solid: Manifold, R: np.ndarray) -> np.ndarray:
    v = np.asarray(solid.to_mesh64().vert_properties)[:, :3] @ R.T
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -v.min(axis=0)
    return T


#: Edges shorter than these (m) may be collapsed to make a part STL-safe (``stl_safe``), the
#: smallest first: a tenth of a micrometre, then one micrometre, both far below print resolution.
STL_SIMPLIFY = (1e-7, 1e-6)


def stl_safe(solid: Manifold, T: np.ndarray | None = None, drop_ids: bool = False) -> Manifold:
    """``solid`` with edges shorter than ``STL_SIMPLIFY[0]`` collapsed (manifold3d
    ``simplify``: a subset of the vertices, no surface moved by more than the tolerance) when
    that keeps it a closed solid of the same volume and genus; else ``solid`` (the STL check
    then decides). Boolean unions of convex pieces that share planes can leave edges of ~10 nm
    that float32 millimetres (an STL) cannot hold and that the mounts' jitter does not move.

    ``simplify`` keeps the edges between faces of different boolean operands. ``drop_ids``
    (the last resort, once the part is final): when that leaves its STL in frame ``T`` (4, 4;
    ``checks.stl_round_trip_ok``) unsafe, the operands' face ids (``original_id``: the pin and
    bolt holes' faces) are dropped (``as_original``) and it collapses those too, at the
    smallest tolerance of :data:`STL_SIMPLIFY` that makes the STL safe with the volume kept to
    1e-6 of it (a 14-year-old's shared middle mount kept a 2 nm edge otherwise; its volume
    moved by 6e-5 mm^3)."""
    vol = solid.volume()
    out = solid.simplify(STL_SIMPLIFY[0])
    plain = out if (out.status() == solid.status() and out.genus() == solid.genus()
                    and abs(out.volume() - vol) <= 1e-12) else solid
    if not drop_ids or stl_round_trip_ok(plain, T):
        return plain
    bare = solid.as_original()
    for tol in STL_SIMPLIFY:
        out = bare.simplify(tol)
        if (out.status() == solid.status() and out.genus() == solid.genus()
                and abs(out.volume() - vol) <= 1e-6 * vol and stl_round_trip_ok(out, T)):
            return out
    return plain


def build_mount_part(mount, ring: Ring, axes, opts: PartOptions, outer: RingCurve,
                     territory: tuple[float, float]):
    """One mount's geometry (``mount.MountGeometry``), the first of :data:`MOUNT_VARIANTS`
    whose solid is STL-safe with at most 1 % of its surface thinner than ``min_wall`` (else
    the STL-safe variant with the least thin surface that built, the wall check then decides;
    an unsafe one only if none is safe). An edge below float precision is moved by rebuilding
    with the next ``jitter``, then collapsed (:func:`stl_safe`). Raises the first variant's
    :class:`DesignError` when none builds."""
    best, best_frac, first_err = None, np.inf, None
    for web, sch in MOUNT_VARIANTS:
        try:
            g, jit = build_mount(mount, ring, axes, opts, outer, territory, sch, web=web), 0
            while jit < 5 and not (min_edge(g.solid) > 1e-7 and stl_round_trip_ok(g.solid)):
                jit += 1
                g = build_mount(mount, ring, axes, opts, outer, territory, sch, jitter=jit,
                                web=web)
        except DesignError as e:
            first_err = first_err or e
            continue
        if not stl_round_trip_ok(g.solid):
            g = dataclasses.replace(g, solid=stl_safe(g.solid))
        # an STL-unsafe solid only when no variant is safe (the STL check then refuses it)
        unsafe = not stl_round_trip_ok(g.solid)
        frac = thin_fraction(g.solid, opts.min_wall) + (1.0 if unsafe else 0.0)
        if frac < best_frac:
            best, best_frac = g, frac
        if frac <= 0.01:
            break
    if best is None:
        raise first_err
    return best


def build_parts(design: BraceDesign, options: PartOptions | None = None,
                progress: Progress | None = None, checks: bool = True) -> PartSet:
    """Build and check every printed part of ``design``.

    Returns a :class:`PartSet`: for each ring one part (``ring_<level>``) or its segments
    (``ring_<level>_seg<k>``), and one part per ``design.mounts`` entry (its name). Raises
    :class:`~brace_design.errors.DesignError` (bad layout) or
    :class:`~brace_design.parts.checks.PrintCheckError` (a part fails a print check), naming the
    part. ``progress(stage, done, total)`` is called as parts are built and checked.
    """
    opts = options or PartOptions()
    tick = progress or (lambda *a: None)
    mount_rules.check_layout(design)
    for ring in design.rings:
        mount_rules.check_fastener(ring, opts)
    axes = joint_axes(design, opts.axis)
    # The rules the anchor search also obeys: a design outside them is refused before anything
    # is built, naming the mount and the rule.
    rules = mount_rules.MountRules.for_design(design, opts)
    margins = mount_rules.check_mounts(rules, design, axes,
                                       raise_on_violation=opts.enforce_mount_rules)
    outer = {r.level: RingCurve(r, r.thickness) for r in design.rings}
    n_total = len(design.mounts) + 3
    built: list[Part] = []
    bolts_by_ring: dict[str, list[Bolt]] = {lvl: [] for lvl in outer}
    busy: dict[str, list[tuple[float, float, str]]] = {lvl: [] for lvl in outer}
    geoms = []
    for k, m in enumerate(design.mounts):
        ring = design.rings[m.ring]
        terr = _territory(design, m, outer[m.ring])
        g = build_mount_part(m, ring, axes, opts, outer[m.ring], terr)
        geoms.append((m, g))
        bolts_by_ring[m.ring] += list(g.bolts)
        s0 = float(outer[m.ring].s_of(m.theta))
        busy[m.ring].append((s0 + g.s_range[0], s0 + g.s_range[1], m.name))
        tick("mounts", k + 1, n_total)
    cuts: dict[str, tuple[Cut, ...]] = {}
    for k, ring in enumerate(design.rings):
        name = f"ring_{ring.level}"
        # the opening's and splits' tabs stand out of the band: away from the legs where they can
        cs = choose_cuts(ring, name, busy[ring.level], opts, outer[ring.level],
                         avoid=leg_arcs(design, ring, outer[ring.level], opts))
        segs, cs = build_ring(ring, bolts_by_ring[ring.level], cs, opts)
        cuts[ring.level] = tuple(cs)
        for i, (solid, _) in enumerate(segs):
            nm = name if len(segs) == 1 else f"{name}_seg{i}"
            built.append(Part(nm, "ring", ring.level, solid, ring.T_PR, np.eye(4), solid.volume(),
                              bolts=tuple(bolts_by_ring[ring.level]), cuts=tuple(cs)))
        tick("rings", len(design.mounts) + k + 1, n_total)
    for m, g in geoms:
        ring = design.rings[m.ring]
        built.append(Part(m.name, "mount", m.ring, g.solid, ring.T_PR, np.eye(4), g.solid.volume(),
                          bolts=g.bolts, seats=g.seats))
    report: dict = {"parts": {}, "mount_rules": dataclasses.asdict(rules),
                    "mount_rule_margins_m": {
                        m.name: dict(zip(mount_rules.MARGIN_COLUMNS, (float(x) for x in row)))
                        for lvl, M in margins.items()
                        for m, row in zip([m for m in design.mounts if m.ring == lvl], M)}}
    # Layout first: parts on top of each other are the most informative error.
    report["overlap_pairs_tested"] = check_overlaps([p.name for p in built],
                                                    [p.in_patient() for p in built])
    parts = []
    for k, p in enumerate(built):
        chk: dict = {}
        check_manifold(p.name, p.solid)
        R = check_bed(p.name, p.solid, opts.bed)
        if not stl_round_trip_ok(p.solid, _print_frame(p.solid, R)):
            p = dataclasses.replace(p, solid=stl_safe(p.solid, _print_frame(p.solid, R), drop_ids=True))
        if checks:
            chk["volume_trimesh_m3"] = check_watertight(p.name, p.solid)
            chk["wall_p1_m"] = check_wall(p.name, p.solid, opts.min_wall)
        T_print = _print_frame(p.solid, R)
        check_stl(p.name, p.solid, T_print)
        v = np.asarray(p.solid.to_mesh64().vert_properties)[:, :3]
        chk["bed_extent_m"] = np.ptp(v @ R.T, axis=0).tolist()
        if p.seats:
            chk["max_bend_deg"] = [float(np.rad2deg(s.max_dev)) for s in p.seats]
        parts.append(Part(p.name, p.kind, p.ring, p.solid, p.T_PR, T_print, p.volume, p.bolts,
                          p.seats, p.cuts, chk))
        report["parts"][p.name] = chk
        tick("checks", k + 1, len(built))
    return PartSet(design, opts, tuple(parts), cuts, report)


def build_check(design: BraceDesign, options: PartOptions | None = None) -> tuple[bool, str]:
    """(ok, reason): whether ``design`` exports, by building and checking every part
    (:func:`build_parts`; ~5-8 s for a 24-mount design on one core) after the fast
    ``mount_rules.export_check`` (which answers first when a rule is broken). reason is
    ``"ok"`` or the one-line error the export would print."""
    fast = mount_rules.export_check(design, options)
    if not fast.ok:
        return False, fast.reason
    try:
        build_parts(design, options)
    except BraceDesignError as e:
        return False, str(e)
    return True, "ok"
