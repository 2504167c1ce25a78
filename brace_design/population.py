"""Population studies: which share of patients each brace design fits.

A synthetic population drawn from the anthropometry (``scans.synthetic.anthropometric_params``:
ANSUR II adults, 10-18 year olds scaled by CDC stature-for-age), each patient an age, a sex, a
stature percentile and a BMI percentile, optionally a scoliotic thorax shift and rotation, plus
optional real scans, crossed with actuators x mount layouts x prescriptions, is run as a sweep
(:func:`brace_design.sweep.run_sweep`: local pool or Dask, resumable Parquet) and summarised:
``population.parquet`` (one row per case, the patient's draw joined) and ``summary.html``
(share of patients whose prescription is met per design and age band, per-axis reach, binding
constraints, the best design per patient).

Draws (``numpy.random.default_rng(seed)``, one patient after the other, in this order): age
uniform among ``ages``; sex F with probability ``female_share``; stature percentile uniform in
``stature_percentiles`` -> stature = the generator's median for age and sex + z(p) x the
sweep's ``STATURE_SD`` (normal approximation); BMI percentile uniform in ``bmi_percentiles`` ->
``girth_scale = exp(z(p) * BMI_LOG_SD / 2)`` (at a given stature a trunk's cross-section area
grows with mass, so its girth with sqrt(BMI); ln BMI taken normal); thorax shift and rotation
uniform in +-``max_shift_mm`` / +-``max_rotation_deg`` (0: none).
"""

from __future__ import annotations

import base64
import dataclasses
import html
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import BraceDesignError
from .prescription import AXES as REACH_AXES
from .results import binding_column, reach_axis_key
from .sweep.spec import DEFAULT_WIDE_TOP_K

#: s.d. of ln(BMI) at a given age and sex: ANSUR II body mass has a CV of 0.16-0.17 (men and
#: women, all ages), most of it not explained by stature; CDC BMI-for-age spreads of 12-18 year
#: olds are similar. An approximation, stated in the module docstring and docs/sweep.md.
BMI_LOG_SD = 0.16
#: age bands of the summary (years; "adult" = the ANSUR II adult tables)
AGE_BANDS = (("10-12", 10, 12), ("13-15", 13, 15), ("16-18", 16, 18))
MOUNTS = ("shared", "separate")
#: what the summary ranks a patient's designs by (best first): the prescription met, then the
#: worst per-axis reach, then the smaller module scale
POPULATION_FILE = "population.parquet"
SUMMARY_FILE = "summary.html"


