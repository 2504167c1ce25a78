"""What a design reaches, per axis and per prescribed mode ("lateral shift +-14 mm of +-20").

Along each ray ``centre +- t * extreme`` (``kinematics.taskspace.mode_rays``) the engine's checks
(``verify.check_poses``: stroke, bend, leg-leg, leg-torso, force, band and conditioning when
enforced) run on a grid of ``t`` in [0, 1]; the reach is the fraction up to the first failing
grid point, refined by bisection between it and the last passing one. A ray whose centre
already fails reaches 0. Reported: the + and - reach and their minimum (the symmetric reach).

Keys written into ``BraceDesign.metrics`` (see ``docs/prescription.md``):
``<module>.reach.<mode>`` (fraction of the prescribed amplitude, min of both signs),
``<module>.reach.<mode>.plus`` / ``.minus``, and per axis ``<module>.reach_axis.<x|y|z|rx|ry|rz>``
(the single-axis ray at the task space's semi-axis).
"""

from __future__ import annotations

import numpy as np

from ..kinematics.taskspace import mode_rays
from ..model import BraceDesign
from ..prescription import AXES
from ..results import metric_key, reach_axis_key, reach_key
from .requirements import MODULE_RINGS, Requirements, bands_near, module_wrenches, trunk_distance
from .verify import check_poses


def ray_reach(ok_fn, task, extremes: np.ndarray, n_grid: int = 33, n_bisect: int = 6) -> np.ndarray:
    """(2, M) reached fractions (+ then - sign) along M mode rays.

    ok_fn: (N, 6) displacements -> (N,) bool, True where every constraint holds. The grid of
    ``n_grid`` fractions finds the first failure; ``n_bisect`` halvings refine it (resolution
    1 / ((n_grid - 1) 2^n_bisect))."""
    E = np.atleast_2d(np.asarray(extremes, float))
    t = np.linspace(0.0, 1.0, n_grid)
    Q = mode_rays(task, E, t)                                      # (2, M, T, 6)
    ok = ok_fn(Q.reshape(-1, 6)).reshape(Q.shape[:3])
    first_bad = np.where(ok.all(2), n_grid, np.argmin(ok, axis=2))  # (2, M)
    lo = np.where(first_bad > 0, t[np.maximum(first_bad - 1, 0)], -1.0)
    hi = np.where(first_bad < n_grid, t[np.minimum(first_bad, n_grid - 1)], 1.0)
    done = (first_bad == n_grid) | (first_bad == 0)
    c = np.asarray(task.centre, float)
    sg = np.array([1.0, -1.0])[:, None, None]
    for _ in range(n_bisect):
        mid = 0.5 * (lo + hi)
        q = c + sg * mid[:, :, None] * E[None]
        okm = ok_fn(q.reshape(-1, 6)).reshape(mid.shape)
        lo = np.where(done, lo, np.where(okm, mid, lo))
        hi = np.where(done, hi, np.where(okm, hi, mid))
    return np.where(first_bad == n_grid, 1.0, np.maximum(lo, 0.0))


def module_ok_fn(design: BraceDesign, m: str, req: Requirements):
    """(N, 6) -> (N,) bool: module ``m`` of ``design`` passes every check at those poses."""
    rings = design.rings
    trunk = req.surface_distance or trunk_distance(rings)
    w = module_wrenches(rings, design.load)[m]
    g = design.module(m)
    T_lo = rings[MODULE_RINGS[m][0]].T_PR
    bands = bands_near(rings, m, req.limits_for((m,)))

    def ok(q):
        ch = check_poses(g, q, req, trunk, w, design.load.safety_factor, design.load.stiffness,
                         T_lo, bands=bands, details=False)
        return ~(ch.margins < 0).any(1)
    return ok


def design_reach(design: BraceDesign, prescription, req: Requirements) -> tuple[dict, dict]:
    """Per-mode and per-axis reach of both modules against ``prescription``.

    Returns (metrics {key: fraction}, lines {module: [plain-words line per mode, then the
    verified scale of the whole prescription when the design's metrics hold it]}), keys as in
    the module doc."""
    from ..prescription import MODE_WORDS, MODES
    metrics, lines = {}, {}
    for m in ("lower", "upper"):
        mp = prescription.module(m)
        task = design.task(m)
        ok = module_ok_fn(design, m, req)
        E = np.array([md.extreme for md in mp.modes]) if mp.modes else np.zeros((0, 6))
        s = np.asarray(task.semi_axes) * task.scale
        ax_idx = [i for i in range(6) if s[i] > 0]
        E_ax = np.array([np.eye(6)[i] * s[i] for i in ax_idx]).reshape(-1, 6)
        R = ray_reach(ok, task, np.concatenate([E, E_ax]))
        out = []
        for k, md in enumerate(mp.modes):
            r = float(R[:, k].min())
            metrics[reach_key(m, md.name)] = r
            metrics[reach_key(m, md.name, "plus")] = float(R[0, k])
            metrics[reach_key(m, md.name, "minus")] = float(R[1, k])
            units = MODES[md.name][1]
            got = " with ".join(f"+-{a * r:.{0 if u == 'mm' else 1}f} {u}" for a, u in zip(md.amplitude, units))
            want = " with ".join(f"+-{a:g} {u}" for a, u in zip(md.amplitude, units))
            out.append(f"{MODE_WORDS[md.name]} {got} of {want}" + ("" if r >= 1.0 else
                                                                  f" ({r:.0%})"))
        S = design.metrics.get(metric_key(m, "scale"))
        if S is not None:
            # the modes one at a time can all be reached while a combination inside the
            # prescribed task space is not: say so
            how = ("the prescription's ellipsoid" if task.kind == "ellipsoid" else
                   "blends of modes" if task.kind == "hull" else "the prescribed task space")
            out.append(f"all modes combined ({how}) {min(S, 1.0):.0%}")
        for j, i in enumerate(ax_idx):
            metrics[reach_axis_key(m, AXES[i])] = float(R[:, len(mp.modes) + j].min())
        lines[m] = out
    return metrics, lines
