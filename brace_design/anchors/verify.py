"""Verification of one module's layout on a dense pose set, through the kinematics engine.

Independent of the optimiser's fast path: every number comes from the kinematics engine
(``kinematics.metrics.evaluate_module`` for stroke, 1/kappa(J_h), capacities and the force for
the load; ``kinematics.interference`` for the leg-leg, leg-torso (each outline segment sampled at
most ``L_max / 20`` apart) and leg-band clearances (segment crossings sampled at most
``L_max / 12`` apart, then refined) of the actuator outline (``actuator_body.outline_for``), and
the U-joint bend), not from ``anchors.fast``.
Reports per-constraint worst margins in SI units, the pose where each is worst, the largest
verified scale (bisection on the dense set), and the metrics of the design at that scale.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ..kinematics.fk import characteristic_length as _engine_Lc
from ..actuator_body import outline_for
from ..kinematics.interference import (joint_bend_angles, leg_band_clearance, leg_leg_min_clearance,
                                      leg_torso_clearance)
from ..kinematics.metrics import evaluate_module
from ..kinematics.stewart import inverse_jacobian_from_state, leg_state
from ..kinematics.taskspace import dense_samples, displaced_pose
from ..model import ModuleGeometry, TaskSpace
from .fast import CONSTRAINTS
from .requirements import Requirements


@dataclass
class PoseChecks:
    """Per-pose results for N poses: margins (N, 7) in SI (m, rad, m, m, N, m, 1/kappa; >= 0 passes) in
    the order of ``CONSTRAINTS``; L (N, 6) leg lengths (m); bend (N, 6) worst bend of each leg
    (rad); tau (N, 6) leg forces for the load (N); inv_kappa (N,); force_cap (N,) (N);
    moment_cap (N,) (N m); band (N,) smallest actuator-body to ring-band clearance (m; inf
    without bands), reported whether or not it is a constraint (``Requirements.band_margin``).
    ``tau`` and ``band`` are None when ``check_poses`` was asked for no details."""

    margins: np.ndarray
    L: np.ndarray
    bend: np.ndarray
    tau: np.ndarray | None
    inv_kappa: np.ndarray
    force_cap: np.ndarray
    moment_cap: np.ndarray
    band: np.ndarray | None = None


def characteristic_length(geom: ModuleGeometry) -> float:
    """L_c for J_h = [U, W / L_c]: the engine's default, the platform anchor radius (m)."""
    return _engine_Lc(geom.p_platform)


def check_poses(geom: ModuleGeometry, q: np.ndarray, req: Requirements, trunk, wrench: np.ndarray,
                safety_factor: float, stiffness: np.ndarray | None = None,
                T_P_lower: np.ndarray | None = None, leg_points: int = 21,
                bands: Sequence = (), details: bool = True, band_points: int = 13) -> PoseChecks:
    """All constraints of one module at displacements q (N, 6) from its home pose, computed by
    the kinematics engine (``kinematics.metrics.evaluate_module``, ``kinematics.interference``).
    T_P_lower: (4, 4) pose of the module's lower ring in the patient frame (the torso surface
    distance takes patient-frame points); None = identity. bands: the rings (``model.Ring``,
    patient frame) whose bands the legs must clear (``requirements.bands_near``). Constant load: |tau| is the same for
    +w and -w; with stiffness both signs of the base load are checked. details=False skips what
    only reports read (the band clearance when it is not enforced: ``band`` is None; the leg
    forces for the base load: ``tau`` is None), for the verification's bisection steps. The leg
    body is the actuator's outline (``actuator_body.outline_for``; leg-leg, torso and band
    clearances of its segment capsules, ``kinematics.interference``)."""
    act = geom.actuator
    outline = outline_for(act)
    q = np.asarray(q, float)
    T = displaced_pose(geom.T_home, q)
    w0 = np.asarray(wrench, float)
    if stiffness is None:
        mm = evaluate_module(geom, q, wrench=w0, safety_factor=safety_factor)
        tau_max = mm.required_force
    else:
        K = np.asarray(stiffness)
        mm = evaluate_module(geom, q, wrench=lambda qq: w0 + qq @ K.T, safety_factor=safety_factor)
        m2 = evaluate_module(geom, q, wrench=lambda qq: -w0 + qq @ K.T, safety_factor=safety_factor)
        tau_max = np.maximum(mm.required_force, m2.required_force)
    N = len(q)
    m = np.empty((N, 7))
    m[:, 0] = mm.stroke_margin - req.stroke_margin
    bb, bp = joint_bend_angles(geom, T)
    bend = np.maximum(bb, bp)
    m[:, 1] = req.bend_limit - bend.max(1)
    m[:, 2] = leg_leg_min_clearance(geom, T, outline) - req.leg_margin
    dist = req.surface_distance if req.surface_distance is not None else trunk
    T_lo = np.eye(4) if T_P_lower is None else np.asarray(T_P_lower)
    m[:, 3] = leg_torso_clearance(geom, T, T_lo, dist, n_points=leg_points,
                                  outline=outline).min(1) - req.torso_margin
    m[:, 4] = act.max_force / safety_factor - tau_max
    band = None
    if details or req.band_margin is not None:
        band = (leg_band_clearance(geom, T, T_lo, bands, n_points=band_points, outline=outline).min(1)
                if len(bands) else np.full(N, np.inf))
    m[:, 5] = band - req.band_margin if req.band_margin is not None else np.inf
    m[:, 6] = mm.inv_cond - req.min_inv_kappa if req.min_inv_kappa is not None else np.inf
    tau = None
    if details:
        # leg forces for the base load (for reports): tau = J^-T w
        s = leg_state(geom.p_base, geom.p_platform, T)
        tau = np.linalg.pinv(np.swapaxes(inverse_jacobian_from_state(s), -1, -2)) @ w0
    return PoseChecks(m, mm.L, bend, tau, mm.inv_cond, mm.force_capacity, mm.moment_capacity, band)


