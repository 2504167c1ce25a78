"""Parametrisation of the 24 leg ends: a design vector in [bounds] <-> joint centres on the rings.

Mounts (printed parts) sit on a ring at an angle ``theta`` of its ellipse, a radial ``standoff``
outside the band's outer surface; each joint a mount carries has its own height offset ``dz``
from the ring mid-plane. Mount order: pelvic mounts carry the lower module's base joints (leg i),
upper-ring mounts the upper module's platform joints; middle-ring mounts either each carry the
lower module's platform joint *and* the upper module's base joint of leg i (``shared_mid``, as in
Ray et al.'s (2023) 18-part brace; the upper joint sits >= ``joint_gap`` above the lower one) or one each
(24 parts).

With ``symmetric`` the layout is mirror-symmetric about the sagittal (y-z) plane (x is the
patient's right): legs 3, 4, 5 are the mirror images (theta -> pi - theta, same standoff and dz) of
legs 0, 1, 2, so only half the parameters are free.

Angles are encoded by ``u`` in [0, 1] along the ring's *free* arcs (keep-outs removed), so every
vector satisfies the keep-outs by construction; with ``hole_pitch`` the angle snaps to holes at a
fixed arc-length pitch along the ring's inner ellipse (only holes in free arcs).

Design vectors are batched: ``X`` has shape (P, D) for a population of P candidates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DesignError
from ..model import Ring, RingSet
from ..mount_rules import search_margin
from .requirements import KeepOut, MountLimits, Requirements

TWO_PI = 2 * np.pi
#: mount rules that compare two joints of one mount (not applicable to one-joint mounts)
PAIR_RULES = ("joint_clash", "joint_gap")


@dataclass(frozen=True)
class LayoutOptions:
    """shared_mid: one part holds both middle-ring joints of a leg pair (18 parts) vs 24 parts.
    symmetric: mirror symmetry about the sagittal plane.
    hole_pitch: None for continuous angles, else holes every ``hole_pitch`` m along the ring."""

    shared_mid: bool = True
    symmetric: bool = True
    hole_pitch: float | None = None


class AngleMap:
    """Maps u in [0, 1] to an angle on a ring's free arcs (and back), optionally onto holes."""

    def __init__(self, ring: Ring, keepouts: list[KeepOut], hole_pitch: float | None,
                 min_free: float):
        blocked = []
        for k in keepouts:
            if k.half_width <= 0:
                continue
            s0 = float(np.mod(k.centre - k.half_width, TWO_PI))
            e0 = s0 + 2 * k.half_width
            blocked += [(s0, TWO_PI), (0.0, e0 - TWO_PI)] if e0 > TWO_PI else [(s0, e0)]
        blocked.sort()
        merged: list[list[float]] = []
        for s0, e0 in blocked:
            if merged and s0 <= merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], e0)
            else:
                merged.append([s0, e0])
        free, cur = [], 0.0
        for s0, e0 in merged:
            if s0 > cur:
                free.append((cur, s0))
            cur = max(cur, e0)
        if cur < TWO_PI:
            free.append((cur, TWO_PI))
        if len(free) >= 2 and free[0][0] == 0.0 and free[-1][1] == TWO_PI:
            free = [(free[-1][0], free[0][1] + TWO_PI)] + free[1:-1]
        self.free = [(s, e) for s, e in free if e - s > 1e-9]
        total = sum(e - s for s, e in self.free)
        self.total = total
        if total < min_free:
            raise DesignError(
                f"{ring.level} ring: keep-outs leave {np.rad2deg(total):.0f} deg free, the mounts "
                f"need at least {np.rad2deg(min_free):.0f} deg; shrink or remove keep-outs")
        self.cum = np.concatenate([[0.0], np.cumsum([e - s for s, e in self.free])])
        self.starts = np.array([s for s, _ in self.free])
        self.holes = None
        if hole_pitch is not None:
            if not hole_pitch > 0:
                raise DesignError(f"hole pitch must be > 0 mm, got {hole_pitch * 1e3:g} mm")
            # holes every hole_pitch along the inner ellipse from the anterior point (90 deg)
            # both ways, so the hole set is mirror-symmetric about the sagittal plane
            th = np.linspace(np.pi / 2, 1.5 * np.pi, 4097)
            pts = ring.point(th)
            s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
            n = int(np.floor(s[-1] / hole_pitch + 1e-9))
            ccw = np.interp(np.arange(n + 1) * hole_pitch, s, th)
            if s[-1] - n * hole_pitch < 0.5 * hole_pitch:
                ccw = ccw[:-1] if n * hole_pitch > s[-1] - 1e-12 else ccw
            hole_th = np.unique(np.round(np.mod(np.concatenate([ccw, np.pi - ccw]), TWO_PI), 12))
            ok = np.array([self.is_free(t) for t in hole_th])
            self.holes = hole_th[ok]
            if len(self.holes) < 6:
                raise DesignError(f"{ring.level} ring: only {len(self.holes)} holes at "
                                  f"{hole_pitch * 1e3:g} mm pitch outside keep-outs; use a finer pitch")

    def is_free(self, theta: float) -> bool:
        t = np.mod(theta, TWO_PI)
        return any(s <= t + k * TWO_PI <= e for s, e in self.free for k in (0, 1))

    def theta(self, u: np.ndarray) -> np.ndarray:
        """u (...) in [0, 1] -> angles (rad) in [0, 2pi)."""
        u = np.clip(np.asarray(u, float), 0.0, 1.0)
        if self.holes is not None:
            idx = np.minimum((u * len(self.holes)).astype(int), len(self.holes) - 1)
            return self.holes[idx]
        pos = u * self.total
        k = np.clip(np.searchsorted(self.cum, pos, side="right") - 1, 0, len(self.free) - 1)
        return np.mod(self.starts[k] + pos - self.cum[k], TWO_PI)

    def u(self, theta: float) -> float:
        """Inverse of :meth:`theta` (nearest free angle for a blocked one)."""
        if self.holes is not None:
            d = np.abs(np.angle(np.exp(1j * (self.holes - theta))))
            return (int(np.argmin(d)) + 0.5) / len(self.holes)
        best, best_d = 0.0, np.inf
        for k, (s, e) in enumerate(self.free):
            for off in (-TWO_PI, 0.0, TWO_PI):
                t = np.clip(theta + off, s, e)
                d = abs(theta + off - t)
                if d < best_d:
                    best, best_d = self.cum[k] + (t - s), d
        return float(best / self.total)


