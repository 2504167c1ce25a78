"""Interference and joint-angle checks over many poses, vectorised.

The body model of every leg is its actuator's outline (``actuator_body.ActuatorOutline``: coaxial
segments -- U-joints, rear clevis, housing, rod that follows the extension, rod end, load cell --
each of its own radius along its own axial span; ``outline_for(geometry.actuator)`` unless the
caller passes ``outline``). Every clearance treats a segment as the capsule of its radius around
its axial span (a cylinder with round end caps: at most one radius conservative at the ends of a
segment, exact along its side).

* leg-leg: smallest distance between two legs' outlines, segment capsule to segment capsule
  (:func:`leg_leg_clearances`). :func:`leg_leg_distances` keeps the legacy axis-to-axis distance
  of the trimmed legs, compared with the body diameter by its callers.
* leg-torso: clearance of each leg's outline to the torso through a caller-supplied
  signed-distance callable (the scans stage builds one from a mesh or an SDF grid; kinematics
  never imports scans), sampled along every segment.
* leg-band: clearance of each leg's outline to the rings' bands (elliptic annular cylinders:
  inner ellipse a, b, radial ``thickness`` outwards, height ``band_width``), including the leg's
  own rings: a body tilted into its ring's band, or a leg passing another ring, is a clash the
  mounts cannot fix. The U-joint segments a mount holds (``Segment.held_by``) are left out
  against the ring carrying that mount only: their distance to it is the mount's standoff, which
  the mount rules size for the clevis.
* universal-joint bend: angle between each leg and its joint axis at both ends
  (``ModuleGeometry.axis_base`` / ``axis_platform``, in the ring frames; None -> the leg direction
  at the home pose), compared with ``bend_limit``.

Passing ``trim`` (m) instead of an outline selects the legacy model: one cylinder of
``body_diameter`` between ``trim`` from each joint centre.

Poses are module poses (upper ring frame in lower ring frame), (N, 4, 4) or (N, 6) pose vectors,
or displacements via :func:`~brace_design.kinematics.taskspace.displaced_pose`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..actuator_body import HELD_BASE, HELD_PLATFORM, ActuatorOutline, cylinder_outline, outline_for
from ..defaults import TORSO_MARGIN
from ..model import MODULE_RINGS, ModuleGeometry
from .pose import as_matrix
from .stewart import leg_state

__all__ = ["LEG_PAIRS", "segment_distance", "leg_segments", "leg_leg_distances",
           "cross_module_leg_distances", "body_model", "outline_segments", "leg_leg_clearances",
           "leg_leg_min_clearance",
           "leg_torso_clearance", "segment_band_distance", "leg_band_clearance",
           "joint_bend_angles", "InterferenceReport", "check_interference", "GOLDEN_STEPS"]

#: (level of the ring holding the base joints, of the one holding the platform joints) per module
_HELD_RINGS = MODULE_RINGS
#: golden-section steps refining the sampled leg-band minimum (bracket shrinks by 0.618^steps)
GOLDEN_STEPS = 8
_GOLD = 0.6180339887498949

#: The 15 unordered leg pairs (i, j), i < j, in the order of the distance columns.
LEG_PAIRS: tuple[tuple[int, int], ...] = tuple(itertools.combinations(range(6), 2))


def segment_distance(P0: np.ndarray, P1: np.ndarray, Q0: np.ndarray, Q1: np.ndarray) -> np.ndarray:
    """Minimum distance between segments [P0, P1] and [Q0, Q1], all (..., 3) -> (...,).

    Closest points by the clamped parametric solution (Ericson, Real-Time Collision Detection
    section 5.1.9), robust to parallel and degenerate (zero-length) segments."""
    P0, P1, Q0, Q1 = (np.asarray(x, float) for x in (P0, P1, Q0, Q1))
    d1 = P1 - P0
    d2 = Q1 - Q0
    r = P0 - Q0
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    f = np.einsum("...i,...i->...", d2, r)
    c = np.einsum("...i,...i->...", d1, r)
    b = np.einsum("...i,...i->...", d1, d2)
    eps = 1e-300
    denom = a * e - b * b
    # s on P: unclamped from the infinite lines, parallel -> 0
    par = denom <= 1e-14 * np.maximum(a * e, eps)
    s = np.where(par, 0.0, np.clip((b * f - c * e) / np.where(par, 1.0, denom), 0.0, 1.0))
    s = np.where(e <= eps, np.clip(-c / np.where(a <= eps, 1.0, a), 0.0, 1.0), s)   # Q is a point
    s = np.where(a <= eps, 0.0, s)                                                    # P is a point
    t = np.where(e <= eps, 0.0, (b * s + f) / np.where(e <= eps, 1.0, e))
    # clamp t and recompute s where needed
    t_c = np.clip(t, 0.0, 1.0)
    s = np.where(t_c != t, np.clip((b * t_c - c) / np.where(a <= eps, 1.0, a), 0.0, 1.0), s)
    s = np.where(a <= eps, 0.0, s)
    diff = (P0 + s[..., None] * d1) - (Q0 + t_c[..., None] * d2)
    return np.sqrt(np.einsum("...i,...i->...", diff, diff))


def leg_segments(geometry: ModuleGeometry, T: np.ndarray, trim: float | None = None):
    """Body segments of the six legs in the lower ring frame for poses (N, 4, 4) or (N, 6):
    returns (start (N, 6, 3), end (N, 6, 3)), each leg's joint-centre segment shortened by
    ``trim`` (m) at both ends (default ``joint_extra / 2``; clipped so a segment never inverts)."""
    T = as_matrix(T)
    s = leg_state(geometry.p_base, geometry.p_platform, T)
    trim = geometry.actuator.joint_extra / 2 if trim is None else float(trim)
    t = np.minimum(trim, 0.5 * s.L)[..., None]
    A = np.broadcast_to(geometry.p_base, s.l.shape)
    return A + t * s.u, A + s.l - t * s.u


def body_model(geometry: ModuleGeometry, outline: ActuatorOutline | None = None,
               trim: float | None = None) -> ActuatorOutline:
    """The body model the checks use: ``outline`` if given, else the legacy cylinder when
    ``trim`` is given, else the actuator's outline (``actuator_body.outline_for``)."""
    if outline is not None:
        return outline
    if trim is not None:
        return cylinder_outline(geometry.actuator, trim)
    return outline_for(geometry.actuator)


