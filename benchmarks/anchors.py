"""Anchor optimisation benchmark: prints a table and writes benchmarks/results/anchors.txt.

Run: ``python benchmarks/anchors.py [--repeats N] [--long-budget B] [--no-tall]``.
Rings: the example scan fitted (``fitting.fit_scan_file(scans/example_torso.ply)``); the leg-torso
clearance uses that scan's trunk distance field, as ``brace-design optimise`` does (the field's
build time is printed separately). For each repeat, both modules are optimised at budget 1 (seeds
0..N-1), timed on 2 threads; the verified objective (scale, worst-case 1/kappa per module) is
compared with the tuned symmetric baseline (ratios; "at equal scale" = the optimum's worst 1/kappa
over the task space at the baseline's verified scale) and with one run at 10x the budget (seed 0).
A second case, a taller synthetic patient (1.75 m) where the baseline holds part of its task
space, makes the equal-scale ratio meaningful (the example's baseline cannot hold its centre).
The machine is shared and noisy: figures are medians and the load average is printed.
"""
from __future__ import annotations

import argparse
import datetime
import os
import time
from pathlib import Path

import numpy as np

from brace_design.anchors.optimise import LAMBDA, MODULES, optimise_anchors
from brace_design.anchors.requirements import Requirements, scan_trunk_distance
from brace_design.fitting.rings import fit_scan_file


from _machine import cpu_model  # noqa: E402  (benchmarks/ is on sys.path when run as a script)


def fitted(scan_path: Path):
    """(rings, requirements with the scan's trunk field, field build time s) for a scan file."""
    rings, rep = fit_scan_file(scan_path)
    t = time.perf_counter()
    field = scan_trunk_distance(rep.scan, rings)
    return rings, Requirements(surface_distance=field), time.perf_counter() - t


def objective(d, prefix=""):
    """Per-module lexicographic objective value (scale, then worst 1/kappa), summed."""
    tot = 0.0
    for m in MODULES:
        s = d.metrics[f"{prefix}{m}.scale"]
        k = d.metrics[f"{prefix}{m}.worst_inv_kappa"]
        tot += s + LAMBDA * (k + (s >= 1.0)) if s > 0 else s
    return tot


