"""A search focused on one module: it moves only that module's joints, and a held module's terms
are the ones a full evaluation gives."""
import numpy as np
import pytest

from brace_design.actuators import get_actuator
from brace_design.anchors.baseline import symmetric_design
from brace_design.anchors.grid import _encode_design
from brace_design.anchors.layout import Layout, LayoutOptions
from brace_design.anchors.objective import SearchProblem
from brace_design.anchors.optimise import optimise_anchors
from brace_design.anchors.pattern import _run_search, focus_columns
from brace_design.anchors.problem import AnchorProblem
from brace_design.anchors.requirements import RingSurrogate, Requirements
from brace_design.errors import DesignError
from brace_design.model import CorrectiveLoad, TaskSpace

from .planted import circle_rings

RINGS = circle_rings()
# the 60 mm cylinder of planted.thin_trunk, as the ring surrogate the compiled kernel reads
TRUNK = RingSurrogate(zs=np.array([0.0, 0.17, 0.34]), cx=np.zeros(3), cy=np.zeros(3),
                      aa=np.full(3, 0.06), bb=np.full(3, 0.06))
REQ = Requirements(keepouts=(), surface_distance=TRUNK, band_margin=None)
TASK = TaskSpace(scale=0.5)


def test_module_columns_partition_separate_mounts_and_share_shared_ones():
    sep = Layout(RINGS, LayoutOptions(shared_mid=False), REQ)
    lo, up = sep.module_columns("lower"), sep.module_columns("upper")
    assert not np.intersect1d(lo, up).size
    assert sorted(np.concatenate([lo, up])) == list(range(sep.dim))
    cols, held = focus_columns(sep, "upper")
    assert np.array_equal(cols, up) and held == ("lower",)
    shared = Layout(RINGS, LayoutOptions(shared_mid=True), REQ)
    both = np.intersect1d(shared.module_columns("lower"), shared.module_columns("upper"))
    names = [shared.names[i] for i in both]
    assert names and all("mid" in n for n in names)      # the shared middle mounts only
    assert focus_columns(shared, "upper")[1] == ()       # nothing can be held


def test_held_module_gives_the_full_evaluation():
    """Candidates that move only the upper module's columns: the held evaluation (lower module
    computed once) equals the full one, term by term."""
    lay = Layout(RINGS, LayoutOptions(shared_mid=False), REQ)
    act = get_actuator("L16-50-150")
    x0 = _encode_design(lay, symmetric_design(RINGS, act))
    rng = np.random.default_rng(4)
    up = lay.module_columns("upper")
    X = np.repeat(x0[None], 6, axis=0)
    X[:, up] += rng.normal(0, 0.03, (6, len(up))) * (lay.upper_bounds - lay.lower_bounds)[up]
    X = np.clip(X, lay.lower_bounds, lay.upper_bounds)
    args = (RINGS, lay, {"lower": act, "upper": act}, {"lower": TASK, "upper": TASK},
            CorrectiveLoad(), REQ, "lex")
    full = SearchProblem(*args).terms(X)
    held = SearchProblem(*args).hold("lower", x0).terms(X)
    for m in ("lower", "upper"):
        for k in full[m]:
            assert np.allclose(full[m][k], held[m][k], equal_nan=True), (m, k)
    assert np.allclose(SearchProblem(*args).value(X), SearchProblem(*args).hold("lower", x0).value(X))


def test_focused_search_moves_only_its_module():
    """The search focused on the upper module keeps every lower-module column of its start and
    does not lose fast-path objective against it."""
    act = get_actuator("L16-50-150")
    lay = Layout(RINGS, LayoutOptions(shared_mid=False), REQ)
    x0 = _encode_design(lay, symmetric_design(RINGS, act))
    problem = AnchorProblem(RINGS, lay, {"lower": act, "upper": act}, {"lower": TASK, "upper": TASK},
                            CorrectiveLoad(), REQ, seed=1)
    x, *_, fine = _run_search(problem, 0.02, None, [x0], False, focus="upper")
    lo = lay.module_columns("lower")
    assert x.shape == x0.shape and np.array_equal(x[lo], x0[lo])
    assert not np.allclose(x, x0)
    prob = problem.search()
    assert prob.value(x[None])[0] <= prob.value(x0[None])[0] + 1e-9


def test_focus_needs_a_module_and_a_start():
    with pytest.raises(DesignError, match="focus"):
        optimise_anchors(RINGS, "L16-50-150", TASK, requirements=REQ, focus="upper")
    with pytest.raises(DesignError, match="focus"):
        optimise_anchors(RINGS, "L16-50-150", TASK, requirements=REQ, focus="middle", starts=[np.zeros(3)])
