"""Export stage: ``design.json`` -> printable parts and the kit folder, below the CLI."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..actuator_body import KitClearance, kit_clearances
from ..io import check_output_dir, read_model
from ..model import BraceDesign
from ..parts import build_parts, write_kit
from ..results import KitSummary
from .options import ExportOptions

#: ``progress(step, done, total)``
Progress = Callable[[str, int, int], None]

#: Task-space boundary poses (plus home) at which the actuator outlines are measured against the
#: printed parts: the axis extremes come first in ``sample_task_space``'s order
KIT_CLEARANCE_POSES = 6


@dataclass(frozen=True)
class ExportSummary(KitSummary):
    """The kit's print-check figures plus ``clearance``: per module, the actuator outline against
    the printed ring and mount parts (``actuator_body.kit_clearances``) at home and
    :data:`KIT_CLEARANCE_POSES` boundary poses of the reached task space."""

    clearance: tuple[KitClearance, ...] = ()


def run_export(design_path: str | Path, out: str | Path, options: ExportOptions | None = None, *,
               progress: Progress | None = None, write_progress: Progress | None = None,
               force: bool = False):
    """Build and print-check every part of the design at ``design_path``, measure the actuator
    outlines against the built parts, and write the kit into ``out`` atomically (STL per part in
    mm, brace.3mf, bom.csv, design.json, kit.json, brace.png). Returns (PartSet, ExportSummary):
    the summary holds what the print checks and the clearance measured, for the report's
    checks. ``force``: a foreign ``out`` is moved aside, never deleted (see
    :func:`brace_design.io.atomic_output_dir`)."""
    o = options or ExportOptions()
    # a refused --out costs nothing: checked before the parts are built, again when writing
    check_output_dir(out, command="export", force=force, inputs=[design_path])
    design = read_model(design_path, BraceDesign)
    parts = build_parts(design, o.to_parts(), progress=progress)
    if progress is not None:
        progress("actuator clearance to the parts", 0, 1)
    clear = kit_clearances(design, parts, n_poses=KIT_CLEARANCE_POSES)
    write_kit(design, parts, out, progress=write_progress, png=o.png, force=force)
    kit = KitSummary.from_parts(design, parts)
    return parts, ExportSummary(**{f: getattr(kit, f) for f in kit.__dataclass_fields__},
                                clearance=tuple(clear[m] for m in ("lower", "upper")))
