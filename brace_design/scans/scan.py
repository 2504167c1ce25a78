"""Load a torso scan, choose its units and orientation, clean it: -> :class:`Scan`.

The returned scan is in the *aligned* frame: metres, axes of the patient frame (x to the
patient's right, y anterior, z up), z = 0 at the scan's lowest point, x/y = 0 at the centre of its
bounding box. The ring fit later moves the origin to the pelvic ring centre (patient frame P).

Handedness: the patient frame is right-handed (right = anterior x up), so ``T_scan_aligned`` is
a proper rotation (det +1) for any right-handed scan and printed geometry needs no mirror. (Seed
000 names x "to the patient's left" with y anterior and z up, which is a left-handed triple: the
printed brace would be the patient's mirror image; see docs/architecture.md section 3.)
"""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ScanError
from ..io import sha256_file
from . import sections as _sec

MESH_FORMATS = {".stl", ".ply", ".obj", ".off", ".glb", ".gltf", ".3mf"}
POINT_FORMATS = {".xyz", ".ply"}
UNIT_SCALE = {"m": 1.0, "cm": 0.01, "mm": 0.001}
#: plausible largest extent of a torso-only or full-body scan (m)
BODY_RANGE_M = (0.25, 2.6)
MIN_POINTS = 2000
DEFAULT_FACE_BUDGET = 400_000


@dataclass
class Scan:
    """A scan in the aligned frame (see module docstring).

    vertices: (n, 3) m. faces: (m, 3) int, or None for a point cloud.
    T_scan_aligned: (4, 4) maps aligned-frame points (m) to the file's coordinates (file units);
        its rotation part is a proper rotation (det +1): the patient frame is right-handed.
    info: provenance and the choices made (units, orientation, cleaning), JSON-friendly.
    """

    vertices: np.ndarray
    faces: np.ndarray | None
    T_scan_aligned: np.ndarray
    info: dict = field(default_factory=dict)
    _spacing: float | None = None

    @property
    def is_point_cloud(self) -> bool:
        return self.faces is None

    @property
    def top(self) -> float:
        return float(self.vertices[:, 2].max())

    @property
    def bottom(self) -> float:
        return float(self.vertices[:, 2].min())

    def sections(self, heights, with_points: bool = False,
                 bridge_max: float = _sec.DEFAULT_BRIDGE_MAX) -> list[_sec.Section]:
        """Horizontal sections at ``heights`` (m, aligned frame)."""
        if self.faces is None:
            if self._spacing is None:
                self._spacing = _sec.point_spacing(self.vertices)
            return _sec.slice_points(self.vertices, heights, with_points=with_points,
                                     spacing=self._spacing)
        return _sec.slice_mesh(self.vertices, self.faces, heights, with_points=with_points,
                               bridge_max=bridge_max)

    def translated(self, offset) -> "Scan":
        """A copy whose coordinates are shifted by ``-offset`` (m), e.g. into the patient frame."""
        offset = np.asarray(offset, float)
        T = self.T_scan_aligned.copy()
        T[:3, 3] = T[:3, :3] @ offset + T[:3, 3]
        return Scan(self.vertices - offset, self.faces, T, dict(self.info), self._spacing)


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------


