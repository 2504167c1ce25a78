"""``optimise_anchors``: place the 24 leg ends on the rings.

Pipeline: checks of the input -> differential evolution over the layout parameters (scipy,
vectorised over the population, seeded) on a modest pose set -> compass-search polish on a finer
pose set -> verification of each module on the engine's dense set -> metrics, binding constraints,
diagnosis of unreachable task spaces (and which catalogue actuators would reach them) ->
the symmetric baseline evaluated the same way.

Objective (maximised, per module, summed over both): ``v = S + lam * (T + [S >= 1])`` where S is
the largest feasible task-space scale (capped at 1; negative = the task centre itself violates a
constraint, by that normalised amount) and T the selected secondary term over the task space at
scale S: ``"lex"`` worst-case 1/kappa(J_h) (default), ``"gci"`` mean 1/kappa (global conditioning
index), ``"force"`` weakest-direction force capacity / max_force. The bonus ``[S >= 1]`` makes any
design reaching scale 1 beat any design that does not, so at scale 1 the order is exactly
lexicographic; below it ``lam`` (0.02) trades at most 2% of scale for conditioning, which lets the
search see both. Constraints are handled inside S (a pose that violates any constraint is outside
the feasible scale); layout rules (keep-outs, joint gaps) hold by construction and mount spacing
enters as a negative S.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy.optimize import differential_evolution

from ..actuators import DEFAULT_ACTUATOR, catalogue, get_actuator
from ..errors import DesignError
from ..model import (ActuatorSpec, BraceDesign, CorrectiveLoad, ModuleGeometry, Mount, MountJoint,
                     RingSet, TaskSpace)
from .baseline import symmetric_design
from .fast import CrossProblem, ModuleProblem, evaluate_chunked, objective_terms
from .layout import Layout, LayoutOptions
from .requirements import (MODULE_RINGS, Requirements, bands_near, module_wrenches,
                           torso_model_record, trunk_distance)
from .verify import Verification, verify_module

OBJECTIVES = ("lex", "gci", "force")
#: Effort per unit budget: compass-start evaluations and polish evaluations (scaled by
#: sqrt(budget)), DE generations (scaled by budget) and the DE population per dimension.
SEARCH = {"start_evals": 6000, "n_starts": 3, "de_generations": 4, "polish_evals": 3000,
          "popsize": 8}
LAMBDA = 0.02
_SECOND = {"lex": "worst_inv_kappa", "gci": "gci", "force": "force_cap"}
MODULES = ("lower", "upper")


# ------------------------------------------------------------------------------------------------
# the search problem
# ------------------------------------------------------------------------------------------------


class SearchProblem:
    """Both modules' fast-path problems plus the layout; maps design vectors to the objective."""

    def __init__(self, rings, layout: Layout, actuators: dict, tasks: dict, load: CorrectiveLoad,
                 req: Requirements, objective: str, n_dirs: int = 16, t_grid=(1.0,), seed: int = 0,
                 threads: int = 1, chunk: int = 32, extra_rays: dict | None = None):
        self.layout, self.objective, self.threads, self.chunk = layout, objective, threads, chunk
        trunk = req.surface_distance or trunk_distance(rings)
        w = module_wrenches(rings, load)
        self.probs = {m: ModuleProblem(rings, m, actuators[m], tasks[m], w[m], req, trunk,
                                       stiffness=load.stiffness, n_dirs=n_dirs, t_grid=t_grid,
                                       seed=seed, extra_rays=(extra_rays or {}).get(m)
                                       ).with_safety(load.safety_factor) for m in MODULES}
        # the cross-module clearance is a search constraint only with separate middle mounts:
        # there the search pushes the two modules' middle joints past each other (on the
        # example, a separate layout without it ended 14.7 mm into the other module's legs),
        # while a shared mount keeps them on one part, the upper >= joint_gap above (23 mm to
        # spare on the example) and the pose pairs would cost ~50 % more time. Every design's
        # clearance is checked by the engine afterwards either way (cross_module_check).
        self.cross = None if layout.opt.shared_mid else CrossProblem(self.probs)
        self.n_evals = 0

    def _raw_terms(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
        """(P, D) -> (mount spacing margin (P,) m, cross-module scale factor (P,)
        (``fast.CrossProblem.scale_factor``; 1 with shared middle mounts), {module: fast-path
        terms (P,)})."""
        X = np.atleast_2d(X)
        dec = self.layout.decode(X)
        out = {}
        for m, prob in self.probs.items():
            A, B = dec.anchors[m]
            parts = evaluate_chunked(lambda s: objective_terms(prob, A[s], B[s]), len(X), self.chunk,
                                     self.threads)
            out[m] = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        cross = np.ones(len(X))
        if self.cross is not None:
            (A_l, B_l), (A_u, B_u) = dec.anchors["lower"], dec.anchors["upper"]
            S_l, S_u = out["lower"]["scale"], out["upper"]["scale"]
            cross = np.concatenate(evaluate_chunked(
                lambda s: self.cross.scale_factor(A_l[s], B_l[s], A_u[s], B_u[s], S_l[s], S_u[s]),
                len(X), self.chunk, self.threads))
        self.n_evals += len(X)
        return self.layout.spacing_margin(dec), cross, out

    def terms(self, X: np.ndarray) -> dict:
        """(P, D) -> {module: {term: (P,)}} with spacing and the cross-module clearance folded
        into the scale (a cross-module clash shrinks both modules' scales by the same factor;
        the secondary terms stay those of the module's own scale, a small optimism the dense
        verification and ``cross_module_check`` correct)."""
        spacing, cross, out = self._raw_terms(X)
        for m, t in out.items():
            S = t["scale"]
            S = np.where(cross < 0, np.minimum(S, cross), np.where(S > 0, S * cross, S))
            t["scale"] = np.where(spacing < 0, np.minimum(S, spacing / 0.02), S)
            t["force_cap"] = t["force_cap"] / self.probs[m].act.max_force
        return out

    def violation(self, X: np.ndarray) -> np.ndarray:
        """(P, D) -> (P,) sum of squared normalised constraint violations at the task centres
        (both modules, the cross-module centre pair) and of the mount spacing; 0 when both
        centres are feasible."""
        spacing, cross, out = self._raw_terms(X)
        return (np.minimum(spacing / 0.02, 0.0) ** 2 + np.minimum(cross, 0.0) ** 2
                + sum(t["violation"] for t in out.values()))

    def value(self, X: np.ndarray) -> np.ndarray:
        """(P, D) -> (P,) objective to *minimise* (minus the summed module values)."""
        tot = 0.0
        for m, t in self.terms(X).items():
            S = np.minimum(t["scale"], 1.0)
            sec = np.nan_to_num(t[_SECOND[self.objective]], nan=0.0, posinf=0.0)
            tot = tot + np.where(S > 0, S + LAMBDA * (sec + (S >= 1.0)), S)
        return -tot


def module_value(S: float, sec: float) -> float:
    S = min(S, 1.0)
    return S + LAMBDA * (sec + (S >= 1.0)) if S > 0 else S


# ------------------------------------------------------------------------------------------------
# input checks
# ------------------------------------------------------------------------------------------------


def check_spacing(rings: RingSet, actuators: dict, req: Requirements) -> None:
    """A ring pair no leg of the actuator can span, whatever the layout, is an error: the
    shortest possible joint-to-joint distance must be <= L_max and the longest >= L_min."""
    lim = req.limits
    for m in MODULES:
        lo, up = (rings[lvl] for lvl in MODULE_RINGS[m])
        act = actuators[m]
        H = lo.band_width / 2 + lim.dz_reach + up.band_width / 2 + lim.dz_reach
        gap = abs(up.p_PR[2] - lo.p_PR[2])
        shortest = max(gap - H, 0.0)
        rmax = max(lo.a, lo.b, up.a, up.b) + max(lo.thickness, up.thickness) + lim.standoff_max
        longest = np.hypot(gap + H, 2 * rmax)
        if shortest > act.L_max - req.stroke_margin:
            raise DesignError(
                f"{m} module: rings {gap * 1e3:.0f} mm apart, the closest joints are "
                f"{shortest * 1e3:.0f} mm apart but {act.name} reaches only "
                f"{(act.L_max - req.stroke_margin) * 1e3:.0f} mm; choose a longer actuator or "
                "move the rings closer")
        if longest < act.L_min + req.stroke_margin:
            raise DesignError(
                f"{m} module: rings {gap * 1e3:.0f} mm apart, the farthest joints are "
                f"{longest * 1e3:.0f} mm apart but {act.name} is {(act.L_min + req.stroke_margin) * 1e3:.0f} mm "
                "long retracted; choose a shorter actuator or space the rings further")


def check_task(task: TaskSpace, name: str) -> None:
    if task.kind != "poses" and not np.any(np.asarray(task.semi_axes) * task.scale > 0):
        raise DesignError(f"{name} task space is a single pose (all semi-axes zero); give it a size")


# ------------------------------------------------------------------------------------------------
# results
# ------------------------------------------------------------------------------------------------


@dataclass
class ModuleReport:
    name: str
    verification: Verification
    metrics: dict
    diagnosis: list = field(default_factory=list)
    suggestions: list = field(default_factory=list)

    @property
    def checks_inv_min(self) -> float:
        return self.metrics[f"{self.name}.worst_inv_kappa"]


def _claimed_poses(geom: ModuleGeometry, task: TaskSpace, scale: float) -> np.ndarray:
    from ..kinematics.taskspace import dense_samples
    unit = dense_samples(task.scaled(task.scale), seed=1)
    c = np.asarray(task.centre)
    return c + (unit - c) * scale


def _failing(design: BraceDesign, m: str, q: np.ndarray, req: Requirements,
             load: CorrectiveLoad, n_max: int = 64) -> np.ndarray:
    """Up to n_max poses of q (worst first) where some constraint fails."""
    ch = _module_checks(design, m, req, load, q)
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
    """Metrics at the verified scale, names with units."""
    ch = v.checks
    m = geom.name
    L = ch.L
    return {
        f"{m}.scale": v.scale,
        f"{m}.worst_inv_kappa": float(ch.inv_kappa.min()),
        f"{m}.gci": float(ch.inv_kappa.mean()),
        f"{m}.min_force_capacity_N": float(ch.force_cap.min()),
        f"{m}.min_moment_capacity_Nm": float(ch.moment_cap.min()),
        f"{m}.max_leg_force_N": float(np.abs(ch.tau).max()),
        f"{m}.force_limit_N": geom.actuator.max_force / safety_factor,
        f"{m}.min_stroke_margin_m": v.worst["stroke"][0],
        f"{m}.max_bend_rad": float(ch.bend.max()),
        f"{m}.min_leg_leg_margin_m": v.worst["leg_leg"][0],
        f"{m}.min_torso_margin_m": v.worst["torso"][0],
        f"{m}.min_band_clearance_m": float(ch.band.min()) if ch.band is not None else float("inf"),
        f"{m}.leg_length_min_m": float(L.min()),
        f"{m}.leg_length_max_m": float(L.max()),
        f"{m}.stroke_used_m": float((L.max(0) - L.min(0)).max()),
        f"{m}.verified_poses": v.n_poses,
    }


def diagnose(geom: ModuleGeometry, task: TaskSpace, req: Requirements, trunk, wrench, load,
             T_lower_P, bands=()) -> list[str]:
    """Why a module misses scale 1: each failing requirement at scale 1, by how much, where."""
    v1 = verify_module(geom, task, req, trunk, wrench, load.safety_factor, 1.0, load.stiffness,
                       T_lower_P, bisect=False, bands=bands)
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
            out.append(f"{geom.name} module: two actuators come {-worst * 1e3:.1f} mm closer than "
                       f"{(act.body_diameter + req.leg_margin) * 1e3:.0f} mm at {where}")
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


# ------------------------------------------------------------------------------------------------
# building designs
# ------------------------------------------------------------------------------------------------


def build_design(rings: RingSet, layout: Layout, x: np.ndarray, actuators: dict, tasks: dict,
                 load: CorrectiveLoad, req: Requirements) -> BraceDesign:
    """A BraceDesign (modules + named mounts) from one design vector (no metrics yet)."""
    dec = layout.decode(x[None])
    geoms = {}
    for m in MODULES:
        A, B = dec.anchors[m]
        geoms[m] = ModuleGeometry(m, A[0], B[0], rings.T_lower_upper(m), actuators[m],
                                  bend_limit=req.bend_limit)
    mounts = []
    for lvl in ("pelvic", "mid", "upper"):
        idx = [k for k, mt in enumerate(layout.mounts) if mt[0] == lvl]
        idx.sort(key=lambda k: dec.theta[0, k])
        for n, k in enumerate(idx):
            ring, leg, joints = layout.mounts[k]
            js = []
            for mod, end in joints:
                g = geoms[mod]
                p = (g.p_base if end == "base" else g.p_platform)[leg]
                js.append(MountJoint(mod, int(leg), end, p))
            dzs = [float(dec.dz[(mod, end)][0, leg]) for mod, end in joints]
            mounts.append(Mount(f"mount_{lvl}_{n:02d}", lvl, float(dec.theta[0, k]),
                                float(np.mean(dzs)), float(dec.standoff[0, k]), tuple(js)))
    return BraceDesign(rings=rings, lower=geoms["lower"], upper=geoms["upper"], mounts=tuple(mounts),
                       task_lower=tasks["lower"], task_upper=tasks["upper"], load=load)


def _baseline_grid(rings: RingSet, actuators: dict, tasks: dict, load: CorrectiveLoad,
                   req: Requirements, objective: str = "lex", seed: int = 0):
    """The classic symmetric 6-6 layouts of the baseline grid (pair separation 4-56 deg x joint
    heights, standoff 12 mm) and their fast-path objective values: (candidates, designs, values),
    candidates as (separation, dz_pelvic, dz_mid_lower, dz_mid_upper, dz_upper) (rad, m)."""
    lim = req.limits
    trunk = req.surface_distance or trunk_distance(rings)
    w = module_wrenches(rings, load)
    probs = {m: ModuleProblem(rings, m, actuators[m], tasks[m], w[m], req, trunk, load.stiffness,
                              seed=seed).with_safety(load.safety_factor) for m in MODULES}
    Hp = rings.pelvic.band_width / 2 + lim.dz_reach
    Hm = rings.mid.band_width / 2 + lim.dz_reach
    Hu = rings.upper.band_width / 2 + lim.dz_reach
    seps = np.deg2rad(np.arange(4.0, 57.0, 4.0))
    stand = float(np.clip(0.012, lim.standoff_min, lim.standoff_max))
    # joint heights: mid-band, the band edge facing the other ring (the actuator body then
    # clears its own band), or beyond the band as far as the mount reaches
    cands = [(sep, dzp, dzml, dzmu, dzu)
             for dzp in (rings.pelvic.band_width / 2, 0.0, -Hp)
             for dzu in (-rings.upper.band_width / 2, 0.0, Hu)
             for dzml, dzmu in ((-rings.mid.band_width / 2, rings.mid.band_width / 2),
                                (0.0, lim.joint_gap), (Hm - lim.joint_gap, Hm),
                                (-Hm, -Hm + lim.joint_gap))
             for sep in seps]
    designs = [symmetric_design(rings, actuators["lower"], separation=float(c[0]), standoff=stand,
                                dz_pelvic=c[1], dz_mid_lower=c[2], dz_mid_upper=c[3], dz_upper=c[4])
               for c in cands]
    vals = np.zeros(len(cands))
    for m in MODULES:
        A = np.stack([np.asarray(d.module(m).p_base) for d in designs])
        B = np.stack([np.asarray(d.module(m).p_platform) for d in designs])
        t = objective_terms(probs[m], A, B)
        sec = t[_SECOND[objective]] / (actuators[m].max_force if objective == "force" else 1.0)
        S = np.minimum(t["scale"], 1.0)
        vals += np.where(S > 0, S + LAMBDA * (sec + (S >= 1.0)), S)
    return cands, designs, vals


def _finish_baseline(rings, actuators, tasks, load, req, cand) -> BraceDesign:
    sep, dzp, dzml, dzmu, dzu = cand
    stand = float(np.clip(0.012, req.limits.standoff_min, req.limits.standoff_max))
    d = symmetric_design(rings, actuators["lower"], separation=float(sep), standoff=stand,
                         task=tasks["lower"], load=load, dz_pelvic=dzp, dz_mid_lower=dzml,
                         dz_mid_upper=dzmu, dz_upper=dzu, bend_limit=req.bend_limit)
    if actuators["upper"] is not actuators["lower"]:
        d = dataclasses.replace(d, upper=dataclasses.replace(d.upper, actuator=actuators["upper"]))
    return dataclasses.replace(d, task_upper=tasks["upper"])


def baseline_for(rings: RingSet, actuators: dict, tasks: dict, load: CorrectiveLoad,
                 req: Requirements, objective: str = "lex", seed: int = 0) -> tuple[BraceDesign, dict]:
    """The classic symmetric 6-6 layout (``symmetric_design``) with its pair separation and the
    joint heights chosen by grid search for the same objective, within the same mount limits;
    standoff 12 mm. Returns the design and the chosen parameters."""
    d, params, _ = baseline_and_starts(rings, actuators, tasks, load, req, objective, seed, 1)
    return d, params


def baseline_and_starts(rings: RingSet, actuators: dict, tasks: dict, load: CorrectiveLoad,
                        req: Requirements, objective: str = "lex", seed: int = 0,
                        n_starts: int = 1) -> tuple[BraceDesign, dict, list]:
    """:func:`baseline_for` plus the ``n_starts`` best grid layouts of distinct joint-height
    families (the first is the baseline itself), as starts for the search."""
    cands, designs, vals = _baseline_grid(rings, actuators, tasks, load, req, objective, seed)
    order = np.argsort(-vals, kind="stable")
    best = cands[int(order[0])]
    starts, families = [], set()
    for k in order:
        fam = cands[k][1:]
        if fam in families:
            continue
        families.add(fam)
        starts.append(_finish_baseline(rings, actuators, tasks, load, req, cands[k]))
        if len(starts) >= n_starts:
            break
    sep, dzp, dzml, dzmu, dzu = best
    params = {"separation_deg": float(np.rad2deg(sep)),
              "dz_mm": [dzp * 1e3, dzml * 1e3, dzmu * 1e3, dzu * 1e3]}
    return starts[0], params, starts


def _encode_design(layout: Layout, d: BraceDesign) -> np.ndarray | None:
    """Design vector closest to a (mirror-symmetric) design's angles/heights, or None."""
    rings = layout.rings
    theta, dz = {}, {}
    for m in MODULES:
        g = d.module(m)
        for end, pts, lvl in (("base", g.p_base, MODULE_RINGS[m][0]), ("platform", g.p_platform, MODULE_RINGS[m][1])):
            r = rings[lvl]
            theta[(m, end)] = np.arctan2(np.asarray(pts)[:, 1] / r.b, np.asarray(pts)[:, 0] / r.a)
            dz[(m, end)] = np.asarray(pts)[:, 2]
    if layout.opt.shared_mid:
        # upper leg i must be the one whose base joint shares lower leg i's platform mount
        tp, tb = theta[("lower", "platform")], theta[("upper", "base")]
        perm_up = [int(np.argmin(np.abs(np.angle(np.exp(1j * (tb - tp[i])))))) for i in range(6)]
        if sorted(perm_up) != list(range(6)):
            return None
        for end in ("base", "platform"):
            theta[("upper", end)] = theta[("upper", end)][perm_up]
            dz[("upper", end)] = dz[("upper", end)][perm_up]
    if layout.opt.symmetric:
        # reorder legs so that legs 3..5 mirror legs 0..2
        tb = theta[("lower", "base")]
        order, used = [], set()
        for i in range(6):
            if i in used:
                continue
            j = int(np.argmin([abs(np.angle(np.exp(1j * (tb[k] - (np.pi - tb[i]))))) if k not in used and k != i
                               else np.inf for k in range(6)]))
            order.append((i, j))
            used |= {i, j}
        if len(order) != 3:
            return None
        perm = [i for i, _ in order] + [j for _, j in order]
        theta = {k: v[perm] for k, v in theta.items()}
        dz = {k: v[perm] for k, v in dz.items()}
    stand = d.mounts[0].standoff if d.mounts else layout.req.limits.standoff_min
    return layout.encode_legs(theta, stand, dz)


# ------------------------------------------------------------------------------------------------
# the optimiser
# ------------------------------------------------------------------------------------------------


def _compass(fn, x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_evals: int,
             step0: float = 0.05, step_min: float = 1e-3,
             stop_at: float = -np.inf) -> tuple[np.ndarray, float, int]:
    """Vectorised compass (pattern) search: all 2D axis moves are evaluated at once; if some
    improve, the combined move along every improving axis (its better sign), at one and two
    steps, is evaluated too and the best of all is accepted; the step halves when nothing
    improves. Steps are fractions of each bound range. The combined move is what makes it fast
    here: the layout's parameters are nearly separable (one mount's angle, standoff and heights
    mostly move its own legs' margins), and on the example it reaches the plain best-axis
    search's value in a third of the evaluations."""
    x, f = x0.copy(), float(fn(x0[None])[0])
    step, evals = step0, 1
    D = len(x)
    span = hi - lo
    E = np.concatenate([np.eye(D), -np.eye(D)]) * span
    while evals < max_evals and step >= step_min and f > stop_at:
        cand = np.clip(x + step * E, lo, hi)
        fc = fn(cand)
        evals += len(cand)
        gain = f - fc                                   # (2D,) > 0 improves
        if not (gain > 1e-12).any():
            step /= 2
            continue
        up, down = gain[:D], gain[D:]
        sign = np.where((up > 1e-12) & (up >= down), 1.0, np.where(down > 1e-12, -1.0, 0.0))
        comb = np.clip(x + np.outer([1.0, 2.0], step * sign * span), lo, hi)
        fcomb = fn(comb)
        evals += 2
        allx = np.concatenate([cand, comb])
        allf = np.concatenate([fc, fcomb])
        k = int(np.argmin(allf))
        x, f = allx[k], float(allf[k])
    return x, f, evals


def qmc_sobol(d: int, n: int, seed: int) -> np.ndarray:
    from scipy.stats import qmc
    m = int(2 ** np.ceil(np.log2(max(n, 2))))
    return qmc.Sobol(d, scramble=True, seed=seed).random(m)[:n]


def _run_search(rings, layout, actuators, tasks, load, req, objective, seed, budget, threads,
                progress, x0, polish):
    prob = SearchProblem(rings, layout, actuators, tasks, load, req, objective, seed=seed,
                         threads=threads)
    D = layout.dim
    popsize = SEARCH["popsize"]
    maxiter = max(2, int(round(SEARCH["de_generations"] * budget)))
    history = []
    t0 = time.perf_counter()

    def cb(intermediate_result):
        history.append((len(history), prob.n_evals, float(intermediate_result.fun),
                        time.perf_counter() - t0))
        if progress is not None:
            progress("search", len(history), maxiter, -float(intermediate_result.fun))

    fn = lambda X: prob.value(X.T)  # noqa: E731  scipy passes (D, S)
    rng = np.random.default_rng(seed)
    lo, hi = layout.lower_bounds, layout.upper_bounds
    n_pop = popsize * D
    init = lo + (hi - lo) * qmc_sobol(D, n_pop, seed)
    # Local starts: feasible layouts are thin slivers on short trunks (legs wrap the trunk, the
    # torso clearance and the stroke pull opposite ways); random DE populations rarely find them.
    # Compass searches from the best baseline layouts of distinct joint-height families (or the
    # best Sobol point) find some, and the DE population is spread around them (3/4) and over
    # the whole box (1/4).
    starts = [np.asarray(x, float) for x in (x0 or []) if x is not None]
    if not starts:
        starts = [init[int(np.argmin(prob.value(init)))]]
    if progress is not None:
        progress("start", 0, maxiter, float("nan"))
    per_start = int(SEARCH["start_evals"] * budget ** 0.5 / len(starts))
    found = []
    feas_evals = 0
    for x_start in starts:
        ev = 0
        if prob.violation(x_start[None])[0] > 0:
            # feasibility first: the scale of an infeasible centre is its worst margin, a
            # min over constraints whose kinks stall the search; the summed squared violations
            # pull every failing constraint at once
            x_start, _, ev = _compass(prob.violation, x_start, lo, hi, max_evals=per_start // 3,
                                      step0=0.1, stop_at=0.0)
            feas_evals += ev
        xs, fs, _ = _compass(prob.value, x_start, lo, hi, max_evals=per_start - ev, step0=0.1)
        found.append((fs, xs))
    found.sort(key=lambda t: t[0])
    history.append((0, prob.n_evals, found[0][0], time.perf_counter() - t0))
    k = (3 * n_pop) // 4
    for j in range(k):
        init[j] = np.clip(found[j % len(found)][1] + rng.normal(0.0, 0.01, D) * (hi - lo), lo, hi)
    for j, (_, xs) in enumerate(found):
        init[j] = xs
    res = differential_evolution(fn, layout.bounds, vectorized=True, updating="deferred",
                                 maxiter=maxiter, tol=0.0, atol=0.0,
                                 mutation=(0.3, 0.8), recombination=0.2, init=init,
                                 rng=rng, polish=False, callback=cb)
    x = np.clip(res.x, layout.lower_bounds, layout.upper_bounds)
    fine = SearchProblem(rings, layout, actuators, tasks, load, req, objective, n_dirs=48,
                         t_grid=(0.5, 1.0), seed=seed + 1, threads=threads)
    f_fine = float(fine.value(x[None])[0])
    polish_info = {"f_before": f_fine, "de_evals": prob.n_evals}
    if polish:
        if progress is not None:
            progress("polish", 0, 1, -f_fine)
        x, f_fine, ev = _compass(fine.value, x, layout.lower_bounds, layout.upper_bounds,
                                 max_evals=int(SEARCH["polish_evals"] * max(budget, 0.2) ** 0.5))
        polish_info.update(f_after=f_fine, evals=ev)
        history.append((len(history), prob.n_evals + ev, f_fine, time.perf_counter() - t0))
    return x, res, history, polish_info, fine


def _separate_starts(rings, lay: Layout, actuators, tasks, load, req, objective, seed, budget,
                     threads, base_starts: list) -> list[np.ndarray]:
    """Starts for separate middle-ring mounts from the shared-mount optimum. A shared layout is a
    separate one whose two middle mounts of a leg sit at one angle, which the mount spacing
    forbids, so one module's middle mount is moved along the ring by a mount width plus 2 mm:
    two starts, the lower module's mount moved or the upper one's. The baseline starts alone are
    poor here (the classic layout's middle-ring pairs of the two modules overlap): on the example
    (seed 0) they reach an objective of 0.27; each of these starts alone 0.96 and 1.05, both with
    the baseline starts 0.96 (the shared layout reaches 0.72). Costs one shared-mount search at
    half the budget."""
    shared = Layout(rings, dataclasses.replace(lay.opt, shared_mid=True), req)
    base = [_encode_design(shared, d) for d in base_starts]
    xs = _run_search(rings, shared, actuators, tasks, load, req, objective, seed, 0.5 * budget,
                     threads, None, base, True)[0]
    x = _encode_design(lay, build_design(rings, shared, xs, actuators, tasks, load, req))
    if x is None:
        return []
    mid = lay.rings["mid"]
    step = (req.limits.mount_width + 0.002) / (0.5 * (mid.a + mid.b))        # rad
    amap = lay.maps["mid"]
    out = []
    for moved in ("lower", "upper"):
        xm = x.copy()
        for k, col in zip(lay.free_mounts, range(0, 3 * len(lay.free_mounts), 3)):
            ring, leg, joints = lay.mounts[k]      # u, standoff, dz per mount when separate
            if ring == "mid" and joints[0][0] == moved:
                th = float(amap.theta(np.array([xm[col]]))[0])
                xm[col] = amap.u(th - step if moved == "lower" else th + step)
        out.append(np.clip(xm, lay.lower_bounds, lay.upper_bounds))
    return out


def optimise_anchors(rings: RingSet, actuator: ActuatorSpec | str | None = None,
                     task: TaskSpace | None = None, load: CorrectiveLoad | None = None, *,
                     task_upper: TaskSpace | None = None,
                     actuator_upper: ActuatorSpec | str | None = None,
                     requirements: Requirements | None = None,
                     layout: LayoutOptions | None = None, objective: str = "lex", seed: int = 0,
                     budget: float = 1.0, threads: int = 2, polish: bool = True,
                     suggest_actuators: bool = True, baseline: bool = True,
                     progress: Callable | None = None) -> BraceDesign:
    """Optimise the anchor layout of both modules on ``rings``.

    rings: the fitted rings (patient frame). actuator / actuator_upper: ActuatorSpec or catalogue
    name for the lower module / the upper module (default: the same; default actuator
    ``actuators.DEFAULT_ACTUATOR``). task / task_upper: required task space of each module
    (default ``TaskSpace()``; ``task_upper`` defaults to ``task``). load: corrective load
    (default ``CorrectiveLoad()``). requirements: margins, keep-outs, mount limits, optional scan
    surface distance. layout: shared/separate middle mounts, symmetry, hole pitch. objective:
    ``"lex"``, ``"gci"`` or ``"force"`` (see module doc). seed: the run is deterministic for a seed.
    budget: search effort (1.0 ~ 20 s on 2 cores for the example, with the compiled kernel
    warm; evaluations scale with sqrt(budget), DE generations with budget).
    threads: threads evaluating the population (the compiled kernel runs without the GIL). progress:
    ``callback(stage, done, total, best_value)``.

    Returns a BraceDesign whose ``metrics`` (SI, names with units) hold, per module, the verified
    scale and metrics at it, the baseline's and the ratios; ``provenance`` holds the settings,
    convergence history, binding constraints, verification failures at the claimed scale,
    diagnosis of a scale < 1 and the catalogue actuators that would reach scale 1.
    """
    t_start = time.perf_counter()
    req = requirements or Requirements()
    req.check()
    lay_opt = layout or LayoutOptions()
    if objective not in OBJECTIVES:
        raise DesignError(f"objective {objective!r} is not one of {', '.join(OBJECTIVES)}")
    if not budget > 0:
        raise DesignError(f"budget must be > 0, got {budget}")
    load = load or CorrectiveLoad()
    task = task or TaskSpace()
    tasks = {"lower": task, "upper": task_upper or task}
    for m in MODULES:
        check_task(tasks[m], m)

    def _act(a):
        if a is None:
            return get_actuator(DEFAULT_ACTUATOR)
        if isinstance(a, str):
            try:
                return get_actuator(a)
            except ValueError as e:
                raise DesignError(str(e)) from None
        return a

    act_lo = _act(actuator)
    actuators = {"lower": act_lo, "upper": _act(actuator_upper) if actuator_upper is not None else act_lo}
    check_spacing(rings, actuators, req)
    lay = Layout(rings, lay_opt, req)

    base_design, base_params = (None, None)
    x0 = None
    if baseline:
        base_design, base_params, base_starts = baseline_and_starts(
            rings, actuators, tasks, load, req, objective, seed, SEARCH["n_starts"])
        x0 = [_encode_design(lay, d) for d in base_starts]
        if not lay_opt.shared_mid:
            x0 = _separate_starts(rings, lay, actuators, tasks, load, req, objective, seed,
                                  budget, threads, base_starts) + x0
    x, res, history, polish_info, fine = _run_search(rings, lay, actuators, tasks, load, req,
                                                     objective, seed, budget, threads, progress, x0,
                                                     polish)
    claimed = {m: float(np.clip(fine.terms(x[None])[m]["scale"][0], 0.0, 1.0)) for m in MODULES}
    design = build_design(rings, lay, x, actuators, tasks, load, req)
    if progress is not None:
        progress("verify", 0, 1, float("nan"))
    reports = _verify_design(design, req, load, claimed)
    repair = {}
    if any(r.verification.failures for r in reports.values()):
        # Repair once: the dense poses that failed at the claimed scale become extra rays of the
        # polish problem (the fast path missed them between its rays), then polish and verify again.
        extra = {}
        for m, r in reports.items():
            v = r.verification
            c = np.asarray(tasks[m].centre)
            q0 = _claimed_poses(design.module(m), tasks[m], v.claimed_scale)
            bad = _failing(design, m, q0, req, load)
            if len(bad) and v.claimed_scale > 0:
                extra[m] = (bad - c) / v.claimed_scale
        if extra:
            if progress is not None:
                progress("repair", 0, 1, float("nan"))
            fine2 = SearchProblem(rings, lay, actuators, tasks, load, req, objective, n_dirs=48,
                                  t_grid=(0.5, 1.0), seed=seed + 1, threads=threads,
                                  extra_rays=extra)
            x2, f2, ev2 = _compass(fine2.value, x, lay.lower_bounds, lay.upper_bounds,
                                   max_evals=int(SEARCH["polish_evals"] * max(budget, 0.2) ** 0.5 / 3),
                                   step0=0.01)
            claimed2 = {m: float(np.clip(fine2.terms(x2[None])[m]["scale"][0], 0.0, 1.0)) for m in MODULES}
            design2 = build_design(rings, lay, x2, actuators, tasks, load, req)
            reports2 = _verify_design(design2, req, load, claimed2)
            old_v = sum(module_value(r.verification.scale, float(r.checks_inv_min)) for r in reports.values())
            new_v = sum(module_value(r.verification.scale, float(r.checks_inv_min)) for r in reports2.values())
            repair = {"extra_rays": {m: len(e) for m, e in extra.items()}, "evals": ev2,
                      "verified_value_before": old_v, "verified_value_after": new_v}
            if new_v >= old_v:
                x, design, reports, claimed = x2, design2, reports2, claimed2
    metrics = {}
    prov_modules = {}
    for m, r in reports.items():
        metrics.update(r.metrics)
        prov_modules[m] = {"binding": r.verification.binding,
                           "claimed_scale": r.verification.claimed_scale,
                           "verification_failures": [
                               {"constraint": n, "worst_margin_SI": w, "pose": p.tolist()}
                               for n, w, p in r.verification.failures],
                           "diagnosis": r.diagnosis}
    cross = cross_module_check(design, {m: r.verification.scale for m, r in reports.items()}, req)
    metrics["cross.min_leg_leg_margin_m"] = cross["margin_m"]
    # catalogue suggestions for modules short of scale 1
    if suggest_actuators:
        for m, r in reports.items():
            if r.verification.scale < 1.0:
                if progress is not None:
                    progress("catalogue", 0, 1, float("nan"))
                prov_modules[m]["actuators_reaching_scale_1"] = suggest(
                    rings, m, actuators, tasks, load, req, lay_opt, objective, seed,
                    budget=min(0.2, budget), threads=threads, starts=[x])
    if baseline:
        base_reports = _verify_design(base_design, req, load,
                                      _fast_scales(base_design, req, load, seed))
        for m, r in base_reports.items():
            for k, v in r.metrics.items():
                metrics[f"baseline.{k}"] = v
            prov_modules[m]["baseline_binding"] = r.verification.binding
        metrics["baseline.cross.min_leg_leg_margin_m"] = cross_module_check(
            base_design, {m: r.verification.scale for m, r in base_reports.items()}, req)["margin_m"]
        for m in MODULES:
            for k in ("scale", "worst_inv_kappa", "gci", "min_force_capacity_N"):
                b = metrics[f"baseline.{m}.{k}"]
                metrics[f"ratio.{m}.{k}"] = metrics[f"{m}.{k}"] / b if b > 0 else float("inf")
            # the "at equal scale" comparison: the optimum's worst 1/kappa over the task
            # space at the baseline's verified scale (at scale 0, the centre pose), and whether
            # the baseline holds even that (a scale-0 baseline may violate a constraint at the
            # centre itself)
            rb = base_reports[m]
            s_b = rb.verification.scale
            ch = _checks_at_scale(design, m, req, load, s_b)
            k_opt = float(ch.inv_kappa.min())
            metrics[f"{m}.worst_inv_kappa_at_baseline_scale"] = k_opt
            metrics[f"baseline.{m}.feasible_at_its_scale"] = float(
                not (rb.verification.checks.margins < 0).any())
            kb = metrics[f"baseline.{m}.worst_inv_kappa"]
            metrics[f"ratio.{m}.worst_inv_kappa_at_equal_scale"] = k_opt / kb if kb > 0 else float("inf")
    metrics["optimise_time_s"] = time.perf_counter() - t_start
    provenance = {
        "stage": "anchors.optimise_anchors",
        "package": _package_version(),
        "objective": objective, "lambda": LAMBDA, "seed": seed, "budget": budget,
        "layout": dataclasses.asdict(lay_opt),
        "requirements": {"stroke_margin_m": req.stroke_margin, "bend_limit_rad": req.bend_limit,
                         "leg_margin_m": req.leg_margin, "torso_margin_m": req.torso_margin,
                         "band_margin_m": req.band_margin, "min_inv_kappa": req.min_inv_kappa,
                         "keepouts": [dataclasses.asdict(k) for k in req.keepouts],
                         "limits": dataclasses.asdict(req.limits),
                         "torso_model": torso_model_record(req)},
        "actuators": {m: a.name for m, a in actuators.items()},
        "design_vector": x.tolist(), "parameter_names": lay.names,
        "search": {"generations": int(res.nit), "evaluations": int(polish_info.get("evals", 0)) + int(polish_info["de_evals"]),
                   "de_best": -float(res.fun), "polish": polish_info, "repair": repair,
                   "history": [list(h) for h in history]},
        "modules": prov_modules,
        "cross_module": cross,
        "baseline": base_params,
        "rings_source": rings.source,
    }
    return dataclasses.replace(design, metrics=metrics, seed=seed, provenance=provenance)


def _module_checks(design: BraceDesign, m: str, req: Requirements, load: CorrectiveLoad,
                   q: np.ndarray):
    """Per-pose checks (``verify.PoseChecks``) of module m at displacements q (N, 6), by the
    engine, with the design's torso model and the ring bands in reach."""
    from .verify import check_poses
    rings = design.rings
    trunk = req.surface_distance or trunk_distance(rings)
    w = module_wrenches(rings, load)
    return check_poses(design.module(m), q, req, trunk, w[m], load.safety_factor, load.stiffness,
                       rings[MODULE_RINGS[m][0]].T_PR, bands=bands_near(rings, m, req.limits))


def _checks_at_scale(design: BraceDesign, m: str, req: Requirements, load: CorrectiveLoad,
                     scale: float):
    """:func:`_module_checks` on the verification's dense set (the same seed) at ``scale``."""
    return _module_checks(design, m, req, load, _claimed_poses(design.module(m), design.task(m), scale))


def cross_module_check(design: BraceDesign, scales: dict, req: Requirements,
                       n_dirs: int = 16, seed: int = 1) -> dict:
    """Clearance between the lower module's and the upper module's actuator bodies (they share
    the middle ring and move independently), by the engine
    (``kinematics.interference.cross_module_leg_distances``), over every pair of a lower and an
    upper pose: each module's task centre and boundary rays (``sample_task_space`` with
    ``n_dirs`` random directions, ~90 poses) at its verified scale ``scales[m]``. Margin = axis
    distance - (both body radii + ``req.leg_margin``), as within a module. Returns
    {"margin_m", "lower_pose", "upper_pose", "legs": (lower leg, upper leg), "pose_pairs"}."""
    from ..kinematics.interference import cross_module_leg_distances
    from ..kinematics.taskspace import displaced_pose, sample_task_space
    q = {}
    for m in MODULES:
        task = design.task(m)
        c = np.asarray(task.centre)
        unit = sample_task_space(task.scaled(task.scale), n_boundary=n_dirs, n_interior=0, seed=seed)
        q[m] = np.concatenate([c[None], c + (unit - c) * max(float(scales[m]), 0.0)])
    lo, up = design.module("lower"), design.module("upper")
    d, pair = cross_module_leg_distances(lo, up, displaced_pose(lo.T_home, q["lower"]),
                                         displaced_pose(up.T_home, q["upper"]))
    need = 0.5 * (lo.actuator.body_diameter + up.actuator.body_diameter) + req.leg_margin
    i, j = np.unravel_index(int(np.argmin(d)), d.shape)
    return {"margin_m": float(d[i, j] - need), "lower_pose": q["lower"][i].tolist(),
            "upper_pose": q["upper"][j].tolist(), "legs": [int(pair[i, j, 0]), int(pair[i, j, 1])],
            "pose_pairs": int(d.size)}


def _fast_scales(design: BraceDesign, req: Requirements, load: CorrectiveLoad, seed: int) -> dict:
    """The fast path's (fine pose set) scale estimate per module of a finished design, in [0, 1],
    used as the scale the dense verification starts from."""
    rings = design.rings
    trunk = req.surface_distance or trunk_distance(rings)
    w = module_wrenches(rings, load)
    out = {}
    for m in MODULES:
        g = design.module(m)
        prob = ModuleProblem(rings, m, g.actuator, design.task(m), w[m], req, trunk, load.stiffness,
                             n_dirs=48, t_grid=(0.5, 1.0), seed=seed + 1, search_margin=0.0
                             ).with_safety(load.safety_factor)
        t = objective_terms(prob, np.asarray(g.p_base)[None], np.asarray(g.p_platform)[None])
        out[m] = float(np.clip(t["scale"][0], 0.0, 1.0))
    return out


def _package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return f"brace-design {version('brace-design')}"
    except PackageNotFoundError:
        return "brace-design (not installed)"


def _verify_design(design: BraceDesign, req: Requirements, load: CorrectiveLoad,
                   claimed: dict) -> dict[str, ModuleReport]:
    rings = design.rings
    trunk = req.surface_distance or trunk_distance(rings)
    w = module_wrenches(rings, load)
    out = {}
    for m in MODULES:
        g = design.module(m)
        T_lo = rings[MODULE_RINGS[m][0]].T_PR
        bands = bands_near(rings, m, req.limits)
        v = verify_module(g, design.task(m), req, trunk, w[m], load.safety_factor, claimed[m],
                          load.stiffness, T_lo, bands=bands)
        rep = ModuleReport(m, v, module_metrics(g, v, load.safety_factor))
        if v.scale < 1.0:
            rep.diagnosis = diagnose(g, design.task(m), req, trunk, w[m], load, T_lo, bands)
        out[m] = rep
    return out


def suggest(rings, module, actuators, tasks, load, req, lay_opt, objective, seed, budget=0.5,
            threads=2, starts: list | None = None) -> list[dict]:
    """Catalogue actuators with which ``module`` reaches scale 1 (verified on the dense set):
    one short search per stroke/length family with its strongest gear, then every gear ratio of
    the family is checked on that layout. Returns [{name, scale}] for all tried, best first.
    starts: design vectors the searches start from (``optimise_anchors`` passes its optimum, so
    the design's own actuator family is never suggested below what the design reached; from a
    Sobol start alone the short search found scale 0 for the upper module where the design had
    0.6, with separate mounts on the example)."""
    fams: dict = {}
    for a in catalogue().values():
        fams.setdefault((a.closed_length, a.stroke, a.joint_extra, a.body_diameter), []).append(a)
    out = []
    for fam in fams.values():
        strongest = max(fam, key=lambda a: a.max_force)
        acts = dict(actuators)
        acts[module] = strongest
        try:
            check_spacing(rings, acts, req)
        except DesignError:
            out += [{"name": a.name, "scale": 0.0} for a in fam]
            continue
        lay = Layout(rings, lay_opt, req)
        x, *_ , fine = _run_search(rings, lay, acts, tasks, load, req, objective, seed, budget, threads,
                                   None, starts, True)
        for a in fam:
            acts2 = dict(acts)
            acts2[module] = a
            d = build_design(rings, lay, x, acts2, tasks, load, req)
            v = _verify_design(d, req, load, {m: 1.0 for m in MODULES})[module].verification
            out.append({"name": a.name, "scale": v.scale})
    out.sort(key=lambda r: -r["scale"])
    return out
