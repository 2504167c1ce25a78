"""Sweep throughput benchmark: cases/hour serial vs local pool vs Dask LocalCluster.

Run: ``python benchmarks/sweep.py [--cases N] [--budget B] [--workers W]``. One small grid of
synthetic patients (N statures of 15-year-old girls, L16-50-150, task scale 0.3, budget 0.1,
seed 0) is run three times into fresh folders: ``executor="serial"`` (one process, one case at
a time: the baseline), ``"local"`` (spawn process pool of W workers) and ``"dask"`` with a
LocalCluster of W single-threaded worker processes. Wall time includes pool / cluster start-up
(that is what a user waits for). The rows of the three runs are checked to be identical apart from
timings. The machine is shared and noisy (load average printed); one run per executor to stay
under 5 minutes, so the figures are single measurements, with the per-case median alongside.
Writes benchmarks/results/sweep.txt.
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
seeds = [0]
[output]
batch_size = 2
"""

VOLATILE = {"rings_cached", "time_scan_s", "time_fit_s", "time_torso_s", "time_optimise_s",
            "time_total_s",
            "worker", "finished_utc", "run_id", "batch"}


def main() -> None:
    from brace_design.sweep import SweepSpec, load_results, run_sweep

    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=4)
    ap.add_argument("--budget", type=float, default=0.1)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    spec = SweepSpec.from_toml_text(SPEC.format(n=a.cases, budget=a.budget))
    root = Path(tempfile.mkdtemp(prefix="sweep_bench_"))
    load0 = os.getloadavg()
    res = {}
    for name, kw in (("serial", dict(executor="serial")),
                     ("local", dict(executor="local", workers=a.workers)),
                     ("dask", dict(executor="dask", address="local-cluster", workers=a.workers))):
        t = time.perf_counter()
        s = run_sweep(spec, root / name, **kw)
        wall = time.perf_counter() - t
        rows = load_results(root / name).to_pylist()
        per_case = [r["time_total_s"] for r in rows]
        res[name] = dict(wall=wall, summary=s, rows=rows, per_case=per_case)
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
        f"load average before {' '.join(f'{x:.1f}' for x in load0)}, after "
        f"{' '.join(f'{x:.1f}' for x in os.getloadavg())} (shared and noisy; one run per "
        "executor)",
        f"sweep: {a.cases} synthetic 15 y girls (stature P10-P90), L16-50-150, task scale 0.3, "
        f"budget {a.budget:g}, seed 0; {a.workers} workers for local / dask; wall time includes "
        "pool / cluster start-up",
        "",
        f"{'executor':38s} {'wall s':>8s} {'cases/h':>9s} {'vs serial':>10s} "
        f"{'median s/case':>14s} {'ok':>4s}",
    ]
    labels = {"serial": "serial (one process)",
              "local": f"local ProcessPool, {a.workers} processes",
              "dask": f"Dask LocalCluster, {a.workers} workers x 1 thread"}
    for name in ("serial", "local", "dask"):
        r = res[name]
        n = len(r["rows"])
        lines.append(f"{labels[name]:38s} {r['wall']:8.1f} {3600 * n / r['wall']:9.0f} "
                     f"{base / r['wall']:9.2f}x {statistics.median(r['per_case']):14.1f} "
                     f"{r['summary'].n_ok:4d}")
    lines.append("")
    lines.append(f"rows identical across the three executors (apart from timings): {same}")
    scales = ", ".join(f"{r['min_scale']:.3f}" for r in res["serial"]["rows"] if r["min_scale"]
                       is not None)
    lines.append(f"min-over-modules scale per case (serial run): {scales}")
    text = "\n".join(lines)
    print(text)
    out = Path(__file__).resolve().parent / "results" / "sweep.txt"
    out.parent.mkdir(exist_ok=True)
    out.write_text(text + "\n")
    if not same:
        sys.exit("rows differ between executors")


if __name__ == "__main__":
    main()