def read_geometry(path: str | Path) -> tuple[np.ndarray, np.ndarray | None, str]:
    """Read vertices (n, 3) and faces (m, 3) (None for a point cloud) in the file's own units."""
    path = Path(path)
    if not path.exists():
        raise ScanError(f"{path}: no such file; check the path")
    if path.is_dir():
        raise ScanError(f"{path}: is a folder, not a scan file; pass the scan file itself")
    suffix = path.suffix.lower()
    if suffix not in MESH_FORMATS | POINT_FORMATS:
        raise ScanError(f"{path.name}: unknown scan format {suffix or '(no suffix)'!r}; export the "
                        "scan as STL, PLY, OBJ, OFF, GLB/GLTF, 3MF or XYZ")
    data = path.read_bytes()
    if len(data) == 0:
        raise ScanError(f"{path.name}: the file is empty; re-export the scan")
    if suffix == ".xyz":
        return _read_xyz(path, data), None, "xyz"
    import trimesh

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            # .gltf may reference buffers beside it: load by path so trimesh can resolve them
            src = str(path) if suffix == ".gltf" else io.BytesIO(data)
            geom = trimesh.load(src, file_type=suffix[1:], process=False,
                                force="mesh" if suffix not in (".ply",) else None)
    except Exception as e:  # noqa: BLE001 - any parser failure is a bad file to the user
        raise ScanError(f"{path.name}: cannot be read as {suffix[1:].upper()} ({type(e).__name__}: "
                        f"{str(e).splitlines()[0][:80] if str(e) else 'parse error'}); re-export the "
                        "scan or check that the file is not truncated") from None
    if isinstance(geom, trimesh.Scene):
        geoms = [g for g in geom.dump() if isinstance(g, trimesh.Trimesh)] if geom.geometry else []
        geom = trimesh.util.concatenate(geoms) if geoms else None
    if isinstance(geom, trimesh.Trimesh) and len(geom.faces) > 0:
        return np.asarray(geom.vertices, float), np.asarray(geom.faces, np.int64), suffix[1:]
    if isinstance(geom, trimesh.Trimesh) and len(geom.vertices) > 0:
        return np.asarray(geom.vertices, float), None, suffix[1:]
    if isinstance(geom, trimesh.PointCloud) and len(geom.vertices) > 0:
        return np.asarray(geom.vertices, float), None, suffix[1:]
    raise ScanError(f"{path.name}: contains no mesh or points; export the scan as a surface mesh "
                    "or point cloud")


def _is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def _read_xyz(path: Path, data: bytes) -> np.ndarray:
    try:
        txt = data.decode("utf-8", errors="strict")
        rows = [ln.replace(",", " ").split() for ln in txt.splitlines()
                if ln.strip() and not ln.lstrip().startswith(("#", "//"))]
        if rows and not _is_number(rows[0][0]):
            rows = rows[1:]  # a column header such as "x y z nx ny nz"
        P = np.array([[float(v) for v in r[:3]] for r in rows], float)
    except (UnicodeDecodeError, ValueError, IndexError):
        raise ScanError(f"{path.name}: not an XYZ point cloud (expected lines 'x y z'); re-export "
                        "the points as text") from None
    if P.ndim != 2 or P.shape[1] != 3:
        raise ScanError(f"{path.name}: not an XYZ point cloud (expected 3 numbers a line)")
    return P


# --------------------------------------------------------------------------------------------
# Units and orientation
# --------------------------------------------------------------------------------------------

_AXES = {"x": 0, "y": 1, "z": 2}


def parse_axis(spec: str) -> np.ndarray:
    """'x', '+y', '-z' ... -> unit vector (3,) in file coordinates."""
    s = str(spec).strip().lower()
    sign = -1.0 if s.startswith("-") else 1.0
    s = s.lstrip("+-")
    if s not in _AXES:
        raise ScanError(f"axis {spec!r} is not one of x, y, z, -x, -y, -z; e.g. --up y --front z")
    v = np.zeros(3)
    v[_AXES[s]] = sign
    return v


def axis_name(v: np.ndarray) -> str:
    i = int(np.argmax(np.abs(v)))
    if abs(abs(v[i]) - 1) < 1e-9:
        return ("-" if v[i] < 0 else "+") + "xyz"[i]
    return "[" + ", ".join(f"{c:+.3f}" for c in v) + "]"


