"""One sweep case, start to finish, in whatever process runs it: scan -> rings -> anchors -> row.

:func:`run_case` is a top-level function of an importable module, so it pickles by reference for
``concurrent.futures`` (spawn start method) and for Dask workers. It never raises for a case's
own problem: a :class:`~brace_design.errors.BraceDesignError` becomes ``status = "failed"`` with
its one-line message, any other exception ``status = "error"`` with the exception type (a bug or
an environment problem, worth reporting); the row is returned either way.
"""

from __future__ import annotations

import dataclasses
import math
import os
import socket
import tempfile
import threading
import time
from datetime import datetime, timezone
from pathlib import Path

from ..errors import BraceDesignError
from ..results import DesignMetrics, binding_column
from ..stages.options import OptimiseOptions
from .spec import DEFAULT_WIDE_TOP_K

#: prefix of the ring-geometry columns: rings.<level>.{z_m, a_m, b_m}
RING_COLUMNS = ("z_m", "a_m", "b_m")


def package_version() -> str:
    try:
        from importlib.metadata import version
        return version("brace-design")
    except Exception:  # noqa: BLE001 - not installed: fall back to the source's version
        from .. import __version__
        return __version__


def _one_line(e: BaseException) -> str:
    msg = " ".join(str(e).split()) or type(e).__name__
    return msg if len(msg) <= 2000 else msg[:1997] + "..."


#: per-process cache of fitted rings: {key: RingSet}; cases that differ only in actuator, task,
#: layout or seed share one patient's rings (the fit is deterministic, RingSet is immutable)
_RINGS_CACHE: dict = {}
_RINGS_CACHE_SIZE = 8
_RINGS_LOCK = threading.Lock()


