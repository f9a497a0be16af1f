"""Property-based tests (issue 6, part 4): invariants that must hold for *any* input.

Random geometries and masses keep the model invariants (B = −A·1, H·1 + h = 0, real
positive frequencies, n − 1 symmetric zero pairs); random profiles keep their derivative
bounds and final value; random payloads in the design range keep the adaptive closed loop
stable; the same seed gives bit-identical results.

Every test is reproducible: ``derandomize=True`` (a fixed example sequence), no example
database, bounded ``max_examples``. Expensive tests (the two-mass controller, worker
processes) are marked ``slow``. Tolerances are stated where they are used.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.signal
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

import flexarm
from flexarm.adapt.payload_estimator import ESTIMATOR_METHODS, PayloadEstimator
from flexarm.analysis.metrics import run_record
from flexarm.control.discrete import DiscreteFilter
from flexarm.control.profiles import ParabolicProfile, QuasiParabolicProfile
from flexarm.model.arm import Arm
from flexarm.model.geometry import beam_from_geometry, lumped_distributed_beam
from flexarm.sim.plant import STICK, Plant
from flexarm.sim.sensors import Sensors
from flexarm.units import parse_quantity


def _settings(max_examples: int):
    """Reproducible hypothesis settings: fixed example sequence, no database, no deadline."""
    return settings(derandomize=True, max_examples=max_examples, deadline=None, database=None,
                    print_blob=False,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@functools.lru_cache(maxsize=None)
def _preset(name: str) -> Arm:
    return flexarm.load_arm(name)


@functools.lru_cache(maxsize=None)
def _controller(name: str, kind: str):
    """Designed once per session for the *nominal* arm; ``simulate`` calls ``reset()``."""
    return flexarm.build_controller(_preset(name), kind)


# -- strategies ---------------------------------------------------------------------------
@st.composite
def geometries(draw, max_n: int = 6):
    """``(EI, x, m)``: n = 1…6 masses of 1 g – 1 kg (log-uniform) at strictly increasing radii
    on a 0.1–2 m beam (neighbouring gaps within a factor 5 of each other: physically plausible
    and numerically well posed), EI = 0.01–100 N·m² (log-uniform)."""
    n = draw(st.integers(1, max_n))
    length = draw(st.floats(0.1, 2.0))
    weights = np.array(draw(st.lists(st.floats(0.2, 1.0), min_size=n, max_size=n)))
    x = length * np.cumsum(weights) / weights.sum()
    masses = 10.0 ** np.array(draw(st.lists(st.floats(-3.0, 0.0), min_size=n, max_size=n)))
    ei = 10.0 ** draw(st.floats(-2.0, 2.0))
    return ei, x, masses


def _compliance(ei: float, x: np.ndarray) -> np.ndarray:
    """``c_ij = x_i²(3x_j − x_i)/(6EI)`` for ``x_i ≤ x_j`` (docs/paper-notes.md §1), symmetric."""
    lo = np.minimum.outer(x, x)
    hi = np.maximum.outer(x, x)
    return lo**2 * (3.0 * hi - lo) / (6.0 * ei)


def _arm(beam, motor=None) -> Arm:
    return Arm("random", beam, _preset("single-mass").motor if motor is None else motor)


def _tip_held_lambdas(arm: Arm) -> np.ndarray:
    """Zeros of θn/θm in λ = s², computed independently of the model's pencil: with the tip
    held at θn ≡ 0 the tip row of (1) fixes θm = −(a_n,1:n−1 Θ')/b_n and the other masses obey
    Θ'' = (a' − b' a_n,1:n−1 / b_n) Θ' — the zero dynamics, whose eigenvalues are the zeros."""
    a, b = arm.beam_matrices()
    reduced = a[:-1, :-1] - np.outer(b[:-1], a[-1, :-1]) / b[-1]
    return np.linalg.eigvals(reduced)


# -- model invariants ---------------------------------------------------------------------
@_settings(60)
@given(geometries())
def test_geometry_gives_rigid_rotation_invariants(geometry):
    """B = −A·1 and H·1 + h_{n+1} = 0 (a rigid rotation stresses nothing, docs/paper-notes.md §1),
    EI·A = −X⁻¹ c⁻¹ X from the compliance formula, and none of A, B, H, h depends on the
    masses."""
    ei, x, m = geometry
    beam = beam_from_geometry(ei, x, m)
    n = x.size
    rows = np.abs(beam.stiffness).sum(axis=1)
    # each row of [EI·A | EI·B] sums to 0, to 1e-12 of the row's absolute sum
    assert_allclose(beam.stiffness @ np.ones(n) + beam.input, 0.0, rtol=0, atol=1e-12 * rows.max())
    assert np.all(np.abs(beam.stiffness.sum(axis=1) + beam.input) <= 1e-12 * rows)
    # H·1 + h_{n+1} = 0, to 1e-12 of Σ|h_i| + |h_{n+1}|
    scale = np.abs(beam.coupling).sum() + abs(beam.coupling_motor)
    assert abs(beam.coupling.sum() + beam.coupling_motor) <= 1e-12 * scale
    # EI·A = −X⁻¹ Kc X with Kc = c⁻¹ (independent inversion; rtol 1e-8 of the largest entry)
    kc = np.linalg.inv(_compliance(ei, x))
    assert_allclose(beam.stiffness, -(kc * x[None, :]) / x[:, None], rtol=0,
                    atol=1e-8 * np.abs(beam.stiffness).max())
    # H = (x²)ᵀ EI·A (the base moment of the inertial forces), rtol 1e-12 of the scale
    assert_allclose(beam.coupling, (x**2) @ beam.stiffness, rtol=0, atol=1e-12 * scale)
    # mass independence: other masses give bit-identical matrices
    other = beam_from_geometry(ei, x, m[::-1] * 1.7)
    for name in ("stiffness", "input", "coupling"):
        assert_array_equal(getattr(other, name), getattr(beam, name))
    assert other.coupling_motor == beam.coupling_motor


@_settings(60)
@given(geometries())
def test_natural_frequencies_are_real_positive_and_match_generalised_eigh(geometry):
    """Clamped frequencies: n of them, finite, > 0, ascending, equal (rtol 1e-7) to
    √eig(Kc, M) from scipy.linalg.eigh of the generalised symmetric problem
    Kc y = ω² M y (Kc = inverse of the compliance formula) and to the compliance route
    (eigenvalues of M^½ c M^½ are 1/ω², accurate for the slow modes)."""
    ei, x, m = geometry
    arm = _arm(beam_from_geometry(ei, x, m))
    omega = arm.natural_frequencies()
    assert omega.shape == (x.size,)
    assert np.all(np.isfinite(omega)) and np.all(omega > 0)
    assert np.all(np.diff(omega) >= 0)
    a, _ = arm.beam_matrices()
    eig = np.linalg.eigvals(-a)
    assert np.all(np.abs(eig.imag) <= 1e-9 * np.abs(eig).max())  # real (no growing mode)
    c = _compliance(ei, x)
    omega2 = scipy.linalg.eigh(np.linalg.inv(c), np.diag(m), eigvals_only=True)
    assert_allclose(omega, np.sqrt(omega2), rtol=1e-7)
    s = np.sqrt(m)
    inverse = scipy.linalg.eigh(s[:, None] * c * s[None, :], eigvals_only=True)
    assert_allclose(omega, np.sort(1.0 / np.sqrt(inverse)), rtol=1e-7)


@_settings(60)
@given(geometries())
def test_tip_zeros_are_n_minus_1_pairs_symmetric_about_the_imaginary_axis(geometry):
    """The tip transfer function (6) has only even powers of s (undamped chain), so its
    zeros come in pairs z, −z: n − 1 pairs (docs/paper-notes.md §1). For a cantilever they are
    real, ±b with b > 0, so every n ≥ 2 arm is non-minimum phase. Checked on
    tip_zeros(), on the roots of the transfer function's numerator (python-control
    object), and against the independent zero dynamics (tip held fixed)."""
    ei, x, m = geometry
    n = x.size
    arm = _arm(beam_from_geometry(ei, x, m))
    zeros = arm.tip_zeros()
    assert zeros.size == 2 * (n - 1)
    for z in zeros:  # −z is a zero too, to 1e-9·|z|
        assert np.min(np.abs(zeros + z)) <= 1e-9 * abs(z)
    tf = arm.tip_transfer_function()
    num = np.asarray(tf.num[0][0], dtype=float)
    den = np.asarray(tf.den[0][0], dtype=float)
    # only even powers of s: the odd coefficients (from the constant term up) are exactly 0
    assert np.all(num[::-1][1::2] == 0) and np.all(den[::-1][1::2] == 0)
    assert_allclose(float(tf.dcgain()), 1.0, rtol=1e-9)  # rigid rotation: θn = θm at DC
    roots = np.roots(num)
    assert roots.size == 2 * (n - 1)
    for z in roots:  # symmetric pairs among the numerator's roots, to 1e-7·|z|
        assert np.min(np.abs(roots + z)) <= 1e-7 * abs(z)
        assert np.min(np.abs(zeros - z)) <= 1e-7 * abs(z)
    if n >= 2:
        lam = _tip_held_lambdas(arm)
        assert np.all(np.abs(lam.imag) <= 1e-9 * np.abs(lam))  # real λ …
        assert np.all(lam.real > 0)                              # … positive: ±b real
        b = np.sort(np.sqrt(lam.real))
        assert_allclose(arm.non_minimum_phase_zeros(), b, rtol=1e-6)
        assert_allclose(np.sort(np.real(zeros)), np.concatenate([-b[::-1], b]), rtol=1e-6)
    assert arm.is_minimum_phase() == (n == 1)


def test_two_mass_preset_has_one_symmetric_real_zero_pair():
    """(31): the two-mass arm's tip zeros are ±35.683 rad/s (non-minimum phase); the
    single-mass arm (25) has none and is minimum phase."""
    arm = _preset("two-mass")
    zeros = arm.tip_zeros()
    assert zeros.size == 2 and np.all(np.isreal(zeros))
    assert_allclose(zeros, [-35.683, 35.683], atol=1e-3)
    assert_allclose(zeros[0], -zeros[1], rtol=1e-12)
    assert_allclose(arm.non_minimum_phase_zeros(), [35.683], atol=1e-3)
    assert not arm.is_minimum_phase()
    single = _preset("single-mass")
    assert single.tip_zeros().size == 0 and single.is_minimum_phase()


@_settings(50)
@given(geometries(), st.floats(-3.0, 0.0), st.floats(-3.0, 0.0))
def test_with_tip_mass_changes_only_the_tip_mass(geometry, log_m1, log_m2):
    """with_tip_mass(m) returns a new arm that differs only in the tip mass (bit for bit),
    leaves the original untouched, keeps the tip zeros (their numerator has no m_n,
    docs/paper-notes.md §4; rtol 1e-8) and lowers every frequency when the tip gets heavier
    (Rayleigh monotonicity; rtol 1e-10)."""
    ei, x, m = geometry
    arm = _arm(beam_from_geometry(ei, x, m))
    before = arm.beam.masses.copy()
    light, heavy = sorted((10.0**log_m1, 10.0**log_m2))
    new = arm.with_tip_mass(heavy)
    assert new is not arm and new.tip_mass == heavy
    assert_array_equal(arm.beam.masses, before)  # immutable original
    assert_array_equal(new.beam.masses[:-1], before[:-1])
    for name in ("stiffness", "input", "coupling"):
        assert_array_equal(getattr(new.beam, name), getattr(arm.beam, name))
    assert new.beam.coupling_motor == arm.beam.coupling_motor
    assert (new.name, new.motor, new.maneuver, dict(new.controller_options)) == \
           (arm.name, arm.motor, arm.maneuver, dict(arm.controller_options))
    assert_allclose(np.sort(np.real(new.tip_zeros())), np.sort(np.real(arm.tip_zeros())),
                    rtol=1e-8)
    w_light = arm.with_tip_mass(light).natural_frequencies()
    w_heavy = new.natural_frequencies()
    assert np.all(w_heavy <= w_light * (1 + 1e-10))


@_settings(40)
@given(st.floats(0.1, 2.0), st.floats(-2.0, 2.0), st.floats(0.01, 2.0), st.floats(0.0, 1.0),
       st.integers(1, 6))
def test_lumped_distributed_beam_keeps_the_invariants(length, log_ei, density, tip, lumps):
    """Lumping a distributed beam: nodes at kL/n, total mass ρL(1 − 1/(2n)) + tip
    (rtol 1e-12), B = −A·1, H·1 + h = 0 (1e-12 relative), frequencies real and > 0,
    n − 1 symmetric tip-zero pairs (1e-9·|z|)."""
    ei = 10.0**log_ei
    beam, positions = lumped_distributed_beam(length, ei, density, tip, lumps)
    assert_allclose(positions, length * np.arange(1, lumps + 1) / lumps, rtol=1e-15)
    assert_allclose(beam.masses.sum(), density * length * (1 - 1 / (2 * lumps)) + tip, rtol=1e-12)
    rows = np.abs(beam.stiffness).sum(axis=1)
    assert np.all(np.abs(beam.stiffness.sum(axis=1) + beam.input) <= 1e-12 * rows)
    scale = np.abs(beam.coupling).sum() + abs(beam.coupling_motor)
    assert abs(beam.coupling.sum() + beam.coupling_motor) <= 1e-12 * scale
    arm = _arm(beam)
    omega = arm.natural_frequencies()
    assert omega.size == lumps and np.all(omega > 0)
    zeros = arm.tip_zeros()
    assert zeros.size == 2 * (lumps - 1)
    for z in zeros:
        assert np.min(np.abs(zeros + z)) <= 1e-9 * abs(z)


# -- profiles -----------------------------------------------------------------------------
distances = st.tuples(st.floats(1e-3, 3.0), st.sampled_from([1.0, -1.0])).map(lambda p: p[0] * p[1])
durations = st.floats(0.05, 5.0)
starts = st.floats(-1.0, 50.0)
initials = st.floats(-5.0, 5.0)
fractions = st.floats(0.01, 1.0)  # transition = fraction · duration/3


def _profiles(kind: str):
    if kind == "parabolic":
        return st.builds(ParabolicProfile, distance=distances, duration=durations, start=starts,
                         initial=initials)
    return st.builds(lambda d, D, f, s, i: QuasiParabolicProfile(
        distance=d, duration=D, transition=f * D / 3.0, start=s, initial=i),
        distances, durations, fractions, starts, initials)


both_profiles = st.sampled_from(["parabolic", "quasi"]).flatmap(_profiles)


def _ulps(profile) -> float:
    """A few ulps of the profile's angles: the rounding of ``initial + distance``."""
    return 4 * np.spacing(abs(profile.initial) + abs(profile.distance))


@_settings(100)
@given(both_profiles, st.floats(1e-9, 10.0))
def test_profile_is_at_rest_outside_the_move(profile, gap):
    """Before ``start`` the position is ``initial`` exactly; strictly after ``end`` it is
    ``final`` (to 4 ulps); velocity, acceleration, jerk and snap are exactly 0 at rest."""
    before = profile.start - gap * (1 + abs(profile.start))
    after = profile.end + gap * (1 + abs(profile.end))
    assert profile.evaluate(before) == profile.initial
    assert abs(profile.evaluate(after) - profile.final) <= _ulps(profile)
    orders = (1, 2) if isinstance(profile, ParabolicProfile) else (1, 2, 3, 4)
    for order in orders:
        assert profile.evaluate(before, order) == 0.0
        assert profile.evaluate(after, order) == 0.0


@_settings(100)
@given(_profiles("quasi"), st.floats(0.0, 10.0))
def test_quasi_parabolic_ends_exactly_at_final(profile, late):
    """At and after ``end`` the quasi-parabolic position is ``final`` bit for bit and every
    derivative is exactly 0 (its docstring example: ``p.evaluate(p.end) == p.final``)."""
    for t in (profile.end, profile.end + late):
        assert profile.evaluate(t) == profile.final
        for order in (1, 2, 3, 4):
            assert profile.evaluate(t, order) == 0.0


@_settings(100)
@example(ParabolicProfile(distance=0.3, duration=1.0), 1.0)
@given(_profiles("parabolic"), st.floats(0.0, 10.0))
def test_parabolic_ends_exactly_at_final(profile, late):
    """(Was a bug: the position after the move was a few ulps off ``final``.)"""
    assert profile.evaluate(profile.end + late) == profile.final
    assert profile.evaluate(np.array([profile.end + late]))[0] == profile.final


@_settings(100)
@example(ParabolicProfile(distance=1.0, duration=0.25, start=0.1))
@given(_profiles("parabolic"))
def test_parabolic_is_at_rest_at_end(profile):
    """(Was a bug: at ``t = end`` the acceleration could be −a when ``end − start``
    rounds below ``duration``.)"""
    assert profile.evaluate(profile.end, 2) == 0.0
    assert profile.evaluate(profile.end, 1) == 0.0


def _grid(profile, points: int = 4001) -> np.ndarray:
    margin = 0.1 * profile.duration
    return np.linspace(profile.start - margin, profile.end + margin, points)


@_settings(60)
@given(both_profiles)
def test_profile_derivative_bounds_and_monotone_position(profile):
    """|Pp''| ≤ |a| (acceleration_level), |Pp'| ≤ the sharp profile's peak velocity
    (a·D/2, reached at the switch, resp. a·(D − T)/2 for the quasi-parabolic one), the
    position is monotone from initial to final (rest to rest), all to 1e-12 relative; for
    the quasi-parabolic profile |Pp'''| ≤ 2|a|·max σ'/T = 4.375|a|/T (the middle blend,
    documented jerk Δa·140u³(1 − u)³/T), reached at the middle of the move (rtol 1e-9)."""
    t = _grid(profile)
    a = abs(profile.acceleration_level)
    acc = profile.evaluate(t, 2)
    vel = profile.evaluate(t, 1)
    pos = profile.evaluate(t, 0)
    assert np.max(np.abs(acc)) <= a * (1 + 1e-12)
    if isinstance(profile, ParabolicProfile):
        peak_v = a * profile.duration / 2
    else:
        peak_v = a * (profile.duration - profile.transition) / 2
    assert np.max(np.abs(vel)) <= peak_v * (1 + 1e-12)
    if isinstance(profile, ParabolicProfile):  # the peak is reached at the switch
        assert_allclose(profile.evaluate(profile.start + profile.duration / 2, 1),
                        math.copysign(peak_v, profile.distance), rtol=1e-9)
    sign = math.copysign(1.0, profile.distance)
    assert np.all(np.diff(pos) * sign >= -_ulps(profile))
    low, high = sorted((profile.initial, profile.final))
    assert np.all(pos >= low - _ulps(profile)) and np.all(pos <= high + _ulps(profile))
    assert np.all(vel * sign >= -1e-12 * peak_v)
    if isinstance(profile, QuasiParabolicProfile):
        bound = 2 * a * (140 / 64) / profile.transition
        jerk = profile.evaluate(t, 3)
        assert np.max(np.abs(jerk)) <= bound * (1 + 1e-9)
        middle = profile.start + profile.duration / 2
        assert_allclose(profile.evaluate(middle, 3), -sign * bound, rtol=1e-9)


#: The jerk of a blend is Δa·140·g(u)/T with g(u) = u³(1 − u)³ (profiles.py); the bounds of
#: its derivatives follow from max|g| = 1/64, max|g'| and max|g''| = 3/8 on [0, 1].
_G = np.polynomial.polynomial.polymul([0, 0, 0, 1], [1, -3, 3, -1])
_U = np.linspace(0.0, 1.0, 100001)
G_MAX = [float(np.max(np.abs(np.polynomial.polynomial.polyval(
    _U, np.polynomial.polynomial.polyder(_G, k))))) for k in range(3)]


def _quasi_bounds(profile):
    """Bounds of |jerk|, |snap|, |d⁵Pp/dt⁵| (middle blend: Δa = 2a), ×(1 + 1e-9)."""
    a, tr = abs(profile.acceleration_level), profile.transition
    return [2 * a * 140 * G_MAX[k] / tr ** (k + 1) * (1 + 1e-9) for k in range(3)]


@_settings(40)
@given(both_profiles)
def test_profile_derivatives_integrate_to_each_other(profile):
    """Velocity = ∫ acceleration and position = ∫ velocity, by cumulative_trapezoid on a
    4001-point grid (and acceleration = ∫ jerk for the quasi-parabolic profile).
    Tolerances are the trapezoid rule's error bounds: for the parabolic profile
    (|a| + 2|a| + |a|)·dt/2 (jumps of the acceleration; a jump Δ inside a cell costs at
    most Δ·dt/2) and (|a| + 2|a| + |a|)·dt²/8 (kinks of the velocity); for the smooth
    quasi-parabolic one range·dt²·max|f''|/12 with the analytic bounds of the jerk, snap
    and 5th derivative; plus 1e-11 of the angles for rounding. The snap itself is
    checked against its bound 2|a|·140·max|g'|/T²."""
    t = _grid(profile)
    dt = t[1] - t[0]
    span = t[-1] - t[0]
    a = abs(profile.acceleration_level)
    acc, vel, pos = (profile.evaluate(t, k) for k in (2, 1, 0))
    vel_int = profile.evaluate(t[0], 1) + scipy.integrate.cumulative_trapezoid(acc, t, initial=0)
    pos_int = profile.evaluate(t[0]) + scipy.integrate.cumulative_trapezoid(vel, t, initial=0)
    rounding = 1e-11 * (abs(profile.initial) + abs(profile.distance))
    if isinstance(profile, ParabolicProfile):
        vel_tol = 2 * a * dt * (1 + 1e-9)
        pos_tol = a * dt**2 / 2 + rounding
    else:
        jerk_max, snap_max, d5_max = _quasi_bounds(profile)
        vel_tol = span * dt**2 * snap_max / 12 + 1e-11 * a * span
        pos_tol = span * dt**2 * jerk_max / 12 + rounding
    assert_allclose(vel_int, vel, rtol=0, atol=vel_tol)
    assert_allclose(pos_int, pos, rtol=0, atol=pos_tol)
    if isinstance(profile, QuasiParabolicProfile):  # jerk → acceleration too: C⁵ profile
        jerk, snap = profile.evaluate(t, 3), profile.evaluate(t, 4)
        assert np.max(np.abs(snap)) <= snap_max
        acc_int = scipy.integrate.cumulative_trapezoid(jerk, t, initial=0)
        assert_allclose(acc_int, acc, rtol=0, atol=span * dt**2 * d5_max / 12 + 1e-11 * a)


# -- adaptive closed loop over the design range -------------------------------------------
#: The conclusions' design range: 1/3 to 3 times the nominal 54 g (experiments/paper.py
#: SINGLE_MASS_RANGE, TWO_MASS_RANGE; design_report: retuned poles kept over 5.4–540 g).
DESIGN_RANGE_KG = (0.018, 0.162)
payloads = st.floats(*DESIGN_RANGE_KG)
seeds = st.integers(0, 2**32 - 1)


def _record(name: str, payload: float, seed: int):
    controller = _controller(name, "adaptive")
    result = flexarm.simulate(_preset(name).with_tip_mass(payload), controller, seed=seed)
    return result, run_record(result, experiment="property", figure=None, controller="adaptive")


@_settings(6)  # + the two ends of the range
@example(DESIGN_RANGE_KG[0], 0)
@example(DESIGN_RANGE_KG[1], 0)
@given(payloads, seeds)
def test_single_mass_adaptive_loop_is_stable_over_the_design_range(payload, seed):
    """Nominal (54 g) adaptive controller on the arm really carrying 18–162 g, default
    sensors: the run record is stable, the tip error stays below 15 mrad (observed
    ≤ 9.2 mrad on a 300 mrad move), ends below 1 mrad (observed ≤ 0.13 mrad), and the
    estimate (19) is within 10 % (the conclusions' claim; observed ≤ 1.6 %)."""
    _, record = _record("single-mass", payload, seed)
    assert record["stable"]
    assert record["max_tip_error_rad"] <= 15e-3
    assert record["final_tip_error_rad"] <= 1e-3
    assert record["max_current_A"] <= _preset("single-mass").motor.current_limit
    assert record["payload_estimate_kg"] is not None
    assert abs(record["payload_estimate_kg"] / payload - 1) <= 0.10


@pytest.mark.slow
@_settings(2)  # + the two ends of the range
@example(DESIGN_RANGE_KG[0], 0)
@example(DESIGN_RANGE_KG[1], 0)
@given(payloads, seeds)
def test_two_mass_adaptive_loop_is_stable_over_the_design_range(payload, seed):
    """General scheme (four phases, pole-placement retuning) on the two-mass arm carrying
    18–162 g: stable, tip error from the start of the move (phase 3) below 25 mrad
    (observed ≤ 12.6 mrad on a 200 mrad move), final error below 4 mrad (the 2 %
    settle tolerance; observed ≤ 0.8 mrad), estimate (18) within 15 % (observed ≤ 3 %)."""
    _, record = _record("two-mass", payload, seed)
    assert record["stable"]
    assert record["max_tip_error_rad"] <= 25e-3
    assert record["final_tip_error_rad"] <= 4e-3
    assert record["payload_estimate_kg"] is not None
    assert abs(record["payload_estimate_kg"] / payload - 1) <= 0.15


# -- same seed → bit-identical ------------------------------------------------------------
NOISY = Sensors(motor_noise=1e-4, mass_noise=2e-4)


def _assert_identical(first, second):
    for name in ("t", "motor_angle", "motor_velocity", "mass_angles", "measured_motor_angle",
                 "measured_mass_angles", "current", "current_command", "stuck"):
        assert np.array_equal(getattr(first, name), getattr(second, name)), name
    assert first.signals.keys() == second.signals.keys()
    for name in first.signals:
        assert np.array_equal(first.signals[name], second.signals[name], equal_nan=True), name
    assert first.events == second.events
    assert first.payload_estimate == second.payload_estimate


@_settings(3)
@given(payloads, seeds)
def test_same_seed_gives_bit_identical_runs(payload, seed):
    """Two runs with the same seed (noise on both sensors) agree bit for bit in every
    signal, event and the estimate; another seed changes the measured signals."""
    def run(s):  # 0.5 s: the estimate is released at 0.25 s
        return flexarm.simulate(_preset("single-mass").with_tip_mass(payload),
                                _controller("single-mass", "adaptive"), seed=s, sensors=NOISY,
                                duration=0.5)

    first = run(seed)
    _assert_identical(first, run(seed))
    assert first.payload_estimate is not None
    other = run((seed + 1) % 2**32)
    assert not np.array_equal(other.measured_mass_angles, first.measured_mass_angles)
    assert not np.array_equal(other.measured_motor_angle, first.measured_motor_angle)


@pytest.mark.slow
@_settings(2)
@given(payloads, seeds)
def test_same_seed_gives_bit_identical_general_scheme_runs(payload, seed):
    """The same for the two-mass general controller (supervisor, estimator (18)), over the
    identification phase and the start of the return (1 s)."""
    def run(s):
        return flexarm.simulate(_preset("two-mass").with_tip_mass(payload),
                                _controller("two-mass", "adaptive"), seed=s, sensors=NOISY,
                                duration=1.0)

    first = run(seed)
    _assert_identical(first, run(seed))
    other = run((seed + 1) % 2**32)
    assert not np.array_equal(other.measured_mass_angles, first.measured_mass_angles)


@functools.lru_cache(maxsize=None)
def _clean_run(name: str, payload: float):
    """A noiseless adaptive run (exact sensors) whose true angles feed the estimator."""
    return flexarm.simulate(_preset(name).with_tip_mass(payload), _controller(name, "adaptive"),
                            seed=0, sensors=Sensors.ideal(), duration=0.6)


def _feed(estimator: PayloadEstimator, t, motor, masses) -> tuple:
    estimator.reset()
    for k in range(t.size):
        estimator.update(float(t[k]), float(motor[k]), masses[k])
    return estimator.estimate, estimator.running, estimator.released_at, estimator.rejected


@_settings(12)
@given(st.sampled_from(ESTIMATOR_METHODS), st.one_of(st.just(0.0), st.floats(1e-6, 1e-3)), seeds)
def test_payload_estimator_is_deterministic(method, noise, seed):
    """The estimator is a pure function of its inputs: the same noisy samples (seeded)
    give bit-identical estimate, running value, release time and verdict, from a fresh
    estimator and after reset(); noise from another seed changes the running estimate."""
    run = _clean_run("single-mass", 0.09)
    nominal = _preset("single-mass")

    def samples(s):
        rng = np.random.default_rng(s)
        return (run.motor_angle + noise * rng.standard_normal(run.t.size),
                run.mass_angles + noise * rng.standard_normal(run.mass_angles.shape))

    motor, masses = samples(seed)
    make = lambda: PayloadEstimator(nominal, period=0.003, start=0.1, method=method)  # noqa: E731
    first = _feed(make(), run.t, motor, masses)
    reused = make()
    _feed(reused, run.t, *samples(seed + 1))  # something else first, then reset()
    assert _feed(reused, run.t, motor, masses) == first
    assert _feed(make(), run.t, motor, masses) == first
    assert first[0] is not None or first[3] is not None  # released or rejected by 0.6 s
    if noise > 0:
        assert _feed(make(), run.t, *samples(seed + 1))[1] != first[1]


@pytest.mark.slow
@_settings(1)  # worker processes are spawned per call (~3 s): one random batch
@given(st.lists(st.tuples(st.floats(0.02, 0.16), st.sampled_from(["nominal", "adaptive"]),
                          st.integers(0, 1000)), min_size=3, max_size=3))
def test_run_batch_in_processes_equals_in_process(rows):
    """run_batch over 2 worker processes gives the same table as in this process (all
    columns but wall_time_s, NaN-aware equality), rows in scenario order."""
    from flexarm.analysis.batch import Scenario, run_batch

    scenarios = [Scenario("single-mass", m, c, seed=s) for m, c, s in rows]
    parallel = run_batch(scenarios, workers=2).drop(columns="wall_time_s")
    serial = run_batch(scenarios, workers=1).drop(columns="wall_time_s")
    assert list(parallel["scenario_index"]) == list(range(len(rows)))
    assert parallel.equals(serial)


# -- plant ----------------------------------------------------------------------------------
def _stiff_hub_motor(x, m):
    """The paper's motor with a hub inertia at least 10 Σ m x² (keeps the coupled motor
    mode, hence the integration step count, bounded for heavy, long beams)."""
    motor = _preset("single-mass").motor
    return dataclasses.replace(motor, inertia=max(motor.inertia, 10 * float(np.sum(m * x**2))))


@st.composite
def moderate_arms(draw, max_n: int = 4):
    """A geometric arm whose fastest clamped mode is 5–300 rad/s (EI rescaled)."""
    _, x, m = draw(geometries(max_n=max_n))
    unit = _arm(beam_from_geometry(1.0, x, m)).natural_frequencies()[-1]
    target = draw(st.floats(5.0, 300.0))
    ei = (target / unit) ** 2
    return ei, x, m, Arm("moderate", beam_from_geometry(ei, x, m), _stiff_hub_motor(x, m))


@_settings(15)
@given(moderate_arms(max_n=6), st.floats(-0.99, 0.99), st.floats(-3.0, 3.0))
def test_plant_at_rest_stays_exactly_at_rest(arm_data, fraction, angle):
    """Undeflected arm at rest, zero current or a constant current within the break-away
    torque (|K i| ≤ 0.99 CF): at θm = 0 the whole state stays exactly constant for 0.3 s
    (friction sticks, no event); rotated by θm = angle the motor stays exactly still and
    the beam within 1e-9·(1 + |angle|) rad (rounding of A·1 + B = 0)."""
    *_, arm = arm_data
    motor = arm.motor
    plant = Plant(arm)
    for current, start in itertools.product(
            (0.0, fraction * motor.coulomb_friction / motor.torque_constant), (0.0, angle)):
        state = plant.initial_state(start)
        x0 = state.x.copy()
        events = []
        for k in range(100):
            plant.advance(state, current, 0.003, events, 0.003 * k)
        assert state.mode == STICK and events == []
        assert state.x[0] == x0[0] and state.x[1] == 0.0
        if start == 0.0:
            assert_array_equal(state.x, x0)
        else:
            assert_allclose(state.x, x0, rtol=0, atol=1e-9 * (1 + abs(start)))


@_settings(10)
@given(moderate_arms(max_n=4), st.lists(st.floats(-0.05, 0.05), min_size=4, max_size=4),
       st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4))