@dataclass(frozen=True)
class PopulationOptions:
    """A population study (edge units: mm, degrees, percentiles).

    n: synthetic patients; seed: the draws' seed (recorded). ages: ages drawn from (10..18 or
    "adult"). female_share: probability of F. stature_percentiles / bmi_percentiles: (lo, hi)
    ranges drawn uniformly. max_shift_mm / max_rotation_deg: scoliotic thorax shift / rotation
    drawn uniformly in +-max (0: none). scans: real torso scans added as patients (fitted with
    ``scan_units`` / ``scan_up`` / ``scan_front`` as ``brace-design fit``). actuators: catalogue
    names (or names in ``actuators_file``). mounts: ``shared`` (18 mounts) and/or ``separate``
    (24). prescriptions: preset names or files. search: ``wide`` (default: the ring heights move
    in their windows, ``anchors.wide``, as ``brace-design optimise`` with a scan) or ``fixed``
    (the fitted rings as they are). budget, polish, torso_model: the optimiser's (see
    ``sweep.OptimiserOptions`` / ``sweep.DesignSpace``). top_k: ring combinations per design
    the wider search gives a full, verified anchor search (``sweep.OptimiserOptions.wide_top_k``):
    1 by default, the best-screened one only (``brace-design optimise`` searches the best 2, at
    ~1.5x the time per case): a patient reported not met might be met on the second, so the
    shares are lower bounds of what ``optimise`` would find, measured alike for every design."""

    n: int = 40
    seed: int = 0
    ages: tuple = (10, 11, 12, 13, 14, 15, 16, 17, 18, "adult")
    female_share: float = 0.5
    stature_percentiles: tuple = (3.0, 97.0)
    bmi_percentiles: tuple = (5.0, 95.0)
    max_shift_mm: float = 0.0
    max_rotation_deg: float = 0.0
    scans: tuple = ()
    scan_units: str | None = None
    scan_up: str | None = None
    scan_front: str | None = None
    actuators: tuple = ("L16-50-150", "L16-100-150")
    actuators_file: str | None = None
    mounts: tuple = ("shared",)
    prescriptions: tuple = ("default",)
    search: str = "wide"
    budget: float = 0.02
    polish: bool = True
    torso_model: str = "auto"
    top_k: int = 1

    def __post_init__(self) -> None:
        def bad(msg: str):
            raise BraceDesignError(f"population: {msg}")
        if isinstance(self.n, bool) or not isinstance(self.n, int) or not 0 <= self.n <= 100_000:
            bad(f"--n {self.n!r} must be an integer 0..100000")
        if self.n == 0 and not self.scans:
            bad("no patients: give --n >= 1 or --scan FILE")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            bad(f"--seed {self.seed!r} must be an integer >= 0")
        ages = tuple("adult" if str(a).lower() == "adult" else a for a in self.ages)
        for a in ages:
            if a != "adult" and (isinstance(a, bool) or not isinstance(a, int) or not 10 <= a <= 18):
                bad(f"age {a!r} is not 10..18 or 'adult'; fix --ages (e.g. 10-18,adult)")
        if not ages:
            bad("--ages is empty; give e.g. 10-18,adult")
        object.__setattr__(self, "ages", ages)
        if not 0.0 <= self.female_share <= 1.0:
            bad(f"--female-share {self.female_share} must be in 0..1")
        for name in ("stature_percentiles", "bmi_percentiles"):
            lo, hi = getattr(self, name)
            if not 1.0 <= lo <= hi <= 99.0:
                bad(f"{name.replace('_', ' ')} {lo:g}-{hi:g} must satisfy 1 <= lo <= hi <= 99")
        if not 0.0 <= self.max_shift_mm <= 50.0:
            bad(f"--max-shift {self.max_shift_mm} mm must be in 0..50")
        if not 0.0 <= self.max_rotation_deg <= 30.0:
            bad(f"--max-rotation {self.max_rotation_deg} deg must be in 0..30")
        if not self.actuators:
            bad("no actuator; give --actuator NAME (repeatable)")
        for m in self.mounts:
            if m not in MOUNTS:
                bad(f"mounts {m!r} is not shared or separate")
        if self.search not in ("wide", "fixed"):
            bad(f"--search {self.search!r} is not wide or fixed")
        if not 0.0 < self.budget <= 10.0:
            bad(f"--budget {self.budget:g} must be in (0, 10]")
        if isinstance(self.top_k, bool) or not isinstance(self.top_k, int) or not 1 <= self.top_k <= 8:
            bad(f"--top-k {self.top_k!r} must be an integer 1..8")
        if not self.mounts or not self.prescriptions:
            bad("give at least one --mounts and one --prescription")
        object.__setattr__(self, "scans", tuple(str(Path(p).absolute()) for p in self.scans))
        for p in self.scans:
            if not Path(p).is_file():
                bad(f"--scan {p}: no such file; fix the path")

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v)
                for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> "PopulationOptions":
        known = {f.name for f in dataclasses.fields(cls)}
        # a study recorded before top_k existed ran the wider search's default (2)
        d = {"top_k": DEFAULT_WIDE_TOP_K, **d}
        return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()
                      if k in known})


@dataclass(frozen=True)
class Patient:
    """One drawn patient (SI): index in the population, age (years or "adult"), sex, stature
    (m) and its percentile, BMI percentile and the girth scale it gives, thorax shift (m, + to
    the patient's left) and rotation (rad); or a scan (``scan`` path, the rest NaN / "")."""

    index: int
    age: int | str
    sex: str
    stature_percentile: float
    stature_m: float
    bmi_percentile: float
    girth_scale: float
    lateral_shift_m: float
    axial_rotation_rad: float
    scan: str = ""

    @property
    def age_band(self) -> str:
        return age_band(self.age)


def age_band(age) -> str:
    """The summary's band of an age: "10-12", "13-15", "16-18", "adult" or "scan" (unknown)."""
    if age == "adult":
        return "adult"
    if age is None or (isinstance(age, float) and math.isnan(age)) or age == "":
        return "scan"
    for name, lo, hi in AGE_BANDS:
        if lo <= int(age) <= hi:
            return name
    return "scan"


