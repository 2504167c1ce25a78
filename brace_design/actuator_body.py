"""The actuator's real outline along a leg -- U-joints, rear clevis, housing, rod, rod end, load
cell -- as coaxial cylinders whose positions follow the leg length, with vectorised clearance
functions for the anchor search and a mesh for checks against the printed parts.

Data: ``brace_design/data/actuator_outlines.toml`` keyed by actuator family (the name's prefix
before the first ``-``, e.g. ``L16`` for ``L16-50-150``), every number cited or marked assumed.

Frames: any frame, as long as A (base joint centre), B (platform joint centre) and the query
points share it; ``ring``-based functions take everything in that ring's frame. Units m.

Leg layout (t along the axis from A, leg length ``L = |B - A|``): each :class:`Segment` runs
between two stations, each fixed either to the base end (``t = offset``) or to the platform end
(``t = L - offset``); so the housing stays with its joint and the rod's visible length follows
the extension. Shapes: A, B (..., 3) -> segment stations (..., S).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import cached_property, lru_cache
from importlib import resources
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:       # manifold3d only for the mesh functions: the kinematics engine imports
    from manifold3d import Manifold     # this module for the outline alone

from .errors import BraceDesignError
from .model import MODULE_RINGS, ActuatorSpec, BraceDesign, Ring


@dataclass(frozen=True)
class Segment:
    """A cylinder of ``radius`` (m) along the leg between two stations; ``start``/``end`` are
    ``(anchor, offset)`` with anchor ``"base"`` (t = offset) or ``"platform"`` (t = L - offset).
    held_by: ``"base"`` / ``"platform"`` for the joint parts the mount at that end holds (the
    U-joint in its clevis: their clearance to the ring carrying that mount is the mount rules'
    standoff, not a body clearance), ``""`` for the actuator itself."""

    name: str
    start: tuple[str, float]
    end: tuple[str, float]
    radius: float
    held_by: str = ""


#: ``OutlineArrays.held`` codes: segment held by no mount, by the base mount, by the platform one
HELD_NONE, HELD_BASE, HELD_PLATFORM = 0, 1, 2


@dataclass(frozen=True)
class OutlineArrays:
    """An outline as arrays for vectorised and compiled code (S segments): anchor (S, 2) int64
    (0 = base, 1 = platform) and offset (S, 2) m of each segment's start and end station;
    radius (S,) m; held (S,) int64 (:data:`HELD_NONE`, :data:`HELD_BASE`, :data:`HELD_PLATFORM`).
    Station of (anchor, offset) on a leg of length L: ``offset`` or ``L - offset``."""

    anchor: np.ndarray
    offset: np.ndarray
    radius: np.ndarray
    held: np.ndarray


@dataclass(frozen=True)
class ActuatorOutline:
    """The swept outline of one actuator with its joints. segments: base to platform; source:
    where the numbers come from; assumed: names of the numbers that are not from a datasheet."""

    name: str
    segments: tuple[Segment, ...]
    source: str
    assumed: tuple[str, ...]

    @property
    def max_radius(self) -> float:
        return max(s.radius for s in self.segments)

    @cached_property
    def arrays(self) -> OutlineArrays:
        """The segments as :class:`OutlineArrays` (read-only)."""
        code = {"base": 0, "platform": 1}
        held = {"": HELD_NONE, "base": HELD_BASE, "platform": HELD_PLATFORM}
        out = OutlineArrays(
            np.array([[code[s.start[0]], code[s.end[0]]] for s in self.segments], np.int64),
            np.array([[s.start[1], s.end[1]] for s in self.segments], float),
            np.array([s.radius for s in self.segments], float),
            np.array([held[s.held_by] for s in self.segments], np.int64))
        for a in (out.anchor, out.offset, out.radius, out.held):
            a.setflags(write=False)
        return out

    def without_held(self, held_by: str) -> "ActuatorOutline":
        """This outline less the joint segments the mount at ``held_by`` (``"base"`` /
        ``"platform"``) holds: the body to compare with the ring carrying that mount."""
        return ActuatorOutline(self.name, tuple(s for s in self.segments if s.held_by != held_by),
                               self.source, self.assumed)

    def describe(self) -> str:
        """One line for reports: what the body model is made of."""
        if len(self.segments) == 1:
            return self.source
        parts = ", ".join(f"{s.name} {2 * s.radius * 1e3:.0f} mm" for s in self.segments)
        return f"the {self.name} outline ({parts} diameter)"

    def sample_plan(self, L_max: float, spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Points along the leg axis for the torso check: (seg (M,) int64, frac (M,), radius
        (M,) m), the point ``t0 + frac (t1 - t0)`` of segment ``seg`` with the clearance taken
        from ``radius``. :meth:`points_per_segment` points on each segment, a station two
        neighbouring segments share sampled once with the larger radius."""
        n = self.points_per_segment(L_max, spacing)
        seg, frac, rad = [], [], []
        for s, k in enumerate(n):
            f = np.linspace(0.0, 1.0, int(k))
            r = self.segments[s].radius
            if s and self.segments[s].start == self.segments[s - 1].end:
                rad[-1] = max(rad[-1], r)            # the shared station, once
                f = f[1:]
            seg += [s] * len(f)
            frac += list(f)
            rad += [r] * len(f)
        return np.array(seg, np.int64), np.array(frac, float), np.array(rad, float)

    def points_per_segment(self, L_max: float, spacing: float) -> np.ndarray:
        """(S,) int64 sample count along each segment so neighbouring points are at most
        ``spacing`` (m) apart on a leg of length ``L_max`` (both ends always: >= 2)."""
        t0, t1, _ = self.stations(np.array(L_max))
        return np.maximum(2, np.ceil((t1 - t0) / spacing - 1e-9).astype(np.int64) + 1)

    def stations(self, L: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For leg lengths L (...): t0, t1 (..., S) axial limits and r (S,) radii (m). Segments
        a short leg squeezes to nothing get t1 = t0 (the housing is never cut: the leg cannot be
        shorter than the actuator's closed length plus the joints)."""
        L = np.asarray(L, float)[..., None]
        def at(st):
            anchor, off = st
            return off if anchor == "base" else L - off
        t0 = np.stack([np.broadcast_to(at(s.start), L.shape[:-1] + (1,))[..., 0]
                       for s in self.segments], -1)
        t1 = np.stack([np.broadcast_to(at(s.end), L.shape[:-1] + (1,))[..., 0]
                       for s in self.segments], -1)
        return t0, np.maximum(t1, t0), np.array([s.radius for s in self.segments])


_MM = 1e-3
_FIELDS = ("housing_width", "housing_depth", "rear_clevis", "rear_clevis_radius", "rod_closed",
           "rod_diameter", "rod_end", "rod_end_radius", "u_joint_radius", "load_cell_radius")


@lru_cache(maxsize=1)
def _table() -> dict:
    text = resources.files("brace_design").joinpath("data/actuator_outlines.toml").read_text()
    return tomllib.loads(text)


def cylinder_outline(actuator: ActuatorSpec, trim: float | None = None) -> ActuatorOutline:
    """The coarse body model: one cylinder of ``body_diameter`` between ``trim`` (m, default
    ``joint_extra / 2``) from each joint centre."""
    t = actuator.joint_extra / 2 if trim is None else float(trim)
    return ActuatorOutline(actuator.name, (Segment("body", ("base", t), ("platform", t),
                                                   actuator.body_diameter / 2),),
                           f"a {actuator.body_diameter * 1e3:.0f} mm cylinder between the joints",
                           ("body",))


def outline_for(actuator: ActuatorSpec, table: dict | None = None) -> ActuatorOutline:
    """The outline of ``actuator`` (its family's entry, sized by its closed length and
    ``joint_extra``). An actuator without an entry gets the conservative cylinder of its
    ``body_diameter`` between the joint trims (what the kinematics checks assume), source says so.
    """
    tab = _table() if table is None else table
    fam = actuator.name.split("-")[0]
    je = actuator.joint_extra / 2
    if fam not in tab:
        cyl = cylinder_outline(actuator)
        return ActuatorOutline(actuator.name, cyl.segments, f"no outline for {fam!r}: "
                               + cyl.source, cyl.assumed)
    e = tab[fam]
    missing = [f for f in _FIELDS if f not in e]
    if missing:
        raise BraceDesignError(f"actuator outline {fam!r}: missing {', '.join(missing)}; add them "
                               "(mm) to the outline table")
    bad = [f for f in _FIELDS if not (np.isfinite(e[f]) and e[f] > 0)]
    if bad:
        raise BraceDesignError(f"actuator outline {fam!r}: {', '.join(bad)} must be > 0 mm")
    v = {f: float(e[f]) * _MM for f in _FIELDS}
    housing = actuator.closed_length - v["rear_clevis"] - v["rod_closed"]
    if housing <= 0:
        raise BraceDesignError(f"actuator {actuator.name}: rear clevis + closed rod "
                               f"({(v['rear_clevis'] + v['rod_closed']) * 1e3:.0f} mm) exceed the "
                               f"closed length {actuator.closed_length * 1e3:.0f} mm; fix the outline")
    r_h = 0.5 * np.hypot(v["housing_width"], v["housing_depth"])
    h0 = je + v["rear_clevis"]
    h1 = h0 + housing
    segs = [Segment("base U-joint", ("base", 0.0), ("base", je), v["u_joint_radius"], "base"),
            Segment("rear clevis", ("base", je), ("base", h0), v["rear_clevis_radius"]),
            Segment("housing", ("base", h0), ("base", h1), float(r_h)),
            Segment("rod", ("base", h1), ("platform", je + v["rod_end"]), v["rod_diameter"] / 2),
            Segment("rod end", ("platform", je + v["rod_end"]), ("platform", je),
                    v["rod_end_radius"]),
            Segment("platform U-joint and load cell", ("platform", je), ("platform", 0.0),
                    v["load_cell_radius"], "platform")]
    if e.get("housing_end", "base") == "platform":
        flip = {"base": "platform", "platform": "base"}
        segs = [Segment(s.name, (flip[s.end[0]], s.end[1]), (flip[s.start[0]], s.start[1]),
                        s.radius, flip.get(s.held_by, "")) for s in reversed(segs)]
    return ActuatorOutline(actuator.name, tuple(segs), str(e.get("source", "")),
                           tuple(e.get("assumed", ())))


# ------------------------------------------------------------------------------------------
# Clearance functions (vectorised)
# ------------------------------------------------------------------------------------------

def point_clearance(outline: ActuatorOutline, A: np.ndarray, B: np.ndarray,
                    P: np.ndarray) -> np.ndarray:
    """Signed distance (m, < 0 inside) from points P (..., Q, 3) to the outline of the legs
    A -> B (..., 3): exact for the union of the coaxial finite cylinders. Returns (..., Q)."""
    A, B, P = (np.asarray(x, float) for x in (A, B, P))
    AB = B - A
    L = np.linalg.norm(AB, axis=-1)
    u = AB / L[..., None]
    v = P - A[..., None, :]
    t = np.einsum("...qi,...i->...q", v, u)                              # (..., Q)
    rho = np.linalg.norm(v - t[..., None] * u[..., None, :], axis=-1)
    t0, t1, r = outline.stations(L)                                      # (..., S)
    dx = rho[..., None] - r                                               # (..., Q, S)
    dy = np.maximum(t0[..., None, :] - t[..., None], t[..., None] - t1[..., None, :])
    out = np.hypot(np.maximum(dx, 0.0), np.maximum(dy, 0.0))
    inside = np.minimum(np.maximum(dx, dy), 0.0)
    empty = (t1 - t0)[..., None, :] <= 0
    sd = np.where(empty, np.inf, out + inside)
    return sd.min(axis=-1)


def surface_points(outline: ActuatorOutline, A: np.ndarray, B: np.ndarray,
                   spacing: float = 3e-3) -> np.ndarray:
    """(..., M, 3) points on the outline's surface (circles on every cylinder at most
    ``spacing`` apart along and around it, both rims and a half-radius ring on each end face).
    M is fixed by the outline and the longest leg in the batch."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    AB = B - A
    L = np.linalg.norm(AB, axis=-1)
    u = AB / L[..., None]
    h = np.where(np.abs(u[..., 2:3]) < 0.9, [0.0, 0.0, 1.0], [1.0, 0.0, 0.0])
    e1 = np.cross(u, h)
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    e2 = np.cross(u, e1)
    t0, t1, r = outline.stations(L)
    Lmax = float(np.max(L))
    t0m, t1m, _ = outline.stations(np.array(Lmax))
    pts = []
    for s in range(len(r)):
        n_ax = max(2, int(np.ceil((t1m[s] - t0m[s]) / spacing)) + 1)
        n_ar = max(8, int(np.ceil(2 * np.pi * r[s] / spacing)))
        f = np.linspace(0.0, 1.0, n_ax)
        a = np.linspace(0.0, 2 * np.pi, n_ar, endpoint=False)
        ts = t0[..., s, None] + f * (t1 - t0)[..., s, None]               # (..., n_ax)
        rad = np.concatenate([np.full(n_ax * n_ar, r[s]), np.full(2 * n_ar, 0.5 * r[s])])
        tt = np.concatenate([np.repeat(ts, n_ar, axis=-1), np.repeat(ts[..., [0, -1]], n_ar, axis=-1)],
                            axis=-1)
        ang = np.concatenate([np.tile(a, n_ax), np.tile(a, 2)])
        c, sn = rad * np.cos(ang), rad * np.sin(ang)
        p = (A[..., None, :] + tt[..., None] * u[..., None, :]
             + c[:, None] * e1[..., None, :] + sn[:, None] * e2[..., None, :])
        pts.append(p)
    return np.concatenate(pts, axis=-2)


def ellipse_distance(x: np.ndarray, y: np.ndarray, a: float, b: float,
                     iterations: int = 6) -> np.ndarray:
    """Signed distance (m, > 0 outside) from points (x, y) to the ellipse (a, b): Newton on the
    foot point's parameter (converged to ~1e-9 m in 6 steps for points within the ellipse's
    scale; independent of ``kinematics.interference``'s first-order form)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    X, Y = np.abs(x), np.abs(y)
    th = np.arctan2(a * Y, b * X)
    for _ in range(iterations):
        c, s = np.cos(th), np.sin(th)
        # f(th) = (p - q(th)) . q'(th) = 0,  q = (a c, b s)
        f = (a * a - b * b) * s * c - X * a * s + Y * b * c
        df = (a * a - b * b) * (c * c - s * s) - X * a * c - Y * b * s
        th = np.clip(th - f / np.where(np.abs(df) < 1e-15, -1e-15, df), 0.0, np.pi / 2)
    c, s = np.cos(th), np.sin(th)
    d = np.hypot(X - a * c, Y - b * s)
    outside = (X / a) ** 2 + (Y / b) ** 2 > 1.0
    return np.where(outside, d, -d)


def band_distance(ring: Ring, P_R: np.ndarray) -> np.ndarray:
    """Signed distance (m, < 0 inside) from points P_R (..., 3) in the ring frame to the ring's
    band: the solid between the inner ellipse (a, b) and its offset by ``thickness`` along the
    normal, ``|z| <= band_width / 2``. Exact for the offset band (offset curves share normals)
    wherever the inner ellipse's foot point is unique (within the evolute's reach)."""
    s = ellipse_distance(P_R[..., 0], P_R[..., 1], ring.a, ring.b)
    hz = np.abs(P_R[..., 2]) - ring.band_width / 2
    hr = np.maximum(-s, s - ring.thickness)        # < 0 between inner and outer surface
    out = np.hypot(np.maximum(hr, 0.0), np.maximum(hz, 0.0))
    return np.where((hr <= 0) & (hz <= 0), np.maximum(hr, hz), out)


def band_clearance(outline: ActuatorOutline, A_R: np.ndarray, B_R: np.ndarray, ring: Ring,
                   spacing: float = 3e-3, reach: float = 0.03) -> np.ndarray:
    """(...) smallest distance (m, < 0 = the body enters the band) between the outline of legs
    A_R -> B_R (..., 3, ring frame) and the ring's band, over the outline's surface points
    (:func:`surface_points`; the error of sampling is second order in ``spacing``). Points more
    than ``reach`` above or below the band get their height gap (a lower bound > ``reach``)
    without the ellipse distance."""
    P = surface_points(outline, A_R, B_R, spacing)
    gap = np.abs(P[..., 2]) - ring.band_width / 2
    near = gap <= reach
    d = gap.copy()
    d[near] = band_distance(ring, P[near])
    return d.min(axis=-1)


def leg_leg_clearance(outline_i: ActuatorOutline, A_i, B_i, outline_j: ActuatorOutline, A_j, B_j,
                      spacing: float = 3e-3) -> np.ndarray:
    """(...) smallest distance (m, < 0 = overlap) between two legs' outlines (same frame): the
    surface points of leg i against leg j's exact signed distance."""
    return point_clearance(outline_j, A_j, B_j, surface_points(outline_i, A_i, B_i, spacing)).min(-1)


# ------------------------------------------------------------------------------------------
# Mesh of the outline and the check against the printed parts
# ------------------------------------------------------------------------------------------

def body_manifold(outline: ActuatorOutline, A: np.ndarray, B: np.ndarray,
                  segments: int = 48) -> "Manifold":
    """The outline of one leg A -> B (3,) as a manifold solid (same frame, m)."""
    from .parts.geometry import cylinder
    A, B = np.asarray(A, float), np.asarray(B, float)
    L = float(np.linalg.norm(B - A))
    u = (B - A) / L
    t0, t1, r = outline.stations(np.array(L))
    parts = [cylinder(A + u * a, A + u * b, float(rr), None, segments)
             for a, b, rr in zip(t0, t1, r) if b - a > 1e-9]
    out = parts[0]
    for p in parts[1:]:
        out = out + p
    return out


def solid_clearance(outline: ActuatorOutline, A: np.ndarray, B: np.ndarray, solid: "Manifold",
                    search: float = 0.03, body: "Manifold | None" = None) -> float:
    """Distance (m) between the outline of leg A -> B (3,) and a printed part's solid (same
    frame), measured on the meshes with manifold3d's ``min_gap`` (capped at ``search``); when
    they intersect, minus the depth of the part's deepest point inside the outline."""
    body = body_manifold(outline, A, B) if body is None else body
    both = body ^ solid
    if both.volume() > 1e-12:
        v = np.asarray(both.to_mesh64().vert_properties)[:, :3]
        return float(point_clearance(outline, A, B, v[None])[0].min())
    return float(body.min_gap(solid, search))


@dataclass(frozen=True)
class KitClearance:
    """Per module: ``ring_m`` smallest distance (m) between any actuator outline and any printed
    ring part (< 0 = they intersect: minus the depth), ``ring_part`` and ``ring_leg`` where it
    occurs; ``mount_m``, ``mount_part``, ``mount_leg`` the same for the mounts not carrying that
    leg. Distances are capped at the search length (nothing closer). ``poses``: how many poses
    were checked, ``scale``: the task-space scale they were taken at (the module's reached
    scale); ``outline_source`` and ``assumed`` of the outline used."""

    module: str
    ring_m: float
    ring_part: str
    ring_leg: int
    mount_m: float
    mount_part: str
    mount_leg: int
    poses: int
    outline_source: str
    assumed: tuple[str, ...]
    scale: float = 1.0

    @property
    def min_m(self) -> float:
        return min(self.ring_m, self.mount_m)


def kit_clearances(design: BraceDesign, parts, n_poses: int = 6, search: float = 0.03,
                   seed: int = 0) -> dict[str, KitClearance]:
    """Measure the actuator-ring clearance on the exported parts: for each module, at its home
    pose and ``n_poses`` task-space boundary poses at the module's reached scale
    (``design.metrics["<module>.scale"]``, 1 without it), the manifold distance (``min_gap``, up
    to ``search`` m) between each leg's outline solid and every printed ring part and every
    mount not carrying that leg. What is left out, as in the search: a leg's own mounts (they
    hold its joints), and against the ring parts of the ring that carries a leg end's mount,
    the U-joint segment that mount holds (``Segment.held_by``: its clearance is the mount's
    standoff). Patient frame. ``parts``: the ``PartSet`` of ``design``. Returns
    {module: KitClearance}."""
    from .kinematics.stewart import leg_state
    from .kinematics.taskspace import displaced_pose, sample_task_space
    from .parts.geometry import placed
    from .results import metric_key      # results -> prescription -> kinematics -> this module

    solids = []
    for p in parts.parts:
        sol = placed(p.solid, p.T_PR)
        solids.append((p.name, p.kind, p.ring, sol,
                       {(s.module, s.leg) for s in p.seats},
                       np.asarray(sol.bounding_box()).reshape(2, 3)))
    metrics = design.metrics if isinstance(getattr(design, "metrics", None), dict) else {}
    held_levels = MODULE_RINGS
    out = {}
    for name in ("lower", "upper"):
        mod = design.module(name)
        lvl_base, lvl_plat = held_levels[name]
        lo = design.rings[lvl_base]
        outline = outline_for(mod.actuator)
        by_level = {lvl_base: outline.without_held("base"), lvl_plat: outline.without_held("platform")}
        sc = float(np.clip(metrics.get(metric_key(name, "scale"), 1.0), 0.0, 1.0))
        T = mod.T_home[None]
        task = design.task(name)
        if n_poses > 0 and sc > 0:
            q = sample_task_space(task, n_boundary=n_poses, n_interior=0, seed=seed)[:n_poses]
            c = np.asarray(task.centre, float)
            T = np.concatenate([T, displaced_pose(mod.T_home, c + sc * (q - c))])
        s = leg_state(mod.p_base, mod.p_platform, T)
        A_L = np.broadcast_to(mod.p_base, s.l.shape)
        B_L = A_L + s.l
        T_PL = lo.T_PR
        best = {"ring": (search, "", -1), "mount": (search, "", -1)}
        for k in range(len(T)):
            for i in range(6):
                A = T_PL[:3, :3] @ A_L[k, i] + T_PL[:3, 3]
                B = T_PL[:3, :3] @ B_L[k, i] + T_PL[:3, 3]
                bodies = {}
                for pname, kind, level, solid, legs, pb in solids:
                    if (name, i) in legs:
                        continue
                    o = by_level.get(level, outline) if kind == "ring" else outline
                    if o not in bodies:
                        body = body_manifold(o, A, B)
                        bodies[o] = (body, np.asarray(body.bounding_box()).reshape(2, 3))
                    body, bb = bodies[o]
                    gap_box = np.linalg.norm(np.maximum(np.maximum(pb[0] - bb[1], bb[0] - pb[1]), 0))
                    if gap_box >= best[kind][0] and gap_box > 0:
                        continue             # its bounding box is farther than the closest so far
                                             # (boxes that touch may still hold a deeper overlap)
                    g = solid_clearance(o, A, B, solid, search, body)
                    if g < best[kind][0]:
                        best[kind] = (g, pname, i)
        out[name] = KitClearance(name, float(best["ring"][0]), best["ring"][1],
                                 int(best["ring"][2]), float(best["mount"][0]), best["mount"][1],
                                 int(best["mount"][2]), len(T), outline.source, outline.assumed, sc)
    return out