def patient_key(case) -> str:
    """Content hash (sha256 hex) of what a case's rings and trunk field depend on: the generator
    parameters of a synthetic patient, or the patient file's content hash, and the clearance.
    Cases that differ only in actuator, task, layout, prescription or seed share it, so they
    share the per-process caches (``_RINGS_CACHE``, ``_FIELD_CACHE``) and are batched into one
    task by the runner (see ``runner.plan_tasks``)."""
    import hashlib
    import json
    run = {k: v for k, v in case.run.items() if k not in ("actuators", "file", "scan_file")}
    text = json.dumps([run, case.inputs.get("patient_file_sha256"),
                       repr(case.inputs.get("clearance_m"))], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()



def fit_case_rings(case, timings: dict):
    """(RingSet, Scan or None) for a case, cached per process (see ``_RINGS_CACHE``): a synthetic
    torso written to a temporary PLY (mm) and fitted with ``fitting.fit_scan_file`` (axes given:
    the generator writes z up, y anterior), a scan file fitted the same way, or a rings.json read
    as is (no scan). The Scan is the fitted scan in the patient frame (``FitReport.scan``).
    ``timings`` receives time_scan_s, time_fit_s (s; ~0 when cached) and rings_cached."""
    key = patient_key(case)
    with _RINGS_LOCK:  # Dask workers may run several cases in threads of one process
        hit = _RINGS_CACHE.get(key)
    if hit is not None:
        timings.update(time_scan_s=0.0, time_fit_s=0.0, rings_cached=True)
        return hit
    got = _fit_case_rings(case, timings)
    timings["rings_cached"] = False
    with _RINGS_LOCK:
        while len(_RINGS_CACHE) >= _RINGS_CACHE_SIZE:
            _RINGS_CACHE.pop(next(iter(_RINGS_CACHE)))
        _RINGS_CACHE[key] = got
    return got


def _fit_case_rings(case, timings: dict):
    from ..io import read_model
    from ..model import RingSet
    from ..stages.fit import fit_rings
    from ..stages.options import FitOptions

    run, ins = case.run, case.inputs
    clearance_mm = ins["clearance_m"] * 1e3
    t = time.perf_counter()
    if "synthetic" in run:
        from ..scans.synthetic import anthropometric_params, make_torso
        s = dict(run["synthetic"])
        p = anthropometric_params(s.pop("age"), s.pop("sex"), s.pop("stature"), s.pop("girth_scale"),
                                  **s)
        torso = make_torso(p)
        timings["time_scan_s"] = time.perf_counter() - t
        with tempfile.TemporaryDirectory(prefix="brace_sweep_") as d:
            path = torso.save(Path(d) / f"torso_{case.case_id}.ply", units="mm")
            t = time.perf_counter()
            rings, rep = fit_rings(path, FitOptions(units="mm", up="z", front="y",
                                                    clearance_mm=clearance_mm))
        timings["time_fit_s"] = time.perf_counter() - t
        return rings, rep.scan
    timings["time_scan_s"] = 0.0
    if run["file_kind"] == "rings":
        rings, scan = read_model(run["file"], RingSet), None
    else:
        f = run["fit"]
        rings, rep = fit_rings(run["file"], FitOptions(units=f["units"], up=f["up"],
                                                       front=f["front"], clearance_mm=clearance_mm))
        scan = rep.scan
    timings["time_fit_s"] = time.perf_counter() - t
    return rings, scan


def case_requirements(case, rings, scan, timings: dict):
    """``anchors.requirements.Requirements`` for a case: the defaults, with the leg-torso
    clearance checked against the scan's trunk signed-distance field when the case's
    ``torso_model`` (the model the case uses, resolved from the spec's "auto" / "scan" / "rings"
    when the cases were expanded) is ``"scan"`` (``anchors.requirements.scan_trunk_distance``, as
    ``brace-design optimise``; a rings.json patient re-reads the scan it records, found unchanged
    by ``io.resolve_named_scan``), else against the rings' ellipse surrogate (``"rings"``). The field
    is cached per process and patient (cases differing in actuator, task or seed share it)."""

    req = OptimiseOptions().requirements()     # the optimise stage's defaults (defaults.py)
    t = time.perf_counter()
    if case.inputs["torso_model"] == "scan":

        key = patient_key(case)
        with _RINGS_LOCK:
            field = _FIELD_CACHE.get(key)
        if field is None:
            field = _scan_field(case, rings, scan, req.limits)
            with _RINGS_LOCK:
                while len(_FIELD_CACHE) >= _RINGS_CACHE_SIZE:
                    _FIELD_CACHE.pop(next(iter(_FIELD_CACHE)))
                _FIELD_CACHE[key] = field
        req = dataclasses.replace(req, surface_distance=field)
    timings["time_torso_s"] = time.perf_counter() - t
    return req


#: per-process cache of trunk distance fields, keyed like ``_RINGS_CACHE`` (one per patient)
_FIELD_CACHE: dict = {}


def _scan_field(case, rings, scan, limits):
    from ..anchors.requirements import scan_trunk_distance

    if scan is None:
        from ..errors import ScanError
        from ..io import resolve_named_scan
        from ..scans.distance import scan_in_patient_frame

        path = case.run.get("scan_file")
        if path is None or not Path(path).is_file():
            found = resolve_named_scan(case.inputs["patient_file"], rings.source)
            path, why = found.path, found.how
            if path is None:
                raise ScanError(f"torso_model 'scan': {why}; use torso_model = 'auto' or 'rings' "
                                "(ring surrogate), or give the scan under patients.files.scans")
        scan = scan_in_patient_frame(path, rings.source or {})
    return scan_trunk_distance(scan, rings, limits)


def design_case(case, rings, requirements=None, scan=None):
    """The optimise stage (:func:`brace_design.stages.optimise.optimise_design`, as ``run`` and
    ``optimise`` call it) with the case's settings; threads=1: parallelism is across cases. A
    partial design is a row, not an error (accept_partial). ``search = "wide"`` gives the stage
    the scan (patient frame, m) and the case's mount sharing, so the ring heights move in their
    windows (``anchors.wide``); the case's actuators stay fixed."""
    from ..errors import DesignError
    from ..model import ActuatorSpec
    from ..stages.optimise import optimise_design

    ins = case.inputs
    wide = ins.get("search", "fixed") == "wide"
    if wide and scan is None:
        raise DesignError("search 'wide' needs the patient's scan (this rings.json records none "
                          "found unchanged); use search = 'fixed' or give the scan")
    acts = {m: ActuatorSpec(**case.run["actuators"][m]) for m in ("lower", "upper")}
    opts = OptimiseOptions(top_k=int(ins.get("wide_top_k", DEFAULT_WIDE_TOP_K)),
                           actuator=acts["lower"], actuator_upper=acts["upper"],
                           seed=ins["seed"], budget=ins["budget"], objective=ins["objective"],
                           task_scale=ins["task_scale"], separate_mounts=not ins["shared_mid"],
                           asymmetric=not ins["symmetric"],
                           hole_pitch_mm=(ins["hole_pitch_m"] * 1e3) if ins["hole_pitch_m"] else None,
                           accept_partial=True, suggest=ins["suggest_actuators"],
                           polish=ins["polish"], baseline=ins["baseline"], threads=1,
                           prescription=ins.get("prescription") or "default",
                           fixed_rings=not wide, amplitude_fixes=False,  # rows hold no fixes
                           mounts="shared" if ins["shared_mid"] else "separate")
    return optimise_design(rings, opts, requirements=requirements or opts.requirements(),
                           scan=scan if wide else None)


def run_case(case, save_design: bool = False) -> dict:
    """Run one case. Returns ``{"row": flat dict, "design_json": str | None}``.

    Row: ``case_id``, ``case_index``, the case's input columns (SI), ``status`` (ok / failed /
    error), ``error`` (one line, None when ok), ``error_type``, ring geometry
    ``rings.<level>.{z_m, a_m, b_m}`` (patient frame, inner ellipse; the design's rings, which
    the wider search moves), the design's metrics (the
    ``BraceDesign.metrics`` names: ``lower.scale``, ``baseline.upper.gci``, ``ratio.lower.scale``
    ..., all float), ``min_scale`` (the smaller module scale), timings (s), ``worker``,
    ``finished_utc`` and ``brace_design_version``; ``time_cpu_s`` is the case's CPU time (s).
    """
    t0, c0 = time.perf_counter(), time.thread_time()
    timings: dict = {}
    row = {"case_id": case.case_id, "case_index": case.index, **case.inputs}
    design_json = None
    rings = None
    try:
        rings, scan = fit_case_rings(case, timings)
        req = case_requirements(case, rings, scan, timings)
        t = time.perf_counter()
        design = design_case(case, rings, req, scan)
        timings["time_optimise_s"] = time.perf_counter() - t
        rings = design.rings            # the wider search's rings sit at other heights
        typed = DesignMetrics.from_design(design)
        metrics = typed.to_flat()
        row.update(status="ok", error=None, error_type=None)
        row["min_scale"] = typed.min_scale
        for m, prov in (design.provenance.get("modules") or {}).items():
            # the constraints that stop the module's scale from growing (anchors.verify)
            row[binding_column(m)] = ",".join((prov or {}).get("binding") or [])
        if save_design:
            from ..model import to_json
            design_json = to_json(design)
    except BraceDesignError as e:
        row.update(status="failed", error=_one_line(e), error_type=type(e).__name__)
        metrics = {}
    except Exception as e:  # noqa: BLE001 - a case's crash is a row, not the sweep's end
        row.update(status="error", error=f"{type(e).__name__}: {_one_line(e)}",
                   error_type=type(e).__name__)
        metrics = {}
    if rings is not None:
        for lvl in ("pelvic", "mid", "upper"):
            r = rings[lvl]
            row[f"rings.{lvl}.z_m"] = float(r.p_PR[2])
            row[f"rings.{lvl}.a_m"] = float(r.a)
            row[f"rings.{lvl}.b_m"] = float(r.b)
    row.update(metrics)
    row["rings_cached"] = bool(timings.get("rings_cached", False))
    for k in ("time_scan_s", "time_fit_s", "time_torso_s", "time_optimise_s"):
        row[k] = float(timings.get(k, math.nan))
    row["time_total_s"] = time.perf_counter() - t0
    # CPU seconds of the thread that ran the case (its search and BLAS run in it): the
    # cost of a case, much less inflated by other load on the machine than its wall time
    row["time_cpu_s"] = time.thread_time() - c0
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    row["finished_utc"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
    row["brace_design_version"] = package_version()
    return {"row": row, "design_json": design_json}


def error_result(case, exc: BaseException) -> dict:
    """The row of a case whose worker could not return one (a Dask worker died on it ...)."""
    row = {"case_id": case.case_id, "case_index": case.index, **case.inputs, "status": "error",
           "error": f"{type(exc).__name__}: {_one_line(exc)} (the worker running this case died "
                    "or was lost; rerun with --resume --retry-failed)",
           "error_type": type(exc).__name__}
    for k in ("time_scan_s", "time_fit_s", "time_torso_s", "time_optimise_s", "time_total_s",
              "time_cpu_s"):
        row[k] = math.nan
    row.update(worker="", finished_utc=datetime.now(timezone.utc).isoformat(timespec="seconds"),
               brace_design_version=package_version())
    return {"row": row, "design_json": None}


#: thread-pool variables of the compiled libraries (OpenMP, OpenBLAS, MKL, Accelerate, numexpr,
#: numba), read once when each library loads: set to the worker's compute threads before its
#: process imports numpy or numba (the runner spawns its pool with them in the environment)
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
               "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS", "NUMBA_NUM_THREADS")
#: environment variable giving a sweep worker's compute threads (default 1: parallelism is
#: across cases; a case's search always runs with threads=1)
WORKER_THREADS_VAR = "BRACE_DESIGN_WORKER_THREADS"

_THREADS_SET: list = []

#: glibc ``mallopt`` parameters (malloc.h) and the values a sweep worker runs with: arrays up to
#: 32 MiB (the largest mmap threshold glibc accepts) come from the heap, and up to 256 MiB of
#: freed heap stays with the process
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
ALLOCATOR_SETTINGS = {_M_TRIM_THRESHOLD: 256 << 20, _M_MMAP_THRESHOLD: 32 << 20}
_ALLOCATOR: list = []     # [whether tune_allocator could set them], once per process


def tune_allocator() -> bool:
    """Keep a case's large temporary arrays on the heap in this process (glibc ``mallopt``):
    True when set, False where there is no glibc (macOS, Windows, musl: nothing to undo).

    Dask's nannies start their workers with ``MALLOC_TRIM_THRESHOLD_=65536`` (to hand memory
    back to the OS), which also fixes glibc's mmap threshold at 128 KiB: every array the dense
    verification makes (MBs, thousands per case) is then a fresh mmap whose pages fault in
    again. Measured on 2 cores: the verification's pose checks took 1.9-2.1x the CPU under that
    setting, and a Dask worker's case 107 CPU-s against 62 serial; with these settings the
    same checks ran at the default's speed. Set once per worker process, for every executor,
    so a worker on a user's cluster runs its cases as fast as the local pool."""
    if not _ALLOCATOR:
        import ctypes
        import ctypes.util

        name = ctypes.util.find_library("c")     # runs ldconfig: once per process
        try:
            mallopt = ctypes.CDLL(name).mallopt if name else None
        except (OSError, AttributeError):
            mallopt = None
        _ALLOCATOR.append(mallopt is not None
                          and all(mallopt(k, v) == 1 for k, v in ALLOCATOR_SETTINGS.items()))
    return _ALLOCATOR[0]


def worker_threads() -> int:
    """Compute threads per worker process: ``$BRACE_DESIGN_WORKER_THREADS`` or 1."""
    v = os.environ.get(WORKER_THREADS_VAR, "1")
    try:
        n = int(v)
    except ValueError:
        raise BraceDesignError(f"{WORKER_THREADS_VAR}={v!r} is not an integer; set it to the "
                               "compute threads per sweep worker (1 is best with one worker per "
                               "core)") from None
    if n < 1:
        raise BraceDesignError(f"{WORKER_THREADS_VAR}={n} must be >= 1")
    return n


def thread_environ(threads: int | None = None) -> dict:
    """{variable: value} pinning each compiled library's pool to ``threads`` (default
    :func:`worker_threads`) in a process started with it."""
    n = worker_threads() if threads is None else threads
    return {v: str(n) for v in THREAD_VARS} | {WORKER_THREADS_VAR: str(n)}


def limit_threads() -> dict:
    """Pin this worker process to :func:`worker_threads` compute threads, once per process:
    the variables for libraries not loaded yet, and ``threadpoolctl`` for BLAS / OpenMP pools
    already loaded (a Dask worker, or a pool whose parent imported numpy first, has them at the
    machine's core count: two workers x two BLAS threads on two cores oversubscribe). Returns
    {library: threads} as threadpoolctl then reports them."""
    if not _THREADS_SET:
        n = worker_threads()
        for k, v in thread_environ(n).items():
            os.environ[k] = v
        try:
            from threadpoolctl import threadpool_limits
            threadpool_limits(limits=n)      # not a context: the limit stays for the process
        except ImportError:                  # pragma: no cover - in the sweep extra
            pass
        tune_allocator()
        _THREADS_SET.append(n)
    try:
        from threadpoolctl import threadpool_info
        return {i["internal_api"]: i["num_threads"] for i in threadpool_info()}
    except ImportError:                      # pragma: no cover
        return {}


class serial_threads:
    """Context: this process's BLAS / OpenMP pools limited to :func:`worker_threads` compute
    threads while the serial executor runs cases in it, restored after (the caller's process
    keeps its own settings). The serial executor is the baseline a parallel run is measured
    against: it runs each case with the same one compute thread a pool or Dask worker gives it,
    so its rows are the workers' rows and a speed-up is per core, not per thread. The allocator
    settings of a worker (:func:`tune_allocator`) are applied too, and stay: glibc cannot hand
    back the previous ones."""

    def __init__(self):
        self._limits = None

    def __enter__(self):
        tune_allocator()
        try:
            from threadpoolctl import threadpool_limits
        except ImportError:                  # pragma: no cover - in the sweep extra
            return self
        self._limits = threadpool_limits(limits=worker_threads())
        return self

    def __exit__(self, *exc):
        if self._limits is not None:
            self._limits.restore_original_limits()


def init_worker() -> None:
    """Process-pool initializer: one compute thread per worker (see :func:`limit_threads`)."""
    limit_threads()


def run_cases(cases, save_design: bool = False) -> list[dict]:
    """Run a batch of cases (one task; the runner batches the cases of one patient, which share
    this process's ring and trunk-field caches) in this process, one compute thread. Returns
    the :func:`run_case` results in order."""
    limit_threads()
    return [run_case(c, save_design) for c in cases]
