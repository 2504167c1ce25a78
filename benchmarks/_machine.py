"""What machine a benchmark ran on, for the header of its table (the figures mean little without
it: these machines are shared and noisy). The one implementation lives in the package, where the
sweep's manifest uses it too."""

from __future__ import annotations

from brace_design.sweep.runner import cpu_model

__all__ = ["cpu_model"]