def test_free_undamped_beam_energy_does_not_grow(arm_data, deflections, rates):
    """Motor held by friction, beam released from a random deflection and velocity: the
    beam's energy E = ½ y'ᵀM y' + ½ yᵀKc y (y = X(Θ − θm), Kc from the compliance formula)
    never exceeds its initial value (rtol 1e-9; the order-4 integrator only dissipates)
    and loses less than 1e-5 of it over 0.6 s (no structural damping in the model)."""
    ei, x, m, arm = arm_data
    n = x.size
    motor = dataclasses.replace(arm.motor, coulomb_friction=1e6)  # the motor never slips
    plant = Plant(arm.with_motor(motor))
    state = plant.initial_state(0.0, mass_angles=np.asarray(deflections[:n]) / x)
    state.x[2 + n:] = np.asarray(rates[:n]) / x  # initial angular rates [rad/s]
    kc = np.linalg.inv(_compliance(ei, x))

    def energy(s):
        y = x * (s[2:2 + n] - s[0])
        v = x * s[2 + n:]
        return 0.5 * v @ (m * v) + 0.5 * y @ kc @ y

    e0 = energy(state.x)
    values = []
    for k in range(200):
        plant.advance(state, 0.0, 0.003, None, 0.003 * k)
        values.append(energy(state.x))
        assert state.mode == STICK
    values = np.array(values)
    assert np.all(values <= e0 * (1 + 1e-9))
    assert values[-1] >= e0 * (1 - 1e-5)


