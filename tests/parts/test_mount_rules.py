"""The mount rules the anchor search and the parts stage share: the vectorised margins against a
direct per-mount computation, the clevis formula against the clevis profile, and designs on both
sides of each rule's boundary (inside: the kit builds and passes every print check; outside:
``build_parts`` refuses it naming the mount and the rule)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from brace_design.anchors.baseline import symmetric_design
from brace_design.errors import DesignError
from brace_design.examples import girl_158_rings
from brace_design.mount_rules import (MARGIN_COLUMNS, MountRules, _clevis_need, check_mounts,
                                      mount_rule_margins)
from brace_design.parts import PartOptions, build_parts
from brace_design.parts.axes import joint_axes

RINGS = girl_158_rings()
RULES = MountRules.for_design(symmetric_design(RINGS))
W = RINGS.pelvic.band_width


def _separation_for_spacing(margin: float) -> float:
    """Pair separation (rad) of the symmetric layout whose smallest spacing margin (over the
    three rings) is ``margin`` (m), by bisection on the rules' own margins."""
    lo, hi = np.deg2rad(5.0), np.deg2rad(40.0)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        d = symmetric_design(RINGS, separation=mid)
        m = min(M[:, MARGIN_COLUMNS.index("spacing")].min()
                for M in check_mounts_unchecked(d).values())
        lo, hi = (mid, hi) if m < margin else (lo, mid)
    return 0.5 * (lo + hi)


def check_mounts_unchecked(design) -> dict:
    """Margins per ring without raising."""
    from brace_design.mount_rules import design_mount_arrays
    axes = {k: a.axis for k, a in joint_axes(design).items()}
    out = {}
    for ring in design.rings:
        _, th, st, dz, ax, _ = design_mount_arrays(design, ring.level, axes)
        out[ring.level] = mount_rule_margins(RULES, ring, th, st, dz, ax)
    return out


def _clash_design(margin: float, standoff: float = 0.012):
    """The symmetric layout whose middle-ring joint gap gives a smallest ``joint_clash`` margin
    of ``margin`` (m), by bisection on the gap."""
    lo, hi = RULES.joint_gap, RULES.joint_gap + 0.03
    make = lambda g: symmetric_design(RINGS, standoff=standoff, dz_mid_lower=-g / 2,  # noqa: E731
                                      dz_mid_upper=g / 2)
    for _ in range(40):
        g = 0.5 * (lo + hi)
        m = check_mounts_unchecked(make(g))["mid"][:, MARGIN_COLUMNS.index("joint_clash")].min()
        lo, hi = (g, hi) if m < margin else (lo, g)
    return make(0.5 * (lo + hi))


def design_at(rule: str, margin: float):
    """A design whose binding margin for ``rule`` is ``margin`` (m); every other rule holds."""
    if rule == "standoff_min":
        return symmetric_design(RINGS, standoff=RULES.standoff_min + margin)
    if rule == "standoff_max":
        return symmetric_design(RINGS, standoff=RULES.standoff_max - margin)
    if rule == "lever_arm":
        # the pelvic joints overhang the band's top edge, away from their legs
        o = np.sqrt((RULES.lever_arm_max - margin) ** 2 - 0.012 ** 2)
        return symmetric_design(RINGS, standoff=0.012, dz_pelvic=W / 2 + o)
    if rule == "joint_gap":
        # joint_gap is the bound for axes along the ring's axis: the middle ring's joint axes
        # are set vertical (the parts then build the clevises that way)
        g = RULES.joint_gap + margin
        d = symmetric_design(RINGS, dz_mid_lower=-g / 2, dz_mid_upper=g / 2)
        down, up = np.tile([0.0, 0.0, -1.0], (6, 1)), np.tile([0.0, 0.0, 1.0], (6, 1))
        return dataclasses.replace(d, lower=dataclasses.replace(d.lower, axis_platform=down),
                                   upper=dataclasses.replace(d.upper, axis_base=up))
    if rule == "joint_clash":
        return _clash_design(margin)
    if rule == "spacing":
        return symmetric_design(RINGS, separation=_separation_for_spacing(margin))
    raise KeyError(rule)


BOUNDARY_RULES = ("standoff_min", "standoff_max", "lever_arm", "joint_gap", "joint_clash",
                  "spacing")