def ring_points(a: float, b: float, theta: np.ndarray, radial: np.ndarray, dz: np.ndarray) -> np.ndarray:
    """Batched ``Ring.point``: (...) arrays -> (..., 3) in the ring frame (m)."""
    theta, radial, dz = np.broadcast_arrays(np.asarray(theta, float), np.asarray(radial, float),
                                            np.asarray(dz, float))
    c, s = np.cos(theta), np.sin(theta)
    nx, ny = b * c, a * s
    nn = np.sqrt(nx * nx + ny * ny)
    return np.stack([a * c + radial * nx / nn, b * s + radial * ny / nn, dz], axis=-1)


@dataclass(frozen=True)
class Decoded:
    """A decoded population. anchors[module] = (A (P, 6, 3) base joints in the lower ring frame,
    B (P, 6, 3) platform joints in the upper ring frame); theta (P, n_mounts), standoff
    (P, n_mounts), dz[(module, end)] (P, 6) per joint."""

    anchors: dict
    theta: np.ndarray
    standoff: np.ndarray
    dz: dict


class Layout:
    """The parametrisation for one ring set, option set and requirement set (see module doc)."""

    def __init__(self, rings: RingSet, options: LayoutOptions, req: Requirements):
        self.rings, self.opt, self.req = rings, options, req
        lim: MountLimits = req.limits
        keep = list(req.keepouts)
        if options.symmetric:
            keep = keep + [k.mirrored() for k in keep]
        # mounts: (ring, leg, joints[(module, end)])
        mounts = [("pelvic", i, (("lower", "base"),)) for i in range(6)]
        if options.shared_mid:
            mounts += [("mid", i, (("lower", "platform"), ("upper", "base"))) for i in range(6)]
        else:
            mounts += [("mid", i, (("lower", "platform"),)) for i in range(6)]
            mounts += [("mid", i, (("upper", "base"),)) for i in range(6)]
        mounts += [("upper", i, (("upper", "platform"),)) for i in range(6)]
        self.mounts = mounts
        # each mount's bounds: those of the actuators its joints carry (Requirements.limits_for)
        self.mount_limits = [req.limits_for([mod for mod, _ in joints]) for _, _, joints in mounts]
        self.maps = {}
        for lvl in ("pelvic", "mid", "upper"):
            ring = rings[lvl]
            n = sum(1 for m in mounts if m[0] == lvl)
            per = lim.mount_width / (0.5 * (ring.a + ring.b))
            self.maps[lvl] = AngleMap(ring, [k for k in keep if k.ring == lvl], options.hole_pitch,
                                      min_free=n * per)
        nfree = 3 if options.symmetric else 6
        self.free_mounts = [k for k, m in enumerate(mounts) if m[1] < nfree]
        # parameter slots
        lo, hi, names = [], [], []
        for k in self.free_mounts:
            ring, leg, joints = mounts[k]
            lim = self.mount_limits[k]
            lo.append(0.0); hi.append(1.0); names.append(f"u_{ring}_{k}")
            lo.append(lim.standoff_min); hi.append(lim.standoff_max); names.append(f"standoff_{ring}_{k}")
            H = rings[ring].band_width / 2 + lim.dz_reach
            if len(joints) == 1:
                lo.append(-H); hi.append(H); names.append(f"dz_{ring}_{k}")
            else:
                if 2 * H < lim.joint_gap:
                    raise DesignError(f"mid ring: a shared mount spans {2 * H * 1e3:.0f} mm, its two "
                                      f"joints need {lim.joint_gap * 1e3:.0f} mm; raise dz_reach or "
                                      "use separate mounts")
                lo.append(-H); hi.append(H - lim.joint_gap); names.append(f"dzlo_{ring}_{k}")
                lo.append(0.0); hi.append(1.0); names.append(f"dzfrac_{ring}_{k}")
        self.lower_bounds = np.array(lo)
        self.upper_bounds = np.array(hi)
        self.names = names
        self.dim = len(lo)

    @property
    def bounds(self) -> list[tuple[float, float]]:
        return list(zip(self.lower_bounds, self.upper_bounds))

    def module_columns(self, module: str) -> np.ndarray:
        """Indices (K,) of the design-vector columns that move a joint of ``module`` (its own
        mounts' angle, standoff and heights; with shared middle mounts, those mounts' columns
        too, which also move the other module)."""
        cols, col = [], 0
        for k in self.free_mounts:
            ring, leg, joints = self.mounts[k]
            n = 3 if len(joints) == 1 else 4
            if any(mod == module for mod, _ in joints):
                cols += range(col, col + n)
            col += n
        return np.array(cols, dtype=int)

    # ------------------------------------------------------------------------------------------
    def decode(self, X: np.ndarray) -> Decoded:
        """(P, D) design vectors -> joint centres (see :class:`Decoded`)."""
        X = np.atleast_2d(np.asarray(X, float))
        P = X.shape[0]
        nm = len(self.mounts)
        theta = np.zeros((P, nm))
        stand = np.zeros((P, nm))
        dz = {(m, e): np.zeros((P, 6)) for m in ("lower", "upper") for e in ("base", "platform")}
        col = 0
        free_vals = {}
        for k in self.free_mounts:
            ring, leg, joints = self.mounts[k]
            th = self.maps[ring].theta(X[:, col]); col += 1
            st = X[:, col]; col += 1
            if len(joints) == 1:
                z = [X[:, col]]; col += 1
            else:
                lim = self.mount_limits[k]
                H = self.rings[ring].band_width / 2 + lim.dz_reach
                zlo = X[:, col]; frac = X[:, col + 1]; col += 2
                zup = zlo + lim.joint_gap + frac * np.maximum(H - lim.joint_gap - zlo, 0.0)
                z = [zlo, zup]
            free_vals[k] = (th, st, z)
        for k, (ring, leg, joints) in enumerate(self.mounts):
            if k in free_vals:
                th, st, z = free_vals[k]
            else:  # mirror of the mount with leg - 3 on the same ring and joint set
                src = next(j for j in self.free_mounts
                           if self.mounts[j][0] == ring and self.mounts[j][1] == leg - 3
                           and self.mounts[j][2] == joints)
                th0, st, z = free_vals[src]
                th = np.mod(np.pi - th0, TWO_PI)
            theta[:, k], stand[:, k] = th, st
            for (mod, end), zz in zip(joints, z):
                dz[(mod, end)][:, leg] = zz
        # joint centres
        pts = {}
        for k, (ring, leg, joints) in enumerate(self.mounts):
            r = self.rings[ring]
            for (mod, end) in joints:
                pts.setdefault((mod, end), np.zeros((P, 6, 3)))
                pts[(mod, end)][:, leg] = ring_points(r.a, r.b, theta[:, k], r.thickness + stand[:, k],
                                                      dz[(mod, end)][:, leg])
        anchors = {m: (pts[(m, "base")], pts[(m, "platform")]) for m in ("lower", "upper")}
        return Decoded(anchors, theta, stand, dz)

    def spacing_margin(self, dec: Decoded) -> np.ndarray:
        """(P,) smallest (distance between two mount centres on a ring - mount_width) (m)."""
        P = dec.theta.shape[0]
        out = np.full(P, np.inf)
        for lvl in ("pelvic", "mid", "upper"):
            idx = [k for k, m in enumerate(self.mounts) if m[0] == lvl]
            r = self.rings[lvl]
            p = ring_points(r.a, r.b, dec.theta[:, idx], 0.0, 0.0)[..., :2]
            d = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1)
            n = len(idx)
            d = d + np.where(np.eye(n, dtype=bool), np.inf, 0.0)
            out = np.minimum(out, d.reshape(P, -1).min(axis=1))
        return out - self.req.limits.mount_width

    def mount_rule_margin(self, dec: Decoded, rules, columns: tuple[str, ...]) -> np.ndarray:
        """(P,) smallest margin (m, >= 0 holds) of every mount against the printed mounts'
        ``rules`` (``mount_rules.MountRules``) in ``columns`` (names of
        ``mount_rules.MARGIN_COLUMNS``), evaluated as ``mount_rules.mount_rule_margins`` does for
        the parts, with each joint's axis along its leg at the home pose and the rules' default
        free-cone half-angle (the parts use the mean axis over the task space and its largest
        bend: ``mount_rules.export_check`` checks the finished design with those)."""
        P = dec.theta.shape[0]
        axes = {}
        for m, (lo_lvl, up_lvl) in (("lower", ("pelvic", "mid")), ("upper", ("mid", "upper"))):
            A, B = dec.anchors[m]                            # (P, 6, 3) lower / upper ring frame
            T = self.rings.T_lower_upper(m)
            B_lo = B @ T[:3, :3].T + T[:3, 3]
            u = B_lo - A
            u /= np.linalg.norm(u, axis=-1, keepdims=True)   # base -> platform, lower frame
            axes[(m, "base")] = u
            axes[(m, "platform")] = -u @ T[:3, :3]           # platform -> base, upper frame
        out = np.full(P, np.inf)
        for lvl in ("pelvic", "mid", "upper"):
            ks = [k for k, mt in enumerate(self.mounts) if mt[0] == lvl]
            kmax = max(len(self.mounts[k][2]) for k in ks)
            if kmax == 1 and set(columns) <= set(PAIR_RULES):
                continue            # rules between a mount's joints: nothing to check here
            dz = np.full((P, len(ks), kmax), np.nan)
            ax = np.zeros((P, len(ks), kmax, 3))
            ax[..., 2] = 1.0
            for i, k in enumerate(ks):
                _, leg, joints = self.mounts[k]
                for j, (mod, end) in enumerate(joints):
                    dz[:, i, j] = dec.dz[(mod, end)][:, leg]
                    ax[:, i, j] = axes[(mod, end)][:, leg]
            out = np.minimum(out, search_margin(rules, self.rings[lvl], dec.theta[:, ks],
                                                dec.standoff[:, ks], dz, ax, columns=columns))
        return out

    # ------------------------------------------------------------------------------------------
    def encode_legs(self, theta: dict, standoff: float, dz: dict) -> np.ndarray:
        """A design vector from per-leg angles ``theta[(module, end)]`` (6,) and dz (6,) (rad, m)
        and one standoff (m); legs 3..5 must mirror legs 0..2 when ``symmetric``. For shared
        middle mounts the lower platform angle is used."""
        x = []
        for k in self.free_mounts:
            ring, leg, joints = self.mounts[k]
            lim = self.mount_limits[k]
            mod, end = joints[0]
            x.append(self.maps[ring].u(float(theta[(mod, end)][leg])))
            x.append(float(np.clip(standoff, lim.standoff_min, lim.standoff_max)))
            H = self.rings[ring].band_width / 2 + lim.dz_reach
            if len(joints) == 1:
                x.append(float(np.clip(dz[(mod, end)][leg], -H, H)))
            else:
                zlo = float(np.clip(dz[("lower", "platform")][leg], -H, H - lim.joint_gap))
                zup = float(dz[("upper", "base")][leg])
                room = H - lim.joint_gap - zlo
                x.append(zlo)
                x.append(float(np.clip((zup - zlo - lim.joint_gap) / room, 0, 1)) if room > 1e-12 else 0.0)
        return np.array(x)
