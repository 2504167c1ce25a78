"""The search objective of the anchor placement: design vectors -> both modules' value.

Objective (maximised, per module, summed over both): ``v = S + lam * (T + [S >= 1])`` where S is
the largest feasible task-space scale (capped at 1; negative = the task centre itself violates a
constraint, by that normalised amount) and T the selected secondary term over the task space at
scale S: ``"lex"`` worst-case 1/kappa(J_h) (default), ``"gci"`` mean 1/kappa (global conditioning
index), ``"force"`` weakest-direction force capacity / max_force. The bonus ``[S >= 1]`` makes any
design reaching scale 1 beat any design that does not, so at scale 1 the order is exactly
lexicographic; below it ``lam`` (0.02) trades at most 2% of scale for conditioning, which lets the
search see both. Constraints are handled inside S (a pose that violates any constraint is outside
the feasible scale); layout rules (keep-outs, joint gaps) hold by construction and mount spacing
enters as a negative S, as do, when the search is given the printed mounts' rules
(``mount_rules.MountRules``), the rules of :data:`SEARCH_RULE_COLUMNS` with the joint axes at
the home pose (``Layout.mount_rule_margin``).
"""

from __future__ import annotations

import numpy as np

from ..model import CorrectiveLoad
from .fast import CrossProblem, ModuleProblem, evaluate_chunked, objective_terms
from .layout import Layout
from .requirements import Requirements, module_wrenches, trunk_distance

OBJECTIVES = ("lex", "gci", "force")
LAMBDA = 0.02
_SECOND = {"lex": "worst_inv_kappa", "gci": "gci", "force": "force_cap"}
MODULES = ("lower", "upper")
#: the printed mounts' rules a search given ``rules`` enforces: the clash between the clevises
#: of a shared middle mount (``mount_rules`` ``joint_clash``, with the legs' home axes), the rule
#: the searched designs broke (on the example both shared-mount runs clashed by 3.1-3.9 mm, on
#: a synthetic 12-year-old 2 of 5). The other axis rules (``mount_rules.SEARCH_COLUMNS``: the
#: tilted clevis' standoff, the web's room) broke on none of the designs recorded and cost
#: 2-3 ms per candidate; ``bolts`` needs a search over bolt positions (~5 ms per mount).
#: ``mount_rules.export_check`` checks every finished design against all of them.
SEARCH_RULE_COLUMNS = ("joint_clash",)


class SearchProblem:
    """Both modules' fast-path problems plus the layout; maps design vectors to the objective."""

    def __init__(self, rings, layout: Layout, actuators: dict, tasks: dict, load: CorrectiveLoad,
                 req: Requirements, objective: str, n_dirs: int = 16, t_grid=(1.0,), seed: int = 0,
                 threads: int = 1, chunk: int = 32, extra_rays: dict | None = None,
                 rules=None):
        self.layout, self.objective, self.threads, self.chunk = layout, objective, threads, chunk
        self.rules = rules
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
        self.held: dict = {}

    def hold(self, module: str, x: np.ndarray) -> "SearchProblem":
        """Evaluate ``module`` once at design vector ``x`` (D,) and reuse its terms for every
        later candidate (returns self). Only valid while the candidates leave that module's
        joints where ``x`` has them, as a search over the other module's own columns
        (``Layout.module_columns``, separate middle mounts) does."""
        dec = self.layout.decode(np.asarray(x, float)[None])
        A, B = dec.anchors[module]
        self.held[module] = objective_terms(self.probs[module], A, B)
        return self

    def _raw_terms(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
        """(P, D) -> (mount spacing and rule margin (P,) m, cross-module scale factor (P,)
        (``fast.CrossProblem.scale_factor``; 1 with shared middle mounts), {module: fast-path
        terms (P,)})."""
        X = np.atleast_2d(X)
        dec = self.layout.decode(X)
        out = {}
        for m, prob in self.probs.items():
            if m in self.held:      # a module the search does not move (see hold)
                out[m] = {k: np.repeat(v, len(X)) for k, v in self.held[m].items()}
                continue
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
        margin = self.layout.spacing_margin(dec)
        if self.rules is not None:
            margin = np.minimum(margin, self.layout.mount_rule_margin(dec, self.rules,
                                                                      SEARCH_RULE_COLUMNS))
        return margin, cross, out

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
            sec = np.nan_to_num(t[_SECOND[self.objective]], nan=0.0, posinf=0.0)
            tot = tot + module_value(t["scale"], sec)
        return -tot


def module_value(S, sec):
    """One module's objective value: ``S + LAMBDA * (sec + [S >= 1])`` with the scale S capped at
    1 and ``sec`` the second criterion (worst 1/kappa for ``lex``); a module at scale 0 is worth
    its scale alone (its conditioning at the centre pose says nothing about reach). Arrays
    broadcast; scalars give a float. The search, the screen and the ranking of searched
    designs all use this one formula."""
    S = np.minimum(S, 1.0)
    v = np.where(S > 0, S + LAMBDA * (sec + (S >= 1.0)), S)
    return float(v) if np.ndim(v) == 0 else v