# ------------------------------------------------------------------------------------------
# The margins themselves
# ------------------------------------------------------------------------------------------

def test_margins_equal_a_direct_per_mount_computation():
    ring = RINGS.mid
    rng = np.random.default_rng(7)
    n, k = 9, 2
    theta = rng.uniform(0, 2 * np.pi, n)
    stand = rng.uniform(0.0, 0.05, (n, k))
    dz = rng.uniform(-0.06, 0.06, (n, k))
    dz[3, 1] = np.nan                       # a one-joint mount among two-joint ones
    u = rng.normal(size=(n, k, 3))
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    M = mount_rule_margins(RULES, ring, theta, stand, dz, u)
    # independent: a dense polygon for the arc length, loops over mounts and joints
    th = np.linspace(0, 2 * np.pi, 200001)
    xy = ring.point(th, ring.thickness)[:, :2]
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    P = s[-1]
    s_m = np.interp(theta, th, s)
    for i in range(n):
        used = [j for j in range(k) if np.isfinite(dz[i, j])]
        nrm = np.array([ring.b * np.cos(theta[i]), ring.a * np.sin(theta[i])])
        nrm /= np.linalg.norm(nrm)
        need = [max(RULES.standoff_min, RULES.print_tolerance + RULES.standoff_clearance
                    + max(RULES.clevis_depth * (u[i, j, :2] @ nrm)
                          + RULES.clevis_radius * np.sqrt(1 - (u[i, j, :2] @ nrm) ** 2),
                          RULES.clevis_radius)) for j in used]
        want = {
            "standoff_min": min(stand[i, j] - need[q] for q, j in enumerate(used)),
            "standoff_max": min(RULES.standoff_max - stand[i, j] for j in used),
            "reach": min(W / 2 + RULES.dz_reach - abs(dz[i, j]) for j in used),
            "lever_arm": min(RULES.lever_arm_max - np.hypot(stand[i, j], max(abs(dz[i, j]) - W / 2, 0))
                             for j in used),
            "joint_gap": (abs(dz[i, 0] - dz[i, 1]) - RULES.joint_gap) if len(used) == 2 else 1.0,
            "spacing": min(min(abs(s_m[i] - s_m[j]), P - abs(s_m[i] - s_m[j]))
                           for j in range(n) if j != i) - RULES.min_mount_spacing,
            "wall": min(ring.thickness - RULES.countersink_depth - RULES.min_wall,
                        W - RULES.countersink_diameter - 2 * RULES.min_wall),
        }
        for c, name in enumerate(MARGIN_COLUMNS):
            if name in want:            # joint_clash: against manifold below
                assert M[i, c] == pytest.approx(want[name], abs=2e-6), (i, name)


def test_joint_clash_equals_manifold_distance_of_box_and_capsules():
    """The clash margin against manifold3d: the clevis box and the other joint's swing and
    access capsules built as solids, their min_gap (or overlap) per mount."""
    from manifold3d import Manifold
    from brace_design.mount_rules import _clevis_frames, _points
    from brace_design.parts.geometry import box, frame
    ring = RINGS.mid
    rng = np.random.default_rng(11)
    n = 6
    theta = rng.uniform(0, 2 * np.pi, n)
    st = rng.uniform(0.01, 0.02, (n, 2))
    dz = np.stack([rng.uniform(-0.03, -0.005, n), rng.uniform(0.005, 0.03, n)], 1)
    u = rng.normal(size=(n, 2, 3)) * [0.5, 0.5, 1.0]
    u[:, 0, 2] = -np.abs(u[:, 0, 2])             # lower joint's leg goes down, upper's up
    u[:, 1, 2] = np.abs(u[:, 1, 2])
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    got = mount_rule_margins(RULES, ring, theta, st, dz, u)[:, MARGIN_COLUMNS.index("joint_clash")]
    c = _points(ring, theta[:, None], ring.thickness + st, dz)
    e, f = _clevis_frames(ring, theta, u)
    r, L, h = RULES.clevis_radius, RULES.clevis_depth, RULES.clevis_half_width
    a1 = h + RULES.access_length

    def capsule(p, q, rad):
        return Manifold.hull(Manifold.sphere(rad, 64).translate(tuple(p))
                             + Manifold.sphere(rad, 64).translate(tuple(q)))

    for m in range(n):
        best = np.inf
        for i, j in ((0, 1), (1, 0)):
            clevis = box((-r, -L, -h), (r, r, h), frame(c[m, i], f[m, i], u[m, i], e[m, i]))
            cj, ej = c[m, j], e[m, j]
            for s0, s1, rad in ((-RULES.slot_width / 2, RULES.slot_width / 2, RULES.swing_radius),
                                (h, a1, RULES.access_radius), (-a1, -h, RULES.access_radius)):
                cap = capsule(cj + s0 * ej, cj + s1 * ej, rad)
                if (clevis ^ cap).volume() > 1e-12:
                    best = min(best, -1.0)      # overlapping: only the sign is compared
                else:
                    best = min(best, clevis.min_gap(cap, 0.05))
        if best < 0:
            assert got[m] < 0.2e-3, m           # sampled capsule axes: within their spacing
        elif best < 0.05:
            assert best - 0.2e-3 <= got[m] <= best + 1e-3, (m, got[m], best)


