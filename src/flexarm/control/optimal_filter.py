"""ISE-optimal tip-reference filter of section 4.2.1, equations (9)–(12).

For a non-minimum-phase tip transfer function ``gn(s)`` with right half-plane zeros
``b_j`` the feedforward ``ĝn`` cannot be ``gn⁻¹``. The tip reference (9) is
``θnr = gn ĝn Pp`` and (10) asks for the ``ĝn`` minimising the integral of the squared
error ``e = Pp − θnr`` for a parabolic input ``Pp = 2/s³``. The optimum (12) is

    gn(s)·ĝn(s) = Bp(s)·Q(s),     Bp(s) = Π_j (b_j − s)/(b_j + s),
    Q(s) = q0 + q1 s + q2 s²,

an all-pass ``Bp`` (unit DC gain) times a quadratic ``Q`` whose coefficients are the
Taylor coefficients at ``s = 0`` of ``F(s) = Bp(s)⁻¹ = Π_j (b_j + s)/(b_j − s)``,
equivalently the coefficients of ``1/s³, 1/s², 1/s`` in the partial-fraction expansion
of ``F(s)/s³``. For one zero ``b``: ``Q(s) = 1 + 2s/b + 2s²/b²`` — with ``b = 35.6833``
this is the factor ``1 + 0.05605 s + 0.00157075 s²`` of (32)–(33).

Sign and ordering conventions (checked against (32)–(33)):

* The paper writes (12) with ``Π (s − b_j)/(s + b_j)`` and expands
  ``Π (s + b_j)/(s³ Π (s − b_j))``; that differs from ``Bp`` by ``(−1)^{n2}``, and for
  one zero it would give ``gn ĝn(0) = −1``. The printed (32) has the positive gain
  ``0.6697676`` in the denominator although ``K̄ = −0.6697676`` for (31); i.e. the
  paper actually uses ``Bp`` as defined here (unit DC gain, ``θnr → target``).
* The paper says ``α0, α1, α2`` go with the denominators ``s, s², s³``; the worked
  example (32) needs the reverse: ``q0 ↔ 1/s³``, ``q1 ↔ 1/s²``, ``q2 ↔ 1/s``.

Why it is optimal, and the admissible class: with ``Bp`` all-pass,
``‖(1 − Bp Q)·2/s³‖₂ = ‖2F/s³ − 2Q/s³‖₂``. Split ``F/s³ = T(s)/s³ + R(s)`` with ``T``
the Taylor polynomial of degree 2 and ``R`` strictly proper with poles only at the
``b_j`` (anti-stable, so ``R ∈ H2⊥``). An error that is finite in the ISE sense must be
in ``H2``: ``1 − Bp Q`` needs a triple zero at ``s = 0`` (otherwise ``e(t)`` tends to
a constant, a ramp or a parabola). Write every such ``Q`` as
``Q = T + s³·Δ(s)`` with ``Δ`` stable and proper (then ``Q`` is still improper by at
most 2 and ``ĝn`` needs at most ``Pp''''``); the error is ``2R − 2Δ`` and

    J(Q) = ‖2R‖² + ‖2Δ‖²   (R ⊥ Δ),

minimal exactly for ``Δ = 0``, i.e. ``Q = T``. Within quadratic polynomials the three
conditions ``1 − Bp Q = O(s³)`` already fix ``Q = T``: every other quadratic gives an
infinite cost (10), so meaningful comparisons perturb ``q1, q2`` *together with* a
compensating stable lag, e.g. ``Q = (T(s)(1 + τs) + c s³)/(1 + τs)``. For one zero the
optimal cost is ``J* = 8/b⁵``.

:func:`ise_cost` evaluates (10) for any candidate ``Q`` (a polynomial or a stable
rational function): it forms ``E(s) = (1 − Bp Q)·2/s³``, returns ``inf`` when
``1 − Bp Q`` lacks the triple zero at 0 (or ``E`` is not strictly proper and stable),
and otherwise ``J = C P Cᵀ`` with ``A P + P Aᵀ + B Bᵀ = 0`` for a state-space
realisation of ``E`` (the squared H2 norm, i.e. ``∫ e² dt`` of its impulse response).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg
import scipy.signal

from ..errors import DesignError, DesignTypeError, check_numbers, describe
from ..model.arm import Arm

__all__ = [
    "allpass_factor",
    "non_minimum_phase_zeros",
    "optimal_filter_coefficients",
    "ise_cost",
    "OptimalFilter",
]

#: Relative size below which the low-order coefficients of ``1 − Bp Q`` count as zero
#: (measured in ``μ = s/β``, ``β`` the geometric mean of ``|b_j|``).
TRIPLE_ZERO_RTOL = 1e-9


def _zeros(zeros) -> np.ndarray:
    """Validate the right half-plane zeros ``b_j`` (real or conjugate pairs)."""
    check_numbers("filter zeros", zeros, error=DesignError, complex_ok=True)
    try:
        values = np.atleast_1d(np.asarray(zeros, dtype=complex)).ravel()
    except (TypeError, ValueError):
        raise DesignError(f"filter zeros: expected numbers, got {describe(zeros)}") from None
    if not np.all(np.isfinite(values)):
        raise DesignError(f"filter zeros: expected finite numbers, got {describe(zeros)}")
    if np.any(values.real <= 0):
        raise DesignError(
            "filter zeros: expected right half-plane zeros b_j with Re(b_j) > 0, got "
            f"{describe(np.asarray(zeros).tolist())}"
        )
    conj_ok = np.allclose(np.sort_complex(values), np.sort_complex(values.conj()),
                          rtol=1e-9, atol=0.0)
    if not conj_ok:
        raise DesignError(
            f"filter zeros: expected real zeros or complex-conjugate pairs, got {describe(zeros)}"
        )
    return values


def _real_poly(roots: np.ndarray) -> np.ndarray:
    """Monic polynomial (highest power first) with the given roots, real coefficients."""
    return np.real(np.poly(roots)) if roots.size else np.array([1.0])


def non_minimum_phase_zeros(arm: Arm) -> np.ndarray:
    """Right half-plane zeros ``b_j`` of the arm's tip transfer function ``gn(s)``.

    Unlike :meth:`Arm.non_minimum_phase_zeros` complex zeros are kept complex.

    Raises
    ------
    DesignError
        If ``gn`` has zeros on the imaginary axis (``ĝn`` would be marginally stable);
        :class:`~flexarm.errors.DesignTypeError` if ``arm`` is not an
        :class:`~flexarm.model.arm.Arm`.
    """
    if not isinstance(arm, Arm):
        raise DesignTypeError(f"arm: expected a flexarm Arm, got {describe(arm)}")
    zeros = np.asarray(arm.tip_zeros(), dtype=complex)
    scale = 1.0 + np.max(np.abs(zeros)) if zeros.size else 1.0
    on_axis = np.abs(zeros.real) <= 1e-9 * scale
    if np.any(on_axis):
        raise DesignError(
            f"arm {arm.name!r}: tip zeros on the imaginary axis "
            f"{describe(zeros[on_axis].round(6).tolist())}; expected zeros off the axis "
            "(the filter (11) would not be stable)"
        )
    rhp = zeros[zeros.real > 0]
    return rhp.real if np.all(np.abs(rhp.imag) == 0) else rhp


def optimal_filter_coefficients(zeros) -> tuple[float, float, float]:
    """Coefficients ``(q0, q1, q2)`` of the ISE-optimal ``Q(s)`` of (11)–(12).

    They are the Taylor coefficients at ``s = 0`` of
    ``F(s) = Π_j (b_j + s)/(b_j − s)`` — the ``1/s³, 1/s², 1/s`` coefficients of the
    partial-fraction expansion of ``F(s)/s³``. Each factor is
    ``(1 + x)/(1 − x) = 1 + 2x + 2x² + …`` with ``x = s/b_j``; the product is
    truncated at ``s²``.

    Parameters
    ----------
    zeros
        The right half-plane zeros ``b_j`` (``Re b_j > 0``; complex ones in conjugate
        pairs). An empty sequence (minimum-phase arm) gives ``(1, 0, 0)``.

    Returns
    -------
    tuple of float
        ``(q0, q1, q2)`` with ``q0 = 1`` (unit DC gain).

    Examples
    --------
    >>> q = optimal_filter_coefficients([35.6833])
    >>> [round(c, 8) for c in q]
    [1.0, 0.05604863, 0.00157072]
    """
    values = _zeros(zeros) if np.size(zeros) else np.array([], dtype=complex)
    series = np.array([1.0 + 0j, 0.0, 0.0])
    for b in values:
        factor = np.array([1.0, 2.0 / b, 2.0 / b**2])
        series = np.array([
            series[0] * factor[0],
            series[0] * factor[1] + series[1] * factor[0],
            series[0] * factor[2] + series[1] * factor[1] + series[2] * factor[0],
        ])
    return float(series[0].real), float(series[1].real), float(series[2].real)


def allpass_factor(zeros) -> control.TransferFunction:
    """``Bp(s) = Π_j (b_j − s)/(b_j + s)``, the all-pass part of (12) (``Bp(0) = 1``)."""
    values = _zeros(zeros) if np.size(zeros) else np.array([], dtype=complex)
    numerator = _real_poly(values) * (-1.0) ** values.size  # Π (b − s)
    denominator = _real_poly(-values)                       # Π (s + b)
    return control.tf(numerator, denominator)


def _as_rational(q) -> tuple[np.ndarray, np.ndarray]:
    """Candidate ``Q`` → (numerator, denominator), highest power first."""
    if isinstance(q, control.TransferFunction):
        if q.ninputs != 1 or q.noutputs != 1:
            raise DesignError(f"filter Q: expected a SISO transfer function, got {q.noutputs}x{q.ninputs}")
        num = np.atleast_1d(np.asarray(q.num[0][0], dtype=float))
        den = np.atleast_1d(np.asarray(q.den[0][0], dtype=float))
    else:
        if isinstance(q, (str, bytes)):
            raise DesignTypeError(f"filter Q: expected coefficients (q0, q1, q2, ...) or a "
                                  f"transfer function, got {describe(q)}")
        check_numbers("filter Q", q, error=DesignError)
        try:
            ascending = np.atleast_1d(np.asarray(q, dtype=float)).ravel()
        except (TypeError, ValueError):
            raise DesignError(
                f"filter Q: expected coefficients (q0, q1, q2, ...) or a transfer function, got {describe(q)}"
            ) from None
        if ascending.size == 0:
            raise DesignError("filter Q: expected at least one coefficient, got none")
        num, den = ascending[::-1].copy(), np.array([1.0])
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))) or not np.any(den):
        raise DesignError(f"filter Q: expected finite coefficients, got {describe(q)}")
    return num, den


def ise_cost(zeros, q) -> float:
    """Cost (10): ``∫₀^∞ e²(t) dt`` for ``Pp = 2/s³`` and ``gn ĝn = Bp(s)·Q(s)``.

    Parameters
    ----------
    zeros
        Right half-plane zeros ``b_j`` defining ``Bp``.
    q
        Candidate ``Q``: ascending coefficients ``(q0, q1, q2, …)`` of a polynomial, or
        a python-control :class:`~control.TransferFunction` (a stable rational ``Q``).

    Returns
    -------
    float
        The ISE, ``math.inf`` when the error ``E(s) = (1 − Bp Q)·2/s³`` is not in H2:
        ``1 − Bp Q`` has no triple zero at ``s = 0`` (relative tolerance
        :data:`TRIPLE_ZERO_RTOL`), ``E`` is not strictly proper, or ``Q`` is unstable.
        Note: ``Q`` is compared in floating point; a ``Q`` within ~1e-9 of the triple-zero
        conditions is treated as satisfying them exactly (its cost is then the ISE of the
        remaining strictly proper part).
    """
    values = _zeros(zeros) if np.size(zeros) else np.array([], dtype=complex)
    q_num, q_den = _as_rational(q)
    if q_den.size > 1 and np.any(np.roots(q_den).real >= 0):
        return math.inf
    plus = _real_poly(-values)                              # Π (s + b)
    minus = _real_poly(values) * (-1.0) ** values.size      # Π (b − s)
    # 1 − Bp Q = (q_den Π(s+b) − q_num Π(b−s)) / (q_den Π(s+b))
    numerator = np.polysub(np.polymul(q_den, plus), np.polymul(q_num, minus))
    denominator = np.polymul(q_den, plus)
    # compare in the balanced variable s = β·μ (β ~ the zeros' size): the coefficients of
    # s^k carry different units, those of μ^k are comparable
    beta = float(np.exp(np.mean(np.log(np.abs(values))))) if values.size else 1.0
    terms = [np.polymul(q_den, plus), np.polymul(q_num, minus)]
    scale = max(np.max(np.abs(t[::-1]) * beta ** np.arange(t.size)) for t in terms)
    ascending = numerator[::-1]
    if ascending.size < 3:
        ascending = np.concatenate([ascending, np.zeros(3 - ascending.size)])
    if np.any(np.abs(ascending[:3]) * beta ** np.arange(3) > TRIPLE_ZERO_RTOL * scale):
        return math.inf
    reduced = 2.0 * ascending[3:][::-1]                      # exact division by s³
    if not np.any(reduced):
        return 0.0                                           # Bp Q ≡ 1 (no zeros)
    reduced = np.trim_zeros(reduced, "f")
    if reduced.size >= denominator.size:
        return math.inf                                      # E not strictly proper
    a, b, c, _ = scipy.signal.tf2ss(reduced, denominator)
    if np.any(np.linalg.eigvals(a).real >= 0):
        return math.inf
    gramian = scipy.linalg.solve_continuous_lyapunov(a, -b @ b.T)
    return float((c @ gramian @ c.T)[0, 0])


@dataclass(frozen=True)
class OptimalFilter:
    """The optimal filter ``gn·ĝn = Bp(s)·Q(s)`` of (12) for given zeros ``b_j``.

    Parameters
    ----------
    zeros
        Right half-plane zeros ``b_j`` of ``gn`` (tuple; complex in conjugate pairs).

    Examples
    --------
    >>> import flexarm
    >>> f = OptimalFilter.from_arm(flexarm.load_arm("two-mass"))
    >>> [round(c, 6) for c in f.coefficients]
    [1.0, 0.056049, 0.001571]
    """

    zeros: tuple

    def __post_init__(self) -> None:
        values = _zeros(self.zeros) if np.size(self.zeros) else np.array([], dtype=complex)
        cleaned = tuple(float(v.real) if v.imag == 0 else complex(v) for v in values)
        object.__setattr__(self, "zeros", cleaned)

    @classmethod
    def from_arm(cls, arm: Arm) -> "OptimalFilter":
        """The filter for the right half-plane tip zeros of ``arm``."""
        return cls(tuple(non_minimum_phase_zeros(arm)))

    @property
    def coefficients(self) -> tuple[float, float, float]:
        """``(q0, q1, q2)``, see :func:`optimal_filter_coefficients`."""
        return optimal_filter_coefficients(list(self.zeros))

    def q(self) -> control.TransferFunction:
        """``Q(s) = q0 + q1 s + q2 s²`` (improper polynomial transfer function)."""
        q0, q1, q2 = self.coefficients
        return control.tf([q2, q1, q0], [1.0])

    def allpass(self) -> control.TransferFunction:
        """``Bp(s)``, see :func:`allpass_factor`."""
        return allpass_factor(list(self.zeros))

    def transfer_function(self) -> control.TransferFunction:
        """``gn(s)·ĝn(s) = Bp(s)·Q(s)``, equation (12): ``θnr = Bp Q Pp`` (9)."""
        q0, q1, q2 = self.coefficients
        bp = self.allpass()
        return control.tf(np.polymul(bp.num[0][0], [q2, q1, q0]), bp.den[0][0])

    def error_transfer_function(self) -> control.TransferFunction:
        """``E(s) = (1 − Bp Q)·2/s³`` reduced by the exact triple zero at 0 (stable)."""
        q0, q1, q2 = self.coefficients
        bp = self.allpass()
        plus, minus = bp.den[0][0], bp.num[0][0]
        numerator = np.polysub(plus, np.polymul([q2, q1, q0], minus))
        reduced = 2.0 * numerator[: numerator.size - 3]
        return control.tf(reduced if reduced.size else [0.0], plus)

    def cost(self) -> float:
        """The optimal value of (10) (``8/b⁵`` for one zero)."""
        return ise_cost(list(self.zeros), self.coefficients)
