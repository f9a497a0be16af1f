"""Tip-mass estimation from the beam equation (1), section 5.1.

The tip row of (1) reads ``m_n θn'' = f``, ``f = C_n·(EI·A Θ + EI·B θm)``, and ``f`` does
not depend on any mass. Three estimators follow, from the motion's start ``t0``:

- ``"acceleration"`` (18): ``m_n θn''(t) = f(t)``;
- ``"intermediate"``: ``m_n (θn'(t) − v0) = ∫ f``  (one derivative, one integral);
- ``"double-integration"`` (19): ``m_n (θn(t) − θ0 − v0 (t − t0)) = ∫∫ f``, no
  derivative of the noisy tip angle.

Each relation is fitted by linear least squares over all samples since ``t0``. For
exact data this equals the paper's pointwise ratio; with noise it averages. The initial
tip angle ``θ0`` and velocity ``v0`` are fitted as nuisance unknowns, so motions need
not start at zero, and an arm that is not perfectly still at the start (jiggling under
sensor noise) does not bias the estimate. A constant calibration offset in ``f`` is
*not* separable from the mass in (19) (both grow as ``t²`` on a parabolic profile) —
the sensitivity the paper reports; ``subtract_rest_force=True`` removes it by averaging
``f`` over ``rest_samples`` samples before ``t0`` (right only if the arm is then at rest).

Which side the noise stands on (``regression``). Written as the paper writes it, each
relation has the tip signal (``θn``, ``θn'``, ``θn''``) as the *regressor* of the mass;
the tip sensor's noise then enters the regressor and least squares is attenuated
towards zero (errors in variables): at 1 mrad of noise (19) comes out about half the
true mass on the single-mass arm. ``regression="compliance"`` (the default) fits the
same relation solved for ``1/m`` — ``θn = (1/m)·∫∫f + θ0 + v0 (t − t0)`` — so that the
noisy tip signal is the *regressand*, where noise causes no bias, and the regressor is
the twice-integrated force, whose noise the integration averages away;
``regression="mass"`` is the paper's form. Measured comparison: docs/estimation.md.

Uncertainty. From the fit's residuals and its conditioning the estimator computes the
standard deviation of the running estimate (``σ² (XᵀX)⁻¹``, relative to the estimate:
:attr:`PayloadEstimator.uncertainty`). It assumes white residuals, true for (19) on a
noisy tip sensor; the low-pass filter of the other two methods colours them, and their
uncertainty is then optimistic. With ``max_uncertainty > 0`` an estimate is released
only once that relative standard deviation is within it; otherwise identification goes
on, and at ``max_time`` the estimate is rejected as uncertain — the controller keeps its
nominal tuning rather than retune to a misleading value.

For ``"acceleration"`` and ``"intermediate"`` every signal is first low-pass filtered
(first order, ``filter_cutoff`` rad/s, 100 in the paper) — all alike, so the relation
still holds — and the tip derivative comes from a least-squares parabola over the last
``window`` samples, taken at the window's centre (the force term is delayed to match).

Release. With ``release="time"`` the estimate is released ``release_after`` seconds
after ``t0`` (0.15 s in the paper, for (19) on the single-mass arm). With
``release="consistent"`` (for (18), whose early values are unreliable while ``θn'' ≈ 0``)
it is released at the first sample, no earlier than ``release_after``, at which the
running estimate has stayed within ``±consistency_tolerance`` (relative) of its current
value over the last ``consistency_samples`` samples; if that has not happened by
``max_time`` after ``t0`` the estimate is rejected as inconsistent. Either rule also
waits for the uncertainty (above). A released value must be finite and within
``mass_range``, else it is rejected, ``estimate`` stays ``None`` and the controller
keeps its nominal tuning.

A reduced design model (``reduction=``, issue 12). A distributed beam designed on a few
of its points has mass and damping between them that the reduced model's massless beam
leaves out: its tip relation is then 15-40 % off on the example beam
(tests/test_beam_estimation.py). With the reduced model the estimator corrects (19) for
both (:func:`~flexarm.model.reduction.tip_relation`: Guyan's consistent mass between the
points, terms in the measured angles' changes; the tip row of the modal damping, in
their once-integrated deflections, tabulated over the tip mass and weighted for the
running estimate, two passes per sample), so the double integration still needs no
derivative of a measured angle; the fitted value is the full arm's tip inertia, and the
estimate the reduced model's tip mass it implies.

Beyond the paper, ``"output-error"`` does not use the tip row alone: a bank of
beam models (the beam (1) with its modal damping, as the plant has it), log-spaced in the
tip mass every :data:`BANK_STEP` over ``mass_range`` and a little beyond, is driven from
rest by the measured motor angle (first-order hold between samples), and the
estimate is the tip mass whose mass angles fit the measured ones best (least squares, a
constant offset per mass sensor fitted away; refined by a parabola in ``ln m``), its
relative standard deviation from the cost's curvature and the residuals' variance. For
white sensor noise it is the maximum-likelihood estimate: near the Cramér–Rao bound of
the sensors from the first samples of a move, where (19) is 3–4 times as uncertain
(docs/estimation.md). It needs the arm at rest at its first sample and the design
model's own beam (no ``reduction``); ``regression``, ``filter_cutoff``, ``window`` and
``subtract_rest_force`` do not apply to it.

The estimator is the compiled block :func:`estimator_update` over a design array and a
state array (packed by :func:`flexarm.jit.pack`; layouts below); the controllers call it
from their compiled steps, :meth:`PayloadEstimator.update` from Python.
"""

from __future__ import annotations

import math

import numpy as np

from ..conventions import TIME_SLACK
from ..errors import DesignError, describe, positive_number
from ..jit import Block, Layout, inline, interpreted, jit, part, view
from ..control.measurement_filter import MeasurementFilter, filter_measurements
from ..model.arm import Arm
from ..model.reduction import ReducedModel, TipRelation, tip_relation
from ..names import ESTIMATOR_METHODS, ESTIMATORS, REGRESSIONS, estimator_method

