"""The optimiser's fast path: every constraint and objective term for a whole population of
candidate layouts at once, as (P candidates, N poses, 6 legs) arrays.

For one module, poses are ``q = c + t * u_r`` on rays ``u_r`` from the task-space centre ``c`` to
its boundary (``kinematics.taskspace.sample_task_space`` with no interior points) at a few scales
``t`` in (0, 1], plus the centre. The largest feasible scale of a candidate is where the smallest
normalised constraint margin along each ray first crosses zero (linear interpolation between
grid scales), minimised over rays; verification on the engine's dense sample set fixes the
approximation afterwards (``anchors.verify``).

Same formulas as ``kinematics.stewart`` (Ray et al. 2023, eq. 1-6 and 12; the statics ``w = J_inv^T tau``)
written for a leading population axis; ``tests/anchors`` check the two agree. The leg body is the
actuator's outline (``actuator_body.outline_for``), segment capsules as in
``kinematics.interference``.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..actuator_body import HELD_BASE, HELD_NONE, HELD_PLATFORM, outline_for
from ..kinematics.interference import (GOLDEN_STEPS, outline_segments, segment_band_distance,
                                      segment_distance, trunk_points)
from ..kinematics.pose import pose_to_matrix
from ..kinematics.taskspace import displaced_pose, sample_task_space
from ..model import ActuatorSpec, RingSet, TaskSpace
from .requirements import MODULE_RINGS, Requirements, bands_near

#: Constraint names, in the order of the last axis of ``FastResult.margins``.
CONSTRAINTS = ("stroke", "bend", "leg_leg", "torso", "force", "band", "conditioning")
#: Normalisers turning each margin into a dimensionless number (m, rad, fraction of force limit).
_LENGTH_NORM = 0.02


_PAIRS = np.array([(i, j) for i in range(6) for j in range(i + 1, 6)])


def clip_margins(raw: np.ndarray, floor: float) -> np.ndarray:
    """Clip margins (..., 7) (SI, columns :data:`CONSTRAINTS`) in place as the kernel does
    (:class:`ModuleProblem`): leg-leg and torso at ``max(stroke, floor)``, band at
    ``max(min(stroke, leg-leg, torso), floor)``. Returns ``raw``."""
    cap = np.maximum(raw[..., 0], floor)
    raw[..., 2] = np.minimum(raw[..., 2], cap)
    raw[..., 3] = np.minimum(raw[..., 3], cap)
    raw[..., 5] = np.minimum(raw[..., 5], np.maximum(np.minimum(raw[..., 0], np.minimum(
        raw[..., 2], raw[..., 3])), floor))
    return raw


def _kernel():
    """The compiled kernel module, imported on first use: importing numba costs ~0.3 s, which
    modules that only need this one's constants (``verify``, the viewer) should not pay."""
    from . import kernel
    return kernel


def _writable(x) -> np.ndarray:
    """x as a C-contiguous, writeable float64 array (a copy only when it is not one already).
    numba compiles one signature per read-only flag of each array argument (~14 s each): the
    kernel's float inputs are always passed writeable so that a fresh checkout compiles it once."""
    x = np.ascontiguousarray(x, float)
    return x if x.flags.writeable else x.copy()


def _kernel_torso(trunk) -> tuple | None:
    """The trunk model as ``anchors.kernel.evaluate_module``'s torso arguments (kind, grid,
    origin, upper corner, spacing, zs, cx, cy, aa, bb), or None for a model it does not know
    (any other callable: the numpy path runs)."""
    from ..scans.distance import TrunkDistanceField
    from .requirements import RingSurrogate

    kernel = _kernel()

    none3 = np.zeros(3)
    no_grid = np.zeros((2, 2, 2), np.float32)
    no_grid.setflags(write=False)       # the field's grid is read-only: one compiled signature
    if isinstance(trunk, TrunkDistanceField):
        grid = np.ascontiguousarray(trunk.values, np.float32).view()
        grid.setflags(write=False)      # read-only like ``no_grid`` whatever the field holds
        return (kernel.TORSO_GRID, grid,
                _writable(trunk.origin), _writable(trunk.upper), float(trunk.spacing),
                none3, none3, none3, none3, none3)
    if isinstance(trunk, RingSurrogate):
        return (kernel.TORSO_RINGS, no_grid, none3, none3, 1.0,
                *(np.ascontiguousarray(v, float) for v in (trunk.zs, trunk.cx, trunk.cy, trunk.aa, trunk.bb)))
    return None


