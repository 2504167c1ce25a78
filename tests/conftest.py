"""Suite-wide hooks: the per-test times file, a kit shared by the sim and viewer tests, an
``xdist_group`` per test folder, and the ``--dist loadfile`` scheduler of ``make test``.

``--dist loadgroup`` does not group with pytest 9.2 and pytest-xdist 3.8 (xdist writes the group
into a node-id attribute pytest no longer reads), so ``make test`` runs ``--dist loadfile`` with
:class:`HeaviestFirst`: the files that share a session fixture go to one worker together, and
the heaviest units start first so both workers stay busy to the end."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

_ROOT = Path(__file__).parent

#: files sharing an expensive session fixture: one work unit, so the fixture is built once
#: (sweep: the tiny local sweep ``local_run``; parts: the printed variants of
#: ``tests/parts/conftest.py``, ~6-12 s each; the sim and viewer kit ``baseline_parts`` below)
SHARED_UNITS = {
    "tests/sweep/test_run.py": "tests/sweep [local_run]",
    "tests/sweep/test_cli_sweep.py": "tests/sweep [local_run]",
    "tests/sweep/test_resume.py": "tests/sweep [local_run]",
    "tests/parts/test_parts.py": "tests/parts [variants]",
    "tests/parts/test_export_check.py": "tests/parts [variants]",
    "tests/parts/test_kit.py": "tests/parts [variants]",
    "tests/parts/test_actuator_body.py": "tests/parts [variants]",
    "tests/sim/test_dynamics.py": "tests [baseline_parts]",
    "tests/viewer/test_load.py": "tests [baseline_parts]",
}

#: rough cost (CPU s on 2 cores) of the heaviest work units, heaviest first. Only the order in
#: which workers take units depends on it: a stale figure costs balance, never a test.
#: Re-measure with ``pytest -n 2 --dist loadfile --durations=40``.
UNIT_COST = {
    "tests/test_pipeline.py": 130,
    "tests/sweep [local_run]": 95,
    "tests/parts [variants]": 85,
    "tests/anchors/test_optimise.py": 70,
    "tests/sweep/test_distributed.py": 40,
    "tests/viewer/test_torso_agreement.py": 25,
    "tests/browser/test_viewer.py": 20,        # chromium's own processes: wall, not this CPU
    "tests/anchors/test_wide.py": 17,
    "tests/sweep/test_population.py": 17,
    "tests/scans/test_load.py": 13,
    "tests/fitting/test_rings.py": 12,
    "tests [baseline_parts]": 25,
}


def _unit_of(nodeid: str) -> str:
    path = nodeid.split("::", 1)[0]
    return SHARED_UNITS.get(path, path)


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config, log):
    """``--dist loadfile``: :class:`HeaviestFirst` (other modes: xdist's own)."""
    if config.getvalue("dist") != "loadfile":
        return None
    from xdist.scheduler import LoadFileScheduling     # here: the suite also runs without xdist

    class HeaviestFirst(LoadFileScheduling):
        """Whole files per worker as ``loadfile`` (module fixtures built once), the files of
        :data:`SHARED_UNITS` as one unit, and the next unit handed out is the costliest left
        (:data:`UNIT_COST`; then xdist's order, most tests first)."""

        def _split_scope(self, nodeid: str) -> str:
            return _unit_of(nodeid)

        def _assign_work_unit(self, node) -> None:
            heaviest = max(self.workqueue, key=lambda unit: UNIT_COST.get(unit, 0))
            self.workqueue.move_to_end(heaviest, last=False)
            super()._assign_work_unit(node)

    return HeaviestFirst(config, log)


@pytest.hookimpl(tryfirst=True)    # before xdist's own hook reads the groups into the node ids
def pytest_collection_modifyitems(config, items):
    for item in items:
        rel = Path(str(item.fspath)).relative_to(_ROOT)
        group = rel.parts[0] if len(rel.parts) > 1 else rel.stem
        item.add_marker(pytest.mark.xdist_group(group))


#: snippets that compile each numba kernel family of the package (its on-disk cache)
_WARM = {
    "anchors/kernel.py": (
        "import numpy as np\n"
        "from brace_design.actuators import get_actuator\n"
        "from brace_design.anchors.fast import ModuleProblem\n"
        "from brace_design.anchors.requirements import (Requirements, module_wrenches,\n"
        "                                               trunk_distance)\n"
        "from brace_design.examples import girl_158_rings\n"
        "from brace_design.model import CorrectiveLoad, TaskSpace\n"
        "r = girl_158_rings()\n"
        "p = ModuleProblem(r, 'lower', get_actuator('L16-50-150'), TaskSpace(scale=0.3),\n"
        "                  module_wrenches(r, CorrectiveLoad())['lower'], Requirements(),\n"
        "                  trunk_distance(r))\n"
        "A = np.zeros((1, 6, 3)); A[0, :, 0] = np.linspace(-.1, .1, 6)\n"
        "p._raw_kernel(A, A.copy())\n"),
    "kinematics/fk_kernel.py": (
        "from brace_design.anchors.baseline import symmetric_design\n"
        "from brace_design.examples import girl_158_rings\n"
        "from brace_design.kinematics.fk import forward_kinematics\n"
        "from brace_design.kinematics.stewart import leg_state\n"
        "g = symmetric_design(girl_158_rings()).lower\n"
        "L = leg_state(g.p_base, g.p_platform, g.T_home).L\n"
        "forward_kinematics(g.p_base, g.p_platform, L[None], g.T_home)\n"),
}


def _kernels_to_compile() -> list[str]:
    """The kernel sources of :data:`_WARM` whose numba cache index is missing or older than the
    source (a fresh checkout: the cache lives in ``__pycache__`` beside each source)."""
    out = []
    pkg = _ROOT.parent / "brace_design"
    for rel in _WARM:
        src = pkg / rel
        idx = list((src.parent / "__pycache__").glob(f"{src.stem}.*.nbi"))
        if not idx or max(p.stat().st_mtime for p in idx) < src.stat().st_mtime:
            out.append(rel)
    return out


def _compile_kernels_once() -> None:
    """Under ``-n N``, before the workers start: compile the numba kernels a fresh checkout has
    not cached, one process per kernel family at once (~11 s and ~8 s of CPU), so the workers
    load them instead of each compiling both (measured on 2 cores: ~19 s per worker)."""
    todo = _kernels_to_compile()
    if not todo:
        return
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(_ROOT.parent), *filter(None, [os.environ.get("PYTHONPATH")])])}
    procs = [subprocess.Popen([sys.executable, "-c", _WARM[rel]], env=env) for rel in todo]
    for p in procs:
        p.wait()        # a failure here is left for the tests to report


