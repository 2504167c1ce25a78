"""Where the legs pass the rings: arcs of a ring the opening's and the splits' tabs must avoid.

A ring's opening and its splits are closed by tabs that stand ``PartOptions.tab_height`` out of
the band (``parts.ring``). The anchor search keeps every actuator body ``band_margin`` clear of
the *band* over the task space, but it does not know where the tabs will be, so a leg that
passes the band closely can meet a tab placed under it (measured on the bundled example: a
housing 4 mm from the band, 0.0 mm from the opening's tab). The cuts are therefore placed, like
around the mounts, outside the arcs where some leg's outline comes within the tab's reach over
the module's task space: :func:`leg_arcs` gives those arcs in the form ``ring.choose_cuts``
takes for its occupied ranges.
"""

from __future__ import annotations

import numpy as np

from ..actuator_body import outline_for
from ..kinematics.interference import band_point_distance, outline_segments
from ..kinematics.stewart import leg_state
from ..kinematics.taskspace import displaced_pose, sample_task_space
from ..model import MODULE_RINGS, BraceDesign, Ring
from ..results import metric_key
from .geometry import RingCurve
from .options import PartOptions

#: which ring carries each module's base / platform joints (their U-joints are held there)
_HELD = MODULE_RINGS
#: clearance kept between a leg's outline and a tab (m)
TAB_CLEARANCE = 1.0e-3


def leg_poses(design: BraceDesign, module: str, n_poses: int = 24, seed: int = 0) -> np.ndarray:
    """(N, 4, 4) poses of ``module`` a leg sweeps: home and ``n_poses`` task-space boundary
    poses at the module's reached scale (``design.metrics["<module>.scale"]``, 1 without it)."""
    mod = design.module(module)
    metrics = design.metrics if isinstance(getattr(design, "metrics", None), dict) else {}
    sc = float(np.clip(metrics.get(metric_key(module, "scale"), 1.0), 0.0, 1.0))
    T = mod.T_home[None]
    if n_poses > 0 and sc > 0:
        task = design.task(module)
        q = sample_task_space(task, n_boundary=n_poses, n_interior=0, seed=seed)[:n_poses]
        c = np.asarray(task.centre, float)
        T = np.concatenate([T, displaced_pose(mod.T_home, c + sc * (q - c))])
    return T


def leg_arcs(design: BraceDesign, ring: Ring, curve: RingCurve, options: PartOptions | None = None,
             n_poses: int = 24, spacing: float = 2.0e-3) -> list[tuple[float, float, str]]:
    """Arc-length ranges (m, absolute on ``curve``, the ring's outer curve) where a leg of either
    module comes within a tab's reach of ``ring``: some point of its outline (``actuator_body``,
    sampled every ``spacing`` along the leg, at the poses of :func:`leg_poses`) is closer than
    its radius + :data:`TAB_CLEARANCE` to the band grown outwards by ``tab_height``. Each such
    point, at distance d from that grown band in its cross-section, occupies its position on
    the ring +- sqrt((radius + clearance)^2 - d^2) along it; the ranges are merged
    per leg and named ``"<module> leg <i>"``. The joint segments a mount holds against this ring
    are left out (the mount's own arc covers them)."""
    opts = options or PartOptions()
    R, p = np.asarray(ring.R_PR), np.asarray(ring.p_PR)
    P_len = curve.perimeter
    out = []
    for module in ("lower", "upper"):
        mod = design.module(module)
        outline = outline_for(mod.actuator)
        base_lvl, plat_lvl = _HELD[module]
        if ring.level == base_lvl:
            outline = outline.without_held("base")
        elif ring.level == plat_lvl:
            outline = outline.without_held("platform")
        T = leg_poses(design, module, n_poses)
        s = leg_state(mod.p_base, mod.p_platform, T)
        A = np.broadcast_to(mod.p_base, s.l.shape)
        S0, S1, empty = outline_segments(outline, A, s.u, s.L)           # (N, 6, S, 3)
        T_PL = design.rings[base_lvl].T_PR
        n = max(int(np.ceil(mod.actuator.L_max / spacing)), 2)
        w = np.linspace(0.0, 1.0, n)
        pts = S0[..., None, :] + w[:, None] * (S1 - S0)[..., None, :]    # (N, 6, S, n, 3)
        pts = pts @ T_PL[:3, :3].T + T_PL[:3, 3]                         # patient frame
        q_R = (pts - p) @ R                                               # ring frame
        radius = outline.arrays.radius[None, None, :, None]
        d = band_point_distance(q_R, ring.a, ring.b, ring.thickness + opts.tab_height,
                                ring.band_width)
        near = (d < radius + TAB_CLEARANCE) & ~empty[..., None]
        for leg in range(6):
            hit = near[:, leg]
            if not hit.any():
                continue
            q = q_R[:, leg][hit]
            # a tab at arc offset t from the point is sqrt(d^2 + t^2) away (d: its distance in
            # the band's cross-section): blocked for |t| < sqrt((r + c)^2 - d^2)
            reach = np.broadcast_to(radius[0, 0] + TAB_CLEARANCE, hit.shape)[hit]
            half = np.sqrt(np.maximum(reach ** 2 - d[:, leg][hit] ** 2, 0.0))
            s_mid = curve.s_of(curve.nearest_theta(q[:, :2]))
            out += _merged(s_mid - half, s_mid + half, P_len, f"{module} leg {leg}")
    return out


def _merged(lo: np.ndarray, hi: np.ndarray, P_len: float, name: str) -> list[tuple[float, float, str]]:
    """Union of the periodic ranges [lo, hi] (arc length, period ``P_len``) as sorted ranges."""
    length = hi - lo
    lo = np.mod(lo, P_len)
    hi = lo + length
    order = np.argsort(lo)
    lo, hi = lo[order], hi[order]
    out: list[list[float]] = []
    for a, b in zip(lo, hi):
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([float(a), float(b)])
    return [(a, b, name) for a, b in out]
