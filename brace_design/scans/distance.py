"""Signed distance to the patient's trunk surface from the scan, for the leg-torso clearance.

The anchor optimiser asks "how far is this point of an actuator body from the patient?" millions
of times, so the answer is precomputed on a regular grid and interpolated:

1. The scan (patient frame, metres) is sliced every ``slice_pitch`` between ``z_lo`` and ``z_hi``
   and the *trunk* loop of each section is kept (arms are separate loops at the ring levels; they
   move, and the upper ring's keep-outs already keep mounts from under them). A section whose trunk
   loop is missing, or much less convex than its neighbours (an arm merged into it near the
   axilla), is replaced by the nearest good one and counted in ``notes``.
2. Every loop is resampled at ``contour_step`` along its length; the unsigned distance of a grid
   node is its exact distance to that stack of sampled loops (in-plane distances per slice, then
   the lower envelope over slices). The surface between two slices ``slice_pitch`` apart (and
   between samples) is at most ``step**2 / (8 d)`` closer than the nearest sample at distance
   ``d``: 0.1 mm at 5 mm for 2 mm slices. Beyond ``max_distance`` nodes hold ``max_distance``.
3. The sign comes from a point-in-polygon test of each grid layer against its own slice's loop
   (grid layers are slices), negative inside.
4. Queries interpolate trilinearly (``scipy.ndimage.map_coordinates``, order 1). A signed distance
   is 1-Lipschitz and smooth away from the medial axis, so the interpolation error is of order
   ``h**2 * curvature / 8`` (~0.02 mm for a 4 mm grid on a 100 mm radius). Points outside the grid
   box get the value at the nearest box point plus their distance to the box (a lower bound on the
   true distance for points outside the trunk's box, which is what a clearance check needs).

``tests/scans/test_distance.py`` checks the field against trimesh's exact mesh signed distance.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ScanError
from ..io import sha256_file
from . import sections as _sec
from .scan import Scan, prepare_scan

#: Grid step (m) of the distance field and the slice pitch (m) it is built from.
DEFAULT_SPACING = 0.004
DEFAULT_SLICE_PITCH = 0.002
#: Resampling step (m) along each section's trunk loop.
DEFAULT_CONTOUR_STEP = 0.001
#: How far (m) the grid box extends beyond the trunk's bounding box in x and y.
DEFAULT_MARGIN_XY = 0.07
#: Distances are exact up to this (m); farther nodes hold this value (a lower bound), which keeps
#: the k-d tree queries local. Clearance checks only care about the first few centimetres.
DEFAULT_MAX_DISTANCE = 0.05
#: A section whose trunk loop is less convex than this (area / hull area), or whose area jumps by
#: more than ``_AREA_JUMP`` from its neighbour, is taken as an arm merged into the trunk.
_MIN_SOLIDITY = 0.93
_AREA_JUMP = 0.12


class ScanMismatch(ScanError):
    """The scan given is not (provably) the one a ring set was fitted to."""


@dataclass(frozen=True)
class TrunkDistanceField:
    """Signed distance (m, positive outside the body) to the trunk surface, patient frame.

    values: (nx, ny, nz) float32 at the grid nodes ``origin + spacing * (i, j, k)`` (m);
    origin: (3,) m; spacing: grid step (m); notes: what was replaced while building;
    source: provenance (scan file, sha256, settings) for the design's record.
    Call it with points (..., 3) in the patient frame (m) -> (...) signed distances (m).
    """

    values: np.ndarray
    origin: np.ndarray
    spacing: float
    notes: tuple[str, ...] = ()
    source: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("values", "origin"):
            a = np.array(getattr(self, name), dtype=np.float32 if name == "values" else float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.values.shape

    @property
    def upper(self) -> np.ndarray:
        """(3,) the far corner of the grid box (m)."""
        return self.origin + self.spacing * (np.array(self.values.shape) - 1)

    def __call__(self, pts: np.ndarray) -> np.ndarray:
        from scipy.ndimage import map_coordinates

        pts = np.asarray(pts, float)
        shp = pts.shape[:-1]
        flat = pts.reshape(-1, 3)
        inside_box = np.clip(flat, self.origin, self.upper)
        outside = np.linalg.norm(flat - inside_box, axis=1)
        idx = ((inside_box - self.origin) / self.spacing).T
        d = map_coordinates(self.values, idx, order=1, mode="nearest", prefilter=False)
        return (d + outside).reshape(shp)

    def describe(self) -> str:
        nx, ny, nz = self.values.shape
        return (f"trunk signed-distance field from the scan: {nx} x {ny} x {nz} nodes at "
                f"{self.spacing * 1e3:g} mm, z {self.origin[2] * 1e3:.0f} to {self.upper[2] * 1e3:.0f} mm")


def _resample_closed(P: np.ndarray, step: float) -> np.ndarray:
    """Points every ``step`` (m) along the closed polyline P (N, 2)."""
    Q = np.vstack([P, P[:1]])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Q, axis=0), axis=1))])
    n = max(int(np.ceil(s[-1] / step)), 8)
    t = np.linspace(0.0, s[-1], n, endpoint=False)
    return np.stack([np.interp(t, s, Q[:, 0]), np.interp(t, s, Q[:, 1])], -1)


def _area(P: np.ndarray) -> float:
    """Enclosed area (m^2) of the closed polyline P (N, 2) (shoelace)."""
    x, y = P[:, 0], P[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _solidity(P: np.ndarray) -> float:
    from scipy.spatial import ConvexHull

    return _area(P) / float(ConvexHull(P).volume)


def trunk_loops(scan: Scan, heights: np.ndarray) -> tuple[list[np.ndarray], list[str]]:
    """The trunk loop (N_k, 2) (m) of the scan's section at each height (m, the scan's frame),
    with bad sections replaced by the nearest good one. Returns (loops, notes)."""
    heights = np.asarray(heights, float)
    secs = scan.sections(heights, with_points=True)
    n = len(secs)
    loops: list[np.ndarray | None] = [None] * n
    # walk outwards from the largest section so the previous centroid guides the choice
    start = int(np.argmax([s.loops[0].area if s.loops else 0.0 for s in secs]))
    for rng in (range(start, n), range(start - 1, -1, -1)):
        prev = None if loops[start] is None else np.mean(loops[start], axis=0)
        for i in rng:
            L = _sec.trunk_loop(secs[i], prev)
            if L is None or L.points is None or len(L.points) < 6:
                continue
            loops[i] = np.asarray(L.points, float)
            prev = L.centroid
    good = np.array([p is not None for p in loops])
    if not good.any():
        raise ScanError("no trunk section found between the rings; check the scan covers the trunk "
                        "from below the pelvic ring to above the upper ring")
    area = np.array([0.0 if p is None else _area(p) for p in loops])
    sol = np.array([_solidity(p) if p is not None else 0.0 for p in loops])
    # an arm merging into the trunk: the loop suddenly grows and stops being convex. Mark from
    # the middle outwards so one merged section taints everything beyond it (arms stay merged).
    mid = n // 2
    for rng in (range(mid + 1, n), range(mid - 1, -1, -1)):
        ref = None
        for i in rng:
            if not good[i]:
                continue
            if ref is not None and (sol[i] < _MIN_SOLIDITY or area[i] > (1 + _AREA_JUMP) * area[ref]):
                good[i] = False
                continue
            ref = i
    notes = []
    bad = np.flatnonzero(~good)
    if len(bad):
        gi = np.flatnonzero(good)
        for i in bad:
            loops[i] = loops[int(gi[np.argmin(np.abs(gi - i))])]
        notes.append(f"{len(bad)} of {n} sections (z {heights[bad].min() * 1e3:.0f} to "
                     f"{heights[bad].max() * 1e3:.0f} mm) had no clean trunk loop (arm merged or "
                     "hole); the nearest clean section was used")
    return loops, notes  # type: ignore[return-value]


def trunk_distance_field(scan: Scan, z_lo: float, z_hi: float, *, spacing: float = DEFAULT_SPACING,
                         slice_pitch: float = DEFAULT_SLICE_PITCH,
                         contour_step: float = DEFAULT_CONTOUR_STEP,
                         margin_xy: float = DEFAULT_MARGIN_XY,
                         max_distance: float = DEFAULT_MAX_DISTANCE, workers: int = 2) -> TrunkDistanceField:
    """Build the field over heights [z_lo, z_hi] (m, the scan's frame, e.g. the patient frame of
    ``fitting.rings.FitReport.scan``). See the module docstring for the method and its accuracy."""
    from matplotlib.path import Path as MplPath
    from scipy.spatial import cKDTree

    if not (z_hi > z_lo):
        raise ScanError(f"distance field: empty height range {z_lo * 1e3:.0f}-{z_hi * 1e3:.0f} mm")
    if scan.faces is None:
        raise ScanError("the leg-torso clearance from the scan needs a mesh scan, not a point cloud; "
                        "mesh the cloud or run without the scan (ring surrogate)")
    ratio = max(int(round(spacing / slice_pitch)), 1)
    slice_pitch = spacing / ratio
    nz = int(np.ceil((z_hi - z_lo) / spacing)) + 1
    zs = z_lo + slice_pitch * np.arange((nz - 1) * ratio + 1)
    loops, notes = trunk_loops(scan, zs)
    allxy = np.concatenate(loops)
    lo_xy = allxy.min(0) - margin_xy
    hi_xy = allxy.max(0) + margin_xy
    nx, ny = (np.ceil((hi_xy - lo_xy) / spacing).astype(int) + 1)
    origin = np.array([lo_xy[0], lo_xy[1], z_lo])
    gx = origin[0] + spacing * np.arange(nx)
    gy = origin[1] + spacing * np.arange(ny)
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    XY = np.c_[X.ravel(), Y.ravel()]
    # In-plane distance of every grid column to every slice's loop (2-D trees on one curve each
    # are fast; a 3-D tree over all slices is not: the samples lie on a thin surface), then the
    # exact 3-D distance to the stack of loops as the lower envelope over slices:
    # d(x, y, z) = min_k sqrt(d_k(x, y)^2 + (z - z_k)^2).
    d2 = np.empty((len(zs), len(XY)))
    for k, p in enumerate(loops):
        d, _ = cKDTree(_resample_closed(p, contour_step)).query(
            XY, distance_upper_bound=max_distance, workers=workers)
        d2[k] = np.minimum(d, max_distance)
    d2sq = d2 * d2
    values = np.empty((nx, ny, nz), np.float32)
    for k in range(nz):
        z = z_lo + k * spacing
        dz = zs - z
        near = np.abs(dz) < max_distance
        d = np.sqrt((d2sq[near] + (dz[near] ** 2)[:, None]).min(axis=0))
        d = np.minimum(d, max_distance)
        inside = MplPath(loops[k * ratio]).contains_points(XY)
        values[:, :, k] = np.where(inside, -d, d).reshape(nx, ny)
    src = {"kind": "scan signed-distance field", "spacing_m": spacing, "slice_pitch_m": slice_pitch,
           "z_range_m": [float(z_lo), float(origin[2] + spacing * (nz - 1))],
           "file": scan.info.get("file"), "sha256": scan.info.get("sha256")}
    return TrunkDistanceField(values, origin, spacing, tuple(notes), src)


def scan_in_patient_frame(path, source: dict) -> Scan:
    """Re-read the scan a ring set was fitted to, in that ring set's patient frame (m).

    source: ``RingSet.source`` as written by ``brace-design fit`` (file sha256, units, axes and
    ``T_scan_patient``, which maps patient-frame points to the file's coordinates). The file must
    be the same one (same sha256); the recorded units and axes are used, so nothing is guessed.
    """
    path = Path(path)
    if not path.is_file():
        raise ScanError(f"{path}: scan not found; pass the scan the rings were fitted to (--scan)")
    want = (source or {}).get("sha256")
    if want is None or "T_scan_patient" not in (source or {}):
        raise ScanMismatch("the rings do not record which scan they were fitted to (no sha256 / "
                        "T_scan_patient in rings.json); re-fit them with brace-design fit")
    got = sha256_file(path)
    if got != want:
        raise ScanMismatch(f"{path.name} is not the scan the rings were fitted to (sha256 {got[:12]}... "
                        f"vs {want[:12]}... in rings.json); pass that scan or re-fit the rings")
    orient = source.get("orientation") or {}
    scan = prepare_scan(path, units=source.get("units"), up=orient.get("up"), front=orient.get("front"))
    T_scan_patient = np.asarray(source["T_scan_patient"], float)
    # T_scan_patient = T_scan_aligned @ translation(origin): recover the origin (aligned frame)
    T_al_pat = np.linalg.solve(scan.T_scan_aligned, T_scan_patient)
    if not np.allclose(T_al_pat[:3, :3], np.eye(3), atol=1e-9):
        raise ScanError(f"{path.name}: the recorded scan-to-patient transform does not match the "
                        "recorded axes; re-fit the rings with brace-design fit")
    return scan.translated(T_al_pat[:3, 3])
