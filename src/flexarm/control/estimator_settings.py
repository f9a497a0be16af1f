"""How :func:`~flexarm.control.design.build_controller` sets up the payload estimator.

:class:`EstimatorSettings` groups the estimator's options of the design, as
:class:`~flexarm.control.guard.SafetySettings` groups the guard's and
:class:`~flexarm.control.replanning.PlanSettings` the replanning's. A field left at
``None`` takes the arm's ``[controller]`` option (the method), then the default of the
scheme and the adaptation, resolved by the design's estimator step
(:func:`~flexarm.control.design.estimator_step`); the keyword arguments of
``build_controller`` of the same names set one field each.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..names import estimator_method

__all__ = ["EstimatorSettings", "ESTIMATOR_FIELDS"]


@dataclass(frozen=True)
class EstimatorSettings:
    """The payload estimator of an adaptive controller (section 5.1).

    Parameters
    ----------
    method
        ``"double-integration"`` (19), ``"acceleration"`` (18) or ``"intermediate"``, or
        beyond the paper ``"output-error"`` (the beam model's response to the measured
        motor angle fitted to the mass angles; :data:`flexarm.names.ESTIMATORS`).
        Default: (19) for both schemes — the paper used (18) for the general scheme, but
        measured under sensor noise (19) is the most accurate at the end of an
        identification (docs/estimation.md); for ``adaptation="single-move"`` the
        output-error fit, far tighter early in the move (docs/single-move.md), except on
        a reduced design model.
    release_after
        Earliest release of the estimate after the motion starts [s]. Default: 0.05 s on
        the minimum-phase scheme with an estimator whose residuals are the tip sensor's
        white noise ((19) solved for the compliance,
        :meth:`~flexarm.names.EstimatorMethod.white_tip_residuals`) and an uncertainty
        limit — the estimate is released as soon as it is certain to
        ``max_uncertainty``, which matters when the nominal tuning is unstable for the
        payload (Fig. 14) —, else 0.15 s (the paper's release of (19); on the general
        scheme the earliest release of a *consistent* estimate): the other estimators'
        stated uncertainty is optimistic (their filtered residuals are not white).
    regression
        How the estimator fits its relation
        (:class:`~flexarm.adapt.payload_estimator.PayloadEstimator`): ``"compliance"``
        (the noisy tip signal on the left, unbiased under noise; default) or ``"mass"``
        (the paper's form, biased low under noise).
    max_uncertainty
        An estimate whose relative standard deviation exceeds this (default 5 %; 25 % for
        the single move's first, rough release) is not released, and is rejected if
        still so at the end of the identification (0: no check, the paper's release at
        ``release_after``).
    refine_to
        Minimum-phase scheme and the single move: after the release the identification
        goes on, and the controller retunes (single move: and replans) once more when the
        estimate's relative standard deviation is within ``refine_to`` (or at the end of
        the identification); 0: the released estimate is final (the paper's). The general
        scheme's four phases: the identification goes on through phase 2 until then, or
        until phase 3 starts, whose feedforward (21) takes the estimate as it stands (the
        gains stay those of the release). Default: 0.02 with the early release above,
        0.03 for the single move, :data:`~flexarm.control.design.REDUCED_REFINE_TO` for
        the four phases on a reduced design model (``design_modes``; there (19) is also
        corrected for the beam between the measured points,
        :func:`~flexarm.model.reduction.tip_relation`), else 0.
    max_identification_time
        General scheme: if (18) is not consistent this long after the motion starts, the
        estimate is rejected and the nominal tuning kept [s]; a refinement ends then.
        Default 0.3 s, :data:`~flexarm.control.design.REDUCED_IDENTIFICATION_TIME` on a
        reduced design model.

    The values are checked where they are used (the estimator's own checks name them
    ``estimator.<field>``); the method here, since the design reads its properties.
    """

    method: str | None = None
    release_after: float | None = None
    regression: str | None = None
    max_uncertainty: float | None = None
    refine_to: float | None = None
    max_identification_time: float | None = None

    def __post_init__(self) -> None:
        if self.method is not None:
            estimator_method(self.method)

    def given(self, **fields) -> EstimatorSettings:
        """These settings with each of ``fields`` that is not ``None`` replacing its own
        (``build_controller``'s keyword arguments of the same names)."""
        chosen = {name: value for name, value in fields.items() if value is not None}
        return dataclasses.replace(self, **chosen) if chosen else self


#: The fields, which are also ``build_controller``'s keyword arguments (``method`` there
#: is ``estimator``).
ESTIMATOR_FIELDS = tuple(field.name for field in dataclasses.fields(EstimatorSettings))
