"""Feedforward (11), (21), tip reference (9)/(12) and mass references (15)–(16), (22)."""

import control
import numpy as np
import pytest
import scipy.integrate
import scipy.signal

from flexarm.control.feedforward import Feedforward, feedforward_filters, filter_response
from flexarm.control.optimal_filter import OptimalFilter
from flexarm.control.profiles import ParabolicProfile, QuasiParabolicProfile
from flexarm.errors import DesignError

PAPER_LB = 0.12136              # (29) prints the 54 g masses in lb
SCALE = 0.054 / PAPER_LB        # preset EI·A, EI·B = (29) × SCALE
MASSES = (0.030, 0.054, 0.133)


@pytest.fixture(scope="module")
def profile():
    # 200 mrad in 0.4 s (section 6.2.2), from 0.1 rad, starting at 0.05 s
    return QuasiParabolicProfile(0.2, 0.4, 0.08, start=0.05, initial=0.1)


@pytest.fixture(scope="module")
def times():
    return np.arange(0.0, 1.6, 0.003)


@pytest.fixture(scope="module")
def design(two_mass, profile, times):
    return Feedforward.design(two_mass, profile, times)


def _omega():
    return np.logspace(-1, 3, 25) * 1j


def test_payload_split_reproduces_32_33(two_mass):
    """(32): (852.81575 + 2.6791 s²)·Q/(0.6697676 (s + 35.6833)²); (33): s²(176.6032 +
    0.12136 s²)·Q/(same). In SI, d and N̄ both scale by SCALE² (2×2 determinants of
    entries ×SCALE), so the payload-free filter d'Q/N̄ is *identical* to (32); d'' scales
    by SCALE only (one mass factor lb → kg), so SCALE·(d''Q/N̄) [per kg] equals (33)
    [per lb]: m_SI·θ̂''_SI = m_lb·θ̂''_lb."""
    f = feedforward_filters(two_mass)
    lead = f.mirrored[0]
    assert f.mirrored / lead == pytest.approx(np.poly([-35.6833, -35.6833]), rel=1e-5)
    assert f.d_free / lead == pytest.approx(np.array([2.6791, 0.0, 852.81575]) / 0.6697676, rel=1e-4)
    assert SCALE * f.d_payload / lead == pytest.approx(
        np.array([PAPER_LB, 0.0, 176.6032, 0.0, 0.0]) / 0.6697676, rel=1e-4, abs=1e-12)
    # scale-free ratios, comparable whatever the units (2.6791 = 0.12136·22.0754 = 2.67907
    # is printed to 5 digits)
    assert f.d_free[-1] / f.d_free[0] == pytest.approx(852.81575 / 2.6791, rel=5e-5)
    assert f.d_free[-1] / f.d_free[0] == pytest.approx(852.81575 / (PAPER_LB * 22.0754), rel=1e-6)
    assert f.d_payload[2] / f.d_payload[0] == pytest.approx(176.6032 / PAPER_LB, rel=1e-5)
    # SI value of the paper's 0.6697676 = 0.12136 × 5.51885: N̄(0)/b² scaled by SCALE²
    assert lead == pytest.approx(0.6697676 * SCALE**2, rel=1e-5)


def test_paper_32_plus_33_is_det_of_29():
    """Paper units: (852.81575 + 2.6791 s²) + 0.12136·s²(176.6032 + 0.12136 s²) is
    det(M s² − EI·A) of (29) — the printed d' and d'' are consistent to 5 digits."""
    a29 = np.array([[-176.6032, 110.377], [27.59425, -22.0754]])
    det = np.polysub(np.polymul([PAPER_LB, 0, -a29[0, 0]], [PAPER_LB, 0, -a29[1, 1]]),
                     [a29[0, 1] * a29[1, 0]])
    split = np.polyadd([2.6791, 0.0, 852.81575], PAPER_LB * np.array([PAPER_LB, 0.0, 176.6032, 0.0, 0.0]))
    assert split == pytest.approx(det, rel=5e-5)


def test_split_sums_to_det(two_mass):
    """d' + m_n d'' = det(M s² − EI·A) for any tip mass, and d/det(M), N/det(M) are the
    denominator and numerator of Arm.tip_transfer_function (the convention of gn)."""
    f = feedforward_filters(two_mass)
    k = two_mass.beam.stiffness
    for m in MASSES + (PAPER_LB * SCALE,):
        m1 = two_mass.beam.masses[0]
        det = np.polysub(np.polymul([m1, 0, -k[0, 0]], [m, 0, -k[1, 1]]), [k[0, 1] * k[1, 0]])
        assert np.polyadd(f.d_free, m * f.d_payload) == pytest.approx(det, rel=1e-12)
        gn = two_mass.with_tip_mass(m).tip_transfer_function()
        assert np.polyadd(f.d_free, m * f.d_payload) / (m1 * m) == pytest.approx(gn.den[0][0], rel=1e-12)
        assert f.tip_numerator / (m1 * m) == pytest.approx(gn.num[0][0], rel=1e-10)


