"""Feedback of the general scheme, section 4.2.2, equations (13)–(14).

The state is ``x = (Θ, Θ')`` and the input the motor angle ``θm`` (the inner loop is
assumed ideal); (14) is :meth:`Arm.state_space`. The LQR gain ``Λ = (Λ1, Λ2)``
minimises (13) ``∫ xᵀR1x + R2 θm² dt`` and the loop is ``θm = −Λ x`` (with
references, ``θmr = θ̂mr + Λ1(Θr − Θ) + Λ2(Θr' − Θ')``). The closed-loop poles are the
eigenvalues of ``A − B Λ``; they are also the poles of (20).

For the two-mass arm with ``R1 = diag(1, 2, 0, 0)``, ``R2 = 1`` this reproduces (34):
``Λ = (0.4428, 0.5572, 0.0534, 0.1828)``, poles ``−3.79 ± 7.375j``,
``−6.61 ± 40.506j``.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from ..errors import DesignError, DesignTypeError, check_numbers, describe, positive_number
from ..model.arm import Arm

__all__ = ["FeedbackDesign", "lqr_design", "closed_loop_matrix", "closed_loop_poles", "TUNING_TEXT"]


def _arm(arm) -> Arm:
    if not isinstance(arm, Arm):
        raise DesignTypeError(f"arm: expected a flexarm Arm (e.g. flexarm.load_arm('two-mass')), "
                              f"got {describe(arm)}")
    return arm


def _gains(arm: Arm, gains) -> np.ndarray:
    _arm(arm)
    check_numbers("gains", gains, error=DesignError)
    try:
        values = np.asarray(gains, dtype=float).ravel()
    except (TypeError, ValueError):
        raise DesignError(f"gains: expected {2 * arm.n} numbers, got {describe(gains)}") from None
    if values.size != 2 * arm.n or not np.all(np.isfinite(values)):
        raise DesignError(
            f"gains: expected {2 * arm.n} finite numbers (Λ1 for the {arm.n} positions, then "
            f"Λ2 for the velocities), got {describe(np.asarray(gains).tolist())}"
        )
    return values


def closed_loop_matrix(arm: Arm, gains) -> np.ndarray:
    """``A − B Λ`` of (14) under ``θm = −Λ x``.

    Parameters
    ----------
    arm
        The arm (its actual tip mass).
    gains
        ``Λ = (Λ1, Λ2)``: ``n`` position gains then ``n`` velocity gains [rad/rad, s].
    """
    values = _gains(arm, gains)
    a, b = arm.state_matrices()
    return a - b[:, None] @ values[None, :]


def closed_loop_poles(arm: Arm, gains) -> np.ndarray:
    """Closed-loop poles of (14) (= poles of (20)) for ``θm = −Λ x`` on ``arm``.

    Returns
    -------
    numpy.ndarray
        Complex poles sorted by modulus, then by imaginary part.
    """
    poles = np.linalg.eigvals(closed_loop_matrix(arm, gains))
    return np.array(sorted(poles, key=lambda p: (round(abs(p), 9), p.imag)))


#: How each :attr:`FeedbackDesign.tuning` is described in reports and messages.
TUNING_TEXT = {"lqr": "LQR (13)-(14)",
               "sampled": "LQR (13)-(14) re-tuned on the sampled loop (feedback=\"sampled\")",
               "given": "the given gains (feedback=[...])"}


@dataclass(frozen=True, eq=False)
class FeedbackDesign:
    """An LQR design (13)–(14).

    Attributes
    ----------
    gains
        ``Λ = (Λ1, Λ2)``, shape ``(2n,)``.
    poles
        Closed-loop poles of ``A − BΛ`` (sorted by modulus).
    state_weight, input_weight
        ``R1`` (2n × 2n) and ``R2``.
    tip_mass
        The tip mass [kg] of the arm the design is for.
    tuning
        ``"lqr"``: the gains of (13); ``"sampled"``: those gains re-tuned on the loop that
        runs (:func:`~flexarm.control.sampled_loop.lqr_on_sampled_loop`); ``"given"``:
        gains given to :func:`~flexarm.control.design.build_controller` (e.g. the robust
        design's, :func:`~flexarm.control.robust.multi_model_gains`). The text for each:
        :data:`TUNING_TEXT`.
    """

    gains: np.ndarray
    poles: np.ndarray
    state_weight: np.ndarray
    input_weight: float
    tip_mass: float
    tuning: str = "lqr"

    @property
    def position_gains(self) -> np.ndarray:
        """``Λ1`` (first ``n`` entries)."""
        return self.gains[: self.gains.size // 2]

    @property
    def velocity_gains(self) -> np.ndarray:
        """``Λ2`` (last ``n`` entries)."""
        return self.gains[self.gains.size // 2:]


def lqr_design(arm: Arm, state_weight, input_weight: float = 1.0) -> FeedbackDesign:
    """LQR gains ``Λ`` minimising (13) for the state equation (14).

    Parameters
    ----------
    arm
        The arm (nominal tip mass).
    state_weight
        ``R1``: a symmetric positive semidefinite ``2n × 2n`` matrix, or its diagonal.
    input_weight
        ``R2 > 0``.

    Returns
    -------
    FeedbackDesign

    Raises
    ------
    DesignError
        If ``R1`` is not a finite symmetric positive semidefinite ``2n × 2n`` matrix (or
        ``2n`` diagonal entries), ``R2`` is not a finite number > 0, or the Riccati
        equation has no stabilising solution; :class:`~flexarm.errors.DesignTypeError`
        (also a ``TypeError``) when ``arm`` is not an :class:`~flexarm.model.arm.Arm` or
        a weight is not made of numbers.

    Examples
    --------
    >>> import flexarm
    >>> design = lqr_design(flexarm.load_arm("two-mass"), [1, 2, 0, 0], 1.0)
    >>> design.gains.round(4).tolist()
    [0.4428, 0.5572, 0.0534, 0.1828]
    """
    n2 = 2 * _arm(arm).n
    check_numbers("R1", state_weight, error=DesignError)
    try:
        r1 = np.asarray(state_weight, dtype=float)
    except (TypeError, ValueError):
        raise DesignError(f"R1: expected a {n2}x{n2} matrix, got {describe(state_weight)}") from None
    if r1.shape == (n2,):
        r1 = np.diag(r1)
    if r1.shape != (n2, n2) or not np.all(np.isfinite(r1)):
        raise DesignError(f"R1: expected a finite {n2}x{n2} matrix or {n2} diagonal entries, got shape {r1.shape}")
    if not np.allclose(r1, r1.T, rtol=1e-12, atol=0.0):
        raise DesignError("R1: expected a symmetric matrix")
    if np.min(np.linalg.eigvalsh(r1)) < -1e-12 * max(1.0, np.max(np.abs(r1))):
        raise DesignError(f"R1: expected a positive semidefinite matrix, got eigenvalues "
                          f"{describe(np.linalg.eigvalsh(r1).round(6).tolist())}")
    r2 = positive_number("R2", input_weight, error=DesignError)
    sys = arm.state_space()
    try:
        k, _, _ = control.lqr(sys.A, sys.B, r1, np.array([[r2]]))
    except Exception as exc:  # python-control raises several types for unsolvable Riccati
        raise DesignError(f"R1, R2: the LQR problem (13) has no stabilising solution ({exc})") from None
    gains = np.asarray(k, dtype=float).ravel()
    gains.setflags(write=False)
    poles = closed_loop_poles(arm, gains)
    poles.setflags(write=False)
    r1.setflags(write=False)
    return FeedbackDesign(gains=gains, poles=poles, state_weight=r1, input_weight=r2,
                          tip_mass=arm.tip_mass)
