"""Choose and build a tip-position controller for an arm (``build_controller``).

The design is a short pipeline of named steps, each taking what the one before produced:

1. :func:`design_request` — the options: the arguments, then the arm's ``[controller]``
   section, then the defaults, checked (:class:`DesignRequest`);
2. :func:`design_model_step` — the model the design is on: the arm itself, or its
   reduction to the modes below the inner loop's bandwidth (:class:`DesignModel`);
3. :func:`motor_loop_step` — the inner loop of Fig. 3 on that model;
4. :func:`feedback_step` — the tip loop: the general scheme's state feedback (13)-(14)
   (the LQR, tuned on the loop that runs, or given), or the minimum-phase scheme's tip PD
   (27) (:class:`TipLoop`);
5. :func:`estimator_step` — the payload estimator of 5.1 (adaptive only), its settings
   (:class:`~flexarm.control.estimator_settings.EstimatorSettings`) resolved for the
   scheme and the adaptation;
6. :func:`supervisor_step` — the general scheme's phase switching (four phases or the
   single move);
7. :func:`assembly_step` — the controller object from the parts;
8. :func:`checked` — the loop that runs (on the nominal, full arm) must be stable; it is
   computed from the assembled controller (its discretised compensators and gains as
   the kernel holds them), so this check comes last.

The input-shaping baselines stop after step 3 (:func:`shaped_step`); ``"robust"``
repeats the pipeline over design masses (:func:`_robust`).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from ..adapt.payload_estimator import PayloadEstimator
from ..adapt.supervisor import (SINGLE_MOVE_CONSISTENCY, SINGLE_MOVE_ESTIMATOR, SupervisorSettings,
                                adaptation_options)
from ..determinism import one_blas_thread
from ..errors import DesignError, ModelError, describe, positive_number
from ..model.arm import Arm, Maneuver
from ..model.geometry import radius_from_identified
from ..model.reduction import ReducedModel, design_mode_count, modal_plant, reduce_arm
from ..names import (CONTROLLER_KINDS, EXCITATION_KIND, FEEDBACK_KINDS, PAPER_CONTROLLER_KINDS,
                     RETUNE_METHODS, SHAPER_KINDS, estimator_method)
from .motor_loop_design import arm_motor_loop, loop_bandwidth
from .discrete import DiscreteFilter
from .estimator_settings import EstimatorSettings
from .feedback import TUNING_TEXT, FeedbackDesign, closed_loop_poles, lqr_design
from .sampled_loop import (STABILITY_MARGIN, GeneralSchemeLoop, general_scheme_poles,
                           lqr_on_sampled_loop, minimum_phase_scheme_poles)
from .general import GeneralController
from .guard import SafetySettings
from .measurement_filter import MeasurementFilter
from .minimum_phase import PAPER_TIP_PD, LeadPD, MinimumPhaseController, tip_pd_for_filter
from .motor_loop import PAPER_MOTOR_LOOP, MotorLoop, MotorLoopDesign
from .profiles import ParabolicProfile, QuasiParabolicProfile
from .replanning import PlanSettings
from .input_shaping import shaper
from .refusal import UnstableDesignError, diagnosed
from .robust import multi_model_gains, payload_grid, robust_design_mass, worst_abscissa
from .shaped import ShapedMotorController

__all__ = ["build_controller", "running_loop_poles", "check_plant", "tuning_loop", "CONTROLLER_KINDS",
           "STABILITY_MARGIN", "EstimatorSettings", "PAPER_CONTROLLER_KINDS", "FEEDBACK_KINDS"]

#: The four phases on a reduced design model refine the estimate through phase 2 until its
#: relative standard deviation is within this, or the identification time ends
#: (:func:`_estimation`), which is then :data:`REDUCED_IDENTIFICATION_TIME` after the
#: motion starts: on the example beam (first mode 5.9 rad/s) with 1 mrad of sensor noise
#: 0.3 s leaves half the estimates at 162 g uncertain (rejected), and refining for longer
#: than 0.4 s spreads them (the twice-integrated noise of the measured angles: 18 g, 6
#: seeds, within 3.3 % at 0.4 s, 6.7 % at 0.6 s, 9.6 % at 1 s; at 0.1 mrad within 1.1 %).
REDUCED_REFINE_TO = 0.002
REDUCED_IDENTIFICATION_TIME = 0.4
#: The general scheme's identification time without a reduced design model [s].
IDENTIFICATION_TIME = 0.3
#: On a reduced design model the single move estimates with (19), corrected for the beam
#: between the points (the output-error fit needs the design model's own beam).
REDUCED_MODEL_ESTIMATOR = "double-integration"
#: The estimator otherwise (:class:`~flexarm.control.estimator_settings.EstimatorSettings`).
DEFAULT_ESTIMATOR = "double-integration"


@one_blas_thread
def build_controller(arm: Arm, controller: str = "adaptive", *, maneuver: Maneuver | None = None,
                     start: float = 0.1, initial_angle: float = 0.0, settle_time: float = 1.0,
                     estimation: EstimatorSettings | None = None, estimator: str | None = None,
                     release_after: float | None = None, regression: str | None = None,
                     max_uncertainty: float | None = None, refine_to: float | None = None,
                     max_identification_time: float | None = None,
                     measurement_filter: float | str | None = "auto",
                     noise_budget: float | None = 0.8,
                     motor_loop: MotorLoopDesign | str | None = None, period: float | None = None,
                     pd: LeadPD | None = None,
                     friction_sign: str = "velocity-or-demand", transition: float | None = None,
                     state_weight=None, input_weight: float | None = None, outer_ratio: int = 2,
                     retune: str | None = None, feedback=None,
                     supervisor: SupervisorSettings | None = None,
                     adaptation: str = "four-phase",
                     safety: SafetySettings | None = None, design_modes: int | None = None,
                     sensor_positions=None, plan: PlanSettings | None = None):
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
        (:data:`flexarm.names.CONTROLLER_KINDS`.) Also ``"excite"``
        (:data:`flexarm.names.EXCITATION_KIND`): the identification experiment on the
        motor alone (``arm`` may be a :class:`~flexarm.model.arm.Motor`; only
        ``motor_loop`` applies, the excitation's own options are those of
        :func:`flexarm.control.excitation.build_excitation`; docs/identification.md).
    maneuver
        The tip motion; defaults to ``arm.maneuver``.
    start
        Time the motion starts [s] (the arm rests before).
    initial_angle
        Tip angle at rest before the motion [rad]; the move goes to
        ``initial_angle + maneuver.distance``.
    settle_time
        Time after the motion included in the controller's ``horizon`` [s].
    estimation
        The payload estimator of 5.1
        (:class:`~flexarm.control.estimator_settings.EstimatorSettings`: its method,
        release, regression, uncertainty limit, refinement and identification time, and
        their defaults); ``None``: the defaults.
    estimator, release_after, regression, max_uncertainty, refine_to, max_identification_time
        One field of ``estimation`` each (``estimator`` is its ``method``), replacing
        that field when given.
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
    motor_loop
        The inner loop of Fig. 3: its compensators (a
        :class:`~flexarm.control.motor_loop.MotorLoopDesign`) or one of
        :data:`~flexarm.control.motor_loop_design.MOTOR_LOOP_CHOICES`: ``"auto"`` (default)
        the paper's ``A(z) = 17.442 − 2.442 z⁻¹``, ``B(z) = 6.667 − 5.667 z⁻¹`` (6.1.1) on the
        paper's motor at 3 ms (the presets, the examples), else the loop designed for the
        arm's own motor at ``period``
        (:func:`~flexarm.control.motor_loop_design.motor_loop_for`, 0.1–0.3 s, kept for the
        next builds); ``"paper"``; ``"designed"``
        (:func:`~flexarm.control.motor_loop_design.arm_motor_loop`). The excitation
        (``"excite"``) keeps the paper's loop by default: it runs before the motor is known.
    period
        Inner-loop period ``T`` [s] (default: the given design's, else 3 ms); the outer
        loop runs at ``outer_ratio·T``. Only a designed loop runs at another period than
        the paper's 3 ms.
    pd
        Tip PD. ``pd=None``: the paper's (27), its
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
    plan
        General scheme, adaptive: the replanning at the switch and the four phases'
        planned return (:class:`~flexarm.control.replanning.PlanSettings`, e.g.
        ``estimate_friction``); ``None``: the defaults.

    Arguments left at ``None`` take the arm's ``controller_options`` (an arm file's
    ``[controller]`` section), then the defaults above.

    Returns
    -------
    MinimumPhaseController, GeneralController, ShapedMotorController or ExcitationController
        Section 4.1 for minimum-phase arms, section 4.2 otherwise; a shaper kind gives the
        shaped motor loop; ``"excite"`` the excitation.

    Raises
    ------
    DesignError
        On invalid options, and when the loop that runs (:func:`running_loop_poles`:
        the exact sampled-data loop of the nominal arm, inner loop and outer sampling
        included) is not stable: an
        :class:`~flexarm.control.refusal.UnstableDesignError` whose message gives its
        slowest poles, the cause when it is known (the option asked for; an undamped
        beam) and only the changes that were tried and gave a stable design
        (``remedies``; :func:`~flexarm.control.refusal.diagnosed`, a few more designs).
    """
    arguments = dict(locals())
    try:
        return _designed(arguments)
    except UnstableDesignError as exc:   # say what is wrong and what was checked to help
        raise diagnosed(exc, arguments, _designed) from None


