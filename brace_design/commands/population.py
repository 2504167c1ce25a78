"""`brace-design population --n 40 --out DIR`: which share of patients each brace design fits.

Draws a synthetic population (ages, sexes, stature and BMI percentiles, optional scoliotic
shift / rotation; seeded, seed recorded) plus optional real scans, crosses it with actuators x
mount layouts x prescriptions, runs the cases as a sweep (local pool or Dask; progress with
counts and ETA; ``--resume`` after a kill) and writes ``population.parquet`` and
``summary.html`` in DIR (see ``brace_design.population``).
"""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer


def _ages(text: str) -> tuple:
    """"10-18,adult" -> (10, ..., 18, "adult")."""
    from ..errors import BraceDesignError
    out: list = []
    for part in filter(None, (p.strip() for p in text.split(","))):
        if part.lower() == "adult":
            out.append("adult")
            continue
        try:
            lo, _, hi = part.partition("-")
            out += list(range(int(lo), int(hi or lo) + 1))
        except ValueError:
            raise BraceDesignError(f"--ages {text!r}: {part!r} is not an age, a range such as "
                                   "10-18, or 'adult'") from None
    return tuple(dict.fromkeys(out))


def _pct_range(text: str, flag: str) -> tuple:
    from ..errors import BraceDesignError
    try:
        lo, hi = (float(x) for x in text.split("-"))
    except ValueError:
        raise BraceDesignError(f"{flag} {text!r} must be LO-HI percentiles, e.g. 5-95") from None
    return (lo, hi)


def run_population_cmd(out: Path, *, n: int = 40, seed: int = 0, ages: str = "10-18,adult",
                       female_share: float = 0.5, stature_percentiles: str = "3-97",
                       bmi_percentiles: str = "5-95", max_shift_mm: float = 0.0,
                       max_rotation_deg: float = 0.0, scans: tuple = (),
                       scan_units: Optional[str] = None, scan_up: Optional[str] = None,
                       scan_front: Optional[str] = None, actuators: tuple = (),
                       actuators_file: Optional[Path] = None, mounts: tuple = (),
                       prescriptions: tuple = (), search: str = "wide", budget: float = 0.02,
                       top_k: int = 1, polish: bool = True, dask: Optional[str] = None, workers: Optional[int] = None,
                       resume: bool = False, quiet: bool = False, console=None) -> dict:
    """The command's body as a function (CLI, tests). Returns ``run_population``'s dict."""
    from rich.console import Console

    from ..population import PopulationOptions, recorded_options, run_population
    from ..sweep.runner import check_out_dir
    from .sweep import summary_table, sweep_progress

    console = console or Console(highlight=False)
    out = Path(out).absolute()
    if resume:
        opts = recorded_options(out)
        if not quiet:
            console.print(f"resuming the population recorded in {out} (its options and seed "
                          f"{opts.seed}; options given now are not used)")
    else:
        d = PopulationOptions()
        opts = PopulationOptions(
            n=n, seed=seed, ages=_ages(ages), female_share=female_share,
            stature_percentiles=_pct_range(stature_percentiles, "--stature-percentiles"),
            bmi_percentiles=_pct_range(bmi_percentiles, "--bmi-percentiles"),
            max_shift_mm=max_shift_mm, max_rotation_deg=max_rotation_deg, scans=tuple(scans),
            scan_units=scan_units, scan_up=scan_up, scan_front=scan_front,
            actuators=tuple(actuators) or d.actuators,
            actuators_file=str(Path(actuators_file).absolute()) if actuators_file else None,
            mounts=tuple(mounts) or d.mounts, prescriptions=tuple(prescriptions) or d.prescriptions,
            search=search, budget=budget, top_k=top_k, polish=polish)
        check_out_dir(out, resume)  # before any work
    if not quiet:
        console.print(f"population: {opts.n} synthetic patients (seed {opts.seed})"
                      + (f" + {len(opts.scans)} scans" if opts.scans else "")
                      + f" x {len(opts.actuators)} actuators x {len(opts.mounts)} mount layouts x "
                      f"{len(opts.prescriptions)} prescriptions, {opts.search} search"
                      + (f" (top {opts.top_k})" if opts.search == "wide" else "") + ", results in "
                      f"{out}")
    with sweep_progress(console, quiet) as progress:
        res = run_population(opts, out, executor="dask" if dask else "local", address=dask,
                             workers=workers, progress=progress, resume=resume)
    if not quiet:
        console.print(summary_table(res["summary"]))
        console.print(f"summary: {res['html']}; rows: {out / 'population.parquet'}")
    return res


