"""Defaults and tolerances shared by several stages: one home for each number.

SI units (m, rad, s) unless the name says otherwise. The CLI shows them in mm / degrees; the
option types of :mod:`brace_design.stages` take their defaults from here, so a default changed
here changes everywhere.
"""

from __future__ import annotations

import math

#: padding clearance between the trunk and a ring's inner surface (m)
RING_CLEARANCE = 0.005
#: a fitted ring may clear the trunk by at most this much less than asked (m); the fitter refuses
#: a ring beyond it and the report's ring-clearance check uses the same figure
RING_CLEARANCE_TOL = 0.0002

#: required clearance between an actuator body and the trunk (m)
TORSO_MARGIN = 0.005
#: required clearance between two actuator bodies, over their diameter (m)
LEG_MARGIN = 0.003
#: each leg stays this far inside its stroke (m)
STROKE_MARGIN = 0.002
#: largest U-joint bend between a leg and its joint axis (rad)
BEND_LIMIT = math.radians(40.0)
#: the report's floor on the worst-case 1/kappa(J_h) over the task space (dimensionless)
MIN_INV_KAPPA_REPORT = 0.02

#: hole clearance over the nominal fastener diameter and print tolerance of the kit (m)
HOLE_CLEARANCE = 0.0002
PRINT_TOLERANCE = 0.0001
#: print bed x, y, z (m)
PRINT_BED = (0.250, 0.210, 0.210)

#: the test motion of ``simulate`` and of a ``run``
SIM_DURATION = 4.0          # s
SIM_MOTION = "flexion"
SIM_AMPLITUDE = 3.0         # deg for rotations, mm for translations
SIM_FREQ = 0.5              # Hz, the test motion's highest automatic frequency
SIM_RATE = 1000.0           # controller rate, Hz
# Proportional gain of the test controller, V/m: a loop bandwidth kp * v0 / V of 4 rad/s with the
# 150:1 L16 (8 mm/s at 12 V). Measured on the example's wide design (uncalibrated pots, slow flexion, load
# on): 3000 V/m left 2.1 mm tracking error, 6000 V/m 1.5 mm, 12000 V/m 1.2 mm.
SIM_KP = 6000.0
SIM_TIMESTEP = 0.001        # s

#: anchor search effort (dimensionless; ~20-90 s on 2 cores at 1.0 for the example torso)
BUDGET = 1.0
#: ring/actuator combinations the wider search gives a full search (``anchors.wide.WideOptions``)
WIDE_TOP_K = 2
#: meshes with more faces are decimated before fitting
FACE_BUDGET = 400_000
#: largest ring semi-axis the fitter accepts (m)
MAX_SEMI_AXIS = 0.300
