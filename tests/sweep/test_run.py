"""Running sweeps: the local pool and Dask give the same rows; a row equals an independent direct
run of the same case through fit_scan_file + optimise_anchors; failing cases are rows with their
message while the others finish; the manifest and the dataset are whole."""

import json
import math

import pyarrow.parquet as pq
import pytest

from brace_design.sweep import load_results, to_numpy
from brace_design.sweep.results import part_files


def test_local_run_rows_and_summary(local_run, tiny_spec):
    out, summary, seen = local_run
    t = load_results(out)
    assert t.num_rows == 4 == summary.n_cases == summary.n_run
    assert summary.n_skipped == 0 and summary.n_ok == 2 and summary.n_failed == 2
    assert summary.n_error == 0
    assert [d for d, _, _ in seen] == [0, 1, 2, 3, 4] and {tt for _, tt, _ in seen} == {4}
    assert seen[0][2] is None
    assert {c for _, _, c in seen[1:]} == {c.case_id for c in tiny_spec.cases()}
    rows = {r["case_id"]: r for r in t.to_pylist()}
    for c in tiny_spec.cases():
        r = rows[c.case_id]
        assert r["case_index"] == c.index and r["seed"] == c.inputs["seed"]
        assert r["stature_m"] == 1.58 and r["task_scale"] == 0.3 and r["budget"] == 0.02
        # no torso_model in the spec: "auto", which for a fitted patient is its scan
        assert r["torso_model"] == "scan" and r["torso_model_requested"] == "auto"
        assert r["torso_model_note"] == ""
    # the best / worst scale in the summary are the ok rows' min over modules
    ok = [r for r in rows.values() if r["status"] == "ok"]
    for r in ok:
        assert r["min_scale"] == min(r["lower.scale"], r["upper.scale"])
    assert summary.best[1] == max(r["min_scale"] for r in ok)
    assert summary.worst[1] == min(r["min_scale"] for r in ok)
    assert math.isfinite(summary.median_case_s) and summary.median_case_s > 0
    # batch_size 3: two part files (3 + 1 rows), no temporaries left
    parts = part_files(out)
    assert sorted(pq.read_metadata(p).num_rows for p in parts) == [1, 3]
    assert not list((out / "results").glob(".*"))


def _direct_rings(tmp_path, with_scan=False):
    from brace_design.fitting import FitOptions, fit_scan_file
    from brace_design.scans.synthetic import anthropometric_params, make_torso
    p = anthropometric_params(15, "F", stature=1.58, girth_scale=0.92, n_around=120, dz=0.005,
                              seed=1)
    path = make_torso(p).save(tmp_path / "torso.ply", units="mm")
    rings, rep = fit_scan_file(path, FitOptions(up="z", front="y", clearance=0.005))
    return (rings, rep.scan) if with_scan else rings


def test_failing_case_is_a_row_with_its_message(local_run, tmp_path):
    from brace_design.anchors.optimise import optimise_anchors
    from brace_design.errors import DesignError
    from brace_design.model import ActuatorSpec
    # the message optimise_anchors itself gives for this actuator on these rings
    from brace_design.anchors.requirements import Requirements
    from brace_design.anchors.wide import search_limits
    act = ActuatorSpec("too-long", 0.5, 0.05, 200.0, 0.008)
    # the optimise stage bounds the search by the printed mounts' rules for the case's actuators
    req = Requirements(limits=search_limits(Requirements(), [act, act]))
    with pytest.raises(DesignError) as e:
        optimise_anchors(_direct_rings(tmp_path), act, threads=1, requirements=req)
    expected = " ".join(str(e.value).split())
    t = load_results(local_run[0])
    failed = [r for r in t.to_pylist() if r["status"] == "failed"]
    assert len(failed) == 2 and {r["actuator"] for r in failed} == {"too-long"}
    for r in failed:
        assert r["error_type"] == "DesignError"
        assert r["error"] == expected and "too-long" in r["error"] and "\n" not in r["error"]
        assert r["lower.scale"] is None and r["min_scale"] is None
        assert r["rings.mid.z_m"] > 0.1  # the rings were fitted before the design failed
    ok = [r for r in t.to_pylist() if r["status"] == "ok"]
    assert len(ok) == 2 and all(r["error"] is None for r in ok)
    assert all(0 <= r["lower.scale"] <= 1 and r["baseline.lower.scale"] is not None for r in ok)


