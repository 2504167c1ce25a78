"""Sweep throughput benchmark: cases/hour serial vs local pool vs Dask LocalCluster.

Run: ``python benchmarks/sweep.py [--cases N] [--search wide|fixed] [--budget B] [--workers W]
[--no-polish] [--out FILE]``. One grid of synthetic patients is run three times into fresh folders:
``executor="serial"`` (this process, one case at a time, its BLAS pools held at one thread and
the search at ``threads=1``: the baseline), ``"local"`` (spawn process pool of W workers, one
compute thread each) and ``"dask"`` (a LocalCluster of W single-threaded worker processes, each
with its nanny; the scheduler runs in this process). Wall time includes pool / cluster start-up
(that is what a user waits for). The rows of the three runs must be identical apart from timings:
the differing columns are listed and the script exits 1 if any differ.

Cases: by default a slice of ``brace-design population``'s default study: N/2 statures (P10-P90)
of 15-year-old girls x the population's two actuators (L16-50-150, L16-100-150), the wider search
(ring heights move; ``search = "wide"``, one full search per case: ``wide_top_k = 1``), the
default prescription, budget 0.02, the compass polish on (``--no-polish``: off, ~half the
cost per case). The
fitted rings as they are (``--search fixed``) leave no room for the legs at home on these
patients: every fixed case verifies at scale 0 after its search, so a fixed grid measures
a search that finds nothing; it is ~5x cheaper per case and kept as an option. Two actuators per
patient exercise the per-patient task batching (the second case reuses the rings and the trunk
field) as a population study does.

Before the timed runs one small case runs untimed in a fresh process so numba's on-disk kernel
cache is warm: otherwise the first executor (serial) would pay the compilation (~20-30 s) and
flatter the others.

Per executor the table gives wall time, cases/hour and the ratio to serial; per-case medians of
wall and CPU time (``time_cpu_s``: the case thread's CPU, which other load inflates far less than
wall time); the CPU accounting of the run: this process's CPU (serial: the cases and imports;
parallel: scheduling, Parquet, the Dask scheduler) and its child processes' CPU (workers, nannies:
start-up, numba cache load, the cases), with ``overhead`` = all CPU - the cases' CPU; the busiest
worker's case CPU; and a *CPU-bound estimate* of the ratio to serial on an idle machine (serial CPU /
(busiest worker's case CPU + per-worker share of the overhead)), which a loaded machine cannot
show in wall time but which its CPU accounting still gives. The load average (1 min) before and
after each run is printed: the machine may be shared, and a wall-time ratio measured while other
work ran is not the executors' own. Default 12 wide cases (~62 CPU s each): ~25 min on 2 idle
cores (serial ~12.5 min, each parallel run ~6.5 min); ``--no-polish`` (~30 CPU s each): ~13 min;
``--search fixed`` (~20 CPU s each): ~8 min. Writes benchmarks/results/sweep.txt (or --out).
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from _machine import cpu_model  # noqa: E402  (benchmarks/ is on sys.path when run as a script)

ACTUATORS = ("L16-50-150", "L16-100-150")

SPEC = """
name = "benchmark"
[patients.synthetic]
age = [15]
sex = ["F"]
stature_percentile = {stature}
girth_scale = [0.92]
[design]
actuator = {actuators}
search = ["{search}"]
{task}
[optimiser]
budget = {budget}
polish = {polish}
seeds = [0]
{top_k}
[output]
batch_size = 2
"""

VOLATILE = {"rings_cached", "time_scan_s", "time_fit_s", "time_torso_s", "time_optimise_s",
            "time_total_s", "time_cpu_s",
            "worker", "finished_utc", "run_id", "batch"}

WARM = """
import sys, time
import numpy as np
from brace_design.actuators import get_actuator
from brace_design.anchors.fast import ModuleProblem
from brace_design.anchors.requirements import module_wrenches
from brace_design.model import CorrectiveLoad, TaskSpace
from brace_design.sweep import SweepSpec
from brace_design.sweep.worker import case_requirements, fit_case_rings
c = SweepSpec.from_toml_text(sys.argv[1]).cases()[0]
t = time.perf_counter()
tm = {}
rings, scan = fit_case_rings(c, tm)
req = case_requirements(c, rings, scan, tm)
w = module_wrenches(rings, CorrectiveLoad())["lower"]
p = ModuleProblem(rings, "lower", get_actuator("L16-50-150"), TaskSpace(), w, req,
                  req.surface_distance)
