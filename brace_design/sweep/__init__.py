"""brace_design.sweep: batch design-space sweeps (synthetic or scanned patients x actuators x
task-space scales x layouts x seeds), local process pool or Dask, resumable Parquet results.

    from brace_design.sweep import SweepSpec, run_sweep, load_results
    spec = SweepSpec.from_toml("examples/sweeps/example.toml")
    summary = run_sweep(spec, "out/sweep")                  # local pool, os.cpu_count() workers
    table = load_results("out/sweep")                        # pyarrow.Table, one row per case

See docs/sweep.md.
"""

from .results import load_results, to_numpy
from .runner import EXECUTORS, SweepSummary, run_sweep
from .spec import (Case, DesignSpace, FilePatients, OptimiserOptions, Range, SpecError, SweepSpec,
                   SyntheticPatients, count_cases, expand_cases, load_spec)
from .worker import run_case

__all__ = ["Case", "DesignSpace", "EXECUTORS", "FilePatients", "OptimiserOptions", "Range",
           "SpecError", "SweepSpec", "SweepSummary", "SyntheticPatients", "count_cases",
           "expand_cases", "load_results", "load_spec", "run_case", "run_sweep", "to_numpy"]