def draw_patients(opts: PopulationOptions) -> list[Patient]:
    """The population's synthetic patients (see the module docstring), then one per scan."""
    from scipy.stats import norm

    from .sweep.spec import synthetic_stature

    rng = np.random.default_rng(opts.seed)
    out = []
    for i in range(opts.n):
        age = opts.ages[int(rng.integers(len(opts.ages)))]
        sex = "F" if rng.random() < opts.female_share else "M"
        p_st = float(rng.uniform(*opts.stature_percentiles))
        p_bmi = float(rng.uniform(*opts.bmi_percentiles))
        shift = float(rng.uniform(-1.0, 1.0)) * opts.max_shift_mm / 1e3
        rot = math.radians(float(rng.uniform(-1.0, 1.0)) * opts.max_rotation_deg)
        stature, _ = synthetic_stature(age, sex, None, p_st)
        girth = math.exp(norm.ppf(p_bmi / 100.0) * BMI_LOG_SD / 2.0)
        out.append(Patient(i, age, sex, p_st, round(stature, 4), p_bmi, round(girth, 4),
                           round(shift, 5), round(rot, 5)))
    nan = math.nan
    for j, p in enumerate(opts.scans):
        out.append(Patient(opts.n + j, "", "", nan, nan, nan, nan, nan, nan, scan=p))
    return out


def _design_space(opts: PopulationOptions):
    from .sweep.spec import DesignSpace
    return DesignSpace(actuator=tuple(opts.actuators), task_scale=(1.0,),
                       shared_mid=tuple(m == "shared" for m in opts.mounts),
                       prescription=tuple(opts.prescriptions), search=(opts.search,),
                       torso_model=(opts.torso_model,), actuators_file=opts.actuators_file)


def patient_spec(opts: PopulationOptions, p: Patient):
    """The sweep spec of one patient x every design (a grid; checked as if read from TOML)."""
    from .sweep.spec import FilePatients, OptimiserOptions, SweepSpec, SyntheticPatients

    common = dict(name="population", design=_design_space(opts),
                  optimiser=OptimiserOptions(budget=(opts.budget,), polish=opts.polish,
                                             baseline=False, wide_top_k=opts.top_k),
                  batch_size=8)
    if p.scan:
        spec = SweepSpec(files=FilePatients(scans=(p.scan,), units=opts.scan_units,
                                            up=opts.scan_up, front=opts.scan_front), **common)
    else:
        spec = SweepSpec(synthetic=SyntheticPatients(
            age=(p.age,), sex=(p.sex,), stature_m=(p.stature_m,), girth_scale=(p.girth_scale,),
            lateral_shift_m=(p.lateral_shift_m,), axial_rotation_rad=(p.axial_rotation_rad,)),
            **common)
    return spec.validated()


def population_cases(opts: PopulationOptions) -> tuple[list[Patient], list, dict, object]:
    """(patients, cases in patient order, {case_id: patient index}, the first patient's spec
    (the template recorded as spec.toml))."""
    patients = draw_patients(opts)
    cases, owner, template = [], {}, None
    for p in patients:
        spec = patient_spec(opts, p)
        template = template or spec
        for c in spec.cases():
            if c.case_id in owner:         # two identical draws: one set of cases
                continue
            owner[c.case_id] = p.index
            cases.append(dataclasses.replace(c, index=len(cases)))
    return patients, cases, owner, template


def run_population(opts: PopulationOptions, out_dir: str | Path, *, executor: str = "local",
                   address=None, workers: int | None = None, progress=None,
                   resume: bool = False) -> dict:
    """Draw the population, run its cases (``sweep.run_sweep``; with ``resume`` only the
    missing ones, the options then must be those recorded in ``out_dir``), write
    ``population.parquet`` and ``summary.html``. Returns {"summary": SweepSummary, "patients",
    "table" (pyarrow), "html": path}."""
    from .sweep import run_sweep
    from .sweep.runner import MANIFEST

    out = Path(out_dir).absolute()
    if resume and (out / MANIFEST).exists():
        import json
        rec = (json.loads((out / MANIFEST).read_text()).get("population") or {}).get("options")
        if rec is not None and PopulationOptions.from_dict(rec) != opts:
            raise BraceDesignError(f"{out}: holds a population drawn with other options; resume "
                                   "with the recorded ones (brace-design population --out DIR "
                                   "--resume alone) or choose a new --out")
    patients, cases, owner, template = population_cases(opts)
    extra = {"population": {"options": opts.to_dict(), "seed": opts.seed,
                            "n_patients": len(patients), "bmi_log_sd": BMI_LOG_SD,
                            "patients": [dataclasses.asdict(p) for p in patients],
                            "case_patient": owner}}
    summary = run_sweep(template, out, executor=executor, address=address, workers=workers,
                        progress=progress, resume=resume, cases=cases, manifest_extra=extra)
    table = joined_table(out, patients, owner)
    import pyarrow.parquet as pq
    tmp = out / f".{POPULATION_FILE}.tmp"
    pq.write_table(table, tmp)
    tmp.replace(out / POPULATION_FILE)
    page = write_summary(out, table, opts, summary)
    return {"summary": summary, "patients": patients, "table": table, "html": page}


