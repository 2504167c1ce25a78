"""Will-it-export benchmark: the fast verdict ``mount_rules.export_check`` (no mesh boolean)
against the certain one ``parts.build_check`` (builds every part with every print check), on
the symmetric baseline of ``examples.girl_158_rings()`` (18 mounts) and a long-arm variant (20 mm
standoff, pelvic and upper joints 30 mm beyond the band's mid-plane). Prints a table and writes benchmarks/results/export_check.txt.

Run: ``python benchmarks/export_check.py [--repeats N]``. Wall-clock medians over repeats; the
machine is shared and noisy, the load average is printed. Target: export_check <= 1 s.
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import time
from pathlib import Path

from brace_design.anchors.baseline import symmetric_design
from brace_design.examples import girl_158_rings
from brace_design.mount_rules import export_check
from brace_design.parts import build_check

from _machine import cpu_model  # noqa: E402  (benchmarks/ is on sys.path when run as a script)

TARGET_S = 1.0


def median_time(fn, repeats: int) -> tuple[object, float]:
    out = fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return out, statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    rings = girl_158_rings()
    designs = {"baseline (18 mounts)": symmetric_design(rings),
               "long arms (18 mounts)": symmetric_design(rings, standoff=0.020, dz_pelvic=-0.030,
                                                         dz_upper=0.030)}
    rows = [f"export_check vs build_check  {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC",
            f"machine: {cpu_model()}, {os.cpu_count()} cores, python {platform.python_version()}, "
            f"load {os.getloadavg()[0]:.1f}",
            f"{'design':28s} {'export_check s':>15s} {'build_check s':>14s}  verdicts"]
    for name, d in designs.items():
        fast, t_fast = median_time(lambda: export_check(d), args.repeats)
        full, t_full = median_time(lambda: build_check(d), 1)
        rows.append(f"{name:28s} {t_fast:15.3f} {t_full:14.1f}  {fast.ok}/{full[0]} "
                    f"({'<=' if t_fast <= TARGET_S else '>'} {TARGET_S:g} s target)")
    text = "\n".join(rows)
    print(text)
    out = Path(__file__).resolve().parent / "results" / "export_check.txt"
    out.write_text(text + "\n")


if __name__ == "__main__":
    main()