def detect_units(extent: float, units: str | None = None) -> tuple[str, str]:
    """Pick mm/cm/m from the scan's largest extent (file units); returns (units, reason)."""
    if units is not None:
        u = units.lower()
        if u not in UNIT_SCALE:
            raise ScanError(f"units {units!r} are not mm, cm or m; pass --units mm|cm|m")
        size = extent * UNIT_SCALE[u]
        if not BODY_RANGE_M[0] <= size <= BODY_RANGE_M[1]:
            raise ScanError(f"the scan is {size:.2f} m across in {u} (given with --units), but a "
                            f"torso or body is {BODY_RANGE_M[0]}-{BODY_RANGE_M[1]} m; check --units "
                            "or the scan's scale")
        return u, f"given (--units {u}); largest extent {size * 1000:.0f} mm"
    fits = [u for u in ("mm", "cm", "m")
            if BODY_RANGE_M[0] <= extent * UNIT_SCALE[u] <= BODY_RANGE_M[1]]
    if not fits:
        raise ScanError(f"the scan's largest extent is {extent:.4g} file units ({extent:.3g} m if "
                        f"in m, {extent / 1000:.3g} m if in mm): not a plausible torso or body "
                        f"({BODY_RANGE_M[0]}-{BODY_RANGE_M[1]} m) in mm, cm or m; check the scan's "
                        "scale or pass --units")
    u = fits[0]
    return u, f"detected from the largest extent {extent:.4g} -> {extent * UNIT_SCALE[u] * 1000:.0f} mm"


def frame_from_axes(up: np.ndarray, front: np.ndarray) -> np.ndarray:
    """(3, 3) M with rows (right, anterior, up) in file coordinates; right = front x up, so M is a
    proper rotation (det +1)."""
    up = up / np.linalg.norm(up)
    front = front - up * (front @ up)
    if np.linalg.norm(front) < 1e-6:
        raise ScanError("--up and --front are the same axis; give two different axes, e.g. "
                        "--up y --front z")
    front /= np.linalg.norm(front)
    return np.stack([np.cross(front, up), front, up])


# --------------------------------------------------------------------------------------------
# Cleaning
# --------------------------------------------------------------------------------------------


def merge_duplicate_vertices(V, F, tol):
    q = np.round(V / tol).astype(np.int64)
    _, idx, inv = np.unique(q, axis=0, return_index=True, return_inverse=True)
    return V[idx], inv.reshape(-1)[F]


def _winding_consistent(F, nV) -> bool:
    """True when no directed edge is used twice (neighbouring faces agree on orientation)."""
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    k = np.sort(e[:, 0] * np.int64(nV) + e[:, 1])
    return not np.any(k[1:] == k[:-1])


def _face_areas(V, F):
    a = V[F[:, 1]] - V[F[:, 0]]
    b = V[F[:, 2]] - V[F[:, 0]]
    cx = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    cy = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    cz = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return 0.5 * np.sqrt(cx * cx + cy * cy + cz * cz)


def _cancel_duplicate_faces(F):
    """Collapse faces on the same three vertices: opposite orientations cancel (a fold made by
    clustering), so each vertex triple keeps |net orientation| <= 1 face. Keeps sections closed."""
    Fs = np.sort(F, axis=1)
    # orientation: +1 if F is a cyclic rotation of its sorted triple, -1 otherwise
    even = ((F[:, 0] == Fs[:, 0]) & (F[:, 1] == Fs[:, 1])) | \
        ((F[:, 1] == Fs[:, 0]) & (F[:, 2] == Fs[:, 1])) | ((F[:, 2] == Fs[:, 0]) & (F[:, 0] == Fs[:, 1]))
    sign = np.where(even, 1.0, -1.0)
    n = int(Fs.max()) + 1
    if n ** 3 < 2 ** 62:  # one int64 key per triple: a 1-D unique is much faster than axis=0
        k1 = (Fs[:, 0] * n + Fs[:, 1]) * n + Fs[:, 2]
        ukey, first, inv = np.unique(k1, return_index=True, return_inverse=True)
        key = Fs[first]
    else:
        key, inv = np.unique(Fs, axis=0, return_inverse=True)
    net = np.bincount(inv.reshape(-1), sign, len(key))
    keep = net != 0
    out = key[keep]
    neg = net[keep] < 0
    out[neg] = out[neg][:, ::-1]
    return out