def recorded_options(out_dir: str | Path) -> PopulationOptions:
    """The options of the population in ``out_dir`` (its sweep.json), for ``--resume``."""
    import json

    from .sweep.runner import MANIFEST
    p = Path(out_dir) / MANIFEST
    try:
        rec = json.loads(p.read_text())["population"]["options"]
    except (OSError, ValueError, KeyError, TypeError):
        raise BraceDesignError(f"{out_dir}: holds no population study to resume (no population "
                               "record in sweep.json); run without --resume") from None
    return PopulationOptions.from_dict(rec)


def joined_table(out: Path, patients: list[Patient], owner: dict):
    """The sweep's rows of this population with the patient's draw: ``patient_index``,
    ``age_band``, ``bmi_percentile``, ``drawn_stature_percentile``, ``mounts`` (shared /
    separate), ``reach_min`` (the smallest per-axis reach over both modules, a fraction of the
    prescribed amplitude) and ``met`` (prescription met, bool; False when not ok)."""
    import pyarrow as pa

    from .sweep import load_results
    t = load_results(out)
    by_index = {p.index: p for p in patients}
    rows = []
    for r in t.to_pylist():
        if r["case_id"] not in owner:
            continue
        p = by_index[owner[r["case_id"]]]
        reach = [r.get(reach_axis_key(m, a)) for m in ("lower", "upper") for a in REACH_AXES]
        reach = [x for x in reach if x is not None and math.isfinite(x)]
        r.update(patient_index=p.index, age_band=p.age_band, bmi_percentile=p.bmi_percentile,
                 drawn_stature_percentile=p.stature_percentile,
                 mounts="shared" if r.get("shared_mid") else "separate",
                 reach_min=min(reach) if reach else math.nan,
                 met=bool(r.get("status") == "ok" and (r.get("prescription.met") or 0) >= 1.0))
        rows.append(r)
    if not rows:
        return pa.table({"case_id": pa.array([], pa.string())})
    names = list(dict.fromkeys(k for r in rows for k in r))
    return pa.table({k: [r.get(k) for r in rows] for k in names})


# ------------------------------------------------------------------------------------------------
# the summary
# ------------------------------------------------------------------------------------------------


def design_label(r: dict) -> str:
    up = r.get("actuator_upper")
    act = r["actuator"] if up in (None, r["actuator"]) else f"{r['actuator']}/{up}"
    return f"{act}, {r['mounts']} mounts, {r.get('prescription') or 'default'}"


def share_met(rows: list[dict]) -> dict:
    """{design label: {band: (met, patients)}} over every band and "all": a patient counts
    once per design (its case of that design; met = prescription met)."""
    out: dict = {}
    for r in rows:
        d = out.setdefault(design_label(r), {})
        for band in (r["age_band"], "all"):
            m, n = d.get(band, (0, 0))
            d[band] = (m + int(bool(r["met"])), n + 1)
    return out


def best_per_patient(rows: list[dict]) -> list[dict]:
    """Per patient the best of its designs: met first, then the worst per-axis reach, then the
    smaller module scale (ok rows before failed ones)."""
    best: dict = {}

    def key(r):
        ok = r.get("status") == "ok"
        num = [x if x is not None and math.isfinite(x) else -1.0
               for x in (r.get("reach_min"), r.get("min_scale"))]
        return (ok, bool(r["met"]), *num)

    for r in rows:
        i = r["patient_index"]
        if i not in best or key(r) > key(best[i]):
            best[i] = r
    return [best[i] for i in sorted(best)]