def test_manifest_and_spec_beside_the_results(local_run, tiny_spec):
    out, summary, _ = local_run
    from brace_design.sweep import SweepSpec
    assert SweepSpec.from_toml(out / "spec.toml") == tiny_spec
    m = json.loads((out / "sweep.json").read_text())
    assert m["spec_sha256"] == tiny_spec.sha256 and m["seed"] == tiny_spec.seed
    assert m["n_cases"] == 4
    run = m["runs"][-1]
    assert run["status"] == "finished" and run["cases_run"] == 4 and run["ok"] == 2
    assert run["executor"] == "local" and run["workers"] == 2
    assert run["versions"]["brace-design"] and run["versions"]["pyarrow"]
    assert run["machine"]["nproc"] >= 1 and run["started_utc"] <= run["ended_utc"]


@pytest.mark.slow  # a LocalCluster run (~60 s); test_distributed checks rows against a real cluster
def test_local_and_dask_give_identical_rows(local_run, dask_run, H):
    a = H.stable_rows(load_results(local_run[0]))
    b = H.stable_rows(load_results(dask_run[0]))
    assert a.keys() == b.keys()
    for cid in a:
        assert a[cid] == b[cid], cid
    assert dask_run[1].n_ok == 2 and dask_run[1].n_failed == 2
    m = json.loads((dask_run[0] / "sweep.json").read_text())
    assert m["runs"][-1]["executor"] == "dask"
    assert m["runs"][-1]["dask"]["dask_worker_threads"] == 2
    # save_designs: the parent wrote each ok case's design.json; it holds the row's metrics
    from brace_design import model
    rows = load_results(dask_run[0]).to_pylist()
    ok = [r for r in rows if r["status"] == "ok"]
    assert sorted(p.stem for p in (dask_run[0] / "designs").glob("*.json")) == \
        sorted(r["case_id"] for r in ok)
    for r in ok:
        d = model.from_json((dask_run[0] / "designs" / f"{r['case_id']}.json").read_text(),
                            expect=model.BraceDesign)
        assert d.seed == r["seed"] and d.metrics["upper.gci"] == r["upper.gci"]
        assert d.metrics["lower.scale"] == r["lower.scale"]


def test_row_equals_a_direct_run_of_the_case(local_run, tiny_spec, tmp_path):
    """Independent path: build the torso, fit it and optimise with the public stage functions
    (not the sweep's worker), the leg-torso clearance against the scan's trunk field as
    `brace-design optimise` does (the sweep's default), and compare every metric."""
    from brace_design.anchors.optimise import optimise_anchors
    from brace_design.anchors.requirements import Requirements, scan_trunk_distance
    from brace_design.model import TaskSpace

    t = load_results(local_run[0])
    row = next(r for r in t.to_pylist() if r["status"] == "ok" and r["seed"] == 1)
    from brace_design.actuators import get_actuator
    from brace_design.anchors.wide import search_limits
    rings, scan = _direct_rings(tmp_path, with_scan=True)
    # as the optimise stage: the trunk field at the default limits, the search bounded by the
    # printed mounts' rules for the actuator
    act = get_actuator("L16-50-150")
    req = Requirements(surface_distance=scan_trunk_distance(scan, rings),
                       limits=search_limits(Requirements(), [act, act]))
    d = optimise_anchors(rings, "L16-50-150", task=TaskSpace(scale=0.3), seed=1, budget=0.02,
                         threads=1, polish=False, suggest_actuators=False, requirements=req)
    assert d.provenance["requirements"]["torso_model"]["kind"] == "scan signed-distance field"
    assert row["rings.upper.z_m"] == float(rings.upper.p_PR[2])
    n = 0
    for k, v in d.metrics.items():
        if k == "optimise_time_s":
            continue
        assert row[k] == pytest.approx(float(v), rel=1e-12, abs=1e-12), k
        n += 1
    assert n > 50


def test_to_numpy(local_run):
    arr = to_numpy(load_results(local_run[0]))
    assert arr["lower.scale"].dtype == float and arr["lower.scale"].shape == (4,)
    assert int(math.fsum(~(arr["lower.scale"] == arr["lower.scale"]))) == 2  # NaN for failed
    assert list(arr["case_index"]) == [0, 1, 2, 3]