_TIMES: dict = {"path": None}


def pytest_configure(config):
    # under xdist the controller sees every worker's reports again: only the runner writes
    parallel_controller = bool(getattr(config.option, "numprocesses", None)) and \
        not os.environ.get("PYTEST_XDIST_WORKER")
    _TIMES["path"] = None if parallel_controller else os.environ.get("BRACE_DESIGN_TEST_TIMES")
    if parallel_controller:
        _compile_kernels_once()


def pytest_runtest_logreport(report):
    """With BRACE_DESIGN_TEST_TIMES=FILE, append ``seconds<TAB>phase<TAB>test`` per test phase as
    it finishes (``--durations`` prints only at the end of a run)."""
    path = _TIMES["path"]
    if path:
        with open(path, "a") as f:
            f.write(f"{report.duration:.2f}\t{report.when}\t{report.nodeid}\n")


@pytest.fixture(scope="session")
def baseline_parts():
    """(design, PartSet): the symmetric baseline on the 1.58 m girl's rings and its printed parts,
    built once with every print check on (the parts stage's kit for the sim and viewer tests)."""
    from brace_design.anchors.baseline import symmetric_design
    from brace_design.examples import girl_158_rings
    from brace_design.parts import build_parts

    design = symmetric_design(girl_158_rings())
    return design, build_parts(design)