def binding_counts(rows: list[dict]) -> dict:
    """{module: {constraint: ok cases where it binds}}."""
    out: dict = {}
    for r in rows:
        if r.get("status") != "ok":
            continue
        for m in ("lower", "upper"):
            for c in filter(None, (r.get(binding_column(m)) or "").split(",")):
                out.setdefault(m, {}).setdefault(c, 0)
                out[m][c] += 1
    return out


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    import matplotlib.pyplot as plt
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def _plots(rows: list[dict], shares: dict, binding: dict) -> dict:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    imgs = {}
    bands = [b for b in ("10-12", "13-15", "16-18", "adult", "scan")
             if any(b in d for d in shares.values())] + ["all"]
    labels = list(shares)
    fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(bands) * max(1, len(labels)) / 2), 3.6))
    w = 0.8 / max(1, len(labels))
    for k, lab in enumerate(labels):
        vals = [100.0 * shares[lab][b][0] / shares[lab][b][1] if b in shares[lab] else 0.0
                for b in bands]
        ax.bar(np.arange(len(bands)) + (k - (len(labels) - 1) / 2) * w, vals, w, label=lab)
    ax.set_xticks(np.arange(len(bands)), bands)
    ax.set_ylabel("patients with the prescription met (%)")
    ax.set_xlabel("age band (years)")
    ax.set_ylim(0, 100)
    ax.legend(fontsize=7)
    imgs["share"] = _png(fig)

    ok = [r for r in rows if r.get("status") == "ok"]
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    for ax, m in zip(axes, ("lower", "upper")):
        for k, lab in enumerate(labels):
            col = colours[k % len(colours)]
            data = [[r[reach_axis_key(m, a)] for r in ok if design_label(r) == lab
                     and r.get(reach_axis_key(m, a)) is not None] for a in REACH_AXES]
            pos = np.arange(len(REACH_AXES)) + (k - (len(labels) - 1) / 2) * w
            if any(data):
                ax.boxplot([d if d else [np.nan] for d in data], positions=pos, widths=w * 0.9,
                           manage_ticks=False, patch_artist=True,
                           boxprops={"facecolor": col, "alpha": 0.6},
                           medianprops={"color": "black"})
        ax.set_xticks(np.arange(len(REACH_AXES)), REACH_AXES)
        ax.axhline(1.0, color="grey", lw=0.8, ls="--")
        ax.set_title(f"{m} module: reach per axis")
        ax.set_xlabel("axis (x, y, z translation; rx, ry, rz rotation)")
    axes[0].set_ylabel("fraction of the prescribed amplitude")
    from matplotlib.patches import Patch
    axes[1].legend(handles=[Patch(color=colours[k % len(colours)], alpha=0.6, label=lab)
                            for k, lab in enumerate(labels)], fontsize=7)
    imgs["reach"] = _png(fig)

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.2))
    for ax, m in zip(axes, ("lower", "upper")):
        counts = binding.get(m, {})
        names = sorted(counts, key=lambda c: -counts[c])
        ax.bar(names, [counts[c] for c in names])
        ax.set_title(f"{m} module: binding constraints")
        ax.set_ylabel("ok cases")
        ax.tick_params(axis="x", rotation=30)
    imgs["binding"] = _png(fig)
    return imgs


def _table(head: list[str], body: list[list]) -> str:
    h = "".join(f"<th>{html.escape(str(x))}</th>" for x in head)
    b = "".join("<tr>" + "".join(f"<td>{html.escape(str(x))}</td>" for x in row) + "</tr>"
                for row in body)
    return f"<table><tr>{h}</tr>{b}</table>"


def _pct(m: int, n: int) -> str:
    return f"{100.0 * m / n:.0f}% ({m}/{n})" if n else "-"


def _f(x, fmt: str) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format(x + 0 if isinstance(x, float) else x, fmt)   # + 0: no "-0.0" for a zero shift


