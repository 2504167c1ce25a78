"""The baseline grid: the classic symmetric 6-6 layout tuned by grid search for the same
objective (the fair baseline), and the best layouts of distinct joint-height families as starts
of the search."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..model import BraceDesign, CorrectiveLoad, RingSet
from .baseline import symmetric_design
from .fast import ModuleProblem, objective_terms
from .layout import Layout
from .objective import _SECOND, MODULES, module_value
from .requirements import MODULE_RINGS, Requirements, module_wrenches, trunk_distance


def _baseline_grid(rings: RingSet, actuators: dict, tasks: dict, load: CorrectiveLoad,
                   req: Requirements, objective: str = "lex", seed: int = 0):
    """The classic symmetric 6-6 layouts of the baseline grid (pair separation 4-56 deg x joint
    heights, standoff 12 mm) and their fast-path objective values: (candidates, designs, values),
    candidates as (separation, dz_pelvic, dz_mid_lower, dz_mid_upper, dz_upper) (rad, m)."""
    # the middle ring's joints keep to both modules' mount limits (a shared mount holds both;
    # on separate mounts this is the stricter, still valid, choice)
    lim = req.limits_for(MODULES)
    trunk = req.surface_distance or trunk_distance(rings)
    w = module_wrenches(rings, load)
    probs = {m: ModuleProblem(rings, m, actuators[m], tasks[m], w[m], req, trunk, load.stiffness,
                              seed=seed).with_safety(load.safety_factor) for m in MODULES}
    Hp = rings.pelvic.band_width / 2 + req.limits_for(("lower",)).dz_reach
    Hm = rings.mid.band_width / 2 + lim.dz_reach
    Hu = rings.upper.band_width / 2 + req.limits_for(("upper",)).dz_reach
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
        vals += module_value(t["scale"], sec)
    return cands, designs, vals


def _finish_baseline(rings, actuators, tasks, load, req, cand) -> BraceDesign:
    sep, dzp, dzml, dzmu, dzu = cand
    lim = req.limits_for(MODULES)
    stand = float(np.clip(0.012, lim.standoff_min, lim.standoff_max))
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