__all__ = ["PayloadEstimator", "ESTIMATOR_METHODS", "RELEASE_RULES", "estimator_update",
           "estimator_reset", "estimator_done", "estimator_refined", "estimator_conclude"]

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


class PayloadEstimator(Block):
    """Estimate the tip mass ``m_n`` on line from the measured angles.

    Parameters
    ----------
    arm
        Nominal arm: supplies ``EI·A`` and ``EI·B`` (independent of the masses).
    period
        Sample time of ``update`` calls [s].
    start
        Time the motion starts [s].
    method
        One of ``ESTIMATOR_METHODS``: ``"double-integration"`` (19), ``"acceleration"``
        (18), ``"intermediate"``, or ``"output-error"`` (module notes).
    release_after
        Seconds after ``start`` at which the estimate is released.
    filter_cutoff
        Low-pass cut-off [rad/s] for the derivative-based methods.
    window
        Samples in the parabola fit (odd, ≥ 5).
    mass_range
        ``(low, high)`` [kg]: a released estimate outside it is rejected
        (default: 1/20 to 20 times the nominal tip mass).
    subtract_rest_force
        Remove a constant offset of ``f`` measured at rest before ``start``.
    rest_samples
        Samples before ``start`` averaged for that offset.
    release
        ``"time"`` or ``"consistent"`` (see the module docstring).
    consistency_samples, consistency_tolerance, max_time
        The consistency criterion: samples, relative band, and the time after
        ``start`` [s] by which it (and the uncertainty) must be met.
    regression
        ``"compliance"`` (solve for ``1/m``, the noisy tip signal on the left; default)
        or ``"mass"`` (the paper's form); see the module docstring.
    max_uncertainty
        Largest relative standard deviation of a released estimate (default 0.05);
        0: released by the rule alone, however uncertain (the paper's behaviour).
    refine_to
        After the release, identification goes on and the running estimate replaces the
        released one once its relative standard deviation is within ``refine_to``, or
        at ``max_time`` (:attr:`refined_at`; or earlier, :func:`estimator_conclude`);
        0 (default): the released estimate is final.
    reduction
        When ``arm`` is a reduced design model (``reduction.arm``) measuring its full arm
        at its points: for double integration the tip relation (19) is corrected for the
        beam between the points and its damping
        (:func:`~flexarm.model.reduction.tip_relation`, tabulated over ``mass_range``;
        the other methods take the reduced model's relation as it is). The estimate stays
        the reduced model's tip mass; :attr:`tip_offset` converts it. Default ``None``:
        the relation of ``arm`` itself.

    Attributes
    ----------
    tip_offset
        The full arm's tip mass less the estimate's (the reduced model's
        :attr:`~flexarm.model.reduction.ReducedModel.tip_offset`) [kg]; 0 without a
        reduction.
    parameters, state
        The packed arrays of :func:`estimator_update` (views into a controller's arrays
        once it holds the estimator: :meth:`bind`).
    """

    def __init__(self, arm: Arm, *, period: float, start: float,
                 method: str = "double-integration", release_after: float = 0.15,
                 filter_cutoff: float = 100.0, window: int = 9,
                 mass_range: tuple[float, float] | None = None,
                 subtract_rest_force: bool = False, rest_samples: int = 16,
                 release: str = "time", consistency_samples: int = 10,
                 consistency_tolerance: float = 0.03, max_time: float = 0.4,
                 regression: str = "compliance", max_uncertainty: float = 0.05,
                 refine_to: float = 0.0, reduction: ReducedModel | None = None) -> None:
        properties = estimator_method(method)
        if method == "output-error" and reduction is not None and reduction.modes != reduction.full.n:
            raise DesignError("estimator: output-error fits the design model's own response, and "
                              "a reduced design model leaves out the beam between its points; "
                              "expected double-integration (corrected for it) on a reduced "
                              f"model of {reduction.full.n} masses, got {describe(method)}")
        if not (isinstance(window, int) and window >= 5 and window % 2 == 1):
            raise DesignError(f"estimator.window: expected an odd number of samples >= 5, got {describe(window)}")
        for name, value in (("period", period), ("release_after", release_after),
                            ("filter_cutoff", filter_cutoff)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise DesignError(f"estimator.{name}: expected a positive number, got {describe(value)}")
        if not (isinstance(start, (int, float)) and math.isfinite(start)):
            raise DesignError(f"estimator.start: expected a finite time in s, got {describe(start)}")
        if release not in RELEASE_RULES:
            raise DesignError(f"estimator.release: expected one of {', '.join(RELEASE_RULES)}, got {describe(release)}")
        if not (isinstance(consistency_samples, int) and consistency_samples >= 2):
            raise DesignError(f"estimator.consistency_samples: expected an integer >= 2, got {describe(consistency_samples)}")
        for name, value in (("consistency_tolerance", consistency_tolerance), ("max_time", max_time)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise DesignError(f"estimator.{name}: expected a positive number, got {describe(value)}")
        if regression not in REGRESSIONS:
            raise DesignError(f"estimator.regression: expected one of {', '.join(REGRESSIONS)}, "
                              f"got {describe(regression)}")
        if not (isinstance(max_uncertainty, (int, float)) and not isinstance(max_uncertainty, bool)
                and math.isfinite(max_uncertainty) and max_uncertainty >= 0):
            raise DesignError(f"estimator.max_uncertainty: expected a relative standard deviation "
                              f">= 0 (0: no check), got {describe(max_uncertainty)}")
        if mass_range is None:
            mass_range = (arm.tip_mass / 20.0, arm.tip_mass * 20.0)
        low, high = (float(v) for v in mass_range)
        if not (0 < low < high and math.isfinite(high)):
            raise DesignError(f"estimator.mass_range: expected 0 < low < high in kg, got {describe(mass_range)}")
        self.method = method
        #: The method's :class:`~flexarm.names.EstimatorMethod` (what the design reads).
        self.properties = properties
        self.period = float(period)
        self.start = float(start)
        self.release_after = float(release_after)
        self.mass_range = (low, high)
        self.window = window
        self.subtract_rest_force = bool(subtract_rest_force)
        self.release = release
        self.consistency_samples = consistency_samples
        self.consistency_tolerance = float(consistency_tolerance)
        self.max_time = float(max_time)
        self.regression = regression
        self.max_uncertainty = float(max_uncertainty)
        self.n = arm.n
        unknowns = properties.unknowns
        self.refine_to = positive_number("estimator.refine_to", refine_to, error=DesignError,
                                         allow_zero=True, unit="(relative standard deviation; 0: off)")
        self.relation = _relation(reduction, method, arm, self.mass_range)
        self.tip_offset = 0.0 if reduction is None else float(reduction.tip_offset)
        extra = 0 if self.relation is None else arm.n
        scalars = DESIGN_SCALARS.zeros()
        scalars[EXTRA] = extra
        scalars[NOMINAL] = arm.tip_mass
        if self.relation is None:
            corrections = np.zeros(1)
        else:
            scalars[MASS_OFFSET] = self.relation.mass_offset
            scalars[GRID] = self.relation.masses.size
            corrections = np.concatenate([self.relation.inertia, np.log(self.relation.masses),
                                          self.relation.damping.ravel()])
        scalars[REFINE_TO] = self.refine_to
        scalars[COMPLIANCE] = regression == "compliance"
        scalars[MAX_UNCERTAINTY] = self.max_uncertainty
        scalars[METHOD] = properties.code
        scalars[PERIOD], scalars[START] = self.period, self.start
        scalars[RELEASE_AFTER] = self.release_after
        scalars[LOW], scalars[HIGH] = low, high
        scalars[WINDOW] = window
        scalars[SUBTRACT_REST] = self.subtract_rest_force
        scalars[TIME_RELEASE] = release == "time"
        scalars[CONSISTENCY_SAMPLES] = consistency_samples
        scalars[TOLERANCE], scalars[MAX_TIME] = self.consistency_tolerance, self.max_time
        scalars[ROW_B] = float(arm.beam.input[-1])
        scalars[UNKNOWNS] = unknowns
        # least-squares parabola over the window: θ ≈ c0 + c1 τ + c2 τ², τ centred
        tau = (np.arange(window) - (window - 1) / 2) * period
        fit = np.linalg.pinv(np.vander(tau, 3, increasing=True))
        # (18) and the intermediate form filter every signal alike; (19) uses them raw
        signal_filter = MeasurementFilter(None if method == "double-integration" else filter_cutoff,
                                          period=period, n=arm.n)
        bank = _bank(arm, self.mass_range, self.period) if method == "output-error" else np.zeros(1)
        models = int(bank[BANK_SIZE]) if method == "output-error" else 0
        self.parameters = DESIGN.pack({
            D_SCALARS: scalars, D_ROW_A: np.array(arm.beam.stiffness[-1]), D_FIT: fit,
            D_FILTER: signal_filter.parameters, D_RELATION: corrections, D_BANK: bank})
        terms = extra + unknowns + 1
        self.state = STATE.pack({
            S_SCALARS: STATE_SCALARS.zeros(), S_FILTERED: signal_filter.state,
            S_REST: np.zeros(max(int(rest_samples), 1)), S_TIPS: np.zeros(window),
            S_TERMS: np.zeros(window), S_NORMAL: np.zeros(unknowns * unknowns),
            S_RHS: np.zeros(unknowns), S_HISTORY: np.zeros(consistency_samples),
            S_SCRATCH: np.zeros(max(7 * unknowns + 2 * unknowns * unknowns, 2 * arm.n)),
            S_GRAM: np.zeros(terms * terms), S_Z: np.zeros(terms), S_WEIGHTS: np.zeros(extra + 1),
            S_RELATION: np.zeros(3 * arm.n + 1),
            S_BANK: BANK_STATE.zeros(models * 4 * arm.n) if method == "output-error"
            else np.zeros(1)})
        self.reset()

    def reset(self) -> None:
        """Forget everything; ready for a new motion."""
        interpreted(estimator_reset)(self.state)

    # -- what the state says --------------------------------------------------------------
    def _scalar(self, index: int) -> float:
        return float(view(self.state, S_SCALARS)[index])

    @property
    def estimate(self) -> float | None:
        """The released estimate [kg], or ``None``."""
        return self._scalar(ESTIMATE) if self._scalar(HAS_ESTIMATE) else None

    @property
    def running(self) -> float | None:
        """The least-squares estimate so far [kg], or ``None``."""
        return self._scalar(RUNNING) if self._scalar(HAS_RUNNING) else None

    @property
    def uncertainty(self) -> float | None:
        """Relative standard deviation of the running estimate, from the fit's residuals
        and conditioning (``std/estimate``), or ``None``."""
        return self._scalar(UNCERTAINTY) if self._scalar(HAS_RUNNING) else None

    @property
    def residual_std(self) -> float | None:
        """Standard deviation of the fit's residuals, or ``None``: for (19) solved for the
        compliance the regressand is the raw tip angle, so this is the tip sensor's noise
        [rad] (plus what the model leaves unexplained)."""
        value = self._scalar(RESIDUAL_STD)
        return value if self._scalar(HAS_RUNNING) and math.isfinite(value) else None

    @property
    def estimate_std(self) -> float | None:
        """Standard deviation of the released estimate [kg], or ``None``."""
        estimate = self.estimate
        return None if estimate is None else estimate * self._scalar(UNCERTAINTY)

    @property
    def released_at(self) -> float | None:
        """When the estimate was released or rejected [s], or ``None``."""
        return self._scalar(RELEASED_AT) if self.done or self._scalar(HAS_ESTIMATE) else None

    @property
    def refined_at(self) -> float | None:
        """When a released estimate was refined (``refine_to``) [s], or ``None``."""
        value = self._scalar(REFINED_AT)
        return value if value != 0.0 else None

    @property
    def rejected(self) -> str | None:
        """Why the estimate was rejected, or ``None``."""
        code = int(self._scalar(REJECTED))
        return None if code == REJECT_NONE else self.rejection(REJECTIONS[code],
                                                               self._scalar(REJECTED_VALUE))

    @property
    def done(self) -> bool:
        """True once the estimate has been released or rejected."""
        return bool(estimator_done(self.state))

    def update(self, t: float, motor_angle: float, mass_angles) -> None:
        """Feed one sample of measured angles (call every ``period``); a sample with a
        non-finite value carries no information about the mass and is skipped (the
        output-error bank still steps its models through it)."""
        masses = np.asarray(mass_angles, dtype=float)
        if masses.shape != (self.n,):
            raise DesignError(f"mass_angles: expected {self.n} angles, got shape {masses.shape}")
        estimator_update(self.parameters, self.state, float(t), float(motor_angle), masses)

    def rejection(self, reason: str, value: float | None = None) -> str:
        """The text of :attr:`rejected` for ``reason``: ``"inconsistent"`` (the
        consistency criterion not met by ``max_time``), ``"no-motion"`` (no estimate) or
        ``"range"`` (``value`` [kg] outside ``mass_range``)."""
        if reason == "inconsistent":
            return (f"not consistent within {self.max_time:g} s: the last "
                    f"{self.consistency_samples} estimates spread more than "
                    f"±{100 * self.consistency_tolerance:g} %")
        if reason == "no-motion":
            return "no motion seen: the tip did not move enough to estimate its mass"
        if reason == "range":
            low, high = self.mass_range
            return f"estimate {value:.4g} kg outside the physical range [{low:.4g}, {high:.4g}] kg"
        if reason == "uncertain":
            return (f"not certain within {self.max_time:g} s: the estimate's standard deviation "
                    f"{100 * value:.3g} % exceeds the {100 * self.max_uncertainty:g} % allowed")
        raise DesignError(f"reason: expected inconsistent, no-motion, range or uncertain, "
                          f"got {describe(reason)}")


def _bank(arm: Arm, mass_range: tuple[float, float], period: float) -> np.ndarray:
    """The output-error method's bank: tip masses every :data:`BANK_STEP` in ``ln m``
    over ``mass_range`` and :data:`BANK_BEYOND` steps beyond each end and, for each, the
    beam of :meth:`~flexarm.model.arm.Arm.plant_matrices` (modal damping included) driven
    by the motor angle, over one ``period`` with the motor angle interpolated linearly
    between samples (first-order hold; its rate, which the damping acts on, constant
    between them): ``x_{k+1} = Φ x_k + Γ0 θm_k + Γ1 θm_{k+1}``, ``x = (Θ, Θ')``."""
    low, high = math.log(mass_range[0]), math.log(mass_range[1])
    inner = max(int(math.ceil((high - low) / BANK_STEP)), 2)
    step = (high - low) / inner
    logs = low + step * np.arange(-BANK_BEYOND, inner + BANK_BEYOND + 1)
    head = BANK.zeros()
    head[BANK_SIZE], head[BANK_LOG_STEP], head[BANK_FIRST] = logs.size, step, logs[0]
    rows = [head]
    for log_mass in logs:
        phi, hold, ramp = arm.with_tip_mass(math.exp(log_mass)).beam_transition(period)
        rows += [phi.ravel(), hold, ramp]
    return np.concatenate(rows)


def _relation(reduction, method: str, arm: Arm, mass_range) -> TipRelation | None:
    """The tip relation's corrections for an estimator on ``reduction.arm``, or ``None``
    (no reduction, or a reduced model that is its full arm)."""
    if reduction is None:
        return None
    if not isinstance(reduction, ReducedModel):
        raise DesignError(f"estimator.reduction: expected a flexarm ReducedModel "
                          f"(flexarm.model.reduction.reduce_arm), got {describe(reduction)}")
    if reduction.arm is not arm and reduction.modes != arm.n:
        raise DesignError(f"estimator.reduction: expected the reduced model the estimator's "
                          f"arm is ({arm.n} masses), got one of {reduction.modes}")
    if reduction.modes == reduction.full.n or method != "double-integration":
        return None   # (the corrections are for the double integration (19))
    return tip_relation(reduction, mass_range)


# ---------------------------------------------------------------------------------------
# the compiled block
# ---------------------------------------------------------------------------------------
@jit
def estimator_reset(state):
    """Forget everything (the arrays keep their sizes)."""
    state[int(state[0]):] = 0.0
    part(state, S_SCALARS)[RUNNING] = math.nan


@inline
def estimator_done(state):
    """True once the estimate has been released or rejected."""
    s = part(state, S_SCALARS)
    return s[FINAL] != 0.0 or s[REJECTED] != REJECT_NONE


@inline
def estimator_refined(state):
    """True once a released estimate has been refined (its value may have changed)."""
    return part(state, S_SCALARS)[REFINED_AT] != 0.0


@jit
def _push(buffer, s, count_index, head_index, value):
    """Append to a ring buffer (its fill count and head in ``s``)."""
    size = buffer.size
    head = int(s[head_index])
    buffer[head] = value
    s[head_index] = (head + 1) % size
    if s[count_index] < size:
        s[count_index] += 1


@jit
def _get(buffer, s, count_index, head_index, i):
    """Element ``i`` (0 = oldest) of a ring buffer."""
    size = buffer.size
    start = (int(s[head_index]) - int(s[count_index])) % size
    return buffer[(start + i) % size]


@jit
def _condition(a, u):
    """2-norm condition number of the symmetric positive semi-definite ``a`` (u ≤ 3):
    the ratio of its extreme eigenvalues in closed form (what ``numpy.linalg.cond``
    computes by an SVD, to rounding). ``inf`` if singular."""
    if u == 1:
        return 1.0 if a[0, 0] > 0 else np.inf
    if u == 2:
        mean = 0.5 * (a[0, 0] + a[1, 1])
        radius = math.hypot(0.5 * (a[0, 0] - a[1, 1]), a[0, 1])
        low, high = mean - radius, mean + radius
    else:  # symmetric 3×3: the trigonometric solution of the characteristic cubic
        off = a[0, 1] ** 2 + a[0, 2] ** 2 + a[1, 2] ** 2
        q = (a[0, 0] + a[1, 1] + a[2, 2]) / 3.0
        p = math.sqrt(((a[0, 0] - q) ** 2 + (a[1, 1] - q) ** 2 + (a[2, 2] - q) ** 2 + 2.0 * off) / 6.0)
        if p == 0.0:
            return 1.0 if q > 0 else np.inf
        b00, b11, b22 = (a[0, 0] - q) / p, (a[1, 1] - q) / p, (a[2, 2] - q) / p
        b01, b02, b12 = a[0, 1] / p, a[0, 2] / p, a[1, 2] / p
        det = (b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02)
               + b02 * (b01 * b12 - b11 * b02))
        phi = math.acos(min(1.0, max(-1.0, 0.5 * det))) / 3.0
        high = q + 2.0 * p * math.cos(phi)
        low = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    if not low > 0.0:
        return np.inf
    return high / low


@jit
def _first_unknown(m, r, u, x):
    """First unknown of ``m x = r`` (u ≤ 3; ``m``, ``r`` overwritten) by Gaussian
    elimination with partial pivoting."""
    for col in range(u):
        pivot = col
        for row in range(col + 1, u):
            if abs(m[row, col]) > abs(m[pivot, col]):
                pivot = row
        if pivot != col:
            for j in range(u):
                m[col, j], m[pivot, j] = m[pivot, j], m[col, j]
            r[col], r[pivot] = r[pivot], r[col]
        for row in range(col + 1, u):
            factor = m[row, col] / m[col, col]
            for j in range(col, u):
                m[row, j] -= factor * m[col, j]
            r[row] -= factor * r[col]
    for row in range(u - 1, -1, -1):
        total = r[row]
        for j in range(row + 1, u):
            total -= m[row, j] * x[j]
        x[row] = total / m[row, row]
    return x[0]


@jit
def _solve(u, normal, rhs, target_squares, samples, scratch):
    """The first unknown of the normal equations (equilibrated, refused above a condition
    number of 1e12), its variance from the residuals and the residuals' standard deviation:
    ``(value, variance, residual_std, ok)``."""
    for i in range(u):
        if not math.isfinite(rhs[i]):
            return math.nan, math.nan, math.nan, False
        for j in range(u):
            if not math.isfinite(normal[i * u + j]):
                return math.nan, math.nan, math.nan, False
    scale = scratch[:u]
    scaled_rhs = scratch[u:2 * u]
    x = scratch[2 * u:3 * u]
    unit = scratch[3 * u:4 * u]
    y = scratch[4 * u:5 * u]
    scaled = scratch[5 * u:5 * u + u * u].reshape((u, u))
    copy = scratch[5 * u + u * u:5 * u + 2 * u * u].reshape((u, u))
    for i in range(u):
        scale[i] = math.sqrt(normal[i * u + i])
        if scale[i] == 0.0:
            return math.nan, math.nan, math.nan, False
    for i in range(u):
        scaled_rhs[i] = rhs[i] / scale[i]
        unit[i] = 1.0 if i == 0 else 0.0
        for j in range(u):
            scaled[i, j] = normal[i * u + j] / (scale[i] * scale[j])
            copy[i, j] = scaled[i, j]
    if _condition(scaled, u) > 1e12:
        return math.nan, math.nan, math.nan, False
    _first_unknown(scaled, scaled_rhs, u, x)
    # residual sum of squares at the optimum: Σy² − βᵀ Xᵀy (β = x / scale)
    residual = target_squares
    for i in range(u):
        residual -= x[i] / scale[i] * rhs[i]
    inverse00 = _first_unknown(copy, unit, u, y) / (scale[0] * scale[0])   # (XᵀX)⁻¹₀₀
    dof = samples - u
    mean_square = max(residual, 0.0) / dof if dof > 0 else math.inf
    return x[0] / scale[0], mean_square * inverse00, math.sqrt(mean_square), True


@jit
def _accumulate(d, state, force, tip, elapsed, angles):
    """Add one sample to the Gram matrix of the method's relation: ``z`` = the force
    side's terms (the relation's, then with ``relation=`` the ``EXTRA`` damping integrals),
    the tip side, the nuisance regressors."""
    p = part(d, D_SCALARS)
    s = part(state, S_SCALARS)
    u = int(p[UNKNOWNS])
    extra = int(p[EXTRA])
    period = p[PERIOD]
    previous_i1 = s[I1]
    s[I1] += 0.5 * period * (force + s[PREVIOUS_F])
    s[PREVIOUS_F] = force
    z = part(state, S_Z)
    tip_side = extra + 1
    method = int(p[METHOD])
    if method == DOUBLE_INTEGRATION:
        s[I2] += 0.5 * period * (s[I1] + previous_i1)
        # ∫∫f = m·θn(t) + (−m θ0)·1 + (−m v0)·(t − t0)           (19)
        z[0], z[tip_side], z[tip_side + 1], z[tip_side + 2] = s[I2], tip, 1.0, elapsed
        if extra > 0:
            _corrections(d, state, angles, z)
    else:
        window = int(p[WINDOW])
        tips = part(state, S_TIPS)
        terms = part(state, S_TERMS)
        _push(tips, s, TIPS_N, TIPS_HEAD, tip)
        # the terms share the tips' head and count (same size, pushed together)
        terms[(int(s[TIPS_HEAD]) - 1) % window] = s[I1] if method == INTERMEDIATE else force
        if s[TIPS_N] < window:
            return
        fit = part(d, D_FIT)
        c1 = 0.0
        c2 = 0.0
        for i in range(window):
            value = _get(tips, s, TIPS_N, TIPS_HEAD, i)
            c1 += fit[window + i] * value
            c2 += fit[2 * window + i] * value
        z[0] = _get(terms, s, TIPS_N, TIPS_HEAD, (window - 1) // 2)
        if method == INTERMEDIATE:  # ∫f = m·θn' + (−m v0)
            z[tip_side], z[tip_side + 1] = c1, 1.0
        else:  # f = m·θn''                                          (18)
            z[tip_side] = 2.0 * c2
    size = extra + u + 1
    gram = part(state, S_GRAM)
    for i in range(size):
        for j in range(size):
            gram[i * size + j] += z[i] * z[j]
    s[SAMPLES] += 1.0


@jit
def _corrections(d, state, angles, z):
    """The tip relation's corrections for the beam between the points (``relation=``):
    the inertia row on the angles' changes since the start, added to ``∬f`` (``z[0]``),
    and the integrals ``−∫(Δθ_j − Δθm)`` the damping forces multiply (``z[1 … n]``)."""
    n = angles.size - 1
    period = part(d, D_SCALARS)[PERIOD]
    inertia = part(d, D_RELATION)[:n + 1]
    r = part(state, S_RELATION)
    initial, last, integral = r[:n + 1], r[n + 1:2 * n + 1], r[2 * n + 1:3 * n + 1]
    if r[3 * n] == 0.0:       # the first sample: the start
        r[3 * n] = 1.0
        initial[:] = angles
    total = 0.0
    for i in range(n + 1):
        total += inertia[i] * (angles[i] - initial[i])
    z[0] += total
    motor = angles[0] - initial[0]
    for j in range(n):
        deflection = angles[1 + j] - initial[1 + j] - motor
        integral[j] -= 0.5 * period * (deflection + last[j])
        last[j] = deflection
        z[1 + j] = integral[j]


@jit
def _damping_weights(d, state, mass):
    """The force side's weights ``(1, d_1(m) … d_n(m))``: the damping table interpolated
    linearly in ``log m`` (the nearest entry outside it)."""
    p = part(d, D_SCALARS)
    extra = int(p[EXTRA])
    weights = part(state, S_WEIGHTS)
    weights[0] = 1.0
    if extra == 0:
        return weights
    grid = int(p[GRID])
    rel = part(d, D_RELATION)
    logs = rel[extra + 1:extra + 1 + grid]
    table = rel[extra + 1 + grid:]
    x = math.log(mass) if mass > 0 and math.isfinite(mass) else logs[0]
    k = 0
    while k < grid - 2 and x > logs[k + 1]:
        k += 1
    w = min(1.0, max(0.0, (x - logs[k]) / (logs[k + 1] - logs[k])))
    for j in range(extra):
        weights[1 + j] = (1.0 - w) * table[k * extra + j] + w * table[(k + 1) * extra + j]
    return weights


@jit
def _contract(d, state, weights):
    """The normal equations of the ``u`` unknowns from the Gram matrix, the force side
    weighted by ``weights``: ``(normal, rhs, Σ target²)``. Compliance: regressors (force
    side, nuisances), target the tip side; the paper's form: regressors (tip side,
    nuisances), target the force side."""
    p = part(d, D_SCALARS)
    u = int(p[UNKNOWNS])
    extra = int(p[EXTRA])
    size = extra + u + 1
    gram = part(state, S_GRAM)
    normal = part(state, S_NORMAL)
    rhs = part(state, S_RHS)
    tip_side = extra + 1
    # the force side's weighted products with itself and with each other term
    force_force = 0.0
    for a in range(extra + 1):
        for b in range(extra + 1):
            force_force += weights[a] * gram[a * size + b] * weights[b]
    force_with = part(state, S_SCRATCH)[:u]     # with the tip side, then the nuisances
    for c in range(u):
        total = 0.0
        for a in range(extra + 1):
            total += weights[a] * gram[a * size + tip_side + c]
        force_with[c] = total
    compliance = p[COMPLIANCE] != 0.0
    for i in range(u):
        for j in range(u):
            if i == 0 and j == 0:
                value = force_force if compliance else gram[tip_side * size + tip_side]
            elif i == 0 or j == 0:
                other = tip_side + max(i, j)
                value = force_with[max(i, j)] if compliance else gram[tip_side * size + other]
            else:
                value = gram[(tip_side + i) * size + tip_side + j]
            normal[i * u + j] = value
    if compliance:
        rhs[0] = force_with[0]
        for i in range(1, u):
            rhs[i] = gram[(tip_side + i) * size + tip_side]
        return gram[tip_side * size + tip_side]
    for i in range(u):
        rhs[i] = force_with[i]
    return force_force


@jit
def _consistent(p, s, history):
    """The last ``consistency_samples`` running estimates lie within ±tolerance of the
    current one."""
    samples = int(p[CONSISTENCY_SAMPLES])
    if s[HISTORY_N] < samples or s[HAS_RUNNING] == 0.0:
        return False
    running = s[RUNNING]
    if running <= 0:
        return False
    worst = 0.0
    for i in range(samples):
        value = history[i]
        if not math.isfinite(value):
            return False
        worst = max(worst, abs(value / running - 1.0))
    return worst <= p[TOLERANCE]


@jit
def _release(p, s, t):
    value = s[RUNNING]
    if s[HAS_RUNNING] == 0.0 or not math.isfinite(value):
        s[REJECTED] = REJECT_NO_MOTION
    elif not (p[LOW] <= value <= p[HIGH]):
        s[REJECTED] = REJECT_RANGE
        s[REJECTED_VALUE] = value
    else:
        s[ESTIMATE] = value
        s[HAS_ESTIMATE] = 1.0
    s[RELEASED_AT] = t
    if p[REFINE_TO] == 0.0 or s[HAS_ESTIMATE] == 0.0:
        s[FINAL] = 1.0


@jit
def _refine(p, s, t, elapsed):
    """After a release with ``refine_to``: the running estimate replaces the released one
    once its relative standard deviation is within ``refine_to``, or at ``max_time``
    (if it is then within the range; :func:`estimator_conclude` ends it earlier)."""
    value = s[RUNNING]
    certain = s[HAS_RUNNING] != 0.0 and s[UNCERTAINTY] <= p[REFINE_TO]
    if not certain and elapsed < p[MAX_TIME] - TIME_SLACK:
        return
    if s[HAS_RUNNING] != 0.0 and math.isfinite(value) and p[LOW] <= value <= p[HIGH]:
        s[ESTIMATE] = value
        s[REFINED_AT] = t
    s[FINAL] = 1.0


@jit
def estimator_conclude(d, state, t):
    """End a refinement at ``t``: the running estimate replaces the released one if it is
    valid and within the range (:func:`_refine`'s rule at its deadline). Nothing to do
    unless an estimate has been released and is not final."""
    p = part(d, D_SCALARS)
    s = part(state, S_SCALARS)
    if s[HAS_ESTIMATE] == 0.0 or s[FINAL] != 0.0:
        return
    value = s[RUNNING]
    if s[HAS_RUNNING] != 0.0 and math.isfinite(value) and p[LOW] <= value <= p[HIGH]:
        s[ESTIMATE] = value
        s[REFINED_AT] = t
    s[FINAL] = 1.0


@jit
def _certain(p, s):
    """The running estimate's relative standard deviation is within the allowed one
    (always, without a limit)."""
    if p[MAX_UNCERTAINTY] == 0.0:
        return True
    return s[HAS_RUNNING] != 0.0 and s[UNCERTAINTY] <= p[MAX_UNCERTAINTY]


@jit
def _bank_cost(b, sums, n, count):
    """``Σ_i (Σe_i² − (Σe_i)²/N)`` of the model whose sums start at ``b[sums]``."""
    cost = 0.0
    for i in range(n):
        total = b[sums + i]
        cost += b[sums + n + i] - total * total / count
    return cost


@jit
def _bank_step(d, state, motor_angle, n):
    """Advance every model of the bank by one period to the motor angle ``motor_angle``
    (from the previous one, first-order hold)."""
    size = 2 * n
    bank = part(d, D_BANK)
    b = part(state, S_BANK)
    width = size * size + 2 * size           # per model: Φ, Γ0, Γ1
    stride = size + 2 * n
    previous = b[BANK_PREVIOUS]
    scratch = part(state, S_SCRATCH)
    for g in range(int(bank[BANK_SIZE])):
        model = bank[BANK_MODELS + g * width:BANK_MODELS + (g + 1) * width]
        x = b[BANK_STATES + g * stride:BANK_STATES + g * stride + size]
        for i in range(size):
            total = model[size * size + i] * previous + model[size * size + size + i] * motor_angle
            for j in range(size):
                total += model[i * size + j] * x[j]
            scratch[i] = total
        for i in range(size):
            x[i] = scratch[i]
    b[BANK_PREVIOUS] = motor_angle


@jit
def _output_error(d, state, t, motor_angle, masses):
    """Advance every model of the bank by one sample, driven by the measured motor angle,
    and add its residuals ``e_i = θi − x_i`` to its sums. From the motion's start, the
    estimate: the bank's least cost ``J(m) = Σ_i (Σe_i² − (Σe_i)²/N)`` (a constant
    offset of each mass sensor fitted away), refined by a parabola in ``ln m`` through
    its neighbours, its standard deviation ``√(2σ²/J'')`` with ``σ²`` the residuals'
    variance: ``(running, relative std, residual std, ok)``; nothing before the start."""
    n = masses.size
    size = 2 * n
    bank = part(d, D_BANK)
    b = part(state, S_BANK)
    models = int(bank[BANK_SIZE])
    step, first = bank[BANK_LOG_STEP], bank[BANK_FIRST]
    stride = size + 2 * n                    # per model: x, Σe, Σe²
    if b[BANK_STARTED] == 0.0:               # at rest: Θ = θm·1, no velocity
        b[BANK_STARTED] = 1.0
        for g in range(models):
            x = b[BANK_STATES + g * stride:BANK_STATES + g * stride + size]
            for i in range(n):
                x[i] = motor_angle
                x[n + i] = 0.0
        b[BANK_PREVIOUS] = motor_angle
    else:
        _bank_step(d, state, motor_angle, n)
    b[BANK_SAMPLES] += 1.0
    count = b[BANK_SAMPLES]
    best, best_cost = 0, math.inf
    for g in range(models):
        base = BANK_STATES + g * stride
        for i in range(n):
            e = masses[i] - b[base + i]
            b[base + size + i] += e
            b[base + size + n + i] += e * e
    if t < part(d, D_SCALARS)[START] - TIME_SLACK:
        return math.nan, math.inf, math.nan, False
    worst = -math.inf
    for g in range(models):
        cost = _bank_cost(b, BANK_STATES + g * stride + size, n, count)
        worst = max(worst, cost)
        if cost < best_cost:
            best, best_cost = g, cost
    dof = count * n - n - 1
    if not math.isfinite(best_cost) or dof <= 0:
        return math.nan, math.inf, math.nan, False
    if worst - best_cost <= 1e-9 * worst:    # every model fits alike: no motion seen yet
        return math.nan, math.inf, math.nan, False
    if best == 0 or best == models - 1:      # an end of the bank, beyond the range: uncertain
        return math.exp(first + best * step), math.inf, math.sqrt(max(best_cost, 0.0) / dof), True
    c0 = _bank_cost(b, 3 + (best - 1) * stride + size, n, count)
    c2 = _bank_cost(b, 3 + (best + 1) * stride + size, n, count)
    curvature = c0 - 2.0 * best_cost + c2
    if not curvature > 0.0:
        return math.nan, math.inf, math.nan, False
    shift = 0.5 * (c0 - c2) / curvature
    least = best_cost - 0.125 * (c0 - c2) ** 2 / curvature
    variance = max(least, 0.0) / dof
    log_std = math.sqrt(2.0 * variance / (curvature / (step * step)))
    return math.exp(first + (best + shift) * step), log_std, math.sqrt(variance), True


@jit
def estimator_update(d, state, t, motor_angle, masses):
    """Feed one sample of measured angles ``(θm, Θ)`` at ``t`` (section 5.1).

    Forms ``f = C_n·(EI·A Θ + EI·B θm)`` (filtered first for (18) and the intermediate
    form), accumulates the method's relation by least squares from the motion's start,
    and releases (or rejects) the estimate by the release rule. Does nothing once done
    or on a sample with a non-finite value (except that the output-error bank's models
    are stepped through it, to keep time with the data)."""
    if estimator_done(state):
        return
    n = masses.size
    valid = math.isfinite(motor_angle)
    for i in range(n):
        valid = valid and math.isfinite(masses[i])
    p = part(d, D_SCALARS)
    if not valid:
        if int(p[METHOD]) == OUTPUT_ERROR and part(state, S_BANK)[BANK_STARTED] != 0.0:
            # the models keep time: stepped to the motor angle (held if that is bad too)
            _bank_step(d, state, motor_angle if math.isfinite(motor_angle)
                       else part(state, S_BANK)[BANK_PREVIOUS], n)
        return
    s = part(state, S_SCALARS)
    if int(p[METHOD]) == OUTPUT_ERROR:
        running, uncertainty, residual_std, ok = _output_error(d, state, t, motor_angle, masses)
        if t < p[START] - TIME_SLACK:
            return
        s[STARTED] = 1.0
        _conclude_sample(p, s, state, t, running, uncertainty, residual_std, ok)
        return
    f = filter_measurements(part(d, D_FILTER), part(state, S_FILTERED), motor_angle, masses)
    row_a = part(d, D_ROW_A)
    force = p[ROW_B] * f[0]
    for i in range(n):
        force += row_a[i] * f[1 + i]
    tip = f[n]
    start = p[START]
    if t < start - TIME_SLACK:
        _push(part(state, S_REST), s, REST_N, REST_HEAD, force)
        return
    if s[STARTED] == 0.0:
        s[STARTED] = 1.0
        if p[SUBTRACT_REST] != 0.0:
            count = int(s[REST_N])
            if count > 0:
                rest = part(state, S_REST)
                total = 0.0
                for i in range(count):
                    total += _get(rest, s, REST_N, REST_HEAD, i)
                s[OFFSET] = total / count
            else:
                s[OFFSET] = force
        s[PREVIOUS_F] = force - s[OFFSET]
    _accumulate(d, state, force - s[OFFSET], tip, t - start, f)
    # with damping corrections their weights depend on the mass: a second pass with the first's
    prior = s[RUNNING] if s[HAS_RUNNING] != 0.0 and s[RUNNING] > 0.0 else p[NOMINAL]
    offset = p[MASS_OFFSET]
    running, first, variance, residual_std, ok = math.nan, math.nan, math.nan, math.nan, False
    for _ in range(1 if p[EXTRA] == 0 else 2):
        s[TARGET_SQUARES] = _contract(d, state, _damping_weights(d, state, prior))
        first, variance, residual_std, ok = _solve(int(p[UNKNOWNS]), part(state, S_NORMAL),
                                                   part(state, S_RHS), s[TARGET_SQUARES],
                                                   s[SAMPLES], part(state, S_SCRATCH))
        if p[COMPLIANCE] != 0.0:  # m = 1/c, std(m)/m = std(c)/c
            running = 1.0 / first if first != 0.0 else math.nan
        else:
            running = first
        if offset != 0.0:         # the fitted tip inertia, less what is not the tip mass
            running -= offset
        if ok and running > 0.0:
            prior = running
    ok = ok and math.isfinite(running)
    if not ok:
        uncertainty = math.inf
    elif offset == 0.0:
        uncertainty = math.sqrt(variance) / abs(first)
    elif p[COMPLIANCE] != 0.0:    # std(1/c) = std(c)/c², relative to the tip mass
        uncertainty = math.sqrt(variance) / (first * first) / abs(running)
    else:
        uncertainty = math.sqrt(variance) / abs(running)
    _conclude_sample(p, s, state, t, running, uncertainty, residual_std, ok)


@jit
def _conclude_sample(p, s, state, t, running, uncertainty, residual_std, ok):
    """Record a sample's running estimate, its relative standard deviation and the
    residuals' standard deviation, and apply the release (or refinement) rule."""
    ok = ok and math.isfinite(running)
    s[RUNNING] = running
    s[HAS_RUNNING] = 1.0 if ok else 0.0
    s[UNCERTAINTY] = uncertainty if ok else math.inf
    s[RESIDUAL_STD] = residual_std if ok else math.nan
    start = p[START]
    history = part(state, S_HISTORY)
    samples = int(p[CONSISTENCY_SAMPLES])
    if s[HISTORY_N] < samples:  # oldest first; short, so shifted rather than a ring
        history[int(s[HISTORY_N])] = running if ok else math.nan
        s[HISTORY_N] += 1
    else:
        for i in range(samples - 1):
            history[i] = history[i + 1]
        history[samples - 1] = running if ok else math.nan
    elapsed = t - start
    if s[HAS_ESTIMATE] != 0.0:
        _refine(p, s, t, elapsed)
        return
    if elapsed < p[RELEASE_AFTER] - TIME_SLACK:
        return
    agreed = p[TIME_RELEASE] != 0.0 or _consistent(p, s, history)
    if agreed and (_certain(p, s) or (p[TIME_RELEASE] != 0.0 and s[HAS_RUNNING] == 0.0)):
        _release(p, s, t)  # (the time rule rejects "no motion" at once: waiting won't help)
    elif elapsed >= p[MAX_TIME] - TIME_SLACK:
        if s[HAS_RUNNING] == 0.0:
            s[REJECTED] = REJECT_NO_MOTION
        elif not agreed:
            s[REJECTED] = REJECT_INCONSISTENT
        else:
            s[REJECTED] = REJECT_UNCERTAIN
            s[REJECTED_VALUE] = s[UNCERTAINTY]
        s[RELEASED_AT] = t