def test_dask_by_scheduler_address_and_by_client(tmp_path, H):
    """The address / Client paths (a cluster the user started); failing cases keep it cheap."""
    from distributed import Client, LocalCluster

    from brace_design.sweep import run_sweep
    spec = H.write_spec(tmp_path / "s", H.SPEC.replace('"L16-50-150", ', ""))
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                      dashboard_address=None) as cluster:
        s = run_sweep(spec, tmp_path / "a", executor="dask", address=cluster.scheduler_address)
        assert s.n_run == 2 and s.n_failed == 2
        with Client(cluster) as client:
            s2 = run_sweep(spec, tmp_path / "b", executor="dask", address=client)
            assert s2.n_failed == 2
            assert client.status == "running"  # a client we were given is not closed
    assert H.stable_rows(load_results(tmp_path / "a")) == H.stable_rows(load_results(tmp_path / "b"))


def test_lost_worker_rows_join_the_dataset(local_run, tiny_spec, tmp_path):
    """error_result (a Dask worker died on a case) writes a row with the same schema."""
    from brace_design.sweep.results import write_batch
    from brace_design.sweep.worker import error_result
    c = tiny_spec.cases()[0]
    res = error_result(c, RuntimeError("KilledWorker: worker died 3 times"))
    write_batch(tmp_path, [res["row"]], "r", 0)
    import shutil
    for p in part_files(local_run[0]):
        shutil.copy(p, tmp_path / "results" / p.name)
    t = load_results(tmp_path, latest=False)
    assert t.num_rows == 5
    r = next(x for x in t.to_pylist() if x["status"] == "error")
    assert "worker running this case died" in r["error"] and r["lower.scale"] is None


def test_fit_failure_is_a_row_and_fitted_rings_are_reused(tmp_path, H):
    """A clearance the arms leave no room for fails in the fit (FitError row, no rings); cases
    sharing a patient reuse its fitted rings in a process (rings_cached) with equal geometry."""
    from brace_design.sweep import run_sweep
    from brace_design.sweep import worker
    worker._RINGS_CACHE.clear()  # earlier in-process (serial) tests fitted the same patient
    spec = H.write_spec(tmp_path / "s", H.SPEC.replace('"L16-50-150", ', "")
                        .replace("task_scale = [0.3]", "task_scale = [0.3]\nclearance_mm = [5, 60]"))
    run_sweep(spec, tmp_path / "o", executor="serial")
    rows = load_results(tmp_path / "o").to_pylist()
    assert len(rows) == 4
    fit = [r for r in rows if r["clearance_m"] == 0.06]
    # the fit names its specific failure (ArmClashError, a FitError: the band would cut an arm)
    assert {r["error_type"] for r in fit} == {"ArmClashError"}
    assert all("cannot clear the trunk" in r["error"] and r["rings.mid.z_m"] is None for r in fit)
    five = sorted((r for r in rows if r["clearance_m"] == 0.005), key=lambda r: r["seed"])
    assert [r["error_type"] for r in five] == ["DesignError"] * 2
    assert [r["rings_cached"] for r in five] == [False, True]
    geo = [{k: v for k, v in r.items() if k.startswith("rings.")} for r in five]
    assert geo[0] == geo[1] and len(geo[0]) == 9


