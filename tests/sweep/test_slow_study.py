"""A longer study (slow): random synthetic patients on the local pool; the rings follow the
patients' stature (the generator places the landmarks at fractions of stature)."""

import numpy as np
import pytest

from brace_design.sweep import SweepSpec, load_results, run_sweep, to_numpy


@pytest.mark.slow
def test_random_patients_study(tmp_path):
    spec = SweepSpec.from_toml_text("""
name = "slow-study"
sampling = "random"
n_samples = 6
seed = 3
[patients.synthetic]
age = {min = 12, max = 17}
sex = ["F", "M"]
stature_percentile = {min = 5, max = 95}
girth_scale = {min = 0.85, max = 1.05}
[design]
actuator = ["L16-50-150", "L16-100-150"]
task_scale = [0.3]
[optimiser]
budget = 0.1
""")
    s = run_sweep(spec, tmp_path / "out", workers=2)
    assert s.n_run == 6 and s.n_error == 0
    a = to_numpy(load_results(tmp_path / "out"))
    st = a["stature_m"]
    # pelvic -> mid ring spacing is a fixed fraction of stature in the generator (+- the fit)
    frac = a["rings.mid.z_m"] / st
    assert np.ptp(frac) < 0.01 and np.corrcoef(st, a["rings.mid.z_m"])[0, 1] > 0.9
    ok = a["status"] == "ok"
    assert np.all((a["min_scale"][ok] >= 0) & (a["min_scale"][ok] <= 1))
