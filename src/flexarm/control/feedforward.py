"""Feedforward of the general scheme, sections 4.2.1 and 5.2.2, equations (11), (15)–(16),
(21)–(22).

With ``gn(s) = N(s)/d(s)``, ``d(s) = det(M s² − EI·A)`` and
``N(s) = C_n Adj(M s² − EI·A) EI·B`` (so ``gn`` is the tip transfer function of
:meth:`Arm.tip_transfer_function`, whose denominator is ``d`` made monic), the optimal
feedforward (11) is

    ĝn(s) = d(s)·Q(s) / N̄(s),   N̄(s) = N(s)·Π_j (b_j + s)/(b_j − s),

``N̄ = K̄ Π(s − a_i) Π(s + b_j)`` up to the sign ``(−1)^{n2}``: the tip numerator with its
right half-plane zeros ``b_j`` mirrored, scaled so that ``N̄(0) = N(0)``. Then
``gn ĝn = Bp Q`` exactly as in (12) (see :mod:`.optimal_filter` for ``Bp``, ``Q`` and
the sign convention). Since ``M`` is diagonal, ``d`` is affine in the tip mass,

    d(s) = d'(s) + m_n·d''(s),   d''(s) = s²·det(M₋ s² − EI·A₋)

(``M₋, A₋`` without the last row and column), and ``N`` does not contain ``m_n``. Hence
(21): ``θ̂mr = θ̂'mr + m_n θ̂''mr`` with ``θ̂'mr = d'Q/N̄·Pp`` and ``θ̂''mr = d''Q/N̄·Pp``.
For (29) in the paper's units this is exactly (32)–(33): ``d' = 852.81575 + 2.6791 s²``,
``d'' = s²(176.6032 + 0.12136 s²)``, ``N̄ = 0.6697676 (s + 35.6833)²``.

Mass references (15)–(16): ``Υ_i = N_i/N`` with ``N_i = C_i Adj(M s² − EI·A) EI·B``;
the right half-plane roots of ``N`` cancel exactly against the zeros of ``Bp``:

    Θr_i = Υ_i·Bp·Q·Pp = N_i(s)·Q(s)/N̄(s)·Pp,

stable, and (22) affine in ``m_n`` because each ``N_i`` is. ``Θr_n = θnr = Bp Q Pp``.

Exact evaluation. Each filter ``F = num/N̄`` is improper by ``K_p`` (4 for the chain
with ``n ≥ 2``: ``deg d Q = 2n + 2``, ``deg N̄ = 2n − 2``). Division gives
``F = Σ_k p_k s^k + H(s)`` with ``H = C (sI − A)⁻¹ B`` strictly proper and stable. With
``K`` the highest bounded derivative of the profile (4 for
:class:`~.profiles.QuasiParabolicProfile`),

    F·Pp = Σ_{k<K} f_k Pp^(k) + p_K Pp^(K) + C z,
    z' = A z + A^{-K} B Pp^(K),   z = 0 before the move,

where ``f_k = p_k − C A^{-(k+1)} B`` are the Taylor coefficients of ``F`` at ``s = 0``
(computed by power-series division, so the DC gains are exact); this is an identity
(differentiate ``x = −Σ_{k<K} A^{-(k+1)} B Pp^(k) + z``). The profile's derivatives are analytic, and
``Pp^(K)`` of the quasi-parabolic profile is non-zero only in the three transitions,
so ``z`` is the exact variation-of-constants integral ``∫ e^{A(t−τ)} A^{-K} B Pp^(K)(τ) dτ``
propagated by matrix exponentials between samples and evaluated with a 10-point
Gauss–Legendre rule on sub-intervals with ``ρ(A)·h ≤ 0.5`` split at the profile's
breakpoints, where the integrand (polynomial × exponential) is integrated to machine
precision (truncation below 1e-16 relative). No numerical differentiation, no ODE
solver tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg
import scipy.signal

from ..errors import DesignError, DesignTypeError, check_numbers, describe, positive_number
from ..model.arm import Arm
from .optimal_filter import optimal_filter_coefficients
from .profiles import ParabolicProfile

__all__ = ["FeedforwardFilters", "feedforward_filters", "filter_response", "Feedforward"]

_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(10)
_STEP_LIMIT = 0.5  # ρ(A)·h per quadrature sub-interval


# -- polynomial bookkeeping (highest power first, like numpy.poly* and python-control) --
def _lambda_to_s(coefficients: np.ndarray) -> np.ndarray:
    """Polynomial in ``λ = s²`` → polynomial in ``s``."""
    coefficients = np.atleast_1d(coefficients)
    out = np.zeros(2 * coefficients.size - 1)
    out[::2] = coefficients
    return out


def _trim(coefficients) -> np.ndarray:
    """Drop leading coefficients that are exactly zero (``[0.0]`` if all are)."""
    coefficients = np.atleast_1d(np.asarray(coefficients, dtype=float))
    keep = np.nonzero(coefficients)[0]
    return coefficients[keep[0]:] if keep.size else np.array([0.0])


def _trim_balanced(coefficients: np.ndarray, sigma: float, rtol: float = 1e-10) -> np.ndarray:
    """Drop leading rounding noise of a polynomial in ``λ`` whose roots are ~``sigma``.

    The test is made on ``p(σμ)`` (coefficients ``a_k σ^k``), whose coefficients are
    balanced, so that genuine small leading coefficients of stiff arms survive.
    """
    coefficients = np.atleast_1d(np.asarray(coefficients, dtype=float))
    powers = np.arange(coefficients.size - 1, -1, -1)
    with np.errstate(over="ignore", invalid="ignore"):
        balanced = np.abs(coefficients) * sigma**powers
    scale = np.max(balanced)
    if scale == 0:
        return np.array([0.0])
    keep = np.nonzero(balanced > rtol * scale)[0]
    if not np.isfinite(scale) or keep.size == 0:
        raise DesignError(
            f"feedforward: the beam polynomials of this arm (degree {coefficients.size - 1}, "
            f"fastest mode {np.sqrt(sigma):.3g} rad/s) span more decades than double precision "
            "holds; expected fewer lumped masses (the feedforward (11) is built from d(s))")
    return coefficients[keep[0]:]


def _beam_polynomials(arm: Arm) -> tuple[np.ndarray, np.ndarray]:
    """``d(λ) = det(Mλ − EI·A)`` and the rows ``N_i(λ) = C_i Adj(Mλ − EI·A) EI·B``."""
    a, b = arm.beam_matrices()
    n = arm.n
    num, den = scipy.signal.ss2tf(a, b[:, None], np.eye(n), np.zeros((n, 1)))
    det_m = float(np.prod(arm.beam.masses))
    numerators = det_m * np.atleast_2d(num)[:, 1:]  # drop the structurally zero λⁿ column
    sigma = float(np.max(np.abs(np.linalg.eigvals(a))))
    for row in numerators:                           # rounding noise in leading entries
        kept = _trim_balanced(row, sigma)
        row[: row.size - kept.size] = 0.0
    return det_m * np.asarray(den, dtype=float), numerators


def _mirrored_numerator(tip_numerator_s: np.ndarray) -> np.ndarray:
    """``N̄(s)``: roots of ``N(s)`` reflected into the left half-plane, ``N̄(0) = N(0)``."""
    roots = np.roots(tip_numerator_s) if tip_numerator_s.size > 1 else np.array([])
    scale = 1.0 + (np.max(np.abs(roots)) if roots.size else 0.0)
    if np.any(np.abs(roots.real) <= 1e-9 * scale):
        raise DesignError(
            "arm: tip transfer function zeros on the imaginary axis "
            f"{describe(np.round(roots, 6).tolist())}; expected zeros off the axis "
            "(the feedforward (11) would not be stable)"
        )
    reflected = np.where(roots.real > 0, -roots, roots)
    monic = np.real(np.poly(reflected)) if roots.size else np.array([1.0])
    gain = np.polyval(tip_numerator_s, 0.0) / np.polyval(monic, 0.0)
    return gain * monic


def _tf(num, den) -> control.TransferFunction:
    return control.tf(_trim(num), _trim(den))


@dataclass(frozen=True, eq=False)
class FeedforwardFilters:
    """The transfer functions of (11), (12), (16) split affinely in the tip mass.

    All polynomials are numpy arrays, highest power of ``s`` first.

    Attributes
    ----------
    zeros
        Right half-plane tip zeros ``b_j``.
    q
        ``(q0, q1, q2)`` of the optimal ``Q(s)`` (ascending).
    d_free, d_payload
        ``d'(s)``, ``d''(s)`` with ``d = d' + m_n d''``, ``d = det(M s² − EI·A)``.
    tip_numerator
        ``N(s) = C_n Adj(M s² − EI·A) EI·B`` (independent of ``m_n``).
    mirrored
        ``N̄(s)`` (Hurwitz): the denominator of every filter here.
    mass_free, mass_payload
        ``N_i'(s)``, ``N_i''(s)`` with ``N_i = N_i' + m_n N_i''`` for each mass ``i``.
    """

    zeros: np.ndarray
    q: tuple[float, float, float]
    d_free: np.ndarray
    d_payload: np.ndarray
    tip_numerator: np.ndarray
    mirrored: np.ndarray
    mass_free: tuple[np.ndarray, ...]
    mass_payload: tuple[np.ndarray, ...]

    @property
    def q_polynomial(self) -> np.ndarray:
        """``Q(s)`` highest power first."""
        return _trim(np.array(self.q[::-1]))

    def payload_free_filter(self) -> control.TransferFunction:
        """``d'(s) Q(s)/N̄(s)``: ``θ̂'mr = (this)·Pp`` — cf. (32)."""
        return _tf(np.polymul(self.d_free, self.q_polynomial), self.mirrored)

    def payload_filter(self) -> control.TransferFunction:
        """``d''(s) Q(s)/N̄(s)``: ``θ̂''mr = (this)·Pp`` [per kg] — cf. (33)."""
        return _tf(np.polymul(self.d_payload, self.q_polynomial), self.mirrored)

    def motor_filter(self, tip_mass: float) -> control.TransferFunction:
        """``ĝn(s)`` of (11) for an arm carrying ``tip_mass`` kg."""
        m = _mass(tip_mass)
        d = np.polyadd(self.d_free, m * self.d_payload)
        return _tf(np.polymul(d, self.q_polynomial), self.mirrored)

    def tip_filter(self) -> control.TransferFunction:
        """``gn ĝn = Bp(s) Q(s)`` of (12): ``θnr = (this)·Pp`` (9)."""
        return _tf(np.polymul(self.tip_numerator, self.q_polynomial), self.mirrored)

    def mass_filter(self, index: int, tip_mass: float) -> control.TransferFunction:
        """``Υ_i Bp Q = N_i Q/N̄`` for mass ``index`` (0-based): ``Θr_i = (this)·Pp``."""
        n = len(self.mass_free)
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
            raise DesignTypeError(f"mass index: expected an integer 0..{n - 1}, got {describe(index)}")
        if not 0 <= index < n:
            raise DesignError(f"mass index: expected an integer 0..{n - 1}, got {describe(index)}")
        m = _mass(tip_mass)
        num = np.polyadd(self.mass_free[index], m * self.mass_payload[index])
        return _tf(np.polymul(num, self.q_polynomial), self.mirrored)


def _mass(tip_mass: float) -> float:
    return positive_number("tip_mass", tip_mass, error=DesignError, unit="kg")


def _arm(arm) -> Arm:
    if not isinstance(arm, Arm):
        raise DesignTypeError(f"arm: expected a flexarm Arm, got {describe(arm)}")
    return arm


def _profile(profile):
    """A rest-to-rest profile: ``start``, ``end`` and ``evaluate(t, order)``."""
    if not (callable(getattr(profile, "evaluate", None)) and hasattr(profile, "start")
            and hasattr(profile, "end")):
        raise DesignTypeError(f"profile: expected a rest-to-rest profile (QuasiParabolicProfile "
                              f"or ParabolicProfile), got {describe(profile)}")
    return profile


def _times(times, *, what: str = "a 1-D array of finite times") -> None:
    if isinstance(times, (str, bytes)):
        raise DesignTypeError(f"times: expected {what}, got {describe(times)}")
    check_numbers("times", times, error=DesignError)


def feedforward_filters(arm: Arm) -> FeedforwardFilters:
    """Build the filters of (11), (12), (16) for ``arm``, split affinely in ``m_n``.

    ``d'`` and ``d''`` come from the exact identity
    ``det(M s² − EI·A) = det(M|_{m_n=0} s² − EI·A) + m_n s² det(M₋ s² − EI·A₋)``;
    the ``N_i`` (affine in ``m_n``, ``N_n`` independent of it) from evaluating them at
    the arm's tip mass and at twice that.

    Parameters
    ----------
    arm
        The nominal arm (its tip mass only fixes the evaluation point; the result
        describes every tip mass).

    Returns
    -------
    FeedforwardFilters

    Raises
    ------
    DesignTypeError
        If ``arm`` is not an :class:`~flexarm.model.arm.Arm`.
    """
    m0 = _arm(arm).tip_mass
    d_a, num_a = _beam_polynomials(arm)
    _, num_b = _beam_polynomials(arm.with_tip_mass(2.0 * m0))
    n = arm.n
    stiffness = arm.beam.stiffness
    if n == 1:
        minor = np.array([1.0])
    else:
        masses = arm.beam.masses[:-1]
        minor = float(np.prod(masses)) * np.real(np.poly(stiffness[:-1, :-1] / masses[:, None]))
    d_payload_l = np.concatenate([minor, [0.0]])           # λ·det(M₋λ − EI·A₋)
    d_free_l = np.polysub(d_a, m0 * d_payload_l)
    d_free_l[0] = 0.0                                        # λⁿ coefficient is det(M) ∝ m_n
    slope = (num_b - num_a) / m0
    slope[-1] = 0.0                                          # N_n does not contain m_n
    slope[:, -1] = 0.0                                       # m_n enters as m_n·λ only
    free = num_a - m0 * slope
    sigma = float(np.max(np.abs(np.linalg.eigvals(arm.beam_matrices()[0]))))
    free = [_trim_balanced(row, sigma) for row in free]      # e.g. N_i' has no λ^{n-1}
    slope = [_trim_balanced(row, sigma) for row in slope]
    tip_numerator = _trim(_lambda_to_s(num_a[-1]))
    mirrored = _mirrored_numerator(tip_numerator)
    roots = np.roots(tip_numerator) if tip_numerator.size > 1 else np.array([])
    rhp = roots[roots.real > 0]
    zeros = rhp.real if np.all(rhp.imag == 0) else rhp
    extra = (2 * n + (2 if rhp.size else 0)) - (mirrored.size - 1)
    if extra < 0:
        raise DesignError(f"arm {arm.name!r}: unexpected degrees of d(s) and N(s)")
    return FeedforwardFilters(
        zeros=np.sort(zeros),
        q=optimal_filter_coefficients(zeros),
        d_free=_trim(_lambda_to_s(d_free_l)),
        d_payload=_lambda_to_s(d_payload_l),
        tip_numerator=tip_numerator,
        mirrored=mirrored,
        mass_free=tuple(_trim(_lambda_to_s(row)) for row in free),
        mass_payload=tuple(_trim(_lambda_to_s(row)) for row in slope),
    )


# -- exact response of a rational filter to a profile -------------------------------------
def _profile_order(profile) -> int:
    """Highest derivative of ``profile`` that is a bounded function (not impulses)."""
    return int(getattr(profile, "max_order", 2))


def _profile_breakpoints(profile) -> np.ndarray:
    points = getattr(profile, "breakpoints", None)
    if points is None:
        if isinstance(profile, ParabolicProfile):
            points = [profile.start, profile.start + 0.5 * profile.duration, profile.end]
        else:
            points = [profile.start, profile.end]
    return np.asarray(points, dtype=float)


def filter_response(system, profile, times) -> np.ndarray:
    """Exact response of a stable (possibly improper) rational filter to a profile.

    Parameters
    ----------
    system
        ``F(s)``: a SISO :class:`control.TransferFunction` or a pair
        ``(numerator, denominator)`` (highest power first); the denominator must be
        Hurwitz.
    profile
        A rest-to-rest profile with ``start``, ``end`` and ``evaluate(t, order)``
        (:class:`~.profiles.QuasiParabolicProfile`, :class:`~.profiles.ParabolicProfile`).
        Its attribute ``max_order`` (default 2) is the highest bounded derivative.
    times
        Sample times [s] (1-D, any order).

    Returns
    -------
    numpy.ndarray
        ``(F·Pp)(t)`` at ``times``, the filter having been at rest before the move.

    Raises
    ------
    DesignError
        If ``F`` is unstable or improper by more than the profile's ``max_order``, or
        ``times`` are not finite; :class:`~flexarm.errors.DesignTypeError` if
        ``profile`` is not a profile or ``times`` are not numbers.
    """
    _profile(profile)
    _times(times)
    if isinstance(system, control.TransferFunction):
        if system.ninputs != 1 or system.noutputs != 1:
            raise DesignError("filter: expected a SISO transfer function")
        num, den = system.num[0][0], system.den[0][0]
    else:
        try:
            num, den = system
        except (TypeError, ValueError):
            raise DesignError(f"filter: expected (numerator, denominator), got {describe(system)}") from None
    return _responses([num], den, profile, times)[0]


def _responses(numerators, den, profile, times) -> np.ndarray:
    """Rows ``(num_k/den · Pp)(t)`` for filters sharing the denominator ``den``.

    See the module notes: polynomial part + Taylor terms + the transient ``C z``, where
    ``z`` (common to all numerators in the controllable canonical realisation of
    ``1/den``) is computed once.
    """
    den = _trim(den)
    t = np.atleast_1d(np.asarray(times, dtype=float))
    if t.ndim != 1 or not np.all(np.isfinite(t)):
        raise DesignError(f"times: expected a 1-D array of finite times, got shape {t.shape}")
    poles = np.roots(den) if den.size > 1 else np.array([])
    if np.any(poles.real >= 0):
        raise DesignError(
            f"filter: expected a stable denominator, got poles {describe(np.round(poles, 6).tolist())}"
        )
    order = _profile_order(profile)
    m = den.size - 1
    coefficients = np.zeros((len(numerators), order + 1))
    outputs = np.zeros((len(numerators), max(m, 1)))
    for row, num in enumerate(numerators):
        num = _trim(num)
        if num.size >= den.size:
            quotient, remainder = np.polydiv(num, den)
        else:
            quotient, remainder = np.array([0.0]), num
        quotient = _trim(quotient)
        if quotient.size - 1 > order:
            raise DesignError(
                f"filter: needs derivative {quotient.size - 1} of the profile, but the profile's "
                f"derivatives are bounded only up to order {order} (use QuasiParabolicProfile)"
            )
        if quotient.size - 1 == order:
            coefficients[row, order] = quotient[0]
        coefficients[row, :order] = _taylor(num, den, order)  # = p_k + h_k, k < K
        if m:
            padded = np.zeros(m)
            remainder = np.atleast_1d(remainder)[-m:]
            padded[m - remainder.size:] = remainder
            outputs[row] = padded[::-1]                     # C of the canonical form below
    out = np.zeros((len(numerators), t.size))
    if m and np.any(outputs):
        # controllable canonical form of 1/den: x_{k+1} = x_k' , state (y, y', …)
        monic = den / den[0]
        a = np.zeros((m, m))
        a[:-1, 1:] = np.eye(m - 1)
        a[-1] = -monic[1:][::-1]
        b = np.zeros(m)
        b[-1] = 1.0 / den[0]
        inv_a = np.linalg.inv(a)
        drive = np.linalg.matrix_power(inv_a, order) @ b     # A^{-K} B
        z = _transient(a, drive, profile, order, t)
        out += outputs @ z
    for k in range(order + 1):
        if np.any(coefficients[:, k]):
            out += coefficients[:, k, None] * np.asarray(profile.evaluate(t, k), dtype=float)[None, :]
    return out


def _taylor(num: np.ndarray, den: np.ndarray, count: int) -> np.ndarray:
    """First ``count`` Taylor coefficients at ``s = 0`` of ``num(s)/den(s)`` (ascending).

    They are the total weights of ``Pp, Pp', …`` in the identity of the module notes:
    the polynomial part's ``p_k`` plus ``−C A^{-(k+1)} B`` of the strictly proper part.
    """
    n_asc, d_asc = num[::-1], den[::-1]
    out = np.zeros(count)
    for k in range(count):
        acc = n_asc[k] if k < n_asc.size else 0.0
        for j in range(1, min(k, d_asc.size - 1) + 1):
            acc -= d_asc[j] * out[k - j]
        out[k] = acc / d_asc[0]
    return out


def _transient(a: np.ndarray, drive: np.ndarray, profile, order: int,
               t: np.ndarray) -> np.ndarray:
    """States ``z(t)`` (shape ``(m, len(t))``) of ``z' = A z + drive·Pp^(order)(t)``,
    ``z = 0`` before the move."""
    start = float(profile.start)
    sort = np.argsort(t)
    ts = t[sort]
    after = ts[ts > start]
    out = np.zeros((a.shape[0], t.size))
    if after.size == 0:
        return out
    breaks = _profile_breakpoints(profile)
    breaks = breaks[(breaks > start) & (breaks < after[-1])]
    grid = np.unique(np.concatenate([[start], breaks, after]))
    radius = float(np.max(np.abs(np.linalg.eigvals(a))))
    # sub-intervals with ρ(A)·h ≤ _STEP_LIMIT
    lo, hi = grid[:-1], grid[1:]
    pieces = np.maximum(1, np.ceil((hi - lo) * radius / _STEP_LIMIT)).astype(int)
    owner = np.repeat(np.arange(lo.size), pieces)
    offset = np.arange(owner.size) - np.repeat(np.cumsum(pieces) - pieces, pieces)
    width = (hi - lo)[owner] / pieces[owner]
    sub_lo = lo[owner] + offset * width
    sub_hi = np.where(offset == pieces[owner] - 1, hi[owner], sub_lo + width)
    h = sub_hi - sub_lo
    # input at the Gauss nodes; quadrature only where it is not identically zero
    nodes = sub_lo[:, None] + 0.5 * h[:, None] * (1.0 + _GAUSS_NODES[None, :])
    u = np.asarray(profile.evaluate(nodes, order), dtype=float)
    active = np.nonzero(np.any(u != 0.0, axis=1))[0]
    forcing = np.zeros((h.size, a.shape[0]))
    if active.size:
        lags = 0.5 * h[active, None] * (1.0 - _GAUSS_NODES[None, :])      # t1 − τ
        kernels = scipy.linalg.expm(lags[..., None, None] * a)            # e^{A(t1−τ)}
        weighted = (0.5 * h[active, None] * _GAUSS_WEIGHTS[None, :]) * u[active]
        forcing[active] = np.einsum("kj,kjab,b->ka", weighted, kernels, drive)
    steps = scipy.linalg.expm(h[:, None, None] * a)
    z = np.zeros(a.shape[0])
    states = np.zeros((grid.size, a.shape[0]))
    last = set((np.cumsum(pieces) - 1).tolist())            # sub-interval ending a grid step
    k_grid = 1
    for k in range(h.size):
        z = steps[k] @ z + forcing[k]
        if k in last:
            states[k_grid] = z
            k_grid += 1
    columns = np.zeros((a.shape[0], ts.size))
    columns[:, ts > start] = states[np.searchsorted(grid, after)].T
    out[:, sort] = columns
    return out


# -- the precomputed feedforward of Figs. 5 and 8 -----------------------------------------
@dataclass(frozen=True, eq=False)
class Feedforward:
    """Precomputed feedforward (21), tip reference (9) and mass references (22).

    Build it with :meth:`design`. Every array is sampled on ``times``; evaluating for a
    tip mass is one multiply–add per sample.

    Attributes
    ----------
    times
        Sample times [s], ascending.
    payload_free, payload_coefficient
        ``θ̂'mr`` [rad] and ``θ̂''mr`` [rad/kg] of (21).
    tip_reference
        ``θnr = Bp Q Pp`` [rad], (9)/(12) (independent of ``m_n``).
    mass_reference_free, mass_reference_coefficient
        ``Θ'r`` [rad] and ``Θ''r`` [rad/kg] of (22), shape ``(n, len(times))``; the last
        row is ``θnr`` and zeros.
    filters
        The :class:`FeedforwardFilters` used.
    profile
        The profile ``Pp``.
    """

    times: np.ndarray
    payload_free: np.ndarray
    payload_coefficient: np.ndarray
    tip_reference: np.ndarray
    mass_reference_free: np.ndarray
    mass_reference_coefficient: np.ndarray
    filters: FeedforwardFilters
    profile: object

    @classmethod
    def design(cls, arm: Arm, profile, times) -> "Feedforward":
        """Precompute both components of (21) and (22) and ``θnr`` on ``times``.

        Parameters
        ----------
        arm
            The arm (any tip mass: the split (21) holds for all).
        profile
            Tip profile ``Pp``; :class:`~.profiles.QuasiParabolicProfile` for a
            non-minimum-phase arm (``Pp''''`` is needed).
        times
            Sample times [s], strictly increasing.

        Raises
        ------
        DesignError
            If ``times`` are not a non-empty strictly increasing 1-D array of finite
            times, or the profile is not smooth enough for the arm's filter;
            :class:`~flexarm.errors.DesignTypeError` if ``arm`` is not an
            :class:`~flexarm.model.arm.Arm`, ``profile`` not a profile, or ``times``
            not numbers.
        """
        _arm(arm)
        _profile(profile)
        _times(times)
        t = np.asarray(times, dtype=float)
        if t.ndim != 1 or t.size == 0 or not np.all(np.isfinite(t)):
            raise DesignError(f"times: expected a non-empty 1-D array of finite times, got {describe(times)}")
        if np.any(np.diff(t) <= 0):
            raise DesignError("times: expected strictly increasing sample times")
        filters = feedforward_filters(arm)
        q = filters.q_polynomial
        n = len(filters.mass_free)
        numerators = [filters.d_free, filters.d_payload, filters.tip_numerator,
                      *filters.mass_free, *filters.mass_payload]
        rows = _responses([np.polymul(p, q) for p in numerators], filters.mirrored, profile, t)
        tip = rows[2]
        mass_free = rows[3:3 + n].copy()
        mass_free[-1] = tip                                  # Θr_n = θnr exactly
        mass_coef = rows[3 + n:].copy()
        mass_coef[-1] = 0.0
        arrays = (t.copy(), rows[0].copy(), rows[1].copy(), tip.copy(), mass_free, mass_coef)
        for array in arrays:
            array.setflags(write=False)
        return cls(*arrays, filters=filters, profile=profile)

    def _index(self, t) -> np.ndarray | int:
        if t is None:
            return slice(None)
        query = np.asarray(t, dtype=float)
        index = np.clip(np.searchsorted(self.times, query), 0, self.times.size - 1)
        left = np.clip(index - 1, 0, self.times.size - 1)
        index = np.where(np.abs(self.times[left] - query) < np.abs(self.times[index] - query), left, index)
        tol = 1e-9 * max(1.0, float(np.max(np.abs(self.times))))
        if np.any(np.abs(self.times[index] - query) > tol):
            raise DesignError(
                f"t: expected sample times of the precomputed grid "
                f"[{self.times[0]:g}, {self.times[-1]:g}] s, got {describe(np.asarray(t).tolist())}"
            )
        return index

    def motor_reference(self, t, tip_mass: float):
        """``θ̂mr = θ̂'mr + m_n θ̂''mr`` (21) at grid time(s) ``t`` (``None``: all).

        Parameters
        ----------
        t
            Sample time(s) [s] of :attr:`times`, or ``None`` for the whole grid.
        tip_mass
            ``m_n`` [kg] (estimated or nominal), payload included.
        """
        m = _mass(tip_mass)
        i = self._index(t)
        out = self.payload_free[i] + m * self.payload_coefficient[i]
        return float(out) if np.ndim(out) == 0 else out

    def mass_reference(self, t, tip_mass: float) -> np.ndarray:
        """``Θr = Θ'r + m_n Θ''r`` (22) at grid time(s) ``t``: shape ``(n,)`` or ``(n, k)``."""
        m = _mass(tip_mass)
        i = self._index(t)
        return self.mass_reference_free[:, i] + m * self.mass_reference_coefficient[:, i]

    def tip_reference_at(self, t):
        """``θnr`` (9) at grid time(s) ``t``."""
        i = self._index(t)
        out = self.tip_reference[i]
        return float(out) if np.ndim(out) == 0 else out
