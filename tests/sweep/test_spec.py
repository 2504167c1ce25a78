"""The spec: TOML round trip, units at the edge, case expansion (grid / random), case ids and
every bad-spec error (one line, names the field and the fix)."""

import math

import numpy as np
import pytest

from brace_design.sweep import SpecError, SweepSpec, count_cases, expand_cases
from brace_design.sweep.spec import STATURE_SD, Range, case_id
from brace_design.scans.synthetic import anthropometric_params


EXAMPLE = __import__("pathlib").Path(__file__).resolve().parents[2] / "examples" / "sweeps" / "example.toml"


def spec(text, tmp_path):
    from pathlib import Path
    p = Path(tmp_path)
    p.mkdir(parents=True, exist_ok=True)
    (p / "actuators.toml").write_text(_ACTUATORS)
    (p / "spec.toml").write_text(text)
    return SweepSpec.from_toml(p / "spec.toml")


_ACTUATORS = """
[actuator.too-long]
closed_length = 0.5
stroke = 0.05
max_force = 200.0
no_load_speed = 0.008
"""


def test_example_round_trip_and_units():
    s = SweepSpec.from_toml(EXAMPLE)
    again = SweepSpec.from_toml_text(s.to_toml())
    assert again == s and again.to_dict() == s.to_dict() and again.sha256 == s.sha256
    assert s.synthetic.lateral_shift_m == (-0.008,)
    assert s.synthetic.axial_rotation_rad == pytest.approx((np.deg2rad(5.0),))
    assert s.design.clearance_m == (0.005,)
    assert [c.case_id for c in again.cases()] == [c.case_id for c in s.cases()]


def test_ranges_round_trip_and_mm_conversion(tmp_path):
    s = spec('[patients.synthetic]\nage = {min = 12, max = 16, n = 3}\n'
             'stature_mm = {min = 1450, max = 1650, n = 2}\naxial_rotation_deg = [0, 7.5]\n'
             '[design]\nhole_pitch_mm = [0, 12.5]\n', tmp_path)
    assert s.synthetic.age == Range(12, 16, 3)
    assert s.synthetic.stature_m == Range(1.45, 1.65, 2)
    assert SweepSpec.from_toml_text(s.to_toml()) == s
    cases = s.cases()
    assert len(cases) == count_cases(s) == 3 * 2 * 2 * 2
    assert sorted({c.inputs["age_y"] for c in cases}) == [12.0, 14.0, 16.0]
    assert sorted({c.inputs["stature_m"] for c in cases}) == [1.45, 1.65]
    assert sorted({c.inputs["hole_pitch_m"] for c in cases}) == [0.0, 0.0125]
    assert sorted({round(c.inputs["axial_rotation_rad"], 12) for c in cases}) == \
        [0.0, round(np.deg2rad(7.5), 12)]