A = np.zeros((1, 6, 3)); A[0, :, 0] = np.linspace(-.1, .1, 6)
p._raw_kernel(A, A.copy())
print(time.perf_counter() - t)
"""


def spec_text(cases: int, search: str, budget: float, polish: bool = True) -> str:
    n_pat = max(1, math.ceil(cases / len(ACTUATORS)))
    stature = "[50]" if n_pat == 1 else f"{{min = 10, max = 90, n = {n_pat}}}"
    # the fixed search has no prescription of its own here: the sweep's usual task scale 0.3
    task = 'task_scale = [0.3]' if search == "fixed" else ""
    acts = "[" + ", ".join(f'"{a}"' for a in ACTUATORS) + "]"
    top_k = "wide_top_k = 1" if search == "wide" else ""      # the population's default
    return SPEC.format(stature=stature, actuators=acts, search=search, task=task, budget=budget,
                       top_k=top_k, polish=str(polish).lower())


def warm_kernel_cache() -> float:
    """In a fresh process, one patient's rings and trunk field and one compiled-kernel call on
    them (compiles numba's kernels into the on-disk cache if they are not there: the
    trunk-field signature every case uses); returns its wall time (s)."""
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", WARM, spec_text(1, "fixed", 0.001)], check=True,
                   capture_output=True, text=True)
    return time.perf_counter() - t


def source_digest() -> str:
    """sha256 of the brace_design package's Python sources: the runs compare only if every
    process ran the same code (workers started later import whatever is on disk then)."""
    import hashlib

    import brace_design
    h = hashlib.sha256()
    for p in sorted(Path(brace_design.__file__).parent.rglob("*.py")):
        h.update(p.as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def reap_children(timeout_s: float = 60.0) -> None:
    """Wait until this process's multiprocessing children (pool workers, Dask nannies) have
    exited and been reaped."""
    import multiprocessing
    t = time.perf_counter()
    while multiprocessing.active_children() and time.perf_counter() - t < timeout_s:
        time.sleep(0.1)


def stable(rows):
    return {r["case_id"]: {k: ("nan" if isinstance(v, float) and math.isnan(v) else v)
                           for k, v in r.items() if k not in VOLATILE} for r in rows}


def differences(a: dict, b: dict) -> dict:
    """{column: number of cases where it differs (absent in one row counts)} of two stable()s."""
    out: dict = defaultdict(int)
    for cid in set(a) | set(b):
        ra, rb = a.get(cid), b.get(cid)
        if ra is None or rb is None:
            out["<case missing>"] += 1
            continue
        for k in set(ra) | set(rb):
            if k not in ra or k not in rb:
                out[f"{k} (absent in one)"] += 1
            elif ra[k] != rb[k]:
                out[k] += 1
    return dict(out)


def main() -> None:
    from brace_design.sweep import SweepSpec, load_results, run_sweep

    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=12)
    ap.add_argument("--search", choices=("wide", "fixed"), default="wide")
    ap.add_argument("--budget", type=float, default=0.02)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-polish", action="store_true",
                    help="cases without the compass polish (the population's default polishes)")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results"
                    / "sweep.txt")
    a = ap.parse_args()
    spec = SweepSpec.from_toml_text(spec_text(a.cases, a.search, a.budget, not a.no_polish))
    cases = spec.cases()[:a.cases]
    root = Path(tempfile.mkdtemp(prefix="sweep_bench_"))
    load0 = os.getloadavg()
    digest = source_digest()
    t_warm = warm_kernel_cache()
    print(f"kernel cache warm-up (untimed): {t_warm:.1f} s", flush=True)
    res = {}
    for name, kw in (("serial", dict(executor="serial")),
                     ("local", dict(executor="local", workers=a.workers)),
                     ("dask", dict(executor="dask", address="local-cluster", workers=a.workers))):
        la = os.getloadavg()[0]
        t0 = os.times()
        t = time.perf_counter()
        s = run_sweep(spec, root / name, cases=cases, **kw)
        wall = time.perf_counter() - t
        reap_children()                  # a child's CPU counts in os.times() once it is reaped
        t1 = os.times()
        rows = load_results(root / name).to_pylist()
        cpu = [r["time_cpu_s"] for r in rows]
        by_worker: dict = defaultdict(float)
        for r in rows:
            by_worker[r["worker"]] += r["time_cpu_s"]
        own = (t1.user - t0.user) + (t1.system - t0.system)
        kids = (t1.children_user - t0.children_user) + (t1.children_system - t0.children_system)
        res[name] = dict(wall=wall, summary=s, rows=rows, cpu=cpu,
                         per_case=[r["time_total_s"] for r in rows], own=own, kids=kids,
                         busiest=max(by_worker.values()) if by_worker else math.nan,
                         n_workers=len(by_worker), load=(la, os.getloadavg()[0]))
        print(f"{name}: {wall:.1f} s for {s.n_run} cases ({s.n_ok} ok), CPU this process "
              f"{own:.1f} s, children {kids:.1f} s, cases {sum(cpu):.1f} s", flush=True)

    code_changed = source_digest() != digest
    base = stable(res["serial"]["rows"])
    diffs = {n: differences(base, stable(res[n]["rows"])) for n in ("local", "dask")}
    same = not any(diffs.values())
    W = a.workers
    labels = {"serial": "serial: 1 process x 1 thread",
              "local": f"local pool: {W} processes x 1 thread",
              "dask": f"Dask LocalCluster: {W} workers x 1 thread"}
    lines = [
        f"sweep benchmark  {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M UTC}",
        f"machine: nproc={os.cpu_count()}, CPU {cpu_model()}, Python {platform.python_version()}, "
        f"load average (1/5/15 min) before {' '.join(f'{x:.1f}' for x in load0)}, after "
        f"{' '.join(f'{x:.1f}' for x in os.getloadavg())} (one run per executor)",
        f"sweep: {len(cases)} cases = 15 y girls (stature P10-P90) x {', '.join(ACTUATORS)}, "
        f"search {a.search}" + (" (wide_top_k 1)" if a.search == "wide" else "") + ", "
        + ("task scale 0.3" if a.search == "fixed" else "default prescription")
        + f", budget {a.budget:g}, {'no polish' if a.no_polish else 'polish'}, seed 0; numba kernel cache warmed untimed "
        f"({t_warm:.0f} s); wall time includes pool / cluster start-up",
        "threads: every case's search runs threads=1; serial holds this process's BLAS/OpenMP "
        "pools at 1 thread meanwhile; pool and Dask workers are pinned to 1 (env + threadpoolctl); "
        "Dask: + one nanny per worker, scheduler and client in this process, worker profiler off",
        "CPU accounting (s): main = this process, children = worker / nanny processes, overhead = "
        "main + children - cases (serial: imports and loading; parallel: start-up x workers, "
        "scheduling, Parquet); est = CPU-bound estimate of the ratio on idle cores = serial's CPU /"
        " (busiest worker's case CPU + overhead / workers)",
        "",
        f"{'executor':38s} {'wall s':>7s} {'cases/h':>8s} {'vs serial':>9s} {'s/case':>7s} "
        f"{'CPU/case':>8s} {'main':>6s} {'children':>8s} {'overhead':>8s} {'busiest':>7s} "
        f"{'est':>5s} {'load 1m':>11s} {'ok':>3s}",
    ]
    ser = res["serial"]
    ser_cpu = ser["own"] + ser["kids"]
    for name in ("serial", "local", "dask"):
        r = res[name]
        n = len(r["rows"])
        tot = r["own"] + r["kids"]
        over = tot - sum(r["cpu"])
        if name == "serial":
            est = 1.0
        else:
            est = ser_cpu / (r["busiest"] + over / W)
        lines.append(
            f"{labels[name]:38s} {r['wall']:7.1f} {3600 * n / r['wall']:8.0f} "
            f"{ser['wall'] / r['wall']:8.2f}x {statistics.median(r['per_case']):7.1f} "
            f"{statistics.median(r['cpu']):8.1f} {r['own']:6.1f} {r['kids']:8.1f} {over:8.1f} "
            f"{r['busiest']:7.1f} {est:4.2f}x {r['load'][0]:5.1f}>{r['load'][1]:<5.1f} "
            f"{r['summary'].n_ok:3d}")
    lines.append("")
    lines.append(f"rows identical across the three executors (apart from timings): {same}")
    if code_changed:
        lines.append("  brace_design's sources changed during the run: workers started later ran "
                     "other code, so the rows and timings are not comparable; run again")
    for n, d in diffs.items():
        if d:
            lines.append(f"  serial vs {n} differ in: " + ", ".join(f"{k} ({v} cases)"
                                                                 for k, v in sorted(d.items())))
    scales = ", ".join("-" if r["min_scale"] is None else f"{r['min_scale']:.3f}"
                       for r in ser["rows"])
    lines.append(f"min-over-modules scale per case (serial run): {scales}")
    if a.search == "wide":
        met = sum(1 for r in ser["rows"] if (r.get("prescription.met") or 0) >= 1)
        lines.append(f"prescription met (serial run): {met} of {len(ser['rows'])}")
    text = "\n".join(lines)
    print(text)
    out = a.out
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text + "\n")
    if not same or code_changed:
        sys.exit("rows differ between executors" if not same else "sources changed during the run")


if __name__ == "__main__":
    main()
