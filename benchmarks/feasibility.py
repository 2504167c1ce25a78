"""Feasibility benchmark: does the design meet the prescription, on the example and a synthetic
population? Prints a table and writes benchmarks/results/feasibility.txt (``--quick``:
benchmarks/results/feasibility_quick.txt).

Run: ``python benchmarks/feasibility.py [--quick] [--budget B] [--before] [--patients N]
[--prescription NAME|FILE] [--no-export]`` (``--prescription ellipsoid``: today's task space, the
default's modes combined as the ellipsoid; results in ``feasibility_ellipsoid.txt``).

Patients: the bundled example scan, then synthetic torsos (``scans.synthetic``) of girls and boys
aged 10-18 at the stature-for-age of the generator and adults at the ANSUR II 5th and 95th
percentile stature (ANSUR II, Gordon et al. 2014), every
other one with the scoliotic trunk shift and rotation of the example (8 mm, 5 deg), arms hanging.
Each is fitted as ``brace-design fit`` does (``--up z --front y``), then:

* **after**: ``anchors.wide.optimise_brace`` (ring heights, actuator per module and mount
  sharing searched) at the prescription (``--prescription``, default ``default``);
* **before** (``--before``): the fixed-ring search (``optimise_anchors``) on the fitted rings with
  the default actuator and shared mounts at the same task space.

Columns: met (both modules verified at scale 1 of the prescription's task space), per-module
scale, the per-axis reach (x, y, z, rx, ry, rz: fraction of the semi-axis, min of both signs),
actuators, mounts, ring moves, worst 1/kappa, the time, whether every part builds and passes
the print checks (``parts.build_parts``, as ``brace-design export``), binding constraints of a
module short of scale 1. The machine is shared: the load average is printed with the table.
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import os
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import cpu_model  # noqa: E402

from brace_design.anchors.optimise import optimise_anchors  # noqa: E402
from brace_design.anchors.reach import design_reach  # noqa: E402
from brace_design.anchors.requirements import Requirements, scan_trunk_distance  # noqa: E402
from brace_design.anchors.wide import optimise_brace  # noqa: E402
from brace_design.fitting.rings import FitOptions, fit_scan_file  # noqa: E402
from brace_design.errors import BraceDesignError  # noqa: E402
from brace_design.parts.build import build_parts  # noqa: E402
from brace_design.prescription import load_prescription  # noqa: E402
from brace_design.scans.synthetic import anthropometric_params, make_torso  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
AXES = ("x", "y", "z", "rx", "ry", "rz")


# ANSUR II (Gordon et al. 2014), all ages: 5th and 95th percentile stature (m) per sex
ADULT_STATURE_P5_P95 = {"M": (1.6480, 1.8700), "F": (1.5250, 1.7400)}


def adult_statures() -> dict:
    """{sex: (p5, p95) m} of ANSUR II 'all' stature (``ADULT_STATURE_P5_P95``)."""
    return dict(ADULT_STATURE_P5_P95)


def population(n: int) -> list[tuple[str, dict]]:
    """[(label, anthropometric_params kwargs)] of n synthetic patients (see module doc)."""
    st = adult_statures()
    people = []
    for age in (10, 12, 14, 16, 18, 11, 13, 15, 17):
        for sex in ("F", "M"):
            people.append((f"{sex} {age} y", dict(age=age, sex=sex, girth_scale=0.92)))
    for sex in ("F", "M"):
        for k, pc in ((0, "P5"), (1, "P95")):
            people.append((f"{sex} adult {pc}", dict(age="adult", sex=sex, stature=st[sex][k])))
    out = []
    for i, (label, kw) in enumerate(people[:n]):
        if i % 2 == 1:  # scoliotic trunk shift (to the right) and rotation, as in the example
            kw = dict(kw, lateral_shift=-0.008, axial_rotation=np.deg2rad(5.0))
            label += " scol."
        out.append((label, kw))
    return out


def fit_file(path: Path, synthetic: bool):
    opts = FitOptions(up="z", front="y") if synthetic else FitOptions()
    rings, rep = fit_scan_file(path, opts)
    return rings, rep.scan


def reach_axes(d) -> dict:
    return {m: [d.metrics.get(f"{m}.reach_axis.{a}", float("nan")) for a in AXES] for m in ("lower", "upper")}


def exports(design) -> str:
    """'yes' when every part of the design builds and passes the print checks (what
    ``brace-design export`` does, without writing files), else the one-line reason."""
    try:
        build_parts(design)
    except BraceDesignError as e:
        return f"no: {str(e)[:70]}"
    return "yes"


def run_one(label, path, synthetic, budget, before, prescription, export):
    rings, scan = fit_file(path, synthetic)
    rows = []
    if before:
        t = time.perf_counter()
        req = Requirements(surface_distance=scan_trunk_distance(scan, rings))
        d = optimise_anchors(rings, "L16-50-150", prescription.task("lower"),
                             task_upper=prescription.task("upper"), requirements=req,
                             budget=budget, suggest_actuators=False)
        rm, _ = design_reach(d, prescription, req)
        d = dataclasses.replace(d, metrics={**d.metrics, **rm})
        rows.append(("before", d, time.perf_counter() - t))
    t = time.perf_counter()
    d = optimise_brace(rings, scan=scan, budget=budget, prescription=prescription)
    rows.append(("after", d, time.perf_counter() - t))
    out = []
    for kind, d, sec in rows:
        w = d.provenance.get("wide", {})
        ch = w.get("chosen", {})
        moves = "-"
        if w.get("chosen_heights_mm"):
            base = w["candidates"]["fitted_heights_mm"]
            moves = "/".join(f"{w['chosen_heights_mm'][l] - base[l]:+.0f}" for l in ("pelvic", "mid", "upper"))
        mounts = ch.get("mounts", "shared" if len(d.mounts) == 18 else "separate")
        acts = "/".join(ch.get("actuators", [d.lower.actuator.name, d.upper.actuator.name]))
        sc = [d.metrics[f"{m}.scale"] for m in ("lower", "upper")]
        bind = []
        for m, s in zip(("lower", "upper"), sc):
            if s < 1.0:
                bind.append(f"{m[0]}:" + "+".join(d.provenance["modules"][m]["binding"]))
        ra = reach_axes(d)
        out.append(dict(patient=label, kind=kind, met=all(s >= 1.0 for s in sc), scale=sc, reach=ra,
                        acts=acts, mounts=mounts, moves=moves,
                        inv_kappa=[d.metrics[f"{m}.worst_inv_kappa"] for m in ("lower", "upper")],
                        binding=" ".join(bind) or "-", seconds=sec,
                        exports=exports(d) if export else "-"))
    return out


def fmt_row(r) -> str:
    lo = " ".join(f"{v:.2f}" for v in r["reach"]["lower"])
    up = " ".join(f"{v:.2f}" for v in r["reach"]["upper"])
    return (f"{r['patient']:<20} {r['kind']:<6} {'yes' if r['met'] else 'no':<3} "
            f"{r['scale'][0]:5.2f} {r['scale'][1]:5.2f}  [{lo}]  [{up}]  {r['acts']:<23} "
            f"{r['mounts']:<8} {r['moves']:<12} {r['inv_kappa'][0]:5.3f} {r['inv_kappa'][1]:5.3f}  "
            f"{r['seconds']:6.1f}  {r['exports'][:3]:<3}  {r['binding']}"
            + (f"  ({r['exports']})" if r['exports'].startswith("no") else ""))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="the example and 2 synthetic patients")
    ap.add_argument("--patients", type=int, default=None, help="synthetic patients (default 22, quick 2)")
    ap.add_argument("--budget", type=float, default=1.0)
    ap.add_argument("--prescription", default="default",
                    help="preset or file the 'after' run designs for (e.g. ellipsoid: today's task space)")
    ap.add_argument("--no-export", action="store_true", help="skip building the parts of each design")
    ap.add_argument("--before", action="store_true", help="also run today's search (fixed rings, "
                    "L16-50-150, shared mounts) at the same task space")
    args = ap.parse_args()
    n = args.patients if args.patients is not None else (2 if args.quick else 22)
    presc = load_prescription(args.prescription)
    header = (f"{'patient':<20} {'run':<6} {'met':<3} {'S_lo':>5} {'S_up':>5}  "
              f"{'lower reach x y z rx ry rz':<31}  {'upper reach x y z rx ry rz':<31}  "
              f"{'actuators lower/upper':<23} {'mounts':<8} {'rings mm':<12} {'1/k_l':>5} {'1/k_u':>5}  "
              f"{'time s':>6}  exp  binding")
    lines = [f"# feasibility benchmark, {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, "
             f"{cpu_model()}, {os.cpu_count()} cores, load average at start "
             f"{' '.join(f'{v:.1f}' for v in os.getloadavg())}, budget {args.budget}, "
             f"prescription {presc.name} (modes combined: {presc.combine})",
             "# reach: fraction of the prescription's semi-axis reached along each axis "
             "(min of both signs); rings: pelvic/mid/upper moves from the fitted heights; "
             "exp: every part builds and passes the print checks (parts.build_parts)",
             header]
    print("\n".join(lines), flush=True)
    rows = []
    tag = "" if args.prescription == "default" else "_" + re.sub(r"\W+", "_", Path(args.prescription).stem)
    out = ROOT / "benchmarks" / "results" / (("feasibility_quick" if args.quick else "feasibility") + tag + ".txt")
    partial = out.with_suffix(".partial.txt")
    todo = [("example", ROOT / "scans" / "example_torso.ply", False)]
    with tempfile.TemporaryDirectory() as tmp:
        for label, kw in population(n):
            p = Path(tmp) / (re.sub(r"\W+", "_", label) + ".ply")
            todo.append((label, p, kw))
        for label, path, kw in todo:
            if kw:
                make_torso(anthropometric_params(**kw)).save(path, units="mm")
            try:
                rs = run_one(label, path, bool(kw), args.budget, args.before, presc,
                             not args.no_export)
            except Exception as e:  # a benchmark row, not a crash: say what failed
                print(f"{label:<20} failed: {type(e).__name__}: {e}", flush=True)
                lines.append(f"{label:<20} failed: {type(e).__name__}: {e}")
                continue
            for r in rs:
                rows.append(r)
                s = fmt_row(r)
                print(s, flush=True)
                lines.append(s)
            # the table so far, so a stopped run keeps its rows
            partial.write_text("\n".join(lines + ["# (run in progress or stopped here)"]) + "\n")
    for kind in ("before", "after"):
        rr = [r for r in rows if r["kind"] == kind]
        if rr:
            met = sum(r["met"] for r in rr)
            ex = [r for r in rr if r["patient"] == "example"]
            ex_ok = sum(r["exports"] == "yes" for r in rr)
            s = (f"# {kind}: prescription met {met}/{len(rr)} ({met / len(rr):.0%}); "
                 f"exports {ex_ok}/{len(rr)}; example "
                 f"{'met' if ex and ex[0]['met'] else 'not met'}; median time "
                 f"{np.median([r['seconds'] for r in rr]):.1f} s; load average at end "
                 f"{' '.join(f'{v:.1f}' for v in os.getloadavg())}")
            print(s)
            lines.append(s)
    out.write_text("\n".join(lines) + "\n")
    partial.unlink(missing_ok=True)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
