"""The end-to-end run: folder layout, checks, and nothing lost when a stage fails."""
import hashlib
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from brace_design import cli, pipeline
from brace_design.commands.fit import _pictures
from brace_design.errors import BraceDesignError
from brace_design.results import RUN_SCHEMA_VERSION, Check, read_run

EXAMPLE = Path(__file__).resolve().parents[1] / "scans" / "example_torso.ply"


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "example"
    # one run for every test here: the wider search (ring heights in their windows, actuator per
    # module) with one full search (top_k 1; the default searches two combinations the same
    # way), the smallest budget that runs every step; separate middle mounts: at this small
    # budget the shared mounts' two joints clash (the printed-mount rule 'joint_clash'), and
    # these tests need a kit. The flexion preset (+-6 deg flexion and lateral bending), which
    # this search meets: the path of a met prescription end to end (no fixes to evaluate; the
    # fixes of a design short of its prescription are tests/anchors/test_wide.py's)
    opts = pipeline.PipelineOptions(budget=0.01, sim_duration_s=0.3, suggest_actuators=False,
                                    mounts="separate", top_k=1, prescription="flexion")
    return out, pipeline.run_pipeline(EXAMPLE, out, opts, fit_pictures=_pictures)


def test_every_stage_writes_its_folder_and_the_report(short_run):
    out, res = short_run
    assert [s.name for s in res.stages] == ["fit", "optimise", "export", "simulate"]
    assert all(s.ok for s in res.stages), [s.error for s in res.stages]
    assert (out / "1_rings" / "rings.json").is_file()
    assert (out / "2_design" / "design.json").is_file()
    assert len(list((out / "3_kit").glob("mount_*.stl"))) == 24       # separate middle mounts
    assert (out / "4_sim" / "summary.json").is_file()
    doc = json.loads((out / "run.json").read_text())
    assert doc["ok"] == res.ok and len(doc["scan"]["sha256"]) == 64
    names = {c["name"] for c in doc["checks"]}
    assert {"ring clearance", "lower module task space", "upper module task space",
            "printable parts", "simulation ran to the end", "simulated tracking error"} <= names
    html = (out / "report.html").read_text()
    assert "Brace design report" in html and "1_rings/section_mid.png" in html
    # The task-space check reports the design's own verified scale, not a constant.
    design = json.loads((out / "2_design" / "design.json").read_text())["data"]
    for m in ("lower", "upper"):
        c = next(c for c in doc["checks"] if c["name"] == f"{m} module task space")
        assert c["passed"] == (design["metrics"][f"{m}.scale"] >= 1.0)
        assert f"{100 * design['metrics'][f'{m}.scale']:.0f}%" in c["detail"]
        # the required ranges come from the prescription, the reach is per mode and axis
        assert "flexion +-6 deg" in c["detail"] and "reach per mode and axis" in c["detail"]
    c = next(c for c in doc["checks"] if c["name"] == "prescription")
    assert c["passed"] == (design["metrics"]["prescription.met"] == 1.0)
    # the wider search: run.json says whether it moved the rings and which rings to build
    assert doc["options"]["fixed_rings"] is False and doc["options"]["prescription"] == "flexion"
    # top_k 1: every full search was of the best screened combination
    assert doc["options"]["top_k"] == 1
    searched = design["provenance"]["wide"]["searched"]
    assert {r["top_index"] for r in searched} == {0}
    # the flexion preset is met (after the one continuation): no fixes are listed, and the
    # search stopped there
    assert design["metrics"]["prescription.met"] == 1.0, design["provenance"]["wide"]["reach_lines"]
    assert len(searched) <= 2 and not design["provenance"]["wide"]["fixes"]
    moved = any(abs(v) > 0.005 for v in doc["rings"]["moves_mm"].values())
    assert doc["rings"]["match_1_rings"] == (not moved)
    assert doc["rings"]["design_rings"] == ("2_design/design.json" if moved else "1_rings/rings.json")
    # the two modules' legs near the middle ring: the design's own engine-checked figure
    c = next(c for c in doc["checks"] if c["name"] == "legs of the two modules")
    cm = design["metrics"]["cross.min_leg_leg_margin_m"]
    assert c["passed"] == (cm >= 0) and f"{3 + cm * 1e3:.1f} mm apart" in c["detail"]


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_run_json_records_every_stage_file_by_hash_and_the_chain_holds(short_run, tmp_path):
    out, res = short_run
    doc = json.loads((out / "run.json").read_text())
    assert doc["schema_version"] == RUN_SCHEMA_VERSION
    by = {s["name"]: s for s in doc["stages"]}
    # every file of every stage folder is recorded with its sha256, nothing else
    for s in doc["stages"]:
        on_disk = {p.relative_to(out).as_posix() for p in (out / s["folder"]).rglob("*") if p.is_file()}
        assert set(s["outputs"]) == on_disk
        for rel, sha in s["outputs"].items():
            assert _sha(out / rel) == sha
    assert by["fit"]["inputs"] == {str(EXAMPLE.absolute()): _sha(EXAMPLE)}
    assert by["optimise"]["inputs"]["1_rings/rings.json"] == by["fit"]["outputs"]["1_rings/rings.json"]
    assert by["export"]["inputs"] == {"2_design/design.json": by["optimise"]["outputs"]["2_design/design.json"]}
    assert pipeline.chained_stages(out, doc) == {}
    # an edited kit file breaks the chain from the export on, and the report stops showing it
    cp = tmp_path / "copy"
    shutil.copytree(out, cp)
    stl = next((cp / "3_kit").glob("mount_*.stl"))
    stl.write_bytes(stl.read_bytes()[:-10])
    broken = pipeline.chained_stages(cp, doc)
    assert set(broken) == {"export"} and stl.name in broken["export"]
    html = pipeline.render_report(cp, doc, shown={"1_rings", "2_design", "4_sim"})
    assert "3_kit/brace.png" not in html and "2_design/anchors.png" in html