def _designed(arguments: dict):
    """:func:`build_controller` of ``arguments`` (all its parameters), without the
    diagnosis of a refusal (:mod:`~flexarm.control.refusal`)."""
    arm, controller = arguments["arm"], arguments["controller"]
    if controller == EXCITATION_KIND:   # an arm or a motor: the excitation's defaults
        from .excitation import build_excitation
        motor_loop, period = arguments["motor_loop"], arguments["period"]
        if motor_loop is None and period is None:
            motor_loop = PAPER_MOTOR_LOOP   # identification: the motor is not known yet
        else:
            motor_loop = arm_motor_loop(getattr(arm, "motor", arm),
                                        "paper" if motor_loop is None else motor_loop, period)
        return build_excitation(arm, motor_loop=motor_loop)
    if controller not in CONTROLLER_KINDS:
        raise DesignError(f"controller: expected one of {', '.join(CONTROLLER_KINDS)} or "
                          f"{EXCITATION_KIND}, got {describe(controller)}")
    if controller == "robust":
        return _robust(arguments)
    request = design_request(arguments)
    model = design_model_step(request)
    loop = motor_loop_step(request, model)
    if controller in SHAPER_KINDS:
        return shaped_step(request, model, loop)
    tip_loop = feedback_step(request, model, loop)
    estimator = estimator_step(request, model, loop)
    supervisor = supervisor_step(request)
    return checked(assembly_step(request, model, loop, tip_loop, estimator, supervisor),
                   model.reduction)


