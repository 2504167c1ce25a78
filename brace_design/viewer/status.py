"""The viewer's status panel (legend + every check, live) and its "capture PNG" action, kept out
of the viser adapter so they are testable without a server.

The panel lists, with pass/FAIL, the worst figure and its limit: the checks of the pose on screen
(:func:`~.scene.pose_checks`: stroke, U-joint bend, leg-leg, leg-band, leg-torso) and, when the
viewer was opened on a run folder, the run's recorded checks (``run.json``, the same list as the
report's), so the viewer and the report cannot disagree about the design.
"""

from __future__ import annotations

import html
import time
from pathlib import Path

import numpy as np

from .scene import AMBER, GREEN, MAGENTA, RED, PoseView, Scene, pose_checks

__all__ = ["status_html", "capture_png", "legend_html"]


def _sw(rgb) -> str:
    return (f"<span style='display:inline-block;width:.8em;height:.8em;background:rgb{tuple(rgb)};"
            "border-radius:2px;vertical-align:-1px'></span>")


def legend_html() -> str:
    """The colour legend of legs, joints and markers."""
    return (f"<div data-role='legend'>{_sw(GREEN)} in stroke &nbsp;{_sw(AMBER)} &lt; 5 mm from a "
            f"stroke end &nbsp;{_sw(RED)} out of stroke &nbsp;{_sw(MAGENTA)} actuator body clashes "
            "(another leg, a ring band or the trunk). Joints: the same against the U-joint bend "
            "limit. Lines: bodies &lt; 5 mm apart.</div>")


def _f(c, key, default=None):
    return c.get(key, default) if isinstance(c, dict) else getattr(c, key, default)


def _rows(checks) -> str:
    out = []
    for c in checks:
        ok = bool(_f(c, "passed"))
        v, thr, unit = _f(c, "value"), _f(c, "threshold"), _f(c, "unit") or ""
        # a unitless figure (1/kappa 0.029 against 0.02) needs its digits: "0.0" would read as failing
        val = "" if v is None else (f"{v:.1f} {unit}" if unit else f"{v:.3g}")
        lim = "" if thr is None else f"{'&le;' if _f(c, 'sense') == 'max' else '&ge;'} {thr:g} {unit}"
        col = "#0a7d20" if ok else "#b00020"
        out.append(f"<tr title='{html.escape(str(_f(c, 'detail', '')))}'>"
                   f"<td>{html.escape(str(_f(c, 'name', '')))}</td>"
                   f"<td style='color:{col};font-weight:700'>{'pass' if ok else 'FAIL'}</td>"
                   f"<td style='text-align:right'>{val}</td><td style='text-align:right'>{lim}</td></tr>")
    return "".join(out)


def status_html(view: PoseView, design, torso=None, run_checks=(), last_capture=None) -> str:
    """HTML of the panel's top: legend, the pose's checks, the run's recorded checks (if any),
    the last capture, and the note that the pose is shared by every open tab."""
    live = pose_checks(view, design, torso)
    n_bad = sum(not c["passed"] for c in live)
    head = ("<b style='color:#0a7d20'>this pose: every check passes</b>" if not n_bad else
            f"<b style='color:#b00020'>this pose: {n_bad} check{'s' if n_bad > 1 else ''} "
            f"FAIL</b> (magenta/red legs in 3D)")
    table = ("<table style='width:100%;border-collapse:collapse;font-size:12px' data-role='{role}'>"
             "<tr><th style='text-align:left'>{title}</th><th></th><th>worst</th><th>limit</th></tr>")
    parts = [f"<div style='font-size:12.5px;line-height:1.35' data-role='status'>{legend_html()}",
             f"<div style='margin:.3em 0' data-role='pose-verdict'>{head}</div>",
             table.format(role="pose-checks", title="at this pose") + _rows(live) + "</table>"]
    if run_checks:
        bad = [c for c in run_checks if not bool(_f(c, "passed"))]
        parts.append(f"<div style='margin:.4em 0 .1em'><b>the run's checks (run.json, as in the "
                     f"report)</b>: {len(run_checks) - len(bad)} pass, {len(bad)} FAIL</div>")
        parts.append(table.format(role="run-checks", title="design") + _rows(run_checks) + "</table>")
    if last_capture is not None:
        parts.append(f"<div data-role='capture'>captured: {html.escape(str(last_capture))}</div>")
    parts.append("<div style='color:#666'>The pose is shared by every open tab (one viewer "
                 "state per server).</div></div>")
    return "".join(parts)


def capture_png(scene: Scene, view: PoseView, client=None, path=None, folder=None, n: int = 0,
                size=None, timeout: float = 30.0) -> Path:
    """Write a PNG of the viewer and return its path: ``client.get_render`` (the browser's WebGL
    frame, ``size`` = (height, width) px, default the client's canvas size) when a viser client
    is given and answers within ``timeout`` s, else ``snapshot.render_png`` of ``view``
    (matplotlib). ``path`` default: ``folder`` (default the working folder) /
    ``viewer_capture_<time>_<n>.png``."""
    from ..io import atomic_write_bytes

    if path is None:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        path = Path(folder or ".") / f"viewer_capture_{stamp}_{n:02d}.png"
    path = Path(path)
    data = None
    if client is not None:
        try:
            cam = client.camera
            h, w = size or (int(cam.image_height), int(cam.image_width))
            img = client.get_render(height=max(h, 64), width=max(w, 64), transport_format="png",
                                    timeout=timeout)
            data = _png_bytes(np.asarray(img))
        except Exception:  # noqa: BLE001 - a client that cannot render: fall back to the snapshot
            data = None
    if data is None:
        from .snapshot import render_png

        data = render_png(scene, view)
    atomic_write_bytes(path, data)
    return path


def _png_bytes(img: np.ndarray) -> bytes:
    import io

    from PIL import Image

    if img.dtype != np.uint8:
        img = np.clip(img * (255 if img.max() <= 1.0 else 1), 0, 255).astype(np.uint8)
    if img.ndim == 3 and img.shape[2] == 4:          # transparent background -> white
        a = img[..., 3:4].astype(float) / 255
        img = (img[..., :3] * a + 255 * (1 - a)).astype(np.uint8)
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG")
    return buf.getvalue()
