"""Shared sweep fixtures: one tiny spec (2 ok cases, 2 failing ones), run once locally and once on
Dask, reused by the tests (each ok case costs ~10 s of CPU even at budget 0.02)."""

import shutil
from pathlib import Path

import pytest

from brace_design.sweep import SweepSpec, run_sweep

ACTUATORS = """
[actuator.too-long]   # 500 mm closed: cannot span rings ~0.13 m apart whatever the layout
closed_length = 0.5
stroke = 0.05
max_force = 200.0
no_load_speed = 0.008
"""

SPEC = """
name = "tiny"
[patients.synthetic]
age = [15]
sex = ["F"]
stature_mm = [1580]
girth_scale = [0.92]
[design]
actuator = ["L16-50-150", "too-long"]
actuators_file = "actuators.toml"
task_scale = [0.3]
[optimiser]
budget = 0.02
polish = false
seeds = [0, 1]
[output]
batch_size = 3
"""

#: columns that legitimately differ between runs of the same case
VOLATILE = {"rings_cached", "time_scan_s", "time_fit_s", "time_torso_s", "time_optimise_s",
            "time_total_s", "time_cpu_s",
            "worker", "finished_utc", "run_id", "batch"}


def write_spec(folder: Path, text: str = SPEC, actuators: str = ACTUATORS) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "actuators.toml").write_text(actuators)
    p = folder / "spec.toml"
    p.write_text(text)
    return p


def stable_rows(table) -> dict:
    """{case_id: {column: value}} without the volatile columns (NaN made comparable)."""
    import math
    out = {}
    for r in table.to_pylist():
        out[r["case_id"]] = {k: ("nan" if isinstance(v, float) and math.isnan(v) else v)
                             for k, v in r.items() if k not in VOLATILE}
    return out


@pytest.fixture(scope="session")
def tiny_spec_path(tmp_path_factory) -> Path:
    return write_spec(tmp_path_factory.mktemp("spec"))


@pytest.fixture(scope="session")
def tiny_spec(tiny_spec_path) -> SweepSpec:
    return SweepSpec.from_toml(tiny_spec_path)


@pytest.fixture(scope="session")
def local_run(tiny_spec, tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "out"
    seen = []
    summary = run_sweep(tiny_spec, out, executor="local", workers=2,
                        progress=lambda d, t, row: seen.append((d, t, row and row["case_id"])))
    return out, summary, seen


@pytest.fixture(scope="session")
def dask_run(tiny_spec, tmp_path_factory):
    out = tmp_path_factory.mktemp("dask") / "out"
    summary = run_sweep(tiny_spec, out, executor="dask", address="local-cluster", workers=2,
                        save_designs=True)
    return out, summary


@pytest.fixture()
def local_copy(local_run, tmp_path):
    dst = tmp_path / "copy"
    shutil.copytree(local_run[0], dst)
    return dst


@pytest.fixture(scope="session")
def H():
    """The helpers above for the test modules (--import-mode=importlib: conftest is not
    importable by name)."""
    from types import SimpleNamespace
    return SimpleNamespace(SPEC=SPEC, ACTUATORS=ACTUATORS, VOLATILE=VOLATILE,
                           write_spec=write_spec, stable_rows=stable_rows)