def test_margins_batch_over_a_population():
    ring = RINGS.pelvic
    rng = np.random.default_rng(1)
    theta = rng.uniform(0, 2 * np.pi, (5, 6))
    stand = rng.uniform(0.0, 0.04, (5, 6))
    dz = rng.uniform(-0.05, 0.05, (5, 6, 1))
    M = mount_rule_margins(RULES, ring, theta, stand, dz)
    assert M.shape == (5, 6, len(MARGIN_COLUMNS))
    for p in range(5):
        assert np.allclose(M[p], mount_rule_margins(RULES, ring, theta[p], stand[p], dz[p]))


def test_clevis_need_is_the_profile_s_innermost_point():
    """The clevis (ear disc about the pin + floor rectangle behind it) sampled densely: its
    innermost point along the band normal equals the closed form, at every radial tilt."""
    r, L = RULES.clevis_radius, RULES.clevis_depth
    a = np.linspace(0, 2 * np.pi, 4001)
    disc = np.stack([r * np.cos(a), r * np.sin(a)], 1)             # local (f, d) coordinates
    fs, ds = np.meshgrid(np.linspace(-r, r, 201), np.linspace(-L, 0, 201))
    rect = np.stack([fs.ravel(), ds.ravel()], 1)
    prof = np.concatenate([disc, rect])
    for s in np.linspace(-0.99, 0.99, 41):          # s = n . u, n in the (f, d) plane
        n_fd = np.array([np.sqrt(1 - s * s), s])     # n's components along f and along d (=u)
        reach = -(prof @ n_fd).min()                 # how far the clevis reaches towards -n
        # the clevis reaches towards the band (-n): along d it reaches back to -L
        assert _clevis_need(np.array(s), r, L) == pytest.approx(max(reach, r), abs=2e-5)


def test_rules_follow_the_actuator_and_fastener():
    from brace_design.actuators import get_actuator
    weak, strong = get_actuator("L16-50-35"), get_actuator("L16-50-150")
    rw, rs = MountRules.for_actuator(weak), MountRules.for_actuator(strong)
    assert rw.lever_arm_max > rs.lever_arm_max     # 50 N may sit on a longer arm than 200 N
    assert MountRules.for_actuator([weak, strong]).lever_arm_max == rs.lever_arm_max
    m5 = MountRules.for_actuator(strong, fastener="M5")
    assert m5.min_mount_spacing > rs.min_mount_spacing and m5.standoff_min > rs.standoff_min


# ------------------------------------------------------------------------------------------
# Both sides of each boundary
# ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("rule", BOUNDARY_RULES)
def test_outside_a_rule_build_parts_refuses_naming_mount_and_rule(rule):
    d = design_at(rule, -0.3e-3)
    with pytest.raises(DesignError, match=rf"^mount_\w+_\d\d: breaks the mount rule '{rule}' by "
                                          rf"0\.3 mm \(.*\); \w"):
        build_parts(d)


