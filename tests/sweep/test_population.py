"""`brace-design population`: a tiny population end to end through the CLI (draws recorded and
re-derived from the anthropometry by hand, one row per patient x design, the HTML summary's
answer and plots, --resume runs nothing more), and the summary's counting on hand-made rows."""

import json
import math

import pyarrow.parquet as pq
import pytest
from scipy.stats import norm
from typer.testing import CliRunner

from brace_design import cli
from brace_design.cli import app
from brace_design.errors import BraceDesignError
from brace_design.population import (BMI_LOG_SD, PopulationOptions, best_per_patient,
                                     binding_counts, share_met)
from brace_design.scans.synthetic import anthropometric_params
from brace_design.sweep.spec import STATURE_SD

ARGS = ["--n", "2", "--seed", "7", "--actuator", "L16-50-150", "--search", "fixed",
        "--budget", "0.0001", "--no-polish", "--max-shift", "10", "--max-rotation", "5", "--workers", "2", "-q"]


@pytest.fixture(scope="module")
def population(tmp_path_factory):
    out = tmp_path_factory.mktemp("pop") / "out"
    r = CliRunner().invoke(app, ["population", "--out", str(out), *ARGS])
    assert r.exit_code == 0, r.output
    return out


def test_population_end_to_end(population):
    out = population
    man = json.loads((out / "sweep.json").read_text())
    rec = man["population"]
    assert rec["seed"] == 7 and rec["options"]["n"] == 2 and len(rec["patients"]) == 2
    t = pq.read_table(out / "population.parquet").to_pylist()
    assert len(t) == 2 and {r["patient_index"] for r in t} == {0, 1}
    for p in rec["patients"]:
        # the draw, re-derived: stature from the generator's median and the percentile's z,
        # girth from the BMI percentile (sqrt of BMI, ln BMI normal)
        median = anthropometric_params(p["age"], p["sex"]).stature
        z = norm.ppf(p["stature_percentile"] / 100)
        assert p["stature_m"] == pytest.approx(median + z * STATURE_SD[p["sex"]], abs=1e-4)
        g = math.exp(norm.ppf(p["bmi_percentile"] / 100) * BMI_LOG_SD / 2)
        assert p["girth_scale"] == pytest.approx(g, abs=1e-4)
        assert abs(p["lateral_shift_m"]) <= 0.010 and abs(p["axial_rotation_rad"]) <= math.radians(5)
        row = next(r for r in t if r["patient_index"] == p["index"])
        assert row["stature_m"] == pytest.approx(p["stature_m"], abs=1e-9)
        assert row["girth_scale"] == pytest.approx(p["girth_scale"], abs=1e-9)
        assert row["actuator"] == "L16-50-150" and row["mounts"] == "shared"
        assert row["status"] == "ok" and row["met"] == (row["prescription.met"] >= 1.0)
        reach = [row[f"{m}.reach_axis.{a}"] for m in ("lower", "upper")
                 for a in ("x", "y", "z", "rx", "ry", "rz")]
        assert row["reach_min"] == min(reach)
    page = (out / "summary.html").read_text()
    met = [r["met"] for r in t]
    assert (("Fits the most patients:</b> L16-50-150, shared mounts, default" in page) == any(met)
            and ("No design meets the prescription" in page) == (not any(met)))
    assert page.count("<img src='data:image/png;base64,") == 3 and "Best design per patient" in page


def test_population_resume_runs_nothing_more(population):
    before = pq.read_table(population / "population.parquet")
    r = CliRunner().invoke(app, ["population", "--out", str(population), "--resume", "-q"])
    assert r.exit_code == 0, r.output
    runs = json.loads((population / "sweep.json").read_text())["runs"]
    assert runs[-1]["cases_to_run"] == 0 and runs[-1]["cases_in_spec"] == 2
    assert pq.read_table(population / "population.parquet").column("case_id").to_pylist() == \
        before.column("case_id").to_pylist()


def test_population_refuses_bad_options(tmp_path, capsys):
    assert cli.main(["population", "--out", str(tmp_path / "o"), "--ages", "9-12"]) == 2
    err = capsys.readouterr().err.strip()
    assert "age 9 is not 10..18" in err and "\n" not in err
    assert cli.main(["population", "--out", str(tmp_path / "o"), "--resume"]) == 2
    assert "no population study to resume" in capsys.readouterr().err
    with pytest.raises(BraceDesignError, match="mounts 'some'"):
        PopulationOptions(mounts=("some",))
    assert not (tmp_path / "o").exists()


def test_summary_counting_by_hand():
    def row(i, act, band, met, reach, scale, binding="stroke"):
        return {"patient_index": i, "actuator": act, "actuator_upper": act, "mounts": "shared",
                "prescription": "default", "age_band": band, "met": met, "status": "ok",
                "reach_min": reach, "min_scale": scale, "lower.binding": binding,
                "upper.binding": "torso,stroke"}
    rows = [row(0, "A", "10-12", True, 1.0, 1.0), row(0, "B", "10-12", False, 0.5, 0.4),
            row(1, "A", "adult", False, 0.8, 0.7), row(1, "B", "adult", False, 0.9, 0.2, "")]
    s = share_met(rows)
    assert s["A, shared mounts, default"] == {"10-12": (1, 1), "adult": (0, 1), "all": (1, 2)}
    assert s["B, shared mounts, default"]["all"] == (0, 2)
    best = best_per_patient(rows)
    assert [b["actuator"] for b in best] == ["A", "B"]   # met first; then the worst axis reach
    assert binding_counts(rows) == {"lower": {"stroke": 3}, "upper": {"torso": 4, "stroke": 4}}


def test_summary_without_any_met_names_the_closest_design(tmp_path):
    import pyarrow as pa

    from brace_design.population import write_summary

    def row(i, act, reach):
        r = {"patient_index": i, "patient": f"p{i}", "actuator": act, "actuator_upper": act,
             "mounts": "shared", "prescription": "default", "age_band": "13-15", "age_y": 14.0,
             "adult": False, "sex": "F", "stature_m": 1.55, "drawn_stature_percentile": 40.0,
             "bmi_percentile": 50.0, "girth_scale": 1.0, "lateral_shift_m": 0.0,
             "axial_rotation_rad": 0.0, "met": False, "status": "ok", "error": None,
             "reach_min": reach, "min_scale": reach, "lower.binding": "stroke",
             "upper.binding": "torso"}
        r.update({f"{m}.reach_axis.{a}": reach for m in ("lower", "upper")
                  for a in ("x", "y", "z", "rx", "ry", "rz")})
        return r
    rows = [row(0, "A", 0.2), row(0, "B", 0.6), row(1, "A", 0.4), row(1, "B", 0.5)]
    page = write_summary(tmp_path, pa.Table.from_pylist(rows), PopulationOptions(n=2)).read_text()
    assert "No design meets the prescription" in page
    assert "Closest: B, shared mounts, default (median worst per-axis reach 0.55" in page