@dataclass
class FastResult:
    """margins (P, N, 7): normalised margin of each constraint (min over legs) per pose, >= 0 ok;
    inv_kappa (P, N): 1/kappa(J_h); force_cap (P, N): weakest-direction pure-force capacity (N);
    tau_max (P, N): largest |leg force| for the load (N); raw (P, N, 7) margins in SI units
    (m, rad, m, m, N, m, 1/kappa), in the order of :data:`CONSTRAINTS`."""

    margins: np.ndarray
    inv_kappa: np.ndarray
    force_cap: np.ndarray
    tau_max: np.ndarray
    raw: np.ndarray
    jac: tuple | None = None  # (J (P, N, 6, 6), det_ok (P, N), L_c (P,)) for 1/kappa on demand


class ModuleProblem:
    """Precomputed poses, load and limits of one module; :meth:`evaluate` is the hot path.

    n_dirs: random boundary directions added to the axis extremes and pairwise diagonals;
    t_grid: scales (0, 1] sampled on each ray; leg_points: the torso check samples each outline
    segment at most ``L_max / (leg_points - 1)`` apart; band_points: the leg-band check samples
    each segment's crossing of a band at most ``L_max / (band_points - 1)`` apart, then refines
    (``kinematics.interference.GOLDEN_STEPS``);
    search_margin: extra margin at task scale 1 (m; proportional to ``task.scale`` below 1; the
    same fraction 1 mm -> 1 deg of bend, 2 % of force) the
    normalised ``margins`` demand beyond the requirements (``raw`` excludes it).

    Clipped columns: the leg-leg and torso columns of ``raw`` are ``min(clearance, max(stroke
    column, exact_floor))`` and the band column ``min(clearance, max(min(stroke, leg-leg, torso
    columns), exact_floor))``, with ``exact_floor = search_margin`` (set it to inf for exact
    columns). Those columns share the
    stroke column's normalisation, so the smallest normalised margin of every pose (what
    :meth:`scale` reads) and every margin below the search margin (what the feasibility phase's
    violation sums) are unchanged, while the kernel skips the outline pairs and band crossings
    that cannot come below the clip -- most of them (trunk points by the trunk models' rate
    bound ``kernel.LIPSCHITZ``).
    """

    def __init__(self, rings: RingSet, module: str, actuator: ActuatorSpec, task: TaskSpace,
                 wrench: np.ndarray, req: Requirements, trunk, stiffness: np.ndarray | None = None,
                 n_dirs: int = 16, t_grid: tuple[float, ...] = (1.0,), leg_points: int = 7,
                 band_points: int = 7,
                 seed: int = 0, search_margin: float = 0.002, extra_rays: np.ndarray | None = None):
        self.module, self.act, self.req, self.trunk = module, actuator, req, trunk
        # what the rays can miss between samples grows with the size of the task space, so the
        # margin the search keeps is scaled with the requested task scale (2 mm at scale 1)
        self.search_margin = float(search_margin) * min(1.0, max(float(task.scale), 0.0)) \
            if task.kind != "poses" else float(search_margin)
        self.exact_floor = self.search_margin
        self.T_home = rings.T_lower_upper(module)
        lo = rings[MODULE_RINGS[module][0]]
        self.R_lo, self.p_lo = lo.R_PR, lo.p_PR
        c = np.asarray(task.centre, float)
        pts = sample_task_space(task, n_boundary=n_dirs, n_interior=0, seed=seed) - c
        if task.kind != "poses":
            pts = pts[np.linalg.norm(pts, axis=1) > 0]          # drop the centre
        if extra_rays is not None and len(extra_rays):          # e.g. poses verification flagged
            pts = np.concatenate([pts, np.asarray(extra_rays, float)])
        self.rays = pts                                        # (nr, 6)
        self.centre = c
        self.t_grid = np.asarray(t_grid, float)
        q = np.concatenate([c[None]] + [c + t * pts for t in self.t_grid])
        self.q = q                                             # (N, 6)
        self.t_of_pose = np.concatenate([[0.0]] + [np.full(len(pts), t) for t in self.t_grid])
        T = displaced_pose(self.T_home, q)
        self.R, self.p = T[:, :3, :3], T[:, :3, 3]
        self.Rq = pose_to_matrix(q)[:, :3, :3]                 # displacement rotation
        self.wrench = np.asarray(wrench, float)
        self.Kq = None if stiffness is None else q @ np.asarray(stiffness).T   # (N, 6)
        self.F_allow = actuator.max_force / 1.0                # divided by the safety factor below
        self.trim = actuator.joint_extra / 2          # the cross-module check's cylinder
        self.outline = outline_for(actuator)
        self.torso_plan = self.outline.sample_plan(actuator.L_max,
                                                   actuator.L_max / max(leg_points - 1, 1))
        self.band_points = band_points
        self.seg_band_points = self.outline.points_per_segment(
            actuator.L_max, actuator.L_max / max(band_points - 1, 1))
        # ring bands the legs could touch, as (R_lo_ring: lower ring frame -> ring frame,
        # p: lower-ring-frame position of the ring origin, ring, held code of the joint
        # segments that skip it: its own mounts hold them)
        self.bands = []
        lo_lvl, up_lvl = MODULE_RINGS[module]
        for r in bands_near(rings, module, req.limits_for((module,))):
            R = self.R_lo.T @ r.R_PR                         # ring axes in the lower ring frame
            skip = HELD_BASE if r.level == lo_lvl else HELD_PLATFORM if r.level == up_lvl else HELD_NONE
            self.bands.append((R, self.R_lo.T @ (r.p_PR - self.p_lo), r, skip))
        # the compiled kernel's torso arguments, or None: the numpy path runs
        self._kernel_args = _kernel_torso(trunk)
        # the kernel wants C-contiguous float64 arrays
        cont = np.ascontiguousarray
        self._R, self._p, self._Rq = cont(self.R, float), cont(self.p, float), cont(self.Rq, float)
        self._R_home, self._p_home = cont(self.T_home[:3, :3], float), cont(self.T_home[:3, 3], float)
        self._R_lo, self._p_lo = cont(self.R_lo, float), cont(self.p_lo, float)
        self._Kq = cont(self.Kq, float) if self.Kq is not None else np.zeros((1, 6))
        nb = len(self.bands)
        self._band_args = (
            cont(np.array([b[0] for b in self.bands], float).reshape(nb, 3, 3)),
            cont(np.array([b[1] for b in self.bands], float).reshape(nb, 3)),
            cont(np.array([(b[2].a, b[2].b, b[2].thickness, b[2].band_width / 2)
                           for b in self.bands], float).reshape(nb, 4)),
            np.array([b[3] for b in self.bands], np.int64))

    @property
    def path(self) -> str:
        """Which implementation :meth:`evaluate` runs: "kernel" (compiled, ``anchors.kernel``) or
        "numpy" (a trunk model the kernel does not know)."""
        return "numpy" if self._kernel_args is None else "kernel"

    def with_safety(self, safety_factor: float) -> "ModuleProblem":
        self.F_allow = self.act.max_force / safety_factor
        return self

    # ------------------------------------------------------------------------------------------
    def evaluate(self, A: np.ndarray, B: np.ndarray, kappa_poses: np.ndarray | None = None) -> FastResult:
        """A (P, 6, 3) base joints (lower ring frame), B (P, 6, 3) platform joints (upper ring
        frame), metres -> :class:`FastResult` over this problem's N poses. kappa_poses: optional
        (N,) bool mask of the poses whose 1/kappa is wanted (the others get NaN): the
        eigen-decomposition is the costliest step and the objective needs it only inside the
        feasible scale."""
        req = self.req
        raw_fn = self._raw_numpy if self._kernel_args is None else self._raw_kernel
        raw, J, det_ok, tau_max, fcap = raw_fn(A, B)
        # conditioning of the homogenised Jacobian, L_c = platform anchor radius (the engine's
        # kinematics.fk.characteristic_length: mean |b_i|)
        Lc = np.linalg.norm(B, axis=-1).mean(axis=1)                           # (P,)
        floor = req.min_inv_kappa
        ik = self._inv_kappa(J, det_ok, Lc, None if floor is not None else kappa_poses)
        raw[..., 6] = ik - floor if floor is not None else np.inf
        # the search aims a little inside the feasible set (search_margin), because the rays
        # and the few scales sampled here can miss extremes the dense verification finds
        sm = self.search_margin
        margins = np.empty_like(raw)
        margins[..., 0] = (raw[..., 0] - sm) / _LENGTH_NORM
        margins[..., 1] = (raw[..., 1] - np.deg2rad(1.0) * sm / 0.001) / req.bend_limit
        margins[..., 2] = (raw[..., 2] - sm) / _LENGTH_NORM
        margins[..., 3] = (raw[..., 3] - sm) / _LENGTH_NORM
        margins[..., 4] = np.maximum((raw[..., 4] - 0.02 * self.F_allow * sm / 0.001) / self.F_allow, -10.0)
        margins[..., 5] = (raw[..., 5] - sm) / _LENGTH_NORM
        margins[..., 6] = raw[..., 6] / 0.1       # 1/kappa is exact at a pose: no search margin
        return FastResult(margins, ik, fcap, tau_max, raw, (J, det_ok, Lc))

    def _raw_numpy(self, A: np.ndarray, B: np.ndarray):
        """The numpy reference of the kernel: (raw (P, N, 7) with the conditioning column unset,
        J (P, N, 6, 6), det_ok (P, N), tau_max (P, N) N, force capacity (P, N) N)."""
        act, req = self.act, self.req
        P, N = A.shape[0], self.q.shape[0]
        Rb = np.einsum("nij,pkj->pnki", self.R, B)                        # (P, N, 6, 3)
        l = self.p[None, :, None, :] + Rb - A[:, None]
        L = np.sqrt(np.einsum("...k,...k->...", l, l))
        u = l / L[..., None]
        raw = np.empty((P, N, 7))
        # stroke (m)
        raw[..., 0] = np.minimum(L - act.L_min, act.L_max - L).min(-1) - req.stroke_margin
        # U-joint bend (rad): joint axes = leg directions at the home pose (ModuleGeometry default)
        lh = self.T_home[:3, 3] + B @ self.T_home[:3, :3].T - A                 # (P, 6, 3)
        uh = lh / np.linalg.norm(lh, axis=-1, keepdims=True)
        cb = np.einsum("pnkj,pkj->pnk", u, uh)
        up = np.einsum("nij,pkj->pnki", self.Rq, uh)                            # platform axes
        cp = np.einsum("pnkj,pnkj->pnk", u, up)
        cmin = np.minimum(cb, cp).min(-1)
        raw[..., 1] = req.bend_limit - np.arccos(np.clip(cmin, -1.0, 1.0))
        # the actuator outline's segments along every leg (stations follow the leg length)
        ol = self.outline.arrays
        A_n = np.broadcast_to(A[:, None], u.shape)
        S0, S1, empty = outline_segments(self.outline, A_n, u, L)              # (P, N, 6, S, 3)
        r = ol.radius
        # leg-leg (m): segment capsule to segment capsule, over the 15 pairs
        i, j = _PAIRS[:, 0], _PAIRS[:, 1]
        with np.errstate(invalid="ignore", divide="ignore"):     # empty segments: masked below
            d = segment_distance(S0[:, :, i, :, None], S1[:, :, i, :, None],
                                 S0[:, :, j, None, :], S1[:, :, j, None, :]) - r[:, None] - r[None, :]
        d = np.where(empty[:, :, i, :, None] | empty[:, :, j, None, :], np.inf, d)
        raw[..., 2] = d.min(axis=(-1, -2, -3)) - req.leg_margin
        # leg-torso (m): points along every segment's axis to the trunk, minus its radius
        t0, t1, _ = self.outline.stations(L)                                   # (P, N, 6, S)
        seg, frac, rad = self.torso_plan
        ts = t0[..., seg] + frac * (t1 - t0)[..., seg]                         # (P, N, 6, M)
        pts = A[:, None, :, None] + ts[..., None] * u[..., None, :]
        # the trunk follows the rings (kinematics.interference.trunk_points): poses first
        pts = np.moveaxis(trunk_points(np.moveaxis(pts, 1, 0), self.R, self.p,
                                       self.T_home[:3, :3], self.T_home[:3, 3]), 0, 1)
        tor = (self.trunk(pts @ self.R_lo.T + self.p_lo) - rad).min(axis=(-1, -2))
        raw[..., 3] = tor - req.torso_margin
        # leg-band (m): every segment capsule to every band in reach (kinematics.interference),
        # the joint segments a mount holds skipping the ring carrying that mount
        band = np.full((P, N), np.inf)
        for R, p, rg, skip in (self.bands if req.band_margin is not None else ()):
            for s_, rs in enumerate(r):
                if skip != HELD_NONE and ol.held[s_] == skip:
                    continue
                db = segment_band_distance((S0[..., s_, :] - p) @ R, (S1[..., s_, :] - p) @ R, rg.a,
                                           rg.b, rg.thickness, rg.band_width, reach=rs + 0.02,
                                           n_points=int(self.seg_band_points[s_]),
                                           refine=GOLDEN_STEPS) - rs
                band = np.minimum(band, np.where(empty[..., s_], np.inf, db).min(-1))
        raw[..., 5] = band - req.band_margin if req.band_margin is not None else np.inf
        clip_margins(raw, self.exact_floor)             # as the kernel (class docstring)
        # force for the corrective load (N) and force capacity
        J = np.concatenate([u, np.cross(Rb, u)], axis=-1)                       # (P, N, 6, 6)
        JT = np.swapaxes(J, -1, -2)
        try:
            Minv = np.linalg.inv(JT)
        except np.linalg.LinAlgError:  # an exactly singular pose somewhere in the batch
            Minv = np.linalg.pinv(JT)
            sv = np.linalg.svd(JT, compute_uv=False)
            Minv[sv[..., -1] <= 1e-15 * sv[..., 0]] = np.inf    # singular: no statics there
        det_ok = np.isfinite(Minv).all(axis=(-1, -2)) & (np.abs(Minv).max(axis=(-1, -2)) < 1e9)
        Minv = np.where(det_ok[..., None, None], Minv, 0.0)
        tau = np.abs(Minv @ self.wrench)
        if self.Kq is not None:
            tau = tau + np.abs(np.einsum("pnij,nj->pni", Minv, self.Kq))
        tau_max = np.where(det_ok, tau.max(-1), np.inf)
        raw[..., 4] = self.F_allow - tau_max
        rowF = np.sqrt(np.einsum("...ij,...ij->...i", Minv[..., :3], Minv[..., :3])).max(-1)
        fcap = np.where(det_ok & (rowF > 0), act.max_force / np.where(rowF > 0, rowF, 1.0), 0.0)
        return raw, J, det_ok, tau_max, fcap

    def _raw_kernel(self, A: np.ndarray, B: np.ndarray):
        """:meth:`_raw_numpy` by the compiled kernel (``anchors.kernel.evaluate_module``)."""
        act, req = self.act, self.req
        A, B = _writable(A), _writable(B)
        P, N = A.shape[0], self.q.shape[0]
        raw = np.empty((P, N, 7))
        tau_max = np.empty((P, N))
        fcap = np.empty((P, N))
        J = np.empty((P, N, 6, 6))
        det_ok = np.empty((P, N), bool)
        ol = self.outline.arrays
        _kernel().evaluate_module(
            A, B, self._R, self._p, self._Rq, self._R_home, self._p_home, self._R_lo, self._p_lo,
            _PAIRS, act.L_min, act.L_max, ol.anchor, ol.offset, ol.radius, *self.torso_plan,
            req.stroke_margin, req.bend_limit, req.leg_margin, req.torso_margin, act.max_force,
            self.F_allow, self.wrench, self._Kq, self.Kq is not None, *self._kernel_args,
            req.band_margin is not None, *self._band_args, ol.held, self.seg_band_points,
            GOLDEN_STEPS, req.band_margin if req.band_margin is not None else 0.0,
            self.exact_floor, raw, tau_max, fcap, J, det_ok)
        return raw, J, det_ok, tau_max, fcap

    @staticmethod
    def _inv_kappa(J, det_ok, Lc, mask) -> np.ndarray:
        """(P, N) 1/kappa(J_h) at the poses of ``mask`` (all if None), NaN elsewhere."""
        P, N = J.shape[:2]
        sel = slice(None) if mask is None else np.flatnonzero(mask)
        Jh = J[:, sel].copy()
        Jh[..., 3:] /= Lc[:, None, None, None]
        ev = np.linalg.eigvalsh(np.swapaxes(Jh, -1, -2) @ Jh)                  # sigma^2, ascending
        ik = np.where(det_ok[:, sel], np.sqrt(np.maximum(ev[..., 0], 0.0) / ev[..., -1]), 0.0)
        if mask is None:
            return ik
        out = np.full((P, N), np.nan)
        out[:, sel] = ik
        return out

    def inv_kappa(self, r: "FastResult", mask: np.ndarray) -> np.ndarray:
        """1/kappa at the poses of ``mask`` for the candidates of result ``r`` (from the
        Jacobians it kept), NaN elsewhere."""
        J, det_ok, Lc = r.jac
        return self._inv_kappa(J, det_ok, Lc, mask)

    # ------------------------------------------------------------------------------------------
    def scale(self, margins: np.ndarray) -> np.ndarray:
        """(P, N, C) margins -> (P,) largest feasible task scale in [0, 1], or the (negative)
        smallest normalised margin at the centre pose when the centre itself is infeasible."""
        h = margins.min(-1)                                                     # (P, N)
        P, nr = h.shape[0], len(self.rays)
        g = np.concatenate([np.repeat(h[:, :1], nr, axis=1)[:, None],
                            h[:, 1:].reshape(P, len(self.t_grid), nr)], axis=1)  # (P, nt+1, nr)
        tg = np.concatenate([[0.0], self.t_grid])
        S = np.ones((P, nr))
        done = np.zeros((P, nr), bool)
        for k in range(1, len(tg)):
            hit = (~done) & (g[:, k] < 0)
            frac = g[:, k - 1] / np.maximum(g[:, k - 1] - g[:, k], 1e-300)
            S = np.where(hit, tg[k - 1] + (tg[k] - tg[k - 1]) * frac, S)
            done |= hit
        S = S.min(axis=1)
        return np.where(h[:, 0] < 0, h[:, 0], S)