@pytest.mark.parametrize("mass", MASSES)
def test_gn_times_ghat_is_optimal_filter(two_mass, mass):
    """gn·ĝn = Bp Q (12) for every tip mass; Υ_i Bp Q = g_i ĝn (mass references)."""
    f = feedforward_filters(two_mass)
    arm = two_mass.with_tip_mass(mass)
    target = OptimalFilter.from_arm(two_mass).transfer_function()
    w = _omega()
    ghat = f.motor_filter(mass)
    product = arm.tip_transfer_function()(w) * ghat(w)
    assert product == pytest.approx(target(w), rel=1e-9)
    assert f.tip_filter()(w) == pytest.approx(target(w), rel=1e-12)
    for i in range(arm.n):
        expected = arm.mass_transfer_function(i)(w) * ghat(w)
        assert f.mass_filter(i, mass)(w) == pytest.approx(expected, rel=1e-9)
        assert np.all(np.real(f.mass_filter(i, mass).poles()) < 0)


def test_response_engine_matches_ode_integration(profile, times):
    """The exact evaluation agrees with DOP853 (rtol 1e-13) on the strictly proper part
    plus the analytic polynomial part, to 1e-9 of the peak."""
    f = (np.polymul([1.0, 3.0, 5.0, 1.0, 2.0], [0.001, 0.05, 1.0]), np.poly([-35.68, -35.68]))
    num, den = f
    quotient, remainder = np.polydiv(num, den)
    a, b, c, _ = scipy.signal.tf2ss(remainder, den)
    x0 = -np.linalg.solve(a, b[:, 0]) * profile.initial
    sol = scipy.integrate.solve_ivp(lambda s, x: a @ x + b[:, 0] * profile.evaluate(s, 0),
                                    (times[0], times[-1]), x0, method="DOP853", rtol=1e-13,
                                    atol=1e-15, t_eval=times, max_step=0.002)
    expected = (c @ sol.y)[0] + sum(q * profile.evaluate(times, k) for k, q in enumerate(quotient[::-1]))
    got = filter_response(f, profile, times)
    assert np.max(np.abs(got - expected)) <= 1e-9 * np.max(np.abs(expected))


@pytest.mark.parametrize("mass", MASSES)
def test_split_21_equals_direct_feedforward(two_mass, design, profile, times, mass):
    """(21) θ̂' + m θ̂'' equals ĝn·Pp computed for the arm carrying m, to 1e-8 relative."""
    direct = filter_response(feedforward_filters(two_mass.with_tip_mass(mass)).motor_filter(mass),
                             profile, times)
    split = design.motor_reference(None, mass)
    assert np.max(np.abs(split - direct)) <= 1e-8 * np.max(np.abs(direct))
    direct_mass = np.array([
        filter_response(feedforward_filters(two_mass.with_tip_mass(mass)).mass_filter(i, mass),
                        profile, times) for i in range(two_mass.n)])
    split_mass = design.mass_reference(None, mass)
    assert np.max(np.abs(split_mass - direct_mass)) <= 1e-8 * np.max(np.abs(direct_mass))


def test_steady_state(design, profile, times):
    """θ̂'mr → target, θ̂''mr → 0 (so the steady state does not depend on m_n), θnr → target,
    Θr → target for every mass and every tip mass (section 6.2.2)."""
    late = times > profile.end + 0.9
    target = profile.final
    assert np.max(np.abs(design.payload_free[late] - target)) < 1e-12
    assert np.max(np.abs(design.payload_coefficient[late])) < 1e-10
    assert np.max(np.abs(design.tip_reference[late] - target)) < 1e-12
    for mass in MASSES:
        assert np.max(np.abs(design.mass_reference(None, mass)[:, late] - target)) < 1e-11
        assert np.max(np.abs(design.motor_reference(None, mass)[late] - target)) < 1e-11


def test_references_start_at_rest(design, profile, times):
    before = times <= profile.start
    # DC gains are 1 up to rounding of the polynomial division (≈1e-16)
    assert np.max(np.abs(design.tip_reference[before] - profile.initial)) < 1e-15
    assert np.max(np.abs(design.payload_free[before] - profile.initial)) < 1e-15
    assert np.max(np.abs(design.payload_coefficient[before])) < 1e-15
    # the motion leaves rest smoothly (Pp is C⁵ at the start)
    first = np.argmax(times > profile.start)
    assert abs(design.tip_reference[first] - profile.initial) < 1e-6 * profile.distance
    # non-minimum phase: the tip reference first moves backwards (section 6.2.3)
    assert np.min(design.tip_reference) < profile.initial - 1e-3 * profile.distance
    assert np.max(design.tip_reference) <= profile.final + 0.05 * profile.distance


