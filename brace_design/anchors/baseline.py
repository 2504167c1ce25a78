"""The classic symmetric 6-6 layout mapped onto the fitted ellipses: the baseline every optimised
design is compared against, and a ready-made design for tests of later stages.

Layout (angles in the ring frame, 0 = patient's right, 90 deg = anterior): base joints in three pairs centred
at ``c_k = phase + 120 k`` and split by ``separation``; platform pairs centred 60 deg further on.
Leg ``(k, -)`` runs from ``c_k - sep/2`` to ``c_k - 60 + sep/2``, leg ``(k, +)`` from
``c_k + sep/2`` to ``c_k + 60 - sep/2``. The middle ring's six mounts are shared: each holds the
lower module's platform joint just below the band and the upper module's base joint just above it,
giving 6 + 6 + 6 = 18 mounting parts as in Ray et al. 2023 (section 2.2.1). Joint centres stand
``standoff`` outside the band's outer surface.
"""

from __future__ import annotations

import numpy as np

from ..actuators import DEFAULT_ACTUATOR, get_actuator
from ..model import (ActuatorSpec, BraceDesign, CorrectiveLoad, ModuleGeometry, Mount, MountJoint,
                     RingSet, TaskSpace)


def symmetric_angles(phase: float, separation: float) -> tuple[np.ndarray, np.ndarray]:
    """(6,) base and (6,) platform anchor angles (rad) of the classic layout, leg-ordered."""
    base, plat = [], []
    for k in range(3):
        c = phase + 2 * np.pi * k / 3
        base += [c - separation / 2, c + separation / 2]
        plat += [c - np.pi / 3 + separation / 2, c + np.pi / 3 - separation / 2]
    return np.mod(base, 2 * np.pi), np.mod(plat, 2 * np.pi)


def symmetric_anchors(rings: RingSet, phase: float, separation: float, standoff: float,
                      dz_pelvic: float, dz_mid_lower: float, dz_mid_upper: float, dz_upper: float):
    """The joint centres of :func:`symmetric_design` without building the design (the screen
    of the wider search needs only these): ({module: (A (6, 3), B (6, 3))} in each module's
    ring frames (m), (base, platform, upper base, upper platform) angles (6,) rad)."""
    base_ang, plat_ang = symmetric_angles(phase, separation)
    # Upper module: its base joints share the middle ring's mounts with the lower module's
    # platform joints, so its base angles are those angles; its pairs are centred 60 deg on.
    up_base_ang, up_plat_ang = symmetric_angles(phase + np.pi / 3, separation)
    # symmetric_angles(phase + 60) yields base angles = the lower module's platform set.
    pel, mid, upr = rings.pelvic, rings.mid, rings.upper
    rad = lambda ring: ring.thickness + standoff  # noqa: E731  joint centre outside the band
    anchors = {"lower": (pel.point(base_ang, rad(pel), dz_pelvic),
                         mid.point(plat_ang, rad(mid), dz_mid_lower)),
               "upper": (mid.point(up_base_ang, rad(mid), dz_mid_upper),
                         upr.point(up_plat_ang, rad(upr), dz_upper))}
    return anchors, (base_ang, plat_ang, up_base_ang, up_plat_ang)


def symmetric_design(rings: RingSet, actuator: ActuatorSpec | None = None,
                     phase: float = np.deg2rad(90.0), separation: float = np.deg2rad(24.0),
                     standoff: float = 0.012, task: TaskSpace | None = None,
                     load: CorrectiveLoad | None = None, dz_pelvic: float = 0.0,
                     dz_mid_lower: float | None = None, dz_mid_upper: float | None = None,
                     dz_upper: float = 0.0, bend_limit: float | None = None) -> BraceDesign:
    """The symmetric baseline design on ``rings`` (see module doc). ``phase`` centres the pelvic
    ring's first base pair (default anterior); the middle ring's pairs fall 60 deg from it.

    dz_*: joint-centre heights above each ring's mid-plane (m): pelvic base joints, middle-ring
    lower-module platform joints (default: the band's lower edge), middle-ring upper-module base
    joints (default: the band's upper edge), upper-ring platform joints. ``anchors.baseline_for``
    tunes separation and heights for a given actuator."""
    actuator = actuator or get_actuator(DEFAULT_ACTUATOR)
    h_mid = rings.mid.band_width / 2
    dz_ml = -h_mid if dz_mid_lower is None else dz_mid_lower
    dz_mu = +h_mid if dz_mid_upper is None else dz_mid_upper
    anchors, (base_ang, plat_ang, up_base_ang, up_plat_ang) = symmetric_anchors(
        rings, phase, separation, standoff, dz_pelvic, dz_ml, dz_mu, dz_upper)
    (a_lo, b_lo), (a_up, b_up) = anchors["lower"], anchors["upper"]
    extra = {} if bend_limit is None else {"bend_limit": bend_limit}
    lower = ModuleGeometry("lower", a_lo, b_lo, rings.T_lower_upper("lower"), actuator, **extra)
    upper = ModuleGeometry("upper", a_up, b_up, rings.T_lower_upper("upper"), actuator, **extra)

    mounts = []
    for i in np.argsort(base_ang):
        mounts.append(Mount(f"mount_pelvic_{len(mounts):02d}", "pelvic", float(base_ang[i]), dz_pelvic,
                            standoff, (MountJoint("lower", int(i), "base", a_lo[i]),)))
    for n, i in enumerate(np.argsort(plat_ang)):
        j = int(np.argmin(np.abs(np.angle(np.exp(1j * (up_base_ang - plat_ang[i]))))))
        mounts.append(Mount(f"mount_mid_{n:02d}", "mid", float(plat_ang[i]), 0.5 * (dz_ml + dz_mu), standoff,
                            (MountJoint("lower", int(i), "platform", b_lo[i]),
                             MountJoint("upper", j, "base", a_up[j]))))
    for n, i in enumerate(np.argsort(up_plat_ang)):
        mounts.append(Mount(f"mount_upper_{n:02d}", "upper", float(up_plat_ang[i]), dz_upper, standoff,
                            (MountJoint("upper", int(i), "platform", b_up[i]),)))
    return BraceDesign(
        rings=rings, lower=lower, upper=upper, mounts=tuple(mounts),
        task_lower=task or TaskSpace(), task_upper=task or TaskSpace(), load=load or CorrectiveLoad(),
        provenance={"layout": "symmetric-baseline", "phase_deg": float(np.rad2deg(phase)),
                    "separation_deg": float(np.rad2deg(separation)), "standoff_m": standoff,
                    "dz_m": {"pelvic": dz_pelvic, "mid_lower": dz_ml, "mid_upper": dz_mu,
                             "upper": dz_upper}},
    )