def kernel_compile_times() -> tuple[float, float]:
    """(cold, warm) seconds for the first kernel call in a fresh process: cold with an empty numba
    cache (what the first ``brace-design optimise`` after an install pays), warm with the cache
    that run left behind (every later process). Measured in subprocesses, so this process's own
    compiled kernel does not hide it."""
    import subprocess
    import sys
    import tempfile
    code = ("import time, numpy as np\n"
            "from brace_design.anchors.fast import ModuleProblem\n"
            "from brace_design.anchors.requirements import Requirements, trunk_distance, module_wrenches\n"
            "from brace_design.actuators import get_actuator\n"
            "from brace_design.examples import girl_158_rings\n"
            "from brace_design.model import CorrectiveLoad, TaskSpace\n"
            "r = girl_158_rings(); w = module_wrenches(r, CorrectiveLoad())['lower']\n"
            "p = ModuleProblem(r, 'lower', get_actuator('L16-50-150'), TaskSpace(), w, Requirements(), trunk_distance(r))\n"
            "A = np.zeros((1, 6, 3)); A[0, :, 0] = np.linspace(-.1, .1, 6); B = A.copy()\n"
            "t = time.perf_counter(); p._raw_kernel(A, B); print(time.perf_counter() - t)\n")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        run = lambda: float(subprocess.run([sys.executable, "-c", code], env=env, check=True,  # noqa: E731
                                           capture_output=True, text=True).stdout.split()[-1])
        return run(), run()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--long-budget", type=float, default=10.0)
    ap.add_argument("--actuator", default="L16-50-150")
    ap.add_argument("--actuator-upper", default=None)
    ap.add_argument("--no-tall", action="store_true", help="skip the taller second patient")
    a = ap.parse_args()
    root = Path(__file__).resolve().parents[1]
    t_cold, t_warm = kernel_compile_times()
    rings, req, t_field = fitted(root / "scans" / "example_torso.ply")
    kw = dict(actuator_upper=a.actuator_upper, requirements=req, threads=2, suggest_actuators=False)
    runs = []
    for rep in range(a.repeats):
        t = time.perf_counter()
        d = optimise_anchors(rings, a.actuator, seed=rep, budget=1.0, **kw)
        runs.append((time.perf_counter() - t, d))
        print(f"repeat {rep}: {runs[-1][0]:.1f} s, objective {objective(d):.4f}", flush=True)
    t = time.perf_counter()
    dl = optimise_anchors(rings, a.actuator, seed=0, budget=a.long_budget, **kw)
    t_long = time.perf_counter() - t
    times = np.array([r[0] for r in runs])
    objs = np.array([objective(r[1]) for r in runs])
    med = runs[int(np.argsort(objs)[len(objs) // 2])][1]
    lines = [
        f"anchors benchmark  {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M UTC}",
        f"machine: nproc={os.cpu_count()}, CPU {cpu_model()}, load average "
        f"{' '.join(f'{x:.1f}' for x in os.getloadavg())} (shared and noisy: medians)",
        f"rings: scans/example_torso.ply fitted; leg-torso clearance against the scan's trunk "
        f"field (built in {t_field:.1f} s, not in the times below); actuators lower {a.actuator}, "
        f"upper {a.actuator_upper or a.actuator}; budget 1, {a.repeats} seeds; long run budget "
        f"{a.long_budget:g} (seed 0)",
        f"compiled kernel (anchors/kernel.py), first call in a fresh process: {t_cold:.1f} s with "
        f"an empty numba cache (once per install), {t_warm:.2f} s with the cache on disk; the "
        f"times below are with the cache warm",
        "",
        f"time to optimise both modules (s): median {np.median(times):.1f} "
        f"(min {times.min():.1f}, max {times.max():.1f}); long run {t_long:.1f} s",
        f"objective (sum over modules of scale + {LAMBDA} (1/kappa + [scale=1])): median "
        f"{np.median(objs):.4f} (seeds {', '.join(f'{o:.4f}' for o in objs)}); long run "
        f"{objective(dl):.4f}; median / long = {np.median(objs) / objective(dl):.3f}",
        "",
    ]
    lines += table(med, dl)
    lines += equal_scale(rings, req, a, med)
    for m in MODULES:
        key = f"{m}.scale"
        scales = ", ".join(f"{r[1].metrics[key]:.3f}" for r in runs)
        lines.append(f"{m} binding: {', '.join(med.provenance['modules'][m]['binding'])}; "
                     f"scales over seeds: {scales}")
    # 24 separate parts instead of 18 (shared middle mounts): same rings, seed 0, budget 1
    from brace_design.anchors.layout import LayoutOptions
    t = time.perf_counter()
    ds = optimise_anchors(rings, a.actuator, seed=0, budget=1.0, layout=LayoutOptions(shared_mid=False),
                          **kw)
    ts = time.perf_counter() - t
    lines += ["", f"separate middle mounts (24 parts), seed 0, budget 1: {ts:.1f} s, objective "
              f"{objective(ds):.4f} (shared, seed 0: {objective(runs[0][1]):.4f}); scales lower "
              f"{ds.metrics['lower.scale']:.3f}, upper {ds.metrics['upper.scale']:.3f}; worst 1/kappa "
              f"lower {ds.metrics['lower.worst_inv_kappa']:.3f}, upper "
              f"{ds.metrics['upper.worst_inv_kappa']:.3f}; leg-leg clearance between the modules "
              f"{ds.metrics['cross.min_leg_leg_margin_m'] * 1e3:+.1f} mm beyond the margin"]
    if not a.no_tall:
        import tempfile
        from brace_design.scans.synthetic import anthropometric_params, make_torso
        f = Path(tempfile.mkdtemp(prefix="anchors_bench_")) / "tall.ply"
        make_torso(anthropometric_params(17, "M", stature=1.75, seed=7)).save(f, units="mm")
        rings2, req2, _ = fitted(f)
        t = time.perf_counter()
        d2 = optimise_anchors(rings2, a.actuator, seed=0, budget=1.0, actuator_upper=a.actuator_upper,
                              requirements=req2, threads=2, suggest_actuators=False)
        t2 = time.perf_counter() - t
        gaps = [1e3 * (rings2[u].p_PR[2] - rings2[lo].p_PR[2]) for lo, u in (("pelvic", "mid"), ("mid", "upper"))]
        lines += ["", f"second case: synthetic 17 y male, 1.75 m (ring gaps {gaps[0]:.0f} / {gaps[1]:.0f} mm), "
                  f"seed 0, budget 1: {t2:.1f} s, objective {objective(d2):.4f} vs baseline "
                  f"{objective(d2, 'baseline.'):.4f}"]
        lines += table(d2, None)
        lines += equal_scale(rings2, req2, a, d2)
    text = "\n".join(lines)
    print(text)
    res = Path(__file__).resolve().parent / "results" / "anchors.txt"
    res.parent.mkdir(exist_ok=True)
    res.write_text(text + "\n")


def equal_scale(rings, req, a, d) -> list[str]:
    """The optimiser asked for the baseline's own reach: the task space scaled to the baseline's
    verified scale per module (lex then maximises the worst 1/kappa over it), compared with the
    baseline's worst 1/kappa there. Only modules whose baseline is feasible at a scale > 0."""
    from brace_design.model import TaskSpace
    ok = [m for m in MODULES if d.metrics[f"baseline.{m}.scale"] > 0
          and d.metrics[f"baseline.{m}.feasible_at_its_scale"] > 0]
    if not ok:
        return ["equal-scale run: no module's baseline holds a task space of scale > 0; not "
                "comparable"]
    sc = {m: max(d.metrics[f"baseline.{m}.scale"], 0.02) for m in MODULES}
    t = time.perf_counter()
    de = optimise_anchors(rings, a.actuator, TaskSpace().scaled(sc["lower"]),
                          task_upper=TaskSpace().scaled(sc["upper"]), seed=0, budget=1.0,
                          actuator_upper=a.actuator_upper, requirements=req, threads=2,
                          suggest_actuators=False)
    dt = time.perf_counter() - t
    out = [f"equal-scale run ({dt:.0f} s): task space scaled to the baseline's scale, lex objective"]
    for m in ok:
        v = de.metrics[f"{m}.worst_inv_kappa"]
        b = d.metrics[f"baseline.{m}.worst_inv_kappa"]
        out.append(f"  {m}: scale {sc[m]:.3f} reached {de.metrics[f'{m}.scale']:.3f} of it; worst "
                   f"1/kappa {v:.3f} vs baseline {b:.3f} -> {v / b:.2f}x (target >= 1.5x)")
    return out


def table(d, dl) -> list[str]:
    """Optimum vs baseline per module (and the long run), ratios, the equal-scale comparison."""
    out = [f"{'module':7s} {'metric':34s} {'optimum':>9s} {'baseline':>9s} {'ratio':>7s} "
           + (f"{'long run':>9s}" if dl is not None else "")]
    for m in MODULES:
        for k, label in (("scale", "scale"), ("worst_inv_kappa", "worst 1/kappa(J_h)"),
                         ("gci", "GCI"), ("min_force_capacity_N", "force capacity (N)")):
            v = d.metrics[f"{m}.{k}"]
            b = d.metrics[f"baseline.{m}.{k}"]
            r = f"{v / b:.2f}" if b > 0 else ("inf" if v > 0 else "-")
            out.append(f"{m:7s} {label:34s} {v:9.3f} {b:9.3f} {r:>7s} "
                       + (f"{dl.metrics[f'{m}.{k}']:9.3f}" if dl is not None else ""))
        v = d.metrics[f"{m}.worst_inv_kappa_at_baseline_scale"]
        b = d.metrics[f"baseline.{m}.worst_inv_kappa"]
        feas = d.metrics[f"baseline.{m}.feasible_at_its_scale"] > 0
        out.append(f"{m:7s} {'worst 1/kappa at baseline scale':34s} {v:9.3f} {b:9.3f} "
                   f"{v / b if b > 0 else float('inf'):7.2f}  (baseline scale "
                   f"{d.metrics[f'baseline.{m}.scale']:.3f}, "
                   f"{'feasible there' if feas else 'violates a constraint even there'})")
    return out


if __name__ == "__main__":
    main()