@dataclass
class Verification:
    """Dense verification of one module.

    scale: largest verified scale in [0, 1] (bisection, tolerance 1/128).
    claimed_scale: the scale the optimiser believed; failures: constraints failing at the
        claimed scale on the dense set (empty if it holds), each ``(name, worst margin SI, pose)``.
    worst: per constraint at the verified scale, ``(worst margin SI, pose (6,))``.
    binding: constraints that stop the scale from growing (or within tolerance at scale 1).
    checks: the per-pose results at the verified scale; q: its poses (N, 6).
    """

    scale: float
    claimed_scale: float
    failures: list = field(default_factory=list)
    worst: dict = field(default_factory=dict)
    binding: list = field(default_factory=list)
    checks: PoseChecks | None = None
    q: np.ndarray | None = None
    n_poses: int = 0


#: Tolerances under which a constraint counts as binding (SI: m, rad, m, m, fraction of force).
BINDING_TOL = {"stroke": 0.001, "bend": np.deg2rad(1.0), "leg_leg": 0.001, "torso": 0.001, "force": 0.02,
               "band": 0.001, "conditioning": 0.005}


def verify_module(geom: ModuleGeometry, task: TaskSpace, req: Requirements, trunk, wrench,
                  safety_factor: float, claimed_scale: float = 1.0, stiffness=None,
                  T_P_lower: np.ndarray | None = None, seed: int = 1,
                  bisect: bool = True, tol: float = 1.0 / 128, bands: Sequence = ()) -> Verification:
    """Check the dense set (``kinematics.taskspace.dense_samples``) at ``claimed_scale`` and find
    the largest scale at which every dense pose passes."""
    unit = dense_samples(task.scaled(task.scale), seed=seed)
    c = np.asarray(task.centre)

    def at(sc, details=True):
        q = c + (unit - c) * sc
        return q, check_poses(geom, q, req, trunk, wrench, safety_factor, stiffness, T_P_lower,
                              bands=bands, details=details)

    def passes(sc) -> bool:
        return not (at(sc, details=False)[1].margins < 0).any()

    def edge(lo, hi):
        """Bisect to tol between a passing scale lo and a failing scale hi; returns the pass."""
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if passes(mid) else (lo, mid)
        return lo

    # at a claimed full scale a passing check is the final one: take its details at once
    full_details = not bisect or claimed_scale >= 1.0
    q, ch = at(claimed_scale, details=full_details)
    failures = []
    for k, name in enumerate(CONSTRAINTS):
        i = int(np.argmin(ch.margins[:, k]))
        if ch.margins[i, k] < 0:
            failures.append((name, float(ch.margins[i, k]), q[i]))
    if not failures:
        s = claimed_scale
        if bisect and claimed_scale < 1.0:
            # the optimiser's estimate is conservative: push up to the dense set's own edge,
            # stepping up by 1/32 first (the edge is usually close) and bisecting the last step
            lo = claimed_scale
            while lo < 1.0:
                hi = min(1.0, lo + 1.0 / 32)
                if not passes(hi):
                    break
                lo = hi
            s = lo if lo >= 1.0 else edge(lo, hi)
    elif not bisect:
        return Verification(float("nan"), claimed_scale, failures, {}, [], ch, q, len(q))
    else:
        s = edge(0.0, claimed_scale) if passes(0.0) else 0.0
    if not (full_details and s == claimed_scale):
        q, ch = at(s)
    worst = {}
    for k, name in enumerate(CONSTRAINTS):
        i = int(np.argmin(ch.margins[:, k]))
        worst[name] = (float(ch.margins[i, k]), q[i])
    binding = []
    if s < 1.0:
        _, ch2 = at(min(1.0, s + 2e-3), details=False)
        binding = [n for k, n in enumerate(CONSTRAINTS) if (ch2.margins[:, k] < 0).any()]
    tol = dict(BINDING_TOL)
    tol["force"] *= geom.actuator.max_force / safety_factor
    binding += [n for n in CONSTRAINTS if worst[n][0] < tol[n] and n not in binding]
    return Verification(s, claimed_scale, failures, worst, binding, ch, q, len(q))
