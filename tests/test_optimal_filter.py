"""ISE-optimal filter (10)–(12) and its sign convention (checked on (32)–(33))."""

import math

import control
import numpy as np
import pytest
import scipy.integrate

from flexarm.control.optimal_filter import (
    OptimalFilter,
    allpass_factor,
    ise_cost,
    non_minimum_phase_zeros,
    optimal_filter_coefficients,
)
from flexarm.errors import DesignError, DesignTypeError

B_PAPER = 35.6833
ZERO_SETS = [[10.0, 30.0], [5.0, 20.0, 50.0], [3.0 + 4.0j, 3.0 - 4.0j], [2.0, 7.0 + 1.0j, 7.0 - 1.0j]]


def test_paper_factor_of_32_33():
    q0, q1, q2 = optimal_filter_coefficients([B_PAPER])
    assert q0 == 1.0
    # (32)–(33) print 1 + 0.05605 s + 0.00157075 s²; 2/b² = 0.00157072 (paper: 0.00157075)
    assert q1 == pytest.approx(0.05605, rel=1e-4)
    assert q2 == pytest.approx(0.00157075, rel=1e-4)


def test_one_zero_closed_form():
    for b in (0.5, 3.0, B_PAPER, 400.0):
        q = optimal_filter_coefficients([b])
        assert q == pytest.approx((1.0, 2.0 / b, 2.0 / b**2), rel=1e-15)


def test_from_two_mass_arm(two_mass):
    f = OptimalFilter.from_arm(two_mass)
    assert len(f.zeros) == 1 and f.zeros[0] == pytest.approx(B_PAPER, rel=1e-5)
    assert np.allclose(non_minimum_phase_zeros(two_mass), two_mass.non_minimum_phase_zeros())
    assert f.coefficients[1] == pytest.approx(0.05605, rel=1e-4)
    assert f.coefficients[2] == pytest.approx(0.00157075, rel=1e-4)


def test_minimum_phase_gives_identity(single_mass):
    f = OptimalFilter.from_arm(single_mass)
    assert f.zeros == () and f.coefficients == (1.0, 0.0, 0.0)
    assert float(np.real(f.transfer_function()(0.3j))) == pytest.approx(1.0)
    assert f.cost() == 0.0


@pytest.mark.parametrize("zeros", [[B_PAPER]] + ZERO_SETS)
def test_unit_dc_gain_and_allpass(zeros):
    f = OptimalFilter(tuple(zeros))
    assert float(np.real(control.dcgain(f.transfer_function()))) == pytest.approx(1.0, rel=1e-14)
    bp = allpass_factor(zeros)
    w = np.logspace(-2, 3, 30) * 1j
    assert np.allclose(np.abs(bp(w)), 1.0, rtol=1e-12)
    assert float(np.real(bp(0.0))) == pytest.approx(1.0)


@pytest.mark.parametrize("zeros", ZERO_SETS)
def test_error_has_triple_zero_at_origin(zeros):
    """1 − Bp(s)Q(s) = O(s³): the parabolic tracking error E = (1 − BpQ)·2/s³ is stable."""
    q0, q1, q2 = optimal_filter_coefficients(zeros)
    bp = allpass_factor(zeros)
    plus, minus = bp.den[0][0], bp.num[0][0]
    numerator = np.polysub(plus, np.polymul([q2, q1, q0], minus))[::-1]  # ascending
    scale = np.max(np.abs(plus))
    assert np.all(np.abs(numerator[:3]) <= 1e-12 * scale)
    assert abs(numerator[3]) > 1e-6 * scale                     # exactly triple, no more
    error = OptimalFilter(tuple(zeros)).error_transfer_function()
    assert np.all(np.real(error.poles()) < 0)
    # error behaves as s^0 (not 1/s…) at the origin: finite, bounded parabolic tracking error
    assert np.isfinite(abs(error(1e-9)))


def test_one_zero_optimal_cost_closed_form():
    for b in (2.0, B_PAPER):
        assert ise_cost([b], optimal_filter_coefficients([b])) == pytest.approx(8.0 / b**5, rel=1e-10)