def decimate_clustering(V, F, budget, total_area=None):
    """Vertex-clustering decimation to about ``budget`` faces: vertices are pooled in a cubic grid
    (cell from the surface area) and replaced by their mean; collapsed faces are dropped.
    Returns (V, F, cell size m)."""
    total_area = _face_areas(V, F).sum() if total_area is None else total_area
    cell = np.sqrt(2.2 * total_area / budget)
    for _ in range(6):
        g = np.floor((V - V.min(0)) / cell).astype(np.int64)
        dims = g.max(0) + 1
        _, inv = np.unique((g[:, 0] * dims[1] + g[:, 1]) * dims[2] + g[:, 2], return_inverse=True)
        inv = inv.reshape(-1)
        nv = inv.max() + 1
        Vn = np.zeros((nv, 3))
        np.add.at(Vn, inv, V)
        Vn /= np.bincount(inv, minlength=nv)[:, None]
        Fn = inv[F]
        ok = (Fn[:, 0] != Fn[:, 1]) & (Fn[:, 1] != Fn[:, 2]) & (Fn[:, 0] != Fn[:, 2])
        Fn = _cancel_duplicate_faces(Fn[ok])
        if len(Fn) <= budget * 1.05:
            return Vn, Fn, cell
        cell *= np.sqrt(len(Fn) / budget)
    return Vn, Fn, cell