# -- 1. the options ---------------------------------------------------------------------------
@dataclass(frozen=True)
class DesignRequest:
    """What :func:`build_controller` was asked for, each option resolved from the
    argument, then the arm's ``controller_options``, then the default, and checked
    (``feedback``: a kind or the gains; ``measurement_filter``: a corner frequency or
    ``None``). ``general``: the arm is not minimum phase (section 4.2). ``experiment``:
    the adaptation the supervisor runs (``adaptation``, or a given supervisor's own)."""

    arm: Arm
    controller: str
    general: bool
    maneuver: Maneuver
    start: float
    initial_angle: float
    settle_time: float
    estimation: EstimatorSettings
    measurement_filter: float | None
    noise_budget: float | None
    motor_loop: MotorLoopDesign
    pd: LeadPD | None
    friction_sign: str
    transition: float | None
    state_weight: object
    input_weight: float
    outer_ratio: int
    retune: str
    feedback: object
    supervisor: SupervisorSettings | None
    adaptation: str
    experiment: str
    safety: SafetySettings
    design_modes: int | None
    sensor_positions: object
    plan: PlanSettings | None


def design_request(arguments: dict) -> DesignRequest:
    """Step 1: :func:`build_controller`'s ``arguments`` resolved and checked."""
    arm, controller = arguments["arm"], arguments["controller"]
    safety = arguments["safety"]
    if safety is None:
        safety = SafetySettings()
    elif not isinstance(safety, SafetySettings):
        raise DesignError(f"safety: expected a SafetySettings or None, got {describe(safety)}")
    if arguments["plan"] is not None and not isinstance(arguments["plan"], PlanSettings):
        raise DesignError(f"plan: expected a PlanSettings or None, got {describe(arguments['plan'])}")
    options = arm.controller_options
    estimation = arguments["estimation"]
    if estimation is None:
        estimation = EstimatorSettings()
    elif not isinstance(estimation, EstimatorSettings):
        raise DesignError(f"estimation: expected an EstimatorSettings or None, got {describe(estimation)}")
    estimation = estimation.given(
        method=arguments["estimator"], release_after=arguments["release_after"],
        regression=arguments["regression"], max_uncertainty=arguments["max_uncertainty"],
        refine_to=arguments["refine_to"],
        max_identification_time=arguments["max_identification_time"])
    if estimation.method is None:
        estimation = estimation.given(method=options.get("estimator"))

    def option(name: str, default=None):
        value = arguments[name]
        return options.get(name, default) if value is None else value

    general = not arm.is_minimum_phase()  # from the full model's tip zeros
    maneuver = arguments["maneuver"] if arguments["maneuver"] is not None else arm.maneuver
    if maneuver is None:
        raise DesignError(f"arm {arm.name!r}: no maneuver given and the arm has no default maneuver")
    feedback = option("feedback", "auto")
    if isinstance(feedback, str):
        if feedback not in FEEDBACK_KINDS:
            raise DesignError(f"feedback: expected one of {', '.join(FEEDBACK_KINDS)} or the gains "
                              f"Lambda, got {describe(feedback)}")
    elif not general:
        raise DesignError(f"feedback: gains Lambda are for the general scheme; arm {arm.name!r} "
                          f"is minimum phase (its tip PD is the pd option), got {describe(feedback)}")
    retune = option("retune", "auto")
    if retune is None:
        retune = "auto"
    if retune not in RETUNE_METHODS:
        raise DesignError(f"retune: expected one of {', '.join(RETUNE_METHODS)}, "
                          f"got {describe(retune)}")
    adaptation, supervisor = arguments["adaptation"], arguments["supervisor"]
    if adaptation != "four-phase":
        if controller != "adaptive" or not general:
            raise DesignError(f"adaptation: {adaptation!r} is for the adaptive controller of the "
                              f"general (non-minimum-phase) scheme; got a {controller} controller "
                              f"of the {'general' if general else 'minimum-phase'} scheme")
        adaptation_options(adaptation)     # a known adaptation
    noise_budget = arguments["noise_budget"]
    if noise_budget is not None and controller not in SHAPER_KINDS:
        noise_budget = positive_number("noise_budget", noise_budget, error=DesignError,
                                       unit="(fraction of the current limit)")
    measurement_filter = arguments["measurement_filter"]
    if measurement_filter == "auto":
        measurement_filter = None if general else 100.0
    return DesignRequest(
        arm=arm, controller=controller, general=general, maneuver=maneuver,
        start=arguments["start"], initial_angle=arguments["initial_angle"],
        settle_time=arguments["settle_time"], estimation=estimation,
        measurement_filter=measurement_filter, noise_budget=noise_budget,
        motor_loop=arm_motor_loop(arm.motor, option("motor_loop", "auto"), option("period")),
        pd=arguments["pd"],
        friction_sign=arguments["friction_sign"], transition=option("transition"),
        state_weight=option("state_weight"), input_weight=option("input_weight", 1.0),
        outer_ratio=arguments["outer_ratio"], retune=retune, feedback=feedback,
        supervisor=supervisor, adaptation=adaptation,
        experiment=(adaptation if adaptation != "four-phase" or supervisor is None
                    else supervisor.adaptation),
        safety=safety, design_modes=option("design_modes"),
        sensor_positions=option("sensor_positions"), plan=arguments["plan"])


