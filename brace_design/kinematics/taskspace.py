"""Sampling a module's required task space (``model.TaskSpace``).

A task-space displacement ``q = [x, y, z, rx, ry, rz]`` (m, rad) moves the upper ring from its home
pose ``T_home = (R0, p0)``: translation added in the lower ring frame, rotation applied about the
upper ring's origin with its axes taken in the lower frame::

    p = p0 + q[:3],   R = Rz(rz) Ry(ry) Rx(rx) @ R0

Samplers return (N, 6) displacement arrays; leg-length extremes can lie between samples, so the
optimiser uses a modest set and verification uses :func:`dense_samples`.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.stats import qmc

from ..model import TaskSpace
from .pose import pose_to_matrix


def displaced_pose(T_home: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(4, 4) home pose and (..., 6) displacements -> (..., 4, 4) poses (see module doc)."""
    D = pose_to_matrix(q)
    T = np.empty(D.shape)
    T[...] = np.eye(4)
    T[..., :3, :3] = D[..., :3, :3] @ np.asarray(T_home)[:3, :3]
    T[..., :3, 3] = np.asarray(T_home)[:3, 3] + D[..., :3, 3]
    return T


def _unit_directions(n_dims: int, n_random: int, rng: np.random.Generator) -> np.ndarray:
    """Axis directions (+-e_i), pairwise diagonals, and random unit directions in n_dims."""
    dirs = [np.eye(n_dims), -np.eye(n_dims)]
    for i, j in itertools.combinations(range(n_dims), 2):
        for si, sj in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            d = np.zeros(n_dims)
            d[i], d[j] = si, sj
            dirs.append(d[None] / np.sqrt(2.0))
    if n_random:
        g = rng.standard_normal((n_random, n_dims))
        dirs.append(g / np.linalg.norm(g, axis=1, keepdims=True))
    return np.concatenate(dirs, axis=0)


def sample_task_space(task: TaskSpace, n_boundary: int = 128, n_interior: int = 64,
                      seed: int = 0) -> np.ndarray:
    """(N, 6) displacements covering ``task``: centre, axis extremes, pairwise diagonals and
    random points on the boundary, plus a scrambled-Sobol interior. Deterministic for a seed.

    DOFs with a zero semi-axis are held at the centre. For ``kind="poses"`` the listed poses are
    returned (scaled about the centre).
    """
    c = np.asarray(task.centre)
    s = np.asarray(task.semi_axes) * task.scale
    if task.kind == "poses":
        return c + (np.asarray(task.poses) - c) * task.scale
    if task.kind == "hull":
        return c + hull_unit_samples(np.asarray(task.poses, float), n_boundary, n_interior,
                                     seed) * task.scale
    active = np.flatnonzero(s > 0)
    k = len(active)
    if k == 0:
        return c[None].copy()
    rng = np.random.default_rng(seed)
    dirs = _unit_directions(k, n_boundary, rng)
    if task.kind == "box":
        # Box boundary: push each direction out to the box surface; add the 2^k corners.
        dirs = dirs / np.max(np.abs(dirs), axis=1, keepdims=True)
        corners = np.array(list(itertools.product((-1.0, 1.0), repeat=k)))
        dirs = np.concatenate([dirs, corners])
    pts = [np.zeros((1, k)), dirs]
    if n_interior:
        m = int(2 ** np.ceil(np.log2(max(n_interior, 2))))
        u = qmc.Sobol(k, scramble=True, seed=seed).random(m)[:n_interior]
        if task.kind == "box":
            pts.append(2.0 * u - 1.0)
        else:  # uniform in the unit ball: direction from a normal, radius ~ U^(1/k)
            g = qmc.MultivariateNormalQMC(np.zeros(k), seed=seed).random(m)[:n_interior]
            g /= np.linalg.norm(g, axis=1, keepdims=True)
            pts.append(g * u[:, :1] ** (1.0 / k))
    unit = np.concatenate(pts)
    q = np.tile(c, (len(unit), 1))
    q[:, active] += unit * s[active]
    return q


