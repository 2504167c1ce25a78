"""brace_design.viewer: interactive 3D viewer of a brace design (viser).

* :mod:`.scene` - the pure scene description (frozen primitives in the patient frame, SI) and the
  pose update; no server, unit-testable.
* :mod:`.load` - resolving a run folder / design.json, the scan (mapped with ``T_scan_patient``),
  the kit's STLs and a SimLog.
* :mod:`.app` - the thin viser adapter: scene nodes, sliders (mm, deg), readout, playback.

See docs/viewer.md.
"""

from .scene import (BracePose, CylinderPrim, FramePrim, KitMesh, MeshPrim, PointsPrim, PoseView,
                    ScanGeometry, Scene, SegmentsPrim, SpherePrim, build_scene, jump_targets,
                    pose_view, slider_ranges)

__all__ = ["BracePose", "CylinderPrim", "FramePrim", "KitMesh", "MeshPrim", "PointsPrim",
           "PoseView", "ScanGeometry", "Scene", "SegmentsPrim", "SpherePrim", "build_scene",
           "jump_targets", "pose_view", "slider_ranges"]