# -- 2. the design model ------------------------------------------------------------------------
@dataclass(frozen=True)
class DesignModel:
    """The model a controller is designed on: ``arm`` — the nominal arm ``full`` itself,
    or the model of its ``reduction`` (:class:`~flexarm.model.reduction.ReducedModel`)."""

    full: Arm
    arm: Arm
    reduction: ReducedModel | None


def design_model_step(request: DesignRequest) -> DesignModel:
    """Step 2: the general scheme's feedback controllers on an arm with more modes than
    the inner loop's bandwidth are designed on a reduced model (:func:`_reduction`)."""
    reduction = (_reduction(request.arm, request.motor_loop, request.design_modes,
                            request.sensor_positions)
                 if request.general and request.controller not in SHAPER_KINDS else None)
    return DesignModel(full=request.arm, reduction=reduction,
                       arm=request.arm if reduction is None else reduction.arm)


# -- 3. the motor loop --------------------------------------------------------------------------
def motor_loop_step(request: DesignRequest, model: DesignModel) -> MotorLoop:
    """Step 3: the inner loop of Fig. 3 (``motor_loop``) on the design model."""
    return MotorLoop(model.arm, request.motor_loop, friction_sign=request.friction_sign)


def shaped_step(request: DesignRequest, model: DesignModel,
                loop: MotorLoop) -> ShapedMotorController:
    """The input-shaping baselines after step 3: the motor loop following the scheme's
    own profile (parabolic, or quasi-parabolic on a general arm) shaped for the nominal
    arm's first clamped mode."""
    arm, maneuver, start = model.arm, request.maneuver, request.start
    if request.general:
        transition = maneuver.duration / 3.0 if request.transition is None else request.transition
        profile = QuasiParabolicProfile(distance=maneuver.distance, duration=maneuver.duration,
                                        transition=transition, start=start,
                                        initial=request.initial_angle)
    else:
        profile = ParabolicProfile(distance=maneuver.distance, duration=maneuver.duration,
                                   start=start, initial=request.initial_angle)
    design = shaper(request.controller, float(arm.natural_frequencies()[0]), arm.beam.damping)
    return ShapedMotorController(arm, profile, loop, design, settle_time=request.settle_time,
                                 safety=request.safety)