def write_summary(out: Path, table, opts: PopulationOptions, summary=None) -> Path:
    """``summary.html`` (self-contained: plots embedded as PNG) answering which design fits the
    most patients, per age band; returns its path."""
    rows = table.to_pylist() if table.num_rows and "met" in table.column_names else []
    shares = share_met(rows)
    binding = binding_counts(rows)
    best = best_per_patient(rows)
    imgs = _plots(rows, shares, binding) if rows else {}
    bands = [b for b in ("10-12", "13-15", "16-18", "adult", "scan")
             if any(b in d for d in shares.values())]
    reach = {lab: float(np.nanmedian([r["reach_min"] if r.get("reach_min") is not None else
                                      np.nan for r in rows if design_label(r) == lab] or [np.nan]))
             for lab in shares}
    # share met first; among equal shares (often all 0 at a small budget) the median worst reach
    ranked = sorted(shares, key=lambda lab: (-shares[lab]["all"][0] / shares[lab]["all"][1],
                                             -np.nan_to_num(reach[lab], nan=-1.0)))
    parts = [f"<h1>Population study ({len({r['patient_index'] for r in rows})} patients, "
             f"{len(rows)} cases)</h1>"]
    if ranked:
        top = ranked[0]
        m, n = shares[top]["all"]
        if m:
            parts.append(f"<p class='answer'><b>Fits the most patients:</b> {html.escape(top)}: "
                         f"prescription met for {_pct(m, n)} of the patients.</p>")
        else:
            parts.append(f"<p class='answer'><b>No design meets the prescription for any "
                         f"patient.</b> Closest: {html.escape(top)} (median worst per-axis reach "
                         f"{_f(reach[top], '.2f')} of the prescribed amplitude).</p>")
    st = {"ok": 0, "failed": 0, "error": 0}
    for r in rows:
        st[r["status"] if r["status"] in st else "error"] += 1
    parts.append(f"<p>cases ok {st['ok']}, failed {st['failed']} (no design possible), error "
                 f"{st['error']}; seed {opts.seed}; search {opts.search}"
                 + (f" (full search of the best {opts.top_k} screened ring combination"
                    f"{'s' if opts.top_k > 1 else ''} per design; a lower bound of what "
                    "brace-design optimise finds)" if opts.search == "wide" else "")
                 + f", budget {opts.budget:g}"
                 + (f"; wall time {summary.wall_s:.0f} s" if summary is not None else "")
                 + "</p>")
    parts.append("<h2>Share of patients whose prescription is met</h2>")
    parts.append(_table(["design (actuator, mounts, prescription)", *bands, "all",
                         "median worst axis reach"],
                        [[lab, *(_pct(*shares[lab][b]) if b in shares[lab] else "-"
                                 for b in bands), _pct(*shares[lab]["all"]),
                          _f(reach[lab], ".2f")] for lab in ranked]))
    for key, title in (("share", "Share met by age band"),
                       ("reach", "Per-axis reach (ok cases; 1 = the prescribed amplitude)"),
                       ("binding", "Binding constraints")):
        if key in imgs:
            parts.append(f"<h2>{title}</h2><img src='{imgs[key]}' alt='{html.escape(title)}'>")
    if binding:
        names = sorted({c for m in binding.values() for c in m})
        parts.append(_table(["module", *names], [[m, *(binding[m].get(c, 0) for c in names)]
                                                 for m in binding]))
    parts.append("<h2>Best design per patient</h2>")
    parts.append(_table(
        ["patient", "age", "sex", "stature mm (pct)", "BMI pct", "girth", "shift mm",
         "rotation deg", "best design", "met", "worst axis reach", "min scale", "status"],
        [[r["patient"], "adult" if r.get("adult") else _f(r.get("age_y"), ".0f"), r.get("sex"),
          f"{_f(1e3 * r['stature_m'] if r.get('stature_m') is not None else None, '.0f')} "
          f"({_f(r.get('drawn_stature_percentile'), '.0f')})", _f(r.get("bmi_percentile"), ".0f"),
          _f(r.get("girth_scale"), ".3f"),
          _f(1e3 * r["lateral_shift_m"] if r.get("lateral_shift_m") is not None else None, ".1f"),
          _f(math.degrees(r["axial_rotation_rad"]) if r.get("axial_rotation_rad") is not None
             else None, ".1f"),
          design_label(r), "yes" if r["met"] else "no", _f(r.get("reach_min"), ".2f"),
          _f(r.get("min_scale"), ".2f"), r["status"] + (f": {r['error']}" if r.get("error") else "")]
         for r in best]))
    style = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto}table{border-collapse:"
             "collapse;font-size:13px;margin:1em 0}td,th{border:1px solid #ccc;padding:3px 6px}"
             ".answer{font-size:1.15em}img{max-width:100%}")
    page = (f"<!doctype html><html><head><meta charset='utf-8'><title>brace-design population"
            f"</title><style>{style}</style></head><body>{''.join(parts)}</body></html>\n")
    from .io import atomic_write_text
    path = out / SUMMARY_FILE
    atomic_write_text(path, page)
    return path
