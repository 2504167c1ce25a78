"""Sweeps: pool workers die with a kill -9'd parent; a run killed while "running" is shown as
"interrupted" by the next --resume; sweep.json is strict JSON."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from brace_design.sweep import SweepSpec, run_sweep
from brace_design.sweep import results as res
from brace_design.sweep.runner import LOCK, MANIFEST

from .conftest import REPO

PARENT = textwrap.dedent("""
    import multiprocessing, os, time
    from concurrent.futures import ProcessPoolExecutor
    from brace_design.sweep.runner import _init_local_worker

    def pid_after(dt):
        time.sleep(dt)
        return os.getpid()

    if __name__ == "__main__":
        ex = ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn"),
                                 initializer=_init_local_worker, initargs=(os.getpid(),))
        # a task runs only after its worker's initializer: wait until both workers have run one
        # (on a loaded machine importing the sweep package in a fresh worker takes seconds)
        seen, t0 = set(), time.time()
        while len(seen) < 2 and time.time() - t0 < 120:
            seen |= {f.result() for f in [ex.submit(pid_after, 0.2) for _ in range(4)]}
        futs = [ex.submit(time.sleep, 120) for _ in range(2)]
        print(" ".join(str(p) for p in ex._processes), flush=True)
        time.sleep(120)
""")


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True
    return state not in ("Z", "X")  # a zombie waiting for its reaper is dead


def test_workers_exit_when_the_parent_is_killed(tmp_path):
    script = tmp_path / "parent.py"
    script.write_text(PARENT)
    p = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True,
                         env={**os.environ, "PYTHONPATH": str(REPO)})
    try:
        pids = [int(x) for x in p.stdout.readline().split()]
        assert len(pids) == 2 and all(_alive(x) for x in pids)
        p.send_signal(signal.SIGKILL)
        p.wait()
        t = time.perf_counter()
        while any(_alive(x) for x in pids) and time.perf_counter() - t < 10:
            time.sleep(0.1)
        assert not any(_alive(x) for x in pids), "a sweep worker outlived its killed parent"
    finally:
        if p.poll() is None:
            p.kill()


SPEC = """
name = "done"
[patients.synthetic]
age = [15]
sex = ["F"]
stature_mm = [1580]
girth_scale = [0.92]
[design]
actuator = ["L16-50-150"]
task_scale = [0.3]
[optimiser]
budget = 0.02
seeds = [0, 1]
"""


def test_a_killed_running_run_is_shown_interrupted_on_resume(tmp_path, capsys):
    (tmp_path / "spec.toml").write_text(SPEC)
    spec = SweepSpec.from_toml(tmp_path / "spec.toml")
    out = tmp_path / "sweep"
    out.mkdir()
    # what a kill -9 leaves: its rows, its lock, and its run still "running"
    rows = [{"case_id": c.case_id, "case_index": k, "status": "ok", "min_scale": 0.5}
            for k, c in enumerate(spec.cases())]
    res.write_batch(out, rows, "dead-run", 0)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (out / LOCK).write_text(json.dumps({"pid": dead.pid, "host": os.uname().nodename}))
    (out / MANIFEST).write_text(json.dumps({"runs": [{"run_id": "dead-run", "status": "running",
                                                      "started_utc": "then"}]}))
    summary = run_sweep(spec, out, executor="serial", resume=True)
    assert summary.n_run == 0 and summary.n_skipped == len(rows)
    assert "sweep run dead-run" in capsys.readouterr().err
    text = (out / MANIFEST).read_text()
    runs = json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))["runs"]
    assert runs[0]["status"] == "interrupted" and runs[0]["interrupted_detected_utc"]
    assert runs[1]["status"] == "finished" and not (out / LOCK).exists()
    assert "NaN" not in text and "Infinity" not in text     # median of no cases is NaN -> null


def test_mark_dead_runs_leaves_finished_runs():
    m = {"runs": [{"status": "finished"}, {"status": "running"}, "junk"]}
    changed = res.mark_dead_runs(m, now_utc="T")
    assert changed == [m["runs"][1]] and m["runs"][0]["status"] == "finished"