# -- 4. the feedback ----------------------------------------------------------------------------
@dataclass(frozen=True)
class TipLoop:
    """The tip loop of a scheme: the general scheme's state feedback ``feedback`` (13)-(14)
    and the LQR's closed-loop poles ``target_poles`` (what retuning places), or the
    minimum-phase scheme's tip PD ``pd`` (27)."""

    feedback: FeedbackDesign | None = None
    target_poles: np.ndarray | None = None
    pd: LeadPD | None = None


def feedback_step(request: DesignRequest, model: DesignModel, loop: MotorLoop) -> TipLoop:
    """Step 4: the general scheme's gains — the LQR (13)-(14), kept if the loop that runs
    with them keeps :data:`STABILITY_MARGIN` (``feedback="auto"``), else tuned on that
    loop, or the gains given — or the minimum-phase scheme's tip PD (the paper's (27),
    re-tuned for the measurement filter)."""
    arm = model.arm
    if not request.general:
        pd = request.pd
        if pd is None:
            alpha = MeasurementFilter(request.measurement_filter, period=loop.period,
                                      n=arm.n).alpha
            pd = PAPER_TIP_PD if alpha is None else tip_pd_for_filter(
                arm, PAPER_TIP_PD, design=request.motor_loop, filter_alpha=alpha,
                period=loop.period)
        return TipLoop(pd=pd)
    state_weight, feedback, outer_ratio = request.state_weight, request.feedback, request.outer_ratio
    if model.reduction is not None and state_weight is not None:
        state_weight = _reduced_state_weight(state_weight, model.reduction)
    weights = default_state_weight(arm.n) if state_weight is None else state_weight
    lqr = lqr_design(arm, weights, request.input_weight)
    design = lqr
    check = {} if model.reduction is None else dict(zip(("plant", "measurement"),
                                                         check_plant(model.reduction, loop.period)[:2]))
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
    return TipLoop(feedback=design, target_poles=lqr.poles)


