"""`brace-design sweep SPEC.toml --out DIR`: run a design-space sweep, results in Parquet.

Shows a progress bar (cases done, ok / failed, last case) and ends with a summary table (cases
ok / failed / error, median time per case, best and worst scale). A bad spec is one line naming
the field and the fix (exit 2). Cases that fail are rows of the results, not errors of the
command: it exits 0 once the sweep has run, whatever the cases' status.
"""

from __future__ import annotations

import contextlib
import math
from pathlib import Path
from typing import Optional

import typer


def summary_table(summary, console=None):
    """A rich Table of a :class:`~brace_design.sweep.SweepSummary` (also printed by the CLI)."""
    from rich.table import Table

    t = Table(title=f"sweep {summary.out_dir}", show_header=True, header_style="bold")
    t.add_column("")
    t.add_column("value", justify="right")
    t.add_row("cases in the spec", str(summary.n_cases))
    t.add_row("already done (skipped)", str(summary.n_skipped))
    t.add_row("run now", str(summary.n_run))
    t.add_row("ok", str(summary.n_ok))
    t.add_row("failed (design not possible)", str(summary.n_failed))
    t.add_row("error (crash, please report)", str(summary.n_error))
    t.add_row("median time per case (s)", "-" if math.isnan(summary.median_case_s)
              else f"{summary.median_case_s:.1f}")
    for label, v in (("best scale (min over modules)", summary.best),
                     ("worst scale (min over modules)", summary.worst)):
        t.add_row(label, "-" if v is None else f"{v[1]:.3f} (case {v[0]})")
    t.add_row("wall time (s)", f"{summary.wall_s:.1f}")
    return t


@contextlib.contextmanager
def sweep_progress(console, quiet: bool = False):
    """A rich progress bar (cases done / total, ok / failed / error counts, elapsed, ETA) as a
    ``run_sweep`` progress callback: ``with sweep_progress(console) as progress: ...``."""
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                               TimeElapsedColumn, TimeRemainingColumn)

    counts = {"ok": 0, "failed": 0, "error": 0}
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[counts]}"), TimeElapsedColumn(), TimeRemainingColumn(),
                  console=console, disable=quiet, transient=False) as prog:
        tid = prog.add_task("cases", total=None, counts="")

        def progress(done, total, row):
            if row is not None:
                counts[row["status"] if row["status"] in counts else "error"] += 1
            prog.update(tid, completed=done, total=total,
                        counts=f"ok {counts['ok']}  failed {counts['failed']}  "
                               f"error {counts['error']}")

        yield progress


def run_sweep(spec: Path, out: Path, *, dask: Optional[str] = None, workers: Optional[int] = None,
              resume: bool = False, retry_failed: bool = False, save_designs: bool = False,
              serial: bool = False, quiet: bool = False, console=None):
    """The command's body as a function (CLI, tests). Returns the SweepSummary."""
    from rich.console import Console

    from ..errors import BraceDesignError
    from ..sweep import run_sweep as _run, load_spec
    from ..sweep.runner import check_out_dir

    console = console or Console(highlight=False)
    if dask is not None and serial:
        raise BraceDesignError("--dask and --serial exclude each other; choose one executor")
    s = load_spec(spec)
    check_out_dir(Path(out).absolute(), resume)  # before the progress display starts
    n = len(s.cases())
    executor = "dask" if dask is not None else "serial" if serial else "local"
    if not quiet:
        console.print(f"sweep {s.name!r}: {n} cases ({s.sampling}), executor {executor}"
                      + (f" at {dask}" if dask else "") + f", results in {out}")
    with sweep_progress(console, quiet) as progress:
        summary = _run(s, out, executor=executor, address=dask, workers=workers,
                       progress=progress, resume=resume, retry_failed=retry_failed,
                       save_designs=save_designs or None)
    if not quiet:
        console.print(summary_table(summary))
        console.print(f"results: {out}/results/*.parquet (brace_design.sweep.load_results), "
                      f"manifest {out}/sweep.json")
    return summary


def register(app: typer.Typer) -> None:
    @app.command("sweep")
    def sweep_cmd(
        spec: Path = typer.Argument(..., help="Sweep spec (TOML; see examples/sweeps/example.toml)"),
        out: Path = typer.Option(..., "--out", "-o", help="Results folder (Parquet dataset, "
                                 "spec.toml, sweep.json)"),
        dask: Optional[str] = typer.Option(None, "--dask", help="Run on a Dask cluster: a "
                                           "scheduler address (tcp://host:8786) or local-cluster"),
        workers: Optional[int] = typer.Option(None, "--workers", "-j", min=1, help="Worker "
                                              "processes (default: all CPUs)"),
        resume: bool = typer.Option(False, "--resume", help="Continue a sweep in --out: run "
                                    "only the cases not yet in its results"),
        retry_failed: bool = typer.Option(False, "--retry-failed", help="With --resume, run "
                                          "failed cases again too"),
        save_designs: bool = typer.Option(False, "--save-designs", help="Write each case's "
                                          "design.json into DIR/designs/"),
        serial: bool = typer.Option(False, "--serial", help="Run in this process, one case at "
                                    "a time (debugging)"),
        quiet: bool = typer.Option(False, "--quiet", "-q"),
    ) -> None:
        """Batch design-space sweep: patients x actuators x task scales x layouts x seeds."""
        run_sweep(spec, out, dask=dask, workers=workers, resume=resume,
                  retry_failed=retry_failed, save_designs=save_designs, serial=serial,
                  quiet=quiet)
