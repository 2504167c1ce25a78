"""A real distributed run: a ``dask scheduler`` and two ``dask worker`` processes on loopback
(separate processes, as on a cluster), ``brace-design sweep --dask tcp://127.0.0.1:PORT`` in a
third, one worker killed (SIGKILL, with its nanny) while it runs a case. The sweep must finish
with every case, the lost case re-run on the other worker, and rows identical to a local-pool run
of the same spec. The processes are killed in the fixture's ``finally`` whatever happens.

Lean on purpose (~20 s on 2 idle cores): one patient, the ring surrogate (no trunk field), the
smallest budget, no polish / baseline; one ok case (seconds) and two that fail at once
(actuators too long for the rings); the worker killed is the one running a case for over a
second, which the other then re-runs."""

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from brace_design.sweep import load_results, run_sweep

distributed = pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[2]

#: a second actuator too long for the rings, besides the shared fixture's "too-long"
TOO_LONG_B = ("[actuator.too-long-b]\nclosed_length = 0.6\nstroke = 0.05\nmax_force = 200.0\n"
              "no_load_speed = 0.008\n")

SPEC = """
name = "distributed"
[patients]
synthetic = {age = [15], sex = ["F"], stature_mm = [1580], girth_scale = [0.92]}
[design]
actuator = ["L16-50-150", "too-long", "too-long-b"]
actuators_file = "actuators.toml"
task_scale = [0.3]
torso_model = ["rings"]
[optimiser]
budget = 0.0001
polish = false
baseline = false
seeds = [0]
[output]
batch_size = 1
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(procs) -> None:
    """SIGTERM each process group, then SIGKILL what is left (a nanny and its worker are one
    group: each was started in its own session)."""
    for p in procs:
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + 5
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass
        try:
            os.killpg(p.pid, signal.SIGKILL)    # the group may outlive its leader
        except ProcessLookupError:
            pass
        p.wait()


@pytest.fixture()
def cluster(tmp_path):
    """(scheduler address, {worker name: Popen}): a scheduler and two 1-thread workers."""
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    procs, workers = [], {}

    def start(*args, log: str) -> subprocess.Popen:
        p = subprocess.Popen([sys.executable, "-m", "dask", *args], cwd=tmp_path, env=env,
                             stdout=open(tmp_path / log, "wb"), stderr=subprocess.STDOUT,
                             start_new_session=True)
        procs.append(p)
        return p

    try:
        start("scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard",
              log="scheduler.log")
        for name in ("w0", "w1"):
            workers[name] = start("worker", addr, "--nthreads", "1", "--nworkers", "1",
                                  "--name", name, "--no-dashboard", "--local-directory",
                                  str(tmp_path / name), log=f"{name}.log")
        with distributed.Client(addr, timeout="30s") as c:
            c.wait_for_workers(2, timeout=30)
        yield addr, workers
    finally:
        _stop(procs)


def test_sweep_on_a_real_cluster_survives_a_killed_worker(cluster, tmp_path, H):
    addr, workers = cluster
    spec = H.write_spec(tmp_path / "spec", SPEC, H.ACTUATORS + TOO_LONG_B)
    ref = run_sweep(spec, tmp_path / "local", executor="serial")
    assert ref.n_ok == 1 and ref.n_failed == 2

    out = tmp_path / "dist"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    cli = subprocess.Popen([sys.executable, "-m", "brace_design", "sweep", str(spec), "--out",
                            str(out), "--dask", addr, "--quiet"], env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    killed = None
    try:
        # kill the worker that has run one task for over a second (the ok case: seconds)
        with distributed.Client(addr, timeout="30s") as c:
            seen: dict = {}
            deadline = time.monotonic() + 90
            while killed is None and time.monotonic() < deadline and cli.poll() is None:
                now = time.monotonic()
                for w, keys in c.processing().items():
                    for k in keys:
                        if now - seen.setdefault((w, k), now) > 1.0:
                            name = c.scheduler_info()["workers"][w]["name"]
                            killed_pid = c.run(os.getpid, workers=[w])[w]
                            rows_before = load_results(out).num_rows if out.exists() else 0
                            os.killpg(workers[name].pid, signal.SIGKILL)
                            killed = name
                            break
                    if killed:
                        break
                time.sleep(0.1)
        text = cli.communicate(timeout=120)[0].decode(errors="replace")
    finally:
        if cli.poll() is None:
            cli.kill()
            cli.wait()
    assert killed is not None, "no worker ran a task for over a second"
    assert rows_before < 3
    assert workers[killed].wait(timeout=10) is not None
    assert cli.returncode == 0, text
    got = load_results(out)
    assert got.num_rows == 3
    assert set(got.column("status").to_pylist()) == {"ok", "failed"}  # no lost-worker rows
    assert H.stable_rows(got) == H.stable_rows(load_results(tmp_path / "local"))
    # the killed worker wrote no row after its death: the survivor ran the lost case
    by_killed = [w for w in got.column("worker").to_pylist() if w.endswith(f":{killed_pid}")]
    assert len(by_killed) <= rows_before and len(by_killed) < 3