# -- 5. the estimator -----------------------------------------------------------------------------
def estimator_step(request: DesignRequest, model: DesignModel,
                   loop: MotorLoop) -> PayloadEstimator | None:
    """Step 5: the adaptive controller's payload estimator, its
    :class:`~flexarm.control.estimator_settings.EstimatorSettings` resolved: the single
    move's early, rough release (:func:`~flexarm.adapt.supervisor.adaptation_options`);
    on the minimum-phase scheme an early release and a refinement where the stated
    uncertainty is honest (:meth:`~flexarm.names.EstimatorMethod.white_tip_residuals`);
    on the general scheme a release once consistent (:func:`_estimation`). ``None`` for
    the nominal controller."""
    if request.controller != "adaptive":
        return None
    settings, reduction = request.estimation, model.reduction
    method = settings.method
    release_after, max_uncertainty, refine_to = (settings.release_after, settings.max_uncertainty,
                                                 settings.refine_to)
    if request.adaptation != "four-phase":
        if method is None:       # the single move's, except on a reduced design model
            method = REDUCED_MODEL_ESTIMATOR if reduction is not None else SINGLE_MOVE_ESTIMATOR
        single = adaptation_options(request.adaptation, estimator=method)
        release_after = single["release_after"] if release_after is None else release_after
        max_uncertainty = single["max_uncertainty"] if max_uncertainty is None else max_uncertainty
        refine_to = single["refine_to"] if refine_to is None else refine_to
    if max_uncertainty is None:
        max_uncertainty = 0.05
    if method is None:
        method = DEFAULT_ESTIMATOR
    regression = "compliance" if settings.regression is None else settings.regression
    start, mass_range = request.start, request.safety.mass_range
    if request.general:
        max_time = settings.max_identification_time
        if max_time is None:
            max_time = IDENTIFICATION_TIME if reduction is None else REDUCED_IDENTIFICATION_TIME
        # on a reduced model (19) is corrected for the beam between the points (the
        # other methods take the reduced model's relation as it is)
        return PayloadEstimator(model.arm, period=loop.period, start=start, method=method,
                                release_after=0.15 if release_after is None else release_after,
                                release="consistent", max_time=max_time, mass_range=mass_range,
                                reduction=reduction,
                                **_estimation(request.experiment, regression, max_uncertainty,
                                              refine_to, reduced=reduction is not None))
    # early release and refinement only where the stated uncertainty is honest (white residuals)
    honest = estimator_method(method).white_tip_residuals(regression) and bool(max_uncertainty)
    if release_after is None:
        release_after = 0.05 if honest else 0.15
    if refine_to is None:
        refine_to = 0.02 if honest else 0.0
    return PayloadEstimator(model.arm, period=loop.period, start=start, method=method,
                            release_after=release_after, mass_range=mass_range,
                            regression=regression, max_uncertainty=max_uncertainty,
                            refine_to=refine_to)


# -- 6. the supervisor -------------------------------------------------------------------------
def supervisor_step(request: DesignRequest) -> SupervisorSettings | None:
    """Step 6: the general scheme's phase switching — the given settings, their
    ``adaptation`` that of the request's (the single move's defaults when none are given);
    ``None``: the controller's own defaults (the four phases), and on the minimum-phase
    scheme, which has no phases."""
    supervisor = request.supervisor
    if not request.general or request.adaptation == "four-phase":
        return supervisor
    if supervisor is None:
        return adaptation_options(request.adaptation)["supervisor"]
    return dataclasses.replace(supervisor, adaptation=request.adaptation)


