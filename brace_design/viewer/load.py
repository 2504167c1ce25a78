"""Inputs of the viewer: a run folder or design.json, the scan, the kit, a SimLog.

All problems a user can fix raise :class:`~brace_design.errors.BraceDesignError` with one line
naming the file and the fix. Missing *optional* inputs found automatically (a scan whose recorded
path does not exist any more, a run without a kit) are notes, not errors; an input the user named
explicitly (``--scan``, ``--kit``, ``--simlog``) must load.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import BraceDesignError
from ..io import read_model, resolve_named_scan, sha256_file
from ..model import BraceDesign
from .scene import KitMesh, ScanGeometry

__all__ = ["ViewerInputs", "resolve_inputs", "load_scan", "load_kit", "load_simlog",
           "load_run_checks", "scan_to_patient", "T_scan_patient"]

SCAN_FACE_BUDGET = 200_000   # faces sent to the browser at most (vertex-clustering decimation)


@dataclass(frozen=True, eq=False)
class ViewerInputs:
    """Resolved inputs. Paths are None when not available; notes say why."""

    design: BraceDesign
    design_path: Path
    scan_path: Path | None = None
    kit_dir: Path | None = None
    simlog_path: Path | None = None
    rings_source: dict = field(default_factory=dict)
    notes: tuple[str, ...] = ()


def T_scan_patient(source: dict) -> np.ndarray | None:
    """(4, 4) ``T_scan_patient`` of a rings source (maps patient-frame points in m to the scan
    file's coordinates, in its own units), or None when the rings were not fitted from a scan."""
    T = source.get("T_scan_patient") if isinstance(source, dict) else None
    if T is None:
        return None
    T = np.asarray(T, float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)) or abs(np.linalg.det(T[:3, :3])) < 1e-12:
        raise BraceDesignError("rings source: T_scan_patient is not an invertible 4x4 transform; "
                               "re-run `brace-design fit` on the scan")
    return T