def test_grid_is_the_cartesian_product(tmp_path):
    s = spec('[patients.synthetic]\nage = [12, 15]\nsex = ["F", "M"]\n'
             '[design]\nactuator = ["L16-50-150", "L16-100-150"]\ntask_scale = [0.3, 0.6, 1.0]\n'
             '[optimiser]\nseeds = [0, 1]\n', tmp_path)
    cases = s.cases()
    assert len(cases) == 2 * 2 * 2 * 3 * 2 == count_cases(s)
    keys = {(c.inputs["age_y"], c.inputs["sex"], c.inputs["actuator"], c.inputs["task_scale"],
             c.inputs["seed"]) for c in cases}
    assert len(keys) == len(cases) and len({c.case_id for c in cases}) == len(cases)
    assert [c.index for c in cases] == list(range(len(cases)))
    # patients first, seeds last
    assert [c.inputs["seed"] for c in cases[:2]] == [0, 1]
    assert {c.inputs["age_y"] for c in cases[:len(cases) // 2]} == {12.0}


def test_random_sampling_counts_ranges_and_seeding(tmp_path):
    text = ('sampling = "random"\nn_samples = 25\nseed = {seed}\n[patients.synthetic]\n'
            'age = {{min = 11, max = 17}}\nstature_percentile = {{min = 5, max = 95}}\n'
            'girth_scale = [0.9, 1.0]\n[design]\ntask_scale = {{min = 0.2, max = 0.8}}\n')
    a = spec(text.format(seed=7), tmp_path / "a").cases()
    b = spec(text.format(seed=7), tmp_path / "b").cases()
    c = spec(text.format(seed=8), tmp_path / "c").cases()
    assert len(a) == 25  # continuous axes: no duplicate draws
    assert [x.case_id for x in a] == [x.case_id for x in b]
    assert {x.case_id for x in a}.isdisjoint({x.case_id for x in c})
    ages = [x.inputs["age_y"] for x in a]
    assert all(11 <= g <= 17 and g == int(g) for g in ages) and len(set(ages)) > 2
    assert all(0.2 <= x.inputs["task_scale"] <= 0.8 for x in a)
    assert all(5 <= x.inputs["stature_percentile"] <= 95 for x in a)
    assert {x.inputs["girth_scale"] for x in a} == {0.9, 1.0}
    # the same draws as numpy's generator gives, axis by axis (age, sex, percentile, girth, ...)
    rng = np.random.default_rng(7)
    assert a[0].inputs["age_y"] == rng.integers(11, 18)


def test_random_duplicates_are_merged(tmp_path):
    s = spec('sampling = "random"\nn_samples = 60\n[patients.synthetic]\nage = [12, 15]\n'
             '[design]\ntask_scale = [0.3, 0.6]\n', tmp_path)
    cases = s.cases()
    assert len(cases) == 4  # 60 draws over 4 distinct points
    assert len({c.case_id for c in cases}) == 4


def test_case_ids_depend_on_inputs_not_on_position(tmp_path, H):
    SPEC, ACTUATORS, write_spec = H.SPEC, H.ACTUATORS, H.write_spec
    a = spec(SPEC, tmp_path / "a").cases()
    b = spec(SPEC.replace("task_scale = [0.3]", "task_scale = [0.6, 0.3]"), tmp_path / "b").cases()
    ids_a = {c.case_id for c in a}
    assert ids_a < {c.case_id for c in b}
    c = spec(SPEC.replace("budget = 0.02", "budget = 0.03"), tmp_path / "c").cases()
    assert ids_a.isdisjoint({x.case_id for x in c})
    # an edited actuator datasheet is a different case even under the same name
    d = SweepSpec.from_toml(write_spec(tmp_path / "d", SPEC,
                                       ACTUATORS.replace("max_force = 200.0", "max_force = 150.0")))
    d_ids = {x.case_id for x in d.cases()}
    assert len(d_ids & ids_a) == 2  # the catalogue actuator's cases are unchanged
    # the id is the hash of the inputs: recomputing it gives the same value
    assert all(case_id(x.inputs, x.run) == x.case_id for x in a)
    # the torso model is an input: "rings" and "scan" are other cases; the default ("auto") is
    # the scan for a synthetic patient, so it is the same case as an explicit "scan"
    assert {x.inputs["torso_model"] for x in a} == {"scan"}
    ids = {}
    for m in ("rings", "scan"):
        t = SPEC.replace("task_scale = [0.3]", f'task_scale = [0.3]\ntorso_model = ["{m}"]')
        ids[m] = {x.case_id for x in spec(t, tmp_path / m).cases()}
    assert ids["scan"] == ids_a and ids["rings"].isdisjoint(ids_a)
    both = SPEC.replace("task_scale = [0.3]", 'task_scale = [0.3]\ntorso_model = ["auto", "scan", "rings"]')
    assert len(spec(both, tmp_path / "both").cases()) == 2 * len(a)   # auto = scan merged


def test_file_inputs_are_hashed_by_content(tmp_path):
    r = tmp_path / "rings.json"
    r.write_text("{}")
    text = '[patients.files]\nrings = ["rings.json"]\n'
    a = spec(text, tmp_path).cases()
    r.write_text('{"x": 1}')
    b = spec(text, tmp_path).cases()
    assert a[0].case_id != b[0].case_id
    assert a[0].inputs["patient_file"] == str(r.resolve())
    assert math.isnan(a[0].inputs["clearance_m"])  # rings.json keeps its own clearance


def test_stature_percentile():
    from brace_design.sweep.spec import synthetic_stature
    med = anthropometric_params(13, "M").stature
    assert synthetic_stature(13, "M", None, None) == (med, 50.0)
    s90, p = synthetic_stature(13, "M", None, 90.0)
    assert p == 90.0 and s90 == pytest.approx(med + 1.2815516 * STATURE_SD["M"], abs=1e-6)
    s, p = synthetic_stature(13, "M", 1.5, None)
    assert s == 1.5 and math.isnan(p)


BAD = [
    ('[patients.synthetic]\nstature_m = [1.5]\n', "unknown key patients.synthetic.stature_m",
     "stature_mm"),
    ('[patients.synthetic]\nage = [25]\n', "patients.synthetic.age = 25", "10..18 or 'adult'"),
    ('[patients.synthetic]\nsex = ["X"]\n', "patients.synthetic.sex = 'X'", "'F', 'M'"),
    ('[patients.synthetic]\nstature_mm = [1500]\nstature_percentile = [50]\n', "both stature_mm",
     "keep one"),
    ('[patients.synthetic]\nstature_mm = [500]\n', "stature_mm = 500", "1000..2200 mm"),
    ('[patients.synthetic]\nage = {min = 12, max = 15}\n', "range without n", "n = .."),
    ('sampling = "random"\n[patients.synthetic]\nage = [12]\n', "needs n_samples", "n_samples"),
    ('n_samples = 3\n[patients.synthetic]\nage = [12]\n', "n_samples is for sampling = 'random'",
     "remove it"),
    ('sampling = "sobol"\n[patients.synthetic]\n', "sampling = 'sobol'", "'grid', 'random'"),
    ('[patients.synthetic]\n[design]\nactuator = ["L99"]\n', "design.actuator = 'L99'",
     "L16-50-150"),
    ('[patients.synthetic]\n[design]\nactuators_file = "nope.toml"\n', "no such file",
     "fix the path"),
    ('[patients.synthetic]\n[design]\ntask_scale = []\n', "design.task_scale is an empty list",
     "at least one"),
    ('[patients.synthetic]\n[design]\ntask_scale = [0.3, 0.3]\n', "lists a value twice",
     "remove the duplicate"),
    ('[patients.synthetic]\n[design]\ntask_scale = [0]\n', "design.task_scale = 0", "0.001..5"),
    ('[patients.synthetic]\n[optimiser]\nbudget = -1\n', "optimiser.budget = -1", "a number"),
    ('[patients.synthetic]\n[optimiser]\nobjective = "max"\n', "optimiser.objective = 'max'",
     "'lex', 'gci', 'force'"),
    ('[patients.synthetic]\n[optimiser]\npolish = [true, false]\n', "optimiser.polish takes one "
     "value", "true or false"),
    ('[patients.synthetic]\nage = {min = 10, max = 18, n = 9}\nstature_mm = {min = 1400, '
     'max = 1800, n = 100}\ngirth_scale = {min = 0.8, max = 1.2, n = 100}\n[optimiser]\n'
     'seeds = {min = 0, max = 99, n = 100}\n', "expands to 9000000 cases", "sampling = 'random'"),
    ('name = "x"\n', "no patients", "[patients.synthetic]"),
    ('[patients]\nscan = ["a.ply"]\n', "unknown key patients.scan", "[patients.files]"),
    ('sampling = "random"\nn_samples = 2\n[patients.synthetic]\n[patients.files]\n'
     'rings = ["actuators.toml"]\n', "not both", "two sweeps"),
    ('[patients.synthetic\n', "not valid TOML", "fix the syntax"),
    ('[design]\nhole_pitch_mm = ["5"]\n', "design.hole_pitch_mm = '5'", "0..200 mm"),
]


@pytest.mark.parametrize("text,what,fix", BAD, ids=[b[1][:40] for b in BAD])
def test_bad_spec_errors_name_the_field_and_the_fix(text, what, fix, tmp_path):
    with pytest.raises(SpecError) as e:
        spec(text, tmp_path)
    msg = str(e.value)
    assert what in msg and fix in msg, msg
    assert "\n" not in msg


def test_expand_cases_matches_count(tiny_spec):
    assert len(expand_cases(tiny_spec)) == count_cases(tiny_spec) == 4


def test_specs_built_in_python_are_checked_and_normalised(tmp_path):
    from brace_design.sweep import DesignSpace, OptimiserOptions, SyntheticPatients, load_spec
    s = SweepSpec(synthetic=SyntheticPatients(age=[12, 15], stature_m=1.5),
                  design=DesignSpace(task_scale=0.3, hole_pitch_m=[0.0, 0.01]),
                  optimiser=OptimiserOptions(budget=0.05, seeds=0))
    v = load_spec(s)
    assert v.synthetic.age == (12, 15) and v.synthetic.stature_m == (1.5,)
    assert v.design.task_scale == (0.3,) and v.design.hole_pitch_m == (0.0, 0.01)
    assert v.optimiser.seeds == (0,) and len(v.cases()) == 4
    with pytest.raises(SpecError, match="design.task_scale = -1"):
        load_spec(SweepSpec(synthetic=SyntheticPatients(), design=DesignSpace(task_scale=(-1.0,))))
    with pytest.raises(SpecError, match="no patients"):
        load_spec(SweepSpec())
