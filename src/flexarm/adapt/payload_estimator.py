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
state array (packed by :func:`flexarm.jit.pack`; layouts in
:mod:`flexarm.adapt.estimator_layout`); the controllers call it from their compiled steps,
:meth:`PayloadEstimator.update` from Python. Its parts: :mod:`flexarm.adapt.tip_relation_fit`
(the least squares of (18)/(19)), :mod:`flexarm.adapt.output_error` (the bank of models),
:mod:`flexarm.adapt.estimator_release` (the release rules); this module (the public import
path) holds the estimator and its block.
"""

from __future__ import annotations

import math

import numpy as np

from ..conventions import TIME_SLACK
from ..errors import DesignError, describe, positive_number
from ..jit import Block, inline, interpreted, jit, part, view
from ..control.measurement_filter import MeasurementFilter, filter_measurements
from ..model.arm import Arm
from ..model.reduction import ReducedModel, TipRelation, tip_relation
from ..names import ESTIMATOR_METHODS, REGRESSIONS, estimator_method
from .estimator_layout import (RELEASE_RULES, REJECTIONS, DOUBLE_INTEGRATION, INTERMEDIATE, ACCELERATION,
                               OUTPUT_ERROR, REJECT_NONE, DESIGN_SCALARS, METHOD, PERIOD, START,
                               RELEASE_AFTER, LOW, HIGH, WINDOW, SUBTRACT_REST, TIME_RELEASE,
                               CONSISTENCY_SAMPLES, TOLERANCE, MAX_TIME, ROW_B, UNKNOWNS, COMPLIANCE,
                               MAX_UNCERTAINTY, REFINE_TO, EXTRA, MASS_OFFSET, GRID, NOMINAL, DESIGN,
                               D_SCALARS, D_ROW_A, D_FIT, D_FILTER, D_RELATION, D_BANK, STATE_SCALARS,
                               ESTIMATE, RUNNING, RELEASED_AT, OFFSET, PREVIOUS_F, HAS_ESTIMATE, HAS_RUNNING,
                               REJECTED, REJECTED_VALUE, STARTED, REST_N, REST_HEAD, SAMPLES, TARGET_SQUARES,
                               UNCERTAINTY, RESIDUAL_STD, FINAL, REFINED_AT, STATE, S_SCALARS, S_FILTERED,
                               S_REST, S_TIPS, S_TERMS, S_NORMAL, S_RHS, S_HISTORY, S_SCRATCH, S_GRAM, S_Z,
                               S_WEIGHTS, S_RELATION, S_BANK, BANK_SIZE, BANK_STATE, BANK_STARTED,
                               BANK_PREVIOUS)
from .estimator_release import _conclude_sample, estimator_conclude
from .output_error import _bank, _bank_step, _output_error
from .tip_relation_fit import _accumulate, _contract, _damping_weights, _get, _push, _solve

__all__ = ["PayloadEstimator", "ESTIMATOR_METHODS", "RELEASE_RULES", "estimator_update",
           "estimator_reset", "estimator_done", "estimator_refined", "estimator_conclude"]
#: Also importable from here (the public path; defined in :mod:`flexarm.adapt.estimator_layout`).
__all__ += ["ESTIMATE", "HAS_ESTIMATE", "HAS_RUNNING", "REJECTED", "REJECTED_VALUE", "RESIDUAL_STD",
            "UNCERTAINTY", "RUNNING", "RELEASED_AT", "S_SCALARS", "REJECTIONS", "DOUBLE_INTEGRATION",
            "INTERMEDIATE", "ACCELERATION", "OUTPUT_ERROR", "REGRESSIONS"]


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