def register(app: typer.Typer) -> None:
    @app.command("population")
    def population_cmd(
        out: Path = typer.Option(..., "--out", "-o", help="Results folder (population.parquet, "
                                 "summary.html, the sweep's Parquet dataset and sweep.json)"),
        n: int = typer.Option(40, "--n", help="Synthetic patients to draw"),
        seed: int = typer.Option(0, "--seed", help="Seed of the draws (recorded)"),
        ages: str = typer.Option("10-18,adult", "--ages", help="Ages drawn from, e.g. "
                                 "10-18,adult or 12,13,14"),
        female_share: float = typer.Option(0.5, "--female-share", help="Probability of a "
                                           "female patient (0..1)"),
        stature_percentiles: str = typer.Option("3-97", "--stature-percentiles",
                                                help="Stature percentiles drawn from (LO-HI)"),
        bmi_percentiles: str = typer.Option("5-95", "--bmi-percentiles",
                                            help="BMI percentiles drawn from (LO-HI)"),
        max_shift: float = typer.Option(0.0, "--max-shift", help="Scoliotic thorax shift drawn "
                                        "in +-this (mm; 0 = none)"),
        max_rotation: float = typer.Option(0.0, "--max-rotation", help="Scoliotic thorax "
                                           "rotation drawn in +-this (deg; 0 = none)"),
        scan: List[Path] = typer.Option([], "--scan", help="A real torso scan to add as a "
                                        "patient (repeatable)"),
        scan_units: Optional[str] = typer.Option(None, "--scan-units", help="Units of the "
                                                 "scans (mm, cm, m; as brace-design fit)"),
        scan_up: Optional[str] = typer.Option(None, "--scan-up", help="Up axis of the scans"),
        scan_front: Optional[str] = typer.Option(None, "--scan-front", help="Front axis of the "
                                                 "scans"),
        actuator: List[str] = typer.Option([], "--actuator", "-a", help="Actuator to compare "
                                           "(repeatable; default L16-50-150 and L16-100-150)"),
        actuators_file: Optional[Path] = typer.Option(None, "--actuators-file",
                                                      help="More actuators (TOML/JSON)"),
        mounts: List[str] = typer.Option([], "--mounts", help="Mount layout: shared (18 "
                                         "mounts) or separate (24); repeatable; default shared"),
        prescription: List[str] = typer.Option([], "--prescription", "-p", help="Prescription "
                                               "preset or file (repeatable; default 'default')"),
        search: str = typer.Option("wide", "--search", help="wide (ring heights move, as "
                                   "optimise with a scan) or fixed (the fitted rings)"),
        budget: float = typer.Option(0.02, "--budget", help="Search effort per case (1 = "
                                     "optimise's default)"),
        top_k: int = typer.Option(1, "--top-k", help="Wide search: ring combinations per "
                                  "design given a full verified search (optimise uses 2; 1 is "
                                  "~1/3 faster, its shares a lower bound)"),
        polish: bool = typer.Option(True, "--polish/--no-polish", help="End each search with "
                                    "the compass polish on the fine pose set (--no-polish: ~half "
                                    "the time per case, far smaller reach at these budgets)"),
        dask: Optional[str] = typer.Option(None, "--dask", help="Run on a Dask cluster: a "
                                           "scheduler address (tcp://host:8786) or local-cluster"),
        workers: Optional[int] = typer.Option(None, "--workers", "-j", min=1,
                                              help="Worker processes (default: all CPUs)"),
        resume: bool = typer.Option(False, "--resume", help="Continue the population in --out "
                                    "(its recorded options and seed): run only missing cases"),
        quiet: bool = typer.Option(False, "--quiet", "-q"),
    ) -> None:
        """Population study: which share of patients each actuator / mount layout fits."""
        run_population_cmd(out, n=n, seed=seed, ages=ages, female_share=female_share,
                           stature_percentiles=stature_percentiles,
                           bmi_percentiles=bmi_percentiles, max_shift_mm=max_shift,
                           max_rotation_deg=max_rotation, scans=tuple(scan),
                           scan_units=scan_units, scan_up=scan_up, scan_front=scan_front,
                           actuators=tuple(actuator), actuators_file=actuators_file,
                           mounts=tuple(mounts), prescriptions=tuple(prescription),
                           search=search, budget=budget, top_k=top_k, polish=polish, dask=dask,
                           workers=workers,
                           resume=resume, quiet=quiet)
