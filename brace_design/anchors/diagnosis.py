"""Reports of a verified design: per-module metrics, failing poses, and the diagnosis of a module
short of its task space in plain words (which requirement fails, by how much, where)."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from ..model import BraceDesign, CorrectiveLoad, ModuleGeometry, TaskSpace
from ..results import ModuleMetrics, metric_key
from .requirements import MODULE_RINGS, Requirements, bands_near, module_wrenches, trunk_distance
from .verify import Verification, verify_module


@dataclass
class ModuleReport:
    name: str
    verification: Verification
    metrics: dict
    diagnosis: list = field(default_factory=list)
    suggestions: list = field(default_factory=list)

    @property
    def checks_inv_min(self) -> float:
        return self.metrics[metric_key(self.name, "worst_inv_kappa")]


def _claimed_poses(geom: ModuleGeometry, task: TaskSpace, scale: float) -> np.ndarray:
    from ..kinematics.taskspace import dense_samples
    unit = dense_samples(task.scaled(task.scale), seed=1)
    c = np.asarray(task.centre)
    return c + (unit - c) * scale


def _failing(design: BraceDesign, m: str, q: np.ndarray, req: Requirements,
             load: CorrectiveLoad, n_max: int = 64) -> np.ndarray:
    """Up to n_max poses of q (worst first) where some constraint fails."""
    ch = module_checks(design, m, req, load, q)
    tol = np.array([1.0, 1.0, 1.0, 1.0, 0.0, 1.0, 1.0])  # normalise: SI as is; force / F_allow
    worst = (ch.margins / np.where(tol > 0, 1.0, design.module(m).actuator.max_force)).min(1)
    idx = np.flatnonzero(worst < 0)
    idx = idx[np.argsort(worst[idx])][:n_max]
    return q[idx]


def _fmt_pose(q: np.ndarray, task: TaskSpace) -> str:
    s = np.asarray(task.semi_axes) * max(task.scale, 1e-9)
    names = ("x", "y", "z", "rx", "ry", "rz")
    parts = []
    rel = np.abs(q - np.asarray(task.centre)) / np.where(s > 0, s, np.inf)
    for i in np.argsort(-rel)[:3]:
        if rel[i] < 0.15:
            continue
        if i < 3:
            parts.append(f"{names[i]}={q[i] * 1e3:+.0f} mm")
        else:
            parts.append(f"{names[i]}={np.rad2deg(q[i]):+.1f} deg")
    return ", ".join(parts) if parts else "the task centre"


def module_metrics(geom: ModuleGeometry, v: Verification, safety_factor: float) -> dict:
    """Metrics at the verified scale (:class:`~brace_design.results.ModuleMetrics`' figures) as
    ``BraceDesign.metrics`` keys (``results.metric_key``)."""
    ch = v.checks
    m = geom.name
    L = ch.L
    mm = ModuleMetrics(
        scale=v.scale,
        worst_inv_kappa=float(ch.inv_kappa.min()),
        gci=float(ch.inv_kappa.mean()),
        min_force_capacity_N=float(ch.force_cap.min()),
        min_moment_capacity_Nm=float(ch.moment_cap.min()),
        max_leg_force_N=float(np.abs(ch.tau).max()),
        force_limit_N=geom.actuator.max_force / safety_factor,
        min_stroke_margin_m=v.worst["stroke"][0],
        max_bend_rad=float(ch.bend.max()),
        min_leg_leg_margin_m=v.worst["leg_leg"][0],
        min_torso_margin_m=v.worst["torso"][0],
        min_band_clearance_m=float(ch.band.min()) if ch.band is not None else float("inf"),
        leg_length_min_m=float(L.min()),
        leg_length_max_m=float(L.max()),
        stroke_used_m=float((L.max(0) - L.min(0)).max()),
        verified_poses=v.n_poses)
    return {metric_key(m, f.name): getattr(mm, f.name) for f in fields(mm)}


def diagnose(geom: ModuleGeometry, task: TaskSpace, req: Requirements, trunk, wrench, load,
             T_P_lower, bands=()) -> list[str]:
    """Why a module misses scale 1: each failing requirement at scale 1, by how much, where."""
    v1 = verify_module(geom, task, req, trunk, wrench, load.safety_factor, 1.0, load.stiffness,
                       T_P_lower, bisect=False, bands=bands)
    act = geom.actuator
    ch, q = v1.checks, v1.q
    out = []
    for name, worst, pose in v1.failures:
        where = _fmt_pose(pose, task)
        if name == "stroke":
            rng = ch.L.max(0) - ch.L.min(0)
            i = int(np.argmax(rng))
            k = int(np.argmax(np.abs(ch.L[:, i] - 0.5 * (act.L_min + act.L_max))))
            need = rng[i] + 2 * req.stroke_margin
            lo_, hi_ = ch.L[:, i].min(), ch.L[:, i].max()
            span = (f"(leg {i}: {lo_ * 1e3:.0f}-{hi_ * 1e3:.0f} mm, actuator "
                    f"{act.L_min * 1e3:.0f}-{act.L_max * 1e3:.0f} mm)")
            if need > act.stroke:
                out.append(f"{geom.name} module: stroke {act.stroke * 1e3:.0f} mm, task space needs "
                           f"{need * 1e3:.0f} mm {span} at {_fmt_pose(q[k], task)}")
            else:  # the range fits, the layout puts it at the wrong lengths
                j = int(np.argmin(np.minimum(ch.L - act.L_min, act.L_max - ch.L).min(1)))
                Lj = ch.L[j]
                short = act.L_min + req.stroke_margin - Lj.min()
                long_ = Lj.max() - (act.L_max - req.stroke_margin)
                what = (f"{short * 1e3:.0f} mm shorter than the retracted actuator" if short >= long_
                        else f"{long_ * 1e3:.0f} mm longer than the extended actuator")
                out.append(f"{geom.name} module: stroke {act.stroke * 1e3:.0f} mm would cover the "
                           f"{need * 1e3:.0f} mm needed but a leg gets {what} {span} at "
                           f"{_fmt_pose(q[j], task)}")
        elif name == "bend":
            out.append(f"{geom.name} module: U-joint bend {np.rad2deg(req.bend_limit - worst):.1f} deg "
                       f"exceeds the {np.rad2deg(req.bend_limit):.0f} deg limit at {where}")
        elif name == "leg_leg":
            out.append(f"{geom.name} module: two actuator outlines come {-worst * 1e3:.1f} mm closer "
                       f"than the {req.leg_margin * 1e3:.0f} mm leg margin at {where}")
        elif name == "torso":
            out.append(f"{geom.name} module: an actuator comes {-worst * 1e3:.1f} mm closer to the "
                       f"trunk than the {req.torso_margin * 1e3:.0f} mm margin at {where}")
        elif name == "conditioning":
            out.append(f"{geom.name} module: worst 1/kappa(J_h) {req.min_inv_kappa + worst:.3f} is "
                       f"below the required {req.min_inv_kappa:.3f} at {where}")
        elif name == "band":
            out.append(f"{geom.name} module: an actuator comes {-worst * 1e3:.1f} mm closer to a ring "
                       f"band than the {req.band_margin * 1e3:.0f} mm margin at {where}")
        elif name == "force":
            lim = act.max_force / load.safety_factor
            out.append(f"{geom.name} module: leg force {lim - worst:.0f} N for the corrective load "
                       f"exceeds {act.max_force:.0f} N / {load.safety_factor:g} = {lim:.0f} N at {where}")
    return out


def module_checks(design: BraceDesign, m: str, req: Requirements, load: CorrectiveLoad,
                   q: np.ndarray):
    """Per-pose checks (``verify.PoseChecks``) of module m at displacements q (N, 6), by the
    engine, with the design's torso model and the ring bands in reach."""
    from .verify import check_poses
    rings = design.rings
    trunk = req.surface_distance or trunk_distance(rings)
    w = module_wrenches(rings, load)
    return check_poses(design.module(m), q, req, trunk, w[m], load.safety_factor, load.stiffness,
                       rings[MODULE_RINGS[m][0]].T_PR, bands=bands_near(rings, m, req.limits_for((m,))))


def _checks_at_scale(design: BraceDesign, m: str, req: Requirements, load: CorrectiveLoad,
                     scale: float):
    """:func:`module_checks` on the verification's dense set (the same seed) at ``scale``."""
    return module_checks(design, m, req, load, _claimed_poses(design.module(m), design.task(m), scale))