def clean_mesh(V: np.ndarray, F: np.ndarray, *, face_budget: int = DEFAULT_FACE_BUDGET,
               min_piece_fraction: float = 0.02, name: str = "scan") -> tuple[np.ndarray, np.ndarray, dict]:
    """Drop NaN/inf vertices and their faces, merge duplicate vertices (STL), drop degenerate and
    out-of-range faces and pieces with < ``min_piece_fraction`` of the surface area; decimate
    above ``face_budget`` faces. Returns (V, F, notes)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    notes: dict = {"faces_in": int(len(F)), "vertices_in": int(len(V))}
    F = np.asarray(F, np.int64)
    if F.ndim != 2 or F.shape[1] != 3:
        raise ScanError(f"{name}: faces are not triangles; triangulate the mesh on export")
    bad_idx = (F < 0) | (F >= len(V))
    if bad_idx.any():
        F = F[~bad_idx.any(1)]
        notes["faces_out_of_range"] = int(bad_idx.any(1).sum())
    finite = np.isfinite(V).all(1)
    n_bad = int((~finite).sum())
    if n_bad:
        if n_bad > 0.01 * len(V):
            raise ScanError(f"{name}: {n_bad} of {len(V)} vertices ({100 * n_bad / len(V):.0f} %) are "
                            "NaN or inf: the export is corrupt; re-export the scan")
        F = F[finite[F].all(1)]
        notes["nonfinite_vertices_dropped"] = n_bad
    if len(F) and len(V) >= 3 * len(F) * 0.9:  # unindexed (STL-like): merge coincident vertices
        ext = np.ptp(V[finite], axis=0).max()
        V, F = merge_duplicate_vertices(np.where(finite[:, None], V, 0.0), F, ext * 1e-7)
        notes["merged_vertices"] = True
    area = _face_areas(V, F)
    used0 = np.zeros(len(V), bool)
    used0[F.ravel()] = True
    ext = float(np.ptp(V[used0], axis=0).max()) if len(F) else 0.0
    degenerate = (area <= (ext * 1e-9) ** 2) | (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | \
        (F[:, 0] == F[:, 2])
    if degenerate.any():
        F, area = F[~degenerate], area[~degenerate]
        notes["degenerate_faces_dropped"] = int(degenerate.sum())
    if len(F) == 0:
        raise ScanError(f"{name}: no valid triangles left after removing degenerate ones; "
                        "re-export the scan")
    # connected pieces by shared vertices
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]]])
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(len(V), len(V)))
    ncomp, lab = connected_components(g, directed=False)
    if ncomp > 1:
        fl = lab[F[:, 0]]
        a_comp = np.bincount(fl, area, ncomp)
        keep_c = a_comp >= min_piece_fraction * a_comp.max()
        drop = ~keep_c[fl]
        if drop.any():
            notes["small_pieces_dropped"] = int((~keep_c & (a_comp > 0)).sum())
            notes["small_piece_faces_dropped"] = int(drop.sum())
            F, area = F[~drop], area[~drop]
    used = np.zeros(len(V), bool)
    used[F.ravel()] = True
    remap = np.cumsum(used) - 1
    V, F = V[used], remap[F]
    if not _winding_consistent(F, len(V)):
        # some faces point inwards: section loops would not close. Re-orient (costly, rare).
        import trimesh

        m = trimesh.Trimesh(V, F, process=False)
        trimesh.repair.fix_winding(m)
        F = np.asarray(m.faces, np.int64)
        notes["winding_fixed"] = True
    if len(F) > face_budget:
        n_before = len(F)
        V, F, cell = decimate_clustering(V, F, face_budget, float(area.sum()))
        notes["decimated"] = {"faces_before": int(n_before), "budget": int(face_budget),
                              "cell_file_units": float(cell)}
    notes["faces_out"] = int(len(F))
    return V, F, notes


# --------------------------------------------------------------------------------------------
# Automatic orientation
# --------------------------------------------------------------------------------------------


def _apply_frame(P, F, M):
    """Points in the frame with rows M; faces re-wound when M mirrors (det < 0)."""
    Q = P @ M.T
    if F is not None and np.linalg.det(M) < 0:
        F = F[:, ::-1]
    return Q, F


def _trunklike_fraction(P: np.ndarray, axis: np.ndarray, faces, n: int = 24) -> tuple[float, list]:
    """Slice along ``axis`` and score how many sections look like a trunk (a roundish loop
    0.2-0.45 m across) -> (fraction, sections)."""
    up = axis
    helper = np.array([1.0, 0, 0]) if abs(up[0]) < 0.9 else np.array([0, 1.0, 0])
    front = np.cross(up, helper)
    M = frame_from_axes(up, front / np.linalg.norm(front))
    Q, faces = _apply_frame(P, faces, M)
    zs = np.linspace(Q[:, 2].min(), Q[:, 2].max(), n + 2)[1:-1]
    if faces is None:
        secs = _sec.slice_points(Q, zs)
    else:
        secs = _sec.slice_mesh(Q, faces, zs)
    good = 0
    for s in secs:
        if not s.loops:
            continue
        L = s.loops[0]
        w, d = sorted((L.width, L.depth))
        fill = L.area / max(w * d, 1e-12)
        if 0.15 <= d <= 0.48 and w / d >= 0.45 and fill > 0.6 and L.area > _sec.MIN_TRUNK_AREA:
            good += 1
    return good / n, secs


def guess_orientation(P: np.ndarray, faces, up: np.ndarray | None = None,
                      min_confidence: float = 0.5) -> tuple[np.ndarray, np.ndarray, dict]:
    """Guess (up, front) in file coordinates from the geometry (P in metres).

    Cues: (1) the up axis is the one whose perpendicular sections look like a trunk (principal
    axes, snapped to the file's axes when within 15 deg); (2) up points away from the end with
    more separate loops in its quarter of the height (legs, hanging arms and hands are below;
    neck and joined shoulders above); (3) the front axis is the trunk sections' short (depth) axis; (4) front points away
    from the buttocks: the posterior outline bulges more at the hip than at the waist (lumbar
    lordosis), the anterior much less. Each cue reports a confidence in [0, 1]; the guess is
    refused (ScanError) when any is below ``min_confidence``.
    """
    C = P - P.mean(0)
    w, vecs = np.linalg.eigh(np.cov(C[:: max(1, len(C) // 50000)].T))
    # candidates: the file's axes (scanners mostly write axis-aligned scans) and any principal
    # axis more than 20 deg from all of them; a file axis wins ties
    cands = [np.eye(3)[k] for k in range(3)]
    for k in range(3):
        v = vecs[:, k]
        if np.max(np.abs(v)) < np.cos(np.deg2rad(20)):
            cands.append(v)
    conf = {}
    if up is None:
        scores = []
        for i, v in enumerate(cands):
            s, _ = _trunklike_fraction(P, v, faces)
            scores.append(s + (1e-3 if i < 3 else 0.0))
        order = np.argsort(scores)[::-1]
        best = scores[order[0]]
        rivals = [scores[j] for j in order[1:] if abs(cands[j] @ cands[order[0]]) < np.cos(np.deg2rad(20))]
        second = max(rivals) if rivals else 0.0
        conf["up_axis"] = float(np.clip((best - second) / max(best, 1e-9), 0, 1)) if best > 0.3 else 0.0
        axis = cands[order[0]]
        # sign: more loops at the bottom
        _, secs = _trunklike_fraction(P, axis, faces, n=40)
        cnt = np.array([sum(1 for L in s.loops if L.area > 0.0008) for s in secs], float)
        q = len(cnt) // 4  # bottom and top quarters
        lo_c, hi_c = cnt[:q].mean(), cnt[-q:].mean()
        conf["up_sign"] = float(np.clip(abs(lo_c - hi_c) / 1.0, 0, 1))
        up = axis if lo_c >= hi_c else -axis
        up_given = False
    else:
        up_given = True
    # front: trunk sections' short axis, then the buttock cue for the sign
    others = [v for v in cands[:3] if abs(v @ up) < 0.5]
    if len(others) < 2:
        others = list(np.linalg.svd(np.eye(3) - np.outer(up, up))[0][:, :2].T)
    ratios, fronts = [], []
    for v in others[:2]:
        M = frame_from_axes(up, v)
        Q, FQ = _apply_frame(P, faces, M)
        zs = np.linspace(Q[:, 2].min(), Q[:, 2].max(), 32)[1:-1]
        secs = _sec.slice_points(Q, zs) if faces is None else _sec.slice_mesh(Q, FQ, zs)
        prof = _sec.profile_from_sections(secs)
        ok = prof.ok
        r = np.nanmedian(prof.depth[ok] / prof.width[ok]) if ok.any() else np.nan
        ratios.append(r)
        fronts.append((v, prof))
    if np.isnan(ratios).all():
        raise ScanError("cannot find a trunk to orient the scan; pass --up and --front (e.g. "
                        "--up z --front y)")
    k = int(np.nanargmin(ratios))
    v, prof = fronts[k]
    conf["front_axis"] = float(np.clip((0.92 - ratios[k]) / 0.15, 0, 1))
    # buttock cue: posterior outline bulges more at the hip than at the waist
    ok = np.nonzero(prof.ok)[0]
    z = prof.z[ok]
    n = len(ok)
    lower = ok[: max(3, n // 2)]
    i_hip = lower[np.nanargmax(prof.width[lower])]
    above = ok[(prof.z[ok] > prof.z[i_hip]) & (prof.z[ok] < prof.z[i_hip] + 0.6 * (z.max() - prof.z[i_hip]))]
    cue = 0.0
    if len(above):
        i_w = above[np.nanargmin(prof.width[above])]
        # box extents along the candidate front axis (y of that frame): centre +- depth/2
        ymin_h = prof.centre[i_hip, 1] - prof.depth[i_hip] / 2
        ymax_h = prof.centre[i_hip, 1] + prof.depth[i_hip] / 2
        ymin_w = prof.centre[i_w, 1] - prof.depth[i_w] / 2
        ymax_w = prof.centre[i_w, 1] + prof.depth[i_w] / 2
        cue = (ymin_w - ymin_h) - (ymax_h - ymax_w)  # > 0: posterior is -y, front is +v
    conf["front_sign"] = float(np.clip(abs(cue) / 0.006, 0, 1))
    front = v if cue >= 0 else -v
    info = {"confidence": conf, "cue_buttock_mm": round(cue * 1000, 1)}
    low = {k_: c for k_, c in conf.items() if c < min_confidence}
    if low:
        what = ", ".join(f"{k_} {c:.2f}" for k_, c in low.items())
        guess = f"--up {axis_name(up)} --front {axis_name(front)}"
        if "[" in guess:  # not along the file's axes: a generic example reads better
            guess = "--up z --front y"
        need = "--front" if up_given else "--up and --front"
        raise ScanError(f"cannot tell the scan's orientation with confidence ({what}; best guess "
                        f"{guess}); pass {need}, e.g. {guess}")
    return up, front, info


# --------------------------------------------------------------------------------------------
# Everything together
# --------------------------------------------------------------------------------------------


def prepare_scan(path: str | Path, *, units: str | None = None, up: str | None = None,
                 front: str | None = None, face_budget: int = DEFAULT_FACE_BUDGET,
                 timings: dict | None = None) -> Scan:
    """Read, scale, orient and clean a scan file -> :class:`Scan` (aligned frame, m)."""
    import time

    t0 = time.perf_counter()
    path = Path(path)
    V, F, fmt = read_geometry(path)
    sha = sha256_file(path)
    t1 = time.perf_counter()
    name = path.name
    info: dict = {"file": str(path), "sha256": sha, "format": fmt,
                  "kind": "point cloud" if F is None else "mesh"}
    if F is None:
        finite = np.isfinite(V).all(1)
        n_bad = int((~finite).sum())
        if n_bad > 0.01 * len(V):
            raise ScanError(f"{name}: {n_bad} of {len(V)} points are NaN or inf: the export is "
                            "corrupt; re-export the scan")
        V = V[finite]
        if len(V) < MIN_POINTS:
            raise ScanError(f"{name}: {len(V)} points is too few for a torso (need >= {MIN_POINTS}); "
                            "export the full-resolution scan")
        info["cleaning"] = {"points": int(len(V)), "nonfinite_points_dropped": n_bad}
    else:
        if len(V) < 4 or len(F) < 4:
            raise ScanError(f"{name}: only {len(F)} triangles: not a body scan; export the full scan")
        V, F, notes = clean_mesh(V, F, face_budget=face_budget, name=name)
        info["cleaning"] = notes
        if len(V) < 100:
            raise ScanError(f"{name}: {len(V)} vertices is too few for a torso; export the "
                            "full-resolution scan")
    t2 = time.perf_counter()
    extent = float(np.ptp(V, axis=0).max())
    u, reason = detect_units(extent, units)
    s = UNIT_SCALE[u]
    info["units"], info["units_reason"] = u, reason
    P = V * s
    if up is not None and front is not None:
        up_v, front_v = parse_axis(up), parse_axis(front)
        info["orientation"] = {"up": axis_name(up_v), "front": axis_name(front_v), "how": "given"}
    else:
        up_v = parse_axis(up) if up is not None else None
        up_v, front_v, oi = guess_orientation(P, F, up_v)
        info["orientation"] = {"up": axis_name(up_v), "front": axis_name(front_v),
                               "how": "given up, guessed front" if up is not None else "guessed", **oi}
    M = frame_from_axes(up_v, front_v)
    Q = P @ M.T
    lo, hi = Q.min(0), Q.max(0)
    off = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    Q = Q - off
    if F is not None and np.linalg.det(M) < 0:
        F = F[:, ::-1]  # the mirror flips the winding; keep outward normals
    T = np.eye(4)
    T[:3, :3] = M.T / s
    T[:3, 3] = M.T @ off / s
    info["handedness"] = "proper (right-handed patient frame)" if np.linalg.det(M) > 0 else "mirrored"
    if F is not None:
        # inverted normals (inside-out export) give clockwise loops: fix them here
        secs = _sec.slice_mesh(Q, F, np.linspace(0.2, 0.8, 5) * Q[:, 2].max())
        if not any(s_.loops for s_ in secs):
            flipped = _sec.slice_mesh(Q, F[:, ::-1], np.linspace(0.2, 0.8, 5) * Q[:, 2].max())
            if any(s_.loops for s_ in flipped):
                F = F[:, ::-1]
                info["cleaning"]["normals_flipped"] = True
    t3 = time.perf_counter()
    if timings is not None:
        timings.update(load=t1 - t0, clean=t2 - t1, orient=t3 - t2)
    return Scan(np.ascontiguousarray(Q), F, T, info)