def test_tip_reference_is_independent_of_mass_and_last_row(design):
    assert np.array_equal(design.mass_reference_free[-1], design.tip_reference)
    assert np.all(design.mass_reference_coefficient[-1] == 0.0)
    assert np.array_equal(design.mass_reference(None, 0.133)[-1], design.tip_reference)


def test_lookup_on_grid(design, times):
    t = times[[10, 100, 200]]
    m = 0.08
    assert np.array_equal(design.motor_reference(t, m),
                          design.payload_free[[10, 100, 200]] + m * design.payload_coefficient[[10, 100, 200]])
    assert isinstance(design.motor_reference(times[5], m), float)
    assert design.mass_reference(times[5], m).shape == (2,)
    assert design.tip_reference_at(times[7]) == design.tip_reference[7]
    with pytest.raises(DesignError, match="t: expected sample times"):
        design.motor_reference(times[5] + 1e-4, m)
    with pytest.raises(DesignError, match="tip_mass"):
        design.motor_reference(times[5], -0.01)
    with pytest.raises(ValueError):
        design.payload_free[0] = 1.0


def test_minimum_phase_arm_reduces_to_acceleration_feedforward(single_mass):
    """Single-mass arm: no zeros, Q = 1, ĝn = d/N = 1 + (m/EI·a) s², i.e.
    θ̂mr = Pp + m/2.3625·Pp'' — the law (7)/(26) with η = m Pp''."""
    p = ParabolicProfile(0.3, 1.0, start=0.1)
    t = np.linspace(0.0, 1.5, 501)
    ff = Feedforward.design(single_mass, p, t)
    for m in (0.054, 0.142):
        expected = p.evaluate(t) + m / 2.3625 * p.evaluate(t, 2)
        assert ff.motor_reference(None, m) == pytest.approx(expected, rel=1e-12, abs=1e-14)
    assert np.array_equal(ff.tip_reference, p.evaluate(t))


def test_non_minimum_phase_needs_smooth_profile(two_mass, times):
    with pytest.raises(DesignError, match="derivative 4"):
        Feedforward.design(two_mass, ParabolicProfile(0.2, 0.4), times)


def test_validation(two_mass, profile):
    with pytest.raises(DesignError, match="times"):
        Feedforward.design(two_mass, profile, [0.0, 0.2, 0.1])
    with pytest.raises(DesignError, match="stable"):
        filter_response(control.tf([1.0], [1.0, -1.0]), profile, [0.0, 0.1])
    with pytest.raises(DesignError, match="mass index"):
        feedforward_filters(two_mass).mass_filter(2, 0.054)


@pytest.fixture(scope="module")
def three_mass(two_mass):
    """A 3-mass cantilever chain (masses at l, 2l, 3l; docs/paper-notes.md §1 compliance)."""
    from flexarm.model.arm import Arm, Beam

    x = np.array([1.0, 2.0, 3.0]) * 0.1524
    compliance = np.array([[min(a, b) ** 2 * (3 * max(a, b) - min(a, b)) / 6.0 for b in x] for a in x])
    stiffness = -np.diag(1 / x) @ np.linalg.inv(compliance) @ np.diag(x) * 0.05
    beam = Beam(masses=[0.054, 0.054, 0.054], stiffness=stiffness, input=-stiffness @ np.ones(3),
                coupling=[0.0, 0.0, 0.0], coupling_motor=0.0)
    return Arm("three-mass", beam, two_mass.motor)


def test_three_mass_chain(three_mass):
    """n = 3, two non-minimum-phase zeros: the same identities hold."""
    f = feedforward_filters(three_mass)
    assert f.zeros.size == 2
    target = OptimalFilter.from_arm(three_mass).transfer_function()
    w = _omega()
    for mass in (0.03, 0.133):
        arm = three_mass.with_tip_mass(mass)
        assert arm.tip_transfer_function()(w) * f.motor_filter(mass)(w) == pytest.approx(target(w), rel=1e-9)
        for i in range(3):
            assert f.mass_filter(i, mass)(w) == pytest.approx(
                arm.mass_transfer_function(i)(w) * f.motor_filter(mass)(w), rel=1e-9)
    p = QuasiParabolicProfile(0.2, 1.0, 0.25)
    t = np.arange(0.0, 3.0, 0.004)
    ff = Feedforward.design(three_mass, p, t)
    direct = filter_response(feedforward_filters(three_mass.with_tip_mass(0.133)).motor_filter(0.133), p, t)
    assert np.max(np.abs(ff.motor_reference(None, 0.133) - direct)) <= 1e-8 * np.max(np.abs(direct))
    assert ff.tip_reference[-1] == pytest.approx(0.2, abs=1e-10)
    assert ff.mass_reference(t[-1], 0.133) == pytest.approx([0.2] * 3, abs=1e-10)
