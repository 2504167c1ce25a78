"""Sweep throughput benchmark: cases/hour serial vs local pool vs Dask LocalCluster.

Run: ``python benchmarks/sweep.py [--cases N] [--budget B] [--workers W] [--out FILE]``. One grid
of synthetic patients (N statures of 15-year-old girls, L16-50-150, task scale 0.3, budget 0.02,
no polish, seed 0; every case a different patient, so no case reuses another's rings) is run
three times into fresh folders: ``executor="serial"`` (one process, one case at a time: the
baseline), ``"local"`` (spawn process pool of W workers) and ``"dask"`` with a LocalCluster of W
single-threaded worker processes. Wall time includes pool / cluster start-up (that is what a
user waits for). The rows of the three runs are checked to be identical apart from timings.
Per executor the table gives the median per-case time and its parts (patient preparation = scan
+ ring fit + trunk field; the search), so a parallel slow-down per case (contention, threads)
shows apart from start-up and tail effects, and the load average (1 min) before and after each
run: the machine may be shared, and a ratio measured while other work ran is not the
executors' own. Default 12 cases: ~6-8 min on 2 idle cores. Writes
benchmarks/results/sweep.txt (or --out).
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

from _machine import cpu_model  # noqa: E402  (benchmarks/ is on sys.path when run as a script)

SPEC = """
name = "benchmark"
[patients.synthetic]
age = [15]
sex = ["F"]
stature_percentile = {{min = 10, max = 90, n = {n}}}
girth_scale = [0.92]
[design]
actuator = ["L16-50-150"]
task_scale = [0.3]
[optimiser]
budget = {budget}
polish = false
seeds = [0]
[output]
batch_size = 2
"""

VOLATILE = {"rings_cached", "time_scan_s", "time_fit_s", "time_torso_s", "time_optimise_s",
            "time_total_s", "time_cpu_s",
            "worker", "finished_utc", "run_id", "batch"}


def main() -> None:
    from brace_design.sweep import SweepSpec, load_results, run_sweep

    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=12)
    ap.add_argument("--budget", type=float, default=0.02)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results"
                    / "sweep.txt")
    a = ap.parse_args()
    spec = SweepSpec.from_toml_text(SPEC.format(n=a.cases, budget=a.budget))
    root = Path(tempfile.mkdtemp(prefix="sweep_bench_"))
    load0 = os.getloadavg()
    res = {}
    for name, kw in (("serial", dict(executor="serial")),
                     ("local", dict(executor="local", workers=a.workers)),
                     ("dask", dict(executor="dask", address="local-cluster", workers=a.workers))):
        la = os.getloadavg()[0]
        t = time.perf_counter()
        s = run_sweep(spec, root / name, **kw)
        wall = time.perf_counter() - t
        rows = load_results(root / name).to_pylist()
        per_case = [r["time_total_s"] for r in rows]
        prep = [r["time_scan_s"] + r["time_fit_s"] + r["time_torso_s"] for r in rows]
        search = [r["time_optimise_s"] for r in rows]
        cpu = [r["time_cpu_s"] for r in rows]
        res[name] = dict(wall=wall, summary=s, rows=rows, per_case=per_case, prep=prep,
                         search=search, cpu=cpu, load=(la, os.getloadavg()[0]))
        print(f"{name}: {wall:.1f} s for {s.n_run} cases ({s.n_ok} ok)", flush=True)

    def stable(rows):
        return {r["case_id"]: {k: ("nan" if isinstance(v, float) and math.isnan(v) else v)
                               for k, v in r.items() if k not in VOLATILE} for r in rows}

    same = stable(res["serial"]["rows"]) == stable(res["local"]["rows"]) == \
        stable(res["dask"]["rows"])
    base = res["serial"]["wall"]
    lines = [
        f"sweep benchmark  {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M UTC}",
        f"machine: nproc={os.cpu_count()}, CPU {cpu_model()}, Python {platform.python_version()}, "
        f"load average (1/5/15 min) before {' '.join(f'{x:.1f}' for x in load0)}, after "
        f"{' '.join(f'{x:.1f}' for x in os.getloadavg())} (one run per executor)",
        f"sweep: {a.cases} synthetic 15 y girls (stature P10-P90), L16-50-150, task scale 0.3, "
        f"budget {a.budget:g}, no polish, seed 0; {a.workers} workers for local / dask; wall "
        "time includes pool / cluster start-up; per-case medians: total = prep (scan + fit + "
        "trunk field) + search; CPU s = the case's CPU time (its thread), which other load "
        "inflates far less than wall time; core use = the cases' CPU s / (wall s x workers), "
        "the share of its cores an executor got (other load on a shared machine lowers it)",
        "",
        f"{'executor':38s} {'wall s':>7s} {'cases/h':>8s} {'vs serial':>9s} "
        f"{'s/case':>7s} {'prep s':>7s} {'search s':>8s} {'CPU s':>6s} {'load 1m':>11s} "
        f"{'core use':>8s} {'ok':>3s}",
    ]
    labels = {"serial": "serial (one process)",
              "local": f"local ProcessPool, {a.workers} processes",
              "dask": f"Dask LocalCluster, {a.workers} workers x 1 thread"}
    for name in ("serial", "local", "dask"):
        r = res[name]
        n = len(r["rows"])
        med = statistics.median
        # the share of the executor's cores its cases actually got: CPU seconds of all cases
        # over wall x workers (~0.9 on an idle machine; other load on a shared one lowers it)
        use = sum(r["cpu"]) / (r["wall"] * (1 if name == "serial" else a.workers))
        lines.append(f"{labels[name]:38s} {r['wall']:7.1f} {3600 * n / r['wall']:8.0f} "
                     f"{base / r['wall']:8.2f}x {med(r['per_case']):7.1f} {med(r['prep']):7.1f} "
                     f"{med(r['search']):8.1f} {med(r['cpu']):6.1f} {r['load'][0]:5.1f}>{r['load'][1]:<5.1f} "
                     f"{use:8.2f} {r['summary'].n_ok:3d}")
    lines.append("")
    lines.append(f"rows identical across the three executors (apart from timings): {same}")
    scales = ", ".join(f"{r['min_scale']:.3f}" for r in res["serial"]["rows"] if r["min_scale"]
                       is not None)
    lines.append(f"min-over-modules scale per case (serial run): {scales}")
    text = "\n".join(lines)
    print(text)
    out = a.out
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text + "\n")
    if not same:
        sys.exit("rows differ between executors")


if __name__ == "__main__":
    main()
