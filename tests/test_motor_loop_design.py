"""Design of the inner motor loop (6.1.1): simulator, step measures and the optimiser."""

import dataclasses
import itertools
import math
import re

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from flexarm.control.motor_loop import PAPER_MOTOR_LOOP, MotorLoopDesign
from flexarm.control.motor_loop_design import (DEFAULT_AMPLITUDES, DEFAULT_BOUNDS,
                                               MotorLoopResult, design_motor_loop, loop_poles,
                                               motor_step_response, overshoot, settling_time,
                                               step_metrics)
from flexarm.errors import DesignError
from flexarm.model.presets import paper_motor

T = 0.003
# a design near the optimum (docs/motor-loop.md), to test the simulator on a second loop
NEAR_OPTIMUM = MotorLoopDesign(a0=21.21, a1=-5.48, b0=6.887, b1=1 - 6.887)
FAST_BUDGET = dict(maxiter=10, popsize=6, refine_maxiter=100, seed=0)


@pytest.fixture(scope="module")
def motor():
    return paper_motor()


@pytest.fixture(scope="module")
def fast_result(motor):
    return design_motor_loop(motor, **FAST_BUDGET)


def _bang_bang_bound(motor, amplitude, band=0.01, max_overshoot=1e-4):
    """Earliest possible entry into the band: full current, then full braking (V = 0).

    Without viscous friction the motor is a double integrator with acceleration
    ``α = K i_max / J``; stopping exactly at ``(1 + max_overshoot)·A`` takes
    ``2 sqrt(S/α)``, and the band is entered ``sqrt(2 (S − (1 − band) A)/α)`` before
    the stop. Add the one-sample delay. Viscous friction only slows the motor down.
    """
    alpha = motor.torque_constant * motor.current_limit / motor.inertia
    stop = (1 + max_overshoot) * amplitude
    return 2 * math.sqrt(stop / alpha) - math.sqrt(2 * (stop - (1 - band) * amplitude) / alpha) + T


# ------------------------------------------------------------------ simulator


@pytest.mark.parametrize("design", [PAPER_MOTOR_LOOP, NEAR_OPTIMUM])
def test_unsaturated_step_matches_python_control_closed_loop(design, motor, single_mass):
    amplitude = 0.01  # a0 * 0.01 < 3 A: the amplifier never saturates
    t, theta, current = motor_step_response(design, motor, amplitude, 0.3)
    assert np.max(np.abs(current)) < motor.current_limit
    _, reference = control.step_response(design.closed_loop(single_mass), T=t)
    assert_allclose(theta, amplitude * np.asarray(reference).ravel(), rtol=0, atol=1e-10)
    assert theta[0] == 0 and theta[1] == 0  # one-sample computational delay + ZOH
    assert current[0] == 0.0
    assert_allclose(current[1], design.a0 * amplitude, rtol=1e-12)


def test_time_grid_and_negative_steps_are_mirror_images(motor):
    t, theta, current = motor_step_response(PAPER_MOTOR_LOOP, motor, 0.3, 0.6)
    assert t.size == 201 and t[-1] == pytest.approx(0.6) and np.all(np.diff(t) == pytest.approx(T))
    _, theta_neg, current_neg = motor_step_response(PAPER_MOTOR_LOOP, motor, -0.3, 0.6)
    assert_allclose(theta_neg, -theta, atol=1e-15)
    assert_allclose(current_neg, -current, atol=1e-15)


@pytest.mark.parametrize("limit", [None, 1.0])
def test_saturated_step_respects_the_current_limit(motor, limit):
    expected = motor.current_limit if limit is None else limit
    t, theta, current = motor_step_response(PAPER_MOTOR_LOOP, motor, 0.5, 0.6, current_limit=limit)
    assert np.max(np.abs(current)) <= expected
    assert current[0] == 0.0
    assert current[1] == expected  # 17.442 A/rad * 0.5 rad is far beyond the limit
    assert np.count_nonzero(np.abs(current) == expected) >= 3
    assert abs(theta[-1] - 0.5) < 1e-4  # B(1) = 1: it settles on the reference