def scan_to_patient(points: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Scan-file points (N, 3) (file units) -> patient frame (N, 3) m with ``inv(T_scan_patient)``
    (T is a similarity: rotation x unit scale + translation)."""
    Ti = np.linalg.inv(np.asarray(T, float))
    P = np.asarray(points, float)
    return P @ Ti[:3, :3].T + Ti[:3, 3]


def resolve_inputs(path: str | Path, *, scan: str | Path | None = None, kit: str | Path | None = None,
                   simlog: str | Path | None = None) -> ViewerInputs:
    """``path`` is a ``brace-design run`` folder (``2_design/design.json``, optional
    ``1_rings/rings.json``, ``3_kit/kit.json``, ``4_sim/simlog.npz``), a folder holding a
    design.json (e.g. a kit), or a design.json; a ``simlog.npz`` beside a design.json (a
    ``replay`` folder) is played back. Explicit ``scan``/``kit``/``simlog`` win."""
    path = Path(path)
    notes: list[str] = []
    if not path.exists():
        raise BraceDesignError(f"{path}: no such run folder or design file; give a `brace-design run` "
                               "output folder or a design.json")
    run_dir = None
    if path.is_dir():
        run_dir = path
        for cand in (path / "2_design" / "design.json", path / "design.json"):
            if cand.is_file():
                design_path = cand
                break
        else:
            raise BraceDesignError(f"{path}: no 2_design/design.json or design.json in this folder; "
                                   "give a `brace-design run` output folder or a design.json")
    else:
        design_path = path
    if design_path.parent.name == "2_design" and (design_path.parent.parent / "1_rings").is_dir():
        run_dir = design_path.parent.parent        # RUN/2_design/design.json: still a run folder
    design = read_model(design_path, BraceDesign)
    source = dict(design.rings.source or {})
    named_by = design_path                 # the file whose rings name the scan
    if run_dir is not None and "T_scan_patient" not in source and (run_dir / "1_rings" / "rings.json").is_file():
        from ..model import RingSet
        named_by = run_dir / "1_rings" / "rings.json"
        source = dict(read_model(named_by, RingSet).source or {})

    scan_path = None
    if scan is not None:
        scan_path = Path(scan)
        if not scan_path.is_file():
            raise BraceDesignError(f"{scan_path}: no such scan file; give the scan the rings were "
                                   "fitted to (--scan)")
    elif source.get("file"):
        # the one resolver optimise and sweep use: relative to the naming file, then by sha256
        found = resolve_named_scan(named_by, source)
        scan_path = found.path
        if scan_path is None:
            notes.append(f"{found.how}; give it with --scan")
    else:
        notes.append("the rings record no scan file (entered by hand?); no scan shown")

    kit_dir = None
    if kit is not None:
        kit_dir = Path(kit)
        if not (kit_dir / "kit.json").is_file():
            raise BraceDesignError(f"{kit_dir}: no kit.json in this folder; give the folder written by "
                                   "`brace-design export` (--kit)")
    else:
        for cand in ([run_dir / "3_kit"] if run_dir is not None else []) + [design_path.parent]:
            if (cand / "kit.json").is_file():
                kit_dir = cand
                break

    simlog_path = None
    if simlog is not None:
        simlog_path = Path(simlog)
        if simlog_path.suffix.lower() not in ("", ".npz", ".parquet"):
            raise BraceDesignError(f"{simlog_path}: not a simulation log (expected simlog.npz); give "
                                   "the simlog.npz written by `brace-design simulate` (--simlog)")
        if not simlog_path.with_suffix(".npz").is_file():
            raise BraceDesignError(f"{simlog_path}: no such simulation log; give the simlog.npz written "
                                   "by `brace-design simulate` (--simlog)")
        simlog_path = simlog_path.with_suffix(".npz")
    elif run_dir is not None and (run_dir / "4_sim" / "simlog.npz").is_file():
        simlog_path = run_dir / "4_sim" / "simlog.npz"
    elif (design_path.parent / "simlog.npz").is_file():
        # DIR/design.json beside its log, as `replay` writes them
        simlog_path = design_path.parent / "simlog.npz"
    return ViewerInputs(design, design_path, scan_path, kit_dir, simlog_path, source, tuple(notes))


def load_scan(path: str | Path, source: dict, *, face_budget: int = SCAN_FACE_BUDGET
              ) -> tuple[ScanGeometry, list[str]]:
    """Read the scan file and map it into the patient frame with the rings source's
    ``T_scan_patient``. Returns (ScanGeometry in P (m), notes). Meshes above ``face_budget`` faces
    are decimated for the browser (vertex clustering). When the file is the one the rings were
    fitted to (same sha256), it is also re-read with ``scans.distance.scan_in_patient_frame``
    (``ScanGeometry.patient_scan``) so the leg-torso field is built exactly as the optimiser's."""
    from ..scans.scan import decimate_clustering, read_geometry

    path = Path(path)
    T = T_scan_patient(source)
    if T is None:
        raise BraceDesignError(f"{path}: the design's rings carry no T_scan_patient, so the scan cannot "
                               "be placed; fit the rings with `brace-design fit` on this scan")
    notes = []
    sha = source.get("sha256")
    digest = sha256_file(path)
    if sha and digest != sha:
        notes.append(f"{path.name} differs from the scan the rings were fitted to (sha256); "
                     "it may not line up")
    V, F, _ = read_geometry(path)
    P = scan_to_patient(V, T)
    full = None
    if F is not None and sha == digest:
        # the optimiser's own input for the trunk distance field: the same file, cleaned and
        # placed by the recorded units/axes (scans.distance.scan_in_patient_frame)
        from ..scans.distance import scan_in_patient_frame
        try:
            full = scan_in_patient_frame(path, source)
        except BraceDesignError as e:
            notes.append(f"the scan could not be re-read for the leg-torso field ({e}); the "
                         "displayed mesh is used")
    if F is not None and len(F) > face_budget:
        P, F, cell = decimate_clustering(P, F, face_budget)
        notes.append(f"scan decimated to {len(F)} faces for display (cell {cell * 1e3:.1f} mm)")
    return ScanGeometry(P, F, str(path), digest, full), notes


def load_kit(kit_dir: str | Path, design: BraceDesign) -> tuple[tuple[KitMesh, ...], list[str]]:
    """The kit's parts in the patient frame (m) at home: each STL (mm, print orientation) mapped by
    ``T_patient_from_ring @ inv(T_print_from_ring)`` from kit.json. Raises if the kit was built
    from another design (its mount joint centres differ from the design's anchors)."""
    import trimesh

    kit_dir = Path(kit_dir)
    try:
        manifest = json.loads((kit_dir / "kit.json").read_text())
        entries = manifest["parts"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise BraceDesignError(f"{kit_dir / 'kit.json'}: not a readable kit manifest ({e}); re-run "
                               "`brace-design export`") from None
    anchors = {}
    for geom, (lo, up) in ((design.lower, ("pelvic", "mid")), (design.upper, ("mid", "upper"))):
        for i in range(6):
            anchors[(geom.name, i, "base")] = (lo, geom.p_base[i])
            anchors[(geom.name, i, "platform")] = (up, geom.p_platform[i])
    out = []
    for e in entries:
        try:
            name, kind, ring, fname = e["name"], e["kind"], e["ring"], e["file"]
            T_PR = np.asarray(e["T_patient_from_ring"], float)
            T_print = np.asarray(e["T_print_from_ring"], float)
        except (KeyError, TypeError, ValueError) as err:
            raise BraceDesignError(f"{kit_dir / 'kit.json'}: part entry without {err}; re-run "
                                   "`brace-design export`") from None
        ring_T = design.rings[ring].T_PR if ring in ("pelvic", "mid", "upper") else None
        if ring_T is None or not np.allclose(T_PR, ring_T, atol=1e-6):
            raise BraceDesignError(f"{kit_dir}: part {name} sits on a {ring} ring placed elsewhere than "
                                   "in this design; the kit was built from another design - re-export "
                                   "it or leave out --kit")
        for j in e.get("joints", []):
            key = (j.get("module"), j.get("leg"), j.get("end"))
            if key in anchors and not np.allclose(j["centre_ring_m"], anchors[key][1], atol=1e-6):
                raise BraceDesignError(f"{kit_dir}: {name} holds {key[0]} leg {key[1]}'s {key[2]} joint "
                                       f"elsewhere than the design's anchor; the kit was built from "
                                       "another design - re-export it or leave out --kit")
        f = kit_dir / fname
        try:
            mesh = trimesh.load(f, file_type="stl", process=False, force="mesh")
        except Exception as err:  # noqa: BLE001 - any parser failure is a bad file to the user
            raise BraceDesignError(f"{f}: cannot be read as STL ({type(err).__name__}); re-run "
                                   "`brace-design export`") from None
        mesh.merge_vertices()              # STL repeats each vertex per face: 3x less to send
        M = T_PR @ np.linalg.inv(T_print)
        V = np.asarray(mesh.vertices, float) * 1e-3
        out.append(KitMesh(name, kind, ring, V @ M[:3, :3].T + M[:3, 3], np.asarray(mesh.faces)))
    return tuple(out), []


def load_simlog(path: str | Path):
    """A :class:`brace_design.sim.SimLog` from ``simlog.npz``; bad files -> one-line error."""
    from ..sim import SimLog

    path = Path(path)
    try:
        log = SimLog.load(path)
    except (OSError, ValueError, KeyError) as e:
        raise BraceDesignError(f"{path}: not a readable simulation log ({type(e).__name__}: {e}); "
                               "give the simlog.npz written by `brace-design simulate`") from None
    rp = np.asarray(log.ring_poses)
    if rp.ndim != 4 or rp.shape[1:] != (3, 4, 4) or len(rp) == 0 or len(log.t) != len(rp):
        raise BraceDesignError(f"{path}: simulation log has ring_poses of shape {rp.shape}, expected "
                               "(N, 3, 4, 4); re-run `brace-design simulate`")
    return log


def load_run_checks(design_path: str | Path) -> tuple[tuple[dict, ...], list[str]]:
    """The checks a run recorded for this design (``run.json`` ``checks``: the list the report
    shows), found next to ``RUN/2_design/design.json`` or beside a design.json; () with a note when
    there is none or it is unreadable (the viewer then shows its live checks only). A run.json
    whose design is another file (other sha256 in its stage record) is ignored with a note."""
    p = Path(design_path)
    run_dir = p.parent.parent if p.parent.name == "2_design" else p.parent
    f = run_dir / "run.json"
    if not f.is_file():
        return (), []
    try:
        doc = json.loads(f.read_text())
        checks = tuple(c for c in doc.get("checks", []) if isinstance(c, dict) and "name" in c
                       and "passed" in c)
    except (OSError, ValueError, AttributeError):
        return (), [f"{f}: unreadable run record; only the live checks are shown"]
    rel = f"{p.parent.name}/{p.name}"
    for st in doc.get("stages", []) or []:
        rec = (st.get("outputs") or {}).get(rel) if isinstance(st, dict) else None
        if rec and rec != sha256_file(p):
            return (), [f"{f} describes another {rel} (sha256 differs); its checks are not shown"]
    return checks, []
