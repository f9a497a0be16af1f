"""The names a user chooses between, and what each payload estimator is, in one place.

Every list of choices (controller kinds, feedback kinds, retune methods, adaptations,
estimator methods, regressions) is defined here once and read by whatever checks or
offers it: :func:`~flexarm.control.design.build_controller`, the arm files'
``[controller]`` section (:mod:`flexarm.model.arm_file`), the command line
(:mod:`flexarm.cli`) and the batch runner (:mod:`flexarm.analysis.batch`). An estimator
method is data (:class:`EstimatorMethod`): the design and the controllers read its
properties (``tip_relation``, ``white_residuals``) instead of testing its name.

This module imports nothing but the standard library and :mod:`flexarm.errors`, so that
the command line can offer the choices before it loads the compiled blocks.

Adding an estimator method: an entry in :data:`ESTIMATORS` (its kernel ``code`` the next
free one) and its branch in :func:`~flexarm.adapt.payload_estimator.estimator_update`
(docs/architecture.md).
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import DesignError, describe

__all__ = ["SHAPER_KINDS", "PAPER_CONTROLLER_KINDS", "CONTROLLER_KINDS", "EXCITATION_KIND",
           "SCENARIO_CONTROLLERS",
           "FEEDBACK_KINDS", "RETUNE_METHODS", "ADAPTATIONS", "REST_TESTS", "REGRESSIONS", "EstimatorMethod",
           "ESTIMATORS", "ESTIMATOR_METHODS", "estimator_method", "estimator_label"]

# -- controllers ----------------------------------------------------------------------------
#: Input shaping on the motor loop (:mod:`flexarm.control.input_shaping`, docs/comparison.md).
SHAPER_KINDS = ("zv", "zvd", "ei")
#: The paper's two controllers (the fault table, docs/robustness.md, runs these).
PAPER_CONTROLLER_KINDS = ("nominal", "adaptive")
#: What :func:`~flexarm.control.design.build_controller` builds: the paper's two, the
#: shapers, and ``"robust"`` (the fixed design of the best worst case over 1/3-3x the
#: payload, docs/comparison.md).
CONTROLLER_KINDS = (*PAPER_CONTROLLER_KINDS, *SHAPER_KINDS, "robust")
#: The identification experiment (:mod:`flexarm.control.excitation`, docs/identification.md):
#: built by :func:`~flexarm.control.design.build_controller`, run by ``flexarm simulate
#: --controller``; not a scenario's controller (it tracks a motor reference, no tip one).
EXCITATION_KIND = "excite"
#: A scenario's controller (batch, sweep, compare): those above, and ``"oracle"`` (the
#: nominal controller designed for the scenario's true tip mass).
SCENARIO_CONTROLLERS = (*CONTROLLER_KINDS, "oracle")
#: The general scheme's feedback: ``"lqr"`` (13)-(14), ``"sampled"`` (tuned on the loop
#: that runs), ``"auto"`` (the LQR if the loop that runs keeps its margin, else sampled).
FEEDBACK_KINDS = ("auto", "lqr", "sampled")
#: The general scheme's retuning at the switch (:class:`~flexarm.control.general.GeneralController`).
RETUNE_METHODS = ("auto", "poles", "lqr", "law", "sampled")
#: The adaptive experiments of the general scheme: the paper's four phases, or one move
#: replanned mid-motion (docs/single-move.md).
ADAPTATIONS = ("four-phase", "single-move")
#: How the four phases' phase 2 decides the arm is back at rest
#: (:class:`~flexarm.adapt.supervisor.SupervisorSettings`): ``"fit"`` (the loop's modes
#: fitted over a window, :mod:`flexarm.adapt.rest_test`) or ``"window"`` (every mass within
#: a tolerance for a while: the paper's test).
REST_TESTS = ("fit", "window")


# -- payload estimators -----------------------------------------------------------------------
#: Which side of the tip relation the noisy tip signal stands on
#: (:mod:`flexarm.adapt.payload_estimator`): ``"compliance"`` (the regressand) or ``"mass"``
#: (the paper's form, the regressor).
REGRESSIONS = ("compliance", "mass")


@dataclass(frozen=True)
class EstimatorMethod:
    """One payload estimator of :class:`~flexarm.adapt.payload_estimator.PayloadEstimator`.

    Parameters
    ----------
    name
        What users write (``estimator = "..."``, ``--estimator``).
    code
        The method's code in the compiled block's design array (its branch in
        :func:`~flexarm.adapt.payload_estimator.estimator_update`).
    equation
        The paper's equation number, ``"(19)"``; ``""`` for a form the paper names
        without one or a method beyond the paper.
    unknowns
        Unknowns of the fit: the mass and the nuisance initial conditions fitted with it.
    tip_relation
        Fits the tip row of (1), ``m_n θn'' = f`` in one of its forms ((18), (19),
        intermediate); ``False``: fits the beam model's response to the measured motor
        angle (output error), whose early estimates and spread are its fit's own.
    white_residuals
        The fit's residuals are the sensors' white noise, so that its stated uncertainty
        is honest; the low-pass filter of the derivative forms colours them (their
        uncertainty is optimistic).
    """

    name: str
    code: int
    equation: str
    unknowns: int
    tip_relation: bool
    white_residuals: bool

    @property
    def label(self) -> str:
        """The name and its equation, ``"double-integration (19)"``."""
        return f"{self.name} {self.equation}".strip()

    def white_tip_residuals(self, regression: str) -> bool:
        """Whether the fit's residuals are the tip sensor's white noise: the tip relation
        with white residuals, solved for the compliance (the noisy tip signal the
        regressand, ``regression="compliance"``). Then its uncertainty is honest and its
        residuals measure the noise: the minimum-phase scheme's early release and its
        noise budget rely on it."""
        return self.tip_relation and self.white_residuals and regression == "compliance"


#: The estimators by name: the three forms of section 5.1 and, beyond the paper, the
#: output-error fit (docs/estimation.md).
ESTIMATORS = {method.name: method for method in (
    EstimatorMethod("double-integration", code=0, equation="(19)", unknowns=3,
                    tip_relation=True, white_residuals=True),
    EstimatorMethod("acceleration", code=2, equation="(18)", unknowns=1,
                    tip_relation=True, white_residuals=False),
    EstimatorMethod("intermediate", code=1, equation="", unknowns=2,
                    tip_relation=True, white_residuals=False),
    EstimatorMethod("output-error", code=3, equation="", unknowns=1,
                    tip_relation=False, white_residuals=True),
)}
#: Their names: ``"double-integration"`` (19), ``"acceleration"`` (18),
#: ``"intermediate"`` (section 5.1), and beyond the paper ``"output-error"``.
ESTIMATOR_METHODS = tuple(ESTIMATORS)


def estimator_method(name, *, field: str = "estimator") -> EstimatorMethod:
    """The :class:`EstimatorMethod` called ``name``; a :class:`~flexarm.errors.DesignError`
    naming ``field`` and the choices for any other value."""
    method = ESTIMATORS.get(name) if isinstance(name, str) else None
    if method is None:
        raise DesignError(f"{field}: expected one of {', '.join(ESTIMATOR_METHODS)}, "
                          f"got {describe(name)}")
    return method


def estimator_label(name) -> str:
    """``name`` with its equation (``"double-integration (19)"``), or ``name`` as text if
    it is no estimator's (a run log's settings may name anything)."""
    method = ESTIMATORS.get(name) if isinstance(name, str) else None
    return str(name) if method is None else method.label