def test_saturated_step_is_exact_between_samples(motor):
    """Integrate (5) with the recorded current by a fine independent ZOH: same samples."""
    _, theta, current = motor_step_response(NEAR_OPTIMUM, motor, 0.4, 0.15)
    a = motor.viscous_friction / motor.inertia
    b = motor.torque_constant / motor.inertia
    x = np.zeros(2)
    h = T / 200
    for k in range(theta.size - 1):
        for _ in range(200):  # RK4 of θ'' = −a θ' + b i at constant i
            def f(state, i=current[k]):
                return np.array([state[1], -a * state[1] + b * i])
            k1 = f(x); k2 = f(x + h / 2 * k1); k3 = f(x + h / 2 * k2); k4 = f(x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        assert x[0] == pytest.approx(theta[k + 1], abs=1e-10)


# ------------------------------------------------------------------ step measures


def test_settling_time_of_a_first_order_exponential():
    tau = 0.02
    t = np.linspace(0.0, 0.5, 50001)
    y = 1.0 - np.exp(-t / tau)
    exact = tau * math.log(100.0)
    sampled = settling_time(t, y, 1.0)
    assert exact <= sampled <= exact + (t[1] - t[0]) + 1e-15
    assert settling_time(t, y, 1.0, interpolate=True) == pytest.approx(exact, abs=1e-8)
    assert settling_time(t, 2.0 * y, 2.0, band=0.05) >= tau * math.log(20.0)
    assert settling_time(t, -3.0 * y, -3.0, band=0.05, interpolate=True) == pytest.approx(
        tau * math.log(20.0), abs=1e-8)


def test_settling_time_edge_cases():
    t = np.arange(5) * 0.1
    assert settling_time(t, [1.0, 1.001, 0.999, 1.0, 1.0], 1.0) == 0.0
    assert settling_time(t, [0.0, 0.5, 1.0, 1.0, 0.9], 1.0) == math.inf
    assert settling_time(t, [0.0, 0.5, 1.0, 1.0, 1.0], 1.0) == pytest.approx(0.2)
    assert settling_time(t, [0.0, 2.0, 1.0, 1.0, 1.0], 1.0) == pytest.approx(0.2)
    assert settling_time(t, [0.0, np.nan, 1.0, 1.0, 1.0], 1.0) == pytest.approx(0.2)


def test_overshoot_of_an_underdamped_second_order_step():
    zeta, wn = 0.3, 50.0
    t = np.linspace(0.0, 1.0, 100001)
    wd = wn * math.sqrt(1 - zeta**2)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
    expected = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert overshoot(y, 1.0) == pytest.approx(expected, rel=1e-6)
    assert overshoot(-0.2 * y, -0.2) == pytest.approx(expected, rel=1e-6)
    assert overshoot(1.0 - np.exp(-t), 1.0) == 0.0
    assert overshoot([0.0, -0.5, 0.3], 1.0) == 0.0  # undershoot is not overshoot


# ------------------------------------------------------------------ paper's design


def test_paper_design_overshoots_and_settles_in_69_ms(motor):
    t, theta, _ = motor_step_response(PAPER_MOTOR_LOOP, motor, 0.01, 0.6)
    assert overshoot(theta, 0.01) == pytest.approx(0.0670, abs=5e-4)   # measured 6.698 %
    assert settling_time(t, theta, 0.01) == pytest.approx(0.069, abs=1e-9)  # 23 samples
    settling, overshoots = step_metrics(PAPER_MOTOR_LOOP, motor, DEFAULT_AMPLITUDES)
    assert max(settling) == pytest.approx(0.072, abs=1e-9)  # at 0.4 rad, under saturation
    assert min(overshoots) > 0.04  # it overshoots at every design amplitude


def test_loop_poles_match_closed_loop_and_characteristic_polynomial(motor, single_mass):
    from flexarm.control.motor_loop_response import _char_poly_roots, _zoh

    for design in (PAPER_MOTOR_LOOP, NEAR_OPTIMUM):
        poles = loop_poles(design, motor)
        expected = np.asarray(design.closed_loop(single_mass).poles())
        assert poles.size == 5 == expected.size
        assert_allclose(np.sort_complex(poles), np.sort_complex(expected), atol=1e-8)
        roots = _char_poly_roots(_zoh(motor, T), design.a0, design.a1, design.b0, design.b1)
        assert_allclose(np.sort_complex(roots), np.sort_complex(poles), atol=1e-8)
        assert np.all(np.diff(np.abs(poles)) <= 1e-12)  # sorted by decreasing modulus
    # no cancellation hides the motor's integrator when the loop is open
    open_loop = MotorLoopDesign(a0=0.0, a1=0.0, b0=1.0, b1=0.0)
    assert np.max(np.abs(loop_poles(open_loop, motor))) == pytest.approx(1.0)
    assert np.max(np.abs(loop_poles(PAPER_MOTOR_LOOP, motor))) == pytest.approx(0.80711, abs=1e-5)


# ------------------------------------------------------------------ optimiser (reduced budget)


def _coarse_grid_best(motor, box=DEFAULT_BOUNDS, points=(9, 9, 9), max_overshoot=1e-4):
    """Best worst-settling time of the feasible designs of a grid over ``box``."""
    best = (math.inf, None)
    axes = [np.linspace(lo, hi, n) for (lo, hi), n in zip(box, points)]
    for a0, a1, b0 in itertools.product(*axes):
        design = MotorLoopDesign(a0=a0, a1=a1, b0=b0, b1=1 - b0)
        if np.max(np.abs(loop_poles(design, motor))) > 0.95:
            continue
        settling, overshoots = step_metrics(design, motor, DEFAULT_AMPLITUDES)
        if max(overshoots) <= max_overshoot and max(settling) < best[0]:
            best = (max(settling), design)
    return best


def test_reduced_budget_design_meets_the_constraints(fast_result, motor):
    r = fast_result
    assert isinstance(r, MotorLoopResult)
    d = r.design
    assert d.b0 + d.b1 == pytest.approx(1.0, abs=1e-12) and d.period == T
    assert r.amplitudes == DEFAULT_AMPLITUDES
    assert max(r.overshoots) <= r.max_overshoot == 1e-4
    assert r.pole_radius <= 0.95 and np.all(np.abs(r.poles) < 1)
    assert all(math.isfinite(s) for s in r.settling_times)
    # re-measure independently of the result's bookkeeping
    for amplitude, s, o in zip(r.amplitudes, r.settling_times, r.overshoots):
        t, theta, current = motor_step_response(d, motor, amplitude, 0.6)
        assert settling_time(t, theta, amplitude) == s and overshoot(theta, amplitude) == o
        assert np.max(np.abs(current)) <= motor.current_limit
    # the paper's metrics come along, measured the same way
    assert r.paper_design == PAPER_MOTOR_LOOP
    assert r.paper_worst_settling_time == pytest.approx(0.072, abs=1e-9)
    assert r.paper_overshoots[0] == pytest.approx(0.067, abs=5e-4)
    assert np.max(np.abs(r.paper_poles)) == pytest.approx(0.80711, abs=1e-5)
    assert r.worst_settling_time < r.paper_worst_settling_time
    assert r.evaluations > 0 and math.isfinite(r.objective)


def test_no_design_beats_bang_bang(fast_result, motor):
    bound = _bang_bang_bound(motor, 0.5)
    assert bound == pytest.approx(0.04116, abs=5e-5)
    index = fast_result.amplitudes.index(0.5)
    assert fast_result.settling_times[index] >= bound


def test_reduced_budget_design_beats_a_coarse_grid(fast_result, motor):
    grid_best, grid_design = _coarse_grid_best(motor)
    assert grid_design is not None
    assert fast_result.worst_settling_time <= grid_best


def test_design_is_deterministic(fast_result, motor):
    again = design_motor_loop(motor, **FAST_BUDGET)
    assert again.design == fast_result.design
    assert again.settling_times == fast_result.settling_times
    assert again.evaluations == fast_result.evaluations


def test_result_is_frozen_and_tabulates(fast_result):
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast_result.design = PAPER_MOTOR_LOOP  # type: ignore[misc]
    with pytest.raises(ValueError):
        fast_result.poles[0] = 0.0
    assert_allclose(fast_result.poles, loop_poles(fast_result.design, paper_motor()))
    table = fast_result.table()
    assert "| 0.5 |" in table and "17.442 - 2.442 z⁻¹" in table and "| worst |" in table
    assert len(fast_result.check_amplitudes) == 16
    assert len(fast_result.check_settling_times) == 16 == len(fast_result.paper_check_overshoots)


def test_other_amplitudes_and_period(motor):
    r = design_motor_loop(motor, amplitudes=(0.02,), period=0.002, **FAST_BUDGET)
    assert r.design.period == 0.002 and r.amplitudes == (0.02,) and r.check_amplitudes == (0.02,)
    assert r.overshoots[0] <= 1e-4


# ------------------------------------------------------------------ validation


@pytest.mark.parametrize("call, field", [
    (lambda m: motor_step_response(PAPER_MOTOR_LOOP, m, 0.0, 0.1), "amplitude"),
    (lambda m: motor_step_response(PAPER_MOTOR_LOOP, m, math.nan, 0.1), "amplitude"),
    (lambda m: motor_step_response(PAPER_MOTOR_LOOP, m, 0.1, -1.0), "duration"),
    (lambda m: motor_step_response(PAPER_MOTOR_LOOP, m, 0.1, 0.001), "duration"),
    (lambda m: motor_step_response(PAPER_MOTOR_LOOP, m, 0.1, 0.1, current_limit=0), "current_limit"),
    (lambda m: motor_step_response((17.4, -2.4, 6.7, -5.7), m, 0.1, 0.1), "design"),
    (lambda m: motor_step_response(PAPER_MOTOR_LOOP, object(), 0.1, 0.1), "motor"),
    (lambda m: settling_time([0, 1], [0, 1], 0.0), "target"),
    (lambda m: settling_time([0, 1], [0, 1, 2], 1.0), "t, y"),
    (lambda m: settling_time([0, 1], [0, 1], 1.0, band=-0.1), "band"),
    (lambda m: overshoot([], 1.0), "y"),
    (lambda m: design_motor_loop(m, band=1.5), "band"),
    (lambda m: design_motor_loop(m, max_overshoot=-0.01), "max_overshoot"),
    (lambda m: design_motor_loop(m, max_pole_radius=1.2), "max_pole_radius"),
    (lambda m: design_motor_loop(m, amplitudes=()), "amplitudes"),
    (lambda m: design_motor_loop(m, amplitudes=(0.1, 0.0)), "amplitudes[1]"),
    (lambda m: design_motor_loop(m, bounds=((0, 1), (2, 1), (0, 1))), "bounds[a1]"),
    (lambda m: design_motor_loop(m, bounds=((0, 1),)), "bounds"),
    (lambda m: design_motor_loop(m, maxiter=0), "maxiter"),
    (lambda m: design_motor_loop(m, popsize=1.5), "popsize"),
    (lambda m: design_motor_loop(m, period=0), "period"),
])
def test_invalid_input_raises_design_error_naming_the_field(call, field, motor):
    with pytest.raises(DesignError, match=r"^" + re.escape(field) + r": .*expected .*got"):
        call(motor)


def test_infeasible_problem_raises(motor):
    # 1 ms settling is impossible; with a single generation the search may not even find a
    # design without overshoot, and a tiny box around a bad design certainly does not
    with pytest.raises(DesignError, match="design_motor_loop: expected a design"):
        design_motor_loop(motor, bounds=((50, 51), (-1, 1), (0, 0.1)), maxiter=1, popsize=2,
                          refine_maxiter=0)


# ------------------------------------------------------------------ full optimisation


@pytest.mark.slow
def test_full_optimisation_is_near_time_optimal_and_beats_the_references(motor):
    import time

    start = time.perf_counter()
    r = design_motor_loop(motor)
    elapsed = time.perf_counter() - start
    assert elapsed < 60.0
    # the optimum (docs/motor-loop.md): A(z) ≈ 21.21 − 5.48 z⁻¹, B(z) ≈ 6.887 − 5.887 z⁻¹
    assert [r.design.a0, r.design.a1, r.design.b0] == pytest.approx([21.21, -5.48, 6.887], rel=0.03)
    assert max(r.overshoots) <= 1e-4 and r.pole_radius <= 0.95
    assert r.worst_settling_time <= 0.045 + 1e-9
    assert r.settling_times[0] <= 0.036 + 1e-9  # linear regime, vs 69 ms for the paper's
    # within two samples of the bang-bang bound of the 0.5 rad step (41.2 ms)
    assert _bang_bang_bound(motor, 0.5) <= r.settling_times[-1] <= _bang_bang_bound(motor, 0.5) + 2 * T
    # generalises to amplitudes the optimiser did not see
    assert max(r.check_settling_times) <= 0.048 + 1e-9 and max(r.check_overshoots) <= 1e-4 + 1e-9
    # no worse than a finer grid around the paper's design, or than the paper's A(z) with
    # B(z) damped just enough to remove the overshoot
    grid_best, _ = _coarse_grid_best(motor, box=((10, 35), (-15, 0), (5, 10)), points=(6, 6, 6))
    assert grid_best < r.paper_worst_settling_time
    assert r.worst_settling_time <= grid_best
    damped = MotorLoopDesign(a0=17.442, a1=-2.442, b0=7.417, b1=1 - 7.417)
    settling, overshoots = step_metrics(damped, motor)
    assert max(overshoots) <= 1e-4
    assert r.worst_settling_time < max(settling)
    assert r.worst_settling_time < r.paper_worst_settling_time