def test_inside_two_rules_at_once_the_kit_builds():
    """One design at +0.2 mm of two rules at once (standoff_min everywhere, joint_clash on the
    middle ring) exports with every print check."""
    d = _clash_design(0.2e-3, standoff=RULES.standoff_min + 0.2e-3)
    ps = build_parts(d, PartOptions())
    worst = {c: min(m[c] for m in ps.report["mount_rule_margins_m"].values())
             for c in MARGIN_COLUMNS}
    assert worst["standoff_min"] == pytest.approx(0.2e-3, abs=1e-5)
    assert worst["joint_clash"] == pytest.approx(0.2e-3, abs=1e-5)


@pytest.mark.slow
@pytest.mark.parametrize("rule", BOUNDARY_RULES)
def test_inside_each_rule_the_kit_builds(rule):
    """Long version (``make test-slow``): each rule alone at +0.2 mm of its boundary."""
    ps = build_parts(design_at(rule, 0.2e-3), PartOptions())
    worst = min(m[rule] for m in ps.report["mount_rule_margins_m"].values())
    assert 0 <= worst < 1e-3


def test_margins_without_raising_report_the_violation():
    d = design_at("standoff_min", -0.3e-3)
    axes = {k: a.axis for k, a in joint_axes(d).items()}
    with pytest.raises(DesignError, match="standoff_min"):
        check_mounts(RULES, d, axes)
    M = check_mounts(RULES, d, axes, raise_on_violation=False)
    c = MARGIN_COLUMNS.index("standoff_min")
    assert min(m[:, c].min() for m in M.values()) == pytest.approx(-0.3e-3, abs=1e-6)


def _mixed_design(dz_beyond: float, ring: str = "upper"):
    """The symmetric layout with a 200 N lower module (L16-50-150) and a 45 N upper one
    (seed000-210), the joints of ``ring`` ``dz_beyond`` (m) beyond its band's edge facing the
    other ring (their legs point away from the pad), at 12 mm standoff."""
    from brace_design.actuators import get_actuator
    kw = {"upper": {"dz_upper": -(W / 2 + dz_beyond)}, "pelvic": {"dz_pelvic": W / 2 + dz_beyond}}
    d = symmetric_design(RINGS, get_actuator("L16-50-150"), standoff=0.012, **kw[ring])
    return dataclasses.replace(d, upper=dataclasses.replace(d.upper,
                                                            actuator=get_actuator("seed000-210")))


def test_each_mount_keeps_to_the_lever_arm_of_the_force_it_carries():
    """A mount's lever-arm cap is that of the actuators its own joints carry: the 45 N upper
    module's mounts may reach further from the band than the 200 N lower module's, and a shared
    middle mount keeps to the stronger of its two."""
    from brace_design.actuators import get_actuator
    strong, weak = get_actuator("L16-50-150"), get_actuator("seed000-210")
    rules = MountRules.for_actuator([strong, weak])
    r_weak = rules.carrying([weak])
    assert r_weak.lever_arm_max > rules.lever_arm_max
    assert r_weak == dataclasses.replace(MountRules.for_actuator(weak), actuator=r_weak.actuator)
    assert rules.carrying([strong, weak]) == rules
    # upper-ring joints beyond the strong actuator's lever arm but within the weak one's
    o = np.sqrt((r_weak.lever_arm_max - 1e-3) ** 2 - 0.012 ** 2)
    assert np.hypot(0.012, o) > rules.lever_arm_max
    lever = MARGIN_COLUMNS.index("lever_arm")
    d = _mixed_design(o, "upper")
    M = check_mounts(MountRules.for_design(d), d, joint_axes(d), raise_on_violation=False)
    assert M["upper"][:, lever].min() == pytest.approx(1e-3, abs=1e-4)
    assert M["mid"][:, lever].min() > 0 and M["pelvic"][:, lever].min() > 0
    # the same reach on the pelvic ring, whose mounts carry the 200 N actuator, breaks the rule
    # by the difference of the two lever arms
    d = _mixed_design(o, "pelvic")
    M = check_mounts(MountRules.for_design(d), d, joint_axes(d), raise_on_violation=False)
    assert M["pelvic"][:, lever].min() == pytest.approx(
        rules.lever_arm_max - (r_weak.lever_arm_max - 1e-3), abs=1e-4)
    assert M["upper"][:, lever].min() > 0