@pytest.mark.parametrize("zeros", [[B_PAPER], [10.0, 30.0], [5.0, 20.0, 50.0]])
def test_cost_matches_integrated_impulse_response(zeros):
    """(10) by Lyapunov equals ∫ e² dt of the simulated error e(t) = impulse response of E."""
    f = OptimalFilter(tuple(zeros))
    slowest = min(zeros)
    t = np.linspace(0.0, 60.0 / slowest, 60001)
    _, e = control.impulse_response(f.error_transfer_function(), t)
    assert scipy.integrate.simpson(np.asarray(e) ** 2, x=t) == pytest.approx(f.cost(), rel=1e-6)


@pytest.mark.parametrize("zeros", [[B_PAPER], [10.0, 30.0], [5.0, 20.0, 50.0]])
def test_quadratic_perturbations_have_infinite_cost(zeros):
    """Within quadratic Q the three conditions 1 − BpQ = O(s³) fix Q: any other q gives a
    non-decaying error (constant, ramp or parabola) and an infinite ISE."""
    q = np.array(optimal_filter_coefficients(zeros))
    assert math.isfinite(ise_cost(zeros, q))
    for k in range(3):
        for delta in (1e-6, -1e-3):
            perturbed = q.copy()
            perturbed[k] += delta * max(abs(q[k]), 1.0)
            assert ise_cost(zeros, perturbed) == math.inf


@pytest.mark.parametrize("zeros", [[B_PAPER], [10.0, 30.0], [5.0, 20.0, 50.0]])
def test_optimal_q_minimises_cost_over_admissible_class(zeros):
    """Admissible Q (finite ISE): Q = T + s³Δ(s), Δ stable and proper. With a lag
    Δ = c/(1 + τs), Q = (T(s)(1 + τs) + c s³)/(1 + τs): q1, q2 of the numerator are
    perturbed by τ, τ·q1*. Theory: J(Q) = J* + ‖2Δ‖² = J* + 2c²/τ."""
    rng = np.random.default_rng(7)
    q0, q1, q2 = optimal_filter_coefficients(zeros)
    optimum = ise_cost(zeros, (q0, q1, q2))
    t_poly = np.array([q2, q1, q0])
    for _ in range(15):
        tau = 10 ** rng.uniform(-3, 0)
        c = rng.normal() * 10 ** rng.uniform(-5, -1)
        num = np.polyadd(np.polymul(t_poly, [tau, 1.0]), [c, 0.0, 0.0, 0.0])
        cost = ise_cost(zeros, control.tf(num, [tau, 1.0]))
        assert cost > optimum
        assert cost == pytest.approx(optimum + 2 * c**2 / tau, rel=1e-7)
    # a second-order Δ(s) = (c1 s + c0)/(s² + p1 s + p0): J − J* = 4‖Δ‖² with the
    # textbook ‖Δ‖² = (c1² p0 + c0²)/(2 p1 p0)
    for _ in range(5):
        c1, c0 = rng.normal(size=2) * 1e-3
        p1, p0 = rng.uniform(1, 20), rng.uniform(1, 100)
        num = np.polyadd(np.polymul(t_poly, [1.0, p1, p0]), [c1, c0, 0.0, 0.0, 0.0])
        norm2 = (c1**2 * p0 + c0**2) / (2 * p1 * p0)
        cost = ise_cost(zeros, control.tf(num, [1.0, p1, p0]))
        assert cost == pytest.approx(optimum + 4 * norm2, rel=1e-7)


def test_unstable_or_improper_candidates_are_rejected():
    zeros = [B_PAPER]
    q0, q1, q2 = optimal_filter_coefficients(zeros)
    t_poly = [q2, q1, q0]
    assert ise_cost(zeros, control.tf(np.polymul(t_poly, [-0.1, 1]), [-0.1, 1])) == math.inf
    assert ise_cost(zeros, [q0, q1, q2, 1e-3]) == math.inf          # E not strictly proper


@pytest.mark.parametrize("zeros, error", [([-1.0], DesignError), ([0.0], DesignError),
                                          ([1.0 + 1.0j], DesignError), (["a"], DesignTypeError)])
def test_zero_validation(zeros, error):
    with pytest.raises(error, match="filter zeros"):
        optimal_filter_coefficients(zeros)


def test_q_validation():
    with pytest.raises(DesignTypeError, match="filter Q"):
        ise_cost([1.0], "abc")