def test_torso_model_scan_passes_the_scan_distance_field(tmp_path, H, monkeypatch):
    """torso_model = 'scan' gives optimise_anchors the scan's trunk signed-distance field
    (captured by a stand-in optimiser, so the test is cheap), 'rings' none; a rings.json without a
    recorded scan: 'auto' (the default) falls back to the ring surrogate and says why in the row,
    an explicit 'scan' is a failed row naming the fix; a rings.json whose scan is found unchanged
    gets the field of that scan (the same values as ``brace-design optimise`` builds)."""
    import numpy as np

    import brace_design.stages.optimise as opt   # the name the optimise stage calls
    from brace_design import model
    from brace_design.anchors.requirements import scan_trunk_distance
    from brace_design.errors import DesignError
    from brace_design.examples import girl_158_rings
    from brace_design.fitting import FitOptions, fit_scan_file
    from brace_design.scans.distance import scan_in_patient_frame
    from brace_design.sweep import SweepSpec, run_case
    from brace_design.sweep import worker

    seen = []

    def fake(rings, actuator, **kw):
        seen.append(kw["requirements"].surface_distance)
        raise DesignError("stand-in optimiser")

    monkeypatch.setattr(opt, "optimise_anchors", fake)
    worker._FIELD_CACHE.clear()
    (tmp_path / "hand.json").write_text(model.to_json(girl_158_rings()))      # no scan recorded
    fitted = tmp_path / "fitted"
    fitted.mkdir()
    torso = _direct_rings(fitted)             # writes fitted/torso.ply
    rings = fit_scan_file(fitted / "torso.ply", FitOptions(up="z", front="y"))[0]
    (fitted / "rings.json").write_text(model.to_json(rings))
    assert torso.source["sha256"] == rings.source["sha256"]
    base = H.SPEC.replace("seeds = [0, 1]", "seeds = [0]").replace('"L16-50-150", "too-long"',
                                                                    '"L16-50-150"')
    files = '[patients.files]\nrings = ["hand.json", "fitted/rings.json"]\n'

    def spec_with(models):
        text = base if models is None else base.replace(
            "task_scale = [0.3]", f"task_scale = [0.3]\ntorso_model = {models}")
        return SweepSpec.from_toml(H.write_spec(tmp_path, text + files))

    rows = {}
    for models in (None, '["rings", "scan"]'):
        for c in spec_with(models).cases():
            seen.clear()
            r = run_case(c)["row"]
            rows[(r["patient"], r["torso_model_requested"])] = (r, seen[0] if seen else None)
    assert len(rows) == 9          # 3 patients x (auto, rings, scan)
    for pat in ("synthetic F 15y 1580mm", "rings.json"):         # patients with a scan
        (ra, fa), (rs, fs), (rr, fr) = (rows[(pat, m)] for m in ("auto", "scan", "rings"))
        assert ra["torso_model"] == rs["torso_model"] == "scan" and rr["torso_model"] == "rings"
        assert ra["case_id"] == rs["case_id"] != rr["case_id"]    # the model used makes the id
        assert fr is None and fa is not None and fs is not None
        assert fa.describe().startswith("trunk signed-distance field")
        np.testing.assert_array_equal(fa.values, fs.values)
        assert ra["error"] == "stand-in optimiser" and ra["time_torso_s"] >= 0
        assert rr["time_torso_s"] < 0.05 and ra["torso_model_note"] == ""
    # the synthetic field is the trunk: negative at the pelvic ring centre, positive 30 cm out
    f = rows[("synthetic F 15y 1580mm", "auto")][1]
    assert f(np.zeros(3)) < -0.05 and f(np.array([0.3, 0.0, 0.0])) > 0.04
    # the fitted rings.json: the field of its recorded scan, as brace-design optimise builds it
    want = scan_trunk_distance(scan_in_patient_frame(fitted / "torso.ply", rings.source), rings)
    np.testing.assert_array_equal(rows[("rings.json", "auto")][1].values, want.values)
    # the hand-made rings.json: auto -> rings, with the reason; explicit scan -> failed row
    (ra, fa), (rs, fs) = rows[("hand.json", "auto")], rows[("hand.json", "scan")]
    assert ra["torso_model"] == "rings" and fa is None and ra["error"] == "stand-in optimiser"
    assert "records no scan file" in ra["torso_model_note"] and "ring surrogate" in ra["torso_model_note"]
    assert ra["case_id"] == rows[("hand.json", "rings")][0]["case_id"]   # the same computation
    assert rs["status"] == "failed" and rs["error_type"] == "ScanError" and fs is None
    assert "records no scan file" in rs["error"] and "torso_model = 'auto' or 'rings'" in rs["error"]
    assert "\n" not in rs["error"]
    # a changed scan file: auto falls back and says so
    (fitted / "torso.ply").write_bytes((fitted / "torso.ply").read_bytes() + b"\n")
    c = next(c for c in spec_with(None).cases() if c.inputs["patient"] == "rings.json")
    assert c.inputs["torso_model"] == "rings" and "has changed" in c.inputs["torso_model_note"]