def outline_segments(outline: ActuatorOutline, A: np.ndarray, u: np.ndarray, L: np.ndarray):
    """Axis ends of every outline segment of legs from A along unit u with length L:
    A, u (..., 3), L (...) -> (S0, S1 (..., S, 3) m, empty (..., S) bool: segments a short leg
    squeezes to zero length, which have no body)."""
    t0, t1, _ = outline.stations(L)
    S0 = A[..., None, :] + t0[..., None] * u[..., None, :]
    S1 = A[..., None, :] + t1[..., None] * u[..., None, :]
    return S0, S1, (t1 - t0) <= 0


def _leg_axes(geometry: ModuleGeometry, T: np.ndarray):
    """(A (N, 6, 3), u (N, 6, 3), L (N, 6)) joint centres, unit directions and lengths."""
    s = leg_state(geometry.p_base, geometry.p_platform, as_matrix(T))
    return np.broadcast_to(geometry.p_base, s.l.shape), s.u, s.L


def leg_leg_clearances(geometry: ModuleGeometry, T: np.ndarray,
                       outline: ActuatorOutline | None = None) -> np.ndarray:
    """(N, 15) smallest distance (m, < 0 = overlap) between the outlines of the leg pairs
    :data:`LEG_PAIRS`: over every pair of segments, axis segment distance minus both radii."""
    o = body_model(geometry, outline)
    A, u, L = _leg_axes(geometry, T)
    S0, S1, empty = outline_segments(o, A, u, L)                         # (N, 6, S, 3)
    r = o.arrays.radius
    i, j = np.array(LEG_PAIRS).T
    d = segment_distance(S0[:, i, :, None], S1[:, i, :, None], S0[:, j, None, :], S1[:, j, None, :])
    d = d - r[:, None] - r[None, :]                                        # (N, 15, S, S)
    d = np.where(empty[:, i, :, None] | empty[:, j, None, :], np.inf, d)
    return d.min(axis=(-1, -2))


def leg_leg_distances(geometry: ModuleGeometry, T: np.ndarray, trim: float | None = None) -> np.ndarray:
    """(N, 15) axis-to-axis minimum distances (m) of the leg pairs :data:`LEG_PAIRS`."""
    S, E = leg_segments(geometry, T, trim)
    i, j = np.array(LEG_PAIRS).T
    return segment_distance(S[..., i, :], E[..., i, :], S[..., j, :], E[..., j, :])


