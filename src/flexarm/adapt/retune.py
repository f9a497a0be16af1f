"""Retuning the feedback gains to an estimated tip mass, sections 5.2.2 and 6.2.3.

Two methods, selected by :func:`retune`:

``"law"`` — the simple adaptive law (35)–(36) of section 6.2.3,

    λ'_i = ρ(1 + λ_i) − 1   (the n position gains),
    λ'_j = ρ λ_j            (the n velocity gains),   ρ = m̂_n / m_n,

with ``m_n`` the nominal tip mass the gains were designed for.

``"poles"`` — the pole placement of 5.2.2: new gains such that ``A − BΛ'`` of (14)
for the arm carrying ``m̂_n`` has exactly the nominal closed-loop poles (those of (20)).
For the single-input (14) the characteristic polynomial ``det(sI − A + BΛ')`` is affine
in ``Λ'`` — "a system of linear equations" — solved here by :func:`control.place`.

Is (35)–(36) consistent with keeping the poles? With ``θm = −Λx`` the closed loop is

    M Θ'' = (EI·A − EI·B Λ1) Θ − EI·B Λ2 Θ',

so changing ``m_n`` scales the tip row (only) by ``1/m_n``. For ``n = 1`` (``EI·B = −EI·A
= k``) the loop is ``m θ'' = −k(1 + λ1) θ − k λ2 θ'``, and (35)–(36) scale both
coefficients by ρ: the poles are kept *exactly* — this is where ``1 + λ`` comes from.
For ``n ≥ 2`` no gain change can scale the tip row alone (``EI·B Λ'`` changes every row),
and (35) would keep the tip row's position coefficients only if
``EI·A_nj = −EI·B_n`` for every ``j`` (true only for one mass). So for the two-mass arm
(35)–(36) is a heuristic. Measured on the preset two-mass arm with the LQR gains (34)
(nominal poles ``−3.790 ± 7.375j``, ``−6.610 ± 40.506j``), relative pole distance
``|p − p_nom|/|p_nom|``:

=========  ===========================  ==========================  ==================
tip mass   (35)–(36), dominant pair      (35)–(36), secondary pair   nominal gains kept
=========  ===========================  ==========================  ==================
30 g       −4.158 ± 4.990j (29 %)        +0.228 ± 40.582j (17 %):    dominant 36 %,
                                         **unstable**                stable (−0.463)
133 g      −1.982 ± 7.374j (21.8 %)      −29.714 ± 41.152j (56 %)    dominant 39 %
160 g      −1.657 ± 7.038j (26 %)        −37.316 ± 39.448j (75 %)    dominant 45 %
=========  ===========================  ==========================  ==================

At 133 g the law keeps the dominant imaginary part (7.374 vs 7.375) but halves the
real part (damping 0.46 → 0.26); it does not hold all poles within 20 % as the paper
reports for its (unspecified) independent tuning, and below the nominal mass it can
destabilise the secondary pair (unstable for tip masses below ≈ 30.9 g). Over 30–160 g
the law always brings the dominant pair closer to the design than keeping the nominal
gains, but always moves the secondary pair further (e.g. 75 % vs 13.5 % at 160 g).
Pole placement reproduces the nominal poles to ~1e-13 (at 133 g:
``Λ' = (0.7034, 3.2225, 0.0559, 0.5258)``).
"""

from __future__ import annotations


import control
import numpy as np
import scipy.optimize

from ..control.feedback import closed_loop_poles
from ..errors import DesignError, describe, positive_number
from ..model.arm import Arm

__all__ = ["RETUNE_METHODS", "adaptive_law", "place_gains", "retune", "retuned_poles",
           "pole_deviation"]

RETUNE_METHODS = ("law", "poles")


def _gain_vector(gains, n: int | None = None) -> np.ndarray:
    try:
        values = np.asarray(gains, dtype=float).ravel()
    except (TypeError, ValueError):
        raise DesignError(f"gains: expected 2n numbers, got {describe(gains)}") from None
    expected = 2 * n if n is not None else None
    if values.size == 0 or values.size % 2 or (expected is not None and values.size != expected) \
            or not np.all(np.isfinite(values)):
        what = f"{expected}" if expected is not None else "an even number of"
        raise DesignError(
            f"gains: expected {what} finite numbers (n position gains then n velocity gains), "
            f"got {describe(np.asarray(gains).tolist())}"
        )
    return values


def _ratio(value, name: str) -> float:
    return positive_number(name, value, error=DesignError)


def adaptive_law(gains, rho: float) -> np.ndarray:
    """Adaptive law (35)–(36): ``λ'_i = ρ(1 + λ_i) − 1``, ``λ'_j = ρ λ_j``.

    Parameters
    ----------
    gains
        Nominal ``Λ = (Λ1, Λ2)``: ``n`` position gains then ``n`` velocity gains.
    rho
        ``ρ = m̂_n / m_n`` (estimated over nominal tip mass), > 0.

    Returns
    -------
    numpy.ndarray
        The retuned gains ``Λ'`` (``Λ' = Λ`` for ``ρ = 1``).
    """
    values = _gain_vector(gains)
    r = _ratio(rho, "rho")
    n = values.size // 2
    out = np.empty_like(values)
    out[:n] = r * (1.0 + values[:n]) - 1.0
    out[n:] = r * values[n:]
    return out