def test_checks_carry_measured_values_from_the_stages(short_run):
    out, res = short_run
    doc = json.loads((out / "run.json").read_text())
    checks = {c["name"]: Check.from_dict(c) for c in doc["checks"]}
    assert [c.to_dict() for c in res.checks] == doc["checks"]
    # the printable-parts check counts the parts the print checks measured: one STL per part
    n_stl = len(list((out / "3_kit").glob("*.stl")))
    pp = checks["printable parts"]
    assert pp.value == pp.threshold == n_stl
    # pass/fail follows the measured walls (this small-budget design's mounts have walls under
    # the minimum: the verdict must say so, not pass)
    m = re.search(r"wall ([0-9.]+) mm \(minimum ([0-9.]+) mm\)", pp.detail)
    assert m and pp.passed == (float(m[1]) >= float(m[2])), pp.detail
    kit = json.loads((out / "3_kit" / "kit.json").read_text())
    seats = {(j["module"], j["leg"], j["end"]) for p in kit["parts"] for j in p["joints"]}
    assert checks["complete kit"].value == len(seats) == 24 and checks["complete kit"].passed
    rings = json.loads((out / "1_rings" / "rings.json").read_text())["data"]
    worst = min(rings[l]["fit"]["min_clearance"] - rings[l]["clearance"] for l in ("pelvic", "mid", "upper"))
    rc = checks["ring clearance"]
    assert rc.unit == "mm" and rc.passed == (worst >= -0.2e-3)
    for c in checks.values():
        # conditioning is strict; printable parts also needs its walls (checked above)
        if c.value is not None and c.threshold is not None and c.name not in (
                "upper module conditioning", "lower module conditioning", "printable parts"):
            assert c.passed == (c.value >= c.threshold if c.sense == "min"
                                else c.value <= c.threshold), c


def test_the_typed_metrics_hold_every_figure_the_optimiser_wrote(short_run):
    from brace_design.io import read_model
    from brace_design.model import BraceDesign
    from brace_design.results import DesignMetrics

    design = read_model(short_run[0] / "2_design" / "design.json", BraceDesign)
    flat = DesignMetrics.from_design(design).to_flat()
    want = {k: v for k, v in design.metrics.items() if k != "optimise_time_s"}
    assert set(flat) == set(want)
    for k, v in want.items():
        if not np.isfinite(v):      # strict JSON stores inf (a ratio over a zero baseline) as null
            assert not np.isfinite(flat[k]), k
            continue
        assert flat[k] == pytest.approx(v, rel=1e-12, abs=0), k


def test_version_1_run_record_is_read():
    v1 = {"ok": False, "scan": {"path": "s.ply", "sha256": "0" * 64}, "options": {"seed": 0},
          "stages": [{"name": "fit", "folder": "1_rings", "ok": True, "seconds": 1.0, "error": ""}],
          "checks": [{"name": "ring clearance", "passed": True, "detail": "4.9 mm"}]}
    doc = read_run(v1)
    assert doc["schema_version"] == RUN_SCHEMA_VERSION
    assert doc["stages"][0]["inputs"] == {} and doc["checks"][0]["value"] is None
    assert pipeline.chained_stages(Path("."), v1) == {"fit": "records no output hashes"}
    with pytest.raises(BraceDesignError, match="schema_version 7"):
        read_run({"schema_version": 7})