def cross_module_leg_distances(lower: ModuleGeometry, upper: ModuleGeometry, T_lower: np.ndarray,
                               T_upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis-to-axis minimum distances (m) between every body of the lower module and every body
    of the upper module, for every pair of module poses: the two modules share the middle ring
    and move independently, so near it a lower leg and an upper leg can meet (mainly when the
    middle-ring mounts are separate parts, or a joint is offset past its neighbour's height).

    T_lower: (Nl, 4, 4) or (Nl, 6) poses of the middle ring in the pelvic ring frame (the lower
    module's pose); T_upper: (Nu, 4, 4) or (Nu, 6) poses of the upper ring in the middle ring
    frame. Bodies as in :func:`leg_segments` (each module's own trim). Everything is compared in
    the middle ring frame. Returns (d (Nl, Nu) smallest distance over the 36 leg pairs,
    pair (Nl, Nu, 2) the (lower leg, upper leg) indices where it occurs)."""
    Tl = as_matrix(T_lower)
    S_l, E_l = leg_segments(lower, Tl)                       # pelvic frame, (Nl, 6, 3)
    R, t = Tl[:, :3, :3], Tl[:, :3, 3]
    # p_M = R^T (p_P - t): the lower module's bodies in the middle ring frame
    S_l = np.einsum("nji,nkj->nki", R, S_l - t[:, None])
    E_l = np.einsum("nji,nkj->nki", R, E_l - t[:, None])
    S_u, E_u = leg_segments(upper, as_matrix(T_upper))        # middle ring frame, (Nu, 6, 3)
    d = segment_distance(S_l[:, None, :, None], E_l[:, None, :, None],
                         S_u[None, :, None, :], E_u[None, :, None, :])   # (Nl, Nu, 6, 6)
    flat = d.reshape(d.shape[0], d.shape[1], 36)
    k = flat.argmin(-1)
    return flat.min(-1), np.stack([k // 6, k % 6], axis=-1)


def leg_leg_min_clearance(geometry: ModuleGeometry, T: np.ndarray,
                          outline: ActuatorOutline | None = None) -> np.ndarray:
    """(N,) smallest outline-to-outline distance (m) over the 15 leg pairs: the minimum of
    :func:`leg_leg_clearances`, computed with bounds so only the segment pairs that can hold
    it are evaluated (each leg's hull capsule of the largest radius bounds its segments; the
    pair with the smallest bound gives the first exact value)."""
    o = body_model(geometry, outline)
    A, u, L = _leg_axes(geometry, T)
    S0, S1, empty = outline_segments(o, A, u, L)                         # (N, 6, S, 3)
    r = o.arrays.radius
    rmax = float(r.max())
    t0, t1, _ = o.stations(L)
    full = ~empty
    tlo = np.where(full, t0, np.inf).min(-1)
    thi = np.where(full, t1, -np.inf).max(-1)
    H0 = A + tlo[..., None] * u
    H1 = A + thi[..., None] * u                                          # (N, 6, 3) hulls
    i, j = np.array(LEG_PAIRS).T
    lb = segment_distance(H0[:, i], H1[:, i], H0[:, j], H1[:, j]) - 2 * rmax   # (N, 15)
    N = len(L)
    n_idx = np.arange(N)

    def exact(n, p):
        """(K,) exact clearance of pairs p (K,) at poses n (K,), over segment pairs whose
        bounds come below the pose's best-so-far ``ub``."""
        a_S0, a_S1 = S0[n, i[p]], S1[n, i[p]]                             # (K, S, 3)
        b_S0, b_S1 = S0[n, j[p]], S1[n, j[p]]
        la = segment_distance(a_S0, a_S1, H0[n, j[p]][:, None], H1[n, j[p]][:, None]) - r - rmax
        lbb = segment_distance(b_S0, b_S1, H0[n, i[p]][:, None], H1[n, i[p]][:, None]) - r - rmax
        la = np.where(full[n, i[p]], la, np.inf)
        lbb = np.where(full[n, j[p]], lbb, np.inf)
        sel = (la[:, :, None] < ub[n][:, None, None]) & (lbb[:, None, :] < ub[n][:, None, None])
        k, sa, sb = np.nonzero(sel)
        out = np.full(len(n), np.inf)
        if len(k):
            with np.errstate(invalid="ignore", divide="ignore"):
                d = segment_distance(a_S0[k, sa], a_S1[k, sa], b_S0[k, sb], b_S1[k, sb]) - r[sa] - r[sb]
            np.minimum.at(out, k, d)
        return out

    ub = np.full(N, np.inf)
    first = lb.argmin(1)
    ub = exact(n_idx, first)
    rest = (lb < ub[:, None])
    rest[n_idx, first] = False
    n2, p2 = np.nonzero(rest)
    if len(n2):
        np.minimum.at(ub, n2, exact(n2, p2))
    return ub


def trunk_points(X: np.ndarray, R: np.ndarray, p: np.ndarray, R_home: np.ndarray,
                 p_home: np.ndarray, iterations: int = 3) -> np.ndarray:
    """Where points X (N, ..., 3) of the lower ring frame lie on the trunk *at home*, when the
    module is at poses (R (N, 3, 3), p (N, 3): upper ring in the lower ring frame) and the trunk
    between the rings follows them: the rings are strapped to the patient, so a trunk section
    at height z moves by the fraction ``t = clip(z / p_home_z, 0, 1)`` of what a point fixed to
    the upper ring there would move, ``d(x) = p + R R_home^T (x - p_home) - x`` (t = 0 at the
    lower ring, 1 at the upper). A leg point X lies on the trunk's home-pose point x with
    ``x + t(x) d(x) = X``, solved by ``iterations`` fixed-point steps from x = X (the map is a
    small perturbation of the identity; measured residuals after 3 steps: 0.15 mm at 10 deg of
    axial rotation, 0.95 mm with every axis at its default amplitude at once, 0 for a shift). The static scan is then queried at x. R_home (3, 3), p_home (3,) the home
    pose. Returns (N, ..., 3)."""
    X = np.asarray(X, float)
    R = np.asarray(R, float)
    extra = X.ndim - 2
    Rq = R @ np.asarray(R_home, float).T                                # (N, 3, 3)
    # row vectors times Rq^T as a batched matmul over each pose's points: ~3x faster than the
    # broadcast einsum on a verification's 2560 poses (most of the leg-torso check's time)
    RqT = np.swapaxes(Rq, -1, -2).reshape(Rq.shape[:1] + (1,) * max(extra - 1, 0) + (3, 3))
    pp = np.asarray(p, float).reshape((len(R),) + (1,) * extra + (3,))
    p0 = np.asarray(p_home, float)
    zh = max(float(p0[2]), 1e-9)
    x = X
    for _ in range(iterations):
        y = x - p0
        d = pp + ((y[:, None, :] @ RqT)[:, 0] if extra == 0 else y @ RqT) - x
        t = np.clip(x[..., 2:3] / zh, 0.0, 1.0)
        x = X - t * d
    return x


def leg_torso_clearance(geometry: ModuleGeometry, T: np.ndarray, T_P_lower: np.ndarray,
                        surface_distance: Callable[[np.ndarray], np.ndarray],
                        n_points: int = 9, trim: float | None = None,
                        outline: ActuatorOutline | None = None) -> np.ndarray:
    """(N, 6) smallest clearance (m) between each leg's body and the torso.

    T: module poses (N, 4, 4) or (N, 6). T_P_lower: (4, 4) the module's lower ring frame in the
    patient frame. surface_distance: callable mapping (M, 3) points in the patient frame (m) to
    (M,) signed distances to the torso surface (m, > 0 outside the body). Each outline segment
    (:func:`body_model`) is sampled along its axis at points at most ``L_max / (n_points - 1)``
    apart (both ends always, a station two segments share once with the larger radius:
    ``ActuatorOutline.sample_plan``); the clearance at a point is the distance minus the radius.
    The trunk between the rings follows them (:func:`trunk_points`): the distance is taken to
    the trunk as it is at that pose, not to the scan frozen at home. (The sampled minimum can miss a sharper bump between points; the axis is straight,
    so for a smooth surface the error is second order in the spacing.)"""
    T = as_matrix(T)
    o = body_model(geometry, outline, trim)
    A, u, L = _leg_axes(geometry, T)
    t0, t1, _ = o.stations(L)                                             # (N, 6, S)
    seg, frac, rad = o.sample_plan(geometry.actuator.L_max,
                                   geometry.actuator.L_max / max(n_points - 1, 1))
    ts = t0[..., seg] + frac * (t1 - t0)[..., seg]                        # (N, 6, M)
    pts = A[..., None, :] + ts[..., None] * u[..., None, :]
    Th = np.asarray(geometry.T_home, float)
    pts = trunk_points(pts, T[:, :3, :3], T[:, :3, 3], Th[:3, :3], Th[:3, 3])
    Tp = np.asarray(T_P_lower, float)
    P = pts @ Tp[:3, :3].T + Tp[:3, 3]
    d = np.asarray(surface_distance(P.reshape(-1, 3)), float).reshape(P.shape[:-1])
    if not np.all(np.isfinite(d)):
        raise ValueError("surface_distance returned NaN or inf; check the torso surface")
    return (d - rad).min(axis=-1)


def ellipse_signed_distance(x: np.ndarray, y: np.ndarray, a: float, b: float) -> np.ndarray:
    """First-order signed distance (m, > 0 outside) of points (x, y) to the ellipse with semi-axes
    a, b: ``F / |grad F|`` with ``F = sqrt((x/a)^2 + (y/b)^2) - 1`` (exact on circles; on an
    ellipse the error is second order in distance / radius of curvature)."""
    xa, yb = x / a, y / b
    rho = np.sqrt(xa * xa + yb * yb) + 1e-12
    g = np.sqrt((xa / a) ** 2 + (yb / b) ** 2) / rho
    return (rho - 1.0) / g


def band_point_distance(P: np.ndarray, a: float, b: float, thickness: float,
                        band_width: float) -> np.ndarray:
    """Distance (m, 0 inside) from points P (..., 3) in the *ring* frame to the band solid
    (between the inner ellipse (a, b) and (a + thickness, b + thickness), ``|z| <= band_width
    / 2``), with the first-order ellipse distance radially."""
    x, y, z = P[..., 0], P[..., 1], P[..., 2]
    r_out = ellipse_signed_distance(x, y, a + thickness, b + thickness)
    r_in = ellipse_signed_distance(x, y, a, b)
    h = np.where(r_out > 0, r_out, np.where(r_in < 0, -r_in, 0.0))      # radial excess
    v = np.maximum(np.abs(z) - band_width / 2, 0.0)                       # vertical excess
    return np.sqrt(h * h + v * v)


def segment_band_distance(S: np.ndarray, E: np.ndarray, a: float, b: float, thickness: float,
                          band_width: float, reach: float, n_points: int = 7,
                          refine: int = 0) -> np.ndarray:
    """Distance (m) from segments S-E (..., 3), in the *ring* frame, to the ring's band: the solid
    between the inner ellipse (a, b) and the outer one (a + thickness, b + thickness), for
    ``|z| <= band_width / 2``. Returns (...); 0 where the segment enters the band.

    Only the part of the segment within ``reach`` of the band's height range can be closer than
    ``reach``; it is sampled at ``n_points`` points, and where the sampled minimum is below
    ``reach`` it is refined by ``refine`` golden-section steps between the best sample's
    neighbours (the kernel ``anchors.kernel`` does the same steps). Segments farther away get
    their vertical gap (a lower bound, > reach). Radial distances are the first-order ellipse
    distance (:func:`band_point_distance`)."""
    S, E = np.asarray(S, float), np.asarray(E, float)
    hw = band_width / 2
    zS, dz = S[..., 2], E[..., 2] - S[..., 2]
    flat = np.abs(dz) < 1e-12
    ddz = np.where(flat, 1.0, dz)
    s0 = np.where(flat, 0.0, (-(hw + reach) - zS) / ddz)
    s1 = np.where(flat, 1.0, ((hw + reach) - zS) / ddz)
    lo = np.clip(np.minimum(s0, s1), 0.0, 1.0)
    hi = np.clip(np.maximum(s0, s1), 0.0, 1.0)
    near = np.where(flat, np.abs(zS) <= hw + reach, hi > lo)
    gap = np.minimum(np.abs(zS), np.abs(E[..., 2])) - hw
    # only the segments that come within reach of the band's height are sampled (most legs are
    # far from most bands); the others keep their vertical gap
    k_near = np.flatnonzero(near)
    if len(k_near) < near.size:
        out = gap.ravel().copy()
        if len(k_near):
            flat_S, flat_E = S.reshape(-1, 3)[k_near], E.reshape(-1, 3)[k_near]
            out[k_near] = segment_band_distance(flat_S, flat_E, a, b, thickness, band_width, reach,
                                                n_points, refine)
        return out.reshape(near.shape)
    t = np.linspace(0.0, 1.0, n_points)
    s = lo[..., None] + (hi - lo)[..., None] * t                         # (..., n)
    D = E - S

    def f(sv):
        return band_point_distance(S + sv[..., None] * D, a, b, thickness, band_width)

    dn = band_point_distance(S[..., None, :] + s[..., None] * D[..., None, :], a, b, thickness,
                             band_width)                                  # (..., n)
    d = dn.min(axis=-1)
    if refine > 0 and n_points > 1:
        k = dn.argmin(axis=-1)
        x_lo = np.take_along_axis(s, np.maximum(k - 1, 0)[..., None], -1)[..., 0]
        x_hi = np.take_along_axis(s, np.minimum(k + 1, n_points - 1)[..., None], -1)[..., 0]
        x1 = x_hi - _GOLD * (x_hi - x_lo)
        x2 = x_lo + _GOLD * (x_hi - x_lo)
        f1, f2 = f(x1), f(x2)
        for _ in range(refine):
            left = f1 < f2                 # the minimum is in [x_lo, x2]
            x_hi = np.where(left, x2, x_hi)
            x_lo = np.where(left, x_lo, x1)
            n1 = np.where(left, x_hi - _GOLD * (x_hi - x_lo), x2)
            n2 = np.where(left, x1, x_lo + _GOLD * (x_hi - x_lo))
            fn = f(np.where(left, n1, n2))
            f1, f2 = np.where(left, fn, f2), np.where(left, f1, fn)
            x1, x2 = n1, n2
        d = np.where(d < reach, np.minimum(d, np.minimum(f1, f2)), d)
    return np.where(near, d, gap)


def leg_band_clearance(geometry: ModuleGeometry, T: np.ndarray, T_P_lower: np.ndarray, rings,
                       n_points: int = 13, trim: float | None = None,
                       outline: ActuatorOutline | None = None,
                       held_rings: tuple[str | None, str | None] | None = None) -> np.ndarray:
    """(N, 6) smallest clearance (m) between each leg's body (:func:`body_model`) and the bands of
    ``rings`` (an iterable of ``model.Ring``, patient frame). T: module poses (N, 4, 4) or (N, 6);
    T_P_lower: (4, 4) the module's lower ring frame in the patient frame. Each segment's capsule
    is checked against each band (its crossing sampled at most ``L_max / (n_points - 1)`` apart,
    then :data:`GOLDEN_STEPS` refinement steps) except the joint segments a mount holds against the ring carrying that
    mount: held_rings = (level of the ring holding the base joints, of the platform joints),
    default from the module's name (``lower``: pelvic, mid; ``upper``: mid, upper)."""
    o = body_model(geometry, outline, trim)
    A, u, L = _leg_axes(geometry, T)
    S0, S1, empty = outline_segments(o, A, u, L)                          # (N, 6, S, 3)
    Tp = np.asarray(T_P_lower, float)
    S_P = S0 @ Tp[:3, :3].T + Tp[:3, 3]
    E_P = S1 @ Tp[:3, :3].T + Tp[:3, 3]
    held_at = held_rings if held_rings is not None else _HELD_RINGS.get(geometry.name, (None, None))
    ar = o.arrays
    n_seg = o.points_per_segment(geometry.actuator.L_max, geometry.actuator.L_max / max(n_points - 1, 1))
    out = np.full(L.shape, np.inf)
    for ring in rings:
        R, p = np.asarray(ring.R_PR), np.asarray(ring.p_PR)
        skip = np.zeros(len(ar.radius), bool)
        if ring.level == held_at[0]:
            skip |= ar.held == HELD_BASE
        if ring.level == held_at[1]:
            skip |= ar.held == HELD_PLATFORM
        for s_, r in enumerate(ar.radius):
            if skip[s_]:
                continue
            d = segment_band_distance((S_P[..., s_, :] - p) @ R, (E_P[..., s_, :] - p) @ R, ring.a,
                                      ring.b, ring.thickness, ring.band_width, reach=r + 0.02,
                                      n_points=int(n_seg[s_]), refine=GOLDEN_STEPS)
            out = np.minimum(out, np.where(empty[..., s_], np.inf, d - r))
    return out


def _home_axes(geometry: ModuleGeometry) -> tuple[np.ndarray, np.ndarray]:
    s = leg_state(geometry.p_base, geometry.p_platform, geometry.T_home)
    ab = s.u if geometry.axis_base is None else np.asarray(geometry.axis_base)
    # platform axis in the upper ring frame: the home leg direction rotated into it
    ap = (s.u @ np.asarray(geometry.T_home)[:3, :3]) if geometry.axis_platform is None \
        else np.asarray(geometry.axis_platform)
    return ab, ap


def joint_bend_angles(geometry: ModuleGeometry, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Universal-joint bend angles (rad) at the base and platform ends, each (N, 6): the angle
    between the leg direction and the joint axis (base axis in the lower ring frame, platform axis
    rotated with the upper ring). Zero at home for the default axes."""
    T = as_matrix(T)
    s = leg_state(geometry.p_base, geometry.p_platform, T)
    ab, ap = _home_axes(geometry)
    cb = np.einsum("...ik,ik->...i", s.u, ab)
    ap_low = np.einsum("...jk,ik->...ij", T[..., :3, :3], ap)          # R a_p
    cp = np.einsum("...ik,...ik->...i", s.u, ap_low)
    # atan2 form keeps precision near 0
    sb = np.linalg.norm(np.cross(s.u, ab), axis=-1)
    sp = np.linalg.norm(np.cross(s.u, ap_low), axis=-1)
    return np.arctan2(sb, cb), np.arctan2(sp, cp)


@dataclass(frozen=True)
class InterferenceReport:
    """Interference over N poses. Distances in m, angles in rad.

    leg_leg: (N, 15) axis distances of :data:`LEG_PAIRS` (trimmed legs); leg_leg_clearance:
    (N, 15) body-to-body distances of the same pairs (:func:`leg_leg_clearances`, the outline
    unless ``trim`` is given); leg_leg_margin: (N,) the smallest of them (< 0 = bodies collide). bend_base, bend_platform: (N, 6); bend_margin: (N,)
    ``bend_limit - max bend``. torso: (N, 6) leg-torso clearance or None; torso_margin: (N,) min
    torso clearance minus the requested margin, or None. Summaries: min_* over the poses.
    """

    leg_leg: np.ndarray
    leg_leg_margin: np.ndarray
    bend_base: np.ndarray
    bend_platform: np.ndarray
    bend_margin: np.ndarray
    torso: np.ndarray | None
    torso_margin: np.ndarray | None
    min_leg_leg_margin: float
    min_bend_margin: float
    min_torso_margin: float
    leg_leg_clearance: np.ndarray | None = None


def check_interference(geometry: ModuleGeometry, T: np.ndarray, *, trim: float | None = None,
                       T_P_lower: np.ndarray | None = None,
                       surface_distance: Callable[[np.ndarray], np.ndarray] | None = None,
                       torso_margin: float = TORSO_MARGIN) -> InterferenceReport:
    """All interference checks for poses (N, 4, 4) / (N, 6); the torso check runs when
    ``surface_distance`` (and ``T_P_lower``) are given."""
    T = as_matrix(T)
    if T.ndim == 2:
        T = T[None]
    if not np.all(np.isfinite(T)):
        raise ValueError("poses contain NaN or inf")
    ll = leg_leg_distances(geometry, T, trim)
    llc = leg_leg_clearances(geometry, T, body_model(geometry, None, trim))
    llm = llc.min(axis=-1)
    bb, bp = joint_bend_angles(geometry, T)
    bm = geometry.bend_limit - np.maximum(bb.max(-1), bp.max(-1))
    tor = tm = None
    if surface_distance is not None:
        if T_P_lower is None:
            raise ValueError("the torso check needs T_P_lower, the module's lower ring pose in the patient frame")
        tor = leg_torso_clearance(geometry, T, T_P_lower, surface_distance, trim=trim)
        tm = tor.min(-1) - torso_margin
    return InterferenceReport(ll, llm, bb, bp, bm, tor, tm, float(llm.min()), float(bm.min()),
                              float(tm.min()) if tm is not None else float("inf"), llc)