# -- discrete filters and units ---------------------------------------------------------------
@st.composite
def stable_filters(draw):
    """(b, a): up to 4 poles of modulus ≤ 0.95 (real, or conjugate pairs), a[0] ≠ 1."""
    real = draw(st.lists(st.floats(-0.95, 0.95), max_size=2))
    pairs = draw(st.lists(st.tuples(st.floats(0.0, 0.95), st.floats(0.0, math.pi)), max_size=1))
    poles = list(real) + [r * np.exp(s * 1j * phi) for r, phi in pairs for s in (1, -1)]
    lead = draw(st.floats(0.5, 2.0)) * draw(st.sampled_from([1.0, -1.0]))
    a = lead * np.real(np.poly(poles)) if poles else np.array([lead])
    b = draw(st.lists(st.floats(-5.0, 5.0), min_size=1, max_size=a.size + 1))
    return np.array(b), np.atleast_1d(a)


@_settings(80)
@given(stable_filters(), st.lists(st.floats(-10.0, 10.0), min_size=1, max_size=60))
def test_discrete_filter_equals_lfilter(coefficients, inputs):
    """DiscreteFilter (DF2T, one sample at a time) equals scipy.signal.lfilter on random
    stable filters and inputs (rtol 1e-10, atol 1e-10 of the output scale)."""
    b, a = coefficients
    u = np.array(inputs)
    expected = scipy.signal.lfilter(b, a, u)
    filt = DiscreteFilter(b, a)
    got = np.array([filt.step(v) for v in u])
    scale = 1.0 + np.max(np.abs(expected))
    assert_allclose(got, expected, rtol=1e-10, atol=1e-10 * scale)
    assert_allclose(filt.dc_gain, np.sum(b) / np.sum(a), rtol=1e-12)


