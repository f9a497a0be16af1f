"""Choose and build a tip-position controller for an arm (``build_controller``)."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from ..adapt.payload_estimator import ESTIMATOR_METHODS, PayloadEstimator
from ..adapt.supervisor import (SINGLE_MOVE_CONSISTENCY, SINGLE_MOVE_ESTIMATOR, SupervisorSettings,
                                adaptation_options)
from ..determinism import one_blas_thread
from ..errors import DesignError, ModelError, describe, positive_number
from ..model.arm import Arm, Maneuver
from ..model.geometry import radius_from_identified
from ..model.reduction import ReducedModel, design_mode_count, modal_plant, reduce_arm
from .motor_loop_design import loop_bandwidth
from .discrete import DiscreteFilter
from .feedback import TUNING_TEXT, closed_loop_poles, lqr_design
from .sampled_loop import (STABILITY_MARGIN, GeneralSchemeLoop, general_scheme_poles,
                           lqr_on_sampled_loop, minimum_phase_scheme_poles)
from .general import GENERAL_RETUNE_METHODS, GeneralController
from .guard import SafetySettings
from .measurement_filter import MeasurementFilter
from .minimum_phase import PAPER_TIP_PD, LeadPD, MinimumPhaseController, tip_pd_for_filter
from .motor_loop import PAPER_MOTOR_LOOP, MotorLoop, MotorLoopDesign
from .profiles import ParabolicProfile, QuasiParabolicProfile
from .input_shaping import SHAPER_KINDS, shaper
from .robust import multi_model_gains, payload_grid, robust_design_mass, worst_abscissa
from .shaped import ShapedMotorController

__all__ = ["build_controller", "running_loop_poles", "check_plant", "tuning_loop", "CONTROLLER_KINDS",
           "STABILITY_MARGIN"]

#: ``"zv"``, ``"zvd"``, ``"ei"``: input shaping on the motor loop; ``"robust"``: the fixed
#: design of the best worst case over 1/3-3x the payload (docs/comparison.md).
#: The paper's two (the fault table, docs/robustness.md, runs these).
PAPER_CONTROLLER_KINDS = ("nominal", "adaptive")
CONTROLLER_KINDS = ("nominal", "adaptive", "zv", "zvd", "ei", "robust")
FEEDBACK_KINDS = ("auto", "lqr", "sampled")
#: The four phases on a reduced design model refine the estimate through phase 2 until its
#: relative standard deviation is within this, or the identification time ends
#: (:func:`_estimation`), which is then :data:`REDUCED_IDENTIFICATION_TIME` after the
#: motion starts: on the example beam (first mode 5.9 rad/s) with 1 mrad of sensor noise
#: 0.3 s leaves half the estimates at 162 g uncertain (rejected), and refining for longer
#: than 0.4 s spreads them (the twice-integrated noise of the measured angles: 18 g, 6
#: seeds, within 3.3 % at 0.4 s, 6.7 % at 0.6 s, 9.6 % at 1 s; at 0.1 mrad within 1.1 %).
REDUCED_REFINE_TO = 0.002
REDUCED_IDENTIFICATION_TIME = 0.4


@one_blas_thread
def build_controller(arm: Arm, controller: str = "adaptive", *, maneuver: Maneuver | None = None,
                     start: float = 0.1, initial_angle: float = 0.0, settle_time: float = 1.0,
                     estimator: str | None = None, release_after: float | None = None,
                     regression: str = "compliance", max_uncertainty: float | None = None,
                     measurement_filter: float | str | None = "auto",
                     noise_budget: float | None = 0.8, refine_to: float | None = None,
                     motor_loop: MotorLoopDesign = PAPER_MOTOR_LOOP, pd: LeadPD | None = None,
                     friction_sign: str = "velocity-or-demand", transition: float | None = None,
                     state_weight=None, input_weight: float | None = None, outer_ratio: int = 2,
                     retune: str | None = None, feedback=None,
                     max_identification_time: float | None = None,
                     supervisor: SupervisorSettings | None = None,
                     adaptation: str = "four-phase",
                     safety: SafetySettings | None = None, design_modes: int | None = None,
                     sensor_positions=None):
    """Design a controller for the *nominal* ``arm``.

    Parameters
    ----------
    arm
        The nominal arm (its tip mass is what the nominal controller assumes).
    controller
        ``"nominal"`` (fixed tuning) or ``"adaptive"`` (estimate the payload, retune);
        the baselines of docs/comparison.md: ``"zv"``, ``"zvd"``, ``"ei"`` (the motor loop
        following the profile shaped for the nominal arm's first clamped mode,
        :class:`~flexarm.control.shaped.ShapedMotorController`) and ``"robust"`` (the
        nominal design for the tip mass of the best worst case over 1/3-3x the nominal,
        :func:`~flexarm.control.robust.robust_design_mass`).
    maneuver
        The tip motion; defaults to ``arm.maneuver``.
    start
        Time the motion starts [s] (the arm rests before).
    initial_angle
        Tip angle at rest before the motion [rad]; the move goes to
        ``initial_angle + maneuver.distance``.
    settle_time
        Time after the motion included in the controller's ``horizon`` [s].
    estimator
        Payload estimator of 5.1: ``"double-integration"`` (19), ``"acceleration"`` (18)
        or ``"intermediate"``, or beyond the paper ``"output-error"`` (the beam model's
        response to the measured motor angle fitted to the mass angles). Default: (19)
        for both schemes — the paper used (18) for the general scheme, but measured under
        sensor noise (19) is the most accurate at the end of an identification
        (docs/estimation.md); for ``adaptation="single-move"`` the output-error fit,
        far tighter early in the move (docs/single-move.md), except on a reduced design
        model.
    regression, max_uncertainty
        How the estimator fits its relation and when it may release
        (:class:`~flexarm.adapt.payload_estimator.PayloadEstimator`): ``"compliance"``
        (the noisy tip signal on the left, unbiased under noise; default) or ``"mass"``
        (the paper's form, biased low under noise); an estimate whose relative standard
        deviation exceeds ``max_uncertainty`` (default 5 %; 25 % for the single move's
        first, rough release) is not released, and is rejected if still so at the end of
        the identification (0: no check, the paper's release at ``release_after``).
    measurement_filter
        Corner frequency [rad/s] of a first-order low-pass filter of the measured angles
        before the tip loop uses them (the paper filtered its camera at 100 rad/s;
        :mod:`~flexarm.control.measurement_filter`), or ``None``. ``"auto"``: 100 rad/s
        on the minimum-phase scheme (it cuts the current noise of 1 mrad of sensor noise
        from 1.7 to 0.57 A, docs/estimation.md), none on the general scheme (whose LQR
        is designed without it).
    noise_budget
        Minimum-phase scheme, adaptive: the retuned gain is limited so that the sensor
        noise the estimator measures makes at most this fraction of the amplifier's
        current limit as current noise (standard deviation;
        :func:`~flexarm.control.minimum_phase.noise_limited_gain`), or ``None``.
    refine_to
        Minimum-phase scheme and the single move: after the release the identification
        goes on, and the controller retunes (single move: and replans) once more when the
        estimate's relative standard deviation is within ``refine_to`` (or at the end of
        the identification); 0: the released estimate is final (the paper's). The general
        scheme's four phases: the identification goes on through phase 2 until then, or
        until phase 3 starts, whose feedforward (21) takes the estimate as it stands (the
        gains stay those of the release). Default: 0.02 with the early release below,
        0.03 for the single move, :data:`REDUCED_REFINE_TO` for the four phases on a
        reduced design model (``design_modes``; there (19) is also corrected for the
        beam between the measured points, :func:`~flexarm.model.reduction.tip_relation`),
        else 0.
    release_after
        Earliest release of the estimate after the motion starts [s]. Default: 0.05 s
        on the minimum-phase scheme with (19) solved for the compliance and an
        uncertainty limit — the estimate is released as soon as it is certain to
        ``max_uncertainty``, which matters when the nominal tuning is unstable for the
        payload (Fig. 14) —, else 0.15 s (the paper's release of (19); on the general
        scheme the earliest release of a *consistent* estimate): the other estimators'
        stated uncertainty is optimistic (their filtered residuals are not white).
    motor_loop, pd
        Inner-loop compensators (Fig. 3) and tip PD. ``pd=None``: the paper's (27), its
        gain ``Kp`` re-tuned for the measurement filter when there is one so that the
        loop that runs keeps the paper's damping
        (:func:`~flexarm.control.minimum_phase.tip_pd_for_filter`: ×0.75 at 100 rad/s).
    friction_sign
        Friction compensation at rest, see :mod:`flexarm.control.motor_loop`.
    transition
        General scheme: length of each acceleration blend of the quasi-parabolic
        profile [s] (default: a third of the move's duration, the smoothest blend; shorter
        transitions ask the 3 A amplifier for more than it gives).
    state_weight, input_weight
        General scheme: LQR weights ``R1`` (matrix or diagonal) and ``R2`` of (13);
        default ``R1 = diag(1, …, 1, 2, 0, …, 0)`` (tip position weighted twice, as in
        6.2.2), ``R2 = 1``.
    outer_ratio
        General scheme: outer-loop period in inner periods (2 → 6 ms).
    retune
        General scheme: ``"auto"`` (default: of ``"poles"`` and ``"lqr"`` the one whose
        sampled loop makes the least current noise from sensor noise on the estimated
        arm — at 1 mrad it keeps the two-mass arm stable at 133 and 162 g, where pole
        placement saturates; docs/estimation.md), ``"poles"`` (pole placement in the
        design model, 5.2.2), ``"lqr"`` (a new LQR design for the estimate),
        ``"law"`` ((35)–(36), exact only for one mass,
        unstable below ≈ 31 g on the two-mass arm) or ``"sampled"`` (re-tune on the
        sampled loop at the switch: 0.2–1 s of computation, for simulation studies).
    feedback
        General scheme: ``"lqr"`` (the paper's (13)–(14), designed for an ideal inner
        loop), ``"sampled"`` (the gains minimising the LQR cost (13) on the loop that
        runs — inner loop, outer sampling, (17) — with every pole at
        ``Re ≤ −STABILITY_MARGIN``, continued from the LQR gains;
        :func:`~flexarm.control.sampled_loop.lqr_on_sampled_loop`) or ``"auto"``
        (default): the LQR when the loop that runs with its gains has every pole at
        ``Re ≤ −STABILITY_MARGIN`` (1/s; true of the paper's two-mass arm, whose
        reproduction is kept), the re-tuned gains otherwise. Or the gains themselves,
        ``Λ = (Λ1, Λ2)`` (``2k`` numbers for a ``k``-mass design model), e.g. tuned on
        the bench; the loop that runs with them is checked like any other.
    max_identification_time
        General scheme: if (18) is not consistent this long after the motion starts,
        the estimate is rejected and the nominal tuning kept [s]; a refinement ends then.
        Default 0.3 s, :data:`REDUCED_IDENTIFICATION_TIME` on a reduced design model.
    supervisor
        General scheme: phase-switching settings of the four-phase experiment.
    adaptation
        General scheme, adaptive: ``"four-phase"`` (the paper's: identify, return, move,
        hold) or ``"single-move"`` (retune and replan in the middle of the move,
        docs/single-move.md; it sets the supervisor's ``adaptation``, an early, rough
        release and its refinement, :func:`~flexarm.adapt.supervisor.adaptation_options`).
    safety
        Measurement screening, fallback and the physical range of the tip mass
        (:class:`~flexarm.control.guard.SafetySettings`); ``None``: the defaults. Its
        ``mass_range`` goes to the payload estimator.

    design_modes
        ``k``: design on the reduced model of the first ``k`` modes
        (:func:`~flexarm.model.reduction.reduce_arm`: ``k`` of the arm's mass points, the
        tip last, static gain kept) and check the loop that runs on the full arm. Default:
        the number of clamped modes below the inner loop's -3 dB bandwidth
        (:func:`~flexarm.control.motor_loop_design.loop_bandwidth`; 139 rad/s for the
        paper's loop), for arms with more modes than that whose radii are known
        (geometry, distributed beams); otherwise the full arm (the paper's presets, all of
        whose modes are below it). The controller then takes the angles at the reduced
        model's points (``controller.reduction``), and :func:`flexarm.simulate` measures
        the full arm there.
    sensor_positions
        Radii [m] of the reduced model's points (where the beam angles are measured), each
        that of a mass of the arm, the tip last; default: the masses nearest
        ``j·L/k``, ``j = 1 … k``.

    Arguments left at ``None`` take the arm's ``controller_options`` (an arm file's
    ``[controller]`` section), then the defaults above.

    Returns
    -------
    MinimumPhaseController, GeneralController or ShapedMotorController
        Section 4.1 for minimum-phase arms, section 4.2 otherwise; a shaper kind gives the
        shaped motor loop.

    Raises
    ------
    DesignError
        On invalid options, and when the loop that runs (:func:`running_loop_poles`:
        the exact sampled-data loop of the nominal arm, inner loop and outer sampling
        included) is not stable: the message gives its slowest poles and what to
        change.
    """
    arguments = dict(locals())
    if controller not in CONTROLLER_KINDS:
        raise DesignError(f"controller: expected one of {', '.join(CONTROLLER_KINDS)}, got {describe(controller)}")
    if controller == "robust":
        return _robust(arguments)
    if safety is None:
        safety = SafetySettings()
    elif not isinstance(safety, SafetySettings):
        raise DesignError(f"safety: expected a SafetySettings or None, got {describe(safety)}")
    options = arm.controller_options
    estimator = options.get("estimator") if estimator is None else estimator
    retune = options.get("retune") if retune is None else retune
    feedback = options.get("feedback", "auto") if feedback is None else feedback
    transition = options.get("transition") if transition is None else transition
    state_weight = options.get("state_weight") if state_weight is None else state_weight
    input_weight = options.get("input_weight", 1.0) if input_weight is None else input_weight
    design_modes = options.get("design_modes") if design_modes is None else design_modes
    sensor_positions = (options.get("sensor_positions") if sensor_positions is None
                        else sensor_positions)
    general = not arm.is_minimum_phase()  # from the full model's tip zeros
    if estimator is not None and estimator not in ESTIMATOR_METHODS:
        raise DesignError(f"estimator: expected one of {', '.join(ESTIMATOR_METHODS)}, got {describe(estimator)}")
    maneuver = maneuver if maneuver is not None else arm.maneuver
    if maneuver is None:
        raise DesignError(f"arm {arm.name!r}: no maneuver given and the arm has no default maneuver")
    if isinstance(feedback, str):
        if feedback not in FEEDBACK_KINDS:
            raise DesignError(f"feedback: expected one of {', '.join(FEEDBACK_KINDS)} or the gains "
                              f"Lambda, got {describe(feedback)}")
    elif not general:
        raise DesignError(f"feedback: gains Lambda are for the general scheme; arm {arm.name!r} "
                          f"is minimum phase (its tip PD is the pd option), got {describe(feedback)}")
    if retune is None:
        retune = "auto"
    if retune not in GENERAL_RETUNE_METHODS:
        raise DesignError(f"retune: expected one of {', '.join(GENERAL_RETUNE_METHODS)}, "
                          f"got {describe(retune)}")
    reduction = (_reduction(arm, motor_loop, design_modes, sensor_positions)
                 if general and controller not in SHAPER_KINDS else None)
    if adaptation != "four-phase":
        if controller != "adaptive" or not general:
            raise DesignError(f"adaptation: {adaptation!r} is for the adaptive controller of the "
                              f"general (non-minimum-phase) scheme; got a {controller} controller "
                              f"of the {'general' if general else 'minimum-phase'} scheme")
        if estimator is None:       # the single move's, except on a reduced design model
            estimator = "double-integration" if reduction is not None else SINGLE_MOVE_ESTIMATOR
        single = adaptation_options(adaptation, estimator=estimator)
        supervisor = (single["supervisor"] if supervisor is None
                      else dataclasses.replace(supervisor, adaptation=adaptation))
        release_after = single["release_after"] if release_after is None else release_after
        max_uncertainty = single["max_uncertainty"] if max_uncertainty is None else max_uncertainty
        refine_to = single["refine_to"] if refine_to is None else refine_to
    if max_uncertainty is None:
        max_uncertainty = 0.05
    if estimator is None:
        estimator = "double-integration"
    if controller in SHAPER_KINDS:
        return _shaped(arm, controller, maneuver, MotorLoop(arm, motor_loop, friction_sign=friction_sign),
                       general=general, start=start, initial_angle=initial_angle,
                       settle_time=settle_time, transition=transition, safety=safety)
    if max_identification_time is None:
        max_identification_time = 0.3 if reduction is None else REDUCED_IDENTIFICATION_TIME
    full = arm
    if reduction is not None:
        arm = reduction.arm
    loop = MotorLoop(arm, motor_loop, friction_sign=friction_sign)
    if measurement_filter == "auto":
        measurement_filter = None if general else 100.0
    # early release and refinement only where the stated uncertainty is honest (white residuals)
    honest = (not general and estimator == "double-integration" and regression == "compliance"
              and bool(max_uncertainty))
    if release_after is None:
        release_after = 0.05 if honest else 0.15
    refine_given = refine_to
    if refine_to is None:
        refine_to = 0.02 if honest else 0.0
    if noise_budget is not None:
        noise_budget = positive_number("noise_budget", noise_budget, error=DesignError,
                                       unit="(fraction of the current limit)")
    if reduction is not None and state_weight is not None:
        state_weight = _reduced_state_weight(state_weight, reduction)
    if general:
        return _checked(_general(arm, controller, maneuver, loop, start=start, initial_angle=initial_angle,
                        settle_time=settle_time, estimator=estimator, release_after=release_after,
                        transition=transition, state_weight=state_weight,
                        input_weight=input_weight, outer_ratio=outer_ratio, retune=retune,
                        feedback=feedback,
                        max_identification_time=max_identification_time, supervisor=supervisor,
                        safety=safety, estimation=_estimation(
                            adaptation if supervisor is None else supervisor.adaptation,
                            regression, max_uncertainty,
                            refine_to if adaptation != "four-phase" else refine_given,
                            reduced=reduction is not None),
                        measurement_filter=measurement_filter, reduction=reduction), reduction)
    profile = ParabolicProfile(distance=maneuver.distance, duration=maneuver.duration, start=start,
                               initial=initial_angle)
    payload = None
    if controller == "adaptive":
        payload = PayloadEstimator(arm, period=loop.period, start=start, method=estimator,
                                   release_after=release_after, mass_range=safety.mass_range,
                                   regression=regression, max_uncertainty=max_uncertainty,
                                   refine_to=refine_to)
    if pd is None:
        alpha = MeasurementFilter(measurement_filter, period=loop.period, n=arm.n).alpha
        pd = PAPER_TIP_PD if alpha is None else tip_pd_for_filter(
            arm, PAPER_TIP_PD, design=motor_loop, filter_alpha=alpha, period=loop.period)
    return _checked(MinimumPhaseController(arm, profile, loop, pd=pd,
                                           adaptive=controller == "adaptive", estimator=payload,
                                           settle_time=settle_time, safety=safety,
                                           measurement_filter=measurement_filter,
                                           noise_budget=None if noise_budget is None
                                           else noise_budget * arm.motor.current_limit), None)


def _estimation(adaptation: str, regression: str, max_uncertainty: float,
                refine_to: float | None, *, reduced: bool) -> dict:
    """The general scheme's estimator settings: the single move's adds its rough
    consistency rule and the refinement (:data:`SINGLE_MOVE_CONSISTENCY`); the four
    phases refine up to the end of the identification time, through phase 2, when
    ``refine_to`` asks it, and by default on a reduced design model
    (:data:`REDUCED_REFINE_TO`; the move's feedforward is what the tracking of a lightly
    damped beam hangs on, docs/distributed-beams.md)."""
    settings = {"regression": regression, "max_uncertainty": max_uncertainty}
    if adaptation == "single-move":
        samples, tolerance = SINGLE_MOVE_CONSISTENCY
        settings.update(consistency_samples=samples, consistency_tolerance=tolerance,
                        refine_to=refine_to)
    else:
        if refine_to is None:
            refine_to = REDUCED_REFINE_TO if reduced else 0.0
        settings.update(refine_to=refine_to)
    return settings


def _reduced_state_weight(state_weight, reduction: ReducedModel):
    """``R1`` for a design on ``reduction``: given for the reduced model's ``2k`` states, or
    for the full arm's ``2n`` (diagonal or matrix) and then restricted to the kept points'
    angles and rates."""
    try:
        weight = np.asarray(state_weight, dtype=float)
    except (TypeError, ValueError):
        return state_weight           # lqr_design names what is wrong with it
    n, k = reduction.full.n, reduction.modes
    if weight.shape in ((2 * k,), (2 * k, 2 * k)):
        return state_weight
    kept = np.concatenate([reduction.indices, n + reduction.indices])
    if weight.shape == (2 * n,):
        return weight[kept]
    if weight.shape == (2 * n, 2 * n):
        return weight[np.ix_(kept, kept)]
    raise DesignError(f"state_weight: the design is on a reduced model of {k} of the arm's {n} "
                      f"masses; expected {2 * k} entries (its states) or {2 * n} (the full arm's, "
                      f"restricted to the kept points), got shape {weight.shape}")


def _reduction(arm: Arm, motor_loop: MotorLoopDesign, design_modes, sensor_positions):
    """The :class:`~flexarm.model.reduction.ReducedModel` to design on, or ``None``."""
    if design_modes is None and sensor_positions is None:
        if radius_from_identified(arm.beam) is None:
            return None
        design_modes = design_mode_count(arm, loop_bandwidth(motor_loop, arm))
        if design_modes == arm.n:
            return None
    elif design_modes is None:
        design_modes = int(np.size(sensor_positions))
    try:
        reduced = reduce_arm(arm, design_modes, sensor_positions)
    except ModelError as exc:
        raise DesignError(str(exc)) from None
    return None if reduced.arm is arm else reduced


#: Masses up to which a reduced design is tuned on the full arm itself (:func:`check_plant`).
CHECK_MODES = 8
#: Above :data:`CHECK_MODES` masses, the plant tuned on keeps the full arm's modes up to
#: this many times the inner loop's Nyquist frequency ``π/T`` (3 × 1047 rad/s at 3 ms).
CHECK_NYQUIST_MULTIPLE = 3.0


@functools.lru_cache(maxsize=8)
def check_plant(reduction: ReducedModel, period: float) -> tuple[object, np.ndarray, float]:
    """``(plant, C, offset)``: the plant a reduced design's feedback is tuned on, how the
    controller measures it (``Θ_p = C Θ`` of the full arm's angles), and ``full tip mass −
    plant tip mass`` [kg] (0) — the full arm if it has at most :data:`CHECK_MODES`
    masses, else the full arm's modal truncation to ``|s| <`` :data:`CHECK_NYQUIST_MULTIPLE`
    ``· π/period`` (:func:`~flexarm.model.reduction.modal_plant`: its own modes, shapes
    and damping; the loop's slow poles to a few 1e-3 1/s, docs/distributed-beams.md).
    Kept for the last few reductions (a build computes it for the tuning, the check of
    the loop that runs and the observer's check; the model objects are immutable)."""
    full = reduction.full
    if full.n <= CHECK_MODES:
        return full, reduction.measurement, 0.0
    return (modal_plant(full, CHECK_NYQUIST_MULTIPLE * np.pi / period), reduction.measurement, 0.0)


def tuning_loop(controller: GeneralController, tip_mass: float, *, plant=None,
                measurement=None) -> GeneralSchemeLoop:
    """The loop that runs of the general-scheme ``controller``, for any gains, on ``plant``
    measured by ``measurement`` — by default the plant its feedback is tuned on: its own
    arm, or for a reduced design that of :func:`check_plant` — carrying ``tip_mass`` [kg]
    (the full arm's: :func:`check_plant`'s plants carry the full tip mass)."""
    reduction = controller.reduction
    if plant is None:
        plant, measurement = ((controller.arm, None) if reduction is None else
                              check_plant(reduction, controller.motor_loop.period)[:2])
    return GeneralSchemeLoop(plant.with_tip_mass(tip_mass),
                             design=controller.motor_loop.design,
                             outer_ratio=controller.outer_ratio,
                             model=None if reduction is None else controller.arm,
                             measurement=measurement)


def running_loop_poles(controller, arm: Arm | None = None, *, tip_mass: float | None = None):
    """Poles [1/s] of the loop that runs: ``controller`` (its nominal tuning) regulating
    ``arm`` (default: the controller's own, nominal arm) to rest.

    The exact linear sampled-data model of :mod:`~flexarm.control.sampled_loop` (inner
    loop of Fig. 3 with its one-sample delay, outer loop held between its samples,
    velocities by (17), no Coulomb friction), as equivalent continuous poles.

    Parameters
    ----------
    controller
        A :class:`GeneralController` or :class:`MinimumPhaseController`; one designed on
        a reduced model (``controller.reduction``) measures the plant at its points.
    arm
        The plant; default ``controller.arm``, or the full arm of a reduced design.
    tip_mass
        Run the plant with this tip mass [kg] instead of its own (the controller's
        gains and tip-mass model stay nominal).
    """
    reduction = getattr(controller, "reduction", None)
    if arm is None:
        arm = controller.arm if reduction is None else reduction.full
    plant = arm if tip_mass is None else arm.with_tip_mass(tip_mass)
    design = controller.motor_loop.design
    if isinstance(controller, GeneralController):
        return general_scheme_poles(
            plant, controller.feedback.gains, design=design, outer_ratio=controller.outer_ratio,
            model=None if reduction is None else controller.arm,
            measurement=None if reduction is None else reduction.measurement)
    return minimum_phase_scheme_poles(plant, design=design,
                                      gc_filter=DiscreteFilter.from_tf(controller.gc),
                                      gain=controller.arm.tip_mass,
                                      filter_alpha=controller.measurement_filter.alpha)


def _slowest_text(poles) -> str:
    slow = poles[np.argsort(-poles.real)][:4]
    return ", ".join(f"{p.real:.3g}{p.imag:+.3g}j" for p in slow)


def _checked(controller, reduction):
    """``controller`` (with its ``reduction``, ``None`` for a full-model design) if the
    loop that runs on the nominal (full) arm is stable, else a :class:`DesignError`
    saying what to change."""
    controller.reduction = reduction
    if isinstance(controller, GeneralController) and controller.planning:
        # what the observer-fed return and hold are checked on once retuned (service()):
        # the plant, its measurement, and its tip mass less the design model's
        if reduction is None:
            controller.observer_check = (controller.arm, None, 0.0)
        else:
            plant, measurement, offset = check_plant(reduction, controller.period)
            controller.observer_check = (plant, measurement, reduction.tip_offset - offset)
    poles = running_loop_poles(controller)
    if np.all(np.isfinite(poles)) and poles.real.max() < 0.0:
        return controller
    arm = controller.arm if reduction is None else reduction.full
    if isinstance(controller, GeneralController):
        modes = arm.n if reduction is None else reduction.modes
        advice = ("a feedback of lower bandwidth (a larger input_weight R2, or a smaller "
                  "state_weight R1), a faster inner loop (motor_loop), or another number of "
                  f"design modes (design_modes; this design used {modes} of the arm's {arm.n})")
        what = f"the feedback ({TUNING_TEXT[controller.feedback.tuning]})"
    else:
        advice = ("a tip PD of lower gain (pd), a faster inner loop (motor_loop), or a "
                  "general-scheme design")
        what = "the tip PD (27) with law (7)"
    raise DesignError(
        f"arm {arm.name!r}: no stable design found: with {what} the loop that runs "
        f"(inner loop, delay, outer sampling) is unstable on the nominal arm "
        f"({arm.tip_mass * 1e3:.4g} g tip mass), slowest poles {_slowest_text(poles)} 1/s; "
        f"expected every pole at Re < 0. Change: {advice}")


def _given_gains(gains, n: int) -> np.ndarray:
    """``feedback`` given as the gains ``Λ = (Λ1, Λ2)`` of (14): ``2n`` finite numbers."""
    try:
        values = np.asarray(gains, dtype=float)
    except (TypeError, ValueError):
        values = None
    if values is None or values.shape != (2 * n,) or not np.all(np.isfinite(values)):
        raise DesignError(f"feedback: expected one of {', '.join(FEEDBACK_KINDS)} or the gains "
                          f"Lambda = (Lambda1, Lambda2) of (14), {2 * n} finite numbers for the "
                          f"{n}-mass design model, got {describe(gains)}")
    values = values.copy()
    values.setflags(write=False)
    return values


def default_state_weight(n: int):
    """``R1 = diag(1, …, 1, 2, 0, …, 0)``: positions, the tip's twice (6.2.2)."""
    weights = [1.0] * (n - 1) + [2.0] + [0.0] * n
    return weights


def _general(arm: Arm, controller: str, maneuver: Maneuver, loop: MotorLoop, *, start: float,
             initial_angle: float, settle_time: float, estimator: str, release_after: float,
             transition: float | None, state_weight, input_weight: float, outer_ratio: int,
             retune: str, feedback: str, max_identification_time: float,
             supervisor: SupervisorSettings | None, safety: SafetySettings,
             estimation: dict, measurement_filter: float | None,
             reduction: ReducedModel | None) -> GeneralController:
    transition = maneuver.duration / 3.0 if transition is None else transition
    profile = QuasiParabolicProfile(distance=maneuver.distance, duration=maneuver.duration,
                                    transition=transition, start=start, initial=initial_angle)
    weights = default_state_weight(arm.n) if state_weight is None else state_weight
    lqr = lqr_design(arm, weights, input_weight)
    design = lqr
    check = {} if reduction is None else dict(zip(("plant", "measurement"),
                                                   check_plant(reduction, loop.period)[:2]))
    if not isinstance(feedback, str):
        design = dataclasses.replace(lqr, gains=_given_gains(feedback, arm.n),
                                     tuning="given")
        design = dataclasses.replace(design, poles=closed_loop_poles(arm, design.gains))
    elif feedback == "auto":
        running = general_scheme_poles(check.get("plant", arm), lqr.gains, design=loop.design,
                                       outer_ratio=outer_ratio,
                                       model=arm if check else None,
                                       measurement=check.get("measurement"))
        feedback = "lqr" if running.real.max() <= -STABILITY_MARGIN else "sampled"
    if isinstance(feedback, str) and feedback == "sampled":
        tuned = lqr_on_sampled_loop(arm, lqr.gains, design=loop.design,
                                    state_weight=lqr.state_weight, input_weight=lqr.input_weight,
                                    outer_ratio=outer_ratio, margin=STABILITY_MARGIN, **check)
        design = dataclasses.replace(lqr, gains=tuned, poles=closed_loop_poles(arm, tuned),
                                     tuning="sampled")
    payload = None
    if controller == "adaptive":
        # on a reduced model (19) is corrected for the beam between the points (the
        # other methods take the reduced model's relation as it is)
        payload = PayloadEstimator(arm, period=loop.period, start=start, method=estimator,
                                   release_after=release_after, release="consistent",
                                   max_time=max_identification_time, mass_range=safety.mass_range,
                                   reduction=reduction, **estimation)
    return GeneralController(arm, profile, loop, design, start=start, outer_ratio=outer_ratio,
                             adaptive=controller == "adaptive", estimator=payload,
                             retune_method=retune, supervisor=supervisor, hold_time=settle_time,
                             target_poles=lqr.poles, safety=safety,
                             measurement_filter=measurement_filter)


def _shaped(arm: Arm, kind: str, maneuver: Maneuver, loop: MotorLoop, *, general: bool,
            start: float, initial_angle: float, settle_time: float, transition: float | None,
            safety: SafetySettings) -> ShapedMotorController:
    """The motor loop following the scheme's own profile (parabolic, or quasi-parabolic on
    a general arm) shaped for the nominal arm's first clamped mode."""
    if general:
        transition = maneuver.duration / 3.0 if transition is None else transition
        profile = QuasiParabolicProfile(distance=maneuver.distance, duration=maneuver.duration,
                                        transition=transition, start=start, initial=initial_angle)
    else:
        profile = ParabolicProfile(distance=maneuver.distance, duration=maneuver.duration,
                                   start=start, initial=initial_angle)
    design = shaper(kind, float(arm.natural_frequencies()[0]), arm.beam.damping)
    return ShapedMotorController(arm, profile, loop, design, settle_time=settle_time,
                                 safety=safety)


def _robust(arguments: dict):
    """The nominal design for the tip mass of the best worst case
    (:func:`~flexarm.control.robust.robust_design_mass`); the minimum-phase scheme keeps
    the nominal design's tip PD, so only the gain ``m̂_n`` changes; the general scheme's
    feedback gains are then tuned for the worst case over the payload range
    (:func:`~flexarm.control.robust.multi_model_gains`, on the loop that runs: the arm's
    own, or the plant a reduced design is tuned on, :func:`check_plant`)."""
    arm = arguments["arm"]
    options = {**arguments, "controller": "nominal"}
    nominal = build_controller(**options)
    if isinstance(nominal, MinimumPhaseController):
        options["pd"] = nominal.pd

    def design(mass: float):
        return build_controller(**{**options, "arm": arm.with_tip_mass(mass)})

    def poles_of(controller, payload: float):
        return running_loop_poles(controller, tip_mass=payload)

    mass, worst = robust_design_mass(design, poles_of, arm.tip_mass)
    controller = design(mass)
    if isinstance(controller, GeneralController):
        loops = [tuning_loop(controller, payload).poles for payload in payload_grid(arm.tip_mass)]
        gains = multi_model_gains(loops, controller.feedback.gains)
        if not np.array_equal(gains, controller.feedback.gains):
            tuned = build_controller(**{**options, "arm": arm.with_tip_mass(mass),
                                        "feedback": gains})
            tuned_worst = worst_abscissa(tuned, payload_grid(arm.tip_mass), poles_of)
            if tuned_worst < worst:
                controller, worst = tuned, tuned_worst
    controller.robust_design = {"design_mass_kg": mass, "worst_slowest_pole_per_s": worst}
    return controller