class CrossProblem:
    """Leg-leg clearance between the lower and the upper module in the search (they share the
    middle ring and move independently; the engine's check is
    ``kinematics.interference.cross_module_leg_distances``, run on the final design by
    ``optimise.cross_module_check``). Here, per candidate: every pair of a lower and an upper pose
    among each module's task centre and its first ``n_rays`` rays (the axis extremes) at the
    candidate's own scale of that module, all 36 leg pairs, in the middle ring frame.

    probs: the two :class:`ModuleProblem` s. :meth:`scale_factor` turns the margins into the
    factor on both modules' scales the search may claim (the module scale's linear-interpolation
    rule, between the centre pair and the pairs at the reached scales)."""

    def __init__(self, probs: dict, n_rays: int = 12):
        lo, up = probs["lower"], probs["upper"]
        self.probs = probs
        self.rays = {m: np.concatenate([np.zeros((1, 6)), p.rays[:n_rays]]) for m, p in probs.items()}
        self.need = 0.5 * (lo.act.body_diameter + up.act.body_diameter) + lo.req.leg_margin
        self.search_margin = max(lo.search_margin, up.search_margin)

    def margins(self, A_l, B_l, A_u, B_u, S_l, S_u) -> np.ndarray:
        """(P,) smallest axis distance - both body radii - leg margin (m), over the pose pairs
        at scales S_l, S_u (P,) (clipped to [0, 1]); A_*/B_* (P, 6, 3) as in
        :meth:`ModuleProblem.evaluate`."""
        lo, up = self.probs["lower"], self.probs["upper"]
        q_l = lo.centre + np.clip(S_l, 0, 1)[:, None, None] * self.rays["lower"][None]   # (P, K, 6)
        q_u = up.centre + np.clip(S_u, 0, 1)[:, None, None] * self.rays["upper"][None]
        T_l = displaced_pose(lo.T_home, q_l)                    # middle ring in the pelvic frame
        T_u = displaced_pose(up.T_home, q_u)                    # upper ring in the middle frame
        R, p = T_l[..., :3, :3], T_l[..., :3, 3]
        # lower legs in the middle ring frame: base joints R^T (A - p), platform joints B
        A_M = np.einsum("pkji,pknj->pkni", R, A_l[:, None] - p[:, :, None])           # (P, K, 6, 3)
        l_lo = B_l[:, None] - A_M
        u_lo = l_lo / np.linalg.norm(l_lo, axis=-1, keepdims=True)
        S1, E1 = A_M + lo.trim * u_lo, B_l[:, None] - lo.trim * u_lo
        tip = np.einsum("pkij,pnj->pkni", T_u[..., :3, :3], B_u) + T_u[:, :, None, :3, 3]
        l_up = tip - A_u[:, None]
        u_up = l_up / np.linalg.norm(l_up, axis=-1, keepdims=True)
        S2, E2 = A_u[:, None] + up.trim * u_up, tip - up.trim * u_up
        d = np.empty(len(S1))
        _kernel().cross_min_distance(*(np.ascontiguousarray(x) for x in (S1, E1, S2, E2)), d)
        return d - self.need

    def scale_factor(self, A_l, B_l, A_u, B_u, S_l, S_u) -> np.ndarray:
        """(P,) factor in [0, 1] on both scales so the pose pairs keep the margin plus the
        search margin, or the (negative) normalised margin when even the centre pair fails."""
        m1 = self.margins(A_l, B_l, A_u, B_u, S_l, S_u) - self.search_margin
        out = np.ones(len(m1))
        bad = m1 < 0
        if bad.any():
            z = np.zeros(int(bad.sum()))
            m0 = self.margins(A_l[bad], B_l[bad], A_u[bad], B_u[bad], z, z) - self.search_margin
            out[bad] = np.where(m0 < 0, m0 / _LENGTH_NORM, m0 / np.maximum(m0 - m1[bad], 1e-300))
        return out