# -- 7. the assembly ---------------------------------------------------------------------------
def assembly_step(request: DesignRequest, model: DesignModel, loop: MotorLoop, tip_loop: TipLoop,
                  estimator: PayloadEstimator | None, supervisor: SupervisorSettings | None):
    """Step 7: the controller of the scheme from its parts, following the profile of
    the maneuver (the general scheme's quasi-parabolic one of (21), the minimum-phase
    scheme's parabolic one)."""
    arm, maneuver, start = model.arm, request.maneuver, request.start
    adaptive = request.controller == "adaptive"
    if request.general:
        transition = maneuver.duration / 3.0 if request.transition is None else request.transition
        profile = QuasiParabolicProfile(distance=maneuver.distance, duration=maneuver.duration,
                                        transition=transition, start=start,
                                        initial=request.initial_angle)
        return GeneralController(arm, profile, loop, tip_loop.feedback, start=start,
                                 outer_ratio=request.outer_ratio, adaptive=adaptive,
                                 estimator=estimator, retune_method=request.retune,
                                 supervisor=supervisor, hold_time=request.settle_time,
                                 target_poles=tip_loop.target_poles, safety=request.safety,
                                 measurement_filter=request.measurement_filter,
                                 plan=request.plan)
    profile = ParabolicProfile(distance=maneuver.distance, duration=maneuver.duration, start=start,
                               initial=request.initial_angle)
    budget = request.noise_budget
    return MinimumPhaseController(arm, profile, loop, pd=tip_loop.pd, adaptive=adaptive,
                                  estimator=estimator, settle_time=request.settle_time,
                                  safety=request.safety,
                                  measurement_filter=request.measurement_filter,
                                  noise_budget=None if budget is None
                                  else budget * arm.motor.current_limit)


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


def checked(controller, reduction):
    """Step 8: ``controller`` (with its ``reduction``, ``None`` for a full-model design)
    if the loop that runs on the nominal (full) arm is stable, else a
    :class:`~flexarm.control.refusal.UnstableDesignError` (to which
    :func:`build_controller` adds what was checked to help)."""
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
    what = (f"the feedback ({TUNING_TEXT[controller.feedback.tuning]})"
            if isinstance(controller, GeneralController) else "the tip PD (27) with law (7)")
    raise UnstableDesignError(
        f"arm {arm.name!r}: no stable design found: with {what} the loop that runs "
        f"(inner loop, delay, outer sampling) is unstable on the nominal arm "
        f"({arm.tip_mass * 1e3:.4g} g tip mass), slowest poles {_slowest_text(poles)} 1/s; "
        f"expected every pole at Re < 0.", controller=controller)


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


def _robust(arguments: dict):
    """The nominal design for the tip mass of the best worst case
    (:func:`~flexarm.control.robust.robust_design_mass`); the minimum-phase scheme keeps
    the nominal design's tip PD, so only the gain ``m̂_n`` changes; the general scheme's
    feedback gains are then tuned for the worst case over the payload range
    (:func:`~flexarm.control.robust.multi_model_gains`, on the loop that runs: the arm's
    own, or the plant a reduced design is tuned on, :func:`check_plant`)."""
    arm = arguments["arm"]
    options = {**arguments, "controller": "nominal"}
    nominal = _designed(options)
    if isinstance(nominal, MinimumPhaseController):
        options["pd"] = nominal.pd

    def design(mass: float):
        return _designed({**options, "arm": arm.with_tip_mass(mass)})

    def poles_of(controller, payload: float):
        return running_loop_poles(controller, tip_mass=payload)

    mass, worst = robust_design_mass(design, poles_of, arm.tip_mass)
    controller = design(mass)
    if isinstance(controller, GeneralController):
        loops = [tuning_loop(controller, payload).poles for payload in payload_grid(arm.tip_mass)]
        gains = multi_model_gains(loops, controller.feedback.gains)
        if not np.array_equal(gains, controller.feedback.gains):
            tuned = _designed({**options, "arm": arm.with_tip_mass(mass), "feedback": gains})
            tuned_worst = worst_abscissa(tuned, payload_grid(arm.tip_mass), poles_of)
            if tuned_worst < worst:
                controller, worst = tuned, tuned_worst
    controller.robust_design = {"design_mass_kg": mass, "worst_slowest_pole_per_s": worst}
    return controller
