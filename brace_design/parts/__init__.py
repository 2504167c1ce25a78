"""Printable parts of the brace (manifold3d): rings with opening, closure and fastener holes,
mounting parts holding the universal joints, print checks, and the kit writer (STL, 3MF, BOM).

API: :func:`build_parts` (pure) -> :class:`PartSet`; :func:`write_kit` (files);
:func:`ring_mass_properties` (printed mass and inertia per ring, SI). See ``docs/parts.md``.
"""

from .options import FASTENERS, MATERIALS, PartOptions

__all__ = ["Part", "PartSet", "build_parts", "PartOptions", "FASTENERS", "MATERIALS",
           "PrintCheckError", "build_check", "write_kit", "ring_mass_properties", "MassProperties", "bom_rows"]


def __getattr__(name):
    # Lazy: the kit writer pulls in matplotlib, and ``build`` imports ``mount_rules``, which
    # imports ``parts.options`` -- importing the package must not load ``build`` first.
    if name in ("Part", "PartSet", "build_parts", "build_check"):
        from . import build
        return getattr(build, name)
    if name == "PrintCheckError":
        from .checks import PrintCheckError
        return PrintCheckError
    if name in ("write_kit", "render_png"):
        from . import kit
        return getattr(kit, name)
    if name in ("ring_mass_properties", "MassProperties"):
        from . import mass
        return getattr(mass, name)
    if name == "bom_rows":
        from .bom import bom_rows
        return bom_rows
    raise AttributeError(name)