def objective_terms(prob: ModuleProblem, A: np.ndarray, B: np.ndarray) -> dict:
    """(P,) scale, worst 1/kappa, mean 1/kappa and worst force capacity over poses with t <= scale."""
    # the margins do not depend on 1/kappa, so the scale is known before it; 1/kappa is needed
    # only at poses inside the largest scale of the batch (often the centre alone). The scale is
    # computed first, then 1/kappa from the Jacobians the evaluation kept.
    r = prob.evaluate(A, B, kappa_poses=np.zeros(len(prob.t_of_pose), bool))
    S = prob.scale(r.margins)
    need = prob.t_of_pose <= max(float(np.maximum(S, 0.0).max()), 0.0) + 1e-12
    if prob.req.min_inv_kappa is None:     # with a floor, evaluate() computed it everywhere
        r.inv_kappa = prob.inv_kappa(r, need)
    inside = prob.t_of_pose[None, :] <= np.maximum(S, 0.0)[:, None] + 1e-12
    ik = np.where(inside, r.inv_kappa, np.inf).min(1)
    gci = np.where(inside, r.inv_kappa, 0.0).sum(1) / inside.sum(1)
    fc = np.where(inside, r.force_cap, np.inf).min(1)
    # how far the task centre is from feasible: squared normalised violations summed over the
    # constraints (smooth where the scale's min-of-margins has kinks; the feasibility phase)
    viol = (np.minimum(r.margins[:, 0, :], 0.0) ** 2).sum(-1)
    return {"scale": S, "worst_inv_kappa": ik, "gci": gci, "force_cap": fc, "violation": viol}


_POOLS: dict[int, ThreadPoolExecutor] = {}


def evaluate_chunked(fn, n: int, chunk: int, threads: int = 1) -> list:
    """Run ``fn(slice)`` over slices of range(n) of at most ``chunk`` items, optionally on threads
    (numpy releases the GIL in its kernels). The slices are balanced so every thread gets the
    same number (a 60-candidate compass step on 2 threads is 2 slices of 30, not 24 + 24 + 12)
    and the pool is kept between calls. Results in slice order."""
    if threads > 1 and n > 1:
        n_sl = threads * int(np.ceil(n / (threads * chunk)))
        size = int(np.ceil(n / n_sl))
    else:
        size = chunk
    sl = [slice(i, min(i + size, n)) for i in range(0, n, size)]
    if threads > 1 and len(sl) > 1:
        pool = _POOLS.get(threads)
        if pool is None:
            pool = _POOLS[threads] = ThreadPoolExecutor(threads, thread_name_prefix="anchors")
        return list(pool.map(fn, sl))
    return [fn(s) for s in sl]
