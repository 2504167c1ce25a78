"""Build options of the printed parts (SI units: metres, radians, kg/m^3) and the fastener table.

Defaults (documented in ``docs/parts.md``):

* fastener ``M3`` (ISO 10642 countersunk screws through ring and pad, ISO 4032 nuts captive in a hex
  pocket of the mount; ISO 4762 socket screws + ISO 10511 lock nuts as clevis pins and for the
  ring closures);
* ``hole_clearance`` 0.2 mm: a fastener hole is nominal + clearance + print tolerance in diameter
  (3.3 mm for M3), ISO 273 "fine" plus the usual FDM shrink of holes;
* ``print_tolerance`` 0.1 mm: gap between mating printed surfaces (pad on ring) and added to holes;
* print bed 250 x 210 x 210 mm (a Prusa MK4-class printer), minimum wall 1.2 mm (three 0.4 mm
  perimeters);
* material PETG, 1270 kg/m^3 (PLA: 1240 kg/m^3), masses are for solid (100 %) infill.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..errors import BraceDesignError


class Fastener(NamedTuple):
    """Metric fastener dimensions (m): nominal diameter d, countersunk head diameter dk and height
    k (ISO 10642), socket head diameter (ISO 4762), nut width across flats s and height m
    (ISO 4032), lock-nut height (ISO 10511)."""

    name: str
    d: float
    csk_dk: float
    csk_k: float
    shcs_dk: float
    nut_s: float
    nut_m: float
    locknut_m: float


_MM = 1e-3
FASTENERS: dict[str, Fastener] = {
    f.name: f for f in (
        Fastener("M2.5", 2.5 * _MM, 4.7 * _MM, 1.5 * _MM, 4.5 * _MM, 5.0 * _MM, 2.0 * _MM, 3.5 * _MM),
        Fastener("M3", 3.0 * _MM, 6.72 * _MM, 1.86 * _MM, 5.5 * _MM, 5.5 * _MM, 2.4 * _MM, 4.0 * _MM),
        Fastener("M4", 4.0 * _MM, 8.96 * _MM, 2.48 * _MM, 7.0 * _MM, 7.0 * _MM, 3.2 * _MM, 5.0 * _MM),
        Fastener("M5", 5.0 * _MM, 11.20 * _MM, 3.10 * _MM, 8.5 * _MM, 8.0 * _MM, 4.7 * _MM, 5.0 * _MM),
        Fastener("M6", 6.0 * _MM, 13.44 * _MM, 3.72 * _MM, 10.0 * _MM, 10.0 * _MM, 5.2 * _MM, 6.0 * _MM),
        Fastener("M8", 8.0 * _MM, 17.92 * _MM, 4.96 * _MM, 13.0 * _MM, 13.0 * _MM, 6.8 * _MM, 8.0 * _MM),
    )
}

#: Stock screw lengths (m) the BOM rounds up to.
SCREW_LENGTHS = tuple(x * _MM for x in (6, 8, 10, 12, 14, 16, 18, 20, 22, 25, 30, 35, 40, 45, 50))

#: Material densities (kg/m^3) of solid prints.
MATERIALS = {"PETG": 1270.0, "PLA": 1240.0, "ABS": 1040.0, "PA12": 1010.0}


#: How far beyond each clevis ear the pin screw's access is kept free (m): a hex key's reach.
ACCESS_LENGTH = 0.04


def access_radius(opts: "PartOptions") -> float:
    """Radius (m) kept free along the pin beyond each ear for the pin screw's head, nut and
    driver."""
    screw = opts.screw
    return max(screw.shcs_dk, screw.nut_s / np.cos(np.pi / 6)) / 2 + 0.5e-3


def spot_face_radius(opts: "PartOptions") -> float:
    """Radius (m) of a ring bolt's nut spot face on the pad: the nut's corners + 2 mm for a
    nut driver."""
    return opts.screw.nut_s / np.cos(np.pi / 6) / 2 + 2.0e-3


def bolt_room(opts: "PartOptions") -> float:
    """Arc length (m) a mount's pad spans either side of its centre: the clevis half-width along
    its pin, a wall, a nut spot face's radius and the pad's edge (its bolts then sit beside the
    clevis). The mount rules' spacing is twice this; the pad is built at least this long (within
    half-way to the neighbouring mounts), which ``web_room`` assumes."""
    return (opts.ujoint_width / 2 + opts.ear_thickness + opts.min_wall + spot_face_radius(opts)
            + opts.pad_edge)


def screw_length(required: float) -> float:
    """Smallest stock length (m) >= ``required`` (m)."""
    for L in SCREW_LENGTHS:
        if L >= required - 1e-9:
            return L
    raise BraceDesignError(f"a {required * 1e3:.1f} mm screw is longer than stock lengths "
                           f"(<= {SCREW_LENGTHS[-1] * 1e3:.0f} mm); use thinner parts")


@dataclass(frozen=True)
class PartOptions:
    """How the printed parts are built. Lengths in m, angles in rad, density in kg/m^3.

    fastener: key of :data:`FASTENERS` for ring-mount bolts, clevis pins and closures.
    hole_clearance: diametral clearance of fastener holes over the nominal diameter.
    print_tolerance: gap between mating printed surfaces; also added to hole diameters.
    opening: angle (rad, ring frame) of each ring's opening, ``"anterior"`` (the free angle nearest
        to 90 deg, searched within +-45 deg) or ``None`` (closed ring; for analysis only: a closed
        ring cannot be put on).
    opening_gap: gap between the two closure tabs.
    tab_thickness, tab_height: closure/segment tab size (tangential, radial beyond the band).
    bed: (3,) print-bed size x, y, z.
    max_segments: largest number of segments a ring may be split into to fit the bed.
    min_wall: minimum printable wall thickness.
    pad_thickness: mount pad thickness at the bolts (clamped length with the ring).
    pad_edge: material from a bolt hole's edge to the pad's edge.
    ujoint_width: width of the U-joint block that sits between the clevis ears (slot width).
    ear_thickness: thickness of each clevis ear.
    ear_wall: material around the pin hole in an ear.
    swing_radius: radius swept by the U-joint's moving parts about the pin (kept free).
    base_thickness: thickness of the clevis floor.
    axis: ``"auto"`` (the design's joint axes if it has them, else the mean leg direction over
        the task space), ``"mean"`` or ``"home"`` (leg direction at the home pose).
    free_cone_margin: half-angle added to the leg's largest deviation from the joint axis over the
        task space; the resulting cone around the axis is kept free of mount material.
    max_standoff: largest joint distance from the band's outer surface a mount may bridge.
    density, material: printed material (mass = volume x density, solid infill).
    ring_samples: polygon vertices around a ring's ellipse.
    circle_segments: polygon segments of holes and pins.
    enforce_mount_rules: refuse a design that breaks :mod:`brace_design.mount_rules` before
        building (default); False only reports the margins (``PartSet.report``) and lets the
        builder's own checks decide.
    """

    fastener: str = "M3"
    hole_clearance: float = 0.2e-3
    print_tolerance: float = 0.1e-3
    opening: float | str | None = "anterior"
    opening_gap: float = 1.0e-3
    tab_thickness: float = 5.0e-3
    tab_height: float = 10.0e-3
    bed: tuple[float, float, float] = (0.250, 0.210, 0.210)
    max_segments: int = 8
    min_wall: float = 1.2e-3
    pad_thickness: float = 4.0e-3
    pad_edge: float = 3.0e-3
    ujoint_width: float = 10.0e-3
    ear_thickness: float = 4.0e-3
    ear_wall: float = 2.8e-3
    swing_radius: float = 6.5e-3
    base_thickness: float = 4.0e-3
    axis: str = "auto"
    free_cone_margin: float = np.deg2rad(8.0)
    max_standoff: float = 0.050
    density: float = MATERIALS["PETG"]
    material: str = "PETG"
    ring_samples: int = 720
    circle_segments: int = 32
    enforce_mount_rules: bool = True

    def __post_init__(self) -> None:
        if self.fastener not in FASTENERS:
            raise BraceDesignError(f"unknown fastener {self.fastener!r}; use one of "
                                   f"{', '.join(FASTENERS)}")
        for name in ("hole_clearance", "print_tolerance"):
            if not (0 <= getattr(self, name) < 2e-3):
                raise BraceDesignError(f"{name} must be in [0, 2) mm, got "
                                       f"{getattr(self, name) * 1e3:g} mm")
        for name in ("opening_gap", "tab_thickness", "tab_height", "min_wall", "pad_thickness",
                     "pad_edge", "ujoint_width", "ear_thickness", "ear_wall", "swing_radius",
                     "base_thickness", "max_standoff", "density"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise BraceDesignError(f"part option {name} must be > 0, got {v}")
        bed = tuple(float(x) for x in self.bed)
        if len(bed) != 3 or min(bed) <= 0:
            raise BraceDesignError(f"print bed must be three sizes > 0, got {self.bed}")
        object.__setattr__(self, "bed", bed)
        if self.axis not in ("auto", "mean", "home"):
            raise BraceDesignError(f"axis must be auto, mean or home, got {self.axis!r}")
        if isinstance(self.opening, str) and self.opening != "anterior":
            raise BraceDesignError(f"opening must be an angle, 'anterior' or None, got "
                                   f"{self.opening!r}")
        if self.max_segments < 1:
            raise BraceDesignError("max_segments must be >= 1")

    @property
    def screw(self) -> Fastener:
        return FASTENERS[self.fastener]

    @property
    def hole_diameter(self) -> float:
        """Fastener through-hole diameter (m): nominal + clearance + print tolerance."""
        return self.screw.d + self.hole_clearance + self.print_tolerance

    @property
    def pin_hole_diameter(self) -> float:
        return self.hole_diameter

    @property
    def ear_radius(self) -> float:
        """Half-width of a clevis ear around its pin (m)."""
        return self.pin_hole_diameter / 2 + self.ear_wall

    def replace(self, **kw) -> "PartOptions":
        return dataclasses.replace(self, **kw)
