"""Print-bed fit: find an orientation in which a part's bounding box fits the bed."""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.transform import Rotation


def _rz(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((len(a), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    return R


def _candidates() -> list[np.ndarray]:
    """Rotations to try, preferred first: as built (ring plane on the bed) with yaw steps, then
    the 24 axis-aligned orientations with yaw steps, then 2048 quasi-random rotations."""
    yaw = np.deg2rad(np.arange(0, 180, 2.0))
    flat = _rz(yaw)
    axes = Rotation.create_group("O").as_matrix()
    ax = np.einsum("yij,ajk->ayik", _rz(np.deg2rad(np.arange(0, 90, 5.0))), axes).reshape(-1, 3, 3)
    rnd = Rotation.from_quat(_sobol_quats(2048)).as_matrix()
    return [flat, ax] + list(np.array_split(rnd, 8))


def _sobol_quats(n: int) -> np.ndarray:
    from scipy.stats import qmc
    u = qmc.Sobol(3, scramble=True, seed=0).random(n)
    a, b, c = u.T
    return np.stack([np.sqrt(1 - a) * np.sin(2 * np.pi * b), np.sqrt(1 - a) * np.cos(2 * np.pi * b),
                     np.sqrt(a) * np.sin(2 * np.pi * c), np.sqrt(a) * np.cos(2 * np.pi * c)], 1)


_CANDS: list[np.ndarray] | None = None


def fit_bed(points: np.ndarray, bed, margin: float = 1e-3, quick: bool = False
            ) -> np.ndarray | None:
    """(3, 3) rotation R (points -> bed axes) whose bounding box of ``R @ points`` fits ``bed``
    (3,) less ``margin`` on every side, trying preferred orientations first; None if none fits.
    ``quick``: only the flat and axis-aligned orientations (no quasi-random ones; ~20x
    faster when nothing fits, and None may then be a false negative)."""
    global _CANDS
    if _CANDS is None:
        _CANDS = _candidates()
    pts = np.asarray(points, float)
    try:
        pts = pts[ConvexHull(pts).vertices]
    except (QhullError, ValueError):
        pass
    room = np.asarray(bed, float) - 2 * margin
    for chunk in (_CANDS[:2] if quick else _CANDS):
        q = np.einsum("kij,nj->kni", chunk, pts)
        ext = q.max(axis=1) - q.min(axis=1)
        ok = np.all(ext <= room, axis=1)
        if ok.any():
            return chunk[int(np.argmax(ok))]
    return None
