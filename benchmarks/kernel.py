"""Evaluation rate of the search's per-pose constraint kernel (``anchors.fast.ModuleProblem``):
candidate-poses per second for one module, on the example-like rings (``examples.girl_158_rings``)
with the scan-like trunk grid field and the ring surrogate, band check on and off.

Run: ``python benchmarks/kernel.py [--candidates P] [--repeats R]``; writes
benchmarks/results/kernel.txt. The machine is shared and noisy: the rate is from the process's
CPU time (``time.process_time``; the evaluation runs on one thread), which other processes on
the machine disturb less than the wall clock; medians of R timed calls after a warm-up call (the
numba cache compiled), with the load average printed.
"""
from __future__ import annotations

import argparse
import datetime
import os
import time
from pathlib import Path

import numpy as np

from brace_design.actuators import get_actuator
from brace_design.anchors.fast import ModuleProblem
from brace_design.anchors.layout import Layout, LayoutOptions
from brace_design.anchors.optimise import _encode_design, baseline_for
from brace_design.anchors.requirements import Requirements, module_wrenches, trunk_distance
from brace_design.examples import girl_158_rings
from brace_design.model import CorrectiveLoad, TaskSpace
from brace_design.scans.distance import TrunkDistanceField

from _machine import cpu_model  # noqa: E402  (benchmarks/ is on sys.path when run as a script)


def grid_field(rings, spacing=0.004) -> TrunkDistanceField:
    """The ring surrogate sampled on a 4 mm grid: the same kernel branch as a scan's field."""
    sur = trunk_distance(rings)
    lo = np.array([-0.22, -0.18, sur.zs[0] - 0.06])
    hi = np.array([0.22, 0.18, sur.zs[-1] + 0.06])
    axes = [np.arange(lo[i], hi[i] + 1e-12, spacing) for i in range(3)]
    G = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    return TrunkDistanceField(values=sur(G).astype(np.float32), origin=lo, spacing=spacing)


def rate(prob, A, B, repeats) -> float:
    """Median candidate-poses per second of ``prob.evaluate`` (margins, statics, 1/kappa off)."""
    mask = np.zeros(len(prob.q), bool)
    prob.evaluate(A[:2], B[:2], kappa_poses=mask)              # warm-up (compile / cache load)
    ts = []
    for _ in range(repeats):
        t = time.process_time()
        prob.evaluate(A, B, kappa_poses=mask)
        ts.append(time.process_time() - t)
    return len(A) * len(prob.q) / float(np.median(ts))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--candidates", type=int, default=400)
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args()
    rings = girl_158_rings()
    act = get_actuator("L16-50-150")
    lay = Layout(rings, LayoutOptions(), Requirements())
    rng = np.random.default_rng(0)
    w = module_wrenches(rings, CorrectiveLoad())
    # two populations: uniform in the bounds (mostly clashing legs: the worst case for the
    # kernel's pruning) and the search's own neighbourhood of the tuned baseline (+-5 % of span)
    tasks = {m: TaskSpace() for m in ("lower", "upper")}
    bd, _ = baseline_for(rings, {m: act for m in tasks}, tasks, CorrectiveLoad(), Requirements())
    x0 = _encode_design(lay, bd)
    span = lay.upper_bounds - lay.lower_bounds
    pops = {"random": rng.uniform(lay.lower_bounds, lay.upper_bounds, (a.candidates, lay.dim)),
            "near": np.clip(x0 + rng.normal(0, 0.05, (a.candidates, lay.dim)) * span,
                            lay.lower_bounds, lay.upper_bounds)}
    rows = []
    for pop, X in pops.items():
        dec = lay.decode(X)
        for trunk_name, trunk in (("scan-like grid", grid_field(rings)), ("ring surrogate", trunk_distance(rings))):
            if trunk_name == "ring surrogate" and pop == "near":
                continue
            for band in (None, 0.002):
                req = Requirements(band_margin=band)
                for m in ("lower", "upper"):
                    prob = ModuleProblem(rings, m, act, TaskSpace(), w[m], req, trunk, n_dirs=16)
                    A, B = dec.anchors[m]
                    r = rate(prob, A, B, a.repeats)
                    rows.append((pop, trunk_name, "on" if band else "off", m, prob.path, len(prob.q), r))
    root = Path(__file__).resolve().parent
    lines = [f"kernel benchmark  {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M UTC}",
             f"machine: nproc={os.cpu_count()}, CPU {cpu_model()}, load average "
             f"{' '.join(f'{x:.1f}' for x in os.getloadavg())} (shared and noisy: medians of "
             f"{a.repeats})",
             f"{a.candidates} layouts per population, L16-50-150, one thread; rate = "
             "candidate-poses per CPU second of ModuleProblem.evaluate (1/kappa off)", "",
             f"{'layouts':<8}{'trunk':<16}{'band':>6}{'module':>8}{'path':>8}{'poses':>7}{'rate (1/s)':>14}"]
    lines += [f"{q:<8}{t:<16}{b:>6}{m:>8}{p:>8}{n:>7}{r:>14.3g}" for q, t, b, m, p, n, r in rows]
    text = "\n".join(lines)
    print(text)
    (root / "results" / "kernel.txt").write_text(text + "\n")


if __name__ == "__main__":
    main()