def place_gains(arm: Arm, poles) -> np.ndarray:
    """Gains ``Λ`` with ``eig(A − BΛ) = poles`` for the state equation (14) of ``arm``.

    For the single input of (14) the closed-loop characteristic polynomial is affine in
    ``Λ`` — "a system of linear equations" (5.2.2) — whose solution in closed form is
    Ackermann's formula ``Λ = e_2nᵀ C⁻¹ p(A)`` (``C`` the controllability matrix, ``p``
    the target polynomial): tens of µs. Its result is checked (the placed polynomial
    within 1e-6, coefficient by coefficient); where the controllability matrix is too
    ill-conditioned for that (many lumps) :func:`control.place` (Kautsky–Nichols /
    Tits–Yang) is used instead.

    Parameters
    ----------
    arm
        The arm carrying the (estimated) tip mass.
    poles
        ``2n`` desired closed-loop poles (complex ones in conjugate pairs).
    """
    try:
        target = np.asarray(poles, dtype=complex).ravel()
    except (TypeError, ValueError):
        raise DesignError(f"poles: expected {2 * arm.n} numbers, got {describe(poles)}") from None
    if target.size != 2 * arm.n or not np.all(np.isfinite(target)):
        raise DesignError(f"poles: expected {2 * arm.n} finite poles, got {describe(np.asarray(poles).tolist())}")
    return _place(*arm.state_matrices(), target)


def _place(a: np.ndarray, b: np.ndarray, target: np.ndarray) -> np.ndarray:
    """:func:`place_gains` on the matrices of (14)."""
    wanted = np.real(np.poly(target))
    gains = _ackermann(a, b, wanted)
    if gains is not None:
        placed = np.real(np.poly(a - b[:, None] * gains[None, :]))
        if np.all(np.abs(placed - wanted) <= 1e-6 * np.abs(wanted) + 1e-12):
            return gains
    try:
        gains = control.place(a, b[:, None], target)
    except Exception as exc:  # scipy/python-control raise ValueError and others
        raise DesignError(f"poles: cannot place {describe(target.round(6).tolist())} ({exc})") from None
    return np.asarray(gains, dtype=float).ravel()


def _ackermann(a: np.ndarray, b: np.ndarray, polynomial: np.ndarray) -> np.ndarray | None:
    """``e_lastᵀ C⁻¹ p(A)`` for the monic ``polynomial`` (descending powers), or None if
    the controllability matrix is singular."""
    size = b.size
    controllability = np.empty((size, size))
    column = b
    for k in range(size):
        controllability[:, k] = column
        column = a @ column
    value = np.zeros((size, size))
    for coefficient in polynomial:  # p(A) by Horner
        value = value @ a + coefficient * np.eye(size)
    last = np.zeros(size)
    last[-1] = 1.0
    try:
        row = np.linalg.solve(controllability.T, last)
    except np.linalg.LinAlgError:
        return None
    gains = row @ value
    return gains if np.all(np.isfinite(gains)) else None


def retune(arm_nominal: Arm, gains, estimated_tip_mass: float, method: str = "law", *,
           target_poles=None) -> np.ndarray:
    """Feedback gains for the estimated tip mass (section 5.2.2 / 6.2.3).

    Parameters
    ----------
    arm_nominal
        The arm the gains were designed for (its tip mass is the nominal ``m_n``).
    gains
        Nominal ``Λ = (Λ1, Λ2)`` (``2n`` entries).
    estimated_tip_mass
        ``m̂_n`` [kg], payload included.
    method
        ``"law"``: (35)–(36) with ``ρ = m̂_n/m_n``. ``"poles"``: place the closed-loop
        poles of (14) for ``arm_nominal.with_tip_mass(m̂_n)`` at those of the nominal
        design.
    target_poles
        ``"poles"``: the poles to place, if already known (default: those of the
        nominal design, :func:`~flexarm.control.feedback.closed_loop_poles`).

    Returns
    -------
    numpy.ndarray
        The retuned gains ``Λ'``.
    """
    if method not in RETUNE_METHODS:
        raise DesignError(f"retune method: expected one of {', '.join(RETUNE_METHODS)}, got {describe(method)}")
    values = _gain_vector(gains, arm_nominal.n)
    mass = _ratio(estimated_tip_mass, "estimated_tip_mass")
    if method == "law":
        return adaptive_law(values, mass / arm_nominal.tip_mass)
    target = closed_loop_poles(arm_nominal, values) if target_poles is None else target_poles
    return _place(*arm_nominal.state_matrices(tip_mass=mass), np.asarray(target, dtype=complex))


def pole_deviation(poles, reference) -> np.ndarray:
    """Relative distances ``|p − p_ref|/|p_ref|`` after pairing the poles optimally.

    Returns the deviations in the order of ``reference``.
    """
    p = np.asarray(poles, dtype=complex).ravel()
    ref = np.asarray(reference, dtype=complex).ravel()
    if p.size != ref.size:
        raise DesignError(f"poles: expected {ref.size} poles, got {p.size}")
    cost = np.abs(ref[:, None] - p[None, :])
    rows, cols = scipy.optimize.linear_sum_assignment(cost)
    out = np.empty(ref.size)
    out[rows] = cost[rows, cols] / np.abs(ref[rows])
    return out


def retuned_poles(arm_nominal: Arm, gains, estimated_tip_mass: float) -> dict[str, np.ndarray]:
    """Closed-loop poles of (14) on the arm carrying ``m̂_n`` for each retuning choice.

    Returns
    -------
    dict
        ``"design"``: the nominal design's poles (nominal arm, nominal gains);
        ``"unadapted"``: nominal gains on the new arm; ``"law"`` and ``"poles"``: the
        gains of :func:`retune` with that method on the new arm.
    """
    values = _gain_vector(gains, arm_nominal.n)
    mass = _ratio(estimated_tip_mass, "estimated_tip_mass")
    actual = arm_nominal.with_tip_mass(mass)
    out = {"design": closed_loop_poles(arm_nominal, values),
           "unadapted": closed_loop_poles(actual, values)}
    for method in RETUNE_METHODS:
        out[method] = closed_loop_poles(actual, retune(arm_nominal, values, mass, method))
    return out