@_settings(50)
@given(stable_filters(), st.floats(-10.0, 10.0).filter(lambda v: v != 0))
def test_discrete_filter_reset_starts_in_steady_state(coefficients, value):
    """reset(value) puts the filter in the steady state of a constant input: the output is
    dc_gain·value at every sample (rtol 1e-9, atol 1e-9 of the scale)."""
    b, a = coefficients
    filt = DiscreteFilter(b, a)
    filt.reset(value)
    out = np.array([filt.step(value) for _ in range(20)])
    expected = filt.dc_gain * value
    scale = 1.0 + abs(expected) + np.abs(b).sum() * abs(value)
    assert_allclose(out, expected, rtol=1e-9, atol=1e-9 * scale)


#: (unit text, SI unit, exact factor to SI) — independent of pint's tables.
UNIT_FACTORS = [
    ("g", "kg", 1e-3), ("mg", "kg", 1e-6), ("lb", "kg", 0.45359237), ("kg", "kg", 1.0),
    ("mrad", "rad", 1e-3), ("deg", "rad", math.pi / 180), ("rad", "rad", 1.0),
    ("ms", "s", 1e-3), ("min", "s", 60.0), ("s", "s", 1.0), ("mA", "A", 1e-3),
    ("lbf*in", "N*m", 4.4482216152605 * 0.0254), ("mm", "m", 1e-3), ("in", "m", 0.0254),
    ("g/s^2", "kg/s^2", 1e-3), ("lbf*in*s^2", "kg*m^2", 4.4482216152605 * 0.0254),
]
magnitudes = st.one_of(st.just(0.0), st.floats(1e-9, 1e9), st.floats(-1e9, -1e-9))


@_settings(80)
@given(magnitudes, st.sampled_from(UNIT_FACTORS), st.sampled_from(["", " "]))
def test_parse_quantity_converts_units(value, unit, space):
    """'<repr(v)><space><unit>' parses to v·factor in SI (rtol 1e-12, the exact factors of
    the definitions); a value already in the SI unit and a bare number round-trip bit for
    bit, and so does re-parsing the result with its SI unit."""
    text, si, factor = unit
    parsed = parse_quantity(f"{value!r}{space}{text}", si, field="x")
    assert_allclose(parsed, value * factor, rtol=1e-12, atol=0)
    assert parse_quantity(f"{value!r} {si}", si, field="x") == value
    assert parse_quantity(f"{value!r}", si, field="x") == value
    assert parse_quantity(value, si, field="x") == value
    assert parse_quantity(f"{parsed!r} {si}", si, field="x") == parsed
