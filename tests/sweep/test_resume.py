"""Resume: a partial dataset (a kill mid-way: one whole batch and a half-written temporary)
runs only the missing cases; retrying failed cases; an interrupt flushes what finished."""

import json

import pytest

from brace_design.errors import BraceDesignError
from brace_design.sweep import load_results, run_sweep
from brace_design.sweep.results import part_files, write_batch


def test_resume_runs_only_missing_cases(local_copy, tiny_spec, H):
    full = load_results(local_copy)
    rows = full.to_pylist()
    # the kill left the two ok rows (and the failed ones are missing: they are cheap to re-run;
    # that ok rows re-run identically is the local-vs-Dask test)
    keep = [r for r in rows if r["status"] == "ok"]
    missing = {r["case_id"] for r in rows if r["status"] != "ok"}
    assert len(keep) == 2 and len(missing) == 2
    for p in part_files(local_copy):
        p.unlink()
    write_batch(local_copy, [{k: v for k, v in r.items() if k not in ("run_id", "batch")}
                             for r in keep], "20000101T000000Z-killed", 0)
    stale = local_copy / "results" / ".part-20000101T000000Z-killed-000001.parquet.tmp"
    stale.write_bytes(b"PAR1 half a file")
    assert load_results(local_copy).num_rows == 2       # the temporary is not read

    with pytest.raises(BraceDesignError, match="already holds a sweep.*--resume"):
        run_sweep(tiny_spec, local_copy, executor="serial")
    s = run_sweep(tiny_spec, local_copy, executor="serial", resume=True)
    assert set(s.executed) == missing and s.n_skipped == 2
    assert not stale.exists()
    after = load_results(local_copy)
    assert after.num_rows == 4
    assert H.stable_rows(after) == H.stable_rows(full)  # the re-run cases match the first run
    runs = json.loads((local_copy / "sweep.json").read_text())["runs"]
    assert [r["cases_run"] for r in runs] == [4, 2] and runs[-1]["resume"] is True
    # nothing left: a second resume runs nothing
    assert run_sweep(tiny_spec, local_copy, executor="serial", resume=True).n_run == 0


def test_retry_failed_supersedes_the_old_rows(local_copy, tiny_spec):
    s = run_sweep(tiny_spec, local_copy, executor="serial", resume=True, retry_failed=True)
    failed = {r["case_id"] for r in load_results(local_copy).to_pylist() if r["status"] == "failed"}
    assert set(s.executed) == failed and len(failed) == 2
    t = load_results(local_copy)
    assert t.num_rows == 4                                # latest row per case
    assert load_results(local_copy, latest=False).num_rows == 6
    new_run = {r["case_id"]: r["run_id"] for r in t.to_pylist()}
    assert len({new_run[c] for c in failed}) == 1 and s.run_id in {new_run[c] for c in failed}


def test_interrupt_flushes_finished_rows_and_resume_completes(tmp_path, H):
    spec_path = H.write_spec(tmp_path / "s", H.SPEC.replace('"L16-50-150", ', "")
                             .replace("seeds = [0, 1]", "seeds = [0, 1, 2]")
                             .replace("batch_size = 3", "batch_size = 100"))
    out = tmp_path / "out"

    def stop(done, total, row):
        if done == 1 and row is not None:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec_path, out, executor="serial", progress=stop)
    assert load_results(out).num_rows == 1               # flushed although batch_size is 100
    m = json.loads((out / "sweep.json").read_text())
    assert m["runs"][-1]["status"] == "interrupted"
    s = run_sweep(spec_path, out, executor="serial", resume=True)
    assert s.n_run == 2 and s.n_skipped == 1 and s.n_failed == 3
    assert load_results(out).num_rows == 3


def test_out_dir_that_is_not_a_sweep_is_refused(tmp_path, tiny_spec):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(BraceDesignError, match="holds no sweep"):
        run_sweep(tiny_spec, tmp_path, executor="serial")
    with pytest.raises(BraceDesignError, match="executor 'threads'"):
        run_sweep(tiny_spec, tmp_path / "o", executor="threads")
    with pytest.raises(BraceDesignError, match="address is for executor='dask'"):
        run_sweep(tiny_spec, tmp_path / "o", address="tcp://x:1")
    with pytest.raises(BraceDesignError, match="workers must be"):
        run_sweep(tiny_spec, tmp_path / "o", workers=0)
    assert not (tmp_path / "o").exists()


def test_one_run_per_folder_lock(tmp_path, H):
    import os
    import socket
    spec = H.write_spec(tmp_path / "s", H.SPEC.replace('"L16-50-150", ', "")
                        .replace("seeds = [0, 1]", "seeds = [0]"))
    out = tmp_path / "out"
    run_sweep(spec, out, executor="serial")
    lock = out / ".sweep.lock"
    assert not lock.exists()                              # released after the run
    lock.write_text(json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                                "started_utc": "now"}))   # a live run (this process)
    with pytest.raises(BraceDesignError, match="another sweep run is using this folder"):
        run_sweep(spec, out, executor="serial", resume=True, retry_failed=True)
    assert lock.exists()                                  # not ours to remove
    dead = 2 ** 22 + 12345                                # above pid_max: no such process
    lock.write_text(json.dumps({"pid": dead, "host": socket.gethostname()}))
    s = run_sweep(spec, out, executor="serial", resume=True, retry_failed=True)
    assert s.n_run == 1 and not lock.exists()             # the stale lock was taken over