def test_a_failing_stage_keeps_the_finished_ones(short_run, tmp_path, monkeypatch, capsys):
    import brace_design.stages.optimise as opt

    def fail(*a, **k):
        raise BraceDesignError("upper module: stroke 50 mm, task space needs 63 mm")
    monkeypatch.setattr(opt, "run_optimise", fail)
    out = tmp_path / "run"
    shutil.copytree(short_run[0], out)        # a finished earlier run in the same folder
    # the run finished but failed a check -> exit code 3, not 0 and not a traceback
    assert cli.main(["run", str(EXAMPLE), "--out", str(out), "--no-simulate"]) == 3
    assert "Traceback" not in capsys.readouterr().err
    doc = json.loads((out / "run.json").read_text())
    assert not doc["ok"] and [s["ok"] for s in doc["stages"]] == [True, False]
    assert (out / "1_rings" / "rings.json").is_file()
    # the earlier run's design, kit and simulation are gone before the optimise stage starts
    assert {"2_design/", "3_kit/", "4_sim/"} <= set(doc["removed_from_earlier_run"])
    assert not (out / "2_design").exists() and not (out / "3_kit").exists()
    assert not (out / "4_sim").exists()
    assert not list(out.glob(".*partial*"))
    assert doc["stages"][1]["error"].startswith("upper module: stroke 50 mm")
    html = (out / "report.html").read_text()
    assert "needs 63 mm" in html and "3_kit/brace.png" not in html
    assert pipeline.chained_stages(out, doc) == {"optimise": "did not finish"}


def test_missing_scan_is_a_one_line_error(tmp_path, capsys):
    assert cli.main(["run", str(tmp_path / "nope.stl"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_the_wider_search_chose_rings_actuators_and_mounts(short_run):
    """The run's design comes from the wider search: rings moved inside their windows and
    re-fitted, actuators and mounts chosen, the checks read from that record."""
    from brace_design import model
    from brace_design.io import read_model
    from brace_design.stages.checks import checks_of_design

    out = short_run[0]
    d = read_model(out / "2_design" / "design.json", model.BraceDesign)
    w = d.provenance["wide"]
    assert w["chosen"]["mounts"] == "separate" and len(d.mounts) == 24
    assert [d.lower.actuator.name, d.upper.actuator.name] == w["chosen"]["actuators"]
    # the design's rings are the re-fitted ones: their spacing is that of the chosen heights
    h = w["chosen_heights_mm"]
    for lvl in ("mid", "upper"):
        assert (d.rings[lvl].p_PR[2] - d.rings.pelvic.p_PR[2]) * 1e3 == pytest.approx(
            h[lvl] - h["pelvic"], abs=2.0)
    for lvl, (lo, hi, _) in w["candidates"]["windows_mm"].items():
        assert lo - 1e-6 <= h[lvl] <= hi + 1e-6
    # run.json's ring moves are the chosen heights less the fitted ones
    moves = json.loads((out / "run.json").read_text())["rings"]["moves_mm"]
    fitted = w["candidates"]["fitted_heights_mm"]
    assert moves == {k: pytest.approx(h[k] - fitted[k], abs=0.01) for k in h}
    checks = {c.name: c for c in checks_of_design(d)}
    assert checks["prescription"].passed == (d.metrics["prescription.met"] == 1.0)
    assert "rings moved" in checks["prescription"].detail or all(
        abs(h[k] - fitted[k]) < 1e-6 for k in h)
    assert "of +-6 deg" in checks["upper module task space"].detail   # per-axis reach


def test_optimise_cli_runs_the_wider_search_by_default(short_run, tmp_path, monkeypatch):
    """`brace-design optimise` on rings whose scan is found runs the wider search (what it
    returns is checked on the run above, which the pipeline searched the same way): the search
    receives the scan in the patient frame, the wide options and the budget (a stand-in search
    records them and stops the command)."""
    import brace_design.stages.optimise as stage      # the name the optimise stage calls
    from brace_design.anchors.wide import WideOptions
    from brace_design.errors import DesignError

    seen = {}

    def search(rings, *a, **kw):
        seen.update(kw)
        raise DesignError("stand-in search")
    monkeypatch.setattr(stage, "optimise_anchors", search)
    out = tmp_path / "wide"
    rings_json = short_run[0] / "1_rings" / "rings.json"
    assert cli.main(["optimise", str(rings_json), "--out", str(out), "--budget", "0.01",
                     "--mounts", "shared", "--accept-partial", "-q"]) == 2
    assert isinstance(seen["wide"], WideOptions) and seen["wide"].mounts == "shared"
    assert seen["wide"].actuators is None                   # the catalogue: chosen by the search
    assert seen["scan"] is not None and len(seen["scan"].vertices) > 1000
    assert seen["budget"] == 0.01 and seen["prescription"].name == "default"
    assert not out.exists()
