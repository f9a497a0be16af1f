"""The payload estimator's arrays: its design and state layouts, method codes and
release and rejection codes, declared once (:class:`~flexarm.jit.Layout`); the plain-int
constants the kernels of :mod:`flexarm.adapt.payload_estimator` use.
"""

from __future__ import annotations

from ..jit import Layout
from ..names import ESTIMATORS

__all__ = ["RELEASE_RULES", "REJECTIONS", "DESIGN", "STATE", "BANK", "BANK_STATE"]

RELEASE_RULES = ("time", "consistent")
#: Reasons of a rejection, by code (1 … 4).
REJECTIONS = ("", "inconsistent", "no-motion", "range", "uncertain")

# the methods' codes in the design array (flexarm.names.ESTIMATORS: their unknowns, their
# properties), the branches of estimator_update
DOUBLE_INTEGRATION, INTERMEDIATE, ACCELERATION, OUTPUT_ERROR = (
    ESTIMATORS[name].code for name in ("double-integration", "intermediate", "acceleration",
                                       "output-error"))
#: Step of the output-error method's bank of models in ``ln m`` (4 %: the parabola through
#: three of them is within 0.1 % of the least cost's tip mass), and the models it has
#: beyond each end of ``mass_range`` (so that a mass near an end is refined, not rejected).
BANK_STEP, BANK_BEYOND = 0.04, 2
REJECT_NONE, REJECT_INCONSISTENT, REJECT_NO_MOTION, REJECT_RANGE, REJECT_UNCERTAIN = 0, 1, 2, 3, 4

# design: part 0 the scalars below, part 1 the tip row of EI·A, part 2 the parabola fit,
# part 3 the low-pass filter of the signals (flexarm.control.measurement_filter's design)
DESIGN_SCALARS = Layout("METHOD PERIOD START RELEASE_AFTER LOW HIGH WINDOW SUBTRACT_REST "
                        "TIME_RELEASE CONSISTENCY_SAMPLES TOLERANCE MAX_TIME ROW_B UNKNOWNS "
                        "COMPLIANCE MAX_UNCERTAINTY REFINE_TO EXTRA MASS_OFFSET GRID NOMINAL")
(METHOD, PERIOD, START, RELEASE_AFTER, LOW, HIGH, WINDOW, SUBTRACT_REST, TIME_RELEASE,
 CONSISTENCY_SAMPLES, TOLERANCE, MAX_TIME, ROW_B, UNKNOWNS, COMPLIANCE,
 MAX_UNCERTAINTY, REFINE_TO, EXTRA, MASS_OFFSET, GRID, NOMINAL) = DESIGN_SCALARS
# part 4 the tip relation's corrections (relation=, :class:`~flexarm.model.reduction.TipRelation`):
# the inertia row (n + 1), log of the table's masses (GRID), the damping table (GRID × n)
# (part 5, D_BANK: the output-error method's bank, below)
DESIGN = Layout("D_SCALARS D_ROW_A D_FIT D_FILTER D_RELATION D_BANK")
D_SCALARS, D_ROW_A, D_FIT, D_FILTER, D_RELATION, D_BANK = DESIGN
# state: part 0 the scalars below, then the arrays
STATE_SCALARS = Layout("ESTIMATE RUNNING RELEASED_AT OFFSET I1 I2 PREVIOUS_F HAS_ESTIMATE "
                       "HAS_RUNNING REJECTED REJECTED_VALUE STARTED REST_N REST_HEAD TIPS_N "
                       "TIPS_HEAD HISTORY_N SAMPLES TARGET_SQUARES UNCERTAINTY RESIDUAL_STD "
                       "FINAL REFINED_AT")
(ESTIMATE, RUNNING, RELEASED_AT, OFFSET, I1, I2, PREVIOUS_F, HAS_ESTIMATE, HAS_RUNNING,
 REJECTED, REJECTED_VALUE, STARTED, REST_N, REST_HEAD, TIPS_N, TIPS_HEAD,
 HISTORY_N, SAMPLES, TARGET_SQUARES, UNCERTAINTY, RESIDUAL_STD, FINAL, REFINED_AT) = STATE_SCALARS
STATE = Layout("S_SCALARS S_FILTERED S_REST S_TIPS S_TERMS S_NORMAL S_RHS S_HISTORY S_SCRATCH "
               "S_GRAM S_Z S_WEIGHTS S_RELATION S_BANK")
(S_SCALARS, S_FILTERED, S_REST, S_TIPS, S_TERMS, S_NORMAL, S_RHS, S_HISTORY, S_SCRATCH,
 S_GRAM, S_Z, S_WEIGHTS, S_RELATION, S_BANK) = STATE
# then: the Gram matrix of the relation's terms z (S_GRAM, z·z; z = the force side's EXTRA + 1
# terms, the tip side, the nuisance unknowns), z itself (S_Z), the force side's weights
# (S_WEIGHTS, EXTRA + 1) and the corrections' state (S_RELATION: the angles at the start
# (n + 1), the last deflections (n), their running integrals (n))
# output-error: design part D_BANK the bank (its size G, the step in ln m, ln of its first
# mass, then from BANK_MODELS per model Φ (2n × 2n), Γ0 and Γ1 (2n each)); state part S_BANK
# (started, samples, the previous motor angle, then from BANK_STATES per model its state
# (2n), Σ e_i and Σ e_i² over the masses (n each))
BANK = Layout("BANK_SIZE BANK_LOG_STEP BANK_FIRST", tail="BANK_MODELS")
BANK_SIZE, BANK_LOG_STEP, BANK_FIRST, BANK_MODELS = BANK
BANK_STATE = Layout("BANK_STARTED BANK_SAMPLES BANK_PREVIOUS", tail="BANK_STATES")
BANK_STARTED, BANK_SAMPLES, BANK_PREVIOUS, BANK_STATES = BANK_STATE
