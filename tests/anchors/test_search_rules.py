"""The printed mounts' rules inside the search: the layout's batched margin is the one the parts'
check gives for the same design with its joint axes at the home pose."""
import numpy as np
import pytest

from brace_design.actuators import get_actuator
from brace_design.anchors.layout import Layout, LayoutOptions
from brace_design.anchors.objective import SEARCH_RULE_COLUMNS
from brace_design.anchors.problem import build_design
from brace_design.anchors.requirements import Requirements
from brace_design.model import CorrectiveLoad, TaskSpace
from brace_design.mount_rules import MARGIN_COLUMNS, MountRules, check_mounts
from brace_design.parts.axes import joint_axes

from .planted import circle_rings

RINGS = circle_rings()
REQ = Requirements(keepouts=())


# every rule that depends on the joint axes or heights (the search enforces a subset)
AXIS_RULES = ("standoff_min", "joint_clash", "web_room", "reach", "lever_arm", "joint_gap")


@pytest.mark.parametrize("shared", [True, False])
def test_layout_rule_margin_is_the_parts_check_at_home_axes(shared):
    act = get_actuator("L16-50-150")
    rules = MountRules.for_actuator(act)
    lay = Layout(RINGS, LayoutOptions(shared_mid=shared), REQ)
    X = lay.lower_bounds + (lay.upper_bounds - lay.lower_bounds) * np.random.default_rng(2).random((5, lay.dim))
    got = lay.mount_rule_margin(lay.decode(X), rules, AXIS_RULES)
    cols = [MARGIN_COLUMNS.index(c) for c in AXIS_RULES]
    for x, g in zip(X, got):
        d = build_design(RINGS, lay, x, {"lower": act, "upper": act},
                         {"lower": TaskSpace(), "upper": TaskSpace()}, CorrectiveLoad(), REQ)
        axes = {k: a.axis for k, a in joint_axes(d, "home").items()}
        M = check_mounts(rules, d, axes, raise_on_violation=False)
        want = min(float(m[:, cols].min()) for m in M.values())
        assert g == pytest.approx(want, abs=1e-6)
    assert (got < 0).any() and (got > -1).all()     # the random layouts break some rule


def test_the_search_rules_cost_nothing_without_shared_mounts():
    """The search enforces the clevis clash of a shared mount only: with one joint per mount
    there is nothing to check (no margin), with shared mounts it is the parts' clash margin."""
    rules = MountRules.for_actuator(get_actuator("L16-50-150"))
    assert set(SEARCH_RULE_COLUMNS) == {"joint_clash"}
    for shared in (False, True):
        lay = Layout(RINGS, LayoutOptions(shared_mid=shared), REQ)
        X = lay.lower_bounds + (lay.upper_bounds - lay.lower_bounds) * np.random.default_rng(3).random((4, lay.dim))
        dec = lay.decode(X)
        got = lay.mount_rule_margin(dec, rules, SEARCH_RULE_COLUMNS)
        if not shared:
            assert np.isinf(got).all()
        else:
            full = lay.mount_rule_margin(dec, rules, AXIS_RULES + ("joint_clash",))
            assert np.isfinite(got).all() and (got >= full - 1e-12).all()


@pytest.mark.parametrize("shared", [True, False])
def test_each_mount_is_bounded_by_its_own_modules_limits(shared):
    """With per-module mount limits (a 45 N upper actuator beside a 200 N lower one) the search's
    bounds are each mount's own: pelvic mounts the lower module's, upper-ring mounts the upper
    module's, a shared middle mount the stricter of both; the encoded extremes decode to joints
    exactly there."""
    from brace_design.anchors.wide import search_requirements
    lo, up = get_actuator("L16-50-150"), get_actuator("seed000-210")
    req = search_requirements(REQ, lo, up)
    reach = {m: req.module_limits[m].dz_reach for m in ("lower", "upper")}
    assert reach["upper"] > reach["lower"] and req.limits == req.limits_for(("lower", "upper"))
    lay = Layout(RINGS, LayoutOptions(shared_mid=shared), req)
    X = np.array([lay.upper_bounds])
    dec = lay.decode(X)
    for k, (ring, leg, joints) in enumerate(lay.mounts):
        if k not in lay.free_mounts:
            continue
        want = RINGS[ring].band_width / 2 + min(reach[mod] for mod, _ in joints)
        top = max(dec.dz[j][0, leg] for j in joints)
        assert top == pytest.approx(want, abs=1e-12), (ring, joints)
    # the caller's own limits win over per-module ones
    from brace_design.anchors.requirements import MountLimits
    mine = Requirements(keepouts=(), limits=MountLimits(dz_reach=0.01))
    assert search_requirements(mine, lo, up) is mine


def test_opening_keepouts_hold_the_arc_the_parts_need():
    """The search keeps each ring's opening arc as wide as the parts' opening needs beside the
    pads (``mount_rules.opening_keepout``), never narrower than asked; other keep-outs stay."""
    from brace_design.anchors.requirements import OPENING, default_keepouts, opening_keepouts
    from brace_design.mount_rules import opening_keepout
    rules = MountRules.for_actuator(get_actuator("L16-50-150"))
    keep = default_keepouts()
    wide = opening_keepouts(keep, RINGS, rules)
    assert len(wide) == len(keep)
    for k0, k in zip(keep, wide):
        if k0.reason == OPENING:
            need = opening_keepout(rules, RINGS[k.ring], centre=k0.centre)
            assert k.half_width == pytest.approx(max(k0.half_width, need))
            assert (k.ring, k.centre) == (k0.ring, k0.centre)
        else:
            assert k == k0
    assert any(k.half_width > k0.half_width for k0, k in zip(keep, wide))
