"""The report's one-line verdict, from the checks and the design's recorded suggestions."""
from brace_design.report.verdict import actuator_label, verdict

PRINTABLE = {"name": "printable parts", "passed": True, "detail": "24 parts"}
STAGES = [{"name": n, "ok": True, "error": ""} for n in ("fit", "optimise", "export", "simulate")]


def _task(m, pct, names=""):
    tail = f"; catalogue actuators that reach 100%: {names}" if names else "; no catalogue actuator reaches 100%"
    return {"name": f"{m} module task space", "passed": False,
            "detail": f"{m} module (L16-50-150) reaches {pct}% of the required task space{tail}"}


def test_all_pass():
    v = verdict([PRINTABLE, {"name": "ring clearance", "passed": True, "detail": ""}], STAGES)
    assert v.level == "pass" and v.sentence == "Printable and meets the prescription."


def test_partial_names_the_module_the_reach_and_the_plain_fix():
    v = verdict([PRINTABLE, _task("lower", 53), _task("upper", 18, "L16-100-63, seed000-210")], STAGES)
    assert v.level == "partial"
    assert v.sentence.startswith("Printable, but the upper module reaches only 18 % (the lower "
                                 "module 53 %) of the prescribed corrective motion - to fix: ")
    assert "fit the Actuonix L16 with 100 mm stroke and 63:1 gearbox (L16-100-63) to the upper module" in v.sentence
    assert "seed000" not in v.sentence.replace("(seed000-210)", "")   # no bare internal code


def test_failed_stage_is_not_printable():
    st = STAGES[:2] + [{"name": "export", "ok": False, "error": "part ring_mid_seg0 is not manifold"}]
    v = verdict([{"name": "stage export", "passed": False, "detail": "x"}], st)
    assert v.level == "fail"
    assert v.sentence == "Not printable: the export step failed - part ring_mid_seg0 is not manifold."


def test_simulation_failure_is_said_in_words():
    v = verdict([PRINTABLE, {"name": "simulated voltage saturation", "passed": False,
                             "detail": "upper leg 3's motor is at the supply voltage 64 % of the time"}], STAGES)
    assert v.level == "partial" and "in simulation the actuators do not follow" in v.sentence
    assert "64 %" in v.sentence


def test_actuator_labels():
    assert actuator_label("seed000-210") == "the seed brace's Actuonix 210:1 actuator (seed000-210)"
    assert actuator_label("L16-50-35") == "the Actuonix L16 with 50 mm stroke and 35:1 gearbox (L16-50-35)"
    assert actuator_label("my-actuator") == "my-actuator"


def test_failing_print_check_says_not_printable_and_why():
    bad_print = {"name": "printable parts", "passed": False,
                 "detail": "24 of 24 parts watertight; thinnest 1st-percentile wall 0.89 mm (minimum 1.2 mm)"}
    v = verdict([bad_print, _task("upper", 18)], STAGES)
    assert v.level == "fail"
    assert v.sentence.startswith("Not printable: the thinnest printed wall is 0.89 mm, below the 1.2 mm "
                                 "minimum; also the upper module reaches only 18 %")
    assert "re-export the kit with thicker walls" in v.sentence


def test_failed_export_still_says_what_the_design_cannot_do():
    st = STAGES[:2] + [{"name": "export", "ok": False, "error": "mount_upper_05: walls thinner than 1.2 mm"}]
    v = verdict([{"name": "stage export", "passed": False, "detail": "x"}, _task("upper", 18)], st)
    assert v.level == "fail"
    assert v.sentence == ("Not printable: the export step failed - mount_upper_05: walls thinner than "
                          "1.2 mm. The design also falls short: the upper module reaches only 18 % of "
                          "the prescribed corrective motion.")
    assert v.fixes[0] == "fix the input the error names and run again" and len(v.fixes) == 2
