"""The end-to-end run: folder layout, checks, and nothing lost when a stage fails."""
import json
from pathlib import Path

import pytest

from brace_design import cli, pipeline
from brace_design.errors import BraceDesignError

EXAMPLE = Path(__file__).resolve().parents[1] / "scans" / "example_torso.ply"


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "example"
    opts = pipeline.PipelineOptions(budget=0.05, sim_duration_s=0.3, suggest_actuators=False)
    return out, pipeline.run_pipeline(EXAMPLE, out, opts)


def test_every_stage_writes_its_folder_and_the_report(short_run):
    out, res = short_run
    assert [s.name for s in res.stages] == ["fit", "optimise", "export", "simulate"]
    assert all(s.ok for s in res.stages), [s.error for s in res.stages]
    assert (out / "1_rings" / "rings.json").is_file()
    assert (out / "2_design" / "design.json").is_file()
    assert len(list((out / "3_kit").glob("mount_*.stl"))) == 18
    assert (out / "4_sim" / "summary.json").is_file()
    doc = json.loads((out / "run.json").read_text())
    assert doc["ok"] == res.ok and len(doc["scan"]["sha256"]) == 64
    names = {c["name"] for c in doc["checks"]}
    assert {"ring clearance", "lower module task space", "upper module task space",
            "printable parts", "MuJoCo simulation"} <= names
    html = (out / "report.html").read_text()
    assert "Brace design report" in html and "1_rings/section_mid.png" in html
    # The task-space check reports the design's own verified scale, not a constant.
    design = json.loads((out / "2_design" / "design.json").read_text())["data"]
    for m in ("lower", "upper"):
        c = next(c for c in doc["checks"] if c["name"] == f"{m} module task space")
        assert c["passed"] == (design["metrics"][f"{m}.scale"] >= 1.0)
        assert f"{100 * design['metrics'][f'{m}.scale']:.0f}%" in c["detail"]
    # the two modules' legs near the shared middle ring: the design's own engine-checked figure
    c = next(c for c in doc["checks"] if c["name"] == "legs of the two modules")
    cm = design["metrics"]["cross.min_leg_leg_margin_m"]
    assert c["passed"] == (cm >= 0) and f"{3 + cm * 1e3:.1f} mm apart" in c["detail"]


def test_a_failing_stage_keeps_the_finished_ones(tmp_path, monkeypatch):
    import brace_design.commands.optimise as opt

    def fail(*a, **k):
        raise BraceDesignError("upper module: stroke 50 mm, task space needs 63 mm")
    monkeypatch.setattr(opt, "run_optimise", fail)
    out = tmp_path / "run"
    res = pipeline.run_pipeline(EXAMPLE, out, pipeline.PipelineOptions(simulate=False))
    assert not res.ok and res.failed_stage.name == "optimise"
    assert (out / "1_rings" / "rings.json").is_file()
    assert not (out / "2_design").exists() and not (out / "3_kit").exists()
    assert not list(out.glob(".*partial*"))
    doc = json.loads((out / "run.json").read_text())
    assert doc["stages"][1]["error"].startswith("upper module: stroke 50 mm")
    assert "needs 63 mm" in (out / "report.html").read_text()
    # CLI: the run finished but failed a check -> exit code 3, not 0 and not a traceback.
    assert cli.main(["run", str(EXAMPLE), "--out", str(tmp_path / "cli"), "--no-simulate"]) == 3


def test_missing_scan_is_a_one_line_error(tmp_path, capsys):
    assert cli.main(["run", str(tmp_path / "nope.stl"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()
