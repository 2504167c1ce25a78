"""The search objective's per-module value (one formula for the search, the baseline grid, the
screen and the ranking of searched designs)."""
import numpy as np


def test_module_value_is_the_search_objective_per_module():
    """objective.module_value against the formula written out by hand, for arrays and scalars:
    S + 0.02 (1/kappa + [S >= 1]) with S capped at 1, the scale alone at scale 0."""
    from brace_design.anchors.objective import LAMBDA, module_value
    S = np.array([0.0, 0.3, 1.0, 1.4])
    k = np.array([0.5, 0.2, 0.1, 0.3])
    want = [0.0, 0.3 + LAMBDA * 0.2, 1.0 + LAMBDA * 1.1, 1.0 + LAMBDA * 1.3]
    np.testing.assert_allclose(module_value(S, k), want, rtol=0, atol=1e-15)
    assert isinstance(module_value(0.3, 0.2), float) and module_value(0.3, 0.2) == want[1]
    assert LAMBDA == 0.02
