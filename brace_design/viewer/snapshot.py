"""A static picture of the viewer's scene (matplotlib, no browser, no GL): the same primitives the
viser adapter draws, for reports, CI artefacts and headless machines (``view --check --png``).
Painter's-order artefacts are possible (matplotlib sorts whole polygons)."""

from __future__ import annotations

import io

import numpy as np

from .scene import MeshPrim, PointsPrim, PoseView, Scene

__all__ = ["render_png"]


def _cylinder_tris(start, end, radius, n=12):
    d = end - start
    L = np.linalg.norm(d)
    u = d / L
    a = np.cross(u, [1.0, 0, 0] if abs(u[0]) < 0.9 else [0, 1.0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(u, a)
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = radius * (np.cos(th)[:, None] * a + np.sin(th)[:, None] * b)
    p0, p1 = start + ring, end + ring
    j = np.roll(np.arange(n), -1)
    return np.concatenate([np.stack([p0, p1, p1[j]], 1), np.stack([p0, p1[j], p0[j]], 1)])


def render_png(scene: Scene, view: PoseView | None = None, *, dpi: int = 110,
               max_scan_faces: int = 12000, elev: float = 18.0, azim: float = -62.0) -> bytes:
    """PNG bytes of ``scene`` at ``view`` (default home): scan (subsampled faces, translucent),
    ring and mount meshes moved by ``view.ring_delta``, legs coloured as in the viewer. Axes in mm."""
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    view = view or scene.home
    fig = Figure(figsize=(8, 8))
    ax = fig.add_subplot(projection="3d")
    light = np.array([0.4, -0.6, 0.7])
    light /= np.linalg.norm(light)
    allv = []

    def add(tri_m, rgb, alpha=1.0):
        tri = tri_m * 1e3
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
        shade = 0.5 + 0.5 * np.abs(n @ light)
        base = np.asarray(rgb, float) / 255
        fc = np.clip(base[None] * shade[:, None], 0, 1)
        ax.add_collection3d(Poly3DCollection(tri, facecolors=np.column_stack([fc, np.full(len(fc), alpha)]),
                                             edgecolor="none"))
        allv.append(tri.reshape(-1, 3))

    for p in scene.meshes:
        if isinstance(p, MeshPrim):
            D = view.ring_delta.get(p.attached_to, np.eye(4))
            V = p.vertices @ D[:3, :3].T + D[:3, 3]
            F = p.faces
            if p.kind == "scan" and len(F) > max_scan_faces:
                F = F[np.random.default_rng(0).choice(len(F), max_scan_faces, replace=False)]
            add(V[F], p.color, p.opacity if p.kind == "scan" else 1.0)
        elif isinstance(p, PointsPrim):
            P = p.points[:: max(1, len(p.points) // 20000)] * 1e3
            ax.scatter(*P.T, s=0.3, color=np.asarray(p.color) / 255, alpha=0.3)
    for c in view.legs:
        if c.kind == "body":
            add(_cylinder_tris(c.start, c.end, c.radius), c.color)
    for seg, col in zip(view.markers.points, view.markers.colors):
        ax.plot(*(seg * 1e3).T, color=np.asarray(col) / 255, lw=2.5)
    v = np.concatenate(allv) if allv else np.zeros((1, 3))
    c, r = (v.max(0) + v.min(0)) / 2, (v.max(0) - v.min(0)).max() / 2
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=elev, azim=azim)
    ax.set_xlabel("x, patient's right (mm)")
    ax.set_ylabel("y anterior (mm)")
    ax.set_zlabel("z up (mm)")
    n_bad = len(view.violations)
    ax.set_title(f"brace-design view: legs green ok / amber < 5 mm / red out of stroke; "
                 f"{n_bad} violation{'s' if n_bad != 1 else ''}", fontsize=9)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    return buf.getvalue()