def hull_vertices(G: np.ndarray) -> np.ndarray:
    """(2M', 6) vertices ``+-g`` of the hull of the generators G (M, 6), without the generators
    that lie inside the hull of the others (e.g. a combined mode within the single-axis ones)."""
    G = np.asarray(G, float)
    keep = []
    for m, g in enumerate(G):
        others = np.delete(G, m, axis=0)
        if len(others) and _inside_cross_polytope(g, others):
            continue
        keep.append(g)
    V = np.array(keep) if keep else G[:1]
    return np.concatenate([V, -V])


def _inside_cross_polytope(g: np.ndarray, G: np.ndarray) -> bool:
    """Is g in the hull of +-G, i.e. g = sum w_m G_m with sum |w_m| <= 1 (a small LP)?"""
    from scipy.optimize import linprog
    M = len(G)
    # w = u - v, u, v >= 0: minimise sum(u + v) subject to G^T (u - v) = g
    res = linprog(np.ones(2 * M), A_eq=np.concatenate([G.T, -G.T], axis=1), b_eq=g,
                  bounds=[(0, None)] * (2 * M), method="highs")
    return bool(res.status == 0 and res.fun <= 1.0 + 1e-9)


def hull_unit_samples(G: np.ndarray, n_boundary: int, n_interior: int, seed: int) -> np.ndarray:
    """(N, 6) displacements from the centre covering the hull of ``+-G`` (G (M, 6) generators):
    the centre, every vertex ``+-g``, the midpoint of every edge between two non-opposite vertices,
    ``n_boundary`` random points on the facets (``sum |w| = 1``, Dirichlet weights with random
    signs) and ``n_interior`` inside (the same shrunk by ``U^(1/k)``, k the region's dimension).
    Deterministic for a seed."""
    V = hull_vertices(G)
    half = V[: len(V) // 2]
    pts = [np.zeros((1, 6)), V]
    n = len(V)
    mids = [(V[i] + V[j]) / 2 for i, j in itertools.combinations(range(n), 2)
            if j - i != n // 2]
    if mids:
        pts.append(np.array(mids))
    rng = np.random.default_rng(seed)
    k = max(int(np.linalg.matrix_rank(half)), 1)

    def facet(n_pts):
        w = rng.dirichlet(np.ones(len(half)), n_pts) * rng.choice([-1.0, 1.0], (n_pts, len(half)))
        return w @ half

    if n_boundary:
        pts.append(facet(n_boundary))
    if n_interior:
        pts.append(facet(n_interior) * rng.random((n_interior, 1)) ** (1.0 / k))
    return np.concatenate(pts)


def dense_samples(task: TaskSpace, seed: int = 1) -> np.ndarray:
    """A denser set (about 10x the default) for verifying an optimum."""
    return sample_task_space(task, n_boundary=1536, n_interior=1024, seed=seed)


def correction_task(shift_x: float = 0.0, shift_y: float = 0.0, derotation: float = 0.0,
                    semi_axes=None, kind: str = "ellipsoid", scale: float = 1.0) -> TaskSpace:
    """A prescribed correction plus a motion range around it (Ray et al.'s (2023) three-point mode):
    centre ``[shift_x, shift_y, 0, 0, 0, derotation]`` (m, rad) of the module's upper ring from
    home, region ``semi_axes`` (default the DESIGN ellipsoid) around it."""
    from ..model import DEFAULT_TASK_SEMI_AXES
    s = np.array(DEFAULT_TASK_SEMI_AXES if semi_axes is None else semi_axes, float)
    return TaskSpace(kind=kind, semi_axes=s, centre=np.array([shift_x, shift_y, 0, 0, 0, derotation], float),
                     scale=scale)


def mode_task_space(extremes: np.ndarray, centre=None) -> TaskSpace:
    """The axis-aligned ellipsoid (``kind="ellipsoid"``) that holds every motion mode.

    extremes: (M, 6) the + extreme of each mode as a displacement from the centre (m, rad); a
    mode moving one DOF sets that semi-axis, a combined mode (several non-zero DOFs, e.g. the
    three-point mode y with rz) must lie inside: if ``sum((e_i / s_i)^2) > 1`` for it, its DOFs'
    semi-axes are grown by one common factor until it is on the boundary (a DOF no single-axis
    mode sets starts at the combined mode's own amplitude). Both signs of every mode are then
    inside, as the ellipsoid is symmetric. centre: (6,) held correction (m, rad), default 0.
    """
    E = np.abs(np.atleast_2d(np.asarray(extremes, float)))
    s = np.zeros(6)
    single = (E > 0).sum(1) == 1
    for e in E[single]:
        s = np.maximum(s, e)
    for e in E[~single & (E > 0).any(1)]:
        act = e > 0
        s[act & (s == 0)] = e[act & (s == 0)]
        r = float(np.sqrt(np.sum((e[act] / s[act]) ** 2)))
        if r > 1.0:
            s[act] *= r
    c = np.zeros(6) if centre is None else np.asarray(centre, float)
    return TaskSpace(kind="ellipsoid", semi_axes=s, centre=c)


def mode_hull_task_space(extremes: np.ndarray, centre=None) -> TaskSpace:
    """The task space (``kind="hull"``) of motion modes taken one at a time and blended: every
    mode at full amplitude in both directions, and every blend ``sum w_m e_m`` with
    ``sum |w_m| <= 1`` (half flexion with half axial rotation, ...). extremes: (M, 6) the +
    extreme of each mode from the centre (m, rad); centre: (6,) held correction, default 0. It
    holds the single-axis extremes and lies inside :func:`mode_task_space`'s ellipsoid, which
    also asks for every pair of modes at 71 % of their amplitudes at once."""
    E = np.atleast_2d(np.asarray(extremes, float))
    E = E[np.abs(E).max(axis=1) > 0]
    c = np.zeros(6) if centre is None else np.asarray(centre, float)
    return TaskSpace(kind="hull", semi_axes=np.abs(E).max(axis=0), centre=c, poses=E)


def mode_rays(task: TaskSpace, extremes: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(2, M, T, 6) displacements ``centre +- t * extreme`` along each mode's ray, for the
    fractions ``t`` (T,) of its amplitude (sign first: +, -)."""
    c = np.asarray(task.centre, float)
    E = np.atleast_2d(np.asarray(extremes, float))
    sg = np.array([1.0, -1.0])[:, None, None, None]
    return c + sg * np.asarray(t, float)[None, None, :, None] * E[None, :, None, :]


def _leg_length_and_gradient(geometry, q):
    """Leg lengths (6,) and dL/dq (6, 6) at one displacement q (6,) (see :func:`displaced_pose`:
    omega = E(q_rot) q_rot_dot because R = D(q_rot) R0)."""
    from .statics import euler_jacobian
    from .stewart import inverse_jacobian_from_state, leg_state
    T = displaced_pose(geometry.T_home, q)
    s = leg_state(geometry.p_base, geometry.p_platform, T)
    return s.L, euler_jacobian(inverse_jacobian_from_state(s), q)


def leg_length_extremes(geometry, task: TaskSpace, q_samples: np.ndarray | None = None,
                        n_starts: int = 3) -> dict:
    """Densify-and-verify: the true longest and shortest length of every leg over the task region,
    found by local maximisation (SLSQP with the analytic gradient, constraint ``|z| <= 1`` for an
    ellipsoid ``q = c + s z``, bounds for a box) started from the ``n_starts`` most extreme
    samples of each leg (leg-length extremes can lie between samples).

    Returns ``{"L_max": (6,), "q_max": (6, 6), "L_min": (6,), "q_min": (6, 6),
    "sampled_L_max": (6,), "sampled_L_min": (6,), "stroke_margin": float (m, over the region,
    vs the geometry's actuator)}``. For ``kind="poses"`` the listed poses are exact (no search).
    """
    from scipy.optimize import minimize

    from .stewart import leg_lengths
    q_samples = sample_task_space(task) if q_samples is None else np.asarray(q_samples, float)
    L = leg_lengths(geometry.p_base, geometry.p_platform, displaced_pose(geometry.T_home, q_samples))
    out = {"sampled_L_max": L.max(0), "sampled_L_min": L.min(0),
           "L_max": L.max(0).copy(), "q_max": q_samples[L.argmax(0)].copy(),
           "L_min": L.min(0).copy(), "q_min": q_samples[L.argmin(0)].copy()}
    c = np.asarray(task.centre, float)
    s = np.asarray(task.semi_axes, float) * task.scale
    active = s > 0
    if task.kind == "hull":
        _hull_leg_extremes(geometry, task, L, q_samples, out, n_starts)
    elif task.kind != "poses" and np.any(active):
        sa = s[active]

        def q_of(z):
            q = c.copy()
            q[active] += sa * z
            return q

        for i in range(6):
            for sign, key_L, key_q in ((1.0, "L_max", "q_max"), (-1.0, "L_min", "q_min")):
                order = np.argsort(-sign * L[:, i])[:n_starts]
                for k in order:
                    z0 = (q_samples[k] - c)[active] / sa
                    def f(z):
                        Li, G = _leg_length_and_gradient(geometry, q_of(z))
                        return -sign * Li[i], -sign * G[i, active] * sa
                    if task.kind == "box":
                        r = minimize(f, np.clip(z0, -1, 1), jac=True, method="L-BFGS-B",
                                     bounds=[(-1.0, 1.0)] * int(active.sum()))
                    else:
                        n0 = np.linalg.norm(z0)
                        z0 = z0 / n0 if n0 > 1 else z0
                        r = minimize(f, z0, jac=True, method="SLSQP",
                                     constraints=[{"type": "ineq", "fun": lambda z: 1.0 - z @ z,
                                                   "jac": lambda z: -2.0 * z}],
                                     options={"ftol": 1e-12, "maxiter": 200})
                    z = r.x
                    if task.kind != "box":
                        nz = np.linalg.norm(z)
                        z = z / nz if nz > 1 else z      # feasible (SLSQP may overshoot by ~1e-12)
                    else:
                        z = np.clip(z, -1, 1)
                    qz = q_of(z)
                    Lz = leg_lengths(geometry.p_base, geometry.p_platform, displaced_pose(geometry.T_home, qz))[i]
                    if sign * Lz > sign * out[key_L][i]:
                        out[key_L][i] = Lz
                        out[key_q][i] = qz
    act = geometry.actuator
    out["stroke_margin"] = float(min(np.min(out["L_min"] - act.L_min), np.min(act.L_max - out["L_max"])))
    return out


def _hull_leg_extremes(geometry, task: TaskSpace, L: np.ndarray, q_samples: np.ndarray, out: dict,
                       n_starts: int) -> None:
    """:func:`leg_length_extremes` on a hull: each leg's length maximised / minimised over
    ``q = c + V^T w``, w >= 0, sum w <= 1 (V the hull's vertices, scaled), by SLSQP with the
    analytic gradient from the ``n_starts`` most extreme samples (their nearest vertex as the
    start). Updates ``out`` in place."""
    from scipy.optimize import minimize

    from .stewart import leg_lengths
    c = np.asarray(task.centre, float)
    V = hull_vertices(np.asarray(task.poses, float)) * task.scale          # (n, 6)
    n = len(V)
    cons = [{"type": "ineq", "fun": lambda w: 1.0 - w.sum(), "jac": lambda w: -np.ones(n)}]
    for i in range(6):
        for sign, key_L, key_q in ((1.0, "L_max", "q_max"), (-1.0, "L_min", "q_min")):
            for k in np.argsort(-sign * L[:, i])[:n_starts]:
                w0 = np.zeros(n)
                d = q_samples[k] - c
                j = int(np.argmax(V @ d))
                w0[j] = min(1.0, max(0.0, float(V[j] @ d) / max(float(V[j] @ V[j]), 1e-18)))

                def f(w):
                    Li, G = _leg_length_and_gradient(geometry, c + w @ V)
                    return -sign * Li[i], -sign * (V @ G[i])
                r = minimize(f, w0, jac=True, method="SLSQP", bounds=[(0.0, 1.0)] * n,
                             constraints=cons, options={"ftol": 1e-12, "maxiter": 200})
                w = np.clip(r.x, 0.0, 1.0)
                w = w / max(w.sum(), 1.0)
                qz = c + w @ V
                Lz = leg_lengths(geometry.p_base, geometry.p_platform,
                                 displaced_pose(geometry.T_home, qz))[i]
                if sign * Lz > sign * out[key_L][i]:
                    out[key_L][i] = Lz
                    out[key_q][i] = qz
